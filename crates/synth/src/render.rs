//! The CPU RGB-D renderer: one primary ray per pixel through the BVH, in parallel rows.
//!
//! Per pixel it produces
//! * **RGB**: shaded colour ([`crate::shading`]) with optional cast sun shadows;
//! * **depth**: z-depth in metres (camera-frame z, the RealSense / Open3D convention) of the
//!   first surface, exact for the analytic primitives. `NaN` = no return: the ray hit
//!   nothing (the greenhouse far field) or the surface is farther than
//!   [`RenderOptions::max_depth`] (default 3 m). A real L515 would also return the far
//!   greenhouse; we drop it because everything past 3 m is outside the network's
//!   workspace limits and would be zeroed by the normalisation anyway;
//! * **label**: [`crate::label::Label`] code of the first surface (also past `max_depth`).
//!
//! Pixel `(col, row)` is sampled at its centre, which in the OpenCV convention of the
//! geometry crate is the continuous image point `(u, v) = (col, row)`; the ray is
//! `R * ((col - cx) / fx, (row - cy) / fy, 1)`, normalised.
//! Output bytes depend only on the inputs (rows are independent; no float reductions
//! cross threads), so a seed reproduces a view exactly on any number of threads.

use motdetr_geometry::{CameraPose, Intrinsics};
use nalgebra::Matrix3;
use rayon::prelude::*;

use crate::bvh::TraversalStack;
use crate::label::Label;
use crate::primitive::{Ray, Shape, V3};
use crate::scene::{FLOOR_Z, Material, Scene};
use crate::shading::{Lighting, ShadePoint, SrgbTable, environment, shade, to_srgb8};
use crate::visibility::ScreenBins;

/// Nearest accepted hit distance (m): avoids self-hits of secondary rays.
const T_MIN: f32 = 1e-5;

/// Renderer settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    /// Depth beyond this (m) is written as no return.
    pub max_depth: f32,
    /// Cast sun shadows (one BVH shadow ray per lit pixel).
    pub shadows: bool,
}

impl Default for RenderOptions {
    /// 3 m depth range, no cast shadows (the paper's renders have none; shadows cost ~60 %
    /// more time, see the README's benchmark).
    fn default() -> Self {
        Self {
            max_depth: 3.0,
            shadows: false,
        }
    }
}

/// One rendered view; all buffers row-major, `height x width` (x 3 for RGB).
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    /// sRGB 8-bit, `[r, g, b]` per pixel.
    pub rgb: Vec<u8>,
    /// Z-depth in metres, NaN = no return.
    pub depth: Vec<f32>,
    /// [`Label`] codes.
    pub labels: Vec<u32>,
}

/// The camera's rays: pixel -> world ray, the same arithmetic for the renderer and for
/// the ground truth's unoccluded-area count.
#[derive(Debug, Clone, Copy)]
pub struct PixelRays {
    origin: V3,
    rot: Matrix3<f32>,
    fx: f32,
    fy: f32,
    inv_fx: f32,
    inv_fy: f32,
    cx: f32,
    cy: f32,
    pub width: u32,
    pub height: u32,
}

impl PixelRays {
    pub fn new(camera: &Intrinsics, pose: &CameraPose) -> Self {
        let t = pose.camera_to_world.translation.vector;
        let r = pose.camera_to_world.rotation.to_rotation_matrix();
        Self {
            origin: V3::new(t.x as f32, t.y as f32, t.z as f32),
            rot: r.matrix().map(|v| v as f32),
            fx: camera.fx() as f32,
            fy: camera.fy() as f32,
            inv_fx: (1.0 / camera.fx()) as f32,
            inv_fy: (1.0 / camera.fy()) as f32,
            cx: camera.cx() as f32,
            cy: camera.cy() as f32,
            width: camera.width(),
            height: camera.height(),
        }
    }

    /// The ray through the centre of pixel `(col, row)` (any integers: pixels outside the
    /// image extend the same grid) and the factor that turns its `t` into z-depth.
    #[inline]
    pub fn ray(&self, col: i32, row: i32) -> (Ray, f32) {
        let (dir, z_per_t) = self.direction(col, row);
        (Ray::new(self.origin, dir), z_per_t)
    }

