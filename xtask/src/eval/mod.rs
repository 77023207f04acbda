//! `cargo xtask eval`: the paper's tracking experiments (Table 3) and pose-noise study
//! (Table 6) from per-view detections files, through the `motdetr-eval` library.
//!
//! ```text
//! cargo xtask eval --detections det3d.json[,det2d.json] --data TEST_DATASET --experiment all \
//!     --reps 5 --len 100 --seed 0 --out OUT [--pose-noise 0.001,0.01,0.05]
//! ```
//! This module parses the flags into [`motdetr_eval::Options`], runs the trained models
//! (`--model`, `motdetr_eval::detect`) into `OUT/detections/`, calls
//! [`motdetr_eval::evaluate`] with a progress bar ([`progress`]), writes the report
//! ([`motdetr_eval::write_report`]: tables, `eval.json`, TrackEval folders) and the
//! HOTA-vs-alpha plots (`OUT/hota_alpha_<experiment>.png`), and with `--rerun` a Rerun
//! recording of a row replayed over a sequence ([`crate::rerun`]). Errors name the flags: the
//! library's option fields are mapped by [`flag`]. See docs/EVALUATION.md.

pub mod progress;

use anyhow::bail;
use motdetr_eval::{
    EvalError, ExperimentChoice, Options, Positions, Report, TrackerSettings, ViewDetections,
};
use progress::Progress;
use std::path::{Path, PathBuf};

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
    pub hybrid_normalise: motdetr_track::PositionNormalisation,
    #[command(flatten)]
    pub filter: crate::track::FilterArgs,
    #[command(flatten)]
    pub jde: crate::track::JdeArgs,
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
    #[command(flatten)]
    pub rerun: crate::rerun::RerunArgs,
}

/// `--boxes` (`eval.json` records the settings instead: `box_refine`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Boxes {
    File,
    Depth,
}

/// The options of `args`, without the detection sets; an error names the flag of a bad
/// box-refinement setting (the others are checked by [`Options::check`]).
pub fn options_from_args(args: &Args) -> anyhow::Result<Options> {
    // Checked even with `--boxes file`, where they are unused: a NaN typed there is a
    // mistake the user should hear about, not a setting silently ignored.
    let refine = args.box_refine.settings()?;
    let box_refine = match args.boxes {
        Boxes::File => None,
        Boxes::Depth => Some(refine),
    };
    let mut o = Options::new(&args.data, Vec::new());
    o.experiment = args.experiment;
    o.reps = args.reps;
    o.len = args.len;
    o.seed = args.seed;
    o.pose_noise = args.pose_noise.clone();
    o.match_radius = args.match_radius;
    o.min_score = args.min_score;
    o.tracker = TrackerSettings {
        cosine_gate: args.cosine_gate,
        hybrid_cosine_gate: args.hybrid_cosine_gate.unwrap_or(args.cosine_gate),
        hybrid_weight: args.hybrid_weight,
        hybrid_normalisation: args.hybrid_normalise,
        filter: args.filter.params(),
        jde_activate_at_birth: args.jde.jde_activate_at_birth,
        jde_motion: args.jde.jde_motion,
    };
    o.centre_shift = args.centre_shift;
    o.map_min_hits = args.map_min_hits;
    o.positions = args.positions;
    o.box_refine = box_refine;
    Ok(o)
}

/// The command-line flag of a library field (`EvalError`'s option fields).
pub fn flag(field: &'static str) -> String {
    let flag = match field {
        "reps" => "--reps",
        "len" => "--len",
        "match_radius" => "--match-radius",
        "min_score" => "--min-score",
        "tracker.cosine_gate" => "--cosine-gate",
        "tracker.hybrid_cosine_gate" => "--hybrid-cosine-gate",
        "tracker.hybrid_weight" => "--hybrid-weight",
        "tracker.filter.initial_variance" => "--initial-variance",
        "tracker.filter.measurement_variance" => "--measurement-variance",
        "tracker.filter.process_variance" => "--process-variance",
        "centre_shift" => "--centre-shift",
        "map_min_hits" => "--map-min-hits",
        "pose_noise" => "--pose-noise",
        "positions" => "--positions",
        "box_refine" => "--boxes depth",
        "box_refine.radius_factor" => "--box-radius-factor",
        "box_refine.window_growth" => "--box-window-growth",
        "box_refine.min_iou" => "--box-min-iou",
        "detections" => "--detections / --model",
        "noisy_detections" => "--pose-noise through the network (--model without --detections)",
        "input_scale" => "--input-scale",
        "gates" => "--gates",
        "min_iou" => "--min-iou",
        other => return format!("`{other}`"),
    };
    flag.to_string()
}

