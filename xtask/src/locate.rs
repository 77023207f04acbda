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
//! (evaluate with `--centre-shift 0`). Boxes, scores and embeddings are copied unchanged.
//!
//! ```text
//! cargo xtask locate --detections F --data DATASET --reducer median|mean|sphere --out F2 [--label L]
//! ```

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{Context, bail};
use motdetr_data::Dataset;
use motdetr_geometry::{
    BoxXywh, PositionReducer, SphereFit, detection_position, detection_sphere, towards_centre,
};
use motdetr_track::nalgebra::Point3;

use crate::eval::view_detections::{Input, ViewDetections};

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
    /// Detections file to write (atomically).
    #[arg(long)]
    pub out: PathBuf,
    /// Label of the new file's rows [default: the file's label, `-` and the reducer], so
    /// that both files can be evaluated side by side.
    #[arg(long)]
    pub label: Option<String>,
}

/// `set` with every position recomputed from `dataset`'s depth by `locator` (`None` where
/// the box's central half holds no valid point, as the detector does).
pub fn locate(
    set: &ViewDetections,
    dataset: &Dataset,
    locator: Locator,
) -> anyhow::Result<(ViewDetections, LocateCounts)> {
    let mut counts = LocateCounts::default();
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
                "{}: view `{name}` has no depth, so its detections cannot be located",
                dataset.dir().display()
            );
        };
        let camera = view.pose.centre();
        let located = dets
            .iter()
            .map(|d| {
                let [x, y, w, h] = d.bbox;
                let bbox = BoxXywh::new(x, y, w, h);
                let mut d = d.clone();
                d.position = match locator {
                    Locator::Surface(reducer) => detection_position(&cloud, bbox, reducer),
                    Locator::Sphere(fit) => {
                        // The median surface point gives the distance for the box's
                        // radius range, and the fallback.
                        let fx = view.intrinsics.fx();
                        detection_position(&cloud, bbox, PositionReducer::Median).map(|p| {
                            let surface = Point3::from(p);
                            let fit = fit.for_box(bbox, (surface - camera).norm(), fx);
                            match detection_sphere(&cloud, bbox, &fit, Some(&camera)) {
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
            .collect();
        views.insert(name.clone(), located);
    }
    let out = ViewDetections {
        model: set.model.clone(),
        input: set.input,
        dataset: set.dataset.clone(),
        views,
        source: None,
    };
    Ok((out, counts))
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
    let (mut out, counts) = locate(&set, &dataset, locator)?;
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
    println!(
        "wrote {}: {} views, {} detections, {} with a position ({how})",
        args.out.display(),
        out.views.len(),
        counts.detections,
        counts.located,
    );
    Ok(())
}
