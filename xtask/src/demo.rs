//! `cargo xtask demo`: the whole system on an embedded default, in minutes, on a CPU.
//!
//! 1. generates one synthetic test plant and 100 random views of it (the checkpoint's
//!    training resolution), in the real data's format;
//! 2. runs the small MOT-DETR-3D checkpoint shipped in `assets/tiny-3d/` (trained by
//!    `cargo xtask train`, see docs/RECIPE.md) on every view;
//! 3. tracks the 100-view Synthetic-Random sequence with MOT-DETR's tracker and the
//!    baselines, scores them (HOTA, CLEAR, Identity, 3D map) and prints the table;
//! 4. writes overlays (boxes + track ids) and the 3D map (PLY) of MOT-DETR's run, and with
//!    `--rerun FILE.rrd` a Rerun recording of it ([`crate::rerun`]).
//!
//! Outputs go to `--out` (default `demo-out/`). The demo never deletes what it did not
//! write (`motdetr_eval::out_folder`): it builds everything in a temporary sibling
//! (`.<name>.demo-tmp`), marks it with [`MARKER`] from the start, and only at the end swaps
//! it in for `--out`, which must be missing, empty, or an earlier demo output (holding the
//! marker); any other folder is refused, or with `--overwrite` merged into (only entries of
//! the same names replaced).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use motdetr_eval::detect::{Backend, detect_all};
use motdetr_eval::out_folder::{OutFolder, OutFolderError, Owner};
use motdetr_eval::pipeline::coloured_cloud;
use motdetr_eval::{ChosenSettings, ExperimentChoice, Options, SettingsFile, replay};
use motdetr_geometry::BoxXywh;
use motdetr_model::TrainedModel;
use motdetr_track::{PlyOptions, write_outputs};

use crate::eval::{self, cli_error, progress::Progress};
use motdetr_viz::{OverlayBox, write_overlay_png};

/// Where the shipped checkpoint lives, relative to the workspace root.
pub const DEMO_MODEL: &str = "assets/tiny-3d";

/// The file that marks a folder as the demo's own output: only such a folder (or an empty
/// one) is ever replaced.
pub const MARKER: &str = ".motdetr-demo";

const MARKER_TEXT: &str = "This folder was written by `cargo xtask demo`; the next demo \
    with this --out replaces it as a whole (files added here are lost then).\n";

/// The demo's output folder: built aside and swapped in (`motdetr_eval::out_folder`).
const OWNER: Owner<'static> = Owner {
    marker: MARKER,
    marker_text: MARKER_TEXT,
    tmp_suffix: "demo-tmp",
};

/// An output-folder refusal in the command line's words.
fn out_error(e: OutFolderError, out: &Path) -> anyhow::Error {
    crate::out_folder_error(
        e,
        out,
        "demo",
        "add the demo's files to it (replacing only files of the same names)",
    )
}

#[derive(clap::Args)]
pub struct Args {
    /// Output folder: created, or replaced when it is empty or an earlier demo output
    /// (it holds the marker file `.motdetr-demo`); any other folder is refused unless
    /// `--overwrite` is given.
    #[arg(long, default_value = "demo-out")]
    pub out: PathBuf,
    /// Write into a non-empty `--out` that is not an earlier demo output: the demo's files
    /// and folders replace those of the same names; nothing else in it is removed.
    #[arg(long)]
    pub overwrite: bool,
    /// Checkpoint folder (model.bpk + config.json + best.json).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Views of the plant = frames of the sequence.
    #[arg(long, default_value_t = 100)]
    pub views: usize,
    /// View width and height in pixels: the checkpoint's training resolution (the CPU
    /// recipe's 480 x 270 for the shipped one).
    #[arg(long, default_value_t = 480)]
    pub width: u32,
    #[arg(long, default_value_t = 270)]
    pub height: u32,
    /// Seed of the plant, the views and the sequence order.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Overlay PNGs written (the first frames of the sequence).
    #[arg(long, default_value_t = 12)]
    pub overlays: usize,
    /// The evaluation settings (`eval` flags) of every row [default: the checkpoint's
    /// `eval-settings.json`, written by experiments/recipe/evaluate.sh with the settings the
    /// recipe chose on its tuning plants; the paper's settings when the checkpoint has
    /// none]. A JSON object with `eval_flags`: a list of `cargo xtask eval` arguments.
    #[arg(long)]
    pub settings: Option<PathBuf>,
    /// Ignore the settings file and use the paper's (every detection kept, cosine gate
    /// 0.8, the files' boxes and positions).
    #[arg(long, conflicts_with = "settings")]
    pub paper_settings: bool,
    /// Also write a Rerun recording of MOT-DETR's run over the sequence (images, cloud,
    /// boxes, 3D tracks, the map growing, ground truth, identity switches), outside --out:
    /// open it with `rerun FILE.rrd` after `pip install rerun-sdk==0.36.*`. Needs a build
    /// with `--features rerun`.
    #[arg(long, value_name = "FILE.rrd")]
    pub rerun: Option<PathBuf>,
}

