//! Reading segment files through a memory map.
//!
//! [`SegmentFile::open`] maps the file and validates the header and the whole chunk
//! table before anything else looks at them; both are decoded into owned memory
//! then, and nothing reads them from the map again. [`SegmentFile::chunk`] gives a
//! [`ChunkData`] view: for a raw chunk the view points into the map (no copy); a
//! zstd chunk is decoded into a buffer the caller owns and reuses across chunks.
//! Structure (strand counts) is checked on every access, and the checked strand
//! lengths are the ones the view uses (copied out, never read twice from the file).
//! Checksums: [`SegmentFile::chunk_checked`] verifies a chunk the first time this
//! open file is asked for it (one bit per chunk, set atomically, so threads and
//! passes share one check per chunk); [`SegmentFile::verify`] and
//! [`SegmentFile::chunk_verified`] check every time.

use super::FormatError;
use super::layout::{CHUNK_ENTRY_LEN, ChunkEntry, Codec, Header, PayloadLayout};
use super::quantize;
use crate::error::Place;
use crate::files::mmap::MappedFile;
use glam::Vec3;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

enum Source {
    Mapped(MappedFile),
    Owned(Vec<u8>),
}

/// An open, validated segment file.
pub struct SegmentFile {
    source: Source,
    path: PathBuf,
    header: Header,
    chunks: Vec<ChunkEntry>,
    /// One bit per chunk: its payload checksum matched (see [`SegmentFile::chunk_checked`]).
    verified: Box<[AtomicU64]>,
    /// The mapped file as opened (`None` in memory): see [`SegmentFile::check_unchanged`].
    stamp: Option<crate::files::mmap::FileStamp>,
    /// Stored bytes [`SegmentFile::chunk_checked`] hashed, and the nanoseconds it took.
    checked_bytes: AtomicU64,
    checked_nanos: AtomicU64,
}

/// What [`SegmentFile::verify`] checked.
#[derive(Clone, Debug, PartialEq)]
pub struct VerifyReport {
    pub chunks: u32,
    pub strands: u64,
    pub points: u64,
    pub stored_bytes: u64,
}

impl SegmentFile {
    /// Maps and validates the file at `path`.
    pub fn open(path: &Path) -> Result<SegmentFile, FormatError> {
        let stamp = crate::files::mmap::FileStamp::of(path).map_err(|e| FormatError::io(path, e))?;
        let map = MappedFile::open(path).map_err(|e| FormatError::io(path, e))?;
        Ok(SegmentFile { stamp: Some(stamp), ..Self::parse(Source::Mapped(map), path)? })
    }

    /// An error if the mapped file changed (rewritten, truncated or replaced) since
    /// it was opened: checked before every chunk is read, and by the renderer after
    /// its last read, so a render that succeeds read one version of the file.
    pub fn check_unchanged(&self) -> Result<(), FormatError> {
        match &self.stamp {
            Some(s) if !s.still(&self.path) => Err(FormatError::Changed { path: self.path.clone() }),
            _ => Ok(()),
        }
    }

    /// Validates a segment file held in memory; `name` is used in errors.
    pub fn from_bytes(bytes: Vec<u8>, name: &str) -> Result<SegmentFile, FormatError> {
        Self::parse(Source::Owned(bytes), Path::new(name))
    }

