//! What an evaluation runs: the dataset and the sequence draws, the detection sets, and the
//! settings every table row shares. `eval.json` records every field but the detections.

use crate::{EvalError, Locator, Preparation, TrackerSettings, ViewDetections};
use motdetr_geometry::{DepthBoxRefine, PositionReducer, SphereFit};
use serde::Serialize;
use std::path::PathBuf;

/// Which experiments to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum ExperimentChoice {
    RealSort,
    RealRandom,
    SyntheticRandom,
    /// Every experiment the dataset has test views for (the others are skipped with a
    /// warning: a real and a synthetic test set are usually separate folders).
    All,
}

/// Where the trackers' 3D positions come from: the detections as they are, or recomputed
/// from the dataset's depth for every set (see [`crate::locate`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Positions {
    /// The detections' own positions.
    File,
    /// The mean of the box's central half (the authors' rule; the visible surface).
    Mean,
    /// The median of the box's central half (resists leaves and background in the box).
    Median,
    /// Fitted sphere centres (use with a centre shift of 0).
    Sphere,
}

impl Positions {
    /// `file`, `mean`, `median`, `sphere` (as in `eval.json`).
    pub fn name(self) -> &'static str {
        match self {
            Self::File => "file",
            Self::Mean => "mean",
            Self::Median => "median",
            Self::Sphere => "sphere",
        }
    }

    /// The rule that recomputes positions, `None` for [`Positions::File`].
    pub fn locator(self) -> Option<Locator> {
        match self {
            Self::File => None,
            Self::Mean => Some(Locator::Surface(PositionReducer::Mean)),
            Self::Median => Some(Locator::Surface(PositionReducer::Median)),
            Self::Sphere => Some(Locator::Sphere(SphereFit::default())),
        }
    }
}

/// Everything [`crate::evaluate`] needs. [`Options::new`] gives the paper's settings.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Options {
    /// Test dataset folder (with `dataset.json`): views, ground truth, camera poses.
    pub data: PathBuf,
    pub experiment: ExperimentChoice,
    /// Repetitions (independent draws of the sequences); the paper uses 5. Letter groups
    /// need at least 2.
    pub reps: usize,
    /// Views per sequence; the paper uses 100.
    pub len: usize,
    /// Seed of the sequence draws and the pose noise.
    pub seed: u64,
    /// Camera-pose noise levels `T_noise` (rad and m), each > 0: the Table 6 study.
    pub pose_noise: Vec<f64>,
    /// Largest distance (m) at which a map object can match a true tomato centre.
    pub match_radius: f64,
    /// Detections scoring below this are dropped before tracking, for every row alike; 0
    /// keeps every detection (the paper's rule). In `[0, 1)`.
    pub min_score: f64,
    /// Gates, hybrid weight and 3D filter of the trackers, flattened into `eval.json`.
    #[serde(flatten)]
    pub tracker: TrackerSettings,
    /// Box radii from the fruit's surface towards its centre, in `[0, 3]` (about 1 reaches
    /// the centre); 0 keeps the positions.
    pub centre_shift: f64,
    /// Detections a map object needs to count in the map columns (1 keeps every object).
    pub map_min_hits: u32,
    /// The detections' positions, or recomputed from the depth.
    pub positions: Positions,
    /// The settings of the depth box refinement of every 3D set (a 2D set's boxes stay its
    /// own: its row stands for a system without depth); `None` keeps the boxes.
    pub box_refine: Option<DepthBoxRefine>,
    /// The detection sets: one MOT-DETR row each, and the baselines on the first 3D set.
    #[serde(skip)]
    pub detections: Vec<ViewDetections>,
    /// For some `pose_noise` levels, the same sets (same order) detected by the network from
    /// noisy camera poses; those levels use them as they are, the others move the clean
    /// detections' positions ([`crate::noise`]).
    #[serde(skip)]
    pub noisy_detections: Vec<(f64, Vec<ViewDetections>)>,
}

