//! The GPU check (feature `gpu`; run through `scripts/gpu-check.sh`): on the first wgpu
//! adapter that is a real GPU, prints and writes as JSON
//!
//! * flex-vs-GPU agreement of one paper-3d forward (batch 1, 256 x 256, the same weights
//!   copied through the checkpoint format; 1e-3 relative, as `tests/wgpu_smoke.rs`);
//! * paper-3d and paper-2d inference FPS at 960 x 540, batch 1 and batch 8 (the paper:
//!   43.11 and 61.21 FPS on an RTX 4090 at batch 1);
//! * the paper-3d training step (forward, loss with the Hungarian matching, backward,
//!   AdamW) at batch 8, 512 x 512.
//!
//! A figure that fails on the device (a buffer above its limits, out of memory) is reported
//! in its place and the others still run; the exit status is then 1. Without a GPU it exits
//! with status 3 and says why; a software adapter (lavapipe) counts
//! as none unless `--allow-cpu-adapter` is given (then the numbers mean nothing for speed).
//!
//! ```text
//! cargo run --profile gpu-check -p motdetr-model --features gpu --example gpu_check -- \
//!     [--out gpu-check.json] [--runs 10] [--allow-cpu-adapter]
//! ```

use std::path::PathBuf;
use std::time::Instant;

use burn::prelude::*;
use burn::tensor::Distribution;
use motdetr_geometry::BoxCxcywh;
use motdetr_model::checkpoint::{load_checkpoint, save_checkpoint, write_atomically};
use motdetr_model::train::{Batch, TrainConfig, Trainer};
use motdetr_model::{ImageTargets, MotDetr, MotDetrConfig};
use serde_json::json;

struct Args {
    out: PathBuf,
    runs: usize,
    allow_cpu_adapter: bool,
}

fn parse_args() -> Result<Args, String> {
    let mut a = Args {
        out: PathBuf::from("gpu-check.json"),
        runs: 10,
        allow_cpu_adapter: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        match flag.as_str() {
            "--out" => a.out = it.next().ok_or("--out needs a file")?.into(),
            "--runs" => {
                a.runs = it
                    .next()
                    .and_then(|v| v.parse().ok())
                    .filter(|&n| n > 0)
                    .ok_or("--runs needs a positive number")?
            }
            "--allow-cpu-adapter" => a.allow_cpu_adapter = true,
            other => return Err(format!("unknown argument `{other}`")),
        }
    }
    Ok(a)
}

/// Median milliseconds of `runs` calls after 2 warm-ups (the first compiles the kernels), or
/// why it failed: a GPU error (out of memory, a buffer above the device's limits) is reported
/// in that figure's place and the check goes on with the others.
fn median_ms(runs: usize, mut f: impl FnMut() -> Result<(), String>) -> Result<f64, String> {
    let mut timed = || -> Result<f64, String> {
        for _ in 0..2 {
            f()?;
        }
        let mut ms = Vec::with_capacity(runs);
        for _ in 0..runs {
            let t = Instant::now();
            f()?;
            ms.push(t.elapsed().as_secs_f64() * 1e3);
        }
        ms.sort_by(f64::total_cmp);
        Ok(ms[ms.len() / 2])
    };
    // Burn reports some device errors by panicking: they are failures of this figure too.
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(&mut timed)).unwrap_or_else(|panic| {
        Err(panic
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_else(|| "panicked".into()))
    })
}

/// A figure for the report: the number, or `{"error": why}`.
fn figure(value: &Result<f64, String>) -> serde_json::Value {
    match value {
        Ok(v) => json!(v),
        Err(e) => json!({ "error": e }),
    }
}

fn to_f32<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_to_vec::<f32>().unwrap()
}

/// Largest difference of the four outputs, relative to each output's largest magnitude.
fn agreement(a: &MotDetr, b: &MotDetr, da: &Device, db: &Device) -> f32 {
    let flex = Device::flex();
    let input = Tensor::<4>::random([1, 3, 256, 256], Distribution::Default, &flex).into_data();
    let run = |m: &MotDetr, d: &Device| {
        let x = Tensor::<4>::from_data(input.clone(), d);
        let o = m.forward(x.clone(), Some(x));
        [o.logits, o.boxes, o.embeddings, o.id_logits].map(to_f32)
    };
    let (want, got) = (run(a, da), run(b, db));
    want.iter()
        .zip(&got)
        .map(|(w, g)| {
            let scale = w.iter().fold(0f32, |m, x| m.max(x.abs())).max(1e-6);
            let diff = w.iter().zip(g).fold(0f32, |m, (p, q)| {
                let d = (p - q).abs();
                if d.is_nan() { f32::INFINITY } else { m.max(d) }
            });
            diff / scale
        })
        .fold(0f32, f32::max)
}

