//! Multi-head attention with dropout on its weights, as one Burn custom autodiff operation
//! on flex: the training counterpart of [`crate::attention`].
//!
//! Why: under autodiff Burn's `MultiHeadAttention` runs split heads, a matmul, the scalar
//! softmax (libm `expf` per score), a dropout mask drawn element by element, another matmul
//! and the head merge as separate recorded ops, each materialising `[B, h, Sq, Sk]` tensors
//! and their gradients. Here, per `(image, head)` and straight from the projected `[B, S, d]`
//! tokens (head `h` is columns `h d_k .. (h + 1) d_k`):
//!
//! * forward: `S = Q_h K_h^T / sqrt(d_k)`, `P = softmax(S)` (the vectorised one of
//!   [`crate::attention`]), `P' = P * M / (1 - p)` with the dropout mask `M` of a
//!   [`MaskStream`], `C_h = P' V_h`; `P` is kept for the backward pass, `M` is recomputed
//!   from the stream's seed;
//! * backward, for the context gradient `G_h`: `dV_h = P'^T G_h`, `dP = (G_h V_h^T) * M /
//!   (1 - p)`, `dS = P * (dP - rowsum(dP * P))` (softmax's Jacobian), `dQ_h = dS K_h / sqrt(d_k)`,
//!   `dK_h = dS^T Q_h / sqrt(d_k)`.
//!
//! Pairs run in parallel, each GEMM on one thread and each pair writing only its own head's
//! columns, so every run gives the same floats. The mask depends only on the seed drawn from
//! the device's generator and the element's position.

use std::sync::Arc;

use burn::prelude::*;
use burn::tensor::TensorData;
use burn_autodiff::Autodiff;
use burn_autodiff::checkpoint::base::Checkpointer;
use burn_autodiff::checkpoint::strategy::NoCheckpointing;
use burn_autodiff::grads::Gradients;
use burn_autodiff::ops::{Backward, Ops, OpsKind};
use burn_flex::{Flex, FlexTensor};
use gemm::Parallelism;
use rayon::prelude::*;

use crate::attention::softmax_in_place;
use crate::dropout::MaskStream;
use crate::flex_kernels::{SharedMut, f32_slice, made_contiguous, with_scratch};

type FlexAutodiff = Autodiff<Flex, NoCheckpointing>;

/// Shapes of one call.
#[derive(Debug, Clone, Copy)]
struct Dims {
    batch: usize,
    sq: usize,
    sk: usize,
    d: usize,
    heads: usize,
}

impl Dims {
    fn dk(&self) -> usize {
        self.d / self.heads
    }
    fn pairs(&self) -> usize {
        self.batch * self.heads
    }
    fn scale(&self) -> f32 {
        1.0 / (self.dk() as f32).sqrt()
    }
}

/// The attention weights' dropout: its stream and `1 / (1 - p)`.
#[derive(Debug, Clone, Copy)]
struct WeightDropout {
    stream: MaskStream,
    scale: f32,
}

/// `softmax(Q_h K_h^T / sqrt(d_k))` with dropout `p` on the weights, times `V_h`, for every
/// head: `q: [B, Sq, d]`, `k`, `v: [B, Sk, d]` (already projected, flex autodiff f32) ->
/// `[B, Sq, d]`. `None` when a tensor is not a flex autodiff tensor (the caller then runs
/// Burn's module).
pub(crate) fn multi_head_attention(
    q: &Tensor<3>,
    k: &Tensor<3>,
    v: &Tensor<3>,
    heads: usize,
    dropout: Option<f64>,
) -> Option<Tensor<3>> {
    let [batch, sq, d] = q.dims();
    let [kb, sk, kd] = k.dims();
    if kb != batch || kd != d || v.dims() != [batch, sk, d] || heads == 0 || d % heads != 0 {
        return None;
    }
    let dims = Dims {
        batch,
        sq,
        sk,
        d,
        heads,
    };
    let drop = dropout.map(|p| WeightDropout::draw(&q.device(), p));
    attend_with(q, k, v, dims, drop)
}

impl WeightDropout {
    /// Dropout `p` with a stream seeded from `device`'s generator.
    fn draw(device: &Device, p: f64) -> Self {
        Self::new(MaskStream::draw(device, p), p)
    }

