//! The overfitting check: a very small FairMOT trained with Burn's AdamW on two synthetic
//! 64 x 64 images finds its boxes again. It exercises the whole training path (targets,
//! every loss term, the backward pass through heads, neck and backbone, the uncertainty
//! weights) and decoding; seeded network, fixed images and plain AdamW, so the same on
//! every run.

use burn::optim::{AdamWConfig, GradientsParams};
use burn::prelude::*;
use motdetr_geometry::{BoxXywh, iou_xyxy};

use super::target::{FairMotImage, FairMotTargets, MAX_OBJECTS};
use super::{DecodeConfig, FairMotConfig, FairMotLossConfig, decode};
use crate::backbone::{BlockKind, ResNetConfig};

const SIDE: usize = 64;
const STEPS: usize = 200;
const LR: f64 = 2e-3;

/// Two images of two boxes each, solid red or blue on a grey, slightly textured ground.
fn scenes() -> (Vec<f32>, Vec<FairMotImage>) {
    let objects = [
        [
            (BoxXywh::new(8.0, 10.0, 20.0, 16.0), 0),
            (BoxXywh::new(36.0, 30.0, 18.0, 24.0), 1),
        ],
        [
            (BoxXywh::new(22.0, 20.0, 24.0, 22.0), 2),
            (BoxXywh::new(4.0, 44.0, 14.0, 14.0), 3),
        ],
    ];
    let colours = [[1.0f32, 0.2, 0.1], [0.1, 0.4, 1.0]];
    let mut pixels = Vec::with_capacity(2 * 3 * SIDE * SIDE);
    let mut images = Vec::new();
    for scene in &objects {
        for c in 0..3 {
            for y in 0..SIDE {
                for x in 0..SIDE {
                    let inside = scene.iter().position(|(b, _)| {
                        (x as f64) >= b.x
                            && (x as f64) < b.x + b.w
                            && (y as f64) >= b.y
                            && (y as f64) < b.y + b.h
                    });
                    pixels.push(match inside {
                        Some(k) => colours[k][c],
                        None => 0.4 + 0.05 * (((x * 7 + y * 13 + c * 5) % 11) as f32 / 11.0),
                    });
                }
            }
        }
        images.push(FairMotImage {
            boxes: scene.iter().map(|(b, _)| *b).collect(),
            ids: scene.iter().map(|(_, id)| Some(*id)).collect(),
        });
    }
    (pixels, images)
}

#[test]
fn overfits_two_images_and_decodes_their_boxes() {
    let device = Device::flex().autodiff();
    let cfg = FairMotConfig::new(
        ResNetConfig::new(BlockKind::Basic, [1, 1, 1, 1]).with_width(8),
        // Neck and head widths above 16: Burn computes a convolution's weight gradient as
        // a convolution with the batch as input channels, and burn-flex sends one with at
        // most 4 input and 16 output channels to its slow small-channel kernel.
        [32, 24, 20],
        24,
    )
    .with_reid_dim(16)
    .with_num_ids(4);
    cfg.validate().unwrap();
    let mut model = cfg.init_seeded(&device, 21);
    let (pixels, images) = scenes();
    let rgb = Tensor::<4>::from_data(TensorData::new(pixels, [2, 3, SIDE, SIDE]), &device);
    let targets = FairMotTargets::new(&images, [SIDE, SIDE], MAX_OBJECTS).unwrap();
    let loss_cfg = FairMotLossConfig::new();
    let mut optim = AdamWConfig::new().init();
    let mut first = None;
    let mut last = None;
    for step in 0..STEPS {
        let out = model.forward(rgb.clone());
        let loss = loss_cfg.compute(&model, &out, &targets).unwrap();
        assert!(loss.parts.total.is_finite(), "{:?}", loss.parts);
        first.get_or_insert(loss.parts);
        last = Some(loss.parts);
        let grads = GradientsParams::from_grads(loss.total.backward(), &model);
        // Linear decay to 0: the last steps settle instead of oscillating around the fit.
        let lr = LR * (1.0 - step as f64 / STEPS as f64);
        model = optim.step(lr, model, grads);
    }
    let (first, last) = (first.unwrap(), last.unwrap());
    eprintln!("first {first:?}\nlast  {last:?}");
    assert!(last.heatmap < 0.25 * first.heatmap, "{first:?} -> {last:?}");
    assert!(last.id < first.id);

    let valid = model.valid();
    let out = valid.forward(rgb.inner());
    let dets = decode(&out, &DecodeConfig::new());
    for (i, image) in images.iter().enumerate() {
        eprintln!(
            "image {i}: {:?}",
            dets[i]
                .iter()
                .map(|d| (d.bbox, d.score))
                .collect::<Vec<_>>()
        );
        for b in &image.boxes {
            let best = dets[i]
                .iter()
                .map(|d| iou_xyxy(d.bbox, b.to_xyxy()))
                .fold(0.0, f64::max);
            assert!(best > 0.5, "image {i}: box {b:?} best IoU {best}");
        }
        assert_eq!(dets[i].len(), image.boxes.len(), "image {i}");
    }
}
