//! The blend record: one hair segment in one tile, ready to draw, in 32 bytes.
//!
//! Produced by the project stage, ordered by the sort stage, consumed by the blend
//! stage. The sort key packs (tile, depth) into a `u64` whose numeric order is the
//! drawing order: tile ascending, then depth *descending* (back to front). Records
//! of equal keys are ordered by the rest of their bits ([`Record::order`]), so the
//! order within a pixel is total and never depends on threads, tile size, budget
//! or spills: two records that compare equal are the same bits and draw the same.
//!
//! Layout (fixed, little-endian on disk, so the out-of-core sorter spills and reads
//! back the same bits), with each quantization's bound:
//!
//! | bytes | field | encoding | error |
//! |---|---|---|---|
//! | 8 | key | tile `u32`, mean camera depth `f32` bits (inverted back to front) | exact |
//! | 8 | endpoints | `i16` × 4, 32nds of a pixel from the tile's origin | ≤ 1/64 px per axis |
//! | 4 | depth span | `z1 − z0`, `f32` (the ends are `mean ∓ span/2`) | ≤ 2 ulp of the depth |
//! | 4 | half-widths | `f16` × 2 (the first's sign: the strand starts here) | ≤ 2⁻¹¹ relative |
//! | 8 | end colours | RGB9E5 × 2 (9-bit mantissas, one shared exponent) | ≤ max channel / 512 |
//!
//! Positions are relative to the tile, so 16 bits hold them: the project stage cuts
//! a segment into pieces at most [`MAX_PIECE_PIXELS`] long and caps half-widths at
//! [`MAX_HALF_WIDTH`], and tiles are at most [`MAX_TILE_SIZE`] pixels, so every
//! stored coordinate lies within ±1024 pixels of its tile's origin. The grid of
//! 32nds is the image's (the origin is a whole pixel and the rounding is
//! `⌊x + ½⌋`), so the records of one segment in different tiles, or with different
//! tile sizes, decode to the same points. Colours round to nearest; the largest
//! channel of a colour above 65408 saturates (RGB9E5's range; shaded radiance of
//! a scene with lights of that brightness). 9f3e60c's record was 72 bytes (`f32`
//! everywhere and a 64-bit segment id for the tie-break): 2.25× the sort buffer,
//! the spill traffic and the blend stage's reads.

use crate::render::tiles::MAX_TILE_SIZE;
use glam::{Vec2, Vec3};
use half::f16;

/// One segment (or piece of one) in one tile: see the module doc for the layout.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Record {
    pub key: u64,
    /// `p0.x, p0.y, p1.x, p1.y` in 32nds of a pixel from the tile's origin.
    p: [i16; 4],
    /// `z1 − z0` (camera depths) as `f32` bits.
    dz: u32,
    /// `h0, h1` as `f16` bits; `h0`'s sign marks the first segment of a strand.
    h: [u16; 2],
    /// `c0, c1` in RGB9E5.
    c: [u32; 2],
}

pub const RECORD_BYTES: usize = 32;
const _: () = assert!(std::mem::size_of::<Record>() == RECORD_BYTES);

/// Subpixel steps of a stored position.
const STEPS_PER_PIXEL: f32 = 32.0;
/// The longest piece of a segment a record holds, in pixels.
pub const MAX_PIECE_PIXELS: f32 = 128.0;
/// The widest half-width a record holds, in pixels (a strand 960 pixels wide).
pub const MAX_HALF_WIDTH: f32 = 480.0;
// A record is binned to a tile its footprint passes within `h + 0.5` of (within
// half a diagonal of the tile's centre, [`crate::render::project`]), so its ends lie
// at most (1/√2 + 1/2)·tile + piece + h + 0.5 from the tile's origin: inside i16.
const _: () = assert!(
    (MAX_TILE_SIZE as f32 * 1.21 + MAX_PIECE_PIXELS + MAX_HALF_WIDTH + 0.5) * STEPS_PER_PIXEL < i16::MAX as f32
);

