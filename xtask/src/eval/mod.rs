//! `cargo xtask eval`: the paper's tracking experiments (Table 3) and pose-noise study
//! (Table 6) from per-view detections files.
//!
//! ```text
//! cargo xtask eval --detections det3d.json[,det2d.json] --data TEST_DATASET --experiment all \
//!     --reps 5 --len 100 --seed 0 --out OUT [--pose-noise 0.001,0.01,0.05]
//! ```
//! For each experiment and repetition the sequences are drawn by `motdetr_data::sequences`
//! (same seed, same sequences as `cargo xtask sequences`), every frame's detections are
//! looked up by view name in each file ([`view_detections`]), and every method
//! ([`methods`]) tracks every sequence. Outputs (all deterministic given `--seed`):
//! ```text
//! OUT/<experiment>-r<k>/gt/<seq>/gt/gt.txt, seqinfo.ini, seqmaps/, sequences.json   (data crate)
//! OUT/<experiment>-r<k>/trackers/<method-slug>/data/<seq>.txt                       (MOTChallenge)
//! OUT/<experiment>-r<k>/metrics.json      combined + per-sequence metrics, map scores, per method
//! OUT/table.md, OUT/table.csv             Table 3 with letter groups
//! OUT/hota_alpha.json                     HOTA per alpha per method per experiment
//! OUT/pose-noise-<t>/<experiment>-r<k>/   the same per noise level (with --pose-noise)
//! OUT/pose_noise.md, OUT/pose_noise.csv   Table 6: deltas against no noise, `*` significant
//! OUT/eval.json                           the options and the rows
//! ```
//! The detections files come from the model (the `--model` path, `detect.rs`) or any other
//! detector; [`evaluate`] is the entry point both use. See docs/EVALUATION.md.

pub mod columns;
#[cfg(feature = "model")]
pub mod detect;
pub mod frames;
pub mod hota_alpha;
pub mod methods;
pub mod noise;
pub mod pose_noise_table;
pub mod repetition;
pub mod table;
pub mod view_detections;

use anyhow::{Context, bail};
use columns::ExperimentResults;
use indicatif::{ProgressBar, ProgressStyle};
pub use methods::{Method, TrackerSettings};
use motdetr_data::sequences::{SequenceOptions, build_sequences, pools, write_sequences};
use motdetr_data::{Dataset, Experiment};
use repetition::{RepContext, run_repetition};
use serde::Serialize;
use std::path::{Path, PathBuf};
use view_detections::ViewDetections;

/// Which experiments to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ExperimentChoice {
    RealSort,
    RealRandom,
    SyntheticRandom,
    /// Every experiment the dataset has test views for (the others are skipped with a
    /// warning: a real and a synthetic test set are usually separate folders).
    All,
}

