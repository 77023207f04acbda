//! A small seeded simulator of a robot photographing a tomato plant, for the
//! tracker tests. Self-contained: tomatoes are spheres around a vertical stem,
//! the camera is a pinhole we write here, detections are the true boxes plus
//! noise, embeddings the true identity plus noise.
//!
//! * Plant: stem on the z axis, tomatoes at heights 0.3-1.5 m, 0.06-0.20 m from
//!   the stem, radius 2.5-3.5 cm, not intersecting.
//! * Camera: 960 x 540, f = 600 px, on the aisle side of the plant (azimuth within
//!   +-70 deg), 0.45-0.8 m from the stem, looking at the stem. Random viewpoints
//!   are independent; sorted viewpoints follow a slow random walk.
//! * Visibility: in front of the camera, at least half the box inside the image,
//!   not hidden behind a nearer tomato (the nearer disc covers the far centre),
//!   tomatoes on the far side of the stem hidden by leaves with probability 0.6,
//!   and any remaining one missed with probability `miss_rate`.
#![allow(dead_code)]

use motdetr_geometry::BoxXywh;
use motdetr_metrics::MotRow as MetricRow;
use motdetr_track::nalgebra::{Matrix3, Vector3};
use motdetr_track::{Detection, MotRow, Tracker};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

pub const WIDTH: f64 = 960.0;
pub const HEIGHT: f64 = 540.0;
pub const FOCAL: f64 = 600.0;

#[derive(Debug, Clone, Copy)]
pub struct SimConfig {
    pub tomatoes: usize,
    pub frames: u32,
    pub embedding_dim: usize,
    /// Per-entry std of the embedding noise, relative to the identity vector's
    /// unit-variance entries: two views of one tomato have cosine ~ 1 / (1 + s^2).
    pub embedding_noise: f64,
    /// Std of the 3D position noise per axis, metres.
    pub position_noise: f64,
    /// Std of the box corner noise, pixels.
    pub box_noise: f64,
    pub miss_rate: f64,
    /// Sorted (smooth camera path) instead of random viewpoints.
    pub sorted: bool,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            tomatoes: 25,
            frames: 100,
            embedding_dim: 128,
            embedding_noise: 0.3,
            position_noise: 0.005,
            box_noise: 0.0,
            miss_rate: 0.1,
            sorted: false,
        }
    }
}

/// A pinhole camera: world point `p` -> camera `R (p - c)`, x right, y down, z forward.
#[derive(Debug, Clone, Copy)]
pub struct Camera {
    pub centre: Vector3<f64>,
    pub world_to_camera: Matrix3<f64>,
}

impl Camera {
    pub fn looking_at(centre: Vector3<f64>, target: Vector3<f64>) -> Self {
        let forward = (target - centre).normalize();
        let up = Vector3::z();
        let right = forward.cross(&up).normalize();
        let down = forward.cross(&right);
        let world_to_camera =
            Matrix3::from_rows(&[right.transpose(), down.transpose(), forward.transpose()]);
        Self {
            centre,
            world_to_camera,
        }
    }

    /// Camera-frame coordinates.
    pub fn camera_coordinates(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.world_to_camera * (p - self.centre)
    }

    /// Pixel of a camera-frame point (z > 0).
    pub fn project(&self, q: &Vector3<f64>) -> (f64, f64) {
        (
            FOCAL * q.x / q.z + WIDTH / 2.0,
            FOCAL * q.y / q.z + HEIGHT / 2.0,
        )
    }
}

#[derive(Debug, Clone)]
pub struct Scene {
    pub centres: Vec<Vector3<f64>>,
    pub radii: Vec<f64>,
    /// `[tomatoes][D]` identity vectors, entries N(0, 1).
    pub identities: Vec<Vec<f32>>,
}

#[derive(Debug, Clone)]
pub struct SimFrame {
    pub frame: u32,
    pub detections: Vec<Detection>,
    /// `truth[i]`: tomato index of detection `i`.
    pub truth: Vec<usize>,
}

#[derive(Debug, Clone)]
pub struct SimSequence {
    pub scene: Scene,
    pub frames: Vec<SimFrame>,
    /// Ground truth in MOTChallenge form (id = tomato index + 1).
    pub gt_rows: Vec<MetricRow>,
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    rng.sample::<f64, _>(StandardNormal)
}

