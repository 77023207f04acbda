//! Query selection ("two-stage" Deformable DETR, DINO's mixed query selection), an aid for
//! short CPU training that is off in the paper presets.
//!
//! An objectness head scores every encoder token (`[B, S]` logits, trained densely by
//! `loss::objectness` to fire on the token that holds a box centre). The `N` best tokens of
//! each image become that image's reference points: the query's box centre is predicted as an
//! offset from its token's centre and its position carries the token's sine encoding, while
//! the query's content stays the learnable embedding. The decoder then starts from places
//! where objects are instead of having to discover them through the Hungarian matching,
//! which on the full CPU data set did not happen in 3,500 iterations (docs/FINDINGS.md,
//! "Reference points on the full data").
//!
//! The selection is not differentiable (DINO detaches it too): the objectness head learns
//! from its own dense loss only.

use burn::module::Module;
use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::prelude::*;

/// The token part of a query's content with `token_queries`: `LayerNorm` then a linear map
/// of the selected token's encoder feature (Deformable DETR's two-stage `pos_trans_norm`
/// idea, applied to the feature rather than to the box).
#[derive(Module, Debug)]
pub struct TokenContent {
    pub norm: LayerNorm,
    pub proj: Linear,
}

impl TokenContent {
    pub fn new(d_model: usize, device: &Device) -> Self {
        Self {
            norm: LayerNormConfig::new(d_model).init(device),
            proj: LinearConfig::new(d_model, d_model).init(device),
        }
    }

    /// `[B, n, d]` -> `[B, n, d]`.
    pub fn forward(&self, tokens: Tensor<3>) -> Tensor<3> {
        self.proj.forward(self.norm.forward(tokens))
    }
}

/// `scores: [B, S]` objectness logits -> for each image the indices of its `n` best tokens,
/// best first (ties: the lower token index). With fewer than `n` tokens the order repeats.
pub fn best_tokens(scores: Tensor<2>, n: usize) -> Vec<Vec<usize>> {
    let [_, s] = scores.dims();
    let values: Vec<f32> = crate::loss::matcher::to_f32(scores.detach());
    let mut order: Vec<usize> = (0..s).collect();
    values
        .chunks(s)
        .map(|img| {
            order.sort_by(|&i, &j| img[j].total_cmp(&img[i]).then(i.cmp(&j)));
            (0..n).map(|k| order[k % s]).collect()
        })
        .collect()
}

/// Tokens of an `h x w` grid (token `t = y * w + x`), `[B][n]` -> `[B, n, 2]` reference points
/// `(cx, cy)`: the logits of the tokens' normalised centres.
pub fn token_references(tokens: &[Vec<usize>], h: usize, w: usize, device: &Device) -> Tensor<3> {
    let n = tokens.first().map_or(0, Vec::len);
    let logit = |p: f64| (p / (1.0 - p)).ln() as f32;
    let mut out = Vec::with_capacity(tokens.len() * n * 2);
    for &t in tokens.iter().flatten() {
        let (x, y) = (t % w, t / w);
        out.push(logit((x as f64 + 0.5) / w as f64));
        out.push(logit((y as f64 + 0.5) / h as f64));
    }
    Tensor::from_data(TensorData::new(out, [tokens.len(), n, 2]), device)
}

/// `scores: [B, S]` objectness logits of the `h x w` token grid -> `[B, n, 2]` reference
/// points of the `n` best tokens of each image ([`best_tokens`], [`token_references`]).
pub fn select_references(scores: Tensor<2>, h: usize, w: usize, n: usize) -> Tensor<3> {
    let device = scores.device();
    let [_, s] = scores.dims();
    assert_eq!(
        s,
        h * w,
        "select_references: scores do not match the token grid"
    );
    token_references(&best_tokens(scores, n), h, w, &device)
}

/// `memory: [B, S, d]` encoder output, `tokens: [B][n]` -> `[B, n, d]`, the memory rows of
/// each image's chosen tokens (differentiable with respect to `memory`).
pub fn gather_tokens(memory: Tensor<3>, tokens: &[Vec<usize>]) -> Tensor<3> {
    let device = memory.device();
    let [b, s, d] = memory.dims();
    let n = tokens.first().map_or(0, Vec::len);
    let flat: Vec<i64> = tokens
        .iter()
        .enumerate()
        .flat_map(|(img, ts)| ts.iter().map(move |&t| (img * s + t) as i64))
        .collect();
    let idx = Tensor::<1, Int>::from_data(TensorData::new(flat, [b * n]), &device);
    memory.reshape([b * s, d]).select(0, idx).reshape([b, n, d])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn best_tokens_first_as_centre_logits() {
        let device = Device::flex();
        // 2 x 3 grid, two images.
        let scores = Tensor::<2>::from_data(
            TensorData::new(
                vec![
                    0.0f32, 5.0, 1.0, 3.0, 3.0, -1.0, 9.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                ],
                [2, 6],
            ),
            &device,
        );
        let r = select_references(scores, 2, 3, 3);
        assert_eq!(r.dims(), [2, 3, 2]);
        let v = burn::tensor::activation::sigmoid(r)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        let centre = |t: usize| {
            [
                (t % 3) as f32 / 3.0 + 1.0 / 6.0,
                (t / 3) as f32 / 2.0 + 0.25,
            ]
        };
        // Image 0: token 1 (5), then 3 and 4 tie at 3 (lower index first).
        // Image 1: token 0 (9), then the ties 1, 2.
        for (k, t) in [1, 3, 4, 0, 1, 2].into_iter().enumerate() {
            let [cx, cy] = centre(t);
            assert!(
                (v[2 * k] - cx).abs() < 1e-6 && (v[2 * k + 1] - cy).abs() < 1e-6,
                "{k}"
            );
        }
        // More queries than tokens: the order repeats.
        let one = Tensor::<2>::from_data(TensorData::new(vec![1.0f32], [1, 1]), &device);
        let r = select_references(one, 1, 1, 3)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        assert!(r.iter().all(|v| v.abs() < 1e-6), "{r:?}");
    }

    #[test]
    fn gathered_tokens_are_the_memory_rows_of_each_image() {
        let device = Device::flex();
        // memory[b, s, :] = [100 b + s, -(100 b + s)]
        let values: Vec<f32> = (0..2)
            .flat_map(|b| (0..5).flat_map(move |s| [(100 * b + s) as f32, -((100 * b + s) as f32)]))
            .collect();
        let memory = Tensor::<3>::from_data(TensorData::new(values, [2, 5, 2]), &device);
        let tokens = vec![vec![4, 0, 2], vec![1, 1, 3]];
        let got = crate::loss::matcher::to_f32(gather_tokens(memory, &tokens));
        let want: Vec<f32> = [4.0f32, 0.0, 2.0, 101.0, 101.0, 103.0]
            .iter()
            .flat_map(|v| [*v, -*v])
            .collect();
        assert_eq!(got, want);
        // best_tokens agrees with select_references' order.
        let scores = Tensor::<2>::from_data(
            TensorData::new(vec![0.0f32, 2.0, 1.0, 2.0, -1.0, 0.5], [1, 6]),
            &device,
        );
        assert_eq!(best_tokens(scores, 4), vec![vec![1, 3, 2, 5]]);
    }
}