impl Options {
    /// The paper's settings on `data`: every experiment, 5 repetitions of 100 views, seed 0,
    /// no pose noise, a 5 cm map match radius, every detection kept, the track crate's
    /// tracker defaults, the detections' own boxes and positions.
    pub fn new(data: impl Into<PathBuf>, detections: Vec<ViewDetections>) -> Self {
        Self {
            data: data.into(),
            experiment: ExperimentChoice::All,
            reps: 5,
            len: 100,
            seed: 0,
            pose_noise: Vec::new(),
            match_radius: 0.05,
            min_score: 0.0,
            tracker: TrackerSettings::default(),
            centre_shift: 0.0,
            map_min_hits: 1,
            positions: Positions::File,
            box_refine: None,
            detections,
            noisy_detections: Vec::new(),
        }
    }

    /// The settings only (no detection sets): what `eval.json` records.
    pub fn settings(&self) -> Options {
        Options {
            detections: Vec::new(),
            noisy_detections: Vec::new(),
            data: self.data.clone(),
            pose_noise: self.pose_noise.clone(),
            ..*self
        }
    }

    /// Checks every setting; the error names the field. The detection sets themselves are
    /// checked by [`crate::evaluate`] (against the dataset's views).
    pub fn check(&self) -> Result<(), EvalError> {
        let bad = |field: &'static str, message: String| EvalError::option(field, message);
        if self.reps == 0 {
            return Err(bad("reps", "must be at least 1".into()));
        }
        if self.len == 0 {
            return Err(bad("len", "must be at least 1".into()));
        }
        if !(self.match_radius.is_finite() && self.match_radius > 0.0) {
            return Err(bad(
                "match_radius",
                format!("{} must be finite and > 0", self.match_radius),
            ));
        }
        let t = &self.tracker;
        for (field, v) in [
            ("tracker.cosine_gate", t.cosine_gate),
            ("tracker.hybrid_cosine_gate", t.hybrid_cosine_gate),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(
                    field,
                    format!("{v} must be finite and > 0 (cosine distances lie in [0, 2])"),
                ));
            }
        }
        if !(t.hybrid_weight.is_finite() && (0.0..=1.0).contains(&t.hybrid_weight)) {
            return Err(bad(
                "tracker.hybrid_weight",
                format!("{} must be in [0, 1]", t.hybrid_weight),
            ));
        }
        for (field, v) in [
            ("tracker.filter.initial_variance", t.filter.initial_variance),
            (
                "tracker.filter.measurement_variance",
                t.filter.measurement_variance,
            ),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(field, format!("{v} must be finite and > 0 (m^2)")));
            }
        }
        if !(t.filter.process_variance.is_finite() && t.filter.process_variance >= 0.0) {
            return Err(bad(
                "tracker.filter.process_variance",
                format!(
                    "{} must be finite and >= 0 (m^2)",
                    t.filter.process_variance
                ),
            ));
        }
        check_centre_shift(self.centre_shift)?;
        if self.map_min_hits == 0 {
            return Err(bad(
                "map_min_hits",
                "must be at least 1 (1 keeps every map object)".into(),
            ));
        }
        for (k, &t) in self.pose_noise.iter().enumerate() {
            if !(t.is_finite() && t > 0.0) {
                return Err(bad(
                    "pose_noise",
                    format!("level {t} must be finite and > 0 (0 is the clean run, always done)"),
                ));
            }
            if self.pose_noise[..k].contains(&t) {
                return Err(bad("pose_noise", format!("level {t} given twice")));
            }
        }
        Preparation::of(self).check()?;
        if !self.noisy_detections.is_empty() {
            if self.box_refine.is_some() {
                return Err(EvalError::Conflict {
                    field: "noisy_detections",
                    other: "box_refine",
                    value: String::new(),
                    message: "boxes refined from the clean depth would mix clean and noisy \
                              inputs; evaluate detections made without noise (the noise then \
                              moves their positions)"
                        .into(),
                });
            }
            if self.positions.locator().is_some() {
                // Those were detected from noisy poses; recomputing them from the clean
                // depth would take the noise out again.
                return Err(EvalError::Conflict {
                    field: "noisy_detections",
                    other: "positions",
                    value: self.positions.name().into(),
                    message: "positions recomputed from the clean depth would take the noise \
                              out again; evaluate detections made without noise (the noise \
                              then moves their positions)"
                        .into(),
                });
            }
            for (t, sets) in &self.noisy_detections {
                if !self.pose_noise.contains(t) {
                    return Err(bad(
                        "noisy_detections",
                        format!("level {t} is not one of `pose_noise`"),
                    ));
                }
                if sets.len() != self.detections.len() {
                    return Err(bad(
                        "noisy_detections",
                        format!(
                            "level {t} has {} sets, `detections` {}: one noisy set per clean one",
                            sets.len(),
                            self.detections.len()
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// `centre_shift`: box radii in `[0, 3]`.
pub(crate) fn check_centre_shift(radii: f64) -> Result<(), EvalError> {
    if radii.is_finite() && (0.0..=3.0).contains(&radii) {
        return Ok(());
    }
    Err(EvalError::option(
        "centre_shift",
        format!("{radii} must be in [0, 3] (box radii; about 1 reaches the centre)"),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field_of(o: &Options) -> &'static str {
        match o.check().unwrap_err() {
            EvalError::Option { field, .. } => field,
            EvalError::Conflict { field, other, .. } => {
                assert!(!other.is_empty());
                field
            }
            e => panic!("{e}"),
        }
    }

    /// A field and a change that makes it bad.
    type BadValue = (&'static str, fn(&mut Options));

    #[test]
    fn the_papers_settings_pass_and_each_bad_value_names_its_field() {
        let ok = Options::new("d", Vec::new());
        ok.check().unwrap();
        let cases: [BadValue; 14] = [
            ("reps", |o| o.reps = 0),
            ("len", |o| o.len = 0),
            ("match_radius", |o| o.match_radius = 0.0),
            ("min_score", |o| o.min_score = 1.0),
            ("tracker.cosine_gate", |o| o.tracker.cosine_gate = f64::NAN),
            ("tracker.hybrid_cosine_gate", |o| {
                o.tracker.hybrid_cosine_gate = 0.0
            }),
            ("tracker.hybrid_weight", |o| o.tracker.hybrid_weight = 1.5),
            ("tracker.filter.initial_variance", |o| {
                o.tracker.filter.initial_variance = 0.0
            }),
            ("tracker.filter.measurement_variance", |o| {
                o.tracker.filter.measurement_variance = f64::INFINITY
            }),
            ("tracker.filter.process_variance", |o| {
                o.tracker.filter.process_variance = -1.0
            }),
            ("centre_shift", |o| o.centre_shift = 4.0),
            ("map_min_hits", |o| o.map_min_hits = 0),
            ("pose_noise", |o| o.pose_noise = vec![0.01, 0.01]),
            ("box_refine", |o| {
                o.box_refine = Some(DepthBoxRefine::default());
            }),
        ];
        for (field, change) in cases {
            let mut o = ok.clone();
            change(&mut o);
            assert_eq!(field_of(&o), field);
        }
        let mut o = ok.clone();
        o.positions = Positions::Median;
        o.box_refine = Some(DepthBoxRefine {
            min_iou: 2.0,
            ..DepthBoxRefine::default()
        });
        assert_eq!(field_of(&o), "box_refine.min_iou");
        o.box_refine = Some(DepthBoxRefine::default());
        o.check().unwrap();
        // Noisy detections from the network: not with depth boxes or recomputed positions,
        // and only at a requested level with one set per clean set.
        o.pose_noise = vec![0.01];
        o.noisy_detections = vec![(0.01, Vec::new())];
        assert_eq!(field_of(&o), "noisy_detections");
        o.box_refine = None;
        assert_eq!(field_of(&o), "noisy_detections");
        o.positions = Positions::File;
        o.check().unwrap();
        o.noisy_detections = vec![(0.05, Vec::new())];
        assert_eq!(field_of(&o), "noisy_detections");
    }

    #[test]
    fn settings_drop_the_detections_only() {
        let mut o = Options::new("d", Vec::new());
        o.noisy_detections = vec![(0.01, Vec::new())];
        o.pose_noise = vec![0.01];
        let s = o.settings();
        assert!(s.noisy_detections.is_empty());
        assert_eq!(s.pose_noise, o.pose_noise);
        assert_eq!(
            serde_json::to_string(&s).unwrap(),
            serde_json::to_string(&o).unwrap()
        );
    }
}
