//! Network configuration and the named presets.
//!
//! | preset     | input     | backbone(s)        | C   | d_model | heads | FFN  | layers (enc + dec) | queries |
//! |------------|-----------|--------------------|-----|---------|-------|------|--------------------|---------|
//! | `paper-3d` | RGB + XYZ | 2 x ResNet34       | 128 | 256     | 8     | 2048 | 6 + 6              | 30      |
//! | `paper-2d` | RGB       | 1 x ResNet34       | -   | 256     | 8     | 2048 | 6 + 6              | 30      |
//! | `tiny-3d`  | RGB + XYZ | 2 x ResNet-10/20 DC5 | 32 | 64     | 4     | 128  | 2 + 2              | 10      |
//! | `tiny-2d`  | RGB       | 1 x ResNet-10/20 DC5 | -  | 64     | 4     | 128  | 2 + 2              | 10      |
//!
//! **Layers.** The paper's text says 3 encoder + 3 decoder layers; the authors' training
//! script defaults to 6 + 6, and the paper's parameter table (transformer 18 M) matches
//! 6 + 6 (3 + 3 gives about 9 M). The paper presets follow the code and the table (6 + 6);
//! set [`MotDetrConfig::layers`] to 3 to follow the text.
//!
//! **Tiny.** "ResNet-10/20" is ResNet18's basic-block layout with one block per stage
//! (`[1, 1, 1, 1]`, i.e. ResNet-10) at width 20 instead of 64 (stages 20, 40, 80, 160), so
//! the output map has 160 channels. About 0.5 M parameters per backbone; meant for CPU
//! training on small images and for tests, not for the paper's numbers. Why 20 and not 16:
//! burn-flex 0.22 sends a convolution with at most 4 input and 16 output channels to a
//! direct "small channel" kernel, and Burn computes a weight gradient as a convolution
//! whose input channels are the *batch* (4 in the recipe) and whose output channels are the
//! layer's: at width 16 the stem's and the first stage's weight gradients took that path
//! with the whole feature map as the kernel, 56 % of a training step (perf). Width 20 runs
//! a step (batch 4, 480 x 270) in 0.84 s against 1.13 s at width 16, despite 1.5x the
//! convolution work. "DC5": output stride 16 (the last stage dilated, DETR's DC5), because
//! at the half resolution the CPU recipe uses (480 x 270) a tomato is 10-35 px, about one
//! stride-32 token; measured on the overfitting check, DC5 roughly doubled mAP@0.5 after
//! the same number of iterations. Output stride 8 is available too but measured 6x slower
//! per step (5.3 s), so no preset uses it.
//! (Checkpoints written before this field existed load as stride 32, which they are.)
//!
//! Both variants keep the transformer the same size: 3D projects each 512-channel map to
//! `C` and concatenates (`2C`), 2D projects its one map to `2C` directly.

use burn::prelude::*;
use serde::{Deserialize, Serialize};

use crate::backbone::{BlockKind, ResNetConfig};
use crate::error::ModelError;
use crate::transformer::TransformerConfig;

/// Which images the network reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum InputKind {
    /// MOT-DETR-2D: the colour image only.
    Rgb,
    /// MOT-DETR-3D: the colour image and the normalised XYZ image, one backbone each.
    RgbXyz,
}

impl InputKind {
    pub fn name(self) -> &'static str {
        match self {
            Self::Rgb => "2d",
            Self::RgbXyz => "3d",
        }
    }
}

