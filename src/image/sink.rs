//! The write stage: finished tile rows, in order, streamed into files or a frame.
//!
//! Input: [`TileRow`]s — bands of blended pixels, full width (or the width of the
//! region a cropped render makes, see [`FrameSink::start_region`]) — strictly top to
//! bottom. Output: an OpenEXR written block by block as the bands arrive (scanline
//! blocks, ZIP unless [`ExrCompression`] says otherwise), an sRGB PNG preview written
//! row by row (exposure and tone curve from [`crate::image::preview`]; the EXR is never
//! toned), or a [`Frame`] in memory. A file streamer holds at most one block of
//! lines beyond the band in hand, so a 16K × 16K frame never has to be in memory
//! whole. Files go to a temporary name and are synced and renamed by
//! [`FrameSink::finish`] ([`crate::files::atomic`]); a sink dropped without
//! finishing removes its temporary file (the EXR's after its thread has stopped).
//!
//! A region of a frame (one machine's part of it, [`crate::image::region`]) is
//! written the OpenEXR way of storing a crop: the region is the data window inside
//! the whole frame's display window, and the header carries the frame's size and
//! the region as text attributes ([`crate::image::region::FRAME_ATTRIBUTE`],
//! [`crate::image::region::REGION_ATTRIBUTE`]) for `merge` to check. Only the EXR
//! stream takes a region; the PNG preview and the in-memory frame refuse one.
//! An EXR header's attributes are written in name order (`header_order.rs`), so a
//! file's bytes depend on the render alone, not on the `exr` crate's hash map.
//!
//! Channels (sorted, as OpenEXR stores them): `A B G R` (half or float), `Z`
//! (scene depth, float), `hair.A` (half or float), `hair.Z` (float). Depth with
//! nothing there is written as [`crate::image::FAR_DEPTH`].

use crate::camera::Camera;
use crate::files::atomic::{AtomicFile, Output};
use crate::image::header_order::SortedHeader;
use crate::image::preview::Preview;
use crate::image::region::{FRAME_ATTRIBUTE, REGION_ATTRIBUTE, Region};
use crate::image::{FAR_DEPTH, Frame, ImageError, Planes};
use exr::block::{BlockIndex, UncompressedBlock};
use exr::meta::BlockDescription;
use exr::meta::attribute::{ChannelDescription, LineOrder, SampleType, Text};
use exr::meta::header::Header;
use exr::prelude::{AttributeValue, Compression, f16};
use std::path::{Path, PathBuf};

/// Lines `y0..y1` of the image, finished: full width, or in a cropped render the
/// region's columns (and lines within the region).
#[derive(Clone, Debug, PartialEq)]
pub struct TileRow {
    pub y0: u32,
    pub y1: u32,
    pub planes: Planes,
}

/// Where finished rows go. The renderer calls [`start`](Self::start) once it knows
/// the frame's camera (a plate may bring its own), then `row` for every band top to
/// bottom, then `finish`; so a caller never has to work out the camera (and read the
/// plate) before the renderer does it anyway.
pub trait FrameSink: Send {
    fn start(&mut self, camera: &Camera) -> Result<(), ImageError>;
    /// Starts the sink for `region` of `camera`'s image, the rows to come holding
    /// the region's pixels only. Sinks that hold whole frames only take the whole.
    fn start_region(&mut self, camera: &Camera, region: Region) -> Result<(), ImageError> {
        if region.is_whole(camera.width, camera.height) {
            self.start(camera)
        } else {
            Err(ImageError::WholeFramesOnly { region })
        }
    }
    fn row(&mut self, row: TileRow) -> Result<(), ImageError>;
    /// Called once after the last row.
    fn finish(&mut self) -> Result<(), ImageError>;
    /// Whether the sink keeps the whole frame in memory (the memory plan counts it).
    fn holds_frame(&self) -> bool {
        false
    }
}

