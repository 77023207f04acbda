//! Camera poses: rigid transforms (SE(3)) from the camera frame to the world frame.
//!
//! # Conventions
//! * The camera frame is OpenCV's: x right, y down, z forward (see `camera.rs`).
//! * A [`CameraPose`] holds `camera_to_world`: `p_world = R * p_camera + t`, where the
//!   columns of `R` are the camera axes written in world coordinates and `t` is the camera
//!   centre in the world. "World" is whatever frame the data set uses: the plant frame of the
//!   synthetic data (stem at the origin, z up) or the robot-base frame of the real data.
//! * The PCD `VIEWPOINT` field (`tx ty tz qw qx qy qz`, PCL's sensor origin and orientation)
//!   stores exactly this transform: the points in the file are in the camera frame and
//!   `VIEWPOINT` moves them to the world, as in the authors' real data.
//! * JSON form: `{"translation": [x, y, z], "rotation_wxyz": [qw, qx, qy, qz]}`, metres.
//!   Quaternions are normalised on reading; a zero or non-finite one is an error.

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, Unit, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Why a pose could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseError {
    #[error("pose field `{field}` has a non-finite value")]
    NonFinite { field: &'static str },
    #[error("pose quaternion (w x y z) = {0:?} has zero length")]
    ZeroQuaternion([f64; 4]),
    #[error("look-at: eye and target coincide")]
    EyeAtTarget,
    #[error("look-at: the up vector is parallel to the viewing direction (or zero)")]
    UpParallelToView,
}

/// The pose of a camera: the transform from its frame to the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "PoseFields", into = "PoseFields")]
pub struct CameraPose {
    /// `p_world = camera_to_world * p_camera`.
    pub camera_to_world: Isometry3<f64>,
}

/// The serialised form (see the module docs).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
struct PoseFields {
    translation: [f64; 3],
    rotation_wxyz: [f64; 4],
}

impl TryFrom<PoseFields> for CameraPose {
    type Error = PoseError;
    fn try_from(f: PoseFields) -> Result<Self, PoseError> {
        CameraPose::from_translation_quaternion(f.translation, f.rotation_wxyz)
    }
}

impl From<CameraPose> for PoseFields {
    fn from(p: CameraPose) -> Self {
        let v = p.to_viewpoint();
        PoseFields {
            translation: [v[0], v[1], v[2]],
            rotation_wxyz: [v[3], v[4], v[5], v[6]],
        }
    }
}

impl Default for CameraPose {
    fn default() -> Self {
        Self::identity()
    }
}

impl CameraPose {
    /// Camera frame = world frame.
    pub fn identity() -> Self {
        Self {
            camera_to_world: Isometry3::identity(),
        }
    }

    pub fn from_isometry(camera_to_world: Isometry3<f64>) -> Self {
        Self { camera_to_world }
    }

    /// From the camera centre `t` (world, metres) and the rotation quaternion `(w, x, y, z)`
    /// of camera -> world. The quaternion is normalised; zero or non-finite is an error.
    pub fn from_translation_quaternion(t: [f64; 3], wxyz: [f64; 4]) -> Result<Self, PoseError> {
        if t.iter().any(|v| !v.is_finite()) {
            return Err(PoseError::NonFinite {
                field: "translation",
            });
        }
        if wxyz.iter().any(|v| !v.is_finite()) {
            return Err(PoseError::NonFinite { field: "rotation" });
        }
        let q = Quaternion::new(wxyz[0], wxyz[1], wxyz[2], wxyz[3]);
        if q.norm() < 1e-12 {
            return Err(PoseError::ZeroQuaternion(wxyz));
        }
        // A quaternion that is already unit (to rounding) is kept bit for bit, so a pose
        // survives a JSON / VIEWPOINT round trip exactly.
        let rotation = if (q.norm() - 1.0).abs() < 1e-12 {
            UnitQuaternion::new_unchecked(q)
        } else {
            UnitQuaternion::from_quaternion(q)
        };
        Ok(Self {
            camera_to_world: Isometry3::from_parts(Translation3::new(t[0], t[1], t[2]), rotation),
        })
    }

    /// From PCD's `VIEWPOINT tx ty tz qw qx qy qz`.
    pub fn from_viewpoint(v: [f64; 7]) -> Result<Self, PoseError> {
        Self::from_translation_quaternion([v[0], v[1], v[2]], [v[3], v[4], v[5], v[6]])
    }

    /// To PCD's `VIEWPOINT tx ty tz qw qx qy qz`. The quaternion sign is chosen with
    /// `qw >= 0` so equal poses write equal text.
    pub fn to_viewpoint(&self) -> [f64; 7] {
        let t = self.camera_to_world.translation.vector;
        let mut q = *self.camera_to_world.rotation.quaternion();
        if q.w < 0.0 {
            q = -q;
        }
        [t.x, t.y, t.z, q.w, q.i, q.j, q.k]
    }

    /// A camera at `eye` looking at `target`, with image "up" (= -y of the camera) as close
    /// to `up` as possible. Camera axes (OpenCV): z = towards the target, x = z × up (right
    /// in the image), y = z × x (down in the image).
    pub fn look_at(
        eye: Point3<f64>,
        target: Point3<f64>,
        up: Vector3<f64>,
    ) -> Result<Self, PoseError> {
        if !(eye
            .coords
            .iter()
            .chain(target.coords.iter())
            .chain(up.iter()))
        .all(|v| v.is_finite())
        {
            return Err(PoseError::NonFinite { field: "look_at" });
        }
        let forward = target - eye;
        if forward.norm() < 1e-12 {
            return Err(PoseError::EyeAtTarget);
        }
        let z = forward.normalize();
        let x = z.cross(&up);
        if x.norm() < 1e-9 * up.norm().max(1e-300) || up.norm() < 1e-12 {
            return Err(PoseError::UpParallelToView);
        }
        let x = x.normalize();
        let y = z.cross(&x);
        let r =
            nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[x, y, z]));
        Ok(Self {
            camera_to_world: Isometry3::from_parts(
                Translation3::from(eye.coords),
                UnitQuaternion::from_rotation_matrix(&r),
            ),
        })
    }

    /// The camera centre in world coordinates.
    pub fn centre(&self) -> Point3<f64> {
        Point3::from(self.camera_to_world.translation.vector)
    }

    /// The optical axis (camera +z) in world coordinates, unit length.
    pub fn forward(&self) -> Unit<Vector3<f64>> {
        Unit::new_unchecked(self.camera_to_world.rotation * Vector3::z())
    }

    /// `world -> camera`.
    pub fn world_to_camera(&self) -> Isometry3<f64> {
        self.camera_to_world.inverse()
    }

    /// A camera-frame point in world coordinates.
    pub fn camera_to_world_point(&self, p: &Point3<f64>) -> Point3<f64> {
        self.camera_to_world * p
    }

    /// A world point in camera coordinates.
    pub fn world_to_camera_point(&self, p: &Point3<f64>) -> Point3<f64> {
        self.camera_to_world.inverse_transform_point(p)
    }

    /// Euclidean distance between the two camera centres (metres): the frame-to-frame
    /// distance that Real-Sort minimises.
    pub fn centre_distance(&self, other: &CameraPose) -> f64 {
        (self.centre() - other.centre()).norm()
    }

    /// Rotation angle between the two camera orientations (radians).
    pub fn angle_to(&self, other: &CameraPose) -> f64 {
        self.camera_to_world
            .rotation
            .angle_to(&other.camera_to_world.rotation)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &Vector3<f64>, b: &Vector3<f64>) -> bool {
        (a - b).norm() < 1e-9
    }

    #[test]
    fn look_at_axes_are_opencv() {
        // Camera 1 m in front of the stem (on -y), looking at it, z up.
        let eye = Point3::new(0.0, -1.0, 0.5);
        let target = Point3::new(0.0, 0.0, 0.5);
        let pose = CameraPose::look_at(eye, target, Vector3::z()).unwrap();
        let r = pose.camera_to_world.rotation;
        assert!(close(&(r * Vector3::z()), &Vector3::new(0.0, 1.0, 0.0))); // forward
        assert!(close(&(r * Vector3::x()), &Vector3::new(1.0, 0.0, 0.0))); // right
        assert!(close(&(r * Vector3::y()), &Vector3::new(0.0, 0.0, -1.0))); // down
        // The target is on the optical axis at distance 1.
        let t_cam = pose.world_to_camera_point(&target);
        assert!(close(&t_cam.coords, &Vector3::new(0.0, 0.0, 1.0)));
        // A point above the target appears above the image centre (negative camera y).
        let above = pose.world_to_camera_point(&Point3::new(0.0, 0.0, 0.7));
        assert!(above.y < 0.0);
        assert!((pose.centre() - eye).norm() < 1e-12);
    }

    #[test]
    fn look_at_rejects_degenerate_input() {
        let p = Point3::new(0.0, 0.0, 0.0);
        assert_eq!(
            CameraPose::look_at(p, p, Vector3::z()),
            Err(PoseError::EyeAtTarget)
        );
        assert_eq!(
            CameraPose::look_at(p, Point3::new(0.0, 0.0, 1.0), Vector3::z()),
            Err(PoseError::UpParallelToView)
        );
        assert!(CameraPose::look_at(p, Point3::new(f64::NAN, 0.0, 1.0), Vector3::z()).is_err());
    }

    #[test]
    fn viewpoint_round_trip() {
        let pose = CameraPose::look_at(
            Point3::new(0.3, -0.6, 1.1),
            Point3::new(0.02, 0.01, 0.9),
            Vector3::z(),
        )
        .unwrap();
        let v = pose.to_viewpoint();
        assert!(v[3] >= 0.0);
        let back = CameraPose::from_viewpoint(v).unwrap();
        assert_eq!(back.to_viewpoint(), v, "exact round trip");
        let p = Point3::new(0.1, -0.2, 0.7);
        assert!((pose.camera_to_world_point(&p) - back.camera_to_world_point(&p)).norm() < 1e-12);
        // Unnormalised quaternions are accepted and normalised; zero is refused.
        let scaled = CameraPose::from_viewpoint([0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0]).unwrap();
        assert_eq!(scaled, CameraPose::identity());
        assert!(CameraPose::from_viewpoint([0.0; 7]).is_err());
    }

    #[test]
    fn serde_round_trip() {
        let pose = CameraPose::from_translation_quaternion(
            [1.0, 2.0, 3.0],
            [0.5f64.sqrt(), 0.0, 0.0, 0.5f64.sqrt()],
        )
        .unwrap();
        let json = serde_json::to_string(&pose).unwrap();
        assert!(json.contains("\"translation\":[1.0,2.0,3.0]"), "{json}");
        let back: CameraPose = serde_json::from_str(&json).unwrap();
        assert!(back.angle_to(&pose) < 1e-12 && back.centre_distance(&pose) < 1e-12);
        assert!(
            serde_json::from_str::<CameraPose>(
                r#"{"translation":[0,0,0],"rotation_wxyz":[0,0,0,0]}"#
            )
            .is_err()
        );
    }

    #[test]
    fn transforms_are_inverse() {
        let pose = CameraPose::look_at(
            Point3::new(-0.4, 0.5, 0.2),
            Point3::new(0.0, 0.0, 1.0),
            Vector3::z(),
        )
        .unwrap();
        let p = Point3::new(0.05, -0.1, 0.6);
        let w = pose.camera_to_world_point(&p);
        assert!((pose.world_to_camera_point(&w) - p).norm() < 1e-12);
        assert!((pose.world_to_camera() * w - p).norm() < 1e-12);
        assert!(
            (pose.forward().into_inner() - pose.camera_to_world.rotation * Vector3::z()).norm()
                < 1e-12
        );
    }
}
