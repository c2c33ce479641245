//! Hair in a light view: each texel's first-hair depth and, for deep opacity maps,
//! the optical depth every crossing deposits.
//!
//! Input: the hair chunks a view needs, the view, and for deep opacity maps its
//! [`Layering`]. Output: the view's hair depth buffer and the [`OpacityMap`].
//!
//! Stages: the chunks are decoded and projected in parallel into a batch of
//! [`HairSegment`]s (at most [`HAIR_BATCH_SEGMENTS`]); the batch's segments are
//! binned by band of [`BAND_ROWS`] rows (a counting sort of their indices, which
//! keeps list order); then each band — one worker's, plain stores into its own rows
//! — walks its segments' crossings once, drawing the nearest depth of each into its
//! rows and recording the crossings; once the band's first-hair depths are final it
//! adds the recorded crossings' opacity into its own layer sums and finishes its
//! texels' layers while they are in cache. Hair of more than one batch draws every
//! batch's depth first, then projects and walks each batch again for the deposits.
//!
//! Invariants: a band reads its segments in list order and owns every texel it
//! writes, so nothing depends on the thread count; the depth and the deposits come
//! from the same crossings ([`crossings`]: exact intervals of the axis per texel,
//! computed from the texel alone, so every band computes the same ones), so no
//! texel holds opacity in front of its first hair. A strand's crossing of a texel
//! continues across its joints.
//!
//! Cost: per segment, its projection (32 bytes) and a bin entry (4 bytes) per band
//! it crosses; per band, one walk of one step per texel of each segment's major
//! axis, and 12 bytes per crossing recorded (one worker's buffer, reused, at most
//! [`BAND_CROSSINGS`]: a denser band is walked again for its deposits; with more
//! than one batch the deposits are made every [`FLUSH_CROSSINGS`], so the buffer
//! stays in cache). Rejected: one batch's deposits made the same way,
//! from a second walk after the depth walk — 1.34× the shadow pass (one thread,
//! alternating: 2.75 / 2.75 s against 2.05 / 2.07 s), so holding the band's
//! crossings costs less than walking them again. Measured
//! on `bench/scenes/paper_full_default.toml` with one light (200², one thread,
//! instructions counted by `valgrind --tool=cachegrind`, which the steal time of a
//! shared machine does not disturb): the whole render 13.9 G instructions, against
//! 20.2 G with the design it replaced, the difference all here (about 4 G against
//! 10.3 G) — the deposits as a second decode and projection of the hair walked in
//! half-texel samples, three atomic adds per crossing into layer-major planes, and
//! the depth pass's own walk with the same samples (e5c9486). On the way: the
//! exact crossings walked twice (depth, then deposits) instead of recorded once,
//! 17.4 G. Rejected for the binary buffer's depth alone: one buffer of atomics
//! (contended read-modify-writes, 2× slower) and a private full buffer per worker
//! merged by minimum (8 MiB for two workers thrashed the 8 MiB L3, ~1.5× slower).

use super::EMPTY;
use super::opacity::{Layer, Layering, OpacityMap};
use crate::geom::floor_i64;
use crate::ingest::format::FormatError;
use crate::render::raster::View;
use crate::render::setup::{FrameSetup, StrandScratch};
use glam::Vec3;
use rayon::prelude::*;

/// Segments projected at once into a light view: bounds the batch (32 bytes a
/// segment and 4 per band it crosses), whatever the size of the hair.
const HAIR_BATCH_SEGMENTS: u64 = 1 << 20;
// The memory plan counts a batch as this many segments, each twice and binned.
const _: () = assert!(
    HAIR_BATCH_SEGMENTS * (2 * std::mem::size_of::<HairSegment>() as u64 + 8)
        == crate::memory::plan::SHADOW_BATCH_BYTES
);

/// Rows of a band: one worker's share of the view at a time. 16 rows of a
/// 1024-wide view are 64 KiB of depth, and with four layers 1.5 MiB of sums and
/// 0.5 MiB of finished layers: about one core's L2 cache.
const BAND_ROWS: usize = 16;

