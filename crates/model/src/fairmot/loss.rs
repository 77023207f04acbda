//! FairMOT's loss (`src/lib/trains/mot.py`, with CenterNet's `FocalLoss` and `RegL1Loss`).
//!
//! ```text
//! p       = clamp(sigmoid(heatmap logits), 1e-4, 1 - 1e-4)
//! L_hm    = -( sum_{y = 1} (1 - p)^2 ln p  +  sum_{y < 1} (1 - y)^4 p^2 ln(1 - p) ) / max(N_pos, 1)
//! L_size  = sum_objects |size(ct) - size*|_1   / (4 N + 1e-4)
//! L_off   = sum_objects |offset(ct) - off*|_1  / (2 N + 1e-4)
//! L_id    = mean over objects with an identity of CE(W (s * e / |e|) + b, id),  s = sqrt(2) ln(nID - 1)
//! L_det   = 1 * L_hm + 0.1 * L_size + 1 * L_off
//! L_total = 0.5 * (exp(-s_det) L_det + exp(-s_id) L_id + s_det + s_id)
//! ```
//!
//! `N_pos` counts the heatmap cells that are exactly 1 (object centres), `N` the object
//! slots in use; the L1 denominators are CenterNet's (its mask is expanded over the
//! channels). `(ct)` is the map's value at the object's integer centre cell. With no
//! identity in the batch `L_id` is 0 without a gradient (PyTorch's cross-entropy would give
//! NaN there), as MOT-DETR's ID loss.

use burn::nn::Linear;
use burn::prelude::*;
use burn::tensor::activation::{log_softmax, sigmoid};
use serde::{Deserialize, Serialize};

use super::target::FairMotTargets;
use super::{FairMot, FairMotOutput};
use crate::error::ModelError;
use crate::loss::matcher::to_f32;

/// The weights of `L_det` (FairMOT's `hm_weight`, `wh_weight`, `off_weight`).
#[derive(Config, Debug)]
pub struct FairMotLossConfig {
    #[config(default = 1.0)]
    pub heatmap_weight: f64,
    #[config(default = 0.1)]
    pub size_weight: f64,
    #[config(default = 1.0)]
    pub offset_weight: f64,
}

/// Values of the loss terms, for logging.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct FairMotLossParts {
    pub total: f32,
    pub det: f32,
    pub heatmap: f32,
    pub size: f32,
    pub offset: f32,
    pub id: f32,
    pub s_det: f32,
    pub s_id: f32,
}

/// The differentiable total and its parts.
#[derive(Debug, Clone)]
pub struct FairMotLossOutput {
    /// `[1]`, backpropagate this.
    pub total: Tensor<1>,
    pub parts: FairMotLossParts,
}

/// CenterNet's clamp of the heatmap's sigmoid (`_sigmoid`), which keeps both logarithms
/// finite.
pub const SIGMOID_CLAMP: f64 = 1e-4;

/// The penalty-reduced focal loss (alpha 2, beta 4) of `logits: [B, 1, h, w]` against the
/// Gaussian heatmap `target` (same layout) -> `[1]`.
pub fn focal_loss(logits: Tensor<4>, target: &[f32]) -> Tensor<1> {
    let device = logits.device();
    let shape = logits.dims();
    let p = sigmoid(logits).clamp(SIGMOID_CLAMP, 1.0 - SIGMOID_CLAMP);
    let pos: Vec<f32> = target.iter().map(|&y| f32::from(y == 1.0)).collect();
    let neg_weight: Vec<f32> = target
        .iter()
        .map(|&y| if y < 1.0 { (1.0 - y).powi(4) } else { 0.0 })
        .collect();
    let num_pos = pos.iter().sum::<f32>().max(1.0);
    let pos = Tensor::<4>::from_data(TensorData::new(pos, shape), &device);
    let neg_weight = Tensor::<4>::from_data(TensorData::new(neg_weight, shape), &device);
    let one_minus = p.clone().neg() + 1.0;
    let pos_loss = p.clone().log() * one_minus.clone().powi_scalar(2) * pos;
    let neg_loss = one_minus.log() * p.powi_scalar(2) * neg_weight;
    (pos_loss.sum() + neg_loss.sum()).neg() / num_pos as f64
}

