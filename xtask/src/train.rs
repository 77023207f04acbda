//! `cargo xtask train`: trains MOT-DETR on datasets in the synthetic crate's format (which is
//! the real data's format), with optional real-data mixing.
//!
//! ```text
//! cargo xtask train --preset tiny-3d --data DIR [--real DIR --real-repeat K] --out RUN
//!                   [--epochs N] [--batch-size B] [--seed S] [--size-scale F] ...
//! cargo xtask train --out RUN --resume          # continues RUN where it stopped
//! ```
//!
//! Training views are the `train` split of each dataset, validation views the `val`
//! split; test plants are never read. The run folder is described in
//! `motdetr_model::fit`; this command adds a progress bar and `RUN/loss.png`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use indicatif::{ProgressBar, ProgressStyle};
use motdetr_data::{Dataset, Split};
use motdetr_geometry::{PoseNoise, WorkspaceLimits};
use motdetr_model::fit::{Fit, FitConfig, FitObserver, FitState, RunSpec, SourceSpec, StopAt};
use motdetr_model::input::{
    AugmentConfig, Identities, IdentityMode, InputNormalisation, TrainingSet, TrainingSource,
    TrainingView, load_training_views,
};
use motdetr_model::train::{TrainConfig, Trainer};
use motdetr_model::{Backend, InputKind, LossConfig, MotDetrConfig, QuerySource};

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum LimitsArg {
    /// Plant frame of the synthetic data.
    Synthetic,
    /// Robot-base frame of the real data.
    Real,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum PoseNoiseArg {
    /// The reference code's world translation U(±0.005 m).
    Code,
    /// The paper's 6-DoF Gaussian, std 0.005.
    Paper,
    None,
}

/// `--query-source`: where the decoder's queries come from ([`QuerySource`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum QuerySourceArg {
    /// Learnable queries, the same for every image (the paper presets).
    Learned,
    /// Two-stage query selection: an objectness head on the encoder tokens picks each
    /// image's reference points.
    Selected,
    /// Query selection, and each query's content also carries its selected token's encoder
    /// feature (Deformable DETR's two-stage; the CPU recipe's).
    SelectedWithContent,
}

