//! The ResNet stem's 3x3 stride-2 max pooling (padding 1), with a flex inference path.
//!
//! burn-flex 0.22 pools one scalar comparison at a time and records the argmax indices too
//! (its `max_pool2d` goes through the with-indices kernel): about 10 % of a paper-2d forward at
//! 960 x 540 (`perf`). This path computes the same maxima row by row: the vertical maximum of
//! three input rows element-wise, then the horizontal maximum of three with stride 2 from the
//! row's even and odd columns, loops the compiler vectorises. Training on flex (with the
//! training kernels) runs the same forward as a custom autodiff operation whose backward
//! sends each output's gradient to its window's maximum, chosen as burn-flex chooses it (the
//! first maximum in row-major window order, a NaN over any number), so gradients equal
//! Burn's also where a ReLU left ties at zero. Everywhere else (other backends, other
//! pooling shapes, kernels off) it is Burn's `MaxPool2d`.

use burn::nn::PaddingConfig2d;
use burn::nn::pool::MaxPool2d;
use burn::prelude::*;
use rayon::prelude::*;

use burn::tensor::DType;

use crate::flex_kernels::{
    f32_slice, flex_contiguous, flex_tensor, is_flex_f32, is_flex_training, made_contiguous,
};

/// Output size of the stem pooling (3x3, stride 2, padding 1): PyTorch / Burn's
/// `floor((n + 2 - 3) / 2) + 1`.
fn pooled(n: usize) -> usize {
    (n - 1) / 2 + 1
}

/// `pool.forward(x)`, `[B, C, H, W]` -> `[B, C, H_out, W_out]`.
pub fn max_pool(pool: &MaxPool2d, x: Tensor<4>) -> Tensor<4> {
    let stem_shape = pool.kernel_size == [3, 3]
        && pool.stride == [2, 2]
        && pool.dilation == [1, 1]
        && !pool.ceil_mode
        && pool.padding == PaddingConfig2d::Explicit(1, 1, 1, 1);
    let [b, c, h, w] = x.dims();
    if stem_shape && h > 0 && w > 0 && is_flex_training(&x.device()) && x.dtype() == DType::F32 {
        if let Some(y) = training::max_pool(&x) {
            return y;
        }
    }
    if !stem_shape || !is_flex_f32(&x) || h == 0 || w == 0 {
        return pool.forward(x);
    }
    let (out_h, out_w) = (pooled(h), pooled(w));
    let x = flex_contiguous(x);
    let x = f32_slice(&x);
    let mut out = vec![0.0f32; b * c * out_h * out_w];
    out.par_chunks_mut(out_h * out_w)
        .zip(x.par_chunks(h * w))
        .for_each(|(o, plane)| pool_plane(plane, h, w, o, out_w));
    flex_tensor(out, [b, c, out_h, out_w])
}

/// One channel plane `[H, W]` -> `[H_out, W_out]`.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl", "x86_64+avx2+fma"))]
fn pool_plane(plane: &[f32], h: usize, w: usize, out: &mut [f32], out_w: usize) {
    // Padded row: column p is input column p - 1, -inf outside (padding never wins a max).
    let padded_w = 2 * out_w + 2;
    let mut column_max = vec![f32::NEG_INFINITY; padded_w];
    let mut even = vec![0.0f32; out_w + 1];
    let mut odd = vec![0.0f32; out_w + 1];
    for (oy, out_row) in out.chunks_exact_mut(out_w).enumerate() {
        // Input rows 2 oy - 1 .. 2 oy + 1, inside the image.
        let rows = (2 * oy).saturating_sub(1)..(2 * oy + 2).min(h);
        column_max.fill(f32::NEG_INFINITY);
        for y in rows {
            let src = &plane[y * w..][..w];
            for (m, v) in column_max[1..=w].iter_mut().zip(src) {
                *m = max_nan(*m, *v);
            }
        }
        for ((e, o), pair) in even
            .iter_mut()
            .zip(odd.iter_mut())
            .zip(column_max.chunks_exact(2))
        {
            *e = pair[0];
            *o = pair[1];
        }
        // Output column ox covers padded columns 2 ox .. 2 ox + 2.
        for (((d, a), b), c) in out_row.iter_mut().zip(&even).zip(&odd).zip(&even[1..]) {
            *d = max_nan(max_nan(*a, *b), *c);
        }
    }
}

