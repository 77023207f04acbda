//! A fruit's centre from the depth points in its box: a sphere fitted by RANSAC.
//!
//! The authors' position (the mean of the points in the box's central half, see
//! `position.rs`) lies on the visible surface, and on whatever covers the fruit: for a
//! tomato less than 40 % visible, half of those positions are more than two fruit radii from
//! its centre, on the leaf or the neighbour in front (docs/FINDINGS.md). A round
//! fruit's visible points lie on a sphere; leaves (nearly flat), stems (radius below a fruit's)
//! and the background do not fit one of a fruit's size. So: draw four points, take the sphere
//! through them if its radius is a fruit's and its centre lies behind the points (a convex
//! cap seen from the camera, not the inside of a curled leaf), count the points within a
//! tolerance of it, keep the best, refine it on its inliers by linear least squares.
//! [`detection_sphere`] adds what a detection box knows (see there).
//!
//! Measured (docs/FINDINGS.md, "Where the 3D positions come from"; synthetic tuning plants,
//! `cargo xtask locate`):
//! with the true boxes, positions more than two radii from the centre fell from 52 % to 5 %
//! for tomatoes 20-40 % visible, and the Hybrid tracker's HOTA rose from 93.0 % (median of
//! the central half, moved one radius back; filter `R = P0 = 0.0003 m²`) to 98.8 %. With a
//! half-trained detector's boxes (tiny-3d, box IoU with the truth 0.70 at the median) it
//! did worse than that median (36.8 against 38.7 %): a box that is off often frames
//! another object better than its own fruit.
//!
//! Written here because no maintained crate has a sphere model with radius bounds (the Rust
//! RANSAC crates are generic frameworks without one); the minimal solver and the algebraic
//! refinement are two small linear systems solved with nalgebra.

use crate::boxes::BoxXywh;
use crate::cloud::{OrganisedCloud, is_valid_point};
use crate::position::box_region;
use nalgebra::{DMatrix, DVector, Matrix3, Point3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The RANSAC's settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SphereFit {
    /// Smallest and largest admissible radius (m).
    pub min_radius: f64,
    pub max_radius: f64,
    /// A point within this distance (m) of the sphere's surface is an inlier; about the
    /// depth sensor's noise.
    pub inlier_tolerance: f64,
    /// Four-point draws.
    pub iterations: usize,
    /// Fewest inliers (and points) for a fit.
    pub min_inliers: usize,
    /// At most this many points are used (evenly strided), to bound the cost.
    pub max_points: usize,
    /// Seed of the draws: the same points give the same sphere.
    pub seed: u64,
}

impl Default for SphereFit {
    /// Tomato-sized: radius 1-5 cm, 3 mm tolerance, 200 draws.
    fn default() -> Self {
        Self {
            min_radius: 0.01,
            max_radius: 0.05,
            inlier_tolerance: 0.003,
            iterations: 200,
            min_inliers: 12,
            max_points: 600,
            seed: 0,
        }
    }
}

impl SphereFit {
    /// `Err(field, why)` for settings that cannot work: a radius or tolerance that is not
    /// finite and > 0, a largest radius not above the smallest, no draws, fewer than the
    /// four points a sphere needs.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        for (field, v) in [
            ("min_radius", self.min_radius),
            ("max_radius", self.max_radius),
            ("inlier_tolerance", self.inlier_tolerance),
        ] {
            if !positive(v) {
                return Err((field, format!("{v} is not finite and > 0")));
            }
        }
        if self.max_radius <= self.min_radius {
            let (lo, hi) = (self.min_radius, self.max_radius);
            return Err(("max_radius", format!("{hi} is not above min_radius {lo}")));
        }
        if self.iterations == 0 {
            return Err(("iterations", "must be at least 1".into()));
        }
        if self.min_inliers < 4 || self.max_points < self.min_inliers {
            return Err((
                "min_inliers",
                format!(
                    "{} must be at least 4 and at most max_points {}",
                    self.min_inliers, self.max_points
                ),
            ));
        }
        Ok(())
    }

    /// These settings with the radius range narrowed to what a box of `bbox` (pixels) at
    /// `distance` (m) from a camera of focal length `fx` (pixels) can hold: from 0.6 to 2
    /// times half its larger side. A box is cut short by what hides its fruit, never drawn
    /// longer, so the fruit may be larger than the box says but hardly smaller; and a sphere
    /// through the points of two neighbours (larger than either) falls out. The range never
    /// widens beyond `min_radius..max_radius`.
    pub fn for_box(&self, bbox: BoxXywh, distance: f64, fx: f64) -> Self {
        let half = 0.5 * bbox.w.max(bbox.h) * distance / fx;
        Self {
            min_radius: self.min_radius.max(0.6 * half),
            max_radius: self.max_radius.min(2.0 * half),
            ..*self
        }
    }
}

