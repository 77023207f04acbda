//! `cargo xtask locate`: recomputes the 3D position of every detection of a per-view
//! detections file from the dataset's depth, with a chosen reducer
//! ([`motdetr_geometry::detection_position`]).
//!
//! A detector writes each position as it sees fit (`eval --model` uses the authors' mean of
//! the points in the box's central half); this puts the positions of any file, a model's or
//! another detector's, on one rule, so trackers can be compared on the rule alone. The
//! mean is pulled far back by background points that leak into the box of a tomato at a
//! leaf's edge or behind a box that is a little off; the median stays on the fruit while
//! more than half the points are on it. Boxes, scores and embeddings are copied unchanged.
//!
//! ```text
//! cargo xtask locate --detections F --data DATASET --reducer median --out F2 [--label L]
//! ```

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{Context, bail};
use motdetr_data::Dataset;
use motdetr_geometry::{BoxXywh, PositionReducer, detection_position};

use crate::eval::view_detections::{Input, ViewDetections};

/// `--reducer`: how the points of the box's central half become one position.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ReducerChoice {
    /// Arithmetic mean per axis (the authors' rule).
    Mean,
    /// Median per axis.
    Median,
}

impl ReducerChoice {
    pub fn to_geometry(self) -> PositionReducer {
        match self {
            Self::Mean => PositionReducer::Mean,
            Self::Median => PositionReducer::Median,
        }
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
    /// Detections file to write (atomically).
    #[arg(long)]
    pub out: PathBuf,
    /// Label of the new file's rows [default: the file's label, `-` and the reducer], so
    /// that both files can be evaluated side by side.
    #[arg(long)]
    pub label: Option<String>,
}

/// `set` with every position recomputed from `dataset`'s depth by `reducer` (`None` where
/// the box's central half holds no valid point, as the detector does).
pub fn locate(
    set: &ViewDetections,
    dataset: &Dataset,
    reducer: PositionReducer,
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
                "{}: view `{name}` has no depth, so its detections cannot be located",
                dataset.dir().display()
            );
        };
        let located = dets
            .iter()
            .map(|d| {
                let [x, y, w, h] = d.bbox;
                let mut d = d.clone();
                d.position = detection_position(&cloud, BoxXywh::new(x, y, w, h), reducer);
                d
            })
            .collect();
        views.insert(name.clone(), located);
    }
    Ok(ViewDetections {
        model: set.model.clone(),
        input: set.input,
        dataset: set.dataset.clone(),
        views,
        source: None,
    })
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
    let reducer = args.reducer.to_geometry();
    let mut out = locate(&set, &dataset, reducer)?;
    out.model = args.label.clone().unwrap_or_else(|| {
        let r = match args.reducer {
            ReducerChoice::Mean => "mean",
            ReducerChoice::Median => "median",
        };
        format!("{}-{r}", set.model)
    });
    let (mut total, mut located) = (0usize, 0usize);
    for d in out.views.values().flatten() {
        total += 1;
        located += usize::from(d.position.is_some());
    }
    out.write(&args.out)?;
    println!(
        "wrote {}: {} views, {total} detections, {located} with a position ({:?} of the box's central half)",
        args.out.display(),
        out.views.len(),
        reducer
    );
    Ok(())
}