#[derive(clap::Args)]
pub struct Args {
    /// Per-view detections files (JSON, see docs/EVALUATION.md), comma-separated. The first
    /// 3D file also feeds the baselines.
    #[arg(long, value_delimiter = ',')]
    pub detections: Vec<PathBuf>,
    /// Trained runs (`cargo xtask train --out RUN`) or checkpoint folders, comma-separated:
    /// each is run over the test views first (files in OUT/detections/), then evaluated
    /// like --detections (which may be given too; model files come first).
    #[cfg(feature = "model")]
    #[arg(long, value_delimiter = ',')]
    pub model: Vec<PathBuf>,
    /// Backend for --model: flex (CPU), ndarray, wgpu (needs --features gpu).
    #[cfg(feature = "model")]
    #[arg(long, default_value = "flex")]
    pub backend: String,
    /// --model: resize each view by this factor before the network (boxes come back in
    /// the view's pixels, positions from its full-resolution cloud). Above 1, small fruit
    /// cover more backbone tokens at the cost of scale^2 the compute (on this project's
    /// tiny-3d every other scale did worse than 1). The rows and files are labelled
    /// `<run>-x<scale>`. 1 (the default) is the native resolution.
    #[cfg(feature = "model")]
    #[arg(long, default_value_t = 1.0)]
    pub input_scale: f64,
    /// Test dataset folder (with `dataset.json`): views, ground truth, camera poses.
    #[arg(long)]
    pub data: PathBuf,
    #[arg(long, value_enum, default_value = "all")]
    pub experiment: ExperimentChoice,
    /// Repetitions (independent draws of the sequences); the paper uses 5. Letter groups
    /// need at least 2.
    #[arg(long, default_value_t = 5)]
    pub reps: usize,
    /// Views per sequence; the paper uses 100.
    #[arg(long, default_value_t = 100)]
    pub len: usize,
    /// Seed of the sequence draws and the pose noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output folder (created). An earlier eval output in it (eval.json or detections/) is
    /// updated, its detections reused; any other non-empty folder only with --overwrite.
    #[arg(long)]
    pub out: PathBuf,
    /// Write into a non-empty --out that is not an earlier eval output (its files of the
    /// same names are replaced).
    #[arg(long)]
    pub overwrite: bool,
    /// Camera-pose noise levels T_noise (rad and m), comma-separated, e.g. 0.001,0.01,0.05:
    /// adds the Table 6 study.
    #[arg(long, value_delimiter = ',')]
    pub pose_noise: Vec<f64>,
    /// Largest distance (m) at which a map object can match a true tomato centre.
    #[arg(long, default_value_t = 0.05)]
    pub match_radius: f64,
    /// Drop detections scoring below this before tracking, for every method alike. 0 (the
    /// default) keeps every query whose top class is not background, the paper's rule; a
    /// half-trained detector needs more (choose it on views that are not the test plants).
    #[arg(long, default_value_t = 0.0)]
    pub min_score: f64,
    /// Largest cosine distance at which MOT-DETR's and the Hybrid tracker's association
    /// admits a pair (the paper's 0.8 by default). Embeddings that separate identities
    /// less well than the paper's need a tighter gate, or new tomatoes take over the
    /// tracks of unseen ones (choose it on views that are not the test plants).
    #[arg(long, default_value_t = motdetr_track::COSINE_GATE)]
    pub cosine_gate: f64,
    /// The Hybrid tracker's cosine gate [default: --cosine-gate]. Its position gate also
    /// keeps tomatoes apart, so it may do best with a wider one than MOT-DETR.
    #[arg(long)]
    pub hybrid_cosine_gate: Option<f64>,
    /// Hybrid: weight w of the cosine term in (1 - w) * Mahalanobis^2 / scale + w * cosine
    /// distance (1 = appearance only, with the position gate still applied).
    #[arg(long, default_value_t = 0.5)]
    pub hybrid_weight: f64,
    /// Hybrid: the Mahalanobis term's scale: the frame's matrix maximum (the authors' code)
    /// or the gate (a fixed scale, whatever else the frame holds).
    #[arg(long, value_enum, default_value = "max")]
    pub hybrid_normalise: crate::track::Normalisation,
    #[command(flatten)]
    pub filter: crate::track::FilterArgs,
    /// Move each detection's 3D position this many box radii along the viewing ray, from
    /// the fruit's visible surface (the authors' mean of the box's central half) towards its
    /// centre (radius = half the box's larger side at the point's distance). 0: the
    /// authors' positions. Affects the Hybrid and 3D position rows and every map.
    #[arg(long, default_value_t = 0.0)]
    pub centre_shift: f64,
    /// The map columns count and score only the objects of each final map with at least
    /// this many detections: a false positive seen once makes no fruit. 1 (the default)
    /// keeps every object.
    #[arg(long, default_value_t = 1)]
    pub map_min_hits: u32,
    /// Where the 3D positions come from: the detections files as they are (`file`), or
    /// recomputed from the dataset's depth for every file (`cargo xtask locate`'s rules:
    /// `mean` is the authors', `median` resists leaves and background in the box, `sphere`
    /// writes fitted centres, so use it with --centre-shift 0).
    #[arg(long, value_enum, default_value = "file")]
    pub positions: Positions,
    /// The boxes: the detections files' as they are (`file`), or each 3D model's box
    /// tightened to the fruit the dataset's depth shows in it (`depth`, `cargo xtask locate
    /// --refine-boxes`) before anything else (a 2D model's boxes are kept: its row stands
    /// for a system without depth); the positions then come from the new boxes, so `depth`
    /// needs --positions mean|median|sphere.
    #[arg(long, value_enum, default_value = "file")]
    pub boxes: Boxes,
    #[command(flatten)]
    pub box_refine: crate::locate::BoxRefineArgs,
}

