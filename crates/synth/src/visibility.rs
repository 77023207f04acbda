//! Primary visibility of a pinhole camera by screen-space binning: the exact closest hit of
//! every pixel-centre ray, without walking the BVH per ray.
//!
//! All primary rays start at the camera centre, so a primitive can only be hit by the
//! pixels inside its projected bounding box, and never closer than its distance from the
//! camera. Per frame:
//! 1. every primitive gets a conservative pixel box (its bounding-box corners projected,
//!    widened by a pixel; clipped to the near plane first when it straddles it) and `d_min`,
//!    the distance from the camera centre to its bounding box;
//! 2. primitives are sorted by `d_min` and binned into 8 x 8 pixel tiles (so each tile's
//!    list is sorted too);
//! 3. each pixel walks its tile's list in that order, skips entries whose box does not
//!    hold it, intersects the rest exactly ([`Shape::intersect`]) and stops at the first
//!    entry with `d_min >= t_best`: nothing after it can be nearer.
//!
//! Every primitive a ray can hit is tested until the closest hit is proven, so the result
//! is the closest hit, the same as [`crate::bvh::Bvh::intersect`]; on plant scenes it is
//! several times faster because occluded primitives are never looked at. Shadow rays
//! (not from one centre) still use the BVH.

use rayon::prelude::*;

use crate::primitive::{Aabb, Ray, V3};
use crate::render::{PixelRays, TraceHit};
use crate::scene::{FLOOR_Z, Scene};

/// Tile side in pixels.
pub const TILE: usize = 8;

/// One binned primitive: lower bound of its hit distance, its pixel box, its id.
#[derive(Debug, Clone, Copy)]
struct Entry {
    d_min: f32,
    c0: u16,
    r0: u16,
    c1: u16,
    r1: u16,
    prim: u32,
}

/// The binned scene for one camera.
pub struct ScreenBins {
    tiles_x: usize,
    tiles_y: usize,
    /// Tile `k` holds `entries[offsets[k]..offsets[k + 1]]`, sorted by `d_min`.
    offsets: Vec<u32>,
    entries: Vec<Entry>,
}

/// Nearest accepted hit distance (m), as the renderer's.
const T_MIN: f32 = 1e-5;
/// Boxes are clipped to `z >= NEAR` (m) in the camera frame before projection: no ray
/// of a pinhole with a finite field of view reaches anything nearer.
const NEAR: f32 = 1e-6;

impl ScreenBins {
    /// Bins the scene's primitives for the camera `rays`.
    pub fn new(scene: &Scene, rays: &PixelRays) -> ScreenBins {
        let (w, h) = (rays.width as usize, rays.height as usize);
        let tiles_x = w.div_ceil(TILE);
        let tiles_y = h.div_ceil(TILE);
        let mut visible: Vec<Entry> = scene
            .shapes
            .par_iter()
            .enumerate()
            .filter_map(|(i, s)| {
                pixel_box(&s.aabb(), rays).map(|(d, c0, r0, c1, r1)| Entry {
                    d_min: d,
                    c0,
                    r0,
                    c1,
                    r1,
                    prim: i as u32,
                })
            })
            .collect();
        visible.par_sort_unstable_by(|a, b| a.d_min.total_cmp(&b.d_min).then(a.prim.cmp(&b.prim)));
        // Counting pass, prefix sums, filling pass (CSR).
        let n_tiles = tiles_x * tiles_y;
        let mut counts = vec![0u32; n_tiles + 1];
        let tile_range = |e: &Entry| {
            (
                e.c0 as usize / TILE,
                e.r0 as usize / TILE,
                e.c1 as usize / TILE,
                e.r1 as usize / TILE,
            )
        };
        for e in &visible {
            let (tx0, ty0, tx1, ty1) = tile_range(e);
            for ty in ty0..=ty1 {
                for tx in tx0..=tx1 {
                    counts[ty * tiles_x + tx + 1] += 1;
                }
            }
        }
        for k in 0..n_tiles {
            counts[k + 1] += counts[k];
        }
        let offsets = counts.clone();
        let mut fill = counts;
        let mut entries = vec![
            Entry {
                d_min: 0.0,
                c0: 0,
                r0: 0,
                c1: 0,
                r1: 0,
                prim: 0
            };
            offsets[n_tiles] as usize
        ];
        for e in &visible {
            let (tx0, ty0, tx1, ty1) = tile_range(e);
            for ty in ty0..=ty1 {
                for tx in tx0..=tx1 {
                    let k = ty * tiles_x + tx;
                    entries[fill[k] as usize] = *e;
                    fill[k] += 1;
                }
            }
        }
        ScreenBins {
            tiles_x,
            tiles_y,
            offsets,
            entries,
        }
    }

    /// Diagnostics: `(entries over all tiles, longest tile list)`.
    pub fn stats(&self) -> (usize, usize) {
        let longest = self
            .offsets
            .windows(2)
            .map(|w| (w[1] - w[0]) as usize)
            .max()
            .unwrap_or(0);
        (self.entries.len(), longest)
    }

