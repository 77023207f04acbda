//! Analytic scene primitives and their ray intersections.
//!
//! The renderer works on three shapes, chosen so that every plant organ is exact and cheap:
//! * [`Shape::Spheroid`]: a tomato, a sphere optionally flattened along world z (exact depth);
//! * [`Shape::Capsule`]: a stem, petiole, rachis, peduncle or pedicel segment (a cylinder with
//!   hemispherical ends, so consecutive segments join without gaps);
//! * [`Shape::Triangle`]: a piece of leaflet blade, calyx sepal or scenery (two-sided).
//!
//! Everything is `f32`: with the camera within 3 m of the plant, `f32` keeps depth errors
//! below a micrometre, and halves the memory the BVH walks through.
//! Rays carry a **unit** direction, so `t` is the Euclidean distance along the ray.

use nalgebra::Vector3;

/// `f32` 3-vector used by the renderer.
pub type V3 = Vector3<f32>;

/// A ray with unit direction `dir`; `inv_dir` = component-wise `1 / dir` (slab tests).
#[derive(Debug, Clone, Copy)]
pub struct Ray {
    pub origin: V3,
    pub dir: V3,
    pub inv_dir: V3,
}

impl Ray {
    /// `dir` must be unit length.
    pub fn new(origin: V3, dir: V3) -> Self {
        Self {
            origin,
            dir,
            inv_dir: V3::new(1.0 / dir.x, 1.0 / dir.y, 1.0 / dir.z),
        }
    }
    /// A ray for shape tests only: `inv_dir` is left at zero (BVH traversal needs
    /// [`Ray::new`]). Saves three divisions per primary ray.
    #[inline]
    pub fn unbinned(origin: V3, dir: V3) -> Self {
        Self {
            origin,
            dir,
            inv_dir: V3::zeros(),
        }
    }
    pub fn at(&self, t: f32) -> V3 {
        self.origin + self.dir * t
    }
}

/// Axis-aligned bounding box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    pub min: V3,
    pub max: V3,
}

impl Aabb {
    pub const EMPTY: Aabb = Aabb {
        min: V3::new(f32::INFINITY, f32::INFINITY, f32::INFINITY),
        max: V3::new(f32::NEG_INFINITY, f32::NEG_INFINITY, f32::NEG_INFINITY),
    };
    pub fn union(&self, o: &Aabb) -> Aabb {
        Aabb {
            min: self.min.inf(&o.min),
            max: self.max.sup(&o.max),
        }
    }
    pub fn grow(&self, p: &V3) -> Aabb {
        Aabb {
            min: self.min.inf(p),
            max: self.max.sup(p),
        }
    }
    pub fn centre(&self) -> V3 {
        (self.min + self.max) * 0.5
    }
    /// Surface area (the SAH cost weight); 0 for an empty box.
    pub fn area(&self) -> f32 {
        let e = self.max - self.min;
        if e.x < 0.0 || e.y < 0.0 || e.z < 0.0 {
            return 0.0;
        }
        2.0 * (e.x * e.y + e.y * e.z + e.z * e.x)
    }
}

/// Where a ray met a primitive: distance `t` and the barycentric `(b1, b2)` of a triangle
/// hit (zero for other shapes), kept so shading can interpolate texture coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShapeHit {
    pub t: f32,
    pub b1: f32,
    pub b2: f32,
}

/// One analytic primitive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// `x'^2 + y'^2 + (z'/flatten)^2 = radius^2` around `centre`: a sphere when `flatten = 1`,
    /// a tomato-like oblate spheroid when `flatten < 1` (vertical semi-axis `radius * flatten`).
    Spheroid {
        centre: V3,
        radius: f32,
        flatten: f32,
    },
    /// All points within `radius` of the segment `a`-`b`.
    Capsule { a: V3, b: V3, radius: f32 },
    /// Two-sided triangle `v0 v1 v2` with per-vertex texture coordinates `uv`
    /// (for leaflets: `u` along the midrib 0 -> 1, `v` across the blade -1 -> 1).
    Triangle {
        v0: V3,
        v1: V3,
        v2: V3,
        uv: [[f32; 2]; 3],
    },
}

impl Shape {
    pub fn aabb(&self) -> Aabb {
        match *self {
            Shape::Spheroid {
                centre,
                radius,
                flatten,
            } => {
                let e = V3::new(radius, radius, radius * flatten);
                Aabb {
                    min: centre - e,
                    max: centre + e,
                }
            }
            Shape::Capsule { a, b, radius } => {
                let e = V3::repeat(radius);
                Aabb {
                    min: a.inf(&b) - e,
                    max: a.sup(&b) + e,
                }
            }
            Shape::Triangle { v0, v1, v2, .. } => Aabb::EMPTY.grow(&v0).grow(&v1).grow(&v2),
        }
    }

