//! Running a tracker over a whole detections file.

use crate::detections_file::DetectionSequence;
use crate::error::TrackError;
use crate::mot_rows::MotRow;
use crate::tracker::Tracker;
use std::path::PathBuf;
use thiserror::Error;

/// A tracker error with the file line it came from.
#[derive(Debug, Error)]
pub enum SequenceError {
    #[error("{path}, line {line}: {error}")]
    AtLine {
        path: PathBuf,
        line: usize,
        error: TrackError,
    },
    #[error("{path}: {error}")]
    InFrame { path: PathBuf, error: TrackError },
}

/// What a run produced besides the tracker's final state (its map).
#[derive(Debug, Clone, PartialEq)]
pub struct SequenceOutput {
    /// MOTChallenge rows, frame by frame.
    pub rows: Vec<MotRow>,
    /// Frames stepped (1 to the last frame of the file, empty ones included).
    pub frames: u32,
    /// Detections the tracker could not associate (no 3D point for a position tracker).
    pub dropped: usize,
}

/// Steps `tracker` through frames `1..=sequence.last_frame()`, empty frames
/// included (each is a predict step).
pub fn run_sequence(
    tracker: &mut dyn Tracker,
    sequence: &DetectionSequence,
) -> Result<SequenceOutput, SequenceError> {
    let mut rows = Vec::new();
    let mut dropped = 0;
    let mut next = sequence.frames.iter().peekable();
    for frame in 1..=sequence.last_frame() {
        let (detections, lines): (&[_], &[usize]) = match next.peek() {
            Some(f) if f.frame == frame => {
                let f = next.next().expect("peeked");
                (&f.detections, &f.lines)
            }
            _ => (&[], &[]),
        };
        let result = tracker.step(frame, detections).map_err(|error| {
            match error.detection_index().and_then(|i| lines.get(i)) {
                Some(&line) => SequenceError::AtLine {
                    path: sequence.path.clone(),
                    line,
                    error,
                },
                None => SequenceError::InFrame {
                    path: sequence.path.clone(),
                    error,
                },
            }
        })?;
        dropped += result.dropped();
        rows.extend(result.mot_rows(detections));
    }
    Ok(SequenceOutput {
        rows,
        frames: sequence.last_frame(),
        dropped,
    })
}
