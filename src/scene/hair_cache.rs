//! Hair files in other formats, converted once into a cache of segment files.
//!
//! Input: a path a scene's `file =` (or `hairblend render HAIR`) names. A segment
//! file (by its magic bytes) opens as it is; any format `hairconv` reads is
//! converted with `hairconv`'s defaults (no transform; a radius chosen from the
//! data's scale where the file has none) into the cache folder, under a name
//! keyed by the input's bytes and the converter's version, and later renders open
//! that file instead of converting again. Output: the open [`SegmentFile`] and, when
//! it was converted now, a [`Notice`] saying so and what radius was chosen.
//!
//! The cache folder ([`cache_dir`]): `$HAIRBLEND_CACHE_DIR`, else
//! `$XDG_CACHE_HOME/hairblend`, else `$HOME/.cache/hairblend`, else the system
//! temporary folder's `hairblend-cache`. Entries are never changed in place: a
//! conversion writes a temporary file and renames it (two farm jobs converting the
//! same file at once both write the same bytes), so an entry under its name is
//! whole. A changed input has other bytes, so another key: stale entries are
//! never read, only left for the user to delete.
//!
//! Cost: the key reads the whole input once (FNV-1a, ≈ 1 GB/s) on every load,
//! which is small beside the conversion it saves; `.hsf` files are the fast path
//! with no such read. Rejected: keying by path and modification time (a farm's
//! copies of one file would each convert, and a file rewritten within the clock's
//! resolution would not).

use super::Notice;
use crate::cancel::CancelToken;
use crate::error::IoError;
use crate::hash::Fnv64;
use crate::ingest::convert::{self, ConvertError, ConvertSettings, Transform};
use crate::ingest::format::{FormatError, SegmentFile, WriterOptions};
use crate::ingest::import;
use std::io::Read;
use std::path::{Path, PathBuf};

/// Bumped whenever a conversion of the same bytes would give other output.
const CACHE_VERSION: &str = "hairblend-convert-1";

/// Where converted hair files are kept (see the module doc).
pub fn cache_dir() -> PathBuf {
    let var = |name: &str| std::env::var_os(name).filter(|v| !v.is_empty()).map(PathBuf::from);
    var("HAIRBLEND_CACHE_DIR")
        .or_else(|| var("XDG_CACHE_HOME").map(|d| d.join("hairblend")))
        .or_else(|| var("HOME").map(|d| d.join(".cache").join("hairblend")))
        .unwrap_or_else(|| std::env::temp_dir().join("hairblend-cache"))
}

/// Whether `path` starts with a segment file's magic bytes.
fn is_segment_file(path: &Path) -> Result<bool, FormatError> {
    let mut head = [0u8; 8];
    let n = crate::files::mmap::read_head(path, &mut head).map_err(IoError::at(path))?;
    Ok(n == head.len() && head == crate::ingest::format::layout::MAGIC)
}

/// The cache key of `path`'s bytes.
fn key(path: &Path, cancel: &CancelToken) -> Result<u64, FormatError> {
    let io = |source| FormatError::Io(IoError::new(path, source));
    let mut file = crate::files::mmap::open_regular(path).map_err(io)?;
    let mut hash = Fnv64::new();
    hash.str(CACHE_VERSION);
    let mut block = vec![0u8; 1 << 20];
    loop {
        match file.read(&mut block) {
            Ok(0) => break,
            Ok(n) => {
                hash.bytes(&block[..n]);
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(io(e)),
        }
        if cancel.is_cancelled() {
            return Err(FormatError::Interrupted { path: path.into() });
        }
    }
    Ok(hash.finish())
}

/// Opens the hair file at `path`: a segment file directly, any other format
/// through the cache in `dir` (see the module doc). Once `cancel` is cancelled,
/// hashing or converting stops with an "interrupted" error.
pub fn open(path: &Path, dir: &Path, cancel: &CancelToken) -> Result<(SegmentFile, Option<Notice>), ConvertError> {
    if path.extension().is_some_and(|x| x == "hsf") || is_segment_file(path)? {
        return Ok((SegmentFile::open(path)?, None));
    }
    let format = import::detect(path)?;
    let stem = path.file_stem().map_or("hair".into(), |s| s.to_string_lossy().into_owned());
    let cached = dir.join(format!("{stem}-{:016x}.hsf", key(path, cancel)?));
    if cached.is_file()
        && let Ok(file) = SegmentFile::open(&cached)
    {
        return Ok((file, None));
    }
    std::fs::create_dir_all(dir).map_err(|source| ConvertError::Output(FormatError::Io(IoError::new(dir, source))))?;
    let settings = ConvertSettings {
        inputs: vec![(path.to_path_buf(), format)],
        output: cached.clone(),
        transform: Transform::IDENTITY,
        default_radius: None,
        forced_radius: None,
        writer: WriterOptions { cancel: cancel.clone(), ..WriterOptions::default() },
        strict: false,
    };
    let report = convert::convert(&settings)?;
    let notice = Notice::Converted {
        file: path.to_path_buf(),
        cache: cached.clone(),
        strands: report.strands,
        radius: report.chosen_radius.map(|(r, _)| r),
    };
    Ok((SegmentFile::open(&cached)?, Some(notice)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_converted_file_is_reused_and_a_changed_one_converts_again() {
        let dir = tempfile::tempdir().unwrap();
        let cache = dir.path().join("cache");
        let obj = dir.path().join("h.obj");
        std::fs::write(&obj, "v 0 0 0\nv 0 1 0\nv 0 2 0\nl 1 2 3\n").unwrap();
        let (file, notice) = open(&obj, &cache, &CancelToken::new()).unwrap();
        assert_eq!(file.header().strand_count, 1);
        assert!(matches!(notice, Some(Notice::Converted { strands: 1, radius: Some(_), .. })), "{notice:?}");
        let entries = || std::fs::read_dir(&cache).unwrap().count();
        assert_eq!(entries(), 1);
        let (_, again) = open(&obj, &cache, &CancelToken::new()).unwrap();
        assert!(again.is_none(), "read from the cache");
        std::fs::write(&obj, "v 0 0 0\nv 0 1 0\nv 1 1 0\nv 1 2 0\nl 1 2\nl 3 4\n").unwrap();
        let (file, notice) = open(&obj, &cache, &CancelToken::new()).unwrap();
        assert_eq!(file.header().strand_count, 2);
        assert!(notice.is_some());
        assert_eq!(entries(), 2, "a new key for new bytes");
    }

    #[test]
    fn a_segment_file_opens_as_it_is_whatever_its_name() {
        let dir = tempfile::tempdir().unwrap();
        let obj = dir.path().join("h.obj");
        std::fs::write(&obj, "v 0 0 0\nv 0 1 0\nl 1 2\n").unwrap();
        let (_, _) = open(&obj, dir.path(), &CancelToken::new()).unwrap();
        let hsf = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| p.extension().is_some_and(|x| x == "hsf"))
            .unwrap();
        let renamed = dir.path().join("hair.bin");
        std::fs::copy(&hsf, &renamed).unwrap();
        let (file, notice) = open(&renamed, &dir.path().join("never"), &CancelToken::new()).unwrap();
        assert_eq!(file.header().strand_count, 1);
        assert!(notice.is_none() && !dir.path().join("never").exists());
    }
}
