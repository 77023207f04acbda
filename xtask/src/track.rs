//! `cargo xtask track`: run a tracker on a JSON Lines detections file (bring your
//! own detector) and write `tracker.txt` (MOTChallenge), `map.json` and `map.ply` (and with
//! `--rerun` a Rerun recording, [`crate::rerun`]): flags over `motdetr_track::file_run`.
//!
//! ```text
//! cargo xtask track --detections assets/sample-detections.jsonl --tracker motdetr --out runs/sample
//! ```

use anyhow::anyhow;
use motdetr_track::{
    FileRun, FileRunError, JdeMotion, PlyFormat, PlyOptions, PositionFilterParams,
    PositionNormalisation, Tracker, TrackerKind, TrackerOptions, prepare_out, run_file,
};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The 3D Kalman filter of every track (`track` and `eval`); defaults are the authors'.
#[derive(clap::Args, Debug, Clone, Copy)]
pub struct FilterArgs {
    /// 3D filter: initial covariance P0 = v I (m^2; the authors' 0.01).
    #[arg(long, default_value_t = 0.01)]
    pub initial_variance: f64,
    /// 3D filter: measurement noise R = v I (m^2; the authors' 0.01, a 10 cm standard
    /// deviation per axis). Positions better than that need less, or the Hybrid and 3D
    /// position trackers' gates admit tomatoes a truss apart.
    #[arg(long, default_value_t = 0.01)]
    pub measurement_variance: f64,
    /// 3D filter: process noise Q = v I per frame (m^2; the authors' 0.001).
    #[arg(long, default_value_t = 0.001)]
    pub process_variance: f64,
}

impl FilterArgs {
    pub fn params(&self) -> PositionFilterParams {
        PositionFilterParams {
            initial_variance: self.initial_variance,
            measurement_variance: self.measurement_variance,
            process_variance: self.process_variance,
        }
    }
}

/// FairMOT's JDE tracker (`track --tracker jde` and the FairMOT rows of `eval`): its two
/// rules that assume video, published by default.
#[derive(clap::Args, Debug, Clone, Copy)]
pub struct JdeArgs {
    /// JDE: report a new track from its first detection. FairMOT waits for a second
    /// detection overlapping the first (IoU >= 0.3) in the next frame, which views far
    /// apart seldom give.
    #[arg(long)]
    pub jde_activate_at_birth: bool,
    /// JDE: the embedding stage's motion term: `fused` (FairMOT's box-Kalman gate and
    /// 0.98 / 0.02 mix) or `appearance-only` (the cosine distance, no gate).
    #[arg(long, value_enum, default_value = "fused")]
    pub jde_motion: JdeMotion,
}

#[derive(clap::Args)]
pub struct Args {
    /// JSON Lines, one detection a line: {"frame": 1, "bbox": [left, top, width, height],
    /// "score": 0.9, "embedding": [...], "position": [x, y, z]}.
    #[arg(long)]
    pub detections: PathBuf,
    #[arg(long, value_enum, default_value = "motdetr")]
    pub tracker: TrackerKind,
    /// Output folder (created): tracker.txt, map.json, map.ply (and map_eval.json with
    /// --truth). Other files in it are left alone; existing outputs are replaced only with
    /// --overwrite.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace the tracker.txt / map.json / map.ply / map_eval.json of an earlier run in --out.
    #[arg(long)]
    pub overwrite: bool,
    /// Largest admissible cosine distance (motdetr, hybrid).
    #[arg(long, default_value_t = 0.8)]
    pub cosine_gate: f64,
    /// Largest admissible squared Mahalanobis distance [default: 7.8147 hybrid, 7.82 position3d].
    #[arg(long)]
    pub mahalanobis_gate: Option<f64>,
    /// Hybrid: weight w of the cosine term (1 = appearance only).
    #[arg(long, default_value_t = 0.5)]
    pub weight: f64,
    /// Hybrid: how the Mahalanobis term is scaled to [0, 1].
    #[arg(long, value_enum, default_value = "max")]
    pub normalise: PositionNormalisation,
    /// Delete tracks unseen for more than this many frames [default: never; sort: 3; jde: 30].
    #[arg(long)]
    pub max_age: Option<u32>,
    /// SORT: hit streak before a track is reported (0 = from its first detection).
    #[arg(long, default_value_t = 0)]
    pub min_hits: u32,
    /// SORT: smallest IoU of a match.
    #[arg(long, default_value_t = 0.3)]
    pub min_iou: f64,
    #[command(flatten)]
    pub filter: FilterArgs,
    #[command(flatten)]
    pub jde: JdeArgs,
    /// PLY: sphere radius of each tomato (m).
    #[arg(long, default_value_t = 0.03)]
    pub sphere_radius: f64,
    /// PLY: write ASCII instead of binary little-endian.
    #[arg(long)]
    pub ply_ascii: bool,
    /// PLY: a merged point cloud to include, `x y z r g b` per line (.xyzrgb).
    #[arg(long)]
    pub cloud: Option<PathBuf>,
    /// Score the map against true object centres: a JSON array of [x, y, z];
    /// writes map_eval.json.
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// Largest distance (m) at which a map object can match a true centre.
    #[arg(long, default_value_t = 0.05)]
    pub match_radius: f64,
    /// Map objects with fewer detections than this are left out of the count, the
    /// localisation score and the summary (map.json keeps every object with its `hits`).
    /// 1 keeps them all.
    #[arg(long, default_value_t = 1)]
    pub map_min_hits: u32,
    /// Also write a Rerun recording of the run (boxes, 3D tracks and the map growing frame by
    /// frame, with --cloud and --truth shown): open it with `rerun FILE.rrd` after `pip
    /// install rerun-sdk==0.36.*`. Needs a build with `--features rerun`.
    #[arg(long, value_name = "FILE.rrd")]
    pub rerun: Option<PathBuf>,
}

