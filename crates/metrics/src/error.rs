//! The one error type of the metrics crate.
//!
//! Every variant names where the problem is (file and line, sequence, frame or
//! field), so a user can fix the input without reading our code. Bad input is
//! always an `Err`, never a panic.

use std::path::PathBuf;

use motdetr_geometry::AssignmentError;
use thiserror::Error;

/// Which side of an evaluation a row or file belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    GroundTruth,
    Tracker,
}

impl std::fmt::Display for Side {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Side::GroundTruth => "ground-truth",
            Side::Tracker => "tracker",
        })
    }
}

/// Why reading or evaluating failed.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum MetricsError {
    /// A file could not be read or written.
    // The cause is in the message, not chained as `source`: callers that print the
    // whole chain (anyhow's `{:#}`) would otherwise show it twice.
    #[error("{}: {cause}", path.display())]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },

    /// A MOTChallenge line that cannot be used (too few columns, not a number,
    /// NaN, non-positive width/height, frame < 1, non-integer id).
    #[error("{source_name}:{line}: {message}")]
    Parse {
        /// The file (or the label the caller gave to `parse_str`).
        source_name: String,
        /// 1-based line number.
        line: usize,
        message: String,
    },

    /// The same id twice in one frame of one file (TrackEval refuses this too).
    #[error(
        "{source_name}:{line}: id {id} appears twice in frame {frame} (first at line {first_line})"
    )]
    DuplicateIdInFile {
        source_name: String,
        line: usize,
        first_line: usize,
        frame: u32,
        id: i64,
    },

    /// A `seqinfo.ini` without a usable `seqLength`.
    #[error("{}: {message}", path.display())]
    SeqInfo { path: PathBuf, message: String },

    /// A row handed to the evaluator that cannot be evaluated (rows built in
    /// code rather than read from a file: non-finite or non-positive box, frame 0).
    #[error("{side} row {index} (frame {frame}, id {id}): {message}")]
    InvalidRow {
        side: Side,
        /// 0-based position in the slice passed in.
        index: usize,
        frame: u32,
        id: i64,
        message: String,
    },

    /// The same id twice in one frame of the rows handed to the evaluator.
    #[error("{side} rows: id {id} appears twice in frame {frame}")]
    DuplicateId { side: Side, frame: u32, id: i64 },

    /// A sequence length above [`crate::motchallenge::MAX_FRAMES`].
    #[error(
        "a sequence of {num_frames} frames is longer than the supported {max} frames",
        max = crate::motchallenge::MAX_FRAMES
    )]
    TooManyFrames { num_frames: usize },

    /// A row lies after the sequence's last frame (`seqLength` / `num_frames`).
    #[error(
        "{side} row {index} (id {id}) is in frame {frame}, but the sequence has only {num_frames} frames"
    )]
    FrameOutOfRange {
        side: Side,
        index: usize,
        frame: u32,
        id: i64,
        num_frames: usize,
    },

    /// A sequence of the ground truth has no tracker file (TrackEval refuses this too).
    #[error("sequence {sequence}: tracker file {} does not exist", path.display())]
    MissingTrackerSequence { sequence: String, path: PathBuf },

    /// A folder that is not in TrackEval's MOTChallenge layout.
    #[error("{}: {message}", path.display())]
    Layout { path: PathBuf, message: String },

    /// Evaluating one sequence of a folder failed; wraps the cause with the name.
    #[error("sequence {sequence}: {source}")]
    Sequence {
        sequence: String,
        #[source]
        source: Box<MetricsError>,
    },

    /// The assignment solver refused a matrix (cannot happen with finite IoUs;
    /// reported instead of panicking).
    #[error("assignment failed: {0}")]
    Assignment(#[from] AssignmentError),

    /// A COCO file (ground truth or results list) that is not valid JSON. The
    /// parser's message (with line and column) is in the text, not chained as a
    /// `source`, so `{:#}` does not print it twice.
    #[error("{source_name}: malformed JSON: {error}")]
    CocoJson {
        source_name: String,
        error: serde_json::Error,
    },

    /// A COCO field that is missing, of the wrong type or out of range; `field`
    /// is a path such as `annotations[3].bbox[2]`.
    #[error("{source_name}: {field}: {message}")]
    CocoField {
        source_name: String,
        field: String,
        message: String,
    },

    /// A detection on an image the ground truth does not list (pycocotools'
    /// `loadRes` asserts the same).
    #[error(
        "{source_name}: {field}: image_id {image_id} is not an image of the ground truth {gt_name}"
    )]
    CocoUnknownImage {
        source_name: String,
        field: String,
        image_id: i64,
        gt_name: String,
    },

    /// Samples that a statistical test cannot use (fewer than 2 values, NaN).
    #[error("statistics: {what}: {message}")]
    Stats { what: String, message: String },

    /// A parameter outside its domain (an IoU threshold outside [0, 1], a
    /// significance level outside (0, 1)).
    #[error("invalid parameter {name} = {value}: {message}")]
    InvalidParameter {
        name: &'static str,
        value: f64,
        message: &'static str,
    },
}
