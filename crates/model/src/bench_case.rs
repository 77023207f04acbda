//! The training-step benchmark cases that `cargo xtask bench-model` times and the PyTorch
//! peer (`peers/torch_train.py`) times the same way: paper-3d at batch 2, 256 x 256, and
//! tiny-3d / tiny-2d as the CPU recipe trains them (batch 4, 480 x 270, 30 queries, query
//! selection with token content, aux losses, ID classes per sequence), with the peer's own
//! targets ([`recipe_targets`]), so that the two sides time the same work; and the timing
//! itself ([`time_runs`], [`time_training_step`]): median and fastest of the timed runs after
//! warm-ups (the fastest is the run least disturbed by other work on a shared machine).

use std::sync::Arc;
use std::time::Instant;

use burn::prelude::*;
use burn::tensor::Distribution;
use motdetr_geometry::BoxCxcywh;

use crate::error::ModelError;
use crate::train::{Batch, StepPhases, TrainConfig, Trainer};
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

/// The median and the fastest of timed runs (ms).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timing {
    pub median_ms: f64,
    pub fastest_ms: f64,
}

impl std::fmt::Display for Timing {
    /// `12.3 ms (min 11.9 ms), 81.30 FPS`: frames per second from the median.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let fps = 1e3 / self.median_ms;
        write!(
            f,
            "{:.1} ms (min {:.1} ms), {fps:.2} FPS",
            self.median_ms, self.fastest_ms
        )
    }
}

fn median_fastest(mut ms: Vec<f64>) -> Timing {
    ms.sort_by(f64::total_cmp);
    Timing {
        median_ms: ms.get(ms.len() / 2).copied().unwrap_or(f64::NAN),
        fastest_ms: ms.first().copied().unwrap_or(f64::NAN),
    }
}

/// Refuses zero timed runs: there would be no time to report (it used to time one run
/// instead, in silence).
fn check_runs(runs: usize) -> Result<(), ModelError> {
    if runs == 0 {
        return Err(ModelError::Config {
            field: "runs",
            message: "must be at least 1 (the timed runs the median is taken over)".into(),
        });
    }
    Ok(())
}

/// Runs `f` `warmup` times untimed, then `runs` (at least 1) times timed.
pub fn time_runs(runs: usize, warmup: usize, mut f: impl FnMut()) -> Result<Timing, ModelError> {
    check_runs(runs)?;
    for _ in 0..warmup {
        f();
    }
    let ms = (0..runs).map(|_| {
        let t = Instant::now();
        f();
        t.elapsed().as_secs_f64() * 1e3
    });
    Ok(median_fastest(ms.collect()))
}

/// One case's timed training steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepTiming {
    pub step: Timing,
    /// Each phase's median over the timed runs (s; the warm-ups' are left out).
    pub phases: StepPhases,
    /// Images, height and width of the case's batch.
    pub batch: [usize; 3],
}

/// Times `runs` (at least 1) training steps of the case `case` ([`CASES`]) after `warmup`
/// steps, on `device` (an autodiff device), with their phases.
pub fn time_training_step(
    case: &str,
    runs: usize,
    warmup: usize,
    device: &Device,
) -> Result<StepTiming, ModelError> {
    check_runs(runs)?;
    let Some((model, train, batch)) = training_case(case, device) else {
        return Err(ModelError::Config {
            field: "case",
            message: format!("`{case}`: known cases are {}", CASES.join(", ")),
        });
    };
    let mut trainer = Trainer::new(model, train, device.clone())?;
    let mut ms = Vec::new();
    let mut phases = Vec::new();
    for k in 0..warmup + runs {
        let t = Instant::now();
        let (_, p) = trainer.step_timed(&batch)?;
        if k >= warmup {
            ms.push(t.elapsed().as_secs_f64() * 1e3);
            phases.push(p);
        }
    }
    let median = |f: fn(&StepPhases) -> f64| {
        let mut v: Vec<f64> = phases.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let [b, _, h, w] = batch.rgb.dims();
    Ok(StepTiming {
        step: median_fastest(ms),
        phases: StepPhases {
            forward: median(|p| p.forward),
            loss: median(|p| p.loss),
            backward: median(|p| p.backward),
            optimizer: median(|p| p.optimizer),
        },
        batch: [b, h, w],
    })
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

    #[test]
    fn timing_counts_warm_ups_apart_and_names_an_unknown_case() {
        let mut calls = 0;
        let t = time_runs(3, 2, || calls += 1).unwrap();
        assert_eq!(calls, 5);
        assert!(t.fastest_ms <= t.median_ms);
        // No timed run is refused before anything runs, not turned into one.
        let e = time_runs(0, 2, || calls += 1).unwrap_err().to_string();
        assert!(e.contains("`runs`"), "{e}");
        assert_eq!(calls, 5);
        // (A known case draws its images and weights from the device's generator, which
        // unit tests never touch: `cargo xtask bench-model` runs the cases, tested in
        // xtask/tests.)
        let device = Device::flex().autodiff();
        let e = time_training_step("tiny-4d", 1, 0, &device).unwrap_err();
        assert!(
            e.to_string().contains("tiny-4d") && e.to_string().contains("tiny-2d"),
            "{e}"
        );
        let e = time_training_step("tiny-2d", 0, 0, &device).unwrap_err();
        assert!(e.to_string().contains("`runs`"), "{e}");
    }
}
