//! Pinhole camera intrinsics: projection of camera-frame points to pixels and back.
//!
//! # Conventions
//! * **Camera frame** (OpenCV): x right, y down, z forward (along the optical axis), metres.
//! * **Continuous image coordinates** (OpenCV): the *centre* of the pixel in column `col`,
//!   row `row` sits at `(u, v) = (col, row)`; the pixel covers `[col - 0.5, col + 0.5)`.
//!   The whole image spans `[-0.5, width - 0.5) x [-0.5, height - 0.5)`, and a principal
//!   point at the exact image centre is `((width - 1) / 2, (height - 1) / 2)`.
//!   The pixel that holds a continuous point is `(u.round(), v.round())` ([`Intrinsics::pixel_of`]).
//! * **Box coordinates** (COCO `bbox`, MOTChallenge rows) use the *pixel-edge* convention
//!   instead: pixel `col` covers `[col, col + 1)`, its centre is `col + 0.5`. So a box
//!   coordinate `x_box = u + 0.5`. [`Intrinsics::to_box_coords`] and
//!   [`Intrinsics::from_box_coords`] convert; `position.rs` documents which pixels a box holds.
//! * **Depth** is z-depth (the camera-frame z of the point), as RealSense and Open3D store it,
//!   not the distance along the ray.
//!
//! `project(unproject(u, v, z)) == (u, v)` up to rounding (tested).

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