/// Only `eval`'s flags, parsed as the command line parses them.
#[derive(clap::Parser)]
#[command(no_binary_name = true)]
struct EvalFlags {
    #[command(flatten)]
    args: eval::Args,
}

/// The evaluation options for the demo's sequence: `flags` as `cargo xtask eval` reads
/// them, on `data`, one repetition of one `views`-frame Synthetic-Random sequence into `out`.
/// Flags that choose what is evaluated (`--data`, `--out`, `--experiment`, ...) are the
/// demo's own and refused in the file; `source` names the file in errors.
fn demo_options(
    flags: &[String],
    source: &str,
    data: &Path,
    out: &Path,
    views: usize,
    seed: u64,
) -> anyhow::Result<Options> {
    const OWN: [&str; 9] = [
        "--data",
        "--out",
        "--experiment",
        "--reps",
        "--len",
        "--seed",
        "--pose-noise",
        "--detections",
        "--model",
    ];
    if let Some(f) = flags
        .iter()
        .find(|f| OWN.iter().any(|o| f.split('=').next() == Some(o)))
    {
        bail!("{source}: `{f}` is the demo's own choice; the file may hold only tracker settings");
    }
    let mut argv: Vec<std::ffi::OsString> = vec!["--data".into(), data.into(), "--out".into()];
    argv.push(out.into());
    argv.extend(flags.iter().map(Into::into));
    let parsed = <EvalFlags as clap::Parser>::try_parse_from(argv)
        .map_err(|e| anyhow::anyhow!("{source}: not valid `cargo xtask eval` flags: {e}"))?;
    let mut options = eval::options_from_args(&parsed.args).with_context(|| source.to_string())?;
    options.experiment = ExperimentChoice::SyntheticRandom;
    options.reps = 1;
    options.len = views;
    options.seed = seed;
    options
        .check()
        .map_err(cli_error)
        .with_context(|| source.to_string())?;
    Ok(options)
}

/// The flags of `--settings`, or of the checkpoint's settings file, or none (the paper's),
/// and a line saying where they came from.
fn settings_flags(args: &Args, model_dir: &Path) -> anyhow::Result<ChosenSettings> {
    if args.paper_settings {
        return Ok(ChosenSettings {
            eval_flags: vec![],
            origin: "the paper's settings (--paper-settings)".into(),
        });
    }
    Ok(SettingsFile::for_checkpoint(model_dir, args.settings.as_deref()).map_err(cli_error)?)
}