    /// [`PixelRays::ray`] without the inverse direction (no BVH walk needed).
    #[inline]
    pub fn ray_unbinned(&self, col: i32, row: i32) -> (Ray, f32) {
        let (dir, z_per_t) = self.direction(col, row);
        (Ray::unbinned(self.origin, dir), z_per_t)
    }

    #[inline]
    fn direction(&self, col: i32, row: i32) -> (V3, f32) {
        let d = V3::new(
            (col as f32 - self.cx) * self.inv_fx,
            (row as f32 - self.cy) * self.inv_fy,
            1.0,
        );
        let inv_len = 1.0 / d.norm();
        (self.rot * (d * inv_len), inv_len)
    }

    pub fn origin(&self) -> V3 {
        self.origin
    }

    /// A world point in the camera frame.
    #[inline]
    pub fn to_camera(&self, p: &V3) -> V3 {
        self.rot.tr_mul(&(p - self.origin))
    }

    /// Continuous image coordinates of a camera-frame point with `z > 0`.
    #[inline]
    pub fn project(&self, q: &V3) -> (f32, f32) {
        (self.fx * q.x / q.z + self.cx, self.fy * q.y / q.z + self.cy)
    }
}

/// Largest image side the screen binning handles (its pixel boxes are `u16`); larger
/// images fall back to one BVH walk per ray.
pub const MAX_BINNED_SIDE: u32 = 65_535;

/// Primary visibility of one frame: screen bins, or the BVH for huge images.
enum Primary {
    Bins(ScreenBins),
    Bvh,
}

impl Primary {
    fn new(scene: &Scene, rays: &PixelRays) -> Self {
        if rays.width <= MAX_BINNED_SIDE && rays.height <= MAX_BINNED_SIDE {
            Primary::Bins(ScreenBins::new(scene, rays))
        } else {
            Primary::Bvh
        }
    }

    #[inline]
    fn ray(&self, rays: &PixelRays, col: usize, row: usize) -> (Ray, f32) {
        match self {
            Primary::Bins(_) => rays.ray_unbinned(col as i32, row as i32),
            Primary::Bvh => rays.ray(col as i32, row as i32),
        }
    }

    #[inline]
    fn trace(
        &self,
        stack: &mut TraversalStack,
        scene: &Scene,
        ray: &Ray,
        col: usize,
        row: usize,
        hint: Option<u32>,
    ) -> Option<TraceHit> {
        match self {
            Primary::Bins(b) => b.trace(scene, ray, col, row),
            Primary::Bvh => trace_with(stack, scene, ray, hint),
        }
    }
}

/// The first surface along a ray: a primitive, or the floor (`prim == None`).
#[derive(Debug, Clone, Copy)]
pub struct TraceHit {
    pub t: f32,
    pub prim: Option<u32>,
    pub b1: f32,
    pub b2: f32,
}

/// Closest hit in the scene (primitives and the analytic floor).
pub fn trace(scene: &Scene, ray: &Ray, hint: Option<u32>) -> Option<TraceHit> {
    trace_with(&mut TraversalStack::default(), scene, ray, hint)
}

/// [`trace`] with a reusable traversal stack.
#[inline]
pub fn trace_with(
    stack: &mut TraversalStack,
    scene: &Scene,
    ray: &Ray,
    hint: Option<u32>,
) -> Option<TraceHit> {
    let mut t_max = f32::INFINITY;
    let mut best = None;
    if scene.floor && ray.dir.z < 0.0 && ray.origin.z > FLOOR_Z {
        t_max = (FLOOR_Z - ray.origin.z) / ray.dir.z;
        best = Some(TraceHit {
            t: t_max,
            prim: None,
            b1: 0.0,
            b2: 0.0,
        });
    }
    if let Some(h) = scene.bvh.intersect_with(stack, ray, T_MIN, t_max, hint) {
        best = Some(TraceHit {
            t: h.hit.t,
            prim: Some(h.prim),
            b1: h.hit.b1,
            b2: h.hit.b2,
        });
    }
    best
}

