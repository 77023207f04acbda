//! Prediction heads on the decoder output (shared by all queries and, with auxiliary
//! losses, by all decoder layers).
//!
//! * class: `Linear(d, classes + 1)`, the last logit is "background" (no object);
//! * box: MLP `d-d-d-4`, ReLU between layers, sigmoid at the end: normalised
//!   `(cx, cy, w, h)` in `[0, 1]` of the image;
//! * re-ID: MLP `d-d-128`, ReLU between layers: the appearance embedding used by the tracker
//!   (not L2-normalised; the tracker's cosine distance normalises);
//! * ID classifier: `Linear(128, num_ids)` on the embedding, a training-time-only head over
//!   the training set's identities (FairMOT's re-ID loss), on the raw embedding as in the
//!   MOT-DETR code (FairMOT's normalised variant was measured and not adopted:
//!   docs/FINDINGS.md, "FairMOT's normalised ID head").

use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::{relu, sigmoid};

/// A stack of linear layers with ReLU between them (DETR's `MLP`).
#[derive(Module, Debug)]
pub struct Mlp {
    pub layers: Vec<Linear>,
}

impl Mlp {
    /// `dims = [in, hidden..., out]`.
    pub fn new(dims: &[usize], device: &Device) -> Self {
        Self {
            layers: dims
                .windows(2)
                .map(|w| LinearConfig::new(w[0], w[1]).init(device))
                .collect(),
        }
    }

    /// `[.., in]` -> `[.., out]`.
    pub fn forward<const D: usize>(&self, x: Tensor<D>) -> Tensor<D> {
        let last = self.layers.len().saturating_sub(1);
        let mut x = x;
        for (i, layer) in self.layers.iter().enumerate() {
            x = layer.forward(x);
            if i < last {
                x = relu(x);
            }
        }
        x
    }
}

/// Head sizes.
#[derive(Config, Debug)]
pub struct HeadsConfig {
    /// Decoder width `d`.
    pub d_model: usize,
    /// Object classes, without background (tomatoes: 1).
    pub num_classes: usize,
    /// Embedding width (paper: 128).
    pub reid_dim: usize,
    /// Training identities for the ID classifier.
    pub num_ids: usize,
}

impl HeadsConfig {
    pub fn init(&self, device: &Device) -> Heads {
        let d = self.d_model;
        Heads {
            class: LinearConfig::new(d, self.num_classes + 1).init(device),
            bbox: Mlp::new(&[d, d, d, 4], device),
            reid: Mlp::new(&[d, d, self.reid_dim], device),
            id_classifier: LinearConfig::new(self.reid_dim, self.num_ids.max(1)).init(device),
        }
    }
}

/// The four heads.
#[derive(Module, Debug)]
pub struct Heads {
    pub class: Linear,
    pub bbox: Mlp,
    pub reid: Mlp,
    pub id_classifier: Linear,
}

/// Per-query outputs of the heads for one decoder layer.
#[derive(Debug, Clone)]
pub struct HeadOutputs {
    /// `[B, N, classes + 1]` class logits, background last.
    pub logits: Tensor<3>,
    /// `[B, N, 4]` normalised `(cx, cy, w, h)`.
    pub boxes: Tensor<3>,
}

impl Heads {
    /// Class and box predictions for decoder output `hs: [B, N, d]`.
    ///
    /// With `reference: [1 or B, N, 2]` (reference points as logits of `(cx, cy)`, shared by
    /// the batch or per image), the box MLP predicts the centre as an offset from the
    /// reference before the sigmoid (Deformable DETR's `inverse_sigmoid(reference) + delta`);
    /// width and height as without.
    pub fn detect(&self, hs: Tensor<3>, reference: Option<Tensor<3>>) -> HeadOutputs {
        let raw = self.bbox.forward(hs.clone());
        let raw = match reference {
            // [_, N, 2] -> [_, N, 4] with zero offsets for (w, h).
            Some(r) => raw + Tensor::cat(vec![r.clone(), r.zeros_like()], 2),
            None => raw,
        };
        HeadOutputs {
            logits: self.class.forward(hs),
            boxes: sigmoid(raw),
        }
    }

    /// `[B, N, d]` -> `[B, N, reid_dim]` embeddings.
    pub fn embed(&self, hs: Tensor<3>) -> Tensor<3> {
        self.reid.forward(hs)
    }

    /// `[B, N, reid_dim]` -> `[B, N, num_ids]` identity logits.
    pub fn classify_ids(&self, embeddings: Tensor<3>) -> Tensor<3> {
        self.id_classifier.forward(embeddings)
    }
}