fn build_tracker(args: &Args) -> anyhow::Result<Box<dyn Tracker>> {
    let options = TrackerOptions {
        cosine_gate: Some(args.cosine_gate),
        mahalanobis_gate: args.mahalanobis_gate,
        hybrid_weight: Some(args.weight),
        normalisation: Some(args.normalise),
        max_age: args.max_age,
        min_hits: Some(args.min_hits),
        min_iou: Some(args.min_iou),
        jde_activate_at_birth: Some(args.jde.jde_activate_at_birth),
        jde_motion: Some(args.jde.jde_motion),
        filter: Some(args.filter.params()),
    };
    Ok(args.tracker.build(&options)?)
}

/// A file-run error in the command line's words (`--out`, `--overwrite`).
fn cli_error(e: FileRunError, out: &Path) -> anyhow::Error {
    match e {
        FileRunError::NotAFolder { .. } => anyhow!(
            "--out {} exists and is not a folder: choose another --out",
            out.display()
        ),
        FileRunError::EarlierRun { files, .. } => anyhow!(
            "--out {} already holds {} of an earlier run: nothing was written; pass \
             --overwrite to replace them, or choose another --out",
            out.display(),
            files.join(", ")
        ),
        // `FileRun` fields are named like their flags (`ply.sphere_radius`).
        e => anyhow!(e.render(&|f| crate::field_flag(f))),
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let cli = |e| cli_error(e, &args.out);
    crate::rerun::check(args.rerun.as_deref(), false)?;
    prepare_out(&args.out, args.overwrite).map_err(cli)?;
    let file_run = FileRun {
        detections: args.detections.clone(),
        cloud: args.cloud.clone(),
        truth: args.truth.clone(),
        match_radius: args.match_radius,
        map_min_hits: args.map_min_hits,
        ply: PlyOptions {
            sphere_radius: args.sphere_radius,
            format: if args.ply_ascii {
                PlyFormat::Ascii
            } else {
                PlyFormat::BinaryLittleEndian
            },
            ..PlyOptions::default()
        },
    };
    file_run.check().map_err(cli)?;
    let mut tracker = build_tracker(&args)?;
    let r = run_file(tracker.as_mut(), &file_run, &args.out).map_err(cli)?;

    // The summary is informational: a closed stdout (`| head`) must not fail the run.
    let mut out = std::io::stdout().lock();
    let _ = writeln!(
        out,
        "{}: {} frames, {} detections ({} dropped), {} tracks ({} located in 3D with >= {} hits), {} MOTChallenge rows",
        tracker.name(),
        r.output.frames,
        r.detections,
        r.output.dropped,
        r.map.objects.len(),
        r.located,
        args.map_min_hits,
        r.output.rows.len()
    );
    for p in [&r.paths.tracker_txt, &r.paths.map_json, &r.paths.map_ply] {
        let _ = writeln!(out, "wrote {}", p.display());
    }
    if let (Some(e), Some(path)) = (&r.evaluation, &r.map_eval) {
        let _ = writeln!(
            out,
            "map vs truth (radius {} m): {} matched, {} spurious, {} missed, count error {:+}, \
             mean error {:.4} m, RMSE {:.4} m",
            args.match_radius, e.matched, e.spurious, e.missed, e.count_error, e.mean_error, e.rmse
        );
        let _ = writeln!(out, "wrote {}", path.display());
    }
    if let Some(stale) = &r.removed_stale {
        let _ = writeln!(
            out,
            "removed the earlier run's {} (no --truth this time)",
            stale.display()
        );
    }
    // The same tracker, fresh, over the same file: trackers are deterministic, so the
    // recording shows the run whose files were just written.
    #[cfg(feature = "rerun")]
    if let Some(path) = &args.rerun {
        let mut fresh = build_tracker(&args)?;
        let w = motdetr_eval::recording::record_file_run(fresh.as_mut(), &file_run, path)
            .map_err(crate::eval::cli_error)?;
        let _ = writeln!(out, "{}", crate::rerun::wrote(&w));
    }
    Ok(())
}
