//! Train / val / test splits by plant, as the paper's Table 1.
//!
//! Test plants are never seen in training; train and val views come from the same pool of
//! plants (each pool plant gives a seeded random `val_fraction` of its views to val). The
//! split is stored per image (`split` field of the COCO image) and per plant in the
//! manifest, so one dataset folder holds all three splits.
//!
//! | paper | plants (train+val / test) | views train / val / test | val fraction |
//! |---|---|---|---|
//! | real | 4 / 1 | 3,570 / 630 / 1,200 | 630 / 4,200 = 0.15 |
//! | synthetic | 45 / 5 | 47,500 / 2,500 / 5,000 | 2,500 / 50,000 = 0.05 |

use crate::view::Split;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeSet;

/// The paper's synthetic val fraction (2,500 of 50,000 train/val views).
pub const SYNTHETIC_VAL_FRACTION: f64 = 0.05;
/// The paper's real val fraction (630 of 4,200 train/val views).
pub const REAL_VAL_FRACTION: f64 = 0.15;

/// A stable 64-bit FNV-1a hash: seeds derived from names must not change between Rust
/// versions (std's `DefaultHasher` may).
pub fn stable_hash(s: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in s.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// SplitMix64 finaliser: mixes seeds so nearby inputs give unrelated streams.
pub fn mix_seed(a: u64, b: u64) -> u64 {
    let mut z = a ^ b
        .wrapping_add(0x9e37_79b9_7f4a_7c15)
        .wrapping_add(a << 6)
        .wrapping_add(a >> 2);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Which plants are test plants and how many pool views go to val.
#[derive(Debug, Clone, PartialEq)]
pub struct SplitPlan {
    pub test_plants: BTreeSet<String>,
    pub val_fraction: f64,
    pub seed: u64,
}

impl SplitPlan {
    /// Picks `num_test` test plants out of `plants` at random (seeded).
    pub fn random(plants: &[String], num_test: usize, val_fraction: f64, seed: u64) -> Self {
        let mut sorted: Vec<String> = plants.to_vec();
        sorted.sort();
        sorted.dedup();
        let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(seed, 0x7e57));
        sorted.shuffle(&mut rng);
        let test_plants = sorted.into_iter().take(num_test).collect();
        Self {
            test_plants,
            val_fraction,
            seed,
        }
    }

    pub fn is_test_plant(&self, plant: &str) -> bool {
        self.test_plants.contains(plant)
    }

    /// The splits of the `num_views` views of `plant`, in view order: all `Test` for a test
    /// plant; otherwise `round(val_fraction * num_views)` views chosen at random (seeded by
    /// the plan's seed and the plant name) are `Val`, the rest `Train`.
    pub fn splits_for_plant(&self, plant: &str, num_views: usize) -> Vec<Split> {
        if self.is_test_plant(plant) {
            return vec![Split::Test; num_views];
        }
        let n_val = ((self.val_fraction.clamp(0.0, 1.0)) * num_views as f64).round() as usize;
        let mut idx: Vec<usize> = (0..num_views).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(mix_seed(self.seed, stable_hash(plant)));
        idx.shuffle(&mut rng);
        let mut out = vec![Split::Train; num_views];
        for &i in &idx[..n_val] {
            out[i] = Split::Val;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plants_are_disjoint_and_fractions_hold() {
        let plants: Vec<String> = (0..50).map(|i| format!("plant_{i:03}")).collect();
        let plan = SplitPlan::random(&plants, 5, SYNTHETIC_VAL_FRACTION, 1);
        assert_eq!(plan.test_plants.len(), 5);
        assert_eq!(
            plan,
            SplitPlan::random(&plants, 5, SYNTHETIC_VAL_FRACTION, 1)
        );
        let mut counts = [0usize; 3];
        for p in &plants {
            let s = plan.splits_for_plant(p, 1000);
            assert_eq!(s, plan.splits_for_plant(p, 1000));
            if plan.is_test_plant(p) {
                assert!(s.iter().all(|x| *x == Split::Test));
            } else {
                assert!(!s.contains(&Split::Test));
            }
            for x in s {
                counts[x as usize] += 1;
            }
        }
        assert_eq!(counts, [45 * 950, 45 * 50, 5000]);
    }

    #[test]
    fn stable_hash_is_fnv1a() {
        assert_eq!(stable_hash(""), 0xcbf29ce484222325);
        assert_eq!(stable_hash("a"), 0xaf63dc4c8601ec8c);
    }
}
