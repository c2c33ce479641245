//! Alembic curves from Ogawa archives (`.abc`): every `AbcGeom_Curve_v2` object.
//!
//! Input: the archive's bytes (memory-mapped). Ogawa is a tree of *groups* (a
//! `u64` child count and that many `u64` children) and *data* (a `u64` size and
//! the bytes); a child with bit 63 set is data, else a group; the 16-byte file
//! header is `Ogawa`, `0xff` (frozen: the writer finished), a `u16` version and
//! the root group's offset. On it Alembic lays out: root group = [version,
//! file version, root object, archive metadata, time samplings, indexed
//! metadata]; an object group = [its properties (a compound), its children's
//! groups…, the children's headers]; a compound group = [its properties'
//! groups…, their headers]; a property's sample is data of a 16-byte digest and
//! the values (an array sample is followed by a data child of its dimensions).
//!
//! Read, per curve object (its header's `schema=AbcGeom_Curve_v2`), in the
//! archive's depth-first order, from the **first sample** of each property of its
//! `.geom` compound:
//! - `P` (`float32[3]`) and `nVertices` (`int32`): the curves;
//! - `curveBasisAndType` (4 bytes: type, wrap, basis, step): `linear`; `cubic`
//!   with basis `bezier`, `bspline` or `catmullrom`; `variableOrder` when every
//!   `.orders` entry is 2 (linear) or 4 (cubic); wrap `periodic` closes the curve,
//!   as for USD (see [`super::curves`], which tessellates cubic curves exactly as
//!   pbrt curves are);
//! - `width` (`float32`, plain or indexed `.vals`/`.indices`): **diameters**,
//!   radius = width / 2, by the `geoScope` of its metadata (`con`, `uni`, `vtx`,
//!   `var`; `fvr` as `vtx`); without one, 1 value is constant, one per point
//!   vertex, one per curve uniform.
//!
//! Ignored: `Xform` objects (points stay in the curve object's space, as for
//! pbrt), `.knots` (NURBS knots are taken as uniform), `uv`, `N`, `.velocities`,
//! `w`, arbitrary geometry parameters, later samples and the time samplings,
//! every other schema.
//!
//! Why a reader of our own rather than the `ogawa-rs` crate (0.4.0): it allocates
//! buffers of sizes read from the file before checking them against its length,
//! and panics on malformed input (`todo!`, `assert!`, `unwrap`, unsigned
//! underflow), which an importer must not do. Here every offset, count and size is
//! checked against the file length before anything is read or allocated; the
//! tree is read at most [`MAX_DEPTH`] levels deep and visits at most one group
//! per 8 bytes of file, so a cyclic or self-referencing file ends in an error,
//! not a hang or a stack overflow. Errors name the file, the byte offset and the
//! object path.
//!
//! Cost: one pass over the tree; memory is one curve object's arrays.

use super::binary::{self, Bytes};
use super::cubic::{Basis, Wrap};
use super::curves::{self, Batch, Kind, Widths};
use super::{Emitter, ImportError};
use std::cell::Cell;

/// The first bytes of an Ogawa archive.
pub const MAGIC: &[u8] = b"Ogawa";
/// The deepest nesting of objects and compound properties read.
pub const MAX_DEPTH: usize = 64;
const DATA: u64 = 1 << 63;

/// The archive: its bytes, the indexed metadata, and a budget of groups.
struct Archive<'a> {
    file: Bytes<'a>,
    metadata: Vec<String>,
    groups_left: Cell<u64>,
}

/// A group: its offset and its children (raw `u64`s, length checked).
#[derive(Clone, Copy)]
struct Group<'a> {
    at: u64,
    children: &'a [u8],
}

impl Group<'_> {
    fn len(&self) -> usize {
        self.children.len() / 8
    }
    fn child(&self, i: usize) -> u64 {
        u64::from_le_bytes(self.children[8 * i..8 * i + 8].try_into().expect("8 bytes"))
    }
    /// The byte offset of child `i`'s entry, for errors.
    fn entry(&self, i: usize) -> u64 {
        self.at + 8 + 8 * i as u64
    }
}

