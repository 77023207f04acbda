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

/// Where the decoder's `N` object queries come from. One choice among three: the two
/// switches it replaces (`query_selection`, `token_queries`, still read from older config
/// files by [`migrate_older_fields`]) allowed a fourth combination that did not exist.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum QuerySource {
    /// `N` learnable queries, the same for every image, as the decoder's input (the paper
    /// and the authors' code; the paper presets).
    Learned,
    /// Two-stage query selection (`query_selection.rs`): an objectness head on the encoder
    /// tokens, trained densely, picks each image's `N` best tokens; their centres are the
    /// queries' reference points (box centres are predicted as offsets from them) and the
    /// sine encoding of those points is added to the learnable queries. An aid for short
    /// CPU training (docs/FINDINGS.md, "Two-stage query selection").
    Selected,
    /// As [`QuerySource::Selected`], and each query's content also carries its selected
    /// token's encoder feature (LayerNorm + linear, added to the learnable content), as in
    /// Deformable DETR's two-stage variant, so the decoder starts from what is at the
    /// place, not only where it is. The CPU recipe's choice (docs/FINDINGS.md,
    /// "Token-content queries and the box-size init").
    SelectedWithContent,
}

/// The most object queries a network may have (DINO uses 900, the paper 30): the query
/// tensors are drawn at build time, so a mistyped count is refused instead of aborting on
/// allocation.
pub const MAX_QUERIES: usize = 10_000;

