//! Multi-head scaled dot-product attention for flex inference.
//!
//! `softmax(Q_h K_h^T / sqrt(d_k)) V_h` for every head `h`, read straight from the projected
//! `[B, S, d]` tokens (head `h` is columns `h d_k .. (h + 1) d_k`, so no head split or merge
//! is copied) and written straight into the `[B, Sq, d]` context. Written here because in
//! burn-flex 0.22 (both its fused `attention` op and `MultiHeadAttention`'s separate ops) the
//! softmax calls the scalar libm `expf` once per score: at paper size (510 tokens, 8 heads,
//! 6 encoder layers) that is 12.5 M calls, 12 % of the whole transformer's time (`perf` on a
//! transformer-only loop), where a vectorised exponential costs a fraction of it.
//!
//! Per `(image, head)`: one GEMM for the scores (the `gemm` crate), the row softmax with
//! [`exp_nonpositive`] over the row minus its maximum, one GEMM for the weighted sum. Pairs
//! run in parallel; each GEMM on one thread, so results are the same on every run.

use burn::prelude::*;
use rayon::prelude::*;

use crate::flex_kernels::{SharedMut, f32_slice, flex_contiguous, flex_tensor, with_scratch};

/// `q: [B, Sq, d]`, `k: [B, Sk, d]`, `v: [B, Sk, d]` (already projected), `heads` dividing
/// `d` -> the context `[B, Sq, d]` (heads side by side, before the output projection).
///
/// Callers check that all three are f32 on flex without autodiff
/// ([`crate::flex_kernels::is_flex_f32`]) and that the shapes agree.
pub(crate) fn multi_head_attention(
    q: Tensor<3>,
    k: Tensor<3>,
    v: Tensor<3>,
    heads: usize,
) -> Tensor<3> {
    let [b, sq, d] = q.dims();
    let sk = k.dims()[1];
    let dk = d / heads;
    let (q, k, v) = (flex_contiguous(q), flex_contiguous(k), flex_contiguous(v));
    let (q, k, v) = (f32_slice(&q), f32_slice(&k), f32_slice(&v));
    let mut context = vec![0.0f32; b * sq * d];
    let out = SharedMut(context.as_mut_ptr());
    let scale = 1.0 / (dk as f32).sqrt();
    (0..b * heads).into_par_iter().for_each(|pair| {
        let out = out; // the whole wrapper (Sync), not its raw-pointer field
        let (image, head) = (pair / heads, pair % heads);
        let column = head * dk;
        let q = &q[image * sq * d + column..];
        let k = &k[image * sk * d + column..];
        let v = &v[image * sk * d + column..];
        with_scratch(|scores, _| {
            scores.resize(sq * sk, 0.0);
            // SAFETY (both products): `q`, `k`, `v` hold rows of stride `d` from this head's
            // first column, `sq` / `sk` rows of `dk` values each, inside the slices; `scores`
            // is `sq x sk` dense. The context block of `(image, head)`, rows of stride `d`
            // from `image * sq * d + column`, is written by this task only.
            unsafe {
                // scores = scale * Q_h K_h^T: K_h^T(i, j) = k[j * d + i].
                gemm::gemm(
                    sq,
                    sk,
                    dk,
                    scores.as_mut_ptr(),
                    1,
                    sk as isize,
                    false,
                    q.as_ptr(),
                    1,
                    d as isize,
                    k.as_ptr(),
                    d as isize,
                    1,
                    0.0,
                    scale,
                    false,
                    false,
                    false,
                    gemm::Parallelism::None,
                );
            }
            for row in scores.chunks_exact_mut(sk) {
                softmax_in_place(row);
            }
            unsafe {
                gemm::gemm(
                    sq,
                    dk,
                    sk,
                    out.0.add(image * sq * d + column),
                    1,
                    d as isize,
                    false,
                    scores.as_ptr(),
                    1,
                    sk as isize,
                    v.as_ptr(),
                    1,
                    d as isize,
                    0.0,
                    1.0,
                    false,
                    false,
                    false,
                    gemm::Parallelism::None,
                );
            }
        });
    });
    flex_tensor(context, [b, sq, d])
}

/// `row = softmax(row)`: subtract the maximum, exponentiate, divide by the sum. A NaN
/// anywhere makes the whole row NaN (through the sum).
///
/// Four separate passes, the maximum and the sum over 16 independent lanes: a float
/// reduction inside a loop keeps the compiler from vectorising it (it may not reorder the
/// additions), and a fixed lane order keeps the result the same on every run. Compiled also
/// for AVX-512 and AVX2 and picked at run time (`multiversion`); the plain x86-64 build has
/// only SSE2's 4 lanes. No fused multiply-adds are formed, so every version computes the same
/// floats.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl", "x86_64+avx2+fma"))]
pub(crate) fn softmax_in_place(row: &mut [f32]) {
    let max = lanes(row, f32::NEG_INFINITY, f32::max);
    for x in row.iter_mut() {
        *x = exp_nonpositive(*x - max);
    }
    let inv = 1.0 / lanes(row, 0.0, |a, b| a + b);
    for x in row.iter_mut() {
        *x *= inv;
    }
}

