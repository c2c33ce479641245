//! Merging parts of a frame, rendered on many machines, into the frame.
//!
//! Input: OpenEXR parts written by a cropped render (`hairblend render --region` or
//! `--part`, [`crate::image::region`]): each a data window (its region) inside the
//! whole frame's display window, with the frame's fingerprint, size and the region
//! in its header. Output: the whole frame's OpenEXR, through a temporary name
//! ([`crate::image::sink::ExrStream`], so a failed merge leaves nothing): the same
//! channels, sample types, compression and camera matrices as the parts, and the
//! pixels copied bit for bit, so the file holds exactly the pixels the whole render
//! writes.
//!
//! Checked before a pixel is read, each failure naming its file ([`MergeError`]):
//! every file is an OpenEXR part (its three attributes, consistent with its windows,
//! the channels of a frame, one layer of scan lines); all parts have the first
//! one's frame size, fingerprint (same scene and settings) and sample types; no two
//! overlap; together they cover every pixel; and the frame fits `max_frame_bytes`
//! before it is allocated. A part's pixels that do not decode fail the merge too.
//!
//! Cost: the frame in memory once (28 bytes a pixel) plus one part while it is
//! read; every part header is read twice (checked, then with its pixels). Parts
//! are checked pairwise for overlaps (O(parts²) rectangle tests).

use crate::image::region::{FINGERPRINT_ATTRIBUTE, FRAME_ATTRIBUTE, REGION_ATTRIBUTE, Region};
use crate::image::sink::{ExrCompression, ExrEncoding, ExrFrame, ExrStream, FrameSink, TileRow};
use crate::image::{ImageError, Planes};
use exr::meta::BlockDescription;
use exr::meta::attribute::{AttributeValue, SampleType, Text};
use exr::meta::header::Header;
use exr::prelude::Compression;
use std::path::{Path, PathBuf};

/// The channels of a frame, as OpenEXR sorts them, and whether each is colour
/// (half or float as the frame was written) rather than depth (always float).
const CHANNELS: [(&str, bool); 7] =
    [("A", true), ("B", true), ("G", true), ("R", true), ("Z", false), ("hair.A", true), ("hair.Z", false)];

/// The largest side of a frame (as [`crate::camera::Camera::validate`] allows).
const MAX_SIDE: u32 = 1 << 16;

/// Lines handed to the writer at a time: the frame is not copied whole again.
const BAND_LINES: u32 = 64;

/// How to merge.
#[derive(Clone, Copy, Debug)]
pub struct MergeOptions {
    /// The most bytes the assembled frame may take in memory (28 a pixel).
    pub max_frame_bytes: u64,
}

impl Default for MergeOptions {
    fn default() -> Self {
        MergeOptions { max_frame_bytes: crate::memory::default_budget() + crate::memory::plan::FIXED_ALLOWANCE }
    }
}

/// What a part's header says.
#[derive(Clone, Debug)]
pub struct PartHeader {
    pub path: PathBuf,
    pub width: u32,
    pub height: u32,
    pub region: Region,
    pub fingerprint: String,
    pub encoding: ExrEncoding,
    world_to_camera: Option<[f32; 16]>,
    world_to_ndc: Option<[f32; 16]>,
}

/// What is wrong inside a file that claims to be a part.
#[derive(Debug, PartialEq, Eq, thiserror::Error)]
pub enum PartFlaw {
    #[error("it holds {0} layers, not one")]
    Layers(usize),
    #[error("it is tiled or deep, not scan lines")]
    NotScanLines,
    #[error("{FRAME_ATTRIBUTE} is {0:?}, not WxH with sides from 1 to 65536")]
    Frame(String),
    #[error("{REGION_ATTRIBUTE} is {0:?}, not a non-empty X0,Y0,X1,Y1 inside the frame")]
    Region(String),
    #[error("its display window or data window is not the frame and region its attributes name")]
    Windows,
    #[error("its channels are not those of a frame (A B G R Z hair.A hair.Z; colour half or float, depth float)")]
    Channels,
    #[error("its compression is not one hairblend writes")]
    Compression,
    #[error("its pixels are not the size of its region")]
    PixelSize,
}

