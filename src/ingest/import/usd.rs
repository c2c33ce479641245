//! USD `BasisCurves` from usda (text), usdc (binary crate) and usdz (zip package)
//! files, read with the `openusd` crate (0.6.0, pure Rust; its composed `Stage`).
//!
//! Input: the file's bytes. The layer kind comes from the contents (`#usda`,
//! `PXR-USDC`, or a zip whose first entry is a `.usd*` layer), not the extension.
//! The bytes are served to openusd as the stage's root layer through an in-memory
//! resolver; any other asset the layer names (sublayers, references, payloads) is
//! resolved from disk next to the file, as Pixar's default resolver would.
//!
//! Read, per `BasisCurves` prim of the composed stage (every active, defined,
//! non-abstract prim outside instances, depth first; see [`curve_prims`]), at the
//! **earliest time sample** of each attribute, or its default value when it has
//! no time samples:
//! - `type` (`linear`; `cubic`, the fallback), `basis` (`bezier`, the fallback;
//!   `bspline`; `catmullRom`) and `wrap` (`nonperiodic`, the fallback; `periodic`:
//!   the curve is **closed**; `pinned`), tessellated by [`super::curves`];
//! - `curveVertexCounts` and `points` (`point3f[]`, or double/half);
//! - `primvars:widths` when authored (with `primvars:widths:indices`), else
//!   `widths`: **diameters**, radius = width / 2, by their `interpolation`
//!   metadata (`constant`, `uniform`, `vertex` — the fallback —, `varying`);
//! - the prim's world transform (its `xformOp`s and its ancestors', honouring
//!   `!resetXformStack!`), applied to the points; radii scale by the cube root
//!   of the transform's determinant;
//! - the stage's `upAxis`: `"Z"` is rotated −90° about X, (x, y, z) → (x, z, −y),
//!   so every file comes out **Y-up**; `"Y"` (the fallback) is left alone;
//! - the stage's `metersPerUnit`, reported in [`super::ImportReport`] (points
//!   are not rescaled).
//!
//! Ignored: `normals` (ribbons), every other primvar, visibility and purpose (all
//! curves are read), `NurbsCurves` and `HermiteCurves` prims, other prims.
//! `hermite` and `power` bases are unsupported (an error).
//!
//! Errors name the file and the prim path; openusd's own errors (parse, crate
//! structure, zip) name the file and carry openusd's message (a usda syntax error
//! names its line). Cost: openusd parses the whole layer into memory (about the file's
//! size again, more for text); then one pass per prim, memory one prim's arrays.

use super::cubic::{Basis, Wrap};
use super::curves::{self, Batch, Kind, Widths};
use super::{Emitter, ImportError, usdc_check};
use crate::error::Place;
use glam::{DMat3, DMat4, DVec3, DVec4, Vec3};
use openusd::schemas::geom::{Imageable, Xformable};
use openusd::usd::{self, SchemaBase, SchemaKind, Stage, TimeCode};
use openusd::{ar, sdf, tf::Token};
use std::io;
use std::path::Path;
use std::sync::Arc;

/// The kind of a USD layer, from its first bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum LayerKind {
    Usda,
    Usdc,
    Usdz,
}

impl LayerKind {
    fn extension(self) -> &'static str {
        match self {
            LayerKind::Usda => "usda",
            LayerKind::Usdc => "usdc",
            LayerKind::Usdz => "usdz",
        }
    }
}

/// The layer kind of a file starting with `head`: `#usda`, `PXR-USDC`, or a zip
/// whose first entry's name ends in `.usd`, `.usda` or `.usdc` (a usdz package's
/// first file must be its root layer).
pub(crate) fn layer_kind(head: &[u8]) -> Option<LayerKind> {
    if head.starts_with(b"#usda") {
        return Some(LayerKind::Usda);
    }
    if head.starts_with(b"PXR-USDC") {
        return Some(LayerKind::Usdc);
    }
    if head.starts_with(b"PK\x03\x04") && head.len() >= 30 {
        let n = u16::from_le_bytes([head[26], head[27]]) as usize;
        let name = head.get(30..30 + n)?;
        let name = std::str::from_utf8(name).ok()?.to_ascii_lowercase();
        if name.ends_with(".usd") || name.ends_with(".usda") || name.ends_with(".usdc") {
            return Some(LayerKind::Usdz);
        }
    }
    None
}

