//! A training run's folder and data, for a program that trains in its own process (what
//! `cargo xtask train` does over flags): the settings check before anything is written, a
//! new run's folder (missing, empty, or a run that stopped before its first checkpoint,
//! started again in place), the data of a new or resumed run (each dataset's `train` split,
//! validation views evenly spaced over the `val` splits, each dataset's normalisation checked
//! against what `run.json` recorded), and the refusal of settings given to a resumed run
//! (it takes them all from `run.json`).
//!
//! ```text
//! NewRun { .. }.start(dir, stop, device)?  (check_settings -> prepare_new -> RunData::load
//!   -> check_queries -> Trainer::new -> Fit::start(dir, data.spec(..), trainer)) -> Fit::run
//! check_resume(dir, &[])? -> load_resumed(dir)? -> Fit::resume(dir, device) -> Fit::run
//! ```
//!
//! Errors ([`RunFolderError`]) name the setting's field (`train.lr`, `fit.batch_size`),
//! never a command-line flag: a program renders them with [`RunFolderError::render`] and
//! its own names, or matches the variants.

use std::path::{Path, PathBuf};

use motdetr_data::{DataError, Dataset, FrameKind, Split};
use motdetr_geometry::WorkspaceLimits;

use crate::error::ModelError;
use crate::fit::{Fit, FitConfig, RUN_FILE, RunSpec, SourceSpec, StopAt};
use crate::input::{
    AugmentConfig, Identities, IdentityMode, InputNormalisation, TrainingSet, TrainingSource,
    TrainingView, load_training_views,
};
use crate::network::NetworkConfig;
use crate::train::{TrainConfig, Trainer};
use burn::prelude::Device;

/// What a run folder or a run's data refused.
#[derive(Debug, thiserror::Error)]
pub enum RunFolderError {
    /// A number out of its range; `field` is the config field (`train.lr`, `model.dropout`).
    #[error("setting `{field}` {value} must be {rule}")]
    Setting {
        field: &'static str,
        value: f64,
        rule: &'static str,
    },
    /// A count outside its range (`model.num_queries`): the buffers it sizes would not fit.
    #[error("setting `{field}` {value} must be in [{min}, {max}]")]
    Range {
        field: &'static str,
        value: usize,
        min: usize,
        max: usize,
    },
    /// An input size (`augment.sizes`, `[h, w]`) with a side outside `[32, max]`.
    #[error("setting `{field}` {}x{}: each side must be in [32, {max}]", size[0], size[1])]
    Size {
        field: &'static str,
        size: [usize; 2],
        max: usize,
    },
    /// A count below its minimum (`fit.batch_size`, `fit.epochs`, `repeat`).
    #[error("setting `{field}` {value} must be at least {min}")]
    Count {
        field: &'static str,
        value: usize,
        min: usize,
    },
    /// The folder already holds a run (`run.json`): resume it instead.
    #[error(
        "{}: already holds a training run: resume it or choose another folder",
        dir.display()
    )]
    HoldsRun { dir: PathBuf },
    /// The folder holds files that are not a run's: the run's own would overwrite them.
    #[error(
        "{}: is not empty and holds no training run (no run.json): a run starts in a new or \
         empty folder",
        dir.display()
    )]
    NotEmpty { dir: PathBuf },
    /// Settings given for a resumed run, which takes them all from its `run.json`.
    #[error(
        "resuming {} takes the settings of its run.json, so {} would be ignored",
        dir.display(),
        settings.join(", ")
    )]
    SettingsOnResume { dir: PathBuf, settings: Vec<String> },
    /// No dataset to train on.
    #[error("no dataset given")]
    NoData,
    /// A dataset without training views.
    #[error("{}: no views in the `train` split", dir.display())]
    NoTrainViews { dir: PathBuf },
    /// A dataset that records its own world frame, with other limits than the explicitly
    /// chosen ones for datasets that record none.
    #[error(
        "{}: records its own world frame ({frame:?}) with other limits than the ones chosen \
         for datasets that record no frame",
        dir.display()
    )]
    OwnFrame {
        dir: PathBuf,
        frame: Option<FrameKind>,
    },
    /// A resumed run's dataset now normalises differently from when the run started.
    #[error(
        "{}: the run was trained with the limits {recorded:?} for this dataset, it now \
         records {now:?}; resume on the data the run started with",
        dir.display()
    )]
    LimitsChanged {
        dir: PathBuf,
        recorded: WorkspaceLimits,
        now: WorkspaceLimits,
    },
    /// More objects in a view than the model has queries, with the count chosen explicitly.
    #[error("`model.num_queries` {queries} must be at least the most tomatoes in one view: {}", .problem)]
    TooFewQueries { queries: usize, problem: String },
    /// Opening a dataset failed.
    #[error("opening dataset {}: {source}", dir.display())]
    Dataset {
        dir: PathBuf,
        #[source]
        source: DataError,
    },
    /// Loading views (or reading `run.json`) failed; `at` says what was being done.
    #[error("{at}: {source}")]
    Model {
        at: String,
        #[source]
        source: ModelError,
    },
    /// Removing a never-saved run's files failed.
    #[error("removing {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