/// A merge that cannot be done, by cause; each names the file at fault.
#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    #[error("no parts to merge")]
    NoParts,
    #[error("{}: not a readable OpenEXR (missing, not an EXR, or corrupt): {source}", path.display())]
    Unreadable { path: PathBuf, source: exr::error::Error },
    #[error(
        "{}: not a part of a frame (its header has no {missing}); parts are made by `hairblend render --region` or `--part`",
        path.display()
    )]
    NotAPart { path: PathBuf, missing: &'static str },
    #[error("{}: a damaged part: {flaw}", path.display())]
    Damaged { path: PathBuf, flaw: PartFlaw },
    #[error(
        "{}: a part of a {}x{} frame, but {} is a part of a {}x{} frame",
        path.display(), size.0, size.1, first.display(), first_size.0, first_size.1
    )]
    FrameSize { path: PathBuf, size: (u32, u32), first: PathBuf, first_size: (u32, u32) },
    #[error(
        "{}: a part of another scene or other settings (fingerprint {found}, but {} has {wanted})",
        path.display(), first.display()
    )]
    Fingerprint { path: PathBuf, found: String, first: PathBuf, wanted: String },
    #[error("{}: stores colour as {}, but {} as {}", path.display(), kind(*half), first.display(), kind(!*half))]
    SampleType { path: PathBuf, half: bool, first: PathBuf },
    #[error("{} and {} overlap in the pixels {overlap} (X0,Y0,X1,Y1)", a.display(), b.display())]
    Overlap { a: PathBuf, b: PathBuf, overlap: Region },
    #[error(
        "the {parts} parts leave {missing} pixels of the {width}x{height} frame uncovered{}",
        at.map(|(x, y)| format!(", the first at x {x}, y {y}")).unwrap_or_default()
    )]
    Gaps { parts: usize, missing: u64, width: u32, height: u32, at: Option<(u32, u32)> },
    #[error(
        "{}: a {width}x{height} frame takes {bytes} bytes to merge in memory, more than the {limit} allowed",
        path.display()
    )]
    TooLarge { path: PathBuf, width: u32, height: u32, bytes: u64, limit: u64 },
    #[error(transparent)]
    Image(#[from] ImageError),
}

fn kind(half: bool) -> &'static str {
    if half { "half floats" } else { "floats" }
}

/// What a merge did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MergeReport {
    pub width: u32,
    pub height: u32,
    pub parts: usize,
}

/// Merges `parts` into the whole frame at `output` (see the module doc).
pub fn merge(parts: &[PathBuf], output: &Path, options: MergeOptions) -> Result<MergeReport, MergeError> {
    let headers = parts.iter().map(|p| read_part_header(p)).collect::<Result<Vec<_>, _>>()?;
    let first = headers.first().ok_or(MergeError::NoParts)?;
    let (width, height) = (first.width, first.height);
    check_agreement(&headers)?;
    check_coverage(&headers)?;
    let bytes = u64::from(width) * u64::from(height) * 28;
    if bytes > options.max_frame_bytes {
        let (path, limit) = (first.path.clone(), options.max_frame_bytes);
        return Err(MergeError::TooLarge { path, width, height, bytes, limit });
    }
    let n = width as usize * height as usize;
    let mut frame = Planes {
        rgba: vec![[0.0; 4]; n],
        hair_alpha: vec![0.0; n],
        hair_depth: vec![0.0; n],
        scene_depth: vec![0.0; n],
    };
    for part in &headers {
        read_pixels(part, width, &mut frame)?;
    }
    let view = ExrFrame {
        width,
        height,
        region: Region::whole(width, height),
        world_to_camera: first.world_to_camera,
        world_to_ndc: first.world_to_ndc,
    };
    write(&frame, &view, first.encoding, output)?;
    Ok(MergeReport { width, height, parts: headers.len() })
}

/// Reads and checks a part's header, before any of its pixels.
pub fn read_part_header(path: &Path) -> Result<PartHeader, MergeError> {
    let meta = exr::meta::MetaData::read_from_file(path, false)
        .map_err(|source| MergeError::Unreadable { path: path.into(), source })?;
    let damaged = |flaw| MergeError::Damaged { path: path.into(), flaw };
    let text = |name: &'static str, h: &Header| match h.own_attributes.other.get(&Text::from(name)) {
        Some(AttributeValue::Text(t)) => Ok(t.to_string()),
        _ => Err(MergeError::NotAPart { path: path.into(), missing: name }),
    };
    let Some(h) = meta.headers.first() else { return Err(damaged(PartFlaw::Layers(0))) };
    let (fingerprint, frame, region) =
        (text(FINGERPRINT_ATTRIBUTE, h)?, text(FRAME_ATTRIBUTE, h)?, text(REGION_ATTRIBUTE, h)?);
    if meta.headers.len() != 1 {
        return Err(damaged(PartFlaw::Layers(meta.headers.len())));
    }
    let (width, height) = parse_frame(&frame).ok_or_else(|| damaged(PartFlaw::Frame(frame.clone())))?;
    let r = region
        .parse::<Region>()
        .ok()
        .filter(|r| !r.is_empty() && r.x1 <= width && r.y1 <= height)
        .ok_or_else(|| damaged(PartFlaw::Region(region.clone())))?;
    let display = &h.shared_attributes.display_window;
    let windows_agree = display.position == exr::math::Vec2(0, 0)
        && display.size == exr::math::Vec2(width as usize, height as usize)
        && h.own_attributes.layer_position == exr::math::Vec2(r.x0 as i32, r.y0 as i32)
        && h.layer_size == exr::math::Vec2(r.width() as usize, r.height() as usize);
    if !windows_agree {
        return Err(damaged(PartFlaw::Windows));
    }
    if h.deep || h.blocks != BlockDescription::ScanLines {
        return Err(damaged(PartFlaw::NotScanLines));
    }
    let half = channels_half(h).ok_or_else(|| damaged(PartFlaw::Channels))?;
    let compression = compression(h.compression).ok_or_else(|| damaged(PartFlaw::Compression))?;
    let a = &h.own_attributes;
    Ok(PartHeader {
        path: path.into(),
        width,
        height,
        region: r,
        fingerprint,
        encoding: ExrEncoding { half, compression },
        world_to_camera: a.world_to_camera,
        world_to_ndc: a.world_to_normalized_device,
    })
}

