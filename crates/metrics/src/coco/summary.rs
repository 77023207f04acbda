//! COCOeval's `summarize`: the 12 standard numbers from the accumulated arrays.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::numpy;
use super::params::CocoParams;

/// What `accumulate` leaves in `COCOeval.eval`: precision `[T, R, K, A, M]` and
/// recall `[T, K, A, M]` (T IoU thresholds, R recall thresholds, K categories
/// sorted by id, A area ranges, M `maxDets`), `-1` where the category has no
/// (non-ignored) ground truth in that area range.
#[derive(Debug, Clone)]
pub struct CocoEvaluation {
    params: CocoParams,
    category_ids: Vec<i64>,
    precision: Vec<f64>,
    recall: Vec<f64>,
}

impl CocoEvaluation {
    pub(crate) fn new(
        params: CocoParams,
        category_ids: Vec<i64>,
        precision: Vec<f64>,
        recall: Vec<f64>,
    ) -> Self {
        Self {
            params,
            category_ids,
            precision,
            recall,
        }
    }

    pub fn params(&self) -> &CocoParams {
        &self.params
    }
    /// The categories (K axis), sorted by id.
    pub fn category_ids(&self) -> &[i64] {
        &self.category_ids
    }

    fn dims(&self) -> (usize, usize, usize, usize, usize) {
        (
            self.params.iou_thresholds.len(),
            self.params.recall_thresholds.len(),
            self.category_ids.len(),
            self.params.area_ranges.len(),
            self.params.max_dets.len(),
        )
    }

    /// `precision[t, r, k, a, m]` (`None` outside the array).
    pub fn precision(&self, t: usize, r: usize, k: usize, a: usize, m: usize) -> Option<f64> {
        let (tn, rn, kn, an, mn) = self.dims();
        (t < tn && r < rn && k < kn && a < an && m < mn)
            .then(|| self.precision[(((t * rn + r) * kn + k) * an + a) * mn + m])
    }

    /// `recall[t, k, a, m]` (`None` outside the array).
    pub fn recall(&self, t: usize, k: usize, a: usize, m: usize) -> Option<f64> {
        let (tn, _, kn, an, mn) = self.dims();
        (t < tn && k < kn && a < an && m < mn)
            .then(|| self.recall[((t * kn + k) * an + a) * mn + m])
    }

    /// The IoU threshold indices `np.where(iouThr == p.iouThrs)` selects (all when `None`).
    fn threshold_indices(&self, iou_threshold: Option<f64>) -> Vec<usize> {
        let thresholds = &self.params.iou_thresholds;
        match iou_threshold {
            None => (0..thresholds.len()).collect(),
            Some(v) => (0..thresholds.len())
                .filter(|&t| thresholds[t] == v)
                .collect(),
        }
    }

    /// `_summarize(ap=1, iouThr, areaRng, maxDets)` by indices: the mean of the
    /// precision entries `> -1` over the selected thresholds, all recall points
    /// and all categories (numpy's summation order), or `-1` if there are none.
    pub fn mean_precision(&self, iou_threshold: Option<f64>, area: usize, max_det: usize) -> f64 {
        let (_, rn, kn, _, _) = self.dims();
        let mut values = Vec::new();
        for t in self.threshold_indices(iou_threshold) {
            for r in 0..rn {
                for k in 0..kn {
                    if let Some(v) = self.precision(t, r, k, area, max_det) {
                        values.push(v);
                    }
                }
            }
        }
        mean_of_valid(values)
    }

    /// `_summarize(ap=0, ...)`: the same over the recall entries.
    pub fn mean_recall(&self, iou_threshold: Option<f64>, area: usize, max_det: usize) -> f64 {
        let (_, _, kn, _, _) = self.dims();
        let mut values = Vec::new();
        for t in self.threshold_indices(iou_threshold) {
            for k in 0..kn {
                if let Some(v) = self.recall(t, k, area, max_det) {
                    values.push(v);
                }
            }
        }
        mean_of_valid(values)
    }

    fn area_index(&self, label: &str) -> Option<usize> {
        self.params
            .area_ranges
            .iter()
            .position(|a| a.label == label)
    }

