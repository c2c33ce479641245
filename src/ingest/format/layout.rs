//! Byte layout of the segment file: header, chunk table entries, payload sections.
//!
//! All integers and floats are little-endian. `docs/format.md` is the same table in
//! prose; a change here changes the version.
//!
//! ```text
//! file    = header (128 B) · payloads · chunk table (chunk_count × 80 B)
//! payload = strand point counts u32×S · points u16×3×P · [radii u16×P] · [colours f32×3×S]
//! ```

use super::FormatError;
use crate::error::Place;
use crate::geom::Bounds;
use glam::Vec3;
use std::path::Path;

pub const MAGIC: [u8; 8] = *b"\x89HSF\r\n\x1a\n";
pub const VERSION: u32 = 1;
pub const HEADER_LEN: usize = 128;
pub const CHUNK_ENTRY_LEN: usize = 80;

/// Header flag: some chunk stores a radius per point.
pub const FLAG_RADIUS_PER_POINT: u32 = 1;
/// Header flag: some chunk stores a colour per strand.
pub const FLAG_COLOUR_PER_STRAND: u32 = 2;

/// Chunk layout bit: the payload holds a radius array.
pub const CHUNK_HAS_RADII: u8 = 1;
/// Chunk layout bit: the payload holds a colour array.
pub const CHUNK_HAS_COLOURS: u8 = 2;

/// A strand may hold at most this many points; it bounds a chunk's raw size.
pub const MAX_STRAND_POINTS: u32 = 1 << 22;
/// A chunk's raw payload may be at most this large (checked before decoding).
pub const MAX_CHUNK_RAW_BYTES: u32 = 1 << 30;

/// How a chunk's payload is stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Codec {
    Raw,
    /// zstd with the given level (the level is not stored; decoding ignores it).
    Zstd(i32),
}

impl Codec {
    fn tag(self) -> u8 {
        match self {
            Codec::Raw => 0,
            Codec::Zstd(_) => 1,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Codec::Raw => "raw",
            Codec::Zstd(_) => "zstd",
        }
    }
}

/// The file header.
#[derive(Clone, Debug, PartialEq)]
pub struct Header {
    pub version: u32,
    pub flags: u32,
    pub strand_count: u64,
    pub point_count: u64,
    pub segment_count: u64,
    pub chunk_count: u32,
    pub max_chunk_points: u32,
    pub bounds: Bounds,
    pub min_radius: f32,
    pub max_radius: f32,
    pub default_colour: [f32; 3],
    pub chunk_table_offset: u64,
    pub chunk_table_crc: u32,
}

/// One chunk table entry.
#[derive(Clone, Debug, PartialEq)]
pub struct ChunkEntry {
    pub first_strand: u64,
    pub first_point: u64,
    pub strand_count: u32,
    pub point_count: u32,
    pub bounds: Bounds,
    pub min_radius: f32,
    pub max_radius: f32,
    pub offset: u64,
    pub stored_size: u32,
    pub raw_size: u32,
    pub codec: Codec,
    pub layout: u8,
    pub crc: u32,
}

impl ChunkEntry {
    pub fn segment_count(&self) -> u32 {
        self.point_count - self.strand_count
    }
    pub fn has_radii(&self) -> bool {
        self.layout & CHUNK_HAS_RADII != 0
    }
    pub fn has_colours(&self) -> bool {
        self.layout & CHUNK_HAS_COLOURS != 0
    }
}

/// Byte offsets of the payload sections of a chunk, derived from its counts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PayloadLayout {
    pub points: usize,
    pub radii: usize,
    pub colours: usize,
    pub total: usize,
}

