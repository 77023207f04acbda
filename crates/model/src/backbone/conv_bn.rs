//! Convolution + frozen batch norm (+ residual) (+ ReLU): the ResNet unit, with a fast
//! inference path on flex.
//!
//! [`conv_bn`] computes `act(bn(conv(x)) + residual)`. Everywhere except flex inference it is
//! exactly that composition of Burn ops (so training under autodiff, ndarray and wgpu run
//! Burn's own kernels). On flex without autodiff (inference, validation, the demo) it runs its
//! own convolution. Written here because burn-flex 0.22's `conv2d` spends much of a ResNet
//! forward outside its matrix kernels (`perf` on `xtask bench-model`): it converts every input
//! to NHWC on one thread, reorders the weights on every call, zero-fills a fresh im2col buffer
//! per 512-pixel tile and scatters each tile's result into NCHW one strided element at a time;
//! the batch norm, residual add and ReLU then make three more passes over memory. This path
//! stays in NCHW:
//!
//! * 3x3 stride-1 convolutions (most of a ResNet's work) run as Winograd F(2x2, 3x3), 2.25x
//!   fewer multiplications (`backbone/winograd.rs`);
//! * the others: im2col straight from NCHW into `[C_in * kh * kw, pixels]` bands of output
//!   rows, so the weight tensor `[C_out, C_in, kh, kw]` already is the GEMM's left matrix, and
//!   one GEMM per band (the `gemm` crate, whose kernels burn-flex uses too) writing straight
//!   into the NCHW output; 1x1 stride-1 convolutions skip im2col;
//! * bands run in parallel, or, when a layer has too few pixels for that, band by band with
//!   all threads inside;
//! * batch norm, residual and ReLU (`Epilogue`) on each band's output right after it is
//!   computed, in the same float order as the composition.
//!
//! Results equal the composition up to float rounding (other summation orders; the tests
//! compare both paths on every shape the backbones use). No GEMM splits its inner dimension
//! across threads, so every run sums in the same order: inference stays deterministic.

use burn::nn::PaddingConfig2d;
use burn::nn::conv::Conv2d;
use burn::prelude::*;
use burn::tensor::DType;
use burn::tensor::activation::relu;
use gemm::Parallelism;
use rayon::prelude::*;

use super::{conv_bn_grad, winograd};
use crate::flex_kernels::{
    SharedMut, f32_slice, flex_contiguous, flex_tensor, for_each_band, is_flex_inference,
};
use crate::frozen_bn::FrozenBatchNorm;

/// Output pixels per im2col band: enough columns for the GEMM kernels to run at speed, few
/// enough that a band's im2col (`C_in * kh * kw` rows) stays near the caches and large layers
/// split into several bands to run in parallel.
const BAND_COLUMNS: usize = 1024;

/// `act(bn(conv(x)) + residual)`: `[B, C_in, H, W]` -> `[B, C_out, H_out, W_out]`;
/// `residual`, when given, is `[B, C_out, H_out, W_out]`.
pub fn conv_bn(
    conv: &Conv2d,
    bn: Option<&FrozenBatchNorm>,
    x: Tensor<4>,
    residual: Option<Tensor<4>>,
    apply_relu: bool,
) -> Tensor<4> {
    if let Some(geometry) = flex_geometry(conv, bn, &x, residual.as_ref()) {
        return flex_conv_bn(&geometry, conv, bn, x, residual, apply_relu);
    }
    if let Some(geometry) = conv_bn_grad::flex_autodiff_geometry(conv, bn, &x, residual.as_ref()) {
        if let Some(y) =
            conv_bn_grad::conv_bn(&geometry, conv, bn, &x, residual.as_ref(), apply_relu)
        {
            return y;
        }
    }
    composed(conv, bn, x, residual, apply_relu)
}

/// The same computation as a composition of Burn ops (any device, autodiff included).
pub fn composed(
    conv: &Conv2d,
    bn: Option<&FrozenBatchNorm>,
    x: Tensor<4>,
    residual: Option<Tensor<4>>,
    apply_relu: bool,
) -> Tensor<4> {
    let mut y = conv.forward(x);
    if let Some(bn) = bn {
        y = bn.forward(y);
    }
    if let Some(r) = residual {
        y = y + r;
    }
    if apply_relu { relu(y) } else { y }
}

