//! Workspace normalisation: a world-frame organised cloud -> the 3-channel "XYZ image" that
//! MOT-DETR's second backbone reads.
//!
//! Exactly the authors' rule (reference notes, "Point-cloud normalisation"), applied to each
//! coordinate on its own:
//! 1. with [`WorkspaceLimits::abs_y`] (the real robot frame), `y` is replaced by `|y|` first;
//! 2. a value that is NaN, exactly `0.0`, or outside `[min, max]` becomes `0.0`;
//! 3. otherwise `(v - min) / (max - min)`, so `min -> 0.0` and `max -> 1.0`.
//!
//! Rule 2 is per coordinate, not per point: a point with x in range and z out of range keeps
//! its x channel. "Exactly 0" tests the raw value (after `|y|`), because the authors' clouds
//! mark missing returns with zeros as well as NaN. Arithmetic is f32 like theirs.

use crate::cloud::OrganisedCloud;
use serde::{Deserialize, Serialize};

/// Per-axis `[min, max]` limits (metres) of the robot's workspace, in the cloud's frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WorkspaceLimits {
    pub x: [f32; 2],
    pub y: [f32; 2],
    pub z: [f32; 2],
    /// Replace y by |y| before normalising (the real robot-base frame: the plant row is
    /// symmetric about the robot's x-z plane).
    pub abs_y: bool,
}

/// Why limits were refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LimitsError {
    #[error("workspace limit on {axis} must be finite with min < max, got [{min}, {max}]")]
    Invalid { axis: char, min: f32, max: f32 },
}

impl WorkspaceLimits {
    /// Custom limits; each axis needs finite `min < max`.
    pub fn new(x: [f32; 2], y: [f32; 2], z: [f32; 2], abs_y: bool) -> Result<Self, LimitsError> {
        let l = Self { x, y, z, abs_y };
        l.validate()?;
        Ok(l)
    }

    /// Checks every axis: finite, `min < max`.
    pub fn validate(&self) -> Result<(), LimitsError> {
        for (axis, [min, max]) in [('x', self.x), ('y', self.y), ('z', self.z)] {
            if !(min.is_finite() && max.is_finite() && min < max) {
                return Err(LimitsError::Invalid { axis, min, max });
            }
        }
        Ok(())
    }

    /// Synthetic data (plant frame: stem at the origin, z up, metres), the authors' values:
    /// x [-0.33775, 0.34639], y [-0.34417, 0.35452], z [-0.09238, 2.26342].
    pub const SYNTHETIC_PLANT: Self = Self {
        x: [-0.33775, 0.34639],
        y: [-0.34417, 0.35452],
        z: [-0.09238, 2.26342],
        abs_y: false,
    };

    /// Real data (robot-base frame, metres), the authors' values:
    /// x [-0.4, 0.8], |y| [0, 0.8], z [0.2, 1.5].
    pub const REAL_ROBOT: Self = Self {
        x: [-0.4, 0.8],
        y: [0.0, 0.8],
        z: [0.2, 1.5],
        abs_y: true,
    };

    /// Normalises one point `[x, y, z]` (see the module docs).
    pub fn normalise_point(&self, p: [f32; 3]) -> [f32; 3] {
        let y = if self.abs_y { p[1].abs() } else { p[1] };
        [
            normalise_value(p[0], self.x),
            normalise_value(y, self.y),
            normalise_value(p[2], self.z),
        ]
    }

    /// The XYZ image in CHW layout, what the network consumes:
    /// `out[c * H * W + row * W + col]`, `c` = 0 (x), 1 (y), 2 (z); length `3 * H * W`.
    pub fn normalise_chw(&self, cloud: &OrganisedCloud) -> Vec<f32> {
        let n = cloud.points().len();
        let mut out = vec![0.0f32; 3 * n];
        for (i, p) in cloud.points().iter().enumerate() {
            let q = self.normalise_point(*p);
            out[i] = q[0];
            out[n + i] = q[1];
            out[2 * n + i] = q[2];
        }
        out
    }

