//! FairMOT's configuration and its presets.
//!
//! | preset         | backbone                 | neck (stride 16, 8, 4) | head width | re-ID |
//! |----------------|--------------------------|------------------------|------------|-------|
//! | `fairmot-34`   | ResNet34 (width 64)      | 256, 128, 64           | 256        | 128   |
//! | `fairmot-tiny` | ResNet-10/20 (`[1, 1, 1, 1]`, width 20) | 80, 40, 20 | 32      | 128   |
//!
//! `fairmot-34` is FairMOT's ResNet34 network (`--arch resfpndcn_34`, `head_conv` 256,
//! `reid_dim` 128) with plain instead of deformable convolutions ([`super::neck`]).
//!
//! **Tiny.** The tiny MOT-DETR presets' backbone (ResNet18's layout with one block per
//! stage at width 20; why 20 and not 16: `crate::config`, "Tiny"), so that the two tiny
//! rows of the tables differ in the detector, not in the backbone. Its output stride is 32,
//! not the MOT-DETR presets' 16 (DC5): the neck takes the map back to stride 4 anyway, and
//! its three upsampling stages pair with the strides of C4, C3 and C2. The neck keeps
//! FairMOT's ratio of neck to backbone widths (`4w, 2w, w`); the heads are 32 wide instead
//! of 256 because at stride 4 they are most of the network's work (four 3x3 convolutions
//! over `H / 4 x W / 4` cells). The re-ID embedding stays 128-D, tiny-2d's `reid_dim`, so
//! that the embedding comparison between the two tiny trackers is not also one of widths;
//! its cost is one 1x1 convolution.

use burn::module::{Module, ModuleVisitor, Param};
use burn::nn::LinearConfig;
use burn::prelude::*;

use super::FairMot;
use super::heads::{FairMotHeadsConfig, Head};
use super::neck::UpsampleNeckConfig;
use crate::backbone::{BlockKind, ResNetConfig};
use crate::error::ModelError;
use crate::motdetr::TaskUncertainty;

/// Names accepted by [`FairMotConfig::preset`].
pub const FAIRMOT_PRESETS: [&str; 2] = ["fairmot-34", "fairmot-tiny"];

/// Initial bias of the heatmap's last convolution (CenterNet, FairMOT): `sigmoid(-2.19)`
/// is 0.1, so that the focal loss of the many background cells does not swamp the first
/// steps.
pub const HEATMAP_BIAS_INIT: f64 = -2.19;

/// Standard deviation of the size, offset and re-ID heads' initial weights (FairMOT's
/// `fill_fc_weights`; their biases start at 0).
pub const REGRESSION_HEAD_STD: f64 = 0.001;

/// Everything needed to build a [`FairMot`].
#[derive(Config, Debug)]
pub struct FairMotConfig {
    /// Backbone (output stride 32: the neck upsamples from C5 through C4, C3 and C2).
    pub backbone: ResNetConfig,
    /// Output channels of the neck's three upsampling stages, at strides 16, 8 and 4
    /// (FairMOT: 256, 128, 64). The last one is what the heads read.
    pub neck_channels: [usize; 3],
    /// Hidden width of every head (FairMOT's `head_conv`: 256).
    pub head_width: usize,
    /// Re-ID embedding width (FairMOT: 128).
    #[config(default = 128)]
    pub reid_dim: usize,
    /// Identities of the training set (size of the ID classifier; FairMOT's `nID`).
    #[config(default = 1000)]
    pub num_ids: usize,
    /// Initial `s_det` of the uncertainty weighting (FairMOT: -1.85).
    #[config(default = -1.85)]
    pub s_det_init: f64,
    /// Initial `s_id` of the uncertainty weighting (FairMOT: -1.05).
    #[config(default = -1.05)]
    pub s_id_init: f64,
}

impl FairMotConfig {
    /// A named preset (see the module docs for the table).
    pub fn preset(name: &str) -> Result<Self, ModelError> {
        match name {
            "fairmot-34" => Ok(Self::new(ResNetConfig::resnet34(), [256, 128, 64], 256)),
            "fairmot-tiny" => {
                let width = 20;
                Ok(Self::new(
                    ResNetConfig::new(BlockKind::Basic, [1, 1, 1, 1]).with_width(width),
                    [4 * width, 2 * width, width],
                    32,
                ))
            }
            _ => Err(ModelError::UnknownPreset {
                name: name.to_string(),
                known: FAIRMOT_PRESETS.join(", "),
            }),
        }
    }

