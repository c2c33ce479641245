//! Wavefront OBJ polylines.
//!
//! Input: `v x y z [w]` vertex statements and `l i j k …` line statements, indices
//! 1-based or negative (relative to the vertices defined so far); `i/t` index pairs
//! keep the vertex part. Every other statement (`vt`, `vn`, `f`, `o`, `g`, `usemtl`,
//! comments, …) is ignored, except that faces without any `l` make the file a mesh:
//! an error naming the first face, rather than zero strands. Indices must refer to
//! vertices defined before the `l` that uses them, so a strand can be emitted as
//! soon as it is read. `#`
//! starts a comment anywhere on a line.
//!
//! Output: one strand per `l` statement, no radius, no colour. An `l` that starts
//! at the vertex the previous `l` ended at continues the same strand: exporters such
//! as Blender write a curve as one `l a b` per edge, and joining them recovers the
//! strand. Our own exporter writes each strand as one `l` with fresh vertices, so
//! it is never joined by accident.
//!
//! Cost: the vertex list stays in memory (12 bytes per vertex) because an index
//! may refer to any earlier vertex; one strand besides.

use super::text::{self, Lines};
use super::{Emitter, ImportError, MAX_STRAND_POINTS, Strand};
use crate::ingest::mesh::obj_index;
use glam::Vec3;

/// The most vertices kept (12 bytes each: 3 GiB), so a runaway file errors out
/// instead of exhausting memory.
const MAX_VERTICES: usize = 1 << 28;

struct State {
    vertices: Vec<Vec3>,
    strand: Strand,
    /// The vertex index (0-based) the current strand ends at.
    last: Option<usize>,
}

pub(crate) fn read(lines: &mut Lines<'_>, out: &mut Emitter<'_, '_>) -> Result<(), ImportError> {
    let mut st = State { vertices: Vec::new(), strand: Strand::default(), last: None };
    // A mesh instead of hair: the error for its first face, returned if no `l` follows.
    let (mut mesh, mut polylines) = (None, false);
    while lines.next_line()? {
        // `#` starts a comment, also after a statement.
        let line = lines.text().split('#').next().unwrap_or("");
        let mut f = line.split_ascii_whitespace();
        match f.next() {
            Some("v") => {
                let mut v = [0.0f32; 4];
                let n = text::numbers(f, "vertex", &mut v).map_err(|e| lines.invalid(e))?;
                if n < 3 {
                    return Err(lines.invalid(format!("a vertex needs 3 coordinates, found {n}")));
                }
                if st.vertices.len() == MAX_VERTICES {
                    return Err(lines.invalid(format!("more than {MAX_VERTICES} vertices")));
                }
                st.vertices.push(Vec3::new(v[0], v[1], v[2]));
            }
            Some("l") => {
                let indices: Vec<&str> = f.collect();
                read_line(lines, &indices, &mut st, out)?;
                polylines = true;
            }
            Some("f") if mesh.is_none() => {
                mesh = Some(lines.unsupported(
                    "a face (`f`), and no polyline (`l`) in the file: this OBJ is a mesh; hair is polylines",
                ));
            }
            _ => {}
        }
    }
    match mesh {
        Some(e) if !polylines => Err(e),
        _ => emit_nonempty(&st.strand, out),
    }
}

/// Emits the strand being built, unless there is none yet: an empty strand is
/// "no strand", not a dropped one (a 1-point `l` still counts as dropped).
fn emit_nonempty(strand: &Strand, out: &mut Emitter<'_, '_>) -> Result<(), ImportError> {
    if strand.points.is_empty() { Ok(()) } else { out.emit(strand) }
}

