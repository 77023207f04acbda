//! The per-view detections file: what a detector (the trained model, or anything else)
//! saw in every view of a dataset, independent of how views are later strung into
//! sequences. The evaluation draws its sequences from the dataset and looks each frame's
//! detections up here by view name, so one detector run serves every experiment,
//! repetition and pose-noise level.
//!
//! ```json
//! {"model": "tiny-3d", "input": "3d", "dataset": "data/test",
//!  "views": {"plant_003_v0007": [
//!     {"bbox": [412.0, 96.5, 38.0, 41.0], "score": 0.93,
//!      "embedding": [0.12, -0.8, ...], "position": [0.05, -0.31, 1.02]},
//!     ...],
//!   "plant_003_v0008": []}}
//! ```
//! * `model`: a label, used in the table rows (`MOT-DETR-3D (tiny-3d)`); unique among the
//!   files given to one evaluation.
//! * `input`: `"3d"` (RGB + point cloud) or `"2d"` (RGB only): which MOT-DETR variant made it.
//! * `network`: `"fairmot"` for FairMOT's detections (a 2D network: `input` is `"2d"`);
//!   absent for MOT-DETR's, as in every file written before FairMOT, which read unchanged.
//! * `dataset`: the dataset folder the detector ran on (informational: views are matched
//!   by name, so a moved folder still works).
//! * `detected_from` (optional, [`DetectedFrom`]): what a trained network's pass
//!   ([`crate::detect`]) was computed from: the checkpoint folder and its weights' SHA-256, the
//!   dataset folder and the SHA-256 of its manifest and COCO file, the input scale and the
//!   pose noise. A pass is reused only when all of them match; absent in files from other
//!   detectors and in files written before the field, which read unchanged.
//! * `views`: keyed by [`motdetr_data::Dataset::name`] (the image file stem), each view once
//!   (a name given twice is refused rather than one entry dropped). Every view the
//!   detector processed is present, with an empty list when nothing was detected; a view
//!   a sequence needs but the file lacks is an error (absence is not "no detections").
//! * per detection: `bbox` `[x, y, w, h]` in pixels (top-left corner, finite, `w, h > 0`),
//!   `score` (finite), `embedding` (finite, non-empty, not all zeros: the trackers' cosine
//!   distance needs a direction; the same length in the whole file),
//!   `position` `[x, y, z]` in world metres, or `null` when the box had no valid 3D point.
//!
//! Errors name the file, the view and the detection index, so a detector bug is found at
//! once rather than as a tracker error deep in a sequence.
//!
//! # Why not the track crate's detections file
//! `motdetr_track::detections_file` (JSON Lines, `cargo xtask track`) holds one *sequence*:
//! detections keyed by frame number, embedding and position optional (each tracker says
//! what it needs), read line by line. This file holds one *dataset*: keyed by view name,
//! because frame numbers only exist once a seeded draw has strung views into sequences, and
//! a detector pass must serve every draw; it names the model and input variant (the table
//! rows), and every detection carries an embedding of one length (every file gets a
//! MOT-DETR row). Turning one into the other needs the drawn sequence
//! ([`crate::frames::sequence_frames`]), which the track crate, a layer below the data
//! crate's sequence draws, cannot know. The record itself is shared: both become a
//! [`motdetr_track::Detection`] ([`ViewDetection::to_detection`]).

use crate::EvalError;
use motdetr_geometry::BoxXywh;
use motdetr_track::Detection;
use motdetr_track::embedding::{EmbeddingProblem, normalise_into};
use motdetr_track::nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Which network variant produced the detections.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Input {
    /// RGB + point cloud (MOT-DETR-3D).
    #[serde(rename = "3d")]
    ThreeD,
    /// RGB only (MOT-DETR-2D).
    #[serde(rename = "2d")]
    TwoD,
}

impl Input {
    /// `3D` / `2D`, as in the paper's model names.
    pub fn label(self) -> &'static str {
        match self {
            Input::ThreeD => "3D",
            Input::TwoD => "2D",
        }
    }
}

/// Which network produced the detections (the table rows it gets: [`crate::methods`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Network {
    /// MOT-DETR (a file without `network`).
    #[default]
    #[serde(rename = "motdetr")]
    MotDetr,
    /// FairMOT, tracked by its own JDE association.
    #[serde(rename = "fairmot")]
    FairMot,
}

impl Network {
    /// MOT-DETR's files leave the field out, so they stay as they were.
    pub fn is_motdetr(&self) -> bool {
        *self == Network::MotDetr
    }
}

