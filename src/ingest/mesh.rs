//! Triangle meshes for the scene's objects: spheres, planes and OBJ files.
//!
//! Input: an object description. Output: a [`Mesh`] in object space with one
//! normal per vertex. Every object is drawn as triangles by one rasterizer (camera
//! view and shadow views alike); the rejected alternative, ray casting analytic
//! spheres and planes, would need a second visibility path for meshes.

use crate::error::Place;
use glam::Vec3;
use std::io::BufRead;
use std::path::{Path, PathBuf};

/// An indexed triangle mesh.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
}

/// An error reading an OBJ mesh.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    #[error(transparent)]
    Io(#[from] crate::error::IoError),
    #[error("{}: {place}: {what}", path.display())]
    Invalid { path: PathBuf, place: Place, what: String },
}

/// Most triangles an OBJ mesh may have (bounds memory for hostile files).
const MAX_OBJ_TRIANGLES: usize = 50_000_000;

impl Mesh {
    /// A UV sphere of `radius` around the origin with smooth normals.
    pub fn sphere(radius: f32, rings: u32) -> Mesh {
        let rings = rings.max(3);
        let segments = rings * 2;
        let mut mesh = Mesh::default();
        for i in 0..=rings {
            let theta = std::f32::consts::PI * i as f32 / rings as f32;
            for j in 0..=segments {
                let phi = std::f32::consts::TAU * j as f32 / segments as f32;
                let n = Vec3::new(theta.sin() * phi.cos(), theta.cos(), theta.sin() * phi.sin());
                mesh.positions.push(n * radius);
                mesh.normals.push(n);
            }
        }
        let row = segments + 1;
        for i in 0..rings {
            for j in 0..segments {
                let a = i * row + j;
                let b = a + row;
                if i > 0 {
                    mesh.triangles.push([a, a + 1, b]);
                }
                if i + 1 < rings {
                    mesh.triangles.push([a + 1, b + 1, b]);
                }
            }
        }
        mesh
    }

    /// A square of side `size` through `point` facing `normal`.
    pub fn plane(point: Vec3, normal: Vec3, size: f32) -> Mesh {
        let n = normal.normalize_or(Vec3::Y);
        let a = n.any_orthonormal_vector();
        let b = n.cross(a);
        let h = size * 0.5;
        let positions = vec![point + (a + b) * h, point + (a - b) * h, point + (-a - b) * h, point + (-a + b) * h];
        Mesh { positions, normals: vec![n; 4], triangles: vec![[0, 1, 2], [0, 2, 3]] }
    }

    /// Reads the triangles of an OBJ file (`v`, `vn`, `f`; polygons are fanned;
    /// other statements are ignored). Vertex normals are averaged face normals,
    /// weighted by area, when the file gives none.
    pub fn load_obj(path: &Path) -> Result<Mesh, MeshError> {
        let file = crate::files::mmap::open_regular(path).map_err(crate::error::IoError::at(path))?;
        Mesh::read_obj(path, &mut std::io::BufReader::new(file))
    }

    /// Like [`load_obj`](Self::load_obj), from any reader; `path` names it in errors.
    pub fn read_obj(path: &Path, reader: &mut dyn BufRead) -> Result<Mesh, MeshError> {
        let mut mesh = Mesh::default();
        let mut line = Vec::new();
        let mut number = 0u64;
        loop {
            line.clear();
            number += 1;
            let n = std::io::Read::take(&mut *reader, 1 << 20)
                .read_until(b'\n', &mut line)
                .map_err(crate::error::IoError::at(path))?;
            if n == 0 {
                break;
            }
            let bad = |what: String| MeshError::Invalid { path: path.into(), place: Place::Line(number), what };
            let text = std::str::from_utf8(&line).map_err(|_| bad("not UTF-8 text".into()))?;
            let mut words = text.split_whitespace();
            match words.next() {
                Some("v") => {
                    mesh.positions.push(parse_vec3(&mut words).ok_or_else(|| bad("expected `v x y z`".into()))?);
                }
                Some("f") => {
                    let corners: Vec<u32> = words
                        .map(|w| obj_index(w, mesh.positions.len()).ok().map(|i| i as u32))
                        .collect::<Option<_>>()
                        .ok_or_else(|| {
                            bad(format!("face index out of range (have {} vertices)", mesh.positions.len()))
                        })?;
                    if corners.len() < 3 {
                        return Err(bad("a face needs at least three vertices".into()));
                    }
                    for k in 1..corners.len() - 1 {
                        mesh.triangles.push([corners[0], corners[k], corners[k + 1]]);
                    }
                    if mesh.triangles.len() > MAX_OBJ_TRIANGLES {
                        return Err(bad(format!("more than {MAX_OBJ_TRIANGLES} triangles")));
                    }
                }
                _ => {}
            }
        }
        mesh.normals = smooth_normals(&mesh.positions, &mesh.triangles);
        Ok(mesh)
    }
}

