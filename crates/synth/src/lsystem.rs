//! The plant's architecture as a parametric, stochastic L-system.
//!
//! Alphabet (parameters in brackets):
//! * `A(k)`: the growing apex that will lay down phytomer `k`;
//! * `I(l)`: a stem internode of length `l`;
//! * `/(φ)`: roll the turtle about the stem by the divergence angle `φ` (phyllotaxis);
//! * `L(traits)`: a compound leaf at the current node;
//! * `T(traits)`: a truss at the current node.
//!
//! Axiom: `I(base) A(0)`. Productions (the young greenhouse tomato's sympodial pattern of
//! three leaves and one truss per phytomer; the paper's Data section):
//! * `A(k) -> I L / I L / I L T / A(k+1)` for `k < P`;
//! * `A(P) -> (I L_young /)^m` (the growing top: `m` young leaves, no truss yet).
//!
//! Every random trait is drawn when its module is produced, from one seeded generator, so the
//! derived string fully describes the plant and the interpretation ([`crate::plant`]) is
//! deterministic. A post-pass shortens all internodes proportionally when the stem would be
//! taller than `max_stem_height`.

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::params::PlantParams;

/// Random traits of one compound leaf.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LeafTraits {
    /// Phytomer index, 0 = lowest.
    pub phytomer: u32,
    /// A young leaf of the growing top (smaller, steeper).
    pub young: bool,
    /// Length along the rachis (m).
    pub length: f64,
    /// Relative leaflet width.
    pub width: f64,
    /// Petiole elevation at insertion (radians).
    pub angle: f64,
    /// Bend of the rachis from base to tip (radians).
    pub droop: f64,
    /// Pairs of major leaflets.
    pub pairs: u32,
    /// Seed of the leaf's own small variations (leaflet angles, serration, tint).
    pub seed: u64,
}

/// Random traits of one truss.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrussTraits {
    pub phytomer: u32,
    /// Number of tomatoes.
    pub fruits: u32,
    /// Mature fruit radius of this truss (m), before the growth factor of young trusses.
    pub radius: f64,
    /// Growth factor of the fruit (1 = full size; top trusses are still growing).
    pub growth: f64,
    /// Vertical / horizontal semi-axis ratio of its fruits.
    pub flatten: f64,
    /// Elevation of the truss axis (radians, negative = hanging).
    pub elevation: f64,
    /// Azimuth relative to the turtle's heading at its node (radians).
    pub azimuth_offset: f64,
    /// Ripeness of the fruit nearest the stem (0 green .. 1 red).
    pub ripeness: f64,
    pub seed: u64,
}

/// One module of the L-system string.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Module {
    Apex { phytomer: u32 },
    Internode { length: f64 },
    Roll { angle: f64 },
    Leaf(LeafTraits),
    Truss(TrussTraits),
}

/// The derived string and the number of phytomers drawn.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Derivation {
    pub modules: Vec<Module>,
    pub phytomers: u32,
}

impl Derivation {
    /// The organ sequence as letters: `L` leaf, `T` truss (the phytomer pattern is
    /// `(LLLT)^P L^m`).
    pub fn organ_pattern(&self) -> String {
        self.modules
            .iter()
            .filter_map(|m| match m {
                Module::Leaf(_) => Some('L'),
                Module::Truss(_) => Some('T'),
                _ => None,
            })
            .collect()
    }

    /// Stem height: the sum of the internodes (m).
    pub fn stem_height(&self) -> f64 {
        self.modules
            .iter()
            .map(|m| match m {
                Module::Internode { length } => *length,
                _ => 0.0,
            })
            .sum()
    }
}

/// Derives the plant string from the axiom until no apex is left.
pub fn derive(params: &PlantParams, rng: &mut impl Rng) -> Derivation {
    let phytomers = params.phytomers.sample(rng);
    let mut modules = vec![
        Module::Internode {
            length: params.base_height.sample(rng),
        },
        Module::Apex { phytomer: 0 },
    ];
    // Parallel rewriting; only the apex has productions, so each step rewrites one module.
    while modules.iter().any(|m| matches!(m, Module::Apex { .. })) {
        let mut next = Vec::with_capacity(modules.len() + 12);
        for m in modules {
            match m {
                Module::Apex { phytomer } => {
                    produce_apex(phytomer, phytomers, params, rng, &mut next)
                }
                other => next.push(other),
            }
        }
        modules = next;
    }
    // Growth constraint: shorten every internode alike if the stem is too tall.
    let height: f64 = modules
        .iter()
        .map(|m| {
            if let Module::Internode { length } = m {
                *length
            } else {
                0.0
            }
        })
        .sum();
    if height > params.max_stem_height {
        let s = params.max_stem_height / height;
        for m in &mut modules {
            if let Module::Internode { length } = m {
                *length *= s;
            }
        }
    }
    Derivation { modules, phytomers }
}

