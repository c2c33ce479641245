//! The conversion driver: hair files in, one segment file out.
//!
//! Input: a [`ConvertRequest`] of raw command-line values (strings and numbers as
//! typed). [`ConvertSettings::from_request`] validates all of them, and detects
//! every input's format, before any work starts, so a typo costs nothing. Output:
//! [`convert`] streams every input through its importer, applies the transform,
//! and pushes the strands into one [`SegmentFileWriter`]; several inputs merge into
//! one file.
//!
//! Conventions:
//! - The transform is `p' = R · (s · p) + t`: uniform scale `s` first, then the
//!   rotation about an axis through the origin, then the translation.
//! - Radii read from a file are in the file's units and are scaled by `|s|`.
//!   `--radius` is in **output** units and applies only to strands whose format
//!   carries no radius; it is not scaled. Without it such strands get a radius
//!   chosen from the data's own scale ([`auto_radius`], reported), never a fixed
//!   number that is right in one unit system only.
//! - `--units m|cm|mm` names the unit of the input's coordinates; the output is
//!   then in metres (the unit factor is applied before `--scale`), and lengths may
//!   carry a unit (`--radius 40um`).
//! - `--force-radius` (also output units, not scaled) gives every strand the same
//!   radius, replacing the file's (for files whose thickness is a placeholder).
//!
//! Sequences ([`sequence`]): inputs holding `{frame}` (or a `frames` range) make a
//! [`ConvertPlan::Sequence`], one conversion per frame, every frame's input checked
//! before any is converted.
//!
//! Output: the output must end in `.hsf` and not be a folder (checked with the
//! options); its folder is made when missing ([`Destinations`]). A conversion that
//! writes no strand, or drops strands (fewer than two points), says so in
//! [`ConvertReport::warning`]; with `strict` it is an error and nothing is written.
//!
//! Invariants: on any error the writer is dropped, which removes its temporary
//! file, and a folder the conversion made is removed again, so a failed run leaves
//! nothing. Cost: one pass over each input; memory is the writer's window plus one
//! strand.

pub mod sequence;

pub use sequence::{ConvertPlan, FrameConversion, SequenceReport, convert_sequence};

use crate::files::destination::{self, DestinationError, Destinations, Extensions};
use crate::geom::Bounds;
use crate::ingest::format::{Codec, FormatError, RadiusSpec, SegmentFileWriter, WriterOptions};
use crate::ingest::import::{self, HairFormat, ImportError, ImportReport, Strand};
use glam::{Quat, Vec3};
use std::fmt;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The radius rule for strands whose format carries none and that were given
/// none: the radius at which the strands, laid side by side, would cover the
/// largest face of their bounding box once (`A / 2ΣL`), kept between
/// [`AUTO_RADIUS_MIN`] and [`AUTO_RADIUS_MAX`] times the box's diagonal. Dense
/// hair (a full head: 10⁴–10⁵ strands) meets the lower bound, a human hair on a
/// human head (35 µm on a 35 cm box); sparse guide curves, which stand for many
/// hairs, get thicker up to the upper one. The rule is free of units: the same
/// hair in metres or centimetres gets the same radius relative to its size.
///
/// Rejected: the old fixed 0.0035 output units (right for centimetres only: 7 mm
/// strands on a head modelled in metres), and a fraction of the median segment
/// length (which measures the tessellation, not the hair).
pub fn auto_radius(scale: &HairScale) -> Option<f32> {
    let e = scale.bounds.extent().as_dvec3();
    let diagonal = e.length();
    if scale.bounds.is_empty() || !(diagonal > 0.0 && diagonal.is_finite()) {
        return None;
    }
    let face = (e.x * e.y).max(e.y * e.z).max(e.x * e.z);
    let cover = if scale.length > 0.0 { face / (2.0 * scale.length) } else { 0.0 };
    let r = cover.clamp(AUTO_RADIUS_MIN * diagonal, AUTO_RADIUS_MAX * diagonal);
    Some(r as f32).filter(|r| r.is_finite() && *r > 0.0)
}

/// The thinnest automatic radius, as a fraction of the hair's bounding-box diagonal.
pub const AUTO_RADIUS_MIN: f64 = 1e-4;
/// The thickest automatic radius, as a fraction of the hair's bounding-box diagonal.
pub const AUTO_RADIUS_MAX: f64 = 5e-3;