/// A resolver that serves the root layer from memory and everything else as
/// openusd's default (file system) resolver does.
struct MemoryRoot {
    id: String,
    bytes: Arc<Vec<u8>>,
    disk: ar::DefaultResolver,
}

impl ar::Resolver for MemoryRoot {
    fn create_identifier(&self, asset_path: &str, anchor: Option<&ar::ResolvedPath>) -> String {
        if asset_path == self.id { self.id.clone() } else { self.disk.create_identifier(asset_path, anchor) }
    }
    fn resolve(&self, asset_path: &str) -> Option<ar::ResolvedPath> {
        if asset_path == self.id { Some(ar::ResolvedPath::new(&self.id)) } else { self.disk.resolve(asset_path) }
    }
    fn resolve_for_new_asset(&self, asset_path: &str) -> Option<ar::ResolvedPath> {
        self.disk.resolve_for_new_asset(asset_path)
    }
    fn open_asset(&self, resolved: &ar::ResolvedPath) -> io::Result<Box<dyn ar::Asset>> {
        let name = resolved.to_str();
        if name == Some(self.id.as_str()) {
            return Ok(Box::new(io::Cursor::new(self.bytes.as_ref().clone())));
        }
        // A usdz root opens as `ROOT.usdz[FIRST]`: its first entry is served from
        // memory too (openusd's default resolver would open ROOT on disk, which
        // for bytes imported from memory, or a file renamed, is not there).
        if let Some((package, inner)) = name.and_then(ar::split_package_relative_path_outer)
            && package == self.id
            && let Some((_, layer)) =
                stored_first_entry(&self.bytes).filter(|_| first_entry_name(&self.bytes) == Some(inner.as_str()))
        {
            return Ok(Box::new(io::Cursor::new(layer.to_vec())));
        }
        self.disk.open_asset(resolved)
    }
    fn get_modification_timestamp(
        &self,
        asset_path: &str,
        resolved: &ar::ResolvedPath,
    ) -> Option<std::time::SystemTime> {
        if asset_path == self.id { None } else { self.disk.get_modification_timestamp(asset_path, resolved) }
    }
}

/// Any prim, viewed as `Xformable` (openusd's typed views accept only their own
/// type name; the transform stack is the same attributes on every prim).
struct AnyXformable(usd::Prim);

impl SchemaBase for AnyXformable {
    const KIND: SchemaKind = SchemaKind::AbstractTyped;
    fn prim(&self) -> &usd::Prim {
        &self.0
    }
}
impl Imageable for AnyXformable {}
impl Xformable for AnyXformable {}

/// The first entry of a zip (usdz) when it is stored uncompressed: its data's
/// offset and bytes.
fn stored_first_entry(bytes: &[u8]) -> Option<(u64, &[u8])> {
    let u16_at = |at: usize| Some(u16::from_le_bytes(bytes.get(at..at + 2)?.try_into().ok()?) as usize);
    let u32_at = |at: usize| Some(u32::from_le_bytes(bytes.get(at..at + 4)?.try_into().ok()?) as usize);
    if u16_at(8)? != 0 {
        return None;
    }
    let start = 30 + u16_at(26)? + u16_at(28)?;
    Some((start as u64, bytes.get(start..start.checked_add(u32_at(18)?)?)?))
}

/// The name of a zip's first entry, from its local header.
fn first_entry_name(bytes: &[u8]) -> Option<&str> {
    let n = u16::from_le_bytes(bytes.get(26..28)?.try_into().ok()?) as usize;
    std::str::from_utf8(bytes.get(30..30 + n)?).ok()
}

