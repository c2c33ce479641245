//! Camera bands: the tile rows a frame's records are made, sorted and blended in,
//! one band after another.
//!
//! Input: the project stage's input (the chunk states of the cull stage, the tile
//! grid and the span being rendered), the sort buffer's capacity and the disk room
//! for spills. Output: bands of consecutive tile rows that cover the span.
//!
//! Why: a frame's records take about 32 bytes × 2.7 per segment of dense hair, so a
//! billion segments make some 85 GB of them, more than the disk of a machine like
//! ours holds. In bands, each band's records are made, sorted (spilling what the
//! buffer cannot hold) and blended, and its spill is deleted before the next band
//! starts: the disk holds one band's spill at most. A frame whose records fit the
//! buffer and the room is one band, as before.
//!
//! Each band is a cropped render of the frame's tile grid (see the pipeline's doc):
//! a chunk whose screen reach misses the band is not read, a segment that cannot
//! reach the band's tiles is neither shaded nor binned, and each tile is blended from
//! the same records in the same order as in one pass, so the image is bit-identical
//! whatever the bands. Cost: a chunk reaching several bands is read, decoded and
//! moved to camera space once per band; only the segments that reach a band's edge
//! are shaded twice.
//!
//! The plan: when the visible chunks' segments, at twice [`RECORDS_PER_SEGMENT`]
//! records each, may outgrow a band (a bound from the chunk table alone), every
//! [`SAMPLE_EVERY`]th strand of every visible chunk is projected and binned
//! without shading ([`project::count_records`]), and its records per tile row,
//! scaled up, are cut into as few bands as fit a band's capacity, as even as that
//! allows. A band's capacity is the sort buffer and as many more whole buffers as
//! the room holds spilled ([`capacity`]): the sorter spills a full buffer as one
//! run, so where the room is less than one run a band must not spill at all
//! (planned as the buffer plus the room, 64 MiB of spill a band at 10 M segments
//! failed on its first run, 88 MB). A band that makes more records than planned
//! spills more (the external sort is still there for what a band cannot hold); the
//! default room is most of the free disk (¾) and spills are planned at the lowest
//! compression measured ([`SPILL_RATIO`]), so a band may outgrow its plan by a
//! third before the disk fills. The sample overestimates: it does not test records
//! against the scene's depth (36.9 M records sampled for 26.6 M made at 10 M
//! segments).
//! Cost of the sample: decoding every visible chunk once more, and an eighth of
//! the projection and binning, without shading.
//!
//! Measured, on the 10 M-segment scene of `hairbench scale` at a 256 MiB budget, one
//! sitting: one pass spilling its 768 MiB (uncompressed, then) took 25.2 s;
//! bands sized to spill at most 64 MiB each (six; `--spill-limit 64MiB`) took 35.9 s,
//! the same bits. The chunks there are as tall as the hair, so every band read
//! nearly all of them (57 M segments read for 10 M, 19 M points shaded for 9.9 M).
//! Again in stop 24, with whole buffers planned: `--spill-limit 64MiB` made six bands
//! that spill nothing, 45.0 s against one pass's 32.7 s (343 MiB spilled).
//! So bands are kept for what the disk cannot hold, and a frame that fits spills.
//!
//! Rejected alternative: planning from the chunks' screen boxes alone (each chunk's
//! segments spread evenly over the tile rows its box reaches). A chunk's records are
//! not spread evenly over those rows: on the 10 M-segment scene of `hairbench
//! scale`, bands planned so for 64 MiB of spill each spilled more than that in the
//! first band.

use crate::render::cull::ChunkState;
use crate::render::error::RenderError;
use crate::render::project::{self, ProjectInput};
use crate::render::setup::FrameSetup;
use crate::render::tiles::TileSpan;
use rayon::prelude::*;

/// Records a segment makes, on average, for the first bound: what the
/// densest generated hair of `hairbench scale` makes at 1920 × 1080 with 32-pixel
/// tiles (2.7), rounded up.
pub const RECORDS_PER_SEGMENT: f64 = 3.0;
/// One strand in this many (of each chunk) is binned to plan the bands.
pub const SAMPLE_EVERY: u64 = 8;
/// How many bytes of records a spilled byte holds, planned: spilled runs are
/// compressed ([`crate::render::spill`]), 2.27× on the generated hair of
/// `hairbench scale` and 1.49× on USC's harolongo at 128 × 128; planned at the lower.
pub const SPILL_RATIO: f64 = 1.5;

/// The bands of `input.span`'s tile rows, each planned to make at most `capacity`
/// records; one band where they all fit.
pub fn plan(input: &ProjectInput<'_>, capacity: u64) -> Result<Vec<TileSpan>, RenderError> {
    let span = input.span;
    let upper = visible_segments(input.setup, input.chunks) * 2.0 * RECORDS_PER_SEGMENT;
    if upper <= capacity as f64 {
        return Ok(vec![span]);
    }
    let sampled = sample_rows(input, SAMPLE_EVERY)?;
    let rows: Vec<f64> = sampled.iter().map(|&r| (r * SAMPLE_EVERY) as f64).collect();
    Ok(cut(&rows, capacity as f64)
        .into_iter()
        .map(|r| TileSpan { ty0: span.ty0 + r.start, ty1: span.ty0 + r.end, ..span })
        .collect())
}

