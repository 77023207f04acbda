//! pycocotools' box IoU (`maskUtils.iou` on boxes, `bbIou` in `maskApi.c`).
//!
//! Not `motdetr_geometry::iou_xywh`: that one follows TrackEval's rounding
//! order (corners first, eps guards); COCOeval's matches sit on thresholds too,
//! so its own arithmetic is copied operation for operation, including the crowd
//! rule.

use motdetr_geometry::BoxXywh;

/// IoU of a detection with a ground-truth box. For a crowd ground truth the
/// union is the detection's area alone (`u = crowd ? da : da + ga - i`), so a
/// detection inside a crowd region scores 1 however large the region is.
pub(crate) fn bb_iou(dt: BoxXywh, gt: BoxXywh, gt_is_crowd: bool) -> f64 {
    let w = (dt.w + dt.x).min(gt.w + gt.x) - dt.x.max(gt.x);
    if w <= 0.0 {
        return 0.0;
    }
    let h = (dt.h + dt.y).min(gt.h + gt.y) - dt.y.max(gt.y);
    if h <= 0.0 {
        return 0.0;
    }
    let inter = w * h;
    let dt_area = dt.w * dt.h;
    let union = if gt_is_crowd {
        dt_area
    } else {
        dt_area + gt.w * gt.h - inter
    };
    inter / union
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_and_crowd_iou() {
        let gt = BoxXywh::new(0.0, 0.0, 10.0, 10.0);
        let dt = BoxXywh::new(5.0, 0.0, 10.0, 10.0);
        assert_eq!(bb_iou(dt, gt, false), 50.0 / 150.0);
        // Crowd: intersection over the detection's own area.
        assert_eq!(bb_iou(dt, gt, true), 0.5);
        let inside = BoxXywh::new(2.0, 2.0, 3.0, 3.0);
        assert_eq!(bb_iou(inside, gt, true), 1.0);
    }

    #[test]
    fn touching_and_degenerate_boxes_give_zero() {
        let gt = BoxXywh::new(0.0, 0.0, 10.0, 10.0);
        assert_eq!(bb_iou(BoxXywh::new(10.0, 0.0, 5.0, 5.0), gt, false), 0.0);
        assert_eq!(bb_iou(BoxXywh::new(2.0, 2.0, 0.0, 5.0), gt, false), 0.0);
        assert_eq!(bb_iou(BoxXywh::new(2.0, 2.0, 5.0, 0.0), gt, true), 0.0);
    }
}
