//! `dataset.json`: the manifest, written last. Its presence marks a dataset folder complete.
//!
//! ```json
//! {"format": "motdetr-dataset", "version": 1, "name": "synthetic-v1",
//!  "annotations_file": "annotations.json", "num_views": 3, "num_annotations": 40,
//!  "pcd": {"encoding": "binary", "layout": "standard"}, "depth_png": true,
//!  "splits": {"train": 1, "val": 1, "test": 1},
//!  "plants": [{"name": "plant_000", "split": "train", "num_views": 2}, ...],
//!  "description": null,
//!  "world_frame": {"frame": "plant", "limits": {"x": [-0.33775, 0.34639], ...}}}
//! ```
//! `plants[].split` is `train` for a plant of the train/val pool (its views are `train` or
//! `val`) and `test` for a test plant.

use crate::atomic::{read_bytes, write_atomic_durable};
use crate::error::{DataError, Result};
use crate::pcd::{PcdEncoding, PcdLayout};
use crate::view::Split;
use crate::world_frame::WorldFrame;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The manifest's file name.
pub const MANIFEST_FILE: &str = "dataset.json";
/// The value of `format`.
pub const FORMAT_NAME: &str = "motdetr-dataset";
/// The format version this crate writes and reads.
pub const FORMAT_VERSION: u32 = 1;

/// How the PCD files of a dataset are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PcdStorage {
    pub encoding: PcdEncoding,
    pub layout: PcdLayout,
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PlantEntry {
    pub name: String,
    /// `train` (the train/val pool) or `test`.
    pub split: Split,
    pub num_views: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub format: String,
    pub version: u32,
    pub name: String,
    pub annotations_file: String,
    pub num_views: usize,
    pub num_annotations: usize,
    /// `None` when the dataset has no PCD files.
    pub pcd: Option<PcdStorage>,
    pub depth_png: bool,
    pub splits: BTreeMap<Split, usize>,
    pub plants: Vec<PlantEntry>,
    #[serde(default)]
    pub description: Option<String>,
    /// The frame of the poses and the workspace limits of the clouds
    /// ([`crate::world_frame`]); `None` in datasets written before the field existed (their
    /// readers supply the limits).
    #[serde(default)]
    pub world_frame: Option<WorldFrame>,
}

impl Manifest {
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = read_bytes(path)?;
        let m: Manifest = serde_json::from_slice(&bytes).map_err(|e| DataError::json(path, e))?;
        if m.format != FORMAT_NAME {
            return Err(DataError::invalid(
                path,
                "format",
                format!("`{}` is not `{FORMAT_NAME}`", m.format),
            ));
        }
        if m.version != FORMAT_VERSION {
            return Err(DataError::invalid(
                path,
                "version",
                format!(
                    "version {} is not supported (this reader: {FORMAT_VERSION})",
                    m.version
                ),
            ));
        }
        if let Some(w) = &m.world_frame {
            w.limits
                .validate()
                .map_err(|e| DataError::invalid(path, "world_frame.limits", e.to_string()))?;
        }
        Ok(m)
    }

    pub fn write(&self, path: &Path) -> Result<()> {
        let bytes = serde_json::to_vec_pretty(self).map_err(|e| DataError::json(path, e))?;
        write_atomic_durable(path, &bytes)
    }
}
