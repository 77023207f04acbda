//! FairMOT's four heads on the stride-4 map: each a 3x3 convolution + ReLU + 1x1
//! convolution (FairMOT's `head_conv` > 0 form).
//!
//! | head        | FairMOT name | channels | init of the last layer |
//! |-------------|--------------|----------|------------------------|
//! | `heatmap`   | `hm`         | 1        | default weights, bias -2.19 |
//! | `size`      | `wh`         | 4 (l, t, r, b; FairMOT's `--ltrb`, its default) | N(0, 0.001), bias 0 |
//! | `offset`    | `reg`        | 2        | N(0, 0.001), bias 0 |
//! | `embedding` | `id`         | `reid_dim` | N(0, 0.001), bias 0 |
//!
//! (The regression heads' first layer is N(0, 0.001) with bias 0 too, as FairMOT's
//! `fill_fc_weights` sets every convolution of those heads.)

use burn::module::Module;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{Initializer, PaddingConfig2d};
use burn::prelude::*;

use super::FairMotOutput;
use super::config::REGRESSION_HEAD_STD;
use crate::backbone::conv_bn::conv_bn;

/// Sizes of the four heads.
#[derive(Config, Debug)]
pub struct FairMotHeadsConfig {
    /// Channels of the neck's output.
    pub in_channels: usize,
    /// Hidden width (FairMOT's `head_conv`).
    pub width: usize,
    /// Re-ID embedding width.
    pub reid_dim: usize,
}

/// 3x3 convolution + ReLU + 1x1 convolution.
#[derive(Module, Debug)]
pub struct Head {
    /// 3x3, `in -> width`, with bias.
    pub conv: Conv2d,
    /// 1x1, `width -> out`, with bias.
    pub out: Conv2d,
}

/// The four heads.
#[derive(Module, Debug)]
pub struct FairMotHeads {
    pub heatmap: Head,
    pub size: Head,
    pub offset: Head,
    pub embedding: Head,
}

impl FairMotHeadsConfig {
    /// Default (PyTorch) init for the heatmap head, N(0, 0.001) for the others; the
    /// constant biases are set by [`super::FairMotConfig::init`] after the draw.
    pub fn init(&self, device: &Device) -> FairMotHeads {
        let head = |out: usize, small: bool| {
            let init = |cfg: Conv2dConfig| {
                if small {
                    cfg.with_initializer(Initializer::Normal {
                        mean: 0.0,
                        std: REGRESSION_HEAD_STD,
                    })
                } else {
                    cfg
                }
            };
            Head {
                conv: init(
                    Conv2dConfig::new([self.in_channels, self.width], [3, 3])
                        .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1)),
                )
                .init(device),
                out: init(Conv2dConfig::new([self.width, out], [1, 1])).init(device),
            }
        };
        FairMotHeads {
            heatmap: head(1, false),
            size: head(4, true),
            offset: head(2, true),
            embedding: head(self.reid_dim, true),
        }
    }
}

impl Head {
    /// `[B, in, h, w]` -> `[B, out, h, w]`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let hidden = conv_bn(&self.conv, None, x, None, true);
        pointwise(&self.out, hidden)
    }
}

/// A 1x1 convolution as one matrix product `[1, out, in] x [B, in, h * w]` (the same
/// arithmetic). Why not `Conv2d::forward`: Burn computes a convolution's weight gradient as
/// a convolution whose input channels are the batch, and with the heads' 1, 2 or 4 output
/// channels that lands in burn-flex's small-channel direct kernel with the whole map as the
/// kernel (the slow path `crate::config` describes under "Tiny"); a matrix product's
/// gradients are matrix products.
fn pointwise(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    let [b, c, h, w] = x.dims();
    let weight = conv.weight.val();
    let out = weight.dims()[0];
    let y = weight.reshape([1, out, c]).matmul(x.reshape([b, c, h * w]));
    let y = match &conv.bias {
        Some(bias) => y + bias.val().reshape([1, out, 1]),
        None => y,
    };
    y.reshape([b, out, h, w])
}

impl FairMotHeads {
    /// The neck's `[B, in, h, w]` -> the four maps.
    pub fn forward(&self, x: Tensor<4>) -> FairMotOutput {
        FairMotOutput {
            heatmap: self.heatmap.forward(x.clone()),
            size: self.size.forward(x.clone()),
            offset: self.offset.forward(x.clone()),
            embedding: self.embedding.forward(x),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::testing::{relative_diff, reseeded, uniform};
    use crate::loss::matcher::to_f32;

    /// The matrix-product 1x1 convolution equals Burn's `Conv2d` (bias included).
    #[test]
    fn pointwise_equals_a_1x1_convolution() {
        let device = Device::flex();
        let conv: Conv2d = reseeded(Conv2dConfig::new([6, 3], [1, 1]).init(&device), 5);
        let x = uniform([2, 6, 5, 7], 6, &device);
        let a = to_f32(pointwise(&conv, x.clone()));
        let b = to_f32(conv.forward(x));
        assert!(relative_diff(&a, &b) < 1e-6);
    }
}