/// A record's place in the drawing order ([`Record::order`]): key, shape, colours.
pub type Order = (u64, u128, u64);

/// What a record draws, in raster space: the form the project stage builds and
/// the blend stage reads back.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Drawn {
    pub p0: Vec2,
    pub p1: Vec2,
    /// Reciprocal camera depths of the ends (interpolated linearly on screen).
    pub inv_z0: f32,
    pub inv_z1: f32,
    /// Half-widths in pixels.
    pub h0: f32,
    pub h1: f32,
    /// Shaded colours of the ends.
    pub c0: Vec3,
    pub c1: Vec3,
    /// The first segment of its strand (wide hair rounds its start, see
    /// [`crate::render::coverage`]).
    pub first: bool,
}

impl Drawn {
    /// The segment's footprint for coverage.
    #[inline]
    pub fn footprint(&self) -> crate::render::coverage::Footprint {
        crate::render::coverage::Footprint { p0: self.p0, p1: self.p1, h0: self.h0, h1: self.h1, first: self.first }
    }

    /// The mean camera depth of the ends: the sort key's depth.
    #[inline]
    pub fn depth(&self) -> f32 {
        0.5 * (1.0 / self.inv_z0 + 1.0 / self.inv_z1)
    }
}

/// The sort key of a segment of average depth `depth` (> 0) in `tile`, for
/// drawing back to front (far first) or front to back.
#[inline]
pub fn sort_key(tile: u32, depth: f32, back_to_front: bool) -> u64 {
    // Positive floats order like their bits; inverting gives far-to-near.
    let bits = depth.max(0.0).to_bits();
    let depth_key = if back_to_front { !bits } else { bits };
    u64::from(tile) << 32 | u64::from(depth_key)
}

/// The tile of a key.
#[inline]
pub fn key_tile(key: u64) -> u32 {
    (key >> 32) as u32
}

/// The depth of a key, and whether it orders back to front (a depth's sign bit is
/// clear, so an inverted depth has it set).
#[inline]
fn key_depth(key: u64) -> (f32, bool) {
    let bits = key as u32;
    let back_to_front = bits >> 31 == 1;
    (f32::from_bits(if back_to_front { !bits } else { bits }), back_to_front)
}

/// A segment's encoding apart from its tile: everything but the key's tile and the
/// positions, the same in every tile it is binned to, so made once per segment.
#[derive(Clone, Copy, Debug)]
pub struct Segment {
    p0: Vec2,
    p1: Vec2,
    depth: f32,
    dz: u32,
    h: [u16; 2],
    c: [u32; 2],
}

impl Segment {
    /// The tile-free part of `d`'s records.
    pub fn of(d: &Drawn) -> Segment {
        let (z0, z1) = (1.0 / d.inv_z0, 1.0 / d.inv_z1);
        let h = |v: f32, negative: bool| {
            let v = f16::from_f32(v.clamp(0.0, MAX_HALF_WIDTH)).to_bits();
            if negative { v | 0x8000 } else { v }
        };
        Segment {
            p0: d.p0,
            p1: d.p1,
            depth: 0.5 * (z0 + z1),
            dz: (z1 - z0).to_bits(),
            h: [h(d.h0, d.first), h(d.h1, false)],
            c: [rgb9e5(d.c0), rgb9e5(d.c1)],
        }
    }

    /// The segment's record in `tile`, whose top-left pixel is `origin`.
    #[inline]
    pub fn in_tile(&self, tile: u32, origin: Vec2, back_to_front: bool) -> Record {
        let q = |v: f32, o: f32| {
            let steps = ((v - o) * STEPS_PER_PIXEL + 0.5).floor();
            debug_assert!(steps.abs() < f32::from(i16::MAX), "{v} is {steps} steps from {o}");
            // Saturating: the bounds above keep every drawn point in range.
            steps as i16
        };
        let (p0, p1) = (self.p0, self.p1);
        Record {
            key: sort_key(tile, self.depth, back_to_front),
            p: [q(p0.x, origin.x), q(p0.y, origin.y), q(p1.x, origin.x), q(p1.y, origin.y)],
            dz: self.dz,
            h: self.h,
            c: self.c,
        }
    }
}

