//! Against PyTorch: files made by `tests/data/make_reference.py` (committed; no Python at
//! test time). A tiny torchvision-layout ResNet checks the ImageNet-weight import (both
//! `.safetensors` and `.pth`) and the backbone arithmetic; a tiny MOT-DETR-3D exported from
//! PyTorch's `nn.Transformer(norm_first=True)` checks the whole forward pass.

use std::path::PathBuf;

use burn::prelude::*;
use motdetr_model::backbone::{BlockKind, ResNetConfig};
use motdetr_model::import::{load_pytorch_weights, load_torchvision_resnet};
use motdetr_model::params::pytorch_param_count;
use motdetr_model::{InputKind, ModelError, MotDetrConfig};
use serde_json::Value;

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

/// `[1, 3, H, W]`: `0.5 + 0.5 sin(0.37 x + 0.23 y + 1.3 c + phase)` (same as the script).
fn test_image(h: usize, w: usize, phase: f64, device: &Device) -> Tensor<4> {
    let mut v = Vec::with_capacity(3 * h * w);
    for c in 0..3 {
        for y in 0..h {
            for x in 0..w {
                v.push(
                    (0.5 + 0.5 * (0.37 * x as f64 + 0.23 * y as f64 + 1.3 * c as f64 + phase).sin())
                        as f32,
                );
            }
        }
    }
    Tensor::from_data(TensorData::new(v, [1, 3, h, w]), device)
}

fn expected(file: &str) -> Value {
    serde_json::from_str(&std::fs::read_to_string(data(file)).unwrap()).unwrap()
}

fn floats(v: &Value) -> Vec<f32> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap() as f32)
        .collect()
}

fn shape(v: &Value) -> Vec<usize> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap() as usize)
        .collect()
}

fn assert_close(got: Tensor<3>, want: &Value, what: &str, tol: f32) {
    let dims = got.dims().to_vec();
    assert_eq!(dims, shape(&want["shape"]), "{what} shape");
    let got = got.into_data().try_to_vec::<f32>().unwrap();
    let want = floats(&want["values"]);
    let worst = got
        .iter()
        .zip(&want)
        .map(|(a, b)| (a - b).abs() / (1.0 + b.abs()))
        .fold(0f32, f32::max);
    eprintln!("{what}: max relative difference to PyTorch {worst:.2e}");
    assert!(worst < tol, "{what}: max relative difference {worst}");
}

fn tiny_resnet() -> ResNetConfig {
    ResNetConfig::new(BlockKind::Basic, [1, 1, 1, 1]).with_width(4)
}

#[test]
fn torchvision_resnet_import_safetensors_and_pth() {
    let device = Device::flex();
    let want = expected("tiny_resnet_expected.json");
    for file in [
        "tiny_resnet_torchvision.safetensors",
        "tiny_resnet_torchvision.pth",
    ] {
        let mut net = tiny_resnet().init(&device);
        let report = load_torchvision_resnet(&mut net, &data(file)).unwrap();
        // conv1 + bn1 (4) + 4 blocks x (2 conv + 2 x 4 bn) + 3 downsamples x (conv + 4 bn).
        assert_eq!(report.applied, 1 + 4 + 4 * 10 + 3 * 5, "{file}");
        assert!(
            report.unused.iter().any(|k| k.starts_with("fc.")),
            "{file}: {:?}",
            report.unused
        );
        let y = net.forward(test_image(64, 96, 0.0, &device));
        assert_eq!(y.dims().to_vec(), shape(&want["shape"]));
        let got = y.into_data().try_to_vec::<f32>().unwrap();
        let w = floats(&want["output"]);
        let worst = got
            .iter()
            .zip(&w)
            .map(|(a, b)| (a - b).abs() / (1.0 + b.abs()))
            .fold(0f32, f32::max);
        eprintln!("{file}: backbone output, max relative difference to PyTorch {worst:.2e}");
        assert!(worst < 1e-4, "{file}: max relative difference {worst}");
    }
}

#[test]
fn import_errors_name_the_file_and_tensor() {
    let device = Device::flex();
    // Architecture mismatch: width 8 instead of 4.
    let mut wrong = ResNetConfig::new(BlockKind::Basic, [1, 1, 1, 1])
        .with_width(8)
        .init(&device);
    match load_torchvision_resnet(&mut wrong, &data("tiny_resnet_torchvision.safetensors")) {
        Err(ModelError::Weights { path, message }) => {
            assert!(path.ends_with("tiny_resnet_torchvision.safetensors"));
            assert!(message.contains("conv1"), "{message}");
        }
        other => panic!("expected a weights error, got {other:?}"),
    }
    let mut net = tiny_resnet().init(&device);
    assert!(matches!(
        load_torchvision_resnet(&mut net, &data("missing.pth")),
        Err(ModelError::Weights { .. })
    ));
}

fn tiny_reference_config() -> MotDetrConfig {
    MotDetrConfig::new(InputKind::RgbXyz, tiny_resnet(), 16, 2, 64, 2, 6)
        .with_dropout(0.0)
        .with_num_classes(2)
        .with_num_ids(5)
}

#[test]
fn whole_network_matches_pytorch() {
    let device = Device::flex();
    let cfg = tiny_reference_config();
    let mut model = cfg.init(&device);
    // The script prints the same network's count (BatchNorm2d convention).
    assert_eq!(pytorch_param_count(&model), 92_502);
    load_pytorch_weights(&mut model, &data("tiny_motdetr.safetensors")).unwrap();
    let out = model.forward(
        test_image(64, 96, 0.0, &device),
        Some(test_image(64, 96, 0.7, &device)),
    );
    let want = expected("tiny_motdetr_expected.json");
    assert_close(out.logits, &want["logits"], "logits", 1e-4);
    assert_close(out.boxes, &want["boxes"], "boxes", 1e-4);
    assert_close(out.embeddings, &want["embeddings"], "embeddings", 1e-4);
    assert_close(out.id_logits, &want["id_logits"], "id_logits", 1e-4);
}
