//! AdamW in one pass over each parameter on flex: Burn's `AdamW`, fused.
//!
//! Why: Burn's `AdamW::step` is a dozen tensor operations per parameter (two moment updates,
//! a square, two bias corrections, a square root, a division, the decay and the update), each
//! a pass over memory with a fresh buffer: 250-270 ms of a 1.5 s paper-3d training step (60 M
//! parameters, 2 threads; crates/model/README.md, "Training speed"). Here the same arithmetic,
//! in the same order and precision, runs as one loop over the parameter, its gradient and its
//! two moments. The state is Burn's own [`AdamWState`], so checkpoints written with either
//! load into the other; on any tensor that is not flex f32 (or with the training kernels off)
//! the step is Burn's `AdamW`'s.

use burn::optim::{
    AdamW, AdamWConfig, AdamWState, AdaptiveMomentumState, LearningRate, ModuleOptimizer, Optimizer,
};
use burn::prelude::*;
use rayon::prelude::*;

use crate::flex_kernels::{
    f32_slice, flex_contiguous, flex_tensor, is_flex_f32, training_kernels_enabled,
};

/// Burn's AdamW with a fused flex step.
#[derive(Clone)]
pub(crate) struct FusedAdamW {
    /// Burn's optimiser, for every tensor the fused step does not take.
    reference: AdamW,
    beta_1: f32,
    beta_2: f32,
    epsilon: f32,
    weight_decay: f32,
    /// AMSGrad and cautious weight decay are left to Burn's step.
    fusable: bool,
}

impl FusedAdamW {
    /// The module optimiser of `config` with the fused step.
    pub(crate) fn module_optimizer(config: &AdamWConfig) -> ModuleOptimizer {
        ModuleOptimizer::from(Self::new(config))
    }

    fn new(config: &AdamWConfig) -> Self {
        // The config's fields are private; its serialised form names them.
        let fields = serde_json::to_value(config).unwrap_or_default();
        let number = |name: &str| fields[name].as_f64().map(|v| v as f32);
        let flag = |name: &str| fields[name].as_bool();
        let (beta_1, beta_2, epsilon, weight_decay) = (
            number("beta_1"),
            number("beta_2"),
            number("epsilon"),
            number("weight_decay"),
        );
        let plain = flag("amsgrad") == Some(false) && flag("cautious_weight_decay") == Some(false);
        Self {
            reference: config.build(),
            beta_1: beta_1.unwrap_or(f32::NAN),
            beta_2: beta_2.unwrap_or(f32::NAN),
            epsilon: epsilon.unwrap_or(f32::NAN),
            weight_decay: weight_decay.unwrap_or(f32::NAN),
            // Anything not read back (a renamed field in another Burn version) or not plain
            // AdamW leaves every step to Burn.
            fusable: plain
                && [beta_1, beta_2, epsilon, weight_decay]
                    .iter()
                    .all(Option::is_some),
        }
    }
}

impl Optimizer for FusedAdamW {
    type State<const D: usize> = AdamWState<D>;

    fn step<const D: usize>(
        &self,
        lr: LearningRate,
        tensor: Tensor<D>,
        grad: Tensor<D>,
        state: Option<Self::State<D>>,
    ) -> (Tensor<D>, Option<Self::State<D>>) {
        let moments_on_flex = state
            .as_ref()
            .is_none_or(|s| is_flex_f32(&s.momentum.moment_1) && is_flex_f32(&s.momentum.moment_2));
        if !self.fusable
            || !training_kernels_enabled()
            || !is_flex_f32(&tensor)
            || !is_flex_f32(&grad)
            || !moments_on_flex
        {
            return self.reference.step(lr, tensor, grad, state);
        }
        let (updated, state) = self.fused_step(lr, tensor, grad, state);
        (updated, Some(state))
    }

    fn to_device<const D: usize>(state: Self::State<D>, device: &Device) -> Self::State<D> {
        AdamW::to_device(state, device)
    }
}

/// The scalars of one step, as Burn computes them.
#[derive(Clone, Copy)]
struct StepScalars {
    beta_1: f32,
    beta_2: f32,
    factor_1: f32,
    factor_2: f32,
    correction_1: f32,
    correction_2: f32,
    epsilon: f32,
    /// `1 - lr * weight_decay` (f64, cast like Burn's `mul_scalar`), `None` without decay.
    keep: Option<f32>,
    lr: f32,
    first: bool,
}

