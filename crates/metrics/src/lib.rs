//! Evaluation metrics for multi-object tracking and detection.
//!
//! The tracking metrics reproduce TrackEval (HOTA, CLEAR MOT, Identity) and the
//! detection metric reproduces pycocotools' COCOeval, number for number. Each
//! tracking metric has an evaluate-one-sequence step and a combine-sequences
//! step, as TrackEval's metric classes do. No Burn dependency: embed it in any
//! tracker's test suite.

pub mod benchmark;
pub mod clear;
pub mod coco;
pub mod count;
pub mod error;
pub mod hota;
pub mod identity;
mod id_hash;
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