    /// Channels of the backbone's stage outputs C2, C3, C4, C5.
    pub fn stage_channels(&self) -> [usize; 4] {
        let e = self.backbone.block.expansion();
        let w = self.backbone.width;
        [w * e, 2 * w * e, 4 * w * e, 8 * w * e]
    }

    /// `emb_scale = sqrt(2) * ln(num_ids - 1)`, FairMOT's scale of the normalised embedding
    /// before the ID classifier (a softmax over `num_ids` classes needs logits of about that
    /// size to reach a confident prediction).
    pub fn emb_scale(&self) -> f64 {
        std::f64::consts::SQRT_2 * ((self.num_ids as f64) - 1.0).ln()
    }

    /// Checks the sizes that Burn would otherwise reject with a panic.
    pub fn validate(&self) -> Result<(), ModelError> {
        let bad = |field, message: String| Err(ModelError::Config { field, message });
        if self.backbone.output_stride != 32 {
            return bad(
                "backbone.output_stride",
                format!(
                    "{} is not 32 (the neck upsamples C5 through the strides of C4, C3, C2)",
                    self.backbone.output_stride
                ),
            );
        }
        if self.backbone.width == 0 || self.backbone.layers.contains(&0) {
            return bad(
                "backbone",
                "every stage needs a positive width and at least one block".into(),
            );
        }
        if self.neck_channels.contains(&0) || self.head_width == 0 || self.reid_dim == 0 {
            return bad(
                "neck_channels/head_width/reid_dim",
                "must be positive".into(),
            );
        }
        if self.num_ids < 3 {
            return bad(
                "num_ids",
                format!(
                    "{} < 3: emb_scale = sqrt(2) ln(num_ids - 1) must be positive",
                    self.num_ids
                ),
            );
        }
        Ok(())
    }

    /// Builds the network: backbone and neck Kaiming-initialised as in FairMOT (no
    /// pre-trained weights; see [`FairMot::load_torchvision_backbone`]), the upsampling
    /// kernels bilinear, the heads as [`HEATMAP_BIAS_INIT`] and [`REGRESSION_HEAD_STD`]
    /// say. Call [`FairMotConfig::validate`] first for a readable error instead of a Burn
    /// panic.
    ///
    /// Every weight is drawn here, in the module's field order, not lazily at its first use
    /// (see [`crate::MotDetrConfig::init`] for why).
    pub fn init(&self, device: &Device) -> FairMot {
        let mut model = self.init_lazy(device);
        struct Draw;
        impl ModuleVisitor for Draw {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                let _ = param.val();
            }
        }
        model.visit(&mut Draw);
        self.after_draw(&mut model, device, None);
        model
    }

    /// [`FairMotConfig::init`] with every random weight drawn from `seed` instead of the
    /// backend's process-wide RNG ([`crate::backend::testing::reseeded`], then the heads'
    /// N(0, 0.001) weights from the same seed): the same network on every run, whatever
    /// the tests beside it draw.
    #[cfg(test)]
    pub(crate) fn init_seeded(&self, device: &Device, seed: u64) -> FairMot {
        let mut model = crate::backend::testing::reseeded(self.init(device), seed);
        self.after_draw(&mut model, device, Some(seed));
        model
    }

    /// The network with Burn's lazy parameters, nothing drawn yet (parameter counts read
    /// their shapes without allocating them).
    pub(crate) fn init_lazy(&self, device: &Device) -> FairMot {
        let neck = UpsampleNeckConfig::new(self.stage_channels(), self.neck_channels);
        FairMot {
            backbone: self.backbone.init(device),
            neck: neck.init(device),
            heads: FairMotHeadsConfig::new(self.neck_channels[2], self.head_width, self.reid_dim)
                .init(device),
            // nn.Linear's default init, as FairMOT's classifier.
            id_classifier: LinearConfig::new(self.reid_dim, self.num_ids).init(device),
            uncertainty: TaskUncertainty::new(self.s_det_init, self.s_id_init, device),
        }
    }

    /// The deterministic parts of the initial network, set after the random draw (so that
    /// the draw is the same with and without them): bilinear upsampling kernels with zero
    /// bias, the heatmap bias, the regression heads' zero biases; with `seed`, also the
    /// regression heads' N(0, 0.001) weights, which [`crate::backend::testing::reseeded`]
    /// redrew as Kaiming-uniform.
    fn after_draw(&self, model: &mut FairMot, device: &Device, seed: Option<u64>) {
        for stage in &mut model.neck.stages {
            let [c_in, c_out, k, _] = stage.up.weight.val().dims();
            stage.up.weight = param(
                bilinear_kernels(c_in, c_out, k),
                [c_in, c_out, k, k],
                device,
            );
            if let Some(b) = &mut stage.up.bias {
                *b = param(vec![0.0; c_out], [c_out], device);
            }
        }
        if let Some(b) = &mut model.heads.heatmap.out.bias {
            *b = param(vec![HEATMAP_BIAS_INIT as f32], [1], device);
        }
        let mut rng = seed.map(|s| {
            use rand::SeedableRng;
            rand_chacha::ChaCha8Rng::seed_from_u64(crate::input::batcher::stream_seed(&[s, 0xfa1]))
        });
        let heads = &mut model.heads;
        for head in [&mut heads.size, &mut heads.offset, &mut heads.embedding] {
            regression_init(head, rng.as_mut(), device);
        }
    }
}