/// Everything needed to build a [`crate::MotDetr`]. Saved as JSON next to every checkpoint.
#[derive(Config, Debug)]
pub struct MotDetrConfig {
    /// 2D (RGB) or 3D (RGB + XYZ).
    pub input: InputKind,
    /// Backbone architecture (both backbones of the 3D variant share it).
    pub backbone: ResNetConfig,
    /// `C`: channels of each branch after the 1x1 projection; `d_model = 2C`.
    pub fusion_channels: usize,
    /// Attention heads.
    pub n_heads: usize,
    /// Feed-forward hidden width.
    pub d_ff: usize,
    /// Encoder layers and, equally, decoder layers (paper text: 3; code and table: 6).
    pub layers: usize,
    /// Number of object queries `N`.
    pub num_queries: usize,
    /// Transformer dropout.
    #[config(default = 0.1)]
    pub dropout: f64,
    /// Object classes without background.
    #[config(default = 1)]
    pub num_classes: usize,
    /// Re-ID embedding width.
    #[config(default = 128)]
    pub reid_dim: usize,
    /// Identities of the training set (size of the ID classifier).
    #[config(default = 1000)]
    pub num_ids: usize,
    /// Heads on every decoder layer and DETR's auxiliary losses (off in the paper presets).
    #[config(default = false)]
    pub aux_loss: bool,
    /// DETR's positional placement (every attention layer) instead of the MOT-DETR code's
    /// (once at the encoder input); see `transformer.rs`. Off in the paper presets.
    #[config(default = false)]
    pub positions_every_layer: bool,
    /// A learnable reference point per query: box centres are predicted as offsets from it
    /// (in logit space), as in Deformable / Anchor DETR, so each query owns a region of the
    /// image from the first iteration and the Hungarian matching stops reshuffling the
    /// queries. An aid for short CPU training; off in the paper presets.
    #[config(default = false)]
    pub reference_points: bool,
    /// With `reference_points`: each query's positional embedding also carries the sine
    /// encoding of its reference point, in the units of the image tokens' encoding, so that
    /// cross-attention can find the query's region from the start (a light DAB-DETR).
    #[config(default = false)]
    pub reference_positions: bool,
    /// Two-stage query selection (`query_selection.rs`): an objectness head on the encoder
    /// tokens, trained densely, picks each image's reference points and query positions.
    /// Replaces `reference_points`; an aid for short CPU training, off in the paper presets.
    #[config(default = false)]
    pub query_selection: bool,
    /// With `query_selection`: each query's content also carries its selected token's encoder
    /// feature (LayerNorm + linear, added to the learnable content), as in Deformable DETR's
    /// two-stage variant, so the decoder starts from what is at the place, not only where it
    /// is. Off in the paper presets.
    #[config(default = false)]
    pub token_queries: bool,
    /// Iterative box refinement (Deformable DETR's `with_box_refine`, with DAB-DETR's moving
    /// query positions): decoder layer `l > 1` predicts its box as a correction of layer
    /// `l - 1`'s (logits, the earlier box detached), with its own box MLP whose last layer
    /// starts at zero, and between layers the query's positional part moves to the refined
    /// centre. Needs query positions from reference points (`query_selection`, or
    /// `reference_points` with `reference_positions`). Off in the paper presets.
    #[config(default = false)]
    pub box_refine: bool,
    /// Initial box width and height as a fraction of the image: the bias of the box head's
    /// `(w, h)` outputs starts at `logit(p)` (Deformable DETR starts it at -2, p = 0.12).
    /// `None`: the default initialisation, boxes start near half the image (the reference).
    #[config(default = "None")]
    pub box_size_init: Option<f64>,
    /// `s`: the ID classifier sees `s * e / |e|`, the L2-normalised embedding scaled, as in
    /// FairMOT (`s = sqrt(2) ln(num_ids - 1)` there), so the ID loss trains the embedding's
    /// direction, the only thing the tracker's cosine distance reads. `None`: the raw
    /// embedding, as the MOT-DETR code (and the paper presets).
    #[config(default = "None")]
    pub id_embedding_scale: Option<f64>,
    /// Initial `s_det` of the uncertainty weighting (FairMOT: -1.85).
    #[config(default = -1.85)]
    pub s_det_init: f64,
    /// Initial `s_id` of the uncertainty weighting (FairMOT: -1.05).
    #[config(default = -1.05)]
    pub s_id_init: f64,
}

/// Names accepted by [`MotDetrConfig::preset`].
pub const PRESETS: [&str; 4] = ["paper-3d", "paper-2d", "tiny-3d", "tiny-2d"];

impl MotDetrConfig {
    /// A named preset (see the module docs for the table).
    pub fn preset(name: &str) -> Result<Self, ModelError> {
        let paper = |input| Self::new(input, ResNetConfig::resnet34(), 128, 8, 2048, 6, 30);
        let tiny = |input| {
            Self::new(
                input,
                ResNetConfig::new(BlockKind::Basic, [1, 1, 1, 1])
                    // 20, not 16: see "Tiny" in the module docs (a burn-flex slow path).
                    .with_width(20)
                    .with_output_stride(16),
                32,
                4,
                128,
                2,
                10,
            )
        };
        match name {
            "paper-3d" => Ok(paper(InputKind::RgbXyz)),
            "paper-2d" => Ok(paper(InputKind::Rgb)),
            "tiny-3d" => Ok(tiny(InputKind::RgbXyz)),
            "tiny-2d" => Ok(tiny(InputKind::Rgb)),
            _ => Err(ModelError::UnknownPreset {
                name: name.to_string(),
                known: PRESETS.join(", "),
            }),
        }
    }

