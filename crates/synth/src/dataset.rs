//! Generating a synthetic dataset: plants -> scenes -> viewpoints -> renders -> ground truth,
//! written through the data crate's [`DatasetWriter`] (RGB PNG, 16-bit depth PNG, binary
//! PCD in the camera frame with the pose as `VIEWPOINT`, camera JSON, COCO with `seq` =
//! plant name and `track_id`).
//!
//! Frames: random views are written in the plant frame (stem base at the origin, z up) and
//! the manifest records it with the synthetic workspace limits; robot grids are rendered in
//! the plant frame too, but their poses and `center_3d` are written in the robot-base frame
//! of [`crate::robot_base`], recorded with the real data's limits, as the real data is.
//!
//! Seeds: plant `p` is generated from `mix_seed(seed, p)`; its views, lights and background
//! plants from seeds derived from that, so a dataset is reproducible byte for byte and a
//! plant's views do not change when more plants are added.
//! Splits follow the data crate's convention ([`SplitPlan`]): whole test plants, and a
//! seeded val fraction of each pool plant's views.
//!
//! Views are rendered and written in parallel (rayon); the writer is thread-safe and sorts
//! by name, so the output does not depend on the thread count. Nothing is written before
//! every input is checked. The dataset is written into a temporary sibling
//! (`.<name>.generating`) and swapped in at the end (`motdetr_data::replace`): the output
//! folder is either the complete new dataset or as it was, and with `overwrite` only an
//! earlier dataset is replaced (whole: a smaller rerun leaves no earlier view's file).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use motdetr_data::replace::{checked_out, write_dir};
use motdetr_data::split::{SplitPlan, mix_seed};
use motdetr_data::{
    CaptureKind, DataError, DatasetWriter, DepthMap, FrameKind, Manifest, RgbImage, SeqId, Split,
    ViewAnnotation, ViewRecord, WorldFrame, WriterOptions,
};
use motdetr_geometry::{CameraPose, Intrinsics, PoseError};
use nalgebra::{Isometry3, Point3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::ground_truth::{DropRule, TomatoTruth, tomato_truths};
use crate::params::PlantParams;
use crate::plant::Plant;
use crate::render::{Frame, RenderOptions, render};
use crate::scene::Scene;
use crate::shading::Lighting;
use crate::viewpoints::{RandomViews, RobotPath, Viewpoint};

/// Which viewpoints to render.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum CameraMode {
    /// The paper's random 5-DoF views ([`RandomViews`]).
    Random,
    /// Robot-like planar grids at 0.4 m and 0.6 m ([`RobotPath`]), written in the
    /// robot-base frame ([`crate::robot_base`]).
    Robot,
}

impl CameraMode {
    /// The frame and limits a dataset of this mode is written in.
    pub fn world_frame(self) -> WorldFrame {
        match self {
            Self::Random => WorldFrame::SYNTHETIC_PLANT,
            Self::Robot => WorldFrame::REAL_ROBOT_BASE,
        }
    }
}

/// `dataset.json`'s description: plants, views, camera, the frame the poses are written in
/// (the one `world_frame` records: `--frame` can put robot grids in the plant frame), image
/// size and seed.
fn description(cfg: &GenerateConfig) -> String {
    let frame = match cfg.world_frame().frame {
        FrameKind::Plant => "plant frame",
        FrameKind::RobotBase => "robot-base frame",
    };
    let camera = match cfg.camera {
        CameraMode::Random => "random 5-DoF",
        CameraMode::Robot => "robot-path",
    };
    format!(
        "{} synthetic plants x {} {camera} ({frame}) views, {}x{}, seed {}",
        cfg.plants,
        cfg.views_per_plant,
        cfg.intrinsics.width(),
        cfg.intrinsics.height(),
        cfg.seed
    )
}

/// Why generation failed.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    #[error("invalid setting `{field}`: {message}")]
    Config {
        field: &'static str,
        message: String,
    },
    #[error(transparent)]
    Data(#[from] DataError),
    #[error("viewpoint of plant {plant}: {source}")]
    Pose {
        plant: String,
        #[source]
        source: PoseError,
    },
}

