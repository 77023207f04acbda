//! `cargo xtask bench-model`: time of the networks with random weights on `--backend` (flex,
//! the default; ndarray; wgpu with `--features gpu`), median and fastest of `--runs` after
//! `--warmup` runs, and frames per second from the median: forward at batch 1 for the
//! `--preset`s at 256 x 256, 480 x 270 and 960 x 540 and their backbones alone; then the training steps
//! (forward, loss with the Hungarian matching, backward, AdamW) named by `--train` (default
//! all three): paper-3d at batch 2, 256 x 256, and tiny-3d / tiny-2d as the CPU recipe trains
//! them (docs/RECIPE.md: batch 4, 480 x 270, 30 queries, query selection, token queries, aux
//! losses, ID classes per sequence), each with its phases (forward, loss, backward,
//! optimiser; medians over the timed runs). `--flex-kernels false` runs training on Burn's
//! own ops (the reference path) instead of the flex training kernels. Each timed forward ends
//! by reading the boxes back, so a GPU's queue is drained inside the timing.
//!
//! The PyTorch peers on the same machine: `crates/model/peers/torch_forward.py` (forwards)
//! and `crates/model/peers/torch_train.py` (the same training steps, same targets).

use std::time::Instant;

use motdetr_model::burn::prelude::*;
use motdetr_model::burn::tensor::Distribution;
use std::sync::Arc;

use motdetr_geometry::BoxCxcywh;
use motdetr_model::train::{Batch, StepPhases, TrainConfig, Trainer};
use motdetr_model::{Backend, ImageTargets, MotDetrConfig};

#[derive(clap::Args)]
pub struct Args {
    /// Timed runs per case (the median is printed).
    #[arg(long, default_value_t = 5)]
    runs: usize,
    /// Untimed runs before (first-call allocation and thread-pool start).
    #[arg(long, default_value_t = 2)]
    warmup: usize,
    /// Skip the training steps.
    #[arg(long)]
    no_train: bool,
    /// Skip the forwards (time only the training steps).
    #[arg(long)]
    no_forward: bool,
    /// Training steps to time (repeat the flag): paper-3d, tiny-3d, tiny-2d; default all.
    #[arg(long = "train", default_values_t = ["paper-3d".to_string(), "tiny-3d".to_string(), "tiny-2d".to_string()])]
    train: Vec<String>,
    /// Training on flex through the hand-written kernels (true) or Burn's own ops (false).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    flex_kernels: bool,
    /// Backend: flex (CPU, default), ndarray (CPU), wgpu (GPU; needs `--features gpu`).
    #[arg(long, default_value = "flex")]
    backend: String,
    /// Presets to time (repeat the flag), or a trained network's `config.json`; default both
    /// paper presets
    #[arg(long = "preset", default_values_t = ["paper-3d".to_string(), "paper-2d".to_string()])]
    presets: Vec<String>,
}

fn time_runs(runs: usize, warmup: usize, mut f: impl FnMut()) -> Timing {
    for _ in 0..warmup {
        f();
    }
    let mut t: Vec<f64> = (0..runs.max(1))
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    Timing {
        median: t[t.len() / 2],
        min: t[0],
    }
}

/// Median and fastest of the timed runs. The fastest is the one least disturbed by other
/// work on a shared machine, so it is the steadier figure for comparing two programs.
struct Timing {
    median: f64,
    min: f64,
}

