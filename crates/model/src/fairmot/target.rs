//! Training targets at stride 4 from boxes in input pixels, as FairMOT's `JointDataset`
//! builds them (CenterNet's heatmap).
//!
//! For each of the first `max_objects` boxes of an image (FairMOT: 500), in output cells
//! (pixels / 4):
//!
//! ```text
//! ct      = box centre, clipped to [0, w_out - 1] x [0, h_out - 1];   ct_int = floor(ct)
//! radius  = max(0, floor(gaussian_radius(ceil(h), ceil(w), 0.7)))
//! heatmap = max(heatmap, exp(-(dx^2 + dy^2) / (2 sigma^2))) around ct_int, sigma = (2 radius + 1) / 6
//! size    = (ct.x - x0, ct.y - y0, x1 - ct.x, y1 - ct.y)     (ltrb from the unclipped box)
//! offset  = ct - ct_int;   index = ct_int.y * w_out + ct_int.x;   mask = 1;   id (or -1)
//! ```
//!
//! A box without area gets nothing (mask 0), as in FairMOT; boxes past `max_objects` are
//! dropped, heatmap included.

use motdetr_geometry::BoxXywh;

use super::STRIDE;
use crate::error::ModelError;

/// FairMOT's `max_objs`.
pub const MAX_OBJECTS: usize = 500;

/// CenterNet's `min_overlap`: the radius keeps a box moved by it at IoU >= 0.7.
pub const MIN_OVERLAP: f64 = 0.7;

/// One image's ground truth: boxes in input pixels and their identities (`None`: a box
/// without a known identity, which trains detection but not re-ID).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FairMotImage {
    pub boxes: Vec<BoxXywh>,
    pub ids: Vec<Option<usize>>,
}

/// A batch's targets, in FairMOT's layout (padded to `max_objects` per image).
#[derive(Debug, Clone, PartialEq)]
pub struct FairMotTargets {
    pub batch: usize,
    /// `[h, w]` of the output maps.
    pub grid: [usize; 2],
    pub max_objects: usize,
    /// `[B, 1, h, w]` Gaussian heatmap, 1.0 exactly at each object's centre cell.
    pub heatmap: Vec<f32>,
    /// `[B, max_objects]` flat centre cell `y * w + x`.
    pub index: Vec<i64>,
    /// `[B, max_objects, 4]` left, top, right, bottom distances from the centre, in cells.
    pub size: Vec<f32>,
    /// `[B, max_objects, 2]` centre minus its integer cell.
    pub offset: Vec<f32>,
    /// `[B, max_objects]` 1 for an object slot in use, else 0 (FairMOT's `reg_mask`).
    pub mask: Vec<f32>,
    /// `[B, max_objects]` identity, -1 for none (the ID loss ignores it).
    pub ids: Vec<i64>,
}

/// CenterNet's `gaussian_radius` for a box of `height` x `width` cells: the smallest of the
/// three radii at which a corner-shifted box keeps IoU `min_overlap` (both corners moved
/// out, both in, one each). The code's form, with `(b + sqrt(b^2 - 4ac)) / 2` for every
/// case, not the quadratic formula's `/ 2a`: the radius every CenterNet-family model is
/// trained with.
pub fn gaussian_radius(height: f64, width: f64, min_overlap: f64) -> f64 {
    let (a1, b1) = (1.0, height + width);
    let c1 = width * height * (1.0 - min_overlap) / (1.0 + min_overlap);
    let r1 = (b1 + (b1 * b1 - 4.0 * a1 * c1).sqrt()) / 2.0;
    let (a2, b2) = (4.0, 2.0 * (height + width));
    let c2 = (1.0 - min_overlap) * width * height;
    let r2 = (b2 + (b2 * b2 - 4.0 * a2 * c2).sqrt()) / 2.0;
    let (a3, b3) = (4.0 * min_overlap, -2.0 * min_overlap * (height + width));
    let c3 = (min_overlap - 1.0) * width * height;
    let r3 = (b3 + (b3 * b3 - 4.0 * a3 * c3).sqrt()) / 2.0;
    r1.min(r2).min(r3)
}