    fn new(stream: MaskStream, p: f64) -> Self {
        Self {
            stream,
            scale: (1.0 / (1.0 - p)) as f32,
        }
    }
}

/// The operation for given shapes and dropout (its stream chosen by the caller).
fn attend_with(
    q: &Tensor<3>,
    k: &Tensor<3>,
    v: &Tensor<3>,
    dims: Dims,
    drop: Option<WeightDropout>,
) -> Option<Tensor<3>> {
    let qa = q.clone().try_into_primitive::<FlexAutodiff>().ok()?;
    let ka = k.clone().try_into_primitive::<FlexAutodiff>().ok()?;
    let va = v.clone().try_into_primitive::<FlexAutodiff>().ok()?;
    let (qi, ki, vi) = (
        made_contiguous(qa.primitive()),
        made_contiguous(ka.primitive()),
        made_contiguous(va.primitive()),
    );
    let (context, probs) = forward(&dims, f32_slice(&qi), f32_slice(&ki), f32_slice(&vi), drop);
    let out = FlexTensor::from_data(TensorData::new(context, [dims.batch, dims.sq, dims.d]));
    let state = AttentionState {
        dims,
        q: qi,
        k: ki,
        v: vi,
        probs: Arc::new(probs),
        dropout: drop,
    };
    let output = match AttentionBackward
        .prepare::<NoCheckpointing>([qa.node(), ka.node(), va.node()])
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(prep) => prep.finish(state, out),
        OpsKind::UnTracked(prep) => prep.finish(out),
    };
    Some(Tensor::from_primitive::<FlexAutodiff>(output))
}

/// Head `head`'s block of image `image` in a `[B, S, d]` buffer: its first element.
fn block(d: &Dims, s: usize, image: usize, head: usize) -> usize {
    image * s * d.d + head * d.dk()
}

/// The first mask index of pair `pair`'s `Sq x Sk` weights.
fn mask_offset(d: &Dims, pair: usize) -> u64 {
    (pair * d.sq * d.sk) as u64
}

/// The context `[B, Sq, d]` and the softmax weights `[B * h, Sq, Sk]` (before dropout).
fn forward(
    d: &Dims,
    q: &[f32],
    k: &[f32],
    v: &[f32],
    drop: Option<WeightDropout>,
) -> (Vec<f32>, Vec<f32>) {
    let (sq, sk, dk, dd) = (d.sq, d.sk, d.dk(), d.d);
    let mut context = vec![0.0f32; d.batch * sq * dd];
    let mut probs = vec![0.0f32; d.pairs() * sq * sk];
    let out = SharedMut(context.as_mut_ptr());
    probs
        .par_chunks_mut((sq * sk).max(1))
        .enumerate()
        .for_each(|(pair, p)| {
            let out = out; // the whole wrapper (Sync), not its raw-pointer field
            let (image, head) = (pair / d.heads, pair % d.heads);
            let qh = &q[block(d, sq, image, head)..];
            let kh = &k[block(d, sk, image, head)..];
            let vh = &v[block(d, sk, image, head)..];
            // SAFETY: `qh` / `kh` hold `sq` / `sk` rows of stride `d` with `dk` values from the
            // head's column; `p` is this pair's dense `sq x sk` block.
            unsafe {
                gemm(
                    (sq, sk, dk),
                    p.as_mut_ptr(),
                    sk,
                    rows(qh, dd),
                    transposed(kh, dd),
                    d.scale(),
                    false,
                )
            };
            for row in p.chunks_exact_mut(sk) {
                softmax_in_place(row);
            }
            with_scratch(|dropped, _| {
                let weights = applied_weights(p, drop, mask_offset(d, pair), dropped);
                // SAFETY: the context block of `(image, head)`, `sq` rows of stride `d` from
                // its column, is written by this task only; `vh` holds `sk` rows of stride `d`.
                unsafe {
                    gemm(
                        (sq, dk, sk),
                        out.0.add(block(d, sq, image, head)),
                        dd,
                        rows(weights, sk),
                        rows(vh, dd),
                        1.0,
                        false,
                    )
                };
            });
        });
    (context, probs)
}

