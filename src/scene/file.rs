//! The scene file: TOML, parsed strictly.
//!
//! Unknown keys and wrong types are errors naming the line and the key (serde's
//! `deny_unknown_fields` with the toml crate's spans); values that parse but make
//! no sense (a zero-length direction, a negative radius) are errors naming the
//! line of their table. Paths are relative to the scene file's folder. The README
//! holds a full example; `default_scene.toml` beside this file is another.

use super::LoadOptions;
use super::animated::{AnimatedScene, HairAnim, ObjectAnim, object_matrix};
use super::framing::{self, SceneBox};
use super::keys::{self, CameraAnimate, LightAnimate, TransformAnimate};
use super::material::MaterialToml;
use super::{HairLayer, Light, LightKind, Notice, Object, Scene, ShadowSettings, ShadowTechnique, Transform};
use crate::camera::Camera;
use crate::cancel::CancelToken;
use crate::ingest::convert::{ConvertError, Unit};
use crate::ingest::format::{FormatError, SegmentFile, WriterOptions};
use crate::ingest::mesh::{Mesh, MeshError};
use crate::shading::Material;
use glam::{DQuat, DVec3, Vec3};
use serde::Deserialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use toml::Spanned;

/// The embedded default scene (a head with generated hair, a ground plane, three lights).
pub const DEFAULT_SCENE: &str = include_str!("default_scene.toml");