/// FairMOT's `fill_fc_weights` on a regression head: both convolutions' biases 0 and, with
/// an RNG, their weights N(0, [`REGRESSION_HEAD_STD`]) from it (without one they were drawn
/// so by [`super::heads::FairMotHeadsConfig::init`]).
fn regression_init(head: &mut Head, rng: Option<&mut rand_chacha::ChaCha8Rng>, device: &Device) {
    let mut rng = rng;
    for conv in [&mut head.conv, &mut head.out] {
        let dims = conv.weight.val().dims();
        if let Some(rng) = rng.as_deref_mut() {
            let n = dims.iter().product();
            let values = (0..n)
                .map(|_| (normal(rng) * REGRESSION_HEAD_STD) as f32)
                .collect();
            conv.weight = param(values, dims, device);
        }
        if let Some(b) = &mut conv.bias {
            *b = param(vec![0.0; dims[0]], [dims[0]], device);
        }
    }
}

/// A fresh trainable parameter holding `values` (a leaf on autodiff devices).
fn param<const D: usize>(values: Vec<f32>, shape: [usize; D], device: &Device) -> Param<Tensor<D>> {
    Param::from_tensor(Tensor::from_data(TensorData::new(values, shape), device))
}

/// `[c_in, c_out, k, k]` transposed-convolution weights that upsample each channel
/// bilinearly on its own (channel `i` to channel `i`, zero across channels): FairMOT's and
/// CenterNet's `fill_up_weights` kernel, `(1 - |i / f - c|) (1 - |j / f - c|)` with
/// `f = ceil(k / 2)`, `c = (2f - 1 - f mod 2) / 2f`. (FairMOT's ResNet network writes it
/// into output channel 0 of every input channel of a full transposed convolution, which
/// copies CenterNet's depthwise version without its `groups`; on the diagonal, the stage
/// starts as the bilinear upsampling the kernel was made for.)
pub fn bilinear_kernels(c_in: usize, c_out: usize, k: usize) -> Vec<f32> {
    let f = k.div_ceil(2) as f64;
    let c = (2.0 * f - 1.0 - (f % 2.0)) / (2.0 * f);
    let tap = |i: usize| 1.0 - (i as f64 / f - c).abs();
    let mut w = vec![0f32; c_in * c_out * k * k];
    for ch in 0..c_in.min(c_out) {
        let base = (ch * c_out + ch) * k * k;
        for i in 0..k {
            for j in 0..k {
                w[base + i * k + j] = (tap(i) * tap(j)) as f32;
            }
        }
    }
    w
}

