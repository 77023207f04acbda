//! The MOT-DETR loss.
//!
//! ```text
//! L_det   = w_ce * CE + w_l1 * L1 + w_giou * (1 - GIoU)        (+ the same per earlier decoder
//!                                                                 layer with aux_loss)
//! CE      = cross-entropy over all B * N queries, unmatched ones target "background";
//!           optional weight on the background class (DETR's eos_coef; reference: 1)
//! L1      = sum over matched pairs of |b_q - b_t|_1      / num_boxes
//! GIoU    = sum over matched pairs of (1 - GIoU(b_q, b_t)) / num_boxes
//! L_id    = cross-entropy of the ID classifier on matched queries with a known identity
//!           (optionally over the identities of the box's own sequence only)
//! L_total = 0.5 * (exp(-s_det) * L_det + exp(-s_id) * L_id + s_det + s_id)
//! ```
//!
//! With query selection, `L_det` also holds `w_obj * L_obj`, the dense objectness loss of
//! the encoder tokens (`objectness.rs`).
//!
//! `num_boxes` is the batch's ground-truth count, at least 1. Weights default to the
//! reference code's: CE 1, L1 5, GIoU 2, matcher costs 1/1/1. The uncertainty form is
//! FairMOT's (the paper prints `exp(+w)`, a typo per the reference code).

use burn::prelude::*;
use burn::tensor::activation::log_softmax;

use super::box_ops::{cxcywh_to_xyxy, giou_pairs};
use super::matcher::{MatcherConfig, to_f32};
use super::targets::ImageTargets;
use crate::error::ModelError;
use crate::motdetr::{MotDetr, MotDetrOutput};

/// Loss weights.
#[derive(Config, Debug)]
pub struct LossConfig {
    /// Matching costs.
    #[config(default = "MatcherConfig::new()")]
    pub matcher: MatcherConfig,
    /// Weight of the classification cross-entropy in `L_det`.
    #[config(default = 1.0)]
    pub ce_weight: f64,
    /// Weight of the L1 box loss in `L_det`.
    #[config(default = 5.0)]
    pub l1_weight: f64,
    /// Weight of the GIoU loss in `L_det`.
    #[config(default = 2.0)]
    pub giou_weight: f64,
    /// Relative weight of the background class in the cross-entropy (reference: 1, i.e.
    /// none; DETR uses 0.1).
    #[config(default = 1.0)]
    pub background_weight: f64,
    /// Weight of the dense objectness loss in `L_det` (query selection only).
    #[config(default = 1.0)]
    pub objectness_weight: f64,
    /// The ID cross-entropy's softmax over the identities of the box's own sequence (plant)
    /// only, not over every training identity (the reference's). The tracker only ever
    /// tells apart the tomatoes of one plant; over all identities most of the gradient
    /// goes to telling a tomato from the ones at the same place on other plants. Needs
    /// [`ImageTargets::id_classes`] on every image with a known identity.
    #[config(default = false)]
    pub id_within_sequence: bool,
}

/// Scalar values of the loss terms, for logging (last decoder layer for ce / l1 / giou).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LossParts {
    pub total: f64,
    pub det: f64,
    pub ce: f64,
    pub l1: f64,
    pub giou: f64,
    pub id: f64,
    /// Dense objectness loss (0 without query selection; absent in older logs).
    #[serde(default)]
    pub objectness: f64,
    pub s_det: f64,
    pub s_id: f64,
    /// FairMOT's centre-heatmap focal loss (0 for MOT-DETR; absent in older logs).
    #[serde(default)]
    pub heatmap: f64,
    /// FairMOT's box-size L1 loss (0 for MOT-DETR; absent in older logs).
    #[serde(default)]
    pub size: f64,
    /// FairMOT's centre-offset L1 loss (0 for MOT-DETR; absent in older logs).
    #[serde(default)]
    pub offset: f64,
}