/// A hair segment in a light view's raster space.
#[derive(Clone, Copy, Debug)]
struct HairSegment {
    /// Raster x, y and view depth of its ends (cut at the near plane).
    a: Vec3,
    b: Vec3,
    /// The opacity its axis gathers per unit of its parameter: the hair's width
    /// in texels at the segment's middle (a texel's size changes little along one
    /// segment) times its length in texels.
    opacity: f32,
    /// Its index in the batch's list order, shifted up by one, and in the low bit
    /// whether the segment before it in that order is its predecessor on the same
    /// strand. A batch holds fewer than 2^31 segments: 2^20 and the chunk that
    /// ends it, whose raw bytes (at most 2^30) hold fewer points than that.
    tag: u32,
}

impl HairSegment {
    const NONE: HairSegment = HairSegment { a: Vec3::ZERO, b: Vec3::ZERO, opacity: 0.0, tag: 0 };

    /// Its index in the batch's list order.
    fn index(&self) -> u32 {
        self.tag >> 1
    }

    /// Whether the segment before it in list order is its predecessor on the strand.
    fn follows(&self) -> bool {
        self.tag & 1 == 1
    }
}

/// What the hair drew into one view.
pub(super) struct HairDrawing {
    pub depth: Vec<f32>,
    pub opacity: Option<OpacityMap>,
    pub segments: u64,
}

/// Draws the hair of `work` (layer, chunk) into `view`: the depth of its axis, one
/// texel wide as in the paper with binary buffers, and with a `layering` the
/// crossings' depth and opacity.
pub(super) fn draw(
    setup: &FrameSetup<'_>,
    view: &View,
    work: &[(usize, usize)],
    layering: Option<Layering>,
) -> Result<HairDrawing, FormatError> {
    draw_in_batches(setup, view, work, layering, HAIR_BATCH_SEGMENTS, BAND_CROSSINGS)
}

/// [`draw`] with batches of about `batch_segments` segments (at least a chunk),
/// a band holding at most `band_crossings` crossings.
fn draw_in_batches(
    setup: &FrameSetup<'_>,
    view: &View,
    work: &[(usize, usize)],
    layering: Option<Layering>,
    batch_segments: u64,
    band_crossings: usize,
) -> Result<HairDrawing, FormatError> {
    let (w, h) = (view.width as usize, view.height as usize);
    let segments_of = |&(l, c): &(usize, usize)| u64::from(setup.hair[l].layer.file.chunks()[c].segment_count());
    let segments = work.iter().map(segments_of).sum();
    let mut batches = Vec::new();
    let mut start = 0;
    while start < work.len() {
        let mut end = start;
        let mut batch = 0u64;
        while end < work.len() && (end == start || batch < batch_segments) {
            batch += segments_of(&work[end]);
            end += 1;
        }
        batches.push(&work[start..end]);
        start = end;
    }
    let mut depth = vec![EMPTY; w * h];
    let band = w * BAND_ROWS;
    let Some(layering) = layering else {
        for chunks in &batches {
            let batch = Batch::project(setup, view, chunks)?;
            depth.par_chunks_mut(band).enumerate().for_each(|(b, rows)| batch.depth_band(b, rows));
        }
        return Ok(HairDrawing { depth, opacity: None, segments });
    };
    let n = layering.layers as usize;
    let mut cells = vec![Layer::CLEAR; w * h * n];
    if let [chunks] = batches.as_slice() {
        // One batch: each band's sums live only while the band is drawn, in its
        // worker's reused scratch (in cache, no view-sized buffer to fault in).
        let batch = Batch::project(setup, view, chunks)?;
        (depth.par_chunks_mut(band), cells.par_chunks_mut(band * n)).into_par_iter().enumerate().for_each_init(
            || (Vec::new(), Vec::new()),
            |(crossings, sums), (b, (rows, cells))| {
                // The depth is final only once the whole band is walked: its
                // crossings are held (measured and rejected: a second walk for the
                // deposits, in pieces that stay in cache, 1.34× the shadow pass),
                // up to what a band may hold; a band with more is walked again.
                let h = rows.len() / w;
                // Checked after each segment, which adds at most two crossings per
                // texel of its major axis: the buffer never outgrows the bound.
                let hold = band_crossings.saturating_sub(2 * (w + BAND_ROWS) + 4);
                // Past it the held crossings are dropped and the walk only draws
                // the depth; the deposits come from a second walk.
                let mut held = true;
                let depth = |t: usize, z: f32| rows[t] = nearer(rows[t], z);
                batch.walk_band::<true>(b, h, crossings, hold, depth, |_| held = false);
                sums.clear();
                sums.resize(cells.len(), [0.0f64; 3]);
                if !held {
                    let deposit = |c: &[Crossing]| deposit(c, rows, sums, layering);
                    batch.walk_band::<true>(b, h, crossings, FLUSH_CROSSINGS, |_, _| (), deposit);
                }
                deposit(crossings, rows, sums, layering);
                layering.finish(sums, cells);
            },
        );
    } else {
        let mut sums = vec![[0.0f64; 3]; w * h * n];
        for chunks in &batches {
            let batch = Batch::project(setup, view, chunks)?;
            depth.par_chunks_mut(band).enumerate().for_each(|(b, rows)| {
                let h = rows.len() / w;
                let depth = |t: usize, z: f32| rows[t] = nearer(rows[t], z);
                batch.walk_band::<false>(b, h, &mut Vec::new(), 0, depth, |_| ());
            });
        }
        for chunks in &batches {
            let batch = Batch::project(setup, view, chunks)?;
            (depth.par_chunks(band), sums.par_chunks_mut(band * n)).into_par_iter().enumerate().for_each_init(
                Vec::new,
                |crossings, (b, (rows, sums))| {
                    let flush = |c: &[Crossing]| deposit(c, rows, sums, layering);
                    batch.walk_band::<true>(b, rows.len() / w, crossings, FLUSH_CROSSINGS, |_, _| (), flush);
                    deposit(crossings, rows, sums, layering);
                },
            );
        }
        (sums.par_chunks(band * n), cells.par_chunks_mut(band * n))
            .into_par_iter()
            .for_each(|(sums, cells)| layering.finish(sums, cells));
    }
    Ok(HairDrawing { depth, opacity: Some(layering.map(cells)), segments })
}