/// `[n, C]`: the vectors of `map: [B, C, h, w]` at the flat cells `flat` (`b * h * w + y * w
/// + x`), FairMOT's `_tranpose_and_gather_feat`.
pub fn gather_cells(map: Tensor<4>, flat: Vec<i64>) -> Tensor<2> {
    let device = map.device();
    let [b, c, h, w] = map.dims();
    let n = flat.len();
    let idx = Tensor::<1, Int>::from_data(TensorData::new(flat, [n]), &device);
    map.permute([0, 2, 3, 1])
        .reshape([b * h * w, c])
        .select(0, idx)
}

/// Flat cells of the object slots in use and their slot numbers.
fn object_cells(t: &FairMotTargets) -> (Vec<i64>, Vec<usize>) {
    let cells = (t.grid[0] * t.grid[1]) as i64;
    t.objects()
        .map(|(b, k)| {
            let slot = b * t.max_objects + k;
            (b as i64 * cells + t.index[slot], slot)
        })
        .unzip()
}

/// CenterNet's `RegL1Loss`: `map: [B, C, h, w]` at each object's centre against `values`
/// (`[B, max_objects, C]`, the targets' `size` or `offset`) -> `[1]`.
pub fn masked_l1(map: Tensor<4>, targets: &FairMotTargets, values: &[f32]) -> Tensor<1> {
    let device = map.device();
    let c = map.dims()[1];
    let (cells, slots) = object_cells(targets);
    let n = cells.len();
    if n == 0 {
        return Tensor::zeros([1], &device);
    }
    let want: Vec<f32> = slots
        .iter()
        .flat_map(|&s| values[s * c..(s + 1) * c].iter().copied())
        .collect();
    let want = Tensor::<2>::from_data(TensorData::new(want, [n, c]), &device);
    let pred = gather_cells(map, cells);
    (pred - want).abs().sum() / ((c * n) as f64 + 1e-4)
}

/// Rows of `x: [n, D]` divided by their L2 norm (at least 1e-12, PyTorch's
/// `F.normalize`).
pub fn l2_normalise(x: Tensor<2>) -> Tensor<2> {
    let norm = x.clone().powi_scalar(2).sum_dim(1).sqrt().clamp_min(1e-12);
    x / norm
}

/// The identity classification loss: the embedding at each object's centre that has an
/// identity, L2-normalised, times `emb_scale`, through `classifier`, cross-entropy against
/// the identity, mean -> `[1]`.
pub fn id_loss(
    embedding: Tensor<4>,
    classifier: &Linear,
    targets: &FairMotTargets,
    emb_scale: f64,
) -> Tensor<1> {
    let device = embedding.device();
    let (cells, slots) = object_cells(targets);
    let (cells, ids): (Vec<i64>, Vec<i64>) = cells
        .into_iter()
        .zip(slots)
        .filter(|&(_, s)| targets.ids[s] >= 0)
        .map(|(c, s)| (c, targets.ids[s]))
        .unzip();
    let m = cells.len();
    if m == 0 {
        return Tensor::zeros([1], &device);
    }
    let e = l2_normalise(gather_cells(embedding, cells)) * emb_scale;
    let logits = classifier.forward(e);
    let ids = Tensor::<2, Int>::from_data(TensorData::new(ids, [m, 1]), &device);
    log_softmax(logits, 1).gather(1, ids).sum().neg() / m as f64
}

/// FairMOT's uncertainty weighting `0.5 (exp(-s_det) L_det + exp(-s_id) L_id + s_det +
/// s_id)` of `[1]` tensors.
pub fn uncertainty_weighting(
    det: Tensor<1>,
    id: Tensor<1>,
    s_det: Tensor<1>,
    s_id: Tensor<1>,
) -> Tensor<1> {
    (s_det.clone().neg().exp() * det + s_id.clone().neg().exp() * id + s_det + s_id) * 0.5
}

fn value(t: &Tensor<1>) -> f32 {
    to_f32(t.clone().detach())[0]
}

