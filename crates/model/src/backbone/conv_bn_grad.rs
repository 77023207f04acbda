//! Convolution + frozen batch norm (+ residual) (+ ReLU) under autodiff on flex: the ResNet
//! unit of [`super::conv_bn`] as one Burn custom autodiff operation, for training.
//!
//! Why: Burn's autodiff runs the unit as four recorded ops (convolution, batch norm's
//! multiply and add, residual add, ReLU) on burn-flex 0.22's generic kernels, and backpropagates
//! the convolution with a transposed convolution (input gradient) and a convolution whose
//! "input channels" are the batch (weight gradient), both through burn-flex's generic 3D path
//! (`perf` on the training step: crates/model/README.md, "Training speed"). Here the forward is
//! the inference kernel ([`super::conv_bn::convolve`]: Winograd or im2col + GEMM with the
//! epilogue fused) and the backward is written out:
//!
//! * `y = act(conv(x, w) * scale + shift + residual)`, with `act` ReLU or the identity;
//! * `g_pre = g_y * [y > 0]` (ReLU's gradient, from the saved output), which is also the
//!   residual's gradient;
//! * `g_conv = g_pre * scale` per output channel (the frozen batch norm has no gradient of
//!   its own);
//! * input gradient `g_x`: for stride 1 it is itself a stride-1 convolution of `g_conv` with
//!   the flipped, transposed kernel (`w'[ci, co, i, j] = w[co, ci, kh-1-i, kw-1-j]`, padding
//!   `dilation * (k - 1) - pad`), so it runs on the same forward kernel (Winograd for 3x3,
//!   dilation 1; im2col + GEMM for the dilated DC5 stage; one GEMM for 1x1). For strided
//!   convolutions: `col = W^T g_conv` (one GEMM per band of output rows) scattered back
//!   (col2im), each input channel by one task;
//! * weight gradient `g_w = sum over images and pixels of g_conv col(x)^T`: one GEMM per band
//!   of output rows (im2col of the band; the input itself for 1x1 stride-1), accumulated in
//!   [`WEIGHT_GRAD_CHUNKS`] fixed partial sums added in order, so the result does not depend
//!   on the number of threads or on scheduling.
//!
//! A convolution bias (FairMOT's neck and heads have one; a ResNet's never does) enters
//! before the batch norm's scale, so its gradient is `g_conv` summed over images and pixels.
//! A biased convolution with a residual, and anything else the kernel does not take, falls
//! back to the composition of Burn ops ([`super::conv_bn::composed`]), which stays the
//! reference: the tests compare values and gradients of both on every shape class.

use std::sync::Arc;

use burn::nn::conv::Conv2d;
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

use super::conv_bn::{ChannelAffine, ConvGeometry, conv_geometry, convolve, im2col, tap_columns};
use crate::flex_kernels::{f32_slice, is_flex_training, made_contiguous, with_scratch};
use crate::frozen_bn::FrozenBatchNorm;

/// The autodiff backend of `Device::flex().autodiff()`.
type FlexAutodiff = Autodiff<Flex, NoCheckpointing>;

/// Output pixels per band in the backward GEMMs (as the forward's im2col bands).
const BAND_COLUMNS: usize = 1024;

/// Partial sums of a weight gradient: bands are split into this many contiguous groups, each
/// summed on its own and the groups added in order. Fixed (not the thread count), so every
/// run on every machine sums in the same order.
const WEIGHT_GRAD_CHUNKS: usize = 4;

/// The geometry when the training kernel can run the call: flex with autodiff (without
/// gradient checkpointing), training kernels on, no convolution bias together with a
/// residual, and the shapes [`conv_geometry`] accepts.
pub(super) fn flex_autodiff_geometry(
    conv: &Conv2d,
    bn: Option<&FrozenBatchNorm>,
    x: &Tensor<4>,
    residual: Option<&Tensor<4>>,
) -> Option<ConvGeometry> {
    if !is_flex_training(&x.device()) || (conv.bias.is_some() && residual.is_some()) {
        return None;
    }
    conv_geometry(conv, bn, x, residual)
}

