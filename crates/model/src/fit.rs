//! The training loop: epochs over a [`TrainingSet`], validation mAP@0.5 after NMS each
//! epoch, best and last checkpoints, logs, and bit-identical resumption on CPU.
//!
//! A run folder holds:
//!
//! | path          | what                                                                    |
//! |---------------|-------------------------------------------------------------------------|
//! | `run.json`    | everything the run was started with ([`RunSpec`]), written once          |
//! | `last/`       | resumable checkpoint ([`Trainer::save`]) + `fit_state.json` (position, logs) |
//! | `best/`       | weights + config of the epoch with the best validation mAP@0.5, `best.json` |
//! | `log.csv`     | one row per iteration: losses, learning rate, seconds                    |
//! | `epochs.csv`  | one row per epoch: mean losses, validation mAP@0.5                       |
//! | `log.json`    | the same two tables as JSON                                              |
//!
//! Every file is written atomically; `last/` and its position are swapped in together, so
//! a run killed at any moment resumes from its last checkpoint.
//!
//! Determinism: batches and augmentation are seeded by `(seed, epoch, batch)` (see
//! [`crate::input::batcher`]) and the backend RNG (dropout) is reseeded from
//! `(seed, iteration)` before every step, so on CPU a resumed run produces the same bits
//! as an uninterrupted one.

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::prelude::*;
use motdetr_metrics::coco::{
    CocoAnnotation, CocoCategory, CocoDetection, CocoDets, CocoGt, CocoImage,
};
use serde::{Deserialize, Serialize};

use crate::checkpoint::{save_network, sync_dir, sync_folder, write_atomically};
use crate::error::ModelError;
use crate::inference::{Detector, ImageView};
use crate::input::batcher::stream_seed;
use crate::input::{AugmentConfig, InputNormalisation, TrainingSet, TrainingView};
use crate::loss::LossParts;
use crate::network::{NetworkConfig, NetworkKind};
use crate::train::{TrainConfig, Trainer};

/// Loop settings.
#[derive(Config, Debug)]
pub struct FitConfig {
    /// Passes over the training set (reference: 40).
    #[config(default = 40)]
    pub epochs: usize,
    /// Images per batch (reference: 16).
    #[config(default = 4)]
    pub batch_size: usize,
    /// Seed of data order, augmentation and dropout.
    #[config(default = 0)]
    pub seed: u64,
    /// Also save `last/` every this many iterations (0: only at epoch ends).
    #[config(default = 200)]
    pub checkpoint_every: usize,
}

/// One dataset the run reads, as recorded in `run.json`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SourceSpec {
    pub path: PathBuf,
    pub repeat: usize,
    pub views: usize,
    /// The normalisation of this dataset's views (its own world frame's limits); `None` in
    /// runs written before sources had their own: [`RunSpec::normalisation`] then.
    #[serde(default)]
    pub normalisation: Option<InputNormalisation>,
}

/// What a run was started with (`run.json`). Resuming checks the data against it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunSpec {
    /// Preset name the model config came from (informative).
    pub preset: String,
    /// Either network's config (FairMOT's records its kind, see [`crate::network`]).
    pub model: NetworkConfig,
    #[serde(deserialize_with = "crate::train::deserialize_train_filled")]
    pub train: TrainConfig,
    pub fit: FitConfig,
    #[serde(deserialize_with = "crate::input::augment::deserialize_augment_filled")]
    pub augment: AugmentConfig,
    /// The normalisation of a dataset that records no world frame (written before datasets
    /// did): `train --limits`. Inference uses it for such datasets too; a dataset that
    /// records its frame is normalised by its own limits, in training and at inference.
    pub normalisation: InputNormalisation,
    pub sources: Vec<SourceSpec>,
    pub validation_views: usize,
    /// Validation views are the training views (an overfitting check).
    #[serde(default)]
    pub validate_on_train: bool,
    pub identities: usize,
}

/// One iteration's log row.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct StepRecord {
    pub iteration: usize,
    pub epoch: usize,
    pub lr: f64,
    /// Wall seconds of this step (data preparation + forward + backward + update).
    pub seconds: f64,
    pub loss: LossParts,
}

/// One epoch's log row.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct EpochRecord {
    pub epoch: usize,
    /// Iterations done at the end of the epoch.
    pub iteration: usize,
    /// Means of the epoch's step losses.
    pub loss: LossParts,
    /// mAP@0.5 (COCO, after NMS) on the validation views; `None` without validation views.
    pub val_map50: Option<f64>,
    /// Wall seconds of the whole epoch including validation.
    pub seconds: f64,
}

/// Where the run is and what it has logged (`last/fit_state.json`).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct FitState {
    /// The network whose losses `steps` logs (absent in runs written before FairMOT:
    /// MOT-DETR's).
    #[serde(default)]
    pub network: NetworkKind,
    /// Current epoch (0-based).
    pub epoch: usize,
    /// Next batch of the current epoch.
    pub batch: usize,
    /// The best epoch so far and its validation mAP@0.5 (`None` for a run without
    /// validation views, where the latest epoch counts as the best: JSON has no NaN).
    pub best: Option<(usize, Option<f64>)>,
    pub steps: Vec<StepRecord>,
    pub epochs: Vec<EpochRecord>,
}

/// A run's logs as `log.json` holds them (rewritten with every checkpoint).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct RunLog {
    pub steps: Vec<StepRecord>,
    pub epochs: Vec<EpochRecord>,
}

/// One validated epoch of a [`RunLog`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Validation {
    /// Iterations done at the validation.
    pub iteration: usize,
    /// Training wall seconds (steps and validations, not start-up) up to and including it.
    pub seconds: f64,
    pub map50: f64,
}

impl RunLog {
    /// Reads `dir/log.json`.
    pub fn read(dir: &Path) -> Result<Self, ModelError> {
        read_json(&dir.join(LOG_FILE))
    }

    /// Every epoch with a validation result, seconds summed over all epochs before it.
    pub fn validations(&self) -> Vec<Validation> {
        let mut total = 0.0;
        let mut out = Vec::new();
        for e in &self.epochs {
            total += e.seconds;
            if let Some(map50) = e.val_map50 {
                out.push(Validation {
                    iteration: e.iteration,
                    seconds: total,
                    map50,
                });
            }
        }
        out
    }

    /// When validation mAP@0.5 first reached `target`, and the best and last validations
    /// (the overfitting check's measurement).
    pub fn target_reach(&self, target: f64) -> TargetReach {
        let vals = self.validations();
        TargetReach {
            target,
            met: vals.iter().any(|v| v.map50 >= target),
            first_at_target: vals.iter().find(|v| v.map50 >= target).copied(),
            best: vals
                .iter()
                .copied()
                .max_by(|a, b| a.map50.total_cmp(&b.map50)),
            last: vals.last().copied(),
        }
    }
}

/// [`RunLog::target_reach`]: `None` where the run has no such validation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TargetReach {
    pub target: f64,
    pub met: bool,
    pub first_at_target: Option<Validation>,
    pub best: Option<Validation>,
    pub last: Option<Validation>,
}

