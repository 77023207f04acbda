//! COCO bbox evaluation, number for number as pycocotools' `COCOeval(iouType="bbox")`.
//!
//! * [`CocoGt`]: ground truth (images, annotations, categories), from a COCO JSON
//!   file or built from Rust values;
//! * [`CocoDets`]: a COCO results list (`image_id, category_id, bbox, score`);
//! * [`evaluate`]: the 12 numbers of `COCOeval.summarize()` as a [`CocoStats`];
//!   [`evaluate_full`] also keeps the precision/recall arrays;
//! * [`ap_at_iou`]: AP at one IoU threshold (`ap_at_iou(gt, dets, 0.5)` is the
//!   mAP@0.5 used for checkpoint selection; it equals `evaluate(..).ap50` bit for bit).
//!
//! pycocotools' steps are kept as they are, with their names in the comments, so
//! the two can be read side by side: `evaluateImg` per image, category and area
//! range ([`eval_image`]), `accumulate` ([`accumulate`]) and `summarize`
//! ([`summary`]). Where numpy's arithmetic decides the last bits (the linspace
//! thresholds, the pairwise summation inside `np.mean`) it is reproduced
//! ([`numpy`]), so the numbers agree to the bit on the reference cases, not only to
//! a tolerance.
//!
//! Where this reader is stricter than pycocotools (which would crash or silently
//! misbehave), it returns a [`MetricsError`](crate::error::MetricsError) instead:
//! duplicate annotation ids, annotations on images or categories that the file
//! does not list, negative or non-finite boxes, areas and scores.

mod accumulate;
mod dataset;
mod eval_image;
mod iou;
mod numpy;
mod params;
mod reader;
mod summary;

pub use dataset::{CocoAnnotation, CocoCategory, CocoDetection, CocoDets, CocoGt, CocoImage};
pub use params::{AreaRange, CocoParams};
pub use summary::{CocoEvaluation, CocoStats};

use crate::error::MetricsError;

/// The 12 numbers of `COCOeval(gt, dets, "bbox").evaluate(); accumulate(); summarize()`.
///
/// Errors when a detection lies on an image that `gt` does not list (pycocotools
/// asserts the same in `loadRes`).
pub fn evaluate(gt: &CocoGt, dets: &CocoDets) -> Result<CocoStats, MetricsError> {
    Ok(evaluate_full(gt, dets)?.stats())
}

/// [`evaluate`], keeping the accumulated precision and recall arrays (per IoU
/// threshold and per category values).
pub fn evaluate_full(gt: &CocoGt, dets: &CocoDets) -> Result<CocoEvaluation, MetricsError> {
    evaluate_with(gt, dets, &CocoParams::default())
}

/// `evaluate` + `accumulate` with explicit parameters. [`CocoEvaluation::stats`]
/// needs the default parameters; the arrays are valid for any.
pub fn evaluate_with(
    gt: &CocoGt,
    dets: &CocoDets,
    params: &CocoParams,
) -> Result<CocoEvaluation, MetricsError> {
    params.validate()?;
    dets.check_images(gt)?;
    let buckets = eval_image::Buckets::new(gt, dets, params);
    Ok(accumulate::accumulate(gt, &buckets, params))
}

/// Mean average precision at one IoU threshold over the categories that have
/// ground truth, area "all", 100 detections per image: pycocotools' `AP50` for
/// `iou_threshold = 0.5` (the same bits as [`evaluate`]'s `ap50`). `-1` when no
/// category has ground truth, as pycocotools.
pub fn ap_at_iou(gt: &CocoGt, dets: &CocoDets, iou_threshold: f64) -> Result<f64, MetricsError> {
    if !(0.0..=1.0).contains(&iou_threshold) {
        return Err(MetricsError::InvalidParameter {
            name: "iou_threshold",
            value: iou_threshold,
            message: "must lie in [0, 1]",
        });
    }
    let params = CocoParams {
        iou_thresholds: vec![iou_threshold],
        area_ranges: vec![AreaRange::ALL],
        max_dets: vec![100],
        ..CocoParams::default()
    };
    let evaluation = evaluate_with(gt, dets, &params)?;
    Ok(evaluation.mean_precision(None, 0, 0))
}