/// One detection in one view.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ViewDetection {
    /// `[x, y, w, h]`, pixels.
    pub bbox: [f64; 4],
    pub score: f64,
    /// Re-ID embedding, shape `[D]` (D = 128 for MOT-DETR; one-hot for the oracle).
    pub embedding: Vec<f32>,
    /// World frame, metres; `None` when the detection has no 3D point.
    pub position: Option<[f64; 3]>,
}

impl ViewDetection {
    /// The box as the geometry crate's type (pixels).
    pub fn bbox_xywh(&self) -> BoxXywh {
        let [x, y, w, h] = self.bbox;
        BoxXywh::new(x, y, w, h)
    }

    /// What a tracker takes: box, score, embedding and position as they are.
    pub fn to_detection(&self) -> Detection {
        let det =
            Detection::boxed(self.bbox_xywh(), self.score).with_embedding(self.embedding.clone());
        match self.position {
            Some(p) => det.with_position(Vector3::from(p)),
            None => det,
        }
    }
}

/// What a trained network's detections file was computed from ([`crate::detect`] writes
/// and compares it), so that a file is reused only for the same weights on the same dataset:
/// a label (the run folder's name) and a dataset path alone do not say that (`runs/a/best`
/// and `runs/b/best` share the label `best`; a dataset regenerated in place keeps its path).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DetectedFrom {
    /// The checkpoint folder, as a canonical path.
    pub checkpoint: String,
    /// SHA-256 (lowercase hex) of its `model.bpk`.
    pub weights_sha256: String,
    /// The dataset folder, as a canonical path.
    pub dataset: String,
    /// SHA-256 of its manifest (`dataset.json`).
    pub manifest_sha256: String,
    /// SHA-256 of its COCO annotations file.
    pub annotations_sha256: String,
    /// The factor the input was resized by (1: native resolution).
    pub input_scale: f64,
    /// The camera-pose noise level and seed (`None`: the recorded poses).
    pub pose_noise: Option<(f64, u64)>,
}

/// A whole detections file (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ViewDetections {
    pub model: String,
    pub input: Input,
    /// Which network made them (absent: MOT-DETR).
    #[serde(default, skip_serializing_if = "Network::is_motdetr")]
    pub network: Network,
    pub dataset: String,
    /// Sorted by view name, so a written file is byte-for-byte reproducible. A view named
    /// twice is refused on reading ([`unique_views`]).
    #[serde(deserialize_with = "unique_views")]
    pub views: BTreeMap<String, Vec<ViewDetection>>,
    /// What a network's pass was computed from (absent: not recorded, never reused).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detected_from: Option<DetectedFrom>,
    /// The file it was read from (not part of the format), so later errors can name it.
    #[serde(skip)]
    pub source: Option<PathBuf>,
}

/// `views` as a map that refuses a view named twice: a plain map keeps the last entry and
/// silently drops the other's detections (two detector outputs concatenated, a hand edit).
/// The error names the view; [`ViewDetections::read`] adds the file, line and column.
fn unique_views<'de, D: serde::Deserializer<'de>>(
    deserializer: D,
) -> Result<BTreeMap<String, Vec<ViewDetection>>, D::Error> {
    struct Views;
    impl<'de> serde::de::Visitor<'de> for Views {
        type Value = BTreeMap<String, Vec<ViewDetection>>;

        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("an object of view name -> list of detections")
        }

        fn visit_map<A: serde::de::MapAccess<'de>>(
            self,
            mut map: A,
        ) -> Result<Self::Value, A::Error> {
            let mut views = BTreeMap::new();
            while let Some(view) = map.next_key::<String>()? {
                if views.contains_key(&view) {
                    return Err(serde::de::Error::custom(format!(
                        "`views` names view `{view}` twice (one entry would be lost)"
                    )));
                }
                let detections = map.next_value()?;
                views.insert(view, detections);
            }
            Ok(views)
        }
    }
    deserializer.deserialize_map(Views)
}

impl ViewDetections {
    /// The same file without the detections scoring below `min_score`; 0 keeps every
    /// detection.
    pub fn with_min_score(&self, min_score: f64) -> Self {
        let mut out = self.clone();
        for dets in out.views.values_mut() {
            dets.retain(|d| d.score >= min_score);
        }
        out
    }