impl FusedAdamW {
    fn fused_step<const D: usize>(
        &self,
        lr: LearningRate,
        tensor: Tensor<D>,
        grad: Tensor<D>,
        state: Option<AdamWState<D>>,
    ) -> (Tensor<D>, AdamWState<D>) {
        let shape: [usize; D] = tensor.dims();
        let time = state.as_ref().map_or(1, |s| s.momentum.time + 1);
        let decay_rate = lr * (self.weight_decay as f64);
        let s = StepScalars {
            beta_1: self.beta_1,
            beta_2: self.beta_2,
            factor_1: 1.0 - self.beta_1,
            factor_2: 1.0 - self.beta_2,
            correction_1: 1f32 - self.beta_1.powi(time as i32),
            correction_2: 1f32 - self.beta_2.powi(time as i32),
            epsilon: self.epsilon,
            keep: (decay_rate != 0.0).then_some((1.0 - decay_rate) as f32),
            lr: lr as f32,
            first: state.is_none(),
        };
        let p = flex_contiguous(tensor);
        let g = flex_contiguous(grad);
        let n = f32_slice(&p).len();
        let (mut p_new, mut m_new, mut v_new) = (vec![0.0f32; n], vec![0.0f32; n], vec![0.0f32; n]);
        let (m_old, v_old) = match state {
            Some(st) => (
                Some(flex_contiguous(st.momentum.moment_1)),
                Some(flex_contiguous(st.momentum.moment_2)),
            ),
            None => (None, None),
        };
        const CHUNK: usize = 1 << 14;
        let zeros = vec![0.0f32; CHUNK.min(n)];
        p_new
            .par_chunks_mut(CHUNK)
            .zip(m_new.par_chunks_mut(CHUNK))
            .zip(v_new.par_chunks_mut(CHUNK))
            .enumerate()
            .for_each(|(c, ((p_out, m_out), v_out))| {
                let range = c * CHUNK..c * CHUNK + p_out.len();
                let len = p_out.len();
                let m = m_old
                    .as_ref()
                    .map_or(&zeros[..len], |t| &f32_slice(t)[range.clone()]);
                let v = v_old
                    .as_ref()
                    .map_or(&zeros[..len], |t| &f32_slice(t)[range.clone()]);
                fused_chunk(
                    &s,
                    &f32_slice(&p)[range.clone()],
                    &f32_slice(&g)[range.clone()],
                    m,
                    v,
                    p_out,
                    m_out,
                    v_out,
                );
            });
        let state = AdamWState::new(AdaptiveMomentumState {
            time,
            moment_1: flex_tensor(m_new, shape),
            moment_2: flex_tensor(v_new, shape),
            max_moment_2: None,
        });
        (flex_tensor(p_new, shape), state)
    }
}