/// The stem pooling as a custom autodiff operation on flex.
mod training {
    use burn::tensor::TensorData;
    use burn_autodiff::Autodiff;
    use burn_autodiff::checkpoint::base::Checkpointer;
    use burn_autodiff::checkpoint::strategy::NoCheckpointing;
    use burn_autodiff::grads::Gradients;
    use burn_autodiff::ops::{Backward, Ops, OpsKind};
    use burn_flex::{Flex, FlexTensor};

    use super::*;

    type FlexAutodiff = Autodiff<Flex, NoCheckpointing>;

    /// `[B, C, H, W]` (flex autodiff f32) -> `[B, C, H_out, W_out]`, or `None` for another
    /// kind of tensor.
    pub(super) fn max_pool(x: &Tensor<4>) -> Option<Tensor<4>> {
        let [b, c, h, w] = x.dims();
        let xa = x.clone().try_into_primitive::<FlexAutodiff>().ok()?;
        let input = made_contiguous(xa.primitive());
        let (out_h, out_w) = (pooled(h), pooled(w));
        let values = input.as_slice::<f32>()?;
        let mut out = vec![0.0f32; b * c * out_h * out_w];
        out.par_chunks_mut(out_h * out_w)
            .zip(values.par_chunks(h * w))
            .for_each(|(o, plane)| pool_plane(plane, h, w, o, out_w));
        let out = FlexTensor::from_data(TensorData::new(out, [b, c, out_h, out_w]));
        let pooled_values = out.clone();
        let output = match MaxPoolBackward
            .prepare::<NoCheckpointing>([xa.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => prep.finish((input, pooled_values, [b, c, h, w]), out),
            OpsKind::UnTracked(prep) => prep.finish(out),
        };
        Some(Tensor::from_primitive::<FlexAutodiff>(output))
    }

    #[derive(Debug)]
    struct MaxPoolBackward;

    impl Backward<Flex, 1> for MaxPoolBackward {
        /// The input and the pooled output (both contiguous) and the input's shape.
        type State = (FlexTensor, FlexTensor, [usize; 4]);

        fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
            let [node] = ops.parents;
            let grad = grads.consume::<Flex>(&ops.node);
            let Some(node) = node else { return };
            let (input, pooled_values, [b, c, h, w]) = ops.state;
            let grad = made_contiguous(&grad);
            let (g, x, y) = (
                f32_slice(&grad),
                f32_slice(&input),
                f32_slice(&pooled_values),
            );
            let (out_h, out_w) = (pooled(h), pooled(w));
            let mut gx = vec![0.0f32; b * c * h * w];
            gx.par_chunks_mut(h * w)
                .zip(x.par_chunks(h * w))
                .zip(y.par_chunks(out_h * out_w).zip(g.par_chunks(out_h * out_w)))
                .for_each(|((gx, x), (y, g))| route_plane(x, y, g, h, w, out_w, gx));
            grads.register::<Flex>(
                node.id,
                FlexTensor::from_data(TensorData::new(gx, [b, c, h, w])),
            );
        }
    }

