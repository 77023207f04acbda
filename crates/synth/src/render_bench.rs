//! The renderer's benchmark against a peer ray caster in the same run: milliseconds per
//! RGB-D view of [`render`], against Open3D's `RaycastingScene.cast_rays` on the same
//! scene (tessellated and written as PLY) from the same cameras (`cargo xtask bench-render`
//! is flags over this module).
//!
//! Rows ([`RenderBench::rows`], median and best over `views x reps` timed renders):
//! * the full renderer with its default options (RGB with shading, texture, highlights,
//!   sensor noise; depth; instance labels);
//! * the same with cast shadows (one BVH shadow ray per lit pixel);
//! * depth only: primary rays, what `cast_rays` computes.
//!
//! The peer ([`RenderBench::run_open3d`]) runs `scripts/open3d_raycast.py` in a Python
//! with open3d and numpy; its depth maps are compared with ours pixel by pixel
//! ([`DepthAgreement`]: the mesh tessellates the analytic primitives, so they agree to a
//! few millimetres except along silhouettes). CPU time of all threads is measured beside
//! wall time because wall time on a shared 2-core machine swings with other processes.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use motdetr_geometry::{CameraError, Intrinsics, PoseError};

use crate::mesh::{PlyError, Tessellation, TriMesh};
use crate::render::{DepthAgreement, RenderOptions, render, render_depth};
use crate::{Lighting, Plant, PlantParams, RandomViews, Scene, Viewpoint};

/// The peer's script, written next to its inputs.
const OPEN3D_SCRIPT: &str = include_str!("../scripts/open3d_raycast.py");

/// What is rendered and how often.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RenderBenchConfig {
    /// Seed of the plant, the views and the lighting.
    pub seed: u64,
    /// Random 5-DoF views to time.
    pub views: usize,
    /// Timed repetitions per view.
    pub reps: usize,
    /// Renderer threads.
    pub threads: usize,
    pub width: u32,
    pub height: u32,
    pub background_plants: usize,
}

/// The most depth pixels the benchmark keeps over all its views (views x width x height):
/// 2^28, 1 GiB of `f32` in memory and as many bytes of the peer's depth files on disk (517
/// views at 960 x 540, 4 at the largest image). Every view's depth map is kept for the
/// comparison with the peer, so an unbounded `views` would grow both until the machine
/// runs out; a timing needs a handful of views.
pub const MAX_KEPT_DEPTH_PIXELS: u64 = 1 << 28;

impl RenderBenchConfig {
    /// Every setting checked, naming the field: a zero count or size, an image above the
    /// dataset's [`crate::dataset::MAX_IMAGE_PIXELS`], or views whose depth maps together
    /// pass [`MAX_KEPT_DEPTH_PIXELS`]. What [`RenderBench::measure`] checks first; public so
    /// that a caller can refuse bad flags before it creates anything.
    pub fn validate(&self) -> Result<(), RenderBenchError> {
        for (field, v) in [
            ("width", self.width as usize),
            ("height", self.height as usize),
            ("views", self.views),
            ("reps", self.reps),
            ("threads", self.threads),
        ] {
            if v == 0 {
                return Err(RenderBenchError::Config { field });
            }
        }
        // The scene's plant is generated from `seed` (RenderBench::measure).
        crate::scene::check_background_plants(self.seed, self.background_plants).map_err(
            |message| RenderBenchError::TooLarge {
                field: "background_plants",
                message,
            },
        )?;
        let max_image = crate::dataset::MAX_IMAGE_PIXELS;
        let pixels = u64::from(self.width) * u64::from(self.height);
        if pixels > max_image {
            return Err(RenderBenchError::TooLarge {
                field: "width x height",
                message: format!(
                    "{} x {} images are more than the {max_image} pixels a view may have",
                    self.width, self.height
                ),
            });
        }
        let kept = u64::try_from(self.views)
            .ok()
            .and_then(|v| v.checked_mul(pixels));
        if kept.is_none_or(|k| k > MAX_KEPT_DEPTH_PIXELS) {
            return Err(RenderBenchError::TooLarge {
                field: "views",
                message: format!(
                    "{} views of {} x {} keep more than the {MAX_KEPT_DEPTH_PIXELS} depth \
                     pixels the benchmark holds (at most {} views at this size)",
                    self.views,
                    self.width,
                    self.height,
                    MAX_KEPT_DEPTH_PIXELS / pixels
                ),
            });
        }
        Ok(())
    }
}

