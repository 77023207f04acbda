//! The evaluation's error type. Every variant names what is at fault: the [`crate::Options`]
//! field, the detections file (and view, detection index, field), the dataset folder, or
//! the experiment, repetition, method, sequence and frame a lower crate's error came from.
//!
//! Option errors name the *field* (`min_score`, `tracker.cosine_gate`), never a command-line
//! flag: a program that builds [`crate::Options`] from its own flags renders them with
//! [`EvalError::render`] and its own names.

use motdetr_data::DataError;
use motdetr_geometry::NoiseError;
use motdetr_metrics::MetricsError;
use motdetr_track::map_eval::MapEvalError;
use motdetr_track::{ConfigError, TrackError};
use std::path::PathBuf;

/// Anything that can go wrong in an evaluation, a detections file or the online pipeline.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// An option out of its range. `field` is the [`crate::Options`] field, dotted for nested
    /// settings (`tracker.filter.measurement_variance`, `box_refine.min_iou`).
    #[error("option `{field}`: {message}")]
    Option {
        field: &'static str,
        message: String,
    },
    /// Two options that cannot be combined (both [`crate::Options`] fields); `value` is the
    /// other field's value as its name says it (`median`), empty where the name suffices.
    #[error(
        "option `{field}` conflicts with `{other}`{}: {message}",
        prefixed(value)
    )]
    Conflict {
        field: &'static str,
        other: &'static str,
        value: String,
        message: String,
    },
    /// A detections file or set that breaks the format, or lacks a view. `file` describes it
    /// ([`crate::ViewDetections::describe`]); the message names the view, index and field.
    #[error("{file}: {message}")]
    Detections { file: String, message: String },
    /// A dataset that cannot serve the request (no test views, a view it lacks, no depth).
    #[error("{}: {message}", dir.display())]
    Dataset { dir: PathBuf, message: String },
    /// Reading or writing `path` failed.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// `path` is not valid JSON, or not the expected document.
    #[error("{}: invalid JSON: {source}", path.display())]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    /// The data crate refused (its error names the file); `at` says what was being done.
    #[error("{}{source}", prefix(at))]
    Data {
        at: String,
        #[source]
        source: DataError,
    },
    /// A recording could not be written (feature `rerun`); `at` says which.
    #[cfg(feature = "rerun")]
    #[error("{}{source}", prefix(at))]
    Recording {
        at: String,
        #[source]
        source: motdetr_viz::VizError,
    },
    /// A tracker step was refused; `at` names experiment, repetition, method, sequence.
    #[error("{}{source}", prefix(at))]
    Track {
        at: String,
        #[source]
        source: TrackError,
    },
    /// A tracker setting out of the track crate's range; `at` names the table row.
    #[error("{}{source}", prefix(at))]
    TrackerConfig {
        at: String,
        #[source]
        source: ConfigError,
    },
    /// Scoring a sequence failed; `at` names the tracker rows scored.
    #[error("{}{source}", prefix(at))]
    Metrics {
        at: String,
        #[source]
        source: MetricsError,
    },
    /// Scoring a 3D map failed.
    #[error("{}{source}", prefix(at))]
    Map {
        at: String,
        #[source]
        source: MapEvalError,
    },
    /// Drawing camera-pose noise failed; `at` names sequence, frame and view.
    #[error("{}{source}", prefix(at))]
    PoseNoise {
        at: String,
        #[source]
        source: NoiseError,
    },
    /// The detector of a [`crate::Pipeline`] failed on a view.
    #[error("{}{message}", prefix(at))]
    Detector { at: String, message: String },
    /// The network failed (loading a checkpoint, detecting in a view).
    #[cfg(feature = "model")]
    #[error("{}{source}", prefix(at))]
    Model {
        at: String,
        #[source]
        source: motdetr_model::ModelError,
    },
}

fn prefixed(value: &str) -> String {
    if value.is_empty() {
        String::new()
    } else {
        format!(" {value}")
    }
}

fn prefix(at: &str) -> String {
    if at.is_empty() {
        String::new()
    } else {
        format!("{at}: ")
    }
}

impl EvalError {
    pub(crate) fn option(field: &'static str, message: impl Into<String>) -> Self {
        Self::Option {
            field,
            message: message.into(),
        }
    }

    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn data(at: impl Into<String>, source: DataError) -> Self {
        Self::Data {
            at: at.into(),
            source,
        }
    }

    /// The message with option fields written as `name(field)` (a program's flag names);
    /// every other error as [`std::fmt::Display`] writes it.
    pub fn render(&self, name: &dyn Fn(&'static str) -> String) -> String {
        match self {
            Self::Option { field, message } => format!("{} {message}", name(field)),
            Self::Conflict {
                field,
                other,
                value,
                message,
            } => format!(
                "{} cannot be combined with {}{}: {message}",
                name(field),
                name(other),
                prefixed(value)
            ),
            other => other.to_string(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn render_maps_fields_and_leaves_other_errors_alone() {
        let flag = |f: &'static str| format!("--{}", f.replace('_', "-"));
        let e = EvalError::option("min_score", "1.5 must be in [0, 1)");
        assert_eq!(e.to_string(), "option `min_score`: 1.5 must be in [0, 1)");
        assert_eq!(e.render(&flag), "--min-score 1.5 must be in [0, 1)");
        let e = EvalError::Conflict {
            field: "box_refine",
            other: "positions",
            value: "file".into(),
            message: "why".into(),
        };
        assert_eq!(
            e.to_string(),
            "option `box_refine` conflicts with `positions` file: why"
        );
        assert_eq!(
            e.render(&flag),
            "--box-refine cannot be combined with --positions file: why"
        );
        let e = EvalError::Dataset {
            dir: "d".into(),
            message: "no test views".into(),
        };
        assert_eq!(e.render(&flag), "d: no test views");
        let e = EvalError::Detector {
            at: String::new(),
            message: "m".into(),
        };
        assert_eq!(e.to_string(), "m");
    }
}