thread_local! {
    /// Set while openusd runs on this thread: its panics are caught, not printed.
    static QUIET: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `f`, turning a panic into `Err(message)` without printing it. (openusd
/// 0.6.0 panics on some malformed files — indexes out of range, `todo!`s.)
fn catch_panics<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !QUIET.with(std::cell::Cell::get) {
                previous(info);
            }
        }));
    });
    let was = QUIET.with(|q| q.replace(true));
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    QUIET.with(|q| q.set(was));
    result.map_err(|payload| {
        let text = payload.downcast_ref::<&str>().map(std::string::ToString::to_string);
        text.or_else(|| payload.downcast_ref::<String>().cloned()).unwrap_or_else(|| "a panic".into())
    })
}

/// Reads every `BasisCurves` prim of the USD file `path` (whose bytes are `bytes`).
pub(crate) fn read(path: &Path, bytes: &[u8], out: &mut Emitter<'_, '_>) -> Result<(), ImportError> {
    let kind = layer_kind(&bytes[..bytes.len().min(64 + 30)]).ok_or_else(|| {
        ImportError::invalid(path, Place::Byte(0), "not a USD file: no `#usda` header, `PXR-USDC` magic or usdz zip")
    })?;
    let crate_file = match kind {
        LayerKind::Usdc => Some((0, bytes)),
        LayerKind::Usdz => stored_first_entry(bytes).filter(|(_, b)| b.starts_with(b"PXR-USDC")),
        LayerKind::Usda => None,
    };
    if let Some((base, layer)) = crate_file {
        // `at` may be an offset the file states, far past its end: saturate, not wrap.
        usdc_check::check(layer)
            .map_err(|(at, what)| ImportError::invalid(path, Place::Byte(base.saturating_add(at)), what))?;
    }
    match catch_panics(|| read_stage(path, bytes, kind, out)) {
        Ok(result) => result,
        Err(panic) => {
            Err(ImportError::invalid(path, Place::Whole, format!("USD: openusd failed on this file: {panic}")))
        }
    }
}

fn read_stage(path: &Path, bytes: &[u8], kind: LayerKind, out: &mut Emitter<'_, '_>) -> Result<(), ImportError> {
    let whole = |what: String| ImportError::invalid(path, Place::Whole, what);
    // openusd picks the layer's format by its extension: give the root one that
    // matches the contents (an absolute path, so relative assets resolve beside it).
    let mut id = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    if id.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() != Some(kind.extension()) {
        id.as_mut_os_string().push(format!(".{}", kind.extension()));
    }
    let id = id.to_string_lossy().into_owned();
    let resolver = MemoryRoot { id: id.clone(), bytes: Arc::new(bytes.to_vec()), disk: ar::DefaultResolver::new() };
    let stage = Stage::builder().resolver(resolver).open(&id).map_err(|e| {
        // A usda syntax error: parse the text again for the line openusd stopped at.
        let line = (kind == LayerKind::Usda).then(|| std::str::from_utf8(bytes).ok()).flatten().and_then(|text| {
            let mut parser = openusd::usda::parser::Parser::new(text);
            parser.parse().err().and(parser.last_error_highlight()).map(|h| h.line as u64)
        });
        let place = line.map_or(Place::Whole, Place::Line);
        ImportError::invalid(path, place, format!("USD: {e:#}"))
    })?;
    let usd_err = |e: anyhow::Error| whole(format!("USD: {e:#}"));
    let up = match stage.stage_metadata("upAxis").map_err(usd_err)? {
        None => "Y".to_string(),
        Some(sdf::Value::Token(t)) => t.as_str().to_string(),
        Some(sdf::Value::String(s)) => s,
        Some(v) => return Err(whole(format!("upAxis is {v:?}, not a token"))),
    };
    let up_rotation = match up.as_str() {
        "Y" => DMat4::IDENTITY,
        // −90° about X, exactly: (x, y, z) → (x, z, −y).
        "Z" => DMat4::from_cols(DVec4::X, -DVec4::Z, DVec4::Y, DVec4::W),
        other => return Err(ImportError::unsupported(path, Place::Whole, format!("upAxis \"{other}\" (Y or Z)"))),
    };
    out.report.meters_per_unit = match stage.stage_metadata("metersPerUnit").map_err(usd_err)? {
        Some(sdf::Value::Double(m)) => Some(m),
        Some(sdf::Value::Float(m)) => Some(f64::from(m)),
        _ => None,
    };
    for prim_path in curve_prims(&stage, bytes.len().max(1 << 22)).map_err(|e| whole(format!("USD: {e:#}")))? {
        let prim = stage.prim(prim_path.clone());
        let err = |what: String| ImportError::invalid(path, Place::Object(prim_path.to_string()), what);
        read_prim(path, &prim, up_rotation, out, &err)?;
    }
    Ok(())
}

