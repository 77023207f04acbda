//! Rerun recordings of tracking runs (feature `rerun`): a table row replayed online over a
//! drawn sequence ([`record_sequence`], [`record_sequences`]) or a tracker over a JSON Lines
//! detections file ([`record_detections_file`], [`record_file_run`]), each frame converted to
//! `motdetr_viz::recording`'s plain data and logged on its `frame` timeline (the entities
//! are listed there).
//!
//! A drawn sequence shows everything: the view's image, camera and (every `cloud_every`-th
//! point of its) world-frame cloud, the row's boxes and 3D positions by track id, the map
//! after each frame with its covariances, the ground-truth boxes and centres, and the
//! frame's identity switches as CLEAR MOT counts them (`motdetr_metrics::clear::id_switches`
//! on the replayed rows against the sequence's ground truth, so there are exactly the
//! row's `IDSW` of them). A detections file has no views: boxes, positions, the map, and the
//! merged cloud and true centres when given (on every frame, so they stay in view).
//!
//! The replay runs twice over the views: once for the rows, from which the metrics crate
//! finds the sequence's switches, once to log; so no view is held in memory.

use crate::pipeline::{FrameResult, coloured_cloud};
use crate::{EvalError, Options, Pipeline, Report};
use motdetr_data::sequences::SequenceSpec;
use motdetr_data::{Experiment, TOMATO_CATEGORY_ID, ViewRecord};
use motdetr_metrics::clear::{IdSwitch, id_switches};
use motdetr_track::ply::read_xyzrgb;
use motdetr_track::{
    ColouredPoint, Detection, DetectionSequence, FileRun, FrameAssociations, ObjectMap, Tracker,
    read_truth,
};
use motdetr_viz::recording::{
    CloudPoint, FrameBox, FrameCamera, FrameData, FramePosition, MapEntry, RecordingWritten,
    SwitchMark, TrackingRecording,
};
use std::collections::BTreeMap;
use std::path::Path;

/// One cloud point in this many of a view's (valid) points by default: a 480 x 270 view's
/// cloud is 130k points, which over 100 frames makes a recording of hundreds of MB.
pub const CLOUD_EVERY: usize = 4;

/// A drawn sequence of a report: which experiment and repetition it belongs to.
#[derive(Debug, Clone, Copy)]
pub struct DrawnSequence<'a> {
    pub experiment: Experiment,
    /// 1-based.
    pub repetition: usize,
    pub spec: &'a SequenceSpec,
}

impl DrawnSequence<'_> {
    /// `<experiment>-rep<k>-<sequence>.rrd`, a file name for [`record_sequences`].
    pub fn file_name(&self) -> String {
        format!(
            "{}-rep{}-{}.rrd",
            self.experiment, self.repetition, self.spec.name
        )
    }
}

/// Every sequence `report` drew, experiment by experiment, repetition by repetition.
pub fn drawn_sequences(report: &Report) -> Vec<DrawnSequence<'_>> {
    report
        .drawn
        .iter()
        .flat_map(|d| {
            d.repetitions.iter().flat_map(move |r| {
                r.sequences.iter().map(move |spec| DrawnSequence {
                    experiment: d.options.experiment,
                    repetition: r.index,
                    spec,
                })
            })
        })
        .collect()
}

/// The drawn sequence named `name` (the first of that name, in [`drawn_sequences`] order),
/// or the first one drawn with `None`; the error lists the names.
pub fn find_sequence<'a>(
    report: &'a Report,
    name: Option<&str>,
) -> Result<DrawnSequence<'a>, EvalError> {
    let all = drawn_sequences(report);
    let found = match name {
        None => all.first(),
        Some(n) => all.iter().find(|s| s.spec.name == n),
    };
    found.copied().ok_or_else(|| {
        let mut names: Vec<&str> = all.iter().map(|s| s.spec.name.as_str()).collect();
        names.dedup();
        EvalError::option(
            "sequence",
            match name {
                None => "the report drew no sequence".to_string(),
                Some(n) => format!(
                    "no drawn sequence is named `{n}`; drawn: {}",
                    names.join(", ")
                ),
            },
        )
    })
}

fn recording_error(at: &str, source: motdetr_viz::VizError) -> EvalError {
    EvalError::Recording {
        at: at.to_string(),
        source,
    }
}

