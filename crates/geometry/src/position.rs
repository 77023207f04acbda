//! The 3D position of a detection: a robust average of the cloud's points inside the box.
//!
//! The authors' rule (reference notes, "Inference and tracking"): the mean of the valid
//! (finite) points in the central half of the box, `cx ± w/4` by `cy ± h/4`; a detection
//! without any valid point there gets no position (the tracker drops it).
//!
//! # Pixel-inclusion rule
//! The box is in COCO/MOTChallenge pixel-edge coordinates (pixel `col` covers
//! `[col, col + 1)`, see `camera.rs`). The central region is the half-open rectangle
//! `[cx - w/4, cx + w/4) x [cy - h/4, cy + h/4)`, and pixel `(col, row)` belongs to it when
//! its centre `(col + 0.5, row + 0.5)` does. Pixels off the image are ignored. So a box
//! `[x, y, w, h] = [10, 20, 8, 4]` (centre (14, 22)) uses columns 12..=15 and rows 21..=22.
//! A region too small to hold any pixel centre gives `None`.
//!
//! # From the surface to the fruit's centre
//! That mean lies on the side of the fruit facing the camera: for a sphere of radius `r`
//! the visible points of the central half sit 0.87 r to r in front of the centre. Two views
//! from opposite sides then put one tomato about two radii (5-6 cm) apart, the spacing of
//! tomatoes in a truss, and a tracker on 3D positions reads it as two. [`towards_centre`]
//! moves the point back along the viewing ray by the radius the box implies.

use crate::boxes::BoxXywh;
use crate::cloud::{OrganisedCloud, is_valid_point};
use nalgebra::Point3;
use serde::{Deserialize, Serialize};

/// How the points of the region are reduced to one position.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PositionReducer {
    /// Arithmetic mean per axis (the authors' choice).
    #[default]
    Mean,
    /// Median per axis (component-wise; the middle two averaged for an even count): less
    /// pulled by background points that leak into the region at the fruit's edge.
    Median,
}

/// Column (or row) index range `[first, end)` whose pixel centres lie in `[lo, hi)`,
/// clipped to `[0, size)`.
fn centre_range(lo: f64, hi: f64, size: usize) -> (usize, usize) {
    // centre = i + 0.5 in [lo, hi)  <=>  i in [lo - 0.5, hi - 0.5)
    let first = (lo - 0.5).ceil().max(0.0);
    let end = (hi - 0.5).ceil().clamp(0.0, size as f64);
    (first as usize, (end as usize).max(first as usize))
}

/// The pixels `(col, row)` whose centres lie in `[x0, x1) x [y0, y1)`, clipped to a
/// `width x height` image; empty unless `valid`.
fn pixels_in(
    valid: bool,
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
    width: usize,
    height: usize,
) -> impl Iterator<Item = (usize, usize)> {
    let (cols, rows) = if valid {
        (centre_range(x0, x1, width), centre_range(y0, y1, height))
    } else {
        ((0, 0), (0, 0))
    };
    (rows.0..rows.1).flat_map(move |r| (cols.0..cols.1).map(move |c| (c, r)))
}

/// The pixels `(col, row)` of the central half of `bbox` (see the module docs), clipped to
/// a `width x height` image; empty for an invalid box.
pub fn central_region(
    bbox: BoxXywh,
    width: usize,
    height: usize,
) -> impl Iterator<Item = (usize, usize)> {
    let (cx, cy) = bbox.centre();
    let (qw, qh) = (bbox.w / 4.0, bbox.h / 4.0);
    pixels_in(
        bbox.is_valid(),
        (cx - qw, cx + qw),
        (cy - qh, cy + qh),
        width,
        height,
    )
}

/// The pixels `(col, row)` whose centres lie in the whole of `bbox` (the same rule as
/// [`central_region`] over `[x, x + w) x [y, y + h)`), clipped to a `width x height` image;
/// empty for an invalid box.
pub fn box_region(
    bbox: BoxXywh,
    width: usize,
    height: usize,
) -> impl Iterator<Item = (usize, usize)> {
    let (x, y) = (bbox.x, bbox.y);
    pixels_in(
        bbox.is_valid(),
        (x, x + bbox.w),
        (y, y + bbox.h),
        width,
        height,
    )
}