/// `--boxes` (`eval.json` records the settings instead: `box_refine`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Boxes {
    File,
    Depth,
}

/// `--positions`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Positions {
    File,
    Mean,
    Median,
    Sphere,
}

impl Positions {
    /// As on the command line.
    fn name(self) -> &'static str {
        match self {
            Self::File => "file",
            Self::Mean => "mean",
            Self::Median => "median",
            Self::Sphere => "sphere",
        }
    }

    /// The rule that recomputes positions, `None` for `file`.
    fn locator(self) -> Option<crate::locate::Locator> {
        use crate::locate::Locator;
        use motdetr_geometry::{PositionReducer, SphereFit};
        match self {
            Self::File => None,
            Self::Mean => Some(Locator::Surface(PositionReducer::Mean)),
            Self::Median => Some(Locator::Surface(PositionReducer::Median)),
            Self::Sphere => Some(Locator::Sphere(SphereFit::default())),
        }
    }
}

/// Everything [`evaluate`] needs besides the detections.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalOptions {
    pub data: PathBuf,
    pub experiment: ExperimentChoice,
    pub reps: usize,
    pub len: usize,
    pub seed: u64,
    /// Not in `eval.json` (the file lies in it), so two runs into different folders
    /// write identical files.
    #[serde(skip)]
    pub out: PathBuf,
    pub pose_noise: Vec<f64>,
    pub match_radius: f64,
    /// Detections scoring below this are dropped before tracking (`--min-score`).
    pub min_score: f64,
    /// Gates, hybrid weight and 3D filter of the trackers (`--cosine-gate`,
    /// `--hybrid-weight`, `--hybrid-normalise`, `--*-variance`), flattened into `eval.json`.
    #[serde(flatten)]
    pub tracker: TrackerSettings,
    /// `--centre-shift`: box radii from the surface towards the fruit's centre.
    pub centre_shift: f64,
    /// `--map-min-hits`: detections a map object needs to count in the map columns.
    pub map_min_hits: u32,
    /// `--positions`: the files' positions, or recomputed from the depth.
    pub positions: Positions,
    /// `--boxes depth`: the settings of the depth box refinement; `None` (`--boxes file`)
    /// keeps the files' boxes.
    pub box_refine: Option<motdetr_geometry::DepthBoxRefine>,
}

impl EvalOptions {
    /// The options of `args`; an error names the flag of a bad box-refinement setting.
    pub fn from_args(args: &Args) -> anyhow::Result<Self> {
        let box_refine = match args.boxes {
            Boxes::File => None,
            Boxes::Depth => Some(args.box_refine.settings()?),
        };
        Ok(Self {
            data: args.data.clone(),
            experiment: args.experiment,
            reps: args.reps,
            len: args.len,
            seed: args.seed,
            out: args.out.clone(),
            pose_noise: args.pose_noise.clone(),
            match_radius: args.match_radius,
            min_score: args.min_score,
            tracker: TrackerSettings {
                cosine_gate: args.cosine_gate,
                hybrid_cosine_gate: args.hybrid_cosine_gate.unwrap_or(args.cosine_gate),
                hybrid_weight: args.hybrid_weight,
                hybrid_normalisation: args.hybrid_normalise.to_track(),
                filter: args.filter.params(),
            },
            centre_shift: args.centre_shift,
            map_min_hits: args.map_min_hits,
            positions: args.positions,
            box_refine,
        })
    }
}