/// `op` folded over `row` in 16 interleaved lanes, then across the lanes.
#[inline(always)]
fn lanes(row: &[f32], init: f32, op: impl Fn(f32, f32) -> f32) -> f32 {
    const LANES: usize = 16;
    let mut acc = [init; LANES];
    let mut chunks = row.chunks_exact(LANES);
    for chunk in &mut chunks {
        for (a, x) in acc.iter_mut().zip(chunk) {
            *a = op(*a, *x);
        }
    }
    let tail = chunks.remainder().iter().fold(init, |a, x| op(a, *x));
    acc.iter().fold(tail, |a, x| op(a, *x))
}

/// `e^x` for `x <= 0` (softmax arguments after subtracting the row maximum), within about
/// 2 ulp of `f32::exp`, in plain arithmetic the compiler vectorises: Cephes' `expf`, i.e.
/// `e^x = 2^n e^r` with `n = round(x / ln 2)`, `r = x - n ln 2` (in two parts, exactly) and
/// a degree-6 polynomial for `e^r` on `|r| <= ln 2 / 2`. Below -87 (where `e^x` leaves the
/// normal floats) the result is `e^-87`, about 1.6e-38: nothing next to the row maximum's 1.
/// NaN stays NaN.
#[inline(always)]
fn exp_nonpositive(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    // ln 2 = LN2_HI + LN2_LO, LN2_HI with few enough bits that n * LN2_HI is exact.
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    // 1.5 * 2^23: adding and subtracting it rounds to the nearest integer.
    const ROUND: f32 = 12_582_912.0;
    let clamped = x.clamp(-87.0, 0.0);
    let shifted = clamped * LOG2E + ROUND;
    let n = shifted - ROUND;
    let r = clamped - n * LN2_HI - n * LN2_LO;
    let p = 1.987_569_2e-4_f32;
    let p = p * r + 1.398_199_9e-3;
    let p = p * r + 8.333_452e-3;
    let p = p * r + 4.166_579_6e-2;
    let p = p * r + 1.666_666_5e-1;
    let p = p * r + 5.000_000_1e-1;
    let e = p * r * r + r + 1.0;
    // 2^n for n in -126..=0: the exponent field alone. `shifted`'s low mantissa bits hold n
    // (two's complement), so integer operations on its bits give it without a float-to-int
    // conversion (whose saturating `as` does not vectorise).
    let n_bits = shifted.to_bits().wrapping_sub(ROUND.to_bits());
    let two_n = f32::from_bits(n_bits.wrapping_add(127) << 23);
    if x.is_nan() { x } else { e * two_n }
}

#[cfg(test)]
mod tests {
    use burn::tensor::Tolerance;
    use burn::tensor::module::attention;
    use burn::tensor::ops::AttentionModuleOptions;

    use super::*;
    use crate::backend::testing::uniform;

    #[test]
    fn exponential_is_within_a_few_ulp_of_std() {
        let mut worst = 0.0f32;
        for i in 0..=200_000 {
            let x = -87.0 * i as f32 / 200_000.0;
            let (got, want) = (exp_nonpositive(x), x.exp());
            worst = worst.max((got - want).abs() / want);
        }
        assert!(worst < 4.0 * f32::EPSILON, "worst relative error {worst}");
        assert_eq!(exp_nonpositive(0.0), 1.0);
        assert!(exp_nonpositive(-1000.0) < 1e-37);
        assert!(exp_nonpositive(f32::NAN).is_nan());
        assert_eq!(exp_nonpositive(f32::NEG_INFINITY), exp_nonpositive(-87.0));
    }

    #[test]
    fn softmax_rows_sum_to_one_and_nan_propagates() {
        let mut row = vec![1.0, 2.0, 3.0, -50.0];
        softmax_in_place(&mut row);
        let sum: f32 = row.iter().sum();
        assert!((sum - 1.0).abs() < 1e-6, "{row:?}");
        let want = [0.090_030_57, 0.244_728_48, 0.665_240_94, 0.0];
        for (a, b) in row.iter().zip(want) {
            assert!((a - b).abs() < 1e-6, "{row:?}");
        }
        let mut bad = vec![1.0, f32::NAN, 0.0];
        softmax_in_place(&mut bad);
        assert!(bad.iter().all(|x| x.is_nan()));
    }

    /// The same numbers as Burn's attention op on the heads split the usual way.
    #[test]
    fn matches_burns_attention() {
        let device = Device::flex();
        let (b, sq, sk, d, heads) = (2, 5, 7, 12, 3);
        let q = (uniform([b, sq, d], 1, &device) - 0.5) * 7.0;
        let k = (uniform([b, sk, d], 2, &device) - 0.5) * 7.0;
        let v = uniform([b, sk, d], 3, &device);
        let ours = multi_head_attention(q.clone(), k.clone(), v.clone(), heads);
        let split = |x: Tensor<3>, s: usize| x.reshape([b, s, heads, d / heads]).swap_dims(1, 2);
        let burn = attention(
            split(q, sq),
            split(k, sk),
            split(v, sk),
            None,
            None,
            AttentionModuleOptions::default(),
        )
        .swap_dims(1, 2)
        .reshape([b, sq, d]);
        ours.into_data()
            .assert_approx_eq::<f32>(&burn.into_data(), Tolerance::absolute(1e-5));
    }
}