/// The 3D position of the detection `bbox` (pixels) in the frame of `cloud`, or `None` when
/// the central half of the box holds no valid point (or the box is invalid).
pub fn detection_position(
    cloud: &OrganisedCloud,
    bbox: BoxXywh,
    reducer: PositionReducer,
) -> Option<[f64; 3]> {
    let w = cloud.width();
    let pts = cloud.points();
    let valid = central_region(bbox, w, cloud.height())
        .map(|(c, r)| pts[r * w + c])
        .filter(is_valid_point);
    match reducer {
        PositionReducer::Mean => {
            let (mut sum, mut n) = ([0.0f64; 3], 0usize);
            for p in valid {
                for k in 0..3 {
                    sum[k] += p[k] as f64;
                }
                n += 1;
            }
            (n > 0).then(|| sum.map(|s| s / n as f64))
        }
        PositionReducer::Median => {
            let mut axes: [Vec<f64>; 3] = Default::default();
            for p in valid {
                for k in 0..3 {
                    axes[k].push(p[k] as f64);
                }
            }
            if axes[0].is_empty() {
                return None;
            }
            Some(std::array::from_fn(|k| median(&mut axes[k])))
        }
    }
}

/// The fruit's centre estimated from a detection's surface position (module docs):
/// `surface` moved away from the camera centre along the viewing ray by `k` times the radius
/// the box implies at that distance, `r = max(w, h) / 2 * distance / fx` (the larger side,
/// because a leaf or the image border cuts a box short, never long). `k = 0` returns
/// `surface`. All points in one frame (world); `fx` in pixels.
pub fn towards_centre(
    surface: Point3<f64>,
    camera_centre: Point3<f64>,
    bbox: BoxXywh,
    fx: f64,
    k: f64,
) -> Point3<f64> {
    let ray = surface - camera_centre;
    let distance = ray.norm();
    if k == 0.0 || distance == 0.0 {
        return surface;
    }
    let radius = 0.5 * bbox.w.max(bbox.h) * distance / fx;
    surface + ray * (k * radius / distance)
}