impl RunFolderError {
    /// The message with setting fields written as `name(field)` (a program's flag names);
    /// every other error as [`std::fmt::Display`] writes it.
    pub fn render(&self, name: &dyn Fn(&'static str) -> String) -> String {
        match self {
            Self::Setting { field, value, rule } => {
                format!("{} {value} must be {rule}", name(field))
            }
            Self::Count { field, value, min } => {
                format!("{} {value} must be at least {min}", name(field))
            }
            Self::Range {
                field,
                value,
                min,
                max,
            } => format!("{} {value} must be in [{min}, {max}]", name(field)),
            Self::Size { field, size, max } => format!(
                "{} {}x{}: each side must be in [32, {max}]",
                name(field),
                size[0],
                size[1]
            ),
            Self::TooFewQueries { queries, problem } => format!(
                "{} {queries} must be at least the most tomatoes in one view: {problem}",
                name("model.num_queries")
            ),
            other => other.to_string(),
        }
    }
}

/// Refuses non-finite or out-of-range numbers before anything is written (a NaN learning
/// rate would otherwise fail only after the first step, as a NaN cost matrix, leaving a run
/// that never saved): learning rate and backbone factor, loss weights, dropout, box-size
/// init, augmentation ([`AugmentConfig::validate`]), batch size and epochs, and the stop
/// time.
pub fn check_settings(
    model: &NetworkConfig,
    train: &TrainConfig,
    fit: &FitConfig,
    augment: &AugmentConfig,
    stop: &StopAt,
) -> Result<(), RunFolderError> {
    let rule = |field, value: Option<f64>, ok: fn(f64) -> bool, rule| match value {
        Some(value) if !(value.is_finite() && ok(value)) => {
            Err(RunFolderError::Setting { field, value, rule })
        }
        _ => Ok(()),
    };
    let positive = |v: f64| v > 0.0;
    let non_negative = |v: f64| v >= 0.0;
    let loss = &train.loss;
    rule("train.lr", Some(train.lr), positive, "finite and > 0")?;
    rule(
        "train.backbone_lr_factor",
        Some(train.backbone_lr_factor),
        non_negative,
        "finite and >= 0",
    )?;
    rule(
        "augment.hue",
        Some(augment.hue),
        |v| (0.0..=0.5).contains(&v),
        "in [0, 0.5]",
    )?;
    // MOT-DETR's own settings; FairMOT's config has none of them.
    let motdetr = model.as_motdetr();
    rule(
        "model.box_size_init",
        motdetr.and_then(|m| m.box_size_init),
        |v| v > 0.0 && v < 1.0,
        "in (0, 1)",
    )?;
    for (field, value) in [
        ("train.loss.objectness_weight", loss.objectness_weight),
        ("train.loss.background_weight", loss.background_weight),
        ("train.loss.ce_weight", loss.ce_weight),
    ] {
        rule(field, Some(value), non_negative, "finite and >= 0")?;
    }
    rule(
        "model.dropout",
        motdetr.map(|m| m.dropout),
        |v| (0.0..1.0).contains(&v),
        "in [0, 1)",
    )?;
    rule(
        "stop.wall_seconds",
        stop.wall_seconds,
        positive,
        "finite and > 0",
    )?;
    // A run stopped at iteration 0 would write its logs and no checkpoint.
    if stop.iteration == Some(0) {
        return Err(RunFolderError::Count {
            field: "stop.iteration",
            value: 0,
            min: 1,
        });
    }
    for (field, value) in [
        ("fit.batch_size", fit.batch_size),
        ("fit.epochs", fit.epochs),
    ] {
        if value == 0 {
            return Err(RunFolderError::Count {
                field,
                value,
                min: 1,
            });
        }
    }
    // Sizes that set allocations: refused by name before the network or a batch is built.
    if let Some(model) = motdetr
        && !(1..=crate::config::MAX_QUERIES).contains(&model.num_queries)
    {
        return Err(RunFolderError::Range {
            field: "model.num_queries",
            value: model.num_queries,
            min: 1,
            max: crate::config::MAX_QUERIES,
        });
    }
    let max = crate::input::augment::MAX_INPUT_SIDE;
    if let Some(&size) = augment
        .sizes
        .iter()
        .find(|s| s.iter().any(|&v| !(32..=max).contains(&v)))
    {
        return Err(RunFolderError::Size {
            field: "augment.sizes",
            size,
            max,
        });
    }
    augment.validate().map_err(|source| RunFolderError::Model {
        at: "augmentation".into(),
        source,
    })
}

/// Files a run writes before its first checkpoint: `run.json`, the first epoch's `best/`
/// (saved just before `last/`, and in a swap `best.old`) and the folders of a save in
/// progress (`.tmp`). A folder holding only these is a run that never saved a checkpoint.
pub const NEVER_SAVED: [&str; 5] = [RUN_FILE, "last.tmp", "best.tmp", "best", "best.old"];

/// Whether `dir` holds a run that was stopped (killed, or failed) before its first
/// checkpoint: nothing but [`NEVER_SAVED`] files, `run.json` among them.
pub fn never_saved(dir: &Path) -> bool {
    dir.join(RUN_FILE).is_file()
        && std::fs::read_dir(dir).is_ok_and(|entries| {
            entries
                .filter_map(Result::ok)
                .all(|e| NEVER_SAVED.iter().any(|n| e.file_name() == *n))
        })
}

/// What [`prepare_new`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NewFolder {
    /// Missing or empty: the run starts there.
    Fresh,
    /// A run that never saved a checkpoint: its files were removed (they are the run's own,
    /// and it has nothing to resume) and the run starts again in place.
    Restarted,
}

