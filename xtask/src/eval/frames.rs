//! A sequence's frames of detections: the dataset views of a drawn sequence, looked up in
//! each detections file, optionally with camera-pose noise on the 3D positions.

use super::noise::ViewNoise;
use super::view_detections::{ViewDetection, ViewDetections};
use anyhow::Context;
use motdetr_data::Dataset;
use motdetr_data::sequences::SequenceSpec;
use motdetr_geometry::BoxXywh;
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

/// Looks every frame of `seq` up in every set; errors name the sequence, frame and view.
pub fn sequence_frames(
    dataset: &Dataset,
    seq: &SequenceSpec,
    sets: &[ViewDetections],
    noise: Option<NoiseSpec>,
) -> anyhow::Result<SequenceFrames> {
    let mut out: SequenceFrames = vec![Vec::with_capacity(seq.views.len()); sets.len()];
    for (f, &view) in seq.views.iter().enumerate() {
        let frame = f as u32 + 1;
        let name = dataset.name(view);
        let at = || format!("sequence `{}`, frame {frame} (view `{name}`)", seq.name);
        let view_noise = match noise {
            Some(n) => {
                let pose = dataset.camera(view).with_context(at)?.pose;
                Some(
                    ViewNoise::draw(&pose, n.t_noise, n.seed, n.rep, &seq.name, frame)
                        .with_context(at)?,
                )
            }
            None => None,
        };
        for (s, set) in sets.iter().enumerate() {
            let dets = set.view(&name).with_context(at)?;
            out[s].push(dets.iter().map(|d| to_detection(d, view_noise)).collect());
        }
    }
    Ok(out)
}

fn to_detection(d: &ViewDetection, noise: Option<ViewNoise>) -> Detection {
    let [x, y, w, h] = d.bbox;
    let mut det =
        Detection::boxed(BoxXywh::new(x, y, w, h), d.score).with_embedding(d.embedding.clone());
    if let Some(p) = d.position {
        let p = Vector3::from(p);
        det = det.with_position(noise.map_or(p, |n| n.apply(p)));
    }
    det
}
