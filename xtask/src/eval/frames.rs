//! A sequence's frames of detections: the dataset views of a drawn sequence, looked up in
//! each detections file, optionally with the 3D positions moved from the fruit's surface
//! towards its centre (`--centre-shift`) and with camera-pose noise on them.

use super::noise::ViewNoise;
use super::view_detections::{ViewDetection, ViewDetections};
use anyhow::Context;
use motdetr_data::Dataset;
use motdetr_data::sequences::SequenceSpec;
use motdetr_geometry::{BoxXywh, towards_centre};
use motdetr_track::Detection;
use motdetr_track::nalgebra::Vector3;

/// `frames[set][f]`: the detections of detection set `set` in frame `f + 1`.
pub type SequenceFrames = Vec<Vec<Vec<Detection>>>;

/// Pose noise for one sequence of one repetition (see `noise.rs`).
#[derive(Debug, Clone, Copy)]
pub struct NoiseSpec {
    pub t_noise: f64,
    pub seed: u64,
    pub rep: usize,
}

/// Where a detection's 3D position is taken: the file's (the authors' surface mean) with
/// `centre_shift` 0, else moved `centre_shift` box radii along the viewing ray
/// ([`towards_centre`], with the view's recorded camera centre and fx).
///
/// Looks every frame of `seq` up in every set; errors name the sequence, frame and view.
pub fn sequence_frames(
    dataset: &Dataset,
    seq: &SequenceSpec,
    sets: &[ViewDetections],
    noise: Option<NoiseSpec>,
    centre_shift: f64,
) -> anyhow::Result<SequenceFrames> {
    let mut out: SequenceFrames = vec![Vec::with_capacity(seq.views.len()); sets.len()];
    for (f, &view) in seq.views.iter().enumerate() {
        let frame = f as u32 + 1;
        let name = dataset.name(view);
        let at = || format!("sequence `{}`, frame {frame} (view `{name}`)", seq.name);
        let camera = if noise.is_some() || centre_shift != 0.0 {
            Some(dataset.camera(view).with_context(at)?)
        } else {
            None
        };
        let view_noise = match (noise, &camera) {
            (Some(n), Some(camera)) => Some(
                ViewNoise::draw(&camera.pose, n.t_noise, n.seed, n.rep, &seq.name, frame)
                    .with_context(at)?,
            ),
            _ => None,
        };
        // The detection was measured from the recorded pose; the shift happens there, and
        // the noise then moves the result as a wrong pose would move the measurement.
        let shift = camera
            .filter(|_| centre_shift != 0.0)
            .map(|c| (c.pose.centre(), c.intrinsics.fx(), centre_shift));
        for (s, set) in sets.iter().enumerate() {
            let dets = set.view(&name).with_context(at)?;
            out[s].push(
                dets.iter()
                    .map(|d| to_detection(d, shift, view_noise))
                    .collect(),
            );
        }
    }
    Ok(out)
}

/// `shift`: the view's camera centre, fx and the number of box radii to move by.
fn to_detection(
    d: &ViewDetection,
    shift: Option<(motdetr_track::nalgebra::Point3<f64>, f64, f64)>,
    noise: Option<ViewNoise>,
) -> Detection {
    let [x, y, w, h] = d.bbox;
    let bbox = BoxXywh::new(x, y, w, h);
    let mut det = Detection::boxed(bbox, d.score).with_embedding(d.embedding.clone());
    if let Some(p) = d.position {
        let p = match shift {
            Some((camera, fx, k)) => towards_centre(p.into(), camera, bbox, fx, k).coords,
            None => Vector3::from(p),
        };
        det = det.with_position(noise.map_or(p, |n| n.apply(p)));
    }
    det
}
