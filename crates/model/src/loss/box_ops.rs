//! Box arithmetic on tensors (differentiable), for the L1 and GIoU losses.
//!
//! The CPU-side `f64` versions used for matching and NMS are in `motdetr_geometry`.

use burn::prelude::*;

/// `[M, 4]` `(cx, cy, w, h)` -> `[M, 4]` `(x0, y0, x1, y1)`.
pub fn cxcywh_to_xyxy(b: Tensor<2>) -> Tensor<2> {
    let cx = b.clone().narrow(1, 0, 1);
    let cy = b.clone().narrow(1, 1, 1);
    let hw = b.clone().narrow(1, 2, 1) * 0.5;
    let hh = b.narrow(1, 3, 1) * 0.5;
    Tensor::cat(
        vec![
            cx.clone() - hw.clone(),
            cy.clone() - hh.clone(),
            cx + hw,
            cy + hh,
        ],
        1,
    )
}

/// Generalised IoU of row-aligned pairs: `a, b: [M, 4]` xyxy -> `[M]`.
///
/// Unions and hulls are clamped at 1e-12 so that degenerate boxes give a finite value
/// instead of NaN (DETR asserts non-degenerate boxes; targets are validated upstream and
/// predicted sizes are sigmoids, so the clamp only guards underflow).
pub fn giou_pairs(a: Tensor<2>, b: Tensor<2>) -> Tensor<1> {
    let col = |t: &Tensor<2>, i| t.clone().narrow(1, i, 1);
    let (ax0, ay0, ax1, ay1) = (col(&a, 0), col(&a, 1), col(&a, 2), col(&a, 3));
    let (bx0, by0, bx1, by1) = (col(&b, 0), col(&b, 1), col(&b, 2), col(&b, 3));
    let area_a = (ax1.clone() - ax0.clone()) * (ay1.clone() - ay0.clone());
    let area_b = (bx1.clone() - bx0.clone()) * (by1.clone() - by0.clone());
    let iw = (ax1.clone().min_pair(bx1.clone()) - ax0.clone().max_pair(bx0.clone())).clamp_min(0.0);
    let ih = (ay1.clone().min_pair(by1.clone()) - ay0.clone().max_pair(by0.clone())).clamp_min(0.0);
    let inter = iw * ih;
    let union = (area_a + area_b - inter.clone()).clamp_min(1e-12);
    let iou = inter / union.clone();
    let hw = ax1.max_pair(bx1) - ax0.min_pair(bx0);
    let hh = ay1.max_pair(by1) - ay0.min_pair(by0);
    let hull = (hw * hh).clamp_min(1e-12);
    let giou = iou - (hull.clone() - union) / hull;
    let m = giou.dims()[0];
    giou.reshape([m])
}

#[cfg(test)]
mod tests {
    use super::*;
    use motdetr_geometry::{BoxXyxy, giou_xyxy};

    #[test]
    fn giou_matches_hand_values_and_geometry() {
        let device = Device::flex();
        // (a, b, hand value)
        let cases = [
            // identical: 1
            ([0.0, 0.0, 2.0, 2.0], [0.0, 0.0, 2.0, 2.0], 1.0),
            // half overlap: inter 2, union 6, hull 6 -> 1/3
            ([0.0, 0.0, 2.0, 2.0], [1.0, 0.0, 3.0, 2.0], 1.0 / 3.0),
            // disjoint, touching hull: inter 0, union 2, hull 3 -> -1/3
            ([0.0, 0.0, 1.0, 1.0], [2.0, 0.0, 3.0, 1.0], -1.0 / 3.0),
            // diagonal: inter 0, union 2, hull 4 -> -1/2
            ([0.0, 0.0, 1.0, 1.0], [1.0, 1.0, 2.0, 2.0], -0.5),
            // nested: inter 1, union 4, hull 4 -> 1/4
            ([0.0, 0.0, 2.0, 2.0], [0.5, 0.5, 1.5, 1.5], 0.25),
        ];
        let flat = |i: usize| -> Vec<f32> {
            cases
                .iter()
                .flat_map(|c| if i == 0 { c.0 } else { c.1 })
                .map(|v| v as f32)
                .collect()
        };
        let a = Tensor::<2>::from_data(TensorData::new(flat(0), [cases.len(), 4]), &device);
        let b = Tensor::<2>::from_data(TensorData::new(flat(1), [cases.len(), 4]), &device);
        let g = giou_pairs(a, b).into_data().try_to_vec::<f32>().unwrap();
        for (k, (ca, cb, want)) in cases.iter().enumerate() {
            assert!(
                (g[k] as f64 - want).abs() < 1e-6,
                "case {k}: {} vs {want}",
                g[k]
            );
            let geo = giou_xyxy(
                BoxXyxy::new(ca[0], ca[1], ca[2], ca[3]),
                BoxXyxy::new(cb[0], cb[1], cb[2], cb[3]),
            );
            assert!((geo - want).abs() < 1e-12);
        }
    }

    #[test]
    fn cxcywh_conversion() {
        let device = Device::flex();
        let b = Tensor::<2>::from_floats([[0.5, 0.5, 0.2, 0.4]], &device);
        let x = cxcywh_to_xyxy(b).into_data().try_to_vec::<f32>().unwrap();
        let want = [0.4, 0.3, 0.6, 0.7];
        for (a, w) in x.iter().zip(want) {
            assert!((a - w).abs() < 1e-6);
        }
    }
}
