//! A fast hasher for integer keys (object ids, packed id pairs).
//!
//! Hand-written: SipHash, std's default, costs several times more on the
//! millions of integer lookups of an evaluation, and one multiplication
//! (Fibonacci hashing) is all such keys need; a hashing crate for it is overkill.
//! Not DoS-resistant, which does not matter for ids read from a results file.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// Hashes a `u64` / `i64` key with one multiplication by 2^64 / golden ratio.
#[derive(Default, Clone, Copy)]
pub struct IdHasher(u64);

impl Hasher for IdHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(8) ^ b as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        }
    }
    fn write_u64(&mut self, key: u64) {
        self.0 = (self.0 ^ key).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
    fn write_i64(&mut self, key: i64) {
        self.write_u64(key as u64);
    }
}

/// A `HashMap` keyed by integers, hashed with [`IdHasher`].
pub type IdMap<K, V> = HashMap<K, V, BuildHasherDefault<IdHasher>>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maps_behave_like_maps() {
        let mut m: IdMap<i64, u32> = IdMap::default();
        for k in -500..500i64 {
            m.insert(k * 7919, k as u32);
        }
        assert_eq!(m.len(), 1000);
        assert_eq!(m[&(-3 * 7919)], (-3i64) as u32);
    }
}