    /// `summarize()`'s 12 numbers. They mean what their names say under
    /// [`CocoParams::default`]; as in pycocotools the `maxDets` used are the
    /// first, second and third entries, and a missing area label or `maxDets`
    /// entry gives `-1`.
    pub fn stats(&self) -> CocoStats {
        let md = &self.params.max_dets;
        let md_index = |i: usize| (i < md.len()).then_some(i);
        let ap = |thr: Option<f64>, area: &str, m: Option<usize>| match (self.area_index(area), m) {
            (Some(a), Some(m)) => self.mean_precision(thr, a, m),
            _ => -1.0,
        };
        let ar = |area: &str, m: Option<usize>| match (self.area_index(area), m) {
            (Some(a), Some(m)) => self.mean_recall(None, a, m),
            _ => -1.0,
        };
        let m100 = md_index(2);
        CocoStats {
            ap: ap(None, "all", m100),
            ap50: ap(Some(0.5), "all", m100),
            ap75: ap(Some(0.75), "all", m100),
            ap_small: ap(None, "small", m100),
            ap_medium: ap(None, "medium", m100),
            ap_large: ap(None, "large", m100),
            ar1: ar("all", md_index(0)),
            ar10: ar("all", md_index(1)),
            ar100: ar("all", m100),
            ar_small: ar("small", m100),
            ar_medium: ar("medium", m100),
            ar_large: ar("large", m100),
        }
    }

    /// AP (area "all", the largest `maxDets`) at each IoU threshold:
    /// `(threshold, mean of precision[t, :, :, all, -1] > -1)`.
    pub fn ap_per_iou_threshold(&self) -> Vec<(f64, f64)> {
        let (a, m) = (
            self.area_index("all").unwrap_or(0),
            self.params.max_dets.len() - 1,
        );
        let (_, rn, kn, _, _) = self.dims();
        self.params
            .iou_thresholds
            .iter()
            .enumerate()
            .map(|(t, &thr)| {
                let mut values = Vec::with_capacity(rn * kn);
                for r in 0..rn {
                    for k in 0..kn {
                        values.extend(self.precision(t, r, k, a, m));
                    }
                }
                (thr, mean_of_valid(values))
            })
            .collect()
    }

    /// AP averaged over the IoU thresholds (area "all", the largest `maxDets`)
    /// for each category: `(category id, mean of precision[:, :, k, all, -1] > -1)`,
    /// `-1` for a category without ground truth.
    pub fn ap_per_category(&self) -> Vec<(i64, f64)> {
        let (a, m) = (
            self.area_index("all").unwrap_or(0),
            self.params.max_dets.len() - 1,
        );
        let (tn, rn, _, _, _) = self.dims();
        self.category_ids
            .iter()
            .enumerate()
            .map(|(k, &id)| {
                let mut values = Vec::with_capacity(tn * rn);
                for t in 0..tn {
                    for r in 0..rn {
                        values.extend(self.precision(t, r, k, a, m));
                    }
                }
                (id, mean_of_valid(values))
            })
            .collect()
    }
}

/// `np.mean(s[s > -1])`, or `-1` when nothing is left.
fn mean_of_valid(mut values: Vec<f64>) -> f64 {
    values.retain(|&v| v > -1.0);
    if values.is_empty() {
        -1.0
    } else {
        numpy::mean(&values)
    }
}

