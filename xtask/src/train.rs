//! `cargo xtask train`: trains MOT-DETR or FairMOT (`--preset fairmot-tiny`) on datasets in
//! the synthetic crate's format (which is the real data's format), with optional real-data
//! mixing.
//!
//! ```text
//! cargo xtask train --preset tiny-3d --data DIR [--real DIR --real-repeat K] --out RUN
//!                   [--epochs N] [--batch-size B] [--seed S] [--size-scale F] ...
//! cargo xtask train --out RUN --resume          # continues RUN where it stopped
//! ```
//!
//! Training views are the `train` split of each dataset, validation views the `val`
//! split; test plants are never read. The run folder is described in
//! `motdetr_model::fit`, its checks and data in `motdetr_model::run_folder`; this command
//! maps flags to their settings and adds a progress bar and `RUN/loss.png`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, anyhow, bail};
use indicatif::{ProgressBar, ProgressStyle};
use motdetr_geometry::{PoseNoise, WorkspaceLimits};
use motdetr_model::backbone::ResidualInit;
use motdetr_model::fit::{Fit, FitConfig, FitObserver, FitState, StopAt};
use motdetr_model::input::{AugmentConfig, InputNormalisation};
use motdetr_model::run_folder::{
    self, DataRequest, DatasetSource, Limits, NewRun, RunData, RunFolderError, RunNote,
};
use motdetr_model::train::TrainConfig;
use motdetr_model::{Backend, InputKind, LossConfig, MotDetrConfig, NetworkConfig, QuerySource};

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
    /// Model preset: paper-3d, paper-2d, tiny-3d, tiny-2d (MOT-DETR), fairmot-tiny, fairmot-34.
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
    #[arg(long, value_delimiter = ',', value_parser = AugmentConfig::parse_size)]
    pub sizes: Vec<[usize; 2]>,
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
    pub query_source: Option<QuerySource>,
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
    /// How the backbone's residual branches start: kaiming (torchvision's init, the
    /// presets') or zero (each branch's last convolution at zero, so that a deep backbone
    /// trained from scratch through frozen batch norms starts at a bounded scale; model
    /// README, "Backbone init").
    #[arg(long, value_enum)]
    pub residual_init: Option<ResidualInit>,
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
    /// Stop (with a checkpoint) after this many minutes of this invocation, data loading
    /// included (the first step that ends past them is the last).
    #[arg(long)]
    pub max_minutes: Option<f64>,
    /// Stop (with a checkpoint) once this many iterations are done.
    #[arg(long)]
    pub stop_after: Option<usize>,
    /// flex (CPU, default), ndarray (CPU) or wgpu (GPU, needs --features gpu).
    #[arg(long, default_value = "flex")]
    pub backend: String,
    /// Data-parallel training over a device list instead of --backend's one device:
    /// `flex:N` / `ndarray:N` (N shards one after the other on the one CPU device: gradient
    /// accumulation), `wgpu:I,J,...` (discrete GPUs I, J, ...; needs --features gpu). Each
    /// batch is cut into one shard per device (at least one image each); a hardware choice,
    /// not recorded in run.json (crates/model/README.md, "Multi-device training").
    #[arg(long, conflicts_with = "backend")]
    pub devices: Option<String>,
    /// On flex: train through the hand-written training kernels (true, the default) or
    /// Burn's own ops and backward passes (false, the reference path; about 2x slower). The
    /// two differ by float rounding and in their dropout masks (crates/model/README.md).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub flex_kernels: bool,
}

struct Progress {
    bar: ProgressBar,
    epochs: usize,
    epoch_start: Instant,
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
                "{} {:.2} s/it",
                l.summary(state.network),
                s.seconds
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
        // `RUN/loss.png`: losses per iteration (running mean over 20 steps) and validation
        // mAP@0.5 per epoch.
        let (losses, map) = state.summary_series(20);
        if let Err(err) = motdetr_viz::training_png(&run_dir.join("loss.png"), &losses, &map) {
            self.bar
                .println(format!("warning: loss plot not written: {err:#}"));
        }
    }
}

