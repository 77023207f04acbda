//! Forward-pass time of the paper-size networks on the CPU (flex backend), batch 1, random
//! weights: MOT-DETR-3D and -2D at 256 x 256 and at the real camera's 960 x 540, plus one
//! training step (forward, backward, AdamW) of MOT-DETR-3D at batch 2, 256 x 256.
//!
//! `cargo bench -p motdetr-model --bench forward`. The PyTorch peer on the same machine is
//! `benches/peers/torch_forward.py` (see its docstring); burn-on-this-machine.md lists
//! PyTorch's figures on a quiet machine.

use burn::prelude::*;
use burn::tensor::Distribution;
use criterion::{Criterion, criterion_group, criterion_main};
use motdetr_geometry::BoxCxcywh;
use motdetr_model::train::{Batch, TrainConfig, Trainer};
use motdetr_model::{ImageTargets, MotDetrConfig};

fn forward(c: &mut Criterion) {
    let device = Device::flex();
    let mut group = c.benchmark_group("forward");
    group.sample_size(10);
    for preset in ["paper-3d", "paper-2d"] {
        let cfg = MotDetrConfig::preset(preset).unwrap();
        let model = cfg.init(&device);
        for (h, w) in [(256, 256), (540, 960)] {
            let rgb = Tensor::<4>::random([1, 3, h, w], Distribution::Default, &device);
            let xyz = model.is_3d().then(|| rgb.clone());
            group.bench_function(format!("{preset}_{w}x{h}"), |b| {
                b.iter(|| {
                    let out = model.forward(rgb.clone(), xyz.clone());
                    // Reading back forces the lazy backend to finish.
                    out.boxes.into_data()
                })
            });
        }
    }
    group.finish();
}

fn train_step(c: &mut Criterion) {
    let device = Device::flex().autodiff();
    let cfg = MotDetrConfig::preset("paper-3d").unwrap();
    let mut trainer = Trainer::new(cfg, TrainConfig::new(), device.clone()).unwrap();
    let rgb = Tensor::<4>::random([2, 3, 256, 256], Distribution::Default, &device);
    let target = ImageTargets {
        boxes: vec![
            BoxCxcywh::new(0.4, 0.4, 0.1, 0.1),
            BoxCxcywh::new(0.7, 0.6, 0.2, 0.1),
        ],
        classes: vec![0, 0],
        ids: vec![Some(3), Some(10)],
    };
    let batch = Batch {
        xyz: Some(rgb.clone()),
        rgb,
        targets: vec![target.clone(), target],
    };
    let mut group = c.benchmark_group("train");
    group.sample_size(10);
    group.bench_function("paper-3d_step_b2_256x256", |b| {
        b.iter(|| trainer.step(&batch).unwrap())
    });
    group.finish();
}

criterion_group!(benches, forward, train_step);
criterion_main!(benches);