/// A library error as the command line says it: option fields as flags.
pub fn cli_error(e: EvalError) -> anyhow::Error {
    match e {
        EvalError::Option { .. } | EvalError::Conflict { .. } => anyhow::anyhow!(e.render(&flag)),
        other => other.into(),
    }
}

/// Refuses to write tables, plots and detections into a user's folder: `--out` must be
/// missing, empty or an earlier eval output (its `eval.json` or `detections/`), unless
/// `--overwrite`.
fn check_out(out: &Path, overwrite: bool) -> anyhow::Result<()> {
    if out.exists() && !out.is_dir() {
        bail!("--out {} exists and is not a folder", out.display());
    }
    let empty = std::fs::read_dir(out).map_or(true, |mut e| e.next().is_none());
    let earlier = out.join("eval.json").is_file() || out.join("detections").is_dir();
    if !empty && !earlier && !overwrite {
        bail!(
            "--out {} is not empty and is not an earlier eval output (no eval.json or \
             detections/): nothing was written; pass --overwrite to write into it, or choose \
             another --out",
            out.display()
        );
    }
    Ok(())
}

/// `cargo xtask eval`: runs the models, reads the detections files, evaluates, writes.
pub fn run(args: Args) -> anyhow::Result<()> {
    check_out(&args.out, args.overwrite)?;
    crate::rerun::check(args.rerun.rerun.as_deref(), args.rerun.all())?;
    let mut options = options_from_args(&args)?;
    let mut progress = Progress::default();
    // Pose noise through the network needs every row's network: only without --detections
    // files (whose inputs are not known); otherwise the positions-only fallback of
    // `motdetr_eval::noise` applies to all rows alike.
    #[cfg(feature = "model")]
    motdetr_eval::detect::detect_passes(
        &mut options,
        &args.model,
        &args.out.join("detections"),
        motdetr_eval::detect::Backend::parse(&args.backend)?,
        args.input_scale,
        args.detections.is_empty(),
        &mut progress,
    )
    .map_err(cli_error)?;
    if options.detections.is_empty() && args.detections.is_empty() {
        bail!("give --model RUN[,RUN...] and/or --detections FILE[,FILE...]");
    }
    for p in &args.detections {
        options
            .detections
            .push(ViewDetections::read(p).map_err(cli_error)?);
    }
    let report = motdetr_eval::evaluate(&options, &mut progress).map_err(cli_error)?;
    let files = write(&report, &args.out)?;
    print_summary(&report, &files);
    crate::rerun::record_report(&report, &options, &args.rerun)
}

/// The report's files and the HOTA-vs-alpha plots (after `hota_alpha.json`, whose data
/// they draw); returns the table files and plots written.
pub fn write(report: &Report, out: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let mut files = motdetr_eval::write_report(report, out).map_err(cli_error)?;
    let mut plots = Vec::new();
    for r in &report.clean {
        let curves = motdetr_eval::hota_alpha::curves(r, &report.methods);
        let name = r.experiment.as_str();
        let png = out.join(format!("hota_alpha_{name}.png"));
        motdetr_viz::hota_alpha_png(&png, &format!("HOTA vs alpha, {name}"), &curves)?;
        plots.push(png);
    }
    let after = files
        .iter()
        .position(|f| f.ends_with("hota_alpha.json"))
        .map_or(files.len(), |k| k + 1);
    files.splice(after..after, plots);
    Ok(files)
}

/// Mean HOTA per experiment and method, then the files written. A closed stdout
/// (`| head`) must not fail a finished run.
pub fn print_summary(report: &Report, files: &[PathBuf]) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    let hota = &motdetr_eval::columns::COLUMNS[0];
    for (experiment, method, mean) in report.mean_hota() {
        let _ = writeln!(out, "{experiment}: {method} HOTA {}", hota.format(mean));
    }
    if !report.noisy.is_empty() {
        let levels: Vec<String> = report.noisy.iter().map(|(t, _)| t.to_string()).collect();
        let _ = writeln!(out, "pose noise levels: {}", levels.join(", "));
    }
    for f in files {
        let _ = writeln!(out, "wrote {}", f.display());
    }
}