/// Flags of one invocation rather than of the run: the only ones `--resume` takes.
const PER_INVOCATION: [&str; 7] = [
    "out",
    "resume",
    "stop_after",
    "max_minutes",
    "backend",
    "devices",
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

/// The flag of a setting field of `motdetr_model::run_folder` (`train.lr` -> `--lr`).
fn flag(field: &'static str) -> String {
    match field {
        "repeat" => "--real-repeat".into(),
        "model.num_queries" => "--queries".into(),
        "stop.wall_seconds" => "--max-minutes (in seconds)".into(),
        "stop.iteration" => "--stop-after".into(),
        f => crate::field_flag(f),
    }
}

/// A run-folder error in the command line's words (`--out`, `--resume`, `--limits`).
fn cli_error(e: RunFolderError, out: &Path) -> anyhow::Error {
    let out = out.display();
    match e {
        RunFolderError::HoldsRun { .. } => anyhow!(
            "--out {out} already holds a training run: resume it (--resume) or choose another --out"
        ),
        RunFolderError::NotEmpty { .. } => anyhow!(
            "--out {out} is not empty and holds no training run (no run.json): a run starts in a \
             new or empty folder; choose another --out"
        ),
        RunFolderError::SettingsOnResume { settings, .. } => anyhow!(
            "--resume continues the run in {out} with the settings of its run.json, so {} would \
             be ignored: drop them, or start a new run in another --out",
            settings.join(", ")
        ),
        RunFolderError::OwnFrame { dir, frame } => anyhow!(
            "--limits: {} records its own world frame ({frame:?}) with other limits than \
             --limits; drop --limits (it is for datasets that record no frame)",
            dir.display()
        ),
        RunFolderError::NoData => anyhow!("give --data DIR and/or --real DIR (or --resume)"),
        e => anyhow!(e.render(&flag)),
    }
}

/// Blocks from which a backbone trained from scratch needs [`deep_backbone_warning`]'s
/// settings: ResNet34's 16 (ResNet18's 8 learnt at the recipe's).
const DEEP_BACKBONE_BLOCKS: usize = 16;

/// A warning for a MOT-DETR backbone of ResNet34's depth or more trained from scratch
/// without both settings that a tiny-3d with ResNet34's blocks needed to learn: the zero
/// residual init and a backbone learning rate of at most a tenth of --lr (docs/RESULTS.md,
/// "Backbone depth"). A warning, not a refusal: with other data, widths or schedules it may
/// learn.
fn deep_backbone_warning(model: &NetworkConfig, args: &Args) -> Option<String> {
    let NetworkConfig::MotDetr(m) = model else {
        return None;
    };
    let blocks: usize = m.backbone.layers.iter().sum();
    let kaiming = m.backbone.residual_init == ResidualInit::Kaiming;
    let fast = args.backbone_lr_factor > 0.1 + 1e-9;
    if args.backbone_weights.is_some() || blocks < DEEP_BACKBONE_BLOCKS || !(kaiming || fast) {
        return None;
    }
    Some(format!(
        "a {blocks}-block backbone trained from scratch with --residual-init {} and \
         --backbone-lr-factor {}: a ResNet-34-like tiny-3d learnt only with --residual-init \
         zero and --backbone-lr-factor 0.1 together (docs/RESULTS.md, \"Backbone depth\")",
        if kaiming { "kaiming" } else { "zero" },
        args.backbone_lr_factor
    ))
}

/// Prints what the library noted while loading the data.
fn print_notes(notes: &[RunNote]) {
    for note in notes {
        println!("warning: {}", note.render(&flag));
    }
}

/// Flags of MOT-DETR's settings, refused for a FairMOT preset (it has none of them).
const MOTDETR_ONLY: [&str; 14] = [
    "--layers",
    "--queries",
    "--backbone",
    "--output-stride",
    "--query-source",
    "--box-size-init",
    "--objectness-weight",
    "--id-classes",
    "--backbone-width",
    "--residual-init",
    "--aux-loss",
    "--background-weight",
    "--ce-weight",
    "--dropout",
];

/// The model config of a new run: the preset with the flags' overrides.
fn model_config(args: &Args) -> anyhow::Result<NetworkConfig> {
    if let NetworkConfig::FairMot(fairmot) = NetworkConfig::preset(&args.preset)? {
        let typed = run_flags_typed();
        let refused: Vec<&str> = MOTDETR_ONLY
            .into_iter()
            .filter(|f| typed.iter().any(|t| t == f))
            .collect();
        if !refused.is_empty() {
            bail!(
                "--preset {}: {} set MOT-DETR's network or loss, which FairMOT does not have: drop them",
                args.preset,
                refused.join(", ")
            );
        }
        return Ok(fairmot.into());
    }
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
        model.queries = q;
    }
    if let Some(p) = args.box_size_init {
        model.box_size_init = Some(p);
    }
    if let Some(w) = args.backbone_width {
        model.backbone.width = w;
    }
    if let Some(init) = args.residual_init {
        model.backbone.residual_init = init;
    }
    model.aux_loss = args.aux_loss;
    Ok(model.into())
}