#[derive(Debug, Clone)]
struct AttentionState {
    dims: Dims,
    q: FlexTensor,
    k: FlexTensor,
    v: FlexTensor,
    /// Softmax weights before dropout, `[B * h, Sq, Sk]`.
    probs: Arc<Vec<f32>>,
    dropout: Option<WeightDropout>,
}

/// Parents: projected queries, keys, values.
#[derive(Debug)]
struct AttentionBackward;

impl Backward<Flex, 3> for AttentionBackward {
    type State = AttentionState;

    fn backward(self, ops: Ops<AttentionState, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node_q, node_k, node_v] = ops.parents;
        let grad = made_contiguous(&grads.consume::<Flex>(&ops.node));
        let s = &ops.state;
        let d = &s.dims;
        let (gq, gk, gv) = backward(
            d,
            f32_slice(&s.q),
            f32_slice(&s.k),
            f32_slice(&s.v),
            &s.probs,
            s.dropout,
            f32_slice(&grad),
        );
        let tensor = |values: Vec<f32>, rows: usize| {
            FlexTensor::from_data(TensorData::new(values, [d.batch, rows, d.d]))
        };
        if let Some(node) = node_q {
            grads.register::<Flex>(node.id, tensor(gq, d.sq));
        }
        if let Some(node) = node_k {
            grads.register::<Flex>(node.id, tensor(gk, d.sk));
        }
        if let Some(node) = node_v {
            grads.register::<Flex>(node.id, tensor(gv, d.sk));
        }
    }
}

/// Gradients of the queries `[B, Sq, d]`, keys and values `[B, Sk, d]` for the context
/// gradient `g` (`[B, Sq, d]`).
fn backward(
    d: &Dims,
    q: &[f32],
    k: &[f32],
    v: &[f32],
    probs: &[f32],
    drop: Option<WeightDropout>,
    g: &[f32],
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let (sq, sk, dk, dd) = (d.sq, d.sk, d.dk(), d.d);
    let mut gq = vec![0.0f32; d.batch * sq * dd];
    let mut gk = vec![0.0f32; d.batch * sk * dd];
    let mut gv = vec![0.0f32; d.batch * sk * dd];
    let (pq, pk, pv) = (
        SharedMut(gq.as_mut_ptr()),
        SharedMut(gk.as_mut_ptr()),
        SharedMut(gv.as_mut_ptr()),
    );
    (0..d.pairs()).into_par_iter().for_each(|pair| {
        let (pq, pk, pv) = (pq, pk, pv); // the whole wrappers (Sync)
        let (image, head) = (pair / d.heads, pair % d.heads);
        let (bq, bk) = (block(d, sq, image, head), block(d, sk, image, head));
        let p = &probs[pair * sq * sk..][..sq * sk];
        let (qh, kh, vh, gh) = (&q[bq..], &k[bk..], &v[bk..], &g[bq..]);
        with_scratch(|dropped, dp| {
            // P' (the weights as applied): P itself without dropout.
            let weights = applied_weights(p, drop, mask_offset(d, pair), dropped);
            // SAFETY (all products): every operand block lies inside its buffer with the
            // strides given (rows of stride `d` from the head's column for the `[B, S, d]`
            // tensors, dense `sq x sk` for the weights); this pair writes only its own head's
            // columns of `gq`, `gk`, `gv`.
            unsafe {
                // dV_h = P'^T G_h: [sk, dk].
                gemm(
                    (sk, dk, sq),
                    pv.0.add(bk),
                    dd,
                    transposed(weights, sk),
                    rows(gh, dd),
                    1.0,
                    false,
                );
            }
            dp.resize(sq * sk, 0.0);
            // dP' = G_h V_h^T: [sq, sk].
            unsafe {
                gemm(
                    (sq, sk, dk),
                    dp.as_mut_ptr(),
                    sk,
                    rows(gh, dd),
                    transposed(vh, dd),
                    1.0,
                    false,
                )
            };
            if let Some(w) = drop {
                w.stream.apply(mask_offset(d, pair), dp, w.scale);
            }
            for (dp_row, p_row) in dp.chunks_exact_mut(sk).zip(p.chunks_exact(sk)) {
                softmax_backward_row(dp_row, p_row);
            }
            let ds: &[f32] = dp;
            unsafe {
                // dQ_h = dS K_h / sqrt(dk): [sq, dk].
                gemm(
                    (sq, dk, sk),
                    pq.0.add(bq),
                    dd,
                    rows(ds, sk),
                    rows(kh, dd),
                    d.scale(),
                    false,
                );
                // dK_h = dS^T Q_h / sqrt(dk): [sk, dk].
                gemm(
                    (sk, dk, sq),
                    pk.0.add(bk),
                    dd,
                    transposed(ds, sk),
                    rows(qh, dd),
                    d.scale(),
                    false,
                );
            }
        });
    });
    (gq, gk, gv)
}