/// An error loading a scene.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error(transparent)]
    Io(#[from] crate::error::IoError),
    #[error("{}: {message}", path.display())]
    Syntax { path: PathBuf, message: String },
    #[error("{}: line {line}: `{key}`: {what}", path.display())]
    Invalid { path: PathBuf, line: usize, key: String, what: String },
    #[error("{}: line {line}: `{key}`: at frame {frame}: {what}", path.display())]
    Frame { path: PathBuf, line: usize, key: String, frame: u32, what: String },
    #[error("{}: line {line}: `{key}`: frame {frame}: no file {} (from the pattern `{pattern}`)", path.display(), file.display())]
    MissingFrame { path: PathBuf, line: usize, key: String, frame: u32, file: PathBuf, pattern: String },
    #[error("{}: line {line}: frame {frame} lies outside the scene's animation, frames {start}-{end}", path.display())]
    OutOfRange { path: PathBuf, line: usize, frame: u32, start: u32, end: u32 },
    /// A hair file a line names cannot be read.
    #[error("{}: line {line}: `{key}`: {source}", path.display())]
    HairFile { path: PathBuf, line: usize, key: String, source: Box<FormatError> },
    /// A hair file in another format could not be converted into the cache.
    #[error("{}: line {line}: `{key}`: {source}", path.display())]
    HairConvert { path: PathBuf, line: usize, key: String, source: Box<ConvertError> },
    /// No camera position, and nothing whose box could be framed.
    #[error("{}: {what}", path.display())]
    Framing { path: PathBuf, what: String },
    /// A mesh file a line names cannot be read.
    #[error("{}: line {line}: `{key}`: {source}", path.display())]
    MeshFile { path: PathBuf, line: usize, key: String, source: Box<MeshError> },
    #[error(transparent)]
    Hair(#[from] FormatError),
    /// The shadow buffers and generated hair the file asks for cannot fit the
    /// memory budget plus its allowance (checked before any hair is generated).
    #[error(transparent)]
    Memory(#[from] Box<crate::memory::plan::OverBudget>),
    /// Motion blur mixes two frames' hair caches whose strands do not match.
    /// `files`: the two frames' caches (boxed, to keep the error small).
    #[error("{}: line {line}: `{key}`: {} and {} cannot be blended for motion blur: {what} (strands are matched by index; turn the shutter off or keep the counts)", path.display(), files[0].display(), files[1].display())]
    CacheMismatch { path: PathBuf, line: usize, key: String, files: Box<[PathBuf; 2]>, what: String },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneToml {
    animation: Option<Spanned<keys::AnimationToml>>,
    /// The scene's unit of length (default metres): layers and objects that state
    /// their own `units` are scaled into it.
    units: Option<Unit>,
    camera: Option<Spanned<CameraToml>>,
    /// `false`: a scene without `[[light]]` is lit by its ambient term only,
    /// instead of the default three-point rig.
    default_lights: Option<bool>,
    ambient: Option<[f32; 3]>,
    background: Option<Spanned<Vec<f32>>>,
    plate: Option<String>,
    #[serde(default, rename = "light")]
    lights: Vec<Spanned<LightToml>>,
    #[serde(default, rename = "hair")]
    hair: Vec<Spanned<HairToml>>,
    #[serde(default, rename = "object")]
    objects: Vec<Spanned<ObjectToml>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraToml {
    /// `origin`, `target` and `fov_y_deg` may be left out where `animate` keys them.
    origin: Option<[f64; 3]>,
    target: Option<[f64; 3]>,
    up: Option<[f64; 3]>,
    fov_y_deg: Option<f64>,
    width: Option<u32>,
    height: Option<u32>,
    /// Motion blur: `[open, close]` in frames relative to the frame ([`super::motion`]).
    shutter: Option<Spanned<[f64; 2]>>,
    time_samples: Option<Spanned<u32>>,
    #[serde(default)]
    animate: CameraAnimate,
}

#[derive(Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
enum LightType {
    Directional,
    Point,
    Spot,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LightToml {
    name: Option<String>,
    #[serde(rename = "type")]
    kind: LightType,
    direction: Option<[f64; 3]>,
    position: Option<[f64; 3]>,
    intensity: Option<[f32; 3]>,
    cone_deg: Option<f64>,
    penumbra_deg: Option<f64>,
    #[serde(default)]
    shadow: ShadowToml,
    #[serde(default)]
    animate: LightAnimate,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct ShadowToml {
    enabled: Option<bool>,
    resolution: Option<u32>,
    bias: Option<f32>,
    bias_texels: Option<f32>,
    filter_radius: Option<f32>,
    samples: Option<u32>,
    technique: Option<ShadowTechnique>,
    layers: Option<u32>,
    layer_depth: Option<f32>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct TransformToml {
    translate: Option<[f64; 3]>,
    /// A unit quaternion `[x, y, z, w]`.
    rotate: Option<[f64; 4]>,
    /// `[axis_x, axis_y, axis_z, degrees]`, an alternative to `rotate`.
    rotate_axis_deg: Option<[f64; 4]>,
    scale: Option<ScaleToml>,
}

#[derive(Deserialize, Clone)]
#[serde(untagged)]
pub(super) enum ScaleToml {
    Uniform(f64),
    PerAxis([f64; 3]),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct HairToml {
    name: Option<String>,
    file: Option<String>,
    /// Procedural hair: `preset` plus any `hairgen` parameter to override.
    generate: Option<toml::Table>,
    #[serde(default)]
    material: MaterialToml,
    /// `true`: the file's per-strand colours replace `colour` where present.
    #[serde(default)]
    file_colours: bool,
    radius_scale: Option<f32>,
    /// The unit of the file's coordinates (and radii).
    units: Option<Unit>,
    #[serde(default)]
    transform: TransformToml,
    #[serde(default)]
    animate: TransformAnimate,
}

#[derive(Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
enum ObjectType {
    Sphere,
    Plane,
    Mesh,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ObjectToml {
    name: Option<String>,
    #[serde(rename = "type")]
    kind: ObjectType,
    center: Option<[f64; 3]>,
    radius: Option<f64>,
    point: Option<[f64; 3]>,
    normal: Option<[f64; 3]>,
    size: Option<f64>,
    file: Option<String>,
    /// The unit of the object's own lengths (centre, radius, point, size, mesh).
    units: Option<Unit>,
    #[serde(default)]
    material: MaterialToml,
    #[serde(default)]
    transform: TransformToml,
    #[serde(default)]
    animate: TransformAnimate,
}

/// Reads and validates the scene file at `path`: a still, or an animated
/// scene's first frame.
pub fn load(path: &Path) -> Result<Scene, SceneError> {
    let text = std::fs::read_to_string(path).map_err(crate::error::IoError::at(path))?;
    parse(&text, path)
}

/// Parses scene text; `path` names it in errors and anchors relative paths. An
/// animated scene gives its first frame ([`parse_sequence`] gives every frame).
pub fn parse(text: &str, path: &Path) -> Result<Scene, SceneError> {
    let scene = parse_sequence(text, path)?;
    if scene.is_animated() { scene.scene_at(scene.first_frame()) } else { Ok(scene.base) }
}

pub use super::animated::load_sequence;

/// Parses a scene file with its animation, with the default [`LoadOptions`];
/// checks every frame of its `[animation]` range (values and per-frame files)
/// before returning.
pub fn parse_sequence(text: &str, path: &Path) -> Result<AnimatedScene, SceneError> {
    parse_sequence_with(text, path, &LoadOptions::default())
}

/// [`parse_sequence`] with `options`: before any hair is generated, the shadow
/// buffers of every light and the hair of every `generate` table must fit
/// `options.mem_budget` plus [`crate::memory::plan::FIXED_ALLOWANCE`]
/// ([`SceneError::Memory`] names the largest, with their lines); hair files in
/// other formats are converted into `options.cache_dir`; `options.cancel` stops
/// generating or converting hair.
pub fn parse_sequence_with(text: &str, path: &Path, options: &LoadOptions) -> Result<AnimatedScene, SceneError> {
    let mem_budget = options.mem_budget;
    let doc: SceneToml =
        toml::from_str(text).map_err(|e| SceneError::Syntax { path: path.into(), message: e.to_string() })?;
    let mut ctx = Ctx {
        text,
        path,
        dir: path.parent().unwrap_or(Path::new(".")),
        first_frame: None,
        units: doc.units.unwrap_or(Unit::M),
        cache_dir: options.cache_dir.clone(),
        cancel: options.cancel.clone(),
    };
    let animation = doc.animation.as_ref().map(|a| ctx.animation(a)).transpose()?;
    ctx.first_frame = animation.map(|a| a.start);
    let camera_span = doc.camera.as_ref().map_or(0..0, toml::Spanned::span);
    let camera = ctx.camera(doc.camera.as_ref())?;
    let background = match &doc.background {
        None => [0.0, 0.0, 0.0, 1.0],
        Some(b) => match *b.get_ref().as_slice() {
            [r, g, bl] => [r, g, bl, 1.0],
            [r, g, bl, a] => [r, g, bl, a],
            _ => {
                return Err(ctx.invalid(b.span(), "background", "expected [r, g, b] or [r, g, b, a]"));
            }
        },
    };
    let plate = match &doc.plate {
        None => None,
        Some(p) => Some(ctx.file_pattern(camera_span, "plate", p)?),
    };
    let mut scene = Scene {
        source: path.to_path_buf(),
        // Replaced below when framed.
        camera: match &camera {
            CameraChoice::Given(c) => c.clone(),
            CameraChoice::ToFrame { fov_y_deg, width, height, .. } => Camera {
                origin: DVec3::Z,
                target: DVec3::ZERO,
                up: DVec3::Y,
                fov_y_deg: *fov_y_deg,
                width: *width,
                height: *height,
            },
        },
        ambient: Vec3::from(doc.ambient.unwrap_or([0.05; 3])),
        background,
        lights: Vec::new(),
        hair: Vec::new(),
        objects: Vec::new(),
        plate: plate.as_ref().map(|p| ctx.first_path(p)),
    };
    let camera_tracks = match &doc.camera {
        Some(c) => ctx.camera_tracks(&c.get_ref().animate)?,
        None => Default::default(),
    };
    let shutter = match doc.camera.as_ref().map(Spanned::get_ref) {
        Some(c) => super::motion::parse(&ctx, c.shutter.as_ref(), c.time_samples.as_ref())?,
        None => None,
    };
    let mut anim = AnimatedScene {
        shutter,
        camera: camera_tracks,
        lights: Vec::new(),
        hair: Vec::new(),
        objects: Vec::new(),
        plate: plate.filter(|p| p.pattern.has_frame()),
        animation,
        base: Scene { lights: Vec::new(), hair: Vec::new(), objects: Vec::new(), ..scene.clone() },
        notices: Vec::new(),
    };
    // Lights first, so that what they and the generated hair allocate is checked
    // before any hair is generated (the default rig's buffers do not depend on the
    // camera it is placed by).
    let lights = doc.lights.iter().enumerate().map(|(i, l)| ctx.light(i, l)).collect::<Result<Vec<_>, _>>()?;
    let generate = doc
        .hair
        .iter()
        .enumerate()
        .map(|(i, h)| {
            h.get_ref().generate.as_ref().map(|g| ctx.generate_params(h.span(), &format!("hair[{i}]"), g)).transpose()
        })
        .collect::<Result<Vec<_>, _>>()?;
    let planned: Vec<Light> = if lights.is_empty() && doc.default_lights.unwrap_or(true) {
        framing::three_point_rig(&scene.camera)
    } else {
        lights.clone()
    };
    let layers: Vec<super::budget::ToGenerate<'_>> = generate
        .iter()
        .enumerate()
        .filter_map(|(i, g)| {
            let (h, params) = (&doc.hair[i], g.as_ref()?);
            let name = h.get_ref().name.clone().unwrap_or_else(|| format!("hair{i}"));
            Some(super::budget::ToGenerate { name, key: format!("hair[{i}]"), line: ctx.line(h.span()), params })
        })
        .collect();
    super::budget::check_before_generating(path, &planned, &layers, !doc.hair.is_empty(), mem_budget)?;
    // The box of what a framed camera must see; only gathered when one is framed.
    let framing_wanted = matches!(camera, CameraChoice::ToFrame { .. });
    let mut framed = SceneBox::EMPTY;
    for (i, h) in doc.hair.iter().enumerate() {
        let (layer, a, notice) = ctx.hair(i, h, generate[i].as_ref())?;
        anim.notices.extend(notice);
        if layer.file.header().strand_count == 0 {
            anim.notices.push(Notice::EmptyHair { layer: layer.name.clone(), line: ctx.line(h.span()) });
        }
        if framing_wanted {
            framed = framed.union(&framing::hair_box(&layer.file, &layer.world_from_hair));
        }
        scene.hair.push(layer);
        anim.hair.push(a);
    }
    for (i, o) in doc.objects.iter().enumerate() {
        let (object, a) = ctx.object(i, o)?;
        // Planes are backdrops: framing them would shrink the subject to a dot.
        if framing_wanted && o.get_ref().kind != ObjectType::Plane {
            framed = framed.union(&framing::mesh_box(&object.mesh, &object.world_from_object));
        }
        scene.objects.push(object);
        anim.objects.push(a);
    }
    if let CameraChoice::ToFrame { up, fov_y_deg, width, height } = camera {
        scene.camera = framing::frame(&framed, up, fov_y_deg, width, height).ok_or_else(|| SceneError::Framing {
            path: path.into(),
            what: "no camera `origin` and `target`, and no hair or object with an extent to frame: give a [camera]"
                .into(),
        })?;
        anim.notices.push(Notice::FramedCamera { camera: scene.camera.clone() });
    }
    for ((i, l), light) in doc.lights.iter().enumerate().zip(lights) {
        let (has_position, has_direction) = match light.kind {
            LightKind::Directional { .. } => (false, true),
            LightKind::Point { .. } => (true, false),
            LightKind::Spot { .. } => (true, true),
        };
        anim.lights.push(ctx.light_tracks(i, l.span(), &l.get_ref().animate, has_position, has_direction)?);
        scene.lights.push(light);
    }
    if doc.lights.is_empty() && doc.default_lights.unwrap_or(true) {
        scene.lights = framing::three_point_rig(&scene.camera);
        anim.lights = vec![Default::default(); scene.lights.len()];
        anim.notices.push(Notice::DefaultLights { lights: scene.lights.len() });
    }
    anim.base = scene;
    if anim.animation.is_none() {
        ctx.refuse_animation_without_range(&anim)?;
    }
    if let Some(range) = anim.frame_range() {
        anim.check_frames(range.frames())?;
    }
    Ok(anim)
}

/// The scene `hairblend render HAIR_FILE` renders: that one hair file (any
/// format hairconv reads, converted through the cache) in its own units, framed
/// by the rule of [`framing`], lit by the default rig, over the default scene's
/// dark grey background. Errors name the hair file.
pub fn hair_file_sequence(path: &Path, options: &LoadOptions) -> Result<AnimatedScene, SceneError> {
    let name =
        path.file_name().map_or_else(|| path.to_string_lossy().into_owned(), |n| n.to_string_lossy().into_owned());
    let stem = path.file_stem().map_or("hair".into(), |n| n.to_string_lossy().into_owned());
    let quoted = |s: String| toml::Value::String(s).to_string();
    let text = format!("background = [0.09, 0.1, 0.12]\n[[hair]]\nname = {}\nfile = {}\n", quoted(stem), quoted(name));
    parse_sequence_with(&text, path, options)
}

/// The embedded default scene.
pub fn default_scene() -> Result<Scene, SceneError> {
    parse(DEFAULT_SCENE, Path::new("<default scene>"))
}

/// The embedded default scene as a (still) sequence.
pub fn default_sequence() -> Result<AnimatedScene, SceneError> {
    parse_sequence(DEFAULT_SCENE, Path::new("<default scene>"))
}

/// The camera of a scene file: given whole, or to be framed with these keys.
enum CameraChoice {
    Given(Camera),
    ToFrame { up: DVec3, fov_y_deg: f64, width: u32, height: u32 },
}

pub(super) struct Ctx<'a> {
    text: &'a str,
    pub(super) path: &'a Path,
    pub(super) dir: &'a Path,
    /// The animation's first frame: the frame whose files a `{frame}` pattern opens
    /// for the static scene.
    pub(super) first_frame: Option<u32>,
    /// The scene's unit of length.
    units: Unit,
    /// Where hair files in other formats are converted to.
    cache_dir: PathBuf,
    cancel: CancelToken,
}

impl Ctx<'_> {
    pub(super) fn line(&self, span: std::ops::Range<usize>) -> usize {
        self.text.as_bytes()[..span.start.min(self.text.len())].iter().filter(|&&b| b == b'\n').count() + 1
    }

    pub(super) fn invalid(&self, span: std::ops::Range<usize>, key: &str, what: impl Into<String>) -> SceneError {
        SceneError::Invalid { path: self.path.into(), line: self.line(span), key: key.into(), what: what.into() }
    }

    /// The camera a `[camera]` table gives; without `origin` and `target` (or
    /// without the table) only the keys framing keeps, with their defaults.
    fn camera(&self, c: Option<&Spanned<CameraToml>>) -> Result<CameraChoice, SceneError> {
        let (w, h) = framing::DEFAULT_SIZE;
        let Some(c) = c else {
            return Ok(CameraChoice::ToFrame {
                up: DVec3::Y,
                fov_y_deg: framing::DEFAULT_FOV_Y_DEG,
                width: w,
                height: h,
            });
        };
        let t = c.get_ref();
        let a = &t.animate;
        let origin = t.origin.or_else(|| keys::first_value(&a.origin));
        let target = t.target.or_else(|| keys::first_value(&a.target));
        let up = DVec3::from(t.up.or_else(|| keys::first_value(&a.up)).unwrap_or([0.0, 1.0, 0.0]));
        let fov_y_deg = t.fov_y_deg.or_else(|| keys::first_value(&a.fov_y_deg)).unwrap_or(framing::DEFAULT_FOV_Y_DEG);
        let (width, height) = (t.width.unwrap_or(w), t.height.unwrap_or(h));
        let camera = match (origin, target) {
            (Some(origin), Some(target)) => {
                Camera { origin: origin.into(), target: target.into(), up, fov_y_deg, width, height }
            }
            (None, None) => {
                // Checked on a stand-in view: the framed one is checked when made.
                let probe = Camera { origin: DVec3::Z, target: DVec3::ZERO, up: DVec3::Y, fov_y_deg, width, height };
                probe.validate().map_err(|e| self.invalid(c.span(), "camera", e.to_string()))?;
                if !(up.is_finite() && up.length() > 0.0) {
                    return Err(self.invalid(c.span(), "camera.up", "must be a finite, non-zero vector"));
                }
                return Ok(CameraChoice::ToFrame { up, fov_y_deg, width, height });
            }
            (o, _) => {
                let key = if o.is_none() { "camera.origin" } else { "camera.target" };
                return Err(self.invalid(
                    c.span(),
                    key,
                    "missing: give `origin` and `target` (or animate them), or neither to frame the hair",
                ));
            }
        };
        camera.validate().map_err(|e| self.invalid(c.span(), "camera", e.to_string()))?;
        Ok(CameraChoice::Given(camera))
    }

    fn light(&self, i: usize, l: &Spanned<LightToml>) -> Result<Light, SceneError> {
        let t = l.get_ref();
        let bad = |key: &str, what: &str| self.invalid(l.span(), &format!("light[{i}].{key}"), what);
        let direction = || {
            let d = DVec3::from(
                t.direction
                    .or_else(|| keys::first_value(&t.animate.direction))
                    .ok_or_else(|| bad("direction", "this light needs a direction"))?,
            );
            if !(d.is_finite() && d.length() > 0.0) {
                return Err(bad("direction", "must be a finite, non-zero vector"));
            }
            Ok(d.normalize())
        };
        let position = || {
            let p = DVec3::from(
                t.position
                    .or_else(|| keys::first_value(&t.animate.position))
                    .ok_or_else(|| bad("position", "this light needs a position"))?,
            );
            if !p.is_finite() {
                return Err(bad("position", "must be finite"));
            }
            Ok(p)
        };
        let kind = match t.kind {
            LightType::Directional => LightKind::Directional { direction: direction()? },
            LightType::Point => LightKind::Point { position: position()? },
            LightType::Spot => {
                let cone_deg = t.cone_deg.unwrap_or(30.0);
                let penumbra_deg = t.penumbra_deg.unwrap_or(cone_deg * 0.2);
                if !(cone_deg > 0.0 && cone_deg < 89.0) {
                    return Err(bad("cone_deg", "must lie in (0, 89)"));
                }
                if !(0.0..=cone_deg).contains(&penumbra_deg) {
                    return Err(bad("penumbra_deg", "must lie in [0, cone_deg]"));
                }
                LightKind::Spot { position: position()?, direction: direction()?, cone_deg, penumbra_deg }
            }
        };
        let intensity = t
            .intensity
            .map(Vec3::from)
            .or_else(|| keys::first_value(&t.animate.intensity).map(|v| DVec3::from(v).as_vec3()))
            .ok_or_else(|| bad("intensity", "missing: give a value or animate it"))?;
        if !(intensity.is_finite() && intensity.min_element() >= 0.0) {
            return Err(bad("intensity", "must be finite and non-negative"));
        }
        let d = ShadowSettings::default();
        let s = &t.shadow;
        let technique = s.technique.unwrap_or(d.technique);
        let shadow = ShadowSettings {
            enabled: s.enabled.unwrap_or(d.enabled),
            resolution: s.resolution.unwrap_or(d.resolution),
            bias_texels: s.bias_texels.unwrap_or(d.bias_texels),
            bias: s.bias.or(d.bias),
            filter_radius: s.filter_radius.unwrap_or(d.filter_radius),
            samples: s.samples.unwrap_or(ShadowSettings::default_samples(technique)),
            technique,
            layers: s.layers.unwrap_or(d.layers),
            layer_depth: s.layer_depth.unwrap_or(d.layer_depth),
        };
        if !(1..=16384).contains(&shadow.resolution) {
            return Err(bad("shadow.resolution", "must lie in 1..=16384"));
        }
        if shadow.bias.is_some_and(|b| !(b.is_finite() && b >= 0.0)) {
            return Err(bad("shadow.bias", "must be finite and non-negative (scene units)"));
        }
        if !(shadow.bias_texels.is_finite() && (0.0..=64.0).contains(&shadow.bias_texels)) {
            return Err(bad("shadow.bias_texels", "must lie in [0, 64] texels"));
        }
        if !(shadow.filter_radius.is_finite() && (0.0..=64.0).contains(&shadow.filter_radius)) {
            return Err(bad("shadow.filter_radius", "must lie in [0, 64] texels"));
        }
        if !(1..=1024).contains(&shadow.samples) {
            return Err(bad("shadow.samples", "must lie in 1..=1024"));
        }
        if !(1..=64).contains(&shadow.layers) {
            return Err(bad("shadow.layers", "must lie in 1..=64"));
        }
        if !(shadow.layer_depth.is_finite() && shadow.layer_depth >= 0.0) {
            return Err(bad("shadow.layer_depth", "must be finite and non-negative (0: automatic)"));
        }
        let name = t.name.clone().unwrap_or_else(|| format!("light{i}"));
        Ok(Light { name, kind, intensity, shadow, line: self.line(l.span()) })
    }

    fn transform(&self, span: std::ops::Range<usize>, key: &str, t: &TransformToml) -> Result<Transform, SceneError> {
        let bad = |what: &str| self.invalid(span.clone(), key, what);
        let rotate = match (t.rotate, t.rotate_axis_deg) {
            (Some(_), Some(_)) => return Err(bad("give `rotate` or `rotate_axis_deg`, not both")),
            (Some([x, y, z, w]), None) => {
                let q = DQuat::from_xyzw(x, y, z, w);
                if !(q.is_finite() && (q.length() - 1.0).abs() < 1e-3) {
                    return Err(bad("`rotate` must be a unit quaternion [x, y, z, w]"));
                }
                q.normalize()
            }
            (None, Some([x, y, z, deg])) => {
                let axis = DVec3::new(x, y, z);
                if !(axis.is_finite() && axis.length() > 0.0 && deg.is_finite()) {
                    return Err(bad("`rotate_axis_deg` needs a non-zero axis and finite degrees"));
                }
                DQuat::from_axis_angle(axis.normalize(), deg.to_radians())
            }
            (None, None) => DQuat::IDENTITY,
        };
        let scale = match t.scale {
            None => DVec3::ONE,
            Some(ScaleToml::Uniform(s)) => DVec3::splat(s),
            Some(ScaleToml::PerAxis(s)) => DVec3::from(s),
        };
        if !(scale.is_finite() && scale.min_element() > 0.0) {
            return Err(bad("`scale` must be finite and positive"));
        }
        let translate = DVec3::from(t.translate.unwrap_or([0.0; 3]));
        if !translate.is_finite() {
            return Err(bad("`translate` must be finite"));
        }
        Ok(Transform { translate, rotate, scale })
    }

    /// The factor from a layer's or object's `units` to the scene's.
    fn unit_scale(&self, units: Option<Unit>) -> f64 {
        units.map_or(1.0, |u| u.metres() / self.units.metres())
    }

    /// Layer `i`; `generated`: the parameters of its `generate` table, parsed and
    /// checked against the budget by the caller.
    fn hair(
        &self,
        i: usize,
        h: &Spanned<HairToml>,
        generated: Option<&crate::ingest::hairgen::HairParams>,
    ) -> Result<(HairLayer, HairAnim, Option<Notice>), SceneError> {
        let t = h.get_ref();
        let key = format!("hair[{i}]");
        let mut sequence = None;
        let mut notice = None;
        let file = match (&t.file, &t.generate) {
            (Some(f), None) => {
                let pattern = self.file_pattern(h.span(), &format!("{key}.file"), f)?;
                if pattern.pattern.has_frame() && self.first_frame.is_none() {
                    return Err(self.invalid(
                        h.span(),
                        &format!("{key}.file"),
                        "a `{frame}` pattern needs an `[animation]` table with `start` and `end`",
                    ));
                }
                let path = self.first_path(&pattern);
                if pattern.pattern.has_frame() {
                    sequence = Some(pattern);
                }
                if !path.is_file() && sequence.is_some() {
                    // Name the pattern, the line and the frame, as every frame's check will.
                    let p = sequence.as_ref().map(|s| s.pattern.to_string()).unwrap_or_default();
                    return Err(SceneError::MissingFrame {
                        path: self.path.into(),
                        line: self.line(h.span()),
                        key: format!("{key}.file"),
                        frame: self.first_frame.unwrap_or(1),
                        file: path,
                        pattern: p,
                    });
                }
                let (file, converted) = super::hair_cache::open(&path, &self.cache_dir, &self.cancel).map_err(|e| {
                    let (line, key) = (self.line(h.span()), format!("{key}.file"));
                    match e {
                        ConvertError::Output(source) => {
                            SceneError::HairFile { path: self.path.into(), line, key, source: Box::new(source) }
                        }
                        e => SceneError::HairConvert { path: self.path.into(), line, key, source: Box::new(e) },
                    }
                })?;
                notice = converted;
                file
            }
            (None, Some(_)) => self.generate(&key, generated.expect("the caller parsed every `generate` table"))?,
            _ => {
                return Err(self.invalid(h.span(), &key, "give exactly one of `file` and `generate`"));
            }
        };
        let radius_scale = t.radius_scale.unwrap_or(1.0);
        if !(radius_scale.is_finite() && radius_scale > 0.0) {
            return Err(self.invalid(h.span(), &format!("{key}.radius_scale"), "must be finite and positive"));
        }
        let transform = self.transform(h.span(), &format!("{key}.transform"), &t.transform)?;
        let tracks = self.transform_tracks(&key, h.span(), &t.animate)?;
        let unit = self.unit_scale(t.units);
        let (material, fibre) = self.hair_material(h.span(), &format!("{key}.material"), &t.material)?;
        if fibre.is_some() && t.file_colours {
            return Err(self.invalid(
                h.span(),
                &format!("{key}.file_colours"),
                "is not supported with `model = \"physical\"` (the fibre's colour comes from melanin or absorption)",
            ));
        }
        let layer = HairLayer {
            name: t.name.clone().unwrap_or_else(|| format!("hair{i}")),
            file: Arc::new(file),
            world_from_hair: transform.in_units(unit).matrix(),
            material,
            fibre,
            use_file_colours: t.file_colours,
            radius_scale,
        };
        Ok((layer, HairAnim { transform, unit, tracks, file: sequence }, notice))
    }

    /// The parameters of a `generate` table: a `hairgen` preset and overrides, checked.
    fn generate_params(
        &self,
        span: std::ops::Range<usize>,
        key: &str,
        table: &toml::Table,
    ) -> Result<crate::ingest::hairgen::HairParams, SceneError> {
        let bad = |what: String| self.invalid(span.clone(), &format!("{key}.generate"), what);
        let mut table = table.clone();
        let preset = match table.remove("preset") {
            None => "default".to_string(),
            Some(toml::Value::String(s)) => s,
            Some(_) => return Err(bad("`preset` must be a string".into())),
        };
        let base = crate::ingest::hairgen::HairParams::preset(&preset)
            .ok_or_else(|| bad(format!("unknown preset `{preset}`")))?;
        let mut merged = toml::Table::try_from(&base).map_err(|e| bad(e.to_string()))?;
        merged.extend(table);
        let params: crate::ingest::hairgen::HairParams =
            merged.try_into().map_err(|e: toml::de::Error| bad(e.message().to_string()))?;
        params.validate().map_err(|e| bad(e.to_string()))?;
        Ok(params)
    }

    /// Generates a hair layer into memory.
    fn generate(&self, key: &str, params: &crate::ingest::hairgen::HairParams) -> Result<SegmentFile, SceneError> {
        let name = format!("{}: {key} (generated)", self.path.display());
        let bytes = crate::ingest::hairgen::write_memory(
            params,
            &name,
            WriterOptions { cancel: self.cancel.clone(), ..WriterOptions::default() },
        )?;
        Ok(SegmentFile::from_bytes(bytes, &name)?)
    }

    fn object(&self, i: usize, o: &Spanned<ObjectToml>) -> Result<(Object, ObjectAnim), SceneError> {
        let t = o.get_ref();
        let key = format!("object[{i}]");
        let bad = |k: &str, what: &str| self.invalid(o.span(), &format!("{key}.{k}"), what);
        let transform = self.transform(o.span(), &format!("{key}.transform"), &t.transform)?;
        let tracks = self.transform_tracks(&key, o.span(), &t.animate)?;
        let mut sphere = None;
        let mesh = match t.kind {
            ObjectType::Sphere => {
                let radius = t.radius.ok_or_else(|| bad("radius", "a sphere needs a radius"))?;
                if !(radius.is_finite() && radius > 0.0) {
                    return Err(bad("radius", "must be finite and positive"));
                }
                let center = DVec3::from(t.center.unwrap_or([0.0; 3]));
                if !center.is_finite() {
                    return Err(bad("center", "must be finite"));
                }
                sphere = Some((center, radius));
                Mesh::sphere(1.0, 64)
            }
            ObjectType::Plane => {
                let point = DVec3::from(t.point.unwrap_or([0.0; 3]));
                let normal = DVec3::from(t.normal.unwrap_or([0.0, 1.0, 0.0]));
                let size = t.size.unwrap_or(10.0);
                if !(normal.is_finite() && normal.length() > 0.0 && point.is_finite()) {
                    return Err(bad("normal", "a plane needs a finite point and a non-zero normal"));
                }
                if !(size.is_finite() && size > 0.0) {
                    return Err(bad("size", "must be finite and positive"));
                }
                Mesh::plane(point.as_vec3(), normal.as_vec3(), size as f32)
            }
            ObjectType::Mesh => {
                let f = t.file.as_ref().ok_or_else(|| bad("file", "a mesh needs a file"))?;
                Mesh::load_obj(&self.dir.join(f)).map_err(|source| SceneError::MeshFile {
                    path: self.path.into(),
                    line: self.line(o.span()),
                    key: format!("{key}.file"),
                    source: Box::new(source),
                })?
            }
        };
        let unit = self.unit_scale(t.units);
        let object = Object {
            name: t.name.clone().unwrap_or_else(|| format!("object{i}")),
            mesh: Arc::new(mesh),
            world_from_object: object_matrix(transform.in_units(unit), sphere),
            material: self.material(o.span(), &format!("{key}.material"), Material::SURFACE, &t.material)?,
        };
        Ok((object, ObjectAnim { transform, unit, sphere, tracks }))
    }
}
