//! A renderable scene: the main plant, a few background plants and greenhouse scenery,
//! as analytic primitives with surfaces, in one BVH.
//!
//! Scenery: a white ground foil (an infinite plane at [`FLOOR_Z`], just below the plant
//! box's z limit so the network's normalisation zeroes it), a rockwool block under every
//! stem, and the high-wire twine each plant is trained up along.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::bvh::Bvh;
use crate::label::Label;
use crate::organ::{Patch, Segment};
use crate::params::PlantParams;
use crate::plant::Plant;
use crate::primitive::{Shape, V3};
use crate::truss::Tomato;

/// Height of the ground foil (m): below the synthetic z limit (-0.092).
pub const FLOOR_Z: f32 = -0.10;

/// How a surface is shaded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Material {
    /// Leaflet blade. `age`: 0 young .. 1 old; `tint`: per-leaflet colour variation in [-1, 1].
    Leaf { age: f32, tint: f32 },
    /// Stem, petiole, rachis, peduncle, pedicel (green, slightly hairy).
    Stem { age: f32 },
    /// Tomato skin; `ripeness` 0 green .. 1 red, `tint` per-fruit variation in [-1, 1].
    Tomato { ripeness: f32, tint: f32 },
    /// Calyx sepal.
    Calyx,
    /// White ground foil.
    Floor,
    /// Rockwool block in its white plastic wrap.
    Rockwool,
    /// High-wire twine.
    Twine,
}

/// What the renderer needs to shade and label a primitive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Surface {
    pub material: Material,
    pub label: Label,
    /// Per-surface noise seed.
    pub seed: u32,
}

/// Scene contents before the BVH is built.
#[derive(Debug, Clone, Default)]
pub struct SceneBuilder {
    shapes: Vec<Shape>,
    surfaces: Vec<Surface>,
    tomatoes: Vec<Tomato>,
    floor: bool,
}

/// A scene ready to render.
#[derive(Debug, Clone)]
pub struct Scene {
    pub bvh: Bvh,
    /// Caller-order shapes (index = primitive id in hits and labels).
    pub shapes: Vec<Shape>,
    pub surfaces: Vec<Surface>,
    /// The annotated (main-plant) tomatoes.
    pub tomatoes: Vec<Tomato>,
    /// `tomato_shape[i]` = primitive id of `tomatoes[i]`.
    pub tomato_shape: Vec<u32>,
    /// Whether the infinite ground plane at [`FLOOR_Z`] is present.
    pub floor: bool,
}

fn v3(p: &Point3<f64>) -> V3 {
    V3::new(p.x as f32, p.y as f32, p.z as f32)
}

impl SceneBuilder {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds the infinite ground foil.
    pub fn with_floor(mut self) -> Self {
        self.floor = true;
        self
    }

    pub fn push(&mut self, shape: Shape, surface: Surface) -> u32 {
        self.shapes.push(shape);
        self.surfaces.push(surface);
        (self.shapes.len() - 1) as u32
    }

    fn push_segments(&mut self, segs: &[Segment], surface: Surface) {
        for s in segs {
            self.push(
                Shape::Capsule {
                    a: v3(&s.a),
                    b: v3(&s.b),
                    radius: s.radius as f32,
                },
                surface,
            );
        }
    }

    fn push_patch(&mut self, patch: &Patch, surface: Surface) {
        for t in &patch.triangles {
            let [a, b, c] = t.map(|i| i as usize);
            let uv = [a, b, c].map(|i| [patch.uv[i][0] as f32, patch.uv[i][1] as f32]);
            self.push(
                Shape::Triangle {
                    v0: v3(&patch.vertices[a]),
                    v1: v3(&patch.vertices[b]),
                    v2: v3(&patch.vertices[c]),
                    uv,
                },
                surface,
            );
        }
    }

    /// Registers an annotated tomato whose primitive (labelled `Label::Tomato(track_id)`)
    /// was pushed with [`SceneBuilder::push`] (scenes built by hand, tests).
    pub fn push_tomato_record(&mut self, tomato: Tomato) {
        self.tomatoes.push(tomato);
    }

