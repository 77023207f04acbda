//! DETR's Hungarian matcher: a one-to-one assignment of ground-truth objects to queries that
//! minimises
//!
//! ```text
//! cost(q, t) = w_class * (-p_q[class_t]) + w_bbox * |b_q - b_t|_1 + w_giou * (-GIoU(b_q, b_t))
//! ```
//!
//! with `p_q` the softmax over the query's class logits and boxes in normalised cxcywh (GIoU
//! on their corners). The costs are built on the CPU in `f64` from detached predictions
//! (matching takes no gradient) and solved exactly with `motdetr_geometry`'s
//! `linear_sum_assignment` (SciPy's algorithm, as DETR calls).

use burn::prelude::*;
use motdetr_geometry::{BoxCxcywh, giou_xyxy, linear_sum_assignment};

use super::targets::ImageTargets;
use crate::error::ModelError;

/// Weights of the three matching costs (reference code: all 1).
#[derive(Config, Debug)]
pub struct MatcherConfig {
    #[config(default = 1.0)]
    pub cost_class: f64,
    #[config(default = 1.0)]
    pub cost_bbox: f64,
    #[config(default = 1.0)]
    pub cost_giou: f64,
}

impl MatcherConfig {
    /// Row-major cost matrix `[N, T]` for one image.
    ///
    /// * `probs`: `[N, K + 1]` class probabilities, row-major;
    /// * `boxes`: `[N, 4]` predicted normalised cxcywh, row-major.
    pub fn cost_matrix(&self, probs: &[f32], boxes: &[f32], targets: &ImageTargets) -> Vec<f64> {
        let k1 = if boxes.is_empty() {
            0
        } else {
            probs.len() / (boxes.len() / 4)
        };
        let n = boxes.len() / 4;
        let t = targets.len();
        let mut cost = Vec::with_capacity(n * t);
        for q in 0..n {
            let pb = &boxes[4 * q..4 * q + 4];
            let pred = BoxCxcywh::new(pb[0] as f64, pb[1] as f64, pb[2] as f64, pb[3] as f64);
            for j in 0..t {
                let tb = targets.boxes[j];
                let p = probs[q * k1 + targets.classes[j]] as f64;
                let l1 = (pred.cx - tb.cx).abs()
                    + (pred.cy - tb.cy).abs()
                    + (pred.w - tb.w).abs()
                    + (pred.h - tb.h).abs();
                let giou = giou_xyxy(pred.to_xyxy(), tb.to_xyxy());
                cost.push(self.cost_class * -p + self.cost_bbox * l1 + self.cost_giou * -giou);
            }
        }
        cost
    }

    /// Optimal `(query, target)` pairs for one image, sorted by query; `min(N, T)` of them.
    pub fn match_image(
        &self,
        probs: &[f32],
        boxes: &[f32],
        targets: &ImageTargets,
    ) -> Result<Vec<(usize, usize)>, ModelError> {
        let n = boxes.len() / 4;
        let cost = self.cost_matrix(probs, boxes, targets);
        Ok(linear_sum_assignment(&cost, n, targets.len(), false)?)
    }

    /// Matches every image of a batch.
    ///
    /// * `logits`: `[B, N, K + 1]`; `boxes`: `[B, N, 4]` (detached here).
    pub fn match_batch(
        &self,
        logits: &Tensor<3>,
        boxes: &Tensor<3>,
        targets: &[ImageTargets],
    ) -> Result<Vec<Vec<(usize, usize)>>, ModelError> {
        let [b, n, k1] = logits.dims();
        let probs = burn::tensor::activation::softmax(logits.clone().detach(), 2);
        let probs = to_f32(probs);
        let boxes = to_f32(boxes.clone().detach());
        (0..b)
            .map(|i| {
                self.match_image(
                    &probs[i * n * k1..(i + 1) * n * k1],
                    &boxes[i * n * 4..(i + 1) * n * 4],
                    &targets[i],
                )
            })
            .collect()
    }
}

/// Any float tensor as a flat `Vec<f32>` (the backends here store `f32`).
pub(crate) fn to_f32<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .try_to_vec::<f32>()
        .expect("converted to f32 just above")
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn brute_force_best(cost: &[f64], n: usize, t: usize) -> f64 {
        // All injective maps targets -> queries (t <= n here).
        fn rec(
            cost: &[f64],
            n: usize,
            t: usize,
            j: usize,
            used: &mut [bool],
            acc: f64,
            best: &mut f64,
        ) {
            if j == t {
                *best = best.min(acc);
                return;
            }
            for q in 0..n {
                if !used[q] {
                    used[q] = true;
                    rec(cost, n, t, j + 1, used, acc + cost[q * t + j], best);
                    used[q] = false;
                }
            }
        }
        let mut best = f64::INFINITY;
        rec(cost, n, t, 0, &mut vec![false; n], 0.0, &mut best);
        best
    }

    fn random_box(rng: &mut ChaCha8Rng) -> BoxCxcywh {
        BoxCxcywh::new(
            rng.random_range(0.2..0.8),
            rng.random_range(0.2..0.8),
            rng.random_range(0.05..0.4),
            rng.random_range(0.05..0.4),
        )
    }

    #[test]
    fn matches_brute_force_on_small_cases() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let matcher = MatcherConfig::new().with_cost_bbox(5.0).with_cost_giou(2.0);
        for _ in 0..200 {
            let n = rng.random_range(1..=6);
            let t = rng.random_range(0..=n);
            let k1 = 3;
            let mut probs = Vec::new();
            for _ in 0..n {
                let raw: Vec<f32> = (0..k1).map(|_| rng.random::<f32>() + 0.01).collect();
                let s: f32 = raw.iter().sum();
                probs.extend(raw.iter().map(|v| v / s));
            }
            let boxes: Vec<f32> = (0..n)
                .flat_map(|_| {
                    let b = random_box(&mut rng);
                    [b.cx as f32, b.cy as f32, b.w as f32, b.h as f32]
                })
                .collect();
            let targets = ImageTargets {
                boxes: (0..t).map(|_| random_box(&mut rng)).collect(),
                classes: (0..t).map(|_| rng.random_range(0..2)).collect(),
                ids: vec![None; t],
                id_classes: None,
            };
            let pairs = matcher.match_image(&probs, &boxes, &targets).unwrap();
            assert_eq!(pairs.len(), t);
            let cost = matcher.cost_matrix(&probs, &boxes, &targets);
            let got: f64 = pairs.iter().map(|&(q, j)| cost[q * t + j]).sum();
            let want = if t == 0 {
                0.0
            } else {
                brute_force_best(&cost, n, t)
            };
            assert!((got - want).abs() < 1e-9, "{got} vs {want}");
        }
    }

    #[test]
    fn obvious_assignment() {
        // Two queries sitting exactly on two targets, listed in swapped order.
        let probs = [0.9f32, 0.1, 0.9, 0.1];
        let boxes = [0.2f32, 0.2, 0.1, 0.1, 0.7, 0.7, 0.2, 0.2];
        let targets = ImageTargets {
            boxes: vec![
                BoxCxcywh::new(0.7, 0.7, 0.2, 0.2),
                BoxCxcywh::new(0.2, 0.2, 0.1, 0.1),
            ],
            classes: vec![0, 0],
            ids: vec![None, None],
            id_classes: None,
        };
        let pairs = MatcherConfig::new()
            .match_image(&probs, &boxes, &targets)
            .unwrap();
        assert_eq!(pairs, vec![(0, 1), (1, 0)]);
    }
}
