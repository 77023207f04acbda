//! A whole plant: the L-system string interpreted by a turtle climbing the stem.
//!
//! Plant frame: stem base at the origin, z up, metres. The turtle walks the derived string
//! ([`crate::lsystem`]): an internode extends the stem (with a small random wobble, the stem
//! of a trained plant is never perfectly straight), a roll turns the heading by the
//! divergence angle, a leaf or truss is built at the current node. Every leaf is then scaled
//! about its insertion point if it reaches beyond the plant box; trusses fit themselves.
//! Tomatoes get plant-unique track ids `1..=n`, bottom truss first, stem side first.

use nalgebra::{Isometry3, Point3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::leaf::{Leaf, build_leaf};
use crate::lsystem::{Derivation, Module, derive};
use crate::organ::{Geometry, Segment};
use crate::params::PlantParams;
use crate::truss::{Obstacles, Tomato, Truss, build_truss};

/// A generated plant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plant {
    pub seed: u64,
    /// The derived L-system string.
    pub derivation: Derivation,
    /// Stem segments, base to top.
    pub stem: Vec<Segment>,
    pub leaves: Vec<Leaf>,
    /// Trusses, bottom to top.
    pub trusses: Vec<Truss>,
}

impl Plant {
    /// Generates the plant of `seed` (same seed and parameters -> identical plant).
    pub fn generate(params: &PlantParams, seed: u64) -> Plant {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let derivation = derive(params, &mut rng);
        let mut turtle_rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7475_7274_6c65);
        let height = derivation.stem_height().max(1e-3);
        let stem_radius = |z: f64| {
            params.stem_radius_base
                + (params.stem_radius_top - params.stem_radius_base) * (z / height).clamp(0.0, 1.0)
        };

        let mut pos = Point3::origin();
        let mut heading = turtle_rng.random::<f64>() * std::f64::consts::TAU;
        let mut wobble = Vector3::zeros();
        let mut stem = Vec::new();
        let mut leaves = Vec::new();
        let mut trusses: Vec<Truss> = Vec::new();
        let mut tomatoes: Vec<Tomato> = Vec::new();
        // Trusses are built after the whole stem exists, so they can avoid all of it.
        let mut pending_trusses = Vec::new();
        for m in &derivation.modules {
            match m {
                Module::Internode { length } => {
                    let step = Vector3::new(
                        (turtle_rng.random::<f64>() - 0.5) * 0.008,
                        (turtle_rng.random::<f64>() - 0.5) * 0.008,
                        0.0,
                    );
                    // Random walk pulled back towards the axis: |offset| stays within ~2 cm.
                    wobble = wobble * 0.8 + step;
                    let next = Point3::new(wobble.x, wobble.y, pos.z + length);
                    let r = 0.5 * (stem_radius(pos.z) + stem_radius(next.z));
                    stem.push(Segment::new(pos, next, r));
                    pos = next;
                }
                Module::Roll { angle } => heading += angle,
                Module::Leaf(t) => {
                    let age = 1.0 - (pos.z / height).clamp(0.0, 1.0);
                    let mut leaf = build_leaf(t, pos, stem_radius(pos.z), heading, age);
                    let s = leaf.fit_scale(&leaf.anchor.clone(), &params.bounds);
                    if s < 1.0 {
                        let a = leaf.anchor;
                        leaf.scale_about(&a, s);
                        leaf.fit_scale = s;
                    }
                    leaves.push(leaf);
                }
                Module::Truss(t) => pending_trusses.push((*t, pos, heading + t.azimuth_offset)),
                Module::Apex { .. } => {}
            }
        }
        // The growing tip.
        let tip = pos + Vector3::z() * 0.02;
        stem.push(Segment::new(pos, tip, params.stem_radius_top * 0.7));

        for (t, node, azimuth) in pending_trusses {
            let obstacles = Obstacles {
                stem: &stem,
                tomatoes: &tomatoes,
                bounds: &params.bounds,
            };
            let truss = build_truss(&t, node, stem_radius(node.z), azimuth, &obstacles);
            tomatoes.extend(truss.tomatoes.iter().copied());
            trusses.push(truss);
        }
        let mut id = 0;
        for truss in &mut trusses {
            for tomato in &mut truss.tomatoes {
                id += 1;
                tomato.track_id = id;
            }
        }
        Plant {
            seed,
            derivation,
            stem,
            leaves,
            trusses,
        }
    }

    /// All tomatoes, by track id.
    pub fn tomatoes(&self) -> impl Iterator<Item = &Tomato> {
        self.trusses.iter().flat_map(|t| t.tomatoes.iter())
    }

    pub fn num_tomatoes(&self) -> usize {
        self.trusses.iter().map(|t| t.tomatoes.len()).sum()
    }

    /// Height of the stem top (m).
    pub fn stem_height(&self) -> f64 {
        self.stem.last().map_or(0.0, |s| s.b.z)
    }

    /// The same plant moved rigidly (background plants of a scene).
    pub fn transformed(&self, iso: &Isometry3<f64>) -> Plant {
        let mut p = self.clone();
        for s in &mut p.stem {
            s.a = iso * s.a;
            s.b = iso * s.b;
        }
        for l in &mut p.leaves {
            l.transform(iso);
        }
        for t in &mut p.trusses {
            t.transform(iso);
        }
        p
    }

    /// Axis-aligned bounds `(min, max)` of every organ surface (m).
    pub fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        let mut add = |p: &Point3<f64>, h: [f64; 3]| {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k] - h[k]);
                hi[k] = hi[k].max(p[k] + h[k]);
            }
        };
        for s in &self.stem {
            add(&s.a, [s.radius; 3]);
            add(&s.b, [s.radius; 3]);
        }
        for l in &self.leaves {
            for (p, h) in l.extent_points() {
                add(&p, h);
            }
        }
        for t in &self.trusses {
            for (p, h) in t.extent_points() {
                add(&p, h);
            }
        }
        (lo, hi)
    }
}
