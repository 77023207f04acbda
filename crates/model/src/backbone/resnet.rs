//! ResNet18/34/50 feature extractor (torchvision's architecture, `fc` and `avgpool` removed).
//!
//! Stem: 7x7/2 convolution, frozen batch norm, ReLU, 3x3/2 max pool; then four stages of
//! residual blocks with widths `w, 2w, 4w, 8w` (torchvision: `w = 64`) and strides
//! `1, 2, 2, 2`. Output stride 32, `8w * expansion` channels (512 for ResNet18/34, 2048 for
//! ResNet50).
//!
//! Output stride 16 is DETR's "DC5" variant (torchvision's `replace_stride_with_dilation`
//! on the last stage): the last stage keeps its weights but runs at stride 1, its later
//! blocks' 3x3 convolutions dilated by 2. Four times the tokens, for objects that are small
//! against 32 pixels (the tiny presets' half-resolution tomatoes are 10-35 px). Output
//! stride 8 dilates the last two stages the same way (torchvision's
//! `replace_stride_with_dilation=[False, True, True]`, the segmentation setting): sixteen
//! times the tokens of stride 32.

use burn::module::Module;
use burn::nn::PaddingConfig2d;
use burn::nn::conv::Conv2d;
use burn::nn::pool::{MaxPool2d, MaxPool2dConfig};
use burn::prelude::*;
use serde::{Deserialize, Serialize};

use super::blocks::{BasicBlock, Bottleneck, ResidualBlock, conv};
use super::conv_bn::conv_bn;
use super::max_pool::max_pool;
use crate::frozen_bn::{FrozenBatchNorm, FrozenBatchNormConfig};

/// Which residual block a ResNet stacks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum BlockKind {
    /// Two 3x3 convolutions, expansion 1 (ResNet18/34).
    Basic,
    /// 1x1-3x3-1x1, expansion 4 (ResNet50/101/152).
    Bottleneck,
}

impl BlockKind {
    /// Output channels per unit of stage width.
    pub fn expansion(self) -> usize {
        match self {
            Self::Basic => BasicBlock::EXPANSION,
            Self::Bottleneck => Bottleneck::EXPANSION,
        }
    }
}

/// How a freshly built ResNet's residual branches start. The batch norms here are frozen
/// (DETR's choice, for ImageNet weights whose statistics they carry); at identity
/// statistics, as a network trained from scratch has them, they normalise nothing, so with
/// Kaiming weights everywhere each block adds a branch as large as its input, and the
/// output's scale grows with the block count: at the tiny width, output RMS over input RMS
/// 0.9 for the tiny presets' 4 blocks, 3.3 for ResNet18's 8 and 32 for ResNet34's 16
/// (`residual_init_bounds_the_output`). A tiny-3d with ResNet34's blocks did not learn from
/// that start; it learnt with [`ResidualInit::Zero`] and a backbone learning rate a tenth
/// of the transformer's together, and with neither alone (docs/RESULTS.md, "Backbone
/// depth"). Weights loaded from a checkpoint or from ImageNet replace either start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum ResidualInit {
    /// Every convolution Kaiming-normal (torchvision's default init; every checkpoint
    /// trained before this choice existed).
    Kaiming,
    /// The last convolution of each residual branch at zero, so that each block starts as
    /// its shortcut and the output's scale does not grow with depth. torchvision's
    /// `zero_init_residual` (Goyal et al. 2017) zeroes that branch's batch-norm scale
    /// instead, which a frozen batch norm could never move again; Fixup (Zhang et al.
    /// 2019) zeroes the convolution, as here. The branch learns from the first step: the
    /// zero convolution's gradient is its input times the output's.
    Zero,
}

/// ResNet architecture. `width = 64` with the standard `layers` is torchvision's network;
/// smaller widths and fewer blocks give the CPU-sized "tiny" presets.
#[derive(Config, Debug)]
pub struct ResNetConfig {
    /// Block type.
    pub block: BlockKind,
    /// Blocks per stage (`[2, 2, 2, 2]` ResNet18, `[3, 4, 6, 3]` ResNet34 and ResNet50).
    pub layers: [usize; 4],
    /// Width of the stem and the first stage (torchvision: 64); stage `k` has `width * 2^k`.
    #[config(default = 64)]
    pub width: usize,
    /// Input channels (3 for RGB and for the normalised XYZ image).
    #[config(default = 3)]
    pub in_channels: usize,
    /// 32 (torchvision), 16 (DC5: last stage dilated instead of strided) or 8 (last two
    /// stages dilated).
    #[config(default = 32)]
    pub output_stride: usize,
    /// How the residual branches start ([`ResidualInit`]).
    #[config(default = "ResidualInit::Kaiming")]
    pub residual_init: ResidualInit,
}