    /// The XYZ image in HWC layout: `out[(row * W + col) * 3 + c]`; length `3 * H * W`.
    pub fn normalise_hwc(&self, cloud: &OrganisedCloud) -> Vec<f32> {
        cloud
            .points()
            .iter()
            .flat_map(|p| self.normalise_point(*p))
            .collect()
    }
}

/// `(v - min) / (max - min)`, or 0 for NaN, exactly 0, or outside `[min, max]`.
pub fn normalise_value(v: f32, [min, max]: [f32; 2]) -> f32 {
    // `!(min <= v && v <= max)` is also true for NaN.
    if v == 0.0 || !(min <= v && v <= max) {
        0.0
    } else {
        (v - min) / (max - min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edge_cases() {
        let lim = [-0.5f32, 1.5];
        assert_eq!(normalise_value(-0.5, lim), 0.0);
        assert_eq!(normalise_value(1.5, lim), 1.0);
        assert_eq!(normalise_value(0.5, lim), 0.5);
        assert_eq!(normalise_value(0.0, lim), 0.0); // would be 0.25: zero means "no return"
        assert_eq!(normalise_value(-0.0, lim), 0.0);
        assert_eq!(normalise_value(f32::NAN, lim), 0.0);
        assert_eq!(normalise_value(1.5001, lim), 0.0);
        assert_eq!(normalise_value(-0.5001, lim), 0.0);
        assert_eq!(normalise_value(f32::INFINITY, lim), 0.0);
        assert_eq!(normalise_value(f32::NEG_INFINITY, lim), 0.0);
    }

    #[test]
    fn real_preset_uses_abs_y() {
        let r = WorkspaceLimits::REAL_ROBOT;
        let a = r.normalise_point([0.2, -0.4, 0.85]);
        let b = r.normalise_point([0.2, 0.4, 0.85]);
        assert_eq!(a, b);
        assert!(
            (a[0] - 0.5).abs() < 1e-6 && (a[1] - 0.5).abs() < 1e-6 && (a[2] - 0.5).abs() < 1e-6
        );
        assert_eq!(r.normalise_point([0.8, -0.8, 1.5]), [1.0, 1.0, 1.0]);
        // The synthetic preset does not fold y.
        let s = WorkspaceLimits::SYNTHETIC_PLANT;
        assert!(s.normalise_point([0.1, -0.1, 1.0])[1] < s.normalise_point([0.1, 0.1, 1.0])[1]);
        assert_eq!(s.normalise_point([0.1, -0.5, 1.0])[1], 0.0);
        assert!(s.normalise_point([0.1, -0.5, 1.0])[0] > 0.0); // per coordinate
    }

    #[test]
    fn layouts() {
        let cloud =
            OrganisedCloud::new(2, 1, vec![[0.1, 0.2, 0.3], [f32::NAN, f32::NAN, f32::NAN]])
                .unwrap();
        let lim = WorkspaceLimits::new([-1.0, 1.0], [-1.0, 1.0], [-1.0, 1.0], false).unwrap();
        let chw = lim.normalise_chw(&cloud);
        let hwc = lim.normalise_hwc(&cloud);
        assert_eq!(chw.len(), 6);
        assert!(
            (chw[0] - 0.55).abs() < 1e-6
                && (chw[2] - 0.6).abs() < 1e-6
                && (chw[4] - 0.65).abs() < 1e-6
        );
        assert_eq!([chw[1], chw[3], chw[5]], [0.0; 3]);
        assert_eq!(&hwc[..3], &[chw[0], chw[2], chw[4]]);
        assert_eq!(&hwc[3..], &[0.0; 3]);
    }

    #[test]
    fn bad_limits_refused() {
        assert!(WorkspaceLimits::new([1.0, 1.0], [0.0, 1.0], [0.0, 1.0], false).is_err());
        assert!(WorkspaceLimits::new([0.0, 1.0], [f32::NAN, 1.0], [0.0, 1.0], false).is_err());
        assert!(WorkspaceLimits::SYNTHETIC_PLANT.validate().is_ok());
        assert!(WorkspaceLimits::REAL_ROBOT.validate().is_ok());
    }
}
