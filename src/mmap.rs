//! Read-only memory maps: the one place in the crate that holds `unsafe`.
//!
//! Input: a path. Output: a `&[u8]` view of the whole file, valid while the
//! [`MappedFile`] lives. Cost: one `mmap` call; pages are read by the kernel on
//! first touch, so a chunk nobody reads is never read from disk.
//!
//! Design rule: every reader of a binary file (the segment file, the binary hair
//! importers, EXR plates are read by the `exr` crate instead) goes through this
//! type, so the unsafe surface is one function. Rejected alternative: reading files
//! into a `Vec` — it costs a copy and memory proportional to the file, which the
//! out-of-core renderer cannot afford.

use std::fs::File;
use std::io;
use std::path::{Path, PathBuf};

/// A file mapped read-only into memory.
pub struct MappedFile {
    /// `None` for an empty file: mapping zero bytes is an error on some systems.
    map: Option<memmap2::Mmap>,
    path: PathBuf,
}

impl MappedFile {
    /// Maps the file at `path` read-only.
    pub fn open(path: &Path) -> io::Result<MappedFile> {
        let file = File::open(path)?;
        let len = file.metadata()?.len();
        let map = if len == 0 {
            None
        } else {
            // SAFETY: the map is read-only and lives no longer than `self`. The
            // remaining hazard, another process truncating or rewriting the file
            // while it is mapped, is the documented contract of every mmap-based
            // reader (ripgrep takes the same stance): inputs are treated as
            // immutable for the duration of a run, and every byte read from the
            // map is validated before it is trusted, so changed contents give an
            // error, not a wrong memory access in safe code.
            Some(unsafe { memmap2::Mmap::map(&file)? })
        };
        Ok(MappedFile { map, path: path.to_path_buf() })
    }

    /// The file's bytes.
    pub fn bytes(&self) -> &[u8] {
        self.map.as_deref().unwrap_or(&[])
    }

    /// The path the file was opened from, for error messages.
    pub fn path(&self) -> &Path {
        &self.path
    }
}