/// CenterNet's `gaussian2D` for a `(2r + 1)` square with `sigma = (2r + 1) / 6`, row-major;
/// values below `f64::EPSILON` times the peak are 0.
pub fn gaussian_2d(radius: usize) -> Vec<f64> {
    let d = 2 * radius + 1;
    let sigma = d as f64 / 6.0;
    let r = radius as f64;
    let mut g = Vec::with_capacity(d * d);
    for y in 0..d {
        for x in 0..d {
            let (dx, dy) = (x as f64 - r, y as f64 - r);
            let v = (-(dx * dx + dy * dy) / (2.0 * sigma * sigma)).exp();
            g.push(if v < f64::EPSILON { 0.0 } else { v });
        }
    }
    g
}

/// CenterNet's `draw_umich_gaussian`: the element-wise maximum of `heatmap` (`[h, w]`
/// row-major) and the Gaussian of `radius` centred at cell `(x, y)`, clipped at the map's
/// edges.
pub fn draw_umich_gaussian(
    heatmap: &mut [f32],
    [h, w]: [usize; 2],
    (x, y): (usize, usize),
    radius: usize,
) {
    if x >= w || y >= h {
        return;
    }
    let g = gaussian_2d(radius);
    let d = 2 * radius + 1;
    let (left, right) = (x.min(radius), (w - x).min(radius + 1));
    let (top, bottom) = (y.min(radius), (h - y).min(radius + 1));
    for row in (y - top)..(y + bottom) {
        for col in (x - left)..(x + right) {
            let gy = row + radius - y;
            let gx = col + radius - x;
            let v = g[gy * d + gx] as f32;
            let cell = &mut heatmap[row * w + col];
            *cell = cell.max(v);
        }
    }
}

impl FairMotTargets {
    /// The targets of a batch whose input images are `input` = `[H, W]` pixels.
    pub fn new(
        images: &[FairMotImage],
        input: [usize; 2],
        max_objects: usize,
    ) -> Result<Self, ModelError> {
        let grid = [super::output_side(input[0]), super::output_side(input[1])];
        let [gh, gw] = grid;
        let b = images.len();
        let mut t = Self {
            batch: b,
            grid,
            max_objects,
            heatmap: vec![0.0; b * gh * gw],
            index: vec![0; b * max_objects],
            size: vec![0.0; b * max_objects * 4],
            offset: vec![0.0; b * max_objects * 2],
            mask: vec![0.0; b * max_objects],
            ids: vec![-1; b * max_objects],
        };
        let s = STRIDE as f64;
        for (i, image) in images.iter().enumerate() {
            if image.ids.len() != image.boxes.len() {
                return Err(ModelError::Target {
                    image: i,
                    index: 0,
                    message: format!(
                        "{} boxes but {} identities",
                        image.boxes.len(),
                        image.ids.len()
                    ),
                });
            }
            let heatmap = &mut t.heatmap[i * gh * gw..(i + 1) * gh * gw];
            for (k, (bx, id)) in image.boxes.iter().zip(&image.ids).enumerate() {
                if ![bx.x, bx.y, bx.w, bx.h].iter().all(|v| v.is_finite()) {
                    return Err(ModelError::Target {
                        image: i,
                        index: k,
                        message: format!("box {bx:?} is not finite"),
                    });
                }
                if k >= max_objects {
                    // FairMOT's `num_objs = min(len(labels), max_objs)`.
                    break;
                }
                let (w, h) = (bx.w / s, bx.h / s);
                let (x0, y0) = (bx.x / s, bx.y / s);
                let (x1, y1) = (x0 + w, y0 + h);
                if !(w > 0.0 && h > 0.0) {
                    continue;
                }
                let cx = (x0 + 0.5 * w).clamp(0.0, (gw - 1) as f64);
                let cy = (y0 + 0.5 * h).clamp(0.0, (gh - 1) as f64);
                let radius = gaussian_radius(h.ceil(), w.ceil(), MIN_OVERLAP).max(0.0) as usize;
                let (ix, iy) = (cx as usize, cy as usize);
                draw_umich_gaussian(heatmap, grid, (ix, iy), radius);
                let slot = i * max_objects + k;
                t.size[slot * 4..slot * 4 + 4].copy_from_slice(&[
                    (cx - x0) as f32,
                    (cy - y0) as f32,
                    (x1 - cx) as f32,
                    (y1 - cy) as f32,
                ]);
                t.offset[slot * 2..slot * 2 + 2]
                    .copy_from_slice(&[(cx - ix as f64) as f32, (cy - iy as f64) as f32]);
                t.index[slot] = (iy * gw + ix) as i64;
                t.mask[slot] = 1.0;
                t.ids[slot] = id.map_or(-1, |v| v as i64);
            }
        }
        Ok(t)
    }

