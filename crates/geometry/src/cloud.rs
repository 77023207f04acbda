//! Organised point clouds: one 3D point per image pixel, NaN where the sensor had no return.
//!
//! Layout: `points[row * width + col]` (row-major, the image's own order), `[x, y, z]` in
//! metres, `f32` like PCD files and the network input. A pixel without a return holds
//! `[NaN, NaN, NaN]` (PCL's convention for organised clouds).
//!
//! Depth maps are z-depth in metres, also row-major; a depth `<= 0`, NaN or infinite means
//! "no return".

use crate::camera::Intrinsics;
use crate::pose::CameraPose;
use nalgebra::Point3;

/// Why a cloud or depth map was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CloudError {
    #[error("{what} has {got} values, expected {width} x {height} = {}", width * height)]
    WrongLength {
        what: &'static str,
        got: usize,
        width: usize,
        height: usize,
    },
}

/// The value of a pixel without a return.
pub const NO_RETURN: [f32; 3] = [f32::NAN, f32::NAN, f32::NAN];

/// An organised point cloud, `height x width` points, row-major (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct OrganisedCloud {
    width: usize,
    height: usize,
    points: Vec<[f32; 3]>,
}

/// True when the point is a real return (all three coordinates finite).
pub fn is_valid_point(p: &[f32; 3]) -> bool {
    p.iter().all(|v| v.is_finite())
}

impl OrganisedCloud {
    /// Wraps `points` (`height * width`, row-major). Errors on a length mismatch.
    pub fn new(width: usize, height: usize, points: Vec<[f32; 3]>) -> Result<Self, CloudError> {
        if points.len() != width * height {
            return Err(CloudError::WrongLength {
                what: "point list",
                got: points.len(),
                width,
                height,
            });
        }
        Ok(Self {
            width,
            height,
            points,
        })
    }

