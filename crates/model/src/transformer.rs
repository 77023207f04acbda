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
//! Two placements of the positional information, chosen by [`TransformerConfig::positions_every_layer`]:
//!
//! * `false` (the MOT-DETR code, the paper presets): the positional encoding is added once to
//!   the encoder input (`src = features + pos`) and the learnable queries are the decoder
//!   input itself. This is exactly Burn's (and PyTorch's) layer;
//! * `true` (DETR's own code): the decoder starts from zeros, the sine encoding is added to
//!   the queries and keys of every encoder self-attention and to the keys of every decoder
//!   cross-attention, and the learnable queries (as query positions) to the queries and keys
//!   of every decoder self-attention and the queries of every cross-attention; values never
//!   carry positions. Same modules and parameters (Burn's layers, run by [`Transformer`]'s own
//!   forward), so it is a switch, not another network. It lets queries bind to places from
//!   the first iterations, which the small CPU presets need (see `config.rs`).

use burn::module::Module;
use burn::nn::activation::ActivationConfig;
use burn::nn::attention::MhaInput;
use burn::nn::transformer::{
    TransformerDecoder, TransformerDecoderConfig, TransformerDecoderInput, TransformerDecoderLayer,
    TransformerEncoder, TransformerEncoderConfig, TransformerEncoderInput, TransformerEncoderLayer,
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
    /// DETR's positions in every attention layer instead of once at the input (module docs).
    #[config(default = false)]
    pub positions_every_layer: bool,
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
            positions_every_layer: self.positions_every_layer,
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
    /// See [`TransformerConfig::positions_every_layer`].
    pub positions_every_layer: bool,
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
            pos,
            queries.unsqueeze_dim::<3>(0).expand([b, n, d]),
            all_layers,
        )
    }

    /// The encoder: `tokens: [B, S, d]`, `pos: [S, d]` -> memory `[B, S, d]` (after the
    /// final norm).
    pub fn encode(&self, tokens: Tensor<3>, pos: Tensor<2>) -> Tensor<3> {
        let [b, s, d] = tokens.dims();
        let pos = pos.unsqueeze_dim::<3>(0).expand([b, s, d]);
        if self.positions_every_layer {
            let mut x = tokens;
            for layer in &self.encoder.layers {
                x = encoder_layer_with_positions(layer, x, pos.clone());
            }
            self.encoder_norm.forward(x)
        } else {
            self.encoder_norm.forward(
                self.encoder
                    .forward(TransformerEncoderInput::new(tokens + pos)),
            )
        }
    }

    /// The decoder: `memory: [B, S, d]`, `pos: [S, d]`, `queries: [B, N, d]` (per image, so
    /// that they can carry per-image positions) -> the outputs of [`Self::forward`].
    pub fn decode(
        &self,
        memory: Tensor<3>,
        pos: Tensor<2>,
        queries: Tensor<3>,
        all_layers: bool,
    ) -> Vec<Tensor<3>> {
        let [b, s, d] = memory.dims();
        let (mut x, query_pos, pos) = if self.positions_every_layer {
            let pos = pos.unsqueeze_dim::<3>(0).expand([b, s, d]);
            (queries.zeros_like(), Some(queries), Some(pos))
        } else {
            (queries, None, None)
        };
        let mut outputs = Vec::new();
        let last = self.decoder.len().saturating_sub(1);
        for (i, layer) in self.decoder.iter().enumerate() {
            x = match (&query_pos, &pos) {
                (Some(qp), Some(p)) => decoder_layer_with_positions(
                    &layer.layers[0],
                    x,
                    memory.clone(),
                    qp.clone(),
                    p.clone(),
                ),
                _ => layer.forward(TransformerDecoderInput::new(x, memory.clone())),
            };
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

/// DETR's pre-norm encoder layer (`forward_pre`): positions on queries and keys only.
/// Burn's layer names its norms `norm_2` (before attention) and `norm_1` (before the FFN).
fn encoder_layer_with_positions(
    layer: &TransformerEncoderLayer,
    x: Tensor<3>,
    pos: Tensor<3>,
) -> Tensor<3> {
    let r = layer.norm_2.forward(x.clone());
    let qk = r.clone() + pos;
    let attn = layer.mha.forward(MhaInput::new(qk.clone(), qk, r)).context;
    let x = x + layer.dropout.forward(attn);
    let r = layer.norm_1.forward(x.clone());
    x + layer.dropout.forward(layer.pwff.forward(r))
}

/// DETR's pre-norm decoder layer: `[B, N, d]` target, `[B, S, d]` memory, `[B, N, d]` query
/// positions, `[B, S, d]` memory positions. Burn's norms: `norm_3` before self-attention,
/// `norm_1` before cross-attention, `norm_2` before the FFN.
fn decoder_layer_with_positions(
    layer: &TransformerDecoderLayer,
    tgt: Tensor<3>,
    memory: Tensor<3>,
    query_pos: Tensor<3>,
    pos: Tensor<3>,
) -> Tensor<3> {
    let r = layer.norm_3.forward(tgt.clone());
    let qk = r.clone() + query_pos.clone();
    let attn = layer
        .self_attn
        .forward(MhaInput::new(qk.clone(), qk, r))
        .context;
    let tgt = tgt + layer.dropout.forward(attn);
    let r = layer.norm_1.forward(tgt.clone());
    let attn = layer
        .cross_attn
        .forward(MhaInput::new(r + query_pos, memory.clone() + pos, memory))
        .context;
    let tgt = tgt + layer.dropout.forward(attn);
    let r = layer.norm_2.forward(tgt.clone());
    tgt + layer.dropout.forward(layer.pwff.forward(r))
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Distribution, Tolerance};

    /// With zero positions the DETR-style layers must be Burn's layers exactly: this pins
    /// which of Burn's norms sits where.
    #[test]
    fn every_layer_positions_reduce_to_burns_layers_at_zero_position() {
        let device = Device::flex();
        let cfg = TransformerConfig::new(16, 4, 32, 1, 1).with_dropout(0.0);
        let t = cfg.init(&device);
        let x = Tensor::<3>::random([2, 6, 16], Distribution::Default, &device);
        let tgt = Tensor::<3>::random([2, 3, 16], Distribution::Default, &device);
        let enc = &t.encoder.layers[0];
        let ours = encoder_layer_with_positions(enc, x.clone(), x.zeros_like());
        let burn = enc.forward(x.clone(), None, None);
        ours.into_data()
            .assert_approx_eq::<f32>(&burn.into_data(), Tolerance::absolute(1e-5));
        let dec = &t.decoder[0].layers[0];
        let ours = decoder_layer_with_positions(
            dec,
            tgt.clone(),
            x.clone(),
            tgt.zeros_like(),
            x.zeros_like(),
        );
        let burn = t.decoder[0].forward(TransformerDecoderInput::new(tgt, x));
        ours.into_data()
            .assert_approx_eq::<f32>(&burn.into_data(), Tolerance::absolute(1e-5));
    }

    /// The two placements differ, and in the DETR one the queries are positions only: with
    /// zero image positions and zero queries every query gives the same output.
    #[test]
    fn the_placements_differ_and_queries_act_as_positions() {
        let device = Device::flex();
        let base = TransformerConfig::new(16, 4, 32, 2, 2).with_dropout(0.0);
        let input = base.init(&device);
        let mut every = input.clone();
        every.positions_every_layer = true;
        let tokens = Tensor::<3>::random([1, 6, 16], Distribution::Default, &device);
        let pos = Tensor::<2>::random([6, 16], Distribution::Default, &device);
        let queries = Tensor::<2>::random([3, 16], Distribution::Default, &device);
        let a = input.forward(tokens.clone(), pos.clone(), queries.clone(), false);
        let b = every.forward(tokens.clone(), pos.clone(), queries, false);
        let diff = (a[0].clone() - b[0].clone())
            .abs()
            .max()
            .into_scalar::<f32>();
        assert!(diff > 1e-3, "placements gave the same output ({diff})");
        let out = every.forward(
            tokens,
            pos.zeros_like(),
            Tensor::zeros([3, 16], &device),
            true,
        );
        assert_eq!(out.len(), 2);
        let rows = out[1].clone().into_data().try_to_vec::<f32>().unwrap();
        for q in 1..3 {
            for k in 0..16 {
                assert!((rows[q * 16 + k] - rows[k]).abs() < 1e-5);
            }
        }
    }
}
