//! One detection in one view, as a detector hands it to a tracker.

use motdetr_geometry::BoxXywh;
use nalgebra::Vector3;

/// A detected object in one frame.
///
/// `embedding` (re-ID features, any length, not necessarily L2-normalised) and
/// `position` (3D centre in the map frame, metres) are optional: each tracker says
/// what it needs ([`crate::Tracker::needs`]). A detection whose box has no valid 3D
/// point should leave `position` out rather than put NaN in it.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    /// Pixels, top-left corner and size.
    pub bbox: BoxXywh,
    /// Detector confidence, copied to the MOTChallenge `conf` column.
    pub score: f64,
    /// Re-ID embedding, shape `[D]` (D = 128 for MOT-DETR).
    pub embedding: Option<Vec<f32>>,
    /// 3D position, metres.
    pub position: Option<Vector3<f64>>,
}

impl Detection {
    /// A detection with a box and score only (what SORT needs).
    pub fn boxed(bbox: BoxXywh, score: f64) -> Self {
        Self {
            bbox,
            score,
            embedding: None,
            position: None,
        }
    }

    pub fn with_embedding(mut self, embedding: Vec<f32>) -> Self {
        self.embedding = Some(embedding);
        self
    }

    pub fn with_position(mut self, position: Vector3<f64>) -> Self {
        self.position = Some(position);
        self
    }
}
