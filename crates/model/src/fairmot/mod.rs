//! FairMOT (Zhang et al. 2021, "FairMOT: On the Fairness of Detection and Re-Identification
//! in Multiple Object Tracking"), the single-shot 2D detector + re-ID network that the
//! paper's Table 3 compares MOT-DETR with, in its ResNet variant (ifzhang/FairMOT's
//! `resnet_fpn_dcn`, with plain convolutions; see [`neck`]).
//!
//! ```text
//! rgb [B, 3, H, W] -> ResNet -> C2 (stride 4), C3 (8), C4 (16), C5 (32)
//! neck:  P = C5; for (skip, c) in (C4, n0), (C3, n1), (C2, n2):
//!          P = smooth(up(reduce(P)) + project(skip))            -> P2 [B, n2, h, w]
//! heads on P2 (3x3 conv + ReLU + 1x1 conv each):
//!          heatmap [B, 1, h, w] (logits), size [B, 4, h, w] (l, t, r, b),
//!          offset [B, 2, h, w], embedding [B, D, h, w]
//! ```
//! `h = ceil(ceil(H / 2) / 2)` (the stem's two stride-2 steps; `H / 4` for `H` divisible by
//! 4), likewise `w`. Everything the heads predict is in units of output cells (stride 4);
//! [`decode()`] maps boxes back to input pixels.
//!
//! * [`config`]: [`FairMotConfig`], presets `fairmot-34` and `fairmot-tiny`;
//! * [`neck`], [`heads`]: the network parts;
//! * [`target`]: CenterNet's Gaussian heatmap and the per-object targets;
//! * [`loss`]: focal + L1 + identity classification with FairMOT's uncertainty weighting;
//! * [`decode`](mod@decode): peaks -> boxes + embeddings;
//! * [`params`]: parameter counts.

pub mod config;
pub mod decode;
pub mod heads;
pub mod loss;
pub mod neck;
pub mod params;
pub mod target;

#[cfg(test)]
mod overfit;

use std::path::Path;

use burn::module::Module;
use burn::nn::Linear;
use burn::prelude::*;

use crate::backbone::ResNet;
use crate::error::ModelError;
use crate::import::ImportReport;
use crate::motdetr::TaskUncertainty;

pub use config::{FAIRMOT_PRESETS, FairMotConfig};
pub use decode::{DecodeConfig, FairMotDetection, decode};
pub use heads::FairMotHeads;
pub use loss::{FairMotLossConfig, FairMotLossOutput, FairMotLossParts};
pub use neck::UpsampleNeck;
pub use params::FairMotParamCounts;
pub use target::{FairMotImage, FairMotTargets};

/// Output stride of every head (FairMOT's `down_ratio`).
pub const STRIDE: usize = 4;

/// Side of the output maps for an input side of `n` pixels: the stem's convolution and max
/// pooling, each `n -> floor((n - 1) / 2) + 1` (PyTorch's arithmetic for their paddings).
pub fn output_side(n: usize) -> usize {
    half(half(n))
}

fn half(n: usize) -> usize {
    if n == 0 { 0 } else { (n - 1) / 2 + 1 }
}

/// The network. Build it with [`FairMotConfig::init`].
#[derive(Module, Debug)]
pub struct FairMot {
    pub backbone: ResNet,
    pub neck: UpsampleNeck,
    pub heads: FairMotHeads,
    /// `reid_dim -> num_ids` identity classifier of the re-ID loss (training only; FairMOT
    /// keeps it in its loss module, here it is part of the network so that the optimiser
    /// and the checkpoint see it, as MOT-DETR's).
    pub id_classifier: Linear,
    /// FairMOT's learnable task weights `s_det`, `s_id`.
    pub uncertainty: TaskUncertainty,
}

/// Network outputs for a batch, all at stride 4: `[B, C, h, w]`.
#[derive(Debug, Clone)]
pub struct FairMotOutput {
    /// `[B, 1, h, w]` centre heatmap logits (sigmoid: the score).
    pub heatmap: Tensor<4>,
    /// `[B, 4, h, w]` distances from the centre to the left, top, right and bottom box
    /// edges, in output cells.
    pub size: Tensor<4>,
    /// `[B, 2, h, w]` sub-cell offset `(x, y)` of the centre from the cell's corner.
    pub offset: Tensor<4>,
    /// `[B, D, h, w]` re-ID embeddings (not normalised; the loss and [`decode()`] normalise).
    pub embedding: Tensor<4>,
}

