//! The write stage, and reading plates: OpenEXR and PNG files.
//!
//! Input: a finished [`Frame`]. Output: an EXR with `R G B A` (premultiplied, float
//! or half), `Z` (the hairless scene's camera depth), the hair AOVs `hair.A`
//! (hair-only alpha) and `hair.Z` (nearest hair depth), and the standard
//! `worldToCamera` / `worldToNDC` attributes; optionally an sRGB PNG preview (RGB,
//! over black, through the exposure and tone curve of [`crate::image::preview`]). Depth
//! channels are always float. Empty depth (nothing there) is written as
//! [`FAR_DEPTH`], so no infinity reaches a file.
//!
//! Every file is written under a temporary name in its folder, synced and renamed
//! when complete ([`crate::files::atomic`]): a file under its final name is always
//! whole.

mod header_order;
pub mod merge;
pub mod preview;
pub mod region;
pub mod sink;

use crate::camera::Camera;
use exr::prelude::{
    AnyChannel, AnyChannels, Encoding, FlatSamples, Image, Layer, LayerAttributes, ReadChannels, ReadLayers,
    WritableImage, read,
};
use glam::DMat4;
use std::path::{Path, PathBuf};

/// The depth written where nothing is (the largest finite f32).
pub const FAR_DEPTH: f32 = f32::MAX;

/// A rendered frame in memory.
#[derive(Clone, Debug)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    /// Premultiplied RGBA, row-major from the top-left.
    pub rgba: Vec<[f32; 4]>,
    /// Camera depth of the hairless scene.
    pub scene_depth: Vec<f32>,
    pub hair_alpha: Vec<f32>,
    pub hair_depth: Vec<f32>,
    pub camera: Camera,
}

/// The four planes of finished pixels, row-major, one value per pixel each: what a
/// tile row carries and what a file streamer holds between blocks. One type, so the
/// appending and dropping of lines is written once ([`Planes::append`],
/// [`Planes::drop_front`]); a [`Frame`] is the same planes with its size and camera.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Planes {
    /// Premultiplied RGBA.
    pub rgba: Vec<[f32; 4]>,
    pub hair_alpha: Vec<f32>,
    /// Depth of the nearest hair; infinite where none is.
    pub hair_depth: Vec<f32>,
    /// Camera depth of the hairless scene.
    pub scene_depth: Vec<f32>,
}

impl Planes {
    /// Room for `pixels` pixels, empty.
    pub fn with_capacity(pixels: usize) -> Planes {
        Planes {
            rgba: Vec::with_capacity(pixels),
            hair_alpha: Vec::with_capacity(pixels),
            hair_depth: Vec::with_capacity(pixels),
            scene_depth: Vec::with_capacity(pixels),
        }
    }

    /// Pixels held.
    pub fn len(&self) -> usize {
        self.rgba.len()
    }

    pub fn is_empty(&self) -> bool {
        self.rgba.is_empty()
    }

    /// Appends `other`'s pixels after these.
    pub fn append(&mut self, other: &Planes) {
        self.rgba.extend_from_slice(&other.rgba);
        self.hair_alpha.extend_from_slice(&other.hair_alpha);
        self.hair_depth.extend_from_slice(&other.hair_depth);
        self.scene_depth.extend_from_slice(&other.scene_depth);
    }

    /// Drops the first `pixels` pixels.
    pub fn drop_front(&mut self, pixels: usize) {
        self.rgba.drain(..pixels);
        self.hair_alpha.drain(..pixels);
        self.hair_depth.drain(..pixels);
        self.scene_depth.drain(..pixels);
    }
}

/// Replaces non-finite colour and alpha by 0 and returns how many there were: the
/// last guard before pixels leave a renderer (counted in the stats; it should never
/// fire, and a test fails if it does on the golden scenes).
pub fn zero_nonfinite(rgba: &mut [[f32; 4]], alpha: &mut [f32]) -> u64 {
    let mut count = 0;
    for v in rgba.iter_mut().flatten().chain(alpha.iter_mut()) {
        if !v.is_finite() {
            *v = 0.0;
            count += 1;
        }
    }
    count
}

/// Colour and depth of the hairless scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Plate {
    pub width: u32,
    pub height: u32,
    /// Premultiplied RGBA, row-major from the top-left.
    pub rgba: Vec<[f32; 4]>,
    /// Camera depth; `f32::INFINITY` where nothing is.
    pub depth: Vec<f32>,
}

impl Plate {
    /// A plate of one colour at infinite depth.
    pub fn uniform(width: u32, height: u32, rgba: [f32; 4]) -> Plate {
        let n = width as usize * height as usize;
        Plate { width, height, rgba: vec![rgba; n], depth: vec![f32::INFINITY; n] }
    }
}

/// An error writing an image or reading a plate.
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    #[error(transparent)]
    Io(#[from] crate::error::IoError),
    /// The exr crate could not read or write the file (its I/O errors included).
    #[error("{}: {source}", path.display())]
    Exr { path: PathBuf, source: exr::error::Error },
    /// The png crate could not encode the file (its I/O errors included).
    #[error("{}: {source}", path.display())]
    Png { path: PathBuf, source: png::EncodingError },
    /// The file reads, but lacks what is needed of it (channels).
    #[error("{}: {what}", path.display())]
    Invalid { path: PathBuf, what: String },
    /// A region of a frame was sent to an output that holds whole frames only.
    #[error(
        "the region {region} of a frame can only be written as an OpenEXR part (-o PART.exr, no --png); merge the parts into the frame with `hairblend merge`"
    )]
    WholeFramesOnly { region: crate::image::region::Region },
    /// The thread streaming the file panicked.
    #[error("{}: writer thread panicked", path.display())]
    WriterPanicked { path: PathBuf },
}

