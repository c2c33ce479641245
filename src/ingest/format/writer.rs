//! Streaming writer of segment files.
//!
//! Strands are pushed one at a time into a window of at most
//! [`WriterOptions::window_points`] points. When the window is full it is sorted by
//! the Morton code of each strand's root (so chunk boxes are tight and culling can
//! skip whole chunks), cut into chunks of at most `chunk_points` points, encoded and
//! compressed in parallel, and appended to the file. Memory is bounded by the
//! window, whatever the number of strands: a billion-segment file streams through
//! the same few megabytes.
//!
//! Rejected alternative: one global Morton sort. It is tighter for inputs larger
//! than the window, but needs all roots in memory (or an external sort) before the
//! first chunk can be written; inputs are usually already spatially coherent in
//! stretches (scalp order, simulation order), which a window keeps.
//!
//! The output goes through [`crate::files::atomic`]: to `<name>.tmp-<pid>`, synced
//! and renamed when complete, so a file under its final name is always whole.
//! Dropping an unfinished writer removes the temporary file. Every push and every
//! chunk written checks [`crate::cancel`]: once a stop is requested (Ctrl-C,
//! SIGTERM) the writer returns [`FormatError::Interrupted`], and the caller's `?`
//! drops it, which removes the temporary file.

use super::FormatError;
use super::layout::{
    self, CHUNK_ENTRY_LEN, CHUNK_HAS_COLOURS, CHUNK_HAS_RADII, ChunkEntry, Codec, HEADER_LEN, Header,
    MAX_STRAND_POINTS, PayloadLayout,
};
use super::quantize;
use crate::files::atomic::AtomicFile;
use crate::geom::Bounds;
use glam::Vec3;
use rayon::prelude::*;
use std::io::{BufWriter, Cursor, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Settings of a [`SegmentFileWriter`].
#[derive(Clone, Debug)]
pub struct WriterOptions {
    /// The most points in one chunk (a strand longer than this gets a chunk of its own).
    pub chunk_points: u32,
    pub codec: Codec,
    /// How many points are buffered before a window is sorted and written.
    pub window_points: usize,
    /// Keep strands in the order they were pushed instead of Morton order (for
    /// per-frame caches whose strand order must match across frames).
    pub preserve_order: bool,
    /// The colour stored for strands without one in a chunk where others have one.
    pub default_colour: [f32; 3],
    /// Checked between strands and chunks: once cancelled, the writer stops with
    /// [`FormatError::Interrupted`] and removes its temporary.
    pub cancel: crate::cancel::CancelToken,
}

impl Default for WriterOptions {
    fn default() -> Self {
        WriterOptions {
            chunk_points: 1 << 16,
            codec: Codec::Raw,
            window_points: 1 << 22,
            preserve_order: false,
            default_colour: [0.5, 0.5, 0.5],
            cancel: crate::cancel::CancelToken::new(),
        }
    }
}

/// The radius of a strand's points.
#[derive(Clone, Copy, Debug)]
pub enum RadiusSpec<'a> {
    Constant(f32),
    PerPoint(&'a [f32]),
}

/// What a finished writer wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct WriteSummary {
    pub strands: u64,
    pub points: u64,
    pub segments: u64,
    pub chunks: u32,
    /// Strands pushed with fewer than two points, dropped.
    pub dropped_strands: u64,
    pub bytes: u64,
    pub bounds: Bounds,
}

struct PendingStrand {
    first_point: usize,
    count: u32,
    colour: Option<[f32; 3]>,
}

enum Sink {
    /// Dropped unfinished, the temporary file goes with it.
    File(BufWriter<AtomicFile>),
    Memory(Cursor<Vec<u8>>),
}

impl Sink {
    fn writer(&mut self) -> &mut dyn WriteSeek {
        match self {
            Sink::File(out) => out,
            Sink::Memory(c) => c,
        }
    }
}