fn workspace_root() -> PathBuf {
    // xtask/ is one level below the root; CARGO_MANIFEST_DIR is fixed at build time.
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

const REGENERATE: &str = "regenerate it with the recipe in docs/RECIPE.md \
    (`cargo xtask train ...`, then copy RUN/best to assets/tiny-3d), or pass --model DIR";

pub fn run(args: Args) -> anyhow::Result<()> {
    let started = Instant::now();
    if args.views < 2 {
        bail!("--views must be at least 2");
    }
    // Before anything else, so that a refused --out costs nothing and touches nothing.
    OutFolder::plan(&args.out, &OWNER, args.overwrite).map_err(|e| out_error(e, &args.out))?;
    crate::rerun::check(args.rerun.as_deref(), false)?;
    if let Some(path) = &args.rerun {
        inside_out_refused(path, &args.out)?;
    }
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
    let (width, height) = (args.width, args.height);
    println!(
        "demo: {} ({} input) from {}, {} views at {width}x{height}",
        model.config.input().name(),
        if model.is_3d() { "RGB + XYZ" } else { "RGB" },
        model_dir.display(),
        args.views
    );
    let ChosenSettings {
        eval_flags: flags,
        origin,
    } = settings_flags(&args, &model_dir)?;
    // Checked before any work: the data and output folders are placeholders here.
    demo_options(
        &flags,
        &origin,
        Path::new("."),
        Path::new("."),
        args.views,
        args.seed,
    )?;
    println!("demo: evaluation settings from {origin}:");
    println!(
        "demo:   {}",
        if flags.is_empty() {
            "(none: every default, the paper's)".to_string()
        } else {
            flags.join(" ")
        }
    );

    // The marker goes in first: a temporary folder left by a killed demo is then known to
    // be the demo's and is removed by the next one. Dropped on an error, it is removed.
    let folder = OutFolder::create(&args.out, &OWNER, args.overwrite)
        .map_err(|e| out_error(e, &args.out))?;
    let earlier = folder.replaces_earlier();
    println!(
        "demo: building the output in {} ({} at the end)",
        folder.work().display(),
        if earlier {
            format!(
                "replacing the earlier demo output {}",
                folder.out().display()
            )
        } else {
            format!("moved to {}", folder.out().display())
        }
    );
    let work = folder.work().to_path_buf();
    let data = work.join("plant");
    crate::generate::run(crate::generate::Args {
        plants: 1,
        views: args.views,
        out: data.clone(),
        seed: args.seed,
        camera: motdetr_synth::dataset::CameraMode::Random,
        frame: None,
        grid_lateral: None,
        grid_height: None,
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

    let eval_out = work.join("eval");
    let mut progress = Progress::default();
    let sets = detect_all(
        std::slice::from_ref(&model_dir),
        &data,
        &eval_out.join("detections"),
        Backend::Flex,
        None,
        1.0,
        &mut progress,
    )
    .map_err(cli_error)?;
    let t_detected = started.elapsed().as_secs_f64();
    let mut options = demo_options(&flags, &origin, &data, &eval_out, args.views, args.seed)?;
    options.detections = sets;
    let report = motdetr_eval::evaluate(&options, &mut progress).map_err(cli_error)?;
    let files = eval::write(&report, &eval_out)?;
    eval::print_summary(&report, &files);
    let table = std::fs::read_to_string(eval_out.join("table.md"))
        .with_context(|| format!("reading {}", eval_out.join("table.md").display()))?;
    println!("\n{table}");

    // MOT-DETR's row again, online, view by view (`motdetr_eval::replay`): the table's
    // rules and tracker, so the row's own tracks, with the map the table does not keep.
    let replayed = replay(&report, &options, 0).map_err(cli_error)?;
    let (rows, map, dataset) = (&replayed.rows, &replayed.map, &report.dataset);
    // The first view's cloud gives the map some context in a PLY viewer.
    let cloud = coloured_cloud(&dataset.view(replayed.views[0])?, 4);
    let track_dir = work.join("motdetr-track");
    let paths = write_outputs(&track_dir, rows, map, &cloud, &PlyOptions::default())
        .with_context(|| format!("writing {}", track_dir.display()))?;
    let overlay_dir = work.join("overlays");
    for (f, &v) in replayed.views.iter().take(args.overlays).enumerate() {
        let frame = f as u32 + 1;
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
            &dataset.view(v)?.rgb,
            &boxes,
        )?;
    }
    #[cfg(feature = "rerun")]
    if let Some(path) = &args.rerun {
        let recorded = crate::rerun::RerunArgs {
            rerun: Some(path.clone()),
            rerun_sequence: None,
            rerun_row: 0,
            rerun_cloud_every: motdetr_eval::recording::CLOUD_EVERY,
        };
        crate::rerun::record_report(&report, &options, &recorded)?;
    }
    // The files now live under --out: name them there.
    let moved = |p: &Path| folder.final_path(p);
    let out = folder.out().to_path_buf();
    let (ply, txt, overlays, evals) = (
        moved(&paths.map_ply),
        moved(&paths.tracker_txt),
        moved(&overlay_dir),
        moved(&eval_out),
    );
    folder.finish()?;
    let total = started.elapsed().as_secs_f64();
    println!(
        "tracked {} frames: {} map objects; wrote {}, {}, {}/ and {}/",
        replayed.views.len(),
        map.located(options.map_min_hits).len(),
        ply.display(),
        txt.display(),
        overlays.display(),
        evals.display()
    );
    println!(
        "demo: {} {} (marked by its {MARKER} file)",
        if earlier {
            "replaced the earlier demo output in"
        } else {
            "wrote"
        },
        out.display()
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

/// The demo replaces --out as a whole at the end: a recording written into it would be lost
/// or would block the swap.
fn inside_out_refused(path: &Path, out: &Path) -> anyhow::Result<()> {
    let absolute = |p: &Path| {
        std::env::current_dir()
            .map(|d| d.join(p))
            .unwrap_or(p.into())
    };
    let (path, out) = (absolute(path), absolute(out));
    let inside = path.ancestors().skip(1).any(|a| a == out);
    if inside {
        bail!(
            "--rerun {} is inside --out {}, which the demo replaces as a whole: write the \
             recording elsewhere",
            path.display(),
            out.display()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recording_inside_out_is_refused() {
        assert!(inside_out_refused(Path::new("demo-out/run.rrd"), Path::new("demo-out")).is_err());
        assert!(inside_out_refused(Path::new("demo-out/a/b.rrd"), Path::new("demo-out")).is_err());
        assert!(inside_out_refused(Path::new("demo.rrd"), Path::new("demo-out")).is_ok());
        assert!(inside_out_refused(Path::new("demo-out.rrd"), Path::new("demo-out")).is_ok());
    }

    fn strings(flags: &str) -> Vec<String> {
        flags.split_whitespace().map(String::from).collect()
    }

    #[test]
    fn settings_flags_parse_as_eval_reads_them() {
        let flags = strings(
            "--min-score 0.9 --cosine-gate 0.1 --hybrid-cosine-gate 0.8 --centre-shift 1 \
             --positions median --boxes depth --box-radius-factor 1.3 --map-min-hits 10",
        );
        let o = demo_options(&flags, "f.json", Path::new("d"), Path::new("o"), 40, 3).unwrap();
        assert_eq!(o.min_score, 0.9);
        assert_eq!(o.tracker.cosine_gate, 0.1);
        assert_eq!(o.tracker.hybrid_cosine_gate, 0.8);
        assert_eq!(o.centre_shift, 1.0);
        assert_eq!(o.positions, motdetr_eval::Positions::Median);
        assert_eq!(o.box_refine.map(|b| b.radius_factor), Some(1.3));
        assert_eq!(o.map_min_hits, 10);
        assert_eq!((o.reps, o.len, o.seed), (1, 40, 3));
        assert_eq!(o.experiment, ExperimentChoice::SyntheticRandom);
        assert_eq!(o.data, Path::new("d"));
        // No flags: the paper's settings, as `eval` with no flags.
        let paper = demo_options(&[], "f.json", Path::new("d"), Path::new("o"), 40, 3).unwrap();
        assert_eq!(paper.min_score, 0.0);
        assert_eq!(paper.tracker.cosine_gate, motdetr_track::COSINE_GATE);
        assert_eq!(paper.box_refine, None);
    }

    #[test]
    fn settings_flags_that_choose_the_data_or_are_unknown_are_refused_naming_the_file() {
        // The whole error chain, as the runner prints it.
        let refusal = |flags: &str| {
            let o = demo_options(
                &strings(flags),
                "s.json",
                Path::new("d"),
                Path::new("o"),
                4,
                0,
            );
            format!("{:#}", o.unwrap_err())
        };
        for (bad, says) in [
            ("--data x", "demo's own"),
            ("--out=y", "demo's own"),
            ("--reps 5", "demo's own"),
            ("--len 3", "demo's own"),
            ("--min-scor 0.9", "not valid"),
            ("--min-score x", "not valid"),
            ("--positions middle", "not valid"),
            // A setting eval itself refuses is refused here too.
            ("--boxes depth --box-radius-factor=-1", "box-radius-factor"),
        ] {
            let e = refusal(bad);
            assert!(e.contains("s.json") && e.contains(says), "{bad}: {e}");
        }
    }
}