/// The size of some hair: what [`auto_radius`] reads.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HairScale {
    /// The box of every point (output units).
    pub bounds: Bounds,
    /// The summed length of every strand (output units).
    pub length: f64,
    /// Whether some strand carries no radius of its own.
    pub lacks_radii: bool,
}

impl Default for HairScale {
    fn default() -> Self {
        HairScale { bounds: Bounds::EMPTY, length: 0.0, lacks_radii: false }
    }
}

impl HairScale {
    /// Counts one strand (its points already in output units).
    pub fn add(&mut self, points: &[Vec3], has_radii: bool) {
        for p in points {
            self.bounds.extend(*p);
        }
        self.length += points.windows(2).map(|w| f64::from(w[0].distance(w[1]))).sum::<f64>();
        self.lacks_radii |= !has_radii;
    }
}

/// A unit of length a file or a scene may state.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Unit {
    M,
    Cm,
    Mm,
}

impl Unit {
    pub const ALL: [Unit; 3] = [Unit::M, Unit::Cm, Unit::Mm];

    pub fn metres(self) -> f64 {
        match self {
            Unit::M => 1.0,
            Unit::Cm => 0.01,
            Unit::Mm => 0.001,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Unit::M => "m",
            Unit::Cm => "cm",
            Unit::Mm => "mm",
        }
    }

    pub fn from_name(name: &str) -> Option<Unit> {
        Unit::ALL.into_iter().find(|u| u.name() == name)
    }
}

/// Parses a length, optionally with a unit (`0.004`, `40um`, `0.04mm`, `4e-5m`):
/// a bare number is in output units; a unit needs the output's unit (`metres`:
/// `Some(1.0)` when the output is in metres) to be converted.
pub fn parse_length(text: &str, flag: &str, output_metres: Option<f64>) -> Result<f32, ConvertError> {
    let t = text.trim();
    let split = t.find(|c: char| c.is_ascii_alphabetic() && c != 'e' && c != 'E').unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let value: f64 = number.trim().parse().ok().filter(|v: &f64| v.is_finite()).ok_or_else(|| {
        settings_error(format!("{flag} {text}: not a finite number (with an optional unit m, cm, mm, um)"))
    })?;
    let factor = match unit.trim() {
        "" => return Ok(value as f32),
        "m" => 1.0,
        "cm" => 0.01,
        "mm" => 0.001,
        "um" | "µm" => 1e-6,
        other => return Err(settings_error(format!("{flag} {text}: unknown unit `{other}` (m, cm, mm, um)"))),
    };
    let metres = output_metres.ok_or_else(|| {
        settings_error(format!(
            "{flag} {text}: a length with a unit needs --units (the input's unit; the output is then in metres)"
        ))
    })?;
    Ok((value * factor / metres) as f32)
}

/// The name a segment file must have, and the hint for another.
pub const HSF_NAME: Extensions = Extensions {
    expected: &["hsf"],
    hint: "convert writes a segment file; for OBJ, HAIR, Mitsuba or USD text, convert to .hsf and then `hairconv export FILE.hsf -o OUT`",
};

/// Raw conversion options as the user typed them.
#[derive(Clone, Debug, Default)]
pub struct ConvertRequest {
    /// Input files; several are merged into one output. `{frame}` or `{frame:04}`
    /// makes a sequence (every frame found, or those of --frames).
    pub inputs: Vec<PathBuf>,
    /// The segment file to write, ending in .hsf (a `{frame}` pattern for a
    /// sequence); its folder is made when missing.
    pub output: PathBuf,
    /// Input format: tressfx-ascii, tressfx3, tressfx4, hair, usc, obj, pbrt, mitsuba,
    /// usd or alembic [default: detected from the file's first bytes and extension].
    pub format: Option<String>,
    /// Uniform scale, applied first; non-zero [default: 1].
    pub scale: Option<f32>,
    /// Translation, applied last [default: 0,0,0].
    pub translate: Option<String>,
    /// Rotation by DEGREES about the axis through the origin, after the scale
    /// [default: none].
    pub rotate: Option<String>,
    /// Radius of strands whose format has none: a length in output units, or with a
    /// unit (`40um`, `0.04mm`; needs --units) [default: chosen from the hair's own
    /// scale and printed: A/2ΣL within 1e-4..5e-3 of its box diagonal].
    pub radius: Option<String>,
    /// Give every strand this radius (output units, or with a unit as --radius),
    /// ignoring the file's radii: for files whose thickness is a placeholder
    /// [default: none].
    pub force_radius: Option<String>,
    /// The unit of the input's coordinates: m, cm or mm. The output is then in
    /// metres [default: none; coordinates are kept as they are].
    pub units: Option<String>,
    /// Payload compression: raw (or none), zstd (level 3) or zstd:LEVEL (at most
    /// 22) [default: raw].
    pub compress: Option<String>,
    /// The most points per chunk, 2 to 4194304 (a longer strand gets a chunk of its
    /// own) [default: 65536].
    pub chunk_points: Option<u32>,
    /// Frames of a sequence: N, A-B or A-B:STEP (inclusive); each input must exist
    /// [default: every frame the first input pattern finds].
    pub frames: Option<String>,
    /// Refuse, writing nothing, a conversion that writes no strand or drops strands
    /// (`hairconv convert --strict`).
    pub strict: bool,
    /// Stops the conversion between strands (the binary cancels it on Ctrl-C).
    pub cancel: crate::cancel::CancelToken,
}

