//! A compound (imparipinnate) tomato leaf: petiole and rachis, pairs of major leaflets with
//! small intercalary leaflets between them, and a terminal leaflet.
//!
//! The rachis leaves the stem at the leaf angle and bends down along its length (droop).
//! Each leaflet blade is an ovate, slightly serrated, V-folded strip around a curved midrib,
//! triangulated into thin triangles with `(u, v)` texture coordinates for the vein texture.

use nalgebra::{Point3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::lsystem::LeafTraits;
use crate::organ::{Geometry, Patch, Segment, direction, patch_extents, segment_extents};

/// Rachis length as a fraction of the leaf length (the terminal leaflet makes the rest).
const RACHIS_FRACTION: f64 = 0.8;
/// Where the first leaflet pair sits along the rachis (the bare petiole below it).
const FIRST_PAIR_AT: f64 = 0.32;
/// Major leaflet length relative to the leaf length.
const LEAFLET_LENGTH: f64 = 0.34;
/// Leaflet width / length before the leaf's width trait.
const LEAFLET_ASPECT: f64 = 0.54;
/// Rachis sample segments.
const RACHIS_SEGMENTS: usize = 8;

/// One leaf.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Leaf {
    pub traits: LeafTraits,
    /// Insertion point on the stem surface.
    pub anchor: Point3<f64>,
    /// Azimuth of the leaf (radians).
    pub azimuth: f64,
    /// 0 = youngest (top) .. 1 = oldest (bottom): yellower, darker leaves below.
    pub age: f64,
    /// Scale applied to fit the plant box (1 = as drawn).
    pub fit_scale: f64,
    /// Petiole, rachis and petiolules.
    pub axes: Vec<Segment>,
    /// Leaflet blades.
    pub leaflets: Vec<Patch>,
}

impl Geometry for Leaf {
    fn points_mut(&mut self, f: &mut dyn FnMut(&mut Point3<f64>)) {
        f(&mut self.anchor);
        for s in &mut self.axes {
            f(&mut s.a);
            f(&mut s.b);
        }
        for p in &mut self.leaflets {
            p.vertices.iter_mut().for_each(&mut *f);
        }
    }
    fn radii_mut(&mut self, f: &mut dyn FnMut(&mut f64)) {
        self.axes.iter_mut().for_each(|s| f(&mut s.radius));
    }
    fn extent_points(&self) -> Vec<(Point3<f64>, [f64; 3])> {
        let mut out = Vec::new();
        segment_extents(&self.axes, &mut out);
        patch_extents(&self.leaflets, &mut out);
        out
    }
}

/// Builds the leaf at stem node `node` (stem radius `stem_radius`) facing `azimuth`.
pub fn build_leaf(
    traits: &LeafTraits,
    node: Point3<f64>,
    stem_radius: f64,
    azimuth: f64,
    age: f64,
) -> Leaf {
    let mut rng = ChaCha8Rng::seed_from_u64(traits.seed);
    let l = traits.length;
    let anchor = node + direction(azimuth, 0.0) * stem_radius * 0.8;
    let rachis_len = l * RACHIS_FRACTION;
    let sway = (rng.random::<f64>() - 0.5) * 0.5;
    let thick = if traits.young { 0.6 } else { 1.0 };

    // The rachis polyline: elevation falls from the leaf angle by the droop, a slight sway.
    let mut pts = vec![anchor];
    let mut dirs = Vec::new();
    for i in 0..RACHIS_SEGMENTS {
        let f = (i as f64 + 0.5) / RACHIS_SEGMENTS as f64;
        let d = direction(
            azimuth + sway * f,
            traits.angle - traits.droop * f.powf(1.4),
        );
        dirs.push(d);
        let last = *pts.last().unwrap();
        pts.push(last + d * (rachis_len / RACHIS_SEGMENTS as f64));
    }
    let mut axes = Vec::new();
    for i in 0..RACHIS_SEGMENTS {
        let f = i as f64 / RACHIS_SEGMENTS as f64;
        let r = thick * (0.0036 - 0.0022 * f);
        axes.push(Segment::new(pts[i], pts[i + 1], r));
    }
    // Point and tangent at a fraction `f` of the rachis.
    let at = |f: f64| -> (Point3<f64>, Vector3<f64>) {
        let x = (f * RACHIS_SEGMENTS as f64).clamp(0.0, RACHIS_SEGMENTS as f64 - 1e-9);
        let i = x.floor() as usize;
        let w = x - i as f64;
        (pts[i] + (pts[i + 1] - pts[i]) * w, dirs[i])
    };

    let mut leaflets = Vec::new();
    let pairs = traits.pairs.max(1) as usize;
    let lmax = LEAFLET_LENGTH * l;
    let aspect = LEAFLET_ASPECT * traits.width;
    let mut place = |rng: &mut ChaCha8Rng,
                     axes: &mut Vec<Segment>,
                     f: f64,
                     side: f64,
                     len: f64,
                     spread: f64| {
        let (p, t) = at(f);
        let up0 = Vector3::z();
        let n0 = (up0 - t * up0.dot(&t))
            .try_normalize(1e-9)
            .unwrap_or(Vector3::x());
        let lat = t.cross(&n0) * side;
        let beta = spread + (rng.random::<f64>() - 0.5) * 0.25;
        let tilt = -0.35 + 0.45 * rng.random::<f64>();
        let eu = (t * beta.cos() + lat * beta.sin() + n0 * tilt).normalize();
        let stalk = 0.012 * (len / 0.1).min(1.2);
        let base = p + eu * stalk;
        axes.push(Segment::new(p, base, thick * 0.0011));
        leaflets.push(build_blade(rng, base, eu, n0, len, aspect));
    };
    for j in 0..pairs {
        let g = if pairs > 1 {
            j as f64 / (pairs - 1) as f64
        } else {
            1.0
        };
        let f = FIRST_PAIR_AT + (0.93 - FIRST_PAIR_AT) * g;
        let len = lmax * (0.62 + 0.38 * g);
        for side in [-1.0, 1.0] {
            let ff = f + (rng.random::<f64>() - 0.5) * 0.04;
            let this_len = len * (0.92 + 0.16 * rng.random::<f64>());
            place(&mut rng, &mut axes, ff, side, this_len, 1.05);
        }
        // Small intercalary leaflets between this pair and the next.
        if j + 1 < pairs {
            let fm = f + (0.93 - FIRST_PAIR_AT) / (pairs - 1) as f64 * 0.5;
            for side in [-1.0, 1.0] {
                if rng.random::<f64>() < 0.8 {
                    place(&mut rng, &mut axes, fm, side, len * 0.38, 1.35);
                }
            }
        }
    }
    // Terminal leaflet, continuing the rachis.
    let (tip, t) = at(1.0);
    let n0 = (Vector3::z() - t * t.z)
        .try_normalize(1e-9)
        .unwrap_or(Vector3::x());
    leaflets.push(build_blade(&mut rng, tip, t, n0, lmax * 0.95, aspect));

    Leaf {
        traits: *traits,
        anchor,
        azimuth,
        age,
        fit_scale: 1.0,
        axes,
        leaflets,
    }
}

