//! Geometry shared by all organs: capsule segments, small triangle patches, box fitting.

use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::params::PlantBox;

/// A capsule: every point within `radius` of the segment `a`-`b` (metres, plant frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Segment {
    pub a: Point3<f64>,
    pub b: Point3<f64>,
    pub radius: f64,
}

impl Segment {
    pub fn new(a: Point3<f64>, b: Point3<f64>, radius: f64) -> Self {
        Self { a, b, radius }
    }
    /// Distance from `p` to the capsule's axis segment.
    pub fn axis_distance(&self, p: &Point3<f64>) -> f64 {
        let ab = self.b - self.a;
        let h = ((p - self.a).dot(&ab) / ab.norm_squared().max(1e-30)).clamp(0.0, 1.0);
        (p - (self.a + ab * h)).norm()
    }
}

/// A small triangle mesh (a leaflet blade or a calyx) with texture coordinates.
///
/// Triangles are wound so that their normal `(v1 - v0) x (v2 - v0)` points to the organ's
/// upper (adaxial) side; the renderer shades the two sides differently.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Patch {
    pub vertices: Vec<Point3<f64>>,
    /// Per vertex: `u` along the organ's length (0 base .. 1 tip), `v` across (-1 .. 1).
    pub uv: Vec<[f64; 2]>,
    pub triangles: Vec<[u32; 3]>,
}

impl Patch {
    /// Adds a triangle, flipping its winding if its normal points away from `up`;
    /// degenerate (zero-area) triangles are skipped.
    pub fn push_oriented(&mut self, tri: [u32; 3], up: &Vector3<f64>) {
        let [a, b, c] = tri.map(|i| self.vertices[i as usize]);
        let n = (b - a).cross(&(c - a));
        if n.norm() < 1e-12 {
            return;
        }
        if n.dot(up) >= 0.0 {
            self.triangles.push(tri);
        } else {
            self.triangles.push([tri[0], tri[2], tri[1]]);
        }
    }
    pub fn push_vertex(&mut self, p: Point3<f64>, uv: [f64; 2]) -> u32 {
        self.vertices.push(p);
        self.uv.push(uv);
        (self.vertices.len() - 1) as u32
    }
}

/// Anything made of segments and patches that can be moved rigidly or scaled.
pub trait Geometry {
    /// Visits every point and every radius (for scaling).
    fn points_mut(&mut self, f: &mut dyn FnMut(&mut Point3<f64>));
    fn radii_mut(&mut self, f: &mut dyn FnMut(&mut f64));
    /// `(point, clearance)` pairs whose clearance-inflated boxes must stay in bounds.
    fn extent_points(&self) -> Vec<(Point3<f64>, [f64; 3])>;

    /// Applies a rigid motion.
    fn transform(&mut self, iso: &Isometry3<f64>) {
        self.points_mut(&mut |p| *p = iso * *p);
    }

    /// Scales about `anchor` by `s` (points and radii).
    fn scale_about(&mut self, anchor: &Point3<f64>, s: f64) {
        self.points_mut(&mut |p| *p = anchor + (*p - anchor) * s);
        self.radii_mut(&mut |r| *r *= s);
    }

    /// The largest scale `s <= 1` about `anchor` that keeps every extent point inside `b`
    /// (`anchor` must be inside `b`).
    fn fit_scale(&self, anchor: &Point3<f64>, b: &PlantBox) -> f64 {
        let mut s: f64 = 1.0;
        for (p, half) in self.extent_points() {
            for k in 0..3 {
                let d = p[k] - anchor[k];
                // Scaling moves p to anchor + s d; the clearance scales with s as well.
                let hi = d + half[k];
                let lo = d - half[k];
                if hi > 0.0 && anchor[k] + hi > b.max[k] {
                    s = s.min((b.max[k] - anchor[k]) / hi);
                }
                if lo < 0.0 && anchor[k] + lo < b.min[k] {
                    s = s.min((b.min[k] - anchor[k]) / lo);
                }
            }
        }
        s.clamp(0.05, 1.0)
    }
}

/// Extent points of a list of segments.
pub fn segment_extents(segs: &[Segment], out: &mut Vec<(Point3<f64>, [f64; 3])>) {
    for s in segs {
        out.push((s.a, [s.radius; 3]));
        out.push((s.b, [s.radius; 3]));
    }
}

/// Extent points of a list of patches.
pub fn patch_extents(patches: &[Patch], out: &mut Vec<(Point3<f64>, [f64; 3])>) {
    for p in patches {
        out.extend(p.vertices.iter().map(|v| (*v, [0.0; 3])));
    }
}

/// A unit vector at azimuth `phi` (about z from x) and elevation `theta` (above xy).
pub fn direction(phi: f64, theta: f64) -> Vector3<f64> {
    Vector3::new(
        theta.cos() * phi.cos(),
        theta.cos() * phi.sin(),
        theta.sin(),
    )
}
