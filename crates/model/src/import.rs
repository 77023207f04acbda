//! ImageNet weights for the backbones from torchvision checkpoints.
//!
//! The paper's backbones start from torchvision's ImageNet ResNet34:
//! <https://download.pytorch.org/models/resnet34-b627a593.pth> (ResNet18:
//! `resnet18-f37072fd.pth`, ResNet50: `resnet50-11ad3fa6.pth`, same folder). Download it
//! yourself (nothing here touches the network); a `.pth` is read with burn-store's
//! `PytorchStore`, a `.safetensors` export of the same `state_dict` with `SafetensorsStore`.
//!
//! Key mapping (torchvision -> this crate), everything else is identical by construction:
//!
//! | torchvision                          | here                                   |
//! |--------------------------------------|----------------------------------------|
//! | `conv1.weight`, `bn1.*`              | same                                   |
//! | `layerK.I.convJ.weight`, `.bnJ.*`    | same (Burn's enum variant segment `Basic` / `Bottleneck` is skipped) |
//! | `layerK.I.downsample.0.weight`       | `layerK.I.downsample.conv.weight`      |
//! | `layerK.I.downsample.1.*`            | `layerK.I.downsample.bn.*`             |
//! | `*.num_batches_tracked`, `fc.*`      | not used                               |
//!
//! Batch-norm tensors keep PyTorch's names (`weight`, `bias`, `running_mean`,
//! `running_var`) because [`crate::frozen_bn::FrozenBatchNorm`] uses them, so no
//! `gamma`/`beta` renaming happens. Every parameter of the backbone must be found in the
//! file (no partial loads): a missing or mis-shaped tensor is an error naming it.

use std::path::Path;

use burn::store::{ModuleSnapshot, PyTorchToBurnAdapter, PytorchStore, SafetensorsStore};

use crate::backbone::ResNet;
use crate::error::ModelError;

/// torchvision's ImageNet ResNet34 (`IMAGENET1K_V1`).
pub const RESNET34_IMAGENET_URL: &str = "https://download.pytorch.org/models/resnet34-b627a593.pth";

/// Regex remappings from torchvision keys to this crate's paths.
pub const KEY_REMAPPING: [(&str, &str); 2] = [
    (r"\.downsample\.0\.", ".downsample.conv."),
    (r"\.downsample\.1\.", ".downsample.bn."),
];

/// What a load did, for logs.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportReport {
    /// Tensors written into the backbone.
    pub applied: usize,
    /// Tensors of the file that the backbone has no place for (`fc.*`, `num_batches_tracked`).
    pub unused: Vec<String>,
}

/// Loads torchvision ResNet weights (`.pth`/`.pt` or `.safetensors`, by extension) into
/// `net`, whose architecture must match the file's.
pub fn load_torchvision_resnet(net: &mut ResNet, path: &Path) -> Result<ImportReport, ModelError> {
    load_pytorch_weights(net, path)
}

/// Loads a PyTorch `state_dict` (`.pth`/`.pt` or `.safetensors`) into any module of this
/// crate whose paths it names after the [`KEY_REMAPPING`] (used for the backbones and, in
/// the tests, for a whole network exported from PyTorch). Linear weights are transposed and
/// LayerNorm `weight`/`bias` become `gamma`/`beta` (burn-store's `PyTorchToBurnAdapter`).
/// Every parameter of `module` must be in the file.
pub fn load_pytorch_weights<M: ModuleSnapshot>(
    module: &mut M,
    path: &Path,
) -> Result<ImportReport, ModelError> {
    let fail = |message: String| ModelError::Weights {
        path: path.to_path_buf(),
        message,
    };
    if !path.is_file() {
        return Err(fail("no such file".into()));
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let result = match ext.as_str() {
        "safetensors" => {
            let mut store = SafetensorsStore::from_file(path)
                .with_from_adapter(PyTorchToBurnAdapter)
                .skip_enum_variants(true)
                .allow_partial(false)
                .validate(true);
            for (from, to) in KEY_REMAPPING {
                store = store.with_key_remapping(from, to);
            }
            module
                .load_from(&mut store)
                .map_err(|e| fail(e.to_string()))?
        }
        "pth" | "pt" => {
            let mut store = PytorchStore::from_file(path)
                .skip_enum_variants(true)
                .allow_partial(false)
                .validate(true);
            for (from, to) in KEY_REMAPPING {
                store = store.with_key_remapping(from, to);
            }
            module
                .load_from(&mut store)
                .map_err(|e| fail(e.to_string()))?
        }
        other => {
            return Err(fail(format!(
                "unknown extension `{other}` (expected .pth, .pt or .safetensors)"
            )));
        }
    };
    if !result.errors.is_empty() || !result.missing.is_empty() {
        return Err(fail(format!("{result}")));
    }
    Ok(ImportReport {
        applied: result.applied.len(),
        unused: result.unused,
    })
}
