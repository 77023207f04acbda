//! The 3D object map: what the tracker knows about every object, as JSON.
//!
//! ```json
//! {"tracker": "motdetr", "objects": [
//!   {"id": 1, "position": [0.1, -0.05, 1.2],
//!    "covariance": [[0.0027, 0, 0], [0, 0.0027, 0], [0, 0, 0.0027]],
//!    "hits": 14, "first_frame": 1, "last_frame": 97}]}
//! ```
//! Positions are the filters' means (metres, the detections' frame), covariances
//! their `P` after the last predict; both are `null` for a track that never had a
//! detection with a 3D position.

use crate::io::write_atomic;
use crate::track::Track;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One object of the map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapObject {
    pub id: u64,
    pub position: Option<[f64; 3]>,
    /// Row-major 3 x 3.
    pub covariance: Option<[[f64; 3]; 3]>,
    pub hits: u32,
    pub first_frame: u32,
    pub last_frame: u32,
}

/// Every object a tracker holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectMap {
    pub tracker: String,
    pub objects: Vec<MapObject>,
}

impl MapObject {
    pub fn from_track(t: &Track) -> Self {
        Self {
            id: t.id,
            position: t.position.map(|kf| [kf.mean.x, kf.mean.y, kf.mean.z]),
            covariance: t.position.map(|kf| {
                let p = kf.covariance;
                [
                    [p[(0, 0)], p[(0, 1)], p[(0, 2)]],
                    [p[(1, 0)], p[(1, 1)], p[(1, 2)]],
                    [p[(2, 0)], p[(2, 1)], p[(2, 2)]],
                ]
            }),
            hits: t.hits,
            first_frame: t.first_frame,
            last_frame: t.last_frame,
        }
    }

    pub fn position_vector(&self) -> Option<Vector3<f64>> {
        self.position.map(|p| Vector3::new(p[0], p[1], p[2]))
    }
}

impl ObjectMap {
    pub fn from_tracks(tracker: &str, tracks: &[Track]) -> Self {
        Self {
            tracker: tracker.to_string(),
            objects: tracks.iter().map(MapObject::from_track).collect(),
        }
    }

    /// Objects with at least `min_hits` detections and a 3D position: the map's
    /// estimate of where the objects are (pass 1 to keep every located object).
    pub fn located(&self, min_hits: u32) -> Vec<Vector3<f64>> {
        self.objects
            .iter()
            .filter(|o| o.hits >= min_hits)
            .filter_map(MapObject::position_vector)
            .collect()
    }

    /// JSON with one object per line (readable, and diff-friendly).
    pub fn to_json(&self) -> String {
        // Serialising plain numbers and strings cannot fail.
        let objects: Vec<String> = self
            .objects
            .iter()
            .map(|o| {
                format!(
                    "    {}",
                    serde_json::to_string(o).expect("object serialises")
                )
            })
            .collect();
        format!(
            "{{\n  \"tracker\": {},\n  \"objects\": [{}{}{}]\n}}",
            serde_json::to_string(&self.tracker).expect("string serialises"),
            if objects.is_empty() { "" } else { "\n" },
            objects.join(",\n"),
            if objects.is_empty() { "" } else { "\n  " },
        )
    }

    /// Writes the JSON atomically.
    pub fn write_json(&self, path: &Path) -> std::io::Result<()> {
        let mut text = self.to_json();
        text.push('\n');
        write_atomic(path, text.as_bytes())
    }
}