/// A fitted sphere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sphere {
    pub centre: Point3<f64>,
    pub radius: f64,
    /// Points within the tolerance of its surface.
    pub inliers: usize,
}

/// The sphere through four points, `None` when they are (nearly) coplanar.
pub fn sphere_through(p: [Point3<f64>; 4]) -> Option<(Point3<f64>, f64)> {
    // |p_i - c|^2 = r^2 for all i; subtracting the first equation from the others leaves
    // 2 (p_i - p_0) . c = |p_i|^2 - |p_0|^2, three linear equations in c.
    let rows: Vec<Vector3<f64>> = (1..4).map(|i| 2.0 * (p[i] - p[0])).collect();
    let a = Matrix3::from_rows(&[
        rows[0].transpose(),
        rows[1].transpose(),
        rows[2].transpose(),
    ]);
    let n0 = p[0].coords.norm_squared();
    let b = Vector3::new(
        p[1].coords.norm_squared() - n0,
        p[2].coords.norm_squared() - n0,
        p[3].coords.norm_squared() - n0,
    );
    // Relative to the points' spread, so the test does not depend on units.
    let scale = rows.iter().map(|r| r.norm()).fold(0.0, f64::max);
    if scale == 0.0 || a.determinant().abs() < 1e-9 * scale.powi(3) {
        return None;
    }
    let c = Point3::from(a.lu().solve(&b)?);
    Some((c, (p[0] - c).norm()))
}

/// Least-squares sphere through `points` (algebraic: `|x|^2 = 2 c . x + d`), `None` when
/// degenerate.
fn refine(points: &[Point3<f64>]) -> Option<(Point3<f64>, f64)> {
    let n = points.len();
    let mut a = DMatrix::zeros(n, 4);
    let mut b = DVector::zeros(n);
    for (i, p) in points.iter().enumerate() {
        a[(i, 0)] = 2.0 * p.x;
        a[(i, 1)] = 2.0 * p.y;
        a[(i, 2)] = 2.0 * p.z;
        a[(i, 3)] = 1.0;
        b[i] = p.coords.norm_squared();
    }
    let x = a.svd(true, true).solve(&b, 1e-12).ok()?;
    let c = Point3::new(x[0], x[1], x[2]);
    let r2 = x[3] + c.coords.norm_squared();
    (r2 > 0.0 && r2.is_finite()).then(|| (c, r2.sqrt()))
}

fn count_inliers(points: &[Point3<f64>], c: &Point3<f64>, r: f64, tol: f64) -> usize {
    points
        .iter()
        .filter(|p| ((*p - c).norm() - r).abs() <= tol)
        .count()
}

/// Whether a sphere is a fruit seen from `viewpoint`: its radius in range and its centre
/// farther from the viewpoint than the inlier points' mean (a convex cap facing the camera).
fn admissible(
    c: &Point3<f64>,
    r: f64,
    fit: &SphereFit,
    viewpoint: Option<&Point3<f64>>,
    points: &[Point3<f64>],
) -> bool {
    if !(r.is_finite() && (fit.min_radius..=fit.max_radius).contains(&r)) {
        return false;
    }
    let Some(v) = viewpoint else { return true };
    let near: Vec<&Point3<f64>> = points
        .iter()
        .filter(|p| ((*p - c).norm() - r).abs() <= fit.inlier_tolerance)
        .collect();
    if near.is_empty() {
        return false;
    }
    let mean_distance = near.iter().map(|p| (*p - v).norm()).sum::<f64>() / near.len() as f64;
    (c - v).norm() > mean_distance
}

