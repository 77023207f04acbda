//! The COCO annotation file (`annotations.json`) with the authors' tracking fields.
//!
//! Standard COCO detection JSON (`images`, `annotations`, `categories`) plus:
//! * annotations: `seq` and `track_id` (required: the authors' real data has them; the pair
//!   `(seq, track_id)` names one physical tomato), and the optional synthetic extras
//!   `visible_fraction`, `center_3d`, `radius`;
//! * images: the optional `seq`, `frame`, `plant`, `split`, `capture`, and the relative
//!   paths of the view's other files (`depth_file`, `pcd_file`, `camera_file`).
//!
//! Unknown fields are kept in `extra` maps so a real data set's own fields survive a round
//! trip. The full field list is the format spec in `crates/data/README.md`.

use crate::atomic::{read_bytes, write_atomic_durable};
use crate::error::{DataError, Result};
use crate::view::{CaptureKind, Split};
use motdetr_geometry::BoxXywh;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::Path;

/// The category id of a tomato (the data has one class).
pub const TOMATO_CATEGORY_ID: u32 = 1;

/// A sequence id as the data writes it: the authors' files may use numbers or names, so
/// both are accepted and written back unchanged.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(untagged)]
pub enum SeqId {
    Int(i64),
    Str(String),
}

impl std::fmt::Display for SeqId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SeqId::Int(i) => write!(f, "{i}"),
            SeqId::Str(s) => f.write_str(s),
        }
    }
}

impl From<&str> for SeqId {
    fn from(s: &str) -> Self {
        SeqId::Str(s.to_string())
    }
}
impl From<String> for SeqId {
    fn from(s: String) -> Self {
        SeqId::Str(s)
    }
}
impl From<i64> for SeqId {
    fn from(i: i64) -> Self {
        SeqId::Int(i)
    }
}

/// One entry of `images`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CocoImage {
    pub id: u64,
    /// RGB image, relative to the dataset folder (ours: `rgb/<name>.png`).
    pub file_name: String,
    pub width: u32,
    pub height: u32,
    /// Capture sequence the view belongs to (real data: one robot path = plant x distance).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seq: Option<SeqId>,
    /// Index of the view in its capture sequence (0-based).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame: Option<u32>,
    /// Plant the view shows; splits are by plant.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plant: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub split: Option<Split>,
    /// How the viewpoint was chosen (robot-like path or random 5-DoF).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub capture: Option<CaptureKind>,
    /// 16-bit depth PNG (millimetres), relative to the dataset folder.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_file: Option<String>,
    /// Organised PCD, relative to the dataset folder.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pcd_file: Option<String>,
    /// Intrinsics + pose JSON, relative to the dataset folder.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera_file: Option<String>,
    /// Fields this crate does not know, kept for the round trip.
    #[serde(flatten)]
    pub extra: BTreeMap<String, serde_json::Value>,
}

/// One entry of `annotations`: one visible tomato in one image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CocoAnnotation {
    pub id: u64,
    pub image_id: u64,
    pub category_id: u32,
    /// `[x, y, w, h]`, pixels, top-left corner in the pixel-edge convention.
    pub bbox: [f64; 4],
    /// Box area `w * h` (pixels²) unless the writer knows the mask area.
    pub area: f64,
    #[serde(default)]
    pub iscrowd: u8,
    /// Identity namespace: `(seq, track_id)` is one physical tomato.
    pub seq: SeqId,
    /// Identity of the tomato, unique within `seq` (ours: within the plant).
    pub track_id: i64,
    /// Fraction of the fruit's projected area that is not occluded, in [0, 1].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub visible_fraction: Option<f64>,
    /// Fruit centre in the world (plant) frame, metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub center_3d: Option<[f64; 3]>,
    /// Fruit radius, metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
    #[serde(flatten)]
    pub extra: BTreeMap<String, serde_json::Value>,
}

impl CocoAnnotation {
    pub fn bbox_xywh(&self) -> BoxXywh {
        BoxXywh::new(self.bbox[0], self.bbox[1], self.bbox[2], self.bbox[3])
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CocoCategory {
    pub id: u32,
    pub name: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub supercategory: Option<String>,
}

impl CocoCategory {
    pub fn tomato() -> Self {
        Self {
            id: TOMATO_CATEGORY_ID,
            name: "tomato".into(),
            supercategory: Some("fruit".into()),
        }
    }
}

/// A whole COCO file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct CocoFile {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub info: Option<serde_json::Value>,
    pub images: Vec<CocoImage>,
    pub annotations: Vec<CocoAnnotation>,
    #[serde(default)]
    pub categories: Vec<CocoCategory>,
}

impl CocoFile {
    /// Reads and checks (see [`CocoFile::validate`]) a COCO file.
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = read_bytes(path)?;
        let file: CocoFile =
            serde_json::from_slice(&bytes).map_err(|e| DataError::json(path, e))?;
        file.validate(path)?;
        Ok(file)
    }

