//! COCOeval's `_prepare`, `computeIoU` and `evaluateImg`: the greedy matching
//! of one image and category under one area range.

use std::collections::BTreeMap;

use motdetr_geometry::BoxXywh;

use super::dataset::{CocoAnnotation, CocoDets, CocoGt};
use super::iou::bb_iou;
use super::params::{AreaRange, CocoParams};

/// A detection as `loadRes` prepares it.
#[derive(Debug, Clone, Copy)]
struct PreparedDet {
    bbox: BoxXywh,
    score: f64,
    /// `loadRes` sets `area = w * h`.
    area: f64,
}

/// `_gts[imgId, catId]` and `_dts[imgId, catId]` with `computeIoU`'s matrix.
#[derive(Debug)]
pub(crate) struct Bucket<'a> {
    /// Ground truth in file order.
    gts: Vec<&'a CocoAnnotation>,
    /// Detections sorted by descending score (stable, as numpy's mergesort),
    /// cut to the largest `maxDets`.
    dts: Vec<PreparedDet>,
    /// IoU, `[D, G]` row-major: `ious[d * G + g]`.
    ious: Vec<f64>,
}

/// The non-empty buckets per category, each list in ascending image id order
/// (the order `accumulate` concatenates images in). A pair (image, category)
/// with neither ground truth nor detections is `None` in pycocotools'
/// `evalImgs` and contributes nothing, so it is not stored.
pub(crate) struct Buckets<'a> {
    pub(crate) per_category: Vec<Vec<Bucket<'a>>>,
}

impl<'a> Buckets<'a> {
    /// `_prepare` + `computeIoU` for every (image, category).
    pub(crate) fn new(gt: &'a CocoGt, dets: &CocoDets, params: &CocoParams) -> Self {
        // (category index, image index) -> (ground truths, detections), both in file order.
        type Raw<'a> = (Vec<&'a CocoAnnotation>, Vec<PreparedDet>);
        let mut raw: BTreeMap<(usize, usize), Raw<'a>> = BTreeMap::new();
        for a in gt.annotations() {
            // Both exist: CocoGt checks every annotation's image and category.
            if let (Some(k), Some(i)) =
                (gt.category_index(a.category_id), gt.image_index(a.image_id))
            {
                raw.entry((k, i)).or_default().0.push(a);
            }
        }
        for d in dets.detections() {
            // Unknown categories are skipped (pycocotools filters by `catIds`);
            // unknown images were refused before.
            if let (Some(k), Some(i)) =
                (gt.category_index(d.category_id), gt.image_index(d.image_id))
            {
                raw.entry((k, i)).or_default().1.push(PreparedDet {
                    bbox: d.bbox,
                    score: d.score,
                    area: d.bbox.w * d.bbox.h,
                });
            }
        }
        let mut per_category: Vec<Vec<Bucket<'a>>> =
            (0..gt.categories().len()).map(|_| Vec::new()).collect();
        let max_det = params.max_det();
        for ((k, _image), (gts, mut dts)) in raw {
            sort_by_descending_score(&mut dts, |d| d.score);
            dts.truncate(max_det);
            let mut ious = Vec::with_capacity(dts.len() * gts.len());
            for d in &dts {
                for g in &gts {
                    ious.push(bb_iou(d.bbox, g.bbox, g.iscrowd));
                }
            }
            per_category[k].push(Bucket { gts, dts, ious });
        }
        Self { per_category }
    }
}

