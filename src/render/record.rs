//! The blend record: one hair segment clipped to one tile, ready to draw.
//!
//! Produced by the project stage, ordered by the sort stage, consumed by the blend
//! stage. The sort key packs (tile, depth) into a `u64` whose numeric order is the
//! drawing order: tile ascending, then depth *descending* (back to front). Ties are
//! broken by `id`, the segment's stable identity (layer and point index in its
//! file), so the order within a pixel is total and never depends on threads, tile
//! size, budget or spills.
//!
//! A record is a fixed 72 bytes with a fixed little-endian encoding, so the
//! out-of-core sorter can spill it to disk and read back the same bits.

use glam::Vec2;

/// One segment in one tile.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Record {
    pub key: u64,
    pub id: u64,
    pub p0: Vec2,
    pub p1: Vec2,
    /// Reciprocal camera depths of the endpoints (interpolated linearly on screen).
    pub inv_z0: f32,
    pub inv_z1: f32,
    /// Half-widths in pixels; `h0`'s sign bit marks the first segment of a strand
    /// ([`Record::starts_strand`]: wide hair rounds its start, see
    /// [`crate::render::coverage`]), so the record stays 72 bytes.
    pub h0: f32,
    pub h1: f32,
    /// Shaded colours of the endpoints.
    pub c0: [f32; 3],
    pub c1: [f32; 3],
}

pub const RECORD_BYTES: usize = 72;

/// The sort key of a segment of average depth `depth` (> 0) in `tile`, for
/// drawing back to front (far first) or front to back.
#[inline]
pub fn sort_key(tile: u32, depth: f32, back_to_front: bool) -> u64 {
    // Positive floats order like their bits; inverting gives far-to-near.
    let bits = depth.max(0.0).to_bits();
    let depth_key = if back_to_front { !bits } else { bits };
    u64::from(tile) << 32 | u64::from(depth_key)
}

/// The tie-break of a segment id: ascending back to front, descending front to
/// back, so that both orders visit equal-depth segments in exactly reverse order.
#[inline]
pub fn tie_break(id: u64, back_to_front: bool) -> u64 {
    if back_to_front { id } else { !id }
}

/// The tile of a key.
#[inline]
pub fn key_tile(key: u64) -> u32 {
    (key >> 32) as u32
}

/// The stable id of a segment: its layer and the file index of its first point.
#[inline]
pub fn segment_id(layer: usize, first_point: u64) -> u64 {
    (layer as u64) << 48 | (first_point & ((1 << 48) - 1))
}

impl Record {
    /// The half-width at `p0` with the sign bit set when the segment starts its
    /// strand.
    #[inline]
    pub fn signed_h0(h0: f32, starts_strand: bool) -> f32 {
        if starts_strand { -h0.abs() } else { h0.abs() }
    }

    /// Whether the segment starts its strand.
    #[inline]
    pub fn starts_strand(&self) -> bool {
        self.h0.is_sign_negative()
    }

    /// The segment's footprint for coverage.
    #[inline]
    pub fn footprint(&self) -> crate::render::coverage::Footprint {
        let (p0, p1, h0, h1) = (self.p0, self.p1, self.h0.abs(), self.h1);
        crate::render::coverage::Footprint { p0, p1, h0, h1, first: self.starts_strand() }
    }

    /// The total drawing order: key, then id.
    #[inline]
    pub fn order(&self) -> (u64, u64) {
        (self.key, self.id)
    }

    pub fn encode(&self, out: &mut [u8; RECORD_BYTES]) {
        let mut at = 0;
        let mut put = |b: &[u8]| {
            out[at..at + b.len()].copy_from_slice(b);
            at += b.len();
        };
        put(&self.key.to_le_bytes());
        put(&self.id.to_le_bytes());
        for v in [self.p0.x, self.p0.y, self.p1.x, self.p1.y, self.inv_z0, self.inv_z1, self.h0, self.h1]
            .into_iter()
            .chain(self.c0)
            .chain(self.c1)
        {
            put(&v.to_le_bytes());
        }
    }

    pub fn decode(b: &[u8; RECORD_BYTES]) -> Record {
        let u64_at = |i: usize| u64::from_le_bytes(b[i..i + 8].try_into().expect("8 bytes"));
        let f = |k: usize| f32::from_le_bytes(b[16 + 4 * k..20 + 4 * k].try_into().expect("4 bytes"));
        Record {
            key: u64_at(0),
            id: u64_at(8),
            p0: Vec2::new(f(0), f(1)),
            p1: Vec2::new(f(2), f(3)),
            inv_z0: f(4),
            inv_z1: f(5),
            h0: f(6),
            h1: f(7),
            c0: [f(8), f(9), f(10)],
            c1: [f(11), f(12), f(13)],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_order_tiles_then_far_to_near() {
        assert!(sort_key(0, 5.0, true) < sort_key(0, 1.0, true));
        assert!(sort_key(0, 5.0, false) > sort_key(0, 1.0, false));
        assert!(sort_key(0, 1e-6, true) < sort_key(1, 1e6, true));
        assert_eq!(key_tile(sort_key(77, 3.0, false)), 77);
    }

    #[test]
    fn encoding_round_trips_bit_for_bit() {
        let r = Record {
            key: 0x0123_4567_89ab_cdef,
            id: segment_id(3, 12345),
            p0: Vec2::new(1.5, -2.25),
            p1: Vec2::new(1e6, f32::MIN_POSITIVE),
            inv_z0: 0.5,
            inv_z1: 0.25,
            h0: 0.1,
            h1: 0.2,
            c0: [1.0, 2.0, 3.0],
            c1: [4.0, 5.0, 6.0],
        };
        let mut b = [0u8; RECORD_BYTES];
        r.encode(&mut b);
        assert_eq!(Record::decode(&b), r);
    }
}