impl LossParts {
    /// Adds `w` times every term of `p` (weighted means of steps and shards).
    pub fn add_scaled(&mut self, w: f64, p: &LossParts) {
        self.total += w * p.total;
        self.det += w * p.det;
        self.ce += w * p.ce;
        self.l1 += w * p.l1;
        self.giou += w * p.giou;
        self.id += w * p.id;
        self.objectness += w * p.objectness;
        self.s_det += w * p.s_det;
        self.s_id += w * p.s_id;
        self.heatmap += w * p.heatmap;
        self.size += w * p.size;
        self.offset += w * p.offset;
    }

    /// FairMOT's terms in this record's fields (its L_det, L_id and task weights by their
    /// own names; MOT-DETR's DETR terms 0).
    pub fn from_fairmot(p: &crate::fairmot::FairMotLossParts) -> Self {
        Self {
            total: p.total as f64,
            det: p.det as f64,
            id: p.id as f64,
            s_det: p.s_det as f64,
            s_id: p.s_id as f64,
            heatmap: p.heatmap as f64,
            size: p.size as f64,
            offset: p.offset as f64,
            ..Self::default()
        }
    }

    /// The named terms a log shows for `network`: the DETR terms, or FairMOT's.
    pub fn terms(&self, network: crate::network::NetworkKind) -> Vec<(&'static str, f64)> {
        if network == crate::network::NetworkKind::FairMot {
            vec![
                ("hm", self.heatmap),
                ("size", self.size),
                ("off", self.offset),
                ("id", self.id),
            ]
        } else {
            vec![
                ("ce", self.ce),
                ("l1", self.l1),
                ("giou", self.giou),
                ("id", self.id),
            ]
        }
    }

    /// `loss T (a A b B ...)` with `network`'s terms, for progress lines.
    pub fn summary(&self, network: crate::network::NetworkKind) -> String {
        let terms: Vec<String> = self
            .terms(network)
            .iter()
            .map(|(n, v)| format!("{n} {v:.3}"))
            .collect();
        format!("loss {:.3} ({})", self.total, terms.join(" "))
    }
}

/// The differentiable total and its parts.
#[derive(Debug, Clone)]
pub struct LossOutput {
    /// `[1]`, backpropagate this.
    pub total: Tensor<1>,
    pub parts: LossParts,
    /// `(query, target)` pairs of the last decoder layer, per image.
    pub matches: Vec<Vec<(usize, usize)>>,
}

struct DetTerms {
    ce: Tensor<1>,
    l1: Tensor<1>,
    giou: Tensor<1>,
    matches: Vec<Vec<(usize, usize)>>,
}

fn scalar(t: &Tensor<1>) -> f64 {
    to_f32(t.clone().detach())[0] as f64
}

impl LossConfig {
    /// Loss of a batch. `targets[b]` belongs to image `b` of the batch.
    pub fn compute(
        &self,
        model: &MotDetr,
        out: &MotDetrOutput,
        targets: &[ImageTargets],
    ) -> Result<LossOutput, ModelError> {
        let [b, _, k1] = out.logits.dims();
        let num_ids = out.id_logits.dims()[2];
        if targets.len() != b {
            return Err(ModelError::Shape {
                what: "targets",
                expected: format!("one ImageTargets per image ({b})"),
                got: targets.len().to_string(),
            });
        }
        for (i, t) in targets.iter().enumerate() {
            t.validate(i, k1 - 1, num_ids)?;
        }
        let num_boxes = targets.iter().map(ImageTargets::len).sum::<usize>().max(1) as f64;

        let last = self.detection_terms(&out.logits, &out.boxes, targets, num_boxes)?;
        let weigh = |t: &DetTerms| {
            t.ce.clone() * self.ce_weight
                + t.l1.clone() * self.l1_weight
                + t.giou.clone() * self.giou_weight
        };
        let mut det = weigh(&last);
        for aux in &out.aux {
            det =
                det + weigh(&self.detection_terms(&aux.logits, &aux.boxes, targets, num_boxes)?);
        }
        let objectness = out.objectness.as_ref().map(|logits| {
            let [h, w] = out.token_grid;
            super::objectness::focal_loss(
                logits.clone(),
                super::objectness::centre_targets(targets, h, w),
                num_boxes,
            )
        });
        if let Some(o) = &objectness {
            det = det + o.clone() * self.objectness_weight;
        }
        let id = self.id_loss(&out.id_logits, targets, &last.matches)?;

        let s_det = model.uncertainty.s_det.val();
        let s_id = model.uncertainty.s_id.val();
        let total = ((s_det.clone().neg().exp() * det.clone())
            + (s_id.clone().neg().exp() * id.clone())
            + s_det.clone()
            + s_id.clone())
            * 0.5;
        let parts = LossParts {
            total: scalar(&total),
            det: scalar(&det),
            ce: scalar(&last.ce),
            l1: scalar(&last.l1),
            giou: scalar(&last.giou),
            id: scalar(&id),
            objectness: objectness.as_ref().map_or(0.0, scalar),
            s_det: scalar(&s_det),
            s_id: scalar(&s_id),
            ..LossParts::default()
        };
        Ok(LossOutput {
            total,
            parts,
            matches: last.matches,
        })
    }

