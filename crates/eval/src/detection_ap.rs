//! Detection accuracy of a per-view detections file on its dataset: pycocotools' 12
//! numbers (the paper's Table 2 reports mAP on the real and the synthetic test sets).
//!
//! The images are the views the file holds (of `split`, when one is given); every other
//! view of the dataset is left out, so a file made for one experiment's test views is
//! scored on exactly those. The ground truth is the dataset's own COCO annotations (their
//! `area` and `iscrowd` as written), one category. A view of the file that the dataset
//! lacks is an error naming it, as is a file with no view to score.

use crate::detections::ViewDetections;
use crate::error::EvalError;
use motdetr_data::{Dataset, Split};
use motdetr_geometry::BoxXywh;
use motdetr_metrics::coco::{
    self, CocoAnnotation, CocoCategory, CocoDetection, CocoDets, CocoGt, CocoImage, CocoStats,
};

/// The one category every detection and annotation is scored in.
const TOMATO: i64 = 1;

/// pycocotools' `COCOeval(iouType="bbox")` statistics of `dets` on `dataset`, over the
/// views of `dets` that belong to `split` (all of them for `None`).
pub fn detection_accuracy(
    dataset: &Dataset,
    dets: &ViewDetections,
    split: Option<Split>,
) -> Result<CocoStats, EvalError> {
    let detections_error = |message: String| EvalError::Detections {
        file: dets.describe(),
        message,
    };
    let mut images = Vec::new();
    let mut gts = Vec::new();
    let mut results = Vec::new();
    for (name, view_dets) in &dets.views {
        let i = dataset.index_of(name).ok_or_else(|| {
            detections_error(format!(
                "view `{name}` is not in {}",
                dataset.dir().display()
            ))
        })?;
        if split.is_some_and(|s| dataset.split(i) != s) {
            continue;
        }
        // Image ids from 1, annotation ids from 1: pycocotools ignores a match to id 0.
        let image_id = images.len() as i64 + 1;
        images.push(CocoImage { id: image_id });
        for a in dataset.annotations(i) {
            let [x, y, w, h] = a.bbox;
            gts.push(CocoAnnotation {
                id: gts.len() as i64 + 1,
                image_id,
                category_id: TOMATO,
                bbox: BoxXywh::new(x, y, w, h),
                area: a.area,
                iscrowd: a.iscrowd != 0,
            });
        }
        results.extend(view_dets.iter().map(|d| CocoDetection {
            image_id,
            category_id: TOMATO,
            bbox: d.bbox_xywh(),
            score: d.score,
        }));
    }
    if images.is_empty() {
        return Err(detections_error(match split {
            Some(s) => format!("no view of the {} split to score", s.as_str()),
            None => "no view to score".into(),
        }));
    }
    let metrics = |source| EvalError::Metrics {
        at: format!("detection accuracy of {}", dets.describe()),
        source,
    };
    let categories = vec![CocoCategory {
        id: TOMATO,
        name: "tomato".into(),
    }];
    let gt = CocoGt::new(images, categories, gts).map_err(metrics)?;
    let results = CocoDets::new(results).map_err(metrics)?;
    coco::evaluate(&gt, &results).map_err(metrics)
}
