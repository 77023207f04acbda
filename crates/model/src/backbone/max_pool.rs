//! The ResNet stem's 3x3 stride-2 max pooling (padding 1), with a flex inference path.
//!
//! burn-flex 0.22 pools one scalar comparison at a time and records the argmax indices too
//! (its `max_pool2d` goes through the with-indices kernel): about 10 % of a paper-2d forward at
//! 960 x 540 (`perf`). This path computes the same maxima row by row: the vertical maximum of
//! three input rows element-wise, then the horizontal maximum of three with stride 2 from the
//! row's even and odd columns, loops the compiler vectorises. Everywhere else (autodiff, other
//! backends, other pooling shapes) it is Burn's `MaxPool2d`.

use burn::nn::PaddingConfig2d;
use burn::nn::pool::MaxPool2d;
use burn::prelude::*;
use rayon::prelude::*;

use crate::flex_kernels::{f32_slice, flex_contiguous, flex_tensor, is_flex_f32};

/// `pool.forward(x)`, `[B, C, H, W]` -> `[B, C, H_out, W_out]`.
pub fn max_pool(pool: &MaxPool2d, x: Tensor<4>) -> Tensor<4> {
    let stem_shape = pool.kernel_size == [3, 3]
        && pool.stride == [2, 2]
        && pool.dilation == [1, 1]
        && !pool.ceil_mode
        && pool.padding == PaddingConfig2d::Explicit(1, 1, 1, 1);
    let [b, c, h, w] = x.dims();
    if !stem_shape || !is_flex_f32(&x) || h == 0 || w == 0 {
        return pool.forward(x);
    }
    // PyTorch / Burn: floor((n + 2 - 3) / 2) + 1.
    let (out_h, out_w) = ((h - 1) / 2 + 1, (w - 1) / 2 + 1);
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

/// The maximum, NaN if either is NaN (as PyTorch's and Burn's pooling).
#[inline(always)]
fn max_nan(a: f32, b: f32) -> f32 {
    if b > a || b.is_nan() { b } else { a }
}

#[cfg(test)]
mod tests {
    use burn::nn::pool::MaxPool2dConfig;
    use burn::tensor::{Distribution, Tolerance};

    use super::*;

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
            let x = Tensor::<4>::random([2, 3, h, w], Distribution::Normal(0.0, 1.0), &device);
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
}