/// A property of a compound, from its header.
struct Property {
    name: String,
    /// 0 compound, 1 scalar, 2 array.
    kind: u32,
    pod: u32,
    extent: u32,
    samples: u32,
    metadata: String,
    /// The group of its samples (or, for a compound, its own group).
    child: u64,
    /// Where its header starts, for errors.
    at: u64,
}

const POD_NAMES: [&str; 14] = [
    "bool", "uint8", "int8", "uint16", "int16", "uint32", "int32", "uint64", "int64", "float16", "float32", "float64",
    "string", "wstring",
];
const POD_SIZES: [u64; 12] = [1, 1, 1, 2, 2, 4, 4, 8, 8, 2, 4, 8];
const U8: u32 = 1;
const I32: u32 = 6;
const U32: u32 = 5;
const F32: u32 = 10;

/// A bounds-checked reader over one data block.
struct Cursor<'a> {
    bytes: &'a [u8],
    base: u64,
    pos: usize,
}

impl<'a> Cursor<'a> {
    fn take(&mut self, n: u64, what: &str, arc: &Archive<'_>, path: &str) -> Result<&'a [u8], ImportError> {
        let end = (self.pos as u64).checked_add(n).filter(|&e| e <= self.bytes.len() as u64);
        let Some(end) = end else {
            let at = self.base + self.pos as u64;
            return Err(arc.invalid(
                at,
                path,
                format!("{what}: {n} bytes run past the end of a {}-byte block", self.bytes.len()),
            ));
        };
        let s = &self.bytes[self.pos..end as usize];
        self.pos = end as usize;
        Ok(s)
    }
    fn uint(&mut self, size: u64, what: &str, arc: &Archive<'_>, path: &str) -> Result<u32, ImportError> {
        let b = self.take(size, what, arc, path)?;
        Ok(b.iter().rev().fold(0u32, |v, &x| (v << 8) | u32::from(x)))
    }
    fn text(&mut self, n: u64, what: &str, arc: &Archive<'_>, path: &str) -> Result<String, ImportError> {
        let at = self.base + self.pos as u64;
        let b = self.take(n, what, arc, path)?;
        String::from_utf8(b.to_vec()).map_err(|_| arc.invalid(at, path, format!("{what} is not UTF-8")))
    }
    fn done(&self) -> bool {
        self.pos == self.bytes.len()
    }
}

impl<'a> Archive<'a> {
    fn invalid(&self, at: u64, path: &str, what: impl std::fmt::Display) -> ImportError {
        self.file.invalid(at, format!("{path}: {what}"))
    }

    /// The group a child entry points to; `entry` is the entry's own offset.
    fn group(&self, child: u64, entry: u64, path: &str) -> Result<Group<'a>, ImportError> {
        if child & DATA != 0 {
            return Err(self.invalid(entry, path, "expected a group, found data"));
        }
        if child == 0 {
            return Ok(Group { at: 0, children: &[] });
        }
        let left = self.groups_left.get();
        if left == 0 {
            return Err(self.invalid(child, path, "the archive's groups refer to each other in a loop"));
        }
        self.groups_left.set(left - 1);
        let count = self.file.u64(child, "a group's child count")?;
        let children = self.file.slice(child + 8, count, 8, "a group's children")?;
        Ok(Group { at: child, children })
    }

    /// The bytes of a data child, and their offset.
    fn data(&self, child: u64, entry: u64, path: &str) -> Result<(u64, &'a [u8]), ImportError> {
        if child & DATA == 0 {
            return Err(self.invalid(entry, path, "expected data, found a group"));
        }
        let at = child & !DATA;
        if at == 0 {
            return Ok((entry, &[]));
        }
        let size = self.file.u64(at, "a data block's size")?;
        Ok((at + 8, self.file.slice(at + 8, size, 1, "a data block")?))
    }

