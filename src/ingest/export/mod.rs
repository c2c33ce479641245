//! Export of a segment file to formats other tools read.
//!
//! Input: an open [`SegmentFile`]. Output, streamed chunk by chunk (memory is one
//! decoded chunk):
//! - **Mitsuba** curve text: `x y z radius` per point, a blank line after each strand;
//! - **HAIR** (Cem Yuksel): flags segments | points | thickness (= 2 · radius), plus
//!   colours (the strand colour on each of its points) when the file has colours;
//! - **OBJ** polylines: a strand's `v` lines followed by one `l` over them;
//! - **USD** text (`.usda`): one linear `BasisCurves` prim with vertex widths
//!   (diameters), Y up ([`usda`]).
//!
//! Points are the dequantized values; text is written with Rust's shortest
//! round-trip float formatting, so re-importing gives back exactly those values.
//! The HAIR arrays are each contiguous, so each chunk's part of each array is
//! written at its computed offset (the counts are known from the header).
//!
//! Invariant: the output is checked first ([`Destinations`]: not a folder, its folder
//! made when missing), written to `<out>.tmp-<pid>`, synced and renamed when
//! complete ([`crate::files::atomic`]); any error (the rename included) removes the
//! temporary file and a folder the export made, so no partial output appears and errors name `out`, never the temporary. That
//! includes a stop requested by Ctrl-C or SIGTERM ([`crate::cancel`], checked before
//! each chunk) and a chunk whose checksum does not match (checked on its read).

use crate::cancel::CancelToken;
use crate::error::Place;
use crate::files::atomic::AtomicFile;
use crate::files::destination::Destinations;
use crate::ingest::format::{ChunkData, FormatError, SegmentFile};
use glam::Vec3;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::Path;

mod usda;

/// The export formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExportFormat {
    Mitsuba,
    Hair,
    Obj,
    Usda,
}

impl ExportFormat {
    pub fn from_name(name: &str) -> Option<ExportFormat> {
        match name.to_ascii_lowercase().as_str() {
            "mitsuba" | "txt" => Some(ExportFormat::Mitsuba),
            "hair" | "cyhair" => Some(ExportFormat::Hair),
            "obj" => Some(ExportFormat::Obj),
            "usda" | "usd" => Some(ExportFormat::Usda),
            _ => None,
        }
    }

    /// The format an output path's extension implies (`.txt`, `.hair`, `.obj`,
    /// `.usda` or `.usd`).
    pub fn from_path(path: &Path) -> Option<ExportFormat> {
        path.extension().and_then(|e| e.to_str()).and_then(ExportFormat::from_name)
    }
}

/// What an export wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct ExportReport {
    pub strands: u64,
    pub points: u64,
    pub bytes: u64,
}

/// The output, buffered, written under a temporary name until
/// [`commit`](Self::commit); dropped before, it removes the temporary.
struct TempFile(BufWriter<AtomicFile>);

impl TempFile {
    fn create(dest: &Path) -> Result<TempFile, FormatError> {
        Ok(TempFile(BufWriter::with_capacity(1 << 20, AtomicFile::create(dest)?)))
    }

    fn writer(&mut self) -> &mut BufWriter<AtomicFile> {
        &mut self.0
    }

    /// An error naming the output, never the temporary the user did not type.
    fn io(&self, e: std::io::Error) -> FormatError {
        FormatError::io(self.0.get_ref().dest(), e)
    }

    /// The bytes written.
    fn commit(self) -> Result<u64, FormatError> {
        let dest = self.0.get_ref().dest().to_path_buf();
        let file = self.0.into_inner().map_err(|e| FormatError::io(&dest, e.into_error()))?;
        Ok(file.commit()?)
    }
}

/// Writes `file` to `out` in `format`. `out` is checked first ([`Destinations`]: not
/// a folder, its folder made if missing and writable); a failed export leaves
/// neither the file nor a folder it made. Once `cancel` is cancelled the export
/// stops before its next chunk with [`FormatError::Interrupted`].
pub fn export(
    file: &SegmentFile,
    out: &Path,
    format: ExportFormat,
    cancel: &CancelToken,
) -> Result<ExportReport, FormatError> {
    let mut outputs = Destinations::new();
    outputs.file("-o", out)?;
    let mut tmp = TempFile::create(out)?;
    match format {
        ExportFormat::Mitsuba => for_each_chunk(file, cancel, |_, c| write_mitsuba(&mut tmp, c))?,
        ExportFormat::Obj => {
            let mut next_vertex = 1u64;
            writeln!(tmp.writer(), "# hairblend export: {} strands", file.header().strand_count)
                .map_err(|e| tmp.io(e))?;
            for_each_chunk(file, cancel, |_, c| write_obj(&mut tmp, c, &mut next_vertex))?;
        }
        ExportFormat::Hair => write_hair(file, &mut tmp, cancel)?,
        ExportFormat::Usda => usda::write(file, &mut tmp, cancel)?,
    }
    let bytes = tmp.commit()?;
    outputs.keep();
    Ok(ExportReport { strands: file.header().strand_count, points: file.header().point_count, bytes })
}

