//! Camera-pose noise: training augmentation and the paper's pose-noise experiment.
//!
//! The paper and the authors' code disagree (reference notes, "Training"), so both exist:
//! * [`PoseNoise::Gaussian6Dof`] — the paper: "six DoF noise to the camera pose
//!   transformation, Gaussian, mean 0, std 0.005" (training) and `T_noise` in
//!   {0.001, 0.01, 0.05} (Table "Effect of camera pose noise"). We read the std as
//!   radians for the rotation and metres for the translation. The perturbation is drawn in
//!   the **camera frame** (`camera_to_world * delta`): the rotation turns the camera about
//!   its own centre, as an end-effector pose error would. Rotation: an axis-angle vector
//!   with each component ~ N(0, rotation_std), mapped by the exponential map; translation:
//!   each component ~ N(0, translation_std).
//! * [`PoseNoise::GlobalTranslation`] — the code: one translation per view, each world axis
//!   ~ U(-a, a) (a = 0.005 m), added to the world-frame XYZ before normalisation. That is the
//!   same as moving the camera by the offset in the world frame (`delta * camera_to_world`),
//!   which is how it is applied here.
//!
//! Everything takes `&mut R: rand::Rng`, so a seeded RNG gives the same noise every run.

use crate::pose::CameraPose;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, RngExt};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// Why a noise setting was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NoiseError {
    #[error("pose noise parameter `{field}` must be finite and >= 0, got {value}")]
    Invalid { field: &'static str, value: f64 },
}

/// A camera-pose noise model (see the module docs). JSON form is tagged, e.g.
/// `{"kind":"gaussian6_dof","rotation_std_rad":0.005,"translation_std_m":0.005}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum PoseNoise {
    /// No noise.
    #[default]
    None,
    /// The paper's 6-DoF Gaussian, drawn in the camera frame.
    Gaussian6Dof {
        rotation_std_rad: f64,
        translation_std_m: f64,
    },
    /// The code's per-view world translation, each axis U(-half_width_m, +half_width_m).
    GlobalTranslation { half_width_m: f64 },
}

impl PoseNoise {
    /// The paper's training augmentation: 6-DoF Gaussian, std 0.005 (rad and m).
    pub const PAPER_TRAINING: Self = Self::Gaussian6Dof {
        rotation_std_rad: 0.005,
        translation_std_m: 0.005,
    };
    /// The code's training augmentation: world translation U(±0.005 m) per axis.
    pub const CODE_TRAINING: Self = Self::GlobalTranslation {
        half_width_m: 0.005,
    };

    /// The paper's test-time experiment at level `t_noise` (0.001, 0.01 or 0.05 in Table 4):
    /// 6-DoF Gaussian with both stds equal to `t_noise`.
    pub fn paper_experiment(t_noise: f64) -> Self {
        Self::Gaussian6Dof {
            rotation_std_rad: t_noise,
            translation_std_m: t_noise,
        }
    }

