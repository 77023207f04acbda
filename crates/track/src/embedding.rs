//! Re-ID embeddings: normalisation, cosine distance and the smoothed track feature.
//!
//! Embeddings are stored L2-normalised, so a cosine distance is `1 - dot`. The
//! network's re-ID head does not normalise (reference notes); we normalise each
//! new feature before it enters the moving average, as FairMOT (whose tracker
//! MOT-DETR follows) does, so that one large-norm feature cannot dominate a
//! track's average. Cosine distance itself does not depend on the norms.

/// Why a raw embedding cannot be used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EmbeddingProblem {
    NonFinite { entry: usize, value: f32 },
    ZeroNorm,
}

/// Writes `raw / |raw|` into `out` (same length), refusing NaN, infinities and the
/// zero vector.
pub fn normalise_into(raw: &[f32], out: &mut [f32]) -> Result<(), EmbeddingProblem> {
    debug_assert_eq!(raw.len(), out.len());
    if let Some(entry) = raw.iter().position(|v| !v.is_finite()) {
        return Err(EmbeddingProblem::NonFinite {
            entry,
            value: raw[entry],
        });
    }
    // Accumulate in f64: 128 squares of values near 1 are fine in f32, but a
    // detector emitting values near 1e19 would overflow f32's range when squared.
    let norm = raw
        .iter()
        .map(|&v| (v as f64) * (v as f64))
        .sum::<f64>()
        .sqrt();
    // NaN cannot occur (inputs are finite); zero and overflow to infinity can.
    if norm == 0.0 || !norm.is_finite() {
        return Err(EmbeddingProblem::ZeroNorm);
    }
    for (o, &v) in out.iter_mut().zip(raw) {
        *o = (v as f64 / norm) as f32;
    }
    Ok(())
}

/// Dot product of two equal-length vectors (portable; see [`dots_into`] for the
/// association's hot loop).
#[inline]
pub fn dot(a: &[f32], b: &[f32]) -> f32 {
    dot_generic::<false>(a, b)
}

/// `out[j] = dot(a, rows[j])` for the rows of a row-major `[m, D]` matrix,
/// `D = a.len()`, `m = out.len()`.
///
/// This is the inner loop of the appearance cost (500 tracks x 40 detections x
/// 128 entries per frame in the benchmark). On x86-64 CPUs with AVX2 and FMA
/// (checked at run time, once per call) it runs a build of the same loop with
/// those instructions enabled (a default build targets SSE2 only); the whole
/// benchmarked step then takes about 20 % less time. Results differ from [`dot`]
/// only by rounding.
pub fn dots_into(a: &[f32], rows: &[f32], out: &mut [f32]) {
    // A programming error, not bad input: callers size both from one frame.
    assert_eq!(
        rows.len(),
        a.len() * out.len(),
        "rows must be [out.len(), a.len()]"
    );
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU supports AVX2 and FMA, checked just above.
        unsafe { dots_avx2_fma(a, rows, out) };
        return;
    }
    dots_generic::<false>(a, rows, out);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn dots_avx2_fma(a: &[f32], rows: &[f32], out: &mut [f32]) {
    dots_generic::<true>(a, rows, out);
}

#[inline(always)]
fn dots_generic<const FMA: bool>(a: &[f32], rows: &[f32], out: &mut [f32]) {
    let d = a.len();
    if d == 0 {
        out.fill(0.0);
        return;
    }
    for (o, row) in out.iter_mut().zip(rows.chunks_exact(d)) {
        *o = dot_generic::<FMA>(a, row);
    }
}

/// Dot product with 32 independent accumulators (four 8-lane vectors), because
/// the compiler may not reorder a float sum on its own; this lets it vectorise
/// the loop and hide the add latency. `FMA` selects fused multiply-adds, which
/// only pay where the target has them (elsewhere `mul_add` is a library call).
#[inline(always)]
fn dot_generic<const FMA: bool>(a: &[f32], b: &[f32]) -> f32 {
    debug_assert_eq!(a.len(), b.len());
    const LANES: usize = 32;
    let mut acc = [0.0f32; LANES];
    let (ca, ra) = a.as_chunks::<LANES>();
    let (cb, rb) = b.as_chunks::<LANES>();
    for (x, y) in ca.iter().zip(cb) {
        for k in 0..LANES {
            acc[k] = if FMA {
                x[k].mul_add(y[k], acc[k])
            } else {
                acc[k] + x[k] * y[k]
            };
        }
    }
    let mut tail = 0.0f32;
    for (x, y) in ra.iter().zip(rb) {
        tail += x * y;
    }
    // Pairwise reduction of the accumulators.
    let mut width = LANES;
    while width > 1 {
        width /= 2;
        for k in 0..width {
            acc[k] += acc[k + width];
        }
    }
    acc[0] + tail
}

/// Cosine distance `1 - cos` of two unit vectors, in `[0, 2]`.
#[inline]
pub fn cosine_distance_unit(a: &[f32], b: &[f32]) -> f64 {
    // Rounding can push |dot| a hair past 1; clamp so the distance stays in [0, 2].
    (1.0 - dot(a, b) as f64).clamp(0.0, 2.0)
}