/// What [`evaluate`] measured and wrote.
#[derive(Debug, Clone)]
pub struct EvalReport {
    pub methods: Vec<Method>,
    /// One entry per experiment run, in `Experiment::ALL` order.
    pub clean: Vec<ExperimentResults>,
    /// `(T_noise, results per experiment)` per `--pose-noise` level.
    pub noisy: Vec<(f64, Vec<ExperimentResults>)>,
    /// The table files written (table.md, table.csv, hota_alpha.json, ...).
    pub files: Vec<PathBuf>,
}

/// `cargo xtask eval`: reads the detections files, then [`evaluate`].
/// Refuses to write tables, plots and detections into a user's folder: `--out` must be
/// missing, empty or an earlier eval output (its `eval.json` or `detections/`), unless
/// `--overwrite`.
fn check_out(out: &std::path::Path, overwrite: bool) -> anyhow::Result<()> {
    if out.exists() && !out.is_dir() {
        anyhow::bail!("--out {} exists and is not a folder", out.display());
    }
    let empty = std::fs::read_dir(out).map_or(true, |mut e| e.next().is_none());
    let earlier = out.join("eval.json").is_file() || out.join("detections").is_dir();
    if !empty && !earlier && !overwrite {
        anyhow::bail!(
            "--out {} is not empty and is not an earlier eval output (no eval.json or \
             detections/): nothing was written; pass --overwrite to write into it, or choose \
             another --out",
            out.display()
        );
    }
    Ok(())
}

pub fn run(args: Args) -> anyhow::Result<()> {
    check_out(&args.out, args.overwrite)?;
    #[allow(unused_mut)]
    let mut sets = Vec::new();
    #[allow(unused_mut)]
    let mut noisy_sets = Vec::new();
    #[cfg(feature = "model")]
    {
        let backend = motdetr_model::Backend::parse(&args.backend)?;
        sets.extend(detect::detect_all(
            &args.model,
            &args.data,
            &args.out,
            backend,
            None,
            args.input_scale,
        )?);
        // Pose noise through the network needs every row's network: only without
        // --detections files (whose inputs are not known); otherwise the positions-only
        // fallback of `noise.rs` applies to all rows alike.
        if !args.model.is_empty() && args.detections.is_empty() {
            check_options(&EvalOptions::from_args(&args)?)?;
            for &t_noise in &args.pose_noise {
                let noise = detect::PassNoise {
                    t_noise,
                    seed: args.seed,
                };
                let level = detect::detect_all(
                    &args.model,
                    &args.data,
                    &args.out,
                    backend,
                    Some(noise),
                    args.input_scale,
                )?;
                noisy_sets.push((t_noise, level));
            }
        }
    }
    if sets.is_empty() && args.detections.is_empty() {
        bail!("give --model RUN[,RUN...] and/or --detections FILE[,FILE...]");
    }
    for p in &args.detections {
        sets.push(ViewDetections::read(p)?);
    }
    let report = evaluate_with(&EvalOptions::from_args(&args)?, &sets, &noisy_sets)?;
    print_summary(&report);
    Ok(())
}

/// Mean HOTA per experiment and method, then the files written. A closed stdout
/// (`| head`) must not fail a finished run.
pub fn print_summary(report: &EvalReport) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    let hota = &columns::COLUMNS[0];
    for r in &report.clean {
        for (m, method) in report.methods.iter().enumerate() {
            let (mean, _) = columns::mean_sd(&columns::samples(&r.reps, m, hota));
            let _ = writeln!(
                out,
                "{}: {} HOTA {}",
                r.experiment,
                method.name,
                hota.format(mean)
            );
        }
    }
    if !report.noisy.is_empty() {
        let levels: Vec<String> = report.noisy.iter().map(|(t, _)| t.to_string()).collect();
        let _ = writeln!(out, "pose noise levels: {}", levels.join(", "));
    }
    for f in &report.files {
        let _ = writeln!(out, "wrote {}", f.display());
    }
}