    /// Adds each output gradient of one plane to its window's maximum, chosen as burn-flex
    /// chooses it: the first position in row-major window order holding the maximum `y`, or
    /// with a NaN in the window (then `y` is NaN) the last NaN. Window positions are visited
    /// in that order for a whole output row at once ([`mark`], a loop the compiler
    /// vectorises over the even and odd input columns), so each output needs one scalar
    /// scatter-add instead of nine compare-and-branch steps (measured: about 7 % of a tiny-3d
    /// training step before).
    fn route_plane(
        x: &[f32],
        y: &[f32],
        g: &[f32],
        h: usize,
        w: usize,
        out_w: usize,
        gx: &mut [f32],
    ) {
        let mut code = vec![NONE; out_w];
        let mut halves = Vec::with_capacity(w);
        for (oy, (g_row, y_row)) in g.chunks_exact(out_w).zip(y.chunks_exact(out_w)).enumerate() {
            let first_row = (2 * oy).saturating_sub(1);
            code.fill(NONE);
            for (r, iy) in (first_row..(2 * oy + 2).min(h)).enumerate() {
                let src = &x[iy * w..][..w];
                super::super::conv_bn::split_even_odd(src, &mut halves);
                let (even, odd) = halves.split_at(w.div_ceil(2));
                // Window column `dx` of output `ox` is input column `2 ox + dx - 1`: odd
                // column `ox - 1`, even column `ox`, odd column `ox`.
                for dx in 0..3usize {
                    if dx > w {
                        continue;
                    }
                    let lo = usize::from(dx == 0);
                    let hi = ((w - dx) / 2 + 1).min(out_w);
                    if lo >= hi {
                        continue;
                    }
                    let column: &[f32] = match dx {
                        0 => &odd[lo - 1..hi - 1],
                        1 => &even[lo..hi],
                        _ => &odd[lo..hi],
                    };
                    mark(
                        &mut code[lo..hi],
                        &y_row[lo..hi],
                        column,
                        (3 * r + dx) as u32,
                    );
                }
            }
            for (ox, (c, gv)) in code.iter().zip(g_row).enumerate() {
                if *c == NONE {
                    continue; // an empty window: no input (does not happen for h, w >= 1)
                }
                let (r, dx) = (*c as usize / 3, *c as usize % 3);
                gx[(first_row + r) * w + 2 * ox + dx - 1] += gv;
            }
        }
    }

    /// No window position chosen yet.
    const NONE: u32 = u32::MAX;

    /// Records position `p` for the outputs whose maximum it is: with a non-NaN maximum the
    /// first position equal to it, with a NaN maximum the last NaN (burn-flex's rule).
    /// Branch-free on 32-bit lanes (a branch per element mispredicts on real activations).
    #[multiversion::multiversion(targets("x86_64+avx512f+avx512vl", "x86_64+avx2+fma"))]
    fn mark(code: &mut [u32], y: &[f32], column: &[f32], p: u32) {
        for ((c, yv), v) in code.iter_mut().zip(y).zip(column) {
            let y_nan = yv.is_nan();
            let hit = (y_nan & v.is_nan()) | (!y_nan & (*c == NONE) & (*v == *yv));
            *c = if hit { p } else { *c };
        }
    }
}

/// The maximum, NaN if either is NaN (as PyTorch's and Burn's pooling).
#[inline(always)]
fn max_nan(a: f32, b: f32) -> f32 {
    if b > a || b.is_nan() { b } else { a }
}

#[cfg(test)]
mod tests {
    use burn::nn::pool::MaxPool2dConfig;
    use burn::tensor::{TensorData, Tolerance};

    use super::*;
    use crate::backend::testing::uniform;

    fn stem_pool() -> MaxPool2d {
        MaxPool2dConfig::new([3, 3])
            .with_strides([2, 2])
            .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
            .init()
    }

    #[test]
    fn matches_burns_pooling_on_odd_and_even_sizes() {
        let device = Device::flex();
        let pool = stem_pool();
        for [h, w] in [[1, 1], [2, 3], [7, 8], [9, 13], [30, 17]] {
            let x = (uniform([2, 3, h, w], (h * 100 + w) as u64, &device) - 0.5) * 3.0;
            let ours = max_pool(&pool, x.clone());
            let burn = pool.forward(x);
            assert_eq!(ours.dims(), burn.dims(), "{h}x{w}");
            ours.into_data()
                .assert_approx_eq::<f32>(&burn.into_data(), Tolerance::absolute(0.0));
        }
    }