/// A batch of projected segments and, per band of rows, the segments crossing it.
struct Batch {
    width: usize,
    /// The segments inside the view's rows, grouped by the band they start in (list
    /// order within each group), so that a band reads its segments as a few
    /// forward runs — its own group's and the tails of the groups above — rather
    /// than gathering them from the whole batch (a cache miss each: measured, the
    /// walk's hottest load).
    segments: Vec<HairSegment>,
    /// Band `b`'s segments' places in `segments`, in list order:
    /// `items[starts[b]..starts[b + 1]]`.
    starts: Vec<u32>,
    items: Vec<u32>,
}

impl Batch {
    /// Decodes and projects `chunks` in parallel (list order: chunk, strand,
    /// segment) and bins the segments by band.
    fn project(setup: &FrameSetup<'_>, view: &View, chunks: &[(usize, usize)]) -> Result<Batch, FormatError> {
        let projected: Vec<Vec<HairSegment>> = chunks
            .par_iter()
            .map_init(StrandScratch::default, |scratch, &(l, c)| {
                let mut out = Vec::new();
                setup.hair[l].for_each_strand(c, scratch, |s| {
                    let mut follows = false;
                    for k in 1..s.points.len() {
                        let r = 0.5 * (s.radii[k - 1] + s.radii[k]);
                        let segment = project(view, s.points[k - 1], s.points[k], r);
                        if let Some(mut segment) = segment {
                            segment.tag = u32::from(follows);
                            out.push(segment);
                        }
                        follows = segment.is_some();
                    }
                })?;
                Ok(out)
            })
            .collect::<Result<_, FormatError>>()?;
        let bands = (view.height as usize).div_ceil(BAND_ROWS);
        let range = |s: &HairSegment| {
            let (lo, hi) = (s.a.y.min(s.b.y), s.a.y.max(s.b.y));
            if hi < 0.0 || lo >= view.height as f32 {
                return 0..0;
            }
            let first = (lo.max(0.0) as usize / BAND_ROWS).min(bands - 1);
            first..(hi as usize / BAND_ROWS).min(bands - 1) + 1
        };
        // Counting sorts: the segments by the band they start in (list order within
        // each), and each band's bins in list order.
        let (mut placed, mut starts) = (vec![0u32; bands + 1], vec![0u32; bands + 1]);
        for s in projected.iter().flatten() {
            let r = range(s);
            if !r.is_empty() {
                placed[r.start + 1] += 1;
            }
            for b in r {
                starts[b + 1] += 1;
            }
        }
        for b in 0..bands {
            placed[b + 1] += placed[b];
            starts[b + 1] += starts[b];
        }
        let mut segments = vec![HairSegment::NONE; placed[bands] as usize];
        let mut items = vec![0u32; starts[bands] as usize];
        let mut fill = starts.clone();
        for (i, mut s) in projected.into_iter().flatten().enumerate() {
            let r = range(&s);
            if r.is_empty() {
                continue;
            }
            s.tag |= (i as u32) << 1;
            let at = placed[r.start];
            placed[r.start] += 1;
            segments[at as usize] = s;
            for b in r {
                items[fill[b] as usize] = at;
                fill[b] += 1;
            }
        }
        Ok(Batch { width: view.width as usize, segments, starts, items })
    }

