//! wgpu smoke test (feature `gpu`): the `tiny-3d` network, built with a fixed seed on flex,
//! is saved as a checkpoint, loaded onto a wgpu device and run on the same seeded input; the
//! four outputs must agree with flex's.
//!
//! Without a GPU this runs on Mesa's software Vulkan driver (lavapipe,
//! `apt-get install mesa-vulkan-drivers libvulkan1`), which wgpu picks by itself; CI does
//! that (`.ci/run`). When no wgpu adapter can be created the test prints why and passes
//! (skips), unless `MOTDETR_REQUIRE_WGPU=1` is set, in which case it fails.
//!
//! Tolerance: 1e-3 of each output's largest magnitude. Both backends compute in f32 but in
//! different orders (tiled GPU matmul / convolution kernels, fused element-wise kernels,
//! the shader's own `exp` / `erf`); through ~20 layers that drifts by ~1e-7 relative on
//! lavapipe and can reach ~1e-5..1e-4 on real GPUs with fast-math drivers. A wrong kernel,
//! layout or weight copy gives errors of order 1, so 1e-3 still catches every real bug.
#![cfg(feature = "gpu")]

use std::time::Instant;

use burn::prelude::*;
use burn::tensor::Distribution;
use motdetr_model::checkpoint::{load_checkpoint, save_checkpoint};
use motdetr_model::{MotDetr, MotDetrConfig};

const REL_TOL: f32 = 1e-3;

mod common;
use common::wgpu::{REQUIRE_ENV, required, say, wgpu_device};

fn to_f32<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_to_vec::<f32>().unwrap()
}

/// `[logits, boxes, embeddings, id_logits]` as flat f32 vectors.
fn forward(model: &MotDetr, rgb: &TensorData, xyz: &TensorData, device: &Device) -> [Vec<f32>; 4] {
    let rgb = Tensor::<4>::from_data(rgb.clone(), device);
    let xyz = Tensor::<4>::from_data(xyz.clone(), device);
    let o = model.forward(rgb, Some(xyz));
    [
        to_f32(o.logits),
        to_f32(o.boxes),
        to_f32(o.embeddings),
        to_f32(o.id_logits),
    ]
}

#[test]
fn tiny_3d_forward_agrees_between_flex_and_wgpu() {
    let (wgpu, adapter) = match wgpu_device() {
        Ok(found) => found,
        Err(why) => {
            if required() {
                panic!("{REQUIRE_ENV} is set but no wgpu adapter could be created: {why}");
            }
            say(&format!(
                "SKIPPED: no wgpu adapter ({why}). Install a Vulkan driver (without a GPU: \
                 `apt-get install mesa-vulkan-drivers libvulkan1`) or set {REQUIRE_ENV}=1 to \
                 make this a failure."
            ));
            return;
        }
    };
    say(&format!("adapter: {adapter}"));

    // The network and the input, seeded on flex.
    let flex = Device::flex();
    flex.seed(42);
    let cfg = MotDetrConfig::preset("tiny-3d").unwrap().with_num_ids(5);
    let model_flex = cfg.init(&flex);
    let input = |device: &Device| {
        Tensor::<4>::random([1, 3, 64, 96], Distribution::Uniform(0.0, 1.0), device).into_data()
    };
    let rgb = input(&flex);
    let xyz = input(&flex);

    // The same weights on wgpu, through the crate's checkpoint format.
    let dir = tempfile::tempdir().unwrap();
    save_checkpoint(dir.path(), &model_flex, &cfg).unwrap();
    let (model_wgpu, _) = load_checkpoint(dir.path(), &wgpu).unwrap();

    let t = Instant::now();
    let want = forward(&model_flex, &rgb, &xyz, &flex);
    let flex_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let got = forward(&model_wgpu, &rgb, &xyz, &wgpu);
    let cold_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let again = forward(&model_wgpu, &rgb, &xyz, &wgpu);
    let warm_s = t.elapsed().as_secs_f64();
    say(&format!(
        "forward 1x3x64x96: flex {flex_s:.3} s, wgpu first (compile + autotune) {cold_s:.1} s, \
         wgpu second {warm_s:.3} s"
    ));

    // The second wgpu run is checked too: autotune may have switched kernels after the first.
    let names = ["logits", "boxes", "embeddings", "id_logits"];
    let mut failures = Vec::new();
    for (i, name) in names.iter().enumerate() {
        let w = &want[i];
        assert!(
            w.iter().all(|x| x.is_finite()),
            "{name}: flex output not finite"
        );
        let scale = w.iter().fold(0f32, |m, x| m.max(x.abs())).max(1e-6);
        for (run, g) in [("first", &got[i]), ("second", &again[i])] {
            assert_eq!(w.len(), g.len(), "{name}: length");
            // NaN on wgpu counts as an infinite difference.
            let diff = w.iter().zip(g).fold(0f32, |m, (p, q)| {
                let d = (p - q).abs();
                if d.is_nan() { f32::INFINITY } else { m.max(d) }
            });
            let rel = diff / scale;
            say(&format!(
                "{name} ({run} wgpu run): {} values, max |flex| {scale:.3e}, \
                 max |flex - wgpu| {diff:.3e} ({rel:.3e} relative)",
                w.len()
            ));
            if rel > REL_TOL {
                failures.push(format!(
                    "{name} ({run} run): {rel:.3e} relative > {REL_TOL:e}"
                ));
            }
        }
    }
    assert!(failures.is_empty(), "flex and wgpu disagree: {failures:?}");
}
