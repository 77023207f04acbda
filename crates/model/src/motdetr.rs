//! The MOT-DETR network: backbone(s) -> 1x1 projection(s) -> sine positions -> transformer ->
//! heads.
//!
//! ```text
//! rgb [B, 3, H, W] -> ResNet -> [B, 512, h, w] -> 1x1 conv -> [B, C, h, w] --+
//! xyz [B, 3, H, W] -> ResNet -> [B, 512, h, w] -> 1x1 conv -> [B, C, h, w] --+-> concat [B, 2C, h, w]
//!   (2D variant: one branch, 1x1 conv to 2C)
//! flatten -> [B, h*w, 2C] + sine positions -> encoder -> memory
//! queries [N, 2C] -> decoder(memory) -> [B, N, 2C] -> class / box / re-ID (/ ID) heads
//!   (with `QuerySource::Selected*`, the queries start at the encoder tokens an objectness
//!   head picks, and box centres are offsets from those tokens)
//! ```
//! `h = ceil(H / s)`, `w = ceil(W / s)` for the backbone's output stride `s` (32, or 16 with DC5).

use burn::module::{Module, Param};
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{Initializer, Linear, LinearConfig};
use burn::prelude::*;

use crate::backbone::ResNet;
use crate::config::{InputKind, MotDetrConfig, QuerySource};
use crate::heads::{HeadOutputs, Heads, HeadsConfig};
use crate::position::SinePositionConfig;
use crate::query_selection::{TokenContent, best_tokens, gather_tokens, token_references};
use crate::transformer::Transformer;

/// FairMOT's learnable task weights `s_det`, `s_id` (log-variances).
#[derive(Module, Debug)]
pub struct TaskUncertainty {
    /// `[1]`
    pub s_det: Param<Tensor<1>>,
    /// `[1]`
    pub s_id: Param<Tensor<1>>,
}

impl TaskUncertainty {
    /// Both weights at their initial values (`[1]` each, trainable).
    pub fn new(s_det: f64, s_id: f64, device: &Device) -> Self {
        Self {
            s_det: Initializer::Constant { value: s_det }.init([1], device),
            s_id: Initializer::Constant { value: s_id }.init([1], device),
        }
    }
}

/// The network. Build it with [`MotDetrConfig::init`].
#[derive(Module, Debug)]
pub struct MotDetr {
    pub rgb_backbone: ResNet,
    /// Present in the 3D variant only.
    pub xyz_backbone: Option<ResNet>,
    /// 1x1 conv `512 -> C` (3D) or `512 -> 2C` (2D).
    pub rgb_proj: Conv2d,
    /// 1x1 conv `512 -> C` (3D only).
    pub xyz_proj: Option<Conv2d>,
    pub transformer: Transformer,
    /// `[N, 2C]` learnable object queries, the decoder's input.
    pub queries: Param<Tensor<2>>,
    pub heads: Heads,
    pub uncertainty: TaskUncertainty,
    /// `2C`.
    pub d_model: usize,
    /// Whether every decoder layer gets heads (auxiliary losses).
    pub aux_loss: bool,
    /// `d -> 1` objectness of every encoder token, with selected queries only
    /// ([`QuerySource::Selected`], [`QuerySource::SelectedWithContent`]).
    pub objectness: Option<Linear>,
    /// The selected tokens' share of the query content, with
    /// [`QuerySource::SelectedWithContent`] only.
    pub token_content: Option<TokenContent>,
}

/// Network outputs for a batch.
#[derive(Debug, Clone)]
pub struct MotDetrOutput {
    /// `[B, N, classes + 1]` class logits of the last decoder layer, background last.
    pub logits: Tensor<3>,
    /// `[B, N, 4]` normalised `(cx, cy, w, h)` of the last layer.
    pub boxes: Tensor<3>,
    /// `[B, N, reid_dim]` re-ID embeddings.
    pub embeddings: Tensor<3>,
    /// `[B, N, num_ids]` identity logits (training only).
    pub id_logits: Tensor<3>,
    /// Class and box predictions of the earlier decoder layers (empty without `aux_loss`).
    pub aux: Vec<HeadOutputs>,
    /// `[B, h * w]` objectness logits of the encoder tokens (with selected queries).
    pub objectness: Option<Tensor<2>>,
    /// `[h, w]`, the token grid.
    pub token_grid: [usize; 2],
}