    /// Reads and validates `path`; errors name the file (and view, index and field).
    pub fn read(path: &Path) -> Result<Self, EvalError> {
        let text = std::fs::read_to_string(path).map_err(|e| EvalError::io(path, e))?;
        let mut this: Self = serde_json::from_str(&text).map_err(|source| EvalError::Json {
            path: path.to_path_buf(),
            source,
        })?;
        this.source = Some(path.to_path_buf());
        this.validate()?;
        Ok(this)
    }

    /// Validates, then writes `path` atomically (a temporary file renamed into place, parent
    /// folders created), so a reader never sees half a file and an interrupted run leaves
    /// the old one.
    pub fn write(&self, path: &Path) -> Result<(), EvalError> {
        self.check().map_err(|message| EvalError::Detections {
            file: format!("refusing to write {}", path.display()),
            message,
        })?;
        let mut text = serde_json::to_string(self).map_err(|source| EvalError::Json {
            path: path.to_path_buf(),
            source,
        })?;
        text.push('\n');
        crate::io::write_text(path, &text)
    }

    /// The checks of the module docs; the error names the file, view, index and field.
    pub fn validate(&self) -> Result<(), EvalError> {
        self.check().map_err(|message| self.error(message))
    }

    /// An error about this set, naming it.
    pub(crate) fn error(&self, message: impl Into<String>) -> EvalError {
        EvalError::Detections {
            file: self.describe(),
            message: message.into(),
        }
    }

    fn check(&self) -> Result<(), String> {
        if self.model.trim().is_empty() {
            return Err("`model` is empty".into());
        }
        let mut dim: Option<(usize, &str)> = None;
        let mut unit = Vec::new();
        for (view, detections) in &self.views {
            for (k, d) in detections.iter().enumerate() {
                let at = format!("view `{view}`, detection {k}");
                let [_, _, w, h] = d.bbox;
                if !d.bbox.iter().all(|v| v.is_finite()) || w <= 0.0 || h <= 0.0 {
                    return Err(format!(
                        "{at}: `bbox` {:?} must be finite with width and height > 0",
                        d.bbox
                    ));
                }
                if !d.score.is_finite() {
                    return Err(format!("{at}: `score` {} is not finite", d.score));
                }
                if d.embedding.is_empty() {
                    return Err(format!("{at}: `embedding` is empty"));
                }
                if let Some(i) = d.embedding.iter().position(|v| !v.is_finite()) {
                    return Err(format!("{at}: `embedding[{i}]` is {}", d.embedding[i]));
                }
                // The trackers' own rule, so a file that passes here cannot fail there
                // later, in some sequence, without the file and view being named.
                unit.resize(d.embedding.len(), 0.0);
                if let Err(EmbeddingProblem::ZeroNorm) = normalise_into(&d.embedding, &mut unit) {
                    return Err(format!(
                        "{at}: `embedding` is all zeros (zero norm), so its cosine distance \
                         is undefined"
                    ));
                }
                match dim {
                    None => dim = Some((d.embedding.len(), view)),
                    Some((n, first)) if n != d.embedding.len() => {
                        return Err(format!(
                            "{at}: `embedding` has length {}, the file's first one (view \
                             `{first}`) {n}: every embedding must have the same length",
                            d.embedding.len()
                        ));
                    }
                    _ => {}
                }
                if let Some(p) = d.position
                    && !p.iter().all(|v| v.is_finite())
                {
                    return Err(format!(
                        "{at}: `position` {p:?} is not finite (use null for no 3D point)"
                    ));
                }
            }
        }
        Ok(())
    }

    /// `detections file <path> (model `<m>`)`, or without the path when not read from one.
    pub fn describe(&self) -> String {
        match &self.source {
            Some(p) => format!("detections file {} (model `{}`)", p.display(), self.model),
            None => format!("detections of model `{}`", self.model),
        }
    }

