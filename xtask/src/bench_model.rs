//! `cargo xtask bench-model` (build with `--features model`): time of the paper-size networks
//! with random weights on `--backend` (flex, the default; ndarray; wgpu with `--features
//! gpu`), median and fastest of `--runs` after `--warmup` runs, and frames per second from
//! the median: forward at batch 1 for MOT-DETR-3D and -2D at 256 x 256 and 960 x 540, their
//! backbones alone, and one training step (forward, loss, backward, AdamW) of MOT-DETR-3D at
//! batch 2, 256 x 256. Each timed forward ends by reading the boxes back, so a GPU's queue
//! is drained inside the timing.
//!
//! The PyTorch peer on the same machine: `crates/model/peers/torch_forward.py`.

use std::time::Instant;

use motdetr_model::burn::prelude::*;
use motdetr_model::burn::tensor::Distribution;
use motdetr_model::train::{Batch, TrainConfig, Trainer};
use motdetr_model::{Backend, ImageTargets, MotDetrConfig};

#[derive(clap::Args)]
pub struct Args {
    /// Timed runs per case (the median is printed).
    #[arg(long, default_value_t = 5)]
    runs: usize,
    /// Untimed runs before (first-call allocation and thread-pool start).
    #[arg(long, default_value_t = 2)]
    warmup: usize,
    /// Skip the training step.
    #[arg(long)]
    no_train: bool,
    /// Backend: flex (CPU, default), ndarray (CPU), wgpu (GPU; needs `--features gpu`).
    #[arg(long, default_value = "flex")]
    backend: String,
    /// Presets to time (repeat the flag); default both paper presets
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
    for preset in &args.presets {
        let model = MotDetrConfig::preset(preset)?.init(&device);
        for (h, w) in [(256, 256), (540, 960)] {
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
    if !args.no_train {
        let device = backend.training_device()?;
        let mut trainer = Trainer::new(
            MotDetrConfig::preset("paper-3d")?,
            TrainConfig::new(),
            device.clone(),
        )?;
        let rgb = Tensor::<4>::random([2, 3, 256, 256], Distribution::Default, &device);
        let target = ImageTargets {
            boxes: vec![
                motdetr_geometry::BoxCxcywh::new(0.4, 0.4, 0.1, 0.1),
                motdetr_geometry::BoxCxcywh::new(0.7, 0.6, 0.2, 0.1),
            ],
            classes: vec![0, 0],
            ids: vec![Some(3), Some(10)],
            id_classes: None,
        };
        let batch = Batch {
            xyz: Some(rgb.clone()),
            rgb,
            targets: vec![target.clone(), target],
        };
        let ms = time_runs(args.runs, args.warmup, || {
            trainer.step(&batch).expect("training step");
        });
        println!("{name} paper-3d train step batch 2 256x256: {ms}");
    }
    Ok(())
}
