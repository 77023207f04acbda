//! Which network a checkpoint, a run or a trainer holds: MOT-DETR or FairMOT.
//!
//! One training loop ([`crate::fit`]), one trainer ([`crate::train::Trainer`]), one checkpoint
//! format and one detector ([`crate::Detector`]) serve both: they hold a [`Network`] and a
//! [`NetworkConfig`] and dispatch on the variant where the two differ (forward pass, loss,
//! decoding).
//!
//! A `config.json` (checkpoint) or `run.json`'s `model` records the kind: FairMOT's has
//! `"network": "fairmot"` beside its fields; MOT-DETR's has no such key, so every checkpoint
//! and run written before FairMOT reads as it did (`"network": "motdetr"` is read too).
//! Loading a file as the other network is an error naming the file and both kinds
//! ([`ModelError::NetworkKind`]), never a missing-field error or a panic.

use std::path::Path;

use burn::module::{Module, ParamId, list_param_ids};
use burn::prelude::*;
use serde::{Deserialize, Serialize};

use crate::config::{InputKind, MotDetrConfig};
use crate::error::ModelError;
use crate::fairmot::{FairMot, FairMotConfig};
use crate::motdetr::MotDetr;

/// The key of a config JSON that names its network.
pub const NETWORK_FIELD: &str = "network";

/// The two networks (default: MOT-DETR, what a file written before FairMOT holds).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum NetworkKind {
    #[default]
    #[serde(rename = "motdetr")]
    MotDetr,
    #[serde(rename = "fairmot")]
    FairMot,
}

impl NetworkKind {
    /// `MOT-DETR` / `FairMOT`, as the paper names them.
    pub fn name(self) -> &'static str {
        match self {
            Self::MotDetr => "MOT-DETR",
            Self::FairMot => "FairMOT",
        }
    }

    /// The value of [`NETWORK_FIELD`]: `motdetr` / `fairmot`.
    pub fn tag(self) -> &'static str {
        match self {
            Self::MotDetr => "motdetr",
            Self::FairMot => "fairmot",
        }
    }

    /// The kind a config JSON records (absent: MOT-DETR), with the key removed so that the
    /// rest is the network's own config.
    pub fn take_from(config: &mut serde_json::Value) -> Result<Self, String> {
        let Some(obj) = config.as_object_mut() else {
            return Ok(Self::MotDetr);
        };
        match obj.remove(NETWORK_FIELD) {
            None => Ok(Self::MotDetr),
            Some(v) => match v.as_str() {
                Some("motdetr") => Ok(Self::MotDetr),
                Some("fairmot") => Ok(Self::FairMot),
                _ => Err(format!(
                    "`{NETWORK_FIELD}` is {v}, not \"motdetr\" or \"fairmot\""
                )),
            },
        }
    }
}

impl std::fmt::Display for NetworkKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Removes [`NETWORK_FIELD`] from a config JSON read from `path`, refusing one of another
/// network than `expected`.
pub(crate) fn expect_kind(
    config: &mut serde_json::Value,
    expected: NetworkKind,
    path: &Path,
) -> Result<(), ModelError> {
    let found = NetworkKind::take_from(config).map_err(|message| ModelError::Input {
        what: path.display().to_string(),
        message,
    })?;
    if found != expected {
        return Err(ModelError::NetworkKind {
            path: path.to_path_buf(),
            found,
            expected,
        });
    }
    Ok(())
}

/// A network's configuration.
#[derive(Debug, Clone)]
pub enum NetworkConfig {
    MotDetr(MotDetrConfig),
    FairMot(FairMotConfig),
}

impl From<MotDetrConfig> for NetworkConfig {
    fn from(c: MotDetrConfig) -> Self {
        Self::MotDetr(c)
    }
}

impl From<FairMotConfig> for NetworkConfig {
    fn from(c: FairMotConfig) -> Self {
        Self::FairMot(c)
    }
}