/// Runs every selected experiment, repetition and noise level on `detection_sets` (one
/// table row per set, plus the baselines on the first 3D set) and writes everything under
/// `options.out` (see the module docs). Pose noise moves the detections' 3D positions
/// (`noise.rs`); [`evaluate_with`] takes detections made from noisy inputs instead.
#[cfg_attr(not(feature = "model"), allow(dead_code))] // the demo's entry point
/// The detections the trackers get under `options`: those scoring at least `--min-score`,
/// each 3D model's boxes tightened to the depth (`--boxes depth`), the positions recomputed
/// (`--positions`). `evaluate` and the demo share it, so the demo's own MOT-DETR run sees
/// exactly the table's detections.
pub fn prepare_detections(
    options: &EvalOptions,
    dataset: &Dataset,
    sets: &[ViewDetections],
) -> anyhow::Result<Vec<ViewDetections>> {
    // At 0 (the paper's rule) nothing is dropped, whatever a file's scores.
    let keep = |s: &ViewDetections| match options.min_score > 0.0 {
        true => s.with_min_score(options.min_score),
        false => s.clone(),
    };
    let mut sets: Vec<ViewDetections> = sets.iter().map(keep).collect();
    if let Some(settings) = &options.box_refine {
        if options.positions == Positions::File {
            bail!(
                "--boxes depth changes the boxes, and the files' positions belong to the \
                 old ones: give --positions mean|median|sphere"
            );
        }
        for s in &mut sets {
            // A 2D model's row stands for a system without depth: its boxes stay its own.
            if s.input == view_detections::Input::TwoD {
                continue;
            }
            let (mut out, _) = crate::locate::refine_boxes(s, dataset, settings)?;
            out.source = s.source.clone();
            *s = out;
        }
    }
    if let Some(locator) = options.positions.locator() {
        for s in &mut sets {
            let (mut out, _) = crate::locate::locate(s, dataset, locator)?;
            out.source = s.source.clone();
            *s = out;
        }
    }
    Ok(sets)
}

pub fn evaluate(
    options: &EvalOptions,
    detection_sets: &[ViewDetections],
) -> anyhow::Result<EvalReport> {
    evaluate_with(options, detection_sets, &[])
}