    fn parse(source: Source, path: &Path) -> Result<SegmentFile, FormatError> {
        let bytes = match &source {
            Source::Mapped(m) => m.bytes(),
            Source::Owned(v) => v.as_slice(),
        };
        let header = Header::decode(path, bytes)?;
        // The header check guarantees the table lies exactly at the end of the file,
        // so this allocation is bounded by the file's length.
        let table = &bytes[header.chunk_table_offset as usize..];
        if crc32fast::hash(table) != header.chunk_table_crc {
            return Err(FormatError::invalid(
                path,
                Place::Byte(header.chunk_table_offset),
                "chunk table checksum mismatch",
            ));
        }
        let mut chunks = Vec::with_capacity(header.chunk_count as usize);
        let (mut next_strand, mut next_point) = (0u64, 0u64);
        for (i, entry) in table.chunks_exact(CHUNK_ENTRY_LEN).enumerate() {
            let chunk = ChunkEntry::decode(path, i as u32, entry, &header, next_strand, next_point)?;
            next_strand += u64::from(chunk.strand_count);
            next_point += u64::from(chunk.point_count);
            chunks.push(chunk);
        }
        if next_strand != header.strand_count || next_point != header.point_count {
            return Err(FormatError::invalid(
                path,
                Place::Byte(16),
                format!(
                    "header counts {} strands and {} points, chunks hold {next_strand} and {next_point}",
                    header.strand_count, header.point_count
                ),
            ));
        }
        let verified = (0..chunks.len().div_ceil(64)).map(|_| AtomicU64::new(0)).collect();
        Ok(SegmentFile {
            source,
            path: path.to_path_buf(),
            header,
            chunks,
            verified,
            stamp: None,
            checked_bytes: AtomicU64::new(0),
            checked_nanos: AtomicU64::new(0),
        })
    }

    pub fn header(&self) -> &Header {
        &self.header
    }