    /// Writes atomically (compact JSON: a 50 000-view file stays small).
    pub fn write(&self, path: &Path) -> Result<()> {
        let bytes = serde_json::to_vec(self).map_err(|e| DataError::json(path, e))?;
        write_atomic_durable(path, &bytes)
    }

    /// Unique image and annotation ids, annotations pointing at existing images and
    /// categories (when categories are listed), finite boxes. `path` is for messages.
    pub fn validate(&self, path: &Path) -> Result<()> {
        let mut image_ids = HashSet::new();
        for (i, im) in self.images.iter().enumerate() {
            if !image_ids.insert(im.id) {
                return Err(DataError::invalid(
                    path,
                    format!("images[{i}].id"),
                    format!("duplicate image id {}", im.id),
                ));
            }
        }
        let cats: HashSet<u32> = self.categories.iter().map(|c| c.id).collect();
        let mut ann_ids = HashSet::new();
        for (i, a) in self.annotations.iter().enumerate() {
            if !ann_ids.insert(a.id) {
                return Err(DataError::invalid(
                    path,
                    format!("annotations[{i}].id"),
                    format!("duplicate annotation id {}", a.id),
                ));
            }
            if !image_ids.contains(&a.image_id) {
                return Err(DataError::invalid(
                    path,
                    format!("annotations[{i}].image_id"),
                    format!("no image with id {}", a.image_id),
                ));
            }
            if !cats.is_empty() && !cats.contains(&a.category_id) {
                return Err(DataError::invalid(
                    path,
                    format!("annotations[{i}].category_id"),
                    format!("no category with id {}", a.category_id),
                ));
            }
            if a.bbox.iter().any(|v| !v.is_finite()) || a.bbox[2] < 0.0 || a.bbox[3] < 0.0 {
                return Err(DataError::invalid(
                    path,
                    format!("annotations[{i}].bbox"),
                    format!("not a box: {:?}", a.bbox),
                ));
            }
        }
        Ok(())
    }

    /// For each image (in `images` order), the indices of its annotations in file order.
    pub fn annotations_by_image(&self) -> Vec<Vec<usize>> {
        let pos: HashMap<u64, usize> = self
            .images
            .iter()
            .enumerate()
            .map(|(i, im)| (im.id, i))
            .collect();
        let mut out = vec![Vec::new(); self.images.len()];
        for (k, a) in self.annotations.iter().enumerate() {
            if let Some(&i) = pos.get(&a.image_id) {
                out[i].push(k);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const AUTHORS_STYLE: &str = r#"{
      "images": [{"id": 7, "file_name": "a.png", "width": 960, "height": 540, "sensor": "l515"}],
      "annotations": [{"id": 1, "image_id": 7, "category_id": 1, "bbox": [10, 20, 30, 40],
                       "area": 1200, "iscrowd": 0, "seq": 3, "track_id": 12, "note": "x"}],
      "categories": [{"id": 1, "name": "tomato"}]
    }"#;

    #[test]
    fn reads_authors_style_and_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("ann.json");
        std::fs::write(&p, AUTHORS_STYLE).unwrap();
        let f = CocoFile::read(&p).unwrap();
        assert_eq!(f.annotations[0].seq, SeqId::Int(3));
        assert_eq!(f.annotations[0].track_id, 12);
        assert_eq!(f.annotations[0].extra["note"], "x");
        assert_eq!(f.images[0].extra["sensor"], "l515");
        let q = dir.path().join("out.json");
        f.write(&q).unwrap();
        assert_eq!(CocoFile::read(&q).unwrap(), f);
    }

    #[test]
    fn errors_name_file_and_field() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.json");
        std::fs::write(
            &p,
            AUTHORS_STYLE.replace("\"image_id\": 7", "\"image_id\": 8"),
        )
        .unwrap();
        let e = CocoFile::read(&p).unwrap_err().to_string();
        assert!(
            e.contains("bad.json") && e.contains("annotations[0].image_id"),
            "{e}"
        );
        std::fs::write(&p, AUTHORS_STYLE.replace("\"track_id\": 12,", "")).unwrap();
        let e = CocoFile::read(&p).unwrap_err().to_string();
        assert!(e.contains("bad.json") && e.contains("track_id"), "{e}");
        std::fs::write(&p, &AUTHORS_STYLE[..50]).unwrap();
        let e = CocoFile::read(&p).unwrap_err().to_string();
        assert!(e.contains("bad.json") && e.contains("invalid JSON"), "{e}");
        let e = CocoFile::read(&dir.path().join("missing.json"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing.json"), "{e}");
    }
}
