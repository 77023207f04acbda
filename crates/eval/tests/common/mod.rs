//! A small generated dataset for the in-process tests: one test plant, rendered by the
//! synthetic-data crate in the real data's format.

use motdetr_geometry::Intrinsics;
use motdetr_synth::DropRule;
use motdetr_synth::dataset::{CameraMode, GenerateConfig, generate};
use std::path::{Path, PathBuf};

/// `views` views of 160 x 90 of one test plant (`camera`: robot paths or random 5-DoF
/// views), generated into `dir`/`name` and returned.
pub fn dataset(dir: &Path, name: &str, camera: CameraMode, views: usize) -> PathBuf {
    let out = dir.join(name);
    let (width, height) = (160, 90);
    let mut cfg = GenerateConfig::new(1, views, 3);
    cfg.camera = camera;
    cfg.intrinsics = Intrinsics::realsense_l515_960x540()
        .scaled(width as f64 / 960.0, height as f64 / 540.0)
        .unwrap();
    cfg.drop_rule = DropRule::for_image(width, height);
    cfg.background_plants = 0;
    cfg.test_plants = 1;
    cfg.val_fraction = 0.0;
    cfg.pcd = false;
    generate(&out, &cfg, &|_, _| {}).unwrap();
    out
}
