//! The detections file of `cargo xtask track`: JSON Lines, one detection a line.
//!
//! ```text
//! {"frame": 1, "bbox": [left, top, width, height], "score": 0.9, "embedding": [...], "position": [x, y, z]}
//! ```
//! `frame` counts from 1 up to [`MAX_FRAMES`]; `bbox` is in pixels; `embedding` and `position` may be
//! left out or `null`. Other keys are ignored (a detector may add its class, say).
//! Lines may come in any frame order; blank lines are skipped. Values are checked
//! by the tracker (finite box with positive size, finite score and embedding), and
//! [`crate::run_sequence`] reports those errors with the line number too.

use crate::detection::Detection;
use crate::tracker::{Needs, Requirement};
use motdetr_geometry::BoxXywh;
use nalgebra::Vector3;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The largest frame number a detections file may hold: one million frames, over 9 hours
/// at 30 frames per second. [`crate::run_sequence`] steps the tracker through every frame
/// up to the last (empty ones too, so that tracks age), so one detection at frame
/// 1000000000 would otherwise cost half a minute of CPU; the limit bounds it at about 40 ms.
pub const MAX_FRAMES: u32 = 1_000_000;

/// Why a detections file could not be read.
#[derive(Debug, Error)]
pub enum DetectionsFileError {
    #[error("{path}: {error}")]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{path}, line {line}: {message}")]
    Line {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error(
        "{path}, line {line}: the {tracker} tracker needs `{field}` and this detection has none"
    )]
    MissingField {
        path: PathBuf,
        line: usize,
        field: &'static str,
        tracker: &'static str,
    },
}

#[derive(Deserialize)]
struct DetectionLine {
    frame: u64,
    bbox: [f64; 4],
    score: f64,
    #[serde(default)]
    embedding: Option<Vec<f32>>,
    #[serde(default)]
    position: Option<[f64; 3]>,
}

/// One frame's detections with the file line of each.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameDetections {
    pub frame: u32,
    pub detections: Vec<Detection>,
    /// `lines[i]`: 1-based line of `detections[i]`.
    pub lines: Vec<usize>,
}

/// A whole detections file, grouped by frame in increasing order (frames without
/// detections are absent; [`crate::run_sequence`] steps through them anyway).
#[derive(Debug, Clone, PartialEq)]
pub struct DetectionSequence {
    pub path: PathBuf,
    pub frames: Vec<FrameDetections>,
}

impl DetectionSequence {
    /// Reads and parses a file.
    pub fn read(path: &Path) -> Result<Self, DetectionsFileError> {
        let text = std::fs::read_to_string(path).map_err(|error| DetectionsFileError::Io {
            path: path.to_path_buf(),
            error,
        })?;
        Self::parse(&text, path)
    }