/// Weight of the old average in the moving-average update after `hits` earlier
/// detections: `max(0.9, hits / (hits + 1))` (reference notes). It is 0.9 for the
/// first nine updates, then rises towards 1, so a long-lived track's feature
/// becomes ever more stable.
pub fn smoothing_weight(hits: u32) -> f32 {
    let h = hits as f64;
    (h / (h + 1.0)).max(0.9) as f32
}

/// A track's appearance: the exponential moving average of its normalised
/// detection features, renormalised after each update. Shape `[D]`.
#[derive(Debug, Clone, PartialEq)]
pub struct SmoothedEmbedding {
    unit: Vec<f32>,
}

impl SmoothedEmbedding {
    /// Starts from one unit feature.
    pub fn new(unit_feature: &[f32]) -> Self {
        Self {
            unit: unit_feature.to_vec(),
        }
    }

    /// The current unit vector.
    pub fn unit(&self) -> &[f32] {
        &self.unit
    }

    /// `smooth = a * smooth + (1 - a) * f`, `a = smoothing_weight(hits)`, then
    /// renormalised; `hits` is the number of detections the track had before this one.
    pub fn update(&mut self, unit_feature: &[f32], hits: u32) {
        self.update_with_weight(unit_feature, smoothing_weight(hits));
    }

    /// `smooth = a * smooth + (1 - a) * f`, then renormalised, with a fixed weight
    /// `a` in `[0, 1]` (FairMOT's tracker uses `a = 0.9` for every update).
    pub fn update_with_weight(&mut self, unit_feature: &[f32], a: f32) {
        for (s, &f) in self.unit.iter_mut().zip(unit_feature) {
            *s = a * *s + (1.0 - a) * f;
        }
        let norm = self.unit.iter().map(|v| v * v).sum::<f32>().sqrt();
        if norm > 0.0 {
            for s in &mut self.unit {
                *s /= norm;
            }
        } else {
            // Two unit vectors averaged with positive weights only vanish if they
            // are exactly opposite and a = 0.5 (never with `smoothing_weight`'s
            // a >= 0.9); the newest feature is then the only defined direction.
            self.unit.copy_from_slice(unit_feature);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dot_matches_naive_sum_on_odd_lengths() {
        for n in [0usize, 1, 7, 8, 9, 128, 131] {
            let a: Vec<f32> = (0..n).map(|i| (i as f32 * 0.37).sin()).collect();
            let b: Vec<f32> = (0..n).map(|i| (i as f32 * 0.11).cos()).collect();
            let naive: f64 = a
                .iter()
                .zip(&b)
                .map(|(x, y)| (*x as f64) * (*y as f64))
                .sum();
            assert!((dot(&a, &b) as f64 - naive).abs() < 1e-4, "n = {n}");
        }
    }

    #[test]
    fn dots_into_matches_dot() {
        for d in [1usize, 5, 32, 128, 131] {
            let a: Vec<f32> = (0..d).map(|i| (i as f32 * 0.37).sin()).collect();
            let rows: Vec<f32> = (0..3 * d).map(|i| (i as f32 * 0.11).cos()).collect();
            let mut out = [0.0f32; 3];
            dots_into(&a, &rows, &mut out);
            for j in 0..3 {
                let want = dot(&a, &rows[j * d..(j + 1) * d]);
                assert!((out[j] - want).abs() < 1e-4, "d = {d}, row {j}");
            }
        }
        let mut empty: [f32; 0] = [];
        dots_into(&[1.0], &[], &mut empty);
    }

    #[test]
    fn normalise_refuses_nan_and_zero() {
        let mut out = [0.0; 3];
        assert!(matches!(
            normalise_into(&[1.0, f32::NAN, 0.0], &mut out),
            Err(EmbeddingProblem::NonFinite { entry: 1, value }) if value.is_nan()
        ));
        assert!(matches!(
            normalise_into(&[1.0, f32::INFINITY, 0.0], &mut out),
            Err(EmbeddingProblem::NonFinite { entry: 1, .. })
        ));
        assert_eq!(
            normalise_into(&[0.0, 0.0, 0.0], &mut out),
            Err(EmbeddingProblem::ZeroNorm)
        );
        normalise_into(&[3.0, 0.0, 4.0], &mut out).unwrap();
        assert_eq!(out, [0.6, 0.0, 0.8]);
        // Huge but finite values do not overflow.
        normalise_into(&[3e30, 0.0, 4e30], &mut out).unwrap();
        assert!((out[0] - 0.6).abs() < 1e-6);
    }

    #[test]
    fn smoothing_weight_follows_the_notes() {
        assert_eq!(smoothing_weight(1), 0.9);
        assert_eq!(smoothing_weight(9), 0.9);
        assert!((smoothing_weight(19) - 0.95).abs() < 1e-7);
        assert!((smoothing_weight(99) - 0.99).abs() < 1e-7);
    }

    #[test]
    fn ema_update_hand_value() {
        let mut s = SmoothedEmbedding::new(&[1.0, 0.0]);
        s.update(&[0.0, 1.0], 1);
        // 0.9 * (1, 0) + 0.1 * (0, 1), normalised.
        let n = (0.81f32 + 0.01).sqrt();
        assert!((s.unit()[0] - 0.9 / n).abs() < 1e-6);
        assert!((s.unit()[1] - 0.1 / n).abs() < 1e-6);
        assert!((cosine_distance_unit(s.unit(), s.unit())).abs() < 1e-6);
    }
}
