//! A summary of a segment file: counts, sizes, compression and precision.
//!
//! Input: an open [`SegmentFile`]. Output: a [`FileInfo`] (printable as text or
//! JSON) computed from the header and chunk table alone — no payload is read, so
//! it costs microseconds whatever the file's size.
//!
//! The quantization error bound is [`point_error_bound`] of each chunk's box: the
//! largest per-axis value over the chunks is the worst absolute error of any
//! point; the worst ratio of that bound to its chunk's extent (about 1/131070, plus
//! f32 rounding) shows the precision is relative to each chunk, not the whole file.

use crate::ingest::format::quantize::point_error_bound;
use crate::ingest::format::{Codec, SegmentFile};
use serde::Serialize;
use std::fmt;

/// What `hairconv info` reports.
#[derive(Clone, Debug, Serialize)]
pub struct FileInfo {
    pub path: String,
    pub version: u32,
    pub strands: u64,
    pub points: u64,
    pub segments: u64,
    pub chunks: u32,
    pub raw_chunks: u32,
    pub zstd_chunks: u32,
    pub max_chunk_points: u32,
    pub file_bytes: u64,
    /// Whole-file bytes per point.
    pub bytes_per_point: f64,
    /// Payload bytes before compression.
    pub raw_payload_bytes: u64,
    /// Payload bytes as stored.
    pub stored_payload_bytes: u64,
    /// raw / stored payload bytes (1 for an uncompressed file).
    pub compression_ratio: f64,
    pub bounds_min: [f32; 3],
    pub bounds_max: [f32; 3],
    pub radius_min: f32,
    pub radius_max: f32,
    pub radius_per_point: bool,
    pub colour_per_strand: bool,
    /// The largest per-axis quantization error bound over the chunks.
    pub max_point_error: [f32; 3],
    /// The worst error bound relative to its chunk's extent on that axis.
    pub worst_relative_error: f64,
}

/// Summarizes `file` from its header and chunk table.
pub fn inspect(file: &SegmentFile) -> FileInfo {
    let h = file.header();
    let chunks = file.chunks();
    let raw: u64 = chunks.iter().map(|c| u64::from(c.raw_size)).sum();
    let stored: u64 = chunks.iter().map(|c| u64::from(c.stored_size)).sum();
    let zstd = chunks.iter().filter(|c| matches!(c.codec, Codec::Zstd(_))).count() as u32;
    let mut max_error = glam::Vec3::ZERO;
    let mut worst_relative = 0.0f64;
    for c in chunks {
        let bound = point_error_bound(&c.bounds);
        max_error = max_error.max(bound);
        let extent = c.bounds.extent();
        for axis in 0..3 {
            if extent[axis] > 0.0 {
                worst_relative = worst_relative.max(f64::from(bound[axis]) / f64::from(extent[axis]));
            }
        }
    }
    let file_bytes = file.bytes().len() as u64;
    FileInfo {
        path: file.path().display().to_string(),
        version: h.version,
        strands: h.strand_count,
        points: h.point_count,
        segments: h.segment_count,
        chunks: h.chunk_count,
        raw_chunks: h.chunk_count - zstd,
        zstd_chunks: zstd,
        max_chunk_points: chunks.iter().map(|c| c.point_count).max().unwrap_or(0),
        file_bytes,
        bytes_per_point: if h.point_count == 0 { 0.0 } else { file_bytes as f64 / h.point_count as f64 },
        raw_payload_bytes: raw,
        stored_payload_bytes: stored,
        compression_ratio: if stored == 0 { 1.0 } else { raw as f64 / stored as f64 },
        bounds_min: h.bounds.min.to_array(),
        bounds_max: h.bounds.max.to_array(),
        radius_min: h.min_radius,
        radius_max: h.max_radius,
        radius_per_point: h.flags & crate::ingest::format::layout::FLAG_RADIUS_PER_POINT != 0,
        colour_per_strand: h.flags & crate::ingest::format::layout::FLAG_COLOUR_PER_STRAND != 0,
        max_point_error: max_error.to_array(),
        worst_relative_error: worst_relative,
    }
}

impl fmt::Display for FileInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "file               {} (version {})", self.path, self.version)?;
        writeln!(f, "strands            {}", self.strands)?;
        writeln!(f, "points             {}", self.points)?;
        writeln!(f, "segments           {}", self.segments)?;
        writeln!(
            f,
            "chunks             {} ({} raw, {} zstd), at most {} points each",
            self.chunks, self.raw_chunks, self.zstd_chunks, self.max_chunk_points
        )?;
        writeln!(f, "bytes              {} ({:.3} per point)", self.file_bytes, self.bytes_per_point)?;
        writeln!(
            f,
            "payload            {} raw, {} stored (ratio {:.3})",
            self.raw_payload_bytes, self.stored_payload_bytes, self.compression_ratio
        )?;
        writeln!(f, "bounds             {:?} .. {:?}", self.bounds_min, self.bounds_max)?;
        writeln!(
            f,
            "radius             {} .. {}{}",
            self.radius_min,
            self.radius_max,
            if self.radius_per_point { " (per point)" } else { "" }
        )?;
        writeln!(f, "colours            {}", if self.colour_per_strand { "per strand" } else { "none" })?;
        writeln!(
            f,
            "quantization error at most {:?} per axis; worst {:.3e} of its chunk's extent",
            self.max_point_error, self.worst_relative_error
        )
    }
}