    /// Parses file contents; `path` only names the file in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self, DetectionsFileError> {
        let mut records: Vec<(u32, usize, Detection)> = Vec::new();
        for (k, raw) in text.lines().enumerate() {
            let line = k + 1;
            if raw.trim().is_empty() {
                continue;
            }
            let err = |message: String| DetectionsFileError::Line {
                path: path.to_path_buf(),
                line,
                message,
            };
            let d: DetectionLine =
                serde_json::from_str(raw).map_err(|e| err(format!("malformed detection: {e}")))?;
            let frame = u32::try_from(d.frame)
                .ok()
                .filter(|f| (1..=MAX_FRAMES).contains(f))
                .ok_or_else(|| {
                    err(if d.frame == 0 {
                        "frame must be >= 1 (frames are 1-based), found 0".to_string()
                    } else {
                        format!(
                            "frame {} is above the largest supported frame number {MAX_FRAMES} \
                             (the tracker steps through every frame up to the last)",
                            d.frame
                        )
                    })
                })?;
            let [x, y, w, h] = d.bbox;
            records.push((
                frame,
                line,
                Detection {
                    bbox: BoxXywh::new(x, y, w, h),
                    score: d.score,
                    embedding: d.embedding,
                    position: d.position.map(|p| Vector3::new(p[0], p[1], p[2])),
                },
            ));
        }
        // Stable: detections of one frame keep their file order.
        records.sort_by_key(|r| r.0);
        let mut frames: Vec<FrameDetections> = Vec::new();
        for (frame, line, det) in records {
            match frames.last_mut() {
                Some(f) if f.frame == frame => {
                    f.detections.push(det);
                    f.lines.push(line);
                }
                _ => frames.push(FrameDetections {
                    frame,
                    detections: vec![det],
                    lines: vec![line],
                }),
            }
        }
        Ok(Self {
            path: path.to_path_buf(),
            frames,
        })
    }

    /// The last frame number (0 for an empty file).
    pub fn last_frame(&self) -> u32 {
        self.frames.last().map_or(0, |f| f.frame)
    }

    pub fn detection_count(&self) -> usize {
        self.frames.iter().map(|f| f.detections.len()).sum()
    }

    /// Errors on the first line (in file order) that lacks a field the tracker
    /// requires.
    pub fn check_needs(
        &self,
        tracker: &'static str,
        needs: Needs,
    ) -> Result<(), DetectionsFileError> {
        let mut first: Option<(usize, &'static str)> = None;
        for f in &self.frames {
            for (d, &line) in f.detections.iter().zip(&f.lines) {
                let missing = if needs.embedding == Requirement::Required && d.embedding.is_none() {
                    Some("embedding")
                } else if needs.position == Requirement::Required && d.position.is_none() {
                    Some("position")
                } else {
                    None
                };
                if let Some(field) = missing
                    && first.is_none_or(|(l, _)| line < l)
                {
                    first = Some((line, field));
                }
            }
        }
        match first {
            Some((line, field)) => Err(DetectionsFileError::MissingField {
                path: self.path.clone(),
                line,
                field,
                tracker,
            }),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<DetectionSequence, DetectionsFileError> {
        DetectionSequence::parse(text, Path::new("d.jsonl"))
    }

    #[test]
    fn groups_by_frame_in_order() {
        let s = parse(concat!(
            r#"{"frame": 3, "bbox": [0, 0, 1, 1], "score": 0.5}"#,
            "\n\n",
            r#"{"frame": 1, "bbox": [1, 2, 3, 4], "score": 0.9, "embedding": [1, 0], "position": [0.1, 0.2, 0.3], "class": 1}"#,
            "\n",
            r#"{"frame": 3, "bbox": [5, 5, 1, 1], "score": 0.7, "embedding": null}"#,
            "\n"
        ))
        .unwrap();
        assert_eq!(s.frames.len(), 2);
        assert_eq!(s.frames[0].frame, 1);
        assert_eq!(s.frames[0].lines, vec![3]);
        assert_eq!(s.frames[1].lines, vec![1, 4]);
        assert_eq!(s.frames[0].detections[0].embedding, Some(vec![1.0, 0.0]));
        assert_eq!(s.last_frame(), 3);
        assert_eq!(s.detection_count(), 3);
    }

    #[test]
    fn malformed_lines_name_their_number() {
        let bad = [
            (
                "{\"frame\": 1, \"bbox\": [0, 0, 1, 1], \"score\": 0.5}\n{oops",
                2,
            ),
            ("{\"frame\": 0, \"bbox\": [0, 0, 1, 1], \"score\": 0.5}", 1),
            ("\n{\"frame\": 1, \"bbox\": [0, 0, 1], \"score\": 0.5}", 2),
            ("{\"frame\": 1, \"bbox\": [0, 0, 1, 1]}", 1),
            ("{\"frame\": -2, \"bbox\": [0, 0, 1, 1], \"score\": 1}", 1),
            // Beyond the limit: refused before any frame is stepped.
            (
                "\n\n{\"frame\": 1000000000, \"bbox\": [0, 0, 1, 1], \"score\": 1}",
                3,
            ),
            (
                "{\"frame\": 99999999999, \"bbox\": [0, 0, 1, 1], \"score\": 1}",
                1,
            ),
        ];
        for (text, want) in bad {
            match parse(text) {
                Err(DetectionsFileError::Line { line, message, .. }) => {
                    assert_eq!(line, want, "{text}: {message}");
                    if text.contains("000000") {
                        assert!(message.contains("above the largest"), "{message}");
                    }
                }
                other => panic!("{text}: {other:?}"),
            }
        }
    }

    #[test]
    fn missing_required_field_names_the_first_line() {
        let s = parse(concat!(
            r#"{"frame": 2, "bbox": [0, 0, 1, 1], "score": 0.5}"#,
            "\n",
            r#"{"frame": 1, "bbox": [0, 0, 1, 1], "score": 0.5, "embedding": [1]}"#,
            "\n",
            r#"{"frame": 1, "bbox": [0, 0, 1, 1], "score": 0.5}"#,
        ))
        .unwrap();
        let needs = Needs {
            embedding: Requirement::Required,
            position: Requirement::Unused,
        };
        match s.check_needs("motdetr", needs) {
            Err(DetectionsFileError::MissingField {
                line: 1,
                field: "embedding",
                ..
            }) => {}
            other => panic!("{other:?}"),
        }
        let needs = Needs {
            embedding: Requirement::Unused,
            position: Requirement::UsedIfPresent,
        };
        assert!(s.check_needs("sort", needs).is_ok());
    }
}