/// Median of finite values (sorts in place).
fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn towards_centre_moves_along_the_ray_by_the_box_radius() {
        // A 34 px box at 1 m with fx = 340 spans 0.1 m: radius 0.05 m.
        let cam = Point3::new(1.0, 2.0, 3.0);
        let surface = Point3::new(1.0, 2.0, 4.0);
        let b = BoxXywh::new(100.0, 100.0, 34.0, 20.0);
        let c = towards_centre(surface, cam, b, 340.0, 1.0);
        assert!((c - Point3::new(1.0, 2.0, 4.05)).norm() < 1e-12, "{c}");
        // Off axis: the same distance along the ray, whatever its direction.
        let surface = Point3::new(1.6, 2.0, 3.8);
        let c = towards_centre(surface, cam, b, 340.0, 0.5);
        let moved = c - surface;
        assert!((moved.norm() - 0.025).abs() < 1e-12);
        assert!((moved.normalize() - (surface - cam).normalize()).norm() < 1e-12);
        assert_eq!(towards_centre(surface, cam, b, 340.0, 0.0), surface);
        assert_eq!(towards_centre(cam, cam, b, 340.0, 1.0), cam);
    }

    /// A 40 x 30 cloud whose point at (col, row) is (col, row, 1) — easy to check by hand.
    fn index_cloud() -> OrganisedCloud {
        let pts = (0..30)
            .flat_map(|r| (0..40).map(move |c| [c as f32, r as f32, 1.0]))
            .collect();
        OrganisedCloud::new(40, 30, pts).unwrap()
    }

    #[test]
    fn box_region_is_the_whole_box() {
        let px: Vec<_> = box_region(BoxXywh::new(10.0, 20.0, 8.0, 4.0), 40, 30).collect();
        assert_eq!(px.len(), 32);
        assert_eq!(px.first(), Some(&(10, 20)));
        assert_eq!(px.last(), Some(&(17, 23)));
        // Clipped to the image; nothing for an invalid box.
        assert_eq!(
            box_region(BoxXywh::new(36.0, 28.0, 8.0, 4.0), 40, 30).count(),
            8
        );
        assert_eq!(
            box_region(BoxXywh::new(1.0, 1.0, 0.0, 4.0), 40, 30).count(),
            0
        );
    }

    #[test]
    fn documented_example_region() {
        let px: Vec<_> = central_region(BoxXywh::new(10.0, 20.0, 8.0, 4.0), 40, 30).collect();
        let cols: Vec<_> = px.iter().map(|p| p.0).collect();
        assert_eq!(px.len(), 8);
        assert_eq!(*cols.iter().min().unwrap(), 12);
        assert_eq!(*cols.iter().max().unwrap(), 15);
        assert!(px.iter().all(|p| p.1 == 21 || p.1 == 22));
    }

    #[test]
    fn mean_of_the_central_half() {
        let cloud = index_cloud();
        let p = detection_position(
            &cloud,
            BoxXywh::new(10.0, 20.0, 8.0, 4.0),
            PositionReducer::Mean,
        )
        .unwrap();
        assert_eq!(p, [13.5, 21.5, 1.0]);
        let m = detection_position(
            &cloud,
            BoxXywh::new(10.0, 20.0, 8.0, 4.0),
            PositionReducer::Median,
        )
        .unwrap();
        assert_eq!(m, [13.5, 21.5, 1.0]);
    }

    #[test]
    fn sphere_on_a_plane() {
        // A fruit (points at depth 0.5) in front of a wall (depth 2); the box is the fruit's.
        let mut pts = vec![[0.0f32, 0.0, 2.0]; 40 * 30];
        for r in 5..15 {
            for c in 10..20 {
                pts[r * 40 + c] = [0.1, 0.2, 0.5];
            }
        }
        // Edge pixels of the fruit: background leaks into the full box, not the centre.
        let cloud = OrganisedCloud::new(40, 30, pts).unwrap();
        let b = BoxXywh::new(9.0, 4.0, 12.0, 12.0);
        assert_eq!(
            detection_position(&cloud, b, PositionReducer::Mean),
            Some([0.1f32 as f64, 0.2f32 as f64, 0.5])
        );
    }

    #[test]
    fn nan_points_ignored_and_none_when_empty() {
        let mut cloud = index_cloud();
        let w = cloud.width();
        // Knock out everything in the region except one pixel.
        for (c, r) in central_region(BoxXywh::new(10.0, 20.0, 8.0, 4.0), 40, 30) {
            if (c, r) != (12, 21) {
                cloud.points_mut()[r * w + c] = [f32::NAN; 3];
            }
        }
        let b = BoxXywh::new(10.0, 20.0, 8.0, 4.0);
        assert_eq!(
            detection_position(&cloud, b, PositionReducer::Mean),
            Some([12.0, 21.0, 1.0])
        );
        cloud.points_mut()[21 * w + 12] = [f32::NAN; 3];
        assert_eq!(detection_position(&cloud, b, PositionReducer::Mean), None);
        assert_eq!(detection_position(&cloud, b, PositionReducer::Median), None);
        // Tiny, invalid and off-image boxes.
        let cloud = index_cloud();
        assert_eq!(
            detection_position(
                &cloud,
                BoxXywh::new(5.1, 5.1, 0.5, 0.5),
                PositionReducer::Mean
            ),
            None
        );
        assert_eq!(
            detection_position(
                &cloud,
                BoxXywh::new(5.0, 5.0, f64::NAN, 2.0),
                PositionReducer::Mean
            ),
            None
        );
        assert_eq!(
            detection_position(
                &cloud,
                BoxXywh::new(100.0, 5.0, 8.0, 8.0),
                PositionReducer::Mean
            ),
            None
        );
        assert_eq!(
            detection_position(
                &cloud,
                BoxXywh::new(-100.0, -100.0, 8.0, 8.0),
                PositionReducer::Mean
            ),
            None
        );
        // Partly off-image: clipped.
        let p = detection_position(
            &cloud,
            BoxXywh::new(-4.0, -4.0, 8.0, 8.0),
            PositionReducer::Mean,
        )
        .unwrap();
        assert_eq!(p, [0.5, 0.5, 1.0]);
    }
}