trait WriteSeek: Write + Seek {}
impl<T: Write + Seek> WriteSeek for T {}

/// Writes a segment file strand by strand. Call [`finish`](Self::finish) to complete it.
pub struct SegmentFileWriter {
    sink: Option<Sink>,
    name: PathBuf,
    options: WriterOptions,
    points: Vec<Vec3>,
    radii: Vec<f32>,
    strands: Vec<PendingStrand>,
    table: Vec<ChunkEntry>,
    offset: u64,
    pushed: u64,
    dropped: u64,
    next_strand: u64,
    next_point: u64,
}

impl SegmentFileWriter {
    /// Starts writing to `path` (through a temporary name).
    pub fn create(path: &Path, options: WriterOptions) -> Result<SegmentFileWriter, FormatError> {
        let file = AtomicFile::create(path)?;
        Self::start(Sink::File(BufWriter::with_capacity(1 << 20, file)), path, options)
    }

    /// Writes into memory; [`finish_to_memory`](Self::finish_to_memory) returns the bytes.
    pub fn in_memory(name: &str, options: WriterOptions) -> Result<SegmentFileWriter, FormatError> {
        Self::start(Sink::Memory(Cursor::new(Vec::new())), Path::new(name), options)
    }

    fn start(sink: Sink, name: &Path, mut options: WriterOptions) -> Result<SegmentFileWriter, FormatError> {
        options.chunk_points = options.chunk_points.clamp(2, MAX_STRAND_POINTS);
        options.window_points = options.window_points.max(options.chunk_points as usize);
        let mut w = SegmentFileWriter {
            sink: Some(sink),
            name: name.to_path_buf(),
            options,
            points: Vec::new(),
            radii: Vec::new(),
            strands: Vec::new(),
            table: Vec::new(),
            offset: 0,
            pushed: 0,
            dropped: 0,
            next_strand: 0,
            next_point: 0,
        };
        // Placeholder header; the real one is written by `finish`.
        w.write_all(&[0u8; HEADER_LEN])?;
        Ok(w)
    }

    /// Adds one strand. Strands with fewer than two points are dropped and counted.
    pub fn push_strand(
        &mut self,
        points: &[Vec3],
        radius: RadiusSpec<'_>,
        colour: Option<[f32; 3]>,
    ) -> Result<(), FormatError> {
        self.check_stop()?;
        let index = self.pushed;
        self.pushed += 1;
        let bad = |what: String| FormatError::BadStrand { path: self.name.clone(), strand: index, what };
        if points.len() < 2 {
            self.dropped += 1;
            return Ok(());
        }
        if points.len() > MAX_STRAND_POINTS as usize {
            return Err(bad(format!("{} points exceed the limit of {MAX_STRAND_POINTS}", points.len())));
        }
        if let Some(k) = points.iter().position(|p| !p.is_finite()) {
            return Err(bad(format!("point {k} is not finite: {}", points[k])));
        }
        if let RadiusSpec::PerPoint(r) = radius
            && r.len() != points.len()
        {
            return Err(bad(format!("{} radii for {} points", r.len(), points.len())));
        }
        let radius_at = |k: usize| match radius {
            RadiusSpec::Constant(r) => r,
            RadiusSpec::PerPoint(r) => r[k],
        };
        if let Some(k) = (0..points.len()).find(|&k| !(radius_at(k).is_finite() && radius_at(k) >= 0.0)) {
            return Err(bad(format!("radius {} at point {k} is negative or not finite", radius_at(k))));
        }
        if let Some(c) = colour
            && !c.iter().all(|v| v.is_finite())
        {
            return Err(bad(format!("colour {c:?} is not finite")));
        }
        self.strands.push(PendingStrand { first_point: self.points.len(), count: points.len() as u32, colour });
        self.points.extend_from_slice(points);
        self.radii.extend((0..points.len()).map(radius_at));
        if self.points.len() >= self.options.window_points {
            self.flush_window()?;
        }
        Ok(())
    }

