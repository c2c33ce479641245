//! Importers: hair formats people have, read strand by strand.
//!
//! Input: a file in one of the supported formats. Output: a stream of [`Strand`]s
//! handed to a sink (usually a [`crate::ingest::format::SegmentFileWriter`]). Text formats
//! are parsed as a stream, line by line, never loaded whole; binary formats are read
//! through a memory map. Every count read from a file is checked against the file's
//! length before anything is allocated from it.
//!
//! Errors name the file and the place (line or byte offset). Strands with fewer
//! than two points are dropped and counted, not fatal; the sink never sees them.
//! A strand longer than [`MAX_STRAND_POINTS`] (the segment file's limit) is an
//! error as soon as it is seen, so one runaway strand cannot grow without bound.
//!
//! Cost: one pass over the input; memory is one strand (plus, for OBJ, the vertex
//! list, which the format's indexing requires). `docs/formats.md` describes what
//! each importer reads and ignores.

pub mod alembic;
mod binary;
mod cubic;
mod curves;
pub mod cyhair;
pub mod mitsuba;
pub mod obj;
pub mod pbrt;
mod pbrt_tokens;
mod text;
pub mod tressfx_ascii;
pub mod tressfx_binary;
pub mod usc;
pub mod usd;
mod usdc_check;

pub use crate::ingest::format::layout::MAX_STRAND_POINTS;
pub use text::MAX_LINE;

use crate::error::Place;
use crate::files::mmap::MappedFile;
use crate::ingest::format::FormatError;
use glam::Vec3;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};

/// One strand as an importer produces it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Strand {
    pub points: Vec<Vec3>,
    /// A radius per point, when the format has one (HAIR thickness is halved).
    pub radii: Option<Vec<f32>>,
    /// A linear RGB colour, when the format has one.
    pub colour: Option<[f32; 3]>,
}

impl Strand {
    /// Empties the strand for reuse, keeping its allocations.
    pub fn clear(&mut self) {
        self.points.clear();
        if let Some(r) = &mut self.radii {
            r.clear();
        }
        self.colour = None;
    }
}

/// The supported input formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HairFormat {
    TressFxAscii,
    TressFx3,
    TressFx4,
    CyHair,
    Usc,
    Obj,
    Pbrt,
    Mitsuba,
    Usd,
    Alembic,
}

impl HairFormat {
    pub const ALL: [HairFormat; 10] = [
        HairFormat::TressFxAscii,
        HairFormat::TressFx3,
        HairFormat::TressFx4,
        HairFormat::CyHair,
        HairFormat::Usc,
        HairFormat::Obj,
        HairFormat::Pbrt,
        HairFormat::Mitsuba,
        HairFormat::Usd,
        HairFormat::Alembic,
    ];

    /// Whether every strand of this format has a radius of its own (HAIR has a
    /// default thickness, Mitsuba a radius per point); the others may have none.
    pub fn always_carries_radii(self) -> bool {
        matches!(self, HairFormat::CyHair | HairFormat::Mitsuba)
    }

    /// The name used on the command line (`--format`).
    pub fn name(self) -> &'static str {
        match self {
            HairFormat::TressFxAscii => "tressfx-ascii",
            HairFormat::TressFx3 => "tressfx3",
            HairFormat::TressFx4 => "tressfx4",
            HairFormat::CyHair => "hair",
            HairFormat::Usc => "usc",
            HairFormat::Obj => "obj",
            HairFormat::Pbrt => "pbrt",
            HairFormat::Mitsuba => "mitsuba",
            HairFormat::Usd => "usd",
            HairFormat::Alembic => "alembic",
        }
    }

    /// The format with this command-line name (also `cyhair` for `hair`, `usda`,
    /// `usdc`, `usdz` for `usd` and `abc` for `alembic`).
    pub fn from_name(name: &str) -> Option<HairFormat> {
        let name = name.to_ascii_lowercase();
        match name.as_str() {
            "cyhair" => return Some(HairFormat::CyHair),
            "usda" | "usdc" | "usdz" => return Some(HairFormat::Usd),
            "abc" => return Some(HairFormat::Alembic),
            _ => {}
        }
        HairFormat::ALL.into_iter().find(|f| f.name() == name)
    }

    fn is_binary(self) -> bool {
        matches!(
            self,
            HairFormat::TressFx3
                | HairFormat::TressFx4
                | HairFormat::CyHair
                | HairFormat::Usc
                | HairFormat::Usd
                | HairFormat::Alembic
        )
    }
}