/// A similarity transform applied to every point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transform {
    pub scale: f32,
    pub rotation: Quat,
    pub translation: Vec3,
}

impl Transform {
    pub const IDENTITY: Transform = Transform { scale: 1.0, rotation: Quat::IDENTITY, translation: Vec3::ZERO };

    pub fn is_identity(&self) -> bool {
        *self == Transform::IDENTITY
    }

    #[inline]
    pub fn point(&self, p: Vec3) -> Vec3 {
        self.rotation * (p * self.scale) + self.translation
    }

    /// A radius in input units, in output units.
    #[inline]
    pub fn radius(&self, r: f32) -> f32 {
        r * self.scale.abs()
    }
}

/// Validated conversion settings.
#[derive(Clone, Debug)]
pub struct ConvertSettings {
    /// Each input with its (named or detected) format.
    pub inputs: Vec<(PathBuf, HairFormat)>,
    pub output: PathBuf,
    pub transform: Transform,
    /// The radius of strands whose format has none, in output units; `None`:
    /// chosen by [`auto_radius`] from a first pass over the inputs.
    pub default_radius: Option<f32>,
    /// When set, the radius of every strand (output units), replacing the file's.
    pub forced_radius: Option<f32>,
    pub writer: WriterOptions,
    /// A [`ConvertWarning`] is an error, and nothing is written.
    pub strict: bool,
}

/// An error of a conversion.
#[derive(Debug, thiserror::Error)]
pub enum ConvertError {
    #[error("{0}")]
    Settings(String),
    #[error(transparent)]
    Import(#[from] ImportError),
    #[error(transparent)]
    Output(#[from] FormatError),
    #[error(transparent)]
    Sequence(#[from] crate::animation::pattern::ExpandError),
    #[error("frame {frame}: {source}")]
    Frame { frame: u32, source: Box<ConvertError> },
    #[error(transparent)]
    Destination(#[from] DestinationError),
    #[error("{}: {warning}; nothing written (--strict)", path.display())]
    Strict { path: PathBuf, warning: ConvertWarning },
}

/// Something a conversion did that the user probably did not want; printed as a
/// warning, or refused with `strict`.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ConvertWarning {
    #[error("no strands written ({})", match dropped {
        0 => "the inputs hold none".to_string(),
        n => format!("all {n} had fewer than 2 points"),
    })]
    Empty { dropped: u64 },
    #[error("{dropped} of {read} strands dropped (fewer than 2 points)")]
    Dropped { dropped: u64, read: u64 },
}

impl ConvertWarning {
    /// The warning for `kept` strands written and `dropped` dropped, if any.
    pub fn of(kept: u64, dropped: u64) -> Option<ConvertWarning> {
        match (kept, dropped) {
            (0, dropped) => Some(ConvertWarning::Empty { dropped }),
            (_, 0) => None,
            (kept, dropped) => Some(ConvertWarning::Dropped { dropped, read: kept + dropped }),
        }
    }
}

fn settings_error(what: impl Into<String>) -> ConvertError {
    ConvertError::Settings(what.into())
}

