//! Camera-pose noise applied to detections that were computed without it.
//!
//! In the paper (Table 6) the 6-DoF Gaussian noise `T_noise` perturbs the camera pose of
//! every view, which moves the point cloud the network sees and hence everything it
//! outputs. A detections file holds the network's outputs, not its inputs, so the network
//! cannot be re-run here; what *can* be reproduced is the pose error's effect on the 3D
//! positions: a point measured at `p_c` in the camera frame lands at `P' p_c` instead of
//! `P p_c` when the pose `P` is replaced by the noisy `P'`, i.e. every world position of
//! the view moves by the same rigid transform `P' P⁻¹`. That is what [`ViewNoise`] applies
//! (to every detection set alike: one camera, one error per view).
//!
//! Consequences (docs/EVALUATION.md): the appearance-only MOT-DETR tracker is
//! unaffected when working from files (its embeddings were computed on clean clouds);
//! the position-using trackers and every tracker's 3D map are affected.
//!
//! Seeding: the draw for frame `f` of sequence `s` in repetition `r` uses
//! `ChaCha8Rng(mix(mix(mix(seed, r), hash(s)), f))` and does not depend on the level, so
//! the levels differ only in scale (common random numbers: cleaner deltas).

use motdetr_data::split::{mix_seed, stable_hash};
use motdetr_geometry::{CameraPose, NoiseError, PoseNoise};
use motdetr_track::nalgebra::{Isometry3, Point3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The world-frame rigid motion a noisy camera pose induces on one view's points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewNoise(pub Isometry3<f64>);

impl ViewNoise {
    /// Draws the paper's noise at level `t_noise` for `pose` (see the module docs for the
    /// seed). `t_noise` must be finite and >= 0.
    pub fn draw(
        pose: &CameraPose,
        t_noise: f64,
        seed: u64,
        rep: usize,
        sequence: &str,
        frame: u32,
    ) -> Result<Self, NoiseError> {
        let key = mix_seed(
            mix_seed(mix_seed(seed, rep as u64), stable_hash(sequence)),
            frame as u64,
        );
        let mut rng = ChaCha8Rng::seed_from_u64(key);
        let noisy = PoseNoise::paper_experiment(t_noise).apply(pose, &mut rng)?;
        Ok(Self(noisy.camera_to_world * pose.world_to_camera()))
    }

    /// Where a world point measured in this view appears under the noisy pose.
    pub fn apply(&self, p: Vector3<f64>) -> Vector3<f64> {
        (self.0 * Point3::from(p)).coords
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moves_points_like_the_noisy_camera_and_is_seeded() {
        let pose = CameraPose::look_at(
            Point3::new(0.0, -0.5, 1.0),
            Point3::new(0.0, 0.0, 1.0),
            Vector3::z(),
        )
        .unwrap();
        let p = Vector3::new(0.02, 0.0, 1.1);
        let zero = ViewNoise::draw(&pose, 0.0, 1, 1, "s", 3).unwrap();
        assert!((zero.apply(p) - p).norm() < 1e-12);
        let a = ViewNoise::draw(&pose, 0.01, 1, 1, "s", 3).unwrap();
        assert_eq!(a, ViewNoise::draw(&pose, 0.01, 1, 1, "s", 3).unwrap());
        assert_ne!(a, ViewNoise::draw(&pose, 0.01, 1, 1, "s", 4).unwrap());
        let moved = (a.apply(p) - p).norm();
        // std 0.01 m and 0.01 rad at 0.5 m from the camera: a few centimetres at most.
        assert!(moved > 0.0 && moved < 0.1, "{moved}");
        // The camera's own centre moves exactly as the noisy pose's centre.
        let mut rng =
            ChaCha8Rng::seed_from_u64(mix_seed(mix_seed(mix_seed(1, 1), stable_hash("s")), 3));
        let noisy = PoseNoise::paper_experiment(0.01)
            .apply(&pose, &mut rng)
            .unwrap();
        let c = a.apply(pose.centre().coords);
        assert!((c - noisy.centre().coords).norm() < 1e-12);
        assert!(ViewNoise::draw(&pose, -1.0, 1, 1, "s", 3).is_err());
    }
}