    pub fn chunks(&self) -> &[ChunkEntry] {
        &self.chunks
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The bytes this file holds in memory: all of them when it was made in memory
    /// ([`SegmentFile::from_bytes`], e.g. generated hair), none when it is mapped
    /// (its pages are the file's, read from disk as needed).
    pub fn resident_bytes(&self) -> u64 {
        match &self.source {
            Source::Mapped(_) => 0,
            Source::Owned(v) => v.len() as u64,
        }
    }

    /// The whole file's bytes (through the map).
    pub fn bytes(&self) -> &[u8] {
        match &self.source {
            Source::Mapped(m) => m.bytes(),
            Source::Owned(v) => v,
        }
    }

    /// The stored (possibly compressed) payload of chunk `index`.
    pub fn stored_payload(&self, index: usize) -> &[u8] {
        let c = &self.chunks[index];
        &self.bytes()[c.offset as usize..(c.offset + u64::from(c.stored_size)) as usize]
    }

    /// A view of chunk `index`; zstd chunks are decoded into `scratch`.
    pub fn chunk<'a>(&'a self, index: usize, scratch: &'a mut Vec<u8>) -> Result<ChunkData<'a>, FormatError> {
        self.check_unchanged()?;
        let entry = &self.chunks[index];
        let stored = self.stored_payload(index);
        let raw: &[u8] = match entry.codec {
            Codec::Raw => stored,
            Codec::Zstd(_) => {
                scratch.clear();
                scratch.reserve(entry.raw_size as usize);
                let mut decoder = zstd::bulk::Decompressor::new().map_err(|e| FormatError::io(&self.path, e))?;
                decoder.decompress_to_buffer(stored, scratch).map_err(|e| {
                    FormatError::invalid(
                        &self.path,
                        Place::Chunk(index as u32),
                        format!("zstd payload does not decode: {e}"),
                    )
                })?;
                if scratch.len() != entry.raw_size as usize {
                    return Err(FormatError::invalid(
                        &self.path,
                        Place::Chunk(index as u32),
                        format!("zstd payload decodes to {} bytes, expected {}", scratch.len(), entry.raw_size),
                    ));
                }
                scratch
            }
        };
        ChunkData::new(&self.path, index as u32, entry, raw)
    }

    /// Like [`chunk`](Self::chunk), after checking the payload checksum.
    pub fn chunk_verified<'a>(&'a self, index: usize, scratch: &'a mut Vec<u8>) -> Result<ChunkData<'a>, FormatError> {
        self.check_crc(index)?;
        self.chunk(index, scratch)
    }

    /// Like [`chunk`](Self::chunk), after checking the payload checksum the first
    /// time this open file reads chunk `index` (the renderer's read: later passes
    /// and other threads find the chunk's bit set and skip the check). A mismatch
    /// is an error naming the file and the chunk, every time it is read.
    pub fn chunk_checked<'a>(&'a self, index: usize, scratch: &'a mut Vec<u8>) -> Result<ChunkData<'a>, FormatError> {
        let (word, bit) = (&self.verified[index / 64], 1u64 << (index % 64));
        // Relaxed: the bit publishes no data, it only skips a repeated check (two
        // threads racing on a new chunk both check it, which is harmless).
        if word.load(Ordering::Relaxed) & bit == 0 {
            let start = std::time::Instant::now();
            self.check_crc(index)?;
            word.fetch_or(bit, Ordering::Relaxed);
            self.checked_bytes.fetch_add(u64::from(self.chunks[index].stored_size), Ordering::Relaxed);
            self.checked_nanos.fetch_add(start.elapsed().as_nanos() as u64, Ordering::Relaxed);
        }
        self.chunk(index, scratch)
    }

    /// Whether chunk `index`'s checksum was verified by [`chunk_checked`](Self::chunk_checked).
    pub fn is_checked(&self, index: usize) -> bool {
        self.verified[index / 64].load(Ordering::Relaxed) & (1u64 << (index % 64)) != 0
    }

    /// Forgets which chunks [`chunk_checked`](Self::chunk_checked) verified (and its
    /// [`checked_work`](Self::checked_work)), so the next reads check again: for
    /// benchmarks that time what a fresh process pays.
    pub fn forget_checked(&self) {
        self.verified.iter().for_each(|w| w.store(0, Ordering::Relaxed));
        self.checked_bytes.store(0, Ordering::Relaxed);
        self.checked_nanos.store(0, Ordering::Relaxed);
    }

    /// The stored bytes [`chunk_checked`](Self::chunk_checked) has hashed so far,
    /// and the seconds it spent on them (summed over threads).
    pub fn checked_work(&self) -> (u64, f64) {
        (self.checked_bytes.load(Ordering::Relaxed), self.checked_nanos.load(Ordering::Relaxed) as f64 * 1e-9)
    }

    fn check_crc(&self, index: usize) -> Result<(), FormatError> {
        let entry = &self.chunks[index];
        let actual = crc32fast::hash(self.stored_payload(index));
        if actual != entry.crc {
            return Err(FormatError::invalid(
                &self.path,
                Place::Chunk(index as u32),
                format!(
                    "payload checksum {actual:08x} != stored {:08x} (the file is damaged; `hairconv verify` checks \
                     every chunk)",
                    entry.crc
                ),
            ));
        }
        Ok(())
    }

    /// Checks every chunk's checksum and structure; the error names the first bad chunk.
    pub fn verify(&self) -> Result<VerifyReport, FormatError> {
        let mut scratch = Vec::new();
        let mut stored_bytes = 0;
        for index in 0..self.chunks.len() {
            self.chunk_verified(index, &mut scratch)?;
            stored_bytes += u64::from(self.chunks[index].stored_size);
        }
        Ok(VerifyReport {
            chunks: self.header.chunk_count,
            strands: self.header.strand_count,
            points: self.header.point_count,
            stored_bytes,
        })
    }
}

/// A strand inside a chunk: its points are `first..first + count` of the chunk.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StrandView {
    /// Index of the strand inside the chunk.
    pub index: u32,
    pub first: u32,
    pub count: u32,
}

/// The decoded payload of one chunk, read in place.
///
/// Every index into `bytes` is derived from the owned, validated chunk entry or
/// from `lengths`, the strand lengths as they were checked (copied out of the
/// payload once), so bytes that change under a mapped view can change the values
/// read, never their positions: no access goes past `bytes`.
pub struct ChunkData<'a> {
    pub entry: &'a ChunkEntry,
    bytes: &'a [u8],
    lengths: Vec<u32>,
    sections: PayloadLayout,
    step: Vec3,
    radius_step: f32,
}