/// Shapes of one convolution (NCHW input, OIHW weight).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct ConvGeometry {
    pub batch: usize,
    pub c_in: usize,
    pub h: usize,
    pub w: usize,
    pub c_out: usize,
    pub kh: usize,
    pub kw: usize,
    pub stride: [usize; 2],
    pub dilation: [usize; 2],
    /// Top and left padding (bottom and right only enter `out_h`, `out_w`).
    pub pad: [usize; 2],
    pub out_h: usize,
    pub out_w: usize,
}

impl ConvGeometry {
    /// `C_in * kh * kw`: the GEMM's inner dimension.
    pub(super) fn patch_len(&self) -> usize {
        self.c_in * self.kh * self.kw
    }

    /// A 1x1 stride-1 unpadded convolution is a plain matrix product with the input.
    pub(super) fn is_pointwise(&self) -> bool {
        self.kh == 1 && self.kw == 1 && self.stride == [1, 1] && self.pad == [0, 0]
    }

    /// 3x3 stride-1 undilated convolutions run as Winograd F(2x2, 3x3) ([`winograd`]).
    fn winograd(&self) -> Option<winograd::Conv3x3> {
        (self.kh == 3 && self.kw == 3 && self.stride == [1, 1] && self.dilation == [1, 1]).then(
            || winograd::Conv3x3 {
                c_in: self.c_in,
                h: self.h,
                w: self.w,
                c_out: self.c_out,
                pad: self.pad,
                out_h: self.out_h,
                out_w: self.out_w,
            },
        )
    }
}

/// The geometry when the call can take the flex inference path (flex without autodiff);
/// `None` otherwise.
fn flex_geometry(
    conv: &Conv2d,
    bn: Option<&FrozenBatchNorm>,
    x: &Tensor<4>,
    residual: Option<&Tensor<4>>,
) -> Option<ConvGeometry> {
    if !is_flex_inference(&x.device()) {
        return None;
    }
    conv_geometry(conv, bn, x, residual)
}

/// The geometry when a hand-written convolution can compute the call on `x`'s device: f32
/// throughout, every tensor on that device, ungrouped, explicit or no padding, a residual of
/// the output's shape; `None` otherwise. Callers check the device kind.
pub(super) fn conv_geometry(
    conv: &Conv2d,
    bn: Option<&FrozenBatchNorm>,
    x: &Tensor<4>,
    residual: Option<&Tensor<4>>,
) -> Option<ConvGeometry> {
    let device = x.device();
    if x.dtype() != DType::F32 {
        return None;
    }
    let weight = conv.weight.val();
    if conv.groups != 1 || weight.dtype() != DType::F32 || weight.device() != device {
        return None;
    }
    let f32_on_device = |t: Tensor<1>| t.dtype() == DType::F32 && t.device() == device;
    if let Some(bias) = &conv.bias
        && !f32_on_device(bias.val())
    {
        return None;
    }
    if let Some(bn) = bn {
        let tensors = [&bn.weight, &bn.bias, &bn.running_mean, &bn.running_var];
        if !tensors.iter().all(|p| f32_on_device(p.val())) {
            return None;
        }
    }
    let (pad_top, pad_left, pad_bottom, pad_right) = match conv.padding {
        PaddingConfig2d::Valid => (0, 0, 0, 0),
        PaddingConfig2d::Explicit(t, l, b, r) => (t, l, b, r),
        PaddingConfig2d::Same => return None,
    };
    let [batch, c_in, h, w] = x.dims();
    let [c_out, weight_c_in, kh, kw] = weight.dims();
    let [sh, sw] = conv.stride;
    let [dh, dw] = conv.dilation;
    if weight_c_in != c_in || kh == 0 || kw == 0 || sh == 0 || sw == 0 || dh == 0 || dw == 0 {
        return None;
    }
    let span_h = dh * (kh - 1) + 1;
    let span_w = dw * (kw - 1) + 1;
    if h + pad_top + pad_bottom < span_h || w + pad_left + pad_right < span_w {
        return None;
    }
    let geometry = ConvGeometry {
        batch,
        c_in,
        h,
        w,
        c_out,
        kh,
        kw,
        stride: [sh, sw],
        dilation: [dh, dw],
        pad: [pad_top, pad_left],
        out_h: (h + pad_top + pad_bottom - span_h) / sh + 1,
        out_w: (w + pad_left + pad_right - span_w) / sw + 1,
    };
    if let Some(r) = residual {
        let out_dims = [batch, c_out, geometry.out_h, geometry.out_w];
        if r.dims() != out_dims || r.device() != device || r.dtype() != DType::F32 {
            return None;
        }
    }
    Some(geometry)
}

