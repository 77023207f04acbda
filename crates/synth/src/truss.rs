//! A truss: peduncle and zigzag rachis leaving the stem and hanging down, a pedicel with a
//! knuckle per fruit, tomatoes alternating left and right, and a five-sepal calyx on each.
//!
//! Fruits are placed one by one along the rachis and pushed outwards until they touch no
//! other fruit of the plant and not the stem; a truss that cannot fit the plant box is
//! retried at another azimuth, steeper, then slightly smaller (deterministically).

use nalgebra::{Point3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::lsystem::TrussTraits;
use crate::organ::{Geometry, Patch, Segment, direction, patch_extents, segment_extents};
use crate::params::PlantBox;

/// A tomato: an oblate spheroid (horizontal semi-axes `radius`, vertical `radius * flatten`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Tomato {
    /// Plant-unique id, 1-based (the COCO `track_id`).
    pub track_id: u32,
    /// Centre (metres, plant frame).
    pub centre: Point3<f64>,
    /// Horizontal semi-axis (m): the radius written in the ground truth.
    pub radius: f64,
    /// Vertical / horizontal semi-axis ratio.
    pub flatten: f64,
    /// 0 = green .. 1 = red.
    pub ripeness: f64,
    /// Phytomer of its truss and position along the truss (0 = nearest the stem).
    pub phytomer: u32,
    pub index_in_truss: u32,
}

/// One truss.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Truss {
    pub traits: TrussTraits,
    pub anchor: Point3<f64>,
    /// Azimuth actually used (after collision retries).
    pub azimuth: f64,
    /// Peduncle, rachis and pedicels.
    pub axes: Vec<Segment>,
    pub tomatoes: Vec<Tomato>,
    /// One calyx patch per tomato (same order).
    pub calyces: Vec<Patch>,
}

impl Geometry for Truss {
    fn points_mut(&mut self, f: &mut dyn FnMut(&mut Point3<f64>)) {
        f(&mut self.anchor);
        for s in &mut self.axes {
            f(&mut s.a);
            f(&mut s.b);
        }
        for t in &mut self.tomatoes {
            f(&mut t.centre);
        }
        for p in &mut self.calyces {
            p.vertices.iter_mut().for_each(&mut *f);
        }
    }
    fn radii_mut(&mut self, f: &mut dyn FnMut(&mut f64)) {
        self.axes.iter_mut().for_each(|s| f(&mut s.radius));
        self.tomatoes.iter_mut().for_each(|t| f(&mut t.radius));
    }
    fn extent_points(&self) -> Vec<(Point3<f64>, [f64; 3])> {
        let mut out = Vec::new();
        segment_extents(&self.axes, &mut out);
        patch_extents(&self.calyces, &mut out);
        for t in &self.tomatoes {
            out.push((t.centre, [t.radius, t.radius, t.radius * t.flatten]));
        }
        out
    }
}

/// What a new truss must not collide with.
pub struct Obstacles<'a> {
    pub stem: &'a [Segment],
    /// Tomatoes already placed on the plant.
    pub tomatoes: &'a [Tomato],
    pub bounds: &'a PlantBox,
}

/// Gap kept between fruits, and between a fruit and the stem (m).
const GAP: f64 = 0.002;

/// Builds the truss at stem node `node` (stem radius `stem_radius`), facing `azimuth`.
/// Track ids are left at 0 (the plant numbers them).
pub fn build_truss(
    traits: &TrussTraits,
    node: Point3<f64>,
    stem_radius: f64,
    azimuth: f64,
    obstacles: &Obstacles,
) -> Truss {
    let mut last = None;
    for attempt in 0..36u32 {
        let turn = [0.0, 0.45, -0.45, 0.9, -0.9, 1.35][(attempt % 6) as usize];
        let steeper = 0.12 * (attempt / 6) as f64;
        let shrink = 0.93f64.powi((attempt / 12) as i32);
        let truss = layout(
            traits,
            node,
            stem_radius,
            azimuth + turn,
            steeper,
            shrink,
            obstacles,
        );
        let ok = fits(&truss, obstacles);
        if ok {
            return truss;
        }
        last = Some(truss);
    }
    last.expect("at least one attempt")
}

fn fits(truss: &Truss, o: &Obstacles) -> bool {
    let in_box = truss.extent_points().iter().all(|(p, h)| {
        (0..3).all(|k| p[k] - h[k] >= o.bounds.min[k] && p[k] + h[k] <= o.bounds.max[k])
    });
    in_box
        && (0..truss.tomatoes.len()).all(|i| {
            let t = &truss.tomatoes[i];
            clear_of(t.centre, t.radius, o, &truss.tomatoes[..i])
        })
}

/// True when a fruit at `c` with bounding radius `r` touches no obstacle and no fruit of
/// `same_truss`.
fn clear_of(c: Point3<f64>, r: f64, o: &Obstacles, same_truss: &[Tomato]) -> bool {
    o.stem
        .iter()
        .all(|s| s.axis_distance(&c) >= r + s.radius + GAP)
        && o.tomatoes
            .iter()
            .chain(same_truss)
            .all(|t| (t.centre - c).norm() >= r + t.radius + GAP)
}