/// Renders the scene from `pose` with intrinsics `camera`.
pub fn render(
    scene: &Scene,
    camera: &Intrinsics,
    pose: &CameraPose,
    light: &Lighting,
    opts: &RenderOptions,
) -> Frame {
    let rays = PixelRays::new(camera, pose);
    let (w, h) = (camera.width() as usize, camera.height() as usize);
    let mut rgb = vec![0u8; w * h * 3];
    let mut depth = vec![f32::NAN; w * h];
    let mut labels = vec![0u32; w * h];
    let table = SrgbTable::new();
    let primary = Primary::new(scene, &rays);
    rgb.par_chunks_mut(w * 3)
        .zip(depth.par_chunks_mut(w))
        .zip(labels.par_chunks_mut(w))
        .enumerate()
        .for_each(|(row, ((rgb_row, depth_row), label_row))| {
            let mut hint = None;
            let mut stack = TraversalStack::default();
            for col in 0..w {
                let (ray, z_per_t) = primary.ray(&rays, col, row);
                let hit = primary.trace(&mut stack, scene, &ray, col, row, hint);
                hint = hit.and_then(|h| h.prim);
                let pixel = (row * w + col) as u32;
                let (colour, d, label) = match hit {
                    None => (
                        environment(&ray.origin, &ray.dir, light),
                        f32::NAN,
                        Label::Nothing,
                    ),
                    Some(hit) => {
                        let z = hit.t * z_per_t;
                        let d = if z <= opts.max_depth { z } else { f32::NAN };
                        let (c, label) = shade_hit(&mut stack, scene, &ray, &hit, light, opts);
                        (c, d, label)
                    }
                };
                rgb_row[col * 3..col * 3 + 3]
                    .copy_from_slice(&to_srgb8(colour, light, &table, pixel));
                depth_row[col] = d;
                label_row[col] = label.to_u32();
            }
        });
    Frame {
        width: w as u32,
        height: h as u32,
        rgb,
        depth,
        labels,
    }
}

/// Colour and label of a hit.
fn shade_hit(
    stack: &mut TraversalStack,
    scene: &Scene,
    ray: &Ray,
    hit: &TraceHit,
    light: &Lighting,
    opts: &RenderOptions,
) -> (V3, Label) {
    let p = ray.at(hit.t);
    let to_eye = -ray.dir;
    let (material, seed, label, n, uv, two_sided) = match hit.prim {
        None => (Material::Floor, 0, Label::Scenery, V3::z(), [0.0; 2], false),
        Some(id) => {
            let shape = &scene.shapes[id as usize];
            let surf = &scene.surfaces[id as usize];
            let n = shape.normal_at(&p);
            let (uv, two) = match shape {
                Shape::Triangle { uv, .. } => {
                    let w0 = 1.0 - hit.b1 - hit.b2;
                    let u = uv[0][0] * w0 + uv[1][0] * hit.b1 + uv[2][0] * hit.b2;
                    let v = uv[0][1] * w0 + uv[1][1] * hit.b1 + uv[2][1] * hit.b2;
                    ([u, v], true)
                }
                _ => ([0.0; 2], false),
            };
            (surf.material, surf.seed, surf.label, n, uv, two)
        }
    };
    let mut sun_visible = 1.0;
    if opts.shadows {
        // Shoot towards the sun from the side of the surface the sun is on.
        let facing = if two_sided && n.dot(&to_eye) < 0.0 {
            -n
        } else {
            n
        };
        let ndl = facing.dot(&light.sun_dir);
        if ndl > 0.0 || two_sided {
            let side = if ndl >= 0.0 { facing } else { -facing };
            let shadow = Ray::new(p + side * 2e-4, light.sun_dir);
            if scene
                .bvh
                .occluded_with(stack, &shadow, T_MIN, f32::INFINITY)
            {
                sun_visible = 0.0;
            }
        }
    }
    let sp = ShadePoint {
        material,
        seed,
        p,
        n,
        to_eye,
        uv,
        two_sided,
        sun_visible,
    };
    (shade(&sp, light), label)
}