impl std::fmt::Display for Timing {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:.1} ms (min {:.1} ms), {:.2} FPS",
            self.median,
            self.min,
            1e3 / self.median
        )
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let backend = Backend::parse(&args.backend)?;
    let device = backend.device()?;
    let name = args.backend.as_str();
    motdetr_model::set_training_kernels(args.flex_kernels);
    for preset in args.presets.iter().filter(|_| !args.no_forward) {
        // A trained network's config.json times that network (its queries and heads).
        let cfg = if preset.ends_with(".json") {
            MotDetrConfig::load_json(std::path::Path::new(preset))?
        } else {
            MotDetrConfig::preset(preset)?
        };
        let model = cfg.init(&device);
        // 480 x 270: the tiny presets' data (the recipe's); 960 x 540: the paper's camera.
        for (h, w) in [(256, 256), (270, 480), (540, 960)] {
            let rgb = Tensor::<4>::random([1, 3, h, w], Distribution::Default, &device);
            let xyz = model.is_3d().then(|| rgb.clone());
            let ms = time_runs(args.runs, args.warmup, || {
                // Reading the boxes back waits for the backend to finish.
                let _ = model.forward(rgb.clone(), xyz.clone()).boxes.into_data();
            });
            println!("{name} {preset} forward {w}x{h} batch 1: {ms}");
            // The CNN part alone (backbones + input projections), to see where time goes.
            let ms = time_runs(args.runs, args.warmup, || {
                let _ = model.features(rgb.clone(), xyz.clone()).into_data();
            });
            println!("{name} {preset} backbones {w}x{h} batch 1: {ms}");
        }
    }
    if args.no_train {
        return Ok(());
    }
    let device = backend.training_device()?;
    let kernels = if args.flex_kernels {
        "kernels"
    } else {
        "burn-ops"
    };
    for case in &args.train {
        let (model, train, batch) = training_case(case, &device)?;
        let mut trainer = Trainer::new(model, train, device.clone())?;
        let mut phases = Vec::new();
        let ms = time_runs(args.runs, args.warmup, || {
            let (_, p) = trainer.step_timed(&batch).expect("training step");
            phases.push(p);
        });
        let [b, _, h, w] = batch.rgb.dims();
        // The warm-up runs' phases are dropped: the medians are over the timed runs.
        let timed = &phases[args.warmup.min(phases.len())..];
        println!(
            "{name} {kernels} {case} train step batch {b} {w}x{h}: {ms} | {}",
            phase_medians(timed)
        );
    }
    Ok(())
}

/// Median of each phase over the timed runs, in ms.
fn phase_medians(phases: &[StepPhases]) -> String {
    let median = |f: fn(&StepPhases) -> f64| {
        let mut v: Vec<f64> = phases.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN) * 1e3
    };
    format!(
        "forward {:.1} ms, loss {:.1} ms, backward {:.1} ms, optimiser {:.1} ms",
        median(|p| p.forward),
        median(|p| p.loss),
        median(|p| p.backward),
        median(|p| p.optimizer)
    )
}

/// Identities in the CPU recipe's training data (48 plants; `--id-classes sequence`
/// restricts each box's ID softmax to its own plant's 39 or 40).
const RECIPE_IDENTITIES: usize = 1873;
const RECIPE_SEQUENCES: usize = 48;

/// The network, training configuration and one batch of a training-step case.
fn training_case(
    case: &str,
    device: &Device,
) -> anyhow::Result<(MotDetrConfig, TrainConfig, Batch)> {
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
            Ok((
                MotDetrConfig::preset("paper-3d")?,
                TrainConfig::new(),
                batch,
            ))
        }
        "tiny-3d" | "tiny-2d" => {
            let mut model = MotDetrConfig::preset(case)?.with_num_ids(RECIPE_IDENTITIES);
            model.num_queries = 30;
            model.queries = motdetr_model::QuerySource::SelectedWithContent;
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
            Ok((model, train, Batch { rgb, xyz, targets }))
        }
        _ => anyhow::bail!("--train {case}: known cases are paper-3d, tiny-3d, tiny-2d"),
    }
}

/// The recipe cases' targets, exactly those of `peers/torch_train.py` (its docstring; the
/// test below checks its published values): 10 boxes of 10-35 px per image drawn from
/// splitmix64, with the identities of one of 48 sequences.
fn recipe_targets(images: usize, width: f64, height: f64) -> Vec<ImageTargets> {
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