impl MotDetrConfig {
    /// Builds the network with Kaiming-initialised backbones (no pre-trained weights; see
    /// [`crate::import`] for ImageNet weights). Call [`MotDetrConfig::validate`] first for a
    /// readable error instead of a Burn panic on inconsistent sizes.
    ///
    /// The weights are drawn here, from the device's RNG in the module's field order. Burn's
    /// initialisers are lazy (a parameter is drawn at its first use), which would make the
    /// weights depend on the order in which a forward pass first touches them and on
    /// whatever reseeded the RNG before it (the training loop reseeds before every step), so
    /// an unrelated change to `forward` would change a seed's initial network.
    pub fn init(&self, device: &Device) -> MotDetr {
        let mut model = self.init_lazy(device);
        struct Draw;
        impl burn::module::ModuleVisitor for Draw {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                let _ = param.val();
            }
        }
        model.visit(&mut Draw);
        self.after_draw(&mut model, device);
        model
    }

    /// [`MotDetrConfig::init`] with every random weight drawn from `seed` instead of the
    /// backend's process-wide RNG ([`crate::backend::testing::reseeded`]): the same network
    /// on every run, whatever the tests beside it draw.
    #[cfg(test)]
    pub(crate) fn init_seeded(&self, device: &Device, seed: u64) -> MotDetr {
        let mut model = crate::backend::testing::reseeded(self.init(device), seed);
        self.after_draw(&mut model, device);
        model
    }

    /// The parts of the initial network set after the random draw.
    fn after_draw(&self, model: &mut MotDetr, device: &Device) {
        if let Some(p) = self.box_size_init {
            // After the draw, so the other weights are the same with and without it.
            let last = model.heads.bbox.layers.last_mut().expect("box MLP layers");
            if let Some(bias) = last.bias.take() {
                // Rebuilt from data, so the bias stays a leaf parameter on autodiff devices.
                let mut values = crate::loss::matcher::to_f32(bias.val());
                let logit = (p / (1.0 - p)).ln() as f32;
                values[2] = logit;
                values[3] = logit;
                let bias = Tensor::<1>::from_data(TensorData::new(values, [4]), device);
                last.bias = Some(Param::from_tensor(bias));
            }
        }
    }

    fn init_lazy(&self, device: &Device) -> MotDetr {
        let c = self.fusion_channels;
        let feat = self.backbone.out_channels();
        let proj = |out: usize| {
            // DETR's `input_proj` is a plain nn.Conv2d with bias (PyTorch default init).
            Conv2dConfig::new([feat, out], [1, 1]).init(device)
        };
        let (xyz_backbone, xyz_proj, rgb_out) = match self.input {
            InputKind::RgbXyz => (Some(self.backbone.init(device)), Some(proj(c)), c),
            InputKind::Rgb => (None, None, 2 * c),
        };
        let d = self.d_model();
        MotDetr {
            rgb_backbone: self.backbone.init(device),
            xyz_backbone,
            rgb_proj: proj(rgb_out),
            xyz_proj,
            transformer: self.transformer().init(device),
            // nn.Embedding's N(0, 1).
            queries: Initializer::Normal {
                mean: 0.0,
                std: 1.0,
            }
            .init([self.num_queries, d], device),
            heads: HeadsConfig::new(d, self.num_classes, self.reid_dim, self.num_ids).init(device),
            uncertainty: TaskUncertainty::new(self.s_det_init, self.s_id_init, device),
            d_model: d,
            aux_loss: self.aux_loss,
            objectness: (self.queries != QuerySource::Learned)
                .then(|| LinearConfig::new(d, 1).init(device)),
            token_content: (self.queries == QuerySource::SelectedWithContent)
                .then(|| TokenContent::new(d, device)),
        }
    }
}

impl MotDetr {
    /// Whether the network reads an XYZ image.
    pub fn is_3d(&self) -> bool {
        self.xyz_backbone.is_some()
    }

