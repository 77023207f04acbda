//! `cargo xtask cocoeval --gt gt.json --dets detections.json [--table]`: the 12
//! numbers of pycocotools' `COCOeval(iouType="bbox").summarize()`.
//! `cargo xtask cocoeval --data DATASET --detections FILE [--split test]`: the same for a
//! per-view detections file on its dataset (`motdetr_eval::detection_accuracy`).
//!
//! Prints a JSON object named as the reference `expected.json` files (`AP`,
//! `AP50`, ..., `AR_large`; `-1` where there is no ground truth to measure), or
//! with `--table` the 12 lines pycocotools prints.

use std::path::PathBuf;

use anyhow::Context;
use motdetr_metrics::coco::{self, CocoDets, CocoGt, CocoStats};

#[derive(clap::Args)]
pub struct Args {
    /// COCO ground-truth JSON (images, annotations with bbox/area/iscrowd, categories).
    #[arg(long, requires = "dets", required_unless_present = "data")]
    pub gt: Option<PathBuf>,
    /// COCO results list: `[{"image_id", "category_id", "bbox", "score"}, ...]`.
    #[arg(long, requires = "gt")]
    pub dets: Option<PathBuf>,
    /// A dataset folder, scored with --detections instead of --gt / --dets.
    #[arg(long, requires = "detections", conflicts_with = "gt")]
    pub data: Option<PathBuf>,
    /// A per-view detections file of --data's views (docs/EVALUATION.md).
    #[arg(long, requires = "data")]
    pub detections: Option<PathBuf>,
    /// With --data: score only the file's views of this split.
    #[arg(long, value_enum, requires = "data")]
    pub split: Option<motdetr_data::Split>,
    /// Print pycocotools' 12-line summary instead of JSON.
    #[arg(long)]
    pub table: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let stats = match (&args.gt, &args.dets, &args.data, &args.detections) {
        (Some(gt), Some(dets), _, _) => coco::evaluate(
            &CocoGt::from_json_file(gt)?,
            &CocoDets::from_json_file(dets)?,
        )?,
        (_, _, Some(data), Some(detections)) => {
            let dataset = motdetr_data::Dataset::open(data)
                .with_context(|| format!("--data {}", data.display()))?;
            let file = motdetr_eval::ViewDetections::read(detections)?;
            motdetr_eval::detection_accuracy(&dataset, &file, args.split)?
        }
        _ => anyhow::bail!("give --gt and --dets, or --data and --detections"),
    };
    println!("{}", render(&stats, args.table)?);
    Ok(())
}

/// The text `run` prints.
fn render(stats: &CocoStats, table: bool) -> anyhow::Result<String> {
    if table {
        Ok(stats.summary_table())
    } else {
        serde_json::to_string_pretty(stats).context("serialising the stats")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_has_the_twelve_reference_names_in_order() {
        let stats = CocoStats::from_array(std::array::from_fn(|i| i as f64 / 10.0));
        let text = render(&stats, false).unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        let obj = v.as_object().unwrap();
        assert_eq!(obj.len(), 12);
        let mut last = 0;
        for (i, name) in CocoStats::NAMES.iter().enumerate() {
            assert_eq!(obj[*name].as_f64(), Some(i as f64 / 10.0));
            let at = text.find(&format!("\"{name}\"")).unwrap();
            assert!(at >= last, "{name} out of order");
            last = at;
        }
        assert!(
            render(&stats, true)
                .unwrap()
                .starts_with(" Average Precision  (AP) @[ IoU=0.50:0.95 |")
        );
    }
}