    /// Adds a plant. `main`: its tomatoes are annotated and labelled by track id, its
    /// organs labelled leaf / stem; otherwise everything is labelled background.
    pub fn push_plant(&mut self, plant: &Plant, main: bool) {
        let organ = |l: Label| if main { l } else { Label::BackgroundPlant };
        let mut seed = (plant.seed as u32).wrapping_mul(0x9E37_79B9);
        let mut next_seed = || {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            seed
        };
        let height = plant.stem_height().max(0.1) as f32;
        for s in &plant.stem {
            let age = 1.0 - (s.a.z as f32 / height).clamp(0.0, 1.0);
            let surf = Surface {
                material: Material::Stem { age },
                label: organ(Label::Stem),
                seed: next_seed(),
            };
            self.push_segments(std::slice::from_ref(s), surf);
        }
        for leaf in &plant.leaves {
            let stem_surf = Surface {
                material: Material::Stem {
                    age: leaf.age as f32,
                },
                label: organ(Label::Stem),
                seed: next_seed(),
            };
            self.push_segments(&leaf.axes, stem_surf);
            for blade in &leaf.leaflets {
                let s = next_seed();
                let tint = (s >> 8) as f32 / (1u32 << 24) as f32 * 2.0 - 1.0;
                let surf = Surface {
                    material: Material::Leaf {
                        age: leaf.age as f32,
                        tint,
                    },
                    label: organ(Label::Leaf),
                    seed: s,
                };
                self.push_patch(blade, surf);
            }
        }
        for truss in &plant.trusses {
            let stem_surf = Surface {
                material: Material::Stem { age: 0.3 },
                label: organ(Label::Stem),
                seed: next_seed(),
            };
            self.push_segments(&truss.axes, stem_surf);
            for calyx in &truss.calyces {
                let surf = Surface {
                    material: Material::Calyx,
                    label: organ(Label::Stem),
                    seed: next_seed(),
                };
                self.push_patch(calyx, surf);
            }
            for t in &truss.tomatoes {
                let s = next_seed();
                let tint = (s >> 8) as f32 / (1u32 << 24) as f32 * 2.0 - 1.0;
                let label = if main {
                    Label::Tomato(t.track_id)
                } else {
                    Label::BackgroundTomato
                };
                self.push(
                    Shape::Spheroid {
                        centre: v3(&t.centre),
                        radius: t.radius as f32,
                        flatten: t.flatten as f32,
                    },
                    Surface {
                        material: Material::Tomato {
                            ripeness: t.ripeness as f32,
                            tint,
                        },
                        label,
                        seed: s,
                    },
                );
                if main {
                    self.tomatoes.push(*t);
                }
            }
        }
    }

    /// Rockwool block under a stem base at `base` and the twine from its top to the wire.
    pub fn push_plant_scenery(&mut self, base: Point3<f64>, stem_top: Point3<f64>, seed: u32) {
        let surf = Surface {
            material: Material::Rockwool,
            label: Label::Scenery,
            seed,
        };
        let (h, top) = (0.05, base.z - 0.004);
        let lo = Point3::new(base.x - h, base.y - h, FLOOR_Z as f64);
        let hi = Point3::new(base.x + h, base.y + h, top);
        self.push_box(lo, hi, surf);
        let twine = Surface {
            material: Material::Twine,
            label: Label::Scenery,
            seed,
        };
        let wire = Point3::new(stem_top.x + 0.03, stem_top.y - 0.02, 3.6);
        self.push_segments(&[Segment::new(stem_top, wire, 0.0011)], twine);
    }

    /// An axis-aligned box as 12 triangles.
    pub fn push_box(&mut self, lo: Point3<f64>, hi: Point3<f64>, surface: Surface) {
        let c = |i: usize| {
            V3::new(
                if i & 1 == 0 { lo.x } else { hi.x } as f32,
                if i & 2 == 0 { lo.y } else { hi.y } as f32,
                if i & 4 == 0 { lo.z } else { hi.z } as f32,
            )
        };
        const FACES: [[usize; 4]; 6] = [
            [0, 1, 3, 2],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 3, 7, 6],
            [0, 2, 6, 4],
            [1, 3, 7, 5],
        ];
        for f in FACES {
            for tri in [[f[0], f[1], f[2]], [f[0], f[2], f[3]]] {
                self.push(
                    Shape::Triangle {
                        v0: c(tri[0]),
                        v1: c(tri[1]),
                        v2: c(tri[2]),
                        uv: [[0.0; 2]; 3],
                    },
                    surface,
                );
            }
        }
    }

    /// Builds the BVH. A tomato record without a primitive of its label is left out.
    pub fn build(self) -> Scene {
        let bvh = Bvh::build(&self.shapes);
        let (tomatoes, tomato_shape) = self
            .tomatoes
            .iter()
            .filter_map(|t| {
                let id = self
                    .surfaces
                    .iter()
                    .position(|s| s.label == Label::Tomato(t.track_id))?;
                Some((*t, id as u32))
            })
            .unzip();
        Scene {
            bvh,
            shapes: self.shapes,
            surfaces: self.surfaces,
            tomatoes,
            tomato_shape,
            floor: self.floor,
        }
    }
}

impl Scene {
    /// The greenhouse scene of `plant`: the plant at the origin with its rockwool and twine,
    /// `background` extra plants (seeded from the plant's seed) at 1.3-2.6 m from the stem,
    /// outside the camera cylinder, and the ground foil.
    pub fn greenhouse(plant: &Plant, params: &PlantParams, background: usize) -> Scene {
        let mut b = SceneBuilder::new().with_floor();
        b.push_plant(plant, true);
        let top = plant.stem.last().map_or(Point3::origin(), |s| s.b);
        b.push_plant_scenery(Point3::origin(), top, plant.seed as u32);
        for (k, iso) in background_placements(plant.seed, background)
            .iter()
            .enumerate()
        {
            let seed = plant
                .seed
                .wrapping_mul(0x5851_F42D_4C95_7F2D)
                .wrapping_add(k as u64 + 1);
            let other = Plant::generate(params, seed).transformed(iso);
            b.push_plant(&other, false);
            let top = other.stem.last().map_or(Point3::origin(), |s| s.b);
            b.push_plant_scenery(iso * Point3::origin(), top, seed as u32);
        }
        b.build()
    }

