//! The sort stage: an external sort of blend records into drawing order.
//!
//! Input: batches of records in any order, a tile count and a budget. Output:
//! [`SortedRecords`]: for any range of tiles, a stream of its records in
//! [`Record::order`] — tile, then far to near, then the rest of the record's bits. Because that order is total,
//! the stream is the same whatever the thread count, the batch order, the budget
//! or where the spills fell.
//!
//! Records accumulate in a buffer of at most `capacity` records. A full buffer is
//! sorted in place — a first radix pass partitions it by tile (American flag sort:
//! in place, one histogram, no second buffer), then every tile's records are
//! sorted by (depth, the rest) in parallel — and written to disk as one sorted run with
//! the offset of each tile. At the end the last buffer is sorted the same way and
//! kept in memory; reading a tile row k-way merges the memory run with the row's
//! part of every spilled run, a compressed block of each at a time
//! ([`crate::render::spill`]). With no spill, the merge has one source and costs
//! nothing. A frame whose spill would not fit the disk is sorted in bands of tile
//! rows, one sorter each ([`crate::render::bands`]).
//!
//! Rejected alternative: partitioning spills into one bucket file per tile group and
//! sorting each bucket in memory at the end. It needs every bucket to fit the
//! budget, which a dense tile (a close-up) breaks; sorted runs have no such limit.
//! Cost: O(n log(n / tiles)) compute, each record written and read once when spilled.

use crate::render::record::{Order, RECORD_BYTES, Record, key_tile};
use crate::render::spill::{BlockScratch, Run, RunReader, SpillDir, SpillError};
use rayon::prelude::*;
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::ops::Range;
use std::path::PathBuf;

/// Counts of the sort stage.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct SortStats {
    pub records: u64,
    pub runs_spilled: u32,
    pub bytes_spilled: u64,
    /// The sort buffer's capacity in records.
    pub buffer_records: u64,
}

/// The counts of two sorts one after another (of two bands of a frame).
impl std::ops::Add for SortStats {
    type Output = SortStats;

    fn add(self, o: SortStats) -> SortStats {
        SortStats {
            records: self.records + o.records,
            runs_spilled: self.runs_spilled + o.runs_spilled,
            bytes_spilled: self.bytes_spilled + o.bytes_spilled,
            buffer_records: self.buffer_records.max(o.buffer_records),
        }
    }
}

/// Where spills go.
#[derive(Clone, Debug, PartialEq)]
pub struct SpillSettings {
    pub dir: PathBuf,
    /// The most bytes (compressed) that may be spilled.
    pub limit: Option<u64>,
}

/// The records a sort buffer of `buffer_bytes` holds; each spilled run is this many.
pub fn buffer_records(buffer_bytes: u64) -> u64 {
    (buffer_bytes / RECORD_BYTES as u64).max(1024)
}

/// Collects records and spills sorted runs when the buffer is full.
pub struct Sorter {
    tiles: u32,
    capacity: usize,
    buffer: Vec<Record>,
    spill_settings: SpillSettings,
    spill: Option<SpillDir>,
    runs: Vec<Run>,
    stats: SortStats,
}

impl Sorter {
    /// A sorter for `tiles` tiles holding at most `buffer_bytes` of records in memory.
    pub fn new(tiles: u32, buffer_bytes: u64, spill_settings: SpillSettings) -> Sorter {
        let capacity = buffer_records(buffer_bytes) as usize;
        Sorter {
            tiles,
            capacity,
            // Reserved, not touched: pages become resident only as records arrive.
            buffer: Vec::with_capacity(capacity),
            spill_settings,
            spill: None,
            runs: Vec::new(),
            stats: SortStats { buffer_records: capacity as u64, ..Default::default() },
        }
    }

    /// Adds records, spilling whenever the buffer fills.
    pub fn push(&mut self, mut batch: &[Record]) -> Result<(), SpillError> {
        self.stats.records += batch.len() as u64;
        while !batch.is_empty() {
            let room = self.capacity - self.buffer.len();
            let (now, later) = batch.split_at(room.min(batch.len()));
            self.buffer.extend_from_slice(now);
            batch = later;
            if self.buffer.len() == self.capacity {
                self.spill_buffer()?;
            }
        }
        Ok(())
    }

    fn spill_buffer(&mut self) -> Result<(), SpillError> {
        let starts = sort_in_place(&mut self.buffer, self.tiles);
        if self.spill.is_none() {
            self.spill = Some(SpillDir::create(&self.spill_settings.dir, self.spill_settings.limit)?);
        }
        let dir = self.spill.as_ref().expect("created above");
        self.runs.push(dir.write_run(&self.buffer, starts)?);
        self.stats.runs_spilled += 1;
        self.stats.bytes_spilled = dir.bytes_spilled();
        self.buffer.clear();
        Ok(())
    }