/// One chunk of the step: Burn's operations on each element, in Burn's order (`AdamW::step`
/// and its adaptive momentum's `transform`).
#[allow(clippy::too_many_arguments)]
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl", "x86_64+avx2+fma"))]
fn fused_chunk(
    s: &StepScalars,
    p: &[f32],
    g: &[f32],
    m: &[f32],
    v: &[f32],
    p_out: &mut [f32],
    m_out: &mut [f32],
    v_out: &mut [f32],
) {
    for i in 0..p_out.len() {
        let gi = g[i];
        let (mi, vi) = if s.first {
            (gi * s.factor_1, (gi * gi) * s.factor_2)
        } else {
            (
                m[i] * s.beta_1 + gi * s.factor_1,
                v[i] * s.beta_2 + (gi * gi) * s.factor_2,
            )
        };
        let delta = (mi / s.correction_1) / ((vi / s.correction_2).sqrt() + s.epsilon);
        let decayed = match s.keep {
            Some(k) => p[i] * k,
            None => p[i],
        };
        p_out[i] = decayed - delta * s.lr;
        m_out[i] = mi;
        v_out[i] = vi;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::testing::uniform;

    fn to_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
        t.into_data().try_to_vec::<f32>().unwrap()
    }

    fn max_relative(a: &[f32], b: &[f32]) -> f32 {
        let scale = b.iter().fold(0f32, |m, v| m.max(v.abs())).max(1e-30);
        a.iter().zip(b).fold(0f32, |m, (x, y)| m.max((x - y).abs())) / scale
    }

    /// Three steps (the first initialises the moments), with and without weight decay, give
    /// Burn's parameters and moments up to float rounding.
    #[test]
    fn fused_steps_equal_burns_adamw() {
        let device = Device::flex();
        for weight_decay in [1e-4f32, 0.0] {
            let config = AdamWConfig::new().with_weight_decay(weight_decay);
            let fused = FusedAdamW::new(&config);
            let reference = config.build();
            let mut p_f = uniform([37, 19], 1, &device) - 0.5;
            let mut p_r = p_f.clone();
            let (mut s_f, mut s_r) = (None, None);
            for step in 0..3u64 {
                let g = (uniform([37, 19], 10 + step, &device) - 0.5) * 0.01;
                let lr = 1e-3 * (step + 1) as f64;
                let (pf, sf) = fused.fused_step(lr, p_f, g.clone(), s_f);
                let (pr, sr) = reference.step(lr, p_r, g, s_r);
                let sr = sr.unwrap();
                assert_eq!(sf.momentum.time, sr.momentum.time);
                let d = max_relative(&to_vec(pf.clone()), &to_vec(pr.clone()));
                assert!(
                    d < 1e-6,
                    "decay {weight_decay} step {step}: parameters differ by {d:e}"
                );
                for (a, b) in [
                    (&sf.momentum.moment_1, &sr.momentum.moment_1),
                    (&sf.momentum.moment_2, &sr.momentum.moment_2),
                ] {
                    let d = max_relative(&to_vec(a.clone()), &to_vec(b.clone()));
                    assert!(
                        d < 1e-6,
                        "decay {weight_decay} step {step}: moments differ by {d:e}"
                    );
                }
                (p_f, s_f, p_r, s_r) = (pf, Some(sf), pr, Some(sr));
            }
        }
    }

    /// The configuration is read back: plain AdamW is fused, AMSGrad is not (its step is
    /// Burn's, with Burn's extra moment).
    #[test]
    fn configuration_is_read_and_amsgrad_takes_burns_step() {
        let plain = FusedAdamW::new(&AdamWConfig::new().with_weight_decay(0.25));
        assert!(plain.fusable);
        assert_eq!(
            (
                plain.beta_1,
                plain.beta_2,
                plain.epsilon,
                plain.weight_decay
            ),
            (0.9, 0.999, 1e-5, 0.25)
        );
        let device = Device::flex();
        let config = AdamWConfig::new().with_amsgrad(true);
        let fused = FusedAdamW::new(&config);
        assert!(!fused.fusable);
        let p = uniform([5, 4], 1, &device);
        let g = uniform([5, 4], 2, &device);
        let (_, state) = fused.step(1e-3, p, g, None);
        assert!(state.unwrap().momentum.max_moment_2.is_some());
    }

    /// An optimiser state written by Burn's AdamW (as every checkpoint before the fused step)
    /// loads into the fused optimiser, and the next step equals Burn's next step.
    #[test]
    fn burns_records_load_and_continue() {
        use burn::nn::{Linear, LinearConfig};
        use burn::optim::{GradientsParams, OptimizerRecord};
        use burn::tensor::Bytes;

        let device = Device::flex().autodiff();
        let config = AdamWConfig::new().with_weight_decay(1e-2);
        let model: Linear = LinearConfig::new(6, 4).init(&device);
        let model = crate::backend::testing::reseeded(model, 3);
        let x = uniform([5, 6], 4, &device);
        let step = |optim: &mut ModuleOptimizer, model: Linear| {
            let grads = model.forward(x.clone()).powi_scalar(2).sum().backward();
            let grads = GradientsParams::from_grads(grads, &model);
            optim.step(1e-2, model, grads)
        };
        let mut burn_optim = config.init();
        let model = step(&mut burn_optim, model);
        let bytes = burn_optim.to_record().into_bytes().unwrap().to_vec();
        let record = OptimizerRecord::from_bytes(Bytes::from_bytes_vec(bytes)).unwrap();
        let mut fused = FusedAdamW::module_optimizer(&config).load_record(record);
        let a = step(&mut burn_optim, model.clone());
        let b = step(&mut fused, model);
        let (a, b) = (to_vec(a.weight.val()), to_vec(b.weight.val()));
        assert!(max_relative(&b, &a) < 1e-6, "{a:?} vs {b:?}");
    }
}
