//! What every tracker keeps per object: identity, counts, appearance, 3D position.
//!
//! Only fixed-size state per object, never a per-frame history, so a tracker's
//! memory is bounded by the number of objects however long it runs.

use crate::embedding::SmoothedEmbedding;
use crate::position_filter::{PositionFilter, PositionFilterParams};
use nalgebra::Vector3;

/// One tracked object.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// Identity, from 1 (the MOTChallenge `id` column).
    pub id: u64,
    /// Number of detections associated so far (the first one included).
    pub hits: u32,
    pub first_frame: u32,
    pub last_frame: u32,
    /// Smoothed re-ID feature; `None` for trackers that ignore appearance.
    pub embedding: Option<SmoothedEmbedding>,
    /// 3D position filter; `None` until a detection with a 3D position is associated.
    pub position: Option<PositionFilter>,
}

impl Track {
    /// A new track from its first detection.
    pub fn start(
        id: u64,
        frame: u32,
        unit_embedding: Option<&[f32]>,
        position: Option<&Vector3<f64>>,
        params: &PositionFilterParams,
    ) -> Self {
        Self {
            id,
            hits: 1,
            first_frame: frame,
            last_frame: frame,
            embedding: unit_embedding.map(SmoothedEmbedding::new),
            position: position.map(|p| PositionFilter::new(*p, params)),
        }
    }

    /// Absorbs an associated detection: counts, appearance EMA, position update
    /// (or the filter's start if this is the track's first 3D point).
    pub fn absorb(
        &mut self,
        frame: u32,
        unit_embedding: Option<&[f32]>,
        position: Option<&Vector3<f64>>,
        params: &PositionFilterParams,
    ) {
        if let Some(f) = unit_embedding {
            match &mut self.embedding {
                Some(e) => e.update(f, self.hits),
                None => self.embedding = Some(SmoothedEmbedding::new(f)),
            }
        }
        if let Some(z) = position {
            match &mut self.position {
                Some(kf) => kf.update(z, params),
                None => self.position = Some(PositionFilter::new(*z, params)),
            }
        }
        self.hits = self.hits.saturating_add(1);
        self.last_frame = frame;
    }

    /// Predict step of the position filter (once per frame, every track).
    pub fn predict(&mut self, params: &PositionFilterParams) {
        if let Some(kf) = &mut self.position {
            kf.predict(params);
        }
    }
}
