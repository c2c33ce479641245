//! The project stage: hair chunks → shaded, clipped, binned blend records.
//!
//! Input: the [`FrameSetup`], the lights' shadows and the tile grid. Output: the
//! [`Record`]s of every segment in every tile it touches, handed over in batches
//! from the worker threads (in no particular order: the sort's order is total),
//! plus counts.
//!
//! Per strand: each point is shaded once (Kajiya–Kay with ambient, or the
//! physical fibre's far field for `model = "physical"`, per-light shadow factor
//! from percentage-closer filtering) with the tangent the normalized
//! mean of its two segments' directions — a group of strands at a time, their
//! lookups in each light's texel order ([`crate::render::shade`]); then each
//! segment is moved to camera
//! space, cut at the near plane (a crossing segment keeps its visible part, with
//! colour and radius interpolated at the cut), projected, given its width in pixels
//! (`2r·f/z` at each end), clipped to a guard band around the image, and binned into
//! the tiles its footprint reaches.
//!
//! Cost: one shading per point (lights × filter samples lookups), O(tiles touched)
//! per segment.

use crate::render::cull::{ChunkState, TileDepths};
use crate::render::error::RenderError;
use crate::render::record::{Drawn, MAX_HALF_WIDTH, MAX_PIECE_PIXELS, Record, Segment};
use crate::render::settings::Skips;
use crate::render::setup::{FrameSetup, StrandRef, StrandScratch};
use crate::render::shade::{GROUP_POINTS, ShadeGroup};
use crate::render::shadow::LightShadow;
use crate::render::tiles::{TileSpan, Tiles};
use glam::{Vec2, Vec3};
use rayon::prelude::*;

/// Counts of the project stage.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct ProjectStats {
    pub points_shaded: u64,
    pub segments_read: u64,
    /// Segments crossing the near plane, cut there.
    pub segments_clipped: u64,
    /// Segments wholly behind the near plane or outside the image.
    pub segments_culled: u64,
    pub segments_drawn: u64,
    pub records: u64,
    /// Chunks the cull stage said the camera does not need, never read.
    pub chunks_skipped: u64,
    /// Records dropped because the scene hides them in their tile.
    pub records_behind_scene: u64,
    /// Strands level of detail left out.
    pub lod_strands_dropped: u64,
}

impl std::ops::Add for ProjectStats {
    type Output = ProjectStats;

    fn add(mut self, o: ProjectStats) -> ProjectStats {
        self.points_shaded += o.points_shaded;
        self.segments_read += o.segments_read;
        self.segments_clipped += o.segments_clipped;
        self.segments_culled += o.segments_culled;
        self.segments_drawn += o.segments_drawn;
        self.records += o.records;
        self.chunks_skipped += o.chunks_skipped;
        self.records_behind_scene += o.records_behind_scene;
        self.lod_strands_dropped += o.lod_strands_dropped;
        self
    }
}

/// A shaded point in camera space.
#[derive(Clone, Copy)]
struct CameraPoint {
    p: Vec3,
    colour: Vec3,
    radius: f32,
}

/// A worker's buffers, reused from chunk to chunk.
#[derive(Default)]
struct Worker {
    scratch: StrandScratch,
    /// The group's strands' points in camera space, one strand after another
    /// (`strands`), and per point whether the segment from it to the next can
    /// draw (false at a strand's last point).
    points: Vec<CameraPoint>,
    drawable: Vec<bool>,
    strands: Vec<std::ops::Range<usize>>,
    /// The points the group shades, and each one's place in `points`.
    group: ShadeGroup,
    shaded_at: Vec<u32>,
    batch: Vec<Record>,
    tangents: Vec<Vec3>,
}

/// The bytes one worker holds for a scene of `lights` lights, which the memory
/// plan counts per worker: its batch of records, and its group of points — per
/// point gathered its camera point, whether its segment draws, its place in the
/// group and at most one strand, beside the group's own
/// ([`crate::render::shade::group_bytes`]).
pub fn worker_bytes(lights: usize) -> u64 {
    let gathered = std::mem::size_of::<CameraPoint>() + 1 + 4 + std::mem::size_of::<std::ops::Range<usize>>();
    (BATCH_RECORDS * crate::render::record::RECORD_BYTES + GROUP_POINTS * gathered) as u64
        + crate::render::shade::group_bytes(lights)
}

impl Worker {
    fn clear_group(&mut self) {
        self.points.clear();
        self.drawable.clear();
        self.strands.clear();
        self.group.clear();
        self.shaded_at.clear();
    }
}

