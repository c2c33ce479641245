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
//!
//! Inputs are regular files: [`open_regular`] (used here, by the importers and
//! the mesh reader) refuses a FIFO, socket, device or folder with an error naming
//! what it is, before an `open` that could block forever on a FIFO.

use std::fs::File;
use std::io;
use std::path::{Path, PathBuf};

/// Opens `path` for reading if it is a regular file (after following links);
/// anything else is an `InvalidInput` error saying what it is.
pub fn open_regular(path: &Path) -> io::Result<File> {
    let kind = std::fs::metadata(path)?.file_type();
    if !kind.is_file() {
        use std::os::unix::fs::FileTypeExt;
        let what = if kind.is_dir() {
            "a folder"
        } else if kind.is_fifo() {
            "a FIFO (named pipe)"
        } else if kind.is_socket() {
            "a socket"
        } else if kind.is_block_device() || kind.is_char_device() {
            "a device"
        } else {
            "not a regular file"
        };
        return Err(io::Error::new(io::ErrorKind::InvalidInput, format!("{what}: inputs must be regular files")));
    }
    File::open(path)
}

/// A file mapped read-only into memory.
pub struct MappedFile {
    /// `None` for an empty file: mapping zero bytes is an error on some systems.
    map: Option<memmap2::Mmap>,
    path: PathBuf,
}

impl MappedFile {
    /// Maps the file at `path` read-only.
    pub fn open(path: &Path) -> io::Result<MappedFile> {
        let file = open_regular(path)?;
        let len = file.metadata()?.len();
        let map = if len == 0 {
            None
        } else {
            // SAFETY: the map is read-only and lives no longer than `self`. The
            // remaining hazard, another process truncating or rewriting the file
            // while it is mapped, is the documented contract of every mmap-based
            // reader (ripgrep takes the same stance): inputs are treated as
            // immutable for the duration of a run. Readers make a rewrite harmless
            // to memory safety in practice: the map's length is fixed at open, each
            // value is validated once and kept in owned memory (the segment file's
            // header, chunk table and strand lengths), and every index is checked
            // against the slice, so changed contents give an error or changed
            // values, never an access outside the map. A file truncated under the
            // map still faults (SIGBUS) on the pages past its new end (issue 14).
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