    /// Sorts what is left in memory and hands everything over for reading.
    pub fn finish(mut self) -> SortedRecords {
        let memory_starts = sort_in_place(&mut self.buffer, self.tiles);
        SortedRecords { memory: self.buffer, memory_starts, runs: self.runs, _spill: self.spill, stats: self.stats }
    }
}

/// Sorts `records` into drawing order; returns the index of each tile's first
/// record (and one past the last).
pub fn sort_in_place(records: &mut [Record], tiles: u32) -> Vec<u64> {
    let starts = partition_by_tile(records, tiles);
    let mut slices = Vec::with_capacity(tiles as usize);
    let mut rest = records;
    for t in 0..tiles as usize {
        let (head, tail) = rest.split_at_mut((starts[t + 1] - starts[t]) as usize);
        if head.len() > 1 {
            slices.push(head);
        }
        rest = tail;
    }
    // Keys almost never tie: compare the rest of a record only when they do.
    slices
        .par_iter_mut()
        .for_each(|s| s.sort_unstable_by(|a, b| a.key.cmp(&b.key).then_with(|| a.order().cmp(&b.order()))));
    starts
}

/// American flag sort by tile: permutes in place so each tile's records are contiguous.
fn partition_by_tile(records: &mut [Record], tiles: u32) -> Vec<u64> {
    let mut counts = vec![0u64; tiles as usize + 1];
    for r in records.iter() {
        counts[key_tile(r.key) as usize] += 1;
    }
    let mut starts = vec![0u64; tiles as usize + 1];
    for t in 0..tiles as usize {
        starts[t + 1] = starts[t] + counts[t];
    }
    let mut next: Vec<u64> = starts[..tiles as usize].to_vec();
    for t in 0..tiles as usize {
        while next[t] < starts[t + 1] {
            let i = next[t] as usize;
            let home = key_tile(records[i].key) as usize;
            if home == t {
                next[t] += 1;
            } else {
                records.swap(i, next[home] as usize);
                next[home] += 1;
            }
        }
    }
    starts
}

/// Every record, sorted: a memory run and any spilled runs.
pub struct SortedRecords {
    memory: Vec<Record>,
    memory_starts: Vec<u64>,
    runs: Vec<Run>,
    /// Keeps the spill folder (and its files) until reading is done.
    _spill: Option<SpillDir>,
    pub stats: SortStats,
}

impl SortedRecords {
    /// How many records tiles `tiles` have.
    pub fn count(&self, tiles: Range<u32>) -> u64 {
        let m = self.memory_starts[tiles.end as usize] - self.memory_starts[tiles.start as usize];
        m + self.runs.iter().map(|r| r.count(tiles.clone())).sum::<u64>()
    }

    pub fn runs(&self) -> usize {
        self.runs.len()
    }

    /// The records of `tiles` in drawing order; each spilled run is read a block
    /// at a time ([`crate::render::spill::BLOCK_RECORDS`] records).
    pub fn merge(&self, tiles: Range<u32>) -> Result<Merge<'_>, SpillError> {
        let a = self.memory_starts[tiles.start as usize] as usize;
        let b = self.memory_starts[tiles.end as usize] as usize;
        let mut readers = Vec::new();
        for run in &self.runs {
            if run.count(tiles.clone()) > 0 {
                readers.push(run.reader(tiles.clone())?);
            }
        }
        Merge::new(&self.memory[a..b], readers)
    }
}

/// A k-way merge of sorted sources.
pub struct Merge<'a> {
    memory: std::slice::Iter<'a, Record>,
    readers: Vec<RunReader<'a>>,
    scratch: BlockScratch,
    /// The current record of each source (0 = memory, 1.. = readers).
    heads: Vec<Option<Record>>,
    heap: BinaryHeap<Reverse<(Order, usize)>>,
}

impl<'a> Merge<'a> {
    fn new(memory: &'a [Record], readers: Vec<RunReader<'a>>) -> Result<Merge<'a>, SpillError> {
        let mut m = Merge {
            memory: memory.iter(),
            heads: vec![None; readers.len() + 1],
            readers,
            scratch: BlockScratch::default(),
            heap: BinaryHeap::new(),
        };
        // A single source is read straight through; only a real merge primes the heap.
        if !m.readers.is_empty() {
            for source in 0..m.heads.len() {
                m.advance(source)?;
            }
        }
        Ok(m)
    }

    fn advance(&mut self, source: usize) -> Result<(), SpillError> {
        let next = if source == 0 {
            self.memory.next().copied()
        } else {
            self.readers[source - 1].next_record(&mut self.scratch)?
        };
        if let Some(r) = next {
            self.heap.push(Reverse((r.order(), source)));
        }
        self.heads[source] = next;
        Ok(())
    }

    /// The next record in drawing order.
    pub fn next_record(&mut self) -> Result<Option<Record>, SpillError> {
        if self.readers.is_empty() {
            // One source: no heap needed.
            return Ok(self.memory.next().copied());
        }
        let Some(Reverse((_, source))) = self.heap.pop() else { return Ok(None) };
        let r = self.heads[source].expect("heap entries have heads");
        self.advance(source)?;
        Ok(Some(r))
    }
}

