//! `cargo xtask locate`: recomputes the 3D position of every detection of a per-view
//! detections file from the dataset's depth, with a chosen rule (`motdetr_eval::locate`:
//! `mean` is the authors', `median` resists leaves and background in the box, `sphere`
//! writes fitted centres), so trackers can be compared on the rule alone. Boxes, scores and
//! embeddings are copied unchanged, unless `--refine-boxes` first tightens every box to the
//! fruit the depth shows in it (`eval --boxes depth` does the same).
//!
//! ```text
//! cargo xtask locate --detections F --data DATASET --reducer median|mean|sphere --out F2 [--label L]
//!     [--refine-boxes [--box-radius-factor 1.25] [--box-window-growth 1.1] [--box-min-iou 0.3]]
//! ```

use std::path::PathBuf;

use anyhow::{Context, bail};
use motdetr_data::Dataset;
use motdetr_eval::locate::{Locator, locate, refine_boxes};
use motdetr_eval::{Input, ViewDetections};
use motdetr_geometry::{DepthBoxRefine, PositionReducer, SphereFit};

use crate::eval::cli_error;

/// `--reducer`: how the points of the box's central half become one position.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ReducerChoice {
    /// Arithmetic mean per axis (the authors' rule).
    Mean,
    /// Median per axis.
    Median,
    /// The centre of a fruit-sized sphere fitted to the whole box (see the module docs).
    Sphere,
}

impl ReducerChoice {
    fn name(self) -> &'static str {
        match self {
            Self::Mean => "mean",
            Self::Median => "median",
            Self::Sphere => "sphere",
        }
    }
}

/// The settings of the depth box refinement (`locate --refine-boxes`, `eval --boxes depth`).
#[derive(clap::Args, Debug, Clone)]
pub struct BoxRefineArgs {
    /// Depth box refinement: a pixel is the fruit's when its point lies within this many
    /// box-implied radii of the fruit's estimated centre.
    #[arg(long, default_value_t = DepthBoxRefine::default().radius_factor)]
    pub box_radius_factor: f64,
    /// Depth box refinement: the search window is the box grown by this factor.
    #[arg(long, default_value_t = DepthBoxRefine::default().window_growth)]
    pub box_window_growth: f64,
    /// Depth box refinement: a new box is kept only when its IoU with the detector's box
    /// is at least this.
    #[arg(long, default_value_t = DepthBoxRefine::default().min_iou)]
    pub box_min_iou: f64,
}

impl BoxRefineArgs {
    /// The settings, or an error naming the flag of the bad value.
    pub fn settings(&self) -> anyhow::Result<DepthBoxRefine> {
        let s = DepthBoxRefine {
            radius_factor: self.box_radius_factor,
            window_growth: self.box_window_growth,
            min_iou: self.box_min_iou,
            ..DepthBoxRefine::default()
        };
        if let Err((field, why)) = s.validate() {
            let flag = match field {
                "radius_factor" => "--box-radius-factor",
                "window_growth" => "--box-window-growth",
                "min_iou" => "--box-min-iou",
                other => other,
            };
            bail!("{flag}: {why}");
        }
        Ok(s)
    }
}

#[derive(clap::Args)]
pub struct Args {
    /// Per-view detections file (JSON, docs/EVALUATION.md).
    #[arg(long)]
    pub detections: PathBuf,
    /// The dataset the file's views come from (depth and camera poses).
    #[arg(long)]
    pub data: PathBuf,
    #[arg(long, value_enum, default_value = "median")]
    pub reducer: ReducerChoice,
    /// sphere: smallest and largest fruit radius (m).
    #[arg(long, default_value_t = SphereFit::default().min_radius)]
    pub sphere_min_radius: f64,
    #[arg(long, default_value_t = SphereFit::default().max_radius)]
    pub sphere_max_radius: f64,
    /// sphere: largest distance (m) of an inlier from the sphere (about the depth noise).
    #[arg(long, default_value_t = SphereFit::default().inlier_tolerance)]
    pub sphere_tolerance: f64,
    /// First tighten every box to the fruit the depth shows in it
    /// (`motdetr_geometry::depth_refined_box`), then compute the positions from the new boxes.
    #[arg(long)]
    pub refine_boxes: bool,
    #[command(flatten)]
    pub box_refine: BoxRefineArgs,
    /// Detections file to write (atomically); an existing file only with --overwrite.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace an existing --out file.
    #[arg(long)]
    pub overwrite: bool,
    /// Label of the new file's rows [default: the file's label, `-` and the reducer], so
    /// that both files can be evaluated side by side.
    #[arg(long)]
    pub label: Option<String>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let set = ViewDetections::read(&args.detections).map_err(cli_error)?;
    if set.input != Input::ThreeD {
        eprintln!(
            "note: {} is a 2D model's file; its rows do not use positions, but the maps do",
            args.detections.display()
        );
    }
    let dataset = Dataset::open(&args.data)
        .with_context(|| format!("opening dataset {}", args.data.display()))?;
    let locator = match args.reducer {
        ReducerChoice::Mean => Locator::Surface(PositionReducer::Mean),
        ReducerChoice::Median => Locator::Surface(PositionReducer::Median),
        ReducerChoice::Sphere => {
            let fit = SphereFit {
                min_radius: args.sphere_min_radius,
                max_radius: args.sphere_max_radius,
                inlier_tolerance: args.sphere_tolerance,
                ..SphereFit::default()
            };
            if let Err((field, why)) = fit.validate() {
                let flag = match field {
                    "min_radius" => "--sphere-min-radius",
                    "max_radius" => "--sphere-max-radius",
                    "inlier_tolerance" => "--sphere-tolerance",
                    other => other,
                };
                bail!("{flag}: {why}");
            }
            Locator::Sphere(fit)
        }
    };
    let box_settings = args.box_refine.settings()?;
    crate::gt_detections::refuse_existing(&args.out, args.overwrite)?;
    let (refined, boxes_changed) = if args.refine_boxes {
        let (r, n) = refine_boxes(&set, &dataset, &box_settings).map_err(cli_error)?;
        (Some(r), n)
    } else {
        (None, 0)
    };
    let (mut out, counts) =
        locate(refined.as_ref().unwrap_or(&set), &dataset, locator).map_err(cli_error)?;
    out.model = args
        .label
        .clone()
        .unwrap_or_else(|| format!("{}-{}", set.model, args.reducer.name()));
    out.write(&args.out).map_err(cli_error)?;
    let how = match locator {
        Locator::Surface(_) => format!("the {} of the box's central half", args.reducer.name()),
        Locator::Sphere(_) => format!(
            "{} sphere centres, the others the median moved to the centre",
            counts.spheres
        ),
    };
    let boxes = if args.refine_boxes {
        format!("; {boxes_changed} boxes refined from the depth")
    } else {
        String::new()
    };
    println!(
        "wrote {}: {} views, {} detections, {} with a position ({how}){boxes}",
        args.out.display(),
        out.views.len(),
        counts.detections,
        counts.located,
    );
    Ok(())
}