impl FairMotLossConfig {
    /// The loss of a batch: `out` from `model.forward` on images of the size `targets`
    /// were built for.
    pub fn compute(
        &self,
        model: &FairMot,
        out: &FairMotOutput,
        targets: &FairMotTargets,
    ) -> Result<FairMotLossOutput, ModelError> {
        let [b, _, h, w] = out.heatmap.dims();
        let want = [targets.batch, 1, targets.grid[0], targets.grid[1]];
        if [b, 1, h, w] != want {
            return Err(ModelError::Shape {
                what: "FairMOT targets",
                expected: format!("{:?} (the heatmap's shape)", [b, 1, h, w]),
                got: format!("{want:?}"),
            });
        }
        let num_ids = model.id_classifier.weight.dims()[1];
        for (i, k) in targets.objects() {
            let id = targets.ids[i * targets.max_objects + k];
            if id >= num_ids as i64 {
                return Err(ModelError::Target {
                    image: i,
                    index: k,
                    message: format!("identity {id} is not < num_ids {num_ids}"),
                });
            }
        }
        let heatmap = focal_loss(out.heatmap.clone(), &targets.heatmap);
        let size = masked_l1(out.size.clone(), targets, &targets.size);
        let offset = masked_l1(out.offset.clone(), targets, &targets.offset);
        let emb_scale = std::f64::consts::SQRT_2 * ((num_ids as f64) - 1.0).ln();
        let id = id_loss(
            out.embedding.clone(),
            &model.id_classifier,
            targets,
            emb_scale,
        );
        let det = heatmap.clone() * self.heatmap_weight
            + size.clone() * self.size_weight
            + offset.clone() * self.offset_weight;
        let s_det = model.uncertainty.s_det.val();
        let s_id = model.uncertainty.s_id.val();
        let total = uncertainty_weighting(det.clone(), id.clone(), s_det.clone(), s_id.clone());
        let parts = FairMotLossParts {
            total: value(&total),
            det: value(&det),
            heatmap: value(&heatmap),
            size: value(&size),
            offset: value(&offset),
            id: value(&id),
            s_det: value(&s_det),
            s_id: value(&s_id),
        };
        Ok(FairMotLossOutput { total, parts })
    }
}

#[cfg(test)]
mod tests {
    use super::super::FairMotConfig;
    use super::super::target::{FairMotImage, MAX_OBJECTS};
    use super::*;
    use crate::backend::testing::uniform;
    use burn::module::Param;
    use motdetr_geometry::BoxXywh;

    fn t4(v: Vec<f32>, shape: [usize; 4], device: &Device) -> Tensor<4> {
        Tensor::from_data(TensorData::new(v, shape), device)
    }

    fn sig(x: f64) -> f64 {
        1.0 / (1.0 + (-x).exp())
    }

    /// A peak cell (y = 1), an off-peak cell inside a Gaussian (y = 0.5), a background
    /// cell whose sigmoid hits the clamp; and the same without any peak (divided by 1).
    #[test]
    fn focal_loss_at_a_peak_and_off_peak() {
        let device = Device::flex();
        let logits = t4(vec![0.3, 1.0, -20.0, 2.0], [1, 1, 2, 2], &device);
        let got = to_f32(focal_loss(logits.clone(), &[1.0, 0.5, 0.0, 1.0]))[0] as f64;
        let p0 = sig(0.3);
        let p1 = sig(1.0);
        let p2 = 1e-4f64; // sigmoid(-20) ~ 2e-9, clamped
        let p3 = sig(2.0);
        let pos = (1.0 - p0).powi(2) * p0.ln() + (1.0 - p3).powi(2) * p3.ln();
        let neg = 0.5f64.powi(4) * p1 * p1 * (1.0 - p1).ln() + p2 * p2 * (1.0 - p2).ln();
        let want = -(pos + neg) / 2.0;
        assert!(
            (got - want).abs() < 1e-6 * want.abs().max(1.0),
            "{got} vs {want}"
        );
        let none = to_f32(focal_loss(logits, &[0.9, 0.5, 0.0, 0.0]))[0] as f64;
        let want = -(0.1f64.powi(4) * p0 * p0 * (1.0 - p0).ln()
            + 0.5f64.powi(4) * p1 * p1 * (1.0 - p1).ln()
            + p2 * p2 * (1.0 - p2).ln()
            + p3 * p3 * (1.0 - p3).ln());
        assert!((none - want).abs() < 1e-6, "{none} vs {want}");
    }

