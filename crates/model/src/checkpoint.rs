//! Checkpoints: the weights (Burnpack, `model.bpk`) and the configuration (`config.json`)
//! side by side in one folder, each written atomically.

use std::path::{Path, PathBuf};

use burn::prelude::*;
use burn::store::{BurnpackStore, ModuleSnapshot};

use crate::config::MotDetrConfig;
use crate::error::ModelError;
use crate::motdetr::MotDetr;

/// Weights file inside a checkpoint folder.
pub const WEIGHTS_FILE: &str = "model.bpk";
/// Configuration file inside a checkpoint folder.
pub const CONFIG_FILE: &str = "config.json";

/// Writes `bytes` to `<path>.tmp`, then renames it over `path`.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), ModelError> {
    let tmp = tmp_path(path);
    let io = |source| ModelError::Io {
        path: path.to_path_buf(),
        source,
    };
    std::fs::write(&tmp, bytes).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

fn tmp_path(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".tmp");
    PathBuf::from(s)
}

/// Saves `model` and `config` into `dir` (created if needed).
pub fn save_checkpoint(
    dir: &Path,
    model: &MotDetr,
    config: &MotDetrConfig,
) -> Result<(), ModelError> {
    std::fs::create_dir_all(dir).map_err(|source| ModelError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let weights = dir.join(WEIGHTS_FILE);
    let tmp = tmp_path(&weights);
    let mut store = BurnpackStore::from_file(&tmp)
        .auto_extension(false)
        .overwrite(true);
    model
        .save_into(&mut store)
        .map_err(|e| ModelError::Weights {
            path: tmp.clone(),
            message: e.to_string(),
        })?;
    std::fs::rename(&tmp, &weights).map_err(|source| ModelError::Io {
        path: weights.clone(),
        source,
    })?;
    config.save_json(&dir.join(CONFIG_FILE))
}

/// Loads a checkpoint folder onto `device`.
pub fn load_checkpoint(
    dir: &Path,
    device: &Device,
) -> Result<(MotDetr, MotDetrConfig), ModelError> {
    let config = MotDetrConfig::load_json(&dir.join(CONFIG_FILE))?;
    let weights = dir.join(WEIGHTS_FILE);
    if !weights.is_file() {
        return Err(ModelError::Weights {
            path: weights,
            message: "no such file".into(),
        });
    }
    let mut model = config.init(device);
    let mut store = BurnpackStore::from_file(&weights)
        .auto_extension(false)
        .allow_partial(false);
    let result = model
        .load_from(&mut store)
        .map_err(|e| ModelError::Weights {
            path: weights.clone(),
            message: e.to_string(),
        })?;
    if !result.errors.is_empty() || !result.missing.is_empty() {
        return Err(ModelError::Weights {
            path: weights,
            message: format!("{result}"),
        });
    }
    Ok((model, config))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::loss::matcher::to_f32;

    #[test]
    fn round_trip_keeps_weights_and_config() {
        let device = Device::flex();
        let cfg = MotDetrConfig::preset("tiny-2d").unwrap().with_num_ids(9);
        let model = cfg.init(&device);
        let dir = tempfile::tempdir().unwrap();
        save_checkpoint(dir.path(), &model, &cfg).unwrap();
        assert!(!dir.path().join("model.bpk.tmp").exists());
        let (loaded, cfg2) = load_checkpoint(dir.path(), &device).unwrap();
        assert_eq!(cfg2.num_ids, 9);
        let a = to_f32(model.queries.val());
        let b = to_f32(loaded.queries.val());
        assert_eq!(a, b);
        let a = to_f32(model.rgb_backbone.conv1.weight.val());
        let b = to_f32(loaded.rgb_backbone.conv1.weight.val());
        assert_eq!(a, b);
        // A missing folder is an error naming the file.
        let err = load_checkpoint(&dir.path().join("nope"), &device).unwrap_err();
        assert!(err.to_string().contains("config.json"), "{err}");
    }
}
