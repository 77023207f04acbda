//! A tiny fake dataset: plants seen from a robot-like path and from random 5-DoF views.
#![allow(dead_code)]

use motdetr_data::{
    CaptureKind, DatasetWriter, DepthMap, RgbImage, SeqId, Split, ViewAnnotation, ViewRecord,
    WriterOptions,
};
use motdetr_geometry::{BoxXywh, CameraPose, Intrinsics};
use nalgebra::{Point3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;

pub fn small_camera() -> Intrinsics {
    Intrinsics::new(30.0, 30.0, 15.5, 11.5, 32, 24).unwrap()
}

/// One view of `plant`: camera `eye` looking at the stem, depth 0.4..0.6 with holes,
/// 3 annotated tomatoes whose track ids depend on the plant.
#[allow(clippy::too_many_arguments)]
pub fn make_view(
    name: &str,
    plant: &str,
    split: Split,
    capture: CaptureKind,
    seq: Option<&str>,
    frame: u32,
    eye: Point3<f64>,
    rng: &mut ChaCha8Rng,
) -> ViewRecord {
    let cam = small_camera();
    let pose =
        CameraPose::look_at(eye, Point3::new(0.0, 0.0, eye.z * 0.9 + 0.05), Vector3::z()).unwrap();
    let (w, h) = (cam.width(), cam.height());
    let depth: Vec<f32> = (0..w * h)
        .map(|_| {
            if rng.random::<f64>() < 0.1 {
                0.0
            } else {
                0.4 + 0.2 * rng.random::<f32>()
            }
        })
        .collect();
    let rgb: Vec<u8> = (0..w * h * 3).map(|_| rng.random::<u8>()).collect();
    let annotations = (0..3)
        .map(|k| {
            let mut a = ViewAnnotation::tomato(
                100 + k as i64 + (rng.random::<f64>() < 0.5) as i64 * 3,
                BoxXywh::new(
                    1.0 + 8.0 * k as f64,
                    2.0 + rng.random::<f64>() * 5.0,
                    4.0 + rng.random::<f64>(),
                    5.0,
                ),
            );
            a.visible_fraction = Some(rng.random::<f64>());
            a.center_3d = Some([0.01 * k as f64, 0.02, 0.9]);
            a.radius = Some(0.03);
            a
        })
        .collect::<Vec<_>>();
    // Distinct track ids within a view.
    let mut annotations = annotations;
    annotations.sort_by_key(|a| a.track_id);
    annotations.dedup_by_key(|a| a.track_id);
    ViewRecord {
        name: name.to_string(),
        plant: plant.to_string(),
        split,
        seq: seq.map(SeqId::from),
        frame: Some(frame),
        capture: Some(capture),
        intrinsics: cam,
        pose,
        rgb: RgbImage::new(w, h, rgb).unwrap(),
        depth: Some(DepthMap::new(w, h, depth).unwrap()),
        cloud: None,
        annotations,
    }
}

/// Plants `p0` (train pool) and `p1`, `p2` (test). Each test plant has a robot path at two
/// distances (`n_path` views each) and `n_random` random views.
pub fn all_views(n_path: usize, n_random: usize, seed: u64) -> Vec<ViewRecord> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut views = Vec::new();
    for (plant, split) in [
        ("p0", Split::Train),
        ("p1", Split::Test),
        ("p2", Split::Test),
    ] {
        for (di, dist) in [0.4, 0.6].into_iter().enumerate() {
            let seq = format!("{plant}_d{}", (dist * 100.0) as u32);
            for k in 0..n_path {
                // 2-DoF planar grid in front of the plant (x, z), fixed distance (-y).
                let (gx, gz) = ((k % 5) as f64, (k / 5) as f64);
                let eye = Point3::new(-0.2 + 0.1 * gx, -dist, 0.5 + 0.1 * gz);
                let split = if split == Split::Train && k % 4 == 3 {
                    Split::Val
                } else {
                    split
                };
                views.push(make_view(
                    &format!("{plant}_path{di}_{k:03}"),
                    plant,
                    split,
                    CaptureKind::RobotPath,
                    Some(&seq),
                    k as u32,
                    eye,
                    &mut rng,
                ));
            }
        }
        for k in 0..n_random {
            let a = rng.random::<f64>() * std::f64::consts::TAU;
            let r = 0.3 + 0.4 * rng.random::<f64>();
            let eye = Point3::new(r * a.cos(), r * a.sin(), 0.2 + 1.2 * rng.random::<f64>());
            views.push(make_view(
                &format!("{plant}_rand_{k:03}"),
                plant,
                split,
                CaptureKind::Random5Dof,
                None,
                k as u32,
                eye,
                &mut rng,
            ));
        }
    }
    views
}

pub fn write_dataset(dir: &Path, views: &[ViewRecord], options: WriterOptions) {
    let w = DatasetWriter::create(dir, options).unwrap();
    for v in views {
        w.add_view(v).unwrap();
    }
    w.finish().unwrap();
}
