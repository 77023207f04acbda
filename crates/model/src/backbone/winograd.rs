//! Winograd F(2x2, 3x3) for 3x3 stride-1 convolutions on flex inference (Lavin & Gray 2016,
//! "Fast Algorithms for Convolutional Neural Networks").
//!
//! Each 2x2 output tile is `A^T [ (G g G^T) . (B^T d B) ] A` over the 4x4 input tile `d`, so
//! the channel sums become 16 matrix products `M[xi] = U[xi] V[xi]` with `U[xi]`
//! `[C_out, C_in]` (transformed weights) and `V[xi]` `[C_in, tiles]` (transformed input):
//! 16 multiplies per 4 outputs and input channel instead of 36, 2.25x fewer. These are most
//! of a ResNet's convolutions (every 3x3 except the first of a stride-2 stage). The transforms
//! only add, subtract and halve, so the result differs from the direct sum by a few float
//! roundings (tested against Burn's convolution in `conv_bn`'s tests).
//!
//! The transforms are compiled also for AVX-512 and AVX2 and picked at run time
//! (`multiversion`; the plain x86-64 build has only SSE2); they form no fused multiply-adds,
//! so every version computes the same floats.
//!
//! Work runs in bands of tile rows: in parallel over bands when there are enough of them,
//! otherwise band by band with each step parallel inside (over channels for the transforms,
//! over the 16 products). No product splits its inner dimension, so the sums are the same on
//! every run.

use std::mem::MaybeUninit;

use gemm::Parallelism;

use super::conv_bn::Epilogue;
use crate::flex_kernels::{SharedMut, for_each_band};
use rayon::prelude::*;

/// Tiles per band: 1,024 output pixels, the same band width as the im2col path.
const BAND_TILES: usize = 256;

/// Shapes of one 3x3 stride-1 undilated convolution of a single image.
#[derive(Debug, Clone, Copy)]
pub(super) struct Conv3x3 {
    pub c_in: usize,
    pub h: usize,
    pub w: usize,
    pub c_out: usize,
    /// Top and left padding.
    pub pad: [usize; 2],
    pub out_h: usize,
    pub out_w: usize,
}

/// `U = G g G^T` for every `(c_out, c_in)`, laid out `[C_out][16][C_in]` (each output
/// channel's block contiguous, so channels transform in parallel). `w`: `[C_out, C_in, 3, 3]`.
///
/// This runs on every forward (the weights are not cached: a cache keyed on the tensor could
/// go stale if a caller updates the weights in place), so it is written as element-wise
/// operations on rows of `C_in` values, which the compiler vectorises.
pub(super) fn transform_weights(w: &[f32], c_out: usize, c_in: usize) -> Vec<f32> {
    let len = c_out * 16 * c_in;
    // Not zero-filled first (that alone was a sizeable part of this pass): every element is
    // written exactly once below.
    let mut u = Vec::with_capacity(len);
    u.spare_capacity_mut()[..len]
        .par_chunks_mut(16 * c_in)
        .zip(w.par_chunks(9 * c_in))
        .for_each_init(
            || vec![0.0f32; 21 * c_in],
            |scratch, (u_oc, w_oc)| transform_channel_weights(w_oc, u_oc, c_in, scratch),
        );
    // SAFETY: the `c_out` chunks of `16 * C_in` cover `0..len`, and
    // `transform_channel_weights` writes all `16 * C_in` elements of its chunk.
    unsafe { u.set_len(len) };
    u
}

/// One output channel of [`transform_weights`]: `w_oc` `[C_in][3][3]` -> `u_oc`
/// `[16][C_in]` (every element written); `scratch` holds `21 C_in` values.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl", "x86_64+avx2+fma"))]
fn transform_channel_weights(
    w_oc: &[f32],
    u_oc: &mut [MaybeUninit<f32>],
    c_in: usize,
    scratch: &mut [f32],
) {
    // taps[3 r + c][ic] = g_ic[r][c]: the 9 taps as rows over the input channels.
    let (taps, t) = scratch.split_at_mut(9 * c_in);
    for (ic, g) in w_oc.chunks_exact(9).enumerate() {
        for (tap, value) in g.iter().enumerate() {
            taps[tap * c_in + ic] = *value;
        }
    }
    let tap = |r: usize, c: usize| &taps[(3 * r + c) * c_in..][..c_in];
    // t[i][c] = (G g)[i][c], rows 4 x 3 over the input channels.
    for c in 0..3 {
        let (g0, g1, g2) = (tap(0, c), tap(1, c), tap(2, c));
        let row = |i: usize| (3 * i + c) * c_in;
        for k in 0..c_in {
            t[row(0) + k] = g0[k];
            t[row(1) + k] = 0.5 * (g0[k] + g1[k] + g2[k]);
            t[row(2) + k] = 0.5 * (g0[k] - g1[k] + g2[k]);
            t[row(3) + k] = g2[k];
        }
    }
    // u[i][j] = ((G g) G^T)[i][j].
    for i in 0..4 {
        let t_row = |c: usize| &t[(3 * i + c) * c_in..][..c_in];
        let (a, b, c) = (t_row(0), t_row(1), t_row(2));
        let (u01, u23) = u_oc[i * 4 * c_in..(i + 1) * 4 * c_in].split_at_mut(2 * c_in);
        let (u0, u1) = u01.split_at_mut(c_in);
        let (u2, u3) = u23.split_at_mut(c_in);
        for k in 0..c_in {
            u0[k].write(a[k]);
            u1[k].write(0.5 * (a[k] + b[k] + c[k]));
            u2[k].write(0.5 * (a[k] - b[k] + c[k]));
            u3[k].write(c[k]);
        }
    }
}