    /// `(image, slot)` of every object slot in use, image by image.
    pub fn objects(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        (0..self.batch * self.max_objects)
            .filter(|&s| self.mask[s] > 0.0)
            .map(|s| (s / self.max_objects, s % self.max_objects))
    }

    /// Number of object slots in use.
    pub fn num_objects(&self) -> usize {
        self.mask.iter().filter(|m| **m > 0.0).count()
    }
}

impl FairMotTargets {
    /// The targets of a training batch of the MOT-DETR input pipeline (the same views,
    /// augmentation and multi-scale sizes): its boxes, normalised `(cx, cy, w, h)`, back in
    /// the batch's input pixels, its identities as they are, at most [`MAX_OBJECTS`] per
    /// image.
    pub fn of_batch(batch: &crate::train::Batch) -> Result<Self, ModelError> {
        let [_, _, h, w] = batch.rgb.dims();
        let (fw, fh) = (w as f64, h as f64);
        let images: Vec<FairMotImage> = batch
            .targets
            .iter()
            .map(|t| FairMotImage {
                boxes: t
                    .boxes
                    .iter()
                    .map(|b| {
                        motdetr_geometry::BoxCxcywh::new(b.cx * fw, b.cy * fh, b.w * fw, b.h * fh)
                            .to_xywh()
                    })
                    .collect(),
                ids: t.ids.clone(),
            })
            .collect();
        Self::new(&images, [h, w], MAX_OBJECTS)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one(boxes: Vec<BoxXywh>) -> FairMotImage {
        let ids = (0..boxes.len()).map(Some).collect();
        FairMotImage { boxes, ids }
    }

    /// The three radii by hand for a 6 x 10 box (rows, columns).
    #[test]
    fn radius_by_hand() {
        let (h, w, o) = (6.0f64, 10.0f64, 0.7f64);
        let r1 = (16.0 + (256.0 - 4.0 * 60.0 * 0.3 / 1.7f64).sqrt()) / 2.0;
        let r2 = (32.0 + (1024.0 - 16.0 * 18.0f64).sqrt()) / 2.0;
        let r3 = (-22.4 + (22.4f64 * 22.4 + 4.0 * 2.8 * 18.0).sqrt()) / 2.0;
        let want = r1.min(r2).min(r3);
        assert!(
            (want - r3).abs() < 1e-12 && (2.0..2.1).contains(&want),
            "{want}"
        );
        assert!((gaussian_radius(h, w, o) - want).abs() < 1e-9);
    }

    /// A 40 x 24 px box centred at pixel (50, 30) on a 128 x 96 image: output cell
    /// (12, 7), radius 2 (6 x 10 cells, [`radius_by_hand`]); the peak is 1.0 there, the
    /// support ends exactly `radius` cells out, and the values are the Gaussian of
    /// sigma = 5 / 6.
    #[test]
    fn heatmap_peak_radius_and_values() {
        let img = one(vec![BoxXywh::new(30.0, 18.0, 40.0, 24.0)]);
        let t = FairMotTargets::new(&[img], [96, 128], MAX_OBJECTS).unwrap();
        assert_eq!(t.grid, [24, 32]);
        let at = |x: usize, y: usize| t.heatmap[y * 32 + x];
        let (cx, cy) = (12usize, 7usize);
        assert_eq!(at(cx, cy), 1.0);
        let sigma = 5.0f64 / 6.0;
        for y in 0..24 {
            for x in 0..32 {
                let (dx, dy) = (x as f64 - cx as f64, y as f64 - cy as f64);
                let inside = dx.abs() <= 2.0 && dy.abs() <= 2.0;
                let want = if inside {
                    (-(dx * dx + dy * dy) / (2.0 * sigma * sigma)).exp() as f32
                } else {
                    0.0
                };
                assert_eq!(at(x, y), want, "({x}, {y})");
            }
        }
        assert_eq!(t.heatmap.iter().filter(|v| **v == 1.0).count(), 1);
        // ltrb from the float centre (12.5, 7.5): 5, 3, 5, 3 cells; offset 0.5, 0.5.
        assert_eq!(t.index[0], 7 * 32 + 12);
        assert_eq!(&t.size[..4], &[5.0, 3.0, 5.0, 3.0]);
        assert_eq!(&t.offset[..2], &[0.5, 0.5]);
        assert_eq!(
            (t.mask[0], t.ids[0], t.mask[1], t.ids[1]),
            (1.0, 0, 0.0, -1)
        );
        assert_eq!(t.objects().collect::<Vec<_>>(), [(0, 0)]);
    }

    /// Two overlapping objects: every cell holds the larger of the two Gaussians, both
    /// peaks stay 1.0.
    #[test]
    fn overlapping_objects_keep_the_maximum() {
        let a = BoxXywh::new(30.0, 18.0, 40.0, 24.0);
        let b = BoxXywh::new(38.0, 22.0, 40.0, 24.0);
        let both = FairMotTargets::new(&[one(vec![a, b])], [96, 128], 10).unwrap();
        let ta = FairMotTargets::new(&[one(vec![a])], [96, 128], 10).unwrap();
        let tb = FairMotTargets::new(&[one(vec![b])], [96, 128], 10).unwrap();
        let mut overlap = 0;
        for i in 0..both.heatmap.len() {
            assert_eq!(both.heatmap[i], ta.heatmap[i].max(tb.heatmap[i]));
            overlap += usize::from(ta.heatmap[i] > 0.0 && tb.heatmap[i] > 0.0);
        }
        assert!(overlap > 0);
        assert_eq!(both.heatmap[7 * 32 + 12], 1.0);
        assert_eq!(both.heatmap[8 * 32 + 14], 1.0);
        assert_eq!(both.num_objects(), 2);
    }

    /// Near the border the Gaussian is clipped and the centre is clipped into the map;
    /// ltrb still measures the whole box. No-area boxes get nothing, boxes past
    /// `max_objects` are dropped, a missing identity is -1, bad input is an error.
    #[test]
    fn edges_caps_and_errors() {
        // Centre at pixel (-2, 10) -> cell x clipped to 0.
        let edge = BoxXywh::new(-12.0, 0.0, 20.0, 20.0);
        let t = FairMotTargets::new(&[one(vec![edge])], [64, 64], 4).unwrap();
        assert_eq!(t.heatmap[2 * 16], 1.0);
        // Box x in [-3, 2] cells, y in [0, 5]; centre (0, 2.5) after the clip.
        assert_eq!(&t.size[..4], &[3.0, 2.5, 2.0, 2.5]);
        assert_eq!(t.offset[0], 0.0);
        assert_eq!(t.offset[1], 0.5);
        let boxes: Vec<BoxXywh> = (0..6)
            .map(|i| BoxXywh::new(8.0 * i as f64, 8.0, if i == 1 { 0.0 } else { 8.0 }, 8.0))
            .collect();
        let mut img = one(boxes);
        img.ids[2] = None;
        let t = FairMotTargets::new(&[FairMotImage::default(), img.clone()], [64, 64], 4).unwrap();
        assert_eq!(t.mask, [0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 1.0]);
        assert_eq!(t.ids[4..], [0, -1, -1, 3]);
        // The fifth box (past the cap) left no peak: three peaks only.
        assert_eq!(t.heatmap.iter().filter(|v| **v == 1.0).count(), 3);
        img.boxes[0].w = f64::NAN;
        assert!(matches!(
            FairMotTargets::new(&[img.clone()], [64, 64], 4),
            Err(ModelError::Target {
                image: 0,
                index: 0,
                ..
            })
        ));
        img.ids.pop();
        assert!(FairMotTargets::new(&[img], [64, 64], 4).is_err());
    }
}