impl Record {
    /// The record of `d` in `tile`, whose top-left pixel is `origin`.
    pub fn new(tile: u32, origin: Vec2, d: &Drawn, back_to_front: bool) -> Record {
        Segment::of(d).in_tile(tile, origin, back_to_front)
    }

    /// What the record draws, for the tile whose top-left pixel is `origin`.
    #[inline]
    pub fn drawn(&self, origin: Vec2) -> Drawn {
        let (depth, _) = key_depth(self.key);
        let half_span = 0.5 * f32::from_bits(self.dz);
        let p = |i: usize| f32::from(self.p[i]) * (1.0 / STEPS_PER_PIXEL);
        let h = |bits: u16| f16::from_bits(bits & 0x7fff).to_f32();
        Drawn {
            p0: origin + Vec2::new(p(0), p(1)),
            p1: origin + Vec2::new(p(2), p(3)),
            inv_z0: 1.0 / (depth - half_span),
            inv_z1: 1.0 / (depth + half_span),
            h0: h(self.h[0]),
            h1: h(self.h[1]),
            c0: from_rgb9e5(self.c[0]),
            c1: from_rgb9e5(self.c[1]),
            first: self.h[0] & 0x8000 != 0,
        }
    }

    /// The total drawing order: the key, then the rest of the bits (positions with
    /// their sign bits flipped, so that they order as numbers and two records of one
    /// tile compare the same whatever the tile's origin), reversed front to back so
    /// that both orders visit equal keys in exactly reverse order.
    #[inline]
    pub fn order(&self) -> Order {
        let (_, back_to_front) = key_depth(self.key);
        let p = self.p.iter().fold(0u64, |a, &v| a << 16 | u64::from(v as u16 ^ 0x8000));
        let rest = u64::from(self.dz) << 32 | u64::from(self.h[0]) << 16 | u64::from(self.h[1]);
        let shape = u128::from(p) << 64 | u128::from(rest);
        let colours = u64::from(self.c[0]) << 32 | u64::from(self.c[1]);
        if back_to_front { (self.key, shape, colours) } else { (self.key, !shape, !colours) }
    }

    pub fn encode(&self, out: &mut [u8; RECORD_BYTES]) {
        out[0..8].copy_from_slice(&self.key.to_le_bytes());
        for (i, v) in self.p.iter().enumerate() {
            out[8 + 2 * i..10 + 2 * i].copy_from_slice(&v.to_le_bytes());
        }
        out[16..20].copy_from_slice(&self.dz.to_le_bytes());
        out[20..22].copy_from_slice(&self.h[0].to_le_bytes());
        out[22..24].copy_from_slice(&self.h[1].to_le_bytes());
        out[24..28].copy_from_slice(&self.c[0].to_le_bytes());
        out[28..32].copy_from_slice(&self.c[1].to_le_bytes());
    }

    pub fn decode(b: &[u8; RECORD_BYTES]) -> Record {
        let u16_at = |i: usize| u16::from_le_bytes([b[i], b[i + 1]]);
        let u32_at = |i: usize| u32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
        Record {
            key: u64::from_le_bytes(b[0..8].try_into().expect("8 bytes")),
            p: [0, 1, 2, 3].map(|i| u16_at(8 + 2 * i) as i16),
            dz: u32_at(16),
            h: [u16_at(20), u16_at(22)],
            c: [u32_at(24), u32_at(28)],
        }
    }
}

