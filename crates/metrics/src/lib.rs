//! Evaluation metrics for multi-object tracking and detection.
//!
//! The tracking metrics reproduce TrackEval (HOTA, CLEAR MOT, Identity) and the
//! detection metric reproduces pycocotools' COCOeval, number for number. Each
//! tracking metric has an evaluate-one-sequence step and a combine-sequences
//! step, as TrackEval's metric classes do. No Burn dependency: embed it in any
//! tracker's test suite.
//!
//! # Tracking metrics
//!
//! [`mot::evaluate_sequence`] takes MOTChallenge rows (read with
//! [`motchallenge::read_file`] / [`motchallenge::parse_str`], or built in code) and
//! returns every TrackEval metric of the sequence; [`mot::combine`] combines
//! sequences as TrackEval does (not the mean); [`layout::evaluate_paths`] does
//! both for files or folders in TrackEval's MOTChallenge layout.
//!
//! ```
//! use motdetr_metrics::motchallenge::{self, MotRow};
//!
//! // Ground truth: two people walking for 10 frames.
//! let gt_rows: Vec<MotRow> = (1..=10)
//!     .flat_map(|t| {
//!         let x = 5.0 * t as f64;
//!         [MotRow::new(t, 1, x, 50.0, 40.0, 100.0), MotRow::new(t, 2, 400.0 - x, 60.0, 45.0, 110.0)]
//!     })
//!     .collect();
//! // A tracker that finds both, but gives person 2 a new id from frame 6 on.
//! let tracker_text: String = gt_rows
//!     .iter()
//!     .map(|r| {
//!         let id = if r.id == 2 && r.frame >= 6 { 9 } else { 100 + r.id };
//!         format!("{},{},{},{},{},{},0.9,-1,-1,-1\n", r.frame, id, r.bbox.x + 1.0, r.bbox.y, r.bbox.w, r.bbox.h)
//!     })
//!     .collect();
//! let tracker_rows = motchallenge::parse_str(&tracker_text, "tracker.txt")?;
//!
//! let result = motdetr_metrics::mot::evaluate_sequence(&gt_rows, &tracker_rows, None)?;
//! let m = result.metrics();
//! assert_eq!(m["IDSW"], 1.0);
//! assert_eq!(m["CLR_TP"], 20.0);
//! assert!((m["MOTA"] - 0.95).abs() < 1e-12); // (20 TP - 0 FP - 1 IDSW) / 20 GT boxes
//! assert!(m["HOTA"] > 0.7 && m["HOTA"] < 0.9);
//! assert_eq!(result.per_alpha()["HOTA"].len(), 19);
//! # Ok::<(), motdetr_metrics::MetricsError>(())
//! ```

pub mod benchmark;
pub mod clear;
pub mod coco;
pub mod count;
pub mod error;
pub mod hota;
mod id_hash;
pub mod identity;
pub mod layout;
mod matching;
pub mod mot;
pub mod motchallenge;
mod numeric;
pub mod sequence;
pub mod stats;

pub use error::MetricsError;
pub use mot::{MotResult, combine, evaluate_sequence};
pub use motchallenge::MotRow;
