//! Multi-view tracking of tomatoes and the 3D object map built from it.
//!
//! A robot photographs a plant from many viewpoints; a detector gives, per view,
//! boxes with a score, a re-ID embedding and a 3D position. A [`Tracker`] turns
//! those per-view detections into persistent identities, and every track keeps a
//! 3D Kalman filter on its position, so the tracker's state *is* the map a robot
//! acts on ([`ObjectMap`]).
//!
//! Trackers (one trait, five implementations), so the paper's comparison can be
//! run on the same sequences:
//! * [`MotDetrTracker`]: the paper's appearance-only association (cosine distance
//!   between smoothed embeddings, Hungarian, gate 0.8);
//! * [`HybridTracker`]: the authors' code, a weighted sum of normalised squared
//!   Mahalanobis distance and cosine distance, with the faithful and a fixed-scale
//!   normalisation ([`PositionNormalisation`]);
//! * [`SortTracker`]: SORT (Bewley et al. 2016), constant-velocity box Kalman filter
//!   and IoU Hungarian;
//! * [`Position3dTracker`]: 3D position only, Mahalanobis on the 3D Kalman filter
//!   (the group's earlier method).
//! * [`JdeTracker`]: FairMOT's tracker (Zhang et al. 2021, JDE association):
//!   embedding distance fused with a box Kalman filter's motion gate, then IoU,
//!   with tracked / lost / unconfirmed track states and FairMOT's thresholds.
//!
//! Outputs: MOTChallenge rows ([`MotRow`]), the map as JSON ([`ObjectMap`]) and PLY
//! ([`ply`]), and the map's localisation and count error against ground truth
//! ([`evaluate_map`]). [`detections_file`] reads the JSON Lines format of
//! `cargo xtask track`, and [`file_run`] runs a tracker over such a file into an output folder. No Burn dependency: the crate embeds anywhere.
//!
//! ```
//! use motdetr_geometry::BoxXywh;
//! use motdetr_track::nalgebra::Vector3;
//! use motdetr_track::{Detection, MotDetrConfig, MotDetrTracker, Tracker};
//!
//! let mut tracker = MotDetrTracker::new(MotDetrConfig::default())?;
//! let tomato = |x: f64| {
//!     Detection::boxed(BoxXywh::new(x, 40.0, 30.0, 30.0), 0.9)
//!         .with_embedding(vec![1.0, 0.2, 0.0])
//!         .with_position(Vector3::new(0.1, 0.0, 1.2))
//! };
//! let mut rows = Vec::new();
//! for (frame, detections) in [(1, vec![tomato(10.0)]), (2, vec![]), (3, vec![tomato(500.0)])] {
//!     let result = tracker.step(frame, &detections)?;
//!     rows.extend(result.mot_rows(&detections));
//! }
//! assert_eq!(rows[1].to_line(), "3,1,500,40,30,30,0.9,-1,-1,-1"); // same id after a jump
//! let map = tracker.map();
//! assert_eq!((map.objects.len(), map.objects[0].hits), (1, 2));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod association;
pub mod box_filter;
pub mod detection;
pub mod detections_file;
pub mod embedding;
pub mod error;
pub mod file_run;
pub mod gated_tracker;
pub mod io;
pub mod jde;
pub mod map;
pub mod map_eval;
pub mod mot_rows;
pub mod outputs;
pub mod ply;
pub mod position_filter;
pub mod prepared;
pub mod sequence;
pub mod sort;
pub mod track;
pub mod tracker;
pub mod xyah_filter;

pub use association::{
    AppearanceCost, CHI2_3D_95, COSINE_GATE, HybridCost, PositionCost, PositionNormalisation,
};
pub use detection::Detection;
pub use detections_file::{DetectionSequence, DetectionsFileError, FrameDetections};
pub use error::{ConfigError, TrackError};
pub use file_run::{
    FileRun, FileRunError, FileRunResult, MAP_EVAL_FILE, prepare_out, read_truth, run_file,
};
pub use gated_tracker::{
    GatedTracker, HybridConfig, HybridTracker, MotDetrConfig, MotDetrTracker, Position3dConfig,
    Position3dTracker,
};
pub use jde::{JdeConfig, JdeMotion, JdeStage, JdeTrackState, JdeTracker};
pub use map::{MapObject, ObjectMap};
pub use map_eval::{MapEvaluation, evaluate_map};
pub use mot_rows::{MotRow, to_mot_text};
pub use outputs::{OUTPUT_FILES, OutputPaths, write_outputs, write_outputs_with};
pub use ply::{ColouredPoint, MAX_SUBDIVISIONS, PlyError, PlyFormat, PlyOptions};
pub use position_filter::{PositionFilter, PositionFilterParams};
pub use sequence::{SequenceError, SequenceOutput, run_sequence};
pub use sort::{SortConfig, SortTracker};
pub use track::Track;
pub use tracker::{
    Assignment, Footprint, FrameAssociations, Needs, Tracker, TrackerKind, TrackerOptions,
};

/// Re-exported so callers can build positions and covariances without naming the version.
pub use nalgebra;
