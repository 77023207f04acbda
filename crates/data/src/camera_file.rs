//! `cameras/<name>.json`: a view's intrinsics and pose, the compact form's camera part.
//!
//! ```json
//! {"intrinsics": {"fx": 680.0, "fy": 680.0, "cx": 480.0, "cy": 270.0, "width": 960, "height": 540},
//!  "pose": {"translation": [x, y, z], "rotation_wxyz": [qw, qx, qy, qz]},
//!  "depth_scale_m": 0.001}
//! ```
//! `pose` is camera -> world (OpenCV camera axes); `depth_scale_m` is metres per unit of the
//! depth PNG. Both structs validate on reading (an impossible camera is an error naming
//! the file).

use crate::atomic::{read_bytes, write_atomic};
use crate::error::{DataError, Result};
use crate::png_io::DEPTH_SCALE_M;
use motdetr_geometry::{CameraPose, Intrinsics};
use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraFile {
    pub intrinsics: Intrinsics,
    pub pose: CameraPose,
    #[serde(default = "default_scale")]
    pub depth_scale_m: f64,
}

fn default_scale() -> f64 {
    DEPTH_SCALE_M
}

impl CameraFile {
    pub fn new(intrinsics: Intrinsics, pose: CameraPose) -> Self {
        Self {
            intrinsics,
            pose,
            depth_scale_m: DEPTH_SCALE_M,
        }
    }

    pub fn read(path: &Path) -> Result<Self> {
        let bytes = read_bytes(path)?;
        let c: CameraFile = serde_json::from_slice(&bytes).map_err(|e| DataError::json(path, e))?;
        if !(c.depth_scale_m.is_finite() && c.depth_scale_m > 0.0) {
            return Err(DataError::invalid(
                path,
                "depth_scale_m",
                format!("must be > 0, got {}", c.depth_scale_m),
            ));
        }
        Ok(c)
    }

    pub fn write(&self, path: &Path) -> Result<()> {
        let bytes = serde_json::to_vec_pretty(self).map_err(|e| DataError::json(path, e))?;
        write_atomic(path, &bytes)
    }
}
