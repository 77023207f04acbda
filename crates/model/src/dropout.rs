//! Dropout for training on flex, with masks from a counter-based hash.
//!
//! Why: burn-flex 0.22 draws a dropout mask one element at a time through its ChaCha20
//! generator and a Bernoulli sampler (`Tensor::random_like`), about 16 % of a tiny-3d training
//! step (`perf`: `ElementRandom::random`, `Distribution::sampler`, `chacha20`; the attention
//! weights of 510 tokens alone are 4.2 M draws per layer). Here each call draws one 64-bit
//! seed from the device's generator (so `device.seed(s)` still fixes every mask of a run)
//! and element `i` is kept when a hash of `(seed, i)` clears the threshold: the same mask on
//! any number of threads, in a few vectorised operations per element.
//!
//! Everywhere else (other devices, training kernels off) Burn's `Dropout` runs unchanged.

use burn::nn::Dropout;
use burn::prelude::*;
use burn::tensor::{Distribution, TensorData};
use rayon::prelude::*;

use crate::flex_kernels::is_flex_training;

/// A dropout mask's seed and keep threshold: element `i` is kept iff
/// `mask_hash(seed, i) >= threshold`, i.e. with probability `1 - p`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct MaskStream {
    seed: u64,
    threshold: u32,
}

impl MaskStream {
    /// A stream dropping with probability `p` in `[0, 1)`.
    pub(crate) fn new(seed: u64, p: f64) -> Self {
        let threshold = (p * 4_294_967_296.0).round().min(u32::MAX as f64) as u32;
        Self { seed, threshold }
    }

    /// A stream with a seed drawn from `device`'s generator.
    pub(crate) fn draw(device: &Device, p: f64) -> Self {
        // Four 16-bit parts: flex's integers are i32, and its integer draws are uniform over
        // the range given.
        let parts = Tensor::<1, Int>::random([4], Distribution::Uniform(0.0, 65_536.0), device)
            .into_data()
            .convert::<i64>()
            .try_to_vec::<i64>()
            .unwrap_or_else(|_| vec![0; 4]);
        let seed = parts
            .iter()
            .fold(0u64, |s, part| (s << 16) | (*part as u64 & 0xFFFF));
        Self::new(seed, p)
    }

    /// Whether element `index` is kept (what [`Self::apply`] computes, one element at a time).
    #[cfg(test)]
    pub(crate) fn keep(&self, index: u64) -> bool {
        mask_hash(self.seed, index) >= self.threshold
    }

    /// `values[j] *= scale` where element `first + j` is kept, 0 where it is dropped.
    #[inline(always)]
    pub(crate) fn apply(&self, first: u64, values: &mut [f32], scale: f32) {
        apply_mask(self.seed, self.threshold, first, values, scale)
    }
}

/// Wellons' `lowbias32` integer hash (good avalanche, two multiplies).
#[inline(always)]
fn lowbias32(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^ (x >> 16)
}

/// A 32-bit hash of `(seed, index)`: two rounds of `lowbias32` keyed by the seed's halves
/// and the index's high half (so masks over 2^32 elements do not repeat).
#[cfg(test)]
fn mask_hash(seed: u64, index: u64) -> u32 {
    mask_hash_lo(block_key(seed, index >> 32), seed, index as u32)
}

/// The key of the indices sharing the high half `high`.
#[inline(always)]
fn block_key(seed: u64, high: u64) -> u32 {
    (seed as u32) ^ lowbias32(high as u32 ^ (seed >> 32) as u32)
}

#[inline(always)]
fn mask_hash_lo(key: u32, seed: u64, low: u32) -> u32 {
    lowbias32(lowbias32(low ^ key).wrapping_add(seed as u32 | 1))
}

/// See [`MaskStream::apply`]. The slice is cut where the index's high half changes, so the
/// inner loop is 32-bit only; compiled also for AVX-512 and AVX2 (where 32-bit multiplies
/// vectorise) and picked at run time.
fn apply_mask(seed: u64, threshold: u32, first: u64, values: &mut [f32], scale: f32) {
    let mut start = 0usize;
    while start < values.len() {
        let index = first + start as u64;
        let to_boundary = ((index | 0xFFFF_FFFF) - index + 1) as usize;
        let end = (start + to_boundary).min(values.len());
        let key = block_key(seed, index >> 32);
        apply_mask_block(
            key,
            seed,
            threshold,
            index as u32,
            &mut values[start..end],
            scale,
        );
        start = end;
    }
}

#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl", "x86_64+avx2+fma"))]
fn apply_mask_block(key: u32, seed: u64, threshold: u32, low: u32, values: &mut [f32], scale: f32) {
    for (j, v) in values.iter_mut().enumerate() {
        let keep = mask_hash_lo(key, seed, low.wrapping_add(j as u32)) >= threshold;
        *v = if keep { *v * scale } else { 0.0 };
    }
}

