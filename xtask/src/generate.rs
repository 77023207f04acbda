//! `cargo xtask generate`: synthetic tomato plants rendered into a dataset folder.
//!
//! ```text
//! cargo xtask generate --plants N --views M --out DIR [--seed S] [--camera random|robot]
//!                      [--width W --height H] [--background-plants K] [--test-plants T]
//!                      [--val-fraction F] [--no-pcd] [--shadows] [--overwrite] [--threads J]
//! ```
//! Splits follow the data crate: whole test plants (default a tenth, at least one of two or
//! more), a seeded `F` of each other plant's views for val. The dataset is written into a
//! temporary sibling (`.<name>.generating`) and moved into place when complete: a failed or
//! killed run leaves `--out` as it was.

use std::path::PathBuf;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use motdetr_data::FrameKind;
use motdetr_geometry::Intrinsics;
use motdetr_synth::DropRule;
use motdetr_synth::dataset::{CameraMode, GenerateConfig, default_test_plants, generate};

#[derive(clap::Args)]
pub struct Args {
    /// Number of plants (the paper: 50).
    #[arg(long)]
    pub plants: usize,
    /// Views per plant (the paper: 1,000).
    #[arg(long)]
    pub views: usize,
    /// Output dataset folder (created; must be missing or empty, or with --overwrite an
    /// earlier dataset).
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[arg(long, value_enum, default_value = "random")]
    pub camera: CameraMode,
    /// The frame of the poses: by default the camera's own (random views: the plant frame
    /// with the synthetic limits; robot grids: the robot-base frame with the real limits).
    /// `plant` writes robot grids in the plant frame, as before per-source frames (the
    /// recipe's committed checkpoints were trained and scored on such sets).
    #[arg(long, value_enum)]
    pub frame: Option<FrameKind>,
    /// Robot grids: the grid's lateral extent, centred on the stem, as MIN,MAX (m; default
    /// -0.25,0.25). A smaller grid puts sorted views closer together.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        value_name = "MIN,MAX"
    )]
    pub grid_lateral: Option<Vec<f64>>,
    /// Robot grids: the camera heights as MIN,MAX (m above the stem's base; default
    /// 0.25,1.95).
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        value_name = "MIN,MAX"
    )]
    pub grid_height: Option<Vec<f64>>,
    /// Image width (the RealSense L515 preset is scaled to it).
    #[arg(long, default_value_t = 960)]
    pub width: u32,
    #[arg(long, default_value_t = 540)]
    pub height: u32,
    /// Extra plants in the background of every view (at most 20: more do not fit 0.75 m
    /// apart around every plant; a count that does not fit is refused, not cut).
    #[arg(long, default_value_t = 3)]
    pub background_plants: usize,
    /// Test plants (default: a tenth of the plants, at least one when there are two).
    #[arg(long)]
    pub test_plants: Option<usize>,
    /// Share of each train/val plant's views that go to val.
    #[arg(long, default_value_t = 0.05)]
    pub val_fraction: f64,
    /// Skip the PCD files (8.3 MB a view at 960 x 540; the depth PNG holds the geometry).
    #[arg(long)]
    pub no_pcd: bool,
    /// Cast sun shadows (about 60 % slower; the paper's renders have none).
    #[arg(long)]
    pub shadows: bool,
    /// Replace --out when it is an earlier dataset (it holds dataset.json): whole, once the
    /// new one is complete. Any other non-empty folder is refused, so that nothing else is
    /// lost.
    #[arg(long)]
    pub overwrite: bool,
    /// Worker threads, at least 1 (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if args.threads == Some(0) {
        // It used to run on 1 thread in silence; leaving the flag out means all cores.
        anyhow::bail!("--threads 0: give at least 1, or leave --threads out for all cores");
    }
    if args.width == 0 || args.height == 0 {
        anyhow::bail!(
            "image size {} x {} is empty: --width and --height must be at least 1",
            args.width,
            args.height
        );
    }
    if u64::from(args.width) * u64::from(args.height) > motdetr_synth::dataset::MAX_IMAGE_PIXELS {
        anyhow::bail!(
            "--width {} --height {}: more than the {} pixels a view may have",
            args.width,
            args.height,
            motdetr_synth::dataset::MAX_IMAGE_PIXELS
        );
    }
    let intrinsics = Intrinsics::realsense_l515_960x540()
        .resized(args.width, args.height)
        .context("camera for --width/--height")?;
    let mut cfg = GenerateConfig::new(args.plants, args.views, args.seed);
    cfg.camera = args.camera;
    cfg.frame = args.frame;
    for (flag, range, field) in [
        (
            "--grid-lateral",
            &args.grid_lateral,
            &mut cfg.robot_path.lateral,
        ),
        (
            "--grid-height",
            &args.grid_height,
            &mut cfg.robot_path.height,
        ),
    ] {
        let Some(r) = range else { continue };
        if args.camera != CameraMode::Robot {
            anyhow::bail!("{flag} shapes the robot grid: it needs --camera robot");
        }
        if !(r.len() == 2 && r.iter().all(|v| v.is_finite()) && r[0] <= r[1]) {
            anyhow::bail!("{flag} {r:?}: expected MIN,MAX, two finite numbers with MIN <= MAX");
        }
        *field = [r[0], r[1]];
    }
    cfg.intrinsics = intrinsics;
    cfg.drop_rule = DropRule::for_image(args.width, args.height);
    cfg.background_plants = args.background_plants;
    cfg.test_plants = args
        .test_plants
        .unwrap_or_else(|| default_test_plants(args.plants));
    cfg.val_fraction = args.val_fraction;
    cfg.pcd = !args.no_pcd;
    cfg.render.shadows = args.shadows;
    cfg.overwrite = args.overwrite;
    // The settings' own checks, before the folder or the progress bar, in the flags' words.
    let total = cfg
        .validate()
        .and_then(|()| cfg.total_views())
        .map_err(|e| match e {
            motdetr_synth::dataset::SynthError::Config { field, message }
                if [
                    "plants",
                    "views",
                    "plants x views",
                    "test_plants",
                    "val_fraction",
                    "background_plants",
                ]
                .contains(&field) =>
            {
                let flags: Vec<String> = field.split(" x ").map(crate::field_flag).collect();
                anyhow::anyhow!("{}: {message}", flags.join(" x "))
            }
            e => e.into(),
        })?;
    // Checked here too, to name the flag (the writer's own refusal names its option).
    crate::refuse_non_empty_dataset_out(&args.out, args.overwrite)?;

    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(t) = args.threads {
        pool = pool.num_threads(t);
    }
    let pool = pool.build().context("thread pool")?;
    let bar = ProgressBar::new(total as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} views ({per_sec}, eta {eta})",
        )
        .expect("valid template"),
    );
    let result =
        pool.install(|| generate(&args.out, &cfg, &|done, _| bar.set_position(done as u64)));
    bar.finish_and_clear();
    let s = result.with_context(|| format!("generating into {}", args.out.display()))?;
    let splits: Vec<String> = s
        .manifest
        .splits
        .iter()
        .map(|(k, v)| format!("{} {v}", k.as_str()))
        .collect();
    println!(
        "generated {} ({})",
        args.out.display(),
        s.manifest.description.as_deref().unwrap_or("")
    );
    println!("  views:        {} ({})", s.views, splits.join(", "));
    println!("  plants:       {} ({} test)", args.plants, cfg.test_plants);
    println!(
        "  tomatoes:     {} on the plants, {} annotations ({:.1} per view)",
        s.tomatoes,
        s.annotations,
        s.annotations as f64 / s.views.max(1) as f64
    );
    println!(
        "  disk:         {:.1} MB ({:.2} MB per view)",
        s.bytes_on_disk as f64 / 1e6,
        s.bytes_on_disk as f64 / 1e6 / s.views.max(1) as f64
    );
    println!(
        "  time:         {:.1} s ({:.0} ms per view, {} threads)",
        s.seconds,
        1e3 * s.seconds / s.views.max(1) as f64,
        pool.current_num_threads()
    );
    Ok(())
}
