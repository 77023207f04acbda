//! COCOeval's `Params` for `iouType="bbox"` (`setDetParams`).

use super::numpy::linspace;
use crate::error::MetricsError;

/// A range of box areas, inclusive at both ends, as pycocotools' `areaRng`: a
/// ground-truth box whose `area` field lies outside is ignored, and so is an
/// unmatched detection whose `w * h` lies outside.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AreaRange {
    /// `areaRngLbl`: what `summarize` looks the range up by.
    pub label: &'static str,
    pub min: f64,
    pub max: f64,
}

impl AreaRange {
    /// `[0 ** 2, 1e5 ** 2]`.
    pub const ALL: AreaRange = AreaRange {
        label: "all",
        min: 0.0,
        max: 1e10,
    };
    /// `[0 ** 2, 32 ** 2]`.
    pub const SMALL: AreaRange = AreaRange {
        label: "small",
        min: 0.0,
        max: 1024.0,
    };
    /// `[32 ** 2, 96 ** 2]`.
    pub const MEDIUM: AreaRange = AreaRange {
        label: "medium",
        min: 1024.0,
        max: 9216.0,
    };
    /// `[96 ** 2, 1e5 ** 2]`.
    pub const LARGE: AreaRange = AreaRange {
        label: "large",
        min: 9216.0,
        max: 1e10,
    };

    /// pycocotools' test, `not (area < min or area > max)`.
    pub fn contains(&self, area: f64) -> bool {
        !(area < self.min || area > self.max)
    }
}

/// Evaluation parameters. `Default` is pycocotools' bbox default, the only
/// setting under which [`CocoEvaluation::stats`](super::CocoEvaluation::stats)
/// means the 12 standard numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct CocoParams {
    /// `iouThrs`: `np.linspace(.5, .95, 10)`. A detection matches at `t` when
    /// `IoU >= min(t, 1 - 1e-10)`.
    pub iou_thresholds: Vec<f64>,
    /// `recThrs`: `np.linspace(0, 1, 101)`, ascending.
    pub recall_thresholds: Vec<f64>,
    /// `maxDets`: `[1, 10, 100]`, ascending; the last also caps the detections
    /// that are matched per image and category.
    pub max_dets: Vec<usize>,
    /// `areaRng`: all, small, medium, large.
    pub area_ranges: Vec<AreaRange>,
}

impl Default for CocoParams {
    fn default() -> Self {
        Self {
            iou_thresholds: linspace(0.5, 0.95, 10),
            recall_thresholds: linspace(0.0, 1.0, 101),
            max_dets: vec![1, 10, 100],
            area_ranges: vec![
                AreaRange::ALL,
                AreaRange::SMALL,
                AreaRange::MEDIUM,
                AreaRange::LARGE,
            ],
        }
    }
}

impl CocoParams {
    /// The largest `maxDets` (pycocotools' `p.maxDets[-1]`).
    pub(crate) fn max_det(&self) -> usize {
        self.max_dets.last().copied().unwrap_or(0)
    }

    /// Refuses what pycocotools would silently mis-evaluate: thresholds outside
    /// [0, 1] or NaN, unsorted recall thresholds or `maxDets`, empty lists.
    pub fn validate(&self) -> Result<(), MetricsError> {
        let bad = |name, value: f64, message| {
            Err(MetricsError::InvalidParameter {
                name,
                value,
                message,
            })
        };
        if self.iou_thresholds.is_empty() {
            return bad("iou_thresholds", f64::NAN, "needs at least one threshold");
        }
        for &t in &self.iou_thresholds {
            if !(0.0..=1.0).contains(&t) {
                return bad("iou_thresholds", t, "must lie in [0, 1]");
            }
        }
        if self.recall_thresholds.is_empty() {
            return bad(
                "recall_thresholds",
                f64::NAN,
                "needs at least one threshold",
            );
        }
        for (i, &r) in self.recall_thresholds.iter().enumerate() {
            if !(0.0..=1.0).contains(&r) {
                return bad("recall_thresholds", r, "must lie in [0, 1]");
            }
            if i > 0 && r < self.recall_thresholds[i - 1] {
                return bad("recall_thresholds", r, "must be ascending");
            }
        }
        if self.max_dets.is_empty() {
            return bad("max_dets", f64::NAN, "needs at least one value");
        }
        for w in self.max_dets.windows(2) {
            if w[1] < w[0] {
                return bad("max_dets", w[1] as f64, "must be ascending");
            }
        }
        if self.area_ranges.is_empty() {
            return bad("area_ranges", f64::NAN, "needs at least one range");
        }
        for a in &self.area_ranges {
            if a.min.is_nan() || a.max.is_nan() || a.min > a.max {
                return bad("area_ranges", a.min, "needs min <= max, no NaN");
            }
        }
        Ok(())
    }
}
