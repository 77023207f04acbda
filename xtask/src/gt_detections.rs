//! `cargo xtask gt-detections`: a per-view detections file made from a dataset's ground
//! truth, the oracle detector of tracking studies. Evaluated like any detector's file
//! (`cargo xtask eval --detections`), it separates the trackers' errors from the
//! detector's: every box is a true tomato box (score 1), every position its true 3D centre
//! (`center_3d`, null where the annotation has none), and every embedding the one-hot code
//! of its identity, so MOT-DETR's appearance association is perfect by construction and
//! its row scores HOTA 100. The baselines ignore the embedding: their rows are what
//! SORT's boxes and the 3D-position filter can do with perfect detections.
//!
//! ```text
//! cargo xtask gt-detections --data TEST_DATASET --out gt.json [--label gt] [--input 3d]
//! ```

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{Context, bail};
use motdetr_data::{Dataset, TOMATO_CATEGORY_ID};

use crate::eval::view_detections::{Input, ViewDetection, ViewDetections};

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
}

/// The ground truth of every view of `dataset` as detections (see the module docs).
pub fn gt_detections(
    dataset: &Dataset,
    label: &str,
    input: Input,
) -> anyhow::Result<ViewDetections> {
    // One-hot codes need the number of identities first; identities are (seq, track_id),
    // numbered in sorted order so the file does not depend on the annotation order.
    let tomato = |a: &&motdetr_data::CocoAnnotation| {
        a.category_id == TOMATO_CATEGORY_ID && a.bbox[2] > 0.0 && a.bbox[3] > 0.0
    };
    let mut ids = BTreeMap::new();
    for i in 0..dataset.len() {
        for a in dataset.annotations(i).filter(tomato) {
            ids.insert((a.seq.to_string(), a.track_id), 0usize);
        }
    }
    if ids.is_empty() {
        bail!("{}: no tomato annotations", dataset.dir().display());
    }
    for (k, v) in ids.values_mut().enumerate() {
        *v = k;
    }
    let mut views = BTreeMap::new();
    for i in 0..dataset.len() {
        let dets = dataset
            .annotations(i)
            .filter(tomato)
            .map(|a| {
                let mut embedding = vec![0.0f32; ids.len()];
                embedding[ids[&(a.seq.to_string(), a.track_id)]] = 1.0;
                ViewDetection {
                    bbox: a.bbox,
                    score: 1.0,
                    embedding,
                    position: a.center_3d,
                }
            })
            .collect();
        views.insert(dataset.name(i), dets);
    }
    Ok(ViewDetections {
        model: label.to_string(),
        input,
        dataset: dataset.dir().display().to_string(),
        views,
        source: None,
    })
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
    let set = gt_detections(&dataset, &args.label, input)?;
    let boxes: usize = set.views.values().map(Vec::len).sum();
    set.write(&args.out)?;
    println!(
        "wrote {}: {} views, {boxes} ground-truth boxes",
        args.out.display(),
        set.views.len()
    );
    Ok(())
}