/// Readies `dir` for a new run, before its data is read: missing or an empty folder, or a
/// run that never saved ([`NewFolder::Restarted`]). A folder holding a run is for resuming
/// ([`RunFolderError::HoldsRun`]); any other folder holds a user's files that the run's
/// (`log.csv`, `best/`, ...) would overwrite ([`RunFolderError::NotEmpty`]).
pub fn prepare_new(dir: &Path) -> Result<NewFolder, RunFolderError> {
    if never_saved(dir) {
        // A run before its first checkpoint may still be training: its files are not
        // removed under it (the lock is only tried here, and let go at once).
        crate::fit::lock_run(dir).map_err(|source| RunFolderError::Model {
            at: format!("starting a run in {}", dir.display()),
            source,
        })?;
        for name in NEVER_SAVED {
            let path = dir.join(name);
            let removed = if path.is_dir() {
                std::fs::remove_dir_all(&path)
            } else if path.exists() {
                std::fs::remove_file(&path)
            } else {
                Ok(())
            };
            removed.map_err(|source| RunFolderError::Io { path, source })?;
        }
        return Ok(NewFolder::Restarted);
    }
    if dir.join(RUN_FILE).exists() {
        return Err(RunFolderError::HoldsRun {
            dir: dir.to_path_buf(),
        });
    }
    if dir.exists() {
        let empty = dir.is_dir()
            && std::fs::read_dir(dir)
                .map_err(|source| RunFolderError::Io {
                    path: dir.to_path_buf(),
                    source,
                })?
                .next()
                .is_none();
        if !empty {
            return Err(RunFolderError::NotEmpty {
                dir: dir.to_path_buf(),
            });
        }
    }
    Ok(NewFolder::Fresh)
}