    /// The nearest intersection with `t` in `(t_min, t_max)`, if any.
    #[inline]
    pub fn intersect(&self, ray: &Ray, t_min: f32, t_max: f32) -> Option<ShapeHit> {
        let t = match *self {
            Shape::Spheroid {
                centre,
                radius,
                flatten,
            } => intersect_spheroid(ray, centre, radius, flatten, t_min, t_max)?,
            Shape::Capsule { a, b, radius } => intersect_capsule(ray, a, b, radius, t_min, t_max)?,
            Shape::Triangle { v0, v1, v2, .. } => {
                return intersect_triangle(ray, v0, v1, v2, t_min, t_max);
            }
        };
        Some(ShapeHit {
            t,
            b1: 0.0,
            b2: 0.0,
        })
    }

    /// Unit outward normal at the surface point `p` (for a triangle: the geometric normal,
    /// not oriented; two-sided shading flips it towards the viewer).
    pub fn normal_at(&self, p: &V3) -> V3 {
        match *self {
            Shape::Spheroid {
                centre, flatten, ..
            } => {
                let d = p - centre;
                // Gradient of x^2 + y^2 + (z/f)^2.
                V3::new(d.x, d.y, d.z / (flatten * flatten)).normalize()
            }
            Shape::Capsule { a, b, .. } => {
                let ba = b - a;
                let h = ((p - a).dot(&ba) / ba.dot(&ba).max(1e-20)).clamp(0.0, 1.0);
                (p - (a + ba * h)).normalize()
            }
            Shape::Triangle { v0, v1, v2, .. } => (v1 - v0).cross(&(v2 - v0)).normalize(),
        }
    }
}

/// Ray / spheroid. The spheroid is mapped to a sphere by scaling z by `1 / flatten` (the ray
/// parameter `t` is unchanged by the scaling), then solved in the cancellation-free form of
/// Haines et al. (Ray Tracing Gems, ch. 7): distance of the closest approach first.
#[inline]
pub fn intersect_spheroid(
    ray: &Ray,
    centre: V3,
    radius: f32,
    flatten: f32,
    t_min: f32,
    t_max: f32,
) -> Option<f32> {
    let s = 1.0 / flatten;
    let oc = ray.origin - centre;
    let o = V3::new(oc.x, oc.y, oc.z * s);
    let d = V3::new(ray.dir.x, ray.dir.y, ray.dir.z * s);
    let a = d.dot(&d);
    let t_closest = -o.dot(&d) / a;
    let q = o + d * t_closest;
    let h = radius * radius - q.dot(&q);
    if h < 0.0 {
        return None;
    }
    let half_chord = (h / a).sqrt();
    let near = t_closest - half_chord;
    if near > t_min && near < t_max {
        return Some(near);
    }
    let far = t_closest + half_chord;
    (far > t_min && far < t_max).then_some(far)
}

/// Ray / capsule (Quilez's analytic capsule: the infinite cylinder, clipped to the segment,
/// then the nearer end sphere). Rays starting inside a capsule are not needed (the camera
/// is always outside the plant) and report no hit.
#[inline]
pub fn intersect_capsule(ray: &Ray, pa: V3, pb: V3, r: f32, t_min: f32, t_max: f32) -> Option<f32> {
    let ba = pb - pa;
    let oa = ray.origin - pa;
    let baba = ba.dot(&ba);
    let bard = ba.dot(&ray.dir);
    let baoa = ba.dot(&oa);
    let rdoa = ray.dir.dot(&oa);
    let oaoa = oa.dot(&oa);
    let a = baba - bard * bard;
    let b = baba * rdoa - baoa * bard;
    let c = baba * oaoa - baoa * baoa - r * r * baba;
    let h = b * b - a * c;
    if h < 0.0 {
        return None;
    }
    if a > 1e-12 {
        let t = (-b - h.sqrt()) / a;
        let y = baoa + t * bard;
        if y > 0.0 && y < baba {
            return (t > t_min && t < t_max).then_some(t);
        }
        // The body hit fell beyond an end: the end sphere on that side.
        let cap = if y <= 0.0 { pa } else { pb };
        return intersect_spheroid(ray, cap, r, 1.0, t_min, t_max);
    }
    // Ray parallel to the axis: only the end spheres can be hit; the nearer one.
    let ta = intersect_spheroid(ray, pa, r, 1.0, t_min, t_max);
    let tb = intersect_spheroid(ray, pb, r, 1.0, t_min, t_max);
    match (ta, tb) {
        (Some(x), Some(y)) => Some(x.min(y)),
        (x, y) => x.or(y),
    }
}

