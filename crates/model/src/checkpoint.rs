//! Checkpoints: the weights (Burnpack, `model.bpk`) and the configuration (`config.json`)
//! side by side in one folder, each written atomically, with the weights' SHA-256 in
//! `checksums.sha256` (the `sha256sum` format, so `sha256sum -c checksums.sha256` checks a
//! folder by hand too).
//!
//! Why a checksum: Burnpack checks the file's structure and length, not its bytes, so a
//! file damaged in place (a bad disk, a partial copy over an old file) loaded silently
//! with other weights. Every file listed in `checksums.sha256` is verified on load, and a
//! mismatch is an error naming the file. A training checkpoint lists its optimizer state
//! too ([`record_checksums`]). Checkpoints written before checksums (no such file) still
//! load, with a warning.

use std::path::{Path, PathBuf};

use burn::prelude::*;
use burn::store::{BurnpackStore, ModuleSnapshot};
use sha2::{Digest, Sha256};

use crate::config::MotDetrConfig;
use crate::error::ModelError;
use crate::motdetr::MotDetr;
use crate::network::{Network, NetworkConfig};

/// Weights file inside a checkpoint folder.
pub const WEIGHTS_FILE: &str = "model.bpk";
/// Configuration file inside a checkpoint folder.
pub const CONFIG_FILE: &str = "config.json";
/// SHA-256 of the folder's binary files, one `<hex>  <name>` line each.
pub const CHECKSUMS_FILE: &str = "checksums.sha256";

/// The lowercase hex SHA-256 of `bytes`.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// `dir/checksums.sha256` as (file name, hex digest) in file order; `None` when the folder
/// has none (a checkpoint written before checksums).
pub fn read_checksums(dir: &Path) -> Result<Option<Vec<(String, String)>>, ModelError> {
    let path = dir.join(CHECKSUMS_FILE);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(source) => return Err(ModelError::Io { path, source }),
    };
    let mut entries = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        // `sha256sum` writes `<hex>  <name>` (text mode) or `<hex> *<name>` (binary).
        let parsed = line.split_once(' ').and_then(|(hex, name)| {
            let name = name.strip_prefix([' ', '*'])?;
            let ok = hex.len() == 64 && hex.bytes().all(|c| c.is_ascii_hexdigit());
            (ok && !name.is_empty()).then(|| (name.to_string(), hex.to_ascii_lowercase()))
        });
        match parsed {
            Some(entry) => entries.push(entry),
            None => {
                return Err(ModelError::Weights {
                    path,
                    message: format!(
                        "line {}: expected `<64 hex digits>  <file name>`, found {line:?}",
                        i + 1
                    ),
                });
            }
        }
    }
    // Every checkpoint lists at least its weights: an empty file is a damaged one (a write
    // lost to a power cut), and must not turn the verification off.
    if entries.is_empty() {
        return Err(ModelError::Weights {
            path,
            message: "lists no file: damaged (a checkpoint lists at least its weights); \
                      restore the checkpoint from a copy or retrain"
                .into(),
        });
    }
    Ok(Some(entries))
}

/// Records the SHA-256 of `names` (files in `dir`, read back from disk) in
/// `dir/checksums.sha256`, replacing their earlier lines and keeping the others; the file is
/// written atomically.
pub fn record_checksums(dir: &Path, names: &[&str]) -> Result<(), ModelError> {
    let mut entries = read_checksums(dir)?.unwrap_or_default();
    for name in names {
        let path = dir.join(name);
        let bytes = std::fs::read(&path).map_err(|source| ModelError::Io { path, source })?;
        let hex = sha256_hex(&bytes);
        entries.retain(|(n, _)| n != name);
        entries.push((name.to_string(), hex));
    }
    write_checksums(dir, &entries)
}

fn write_checksums(dir: &Path, entries: &[(String, String)]) -> Result<(), ModelError> {
    let text: String = entries
        .iter()
        .map(|(name, hex)| format!("{hex}  {name}\n"))
        .collect();
    write_atomically(&dir.join(CHECKSUMS_FILE), text.as_bytes())
}