/// Named `(x, y)` points of one plotted quantity.
pub type Series = (String, Vec<(f64, f64)>);

impl FitState {
    /// The training summary's data (what `motdetr_viz::training_png` draws): each loss part
    /// per iteration as a running mean over `window` steps (raw steps are too noisy to
    /// read), x in epochs (fractional within an epoch, so an unfinished epoch is drawn at
    /// its place), and validation mAP@0.5 at each epoch's end. The dense objectness loss is
    /// a series only in runs that have it (query selection).
    pub fn summary_series(&self, window: usize) -> (Vec<Series>, Vec<(f64, f64)>) {
        let window = window.max(1);
        let mut parts: Vec<(&str, fn(&LossParts) -> f64)> = if self.network == NetworkKind::FairMot
        {
            vec![
                ("total", |l| l.total),
                ("heatmap", |l| l.heatmap),
                ("size", |l| l.size),
                ("offset", |l| l.offset),
                ("id", |l| l.id),
            ]
        } else {
            vec![
                ("total", |l| l.total),
                ("ce", |l| l.ce),
                ("l1", |l| l.l1),
                ("giou", |l| l.giou),
                ("id", |l| l.id),
            ]
        };
        if self.steps.iter().any(|s| s.loss.objectness > 0.0) {
            parts.push(("objectness", |l| l.objectness));
        }
        let mut per_epoch = std::collections::BTreeMap::<usize, (usize, usize)>::new();
        for s in &self.steps {
            per_epoch.entry(s.epoch).or_insert((s.iteration, 0)).1 += 1;
        }
        // Every epoch has the same number of batches: the first full epoch's count.
        let full = self.epochs.first().map(|e| e.iteration);
        let x_of = |s: &StepRecord| {
            let (first, done) = per_epoch[&s.epoch];
            let n = full.unwrap_or(done);
            s.epoch as f64 + (s.iteration - first + 1) as f64 / n.max(1) as f64
        };
        let losses = parts
            .iter()
            .map(|(name, get)| {
                let v: Vec<f64> = self.steps.iter().map(|s| get(&s.loss)).collect();
                let pts = (0..v.len())
                    .map(|i| {
                        let lo = i.saturating_sub(window - 1);
                        let m = v[lo..=i].iter().sum::<f64>() / (i - lo + 1) as f64;
                        (x_of(&self.steps[i]), m)
                    })
                    .collect();
                (name.to_string(), pts)
            })
            .collect();
        let map = self
            .epochs
            .iter()
            .filter_map(|e| e.val_map50.map(|m| (e.epoch as f64 + 1.0, m)))
            .collect();
        (losses, map)
    }
}

/// Progress reported to the caller (progress bars, plots).
pub trait FitObserver {
    /// After every step; `batches` is the epoch's batch count.
    fn step(&mut self, _state: &FitState, _batches: usize) {}
    /// Before validation of `epoch`.
    fn validating(&mut self, _epoch: usize) {}
    /// After `last/` and the logs were written.
    fn saved(&mut self, _run_dir: &Path, _state: &FitState) {}
}

/// An observer that does nothing.
pub struct Quiet;
impl FitObserver for Quiet {}

/// When [`Fit::run`] stops before the last epoch (a checkpoint is written first).
#[derive(Debug, Clone, Copy, Default)]
pub struct StopAt {
    /// Stop once this many iterations are done.
    pub iteration: Option<usize>,
    /// Stop after the first step that ends beyond this many seconds of this call.
    pub wall_seconds: Option<f64>,
}

pub const RUN_FILE: &str = "run.json";
pub const STATE_FILE: &str = "fit_state.json";
pub const BEST_FILE: &str = "best.json";
/// The step and epoch logs ([`RunLog`]).
pub const LOG_FILE: &str = "log.json";
/// The optimizer state in a `last/` checkpoint (written by [`Trainer::save_with`]).
pub const OPTIMIZER_FILE: &str = crate::train::OPTIMIZER_FILE;

/// A training run in a folder.
pub struct Fit {
    dir: PathBuf,
    spec: RunSpec,
    trainer: Trainer,
    state: FitState,
    /// The data-parallel devices, the trainer's own first ([`Fit::with_devices`]); empty:
    /// every step on the trainer's device.
    devices: Vec<Device>,
    /// `run.json`, open and exclusively locked while this `Fit` lives ([`lock_run`]).
    _lock: Option<std::fs::File>,
}

/// Locks the run in `dir` for one trainer: an exclusive advisory lock on its `run.json`
/// (written once, at the start, so the file stays the same), so that a second process
/// training the same folder, which would interleave its checkpoints and logs with this
/// one's, is refused naming the file. The operating system releases the lock when the
/// process ends, however it ends, so a killed run leaves no stale lock. `None` where the
/// file system has no locks (some network file systems): the run goes on unlocked.
pub(crate) fn lock_run(dir: &Path) -> Result<Option<std::fs::File>, ModelError> {
    let path = dir.join(RUN_FILE);
    let file = std::fs::File::open(&path).map_err(|source| ModelError::Io {
        path: path.clone(),
        source,
    })?;
    match file.try_lock() {
        Ok(()) => Ok(Some(file)),
        Err(std::fs::TryLockError::WouldBlock) => Err(ModelError::Input {
            what: path.display().to_string(),
            message: "is locked: another process is training this run; wait for it to end \
                      or stop it, then resume"
                .into(),
        }),
        Err(std::fs::TryLockError::Error(_)) => Ok(None),
    }
}