    /// Checks the parameters: finite and non-negative.
    pub fn validate(&self) -> Result<(), NoiseError> {
        let fields: &[(&'static str, f64)] = match self {
            Self::None => &[],
            Self::Gaussian6Dof {
                rotation_std_rad,
                translation_std_m,
            } => &[
                ("rotation_std_rad", *rotation_std_rad),
                ("translation_std_m", *translation_std_m),
            ],
            Self::GlobalTranslation { half_width_m } => &[("half_width_m", *half_width_m)],
        };
        for &(field, value) in fields {
            if !(value.is_finite() && value >= 0.0) {
                return Err(NoiseError::Invalid { field, value });
            }
        }
        Ok(())
    }

    /// A noisy copy of `pose`. Errors on invalid parameters (nothing is drawn then).
    pub fn apply<R: Rng + ?Sized>(
        &self,
        pose: &CameraPose,
        rng: &mut R,
    ) -> Result<CameraPose, NoiseError> {
        self.validate()?;
        Ok(match *self {
            Self::None => *pose,
            Self::Gaussian6Dof {
                rotation_std_rad,
                translation_std_m,
            } => {
                let delta = sample_gaussian_6dof(rotation_std_rad, translation_std_m, rng);
                CameraPose::from_isometry(pose.camera_to_world * delta)
            }
            Self::GlobalTranslation { half_width_m } => {
                let t = sample_uniform_translation(half_width_m, rng);
                CameraPose::from_isometry(Translation3::from(t) * pose.camera_to_world)
            }
        })
    }
}

/// A random rigid motion: axis-angle rotation with components ~ N(0, rotation_std) and
/// translation with components ~ N(0, translation_std). Draw order: 3 rotation, then 3
/// translation components. Stds must be finite and `>= 0` (not checked here; see
/// [`PoseNoise::validate`]).
pub fn sample_gaussian_6dof<R: Rng + ?Sized>(
    rotation_std: f64,
    translation_std: f64,
    rng: &mut R,
) -> Isometry3<f64> {
    let mut normal3 = |std: f64| {
        let v: [f64; 3] = std::array::from_fn(|_| rng.sample::<f64, _>(StandardNormal) * std);
        Vector3::from(v)
    };
    let axis_angle = normal3(rotation_std);
    let translation = normal3(translation_std);
    Isometry3::from_parts(
        Translation3::from(translation),
        UnitQuaternion::from_scaled_axis(axis_angle),
    )
}

/// A translation with each component ~ U(-half_width, +half_width).
pub fn sample_uniform_translation<R: Rng + ?Sized>(half_width: f64, rng: &mut R) -> Vector3<f64> {
    if half_width == 0.0 {
        return Vector3::zeros();
    }
    Vector3::from(std::array::from_fn::<f64, 3, _>(|_| {
        rng.random_range(-half_width..=half_width)
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn mean_std(v: &[f64]) -> (f64, f64) {
        let n = v.len() as f64;
        let m = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0);
        (m, var.sqrt())
    }

    #[test]
    fn gaussian_statistics() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let n = 20_000;
        let (mut rot, mut tr) = (vec![vec![]; 3], vec![vec![]; 3]);
        for _ in 0..n {
            let d = sample_gaussian_6dof(0.01, 0.005, &mut rng);
            let aa = d.rotation.scaled_axis();
            for k in 0..3 {
                rot[k].push(aa[k]);
                tr[k].push(d.translation.vector[k]);
            }
        }
        for k in 0..3 {
            let (m, s) = mean_std(&rot[k]);
            assert!(
                m.abs() < 3.0 * 0.01 / (n as f64).sqrt() * 1.5,
                "rot mean {m}"
            );
            assert!((s - 0.01).abs() < 0.01 * 0.03, "rot std {s}");
            let (m, s) = mean_std(&tr[k]);
            assert!(
                m.abs() < 3.0 * 0.005 / (n as f64).sqrt() * 1.5,
                "tr mean {m}"
            );
            assert!((s - 0.005).abs() < 0.005 * 0.03, "tr std {s}");
        }
    }

    #[test]
    fn uniform_statistics_and_bounds() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let a = 0.005;
        let mut xs = vec![];
        for _ in 0..20_000 {
            let t = sample_uniform_translation(a, &mut rng);
            assert!(t.iter().all(|v| v.abs() <= a));
            xs.push(t.x);
        }
        let (m, s) = mean_std(&xs);
        assert!(m.abs() < 1e-4);
        // std of U(-a, a) = a / sqrt(3)
        assert!((s - a / 3f64.sqrt()).abs() < 0.03 * a / 3f64.sqrt(), "{s}");
    }

    #[test]
    fn seeded_and_applied_in_the_documented_frames() {
        let pose = CameraPose::look_at(
            Point3::new(0.0, -0.5, 1.0),
            Point3::new(0.0, 0.0, 1.0),
            Vector3::z(),
        )
        .unwrap();
        let draw = |seed| {
            PoseNoise::PAPER_TRAINING
                .apply(&pose, &mut ChaCha8Rng::seed_from_u64(seed))
                .unwrap()
        };
        assert_eq!(draw(3), draw(3));
        assert_ne!(draw(3), draw(4));
        // Global translation leaves the rotation alone and moves the centre by <= a per axis.
        let g = PoseNoise::CODE_TRAINING
            .apply(&pose, &mut ChaCha8Rng::seed_from_u64(5))
            .unwrap();
        assert!(g.angle_to(&pose) < 1e-12);
        let d = g.centre() - pose.centre();
        assert!(d.iter().all(|v| v.abs() <= 0.005) && d.norm() > 0.0);
        // No noise is the identity; negative std refused.
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        assert_eq!(PoseNoise::None.apply(&pose, &mut rng).unwrap(), pose);
        assert!(
            PoseNoise::paper_experiment(-1.0)
                .apply(&pose, &mut rng)
                .is_err()
        );
        let json = serde_json::to_string(&PoseNoise::PAPER_TRAINING).unwrap();
        assert_eq!(
            serde_json::from_str::<PoseNoise>(&json).unwrap(),
            PoseNoise::PAPER_TRAINING
        );
    }
}