impl Default for RenderBenchConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            views: 5,
            reps: 5,
            threads: 2,
            width: 960,
            height: 540,
            background_plants: 3,
        }
    }
}

/// Why the benchmark could not run.
#[derive(Debug, thiserror::Error)]
pub enum RenderBenchError {
    #[error("`{field}` must be at least 1")]
    Config { field: &'static str },
    /// A size past the benchmark's bounds ([`crate::dataset::MAX_IMAGE_PIXELS`] a view,
    /// [`MAX_KEPT_DEPTH_PIXELS`] over the views): `field` names the setting(s).
    #[error("`{field}`: {message}")]
    TooLarge {
        field: &'static str,
        message: String,
    },
    #[error("camera: {0}")]
    Camera(#[from] CameraError),
    #[error("views: {0}")]
    Views(#[from] PoseError),
    #[error("renderer threads: {0}")]
    Threads(#[from] rayon::ThreadPoolBuildError),
    #[error("writing the scene mesh: {0}")]
    Mesh(#[from] PlyError),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> RenderBenchError + '_ {
    move |source| RenderBenchError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// One row: every timed run's wall time and the CPU time per view.
#[derive(Debug, Clone, PartialEq)]
pub struct Timing {
    pub name: String,
    pub wall_ms: Vec<f64>,
    /// CPU time of all threads per view (0 where `/proc` is not available).
    pub cpu_ms_per_view: f64,
}

impl Timing {
    /// The median and the fastest wall time (ms); NaN for no runs.
    pub fn median_best(&self) -> (f64, f64) {
        median_best(&self.wall_ms)
    }
}

fn median_best(ms: &[f64]) -> (f64, f64) {
    let mut v = ms.to_vec();
    v.sort_by(f64::total_cmp);
    match v.first() {
        Some(&best) => (v[v.len() / 2], best),
        None => (f64::NAN, f64::NAN),
    }
}

/// CPU time of all threads of this process (ns), from `/proc/self/task/*/schedstat`
/// (Linux; 0 elsewhere).
fn cpu_ns() -> u64 {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return 0;
    };
    tasks
        .flatten()
        .filter_map(|e| std::fs::read_to_string(e.path().join("schedstat")).ok())
        .filter_map(|s| s.split_whitespace().next()?.parse::<u64>().ok())
        .sum()
}

/// The measured renderer and what the peer needs to cast the same views.
pub struct RenderBench {
    pub config: RenderBenchConfig,
    pub tomatoes: usize,
    pub primitives: usize,
    /// Plant and scene construction (ms).
    pub build_ms: f64,
    /// Full render, with cast shadows, depth only.
    pub rows: [Timing; 3],
    /// Our depth map of each view (from its first repetition).
    pub depth: Vec<Vec<f32>>,
    scene: Scene,
    views: Vec<Viewpoint>,
    camera: Intrinsics,
    max_depth: f32,
}

/// The peer's inputs as written by [`RenderBench::write_open3d_inputs`].
#[derive(Debug, Clone)]
pub struct PeerInputs {
    pub dir: PathBuf,
    pub triangles: usize,
    /// Tessellating the scene and writing it as PLY (ms).
    pub mesh_ms: f64,
    config: PathBuf,
    script: PathBuf,
}

/// Open3D's figures and how its depth agrees with ours.
#[derive(Debug, Clone)]
pub struct Open3dRun {
    pub version: String,
    pub triangles: u64,
    pub cast: Timing,
    pub load_and_add_ms: f64,
    /// The first cast, which builds Embree's BVH (not among the timed runs).
    pub first_cast_ms: f64,
    /// numpy's ray generation per view (median, ms).
    pub ray_generation_ms: f64,
    /// Within 2 mm.
    pub agreement: DepthAgreement,
}

/// Why there are no Open3D figures: the peer is optional, so the table says why instead.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PeerError {
    /// The program could not be started (`python`, the reason).
    NotRun(String, String),
    /// It ran and failed (its status and the last lines of its standard error).
    Failed(String, String),
    /// It printed or wrote something unreadable.
    BadOutput(String),
}

impl RenderBench {
    /// Builds the scene and times the three rows (one untimed warm-up render first).
    pub fn measure(config: &RenderBenchConfig) -> Result<Self, RenderBenchError> {
        config.validate()?;
        let camera = Intrinsics::realsense_l515_960x540().resized(config.width, config.height)?;
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(config.threads)
            .build()?;
        let params = PlantParams::default();
        let t = Instant::now();
        let plant = Plant::generate(&params, config.seed);
        let scene = Scene::greenhouse(&plant, &params, config.background_plants);
        let build_ms = t.elapsed().as_secs_f64() * 1e3;
        let views = RandomViews::default().sample_seeded(config.views, config.seed)?;
        let opts = RenderOptions::default();
        let shadowed = RenderOptions {
            shadows: true,
            ..opts
        };
        pool.install(|| render(&scene, &camera, &views[0].pose, &Lighting::seeded(0), &opts));
        let mut wall = [Vec::new(), Vec::new(), Vec::new()];
        let mut cpu = [0u64; 3];
        let mut depth = Vec::new();
        for (i, v) in views.iter().enumerate() {
            let light = Lighting::seeded(config.seed + i as u64);
            for _ in 0..config.reps {
                let mut timed = |row: usize, f: &mut (dyn FnMut() + Send)| {
                    let (t, c) = (Instant::now(), cpu_ns());
                    pool.install(|| f());
                    wall[row].push(t.elapsed().as_secs_f64() * 1e3);
                    cpu[row] += cpu_ns().saturating_sub(c);
                };
                timed(0, &mut || {
                    std::hint::black_box(render(&scene, &camera, &v.pose, &light, &opts));
                });
                timed(1, &mut || {
                    std::hint::black_box(render(&scene, &camera, &v.pose, &light, &shadowed));
                });
                let mut d = Vec::new();
                timed(2, &mut || {
                    d = std::hint::black_box(render_depth(
                        &scene,
                        &camera,
                        &v.pose,
                        opts.max_depth,
                    ));
                });
                if depth.len() == i {
                    depth.push(d);
                }
            }
        }
        let runs = (config.views * config.reps) as f64;
        let names = [
            "synth RGB-D + labels (default: shaded, no cast shadows)",
            "synth RGB-D + labels, with cast shadows",
            "synth depth only (primary rays)",
        ];
        let mut k = 0;
        let rows = wall.map(|wall_ms| {
            let row = Timing {
                name: names[k].to_string(),
                wall_ms,
                cpu_ms_per_view: cpu[k] as f64 / 1e6 / runs,
            };
            k += 1;
            row
        });
        Ok(Self {
            config: *config,
            tomatoes: plant.num_tomatoes(),
            primitives: scene.shapes.len(),
            build_ms,
            rows,
            depth,
            scene,
            views,
            camera,
            max_depth: opts.max_depth,
        })
    }

    /// Writes the peer's inputs into `dir` (an existing folder): the scene mesh
    /// (`scene.ply`), the cameras (`cameras.json`) and the script (`open3d_raycast.py`).
    pub fn write_open3d_inputs(&self, dir: &Path) -> Result<PeerInputs, RenderBenchError> {
        let t = Instant::now();
        let mesh = TriMesh::from_scene(&self.scene, &Tessellation::default());
        let mesh_path = dir.join("scene.ply");
        mesh.write_ply(&mesh_path)?;
        let mesh_ms = t.elapsed().as_secs_f64() * 1e3;
        let cameras: Vec<serde_json::Value> = self
            .views
            .iter()
            .map(|v| {
                let r = v.pose.camera_to_world.rotation.to_rotation_matrix();
                let m = r.matrix();
                let c = v.pose.centre();
                let row = |i: usize| [m[(i, 0)], m[(i, 1)], m[(i, 2)]];
                serde_json::json!({"rotation": [row(0), row(1), row(2)], "translation": [c.x, c.y, c.z]})
            })
            .collect();
        // The script runs elsewhere than this process's working folder: absolute paths.
        let abs = dir.canonicalize().map_err(io_error(dir))?;
        let config = serde_json::json!({
            "mesh": abs.join("scene.ply"),
            "out_dir": abs,
            "reps": self.config.reps,
            "max_depth": self.max_depth,
            "intrinsics": self.camera,
            "cameras": cameras,
        });
        let config_path = dir.join("cameras.json");
        let text = serde_json::to_vec_pretty(&config).expect("JSON values serialise");
        std::fs::write(&config_path, text).map_err(io_error(&config_path))?;
        let script = dir.join("open3d_raycast.py");
        std::fs::write(&script, OPEN3D_SCRIPT).map_err(io_error(&script))?;
        Ok(PeerInputs {
            dir: abs,
            triangles: mesh.faces.len(),
            mesh_ms,
            config: config_path,
            script,
        })
    }

    /// Runs the Open3D peer with `python` on `inputs` and compares its depth maps with ours.
    pub fn run_open3d(&self, python: &str, inputs: &PeerInputs) -> Result<Open3dRun, PeerError> {
        let out = Command::new(python)
            .arg(&inputs.script)
            .arg(&inputs.config)
            .output()
            .map_err(|e| PeerError::NotRun(python.to_string(), e.to_string()))?;
        if !out.status.success() {
            let stderr = String::from_utf8_lossy(&out.stderr);
            let mut tail: Vec<&str> = stderr.lines().rev().take(3).collect();
            tail.reverse();
            return Err(PeerError::Failed(out.status.to_string(), tail.join("\n")));
        }
        let stdout = String::from_utf8_lossy(&out.stdout);
        self.read_open3d(stdout.lines().last().unwrap_or(""), &inputs.dir)
    }

    /// The peer's JSON line and its depth files (`o3d_depth_<i>.f32` in `dir`).
    fn read_open3d(&self, line: &str, dir: &Path) -> Result<Open3dRun, PeerError> {
        let r: serde_json::Value = serde_json::from_str(line)
            .map_err(|e| PeerError::BadOutput(format!("Open3D script printed `{line}`: {e}")))?;
        let numbers = |v: &serde_json::Value| -> Vec<f64> {
            let flat = v.as_array().into_iter().flatten();
            flat.flat_map(|x| x.as_array().cloned().unwrap_or_else(|| vec![x.clone()]))
                .filter_map(|x| x.as_f64())
                .collect()
        };
        let cpu = numbers(&r["cast_cpu_ms"]);
        let mut agreement = DepthAgreement::new(0.002);
        for (i, ours) in self.depth.iter().enumerate() {
            let path = dir.join(format!("o3d_depth_{i}.f32"));
            let bytes = std::fs::read(&path)
                .map_err(|e| PeerError::BadOutput(format!("{}: {e}", path.display())))?;
            let theirs: Vec<f32> = bytes
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect();
            agreement
                .add(ours, &theirs)
                .map_err(|e| PeerError::BadOutput(format!("{}: {e}", path.display())))?;
        }
        Ok(Open3dRun {
            version: r["open3d"].as_str().unwrap_or("?").to_string(),
            triangles: r["triangles"].as_u64().unwrap_or(0),
            cast: Timing {
                name: "Open3D RaycastingScene.cast_rays".into(),
                wall_ms: numbers(&r["cast_ms"]),
                cpu_ms_per_view: cpu.iter().sum::<f64>() / cpu.len().max(1) as f64,
            },
            load_and_add_ms: r["load_and_add_ms"].as_f64().unwrap_or(f64::NAN),
            first_cast_ms: r["first_cast_ms"].as_f64().unwrap_or(f64::NAN),
            ray_generation_ms: median_best(&numbers(&r["ray_generation_ms"])).0,
            agreement,
        })
    }

    /// The report: scene, camera, the table (ours and the peer's row, or why it is
    /// missing), the speed-ups and the depth agreement.
    pub fn report(&self, inputs: &PeerInputs, peer: &Result<Open3dRun, PeerError>) -> String {
        let c = &self.config;
        let mut s = format!(
            "scene: seed {}, {} tomatoes on the main plant, {} background plants, {} analytic \
             primitives (built in {:.0} ms); mesh {} triangles (PLY in {:.0} ms)\n",
            c.seed,
            self.tomatoes,
            c.background_plants,
            self.primitives,
            self.build_ms,
            inputs.triangles,
            inputs.mesh_ms
        );
        s += &format!(
            "camera: {} x {}, {} random 5-DoF views x {} reps, renderer on {} threads\n\n",
            c.width, c.height, c.views, c.reps, c.threads
        );
        s += "| what | median wall ms / view | best wall ms / view | CPU ms / view (all threads) |\n|---|---|---|---|\n";
        for row in &self.rows {
            let (m, b) = row.median_best();
            s += &format!(
                "| {} | {m:.1} | {b:.1} | {:.1} |\n",
                row.name, row.cpu_ms_per_view
            );
        }
        match peer {
            Ok(p) => {
                let (m, b) = p.cast.median_best();
                s += &format!(
                    "| Open3D {} RaycastingScene.cast_rays ({} triangles) | {m:.1} | {b:.1} | {:.1} |\n",
                    p.version, p.triangles, p.cast.cpu_ms_per_view
                );
                let (full, depth) = (&self.rows[0], &self.rows[2]);
                s += &format!(
                    "\nspeed-up over Open3D cast_rays: full RGB-D render {:.2}x (median wall) / \
                     {:.2}x (CPU); depth only {:.2}x / {:.2}x.\nOpen3D extras: mesh load + add \
                     {:.0} ms, first cast (BVH build) {:.0} ms, numpy ray generation {:.0} ms / view\n",
                    m / full.median_best().0,
                    p.cast.cpu_ms_per_view / full.cpu_ms_per_view,
                    m / depth.median_best().0,
                    p.cast.cpu_ms_per_view / depth.cpu_ms_per_view,
                    p.load_and_add_ms,
                    p.first_cast_ms,
                    p.ray_generation_ms,
                );
                let a = &p.agreement;
                let n = a.pixels.max(1) as f64;
                s += &format!(
                    "depth agreement over {} pixels: both valid {:.2} %, within 2 mm {:.2} % of \
                     those (median |diff| {:.2} mm); return only in synth {:.3} %, only in \
                     Open3D {:.3} %\n",
                    a.pixels,
                    100.0 * a.both as f64 / n,
                    100.0 * a.close as f64 / a.both.max(1) as f64,
                    a.median_diff() * 1e3,
                    100.0 * a.only_first as f64 / n,
                    100.0 * a.only_second as f64 / n
                );
            }
            Err(PeerError::NotRun(python, why)) => {
                s += &format!("| Open3D | (not run: `{python}`: {why}) | |\n");
            }
            Err(PeerError::Failed(status, tail)) => {
                s += &format!("| Open3D | (failed: {status}) | |\n{tail}\n");
            }
            Err(PeerError::BadOutput(why)) => s += &format!("| Open3D | (unreadable: {why}) | |\n"),
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> RenderBenchConfig {
        RenderBenchConfig {
            views: 2,
            reps: 1,
            width: 40,
            height: 24,
            background_plants: 0,
            ..RenderBenchConfig::default()
        }
    }

    #[test]
    fn measures_every_row_and_keeps_one_depth_map_per_view() {
        let b = RenderBench::measure(&tiny()).unwrap();
        for row in &b.rows {
            assert_eq!(row.wall_ms.len(), 2, "{}", row.name);
            assert!(row.wall_ms.iter().all(|t| t.is_finite() && *t >= 0.0));
        }
        assert_eq!(b.depth.len(), 2);
        assert!(b.depth.iter().all(|d| d.len() == 40 * 24));
        assert!(b.tomatoes > 0 && b.primitives > b.tomatoes);
    }

    #[test]
    fn zero_sizes_are_refused_naming_the_field() {
        for (cfg, field) in [
            (RenderBenchConfig { views: 0, ..tiny() }, "views"),
            (RenderBenchConfig { width: 0, ..tiny() }, "width"),
            (
                RenderBenchConfig {
                    threads: 0,
                    ..tiny()
                },
                "threads",
            ),
        ] {
            let e = RenderBench::measure(&cfg).err().unwrap();
            assert!(e.to_string().contains(field), "{e}");
        }
    }

    /// The audit's cases: 100000 x 100000 images (70 GB of buffers) and 100000 views kept
    /// are refused by `validate`, before anything is allocated; the bounds themselves pass.
    #[test]
    fn sizes_past_the_bounds_are_refused_naming_the_field() {
        let big = |width, height, views| RenderBenchConfig {
            width,
            height,
            views,
            ..tiny()
        };
        for (cfg, field) in [
            (big(100_000, 100_000, 1), "`width x height`"),
            (big(8193, 8192, 1), "`width x height`"),
            (big(960, 540, 100_000), "`views`"),
            (big(8192, 8192, 5), "`views`"),
            (big(1, 1, usize::MAX), "`views`"),
        ] {
            let e = cfg.validate().unwrap_err().to_string();
            assert!(e.starts_with(field), "{e}");
            let e = RenderBench::measure(&cfg).err().unwrap().to_string();
            assert!(e.starts_with(field), "{e}");
        }
        big(8192, 8192, 4).validate().unwrap();
        big(960, 540, 517).validate().unwrap();
        let e = big(960, 540, 518).validate().unwrap_err().to_string();
        assert!(e.contains("at most 517 views"), "{e}");
        let crowded = RenderBenchConfig {
            background_plants: crate::scene::MAX_BACKGROUND_PLANTS + 1,
            ..tiny()
        };
        let e = crowded.validate().unwrap_err().to_string();
        assert!(e.starts_with("`background_plants`"), "{e}");
    }

    /// The peer's output as the script writes it, without Python: our own depth maps
    /// written back as the peer's, one pixel lost, give full agreement but that pixel.
    #[test]
    fn peer_output_is_read_and_compared_with_our_depth() {
        let b = RenderBench::measure(&tiny()).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let inputs = b.write_open3d_inputs(dir.path()).unwrap();
        assert!(inputs.triangles > 0);
        assert!(dir.path().join("scene.ply").is_file());
        let cams: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.path().join("cameras.json")).unwrap())
                .unwrap();
        assert_eq!(cams["cameras"].as_array().unwrap().len(), 2);
        let valid = b.depth[0].iter().position(|d| d.is_finite()).unwrap();
        for (i, d) in b.depth.iter().enumerate() {
            let mut theirs = d.clone();
            if i == 0 {
                theirs[valid] = f32::NAN;
            }
            let bytes: Vec<u8> = theirs.iter().flat_map(|v| v.to_le_bytes()).collect();
            std::fs::write(dir.path().join(format!("o3d_depth_{i}.f32")), bytes).unwrap();
        }
        let line = r#"{"open3d": "0.19.0", "triangles": 7, "cast_ms": [[2.0, 4.0], [3.0]],
            "cast_cpu_ms": [5.0, 7.0], "load_and_add_ms": 1.0, "first_cast_ms": 9.0,
            "ray_generation_ms": [0.5, 0.7, 0.6]}"#
            .replace('\n', " ");
        let run = b.read_open3d(&line, &inputs.dir).unwrap();
        assert_eq!((run.version.as_str(), run.triangles), ("0.19.0", 7));
        assert_eq!(run.cast.median_best(), (3.0, 2.0));
        assert_eq!(run.cast.cpu_ms_per_view, 6.0);
        assert_eq!(run.ray_generation_ms, 0.6);
        let a = &run.agreement;
        assert_eq!((a.only_first, a.only_second, a.close), (1, 0, a.both));
        let report = b.report(&inputs, &Ok(run));
        assert!(report.contains("| Open3D 0.19.0") && report.contains("depth agreement"));
        // A missing depth file or an unreadable line is named.
        std::fs::remove_file(dir.path().join("o3d_depth_1.f32")).unwrap();
        let e = b.read_open3d(&line, &inputs.dir).unwrap_err();
        assert!(matches!(&e, PeerError::BadOutput(m) if m.contains("o3d_depth_1.f32")));
        let e = b.read_open3d("Traceback", &inputs.dir).unwrap_err();
        assert!(matches!(&e, PeerError::BadOutput(m) if m.contains("Traceback")));
        let missing = b.run_open3d("no-such-python-here", &inputs).unwrap_err();
        assert!(matches!(missing, PeerError::NotRun(..)));
        assert!(b.report(&inputs, &Err(missing)).contains("not run"));
    }
}