fn main() {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("gpu_check: {e}");
            std::process::exit(2);
        }
    };
    let probe = std::panic::catch_unwind(|| Device::wgpu_options().init_with_setup());
    let (gpu, setup) = match probe {
        Ok(Ok(found)) => found,
        Ok(Err(e)) => {
            eprintln!("gpu_check: no GPU: wgpu found no adapter ({e})");
            std::process::exit(3);
        }
        Err(_) => {
            eprintln!("gpu_check: no GPU: the wgpu driver panicked while starting");
            std::process::exit(3);
        }
    };
    let info = setup.adapter.get_info();
    let adapter = format!(
        "{} ({:?}, {:?}, driver {} {})",
        info.name, info.backend, info.device_type, info.driver, info.driver_info
    );
    // wgpu's `DeviceType::Cpu`: a software rasteriser such as lavapipe or SwiftShader.
    if format!("{:?}", info.device_type) == "Cpu" && !args.allow_cpu_adapter {
        eprintln!(
            "gpu_check: no GPU: the only adapter is a software one, {adapter} \
             (--allow-cpu-adapter runs on it anyway)"
        );
        std::process::exit(3);
    }
    println!("adapter: {adapter}");

    // Agreement, on the same weights.
    let flex = Device::flex();
    let cfg3 = MotDetrConfig::preset("paper-3d").unwrap();
    let on_flex = cfg3.init(&flex);
    let dir = tempfile::tempdir().expect("a temporary folder");
    save_checkpoint(dir.path(), &on_flex, &cfg3).expect("checkpoint written");
    let (on_gpu, _) = load_checkpoint(dir.path(), &gpu).expect("checkpoint read");
    let rel = agreement(&on_flex, &on_gpu, &flex, &gpu);
    println!("paper-3d forward 256x256, flex vs GPU: {rel:.2e} relative (tolerance 1e-3)");

    // Inference FPS.
    let mut fps = serde_json::Map::new();
    let mut failures = Vec::new();
    for preset in ["paper-3d", "paper-2d"] {
        let model = MotDetrConfig::preset(preset).unwrap().init(&gpu);
        for batch in [1usize, 8] {
            let x = Tensor::<4>::random([batch, 3, 540, 960], Distribution::Default, &gpu);
            let xyz = model.is_3d().then(|| x.clone());
            let ms = median_ms(args.runs, || {
                // Reading the boxes back waits for the GPU's queue.
                let boxes = model.forward(x.clone(), xyz.clone()).boxes;
                boxes
                    .try_into_data()
                    .map(|_| ())
                    .map_err(|e| format!("{e:?}"))
            });
            let name = format!("{preset}_960x540_batch{batch}");
            let f = ms.clone().map(|ms| batch as f64 * 1e3 / ms);
            match &ms {
                Ok(ms) => println!("{name}: {ms:.1} ms, {:.1} FPS", f.clone().unwrap()),
                Err(e) => {
                    println!("{name}: FAILED: {e}");
                    failures.push(name.clone());
                }
            }
            fps.insert(name, figure(&f));
        }
    }

    // One training step, paper-3d at batch 8, 512 x 512.
    let train_device = gpu.clone().autodiff();
    let mut trainer = Trainer::new(
        cfg3.clone().with_dropout(0.0),
        TrainConfig::new(),
        train_device.clone(),
    )
    .expect("paper-3d trainer");
    let rgb = Tensor::<4>::random([8, 3, 512, 512], Distribution::Default, &train_device);
    let targets = (0..8)
        .map(|i| {
            let boxes: Vec<BoxCxcywh> = (0..10)
                .map(|k| {
                    let t = (i * 10 + k) as f64;
                    BoxCxcywh::new(0.1 + 0.08 * k as f64, 0.2 + 0.06 * (t % 10.0), 0.05, 0.06)
                })
                .collect();
            ImageTargets {
                classes: vec![0; boxes.len()],
                ids: (0..boxes.len()).map(|k| Some(k % cfg3.num_ids)).collect(),
                boxes,
                id_classes: None,
            }
        })
        .collect();
    let batch = Batch {
        xyz: Some(rgb.clone()),
        rgb,
        targets,
    };
    let step_ms = median_ms(args.runs.min(5), || {
        trainer.step(&batch).map(|_| ()).map_err(|e| e.to_string())
    });
    match &step_ms {
        Ok(ms) => println!("paper-3d training step batch 8, 512x512: {ms:.0} ms"),
        Err(e) => {
            println!("paper-3d training step batch 8, 512x512: FAILED: {e}");
            failures.push("train_step".into());
        }
    }

    let report = json!({
        "adapter": adapter,
        "agreement_paper3d_256_rel": rel,
        "agreement_ok": rel <= 1e-3,
        "fps": fps,
        "train_step_paper3d_batch8_512_ms": figure(&step_ms),
        "failed": failures,
        "runs": args.runs,
    });
    let text = serde_json::to_string_pretty(&report).unwrap();
    if let Err(e) = write_atomically(&args.out, text.as_bytes()) {
        eprintln!("gpu_check: {e}");
        std::process::exit(1);
    }
    println!("wrote {}", args.out.display());
    if rel > 1e-3 {
        eprintln!("gpu_check: flex and the GPU disagree ({rel:.2e} relative)");
        std::process::exit(1);
    }
    if !failures.is_empty() {
        eprintln!("gpu_check: failed: {}", failures.join(", "));
        std::process::exit(1);
    }
}
