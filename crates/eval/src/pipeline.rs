//! The online system, one view at a time: detect, apply the evaluation's per-view rules
//! (score floor, depth boxes, positions from the depth, centre shift), track, and keep the
//! map. A robot calls [`Pipeline::process`] with each new RGB-D view; the batch evaluation
//! runs the same rules and the same tracker steps over drawn sequences, so the two give the
//! same tracker rows for the same frames.
//!
//! The detector is anything that turns a view into per-view detections
//! ([`ViewDetector`]): a closure ([`detector_fn`]), another network, or, with the `model`
//! feature, a trained MOT-DETR ([`crate::detect::ModelDetector`]).

use crate::frames::{CentreShift, to_detections};
use crate::locate::ViewDepth;
use crate::prepare::Preparation;
use crate::{EvalError, Input, Method, Options, Positions, ViewDetection, ViewDetections};
use motdetr_data::ViewRecord;
use motdetr_track::{ColouredPoint, Detection, FrameAssociations, MotRow, ObjectMap, Tracker};

/// A detector for [`Pipeline`]: one view in, its detections out (boxes in the view's
/// pixels, positions in world metres, see [`ViewDetection`]).
pub trait ViewDetector {
    /// The network variant: a 3D detector's boxes may be refined from the depth, a 2D
    /// detector's stay its own (its row stands for a system without depth).
    fn input(&self) -> Input;
    /// The detections of `view`; the error says why (the pipeline adds the view's name).
    fn detect(&mut self, view: &ViewRecord) -> Result<Vec<ViewDetection>, EvalError>;
}

/// A closure as a [`ViewDetector`] (see [`detector_fn`]).
pub struct FnDetector<F> {
    input: Input,
    detect: F,
}

/// `detect` as a detector of variant `input`.
pub fn detector_fn<F>(input: Input, detect: F) -> FnDetector<F>
where
    F: FnMut(&ViewRecord) -> Result<Vec<ViewDetection>, EvalError>,
{
    FnDetector { input, detect }
}

impl<F> ViewDetector for FnDetector<F>
where
    F: FnMut(&ViewRecord) -> Result<Vec<ViewDetection>, EvalError>,
{
    fn input(&self) -> Input {
        self.input
    }

    fn detect(&mut self, view: &ViewRecord) -> Result<Vec<ViewDetection>, EvalError> {
        (self.detect)(view)
    }
}

/// What one [`Pipeline::process`] call did.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameResult {
    /// Counts from 1, one per processed view.
    pub frame: u32,
    /// What the tracker got, in detection order (after the rules).
    pub detections: Vec<Detection>,
    /// Each detection's track (`None`: dropped, e.g. no position for a position tracker).
    pub associations: FrameAssociations,
    /// The MOTChallenge rows of this frame's reported tracks.
    pub rows: Vec<MotRow>,
}

/// Detector + rules + tracker, stepped one view at a time (see the module docs).
pub struct Pipeline {
    detector: Box<dyn ViewDetector>,
    rules: Preparation,
    centre_shift: f64,
    tracker: Box<dyn Tracker>,
    frame: u32,
}

impl Pipeline {
    /// `detector` feeding `tracker` with the paper's rules: every detection kept, the
    /// detector's own boxes and positions, no centre shift.
    pub fn new(detector: Box<dyn ViewDetector>, tracker: Box<dyn Tracker>) -> Self {
        Self {
            detector,
            rules: Preparation {
                min_score: 0.0,
                box_refine: None,
                positions: Positions::File,
            },
            centre_shift: 0.0,
            tracker,
            frame: 0,
        }
    }

    /// One table row of the batch evaluation, online: the detections of `set` looked up by
    /// view name (as the evaluation reads them), `method`'s tracker and `options`' per-view
    /// rules and centre shift, so that processing a drawn sequence's views gives the row's
    /// own tracker rows.
    pub fn replaying(
        set: ViewDetections,
        method: &Method,
        options: &Options,
    ) -> Result<Self, EvalError> {
        let detector = detector_fn(set.input, move |view| Ok(set.view(&view.name)?.to_vec()));
        Self::new(Box::new(detector), method.build_tracker()?)
            .with_rules(Preparation::of(options), options.centre_shift)
    }

    /// The evaluation's per-view rules (see [`Preparation::of`] for an [`crate::Options`]'s)
    /// and centre shift (box radii, in `[0, 3]`); errors name the field at fault.
    pub fn with_rules(mut self, rules: Preparation, centre_shift: f64) -> Result<Self, EvalError> {
        rules.check()?;
        crate::options::check_centre_shift(centre_shift)?;
        self.rules = rules;
        self.centre_shift = centre_shift;
        Ok(self)
    }

