//! The scene: camera, lights, hair layers, objects and background of one frame.
//!
//! Input: a TOML scene file ([`mod@file`] documents and parses it) or the embedded
//! default scene. Output: a [`Scene`], fully validated and with its hair files
//! open and its meshes loaded, so the renderer never fails on scene content; for
//! an animated file, an [`AnimatedScene`] ([`animated`], with the tracks of
//! [`keys`]) that gives the `Scene` of each frame.
//!
//! Positions are f64 in world space; the renderer moves everything into render
//! space (world translated so the camera sits at the origin) before it rounds to
//! f32, so scenes far from the world origin render as precisely as scenes near it.

pub mod animated;
pub mod budget;
pub mod file;
pub mod framing;
pub mod hair_cache;
pub mod keys;
pub mod material;
pub mod motion;

use crate::camera::Camera;
use crate::ingest::format::SegmentFile;
use crate::ingest::mesh::Mesh;
use crate::shading::{LightSource, Material};
use glam::{DMat4, DQuat, DVec3, Vec3};
use std::path::PathBuf;
use std::sync::Arc;

pub use animated::{AnimatedScene, load_sequence, load_sequence_with};
pub use file::{SceneError, load, parse, parse_sequence, parse_sequence_with};

/// How a scene file is loaded.
#[derive(Clone, Debug)]
pub struct LoadOptions {
    /// What the file's own settings may allocate (shadow buffers, generated hair),
    /// plus [`crate::memory::plan::FIXED_ALLOWANCE`]: `--mem-budget`.
    pub mem_budget: u64,
    /// Where hair files in other formats are converted to
    /// ([`hair_cache::cache_dir`] by default; the fuzz harness uses a sandbox).
    pub cache_dir: std::path::PathBuf,
    /// Stops generating or converting hair (the binaries cancel it on Ctrl-C).
    pub cancel: crate::cancel::CancelToken,
}

impl Default for LoadOptions {
    fn default() -> Self {
        LoadOptions {
            mem_budget: crate::memory::default_budget(),
            cache_dir: hair_cache::cache_dir(),
            cancel: crate::cancel::CancelToken::new(),
        }
    }
}
pub use keys::Animation;

/// What loading a scene chose for the user, or found suspicious: printed on
/// stderr; with `--strict` a warning is an error.
#[derive(Clone, Debug, PartialEq)]
pub enum Notice {
    /// The scene gave no camera position: the camera frames the hair and objects
    /// ([`framing`]).
    FramedCamera { camera: Camera },
    /// The scene gave no light: the default three-point rig ([`framing`]).
    DefaultLights { lights: usize },
    /// A hair file in another format was converted into the cache (`radius`: the
    /// radius chosen for its strands, which had none).
    Converted { file: PathBuf, cache: PathBuf, strands: u64, radius: Option<f32> },
    /// Warning: a hair layer has no strands.
    EmptyHair { layer: String, line: usize },
}

impl Notice {
    /// Whether this is a likely mistake (`--strict` refuses it), not a choice made.
    pub fn is_warning(&self) -> bool {
        matches!(self, Notice::EmptyHair { .. })
    }
}

impl std::fmt::Display for Notice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let v = |d: DVec3| format!("[{:.4}, {:.4}, {:.4}]", d.x, d.y, d.z);
        match self {
            Notice::FramedCamera { camera: c } => write!(
                f,
                "no camera position given: framed the hair and objects from origin {} at target {}, fov_y_deg {}, {}×{}",
                v(c.origin),
                v(c.target),
                c.fov_y_deg,
                c.width,
                c.height
            ),
            Notice::DefaultLights { lights } => {
                write!(f, "no lights given: using the default three-point rig ({lights} directional lights)")
            }
            Notice::Converted { file, cache, strands, radius } => {
                write!(f, "converted {} ({strands} strands) into {}", file.display(), cache.display())?;
                match radius {
                    Some(r) => write!(f, "; its strands carry no radius: chose {r} from the hair's scale"),
                    None => Ok(()),
                }
            }
            Notice::EmptyHair { layer, line } => write!(f, "hair layer `{layer}` (line {line}) has no strands"),
        }
    }
}

/// Everything one frame is rendered from.
#[derive(Clone)]
pub struct Scene {
    /// Where the scene came from, for messages.
    pub source: PathBuf,
    pub camera: Camera,
    /// Ambient light `La`, RGB.
    pub ambient: Vec3,
    /// Premultiplied RGBA behind everything.
    pub background: [f32; 4],
    pub lights: Vec<Light>,
    pub hair: Vec<HairLayer>,
    pub objects: Vec<Object>,
    /// An EXR image to composite the hair onto instead of rendering the objects.
    pub plate: Option<PathBuf>,
}

/// A light and its shadow settings.
#[derive(Clone, Debug, PartialEq)]
pub struct Light {
    pub name: String,
    pub kind: LightKind,
    /// RGB: delivered radiance for directional lights, intensity per unit solid
    /// angle for point and spot lights.
    pub intensity: Vec3,
    pub shadow: ShadowSettings,
    /// The line of its `[[light]]` table in the scene file (0: not from a file), for
    /// errors found after loading.
    pub line: usize,
}

#[derive(Clone, Debug, PartialEq)]
pub enum LightKind {
    /// `direction`: the way the light travels.
    Directional {
        direction: DVec3,
    },
    Point {
        position: DVec3,
    },
    /// `cone_deg`: half-angle where the light ends; `penumbra_deg`: width of the
    /// falloff inside it.
    Spot {
        position: DVec3,
        direction: DVec3,
        cone_deg: f64,
        penumbra_deg: f64,
    },
}

