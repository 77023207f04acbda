//! The oracle detector: a detections set made from a dataset's ground truth. Evaluated like
//! any detector's, it separates the trackers' errors from the detector's: every box is a
//! true tomato box (score 1), every position its true 3D centre (`center_3d`, `None` where
//! the annotation has none), and every embedding the one-hot code of its identity, so
//! MOT-DETR's appearance association is perfect by construction and its row scores HOTA
//! 100. The baselines ignore the embedding: their rows are what SORT's boxes and the
//! 3D-position filter can do with perfect detections.

use crate::{EvalError, Input, ViewDetection, ViewDetections};
use motdetr_data::{CocoAnnotation, Dataset, TOMATO_CATEGORY_ID};
use std::collections::BTreeMap;

/// A tomato annotation with a box of positive size (what the metrics count).
pub(crate) fn is_scored_tomato(a: &CocoAnnotation) -> bool {
    a.category_id == TOMATO_CATEGORY_ID && a.bbox[2] > 0.0 && a.bbox[3] > 0.0
}

/// The ground truth of every view of `dataset` as detections labelled `label` (see the
/// module docs). Embeddings have one entry per identity of the dataset; identities are
/// `(seq, track_id)`, numbered in sorted order so the set does not depend on the
/// annotation order.
pub fn oracle_detections(
    dataset: &Dataset,
    label: &str,
    input: Input,
) -> Result<ViewDetections, EvalError> {
    let mut ids = BTreeMap::new();
    for i in 0..dataset.len() {
        for a in dataset.annotations(i).filter(|a| is_scored_tomato(a)) {
            ids.insert((a.seq.to_string(), a.track_id), 0usize);
        }
    }
    if ids.is_empty() {
        return Err(EvalError::Dataset {
            dir: dataset.dir().to_path_buf(),
            message: "no tomato annotations".into(),
        });
    }
    for (k, v) in ids.values_mut().enumerate() {
        *v = k;
    }
    let mut views = BTreeMap::new();
    for i in 0..dataset.len() {
        let dets = dataset
            .annotations(i)
            .filter(|a| is_scored_tomato(a))
            .map(|a| {
                let mut embedding = vec![0.0f32; ids.len()];
                embedding[ids[&(a.seq.to_string(), a.track_id)]] = 1.0;
                ViewDetection {
                    bbox: a.bbox,
                    score: 1.0,
                    embedding,
                    position: a.center_3d,
                }
            })
            .collect();
        views.insert(dataset.name(i), dets);
    }
    Ok(ViewDetections {
        model: label.to_string(),
        input,
        network: crate::detections::Network::MotDetr,
        dataset: dataset.dir().display().to_string(),
        views,
        detected_from: None,
        source: None,
    })
}