/// Ray / triangle, Möller-Trumbore, two-sided.
#[inline]
pub fn intersect_triangle(
    ray: &Ray,
    v0: V3,
    v1: V3,
    v2: V3,
    t_min: f32,
    t_max: f32,
) -> Option<ShapeHit> {
    let e1 = v1 - v0;
    let e2 = v2 - v0;
    let p = ray.dir.cross(&e2);
    let det = e1.dot(&p);
    if det.abs() < 1e-14 {
        return None;
    }
    let inv = 1.0 / det;
    let s = ray.origin - v0;
    let b1 = s.dot(&p) * inv;
    if !(0.0..=1.0).contains(&b1) {
        return None;
    }
    let q = s.cross(&e1);
    let b2 = ray.dir.dot(&q) * inv;
    if b2 < 0.0 || b1 + b2 > 1.0 {
        return None;
    }
    let t = e2.dot(&q) * inv;
    (t > t_min && t < t_max).then_some(ShapeHit { t, b1, b2 })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ray(o: [f32; 3], d: [f32; 3]) -> Ray {
        Ray::new(V3::from(o), V3::from(d).normalize())
    }

    #[test]
    fn sphere_hit_distance() {
        let r = ray([0.0, 0.0, -2.0], [0.0, 0.0, 1.0]);
        let t = intersect_spheroid(&r, V3::zeros(), 0.5, 1.0, 0.0, 10.0).unwrap();
        assert!((t - 1.5).abs() < 1e-6);
        // Flattened: the vertical semi-axis is 0.25.
        let down = ray([0.0, 0.0, 2.0], [0.0, 0.0, -1.0]);
        let t = intersect_spheroid(&down, V3::zeros(), 0.5, 0.5, 0.0, 10.0).unwrap();
        assert!((t - 1.75).abs() < 1e-6);
        let miss = ray([0.0, 0.6, -2.0], [0.0, 0.0, 1.0]);
        assert!(intersect_spheroid(&miss, V3::zeros(), 0.5, 1.0, 0.0, 10.0).is_none());
    }

    #[test]
    fn capsule_body_and_caps() {
        let (a, b) = (V3::new(0.0, 0.0, 0.0), V3::new(0.0, 0.0, 1.0));
        // Side hit on the body.
        let side = ray([-1.0, 0.0, 0.5], [1.0, 0.0, 0.0]);
        assert!((intersect_capsule(&side, a, b, 0.1, 0.0, 9.0).unwrap() - 0.9).abs() < 1e-6);
        // Along the axis from above: the top cap.
        let top = ray([0.0, 0.0, 2.0], [0.0, 0.0, -1.0]);
        assert!((intersect_capsule(&top, a, b, 0.1, 0.0, 9.0).unwrap() - 0.9).abs() < 1e-6);
        // Beyond the bottom cap, grazing.
        let low = ray([-1.0, 0.0, -0.05], [1.0, 0.0, 0.0]);
        let t = intersect_capsule(&low, a, b, 0.1, 0.0, 9.0).unwrap();
        assert!((t - (1.0 - (0.01f32 - 0.0025).sqrt())).abs() < 1e-5);
        let miss = ray([-1.0, 0.0, 1.2], [1.0, 0.0, 0.0]);
        assert!(intersect_capsule(&miss, a, b, 0.1, 0.0, 9.0).is_none());
    }

    #[test]
    fn triangle_both_sides() {
        let (v0, v1, v2) = (
            V3::new(0.0, 0.0, 0.0),
            V3::new(1.0, 0.0, 0.0),
            V3::new(0.0, 1.0, 0.0),
        );
        let front = ray([0.2, 0.2, 1.0], [0.0, 0.0, -1.0]);
        let back = ray([0.2, 0.2, -1.0], [0.0, 0.0, 1.0]);
        for r in [front, back] {
            let h = intersect_triangle(&r, v0, v1, v2, 0.0, 9.0).unwrap();
            assert!((h.t - 1.0).abs() < 1e-6 && (h.b1 - 0.2).abs() < 1e-6);
        }
        let out = ray([0.8, 0.8, 1.0], [0.0, 0.0, -1.0]);
        assert!(intersect_triangle(&out, v0, v1, v2, 0.0, 9.0).is_none());
    }
}
