//! The DETR encoder-decoder, PyTorch `nn.Transformer(norm_first=True)` semantics.
//!
//! Burn 0.22's `burn::nn::transformer` layers match PyTorch's pre-norm layers exactly
//! (`x + dropout(attn(norm(x)))`, `x + dropout(ffn(norm(x)))`, cross-attention in the
//! decoder, ReLU selectable, dropout inside the FFN and on the attention weights), so they
//! are used as they are. Two things are added here:
//!
//! * the final LayerNorms (`nn.Transformer` ends both stacks with one; Burn's stacks don't);
//! * the decoder is kept as one single-layer `TransformerDecoder` per layer, because Burn's
//!   stack returns only the last layer's output and the optional auxiliary losses need each
//!   layer's (DETR's `return_intermediate`).
//!
//! The positional information is placed as in the MOT-DETR code: the sine encoding is added
//! once to the encoder input (`src = features + pos`) and the queries are the decoder input
//! itself, exactly Burn's (and PyTorch's) layer. (DETR's own placement, positions on the
//! queries and keys of every attention layer, was measured on the overfitting check, did not
//! help and was removed: docs/FINDINGS.md, "The overfitting check, variant by variant".)
//!
//! Without autodiff (inference, validation) the layers run through this module's own
//! layer functions, whose attention is one fused kernel (scores, softmax, weighted sum):
//! `crate::attention` on flex, Burn's `attention` op on other devices. Training keeps Burn's
//! `MultiHeadAttention`, whose dropout on the attention weights a fused kernel does not have.

use burn::module::Module;
use burn::nn::activation::ActivationConfig;
use burn::nn::attention::{MhaInput, MultiHeadAttention};
use burn::nn::transformer::{
    TransformerDecoder, TransformerDecoderConfig, TransformerDecoderInput, TransformerDecoderLayer,
    TransformerEncoder, TransformerEncoderConfig, TransformerEncoderInput, TransformerEncoderLayer,
};
use burn::nn::{LayerNorm, LayerNormConfig};
use burn::prelude::*;
use burn::tensor::module::attention;
use burn::tensor::ops::AttentionModuleOptions;

use burn::nn::transformer::PositionWiseFeedForward;

use crate::dropout::dropout;
use crate::flex_kernels::{is_flex_f32, is_flex_training};

/// Transformer hyper-parameters.
#[derive(Config, Debug)]
pub struct TransformerConfig {
    /// Token width `d_model` (= `2C`).
    pub d_model: usize,
    /// Attention heads (paper: 8).
    pub n_heads: usize,
    /// Feed-forward hidden width (paper: 2048).
    pub d_ff: usize,
    /// Encoder layers.
    pub encoder_layers: usize,
    /// Decoder layers.
    pub decoder_layers: usize,
    /// Dropout in attention, FFN and residual branches (paper: 0.1).
    #[config(default = 0.1)]
    pub dropout: f64,
}

impl TransformerConfig {
    fn encoder_config(&self, n_layers: usize) -> TransformerEncoderConfig {
        TransformerEncoderConfig::new(self.d_model, self.d_ff, self.n_heads, n_layers)
            .with_dropout(self.dropout)
            .with_norm_first(true)
            .with_activation(ActivationConfig::Relu)
    }

    fn decoder_config(&self) -> TransformerDecoderConfig {
        TransformerDecoderConfig::new(self.d_model, self.d_ff, self.n_heads, 1)
            .with_dropout(self.dropout)
            .with_norm_first(true)
            .with_activation(ActivationConfig::Relu)
    }

    /// Burn's default initialisation (Kaiming-uniform, like PyTorch's `nn.Linear`; PyTorch's
    /// `nn.Transformer` re-initialises its matrices Xavier-uniform). Either trains from
    /// scratch; ImageNet weights exist only for the backbones.
    pub fn init(&self, device: &Device) -> Transformer {
        Transformer {
            encoder: self.encoder_config(self.encoder_layers).init(device),
            encoder_norm: LayerNormConfig::new(self.d_model).init(device),
            decoder: (0..self.decoder_layers)
                .map(|_| self.decoder_config().init(device))
                .collect(),
            decoder_norm: LayerNormConfig::new(self.d_model).init(device),
        }
    }
}

/// Pre-norm encoder-decoder with final LayerNorms.
#[derive(Module, Debug)]
pub struct Transformer {
    pub encoder: TransformerEncoder,
    pub encoder_norm: LayerNorm,
    /// One single-layer decoder per layer (see the module docs).
    pub decoder: Vec<TransformerDecoder>,
    pub decoder_norm: LayerNorm,
}