/// Refuses `settings` (names of settings the caller was given for the run in `dir`, e.g. its
/// flags) for a resumed run, which takes every setting from its `run.json`.
pub fn check_resume(dir: &Path, settings: &[String]) -> Result<(), RunFolderError> {
    if settings.is_empty() {
        Ok(())
    } else {
        Err(RunFolderError::SettingsOnResume {
            dir: dir.to_path_buf(),
            settings: settings.to_vec(),
        })
    }
}

/// One dataset a run trains on.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetSource {
    pub path: PathBuf,
    /// Copies of each view per epoch (>= 1).
    pub repeat: usize,
}

/// How the XYZ images of a run's datasets are normalised.
#[derive(Debug, Clone)]
pub struct Limits {
    /// For a dataset that records no world frame (written before datasets did).
    pub fallback: InputNormalisation,
    /// `fallback` was chosen explicitly: a dataset recording other limits is refused
    /// ([`RunFolderError::OwnFrame`]) rather than normalised by its own.
    pub explicit: bool,
    /// The sources of the run being resumed: each dataset must still normalise as it did.
    pub recorded: Option<Vec<SourceSpec>>,
}

/// What to load for a run.
#[derive(Debug, Clone)]
pub struct DataRequest {
    pub datasets: Vec<DatasetSource>,
    /// The model takes RGB + XYZ (load the clouds).
    pub need_xyz: bool,
    pub limits: Limits,
    pub augment: AugmentConfig,
    /// At most this many validation views, evenly spaced over all datasets' val splits.
    pub val_views: Option<usize>,
    /// Validate on the training views (an overfitting check) instead of the `val` split.
    pub validate_on_train: bool,
    /// The ID loss over each box's own sequence (the identities' groups are built).
    pub id_within_sequence: bool,
}

/// Something the caller may want to tell its user; nothing was refused.
#[derive(Debug, Clone, PartialEq)]
pub enum RunNote {
    /// A dataset records no world frame: its clouds are normalised by the fallback limits.
    NoWorldFrame {
        dir: PathBuf,
        limits: WorkspaceLimits,
    },
    /// A view has more objects than the preset's queries (a count not chosen explicitly).
    TooManyObjects {
        view: String,
        objects: usize,
        queries: usize,
    },
}