impl Fit {
    /// Starts a new run in `dir` with `trainer` fresh (or with ImageNet backbones loaded).
    /// `dir` must be missing or an empty folder: a run folder is resumed instead, and any
    /// other folder holds files the run's own (`log.csv`, `best/`, ...) would overwrite.
    pub fn start(dir: &Path, spec: RunSpec, trainer: Trainer) -> Result<Self, ModelError> {
        if dir.join(RUN_FILE).exists() {
            return Err(ModelError::Input {
                what: dir.display().to_string(),
                message: "already holds a training run: resume it or choose another folder".into(),
            });
        }
        let not_empty = match std::fs::read_dir(dir) {
            Ok(mut entries) => entries.next().is_some(),
            Err(_) => dir.exists(),
        };
        if not_empty {
            return Err(ModelError::Input {
                what: dir.display().to_string(),
                message: "is not empty and holds no training run (no run.json): a run starts \
                          in a new or empty folder"
                    .into(),
            });
        }
        std::fs::create_dir_all(dir).map_err(|source| ModelError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        write_json(&dir.join(RUN_FILE), &spec)?;
        let lock = lock_run(dir)?;
        let network = spec.model.kind();
        Ok(Self {
            dir: dir.to_path_buf(),
            spec,
            trainer,
            state: FitState {
                network,
                ..FitState::default()
            },
            devices: Vec::new(),
            _lock: lock,
        })
    }

    /// Reads a run's `run.json` (to rebuild its data before [`Fit::resume`]).
    pub fn read_spec(dir: &Path) -> Result<RunSpec, ModelError> {
        read_json(&dir.join(RUN_FILE))
    }

    /// Resumes the run in `dir` from `last/` on `device` (an autodiff device).
    pub fn resume(dir: &Path, device: Device) -> Result<Self, ModelError> {
        let spec = Self::read_spec(dir)?;
        let lock = lock_run(dir)?;
        let last = Trainer::checkpoint_dir(&dir.join("last"));
        if !last.exists() {
            return Err(ModelError::Input {
                what: dir.display().to_string(),
                message: "no `last/` checkpoint yet: the run stopped before its first \
                          checkpoint; start it again with the same command without --resume \
                          (the folder is reused)"
                    .into(),
            });
        }
        // `Trainer::resume` verifies the weights' and the optimizer state's checksums.
        let trainer = Trainer::resume(&last, device)?;
        let mut state: FitState = read_json(&last.join(STATE_FILE))?;
        if state.steps.len() != trainer.iteration() {
            return Err(ModelError::Input {
                what: last.join(STATE_FILE).display().to_string(),
                message: format!(
                    "{} logged steps but the checkpoint is at iteration {}",
                    state.steps.len(),
                    trainer.iteration()
                ),
            });
        }
        let best = dir.join("best");
        let best_old = dir.join("best.old");
        // A `best/` swap killed between its two renames left the previous best as
        // `best.old` only: it goes back, so the run never ends without a `best/`.
        if !best.exists() && best_old.is_dir() {
            std::fs::rename(&best_old, &best).map_err(|source| ModelError::Io {
                path: best_old.clone(),
                source,
            })?;
        }
        // A kill after an epoch's `best/` and before its `last/` leaves `best/` ahead of the
        // checkpoint: the epoch is trained again and must beat that `best/`, not the older
        // best the checkpoint knew (on CPU the rerun is bit-identical; on a GPU it may not
        // be, and a worse epoch would replace a better `best/`).
        let best_file = best.join(BEST_FILE);
        if best_file.is_file() {
            let saved: SavedBest = read_json(&best_file)?;
            if saved.iteration > trainer.iteration() {
                state.best = Some((saved.epoch, saved.val_map50));
            }
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            spec,
            trainer,
            state,
            devices: Vec::new(),
            _lock: lock,
        })
    }

    /// Runs every step data-parallel over `devices` (autodiff devices, the trainer's own
    /// first; see [`crate::data_parallel`]): each batch is cut into one shard per device and
    /// the gradients are summed on the main device. A hardware choice, not a setting of the
    /// run: it is not recorded in `run.json`, and a resumed run may use other devices.
    /// Refused when a batch has fewer images than there are devices.
    pub fn with_devices(mut self, devices: Vec<Device>) -> Result<Self, ModelError> {
        let bad = |message: String| ModelError::Config {
            field: "devices",
            message,
        };
        if self.spec.model.kind() != NetworkKind::MotDetr && devices.len() > 1 {
            return Err(bad(format!(
                "data-parallel training is MOT-DETR's only, not {}'s",
                self.spec.model.kind()
            )));
        }
        match devices.first() {
            None => return Err(bad("no device given".into())),
            Some(main) if main != self.trainer.device() => {
                return Err(bad(format!(
                    "the first device ({main:?}) must be the trainer's ({:?})",
                    self.trainer.device()
                )));
            }
            _ => {}
        }
        if devices.len() > self.spec.fit.batch_size {
            return Err(bad(format!(
                "{} devices for batches of {} images: each device needs at least one",
                devices.len(),
                self.spec.fit.batch_size
            )));
        }
        self.devices = devices;
        Ok(self)
    }

    pub fn spec(&self) -> &RunSpec {
        &self.spec
    }

    pub fn state(&self) -> &FitState {
        &self.state
    }