/// Assembles rows into a [`Frame`] in memory.
#[derive(Default)]
pub struct FrameAssembler {
    /// The camera and the rows so far, once started.
    started: Option<(Camera, Planes)>,
}

impl FrameAssembler {
    /// The assembled frame (`None` before the render started).
    pub fn into_frame(self) -> Option<Frame> {
        let (camera, p) = self.started?;
        Some(Frame {
            width: camera.width,
            height: camera.height,
            rgba: p.rgba,
            scene_depth: p.scene_depth,
            hair_alpha: p.hair_alpha,
            hair_depth: p.hair_depth,
            camera,
        })
    }
}

impl FrameSink for FrameAssembler {
    fn start(&mut self, camera: &Camera) -> Result<(), ImageError> {
        let n = camera.width as usize * camera.height as usize;
        self.started = Some((camera.clone(), Planes::with_capacity(n)));
        Ok(())
    }
    fn row(&mut self, row: TileRow) -> Result<(), ImageError> {
        let (_, planes) = self.started.as_mut().expect("the renderer starts a sink before its first row");
        planes.append(&row.planes);
        Ok(())
    }
    fn finish(&mut self) -> Result<(), ImageError> {
        Ok(())
    }
    fn holds_frame(&self) -> bool {
        true
    }
}

/// Sends every row to several sinks.
pub struct Tee(pub Vec<Box<dyn FrameSink>>);

impl FrameSink for Tee {
    fn start(&mut self, camera: &Camera) -> Result<(), ImageError> {
        self.0.iter_mut().try_for_each(|s| s.start(camera))
    }
    fn start_region(&mut self, camera: &Camera, region: Region) -> Result<(), ImageError> {
        self.0.iter_mut().try_for_each(|s| s.start_region(camera, region))
    }
    fn row(&mut self, row: TileRow) -> Result<(), ImageError> {
        if let Some((last, rest)) = self.0.split_last_mut() {
            for s in rest {
                s.row(row.clone())?;
            }
            last.row(row)?;
        }
        Ok(())
    }
    fn finish(&mut self) -> Result<(), ImageError> {
        self.0.iter_mut().try_for_each(|s| s.finish())
    }
    fn holds_frame(&self) -> bool {
        self.0.iter().any(|s| s.holds_frame())
    }
}

/// A file sink's output: its path, and once started the temporary being written.
struct PendingFile {
    dest: PathBuf,
    file: Option<AtomicFile>,
}

impl PendingFile {
    fn new(dest: &Path) -> PendingFile {
        PendingFile { dest: dest.to_path_buf(), file: None }
    }

    /// Creates the temporary file; the handle the encoder writes through.
    fn create(&mut self) -> Result<Output, ImageError> {
        let file = AtomicFile::create(&self.dest)?;
        let out = file.output()?;
        self.file = Some(file);
        Ok(out)
    }

    /// Puts the file in place; the encoder's handle must be dropped by then.
    fn commit(&mut self) -> Result<(), ImageError> {
        self.file.take().expect("created before it is committed").commit()?;
        Ok(())
    }
}

/// Lines received but not yet written, full width.
#[derive(Default)]
struct Band {
    y0: u32,
    planes: Planes,
}

impl Band {
    fn push(&mut self, row: &TileRow, width: usize) {
        if self.planes.is_empty() {
            self.y0 = row.y0;
        }
        debug_assert_eq!(self.y0 as usize + self.planes.len() / width, row.y0 as usize);
        self.planes.append(&row.planes);
    }
    fn end(&self, width: usize) -> u32 {
        self.y0 + (self.planes.len() / width) as u32
    }
    fn drop_lines(&mut self, lines: usize, width: usize) {
        self.planes.drop_front(lines * width);
        self.y0 += lines as u32;
    }
}

/// Streams rows into an OpenEXR file on a thread of its own.
pub struct ExrStream {
    rows: Option<crossbeam::channel::Sender<TileRow>>,
    thread: Option<std::thread::JoinHandle<Result<(), ImageError>>>,
    file: PendingFile,
    encoding: ExrEncoding,
    extra: Vec<(String, String)>,
}