impl PayloadLayout {
    /// The layout of a payload with these counts and layout bits, or `None` if it
    /// would not fit in `u32` (which the table stores).
    pub fn new(strands: u32, points: u32, layout: u8) -> Option<PayloadLayout> {
        let (s, p) = (u64::from(strands), u64::from(points));
        let points_at = 4 * s;
        let radii_at = points_at + 6 * p;
        let colours_at = radii_at + if layout & CHUNK_HAS_RADII != 0 { 2 * p } else { 0 };
        let total = colours_at + if layout & CHUNK_HAS_COLOURS != 0 { 12 * s } else { 0 };
        if total > u64::from(MAX_CHUNK_RAW_BYTES) {
            return None;
        }
        Some(PayloadLayout {
            points: points_at as usize,
            radii: radii_at as usize,
            colours: colours_at as usize,
            total: total as usize,
        })
    }
}

/// Little-endian field writer over a fixed buffer.
struct Put<'a> {
    buf: &'a mut [u8],
    at: usize,
}

impl Put<'_> {
    fn bytes(&mut self, b: &[u8]) {
        self.buf[self.at..self.at + b.len()].copy_from_slice(b);
        self.at += b.len();
    }
    fn u8(&mut self, v: u8) {
        self.bytes(&[v]);
    }
    fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }
    fn f32(&mut self, v: f32) {
        self.bytes(&v.to_le_bytes());
    }
    fn vec3(&mut self, v: Vec3) {
        for c in v.to_array() {
            self.f32(c);
        }
    }
}

/// Little-endian field reader over a slice whose length was checked by the caller.
struct Get<'a> {
    buf: &'a [u8],
    at: usize,
}

impl Get<'_> {
    fn array<const N: usize>(&mut self) -> [u8; N] {
        let out: [u8; N] = self.buf[self.at..self.at + N].try_into().expect("length checked by caller");
        self.at += N;
        out
    }
    fn u8(&mut self) -> u8 {
        self.array::<1>()[0]
    }
    fn u16(&mut self) -> u16 {
        u16::from_le_bytes(self.array())
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.array())
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.array())
    }
    fn f32(&mut self) -> f32 {
        f32::from_le_bytes(self.array())
    }
    fn vec3(&mut self) -> Vec3 {
        Vec3::new(self.f32(), self.f32(), self.f32())
    }
}

impl Header {
    pub fn encode(&self) -> [u8; HEADER_LEN] {
        let mut buf = [0u8; HEADER_LEN];
        let mut put = Put { buf: &mut buf, at: 0 };
        put.bytes(&MAGIC);
        put.u32(self.version);
        put.u32(self.flags);
        put.u64(self.strand_count);
        put.u64(self.point_count);
        put.u64(self.segment_count);
        put.u32(self.chunk_count);
        put.u32(self.max_chunk_points);
        put.vec3(self.bounds.min);
        put.vec3(self.bounds.max);
        put.f32(self.min_radius);
        put.f32(self.max_radius);
        for c in self.default_colour {
            put.f32(c);
        }
        put.u64(self.chunk_table_offset);
        put.u32(self.chunk_table_crc);
        let crc = crc32fast::hash(&buf[..HEADER_LEN - 4]);
        buf[HEADER_LEN - 4..].copy_from_slice(&crc.to_le_bytes());
        buf
    }

