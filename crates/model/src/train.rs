//! Training: AdamW with the backbones at a tenth of the learning rate, step decay, and
//! resumable checkpoints.
//!
//! Reference recipe (reference-implementation.md): AdamW, lr 1e-4, backbones 1e-5, weight
//! decay 1e-4, learning rate x0.5 at iterations 30k, 50k, 70k, 90k. The data side (loading,
//! augmentation, multi-scale batches) is the caller's: a [`Batch`] is already tensors and
//! targets.
//!
//! A checkpoint folder holds `model.bpk` + `config.json` (see [`crate::checkpoint`]),
//! `optimizer.bin` (AdamW moments) and `train_state.json` (iteration and training config).
//! It is written whole into `<dir>.tmp` and then swapped in by renames (`<dir>` ->
//! `<dir>.old`, `<dir>.tmp` -> `<dir>`, remove `<dir>.old`), so an interrupted save leaves the
//! previous checkpoint readable (loading falls back to `<dir>.old`).

use std::path::{Path, PathBuf};

use burn::optim::{AdamWConfig, GradientsParams, ModuleOptimizer, OptimizerRecord};
use burn::prelude::*;
use burn::tensor::Bytes;
use serde::{Deserialize, Serialize};

use crate::checkpoint::{
    CHECKSUMS_FILE, load_network, record_checksums, save_network, sync_dir, sync_folder,
    verify_checksum, write_atomically,
};
use crate::error::ModelError;
use crate::fairmot::{FairMotLossConfig, FairMotTargets};
use crate::loss::{ImageTargets, LossConfig, LossParts};
use crate::network::{Network, NetworkConfig};

/// Optimiser and schedule.
#[derive(Config, Debug)]
pub struct TrainConfig {
    /// Learning rate of everything but the backbones.
    #[config(default = 1e-4)]
    pub lr: f64,
    /// Backbone learning rate as a fraction of `lr` (reference: 0.1).
    #[config(default = 0.1)]
    pub backbone_lr_factor: f64,
    /// AdamW weight decay.
    #[config(default = 1e-4)]
    pub weight_decay: f64,
    /// Iterations at which the learning rate is multiplied by `lr_gamma`.
    #[config(default = "vec![30_000, 50_000, 70_000, 90_000]")]
    pub lr_steps: Vec<usize>,
    /// Step-decay factor.
    #[config(default = 0.5)]
    pub lr_gamma: f64,
    /// Loss weights (MOT-DETR).
    #[config(default = "LossConfig::new()")]
    pub loss: LossConfig,
    /// FairMOT's loss weights (a FairMOT run's; unused by MOT-DETR).
    #[config(default = "FairMotLossConfig::new()")]
    pub fairmot_loss: FairMotLossConfig,
}

/// Fills the fields added to [`TrainConfig`] after the first runs were written (see
/// `config::fill_added_fields` for why), so that older `run.json` files still resume.
///
/// | field                      | added      | value for older files |
/// |----------------------------|------------|-----------------------|
/// | `loss.objectness_weight`   | 2026-12-15 | 1.0 (unused by them)  |
/// | `loss.id_within_sequence`  | 2026-12-14 | false (all identities, as they trained) |
/// | `fairmot_loss`             | with FairMOT | FairMOT's weights (unused by them) |
pub fn fill_added_train_fields(config: &mut serde_json::Value) {
    if let Some(obj) = config.as_object_mut() {
        obj.entry("fairmot_loss").or_insert_with(|| {
            serde_json::to_value(FairMotLossConfig::new()).expect("a config serialises")
        });
    }
    if let Some(loss) = config.get_mut("loss").and_then(|l| l.as_object_mut()) {
        loss.entry("objectness_weight").or_insert(1.0.into());
        loss.entry("id_within_sequence").or_insert(false.into());
    }
}