#[cfg(test)]
mod tests {
    use motdetr_geometry::BoxXywh;

    use super::*;

    fn gt(annotations: Vec<CocoAnnotation>, categories: &[i64]) -> CocoGt {
        CocoGt::new(
            vec![CocoImage { id: 1 }, CocoImage { id: 2 }],
            categories
                .iter()
                .map(|&id| CocoCategory {
                    id,
                    name: format!("c{id}"),
                })
                .collect(),
            annotations,
        )
        .unwrap()
    }

    fn det(image_id: i64, category_id: i64, bbox: BoxXywh, score: f64) -> CocoDetection {
        CocoDetection {
            image_id,
            category_id,
            bbox,
            score,
        }
    }

    const SMALL: BoxXywh = BoxXywh {
        x: 10.0,
        y: 10.0,
        w: 20.0,
        h: 20.0,
    };
    const MEDIUM: BoxXywh = BoxXywh {
        x: 100.0,
        y: 100.0,
        w: 50.0,
        h: 60.0,
    };
    const LARGE: BoxXywh = BoxXywh {
        x: 300.0,
        y: 200.0,
        w: 150.0,
        h: 120.0,
    };

    #[test]
    fn perfect_detections_score_one_everywhere() {
        let g = gt(
            vec![
                CocoAnnotation::new(1, 1, 1, SMALL),
                CocoAnnotation::new(2, 2, 1, MEDIUM),
                CocoAnnotation::new(3, 2, 1, LARGE),
            ],
            &[1],
        );
        let d = CocoDets::new(vec![
            det(1, 1, SMALL, 0.9),
            det(2, 1, MEDIUM, 0.8),
            det(2, 1, LARGE, 0.7),
        ])
        .unwrap();
        let s = evaluate(&g, &d).unwrap();
        // tp / (fp + tp + eps): one ulp below 1.
        let one = 1.0 / (1.0 + f64::EPSILON);
        for (name, v) in CocoStats::NAMES.iter().zip(s.to_array()) {
            let want = match *name {
                n if n.starts_with("AP") => one,
                "AR1" => 2.0 / 3.0, // one detection per image: 1 of 2 on image 2
                _ => 1.0,
            };
            assert!((v - want).abs() < 1e-15, "{name} = {v}, want {want}");
        }
    }

    #[test]
    fn half_recall_gives_51_of_101_recall_points() {
        let g = gt(
            vec![
                CocoAnnotation::new(1, 1, 1, MEDIUM),
                CocoAnnotation::new(2, 2, 1, LARGE),
            ],
            &[1],
        );
        let d = CocoDets::new(vec![det(1, 1, MEDIUM, 0.5)]).unwrap();
        let s = evaluate(&g, &d).unwrap();
        let one = 1.0 / (1.0 + f64::EPSILON);
        assert!((s.ap - 51.0 * one / 101.0).abs() < 1e-15, "{}", s.ap);
        assert_eq!(s.ar100, 0.5);
        assert_eq!((s.ap_large, s.ar_large), (0.0, 0.0));
        assert_eq!(
            (s.ap_small, s.ar_small),
            (-1.0, -1.0),
            "no small ground truth"
        );
    }

    #[test]
    fn crowd_regions_absorb_detections_without_false_positives() {
        let region = BoxXywh::new(0.0, 0.0, 400.0, 400.0);
        let inside = |x: f64| BoxXywh::new(x, 20.0, 30.0, 30.0);
        let mut crowd = CocoAnnotation::new(2, 1, 1, region);
        crowd.iscrowd = true;
        let regular = CocoAnnotation::new(1, 1, 1, LARGE);
        let dets = CocoDets::new(vec![
            det(1, 1, inside(20.0), 0.95),
            det(1, 1, inside(80.0), 0.9),
            det(1, 1, LARGE, 0.5),
        ])
        .unwrap();
        let with_crowd = evaluate(&gt(vec![regular, crowd], &[1]), &dets).unwrap();
        assert!(
            (with_crowd.ap - 1.0).abs() < 1e-15,
            "crowd matches are ignored: {}",
            with_crowd.ap
        );
        // The same region as a regular box: the two small detections are false positives.
        crowd.iscrowd = false;
        let without = evaluate(&gt(vec![regular, crowd], &[1]), &dets).unwrap();
        assert!(without.ap < 0.5, "{}", without.ap);
    }