impl RunNote {
    /// The note for a user, with the settings it names written as `name(field)` (a
    /// program's flag names: `limits`, `model.num_queries`).
    pub fn render(&self, name: &dyn Fn(&'static str) -> String) -> String {
        match self {
            Self::NoWorldFrame { dir, limits } => format!(
                "{}: dataset.json records no world frame (written before datasets did); its \
                 clouds are normalised by {} ({limits:?})",
                dir.display(),
                name("limits")
            ),
            Self::TooManyObjects {
                view,
                objects,
                queries,
            } => format!(
                "view {view} has {objects} tomatoes, more than the model's {queries} queries; \
                 set {} to {objects} or more",
                name("model.num_queries")
            ),
        }
    }
}

/// The loaded data of a run.
pub struct RunData {
    pub set: TrainingSet,
    pub val: Vec<TrainingView>,
    pub identities: Identities,
    /// The datasets as `run.json` records them.
    pub sources: Vec<SourceSpec>,
    pub notes: Vec<RunNote>,
}

/// Every `k`-th index so that at most `max` remain, evenly spaced.
fn evenly(indices: Vec<usize>, max: Option<usize>) -> Vec<usize> {
    match max {
        Some(m) if m < indices.len() => (0..m).map(|k| indices[k * indices.len() / m]).collect(),
        _ => indices,
    }
}

/// The normalisation of dataset `k` (see [`Limits`]), and a note when it has no frame.
fn dataset_normalisation(
    ds: &Dataset,
    k: usize,
    limits: &Limits,
    notes: &mut Vec<RunNote>,
) -> Result<InputNormalisation, RunFolderError> {
    let (normalisation, own) = InputNormalisation::of_dataset(ds, limits.fallback);
    let dir = ds.dir().to_path_buf();
    if !own {
        notes.push(RunNote::NoWorldFrame {
            dir: dir.clone(),
            limits: limits.fallback.limits,
        });
    } else if limits.explicit && normalisation != limits.fallback {
        return Err(RunFolderError::OwnFrame {
            dir,
            frame: ds.world_frame().map(|w| w.frame),
        });
    }
    if let Some(recorded) = limits
        .recorded
        .as_ref()
        .and_then(|r| r.get(k))
        .map(|s| s.normalisation.unwrap_or(limits.fallback))
        && recorded != normalisation
    {
        return Err(RunFolderError::LimitsChanged {
            dir,
            recorded: recorded.limits,
            now: normalisation.limits,
        });
    }
    Ok(normalisation)
}

impl RunData {
    /// Loads the `train` split of every dataset (in order; each source named `d<k>` in the
    /// identity keys) and the validation views.
    pub fn load(request: &DataRequest) -> Result<Self, RunFolderError> {
        if request.datasets.is_empty() {
            return Err(RunFolderError::NoData);
        }
        let mut identities = Identities::default();
        let (mut sources, mut specs, mut notes) = (Vec::new(), Vec::new(), Vec::new());
        let mut val_indices = Vec::new();
        let mut opened = Vec::new();
        for (k, source) in request.datasets.iter().enumerate() {
            let path = &source.path;
            if source.repeat == 0 {
                return Err(RunFolderError::Count {
                    field: "repeat",
                    value: 0,
                    min: 1,
                });
            }
            let ds = Dataset::open(path).map_err(|source| RunFolderError::Dataset {
                dir: path.clone(),
                source,
            })?;
            let normalisation = dataset_normalisation(&ds, k, &request.limits, &mut notes)?;
            let train: Vec<usize> = (0..ds.len())
                .filter(|&i| ds.split(i) == Split::Train)
                .collect();
            if train.is_empty() {
                return Err(RunFolderError::NoTrainViews { dir: path.clone() });
            }
            let name = format!("d{k}");
            let views = load_training_views(
                &ds,
                &train,
                &name,
                request.need_xyz,
                normalisation,
                IdentityMode::Allocate(&mut identities),
            )
            .map_err(|source| RunFolderError::Model {
                at: format!("loading training views of {}", path.display()),
                source,
            })?;
            specs.push(SourceSpec {
                path: path.clone(),
                repeat: source.repeat,
                views: views.len(),
                normalisation: Some(normalisation),
            });
            sources.push(TrainingSource {
                name,
                views,
                repeat: source.repeat,
            });
            let val_split = if request.validate_on_train {
                Split::Train
            } else {
                Split::Val
            };
            val_indices.push(
                (0..ds.len())
                    .filter(|&i| ds.split(i) == val_split)
                    .collect::<Vec<_>>(),
            );
            opened.push((ds, normalisation));
        }
        let all: Vec<(usize, usize)> = val_indices
            .iter()
            .enumerate()
            .flat_map(|(d, v)| v.iter().map(move |&i| (d, i)))
            .collect();
        let mut val = Vec::new();
        for p in evenly((0..all.len()).collect(), request.val_views) {
            let (d, i) = all[p];
            let (ds, normalisation) = &opened[d];
            let views = load_training_views(
                ds,
                &[i],
                "val",
                request.need_xyz,
                *normalisation,
                IdentityMode::Ignore,
            )
            .map_err(|source| RunFolderError::Model {
                at: format!(
                    "loading validation view {i} of {}",
                    request.datasets[d].path.display()
                ),
                source,
            })?;
            val.extend(views);
        }
        Ok(Self {
            set: TrainingSet {
                sources,
                augment: request.augment.clone(),
                need_xyz: request.need_xyz,
                id_groups: request.id_within_sequence.then(|| identities.groups()),
            },
            val,
            identities,
            sources: specs,
            notes,
        })
    }