/// Parses `N` comma-separated finite numbers (spaces allowed) for option `flag`.
pub fn parse_numbers<const N: usize>(text: &str, flag: &str) -> Result<[f32; N], ConvertError> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != N {
        return Err(settings_error(format!("{flag} needs {N} comma-separated numbers, got `{text}`")));
    }
    let mut out = [0.0f32; N];
    for (o, p) in out.iter_mut().zip(parts) {
        *o = p
            .parse::<f32>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| settings_error(format!("{flag}: `{p}` is not a finite number")))?;
    }
    Ok(out)
}

/// Parses `raw`, `none`, `zstd` or `zstd:LEVEL`.
pub fn parse_codec(text: &str) -> Result<Codec, ConvertError> {
    let range = zstd::compression_level_range();
    match text.split_once(':') {
        None if text == "raw" || text == "none" => Ok(Codec::Raw),
        None if text == "zstd" => Ok(Codec::Zstd(zstd::DEFAULT_COMPRESSION_LEVEL)),
        Some(("zstd", level)) => match level.parse::<i32>() {
            Ok(l) if range.contains(&l) => Ok(Codec::Zstd(l)),
            _ => Err(settings_error(format!(
                "--compress: zstd level `{level}` is not an integer in {}..={}",
                range.start(),
                range.end()
            ))),
        },
        _ => Err(settings_error(format!("--compress: `{text}` is not raw, zstd or zstd:LEVEL"))),
    }
}

/// Parses `--rotate AXIS_X,AXIS_Y,AXIS_Z,DEGREES` into a rotation.
pub fn parse_rotation(text: &str) -> Result<Quat, ConvertError> {
    let [x, y, z, degrees] = parse_numbers::<4>(text, "--rotate")?;
    let axis = Vec3::new(x, y, z);
    let length = axis.length_squared();
    if !length.is_finite() || length <= 0.0 {
        return Err(settings_error(format!("--rotate: axis ({x}, {y}, {z}) has no direction")));
    }
    Ok(Quat::from_axis_angle(axis.normalize(), degrees.to_radians()))
}

impl ConvertSettings {
    /// Validates every option and detects each input's format.
    pub fn from_request(req: &ConvertRequest) -> Result<ConvertSettings, ConvertError> {
        if req.inputs.is_empty() {
            return Err(settings_error("no input files"));
        }
        let named = match &req.format {
            None => None,
            Some(name) => Some(HairFormat::from_name(name).ok_or_else(|| {
                let names: Vec<&str> = HairFormat::ALL.iter().map(|f| f.name()).collect();
                settings_error(format!("--format: unknown format `{name}` (one of {})", names.join(", ")))
            })?),
        };
        destination::check_name("-o", &req.output, Some(HSF_NAME))?;
        let mut inputs = Vec::with_capacity(req.inputs.len());
        for path in &req.inputs {
            if same_file(path, &req.output) {
                return Err(settings_error(format!("{}: the output would overwrite this input", path.display())));
            }
            let format = match named {
                Some(f) => f,
                None => import::detect(path)?,
            };
            inputs.push((path.clone(), format));
        }
        let user_scale = req.scale.unwrap_or(1.0);
        if !(user_scale.is_finite() && user_scale != 0.0) {
            return Err(settings_error(format!("--scale {user_scale} must be finite and non-zero")));
        }
        let units = match &req.units {
            None => None,
            Some(name) => Some(
                Unit::from_name(name)
                    .ok_or_else(|| settings_error(format!("--units {name}: not a unit (m, cm or mm)")))?,
            ),
        };
        let scale = user_scale * units.map_or(1.0, |u| u.metres() as f32);
        let output_metres = units.map(|_| 1.0);
        let length = |flag: &str, text: &Option<String>| -> Result<Option<f32>, ConvertError> {
            let Some(text) = text else { return Ok(None) };
            let r = parse_length(text, flag, output_metres)?;
            if !(r.is_finite() && r >= 0.0) {
                return Err(settings_error(format!("{flag} {text} must be finite and not negative")));
            }
            Ok(Some(r))
        };
        let translation = match &req.translate {
            Some(t) => Vec3::from_array(parse_numbers::<3>(t, "--translate")?),
            None => Vec3::ZERO,
        };
        let rotation = match &req.rotate {
            Some(r) => parse_rotation(r)?,
            None => Quat::IDENTITY,
        };
        let default_radius = length("--radius", &req.radius)?;
        let forced_radius = length("--force-radius", &req.force_radius)?;
        let mut writer = WriterOptions { cancel: req.cancel.clone(), ..WriterOptions::default() };
        if let Some(c) = &req.compress {
            writer.codec = parse_codec(c)?;
        }
        if let Some(n) = req.chunk_points {
            let max = crate::ingest::format::layout::MAX_STRAND_POINTS;
            if !(2..=max).contains(&n) {
                return Err(settings_error(format!("--chunk-points {n} must be in 2..={max}")));
            }
            writer.chunk_points = n;
        }
        Ok(ConvertSettings {
            inputs,
            output: req.output.clone(),
            transform: Transform { scale, rotation, translation },
            default_radius,
            forced_radius,
            writer,
            strict: req.strict,
        })
    }
}

