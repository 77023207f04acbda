//! Camera viewpoints around a plant (plant frame: stem at the origin, z up).
//!
//! * [`RandomViews`]: the paper's synthetic 5-DoF views. "The position of the camera was
//!   sampled randomly inside of a cylinder whose center was approximately the plant stem.
//!   The camera would aim to a random point approximately around the stem." The paper
//!   gives no ranges; ours: position uniform (by volume) in the hollow cylinder of radius
//!   0.45-0.85 m (outside the 0.34 m reach of the leaves; the robot's real distances were
//!   0.4 and 0.6 m) and height 0.05-2.1 m; target within 0.08 m of the stem axis, at the
//!   camera's height +-0.35 m (clamped to the stem). Look-at with world z as "up": 3 DoF
//!   of position + pan + tilt = 5 DoF (no roll).
//! * [`RobotPath`]: the real data's 2-DoF planar motion: a vertical grid of camera centres
//!   in a plane at a fixed distance in front of the plant (0.4 m and 0.6 m), the optical
//!   axis perpendicular to the plane, visited row by row in a serpentine order (so
//!   consecutive frames are neighbours, like the robot's path).

use motdetr_geometry::{CameraPose, PoseError};
use nalgebra::{Point3, Vector3};
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

/// One viewpoint: the pose and, for robot paths, its place in the path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Viewpoint {
    pub pose: CameraPose,
    /// Distance of the robot path's plane (m); `None` for random views.
    pub path_distance: Option<f64>,
    /// Index within its path (frame order).
    pub frame: u32,
}

/// Ranges of the random 5-DoF sampler.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RandomViews {
    pub radius: [f64; 2],
    pub height: [f64; 2],
    /// Target offset from the stem axis, at most (m).
    pub target_offset: f64,
    /// Target height relative to the camera's, +- (m).
    pub target_dz: f64,
    /// Targets are clamped to this stem height range (m).
    pub target_height: [f64; 2],
}

impl Default for RandomViews {
    fn default() -> Self {
        Self {
            radius: [0.45, 0.85],
            height: [0.05, 2.1],
            target_offset: 0.08,
            target_dz: 0.35,
            target_height: [0.05, 2.0],
        }
    }
}

impl RandomViews {
    /// One random view.
    pub fn sample(&self, rng: &mut impl Rng) -> Result<CameraPose, PoseError> {
        let [r0, r1] = self.radius;
        // Uniform by area over the annulus.
        let rho = (r0 * r0 + (r1 * r1 - r0 * r0) * rng.random::<f64>()).sqrt();
        let phi = rng.random::<f64>() * std::f64::consts::TAU;
        let z = self.height[0] + (self.height[1] - self.height[0]) * rng.random::<f64>();
        let eye = Point3::new(rho * phi.cos(), rho * phi.sin(), z);
        let off = self.target_offset * rng.random::<f64>().sqrt();
        let a = rng.random::<f64>() * std::f64::consts::TAU;
        let tz = (z + self.target_dz * (2.0 * rng.random::<f64>() - 1.0))
            .clamp(self.target_height[0], self.target_height[1]);
        let target = Point3::new(off * a.cos(), off * a.sin(), tz);
        CameraPose::look_at(eye, target, Vector3::z())
    }

    /// `n` random views from a seed.
    pub fn sample_seeded(&self, n: usize, seed: u64) -> Result<Vec<Viewpoint>, PoseError> {
        use rand::SeedableRng;
        self.sample_n(n, &mut rand_chacha::ChaCha8Rng::seed_from_u64(seed))
    }

    /// `n` random views (frame = index).
    pub fn sample_n(&self, n: usize, rng: &mut impl Rng) -> Result<Vec<Viewpoint>, PoseError> {
        (0..n)
            .map(|i| {
                Ok(Viewpoint {
                    pose: self.sample(rng)?,
                    path_distance: None,
                    frame: i as u32,
                })
            })
            .collect()
    }
}

/// A robot-like planar path in front of the plant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotPath {
    /// Plane distances from the stem (m), one path each.
    pub distances: Vec<f64>,
    /// Lateral extent of the grid, centred on the stem (m).
    pub lateral: [f64; 2],
    /// Height extent of the grid (m).
    pub height: [f64; 2],
    /// Azimuth of the camera side, radians (the camera sits at this azimuth, looking at
    /// the stem). Each plant draws its own.
    pub azimuth: f64,
}