/// [`evaluate`], where `noisy_sets` holds, for some `--pose-noise` levels, the same rows
/// detected by the network from noisy camera poses (`detect.rs`); those levels use them as
/// they are, the others fall back to moving the clean detections' positions.
pub fn evaluate_with(
    options: &EvalOptions,
    detection_sets: &[ViewDetections],
    noisy_sets: &[(f64, Vec<ViewDetections>)],
) -> anyhow::Result<EvalReport> {
    check_options(options)?;
    if !noisy_sets.is_empty() {
        if options.box_refine.is_some() {
            bail!(
                "--boxes depth cannot be combined with --pose-noise through the network \
                 (--model without --detections); give the files with --detections"
            );
        }
        if options.positions.locator().is_some() {
            // Those were detected from noisy poses; recomputing them from the clean
            // depth would take the noise out again.
            bail!(
                "--positions {} cannot be combined with --pose-noise through the network \
                 (--model without --detections); give the files with --detections",
                options.positions.name()
            );
        }
    }
    let noisy_sets: Vec<(f64, Vec<ViewDetections>)> = noisy_sets
        .iter()
        .map(|(t, sets)| match options.min_score > 0.0 {
            true => (
                *t,
                sets.iter()
                    .map(|s| s.with_min_score(options.min_score))
                    .collect(),
            ),
            false => (*t, sets.clone()),
        })
        .collect();
    let dataset = Dataset::open(&options.data)
        .with_context(|| format!("opening dataset {}", options.data.display()))?;
    let detection_sets = prepare_detections(options, &dataset, detection_sets)?;
    let detection_sets = detection_sets.as_slice();
    let noisy_sets = noisy_sets.as_slice();
    let methods = methods::methods(detection_sets, options.tracker)?;
    let experiments = selected_experiments(&dataset, options.experiment)?;

    // Draw every experiment's sequences first, so a view missing from a file fails fast.
    let mut drawn = Vec::new();
    for &experiment in &experiments {
        let seq_options = SequenceOptions {
            experiment,
            reps: options.reps,
            len: options.len,
            seed: options.seed,
        };
        let reps = build_sequences(&dataset, &seq_options)?;
        check_views(&dataset, &reps, detection_sets)?;
        for (_, level) in noisy_sets {
            check_views(&dataset, &reps, level)?;
        }
        drawn.push((seq_options, reps));
    }

    let conditions: Vec<Option<f64>> = std::iter::once(None)
        .chain(options.pose_noise.iter().copied().map(Some))
        .collect();
    let sequences_per_condition: usize = drawn
        .iter()
        .flat_map(|(_, reps)| reps.iter().map(|r| r.sequences.len()))
        .sum();
    let progress = ProgressBar::new((sequences_per_condition * conditions.len()) as u64);
    progress.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} sequences {msg}",
        )
        .expect("valid template"),
    );

    let mut clean = Vec::new();
    let mut noisy = Vec::new();
    for t_noise in conditions {
        let root = match t_noise {
            None => options.out.clone(),
            Some(t) => options.out.join(format!("pose-noise-{t}")),
        };
        let detected_noisy = t_noise.and_then(|t| {
            noisy_sets
                .iter()
                .find(|(level, sets)| *level == t && sets.len() == detection_sets.len())
                .map(|(_, sets)| sets.as_slice())
        });
        let ctx = RepContext {
            dataset: &dataset,
            sets: detected_noisy.unwrap_or(detection_sets),
            methods: &methods,
            seed: options.seed,
            match_radius: options.match_radius,
            t_noise,
            noise_in_detections: detected_noisy.is_some(),
            centre_shift: options.centre_shift,
            map_min_hits: options.map_min_hits,
        };
        let mut results = Vec::new();
        for (seq_options, reps) in &drawn {
            let experiment = seq_options.experiment;
            write_sequences(&dataset, reps, seq_options, &root)
                .with_context(|| format!("writing ground truth under {}", root.display()))?;
            let mut rep_results = Vec::with_capacity(reps.len());
            for rep in reps {
                progress.set_message(format!(
                    "{experiment} r{}{}",
                    rep.index,
                    t_noise.map_or(String::new(), |t| format!(" T_noise {t}"))
                ));
                let bench = root.join(rep.bench_name(experiment));
                rep_results.push(run_repetition(&ctx, experiment, rep, &bench, &progress)?);
            }
            results.push(ExperimentResults {
                experiment,
                reps: rep_results,
            });
        }
        match t_noise {
            None => clean = results,
            Some(t) => noisy.push((t, results)),
        }
    }
    progress.finish_and_clear();

    let network_rerun = !options.pose_noise.is_empty()
        && options.pose_noise.iter().all(|t| {
            noisy_sets
                .iter()
                .any(|(level, sets)| level == t && sets.len() == detection_sets.len())
        });
    let files = write_tables(options, &methods, &clean, &noisy, network_rerun)?;
    Ok(EvalReport {
        methods,
        clean,
        noisy,
        files,
    })
}