/// How an OpenEXR stores its pixels.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ExrEncoding {
    /// Colour and alpha as half floats (depth stays float).
    pub half: bool,
    pub compression: ExrCompression,
}

/// The lossless OpenEXR compressions (`--exr-compression`). Measured on
/// `bench/scenes/paper_full_default.toml` (1000², float; the blend+write stage of
/// `hairbench throughput --exr-compression C`, two or three runs each, alternating,
/// on a shared 2-core machine): zip 9.2 MB in 0.74–0.79 s, zips 9.7 MB in
/// 0.60–0.74 s, piz 9.4 MB in 0.71–0.77 s, rle 18.7 MB in 0.47–0.62 s, none
/// 28.0 MB in 0.48–0.61 s. ZIP is the default: the smallest file, for a farm's
/// network storage, and what compositing tools expect; the stage overlaps the
/// compression with blending, so the faster ones save at most 0.3 s of a frame.
/// The lossy methods (PXR24, B44, DWA) are left out: depth and hair alpha are
/// data a compositor needs exact, and the exr crate does not write PXR24.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ExrCompression {
    None,
    /// Run lengths: fast, small gains on float data.
    Rle,
    /// Deflate per scanline.
    Zips,
    /// Deflate per 16 scanlines.
    #[default]
    Zip,
    /// Wavelet and Huffman per 32 scanlines: good on noisy (grainy) images.
    Piz,
}

impl ExrCompression {
    pub const NAMES: [&'static str; 5] = ["none", "rle", "zips", "zip", "piz"];
    const ALL: [ExrCompression; 5] =
        [ExrCompression::None, ExrCompression::Rle, ExrCompression::Zips, ExrCompression::Zip, ExrCompression::Piz];

    fn exr(self) -> Compression {
        match self {
            ExrCompression::None => Compression::Uncompressed,
            ExrCompression::Rle => Compression::RLE,
            ExrCompression::Zips => Compression::ZIP1,
            ExrCompression::Zip => Compression::ZIP16,
            ExrCompression::Piz => Compression::PIZ,
        }
    }

    pub fn name(self) -> &'static str {
        // `ALL` lists the variants in declaration order, as `NAMES` names them.
        Self::NAMES[self as usize]
    }
}

impl std::str::FromStr for ExrCompression {
    type Err = crate::error::UnknownName;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let at = Self::NAMES.iter().position(|n| n.eq_ignore_ascii_case(s));
        let unknown = || crate::error::UnknownName { what: "EXR compression", given: s.into(), choices: &Self::NAMES };
        at.map(|i| Self::ALL[i]).ok_or_else(unknown)
    }
}

const CHANNELS: [&str; 7] = ["A", "B", "G", "R", "Z", "hair.A", "hair.Z"];

impl ExrStream {
    /// A stream into `path` (written through a temporary name once started).
    pub fn create(path: &Path, encoding: ExrEncoding, extra: &[(String, String)]) -> ExrStream {
        ExrStream { rows: None, thread: None, file: PendingFile::new(path), encoding, extra: extra.to_vec() }
    }