    pub fn trainer(&self) -> &Trainer {
        &self.trainer
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Whether every epoch is done.
    pub fn finished(&self) -> bool {
        self.state.epoch >= self.spec.fit.epochs
    }

    /// Trains until the last epoch or `stop`, validating on `val` after each epoch.
    /// `set` must be the data `run.json` describes (same views, same order).
    pub fn run(
        &mut self,
        set: &TrainingSet,
        val: &[TrainingView],
        stop: StopAt,
        observer: &mut dyn FitObserver,
    ) -> Result<(), ModelError> {
        self.check_data(set, val)?;
        // A run resumed with the iteration it already stopped at does no step: the stop is
        // checked after each step, so without this it would take one more. It still rewrites
        // the logs from the checkpoint: a process killed after writing `last/` and before its
        // logs left them behind the checkpoint, and scripts read how far a run is from them.
        if stop
            .iteration
            .is_some_and(|i| self.trainer.iteration() >= i)
        {
            self.write_logs()?;
            observer.saved(&self.dir, &self.state);
            return Ok(());
        }
        let fit = self.spec.fit.clone();
        let started = Instant::now();
        while self.state.epoch < fit.epochs {
            let epoch = self.state.epoch;
            let epoch_start = Instant::now();
            let batches = set.epoch_batches(fit.seed, epoch, fit.batch_size);
            while self.state.batch < batches.len() {
                let t = Instant::now();
                let device = self.trainer.device().clone();
                let batch = set.make_batch(
                    &batches[self.state.batch],
                    fit.seed,
                    epoch,
                    self.state.batch,
                    &device,
                )?;
                let iteration = self.trainer.iteration();
                device.seed(stream_seed(&[fit.seed, 4, iteration as u64]));
                let lr = self.spec.train.lr_at(iteration);
                // A non-finite loss would poison the weights: the trainer refuses the step
                // before its backward pass, and the run stops before anything is saved, so
                // `last/` and `best/` keep the last good checkpoint.
                let non_finite = |value: f64| ModelError::Input {
                    what: format!("{} iteration {iteration}", self.dir.display()),
                    message: format!(
                        "the loss is {value} (not finite): training stopped without saving, so \
                         last/ keeps the checkpoint before it (resuming repeats the same \
                         steps); start a new run with a lower learning rate"
                    ),
                };
                let step = if self.devices.len() > 1 {
                    crate::data_parallel::step_batch_on(&mut self.trainer, &self.devices, &batch)
                } else {
                    self.trainer.step(&batch)
                };
                let loss = match step {
                    Ok(loss) if loss.total.is_finite() => loss,
                    Ok(loss) => return Err(non_finite(loss.total)),
                    Err(ModelError::NonFinite {
                        what: "training loss",
                        value,
                        ..
                    }) => return Err(non_finite(value.into())),
                    Err(e) => return Err(e),
                };
                self.state.steps.push(StepRecord {
                    iteration,
                    epoch,
                    lr,
                    seconds: t.elapsed().as_secs_f64(),
                    loss,
                });
                self.state.batch += 1;
                observer.step(&self.state, batches.len());
                let done = self.trainer.iteration();
                let stop_now = stop.iteration.is_some_and(|i| done >= i)
                    || stop
                        .wall_seconds
                        .is_some_and(|s| started.elapsed().as_secs_f64() >= s);
                if stop_now && self.state.batch < batches.len() {
                    return self.save_last(observer);
                }
                if fit.checkpoint_every > 0
                    && done % fit.checkpoint_every == 0
                    && self.state.batch < batches.len()
                {
                    self.save_last(observer)?;
                }
            }
            observer.validating(epoch);
            let val_map50 = if val.is_empty() {
                None
            } else {
                validation_map50(&self.trainer, set.need_xyz, val).map_err(|e| match e {
                    ModelError::NonFinite {
                        what: "validation detections",
                        ..
                    } => ModelError::Input {
                        what: format!(
                            "{} iteration {}",
                            self.dir.display(),
                            self.trainer.iteration()
                        ),
                        message: "the model's detections on the validation views are not \
                                finite: the last update overflowed the weights; training stopped \
                                without saving, so last/ keeps the checkpoint before it; start a \
                                new run with a lower learning rate"
                            .into(),
                    },
                    e => e,
                })?
            };
            let steps: Vec<&StepRecord> = self
                .state
                .steps
                .iter()
                .filter(|s| s.epoch == epoch)
                .collect();
            self.state.epochs.push(EpochRecord {
                epoch,
                iteration: self.trainer.iteration(),
                loss: mean_parts(&steps),
                val_map50,
                seconds: epoch_start.elapsed().as_secs_f64(),
            });
            // Without validation views the latest epoch counts as the best.
            let improved = match (val_map50, self.state.best) {
                (Some(m), Some((_, Some(b)))) => m > b,
                _ => true,
            };
            if improved {
                self.state.best = Some((epoch, val_map50));
                self.save_best(epoch, val_map50)?;
            }
            self.state.epoch += 1;
            self.state.batch = 0;
            self.save_last(observer)?;
            let stop_now = stop
                .iteration
                .is_some_and(|i| self.trainer.iteration() >= i)
                || stop
                    .wall_seconds
                    .is_some_and(|s| started.elapsed().as_secs_f64() >= s);
            if stop_now {
                break;
            }
        }
        Ok(())
    }

    fn check_data(&self, set: &TrainingSet, val: &[TrainingView]) -> Result<(), ModelError> {
        let got: Vec<(usize, usize)> = set
            .sources
            .iter()
            .map(|s| (s.views.len(), s.repeat))
            .collect();
        let want: Vec<(usize, usize)> = self
            .spec
            .sources
            .iter()
            .map(|s| (s.views, s.repeat))
            .collect();
        if got != want || val.len() != self.spec.validation_views {
            return Err(ModelError::Input {
                what: self.dir.join(RUN_FILE).display().to_string(),
                message: format!(
                    "the data differs from the run's: (views, repeat) {got:?} vs {want:?}, \
                     validation views {} vs {}",
                    val.len(),
                    self.spec.validation_views
                ),
            });
        }
        Ok(())
    }

    fn save_last(&mut self, observer: &mut dyn FitObserver) -> Result<(), ModelError> {
        let state = serde_json::to_vec(&self.state).map_err(|source| ModelError::Json {
            path: self.dir.join("last").join(STATE_FILE),
            source,
        })?;
        let last = self.dir.join("last");
        // The checkpoint lists the weights' and the optimizer state's checksums.
        self.trainer.save_with(&last, &[(STATE_FILE, &state)])?;
        self.write_logs()?;
        observer.saved(&self.dir, &self.state);
        Ok(())
    }

    fn save_best(&self, epoch: usize, map: Option<f64>) -> Result<(), ModelError> {
        let best = self.dir.join("best");
        let tmp = self.dir.join("best.tmp");
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| ModelError::Io { path, source }
        };
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(io(&tmp))?;
        }
        save_network(&tmp, self.trainer.model(), self.trainer.config())?;
        write_json(
            &tmp.join(BEST_FILE),
            &serde_json::json!({
                "epoch": epoch,
                "iteration": self.trainer.iteration(),
                "val_map50": map,
                "normalisation": self.spec.normalisation,
            }),
        )?;
        sync_folder(&tmp)?;
        // Swap: the old best stays readable as `best.old` until the new one is in place.
        let old = self.dir.join("best.old");
        if best.exists() {
            if old.exists() {
                std::fs::remove_dir_all(&old).map_err(io(&old))?;
            }
            std::fs::rename(&best, &old).map_err(io(&best))?;
        }
        std::fs::rename(&tmp, &best).map_err(io(&best))?;
        if old.exists() {
            sync_dir(&self.dir)?;
            std::fs::remove_dir_all(&old).map_err(io(&old))?;
        }
        Ok(())
    }

    fn write_logs(&self) -> Result<(), ModelError> {
        // Each network's own terms: MOT-DETR's columns are the ones its runs always had.
        let fairmot = self.spec.model.kind() == NetworkKind::FairMot;
        let terms = |l: &LossParts| -> Vec<f64> {
            if fairmot {
                vec![l.heatmap, l.size, l.offset, l.id]
            } else {
                vec![l.ce, l.l1, l.giou, l.id]
            }
        };
        let names = if fairmot {
            "heatmap,size,offset,id"
        } else {
            "ce,l1,giou,id"
        };
        let join = |v: Vec<f64>| v.iter().map(f64::to_string).collect::<Vec<_>>().join(",");
        let mut csv = format!("iteration,epoch,lr,seconds,total,det,{names},s_det,s_id");
        csv += if fairmot { "\n" } else { ",objectness\n" };
        for s in &self.state.steps {
            let l = &s.loss;
            csv += &format!(
                "{},{},{},{:.4},{},{},{},{},{}",
                s.iteration,
                s.epoch,
                s.lr,
                s.seconds,
                l.total,
                l.det,
                join(terms(l)),
                l.s_det,
                l.s_id,
            );
            csv += &if fairmot {
                "\n".to_string()
            } else {
                format!(",{}\n", l.objectness)
            };
        }
        write_atomically(&self.dir.join("log.csv"), csv.as_bytes())?;
        let mut csv = format!("epoch,iteration,seconds,total,det,{names},val_map50");
        csv += if fairmot { "\n" } else { ",objectness\n" };
        for e in &self.state.epochs {
            let l = &e.loss;
            csv += &format!(
                "{},{},{:.2},{},{},{},{}",
                e.epoch,
                e.iteration,
                e.seconds,
                l.total,
                l.det,
                join(terms(l)),
                e.val_map50.map(|m| m.to_string()).unwrap_or_default(),
            );
            csv += &if fairmot {
                "\n".to_string()
            } else {
                format!(",{}\n", l.objectness)
            };
        }
        write_atomically(&self.dir.join("epochs.csv"), csv.as_bytes())?;
        write_json(
            &self.dir.join(LOG_FILE),
            &serde_json::json!({ "steps": self.state.steps, "epochs": self.state.epochs }),
        )
    }
}

