//! The upsampling neck: C5 (stride 32) back to stride 4 with skip connections from C4, C3
//! and C2, as FairMOT's ResNet network (`resnet_fpn_dcn.py`, after CenterNet's and Xiao et
//! al.'s "simple baselines" deconvolution head).
//!
//! ```text
//! stage k (k = 0, 1, 2; skip = C4, C3, C2; c = channels[k]):
//!   up   = relu(convT_4x4/2(relu(conv3x3(P))))        [B, c, 2h, 2w], cropped to the skip's size
//!   P'   = relu(conv3x3_smooth(up + relu(conv3x3_project(skip))))
//! ```
//!
//! **Choices, and why.**
//! * Upsampling by a 4x4 transposed convolution with stride 2 and padding 1 (exact doubling),
//!   initialised to bilinear interpolation ([`super::config::bilinear_kernels`]): FairMOT's
//!   and CenterNet's choice, so the stage starts as plain bilinear upsampling and can learn
//!   beyond it. Burn's `ConvTranspose2d` has a backward pass on every backend.
//! * Plain 3x3 convolutions where FairMOT has deformable ones (DCNv2): FairMOT's own
//!   comment shows the plain one as the alternative, Burn's deformable convolution has no
//!   fast CPU path here, and the anchor-free heads and the re-ID branch, not the neck's
//!   deformable sampling, are what the paper's comparison is about.
//! * A convolution bias and no batch norm after each convolution: the rest of this crate
//!   freezes batch norm, and batch statistics at the CPU recipe's batch of 4 would be the
//!   one batch-coupled operation in the network (and different between training and
//!   inference); what batch norm's affine part adds at inference is a per-channel bias.
//! * Odd sizes: a stride-2 step maps `n` to `ceil(n / 2)`, so doubling gives `n` or `n + 1`;
//!   the upsampled map is cropped to its skip's size (bottom / right), which keeps every
//!   output cell aligned with the input pixels it came from.

use burn::module::Module;
use burn::nn::PaddingConfig2d;
use burn::nn::conv::{Conv2d, Conv2dConfig, ConvTranspose2d, ConvTranspose2dConfig};
use burn::prelude::*;
use burn::tensor::activation::relu;

use crate::backbone::conv_bn::conv_bn;

/// The neck's sizes.
#[derive(Config, Debug)]
pub struct UpsampleNeckConfig {
    /// Channels of the backbone's C2, C3, C4, C5.
    pub in_channels: [usize; 4],
    /// Output channels of the three stages (strides 16, 8, 4).
    pub channels: [usize; 3],
}

/// One upsampling stage with its skip connection.
#[derive(Module, Debug)]
pub struct UpStage {
    /// 3x3 convolution `C_in -> c` before the upsampling (FairMOT: `deconv_layerK.0`, DCN).
    pub reduce: Conv2d,
    /// 4x4 transposed convolution, stride 2, `c -> c` (FairMOT: `deconv_layerK.3`).
    pub up: ConvTranspose2d,
    /// 3x3 convolution of the skip `C_skip -> c` (FairMOT: `project_layerK`).
    pub project: Conv2d,
    /// 3x3 convolution `c -> c` after the sum (FairMOT: `smooth_layerK`).
    pub smooth: Conv2d,
}

/// Three [`UpStage`]s: C5 -> stride 16 (+ C4) -> stride 8 (+ C3) -> stride 4 (+ C2).
#[derive(Module, Debug)]
pub struct UpsampleNeck {
    pub stages: Vec<UpStage>,
}

/// 3x3 convolution with "same" padding and a bias, PyTorch's default init (Burn's).
fn conv3x3(c_in: usize, c_out: usize, device: &Device) -> Conv2d {
    Conv2dConfig::new([c_in, c_out], [3, 3])
        .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
        .init(device)
}