impl NetworkConfig {
    /// A named preset of either network (`tiny-3d`, ..., `fairmot-tiny`, `fairmot-34`).
    pub fn preset(name: &str) -> Result<Self, ModelError> {
        if crate::fairmot::FAIRMOT_PRESETS.contains(&name) {
            return FairMotConfig::preset(name).map(Self::FairMot);
        }
        MotDetrConfig::preset(name)
            .map(Self::MotDetr)
            .map_err(|_| ModelError::UnknownPreset {
                name: name.to_string(),
                known: crate::PRESETS
                    .iter()
                    .chain(&crate::fairmot::FAIRMOT_PRESETS)
                    .copied()
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    pub fn kind(&self) -> NetworkKind {
        match self {
            Self::MotDetr(_) => NetworkKind::MotDetr,
            Self::FairMot(_) => NetworkKind::FairMot,
        }
    }

    /// The MOT-DETR config, `None` for FairMOT.
    pub fn as_motdetr(&self) -> Option<&MotDetrConfig> {
        match self {
            Self::MotDetr(c) => Some(c),
            Self::FairMot(_) => None,
        }
    }

    /// What the network reads: FairMOT is a 2D network.
    pub fn input(&self) -> InputKind {
        match self {
            Self::MotDetr(c) => c.input,
            Self::FairMot(_) => InputKind::Rgb,
        }
    }

    /// Size of the identity classifier.
    pub fn num_ids(&self) -> usize {
        match self {
            Self::MotDetr(c) => c.num_ids,
            Self::FairMot(c) => c.num_ids,
        }
    }

    /// The smallest identity classifier the network takes (FairMOT's `emb_scale` needs 3).
    pub fn min_num_ids(&self) -> usize {
        match self {
            Self::MotDetr(_) => 1,
            Self::FairMot(_) => 3,
        }
    }

    /// Sets the identity classifier's size (a run's identity count).
    pub fn set_num_ids(&mut self, n: usize) {
        match self {
            Self::MotDetr(c) => c.num_ids = n,
            Self::FairMot(c) => c.num_ids = n,
        }
    }

    /// The checks of each network's `validate`.
    pub fn validate(&self) -> Result<(), ModelError> {
        match self {
            Self::MotDetr(c) => c.validate(),
            Self::FairMot(c) => c.validate(),
        }
    }

    /// The network, every weight drawn (see each config's `init`).
    pub fn init(&self, device: &Device) -> Network {
        match self {
            Self::MotDetr(c) => Network::MotDetr(c.init(device)),
            Self::FairMot(c) => Network::FairMot(c.init(device)),
        }
    }

    /// The JSON of `config.json` / `run.json`'s `model` (see the module docs).
    pub fn to_value(&self) -> serde_json::Value {
        match self {
            Self::MotDetr(c) => serde_json::to_value(c),
            Self::FairMot(c) => serde_json::to_value(c).map(|mut v| {
                if let Some(obj) = v.as_object_mut() {
                    obj.insert(NETWORK_FIELD.into(), NetworkKind::FairMot.tag().into());
                }
                v
            }),
        }
        .expect("a config serialises")
    }

    /// Reads a `config.json` of either network.
    pub fn load_json(path: &Path) -> Result<Self, ModelError> {
        let value = read_value(path)?;
        let mut peek = value.clone();
        let kind = NetworkKind::take_from(&mut peek).map_err(|message| ModelError::Input {
            what: path.display().to_string(),
            message,
        })?;
        match kind {
            NetworkKind::MotDetr => MotDetrConfig::load_json(path).map(Self::MotDetr),
            NetworkKind::FairMot => FairMotConfig::load_json(path).map(Self::FairMot),
        }
    }

    /// Writes `config.json` atomically.
    pub fn save_json(&self, path: &Path) -> Result<(), ModelError> {
        match self {
            Self::MotDetr(c) => c.save_json(path),
            Self::FairMot(c) => c.save_json(path),
        }
    }
}

/// `path` as a JSON value (errors name the file).
pub(crate) fn read_value(path: &Path) -> Result<serde_json::Value, ModelError> {
    crate::fit::read_json(path)
}

impl Serialize for NetworkConfig {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            // As before FairMOT, field for field and in order.
            Self::MotDetr(c) => c.serialize(s),
            Self::FairMot(_) => self.to_value().serialize(s),
        }
    }
}

impl<'de> Deserialize<'de> for NetworkConfig {
    /// MOT-DETR's with its older files' fields migrated and filled
    /// ([`crate::config::deserialize_filled`]); FairMOT's as written.
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let mut value = serde_json::Value::deserialize(d)?;
        match NetworkKind::take_from(&mut value).map_err(D::Error::custom)? {
            NetworkKind::MotDetr => crate::config::deserialize_filled(value)
                .map(Self::MotDetr)
                .map_err(D::Error::custom),
            NetworkKind::FairMot => FairMotConfig::from_value(value)
                .map(Self::FairMot)
                .map_err(D::Error::custom),
        }
    }
}