impl Default for RobotPath {
    fn default() -> Self {
        Self {
            distances: vec![0.4, 0.6],
            lateral: [-0.25, 0.25],
            height: [0.25, 1.95],
            azimuth: -std::f64::consts::FRAC_PI_2,
        }
    }
}

impl RobotPath {
    /// `n` views split as evenly as possible over the distances (the first distances get
    /// the remainder); each distance is a serpentine grid with rows of equal height step.
    pub fn views(&self, n: usize) -> Result<Vec<Viewpoint>, PoseError> {
        let k = self.distances.len().max(1);
        // Reserved up to the dataset's bound only: `n` is the caller's, and a mistyped
        // count should grow the vector (and be stopped by the caller) rather than abort on
        // one huge allocation. `generate` refuses more than `MAX_VIEWS` before it gets here.
        let mut out = Vec::with_capacity(n.min(crate::dataset::MAX_VIEWS));
        let towards = Vector3::new(-self.azimuth.cos(), -self.azimuth.sin(), 0.0);
        let lateral_dir = Vector3::new(-self.azimuth.sin(), self.azimuth.cos(), 0.0);
        for (i, &d) in self.distances.iter().enumerate() {
            let m = n / k + usize::from(i < n % k);
            if m == 0 {
                continue;
            }
            // Grid shape: cells roughly square over the lateral x height extent.
            let (wl, wh) = (
                self.lateral[1] - self.lateral[0],
                self.height[1] - self.height[0],
            );
            let cols = ((m as f64 * wl / wh).sqrt().round() as usize).clamp(1, m);
            let rows = m.div_ceil(cols);
            for j in 0..m {
                let (r, c) = (j / cols, j % cols);
                let c = if r % 2 == 0 { c } else { cols - 1 - c };
                let fx = if cols > 1 {
                    c as f64 / (cols - 1) as f64
                } else {
                    0.5
                };
                let fz = if rows > 1 {
                    r as f64 / (rows - 1) as f64
                } else {
                    0.5
                };
                let lat = self.lateral[0] + wl * fx;
                let z = self.height[0] + wh * fz;
                let eye = Point3::new(0.0, 0.0, z) - towards * d + lateral_dir * lat;
                // Optical axis perpendicular to the plane: look straight ahead.
                let target = eye + towards;
                out.push(Viewpoint {
                    pose: CameraPose::look_at(eye, target, Vector3::z())?,
                    path_distance: Some(d),
                    frame: j as u32,
                });
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn random_views_stay_in_the_cylinder_and_look_at_the_stem() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let s = RandomViews::default();
        for _ in 0..500 {
            let p = s.sample(&mut rng).unwrap();
            let c = p.centre();
            let rho = (c.x * c.x + c.y * c.y).sqrt();
            assert!((0.45..=0.85).contains(&rho) && (0.05..=2.1).contains(&c.z));
            // The optical axis passes within target_offset of the stem axis.
            let f = p.forward().into_inner();
            let to_axis = -Vector3::new(c.x, c.y, 0.0);
            let along = to_axis.dot(&Vector3::new(f.x, f.y, 0.0)) / (f.x * f.x + f.y * f.y);
            let closest = Vector3::new(c.x + f.x * along, c.y + f.y * along, 0.0);
            assert!(closest.norm() <= 0.0801, "{}", closest.norm());
        }
    }

    #[test]
    fn robot_path_is_planar_and_split_over_distances() {
        let path = RobotPath::default();
        let v = path.views(21).unwrap();
        assert_eq!(v.len(), 21);
        assert_eq!(
            v.iter().filter(|x| x.path_distance == Some(0.4)).count(),
            11
        );
        for x in &v {
            let c = x.pose.centre();
            // Azimuth -90 deg: the plane y = -d, looking along +y.
            assert!((c.y + x.path_distance.unwrap()).abs() < 1e-12);
            let f = x.pose.forward();
            assert!((f.y - 1.0).abs() < 1e-12);
        }
        // Serpentine: consecutive frames are neighbours (<= one grid step apart).
        let first: Vec<_> = v.iter().filter(|x| x.path_distance == Some(0.4)).collect();
        for w in first.windows(2) {
            assert!(w[0].pose.centre_distance(&w[1].pose) <= 0.5 + 1e-9);
        }
    }
}