    /// CE, L1 and GIoU terms of one decoder layer.
    fn detection_terms(
        &self,
        logits: &Tensor<3>,
        boxes: &Tensor<3>,
        targets: &[ImageTargets],
        num_boxes: f64,
    ) -> Result<DetTerms, ModelError> {
        let device = logits.device();
        let [b, n, k1] = logits.dims();
        let background = (k1 - 1) as i64;
        let matches = self.matcher.match_batch(logits, boxes, targets)?;

        // Class targets for all B * N queries (background unless matched).
        let mut classes = vec![background; b * n];
        let mut flat_idx: Vec<i64> = Vec::new();
        let mut target_boxes: Vec<f32> = Vec::new();
        for (i, pairs) in matches.iter().enumerate() {
            for &(q, t) in pairs {
                classes[i * n + q] = targets[i].classes[t] as i64;
                flat_idx.push((i * n + q) as i64);
                let tb = targets[i].boxes[t];
                target_boxes.extend([tb.cx as f32, tb.cy as f32, tb.w as f32, tb.h as f32]);
            }
        }
        let weights: Vec<f32> = classes
            .iter()
            .map(|&c| {
                if c == background {
                    self.background_weight as f32
                } else {
                    1.0
                }
            })
            .collect();
        let weight_sum: f32 = weights.iter().sum();
        let class_t = Tensor::<2, Int>::from_data(TensorData::new(classes, [b * n, 1]), &device);
        let weight_t = Tensor::<2>::from_data(TensorData::new(weights, [b * n, 1]), &device);
        let logp = log_softmax(logits.clone().reshape([b * n, k1]), 1);
        let picked = logp.gather(1, class_t);
        let ce = (picked * weight_t).sum().neg() / weight_sum.max(f32::MIN_POSITIVE);

        let m = flat_idx.len();
        let (l1, giou) = if m == 0 {
            (Tensor::zeros([1], &device), Tensor::zeros([1], &device))
        } else {
            let idx = Tensor::<1, Int>::from_data(TensorData::new(flat_idx, [m]), &device);
            let pred = boxes.clone().reshape([b * n, 4]).select(0, idx);
            let tgt = Tensor::<2>::from_data(TensorData::new(target_boxes, [m, 4]), &device);
            let l1 = (pred.clone() - tgt.clone()).abs().sum() / num_boxes;
            let g = giou_pairs(cxcywh_to_xyxy(pred), cxcywh_to_xyxy(tgt));
            let giou = (g.neg() + 1.0).sum() / num_boxes;
            (l1, giou)
        };
        Ok(DetTerms {
            ce,
            l1,
            giou,
            matches,
        })
    }

