//! Spill files: where sorted runs of records go when they outgrow the budget.
//!
//! Input: sorted runs of [`Record`]s and the per-tile offsets of each run. Output:
//! files in a private folder under `--tmp-dir` (a [`TempFolder`], locked as a live
//! run's), and readers that stream a tile row's records back from any run. The
//! folder is removed when the [`SpillDir`] is dropped — on success, on error, and on Ctrl-C (the render checks the
//! interruption flag and unwinds normally). An I/O error or a full disk ends the
//! render with a message naming the file; an optional quota caps the bytes spilled.

use crate::error::IoError;
use crate::files::atomic::TempFolder;
use crate::render::record::{RECORD_BYTES, Record};
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// An error spilling records to disk or reading them back.
#[derive(Debug, thiserror::Error)]
pub enum SpillError {
    #[error(transparent)]
    Io(#[from] crate::error::IoError),
    #[error("spilling would exceed the spill limit of {limit} bytes (in {})", dir.display())]
    Quota { dir: PathBuf, limit: u64 },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> SpillError + '_ {
    move |source| SpillError::Io(IoError::new(path, source))
}

/// A private folder for one render's spill files, removed on drop.
pub struct SpillDir {
    /// Locked while it lives, so that a later run can tell it from a killed run's.
    folder: TempFolder,
    limit: Option<u64>,
    spilled: AtomicU64,
    runs: AtomicU64,
}

static NEXT: AtomicU64 = AtomicU64::new(0);

impl SpillDir {
    /// Creates `<parent>/hairblend-<pid>-<n>` with its lock, first removing the
    /// spill folders of killed runs from `parent`.
    pub fn create(parent: &Path, limit: Option<u64>) -> Result<SpillDir, SpillError> {
        crate::files::litter::clean_spills(parent);
        let name = format!("hairblend-{}-{}", std::process::id(), NEXT.fetch_add(1, Ordering::Relaxed));
        let folder = TempFolder::create(parent.join(name))?;
        Ok(SpillDir { folder, limit, spilled: AtomicU64::new(0), runs: AtomicU64::new(0) })
    }

    pub fn path(&self) -> &Path {
        self.folder.path()
    }

    pub fn bytes_spilled(&self) -> u64 {
        self.spilled.load(Ordering::Relaxed)
    }

    /// Writes a sorted run and returns its handle. `tile_starts[t]` is the index of
    /// the first record of tile `t` (one more entry than tiles).
    pub fn write_run(&self, records: &[Record], tile_starts: Vec<u64>) -> Result<Run, SpillError> {
        let bytes = (records.len() * RECORD_BYTES) as u64;
        let before = self.spilled.fetch_add(bytes, Ordering::Relaxed);
        if let Some(limit) = self.limit
            && before + bytes > limit
        {
            return Err(SpillError::Quota { dir: self.path().to_path_buf(), limit });
        }
        let n = self.runs.fetch_add(1, Ordering::Relaxed);
        let path = self.path().join(format!("run{n:05}.rec"));
        let file = File::create(&path).map_err(io(&path))?;
        let mut out = BufWriter::with_capacity(1 << 20, file);
        let mut buf = [0u8; RECORD_BYTES];
        for r in records {
            r.encode(&mut buf);
            out.write_all(&buf).map_err(io(&path))?;
        }
        out.into_inner().map_err(|e| IoError::new(&path, e.into_error()))?;
        Ok(Run { path, tile_starts })
    }
}

/// A sorted run on disk.
pub struct Run {
    path: PathBuf,
    tile_starts: Vec<u64>,
}

impl Run {
    /// Records of tiles `tiles` in this run.
    pub fn count(&self, tiles: std::ops::Range<u32>) -> u64 {
        self.tile_starts[tiles.end as usize] - self.tile_starts[tiles.start as usize]
    }

    /// A reader over the records of tiles `tiles`, with a read buffer of `buffer` bytes.
    pub fn reader(&self, tiles: std::ops::Range<u32>, buffer: usize) -> Result<RunReader, SpillError> {
        let first = self.tile_starts[tiles.start as usize];
        let mut file = File::open(&self.path).map_err(io(&self.path))?;
        file.seek(SeekFrom::Start(first * RECORD_BYTES as u64)).map_err(io(&self.path))?;
        Ok(RunReader {
            input: BufReader::with_capacity(buffer.max(RECORD_BYTES), file),
            left: self.count(tiles),
            path: self.path.clone(),
        })
    }
}

/// Streams records of a range of tiles from a run.
pub struct RunReader {
    input: BufReader<File>,
    left: u64,
    path: PathBuf,
}

impl RunReader {
    pub fn next_record(&mut self) -> Result<Option<Record>, SpillError> {
        if self.left == 0 {
            return Ok(None);
        }
        let mut buf = [0u8; RECORD_BYTES];
        self.input.read_exact(&mut buf).map_err(io(&self.path))?;
        self.left -= 1;
        Ok(Some(Record::decode(&buf)))
    }
}
