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
//! Pairs are only formed within a namespace because the tracker only ever compares
//! tomatoes of one plant; the raw embeddings are L2-normalised first, as the tracker does.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{Context, bail};
use motdetr_data::{Dataset, TOMATO_CATEGORY_ID};
use motdetr_geometry::{BoxXywh, iou_xywh};
use serde::Serialize;

use crate::eval::view_detections::ViewDetections;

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

/// What [`check`] measured.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EmbeddingCheck {
    /// Detections matched to a ground-truth box.
    pub matched: usize,
    /// All detections in the views of the dataset.
    pub detections: usize,
    pub same_pairs: usize,
    pub different_pairs: usize,
    /// Cosine-distance quartiles (25, 50, 75 %) of same- and different-identity pairs.
    pub same_quartiles: [f64; 3],
    pub different_quartiles: [f64; 3],
    /// Per gate: (gate, share of same pairs admitted, share of different pairs admitted).
    pub gates: Vec<(f64, f64, f64)>,
}

/// Matches `set` to the ground truth of `dataset` and measures the pairs (module docs).
pub fn check(
    set: &ViewDetections,
    dataset: &Dataset,
    gates: &[f64],
    min_iou: f64,
) -> anyhow::Result<EmbeddingCheck> {
    // namespace -> (identity, unit embedding) of every matched detection
    let mut by_namespace: BTreeMap<String, Vec<(i64, Vec<f64>)>> = BTreeMap::new();
    let (mut matched, mut total) = (0, 0);
    for (view, dets) in &set.views {
        let Some(i) = dataset.index_of(view) else {
            bail!(
                "view `{view}` of the detections file is not in {}",
                dataset.dir().display()
            );
        };
        let truth: Vec<_> = dataset
            .annotations(i)
            .filter(|a| a.category_id == TOMATO_CATEGORY_ID && a.bbox[2] > 0.0 && a.bbox[3] > 0.0)
            .collect();
        let mut order: Vec<usize> = (0..dets.len()).collect();
        // Highest score first; ties keep file order (stable sort), so the result is fixed.
        order.sort_by(|&a, &b| dets[b].score.total_cmp(&dets[a].score));
        let mut taken = vec![false; truth.len()];
        total += dets.len();
        for k in order {
            let d = &dets[k];
            let b = BoxXywh::new(d.bbox[0], d.bbox[1], d.bbox[2], d.bbox[3]);
            let best = truth
                .iter()
                .enumerate()
                .filter(|(t, _)| !taken[*t])
                .map(|(t, a)| (t, iou_xywh(b, a.bbox_xywh())))
                .filter(|&(_, iou)| iou >= min_iou)
                .max_by(|x, y| x.1.total_cmp(&y.1));
            if let Some((t, _)) = best {
                taken[t] = true;
                matched += 1;
                let norm = d
                    .embedding
                    .iter()
                    .map(|&v| f64::from(v).powi(2))
                    .sum::<f64>()
                    .sqrt();
                let unit = d
                    .embedding
                    .iter()
                    .map(|&v| f64::from(v) / norm.max(1e-12))
                    .collect();
                by_namespace
                    .entry(truth[t].seq.to_string())
                    .or_default()
                    .push((truth[t].track_id, unit));
            }
        }
    }
    let (mut same, mut different) = (Vec::new(), Vec::new());
    for items in by_namespace.values() {
        for (a, (id_a, ea)) in items.iter().enumerate() {
            for (id_b, eb) in &items[a + 1..] {
                let cos: f64 = ea.iter().zip(eb).map(|(x, y)| x * y).sum();
                if id_a == id_b {
                    same.push(1.0 - cos);
                } else {
                    different.push(1.0 - cos);
                }
            }
        }
    }
    if same.is_empty() || different.is_empty() {
        bail!(
            "{}: {matched} of {total} detections match the ground truth of {}; too few for \
             same- and different-identity pairs",
            set.source
                .as_ref()
                .map_or(set.model.clone(), |p| p.display().to_string()),
            dataset.dir().display()
        );
    }
    same.sort_by(f64::total_cmp);
    different.sort_by(f64::total_cmp);
    let quartiles = |v: &[f64]| [0.25, 0.5, 0.75].map(|q| v[((v.len() - 1) as f64 * q) as usize]);
    let admitted = |v: &[f64], g: f64| v.partition_point(|&d| d <= g) as f64 / v.len() as f64;
    Ok(EmbeddingCheck {
        matched,
        detections: total,
        same_pairs: same.len(),
        different_pairs: different.len(),
        same_quartiles: quartiles(&same),
        different_quartiles: quartiles(&different),
        gates: gates
            .iter()
            .map(|&g| (g, admitted(&same, g), admitted(&different, g)))
            .collect(),
    })
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if let Some(g) = args.gates.iter().find(|g| !(g.is_finite() && **g > 0.0)) {
        bail!("--gates: {g} must be finite and > 0");
    }
    if !(args.min_iou > 0.0 && args.min_iou <= 1.0) {
        bail!("--min-iou {} must be in (0, 1]", args.min_iou);
    }
    let set = ViewDetections::read(&args.detections)?;
    let dataset = Dataset::open(&args.data)
        .with_context(|| format!("opening dataset {}", args.data.display()))?;
    let r = check(&set, &dataset, &args.gates, args.min_iou)?;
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
    Ok(())
}
