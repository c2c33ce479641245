//! Spill files: where sorted runs of records go when they outgrow the budget.
//!
//! Input: sorted runs of [`Record`]s and the per-tile offsets of each run. Output:
//! files in a private folder under `--tmp-dir` (a [`TempFolder`], locked as a live
//! run's), and readers that stream a tile row's records back from any run. The
//! folder is removed when the [`SpillDir`] is dropped — on success, on error, and on Ctrl-C (the render checks the
//! interruption flag and unwinds normally). An I/O error or a full disk ends the
//! render with a message naming the file; an optional quota caps the bytes spilled.
//!
//! A run is written as blocks of [`BLOCK_RECORDS`] records (16 KiB), each turned
//! into byte planes (every record's first byte, then every second byte, …) and
//! compressed alone with LZ4 (`lz4_flex`, already a dependency for USD). Sorted
//! records repeat themselves by field — a tile's index in every key of the tile,
//! neighbouring depths' high bytes, widths and colours' exponents — and planes put
//! each field's bytes side by side. The index (2 bytes a block) stays in memory, so
//! a reader seeks straight to the block holding a tile row's first record and
//! holds one decoded block; the readers of one merge share the buffers the
//! compressed bytes pass through ([`BlockScratch`]).
//!
//! Measured, on a 64 MiB run of the 10 M-segment scene of `hairbench scale`: LZ4
//! of planes 2.27× (768 → 338 MiB spilled for the frame, no slower); on USC's
//! harolongo at 128 × 128, 1.49×. Rejected alternatives, measured on that run with
//! Python's bindings of the C libraries (one core): zstd level 1 of planes 2.36×
//! at 354 MB/s against LZ4's 2.01× at 855 MB/s (16 KiB blocks), not worth the
//! compressor's time on the sorter's one thread and a decoder context per reader;
//! LZ4 of the records as they are, 1.70×; bigger blocks (64 KiB) 2.09×, for four
//! times the memory of every reader of a merge over hundreds of runs.

use crate::error::IoError;
use crate::files::atomic::TempFolder;
use crate::render::record::{RECORD_BYTES, Record};
use std::fs::File;
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// An error spilling records to disk or reading them back.
#[derive(Debug, thiserror::Error)]
pub enum SpillError {
    #[error(transparent)]
    Io(#[from] crate::error::IoError),
    #[error("spilling would exceed the spill limit of {limit} bytes (in {})", dir.display())]
    Quota { dir: PathBuf, limit: u64 },
    #[error("{}: spilled block {block} does not decode (the file changed on disk)", path.display())]
    Corrupt { path: PathBuf, block: usize },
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
        let n = self.runs.fetch_add(1, Ordering::Relaxed);
        let path = self.path().join(format!("run{n:05}.rec"));
        let file = File::create(&path).map_err(io(&path))?;
        let mut out = BufWriter::with_capacity(1 << 20, file);
        let blocks = records.len().div_ceil(BLOCK_RECORDS);
        let mut index = BlockIndex { sizes: Vec::with_capacity(blocks), starts: Vec::with_capacity(blocks / 64 + 1) };
        let (mut planes, mut packed) = (Vec::new(), Vec::new());
        let mut at = 0u64;
        for (b, block) in records.chunks(BLOCK_RECORDS).enumerate() {
            if b % BlockIndex::EVERY == 0 {
                index.starts.push(at);
            }
            to_planes(block, &mut planes);
            packed.resize(lz4_flex::block::get_maximum_output_size(planes.len()), 0);
            let size = lz4_flex::block::compress_into(&planes, &mut packed).expect("room for the worst case");
            let before = self.spilled.fetch_add(size as u64, Ordering::Relaxed);
            if let Some(limit) = self.limit
                && before + size as u64 > limit
            {
                return Err(SpillError::Quota { dir: self.path().to_path_buf(), limit });
            }
            out.write_all(&packed[..size]).map_err(io(&path))?;
            index.sizes.push(u16::try_from(size).expect("a block's worst case fits 16 bits"));
            at += size as u64;
        }
        out.into_inner().map_err(|e| IoError::new(&path, e.into_error()))?;
        Ok(Run { path, tile_starts, index })
    }
}

/// Records per compressed block of a run: 16 KiB, what a reader holds decoded.
pub const BLOCK_RECORDS: usize = 512;