/// One N(0, 1) value (Box-Muller).
fn normal(rng: &mut rand_chacha::ChaCha8Rng) -> f64 {
    use rand::RngExt;
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::loss::matcher::to_f32;

    #[test]
    fn presets_are_valid_and_round_trip_through_json() {
        for name in FAIRMOT_PRESETS {
            let cfg = FairMotConfig::preset(name).unwrap();
            cfg.validate().unwrap();
            let json = serde_json::to_string(&cfg).unwrap();
            let back: FairMotConfig = serde_json::from_str(&json).unwrap();
            assert_eq!(serde_json::to_string(&back).unwrap(), json, "{name}");
        }
        let e = FairMotConfig::preset("fairmot-50").unwrap_err().to_string();
        assert!(e.contains("fairmot-34, fairmot-tiny"), "{e}");
        let cfg = FairMotConfig::preset("fairmot-34").unwrap();
        assert_eq!(cfg.stage_channels(), [64, 128, 256, 512]);
        assert_eq!((cfg.head_width, cfg.reid_dim), (256, 128));
    }

    #[test]
    fn validation_names_the_field() {
        let field = |cfg: FairMotConfig| match cfg.validate() {
            Err(ModelError::Config { field, .. }) => field,
            other => panic!("{other:?}"),
        };
        let tiny = || FairMotConfig::preset("fairmot-tiny").unwrap();
        let mut dc5 = tiny();
        dc5.backbone.output_stride = 16;
        assert_eq!(field(dc5), "backbone.output_stride");
        assert_eq!(field(tiny().with_num_ids(2)), "num_ids");
        assert_eq!(
            field(FairMotConfig {
                head_width: 0,
                ..tiny()
            }),
            "neck_channels/head_width/reid_dim"
        );
    }

    /// `emb_scale` for FairMOT's MOT17 identity count and by hand.
    #[test]
    fn emb_scale_is_sqrt2_log_of_n_minus_1() {
        let cfg = FairMotConfig::preset("fairmot-tiny")
            .unwrap()
            .with_num_ids(101);
        assert!((cfg.emb_scale() - 2f64.sqrt() * 100f64.ln()).abs() < 1e-12);
    }

    /// The kernel for k = 4 (FairMOT's deconvolutions): `f = 2`, `c = 0.75`, taps
    /// 0.25, 0.75, 0.75, 0.25; on the diagonal only.
    #[test]
    fn bilinear_kernel_for_4x4() {
        let w = bilinear_kernels(2, 2, 4);
        let taps = [0.25f32, 0.75, 0.75, 0.25];
        for i in 0..4 {
            for j in 0..4 {
                assert_eq!(w[i * 4 + j], taps[i] * taps[j]);
                assert_eq!(w[(2 + 1) * 16 + i * 4 + j], taps[i] * taps[j]);
                assert_eq!(w[16 + i * 4 + j], 0.0);
            }
        }
    }

    /// The seeded network is the same on every call, its constants are FairMOT's, and the
    /// regression heads' weights are N(0, 0.001).
    #[test]
    fn seeded_init_is_deterministic_with_fairmots_constants() {
        let device = Device::flex();
        let cfg = FairMotConfig::preset("fairmot-tiny")
            .unwrap()
            .with_num_ids(5);
        let a = cfg.init_seeded(&device, 3);
        let b = cfg.init_seeded(&device, 3);
        let w = |m: &FairMot| to_f32(m.heads.embedding.conv.weight.val());
        assert_eq!(w(&a), w(&b));
        assert_eq!(
            to_f32(a.neck.stages[0].reduce.weight.val()),
            to_f32(b.neck.stages[0].reduce.weight.val())
        );
        assert_ne!(w(&a), w(&cfg.init_seeded(&device, 4)));
        let e = w(&a);
        let std = (e.iter().map(|v| v * v).sum::<f32>() / e.len() as f32).sqrt();
        assert!((0.0008..0.0012).contains(&std), "{std}");
        assert_eq!(
            to_f32(a.heads.heatmap.out.bias.clone().unwrap().val()),
            [-2.19]
        );
        assert!(
            to_f32(a.heads.size.out.bias.clone().unwrap().val())
                .iter()
                .all(|v| *v == 0.0)
        );
        let up = to_f32(a.neck.stages[2].up.weight.val());
        let [c_in, c_out, k, _] = a.neck.stages[2].up.weight.val().dims();
        assert_eq!(up, bilinear_kernels(c_in, c_out, k));
        assert_eq!(to_f32(a.uncertainty.s_det.val()), [-1.85]);
        assert_eq!(to_f32(a.uncertainty.s_id.val()), [-1.05]);
        // Trainable on an autodiff device.
        let ad = cfg.init_seeded(&device.clone().autodiff(), 3);
        assert!(ad.heads.heatmap.out.bias.unwrap().val().is_require_grad());
        assert!(ad.neck.stages[0].up.weight.val().is_require_grad());
    }
}