fn parse_vec3<'a>(words: &mut impl Iterator<Item = &'a str>) -> Option<Vec3> {
    let mut c = [0f32; 3];
    for v in &mut c {
        *v = words.next()?.parse().ok()?;
    }
    let p = Vec3::from(c);
    p.is_finite().then_some(p)
}

/// A bad OBJ vertex index.
#[derive(Debug, PartialEq, Eq, thiserror::Error)]
pub enum ObjIndexError {
    #[error("vertex index `{0}` is not an integer")]
    NotAnInteger(String),
    #[error("vertex index {index} does not refer to one of the {count} vertices defined so far")]
    OutOfRange { index: i64, count: usize },
}

/// The 0-based vertex of an OBJ index token (`7`, `-1` relative to the end, `7/3`,
/// `7/3/2`) given `count` vertices so far: the one copy, for meshes and for the
/// hair importer's `l` lines.
pub fn obj_index(token: &str, count: usize) -> Result<usize, ObjIndexError> {
    let number = token.split('/').next().unwrap_or(token);
    let index: i64 = number.parse().map_err(|_| ObjIndexError::NotAnInteger(token.to_string()))?;
    let resolved = if index > 0 { index - 1 } else { count as i64 + index };
    if index == 0 || resolved < 0 || resolved >= count as i64 {
        return Err(ObjIndexError::OutOfRange { index, count });
    }
    Ok(resolved as usize)
}

/// Area-weighted vertex normals (unit, or +Y for isolated vertices).
pub fn smooth_normals(positions: &[Vec3], triangles: &[[u32; 3]]) -> Vec<Vec3> {
    let mut normals = vec![Vec3::ZERO; positions.len()];
    for t in triangles {
        let [a, b, c] = t.map(|i| positions[i as usize]);
        let n = (b - a).cross(c - a);
        for &i in t {
            normals[i as usize] += n;
        }
    }
    normals.into_iter().map(|n| n.normalize_or(Vec3::Y)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sphere_vertices_lie_on_the_sphere_and_triangles_face_out() {
        let m = Mesh::sphere(2.0, 16);
        assert!(m.positions.iter().all(|p| (p.length() - 2.0).abs() < 1e-5));
        for t in &m.triangles {
            let [a, b, c] = t.map(|i| m.positions[i as usize]);
            let n = (b - a).cross(c - a);
            assert!(n.dot(a + b + c) > 0.0, "triangle {t:?} faces inward");
        }
    }

    #[test]
    fn obj_faces_fan_and_bad_indices_name_the_line() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("q.obj");
        std::fs::write(&p, "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2/1 3//1 -1\n").unwrap();
        let m = Mesh::load_obj(&p).unwrap();
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        assert!((m.normals[0] - Vec3::Z).length() < 1e-6);
        std::fs::write(&p, "v 0 0 0\nv 1 0 0\n\nf 1 2 9\n").unwrap();
        let e = Mesh::load_obj(&p).unwrap_err().to_string();
        assert!(e.contains("line 4"), "{e}");
    }
}