    /// Fused image tokens before the positional encoding: `[B, 2C, h, w]`.
    ///
    /// `xyz` is required for the 3D variant and ignored by the 2D one. Shapes are the
    /// caller's responsibility here (the [`crate::Detector`] checks them).
    pub fn features(&self, rgb: Tensor<4>, xyz: Option<Tensor<4>>) -> Tensor<4> {
        let rgb_branch = |rgb| self.rgb_proj.forward(self.rgb_backbone.forward(rgb));
        match (&self.xyz_backbone, &self.xyz_proj, xyz) {
            (Some(bb), Some(proj), Some(xyz)) => {
                let xyz_branch = |xyz| proj.forward(bb.forward(xyz));
                let device = rgb.device();
                // burn-flex runs part of every convolution on one thread (the NHWC copy of
                // the input, the weight reordering), so on a CPU the two independent
                // backbones run side by side and fill the other cores meanwhile; results are
                // the same, each branch computes exactly what it would alone. Not under
                // autodiff: the recorded graph's node numbering would then depend on thread
                // timing, and that training stays bit-reproducible with it is not shown
                // (`--resume` promises it). Not on a GPU, which queues the kernels anyway.
                let (rgb, xyz) = if device == Device::flex() && !device.is_autodiff() {
                    rayon::join(|| rgb_branch(rgb), || xyz_branch(xyz))
                } else {
                    (rgb_branch(rgb), xyz_branch(xyz))
                };
                Tensor::cat(vec![rgb, xyz], 1)
            }
            (Some(_), _, None) => panic!("MotDetr::features: the 3D variant needs an XYZ image"),
            _ => rgb_branch(rgb),
        }
    }

    /// Full forward pass.
    ///
    /// * `rgb`: `[B, 3, H, W]` in `[0, 1]` (no ImageNet mean/std, as in the reference code);
    /// * `xyz`: `[B, 3, H, W]` normalised point cloud (3D variant), `None` for 2D.
    ///
    /// This is the raw network: it panics (inside Burn) on inconsistent shapes or a 3D model
    /// without XYZ. [`crate::Detector::detect`] and [`crate::train::Trainer::step`] check
    /// their input and return errors instead.
    pub fn forward(&self, rgb: Tensor<4>, xyz: Option<Tensor<4>>) -> MotDetrOutput {
        let device = rgb.device();
        let features = self.features(rgb, xyz);
        let [_, d, h, w] = features.dims();
        // [B, d, h, w] -> [B, h*w, d], token t = y * w + x.
        let tokens = features.flatten::<3>(2, 3).swap_dims(1, 2);
        // [1, h*w, d] -> [h*w, d]
        let sine = SinePositionConfig::new(d);
        let pos = sine.tensor(h, w, &device).squeeze_dim::<2>(0);
        let b = tokens.dims()[0];
        let n = self.queries.dims()[0];
        let memory = self.transformer.encode(tokens, pos);
        // Normalised centre -> 1-based token units of the sine table: x * w + 0.5.
        let scale = Tensor::<3>::from_data(
            TensorData::new(vec![w as f32, h as f32], [1, 1, 2]),
            &device,
        );
        let encode = |r: Tensor<3>| {
            let [rb, rn, _] = r.dims();
            let points = burn::tensor::activation::sigmoid(r) * scale.clone() + 0.5;
            sine.encode(points.reshape([rb * rn, 2]))
                .reshape([rb, rn, d])
        };
        let content = self.queries.val().unsqueeze_dim::<3>(0);
        // reference: [1 or B, N, 2] logits of box centres; queries: [1 or B, N, d].
        let (reference, queries, objectness) = match &self.objectness {
            Some(head) => {
                // [B, S, d] -> [B, S]
                let scores = head.forward(memory.clone()).squeeze_dim::<2>(2);
                let tokens = best_tokens(scores.clone(), n);
                let reference = token_references(&tokens, h, w, &device);
                let content = match &self.token_content {
                    // [1, N, d] + [B, N, d]
                    Some(tc) => content + tc.forward(gather_tokens(memory.clone(), &tokens)),
                    None => content,
                };
                let queries = content + encode(reference.clone());
                (Some(reference), queries, Some(scores))
            }
            None => (None, content, None),
        };
        let queries = queries.expand([b, n, d]);
        let mut layers = self.transformer.decode(memory, queries, self.aux_loss);
        let hs = layers.pop().expect("at least one decoder layer");
        let aux = layers
            .into_iter()
            .map(|l| self.heads.detect(l, reference.clone()))
            .collect();
        let HeadOutputs { logits, boxes } = self.heads.detect(hs.clone(), reference);
        let embeddings = self.heads.embed(hs);
        let id_logits = self.heads.classify_ids(embeddings.clone());
        MotDetrOutput {
            logits,
            boxes,
            embeddings,
            id_logits,
            aux,
            objectness,
            token_grid: [h, w],
        }
    }

    /// The backbones, the part counted as "CNN" in the paper's parameter table.
    pub fn backbones(&self) -> impl Iterator<Item = &ResNet> {
        std::iter::once(&self.rgb_backbone).chain(self.xyz_backbone.as_ref())
    }

