//! Litter of killed runs: temporary outputs and spill folders whose owner is gone.
//!
//! A run that is killed (SIGKILL, a power cut, the truncation guard's `_exit`)
//! cannot remove what it was writing: `NAME.tmp-PID` files beside its outputs and
//! `hairblend-PID-N` spill folders. The next run of any tool removes them, and
//! never a live job's:
//! - every writer holds an exclusive advisory lock (`flock`) on its temporary file
//!   from just after creating it until after the rename ([`Held`]); a spill folder
//!   holds one on its `lock` file for its lifetime. Both are made, named and locked
//!   in one place, [`crate::files::atomic`]. The kernel drops the lock when
//!   the process dies, however it dies.
//! - [`clean_folder`] (called for every output folder when it is checked) and
//!   [`clean_spills`] (called when a spill folder is made) remove an entry of
//!   those names only if its lock can be taken, i.e. nobody holds it, and either
//!   the process named by its PID is not alive on this machine or it was last
//!   changed over [`STALE_AFTER`] ago. The second test covers farm folders shared
//!   between machines, where the PID belongs to another host: there the lock
//!   decides (Linux NFS clients map `flock` to NFS locks), and the age protects a
//!   writer in the instant between creating its file and locking it.
//!
//! Cost: one `read_dir` per output folder per process, and an `open` + `flock` per
//! entry that looks like litter. Rejected: deciding by PID alone (a farm's shared
//! folder holds other hosts' live jobs, and PIDs are reused), and by age alone (a
//! rerun right after a kill would keep the litter, and a slow writer would lose its
//! file).

use std::collections::HashSet;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Duration;

/// A temporary without its lock is kept while younger than this (see the module doc).
// `from_secs`, not `from_mins`: the latter needs Rust 1.91, newer than the crate needs.
#[allow(clippy::duration_suboptimal_units)]
pub const STALE_AFTER: Duration = Duration::from_secs(60);

/// The file in a spill folder whose lock marks the folder as a live run's.
pub const FOLDER_LOCK: &str = "lock";

/// The lock a writer holds on its temporary file (or a spill folder on its lock
/// file); released when dropped or when the process ends.
#[derive(Debug)]
pub struct Held {
    _file: File,
}

/// Takes the exclusive lock on the file at `path`, which this process just made.
/// A file system without locks gives an unheld lock rather than an error: the age
/// test then still protects the file.
pub fn hold(path: &Path) -> std::io::Result<Held> {
    let file = File::open(path)?;
    let _ = rustix::fs::flock(&file, rustix::fs::FlockOperation::NonBlockingLockExclusive);
    Ok(Held { _file: file })
}

/// The PID in a temporary's or probe's name (`NAME.tmp-PID`, `.NAME.probe-PID`).
fn temporary_pid(name: &str) -> Option<u32> {
    let (stem, pid) = name.rsplit_once(".tmp-").or_else(|| name.strip_prefix('.')?.rsplit_once(".probe-"))?;
    (!stem.is_empty() && !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit())).then(|| pid.parse().ok())?
}

/// The PID in a spill folder's name (`hairblend-PID-N`).
fn spill_pid(name: &str) -> Option<u32> {
    let (pid, n) = name.strip_prefix("hairblend-")?.split_once('-')?;
    (!n.is_empty() && n.bytes().all(|b| b.is_ascii_digit())).then(|| pid.parse().ok())?
}

fn alive(pid: u32) -> bool {
    if pid == std::process::id() {
        return true;
    }
    let Some(pid) = rustix::process::Pid::from_raw(pid as i32) else { return false };
    // EPERM: it exists, under another user.
    !matches!(rustix::process::test_kill_process(pid), Err(rustix::io::Errno::SRCH))
}

/// Whether the entry at `path` named for `pid`, whose lock file is `lock`, is
/// litter: unlocked, and its owner gone or its last change old.
fn is_litter(lock: &Path, pid: u32) -> bool {
    let Ok(file) = File::open(lock) else { return false };
    if rustix::fs::flock(&file, rustix::fs::FlockOperation::NonBlockingLockExclusive).is_err() {
        return false;
    }
    let old = file.metadata().and_then(|m| m.modified()).is_ok_and(|t| t.elapsed().is_ok_and(|a| a > STALE_AFTER));
    !alive(pid) || old
}