/// What an import read.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ImportReport {
    /// Strands handed to the sink (each with at least two points).
    pub strands: u64,
    /// Points of those strands.
    pub points: u64,
    /// Strands with fewer than two points, skipped.
    pub dropped_strands: u64,
    pub bytes_read: u64,
    /// The file's stated unit in metres (USD `metersPerUnit`), when it states one;
    /// reported, not applied.
    pub meters_per_unit: Option<f64>,
}

impl ImportReport {
    /// Segments of the strands handed to the sink.
    pub fn segments(&self) -> u64 {
        self.points - self.strands
    }

    /// Adds another import's counts (for several inputs merged into one file).
    pub fn add(&mut self, other: &ImportReport) {
        self.strands += other.strands;
        self.points += other.points;
        self.dropped_strands += other.dropped_strands;
        self.bytes_read += other.bytes_read;
        self.meters_per_unit = self.meters_per_unit.or(other.meters_per_unit);
    }
}

/// An error reading a hair file.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    #[error(transparent)]
    Io(#[from] crate::error::IoError),
    #[error("{}: {place}: {what}", path.display())]
    Invalid { path: PathBuf, place: Place, what: String },
    #[error("{}: {place}: unsupported: {what}", path.display())]
    Unsupported { path: PathBuf, place: Place, what: String },
    /// The input changed (rewritten, truncated or replaced) while it was read.
    #[error("{}: the file changed while it was being read (rewritten or replaced by another program); stopped", path.display())]
    Changed { path: PathBuf },
    #[error(transparent)]
    Output(#[from] FormatError),
}

impl ImportError {
    pub fn invalid(path: &Path, place: Place, what: impl Into<String>) -> ImportError {
        ImportError::Invalid { path: path.to_path_buf(), place, what: what.into() }
    }
    pub fn io(path: &Path, source: std::io::Error) -> ImportError {
        ImportError::Io(crate::error::IoError::new(path, source))
    }
    pub fn unsupported(path: &Path, place: Place, what: impl Into<String>) -> ImportError {
        ImportError::Unsupported { path: path.to_path_buf(), place, what: what.into() }
    }
}

/// The sink strands are handed to.
pub type Sink<'a> = dyn FnMut(&Strand) -> Result<(), ImportError> + 'a;

/// Hands strands to the sink, dropping and counting those with fewer than two points.
pub(crate) struct Emitter<'s, 'a> {
    sink: &'s mut Sink<'a>,
    report: ImportReport,
}

impl<'s, 'a> Emitter<'s, 'a> {
    fn new(sink: &'s mut Sink<'a>) -> Self {
        Emitter { sink, report: ImportReport::default() }
    }

    pub fn emit(&mut self, strand: &Strand) -> Result<(), ImportError> {
        if strand.points.len() < 2 {
            self.report.dropped_strands += 1;
            return Ok(());
        }
        debug_assert!(strand.radii.as_ref().is_none_or(|r| r.len() == strand.points.len()));
        self.report.strands += 1;
        self.report.points += strand.points.len() as u64;
        (self.sink)(strand)
    }
}

/// Guesses the format of `path`: by magic bytes first, then by extension.
///
/// `HAIR` → Cem Yuksel HAIR; `#usda`, `PXR-USDC` or a zip whose first entry is a
/// `.usd*` layer → USD; `Ogawa` → Alembic; a `.tfx` whose first f32 is 3.0 or 4.0
/// → TressFX binary; a first line starting with `version` → TressFX ASCII; then
/// `.data` → USC, `.obj`, `.pbrt`, `.txt` → Mitsuba, `.usd`, `.usda`, `.usdc`,
/// `.usdz` → USD, `.abc` → Alembic.
pub fn detect(path: &Path) -> Result<HairFormat, ImportError> {
    let mut head = [0u8; 128];
    let n = crate::files::mmap::read_head(path, &mut head).map_err(|e| ImportError::io(path, e))?;
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).unwrap_or_default();
    detect_from(&head[..n], &ext).ok_or_else(|| {
        ImportError::unsupported(
            path,
            Place::Whole,
            "cannot tell the hair format from the contents or extension; name it with --format",
        )
    })
}

