//! The detections the trackers get: those scoring at least the score floor, each 3D set's
//! boxes tightened to the depth, the positions recomputed from the depth. One rule per view
//! ([`Preparation::view`]), used by the batch evaluation over whole detection sets
//! ([`prepare_detections`]) and by the online [`crate::Pipeline`] frame by frame, so both
//! hand a tracker the same detections.

use crate::locate::{LocateCounts, Locator, ViewDepth, map_views};
use crate::{EvalError, Input, Options, Positions, ViewDetection, ViewDetections};
use motdetr_data::Dataset;
use motdetr_geometry::DepthBoxRefine;

/// The per-view rules of [`Options`]: `min_score`, `box_refine`, `positions`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Preparation {
    /// Detections scoring below this are dropped; 0 keeps every one, whatever its score.
    pub min_score: f64,
    /// Depth box refinement of a 3D set's boxes (a 2D set's row stands for a system without
    /// depth: its boxes stay its own).
    pub box_refine: Option<DepthBoxRefine>,
    /// Where the positions come from; recomputed after the boxes changed.
    pub positions: Positions,
}

impl Preparation {
    /// The rules of `options`.
    pub fn of(options: &Options) -> Self {
        Self {
            min_score: options.min_score,
            box_refine: options.box_refine,
            positions: options.positions,
        }
    }

    fn refines(&self, input: Input) -> bool {
        self.box_refine.is_some() && input == Input::ThreeD
    }

    /// Whether a view of a set of variant `input` needs its depth ([`ViewDepth`]).
    pub fn needs_depth(&self, input: Input) -> bool {
        self.refines(input) || self.positions.locator().is_some()
    }

    /// One view's detections (of a set of variant `input`) after the rules; `depth` must be
    /// given when [`Preparation::needs_depth`] says so (else `None` is returned).
    pub fn view(
        &self,
        dets: &[ViewDetection],
        input: Input,
        depth: Option<&ViewDepth>,
    ) -> Option<Vec<ViewDetection>> {
        if !self.needs_depth(input) {
            return Some(self.kept(dets));
        }
        Some(self.with_depth(dets, input, depth?))
    }

    /// The detections scoring at least `min_score` (at 0, the paper's rule, every one).
    fn kept(&self, dets: &[ViewDetection]) -> Vec<ViewDetection> {
        dets.iter()
            .filter(|d| self.min_score <= 0.0 || d.score >= self.min_score)
            .cloned()
            .collect()
    }

    /// Every rule, with the view's depth.
    fn with_depth(
        &self,
        dets: &[ViewDetection],
        input: Input,
        depth: &ViewDepth,
    ) -> Vec<ViewDetection> {
        let mut out = self.kept(dets);
        if let Some(settings) = self.box_refine.as_ref().filter(|_| self.refines(input)) {
            out = depth.refine_boxes(&out, settings, &mut 0);
        }
        if let Some(locator) = self.positions.locator() {
            out = depth.locate(&out, locator, &mut LocateCounts::default());
        }
        out
    }

    /// The locator of the positions rule, for callers that locate themselves.
    pub fn locator(&self) -> Option<Locator> {
        self.positions.locator()
    }

    /// `min_score` in `[0, 1)`, valid `box_refine` settings, and recomputed positions with
    /// refined boxes; the error names the field.
    pub fn check(&self) -> Result<(), EvalError> {
        if !(self.min_score.is_finite() && (0.0..1.0).contains(&self.min_score)) {
            return Err(EvalError::option(
                "min_score",
                format!(
                    "{} must be in [0, 1) (scores are class probabilities)",
                    self.min_score
                ),
            ));
        }
        if let Some(b) = &self.box_refine {
            if let Err((field, why)) = b.validate() {
                return Err(EvalError::Option {
                    field: box_refine_field(field),
                    message: why,
                });
            }
            if self.positions == Positions::File {
                return Err(EvalError::Conflict {
                    field: "box_refine",
                    other: "positions",
                    value: "file".into(),
                    message: "the boxes change, and the detections' own positions belong to \
                              the old ones: recompute the positions (mean, median or sphere)"
                        .into(),
                });
            }
        }
        Ok(())
    }
}

/// `box_refine.<field>` for a field [`DepthBoxRefine::validate`] names.
fn box_refine_field(field: &str) -> &'static str {
    match field {
        "radius_factor" => "box_refine.radius_factor",
        "window_growth" => "box_refine.window_growth",
        "min_iou" => "box_refine.min_iou",
        "min_pixels" => "box_refine.min_pixels",
        _ => "box_refine",
    }
}

/// The detections the trackers get under `options` (see the module docs), every set in
/// order, each keeping its label and source. `evaluate` and a caller that tracks a sequence
/// itself share it, so the latter sees exactly the table's detections. Errors name the
/// option, or the set and a view the dataset lacks (or that has no depth, when needed).
pub fn prepare_detections(
    options: &Options,
    dataset: &Dataset,
    sets: &[ViewDetections],
) -> Result<Vec<ViewDetections>, EvalError> {
    options.check()?;
    let rules = Preparation::of(options);
    sets.iter()
        .map(|s| {
            if !rules.needs_depth(s.input) {
                return Ok(match rules.min_score > 0.0 {
                    true => s.with_min_score(rules.min_score),
                    false => s.clone(),
                });
            }
            let what = if rules.refines(s.input) {
                "refined"
            } else {
                "located"
            };
            map_views(s, dataset, what, |depth, dets| {
                rules.with_depth(dets, s.input, depth)
            })
        })
        .collect()
}