/// Everything that defines a generated dataset.
#[derive(Debug, Clone)]
pub struct GenerateConfig {
    pub plants: usize,
    pub views_per_plant: usize,
    pub seed: u64,
    pub camera: CameraMode,
    pub intrinsics: Intrinsics,
    pub background_plants: usize,
    pub params: PlantParams,
    pub render: RenderOptions,
    pub drop_rule: DropRule,
    /// Number of test plants (the paper: 5 of 50).
    pub test_plants: usize,
    /// Share of each pool plant's views that go to val (the paper: 0.05).
    pub val_fraction: f64,
    /// Write PCD files (the real data's format; 8.3 MB a view at 960 x 540).
    pub pcd: bool,
    /// Replace the output folder when it is an earlier dataset (it holds `dataset.json`);
    /// any other non-empty folder is refused even then ([`generate`]).
    pub overwrite: bool,
    pub random_views: RandomViews,
    pub robot_path: RobotPath,
    /// The frame the poses are written in; `None`: the camera mode's own
    /// ([`CameraMode::world_frame`]). `Some(FrameKind::Plant)` writes robot grids in the
    /// plant frame with the synthetic limits, as every robot-grid set was before per-source
    /// frames (what the recipe's committed checkpoints were trained and scored on).
    pub frame: Option<FrameKind>,
}

impl GenerateConfig {
    /// The paper's settings for `plants` x `views` at the L515 resolution: random views,
    /// three background plants, a tenth of the plants (at least one when there are two or
    /// more) for test, 5 % val.
    pub fn new(plants: usize, views_per_plant: usize, seed: u64) -> Self {
        let intrinsics = Intrinsics::realsense_l515_960x540();
        Self {
            plants,
            views_per_plant,
            seed,
            camera: CameraMode::Random,
            intrinsics,
            background_plants: 3,
            params: PlantParams::default(),
            render: RenderOptions::default(),
            drop_rule: DropRule::for_image(intrinsics.width(), intrinsics.height()),
            test_plants: default_test_plants(plants),
            val_fraction: motdetr_data::split::SYNTHETIC_VAL_FRACTION,
            pcd: true,
            overwrite: false,
            random_views: RandomViews::default(),
            robot_path: RobotPath::default(),
            frame: None,
        }
    }

    /// The frame and limits the dataset is written in.
    pub fn world_frame(&self) -> WorldFrame {
        match self.frame {
            None => self.camera.world_frame(),
            Some(FrameKind::Plant) => WorldFrame::SYNTHETIC_PLANT,
            Some(FrameKind::RobotBase) => WorldFrame::REAL_ROBOT_BASE,
        }
    }

    /// Plants x views per plant, refused (naming the field) when either is 0 or the product
    /// is above [`MAX_VIEWS`] (or would not fit a `usize`).
    pub fn total_views(&self) -> Result<usize, SynthError> {
        let bad = |field, message: String| Err(SynthError::Config { field, message });
        if self.plants == 0 {
            return bad("plants", "must be at least 1".into());
        }
        if self.views_per_plant == 0 {
            return bad("views", "must be at least 1".into());
        }
        if self.views_per_plant > MAX_VIEWS {
            return bad(
                "views",
                format!(
                    "{} views per plant is more than the {MAX_VIEWS} a dataset may have",
                    self.views_per_plant
                ),
            );
        }
        match self.plants.checked_mul(self.views_per_plant) {
            Some(total) if total <= MAX_VIEWS => Ok(total),
            total => bad(
                "plants x views",
                format!(
                    "{} plants x {} views per plant is {}, more than the {MAX_VIEWS} views a \
                     dataset may have",
                    self.plants,
                    self.views_per_plant,
                    total.map_or_else(|| "beyond the machine's integers".into(), |t| t.to_string())
                ),
            ),
        }
    }