pub fn make_scene(config: &SimConfig, rng: &mut ChaCha8Rng) -> Scene {
    let mut centres: Vec<Vector3<f64>> = Vec::new();
    let mut radii: Vec<f64> = Vec::new();
    while centres.len() < config.tomatoes {
        let r = rng.random_range(0.025..0.035);
        let theta = rng.random_range(0.0..std::f64::consts::TAU);
        let rho = rng.random_range(0.06..0.20);
        let c = Vector3::new(
            rho * theta.cos(),
            rho * theta.sin(),
            rng.random_range(0.3..1.5),
        );
        if centres
            .iter()
            .zip(&radii)
            .all(|(o, ro)| (o - c).norm() > r + ro + 0.005)
        {
            centres.push(c);
            radii.push(r);
        }
    }
    let identities = identity_vectors(config.tomatoes, config.embedding_dim, rng);
    Scene {
        centres,
        radii,
        identities,
    }
}

/// `[n][d]` identity vectors with norm `sqrt(d)` (entries of unit variance).
///
/// Gaussian draws, Gram-Schmidt orthogonalised while `n <= d`: a re-ID head
/// trained with an identity-classification loss pushes identities apart, and
/// independent draws in 128-D have cosines of std 0.09, which would put about 1 %
/// of different-tomato pairs inside the 0.8 cosine gate with no noise at all.
pub fn identity_vectors(n: usize, d: usize, rng: &mut ChaCha8Rng) -> Vec<Vec<f32>> {
    let mut out: Vec<Vec<f64>> = Vec::with_capacity(n);
    for k in 0..n {
        let mut v: Vec<f64> = (0..d).map(|_| normal(rng)).collect();
        if k < d {
            for u in &out {
                let dot: f64 = v.iter().zip(u).map(|(a, b)| a * b).sum::<f64>() / d as f64;
                for (a, b) in v.iter_mut().zip(u) {
                    *a -= dot * b;
                }
            }
        }
        let norm = v.iter().map(|a| a * a).sum::<f64>().sqrt();
        let scale = (d as f64).sqrt() / norm;
        out.push(v.into_iter().map(|a| a * scale).collect());
    }
    out.into_iter()
        .map(|v| v.into_iter().map(|a| a as f32).collect())
        .collect()
}

/// Azimuth, distance and height of a viewpoint.
#[derive(Debug, Clone, Copy)]
struct Viewpoint {
    azimuth: f64,
    distance: f64,
    height: f64,
}

impl Viewpoint {
    fn random(rng: &mut ChaCha8Rng) -> Self {
        Self {
            azimuth: rng.random_range(-1.2..1.2),
            distance: rng.random_range(0.45..0.8),
            height: rng.random_range(0.4..1.4),
        }
    }

    fn walk(self, rng: &mut ChaCha8Rng) -> Self {
        Self {
            azimuth: (self.azimuth + 0.03 * normal(rng)).clamp(-1.2, 1.2),
            distance: (self.distance + 0.01 * normal(rng)).clamp(0.45, 0.8),
            height: (self.height + 0.02 * normal(rng)).clamp(0.4, 1.4),
        }
    }

    fn camera(self) -> Camera {
        let centre = Vector3::new(
            self.distance * self.azimuth.cos(),
            self.distance * self.azimuth.sin(),
            self.height,
        );
        Camera::looking_at(centre, Vector3::new(0.0, 0.0, self.height))
    }
}

/// The visible tomatoes of one view and their true boxes.
pub fn visible(
    scene: &Scene,
    camera: &Camera,
    miss_rate: f64,
    rng: &mut ChaCha8Rng,
) -> Vec<(usize, BoxXywh)> {
    let cam_dir = Vector3::new(camera.centre.x, camera.centre.y, 0.0).normalize();
    let mut projected: Vec<(usize, f64, f64, f64, f64)> = Vec::new(); // (k, u, v, r_px, depth)
    for (k, (c, &r)) in scene.centres.iter().zip(&scene.radii).enumerate() {
        let q = camera.camera_coordinates(c);
        if q.z < 0.1 {
            continue;
        }
        let (u, v) = camera.project(&q);
        projected.push((k, u, v, FOCAL * r / q.z, q.z));
    }
    let mut out = Vec::new();
    for &(k, u, v, rp, depth) in &projected {
        let b = BoxXywh::new(u - rp, v - rp, 2.0 * rp, 2.0 * rp);
        let clipped = b.to_xyxy().clip(WIDTH, HEIGHT);
        if clipped.area() < 0.5 * b.area() {
            continue;
        }
        let hidden_by_tomato = projected.iter().any(|&(j, u2, v2, r2, d2)| {
            j != k && d2 < depth && ((u - u2).powi(2) + (v - v2).powi(2)).sqrt() < r2
        });
        if hidden_by_tomato {
            continue;
        }
        let side = Vector3::new(scene.centres[k].x, scene.centres[k].y, 0.0);
        let far_side = side.dot(&cam_dir) < 0.0;
        if far_side && rng.random::<f64>() < 0.6 {
            continue;
        }
        if rng.random::<f64>() < miss_rate {
            continue;
        }
        out.push((k, clipped.to_xywh()));
    }
    out
}

