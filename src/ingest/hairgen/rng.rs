//! The generator's random numbers: SplitMix64, written out here on purpose.
//!
//! A generated file must be a pure function of its parameters and seed, today and
//! after any dependency update. A crate's generator (rand's `StdRng`, for one) is
//! documented as free to change its stream between versions, which would silently
//! change every generated file and every golden image made from one. SplitMix64
//! (Steele, Lea and Flood 2014, the seeder of `java.util.SplittableRandom`) is a
//! dozen lines, passes BigCrush, and its output is fixed by this code alone.
//!
//! Each strand gets its own stream, derived from `(seed, strand index)` by hashing,
//! so strands can be generated independently (in any order, on any thread) and
//! still come out bit for bit the same.

use crate::hash::{GOLDEN_GAMMA as GAMMA, mix64};

/// A SplitMix64 stream.
#[derive(Clone, Debug)]
pub(crate) struct Rng {
    state: u64,
}

impl Rng {
    /// The stream of strand `index` under `seed`. Hashing both (rather than adding
    /// them) keeps the streams of neighbouring seeds and indices unrelated.
    pub(crate) fn for_strand(seed: u64, index: u64) -> Rng {
        Rng { state: mix64(mix64(seed ^ 0x6861_6972_6765_6e00) ^ index.wrapping_mul(GAMMA)) }
    }

    pub(crate) fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GAMMA);
        mix64(self.state)
    }

    /// Uniform in [0, 1), 24 random bits (every value exactly representable in f32).
    pub(crate) fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
    }

    /// Uniform in [-1, 1).
    pub(crate) fn signed(&mut self) -> f32 {
        self.unit() * 2.0 - 1.0
    }

    /// Uniform in [0, 1) with 53 random bits, for lattice positions where f32 is too coarse.
    pub(crate) fn unit_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix64_matches_the_reference_stream() {
        // Reference values of SplitMix64 seeded with 0 (from the C reference code).
        let mut r = Rng { state: 0 };
        assert_eq!(r.next_u64(), 0xe220_a839_7b1d_cdaf);
        assert_eq!(r.next_u64(), 0x6e78_9e6a_a1b9_65f4);
        assert_eq!(r.next_u64(), 0x06c4_5d18_8009_454f);
    }

    #[test]
    fn unit_values_stay_in_range_and_strand_streams_differ() {
        let mut r = Rng::for_strand(7, 0);
        for _ in 0..10_000 {
            let u = r.unit();
            assert!((0.0..1.0).contains(&u));
            assert!((-1.0..1.0).contains(&r.signed()));
            assert!((0.0..1.0).contains(&r.unit_f64()));
        }
        let a = Rng::for_strand(7, 0).next_u64();
        assert_ne!(a, Rng::for_strand(7, 1).next_u64());
        assert_ne!(a, Rng::for_strand(8, 0).next_u64());
        assert_eq!(a, Rng::for_strand(7, 0).next_u64());
    }
}