/// `act(bn(conv(x)) + residual)` as one autodiff operation, or `None` when a tensor is not
/// a flex autodiff tensor of the expected kind (the caller then composes Burn's ops).
pub(super) fn conv_bn(
    g: &ConvGeometry,
    conv: &Conv2d,
    bn: Option<&FrozenBatchNorm>,
    x: &Tensor<4>,
    residual: Option<&Tensor<4>>,
    relu: bool,
) -> Option<Tensor<4>> {
    let x = x.clone().try_into_primitive::<FlexAutodiff>().ok()?;
    let w = conv
        .weight
        .val()
        .try_into_primitive::<FlexAutodiff>()
        .ok()?;
    let residual = match residual {
        Some(r) => Some(r.clone().try_into_primitive::<FlexAutodiff>().ok()?),
        None => None,
    };
    let bias = match &conv.bias {
        Some(b) => Some(b.val().try_into_primitive::<FlexAutodiff>().ok()?),
        None => None,
    };
    let affine = ChannelAffine::new(conv, bn, g.c_out);
    let x_inner = made_contiguous(x.primitive());
    let w_inner = made_contiguous(w.primitive());
    let r_inner = residual.as_ref().map(|r| made_contiguous(r.primitive()));
    let mut out = vec![0.0f32; g.batch * g.c_out * g.out_h * g.out_w];
    convolve(
        g,
        f32_slice(&x_inner),
        f32_slice(&w_inner),
        &mut out,
        &affine,
        r_inner.as_ref().map(f32_slice),
        relu,
    );
    let y = FlexTensor::from_data(TensorData::new(out, [g.batch, g.c_out, g.out_h, g.out_w]));
    let state = ConvBnState {
        g: *g,
        x: x_inner,
        w: w_inner,
        y: relu.then(|| y.clone()),
        scale: Arc::new(affine.scale),
    };
    let output = match (residual, bias) {
        (Some(_), Some(_)) => unreachable!("flex_autodiff_geometry refuses a bias with a residual"),
        (None, Some(b)) => match ConvBnBiasBackward
            .prepare::<NoCheckpointing>([x.node(), w.node(), b.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => prep.finish(state, y),
            OpsKind::UnTracked(prep) => prep.finish(y),
        },
        (Some(r), None) => match ConvBnResidualBackward
            .prepare::<NoCheckpointing>([x.node(), w.node(), r.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => prep.finish(state, y),
            OpsKind::UnTracked(prep) => prep.finish(y),
        },
        (None, None) => match ConvBnBackward
            .prepare::<NoCheckpointing>([x.node(), w.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => prep.finish(state, y),
            OpsKind::UnTracked(prep) => prep.finish(y),
        },
    };
    Some(Tensor::from_primitive::<FlexAutodiff>(output))
}

/// What the backward pass needs: the input, the weight, the output (for ReLU's mask) and the
/// batch norm's per-channel scale.
#[derive(Debug, Clone)]
struct ConvBnState {
    g: ConvGeometry,
    /// `[B, C_in, H, W]`, contiguous.
    x: FlexTensor,
    /// `[C_out, C_in, kh, kw]`, contiguous.
    w: FlexTensor,
    /// `[B, C_out, H_out, W_out]` after the ReLU; `None` without ReLU.
    y: Option<FlexTensor>,
    scale: Arc<Vec<f32>>,
}

/// Parents: input, weight.
#[derive(Debug)]
struct ConvBnBackward;

/// Parents: input, weight, residual.
#[derive(Debug)]
struct ConvBnResidualBackward;

/// Parents: input, weight, the convolution's bias.
#[derive(Debug)]
struct ConvBnBiasBackward;

impl Backward<Flex, 2> for ConvBnBackward {
    type State = ConvBnState;

    fn backward(self, ops: Ops<ConvBnState, 2>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node_x, node_w] = ops.parents;
        let grad = grads.consume::<Flex>(&ops.node);
        let g_pre = relu_grad(&ops.state, grad);
        let g_conv = scale_by_channel(&ops.state, g_pre);
        register_conv_grads(
            &ops.state,
            &g_conv,
            node_x.map(|n| n.id),
            node_w.map(|n| n.id),
            grads,
        );
    }
}

impl Backward<Flex, 3> for ConvBnResidualBackward {
    type State = ConvBnState;

    fn backward(self, ops: Ops<ConvBnState, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node_x, node_w, node_r] = ops.parents;
        let grad = grads.consume::<Flex>(&ops.node);
        let g_pre = relu_grad(&ops.state, grad);
        let g_conv = scale_by_channel(&ops.state, g_pre.clone());
        if let Some(node) = node_r {
            let shape = out_shape(&ops.state.g);
            grads.register::<Flex>(node.id, to_tensor(g_pre, shape));
        }
        register_conv_grads(
            &ops.state,
            &g_conv,
            node_x.map(|n| n.id),
            node_w.map(|n| n.id),
            grads,
        );
    }
}

impl Backward<Flex, 3> for ConvBnBiasBackward {
    type State = ConvBnState;

    fn backward(self, ops: Ops<ConvBnState, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node_x, node_w, node_b] = ops.parents;
        let grad = grads.consume::<Flex>(&ops.node);
        let g_pre = relu_grad(&ops.state, grad);
        let g_conv = scale_by_channel(&ops.state, g_pre);
        if let Some(node) = node_b {
            let gb = channel_sums(&ops.state.g, &g_conv);
            grads.register::<Flex>(node.id, to_tensor(gb, [ops.state.g.c_out]));
        }
        register_conv_grads(
            &ops.state,
            &g_conv,
            node_x.map(|n| n.id),
            node_w.map(|n| n.id),
            grads,
        );
    }
}