/// Folders already cleaned by this process: one scan each.
static CLEANED: Mutex<Option<HashSet<PathBuf>>> = Mutex::new(None);

fn first_visit(dir: &Path) -> bool {
    let key = std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
    let mut seen = CLEANED.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    seen.get_or_insert_with(HashSet::new).insert(key)
}

/// Removes from `dir` (once per folder per process) each entry that `pid_of`
/// names and `litter` condemns, with `remove`; how many went. Errors (an entry
/// another cleaner removed first, a folder that cannot be read) are not a run's
/// failure and are ignored.
fn clean(
    dir: &Path,
    pid_of: fn(&str) -> Option<u32>,
    litter: fn(&std::fs::DirEntry, u32) -> bool,
    remove: fn(&Path) -> std::io::Result<()>,
) -> usize {
    if !first_visit(dir) {
        return 0;
    }
    let Ok(entries) = std::fs::read_dir(dir) else { return 0 };
    entries
        .flatten()
        .filter(|e| e.file_name().to_str().and_then(pid_of).is_some_and(|pid| litter(e, pid)))
        .filter(|e| remove(&e.path()).is_ok())
        .count()
}

/// Removes the litter temporaries and probes in `dir`; how many.
pub fn clean_folder(dir: &Path) -> usize {
    let litter = |e: &std::fs::DirEntry, pid| e.file_type().is_ok_and(|t| t.is_file()) && is_litter(&e.path(), pid);
    clean(dir, temporary_pid, litter, |p| std::fs::remove_file(p))
}

/// Removes the litter spill folders in `dir`; how many.
pub fn clean_spills(dir: &Path) -> usize {
    let litter = |e: &std::fs::DirEntry, pid| {
        let lock = e.path().join(FOLDER_LOCK);
        // A folder from before spill folders had locks: its PID alone decides.
        let litter = if lock.exists() { is_litter(&lock, pid) } else { !alive(pid) };
        e.file_type().is_ok_and(|t| t.is_dir()) && litter
    };
    clean(dir, spill_pid, litter, |p| std::fs::remove_dir_all(p))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A PID no process has: past the kernel's largest.
    const DEAD: u32 = 4_194_305;

    #[test]
    fn names_give_their_pids() {
        assert_eq!(temporary_pid("f.0001.exr.tmp-4242"), Some(4242));
        assert_eq!(temporary_pid(".f.exr.probe-17"), Some(17));
        assert_eq!(temporary_pid("f.exr"), None);
        assert_eq!(temporary_pid("f.exr.tmp-12a"), None);
        assert_eq!(temporary_pid(".tmp-12"), None);
        assert_eq!(spill_pid("hairblend-99-3"), Some(99));
        assert_eq!(spill_pid("hairblend-99"), None);
        assert_eq!(spill_pid("other-99-3"), None);
    }

    #[test]
    fn dead_owners_litter_goes_live_and_locked_files_stay() {
        let dir = tempfile::tempdir().unwrap();
        let dead = dir.path().join(format!("a.exr.tmp-{DEAD}"));
        let mine = dir.path().join(format!("b.exr.tmp-{}", std::process::id()));
        let locked = dir.path().join(format!("c.exr.tmp-{DEAD}"));
        let output = dir.path().join("d.exr");
        for p in [&dead, &mine, &locked, &output] {
            std::fs::write(p, b"x").unwrap();
        }
        let held = hold(&locked).unwrap();
        assert_eq!(clean_folder(dir.path()), 1);
        assert!(!dead.exists() && mine.exists() && locked.exists() && output.exists());
        drop(held);
        assert_eq!(clean_folder(dir.path()), 0, "one scan per folder per process");
    }

    #[test]
    fn spill_folders_of_dead_runs_go() {
        let dir = tempfile::tempdir().unwrap();
        let dead = dir.path().join(format!("hairblend-{DEAD}-0"));
        let live = dir.path().join(format!("hairblend-{}-7", std::process::id()));
        for d in [&dead, &live] {
            std::fs::create_dir(d).unwrap();
            std::fs::write(d.join("lock"), b"").unwrap();
            std::fs::write(d.join("run00000.rec"), b"records").unwrap();
        }
        assert_eq!(clean_spills(dir.path()), 1);
        assert!(!dead.exists() && live.exists());
    }
}