/// The per-channel affine map after the convolution: `y = (conv + bias) * scale + shift`.
pub(super) struct ChannelAffine {
    pub bias: Vec<f32>,
    pub scale: Vec<f32>,
    pub shift: Vec<f32>,
}

impl ChannelAffine {
    /// The conv's bias (or 0) and the frozen batch norm's `scale`, `shift` (or 1, 0), computed
    /// in the same f32 operations as [`FrozenBatchNorm::forward`].
    /// The parameters are read without autodiff (`inner`): nothing here receives gradients
    /// (a training caller handles the convolution's own bias, if any, itself).
    pub(super) fn new(conv: &Conv2d, bn: Option<&FrozenBatchNorm>, c_out: usize) -> Self {
        let values = |t: Tensor<1>| f32_slice(&flex_contiguous(t.inner())).to_vec();
        let bias = match &conv.bias {
            Some(b) => values(b.val()),
            None => vec![0.0; c_out],
        };
        let (scale, shift) = match bn {
            Some(bn) => {
                let (weight, beta) = (values(bn.weight.val()), values(bn.bias.val()));
                let (mean, var) = (values(bn.running_mean.val()), values(bn.running_var.val()));
                let eps = bn.epsilon as f32;
                let scale: Vec<f32> = (0..c_out)
                    .map(|c| weight[c] * (var[c] + eps).sqrt().recip())
                    .collect();
                let shift = (0..c_out).map(|c| beta[c] - mean[c] * scale[c]).collect();
                (scale, shift)
            }
            None => (vec![1.0; c_out], vec![0.0; c_out]),
        };
        Self { bias, scale, shift }
    }
}

fn flex_conv_bn(
    g: &ConvGeometry,
    conv: &Conv2d,
    bn: Option<&FrozenBatchNorm>,
    x: Tensor<4>,
    residual: Option<Tensor<4>>,
    apply_relu: bool,
) -> Tensor<4> {
    let x = flex_contiguous(x);
    let weight = flex_contiguous(conv.weight.val());
    let affine = ChannelAffine::new(conv, bn, g.c_out);
    let residual = residual.map(flex_contiguous);
    let mut out = vec![0.0f32; g.batch * g.c_out * g.out_h * g.out_w];
    convolve(
        g,
        f32_slice(&x),
        f32_slice(&weight),
        &mut out,
        &affine,
        residual.as_ref().map(f32_slice),
        apply_relu,
    );
    flex_tensor(out, [g.batch, g.c_out, g.out_h, g.out_w])
}