fn detect_from(head: &[u8], ext: &str) -> Option<HairFormat> {
    if head.starts_with(b"HAIR") {
        return Some(HairFormat::CyHair);
    }
    if usd::layer_kind(head).is_some() {
        return Some(HairFormat::Usd);
    }
    if head.starts_with(alembic::MAGIC) {
        return Some(HairFormat::Alembic);
    }
    if ext == "tfx" && head.len() >= 4 {
        let version = f32::from_le_bytes([head[0], head[1], head[2], head[3]]);
        if version == 3.0 {
            return Some(HairFormat::TressFx3);
        }
        if version == 4.0 {
            return Some(HairFormat::TressFx4);
        }
    }
    let first_word = head.split(u8::is_ascii_whitespace).find(|w| !w.is_empty());
    if first_word == Some(b"version".as_slice()) {
        return Some(HairFormat::TressFxAscii);
    }
    match ext {
        "data" => Some(HairFormat::Usc),
        "obj" => Some(HairFormat::Obj),
        "pbrt" => Some(HairFormat::Pbrt),
        "txt" => Some(HairFormat::Mitsuba),
        "usd" | "usda" | "usdc" | "usdz" => Some(HairFormat::Usd),
        "abc" => Some(HairFormat::Alembic),
        _ => None,
    }
}

/// Reads the file at `path` in `format`, handing each strand of two or more points
/// to `sink`. A sink error stops the import and is returned.
pub fn import(path: &Path, format: HairFormat, sink: &mut Sink<'_>) -> Result<ImportReport, ImportError> {
    let stamp = crate::files::mmap::FileStamp::of(path).map_err(|e| ImportError::io(path, e))?;
    let mut report = if format.is_binary() {
        let map = MappedFile::open(path).map_err(|e| ImportError::io(path, e))?;
        read_binary(path, map.bytes(), format, sink)?
    } else {
        let file = crate::files::mmap::open_regular(path).map_err(|e| ImportError::io(path, e))?;
        let mut input = BufReader::with_capacity(1 << 16, file);
        read_text(path, &mut input, format, sink)?
    };
    // Strands already handed on were read from one version of the file only if it
    // is still that version now.
    if !stamp.still(path) {
        return Err(ImportError::Changed { path: path.into() });
    }
    report.bytes_read = std::fs::metadata(path).map_or(0, |m| m.len());
    Ok(report)
}

/// Like [`import`], for a file already in memory; `name` is used in errors.
pub fn import_bytes(
    name: &Path,
    bytes: &[u8],
    format: HairFormat,
    sink: &mut Sink<'_>,
) -> Result<ImportReport, ImportError> {
    let mut report = if format.is_binary() {
        read_binary(name, bytes, format, sink)?
    } else {
        let mut input: &[u8] = bytes;
        read_text(name, &mut input, format, sink)?
    };
    report.bytes_read = bytes.len() as u64;
    Ok(report)
}

fn read_binary(
    path: &Path,
    bytes: &[u8],
    format: HairFormat,
    sink: &mut Sink<'_>,
) -> Result<ImportReport, ImportError> {
    let mut out = Emitter::new(sink);
    let file = binary::Bytes::new(path, bytes);
    match format {
        HairFormat::TressFx3 => tressfx_binary::read(&file, 3, &mut out)?,
        HairFormat::TressFx4 => tressfx_binary::read(&file, 4, &mut out)?,
        HairFormat::CyHair => cyhair::read(&file, &mut out)?,
        HairFormat::Usc => usc::read(&file, &mut out)?,
        HairFormat::Usd => usd::read(path, bytes, &mut out)?,
        HairFormat::Alembic => alembic::read(&file, &mut out)?,
        _ => unreachable!("text formats are read by read_text"),
    }
    Ok(out.report)
}

