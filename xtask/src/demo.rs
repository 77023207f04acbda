//! `cargo xtask demo`: the whole system on an embedded default, in minutes, on a CPU.
//!
//! 1. generates one synthetic test plant and 100 random views of it (the checkpoint's
//!    training resolution), in the real data's format;
//! 2. runs the small MOT-DETR-3D checkpoint shipped in `assets/demo-model/` (trained by
//!    `cargo xtask train`, see docs/RECIPE.md) on every view;
//! 3. tracks the 100-view Synthetic-Random sequence with MOT-DETR's tracker and the
//!    baselines, scores them (HOTA, CLEAR, Identity, 3D map) and prints the table;
//! 4. writes overlays (boxes + track ids) and the 3D map (PLY) of MOT-DETR's run.
//!
//! Outputs go to `--out` (default `demo-out/`).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use motdetr_data::Dataset;
use motdetr_data::sequences::{Experiment, SequenceOptions, build_sequences};
use motdetr_geometry::BoxXywh;
use motdetr_model::{Backend, TrainedModel};
use motdetr_track::{ColouredPoint, PlyOptions, Tracker, write_outputs};

use crate::eval::{self, EvalOptions, ExperimentChoice, TrackerSettings};
use crate::overlay::{OverlayBox, write_overlay_png};

/// Where the shipped checkpoint lives, relative to the workspace root.
pub const DEMO_MODEL: &str = "assets/demo-model";

#[derive(clap::Args)]
pub struct Args {
    /// Output folder (replaced).
    #[arg(long, default_value = "demo-out")]
    pub out: PathBuf,
    /// Checkpoint folder (model.bpk + config.json + best.json).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Views of the plant = frames of the sequence.
    #[arg(long, default_value_t = 100)]
    pub views: usize,
    /// Seed of the plant, the views and the sequence order.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Overlay PNGs written (the first frames of the sequence).
    #[arg(long, default_value_t = 12)]
    pub overlays: usize,
    /// Detections scoring below this are dropped before tracking (as `eval --min-score`;
    /// 0 is the paper's rule). The default is the recipe's choice on its tuning plants for
    /// the half-trained shipped checkpoint (docs/RESULTS.md, session 7).
    #[arg(long, default_value_t = 0.9)]
    pub min_score: f64,
    /// Cosine gate of MOT-DETR's and the Hybrid tracker's association (as `eval
    /// --cosine-gate`; the paper's is 0.8). Default: chosen like --min-score.
    #[arg(long, default_value_t = 0.2)]
    pub cosine_gate: f64,
}