/// `records` as byte planes (every record's first byte, then every second byte, …),
/// so that the bytes of one field sit together for the compressor.
fn to_planes(records: &[Record], out: &mut Vec<u8>) {
    let n = records.len();
    out.clear();
    out.resize(n * RECORD_BYTES, 0);
    let mut buf = [0u8; RECORD_BYTES];
    for (i, r) in records.iter().enumerate() {
        r.encode(&mut buf);
        for (b, &byte) in buf.iter().enumerate() {
            out[b * n + i] = byte;
        }
    }
}

/// The records of `planes` ([`to_planes`]'s layout), appended to `out`.
fn from_planes(planes: &[u8], out: &mut Vec<Record>) {
    let n = planes.len() / RECORD_BYTES;
    let mut buf = [0u8; RECORD_BYTES];
    for i in 0..n {
        for (b, byte) in buf.iter_mut().enumerate() {
            *byte = planes[b * n + i];
        }
        out.push(Record::decode(&buf));
    }
}

// A block's worst case (LZ4 of 16 KiB) is far below 64 KiB, so its size fits a u16.
const _: () = assert!(BLOCK_RECORDS * RECORD_BYTES * 255 / 254 + 16 < u16::MAX as usize);

/// A sorted run on disk: blocks of [`BLOCK_RECORDS`] records, each compressed
/// alone (LZ4) from its byte planes.
pub struct Run {
    path: PathBuf,
    tile_starts: Vec<u64>,
    index: BlockIndex,
}

/// Where a run's blocks lie, in 2 bytes a block (a billion-segment frame spills
/// hundreds of runs of 12 thousand blocks each, and their indexes stay in memory).
struct BlockIndex {
    /// Every block's compressed size.
    sizes: Vec<u16>,
    /// The byte offset of every [`Self::EVERY`]th block.
    starts: Vec<u64>,
}

impl BlockIndex {
    const EVERY: usize = 64;

    fn start(&self, block: usize) -> u64 {
        let from = block / Self::EVERY * Self::EVERY;
        self.starts[block / Self::EVERY] + self.sizes[from..block].iter().map(|&s| u64::from(s)).sum::<u64>()
    }
}

impl Run {
    /// Records of tiles `tiles` in this run.
    pub fn count(&self, tiles: std::ops::Range<u32>) -> u64 {
        self.tile_starts[tiles.end as usize] - self.tile_starts[tiles.start as usize]
    }

    /// A reader over the records of tiles `tiles`.
    pub fn reader(&self, tiles: std::ops::Range<u32>) -> Result<RunReader<'_>, SpillError> {
        let first = self.tile_starts[tiles.start as usize];
        let block = (first / BLOCK_RECORDS as u64) as usize;
        let mut file = File::open(&self.path).map_err(io(&self.path))?;
        file.seek(SeekFrom::Start(self.index.start(block))).map_err(io(&self.path))?;
        Ok(RunReader {
            file,
            sizes: &self.index.sizes,
            block,
            records: Vec::with_capacity(BLOCK_RECORDS),
            next: 0,
            skip: (first % BLOCK_RECORDS as u64) as usize,
            left: self.count(tiles),
            path: &self.path,
        })
    }
}

/// What the readers of one merge share: the compressed and decompressed bytes of
/// the block being read.
#[derive(Default)]
pub struct BlockScratch {
    packed: Vec<u8>,
    planes: Vec<u8>,
}

/// Streams records of a range of tiles from a run, a block at a time.
pub struct RunReader<'a> {
    file: File,
    sizes: &'a [u16],
    /// The next block to read.
    block: usize,
    records: Vec<Record>,
    next: usize,
    /// Records of the first block before the range.
    skip: usize,
    left: u64,
    path: &'a Path,
}