    /// Token width of the transformer, `2C`.
    pub fn d_model(&self) -> usize {
        2 * self.fusion_channels
    }

    /// The transformer's part of the configuration.
    pub fn transformer(&self) -> TransformerConfig {
        TransformerConfig::new(
            self.d_model(),
            self.n_heads,
            self.d_ff,
            self.layers,
            self.layers,
        )
        .with_dropout(self.dropout)
        .with_positions_every_layer(self.positions_every_layer)
    }

    /// Checks the sizes that Burn would otherwise reject with a panic.
    pub fn validate(&self) -> Result<(), ModelError> {
        let bad = |field, message: String| Err(ModelError::Config { field, message });
        if self.fusion_channels == 0 {
            return bad("fusion_channels", "must be positive".into());
        }
        if self.n_heads == 0 || self.d_model() % self.n_heads != 0 {
            return bad(
                "n_heads",
                format!(
                    "d_model {} must be a multiple of n_heads {}",
                    self.d_model(),
                    self.n_heads
                ),
            );
        }
        if self.d_model() % 4 != 0 {
            // d_model / 2 sine features per axis, in sin/cos pairs.
            return bad(
                "fusion_channels",
                format!("2C = {} must be a multiple of 4", self.d_model()),
            );
        }
        if self.num_queries == 0 {
            return bad("num_queries", "must be positive".into());
        }
        if self.layers == 0 {
            return bad("layers", "must be positive".into());
        }
        if !matches!(self.backbone.output_stride, 8 | 16 | 32) {
            return bad(
                "backbone.output_stride",
                format!("{} is not 8, 16 or 32", self.backbone.output_stride),
            );
        }
        if self.backbone.width == 0 || self.backbone.layers.contains(&0) {
            return bad(
                "backbone",
                "every stage needs a positive width and at least one block".into(),
            );
        }
        if self.num_classes == 0 || self.reid_dim == 0 || self.num_ids == 0 {
            return bad("num_classes/reid_dim/num_ids", "must be positive".into());
        }
        if self.reference_positions && !self.reference_points {
            return bad(
                "reference_positions",
                "needs reference_points (it encodes the reference points)".into(),
            );
        }
        if self.query_selection && self.reference_points {
            return bad(
                "query_selection",
                "replaces reference_points: switch one of them off".into(),
            );
        }
        if self.token_queries && !self.query_selection {
            return bad(
                "token_queries",
                "needs query_selection (it reads the selected tokens)".into(),
            );
        }
        if self.box_refine && !(self.query_selection || self.reference_positions) {
            return bad(
                "box_refine",
                "needs query positions from reference points: query_selection, or \
                 reference_points with reference_positions"
                    .into(),
            );
        }
        if self.box_refine && self.positions_every_layer {
            return bad(
                "box_refine",
                "moves the positions the queries carry from the input, which \
                 positions_every_layer does not do: switch one of them off"
                    .into(),
            );
        }
        if let Some(p) = self.box_size_init
            && !(p > 0.0 && p < 1.0)
        {
            return bad("box_size_init", format!("{p} is not in (0, 1)"));
        }
        if let Some(s) = self.id_embedding_scale
            && !(s.is_finite() && s > 0.0)
        {
            return bad("id_embedding_scale", format!("{s} is not finite and > 0"));
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return bad("dropout", format!("{} is not in [0, 1)", self.dropout));
        }
        Ok(())
    }