fn workspace_root() -> PathBuf {
    // xtask/ is one level below the root; CARGO_MANIFEST_DIR is fixed at build time.
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

const REGENERATE: &str = "regenerate it with the recipe in docs/RECIPE.md \
    (`cargo xtask train ...`, then copy RUN/best to assets/demo-model), or pass --model DIR";

pub fn run(args: Args) -> anyhow::Result<()> {
    let started = Instant::now();
    let model_dir = args
        .model
        .clone()
        .unwrap_or_else(|| workspace_root().join(DEMO_MODEL));
    for f in ["model.bpk", "config.json", "best.json"] {
        if !model_dir.join(f).is_file() {
            bail!(
                "demo checkpoint {} has no {f}: {REGENERATE}",
                model_dir.display()
            );
        }
    }
    let model = TrainedModel::load(&model_dir, Backend::Flex.device()?).with_context(|| {
        format!(
            "the demo checkpoint {} is unreadable or damaged; {REGENERATE}",
            model_dir.display()
        )
    })?;
    if args.views < 2 {
        bail!("--views must be at least 2");
    }
    let (width, height) = training_size(&model_dir)?;
    println!(
        "demo: {} ({} input) from {}, {} views at {width}x{height}",
        model.config.input.name(),
        if model.is_3d() { "RGB + XYZ" } else { "RGB" },
        model_dir.display(),
        args.views
    );
    println!(
        "demo: tracking detections scoring >= {} with cosine gate {} (the paper: 0 and 0.8; \
         --min-score / --cosine-gate)",
        args.min_score, args.cosine_gate
    );

    if args.out.exists() {
        std::fs::remove_dir_all(&args.out)
            .with_context(|| format!("replacing {}", args.out.display()))?;
    }
    let data = args.out.join("plant");
    crate::generate::run(crate::generate::Args {
        plants: 1,
        views: args.views,
        out: data.clone(),
        seed: args.seed,
        camera: crate::generate::CameraArg::Random,
        width,
        height,
        background_plants: 3,
        test_plants: Some(1),
        val_fraction: 0.0,
        no_pcd: true,
        shadows: false,
        overwrite: true,
        threads: None,
    })?;
    let t_generated = started.elapsed().as_secs_f64();

    let eval_out = args.out.join("eval");
    let sets = eval::detect::detect_all(
        &[model_dir.clone()],
        &data,
        &eval_out,
        Backend::Flex,
        None,
        1.0,
    )?;
    let t_detected = started.elapsed().as_secs_f64();
    let options = EvalOptions {
        data: data.clone(),
        experiment: ExperimentChoice::SyntheticRandom,
        reps: 1,
        len: args.views,
        seed: args.seed,
        out: eval_out.clone(),
        pose_noise: vec![],
        match_radius: 0.05,
        min_score: args.min_score,
        tracker: TrackerSettings {
            cosine_gate: args.cosine_gate,
            hybrid_cosine_gate: args.cosine_gate,
            ..TrackerSettings::default()
        },
        centre_shift: 0.0,
        map_min_hits: 1,
        positions: eval::Positions::File,
        box_refine: None,
    };
    let report = eval::evaluate(&options, &sets)?;
    eval::print_summary(&report);
    let table = std::fs::read_to_string(eval_out.join("table.md"))
        .with_context(|| format!("reading {}", eval_out.join("table.md").display()))?;
    println!("\n{table}");

    // MOT-DETR's own run on the sequence again, for the overlays and the map.
    let dataset = Dataset::open(&data)?;
    let reps = build_sequences(
        &dataset,
        &SequenceOptions {
            experiment: Experiment::SyntheticRandom,
            reps: 1,
            len: args.views,
            seed: args.seed,
        },
    )?;
    let seq = reps
        .first()
        .and_then(|r| r.sequences.first())
        .context("no sequence was drawn")?;
    let kept: Vec<_> = sets
        .iter()
        .map(|s| s.with_min_score(args.min_score))
        .collect();
    let frames = eval::frames::sequence_frames(&dataset, seq, &kept, None, 0.0)?;
    let mut tracker = motdetr_track::MotDetrTracker::new(motdetr_track::MotDetrConfig {
        cosine_gate: args.cosine_gate,
        ..Default::default()
    })?;
    let mut rows = Vec::new();
    for (f, dets) in frames[0].iter().enumerate() {
        let frame = f as u32 + 1;
        let result = tracker.step(frame, dets)?;
        rows.extend(result.mot_rows(dets));
    }
    let map = tracker.map();
    // The first view's cloud gives the map some context in a PLY viewer.
    let first = dataset.view(seq.views[0])?;
    let cloud: Vec<ColouredPoint> = first
        .cloud_world()
        .map(|c| {
            c.points()
                .iter()
                .zip(first.rgb.data.chunks_exact(3))
                .step_by(4)
                .filter(|(p, _)| motdetr_geometry::is_valid_point(p))
                .map(|(p, c)| ColouredPoint {
                    position: *p,
                    colour: [c[0], c[1], c[2]],
                })
                .collect()
        })
        .unwrap_or_default();
    let track_dir = args.out.join("motdetr-track");
    let paths = write_outputs(&track_dir, &rows, &map, &cloud, &PlyOptions::default())
        .with_context(|| format!("writing {}", track_dir.display()))?;
    let overlay_dir = args.out.join("overlays");
    for (f, &view) in seq.views.iter().enumerate().take(args.overlays) {
        let frame = f as u32 + 1;
        let v = dataset.view(view)?;
        let boxes: Vec<OverlayBox> = rows
            .iter()
            .filter(|r| r.frame == frame)
            .map(|r| OverlayBox {
                bbox: BoxXywh::new(r.bbox.x, r.bbox.y, r.bbox.w, r.bbox.h),
                id: Some(r.id as i64),
                label: format!("{}", r.id),
            })
            .collect();
        write_overlay_png(
            &overlay_dir.join(format!("frame_{frame:04}.png")),
            &v.rgb,
            &boxes,
        )?;
    }
    let total = started.elapsed().as_secs_f64();
    println!(
        "tracked {} frames: {} map objects; wrote {}, {}, {}/ and {}/",
        frames[0].len(),
        map.located(1).len(),
        paths.map_ply.display(),
        paths.tracker_txt.display(),
        overlay_dir.display(),
        eval_out.display()
    );
    println!(
        "time: generate {:.1} s, detect {:.1} s, track + score + write {:.1} s, total {:.1} s",
        t_generated,
        t_detected - t_generated,
        total - t_detected,
        total
    );
    Ok(())
}

/// The view size for the demo: `demo_view_size` `[width, height]` in `best.json` when the
/// checkpoint records it, else 480 x 270 (the CPU recipe's data resolution).
fn training_size(model_dir: &Path) -> anyhow::Result<(u32, u32)> {
    let text = std::fs::read_to_string(model_dir.join("best.json"))
        .with_context(|| format!("reading {}", model_dir.join("best.json").display()))?;
    let v: serde_json::Value = serde_json::from_str(&text).with_context(|| {
        format!(
            "{}: invalid JSON; {REGENERATE}",
            model_dir.join("best.json").display()
        )
    })?;
    let size = v
        .get("demo_view_size")
        .and_then(|s| Some((s.get(0)?.as_u64()? as u32, s.get(1)?.as_u64()? as u32)));
    Ok(size.unwrap_or((480, 270)))
}