/// `sum_b sum_p g[b, c, p]` for every channel `c` (`g`: `[B, C_out, H_out, W_out]`), each
/// channel summed in one fixed order, so the result does not depend on the threads.
fn channel_sums(g: &ConvGeometry, values: &[f32]) -> Vec<f32> {
    let plane = g.out_h * g.out_w;
    (0..g.c_out)
        .into_par_iter()
        .map(|c| {
            (0..g.batch)
                .map(|b| {
                    values[(b * g.c_out + c) * plane..][..plane]
                        .iter()
                        .sum::<f32>()
                })
                .sum()
        })
        .collect()
}

fn out_shape(g: &ConvGeometry) -> [usize; 4] {
    [g.batch, g.c_out, g.out_h, g.out_w]
}

/// Computes and registers the input's and the weight's gradients (those that are wanted).
fn register_conv_grads(
    s: &ConvBnState,
    g_conv: &[f32],
    x_id: Option<burn_autodiff::NodeId>,
    w_id: Option<burn_autodiff::NodeId>,
    grads: &mut Gradients,
) {
    let g = &s.g;
    if let Some(id) = x_id {
        let gx = input_grad(g, f32_slice(&s.w), g_conv);
        grads.register::<Flex>(id, to_tensor(gx, [g.batch, g.c_in, g.h, g.w]));
    }
    if let Some(id) = w_id {
        let gw = weight_grad(g, f32_slice(&s.x), g_conv);
        grads.register::<Flex>(id, to_tensor(gw, [g.c_out, g.c_in, g.kh, g.kw]));
    }
}

/// `g_y * [y > 0]` with ReLU, `g_y` without: the gradient before the activation.
fn relu_grad(s: &ConvBnState, grad: FlexTensor) -> Vec<f32> {
    // The incoming gradient is usually this op's alone: its buffer is then reused, not copied.
    let mut g_pre = match grad.into_data().try_into_vec::<f32>() {
        Ok(values) => values,
        Err(e) => panic!("conv_bn_grad: the output gradient is not f32: {e:?}"),
    };
    if let Some(y) = &s.y {
        g_pre
            .par_chunks_mut(BAND_COLUMNS * 16)
            .zip(f32_slice(y).par_chunks(BAND_COLUMNS * 16))
            .for_each(|(g, y)| relu_mask(g, y));
    }
    g_pre
}

/// `g = 0` where `y <= 0` (vectorised: a select, no branch).
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl", "x86_64+avx2+fma"))]
fn relu_mask(g: &mut [f32], y: &[f32]) {
    for (g, y) in g.iter_mut().zip(y) {
        *g = if *y > 0.0 { *g } else { 0.0 };
    }
}

/// `g_pre * scale[c]` for every output channel `c`: the gradient of the convolution's output.
fn scale_by_channel(s: &ConvBnState, mut g: Vec<f32>) -> Vec<f32> {
    let plane = s.g.out_h * s.g.out_w;
    let c_out = s.g.c_out;
    g.par_chunks_mut(plane.max(1))
        .enumerate()
        .for_each(|(i, p)| scale_in_place(p, s.scale[i % c_out]));
    g
}

#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl", "x86_64+avx2+fma"))]
fn scale_in_place(values: &mut [f32], scale: f32) {
    for v in values.iter_mut() {
        *v *= scale;
    }
}

/// The input gradient `[B, C_in, H, W]` of the convolution for the output gradient `g_conv`
/// (`[B, C_out, H_out, W_out]`) and weights `w` (`[C_out, C_in, kh, kw]`).
pub(super) fn input_grad(g: &ConvGeometry, w: &[f32], g_conv: &[f32]) -> Vec<f32> {
    let mut gx = vec![0.0f32; g.batch * g.c_in * g.h * g.w];
    if let Some(t) = transposed_stride1(g) {
        // The gradient of a stride-1 convolution is a stride-1 convolution of the output
        // gradient with the flipped, transposed kernel: the forward kernel computes it.
        let wt = flip_transpose(g, w);
        let identity = ChannelAffine {
            bias: vec![0.0; g.c_in],
            scale: vec![1.0; g.c_in],
            shift: vec![0.0; g.c_in],
        };
        convolve(&t, g_conv, &wt, &mut gx, &identity, None, false);
        return gx;
    }
    col2im_input_grad(g, w, g_conv, &mut gx);
    gx
}

