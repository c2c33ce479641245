//! Procedural hair: strands grown on an ellipsoid head, streamed into a sink.
//!
//! Input: [`HairParams`] (a [preset](HairParams::preset), a scene's table, or the
//! `hairgen` command's flags). Output: strands handed one by one to a sink, usually
//! a [`SegmentFileWriter`] ([`write_file`], [`write_memory`]).
//!
//! Invariants:
//! - Streaming: [`generate`] holds one strand at a time, in one pair of buffers it
//!   reuses (no allocation per strand once they fit the longest strand), so a
//!   billion segments cost the memory of a few strands plus the writer's window.
//! - Determinism: strand `i` is a pure function of the parameters and `(seed, i)`
//!   through a hand-written SplitMix64 (`hairgen/rng.rs` says why not a crate), so
//!   the same parameters give the same strands bit for bit, in any order, on any
//!   thread count. (Across platforms only up to the platform's `sin`/`cos`/`exp`.)
//! - Counts: strand `i` has `points_per_strand` points, or, with `segments_total`,
//!   `floor(S/N)` or `floor(S/N) + 1` segments spread evenly by index so the total
//!   is exactly `S` (the paper's 810,326 segments on 101,608 hairs).
//! - Geometry (metres, Y up, face toward +Z): roots on the head ellipsoid inside
//!   the scalp cap (`hairgen/scalp.rs`: a jittered Fibonacci lattice, the face left
//!   bare); every other point outside the ellipsoid; root radius exactly `radius`,
//!   tapering linearly to `radius * tip_radius_scale`.
//! - Bounds: at most [`MAX_POINTS`] points ([`HairParams::validate`]), and
//!   [`write_file`] refuses, before writing, strands whose file cannot fit the free
//!   space of the output's file system; the writer stops on Ctrl-C or SIGTERM
//!   ([`crate::cancel`]) and removes its temporary file.
//!
//! Cost: O(points) time, a few square roots and one sine per point; O(longest
//! strand) memory. [`generate_parallel`] gives the same strands in the same order,
//! grown on rayon's threads in bounded batches (a few megabytes); [`write_file`]
//! and [`write_memory`] use it.

mod batch;
mod presets;
mod rng;
mod scalp;
mod strand;
#[cfg(test)]
mod tests;

pub use batch::generate_parallel;
pub use presets::{PAPER_SEGMENTS, PAPER_STRANDS, PRESET_NAMES};
pub use scalp::FACE_POLAR_DEG;
pub use strand::SHELL_MIN;

use crate::error::Place;
use crate::files::destination::Destinations;
use crate::geom::Bounds;
use crate::ingest::format::layout::MAX_STRAND_POINTS;
use crate::ingest::format::{FormatError, RadiusSpec, SegmentFileWriter, WriteSummary, WriterOptions};
use glam::Vec3;
use std::path::Path;

/// The most points one set of parameters may generate (2^36, a segment file of
/// at least 412 GB): a stated bound, so that a mistyped count is refused at once
/// instead of running until the disk or the memory is full.
pub const MAX_POINTS: u64 = 1 << 36;