/// `WxH` with sides from 1 to [`MAX_SIDE`].
fn parse_frame(text: &str) -> Option<(u32, u32)> {
    let (w, h) = text.split_once('x')?;
    let (w, h) = (w.parse::<u32>().ok()?, h.parse::<u32>().ok()?);
    ((1..=MAX_SIDE).contains(&w) && (1..=MAX_SIDE).contains(&h)).then_some((w, h))
}

/// Whether colour is half (`Some(true)`) or float, if the channels are a frame's.
fn channels_half(h: &Header) -> Option<bool> {
    let list = &h.channels.list;
    if list.len() != CHANNELS.len() {
        return None;
    }
    let half = list.first()?.sample_type == SampleType::F16;
    let colour = if half { SampleType::F16 } else { SampleType::F32 };
    let fits = list.iter().zip(CHANNELS).all(|(c, (name, is_colour))| {
        c.name == *name && c.sample_type == if is_colour { colour } else { SampleType::F32 }
    });
    fits.then_some(half)
}

fn compression(c: Compression) -> Option<ExrCompression> {
    Some(match c {
        Compression::Uncompressed => ExrCompression::None,
        Compression::RLE => ExrCompression::Rle,
        Compression::ZIP1 => ExrCompression::Zips,
        Compression::ZIP16 => ExrCompression::Zip,
        Compression::PIZ => ExrCompression::Piz,
        _ => return None,
    })
}

/// Every part belongs to the first one's frame: size, fingerprint, sample types.
fn check_agreement(headers: &[PartHeader]) -> Result<(), MergeError> {
    let Some(first) = headers.first() else { return Ok(()) };
    for p in &headers[1..] {
        if (p.width, p.height) != (first.width, first.height) {
            return Err(MergeError::FrameSize {
                path: p.path.clone(),
                size: (p.width, p.height),
                first: first.path.clone(),
                first_size: (first.width, first.height),
            });
        }
        if p.fingerprint != first.fingerprint {
            return Err(MergeError::Fingerprint {
                path: p.path.clone(),
                found: p.fingerprint.clone(),
                first: first.path.clone(),
                wanted: first.fingerprint.clone(),
            });
        }
        if p.encoding.half != first.encoding.half {
            return Err(MergeError::SampleType {
                path: p.path.clone(),
                half: p.encoding.half,
                first: first.path.clone(),
            });
        }
    }
    Ok(())
}

/// No two parts overlap, and together they hold every pixel (then, with no
/// overlap, their areas sum to the frame's).
fn check_coverage(headers: &[PartHeader]) -> Result<(), MergeError> {
    let Some(first) = headers.first() else { return Ok(()) };
    for (i, a) in headers.iter().enumerate() {
        for b in &headers[i + 1..] {
            if let Some(overlap) = a.region.overlap(&b.region) {
                return Err(MergeError::Overlap { a: a.path.clone(), b: b.path.clone(), overlap });
            }
        }
    }
    let whole = u64::from(first.width) * u64::from(first.height);
    let covered: u64 = headers.iter().map(|p| p.region.pixels()).sum();
    if covered == whole {
        return Ok(());
    }
    Err(MergeError::Gaps {
        parts: headers.len(),
        missing: whole - covered,
        width: first.width,
        height: first.height,
        at: first_gap(headers),
    })
}

/// The top-left-most pixel no part holds, searched among the corners a gap can
/// start at (line 0 or a part's bottom, column 0 or a part's right edge); skipped
/// beyond 256 parts, where the search would cost parts³.
fn first_gap(headers: &[PartHeader]) -> Option<(u32, u32)> {
    let first = headers.first()?;
    if headers.len() > 256 {
        return None;
    }
    let mut ys: Vec<u32> = std::iter::once(0).chain(headers.iter().map(|p| p.region.y1)).collect();
    let mut xs: Vec<u32> = std::iter::once(0).chain(headers.iter().map(|p| p.region.x1)).collect();
    ys.sort_unstable();
    xs.sort_unstable();
    let held = |x, y| headers.iter().any(|p| p.region.meets(x, y, x + 1, y + 1));
    ys.iter()
        .filter(|&&y| y < first.height)
        .find_map(|&y| xs.iter().find(|&&x| x < first.width && !held(x, y)).map(|&x| (x, y)))
}