/// `ds = p * (dp - sum(dp * p))` in place of `dp`: the gradient through a row softmax.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl", "x86_64+avx2+fma"))]
fn softmax_backward_row(dp: &mut [f32], p: &[f32]) {
    // 16 interleaved partial sums, added in a fixed order (vectorised and deterministic).
    const LANES: usize = 16;
    let mut acc = [0.0f32; LANES];
    let mut chunks = dp.chunks_exact(LANES).zip(p.chunks_exact(LANES));
    for (a, b) in &mut chunks {
        for l in 0..LANES {
            acc[l] += a[l] * b[l];
        }
    }
    let tail_start = dp.len() / LANES * LANES;
    let mut dot = dp[tail_start..]
        .iter()
        .zip(&p[tail_start..])
        .fold(0.0f32, |s, (a, b)| s + a * b);
    for a in acc {
        dot += a;
    }
    for (g, p) in dp.iter_mut().zip(p) {
        *g = *p * (*g - dot);
    }
}

/// A matrix operand of [`gemm`]: its values and its column and row strides.
#[derive(Clone, Copy)]
struct Operand<'a> {
    data: &'a [f32],
    cs: usize,
    rs: usize,
}

/// Row-major with row stride `rs`.
fn rows(data: &[f32], rs: usize) -> Operand<'_> {
    Operand { data, cs: 1, rs }
}

/// The transpose of a row-major matrix with row stride `rs`.
fn transposed(data: &[f32], rs: usize) -> Operand<'_> {
    Operand {
        data,
        cs: rs,
        rs: 1,
    }
}

/// `dst[m, n] = alpha * lhs[m, k] rhs[k, n]` (`+ dst` with `accumulate`), `dst` row-major
/// with row stride `dst_rs`, on the calling thread.
///
/// # Safety
/// Every operand's block must lie inside its buffer; no other thread may access `dst`'s.
#[allow(clippy::too_many_arguments)]
unsafe fn gemm(
    (m, n, k): (usize, usize, usize),
    dst: *mut f32,
    dst_rs: usize,
    lhs: Operand,
    rhs: Operand,
    alpha: f32,
    accumulate: bool,
) {
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst,
            1,
            dst_rs as isize,
            accumulate,
            lhs.data.as_ptr(),
            lhs.cs as isize,
            lhs.rs as isize,
            rhs.data.as_ptr(),
            rhs.cs as isize,
            rhs.rs as isize,
            if accumulate { 1.0 } else { 0.0 },
            alpha,
            false,
            false,
            false,
            Parallelism::None,
        )
    }
}

/// The attention weights as applied: `P` itself, or `P * M / (1 - p)` in `scratch`.
fn applied_weights<'a>(
    p: &'a [f32],
    drop: Option<WeightDropout>,
    offset: u64,
    scratch: &'a mut Vec<f32>,
) -> &'a [f32] {
    match drop {
        Some(w) => {
            scratch.clear();
            scratch.extend_from_slice(p);
            w.stream.apply(offset, scratch, w.scale);
            scratch
        }
        None => p,
    }
}

#[cfg(test)]
mod tests {
    use burn::tensor::activation::softmax;

    use super::*;
    use crate::backend::testing::{relative_diff, signed as tensor};