impl ResNetConfig {
    /// torchvision `resnet18`.
    pub fn resnet18() -> Self {
        Self::new(BlockKind::Basic, [2, 2, 2, 2])
    }
    /// torchvision `resnet34` (the paper's backbone).
    pub fn resnet34() -> Self {
        Self::new(BlockKind::Basic, [3, 4, 6, 3])
    }
    /// torchvision `resnet50`.
    pub fn resnet50() -> Self {
        Self::new(BlockKind::Bottleneck, [3, 4, 6, 3])
    }
    /// By depth: 18, 34 or 50.
    pub fn from_depth(depth: usize) -> Option<Self> {
        match depth {
            18 => Some(Self::resnet18()),
            34 => Some(Self::resnet34()),
            50 => Some(Self::resnet50()),
            _ => None,
        }
    }

    /// Channels of the output map.
    pub fn out_channels(&self) -> usize {
        self.width * 8 * self.block.expansion()
    }

    /// Kaiming-initialised network (torchvision's init; the residual branches' last
    /// convolutions as `residual_init` says), batch norm at identity statistics.
    pub fn init(&self, device: &Device) -> ResNet {
        let mut in_c = self.width;
        let mut stages: Vec<Vec<ResidualBlock>> = Vec::with_capacity(4);
        // Stages run without their stride and dilated instead, from the last one back:
        // 16 -> stage 3, 8 -> stages 2 and 3.
        let dilated_stages = match self.output_stride {
            16 => 1,
            8 => 2,
            _ => 0,
        };
        // torchvision's bookkeeping: a dilated stage multiplies the running dilation by the
        // stride it drops; its first block keeps the previous dilation, the others get the
        // new one.
        let mut dilation = 1;
        for (stage, &n_blocks) in self.layers.iter().enumerate() {
            let width = self.width << stage;
            let dilated = stage >= 4 - dilated_stages;
            let previous_dilation = dilation;
            let first_stride = if stage == 0 {
                1
            } else if dilated {
                dilation *= 2;
                1
            } else {
                2
            };
            let mut blocks = Vec::with_capacity(n_blocks);
            for b in 0..n_blocks {
                let stride = if b == 0 { first_stride } else { 1 };
                let dilation = if b == 0 { previous_dilation } else { dilation };
                let block = match self.block {
                    BlockKind::Basic => ResidualBlock::Basic(BasicBlock::new(
                        in_c,
                        width,
                        stride,
                        dilation,
                        self.residual_init,
                        device,
                    )),
                    BlockKind::Bottleneck => ResidualBlock::Bottleneck(Bottleneck::new(
                        in_c,
                        width,
                        stride,
                        dilation,
                        self.residual_init,
                        device,
                    )),
                };
                in_c = width * self.block.expansion();
                blocks.push(block);
            }
            stages.push(blocks);
        }
        let mut stages = stages.into_iter();
        let mut next = || stages.next().unwrap_or_default();
        ResNet {
            conv1: conv(self.in_channels, self.width, 7, 2, device),
            bn1: FrozenBatchNormConfig::new(self.width).init(device),
            maxpool: MaxPool2dConfig::new([3, 3])
                .with_strides([2, 2])
                .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
                .init(),
            layer1: next(),
            layer2: next(),
            layer3: next(),
            layer4: next(),
            out_channels: self.out_channels(),
        }
    }
}

/// ResNet trunk. Field names are torchvision's (`conv1`, `bn1`, `layer1`..`layer4`).
#[derive(Module, Debug)]
pub struct ResNet {
    pub conv1: Conv2d,
    pub bn1: FrozenBatchNorm,
    pub maxpool: MaxPool2d,
    pub layer1: Vec<ResidualBlock>,
    pub layer2: Vec<ResidualBlock>,
    pub layer3: Vec<ResidualBlock>,
    pub layer4: Vec<ResidualBlock>,
    /// Channels of the output map.
    pub out_channels: usize,
}

