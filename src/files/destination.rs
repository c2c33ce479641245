//! Output paths: checked before any work, cleaned up after a failed run.
//!
//! Every tool (`hairblend render`, `hairconv convert`/`export`, `hairgen`,
//! `hairbench tradeoff`/`scale`) names its outputs to a [`Destinations`] before it
//! starts, the same way:
//! - a file output must not be a folder ([`check_name`], which also checks the
//!   extension where the extension picks the format); its folder is made when
//!   missing (each level made is remembered) and must take a new file: a probe
//!   `.NAME.probe-PID` is created there and removed at once;
//! - a folder output must not be a file; it is made when missing and probed the same
//!   way.
//!
//! Then the run. Writers put every file under a temporary name in its folder and
//! rename it when whole (see [`crate::files::atomic`]), so no output is
//! ever half-written. If the run then fails — the [`Destinations`] is dropped
//! without [`keep`](Destinations::keep) — each *watched* output this run wrote is
//! removed (so a still's EXR goes when its PNG or its stats fail), and each folder
//! this run made is removed again when it is empty. A file written by this run is
//! told from one that was there before by its identity (device, inode, modification
//! time) recorded at the check: a rename always brings a new inode, and a file the
//! run did not touch is left alone. Outputs checked as *kept* (a sequence's frames,
//! a log) stay: a sequence's finished frames are whole and `--resume` reuses them.
//!
//! Errors name the flag and the user's path, never a temporary or probe name.
//!
//! Cost: a few `stat`s per output, one probe per distinct folder.

use std::collections::{HashMap, HashSet};
use std::ffi::OsString;
use std::path::{Path, PathBuf};