/// A glam (column-vector) transform as an Imath row-vector matrix, row-major.
fn imath_matrix(m: &DMat4) -> [f32; 16] {
    m.as_mat4().to_cols_array()
}

fn from_imath(m: &[f32; 16]) -> DMat4 {
    glam::Mat4::from_cols_array(m).as_dmat4()
}

/// A plate read from an EXR, and the camera its header names, if any.
pub struct LoadedPlate {
    pub plate: Plate,
    pub camera: Option<Camera>,
}

/// Whether an EXR channel name is a depth channel (`Z`, `Depth.Z`, `ViewLayer.Depth.Z`, …).
fn is_depth_channel(name: &str) -> bool {
    name == "Z" || name.ends_with(".Z") && name.to_ascii_lowercase().contains("depth")
}

/// The first layer of an EXR, every channel as read.
pub type ExrLayer = exr::image::Layer<AnyChannels<FlatSamples>>;

/// Reads the first valid layer of an EXR with all its channels and attributes.
pub fn read_layer(path: &Path) -> Result<ExrLayer, ImageError> {
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .map_err(|source| ImageError::Exr { path: path.into(), source })?;
    Ok(image.layer_data)
}

/// Reads a beauty render with a depth channel to composite hair onto.
pub fn read_plate(path: &Path) -> Result<LoadedPlate, ImageError> {
    let layer = &read_layer(path)?;
    let (w, h) = (layer.size.0, layer.size.1);
    let find =
        |names: &[&str]| layer.channel_data.list.iter().find(|c| names.iter().any(|n| c.name.eq_case_insensitive(n)));
    let bad = |what: String| ImageError::Invalid { path: path.into(), what };
    let values = |c: &AnyChannel<FlatSamples>| c.sample_data.values_as_f32().collect::<Vec<f32>>();
    let [r, g, b] = ["R", "G", "B"].map(|n| find(&[n, &format!("Combined.{n}"), &format!("ViewLayer.Combined.{n}")]));
    let (Some(r), Some(g), Some(b)) = (r, g, b) else {
        return Err(bad("no R, G and B channels".into()));
    };
    let a = find(&["A", "Combined.A", "ViewLayer.Combined.A"]).map(values);
    let depth = layer
        .channel_data
        .list
        .iter()
        .find(|c| is_depth_channel(&c.name.to_string()))
        .ok_or_else(|| bad("no depth channel (Z, Depth.Z, ViewLayer.Depth.Z, …)".into()))?;
    let (r, g, b, z) = (values(r), values(g), values(b), values(depth));
    let finite = |v: f32| if v.is_finite() { v } else { 0.0 };
    let rgba = (0..w * h)
        .map(|i| [finite(r[i]), finite(g[i]), finite(b[i]), a.as_ref().map_or(1.0, |a| finite(a[i]))])
        .collect();
    // Renderers mark empty depth with huge values; anything non-finite is "far".
    let depth = z.iter().map(|&d| if d.is_finite() && d < FAR_DEPTH { d } else { f32::INFINITY }).collect();
    let attrs = &layer.attributes;
    let camera = match (attrs.world_to_camera, attrs.world_to_normalized_device) {
        (Some(c), Some(n)) => Camera::from_exr_matrices(from_imath(&c), from_imath(&n), w as u32, h as u32),
        _ => None,
    };
    Ok(LoadedPlate { plate: Plate { width: w as u32, height: h as u32, rgba, depth }, camera })
}

/// Writes a depth map (e.g. a composite shadow buffer) as a one-channel EXR with its
/// view matrix in the `worldToCamera` attribute and its projection in `worldToNDC`.
pub fn write_depth_map(
    path: &Path,
    width: u32,
    height: u32,
    depth: &[f32],
    camera_from_world: &DMat4,
    ndc_from_world: &DMat4,
) -> Result<(), ImageError> {
    let z = FlatSamples::F32(depth.iter().map(|&d| if d.is_finite() { d } else { FAR_DEPTH }).collect());
    let attributes = LayerAttributes {
        world_to_camera: Some(imath_matrix(camera_from_world)),
        world_to_normalized_device: Some(imath_matrix(ndc_from_world)),
        ..LayerAttributes::default()
    };
    let layer = Layer::new(
        (width as usize, height as usize),
        attributes,
        Encoding::SMALL_LOSSLESS,
        AnyChannels::sort(smallvec::smallvec![AnyChannel::new("Z", z)]),
    );
    let image = Image::from_layer(layer);
    let mut file = std::io::BufWriter::new(crate::files::atomic::AtomicFile::create(path)?);
    let exr = |source| ImageError::Exr { path: path.into(), source };
    image.write().to_buffered(&mut file).map_err(exr)?;
    let file = file.into_inner().map_err(|e| crate::error::IoError::new(path, e.into_error()))?;
    file.commit()?;
    Ok(())
}