    /// Every setting checked, naming the field: what [`generate`] does before anything is
    /// allocated or written (public so that a caller can refuse bad flags first).
    pub fn validate(&self) -> Result<(), SynthError> {
        let bad = |field, message: String| Err(SynthError::Config { field, message });
        self.total_views()?;
        if self.camera == CameraMode::Random && self.frame == Some(FrameKind::RobotBase) {
            return bad(
                "frame",
                "random 5-DoF views have no robot: the robot-base frame is for robot grids".into(),
            );
        }
        if self.background_plants > crate::scene::MAX_BACKGROUND_PLANTS {
            // The bound; whether that many fit around each plant is checked per plant.
            return bad(
                "background_plants",
                crate::scene::check_background_plants(0, self.background_plants).unwrap_err(),
            );
        }
        let (w, h) = (self.intrinsics.width(), self.intrinsics.height());
        if u64::from(w) * u64::from(h) > MAX_IMAGE_PIXELS {
            return bad(
                "intrinsics",
                format!(
                    "{w} x {h} images are more than the {MAX_IMAGE_PIXELS} pixels a view may \
                     have (its buffers would take {} GB)",
                    (u64::from(w) * u64::from(h) * BYTES_PER_PIXEL) >> 30
                ),
            );
        }
        if self.test_plants > self.plants {
            return bad(
                "test_plants",
                format!(
                    "{} test plants but only {} plants",
                    self.test_plants, self.plants
                ),
            );
        }
        if !(0.0..=1.0).contains(&self.val_fraction) {
            return bad(
                "val_fraction",
                format!("{} is not in [0, 1]", self.val_fraction),
            );
        }
        if !(self.render.max_depth.is_finite() && self.render.max_depth > 0.0) {
            return bad(
                "max_depth",
                format!("{} must be finite and > 0", self.render.max_depth),
            );
        }
        let rv = &self.random_views;
        if !(rv.radius[0] > 0.0 && rv.radius[0] <= rv.radius[1] && rv.height[0] <= rv.height[1]) {
            return bad(
                "random_views",
                format!(
                    "radius {:?} / height {:?} are not increasing ranges",
                    rv.radius, rv.height
                ),
            );
        }
        let rp = &self.robot_path;
        let range = |r: [f64; 2]| r[0].is_finite() && r[1].is_finite() && r[0] <= r[1];
        if !(range(rp.lateral) && range(rp.height)) {
            return bad(
                "robot_path",
                format!(
                    "lateral {:?} / height {:?} are not finite increasing ranges",
                    rp.lateral, rp.height
                ),
            );
        }
        if rp.distances.is_empty() || !rp.distances.iter().all(|d| d.is_finite() && *d > 0.0) {
            return bad(
                "robot_path",
                format!("distances {:?} must be finite and > 0", rp.distances),
            );
        }
        Ok(())
    }
}

/// The most views one dataset may have (plants x views per plant): 10 million, 200 times
/// the paper's 50 x 1,000. Nothing needs more, and a count past it is a typo (an extra
/// zero or two) that would otherwise run for weeks before failing: the writer holds every
/// view's COCO entry in memory until the end (a kilobyte or so a view with its
/// annotations, ~10 GB at the bound), and a view takes a megabyte or more on disk at the
/// L515 size even without PCD (~10 TB at the bound). It also keeps `plants x views`
/// and a view's `frame` (u32) in range on every platform.
pub const MAX_VIEWS: usize = 10_000_000;

/// The most pixels a rendered view may have: 8192 x 8192, about 20 times the L515's
/// 1920 x 1080. The renderer allocates its buffers up front, so a mistyped size would
/// otherwise abort on allocation instead of being refused.
pub const MAX_IMAGE_PIXELS: u64 = 8192 * 8192;

/// Bytes the renderer holds per pixel (RGB, depth, labels, the cloud), for the refusal.
const BYTES_PER_PIXEL: u64 = 3 + 4 + 4 + 12;

/// A tenth of the plants for test, at least one when there are two or more.
pub fn default_test_plants(plants: usize) -> usize {
    if plants < 2 {
        0
    } else {
        ((plants as f64) / 10.0).round().max(1.0) as usize
    }
}

/// What was written.
#[derive(Debug, Clone)]
pub struct GenerateSummary {
    pub manifest: Manifest,
    pub views: usize,
    /// Annotated tomatoes over all views.
    pub annotations: usize,
    /// Distinct tomatoes over all plants.
    pub tomatoes: usize,
    pub bytes_on_disk: u64,
    pub seconds: f64,
}

/// Name of plant `p` (also its COCO `seq`).
pub fn plant_name(p: usize) -> String {
    format!("plant_{p:03}")
}

/// One rendered, annotated view before it is written.
pub struct RenderedView {
    pub viewpoint: Viewpoint,
    pub frame: Frame,
    pub truths: Vec<TomatoTruth>,
}