    /// Strands pushed so far that will be written (those with two points or more).
    pub fn strands_kept(&self) -> u64 {
        self.pushed - self.dropped
    }

    /// Strands pushed so far with fewer than two points, dropped.
    pub fn strands_dropped(&self) -> u64 {
        self.dropped
    }

    /// Completes the file, syncs it and renames it to its final name.
    pub fn finish(mut self) -> Result<WriteSummary, FormatError> {
        let summary = self.write_tail()?;
        match self.sink.take() {
            // A failure drops the file, which removes the temporary.
            Some(Sink::File(out)) => {
                let file = out.into_inner().map_err(|e| FormatError::io(&self.name, e.into_error()))?;
                file.commit()?;
            }
            Some(Sink::Memory(_)) => unreachable!("in-memory writers finish with finish_to_memory"),
            None => {}
        }
        Ok(summary)
    }

    /// Completes an in-memory file and returns its bytes.
    pub fn finish_to_memory(mut self) -> Result<(Vec<u8>, WriteSummary), FormatError> {
        let summary = self.write_tail()?;
        match self.sink.take() {
            Some(Sink::Memory(c)) => Ok((c.into_inner(), summary)),
            _ => unreachable!("file writers finish with finish"),
        }
    }

    fn write_tail(&mut self) -> Result<WriteSummary, FormatError> {
        self.flush_window()?;
        let mut table = vec![0u8; self.table.len() * CHUNK_ENTRY_LEN];
        for (entry, out) in self.table.iter().zip(table.chunks_exact_mut(CHUNK_ENTRY_LEN)) {
            entry.encode(out);
        }
        let chunk_table_offset = self.offset;
        self.write_all(&table)?;
        let bounds = self.table.iter().fold(Bounds::EMPTY, |b, c| b.union(&c.bounds));
        let (min_radius, max_radius) =
            self.table.iter().fold((f32::INFINITY, 0.0f32), |(lo, hi), c| (lo.min(c.min_radius), hi.max(c.max_radius)));
        let mut flags = 0;
        if self.table.iter().any(super::layout::ChunkEntry::has_radii) {
            flags |= layout::FLAG_RADIUS_PER_POINT;
        }
        if self.table.iter().any(super::layout::ChunkEntry::has_colours) {
            flags |= layout::FLAG_COLOUR_PER_STRAND;
        }
        let empty = self.table.is_empty();
        let header = Header {
            version: layout::VERSION,
            flags,
            strand_count: self.next_strand,
            point_count: self.next_point,
            segment_count: self.next_point - self.next_strand,
            chunk_count: self.table.len() as u32,
            max_chunk_points: self.options.chunk_points,
            bounds: if empty { Bounds::new(Vec3::ZERO, Vec3::ZERO) } else { bounds },
            min_radius: if empty { 0.0 } else { min_radius },
            max_radius,
            default_colour: self.options.default_colour,
            chunk_table_offset,
            chunk_table_crc: crc32fast::hash(&table),
        };
        let name = self.name.clone();
        let w = self.sink.as_mut().expect("sink present until finish").writer();
        w.seek(SeekFrom::Start(0))
            .and_then(|_| w.write_all(&header.encode()))
            .and_then(|()| w.flush())
            .map_err(|e| FormatError::io(&name, e))?;
        Ok(WriteSummary {
            strands: header.strand_count,
            points: header.point_count,
            segments: header.segment_count,
            chunks: header.chunk_count,
            dropped_strands: self.dropped,
            bytes: chunk_table_offset + table.len() as u64,
            bounds: header.bounds,
        })
    }

    fn check_stop(&self) -> Result<(), FormatError> {
        if self.options.cancel.is_cancelled() {
            Err(FormatError::Interrupted { path: self.name.clone() })
        } else {
            Ok(())
        }
    }