/// Records per tile row of the span that every `every`th strand of every visible
/// chunk makes.
fn sample_rows(input: &ProjectInput<'_>, every: u64) -> Result<Vec<u64>, RenderError> {
    let rows = input.span.rows() as usize;
    let add = |mut a: Vec<u64>, b: Vec<u64>| {
        a.iter_mut().zip(&b).for_each(|(x, y)| *x += y);
        a
    };
    let mut total = vec![0u64; rows];
    for (layer, hair) in input.setup.hair.iter().enumerate() {
        let states = &input.chunks[layer];
        let chunks: Vec<usize> = (0..states.len()).filter(|&c| states[c] == ChunkState::Visible).collect();
        let counts = chunks
            .par_iter()
            .map_init(crate::render::setup::StrandScratch::default, |scratch, &c| {
                crate::render::error::check(input.cancel)?;
                let mut counts = vec![0u64; rows];
                let mut strand = 0u64;
                hair.for_each_strand(c, scratch, |s| {
                    if strand.is_multiple_of(every) {
                        project::count_records(input, &s, &mut counts);
                    }
                    strand += 1;
                })?;
                Ok::<_, RenderError>(counts)
            })
            .try_reduce(|| vec![0u64; rows], |a, b| Ok(add(a, b)))?;
        total = add(total, counts);
    }
    Ok(total)
}

/// The records a band may make: what the sort buffer holds (`buffer` records), and
/// as many more whole buffers as fit the disk at `dir` — three quarters of its free
/// space, or `limit` if that is less — at [`SPILL_RATIO`] records' bytes per byte
/// spilled.
/// Whole buffers, because the sorter spills a full buffer as one run: a band of
/// `r` records spills ⌊r / buffer⌋ runs of a buffer each, so with less room than
/// one run takes, a band must not spill at all.
pub fn capacity(buffer: u64, dir: &std::path::Path, limit: Option<u64>) -> u64 {
    let free = free_bytes(dir).map_or(u64::MAX, |f| f / 4 * 3);
    let room = limit.map_or(free, |l| l.min(free));
    let run_bytes = buffer as f64 * crate::render::record::RECORD_BYTES as f64 / SPILL_RATIO;
    let runs = (room as f64 / run_bytes) as u64;
    runs.saturating_add(1).saturating_mul(buffer) - 1
}

/// Bytes an unprivileged process may still write on the file system of `dir`.
fn free_bytes(dir: &std::path::Path) -> Option<u64> {
    let s = rustix::fs::statvfs(dir).ok()?;
    Some(s.f_bavail.saturating_mul(s.f_frsize))
}

/// Segments of the visible chunks (for a cropped render, those the cull stage
/// left visible for its region).
fn visible_segments(setup: &FrameSetup<'_>, states: &[Vec<ChunkState>]) -> f64 {
    let mut segments = 0.0;
    for (h, layer) in setup.hair.iter().zip(states) {
        for (entry, st) in h.layer.file.chunks().iter().zip(layer) {
            if *st == ChunkState::Visible {
                segments += f64::from(entry.point_count.saturating_sub(entry.strand_count));
            }
        }
    }
    segments
}