    #[test]
    fn categories_without_ground_truth_are_left_out_or_minus_one() {
        let g = gt(vec![CocoAnnotation::new(1, 1, 1, MEDIUM)], &[1, 5]);
        let d = CocoDets::new(vec![
            det(1, 1, MEDIUM, 0.5),
            det(2, 5, MEDIUM, 0.9),
            det(2, 42, MEDIUM, 0.9),
        ])
        .unwrap();
        let e = evaluate_full(&g, &d).unwrap();
        assert_eq!(e.ap_per_category()[1], (5, -1.0));
        assert!(
            (e.stats().ap - 1.0).abs() < 1e-15,
            "category 5 (no GT) and 42 (unknown) do not count"
        );
        let no_gt = gt(vec![], &[1]);
        assert!(
            evaluate(&no_gt, &d)
                .unwrap()
                .to_array()
                .iter()
                .all(|&v| v == -1.0)
        );
        let no_categories = gt(vec![], &[]);
        assert!(
            evaluate(&no_categories, &d)
                .unwrap()
                .to_array()
                .iter()
                .all(|&v| v == -1.0)
        );
        // An empty results list: 0 where there is ground truth.
        let s = evaluate(&g, &CocoDets::new(vec![]).unwrap()).unwrap();
        assert_eq!((s.ap, s.ar100, s.ap_small), (0.0, 0.0, -1.0));
    }

    #[test]
    fn ap_at_iou_checks_its_threshold_and_matches_ap50() {
        let g = gt(
            vec![
                CocoAnnotation::new(1, 1, 1, MEDIUM),
                CocoAnnotation::new(2, 2, 1, SMALL),
            ],
            &[1],
        );
        let shifted = BoxXywh::new(MEDIUM.x + 12.0, MEDIUM.y, MEDIUM.w, MEDIUM.h);
        let d = CocoDets::new(vec![det(1, 1, shifted, 0.7), det(2, 1, SMALL, 0.4)]).unwrap();
        let s = evaluate(&g, &d).unwrap();
        assert_eq!(ap_at_iou(&g, &d, 0.5).unwrap().to_bits(), s.ap50.to_bits());
        assert_eq!(ap_at_iou(&g, &d, 0.75).unwrap().to_bits(), s.ap75.to_bits());
        for bad in [f64::NAN, -0.1, 1.5] {
            assert!(ap_at_iou(&g, &d, bad).is_err());
        }
    }

    #[test]
    fn tied_scores_keep_file_order_like_mergesort() {
        // Two detections with equal scores on one ground truth: the first in the
        // file wins the match, the second is a false positive.
        let g = gt(vec![CocoAnnotation::new(1, 1, 1, MEDIUM)], &[1]);
        let near = BoxXywh::new(MEDIUM.x + 5.0, MEDIUM.y, MEDIUM.w, MEDIUM.h); // IoU 0.82
        let a = evaluate(
            &g,
            &CocoDets::new(vec![det(1, 1, MEDIUM, 0.5), det(1, 1, near, 0.5)]).unwrap(),
        )
        .unwrap();
        let b = evaluate(
            &g,
            &CocoDets::new(vec![det(1, 1, near, 0.5), det(1, 1, MEDIUM, 0.5)]).unwrap(),
        )
        .unwrap();
        // Above IoU 0.82 only the exact box matches: first in file order it is a TP at rank 1.
        assert!(a.ap > b.ap, "{} vs {}", a.ap, b.ap);
    }
}