/// What to grow. Missing fields of a deserialized table take the `default` preset's values.
#[derive(Clone, Debug, serde::Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct HairParams {
    /// A count in a table may be written as a float with no fraction (`1e8`): see [`whole`].
    #[serde(deserialize_with = "whole")]
    pub strands: u64,
    /// Points per strand, at least 2; ignored when `segments_total` is set.
    #[serde(deserialize_with = "whole")]
    pub points_per_strand: u32,
    /// When set, distribute exactly this many segments over the strands (used by the paper preset).
    #[serde(deserialize_with = "whole_or_none")]
    pub segments_total: Option<u64>,
    pub seed: u64,
    pub head_center: [f32; 3],
    /// Semi-axes of the ellipsoid scalp.
    pub head_radii: [f32; 3],
    /// The cap's upper edge, degrees from +Y (0 = top of head).
    pub scalp_min_polar_deg: f32,
    /// How far down the scalp cap reaches, degrees from +Y (e.g. 110).
    pub scalp_max_polar_deg: f32,
    pub length: f32,
    /// Relative length variation: each strand is `length * (1 ± length_jitter)`.
    pub length_jitter: f32,
    pub radius: f32,
    /// Radius at the tip relative to the root; 1 = constant.
    pub tip_radius_scale: f32,
    pub style: Style,
    /// Metres across the strand.
    pub wave_amplitude: f32,
    /// Waves (or curl turns) per strand.
    pub wave_frequency: f32,
    /// 0 = hair sticks straight out along the normal, 1 = hangs down strongly.
    pub gravity: f32,
    /// Per-strand random direction variation (length of a random vector added to the root direction).
    pub jitter: f32,
    /// Linear RGB; `None`: no colour stored.
    pub colour: Option<[f32; 3]>,
    /// Relative per-strand colour variation.
    pub colour_jitter: f32,
}

/// The strand shape across the guide curve.
#[derive(Clone, Copy, Debug, serde::Deserialize, serde::Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Style {
    Straight,
    /// A planar sine wave.
    Wavy,
    /// A helix.
    Curly,
}

impl Default for HairParams {
    fn default() -> Self {
        presets::default_params()
    }
}

/// A parameter out of range: which one and why.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{field}: {what}")]
pub struct ParamError {
    pub field: &'static str,
    pub what: String,
}

/// The range a parameter must lie in.
#[derive(Clone, Copy)]
enum Want {
    Positive,
    NonNegative,
    Within(f32, f32),
}

/// What [`generate`] produced.
#[derive(Clone, Debug, PartialEq)]
pub struct GenReport {
    pub strands: u64,
    pub points: u64,
    pub segments: u64,
    /// The box of every point.
    pub bounds: Bounds,
}

/// A failure of [`generate`]: bad parameters (before any strand), or the sink's own error.
#[derive(Debug, thiserror::Error)]
pub enum GenError<E> {
    #[error("invalid hair parameters: {0}")]
    Params(ParamError),
    #[error(transparent)]
    Sink(E),
}

impl HairParams {
    /// A named preset: "default", "paper", "tiny", "long" or "curly" (see [`PRESET_NAMES`]).
    pub fn preset(name: &str) -> Option<HairParams> {
        presets::preset(name)
    }

    /// The number of segments of strand `index` (meaningful for valid parameters).
    pub fn segments_of(&self, index: u64) -> u64 {
        match self.segments_total {
            None => u64::from(self.points_per_strand).saturating_sub(1),
            Some(total) => {
                let (n, i) = (u128::from(self.strands.max(1)), u128::from(index));
                let (base, extra) = (u128::from(total) / n, u128::from(total) % n);
                (base + (i + 1) * extra / n - i * extra / n) as u64
            }
        }
    }

    /// Total (strands, points, segments) that [`generate`] will produce (for
    /// valid parameters; saturating otherwise).
    pub fn totals(&self) -> (u64, u64, u64) {
        let per_strand = u64::from(self.points_per_strand).saturating_sub(1);
        let segments = self.segments_total.unwrap_or(self.strands.saturating_mul(per_strand));
        (self.strands, segments.saturating_add(self.strands), segments)
    }