/// The stride-1 convolution that computes a stride-1 convolution's input gradient, or `None`
/// for strided convolutions (or a padding wider than the dilated kernel, never in a ResNet).
fn transposed_stride1(g: &ConvGeometry) -> Option<ConvGeometry> {
    if g.stride != [1, 1] {
        return None;
    }
    let span_h = g.dilation[0] * (g.kh - 1);
    let span_w = g.dilation[1] * (g.kw - 1);
    if g.pad[0] > span_h || g.pad[1] > span_w {
        return None;
    }
    Some(ConvGeometry {
        batch: g.batch,
        c_in: g.c_out,
        h: g.out_h,
        w: g.out_w,
        c_out: g.c_in,
        kh: g.kh,
        kw: g.kw,
        stride: [1, 1],
        dilation: g.dilation,
        pad: [span_h - g.pad[0], span_w - g.pad[1]],
        out_h: g.h,
        out_w: g.w,
    })
}

/// `w'[ci, co, i, j] = w[co, ci, kh - 1 - i, kw - 1 - j]`.
fn flip_transpose(g: &ConvGeometry, w: &[f32]) -> Vec<f32> {
    let (kh, kw) = (g.kh, g.kw);
    let mut wt = vec![0.0f32; w.len()];
    for co in 0..g.c_out {
        for ci in 0..g.c_in {
            let src = &w[(co * g.c_in + ci) * kh * kw..][..kh * kw];
            let dst = &mut wt[(ci * g.c_out + co) * kh * kw..][..kh * kw];
            for i in 0..kh {
                for j in 0..kw {
                    dst[i * kw + j] = src[(kh - 1 - i) * kw + (kw - 1 - j)];
                }
            }
        }
    }
    wt
}

/// Input gradient of a strided convolution: per image and band of output rows,
/// `col = W^T g_conv[band]` (`[C_in kh kw, pixels]`, one GEMM on all threads), then each
/// input channel's rows of `col` added back at the pixels they were read from (col2im), one
/// task per channel, so no two tasks write the same element.
fn col2im_input_grad(g: &ConvGeometry, w: &[f32], g_conv: &[f32], gx: &mut [f32]) {
    let k = g.patch_len();
    let pixels = g.out_h * g.out_w;
    let plane = g.h * g.w;
    let threads = rayon::current_num_threads();
    let parallelism = if threads > 1 {
        Parallelism::Rayon(threads)
    } else {
        Parallelism::None
    };
    let rows_per_band = (BAND_COLUMNS / g.out_w).clamp(1, g.out_h);
    with_scratch(|col, _| {
        for b in 0..g.batch {
            let gb = &g_conv[b * g.c_out * pixels..][..g.c_out * pixels];
            let gxb = &mut gx[b * g.c_in * plane..][..g.c_in * plane];
            for y0 in (0..g.out_h).step_by(rows_per_band) {
                let y1 = (y0 + rows_per_band).min(g.out_h);
                let n = (y1 - y0) * g.out_w;
                col.resize(k * n, 0.0);
                // SAFETY: `col` is `k x n` dense; `W^T` is read from `w` (`c_out x k`,
                // row-major) with column stride `k`; the band of `gb` holds `c_out` rows of
                // stride `pixels` with `n` values from column `y0 * out_w`.
                unsafe {
                    gemm::gemm(
                        k,
                        n,
                        g.c_out,
                        col.as_mut_ptr(),
                        1,
                        n as isize,
                        false,
                        w.as_ptr(),
                        k as isize,
                        1,
                        gb[y0 * g.out_w..].as_ptr(),
                        1,
                        pixels as isize,
                        0.0,
                        1.0,
                        false,
                        false,
                        false,
                        parallelism,
                    )
                };
                let col = &col[..k * n];
                gxb.par_chunks_mut(plane).enumerate().for_each(|(ci, dst)| {
                    let rows = &col[ci * g.kh * g.kw * n..][..g.kh * g.kw * n];
                    col2im_channel(g, rows, y0, y1, dst);
                });
            }
        }
    });
}

/// Adds the `kh * kw` rows of one input channel's `col` (output rows `y0..y1`) to that
/// channel's input-gradient plane `dst` (`[H, W]`).
fn col2im_channel(g: &ConvGeometry, rows: &[f32], y0: usize, y1: usize, dst: &mut [f32]) {
    let n = (y1 - y0) * g.out_w;
    let [sh, sw] = g.stride;
    for i in 0..g.kh {
        for j in 0..g.kw {
            let row = &rows[(i * g.kw + j) * n..][..n];
            let (ox_lo, ox_hi, first) = tap_columns(g, j);
            if ox_lo >= ox_hi {
                continue;
            }
            for (r, oy) in (y0..y1).enumerate() {
                let iy = (oy * sh + i * g.dilation[0]) as isize - g.pad[0] as isize;
                if iy < 0 || iy >= g.h as isize {
                    continue;
                }
                let dst_row = &mut dst[iy as usize * g.w + first..];
                let src = &row[r * g.out_w + ox_lo..r * g.out_w + ox_hi];
                for (k, v) in src.iter().enumerate() {
                    dst_row[k * sw] += v;
                }
            }
        }
    }
}

