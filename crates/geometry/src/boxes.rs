//! Axis-aligned 2D boxes, in pixels or normalised units.
//!
//! Three conventions meet in this project:
//! * [`BoxXywh`]: top-left corner + size, as MOTChallenge rows and COCO `bbox` store them;
//! * [`BoxXyxy`]: two corners, what IoU, GIoU and NMS are computed on;
//! * [`BoxCxcywh`]: centre + size, what DETR's box head predicts (normalised to [0, 1]).
//!
//! IoU follows TrackEval's arithmetic exactly (corners first, areas from the
//! corners, zero when an area or the union is `<= f64::EPSILON`), because the
//! metrics threshold IoU at values such as 0.5 and a different rounding order
//! would flip matches that sit on the threshold.

use serde::{Deserialize, Serialize};

/// `(x, y)` top-left corner and `(w, h)` size.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct BoxXywh {
    pub x: f64,
    pub y: f64,
    pub w: f64,
    pub h: f64,
}

/// `(x0, y0)` top-left and `(x1, y1)` bottom-right corners.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct BoxXyxy {
    pub x0: f64,
    pub y0: f64,
    pub x1: f64,
    pub y1: f64,
}

/// `(cx, cy)` centre and `(w, h)` size.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct BoxCxcywh {
    pub cx: f64,
    pub cy: f64,
    pub w: f64,
    pub h: f64,
}

impl BoxXywh {
    pub fn new(x: f64, y: f64, w: f64, h: f64) -> Self {
        Self { x, y, w, h }
    }
    pub fn to_xyxy(self) -> BoxXyxy {
        BoxXyxy {
            x0: self.x,
            y0: self.y,
            x1: self.x + self.w,
            y1: self.y + self.h,
        }
    }
    pub fn to_cxcywh(self) -> BoxCxcywh {
        BoxCxcywh {
            cx: self.x + 0.5 * self.w,
            cy: self.y + 0.5 * self.h,
            w: self.w,
            h: self.h,
        }
    }
    pub fn area(self) -> f64 {
        self.w * self.h
    }
    /// Centre of the box.
    pub fn centre(self) -> (f64, f64) {
        (self.x + 0.5 * self.w, self.y + 0.5 * self.h)
    }
    /// True when every coordinate is finite and the size is positive.
    pub fn is_valid(self) -> bool {
        [self.x, self.y, self.w, self.h]
            .iter()
            .all(|v| v.is_finite())
            && self.w > 0.0
            && self.h > 0.0
    }
    /// Multiplies x and w by `sx`, y and h by `sy` (pixels <-> normalised units).
    pub fn scale(self, sx: f64, sy: f64) -> Self {
        Self {
            x: self.x * sx,
            y: self.y * sy,
            w: self.w * sx,
            h: self.h * sy,
        }
    }
}

impl BoxXyxy {
    pub fn new(x0: f64, y0: f64, x1: f64, y1: f64) -> Self {
        Self { x0, y0, x1, y1 }
    }
    pub fn to_xywh(self) -> BoxXywh {
        BoxXywh {
            x: self.x0,
            y: self.y0,
            w: self.x1 - self.x0,
            h: self.y1 - self.y0,
        }
    }
    pub fn to_cxcywh(self) -> BoxCxcywh {
        self.to_xywh().to_cxcywh()
    }
    /// Area from the corners; negative extents count as empty.
    pub fn area(self) -> f64 {
        (self.x1 - self.x0).max(0.0) * (self.y1 - self.y0).max(0.0)
    }
    /// Clips the box to `[0, width] x [0, height]`; it may become empty.
    pub fn clip(self, width: f64, height: f64) -> Self {
        Self {
            x0: self.x0.clamp(0.0, width),
            y0: self.y0.clamp(0.0, height),
            x1: self.x1.clamp(0.0, width),
            y1: self.y1.clamp(0.0, height),
        }
    }
    /// True when the box has zero (or negative) width or height.
    pub fn is_empty(self) -> bool {
        !(self.x1 > self.x0 && self.y1 > self.y0)
    }
    /// Smallest box holding both.
    pub fn union_hull(self, o: Self) -> Self {
        Self {
            x0: self.x0.min(o.x0),
            y0: self.y0.min(o.y0),
            x1: self.x1.max(o.x1),
            y1: self.y1.max(o.y1),
        }
    }
}