/// `out[b, co, oy, ox] = sum over (ci, i, j) of w[co, ci, i, j] * x[b, ci, iy, ix]` with
/// `iy = oy * sh + i * dh - pad_top`, `ix = ox * sw + j * dw - pad_left` (zero outside).
/// `x`: `[B, C_in, H, W]`, `w`: `[C_out, C_in, kh, kw]`, `out`: `[B, C_out, H_out, W_out]`.
/// Then `out = act((out + bias) * scale + shift + residual)` (`Epilogue`).
pub(super) fn convolve(
    g: &ConvGeometry,
    x: &[f32],
    w: &[f32],
    out: &mut [f32],
    affine: &ChannelAffine,
    residual: Option<&[f32]>,
    relu: bool,
) {
    let pixels = g.out_h * g.out_w;
    let k = g.patch_len();
    let threads = rayon::current_num_threads();
    let all_threads = if threads > 1 {
        Parallelism::Rayon(threads)
    } else {
        Parallelism::None
    };
    let winograd = g.winograd();
    let winograd_weights = winograd.map(|_| winograd::transform_weights(w, g.c_out, g.c_in));
    for b in 0..g.batch {
        let xb = &x[b * g.c_in * g.h * g.w..][..g.c_in * g.h * g.w];
        let ob = &mut out[b * g.c_out * pixels..][..g.c_out * pixels];
        let epilogue = Epilogue {
            affine,
            residual: residual.map(|r| &r[b * g.c_out * pixels..][..g.c_out * pixels]),
            plane: pixels,
            relu,
        };
        if let (Some(shape), Some(u)) = (&winograd, &winograd_weights) {
            winograd::convolve(shape, xb, u, ob, &epilogue);
            continue;
        }
        if g.is_pointwise() {
            // SAFETY: all three matrices lie inside their slices with the strides given.
            unsafe {
                matmul(
                    g.c_out,
                    pixels,
                    k,
                    ob.as_mut_ptr(),
                    pixels,
                    w,
                    xb,
                    pixels,
                    all_threads,
                )
            };
            ob.par_chunks_mut(pixels.max(1))
                .enumerate()
                .for_each(|(c, o)| epilogue.apply(c, 0, o));
            continue;
        }
        let rows_per_band = (BAND_COLUMNS / g.out_w).clamp(1, g.out_h);
        let bands = g.out_h.div_ceil(rows_per_band);
        let band_rows = |band: usize| {
            let y0 = band * rows_per_band;
            (y0, (y0 + rows_per_band).min(g.out_h))
        };
        let dst = SharedMut(ob.as_mut_ptr());
        // One band: im2col, then its GEMM into the band's output columns.
        let run_band = |col: &mut Vec<f32>, band: usize, parallelism: Parallelism| {
            let (y0, y1) = band_rows(band);
            let n = (y1 - y0) * g.out_w;
            col.resize(k * n, 0.0);
            im2col(
                g,
                xb,
                y0,
                y1,
                col,
                matches!(parallelism, Parallelism::Rayon(_)),
            );
            let dst = dst;
            // SAFETY: band `band` writes columns `y0 * W_out .. y1 * W_out` of every output
            // row: inside `ob`, and disjoint from every other band's columns.
            unsafe {
                matmul(
                    g.c_out,
                    n,
                    k,
                    dst.0.add(y0 * g.out_w),
                    pixels,
                    w,
                    col,
                    n,
                    parallelism,
                )
            };
            for c in 0..g.c_out {
                // SAFETY: the same columns of row `c` that the GEMM just wrote for this band.
                let values = unsafe {
                    std::slice::from_raw_parts_mut(dst.0.add(c * pixels + y0 * g.out_w), n)
                };
                epilogue.apply(c, y0 * g.out_w, values);
            }
        };
        for_each_band(bands, |band, parallel, col, _| {
            let parallelism = if parallel {
                all_threads
            } else {
                Parallelism::None
            };
            run_band(col, band, parallelism)
        });
    }
}

/// `dst[m, n] = lhs[m, k] * rhs[k, n]` (row-major; `lhs` dense with row stride `k`; `dst` and
/// `rhs` with row strides `dst_rs`, `rhs_rs` and unit column stride).
///
/// # Safety
/// `dst` must be valid for writes of `(m - 1) * dst_rs + n` elements and no other thread may
/// access those written; `lhs.len() >= m * k`; `rhs.len() >= (k - 1) * rhs_rs + n`.
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn matmul(
    m: usize,
    n: usize,
    k: usize,
    dst: *mut f32,
    dst_rs: usize,
    lhs: &[f32],
    rhs: &[f32],
    rhs_rs: usize,
    parallelism: Parallelism,
) {
    debug_assert!(lhs.len() >= m * k);
    debug_assert!(k == 0 || rhs.len() >= (k - 1) * rhs_rs + n);
    // SAFETY: the caller guarantees the extents; `read_dst = false` with alpha 0, beta 1 writes
    // `dst = lhs * rhs` without reading it.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst,
            1,
            dst_rs as isize,
            false,
            lhs.as_ptr(),
            1,
            k as isize,
            rhs.as_ptr(),
            1,
            rhs_rs as isize,
            0.0,
            1.0,
            false,
            false,
            false,
            parallelism,
        )
    }
}