/// Adds one `l` statement to the current strand, or starts a new one.
fn read_line(
    lines: &Lines<'_>,
    indices: &[&str],
    st: &mut State,
    out: &mut Emitter<'_, '_>,
) -> Result<(), ImportError> {
    let mut resolved = Vec::with_capacity(indices.len());
    for token in indices {
        resolved.push(obj_index(token, st.vertices.len()).map_err(|e| lines.invalid(e.to_string()))?);
    }
    let Some(&first) = resolved.first() else {
        return Err(lines.invalid("`l` without vertex indices"));
    };
    let continues = st.last == Some(first) && !st.strand.points.is_empty();
    if !continues {
        emit_nonempty(&st.strand, out)?;
        st.strand.clear();
    }
    let skip = usize::from(continues);
    if st.strand.points.len() + resolved.len() > MAX_STRAND_POINTS as usize {
        return Err(lines.invalid(format!("a strand longer than {MAX_STRAND_POINTS} points")));
    }
    st.strand.points.extend(resolved[skip..].iter().map(|&i| st.vertices[i]));
    st.last = resolved.last().copied();
    Ok(())
}

#[cfg(test)]
mod tests {
    use crate::ingest::import::{HairFormat, ImportError, Strand, import_bytes};
    use crate::ingest::mesh::obj_index as resolve;
    use std::path::Path;

    fn parse(text: &str) -> Result<Vec<Vec<[f32; 3]>>, ImportError> {
        let mut got = Vec::new();
        import_bytes(Path::new("t.obj"), text.as_bytes(), HairFormat::Obj, &mut |s: &Strand| {
            got.push(s.points.iter().map(glam::Vec3::to_array).collect());
            Ok(())
        })?;
        Ok(got)
    }

    #[test]
    fn only_short_strands_count_as_dropped() {
        let count = |text: &str| {
            let r = import_bytes(Path::new("t.obj"), text.as_bytes(), HairFormat::Obj, &mut |_: &Strand| Ok(()));
            let r = r.unwrap();
            (r.strands, r.dropped_strands)
        };
        assert_eq!(count("v 0 0 0\nv 0 1 0\nl 1 2\n"), (1, 0));
        assert_eq!(count("v 0 0 0\nv 0 1 0\nl 2\nl 1 2\n"), (1, 1));
        assert_eq!(count("v 0 0 0\n"), (0, 0));
    }

    #[test]
    fn a_mesh_without_polylines_is_an_error_naming_its_first_face() {
        let e = parse("v 0 0 0\nv 1 0 0\nv 0 1 0\n# a triangle\nf 1 2 3\nf 3 2 1\n").unwrap_err().to_string();
        assert!(e.contains("line 5") && e.contains("mesh") && e.contains("polyline"), "{e}");
        // Faces beside polylines are ignored (a hair export with its scalp).
        assert_eq!(parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nl 1 2\n").unwrap().len(), 1);
    }

    #[test]
    fn positive_and_negative_indices() {
        let got =
            parse("# hair\nv 0 0 0\nv 0 1 0 # root\nv 0 2 0\nl 1 2 3 # strand\nv 5 0 0\nv 5 1 0\nl -2 -1\nf 1 2 3\n")
                .unwrap();
        assert_eq!(got.len(), 2);
        assert_eq!(got[0].len(), 3);
        assert_eq!(got[1], vec![[5.0, 0.0, 0.0], [5.0, 1.0, 0.0]]);
    }

    #[test]
    fn edge_per_line_exports_are_joined() {
        let got = parse("v 0 0 0\nv 0 1 0\nv 0 2 0\nv 1 0 0\nv 1 1 0\nl 1 2\nl 2 3\nl 4/1 5/2\n").unwrap();
        assert_eq!(got.iter().map(std::vec::Vec::len).collect::<Vec<_>>(), vec![3, 2]);
    }

    #[test]
    fn bad_indices_are_errors_naming_the_line() {
        let e = parse("v 0 0 0\nv 1 1 1\nl 1 3\n").unwrap_err().to_string();
        assert!(e.contains("t.obj") && e.contains("line 3"), "{e}");
        assert!(resolve("0", 5).is_err());
        assert!(resolve("-6", 5).is_err());
        assert_eq!(resolve("-5", 5), Ok(0));
        assert!(parse("v 0 0 inf\n").is_err());
    }
}