fn viewpoint_rng(cfg: &GenerateConfig, p: usize) -> ChaCha8Rng {
    let seed = mix_seed(cfg.seed, p as u64);
    ChaCha8Rng::seed_from_u64(mix_seed(seed, 0x7669_6577))
}

/// The azimuth of plant `p`'s robot grid (the first draw of its viewpoint stream).
fn robot_azimuth(rng: &mut ChaCha8Rng) -> f64 {
    rng.random::<f64>() * std::f64::consts::TAU
}

/// The views of plant `p` of the config (poses only, in the plant frame, as rendered).
pub fn plant_viewpoints(cfg: &GenerateConfig, p: usize) -> Result<Vec<Viewpoint>, SynthError> {
    let mut rng = viewpoint_rng(cfg, p);
    let err = |source| SynthError::Pose {
        plant: plant_name(p),
        source,
    };
    match cfg.camera {
        CameraMode::Random => cfg
            .random_views
            .sample_n(cfg.views_per_plant, &mut rng)
            .map_err(err),
        CameraMode::Robot => {
            let mut path = cfg.robot_path.clone();
            path.azimuth = robot_azimuth(&mut rng);
            path.views(cfg.views_per_plant).map_err(err)
        }
    }
}

/// Plant frame -> the dataset's world frame for plant `p`: the identity for random views,
/// [`crate::robot_base::plant_to_robot_base`] of the plant's grid azimuth for robot grids.
pub fn plant_to_world(cfg: &GenerateConfig, p: usize) -> Isometry3<f64> {
    match cfg.camera {
        _ if cfg.world_frame().frame == FrameKind::Plant => Isometry3::identity(),
        CameraMode::Random => Isometry3::identity(),
        CameraMode::Robot => {
            crate::robot_base::plant_to_robot_base(robot_azimuth(&mut viewpoint_rng(cfg, p)))
        }
    }
}

/// Renders view `v` of a plant's scene (light seeded by plant and view).
pub fn render_view(
    cfg: &GenerateConfig,
    scene: &Scene,
    p: usize,
    v: usize,
    viewpoint: &Viewpoint,
) -> RenderedView {
    let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(
        mix_seed(cfg.seed, p as u64),
        0x6c69_6768_7400_0000 + v as u64,
    ));
    let light = Lighting::random(&mut rng);
    let frame = render(scene, &cfg.intrinsics, &viewpoint.pose, &light, &cfg.render);
    let truths = tomato_truths(&frame, scene, &cfg.intrinsics, &viewpoint.pose);
    RenderedView {
        viewpoint: *viewpoint,
        frame,
        truths,
    }
}