    /// Detects in `view`, applies the rules and steps the tracker by one frame. On error the
    /// tracker has not moved (the next call is the same frame again). Errors name the frame
    /// and view.
    pub fn process(&mut self, view: &ViewRecord) -> Result<FrameResult, EvalError> {
        let frame = self.frame + 1;
        let at = format!("frame {frame} (view `{}`)", view.name);
        let found = self.detector.detect(view).map_err(|e| match e {
            EvalError::Detector { at: inner, message } => EvalError::Detector {
                at: join(&at, &inner),
                message,
            },
            other => EvalError::Detector {
                at: at.clone(),
                message: other.to_string(),
            },
        })?;
        let input = self.detector.input();
        let depth = match self.rules.needs_depth(input) {
            true => Some(ViewDepth::of(view).ok_or_else(|| {
                EvalError::Detector {
                    at: at.clone(),
                    message: "the view has no depth, which the box refinement and the positions \
                          rule need"
                        .into(),
                }
            })?),
            false => None,
        };
        // `depth` is there whenever the rules need it, so nothing is lost here.
        let kept = self
            .rules
            .view(&found, input, depth.as_ref())
            .unwrap_or_default();
        let shift = (self.centre_shift != 0.0).then(|| CentreShift {
            camera: view.pose.centre(),
            fx: view.intrinsics.fx(),
            radii: self.centre_shift,
        });
        let detections = to_detections(&kept, shift, None);
        let associations =
            self.tracker
                .step(frame, &detections)
                .map_err(|source| EvalError::Track {
                    at: at.clone(),
                    source,
                })?;
        self.frame = frame;
        let rows = associations.mot_rows(&detections);
        Ok(FrameResult {
            frame,
            detections,
            associations,
            rows,
        })
    }

    /// The 3D map now: every live track (world, metres).
    pub fn map(&self) -> ObjectMap {
        self.tracker.map()
    }

    /// The tracker, for its tracks and footprint.
    pub fn tracker(&self) -> &dyn Tracker {
        self.tracker.as_ref()
    }

    /// Views processed so far.
    pub fn frames(&self) -> u32 {
        self.frame
    }
}

fn join(a: &str, b: &str) -> String {
    if b.is_empty() {
        a.to_string()
    } else {
        format!("{a}: {b}")
    }
}
/// Every `every`-th valid point of `view`'s world-frame cloud with its RGB colour: context
/// for the map in a PLY viewer (`motdetr_track::write_outputs`); empty without a cloud.
pub fn coloured_cloud(view: &ViewRecord, every: usize) -> Vec<ColouredPoint> {
    let Some(cloud) = view.cloud_world() else {
        return Vec::new();
    };
    cloud
        .points()
        .iter()
        .zip(view.rgb.data.chunks_exact(3))
        .step_by(every.max(1))
        .filter(|(p, _)| motdetr_geometry::is_valid_point(p))
        .map(|(p, c)| ColouredPoint {
            position: *p,
            colour: [c[0], c[1], c[2]],
        })
        .collect()
}

/// A table row replayed online over one drawn sequence ([`replay`]).
#[derive(Debug, Clone)]
pub struct Replay {
    /// The dataset indices of the sequence's views, in frame order.
    pub views: Vec<usize>,
    /// The tracker rows of every frame (frame `k` is `views[k - 1]`).
    pub rows: Vec<MotRow>,
    /// The tracker's map after the last frame.
    pub map: ObjectMap,
}

/// Row `method` of `report` and the detections set it reads from `options` (the options
/// `report` was computed with); errors name the `method` and `detections` fields.
pub(crate) fn row_and_set<'a>(
    report: &'a crate::Report,
    options: &'a Options,
    method: usize,
) -> Result<(&'a Method, &'a ViewDetections), EvalError> {
    let row = report.methods.get(method).ok_or_else(|| {
        EvalError::option(
            "method",
            format!("the report has {} rows", report.methods.len()),
        )
    })?;
    let set = options.detections.get(row.detections).ok_or_else(|| {
        EvalError::option(
            "detections",
            format!(
                "row `{}` reads set {}, which the options lack",
                row.name, row.detections
            ),
        )
    })?;
    Ok((row, set))
}

/// Row `method` of `report` again, online, over the first sequence of the first repetition
/// of the first experiment drawn: the same detections, rules and tracker as the table's row
/// ([`Pipeline::replaying`]), so the rows are the row's own. For what a table row does not
/// keep: overlays per frame and the tracker's final map. `options` are the ones `report`
/// was computed with (they hold the detection sets).
pub fn replay(
    report: &crate::Report,
    options: &Options,
    method: usize,
) -> Result<Replay, EvalError> {
    let (row, set) = row_and_set(report, options, method)?;
    let seq = report
        .drawn
        .first()
        .and_then(|d| d.repetitions.first())
        .and_then(|r| r.sequences.first())
        .ok_or_else(|| EvalError::option("experiment", "the report drew no sequence"))?;
    let mut pipeline = Pipeline::replaying(set.clone(), row, options)?;
    let mut rows = Vec::new();
    for &v in &seq.views {
        let view = report
            .dataset
            .view(v)
            .map_err(|e| EvalError::data(format!("replaying `{}`", row.name), e))?;
        rows.extend(pipeline.process(&view)?.rows);
    }
    Ok(Replay {
        views: seq.views.clone(),
        rows,
        map: pipeline.map(),
    })
}
