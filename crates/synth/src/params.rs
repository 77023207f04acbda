//! The random organ traits of a plant and their ranges.
//!
//! The paper (Data section) names the traits that vary between plants: *leaf angle, leaf
//! length and width, internode length, number of tomatoes per truss and size of the tomatoes
//! in each truss*, on top of the fixed architecture of a young greenhouse tomato: a repeating
//! phytomer of three leaves and one truss. It gives no numbers; the ranges below are ours,
//! chosen from greenhouse truss-tomato morphology and so that the whole plant fits the
//! authors' synthetic normalisation limits ([`PlantBox::SYNTHETIC_LIMITS`]), which bound a
//! ~2.2 m tall plant whose organs reach at most ~0.34 m from the stem.
//! Every range is inclusive and sampled uniformly.

use serde::{Deserialize, Serialize};

/// An inclusive range `[lo, hi]` sampled uniformly.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Range {
    pub lo: f64,
    pub hi: f64,
}

impl Range {
    pub const fn new(lo: f64, hi: f64) -> Self {
        Self { lo, hi }
    }
    pub fn sample(&self, rng: &mut impl rand::Rng) -> f64 {
        use rand::RngExt;
        if self.hi <= self.lo {
            return self.lo;
        }
        self.lo + (self.hi - self.lo) * rng.random::<f64>()
    }
    pub fn contains(&self, v: f64) -> bool {
        v >= self.lo && v <= self.hi
    }
}

/// An inclusive integer range `[lo, hi]` sampled uniformly.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CountRange {
    pub lo: u32,
    pub hi: u32,
}

impl CountRange {
    pub const fn new(lo: u32, hi: u32) -> Self {
        Self { lo, hi }
    }
    pub fn sample(&self, rng: &mut impl rand::Rng) -> u32 {
        use rand::RngExt;
        if self.hi <= self.lo {
            return self.lo;
        }
        rng.random_range(self.lo..=self.hi)
    }
}

/// An axis-aligned box in the plant frame (stem base at the origin, z up, metres).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlantBox {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

impl PlantBox {
    /// The authors' synthetic point-cloud normalisation limits (reference notes): points
    /// outside them are zeroed by the network's pre-processing, so the plant must fit.
    pub const SYNTHETIC_LIMITS: PlantBox = PlantBox {
        min: [-0.33775, -0.34417, -0.09238],
        max: [0.34639, 0.35452, 2.26342],
    };

    /// The box shrunk by `m` metres on every side.
    pub fn shrunk(&self, m: f64) -> PlantBox {
        PlantBox {
            min: [self.min[0] + m, self.min[1] + m, self.min[2] + m],
            max: [self.max[0] - m, self.max[1] - m, self.max[2] - m],
        }
    }

    pub fn contains(&self, p: &[f64; 3]) -> bool {
        (0..3).all(|k| p[k] >= self.min[k] && p[k] <= self.max[k])
    }
}

/// Ranges of every random trait of the generator. `Default` is the documented preset
/// (`crates/synth/README.md` lists it next to the paper's wording).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlantParams {
    /// Number of phytomers (3 leaves + 1 truss each).
    pub phytomers: CountRange,
    /// Young leaves above the last truss (the growing top), not a full phytomer.
    pub top_leaves: CountRange,
    /// Bare stem below the first leaf (m): older leaves are removed by growers.
    pub base_height: Range,
    /// Internode length (m). Paper: "internode length".
    pub internode: Range,
    /// The stem is shortened proportionally when it would be taller than this (m).
    pub max_stem_height: f64,
    /// Stem radius at the base and at the top (m).
    pub stem_radius_base: f64,
    pub stem_radius_top: f64,
    /// Divergence angle between successive leaves (degrees; tomato is close to 137.5).
    pub divergence_deg: Range,
    /// Truss azimuth relative to the leaf below it (degrees): trusses grow roughly opposite.
    pub truss_offset_deg: Range,
    /// Petiole elevation above the horizontal at insertion (degrees). Paper: "leaf angle".
    pub leaf_angle_deg: Range,
    /// How much the rachis bends down from base to tip (degrees).
    pub leaf_droop_deg: Range,
    /// Leaf length, petiole base to terminal leaflet tip along the rachis (m).
    /// Paper: "leaf length". Leaves reaching beyond the limits are scaled down.
    pub leaf_length: Range,
    /// Relative leaflet width (1 = width / length 0.5). Paper: "leaf width".
    pub leaf_width: Range,
    /// Pairs of major lateral leaflets per leaf (plus one terminal leaflet).
    pub leaflet_pairs: CountRange,
    /// Tomatoes per truss. Paper: "number of tomatoes per truss".
    pub truss_fruits: CountRange,
    /// Mature tomato radius of a truss (m); fruits vary +-8 % around it and shrink slightly
    /// towards the truss tip. Paper: "size of the tomatoes in each truss".
    pub fruit_radius: Range,
    /// Vertical / horizontal semi-axis ratio of a tomato (1 = sphere).
    pub fruit_flatten: Range,
    /// Elevation of the truss axis (degrees, negative = hanging down).
    pub truss_elevation_deg: Range,
    /// The plant is fitted inside this box (organs scaled about their insertion point).
    pub bounds: PlantBox,
}

impl Default for PlantParams {
    fn default() -> Self {
        Self {
            phytomers: CountRange::new(6, 8),
            top_leaves: CountRange::new(1, 3),
            base_height: Range::new(0.12, 0.28),
            internode: Range::new(0.055, 0.090),
            max_stem_height: 2.05,
            stem_radius_base: 0.0105,
            stem_radius_top: 0.0055,
            divergence_deg: Range::new(125.0, 150.0),
            truss_offset_deg: Range::new(140.0, 220.0),
            leaf_angle_deg: Range::new(20.0, 60.0),
            leaf_droop_deg: Range::new(45.0, 95.0),
            leaf_length: Range::new(0.28, 0.42),
            leaf_width: Range::new(0.80, 1.25),
            leaflet_pairs: CountRange::new(3, 4),
            truss_fruits: CountRange::new(3, 8),
            fruit_radius: Range::new(0.021, 0.033),
            fruit_flatten: Range::new(0.84, 0.97),
            truss_elevation_deg: Range::new(-50.0, -20.0),
            bounds: PlantBox::SYNTHETIC_LIMITS.shrunk(0.005),
        }
    }
}