    /// Targets with one object in each of two images and an unused slot whose values
    /// would change the loss if it counted.
    fn two_objects() -> FairMotTargets {
        let mut t = FairMotTargets::new(
            &[FairMotImage::default(), FairMotImage::default()],
            [8, 12],
            3,
        )
        .unwrap();
        // grid 2 x 3; image 0 slot 1 at cell 4, image 1 slot 0 at cell 2.
        for (slot, cell, id) in [(1usize, 4i64, 2i64), (3, 2, -1)] {
            t.mask[slot] = 1.0;
            t.index[slot] = cell;
            t.ids[slot] = id;
        }
        t.offset[2..4].copy_from_slice(&[0.25, 0.75]);
        t.offset[6..8].copy_from_slice(&[0.5, 0.0]);
        t.offset[0..2].copy_from_slice(&[9.0, 9.0]); // slot 0: unused
        t
    }

    #[test]
    fn l1_counts_masked_objects_only() {
        let device = Device::flex();
        let t = two_objects();
        assert_eq!(t.grid, [2, 3]);
        let values: Vec<f32> = (0..2 * 2 * 6).map(|i| i as f32 * 0.1).collect();
        let map = t4(values.clone(), [2, 2, 2, 3], &device);
        let got = to_f32(masked_l1(map, &t, &t.offset))[0] as f64;
        // Image 0 cell 4: channels (0.4, 1.0); image 1 cell 2: (1.4, 2.0).
        let at = |b: usize, c: usize, cell: usize| values[b * 12 + c * 6 + cell] as f64;
        assert!((at(0, 0, 4) - 0.4).abs() < 1e-6 && (at(1, 1, 2) - 2.0).abs() < 1e-6);
        let sum = (at(0, 0, 4) - 0.25).abs()
            + (at(0, 1, 4) - 0.75).abs()
            + (at(1, 0, 2) - 0.5).abs()
            + (at(1, 1, 2) - 0.0).abs();
        let want = sum / (2.0 * 2.0 + 1e-4);
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
    }

    /// Three objects, one without an identity: the mean over the two others of the
    /// cross-entropy of `W (s e / |e|) + b`, by hand.
    #[test]
    fn id_cross_entropy_ignores_missing_identities() {
        let device = Device::flex();
        let mut t = FairMotTargets::new(&[FairMotImage::default()], [4, 12], 3).unwrap();
        // grid 1 x 3, one object per cell; identities 1, none, 0.
        for (slot, id) in [(0usize, 1i64), (1, -1), (2, 0)] {
            t.mask[slot] = 1.0;
            t.index[slot] = slot as i64;
            t.ids[slot] = id;
        }
        // D = 2: cell embeddings (3, 4), (1, 0), (0, -2).
        let emb = t4(vec![3.0, 1.0, 0.0, 4.0, 0.0, -2.0], [1, 2, 1, 3], &device);
        let w = [[0.5f32, -1.0, 0.2], [0.3, 0.8, -0.4]]; // [D, num_ids]
        let bias = [0.1f32, 0.0, -0.2];
        let classifier = Linear {
            weight: Param::from_tensor(Tensor::from_data(
                TensorData::new(w.concat(), [2, 3]),
                &device,
            )),
            bias: Some(Param::from_tensor(Tensor::from_data(
                TensorData::new(bias.to_vec(), [3]),
                &device,
            ))),
        };
        let scale = 2f64.sqrt() * 2f64.ln(); // nID = 3
        let got = to_f32(id_loss(emb, &classifier, &t, scale))[0] as f64;
        let ce = |e: [f64; 2], id: usize| {
            let n = (e[0] * e[0] + e[1] * e[1]).sqrt();
            let e = [scale * e[0] / n, scale * e[1] / n];
            let z: Vec<f64> = (0..3)
                .map(|k| e[0] * w[0][k] as f64 + e[1] * w[1][k] as f64 + bias[k] as f64)
                .collect();
            z.iter().map(|v| v.exp()).sum::<f64>().ln() - z[id]
        };
        let want = (ce([3.0, 4.0], 1) + ce([0.0, -2.0], 0)) / 2.0;
        assert!((got - want).abs() < 1e-5, "{got} vs {want}");
    }

