//! ResNet residual blocks (He et al. 2016), torchvision layout.
//!
//! Field names follow torchvision (`conv1`, `bn1`, ..., `downsample`) so that ImageNet
//! checkpoints map onto them by name; torchvision's `downsample.0` / `downsample.1`
//! (an `nn.Sequential`) become [`Downsample::conv`] / [`Downsample::bn`] (see
//! [`crate::import`]).

use burn::module::Module;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{Initializer, PaddingConfig2d};
use burn::prelude::*;

use super::conv_bn::conv_bn;
use super::resnet::ResidualInit;
use crate::frozen_bn::{FrozenBatchNorm, FrozenBatchNormConfig};

/// torchvision's ResNet init: `kaiming_normal_(mode="fan_out", nonlinearity="relu")`.
pub(crate) fn kaiming_fan_out() -> Initializer {
    Initializer::KaimingNormal {
        gain: std::f64::consts::SQRT_2,
        fan_out_only: true,
    }
}

/// A bias-free `k x k` convolution with "same"-style symmetric padding `k / 2`.
pub(crate) fn conv(in_c: usize, out_c: usize, k: usize, stride: usize, device: &Device) -> Conv2d {
    dilated_conv(in_c, out_c, k, stride, 1, device)
}

/// [`conv`] with dilation `d` (padding `d * (k / 2)` keeps the "same" size).
pub(crate) fn dilated_conv(
    in_c: usize,
    out_c: usize,
    k: usize,
    stride: usize,
    dilation: usize,
    device: &Device,
) -> Conv2d {
    initialised_conv(in_c, out_c, k, stride, dilation, kaiming_fan_out(), device)
}

/// The last convolution of a residual branch: Kaiming as every other, or zero
/// ([`ResidualInit`]).
fn branch_end_conv(
    in_c: usize,
    out_c: usize,
    k: usize,
    dilation: usize,
    init: ResidualInit,
    device: &Device,
) -> Conv2d {
    let initializer = match init {
        ResidualInit::Kaiming => kaiming_fan_out(),
        ResidualInit::Zero => Initializer::Zeros,
    };
    initialised_conv(in_c, out_c, k, 1, dilation, initializer, device)
}

fn initialised_conv(
    in_c: usize,
    out_c: usize,
    k: usize,
    stride: usize,
    dilation: usize,
    initializer: Initializer,
    device: &Device,
) -> Conv2d {
    let p = dilation * (k / 2);
    Conv2dConfig::new([in_c, out_c], [k, k])
        .with_stride([stride, stride])
        .with_dilation([dilation, dilation])
        .with_padding(PaddingConfig2d::Explicit(p, p, p, p))
        .with_bias(false)
        .with_initializer(initializer)
        .init(device)
}

fn bn(c: usize, device: &Device) -> FrozenBatchNorm {
    FrozenBatchNormConfig::new(c).init(device)
}

/// Projection shortcut: 1x1 convolution (with the block's stride) + frozen batch norm.
#[derive(Module, Debug)]
pub struct Downsample {
    /// torchvision `downsample.0`.
    pub conv: Conv2d,
    /// torchvision `downsample.1`.
    pub bn: FrozenBatchNorm,
}

impl Downsample {
    fn new(in_c: usize, out_c: usize, stride: usize, device: &Device) -> Self {
        Self {
            conv: conv(in_c, out_c, 1, stride, device),
            bn: bn(out_c, device),
        }
    }

    /// `[B, C_in, H, W]` -> `[B, C_out, H / stride, W / stride]`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        conv_bn(&self.conv, Some(&self.bn), x, None, false)
    }
}

/// Two 3x3 convolutions (ResNet18/34). Expansion 1.
#[derive(Module, Debug)]
pub struct BasicBlock {
    pub conv1: Conv2d,
    pub bn1: FrozenBatchNorm,
    pub conv2: Conv2d,
    pub bn2: FrozenBatchNorm,
    pub downsample: Option<Downsample>,
}

