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
//! - Validated values are read once and kept: the header and chunk table live in
//!   owned memory from the open on, and a chunk's strand lengths are copied out of
//!   the payload when they are checked, so a file rewritten in place under a
//!   reader gives an error or data consistent with what was checked, never an out
//!   of bounds index (truncation while mapped is still a SIGBUS: issue 14).
//! - A chunk's payload checksum is verified the first time a reader asks for it
//!   through [`SegmentFile::chunk_checked`] (once per chunk per open file, shared
//!   by all threads), or for all chunks by [`SegmentFile::verify`].
//! - The same strands in the same order give the same bytes.
//!
//! Cost: writing is one pass, memory bounded by the writer's window (see
//! [`WriterOptions::window_points`]); reading a raw chunk costs nothing but the page
//! faults of its bytes and a copy of its strand lengths, a zstd chunk one decode
//! into a caller-owned buffer; the first checked read of a chunk adds one CRC-32
//! of its stored bytes (crc32fast's SIMD path, many GB/s).

pub mod layout;
pub mod quantize;
mod reader;
mod writer;

pub use layout::{ChunkEntry, Codec, Header};
pub use reader::{ChunkData, SegmentFile, StrandView, VerifyReport};
pub use writer::{RadiusSpec, SegmentFileWriter, WriteSummary, WriterOptions};

use crate::error::Place;
use std::path::PathBuf;

/// An error reading or writing a segment file.
#[derive(Debug, thiserror::Error)]
pub enum FormatError {
    #[error(transparent)]
    Io(#[from] crate::error::IoError),
    #[error("{}: {place}: invalid segment file: {what}", path.display())]
    Invalid { path: PathBuf, place: Place, what: String },
    #[error("{}: {place}: unsupported: {what}", path.display())]
    Unsupported { path: PathBuf, place: Place, what: String },
    #[error("{}: strand {strand}: {what}", path.display())]
    BadStrand { path: PathBuf, strand: u64, what: String },
    /// The file changed (rewritten, truncated or replaced) while it was read.
    #[error("{}: the file changed while it was being read (rewritten or replaced by another program); stopped", path.display())]
    Changed { path: PathBuf },
    /// Stopped by [`crate::cancel`] (Ctrl-C, SIGTERM); the unfinished output was removed.
    #[error("{}: interrupted", path.display())]
    Interrupted { path: PathBuf },
    /// The output path cannot be written (checked before any work).
    #[error(transparent)]
    Destination(#[from] crate::files::destination::DestinationError),
}

impl FormatError {
    pub(crate) fn invalid(path: &std::path::Path, place: Place, what: impl Into<String>) -> FormatError {
        FormatError::Invalid { path: path.to_path_buf(), place, what: what.into() }
    }
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> FormatError {
        FormatError::Io(crate::error::IoError::new(path, source))
    }
}

#[cfg(test)]
mod tests;