impl ResNet {
    /// `[B, C_in, H, W]` -> `[B, out_channels, ceil(H / s), ceil(W / s)]`, `s` the output
    /// stride (exactly as PyTorch: each stride-2 step maps `n` to `floor((n - 1) / 2) + 1`).
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        self.blocks()
            .fold(self.stem(x), |x, block| block.forward(x))
    }

    /// The stem: 7x7/2 convolution, frozen batch norm, ReLU, 3x3/2 max pooling.
    /// `[B, C_in, H, W]` -> `[B, width, H / 4, W / 4]`.
    pub(crate) fn stem(&self, x: Tensor<4>) -> Tensor<4> {
        let x = conv_bn(&self.conv1, Some(&self.bn1), x, None, true);
        max_pool(&self.maxpool, x)
    }

    /// Every residual block, `layer1` to `layer4`, in the order [`ResNet::forward`] runs
    /// them.
    pub fn blocks(&self) -> impl Iterator<Item = &ResidualBlock> {
        self.layer1
            .iter()
            .chain(&self.layer2)
            .chain(&self.layer3)
            .chain(&self.layer4)
    }

    /// The four stage outputs `[C2, C3, C4, C5]` (after `layer1` .. `layer4`), for networks
    /// that read more than the last map (FairMOT's upsampling neck). `C_k` has
    /// `width * 2^(k-2) * expansion` channels at stride `2^k` (stride 32 for C5 at output
    /// stride 32; dilated stages keep their input's stride). The last one is exactly
    /// [`ResNet::forward`]'s output.
    pub fn forward_stages(&self, x: Tensor<4>) -> [Tensor<4>; 4] {
        let x = self.stem(x);
        let run = |stage: &[ResidualBlock], x: Tensor<4>| {
            stage.iter().fold(x, |x, block| block.forward(x))
        };
        let c2 = run(&self.layer1, x);
        let c3 = run(&self.layer2, c2.clone());
        let c4 = run(&self.layer3, c3.clone());
        let c5 = run(&self.layer4, c4.clone());
        [c2, c3, c4, c5]
    }
}

/// Spatial size after a stride-32 ResNet trunk for an input side of `n` pixels (five
/// stride-2 steps, each `n -> floor((n - 1) / 2) + 1` for the paddings used here).
pub fn output_side(n: usize) -> usize {
    output_side_for_stride(n, 32)
}