/// Why a set of intrinsics was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraError {
    #[error("camera field `{field}` must be finite and > 0, got {value}")]
    NonPositive { field: &'static str, value: f64 },
    #[error("camera field `{field}` must be finite, got {value}")]
    NonFinite { field: &'static str, value: f64 },
    #[error("camera image size must be at least 1 x 1, got {width} x {height}")]
    EmptyImage { width: u32, height: u32 },
}

/// Pinhole intrinsics (no distortion: RealSense colour streams are rectified and the
/// synthetic renderer is an ideal pinhole).
///
/// Construct through [`Intrinsics::new`] (validated) or a preset; a deserialised value is
/// validated too (`#[serde(try_from)]`), so an impossible camera in a JSON file is an error.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "IntrinsicsFields", into = "IntrinsicsFields")]
pub struct Intrinsics {
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    width: u32,
    height: u32,
}

/// The serialised form: `{"fx":..,"fy":..,"cx":..,"cy":..,"width":..,"height":..}`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
struct IntrinsicsFields {
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    width: u32,
    height: u32,
}

impl TryFrom<IntrinsicsFields> for Intrinsics {
    type Error = CameraError;
    fn try_from(f: IntrinsicsFields) -> Result<Self, CameraError> {
        Intrinsics::new(f.fx, f.fy, f.cx, f.cy, f.width, f.height)
    }
}

impl From<Intrinsics> for IntrinsicsFields {
    fn from(c: Intrinsics) -> Self {
        IntrinsicsFields {
            fx: c.fx,
            fy: c.fy,
            cx: c.cx,
            cy: c.cy,
            width: c.width,
            height: c.height,
        }
    }
}

impl Intrinsics {
    /// Focal lengths `fx`, `fy` and principal point `cx`, `cy` in pixels (OpenCV convention,
    /// see the module docs), image size `width x height` in pixels.
    ///
    /// Errors when a focal length is not finite and positive, the principal point is not
    /// finite, or the image is empty.
    pub fn new(
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
        width: u32,
        height: u32,
    ) -> Result<Self, CameraError> {
        for (field, value) in [("fx", fx), ("fy", fy)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(CameraError::NonPositive { field, value });
            }
        }
        for (field, value) in [("cx", cx), ("cy", cy)] {
            if !value.is_finite() {
                return Err(CameraError::NonFinite { field, value });
            }
        }
        if width == 0 || height == 0 {
            return Err(CameraError::EmptyImage { width, height });
        }
        Ok(Self {
            fx,
            fy,
            cx,
            cy,
            width,
            height,
        })
    }

    /// Intel RealSense L515 colour stream at 960 x 540, the resolution of the paper's real data.
    ///
    /// **Nominal values, not a calibration**: a typical L515 colour stream at 1920 x 1080
    /// reports fx ≈ fy ≈ 1360 px and a principal point near the image centre (≈ 960, 540)
    /// (librealsense `rs2_intrinsics` of the colour profile; each unit differs by a few
    /// pixels). Halving for 960 x 540 gives fx = fy = 680, cx = 480, cy = 270. (An exact
    /// OpenCV-convention rescale would move the principal point by a quarter pixel, far below
    /// the unit-to-unit spread.) Horizontal field of view: 2 atan(480 / 680) ≈ 70.4°.
    /// Real data should carry its own intrinsics (`cameras/<name>.json`); this preset is what
    /// the synthetic renderer uses to look like the real camera.
    pub fn realsense_l515_960x540() -> Self {
        Self {
            fx: 680.0,
            fy: 680.0,
            cx: 480.0,
            cy: 270.0,
            width: 960,
            height: 540,
        }
    }

    pub fn fx(&self) -> f64 {
        self.fx
    }
    pub fn fy(&self) -> f64 {
        self.fy
    }
    pub fn cx(&self) -> f64 {
        self.cx
    }
    pub fn cy(&self) -> f64 {
        self.cy
    }
    /// Image width in pixels (number of columns).
    pub fn width(&self) -> u32 {
        self.width
    }
    /// Image height in pixels (number of rows).
    pub fn height(&self) -> u32 {
        self.height
    }
    /// Number of pixels, `width * height`.
    pub fn num_pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// The same camera for an image resized by `sx` horizontally and `sy` vertically, in the
    /// OpenCV convention (pixel centres move: `c' = (c + 0.5) * s - 0.5`). New size rounded.
    pub fn scaled(&self, sx: f64, sy: f64) -> Result<Self, CameraError> {
        Self::new(
            self.fx * sx,
            self.fy * sy,
            (self.cx + 0.5) * sx - 0.5,
            (self.cy + 0.5) * sy - 0.5,
            (self.width as f64 * sx).round() as u32,
            (self.height as f64 * sy).round() as u32,
        )
    }

    /// These intrinsics scaled to exactly `width x height` pixels (the focal lengths and
    /// principal point by `width / self.width` and `height / self.height`, the size as
    /// given rather than rounded): a camera for any image size, e.g. the L515 at 480 x 270.
    pub fn resized(&self, width: u32, height: u32) -> Result<Self, CameraError> {
        let s = self.scaled(
            width as f64 / self.width as f64,
            height as f64 / self.height as f64,
        )?;
        Self::new(s.fx, s.fy, s.cx, s.cy, width, height)
    }

    /// Projects a camera-frame point to continuous image coordinates `(u, v)`.
    ///
    /// `None` when the point is not in front of the camera (`z <= 0` or not finite).
    /// The result may lie outside the image; test with [`Intrinsics::contains`].
    pub fn project(&self, p: &Point3<f64>) -> Option<(f64, f64)> {
        if !(p.z > 0.0 && p.z.is_finite() && p.x.is_finite() && p.y.is_finite()) {
            return None;
        }
        Some((self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy))
    }

    /// The camera-frame point at image coordinates `(u, v)` with z-depth `depth` (metres).
    pub fn unproject(&self, u: f64, v: f64, depth: f64) -> Point3<f64> {
        Point3::from(self.ray(u, v) * depth)
    }

    /// The viewing ray through `(u, v)`, scaled so its z component is 1 (multiply by a
    /// z-depth to get the point). Normalise it for a unit direction (ray casting).
    pub fn ray(&self, u: f64, v: f64) -> Vector3<f64> {
        Vector3::new((u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0)
    }

    /// True when `(u, v)` lies on the image: `-0.5 <= u < width - 0.5`, likewise for `v`.
    pub fn contains(&self, u: f64, v: f64) -> bool {
        u >= -0.5 && u < self.width as f64 - 0.5 && v >= -0.5 && v < self.height as f64 - 0.5
    }

    /// `(col, row)` of the pixel holding `(u, v)`, or `None` off the image.
    pub fn pixel_of(&self, u: f64, v: f64) -> Option<(u32, u32)> {
        if !self.contains(u, v) {
            return None;
        }
        // `contains` guarantees u + 0.5 in [0, width): floor gives the pixel.
        Some(((u + 0.5).floor() as u32, (v + 0.5).floor() as u32))
    }

    /// OpenCV image coordinates -> box (pixel-edge) coordinates: `+ 0.5` on both axes.
    pub fn to_box_coords(u: f64, v: f64) -> (f64, f64) {
        (u + 0.5, v + 0.5)
    }

    /// Box (pixel-edge) coordinates -> OpenCV image coordinates: `- 0.5` on both axes.
    pub fn from_box_coords(x: f64, y: f64) -> (f64, f64) {
        (x - 0.5, y - 0.5)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resized_keeps_the_exact_size_and_scales_the_rest() {
        let l515 = Intrinsics::realsense_l515_960x540();
        let r = l515.resized(480, 270).unwrap();
        assert_eq!(r, l515.scaled(0.5, 0.5).unwrap());
        // A size whose scale does not round back to it.
        let odd = l515.resized(333, 187).unwrap();
        assert_eq!((odd.width(), odd.height()), (333, 187));
        assert!((odd.fx() - 680.0 * 333.0 / 960.0).abs() < 1e-12);
        assert!(l515.resized(0, 10).is_err());
    }

    #[test]
    fn impossible_cameras_are_errors() {
        assert!(Intrinsics::new(0.0, 1.0, 0.0, 0.0, 10, 10).is_err());
        assert!(Intrinsics::new(1.0, -1.0, 0.0, 0.0, 10, 10).is_err());
        assert!(Intrinsics::new(f64::NAN, 1.0, 0.0, 0.0, 10, 10).is_err());
        assert!(Intrinsics::new(1.0, 1.0, f64::INFINITY, 0.0, 10, 10).is_err());
        assert!(Intrinsics::new(1.0, 1.0, 0.0, 0.0, 0, 10).is_err());
        assert!(Intrinsics::new(1.0, 1.0, 0.0, 0.0, 10, 0).is_err());
        assert!(Intrinsics::new(1.0, 1.0, 5.0, 5.0, 10, 10).is_ok());
    }

    #[test]
    fn serde_round_trip_and_validation() {
        let cam = Intrinsics::realsense_l515_960x540();
        let json = serde_json::to_string(&cam).unwrap();
        assert_eq!(
            json,
            r#"{"fx":680.0,"fy":680.0,"cx":480.0,"cy":270.0,"width":960,"height":540}"#
        );
        let back: Intrinsics = serde_json::from_str(&json).unwrap();
        assert_eq!(back, cam);
        let bad = r#"{"fx":0.0,"fy":680.0,"cx":480.0,"cy":270.0,"width":960,"height":540}"#;
        let err = serde_json::from_str::<Intrinsics>(bad).unwrap_err();
        assert!(err.to_string().contains("fx"), "{err}");
    }

    #[test]
    fn projection_round_trip() {
        let cam = Intrinsics::new(600.0, 610.0, 319.5, 239.5, 640, 480).unwrap();
        for &(u, v, z) in &[
            (0.0, 0.0, 0.5),
            (319.5, 239.5, 1.0),
            (639.0, 479.0, 2.7),
            (-0.4, 100.25, 0.01),
        ] {
            let p = cam.unproject(u, v, z);
            assert!((p.z - z).abs() < 1e-12);
            let (u2, v2) = cam.project(&p).unwrap();
            assert!(
                (u - u2).abs() < 1e-9 && (v - v2).abs() < 1e-9,
                "{u} {v} -> {u2} {v2}"
            );
        }
        // Principal point projects from the optical axis.
        assert_eq!(
            cam.project(&Point3::new(0.0, 0.0, 3.0)),
            Some((319.5, 239.5))
        );
        assert_eq!(cam.project(&Point3::new(0.0, 0.0, -1.0)), None);
        assert_eq!(cam.project(&Point3::new(0.0, 0.0, 0.0)), None);
    }

    #[test]
    fn pixel_lookup_follows_opencv_centres() {
        let cam = Intrinsics::new(100.0, 100.0, 1.5, 1.5, 4, 4).unwrap();
        assert_eq!(cam.pixel_of(0.0, 0.0), Some((0, 0)));
        assert_eq!(cam.pixel_of(-0.5, -0.5), Some((0, 0)));
        assert_eq!(cam.pixel_of(0.49, 0.51), Some((0, 1)));
        assert_eq!(cam.pixel_of(3.49, 3.49), Some((3, 3)));
        assert_eq!(cam.pixel_of(3.5, 0.0), None);
        assert_eq!(cam.pixel_of(-0.51, 0.0), None);
        assert_eq!(Intrinsics::to_box_coords(0.0, 2.0), (0.5, 2.5));
    }

    #[test]
    fn scaling_keeps_the_image_centre() {
        let cam = Intrinsics::new(1360.0, 1360.0, 959.5, 539.5, 1920, 1080).unwrap();
        let half = cam.scaled(0.5, 0.5).unwrap();
        assert_eq!((half.width(), half.height()), (960, 540));
        assert!((half.cx() - 479.5).abs() < 1e-12 && (half.cy() - 269.5).abs() < 1e-12);
        assert_eq!(half.fx(), 680.0);
    }
}
