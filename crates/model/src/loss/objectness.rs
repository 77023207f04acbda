//! The dense objectness loss of query selection (`query_selection.rs`).
//!
//! ```text
//! target(t) = 1 if a ground-truth box centre falls in token t's cell, else 0
//! L_obj     = sum over all B * h * w tokens of focal(logit_t, target_t) / num_boxes
//! focal     = alpha_t * (1 - p_t)^2 * BCE,  alpha_t = 0.25 (target 1) or 0.75 (target 0)
//! ```
//!
//! The sigmoid focal loss and its normalisation are Deformable DETR's (two-stage encoder
//! proposals), which need it for the same reason: almost every token is background.

use burn::prelude::*;
use burn::tensor::activation::log_sigmoid;

use super::targets::ImageTargets;

/// `[B * h * w]` 0/1 targets, token `t = y * w + x` of image `b` at `b * h * w + t`.
pub fn centre_targets(targets: &[ImageTargets], h: usize, w: usize) -> Vec<f32> {
    let mut out = vec![0f32; targets.len() * h * w];
    for (b, t) in targets.iter().enumerate() {
        for bx in &t.boxes {
            // Centres are validated finite in [0, 1]; 1.0 belongs to the last cell.
            let x = ((bx.cx * w as f64) as usize).min(w - 1);
            let y = ((bx.cy * h as f64) as usize).min(h - 1);
            out[b * h * w + y * w + x] = 1.0;
        }
    }
    out
}

/// Sigmoid focal loss (alpha 0.25, gamma 2) of `logits: [B, S]` against `targets`
/// (`[B * S]`, from [`centre_targets`]), summed and divided by `num_boxes` -> `[1]`.
pub fn focal_loss(logits: Tensor<2>, targets: Vec<f32>, num_boxes: f64) -> Tensor<1> {
    let device = logits.device();
    let [b, s] = logits.dims();
    let t = Tensor::<2>::from_data(TensorData::new(targets, [b, s]), &device);
    let not_t = t.clone().neg() + 1.0;
    let p = burn::tensor::activation::sigmoid(logits.clone());
    // BCE with logits, in the stable form log sigma(x) and log sigma(-x).
    let bce =
        (t.clone() * log_sigmoid(logits.clone()) + not_t.clone() * log_sigmoid(logits.neg())).neg();
    let p_t = p.clone() * t.clone() + (p.neg() + 1.0) * not_t.clone();
    let one_minus = p_t.neg() + 1.0;
    let alpha_t = t * 0.25 + not_t * 0.75;
    (alpha_t * one_minus.clone() * one_minus * bce).sum() / num_boxes
}

#[cfg(test)]
mod tests {
    use super::*;
    use motdetr_geometry::BoxCxcywh;

    #[test]
    fn targets_mark_centre_cells_and_focal_matches_hand_values() {
        let t = ImageTargets {
            boxes: vec![
                BoxCxcywh::new(0.1, 0.1, 0.2, 0.2),
                BoxCxcywh::new(1.0, 0.6, 0.1, 0.1),
            ],
            classes: vec![0, 0],
            ids: vec![None, None],
            id_classes: None,
        };
        // 2 x 4 grid: (0.1, 0.1) -> cell (0, 0); (1.0, 0.6) -> (x 3, y 1).
        let c = centre_targets(&[ImageTargets::default(), t], 2, 4);
        assert_eq!(c.len(), 16);
        let ones: Vec<usize> = (0..16).filter(|&i| c[i] == 1.0).collect();
        assert_eq!(ones, vec![8, 8 + 7]);

        let device = Device::flex();
        let logits = Tensor::<2>::from_data(TensorData::new(vec![0.0f32, 2.0], [1, 2]), &device);
        let got = focal_loss(logits, vec![1.0, 0.0], 2.0)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        // x = 0, t = 1: 0.25 * 0.5^2 * ln 2; x = 2, t = 0: 0.75 * s^2 * -ln(1 - s), s = sigma(2).
        let s = 1.0 / (1.0 + (-2f64).exp());
        let want = (0.25 * 0.25 * 2f64.ln() + 0.75 * s * s * -(1.0 - s).ln()) / 2.0;
        assert!((got[0] as f64 - want).abs() < 1e-6, "{got:?} vs {want}");
    }
}