/// The deepest prim nesting read.
const MAX_DEPTH: usize = 256;

/// The `BasisCurves` prims of the stage in depth-first order: those active,
/// defined and not abstract, below ancestors that are too, not inside instances
/// (openusd's default traversal predicate). Walked here rather than by openusd's
/// `traverse` so that a malformed file — a child name such as `..`, which leads
/// back up — ends in an error: child names must be identifiers, and at most
/// `limit` prims, [`MAX_DEPTH`] deep, are visited.
fn curve_prims(stage: &Stage, limit: usize) -> anyhow::Result<Vec<sdf::Path>> {
    let mut out = Vec::new();
    let mut stack = vec![(stage.prim(sdf::Path::abs_root()), 0usize)];
    let mut visited = 0usize;
    while let Some((prim, depth)) = stack.pop() {
        visited += 1;
        anyhow::ensure!(visited <= limit, "more than {limit} prims");
        if depth > 0 {
            if !prim.is_active()? || !prim.is_defined()? || prim.is_abstract()? {
                continue;
            }
            if prim.type_name()?.as_ref().map(Token::as_str) == Some("BasisCurves") {
                out.push(prim.path().clone());
            }
            if prim.is_instance()? {
                continue;
            }
        }
        let names = prim.child_names()?;
        anyhow::ensure!(
            names.is_empty() || depth < MAX_DEPTH,
            "{}: prims nest more than {MAX_DEPTH} deep",
            prim.path()
        );
        for name in names.iter().rev() {
            anyhow::ensure!(
                sdf::Path::is_valid_identifier(name.as_str()),
                "{}: child name `{name}` is not an identifier",
                prim.path()
            );
            stack.push((stage.prim(prim.path().append_path(name.as_str())?), depth + 1));
        }
    }
    Ok(out)
}

/// An attribute's value at its earliest time sample, or its default. (The composed
/// samples are searched for the smallest time: openusd's own lookup assumes them
/// in ascending order, which a hand-written file need not keep.)
fn value(prim: &usd::Prim, name: &str, err: &dyn Fn(String) -> ImportError) -> Result<Option<sdf::Value>, ImportError> {
    let attr = prim.attribute(name);
    let fail = |e: anyhow::Error| err(format!("{name}: {e:#}"));
    let samples = attr.time_samples().map_err(fail)?.unwrap_or_default();
    match samples.into_iter().reduce(|a, b| if b.0 < a.0 { b } else { a }) {
        Some((_, v)) => Ok(Some(v)),
        None => attr.get().map_err(fail),
    }
}

fn token(prim: &usd::Prim, name: &str, err: &dyn Fn(String) -> ImportError) -> Result<Option<String>, ImportError> {
    match value(prim, name, err)? {
        None => Ok(None),
        Some(sdf::Value::Token(t)) if t.as_str().is_empty() => Ok(None),
        Some(sdf::Value::Token(t)) => Ok(Some(t.as_str().to_string())),
        Some(sdf::Value::String(s)) => Ok(Some(s)),
        Some(v) => Err(err(format!("{name} is {}, not a token", describe(&v)))),
    }
}

