//! A detection's box tightened to the fruit the depth shows inside it.
//!
//! A half-trained detector puts its box around the right tomato but a little off (on the
//! project's CPU recipe the median IoU with the true box is 0.70, docs/FINDINGS.md),
//! and HOTA's localisation thresholds reach 0.95. The depth camera sees where the fruit is:
//! the median point of the box's central half lies on its visible surface
//! ([`detection_position`]), one box-implied radius behind it is the centre
//! ([`towards_centre`]), and the pixels of a slightly grown window whose points lie within
//! `radius_factor` radii of that centre and that connect (4-neighbours) to such pixels of
//! the central half are the fruit's visible pixels. Their extent is the new box, kept only when it still overlaps the detector's by `min_iou`: where the central
//! half is on a leaf in front, the "fruit" found is the leaf and usually another shape.
//!
//! A sphere fit ([`crate::detection_sphere`]) would give a better centre when the box is
//! good, but with the detector's boxes it framed the wrong object for 10 % of them
//! (docs/FINDINGS.md, "Where the 3D positions come from"); the median is robust to that and
//! needs no random draws.

use crate::boxes::{BoxXywh, iou_xywh};
use crate::cloud::{OrganisedCloud, is_valid_point};
use crate::position::{
    PositionReducer, box_region, central_region, detection_position, towards_centre,
};
use nalgebra::Point3;
use serde::{Deserialize, Serialize};

/// Settings of [`depth_refined_box`]. The defaults were chosen on the project's tuning
/// plants (never its test plants) by the Hybrid tracker's HOTA over a grid (radius factor
/// 1.1-1.45, growth 1.0-1.5, min IoU 0.1-0.5; docs/FINDINGS.md, "Boxes from the depth"):
/// 44.61 / 52.62 / 52.63 on Synthetic-Random / Real-Sort / Real-Random against 38.72 /
/// 46.44 / 46.55 unrefined.
/// The factor matters most: at 1.0 the fruit's rim is lost, at 1.5 the leaf behind joins.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DepthBoxRefine {
    /// A pixel is the fruit's when its point lies within this many box-implied radii
    /// (`max(w, h) / 2` at the surface's distance) of the estimated centre. Above 1 because
    /// the box-implied radius is itself off by the box's error.
    pub radius_factor: f64,
    /// The search window: the box grown by this factor about its centre (a box that cuts
    /// the fruit short can grow up to this).
    pub window_growth: f64,
    /// The new box is kept only when its IoU with the detector's is at least this.
    pub min_iou: f64,
    /// Fewest fruit pixels for a new box.
    pub min_pixels: usize,
}

impl Default for DepthBoxRefine {
    fn default() -> Self {
        Self {
            radius_factor: 1.25,
            window_growth: 1.1,
            min_iou: 0.3,
            min_pixels: 4,
        }
    }
}

impl DepthBoxRefine {
    /// `Err(field, why)` for settings that cannot work: non-finite or non-positive factors,
    /// a window smaller than the box, `min_iou` outside `[0, 1]`, no pixels.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !positive(self.radius_factor) {
            return Err((
                "radius_factor",
                format!("{} is not > 0", self.radius_factor),
            ));
        }
        if !(self.window_growth.is_finite() && self.window_growth >= 1.0) {
            return Err((
                "window_growth",
                format!("{} is not >= 1", self.window_growth),
            ));
        }
        if !(0.0..=1.0).contains(&self.min_iou) {
            return Err(("min_iou", format!("{} is not in [0, 1]", self.min_iou)));
        }
        if self.min_pixels == 0 {
            return Err(("min_pixels", "must be at least 1".into()));
        }
        Ok(())
    }
}

