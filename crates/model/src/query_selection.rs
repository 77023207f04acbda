//! Query selection ("two-stage" Deformable DETR, DINO's mixed query selection), an aid for
//! short CPU training that is off in the paper presets.
//!
//! An objectness head scores every encoder token (`[B, S]` logits, trained densely by
//! `loss::objectness` to fire on the token that holds a box centre). The `N` best tokens of
//! each image become that image's reference points: the query's box centre is predicted as an
//! offset from its token's centre and its position carries the token's sine encoding, while
//! the query's content stays the learnable embedding. The decoder then starts from places
//! where objects are instead of having to discover them through the Hungarian matching,
//! which on the full CPU data set did not happen in 3,500 iterations (docs/RESULTS.md).
//!
//! The selection is not differentiable (DINO detaches it too): the objectness head learns
//! from its own dense loss only.

use burn::prelude::*;

/// `scores: [B, S]` objectness logits of the `h x w` token grid (token `t = y * w + x`) ->
/// `[B, n, 2]` reference points `(cx, cy)` as logits of the normalised centres of the `n`
/// best tokens of each image, best first (ties: the lower token index). With fewer than `n`
/// tokens the order repeats.
pub fn select_references(scores: Tensor<2>, h: usize, w: usize, n: usize) -> Tensor<3> {
    let device = scores.device();
    let [b, s] = scores.dims();
    assert_eq!(
        s,
        h * w,
        "select_references: scores do not match the token grid"
    );
    let values: Vec<f32> = crate::loss::matcher::to_f32(scores.detach());
    let logit = |p: f64| (p / (1.0 - p)).ln() as f32;
    let mut out = Vec::with_capacity(b * n * 2);
    let mut order: Vec<usize> = (0..s).collect();
    for img in values.chunks(s) {
        order.sort_by(|&i, &j| img[j].total_cmp(&img[i]).then(i.cmp(&j)));
        for k in 0..n {
            let t = order[k % s];
            let (x, y) = (t % w, t / w);
            out.push(logit((x as f64 + 0.5) / w as f64));
            out.push(logit((y as f64 + 0.5) / h as f64));
        }
    }
    Tensor::from_data(TensorData::new(out, [b, n, 2]), &device)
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
}