impl BasicBlock {
    /// Output channels per unit of block width.
    pub const EXPANSION: usize = 1;

    /// `in_c` -> `width` channels; the stride sits on the first 3x3 convolution, the
    /// dilation (1, or 2 in a DC5 last stage) on both 3x3 convolutions; `init` says how
    /// `conv2` starts.
    pub fn new(
        in_c: usize,
        width: usize,
        stride: usize,
        dilation: usize,
        init: ResidualInit,
        device: &Device,
    ) -> Self {
        let out_c = width * Self::EXPANSION;
        let downsample =
            (stride != 1 || in_c != out_c).then(|| Downsample::new(in_c, out_c, stride, device));
        Self {
            conv1: dilated_conv(in_c, width, 3, stride, dilation, device),
            bn1: bn(width, device),
            conv2: branch_end_conv(width, width, 3, dilation, init, device),
            bn2: bn(width, device),
            downsample,
        }
    }

    /// `[B, C_in, H, W]` -> `[B, width, H / stride, W / stride]`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let identity = match &self.downsample {
            Some(d) => d.forward(x.clone()),
            None => x.clone(),
        };
        let out = conv_bn(&self.conv1, Some(&self.bn1), x, None, true);
        conv_bn(&self.conv2, Some(&self.bn2), out, Some(identity), true)
    }
}

/// 1x1 reduce, 3x3, 1x1 expand (ResNet50+), torchvision's "ResNet V1.5" with the stride on
/// the 3x3 convolution. Expansion 4.
#[derive(Module, Debug)]
pub struct Bottleneck {
    pub conv1: Conv2d,
    pub bn1: FrozenBatchNorm,
    pub conv2: Conv2d,
    pub bn2: FrozenBatchNorm,
    pub conv3: Conv2d,
    pub bn3: FrozenBatchNorm,
    pub downsample: Option<Downsample>,
}

impl Bottleneck {
    /// Output channels per unit of block width.
    pub const EXPANSION: usize = 4;

    /// `in_c` -> `4 * width` channels; stride and dilation sit on the 3x3 convolution;
    /// `init` says how `conv3` starts.
    pub fn new(
        in_c: usize,
        width: usize,
        stride: usize,
        dilation: usize,
        init: ResidualInit,
        device: &Device,
    ) -> Self {
        let out_c = width * Self::EXPANSION;
        let downsample =
            (stride != 1 || in_c != out_c).then(|| Downsample::new(in_c, out_c, stride, device));
        Self {
            conv1: conv(in_c, width, 1, 1, device),
            bn1: bn(width, device),
            conv2: dilated_conv(width, width, 3, stride, dilation, device),
            bn2: bn(width, device),
            conv3: branch_end_conv(width, out_c, 1, 1, init, device),
            bn3: bn(out_c, device),
            downsample,
        }
    }

    /// `[B, C_in, H, W]` -> `[B, 4 * width, H / stride, W / stride]`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let identity = match &self.downsample {
            Some(d) => d.forward(x.clone()),
            None => x.clone(),
        };
        let out = conv_bn(&self.conv1, Some(&self.bn1), x, None, true);
        let out = conv_bn(&self.conv2, Some(&self.bn2), out, None, true);
        conv_bn(&self.conv3, Some(&self.bn3), out, Some(identity), true)
    }
}

/// One residual block of either kind. The variant name is a path segment in Burn's module
/// tree (`layer1.0.Basic.conv1.weight`); the importer skips it.
#[derive(Module, Debug)]
pub enum ResidualBlock {
    Basic(BasicBlock),
    Bottleneck(Bottleneck),
}

impl ResidualBlock {
    /// `[B, C_in, H, W]` -> `[B, C_out, H / stride, W / stride]`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        match self {
            Self::Basic(b) => b.forward(x),
            Self::Bottleneck(b) => b.forward(x),
        }
    }
}