    /// The segments crossing band `b`, in list order.
    fn band(&self, b: usize) -> impl Iterator<Item = &HairSegment> {
        let items = &self.items[self.starts[b] as usize..self.starts[b + 1] as usize];
        items.iter().map(|&at| &self.segments[at as usize])
    }

    /// Draws the depth of band `b`'s segments' axes into its `rows` (binary buffers).
    fn depth_band(&self, b: usize, rows: &mut [f32]) {
        let y0 = (b * BAND_ROWS) as i64;
        for s in self.band(b) {
            draw_axis(s, self.width, y0, rows);
        }
    }

    /// Walks band `b`'s segments (the band `h` rows high): `depth(texel, z)` with
    /// the nearest depth of every crossing and, with `RECORD`, `out` the crossings,
    /// in order, handed to `flush` whenever more than `flush_at` are held (all but
    /// the last, which may still grow); the rest are in `out` at the end. A
    /// strand's crossing of a texel continues across its joints: a segment's first
    /// crossing adds to the last one when that ended its predecessor on the
    /// strand, in the same texel.
    fn walk_band<const RECORD: bool>(
        &self,
        b: usize,
        h: usize,
        out: &mut Vec<Crossing>,
        flush_at: usize,
        mut depth: impl FnMut(usize, f32),
        mut flush: impl FnMut(&[Crossing]),
    ) {
        let (w, y0) = (self.width, (b * BAND_ROWS) as i64);
        out.clear();
        // The segment whose end the last crossing reached, if it did.
        let mut ended = u32::MAX;
        for s in self.band(b) {
            let i = s.index();
            let dz = s.b.z - s.a.z;
            let mut portion = |texel: usize, t0: f32, t1: f32| {
                let (z0, z1) = (s.a.z + dz * t0, s.a.z + dz * t1);
                depth(texel, nearer(z0, z1).max(0.0));
                if !RECORD {
                    return;
                }
                let alpha = s.opacity * (t1 - t0);
                let joint = t0 == 0.0 && s.follows() && ended.wrapping_add(1) == i;
                match out.last_mut() {
                    Some(last) if joint && last.texel == texel as u32 => last.alpha += alpha,
                    _ => out.push(Crossing { texel: texel as u32, alpha, depth: z0 }),
                }
                ended = if t1 == 1.0 { i } else { u32::MAX };
            };
            crossings(s, w, y0, h, |a, t0, tm, b, t1| {
                if let Some(a) = a {
                    portion(a, t0, tm);
                }
                // The second texel has a length only where the axis moves into it.
                if let (Some(b), true) = (b, t1 > tm) {
                    portion(b, tm, t1);
                }
            });
            // The last crossing may still grow across the next joint: it stays.
            if RECORD && out.len() > flush_at {
                let last = out[out.len() - 1];
                flush(&out[..out.len() - 1]);
                out.clear();
                out.push(last);
            }
        }
    }
}

/// Crossings a walk holds before handing them on when the band's depth is final:
/// 48 KiB, in a core's L2 cache while they are written and read back.
const FLUSH_CROSSINGS: usize = 4096;

/// The most crossings a band holds while its first-hair depth is drawn (24 MiB a
/// worker, in the memory plan; the paper scene's densest band has 1.8 million).
/// A band with more is walked twice: its depth, then its deposits every
/// [`FLUSH_CROSSINGS`].
const BAND_CROSSINGS: usize = 1 << 21;
const _: () =
    assert!((BAND_CROSSINGS * std::mem::size_of::<Crossing>()) as u64 == crate::memory::plan::SHADOW_CROSSING_BYTES);