/// The 12 numbers of pycocotools' `COCOeval.summarize()` (`stats[0..12]`), in
/// its order. Serialises with the names of the reference files (`AP`, `AP50`,
/// ..., `AR_large`). `-1` means "no ground truth to measure against" (e.g.
/// `ap_small` when no box is small).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CocoStats {
    /// AP @ IoU 0.50:0.95, area all, 100 detections.
    #[serde(rename = "AP")]
    pub ap: f64,
    /// AP @ IoU 0.50.
    #[serde(rename = "AP50")]
    pub ap50: f64,
    /// AP @ IoU 0.75.
    #[serde(rename = "AP75")]
    pub ap75: f64,
    /// AP for areas in [0, 32^2].
    #[serde(rename = "AP_small")]
    pub ap_small: f64,
    /// AP for areas in [32^2, 96^2].
    #[serde(rename = "AP_medium")]
    pub ap_medium: f64,
    /// AP for areas in [96^2, 1e10].
    #[serde(rename = "AP_large")]
    pub ap_large: f64,
    /// AR @ IoU 0.50:0.95 with 1 detection per image.
    #[serde(rename = "AR1")]
    pub ar1: f64,
    /// AR with 10 detections per image.
    #[serde(rename = "AR10")]
    pub ar10: f64,
    /// AR with 100 detections per image.
    #[serde(rename = "AR100")]
    pub ar100: f64,
    #[serde(rename = "AR_small")]
    pub ar_small: f64,
    #[serde(rename = "AR_medium")]
    pub ar_medium: f64,
    #[serde(rename = "AR_large")]
    pub ar_large: f64,
}

impl CocoStats {
    /// The names, in `stats` order, as the reference `expected.json` files spell them.
    pub const NAMES: [&'static str; 12] = [
        "AP",
        "AP50",
        "AP75",
        "AP_small",
        "AP_medium",
        "AP_large",
        "AR1",
        "AR10",
        "AR100",
        "AR_small",
        "AR_medium",
        "AR_large",
    ];

    /// pycocotools' `stats` array.
    pub fn to_array(&self) -> [f64; 12] {
        [
            self.ap,
            self.ap50,
            self.ap75,
            self.ap_small,
            self.ap_medium,
            self.ap_large,
            self.ar1,
            self.ar10,
            self.ar100,
            self.ar_small,
            self.ar_medium,
            self.ar_large,
        ]
    }

    /// Inverse of [`CocoStats::to_array`].
    pub fn from_array(s: [f64; 12]) -> Self {
        Self {
            ap: s[0],
            ap50: s[1],
            ap75: s[2],
            ap_small: s[3],
            ap_medium: s[4],
            ap_large: s[5],
            ar1: s[6],
            ar10: s[7],
            ar100: s[8],
            ar_small: s[9],
            ar_medium: s[10],
            ar_large: s[11],
        }
    }

    /// Name -> value, names as [`CocoStats::NAMES`].
    pub fn to_map(&self) -> BTreeMap<String, f64> {
        Self::NAMES
            .iter()
            .zip(self.to_array())
            .map(|(n, v)| (n.to_string(), v))
            .collect()
    }

    /// The value named `name` (one of [`CocoStats::NAMES`]).
    pub fn get(&self, name: &str) -> Option<f64> {
        Self::NAMES
            .iter()
            .position(|n| *n == name)
            .map(|i| self.to_array()[i])
    }

    /// The 12 lines `summarize()` prints, character for character (no trailing newline).
    pub fn summary_table(&self) -> String {
        // (is AP, IoU column, area label, maxDets)
        const ROWS: [(bool, &str, &str, usize); 12] = [
            (true, "0.50:0.95", "all", 100),
            (true, "0.50", "all", 100),
            (true, "0.75", "all", 100),
            (true, "0.50:0.95", "small", 100),
            (true, "0.50:0.95", "medium", 100),
            (true, "0.50:0.95", "large", 100),
            (false, "0.50:0.95", "all", 1),
            (false, "0.50:0.95", "all", 10),
            (false, "0.50:0.95", "all", 100),
            (false, "0.50:0.95", "small", 100),
            (false, "0.50:0.95", "medium", 100),
            (false, "0.50:0.95", "large", 100),
        ];
        ROWS.iter()
            .zip(self.to_array())
            .map(|(&(is_ap, iou, area, max_dets), v)| {
                let (title, kind) = if is_ap {
                    ("Average Precision", "(AP)")
                } else {
                    ("Average Recall", "(AR)")
                };
                format!(" {title:<18} {kind} @[ IoU={iou:<9} | area={area:>6} | maxDets={max_dets:>3} ] = {v:.3}")
            })
            .collect::<Vec<_>>()
            .join("\n")
    }
}