impl Transformer {
    /// * `tokens`: `[B, S, d]` image tokens;
    /// * `pos`: `[S, d]` their sine positional encoding;
    /// * `queries`: `[N, d]` the learnable object queries.
    ///
    /// Returns the decoder output of every layer after the final norm, last layer last:
    /// `decoder_layers` tensors `[B, N, d]`. Only the last is needed without auxiliary losses,
    /// and `all_layers = false` returns just that one.
    pub fn forward(
        &self,
        tokens: Tensor<3>,
        pos: Tensor<2>,
        queries: Tensor<2>,
        all_layers: bool,
    ) -> Vec<Tensor<3>> {
        let b = tokens.dims()[0];
        let [n, d] = queries.dims();
        let memory = self.encode(tokens, pos.clone());
        self.decode(
            memory,
            queries.unsqueeze_dim::<3>(0).expand([b, n, d]),
            all_layers,
        )
    }

    /// The encoder: `tokens: [B, S, d]`, `pos: [S, d]` -> memory `[B, S, d]` (after the
    /// final norm).
    pub fn encode(&self, tokens: Tensor<3>, pos: Tensor<2>) -> Tensor<3> {
        let [b, s, d] = tokens.dims();
        let pos = pos.unsqueeze_dim::<3>(0).expand([b, s, d]);
        if own_layers(&tokens.device()) {
            let mut x = tokens + pos;
            for layer in &self.encoder.layers {
                x = encoder_layer(layer, x);
            }
            self.encoder_norm.forward(x)
        } else {
            self.encoder_norm.forward(
                self.encoder
                    .forward(TransformerEncoderInput::new(tokens + pos)),
            )
        }
    }

    /// The decoder: `memory: [B, S, d]`, `queries: [B, N, d]` (per image, so that they can
    /// carry per-image positions) -> the outputs of [`Self::forward`]. The image positions
    /// entered with the encoder input, so the decoder does not take them.
    pub fn decode(
        &self,
        memory: Tensor<3>,
        queries: Tensor<3>,
        all_layers: bool,
    ) -> Vec<Tensor<3>> {
        let mut x = queries;
        let mut outputs = Vec::new();
        let last = self.decoder.len().saturating_sub(1);
        for i in 0..self.decoder.len() {
            x = self.decode_layer(i, x, memory.clone());
            if all_layers || i == last {
                outputs.push(self.decoder_norm.forward(x.clone()));
            }
        }
        if self.decoder.is_empty() {
            outputs.push(self.decoder_norm.forward(x));
        }
        outputs
    }
}

impl Transformer {
    /// Decoder layer `i` alone: `x: [B, N, d]` (its input, before the final norm) ->
    /// `[B, N, d]`. What [`Self::decode`] runs per layer.
    pub fn decode_layer(&self, i: usize, x: Tensor<3>, memory: Tensor<3>) -> Tensor<3> {
        let layer = &self.decoder[i];
        if own_layers(&memory.device()) {
            decoder_layer(&layer.layers[0], x, memory)
        } else {
            layer.forward(TransformerDecoderInput::new(x, memory))
        }
    }
}

/// Whether the default placement runs this module's own layer functions: without autodiff
/// (their attention is one fused kernel) and when training on flex with the training kernels
/// (attention and dropout are [`crate::attention_grad`] and [`crate::dropout`]); elsewhere
/// under autodiff, Burn's layers.
fn own_layers(device: &Device) -> bool {
    !device.is_autodiff() || is_flex_training(device)
}

/// Multi-head attention `[B, Sq, d]`, `[B, Sk, d]`, `[B, Sk, d]` -> `[B, Sq, d]`: the
/// projections around one fused attention. Training on flex (with the training kernels):
/// [`crate::attention_grad`], dropout on the weights included; under autodiff elsewhere:
/// Burn's `MultiHeadAttention`; otherwise this crate's kernel on flex (`crate::attention`),
/// Burn's `attention` op elsewhere (no masks here; scale `1 / sqrt(d_k)`, as the module's).
fn attend(mha: &MultiHeadAttention, q: Tensor<3>, k: Tensor<3>, v: Tensor<3>) -> Tensor<3> {
    let device = q.device();
    if is_flex_training(&device) && !mha.quiet_softmax {
        let (pq, pk, pv) = (
            mha.query.forward(q.clone()),
            mha.key.forward(k.clone()),
            mha.value.forward(v.clone()),
        );
        let p = crate::dropout::active_probability(&mha.dropout, &device);
        if let Some(context) =
            crate::attention_grad::multi_head_attention(&pq, &pk, &pv, mha.n_heads, p)
        {
            return mha.output.forward(context);
        }
    }
    if device.is_autodiff() || mha.quiet_softmax {
        return mha.forward(MhaInput::new(q, k, v)).context;
    }
    let [b, sq, d] = q.dims();
    let sk = k.dims()[1];
    let (q, k, v) = (
        mha.query.forward(q),
        mha.key.forward(k),
        mha.value.forward(v),
    );
    let context = if is_flex_f32(&q) && is_flex_f32(&k) && is_flex_f32(&v) {
        crate::attention::multi_head_attention(q, k, v, mha.n_heads)
    } else {
        let heads =
            |x: Tensor<3>, s: usize| x.reshape([b, s, mha.n_heads, mha.d_k]).swap_dims(1, 2);
        attention(
            heads(q, sq),
            heads(k, sk),
            heads(v, sk),
            None,
            None,
            AttentionModuleOptions::default(),
        )
        .swap_dims(1, 2)
        .reshape([b, sq, d])
    };
    mha.output.forward(context)
}