/// Copies a part's pixels into the frame.
fn read_pixels(part: &PartHeader, width: u32, frame: &mut Planes) -> Result<(), MergeError> {
    let layer = crate::image::read_layer(&part.path).map_err(|e| match e {
        ImageError::Exr { path, source } => MergeError::Unreadable { path, source },
        other => other.into(),
    })?;
    let r = part.region;
    let n = r.pixels() as usize;
    let damaged = |flaw| MergeError::Damaged { path: part.path.clone(), flaw };
    if layer.size != exr::math::Vec2(r.width() as usize, r.height() as usize) {
        return Err(damaged(PartFlaw::PixelSize));
    }
    let list = &layer.channel_data.list;
    if list.len() != CHANNELS.len() || list.iter().zip(CHANNELS).any(|(c, (name, _))| c.name != *name) {
        return Err(damaged(PartFlaw::Channels));
    }
    let values: Vec<Vec<f32>> = list.iter().map(|c| c.sample_data.values_as_f32().collect()).collect();
    if values.iter().any(|v| v.len() != n) {
        return Err(damaged(PartFlaw::PixelSize));
    }
    let (w, x0) = (r.width() as usize, r.x0 as usize);
    for (k, y) in (r.y0..r.y1).enumerate() {
        let at = y as usize * width as usize + x0;
        for i in 0..w {
            let (src, dst) = (k * w + i, at + i);
            // Channels in CHANNELS order: A B G R Z hair.A hair.Z.
            frame.rgba[dst] = [values[3][src], values[2][src], values[1][src], values[0][src]];
            frame.scene_depth[dst] = values[4][src];
            frame.hair_alpha[dst] = values[5][src];
            frame.hair_depth[dst] = values[6][src];
        }
    }
    Ok(())
}

/// Writes the frame through the EXR stream, in bands.
fn write(frame: &Planes, view: &ExrFrame, encoding: ExrEncoding, output: &Path) -> Result<(), MergeError> {
    let mut sink = ExrStream::create(output, encoding, &[]);
    sink.start_exr(view)?;
    let w = view.width as usize;
    let mut y0 = 0;
    while y0 < view.height {
        let y1 = (y0 + BAND_LINES).min(view.height);
        let span = y0 as usize * w..y1 as usize * w;
        let planes = Planes {
            rgba: frame.rgba[span.clone()].to_vec(),
            hair_alpha: frame.hair_alpha[span.clone()].to_vec(),
            hair_depth: frame.hair_depth[span.clone()].to_vec(),
            scene_depth: frame.scene_depth[span].to_vec(),
        };
        sink.row(TileRow { y0, y1, planes })?;
        y0 = y1;
    }
    sink.finish()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn part(name: &str, region: Region) -> PartHeader {
        PartHeader {
            path: name.into(),
            width: 10,
            height: 8,
            region,
            fingerprint: "f".into(),
            encoding: ExrEncoding::default(),
            world_to_camera: None,
            world_to_ndc: None,
        }
    }

    fn r(x0: u32, y0: u32, x1: u32, y1: u32) -> Region {
        Region { x0, y0, x1, y1 }
    }

    #[test]
    fn parts_that_tile_the_frame_pass_and_overlaps_and_gaps_are_named() {
        let tiled = [part("a", r(0, 0, 10, 3)), part("b", r(0, 3, 4, 8)), part("c", r(4, 3, 10, 8))];
        assert!(check_coverage(&tiled).is_ok());
        let over = [part("a", r(0, 0, 10, 4)), part("b", r(0, 3, 10, 8))];
        let e = check_coverage(&over).unwrap_err();
        assert!(matches!(&e, MergeError::Overlap { overlap, .. } if *overlap == r(0, 3, 10, 4)), "{e}");
        let gap = [part("a", r(0, 0, 10, 3)), part("b", r(0, 3, 4, 8)), part("c", r(5, 3, 10, 8))];
        let e = check_coverage(&gap).unwrap_err();
        assert!(matches!(e, MergeError::Gaps { missing: 5, at: Some((4, 3)), .. }), "{e}");
    }

    #[test]
    fn frames_are_wxh_with_sides_a_camera_allows() {
        assert_eq!(parse_frame("640x480"), Some((640, 480)));
        assert_eq!(parse_frame("0x480"), None);
        assert_eq!(parse_frame("65537x1"), None);
        assert_eq!(parse_frame("640*480"), None);
    }
}
