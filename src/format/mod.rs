//! The hair segment file (`.hsf`): quantized, chunked, memory-mapped strands.
//!
//! Input: strands (polylines with a radius per point and an optional colour per
//! strand) pushed one by one into a [`SegmentFileWriter`]. Output: a file that a
//! [`SegmentFile`] maps and reads chunk by chunk. The byte layout is documented in
//! `docs/format.md`; [`layout`] is its code.
//!
//! Invariants:
//! - Every strand has at least two points; a chunk holds whole strands.
//! - A point is three u16 quantized to its chunk's box, so the error per axis is at
//!   most `extent / 131070` (half a quantization step) plus f32 rounding of the
//!   dequantized value.
//! - Nothing read from a file is trusted before it is checked: the header and chunk
//!   table are validated on open (offsets inside the file, counts consistent, sizes
//!   matching the layout), so no allocation is sized by an unchecked field.
//! - The same strands in the same order give the same bytes.
//!
//! Cost: writing is one pass, memory bounded by the writer's window (see
//! [`WriterOptions::window_points`]); reading a raw chunk costs nothing but the page
//! faults of its bytes, a zstd chunk one decode into a caller-owned buffer.

pub mod layout;
pub mod quantize;
mod reader;
mod writer;

pub use layout::{ChunkEntry, Codec, Header};
pub use reader::{ChunkData, SegmentFile, StrandView, VerifyReport};
pub use writer::{RadiusSpec, SegmentFileWriter, WriteSummary, WriterOptions, temporary_name};

use crate::error::Place;
use std::path::PathBuf;

/// An error reading or writing a segment file.
#[derive(Debug, thiserror::Error)]
pub enum FormatError {
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{}: {place}: invalid segment file: {what}", path.display())]
    Invalid { path: PathBuf, place: Place, what: String },
    #[error("{}: {place}: unsupported: {what}", path.display())]
    Unsupported { path: PathBuf, place: Place, what: String },
    #[error("{}: strand {strand}: {what}", path.display())]
    BadStrand { path: PathBuf, strand: u64, what: String },
}

impl FormatError {
    pub(crate) fn invalid(path: &std::path::Path, place: Place, what: impl Into<String>) -> FormatError {
        FormatError::Invalid { path: path.to_path_buf(), place, what: what.into() }
    }
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> FormatError {
        FormatError::Io { path: path.to_path_buf(), source }
    }
}

#[cfg(test)]
mod tests;