    /// The `index`-th child of `group`, which must exist.
    fn child(&self, group: &Group<'_>, index: usize, path: &str) -> Result<u64, ImportError> {
        if index >= group.len() {
            return Err(self.invalid(
                group.at,
                path,
                format!("the group has {} children, child {index} is missing", group.len()),
            ));
        }
        Ok(group.child(index))
    }

    /// The metadata of header index `index` (0xff: inline, read by the caller).
    fn indexed(&self, index: usize, at: u64, path: &str) -> Result<String, ImportError> {
        self.metadata.get(index).cloned().ok_or_else(|| {
            self.invalid(at, path, format!("metadata index {index}, but the archive has {}", self.metadata.len()))
        })
    }

    /// The headers of the children of an object group: (name, metadata).
    fn object_headers(&self, group: &Group<'_>, path: &str) -> Result<Vec<(String, String)>, ImportError> {
        let last = group.len() - 1;
        let (at, bytes) = self.data(group.child(last), group.entry(last), path)?;
        if bytes.is_empty() {
            return Ok(Vec::new());
        }
        // The headers end with two 16-byte digests.
        let Some(n) = bytes.len().checked_sub(32) else {
            return Err(self.invalid(
                at,
                path,
                format!("the object headers are {} bytes, less than their 32-byte digests", bytes.len()),
            ));
        };
        let mut c = Cursor { bytes: &bytes[..n], base: at, pos: 0 };
        let mut out = Vec::new();
        while !c.done() {
            let size = c.uint(4, "an object name's length", self, path)?;
            let name = c.text(u64::from(size), "an object name", self, path)?;
            let index_at = c.base + c.pos as u64;
            let index = c.uint(1, "an object's metadata index", self, path)? as usize;
            let metadata = if index == 0xff {
                let size = c.uint(4, "an object's metadata length", self, path)?;
                c.text(u64::from(size), "an object's metadata", self, path)?
            } else {
                self.indexed(index, index_at, path)?
            };
            out.push((name, metadata));
        }
        Ok(out)
    }

    /// The properties of a compound group.
    fn properties(&self, group: &Group<'_>, path: &str) -> Result<Vec<Property>, ImportError> {
        if group.len() == 0 {
            return Ok(Vec::new());
        }
        let last = group.len() - 1;
        let (at, bytes) = self.data(group.child(last), group.entry(last), path)?;
        let mut c = Cursor { bytes, base: at, pos: 0 };
        let mut out: Vec<Property> = Vec::new();
        while !c.done() {
            let header_at = c.base + c.pos as u64;
            let info = c.uint(4, "a property header", self, path)?;
            let kind = (info & 3).min(2);
            let hint = [1u64, 2, 4]
                .get(((info >> 2) & 3) as usize)
                .copied()
                .ok_or_else(|| self.invalid(header_at, path, "a property header's size hint is 3 (0, 1 or 2)"))?;
            let (mut pod, mut extent, mut samples) = (0, 0, 0);
            if kind != 0 {
                pod = (info >> 4) & 0xf;
                extent = (info >> 12) & 0xff;
                samples = c.uint(hint, "a property's sample count", self, path)?;
                if info & 0x200 != 0 {
                    c.uint(hint, "a property's first changed sample", self, path)?;
                    c.uint(hint, "a property's last changed sample", self, path)?;
                }
                if info & 0x100 != 0 {
                    c.uint(hint, "a property's time sampling", self, path)?;
                }
            }
            let size = c.uint(hint, "a property name's length", self, path)?;
            let name = c.text(u64::from(size), "a property name", self, path)?;
            let index = ((info >> 20) & 0xff) as usize;
            let metadata = if index == 0xff {
                let size = c.uint(hint, "a property's metadata length", self, path)?;
                c.text(u64::from(size), "a property's metadata", self, path)?
            } else {
                self.indexed(index, header_at, path)?
            };
            let child = out.len();
            if child >= last {
                return Err(self.invalid(
                    header_at,
                    path,
                    format!("more property headers than the group's {last} properties"),
                ));
            }
            out.push(Property {
                name,
                kind,
                pod,
                extent,
                samples,
                metadata,
                child: group.child(child),
                at: group.entry(child),
            });
        }
        Ok(out)
    }