impl FairMotConfig {
    /// Reads a FairMOT `config.json` (see the module docs); a MOT-DETR one is refused, and
    /// so is an unknown (misspelled) field, naming it and the file, as MOT-DETR's.
    pub fn load_json(path: &Path) -> Result<Self, ModelError> {
        let mut value = read_value(path)?;
        expect_kind(&mut value, NetworkKind::FairMot, path)?;
        let cfg = Self::from_value(value).map_err(|message| ModelError::Input {
            what: path.display().to_string(),
            message,
        })?;
        // The file is named: a bad value in it is found where the user can fix it.
        cfg.validate().map_err(|e| ModelError::Input {
            what: path.display().to_string(),
            message: e.to_string(),
        })?;
        Ok(cfg)
    }

    /// The config of a JSON value without its network key, unknown fields refused; the
    /// backbone fields added since the first FairMOT checkpoints are filled with the values
    /// those were trained with.
    fn from_value(mut value: serde_json::Value) -> Result<Self, String> {
        if let Some(obj) = value.as_object_mut() {
            crate::config::fill_added_backbone_fields(obj);
        }
        let known = serde_json::to_value(Self::preset("fairmot-tiny").expect("a preset"))
            .expect("a config serialises");
        let unknown = crate::config::unknown_fields_of(&value, &known);
        if !unknown.is_empty() {
            return Err(crate::config::unknown_message(&unknown));
        }
        serde_json::from_value(value).map_err(|e| e.to_string())
    }

    /// Writes the config JSON with its network kind, atomically.
    pub fn save_json(&self, path: &Path) -> Result<(), ModelError> {
        let v = NetworkConfig::FairMot(self.clone()).to_value();
        let text = serde_json::to_string_pretty(&v).map_err(|source| ModelError::Json {
            path: path.to_path_buf(),
            source,
        })?;
        crate::checkpoint::write_atomically(path, text.as_bytes())
    }
}

/// A network: the module the optimiser steps and the checkpoint stores.
#[derive(Module, Debug)]
pub enum Network {
    MotDetr(MotDetr),
    FairMot(FairMot),
}

impl From<MotDetr> for Network {
    fn from(m: MotDetr) -> Self {
        Self::MotDetr(m)
    }
}

impl From<FairMot> for Network {
    fn from(m: FairMot) -> Self {
        Self::FairMot(m)
    }
}

impl Network {
    pub fn kind(&self) -> NetworkKind {
        match self {
            Self::MotDetr(_) => NetworkKind::MotDetr,
            Self::FairMot(_) => NetworkKind::FairMot,
        }
    }

    /// The MOT-DETR network, `None` for FairMOT.
    pub fn as_motdetr(&self) -> Option<&MotDetr> {
        match self {
            Self::MotDetr(m) => Some(m),
            Self::FairMot(_) => None,
        }
    }

    /// The FairMOT network, `None` for MOT-DETR.
    pub fn as_fairmot(&self) -> Option<&FairMot> {
        match self {
            Self::FairMot(m) => Some(m),
            Self::MotDetr(_) => None,
        }
    }

    /// Whether the network reads an XYZ image too.
    pub fn is_3d(&self) -> bool {
        self.as_motdetr().is_some_and(MotDetr::is_3d)
    }

    /// The parameters trained at `backbone_lr_factor` times the learning rate: every ResNet.
    pub fn backbone_param_ids(&self) -> Vec<ParamId> {
        match self {
            Self::MotDetr(m) => m.backbones().flat_map(list_param_ids).collect(),
            Self::FairMot(m) => list_param_ids(&m.backbone),
        }
    }