/// Fills `col` (`[C_in * kh * kw, (y1 - y0) * W_out]`, row-major) with the patches of output
/// rows `y0..y1`; row `(ci * kh + i) * kw + j` holds `x[ci, iy, ix]` for every output pixel.
///
/// The `kw` rows of one `(ci, i)` are filled together, input row by input row: for stride 1
/// each is a copy of a slice of the input row; for stride 2 the input row is first split into
/// its even and odd columns, and each of the `kw` rows is a copy of a slice of one of them
/// (a strided gather per element measured about 13 % of a tiny training step, in the stem's
/// 7x7 / 2 convolution).
pub(super) fn im2col(
    g: &ConvGeometry,
    x: &[f32],
    y0: usize,
    y1: usize,
    col: &mut [f32],
    parallel: bool,
) {
    let n = (y1 - y0) * g.out_w;
    let [sh, sw] = g.stride;
    let tap_columns = |j: usize| tap_columns(g, j);
    let fill_rows = |(ci_i, dst): (usize, &mut [f32])| {
        let (ci, i) = (ci_i / g.kh, ci_i % g.kh);
        let plane = &x[ci * g.h * g.w..][..g.h * g.w];
        let mut halves = Vec::new();
        for (r, oy) in (y0..y1).enumerate() {
            let iy = (oy * sh + i * g.dilation[0]) as isize - g.pad[0] as isize;
            if iy < 0 || iy >= g.h as isize {
                for j in 0..g.kw {
                    dst[j * n + r * g.out_w..][..g.out_w].fill(0.0);
                }
                continue;
            }
            let src = &plane[iy as usize * g.w..][..g.w];
            if sw == 2 {
                split_even_odd(src, &mut halves);
            }
            for j in 0..g.kw {
                let (ox_lo, ox_hi, first) = tap_columns(j);
                let row = &mut dst[j * n + r * g.out_w..][..g.out_w];
                row[..ox_lo].fill(0.0);
                row[ox_hi..].fill(0.0);
                let len = ox_hi - ox_lo;
                match sw {
                    1 => row[ox_lo..ox_hi].copy_from_slice(&src[first..first + len]),
                    2 => {
                        // Input column `first + 2 k` is entry `first / 2 + k` of its parity.
                        let base = if first % 2 == 0 { 0 } else { g.w.div_ceil(2) };
                        let from = base + first / 2;
                        row[ox_lo..ox_hi].copy_from_slice(&halves[from..from + len]);
                    }
                    _ => {
                        for (d, s) in row[ox_lo..ox_hi]
                            .iter_mut()
                            .zip(src[first..].iter().step_by(sw))
                        {
                            *d = *s;
                        }
                    }
                }
            }
        }
    };
    let rows = g.kw * n;
    if parallel {
        col.par_chunks_mut(rows).enumerate().for_each(fill_rows);
    } else {
        col.chunks_mut(rows).enumerate().for_each(fill_rows);
    }
}

/// Output columns `ox_lo..ox_hi` of tap column `j` read (im2col) or write (col2im) input
/// columns inside the image, from input column `first` on (`ox_lo == ox_hi`: none).
pub(super) fn tap_columns(g: &ConvGeometry, j: usize) -> (usize, usize, usize) {
    let sw = g.stride[1];
    let dx = (j * g.dilation[1]) as isize - g.pad[1] as isize;
    let ox_lo = if dx >= 0 {
        0
    } else {
        (-dx as usize).div_ceil(sw)
    };
    let ox_hi = if g.w as isize - dx <= 0 {
        0
    } else {
        (g.w as isize - dx) as usize
    }
    .div_ceil(sw)
    .min(g.out_w);
    let ox_lo = ox_lo.min(ox_hi);
    let first = (ox_lo as isize * sw as isize + dx).max(0) as usize;
    (ox_lo, ox_hi, first)
}