/// The most encoder (and, equally, decoder) layers a network may have: 64, ten times the
/// paper's 6 (its code and table; its text says 3). Each layer's weights are drawn when the
/// network is built and its activations held for the backward pass, so a mistyped count
/// (an extra digit or two) is refused naming the field instead of running out of memory.
pub const MAX_LAYERS: usize = 64;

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
    /// Where the decoder's queries come from (learned, as in the paper presets, or selected
    /// from the encoder tokens).
    #[config(default = "QuerySource::Learned")]
    pub queries: QuerySource,
    /// Initial box width and height as a fraction of the image: the bias of the box head's
    /// `(w, h)` outputs starts at `logit(p)` (Deformable DETR starts it at -2, p = 0.12).
    /// `None`: the default initialisation, boxes start near half the image (the reference).
    #[config(default = "None")]
    pub box_size_init: Option<f64>,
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
        if self.num_queries == 0 || self.num_queries > MAX_QUERIES {
            return bad(
                "num_queries",
                format!("{} is not in [1, {MAX_QUERIES}]", self.num_queries),
            );
        }
        if self.layers == 0 || self.layers > MAX_LAYERS {
            return bad(
                "layers",
                format!("{} is not in [1, {MAX_LAYERS}]", self.layers),
            );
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
        if let Some(p) = self.box_size_init
            && !(p > 0.0 && p < 1.0)
        {
            return bad("box_size_init", format!("{p} is not in (0, 1)"));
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
        let input = |message| ModelError::Input {
            what: path.display().to_string(),
            message,
        };
        crate::network::expect_kind(&mut value, crate::network::NetworkKind::MotDetr, path)?;
        migrate_older_fields(&mut value).map_err(input)?;
        let unknown = unknown_fields(&value);
        if !unknown.is_empty() {
            return Err(input(unknown_message(&unknown)));
        }
        fill_added_fields(&mut value);
        let cfg: Self = serde_json::from_value(value).map_err(json)?;
        cfg.validate().map_err(|e| input(e.to_string()))?;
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
/// or `run.json` would no longer load. Run after [`migrate_older_fields`].
///
/// | field                      | value for older files |
/// |----------------------------|-----------------------|
/// | `backbone.output_stride`   | 32                    |
/// | `queries`                  | `Learned`             |
/// | `box_size_init`            | null (default init)   |
/// | `backbone.residual_init`   | `Kaiming`             |
pub fn fill_added_fields(config: &mut serde_json::Value) {
    if let Some(obj) = config.as_object_mut() {
        obj.entry("queries")
            .or_insert(serde_json::Value::from("Learned"));
        obj.entry("box_size_init")
            .or_insert(serde_json::Value::Null);
        fill_added_backbone_fields(obj);
    }
}

/// The `backbone` fields of [`fill_added_fields`], shared with FairMOT's config, which
/// holds the same backbone.
pub(crate) fn fill_added_backbone_fields(config: &mut serde_json::Map<String, serde_json::Value>) {
    if let Some(backbone) = config.get_mut("backbone").and_then(|b| b.as_object_mut()) {
        backbone.entry("output_stride").or_insert(32.into());
        backbone
            .entry("residual_init")
            .or_insert(serde_json::Value::from("Kaiming"));
    }
}

/// Switches that older config files carry and that were removed after they were measured
/// and not adopted, with the docs/FINDINGS.md section that holds the measurement. A file
/// that has one at its off value (`false` / `null`, what every network trained without it
/// holds) loads without it; one that switched it on built a network this version no longer
/// has, and is refused naming the field.
pub const REMOVED_FIELDS: [(&str, &str); 5] = [
    (
        "positions_every_layer",
        "The overfitting check, variant by variant",
    ),
    ("reference_points", "Reference points on the full data"),
    (
        "reference_positions",
        "The overfitting check, variant by variant",
    ),
    ("box_refine", "Iterative box refinement (not adopted)"),
    (
        "id_embedding_scale",
        "FairMOT's normalised ID head (not adopted)",
    ),
];

/// Rewrites an older config file's fields into today's shape, in place: the removed
/// switches ([`REMOVED_FIELDS`]) are dropped at their off value and refused otherwise, and
/// the two booleans `query_selection` and `token_queries` become [`QuerySource`]:
///
/// | `query_selection` | `token_queries` | `queries`             |
/// |-------------------|-----------------|-----------------------|
/// | false / absent    | false / absent  | `Learned`             |
/// | true              | false / absent  | `Selected`            |
/// | true              | true            | `SelectedWithContent` |
/// | false / absent    | true            | refused (it read the selected tokens) |
///
/// A file in today's shape passes unchanged. The error is a sentence naming the field.
pub fn migrate_older_fields(config: &mut serde_json::Value) -> Result<(), String> {
    use serde_json::Value;
    let Some(obj) = config.as_object_mut() else {
        return Ok(());
    };
    for (field, finding) in REMOVED_FIELDS {
        match obj.remove(field) {
            None | Some(Value::Null) | Some(Value::Bool(false)) => {}
            Some(value) => {
                return Err(format!(
                    "`{field}` = {value}: this switch was removed (measured and not adopted: \
                     docs/FINDINGS.md, \"{finding}\"); a network trained with it loads only in \
                     a version that still has it"
                ));
            }
        }
    }
    let flag = |value: Option<Value>, field: &str| match value {
        None => Ok(None),
        Some(Value::Bool(b)) => Ok(Some(b)),
        Some(other) => Err(format!("`{field}` = {other} is not true or false")),
    };
    let selection = flag(obj.remove("query_selection"), "query_selection")?;
    let content = flag(obj.remove("token_queries"), "token_queries")?;
    if selection.is_none() && content.is_none() {
        return Ok(());
    }
    if obj.contains_key("queries") {
        return Err(
            "both `queries` and the older `query_selection` / `token_queries`: keep `queries`"
                .into(),
        );
    }
    let queries = match (selection.unwrap_or(false), content.unwrap_or(false)) {
        (false, false) => QuerySource::Learned,
        (true, false) => QuerySource::Selected,
        (true, true) => QuerySource::SelectedWithContent,
        (false, true) => {
            return Err(
                "`token_queries` = true without `query_selection` (it reads the selected \
                 tokens): not a network that can be built"
                    .into(),
            );
        }
    };
    obj.insert(
        "queries".into(),
        serde_json::to_value(queries).expect("an enum serialises"),
    );
    Ok(())
}

/// The keys of `config` (dotted for nested objects, `backbone.width`) that a
/// [`MotDetrConfig`] does not have. Serde ignores them silently, so a misspelled
/// `"dropuot": 0.3` in a hand-edited config.json would train or load with the preset's
/// value without a word.
pub fn unknown_fields(config: &serde_json::Value) -> Vec<String> {
    let known = serde_json::to_value(MotDetrConfig::preset("tiny-3d").expect("a preset"))
        .expect("a config serialises");
    unknown_fields_of(config, &known)
}

/// The keys of `config` (nested objects too, dotted) that `known`, a whole config of the
/// same type, does not have.
pub(crate) fn unknown_fields_of(
    config: &serde_json::Value,
    known: &serde_json::Value,
) -> Vec<String> {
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
    let mut out = Vec::new();
    walk(config, known, "", &mut out);
    out
}

pub(crate) fn unknown_message(unknown: &[String]) -> String {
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
/// with [`migrate_older_fields`] and [`fill_added_fields`] applied; unknown fields are
/// refused as in [`MotDetrConfig::load_json`].
pub fn deserialize_filled<'de, D: serde::Deserializer<'de>>(
    deserializer: D,
) -> Result<MotDetrConfig, D::Error> {
    let mut value = serde_json::Value::deserialize(deserializer)?;
    migrate_older_fields(&mut value).map_err(serde::de::Error::custom)?;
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
    use crate::backbone::ResidualInit;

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

    /// `config` written to a temporary `config.json` and read back with `load_json`.
    fn load_value(config: &serde_json::Value) -> Result<MotDetrConfig, ModelError> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("config.json");
        std::fs::write(&path, config.to_string()).unwrap();
        MotDetrConfig::load_json(&path)
    }

    /// Today's tiny-3d config in the shape of the oldest files: without any field added
    /// since (`queries`, `box_size_init`, `backbone.output_stride`,
    /// `backbone.residual_init`).
    fn oldest_shape() -> serde_json::Value {
        let mut v = serde_json::to_value(MotDetrConfig::preset("tiny-3d").unwrap()).unwrap();
        v.as_object_mut().unwrap().remove("queries");
        v.as_object_mut().unwrap().remove("box_size_init");
        let backbone = v["backbone"].as_object_mut().unwrap();
        backbone.remove("output_stride");
        backbone.remove("residual_init");
        v
    }

    #[test]
    fn older_config_files_load_with_the_values_they_were_trained_with() {
        let v = oldest_shape();
        assert!(serde_json::from_value::<MotDetrConfig>(v.clone()).is_err());
        let old = load_value(&v).unwrap();
        assert_eq!(old.backbone.output_stride, 32);
        assert_eq!(old.backbone.residual_init, ResidualInit::Kaiming);
        assert_eq!(old.queries, QuerySource::Learned);
        assert_eq!(old.box_size_init, None);
        // Inside another struct (run.json's `model`).
        #[derive(Deserialize)]
        struct Outer {
            #[serde(deserialize_with = "deserialize_filled")]
            model: MotDetrConfig,
        }
        let outer: Outer = serde_json::from_value(serde_json::json!({ "model": v })).unwrap();
        assert_eq!(outer.model.backbone.output_stride, 32);
        assert_eq!(outer.model.queries, QuerySource::Learned);
    }

    /// Every combination of the older booleans: the two query switches map to the
    /// [`QuerySource`] they built, the removed switches load at their off value and are
    /// refused, naming the field, when on; `run.json`'s path does the same.
    #[test]
    fn older_switches_map_to_the_query_source_or_are_refused_naming_the_field() {
        let with = |fields: &[(&str, serde_json::Value)]| {
            let mut v = oldest_shape();
            for (k, value) in fields {
                v[*k] = value.clone();
            }
            v
        };
        let all_off: Vec<(&str, serde_json::Value)> = REMOVED_FIELDS
            .iter()
            .map(|(f, _)| (*f, serde_json::Value::Bool(false)))
            .chain([("id_embedding_scale", serde_json::Value::Null)])
            .collect();
        for (selection, content, want) in [
            (false, false, Some(QuerySource::Learned)),
            (true, false, Some(QuerySource::Selected)),
            (true, true, Some(QuerySource::SelectedWithContent)),
            (false, true, None),
        ] {
            let mut fields = all_off.clone();
            fields.push(("query_selection", selection.into()));
            fields.push(("token_queries", content.into()));
            let got = load_value(&with(&fields));
            match want {
                Some(q) => assert_eq!(got.unwrap().queries, q, "{selection} {content}"),
                None => {
                    let err = got.unwrap_err().to_string();
                    assert!(err.contains("`token_queries`") && err.contains("config.json"));
                }
            }
        }
        for (field, finding) in REMOVED_FIELDS {
            let on = if field == "id_embedding_scale" {
                serde_json::Value::from(10.66)
            } else {
                serde_json::Value::Bool(true)
            };
            let err = load_value(&with(&[(field, on.clone())]))
                .unwrap_err()
                .to_string();
            assert!(
                err.contains(&format!("`{field}`")) && err.contains(finding),
                "{err}"
            );
            let mut v = with(&[(field, on)]);
            assert!(deserialize_filled(v.take()).is_err());
        }
        // Not a boolean, and the old and new shapes at once: refused naming the field.
        let err = load_value(&with(&[("query_selection", 1.into())]))
            .unwrap_err()
            .to_string();
        assert!(err.contains("`query_selection` = 1"), "{err}");
        let mut both = with(&[("query_selection", true.into())]);
        both["queries"] = "Selected".into();
        let err = load_value(&both).unwrap_err().to_string();
        assert!(err.contains("`queries`"), "{err}");
        // An unknown field is still refused after the migration.
        let err = load_value(&with(&[("query_selektion", true.into())]))
            .unwrap_err()
            .to_string();
        assert!(err.contains("`query_selektion`"), "{err}");
    }

    /// Config files in the older boolean shape (the 15,000-iteration checkpoints' files, kept
    /// in tests/data: query selection with token content, box size init 0.05, every removed
    /// switch off) load as what they were trained with, save in today's shape and load back
    /// the same.
    #[test]
    fn boolean_shape_config_files_load_and_save_in_todays_shape() {
        for name in ["tiny-3d", "tiny-2d"] {
            let shipped = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("tests/data")
                .join(format!("config-boolean-shape-{name}.json"));
            let text = std::fs::read_to_string(&shipped).unwrap();
            let file: serde_json::Value = serde_json::from_str(&text).unwrap();
            let cfg = MotDetrConfig::load_json(&shipped).unwrap();
            // What the file says, read by hand.
            assert_eq!(file["query_selection"], true, "{name}");
            assert_eq!(file["token_queries"], true, "{name}");
            assert_eq!(cfg.queries, QuerySource::SelectedWithContent, "{name}");
            assert_eq!(cfg.box_size_init, file["box_size_init"].as_f64(), "{name}");
            assert_eq!(cfg.aux_loss, file["aux_loss"] == true, "{name}");
            assert_eq!(
                cfg.backbone.output_stride as u64,
                file["backbone"]["output_stride"].as_u64().unwrap()
            );
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("config.json");
            cfg.save_json(&path).unwrap();
            let saved: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
            assert_eq!(saved["queries"], "SelectedWithContent");
            for old in [
                "query_selection",
                "token_queries",
                "reference_points",
                "box_refine",
            ] {
                assert!(saved.get(old).is_none(), "{name}: {old} saved");
            }
            let back = MotDetrConfig::load_json(&path).unwrap();
            assert_eq!(
                serde_json::to_string(&back).unwrap(),
                serde_json::to_string(&cfg).unwrap()
            );
        }
    }

    /// The shipped checkpoints' config files (assets/) load, as the recipe trained them.
    #[test]
    fn the_shipped_checkpoints_config_files_load() {
        for name in ["tiny-3d", "tiny-2d"] {
            let shipped = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../../assets")
                .join(name)
                .join("config.json");
            let cfg = MotDetrConfig::load_json(&shipped).unwrap();
            assert_eq!(cfg.queries, QuerySource::SelectedWithContent, "{name}");
            assert_eq!(
                (cfg.num_queries, cfg.box_size_init),
                (30, Some(0.05)),
                "{name}"
            );
        }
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

    #[test]
    fn layers_are_bounded() {
        let mut cfg = MotDetrConfig::preset("tiny-2d").unwrap();
        for (layers, ok) in [
            (0, false),
            (1, true),
            (MAX_LAYERS, true),
            (MAX_LAYERS + 1, false),
        ] {
            cfg.layers = layers;
            match cfg.validate() {
                Ok(()) if ok => {}
                Err(ModelError::Config {
                    field: "layers",
                    message,
                }) if !ok => assert!(message.contains("[1, 64]"), "{message}"),
                other => panic!("{layers}: {other:?}"),
            }
        }
    }
}
