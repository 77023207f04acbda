//! Per-view tomato ground truth from the rendered label image.
//!
//! For every main-plant tomato with at least one visible pixel:
//! * **box**: the tight box of its visible pixels, pixel-edge convention (COCO):
//!   `x = min col, y = min row, w = max col - min col + 1, h = max row - min row + 1`;
//! * **visible pixels**: pixels whose first surface is this tomato;
//! * **unoccluded pixels**: pixels whose ray hits this tomato when it is alone in the
//!   scene, counted on the same pixel grid extended beyond the image borders (the same ray
//!   arithmetic as the renderer, [`PixelRays`]), inside the projection of its bounding box;
//! * **visible fraction** = visible / unoccluded: occlusion *and* truncation by the image
//!   border both lower it. Exact on the pixel grid, and exactly 1 for a tomato that is
//!   unoccluded and inside the image;
//! * track id, world centre and radius from the plant.
//!
//! [`DropRule`]: a tomato is annotated when it has at least `min_pixels` visible pixels
//! **and** a visible fraction of at least `min_visible_fraction` (defaults 50 px at
//! 960 x 540, scaled with the image area, at least 4; and 0.10).

use motdetr_geometry::{BoxXywh, CameraPose, Intrinsics};
use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use crate::label::Label;
use crate::primitive::{Shape, intersect_spheroid};
use crate::render::{Frame, PixelRays};
use crate::scene::Scene;

/// Which barely visible tomatoes are left out of the annotations.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DropRule {
    pub min_pixels: u32,
    pub min_visible_fraction: f64,
}

impl DropRule {
    /// 50 pixels at 960 x 540 scaled by the image area (at least 4), visible fraction 0.1.
    pub fn for_image(width: u32, height: u32) -> Self {
        let scale = (width as f64 * height as f64) / (960.0 * 540.0);
        Self {
            min_pixels: ((50.0 * scale).round() as u32).max(4),
            min_visible_fraction: 0.10,
        }
    }
    pub fn keeps(&self, t: &TomatoTruth) -> bool {
        t.visible_pixels >= self.min_pixels && t.visible_fraction >= self.min_visible_fraction
    }
}

/// Ground truth of one tomato in one view.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TomatoTruth {
    pub track_id: u32,
    /// Tight box of the visible pixels (pixel-edge convention).
    pub bbox: BoxXywh,
    pub visible_pixels: u32,
    pub unoccluded_pixels: u32,
    pub visible_fraction: f64,
    /// World (plant) frame, metres.
    pub centre: [f64; 3],
    pub radius: f64,
    /// Depth of the centre in the camera frame (m).
    pub centre_depth: f64,
}

/// Every main-plant tomato with at least one visible pixel, by track id (apply a
/// [`DropRule`] to choose the annotated ones).
pub fn tomato_truths(
    frame: &Frame,
    scene: &Scene,
    camera: &Intrinsics,
    pose: &CameraPose,
) -> Vec<TomatoTruth> {
    // Per tomato: pixel count and box of the visible mask.
    let n = scene.tomatoes.len();
    let max_id = scene.tomatoes.iter().map(|t| t.track_id).max().unwrap_or(0) as usize;
    let mut index_of = vec![usize::MAX; max_id + 1];
    for (i, t) in scene.tomatoes.iter().enumerate() {
        index_of[t.track_id as usize] = i;
    }
    let mut count = vec![0u32; n];
    let mut bounds = vec![[u32::MAX, u32::MAX, 0u32, 0u32]; n];
    let w = frame.width as usize;
    for (k, &code) in frame.labels.iter().enumerate() {
        let Some(Label::Tomato(id)) = Label::from_u32(code) else {
            continue;
        };
        let Some(&i) = index_of.get(id as usize) else {
            continue;
        };
        if i == usize::MAX {
            continue;
        }
        let (col, row) = ((k % w) as u32, (k / w) as u32);
        count[i] += 1;
        let b = &mut bounds[i];
        b[0] = b[0].min(col);
        b[1] = b[1].min(row);
        b[2] = b[2].max(col);
        b[3] = b[3].max(row);
    }
    let rays = PixelRays::new(camera, pose);
    let mut out = Vec::new();
    for (i, t) in scene.tomatoes.iter().enumerate() {
        if count[i] == 0 {
            continue;
        }
        let shape = scene.shapes[scene.tomato_shape[i] as usize];
        let unoccluded = unoccluded_pixels(&shape, &rays, camera, pose).max(count[i]);
        let b = bounds[i];
        let centre_cam = pose.world_to_camera_point(&t.centre);
        out.push(TomatoTruth {
            track_id: t.track_id,
            bbox: BoxXywh::new(
                b[0] as f64,
                b[1] as f64,
                (b[2] - b[0] + 1) as f64,
                (b[3] - b[1] + 1) as f64,
            ),
            visible_pixels: count[i],
            unoccluded_pixels: unoccluded,
            visible_fraction: count[i] as f64 / unoccluded as f64,
            centre: [t.centre.x, t.centre.y, t.centre.z],
            radius: t.radius,
            centre_depth: centre_cam.z,
        });
    }
    out.sort_by_key(|t| t.track_id);
    out
}

/// Pixels (on the unbounded pixel grid) whose ray hits `shape` alone. Only spheroids are
/// counted (tomatoes); others give 0.
pub fn unoccluded_pixels(
    shape: &Shape,
    rays: &PixelRays,
    camera: &Intrinsics,
    pose: &CameraPose,
) -> u32 {
    let Shape::Spheroid {
        centre,
        radius,
        flatten,
    } = *shape
    else {
        return 0;
    };
    // Projected bounding box of the spheroid's bounding box corners.
    let e = [radius as f64, radius as f64, (radius * flatten) as f64];
    let c = [centre.x as f64, centre.y as f64, centre.z as f64];
    let (mut u0, mut v0, mut u1, mut v1) = (
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    );
    let limit = 4.0 * (camera.width() + camera.height()) as f64;
    let mut clipped = false;
    for k in 0..8 {
        let p = Point3::new(
            c[0] + if k & 1 == 0 { -e[0] } else { e[0] },
            c[1] + if k & 2 == 0 { -e[1] } else { e[1] },
            c[2] + if k & 4 == 0 { -e[2] } else { e[2] },
        );
        let pc = pose.world_to_camera_point(&p);
        match camera.project(&pc) {
            Some((u, v)) if pc.z > 1e-3 => {
                u0 = u0.min(u);
                v0 = v0.min(v);
                u1 = u1.max(u);
                v1 = v1.max(v);
            }
            _ => clipped = true,
        }
    }
    if clipped {
        // Straddles the camera plane: count within a generous window around the image.
        u0 = -limit;
        v0 = -limit;
        u1 = camera.width() as f64 + limit;
        v1 = camera.height() as f64 + limit;
    }
    let (c0, c1) = (
        (u0.max(-limit).floor() as i32) - 1,
        (u1.min(camera.width() as f64 + limit).ceil() as i32) + 1,
    );
    let (r0, r1) = (
        (v0.max(-limit).floor() as i32) - 1,
        (v1.min(camera.height() as f64 + limit).ceil() as i32) + 1,
    );
    let mut n = 0;
    for row in r0..=r1 {
        for col in c0..=c1 {
            let (ray, _) = rays.ray(col, row);
            if intersect_spheroid(&ray, centre, radius, flatten, 1e-5, f32::INFINITY).is_some() {
                n += 1;
            }
        }
    }
    n
}