    /// Mean cross-entropy of the ID classifier (`id_logits`: `[B, N, num_ids]`) over
    /// matched queries with a known identity; zero (no gradient) when there are none. With
    /// `id_within_sequence`, the classes outside the image's `id_classes` get a logit of
    /// -1e9 (probability 0, no gradient), so the softmax runs over its sequence only.
    fn id_loss(
        &self,
        id_logits: &Tensor<3>,
        targets: &[ImageTargets],
        matches: &[Vec<(usize, usize)>],
    ) -> Result<Tensor<1>, ModelError> {
        let device = id_logits.device();
        let [b, n, num_ids] = id_logits.dims();
        let mut idx = Vec::new();
        let mut ids = Vec::new();
        let mut rows = Vec::new();
        for (i, pairs) in matches.iter().enumerate() {
            for &(q, t) in pairs {
                if let Some(id) = targets[i].ids[t] {
                    idx.push((i * n + q) as i64);
                    ids.push(id as i64);
                    if self.id_within_sequence {
                        rows.push(targets[i].id_classes.clone().ok_or_else(|| {
                            ModelError::Target {
                                image: i,
                                index: t,
                                message: "id_within_sequence needs the image's id_classes \
                                          (TrainingSet::id_groups)"
                                    .into(),
                            }
                        })?);
                    }
                }
            }
        }
        let m = idx.len();
        if m == 0 {
            return Ok(Tensor::zeros([1], &device));
        }
        let idx = Tensor::<1, Int>::from_data(TensorData::new(idx, [m]), &device);
        let ids = Tensor::<2, Int>::from_data(TensorData::new(ids, [m, 1]), &device);
        let mut logits = id_logits.clone().reshape([b * n, num_ids]).select(0, idx);
        if self.id_within_sequence {
            let mut mask = vec![-1.0e9f32; m * num_ids];
            for (row, classes) in mask.chunks_exact_mut(num_ids).zip(&rows) {
                classes.iter().for_each(|&c| row[c] = 0.0);
            }
            logits = logits + Tensor::<2>::from_data(TensorData::new(mask, [m, num_ids]), &device);
        }
        Ok(log_softmax(logits, 1).gather(1, ids).sum().neg() / m as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::testing::uniform;
    use crate::config::MotDetrConfig;
    use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
    use burn::tensor::Gradients;
    use motdetr_geometry::BoxCxcywh;

    /// Adds `delta` to element `index` of the parameter at `path` (e.g. `heads.class.bias`).
    struct Perturb {
        path: Vec<String>,
        target: &'static str,
        index: usize,
        delta: f32,
    }
    impl ModuleMapper for Perturb {
        fn enter_module(&mut self, name: &str, _: &str) {
            self.path.push(name.to_string());
        }
        fn exit_module(&mut self, _: &str, _: &str) {
            self.path.pop();
        }
        fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
            if self.path.join(".") != self.target {
                return param;
            }
            let (id, t, mapper) = param.consume();
            let shape = t.shape();
            let device = t.device();
            let mut v = to_f32(t);
            v[self.index] += self.delta;
            let t = Tensor::from_data(TensorData::new(v, shape), &device);
            Param::from_mapped_value(id, t, mapper)
        }
    }

    /// Reads element `index` of the gradient of the parameter at `path`.
    struct ReadGrad<'a> {
        path: Vec<String>,
        target: &'static str,
        index: usize,
        grads: &'a Gradients,
        found: Option<f32>,
    }
    impl ModuleVisitor for ReadGrad<'_> {
        fn enter_module(&mut self, name: &str, _: &str) {
            self.path.push(name.to_string());
        }
        fn exit_module(&mut self, _: &str, _: &str) {
            self.path.pop();
        }
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            if self.path.join(".") == self.target {
                self.found = param.val().grad(self.grads).map(|g| to_f32(g)[self.index]);
            }
        }
    }

    fn batch(device: &Device) -> (Tensor<4>, Vec<ImageTargets>) {
        let rgb = uniform([2, 3, 64, 64], 1, device);
        let targets = vec![
            ImageTargets {
                boxes: vec![
                    BoxCxcywh::new(0.3, 0.4, 0.2, 0.3),
                    BoxCxcywh::new(0.7, 0.6, 0.25, 0.2),
                ],
                classes: vec![0, 0],
                ids: vec![Some(1), Some(3)],
                id_classes: None,
            },
            ImageTargets {
                boxes: vec![BoxCxcywh::new(0.5, 0.5, 0.4, 0.4)],
                classes: vec![0],
                ids: vec![Some(2)],
                id_classes: None,
            },
        ];
        (rgb, targets)
    }

    #[test]
    fn gradients_match_finite_differences() {
        let device = Device::flex().autodiff();
        // Weights and image from seeds, not from the backend's process-wide RNG (which the
        // tests beside this one draw from): the same network on every run. A small step
        // keeps the central difference away from the kinks of L1 and of the matching.
        let cfg = MotDetrConfig::preset("tiny-2d")
            .unwrap()
            .with_dropout(0.0)
            .with_num_ids(4);
        let model = cfg.init_seeded(&device, 7);
        let (rgb, targets) = batch(&device);
        let loss_cfg = LossConfig::new();
        let out = model.forward(rgb.clone(), None);
        let loss = loss_cfg.compute(&model, &out, &targets).unwrap();
        let grads = loss.total.backward();

        let eval = |m: &MotDetr| -> f64 {
            let m = m.valid();
            let x = rgb.clone().inner();
            let out = m.forward(x, None);
            loss_cfg.compute(&m, &out, &targets).unwrap().parts.total
        };
        let checks: [(&'static str, usize); 7] = [
            ("uncertainty.s_det", 0),
            ("uncertainty.s_id", 0),
            ("heads.class.bias", 1),
            ("heads.bbox.layers.2.bias", 2),
            ("heads.id_classifier.bias", 1),
            ("heads.reid.layers.1.bias", 5),
            ("transformer.decoder_norm.beta", 3),
        ];
        let eps = 1e-3f32;
        for (target, index) in checks {
            let mut read = ReadGrad {
                path: vec![],
                target,
                index,
                grads: &grads,
                found: None,
            };
            model.visit(&mut read);
            let analytic =
                read.found
                    .unwrap_or_else(|| panic!("no gradient for {target}")) as f64;
            let shifted = |delta| {
                let mut p = Perturb {
                    path: vec![],
                    target,
                    index,
                    delta,
                };
                eval(&model.clone().map(&mut p))
            };
            let numeric = (shifted(eps) - shifted(-eps)) / (2.0 * eps as f64);
            assert!(
                (numeric - analytic).abs() <= 0.05 * analytic.abs() + 2e-3,
                "{target}[{index}]: analytic {analytic}, numeric {numeric}"
            );
        }
        // s_det's gradient in closed form: 0.5 * (1 - exp(-s_det) * L_det).
        let p = loss.parts;
        let mut read = ReadGrad {
            path: vec![],
            target: "uncertainty.s_det",
            index: 0,
            grads: &grads,
            found: None,
        };
        model.visit(&mut read);
        let closed = 0.5 * (1.0 - (-p.s_det).exp() * p.det);
        assert!((read.found.unwrap() as f64 - closed).abs() < 1e-4);
    }

    /// The ID term by hand: mean over matched queries of -log softmax(logits)[id], the
    /// softmax over all identities, or over the image's `id_classes` with
    /// `id_within_sequence` (and `id_classes` ignored without it).
    #[test]
    fn id_loss_over_all_identities_or_the_sequence() {
        let device = Device::flex();
        let (b, n, k) = (2, 3, 6);
        let values: Vec<f32> = (0..b * n * k)
            .map(|i| ((i * 7) % 11) as f32 * 0.3 - 1.2)
            .collect();
        let logits = Tensor::<3>::from_data(TensorData::new(values.clone(), [b, n, k]), &device);
        let (_, mut targets) = batch(&device);
        // image 0: boxes 0 / 1 (ids 1, 3) matched to queries 2 / 0; image 1: box 0 (id 2) to 1
        let matches = vec![vec![(2, 0), (0, 1)], vec![(1, 0)]];
        let picked = [(0usize, 2usize, 1usize), (0, 0, 3), (1, 1, 2)];
        let by_hand = |classes: &[&[usize]]| -> f64 {
            picked
                .iter()
                .zip(classes)
                .map(|(&(i, q, id), cs)| {
                    let row = &values[(i * n + q) * k..(i * n + q + 1) * k];
                    let lse = cs.iter().map(|&c| (row[c] as f64).exp()).sum::<f64>().ln();
                    lse - row[id] as f64
                })
                .sum::<f64>()
                / 3.0
        };
        let loss = |cfg: &LossConfig, t: &[ImageTargets]| {
            to_f32(cfg.id_loss(&logits, t, &matches).unwrap())[0] as f64
        };
        let all: &[usize] = &[0, 1, 2, 3, 4, 5];
        let plain = LossConfig::new();
        assert!((loss(&plain, &targets) - by_hand(&[all, all, all])).abs() < 1e-5);

        targets[0].id_classes = Some(std::sync::Arc::new(vec![1, 3, 4]));
        targets[1].id_classes = Some(std::sync::Arc::new(vec![0, 2]));
        for t in &targets {
            t.validate(0, 1, k).unwrap();
        }
        // without the switch the classes are ignored
        assert!((loss(&plain, &targets) - by_hand(&[all, all, all])).abs() < 1e-5);
        let within = LossConfig::new().with_id_within_sequence(true);
        let want = by_hand(&[&[1, 3, 4], &[1, 3, 4], &[0, 2]]);
        assert!((loss(&within, &targets) - want).abs() < 1e-5, "{want}");
        assert!(want < by_hand(&[all, all, all]));

        // the switch without classes is an error naming the image and box
        targets[1].id_classes = None;
        let e = within.id_loss(&logits, &targets, &matches).unwrap_err();
        assert!(e.to_string().contains("id_classes"), "{e}");
        // an identity outside its image's classes, or classes out of order, fail validation
        let mut bad = targets[0].clone();
        bad.id_classes = Some(std::sync::Arc::new(vec![1, 4]));
        assert!(
            bad.validate(0, 1, k)
                .unwrap_err()
                .to_string()
                .contains("identity 3")
        );
        bad.id_classes = Some(std::sync::Arc::new(vec![3, 1]));
        assert!(
            bad.validate(0, 1, k)
                .unwrap_err()
                .to_string()
                .contains("ascending")
        );
        bad.id_classes = Some(std::sync::Arc::new(vec![1, 3, 6]));
        assert!(
            bad.validate(0, 1, k)
                .unwrap_err()
                .to_string()
                .contains("< num_ids")
        );
    }

    #[test]
    fn loss_terms_and_weighting() {
        let device = Device::flex();
        let cfg = MotDetrConfig::preset("tiny-2d")
            .unwrap()
            .with_num_ids(4)
            .with_aux_loss(true);
        let model = cfg.init_seeded(&device, 2);
        let (rgb, targets) = batch(&device);
        let out = model.forward(rgb, None);
        let l = LossConfig::new().compute(&model, &out, &targets).unwrap();
        let p = l.parts;
        assert!((p.s_det + 1.85).abs() < 1e-6 && (p.s_id + 1.05).abs() < 1e-6);
        let want = 0.5 * ((-p.s_det).exp() * p.det + (-p.s_id).exp() * p.id + p.s_det + p.s_id);
        assert!((p.total - want).abs() < 1e-4 * want.abs().max(1.0));
        // With one auxiliary layer, L_det holds two layers' terms.
        assert!(p.det > p.ce + 5.0 * p.l1 + 2.0 * p.giou);
        assert_eq!(l.matches.iter().map(Vec::len).sum::<usize>(), 3);
        // Empty targets: finite loss, no box or ID terms.
        let empty = vec![ImageTargets::default(), ImageTargets::default()];
        let l = LossConfig::new().compute(&model, &out, &empty).unwrap();
        assert!(l.parts.total.is_finite() && l.parts.l1 == 0.0 && l.parts.id == 0.0);
        // Bad targets are errors.
        let mut bad = targets.clone();
        bad[1].classes[0] = 3;
        assert!(matches!(
            LossConfig::new().compute(&model, &out, &bad),
            Err(ModelError::Target {
                image: 1,
                index: 0,
                ..
            })
        ));
    }
}
