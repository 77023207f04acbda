//! Shared plumbing of the flex-only inference kernels ([`crate::backbone::conv_bn`],
//! [`crate::attention`]): access to flex's f32 buffers and per-thread scratch.
//!
//! These kernels exist because parts of burn-flex 0.22 are slow for this network (measured
//! with `perf` on `cargo xtask bench-model`; each kernel's module says what and why). They run
//! only on `Device::flex()` without autodiff and fall back to Burn's ops everywhere else.

use burn::prelude::*;
use burn::tensor::{DType, TensorData};
use burn_flex::{Flex, FlexTensor};

/// Whether the training kernels (custom autodiff operations on `Device::flex().autodiff()`)
/// run; on by default. Off, training runs Burn's own ops and their backward passes: the
/// reference path, kept selectable to compare the two (`cargo xtask train --flex-kernels
/// false`, `cargo xtask bench-model`). Process-wide because a model's layers take no
/// options at run time; tests compare the two paths by calling them directly, never by
/// switching this.
static TRAINING_KERNELS: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(true);

/// Turns the flex training kernels on or off for the whole process (see [`TRAINING_KERNELS`]).
pub fn set_training_kernels(enabled: bool) {
    TRAINING_KERNELS.store(enabled, std::sync::atomic::Ordering::Relaxed);
}

/// Whether the flex training kernels are on ([`set_training_kernels`]).
pub fn training_kernels_enabled() -> bool {
    TRAINING_KERNELS.load(std::sync::atomic::Ordering::Relaxed)
}

/// Whether `device` is flex with autodiff and the training kernels are on: where the
/// training kernels run. (Device equality ignores autodiff, so both are checked.)
pub(crate) fn is_flex_training(device: &Device) -> bool {
    *device == Device::flex() && device.is_autodiff() && training_kernels_enabled()
}

/// Whether `device` is flex without autodiff: where the inference kernels run.
pub(crate) fn is_flex_inference(device: &Device) -> bool {
    *device == Device::flex() && !device.is_autodiff()
}

/// Whether `t` is an f32 tensor on flex without autodiff.
pub(crate) fn is_flex_f32<const D: usize>(t: &Tensor<D>) -> bool {
    is_flex_inference(&t.device()) && t.dtype() == DType::F32
}

/// A flex f32 tensor's primitive, made contiguous. Callers check [`is_flex_f32`] first, so
/// the conversion cannot fail.
pub(crate) fn flex_contiguous<const D: usize>(t: Tensor<D>) -> FlexTensor {
    let t = t
        .try_into_primitive::<Flex>()
        .expect("flex kernels: the caller checked that the tensor lives on flex");
    if t.as_slice::<f32>().is_some() {
        t
    } else {
        t.to_contiguous()
    }
}

/// A flex primitive in row-major order: a cheap clone (shared buffer) when it already is,
/// a contiguous copy otherwise. For the training kernels, which hold autodiff tensors'
/// primitives by reference.
pub(crate) fn made_contiguous(t: &FlexTensor) -> FlexTensor {
    if t.as_slice::<f32>().is_some() {
        t.clone()
    } else {
        t.to_contiguous()
    }
}

/// The f32 values of a tensor from [`flex_contiguous`] or [`made_contiguous`].
pub(crate) fn f32_slice(t: &FlexTensor) -> &[f32] {
    t.as_slice::<f32>()
        .expect("flex kernels: flex_contiguous returned a contiguous f32 tensor")
}

/// A flex tensor of `shape` holding `values` (row-major).
pub(crate) fn flex_tensor<const D: usize>(values: Vec<f32>, shape: [usize; D]) -> Tensor<D> {
    Tensor::from_primitive::<Flex>(FlexTensor::from_data(TensorData::new(values, shape)))
}

thread_local! {
    /// Each thread's scratch buffers, kept from call to call: a forward runs hundreds of
    /// kernel tasks, and fresh buffers would be zero-filled (and page-faulted) every time.
    static SCRATCH: std::cell::RefCell<(Vec<f32>, Vec<f32>)> =
        const { std::cell::RefCell::new((Vec::new(), Vec::new())) };
}

/// Runs `f` with this thread's two scratch buffers (any length, any contents), or with fresh
/// ones when they are in use: a thread waiting inside a parallel step may be handed another
/// task by rayon's work stealing.
pub(crate) fn with_scratch<R>(f: impl FnOnce(&mut Vec<f32>, &mut Vec<f32>) -> R) -> R {
    SCRATCH.with(|cell| match cell.try_borrow_mut() {
        Ok(mut buffers) => {
            let (a, b) = &mut *buffers;
            f(a, b)
        }
        Err(_) => f(&mut Vec::new(), &mut Vec::new()),
    })
}

/// Runs `run(band, inner_parallel, scratch_a, scratch_b)` for bands `0..bands` of one
/// kernel call: in parallel across the bands when there are at least two per thread (each band
/// then single-threaded, `inner_parallel = false`), otherwise band by band with
/// `inner_parallel` true when there are several threads, for each band's own steps to use
/// them all (a late ResNet stage has too few pixels for more than one or two bands). Each
/// band gets its thread's [`with_scratch`] buffers.
pub(crate) fn for_each_band(
    bands: usize,
    run: impl Fn(usize, bool, &mut Vec<f32>, &mut Vec<f32>) + Sync,
) {
    use rayon::prelude::*;
    let threads = rayon::current_num_threads();
    if threads > 1 && bands >= 2 * threads {
        (0..bands)
            .into_par_iter()
            .for_each(|band| with_scratch(|a, b| run(band, false, a, b)));
    } else {
        with_scratch(|a, b| {
            for band in 0..bands {
                run(band, threads > 1, a, b);
            }
        });
    }
}

/// A raw pointer for parallel writers of disjoint elements.
#[derive(Clone, Copy)]
pub(crate) struct SharedMut(pub(crate) *mut f32);
// SAFETY: every user writes element ranges that no other task touches (each says why).
unsafe impl Send for SharedMut {}
unsafe impl Sync for SharedMut {}