    fn write_all(&mut self, bytes: &[u8]) -> Result<(), FormatError> {
        let name = self.name.clone();
        let w = self.sink.as_mut().expect("sink present until finish").writer();
        w.write_all(bytes).map_err(|e| FormatError::io(&name, e))?;
        self.offset += bytes.len() as u64;
        Ok(())
    }

    /// Sorts the window, cuts it into chunks, encodes them in parallel and appends them.
    fn flush_window(&mut self) -> Result<(), FormatError> {
        if self.strands.is_empty() {
            return Ok(());
        }
        let order = self.window_order();
        let groups = cut_chunks(&order, &self.strands, self.options.chunk_points);
        let window = WindowView { points: &self.points, radii: &self.radii, strands: &self.strands };
        let codec = self.options.codec;
        let default_colour = self.options.default_colour;
        let encoded: Vec<EncodedChunk> =
            groups.par_iter().map(|g| encode_chunk(&window, g, codec, default_colour)).collect();
        for chunk in encoded {
            self.check_stop()?;
            let mut entry = chunk.entry;
            entry.first_strand = self.next_strand;
            entry.first_point = self.next_point;
            entry.offset = self.offset;
            self.next_strand += u64::from(entry.strand_count);
            self.next_point += u64::from(entry.point_count);
            self.write_all(&chunk.stored)?;
            self.table.push(entry);
        }
        self.points.clear();
        self.radii.clear();
        self.strands.clear();
        Ok(())
    }

    /// Strand indices of the window in Morton order of their roots (ties by push order).
    fn window_order(&self) -> Vec<u32> {
        let mut order: Vec<u32> = (0..self.strands.len() as u32).collect();
        if self.options.preserve_order {
            return order;
        }
        let mut roots = Bounds::EMPTY;
        for s in &self.strands {
            roots.extend(self.points[s.first_point]);
        }
        let scale = roots.extent().max(Vec3::splat(f32::MIN_POSITIVE)).recip() * 2_097_151.0;
        let codes: Vec<u64> = self
            .strands
            .iter()
            .map(|s| {
                let q = ((self.points[s.first_point] - roots.min) * scale).clamp(Vec3::ZERO, Vec3::splat(2_097_151.0));
                morton3(q.x as u32, q.y as u32, q.z as u32)
            })
            .collect();
        order.sort_by_key(|&i| (codes[i as usize], i));
        order
    }
}

/// Spreads the low 21 bits of `v` to every third bit.
fn spread3(v: u32) -> u64 {
    let mut x = u64::from(v) & 0x1f_ffff;
    x = (x | x << 32) & 0x1f_0000_0000_ffff;
    x = (x | x << 16) & 0x1f_0000_ff00_00ff;
    x = (x | x << 8) & 0x100f_00f0_0f00_f00f;
    x = (x | x << 4) & 0x10c3_0c30_c30c_30c3;
    x = (x | x << 2) & 0x1249_2492_4924_9249;
    x
}

fn morton3(x: u32, y: u32, z: u32) -> u64 {
    spread3(x) | spread3(y) << 1 | spread3(z) << 2
}

/// Splits strands (in `order`) into runs of at most `limit` points, each at least one strand.
fn cut_chunks(order: &[u32], strands: &[PendingStrand], limit: u32) -> Vec<Vec<u32>> {
    let mut groups = Vec::new();
    let mut current = Vec::new();
    let mut points = 0u32;
    for &i in order {
        let n = strands[i as usize].count;
        if !current.is_empty() && points + n > limit {
            groups.push(std::mem::take(&mut current));
            points = 0;
        }
        current.push(i);
        points += n;
    }
    if !current.is_empty() {
        groups.push(current);
    }
    groups
}

struct WindowView<'a> {
    points: &'a [Vec3],
    radii: &'a [f32],
    strands: &'a [PendingStrand],
}

struct EncodedChunk {
    entry: ChunkEntry,
    stored: Vec<u8>,
}

