//! `cargo xtask gt-detections`: a per-view detections file made from a dataset's ground
//! truth, the oracle detector of tracking studies (`motdetr_eval::oracle`). Evaluated like any detector's file
//! (`cargo xtask eval --detections`), it separates the trackers' errors from the
//! detector's: every box is a true tomato box (score 1), every position its true 3D centre
//! (`center_3d`, null where the annotation has none), and every embedding the one-hot code
//! of its identity, so MOT-DETR's appearance association is perfect by construction and
//! its row scores HOTA 100. The baselines ignore the embedding: their rows are what
//! SORT's boxes and the 3D-position filter can do with perfect detections.
//!
//! ```text
//! cargo xtask gt-detections --data TEST_DATASET --out gt.json [--label gt] [--input 3d]
//!   [--network motdetr|fairmot]
//! ```

use std::path::PathBuf;

use anyhow::Context;
use motdetr_data::Dataset;
use motdetr_eval::{Input, Network, oracle_detections};

use crate::eval::cli_error;

#[derive(clap::Args)]
pub struct Args {
    /// Dataset folder (with `dataset.json`); every view is written.
    #[arg(long)]
    pub data: PathBuf,
    /// Detections file to write (atomically); an existing file only with --overwrite.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace an existing --out file.
    #[arg(long)]
    pub overwrite: bool,
    /// Label of the file's rows in the tables (`MOT-DETR-3D (<label>)`).
    #[arg(long, default_value = "gt")]
    pub label: String,
    /// Which MOT-DETR tracker the rows use: 3d (positions + appearance) or 2d.
    #[arg(long, default_value = "3d", value_parser = ["3d", "2d"])]
    pub input: String,
    /// Whose rows the file gets: `motdetr` (MOT-DETR's tracker and the baselines) or
    /// `fairmot` (one FairMOT row, tracked by JDE: its tracker on perfect detections).
    #[arg(long, default_value = "motdetr", value_parser = ["motdetr", "fairmot"])]
    pub network: String,
}

/// A detections file (`--out`) replaces an existing file only with `--overwrite`: it may be
/// another detector's output that took hours to compute.
pub fn refuse_existing(out: &std::path::Path, overwrite: bool) -> anyhow::Result<()> {
    if out.is_dir() {
        anyhow::bail!(
            "--out {} is a folder; expected a file to write",
            out.display()
        );
    }
    if out.exists() && !overwrite {
        anyhow::bail!(
            "--out {} already exists: nothing was written; pass --overwrite to replace it, or \
             choose another --out",
            out.display()
        );
    }
    Ok(())
}

pub fn run(args: Args) -> anyhow::Result<()> {
    refuse_existing(&args.out, args.overwrite)?;
    let dataset = Dataset::open(&args.data)
        .with_context(|| format!("opening dataset {}", args.data.display()))?;
    let input = if args.input == "2d" {
        Input::TwoD
    } else {
        Input::ThreeD
    };
    let mut set = oracle_detections(&dataset, &args.label, input).map_err(cli_error)?;
    if args.network == "fairmot" {
        set.network = Network::FairMot;
    }
    let boxes: usize = set.views.values().map(Vec::len).sum();
    set.write(&args.out).map_err(cli_error)?;
    println!(
        "wrote {}: {} views, {boxes} ground-truth boxes",
        args.out.display(),
        set.views.len()
    );
    Ok(())
}