/// A strand's crossing of a texel of its band: the opacity it gathers there and the
/// depth where it enters.
#[derive(Clone, Copy, Debug)]
struct Crossing {
    texel: u32,
    alpha: f32,
    depth: f32,
}

/// Adds a band's `crossings` to its `sums`, layered from its final first-hair
/// depths `z0`.
fn deposit(crossings: &[Crossing], z0: &[f32], sums: &mut [[f64; 3]], layering: Layering) {
    for c in crossings {
        let texel = c.texel as usize;
        layering.add(texel, c.alpha, c.depth, z0[texel], sums);
    }
}

/// The nearer of two depths: one comparison, where `f32::min` also orders NaN
/// (none reaches here: projected depths are finite).
#[inline(always)]
fn nearer(a: f32, b: f32) -> f32 {
    if b < a { b } else { a }
}

/// The texels a segment's axis crosses within the band of `h` rows from `y0` (and
/// the view's `w` columns), in order from `a` to `b`: per texel of its major axis,
/// `visit(first, t0, tm, second, t1)`: the texel it enters at `t0` and, from `tm`
/// to `t1`, the minor-axis neighbour it moves into (`tm == t1`, the same texel,
/// where it does not; `None` outside the band). Every interval is computed from the
/// segment and its texel's column or row alone, so that every band, and the depth
/// and the deposits, see the same intervals.
#[inline(always)]
fn crossings(
    s: &HairSegment,
    w: usize,
    y0: i64,
    h: usize,
    visit: impl FnMut(Option<usize>, f32, f32, Option<usize>, f32),
) {
    let d = s.b - s.a;
    if d.x.abs() >= d.y.abs() {
        cells::<true>(s, w, y0, h, visit);
    } else {
        cells::<false>(s, w, y0, h, visit);
    }
}

/// [`crossings`] along the x axis (`X_MAJOR`) or the y axis.
#[inline(always)]
fn cells<const X_MAJOR: bool>(
    s: &HairSegment,
    w: usize,
    y0: i64,
    h: usize,
    mut visit: impl FnMut(Option<usize>, f32, f32, Option<usize>, f32),
) {
    let d = s.b - s.a;
    let (ma, mb, dm, na, dn) = if X_MAJOR { (s.a.x, s.b.x, d.x, s.a.y, d.y) } else { (s.a.y, s.b.y, d.y, s.a.x, d.x) };
    if !(dm != 0.0) {
        return;
    }
    let (inv_dm, inv_dn) = (1.0 / dm, 1.0 / dn);
    // The major-axis cells to walk: all of the segment's, cut to the band (rows
    // directly, or the columns where the axis is within the band's rows, widened
    // by one against rounding) and to the view.
    let (mut lo, mut hi) = (floor_i64(ma.min(mb)), floor_i64(ma.max(mb)));
    let y1 = y0 + h as i64;
    if X_MAJOR {
        if dn != 0.0 {
            let (ta, tb) = ((y0 as f32 - na) * inv_dn, (y1 as f32 - na) * inv_dn);
            let (t_lo, t_hi) = (ta.min(tb).max(0.0), ta.max(tb).min(1.0));
            if t_lo > t_hi {
                return;
            }
            let (xa, xb) = (ma + dm * t_lo, ma + dm * t_hi);
            lo = lo.max(floor_i64(xa.min(xb)) - 1);
            hi = hi.min(floor_i64(xa.max(xb)) + 1);
        }
        (lo, hi) = (lo.max(0), hi.min(w as i64 - 1));
    } else {
        (lo, hi) = (lo.max(y0), hi.min(y1 - 1));
    }
    if lo > hi {
        return;
    }
    // The major cell is in range by construction; the minor one is checked.
    let (minor_lo, minor_hi) = if X_MAJOR { (y0, y1) } else { (0, w as i64) };
    let texel = |c: i64, k: i64| {
        (k >= minor_lo && k < minor_hi)
            .then(|| if X_MAJOR { (k - y0) as usize * w + c as usize } else { (c - y0) as usize * w + k as usize })
    };
    // Walking towards +major the cell is entered at `c`, else at `c + 1`.
    let (forward, entry) = if dm > 0.0 { (true, 0.0) } else { (false, 1.0) };
    let mut c = if forward { lo } else { hi };
    // A cell is left where the next is entered: its exit parameter and minor cell
    // carry over (the same values the next cell's own formula gives, away from the
    // segment's ends, where the clamps differ and no next cell is walked).
    let mut t0 = ((c as f32 + entry - ma) * inv_dm).max(0.0);
    let mut k0 = floor_i64(na + dn * t0);
    for _ in lo..=hi {
        let exit = c as f32 + (1.0 - entry);
        let t1 = ((exit - ma) * inv_dm).min(1.0);
        let k1 = floor_near(k0, na + dn * t1);
        // Where the axis crosses into the next minor cell, if it does in this one.
        let tm = if k0 == k1 { t1 } else { ((k0.max(k1) as f32 - na) * inv_dn).max(t0).min(t1) };
        visit(texel(c, k0), t0, tm, texel(c, k1), t1);
        c += if forward { 1 } else { -1 };
        (t0, k0) = (t1, k1);
    }
}