fn encode_chunk(window: &WindowView<'_>, group: &[u32], codec: Codec, default_colour: [f32; 3]) -> EncodedChunk {
    let strands: Vec<&PendingStrand> = group.iter().map(|&i| &window.strands[i as usize]).collect();
    let point_count: u32 = strands.iter().map(|s| s.count).sum();
    let ranges = || strands.iter().map(|s| s.first_point..s.first_point + s.count as usize);
    let mut bounds = Bounds::EMPTY;
    let (mut min_radius, mut max_radius) = (f32::INFINITY, 0.0f32);
    for r in ranges() {
        for p in &window.points[r.clone()] {
            bounds.extend(*p);
        }
        for &rad in &window.radii[r] {
            min_radius = min_radius.min(rad);
            max_radius = max_radius.max(rad);
        }
    }
    let mut layout = 0;
    if min_radius != max_radius {
        layout |= CHUNK_HAS_RADII;
    }
    if strands.iter().any(|s| s.colour.is_some()) {
        layout |= CHUNK_HAS_COLOURS;
    }
    let sections = PayloadLayout::new(strands.len() as u32, point_count, layout).expect("chunk bounded by limits");
    let mut raw = Vec::with_capacity(sections.total);
    for s in &strands {
        raw.extend_from_slice(&s.count.to_le_bytes());
    }
    let extent = bounds.extent();
    for r in ranges() {
        for p in &window.points[r] {
            for (x, (lo, e)) in p.to_array().into_iter().zip(bounds.min.to_array().into_iter().zip(extent.to_array())) {
                raw.extend_from_slice(&quantize::quantize(x, lo, e).to_le_bytes());
            }
        }
    }
    if layout & CHUNK_HAS_RADII != 0 {
        for r in ranges() {
            for &rad in &window.radii[r] {
                raw.extend_from_slice(&quantize::quantize(rad, min_radius, max_radius - min_radius).to_le_bytes());
            }
        }
    }
    if layout & CHUNK_HAS_COLOURS != 0 {
        for s in &strands {
            for c in s.colour.unwrap_or(default_colour) {
                raw.extend_from_slice(&c.to_le_bytes());
            }
        }
    }
    debug_assert_eq!(raw.len(), sections.total);
    let raw_size = raw.len() as u32;
    let (codec, stored) = match codec {
        Codec::Zstd(level) => match zstd::bulk::compress(&raw, level) {
            Ok(z) if z.len() < raw.len() => (codec, z),
            _ => (Codec::Raw, raw),
        },
        Codec::Raw => (Codec::Raw, raw),
    };
    let entry = ChunkEntry {
        first_strand: 0,
        first_point: 0,
        strand_count: strands.len() as u32,
        point_count,
        bounds,
        min_radius,
        max_radius,
        offset: 0,
        stored_size: stored.len() as u32,
        raw_size,
        codec,
        layout,
        crc: crc32fast::hash(&stored),
    };
    EncodedChunk { entry, stored }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn morton_interleaves_bits() {
        assert_eq!(morton3(1, 0, 0), 1);
        assert_eq!(morton3(0, 1, 0), 2);
        assert_eq!(morton3(0, 0, 1), 4);
        assert_eq!(morton3(3, 0, 0), 0b1001);
        assert_eq!(morton3(0x1f_ffff, 0x1f_ffff, 0x1f_ffff), (1u64 << 63) - 1);
    }

    #[test]
    fn chunks_hold_whole_strands_within_the_limit() {
        let strands: Vec<PendingStrand> =
            [3u32, 4, 5, 100, 2].iter().map(|&count| PendingStrand { first_point: 0, count, colour: None }).collect();
        let order: Vec<u32> = (0..5).collect();
        let groups = cut_chunks(&order, &strands, 8);
        assert_eq!(groups, vec![vec![0, 1], vec![2], vec![3], vec![4]]);
    }
}
