//! The crate's two hashes, one copy each: SplitMix64's finalizer ([`mix64`], for
//! reproducible per-item random numbers: generated strands, level of detail, the
//! reference's samples) and 64-bit FNV-1a ([`Fnv64`], for fingerprints of scenes and
//! the cache keys of converted hair files).
//!
//! Both are written out here rather than taken from a crate because their output is
//! part of what the project stores and compares: generated files, golden images,
//! fingerprints in EXR headers and cache file names must not change with a
//! dependency update, and each is a dozen lines. Neither is cryptographic.

use glam::{DMat4, DVec3, Vec3};

/// Golden-ratio increment of SplitMix64 (2^64 / phi, odd).
pub const GOLDEN_GAMMA: u64 = 0x9e37_79b9_7f4a_7c15;

/// SplitMix64's finalizer (Steele, Lea and Flood 2014): a bijective 64-bit mix with
/// full avalanche.
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// 64-bit FNV-1a.
#[derive(Clone, Copy, Debug)]
pub struct Fnv64(u64);

impl Default for Fnv64 {
    fn default() -> Self {
        Fnv64::new()
    }
}

impl Fnv64 {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;

    pub const fn new() -> Fnv64 {
        Fnv64(Self::OFFSET)
    }

    pub fn bytes(&mut self, bytes: &[u8]) -> &mut Self {
        for &b in bytes {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(Self::PRIME);
        }
        self
    }

    pub fn u64(&mut self, v: u64) -> &mut Self {
        self.bytes(&v.to_le_bytes())
    }

    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.bytes(&v.to_le_bytes())
    }

    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.u64(v.to_bits())
    }

    pub fn f32(&mut self, v: f32) -> &mut Self {
        self.u32(v.to_bits())
    }

    /// A length-prefixed string (so that `"ab" + "c"` and `"a" + "bc"` differ).
    pub fn str(&mut self, s: &str) -> &mut Self {
        self.u64(s.len() as u64).bytes(s.as_bytes())
    }

    pub fn dvec3(&mut self, v: DVec3) -> &mut Self {
        self.f64(v.x).f64(v.y).f64(v.z)
    }

    pub fn vec3(&mut self, v: Vec3) -> &mut Self {
        self.f32(v.x).f32(v.y).f32(v.z)
    }

    pub fn dmat4(&mut self, m: &DMat4) -> &mut Self {
        for v in m.to_cols_array() {
            self.f64(v);
        }
        self
    }

    pub fn finish(&self) -> u64 {
        self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a_matches_published_vectors() {
        assert_eq!(Fnv64::new().finish(), 0xcbf29ce484222325);
        assert_eq!(Fnv64::new().bytes(b"a").finish(), 0xaf63dc4c8601ec8c);
        assert_eq!(Fnv64::new().bytes(b"foobar").finish(), 0x85944171f73967e8);
    }

    #[test]
    fn mix64_matches_splitmix64_reference_outputs() {
        // SplitMix64 seeded with 0: the first outputs are mix64(k * gamma).
        assert_eq!(mix64(GOLDEN_GAMMA), 0xe220_a839_7b1d_cdaf);
        assert_eq!(mix64(GOLDEN_GAMMA.wrapping_mul(2)), 0x6e78_9e6a_a1b9_65f4);
    }
}
