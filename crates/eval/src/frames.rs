//! A sequence's frames of detections: the dataset views of a drawn sequence, looked up in
//! each detections set, optionally with the 3D positions moved from the fruit's surface
//! towards its centre (the centre shift) and with camera-pose noise on them.

use crate::noise::ViewNoise;
use crate::{EvalError, ViewDetection, ViewDetections};
use motdetr_data::Dataset;
use motdetr_data::sequences::SequenceSpec;
use motdetr_geometry::towards_centre;
use motdetr_track::Detection;
use motdetr_track::nalgebra::Point3;

/// `frames[set][f]`: the detections of detection set `set` in frame `f + 1`.
pub type SequenceFrames = Vec<Vec<Vec<Detection>>>;

/// Pose noise for one sequence of one repetition (see [`crate::noise`]).
#[derive(Debug, Clone, Copy)]
pub struct NoiseSpec {
    /// `T_noise`: the standard deviation of the rotation (rad) and translation (m) noise.
    pub t_noise: f64,
    pub seed: u64,
    /// 1-based repetition.
    pub rep: usize,
}

/// Moves one view's positions `radii` box radii along the viewing ray, from the fruit's
/// visible surface towards its centre ([`towards_centre`]; radius = half the box's larger
/// side at the point's distance).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CentreShift {
    /// The view's camera centre (world, metres).
    pub camera: Point3<f64>,
    /// The view's focal length (pixels).
    pub fx: f64,
    /// Box radii to move by; 0 leaves the positions where they are.
    pub radii: f64,
}

/// One view's detections as a tracker takes them: positions shifted by `shift`, then moved
/// by `noise` (the detection was measured from the recorded pose; the shift happens there,
/// and the noise then moves the result as a wrong pose would move the measurement).
pub fn to_detections(
    dets: &[ViewDetection],
    shift: Option<CentreShift>,
    noise: Option<ViewNoise>,
) -> Vec<Detection> {
    dets.iter()
        .map(|d| {
            let mut det = d.to_detection();
            if let Some(p) = det.position {
                let p = match shift {
                    Some(s) => {
                        let c = towards_centre(p.into(), s.camera, d.bbox_xywh(), s.fx, s.radii);
                        c.coords
                    }
                    None => p,
                };
                det.position = Some(noise.map_or(p, |n| n.apply(p)));
            }
            det
        })
        .collect()
}

/// Every frame of `seq` looked up in every set, positions moved `centre_shift` box radii
/// towards the centre (with the view's recorded camera centre and fx; 0: the file's
/// positions) and, with `noise`, by the view's pose noise. Errors name the sequence, frame
/// and view.
pub fn sequence_frames(
    dataset: &Dataset,
    seq: &SequenceSpec,
    sets: &[ViewDetections],
    noise: Option<NoiseSpec>,
    centre_shift: f64,
) -> Result<SequenceFrames, EvalError> {
    let mut out: SequenceFrames = vec![Vec::with_capacity(seq.views.len()); sets.len()];
    for (f, &view) in seq.views.iter().enumerate() {
        let frame = f as u32 + 1;
        let name = dataset.name(view);
        let at = || format!("sequence `{}`, frame {frame} (view `{name}`)", seq.name);
        let camera = if noise.is_some() || centre_shift != 0.0 {
            Some(dataset.camera(view).map_err(|e| EvalError::data(at(), e))?)
        } else {
            None
        };
        let view_noise = match (noise, &camera) {
            (Some(n), Some(camera)) => Some(
                ViewNoise::draw(&camera.pose, n.t_noise, n.seed, n.rep, &seq.name, frame)
                    .map_err(|source| EvalError::PoseNoise { at: at(), source })?,
            ),
            _ => None,
        };
        let shift = camera.filter(|_| centre_shift != 0.0).map(|c| CentreShift {
            camera: c.pose.centre(),
            fx: c.intrinsics.fx(),
            radii: centre_shift,
        });
        for (s, set) in sets.iter().enumerate() {
            let dets = set.view(&name).map_err(|e| match e {
                EvalError::Detections { file, message } => EvalError::Detections {
                    file,
                    message: format!("{}: {message}", at()),
                },
                other => other,
            })?;
            out[s].push(to_detections(dets, shift, view_noise));
        }
    }
    Ok(out)
}