    /// Creates the temporary file and starts the writer thread for `frame`'s
    /// window: rows are expected for its region.
    pub fn start_exr(&mut self, frame: &ExrFrame) -> Result<(), ImageError> {
        let out = self.file.create()?;
        let (file, half) = (&self.file, self.encoding.half);
        let uncompressed = self.encoding.compression == ExrCompression::None;
        let header = exr_header(frame, self.encoding, &self.extra);
        let (tx, rx) = crossbeam::channel::bounded::<TileRow>(2);
        let (w, name) = (frame.region.width() as usize, file.dest.clone());
        // Block positions count from the data window's top; rows from the frame's.
        let top = frame.region.y0 as usize;
        let thread = std::thread::spawn(move || {
            let exr_err = |source| ImageError::Exr { path: name.clone(), source };
            // Attributes in name order: the file's bytes do not depend on exr's map.
            let out = std::io::BufWriter::new(SortedHeader::new(out));
            exr::block::write(out, smallvec::smallvec![header], true, |meta, chunks| {
                let mut band = Band::default();
                let blocks: Vec<(usize, BlockIndex)> =
                    exr::block::enumerate_ordered_header_block_indices(&meta.headers).collect();
                // Blocks compress on a pool of their own and are written back in order,
                // so the file's bytes do not depend on its size; uncompressed blocks
                // go straight out.
                let mut compressor = if uncompressed {
                    Compressor::Sequential(exr::block::writer::SequentialBlocksCompressor::new(&meta, chunks))
                } else {
                    Compressor::Parallel(
                        exr::block::writer::ParallelBlocksCompressor::new(&meta, chunks)
                            .ok_or_else(|| exr::error::Error::Invalid("no thread pool for compression".into()))?,
                    )
                };
                for (index, block) in blocks {
                    let end = (top + block.pixel_position.y() + block.pixel_size.height()) as u32;
                    while band.end(w) < end || band.planes.rgba.is_empty() {
                        let Ok(row) = rx.recv() else {
                            return Err(exr::error::Error::Invalid(
                                "the render ended before the image was complete".into(),
                            ));
                        };
                        band.push(&row, w);
                    }
                    let lines = block.pixel_size.height();
                    let skip = top + block.pixel_position.y() - band.y0 as usize;
                    let data = UncompressedBlock::from_lines(&meta.headers[0].channels, block, |line| {
                        let at = (line.location.position.y() - block.pixel_position.y() + skip) * w;
                        let r = at..at + w;
                        let _ = match line.location.channel {
                            c @ 0..=3 => {
                                let k = [3, 2, 1, 0][c];
                                if half {
                                    line.write_samples(|x| f16::from_f32(band.planes.rgba[r.start + x][k]))
                                } else {
                                    line.write_samples(|x| band.planes.rgba[r.start + x][k])
                                }
                            }
                            4 => line.write_samples(|x| far(band.planes.scene_depth[r.start + x])),
                            5 if half => line.write_samples(|x| f16::from_f32(band.planes.hair_alpha[r.start + x])),
                            5 => line.write_samples(|x| band.planes.hair_alpha[r.start + x]),
                            _ => line.write_samples(|x| far(band.planes.hair_depth[r.start + x])),
                        };
                    });
                    compressor.add(index, data)?;
                    band.drop_lines(skip + lines, w);
                }
                Ok(())
            })
            .map_err(exr_err)
        });
        self.rows = Some(tx);
        self.thread = Some(thread);
        Ok(())
    }

    fn join(&mut self) -> Result<(), ImageError> {
        self.rows.take();
        match self.thread.take() {
            Some(t) => t.join().unwrap_or_else(|_| Err(ImageError::WriterPanicked { path: self.file.dest.clone() })),
            None => Ok(()),
        }
    }
}

/// Where finished blocks go: compressed on a pool, or written as they are.
enum Compressor<'w, W> {
    Parallel(exr::block::writer::ParallelBlocksCompressor<'w, W>),
    Sequential(exr::block::writer::SequentialBlocksCompressor<'w, W>),
}

impl<W: exr::block::writer::ChunksWriter> Compressor<'_, W> {
    fn add(&mut self, index: usize, block: UncompressedBlock) -> exr::error::UnitResult {
        match self {
            Compressor::Parallel(c) => c.add_block_to_compression_queue(index, block),
            Compressor::Sequential(c) => c.compress_block(index, block),
        }
    }
}

fn far(z: f32) -> f32 {
    if z.is_finite() { z } else { FAR_DEPTH }
}