/// `#[serde(deserialize_with)]` for a [`TrainConfig`] inside `run.json`, with
/// [`fill_added_train_fields`] applied.
pub fn deserialize_train_filled<'de, D: serde::Deserializer<'de>>(
    deserializer: D,
) -> Result<TrainConfig, D::Error> {
    use serde::Deserialize;
    let mut value = serde_json::Value::deserialize(deserializer)?;
    fill_added_train_fields(&mut value);
    serde_json::from_value(value).map_err(serde::de::Error::custom)
}

impl TrainConfig {
    /// Learning rate (non-backbone) at `iteration` (0-based).
    pub fn lr_at(&self, iteration: usize) -> f64 {
        let decays = self.lr_steps.iter().filter(|&&s| iteration >= s).count();
        self.lr * self.lr_gamma.powi(decays as i32)
    }
}

/// One training batch: images of one size, targets per image.
#[derive(Debug, Clone)]
pub struct Batch {
    /// `[B, 3, H, W]` RGB in `[0, 1]`.
    pub rgb: Tensor<4>,
    /// `[B, 3, H, W]` normalised XYZ (3D variant).
    pub xyz: Option<Tensor<4>>,
    pub targets: Vec<ImageTargets>,
}

impl Batch {
    /// Shapes the network would otherwise panic on.
    pub fn check(&self, needs_xyz: bool) -> Result<(), ModelError> {
        let dims = self.rgb.dims();
        if dims[1] != 3
            || dims[2] < crate::inference::MIN_SIDE
            || dims[3] < crate::inference::MIN_SIDE
        {
            return Err(ModelError::Shape {
                what: "batch rgb",
                expected: format!("[B, 3, H >= {0}, W >= {0}]", crate::inference::MIN_SIDE),
                got: format!("{dims:?}"),
            });
        }
        match &self.xyz {
            None if needs_xyz => return Err(ModelError::MissingXyz { variant: "3d" }),
            Some(x) if needs_xyz && x.dims() != dims => {
                return Err(ModelError::Shape {
                    what: "batch xyz",
                    expected: format!("{dims:?} like rgb"),
                    got: format!("{:?}", x.dims()),
                });
            }
            _ => {}
        }
        Ok(())
    }
}

/// Wall seconds of the phases of one [`Trainer::step_timed`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepPhases {
    /// The network's forward pass.
    pub forward: f64,
    /// The loss, Hungarian matching included.
    pub loss: f64,
    /// `backward()`: every gradient.
    pub backward: f64,
    /// Gradient bookkeeping and the AdamW updates.
    pub optimizer: f64,
}

