//! Each source in its own frame: random views are written in the plant frame with the
//! synthetic limits, robot grids in the robot-base frame with the real limits, and a view of
//! each source falls inside its own limits and outside the other source's.

use motdetr_data::{Dataset, FrameKind, WorldFrame};
use motdetr_geometry::{BoxXywh, Intrinsics, OrganisedCloud, WorkspaceLimits};
use motdetr_synth::DropRule;
use motdetr_synth::dataset::{
    CameraMode, GenerateConfig, generate, plant_to_world, plant_viewpoints,
};

fn config(camera: CameraMode) -> GenerateConfig {
    let mut cfg = GenerateConfig::new(2, 8, 21);
    cfg.camera = camera;
    cfg.intrinsics = Intrinsics::realsense_l515_960x540()
        .scaled(0.125, 0.125)
        .unwrap();
    cfg.drop_rule = DropRule::for_image(cfg.intrinsics.width(), cfg.intrinsics.height());
    cfg.background_plants = 1;
    cfg.pcd = false;
    cfg
}

/// Share of the points that `limits` keep on every axis (no coordinate zeroed).
fn kept(points: &[[f32; 3]], limits: &WorkspaceLimits) -> f64 {
    let valid: Vec<&[f32; 3]> = points.iter().filter(|p| p[2].is_finite()).collect();
    let inside = valid
        .iter()
        .filter(|p| limits.normalise_point(***p).iter().all(|&v| v > 0.0))
        .count();
    inside as f64 / valid.len().max(1) as f64
}

/// The world-frame points inside the view's tomato boxes.
fn tomato_points(cloud: &OrganisedCloud, boxes: &[BoxXywh]) -> Vec<[f32; 3]> {
    let mut out = Vec::new();
    for b in boxes {
        for row in b.y.floor() as usize..((b.y + b.h).ceil() as usize).min(cloud.height()) {
            for col in b.x.floor() as usize..((b.x + b.w).ceil() as usize).min(cloud.width()) {
                out.push(cloud.points()[row * cloud.width() + col]);
            }
        }
    }
    out
}