    /// The detections of `view`, or an error naming the file, its model and the view.
    pub fn view(&self, view: &str) -> Result<&[ViewDetection], EvalError> {
        self.views.get(view).map(Vec::as_slice).ok_or_else(|| {
            self.error(format!(
                "no entry for view `{view}` (a view with no detections must be present with an \
                 empty list)"
            ))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> ViewDetections {
        let d = ViewDetection {
            bbox: [1.0, 2.0, 3.0, 4.0],
            score: 0.5,
            embedding: vec![1.0, 0.0],
            position: Some([0.1, 0.2, 0.3]),
        };
        ViewDetections {
            model: "m".into(),
            input: Input::ThreeD,
            network: Network::MotDetr,
            dataset: "d".into(),
            views: BTreeMap::from([("a".to_string(), vec![d.clone()]), ("b".into(), vec![])]),
            detected_from: None,
            source: None,
        }
    }

    #[test]
    fn round_trip_and_format() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("detections.json");
        let s = sample();
        s.write(&path).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains("\"input\":\"3d\""), "{text}");
        assert!(
            !text.contains("network"),
            "a MOT-DETR file as before: {text}"
        );
        let back = ViewDetections::read(&path).unwrap();
        assert_eq!(back.source.as_deref(), Some(path.as_path()));
        assert_eq!(
            ViewDetections {
                source: None,
                ..back
            },
            s
        );
        let d = s.views["a"][0].to_detection();
        assert_eq!(d.bbox, BoxXywh::new(1.0, 2.0, 3.0, 4.0));
        assert_eq!(d.position, Some(Vector3::new(0.1, 0.2, 0.3)));
        assert_eq!(d.embedding.as_deref(), Some(&[1.0f32, 0.0][..]));
    }

    /// A view named twice would keep one entry and drop the other's detections unseen.
    #[test]
    fn a_view_named_twice_is_refused_naming_the_file_and_the_view() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("twice.json");
        let det = r#"{"bbox": [1, 2, 3, 4], "score": 0.5, "embedding": [1.0], "position": null}"#;
        std::fs::write(
            &path,
            format!(
                r#"{{"model": "m", "input": "3d", "dataset": "d",
                "views": {{"v1": [{det}], "v2": [], "v1": []}}}}"#
            ),
        )
        .unwrap();
        let e = ViewDetections::read(&path).unwrap_err().to_string();
        assert!(
            e.contains("twice.json") && e.contains("view `v1` twice") && e.contains("line 2"),
            "{e}"
        );
        // Distinct names read as before.
        std::fs::write(
            &path,
            format!(r#"{{"model": "m", "input": "3d", "dataset": "d", "views": {{"v1": [{det}], "v2": []}}}}"#),
        )
        .unwrap();
        assert_eq!(ViewDetections::read(&path).unwrap().views.len(), 2);
    }

    #[test]
    fn refusals_name_file_view_and_field() {
        let mut s = sample();
        s.views.get_mut("a").unwrap()[0].embedding = vec![1.0];
        let longer = ViewDetection {
            embedding: vec![1.0, 2.0],
            ..s.views["a"][0].clone()
        };
        s.views.get_mut("b").unwrap().push(longer);
        let e = s.validate().unwrap_err().to_string();
        assert!(
            e.contains("model `m`")
                && e.contains("view `b`, detection 0")
                && e.contains("length 2"),
            "{e}"
        );

        let mut s = sample();
        s.views.get_mut("a").unwrap()[0].bbox[2] = 0.0;
        assert!(s.validate().unwrap_err().to_string().contains("`bbox`"));
        let mut s = sample();
        s.views.get_mut("a").unwrap()[0].position = Some([f64::NAN, 0.0, 0.0]);
        assert!(s.validate().unwrap_err().to_string().contains("`position`"));
        let mut s = sample();
        s.views.get_mut("a").unwrap()[0].embedding[1] = f32::INFINITY;
        assert!(
            s.validate()
                .unwrap_err()
                .to_string()
                .contains("embedding[1]")
        );
        for zero in [vec![0.0, 0.0], vec![-0.0, 0.0]] {
            let mut s = sample();
            s.views.get_mut("a").unwrap()[0].embedding = zero;
            let e = s.validate().unwrap_err().to_string();
            assert!(
                e.contains("model `m`")
                    && e.contains("view `a`, detection 0")
                    && e.contains("all zeros"),
                "{e}"
            );
        }
        let e = sample().view("zz").unwrap_err().to_string();
        assert!(e.contains("`zz`") && e.contains("`m`"), "{e}");

        let dir = tempfile::tempdir().unwrap();
        let bad = dir.path().join("bad.json");
        std::fs::write(&bad, "{\"model\": \"m\", \"input\": \"4d\"}").unwrap();
        let e = ViewDetections::read(&bad).unwrap_err().to_string();
        assert!(e.contains("bad.json") && e.contains("invalid JSON"), "{e}");
        let e = ViewDetections::read(&dir.path().join("none.json"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("none.json"), "{e}");
        let mut s = sample();
        s.model = " ".into();
        let e = s.write(&dir.path().join("w.json")).unwrap_err().to_string();
        assert!(e.contains("w.json") && e.contains("`model`"), "{e}");
        assert!(!dir.path().join("w.json").exists());
    }
}
