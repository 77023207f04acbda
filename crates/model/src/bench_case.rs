//! The training-step benchmark cases that `cargo xtask bench-model` times and the PyTorch
//! peer (`peers/torch_train.py`) times the same way: paper-3d at batch 2, 256 x 256, and
//! tiny-3d / tiny-2d as the CPU recipe trains them (batch 4, 480 x 270, 30 queries, query
//! selection with token content, aux losses, ID classes per sequence), with the peer's own
//! targets ([`recipe_targets`]), so that the two sides time the same work.

use std::sync::Arc;

use burn::prelude::*;
use burn::tensor::Distribution;
use motdetr_geometry::BoxCxcywh;

use crate::train::{Batch, TrainConfig};
use crate::{ImageTargets, MotDetrConfig};

/// Identities in the CPU recipe's training data (48 plants; `--id-classes sequence`
/// restricts each box's ID softmax to its own plant's 39 or 40).
pub const RECIPE_IDENTITIES: usize = 1873;
pub const RECIPE_SEQUENCES: usize = 48;

/// The training-step cases, by name.
pub const CASES: [&str; 3] = ["paper-3d", "tiny-3d", "tiny-2d"];

/// The network, training configuration and one batch (random images from `device`'s
/// generator) of the training-step case `case` ([`CASES`]); `None` for another name.
pub fn training_case(case: &str, device: &Device) -> Option<(MotDetrConfig, TrainConfig, Batch)> {
    let preset = |name| MotDetrConfig::preset(name).expect("a known preset");
    match case {
        "paper-3d" => {
            let target = ImageTargets {
                boxes: vec![
                    BoxCxcywh::new(0.4, 0.4, 0.1, 0.1),
                    BoxCxcywh::new(0.7, 0.6, 0.2, 0.1),
                ],
                classes: vec![0, 0],
                ids: vec![Some(3), Some(10)],
                id_classes: None,
            };
            let rgb = Tensor::<4>::random([2, 3, 256, 256], Distribution::Default, device);
            let batch = Batch {
                xyz: Some(rgb.clone()),
                rgb,
                targets: vec![target.clone(), target],
            };
            Some((preset("paper-3d"), TrainConfig::new(), batch))
        }
        "tiny-3d" | "tiny-2d" => {
            let mut model = preset(case).with_num_ids(RECIPE_IDENTITIES);
            model.num_queries = 30;
            model.queries = crate::QuerySource::SelectedWithContent;
            model.box_size_init = Some(0.05);
            model.aux_loss = true;
            let mut train = TrainConfig::new()
                .with_lr(5e-4)
                .with_backbone_lr_factor(1.0);
            train.loss.background_weight = 0.1;
            train.loss.id_within_sequence = true;
            let (h, w) = (270, 480);
            let rgb = Tensor::<4>::random([4, 3, h, w], Distribution::Default, device);
            let xyz = (case == "tiny-3d")
                .then(|| Tensor::<4>::random([4, 3, h, w], Distribution::Default, device));
            let targets = recipe_targets(4, w as f64, h as f64);
            Some((model, train, Batch { rgb, xyz, targets }))
        }
        _ => None,
    }
}

/// The recipe cases' targets, exactly those of `peers/torch_train.py` (its docstring; the
/// test below checks its published values): 10 boxes of 10-35 px per image drawn from
/// splitmix64, with the identities of one of 48 sequences.
pub fn recipe_targets(images: usize, width: f64, height: f64) -> Vec<ImageTargets> {
    let mut state: u64 = 19;
    let mut next = move || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    };
    let first = |s: usize| RECIPE_IDENTITIES * s / RECIPE_SEQUENCES;
    (0..images)
        .map(|_| {
            let s = (next() % RECIPE_SEQUENCES as u64) as usize;
            let (lo, size) = (first(s), first(s + 1) - first(s));
            let k = (next() % size as u64) as usize;
            let mut u = || (next() >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
            let mut boxes = Vec::new();
            let mut ids = Vec::new();
            for j in 0..10 {
                let w = 10.0 + 25.0 * u();
                let a = 0.8 + 0.4 * u();
                let h = (w * a).clamp(10.0, 35.0);
                let cx = w / 2.0 + u() * (width - w);
                let cy = h / 2.0 + u() * (height - h);
                boxes.push(BoxCxcywh::new(
                    cx / width,
                    cy / height,
                    w / width,
                    h / height,
                ));
                ids.push(Some(lo + (k + j) % size));
            }
            ImageTargets {
                classes: vec![0; boxes.len()],
                ids,
                boxes,
                id_classes: Some(Arc::new((lo..lo + size).collect())),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The check values that `peers/torch_train.py` publishes for its targets.
    #[test]
    fn recipe_targets_match_the_pytorch_peer() {
        let t = recipe_targets(4, 480.0, 270.0);
        let first_ids: Vec<usize> = t.iter().map(|i| i.ids[0].unwrap()).collect();
        assert_eq!(first_ids, [1430, 1536, 268, 145]);
        let b = t[0].boxes[0];
        assert_eq!(
            (b.cx, b.cy, b.w, b.h),
            (
                0.7727491133627672,
                0.9313729313350404,
                0.039771076730627526,
                0.05890200424190808
            )
        );
        assert!(t.iter().all(|i| i.boxes.len() == 10));
    }
}