fn mean_parts(steps: &[&StepRecord]) -> LossParts {
    let n = steps.len().max(1) as f64;
    let mut m = LossParts::default();
    for s in steps {
        let l = s.loss;
        m.total += l.total / n;
        m.det += l.det / n;
        m.ce += l.ce / n;
        m.l1 += l.l1 / n;
        m.giou += l.giou / n;
        m.id += l.id / n;
        m.objectness += l.objectness / n;
        m.s_det += l.s_det / n;
        m.s_id += l.s_id / n;
        m.heatmap += l.heatmap / n;
        m.size += l.size / n;
        m.offset += l.offset / n;
    }
    m
}

/// COCO mAP@0.5 of the trainer's current model on `views` (native resolution, NMS as at
/// inference, each view normalised by its own limits). `None` when the views hold no ground
/// truth.
pub fn validation_map50(
    trainer: &Trainer,
    need_xyz: bool,
    views: &[TrainingView],
) -> Result<Option<f64>, ModelError> {
    let device = trainer.device().clone().inner();
    let detector = Detector::of_network(trainer.model().clone(), trainer.config(), device);
    map50(&detector, need_xyz, views)
}

/// COCO mAP@0.5 of `detector` on `views` (each normalised by its own limits).
pub fn map50(
    detector: &Detector,
    need_xyz: bool,
    views: &[TrainingView],
) -> Result<Option<f64>, ModelError> {
    let mut images = Vec::new();
    let mut gts = Vec::new();
    let mut dets = Vec::new();
    for (i, v) in views.iter().enumerate() {
        let image_id = i as i64 + 1;
        images.push(CocoImage { id: image_id });
        for b in &v.boxes {
            // pycocotools ignores a match to annotation id 0, so ids start at 1.
            gts.push(CocoAnnotation::new(gts.len() as i64 + 1, image_id, 1, *b));
        }
        let xyz = match (&v.cloud_camera, need_xyz) {
            (Some(c), true) => Some(v.normalisation.limits.normalise_hwc(&c.to_world(&v.pose))),
            _ => None,
        };
        let found = detector.detect(
            ImageView::new(v.width, v.height, &v.rgb),
            xyz.as_deref().map(|x| ImageView::new(v.width, v.height, x)),
        )?;
        // Weights thrown to overflow by the last update give NaN boxes: say so here, not as
        // a malformed detection inside the metric.
        let values = |d: &crate::inference::Detection| {
            let b = d.bbox;
            [d.score, b.x, b.y, b.w, b.h]
        };
        if let Some(bad) = found.iter().flat_map(values).find(|v: &f64| !v.is_finite()) {
            return Err(ModelError::NonFinite {
                what: "validation detections",
                index: i,
                value: bad as f32,
            });
        }
        dets.extend(found.iter().map(|d| CocoDetection {
            image_id,
            category_id: 1,
            bbox: d.bbox,
            score: d.score,
        }));
    }
    if gts.is_empty() {
        return Ok(None);
    }
    let categories = vec![CocoCategory {
        id: 1,
        name: "tomato".into(),
    }];
    let gt = CocoGt::new(images, categories, gts)?;
    let dets = CocoDets::new(dets)?;
    Ok(Some(motdetr_metrics::coco::ap_at_iou(&gt, &dets, 0.5)?))
}