    /// Checks every field, naming the first one out of range.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.check_counts()?;
        self.check_head()?;
        use Want::{NonNegative, Positive, Within};
        let checks = [
            ("length", self.length, Positive),
            ("length_jitter", self.length_jitter, Within(0.0, 0.99)),
            ("radius", self.radius, Positive),
            ("tip_radius_scale", self.tip_radius_scale, NonNegative),
            ("wave_amplitude", self.wave_amplitude, NonNegative),
            ("wave_frequency", self.wave_frequency, NonNegative),
            ("gravity", self.gravity, Within(0.0, 100.0)),
            ("jitter", self.jitter, NonNegative),
            ("colour_jitter", self.colour_jitter, Within(0.0, 1.0)),
        ];
        for (field, v, want) in checks {
            want.check(field, v)?;
        }
        match self.colour {
            Some(c) if !c.iter().all(|v| v.is_finite() && *v >= 0.0) => {
                bad("colour", format!("must be three finite numbers >= 0, got {c:?}"))
            }
            _ => Ok(()),
        }
    }

    fn check_counts(&self) -> Result<(), ParamError> {
        let (n, k) = (self.strands, self.points_per_strand);
        let max_segments = u64::from(MAX_STRAND_POINTS) - 1;
        match self.segments_total {
            _ if n == 0 => bad("strands", "must be at least 1".into()),
            None if !(2..=MAX_STRAND_POINTS).contains(&k) => {
                bad("points_per_strand", format!("must be 2 to {MAX_STRAND_POINTS}, got {k}"))
            }
            None if n.checked_mul(u64::from(k)).is_none() => {
                bad("strands", format!("{n} strands of {k} points overflow"))
            }
            Some(s) if s < n => bad("segments_total", format!("{s} segments cannot give each of {n} strands one")),
            Some(s) if s.div_ceil(n) > max_segments => {
                bad("segments_total", format!("{s} segments need more than {max_segments} per strand"))
            }
            Some(s) if s.checked_add(n).is_none() => bad("segments_total", format!("{s} segments overflow")),
            _ if self.totals().1 > MAX_POINTS => bad(
                "strands",
                format!(
                    "{n} strands make {} points (a segment file of at least {:.1} TB), more than the limit of {MAX_POINTS}",
                    self.totals().1,
                    self.min_file_bytes() as f64 / 1e12
                ),
            ),
            _ => Ok(()),
        }
    }

    /// The fewest bytes a segment file of these strands takes (header, point
    /// counts, quantized points, colours; radii and the chunk table come on top).
    pub fn min_file_bytes(&self) -> u64 {
        let (strands, points, _) = self.totals();
        let colours = if self.colour.is_some() { 12 } else { 0 };
        let per_strand = strands.saturating_mul(4 + colours);
        (crate::ingest::format::layout::HEADER_LEN as u64)
            .saturating_add(points.saturating_mul(6))
            .saturating_add(per_strand)
    }

    /// The bytes of the segment file these strands make with `options` and the raw
    /// codec (an upper bound with zstd): header, point counts, quantized points,
    /// radii when the strands taper, colours, and the chunk table for the most
    /// chunks the writer can cut (it fills a chunk to at least half unless a
    /// window or a long strand ends it). Exact but for the table, 80 bytes a chunk.
    pub fn file_bytes(&self, options: &WriterOptions) -> u64 {
        let (strands, points, _) = self.totals();
        let radii = if self.tip_radius_scale == 1.0 { 0 } else { 2 };
        let colours = if self.colour.is_some() { 12 } else { 0 };
        let chunk = u64::from(options.chunk_points.max(2));
        let window = (options.window_points as u64).max(chunk);
        let chunks = strands.min(points.div_ceil(chunk).saturating_mul(2)) + points.div_ceil(window) + 1;
        (crate::ingest::format::layout::HEADER_LEN as u64)
            .saturating_add(strands.saturating_mul(4 + colours))
            .saturating_add(points.saturating_mul(6 + radii))
            .saturating_add(chunks.saturating_mul(crate::ingest::format::layout::CHUNK_ENTRY_LEN as u64))
    }

    /// The most bytes generating these strands holds besides the file it writes:
    /// the writer's window (points and radii as pushed, the window's encoded chunks,
    /// its strand list and Morton order: 28 bytes a point and 48 a strand at most)
    /// and the generator's batches (about 1 MiB a thread: `batch.rs`).
    pub fn generation_bytes(&self, options: &WriterOptions, threads: usize) -> u64 {
        let (strands, points, _) = self.totals();
        let window = points.min(options.window_points as u64);
        // Every strand has at least two points.
        let window_strands = strands.min(window / 2 + 1);
        window * 28 + window_strands * 48 + threads as u64 * (1 << 20)
    }

    fn check_head(&self) -> Result<(), ParamError> {
        if !self.head_center.iter().all(|x| x.is_finite()) {
            return bad("head_center", format!("must be finite, got {:?}", self.head_center));
        }
        if !self.head_radii.iter().all(|r| r.is_finite() && *r > 0.0) {
            return bad("head_radii", format!("must be finite and positive, got {:?}", self.head_radii));
        }
        let (lo, hi) = (self.scalp_min_polar_deg, self.scalp_max_polar_deg);
        if (0.0..180.0).contains(&lo) && lo < hi && hi <= 180.0 {
            return Ok(());
        }
        let field = if (0.0..180.0).contains(&lo) { "scalp_max_polar_deg" } else { "scalp_min_polar_deg" };
        bad(field, format!("need 0 <= scalp_min_polar_deg ({lo}) < scalp_max_polar_deg ({hi}) <= 180"))
    }
}