/// The box of the fruit the depth shows in `bbox` (module docs), or `None` to keep `bbox`:
/// no valid point in its central half, fewer than `min_pixels` fruit pixels, or a new box
/// overlapping `bbox` by less than `min_iou`. `cloud` and `camera_centre` in one frame
/// (world or camera), `fx` in pixels; the box in pixel-edge coordinates (`position.rs`).
pub fn depth_refined_box(
    cloud: &OrganisedCloud,
    bbox: BoxXywh,
    camera_centre: Point3<f64>,
    fx: f64,
    settings: &DepthBoxRefine,
) -> Option<BoxXywh> {
    let surface = Point3::from(detection_position(cloud, bbox, PositionReducer::Median)?);
    let distance = (surface - camera_centre).norm();
    let radius = 0.5 * bbox.w.max(bbox.h) * distance / fx;
    let centre = towards_centre(surface, camera_centre, bbox, fx, 1.0);
    let reach = (settings.radius_factor * radius).powi(2);
    let (cx, cy) = bbox.centre();
    let (gw, gh) = (
        bbox.w * settings.window_growth,
        bbox.h * settings.window_growth,
    );
    let window = BoxXywh::new(cx - gw / 2.0, cy - gh / 2.0, gw, gh);
    let (width, height, points) = (cloud.width(), cloud.height(), cloud.points());
    // The window is a pixel rectangle [wc0, wc1] x [wr0, wr1]; `near` marks its pixels
    // whose point lies within reach of the centre.
    let pixels: Vec<(usize, usize)> = box_region(window, width, height).collect();
    let (&(wc0, wr0), &(wc1, wr1)) = (pixels.first()?, pixels.last()?);
    let ww = wc1 - wc0 + 1;
    let near: Vec<bool> = pixels
        .iter()
        .map(|&(c, r)| {
            let p = points[r * width + c];
            is_valid_point(&p)
                && (Point3::new(p[0] as f64, p[1] as f64, p[2] as f64) - centre).norm_squared()
                    <= reach
        })
        .collect();
    // The fruit: the near pixels 4-connected to those of the central half. A neighbour's
    // edge or a leaf that happens to lie within reach but does not touch the fruit in the
    // image stays out (on the tuning plants: mean IoU with the true box +0.01).
    let index = |c: usize, r: usize| (r - wr0) * ww + (c - wc0);
    let mut fruit = vec![false; near.len()];
    // (The central half lies inside the window for any growth >= 1; the bounds check keeps
    // a caller's unvalidated smaller growth from indexing outside it.)
    let inside = |c: usize, r: usize| (wc0..=wc1).contains(&c) && (wr0..=wr1).contains(&r);
    let mut stack: Vec<(usize, usize)> = central_region(bbox, width, height)
        .filter(|&(c, r)| inside(c, r) && near[index(c, r)])
        .collect();
    for &(c, r) in &stack {
        fruit[index(c, r)] = true;
    }
    let (mut c0, mut r0, mut c1, mut r1, mut n) = (usize::MAX, usize::MAX, 0, 0, 0usize);
    while let Some((c, r)) = stack.pop() {
        (c0, r0, c1, r1) = (c0.min(c), r0.min(r), c1.max(c), r1.max(r));
        n += 1;
        let neighbours = [
            (c > wc0).then(|| (c - 1, r)),
            (c < wc1).then(|| (c + 1, r)),
            (r > wr0).then(|| (c, r - 1)),
            (r < wr1).then(|| (c, r + 1)),
        ];
        for (nc, nr) in neighbours.into_iter().flatten() {
            let i = index(nc, nr);
            if near[i] && !fruit[i] {
                fruit[i] = true;
                stack.push((nc, nr));
            }
        }
    }
    if n < settings.min_pixels {
        return None;
    }
    let refined = BoxXywh::new(
        c0 as f64,
        r0 as f64,
        (c1 - c0 + 1) as f64,
        (r1 - r0 + 1) as f64,
    );
    (iou_xywh(refined, bbox) >= settings.min_iou).then_some(refined)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A camera at the origin looking down +z (fx = fy = 100, principal point at the image
    /// centre) sees a sphere of radius `r` at `centre` in front of a wall at `wall` m.
    fn scene(w: usize, h: usize, centre: [f64; 3], r: f64, wall: f64) -> OrganisedCloud {
        let (fx, cx, cy) = (100.0, w as f64 / 2.0, h as f64 / 2.0);
        let mut pts = Vec::with_capacity(w * h);
        for row in 0..h {
            for col in 0..w {
                let d = nalgebra::Vector3::new(
                    (col as f64 + 0.5 - cx) / fx,
                    (row as f64 + 0.5 - cy) / fx,
                    1.0,
                )
                .normalize();
                let c = nalgebra::Vector3::from(centre);
                // Ray-sphere: t^2 - 2 t (d.c) + |c|^2 - r^2 = 0, nearest root.
                let b = d.dot(&c);
                let disc = b * b - (c.norm_squared() - r * r);
                let t = if disc >= 0.0 {
                    b - disc.sqrt()
                } else {
                    wall / d.z
                };
                let p = d * t;
                pts.push([p.x as f32, p.y as f32, p.z as f32]);
            }
        }
        OrganisedCloud::new(w, h, pts).unwrap()
    }

    /// The sphere's silhouette box in pixels (its visible pixels' extent).
    fn silhouette(cloud: &OrganisedCloud, wall: f64) -> BoxXywh {
        let (mut c0, mut r0, mut c1, mut r1) = (usize::MAX, usize::MAX, 0, 0);
        for r in 0..cloud.height() {
            for c in 0..cloud.width() {
                if (cloud.get(c, r).unwrap()[2] as f64) < wall - 1e-3 {
                    (c0, r0, c1, r1) = (c0.min(c), r0.min(r), c1.max(c), r1.max(r));
                }
            }
        }
        BoxXywh::new(
            c0 as f64,
            r0 as f64,
            (c1 - c0 + 1) as f64,
            (r1 - r0 + 1) as f64,
        )
    }

    fn refine(cloud: &OrganisedCloud, b: BoxXywh) -> Option<BoxXywh> {
        depth_refined_box(
            cloud,
            b,
            Point3::origin(),
            100.0,
            &DepthBoxRefine::default(),
        )
    }

    #[test]
    fn a_box_too_large_snaps_to_the_fruit_in_front_of_a_wall() {
        let cloud = scene(120, 90, [0.0, 0.0, 0.5], 0.03, 0.8);
        let truth = silhouette(&cloud, 0.8);
        let (cx, cy) = truth.centre();
        let (w, h) = (truth.w * 1.3, truth.h * 1.3);
        let large = BoxXywh::new(cx - w / 2.0, cy - h / 2.0, w, h);
        assert!(iou_xywh(large, truth) < 0.65);
        assert_eq!(refine(&cloud, large), Some(truth));
    }

    #[test]
    fn an_offset_box_moves_towards_the_fruit() {
        // Shifted by a fifth of the fruit and 15 % too wide: the central half's median lies
        // off the centre, so the fruit found is cut on the far side, but closer than before.
        let cloud = scene(120, 90, [0.0, 0.0, 0.5], 0.03, 0.8);
        let truth = silhouette(&cloud, 0.8);
        let off = BoxXywh::new(
            truth.x + 0.2 * truth.w,
            truth.y - 0.1 * truth.h,
            truth.w * 1.15,
            truth.h,
        );
        let before = iou_xywh(off, truth);
        let after = iou_xywh(refine(&cloud, off).expect("the fruit is in the box"), truth);
        assert!(after > before + 0.05, "refined IoU {after}, was {before}");
    }

    #[test]
    fn a_box_on_a_flat_wall_shrinks_to_a_disc_or_is_kept() {
        // The central half sees only the wall, about 0.9 m from the camera there: radius
        // 6 px x 0.9 / 100 = 5.4 cm, centre that far behind the wall, and the wall within
        // 1.25 radii of it a disc of about 4 cm, 5 px: a box of about 10 x 11 (the disc
        // is cut by the window), IoU about 0.55 with the 12 x 12 box, so it is taken with
        // the default min IoU 0.3 and refused with 0.9.
        let cloud = scene(120, 90, [0.0, 0.0, 0.5], 0.03, 0.8);
        let on_wall = BoxXywh::new(2.0, 2.0, 12.0, 12.0);
        let shrunk = refine(&cloud, on_wall).expect("a disc of the wall");
        assert!((8.0..12.0).contains(&shrunk.w) && (8.0..12.0).contains(&shrunk.h));
        let strict = DepthBoxRefine {
            min_iou: 0.9,
            ..DepthBoxRefine::default()
        };
        assert_eq!(
            depth_refined_box(&cloud, on_wall, Point3::origin(), 100.0, &strict),
            None
        );
    }

    #[test]
    fn no_depth_or_too_few_pixels_keeps_the_box() {
        let empty = OrganisedCloud::empty(64, 48);
        let b = BoxXywh::new(10.0, 10.0, 12.0, 12.0);
        let s = DepthBoxRefine::default();
        assert_eq!(
            depth_refined_box(&empty, b, Point3::origin(), 100.0, &s),
            None
        );
        let cloud = scene(64, 48, [0.0, 0.0, 0.5], 0.03, 0.8);
        let many = DepthBoxRefine {
            min_pixels: 64 * 48 + 1,
            ..s
        };
        let on_fruit = silhouette(&cloud, 0.8);
        assert_eq!(
            depth_refined_box(&cloud, on_fruit, Point3::origin(), 100.0, &many),
            None
        );
    }

    #[test]
    fn a_near_object_apart_in_the_image_stays_out_of_the_box() {
        // Fruit A (r 3 cm at 0.5 m) and a small ball B (r 1 cm) 4.5 cm to its right: B's
        // near side is within reach of A's centre, but in the image a strip of wall lies
        // between them. fx = 200 so that the strip is a few pixels wide.
        let (w, h, fx) = (200usize, 120usize, 200.0);
        let spheres = [([0.0, 0.0, 0.5], 0.03), ([0.045, 0.0, 0.5], 0.01)];
        let mut pts = Vec::with_capacity(w * h);
        let mut label = Vec::with_capacity(w * h);
        for row in 0..h {
            for col in 0..w {
                let d = nalgebra::Vector3::new(
                    (col as f64 + 0.5 - w as f64 / 2.0) / fx,
                    (row as f64 + 0.5 - h as f64 / 2.0) / fx,
                    1.0,
                )
                .normalize();
                let mut hit = (0.8 / d.z, 2usize);
                for (k, (c, r)) in spheres.iter().enumerate() {
                    let c = nalgebra::Vector3::from(*c);
                    let b = d.dot(&c);
                    let disc = b * b - (c.norm_squared() - r * r);
                    if disc >= 0.0 && b - disc.sqrt() < hit.0 {
                        hit = (b - disc.sqrt(), k);
                    }
                }
                let p = d * hit.0;
                pts.push([p.x as f32, p.y as f32, p.z as f32]);
                label.push(hit.1);
            }
        }
        let cloud = OrganisedCloud::new(w, h, pts).unwrap();
        let of = |k: usize| {
            let cells: Vec<(usize, usize)> = (0..w * h)
                .filter(|&i| label[i] == k)
                .map(|i| (i % w, i / w))
                .collect();
            let (c0, c1) = (
                cells.iter().map(|p| p.0).min().unwrap(),
                cells.iter().map(|p| p.0).max().unwrap(),
            );
            let (r0, r1) = (
                cells.iter().map(|p| p.1).min().unwrap(),
                cells.iter().map(|p| p.1).max().unwrap(),
            );
            BoxXywh::new(
                c0 as f64,
                r0 as f64,
                (c1 - c0 + 1) as f64,
                (r1 - r0 + 1) as f64,
            )
        };
        let (a, b) = (of(0), of(1));
        assert!(
            b.x > a.x + a.w + 1.0,
            "B must lie apart from A in the image: {a:?} {b:?}"
        );
        // The detector's box: A's grown by 30 %, so that the window reaches into B.
        let (cx, cy) = a.centre();
        let large = BoxXywh::new(cx - 0.65 * a.w, cy - 0.65 * a.h, 1.3 * a.w, 1.3 * a.h);
        let refined = depth_refined_box(
            &cloud,
            large,
            Point3::origin(),
            fx,
            &DepthBoxRefine::default(),
        );
        assert_eq!(refined, Some(a));
    }

    #[test]
    fn invalid_settings_name_their_field() {
        let bad = |f: fn(&mut DepthBoxRefine)| {
            let mut s = DepthBoxRefine::default();
            f(&mut s);
            s.validate().unwrap_err().0
        };
        assert_eq!(bad(|s| s.radius_factor = f64::NAN), "radius_factor");
        assert_eq!(bad(|s| s.radius_factor = 0.0), "radius_factor");
        assert_eq!(bad(|s| s.window_growth = 0.9), "window_growth");
        assert_eq!(bad(|s| s.min_iou = 1.5), "min_iou");
        assert_eq!(bad(|s| s.min_pixels = 0), "min_pixels");
        assert!(DepthBoxRefine::default().validate().is_ok());
        // Unvalidated settings give an answer, never a panic.
        let cloud = scene(64, 48, [0.0, 0.0, 0.5], 0.03, 0.8);
        let b = silhouette(&cloud, 0.8);
        for s in [
            DepthBoxRefine {
                window_growth: 0.3,
                ..DepthBoxRefine::default()
            },
            DepthBoxRefine {
                radius_factor: f64::NAN,
                ..DepthBoxRefine::default()
            },
        ] {
            let _ = depth_refined_box(&cloud, b, Point3::origin(), 100.0, &s);
        }
    }
}
