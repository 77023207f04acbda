//! `cargo xtask locate`: recomputes the 3D position of every detection of a per-view
//! detections file from the dataset's depth, with a chosen reducer
//! ([`motdetr_geometry::detection_position`]).
//!
//! A detector writes each position as it sees fit (`eval --model` uses the authors' mean of
//! the points in the box's central half); this puts the positions of any file, a model's or
//! another detector's, on one rule, so trackers can be compared on the rule alone. The
//! mean is pulled far back by background points that leak into the box of a tomato at a
//! leaf's edge or behind a box that is a little off; the median stays on the fruit while
//! more than half the points are on it. Both give a point on the visible surface (evaluate
//! with `--centre-shift 1` to move it to the centre). `sphere` fits a fruit-sized sphere to
//! the points of the whole box ([`motdetr_geometry::detection_sphere`]) and writes its
//! centre; where no sphere fits (a few points, a fruit mostly hidden), the median moved one
//! box radius along the viewing ray, so every position of the file is a centre estimate
//! (evaluate with `--centre-shift 0`). Boxes, scores and embeddings are copied unchanged,
//! unless `--refine-boxes` first tightens every box to the fruit the depth shows in it
//! ([`motdetr_geometry::depth_refined_box`]; `eval --boxes depth` does the same).
//!
//! ```text
//! cargo xtask locate --detections F --data DATASET --reducer median|mean|sphere --out F2 [--label L]
//!     [--refine-boxes [--box-radius-factor 1.25] [--box-window-growth 1.1] [--box-min-iou 0.3]]
//! ```

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{Context, bail};
use motdetr_data::Dataset;
use motdetr_data::ViewRecord;
use motdetr_geometry::{
    BoxXywh, DepthBoxRefine, OrganisedCloud, PositionReducer, SphereFit, depth_refined_box,
    detection_position, detection_sphere, towards_centre,
};
use motdetr_track::nalgebra::Point3;

use crate::eval::view_detections::{Input, ViewDetection, ViewDetections};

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

/// How [`locate`] computes a position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Locator {
    /// A point of the box's central half (on the visible surface).
    Surface(PositionReducer),
    /// The centre of a sphere fitted to the box, else the median moved to the centre.
    Sphere(SphereFit),
}

/// What [`locate`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LocateCounts {
    pub detections: usize,
    /// Detections given a position.
    pub located: usize,
    /// Of those, sphere centres (`Locator::Sphere` only).
    pub spheres: usize,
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

/// `set` with each view's detections replaced by `f(view, world cloud, camera centre,
/// detections)`: the loop that `locate` and `refine_boxes` share. A view the dataset lacks,
/// or one without depth, is an error naming it.
fn map_views(
    set: &ViewDetections,
    dataset: &Dataset,
    what: &str,
    mut f: impl FnMut(&ViewRecord, &OrganisedCloud, Point3<f64>, &[ViewDetection]) -> Vec<ViewDetection>,
) -> anyhow::Result<ViewDetections> {
    let file = set
        .source
        .as_ref()
        .map_or_else(|| "detections".to_string(), |p| p.display().to_string());
    let mut views = BTreeMap::new();
    for (name, dets) in &set.views {
        let index = dataset.index_of(name).with_context(|| {
            format!(
                "{file}: view `{name}` is not in {}",
                dataset.dir().display()
            )
        })?;
        let view = dataset
            .view(index)
            .with_context(|| format!("{}: view `{name}`", dataset.dir().display()))?;
        let Some(cloud) = view.cloud_camera().map(|c| c.to_world(&view.pose)) else {
            bail!(
                "{}: view `{name}` has no depth, so its detections cannot be {what}",
                dataset.dir().display()
            );
        };
        views.insert(name.clone(), f(&view, &cloud, view.pose.centre(), dets));
    }
    Ok(ViewDetections {
        model: set.model.clone(),
        input: set.input,
        dataset: set.dataset.clone(),
        views,
        source: None,
    })
}