    /// Reads a config JSON (as written next to a checkpoint).
    pub fn load_json(path: &std::path::Path) -> Result<Self, ModelError> {
        let text = std::fs::read_to_string(path).map_err(|source| ModelError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let json = |source| ModelError::Json {
            path: path.to_path_buf(),
            source,
        };
        let mut value: serde_json::Value = serde_json::from_str(&text).map_err(json)?;
        let unknown = unknown_fields(&value);
        if !unknown.is_empty() {
            return Err(ModelError::Input {
                what: path.display().to_string(),
                message: unknown_message(&unknown),
            });
        }
        fill_added_fields(&mut value);
        let cfg: Self = serde_json::from_value(value).map_err(json)?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Writes the config JSON atomically (`<path>.tmp`, then rename).
    pub fn save_json(&self, path: &std::path::Path) -> Result<(), ModelError> {
        let text = serde_json::to_string_pretty(self).map_err(|source| ModelError::Json {
            path: path.to_path_buf(),
            source,
        })?;
        crate::checkpoint::write_atomically(path, text.as_bytes())
    }
}

/// Fills the fields added after the first checkpoints were written with the value those
/// checkpoints were trained with. Burn's `Config` derive makes every field required when
/// reading JSON (its defaults apply to `new()` only), so without this an older `config.json`
/// or `run.json` would no longer load.
///
/// In the order they were added:
///
/// | field                      | value for older files |
/// |----------------------------|-----------------------|
/// | `backbone.output_stride`   | 32                    |
/// | `positions_every_layer`    | false                 |
/// | `reference_points`         | false                 |
/// | `reference_positions`      | false                 |
/// | `query_selection`          | false                 |
/// | `token_queries`            | false                 |
/// | `box_size_init`            | null (default init)   |
/// | `id_embedding_scale`       | null (raw embedding)  |
/// | `box_refine`               | false                 |
pub fn fill_added_fields(config: &mut serde_json::Value) {
    if let Some(obj) = config.as_object_mut() {
        obj.entry("positions_every_layer")
            .or_insert(serde_json::Value::Bool(false));
        obj.entry("reference_points")
            .or_insert(serde_json::Value::Bool(false));
        obj.entry("reference_positions")
            .or_insert(serde_json::Value::Bool(false));
        obj.entry("query_selection")
            .or_insert(serde_json::Value::Bool(false));
        obj.entry("token_queries")
            .or_insert(serde_json::Value::Bool(false));
        obj.entry("box_size_init")
            .or_insert(serde_json::Value::Null);
        obj.entry("id_embedding_scale")
            .or_insert(serde_json::Value::Null);
        obj.entry("box_refine")
            .or_insert(serde_json::Value::Bool(false));
        if let Some(backbone) = obj.get_mut("backbone").and_then(|b| b.as_object_mut()) {
            backbone.entry("output_stride").or_insert(32.into());
        }
    }
}

/// The keys of `config` (dotted for nested objects, `backbone.width`) that a
/// [`MotDetrConfig`] does not have. Serde ignores them silently, so a misspelled
/// `"dropuot": 0.3` in a hand-edited config.json would train or load with the preset's
/// value without a word.
pub fn unknown_fields(config: &serde_json::Value) -> Vec<String> {
    fn walk(
        got: &serde_json::Value,
        known: &serde_json::Value,
        prefix: &str,
        out: &mut Vec<String>,
    ) {
        let (Some(got), Some(known)) = (got.as_object(), known.as_object()) else {
            return;
        };
        for (key, value) in got {
            let name = format!("{prefix}{key}");
            match known.get(key) {
                None => out.push(name),
                Some(k) => walk(value, k, &format!("{name}."), out),
            }
        }
    }
    let known = serde_json::to_value(MotDetrConfig::preset("tiny-3d").expect("a preset"))
        .expect("a config serialises");
    let mut out = Vec::new();
    walk(config, &known, "", &mut out);
    out
}

fn unknown_message(unknown: &[String]) -> String {
    format!(
        "unknown field{} {} (misspelled? a model config has only the fields `cargo xtask train` \
         writes)",
        if unknown.len() == 1 { "" } else { "s" },
        unknown
            .iter()
            .map(|u| format!("`{u}`"))
            .collect::<Vec<_>>()
            .join(", ")
    )
}

/// `#[serde(deserialize_with)]` for a [`MotDetrConfig`] inside another file (`run.json`),
/// with [`fill_added_fields`] applied; unknown fields are refused as in
/// [`MotDetrConfig::load_json`].
pub fn deserialize_filled<'de, D: serde::Deserializer<'de>>(
    deserializer: D,
) -> Result<MotDetrConfig, D::Error> {
    let mut value = serde_json::Value::deserialize(deserializer)?;
    let unknown = unknown_fields(&value);
    if !unknown.is_empty() {
        return Err(serde::de::Error::custom(unknown_message(&unknown)));
    }
    fill_added_fields(&mut value);
    serde_json::from_value(value).map_err(serde::de::Error::custom)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A misspelled or unknown key (top level or nested) is an error naming it and the
    /// file, not a silent fall back to the preset's value.
    #[test]
    fn unknown_fields_are_refused_naming_them() {
        let mut v = serde_json::to_value(MotDetrConfig::preset("tiny-3d").unwrap()).unwrap();
        assert!(unknown_fields(&v).is_empty());
        v["dropuot"] = 0.3.into();
        v["backbone"]["widht"] = 8.into();
        assert_eq!(unknown_fields(&v), ["backbone.widht", "dropuot"]);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("config.json");
        std::fs::write(&path, v.to_string()).unwrap();
        let err = MotDetrConfig::load_json(&path).unwrap_err().to_string();
        assert!(
            err.contains("config.json")
                && err.contains("`dropuot`")
                && err.contains("`backbone.widht`"),
            "{err}"
        );
    }

    #[test]
    fn older_config_files_load_with_the_values_they_were_trained_with() {
        // The shipped demo checkpoint predates both fields.
        let shipped = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../assets/tiny-3d/config.json");
        let text = std::fs::read_to_string(&shipped).unwrap();
        let cfg = MotDetrConfig::load_json(&shipped).unwrap();
        if !text.contains("output_stride") {
            assert_eq!(cfg.backbone.output_stride, 32);
        }
        if !text.contains("positions_every_layer") {
            assert!(!cfg.positions_every_layer);
        }
        // A file without the fields, built from today's config.
        let mut v = serde_json::to_value(MotDetrConfig::preset("tiny-3d").unwrap()).unwrap();
        v.as_object_mut().unwrap().remove("positions_every_layer");
        v.as_object_mut().unwrap().remove("reference_points");
        v.as_object_mut().unwrap().remove("reference_positions");
        v.as_object_mut().unwrap().remove("query_selection");
        v.as_object_mut().unwrap().remove("token_queries");
        v.as_object_mut().unwrap().remove("box_size_init");
        v.as_object_mut().unwrap().remove("id_embedding_scale");
        v.as_object_mut().unwrap().remove("box_refine");
        v["backbone"]
            .as_object_mut()
            .unwrap()
            .remove("output_stride");
        assert!(serde_json::from_value::<MotDetrConfig>(v.clone()).is_err());
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("config.json");
        std::fs::write(&path, v.to_string()).unwrap();
        let old = MotDetrConfig::load_json(&path).unwrap();
        assert_eq!(old.backbone.output_stride, 32);
        assert!(!old.positions_every_layer);
        assert!(!old.reference_points);
        assert!(!old.reference_positions);
        assert!(!old.query_selection);
        assert!(!old.token_queries);
        assert!(!old.box_refine);
        assert_eq!(old.box_size_init, None);
        assert_eq!(old.id_embedding_scale, None);
        // Inside another struct (run.json's `model`).
        #[derive(Deserialize)]
        struct Outer {
            #[serde(deserialize_with = "deserialize_filled")]
            model: MotDetrConfig,
        }
        let outer: Outer = serde_json::from_value(serde_json::json!({ "model": v })).unwrap();
        assert_eq!(outer.model.backbone.output_stride, 32);
    }

    #[test]
    fn presets_are_valid_and_round_trip_through_json() {
        for name in PRESETS {
            let cfg = MotDetrConfig::preset(name).unwrap();
            cfg.validate().unwrap();
            let json = serde_json::to_string(&cfg).unwrap();
            let back: MotDetrConfig = serde_json::from_str(&json).unwrap();
            assert_eq!(serde_json::to_string(&back).unwrap(), json, "{name}");
        }
        assert!(matches!(
            MotDetrConfig::preset("paper-4d"),
            Err(ModelError::UnknownPreset { .. })
        ));
    }

    #[test]
    fn validation_names_the_field() {
        let mut cfg = MotDetrConfig::preset("tiny-2d").unwrap();
        cfg.n_heads = 5;
        match cfg.validate() {
            Err(ModelError::Config {
                field: "n_heads", ..
            }) => {}
            other => panic!("{other:?}"),
        }
    }
}