/// `halves` = the even elements of `src`, then the odd ones (`src.len()` values in all).
/// Pairs, not a strided iterator: the compiler turns this into vector shuffles.
pub(super) fn split_even_odd(src: &[f32], halves: &mut Vec<f32>) {
    let even = src.len().div_ceil(2);
    halves.resize(src.len(), 0.0);
    let (e, o) = halves.split_at_mut(even);
    for ((e, o), pair) in e.iter_mut().zip(o.iter_mut()).zip(src.chunks_exact(2)) {
        *e = pair[0];
        *o = pair[1];
    }
    if src.len() % 2 == 1 {
        e[even - 1] = src[src.len() - 1];
    }
}

/// What follows the convolution, for one image: `act((y + bias) * scale + shift + residual)`,
/// in the float order of the composed ops (adding 0 and multiplying by 1 where a part is
/// absent are exact). Applied to each piece of output right after it is computed, while it is
/// still in cache, instead of in extra passes over the whole tensor.
pub(super) struct Epilogue<'a> {
    pub affine: &'a ChannelAffine,
    /// This image's residual, `[C_out, H_out, W_out]`.
    pub residual: Option<&'a [f32]>,
    /// `H_out * W_out`.
    pub plane: usize,
    pub relu: bool,
}

impl Epilogue<'_> {
    /// `values`: channel `c`'s output at plane offsets `offset .. offset + values.len()`.
    pub(super) fn apply(&self, c: usize, offset: usize, values: &mut [f32]) {
        let (bias, scale, shift) = (
            self.affine.bias[c],
            self.affine.scale[c],
            self.affine.shift[c],
        );
        let residual = self
            .residual
            .map(|r| &r[c * self.plane + offset..][..values.len()]);
        affine_act(values, bias, scale, shift, residual, self.relu);
    }
}