/// Row `method` of `report` (computed with `options`) replayed online over `seq`
/// ([`Pipeline::replaying`]: the row's own detections, rules and tracker), recorded to
/// `path` with every `cloud_every`-th cloud point (0: no cloud).
pub fn record_sequence(
    report: &Report,
    options: &Options,
    method: usize,
    seq: DrawnSequence,
    path: &Path,
    cloud_every: usize,
) -> Result<RecordingWritten, EvalError> {
    let (row, set) = crate::pipeline::row_and_set(report, options, method)?;
    let at = format!("recording `{}` on sequence `{}`", row.name, seq.spec.name);
    let dataset = &report.dataset;
    let view = |v: usize| dataset.view(v).map_err(|e| EvalError::data(at.clone(), e));

    // Pass 1: the rows, for the switches.
    let mut pipeline = Pipeline::replaying(set.clone(), row, options)?;
    let mut rows = Vec::new();
    for &v in &seq.spec.views {
        rows.extend(pipeline.process(&view(v)?)?.rows);
    }
    let gt = crate::repetition::gt_metrics_rows(dataset, seq.spec)
        .map_err(|e| EvalError::data(format!("{at}: ground truth"), e))?;
    let tracker_rows = crate::repetition::tracker_metrics_rows(&rows);
    let switches =
        id_switches(&gt, &tracker_rows, Some(seq.spec.views.len())).map_err(|source| {
            EvalError::Metrics {
                at: format!("{at}: identity switches"),
                source,
            }
        })?;
    let switches = by_frame(&switches);

    // Pass 2: the same replay, logged.
    let mut recording =
        TrackingRecording::create(path, &format!("{} - {}", row.name, seq.spec.name))
            .map_err(|e| recording_error(&at, e))?;
    let mut pipeline = Pipeline::replaying(set.clone(), row, options)?;
    for &v in &seq.spec.views {
        let record = view(v)?;
        let result = pipeline.process(&record)?;
        let cloud = match cloud_every {
            0 => Vec::new(),
            k => cloud_points(&coloured_cloud(&record, k)),
        };
        let mut frame = tracked(&result, &pipeline.map());
        frame.camera = Some(FrameCamera {
            pose: record.pose,
            intrinsics: record.intrinsics,
        });
        frame.image = Some(&record.rgb);
        frame.cloud = &cloud;
        (frame.truth_boxes, frame.truth_positions) = truth(&record);
        frame.switches = switches.get(&result.frame).cloned().unwrap_or_default();
        recording
            .log_frame(&frame)
            .map_err(|e| recording_error(&at, e))?;
    }
    recording.finish().map_err(|e| recording_error(&at, e))
}