impl StepPhases {
    /// The whole step.
    pub fn total(&self) -> f64 {
        self.forward + self.loss + self.backward + self.optimizer
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct TrainState {
    iteration: usize,
    // Filled like run.json's: a checkpoint written before a field was added still resumes.
    #[serde(deserialize_with = "deserialize_train_filled")]
    train: TrainConfig,
}

/// The optimizer state's file in a checkpoint folder.
pub(crate) const OPTIMIZER_FILE: &str = "optimizer.bin";
const STATE_FILE: &str = "train_state.json";

/// Model + optimiser + iteration counter, for either network ([`Network`]): the same
/// AdamW, schedule and checkpoints; the forward pass and the loss are the network's own
/// (MOT-DETR: [`LossConfig`]; FairMOT: [`FairMotLossConfig`] on the batch's
/// [`FairMotTargets::of_batch`]).
pub struct Trainer {
    model: Network,
    config: NetworkConfig,
    train: TrainConfig,
    optim: ModuleOptimizer,
    iteration: usize,
    device: Device,
}

impl Trainer {
    /// A fresh run: Kaiming-initialised network on `device` (an autodiff device, e.g.
    /// `Backend::Flex.training_device()`). Load ImageNet backbones into
    /// [`Trainer::model_mut`] before the first step if wanted.
    pub fn new(
        config: impl Into<NetworkConfig>,
        train: TrainConfig,
        device: Device,
    ) -> Result<Self, ModelError> {
        let config = config.into();
        config.validate()?;
        let model = config.init(&device);
        Ok(Self::from_parts(model, config, train, 0, device))
    }

    fn from_parts(
        model: Network,
        config: NetworkConfig,
        train: TrainConfig,
        iteration: usize,
        device: Device,
    ) -> Self {
        let optim = crate::adamw::FusedAdamW::module_optimizer(
            &AdamWConfig::new().with_weight_decay(train.weight_decay as f32),
        );
        Self {
            model,
            config,
            train,
            optim,
            iteration,
            device,
        }
    }

    pub fn model(&self) -> &Network {
        &self.model
    }

    pub fn model_mut(&mut self) -> &mut Network {
        &mut self.model
    }

    pub fn config(&self) -> &NetworkConfig {
        &self.config
    }

    /// Steps taken so far.
    pub fn iteration(&self) -> usize {
        self.iteration
    }

    pub fn device(&self) -> &Device {
        &self.device
    }

    /// Optimiser, schedule and loss weights (used by [`crate::data_parallel`]).
    pub(crate) fn train_config(&self) -> &TrainConfig {
        &self.train
    }

    /// The AdamW update of [`Trainer::step`] from gradients already computed (on this
    /// trainer's device): backbones at `backbone_lr_factor`; advances the iteration.
    pub(crate) fn apply_gradients(&mut self, backbone: GradientsParams, rest: GradientsParams) {
        let lr = self.train.lr_at(self.iteration);
        let model = self.model.clone();
        let model = self
            .optim
            .step(lr * self.train.backbone_lr_factor, model, backbone);
        self.model = self.optim.step(lr, model, rest);
        self.iteration += 1;
    }

    /// Forward, loss, backward and one AdamW update; returns the loss before the update.
    pub fn step(&mut self, batch: &Batch) -> Result<LossParts, ModelError> {
        self.step_timed(batch).map(|(parts, _)| parts)
    }

    /// [`Trainer::step`], also returning the wall time of each phase (the profile of
    /// `cargo xtask bench-model`). On a CPU backend every op runs when it is called, so each
    /// phase's time is its own; a GPU backend may queue work into later phases.
    pub fn step_timed(&mut self, batch: &Batch) -> Result<(LossParts, StepPhases), ModelError> {
        let mut phases = StepPhases::default();
        let lap = |from: &mut std::time::Instant| {
            let s = from.elapsed().as_secs_f64();
            *from = std::time::Instant::now();
            s
        };
        let mut t = std::time::Instant::now();
        batch.check(self.model.is_3d())?;
        let loss = match &self.model {
            Network::MotDetr(model) => {
                let out = model.forward(batch.rgb.clone(), batch.xyz.clone());
                phases.forward = lap(&mut t);
                let loss = self.train.loss.compute(model, &out, &batch.targets)?;
                phases.loss = lap(&mut t);
                (loss.total, loss.parts)
            }
            Network::FairMot(model) => {
                let targets = FairMotTargets::of_batch(batch)?;
                let out = model.forward(batch.rgb.clone());
                phases.forward = lap(&mut t);
                let loss = self.train.fairmot_loss.compute(model, &out, &targets)?;
                phases.loss = lap(&mut t);
                (loss.total, LossParts::from_fairmot(&loss.parts))
            }
        };
        let (total, parts) = loss;
        if !parts.total.is_finite() {
            return Err(ModelError::NonFinite {
                what: "training loss",
                index: self.iteration,
                value: parts.total as f32,
            });
        }
        let mut grads = total.backward();
        phases.backward = lap(&mut t);
        let backbone_ids = self.model.backbone_param_ids();
        let backbone = GradientsParams::from_params(&mut grads, &self.model, &backbone_ids);
        let rest = GradientsParams::from_grads(grads, &self.model);
        self.apply_gradients(backbone, rest);
        phases.optimizer = lap(&mut t);
        Ok((parts, phases))
    }

    /// Writes a resumable checkpoint folder (see the module docs).
    pub fn save(&self, dir: &Path) -> Result<(), ModelError> {
        self.save_with(dir, &[])
    }

    /// [`Trainer::save`] plus `extra` files (name, bytes) written into the folder before it
    /// is swapped in, so that they are always consistent with the weights (the training
    /// loop keeps its epoch position and logs there).
    pub fn save_with(&self, dir: &Path, extra: &[(&str, &[u8])]) -> Result<(), ModelError> {
        let tmp = with_suffix(dir, ".tmp");
        let old = with_suffix(dir, ".old");
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| ModelError::Io { path, source }
        };
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(io(&tmp))?;
        }
        save_network(&tmp, &self.model, &self.config)?;
        let optim = self
            .optim
            .to_record()
            .into_bytes()
            .map_err(|e| ModelError::Weights {
                path: tmp.join(OPTIMIZER_FILE),
                message: e.to_string(),
            })?;
        write_atomically(&tmp.join(OPTIMIZER_FILE), &optim)?;
        // Listed before the folder is swapped in, so a saved checkpoint never holds an
        // unverified optimizer state (Burn's record reader checks its structure, not its bytes).
        record_checksums(&tmp, &[OPTIMIZER_FILE])?;
        let state = TrainState {
            iteration: self.iteration,
            train: self.train.clone(),
        };
        let json = serde_json::to_string_pretty(&state).map_err(|source| ModelError::Json {
            path: tmp.join(STATE_FILE),
            source,
        })?;
        write_atomically(&tmp.join(STATE_FILE), json.as_bytes())?;
        for (name, bytes) in extra {
            write_atomically(&tmp.join(name), bytes)?;
        }
        sync_folder(&tmp)?;
        if dir.exists() {
            if old.exists() {
                std::fs::remove_dir_all(&old).map_err(io(&old))?;
            }
            std::fs::rename(dir, &old).map_err(io(dir))?;
        }
        std::fs::rename(&tmp, dir).map_err(io(dir))?;
        if old.exists() {
            // The new folder is on disk before the previous one goes.
            if let Some(parent) = dir.parent().filter(|p| !p.as_os_str().is_empty()) {
                sync_dir(parent)?;
            }
            std::fs::remove_dir_all(&old).map_err(io(&old))?;
        }
        Ok(())
    }