/// Records per batch handed to the sorter.
pub const BATCH_RECORDS: usize = 8192;

/// Where full batches go: it takes a batch of records and hands back an empty one
/// to fill next, with room for [`BATCH_RECORDS`] (the sorter's, recycled, so that
/// batches are allocated once, not once per batch on one thread and freed on another).
pub type Emit<'a> = dyn Fn(Vec<Record>) -> Result<Vec<Record>, RenderError> + Sync + 'a;

/// A worker's batch being filled: it goes to `emit` the moment it holds
/// [`BATCH_RECORDS`], so it never grows past the room the memory plan counts (a
/// batch handed over after a whole strand grew to twice that).
struct Batch<'e> {
    records: Vec<Record>,
    emit: &'e Emit<'e>,
    /// Records pushed, whether or not handed over yet.
    pushed: u64,
    /// The first hand-over that failed; later records are dropped.
    failed: Option<RenderError>,
}

impl<'e> Batch<'e> {
    fn new(mut records: Vec<Record>, emit: &'e Emit<'e>) -> Batch<'e> {
        records.reserve_exact(BATCH_RECORDS.saturating_sub(records.len()));
        Batch { records, emit, pushed: 0, failed: None }
    }

    #[inline]
    fn push(&mut self, r: Record) {
        self.records.push(r);
        self.pushed += 1;
        if self.records.len() >= BATCH_RECORDS {
            self.hand_over();
        }
    }

    #[cold]
    fn hand_over(&mut self) {
        if self.failed.is_some() {
            self.records.clear();
            return;
        }
        match (self.emit)(std::mem::take(&mut self.records)) {
            Ok(empty) => self.records = empty,
            Err(e) => self.failed = Some(e),
        }
    }

    /// The records not yet handed over, to keep for the next group, or the failure.
    fn finish(self) -> Result<Vec<Record>, RenderError> {
        self.failed.map_or(Ok(self.records), Err)
    }
}

/// Everything the project stage reads.
#[derive(Clone, Copy)]
pub struct ProjectInput<'a> {
    pub setup: &'a FrameSetup<'a>,
    pub shadows: &'a [Option<LightShadow>],
    pub tiles: Tiles,
    /// The tiles to make records for: all of them, or those of a cropped render's region.
    pub span: TileSpan,
    pub back_to_front: bool,
    /// Per layer and chunk, what the camera needs (from the cull stage).
    pub chunks: &'a [Vec<ChunkState>],
    pub tile_depths: Option<&'a TileDepths>,
    pub skips: Skips,
    /// Level of detail: keep about this many layers of coverage per pixel (None: all strands).
    pub lod: Option<f32>,
    /// Checked before each chunk.
    pub cancel: &'a crate::cancel::CancelToken,
}

/// Projects every hair layer into records, handing them to `emit` in batches of at
/// most [`BATCH_RECORDS`] from the worker threads. Stops early with the error
/// `emit` returns.
pub fn project(input: &ProjectInput<'_>, emit: &Emit<'_>) -> Result<ProjectStats, RenderError> {
    let mut stats = ProjectStats::default();
    for (layer_index, hair) in input.setup.hair.iter().enumerate() {
        let states = &input.chunks[layer_index];
        let chunks: Vec<usize> =
            (0..hair.chunk_bounds.len()).filter(|&c| !input.skips.chunks || states[c] == ChunkState::Visible).collect();
        stats.chunks_skipped += (hair.chunk_bounds.len() - chunks.len()) as u64;
        let layer_stats = chunks
            .par_iter()
            .map_init(Worker::default, |w, &c| -> Result<ProjectStats, RenderError> {
                crate::render::error::check(input.cancel)?;
                // A chunk that failed part way leaves its group behind.
                w.clear_group();
                let mut st = ProjectStats::default();
                let keep = match input.lod {
                    Some(target) => lod_fraction(input.setup, hair, c, &mut w.scratch, target)?,
                    None => 1.0,
                };
                let mut failed = None;
                let mut scratch = std::mem::take(&mut w.scratch);
                let read = hair.for_each_strand(c, &mut scratch, |s| {
                    if failed.is_some() {
                        return;
                    }
                    if keep < 1.0 && !lod_keeps(s.first_point, keep) {
                        st.lod_strands_dropped += 1;
                        return;
                    }
                    gather_strand(input, hair.layer, &s, keep, w);
                    if w.points.len() >= GROUP_POINTS {
                        failed = shade_and_emit(input, hair.layer, w, emit, &mut st).err();
                    }
                });
                w.scratch = scratch;
                read?;
                if let Some(e) = failed {
                    return Err(e);
                }
                shade_and_emit(input, hair.layer, w, emit, &mut st)?;
                if !w.batch.is_empty() {
                    w.batch = emit(std::mem::take(&mut w.batch))?;
                }
                Ok(st)
            })
            .try_reduce(ProjectStats::default, |a, b| Ok(a + b))?;
        stats = stats + layer_stats;
    }
    Ok(stats)
}