    /// Diagnostics: entries walked and intersections tried for one pixel.
    pub fn cost(&self, scene: &Scene, ray: &Ray, col: usize, row: usize) -> (u32, u32) {
        let mut t_best = f32::INFINITY;
        if scene.floor && ray.dir.z < 0.0 && ray.origin.z > FLOOR_Z {
            t_best = (FLOOR_Z - ray.origin.z) / ray.dir.z;
        }
        let k = (row / TILE) * self.tiles_x + col / TILE;
        let (c, r) = (col as u16, row as u16);
        let (mut walked, mut tested) = (0, 0);
        for e in &self.entries[self.offsets[k] as usize..self.offsets[k + 1] as usize] {
            walked += 1;
            if e.d_min >= t_best {
                break;
            }
            if c < e.c0 || c > e.c1 || r < e.r0 || r > e.r1 {
                continue;
            }
            tested += 1;
            if let Some(h) = scene.shapes[e.prim as usize].intersect(ray, T_MIN, t_best) {
                t_best = h.t;
            }
        }
        (walked, tested)
    }

    /// Number of tile rows.
    pub fn tiles_y(&self) -> usize {
        self.tiles_y
    }

    /// Closest hit of the ray through pixel `(col, row)` (which must be in the image).
    #[inline]
    pub fn trace(&self, scene: &Scene, ray: &Ray, col: usize, row: usize) -> Option<TraceHit> {
        let mut t_best = f32::INFINITY;
        let mut best = None;
        if scene.floor && ray.dir.z < 0.0 && ray.origin.z > FLOOR_Z {
            t_best = (FLOOR_Z - ray.origin.z) / ray.dir.z;
            best = Some(TraceHit {
                t: t_best,
                prim: None,
                b1: 0.0,
                b2: 0.0,
            });
        }
        let k = (row / TILE) * self.tiles_x + col / TILE;
        let (c, r) = (col as u16, row as u16);
        for e in &self.entries[self.offsets[k] as usize..self.offsets[k + 1] as usize] {
            if e.d_min >= t_best {
                break;
            }
            if c < e.c0 || c > e.c1 || r < e.r0 || r > e.r1 {
                continue;
            }
            if let Some(h) = scene.shapes[e.prim as usize].intersect(ray, T_MIN, t_best) {
                t_best = h.t;
                best = Some(TraceHit {
                    t: h.t,
                    prim: Some(e.prim),
                    b1: h.b1,
                    b2: h.b2,
                });
            }
        }
        best
    }
}

/// `(d_min, c0, r0, c1, r1)` of a box seen by the camera, or `None` when no pixel-centre
/// ray can reach it.
fn pixel_box(b: &Aabb, rays: &PixelRays) -> Option<(f32, u16, u16, u16, u16)> {
    let (w, h) = (rays.width as f32, rays.height as f32);
    let o = rays.origin();
    // Distance from the camera centre to the box (0 inside).
    let gap = V3::new(
        (b.min.x - o.x).max(o.x - b.max.x).max(0.0),
        (b.min.y - o.y).max(o.y - b.max.y).max(0.0),
        (b.min.z - o.z).max(o.z - b.max.z).max(0.0),
    );
    let d_min = gap.norm();
    let (mut u0, mut v0, mut u1, mut v1) = (
        f32::INFINITY,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::NEG_INFINITY,
    );
    let mut add = |q: &V3| {
        let (u, v) = rays.project(q);
        u0 = u0.min(u);
        v0 = v0.min(v);
        u1 = u1.max(u);
        v1 = v1.max(v);
    };
    let corner = |k: usize| {
        rays.to_camera(&V3::new(
            if k & 1 == 0 { b.min.x } else { b.max.x },
            if k & 2 == 0 { b.min.y } else { b.max.y },
            if k & 4 == 0 { b.min.z } else { b.max.z },
        ))
    };
    let q: [V3; 8] = std::array::from_fn(corner);
    let front = q.iter().filter(|p| p.z > NEAR).count();
    if front == 0 {
        return None;
    }
    q.iter().filter(|p| p.z > NEAR).for_each(&mut add);
    if front < 8 {
        // The box crosses the near plane: clip it. The clipped box is the hull of its
        // corners in front and the points where its edges cross the plane.
        for a in 0..8 {
            for bit in [1, 2, 4] {
                let c = a | bit;
                if c == a {
                    continue;
                }
                let (p, r) = (q[a], q[c]);
                if (p.z > NEAR) != (r.z > NEAR) {
                    let s = (NEAR - p.z) / (r.z - p.z);
                    let mut x = p + (r - p) * s;
                    x.z = NEAR;
                    add(&x);
                }
            }
        }
    }
    // Pixel centres sit at integer (u, v); one pixel of margin covers rounding.
    let c0 = (u0.floor() - 1.0).max(0.0);
    let r0 = (v0.floor() - 1.0).max(0.0);
    let c1 = (u1.ceil() + 1.0).min(w - 1.0);
    let r1 = (v1.ceil() + 1.0).min(h - 1.0);
    if !(c0 <= c1 && r0 <= r1) {
        return None;
    }
    Some((d_min, c0 as u16, r0 as u16, c1 as u16, r1 as u16))
}