pub(crate) fn check_options(options: &EvalOptions) -> anyhow::Result<()> {
    if options.reps == 0 || options.len == 0 {
        bail!("--reps and --len must be at least 1");
    }
    if !(options.match_radius.is_finite() && options.match_radius > 0.0) {
        bail!(
            "--match-radius {} must be finite and > 0",
            options.match_radius
        );
    }
    if !(options.min_score.is_finite() && (0.0..1.0).contains(&options.min_score)) {
        bail!(
            "--min-score {} must be in [0, 1) (scores are class probabilities)",
            options.min_score
        );
    }
    let t = &options.tracker;
    if !(t.cosine_gate.is_finite() && t.cosine_gate > 0.0) {
        bail!(
            "--cosine-gate {} must be finite and > 0 (cosine distances lie in [0, 2])",
            t.cosine_gate
        );
    }
    if !(t.hybrid_cosine_gate.is_finite() && t.hybrid_cosine_gate > 0.0) {
        bail!(
            "--hybrid-cosine-gate {} must be finite and > 0 (cosine distances lie in [0, 2])",
            t.hybrid_cosine_gate
        );
    }
    if !(t.hybrid_weight.is_finite() && (0.0..=1.0).contains(&t.hybrid_weight)) {
        bail!("--hybrid-weight {} must be in [0, 1]", t.hybrid_weight);
    }
    for (flag, v) in [
        ("--initial-variance", t.filter.initial_variance),
        ("--measurement-variance", t.filter.measurement_variance),
    ] {
        if !(v.is_finite() && v > 0.0) {
            bail!("{flag} {v} must be finite and > 0 (m^2)");
        }
    }
    if !(options.centre_shift.is_finite() && (0.0..=3.0).contains(&options.centre_shift)) {
        bail!(
            "--centre-shift {} must be in [0, 3] (box radii; about 1 reaches the centre)",
            options.centre_shift
        );
    }
    if options.map_min_hits == 0 {
        bail!("--map-min-hits must be at least 1 (1 keeps every map object)");
    }
    if !(t.filter.process_variance.is_finite() && t.filter.process_variance >= 0.0) {
        bail!(
            "--process-variance {} must be finite and >= 0 (m^2)",
            t.filter.process_variance
        );
    }
    for &t in &options.pose_noise {
        if !(t.is_finite() && t > 0.0) {
            bail!(
                "--pose-noise level {t} must be finite and > 0 (0 is the clean run, always done)"
            );
        }
    }
    for (k, &t) in options.pose_noise.iter().enumerate() {
        if options.pose_noise[..k].contains(&t) {
            bail!("--pose-noise level {t} given twice");
        }
    }
    Ok(())
}

/// The experiments to run: a named one must have test views (the data crate's error says
/// which); `all` keeps those that do and warns about the rest.
fn selected_experiments(
    dataset: &Dataset,
    choice: ExperimentChoice,
) -> anyhow::Result<Vec<Experiment>> {
    let one = match choice {
        ExperimentChoice::RealSort => Some(Experiment::RealSort),
        ExperimentChoice::RealRandom => Some(Experiment::RealRandom),
        ExperimentChoice::SyntheticRandom => Some(Experiment::SyntheticRandom),
        ExperimentChoice::All => None,
    };
    if let Some(e) = one {
        return Ok(vec![e]);
    }
    let mut out = Vec::new();
    for e in Experiment::ALL {
        if pools(dataset, e).is_empty() {
            eprintln!(
                "warning: {} has no test views for {e} (split test, capture {}); skipped",
                dataset.dir().display(),
                match e.capture() {
                    motdetr_data::CaptureKind::RobotPath => "robot_path",
                    motdetr_data::CaptureKind::Random5Dof => "random_5dof",
                }
            );
        } else {
            out.push(e);
        }
    }
    if out.is_empty() {
        bail!(
            "{} has no test views for any experiment (needs images with split `test`)",
            dataset.dir().display()
        );
    }
    Ok(out)
}