/// A short name of a value's type, for errors.
fn describe(v: &sdf::Value) -> String {
    format!("{v:?}").chars().take_while(|c| c.is_alphanumeric()).collect()
}

fn floats(v: sdf::Value, name: &str, err: &dyn Fn(String) -> ImportError) -> Result<Vec<f32>, ImportError> {
    match v {
        sdf::Value::FloatVec(v) => Ok(v),
        sdf::Value::DoubleVec(v) => Ok(v.into_iter().map(|x| x as f32).collect()),
        sdf::Value::HalfVec(v) => Ok(v.into_iter().map(f32::from).collect()),
        sdf::Value::Float(x) => Ok(vec![x]),
        sdf::Value::Double(x) => Ok(vec![x as f32]),
        v => Err(err(format!("{name} is {}, not float[]", describe(&v)))),
    }
}

fn read_prim(
    path: &Path,
    prim: &usd::Prim,
    up_rotation: DMat4,
    out: &mut Emitter<'_, '_>,
    err: &dyn Fn(String) -> ImportError,
) -> Result<(), ImportError> {
    let unsupported = |what: String| ImportError::unsupported(path, Place::Object(prim.path().to_string()), what);
    let kind = match token(prim, "type", err)?.as_deref() {
        Some("linear") => Kind::Linear,
        None | Some("cubic") => Kind::Cubic(match token(prim, "basis", err)?.as_deref() {
            None | Some("bezier") => Basis::Bezier,
            Some("bspline") => Basis::Bspline,
            Some("catmullRom") => Basis::CatmullRom,
            Some(b) => return Err(unsupported(format!("curve basis `{b}` (bezier, bspline or catmullRom)"))),
        }),
        Some(t) => return Err(err(format!("curve type `{t}` is not linear or cubic"))),
    };
    let wrap = match token(prim, "wrap", err)?.as_deref() {
        None | Some("nonperiodic") => Wrap::Nonperiodic,
        Some("periodic") => Wrap::Periodic,
        Some("pinned") => Wrap::Pinned,
        Some(w) => return Err(err(format!("wrap `{w}` is not nonperiodic, periodic or pinned"))),
    };
    let counts: Vec<i64> = match value(prim, "curveVertexCounts", err)? {
        None => Vec::new(),
        Some(sdf::Value::IntVec(v)) => v.into_iter().map(i64::from).collect(),
        Some(sdf::Value::Int64Vec(v)) => v,
        Some(v) => return Err(err(format!("curveVertexCounts is {}, not int[]", describe(&v)))),
    };
    let points: Vec<DVec3> = match value(prim, "points", err)? {
        None => Vec::new(),
        Some(sdf::Value::Vec3fVec(v)) => {
            v.iter().map(|p| DVec3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z))).collect()
        }
        Some(sdf::Value::Vec3dVec(v)) => v.iter().map(|p| DVec3::new(p.x, p.y, p.z)).collect(),
        Some(sdf::Value::Vec3hVec(v)) => v
            .iter()
            .map(|p| DVec3::new(f64::from(f32::from(p.x)), f64::from(f32::from(p.y)), f64::from(f32::from(p.z))))
            .collect(),
        Some(v) => return Err(err(format!("points is {}, not point3f[]", describe(&v)))),
    };
    let (widths_name, widths) = match value(prim, "primvars:widths", err)? {
        Some(v) => ("primvars:widths", Some(v)),
        None => ("widths", value(prim, "widths", err)?),
    };
    let mut widths = widths.map(|v| floats(v, widths_name, err)).transpose()?;
    if let (Some(w), true) = (&mut widths, widths_name == "primvars:widths") {
        match value(prim, "primvars:widths:indices", err)? {
            None => {}
            Some(sdf::Value::IntVec(indices)) => {
                let expanded: Option<Vec<f32>> =
                    indices.iter().map(|&i| usize::try_from(i).ok().and_then(|i| w.get(i).copied())).collect();
                *w = expanded.ok_or_else(|| {
                    err(format!("primvars:widths:indices: an index is outside the {} widths", w.len()))
                })?;
            }
            Some(v) => return Err(err(format!("primvars:widths:indices is {}, not int[]", describe(&v)))),
        }
    }
    let interpolation = match prim.attribute(widths_name).get_metadata::<sdf::Value>("interpolation") {
        Ok(Some(sdf::Value::Token(t))) => t.as_str().to_string(),
        Ok(Some(sdf::Value::String(s))) => s,
        _ => "vertex".to_string(),
    };
    let widths = match (&widths, interpolation.as_str()) {
        (None, _) => Widths::None,
        (Some(w), "constant") if w.len() == 1 => Widths::Constant(w[0]),
        (Some(w), "constant") => return Err(err(format!("{widths_name}: {} values, constant needs 1", w.len()))),
        (Some(w), "uniform") => Widths::Uniform(w),
        (Some(w), "vertex" | "faceVarying") => Widths::Vertex(w),
        (Some(w), "varying") => Widths::Varying(w),
        (Some(_), other) => return Err(err(format!("{widths_name}: unknown interpolation `{other}`"))),
    };
    let world = up_rotation * world_transform(prim, err)?;
    let scale = DMat3::from_mat4(world).determinant().abs().cbrt();
    let points: Vec<Vec3> = points.iter().map(|&p| world.transform_point3(p).as_vec3()).collect();
    let batch = Batch { counts: &counts, points: &points, kind, wrap, widths, width_scale: scale as f32 };
    curves::emit(&batch, out, err)
}

