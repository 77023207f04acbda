//! Frozen batch normalisation: a fixed per-channel affine map.
//!
//! Detection fine-tuning with small batches (DETR, and MOT-DETR after it) freezes the
//! backbone's batch norm: the ImageNet running statistics and affine parameters are kept as
//! loaded and never updated, so the layer is `y = x * scale + shift` with
//! `scale = weight / sqrt(running_var + eps)` and `shift = bias - running_mean * scale`.
//!
//! Burn's `BatchNorm` updates its running statistics whenever it runs on an autodiff device,
//! so it cannot be used as is. The four tensors keep torchvision's names (`weight`, `bias`,
//! `running_mean`, `running_var`) so that ImageNet checkpoints load without renaming.

use burn::module::{Module, Param};
use burn::prelude::*;

/// Configuration of a [`FrozenBatchNorm`] over `num_features` channels.
#[derive(Config, Debug)]
pub struct FrozenBatchNormConfig {
    /// Number of channels `C`.
    pub num_features: usize,
    /// Added to the variance before the square root (torchvision's `FrozenBatchNorm2d`: 1e-5).
    #[config(default = 1e-5)]
    pub epsilon: f64,
}

/// Batch norm with fixed statistics and affine parameters; nothing in it receives gradients.
///
/// Without loaded weights it is the identity up to `1 / sqrt(1 + eps)` (weight 1, bias 0,
/// mean 0, variance 1), as a freshly initialised torchvision batch norm.
#[derive(Module, Debug)]
pub struct FrozenBatchNorm {
    /// `[C]` multiplicative factor (PyTorch `weight`, Burn's `gamma`).
    pub weight: Param<Tensor<1>>,
    /// `[C]` additive term (PyTorch `bias`, Burn's `beta`).
    pub bias: Param<Tensor<1>>,
    /// `[C]` running mean from pre-training (a buffer in PyTorch, not a parameter).
    pub running_mean: Param<Tensor<1>>,
    /// `[C]` running variance from pre-training (a buffer in PyTorch, not a parameter).
    pub running_var: Param<Tensor<1>>,
    /// Added to the variance before the square root.
    pub epsilon: f64,
}

impl FrozenBatchNormConfig {
    /// Identity-like statistics: weight 1, bias 0, mean 0, variance 1.
    pub fn init(&self, device: &Device) -> FrozenBatchNorm {
        let c = self.num_features;
        let frozen = |t: Tensor<1>| Param::from_tensor(t).set_require_grad(false);
        FrozenBatchNorm {
            weight: frozen(Tensor::ones([c], device)),
            bias: frozen(Tensor::zeros([c], device)),
            running_mean: frozen(Tensor::zeros([c], device)),
            running_var: frozen(Tensor::ones([c], device)),
            epsilon: self.epsilon,
        }
    }
}

impl FrozenBatchNorm {
    /// `[B, C, H, W]` -> `[B, C, H, W]`.
    pub fn forward(&self, input: Tensor<4>) -> Tensor<4> {
        let [c] = self.weight.dims();
        // `detach` makes the "no gradients" guarantee independent of how the parameters were
        // loaded (a store may hand back trainable parameters).
        let scale = self.weight.val().detach()
            * (self.running_var.val().detach() + self.epsilon)
                .sqrt()
                .recip();
        let shift = self.bias.val().detach() - self.running_mean.val().detach() * scale.clone();
        input * scale.reshape([1, c, 1, 1]) + shift.reshape([1, c, 1, 1])
    }

    /// Number of channels `C`.
    pub fn num_features(&self) -> usize {
        self.weight.dims()[0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn applies_fixed_affine_from_running_stats() {
        let device = Device::flex();
        let mut bn = FrozenBatchNormConfig::new(2).init(&device);
        bn.weight = Param::from_tensor(Tensor::from_floats([2.0, 1.0], &device));
        bn.bias = Param::from_tensor(Tensor::from_floats([0.5, -1.0], &device));
        bn.running_mean = Param::from_tensor(Tensor::from_floats([1.0, 0.0], &device));
        bn.running_var = Param::from_tensor(Tensor::from_floats([4.0 - 1e-5, 1.0 - 1e-5], &device));
        // x: channel 0 = 3, channel 1 = 2 everywhere.
        let x = Tensor::<1>::from_floats([3.0, 3.0, 2.0, 2.0], &device).reshape([1, 2, 1, 2]);
        let y = bn.forward(x).into_data().try_to_vec::<f32>().unwrap();
        // (3 - 1) / 2 * 2 + 0.5 = 2.5 ; (2 - 0) / 1 * 1 - 1 = 1
        let want = [2.5, 2.5, 1.0, 1.0];
        for (a, b) in y.iter().zip(want) {
            assert!((a - b).abs() < 1e-5, "{y:?}");
        }
    }

    #[test]
    fn receives_no_gradients() {
        let device = Device::flex().autodiff();
        let bn = FrozenBatchNormConfig::new(3).init(&device);
        let x = Tensor::<4>::ones([1, 3, 2, 2], &device).require_grad();
        let grads = bn.forward(x.clone()).sum().backward();
        assert!(bn.weight.val().grad(&grads).is_none());
        assert!(bn.running_var.val().grad(&grads).is_none());
        assert!(x.grad(&grads).is_some());
    }
}