/// A record of `tile` at `depth` whose start point encodes `id` (below 2^20).
#[cfg(test)]
fn test_record(tile: u32, depth: f32, id: u64, back_to_front: bool) -> Record {
    use glam::{Vec2, Vec3};
    let p0 = Vec2::new((id % 1024) as f32, (id >> 10) as f32) / 32.0;
    let d = crate::render::record::Drawn {
        p0,
        p1: p0 + Vec2::ONE,
        inv_z0: 1.0 / depth,
        inv_z1: 1.0 / depth,
        h0: 0.1,
        h1: 0.1,
        c0: Vec3::ZERO,
        c1: Vec3::ZERO,
        first: false,
    };
    Record::new(tile, Vec2::ZERO, &d, back_to_front)
}

/// The id [`test_record`] encoded.
#[cfg(test)]
fn test_id(r: &Record) -> u64 {
    let p = r.drawn(glam::Vec2::ZERO).p0 * 32.0;
    p.x as u64 + ((p.y as u64) << 10)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(tile: u32, depth: f32, id: u64) -> Record {
        super::test_record(tile, depth, id, true)
    }

    fn id_of(r: &Record) -> u64 {
        super::test_id(r)
    }

    fn pseudo_random(n: usize, tiles: u32) -> Vec<Record> {
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        (0..n)
            .map(|i| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                rec((x % u64::from(tiles)) as u32, ((x >> 20) % 50) as f32 * 0.1 + 0.1, i as u64)
            })
            .collect()
    }

    fn drain(s: &SortedRecords, tiles: Range<u32>) -> Vec<Record> {
        let mut m = s.merge(tiles).unwrap();
        let mut out = Vec::new();
        while let Some(r) = m.next_record().unwrap() {
            out.push(r);
        }
        out
    }

    #[test]
    fn records_order_by_tile_then_back_to_front_then_their_bits() {
        let mut r = vec![rec(1, 2.0, 0), rec(0, 1.0, 5), rec(0, 3.0, 9), rec(0, 1.0, 2), rec(2, 1.0, 1)];
        let starts = sort_in_place(&mut r, 4);
        let got: Vec<(u32, u64)> = r.iter().map(|x| (key_tile(x.key), id_of(x))).collect();
        assert_eq!(got, vec![(0, 9), (0, 2), (0, 5), (1, 0), (2, 1)]);
        assert_eq!(starts, vec![0, 3, 4, 5, 5]);
    }

    #[test]
    fn spilled_and_in_memory_sorts_give_the_same_stream() {
        let input = pseudo_random(20_000, 37);
        let dir = tempfile::tempdir().unwrap();
        let settings = SpillSettings { dir: dir.path().to_path_buf(), limit: None };
        let mut want = input.clone();
        want.sort_by_key(Record::order);
        for (buffer, batch) in [(1 << 30, 20_000), (1500 * RECORD_BYTES as u64, 333), (1024 * RECORD_BYTES as u64, 7)] {
            let mut sorter = Sorter::new(37, buffer, settings.clone());
            for b in input.chunks(batch) {
                sorter.push(b).unwrap();
            }
            let sorted = sorter.finish();
            let mut got = Vec::new();
            for row in 0..37 {
                assert_eq!(sorted.count(row..row + 1), want.iter().filter(|r| key_tile(r.key) == row).count() as u64);
                got.extend(drain(&sorted, row..row + 1));
            }
            let first_bad = got.iter().zip(&want).position(|(a, b)| a != b);
            assert!(
                got.len() == want.len() && first_bad.is_none(),
                "buffer {buffer}, {} runs: {} vs {} records, first difference at {first_bad:?}",
                sorted.runs(),
                got.len(),
                want.len()
            );
            assert!(drain(&sorted, 0..37) == want, "a merge over all tiles gives the same stream");
        }
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "spill folders are removed");
    }

    #[test]
    fn a_spill_past_the_limit_is_a_clean_error() {
        let dir = tempfile::tempdir().unwrap();
        let settings = SpillSettings { dir: dir.path().to_path_buf(), limit: Some(10_000) };
        let mut sorter = Sorter::new(4, 1024 * RECORD_BYTES as u64, settings);
        let e = pseudo_random(10_000, 4).chunks(100).try_for_each(|b| sorter.push(b)).unwrap_err();
        assert!(e.to_string().contains("spill limit"), "{e}");
        drop(sorter);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }
}