fn layout(
    traits: &TrussTraits,
    node: Point3<f64>,
    stem_radius: f64,
    azimuth: f64,
    steeper: f64,
    shrink: f64,
    o: &Obstacles,
) -> Truss {
    let mut rng = ChaCha8Rng::seed_from_u64(traits.seed);
    let out = direction(azimuth, 0.0);
    let lateral = Vector3::new(-azimuth.sin(), azimuth.cos(), 0.0);
    let anchor = node + out * stem_radius * 0.8;
    // Peduncle: a short rise away from the stem, then the rachis hangs at its elevation.
    let p1 = anchor + out * 0.028 + Vector3::z() * 0.010;
    let rdir = direction(azimuth, traits.elevation - steeper);
    let mut axes = vec![Segment::new(anchor, p1, 0.0034)];
    let mut tomatoes: Vec<Tomato> = Vec::new();
    let mut calyces = Vec::new();
    let mut rachis = vec![p1];
    let mut s = 0.004;
    let mut prev_r = 0.0;
    for i in 0..traits.fruits {
        let jitter = 0.92 + 0.16 * rng.random::<f64>();
        let r = traits.radius * traits.growth * shrink * (1.0 - 0.035 * i as f64) * jitter;
        let k = traits.flatten;
        let side = if i % 2 == 0 { 1.0 } else { -1.0 };
        let hang = 0.009 + 0.008 * rng.random::<f64>();
        let swing = (rng.random::<f64>() - 0.5) * 0.3 * r;
        s += if i == 0 { 0.6 * r } else { 0.55 * (r + prev_r) };
        prev_r = r;
        let centre_at = |s: f64| {
            let rp = p1 + rdir * s + lateral * (side * 0.004);
            let c = rp + lateral * (side * 0.62 * r) + out * swing - Vector3::z() * (r * k + hang);
            (rp, c)
        };
        // Push the fruit along the rachis until it is clear of everything placed so far.
        let (mut rp, mut c) = centre_at(s);
        let mut tries = 0;
        while !clear_of(c, r, o, &tomatoes) && tries < 60 {
            s += 0.003;
            (rp, c) = centre_at(s);
            tries += 1;
        }
        rachis.push(rp);
        let ripeness =
            (traits.ripeness - 0.07 * i as f64 + (rng.random::<f64>() - 0.5) * 0.1).clamp(0.0, 1.0);
        let top = c + Vector3::z() * (r * k);
        // Pedicel with its knuckle (abscission zone) half way.
        let knee = rp + (top - rp) * 0.5 + out * 0.004;
        axes.push(Segment::new(rp, knee, 0.0017));
        axes.push(Segment::new(
            knee,
            top - Vector3::z() * (0.25 * r * k),
            0.0015,
        ));
        calyces.push(calyx(&mut rng, c, r, k));
        tomatoes.push(Tomato {
            track_id: 0,
            centre: c,
            radius: r,
            flatten: k,
            ripeness,
            phytomer: traits.phytomer,
            index_in_truss: i,
        });
    }
    // The rachis polyline, ending a little past the last fruit.
    let end = *rachis.last().unwrap() + rdir * 0.012;
    rachis.push(end);
    for w in rachis.windows(2) {
        axes.push(Segment::new(w[0], w[1], 0.0026));
    }
    Truss {
        traits: *traits,
        anchor,
        azimuth,
        axes,
        tomatoes,
        calyces,
    }
}

/// Five sepals lying on top of the fruit (spheroid centre `c`, radius `r`, flatten `k`).
fn calyx(rng: &mut ChaCha8Rng, c: Point3<f64>, r: f64, k: f64) -> Patch {
    let mut patch = Patch::default();
    let rot = rng.random::<f64>() * std::f64::consts::TAU;
    // Surface point at polar angle `theta` from the top, azimuth `a`, lifted along the normal.
    let surf = |theta: f64, a: f64, lift: f64| {
        let radial = direction(a, 0.0);
        let p = c + radial * (r * theta.sin()) + Vector3::z() * (r * k * theta.cos());
        let n = (radial * theta.sin() + Vector3::z() * (theta.cos() / k)).normalize();
        p + n * lift
    };
    let centre = patch.push_vertex(surf(0.0, 0.0, 0.0012), [0.0, 0.0]);
    for j in 0..5 {
        let a = rot + j as f64 * std::f64::consts::TAU / 5.0 + (rng.random::<f64>() - 0.5) * 0.3;
        let tip_theta = 0.55 + 0.3 * rng.random::<f64>();
        let curl = 0.0015 + 0.004 * rng.random::<f64>();
        let half = 0.22;
        let l = patch.push_vertex(surf(0.28, a - half, 0.0014), [0.4, -1.0]);
        let rr = patch.push_vertex(surf(0.28, a + half, 0.0014), [0.4, 1.0]);
        let tip = patch.push_vertex(surf(tip_theta, a, curl), [1.0, 0.0]);
        let up = direction(a, 0.0) * 0.3 + Vector3::z();
        patch.push_oriented([centre, l, rr], &up);
        patch.push_oriented([l, tip, rr], &up);
    }
    patch
}
