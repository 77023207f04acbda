//! The robot-base frame of the robot-grid data (`generate --camera robot`), the stand-in
//! for the real data's frame.
//!
//! The paper's real views are in the base frame of the ABB IRB1200 on its rail cart, with
//! the real workspace limits x [-0.4, 0.8], |y| [0, 0.8], z [0.2, 1.5] (reference notes).
//! Those limits fix the layout the robot sees: the plant row along x, the plants at
//! positive or negative y (hence `|y|`: one side or the other of the rail), z up. The paper
//! gives no distances but the camera's 0.4 m and 0.6 m from the plant, so the placement
//! below is ours, chosen so that the robot's view of a synthetic plant falls inside the real
//! limits as the real plants do:
//!
//! * no rotation but about z: the side of the plant the grid looks at faces the robot, i.e.
//!   the grid's optical axis is the base's +y;
//! * the stem at x = 0.2 m, the middle of the x limits (the plant's ±0.34 m fits);
//! * the stem at y = 0.6 m: the 0.6 m grid's camera plane then passes through the base
//!   (y = 0), the 0.4 m grid's is 0.2 m in front of it, within the arm's 0.7 m reach; the
//!   front of the plant (about 0.34 m before the stem) is inside the limits, and the limit
//!   |y| <= 0.8 keeps 0.2 m behind the stem, as the real limits cut away the row behind;
//! * the stem base 0.1 m below the base (z = -0.1 m): the synthetic trusses hang at about
//!   0.25-1.9 m above the stem base, 1.65 m of plant for the limits' 1.3 m of z [0.2, 1.5];
//!   this puts all but the top trusses inside, as the arm's reach covers part of a real
//!   plant (measured: 81 % of a robot grid's tomato centres inside the real limits, all of
//!   a random set's inside the synthetic ones; crates/synth/tests/frames.rs).
//!
//! Only the poses and the `center_3d` of the annotations change frame: the clouds are stored
//! in the camera frame, and the renders are the plant-frame renders, unchanged.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// Where the stem base of the robot-grid plant stands in the robot-base frame (m).
pub const STEM_IN_ROBOT_BASE: [f64; 3] = [0.2, 0.6, -0.1];

/// The plant -> robot-base transform for a robot grid whose camera stands at `azimuth`
/// (radians, [`crate::RobotPath::azimuth`]) around the stem: the grid's viewing direction
/// `(-cos azimuth, -sin azimuth, 0)` becomes the base's +y, then the stem moves to
/// [`STEM_IN_ROBOT_BASE`]. `p_base = T * p_plant`.
pub fn plant_to_robot_base(azimuth: f64) -> Isometry3<f64> {
    // The viewing direction has angle azimuth + pi; +y has angle pi / 2.
    let turn = std::f64::consts::FRAC_PI_2 - (azimuth + std::f64::consts::PI);
    let [x, y, z] = STEM_IN_ROBOT_BASE;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), turn),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn the_grid_looks_along_plus_y_at_the_stem() {
        for azimuth in [-std::f64::consts::FRAC_PI_2, 0.0, 1.0, 4.0] {
            let t = plant_to_robot_base(azimuth);
            let towards = Vector3::new(-azimuth.cos(), -azimuth.sin(), 0.0);
            let v = t * towards;
            assert!((v - Vector3::y()).norm() < 1e-12, "{azimuth}: {v}");
            let stem = t * Point3::origin();
            assert_eq!(
                [stem.x, stem.y, stem.z].map(|c| (c * 1e9).round() / 1e9),
                STEM_IN_ROBOT_BASE
            );
            // z stays up
            assert!((t * Vector3::z() - Vector3::z()).norm() < 1e-12);
        }
    }
}