/// Whether two paths name the same existing file.
fn same_file(a: &Path, b: &Path) -> bool {
    match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}

/// What a conversion did.
#[derive(Clone, Debug, PartialEq)]
pub struct ConvertReport {
    pub inputs: usize,
    /// The imports' counts, summed over the inputs.
    pub read: ImportReport,
    pub strands: u64,
    pub points: u64,
    pub segments: u64,
    pub dropped_strands: u64,
    pub chunks: u32,
    pub output_bytes: u64,
    pub bounds: Bounds,
    /// The radius chosen for strands without one when none was given (output
    /// units), with the hair's scale it was chosen from.
    pub chosen_radius: Option<(f32, HairScale)>,
    pub seconds: f64,
}

impl ConvertReport {
    /// What the user should hear about: nothing written, or strands dropped.
    pub fn warning(&self) -> Option<ConvertWarning> {
        ConvertWarning::of(self.strands, self.dropped_strands)
    }

    /// Input megabytes (10^6 bytes) per second.
    pub fn mb_per_second(&self) -> f64 {
        self.read.bytes_read as f64 / 1e6 / self.seconds.max(1e-9)
    }

    pub fn points_per_second(&self) -> f64 {
        self.points as f64 / self.seconds.max(1e-9)
    }
}

impl fmt::Display for ConvertReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "inputs           {} ({} bytes)", self.inputs, self.read.bytes_read)?;
        writeln!(f, "strands          {}", self.strands)?;
        writeln!(f, "points           {}", self.points)?;
        writeln!(f, "segments         {}", self.segments)?;
        writeln!(f, "dropped strands  {} (fewer than 2 points)", self.dropped_strands)?;
        writeln!(f, "chunks           {}", self.chunks)?;
        writeln!(f, "output bytes     {}", self.output_bytes)?;
        writeln!(f, "bounds           {} .. {}", self.bounds.min, self.bounds.max)?;
        if let Some((r, scale)) = &self.chosen_radius {
            writeln!(f, "radius chosen    {} (no --radius; {})", r, radius_reason(scale))?;
        }
        if let Some(m) = self.read.meters_per_unit {
            writeln!(f, "file units       {m} m per unit (metersPerUnit; points are not rescaled)")?;
        }
        writeln!(f, "time             {:.3} s", self.seconds)?;
        writeln!(f, "speed            {:.1} MB/s, {:.0} points/s", self.mb_per_second(), self.points_per_second())
    }
}

/// Why [`auto_radius`] chose what it did, in words, for reports and notes.
pub fn radius_reason(scale: &HairScale) -> String {
    let diagonal = scale.bounds.extent().length();
    format!(
        "{:.3e} of the hair's box diagonal {diagonal}; pass --radius to set it",
        auto_radius(scale).unwrap_or(0.0) / diagonal
    )
}

/// The first pass of a conversion that must choose a radius: the inputs' scale
/// after the transform. Run only when some input's format may lack radii, none
/// was given and none is forced; it costs a second import of those inputs.
fn measure(settings: &ConvertSettings) -> Result<HairScale, ConvertError> {
    let mut scale = HairScale::default();
    let mut points = Vec::new();
    for (path, format) in &settings.inputs {
        import::import(path, *format, &mut |s: &Strand| {
            points.clear();
            points.extend(s.points.iter().map(|&p| settings.transform.point(p)));
            scale.add(&points, s.radii.is_some());
            Ok(())
        })?;
    }
    Ok(scale)
}