/// Mantissa bits and exponent bias of RGB9E5 (the shared-exponent format of
/// OpenGL's `EXT_texture_shared_exponent`).
const RGB9E5_MANTISSA: i32 = 9;
const RGB9E5_BIAS: i32 = 15;
/// The largest value RGB9E5 holds: 511/512 · 2¹⁶.
const RGB9E5_MAX: f32 = 65408.0;

/// `c` in RGB9E5, each channel rounded to nearest (negative and NaN channels are
/// 0, channels above [`RGB9E5_MAX`] saturate).
fn rgb9e5(c: Vec3) -> u32 {
    // `max` with a NaN returns the other operand, so a NaN channel becomes 0.
    let c = c.max(Vec3::ZERO).min(Vec3::splat(RGB9E5_MAX));
    let top = c.max_element();
    if !(top > 0.0) {
        return 0;
    }
    // The exponent of `top` (the value's binary exponent, exact from its bits).
    let e_top = ((top.to_bits() >> 23) as i32 - 127).max(-RGB9E5_BIAS - 1);
    let mut e = e_top + 1 + RGB9E5_BIAS;
    let step = |e: i32| 2f32.powi(e - RGB9E5_BIAS - RGB9E5_MANTISSA);
    if (top / step(e) + 0.5).floor() >= (1 << RGB9E5_MANTISSA) as f32 {
        e += 1;
    }
    let s = step(e);
    let m = |v: f32| ((v / s + 0.5).floor() as u32).min((1 << RGB9E5_MANTISSA) - 1);
    (e as u32) << 27 | m(c.z) << 18 | m(c.y) << 9 | m(c.x)
}

