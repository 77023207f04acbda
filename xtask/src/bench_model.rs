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
//! and `crates/model/peers/torch_train.py` (the same training steps, same targets: the
//! cases are `motdetr_model::bench_case`).

use anyhow::Context;
use motdetr_model::bench_case::{CASES, time_runs, time_training_step};
use motdetr_model::burn::prelude::*;
use motdetr_model::burn::tensor::Distribution;
use motdetr_model::{Backend, MotDetrConfig};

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

pub fn run(args: Args) -> anyhow::Result<()> {
    // Every flag checked before the first case is timed (a run takes minutes): no timed
    // run, a training case or a preset that does not exist.
    if args.runs == 0 {
        anyhow::bail!("--runs must be at least 1 (the timed runs the median is taken over)");
    }
    let train: &[String] = if args.no_train { &[] } else { &args.train };
    if let Some(case) = train.iter().find(|c| !CASES.contains(&c.as_str())) {
        anyhow::bail!("--train {case}: known cases are {}", CASES.join(", "));
    }
    let presets = args
        .presets
        .iter()
        .filter(|_| !args.no_forward)
        .map(|preset| {
            // A trained network's config.json times that network (its queries and heads).
            let cfg = if preset.ends_with(".json") {
                MotDetrConfig::load_json(std::path::Path::new(preset))?
            } else {
                MotDetrConfig::preset(preset)?
            };
            cfg.validate()
                .with_context(|| format!("--preset {preset}"))?;
            Ok((preset, cfg))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let backend = Backend::parse(&args.backend)?;
    let device = backend.device()?;
    let name = args.backend.as_str();
    motdetr_model::set_training_kernels(args.flex_kernels);
    for (preset, cfg) in presets {
        let model = cfg.init(&device);
        // 480 x 270: the tiny presets' data (the recipe's); 960 x 540: the paper's camera.
        for (h, w) in [(256, 256), (270, 480), (540, 960)] {
            let rgb = Tensor::<4>::random([1, 3, h, w], Distribution::Default, &device);
            let xyz = model.is_3d().then(|| rgb.clone());
            let ms = time_runs(args.runs, args.warmup, || {
                // Reading the boxes back waits for the backend to finish.
                let _ = model.forward(rgb.clone(), xyz.clone()).boxes.into_data();
            })?;
            say(format!("{name} {preset} forward {w}x{h} batch 1: {ms}"));
            // The CNN part alone (backbones + input projections), to see where time goes.
            let ms = time_runs(args.runs, args.warmup, || {
                let _ = model.features(rgb.clone(), xyz.clone()).into_data();
            })?;
            say(format!("{name} {preset} backbones {w}x{h} batch 1: {ms}"));
        }
    }
    if train.is_empty() {
        return Ok(());
    }
    let device = backend.training_device()?;
    let kernels = if args.flex_kernels {
        "kernels"
    } else {
        "burn-ops"
    };
    for case in train {
        let t = time_training_step(case, args.runs, args.warmup, &device)
            .with_context(|| format!("--train {case}"))?;
        let ([b, h, w], p) = (t.batch, t.phases);
        say(format!(
            "{name} {kernels} {case} train step batch {b} {w}x{h}: {} | forward {:.1} ms, loss \
             {:.1} ms, backward {:.1} ms, optimiser {:.1} ms",
            t.step,
            p.forward * 1e3,
            p.loss * 1e3,
            p.backward * 1e3,
            p.optimizer * 1e3
        ));
    }
    Ok(())
}

/// One result line; a closed standard output (`| head`) ends nothing (`println!` would
/// panic): the remaining figures are still measured and simply not shown.
fn say(line: String) {
    use std::io::Write;
    let _ = writeln!(std::io::stdout(), "{line}");
}