#[test]
fn each_source_is_written_in_its_own_frame_and_fits_its_own_limits() {
    let tmp = tempfile::tempdir().unwrap();
    let mut shares = Vec::new();
    for camera in [CameraMode::Random, CameraMode::Robot] {
        let cfg = config(camera);
        let dir = tmp.path().join(format!("{camera:?}"));
        generate(&dir, &cfg, &|_, _| {}).unwrap();
        let ds = Dataset::open(&dir).unwrap();
        let (own, other) = match camera {
            CameraMode::Random => (WorldFrame::SYNTHETIC_PLANT, WorldFrame::REAL_ROBOT_BASE),
            CameraMode::Robot => (WorldFrame::REAL_ROBOT_BASE, WorldFrame::SYNTHETIC_PLANT),
        };
        assert_eq!(ds.world_frame(), Some(&own), "{camera:?}");
        let description = ds.manifest().description.as_deref().unwrap();
        let frame = match camera {
            CameraMode::Random => "(plant frame)",
            CameraMode::Robot => "(robot-base frame)",
        };
        assert!(description.contains(frame), "{description}");
        // The poses written are the rendered (plant-frame) ones moved to the world frame.
        for p in 0..cfg.plants {
            let to_world = plant_to_world(&cfg, p);
            for (v, vp) in plant_viewpoints(&cfg, p).unwrap().iter().enumerate() {
                let written = ds
                    .camera(ds.index_of(&format!("plant_{p:03}_{v:05}")).unwrap())
                    .unwrap()
                    .pose;
                let expected = to_world * vp.pose.camera_to_world;
                assert!(
                    (written.camera_to_world.translation.vector - expected.translation.vector)
                        .norm()
                        < 1e-9
                        && written
                            .camera_to_world
                            .rotation
                            .angle_to(&expected.rotation)
                            < 1e-9,
                    "{camera:?} plant {p} view {v}"
                );
            }
        }
        let (mut all, mut fruit, mut centres) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..ds.len() {
            let view = ds.view(i).unwrap();
            let cloud = view.cloud_world().unwrap();
            let boxes: Vec<BoxXywh> = view.annotations.iter().map(|a| a.bbox).collect();
            all.extend_from_slice(cloud.points());
            fruit.extend(tomato_points(&cloud, &boxes));
            centres.extend(view.annotations.iter().map(|a| {
                let c = a.center_3d.unwrap();
                [c[0] as f32, c[1] as f32, c[2] as f32]
            }));
        }
        assert!(!centres.is_empty(), "{camera:?}: no tomatoes");
        for ax in 0..3 {
            let v: Vec<f32> = centres.iter().map(|c| c[ax]).collect();
            eprintln!(
                "DBG {camera:?} axis {ax}: {:.3} .. {:.3}",
                v.iter().cloned().fold(f32::INFINITY, f32::min),
                v.iter().cloned().fold(f32::NEG_INFINITY, f32::max)
            );
        }
        let share = |l: &WorldFrame| {
            (
                kept(&all, &l.limits),
                kept(&fruit, &l.limits),
                kept(&centres, &l.limits),
            )
        };
        let (mine, theirs) = (share(&own), share(&other));
        println!(
            "{camera:?} ({:?}): kept by own limits: points {:.3}, tomato-box points {:.3}, \
             tomato centres {:.3}; by the other's: {:.3}, {:.3}, {:.3}",
            own.frame, mine.0, mine.1, mine.2, theirs.0, theirs.1, theirs.2
        );
        shares.push((own.frame, mine, theirs));
    }
    for (frame, mine, theirs) in shares {
        match frame {
            // Random views by their own (synthetic) limits: every tomato centre inside, the
            // tomatoes' own points nearly all. By the real limits: the real z range (1.3 m)
            // is shorter than the plant's trusses (about 1.65 m), so the top ones fall out.
            FrameKind::Plant => {
                assert_eq!(mine.2, 1.0, "{mine:?}");
                assert!(mine.1 > 0.9, "{mine:?}");
                assert!(theirs.2 < mine.2 - 0.1, "{mine:?} vs {theirs:?}");
            }
            // Robot grids by their own (real) limits: the trusses within the arm's z range
            // [0.2, 1.5] m, most of them (robot_base.rs); the top trusses lie above it, as a
            // real plant's do. By the synthetic limits: the plant stands 0.6 m off the
            // origin in y, outside the synthetic y range, so hardly a tomato is kept.
            FrameKind::RobotBase => {
                assert!(mine.2 > 0.75 && mine.1 > 0.75, "{mine:?}");
                assert!(theirs.2 < 0.1 && theirs.1 < 0.1, "{theirs:?}");
            }
        }
    }
}

/// `frame: Some(Plant)` writes robot grids as they were before per-source frames: the plant
/// frame's poses with the synthetic limits. Random views have no robot-base frame.
#[test]
fn robot_grids_can_be_written_in_the_plant_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let mut cfg = config(CameraMode::Robot);
    cfg.frame = Some(FrameKind::Plant);
    let dir = tmp.path().join("plant-frame");
    generate(&dir, &cfg, &|_, _| {}).unwrap();
    let ds = Dataset::open(&dir).unwrap();
    assert_eq!(ds.world_frame(), Some(&WorldFrame::SYNTHETIC_PLANT));
    // The description names the frame written, not the camera's usual one.
    let description = ds.manifest().description.as_deref().unwrap();
    assert!(
        description.contains("robot-path (plant frame)"),
        "{description}"
    );
    let vp = &plant_viewpoints(&cfg, 0).unwrap()[0];
    let written = ds
        .camera(ds.index_of("plant_000_00000").unwrap())
        .unwrap()
        .pose;
    assert!(
        (written.camera_to_world.translation.vector - vp.pose.camera_to_world.translation.vector)
            .norm()
            < 1e-9
    );
    let mut random = config(CameraMode::Random);
    random.frame = Some(FrameKind::RobotBase);
    let err = generate(&tmp.path().join("refused"), &random, &|_, _| {}).unwrap_err();
    assert!(err.to_string().contains("frame"), "{err}");
}
