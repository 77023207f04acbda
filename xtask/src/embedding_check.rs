//! `cargo xtask embedding-check`: how well a detector's re-ID embeddings separate the
//! tomatoes of one plant, measured the way MOT-DETR's tracker uses them (cosine distance
//! against a gate). Detections are matched to the ground truth of their view (greedily by
//! score, IoU >= 0.5); every pair of matched detections of one identity namespace (plant /
//! sequence) is then "same identity" or "different identity", and the table gives, per
//! gate, the share of each kind the gate admits. A good gate admits nearly all same pairs
//! and few different ones; the paper's 0.8 assumes embeddings that are trained to the end.
//!
//! ```text
//! cargo xtask embedding-check --detections det.json --data DATASET [--gates 0.1,0.2,0.3,0.5,0.8]
//! ```
//! The measure itself is `motdetr_eval::embedding` (pairs per namespace, nearest identity
//! by appearance and by 3D position); this prints it as a table or JSON.

use std::path::PathBuf;

use anyhow::Context;
use motdetr_data::Dataset;
use motdetr_eval::ViewDetections;
use motdetr_eval::embedding::check;

use crate::eval::cli_error;

#[derive(clap::Args)]
pub struct Args {
    /// Per-view detections file (as for `eval --detections`).
    #[arg(long)]
    pub detections: PathBuf,
    /// The dataset the detections were made on (ground truth boxes and identities).
    #[arg(long)]
    pub data: PathBuf,
    /// Cosine-distance gates to report, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "0.1,0.2,0.3,0.5,0.8")]
    pub gates: Vec<f64>,
    /// Smallest IoU at which a detection matches a ground-truth box.
    #[arg(long, default_value_t = 0.5)]
    pub min_iou: f64,
    /// Print JSON instead of the table.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let set = ViewDetections::read(&args.detections).map_err(cli_error)?;
    let dataset = Dataset::open(&args.data)
        .with_context(|| format!("opening dataset {}", args.data.display()))?;
    let r = check(&set, &dataset, &args.gates, args.min_iou).map_err(cli_error)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
        return Ok(());
    }
    println!(
        "{}: {} of {} detections matched (IoU >= {}); {} same-identity and {} \
         different-identity pairs",
        args.detections.display(),
        r.matched,
        r.detections,
        args.min_iou,
        r.same_pairs,
        r.different_pairs
    );
    let q = |v: [f64; 3]| format!("{:.3} / {:.3} / {:.3}", v[0], v[1], v[2]);
    println!(
        "cosine distance quartiles, same identity:      {}",
        q(r.same_quartiles)
    );
    println!(
        "cosine distance quartiles, different identity: {}",
        q(r.different_quartiles)
    );
    println!("\n| gate | same pairs admitted | different pairs admitted |\n|---:|---:|---:|");
    for (g, s, d) in &r.gates {
        println!("| {g} | {:.1} % | {:.1} % |", 100.0 * s, 100.0 * d);
    }
    let n = &r.nearest;
    println!(
        "\nnearest identity (each detection against its plant's identities, {:.1} on average; \
         own identity without the detection itself):\n  appearance (cosine) {:.1} % of {} \
         detections, 3D position {:.1} % of {}",
        n.mean_candidates,
        100.0 * n.appearance_top1,
        n.queries,
        100.0 * n.position_top1,
        n.position_queries
    );
    Ok(())
}