    /// Decodes and checks the header against the file length.
    pub fn decode(path: &Path, file: &[u8]) -> Result<Header, FormatError> {
        let bad = |at: u64, what: &str| FormatError::invalid(path, Place::Byte(at), what);
        if file.len() < HEADER_LEN {
            return Err(FormatError::invalid(
                path,
                Place::Whole,
                format!("{} bytes is shorter than the {HEADER_LEN}-byte header", file.len()),
            ));
        }
        if file[..8] != MAGIC {
            return Err(bad(0, "wrong magic (not a hair segment file)"));
        }
        let mut get = Get { buf: &file[..HEADER_LEN], at: 8 };
        let version = get.u32();
        if version != VERSION {
            return Err(FormatError::Unsupported {
                path: path.to_path_buf(),
                place: Place::Byte(8),
                what: format!("version {version} (this build reads version {VERSION})"),
            });
        }
        let stored_crc = u32::from_le_bytes(file[HEADER_LEN - 4..HEADER_LEN].try_into().unwrap());
        if crc32fast::hash(&file[..HEADER_LEN - 4]) != stored_crc {
            return Err(bad(HEADER_LEN as u64 - 4, "header checksum mismatch"));
        }
        let header = Header {
            version,
            flags: get.u32(),
            strand_count: get.u64(),
            point_count: get.u64(),
            segment_count: get.u64(),
            chunk_count: get.u32(),
            max_chunk_points: get.u32(),
            bounds: Bounds::new(get.vec3(), get.vec3()),
            min_radius: get.f32(),
            max_radius: get.f32(),
            default_colour: [get.f32(), get.f32(), get.f32()],
            chunk_table_offset: get.u64(),
            chunk_table_crc: get.u32(),
        };
        header.check(path, file.len() as u64)?;
        Ok(header)
    }

    fn check(&self, path: &Path, file_len: u64) -> Result<(), FormatError> {
        let bad = |at: u64, what: String| FormatError::invalid(path, Place::Byte(at), what);
        if self.point_count.checked_sub(self.strand_count) != Some(self.segment_count) {
            return Err(bad(
                16,
                format!(
                    "counts disagree: {} points - {} strands != {} segments",
                    self.point_count, self.strand_count, self.segment_count
                ),
            ));
        }
        if self.strand_count.checked_mul(2).is_none_or(|p| p > self.point_count) {
            return Err(bad(16, "fewer than two points per strand".into()));
        }
        let table_len = u64::from(self.chunk_count) * CHUNK_ENTRY_LEN as u64;
        let table_end = self.chunk_table_offset.checked_add(table_len);
        if self.chunk_table_offset < HEADER_LEN as u64 || table_end != Some(file_len) {
            return Err(bad(
                92,
                format!(
                    "chunk table of {} entries at offset {} does not end the {file_len}-byte file",
                    self.chunk_count, self.chunk_table_offset
                ),
            ));
        }
        // Each point takes at least 6 payload bytes, each strand 4: the counts must fit.
        let payload_room = self.chunk_table_offset - HEADER_LEN as u64;
        let min_bytes = self.point_count.checked_mul(6).and_then(|b| b.checked_add(4 * self.strand_count));
        if min_bytes.is_none_or(|b| b > payload_room.saturating_mul(1 << 16)) {
            return Err(bad(24, format!("{} points cannot fit in {payload_room} payload bytes", self.point_count)));
        }
        if self.point_count > 0 && !bounds_ok(&self.bounds) {
            return Err(bad(48, "bounds are not finite or min > max".into()));
        }
        if !(radius_ok(self.min_radius) && radius_ok(self.max_radius) && self.min_radius <= self.max_radius) {
            return Err(bad(72, format!("radius range {}..{} is invalid", self.min_radius, self.max_radius)));
        }
        if !self.default_colour.iter().all(|c| c.is_finite()) {
            return Err(bad(80, "default colour is not finite".into()));
        }
        Ok(())
    }
}

pub(crate) fn bounds_ok(b: &Bounds) -> bool {
    b.min.is_finite() && b.max.is_finite() && b.min.cmple(b.max).all()
}

fn radius_ok(r: f32) -> bool {
    r.is_finite() && r >= 0.0
}

impl ChunkEntry {
    pub fn encode(&self, out: &mut [u8]) {
        let mut put = Put { buf: out, at: 0 };
        put.u64(self.first_strand);
        put.u64(self.first_point);
        put.u32(self.strand_count);
        put.u32(self.point_count);
        put.vec3(self.bounds.min);
        put.vec3(self.bounds.max);
        put.f32(self.min_radius);
        put.f32(self.max_radius);
        put.u64(self.offset);
        put.u32(self.stored_size);
        put.u32(self.raw_size);
        put.u8(self.codec.tag());
        put.u8(self.layout);
        put.bytes(&[0, 0]);
        put.u32(self.crc);
    }