/// `⌊x⌋`, found by comparison from `k` where it is within one of it — the walk's
/// minor cell moves by at most one per step — and by conversion elsewhere.
#[inline(always)]
fn floor_near(k: i64, x: f32) -> i64 {
    if k.unsigned_abs() < 1 << 23 {
        let kf = k as f32;
        if x >= kf {
            if x < kf + 1.0 {
                return k;
            }
            if x < kf + 2.0 {
                return k + 1;
            }
        } else if x >= kf - 1.0 {
            return k - 1;
        }
    }
    floor_i64(x)
}

/// A hair segment in `view`'s raster space, cut at the near plane; `None` where it
/// lies behind the view, beside it, or does not project.
fn project(view: &View, a: Vec3, b: Vec3, radius: f32) -> Option<HairSegment> {
    let mut a = view.view_from_render.transform_point3(a);
    let mut b = view.view_from_render.transform_point3(b);
    if a.z < view.near && b.z < view.near {
        return None;
    }
    if a.z < view.near {
        a = a.lerp(b, (view.near - a.z) / (b.z - a.z));
    } else if b.z < view.near {
        b = b.lerp(a, (view.near - b.z) / (a.z - b.z));
    }
    let (sa, sb) = (view.to_screen(a), view.to_screen(b));
    let right = view.width as f32 + 1.0;
    if !(sa.is_finite() && sb.is_finite()) || sa.x.max(sb.x) < -1.0 || sa.x.min(sb.x) > right {
        return None;
    }
    // Never negative or NaN, so that every opacity is a number in [0, 1).
    let width = (2.0 * radius / view.texel_size(0.5 * (a.z + b.z))).clamp(0.0, f32::MAX);
    let (a, b) = (Vec3::new(sa.x, sa.y, a.z), Vec3::new(sb.x, sb.y, b.z));
    Some(HairSegment { a, b, opacity: width * (b - a).truncate().length(), tag: 0 })
}

/// Writes the depth of a segment's axis into every texel of the band `rows`
/// (starting at row `y0`) it passes through: one sample per texel along the major
/// axis (an 8-connected line, one texel wide as in the paper), each the same
/// sample whichever band draws it. Rejected: a line of the hair's width where
/// texels are finer than the hair — the strand's own lookups, taken on its axis,
/// then see its near surface and shadow themselves unless the bias grows by the
/// radius (the stress suite's bias sweep found it).
fn draw_axis(s: &HairSegment, w: usize, y0: i64, rows: &mut [f32]) {
    let span = (s.b - s.a).truncate().abs().max_element();
    let steps = (span.ceil() as u32).clamp(1, 1 << 16);
    let (i0, i1) = band_samples(s.a.y, s.b.y, steps, y0, rows.len() / w);
    // Stepped incrementally from the band's first sample: the positions depend on
    // the band layout (fixed), never on the thread count.
    let d = (s.b - s.a) / steps as f32;
    let mut p = Vec3::new(s.a.x, s.a.y - y0 as f32, s.a.z) + d * i0 as f32;
    let (wf, hf) = (w as f32, (rows.len() / w) as f32);
    for _ in i0..=i1 {
        // Truncation is the floor for the non-negative coordinates that pass.
        if p.x >= 0.0 && p.y >= 0.0 && p.x < wf && p.y < hf {
            let texel = &mut rows[p.y as usize * w + p.x as usize];
            *texel = texel.min(p.z.max(0.0));
        }
        p += d;
    }
}