/// Generates the dataset into `dir`: missing, empty, or with `cfg.overwrite` an earlier
/// dataset, replaced whole once the new one is complete (module docs); any other non-empty
/// folder is refused. `progress(done_views, total_views)` is called after each written
/// view (from worker threads).
pub fn generate(
    dir: &Path,
    cfg: &GenerateConfig,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<GenerateSummary, SynthError> {
    let start = std::time::Instant::now();
    cfg.validate()?;
    let total = cfg.total_views()?;
    // Every viewpoint first: a degenerate pose is an error before any file exists. Checked
    // plant by plant and drawn again when the plant is rendered (the draws are seeded per
    // plant), so that only one plant's views are held at a time.
    // So are the background plants: a scene places only what fits, and a dataset with
    // fewer than asked for around some plants would not be the one its settings describe.
    for p in 0..cfg.plants {
        plant_viewpoints(cfg, p)?;
        crate::scene::check_background_plants(mix_seed(cfg.seed, p as u64), cfg.background_plants)
            .map_err(|m| SynthError::Config {
                field: "background_plants",
                message: format!("{}: {m}", plant_name(p)),
            })?;
    }
    let names: Vec<String> = (0..cfg.plants).map(plant_name).collect();
    let plan = SplitPlan::random(&names, cfg.test_plants, cfg.val_fraction, cfg.seed);
    let mut options = WriterOptions::new("motdetr-synth");
    options.description = Some(description(cfg));
    if !cfg.pcd {
        options.pcd = None;
    }
    options.world_frame = Some(cfg.world_frame());
    // Checked before anything is rendered; written into `.<name>.generating` and swapped
    // in at the end, so `dir` is the earlier dataset until the new one is complete.
    let dir = &checked_out(dir, cfg.overwrite, None)?;
    let (manifest, annotations, tomatoes) = write_dir(dir, "generating", |tmp| {
        write_views(tmp, cfg, options, &plan, &names, total, progress)
    })?;
    Ok(GenerateSummary {
        views: manifest.num_views,
        annotations,
        tomatoes,
        manifest,
        bytes_on_disk: dir_size(dir),
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// Renders every view into the new dataset folder `dir`; the manifest, the annotations
/// written and the distinct tomatoes.
fn write_views(
    dir: &Path,
    cfg: &GenerateConfig,
    options: WriterOptions,
    plan: &SplitPlan,
    names: &[String],
    total: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<(Manifest, usize, usize), SynthError> {
    let writer = DatasetWriter::create(dir, options)?;
    let done = AtomicUsize::new(0);
    let annotations = AtomicUsize::new(0);
    let mut tomatoes = 0;
    for p in 0..cfg.plants {
        let plant = Plant::generate(&cfg.params, mix_seed(cfg.seed, p as u64));
        tomatoes += plant.num_tomatoes();
        let scene = Scene::greenhouse(&plant, &cfg.params, cfg.background_plants);
        let splits = plan.splits_for_plant(&names[p], cfg.views_per_plant);
        let to_world = plant_to_world(cfg, p);
        plant_viewpoints(cfg, p)?
            .par_iter()
            .enumerate()
            .try_for_each(|(v, vp)| -> Result<(), SynthError> {
                let rendered = render_view(cfg, &scene, p, v, vp);
                let record = view_record(cfg, &names[p], v, splits[v], &to_world, rendered)?;
                annotations.fetch_add(record.annotations.len(), Ordering::Relaxed);
                writer.add_view(&record)?;
                progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
                Ok(())
            })?;
    }
    let manifest = writer.finish()?;
    Ok((manifest, annotations.into_inner(), tomatoes))
}

/// The data crate's record of a rendered view, its pose and 3D centres moved from the plant
/// frame by `to_world`.
fn view_record(
    cfg: &GenerateConfig,
    plant: &str,
    v: usize,
    split: Split,
    to_world: &Isometry3<f64>,
    r: RenderedView,
) -> Result<ViewRecord, SynthError> {
    let (w, h) = (cfg.intrinsics.width(), cfg.intrinsics.height());
    let invalid = |field: &'static str, message: String| SynthError::Config { field, message };
    let rgb = RgbImage::new(w, h, r.frame.rgb).map_err(|m| invalid("rgb", m))?;
    let depth = DepthMap::new(w, h, r.frame.depth).map_err(|m| invalid("depth", m))?;
    let annotations = r
        .truths
        .iter()
        .filter(|t| cfg.drop_rule.keeps(t))
        .map(|t| {
            let mut a = ViewAnnotation::tomato(t.track_id as i64, t.bbox);
            a.area = Some(t.visible_pixels as f64);
            a.visible_fraction = Some(t.visible_fraction.clamp(0.0, 1.0));
            let c = to_world * Point3::from(t.centre);
            a.center_3d = Some([c.x, c.y, c.z]);
            a.radius = Some(t.radius);
            a
        })
        .collect();
    let (seq, capture) = match r.viewpoint.path_distance {
        Some(d) => (
            Some(SeqId::Str(format!(
                "{plant}_d{:02}",
                (d * 100.0).round() as i64
            ))),
            CaptureKind::RobotPath,
        ),
        None => (None, CaptureKind::Random5Dof),
    };
    Ok(ViewRecord {
        name: format!("{plant}_{v:05}"),
        plant: plant.to_string(),
        split,
        seq,
        frame: Some(r.viewpoint.frame),
        capture: Some(capture),
        intrinsics: cfg.intrinsics,
        pose: CameraPose::from_isometry(to_world * r.viewpoint.pose.camera_to_world),
        rgb,
        depth: Some(depth),
        cloud: None,
        annotations,
    })
}

/// Total size of the files under `dir` (bytes).
pub fn dir_size(dir: &Path) -> u64 {
    let mut total = 0;
    let mut stack: Vec<PathBuf> = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in entries.flatten() {
            match e.metadata() {
                Ok(m) if m.is_dir() => stack.push(e.path()),
                Ok(m) => total += m.len(),
                Err(_) => {}
            }
        }
    }
    total
}