/// The weight gradient `[C_out, C_in, kh, kw]`: `sum_b sum_p g_conv[b, :, p] col_b[:, p]^T`.
pub(super) fn weight_grad(g: &ConvGeometry, x: &[f32], g_conv: &[f32]) -> Vec<f32> {
    if g.stride == [1, 1] && !g.is_pointwise() {
        return shifted_weight_grad(g, x, g_conv);
    }
    im2col_weight_grad(g, x, g_conv)
}

/// The weight gradient of a stride-1 convolution without im2col: with the input zero-padded
/// to `Hp x Wp` (`Hp = H_out + d (kh - 1)`, `Wp = W_out + d (kw - 1)`) and the output
/// gradient's rows padded with zeros to width `Wp`, tap `(i, j)`'s input window is the padded
/// input shifted by `d (i Wp + j)` in the flattened plane, so
/// `g_w[:, :, i, j] = sum_b gp_b (C_out x L) xp_b[shifted] (C_in x L)^T` with
/// `L = H_out Wp`: one GEMM per tap and image reading both straight from the padded copies.
/// Taps run in parallel (each writes its own weight column); each sums the images in order.
fn shifted_weight_grad(g: &ConvGeometry, x: &[f32], g_conv: &[f32]) -> Vec<f32> {
    let (dh, dw) = (g.dilation[0], g.dilation[1]);
    let hp = g.out_h + dh * (g.kh - 1);
    let wp = g.out_w + dw * (g.kw - 1);
    let plane_p = hp * wp;
    let len = g.out_h * wp;
    let pixels = g.out_h * g.out_w;
    let taps = g.kh * g.kw;
    // Padded copies of every image's input and output gradient.
    let mut xp = vec![0.0f32; g.batch * g.c_in * plane_p];
    xp.par_chunks_mut(plane_p)
        .enumerate()
        .for_each(|(bc, dst)| {
            let src = &x[bc * g.h * g.w..][..g.h * g.w];
            for y in 0..g.h {
                let yp = y + g.pad[0];
                if yp >= hp {
                    break;
                }
                let cols = g.w.min(wp.saturating_sub(g.pad[1]));
                dst[yp * wp + g.pad[1]..][..cols].copy_from_slice(&src[y * g.w..][..cols]);
            }
        });
    let mut gp = vec![0.0f32; g.batch * g.c_out * len];
    gp.par_chunks_mut(len.max(1))
        .enumerate()
        .for_each(|(bc, dst)| {
            let src = &g_conv[bc * pixels..][..pixels];
            for y in 0..g.out_h {
                dst[y * wp..][..g.out_w].copy_from_slice(&src[y * g.out_w..][..g.out_w]);
            }
        });
    // Each tap's `[C_out, C_in]` block is computed contiguous (a GEMM writes a unit-stride
    // output much faster than one strided by the tap count), then interleaved into `gw`.
    let block = g.c_out * g.c_in;
    let mut per_tap = vec![0.0f32; taps * block];
    let threads = rayon::current_num_threads();
    let tap = |(t, dst): (usize, &mut [f32]), parallelism: Parallelism| {
        let (i, j) = (t / g.kw, t % g.kw);
        let offset = i * dh * wp + j * dw;
        for b in 0..g.batch {
            let lhs = &gp[b * g.c_out * len..][..g.c_out * len];
            let rhs = &xp[b * g.c_in * plane_p + offset..];
            // SAFETY: `dst` is this tap's dense `C_out x C_in` block; `lhs` is `C_out x L`
            // dense; `rhs` holds, for each input channel `ci`, `L` values from
            // `ci * Hp * Wp` (the window ends inside the padded plane: `offset + L <= Hp *
            // Wp`). Image 0 overwrites, later ones add.
            unsafe {
                gemm::gemm(
                    g.c_out,
                    g.c_in,
                    len,
                    dst.as_mut_ptr(),
                    1,
                    g.c_in as isize,
                    b > 0,
                    lhs.as_ptr(),
                    1,
                    len as isize,
                    rhs.as_ptr(),
                    plane_p as isize,
                    1,
                    if b > 0 { 1.0 } else { 0.0 },
                    1.0,
                    false,
                    false,
                    false,
                    parallelism,
                )
            };
        }
    };
    if threads > 1 && taps >= threads {
        per_tap
            .par_chunks_mut(block)
            .enumerate()
            .for_each(|item| tap(item, Parallelism::None));
    } else {
        let parallelism = if threads > 1 {
            Parallelism::Rayon(threads)
        } else {
            Parallelism::None
        };
        per_tap
            .chunks_mut(block)
            .enumerate()
            .for_each(|item| tap(item, parallelism));
    }
    let mut gw = vec![0.0f32; block * taps];
    gw.par_chunks_mut(taps).enumerate().for_each(|(e, w)| {
        for (t, v) in w.iter_mut().enumerate() {
            *v = per_tap[t * block + e];
        }
    });
    gw
}