/// The sample indices in `0..=steps` of a segment from row `ya` to row `yb` whose
/// row may lie in the band of `h` rows from `y0` (each is still checked).
fn band_samples(ya: f32, yb: f32, steps: u32, y0: i64, h: usize) -> (u32, u32) {
    let dy = yb - ya;
    if dy == 0.0 {
        return (0, steps);
    }
    let ta = (y0 as f32 - ya) / dy;
    let tb = ((y0 + h as i64) as f32 - ya) / dy;
    let (lo, hi) = (ta.min(tb), ta.max(tb));
    let i0 = ((lo * steps as f32).floor().max(0.0) as u32).saturating_sub(1).min(steps);
    let i1 = ((hi * steps as f32).ceil().max(0.0) as u32).saturating_add(1).min(steps);
    (i0, i1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The walk's floor from a nearby cell is the floor, wherever it starts.
    #[test]
    fn the_floor_from_a_nearby_cell_is_the_floor() {
        let xs = [-3.0f32, -2.5, -1.0, -1e-7, 0.0, 1e-7, 0.999_999_9, 1.0, 2.0, 2.999_999_8, 1023.5, 1e7, 3e9, -3e9];
        for x in xs.into_iter().chain((0..2000).map(|i| i as f32 * 0.013 - 7.0)) {
            for dk in -3..=3 {
                let k = floor_i64(x) + dk;
                assert_eq!(floor_near(k, x), floor_i64(x), "x {x}, from {k}");
            }
        }
        assert_eq!(floor_near(i64::MAX, 1.5), 1);
        assert_eq!(floor_near(0, f32::NAN), floor_i64(f32::NAN));
    }
    use crate::render::raster::Projection;
    use glam::{Mat4, Vec2};

    /// Hair of several chunks drawn in one batch, and one chunk per batch (each
    /// projected twice, depth of all first): the same buffers, bit for bit.
    #[test]
    fn batches_draw_what_one_batch_draws() {
        let text = "[camera]\norigin = [0, 0, 1]\ntarget = [0, 0, 0]\nfov_y_deg = 40\nwidth = 8\nheight = 8\n\
                    [[hair]]\ngenerate = { preset = \"paper\", strands = 3000 }\n";
        let scene = crate::scene::parse(text, std::path::Path::new("batches.toml")).unwrap();
        let setup = FrameSetup::new(&scene);
        let bounds = setup.hair[0].bounds();
        let extent = bounds.extent().max_element();
        let view = View {
            view_from_render: Mat4::from_translation(Vec3::new(0.0, 0.0, extent) - bounds.center()),
            projection: Projection::Orthographic { scale: 200.0 / extent, center: Vec2::splat(100.0) },
            width: 200,
            height: 200,
            near: 0.0,
        };
        let work: Vec<(usize, usize)> = (0..setup.hair[0].chunk_bounds.len()).map(|c| (0, c)).collect();
        assert!(work.len() >= 3, "{} chunks", work.len());
        let layering = Some(Layering { layers: 4, inv_layer_depth: 96.0 / bounds.extent().length() });
        let one = draw_in_batches(&setup, &view, &work, layering, u64::MAX, BAND_CROSSINGS).unwrap();
        let many = draw_in_batches(&setup, &view, &work, layering, 1, BAND_CROSSINGS).unwrap();
        // Bands holding almost nothing: each walked twice, the same bits.
        let twice = draw_in_batches(&setup, &view, &work, layering, u64::MAX, 1).unwrap();
        let bits = |d: &HairDrawing| {
            let o = d.opacity.as_ref().unwrap();
            let layers: Vec<(u32, [u16; 2])> = o.cells.iter().map(|l| (l.optical_depth.to_bits(), l.rise)).collect();
            (d.depth.iter().map(|z| z.to_bits()).collect::<Vec<_>>(), layers)
        };
        assert_eq!(bits(&one), bits(&many));
        assert_eq!(bits(&one), bits(&twice));
        // Real hair was drawn: most texels under the hair hold some.
        let covered = one.depth.iter().filter(|z| z.is_finite()).count();
        assert!(covered > 200 * 200 / 4, "{covered} texels");
        let o = one.opacity.as_ref().unwrap();
        assert!(o.cells.iter().any(|l| l.optical_depth > 0.5));
    }
}