    /// Resumes from a checkpoint folder written by [`Trainer::save`] (or `<dir>.old` when a
    /// save was interrupted between its renames).
    pub fn resume(dir: &Path, device: Device) -> Result<Self, ModelError> {
        let dir = Self::checkpoint_dir(dir);
        let (model, config) = load_network(&dir, &device)?;
        let state_path = dir.join(STATE_FILE);
        let text = std::fs::read_to_string(&state_path).map_err(|source| ModelError::Io {
            path: state_path.clone(),
            source,
        })?;
        let state: TrainState = serde_json::from_str(&text).map_err(|source| ModelError::Json {
            path: state_path.clone(),
            source,
        })?;
        let mut trainer = Self::from_parts(model, config, state.train, state.iteration, device);
        let optim_path = dir.join(OPTIMIZER_FILE);
        let bytes = std::fs::read(&optim_path).map_err(|source| ModelError::Io {
            path: optim_path.clone(),
            source,
        })?;
        if !verify_checksum(&dir, OPTIMIZER_FILE, &bytes)? {
            eprintln!(
                "warning: {} has no checksum in {} (written before checkpoints listed it): \
                 loaded unverified",
                optim_path.display(),
                CHECKSUMS_FILE
            );
        }
        let record = OptimizerRecord::from_bytes(Bytes::from_bytes_vec(bytes)).map_err(|e| {
            ModelError::Weights {
                path: optim_path,
                message: e.to_string(),
            }
        })?;
        trainer.optim = trainer.optim.load_record(record);
        Ok(trainer)
    }
}

impl Trainer {
    /// The folder [`Trainer::resume`] reads for `dir`: `dir` itself, or `<dir>.old` when a
    /// save was interrupted between its renames.
    pub fn checkpoint_dir(dir: &Path) -> PathBuf {
        if !dir.exists() && with_suffix(dir, ".old").exists() {
            with_suffix(dir, ".old")
        } else {
            dir.to_path_buf()
        }
    }
}