/// The weight gradient through im2col bands (strided and 1x1 convolutions).
fn im2col_weight_grad(g: &ConvGeometry, x: &[f32], g_conv: &[f32]) -> Vec<f32> {
    let k = g.patch_len();
    let pixels = g.out_h * g.out_w;
    let rows_per_band = (BAND_COLUMNS / g.out_w).clamp(1, g.out_h);
    let bands_per_image = g.out_h.div_ceil(rows_per_band);
    let units = g.batch * bands_per_image;
    let chunks = units.clamp(1, WEIGHT_GRAD_CHUNKS);
    let threads = rayon::current_num_threads();
    // Chunks run in parallel when there are at least as many as threads; otherwise one
    // after the other with each GEMM on all threads (neither splits a GEMM's inner
    // dimension, so the sums are the same either way).
    let parallel_chunks = threads > 1 && chunks >= threads;
    let inner = if threads > 1 && !parallel_chunks {
        Parallelism::Rayon(threads)
    } else {
        Parallelism::None
    };
    let chunk_sum = |chunk: usize| -> Vec<f32> {
        let (u0, u1) = (chunk * units / chunks, (chunk + 1) * units / chunks);
        let mut acc = vec![0.0f32; g.c_out * k];
        with_scratch(|col, _| {
            for (i, unit) in (u0..u1).enumerate() {
                let (b, band) = (unit / bands_per_image, unit % bands_per_image);
                let y0 = band * rows_per_band;
                let y1 = (y0 + rows_per_band).min(g.out_h);
                let n = (y1 - y0) * g.out_w;
                let xb = &x[b * g.c_in * g.h * g.w..][..g.c_in * g.h * g.w];
                // `col(x)` of the band, `[k, n]` with row stride `rhs_rs`.
                let (rhs, rhs_rs): (&[f32], usize) = if g.is_pointwise() {
                    (&xb[y0 * g.out_w..], pixels)
                } else {
                    col.resize(k * n, 0.0);
                    im2col(g, xb, y0, y1, &mut col[..k * n], false);
                    (&col[..k * n], n)
                };
                let lhs = &g_conv[b * g.c_out * pixels + y0 * g.out_w..];
                // SAFETY: `acc` is `c_out x k` dense; the band of `g_conv` holds `c_out` rows of
                // stride `pixels` with `n` values; `col(x)^T` is read from `rhs` (`k` rows of
                // stride `rhs_rs`, `n` values each) with row stride 1, column stride `rhs_rs`.
                // The first band overwrites `acc` (alpha 0, no read), later ones add to it.
                unsafe {
                    gemm::gemm(
                        g.c_out,
                        k,
                        n,
                        acc.as_mut_ptr(),
                        1,
                        k as isize,
                        i > 0,
                        lhs.as_ptr(),
                        1,
                        pixels as isize,
                        rhs.as_ptr(),
                        rhs_rs as isize,
                        1,
                        if i > 0 { 1.0 } else { 0.0 },
                        1.0,
                        false,
                        false,
                        false,
                        inner,
                    )
                };
            }
        });
        acc
    };
    let partial: Vec<Vec<f32>> = if parallel_chunks {
        (0..chunks).into_par_iter().map(chunk_sum).collect()
    } else {
        (0..chunks).map(chunk_sum).collect()
    };
    let mut partial = partial.into_iter();
    let mut gw = partial.next().unwrap_or_else(|| vec![0.0; g.c_out * k]);
    for p in partial {
        for (a, b) in gw.iter_mut().zip(&p) {
            *a += b;
        }
    }
    gw
}

fn to_tensor<const D: usize>(values: Vec<f32>, shape: [usize; D]) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(values, shape))
}

#[cfg(test)]
mod tests {
    use burn::module::Param;
    use burn::nn::PaddingConfig2d;
    use burn::nn::conv::Conv2dConfig;

    use super::super::conv_bn::composed;
    use super::*;
    use crate::backend::testing::{relative_diff, signed as tensor};
    use crate::frozen_bn::FrozenBatchNormConfig;