/// [`record_sequence`] for every drawn sequence into the folder `dir` (created; files named
/// by [`DrawnSequence::file_name`]); `done` hears of each file written.
pub fn record_sequences(
    report: &Report,
    options: &Options,
    method: usize,
    dir: &Path,
    cloud_every: usize,
    done: &mut dyn FnMut(&RecordingWritten),
) -> Result<Vec<RecordingWritten>, EvalError> {
    std::fs::create_dir_all(dir).map_err(|source| EvalError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut written = Vec::new();
    for seq in drawn_sequences(report) {
        let w = record_sequence(
            report,
            options,
            method,
            seq,
            &dir.join(seq.file_name()),
            cloud_every,
        )?;
        done(&w);
        written.push(w);
    }
    Ok(written)
}

/// [`record_detections_file`] of what `run` names (`cargo xtask track`'s run): its
/// detections file, merged cloud and true centres, read as `motdetr_track::run_file` reads
/// them (the same errors).
pub fn record_file_run(
    tracker: &mut dyn Tracker,
    run: &FileRun,
    path: &Path,
) -> Result<RecordingWritten, EvalError> {
    let at = format!("recording {}", run.detections.display());
    let file = |e: motdetr_track::FileRunError| EvalError::Detections {
        file: at.clone(),
        message: e.to_string(),
    };
    let sequence = DetectionSequence::read(&run.detections).map_err(|e| file(e.into()))?;
    sequence
        .check_needs(tracker.name(), tracker.needs())
        .map_err(|e| file(e.into()))?;
    let cloud = match &run.cloud {
        Some(p) => read_xyzrgb(p).map_err(|e| file(e.into()))?,
        None => Vec::new(),
    };
    let truth = match &run.truth {
        Some(p) => read_truth(p).map_err(file)?,
        None => Vec::new(),
    };
    record_detections_file(tracker, &sequence, &cloud, &truth, path)
}

/// `tracker` (fresh) stepped over `sequence` as `motdetr_track::run_sequence` steps it
/// (frames 1 to the last, empty ones included), recorded to `path`: boxes, positions, the
/// map after each frame; `cloud` (world frame) and the true centres `truth` are shown on
/// every frame when given.
pub fn record_detections_file(
    tracker: &mut dyn Tracker,
    sequence: &DetectionSequence,
    cloud: &[ColouredPoint],
    truth: &[[f64; 3]],
    path: &Path,
) -> Result<RecordingWritten, EvalError> {
    let at = format!("recording {}", sequence.path.display());
    let cloud = cloud_points(cloud);
    // True centres have no identity in the file: numbered from 1 in file order.
    let truth: Vec<FramePosition> = truth
        .iter()
        .enumerate()
        .map(|(k, p)| FramePosition {
            id: k as i64 + 1,
            position: *p,
        })
        .collect();
    let name = sequence
        .path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut recording = TrackingRecording::create(path, &format!("{} - {name}", tracker.name()))
        .map_err(|e| recording_error(&at, e))?;
    let mut next = sequence.frames.iter().peekable();
    for frame in 1..=sequence.last_frame() {
        let detections: &[Detection] = match next.peek() {
            Some(f) if f.frame == frame => &next.next().expect("peeked").detections,
            _ => &[],
        };
        let associations = tracker
            .step(frame, detections)
            .map_err(|source| EvalError::Track {
                at: format!("{at}, frame {frame}"),
                source,
            })?;
        let result = FrameResult {
            frame,
            detections: detections.to_vec(),
            rows: associations.mot_rows(detections),
            associations,
        };
        let mut data = tracked(&result, &tracker.map());
        data.cloud = &cloud;
        data.truth_positions = truth.clone();
        recording
            .log_frame(&data)
            .map_err(|e| recording_error(&at, e))?;
    }
    recording.finish().map_err(|e| recording_error(&at, e))
}

/// The frame's tracker part: boxes and positions by track id (a detection without a
/// reported track is shown untracked), and the map's located objects.
fn tracked<'a>(result: &FrameResult, map: &ObjectMap) -> FrameData<'a> {
    let FrameAssociations { assignments, .. } = &result.associations;
    let ids: Vec<Option<i64>> = result
        .detections
        .iter()
        .enumerate()
        .map(|(i, _)| {
            assignments
                .get(i)
                .copied()
                .flatten()
                .filter(|a| a.reported)
                .map(|a| a.track_id as i64)
        })
        .collect();
    FrameData {
        frame: result.frame,
        boxes: result
            .detections
            .iter()
            .zip(&ids)
            .map(|(d, &id)| FrameBox {
                bbox: d.bbox,
                id,
                score: Some(d.score),
            })
            .collect(),
        positions: result
            .detections
            .iter()
            .zip(&ids)
            .filter_map(|(d, &id)| {
                Some(FramePosition {
                    id: id?,
                    position: d.position?.into(),
                })
            })
            .collect(),
        map: map
            .objects
            .iter()
            .filter_map(|o| {
                Some(MapEntry {
                    id: o.id as i64,
                    position: o.position?,
                    covariance: o.covariance?,
                })
            })
            .collect(),
        ..Default::default()
    }
}

/// The view's tomato annotations: boxes and (where known) centres, by track id.
fn truth(view: &ViewRecord) -> (Vec<FrameBox>, Vec<FramePosition>) {
    let tomatoes = || {
        view.annotations
            .iter()
            .filter(|a| a.category_id == TOMATO_CATEGORY_ID && a.bbox.w > 0.0 && a.bbox.h > 0.0)
    };
    let boxes = tomatoes()
        .map(|a| FrameBox {
            bbox: a.bbox,
            id: Some(a.track_id),
            score: None,
        })
        .collect();
    let centres = tomatoes()
        .filter_map(|a| {
            Some(FramePosition {
                id: a.track_id,
                position: a.center_3d?,
            })
        })
        .collect();
    (boxes, centres)
}

fn cloud_points(points: &[ColouredPoint]) -> Vec<CloudPoint> {
    points
        .iter()
        .map(|p| CloudPoint {
            position: p.position,
            colour: p.colour,
        })
        .collect()
}

fn by_frame(switches: &[IdSwitch]) -> BTreeMap<u32, Vec<SwitchMark>> {
    let mut map: BTreeMap<u32, Vec<SwitchMark>> = BTreeMap::new();
    for s in switches {
        map.entry(s.frame).or_default().push(SwitchMark {
            gt_id: s.gt_id,
            from: s.from,
            to: s.to,
        });
    }
    map
}