impl<'a> ChunkData<'a> {
    fn new(path: &Path, index: u32, entry: &'a ChunkEntry, bytes: &'a [u8]) -> Result<ChunkData<'a>, FormatError> {
        let sections = PayloadLayout::new(entry.strand_count, entry.point_count, entry.layout)
            .expect("checked when the table was read");
        if bytes.len() != sections.total {
            return Err(FormatError::invalid(
                path,
                Place::Chunk(index),
                format!("payload holds {} bytes, its counts need {}", bytes.len(), sections.total),
            ));
        }
        let lengths: Vec<u32> = bytes[..sections.points]
            .chunks_exact(4)
            .map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")))
            .collect();
        let mut total = 0u64;
        for (s, &n) in lengths.iter().enumerate() {
            if n < 2 {
                return Err(FormatError::invalid(
                    path,
                    Place::ChunkByte(index, 4 * s as u64),
                    format!("strand {s} has {n} points (at least 2 are required)"),
                ));
            }
            total += u64::from(n);
        }
        if total != u64::from(entry.point_count) {
            return Err(FormatError::invalid(
                path,
                Place::Chunk(index),
                format!("strand lengths add up to {total}, the chunk holds {} points", entry.point_count),
            ));
        }
        Ok(ChunkData {
            entry,
            bytes,
            lengths,
            sections,
            step: quantize::step(&entry.bounds),
            radius_step: ((f64::from(entry.max_radius) - f64::from(entry.min_radius)) / quantize::LEVELS) as f32,
        })
    }

    fn u16_at(&self, at: usize) -> u16 {
        u16::from_le_bytes([self.bytes[at], self.bytes[at + 1]])
    }

    fn f32_at(&self, at: usize) -> f32 {
        f32::from_le_bytes(self.bytes[at..at + 4].try_into().expect("in bounds"))
    }

    pub fn strand_count(&self) -> u32 {
        self.entry.strand_count
    }

    pub fn point_count(&self) -> u32 {
        self.entry.point_count
    }

    /// The strands of this chunk, in file order.
    pub fn strands(&self) -> impl Iterator<Item = StrandView> + '_ {
        let mut first = 0u32;
        self.lengths.iter().enumerate().map(move |(index, &count)| {
            let view = StrandView { index: index as u32, first, count };
            first += count;
            view
        })
    }

    /// The quantized coordinates of point `i`.
    #[inline]
    pub fn quantized(&self, i: u32) -> [u16; 3] {
        let at = self.sections.points + 6 * i as usize;
        [self.u16_at(at), self.u16_at(at + 2), self.u16_at(at + 4)]
    }

    /// Point `i` of the chunk, dequantized.
    #[inline]
    pub fn point(&self, i: u32) -> Vec3 {
        quantize::dequantize(self.quantized(i), self.entry.bounds.min, self.step)
    }

    /// The radius at point `i`.
    #[inline]
    pub fn radius(&self, i: u32) -> f32 {
        if self.entry.has_radii() {
            let q = self.u16_at(self.sections.radii + 2 * i as usize);
            self.entry.min_radius + f32::from(q) * self.radius_step
        } else {
            self.entry.max_radius
        }
    }

    /// The colour of strand `s`, if the chunk stores colours.
    pub fn colour(&self, s: u32) -> Option<[f32; 3]> {
        if !self.entry.has_colours() {
            return None;
        }
        let at = self.sections.colours + 12 * s as usize;
        Some([self.f32_at(at), self.f32_at(at + 4), self.f32_at(at + 8)])
    }

    /// Appends the points of `strand` to `out`.
    pub fn strand_points(&self, strand: StrandView, out: &mut Vec<Vec3>) {
        out.extend((strand.first..strand.first + strand.count).map(|i| self.point(i)));
    }
}