#[cfg(test)]
mod partition_and_merge_tests {
    use super::*;
    use super::{test_id, test_record as rec};

    /// `n` records in tiles 0, 2 and 6 of 7 (the others empty), in a scrambled order.
    fn scrambled(n: u64) -> Vec<Record> {
        (0..n).map(|i| rec([0, 2, 6][(i * 7 % 3) as usize], ((i * 37) % 11) as f32 + 1.0, i, true)).collect()
    }

    #[test]
    fn partitioning_makes_each_tiles_records_contiguous_and_keeps_every_record() {
        let mut r = scrambled(1000);
        let want_counts = [0u32, 2, 6].map(|t| r.iter().filter(|x| key_tile(x.key) == t).count() as u64);
        let starts = partition_by_tile(&mut r, 7);
        let (n0, n2, n6) = (want_counts[0], want_counts[1], want_counts[2]);
        assert_eq!(starts, [0, n0, n0, n0 + n2, n0 + n2, n0 + n2, n0 + n2, n0 + n2 + n6]);
        for t in 0..7 {
            let part = &r[starts[t] as usize..starts[t + 1] as usize];
            assert!(part.iter().all(|x| key_tile(x.key) == t as u32), "tile {t}");
        }
        let mut ids: Vec<u64> = r.iter().map(test_id).collect();
        ids.sort_unstable();
        assert_eq!(ids, (0..1000).collect::<Vec<_>>(), "a permutation");
    }

    #[test]
    fn front_to_back_keys_sort_near_first_and_equal_depths_in_reverse() {
        let depths_ids = [(2.0, 5), (1.0, 1), (2.0, 3), (1.0, 4), (3.0, 2)];
        let order = |back_to_front: bool| {
            let mut r: Vec<Record> = depths_ids.iter().map(|&(d, i)| rec(0, d, i, back_to_front)).collect();
            sort_in_place(&mut r, 1);
            r.iter().map(|x| (x.drawn(glam::Vec2::ZERO).depth(), test_id(x))).collect::<Vec<_>>()
        };
        let back = order(true);
        assert_eq!(back, [(3.0, 2), (2.0, 3), (2.0, 5), (1.0, 1), (1.0, 4)]);
        let mut front = order(false);
        front.reverse();
        assert_eq!(front, back, "front to back is exactly back to front reversed");
    }

    #[test]
    fn a_full_buffer_spills_and_the_last_part_stays_in_memory() {
        let dir = tempfile::tempdir().unwrap();
        let settings = SpillSettings { dir: dir.path().to_path_buf(), limit: None };
        // A budget under 1024 records still holds 1024.
        let mut sorter = Sorter::new(7, 0, settings.clone());
        assert_eq!(sorter.stats.buffer_records, 1024);
        sorter.push(&scrambled(1023)).unwrap();
        assert_eq!(sorter.stats.runs_spilled, 0);
        sorter.push(&scrambled(1)).unwrap();
        assert_eq!((sorter.stats.runs_spilled, sorter.buffer.len()), (1, 0), "exactly full spills");
        sorter.push(&scrambled(1500)).unwrap();
        let sorted = sorter.finish();
        assert_eq!((sorted.runs(), sorted.memory.len(), sorted.count(0..7)), (2, 1500 - 1024, 2524));
    }

    #[test]
    fn a_merge_over_some_tiles_reads_just_their_records_from_every_run_in_order() {
        let dir = tempfile::tempdir().unwrap();
        let settings = SpillSettings { dir: dir.path().to_path_buf(), limit: None };
        let input = scrambled(5000);
        let mut sorter = Sorter::new(7, 0, settings);
        for batch in input.chunks(333) {
            sorter.push(batch).unwrap();
        }
        let sorted = sorter.finish();
        assert!(sorted.runs() >= 4, "{} runs", sorted.runs());
        for tiles in [1..3, 2..7, 3..6, 0..7] {
            let mut want: Vec<Record> = input.iter().filter(|r| tiles.contains(&key_tile(r.key))).copied().collect();
            want.sort_by_key(Record::order);
            let mut merge = sorted.merge(tiles.clone()).unwrap();
            let mut got = Vec::new();
            while let Some(r) = merge.next_record().unwrap() {
                got.push(r);
            }
            assert_eq!(sorted.count(tiles.clone()), want.len() as u64, "{tiles:?}");
            assert!(got == want, "{tiles:?}: {} records, want {}", got.len(), want.len());
        }
        assert_eq!(sorted.count(3..6), 0, "tiles 3 to 5 are empty");
    }
}