    fn to_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
        t.into_data().try_to_vec::<f32>().unwrap()
    }

    /// The same attention in Burn's ops, with the dropout mask of `stream` as a constant.
    fn reference(
        q: Tensor<3>,
        k: Tensor<3>,
        v: Tensor<3>,
        heads: usize,
        drop: Option<(MaskStream, f64)>,
    ) -> Tensor<3> {
        let [b, sq, d] = q.dims();
        let sk = k.dims()[1];
        let dk = d / heads;
        let split = |x: Tensor<3>, s: usize| x.reshape([b, s, heads, dk]).swap_dims(1, 2);
        let scores = split(q, sq).matmul(split(k, sk).swap_dims(2, 3)) / (dk as f32).sqrt();
        let mut w = softmax(scores, 3);
        if let Some((stream, p)) = drop {
            let n = b * heads * sq * sk;
            let scale = (1.0 / (1.0 - p)) as f32;
            let mask: Vec<f32> = (0..n as u64)
                .map(|i| if stream.keep(i) { scale } else { 0.0 })
                .collect();
            let mask =
                Tensor::<4>::from_data(TensorData::new(mask, [b, heads, sq, sk]), &w.device());
            w = w * mask;
        }
        w.matmul(split(v, sk)).swap_dims(1, 2).reshape([b, sq, d])
    }

    type Results = [Vec<f32>; 4];

    fn run(
        dims: [usize; 4],
        heads: usize,
        drop: Option<(MaskStream, f64)>,
        custom: bool,
    ) -> Results {
        let [b, sq, sk, d] = dims;
        let device = Device::flex().autodiff();
        let q = tensor([b, sq, d], 1, &device).require_grad();
        let k = tensor([b, sk, d], 2, &device).require_grad();
        let v = tensor([b, sk, d], 3, &device).require_grad();
        let y = if custom {
            let [batch, sq, d] = q.dims();
            let dims = Dims {
                batch,
                sq,
                sk,
                d,
                heads,
            };
            // The op itself with a given stream, so that the reference can use the same mask.
            let drop = drop.map(|(stream, p)| WeightDropout::new(stream, p));
            attend_with(&q, &k, &v, dims, drop).expect("flex autodiff")
        } else {
            reference(q.clone(), k.clone(), v.clone(), heads, drop)
        };
        let probe = tensor([b, sq, d], 4, &device);
        let grads = (y.clone() * probe).sum().backward();
        [
            to_vec(y),
            to_vec(q.grad(&grads).unwrap()),
            to_vec(k.grad(&grads).unwrap()),
            to_vec(v.grad(&grads).unwrap()),
        ]
    }

    /// Self- and cross-attention shapes (queries fewer than keys, as the decoder's), one and
    /// several heads, batch 1 and 5, token counts that are no multiple of a SIMD width, with
    /// and without dropout.
    #[test]
    fn values_and_gradients_match_burns_autodiff() {
        let cases = [
            ([1, 7, 7, 8], 2),
            ([5, 13, 13, 12], 4),
            ([2, 5, 37, 16], 4),
            ([1, 30, 70, 64], 4),
            ([3, 17, 17, 6], 1),
        ];
        for (dims, heads) in cases {
            for drop in [
                None,
                Some((MaskStream::new(0xfeed, 0.1), 0.1)),
                Some((MaskStream::new(3, 0.5), 0.5)),
            ] {
                let fast = run(dims, heads, drop, true);
                let slow = run(dims, heads, drop, false);
                for (what, a, b) in ["context", "dq", "dk", "dv"]
                    .iter()
                    .zip(&fast)
                    .zip(&slow)
                    .map(|((w, a), b)| (w, a, b))
                {
                    let diff = relative_diff(a, b);
                    assert!(
                        diff <= 1e-4,
                        "{dims:?} heads {heads} dropout {:?}: {what} differs by {diff:e}",
                        drop.map(|d| d.1)
                    );
                }
            }
        }
    }

    #[test]
    fn gradients_are_deterministic() {
        let drop = Some((MaskStream::new(7, 0.1), 0.1));
        assert_eq!(
            run([4, 30, 60, 16], 4, drop, true),
            run([4, 30, 60, 16], 4, drop, true)
        );
    }

    #[test]
    fn public_entry_point_runs_on_flex_autodiff_only() {
        let device = Device::flex().autodiff();
        let q = tensor([2, 5, 8], 1, &device).require_grad();
        let out = multi_head_attention(&q, &q, &q, 2, Some(0.1)).expect("flex autodiff");
        assert_eq!(out.dims(), [2, 5, 8]);
        let grads = out.sum().backward();
        assert!(q.grad(&grads).is_some());
        let flex = Device::flex();
        let q = tensor([2, 5, 8], 1, &flex);
        assert!(multi_head_attention(&q, &q, &q, 2, None).is_none());
    }
}
