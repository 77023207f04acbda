//! The tracker interface every association method implements.

use crate::detection::Detection;
use crate::error::TrackError;
use crate::map::ObjectMap;
use crate::mot_rows::MotRow;
use crate::track::Track;

/// How much a tracker depends on an optional detection field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Requirement {
    /// Association needs it. A missing embedding is an error
    /// ([`TrackError::MissingEmbedding`]); a missing 3D position makes the
    /// detection unassociable, and it is dropped (see [`crate::Position3dTracker`]):
    /// a depth hole is an everyday event for an RGB-D camera, a missing embedding is
    /// a wiring error.
    Required,
    /// Used when present (the 3D map, or the hybrid cost's position term).
    UsedIfPresent,
    /// Ignored, not even validated.
    Unused,
}

/// What a tracker reads from a [`Detection`] besides box and score.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Needs {
    pub embedding: Requirement,
    pub position: Requirement,
}

/// Where one detection went.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Assignment {
    pub track_id: u64,
    /// The detection started this track.
    pub new_track: bool,
    /// The track is reported in this frame's output (SORT's `min_hits` can hold a
    /// young track back; every other tracker reports at once).
    pub reported: bool,
}

/// The result of one [`Tracker::step`]: `assignments[i]` is detection `i`'s track,
/// `None` when the detection was dropped (no 3D position for a position-only tracker).
#[derive(Debug, Clone, PartialEq)]
pub struct FrameAssociations {
    pub frame: u32,
    pub assignments: Vec<Option<Assignment>>,
}

impl FrameAssociations {
    /// MOTChallenge rows of the reported tracks, with the detections' boxes and
    /// scores (every tracker reports the measured box, not a filtered one, so a
    /// comparison of trackers isolates association).
    pub fn mot_rows(&self, detections: &[Detection]) -> Vec<MotRow> {
        self.assignments
            .iter()
            .zip(detections)
            .filter_map(|(a, d)| match a {
                Some(a) if a.reported => Some(MotRow {
                    frame: self.frame,
                    id: a.track_id,
                    bbox: d.bbox,
                    conf: d.score,
                }),
                _ => None,
            })
            .collect()
    }

    /// Number of dropped detections.
    pub fn dropped(&self) -> usize {
        self.assignments.iter().filter(|a| a.is_none()).count()
    }
}

/// Size of a tracker's state, for checking that memory stays bounded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Footprint {
    /// Live tracks.
    pub tracks: usize,
    /// Elements allocated in reusable per-frame buffers (cost matrix, prepared
    /// detections), which grow to the largest frame seen and then stay.
    pub scratch_elements: usize,
}

/// A multi-object tracker: call [`Tracker::step`] once per frame, in frame order,
/// empty frames included (each call is one predict step of the filters).
pub trait Tracker {
    /// Short name (`motdetr`, `hybrid`, `sort`, `position3d`, `jde`).
    fn name(&self) -> &'static str;

    /// Which detection fields the tracker uses.
    fn needs(&self) -> Needs;

    /// Associates one frame's detections with the tracks. `frame` counts from 1 and
    /// must increase. On error nothing has changed.
    fn step(
        &mut self,
        frame: u32,
        detections: &[Detection],
    ) -> Result<FrameAssociations, TrackError>;

    /// The live tracks, in creation order.
    fn tracks(&self) -> &[Track];

    fn footprint(&self) -> Footprint;

    /// The 3D map: every live track.
    fn map(&self) -> ObjectMap {
        ObjectMap::from_tracks(self.name(), self.tracks())
    }
}

/// The trackers by name, for command lines and experiment tables.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TrackerKind {
    MotDetr,
    Hybrid,
    Sort,
    Position3d,
    Jde,
}

impl TrackerKind {
    pub const ALL: [TrackerKind; 5] = [
        TrackerKind::MotDetr,
        TrackerKind::Hybrid,
        TrackerKind::Sort,
        TrackerKind::Position3d,
        TrackerKind::Jde,
    ];

    pub fn name(self) -> &'static str {
        match self {
            TrackerKind::MotDetr => "motdetr",
            TrackerKind::Hybrid => "hybrid",
            TrackerKind::Sort => "sort",
            TrackerKind::Position3d => "position3d",
            TrackerKind::Jde => "jde",
        }
    }

    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }

    /// The tracker with its default configuration.
    pub fn build_default(self) -> Box<dyn Tracker> {
        use crate::gated_tracker::{HybridConfig, MotDetrConfig, Position3dConfig};
        // Default configurations are valid by construction.
        match self {
            TrackerKind::MotDetr => Box::new(
                crate::MotDetrTracker::new(MotDetrConfig::default()).expect("valid defaults"),
            ),
            TrackerKind::Hybrid => Box::new(
                crate::HybridTracker::new(HybridConfig::default()).expect("valid defaults"),
            ),
            TrackerKind::Sort => Box::new(
                crate::SortTracker::new(crate::SortConfig::default()).expect("valid defaults"),
            ),
            TrackerKind::Position3d => Box::new(
                crate::Position3dTracker::new(Position3dConfig::default()).expect("valid defaults"),
            ),
            TrackerKind::Jde => Box::new(
                crate::JdeTracker::new(crate::JdeConfig::default()).expect("valid defaults"),
            ),
        }
    }
}