/// Decodes each chunk in turn and hands it to `f`.
fn for_each_chunk(
    file: &SegmentFile,
    cancel: &CancelToken,
    mut f: impl FnMut(u32, &ChunkData<'_>) -> Result<(), FormatError>,
) -> Result<(), FormatError> {
    let mut scratch = Vec::new();
    for index in 0..file.chunks().len() {
        if cancel.is_cancelled() {
            return Err(FormatError::Interrupted { path: file.path().to_path_buf() });
        }
        let chunk = file.chunk_checked(index, &mut scratch)?;
        f(index as u32, &chunk)?;
    }
    Ok(())
}

fn write_mitsuba(tmp: &mut TempFile, chunk: &ChunkData<'_>) -> Result<(), FormatError> {
    let w = tmp.writer();
    let result = (|| -> std::io::Result<()> {
        for s in chunk.strands() {
            for i in s.first..s.first + s.count {
                let p = chunk.point(i);
                writeln!(w, "{} {} {} {}", p.x, p.y, p.z, chunk.radius(i))?;
            }
            writeln!(w)?;
        }
        Ok(())
    })();
    result.map_err(|e| tmp.io(e))
}

fn write_obj(tmp: &mut TempFile, chunk: &ChunkData<'_>, next_vertex: &mut u64) -> Result<(), FormatError> {
    let w = tmp.writer();
    let result = (|| -> std::io::Result<()> {
        for s in chunk.strands() {
            for i in s.first..s.first + s.count {
                let p = chunk.point(i);
                writeln!(w, "v {} {} {}", p.x, p.y, p.z)?;
            }
            write!(w, "l")?;
            for k in 0..u64::from(s.count) {
                write!(w, " {}", *next_vertex + k)?;
            }
            writeln!(w)?;
            *next_vertex += u64::from(s.count);
        }
        Ok(())
    })();
    result.map_err(|e| tmp.io(e))
}

/// Byte offsets of the HAIR arrays for a file's counts.
struct HairLayout {
    segments: u64,
    points: u64,
    thickness: u64,
    colours: Option<u64>,
}

fn write_hair(file: &SegmentFile, tmp: &mut TempFile, cancel: &CancelToken) -> Result<(), FormatError> {
    let h = file.header();
    let too_big = |what: &str| FormatError::Unsupported {
        path: file.path().to_path_buf(),
        place: Place::Whole,
        what: format!("{what} do not fit in a HAIR file's 32-bit counts"),
    };
    let strands = u32::try_from(h.strand_count).map_err(|_| too_big("the strands"))?;
    let points = u32::try_from(h.point_count).map_err(|_| too_big("the points"))?;
    let colours = h.flags & crate::ingest::format::layout::FLAG_COLOUR_PER_STRAND != 0;
    let (s, p) = (u64::from(strands), u64::from(points));
    let layout = HairLayout {
        segments: 128,
        points: 128 + 2 * s,
        thickness: 128 + 2 * s + 12 * p,
        colours: colours.then_some(128 + 2 * s + 16 * p),
    };
    let header = hair_header(file, strands, points, colours);
    tmp.writer().write_all(&header).map_err(|e| tmp.io(e))?;
    let default_colour = h.default_colour;
    let mut bufs = HairChunk::default();
    for_each_chunk(file, cancel, |index, chunk| {
        bufs.fill(file, index, chunk, default_colour)?;
        let (fs, fp) = (chunk.entry.first_strand, chunk.entry.first_point);
        let w = tmp.writer();
        let mut put = |at: u64, bytes: &[u8]| w.seek(SeekFrom::Start(at)).and_then(|_| w.write_all(bytes));
        let result = put(layout.segments + 2 * fs, &bufs.segments)
            .and_then(|()| put(layout.points + 12 * fp, &bufs.points))
            .and_then(|()| put(layout.thickness + 4 * fp, &bufs.thickness))
            .and_then(|()| match layout.colours {
                Some(at) => put(at + 12 * fp, &bufs.colours),
                None => Ok(()),
            });
        result.map_err(|e| tmp.io(e))
    })
}

fn hair_header(file: &SegmentFile, strands: u32, points: u32, colours: bool) -> [u8; 128] {
    let h = file.header();
    let mut b = [0u8; 128];
    let flags: u32 = 1 | 2 | 4 | if colours { 16 } else { 0 };
    let mut fields = Vec::with_capacity(40);
    fields.extend_from_slice(b"HAIR");
    for v in [strands, points, flags, 0] {
        fields.extend_from_slice(&v.to_le_bytes());
    }
    let c = h.default_colour;
    for v in [2.0 * h.max_radius, 1.0, c[0], c[1], c[2]] {
        fields.extend_from_slice(&v.to_le_bytes());
    }
    b[..40].copy_from_slice(&fields);
    let name = file.path().file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let info = format!("hairblend export of {name}");
    let info = info.as_bytes();
    let n = info.len().min(87);
    b[40..40 + n].copy_from_slice(&info[..n]);
    b
}

/// One chunk's parts of the HAIR arrays, as bytes.
#[derive(Default)]
struct HairChunk {
    segments: Vec<u8>,
    points: Vec<u8>,
    thickness: Vec<u8>,
    colours: Vec<u8>,
}

impl HairChunk {
    fn fill(
        &mut self,
        file: &SegmentFile,
        index: u32,
        chunk: &ChunkData<'_>,
        default: [f32; 3],
    ) -> Result<(), FormatError> {
        self.segments.clear();
        self.points.clear();
        self.thickness.clear();
        self.colours.clear();
        for s in chunk.strands() {
            let segments = u16::try_from(s.count - 1).map_err(|_| FormatError::Unsupported {
                path: file.path().to_path_buf(),
                place: Place::Chunk(index),
                what: format!("strand {} has {} points; HAIR holds at most 65536", s.index, s.count),
            })?;
            self.segments.extend_from_slice(&segments.to_le_bytes());
            let colour = Vec3::from_array(chunk.colour(s.index).unwrap_or(default));
            for i in s.first..s.first + s.count {
                for v in chunk.point(i).to_array() {
                    self.points.extend_from_slice(&v.to_le_bytes());
                }
                self.thickness.extend_from_slice(&(2.0 * chunk.radius(i)).to_le_bytes());
                for v in colour.to_array() {
                    self.colours.extend_from_slice(&v.to_le_bytes());
                }
            }
        }
        Ok(())
    }
}