    /// The values of the first sample of a scalar or array property (after the
    /// 16-byte digest), checked to be `pod` with `extent`; and their offset.
    fn first_sample(&self, p: &Property, pod: u32, extent: u32, path: &str) -> Result<(u64, &'a [u8]), ImportError> {
        let what = |s: &str| format!("{}: {s}", p.name);
        if p.kind == 0 {
            return Err(self.invalid(p.at, path, what("is a compound, not values")));
        }
        if p.pod != pod || (extent != 0 && p.extent != extent) {
            let name = POD_NAMES.get(p.pod as usize).copied().unwrap_or("unknown");
            let want = POD_NAMES[pod as usize];
            return Err(self.invalid(p.at, path, what(&format!("is {name}[{}], expected {want}[{extent}]", p.extent))));
        }
        if p.samples == 0 {
            return Err(self.invalid(p.at, path, what("has no samples")));
        }
        let group = self.group(p.child, p.at, path)?;
        let (at, bytes) = self.data(self.child(&group, 0, path)?, group.entry(0), path)?;
        if bytes.is_empty() {
            return Ok((at, bytes));
        }
        let Some(values) = bytes.get(16..) else {
            return Err(self.invalid(
                at,
                path,
                what(&format!("a {}-byte sample is shorter than its digest", bytes.len())),
            ));
        };
        let item = POD_SIZES[pod as usize] * u64::from(p.extent.max(1));
        if !(values.len() as u64).is_multiple_of(item) {
            return Err(self.invalid(
                at,
                path,
                what(&format!("{} bytes are not whole {item}-byte items", values.len())),
            ));
        }
        Ok((at + 16, values))
    }

    /// Visits an object and its children, reading the curve objects.
    fn object(
        &self,
        group: &Group<'_>,
        path: &str,
        metadata: &str,
        depth: usize,
        out: &mut Emitter<'_, '_>,
    ) -> Result<(), ImportError> {
        if depth > MAX_DEPTH {
            return Err(self.invalid(group.at, path, format!("objects nest more than {MAX_DEPTH} deep")));
        }
        if group.len() == 0 {
            return Ok(());
        }
        let last = group.len() - 1;
        let children = if group.child(last) & DATA != 0 { self.object_headers(group, path)? } else { Vec::new() };
        if !children.is_empty() && children.len() + 1 > last {
            return Err(self.invalid(
                group.at,
                path,
                format!("{} child headers but {} child groups", children.len(), last.saturating_sub(1)),
            ));
        }
        if meta(metadata, "schema").is_some_and(|s| s.starts_with("AbcGeom_Curve_v")) {
            let props = self.group(group.child(0), group.entry(0), path)?;
            let geom = self.properties(&props, path)?.into_iter().find(|p| p.name == ".geom" && p.kind == 0);
            let Some(geom) = geom else {
                return Err(self.invalid(props.at, path, "a curve object without a `.geom` compound"));
            };
            let geom_group = self.group(geom.child, geom.at, path)?;
            self.curves(&geom_group, path, out)?;
        }
        for (i, (name, metadata)) in children.iter().enumerate() {
            let child_path = if path == "/" { format!("/{name}") } else { format!("{path}/{name}") };
            let g = self.group(group.child(i + 1), group.entry(i + 1), &child_path)?;
            self.object(&g, &child_path, metadata, depth + 1, out)?;
        }
        Ok(())
    }