/// Consecutive runs of `rows` (their records) covering all of them: as few as
/// runs of at most `capacity` need (a row alone may hold more), and among those the
/// most even — the smallest share a run may hold that needs no more runs, by
/// bisection.
fn cut(rows: &[f64], capacity: f64) -> Vec<std::ops::Range<u32>> {
    let fewest = greedy(rows, capacity).len();
    let total: f64 = rows.iter().sum();
    let (mut lo, mut hi) = ((total / fewest.max(1) as f64).min(capacity), capacity);
    for _ in 0..48 {
        let mid = 0.5 * (lo + hi);
        if greedy(rows, mid).len() <= fewest {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    greedy(rows, hi)
}

/// Consecutive runs of `rows` covering all of them, each holding at most `share`
/// or one row: the fewest such runs (a run ends only where the next row would not fit).
fn greedy(rows: &[f64], share: f64) -> Vec<std::ops::Range<u32>> {
    let mut out = Vec::new();
    let (mut start, mut held) = (0u32, 0.0f64);
    for (i, &r) in rows.iter().enumerate() {
        let i = i as u32;
        if i > start && held + r > share {
            out.push(start..i);
            (start, held) = (i, 0.0);
        }
        held += r;
    }
    if !rows.is_empty() {
        out.push(start..rows.len() as u32);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The records `project` makes per tile row of the frame.
    fn projected_rows(input: &ProjectInput<'_>) -> Vec<u64> {
        let rows = std::sync::Mutex::new(vec![0u64; input.span.rows() as usize]);
        let emit = |mut batch: Vec<crate::render::record::Record>| {
            let mut rows = rows.lock().unwrap();
            for r in batch.drain(..) {
                rows[(crate::render::record::key_tile(r.key) / input.tiles.columns) as usize] += 1;
            }
            Ok(batch)
        };
        project::project(input, &emit).unwrap();
        rows.into_inner().unwrap()
    }

    #[test]
    fn the_sample_of_every_strand_counts_the_records_projection_makes() {
        let text = "[camera]\norigin = [0, 0, 0.6]\ntarget = [0, 0, 0]\nfov_y_deg = 40\nwidth = 80\nheight = 120\n\
                    [[hair]]\ngenerate = { preset = \"paper\", strands = 3000 }\n";
        let scene = crate::scene::parse(text, std::path::Path::new("bands.toml")).unwrap();
        let setup = FrameSetup::new(&scene);
        let tiles = crate::render::tiles::Tiles::new(80, 120, 16).unwrap();
        let chunks = crate::render::cull::classify(&setup, None, &mut Default::default());
        let cancel = crate::cancel::CancelToken::new();
        let input = ProjectInput {
            setup: &setup,
            shadows: &[],
            tiles,
            span: tiles.span(crate::image::region::Region::whole(80, 120)),
            back_to_front: true,
            chunks: &chunks,
            tile_depths: None,
            skips: crate::render::settings::Skips::ALL,
            lod: None,
            cancel: &cancel,
        };
        let want = projected_rows(&input);
        assert!(want.iter().filter(|&&r| r > 0).count() > 4, "{want:?}");
        assert_eq!(sample_rows(&input, 1).unwrap(), want);
        let eighth: u64 = sample_rows(&input, 8).unwrap().iter().sum();
        let all: u64 = want.iter().sum();
        assert!((eighth * 8).abs_diff(all) * 5 < all, "{eighth} × 8 against {all}");
    }

    #[test]
    fn a_band_holds_the_buffer_and_the_whole_runs_the_room_holds() {
        let dir = std::env::temp_dir();
        let records = (1u64 << 20) / crate::render::record::RECORD_BYTES as u64;
        // A run of 1 MiB of records spills about 0.67 MiB.
        assert_eq!(capacity(records, &dir, Some(0)), records - 1);
        assert_eq!(capacity(records, &dir, Some(600 << 10)), records - 1, "no room for one run");
        assert_eq!(capacity(records, &dir, Some(700 << 10)), 2 * records - 1, "room for one run");
        assert_eq!(capacity(records, &dir, Some(9 << 20)), 14 * records - 1, "room for 13.5");
    }

    #[test]
    fn rows_that_fit_are_one_band() {
        assert_eq!(cut(&[1.0, 2.0, 3.0], 6.0), vec![0..3]);
        assert_eq!(cut(&[0.0; 4], 0.0), vec![0..4]);
        assert_eq!(cut(&[], 1.0), Vec::<std::ops::Range<u32>>::new());
    }

    #[test]
    fn bands_cover_every_row_once_as_few_and_as_even_as_the_capacity_allows() {
        let rows: Vec<f64> = (0..34).map(|i| f64::from((i * 7919) % 13)).collect();
        let total: f64 = rows.iter().sum();
        let held = |b: &std::ops::Range<u32>| rows[b.start as usize..b.end as usize].iter().sum::<f64>();
        for capacity in [12.0, 25.0, 60.0, total - 1.0] {
            let bands = cut(&rows, capacity);
            assert_eq!(bands[0].start, 0);
            assert_eq!(bands.last().unwrap().end, 34);
            for w in bands.windows(2) {
                assert_eq!(w[0].end, w[1].start);
            }
            // Greedy filling to the capacity needs the fewest bands; the cut needs no more.
            let fewest = greedy(&rows, capacity);
            assert_eq!(bands.len(), fewest.len(), "capacity {capacity}");
            let largest = |bs: &[std::ops::Range<u32>]| bs.iter().map(held).fold(0.0, f64::max);
            assert!(largest(&bands) <= capacity, "capacity {capacity}: {bands:?}");
            assert!(largest(&bands) <= largest(&fewest));
            assert!(largest(&bands) < 1.5 * total / bands.len() as f64, "capacity {capacity}: {bands:?}");
        }
        // Two bands, where filling runs to the even share (8) would make three.
        assert_eq!(cut(&[5.0, 5.0, 5.0, 1.0], 10.0), vec![0..2, 2..4]);
    }

    #[test]
    fn a_row_beyond_the_capacity_is_a_band_of_its_own() {
        assert_eq!(cut(&[1.0, 50.0, 1.0, 1.0], 10.0), vec![0..1, 1..2, 2..4]);
    }
}