fn from_rgb9e5(v: u32) -> Vec3 {
    let s = 2f32.powi((v >> 27) as i32 - RGB9E5_BIAS - RGB9E5_MANTISSA);
    let m = |shift: u32| ((v >> shift) & 0x1ff) as f32 * s;
    Vec3::new(m(0), m(9), m(18))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn drawn() -> Drawn {
        Drawn {
            p0: Vec2::new(1000.37, 2049.9),
            p1: Vec2::new(1100.01, 2001.2),
            inv_z0: 1.0 / 0.75,
            inv_z1: 1.0 / 0.7501,
            h0: 0.035,
            h1: 0.0349,
            c0: Vec3::new(0.32, 0.2, 0.1),
            c1: Vec3::new(4.0, 0.001, 0.0),
            first: true,
        }
    }

    #[test]
    fn keys_order_tiles_then_far_to_near() {
        assert!(sort_key(0, 5.0, true) < sort_key(0, 1.0, true));
        assert!(sort_key(0, 5.0, false) > sort_key(0, 1.0, false));
        assert!(sort_key(0, 1e-6, true) < sort_key(1, 1e6, true));
        assert_eq!(key_tile(sort_key(77, 3.0, false)), 77);
        assert_eq!(key_depth(sort_key(5, 2.5, true)), (2.5, true));
        assert_eq!(key_depth(sort_key(5, 2.5, false)), (2.5, false));
    }

    #[test]
    fn encoding_round_trips_bit_for_bit() {
        let r = Record::new(3, Vec2::new(992.0, 2016.0), &drawn(), true);
        let mut b = [0u8; RECORD_BYTES];
        r.encode(&mut b);
        assert_eq!(Record::decode(&b), r);
    }

    #[test]
    fn every_quantization_stays_within_its_bound() {
        let d = drawn();
        let origin = Vec2::new(992.0, 2016.0);
        let got = Record::new(0, origin, &d, true).drawn(origin);
        for (a, b) in [(got.p0, d.p0), (got.p1, d.p1)] {
            assert!((a - b).abs().max_element() <= 1.0 / 64.0 + 1e-4, "{a} vs {b}");
        }
        for (a, b) in [(got.inv_z0, d.inv_z0), (got.inv_z1, d.inv_z1)] {
            assert!(((a - b) / b).abs() <= 4.0 * f32::EPSILON, "{a} vs {b}");
        }
        for (a, b) in [(got.h0, d.h0), (got.h1, d.h1)] {
            assert!(((a - b) / b).abs() <= 1.0 / 2048.0, "{a} vs {b}");
        }
        for (a, b) in [(got.c0, d.c0), (got.c1, d.c1)] {
            assert!((a - b).abs().max_element() <= b.max_element() / 512.0, "{a} vs {b}");
        }
        assert!(got.first && !Record::new(0, origin, &Drawn { first: false, ..d }, true).drawn(origin).first);
        assert!((got.depth() - d.depth()).abs() <= 2.0 * f32::EPSILON * d.depth());
    }

    #[test]
    fn a_segment_decodes_to_the_same_points_in_every_tile() {
        let d = drawn();
        let a = Record::new(0, Vec2::new(992.0, 2016.0), &d, true).drawn(Vec2::new(992.0, 2016.0));
        for origin in [Vec2::new(1024.0, 1984.0), Vec2::new(960.0, 2048.0), Vec2::new(1000.0, 2000.0)] {
            let b = Record::new(0, origin, &d, true).drawn(origin);
            assert_eq!((a.p0, a.p1), (b.p0, b.p1), "origin {origin}");
        }
        // Half-way points too: ⌊x + ½⌋ moves with the origin, `round` would not.
        let half = Drawn { p0: Vec2::new(100.0 - 1.0 / 64.0, 7.0), p1: Vec2::new(120.0, 9.0), ..d };
        let x = |o: f32| Record::new(0, Vec2::new(o, 0.0), &half, true).drawn(Vec2::new(o, 0.0)).p0.x;
        assert_eq!(x(96.0), x(128.0));
    }

    #[test]
    fn the_order_is_total_and_reverses_front_to_back() {
        let origin = Vec2::new(992.0, 2016.0);
        let a = Drawn { inv_z0: 1.0 / 0.75, inv_z1: 1.0 / 0.75, ..drawn() };
        let b = Drawn { p0: a.p0 + Vec2::new(0.5, 0.0), ..a };
        for back_to_front in [true, false] {
            let (ra, rb) = (Record::new(0, origin, &a, back_to_front), Record::new(0, origin, &b, back_to_front));
            assert_eq!(ra.key, rb.key);
            assert_ne!(ra.order(), rb.order());
            // Seen from another origin, the two compare the same way.
            let o2 = origin + Vec2::new(64.0, -32.0);
            let (sa, sb) = (Record::new(0, o2, &a, back_to_front), Record::new(0, o2, &b, back_to_front));
            assert_eq!(ra.order() < rb.order(), sa.order() < sb.order());
        }
        let f = |r: &Drawn, btf| Record::new(0, origin, r, btf).order();
        assert_eq!(f(&a, true) < f(&b, true), f(&a, false) > f(&b, false));
    }

    #[test]
    fn rgb9e5_rounds_to_nearest_and_saturates() {
        assert_eq!(from_rgb9e5(rgb9e5(Vec3::new(1.0, 0.5, 0.25))), Vec3::new(1.0, 0.5, 0.25));
        assert_eq!(from_rgb9e5(rgb9e5(Vec3::ZERO)), Vec3::ZERO);
        assert_eq!(from_rgb9e5(rgb9e5(Vec3::new(f32::NAN, -1.0, 1e9))), Vec3::new(0.0, 0.0, RGB9E5_MAX));
        for k in 1..2000 {
            let c = Vec3::new(k as f32 * 0.37, (k % 7) as f32 * 0.01, 1.0 / k as f32);
            let back = from_rgb9e5(rgb9e5(c));
            assert!((back - c).abs().max_element() <= c.max_element() / 512.0, "{c} → {back}");
        }
        // A value that rounds up to the next power of two moves the exponent.
        let c = Vec3::splat(1.0 - 1e-4);
        assert!((from_rgb9e5(rgb9e5(c)) - c).abs().max_element() <= 1.0 / 512.0);
    }
}