fn with_suffix(dir: &Path, suffix: &str) -> PathBuf {
    let mut s = dir.as_os_str().to_owned();
    s.push(suffix);
    PathBuf::from(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::testing::uniform;
    use crate::config::MotDetrConfig;
    use motdetr_geometry::BoxCxcywh;

    fn batch(device: &Device) -> Batch {
        let rgb = uniform([2, 3, 64, 64], 1, device);
        Batch {
            xyz: None,
            rgb,
            targets: vec![
                ImageTargets {
                    boxes: vec![BoxCxcywh::new(0.3, 0.4, 0.2, 0.3)],
                    classes: vec![0],
                    ids: vec![Some(0)],
                    id_classes: None,
                },
                ImageTargets {
                    boxes: vec![BoxCxcywh::new(0.6, 0.5, 0.3, 0.3)],
                    classes: vec![0],
                    ids: vec![Some(1)],
                    id_classes: None,
                },
            ],
        }
    }

    #[test]
    fn older_train_configs_load_with_the_added_fields_filled() {
        let mut v = serde_json::to_value(TrainConfig::new().with_lr(3e-4)).unwrap();
        v["loss"]["id_within_sequence"] = true.into();
        for added in ["objectness_weight", "id_within_sequence"] {
            v["loss"].as_object_mut().unwrap().remove(added);
        }
        v.as_object_mut().unwrap().remove("fairmot_loss");
        assert!(serde_json::from_value::<TrainConfig>(v.clone()).is_err());
        #[derive(serde::Deserialize)]
        struct Outer {
            #[serde(deserialize_with = "deserialize_train_filled")]
            train: TrainConfig,
        }
        let outer: Outer = serde_json::from_value(serde_json::json!({ "train": v })).unwrap();
        assert_eq!(outer.train.lr, 3e-4);
        assert_eq!(outer.train.loss.objectness_weight, 1.0);
        assert!(!outer.train.loss.id_within_sequence);
        assert_eq!(outer.train.fairmot_loss.size_weight, 0.1);
    }

    #[test]
    fn schedule_steps_down() {
        let t = TrainConfig::new();
        assert_eq!(t.lr_at(0), 1e-4);
        assert_eq!(t.lr_at(30_000), 5e-5);
        assert_eq!(t.lr_at(95_000), 1e-4 / 16.0);
    }

    #[test]
    fn overfits_one_batch_and_resumes_identically() {
        let device = Device::flex().autodiff();
        let cfg = MotDetrConfig::preset("tiny-2d")
            .unwrap()
            .with_num_ids(2)
            .with_dropout(0.0);
        let mut trainer = Trainer::new(
            cfg.clone(),
            TrainConfig::new().with_lr(1e-3),
            device.clone(),
        )
        .unwrap();
        *trainer.model_mut() = cfg.init_seeded(&device, 1).into();
        let b = batch(&device);
        let first = trainer.step(&b).unwrap().total;
        for _ in 0..14 {
            trainer.step(&b).unwrap();
        }
        let dir = tempfile::tempdir().unwrap();
        let ckpt = dir.path().join("ckpt");
        trainer.save(&ckpt).unwrap();
        trainer.save(&ckpt).unwrap(); // overwriting an existing checkpoint works
        let mut resumed = Trainer::resume(&ckpt, device.clone()).unwrap();
        assert_eq!(resumed.iteration(), 15);
        let a = trainer.step(&b).unwrap();
        let r = resumed.step(&b).unwrap();
        assert!((a.total - r.total).abs() < 1e-5, "{a:?} vs {r:?}");
        let a = trainer.step(&b).unwrap();
        let r = resumed.step(&b).unwrap();
        assert!(
            (a.total - r.total).abs() < 1e-4,
            "after a resumed step: {a:?} vs {r:?}"
        );
        assert!(
            a.total < first,
            "loss did not go down: {first} -> {}",
            a.total
        );
    }
}