/// The best fruit-sized sphere through `points` (module docs), or `None` when no draw gives
/// one with at least `min_inliers` inliers. `viewpoint` (the camera centre, same frame)
/// rejects spheres whose centre lies in front of their points. Draws are uniform and the
/// sphere with the most inliers wins.
pub fn fit_sphere(
    points: &[Point3<f64>],
    fit: &SphereFit,
    viewpoint: Option<&Point3<f64>>,
) -> Option<Sphere> {
    let stride = points.len().div_ceil(fit.max_points.max(1)).max(1);
    let pts: Vec<Point3<f64>> = points.iter().step_by(stride).copied().collect();
    let n = pts.len();
    ransac(
        &pts,
        fit,
        viewpoint,
        |rng| std::array::from_fn(|_| rng.random_range(0..n)),
        |inliers| inliers.iter().filter(|&&i| i).count() as f64,
    )
}

/// The RANSAC shared by [`fit_sphere`] and [`detection_sphere`]: `draw` picks four point
/// indices, `score` rates a sphere by its inlier mask (higher is better; ties keep the
/// earlier draw). The winner is refined on its inliers.
fn ransac(
    pts: &[Point3<f64>],
    fit: &SphereFit,
    viewpoint: Option<&Point3<f64>>,
    mut draw: impl FnMut(&mut ChaCha8Rng) -> [usize; 4],
    score: impl Fn(&[bool]) -> f64,
) -> Option<Sphere> {
    let needed = fit.min_inliers.max(4);
    if pts.len() < needed {
        return None;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(fit.seed);
    let mut mask = vec![false; pts.len()];
    let mut best: Option<(Point3<f64>, f64, f64)> = None;
    for _ in 0..fit.iterations {
        let idx = draw(&mut rng);
        if (0..4).any(|i| (i + 1..4).any(|j| idx[i] == idx[j])) {
            continue;
        }
        let Some((c, r)) = sphere_through(idx.map(|i| pts[i])) else {
            continue;
        };
        if !(r.is_finite() && (fit.min_radius..=fit.max_radius).contains(&r)) {
            continue;
        }
        let mut count = 0;
        for (m, p) in mask.iter_mut().zip(pts) {
            *m = ((p - c).norm() - r).abs() <= fit.inlier_tolerance;
            count += usize::from(*m);
        }
        if count < needed {
            continue;
        }
        let value = score(&mask);
        if best.is_none_or(|(_, _, b)| value > b) && admissible(&c, r, fit, viewpoint, pts) {
            best = Some((c, r, value));
        }
    }
    let (c, r, _) = best?;
    let inliers: Vec<Point3<f64>> = pts
        .iter()
        .filter(|p| ((*p - c).norm() - r).abs() <= fit.inlier_tolerance)
        .copied()
        .collect();
    // The refinement may drift off a fruit's size on a thin cap: keep the draw then.
    let (c, r) = refine(&inliers)
        .filter(|(rc, rr)| admissible(rc, *rr, fit, viewpoint, pts))
        .unwrap_or((c, r));
    Some(Sphere {
        centre: c,
        radius: r,
        inliers: count_inliers(pts, &c, r, fit.inlier_tolerance),
    })
}

/// The sphere of the fruit that box `bbox` (pixels) of `cloud` was drawn around.
/// `viewpoint`: the camera centre in the cloud's frame.
///
/// Uses the valid points of the whole box, not the central half: the fit wants as much of
/// the cap as it can get, and drops what is not on it. Two things differ from
/// [`fit_sphere`], both because a box around a half-hidden tomato is mostly the leaf or
/// the neighbour in front of it: the four points of a draw lie near each other in the
/// image (within a quarter of the box's larger side of the first), so that they more
/// often come from one object; and a sphere scores by how well the pixel box of its
/// inliers fills the detection box (IoU; inliers break ties), since a box is drawn around
/// what is visible of its own fruit, while a neighbour in front fills only part of it.
/// (Scoring by inliers times that IoU did better with tiny-3d's loose boxes and worse with
/// the true ones; docs/FINDINGS.md.) Narrow the radius
/// range to the box first ([`SphereFit::for_box`]): a sphere through two neighbours
/// fills a box too.
pub fn detection_sphere(
    cloud: &OrganisedCloud,
    bbox: BoxXywh,
    fit: &SphereFit,
    viewpoint: Option<&Point3<f64>>,
) -> Option<Sphere> {
    let w = cloud.width();
    let all = cloud.points();
    let region: Vec<((usize, usize), Point3<f64>)> = box_region(bbox, w, cloud.height())
        .map(|(c, r)| ((c, r), all[r * w + c]))
        .filter(|(_, p)| is_valid_point(p))
        .map(|(px, p)| (px, Point3::new(p[0] as f64, p[1] as f64, p[2] as f64)))
        .collect();
    let stride = region.len().div_ceil(fit.max_points.max(1)).max(1);
    let region: Vec<_> = region.into_iter().step_by(stride).collect();
    let pixels: Vec<(usize, usize)> = region.iter().map(|(px, _)| *px).collect();
    let pts: Vec<Point3<f64>> = region.iter().map(|(_, p)| *p).collect();
    let n = pts.len();
    let reach = (0.25 * bbox.w.max(bbox.h)).max(2.0);
    let near = |a: (usize, usize), b: (usize, usize)| {
        (a.0 as f64 - b.0 as f64).abs() <= reach && (a.1 as f64 - b.1 as f64).abs() <= reach
    };
    let box_area = bbox.w * bbox.h;
    ransac(
        &pts,
        fit,
        viewpoint,
        |rng| {
            let first = rng.random_range(0..n);
            let mut idx = [first; 4];
            // A few tries per point to land near the first; a far point is kept otherwise
            // (the draw then just scores badly).
            for slot in idx.iter_mut().skip(1) {
                for _ in 0..8 {
                    *slot = rng.random_range(0..n);
                    if near(pixels[first], pixels[*slot]) {
                        break;
                    }
                }
            }
            idx
        },
        |mask| {
            let (mut c0, mut r0, mut c1, mut r1, mut count) = (usize::MAX, usize::MAX, 0, 0, 0);
            for (&(c, r), _) in pixels.iter().zip(mask).filter(|(_, m)| **m) {
                (c0, r0, c1, r1) = (c0.min(c), r0.min(r), c1.max(c), r1.max(r));
                count += 1;
            }
            // Pixel-edge box of the inliers, intersected with the detection box.
            let (x0, y0, x1, y1) = (c0 as f64, r0 as f64, c1 as f64 + 1.0, r1 as f64 + 1.0);
            let iw = (x1.min(bbox.x + bbox.w) - x0.max(bbox.x)).max(0.0);
            let ih = (y1.min(bbox.y + bbox.h) - y0.max(bbox.y)).max(0.0);
            let inter = iw * ih;
            let iou = inter / ((x1 - x0) * (y1 - y0) + box_area - inter);
            iou + 1e-6 * count as f64
        },
    )
}

#[cfg(test)]
mod tests {

    #[test]
    fn validate_names_the_field_of_a_setting_that_cannot_work() {
        assert_eq!(SphereFit::default().validate(), Ok(()));
        let d = SphereFit::default();
        for (bad, field) in [
            (
                SphereFit {
                    min_radius: f64::NAN,
                    ..d
                },
                "min_radius",
            ),
            (
                SphereFit {
                    max_radius: -1.0,
                    ..d
                },
                "max_radius",
            ),
            (
                SphereFit {
                    max_radius: 0.005,
                    ..d
                },
                "max_radius",
            ),
            (
                SphereFit {
                    inlier_tolerance: 0.0,
                    ..d
                },
                "inlier_tolerance",
            ),
            (SphereFit { iterations: 0, ..d }, "iterations"),
            (
                SphereFit {
                    min_inliers: 3,
                    ..d
                },
                "min_inliers",
            ),
            (SphereFit { max_points: 5, ..d }, "min_inliers"),
        ] {
            assert_eq!(bad.validate().map_err(|(f, _)| f), Err(field), "{bad:?}");
        }
    }

    use super::*;

    /// Points of the cap of a sphere (centre `c`, radius `r`) facing the origin, on a grid of
    /// viewing directions.
    fn cap(c: Point3<f64>, r: f64, n: usize) -> Vec<Point3<f64>> {
        let mut v = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let u = (i as f64 / (n - 1) as f64 - 0.5) * 1.4;
                let w = (j as f64 / (n - 1) as f64 - 0.5) * 1.4;
                if u * u + w * w > 0.49 {
                    continue;
                }
                // Surface point facing the origin (camera at 0, looking along +z).
                let z = -(1.0 - u * u - w * w).sqrt();
                v.push(c + r * Vector3::new(u, w, z));
            }
        }
        v
    }

    /// A 48 x 48 pinhole view (f = 400 px, camera at the origin looking along +z) of two
    /// spheres and a wall at z = 1: every pixel's first hit.
    fn render(spheres: &[(Point3<f64>, f64)]) -> (OrganisedCloud, Vec<Option<usize>>) {
        let (w, f) = (48usize, 400.0);
        let mut pts = Vec::new();
        let mut hit = Vec::new();
        for r in 0..w {
            for c in 0..w {
                let d = Vector3::new(c as f64 + 0.5 - 24.0, r as f64 + 0.5 - 24.0, f).normalize();
                let mut best = (1.0 / d.z, None);
                for (k, (centre, radius)) in spheres.iter().enumerate() {
                    let b = d.dot(&centre.coords);
                    let disc = b * b - centre.coords.norm_squared() + radius * radius;
                    if disc >= 0.0 && b - disc.sqrt() < best.0 {
                        best = (b - disc.sqrt(), Some(k));
                    }
                }
                let p = d * best.0;
                pts.push([p.x as f32, p.y as f32, p.z as f32]);
                hit.push(best.1);
            }
        }
        (OrganisedCloud::new(w, w, pts).unwrap(), hit)
    }

    #[test]
    fn the_box_decides_which_fruit_when_a_neighbour_covers_most_of_it() {
        // B, behind A and a little to the lower right, shows a crescent around it.
        let a = (Point3::new(0.0, 0.0, 0.5), 0.02);
        let b = (Point3::new(0.008, 0.008, 0.58), 0.025);
        let (cloud, hit) = render(&[a, b]);
        let (mut c0, mut r0, mut c1, mut r1) = (usize::MAX, usize::MAX, 0, 0);
        for (i, h) in hit.iter().enumerate() {
            if *h == Some(1) {
                let (c, r) = (i % 48, i / 48);
                (c0, r0, c1, r1) = (c0.min(c), r0.min(r), c1.max(c), r1.max(r));
            }
        }
        let boxb = BoxXywh::new(
            c0 as f64,
            r0 as f64,
            (c1 - c0 + 1) as f64,
            (r1 - r0 + 1) as f64,
        );
        let in_box: Vec<usize> = box_region(boxb, 48, 48).map(|(c, r)| r * 48 + c).collect();
        let share_a = in_box.iter().filter(|&&i| hit[i] == Some(0)).count();
        let share_b = in_box.iter().filter(|&&i| hit[i] == Some(1)).count();
        assert!(
            share_a > share_b,
            "A must cover more of B's box: {share_a} vs {share_b}"
        );
        let fit = SphereFit::default();
        let origin = Point3::origin();
        // B's distance as the caller would measure it: the median depth of the box's points.
        let mut depths: Vec<f64> = in_box
            .iter()
            .map(|&i| cloud.points()[i][2] as f64)
            .collect();
        depths.sort_by(f64::total_cmp);
        let fit_b = fit.for_box(boxb, depths[depths.len() / 2], 400.0);
        let s = detection_sphere(&cloud, boxb, &fit_b, Some(&origin)).unwrap();
        assert!((s.centre - b.0).norm() < 1e-4, "{s:?}");
        // Uniform draws scored by inliers alone, over the tomato range, miss B (here they
        // take a sphere through points of both).
        let points: Vec<Point3<f64>> = in_box
            .iter()
            .map(|&i| cloud.points()[i])
            .map(|p| Point3::new(p[0] as f64, p[1] as f64, p[2] as f64))
            .collect();
        let by_count = fit_sphere(&points, &fit, Some(&origin)).unwrap();
        assert!((by_count.centre - b.0).norm() > 0.005, "{by_count:?}");
    }

    #[test]
    fn sphere_through_four_points_of_a_known_sphere() {
        let c = Point3::new(0.1, -0.2, 0.8);
        let r = 0.03;
        let p = [
            c + Vector3::new(r, 0.0, 0.0),
            c + Vector3::new(0.0, r, 0.0),
            c + Vector3::new(0.0, 0.0, -r),
            c + Vector3::new(-r * 0.6, 0.0, -r * 0.8),
        ];
        let (fc, fr) = sphere_through(p).unwrap();
        assert!(
            (fc - c).norm() < 1e-12 && (fr - r).abs() < 1e-12,
            "{fc} {fr}"
        );
        // Coplanar points have no sphere.
        let flat = [
            Point3::new(0.0, 0.0, 1.0),
            Point3::new(1.0, 0.0, 1.0),
            Point3::new(0.0, 1.0, 1.0),
            Point3::new(1.0, 1.0, 1.0),
        ];
        assert!(sphere_through(flat).is_none());
    }

    #[test]
    fn finds_the_fruit_behind_a_leaf_and_in_front_of_a_wall() {
        let c = Point3::new(0.02, 0.01, 0.6);
        let r = 0.025;
        let mut points = cap(c, r, 14);
        let fruit = points.len();
        // A leaf in front (a plane 2 cm before the fruit) covering as many points as the
        // fruit shows, and a wall behind.
        for i in 0..12 {
            for j in 0..12 {
                let (x, y) = (i as f64 * 0.004 - 0.02, j as f64 * 0.004 - 0.02);
                points.push(Point3::new(x, y, 0.55));
                points.push(Point3::new(x * 2.0, y * 2.0, 1.5));
            }
        }
        let viewpoint = Point3::origin();
        let s = fit_sphere(&points, &SphereFit::default(), Some(&viewpoint)).unwrap();
        assert!((s.centre - c).norm() < 1e-6, "{s:?}");
        assert!((s.radius - r).abs() < 1e-6);
        assert!(
            s.inliers >= fruit && s.inliers < fruit + 10,
            "{s:?} of {fruit}"
        );
        // The mean of those points is nowhere near the centre.
        let mean = points.iter().map(|p| p.coords).sum::<Vector3<f64>>() / points.len() as f64;
        assert!((Point3::from(mean) - c).norm() > 0.1);
    }

    #[test]
    fn no_sphere_in_planes_or_too_few_points_and_the_same_seed_gives_the_same_fit() {
        let plane: Vec<Point3<f64>> = (0..400)
            .map(|k| Point3::new((k % 20) as f64 * 0.003, (k / 20) as f64 * 0.003, 0.7))
            .collect();
        assert!(fit_sphere(&plane, &SphereFit::default(), None).is_none());
        let few = cap(Point3::new(0.0, 0.0, 0.5), 0.02, 3);
        assert!(fit_sphere(&few, &SphereFit::default(), None).is_none());
        // A cap seen from the inside (viewpoint beyond the centre) is not a fruit.
        let c = Point3::new(0.0, 0.0, 0.5);
        let bowl = cap(c, 0.02, 12);
        let inside = Point3::new(0.0, 0.0, 0.6);
        assert!(fit_sphere(&bowl, &SphereFit::default(), Some(&inside)).is_none());
        // Noisy cap: same seed, same sphere; the fit stays within the noise.
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let noisy: Vec<Point3<f64>> = cap(c, 0.02, 16)
            .into_iter()
            .map(|p| p + Vector3::new(0.0, 0.0, rng.random_range(-0.001..0.001)))
            .collect();
        let fit = SphereFit::default();
        let a = fit_sphere(&noisy, &fit, Some(&Point3::origin())).unwrap();
        let b = fit_sphere(&noisy, &fit, Some(&Point3::origin())).unwrap();
        assert_eq!(a, b);
        assert!((a.centre - c).norm() < 0.004, "{a:?}");
    }
}