/// `out = conv3x3(x)` for one image. `x`: `[C_in, H, W]`, `u`: [`transform_weights`],
/// `out`: `[C_out, H_out, W_out]`.
/// Then applies `epilogue` to each output row as it is written.
pub(super) fn convolve(g: &Conv3x3, x: &[f32], u: &[f32], out: &mut [f32], epilogue: &Epilogue) {
    let tiles_w = g.out_w.div_ceil(2);
    let tiles_h = g.out_h.div_ceil(2);
    let rows_per_band = (BAND_TILES / tiles_w).clamp(1, tiles_h);
    let bands = tiles_h.div_ceil(rows_per_band);
    let dst = SharedMut(out.as_mut_ptr());
    for_each_band(bands, |band, parallel, v, m| {
        let ty0 = band * rows_per_band;
        let rows = (ty0, (ty0 + rows_per_band).min(tiles_h));
        run_band(g, x, u, rows, v, m, dst, epilogue, parallel)
    });
}

/// Tile rows `ty0..ty1`: input transform into `v` (`[C_in][16][T]`), the 16 products into
/// `m` (`[C_out][16][T]`), output transform into the output rows `2 ty0 .. 2 ty1`.
#[allow(clippy::too_many_arguments)]
fn run_band(
    g: &Conv3x3,
    x: &[f32],
    u: &[f32],
    (ty0, ty1): (usize, usize),
    v: &mut Vec<f32>,
    m: &mut Vec<f32>,
    out: SharedMut,
    epilogue: &Epilogue,
    parallel: bool,
) {
    let tiles_w = g.out_w.div_ceil(2);
    let tiles = (ty1 - ty0) * tiles_w;
    v.resize(g.c_in * 16 * tiles, 0.0);
    m.resize(g.c_out * 16 * tiles, 0.0);

    let input_channel = |rows: &mut InputRows, (c, vc): (usize, &mut [f32])| {
        transform_input_channel(g, &x[c * g.h * g.w..][..g.h * g.w], ty0, ty1, vc, rows)
    };
    if parallel {
        v.par_chunks_mut(16 * tiles)
            .enumerate()
            .for_each_init(|| InputRows::new(tiles_w), input_channel);
    } else {
        let mut rows = InputRows::new(tiles_w);
        v.chunks_mut(16 * tiles)
            .enumerate()
            .for_each(|item| input_channel(&mut rows, item));
    }

    let m_ptr = SharedMut(m.as_mut_ptr());
    let product = |xi: usize| {
        let m_ptr = m_ptr; // the whole wrapper (Sync), not its raw-pointer field
        // SAFETY: product `xi` writes `m[co][xi][0..tiles]` for every `co` (row stride
        // `16 * tiles`, inside `m`), which no other product writes; it reads `u[co][xi][..]`
        // (row stride `16 * C_in`) and `v[c][xi][..]` (row stride `16 * tiles`), inside both.
        unsafe {
            gemm::gemm(
                g.c_out,
                tiles,
                g.c_in,
                m_ptr.0.add(xi * tiles),
                1,
                (16 * tiles) as isize,
                false,
                u[xi * g.c_in..].as_ptr(),
                1,
                (16 * g.c_in) as isize,
                v[xi * tiles..].as_ptr(),
                1,
                (16 * tiles) as isize,
                0.0,
                1.0,
                false,
                false,
                false,
                Parallelism::None,
            )
        }
    };
    if parallel {
        (0..16).into_par_iter().for_each(product);
    } else {
        (0..16).for_each(product);
    }

    let output_channel = |rows: &mut OutputRows, (co, mc): (usize, &[f32])| {
        let out = out; // the whole wrapper (Sync), not its raw-pointer field
        // SAFETY: channel `co` of this band writes rows `2 ty0 .. min(2 ty1, H_out)` of output
        // plane `co` only: no other channel task, and no other band (other tile rows), writes
        // them.
        let plane = unsafe { out.0.add(co * g.out_h * g.out_w) };
        transform_output_channel(g, mc, ty0, ty1, plane, rows, |oy, row| {
            epilogue.apply(co, oy * g.out_w, row)
        });
    };
    if parallel {
        m.par_chunks(16 * tiles)
            .enumerate()
            .for_each_init(|| OutputRows::new(tiles_w), output_channel);
    } else {
        let mut rows = OutputRows::new(tiles_w);
        m.chunks(16 * tiles)
            .enumerate()
            .for_each(|item| output_channel(&mut rows, item));
    }
}