/// Deserializes a count written as an integer or as a float with no fraction
/// (TOML's `1e8`, which a person means as 100,000,000), refusing fractions,
/// negatives and what does not fit.
fn whole<'de, D: serde::Deserializer<'de>, T: TryFrom<u64>>(d: D) -> Result<T, D::Error> {
    struct Whole;
    impl serde::de::Visitor<'_> for Whole {
        type Value = u64;
        fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str("a whole number (e.g. 20000 or 2e4)")
        }
        fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<u64, E> {
            Ok(v)
        }
        fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<u64, E> {
            u64::try_from(v).map_err(|_| E::custom(format!("must be at least 0, got {v}")))
        }
        fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<u64, E> {
            // Below 2^63 every f64 with no fraction converts exactly.
            if v.is_finite() && v.fract() == 0.0 && (0.0..9.2e18).contains(&v) {
                Ok(v as u64)
            } else {
                Err(E::custom(format!("must be a whole number from 0 to 9.2e18, got {v}")))
            }
        }
    }
    let v = d.deserialize_any(Whole)?;
    T::try_from(v).map_err(|_| serde::de::Error::custom(format!("{v} is too large")))
}

/// [`whole`] for an optional count.
fn whole_or_none<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<u64>, D::Error> {
    whole(d).map(Some)
}

fn bad(field: &'static str, what: String) -> Result<(), ParamError> {
    Err(ParamError { field, what })
}

impl Want {
    fn check(self, field: &'static str, v: f32) -> Result<(), ParamError> {
        let ok = v.is_finite()
            && match self {
                Want::Positive => v > 0.0,
                Want::NonNegative => v >= 0.0,
                Want::Within(lo, hi) => (lo..=hi).contains(&v),
            };
        let need = match self {
            _ if ok => return Ok(()),
            Want::Positive => "a positive number".to_string(),
            Want::NonNegative => "a number >= 0".to_string(),
            Want::Within(lo, hi) => format!("in [{lo}, {hi}]"),
        };
        bad(field, format!("must be {need}, got {v}"))
    }
}

/// What [`generate`] hands each strand to: (points, radii, colour).
pub type StrandSink<'a, E> = dyn FnMut(&[Vec3], &[f32], Option<[f32; 3]>) -> Result<(), E> + 'a;

/// Grows every strand in index order and hands each to `sink` as (points, radii,
/// colour). The slices live in two buffers reused for every strand.
pub fn generate<E>(params: &HairParams, sink: &mut StrandSink<'_, E>) -> Result<GenReport, GenError<E>> {
    params.validate().map_err(GenError::Params)?;
    let grower = strand::Grower::new(params);
    let longest = params.segments_total.map_or(u64::from(params.points_per_strand), |s| s.div_ceil(params.strands) + 1);
    let (mut points, mut radii) = (Vec::with_capacity(longest as usize), Vec::with_capacity(longest as usize));
    let mut report = GenReport::EMPTY;
    for i in 0..params.strands {
        points.clear();
        radii.clear();
        let colour = grower.strand(i, params.segments_of(i) as u32 + 1, &mut points, &mut radii);
        report.add(&points);
        sink(&points, &radii, colour).map_err(GenError::Sink)?;
    }
    Ok(report)
}