/// The fraction of a chunk's strands level of detail keeps: `target` layers of
/// coverage over the chunk's screen footprint, against what all its strands cover.
fn lod_fraction(
    setup: &FrameSetup<'_>,
    hair: &crate::render::setup::RenderHair<'_>,
    chunk: usize,
    scratch: &mut StrandScratch,
    target: f32,
) -> Result<f32, RenderError> {
    let raster = setup.camera.raster_projection();
    let view = &setup.view;
    let (mut lo, mut hi) = (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
    let mut coverage = 0.0f64;
    hair.for_each_strand(chunk, scratch, |s| {
        let mut prev: Option<(Vec2, f32)> = None;
        for (p, r) in s.points.iter().zip(s.radii) {
            let c = view.view_from_render.transform_point3(*p);
            if c.z < view.near {
                prev = None;
                continue;
            }
            let q = raster.project(c);
            lo = lo.min(q);
            hi = hi.max(q);
            let w = 2.0 * r * raster.focal / c.z;
            if let Some((pq, pw)) = prev {
                coverage += f64::from(0.5 * (w + pw) * (q - pq).length());
            }
            prev = Some((q, w));
        }
    })?;
    let size = Vec2::new(setup.camera.width as f32, setup.camera.height as f32);
    let extent = (hi.min(size) - lo.max(Vec2::ZERO)).max(Vec2::ONE);
    let density = coverage / f64::from(extent.x * extent.y);
    Ok(if density > f64::from(target) { (f64::from(target) / density) as f32 } else { 1.0 })
}

/// Whether level of detail keeps the strand whose first point has this index: a
/// hash of the index against the kept fraction, the same in every frame and run.
fn lod_keeps(first_point: u64, keep: f32) -> bool {
    let x = crate::hash::mix64(first_point.wrapping_add(crate::hash::GOLDEN_GAMMA));
    ((x >> 40) as f32) < keep * (1u64 << 24) as f32
}

/// The unit tangents of a strand: at each point the normalized mean of the
/// directions to its nearest *distinct* neighbours on either side, so repeated
/// points (zero-length segments) get the tangent the strand has there without
/// them; zero where the whole strand is one point. O(points): the look-ahead only
/// moves forward.
fn tangents(points: &[Vec3], out: &mut Vec<Vec3>) {
    out.clear();
    let n = points.len();
    let mut prev: Option<usize> = None;
    let mut next = 0usize;
    for i in 0..n {
        if i > 0 && points[i] != points[i - 1] {
            prev = Some(i - 1);
        }
        next = next.max(i + 1);
        while next < n && points[next] == points[i] {
            next += 1;
        }
        let mut t = Vec3::ZERO;
        if let Some(p) = prev {
            t += (points[i] - points[p]).normalize_or_zero();
        }
        if next < n {
            t += (points[next] - points[i]).normalize_or_zero();
        }
        out.push(t.normalize_or_zero());
    }
}

/// Adds a strand to the worker's group: its points moved to camera space, which
/// of its segments can draw, and, for shading, the points a drawable segment
/// uses. With the skips on, a segment that cannot draw — off screen, or behind
/// the scene in every tile its box covers — does not ask for its points to be
/// shaded (shading is the expensive part), and is not emitted.
fn gather_strand(
    input: &ProjectInput<'_>,
    layer: &crate::scene::HairLayer,
    s: &StrandRef<'_>,
    keep: f32,
    w: &mut Worker,
) {
    let setup = input.setup;
    // Level of detail widens the strands it keeps so coverage is preserved.
    let widen = 1.0 / keep;
    let start = w.points.len();
    for (p, r) in s.points.iter().zip(s.radii) {
        let p_cam = setup.view.view_from_render.transform_point3(*p);
        w.points.push(CameraPoint { p: p_cam, colour: Vec3::ZERO, radius: r * widen });
    }
    let points = &w.points[start..];
    w.drawable.extend((1..points.len()).map(|k| may_draw(input, points[k - 1], points[k])));
    if !points.is_empty() {
        w.drawable.push(false);
    }
    w.strands.push(start..w.points.len());
    let drawable = &w.drawable[start..];
    let colour = match s.colour {
        Some(c) if layer.use_file_colours => Vec3::from(c),
        _ => layer.material.colour,
    };
    tangents(s.points, &mut w.tangents);
    let mut last_tangent = Vec3::X;
    for (i, &p) in s.points.iter().enumerate() {
        let mut t = w.tangents[i];
        if t == Vec3::ZERO {
            // A strand that is one point, or opposite segments: keep the last
            // direction (finite shading).
            t = last_tangent;
        }
        last_tangent = t;
        let needed = (i > 0 && drawable[i - 1]) || drawable[i];
        if needed {
            w.group.push(p, t, s.radii[i], colour);
            w.shaded_at.push((start + i) as u32);
        }
    }
}

/// Shades the worker's group ([`ShadeGroup`]: the lights' lookups in texel order)
/// and emits its strands' segments, handing full batches to `emit`; empties the
/// group.
fn shade_and_emit(
    input: &ProjectInput<'_>,
    layer: &crate::scene::HairLayer,
    w: &mut Worker,
    emit: &Emit<'_>,
    stats: &mut ProjectStats,
) -> Result<(), RenderError> {
    let (points, shaded_at) = (&mut w.points, &w.shaded_at);
    w.group.shade(input.setup, input.shadows, layer, |j, c| points[shaded_at[j] as usize].colour = c);
    stats.points_shaded += w.group.len() as u64;
    let mut batch = Batch::new(std::mem::take(&mut w.batch), emit);
    for strand in w.strands.drain(..) {
        // The strand's last entry (false) is past its last segment, unread.
        emit_segments(input, &w.points[strand.clone()], &w.drawable[strand], &mut batch, stats);
    }
    w.clear_group();
    w.batch = batch.finish()?;
    Ok(())
}

/// Whether the segment `a`–`b` can put a fragment in the span (always, with the
/// chunk skip off): it reaches the image's guard band and the span's tiles (a
/// cropped render's region, or one band of a frame rendered in bands), and, with
/// the behind-scene skip on, its nearest end is in front of the farthest scene
/// depth of the tiles its box covers.
fn may_draw(input: &ProjectInput<'_>, a: CameraPoint, b: CameraPoint) -> bool {
    if !input.skips.chunks {
        return true;
    }
    let Some(seg) = screen_segment(input, a, b) else { return false };
    // The box `bin` reaches, and a pixel more than its pieces' rounding can move it.
    let g = seg.h0.max(seg.h1) + 0.5;
    let lo = seg.p0.min(seg.p1) - Vec2::splat(g);
    let hi = seg.p0.max(seg.p1) + Vec2::splat(g);
    let px = input.span.pixels(input.tiles.size);
    if hi.x + 1.0 < px.x0 as f32
        || hi.y + 1.0 < px.y0 as f32
        || lo.x - 1.0 >= px.x1 as f32
        || lo.y - 1.0 >= px.y1 as f32
    {
        return false;
    }
    let (Some(depths), true) = (input.tile_depths, input.skips.behind_scene) else { return true };
    let nearest = (1.0 / seg.inv_z0).min(1.0 / seg.inv_z1);
    nearest <= depths.max_over(lo.x, lo.y, hi.x, hi.y)
}

/// The segment `a`–`b` cut at the near plane, projected and clipped to the guard
/// band; `None` when nothing of it is left.
fn screen_segment(input: &ProjectInput<'_>, a: CameraPoint, b: CameraPoint) -> Option<ScreenSegment> {
    let (a, b, _) = clip_near(a, b, input.setup.view.near)?;
    let raster = input.setup.camera.raster_projection();
    let seg = ScreenSegment {
        p0: raster.project(a.p),
        p1: raster.project(b.p),
        inv_z0: 1.0 / a.p.z,
        inv_z1: 1.0 / b.p.z,
        // Capped so that a record's positions fit its 16 bits ([`Record`]).
        h0: (a.radius * raster.focal / a.p.z).min(MAX_HALF_WIDTH),
        h1: (b.radius * raster.focal / b.p.z).min(MAX_HALF_WIDTH),
        c0: a.colour,
        c1: b.colour,
    };
    seg.clip_to_guard(input.tiles.width as f32, input.tiles.height as f32)
}

/// Cuts `a`–`b` at the near plane; `None` if wholly behind it.
fn clip_near(a: CameraPoint, b: CameraPoint, near: f32) -> Option<(CameraPoint, CameraPoint, bool)> {
    match (a.p.z >= near, b.p.z >= near) {
        (true, true) => Some((a, b, false)),
        (false, false) => None,
        (ain, _) => {
            let t = crate::render::raster::near_crossing(a.p.z, b.p.z, near);
            let cut = CameraPoint {
                p: a.p.lerp(b.p, t),
                colour: a.colour.lerp(b.colour, t),
                radius: a.radius + (b.radius - a.radius) * t,
            };
            let mut cut = cut;
            cut.p.z = near;
            Some(if ain { (a, cut, true) } else { (cut, b, true) })
        }
    }
}

fn emit_segments(
    input: &ProjectInput<'_>,
    points: &[CameraPoint],
    drawable: &[bool],
    out: &mut Batch<'_>,
    stats: &mut ProjectStats,
) {
    let (tiles, back_to_front) = (input.tiles, input.back_to_front);
    let behind = if input.skips.behind_scene { input.tile_depths } else { None };
    let near = input.setup.view.near;
    for k in 1..points.len() {
        stats.segments_read += 1;
        let (a, b) = (points[k - 1], points[k]);
        stats.segments_clipped += u64::from((a.p.z < near) != (b.p.z < near));
        let seg = if drawable[k - 1] { screen_segment(input, a, b) } else { None };
        let Some(seg) = seg else {
            stats.segments_culled += 1;
            continue;
        };
        let before = out.pushed;
        seg.for_each_piece(|i, piece| {
            let segment = Segment::of(&piece.drawn(k == 1 && i == 0));
            let nearest = (1.0 / piece.inv_z0).min(1.0 / piece.inv_z1);
            piece.bin(tiles, |tile| {
                if !input.span.contains(tile) {
                    return;
                }
                if behind.is_some_and(|d| nearest > d.max[tile as usize]) {
                    stats.records_behind_scene += 1;
                    return;
                }
                out.push(segment.in_tile(tile, tiles.origin(tile), back_to_front));
            });
        });
        stats.records += out.pushed - before;
        if out.pushed > before {
            stats.segments_drawn += 1;
        } else {
            stats.segments_culled += 1;
        }
    }
}

/// Adds to `rows` (one count per tile row of the span, from its first) the records
/// strand `s` would make in the span's tiles, without shading it or testing it
/// against the scene (so at least as many as it makes): how bands are planned
/// ([`crate::render::bands`]).
pub fn count_records(input: &ProjectInput<'_>, s: &StrandRef<'_>, rows: &mut [u64]) {
    let (view, span, columns) = (&input.setup.view, input.span, input.tiles.columns);
    let at = |(p, r): (&Vec3, &f32)| CameraPoint {
        p: view.view_from_render.transform_point3(*p),
        colour: Vec3::ZERO,
        radius: *r,
    };
    let mut points = s.points.iter().zip(s.radii).map(at);
    let Some(mut a) = points.next() else { return };
    for b in points {
        if let Some(seg) = screen_segment(input, a, b) {
            seg.for_each_piece(|_, piece| {
                piece.bin(input.tiles, |tile| {
                    if span.contains(tile) {
                        rows[(tile / columns - span.ty0) as usize] += 1;
                    }
                });
            });
        }
        a = b;
    }
}

/// A projected segment before binning.
#[derive(Clone, Copy)]
struct ScreenSegment {
    p0: Vec2,
    p1: Vec2,
    inv_z0: f32,
    inv_z1: f32,
    h0: f32,
    h1: f32,
    c0: Vec3,
    c1: Vec3,
}

impl ScreenSegment {
    fn at(&self, t: f32) -> ScreenSegment {
        ScreenSegment {
            p0: self.p0.lerp(self.p1, t),
            p1: self.p1,
            inv_z0: self.inv_z0 + (self.inv_z1 - self.inv_z0) * t,
            inv_z1: self.inv_z1,
            h0: self.h0 + (self.h1 - self.h0) * t,
            h1: self.h1,
            c0: self.c0.lerp(self.c1, t),
            c1: self.c1,
        }
    }

    /// The piece from `t0` to `t1` (both in 0..=1): the same linear values, so
    /// abutting pieces share their ends bit for bit.
    fn between(&self, t0: f32, t1: f32) -> ScreenSegment {
        let at = |t: f32| {
            if t == 1.0 {
                (self.p1, self.inv_z1, self.h1, self.c1)
            } else {
                let s = self.at(t);
                (s.p0, s.inv_z0, s.h0, s.c0)
            }
        };
        let ((p0, inv_z0, h0, c0), (p1, inv_z1, h1, c1)) = (at(t0), at(t1));
        ScreenSegment { p0, p1, inv_z0, inv_z1, h0, h1, c0, c1 }
    }

    /// Calls `f(index, piece)` for each piece a record holds: records hold positions
    /// relative to their tile in 16 bits, so long segments go in pieces (cut where
    /// the whole segment's linear values are, so the pieces draw what it would,
    /// tile-independently).
    fn for_each_piece(&self, mut f: impl FnMut(u32, ScreenSegment)) {
        let pieces = ((self.p1 - self.p0).length() / MAX_PIECE_PIXELS).ceil().max(1.0);
        for i in 0..pieces as u32 {
            f(i, if pieces == 1.0 { *self } else { self.between(i as f32 / pieces, (i + 1) as f32 / pieces) });
        }
    }

    /// What a record of the segment draws.
    fn drawn(&self, first: bool) -> Drawn {
        let ScreenSegment { p0, p1, inv_z0, inv_z1, h0, h1, c0, c1 } = *self;
        Drawn { p0, p1, inv_z0, inv_z1, h0, h1, c0, c1, first }
    }

    fn reversed(&self) -> ScreenSegment {
        ScreenSegment {
            p0: self.p1,
            p1: self.p0,
            inv_z0: self.inv_z1,
            inv_z1: self.inv_z0,
            h0: self.h1,
            h1: self.h0,
            c0: self.c1,
            c1: self.c0,
        }
    }

    /// Clips the segment to the image grown by its width (Liang–Barsky), so raster
    /// coordinates stay small whatever the projection did; `None` if it misses.
    fn clip_to_guard(self, width: f32, height: f32) -> Option<ScreenSegment> {
        if !(self.p0.is_finite() && self.p1.is_finite() && self.h0.is_finite() && self.h1.is_finite()) {
            return None;
        }
        let g = self.h0.max(self.h1) + 2.0;
        let (lo, hi) = (Vec2::splat(-g), Vec2::new(width + g, height + g));
        let d = self.p1 - self.p0;
        let (mut t0, mut t1) = (0.0f32, 1.0f32);
        for axis in 0..2 {
            if d[axis] == 0.0 {
                if self.p0[axis] < lo[axis] || self.p0[axis] > hi[axis] {
                    return None;
                }
                continue;
            }
            let a = (lo[axis] - self.p0[axis]) / d[axis];
            let b = (hi[axis] - self.p0[axis]) / d[axis];
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
        if t0 > t1 {
            return None;
        }
        if t0 == 0.0 && t1 == 1.0 {
            return Some(self);
        }
        let head = if t0 > 0.0 { self.at(t0) } else { self };
        // Cut the tail: parameter t1 of the original is (t1 − t0)/(1 − t0) of `head`.
        let s = if t0 < 1.0 { (t1 - t0) / (1.0 - t0) } else { 1.0 };
        Some(if s < 1.0 { head.reversed().at(1.0 - s).reversed() } else { head })
    }

    /// Calls `tile(index)` for every tile the footprint may cover.
    fn bin(&self, tiles: Tiles, mut tile: impl FnMut(u32)) {
        let g = self.h0.max(self.h1) + 0.5;
        let lo = self.p0.min(self.p1) - Vec2::splat(g);
        let hi = self.p0.max(self.p1) + Vec2::splat(g);
        if hi.x < 0.0 || hi.y < 0.0 || lo.x >= tiles.width as f32 || lo.y >= tiles.height as f32 {
            return;
        }
        let size = tiles.size as f32;
        let tx0 = (lo.x.max(0.0) / size) as u32;
        let ty0 = (lo.y.max(0.0) / size) as u32;
        let tx1 = ((hi.x / size) as u32).min(tiles.columns - 1);
        let ty1 = ((hi.y / size) as u32).min(tiles.rows - 1);
        let single = tx0 == tx1 || ty0 == ty1;
        for ty in ty0..=ty1 {
            for tx in tx0..=tx1 {
                if single || self.near_tile(tx, ty, size, g) {
                    tile(ty * tiles.columns + tx);
                }
            }
        }
    }

    /// Whether the segment passes within `g` of the tile's square (a conservative
    /// test: distance from the tile centre to the segment against half a diagonal).
    fn near_tile(&self, tx: u32, ty: u32, size: f32, g: f32) -> bool {
        let c = Vec2::new((tx as f32 + 0.5) * size, (ty as f32 + 0.5) * size);
        let d = self.p1 - self.p0;
        let t = ((c - self.p0).dot(d) / d.length_squared().max(1e-30)).clamp(0.0, 1.0);
        let dist = (self.p0 + d * t - c).length();
        dist <= size * std::f32::consts::FRAC_1_SQRT_2 + g
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn project_stats_add_every_count() {
        let a = ProjectStats {
            points_shaded: 1,
            segments_read: 2,
            segments_clipped: 3,
            segments_culled: 4,
            segments_drawn: 5,
            records: 6,
            chunks_skipped: 7,
            records_behind_scene: 8,
            lod_strands_dropped: 9,
        };
        let b = ProjectStats {
            points_shaded: 10,
            segments_read: 20,
            segments_clipped: 30,
            segments_culled: 40,
            segments_drawn: 50,
            records: 60,
            chunks_skipped: 70,
            records_behind_scene: 80,
            lod_strands_dropped: 90,
        };
        let want = ProjectStats {
            points_shaded: 11,
            segments_read: 22,
            segments_clipped: 33,
            segments_culled: 44,
            segments_drawn: 55,
            records: 66,
            chunks_skipped: 77,
            records_behind_scene: 88,
            lod_strands_dropped: 99,
        };
        assert_eq!(a + b, want);
    }

    #[test]
    fn level_of_detail_keeps_the_fraction_asked_for_and_a_subset_of_a_larger_one() {
        // First points of 100,000 strands of 16 points.
        let kept = |keep: f32| (0..100_000u64).map(|i| 16 * i).filter(|&p| lod_keeps(p, keep)).collect::<Vec<_>>();
        assert_eq!(kept(1.0).len(), 100_000);
        assert!(kept(0.0).is_empty());
        for keep in [0.1f32, 0.25, 0.5] {
            let fraction = kept(keep).len() as f64 / 100_000.0;
            assert!((fraction - f64::from(keep)).abs() < 0.01, "asked {keep}, kept {fraction}");
        }
        let (quarter, half) = (kept(0.25), kept(0.5));
        assert!(quarter.iter().all(|p| half.binary_search(p).is_ok()), "a strand kept at 0.25 is kept at 0.5");
    }

    #[test]
    fn tangents_average_the_directions_to_the_nearest_distinct_neighbours() {
        let mut t = Vec::new();
        // An L: along +x, then along +y.
        let corner = Vec3::new(1.0, 1.0, 0.0);
        tangents(&[Vec3::ZERO, Vec3::X, corner], &mut t);
        let want = [Vec3::X, corner.normalize(), Vec3::Y];
        assert_eq!(t.len(), 3);
        for (k, (g, w)) in t.iter().zip(want).enumerate() {
            assert!((*g - w).length() < 1e-6, "point {k}: {g} vs {w}");
        }
        // Repeated points take the tangent the strand has there without them.
        tangents(&[Vec3::ZERO, Vec3::ZERO, Vec3::X, Vec3::X, Vec3::X, corner], &mut t);
        let want = [want[0], want[0], want[1], want[1], want[1], want[2]];
        assert_eq!(t.len(), 6, "the buffer is cleared first");
        for (k, (g, w)) in t.iter().zip(want).enumerate() {
            assert!((*g - w).length() < 1e-6, "point {k}: {g} vs {w}");
        }
        // A strand that is one point has no direction.
        tangents(&[Vec3::ONE; 3], &mut t);
        assert_eq!(t, vec![Vec3::ZERO; 3]);
    }

    fn camera_point(z: f32, colour: f32, radius: f32) -> CameraPoint {
        CameraPoint { p: Vec3::new(1.0, 2.0, z), colour: Vec3::splat(colour), radius }
    }

    #[test]
    fn the_near_plane_cuts_a_crossing_segment_where_it_crosses() {
        let near = 0.1;
        // From 0.9 behind the camera to 1.1 in front: it crosses z = 0.1 halfway.
        let (a, b) = (camera_point(-0.9, 0.0, 1.0), camera_point(1.1, 1.0, 3.0));
        let (c, d, cut) = clip_near(a, b, near).expect("half of it is in front");
        assert!(cut);
        assert_eq!((c.p.x, c.p.y, c.p.z), (1.0, 2.0, near));
        assert!((c.colour - Vec3::splat(0.5)).length() < 1e-6 && (c.radius - 2.0).abs() < 1e-6, "{}", c.radius);
        assert_eq!(d.p, b.p);
        // The other way round the kept part keeps its direction.
        let (c, d, _) = clip_near(b, a, near).unwrap();
        assert_eq!((c.p, d.p.z), (b.p, near));
        let (c, d, cut) = clip_near(camera_point(0.5, 0.0, 1.0), b, near).unwrap();
        assert!(!cut && c.p.z == 0.5 && d.p == b.p, "wholly in front: unchanged");
        assert!(clip_near(camera_point(-1.0, 0.0, 1.0), camera_point(0.05, 0.0, 1.0), near).is_none());
    }

    fn screen(p0: Vec2, p1: Vec2, h: f32) -> ScreenSegment {
        ScreenSegment { p0, p1, inv_z0: 1.0, inv_z1: 0.5, h0: h, h1: h, c0: Vec3::ZERO, c1: Vec3::ONE }
    }

    #[test]
    fn segments_are_clipped_to_the_guard_band_with_depth_and_colour_interpolated() {
        // A 100×50 image and a half-width of 1: the band reaches 3 px past the image.
        let inside = screen(Vec2::new(10.0, 10.0), Vec2::new(90.0, 40.0), 1.0);
        let s = inside.clip_to_guard(100.0, 50.0).unwrap();
        assert_eq!((s.p0, s.p1, s.inv_z0, s.inv_z1), (inside.p0, inside.p1, 1.0, 0.5));
        // From x = −197 to 203: kept from t = 0.485 (x = −3) to t = 0.75 (x = 103).
        let long = screen(Vec2::new(-197.0, 25.0), Vec2::new(203.0, 25.0), 1.0);
        let s = long.clip_to_guard(100.0, 50.0).unwrap();
        let close = |a: f32, b: f32| (a - b).abs() < 1e-3;
        assert!(close(s.p0.x, -3.0) && close(s.p1.x, 103.0) && s.p0.y == 25.0, "{} {}", s.p0, s.p1);
        assert!(close(s.inv_z0, 1.0 - 0.5 * 0.485) && close(s.inv_z1, 1.0 - 0.5 * 0.75), "{} {}", s.inv_z0, s.inv_z1);
        assert!(close(s.c0.x, 0.485) && close(s.c1.y, 0.75) && s.h0 == 1.0 && s.h1 == 1.0);
        // Misses: a row above the band, a diagonal past its corner, a point at infinity.
        assert!(screen(Vec2::new(0.0, -10.0), Vec2::new(50.0, -10.0), 1.0).clip_to_guard(100.0, 50.0).is_none());
        assert!(screen(Vec2::new(-50.0, 20.0), Vec2::new(20.0, -50.0), 1.0).clip_to_guard(100.0, 50.0).is_none());
        let infinite = screen(Vec2::new(10.0, 10.0), Vec2::new(f32::INFINITY, 10.0), 1.0);
        assert!(infinite.clip_to_guard(100.0, 50.0).is_none());
    }

    #[test]
    fn a_segment_is_binned_into_the_tiles_its_footprint_reaches_and_no_others() {
        let tiles = Tiles::new(128, 128, 32).unwrap();
        let bins = |s: ScreenSegment| {
            let mut v = Vec::new();
            s.bin(tiles, |t| v.push(t));
            v
        };
        assert_eq!(bins(screen(Vec2::new(40.0, 40.0), Vec2::new(50.0, 45.0), 0.5)), [5]);
        assert_eq!(bins(screen(Vec2::new(10.0, 48.0), Vec2::new(90.0, 48.0), 0.5)), [4, 5, 6]);
        // Half a pixel from a tile's edge, a width of 2 reaches into the next row.
        assert_eq!(bins(screen(Vec2::new(40.0, 63.5), Vec2::new(50.0, 63.5), 1.0)), [5, 9]);
        // The diagonal: its own tiles and those whose corners it passes, not the far ones.
        let want: Vec<u32> = (0..16u32).filter(|t| (t % 4).abs_diff(t / 4) <= 1).collect();
        assert_eq!(bins(screen(Vec2::new(0.0, 0.0), Vec2::new(128.0, 128.0), 0.25)), want);
        assert!(bins(screen(Vec2::new(-20.0, 10.0), Vec2::new(-5.0, 60.0), 1.0)).is_empty(), "left of the image");
    }
}