/// [`output_side`] for output stride 32, 16 or 8.
pub fn output_side_for_stride(n: usize, output_stride: usize) -> usize {
    let steps = match output_stride {
        16 => 4,
        8 => 3,
        _ => 5,
    };
    let mut n = n;
    for _ in 0..steps {
        n = if n == 0 { 0 } else { (n - 1) / 2 + 1 };
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::pytorch_param_count;

    #[test]
    fn torchvision_parameter_counts_without_fc() {
        // torchvision's totals with fc: resnet18 11_689_512, resnet34 21_797_672, resnet50
        // 25_557_032; fc is 512 * 1000 + 1000 (18/34) and 2048 * 1000 + 1000 (50). Burn
        // initialises parameters lazily, so counting does not allocate the weights.
        let device = Device::flex();
        let cases = [
            (ResNetConfig::resnet18(), 11_689_512 - 513_000),
            (ResNetConfig::resnet34(), 21_797_672 - 513_000),
            (ResNetConfig::resnet50(), 25_557_032 - 2_049_000),
        ];
        for (cfg, want) in cases {
            let net = cfg.init(&device);
            assert_eq!(pytorch_param_count(&net), want, "{cfg:?}");
        }
    }

    /// The stage outputs' shapes, and the last one equal to `forward` (the same ops in
    /// the same order).
    #[test]
    fn stage_outputs_end_with_the_forward_output() {
        let device = Device::flex();
        let net = crate::backend::testing::reseeded(
            ResNetConfig::new(BlockKind::Basic, [1, 1, 1, 1])
                .with_width(8)
                .init(&device),
            3,
        );
        let x = crate::backend::testing::uniform([2, 3, 70, 64], 4, &device);
        let stages = net.forward_stages(x.clone());
        let dims: Vec<[usize; 4]> = stages.iter().map(|t| t.dims()).collect();
        assert_eq!(
            dims,
            [[2, 8, 18, 16], [2, 16, 9, 8], [2, 32, 5, 4], [2, 64, 3, 2]]
        );
        let [_, _, _, c5] = stages;
        assert_eq!(
            crate::loss::matcher::to_f32(c5),
            crate::loss::matcher::to_f32(net.forward(x))
        );
    }

    #[test]
    fn output_stride_32() {
        let device = Device::flex();
        let net = ResNetConfig::new(BlockKind::Basic, [1, 1, 1, 1])
            .with_width(8)
            .init(&device);
        let y = net.forward(Tensor::zeros([2, 3, 70, 64], &device));
        assert_eq!(y.dims(), [2, 64, output_side(70), 2]);
        assert_eq!(output_side(70), 3);
        let net = ResNetConfig::new(BlockKind::Bottleneck, [1, 1, 1, 1])
            .with_width(4)
            .init(&device);
        let y = net.forward(Tensor::zeros([1, 3, 64, 64], &device));
        assert_eq!(y.dims(), [1, 128, 2, 2]);
    }

    #[test]
    fn dc5_halves_the_output_stride_and_keeps_the_weights() {
        let device = Device::flex();
        for block in [BlockKind::Basic, BlockKind::Bottleneck] {
            let cfg = ResNetConfig::new(block, [1, 1, 1, 2]).with_width(4);
            let dc5 = cfg.clone().with_output_stride(16).init(&device);
            let y = dc5.forward(Tensor::zeros([1, 3, 70, 64], &device));
            assert_eq!(
                y.dims(),
                [
                    1,
                    cfg.out_channels(),
                    output_side_for_stride(70, 16),
                    output_side_for_stride(64, 16)
                ]
            );
            assert_eq!(
                (
                    output_side_for_stride(70, 16),
                    output_side_for_stride(64, 16)
                ),
                (5, 4)
            );
            // Same parameter shapes: ImageNet weights load into either.
            assert_eq!(
                pytorch_param_count(&dc5),
                pytorch_param_count(&cfg.init(&device))
            );
        }
    }

    #[test]
    fn output_stride_8_dilates_the_last_two_stages() {
        let device = Device::flex();
        let cfg = ResNetConfig::new(BlockKind::Basic, [1, 1, 2, 2]).with_width(4);
        let os8 = cfg.clone().with_output_stride(8).init(&device);
        let y = os8.forward(Tensor::zeros([1, 3, 70, 64], &device));
        assert_eq!(
            (output_side_for_stride(70, 8), output_side_for_stride(64, 8)),
            (9, 8)
        );
        assert_eq!(y.dims(), [1, cfg.out_channels(), 9, 8]);
        // torchvision's dilations for [False, True, True]: layer3 = (1, 2), layer4 = (2, 4).
        let dilations = |blocks: &[ResidualBlock]| -> Vec<usize> {
            blocks
                .iter()
                .map(|b| match b {
                    ResidualBlock::Basic(b) => b.conv2.dilation[0],
                    ResidualBlock::Bottleneck(b) => b.conv2.dilation[0],
                })
                .collect()
        };
        assert_eq!(dilations(&os8.layer3), vec![1, 2]);
        assert_eq!(dilations(&os8.layer4), vec![2, 4]);
        assert_eq!(
            pytorch_param_count(&os8),
            pytorch_param_count(&cfg.init(&device))
        );
    }

    /// `net` with every convolution kernel that is not constant drawn again from `seed` as
    /// its init draws it (Kaiming-normal, fan-out, gain sqrt(2)), so that the scales below
    /// do not depend on Burn's process-wide RNG; the zeroed kernels stay zero.
    fn kaiming_redrawn(net: ResNet, seed: u64) -> ResNet {
        use burn::module::{ModuleMapper, Param};
        use rand::{RngExt, SeedableRng};
        struct Redraw(rand_chacha::ChaCha8Rng);
        impl ModuleMapper for Redraw {
            fn map_float<const D: usize>(&mut self, p: Param<Tensor<D>>) -> Param<Tensor<D>> {
                let (id, tensor, mapper) = p.consume();
                let values = crate::loss::matcher::to_f32(tensor.clone());
                if D != 4 || values.iter().all(|v| *v == values[0]) {
                    return Param::from_mapped_value(id, tensor, mapper);
                }
                let dims = tensor.dims();
                let std = (2.0 / (dims[0] * dims[2] * dims[3]) as f64).sqrt();
                let fresh: Vec<f32> = (0..values.len())
                    .map(|_| {
                        let u1: f64 = 1.0 - self.0.random::<f64>();
                        let u2: f64 = self.0.random::<f64>();
                        let n = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                        (n * std) as f32
                    })
                    .collect();
                let t = Tensor::from_data(TensorData::new(fresh, dims), &tensor.device());
                Param::from_mapped_value(id, t, mapper)
            }
        }
        net.map(&mut Redraw(rand_chacha::ChaCha8Rng::seed_from_u64(seed)))
    }

    /// Why [`ResidualInit::Zero`] exists: at the tiny width (20) with the tiny presets'
    /// stride 16, the output's RMS over the input's grows with the block count under the
    /// Kaiming init (measured: 0.90, 3.35 and 31.8 for 4, 8 and 16 blocks); with the
    /// branches at zero every block without a projection shortcut is exactly the identity,
    /// and the 16-block network starts below the 4-block Kaiming one (0.21), whose preset
    /// trains.
    #[test]
    fn residual_init_bounds_the_output() {
        let device = Device::flex();
        let x = crate::backend::testing::signed([1, 3, 96, 96], 3, &device);
        let rms = |t: Tensor<4>| {
            let v = crate::loss::matcher::to_f32(t);
            (v.iter().map(|a| (a * a) as f64).sum::<f64>() / v.len() as f64).sqrt()
        };
        let x_rms = rms(x.clone());
        let net = |layers: [usize; 4], init: ResidualInit| {
            let cfg = ResNetConfig::new(BlockKind::Basic, layers)
                .with_width(20)
                .with_output_stride(16)
                .with_residual_init(init);
            kaiming_redrawn(cfg.init(&device), 11)
        };
        let depths = [[1, 1, 1, 1], [2, 2, 2, 2], [3, 4, 6, 3]];
        let kaiming = depths.map(|l| rms(net(l, ResidualInit::Kaiming).forward(x.clone())) / x_rms);
        let deep = net([3, 4, 6, 3], ResidualInit::Zero);
        let zero = rms(deep.forward(x.clone())) / x_rms;
        eprintln!(
            "output RMS / input RMS, 4 / 8 / 16 blocks: Kaiming {kaiming:?}, zero (16) {zero}"
        );
        assert!(kaiming[2] > 8.0 * kaiming[0], "{kaiming:?}");
        assert!(kaiming[1] > 2.0 * kaiming[0], "{kaiming:?}");
        assert!(zero < kaiming[0], "zero {zero}, Kaiming {kaiming:?}");
        // Block by block: the stem's output is non-negative (ReLU), so an identity block
        // (shortcut + ReLU of a zero branch) passes it on unchanged.
        let mut h = deep.stem(x.clone());
        for block in deep.blocks() {
            let ResidualBlock::Basic(b) = block else {
                panic!("a basic block")
            };
            let out = block.forward(h.clone());
            if b.downsample.is_none() {
                let (a, o) = (
                    crate::loss::matcher::to_f32(h.clone()),
                    crate::loss::matcher::to_f32(out.clone()),
                );
                assert_eq!(a, o, "an identity block changed its input");
            }
            h = out;
        }
        // The zero goes into each branch's last convolution only (the others, and the
        // shortcut, stay Kaiming, so the branch's input, and with it the zero kernel's
        // gradient, is not zero).
        let first_block = |kind: BlockKind| {
            let net = ResNetConfig::new(kind, [1, 1, 1, 1])
                .with_width(4)
                .with_residual_init(ResidualInit::Zero)
                .init(&device);
            net.layer1.into_iter().next().expect("one block")
        };
        let zero = |conv: &Conv2d| {
            let w = crate::loss::matcher::to_f32(conv.weight.val());
            w.iter().all(|v| *v == 0.0)
        };
        let ResidualBlock::Basic(b) = first_block(BlockKind::Basic) else {
            panic!("a basic block")
        };
        assert!(zero(&b.conv2) && !zero(&b.conv1));
        let ResidualBlock::Bottleneck(b) = first_block(BlockKind::Bottleneck) else {
            panic!("a bottleneck block")
        };
        assert!(zero(&b.conv3) && !zero(&b.conv2) && !zero(&b.conv1));
    }
}