/// The radius for strands without one: given, or chosen by a first pass.
fn radius_for_strands_without(settings: &ConvertSettings) -> Result<(f32, Option<(f32, HairScale)>), ConvertError> {
    let needs_choice = settings.default_radius.is_none()
        && settings.forced_radius.is_none()
        && settings.inputs.iter().any(|(_, f)| !f.always_carries_radii());
    if !needs_choice {
        // Unused unless a format said it always carries radii and did not.
        return Ok((settings.default_radius.unwrap_or(0.0), None));
    }
    let scale = measure(settings)?;
    match auto_radius(&scale) {
        Some(r) if scale.lacks_radii => Ok((r, Some((r, scale)))),
        // Every strand had its own radius: nothing was chosen.
        _ => Ok((0.0, None)),
    }
}

/// Converts every input into the settings' output file, its folder made if
/// missing (and removed again if the conversion fails).
pub fn convert(settings: &ConvertSettings) -> Result<ConvertReport, ConvertError> {
    let mut outputs = Destinations::new();
    outputs.file("-o", &settings.output)?;
    let report = convert_checked(settings)?;
    outputs.keep();
    Ok(report)
}

/// [`convert`] of an output whose folder is known to take it.
fn convert_checked(settings: &ConvertSettings) -> Result<ConvertReport, ConvertError> {
    let start = Instant::now();
    let (radius, chosen_radius) = radius_for_strands_without(settings)?;
    let settings = &ConvertSettings { default_radius: Some(radius), ..settings.clone() };
    let mut writer = SegmentFileWriter::create(&settings.output, settings.writer.clone())?;
    let mut read = ImportReport::default();
    let mut scratch = Scratch::default();
    for (path, format) in &settings.inputs {
        let report = import::import(path, *format, &mut |s: &Strand| {
            push(&mut writer, settings, &mut scratch, s).map_err(ImportError::from)
        })?;
        read.add(&report);
    }
    if settings.strict
        && let Some(warning) =
            ConvertWarning::of(writer.strands_kept(), read.dropped_strands + writer.strands_dropped())
    {
        return Err(ConvertError::Strict { path: settings.output.clone(), warning });
    }
    // Until `finish` returns, an error drops the writer, which removes its temporary file.
    let summary = writer.finish()?;
    Ok(ConvertReport {
        inputs: settings.inputs.len(),
        strands: summary.strands,
        points: summary.points,
        segments: summary.segments,
        dropped_strands: read.dropped_strands + summary.dropped_strands,
        chunks: summary.chunks,
        output_bytes: summary.bytes,
        bounds: summary.bounds,
        chosen_radius,
        seconds: start.elapsed().as_secs_f64(),
        read,
    })
}

/// Buffers for a transformed strand, reused across strands.
#[derive(Default)]
struct Scratch {
    points: Vec<Vec3>,
    radii: Vec<f32>,
}

