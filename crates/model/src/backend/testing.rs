//! Seeded test values that do not come from the backend's RNG.
//!
//! Burn's CPU backends have one RNG per process: `device.seed(s)`, every `Tensor::random`
//! and every initialiser of every test thread in the binary draw from the same generator, so
//! a test that seeds it and then draws gets whatever the tests running beside it left over
//! (the loss's finite-difference check failed about 1 run in 7 that way). The unit tests take
//! their inputs ([`uniform`]) and, where their assertions depend on the weights, their
//! networks ([`reseeded`], [`MotDetrConfig::init_seeded`](crate::MotDetrConfig)) from here:
//! the same values on every run, whatever else the process does.

use burn::module::{Module, ModuleMapper, Param};
use burn::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::input::batcher::stream_seed;
use crate::loss::matcher::to_f32;

/// `shape` values uniform in `[0, 1)` (what `Distribution::Default` draws), from `seed`.
pub(crate) fn uniform<const D: usize>(shape: [usize; D], seed: u64, device: &Device) -> Tensor<D> {
    let mut rng = ChaCha8Rng::seed_from_u64(stream_seed(&[seed, 0x7e57]));
    let n = shape.iter().product();
    let values: Vec<f32> = (0..n).map(|_| rng.random::<f32>()).collect();
    Tensor::from_data(TensorData::new(values, shape), device)
}

/// `shape` values uniform in `[-1, 1)`, from `seed` (signed test inputs).
pub(crate) fn signed<const D: usize>(shape: [usize; D], seed: u64, device: &Device) -> Tensor<D> {
    uniform(shape, seed, device) * 2.0 - 1.0
}

/// The largest difference of `a` and `b` relative to the largest magnitude in either.
pub(crate) fn relative_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len(), "compared tensors differ in size");
    let scale = a
        .iter()
        .chain(b)
        .fold(0f32, |m, v| m.max(v.abs()))
        .max(1e-12);
    a.iter().zip(b).fold(0f32, |m, (x, y)| m.max((x - y).abs())) / scale
}

/// `module` with every randomly initialised float parameter drawn again from `seed`:
///
/// * a parameter whose values are all equal (a constant initialiser: norms, frozen batch
///   norm, zeroed layers, the task uncertainties) is kept, except a one-value `bias`;
/// * a top-level `queries` parameter is N(0, 1) and a top-level `reference` U(-2.5, 2.5),
///   as [`MotDetrConfig::init`](crate::MotDetrConfig::init) draws them;
/// * any other weight is Kaiming-uniform as Burn's `Linear` and `Conv2d` draw it,
///   U(-1/sqrt(fan_in), 1/sqrt(fan_in)), where `fan_in` is `d_in` of a `[d_in, d_out]`
///   matrix and `in * kh * kw` of a `[out, in, kh, kw]` kernel; a 1-D bias takes the bound
///   of the weight visited just before it (its layer's).
///
/// The distributions are Burn's; the draws are not (they come from `seed`, in the module's
/// field order). The gradient requirement of each parameter is kept.
pub(crate) fn reseeded<M: Module>(module: M, seed: u64) -> M {
    struct Reseed {
        rng: ChaCha8Rng,
        path: Vec<String>,
        bound: f32,
    }
    impl ModuleMapper for Reseed {
        fn enter_module(&mut self, name: &str, _: &str) {
            self.path.push(name.to_string());
        }
        fn exit_module(&mut self, _: &str, _: &str) {
            self.path.pop();
        }
        fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
            let (id, tensor, mapper) = param.consume();
            let values = to_f32(tensor.clone());
            // A `d -> 1` layer's bias (the objectness head's) is one value, "all equal" like
            // a constant, but Burn drew it from its global RNG: it is redrawn too.
            let single_bias = values.len() == 1 && self.path.last().is_some_and(|n| n == "bias");
            if !single_bias && values.iter().all(|v| *v == values[0]) {
                return Param::from_mapped_value(id, tensor, mapper);
            }
            let dims = tensor.dims();
            let top = (self.path.len() == 1).then(|| self.path[0].as_str());
            let fresh: Vec<f32> = match top {
                Some("queries") => (0..values.len()).map(|_| normal(&mut self.rng)).collect(),
                Some("reference") => (0..values.len())
                    .map(|_| self.rng.random_range(-2.5f32..2.5))
                    .collect(),
                _ => {
                    if D > 1 {
                        let fan_in = match D {
                            2 => dims[0],
                            _ => dims[1..].iter().product(),
                        };
                        self.bound = 1.0 / (fan_in.max(1) as f32).sqrt();
                    }
                    let b = self.bound;
                    (0..values.len())
                        .map(|_| self.rng.random_range(-b..b))
                        .collect()
                }
            };
            let device = tensor.device();
            let fresh = Tensor::<D>::from_data(TensorData::new(fresh, dims), &device)
                .set_require_grad(tensor.is_require_grad());
            Param::from_mapped_value(id, fresh, mapper)
        }
    }
    module.map(&mut Reseed {
        rng: ChaCha8Rng::seed_from_u64(stream_seed(&[seed, 0x1417])),
        path: Vec::new(),
        bound: 1.0,
    })
}