    /// DETR gives each object its own query: a view (training or validation) with more
    /// objects than `queries` cannot be learnt whole (as many is fine). A count chosen
    /// explicitly (`explicit`) is refused ([`RunFolderError::TooFewQueries`]); a preset's is
    /// only noted ([`RunNote::TooManyObjects`], in [`RunData::notes`]).
    pub fn check_queries(&mut self, queries: usize, explicit: bool) -> Result<(), RunFolderError> {
        let most = self
            .set
            .sources
            .iter()
            .flat_map(|s| s.views.iter())
            .chain(self.val.iter())
            .max_by_key(|v| v.boxes.len());
        let Some(view) = most.filter(|v| v.boxes.len() > queries) else {
            return Ok(());
        };
        if explicit {
            return Err(RunFolderError::TooFewQueries {
                queries,
                problem: format!(
                    "view {} has {} tomatoes, more than the model's {queries} queries",
                    view.name,
                    view.boxes.len()
                ),
            });
        }
        let note = RunNote::TooManyObjects {
            view: view.name.clone(),
            objects: view.boxes.len(),
            queries,
        };
        self.notes.push(note);
        Ok(())
    }

    /// The `run.json` of a new run on this data (`model.num_ids` set to its identities).
    #[allow(clippy::too_many_arguments)]
    pub fn spec(
        &self,
        preset: &str,
        mut model: NetworkConfig,
        train: TrainConfig,
        fit: FitConfig,
        normalisation: InputNormalisation,
        validate_on_train: bool,
    ) -> RunSpec {
        model.set_num_ids(self.identities.len().max(model.min_num_ids()));
        RunSpec {
            preset: preset.to_string(),
            model,
            train,
            fit,
            augment: self.set.augment.clone(),
            normalisation,
            sources: self.sources.clone(),
            validation_views: self.val.len(),
            validate_on_train,
            identities: self.identities.len(),
        }
    }
}

/// Everything a new run starts from (what `cargo xtask train`'s flags choose).
#[derive(Debug, Clone)]
pub struct NewRun {
    /// The preset the model config came from (recorded in `run.json`).
    pub preset: String,
    /// Either network's config.
    pub model: NetworkConfig,
    pub train: TrainConfig,
    pub fit: FitConfig,
    /// The data and, in `data.augment`, the augmentation.
    pub data: DataRequest,
    /// The hue strength to check even when `data.augment` leaves colour alone: a NaN given
    /// for an unused setting is still a mistake to report.
    pub hue: f64,
    /// `model.num_queries` was chosen by the user: too few queries for a view is then
    /// refused ([`RunFolderError::TooFewQueries`]), otherwise noted.
    pub queries_explicit: bool,
    /// torchvision ResNet weights (`.pth` / `.safetensors`) for every backbone.
    pub backbone_weights: Option<PathBuf>,
}

/// A run [`NewRun::start`] began: its loop, its data and what the start did.
pub struct StartedRun {
    pub fit: Fit,
    pub data: RunData,
    /// The folder held a run that stopped before its first checkpoint; it starts again there.
    pub restarted: bool,
    /// Tensors loaded from [`NewRun::backbone_weights`], one count per backbone.
    pub imported: Vec<usize>,
}

impl NewRun {
    /// Starts the run in `dir`, in the order that keeps a refused run from writing
    /// anything: the settings are checked, then the folder readied (a run never overwrites
    /// files it did not write), then the data loaded, the network initialised from
    /// `fit.seed` (and the backbone weights) and `run.json` written.
    pub fn start(
        &self,
        dir: &Path,
        stop: &StopAt,
        device: &Device,
    ) -> Result<StartedRun, RunFolderError> {
        let checked = AugmentConfig {
            hue: self.hue,
            ..self.data.augment.clone()
        };
        check_settings(&self.model, &self.train, &self.fit, &checked, stop)?;
        let restarted = prepare_new(dir)? == NewFolder::Restarted;
        let mut data = RunData::load(&self.data)?;
        if let Some(m) = self.model.as_motdetr() {
            data.check_queries(m.num_queries, self.queries_explicit)?;
        }
        let spec = data.spec(
            &self.preset,
            self.model.clone(),
            self.train.clone(),
            self.fit.clone(),
            self.data.limits.fallback,
            self.data.validate_on_train,
        );
        let model_error = |at: String| move |source| RunFolderError::Model { at, source };
        // The initial weights come from the seed too.
        device.seed(self.fit.seed);
        let mut trainer = Trainer::new(spec.model.clone(), spec.train.clone(), device.clone())
            .map_err(model_error("initialising the network".into()))?;
        let mut imported = Vec::new();
        if let Some(w) = &self.backbone_weights {
            for (k, net) in trainer.model_mut().backbones_mut().into_iter().enumerate() {
                let at = format!("loading backbone {k} from {}", w.display());
                let report =
                    crate::import::load_torchvision_resnet(net, w).map_err(model_error(at))?;
                imported.push(report.applied);
            }
        }
        let fit = Fit::start(dir, spec, trainer).map_err(model_error(format!(
            "starting the run in {}",
            dir.display()
        )))?;
        Ok(StartedRun {
            fit,
            data,
            restarted,
            imported,
        })
    }
}

/// The `run.json` of the run in `dir` and its data, loaded as the run recorded it (every
/// dataset must still normalise as it did: [`RunFolderError::LimitsChanged`]).
pub fn load_resumed(dir: &Path) -> Result<(RunSpec, RunData), RunFolderError> {
    let spec = crate::fit::Fit::read_spec(dir).map_err(|source| RunFolderError::Model {
        at: format!("resuming {}", dir.display()),
        source,
    })?;
    let request = DataRequest {
        datasets: spec
            .sources
            .iter()
            .map(|s| DatasetSource {
                path: s.path.clone(),
                repeat: s.repeat,
            })
            .collect(),
        need_xyz: spec.model.input() == crate::InputKind::RgbXyz,
        limits: Limits {
            fallback: spec.normalisation,
            explicit: false,
            recorded: Some(spec.sources.clone()),
        },
        augment: spec.augment.clone(),
        val_views: Some(spec.validation_views),
        validate_on_train: spec.validate_on_train,
        id_within_sequence: spec.train.loss.id_within_sequence,
    };
    let data = RunData::load(&request)?;
    Ok((spec, data))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::MotDetrConfig;

    type Settings = (MotDetrConfig, TrainConfig, FitConfig, AugmentConfig, StopAt);

    /// The defaults with `edit` applied, checked; the error as a program with the flag
    /// names of `cargo xtask train` renders it.
    fn refused(edit: fn(&mut Settings)) -> Option<String> {
        let mut s = (
            MotDetrConfig::preset("tiny-3d").unwrap(),
            TrainConfig::new(),
            FitConfig::new(),
            AugmentConfig::new(),
            StopAt::default(),
        );
        edit(&mut s);
        let flag =
            |f: &'static str| format!("--{}", f.rsplit('.').next().unwrap().replace('_', "-"));
        let (model, train, fit, augment, stop) = &s;
        check_settings(&model.clone().into(), train, fit, augment, stop)
            .err()
            .map(|e| e.render(&flag))
    }

    #[test]
    fn settings_out_of_range_are_refused_naming_the_field() {
        assert_eq!(refused(|_| {}), None);
        let e = RunFolderError::Setting {
            field: "train.lr",
            value: f64::NAN,
            rule: "finite and > 0",
        };
        assert_eq!(
            e.to_string(),
            "setting `train.lr` NaN must be finite and > 0"
        );
        let cases: [(fn(&mut Settings), &str); 13] = [
            (|s| s.1.lr = f64::NAN, "--lr NaN must be finite and > 0"),
            (|s| s.0.dropout = 1.5, "--dropout 1.5 must be in [0, 1)"),
            (
                |s| s.1.loss.ce_weight = f64::INFINITY,
                "--ce-weight inf must be finite and >= 0",
            ),
            (|s| s.3.hue = 0.7, "--hue 0.7 must be in [0, 0.5]"),
            (
                |s| s.0.box_size_init = Some(1.0),
                "--box-size-init 1 must be in (0, 1)",
            ),
            (|s| s.2.batch_size = 0, "--batch-size 0 must be at least 1"),
            (|s| s.2.epochs = 0, "--epochs 0 must be at least 1"),
            (
                |s| s.4.wall_seconds = Some(-1.0),
                "--wall-seconds -1 must be finite and > 0",
            ),
            (
                |s| s.4.iteration = Some(0),
                "--iteration 0 must be at least 1",
            ),
            (
                |s| s.3.sizes = vec![[8, 8]],
                "--sizes 8x8: each side must be in [32, 4096]",
            ),
            (
                |s| s.3.sizes = vec![[270, 100_000]],
                "--sizes 270x100000: each side must be in [32, 4096]",
            ),
            (
                |s| s.0.num_queries = 100_000_000,
                "--num-queries 100000000 must be in [1, 10000]",
            ),
            (
                |s| s.3.brightness = f64::NAN,
                "augmentation: invalid configuration",
            ),
        ];
        for (edit, says) in cases {
            let e = refused(edit).expect(says);
            assert!(e.starts_with(says), "{e}");
        }
    }

    #[test]
    fn a_new_run_needs_a_new_or_empty_folder_or_one_that_never_saved() {
        let tmp = tempfile::tempdir().unwrap();
        let missing = tmp.path().join("missing");
        assert_eq!(prepare_new(&missing).unwrap(), NewFolder::Fresh);
        assert!(
            !missing.exists(),
            "nothing is created before the run starts"
        );
        let empty = tmp.path().join("empty");
        std::fs::create_dir(&empty).unwrap();
        assert_eq!(prepare_new(&empty).unwrap(), NewFolder::Fresh);

        let user = tmp.path().join("user");
        std::fs::create_dir(&user).unwrap();
        std::fs::write(user.join("log.csv"), b"mine").unwrap();
        let e = prepare_new(&user).unwrap_err();
        assert!(matches!(e, RunFolderError::NotEmpty { .. }), "{e}");
        assert!(e.to_string().contains("holds no training run"), "{e}");
        assert_eq!(std::fs::read(user.join("log.csv")).unwrap(), b"mine");
        let file = tmp.path().join("file");
        std::fs::write(&file, b"x").unwrap();
        assert!(matches!(
            prepare_new(&file),
            Err(RunFolderError::NotEmpty { .. })
        ));

        let run = tmp.path().join("run");
        std::fs::create_dir_all(run.join("last")).unwrap();
        std::fs::write(run.join(RUN_FILE), b"{}").unwrap();
        assert!(!never_saved(&run));
        let e = prepare_new(&run).unwrap_err();
        assert!(
            e.to_string().contains("already holds a training run"),
            "{e}"
        );

        let never = tmp.path().join("never");
        std::fs::create_dir_all(never.join("last.tmp")).unwrap();
        std::fs::write(never.join(RUN_FILE), b"{}").unwrap();
        assert!(never_saved(&never));
        // Still training before its first checkpoint (its trainer holds the lock): kept.
        let held = crate::fit::lock_run(&never).unwrap();
        let e = prepare_new(&never).unwrap_err();
        assert!(e.to_string().contains("another process"), "{e}");
        assert!(never.join(RUN_FILE).exists() && never.join("last.tmp").exists());
        drop(held);
        assert_eq!(prepare_new(&never).unwrap(), NewFolder::Restarted);
        assert!(never.is_dir() && std::fs::read_dir(&never).unwrap().next().is_none());
        // Killed after its first epoch's `best/` and before its first `last/`: nothing to
        // resume, so it restarts too (else neither a resume nor a new start would take it).
        std::fs::create_dir_all(never.join("best")).unwrap();
        std::fs::write(never.join(RUN_FILE), b"{}").unwrap();
        assert!(never_saved(&never));
        assert_eq!(prepare_new(&never).unwrap(), NewFolder::Restarted);
        assert!(std::fs::read_dir(&never).unwrap().next().is_none());
    }

    #[test]
    fn a_resumed_run_takes_no_settings() {
        let dir = Path::new("runs/a");
        check_resume(dir, &[]).unwrap();
        let e = check_resume(dir, &["lr".into(), "epochs".into()]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "resuming runs/a takes the settings of its run.json, so lr, epochs would be ignored"
        );
    }

    #[test]
    fn evenly_spaces_and_keeps_short_lists() {
        assert_eq!(evenly((0..10).collect(), Some(3)), vec![0, 3, 6]);
        assert_eq!(evenly((0..2).collect(), Some(3)), vec![0, 1]);
        assert_eq!(evenly((0..4).collect(), None), vec![0, 1, 2, 3]);
    }
}