/// The mask tensor of `stream` for `shape` on `device`: `1 / (1 - p)` where kept, 0 elsewhere.
fn mask_tensor<const D: usize>(
    stream: MaskStream,
    p: f64,
    shape: burn::tensor::Shape,
    device: &Device,
) -> Tensor<D> {
    const CHUNK: usize = 1 << 14;
    let n = shape.num_elements();
    let mut mask = vec![1.0f32; n];
    let scale = (1.0 / (1.0 - p)) as f32;
    mask.par_chunks_mut(CHUNK)
        .enumerate()
        .for_each(|(c, m)| stream.apply((c * CHUNK) as u64, m, scale));
    Tensor::from_data(TensorData::new(mask, shape), device)
}

/// Whether `dropout` acts on `x`'s device and how much: Burn's own rule (a training flag,
/// an autodiff device, a positive probability).
pub(crate) fn active_probability(dropout: &Dropout, device: &Device) -> Option<f64> {
    (dropout.training.is_enabled() && device.is_autodiff() && dropout.prob > 0.0)
        .then_some(dropout.prob)
}

/// `dropout.forward(x)`: on flex while training with the training kernels on, the mask comes
/// from [`MaskStream`]; elsewhere Burn's `Dropout` runs.
pub(crate) fn dropout<const D: usize>(dropout: &Dropout, x: Tensor<D>) -> Tensor<D> {
    let device = x.device();
    match active_probability(dropout, &device) {
        Some(p) if is_flex_training(&device) => {
            let stream = MaskStream::draw(&device, p);
            let mask = mask_tensor::<D>(stream, p, x.shape(), &device);
            x * mask
        }
        _ => dropout.forward(x),
    }
}

#[cfg(test)]
mod tests {
    use burn::nn::DropoutConfig;

    use super::*;

    #[test]
    fn masks_drop_the_requested_share_and_depend_only_on_the_seed() {
        for p in [0.1, 0.5] {
            let stream = MaskStream::new(0x1234_5678_9abc_def0, p);
            let n = 1_000_000u64;
            let dropped = (0..n).filter(|&i| !stream.keep(i)).count() as f64 / n as f64;
            // Binomial standard deviation at n = 1e6 is at most 5e-4.
            assert!((dropped - p).abs() < 3e-3, "p {p}: dropped {dropped}");
            let mut a = vec![1.0f32; 1000];
            stream.apply(500, &mut a, 2.0);
            let b: Vec<f32> = (500..1500u64)
                .map(|i| if stream.keep(i) { 2.0 } else { 0.0 })
                .collect();
            assert_eq!(a, b);
        }
        let (a, b) = (MaskStream::new(1, 0.5), MaskStream::new(2, 0.5));
        let same = (0..10_000u64).filter(|&i| a.keep(i) == b.keep(i)).count();
        assert!(
            (4_500..5_500).contains(&same),
            "seeds 1 and 2 agree on {same} of 10000"
        );
    }

    /// A slice across a 2^32 boundary of the index gets the element-wise mask.
    #[test]
    fn masks_cross_the_index_high_half() {
        let stream = MaskStream::new(5, 0.3);
        let first = (1u64 << 32) - 100;
        let mut a = vec![1.0f32; 300];
        stream.apply(first, &mut a, 1.0);
        let b: Vec<f32> = (first..first + 300)
            .map(|i| if stream.keep(i) { 1.0 } else { 0.0 })
            .collect();
        assert_eq!(a, b);
    }

    #[test]
    fn neighbouring_elements_are_independent() {
        // Consecutive indices must not be correlated (a weak hash shows runs).
        let s = MaskStream::new(99, 0.5);
        let n = 200_000u64;
        let both = (0..n).filter(|&i| !s.keep(i) && !s.keep(i + 1)).count() as f64 / n as f64;
        assert!((both - 0.25).abs() < 0.01, "P(drop i and i+1) = {both}");
    }

    #[test]
    fn flex_training_dropout_scales_kept_values_and_passes_gradients() {
        let device = Device::flex().autodiff();
        let layer = DropoutConfig::new(0.25).init();
        let x = Tensor::<2>::ones([64, 50], &device).require_grad();
        let y = dropout(&layer, x.clone());
        let values = y.clone().into_data().try_to_vec::<f32>().unwrap();
        let kept = values.iter().filter(|v| **v != 0.0).count();
        assert!(
            values
                .iter()
                .all(|v| *v == 0.0 || (*v - 4.0 / 3.0).abs() < 1e-6)
        );
        assert!((2_100..2_700).contains(&kept), "kept {kept} of 3200");
        let grads = y.sum().backward();
        let g = x
            .grad(&grads)
            .unwrap()
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        assert_eq!(g, values, "the gradient of sum(x * mask) is the mask");
    }

    #[test]
    fn inference_is_the_identity() {
        let device = Device::flex();
        let layer = DropoutConfig::new(0.5).init();
        let x = Tensor::<2>::ones([4, 4], &device);
        let y = dropout(&layer, x.clone());
        assert_eq!(y.into_data(), x.into_data());
    }
}
