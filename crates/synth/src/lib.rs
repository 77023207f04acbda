//! Synthetic greenhouse tomato plants and a fast CPU RGB-D renderer (MOT-DETR's synthetic data).
//!
//! * [`params`], [`lsystem`], [`plant`] (with [`leaf`], [`truss`], [`organ`]): a seeded
//!   parametric L-system of the young greenhouse tomato (three leaves and one truss per
//!   phytomer) interpreted into organ geometry in the plant frame (stem at the origin, z up, m).
//! * [`scene`], [`primitive`], [`bvh`]: the plant, background plants and greenhouse scenery
//!   as analytic primitives (spheroid tomatoes, capsule stems, triangle leaflets) in a BVH.
//! * [`render`], [`shading`], [`label`]: the multi-threaded ray caster: RGB, z-depth and
//!   instance labels per pixel.
//! * [`viewpoints`]: the paper's random 5-DoF views and a robot-like planar path;
//!   [`robot_base`]: the robot-base frame the planar path's datasets are written in.
//! * [`ground_truth`]: tight boxes, visible fractions and the drop rule.
//! * [`mesh`]: triangulation of the scene and PLY export (what Open3D ray-casts);
//!   [`render_bench`]: the renderer timed against Open3D's ray caster in the same run.
//! * [`preview`]: depth colour maps and box overlays for people.
pub mod bvh;
pub mod dataset;
pub mod ground_truth;
pub mod label;
pub mod leaf;
pub mod lsystem;
pub mod mesh;
pub mod organ;
pub mod params;
pub mod plant;
pub mod preview;
pub mod primitive;
pub mod render;
pub mod render_bench;
pub mod robot_base;
pub mod scene;
pub mod shading;
pub mod truss;
pub mod viewpoints;
pub mod visibility;

pub use ground_truth::{DropRule, TomatoTruth, tomato_truths};
pub use label::Label;
pub use params::PlantParams;
pub use plant::Plant;
pub use render::{DepthAgreement, Frame, RenderOptions, render};
pub use scene::Scene;
pub use shading::Lighting;
pub use viewpoints::{RandomViews, RobotPath, Viewpoint};
