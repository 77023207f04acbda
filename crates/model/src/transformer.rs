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
//! The positional encoding is added once to the encoder input (the MOT-DETR code passes the
//! sum `features + pos` as `src`; DETR proper re-adds it in every attention layer), and the
//! learnable queries are the decoder input itself (no separate query positional embedding).

use burn::module::Module;
use burn::nn::activation::ActivationConfig;
use burn::nn::transformer::{
    TransformerDecoder, TransformerDecoderConfig, TransformerDecoderInput, TransformerEncoder,
    TransformerEncoderConfig, TransformerEncoderInput,
};
use burn::nn::{LayerNorm, LayerNormConfig};
use burn::prelude::*;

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
    /// * `src`: `[B, S, d]` image tokens with the positional encoding already added;
    /// * `queries`: `[B, N, d]` decoder input.
    ///
    /// Returns the decoder output of every layer after the final norm, last layer last:
    /// `decoder_layers` tensors `[B, N, d]`. Only the last is needed without auxiliary losses,
    /// and `all_layers = false` returns just that one.
    pub fn forward(&self, src: Tensor<3>, queries: Tensor<3>, all_layers: bool) -> Vec<Tensor<3>> {
        let memory = self
            .encoder_norm
            .forward(self.encoder.forward(TransformerEncoderInput::new(src)));
        let mut x = queries;
        let mut outputs = Vec::new();
        let last = self.decoder.len().saturating_sub(1);
        for (i, layer) in self.decoder.iter().enumerate() {
            x = layer.forward(TransformerDecoderInput::new(x, memory.clone()));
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
