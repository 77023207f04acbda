//! Why a tracker step was refused.
//!
//! Every error is raised before the step changes any state, so a caller can report
//! it and go on with the next frame (or stop) with a consistent tracker.

use motdetr_geometry::{AssignmentError, BoxXywh};
use thiserror::Error;

/// A tracker step that could not run. `index` is the detection's position in the
/// slice given to [`crate::Tracker::step`].
#[derive(Debug, Error, Clone, PartialEq)]
pub enum TrackError {
    #[error("frame numbers start at 1 (MOTChallenge convention), got frame 0")]
    FrameZero,
    #[error("frame {frame} does not come after frame {previous}: frames must strictly increase")]
    FrameOrder { frame: u32, previous: u32 },
    #[error(
        "frame {frame}, detection {index}: the {tracker} tracker needs an embedding and the detection has none"
    )]
    MissingEmbedding {
        tracker: &'static str,
        frame: u32,
        index: usize,
    },
    #[error(
        "frame {frame}, detection {index}: the {tracker} tracker needs a 3D position and the detection has none"
    )]
    MissingPosition {
        tracker: &'static str,
        frame: u32,
        index: usize,
    },
    #[error(
        "frame {frame}, detection {index}: embedding entry {entry} is {value}: embeddings must be finite"
    )]
    NonFiniteEmbedding {
        frame: u32,
        index: usize,
        entry: usize,
        value: f32,
    },
    #[error(
        "frame {frame}, detection {index}: the embedding has zero norm, so its cosine distance is undefined"
    )]
    ZeroEmbedding { frame: u32, index: usize },
    #[error(
        "frame {frame}, detection {index}: embedding has {got} entries, earlier embeddings had {expected}"
    )]
    EmbeddingLength {
        frame: u32,
        index: usize,
        got: usize,
        expected: usize,
    },
    #[error(
        "frame {frame}, detection {index}: position [{x}, {y}, {z}] is not finite (leave it out when there is no 3D point)"
    )]
    NonFinitePosition {
        frame: u32,
        index: usize,
        x: f64,
        y: f64,
        z: f64,
    },
    #[error(
        "frame {frame}, detection {index}: box {bbox:?} must be finite with positive width and height"
    )]
    InvalidBox {
        frame: u32,
        index: usize,
        bbox: BoxXywh,
    },
    #[error("frame {frame}, detection {index}: score {score} is not finite")]
    InvalidScore {
        frame: u32,
        index: usize,
        score: f64,
    },
    #[error("frame {frame}: assignment failed: {error}")]
    Assignment { frame: u32, error: AssignmentError },
}

impl TrackError {
    /// The detection the error is about, when it is about one (for mapping back to a
    /// file line).
    pub fn detection_index(&self) -> Option<usize> {
        match self {
            TrackError::MissingEmbedding { index, .. }
            | TrackError::MissingPosition { index, .. }
            | TrackError::NonFiniteEmbedding { index, .. }
            | TrackError::ZeroEmbedding { index, .. }
            | TrackError::EmbeddingLength { index, .. }
            | TrackError::NonFinitePosition { index, .. }
            | TrackError::InvalidBox { index, .. }
            | TrackError::InvalidScore { index, .. } => Some(*index),
            _ => None,
        }
    }
}

/// A tracker configuration value out of its range.
#[derive(Debug, Error, Clone, PartialEq)]
#[error("tracker configuration: {field} = {value} is invalid: {rule}")]
pub struct ConfigError {
    pub field: &'static str,
    pub value: f64,
    pub rule: &'static str,
}

impl ConfigError {
    /// `Ok` when `value` passes `ok`.
    pub(crate) fn check(
        field: &'static str,
        value: f64,
        ok: bool,
        rule: &'static str,
    ) -> Result<(), ConfigError> {
        if ok {
            Ok(())
        } else {
            Err(ConfigError { field, value, rule })
        }
    }
}