/// How depth maps of the same views from two ray casters agree, pixel by pixel, summed
/// over the views given to [`DepthAgreement::add`] (a pixel without a return is NaN or
/// infinite, as [`render_depth`] writes it).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DepthAgreement {
    /// Within this many metres a pixel counts as [`DepthAgreement::close`].
    pub tolerance: f32,
    pub pixels: usize,
    /// Both have a return.
    pub both: usize,
    /// Both have a return and they differ by at most the tolerance.
    pub close: usize,
    pub only_first: usize,
    pub only_second: usize,
    diffs: Vec<f64>,
}

impl DepthAgreement {
    pub fn new(tolerance: f32) -> Self {
        Self {
            tolerance,
            ..Self::default()
        }
    }

    /// Adds one view's two depth maps; maps of different sizes are refused (the message
    /// gives both sizes).
    pub fn add(&mut self, first: &[f32], second: &[f32]) -> Result<(), String> {
        if first.len() != second.len() {
            return Err(format!(
                "depth maps of {} and {} pixels",
                first.len(),
                second.len()
            ));
        }
        self.pixels += first.len();
        for (a, b) in first.iter().zip(second) {
            match (a.is_finite(), b.is_finite()) {
                (true, true) => {
                    self.both += 1;
                    let e = (a - b).abs();
                    if e <= self.tolerance {
                        self.close += 1;
                    }
                    self.diffs.push(e as f64);
                }
                (true, false) => self.only_first += 1,
                (false, true) => self.only_second += 1,
                _ => {}
            }
        }
        Ok(())
    }

    /// The median absolute difference (m) where both have a return; NaN where none has.
    pub fn median_diff(&self) -> f64 {
        let mut d = self.diffs.clone();
        d.sort_by(f64::total_cmp);
        d.get(d.len() / 2).copied().unwrap_or(f64::NAN)
    }
}

/// Depth only (no shading, no labels): the same primary rays as [`render`], for comparing
/// the ray-casting core with other ray casters (Open3D's `RaycastingScene.cast_rays`).
pub fn render_depth(
    scene: &Scene,
    camera: &Intrinsics,
    pose: &CameraPose,
    max_depth: f32,
) -> Vec<f32> {
    let rays = PixelRays::new(camera, pose);
    let (w, h) = (camera.width() as usize, camera.height() as usize);
    let mut depth = vec![f32::NAN; w * h];
    let primary = Primary::new(scene, &rays);
    depth
        .par_chunks_mut(w)
        .enumerate()
        .for_each(|(row, depth_row)| {
            let mut hint = None;
            let mut stack = TraversalStack::default();
            for (col, d) in depth_row.iter_mut().enumerate() {
                let (ray, z_per_t) = primary.ray(&rays, col, row);
                if let Some(hit) = primary.trace(&mut stack, scene, &ray, col, row, hint) {
                    hint = hit.prim;
                    let z = hit.t * z_per_t;
                    if z <= max_depth {
                        *d = z;
                    }
                }
            }
        });
    depth
}

#[cfg(test)]
mod tests {
    use super::DepthAgreement;

    #[test]
    fn depth_agreement_counts_returns_and_close_pixels() {
        let nan = f32::NAN;
        let mut a = DepthAgreement::new(0.002);
        a.add(
            &[1.0, 1.0, nan, 2.0, nan],
            &[1.001, 1.5, 1.0, nan, f32::INFINITY],
        )
        .unwrap();
        a.add(&[0.5], &[0.5]).unwrap();
        assert_eq!(
            (a.pixels, a.both, a.close, a.only_first, a.only_second),
            (6, 3, 2, 1, 1)
        );
        assert!(
            (a.median_diff() - 0.001).abs() < 1e-6,
            "{}",
            a.median_diff()
        );
        assert!(a.add(&[1.0], &[]).is_err());
        assert!(DepthAgreement::new(0.1).median_diff().is_nan());
    }
}