    /// One convolution: channels, square kernel, stride, dilation, padding, batch, input size.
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
    }

    const BASE: Case = Case {
        c_in: 13,
        c_out: 11,
        k: 3,
        stride: 1,
        dilation: 1,
        pad: 1,
        batch: 1,
        h: 9,
        w: 7,
    };

    /// Every shape class of the backbones (stem 7x7/2 on 3 channels, 3x3/1 as Winograd,
    /// 3x3/2, 1x1/1, 1x1/2 downsample, 3x3 dilation 2 of the DC5 stage), batch 1 and 5, odd
    /// sizes, channel counts that are no multiple of a SIMD width, and a layer wide enough
    /// for several bands (parallel weight-gradient chunks).
    fn cases() -> Vec<Case> {
        vec![
            Case {
                c_in: 3,
                c_out: 5,
                k: 7,
                stride: 2,
                pad: 3,
                h: 23,
                w: 19,
                ..BASE
            },
            BASE,
            Case {
                batch: 5,
                h: 8,
                w: 5,
                ..BASE
            },
            Case {
                stride: 2,
                h: 12,
                w: 9,
                ..BASE
            },
            Case {
                stride: 2,
                batch: 5,
                h: 7,
                w: 7,
                ..BASE
            },
            Case {
                k: 1,
                pad: 0,
                ..BASE
            },
            Case {
                k: 1,
                pad: 0,
                stride: 2,
                batch: 5,
                h: 11,
                w: 6,
                ..BASE
            },
            Case {
                dilation: 2,
                pad: 2,
                h: 10,
                w: 11,
                ..BASE
            },
            Case {
                dilation: 2,
                pad: 2,
                batch: 5,
                h: 5,
                w: 6,
                ..BASE
            },
            Case {
                c_in: 6,
                c_out: 7,
                h: 70,
                w: 37,
                batch: 2,
                ..BASE
            },
            Case {
                c_in: 6,
                c_out: 7,
                h: 61,
                w: 40,
                stride: 2,
                ..BASE
            },
        ]
    }

    fn layers(case: Case, device: &Device) -> (Conv2d, FrozenBatchNorm) {
        let p = case.pad;
        let mut conv = Conv2dConfig::new([case.c_in, case.c_out], [case.k, case.k])
            .with_stride([case.stride, case.stride])
            .with_dilation([case.dilation, case.dilation])
            .with_padding(PaddingConfig2d::Explicit(p, p, p, p))
            .with_bias(false)
            .init(device);
        conv.weight = Param::from_tensor(tensor(conv.weight.dims(), 1, device) * 0.3);
        let mut bn = FrozenBatchNormConfig::new(case.c_out).init(device);
        let c = case.c_out;
        let frozen = |t: Tensor<1>| Param::from_tensor(t).set_require_grad(false);
        bn.weight = frozen(tensor([c], 3, device) + 1.5);
        bn.bias = frozen(tensor([c], 4, device));
        bn.running_mean = frozen(tensor([c], 5, device));
        bn.running_var = frozen(tensor([c], 6, device) + 1.2);
        (conv, bn)
    }

    fn to_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
        t.into_data().convert::<f32>().try_to_vec::<f32>().unwrap()
    }

    /// Output, input gradient, weight gradient, residual gradient, bias gradient of
    /// `sum(y * probe)`.
    type Results = (
        Vec<f32>,
        Vec<f32>,
        Vec<f32>,
        Option<Vec<f32>>,
        Option<Vec<f32>>,
    );

    /// What the unit holds: a residual, a ReLU, a convolution bias (never with a residual).
    #[derive(Debug, Clone, Copy)]
    struct Unit {
        residual: bool,
        relu: bool,
        bias: bool,
    }

    const UNITS: [Unit; 4] = [
        Unit {
            residual: true,
            relu: true,
            bias: false,
        },
        Unit {
            residual: false,
            relu: true,
            bias: false,
        },
        Unit {
            residual: false,
            relu: false,
            bias: false,
        },
        // FairMOT's neck and heads: a biased convolution, no batch norm, ReLU.
        Unit {
            residual: false,
            relu: true,
            bias: true,
        },
    ];

    fn run(case: Case, unit: Unit, custom: bool) -> Results {
        let Unit {
            residual,
            relu,
            bias,
        } = unit;
        let device = Device::flex().autodiff();
        let (mut conv, bn) = layers(case, &device);
        if bias {
            conv.bias = Some(Param::from_tensor(tensor([case.c_out], 2, &device)));
        }
        // FairMOT's biased convolutions have no batch norm.
        let bn = (!bias).then_some(bn);
        let x = tensor([case.batch, case.c_in, case.h, case.w], 7, &device).require_grad();
        let out_dims = conv.forward(x.clone().detach()).dims();
        let r = residual.then(|| tensor(out_dims, 8, &device).require_grad());
        let y = if custom {
            let g = flex_autodiff_geometry(&conv, bn.as_ref(), &x, r.as_ref())
                .expect("the case takes the training kernel");
            conv_bn(&g, &conv, bn.as_ref(), &x, r.as_ref(), relu).expect("flex autodiff tensors")
        } else {
            composed(&conv, bn.as_ref(), x.clone(), r.clone(), relu)
        };
        // A probe that is not constant, so every output element's gradient differs.
        let probe = tensor(out_dims, 9, &device);
        let grads = (y.clone() * probe).sum().backward();
        let gx = to_vec(x.grad(&grads).expect("input gradient"));
        let gw = to_vec(conv.weight.val().grad(&grads).expect("weight gradient"));
        let gr = r.map(|r| to_vec(r.grad(&grads).expect("residual gradient")));
        let gb = conv
            .bias
            .map(|b| to_vec(b.val().grad(&grads).expect("bias gradient")));
        (to_vec(y), gx, gw, gr, gb)
    }

    #[test]
    fn values_and_gradients_match_burns_autodiff() {
        for case in cases() {
            for unit in UNITS {
                let fast = run(case, unit, true);
                let reference = run(case, unit, false);
                let label = format!("{case:?} {unit:?}");
                let checks = [
                    ("output", &fast.0, &reference.0),
                    ("input gradient", &fast.1, &reference.1),
                    ("weight gradient", &fast.2, &reference.2),
                ];
                for (what, a, b) in checks {
                    let d = relative_diff(a, b);
                    assert!(d <= 1e-4, "{label}: {what} differs by {d:e} (relative)");
                }
                assert_eq!(fast.3.is_some(), unit.residual, "{label}");
                if let (Some(a), Some(b)) = (&fast.3, &reference.3) {
                    let d = relative_diff(a, b);
                    assert!(d <= 1e-4, "{label}: residual gradient differs by {d:e}");
                }
                assert_eq!(fast.4.is_some(), unit.bias, "{label}");
                if let (Some(a), Some(b)) = (&fast.4, &reference.4) {
                    let d = relative_diff(a, b);
                    assert!(d <= 1e-4, "{label}: bias gradient differs by {d:e}");
                }
            }
        }
    }

    /// The same call twice gives bit-identical gradients (fixed partial sums).
    #[test]
    fn gradients_are_deterministic() {
        let case = Case {
            c_in: 6,
            c_out: 7,
            h: 70,
            w: 37,
            batch: 3,
            ..BASE
        };
        for unit in [UNITS[0], UNITS[3]] {
            let first = run(case, unit, true);
            let again = run(case, unit, true);
            assert_eq!(first, again, "{unit:?}");
        }
    }

    /// An input that needs no gradient (the image at the stem) gets none, and the weight's
    /// is still right.
    #[test]
    fn frozen_input_gets_no_gradient() {
        let device = Device::flex().autodiff();
        let case = Case {
            c_in: 3,
            c_out: 5,
            k: 7,
            stride: 2,
            pad: 3,
            h: 16,
            w: 13,
            ..BASE
        };
        let (conv, bn) = layers(case, &device);
        let x = tensor([1, 3, 16, 13], 7, &device);
        let g = flex_autodiff_geometry(&conv, Some(&bn), &x, None).unwrap();
        let y = conv_bn(&g, &conv, Some(&bn), &x, None, true).unwrap();
        let grads = y.sum().backward();
        assert!(x.grad(&grads).is_none());
        let fast = to_vec(conv.weight.val().grad(&grads).unwrap());
        let grads = composed(&conv, Some(&bn), x, None, true).sum().backward();
        let reference = to_vec(conv.weight.val().grad(&grads).unwrap());
        assert!(relative_diff(&fast, &reference) <= 1e-4);
    }

    /// A convolution with both a bias and a residual, or a device other than flex with
    /// autodiff, is left to Burn's ops; a bias alone takes the kernel.
    #[test]
    fn other_configurations_take_the_composed_ops() {
        let autodiff = Device::flex().autodiff();
        let (mut conv, bn) = layers(BASE, &autodiff);
        let x = tensor([1, BASE.c_in, BASE.h, BASE.w], 7, &autodiff);
        assert!(flex_autodiff_geometry(&conv, Some(&bn), &x, None).is_some());
        conv.bias = Some(Param::from_tensor(tensor([BASE.c_out], 2, &autodiff)));
        assert!(flex_autodiff_geometry(&conv, None, &x, None).is_some());
        let r = tensor([1, BASE.c_out, BASE.h, BASE.w], 8, &autodiff);
        assert!(flex_autodiff_geometry(&conv, None, &x, Some(&r)).is_none());
        let flex = Device::flex();
        let (conv, bn) = layers(BASE, &flex);
        let x = tensor([1, BASE.c_in, BASE.h, BASE.w], 7, &flex);
        assert!(flex_autodiff_geometry(&conv, Some(&bn), &x, None).is_none());
    }
}
