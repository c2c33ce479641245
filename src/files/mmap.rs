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
//!
//! **Files truncated under the map.** A page of a map past the file's new end
//! faults with SIGBUS when touched; by default that kills the process with no word.
//! Every map is registered in a fixed table of address ranges and names
//! ([`guard`]), and the first map installs a SIGBUS handler that, for a fault inside
//! a registered map, writes `error: NAME: the file was truncated while it was being
//! read …` to stderr and exits with status 1 (`_exit`: nothing unwinds; the
//! temporary outputs the run leaves are removed by the next run of any tool, see
//! `crate::files::litter`). A fault anywhere else goes to the handler that was there
//! before. Rejected: reading every chunk with `pread` into owned buffers (a copy per
//! chunk and a second buffer for compressed ones, in every reader), and a guarded
//! copy of the whole file (memory proportional to the file).

// The crate's one exception to `#![deny(unsafe_code)]` (lib.rs).
#![allow(unsafe_code)]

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

/// What tells a file rewritten, truncated or replaced from the one a run opened:
/// its inode, length and modification time. Readers take it when they open an
/// input and compare it after their reads: a change in between is an error, so a
/// run that finishes read one consistent version of the file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FileStamp {
    ino: u64,
    len: u64,
    modified: Option<std::time::SystemTime>,
}

impl FileStamp {
    pub fn of(path: &Path) -> io::Result<FileStamp> {
        use std::os::unix::fs::MetadataExt;
        let m = std::fs::metadata(path)?;
        Ok(FileStamp { ino: m.ino(), len: m.len(), modified: m.modified().ok() })
    }

    /// Whether the file at `path` is still the one stamped (an error reading it
    /// counts as changed: it was removed or replaced).
    pub fn still(&self, path: &Path) -> bool {
        FileStamp::of(path).is_ok_and(|now| now == *self)
    }
}