    /// Reads one curve object's `.geom` compound.
    fn curves(&self, geom: &Group<'_>, path: &str, out: &mut Emitter<'_, '_>) -> Result<(), ImportError> {
        let props = self.properties(geom, path)?;
        let find = |name: &str| props.iter().find(|p| p.name == name);
        let need =
            |name: &str| find(name).ok_or_else(|| self.invalid(geom.at, path, format!("the curve has no `{name}`")));
        let (p_at, p) = self.first_sample(need("P")?, F32, 3, path)?;
        let mut points = Vec::new();
        binary::read_points(&self.file, p, p_at, 0, p.len() / 12, 3, &mut points)?;
        let (_, n) = self.first_sample(need("nVertices")?, I32, 1, path)?;
        let counts: Vec<i64> =
            n.chunks_exact(4).map(|b| i64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]]))).collect();
        let (bt_at, bt) = self.first_sample(need("curveBasisAndType")?, U8, 4, path)?;
        let [ty, wrap, basis, ..] = *bt else {
            return Err(self.invalid(bt_at, path, "curveBasisAndType has no value"));
        };
        let unsupported = |what: String| {
            ImportError::unsupported(self.file.path, crate::Place::Byte(bt_at), format!("{path}: {what}"))
        };
        let cubic = |basis: u8| match basis {
            1 => Ok(Basis::Bezier),
            2 => Ok(Basis::Bspline),
            3 => Ok(Basis::CatmullRom),
            b => {
                Err(unsupported(format!("cubic basis {b} ({}; bezier, bspline or catmullrom are read)", basis_name(b))))
            }
        };
        let kind = match ty {
            0 => Kind::Cubic(cubic(basis)?),
            1 => Kind::Linear,
            2 => {
                let orders = match find(".orders") {
                    Some(o) => self.first_sample(o, U8, 1, path)?.1,
                    None => &[][..],
                };
                match (orders.first(), orders.iter().all(|&o| Some(&o) == orders.first())) {
                    (Some(2), true) => Kind::Linear,
                    (Some(4), true) => Kind::Cubic(cubic(if basis == 0 { 2 } else { basis })?),
                    _ => return Err(unsupported("variable-order curves other than all order 2 or all order 4".into())),
                }
            }
            t => {
                return Err(self.invalid(bt_at, path, format!("curve type {t} (0 cubic, 1 linear, 2 variable order)")));
            }
        };
        let wrap = match wrap {
            0 => Wrap::Nonperiodic,
            1 => Wrap::Periodic,
            w => return Err(self.invalid(bt_at + 1, path, format!("curve wrap {w} (0 nonperiodic, 1 periodic)"))),
        };
        let width_values = match find("width") {
            None => None,
            Some(w) => Some((self.widths(w, path)?, meta(&w.metadata, "geoScope").map(str::to_string))),
        };
        let widths = match &width_values {
            None => Widths::None,
            Some((v, scope)) => match scope.as_deref() {
                Some("con") if v.len() == 1 => Widths::Constant(v[0]),
                Some("uni") => Widths::Uniform(v),
                Some("var") => Widths::Varying(v),
                Some("vtx" | "fvr") => Widths::Vertex(v),
                _ if v.len() == 1 => Widths::Constant(v[0]),
                _ if v.len() == points.len() => Widths::Vertex(v),
                _ => Widths::Uniform(v),
            },
        };
        let err = |what: String| self.invalid(geom.at, path, what);
        let batch = Batch { counts: &counts, points: &points, kind, wrap, widths, width_scale: 1.0 };
        curves::emit(&batch, out, &err)
    }

    /// The width values: a float array, or an indexed compound of `.vals` and `.indices`.
    fn widths(&self, w: &Property, path: &str) -> Result<Vec<f32>, ImportError> {
        let floats = |p: &Property| -> Result<Vec<f32>, ImportError> {
            let (_, v) = self.first_sample(p, F32, 1, path)?;
            Ok((0..v.len() / 4).map(|i| binary::f32_at(v, i)).collect())
        };
        if w.kind != 0 {
            return floats(w);
        }
        let group = self.group(w.child, w.at, path)?;
        let props = self.properties(&group, path)?;
        let vals = props.iter().find(|p| p.name == ".vals");
        let vals =
            floats(vals.ok_or_else(|| self.invalid(group.at, path, "width: an indexed width without `.vals`"))?)?;
        let Some(indices) = props.iter().find(|p| p.name == ".indices") else {
            return Ok(vals);
        };
        let (at, idx) = self.first_sample(indices, U32, 1, path)?;
        (0..idx.len() / 4)
            .map(|i| {
                let k = u32::from_le_bytes(idx[4 * i..4 * i + 4].try_into().expect("4 bytes")) as usize;
                vals.get(k).copied().ok_or_else(|| {
                    self.invalid(
                        at + 4 * i as u64,
                        path,
                        format!("width: index {k} is outside the {} values", vals.len()),
                    )
                })
            })
            .collect()
    }
}