impl UpsampleNeckConfig {
    pub fn init(&self, device: &Device) -> UpsampleNeck {
        let mut c_in = self.in_channels[3];
        let mut stages = Vec::with_capacity(3);
        for (k, &c) in self.channels.iter().enumerate() {
            let skip = self.in_channels[2 - k];
            stages.push(UpStage {
                reduce: conv3x3(c_in, c, device),
                // The kernel is replaced by the bilinear one after the draw (config.rs).
                up: ConvTranspose2dConfig::new([c, c], [4, 4])
                    .with_stride([2, 2])
                    .with_padding([1, 1])
                    .init(device),
                project: conv3x3(skip, c, device),
                smooth: conv3x3(c, c, device),
            });
            c_in = c;
        }
        UpsampleNeck { stages }
    }
}

impl UpStage {
    /// `x: [B, C_in, h, w]`, `skip: [B, C_skip, h', w']` with `h' <= 2h`, `w' <= 2w` ->
    /// `[B, c, h', w']`.
    pub fn forward(&self, x: Tensor<4>, skip: Tensor<4>) -> Tensor<4> {
        let x = conv_bn(&self.reduce, None, x, None, true);
        let up = relu(self.up.forward(x));
        let [b, c, _, _] = up.dims();
        let [_, _, h, w] = skip.dims();
        let up = up.slice([0..b, 0..c, 0..h, 0..w]);
        let skip = conv_bn(&self.project, None, skip, None, true);
        conv_bn(&self.smooth, None, up + skip, None, true)
    }
}

impl UpsampleNeck {
    /// `[C2, C3, C4, C5]` (as [`crate::backbone::ResNet::forward_stages`] returns them) ->
    /// `[B, channels[2], h(C2), w(C2)]`.
    pub fn forward(&self, stages: [Tensor<4>; 4]) -> Tensor<4> {
        let [c2, c3, c4, c5] = stages;
        let mut x = c5;
        for (stage, skip) in self.stages.iter().zip([c4, c3, c2]) {
            x = stage.forward(x, skip);
        }
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::testing::uniform;
    use crate::loss::matcher::to_f32;

    /// With the bilinear kernel (and zero bias) the transposed convolution doubles a map
    /// the way bilinear interpolation with half-pixel centres does: interior output pixels
    /// are 3/4 of their nearest input and 1/4 of the next one (per axis).
    #[test]
    fn bilinear_transposed_convolution_interpolates() {
        let device = Device::flex();
        let mut up: ConvTranspose2d = ConvTranspose2dConfig::new([1, 1], [4, 4])
            .with_stride([2, 2])
            .with_padding([1, 1])
            .with_bias(false)
            .init(&device);
        up.weight = burn::module::Param::from_tensor(Tensor::from_data(
            TensorData::new(
                super::super::config::bilinear_kernels(1, 1, 4),
                [1, 1, 4, 4],
            ),
            &device,
        ));
        let x = uniform([1, 1, 3, 5], 1, &device);
        let v = to_f32(x.clone());
        let y = to_f32(up.forward(x));
        assert_eq!(y.len(), 6 * 10);
        // Output (2, 3) is at input (0.75, 1.25) with half-pixel centres: rows 0 and 1
        // weigh 1/4 and 3/4, columns 1 and 2 weigh 3/4 and 1/4.
        let at = |r: usize, c: usize| v[r * 5 + c];
        let want =
            0.25 * (0.75 * at(0, 1) + 0.25 * at(0, 2)) + 0.75 * (0.75 * at(1, 1) + 0.25 * at(1, 2));
        assert!(
            (y[2 * 10 + 3] - want).abs() < 1e-6,
            "{} vs {want}",
            y[2 * 10 + 3]
        );
    }

    /// Odd skip sizes: each stage crops to its skip and the output has C2's size.
    #[test]
    fn neck_output_has_the_stride_4_skip_size() {
        let device = Device::flex();
        let neck = crate::backend::testing::reseeded(
            UpsampleNeckConfig::new([4, 8, 16, 32], [12, 8, 6]).init(&device),
            2,
        );
        let map = |c, h, w, s| uniform([2, c, h, w], s, &device);
        let out = neck.forward([
            map(4, 18, 13, 1),
            map(8, 9, 7, 2),
            map(16, 5, 4, 3),
            map(32, 3, 2, 4),
        ]);
        assert_eq!(out.dims(), [2, 6, 18, 13]);
    }
}
