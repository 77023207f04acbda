//! Evaluation metrics for multi-object tracking and detection.
//!
//! The tracking metrics reproduce TrackEval (HOTA, CLEAR MOT, Identity) and the
//! detection metric reproduces pycocotools' COCOeval, number for number. Each
//! tracking metric has an evaluate-one-sequence step and a combine-sequences
//! step, as TrackEval's metric classes do. No Burn dependency: embed it in any
//! tracker's test suite.