/// A pre-norm encoder layer (Burn's / PyTorch's `norm_first` layer). Burn's layer names its
/// norms `norm_2` (before attention) and `norm_1` (before the FFN).
fn encoder_layer(layer: &TransformerEncoderLayer, x: Tensor<3>) -> Tensor<3> {
    let r = layer.norm_2.forward(x.clone());
    let attn = attend(&layer.mha, r.clone(), r.clone(), r);
    let x = x + dropout(&layer.dropout, attn);
    let r = layer.norm_1.forward(x.clone());
    x + dropout(&layer.dropout, feed_forward(&layer.pwff, r))
}

/// Burn's `PositionWiseFeedForward::forward` (linear, activation, dropout, linear) with this
/// crate's [`dropout`].
fn feed_forward(pwff: &PositionWiseFeedForward, x: Tensor<3>) -> Tensor<3> {
    let x = pwff.activation.forward(pwff.linear_inner.forward(x));
    pwff.linear_outer.forward(dropout(&pwff.dropout, x))
}

/// A pre-norm decoder layer: `[B, N, d]` target, `[B, S, d]` memory. Burn's norms: `norm_3`
/// before self-attention, `norm_1` before cross-attention, `norm_2` before the FFN.
fn decoder_layer(layer: &TransformerDecoderLayer, tgt: Tensor<3>, memory: Tensor<3>) -> Tensor<3> {
    let r = layer.norm_3.forward(tgt.clone());
    let attn = attend(&layer.self_attn, r.clone(), r.clone(), r);
    let tgt = tgt + dropout(&layer.dropout, attn);
    let r = layer.norm_1.forward(tgt.clone());
    let attn = attend(&layer.cross_attn, r, memory.clone(), memory);
    let tgt = tgt + dropout(&layer.dropout, attn);
    let r = layer.norm_2.forward(tgt.clone());
    tgt + dropout(&layer.dropout, feed_forward(&layer.pwff, r))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::testing::{reseeded, uniform};
    use burn::tensor::Tolerance;

    /// This module's layers must be Burn's layers: this pins which of Burn's norms sits
    /// where, and (on flex, without autodiff) that the fused attention equals Burn's
    /// `MultiHeadAttention`.
    #[test]
    fn own_layers_equal_burns_layers() {
        let device = Device::flex();
        let cfg = TransformerConfig::new(16, 4, 32, 1, 1).with_dropout(0.0);
        let t = reseeded(cfg.init(&device), 1);
        let x = uniform([2, 6, 16], 1, &device);
        let tgt = uniform([2, 3, 16], 2, &device);
        let enc = &t.encoder.layers[0];
        let burn = enc.forward(x.clone(), None, None).into_data();
        encoder_layer(enc, x.clone())
            .into_data()
            .assert_approx_eq::<f32>(&burn, Tolerance::absolute(1e-5));
        let dec = &t.decoder[0].layers[0];
        let burn = t.decoder[0]
            .forward(TransformerDecoderInput::new(tgt.clone(), x.clone()))
            .into_data();
        decoder_layer(dec, tgt, x)
            .into_data()
            .assert_approx_eq::<f32>(&burn, Tolerance::absolute(1e-5));
    }

    /// Inference (own layers, fused attention) and training devices (Burn's layers and
    /// `MultiHeadAttention`) compute the same transformer.
    #[test]
    fn inference_and_autodiff_paths_agree() {
        let cfg = TransformerConfig::new(16, 4, 32, 2, 2).with_dropout(0.0);
        let device = Device::flex();
        let t = reseeded(cfg.init(&device), 2);
        let tokens = uniform([2, 7, 16], 3, &device);
        let pos = uniform([7, 16], 4, &device);
        let queries = uniform([3, 16], 5, &device);
        let inference = t.forward(tokens.clone(), pos.clone(), queries.clone(), true);
        let ad = Device::flex().autodiff();
        let t_ad = t.clone().fork(&ad);
        let training = t_ad.forward(
            tokens.to_device(&ad),
            pos.to_device(&ad),
            queries.to_device(&ad),
            true,
        );
        assert_eq!(inference.len(), training.len());
        for (a, b) in inference.into_iter().zip(training) {
            a.into_data().assert_approx_eq::<f32>(
                &b.to_device(&device).into_data(),
                Tolerance::absolute(1e-5),
            );
        }
    }
}