/// One N(0, 1) value (Box-Muller).
fn normal(rng: &mut ChaCha8Rng) -> f32 {
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random::<f64>();
    ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::MotDetrConfig;
    use crate::motdetr::MotDetr;
    use burn::module::ModuleVisitor;

    fn flat(m: &MotDetr) -> Vec<f32> {
        struct Flat(Vec<f32>);
        impl ModuleVisitor for Flat {
            fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
                self.0.extend(to_f32(p.val()));
            }
        }
        let mut f = Flat(Vec::new());
        m.visit(&mut f);
        f.0
    }

    /// Two networks of one seed are equal to the bit, whatever the backend RNG did in
    /// between; another seed gives other weights; constants and gradients stay.
    #[test]
    fn a_seed_gives_the_same_network_whatever_the_backend_rng_does() {
        let device = Device::flex();
        let cfg = MotDetrConfig::preset("tiny-2d")
            .unwrap()
            .with_num_ids(3)
            .with_queries(crate::config::QuerySource::SelectedWithContent);
        let a = flat(&cfg.init_seeded(&device, 5));
        // Draws from the global RNG between the two, as a test beside this one would.
        let _ = Tensor::<1>::random([1000], burn::tensor::Distribution::Default, &device);
        let b = flat(&cfg.init_seeded(&device, 5));
        assert_eq!(a, b);
        assert_ne!(a, flat(&cfg.init_seeded(&device, 6)));
        let model = cfg.init_seeded(&device, 5);
        assert!(
            to_f32(model.transformer.decoder_norm.gamma.val())
                .iter()
                .all(|v| *v == 1.0)
        );
        assert_eq!(
            to_f32(model.uncertainty.s_det.val()),
            [cfg.s_det_init as f32]
        );
        let q = to_f32(model.queries.val());
        let std = (q.iter().map(|v| v * v).sum::<f32>() / q.len() as f32).sqrt();
        assert!((0.8..1.2).contains(&std), "queries' std {std}");
        let w = to_f32(model.heads.class.weight.val());
        let bound = 1.0 / (model.d_model as f32).sqrt();
        assert!(w.iter().all(|v| v.abs() <= bound));
        assert!(w.iter().any(|v| v.abs() > 0.9 * bound));
        // On an autodiff device the weights are the same and still trainable.
        let ad = cfg.init_seeded(&device.clone().autodiff(), 5);
        assert_eq!(a, flat(&ad));
        assert!(ad.heads.class.weight.val().is_require_grad());
        assert_eq!(
            to_f32(uniform([4, 5], 1, &device)),
            to_f32(uniform([4, 5], 1, &device))
        );
    }
}