/// `set` with every position recomputed from `dataset`'s depth by `locator` (`None` where
/// the box's central half holds no valid point, as the detector does).
pub fn locate(
    set: &ViewDetections,
    dataset: &Dataset,
    locator: Locator,
) -> anyhow::Result<(ViewDetections, LocateCounts)> {
    let mut counts = LocateCounts::default();
    let out = map_views(set, dataset, "located", |view, cloud, camera, dets| {
        dets.iter()
            .map(|d| {
                let [x, y, w, h] = d.bbox;
                let bbox = BoxXywh::new(x, y, w, h);
                let mut d = d.clone();
                d.position = match locator {
                    Locator::Surface(reducer) => detection_position(cloud, bbox, reducer),
                    Locator::Sphere(fit) => {
                        // The median surface point gives the distance for the box's
                        // radius range, and the fallback.
                        let fx = view.intrinsics.fx();
                        detection_position(cloud, bbox, PositionReducer::Median).map(|p| {
                            let surface = Point3::from(p);
                            let fit = fit.for_box(bbox, (surface - camera).norm(), fx);
                            match detection_sphere(cloud, bbox, &fit, Some(&camera)) {
                                Some(s) => {
                                    counts.spheres += 1;
                                    s.centre.coords.into()
                                }
                                None => {
                                    towards_centre(surface, camera, bbox, fx, 1.0).coords.into()
                                }
                            }
                        })
                    }
                };
                counts.detections += 1;
                counts.located += usize::from(d.position.is_some());
                d
            })
            .collect()
    })?;
    Ok((out, counts))
}

/// `set` with every box tightened to the fruit the depth shows in it
/// ([`motdetr_geometry::depth_refined_box`]; a box it cannot refine is kept), and the number
/// of boxes changed. Positions, scores and embeddings are copied: the positions belong to
/// the old boxes, so [`locate`] them again.
pub fn refine_boxes(
    set: &ViewDetections,
    dataset: &Dataset,
    settings: &DepthBoxRefine,
) -> anyhow::Result<(ViewDetections, usize)> {
    let mut refined = 0;
    let out = map_views(set, dataset, "refined", |view, cloud, camera, dets| {
        let fx = view.intrinsics.fx();
        dets.iter()
            .map(|d| {
                let [x, y, w, h] = d.bbox;
                let mut d = d.clone();
                if let Some(b) =
                    depth_refined_box(cloud, BoxXywh::new(x, y, w, h), camera, fx, settings)
                {
                    d.bbox = [b.x, b.y, b.w, b.h];
                    refined += 1;
                }
                d
            })
            .collect()
    })?;
    Ok((out, refined))
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let set = ViewDetections::read(&args.detections)?;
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
            let ok = |v: f64| v.is_finite() && v > 0.0;
            if !(ok(fit.min_radius) && ok(fit.inlier_tolerance) && fit.max_radius > fit.min_radius)
            {
                bail!(
                    "--sphere-min-radius {} / --sphere-max-radius {} / --sphere-tolerance {}: \
                     radii and tolerance must be finite and > 0, the largest radius above the smallest",
                    fit.min_radius,
                    fit.max_radius,
                    fit.inlier_tolerance
                );
            }
            Locator::Sphere(fit)
        }
    };
    let box_settings = args.box_refine.settings()?;
    crate::gt_detections::refuse_existing(&args.out, args.overwrite)?;
    let (refined, boxes_changed) = if args.refine_boxes {
        let (mut r, n) = refine_boxes(&set, &dataset, &box_settings)?;
        r.source = set.source.clone();
        (Some(r), n)
    } else {
        (None, 0)
    };
    let (mut out, counts) = locate(refined.as_ref().unwrap_or(&set), &dataset, locator)?;
    out.model = args
        .label
        .clone()
        .unwrap_or_else(|| format!("{}-{}", set.model, args.reducer.name()));
    out.write(&args.out)?;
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