    /// The backbones, mutable (to load ImageNet weights into each).
    pub fn backbones_mut(&mut self) -> Vec<&mut crate::backbone::ResNet> {
        match self {
            Self::MotDetr(m) => m.backbones_mut().collect(),
            Self::FairMot(m) => vec![&mut m.backbone],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// FairMOT's JSON names its network; MOT-DETR's is unchanged (older readers and the
    /// shipped files agree), and both come back as the variant they were.
    #[test]
    fn configs_round_trip_with_their_kind() {
        let m = NetworkConfig::preset("tiny-2d").unwrap();
        let f = NetworkConfig::preset("fairmot-tiny").unwrap();
        let mv = serde_json::to_value(&m).unwrap();
        assert!(mv.get(NETWORK_FIELD).is_none());
        assert_eq!(
            mv,
            serde_json::to_value(MotDetrConfig::preset("tiny-2d").unwrap()).unwrap()
        );
        assert_eq!(serde_json::to_value(&f).unwrap()[NETWORK_FIELD], "fairmot");
        for c in [&m, &f] {
            let back: NetworkConfig =
                serde_json::from_value(serde_json::to_value(c).unwrap()).unwrap();
            assert_eq!(back.kind(), c.kind());
            assert_eq!(back.to_value(), c.to_value());
        }
        let e = NetworkConfig::preset("tiny-4d").unwrap_err().to_string();
        assert!(e.contains("fairmot-tiny") && e.contains("tiny-3d"), "{e}");
    }

    /// A FairMOT config written before `backbone.residual_init` existed loads with the
    /// init it was trained with; one that names the field keeps it.
    #[test]
    fn an_older_fairmot_config_loads_with_the_kaiming_init() {
        let f = NetworkConfig::preset("fairmot-tiny").unwrap();
        let mut v = f.to_value();
        let backbone = v["backbone"].as_object_mut().unwrap();
        assert!(backbone.remove("residual_init").is_some());
        let back: NetworkConfig = serde_json::from_value(v.clone()).unwrap();
        let NetworkConfig::FairMot(c) = back else {
            panic!("not FairMOT")
        };
        assert_eq!(
            c.backbone.residual_init,
            crate::backbone::ResidualInit::Kaiming
        );
        v["backbone"]["residual_init"] = "Zero".into();
        let back: NetworkConfig = serde_json::from_value(v).unwrap();
        let NetworkConfig::FairMot(c) = back else {
            panic!("not FairMOT")
        };
        assert_eq!(
            c.backbone.residual_init,
            crate::backbone::ResidualInit::Zero
        );
    }

    /// Each network's loader refuses the other's config naming the file and both kinds;
    /// the either-network loader takes both.
    #[test]
    fn a_config_of_the_other_network_is_refused_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let (mp, fp) = (dir.path().join("m.json"), dir.path().join("f.json"));
        MotDetrConfig::preset("tiny-3d")
            .unwrap()
            .save_json(&mp)
            .unwrap();
        FairMotConfig::preset("fairmot-tiny")
            .unwrap()
            .with_num_ids(4)
            .save_json(&fp)
            .unwrap();
        let e = MotDetrConfig::load_json(&fp).unwrap_err().to_string();
        assert!(
            e.contains("f.json") && e.contains("FairMOT") && e.contains("MOT-DETR"),
            "{e}"
        );
        let e = FairMotConfig::load_json(&mp).unwrap_err().to_string();
        assert!(
            e.contains("m.json") && e.contains("FairMOT") && e.contains("MOT-DETR"),
            "{e}"
        );
        assert_eq!(
            NetworkConfig::load_json(&fp).unwrap().kind(),
            NetworkKind::FairMot
        );
        assert_eq!(
            NetworkConfig::load_json(&mp).unwrap().kind(),
            NetworkKind::MotDetr
        );
        let mut v = NetworkConfig::preset("fairmot-tiny").unwrap().to_value();
        v["head_widht"] = 3.into();
        std::fs::write(&fp, v.to_string()).unwrap();
        let e = FairMotConfig::load_json(&fp).unwrap_err().to_string();
        assert!(e.contains("f.json") && e.contains("`head_widht`"), "{e}");
        std::fs::write(&mp, r#"{"network": "yolo"}"#).unwrap();
        let e = NetworkConfig::load_json(&mp).unwrap_err().to_string();
        assert!(e.contains("m.json") && e.contains("yolo"), "{e}");
    }
}