fn write_json(path: &Path, value: &impl Serialize) -> Result<(), ModelError> {
    let text = serde_json::to_string_pretty(value).map_err(|source| ModelError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    write_atomically(path, text.as_bytes())
}

/// The fields of `best/best.json` that a resume compares.
#[derive(Deserialize)]
struct SavedBest {
    epoch: usize,
    iteration: usize,
    val_map50: Option<f64>,
}

pub(crate) fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, ModelError> {
    let text = std::fs::read_to_string(path).map_err(|source| ModelError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|source| ModelError::Json {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An uninterrupted run `a` and a resumed run `b` of one schedule: the same losses
    /// step by step and byte-equal `last/` and `best/` weights.
    fn assert_same_run(a: &Fit, a_dir: &Path, b: &Fit, b_dir: &Path) {
        let losses = |f: &Fit| f.state().steps.iter().map(|s| s.loss).collect::<Vec<_>>();
        assert_eq!(losses(a), losses(b), "loss history differs after resuming");
        for file in ["last/model.bpk", "best/model.bpk"] {
            let x = std::fs::read(a_dir.join(file)).unwrap();
            let y = std::fs::read(b_dir.join(file)).unwrap();
            assert!(
                x == y,
                "{file} differs between the uninterrupted and the resumed run"
            );
        }
    }
    use crate::config::MotDetrConfig;
    use crate::input::TrainingSource;
    use motdetr_geometry::{BoxXywh, CameraPose, OrganisedCloud};

    #[test]
    fn validations_sum_the_seconds_and_skip_epochs_without_validation() {
        let epoch = |epoch, iteration, seconds, val_map50| EpochRecord {
            epoch,
            iteration,
            loss: LossParts::default(),
            val_map50,
            seconds,
        };
        let log = RunLog {
            steps: vec![],
            epochs: vec![
                epoch(0, 10, 8.0, Some(0.1)),
                epoch(1, 20, 7.0, None),
                epoch(2, 30, 9.5, Some(0.95)),
            ],
        };
        let v = log.validations();
        assert_eq!(
            v,
            vec![
                Validation {
                    iteration: 10,
                    seconds: 8.0,
                    map50: 0.1
                },
                Validation {
                    iteration: 30,
                    seconds: 24.5,
                    map50: 0.95
                },
            ]
        );
        let reach = log.target_reach(0.9);
        assert!(reach.met);
        assert_eq!(reach.first_at_target, Some(v[1]));
        assert_eq!((reach.best, reach.last), (Some(v[1]), Some(v[1])));
        let missed = log.target_reach(0.99);
        assert!(!missed.met && missed.first_at_target.is_none());
        assert_eq!(missed.best.map(|b| b.iteration), Some(30));
        let empty = RunLog::default().target_reach(0.5);
        assert_eq!((empty.met, empty.best, empty.last), (false, None, None));
        let dir = tempfile::tempdir().unwrap();
        write_json(&dir.path().join(LOG_FILE), &log).unwrap();
        assert_eq!(RunLog::read(dir.path()).unwrap(), log);
        let e = RunLog::read(&dir.path().join("none")).unwrap_err();
        assert!(e.to_string().contains("log.json"), "{e}");
    }

    #[test]
    fn summary_series_are_running_means_over_fractional_epochs() {
        let step = |iteration: usize, epoch: usize, total: f64| StepRecord {
            iteration,
            epoch,
            lr: 1e-4,
            seconds: 1.0,
            loss: LossParts {
                total,
                ..LossParts::default()
            },
        };
        // Two full epochs of 2 batches, then one step of the third.
        let state = FitState {
            network: NetworkKind::MotDetr,
            epoch: 2,
            batch: 1,
            best: None,
            steps: vec![
                step(1, 0, 4.0),
                step(2, 0, 2.0),
                step(3, 1, 0.0),
                step(4, 1, 2.0),
                step(5, 2, 1.0),
            ],
            epochs: vec![
                EpochRecord {
                    epoch: 0,
                    iteration: 2,
                    loss: LossParts::default(),
                    val_map50: Some(0.25),
                    seconds: 2.0,
                },
                EpochRecord {
                    epoch: 1,
                    iteration: 4,
                    loss: LossParts::default(),
                    val_map50: None,
                    seconds: 2.0,
                },
            ],
        };
        let (losses, map) = state.summary_series(2);
        let names: Vec<&str> = losses.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(
            names,
            ["total", "ce", "l1", "giou", "id"],
            "no objectness loss"
        );
        assert_eq!(
            losses[0].1,
            vec![(0.5, 4.0), (1.0, 3.0), (1.5, 1.0), (2.0, 1.0), (2.5, 1.5)]
        );
        assert_eq!(
            map,
            vec![(1.0, 0.25)],
            "epochs without validation are left out"
        );
        assert_eq!(FitState::default().summary_series(20).1, vec![]);
    }

    /// Dark images with bright squares; the cloud is a plane 0.4 m in front of the camera.
    fn views(n: usize) -> Vec<TrainingView> {
        let (w, h) = (64, 48);
        (0..n)
            .map(|i| {
                let b = BoxXywh::new(8.0 + 4.0 * i as f64, 10.0, 14.0, 12.0);
                let mut rgb = vec![0.1f32; w * h * 3];
                for y in 10..22 {
                    for x in b.x as usize..(b.x + b.w) as usize {
                        rgb[(y * w + x) * 3] = 0.9;
                    }
                }
                let points = (0..w * h)
                    .map(|p| {
                        [
                            ((p % w) as f32 - 32.0) * 0.005,
                            ((p / w) as f32 - 24.0) * 0.005,
                            0.4,
                        ]
                    })
                    .collect();
                TrainingView {
                    name: format!("v{i}"),
                    width: w,
                    height: h,
                    rgb,
                    cloud_camera: Some(OrganisedCloud::new(w, h, points).unwrap()),
                    pose: CameraPose::identity(),
                    normalisation: InputNormalisation::default(),
                    boxes: vec![b],
                    ids: vec![Some(i % 2)],
                }
            })
            .collect()
    }

    /// [`setup`]'s run in `dir` after one iteration, its checkpoint written.
    fn one_step_run(dir: &Path) -> Fit {
        let (mut fit, set, val) = setup(dir);
        let stop = StopAt {
            iteration: Some(1),
            wall_seconds: None,
        };
        fit.run(&set, &val, stop, &mut Quiet).unwrap();
        fit
    }

    /// A run in `dir` (inside a test's own temporary folder: the initial weights go beside it).
    fn setup(dir: &Path) -> (Fit, TrainingSet, Vec<TrainingView>) {
        setup_with(dir, TrainConfig::new().with_lr(1e-3))
    }

    /// [`setup`] with its own training settings.
    fn setup_with(dir: &Path, train: TrainConfig) -> (Fit, TrainingSet, Vec<TrainingView>) {
        setup_network(dir, train, NetworkKind::MotDetr)
    }

    /// [`setup_with`] for either network: tiny-3d, or fairmot-tiny on the same views (RGB
    /// only).
    fn setup_network(
        dir: &Path,
        train: TrainConfig,
        kind: NetworkKind,
    ) -> (Fit, TrainingSet, Vec<TrainingView>) {
        let set = TrainingSet {
            sources: vec![TrainingSource {
                name: "s".into(),
                views: views(5),
                repeat: 1,
            }],
            augment: AugmentConfig::new().with_sizes(vec![[48, 64], [32, 64]]),
            need_xyz: kind == NetworkKind::MotDetr,
            id_groups: None,
        };
        // No dropout: the backend RNG is global and the other tests of this process draw
        // from it concurrently, between the loop's reseeding and the step (the xtask
        // end-to-end test checks resumption with dropout in a process of its own).
        let motdetr = MotDetrConfig::preset("tiny-3d")
            .unwrap()
            .with_num_ids(2)
            .with_dropout(0.0);
        // FairMOT's classifier needs 3 identities at least (`NetworkConfig::min_num_ids`).
        let fairmot = crate::fairmot::FairMotConfig::preset("fairmot-tiny")
            .unwrap()
            .with_num_ids(3);
        let model: NetworkConfig = match kind {
            NetworkKind::MotDetr => motdetr.clone().into(),
            NetworkKind::FairMot => fairmot.clone().into(),
        };
        let fit = FitConfig::new()
            .with_epochs(2)
            .with_batch_size(2)
            .with_checkpoint_every(2);
        let spec = RunSpec {
            preset: "test".into(),
            model: model.clone(),
            train: train.clone(),
            fit,
            augment: set.augment.clone(),
            normalisation: InputNormalisation::default(),
            sources: vec![SourceSpec {
                path: "mem".into(),
                repeat: 1,
                views: 5,
                normalisation: Some(InputNormalisation::default()),
            }],
            validation_views: 2,
            validate_on_train: false,
            identities: 2,
        };
        let device = Device::flex().autodiff();
        // Every run of a test starts from the same weights (drawn from a seed, not from the
        // backend's global RNG) and parameter ids: written once beside the runs, then loaded.
        let init = dir.with_file_name("init");
        if !init.exists() {
            let mut trainer = Trainer::new(model.clone(), train, device.clone()).unwrap();
            *trainer.model_mut() = match kind {
                NetworkKind::MotDetr => motdetr.init_seeded(&device, 3).into(),
                NetworkKind::FairMot => fairmot.init_seeded(&device, 3).into(),
            };
            trainer.save(&init).unwrap();
        }
        let trainer = Trainer::resume(&init, device).unwrap();
        let val = views(2);
        (Fit::start(dir, spec, trainer).unwrap(), set, val)
    }

    #[test]
    fn resumed_run_is_bit_identical_and_writes_every_file() {
        let tmp = tempfile::tempdir().unwrap();
        let (a_dir, b_dir) = (tmp.path().join("a"), tmp.path().join("b"));
        let (mut a, set, val) = setup(&a_dir);
        a.run(&set, &val, StopAt::default(), &mut Quiet).unwrap();
        assert!(a.finished());
        assert_eq!(a.state().steps.len(), 6, "2 epochs x 3 batches");
        assert_eq!(a.state().epochs.len(), 2);
        assert!(
            a.state()
                .epochs
                .iter()
                .all(|e| e.val_map50.is_some_and(|m| (0.0..=1.0).contains(&m)))
        );

        let (mut b, set, val) = setup(&b_dir);
        // Stop mid-epoch 0 (after 1 step: no checkpoint there yet, so this one is written by
        // the stop), then again inside epoch 1, resuming from disk each time.
        b.run(
            &set,
            &val,
            StopAt {
                iteration: Some(1),
                wall_seconds: None,
            },
            &mut Quiet,
        )
        .unwrap();
        drop(b);
        let mut b = Fit::resume(&b_dir, Device::flex().autodiff()).unwrap();
        assert_eq!(b.state().batch, 1);
        b.run(
            &set,
            &val,
            StopAt {
                iteration: Some(4),
                wall_seconds: None,
            },
            &mut Quiet,
        )
        .unwrap();
        drop(b);
        // Resumed with the iteration it stopped at: no step, and the logs rewritten from the
        // checkpoint (here cut back, as a kill between `last/` and the logs leaves them).
        let log_csv = b_dir.join("log.csv");
        let full = std::fs::read_to_string(&log_csv).unwrap();
        assert_eq!(full.lines().count(), 5);
        let cut: Vec<&str> = full.lines().take(3).collect();
        std::fs::write(&log_csv, cut.join("\n") + "\n").unwrap();
        let mut b = Fit::resume(&b_dir, Device::flex().autodiff()).unwrap();
        let at_four = StopAt {
            iteration: Some(4),
            wall_seconds: None,
        };
        b.run(&set, &val, at_four, &mut Quiet).unwrap();
        assert_eq!((b.trainer().iteration(), b.state().steps.len()), (4, 4));
        assert_eq!(std::fs::read_to_string(&log_csv).unwrap(), full);
        b.run(&set, &val, StopAt::default(), &mut Quiet).unwrap();
        assert!(b.finished());

        assert_same_run(&a, &a_dir, &b, &b_dir);
        for file in [
            "run.json",
            "log.csv",
            "epochs.csv",
            "log.json",
            "best/best.json",
            "best/config.json",
        ] {
            assert!(a_dir.join(file).exists(), "{file}");
        }
        let csv = std::fs::read_to_string(a_dir.join("log.csv")).unwrap();
        assert_eq!(csv.lines().count(), 7);
        // A second start in the same folder is refused.
        let (_, _, _) = (0, 0, 0);
        assert!(
            Fit::start(
                &a_dir,
                a.spec().clone(),
                Trainer::resume(&a_dir.join("last"), Device::flex().autodiff()).unwrap()
            )
            .is_err()
        );
    }

    /// Without validation views every epoch counts as the best (JSON has no NaN for its
    /// mAP): the run saves, resumes and finishes.
    #[test]
    fn a_run_without_validation_views_resumes() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("run");
        let (mut fit, set, _) = setup(&dir);
        fit.spec.validation_views = 0;
        write_json(&dir.join(RUN_FILE), &fit.spec).unwrap();
        let at_four = StopAt {
            iteration: Some(4),
            wall_seconds: None,
        };
        fit.run(&set, &[], at_four, &mut Quiet).unwrap();
        assert_eq!(fit.state().best, Some((0, None)));
        drop(fit);
        let mut fit = Fit::resume(&dir, Device::flex().autodiff()).unwrap();
        assert_eq!(fit.state().best, Some((0, None)));
        fit.run(&set, &[], StopAt::default(), &mut Quiet).unwrap();
        assert!(fit.finished());
        assert_eq!(fit.state().best, Some((1, None)));
        let best: serde_json::Value = read_json(&dir.join("best").join(BEST_FILE)).unwrap();
        assert_eq!(
            (best["epoch"].as_u64(), &best["val_map50"]),
            (Some(1), &serde_json::Value::Null)
        );
    }

    /// A kill in the middle of saving `best/`: between its two renames (only `best.old`
    /// is left), or after it and before the epoch's `last/` (`best/` ahead of the
    /// checkpoint). A resume puts the old best back, and compares the retrained epoch with
    /// the `best/` on disk.
    #[test]
    fn a_resume_repairs_an_interrupted_best() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("run");
        let (mut fit, set, val) = setup(&dir);
        let at_four = StopAt {
            iteration: Some(4),
            wall_seconds: None,
        };
        fit.run(&set, &val, at_four, &mut Quiet).unwrap();
        let (epoch, map) = fit.state().best.unwrap();
        drop(fit);
        std::fs::rename(dir.join("best"), dir.join("best.old")).unwrap();
        // Loaded for inference meanwhile, the run is still its best epoch, not `last/`.
        let trained = crate::trained::TrainedModel::load(&dir, Device::flex()).unwrap();
        assert_eq!(trained.checkpoint, dir.join("best.old"));
        let fit = Fit::resume(&dir, Device::flex().autodiff()).unwrap();
        assert!(dir.join("best").join("model.bpk").is_file() && !dir.join("best.old").exists());
        assert_eq!(fit.state().best, Some((epoch, map)));
        drop(fit);
        // `best/` of a later epoch than the checkpoint knows (here written by hand).
        let best_file = dir.join("best").join(BEST_FILE);
        let mut best: serde_json::Value = read_json(&best_file).unwrap();
        best["epoch"] = 1.into();
        best["iteration"] = 6.into();
        best["val_map50"] = 0.75.into();
        write_json(&best_file, &best).unwrap();
        let fit = Fit::resume(&dir, Device::flex().autodiff()).unwrap();
        assert_eq!(fit.state().best, Some((1, Some(0.75))));
    }

    /// FairMOT through the same loop: a few steps of fairmot-tiny on the same views and
    /// batches, stopped and resumed twice, end in the same losses and the same `last/` and
    /// `best/` bytes as the uninterrupted run; the logs carry FairMOT's terms; its
    /// checkpoints record the network, so MOT-DETR's loader refuses them naming the file,
    /// and the trained model detects through [`crate::TrainedModel`].
    #[test]
    fn a_fairmot_run_resumes_bit_identically_and_records_its_network() {
        let tmp = tempfile::tempdir().unwrap();
        let (a_dir, b_dir) = (tmp.path().join("a"), tmp.path().join("b"));
        let train = TrainConfig::new().with_lr(1e-3).with_lr_steps(vec![3]);
        let (mut a, set, val) = setup_network(&a_dir, train.clone(), NetworkKind::FairMot);
        a.run(&set, &val, StopAt::default(), &mut Quiet).unwrap();
        assert!(a.finished());
        assert_eq!(a.state().steps.len(), 6);
        assert_eq!(a.state().network, NetworkKind::FairMot);
        let series: Vec<String> = a
            .state()
            .summary_series(2)
            .0
            .into_iter()
            .map(|s| s.0)
            .collect();
        assert_eq!(series, ["total", "heatmap", "size", "offset", "id"]);
        assert!(
            a.state()
                .steps
                .iter()
                .all(|s| s.loss.heatmap > 0.0 && s.loss.ce == 0.0)
        );
        assert_eq!(
            a.state().steps[3].lr,
            5e-4,
            "the schedule halves at lr_steps"
        );
        assert!(
            a.state()
                .epochs
                .iter()
                .all(|e| e.val_map50.is_some_and(|m| (0.0..=1.0).contains(&m)))
        );

        let (mut b, set, val) = setup_network(&b_dir, train, NetworkKind::FairMot);
        let at = |i| StopAt {
            iteration: Some(i),
            wall_seconds: None,
        };
        b.run(&set, &val, at(1), &mut Quiet).unwrap();
        drop(b);
        let mut b = Fit::resume(&b_dir, Device::flex().autodiff()).unwrap();
        assert_eq!(b.spec().model.kind(), NetworkKind::FairMot);
        b.run(&set, &val, at(4), &mut Quiet).unwrap();
        drop(b);
        let mut b = Fit::resume(&b_dir, Device::flex().autodiff()).unwrap();
        b.run(&set, &val, StopAt::default(), &mut Quiet).unwrap();
        assert!(b.finished());
        // (optimizer.bin is not compared: its record order is not fixed; the losses after
        // each resume are the moments at work.)
        assert_same_run(&a, &a_dir, &b, &b_dir);
        let csv = std::fs::read_to_string(a_dir.join("log.csv")).unwrap();
        assert!(
            csv.starts_with("iteration,epoch,lr,seconds,total,det,heatmap,size,offset,id,"),
            "{csv}"
        );
        let run: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(a_dir.join(RUN_FILE)).unwrap()).unwrap();
        assert_eq!(run["model"]["network"], "fairmot");

        // The other network's loader refuses it, naming the file; no panic.
        let best = a_dir.join("best");
        let e = crate::checkpoint::load_checkpoint(&best, &Device::flex())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(&best.join("config.json").display().to_string())
                && e.contains("FairMOT")
                && e.contains("MOT-DETR"),
            "{e}"
        );
        let model = crate::TrainedModel::load(&a_dir, Device::flex()).unwrap();
        assert_eq!(model.kind(), NetworkKind::FairMot);
        assert!(!model.is_3d());
        let v = &val[0];
        let found = model
            .detector
            .detect(ImageView::new(v.width, v.height, &v.rgb), None)
            .unwrap();
        assert!(
            found
                .iter()
                .all(|d| d.score > 0.4 && d.embedding.len() == 128)
        );
    }

    /// A step whose loss is not finite stops the run with an error naming the iteration,
    /// before anything is saved: `last/` keeps the checkpoint before it, which resumes.
    #[test]
    fn a_non_finite_loss_stops_the_run_and_keeps_the_last_good_checkpoint() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("a");
        // From iteration 2 the learning rate is 1e-3 * 1e32: that step's update throws the
        // weights to ~1e29, and the next forward pass overflows f32.
        let train = TrainConfig::new()
            .with_lr(1e-3)
            .with_lr_steps(vec![2])
            .with_lr_gamma(1e32);
        let (mut fit, set, val) = setup_with(&dir, train);
        let err = fit
            .run(&set, &val, StopAt::default(), &mut Quiet)
            .err()
            .expect("a run whose weights overflow finished");
        let text = err.to_string();
        assert!(
            text.contains("not finite") && text.contains("iteration 3"),
            "{text}"
        );
        assert!(text.contains("lower learning rate"), "{text}");
        drop(fit);
        // Checkpoints every 2 steps: last/ holds the state after iterations 0 and 1, with
        // finite weights; nothing of the poisoned step 2 was written.
        let fit = Fit::resume(&dir, Device::flex().autodiff()).unwrap();
        assert_eq!(fit.state().steps.len(), 2);
        assert!(fit.state().steps.iter().all(|s| s.loss.total.is_finite()));
        let log = std::fs::read_to_string(dir.join("log.csv")).unwrap();
        assert_eq!(log.lines().count(), 3, "header + 2 steps: {log}");
    }

    /// `last/` lists the SHA-256 of its weights and optimizer state; bytes damaged in place
    /// (same length) in either are refused on resume, naming the file.
    #[test]
    fn a_damaged_last_checkpoint_does_not_resume() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("a");
        let fit = one_step_run(&dir);
        drop(fit);
        let last = dir.join("last");
        let sums = std::fs::read_to_string(last.join(crate::checkpoint::CHECKSUMS_FILE)).unwrap();
        assert!(
            sums.contains("  model.bpk\n") && sums.contains("  optimizer.bin\n"),
            "{sums}"
        );
        for name in [OPTIMIZER_FILE, "model.bpk"] {
            let path = last.join(name);
            let good = std::fs::read(&path).unwrap();
            let mut bad = good.clone();
            let mid = bad.len() / 2;
            for b in &mut bad[mid..mid + 64] {
                *b ^= 0xFF;
            }
            std::fs::write(&path, &bad).unwrap();
            let err = Fit::resume(&dir, Device::flex().autodiff())
                .err()
                .expect("a damaged checkpoint resumed");
            let text = err.to_string();
            assert!(text.contains(name) && text.contains("damaged"), "{text}");
            std::fs::write(&path, &good).unwrap();
        }
        Fit::resume(&dir, Device::flex().autodiff()).unwrap();
    }

    /// While a run trains, a second trainer of the same folder (another process, or here
    /// another `Fit`) is refused naming `run.json`; once the first is gone it resumes.
    #[test]
    fn a_run_being_trained_is_not_resumed_beside_it() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("a");
        let fit = one_step_run(&dir);
        let err = Fit::resume(&dir, Device::flex().autodiff())
            .err()
            .expect("a run resumed beside its trainer");
        let text = err.to_string();
        assert!(
            text.contains(RUN_FILE) && text.contains("another process"),
            "{text}"
        );
        drop(fit);
        let resumed = Fit::resume(&dir, Device::flex().autodiff()).unwrap();
        assert_eq!(resumed.state().steps.len(), 1);
    }

    /// A new run never writes into a folder holding anything but nothing: its log.csv and
    /// best/ would overwrite a user's files of the same name.
    #[test]
    fn a_run_starts_only_in_a_new_or_empty_folder() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("a");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("log.csv"), b"mine").unwrap();
        let model = MotDetrConfig::preset("tiny-3d").unwrap().with_num_ids(2);
        let spec_of = |dir: &Path| {
            let (fit, _, _) = setup(dir);
            fit.spec().clone()
        };
        let spec = spec_of(&tmp.path().join("ok"));
        let trainer = Trainer::new(model, TrainConfig::new(), Device::flex().autodiff()).unwrap();
        let err = Fit::start(&dir, spec, trainer).err().expect("refused");
        assert!(err.to_string().contains("holds no training run"), "{err}");
        assert_eq!(std::fs::read(dir.join("log.csv")).unwrap(), b"mine");
        assert!(!dir.join(RUN_FILE).exists());
    }

    #[test]
    fn data_that_does_not_match_the_run_is_refused() {
        let tmp = tempfile::tempdir().unwrap();
        let (mut f, mut set, val) = setup(&tmp.path().join("run"));
        set.sources[0].views.pop();
        let err = f
            .run(&set, &val, StopAt::default(), &mut Quiet)
            .unwrap_err();
        assert!(err.to_string().contains("data differs"), "{err}");
    }
}