/// Every view a drawn sequence uses must be in every detections file.
fn check_views(
    dataset: &Dataset,
    reps: &[motdetr_data::Repetition],
    sets: &[ViewDetections],
) -> anyhow::Result<()> {
    let mut needed: Vec<usize> = reps
        .iter()
        .flat_map(|r| r.sequences.iter().flat_map(|s| s.views.iter().copied()))
        .collect();
    needed.sort_unstable();
    needed.dedup();
    for set in sets {
        let missing: Vec<String> = needed
            .iter()
            .map(|&i| dataset.name(i))
            .filter(|n| !set.views.contains_key(n))
            .collect();
        if !missing.is_empty() {
            let shown: Vec<&str> = missing.iter().take(5).map(String::as_str).collect();
            bail!(
                "{} lacks {} of the {} views the sequences need (e.g. {}); every view must be \
                 present, with [] when nothing was detected",
                set.describe(),
                missing.len(),
                needed.len(),
                shown.join(", ")
            );
        }
    }
    Ok(())
}

/// The run's options and rows.
#[derive(Serialize)]
struct EvalSummary<'a> {
    options: &'a EvalOptions,
    methods: Vec<MethodSummary<'a>>,
    experiments: Vec<String>,
}

#[derive(Serialize)]
struct MethodSummary<'a> {
    name: &'a str,
    slug: &'a str,
    tracker: &'static str,
    detections: usize,
}

fn write_tables(
    options: &EvalOptions,
    methods: &[Method],
    clean: &[ExperimentResults],
    noisy: &[(f64, Vec<ExperimentResults>)],
    network_rerun: bool,
) -> anyhow::Result<Vec<PathBuf>> {
    let out = &options.out;
    let mut files = Vec::new();
    let (md, csv) = table::render(clean, methods);
    for (name, text) in [("table.md", md), ("table.csv", csv)] {
        write_text(&out.join(name), &text)?;
        files.push(out.join(name));
    }
    let alpha_path = out.join("hota_alpha.json");
    write_json(&alpha_path, &hota_alpha::to_json(clean, methods))?;
    files.push(alpha_path);
    for r in clean {
        let curves = hota_alpha::curves(r, methods);
        let name = r.experiment.as_str();
        let png = out.join(format!("hota_alpha_{name}.png"));
        crate::plot::hota_alpha_png(&png, &format!("HOTA vs alpha, {name}"), &curves)?;
        files.push(png);
    }
    if !noisy.is_empty() {
        let levels: Vec<f64> = noisy.iter().map(|(t, _)| *t).collect();
        let runs: Vec<Vec<ExperimentResults>> = noisy.iter().map(|(_, r)| r.clone()).collect();
        let (md, csv) = pose_noise_table::render(clean, &levels, &runs, methods, network_rerun);
        for (name, text) in [("pose_noise.md", md), ("pose_noise.csv", csv)] {
            write_text(&out.join(name), &text)?;
            files.push(out.join(name));
        }
    }
    let summary = EvalSummary {
        options,
        methods: methods
            .iter()
            .map(|m| MethodSummary {
                name: &m.name,
                slug: &m.slug,
                tracker: m.tracker.name(),
                detections: m.detections,
            })
            .collect(),
        experiments: clean.iter().map(|r| r.experiment.to_string()).collect(),
    };
    let summary_path = out.join("eval.json");
    write_json(&summary_path, &summary)?;
    files.push(summary_path);
    Ok(files)
}

/// Writes `text` atomically, creating the parent folders.
pub(crate) fn write_text(path: &Path, text: &str) -> anyhow::Result<()> {
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    motdetr_track::io::write_atomic(path, text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))
}

/// Pretty JSON (NaN written as null), atomically.
pub(crate) fn write_json<T: Serialize>(path: &Path, value: &T) -> anyhow::Result<()> {
    let mut text = serde_json::to_string_pretty(value)?;
    text.push('\n');
    write_text(path, &text)
}