/// `np.argsort(-scores, kind='mergesort')` applied: a stable sort, equal scores
/// keep their order (`-0.0 == 0.0` as in numpy).
pub(crate) fn sort_by_descending_score<T>(items: &mut [T], score: impl Fn(&T) -> f64) {
    items.sort_by(|a, b| {
        score(b)
            .partial_cmp(&score(a))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
}

/// `evaluateImg`'s result for one image, category and area range.
#[derive(Debug)]
pub(crate) struct EvalImg {
    /// `dtScores`, `[D]`, descending.
    pub(crate) dt_scores: Vec<f64>,
    /// `dtMatches != 0`, `[T, D]` row-major.
    pub(crate) dt_matched: Vec<bool>,
    /// `dtIgnore`, `[T, D]` row-major.
    pub(crate) dt_ignore: Vec<bool>,
    /// `gtIgnore`, `[G]`.
    pub(crate) gt_ignore: Vec<bool>,
}

impl EvalImg {
    pub(crate) fn num_dets(&self) -> usize {
        self.dt_scores.len()
    }
}

/// `evaluateImg(imgId, catId, aRng, maxDet)` with `maxDet = maxDets[-1]` (the
/// bucket's detections are already cut to it).
pub(crate) fn evaluate_img(
    bucket: &Bucket<'_>,
    area: AreaRange,
    iou_thresholds: &[f64],
) -> EvalImg {
    let num_gt = bucket.gts.len();
    let num_dt = bucket.dts.len();
    // `_ignore`: crowd, or area outside the range.
    let ignore: Vec<bool> = bucket
        .gts
        .iter()
        .map(|g| g.iscrowd || !area.contains(g.area))
        .collect();
    // `gtind = argsort(_ignore, mergesort)`: non-ignored first, each part in file order.
    let gt_order: Vec<usize> = (0..num_gt)
        .filter(|&g| !ignore[g])
        .chain((0..num_gt).filter(|&g| ignore[g]))
        .collect();
    let gt_ignore: Vec<bool> = gt_order.iter().map(|&g| ignore[g]).collect();
    let gt_crowd: Vec<bool> = gt_order.iter().map(|&g| bucket.gts[g].iscrowd).collect();
    // `dtMatches` holds the matched ground truth's id; 0 reads as "unmatched"
    // downstream, so a ground truth with id 0 never yields a true positive.
    let gt_id_nonzero: Vec<bool> = gt_order.iter().map(|&g| bucket.gts[g].id != 0).collect();
    let iou = |d: usize, g_sorted: usize| bucket.ious[d * num_gt + gt_order[g_sorted]];

    let t_count = iou_thresholds.len();
    let mut dt_matched = vec![false; t_count * num_dt];
    let mut dt_ignore = vec![false; t_count * num_dt];
    if num_gt > 0 && num_dt > 0 {
        let mut gt_taken = vec![false; num_gt];
        for (ti, &t) in iou_thresholds.iter().enumerate() {
            gt_taken.fill(false);
            for d in 0..num_dt {
                // Best match so far: `m = -1` is `None`.
                let mut best_iou = t.min(1.0 - 1e-10);
                let mut m: Option<usize> = None;
                for g in 0..num_gt {
                    // Already matched and not a crowd: skip.
                    if gt_taken[g] && !gt_crowd[g] {
                        continue;
                    }
                    // Matched to a regular ground truth and reaching the ignored
                    // ones (sorted last): stop.
                    if let Some(mm) = m
                        && !gt_ignore[mm]
                        && gt_ignore[g]
                    {
                        break;
                    }
                    let v = iou(d, g);
                    if v < best_iou {
                        continue;
                    }
                    best_iou = v;
                    m = Some(g);
                }
                if let Some(g) = m {
                    dt_ignore[ti * num_dt + d] = gt_ignore[g];
                    dt_matched[ti * num_dt + d] = gt_id_nonzero[g];
                    // `gtm[tind, m] = d['id']`: result ids start at 1, so always taken.
                    gt_taken[g] = true;
                }
            }
        }
    }
    // Unmatched detections outside the area range are ignored too.
    for d in 0..num_dt {
        if !area.contains(bucket.dts[d].area) {
            for ti in 0..t_count {
                let i = ti * num_dt + d;
                if !dt_matched[i] {
                    dt_ignore[i] = true;
                }
            }
        }
    }
    EvalImg {
        dt_scores: bucket.dts.iter().map(|d| d.score).collect(),
        dt_matched,
        dt_ignore,
        gt_ignore,
    }
}
