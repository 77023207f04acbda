//! `cargo xtask track`: run a tracker on a JSON Lines detections file (bring your
//! own detector) and write `tracker.txt` (MOTChallenge), `map.json` and `map.ply`.
//!
//! ```text
//! cargo xtask track --detections assets/sample-detections.jsonl --tracker motdetr --out runs/sample
//! ```

use anyhow::{Context, bail};
use motdetr_track::nalgebra::Vector3;
use motdetr_track::ply::read_xyzrgb;
use motdetr_track::{
    DetectionSequence, HybridConfig, HybridTracker, MotDetrConfig, MotDetrTracker, OUTPUT_FILES,
    PlyFormat, PlyOptions, Position3dConfig, Position3dTracker, PositionFilterParams,
    PositionNormalisation, SortConfig, SortTracker, Tracker, evaluate_map, run_sequence,
    write_outputs_with,
};
use std::io::Write;
use std::path::PathBuf;

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum TrackerChoice {
    /// The paper: cosine distance of smoothed embeddings, Hungarian, gate 0.8.
    Motdetr,
    /// The authors' code: (1 - w) * normalised Mahalanobis^2 + w * cosine distance.
    Hybrid,
    /// SORT: constant-velocity box Kalman filter + IoU Hungarian.
    Sort,
    /// 3D position only: Mahalanobis on the 3D Kalman filter, gate 7.82.
    Position3d,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum Normalisation {
    /// Divide by the matrix maximum (the authors' code).
    Max,
    /// Divide by the gate: a fixed scale, whatever the other detections.
    Gate,
}

impl Normalisation {
    pub fn to_track(self) -> PositionNormalisation {
        match self {
            Normalisation::Max => PositionNormalisation::MatrixMax,
            Normalisation::Gate => PositionNormalisation::Gate,
        }
    }
}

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

#[derive(clap::Args)]
pub struct Args {
    /// JSON Lines, one detection a line: {"frame": 1, "bbox": [left, top, width, height],
    /// "score": 0.9, "embedding": [...], "position": [x, y, z]}.
    #[arg(long)]
    pub detections: PathBuf,
    #[arg(long, value_enum, default_value = "motdetr")]
    pub tracker: TrackerChoice,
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
    pub normalise: Normalisation,
    /// Delete tracks unseen for more than this many frames [default: never; sort: 3].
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
}

fn build_tracker(args: &Args) -> anyhow::Result<Box<dyn Tracker>> {
    let filter = args.filter.params();
    Ok(match args.tracker {
        TrackerChoice::Motdetr => Box::new(MotDetrTracker::new(MotDetrConfig {
            cosine_gate: args.cosine_gate,
            max_age: args.max_age,
            filter,
        })?),
        TrackerChoice::Hybrid => {
            let defaults = HybridConfig::default();
            Box::new(HybridTracker::new(HybridConfig {
                weight: args.weight,
                cosine_gate: args.cosine_gate,
                mahalanobis_gate: args.mahalanobis_gate.unwrap_or(defaults.mahalanobis_gate),
                normalisation: args.normalise.to_track(),
                max_age: args.max_age,
                filter,
            })?)
        }
        TrackerChoice::Sort => Box::new(SortTracker::new(SortConfig {
            min_iou: args.min_iou,
            max_age: args.max_age.unwrap_or(SortConfig::default().max_age),
            min_hits: args.min_hits,
            filter,
        })?),
        TrackerChoice::Position3d => {
            let defaults = Position3dConfig::default();
            Box::new(Position3dTracker::new(Position3dConfig {
                mahalanobis_gate: args.mahalanobis_gate.unwrap_or(defaults.mahalanobis_gate),
                max_age: args.max_age,
                filter,
            })?)
        }
    })
}

/// The file `--truth` adds to the outputs.
const MAP_EVAL_FILE: &str = "map_eval.json";

/// Refuses to replace an earlier run's outputs without `--overwrite` (checked before any
/// work), and removes the `.tmp` files a killed run left under the outputs' own names.
fn check_out(args: &Args) -> anyhow::Result<()> {
    if args.out.exists() && !args.out.is_dir() {
        bail!(
            "--out {} exists and is not a folder: choose another --out",
            args.out.display()
        );
    }
    let names = OUTPUT_FILES.iter().copied().chain([MAP_EVAL_FILE]);
    let existing: Vec<&str> = names
        .clone()
        .filter(|n| args.out.join(n).exists())
        .collect();
    if !existing.is_empty() && !args.overwrite {
        bail!(
            "--out {} already holds {} of an earlier run: nothing was written; pass \
             --overwrite to replace them, or choose another --out",
            args.out.display(),
            existing.join(", ")
        );
    }
    for n in names {
        let tmp = motdetr_track::io::tmp_path(&args.out.join(n));
        if tmp.is_file() {
            std::fs::remove_file(&tmp)
                .with_context(|| format!("removing {} (left by a killed run)", tmp.display()))?;
        }
    }
    Ok(())
}

pub fn run(args: Args) -> anyhow::Result<()> {
    check_out(&args)?;
    if !(args.sphere_radius.is_finite() && args.sphere_radius > 0.0) {
        bail!(
            "--sphere-radius {} must be finite and > 0",
            args.sphere_radius
        );
    }
    if args.map_min_hits == 0 {
        bail!("--map-min-hits must be at least 1 (1 keeps every map object)");
    }
    let mut tracker = build_tracker(&args)?;
    let sequence = DetectionSequence::read(&args.detections)?;
    sequence.check_needs(tracker.name(), tracker.needs())?;
    let cloud = match &args.cloud {
        Some(p) => read_xyzrgb(p)?,
        None => Vec::new(),
    };
    let truth: Option<Vec<Vector3<f64>>> = match &args.truth {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("{}", p.display()))?;
            let centres: Vec<[f64; 3]> = serde_json::from_str(&text)
                .with_context(|| format!("{}: expected a JSON array of [x, y, z]", p.display()))?;
            Some(centres.into_iter().map(Vector3::from).collect())
        }
        None => None,
    };

    let output = run_sequence(tracker.as_mut(), &sequence)?;
    let map = tracker.map();
    let ply = PlyOptions {
        sphere_radius: args.sphere_radius,
        format: if args.ply_ascii {
            PlyFormat::Ascii
        } else {
            PlyFormat::BinaryLittleEndian
        },
        ..PlyOptions::default()
    };
    // The map's score is computed before anything is written, so that every output of
    // the run lands in one set.
    let evaluation = match &truth {
        Some(truth) => Some(evaluate_map(
            &map.located(args.map_min_hits),
            truth,
            args.match_radius,
        )?),
        None => None,
    };
    let eval_text = match &evaluation {
        Some(e) => {
            let mut text = serde_json::to_string_pretty(e)?;
            text.push('\n');
            Some(text)
        }
        None => None,
    };
    let extra: Vec<(&str, &[u8])> = eval_text
        .iter()
        .map(|t| (MAP_EVAL_FILE, t.as_bytes()))
        .collect();
    let paths = write_outputs_with(&args.out, &output.rows, &map, &cloud, &ply, &extra)
        .with_context(|| format!("writing to {}", args.out.display()))?;
    // An earlier run's score of another map would sit beside this run's map: remove it
    // (only reachable with --overwrite).
    let stale_eval = args.out.join(MAP_EVAL_FILE);
    let removed_stale = evaluation.is_none() && stale_eval.exists();
    if removed_stale {
        std::fs::remove_file(&stale_eval)
            .with_context(|| format!("removing the earlier run's {}", stale_eval.display()))?;
    }

    let located = map.located(args.map_min_hits);
    // The summary is informational: a closed stdout (`| head`) must not fail the run.
    let mut out = std::io::stdout().lock();
    let _ = writeln!(
        out,
        "{}: {} frames, {} detections ({} dropped), {} tracks ({} located in 3D with >= {} hits), {} MOTChallenge rows",
        tracker.name(),
        output.frames,
        sequence.detection_count(),
        output.dropped,
        map.objects.len(),
        located.len(),
        args.map_min_hits,
        output.rows.len()
    );
    for p in [&paths.tracker_txt, &paths.map_json, &paths.map_ply] {
        let _ = writeln!(out, "wrote {}", p.display());
    }
    if let Some(e) = evaluation {
        let _ = writeln!(
            out,
            "map vs truth (radius {} m): {} matched, {} spurious, {} missed, count error {:+}, \
             mean error {:.4} m, RMSE {:.4} m",
            args.match_radius, e.matched, e.spurious, e.missed, e.count_error, e.mean_error, e.rmse
        );
        let _ = writeln!(out, "wrote {}", stale_eval.display());
    }
    if removed_stale {
        let _ = writeln!(
            out,
            "removed the earlier run's {} (no --truth this time)",
            stale_eval.display()
        );
    }
    Ok(())
}