/// The augmentation of a new run.
fn augment_config(args: &Args) -> anyhow::Result<AugmentConfig> {
    let sizes = if args.sizes.is_empty() {
        AugmentConfig::scaled_sizes(args.size_scale)
    } else {
        args.sizes.clone()
    };
    if args.no_augment {
        return Ok(AugmentConfig::none(sizes[0]).with_sizes(sizes));
    }
    let mut augment = AugmentConfig::new().with_sizes(sizes);
    augment.pose_noise = match args.pose_noise {
        PoseNoiseArg::Code => PoseNoise::CODE_TRAINING,
        PoseNoiseArg::Paper => PoseNoise::PAPER_TRAINING,
        PoseNoiseArg::None => PoseNoise::None,
    };
    augment.hue = args.hue;
    Ok(augment)
}

/// A new run in `--out` (`run_folder::NewRun`: nothing is written before the settings pass).
fn start(
    args: &Args,
    stop: &StopAt,
    device: &motdetr_model::burn::prelude::Device,
) -> anyhow::Result<(Fit, RunData)> {
    let model = model_config(args)?;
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
    let fallback = InputNormalisation {
        limits: match args.limits.unwrap_or(LimitsArg::Synthetic) {
            LimitsArg::Synthetic => WorkspaceLimits::SYNTHETIC_PLANT,
            LimitsArg::Real => WorkspaceLimits::REAL_ROBOT,
        },
    };
    let sources = [(&args.data, 1), (&args.real, args.real_repeat)];
    let datasets = sources
        .into_iter()
        .filter_map(|(d, repeat)| Some((d.clone()?, repeat)))
        .map(|(path, repeat)| DatasetSource { path, repeat })
        .collect();
    let run = NewRun {
        preset: args.preset.clone(),
        data: DataRequest {
            datasets,
            need_xyz: model.input() == InputKind::RgbXyz,
            limits: Limits {
                fallback,
                explicit: args.limits.is_some(),
                recorded: None,
            },
            augment: augment_config(args)?,
            val_views: args.val_views,
            validate_on_train: args.validate_on_train,
            id_within_sequence: args.id_classes == IdClasses::Sequence,
        },
        model,
        train: TrainConfig::new()
            .with_lr(args.lr)
            .with_backbone_lr_factor(args.backbone_lr_factor)
            .with_lr_steps(args.lr_steps.clone())
            .with_loss(loss),
        fit: FitConfig::new()
            .with_epochs(args.epochs)
            .with_batch_size(args.batch_size)
            .with_seed(args.seed)
            .with_checkpoint_every(args.checkpoint_every),
        hue: args.hue,
        queries_explicit: args.queries.is_some(),
        backbone_weights: args.backbone_weights.clone(),
    };
    if let Some(warning) = deep_backbone_warning(&run.model, args) {
        println!("warning: {warning}");
    }
    let started = run
        .start(&args.out, stop, device)
        .map_err(|e| cli_error(e, &args.out))?;
    if started.restarted {
        println!(
            "{}: the earlier run there stopped before its first checkpoint; starting it again \
             in place",
            args.out.display()
        );
    }
    print_notes(&started.data.notes);
    for (k, n) in started.imported.iter().enumerate() {
        let w = args.backbone_weights.as_deref().unwrap_or(Path::new(""));
        println!("backbone {k}: {n} tensors from {}", w.display());
    }
    Ok((started.fit, started.data))
}

