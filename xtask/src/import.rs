//! `cargo xtask import`: the authors' real-data folder into a dataset folder.
//!
//! ```text
//! cargo xtask import --from DIR --out DATASET [--annotations FILE] [--intrinsics FILE]
//!                    [--frame robot-base|plant] [--test-plants T] [--val-fraction F]
//!                    [--seed S] [--overwrite]
//! ```
//! The layout read and every rule are `motdetr_data::import`'s (crates/data/README.md,
//! "Importing real data"); this command only parses the arguments and reports.

use std::path::PathBuf;

use anyhow::{Context, bail};
use motdetr_data::{FrameKind, ImportOptions, PcdLayout, WorldFrame, import_authors_layout};
use motdetr_geometry::Intrinsics;

#[derive(clap::Args)]
pub struct Args {
    /// The authors' folder: a COCO file with `seq` / `track_id`, one PCD per image.
    #[arg(long)]
    pub from: PathBuf,
    /// Output dataset folder (created; must be empty unless --overwrite; never --from or a
    /// folder holding it).
    #[arg(long)]
    pub out: PathBuf,
    /// The COCO file, relative to --from.
    #[arg(long, default_value = motdetr_data::import::AUTHORS_ANNOTATIONS)]
    pub annotations: PathBuf,
    /// Camera intrinsics JSON (`{"fx", "fy", "cx", "cy", "width", "height"}`); default:
    /// --from's intrinsics.json, else the RealSense L515 960 x 540 preset for 960 x 540
    /// images.
    #[arg(long)]
    pub intrinsics: Option<PathBuf>,
    /// The frame of the VIEWPOINT poses (recorded with its workspace limits).
    #[arg(long, value_enum, default_value = "robot-base")]
    pub frame: FrameKind,
    /// Whole test plants (when the images carry no `split`).
    #[arg(long, default_value_t = 0)]
    pub test_plants: usize,
    /// Share of each other plant's views that go to val (the paper's real data: 0.15).
    #[arg(long, default_value_t = motdetr_data::split::REAL_VAL_FRACTION)]
    pub val_fraction: f64,
    /// Seed of the split.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Replace --out when it is an earlier dataset (it holds dataset.json); any other
    /// non-empty folder is refused, so that nothing else is lost.
    #[arg(long)]
    pub overwrite: bool,
    /// How the PCDs map to image pixels; default: detected once for the whole folder.
    #[arg(long, value_enum)]
    pub pcd_layout: Option<PcdLayout>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    // Checked here too, to name the flag (the library's refusal names its option).
    crate::refuse_non_empty_dataset_out(&args.out, args.overwrite)?;
    if !(0.0..=1.0).contains(&args.val_fraction) {
        bail!("--val-fraction {} must be in [0, 1]", args.val_fraction);
    }
    let intrinsics = match &args.intrinsics {
        Some(path) => {
            let text =
                std::fs::read(path).with_context(|| format!("--intrinsics {}", path.display()))?;
            Some(
                serde_json::from_slice::<Intrinsics>(&text)
                    .with_context(|| format!("--intrinsics {}", path.display()))?,
            )
        }
        None => None,
    };
    let options = ImportOptions {
        annotations: args.annotations.clone(),
        intrinsics,
        world_frame: WorldFrame::standard(args.frame),
        test_plants: args.test_plants,
        val_fraction: args.val_fraction,
        seed: args.seed,
        overwrite: args.overwrite,
        name: args
            .out
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "imported".into()),
        pcd_layout: args.pcd_layout,
    };
    let s = import_authors_layout(&args.from, &args.out, &options, &|_, _| {})
        .with_context(|| format!("importing {}", args.from.display()))?;
    let splits: Vec<String> = s
        .splits
        .iter()
        .map(|(k, v)| format!("{} {v}", k.as_str()))
        .collect();
    println!(
        "imported {} into {}",
        args.from.display(),
        args.out.display()
    );
    println!("  views:        {} ({})", s.views, splits.join(", "));
    println!(
        "  plants:       {} ({} sequences, {} tomatoes, {} annotations)",
        s.plants, s.sequences, s.tomatoes, s.annotations
    );
    if let Some(first) = s.skipped_without_sequence.first() {
        println!(
            "  left out:     {} images without tomatoes whose sequence is unknown (no `seq`, \
             no `plant`; first: {first}): give them a `seq` or `plant` field to keep them",
            s.skipped_without_sequence.len()
        );
    }
    if s.plants_from_sequences && args.test_plants > 0 {
        println!(
            "  warning:      no image has a `plant` field, so each sequence counted as a plant: \
             if one plant was captured in several sequences (distances), its other sequences \
             may be in train / val beside its test one; give the images `plant` (or `split`)"
        );
    }
    println!("  intrinsics:   {}", s.intrinsics_from);
    println!("  PCD layout:   {:?} ({})", s.pcd_layout, s.pcd_layout_from);
    println!(
        "  world frame:  {} ({:?})",
        options.world_frame.frame.as_str(),
        options.world_frame.limits
    );
    Ok(())
}
