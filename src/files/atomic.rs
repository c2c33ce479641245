//! Outputs that appear whole: every file the crate writes goes through here.
//!
//! Input: a destination path, and bytes written through an [`AtomicFile`] (`Write`
//! and `Seek` on a temporary beside the destination, plus extra [`Output`]
//! handles for a writer on another thread) or given whole to [`write()`]. Output:
//! the destination replaced whole by [`AtomicFile::commit`], or left as it was.
//! Also [`TempFolder`]: a private folder (the sort's spill) with its lock file,
//! removed when dropped.
//!
//! The steps, and why each:
//! 1. The temporary is `NAME.tmp-PID` in the destination's folder (the same file
//!    system, so the rename cannot turn into a copy), locked with
//!    [`litter::hold`] from just after its creation until after the rename: that
//!    name and that lock are what [`litter`]'s cleaner tests, so a later run
//!    removes a killed run's temporary and never a live one's.
//! 2. The caller writes. Every handle on the temporary keeps its first write
//!    error, and commit refuses a file that had one: libraries that write on drop
//!    (png writes its end chunk, `BufWriter` flushes) throw such errors away, and a
//!    full disk there would otherwise rename a short file into place.
//! 3. [`AtomicFile::commit`]: `sync_all` the temporary, so its bytes are on disk
//!    before the name points at them (without it a crash soon after the rename can
//!    leave the final name on an empty or short file: delayed allocation on ext4
//!    and XFS); `rename` it onto the destination (an atomic replace); then
//!    `sync_all` the folder, so that the rename itself survives a crash. A file
//!    system that cannot sync a folder (`EINVAL` or `ENOTSUP`: some FUSE and
//!    network file systems), or a folder that may be written but not opened for
//!    reading, is not an error: the file is whole and in place, and how long its
//!    new name takes to reach the disk is then that file system's business.
//! 4. Dropped without a commit (an error, a `?`, a stop request unwinding), the
//!    temporary is removed.
//!
//! Errors name the destination, never the temporary the user did not type.
//!
//! Written by hand rather than with `tempfile`'s `NamedTempFile::persist`:
//! tempfile names its files with random characters where litter needs
//! `NAME.tmp-PID` to find the owner, litter's lock would still have to be taken on
//! its file separately, `persist` syncs neither the file nor the folder, and
//! tempfile is only a dev-dependency here.
//!
//! Cost: per file, two `fsync`s (the file, then its folder) and one `rename`;
//! `fsync` waits for the file's bytes to reach the disk, which a frame's writer
//! would otherwise leave to the kernel's write-back; a `dup` per extra handle.

use crate::error::IoError;
use crate::files::litter::{self, Held};
use std::fs::File;
use std::io::{self, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// The temporary name a file is written under before it is renamed to `path`:
/// `NAME.tmp-PID` beside it (the name [`litter`] recognises).
pub fn temporary_name(path: &Path) -> PathBuf {
    let mut name = path.file_name().map(std::ffi::OsStr::to_os_string).unwrap_or_default();
    name.push(format!(".tmp-{}", std::process::id()));
    path.with_file_name(name)
}

/// A write handle on an [`AtomicFile`]'s temporary that reports its failures to
/// it: one for a writer that must own its output (a thread, a library's encoder).
/// Handles share one file position.
#[derive(Debug)]
pub struct Output {
    file: File,
    /// The first write, flush or seek error of any handle on this file.
    failed: Arc<Mutex<Option<io::Error>>>,
}

impl Output {
    fn note<T>(&self, result: io::Result<T>) -> io::Result<T> {
        if let Err(e) = &result
            && e.kind() != io::ErrorKind::Interrupted
        {
            let mut failed = self.failed.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            failed.get_or_insert_with(|| io::Error::new(e.kind(), e.to_string()));
        }
        result
    }
}

impl Write for Output {
    fn write(&mut self, bytes: &[u8]) -> io::Result<usize> {
        let result = self.file.write(bytes);
        self.note(result)
    }
    fn flush(&mut self) -> io::Result<()> {
        let result = self.file.flush();
        self.note(result)
    }
}

impl Seek for Output {
    fn seek(&mut self, to: SeekFrom) -> io::Result<u64> {
        let result = self.file.seek(to);
        self.note(result)
    }
}

/// A file being written under its temporary name; [`commit`](Self::commit) puts
/// it in place, dropping it first removes it (see the module doc).
#[derive(Debug)]
pub struct AtomicFile {
    out: Output,
    tmp: PathBuf,
    dest: PathBuf,
    committed: bool,
    /// Marks `tmp` as this live writer's until after the rename ([`litter`]).
    _lock: Held,
}

impl AtomicFile {
    /// Creates (or truncates) the temporary for `dest` and takes its lock.
    pub fn create(dest: &Path) -> Result<AtomicFile, IoError> {
        let tmp = temporary_name(dest);
        let file = File::create(&tmp).map_err(IoError::at(dest))?;
        let lock = litter::hold(&tmp).map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            IoError::new(dest, e)
        })?;
        let out = Output { file, failed: Arc::default() };
        Ok(AtomicFile { out, tmp, dest: dest.to_path_buf(), committed: false, _lock: lock })
    }

    /// The path the file will have once committed.
    pub fn dest(&self) -> &Path {
        &self.dest
    }

    /// Another handle on the temporary, whose write errors this file's commit sees.
    pub fn output(&self) -> Result<Output, IoError> {
        let file = self.out.file.try_clone().map_err(IoError::at(&self.dest))?;
        Ok(Output { file, failed: Arc::clone(&self.out.failed) })
    }

    /// Syncs the temporary, renames it onto the destination and syncs the folder;
    /// the file's length in bytes. Refuses (and removes the temporary) if any
    /// handle failed to write. Every [`Output`] must be flushed and dropped first.
    pub fn commit(mut self) -> Result<u64, IoError> {
        let failed = self.out.failed.lock().unwrap_or_else(std::sync::PoisonError::into_inner).take();
        if let Some(e) = failed {
            return Err(IoError::new(&self.dest, e));
        }
        let synced = self.out.file.sync_all().and_then(|()| self.out.file.metadata());
        let renamed = synced.and_then(|m| std::fs::rename(&self.tmp, &self.dest).map(|()| m.len()));
        let len = renamed.map_err(IoError::at(&self.dest))?;
        self.committed = true;
        sync_folder(&self.dest).map_err(IoError::at(&self.dest))?;
        Ok(len)
    }
}