pub fn run(args: Args) -> anyhow::Result<()> {
    // Flags in other units than the library's settings, refused before anything is written.
    if let Some(m) = args.max_minutes.filter(|m| !(m.is_finite() && *m > 0.0)) {
        bail!("--max-minutes {m} must be finite and > 0");
    }
    if !(args.size_scale.is_finite() && args.size_scale > 0.0) {
        bail!("--size-scale {} must be finite and > 0", args.size_scale);
    }
    if args.resume {
        run_folder::check_resume(&args.out, &run_flags_typed())
            .map_err(|e| cli_error(e, &args.out))?;
    }
    motdetr_model::set_training_kernels(args.flex_kernels);
    let devices = match &args.devices {
        Some(list) => {
            motdetr_model::parse_devices(list).with_context(|| format!("--devices {list}"))?
        }
        None => vec![Backend::parse(&args.backend)?.training_device()?],
    };
    // A new run's folder is written by `start`: the device count is checked before it.
    if !args.resume && devices.len() > args.batch_size {
        bail!(
            "--devices {}: {} devices for --batch-size {}: each device needs at least one image",
            args.devices.as_deref().unwrap_or_default(),
            devices.len(),
            args.batch_size
        );
    }
    let device = devices[0].clone();
    let stop = StopAt {
        iteration: args.stop_after,
        wall_seconds: args.max_minutes.map(|m| m * 60.0),
    };
    let started = Instant::now();
    let (mut fit, data) = if args.resume {
        let (_, data) = run_folder::load_resumed(&args.out).map_err(|e| cli_error(e, &args.out))?;
        print_notes(&data.notes);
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
        start(&args, &stop, &device)?
    };
    if devices.len() > 1 {
        let batch_size = fit.spec().fit.batch_size;
        fit = fit.with_devices(devices.clone()).map_err(|e| match e {
            motdetr_model::ModelError::Config { message, .. } => anyhow!(
                "--devices {}: {message} (--batch-size {batch_size})",
                args.devices.as_deref().unwrap_or_default()
            ),
            other => other.into(),
        })?;
        println!("data-parallel over {} devices", devices.len());
    }
    let spec = fit.spec().clone();
    println!(
        "training {} ({}) on {} view copies per epoch ({} identities{}), {} validation views, \
         batch {}, {} epochs, sizes {:?}",
        spec.preset,
        spec.model.input().name(),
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
    // --max-minutes counts the whole invocation, the data loading before the first step too.
    let stop = StopAt {
        wall_seconds: stop
            .wall_seconds
            .map(|s| (s - started.elapsed().as_secs_f64()).max(0.0)),
        ..stop
    };
    let result = fit.run(&data.set, &data.val, stop, &mut progress);
    progress.bar.finish_and_clear();
    result?;
    let state = fit.state();
    let best = state
        .best
        .map(|(e, m)| match m {
            Some(m) => format!("epoch {} (val mAP@0.5 {m:.4})", e + 1),
            None => format!("epoch {} (the latest: no validation views)", e + 1),
        })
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