    /// The backbones, mutable (to load ImageNet weights into each).
    pub fn backbones_mut(&mut self) -> impl Iterator<Item = &mut ResNet> {
        std::iter::once(&mut self.rgb_backbone).chain(self.xyz_backbone.as_mut())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::testing::uniform;

    #[test]
    fn output_shapes_tiny_3d_and_2d() {
        let device = Device::flex();
        for (name, with_xyz) in [("tiny-3d", true), ("tiny-2d", false)] {
            let cfg = MotDetrConfig::preset(name)
                .unwrap()
                .with_num_ids(7)
                .with_aux_loss(true);
            let model = cfg.init_seeded(&device, 101);
            let rgb = uniform([2, 3, 64, 96], 1, &device);
            let xyz = with_xyz.then(|| rgb.clone());
            let out = model.forward(rgb, xyz);
            assert_eq!(out.logits.dims(), [2, 10, 2]);
            assert_eq!(out.boxes.dims(), [2, 10, 4]);
            assert_eq!(out.embeddings.dims(), [2, 10, 128]);
            assert_eq!(out.id_logits.dims(), [2, 10, 7]);
            assert_eq!(out.aux.len(), 1);
            let b = out.boxes.into_data().try_to_vec::<f32>().unwrap();
            assert!(b.iter().all(|v| (0.0..=1.0).contains(v)));
        }
    }

    /// Zeroes the box MLP's last layer: every raw box output is 0 plus the reference offset.
    fn zero_box_offsets(model: &mut MotDetr) {
        let last = model.heads.bbox.layers.last_mut().unwrap();
        last.weight = Param::from_tensor(last.weight.val().zeros_like());
        last.bias = last
            .bias
            .take()
            .map(|b| Param::from_tensor(b.val().zeros_like()));
    }

    /// A forward of `model` (on an autodiff device) on a random 1 x 3 x 64 x 96 image, its
    /// loss against one box, and that loss's gradients.
    fn loss_on_one_box(model: &MotDetr) -> (crate::loss::LossOutput, burn::tensor::Gradients) {
        let device = model.queries.val().device();
        let rgb = uniform([1, 3, 64, 96], 4, &device);
        let out = model.forward(rgb, None);
        let targets = vec![crate::loss::ImageTargets {
            boxes: vec![motdetr_geometry::BoxCxcywh::new(0.3, 0.6, 0.1, 0.1)],
            classes: vec![0],
            ids: vec![Some(1)],
            id_classes: None,
        }];
        let loss = crate::loss::LossConfig::new()
            .compute(model, &out, &targets)
            .unwrap();
        let grads = loss.total.backward();
        (loss, grads)
    }

    /// Every value in `bad`, set by `with`, fails validation with an error naming `field`.
    fn rejects_values(bad: &[f64], field: &str, with: impl Fn(f64) -> MotDetrConfig) {
        for &v in bad {
            let err = with(v).validate().unwrap_err();
            assert!(err.to_string().contains(field), "{v}: {err}");
        }
    }

    /// tiny-2d with selected queries (`content`: with or without the tokens' features), 3
    /// identities, no dropout.
    fn query_selection_config(queries: QuerySource) -> MotDetrConfig {
        MotDetrConfig::preset("tiny-2d")
            .unwrap()
            .with_num_ids(3)
            .with_dropout(0.0)
            .with_queries(queries)
    }

    #[test]
    fn query_selection_starts_boxes_at_the_best_tokens_and_trains_the_objectness_head() {
        let device = Device::flex();
        let cfg = query_selection_config(QuerySource::Selected);
        let mut model = cfg.init_seeded(&device, 104);
        zero_box_offsets(&mut model);
        let rgb = uniform([2, 3, 64, 96], 5, &device);
        let out = model.forward(rgb, None);
        let [h, w] = out.token_grid;
        assert_eq!([h, w], [4, 6], "stride 16");
        let scores = out.objectness.clone().unwrap();
        assert_eq!(scores.dims(), [2, h * w]);
        let scores = crate::loss::matcher::to_f32(scores);
        let boxes = crate::loss::matcher::to_f32(out.boxes.clone());
        for img in 0..2 {
            let s = &scores[img * h * w..(img + 1) * h * w];
            let mut order: Vec<usize> = (0..h * w).collect();
            order.sort_by(|&i, &j| s[j].total_cmp(&s[i]).then(i.cmp(&j)));
            for q in 0..10 {
                let t = order[q];
                let bx = &boxes[(img * 10 + q) * 4..][..4];
                let (cx, cy) = ((t % w) as f32 + 0.5, (t / w) as f32 + 0.5);
                assert!((bx[0] - cx / w as f32).abs() < 1e-5, "{img} {q}");
                assert!((bx[1] - cy / h as f32).abs() < 1e-5, "{img} {q}");
            }
        }
        // The dense loss is part of the total and reaches the objectness head.
        let model = cfg.init_seeded(&device.clone().autodiff(), 105);
        let (loss, grads) = loss_on_one_box(&model);
        assert!(loss.parts.objectness > 0.0);
        let head = model.objectness.as_ref().unwrap();
        let g = head
            .weight
            .grad(&grads)
            .expect("objectness head gets a gradient");
        assert!(crate::loss::matcher::to_f32(g).iter().any(|v| *v != 0.0));
    }

    #[test]
    fn token_queries_carry_the_selected_tokens_features_and_learn() {
        let device = Device::flex();
        let cfg = query_selection_config(QuerySource::Selected);
        let with = query_selection_config(QuerySource::SelectedWithContent);
        // (That the other weights of a seed stay the same: tests/init_seed.rs.)
        let plain = cfg.init_seeded(&device, 106);
        let model = with.init_seeded(&device, 107);
        assert!(plain.token_content.is_none() && model.token_content.is_some());
        // The logits depend on the gathered token features: zeroing the projection (the
        // token share of the content) changes them.
        let rgb = uniform([2, 3, 64, 96], 6, &device);
        let a = crate::loss::matcher::to_f32(model.forward(rgb.clone(), None).logits);
        let mut zeroed = model.clone();
        let tc = zeroed.token_content.as_mut().unwrap();
        tc.proj.weight = Param::from_tensor(tc.proj.weight.val().zeros_like());
        tc.proj.bias = tc
            .proj
            .bias
            .take()
            .map(|b| Param::from_tensor(b.val().zeros_like()));
        let b = crate::loss::matcher::to_f32(zeroed.forward(rgb, None).logits);
        assert!(a.iter().zip(&b).any(|(x, y)| (x - y).abs() > 1e-4));
        // Gradients reach the token projection through the matched queries' losses.
        let model = with.init_seeded(&device.clone().autodiff(), 108);
        let (_, grads) = loss_on_one_box(&model);
        let g = model
            .token_content
            .as_ref()
            .unwrap()
            .proj
            .weight
            .grad(&grads)
            .expect("token projection gets a gradient");
        assert!(crate::loss::matcher::to_f32(g).iter().any(|v| *v != 0.0));
    }

    #[test]
    fn box_size_init_sets_the_initial_box_size() {
        let device = Device::flex();
        let cfg = MotDetrConfig::preset("tiny-2d")
            .unwrap()
            .with_num_ids(3)
            .with_box_size_init(Some(0.05));
        let mut model = cfg.init_seeded(&device, 112);
        // Zero the last layer's weights only: the raw output is its bias.
        let last = model.heads.bbox.layers.last_mut().unwrap();
        last.weight = Param::from_tensor(last.weight.val().zeros_like());
        let rgb = uniform([1, 3, 64, 96], 8, &device);
        let b = crate::loss::matcher::to_f32(model.forward(rgb, None).boxes);
        for q in b.chunks(4) {
            assert!(
                (q[2] - 0.05).abs() < 1e-6 && (q[3] - 0.05).abs() < 1e-6,
                "{q:?}"
            );
        }
        rejects_values(&[0.0, 1.0, f64::NAN], "box_size_init", |v| {
            cfg.clone().with_box_size_init(Some(v))
        });
    }

    #[test]
    fn features_side_by_side_equal_each_branch_alone() {
        // On flex (no autodiff) the two backbones of the 3D variant run concurrently; every
        // value must be what each branch computes by itself, bit for bit.
        let device = Device::flex();
        let cfg = MotDetrConfig::preset("tiny-3d").unwrap().with_num_ids(3);
        let model = cfg.init_seeded(&device, 115);
        let input = |seed| uniform([2, 3, 64, 96], seed, &device);
        let (rgb, xyz) = (input(10), input(11));
        let got = crate::loss::matcher::to_f32(model.features(rgb.clone(), Some(xyz.clone())));
        let alone_rgb = model.rgb_proj.forward(model.rgb_backbone.forward(rgb));
        let alone_xyz = model
            .xyz_proj
            .as_ref()
            .unwrap()
            .forward(model.xyz_backbone.as_ref().unwrap().forward(xyz));
        let want = crate::loss::matcher::to_f32(Tensor::cat(vec![alone_rgb, alone_xyz], 1));
        assert_eq!(got.len(), want.len());
        assert!(
            got.iter()
                .zip(&want)
                .all(|(a, b)| a.to_bits() == b.to_bits())
        );
    }
}