impl GenReport {
    const EMPTY: GenReport = GenReport { strands: 0, points: 0, segments: 0, bounds: Bounds::EMPTY };

    fn add(&mut self, points: &[Vec3]) {
        for &p in points {
            self.bounds.extend(p);
        }
        self.strands += 1;
        self.points += points.len() as u64;
        self.segments += points.len() as u64 - 1;
    }
}

/// Generates `params` into the segment file `path` (written under a temporary name
/// and renamed when whole).
///
/// Refused before any work: parameters out of range, an output that is a folder or
/// whose folder takes no file (the folder is made when missing: [`Destinations`]),
/// and an output that cannot fit the free space of the folder's file system
/// ([`HairParams::min_file_bytes`]). A failed run leaves neither the file nor a
/// folder it made.
pub fn write_file(params: &HairParams, path: &Path, options: WriterOptions) -> Result<WriteSummary, FormatError> {
    params.validate().map_err(|e| param_error(path, &e))?;
    let mut outputs = Destinations::new();
    outputs.file("-o", path)?;
    // The raw codec's size is known to the chunk table; zstd's is not known before
    // the points are compressed, so only the points' raw size counts for it (as ever).
    let need = match options.codec {
        crate::ingest::format::Codec::Raw => params.file_bytes(&options),
        crate::ingest::format::Codec::Zstd(_) => params.min_file_bytes(),
    };
    check_free_space(params, need, path)?;
    let mut writer = SegmentFileWriter::create(path, options)?;
    push_all(params, &mut writer, path)?;
    let summary = writer.finish()?;
    outputs.keep();
    Ok(summary)
}

/// Generates `params` into an in-memory segment file called `name` and returns its bytes.
pub fn write_memory(params: &HairParams, name: &str, options: WriterOptions) -> Result<Vec<u8>, FormatError> {
    params.validate().map_err(|e| param_error(Path::new(name), &e))?;
    let mut writer = SegmentFileWriter::in_memory(name, options)?;
    push_all(params, &mut writer, Path::new(name))?;
    Ok(writer.finish_to_memory()?.0)
}

fn push_all(params: &HairParams, writer: &mut SegmentFileWriter, name: &Path) -> Result<GenReport, FormatError> {
    let mut push =
        |points: &[Vec3], radii: &[f32], colour| writer.push_strand(points, RadiusSpec::PerPoint(radii), colour);
    generate_parallel(params, &mut push).map_err(|e| match e {
        GenError::Params(e) => param_error(name, &e),
        GenError::Sink(e) => e,
    })
}

/// An error if the file system of `path`'s folder has fewer than `need` bytes free
/// for the strands of `params` (nothing is checked where the free space cannot be
/// read). The message names the counts that size the file.
fn check_free_space(params: &HairParams, need: u64, path: &Path) -> Result<(), FormatError> {
    let folder = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let Ok(fs) = rustix::fs::statvfs(folder) else { return Ok(()) };
    let free = fs.f_bavail.saturating_mul(fs.f_frsize);
    if need <= free {
        return Ok(());
    }
    let gb = |b: u64| b as f64 / 1e9;
    let (strands, points, _) = params.totals();
    let what = format!(
        "{strands} strands of {points} points in all need at least {:.1} GB, only {:.1} GB are free in {} (fewer --strands or --points-per-strand, or another folder)",
        gb(need),
        gb(free),
        folder.display()
    );
    Err(FormatError::io(path, std::io::Error::new(std::io::ErrorKind::StorageFull, what)))
}

/// Bad parameters reported by the segment-file functions, which speak [`FormatError`].
fn param_error(name: &Path, e: &ParamError) -> FormatError {
    FormatError::invalid(name, Place::Whole, format!("hair parameters: {e}"))
}