/// What an OpenEXR's header says of its frame: the whole frame's size (the display
/// window), the region it holds (the data window) and the camera's matrices.
#[derive(Clone, Debug, PartialEq)]
pub struct ExrFrame {
    pub width: u32,
    pub height: u32,
    pub region: Region,
    /// `worldToCamera`, as OpenEXR stores it.
    pub world_to_camera: Option<[f32; 16]>,
    /// `worldToNDC`, as OpenEXR stores it.
    pub world_to_ndc: Option<[f32; 16]>,
}

impl ExrFrame {
    /// `region` of `camera`'s image.
    pub fn of(camera: &Camera, region: Region) -> ExrFrame {
        ExrFrame {
            width: camera.width,
            height: camera.height,
            region,
            world_to_camera: Some(camera.camera_from_world().as_mat4().to_cols_array()),
            world_to_ndc: Some(camera.ndc_from_world().as_mat4().to_cols_array()),
        }
    }
}

fn exr_header(frame: &ExrFrame, encoding: ExrEncoding, extra: &[(String, String)]) -> Header {
    let colour = if encoding.half { SampleType::F16 } else { SampleType::F32 };
    let channels = CHANNELS
        .iter()
        .map(|&n| {
            let t = if n == "Z" || n == "hair.Z" { SampleType::F32 } else { colour };
            ChannelDescription::new(n, t, false)
        })
        .collect();
    let r = frame.region;
    let mut header = Header::new(Text::from("hairblend"), (r.width() as usize, r.height() as usize), channels)
        .with_encoding(encoding.compression.exr(), BlockDescription::ScanLines, LineOrder::Increasing);
    let whole = r.is_whole(frame.width, frame.height);
    if !whole {
        // Both fit an i32: a frame's sides are at most 2^16 (`Camera::validate`).
        header = header
            .with_display_window(exr::meta::attribute::IntegerBounds::from_dimensions((
                frame.width as usize,
                frame.height as usize,
            )))
            .with_position(exr::math::Vec2(r.x0 as i32, r.y0 as i32));
    }
    let a = &mut header.own_attributes;
    a.layer_name = None;
    a.world_to_camera = frame.world_to_camera;
    a.world_to_normalized_device = frame.world_to_ndc;
    a.software_name = Some(Text::from(concat!("hairblend ", env!("CARGO_PKG_VERSION"))));
    let mut text = |k: &str, v: &str| a.other.insert(Text::from(k), AttributeValue::Text(Text::from(v)));
    if !whole {
        text(FRAME_ATTRIBUTE, &format!("{}x{}", frame.width, frame.height));
        text(REGION_ATTRIBUTE, &r.to_string());
    }
    for (k, v) in extra {
        text(k, v);
    }
    header
}

impl FrameSink for ExrStream {
    fn start(&mut self, camera: &Camera) -> Result<(), ImageError> {
        self.start_exr(&ExrFrame::of(camera, Region::whole(camera.width, camera.height)))
    }
    fn start_region(&mut self, camera: &Camera, region: Region) -> Result<(), ImageError> {
        self.start_exr(&ExrFrame::of(camera, region))
    }
    fn row(&mut self, row: TileRow) -> Result<(), ImageError> {
        let sent = self.rows.as_ref().is_some_and(|tx| tx.send(row).is_ok());
        if sent { Ok(()) } else { self.join() }
    }
    fn finish(&mut self) -> Result<(), ImageError> {
        self.join()?;
        self.file.commit()
    }
}

impl Drop for ExrStream {
    /// Stops the writer thread before the temporary is removed: a detached thread
    /// could still be writing to it, or outlive the process's exit and leave it.
    fn drop(&mut self) {
        let _ = self.join();
    }
}

/// Streams rows into an sRGB PNG preview: RGB, the frame over black, through a
/// [`Preview`] (exposure and tone curve). The settings go into a `tEXt` chunk
/// `hairblend.preview` (see [`Preview::describe`]), with any extra text chunks.
pub struct PngStream {
    writer: Option<png::StreamWriter<'static, std::io::BufWriter<Output>>>,
    file: PendingFile,
    preview: Preview,
    extra: Vec<(String, String)>,
}