impl Write for AtomicFile {
    fn write(&mut self, bytes: &[u8]) -> io::Result<usize> {
        self.out.write(bytes)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

impl Seek for AtomicFile {
    fn seek(&mut self, to: SeekFrom) -> io::Result<u64> {
        self.out.seek(to)
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Writes `bytes` to `dest` whole, as [`std::fs::write`] would, through an [`AtomicFile`].
pub fn write(dest: &Path, bytes: &[u8]) -> Result<(), IoError> {
    let mut file = AtomicFile::create(dest)?;
    file.write_all(bytes).map_err(IoError::at(dest))?;
    file.commit().map(|_| ())
}

/// Syncs the folder holding `file`, so that a rename into it is on disk.
fn sync_folder(file: &Path) -> io::Result<()> {
    let folder = match file.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let folder = match File::open(folder) {
        Err(e) if e.kind() == io::ErrorKind::PermissionDenied => return Ok(()),
        opened => opened?,
    };
    match folder.sync_all() {
        Err(e) if [Some(libc::EINVAL), Some(libc::ENOTSUP)].contains(&e.raw_os_error()) => Ok(()),
        synced => synced,
    }
}

/// A private folder holding its [`litter::FOLDER_LOCK`] file, locked while it
/// lives (so a later run can tell it from a killed run's); removed with all it
/// holds when dropped.
#[derive(Debug)]
pub struct TempFolder {
    path: PathBuf,
    _lock: Held,
}

impl TempFolder {
    /// Creates the folder `path`, which must not exist, and its lock file.
    pub fn create(path: PathBuf) -> Result<TempFolder, IoError> {
        std::fs::create_dir(&path).map_err(IoError::at(&path))?;
        let lock = path.join(litter::FOLDER_LOCK);
        match File::create(&lock).and_then(|_| litter::hold(&lock)) {
            Ok(held) => Ok(TempFolder { path, _lock: held }),
            Err(e) => {
                let _ = std::fs::remove_dir_all(&path);
                Err(IoError::new(lock, e))
            }
        }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for TempFolder {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> =
            std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        names.sort();
        names
    }

    #[test]
    fn dropped_unfinished_leaves_no_file_and_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("f.exr");
        let mut file = AtomicFile::create(&dest).unwrap();
        file.write_all(b"half a frame").unwrap();
        assert_eq!(names(dir.path()), [format!("f.exr.tmp-{}", std::process::id())], "the name litter knows");
        drop(file);
        assert!(names(dir.path()).is_empty());
    }

    #[test]
    fn a_finished_write_replaces_the_old_file_whole() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("f.json");
        std::fs::write(&dest, "an older and longer file").unwrap();
        let mut file = AtomicFile::create(&dest).unwrap();
        file.write_all(b"new").unwrap();
        assert_eq!(std::fs::read(&dest).unwrap(), b"an older and longer file", "untouched until the commit");
        assert_eq!(file.commit().unwrap(), 3);
        assert_eq!(std::fs::read(&dest).unwrap(), b"new");
        assert_eq!(names(dir.path()), ["f.json"]);
        write(&dest, b"again").unwrap();
        assert_eq!(std::fs::read(&dest).unwrap(), b"again");
    }

    #[test]
    fn a_swallowed_write_error_refuses_the_commit() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("f.png");
        let file = AtomicFile::create(&dest).unwrap();
        let mut out = file.output().unwrap();
        out.write_all(b"rows").unwrap();
        // What a failed write leaves behind, though the writer threw the error away.
        let _ = out.note::<()>(Err(io::Error::other("no space left on device")));
        drop(out);
        let e = file.commit().unwrap_err();
        assert_eq!(e.path, dest, "named for the destination: {e}");
        assert!(names(dir.path()).is_empty());
    }

    #[test]
    fn a_temporary_is_held_against_cleaners_until_the_rename() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("f.hsf");
        let file = AtomicFile::create(&dest).unwrap();
        let probe = File::open(temporary_name(&dest)).unwrap();
        let lock = rustix::fs::flock(&probe, rustix::fs::FlockOperation::NonBlockingLockExclusive);
        assert!(lock.is_err(), "the writer holds the lock litter's cleaner tests");
        assert_eq!(litter::clean_folder(dir.path()), 0, "a live writer's temporary stays");
        assert!(temporary_name(&dest).exists());
        file.commit().unwrap();
        assert_eq!(names(dir.path()), ["f.hsf"]);
    }

    #[test]
    fn a_temp_folder_holds_its_lock_and_goes_when_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let folder = TempFolder::create(dir.path().join(format!("hairblend-{}-0", std::process::id()))).unwrap();
        std::fs::write(folder.path().join("run00000.rec"), b"records").unwrap();
        assert!(folder.path().join(litter::FOLDER_LOCK).is_file());
        assert_eq!(litter::clean_spills(dir.path()), 0, "a live run's folder stays");
        let path = folder.path().to_path_buf();
        drop(folder);
        assert!(!path.exists());
    }
}