impl FairMot {
    /// `rgb: [B, 3, H, W]` -> the four head maps at `[B, C, output_side(H), output_side(W)]`.
    pub fn forward(&self, rgb: Tensor<4>) -> FairMotOutput {
        let features = self.neck.forward(self.backbone.forward_stages(rgb));
        self.heads.forward(features)
    }

    /// Loads torchvision ImageNet weights into the backbone (see [`crate::import`]); the
    /// backbone's architecture must match the file's.
    pub fn load_torchvision_backbone(&mut self, path: &Path) -> Result<ImportReport, ModelError> {
        crate::import::load_torchvision_resnet(&mut self.backbone, path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::testing::uniform;

    fn small() -> FairMotConfig {
        FairMotConfig::preset("fairmot-tiny")
            .unwrap()
            .with_num_ids(5)
    }

    #[test]
    fn output_side_is_two_stride_2_steps() {
        assert_eq!(
            [1, 4, 5, 8, 9, 64, 70, 71].map(output_side),
            [1, 1, 2, 2, 3, 16, 18, 18]
        );
    }

    /// Odd input sizes, batch 1 and 3: every head at `[B, C, output_side(H),
    /// output_side(W)]` (the neck crops each upsampled map to its skip's size).
    #[test]
    fn head_shapes_on_odd_sizes() {
        let device = Device::flex();
        let cfg = small();
        let model = cfg.init_seeded(&device, 1);
        for (b, h, w) in [(1, 70, 45), (3, 33, 97), (1, 64, 64)] {
            let out = model.forward(uniform([b, 3, h, w], 2, &device));
            let (oh, ow) = (output_side(h), output_side(w));
            assert_eq!(out.heatmap.dims(), [b, 1, oh, ow], "{h} x {w}");
            assert_eq!(out.size.dims(), [b, 4, oh, ow]);
            assert_eq!(out.offset.dims(), [b, 2, oh, ow]);
            assert_eq!(out.embedding.dims(), [b, cfg.reid_dim, oh, ow]);
        }
    }

    /// torchvision-layout weights load into the backbone (the committed tiny reference
    /// file, `tests/data/tiny_resnet_torchvision.safetensors`, a `[1, 1, 1, 1]` ResNet at
    /// width 4), and its C5 is then the reference backbone output.
    #[test]
    fn torchvision_backbone_import() {
        let device = Device::flex();
        let data = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
        let cfg = FairMotConfig::new(
            crate::backbone::ResNetConfig::new(crate::backbone::BlockKind::Basic, [1, 1, 1, 1])
                .with_width(4),
            [8, 8, 4],
            8,
        )
        .with_reid_dim(8)
        .with_num_ids(3);
        let mut model = cfg.init_seeded(&device, 3);
        let report = model
            .load_torchvision_backbone(&data.join("tiny_resnet_torchvision.safetensors"))
            .unwrap();
        assert_eq!(report.applied, 1 + 4 + 4 * 10 + 3 * 5);
        let want: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(data.join("tiny_resnet_expected.json")).unwrap(),
        )
        .unwrap();
        // The reference script's image: 0.5 + 0.5 sin(0.37 x + 0.23 y + 1.3 c).
        let (h, w) = (64, 96);
        let mut v = Vec::with_capacity(3 * h * w);
        for c in 0..3 {
            for y in 0..h {
                for x in 0..w {
                    v.push(
                        (0.5 + 0.5 * (0.37 * x as f64 + 0.23 * y as f64 + 1.3 * c as f64).sin())
                            as f32,
                    );
                }
            }
        }
        let img = Tensor::<4>::from_data(TensorData::new(v, [1, 3, h, w]), &device);
        let [_, _, _, c5] = model.backbone.forward_stages(img.clone());
        let got = crate::loss::matcher::to_f32(c5);
        let expected: Vec<f32> = want["output"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap() as f32)
            .collect();
        assert_eq!(got.len(), expected.len());
        let worst = got
            .iter()
            .zip(&expected)
            .map(|(a, b)| (a - b).abs() / (1.0 + b.abs()))
            .fold(0f32, f32::max);
        assert!(worst < 1e-4, "max relative difference {worst}");
        // The whole network runs on the imported backbone.
        let out = model.forward(img);
        assert_eq!(out.heatmap.dims(), [1, 1, 16, 24]);
        // A backbone of another width is refused, naming the tensor.
        let mut wrong = FairMotConfig::preset("fairmot-tiny")
            .unwrap()
            .with_num_ids(3)
            .init_seeded(&device, 4);
        let e = wrong
            .load_torchvision_backbone(&data.join("tiny_resnet_torchvision.safetensors"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("conv1"), "{e}");
    }
}