    /// Primitive id of the main-plant tomato `track_id`.
    pub fn tomato_primitive(&self, track_id: u32) -> Option<(usize, u32)> {
        self.tomatoes
            .iter()
            .position(|t| t.track_id == track_id)
            .map(|i| (i, self.tomato_shape[i]))
    }
}

/// Draws [`background_placements`] makes before it stops short of `n`: enough that every
/// count up to [`MAX_BACKGROUND_PLANTS`] fits for every seed tried (tested), so that only a
/// count the ring cannot hold runs out. It was 200, which stopped short silently at crowded
/// counts; a count that was fully placed then is placed in the same draws now (the same
/// scene, byte for byte).
const PLACEMENT_TRIES: usize = 20_000;

/// The most background plants a scene may have: 20 plants kept 0.75 m apart cover about
/// 55 % of the 1.3-2.6 m ring, about where random placement jams (asked for 25, as few as
/// 23 fit over 2,000 seeds), so larger counts would fit for some plants and not others.
/// The paper's scenes have 3 (the default).
pub const MAX_BACKGROUND_PLANTS: usize = 20;

/// Refuses `n` background plants around the plant of `seed` (its `Plant::seed`) when `n`
/// is above [`MAX_BACKGROUND_PLANTS`] or fewer than `n` fit: the reason, for the caller's
/// error naming its field. [`Scene::greenhouse`] places what fits, so a caller checks
/// first rather than render fewer plants than it was asked for.
pub fn check_background_plants(seed: u64, n: usize) -> Result<(), String> {
    if n > MAX_BACKGROUND_PLANTS {
        return Err(format!(
            "{n} is more than the {MAX_BACKGROUND_PLANTS} background plants that fit 0.75 m \
             apart in the 1.3-2.6 m ring around a plant"
        ));
    }
    let placed = background_placements(seed, n).len();
    if placed < n {
        return Err(format!(
            "only {placed} of {n} background plants fit 0.75 m apart in the 1.3-2.6 m ring \
             around the plant of seed {seed}"
        ));
    }
    Ok(())
}

/// Rigid placements of `n` background plants: azimuth uniform, distance 1.3-2.6 m from the
/// main stem, at least 0.75 m apart, random rotation about z. Fewer than `n` when they do
/// not fit within [`PLACEMENT_TRIES`] draws: callers refuse such a count (at most
/// [`MAX_BACKGROUND_PLANTS`] is asked for) rather than render fewer plants than set.
pub fn background_placements(seed: u64, n: usize) -> Vec<Isometry3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6267_706c_616e_7473);
    let mut placed: Vec<Vector3<f64>> = Vec::new();
    let mut out = Vec::new();
    let mut tries = 0;
    while out.len() < n && tries < PLACEMENT_TRIES {
        tries += 1;
        let a = rng.random::<f64>() * std::f64::consts::TAU;
        let d = 1.3 + 1.3 * rng.random::<f64>();
        let p = Vector3::new(d * a.cos(), d * a.sin(), 0.0);
        if placed.iter().any(|q| (q - p).norm() < 0.75) {
            continue;
        }
        placed.push(p);
        let rot = UnitQuaternion::from_axis_angle(
            &Vector3::z_axis(),
            rng.random::<f64>() * std::f64::consts::TAU,
        );
        out.push(Isometry3::from_parts(Translation3::from(p), rot));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every count up to the bound fits, for the plants of many seeds (the seeds
    /// `generate` gives its plants); a count the ring cannot hold is refused, not cut.
    #[test]
    fn every_count_up_to_the_bound_fits_and_more_is_refused() {
        for base in 0..100u64 {
            for p in 0..5 {
                let seed = motdetr_data::split::mix_seed(base, p);
                assert_eq!(
                    background_placements(seed, MAX_BACKGROUND_PLANTS).len(),
                    MAX_BACKGROUND_PLANTS,
                    "seed {seed}"
                );
                check_background_plants(seed, MAX_BACKGROUND_PLANTS).unwrap();
            }
        }
        let e = check_background_plants(1, MAX_BACKGROUND_PLANTS + 1).unwrap_err();
        assert!(e.contains("more than the 20"), "{e}");
        // Past the bound the ring is full: fewer are placed than asked for.
        assert!(background_placements(1, 60).len() < 60);
        // The placements are at least 0.75 m apart, in the ring.
        let pts: Vec<_> = background_placements(7, MAX_BACKGROUND_PLANTS)
            .iter()
            .map(|i| i.translation.vector)
            .collect();
        for (i, a) in pts.iter().enumerate() {
            assert!((1.3..=2.6).contains(&a.norm()));
            assert!(pts[..i].iter().all(|b| (a - b).norm() >= 0.75));
        }
    }
}