    #[test]
    fn uncertainty_formula() {
        let device = Device::flex();
        let s = |v: f32| Tensor::<1>::from_data(TensorData::new(vec![v], [1]), &device);
        let got = to_f32(uncertainty_weighting(s(2.0), s(3.0), s(-1.85), s(-1.05)))[0] as f64;
        let want = 0.5 * (1.85f64.exp() * 2.0 + 1.05f64.exp() * 3.0 - 1.85 - 1.05);
        assert!((got - want).abs() < 1e-5, "{got} vs {want}");
        // The gradients in closed form: d/ds_det = 0.5 (1 - exp(-s_det) L_det), and
        // d/dL_det = 0.5 exp(-s_det).
        let ad = device.autodiff();
        let leaf =
            |v: f32| Tensor::<1>::from_data(TensorData::new(vec![v], [1]), &ad).require_grad();
        let (det, s_det) = (leaf(2.0), leaf(-1.85));
        let total = uncertainty_weighting(det.clone(), leaf(3.0), s_det.clone(), leaf(-1.05));
        let grads = total.backward();
        let g = |t: &Tensor<1>| to_f32(t.grad(&grads).unwrap())[0] as f64;
        assert!((g(&s_det) - 0.5 * (1.0 - 1.85f64.exp() * 2.0)).abs() < 1e-5);
        assert!((g(&det) - 0.5 * 1.85f64.exp()).abs() < 1e-5);
    }

    /// The whole loss on a network: parts combine as the formula says, empty targets give
    /// a finite loss without box or ID terms, wrong shapes and identities are errors.
    #[test]
    fn loss_of_a_network_combines_its_parts() {
        let device = Device::flex();
        let cfg = FairMotConfig::preset("fairmot-tiny")
            .unwrap()
            .with_num_ids(4);
        let model = cfg.init_seeded(&device, 9);
        let rgb = uniform([2, 3, 48, 64], 3, &device);
        let out = model.forward(rgb);
        let images = vec![
            FairMotImage {
                boxes: vec![
                    BoxXywh::new(4.0, 6.0, 20.0, 16.0),
                    BoxXywh::new(30.0, 20.0, 12.0, 24.0),
                ],
                ids: vec![Some(1), None],
            },
            FairMotImage {
                boxes: vec![BoxXywh::new(10.0, 10.0, 30.0, 30.0)],
                ids: vec![Some(3)],
            },
        ];
        let t = FairMotTargets::new(&images, [48, 64], MAX_OBJECTS).unwrap();
        let loss = FairMotLossConfig::new().compute(&model, &out, &t).unwrap();
        let p = loss.parts;
        assert!((p.det - (p.heatmap + 0.1 * p.size + p.offset)).abs() < 1e-5 * p.det.max(1.0));
        let want = 0.5 * ((-p.s_det).exp() * p.det + (-p.s_id).exp() * p.id + p.s_det + p.s_id);
        assert!((p.total - want).abs() < 1e-4 * want.abs().max(1.0));
        assert!(p.heatmap > 0.0 && p.size > 0.0 && p.id > 0.0);
        assert_eq!((p.s_det, p.s_id), (-1.85, -1.05));
        let empty = FairMotTargets::new(&vec![FairMotImage::default(); 2], [48, 64], 10).unwrap();
        let l = FairMotLossConfig::new()
            .compute(&model, &out, &empty)
            .unwrap();
        assert!(l.parts.total.is_finite() && l.parts.size == 0.0 && l.parts.id == 0.0);
        let small = FairMotTargets::new(&images, [32, 64], 10).unwrap();
        assert!(matches!(
            FairMotLossConfig::new().compute(&model, &out, &small),
            Err(ModelError::Shape { .. })
        ));
        let mut bad = images.clone();
        bad[1].ids[0] = Some(4);
        let bad = FairMotTargets::new(&bad, [48, 64], 10).unwrap();
        assert!(matches!(
            FairMotLossConfig::new().compute(&model, &out, &bad),
            Err(ModelError::Target {
                image: 1,
                index: 0,
                ..
            })
        ));
    }
}