/// Scratch rows of the input transform for one tile row (`tiles_w` tiles).
struct InputRows {
    /// One padded input row, `2 * (tiles_w + 1)` columns.
    padded: Vec<f32>,
    /// `even[r][k]` = input row r, column 2k; `odd[r][k]` = column 2k + 1 (`tiles_w + 1`).
    even: [Vec<f32>; 4],
    odd: [Vec<f32>; 4],
    /// `B^T` applied down the columns, the same split.
    t_even: [Vec<f32>; 4],
    t_odd: [Vec<f32>; 4],
}

impl InputRows {
    fn new(tiles_w: usize) -> Self {
        let half = |_| vec![0.0f32; tiles_w + 1];
        Self {
            padded: vec![0.0; 2 * (tiles_w + 1)],
            even: std::array::from_fn(half),
            odd: std::array::from_fn(half),
            t_even: std::array::from_fn(half),
            t_odd: std::array::from_fn(half),
        }
    }
}

/// Scratch rows of the output transform for one tile row (`tiles_w` tiles).
struct OutputRows {
    /// `s[dy][j]`: `A^T` applied down the columns.
    s: [[Vec<f32>; 4]; 2],
    /// `y[dy][dx]`: then along the rows, the outputs at columns `2 tx + dx`.
    y: [[Vec<f32>; 2]; 2],
}

impl OutputRows {
    fn new(tiles_w: usize) -> Self {
        let row = |_| vec![0.0f32; tiles_w];
        Self {
            s: std::array::from_fn(|_| std::array::from_fn(row)),
            y: std::array::from_fn(|_| std::array::from_fn(row)),
        }
    }
}

/// `V = B^T d B` for every tile of tile rows `ty0..ty1` of one input channel `plane`
/// (`[H, W]`), into `vc` (`[16][T]`).
///
/// Computed a whole tile row at a time, as element-wise operations on rows (the 4x4 tiles
/// overlap by two columns, so each row is split into its even and odd columns first): the
/// compiler vectorises every loop, where tile by tile it would not.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl", "x86_64+avx2+fma"))]
fn transform_input_channel(
    g: &Conv3x3,
    plane: &[f32],
    ty0: usize,
    ty1: usize,
    vc: &mut [f32],
    scratch: &mut InputRows,
) {
    let tiles_w = g.out_w.div_ceil(2);
    let tiles = (ty1 - ty0) * tiles_w;
    let half = tiles_w + 1;
    let InputRows {
        padded,
        even,
        odd,
        t_even,
        t_odd,
    } = scratch;
    // The padded row's columns `0 .. 2 * half` are image columns
    // `-pad_left .. 2 * half - pad_left`, zero outside the image; the part inside:
    let first = g.pad[1].min(2 * half);
    let len = g.w.min(2 * half - first);
    let mut chunks = vc.chunks_exact_mut(tiles);
    let mut rows: [&mut [f32]; 16] = std::array::from_fn(|_| chunks.next().expect("16 rows"));
    for ty in ty0..ty1 {
        for r in 0..4 {
            let iy = (2 * ty + r) as isize - g.pad[0] as isize;
            padded.fill(0.0);
            if iy >= 0 && iy < g.h as isize {
                padded[first..first + len].copy_from_slice(&plane[iy as usize * g.w..][..len]);
            }
            for ((e, o), pair) in even[r]
                .iter_mut()
                .zip(&mut odd[r])
                .zip(padded.chunks_exact(2))
            {
                *e = pair[0];
                *o = pair[1];
            }
        }
        for (split, t) in [(&*even, &mut *t_even), (&*odd, &mut *t_odd)] {
            rows_combine(&mut t[0], &split[0], &split[2], |a, b| a - b);
            rows_combine(&mut t[1], &split[1], &split[2], |a, b| a + b);
            rows_combine(&mut t[2], &split[2], &split[1], |a, b| a - b);
            rows_combine(&mut t[3], &split[1], &split[3], |a, b| a - b);
        }
        // ... B along the rows: tile tx reads columns 2 tx .. 2 tx + 3, i.e. even[tx],
        // odd[tx], even[tx + 1], odd[tx + 1].
        let base = (ty - ty0) * tiles_w;
        for i in 0..4 {
            let (e0, e1) = (&t_even[i][..tiles_w], &t_even[i][1..]);
            let (o0, o1) = (&t_odd[i][..tiles_w], &t_odd[i][1..]);
            let [r0, r1, r2, r3] = &mut rows[4 * i..4 * i + 4] else {
                unreachable!("4 rows per i")
            };
            rows_combine(&mut r0[base..base + tiles_w], e0, e1, |a, b| a - b);
            rows_combine(&mut r1[base..base + tiles_w], o0, e1, |a, b| a + b);
            rows_combine(&mut r2[base..base + tiles_w], e1, o0, |a, b| a - b);
            rows_combine(&mut r3[base..base + tiles_w], o0, o1, |a, b| a - b);
        }
    }
}