/// The productions of `A(k)`.
fn produce_apex(k: u32, total: u32, p: &PlantParams, rng: &mut impl Rng, out: &mut Vec<Module>) {
    use rand::RngExt;
    let deg = f64::to_radians;
    if k < total {
        for i in 0..3 {
            out.push(Module::Internode {
                length: p.internode.sample(rng),
            });
            out.push(Module::Leaf(sample_leaf(k, false, 0, p, rng)));
            if i == 2 {
                // Age from the top: the two highest trusses are still growing and green;
                // ripeness falls from the bottom truss (red) to the top (green).
                let from_top = total - 1 - k;
                let growth = match from_top {
                    0 => 0.45 + 0.15 * rng.random::<f64>(),
                    1 => 0.75 + 0.15 * rng.random::<f64>(),
                    _ => 1.0,
                };
                let rel = if total > 1 {
                    k as f64 / (total - 1) as f64
                } else {
                    0.0
                };
                let ripeness =
                    (1.1 - 1.25 * rel + 0.3 * (rng.random::<f64>() - 0.5)).clamp(0.0, 1.0);
                out.push(Module::Truss(TrussTraits {
                    phytomer: k,
                    fruits: p.truss_fruits.sample(rng),
                    radius: p.fruit_radius.sample(rng),
                    growth,
                    flatten: p.fruit_flatten.sample(rng),
                    elevation: deg(p.truss_elevation_deg.sample(rng)),
                    azimuth_offset: deg(p.truss_offset_deg.sample(rng)),
                    ripeness,
                    seed: rng.random::<u64>(),
                }));
            }
            out.push(Module::Roll {
                angle: deg(p.divergence_deg.sample(rng)),
            });
        }
        out.push(Module::Apex { phytomer: k + 1 });
    } else {
        let m = p.top_leaves.sample(rng);
        for j in 0..m {
            out.push(Module::Internode {
                length: p.internode.sample(rng) * (0.7 - 0.15 * j as f64),
            });
            out.push(Module::Leaf(sample_leaf(k, true, m - 1 - j, p, rng)));
            out.push(Module::Roll {
                angle: deg(p.divergence_deg.sample(rng)),
            });
        }
    }
}

/// The traits of one leaf of phytomer `k`; `top_rank` orders the young top leaves
/// (0 = the youngest, highest one).
fn sample_leaf(
    k: u32,
    young: bool,
    top_rank: u32,
    p: &PlantParams,
    rng: &mut impl Rng,
) -> LeafTraits {
    use rand::RngExt;
    let deg = f64::to_radians;
    let mut t = LeafTraits {
        phytomer: k,
        young,
        length: p.leaf_length.sample(rng),
        width: p.leaf_width.sample(rng),
        angle: deg(p.leaf_angle_deg.sample(rng)),
        droop: deg(p.leaf_droop_deg.sample(rng)),
        pairs: p.leaflet_pairs.sample(rng),
        seed: rng.random::<u64>(),
    };
    if young {
        // The growing top: the youngest leaves are short, steep and barely bent.
        let g = 0.35 + 0.2 * top_rank as f64;
        t.length *= g.min(1.0);
        t.angle = t.angle.max(deg(45.0)) + deg(15.0);
        t.droop *= 0.4;
        t.pairs = t.pairs.min(3);
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn pattern_is_three_leaves_then_a_truss() {
        for seed in 0..50 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let d = derive(&PlantParams::default(), &mut rng);
            let pat = d.organ_pattern();
            let body = "LLLT".repeat(d.phytomers as usize);
            assert!(pat.starts_with(&body), "{pat}");
            let top = &pat[body.len()..];
            assert!(
                top.chars().all(|c| c == 'L') && (1..=3).contains(&top.len()),
                "{pat}"
            );
            assert!(d.stem_height() <= PlantParams::default().max_stem_height + 1e-9);
        }
    }
}
