//! Export of a segment file as a USD text layer (`.usda`): one `BasisCurves` prim.
//!
//! Input: an open [`SegmentFile`]. Output: a usda layer that Pixar's USD reads:
//! `upAxis = "Y"`, `defaultPrim = "hair"` and, at `/hair`, a `BasisCurves` with
//! `type = "linear"`, `wrap = "nonperiodic"`, `curveVertexCounts` (the strands'
//! point counts), `points` (`point3f[]`, the dequantized points), `widths`
//! (`float[]`, **diameters** = 2 · radius, `interpolation = "vertex"`), `extent`
//! (the box of the points written) and, when the file has strand colours,
//! `primvars:displayColor` (`color3f[]`, `interpolation = "uniform"`).
//!
//! Floats are written with Rust's shortest round-trip formatting (`{:?}`, with
//! an exponent for very large or small values, which usda accepts), so USD and
//! our importer read back exactly the values written. Arrays are streamed chunk
//! by chunk, one pass over the chunks per array (memory is one decoded chunk), 8
//! values to a line.

use super::{TempFile, for_each_chunk};
use crate::cancel::CancelToken;
use crate::geom::Bounds;
use crate::ingest::format::{ChunkData, FormatError, SegmentFile};
use std::fmt::Debug;
use std::io::Write;

/// Values per line of an array.
const PER_LINE: usize = 8;

/// Writes comma-separated array items, `PER_LINE` to a line.
struct Items {
    n: u64,
}

impl Items {
    fn push(&mut self, w: &mut impl Write, item: std::fmt::Arguments<'_>) -> std::io::Result<()> {
        let sep = match (self.n, self.n.is_multiple_of(PER_LINE as u64)) {
            (0, _) => "\n        ",
            (_, true) => ",\n        ",
            _ => ", ",
        };
        self.n += 1;
        write!(w, "{sep}{item}")
    }
}

/// Writes one array attribute: `decl = [` items `]` (and `suffix`, e.g. metadata).
fn array(
    (file, cancel): (&SegmentFile, &CancelToken),
    tmp: &mut TempFile,
    decl: &str,
    suffix: &str,
    mut item: impl FnMut(
        &mut dyn FnMut(std::fmt::Arguments<'_>) -> std::io::Result<()>,
        &ChunkData<'_>,
    ) -> std::io::Result<()>,
) -> Result<(), FormatError> {
    write!(tmp.writer(), "    {decl} = [").map_err(|e| tmp.io(e))?;
    let mut items = Items { n: 0 };
    for_each_chunk(file, cancel, |_, chunk| {
        let w = tmp.writer();
        let mut push = |a: std::fmt::Arguments<'_>| items.push(w, a);
        item(&mut push, chunk).map_err(|e| tmp.io(e))
    })?;
    writeln!(tmp.writer(), "\n    ]{suffix}").map_err(|e| tmp.io(e))
}

fn vec3(v: [f32; 3]) -> impl Debug {
    struct V([f32; 3]);
    impl Debug for V {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            write!(f, "({:?}, {:?}, {:?})", self.0[0], self.0[1], self.0[2])
        }
    }
    V(v)
}

/// Writes `file` as usda to `tmp`.
pub(super) fn write(file: &SegmentFile, tmp: &mut TempFile, cancel: &CancelToken) -> Result<(), FormatError> {
    let h = file.header();
    let name = file.path().file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let doc = format!("hairblend export of {name}: {} strands, {} points", h.strand_count, h.point_count);
    let head = format!(
        "#usda 1.0\n(\n    defaultPrim = \"hair\"\n    doc = {doc:?}\n    upAxis = \"Y\"\n)\n\n\
         def BasisCurves \"hair\"\n{{\n    uniform token type = \"linear\"\n    uniform token wrap = \"nonperiodic\"\n"
    );
    tmp.writer().write_all(head.as_bytes()).map_err(|e| tmp.io(e))?;
    array((file, cancel), tmp, "int[] curveVertexCounts", "", |push, chunk| {
        chunk.strands().try_for_each(|s| push(format_args!("{}", s.count)))
    })?;
    let mut extent = Bounds::EMPTY;
    array((file, cancel), tmp, "point3f[] points", "", |push, chunk| {
        (0..chunk.point_count()).try_for_each(|i| {
            let p = chunk.point(i);
            extent.extend(p);
            push(format_args!("{:?}", vec3(p.to_array())))
        })
    })?;
    array((file, cancel), tmp, "float[] widths", " (\n        interpolation = \"vertex\"\n    )", |push, chunk| {
        (0..chunk.point_count()).try_for_each(|i| push(format_args!("{:?}", 2.0 * chunk.radius(i))))
    })?;
    if h.flags & crate::ingest::format::layout::FLAG_COLOUR_PER_STRAND != 0 {
        let suffix = " (\n        interpolation = \"uniform\"\n    )";
        array((file, cancel), tmp, "color3f[] primvars:displayColor", suffix, |push, chunk| {
            chunk
                .strands()
                .try_for_each(|s| push(format_args!("{:?}", vec3(chunk.colour(s.index).unwrap_or(h.default_colour)))))
        })?;
    }
    let tail = if h.point_count == 0 {
        "}\n".to_string()
    } else {
        let (a, b) = (extent.min.to_array(), extent.max.to_array());
        format!("    float3[] extent = [{:?}, {:?}]\n}}\n", vec3(a), vec3(b))
    };
    tmp.writer().write_all(tail.as_bytes()).map_err(|e| tmp.io(e))
}