fn push(
    writer: &mut SegmentFileWriter,
    settings: &ConvertSettings,
    scratch: &mut Scratch,
    s: &Strand,
) -> Result<(), FormatError> {
    let t = &settings.transform;
    let points: &[Vec3] = if t.is_identity() {
        &s.points
    } else {
        scratch.points.clear();
        scratch.points.extend(s.points.iter().map(|&p| t.point(p)));
        &scratch.points
    };
    let radius = match (&s.radii, settings.forced_radius) {
        (_, Some(r)) => RadiusSpec::Constant(r),
        (None, None) => RadiusSpec::Constant(settings.default_radius.unwrap_or(0.0)),
        (Some(r), None) if t.scale == 1.0 => RadiusSpec::PerPoint(r),
        (Some(r), None) => {
            scratch.radii.clear();
            scratch.radii.extend(r.iter().map(|&r| t.radius(r)));
            RadiusSpec::PerPoint(&scratch.radii)
        }
    };
    writer.push_strand(points, radius, s.colour)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options_parse_and_reject_bad_values() {
        assert_eq!(parse_numbers::<3>("1, -2,3.5", "--translate").unwrap(), [1.0, -2.0, 3.5]);
        assert!(parse_numbers::<3>("1,2", "--translate").is_err());
        assert!(parse_numbers::<3>("1,2,nan", "--translate").is_err());
        assert_eq!(parse_codec("zstd:7").unwrap(), Codec::Zstd(7));
        assert_eq!(parse_codec("raw").unwrap(), Codec::Raw);
        assert!(parse_codec("zstd:99").is_err());
        assert!(parse_codec("lz4").is_err());
        assert!(parse_rotation("0,0,0,90").is_err());
        let q = parse_rotation("0,0,1,90").unwrap();
        assert!((q * Vec3::X - Vec3::Y).length() < 1e-6);
    }

    #[test]
    fn lengths_take_units_only_when_the_output_unit_is_known() {
        assert_eq!(parse_length("0.5", "--radius", None).unwrap(), 0.5);
        assert_eq!(parse_length("2e-3", "--radius", None).unwrap(), 2e-3);
        assert!((parse_length("40um", "--radius", Some(1.0)).unwrap() - 4e-5).abs() < 1e-12);
        assert!((parse_length("0.04 mm", "--radius", Some(1.0)).unwrap() - 4e-5).abs() < 1e-12);
        assert!(parse_length("1mm", "--radius", None).is_err());
        assert!(parse_length("1ft", "--radius", Some(1.0)).is_err());
        assert!(parse_length("x", "--radius", Some(1.0)).is_err());
    }

    #[test]
    fn the_automatic_radius_is_free_of_units_and_bounded_by_the_box() {
        // 10,000 strands of 30 cm in a 30 × 30 × 20 cm box: dense, so the floor.
        let dense = |unit: f32| HairScale {
            bounds: Bounds::new(Vec3::ZERO, Vec3::new(30.0, 30.0, 20.0) * unit),
            length: 10_000.0 * 30.0 * f64::from(unit),
            lacks_radii: true,
        };
        let (cm, m) = (auto_radius(&dense(1.0)).unwrap(), auto_radius(&dense(0.01)).unwrap());
        let diagonal = dense(1.0).bounds.extent().length();
        assert!((cm - diagonal * AUTO_RADIUS_MIN as f32).abs() < 1e-6);
        assert!((m * 100.0 - cm).abs() < 1e-6 * cm.max(1.0));
        // Three curves in the same box: the ceiling.
        let sparse = HairScale { length: 90.0, ..dense(1.0) };
        assert!((auto_radius(&sparse).unwrap() - diagonal * AUTO_RADIUS_MAX as f32).abs() < 1e-5);
        // In between: one layer over the largest face.
        let mid = HairScale { length: 900.0 / (2.0 * 0.05), ..dense(1.0) };
        assert!((auto_radius(&mid).unwrap() - 0.05).abs() < 1e-5);
        assert_eq!(auto_radius(&HairScale::default()), None);
    }

    #[test]
    fn transform_scales_then_rotates_then_translates() {
        let t = Transform { scale: 2.0, rotation: parse_rotation("0,0,1,90").unwrap(), translation: Vec3::Z };
        assert!((t.point(Vec3::X) - Vec3::new(0.0, 2.0, 1.0)).length() < 1e-6);
        assert_eq!(Transform { scale: -3.0, ..Transform::IDENTITY }.radius(0.5), 1.5);
    }

    #[test]
    fn settings_are_checked_before_work() {
        let req = |f: &dyn Fn(&mut ConvertRequest)| {
            let mut r = ConvertRequest {
                inputs: vec!["in.data".into()],
                output: "out.hsf".into(),
                format: Some("usc".into()),
                ..Default::default()
            };
            f(&mut r);
            ConvertSettings::from_request(&r)
        };
        assert!(req(&|_| {}).is_ok());
        assert!(req(&|r| r.scale = Some(0.0)).is_err());
        assert!(req(&|r| r.radius = Some("-1".into())).is_err());
        assert!(req(&|r| r.force_radius = Some("nan".into())).is_err());
        assert!(req(&|r| r.radius = Some("40um".into())).unwrap_err().to_string().contains("--units"));
        assert!(req(&|r| r.units = Some("inch".into())).is_err());
        let cm = req(&|r| {
            r.units = Some("cm".into());
            r.radius = Some("40um".into());
        })
        .unwrap();
        assert!((cm.default_radius.unwrap() - 4e-5).abs() < 1e-10);
        assert_eq!(cm.transform.scale, 0.01);
        assert!(req(&|r| r.chunk_points = Some(1)).is_err());
        assert!(req(&|r| r.format = Some("fbx".into())).unwrap_err().to_string().contains("fbx"));
        assert!(req(&|r| r.inputs.clear()).is_err());
    }
}