impl BoxCxcywh {
    pub fn new(cx: f64, cy: f64, w: f64, h: f64) -> Self {
        Self { cx, cy, w, h }
    }
    pub fn to_xyxy(self) -> BoxXyxy {
        BoxXyxy {
            x0: self.cx - 0.5 * self.w,
            y0: self.cy - 0.5 * self.h,
            x1: self.cx + 0.5 * self.w,
            y1: self.cy + 0.5 * self.h,
        }
    }
    pub fn to_xywh(self) -> BoxXywh {
        BoxXywh {
            x: self.cx - 0.5 * self.w,
            y: self.cy - 0.5 * self.h,
            w: self.w,
            h: self.h,
        }
    }
}

/// IoU of two `xywh` boxes with TrackEval's arithmetic (see the module docs).
pub fn iou_xywh(a: BoxXywh, b: BoxXywh) -> f64 {
    iou_xyxy(a.to_xywh_corners(), b.to_xywh_corners())
}

impl BoxXywh {
    // TrackEval converts `w` to `x1 = x + w` before anything else; keeping that order
    // reproduces its rounding bit for bit.
    fn to_xywh_corners(self) -> BoxXyxy {
        self.to_xyxy()
    }
}

/// IoU of two `xyxy` boxes; 0 when either area or the union is `<= f64::EPSILON`.
pub fn iou_xyxy(a: BoxXyxy, b: BoxXyxy) -> f64 {
    let eps = f64::EPSILON;
    let iw = (a.x1.min(b.x1) - a.x0.max(b.x0)).max(0.0);
    let ih = (a.y1.min(b.y1) - a.y0.max(b.y0)).max(0.0);
    let inter = iw * ih;
    let area_a = (a.x1 - a.x0) * (a.y1 - a.y0);
    let area_b = (b.x1 - b.x0) * (b.y1 - b.y0);
    let union = area_a + area_b - inter;
    if area_a <= eps || area_b <= eps || union <= eps {
        return 0.0;
    }
    inter / union
}

/// Generalised IoU (Rezatofighi et al. 2019), in `[-1, 1]`, as DETR's loss uses it.
/// Degenerate boxes (zero hull) give `iou` alone.
pub fn giou_xyxy(a: BoxXyxy, b: BoxXyxy) -> f64 {
    let iw = (a.x1.min(b.x1) - a.x0.max(b.x0)).max(0.0);
    let ih = (a.y1.min(b.y1) - a.y0.max(b.y0)).max(0.0);
    let inter = iw * ih;
    let union = a.area() + b.area() - inter;
    let iou = if union > 0.0 { inter / union } else { 0.0 };
    let hull = a.union_hull(b).area();
    if hull <= 0.0 {
        return iou;
    }
    iou - (hull - union) / hull
}