    /// Decodes entry `index` from its 80 bytes and checks it against the file and
    /// the running strand and point totals of the entries before it.
    pub fn decode(
        path: &Path,
        index: u32,
        bytes: &[u8],
        header: &Header,
        next_strand: u64,
        next_point: u64,
    ) -> Result<ChunkEntry, FormatError> {
        let mut get = Get { buf: bytes, at: 0 };
        let first_strand = get.u64();
        let first_point = get.u64();
        let strand_count = get.u32();
        let point_count = get.u32();
        let bounds = Bounds::new(get.vec3(), get.vec3());
        let min_radius = get.f32();
        let max_radius = get.f32();
        let offset = get.u64();
        let stored_size = get.u32();
        let raw_size = get.u32();
        let codec_tag = get.u8();
        let layout = get.u8();
        let _reserved = get.u16();
        let crc = get.u32();
        let bad = |what: String| FormatError::invalid(path, Place::Chunk(index), what);
        let codec = match codec_tag {
            0 => Codec::Raw,
            1 => Codec::Zstd(0),
            t => {
                return Err(FormatError::Unsupported {
                    path: path.to_path_buf(),
                    place: Place::Chunk(index),
                    what: format!("codec {t}"),
                });
            }
        };
        if layout & !(CHUNK_HAS_RADII | CHUNK_HAS_COLOURS) != 0 {
            return Err(bad(format!("unknown layout bits {layout:#x}")));
        }
        if first_strand != next_strand || first_point != next_point {
            return Err(bad(format!(
                "starts at strand {first_strand}, point {first_point}; expected strand {next_strand}, point {next_point}"
            )));
        }
        if strand_count == 0 || u64::from(strand_count) * 2 > u64::from(point_count) {
            return Err(bad(format!("{strand_count} strands with {point_count} points")));
        }
        if first_strand + u64::from(strand_count) > header.strand_count
            || first_point + u64::from(point_count) > header.point_count
        {
            return Err(bad("runs past the header's strand or point count".into()));
        }
        if !bounds_ok(&bounds) {
            return Err(bad("bounds are not finite or min > max".into()));
        }
        if !(radius_ok(min_radius) && radius_ok(max_radius) && min_radius <= max_radius) {
            return Err(bad(format!("radius range {min_radius}..{max_radius} is invalid")));
        }
        let expected = PayloadLayout::new(strand_count, point_count, layout)
            .ok_or_else(|| bad("payload would exceed the chunk size limit".into()))?;
        if raw_size as usize != expected.total {
            return Err(bad(format!("raw size {raw_size} does not match its counts ({} bytes)", expected.total)));
        }
        if codec == Codec::Raw && stored_size != raw_size {
            return Err(bad(format!("raw chunk stores {stored_size} bytes, expected {raw_size}")));
        }
        let end = offset.checked_add(u64::from(stored_size));
        if offset < HEADER_LEN as u64 || end.is_none_or(|e| e > header.chunk_table_offset) {
            return Err(bad(format!("payload at {offset}+{stored_size} lies outside the payload area")));
        }
        Ok(ChunkEntry {
            first_strand,
            first_point,
            strand_count,
            point_count,
            bounds,
            min_radius,
            max_radius,
            offset,
            stored_size,
            raw_size,
            codec,
            layout,
            crc,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn payload_layout_sections_follow_each_other() {
        let l = PayloadLayout::new(2, 10, CHUNK_HAS_RADII | CHUNK_HAS_COLOURS).unwrap();
        assert_eq!((l.points, l.radii, l.colours, l.total), (8, 68, 88, 112));
        let bare = PayloadLayout::new(2, 10, 0).unwrap();
        assert_eq!(bare.total, 68);
        assert!(PayloadLayout::new(u32::MAX, u32::MAX, 3).is_none());
    }
}