/// One leaflet blade from `base` along `eu` (unit), upper side towards `up` (roughly).
fn build_blade(
    rng: &mut ChaCha8Rng,
    base: Point3<f64>,
    eu: Vector3<f64>,
    up: Vector3<f64>,
    len: f64,
    aspect: f64,
) -> Patch {
    let samples = if len > 0.04 { 11 } else { 5 };
    let twist = (rng.random::<f64>() - 0.5) * 0.6;
    let nb0 = (up - eu * up.dot(&eu))
        .try_normalize(1e-9)
        .unwrap_or(Vector3::z());
    let ev0 = nb0.cross(&eu);
    // Twist the blade about its midrib.
    let nb = nb0 * twist.cos() + ev0 * twist.sin();
    let ev = nb.cross(&eu);
    let curl = 0.08 + 0.2 * rng.random::<f64>();
    let fold = (12.0 + 20.0 * rng.random::<f64>()).to_radians();
    let teeth = 7.0 + 4.0 * rng.random::<f64>();
    let lobes = 1.5 + 1.2 * rng.random::<f64>();
    let phase = [rng.random::<f64>(), rng.random::<f64>()];
    let half_width = 0.5 * len * aspect;

    let mut patch = Patch::default();
    let mut mid = Vec::with_capacity(samples);
    let mut edges = [Vec::with_capacity(samples), Vec::with_capacity(samples)];
    for k in 0..samples {
        let u = k as f64 / (samples - 1) as f64;
        let m = base + eu * (len * u) - nb * (curl * len * u * u);
        // Ovate outline, widest at ~40 % of the length, pointed tip; serrated edge.
        let shape = (std::f64::consts::PI * u.powf(0.75))
            .sin()
            .max(0.0)
            .powf(0.9);
        mid.push(patch.push_vertex(m, [u, 0.0]));
        for (s, side) in [-1.0f64, 1.0].iter().enumerate() {
            // Shallow lobes and small teeth: tomato leaflet margins are never smooth.
            let saw = 1.0 - 0.12 * ((u * teeth + phase[s]).fract());
            let lobe = 1.0 + 0.2 * (std::f64::consts::TAU * (u * lobes + phase[s])).sin();
            let w = half_width * shape * saw * lobe;
            let e = m + ev * (side * w * fold.cos()) + nb * (w * fold.sin());
            edges[s].push(patch.push_vertex(e, [u, *side]));
        }
    }
    for k in 0..samples - 1 {
        for e in &edges {
            patch.push_oriented([mid[k], mid[k + 1], e[k + 1]], &nb);
            patch.push_oriented([mid[k], e[k + 1], e[k]], &nb);
        }
    }
    patch
}