fn basis_name(b: u8) -> &'static str {
    ["none", "bezier", "bspline", "catmullrom", "hermite", "power"].get(b as usize).copied().unwrap_or("unknown")
}

/// The value of `key` in Alembic metadata text (`key=value;key=value`).
fn meta<'m>(metadata: &'m str, key: &str) -> Option<&'m str> {
    metadata.split(';').find_map(|kv| kv.split_once('=').filter(|(k, _)| *k == key).map(|(_, v)| v))
}

/// Reads every curve object of the Ogawa archive `file`.
pub(crate) fn read(file: &Bytes<'_>, out: &mut Emitter<'_, '_>) -> Result<(), ImportError> {
    if file.data.get(..5) != Some(MAGIC) {
        return Err(file.invalid(0, "not an Ogawa archive (no `Ogawa` magic); HDF5 Alembic files are not read"));
    }
    if file.slice(5, 1, 1, "the frozen flag")?[0] != 0xff {
        return Err(file.invalid(5, "the archive is not frozen: its writer did not finish it"));
    }
    let root = file.u64(8, "the root group's offset")?;
    let mut arc = Archive { file: *file, metadata: Vec::new(), groups_left: Cell::new(file.len() / 8 + 1) };
    let top = arc.group(root, 8, "/")?;
    if top.len() < 6 {
        return Err(arc.invalid(
            top.at,
            "/",
            format!("the root group has {} children; an Alembic archive has 6", top.len()),
        ));
    }
    // The indexed metadata: index 0 is empty, then `u8` length + text each.
    let (at, bytes) = arc.data(top.child(5), top.entry(5), "/")?;
    let mut c = Cursor { bytes, base: at, pos: 0 };
    let mut metadata = vec![String::new()];
    while !c.done() {
        let n = c.uint(1, "an indexed metadata length", &arc, "/")?;
        metadata.push(c.text(u64::from(n), "indexed metadata", &arc, "/")?);
    }
    arc.metadata = metadata;
    let object = arc.group(top.child(2), top.entry(2), "/")?;
    arc.object(&object, "/", "", 0, out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metadata_values_are_found_by_key() {
        let m = "interpretation=point;geoScope=vtx;schema=AbcGeom_Curve_v2";
        assert_eq!(meta(m, "geoScope"), Some("vtx"));
        assert_eq!(meta(m, "schema"), Some("AbcGeom_Curve_v2"));
        assert_eq!(meta(m, "scope"), None);
        assert_eq!(meta("", "schema"), None);
    }

    #[test]
    fn the_header_is_checked_before_anything_else() {
        let path = std::path::Path::new("t.abc");
        let mut sink = |_: &super::super::Strand| Ok(());
        let mut out = Emitter::new(&mut sink);
        for (bytes, want) in [
            (&b"Ogaw"[..], "byte 0"),
            (b"OgawaX\x01\x00", "not frozen"),
            (b"Ogawa\xff\x01\x00\x10\x00", "byte 8"),
            (b"Ogawa\xff\x01\x00\x00\x01\x00\x00\x00\x00\x00\x00", "run past the end"),
        ] {
            let e = read(&Bytes::new(path, bytes), &mut out).unwrap_err().to_string();
            assert!(e.contains("t.abc") && e.contains(want), "{e}");
        }
    }
}
