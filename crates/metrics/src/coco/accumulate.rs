//! COCOeval's `accumulate`: per category, area range and `maxDets`, the
//! precision sampled at the recall thresholds and the final recall.

use super::dataset::CocoGt;
use super::eval_image::{Buckets, EvalImg, evaluate_img, sort_by_descending_score};
use super::params::CocoParams;
use super::summary::CocoEvaluation;

/// `np.spacing(1)`, added to the precision's denominator.
const SPACING_1: f64 = f64::EPSILON;

pub(crate) fn accumulate(
    gt: &CocoGt,
    buckets: &Buckets<'_>,
    params: &CocoParams,
) -> CocoEvaluation {
    let t_count = params.iou_thresholds.len();
    let r_count = params.recall_thresholds.len();
    let k_count = gt.categories().len();
    let a_count = params.area_ranges.len();
    let m_count = params.max_dets.len();
    // -1 marks "no ground truth here" (absent categories, empty area ranges).
    let mut precision = vec![-1.0; t_count * r_count * k_count * a_count * m_count];
    let mut recall = vec![-1.0; t_count * k_count * a_count * m_count];
    let p_index = |t: usize, r: usize, k: usize, a: usize, m: usize| {
        (((t * r_count + r) * k_count + k) * a_count + a) * m_count + m
    };
    let r_index =
        |t: usize, k: usize, a: usize, m: usize| ((t * k_count + k) * a_count + a) * m_count + m;

    for (k, category_buckets) in buckets.per_category.iter().enumerate() {
        if category_buckets.is_empty() {
            continue;
        }
        for (a, &area) in params.area_ranges.iter().enumerate() {
            let evals: Vec<EvalImg> = category_buckets
                .iter()
                .map(|b| evaluate_img(b, area, &params.iou_thresholds))
                .collect();
            let npig = evals
                .iter()
                .flat_map(|e| e.gt_ignore.iter())
                .filter(|&&ig| !ig)
                .count();
            if npig == 0 {
                continue;
            }
            for (m, &max_det) in params.max_dets.iter().enumerate() {
                // Concatenate every image's first `max_det` detections, then a
                // stable sort by descending score across images.
                // (image position, detection position) per concatenated detection.
                let mut picked: Vec<(usize, usize, f64)> = Vec::new();
                for (ei, e) in evals.iter().enumerate() {
                    for d in 0..e.num_dets().min(max_det) {
                        picked.push((ei, d, e.dt_scores[d]));
                    }
                }
                sort_by_descending_score(&mut picked, |p| p.2);
                let nd = picked.len();
                let mut rc = vec![0.0; nd];
                let mut pr = vec![0.0; nd];
                for t in 0..t_count {
                    let (mut tp, mut fp) = (0.0f64, 0.0f64);
                    for (i, &(ei, d, _)) in picked.iter().enumerate() {
                        let e = &evals[ei];
                        let j = t * e.num_dets() + d;
                        if !e.dt_ignore[j] {
                            if e.dt_matched[j] {
                                tp += 1.0;
                            } else {
                                fp += 1.0;
                            }
                        }
                        rc[i] = tp / npig as f64;
                        pr[i] = tp / (fp + tp + SPACING_1);
                    }
                    recall[r_index(t, k, a, m)] = if nd > 0 { rc[nd - 1] } else { 0.0 };
                    // Monotone envelope, from the right.
                    for i in (1..nd).rev() {
                        if pr[i] > pr[i - 1] {
                            pr[i - 1] = pr[i];
                        }
                    }
                    // `searchsorted(rc, recThrs, side='left')`; past the end the
                    // precision stays 0 (pycocotools' `except IndexError: pass`).
                    let mut pi = 0;
                    for (ri, &r) in params.recall_thresholds.iter().enumerate() {
                        while pi < nd && rc[pi] < r {
                            pi += 1;
                        }
                        precision[p_index(t, ri, k, a, m)] = if pi < nd { pr[pi] } else { 0.0 };
                    }
                }
            }
        }
    }
    CocoEvaluation::new(
        params.clone(),
        gt.categories().iter().map(|c| c.id).collect(),
        precision,
        recall,
    )
}