/// Checks `bytes`, the contents of `dir/name`, against the folder's checksums file.
/// `Ok(true)`: listed and equal; `Ok(false)`: not listed, or no checksums file (an older
/// checkpoint); a different digest is an error naming the file.
pub fn verify_checksum(dir: &Path, name: &str, bytes: &[u8]) -> Result<bool, ModelError> {
    let Some(entries) = read_checksums(dir)? else {
        return Ok(false);
    };
    let Some((_, want)) = entries.iter().find(|(n, _)| n == name) else {
        return Ok(false);
    };
    let got = sha256_hex(bytes);
    if &got != want {
        return Err(ModelError::Weights {
            path: dir.join(name),
            message: format!(
                "damaged: its SHA-256 is {got}, but {CHECKSUMS_FILE} written with it says \
                 {want}; restore the file from a copy or retrain"
            ),
        });
    }
    Ok(true)
}

/// Writes `bytes` to `<path>.tmp`, then renames it over `path`. On error the temporary
/// file is removed, so a full disk leaves no partial file beside the complete ones.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), ModelError> {
    let tmp = tmp_path(path);
    let written = std::fs::write(&tmp, bytes).and_then(|()| std::fs::rename(&tmp, path));
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written.map_err(|source| ModelError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Flushes every file of `dir`, then the folder itself, to disk (`fsync`). A checkpoint
/// folder is synced before it is swapped in, and its parent after, so that a power cut
/// never leaves a truncated checkpoint once the previous one has been removed.
pub(crate) fn sync_folder(dir: &Path) -> Result<(), ModelError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| ModelError::Io { path, source }
    };
    for entry in std::fs::read_dir(dir).map_err(io(dir))? {
        let path = entry.map_err(io(dir))?.path();
        if path.is_file() {
            std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .open(&path)
                .and_then(|f| f.sync_all())
                .map_err(io(&path))?;
        }
    }
    sync_dir(dir)
}