    /// A NaN input gives NaN where it is pooled, in the same places as Burn's pooling.
    #[test]
    fn nan_propagates() {
        let device = Device::flex();
        let mut values = vec![0.0f32; 16];
        values[5] = f32::NAN;
        let x = Tensor::<4>::from_data(TensorData::new(values, [1, 1, 4, 4]), &device);
        let values = |t: Tensor<4>| t.into_data().try_to_vec::<f32>().unwrap();
        let y = values(max_pool(&stem_pool(), x.clone()));
        // Output (0, 0) covers input rows 0..2 and columns 0..2, which hold the NaN at (1, 1).
        assert!(y[0].is_nan(), "{y:?}");
        assert!(y.iter().filter(|v| !v.is_nan()).all(|v| *v == 0.0), "{y:?}");
        let burn = values(stem_pool().forward(x));
        let nan_at = |v: &[f32]| v.iter().map(|x| x.is_nan()).collect::<Vec<_>>();
        assert_eq!(nan_at(&y), nan_at(&burn), "ours {y:?}, Burn's {burn:?}");
    }

    /// Training on flex: the custom operation's values and gradients equal Burn's, ties at
    /// zero (as after a ReLU) included, batch 1 and 5, odd and even sizes.
    #[test]
    fn training_path_matches_burns_autodiff() {
        let device = Device::flex().autodiff();
        let cases = [
            ([1, 3, 9, 7], 1u64, false),
            ([5, 2, 8, 11], 2, false),
            ([2, 4, 1, 6], 3, false),
            ([1, 2, 10, 9], 4, true),
            ([1, 1, 2, 2], 5, false),
        ];
        for (dims, seed, with_nan) in cases {
            let n: usize = dims.iter().product();
            let mut s = seed;
            let values: Vec<f32> = (0..n)
                .map(|i| {
                    s = s
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    if with_nan && i % 7 == 3 {
                        return f32::NAN; // windows with one NaN and with two
                    }
                    // About half zeros, some of them negative: the ties a ReLU leaves.
                    let v = (((s >> 40) as f32 / (1u64 << 24) as f32) - 0.5).max(0.0);
                    if i % 5 == 0 && v == 0.0 { -0.0 } else { v }
                })
                .collect();
            let x = Tensor::<4>::from_data(TensorData::new(values, dims), &device).require_grad();
            let probe_dims = stem_pool().forward(x.clone().detach()).dims();
            let pn: usize = probe_dims.iter().product();
            let probe = Tensor::<4>::from_data(
                TensorData::new(
                    (0..pn).map(|i| 1.0 + i as f32).collect::<Vec<f32>>(),
                    probe_dims,
                ),
                &device,
            );
            let fast = training::max_pool(&x).expect("flex autodiff");
            let slow = stem_pool().forward(x.clone());
            // Compared as bits: NaN outputs must be NaN on both sides.
            let bits = |t: Tensor<4>| -> Vec<u32> {
                t.into_data()
                    .try_to_vec::<f32>()
                    .unwrap()
                    .iter()
                    .map(|v| v.to_bits())
                    .collect()
            };
            assert_eq!(bits(fast.clone()), bits(slow.clone()), "{dims:?} values");
            // The probe has no NaN, so NaN outputs still send finite gradients back; the
            // gradient is masked where the product is NaN (the loss would be NaN anyway).
            let zero_nan = |t: Tensor<4>| t.clone().mask_fill(t.is_nan(), 0.0);
            let g_fast = x
                .grad(&(zero_nan(fast) * probe.clone()).sum().backward())
                .unwrap();
            let g_slow = x.grad(&(zero_nan(slow) * probe).sum().backward()).unwrap();
            assert_eq!(bits(g_fast), bits(g_slow), "{dims:?} gradients");
        }
    }
}