/// The PNG text chunk that names the preview's settings.
pub const PNG_PREVIEW_KEY: &str = "hairblend.preview";

impl PngStream {
    /// A stream into `path` (written through a temporary name once started).
    pub fn create(path: &Path, preview: Preview, extra: &[(String, String)]) -> PngStream {
        PngStream { writer: None, file: PendingFile::new(path), preview, extra: extra.to_vec() }
    }
}

impl FrameSink for PngStream {
    fn start(&mut self, camera: &Camera) -> Result<(), ImageError> {
        let out = self.file.create()?;
        let file = &self.file;
        let err = |source| ImageError::Png { path: file.dest.clone(), source };
        let mut enc = png::Encoder::new(std::io::BufWriter::new(out), camera.width, camera.height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
        let text = std::iter::once((PNG_PREVIEW_KEY.to_string(), self.preview.describe())).chain(self.extra.clone());
        for (key, value) in text {
            enc.add_text_chunk(key, value).map_err(err)?;
        }
        self.writer = Some(enc.write_header().map_err(err)?.into_stream_writer().map_err(err)?);
        Ok(())
    }
    fn row(&mut self, row: TileRow) -> Result<(), ImageError> {
        let p = &self.preview;
        let bytes: Vec<u8> =
            row.planes.rgba.iter().flat_map(|c| [p.encode(c[0]), p.encode(c[1]), p.encode(c[2])]).collect();
        let w = self.writer.as_mut().expect("started before its first row");
        std::io::Write::write_all(w, &bytes)
            .map_err(|source| crate::error::IoError::new(&self.file.dest, source).into())
    }
    fn finish(&mut self) -> Result<(), ImageError> {
        let w = self.writer.take().expect("started, and finished once");
        // The end chunk and the last flush happen as `w` drops, which discards
        // their errors: the temporary's handle keeps them for the commit.
        w.finish().map_err(|source| ImageError::Png { path: self.file.dest.clone(), source })?;
        self.file.commit()
    }
}

/// Extra header text attributes (e.g. an input fingerprint).
pub type ExtraAttributes<'a> = &'a [(&'a str, String)];

/// Writes `frame` to `path` as OpenEXR, through a temporary name.
pub fn write_exr(
    frame: &Frame,
    path: &Path,
    encoding: ExrEncoding,
    extra: ExtraAttributes<'_>,
) -> Result<(), ImageError> {
    let extra: Vec<(String, String)> = extra.iter().map(|(k, v)| (k.to_string(), v.clone())).collect();
    let mut sink = ExrStream::create(path, encoding, &extra);
    write_frame(frame, &mut sink)
}

/// Sends a whole frame to a sink as one band.
fn write_frame(frame: &Frame, sink: &mut dyn FrameSink) -> Result<(), ImageError> {
    sink.start(&frame.camera)?;
    sink.row(TileRow {
        y0: 0,
        y1: frame.height,
        planes: Planes {
            rgba: frame.rgba.clone(),
            hair_alpha: frame.hair_alpha.clone(),
            hair_depth: frame.hair_depth.clone(),
            scene_depth: frame.scene_depth.clone(),
        },
    })?;
    sink.finish()
}

/// Writes an sRGB PNG preview of the frame's colour (premultiplied, i.e. over
/// black) through `preview`'s exposure and tone curve, with extra text chunks.
pub fn write_png(
    frame: &Frame,
    path: &Path,
    preview: crate::image::preview::Preview,
    extra: ExtraAttributes<'_>,
) -> Result<(), ImageError> {
    let extra: Vec<(String, String)> = extra.iter().map(|(k, v)| (k.to_string(), v.clone())).collect();
    let mut sink = PngStream::create(path, preview, &extra);
    write_frame(frame, &mut sink)
}