/// An output that cannot be written, found before any work.
#[derive(Debug, thiserror::Error)]
pub enum DestinationError {
    #[error("{flag} {}: is a folder; give a file name", path.display())]
    IsAFolder { flag: &'static str, path: PathBuf },
    #[error("{flag} {}: is a file; give a folder", path.display())]
    IsAFile { flag: &'static str, path: PathBuf },
    /// A device, pipe or socket: the output is renamed into place, which would
    /// replace it rather than write to it.
    #[error("{flag} {}: is not a regular file (a device, pipe or socket); give a file name", path.display())]
    NotAFile { flag: &'static str, path: PathBuf },
    #[error("{flag} {}: cannot make the folder {}: {source}", path.display(), folder.display())]
    MakeFolder { flag: &'static str, path: PathBuf, folder: PathBuf, source: std::io::Error },
    #[error("{flag} {}: cannot write in {}: {source}", path.display(), folder.display())]
    NotWritable { flag: &'static str, path: PathBuf, folder: PathBuf, source: std::io::Error },
    #[error("{flag} {}: the name must end in {}, not {}: {hint}", path.display(), list(expected), found(path))]
    Extension { flag: &'static str, path: PathBuf, expected: &'static [&'static str], hint: &'static str },
}

fn list(extensions: &[&str]) -> String {
    let names: Vec<String> = extensions.iter().map(|e| format!(".{e}")).collect();
    names.join(" or ")
}

fn found(path: &Path) -> String {
    match path.extension() {
        Some(e) => format!(".{}", e.to_string_lossy()),
        None => "no extension".into(),
    }
}

/// The extensions a file output may have, and what to tell a user who gave another.
#[derive(Clone, Copy, Debug)]
pub struct Extensions {
    /// Lower case, without the dot; compared ignoring case.
    pub expected: &'static [&'static str],
    /// Why, and what to do instead (e.g. "-o writes an OpenEXR; for a PNG preview add --png FILE.png").
    pub hint: &'static str,
}

/// Checks an output file's name without touching the disk beyond a `stat`: it must
/// not be a folder or a device, pipe or socket, and with `extensions` its extension
/// must be one of them.
pub fn check_name(flag: &'static str, path: &Path, extensions: Option<Extensions>) -> Result<(), DestinationError> {
    if path.is_dir() {
        return Err(DestinationError::IsAFolder { flag, path: path.into() });
    }
    if std::fs::metadata(path).is_ok_and(|m| !m.is_file()) {
        return Err(DestinationError::NotAFile { flag, path: path.into() });
    }
    if let Some(x) = extensions {
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
        if !x.expected.iter().any(|e| e.eq_ignore_ascii_case(ext)) {
            return Err(DestinationError::Extension { flag, path: path.into(), expected: x.expected, hint: x.hint });
        }
    }
    Ok(())
}

/// What identifies a file's contents as written by one writer: a renamed-in file
/// always has a new inode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Identity {
    #[cfg(unix)]
    dev_ino: (u64, u64),
    len: u64,
    modified: Option<std::time::SystemTime>,
}

fn identity(path: &Path) -> Option<Identity> {
    let m = std::fs::symlink_metadata(path).ok()?;
    #[cfg(unix)]
    let dev_ino = {
        use std::os::unix::fs::MetadataExt;
        (m.dev(), m.ino())
    };
    Some(Identity {
        #[cfg(unix)]
        dev_ino,
        len: m.len(),
        modified: m.modified().ok(),
    })
}

#[derive(Debug)]
enum Watched {
    File { path: PathBuf, before: Option<Identity> },
    Folder { path: PathBuf, before: HashMap<OsString, Identity> },
}

/// A run's outputs: checked before work, removed again if the run fails.
///
/// Dropping it without [`keep`](Self::keep) (an error returned with `?`, a panic)
/// removes what the run wrote to its watched outputs and the empty folders it made.
#[derive(Debug, Default)]
pub struct Destinations {
    watched: Vec<Watched>,
    /// Folders this run made, parents before children.
    made: Vec<PathBuf>,
    probed: HashSet<PathBuf>,
    kept: bool,
}

impl Destinations {
    pub fn new() -> Destinations {
        Destinations::default()
    }

    /// Checks a file output (not a folder; its folder made if missing and writable)
    /// and watches it: a failed run removes it if the run wrote it.
    pub fn file(&mut self, flag: &'static str, path: &Path) -> Result<(), DestinationError> {
        self.prepare_file(flag, path)?;
        self.watched.push(Watched::File { path: path.into(), before: identity(path) });
        Ok(())
    }

    /// Checks a file output like [`file`](Self::file) but keeps it whatever happens
    /// (a finished frame of a sequence, a log that records the failure).
    pub fn kept_file(&mut self, flag: &'static str, path: &Path) -> Result<(), DestinationError> {
        self.prepare_file(flag, path)
    }

    /// Checks a folder output (not a file; made if missing; writable) and watches
    /// it: a failed run removes the files it wrote there.
    pub fn folder(&mut self, flag: &'static str, path: &Path) -> Result<(), DestinationError> {
        self.prepare_folder(flag, path)?;
        let mut before = HashMap::new();
        if let Ok(entries) = std::fs::read_dir(path) {
            for e in entries.flatten() {
                if let Some(id) = identity(&e.path()) {
                    before.insert(e.file_name(), id);
                }
            }
        }
        self.watched.push(Watched::Folder { path: path.into(), before });
        Ok(())
    }

    /// Checks a folder output like [`folder`](Self::folder) but keeps what is
    /// written there (a cache); made and still empty, a failed run removes it.
    pub fn kept_folder(&mut self, flag: &'static str, path: &Path) -> Result<(), DestinationError> {
        self.prepare_folder(flag, path)
    }

    /// The run succeeded: everything stays.
    pub fn keep(mut self) {
        self.kept = true;
    }

    fn prepare_file(&mut self, flag: &'static str, path: &Path) -> Result<(), DestinationError> {
        check_name(flag, path, None)?;
        let folder = folder_of(path);
        self.make(flag, path, &folder)?;
        self.probe(flag, path, &folder)
    }

    fn prepare_folder(&mut self, flag: &'static str, path: &Path) -> Result<(), DestinationError> {
        if path.exists() && !path.is_dir() {
            return Err(DestinationError::IsAFile { flag, path: path.into() });
        }
        self.make(flag, path, path)?;
        self.probe(flag, path, path)
    }

    /// Makes `folder` and its missing parents, remembering each level made.
    fn make(&mut self, flag: &'static str, path: &Path, folder: &Path) -> Result<(), DestinationError> {
        if folder.is_dir() {
            return Ok(());
        }
        let mut missing = Vec::new();
        let mut at = Some(folder);
        while let Some(level) = at.filter(|l| !l.as_os_str().is_empty() && std::fs::symlink_metadata(l).is_err()) {
            missing.push(level);
            at = level.parent();
        }
        // A level that exists but is not a folder makes the first create_dir fail
        // ("Not a directory"), and the error names that level.
        if missing.is_empty() {
            missing.push(folder);
        }
        for level in missing.into_iter().rev() {
            match std::fs::create_dir(level) {
                Ok(()) => self.made.push(level.into()),
                // Made by another run in the meantime: not ours to remove.
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && level.is_dir() => {}
                Err(source) => {
                    return Err(DestinationError::MakeFolder { flag, path: path.into(), folder: level.into(), source });
                }
            }
        }
        Ok(())
    }

    /// Creates and removes a file in `folder`, once per folder.
    fn probe(&mut self, flag: &'static str, path: &Path, folder: &Path) -> Result<(), DestinationError> {
        if self.probed.contains(folder) {
            return Ok(());
        }
        let name = path.file_name().map_or("out".into(), |n| n.to_string_lossy().into_owned());
        let probe = folder.join(format!(".{name}.probe-{}", std::process::id()));
        std::fs::OpenOptions::new().write(true).create_new(true).open(&probe).map_err(|source| {
            DestinationError::NotWritable { flag, path: path.into(), folder: folder.into(), source }
        })?;
        let _ = std::fs::remove_file(&probe);
        self.probed.insert(folder.into());
        // What killed runs left here goes now (never a live job's: see `litter`).
        crate::files::litter::clean_folder(folder);
        Ok(())
    }
}

impl Drop for Destinations {
    fn drop(&mut self) {
        if self.kept {
            return;
        }
        let written = |path: &Path, before: Option<Identity>| {
            let now = identity(path);
            now.is_some() && now != before
        };
        for w in &self.watched {
            match w {
                Watched::File { path, before } => {
                    if written(path, *before) {
                        let _ = std::fs::remove_file(path);
                    }
                }
                Watched::Folder { path, before } => {
                    let Ok(entries) = std::fs::read_dir(path) else { continue };
                    for e in entries.flatten() {
                        let p = e.path();
                        if p.is_file() && written(&p, before.get(&e.file_name()).copied()) {
                            let _ = std::fs::remove_file(p);
                        }
                    }
                }
            }
        }
        // Children first; a folder that is not empty (someone else's file) stays.
        for folder in self.made.iter().rev() {
            let _ = std::fs::remove_dir(folder);
        }
    }
}

/// The folder a file goes into (`.` for a bare name).
pub fn folder_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.into(),
        _ => PathBuf::from("."),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> =
            std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        v.sort();
        v
    }

    #[test]
    fn a_failed_run_removes_what_it_wrote_and_the_folders_it_made() {
        let dir = tempfile::tempdir().unwrap();
        let old = dir.path().join("old.exr");
        std::fs::write(&old, "from an earlier run").unwrap();
        let deep = dir.path().join("a/b/out.exr");
        let mut d = Destinations::new();
        d.file("-o", &deep).unwrap();
        d.file("--png", &old).unwrap();
        assert!(dir.path().join("a/b").is_dir(), "the folder is made at the check");
        std::fs::write(&deep, "written").unwrap();
        drop(d);
        assert_eq!(names(dir.path()), ["old.exr"], "the written file and both made levels are gone");
        assert_eq!(std::fs::read_to_string(&old).unwrap(), "from an earlier run", "an untouched file stays");
    }

    #[test]
    fn a_replaced_file_is_removed_and_a_kept_run_keeps_everything() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("o.hsf");
        std::fs::write(&out, "old").unwrap();
        let mut d = Destinations::new();
        d.file("-o", &out).unwrap();
        // What a writer does: a new file renamed over the old one.
        std::fs::write(dir.path().join("o.hsf.tmp"), "new").unwrap();
        std::fs::rename(dir.path().join("o.hsf.tmp"), &out).unwrap();
        drop(d);
        assert!(!out.exists(), "the failed run's file is removed");

        let mut d = Destinations::new();
        d.file("-o", &dir.path().join("new/o.hsf")).unwrap();
        std::fs::write(dir.path().join("new/o.hsf"), "x").unwrap();
        d.keep();
        assert!(dir.path().join("new/o.hsf").is_file());
    }

    #[test]
    fn kept_outputs_and_folders_with_other_files_stay() {
        let dir = tempfile::tempdir().unwrap();
        let mut d = Destinations::new();
        d.kept_file("-o", &dir.path().join("seq/f.1.exr")).unwrap();
        d.folder("--shadow-maps", &dir.path().join("maps")).unwrap();
        std::fs::write(dir.path().join("seq/f.1.exr"), "frame 1").unwrap();
        std::fs::write(dir.path().join("maps/key.exr"), "map").unwrap();
        drop(d);
        assert_eq!(names(dir.path()), ["seq"], "the watched folder's new file and the emptied folder go");
        assert_eq!(names(&dir.path().join("seq")), ["f.1.exr"]);
    }

    #[test]
    fn bad_outputs_are_refused_naming_the_flag_and_path() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("f.txt");
        std::fs::write(&file, "").unwrap();
        let mut d = Destinations::new();
        let e = d.file("-o", dir.path()).unwrap_err().to_string();
        assert!(e.starts_with("-o ") && e.contains("is a folder"), "{e}");
        let e = d.folder("--shadow-maps", &file).unwrap_err().to_string();
        assert!(e.contains("--shadow-maps") && e.contains("is a file"), "{e}");
        let e = d.file("--stats", Path::new("/dev/null")).unwrap_err().to_string();
        assert!(e.contains("/dev/null: is not a regular file"), "{e}");
        let e = d.file("-o", &file.join("x.hsf")).unwrap_err().to_string();
        assert!(e.contains("cannot make the folder") && e.contains("f.txt"), "{e}");
        let exr = Extensions { expected: &["exr"], hint: "use --png for previews" };
        let e = check_name("-o", Path::new("out.png"), Some(exr)).unwrap_err().to_string();
        assert_eq!(e, "-o out.png: the name must end in .exr, not .png: use --png for previews");
        assert!(check_name("-o", Path::new("out.EXR"), Some(exr)).is_ok());
        assert!(check_name("-o", Path::new("out"), Some(exr)).unwrap_err().to_string().contains("no extension"));
        drop(d);
        assert_eq!(names(dir.path()), ["f.txt"], "no probe is left");
    }

    #[cfg(unix)]
    #[test]
    fn a_folder_that_takes_no_file_is_refused() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let ro = dir.path().join("ro");
        std::fs::create_dir(&ro).unwrap();
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
        // Root writes anywhere: nothing to refuse then.
        if std::fs::write(ro.join("x"), "").is_ok() {
            return;
        }
        let e = Destinations::new().file("-o", &ro.join("o.exr")).unwrap_err().to_string();
        assert!(e.contains("cannot write in") && e.contains("ro"), "{e}");
    }
}