/// `fsync` of a folder, so that its renames reach the disk. Unix only: elsewhere a folder
/// cannot be opened as a file (and the platforms' renames are journaled with the metadata).
pub(crate) fn sync_dir(dir: &Path) -> Result<(), ModelError> {
    #[cfg(unix)]
    std::fs::File::open(dir)
        .and_then(|f| f.sync_all())
        .map_err(|source| ModelError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
    Ok(())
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
    save_weights(dir, model)?;
    config.save_json(&dir.join(CONFIG_FILE))
}

/// Saves either network and its config (which records the kind) into `dir`.
pub fn save_network(dir: &Path, model: &Network, config: &NetworkConfig) -> Result<(), ModelError> {
    // The inner module, not the enum: the weights file keeps MOT-DETR's tensor names.
    match model {
        Network::MotDetr(m) => save_weights(dir, m)?,
        Network::FairMot(m) => save_weights(dir, m)?,
    }
    config.save_json(&dir.join(CONFIG_FILE))
}

/// `model.bpk` and its checksum line.
fn save_weights<M: ModuleSnapshot>(dir: &Path, model: &M) -> Result<(), ModelError> {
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
    let bytes = std::fs::read(&tmp).map_err(|source| ModelError::Io {
        path: tmp.clone(),
        source,
    })?;
    let digest = sha256_hex(&bytes);
    drop(bytes);
    // The old weights' checksum goes before the new weights arrive: a save killed between
    // the two renames leaves complete weights without a checksum (loaded with a warning),
    // never a checksum that condemns good weights.
    let mut entries = read_checksums(dir)?.unwrap_or_default();
    entries.retain(|(n, _)| n != WEIGHTS_FILE);
    let sums = dir.join(CHECKSUMS_FILE);
    if sums.exists() {
        std::fs::remove_file(&sums).map_err(|source| ModelError::Io {
            path: sums.clone(),
            source,
        })?;
    }
    std::fs::rename(&tmp, &weights).map_err(|source| ModelError::Io {
        path: weights.clone(),
        source,
    })?;
    entries.insert(0, (WEIGHTS_FILE.to_string(), digest));
    write_checksums(dir, &entries)
}

/// Loads a MOT-DETR checkpoint folder onto `device`; a FairMOT one is an error naming its
/// `config.json` ([`ModelError::NetworkKind`]).
pub fn load_checkpoint(
    dir: &Path,
    device: &Device,
) -> Result<(MotDetr, MotDetrConfig), ModelError> {
    let config = MotDetrConfig::load_json(&dir.join(CONFIG_FILE))?;
    let mut model = config.init(device);
    load_weights(dir, &mut model)?;
    Ok((model, config))
}

/// Loads a checkpoint folder of either network onto `device`, as its `config.json` says.
pub fn load_network(dir: &Path, device: &Device) -> Result<(Network, NetworkConfig), ModelError> {
    let config = NetworkConfig::load_json(&dir.join(CONFIG_FILE))?;
    let model = match &config {
        NetworkConfig::MotDetr(c) => {
            let mut m = c.init(device);
            load_weights(dir, &mut m)?;
            Network::MotDetr(m)
        }
        NetworkConfig::FairMot(c) => {
            let mut m = c.init(device);
            load_weights(dir, &mut m)?;
            Network::FairMot(m)
        }
    };
    Ok((model, config))
}

/// Reads `dir/model.bpk` (checksum verified) into `model`, every tensor required.
fn load_weights<M: ModuleSnapshot>(dir: &Path, model: &mut M) -> Result<(), ModelError> {
    let weights = dir.join(WEIGHTS_FILE);
    if !weights.is_file() {
        return Err(ModelError::Weights {
            path: weights,
            message: "no such file".into(),
        });
    }
    let bytes = std::fs::read(&weights).map_err(|source| ModelError::Io {
        path: weights.clone(),
        source,
    })?;
    if !verify_checksum(dir, WEIGHTS_FILE, &bytes)? {
        eprintln!(
            "warning: {} has no checksum in {CHECKSUMS_FILE} (written before checkpoints \
             had one): loaded unverified",
            weights.display()
        );
    }
    let mut store = BurnpackStore::from_bytes(Some(burn::tensor::Bytes::from_bytes_vec(bytes)))
        .allow_partial(false);
    let result = model
        .load_from(&mut store)
        .map_err(|e| ModelError::Weights {
            path: weights.clone(),
            message: e.to_string(),
        })?;
    // `unused`: tensors the config has no place for (say, weights of a deeper network than
    // config.json describes); loading the rest would be a different network, silently.
    if !result.errors.is_empty() || !result.missing.is_empty() || !result.unused.is_empty() {
        return Err(ModelError::Weights {
            path: weights,
            message: format!("{result}"),
        });
    }
    Ok(())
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

    /// The weights' SHA-256 is written with them; bytes damaged in place (same length, so
    /// Burnpack's own checks pass) are refused naming the file, and a malformed checksums
    /// file names its line.
    #[test]
    fn damaged_weights_do_not_load() {
        let device = Device::flex();
        let cfg = MotDetrConfig::preset("tiny-2d").unwrap().with_num_ids(9);
        let model = cfg.init(&device);
        let dir = tempfile::tempdir().unwrap();
        save_checkpoint(dir.path(), &model, &cfg).unwrap();
        let weights = dir.path().join(WEIGHTS_FILE);
        let good = std::fs::read(&weights).unwrap();
        let sums = read_checksums(dir.path()).unwrap().unwrap();
        assert_eq!(sums, [(WEIGHTS_FILE.to_string(), sha256_hex(&good))]);
        // Saving again into the same folder keeps one line per file.
        save_checkpoint(dir.path(), &model, &cfg).unwrap();
        assert_eq!(read_checksums(dir.path()).unwrap().unwrap().len(), 1);

        let mut bad = good.clone();
        let at = bad.len() - 8192;
        bad[at..at + 4096].fill(0xFF);
        std::fs::write(&weights, &bad).unwrap();
        let err = load_checkpoint(dir.path(), &device)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("model.bpk") && err.contains("damaged"),
            "{err}"
        );

        std::fs::write(&weights, &good).unwrap();
        std::fs::write(dir.path().join(CHECKSUMS_FILE), "nothex  model.bpk\n").unwrap();
        let err = load_checkpoint(dir.path(), &device)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains(CHECKSUMS_FILE) && err.contains("line 1"),
            "{err}"
        );
        // `sha256sum`'s binary-mode marker and upper-case digits are read too.
        let line = format!("{} *model.bpk\n", sha256_hex(&good).to_uppercase());
        std::fs::write(dir.path().join(CHECKSUMS_FILE), line).unwrap();
        load_checkpoint(dir.path(), &device).unwrap();
        // An empty checksums file (a write lost to a power cut) is damage, not "no checksum".
        std::fs::write(dir.path().join(CHECKSUMS_FILE), "").unwrap();
        let err = load_checkpoint(dir.path(), &device)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains(CHECKSUMS_FILE) && err.contains("lists no file"),
            "{err}"
        );
    }

    /// Weights of a bigger network than config.json describes are refused (loading the
    /// tensors it has room for would be another network, silently), and so is a bad value
    /// in config.json, naming the file.
    #[test]
    fn weights_and_config_must_describe_one_network() {
        let device = Device::flex();
        let cfg = MotDetrConfig::preset("tiny-2d").unwrap().with_num_ids(9);
        assert!(cfg.layers > 1);
        let dir = tempfile::tempdir().unwrap();
        save_checkpoint(dir.path(), &cfg.init(&device), &cfg).unwrap();
        let config = dir.path().join(CONFIG_FILE);
        let mut json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&config).unwrap()).unwrap();
        json["layers"] = (cfg.layers - 1).into();
        std::fs::write(&config, json.to_string()).unwrap();
        let err = load_checkpoint(dir.path(), &device)
            .unwrap_err()
            .to_string();
        assert!(err.contains("model.bpk"), "{err}");
        json["layers"] = 0.into();
        std::fs::write(&config, json.to_string()).unwrap();
        let err = load_checkpoint(dir.path(), &device)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("config.json") && err.contains("layers"),
            "{err}"
        );
    }

    /// A write that fails leaves no temporary file behind.
    #[test]
    fn a_failed_write_leaves_no_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        // The rename fails: the target is a non-empty folder.
        let target = dir.path().join("x");
        std::fs::create_dir_all(target.join("inside")).unwrap();
        assert!(write_atomically(&target, b"bytes").is_err());
        assert!(!dir.path().join("x.tmp").exists());
        write_atomically(&dir.path().join("y"), b"ok").unwrap();
        assert_eq!(std::fs::read(dir.path().join("y")).unwrap(), b"ok");
    }

    /// Checkpoints written before checksums still load: the committed demo checkpoint's
    /// files without its checksums file (as it was shipped before them); and with it, the
    /// shipped checkpoint verifies.
    #[test]
    fn a_checkpoint_without_checksums_still_loads() {
        let demo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/tiny-3d");
        assert!(
            read_checksums(&demo).unwrap().is_some(),
            "the demo checkpoint lists its digest"
        );
        let (_, cfg) = load_checkpoint(&demo, &Device::flex()).unwrap();
        assert!(cfg.num_ids > 0);
        let old = tempfile::tempdir().unwrap();
        for f in ["config.json", "best.json", "model.bpk"] {
            std::fs::copy(demo.join(f), old.path().join(f)).unwrap();
        }
        assert!(read_checksums(old.path()).unwrap().is_none());
        let (_, cfg) = load_checkpoint(old.path(), &Device::flex()).unwrap();
        assert!(cfg.num_ids > 0);
    }
}