    /// A cloud with no returns at all.
    pub fn empty(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            points: vec![NO_RETURN; width * height],
        }
    }

    /// Back-projects a z-depth map (metres, `height x width` row-major, `<= 0`/NaN = none)
    /// through `camera`: the point of pixel `(col, row)` is on the ray through the pixel
    /// centre, OpenCV convention `(u, v) = (col, row)`. Result in the camera frame.
    pub fn from_depth(depth: &[f32], camera: &Intrinsics) -> Result<Self, CloudError> {
        let (width, height) = (camera.width() as usize, camera.height() as usize);
        if depth.len() != width * height {
            return Err(CloudError::WrongLength {
                what: "depth map",
                got: depth.len(),
                width,
                height,
            });
        }
        let points = depth
            .iter()
            .enumerate()
            .map(|(i, &d)| {
                if d.is_finite() && d > 0.0 {
                    let p = camera.unproject((i % width) as f64, (i / width) as f64, d as f64);
                    [p.x as f32, p.y as f32, p.z as f32]
                } else {
                    NO_RETURN
                }
            })
            .collect();
        Ok(Self {
            width,
            height,
            points,
        })
    }

    /// Number of columns.
    pub fn width(&self) -> usize {
        self.width
    }
    /// Number of rows.
    pub fn height(&self) -> usize {
        self.height
    }
    /// All points, row-major, `height * width`.
    pub fn points(&self) -> &[[f32; 3]] {
        &self.points
    }
    pub fn points_mut(&mut self) -> &mut [[f32; 3]] {
        &mut self.points
    }
    pub fn into_points(self) -> Vec<[f32; 3]> {
        self.points
    }
    /// The point of pixel `(col, row)`; `None` off the image.
    pub fn get(&self, col: usize, row: usize) -> Option<[f32; 3]> {
        (col < self.width && row < self.height).then(|| self.points[row * self.width + col])
    }
    /// Number of valid (finite) points.
    pub fn num_valid(&self) -> usize {
        self.points.iter().filter(|p| is_valid_point(p)).count()
    }

    /// The z coordinates as a depth map (metres, NaN where there is no return). Meaningful
    /// for a camera-frame cloud only.
    pub fn to_depth(&self) -> Vec<f32> {
        self.points
            .iter()
            .map(|p| if is_valid_point(p) { p[2] } else { f32::NAN })
            .collect()
    }

    /// Applies a rigid transform to every valid point (NaN points stay NaN). For a
    /// camera-frame cloud and the camera's pose this gives the world-frame cloud.
    /// Computed in f64, stored in f32.
    pub fn transformed(&self, pose: &CameraPose) -> Self {
        let points = self
            .points
            .iter()
            .map(|p| {
                if is_valid_point(p) {
                    let w = pose.camera_to_world_point(&Point3::new(
                        p[0] as f64,
                        p[1] as f64,
                        p[2] as f64,
                    ));
                    [w.x as f32, w.y as f32, w.z as f32]
                } else {
                    NO_RETURN
                }
            })
            .collect();
        Self {
            width: self.width,
            height: self.height,
            points,
        }
    }

    /// Shorthand for a camera-frame cloud: `transformed(pose)`.
    pub fn to_world(&self, pose: &CameraPose) -> Self {
        self.transformed(pose)
    }

    /// Back to the camera frame from a world-frame cloud: the inverse of [`Self::to_world`].
    pub fn to_camera(&self, pose: &CameraPose) -> Self {
        self.transformed(&CameraPose::from_isometry(pose.world_to_camera()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn depth_cloud_project_round_trip() {
        let cam = Intrinsics::new(50.0, 55.0, 15.5, 11.5, 32, 24).unwrap();
        let depth: Vec<f32> = (0..cam.num_pixels())
            .map(|i| match i % 7 {
                0 => 0.0,
                1 => f32::NAN,
                _ => 0.5 + (i as f32) * 0.003,
            })
            .collect();
        let cloud = OrganisedCloud::from_depth(&depth, &cam).unwrap();
        assert_eq!(
            cloud.num_valid(),
            depth.iter().filter(|d| **d > 0.0).count()
        );
        for row in 0..24 {
            for col in 0..32 {
                let p = cloud.get(col, row).unwrap();
                let d = depth[row * 32 + col];
                if d > 0.0 {
                    let (u, v) = cam
                        .project(&Point3::new(p[0] as f64, p[1] as f64, p[2] as f64))
                        .unwrap();
                    assert!((u - col as f64).abs() < 1e-4 && (v - row as f64).abs() < 1e-4);
                    assert_eq!(cam.pixel_of(u, v), Some((col as u32, row as u32)));
                    assert_eq!(p[2], d);
                } else {
                    assert!(p.iter().all(|v| v.is_nan()));
                }
            }
        }
        let back = cloud.to_depth();
        for (a, b) in back.iter().zip(&depth) {
            if *b > 0.0 {
                assert_eq!(a, b);
            } else {
                assert!(a.is_nan());
            }
        }
    }

    #[test]
    fn world_transform_round_trip() {
        let cam = Intrinsics::new(20.0, 20.0, 3.5, 2.5, 8, 6).unwrap();
        let depth = vec![1.0f32; 48];
        let cloud = OrganisedCloud::from_depth(&depth, &cam).unwrap();
        let pose = CameraPose::look_at(
            Point3::new(0.0, -1.0, 0.5),
            Point3::new(0.0, 0.0, 0.5),
            Vector3::z(),
        )
        .unwrap();
        let world = cloud.to_world(&pose);
        // Depth 1 along world +y from y = -1: every point has world y = 0.
        for p in world.points() {
            assert!(p[1].abs() < 1e-6);
        }
        let back = world.to_camera(&pose);
        for (a, b) in back.points().iter().zip(cloud.points()) {
            for k in 0..3 {
                assert!((a[k] - b[k]).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn wrong_lengths_are_errors() {
        let cam = Intrinsics::new(20.0, 20.0, 3.5, 2.5, 8, 6).unwrap();
        assert!(OrganisedCloud::from_depth(&[1.0; 47], &cam).is_err());
        assert!(OrganisedCloud::new(8, 6, vec![[0.0; 3]; 49]).is_err());
        assert_eq!(OrganisedCloud::empty(2, 3).num_valid(), 0);
    }
}
