//! The world frame of a dataset: which frame its camera poses (and `center_3d`) are in, and
//! the workspace limits that normalise its clouds for the network.
//!
//! The paper trains on two sources at once, each in its own frame: synthetic views in the
//! plant frame (stem base at the origin, z up) with the synthetic limits, real views in the
//! robot-base frame with the real limits (reference notes, "Point-cloud normalisation"). A
//! dataset records its frame in `dataset.json` (`world_frame`), so a training run and an
//! evaluation read each dataset's own limits. A dataset written before the field existed has
//! none: its readers fall back to a limit given by the user (`train --limits`, default the
//! synthetic plant frame's, which is what every run did before).

use motdetr_geometry::WorkspaceLimits;
use serde::{Deserialize, Serialize};

/// Which frame the poses are in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum FrameKind {
    /// The plant frame of the synthetic data: stem base at the origin, z up, metres.
    Plant,
    /// A robot's base frame (the real data's): z up, the plant row along x, the plants at
    /// positive or negative y (the real limits fold y as `|y|`), metres.
    RobotBase,
}

impl FrameKind {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Plant => "plant",
            Self::RobotBase => "robot_base",
        }
    }
}

/// A dataset's world frame and its workspace limits (`dataset.json`'s `world_frame`):
/// `{"frame": "robot_base", "limits": {"x": [-0.4, 0.8], "y": [0.0, 0.8], "z": [0.2, 1.5],
/// "abs_y": true}}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WorldFrame {
    pub frame: FrameKind,
    pub limits: WorkspaceLimits,
}

impl WorldFrame {
    /// The synthetic data's plant frame with the authors' synthetic limits.
    pub const SYNTHETIC_PLANT: Self = Self {
        frame: FrameKind::Plant,
        limits: WorkspaceLimits::SYNTHETIC_PLANT,
    };
    /// The real data's robot-base frame with the authors' real limits.
    pub const REAL_ROBOT_BASE: Self = Self {
        frame: FrameKind::RobotBase,
        limits: WorkspaceLimits::REAL_ROBOT,
    };

    /// The frame of `kind` with the authors' limits for it ([`Self::SYNTHETIC_PLANT`],
    /// [`Self::REAL_ROBOT_BASE`]).
    pub fn standard(kind: FrameKind) -> Self {
        match kind {
            FrameKind::Plant => Self::SYNTHETIC_PLANT,
            FrameKind::RobotBase => Self::REAL_ROBOT_BASE,
        }
    }
}