impl From<QuerySourceArg> for QuerySource {
    fn from(arg: QuerySourceArg) -> Self {
        match arg {
            QuerySourceArg::Learned => Self::Learned,
            QuerySourceArg::Selected => Self::Selected,
            QuerySourceArg::SelectedWithContent => Self::SelectedWithContent,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum IdClasses {
    /// Every training identity.
    All,
    /// The identities of the box's own sequence.
    Sequence,
}

#[derive(clap::Args)]
pub struct Args {
    /// Run folder (created; with --resume, the run to continue).
    #[arg(long)]
    pub out: PathBuf,
    /// Continue the run in --out from its last checkpoint (data and settings from run.json).
    #[arg(long)]
    pub resume: bool,
    /// Model preset: paper-3d, paper-2d, tiny-3d, tiny-2d.
    #[arg(long, default_value = "tiny-3d")]
    pub preset: String,
    /// Main (synthetic) dataset folder.
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Small (real) dataset mixed in.
    #[arg(long)]
    pub real: Option<PathBuf>,
    /// Copies of each real view per epoch.
    #[arg(long, default_value_t = 1)]
    pub real_repeat: usize,
    /// Passes over the training data (real-only training, the paper's Table 5 ablation:
    /// give --real without --data).
    #[arg(long, default_value_t = 40)]
    pub epochs: usize,
    #[arg(long, default_value_t = 4)]
    pub batch_size: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Learning rate (backbones get a tenth).
    #[arg(long, default_value_t = 1e-4)]
    pub lr: f64,
    /// Backbone learning rate as a fraction of --lr (reference 0.1, for ImageNet-initialised
    /// backbones; use 1 when training the backbones from scratch).
    #[arg(long, default_value_t = 0.1)]
    pub backbone_lr_factor: f64,
    /// Validate on the training views themselves (the overfitting check) instead of the
    /// `val` split.
    #[arg(long)]
    pub validate_on_train: bool,
    /// Iterations at which the learning rate halves (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "30000,50000,70000,90000")]
    pub lr_steps: Vec<usize>,
    /// Multi-scale sizes: the reference list (for 960 x 540) times this factor.
    #[arg(long, default_value_t = 1.0)]
    pub size_scale: f64,
    /// Explicit multi-scale sizes `HxW,HxW,...` (overrides --size-scale).
    #[arg(long, value_delimiter = ',')]
    pub sizes: Vec<String>,
    /// Switch augmentation off (crop, jitter, pose noise); sizes still apply.
    #[arg(long)]
    pub no_augment: bool,
    #[arg(long, value_enum, default_value = "code")]
    pub pose_noise: PoseNoiseArg,
    /// Hue jitter: a shift drawn from ±H turns of the hue circle, in [0, 0.5]. Off (0) by
    /// default because ripeness is a hue; the paper jitters hue, and its presets' recipe
    /// passes 0.05 (docs/RECIPE.md).
    #[arg(long, default_value_t = 0.0)]
    pub hue: f64,
    /// Workspace limits for the XYZ normalisation of a dataset whose dataset.json records no
    /// world frame (written before datasets did; default synthetic). A dataset that records
    /// its frame is normalised by its own limits; --limits naming other limits than such a
    /// dataset's is refused.
    #[arg(long, value_enum)]
    pub limits: Option<LimitsArg>,
    /// Encoder and decoder layers (overrides the preset; the paper's text says 3).
    #[arg(long)]
    pub layers: Option<usize>,
    /// Object queries N (overrides the preset; at least the most tomatoes in a view, so that
    /// the matching can give each its own query; checked against the training and
    /// validation views).
    #[arg(long)]
    pub queries: Option<usize>,
    /// Backbone depth 18, 34 or 50 (overrides the preset; paper Table 4 ablation).
    #[arg(long)]
    pub backbone: Option<usize>,
    /// Backbone output stride: 32 (torchvision) or 16 (DETR's DC5, last stage dilated).
    #[arg(long)]
    pub output_stride: Option<usize>,
    /// Where the decoder's queries come from (default: the preset's, learned everywhere).
    #[arg(long, value_enum)]
    pub query_source: Option<QuerySourceArg>,
    /// Initial box width and height as a fraction of the image (the box head's size bias
    /// starts at logit(P); default: the standard initialisation, boxes near half the image).
    #[arg(long)]
    pub box_size_init: Option<f64>,
    /// Weight of the dense objectness focal loss in L_det (with selected queries).
    #[arg(long)]
    pub objectness_weight: Option<f64>,
    /// Classes of the ID loss's softmax: every training identity (the reference's) or only
    /// those of the box's own sequence (plant), the ones the tracker has to tell apart.
    #[arg(long, value_enum, default_value_t = IdClasses::All)]
    pub id_classes: IdClasses,
    /// Backbone base width (channels of the stem and the first stage; torchvision: 64).
    #[arg(long)]
    pub backbone_width: Option<usize>,
    /// DETR's auxiliary decoder losses (off in the paper presets).
    #[arg(long)]
    pub aux_loss: bool,
    /// Weight of the background class in the cross-entropy (reference 1).
    #[arg(long)]
    pub background_weight: Option<f64>,
    /// Weight of the class cross-entropy in the loss and in the matcher's cost (reference 1).
    #[arg(long)]
    pub ce_weight: Option<f64>,
    /// Transformer dropout (overrides the preset's 0.1).
    #[arg(long)]
    pub dropout: Option<f64>,
    /// torchvision ResNet weights (.pth or .safetensors) for the backbone(s).
    #[arg(long)]
    pub backbone_weights: Option<PathBuf>,
    /// Save the resumable checkpoint every N iterations too (0: epoch ends only).
    #[arg(long, default_value_t = 200)]
    pub checkpoint_every: usize,
    /// Validate on at most this many val views (evenly spaced).
    #[arg(long)]
    pub val_views: Option<usize>,
    /// Stop (with a checkpoint) after this many minutes of this invocation.
    #[arg(long)]
    pub max_minutes: Option<f64>,
    /// Stop (with a checkpoint) once this many iterations are done.
    #[arg(long)]
    pub stop_after: Option<usize>,
    /// flex (CPU, default), ndarray (CPU) or wgpu (GPU, needs --features gpu).
    #[arg(long, default_value = "flex")]
    pub backend: String,
    /// On flex: train through the hand-written training kernels (true, the default) or
    /// Burn's own ops and backward passes (false, the reference path; about 2x slower). The
    /// two differ by float rounding and in their dropout masks (crates/model/README.md).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub flex_kernels: bool,
}

fn parse_sizes(sizes: &[String]) -> anyhow::Result<Vec<[usize; 2]>> {
    sizes
        .iter()
        .map(|s| {
            let (h, w) = s
                .split_once('x')
                .with_context(|| format!("--sizes entry `{s}`: expected HxW, e.g. 270x480"))?;
            Ok([
                h.trim()
                    .parse()
                    .with_context(|| format!("--sizes entry `{s}`: height"))?,
                w.trim()
                    .parse()
                    .with_context(|| format!("--sizes entry `{s}`: width"))?,
            ])
        })
        .collect()
}

/// The loaded data of a run.
struct RunData {
    set: TrainingSet,
    val: Vec<TrainingView>,
    identities: Identities,
    sources: Vec<SourceSpec>,
}

fn evenly(indices: Vec<usize>, max: Option<usize>) -> Vec<usize> {
    match max {
        Some(m) if m < indices.len() => (0..m).map(|k| indices[k * indices.len() / m]).collect(),
        _ => indices,
    }
}

/// How the XYZ images of the datasets are normalised.
struct Limits {
    /// For a dataset that records no world frame.
    fallback: InputNormalisation,
    /// `--limits` was typed (a dataset recording other limits is then refused).
    explicit: bool,
    /// The sources of the run being resumed (each dataset must still record what it did).
    recorded: Option<Vec<SourceSpec>>,
}

/// The normalisation of dataset `k` (see [`Limits`]).
fn dataset_normalisation(
    ds: &Dataset,
    k: usize,
    limits: &Limits,
) -> anyhow::Result<InputNormalisation> {
    let (normalisation, own) = InputNormalisation::of_dataset(ds, limits.fallback);
    let path = ds.dir().display();
    if !own {
        println!(
            "warning: {path}: dataset.json records no world frame (written before datasets did); \
             its clouds are normalised by --limits ({:?})",
            limits.fallback.limits
        );
    } else if limits.explicit && normalisation != limits.fallback {
        bail!(
            "--limits: {path} records its own world frame ({:?}) with other limits than \
             --limits; drop --limits (it is for datasets that record no frame)",
            ds.world_frame().map(|w| w.frame)
        );
    }
    if let Some(recorded) = limits
        .recorded
        .as_ref()
        .and_then(|r| r.get(k))
        .map(|s| s.normalisation.unwrap_or(limits.fallback))
        && recorded != normalisation
    {
        bail!(
            "{path}: the run was trained with the limits {:?} for this dataset, it now records \
             {:?}; resume on the data the run started with",
            recorded.limits,
            normalisation.limits
        );
    }
    Ok(normalisation)
}

fn load_data(
    datasets: &[(PathBuf, usize)],
    need_xyz: bool,
    limits: &Limits,
    augment: AugmentConfig,
    val_views: Option<usize>,
    validate_on_train: bool,
    id_within_sequence: bool,
) -> anyhow::Result<RunData> {
    let mut identities = Identities::default();
    let mut sources = Vec::new();
    let mut specs = Vec::new();
    let mut val_indices = Vec::new();
    let mut opened = Vec::new();
    for (k, (path, repeat)) in datasets.iter().enumerate() {
        let ds =
            Dataset::open(path).with_context(|| format!("opening dataset {}", path.display()))?;
        let normalisation = dataset_normalisation(&ds, k, limits)?;
        let train: Vec<usize> = (0..ds.len())
            .filter(|&i| ds.split(i) == Split::Train)
            .collect();
        if train.is_empty() {
            bail!("{}: no views in the `train` split", path.display());
        }
        let name = format!("d{k}");
        let views = load_training_views(
            &ds,
            &train,
            &name,
            need_xyz,
            normalisation,
            IdentityMode::Allocate(&mut identities),
        )
        .with_context(|| format!("loading training views of {}", path.display()))?;
        specs.push(SourceSpec {
            path: path.clone(),
            repeat: *repeat,
            views: views.len(),
            normalisation: Some(normalisation),
        });
        sources.push(TrainingSource {
            name,
            views,
            repeat: *repeat,
        });
        let val_split = if validate_on_train {
            Split::Train
        } else {
            Split::Val
        };
        let val: Vec<usize> = (0..ds.len())
            .filter(|&i| ds.split(i) == val_split)
            .collect();
        val_indices.push(val);
        opened.push((ds, normalisation));
    }
    // Validation views: evenly spaced over all datasets' val splits.
    let all: Vec<(usize, usize)> = val_indices
        .iter()
        .enumerate()
        .flat_map(|(d, v)| v.iter().map(move |&i| (d, i)))
        .collect();
    let picked = evenly((0..all.len()).collect(), val_views);
    let mut val = Vec::new();
    for p in picked {
        let (d, i) = all[p];
        let (ds, normalisation) = &opened[d];
        val.extend(
            load_training_views(
                ds,
                &[i],
                "val",
                need_xyz,
                *normalisation,
                IdentityMode::Ignore,
            )
            .with_context(|| {
                format!("loading validation view {i} of {}", datasets[d].0.display())
            })?,
        );
    }
    Ok(RunData {
        set: TrainingSet {
            sources,
            augment,
            need_xyz,
            id_groups: id_within_sequence.then(|| identities.groups()),
        },
        val,
        identities,
        sources: specs,
    })
}

struct Progress {
    bar: ProgressBar,
    epochs: usize,
    epoch_start: Instant,
}

/// `RUN/loss.png`: loss parts per iteration (a running mean over 20 steps, raw steps are
/// too noisy to read) and validation mAP@0.5 per epoch.
fn loss_plot(path: &Path, state: &FitState) -> anyhow::Result<()> {
    const WINDOW: usize = 20;
    let mut parts: Vec<(&str, fn(&motdetr_model::LossParts) -> f64)> = vec![
        ("total", |l| l.total),
        ("ce", |l| l.ce),
        ("l1", |l| l.l1),
        ("giou", |l| l.giou),
        ("id", |l| l.id),
    ];
    // Only runs with query selection have the dense objectness loss.
    if state.steps.iter().any(|s| s.loss.objectness > 0.0) {
        parts.push(("objectness", |l| l.objectness));
    }
    // x in epochs (fractional within an epoch), the axis the mAP panel shares.
    let mut per_epoch = std::collections::BTreeMap::<usize, (usize, usize)>::new();
    for s in &state.steps {
        let e = per_epoch.entry(s.epoch).or_insert((s.iteration, 0));
        e.1 += 1;
    }
    // Every epoch has the same number of batches; an unfinished one is drawn at its place.
    let full = state.epochs.first().map(|e| e.iteration);
    let x_of = |s: &motdetr_model::fit::StepRecord| {
        let (first, done) = per_epoch[&s.epoch];
        let n = full.unwrap_or(done);
        s.epoch as f64 + (s.iteration - first + 1) as f64 / n.max(1) as f64
    };
    let series: Vec<(String, Vec<(f64, f64)>)> = parts
        .iter()
        .map(|(name, get)| {
            let v: Vec<f64> = state.steps.iter().map(|s| get(&s.loss)).collect();
            let pts = (0..v.len())
                .map(|i| {
                    let lo = i.saturating_sub(WINDOW - 1);
                    let m = v[lo..=i].iter().sum::<f64>() / (i - lo + 1) as f64;
                    (x_of(&state.steps[i]), m)
                })
                .collect();
            (name.to_string(), pts)
        })
        .collect();
    let map: Vec<(f64, f64)> = state
        .epochs
        .iter()
        .filter_map(|e| e.val_map50.map(|m| (e.epoch as f64 + 1.0, m)))
        .collect();
    Ok(motdetr_viz::training_png(path, &series, &map)?)
}

impl FitObserver for Progress {
    fn step(&mut self, state: &FitState, batches: usize) {
        if state.batch == 1 {
            self.bar.set_length(batches as u64);
            self.epoch_start = Instant::now();
        }
        self.bar.set_position(state.batch as u64);
        if let Some(s) = state.steps.last() {
            let l = s.loss;
            self.bar
                .set_prefix(format!("epoch {}/{}", state.epoch + 1, self.epochs));
            self.bar.set_message(format!(
                "loss {:.3} (ce {:.3} l1 {:.3} giou {:.3} id {:.3}) {:.2} s/it",
                l.total, l.ce, l.l1, l.giou, l.id, s.seconds
            ));
        }
    }

    fn validating(&mut self, epoch: usize) {
        self.bar
            .set_message(format!("validating epoch {}", epoch + 1));
    }

    fn saved(&mut self, run_dir: &Path, state: &FitState) {
        if let Some(e) = state
            .epochs
            .last()
            .filter(|e| e.epoch + 1 == state.epoch && state.batch == 0)
        {
            self.bar.println(format!(
                "epoch {:>3}: loss {:.4}  val mAP@0.5 {}  ({:.0} s)",
                e.epoch + 1,
                e.loss.total,
                e.val_map50
                    .map(|m| format!("{m:.4}"))
                    .unwrap_or_else(|| "-".into()),
                e.seconds
            ));
        }
        if let Err(err) = loss_plot(&run_dir.join("loss.png"), state) {
            self.bar
                .println(format!("warning: loss plot not written: {err:#}"));
        }
    }
}

/// Refuses non-finite or out-of-range numbers before anything is written: `--lr NaN` used
/// to fail only after the first step (as a NaN cost matrix), leaving a run that never saved.
fn check_settings(args: &Args) -> anyhow::Result<()> {
    let rule = |flag: &str, value: Option<f64>, ok: fn(f64) -> bool, what: &str| match value {
        Some(v) if !(v.is_finite() && ok(v)) => bail!("--{flag} {v} must be {what}"),
        _ => Ok(()),
    };
    rule("lr", Some(args.lr), |v| v > 0.0, "finite and > 0")?;
    rule(
        "backbone-lr-factor",
        Some(args.backbone_lr_factor),
        |v| v >= 0.0,
        "finite and >= 0",
    )?;
    rule(
        "hue",
        Some(args.hue),
        |v| (0.0..=0.5).contains(&v),
        "in [0, 0.5]",
    )?;
    rule(
        "size-scale",
        Some(args.size_scale),
        |v| v > 0.0,
        "finite and > 0",
    )?;
    rule(
        "box-size-init",
        args.box_size_init,
        |v| v > 0.0 && v < 1.0,
        "in (0, 1)",
    )?;
    rule(
        "objectness-weight",
        args.objectness_weight,
        |v| v >= 0.0,
        "finite and >= 0",
    )?;
    rule(
        "background-weight",
        args.background_weight,
        |v| v >= 0.0,
        "finite and >= 0",
    )?;
    rule("ce-weight", args.ce_weight, |v| v >= 0.0, "finite and >= 0")?;
    rule(
        "dropout",
        args.dropout,
        |v| (0.0..1.0).contains(&v),
        "in [0, 1)",
    )?;
    rule(
        "max-minutes",
        args.max_minutes,
        |v| v > 0.0,
        "finite and > 0",
    )?;
    Ok(())
}

/// Files a run writes before its first checkpoint (`run.json`) or while saving one (the
/// `.tmp` folders): a folder holding only these is a run that never saved, started again
/// in place.
const NEVER_SAVED: [&str; 3] = [motdetr_model::fit::RUN_FILE, "last.tmp", "best.tmp"];

/// Whether `out` holds a run that was stopped (killed, or failed) before its first
/// checkpoint: nothing but [`NEVER_SAVED`] files.
fn never_saved(out: &Path) -> bool {
    out.join(motdetr_model::fit::RUN_FILE).is_file()
        && std::fs::read_dir(out).is_ok_and(|entries| {
            entries
                .filter_map(Result::ok)
                .all(|e| NEVER_SAVED.iter().any(|n| e.file_name() == *n))
        })
}

/// `--out` of a new run: missing or an empty folder. A run folder (run.json) is for
/// `--resume`; anything else is a user's folder the run's files would overwrite. A run
/// that never saved a checkpoint has nothing to resume: its files are removed (they are
/// the run's own) and it starts again in place.
fn check_new_run_dir(out: &Path) -> anyhow::Result<()> {
    if never_saved(out) {
        for name in NEVER_SAVED {
            let path = out.join(name);
            let removed = if path.is_dir() {
                std::fs::remove_dir_all(&path)
            } else if path.exists() {
                std::fs::remove_file(&path)
            } else {
                Ok(())
            };
            removed.with_context(|| format!("removing {}", path.display()))?;
        }
        println!(
            "{}: the earlier run there stopped before its first checkpoint; starting it again \
             in place",
            out.display()
        );
        return Ok(());
    }
    if out.join(motdetr_model::fit::RUN_FILE).exists() {
        bail!(
            "--out {} already holds a training run: resume it (--resume) or choose another --out",
            out.display()
        );
    }
    if out.exists() {
        let empty = out.is_dir()
            && std::fs::read_dir(out)
                .with_context(|| format!("--out {}", out.display()))?
                .next()
                .is_none();
        if !empty {
            bail!(
                "--out {} is not empty and holds no training run (no run.json): a run starts \
                 in a new or empty folder; choose another --out",
                out.display()
            );
        }
    }
    Ok(())
}

/// Flags of one invocation rather than of the run: the only ones `--resume` takes.
const PER_INVOCATION: [&str; 6] = [
    "out",
    "resume",
    "stop_after",
    "max_minutes",
    "backend",
    "flex_kernels",
];

/// The run settings typed on this `xtask train` command line (as the user typed them,
/// `--lr`), other than [`PER_INVOCATION`]'s. Empty when this process is not `xtask train`
/// (`overfit-check` calls [`run`] itself).
fn run_flags_typed() -> Vec<String> {
    use clap::Args as _;
    use clap::parser::ValueSource;
    let argv: Vec<std::ffi::OsString> = std::env::args_os().collect();
    if argv.get(1).is_none_or(|a| a != "train") {
        return Vec::new();
    }
    let command = Args::augment_args(clap::Command::new("train"));
    // Arguments only: the matches also hold the derive's group id (`Args`).
    let flags: Vec<String> = command
        .get_arguments()
        .map(|a| a.get_id().to_string())
        .collect();
    let Ok(m) = command.try_get_matches_from(&argv[1..]) else {
        return Vec::new();
    };
    flags
        .iter()
        .map(String::as_str)
        .filter(|id| m.value_source(id) == Some(ValueSource::CommandLine))
        .filter(|id| !PER_INVOCATION.contains(id))
        .map(|id| format!("--{}", id.replace('_', "-")))
        .collect()
}

pub fn run(args: Args) -> anyhow::Result<()> {
    check_settings(&args)?;
    if args.resume {
        let typed = run_flags_typed();
        if !typed.is_empty() {
            bail!(
                "--resume continues the run in {} with the settings of its run.json, so {} \
                 would be ignored: drop them, or start a new run in another --out",
                args.out.display(),
                typed.join(", ")
            );
        }
    }
    motdetr_model::set_training_kernels(args.flex_kernels);
    let backend = Backend::parse(&args.backend)?;
    let device = backend.training_device()?;
    let stop = StopAt {
        iteration: args.stop_after,
        wall_seconds: args.max_minutes.map(|m| m * 60.0),
    };
    let started = Instant::now();
    let (mut fit, data) = if args.resume {
        let spec = Fit::read_spec(&args.out)
            .with_context(|| format!("resuming {}", args.out.display()))?;
        let datasets: Vec<(PathBuf, usize)> = spec
            .sources
            .iter()
            .map(|s| (s.path.clone(), s.repeat))
            .collect();
        let limits = Limits {
            fallback: spec.normalisation,
            explicit: false,
            recorded: Some(spec.sources.clone()),
        };
        let data = load_data(
            &datasets,
            spec.model.input == InputKind::RgbXyz,
            &limits,
            spec.augment.clone(),
            Some(spec.validation_views),
            spec.validate_on_train,
            spec.train.loss.id_within_sequence,
        )?;
        let fit = Fit::resume(&args.out, device.clone())?;
        println!(
            "resuming {} at epoch {} batch {} (iteration {})",
            args.out.display(),
            fit.state().epoch + 1,
            fit.state().batch,
            fit.trainer().iteration()
        );
        (fit, data)
    } else {
        // Before the data is read: a run starts only in a new or empty folder, so that it
        // never overwrites (log.csv, best/, ...) files it did not write.
        check_new_run_dir(&args.out)?;
        let mut model = MotDetrConfig::preset(&args.preset)?;
        if let Some(l) = args.layers {
            model.layers = l;
        }
        if let Some(q) = args.queries {
            model.num_queries = q;
        }
        if let Some(d) = args.dropout {
            model.dropout = d;
        }
        if let Some(depth) = args.backbone {
            model.backbone = motdetr_model::backbone::ResNetConfig::from_depth(depth)
                .with_context(|| format!("--backbone {depth}: known depths are 18, 34, 50"))?
                .with_output_stride(model.backbone.output_stride);
        }
        if let Some(s) = args.output_stride {
            model.backbone.output_stride = s;
        }
        if let Some(q) = args.query_source {
            model.queries = q.into();
        }
        if let Some(p) = args.box_size_init {
            model.box_size_init = Some(p);
        }
        if let Some(w) = args.backbone_width {
            model.backbone.width = w;
        }
        model.aux_loss = args.aux_loss;
        let sizes = if args.sizes.is_empty() {
            AugmentConfig::scaled_sizes(args.size_scale)
        } else {
            parse_sizes(&args.sizes)?
        };
        let mut augment = AugmentConfig::new().with_sizes(sizes.clone());
        if args.no_augment {
            augment = AugmentConfig::none(sizes[0]).with_sizes(sizes);
        } else {
            augment.pose_noise = match args.pose_noise {
                PoseNoiseArg::Code => PoseNoise::CODE_TRAINING,
                PoseNoiseArg::Paper => PoseNoise::PAPER_TRAINING,
                PoseNoiseArg::None => PoseNoise::None,
            };
            augment.hue = args.hue;
        }
        augment.validate()?;
        let normalisation = InputNormalisation {
            limits: match args.limits.unwrap_or(LimitsArg::Synthetic) {
                LimitsArg::Synthetic => WorkspaceLimits::SYNTHETIC_PLANT,
                LimitsArg::Real => WorkspaceLimits::REAL_ROBOT,
            },
        };
        let limits = Limits {
            fallback: normalisation,
            explicit: args.limits.is_some(),
            recorded: None,
        };
        let mut datasets = Vec::new();
        if let Some(d) = &args.data {
            datasets.push((d.clone(), 1));
        }
        if let Some(r) = &args.real {
            if args.real_repeat == 0 {
                bail!("--real-repeat must be at least 1");
            }
            datasets.push((r.clone(), args.real_repeat));
        }
        if datasets.is_empty() {
            bail!("give --data DIR and/or --real DIR (or --resume)");
        }
        let data = load_data(
            &datasets,
            model.input == InputKind::RgbXyz,
            &limits,
            augment.clone(),
            args.val_views,
            args.validate_on_train,
            args.id_classes == IdClasses::Sequence,
        )?;
        model.num_ids = data.identities.len().max(1);
        // DETR gives each object its own query: a view with more objects than queries cannot
        // be learnt whole (as many is fine: every query then has one). --queries states the
        // rule, so it is enforced; a preset's count is only warned about (the presets' own
        // recipes set it).
        let most = data
            .set
            .sources
            .iter()
            .flat_map(|s| s.views.iter())
            .chain(data.val.iter())
            .max_by_key(|v| v.boxes.len());
        if let Some(view) = most.filter(|v| v.boxes.len() > model.num_queries) {
            let problem = format!(
                "view {} has {} tomatoes, more than the model's {} queries",
                view.name,
                view.boxes.len(),
                model.num_queries
            );
            if let Some(q) = args.queries {
                bail!("--queries {q} must be at least the most tomatoes in one view: {problem}");
            }
            println!(
                "warning: {problem}; pass --queries {} or more",
                view.boxes.len()
            );
        }
        let mut loss = LossConfig::new();
        if let Some(w) = args.background_weight {
            loss.background_weight = w;
        }
        if let Some(w) = args.objectness_weight {
            loss.objectness_weight = w;
        }
        loss.id_within_sequence = args.id_classes == IdClasses::Sequence;
        if let Some(w) = args.ce_weight {
            loss.ce_weight = w;
            loss.matcher.cost_class = w;
        }
        let train = TrainConfig::new()
            .with_lr(args.lr)
            .with_backbone_lr_factor(args.backbone_lr_factor)
            .with_lr_steps(args.lr_steps.clone())
            .with_loss(loss);
        let fit_cfg = FitConfig::new()
            .with_epochs(args.epochs)
            .with_batch_size(args.batch_size)
            .with_seed(args.seed)
            .with_checkpoint_every(args.checkpoint_every);
        if args.batch_size == 0 || args.epochs == 0 {
            bail!("--batch-size and --epochs must be at least 1");
        }
        // The initial weights come from the seed too.
        device.seed(args.seed);
        let mut trainer = Trainer::new(model.clone(), train.clone(), device.clone())?;
        if let Some(w) = &args.backbone_weights {
            for (k, net) in trainer.model_mut().backbones_mut().enumerate() {
                let report = motdetr_model::import::load_torchvision_resnet(net, w)
                    .with_context(|| format!("loading backbone {k} from {}", w.display()))?;
                println!(
                    "backbone {k}: {} tensors from {}",
                    report.applied,
                    w.display()
                );
            }
        }
        let spec = RunSpec {
            preset: args.preset.clone(),
            model,
            train,
            fit: fit_cfg,
            augment,
            normalisation,
            sources: data.sources.clone(),
            validation_views: data.val.len(),
            validate_on_train: args.validate_on_train,
            identities: data.identities.len(),
        };
        (Fit::start(&args.out, spec, trainer)?, data)
    };
    let spec = fit.spec().clone();
    println!(
        "training {} ({}) on {} view copies per epoch ({} identities{}), {} validation views, \
         batch {}, {} epochs, sizes {:?}",
        spec.preset,
        spec.model.input.name(),
        data.set.epoch_len(),
        spec.identities,
        data.set
            .id_groups
            .as_ref()
            .map_or(String::new(), |g| format!(
                "; ID loss within each of {} sequences",
                g.members.len()
            )),
        data.val.len(),
        spec.fit.batch_size,
        spec.fit.epochs,
        spec.augment.sizes
    );
    let bar = ProgressBar::new(1);
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{elapsed_precise}] {bar:30} {pos}/{len} {msg}")
            .expect("valid template"),
    );
    let mut progress = Progress {
        bar,
        epochs: spec.fit.epochs,
        epoch_start: Instant::now(),
    };
    let result = fit.run(&data.set, &data.val, stop, &mut progress);
    progress.bar.finish_and_clear();
    result?;
    let state = fit.state();
    let best = state
        .best
        .map(|(e, m)| format!("epoch {} (val mAP@0.5 {m:.4})", e + 1))
        .unwrap_or_else(|| "none yet".into());
    println!(
        "{} {}: iteration {}, epoch {}/{}, best {best}; {:.1} min this call",
        if fit.finished() {
            "finished"
        } else {
            "stopped"
        },
        args.out.display(),
        fit.trainer().iteration(),
        state.epoch.min(spec.fit.epochs),
        spec.fit.epochs,
        started.elapsed().as_secs_f64() / 60.0
    );
    if !fit.finished() {
        println!(
            "continue with: cargo xtask train --out {} --resume",
            args.out.display()
        );
    }
    Ok(())
}