/// `values = act((values + bias) * scale + shift + residual)`. Compiled also for AVX-512 and
/// AVX2 and picked at run time (`multiversion`; the plain x86-64 build has only SSE2); no
/// fused multiply-adds are formed, so every version computes the same floats.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl", "x86_64+avx2+fma"))]
fn affine_act(
    values: &mut [f32],
    bias: f32,
    scale: f32,
    shift: f32,
    residual: Option<&[f32]>,
    relu: bool,
) {
    let act = |v: f32| if relu { v.max(0.0) } else { v };
    match residual {
        Some(r) => {
            for (o, r) in values.iter_mut().zip(r) {
                *o = act((*o + bias) * scale + shift + r);
            }
        }
        None => {
            for o in values.iter_mut() {
                *o = act((*o + bias) * scale + shift);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use burn::module::Param;
    use burn::nn::conv::Conv2dConfig;

    use super::*;
    use crate::frozen_bn::FrozenBatchNormConfig;

    /// Deterministic values in [-1, 1) (a fixed LCG: the tests need no RNG state).
    fn values(n: usize, seed: u64) -> Vec<f32> {
        let mut s = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (0..n)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
            })
            .collect()
    }

    fn tensor<const D: usize>(dims: [usize; D], seed: u64, device: &Device) -> Tensor<D> {
        let n = dims.iter().product();
        Tensor::from_data(TensorData::new(values(n, seed), dims), device)
    }

    /// One convolution case: channels, kernel, stride, dilation, padding, input size.
    #[derive(Debug, Clone, Copy)]
    struct Case {
        c_in: usize,
        c_out: usize,
        k: usize,
        stride: usize,
        dilation: usize,
        pad: usize,
        batch: usize,
        h: usize,
        w: usize,
        bias: bool,
    }

    /// A `k x k` convolution, `c_in` -> `c_out`, of one `h x w` image, undilated, no bias.
    fn case(
        c_in: usize,
        c_out: usize,
        k: usize,
        stride: usize,
        pad: usize,
        h: usize,
        w: usize,
    ) -> Case {
        Case {
            c_in,
            c_out,
            k,
            stride,
            dilation: 1,
            pad,
            batch: 1,
            h,
            w,
            bias: false,
        }
    }

    fn layers(case: Case, device: &Device) -> (Conv2d, FrozenBatchNorm) {
        let p = case.pad;
        let mut conv = Conv2dConfig::new([case.c_in, case.c_out], [case.k, case.k])
            .with_stride([case.stride, case.stride])
            .with_dilation([case.dilation, case.dilation])
            .with_padding(PaddingConfig2d::Explicit(p, p, p, p))
            .with_bias(case.bias)
            .init(device);
        conv.weight = Param::from_tensor(tensor(conv.weight.dims(), 1, device) * 0.3);
        if case.bias {
            conv.bias = Some(Param::from_tensor(tensor([case.c_out], 2, device)));
        }
        let mut bn = FrozenBatchNormConfig::new(case.c_out).init(device);
        let c = case.c_out;
        bn.weight = Param::from_tensor(tensor([c], 3, device) + 1.5);
        bn.bias = Param::from_tensor(tensor([c], 4, device));
        bn.running_mean = Param::from_tensor(tensor([c], 5, device));
        bn.running_var = Param::from_tensor(tensor([c], 6, device) + 1.2);
        (conv, bn)
    }

    fn max_abs_diff(a: Tensor<4>, b: Tensor<4>) -> (f32, f32) {
        let a = a.into_data().try_to_vec::<f32>().unwrap();
        let b = b.into_data().try_to_vec::<f32>().unwrap();
        assert_eq!(a.len(), b.len());
        let scale = b.iter().fold(0f32, |m, v| m.max(v.abs()));
        let diff = a
            .iter()
            .zip(&b)
            .fold(0f32, |m, (x, y)| m.max((x - y).abs()));
        (diff, scale)
    }

    /// Every shape class the backbones use (stem 7x7/2 on 3 channels, 3x3/1, 3x3/2, 1x1/1,
    /// 1x1/2 downsample, dilated 3x3 of a DC5 stage), odd sizes, several parallel bands, batch 2,
    /// with and without bias, batch norm, residual and ReLU.
    #[test]
    fn flex_path_matches_the_composed_ops() {
        let device = Device::flex();
        let base = case(8, 12, 3, 1, 1, 13, 7);
        let cases = [
            Case {
                c_in: 3,
                c_out: 16,
                k: 7,
                stride: 2,
                pad: 3,
                h: 37,
                w: 50,
                ..base
            },
            base,
            Case {
                stride: 2,
                h: 16,
                w: 9,
                ..base
            },
            Case {
                k: 1,
                pad: 0,
                ..base
            },
            Case {
                k: 1,
                pad: 0,
                stride: 2,
                ..base
            },
            Case {
                dilation: 2,
                pad: 2,
                ..base
            },
            Case {
                h: 130,
                w: 41,
                batch: 2,
                ..base
            },
            Case {
                k: 1,
                pad: 0,
                h: 2,
                w: 3,
                bias: true,
                ..base
            },
            Case {
                pad: 0,
                h: 3,
                w: 3,
                bias: true,
                ..base
            },
            Case {
                k: 5,
                stride: 3,
                pad: 1,
                h: 11,
                w: 12,
                ..base
            },
            // Winograd: odd and even output sizes, wider padding, one input channel, many
            // bands in parallel.
            Case {
                pad: 2,
                h: 6,
                w: 5,
                ..base
            },
            Case {
                pad: 0,
                h: 10,
                w: 11,
                c_in: 1,
                ..base
            },
            Case {
                h: 80,
                w: 64,
                c_in: 5,
                c_out: 3,
                ..base
            },
        ];
        for case in cases {
            let (conv, bn) = layers(case, &device);
            let x = tensor([case.batch, case.c_in, case.h, case.w], 7, &device);
            let probe = conv.forward(x.clone());
            let out_dims = probe.dims();
            let residual = tensor(out_dims, 8, &device);
            assert!(
                flex_geometry(&conv, Some(&bn), &x, Some(&residual)).is_some(),
                "{case:?} must take the flex path"
            );
            for (with_bn, with_residual, apply_relu) in [
                (true, true, true),
                (true, false, true),
                (false, false, false),
                (true, false, false),
            ] {
                let bn = with_bn.then_some(&bn);
                let r = with_residual.then(|| residual.clone());
                let fast = conv_bn(&conv, bn, x.clone(), r.clone(), apply_relu);
                let slow = composed(&conv, bn, x.clone(), r, apply_relu);
                assert_eq!(fast.dims(), slow.dims(), "{case:?}");
                let (diff, scale) = max_abs_diff(fast, slow);
                assert!(
                    diff <= 1e-5 * scale.max(1.0),
                    "{case:?} bn {with_bn} residual {with_residual} relu {apply_relu}: \
                     max |fast - composed| {diff} (values up to {scale})"
                );
            }
        }
    }

    #[test]
    fn strided_input_views_are_read_correctly() {
        let device = Device::flex();
        let case = case(4, 5, 3, 1, 1, 9, 6);
        let (conv, bn) = layers(case, &device);
        // [1, C, W, H] with the last two axes swapped: not contiguous.
        let x = tensor([1, case.c_in, case.w, case.h], 9, &device).swap_dims(2, 3);
        let fast = conv_bn(&conv, Some(&bn), x.clone(), None, true);
        let slow = composed(&conv, Some(&bn), x, None, true);
        let (diff, scale) = max_abs_diff(fast, slow);
        assert!(diff <= 1e-5 * scale.max(1.0), "max diff {diff}");
    }

    #[test]
    fn flex_path_is_deterministic() {
        let device = Device::flex();
        let case = case(16, 24, 3, 1, 1, 120, 50);
        let (conv, bn) = layers(case, &device);
        let x = tensor([1, case.c_in, case.h, case.w], 10, &device);
        let run = || {
            conv_bn(&conv, Some(&bn), x.clone(), None, true)
                .into_data()
                .try_to_vec::<f32>()
                .unwrap()
        };
        let first = run();
        for _ in 0..3 {
            assert_eq!(run(), first);
        }
    }

    #[test]
    fn other_devices_and_configurations_take_the_composed_ops() {
        let case = case(4, 4, 3, 1, 1, 5, 5);
        let autodiff = Device::flex().autodiff();
        let (conv, bn) = layers(case, &autodiff);
        let x = tensor([1, 4, 5, 5], 11, &autodiff);
        assert!(flex_geometry(&conv, Some(&bn), &x, None).is_none());
        #[allow(deprecated)] // burn-ndarray is deprecated upstream; kept as a cross-check
        let ndarray = Device::ndarray();
        let (conv, bn) = layers(case, &ndarray);
        let x = tensor([1, 4, 5, 5], 11, &ndarray);
        assert!(flex_geometry(&conv, Some(&bn), &x, None).is_none());

        let flex = Device::flex();
        let (mut conv, bn) = layers(case, &flex);
        let x = tensor([1, 4, 5, 5], 11, &flex);
        let wrong_residual = tensor([1, 4, 4, 5], 12, &flex);
        assert!(flex_geometry(&conv, Some(&bn), &x, Some(&wrong_residual)).is_none());
        conv.padding = PaddingConfig2d::Same;
        assert!(flex_geometry(&conv, Some(&bn), &x, None).is_none());
    }

    /// Autodiff (training) goes through Burn's ops, so gradients reach the input and the
    /// convolution's weight as before.
    #[test]
    fn gradients_flow_under_autodiff() {
        let device = Device::flex().autodiff();
        let case = case(3, 4, 3, 2, 1, 8, 8);
        let (conv, bn) = layers(case, &device);
        let x = tensor([1, 3, 8, 8], 13, &device).require_grad();
        let grads = conv_bn(&conv, Some(&bn), x.clone(), None, true)
            .sum()
            .backward();
        assert!(x.grad(&grads).is_some());
        assert!(conv.weight.val().grad(&grads).is_some());
    }
}