pub fn simulate(config: &SimConfig, seed: u64) -> SimSequence {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let scene = make_scene(config, &mut rng);
    let mut view = Viewpoint::random(&mut rng);
    let mut frames = Vec::new();
    let mut gt_rows = Vec::new();
    for frame in 1..=config.frames {
        view = if config.sorted && frame > 1 {
            view.walk(&mut rng)
        } else if frame > 1 {
            Viewpoint::random(&mut rng)
        } else {
            view
        };
        let camera = view.camera();
        let seen = visible(&scene, &camera, config.miss_rate, &mut rng);
        let mut detections = Vec::new();
        let mut truth = Vec::new();
        for (k, b) in seen {
            gt_rows.push(MetricRow {
                frame,
                id: k as i64 + 1,
                bbox: b,
                conf: 1.0,
            });
            let n = config.box_noise;
            let mut noisy = BoxXywh::new(
                b.x + n * normal(&mut rng),
                b.y + n * normal(&mut rng),
                b.w + n * normal(&mut rng),
                b.h + n * normal(&mut rng),
            );
            noisy.w = noisy.w.max(1.0);
            noisy.h = noisy.h.max(1.0);
            let embedding: Vec<f32> = scene.identities[k]
                .iter()
                .map(|&e| e + (config.embedding_noise * normal(&mut rng)) as f32)
                .collect();
            let p = config.position_noise;
            let position = scene.centres[k]
                + Vector3::new(
                    p * normal(&mut rng),
                    p * normal(&mut rng),
                    p * normal(&mut rng),
                );
            detections.push(
                Detection::boxed(noisy, 0.9)
                    .with_embedding(embedding)
                    .with_position(position),
            );
            truth.push(k);
        }
        frames.push(SimFrame {
            frame,
            detections,
            truth,
        });
    }
    SimSequence {
        scene,
        frames,
        gt_rows,
    }
}

/// Runs a tracker over a simulated sequence; returns its rows in the metrics' form.
pub fn run(tracker: &mut dyn Tracker, seq: &SimSequence) -> Vec<MetricRow> {
    let mut rows: Vec<MotRow> = Vec::new();
    for f in &seq.frames {
        let a = tracker
            .step(f.frame, &f.detections)
            .expect("valid simulated input");
        rows.extend(a.mot_rows(&f.detections));
    }
    rows.into_iter()
        .map(|r| MetricRow {
            frame: r.frame,
            id: r.id as i64,
            bbox: r.bbox,
            conf: r.conf,
        })
        .collect()
}

/// Scores of a tracker on a sequence.
#[derive(Debug, Clone, Copy)]
pub struct Scores {
    pub hota: f64,
    pub ass_a: f64,
    pub det_a: f64,
    pub idsw: f64,
}

pub fn score(seq: &SimSequence, rows: &[MetricRow]) -> Scores {
    let r = motdetr_metrics::evaluate_sequence(&seq.gt_rows, rows, Some(seq.frames.len()))
        .expect("valid rows");
    let m = r.metrics();
    Scores {
        hota: m["HOTA"],
        ass_a: m["AssA"],
        det_a: m["DetA"],
        idsw: m["IDSW"],
    }
}

/// The sequence's detections as the JSON Lines of `cargo xtask track`, numbers
/// rounded to `decimals` (embeddings and positions) and 2 decimals (boxes).
pub fn to_jsonl(seq: &SimSequence, decimals: i32) -> String {
    let round = |v: f64, d: i32| {
        let s = 10f64.powi(d);
        (v * s).round() / s
    };
    let mut out = String::new();
    for f in &seq.frames {
        for d in &f.detections {
            let list = |v: &mut dyn Iterator<Item = f64>| {
                v.map(|x| serde_json::Value::from(x).to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            let b = d.bbox;
            let mut line = format!(
                "{{\"frame\": {}, \"bbox\": [{}], \"score\": {}",
                f.frame,
                list(&mut [b.x, b.y, b.w, b.h].into_iter().map(|v| round(v, 2))),
                d.score
            );
            if let Some(e) = &d.embedding {
                let e = list(&mut e.iter().map(|&v| round(v as f64, decimals)));
                line.push_str(&format!(", \"embedding\": [{e}]"));
            }
            if let Some(p) = &d.position {
                let p = list(&mut p.iter().map(|&v| round(v, decimals)));
                line.push_str(&format!(", \"position\": [{p}]"));
            }
            line.push('}');
            out.push_str(&line);
            out.push('\n');
        }
    }
    out
}