/// Greedy non-maximum suppression, torchvision's rule: visit boxes by descending
/// score and drop every later box whose IoU with a kept one is `> iou_threshold`.
/// Returns the indices kept, best first. Ties in score keep input order. NaN
/// scores sort last.
pub fn nms(boxes: &[BoxXyxy], scores: &[f64], iou_threshold: f64) -> Vec<usize> {
    assert_eq!(boxes.len(), scores.len(), "nms: one score per box");
    let mut order: Vec<usize> = (0..boxes.len()).collect();
    order.sort_by(|&i, &j| {
        let (a, b) = (scores[i], scores[j]);
        match (a.is_nan(), b.is_nan()) {
            (true, true) => std::cmp::Ordering::Equal,
            (true, false) => std::cmp::Ordering::Greater,
            (false, true) => std::cmp::Ordering::Less,
            _ => b.partial_cmp(&a).unwrap(),
        }
    });
    let mut keep: Vec<usize> = Vec::new();
    let mut suppressed = vec![false; boxes.len()];
    for (pos, &i) in order.iter().enumerate() {
        if suppressed[i] {
            continue;
        }
        keep.push(i);
        for &j in &order[pos + 1..] {
            if !suppressed[j] && iou_xyxy(boxes[i], boxes[j]) > iou_threshold {
                suppressed[j] = true;
            }
        }
    }
    keep
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn conversions_round_trip() {
        let b = BoxXywh::new(10.0, 20.0, 30.0, 40.0);
        assert_eq!(b.to_xyxy(), BoxXyxy::new(10.0, 20.0, 40.0, 60.0));
        assert_eq!(b.to_cxcywh(), BoxCxcywh::new(25.0, 40.0, 30.0, 40.0));
        assert_eq!(b.to_cxcywh().to_xywh(), b);
        assert_eq!(b.to_xyxy().to_xywh(), b);
        assert_eq!(b.to_cxcywh().to_xyxy(), b.to_xyxy());
    }

    #[test]
    fn iou_hand_values() {
        let a = BoxXywh::new(0.0, 0.0, 2.0, 2.0);
        let b = BoxXywh::new(1.0, 0.0, 2.0, 2.0);
        // inter 2, union 6
        assert!((iou_xywh(a, b) - 1.0 / 3.0).abs() < 1e-15);
        assert_eq!(iou_xywh(a, a), 1.0);
        assert_eq!(iou_xywh(a, BoxXywh::new(5.0, 5.0, 1.0, 1.0)), 0.0);
        // Zero-area boxes give 0, never NaN.
        assert_eq!(
            iou_xywh(
                BoxXywh::new(0.0, 0.0, 0.0, 0.0),
                BoxXywh::new(0.0, 0.0, 0.0, 0.0)
            ),
            0.0
        );
    }

    #[test]
    fn giou_hand_values() {
        let a = BoxXyxy::new(0.0, 0.0, 1.0, 1.0);
        // Disjoint unit boxes 1 apart: iou 0, hull 3, union 2 -> -1/3.
        let b = BoxXyxy::new(2.0, 0.0, 3.0, 1.0);
        assert!((giou_xyxy(a, b) + 1.0 / 3.0).abs() < 1e-15);
        assert_eq!(giou_xyxy(a, a), 1.0);
        // Nested: a inside c (area 4): iou 1/4, hull = c, giou = iou.
        let c = BoxXyxy::new(0.0, 0.0, 2.0, 2.0);
        assert!((giou_xyxy(a, c) - 0.25).abs() < 1e-15);
        // Half overlap: inter 0.5, union 1.5, hull 1.5 -> 1/3.
        let d = BoxXyxy::new(0.5, 0.0, 1.5, 1.0);
        assert!((giou_xyxy(a, d) - 1.0 / 3.0).abs() < 1e-15);
    }

    #[test]
    fn nms_keeps_best_of_overlapping() {
        let boxes = [
            BoxXyxy::new(0.0, 0.0, 10.0, 10.0),
            BoxXyxy::new(1.0, 1.0, 11.0, 11.0),
            BoxXyxy::new(50.0, 50.0, 60.0, 60.0),
        ];
        assert_eq!(nms(&boxes, &[0.5, 0.9, 0.7], 0.4), vec![1, 2]);
        // Threshold above their IoU keeps all.
        assert_eq!(nms(&boxes, &[0.5, 0.9, 0.7], 0.9), vec![1, 2, 0]);
        assert!(nms(&[], &[], 0.5).is_empty());
    }

    #[test]
    fn clip_and_empty() {
        let b = BoxXyxy::new(-5.0, 3.0, 20.0, 8.0).clip(10.0, 5.0);
        assert_eq!(b, BoxXyxy::new(0.0, 3.0, 10.0, 5.0));
        assert!(!b.is_empty());
        assert!(
            BoxXyxy::new(12.0, 0.0, 15.0, 4.0)
                .clip(10.0, 5.0)
                .is_empty()
        );
    }

    proptest! {
        #[test]
        fn iou_symmetric_and_bounded(x in -100.0..100.0f64, y in -100.0..100.0f64, w in 0.1..50.0f64, h in 0.1..50.0f64,
                                     x2 in -100.0..100.0f64, y2 in -100.0..100.0f64, w2 in 0.1..50.0f64, h2 in 0.1..50.0f64) {
            let a = BoxXywh::new(x, y, w, h);
            let b = BoxXywh::new(x2, y2, w2, h2);
            let i = iou_xywh(a, b);
            prop_assert!((0.0..=1.0).contains(&i));
            prop_assert_eq!(i, iou_xywh(b, a));
            let g = giou_xyxy(a.to_xyxy(), b.to_xyxy());
            prop_assert!((-1.0..=1.0).contains(&g));
            prop_assert!(g <= i + 1e-12);
        }
    }
}