/// Checks that every `xformOpOrder` entry is `!resetXformStack!` or an
/// attribute name (`!invert!` allowed before it): openusd 0.6.0 builds a path
/// from each entry, and on some malformed names (a fuzzed file's
/// `xformOp:tran84020585, -0.87...`) its walk up that path never ends.
fn check_op_names(x: &AnyXformable) -> anyhow::Result<()> {
    for name in x.xform_op_order()?.unwrap_or_default() {
        if name == "!resetXformStack!" {
            continue;
        }
        let attribute = name.strip_prefix("!invert!").unwrap_or(&name);
        if !attribute.split(':').all(sdf::Path::is_valid_identifier) {
            let shown: String = name.chars().take(40).collect();
            let more = if shown.len() < name.len() { "…" } else { "" };
            anyhow::bail!("xformOpOrder entry `{}{more}` is not an attribute name", shown.escape_debug());
        }
    }
    Ok(())
}

/// The prim's local-to-world transform (column vectors), at the earliest time.
fn world_transform(prim: &usd::Prim, err: &dyn Fn(String) -> ImportError) -> Result<DMat4, ImportError> {
    let fail = |e: anyhow::Error| err(format!("transform: {e:#}"));
    let mut world = DMat4::IDENTITY;
    let mut at = Some(prim.clone());
    while let Some(p) = at {
        if p.path().as_str() == "/" {
            break;
        }
        let x = AnyXformable(p.clone());
        check_op_names(&x).map_err(|e| err(format!("transform: {e}")))?;
        // openusd's matrices are row-major for row vectors: their rows are glam's columns.
        let local = DMat4::from_cols_array(&x.local_to_parent_transform(TimeCode::EARLIEST).map_err(fail)?.0);
        world = local * world;
        if x.resets_xform_stack().map_err(fail)? {
            break;
        }
        at = p.path().parent().map(|parent| p.stage().prim(parent));
    }
    if !world.is_finite() {
        return Err(err("the transform is not finite".into()));
    }
    Ok(world)
}