fn read_text(
    path: &Path,
    input: &mut dyn BufRead,
    format: HairFormat,
    sink: &mut Sink<'_>,
) -> Result<ImportReport, ImportError> {
    let mut out = Emitter::new(sink);
    match format {
        HairFormat::TressFxAscii => tressfx_ascii::read(&mut text::Lines::new(path, input), &mut out)?,
        HairFormat::Obj => obj::read(&mut text::Lines::new(path, input), &mut out)?,
        HairFormat::Mitsuba => mitsuba::read(&mut text::Lines::new(path, input), &mut out)?,
        HairFormat::Pbrt => pbrt::read(path, input, &mut out)?,
        _ => unreachable!("binary formats are read by read_binary"),
    }
    Ok(out.report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn detects_by_magic_then_extension() {
        assert_eq!(detect_from(b"HAIR\0\0\0\0", "bin"), Some(HairFormat::CyHair));
        assert_eq!(detect_from(&3.0f32.to_le_bytes(), "tfx"), Some(HairFormat::TressFx3));
        assert_eq!(detect_from(&4.0f32.to_le_bytes(), "tfx"), Some(HairFormat::TressFx4));
        assert_eq!(detect_from(&4.0f32.to_le_bytes(), "bin"), None);
        assert_eq!(detect_from(b"version 2.0\nscale 1\n", "tfx"), Some(HairFormat::TressFxAscii));
        assert_eq!(detect_from(b"\x10\0\0\0", "data"), Some(HairFormat::Usc));
        assert_eq!(detect_from(b"v 1 2 3", "obj"), Some(HairFormat::Obj));
        assert_eq!(detect_from(b"Shape", "pbrt"), Some(HairFormat::Pbrt));
        assert_eq!(detect_from(b"1 2 3", "txt"), Some(HairFormat::Mitsuba));
        assert_eq!(detect_from(b"#usda 1.0\n", "txt"), Some(HairFormat::Usd));
        assert_eq!(detect_from(b"PXR-USDC\0\x08", "bin"), Some(HairFormat::Usd));
        let mut zip = b"PK\x03\x04".to_vec();
        zip.resize(26, 0);
        zip.extend_from_slice(&[9, 0, 0, 0]);
        zip.extend_from_slice(b"hair.usdc");
        assert_eq!(detect_from(&zip, "zip"), Some(HairFormat::Usd), "a usdz package");
        zip[30..39].copy_from_slice(b"hair.txt\0");
        assert_eq!(detect_from(&zip, "zip"), None, "a zip without a usd layer first");
        assert_eq!(detect_from(b"Ogawa\xff\0\x01", "bin"), Some(HairFormat::Alembic));
        assert_eq!(detect_from(b"", "usd"), Some(HairFormat::Usd));
        assert_eq!(detect_from(b"", "abc"), Some(HairFormat::Alembic));
        assert_eq!(detect_from(b"", "xyz"), None);
    }

    #[test]
    fn format_names_round_trip() {
        for f in HairFormat::ALL {
            assert_eq!(HairFormat::from_name(f.name()), Some(f));
        }
        assert_eq!(HairFormat::from_name("CyHair"), Some(HairFormat::CyHair));
        assert_eq!(HairFormat::from_name("usdz"), Some(HairFormat::Usd));
        assert_eq!(HairFormat::from_name("abc"), Some(HairFormat::Alembic));
        assert_eq!(HairFormat::from_name("nope"), None);
    }

    #[test]
    fn short_strands_are_dropped_before_the_sink() {
        let mut seen = 0;
        let mut sink = |_: &Strand| -> Result<(), ImportError> {
            seen += 1;
            Ok(())
        };
        let mut out = Emitter::new(&mut sink);
        out.emit(&Strand { points: vec![Vec3::ZERO], ..Default::default() }).unwrap();
        out.emit(&Strand { points: vec![Vec3::ZERO, Vec3::X], ..Default::default() }).unwrap();
        let r = out.report;
        assert_eq!((r.strands, r.points, r.dropped_strands, r.segments()), (1, 2, 1, 1));
        assert_eq!(seen, 1);
    }
}