/// Reads the first bytes of the regular file at `path` into `head` (fewer when the
/// file is shorter); how many were read.
pub fn read_head(path: &Path, head: &mut [u8]) -> io::Result<usize> {
    use std::io::Read;
    let mut file = open_regular(path)?;
    let mut n = 0;
    while n < head.len() {
        match file.read(&mut head[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

/// A file mapped read-only into memory.
pub struct MappedFile {
    /// `None` for an empty file: mapping zero bytes is an error on some systems.
    map: Option<memmap2::Mmap>,
    path: PathBuf,
    /// The guard's slot naming this map, if one was free.
    slot: Option<usize>,
}

impl Drop for MappedFile {
    fn drop(&mut self) {
        if let Some(slot) = self.slot {
            guard::unregister(slot);
        }
    }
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
            // remaining hazard is another process changing the file while it is
            // mapped. A rewrite in place changes bytes behind the slice, which the
            // readers tolerate: the map's length is fixed at open, each value is
            // validated once and kept in owned memory (the segment file's header,
            // chunk table and strand lengths), every index is checked against the
            // slice and payloads are checksummed on first read, so changed contents
            // give an error or changed values, never an access outside the map. A
            // truncation makes pages past the new end fault (SIGBUS): the guard
            // below turns that into an error naming the file and an exit.
            Some(unsafe { memmap2::Mmap::map(&file)? })
        };
        let slot = map.as_ref().and_then(|m| guard::register(m.as_ptr() as usize, m.len(), path));
        Ok(MappedFile { map, path: path.to_path_buf(), slot })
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

/// The SIGBUS guard of the module doc: a fixed table of mapped ranges, read by the
/// signal handler with atomics only (no lock, no allocation: async-signal-safe).
mod guard {
    use std::path::Path;
    use std::sync::Once;
    use std::sync::atomic::{AtomicBool, AtomicU8, AtomicUsize, Ordering};

    /// Maps guarded at once; beyond this a map works unguarded.
    const SLOTS: usize = 256;
    /// Bytes of a file name kept for the message (longer names are cut).
    const NAME: usize = 480;

    struct Slot {
        taken: AtomicBool,
        /// 0 while not published.
        start: AtomicUsize,
        end: AtomicUsize,
        name_len: AtomicUsize,
        name: [AtomicU8; NAME],
    }

    #[allow(clippy::declare_interior_mutable_const)]
    const FREE: Slot = Slot {
        taken: AtomicBool::new(false),
        start: AtomicUsize::new(0),
        end: AtomicUsize::new(0),
        name_len: AtomicUsize::new(0),
        name: [const { AtomicU8::new(0) }; NAME],
    };
    static TABLE: [Slot; SLOTS] = [FREE; SLOTS];
    static INSTALL: Once = Once::new();
    /// The SIGBUS action before ours, for faults outside our maps.
    static mut PREVIOUS: std::mem::MaybeUninit<libc::sigaction> = std::mem::MaybeUninit::zeroed();

    /// Publishes `[start, start + len)` as the map of `path`; its slot, or `None`
    /// when every slot is taken.
    pub(super) fn register(start: usize, len: usize, path: &Path) -> Option<usize> {
        INSTALL.call_once(install);
        let i = TABLE.iter().position(|s| !s.taken.swap(true, Ordering::AcqRel))?;
        let slot = &TABLE[i];
        let name = path.as_os_str().as_encoded_bytes();
        let n = name.len().min(NAME);
        for (dst, &b) in slot.name.iter().zip(&name[..n]) {
            dst.store(b, Ordering::Relaxed);
        }
        slot.name_len.store(n, Ordering::Relaxed);
        slot.end.store(start + len, Ordering::Relaxed);
        slot.start.store(start, Ordering::Release);
        Some(i)
    }

    pub(super) fn unregister(i: usize) {
        TABLE[i].start.store(0, Ordering::Release);
        TABLE[i].taken.store(false, Ordering::Release);
    }

    fn install() {
        // SAFETY: `sigaction` with a zeroed struct whose handler and flags are set
        // is the documented way to install a handler; PREVIOUS is written here once,
        // inside `Once`, before any fault can reach the handler that reads it.
        unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = on_sigbus as *const () as usize;
            action.sa_flags = libc::SA_SIGINFO;
            libc::sigemptyset(&raw mut action.sa_mask);
            libc::sigaction(libc::SIGBUS, &raw const action, (&raw mut PREVIOUS).cast());
        }
    }

    fn write_stderr(bytes: &[u8]) {
        // SAFETY: write(2) on fd 2 from a valid slice; async-signal-safe.
        unsafe { libc::write(2, bytes.as_ptr().cast(), bytes.len()) };
    }

    extern "C" fn on_sigbus(_sig: libc::c_int, info: *mut libc::siginfo_t, _ctx: *mut libc::c_void) {
        // SAFETY: the kernel passes a valid siginfo for SA_SIGINFO handlers.
        let addr = unsafe { (*info).si_addr() } as usize;
        for slot in &TABLE {
            let start = slot.start.load(Ordering::Acquire);
            if start != 0 && (start..slot.end.load(Ordering::Relaxed)).contains(&addr) {
                let mut name = [0u8; NAME];
                let n = slot.name_len.load(Ordering::Relaxed);
                for (dst, src) in name.iter_mut().zip(&slot.name[..n]) {
                    *dst = src.load(Ordering::Relaxed);
                }
                write_stderr(b"error: ");
                write_stderr(&name[..n]);
                write_stderr(
                    b": the file was truncated while it was being read (changed by another program?); stopped\n",
                );
                // SAFETY: _exit is async-signal-safe and does not return.
                unsafe { libc::_exit(1) };
            }
        }
        // Not one of our maps: put the previous action back; the access faults
        // again under it when this handler returns.
        // SAFETY: PREVIOUS was filled by `install` before this handler existed.
        unsafe { libc::sigaction(libc::SIGBUS, (&raw const PREVIOUS).cast(), std::ptr::null_mut()) };
    }
}
