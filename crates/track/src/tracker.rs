//! The tracker interface every association method implements.

use crate::association::PositionNormalisation;
use crate::detection::Detection;
use crate::error::{ConfigError, TrackError};
use crate::map::ObjectMap;
use crate::mot_rows::MotRow;
use crate::position_filter::PositionFilterParams;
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
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum TrackerKind {
    /// The paper: cosine distance of smoothed embeddings, Hungarian, gate 0.8.
    #[cfg_attr(feature = "clap", value(name = "motdetr"))]
    MotDetr,
    /// The authors' code: (1 - w) * normalised Mahalanobis^2 + w * cosine distance.
    Hybrid,
    /// SORT: constant-velocity box Kalman filter + IoU Hungarian.
    Sort,
    /// 3D position only: Mahalanobis on the 3D Kalman filter, gate 7.82.
    Position3d,
    /// FairMOT's JDE association: embedding fused with a 2D box Kalman gate, then IoU;
    /// its published thresholds ([`crate::JdeConfig`]).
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
        // Default configurations are valid by construction.
        self.build(&TrackerOptions::default())
            .expect("valid defaults")
    }

    /// The tracker with `options` over its defaults: each option goes to the trackers that
    /// have the setting, the others ignore it. Errors name an invalid setting.
    pub fn build(self, options: &TrackerOptions) -> Result<Box<dyn Tracker>, ConfigError> {
        use crate::gated_tracker::{HybridConfig, MotDetrConfig, Position3dConfig};
        let o = options;
        let filter = o.filter.unwrap_or_default();
        Ok(match self {
            TrackerKind::MotDetr => {
                let d = MotDetrConfig::default();
                Box::new(crate::MotDetrTracker::new(MotDetrConfig {
                    cosine_gate: o.cosine_gate.unwrap_or(d.cosine_gate),
                    max_age: o.max_age.or(d.max_age),
                    filter,
                })?)
            }
            TrackerKind::Hybrid => {
                let d = HybridConfig::default();
                Box::new(crate::HybridTracker::new(HybridConfig {
                    weight: o.hybrid_weight.unwrap_or(d.weight),
                    cosine_gate: o.cosine_gate.unwrap_or(d.cosine_gate),
                    mahalanobis_gate: o.mahalanobis_gate.unwrap_or(d.mahalanobis_gate),
                    normalisation: o.normalisation.unwrap_or(d.normalisation),
                    max_age: o.max_age.or(d.max_age),
                    filter,
                })?)
            }
            TrackerKind::Sort => {
                let d = crate::SortConfig::default();
                Box::new(crate::SortTracker::new(crate::SortConfig {
                    min_iou: o.min_iou.unwrap_or(d.min_iou),
                    max_age: o.max_age.unwrap_or(d.max_age),
                    min_hits: o.min_hits.unwrap_or(d.min_hits),
                    filter,
                })?)
            }
            TrackerKind::Position3d => {
                let d = Position3dConfig::default();
                Box::new(crate::Position3dTracker::new(Position3dConfig {
                    mahalanobis_gate: o.mahalanobis_gate.unwrap_or(d.mahalanobis_gate),
                    max_age: o.max_age.or(d.max_age),
                    filter,
                })?)
            }
            TrackerKind::Jde => {
                let d = crate::JdeConfig::default();
                Box::new(crate::JdeTracker::new(crate::JdeConfig {
                    max_time_lost: o.max_age.unwrap_or(d.max_time_lost),
                    activate_at_birth: o.jde_activate_at_birth.unwrap_or(d.activate_at_birth),
                    motion: o.jde_motion.unwrap_or(d.motion),
                    filter,
                    ..d
                })?)
            }
        })
    }
}

/// The settings a command line or an experiment table may change, for any tracker
/// ([`TrackerKind::build`]); `None` keeps the tracker's default. One builder for every
/// caller, so that a setting means the same in `xtask track` and in the tables.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrackerOptions {
    /// Largest admissible cosine distance (MOT-DETR, Hybrid).
    pub cosine_gate: Option<f64>,
    /// Largest admissible squared Mahalanobis distance (Hybrid, 3D position).
    pub mahalanobis_gate: Option<f64>,
    /// Hybrid: weight of the cosine term.
    pub hybrid_weight: Option<f64>,
    /// Hybrid: how the Mahalanobis term is scaled to `[0, 1]`.
    pub normalisation: Option<PositionNormalisation>,
    /// Frames a track may go unseen before it is deleted (SORT's `max_age`, JDE's
    /// `max_time_lost`; the others keep tracks for ever by default).
    pub max_age: Option<u32>,
    /// SORT: hit streak before a track is reported.
    pub min_hits: Option<u32>,
    /// SORT: smallest IoU of a match.
    pub min_iou: Option<f64>,
    /// JDE: report a new track from its first detection instead of waiting for its
    /// second ([`crate::JdeConfig::activate_at_birth`]).
    pub jde_activate_at_birth: Option<bool>,
    /// JDE: the embedding stage's motion term ([`crate::JdeMotion`]).
    pub jde_motion: Option<crate::JdeMotion>,
    /// The 3D position filter of every track (default: the authors').
    pub filter: Option<PositionFilterParams>,
}
