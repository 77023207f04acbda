//! One training step on wgpu (feature `gpu`), against flex: the `tiny-3d` network, built on
//! flex and copied to wgpu through the checkpoint format, takes three AdamW steps on the
//! same batch on each device (flex through the training kernels, wgpu through Burn's
//! autodiff); the loss and its parts must agree at every step.
//!
//! Comparing losses, not weights: AdamW's first update is about `lr * sign(g)` for every
//! weight, so a gradient that is zero up to rounding (there are many: ReLU dead zones, the
//! unmatched queries' boxes) may take either sign on either device and move its weight by
//! `2 lr` in one and not the other, without meaning anything. Those weights carry no
//! gradient, so they barely move the next loss; a wrong backward pass or optimiser moves
//! it by its own order. The next step's loss is therefore the checked quantity, with the
//! forward test's tolerance (1e-3 relative, wgpu_smoke.rs): both compute in f32, in
//! different orders, and lavapipe agreed to ~1e-6 there.
//!
//! Its own test binary: it seeds the global flex RNG for a reproducible network, which a
//! test running beside it in the same process would disturb. Skips without an adapter
//! unless `MOTDETR_REQUIRE_WGPU=1` (as wgpu_smoke.rs).
#![cfg(feature = "gpu")]

use std::time::Instant;

use burn::prelude::*;
use motdetr_geometry::BoxCxcywh;
use motdetr_model::checkpoint::{load_checkpoint, save_checkpoint};
use motdetr_model::train::{Batch, TrainConfig, Trainer};
use motdetr_model::{ImageTargets, LossParts, MotDetrConfig};

mod common;
use common::wgpu::{REQUIRE_ENV, required, say, wgpu_device};

const REL_TOL: f64 = 1e-3;
const STEPS: usize = 3;

/// A deterministic `[2, 3, 64, 96]` image (smooth patterns, no RNG).
fn image(phase: f32) -> TensorData {
    let (b, c, h, w) = (2, 3, 64, 96);
    let values: Vec<f32> = (0..b * c * h * w)
        .map(|i| {
            let (x, y, ch) = ((i % w) as f32, ((i / w) % h) as f32, (i / (w * h)) as f32);
            0.5 + 0.5 * (0.11 * x + 0.07 * y * (1.0 + ch) + phase).sin()
        })
        .collect();
    TensorData::new(values, [b, c, h, w])
}

fn batch(device: &Device) -> Batch {
    let target = |boxes: Vec<BoxCxcywh>, ids: Vec<usize>| ImageTargets {
        classes: vec![0; boxes.len()],
        ids: ids.into_iter().map(Some).collect(),
        boxes,
        id_classes: None,
    };
    Batch {
        rgb: Tensor::<4>::from_data(image(0.0), device),
        xyz: Some(Tensor::<4>::from_data(image(1.3), device)),
        targets: vec![
            target(
                vec![
                    BoxCxcywh::new(0.3, 0.4, 0.12, 0.18),
                    BoxCxcywh::new(0.7, 0.6, 0.1, 0.15),
                ],
                vec![0, 1],
            ),
            target(vec![BoxCxcywh::new(0.5, 0.5, 0.15, 0.2)], vec![2]),
        ],
    }
}

fn parts(p: &LossParts) -> [(&'static str, f64); 5] {
    [
        ("total", p.total),
        ("ce", p.ce),
        ("l1", p.l1),
        ("giou", p.giou),
        ("id", p.id),
    ]
}

#[test]
fn tiny_3d_training_steps_agree_between_flex_and_wgpu() {
    let (wgpu, adapter) = match wgpu_device() {
        Ok(found) => found,
        Err(why) => {
            if required() {
                panic!("{REQUIRE_ENV} is set but no wgpu adapter could be created: {why}");
            }
            say(&format!("SKIPPED: no wgpu adapter ({why})"));
            return;
        }
    };
    say(&format!("adapter: {adapter}"));

    // No dropout: the two backends draw their masks differently.
    let cfg = MotDetrConfig::preset("tiny-3d")
        .unwrap()
        .with_num_ids(3)
        .with_dropout(0.0);
    let flex = Device::flex();
    flex.seed(11);
    let initial = cfg.init(&flex);
    let dir = tempfile::tempdir().unwrap();
    save_checkpoint(dir.path(), &initial, &cfg).unwrap();

    let train = TrainConfig::new().with_lr(1e-3);
    let trainer_on = |device: Device| {
        let mut t = Trainer::new(cfg.clone(), train.clone(), device.clone()).unwrap();
        let (model, _) = load_checkpoint(dir.path(), &device).unwrap();
        *t.model_mut() = model.into();
        t
    };
    let (flex, wgpu) = (flex.autodiff(), wgpu.autodiff());
    let mut on_flex = trainer_on(flex.clone());
    let mut on_wgpu = trainer_on(wgpu.clone());
    let (batch_flex, batch_wgpu) = (batch(&flex), batch(&wgpu));

    let mut failures = Vec::new();
    let mut first = f64::NAN;
    for step in 0..STEPS {
        let t = Instant::now();
        let want = on_flex.step(&batch_flex).unwrap();
        if step == 0 {
            first = want.total;
        }
        let flex_s = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let got = on_wgpu.step(&batch_wgpu).unwrap();
        let wgpu_s = t.elapsed().as_secs_f64();
        say(&format!(
            "step {step}: flex {flex_s:.2} s, wgpu {wgpu_s:.1} s (the first compiles the shaders)"
        ));
        for ((name, w), (_, g)) in parts(&want).into_iter().zip(parts(&got)) {
            assert!(w.is_finite(), "step {step} {name}: flex loss not finite");
            let rel = (w - g).abs() / w.abs().max(1e-6);
            say(&format!(
                "step {step} {name}: flex {w:.6}, wgpu {g:.6}, {rel:.2e} relative"
            ));
            if !(rel <= REL_TOL) {
                failures.push(format!(
                    "step {step} {name}: {rel:.3e} relative > {REL_TOL:e}"
                ));
            }
        }
    }
    // The steps trained: the loss moved (a no-op optimiser would agree too).
    let last = on_flex.step(&batch_flex).unwrap();
    assert!(failures.is_empty(), "flex and wgpu disagree: {failures:?}");
    assert!(on_flex.iteration() == STEPS + 1 && on_wgpu.iteration() == STEPS);
    say(&format!(
        "flex loss: {first:.6} first, {:.6} after {STEPS} steps",
        last.total
    ));
    assert!(last.total < first, "{first} -> {}", last.total);
}