/// How a light's shadows are computed. Every default is free of scene units: the
/// same scene modelled in metres or millimetres gets the same shadows.
#[derive(Clone, Debug, PartialEq)]
pub struct ShadowSettings {
    pub enabled: bool,
    /// Texels along each side of the shadow buffer.
    pub resolution: u32,
    /// Depth bias in texels: a lookup is moved towards the light by this many
    /// texel footprints (the size of a texel at the point's depth), so it scales with
    /// the buffer, never with the scene's units. 0 by default: hair lookups already
    /// move by the hair's radius and depth slope, surfaces along their normal.
    pub bias_texels: f32,
    /// An explicit depth bias in scene units, replacing `bias_texels` (the paper's
    /// bias; for comparisons: its right value depends on the scene's scale).
    pub bias: Option<f32>,
    /// Radius of the percentage-closer filter footprint, in texels.
    pub filter_radius: f32,
    /// Samples per lookup (default: 4 for deep opacity maps, whose every sample is
    /// bilinear, 16 for the binary buffer; see [`ShadowSettings::default_samples`]).
    pub samples: u32,
    /// How hair casts shadows: deep opacity maps (the default) or the paper's binary
    /// depth buffer.
    pub technique: ShadowTechnique,
    /// Deep opacity maps: the number of opacity layers behind the first hair.
    pub layers: u32,
    /// Deep opacity maps: the depth of each layer in scene units; 0 (the default)
    /// is a 96th of the hair's bounding-box diagonal, a length of the hair itself
    /// (scale-free). Layers start at each texel's own nearest hair.
    pub layer_depth: f32,
}

/// How a light's shadow of the hair is computed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ShadowTechnique {
    /// The composite depth buffer, hair and scene alike opaque (LeBlanc et al.); kept
    /// for comparison.
    Buffer,
    /// Deep opacity maps for the hair (Yuksel & Keyser 2008), each hair occluding by
    /// its width over the texel, a depth buffer for the scene.
    #[default]
    Opacity,
}

impl Default for ShadowSettings {
    fn default() -> Self {
        ShadowSettings {
            enabled: true,
            resolution: 1024,
            bias_texels: 0.0,
            bias: None,
            filter_radius: 1.5,
            samples: ShadowSettings::default_samples(ShadowTechnique::Opacity),
            technique: ShadowTechnique::Opacity,
            layers: 4,
            layer_depth: 0.0,
        }
    }
}

impl ShadowSettings {
    /// Filter samples per lookup when a scene gives none. Deep opacity maps filter
    /// each sample bilinearly, and measured against the reference 4 samples are
    /// within 5 % of 16's shadow error on all four tradeoff scenes (better on
    /// paper) at a fraction of the lookups; the binary buffer's nearest-texel
    /// samples keep the paper-style 16.
    pub fn default_samples(technique: ShadowTechnique) -> u32 {
        match technique {
            ShadowTechnique::Opacity => 4,
            ShadowTechnique::Buffer => 16,
        }
    }
}

impl Light {
    /// The light in render space (world translated by `-origin`).
    pub fn source(&self, origin: DVec3) -> LightSource {
        let intensity = self.intensity;
        match self.kind {
            LightKind::Directional { direction } => {
                LightSource::Directional { direction: direction.normalize().as_vec3(), intensity }
            }
            LightKind::Point { position } => LightSource::Point { position: (position - origin).as_vec3(), intensity },
            LightKind::Spot { position, direction, cone_deg, penumbra_deg } => LightSource::Spot {
                position: (position - origin).as_vec3(),
                direction: direction.normalize().as_vec3(),
                intensity,
                cos_inner: (cone_deg - penumbra_deg).max(0.0).to_radians().cos() as f32,
                cos_outer: cone_deg.to_radians().cos() as f32,
            },
        }
    }
}

/// A layer of hair: a segment file placed in the world with a material.
#[derive(Clone)]
pub struct HairLayer {
    pub name: String,
    pub file: Arc<SegmentFile>,
    pub world_from_hair: DMat4,
    /// Kajiya–Kay's parameters (unused where `fibre` is set).
    pub material: Material,
    /// `model = "physical"`: the fibre seen from far, shared by every frame.
    pub fibre: Option<Arc<crate::shading::far_field::FarField>>,
    /// Use the file's per-strand colours where it has them.
    pub use_file_colours: bool,
    pub radius_scale: f32,
}

/// An object of the hairless scene.
#[derive(Clone)]
pub struct Object {
    pub name: String,
    pub mesh: Arc<Mesh>,
    pub world_from_object: DMat4,
    pub material: Material,
}

/// Translate · rotate · scale, the order every transform in a scene file uses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transform {
    pub translate: DVec3,
    pub rotate: DQuat,
    pub scale: DVec3,
}

impl Default for Transform {
    fn default() -> Self {
        Transform { translate: DVec3::ZERO, rotate: DQuat::IDENTITY, scale: DVec3::ONE }
    }
}

impl Transform {
    pub fn matrix(&self) -> DMat4 {
        DMat4::from_scale_rotation_translation(self.scale, self.rotate, self.translate)
    }

    /// The transform of something whose own lengths are `unit` scene units: the
    /// unit scales first, before the transform's own scale.
    pub fn in_units(mut self, unit: f64) -> Transform {
        self.scale *= unit;
        self
    }
}