impl RunReader<'_> {
    pub fn next_record(&mut self, scratch: &mut BlockScratch) -> Result<Option<Record>, SpillError> {
        if self.left == 0 {
            return Ok(None);
        }
        if self.next == self.records.len() {
            self.read_block(scratch)?;
        }
        let r = self.records[self.next];
        self.next += 1;
        self.left -= 1;
        Ok(Some(r))
    }

    fn read_block(&mut self, scratch: &mut BlockScratch) -> Result<(), SpillError> {
        let b = self.block;
        let corrupt = || SpillError::Corrupt { path: self.path.to_path_buf(), block: b };
        let size = *self.sizes.get(b).ok_or_else(corrupt)?;
        scratch.packed.resize(usize::from(size), 0);
        self.file.read_exact(&mut scratch.packed).map_err(io(self.path))?;
        scratch.planes.resize(BLOCK_RECORDS * RECORD_BYTES, 0);
        let size = lz4_flex::block::decompress_into(&scratch.packed, &mut scratch.planes).map_err(|_| corrupt())?;
        if size % RECORD_BYTES != 0 {
            return Err(corrupt());
        }
        self.records.clear();
        from_planes(&scratch.planes[..size], &mut self.records);
        self.next = std::mem::take(&mut self.skip);
        self.block += 1;
        if self.next >= self.records.len() {
            return Err(corrupt());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::record::Drawn;
    use glam::{Vec2, Vec3};

    /// `n` records over `tiles` tiles, in tile order, all different.
    fn records(n: usize, tiles: u32) -> (Vec<Record>, Vec<u64>) {
        let per_tile = n.div_ceil(tiles as usize);
        let records: Vec<Record> = (0..n)
            .map(|i| {
                let f = i as f32;
                let d = Drawn {
                    p0: Vec2::new(f % 31.0, (f * 0.37) % 29.0),
                    p1: Vec2::new((f * 1.7) % 33.0, (f * 0.11) % 27.0),
                    inv_z0: 1.0 / (1.0 + f * 1e-3),
                    inv_z1: 1.0 / (1.2 + f * 1e-3),
                    h0: 0.1 + (f % 7.0) * 0.01,
                    h1: 0.12,
                    c0: Vec3::new(0.2, 0.1 + (f % 5.0) * 0.1, 0.05),
                    c1: Vec3::splat((f % 3.0) * 0.3),
                    first: i % 9 == 0,
                };
                Record::new((i / per_tile) as u32, Vec2::ZERO, &d, true)
            })
            .collect();
        let starts = (0..=tiles).map(|t| (t as usize * per_tile).min(n) as u64).collect();
        (records, starts)
    }

    fn read_all(run: &Run, tiles: std::ops::Range<u32>) -> Result<Vec<Record>, SpillError> {
        let (mut reader, mut scratch, mut out) = (run.reader(tiles)?, BlockScratch::default(), Vec::new());
        while let Some(r) = reader.next_record(&mut scratch)? {
            out.push(r);
        }
        Ok(out)
    }

    #[test]
    fn byte_planes_hold_the_records_bits() {
        let (rs, _) = records(777, 3);
        let (mut planes, mut back) = (Vec::new(), Vec::new());
        to_planes(&rs, &mut planes);
        assert_eq!(planes.len(), rs.len() * RECORD_BYTES);
        from_planes(&planes, &mut back);
        assert!(back == rs);
    }

    #[test]
    fn a_run_reads_back_every_tile_range_and_spills_less_than_its_records() {
        let dir = tempfile::tempdir().unwrap();
        let spill = SpillDir::create(dir.path(), None).unwrap();
        let (rs, starts) = records(5 * BLOCK_RECORDS + 123, 7);
        let run = spill.write_run(&rs, starts.clone()).unwrap();
        assert!(spill.bytes_spilled() < (rs.len() * RECORD_BYTES) as u64 / 2, "{}", spill.bytes_spilled());
        for (a, b) in [(0, 7), (0, 1), (2, 5), (6, 7), (3, 4)] {
            let want = &rs[starts[a] as usize..starts[b] as usize];
            assert!(read_all(&run, a as u32..b as u32).unwrap() == want, "tiles {a}..{b}");
        }
    }

    #[test]
    fn a_damaged_run_is_an_error_naming_its_file_and_block() {
        let dir = tempfile::tempdir().unwrap();
        let spill = SpillDir::create(dir.path(), None).unwrap();
        let (rs, starts) = records(3 * BLOCK_RECORDS, 1);
        let run = spill.write_run(&rs, starts).unwrap();
        let bytes = std::fs::read(&run.path).unwrap();
        std::fs::write(&run.path, vec![0xff; bytes.len()]).unwrap();
        let e = read_all(&run, 0..1).unwrap_err().to_string();
        assert!(e.contains("run00000.rec") && e.contains("block 0"), "{e}");
        std::fs::write(&run.path, &bytes[..bytes.len() / 2]).unwrap();
        let e = read_all(&run, 0..1).unwrap_err().to_string();
        assert!(e.contains("run00000.rec"), "{e}");
    }
}