/// `dst[k] = op(a[k], b[k])` over the shortest of the three.
#[inline(always)]
fn rows_combine(dst: &mut [f32], a: &[f32], b: &[f32], op: impl Fn(f32, f32) -> f32) {
    for ((d, a), b) in dst.iter_mut().zip(a).zip(b) {
        *d = op(*a, *b);
    }
}

/// `Y = A^T m A` for every tile of tile rows `ty0..ty1` of one output channel (`mc`:
/// `[16][T]`), written into the output plane at `plane` (`[H_out, W_out]`), clipped at its
/// bottom and right edges; `finish_row(oy, row)` then sees each finished row. A tile row at
/// a time, as the input transform.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl", "x86_64+avx2+fma"))]
fn transform_output_channel(
    g: &Conv3x3,
    mc: &[f32],
    ty0: usize,
    ty1: usize,
    plane: *mut f32,
    scratch: &mut OutputRows,
    mut finish_row: impl FnMut(usize, &mut [f32]),
) {
    let tiles_w = g.out_w.div_ceil(2);
    let tiles = (ty1 - ty0) * tiles_w;
    let mut chunks = mc.chunks_exact(tiles);
    let rows: [&[f32]; 16] = std::array::from_fn(|_| chunks.next().expect("16 rows"));
    let OutputRows { s, y } = scratch;
    for ty in ty0..ty1 {
        let base = (ty - ty0) * tiles_w;
        let m = |i: usize, j: usize| &rows[i * 4 + j][base..base + tiles_w];
        for j in 0..4 {
            for (((d, a), b), c) in s[0][j].iter_mut().zip(m(0, j)).zip(m(1, j)).zip(m(2, j)) {
                *d = a + b + c;
            }
            for (((d, a), b), c) in s[1][j].iter_mut().zip(m(1, j)).zip(m(2, j)).zip(m(3, j)) {
                *d = a - b - c;
            }
        }
        for (s_dy, y_dy) in s.iter().zip(y.iter_mut()) {
            let [s0, s1, s2, s3] = s_dy;
            let [y0, y1] = y_dy;
            for (((d, a), b), c) in y0.iter_mut().zip(&*s0).zip(&*s1).zip(&*s2) {
                *d = a + b + c;
            }
            for (((d, a), b), c) in y1.iter_mut().zip(&*s1).zip(&*s2).zip(&*s3) {
                *d = a - b - c;
            }
        }
        for (dy, pair) in y.iter().enumerate() {
            let oy = 2 * ty + dy;
            if oy >= g.out_h {
                break;
            }
            // SAFETY: row `oy < H_out` of this plane lies in the rows the caller reserved for
            // this task, and nothing else reads or writes it meanwhile.
            let out_row =
                unsafe { std::slice::from_raw_parts_mut(plane.add(oy * g.out_w), g.out_w) };
            let mut pairs = out_row.chunks_exact_mut(2);
            for ((d, a), b) in (&mut pairs).zip(&pair[0]).zip(&pair[1]) {
                d[0] = *a;
                d[1] = *b;
            }
            if let [last] = pairs.into_remainder() {
                *last = pair[0][tiles_w - 1];
            }
            finish_row(oy, out_row);
        }
    }
}
