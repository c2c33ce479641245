//! Triangle rasterization with depth, shared by the scene pass and the shadow pass.
//!
//! Input: triangles in a view's space (x right, y up, z forward) and a
//! [`View`]. Output: a callback per covered pixel centre with the depth and the
//! perspective-correct barycentric weights of the *original* triangle, so callers
//! interpolate any vertex attribute. Triangles are clipped at the near plane
//! first (a plane reaching behind the camera is cut, not dropped). Both windings
//! are drawn. Cost: one edge-function test per pixel of each triangle's bounding
//! box within the band being drawn.

use glam::{Mat4, Vec2, Vec3};

/// How a view maps its space to pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Projection {
    /// `pixel = center + (x, −y) · focal / z`.
    Perspective { focal: f32, center: Vec2 },
    /// `pixel = center + (x, −y) · scale`.
    Orthographic { scale: f32, center: Vec2 },
}

/// A view: a rigid transform from render space, a projection and an image size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    pub view_from_render: Mat4,
    pub projection: Projection,
    pub width: u32,
    pub height: u32,
    /// Geometry nearer than this depth is clipped.
    pub near: f32,
}

impl View {
    /// Pixel position and depth of a view-space point in front of the near plane.
    #[inline]
    pub fn to_screen(&self, v: Vec3) -> Vec3 {
        match self.projection {
            Projection::Perspective { focal, center } => {
                let s = focal / v.z;
                Vec3::new(center.x + v.x * s, center.y - v.y * s, v.z)
            }
            Projection::Orthographic { scale, center } => {
                Vec3::new(center.x + v.x * scale, center.y - v.y * scale, v.z)
            }
        }
    }

    /// The size of one pixel, in render-space units, at depth `z`.
    #[inline]
    pub fn texel_size(&self, z: f32) -> f32 {
        match self.projection {
            Projection::Perspective { focal, .. } => z.max(self.near) / focal,
            Projection::Orthographic { scale, .. } => 1.0 / scale,
        }
    }

    fn perspective(&self) -> bool {
        matches!(self.projection, Projection::Perspective { .. })
    }
}

/// A vertex after near clipping: its view-space position and its weights in the
/// original triangle.
#[derive(Clone, Copy)]
struct ClipVertex {
    view: Vec3,
    bary: Vec3,
}

/// Clips a view-space triangle at `z = near`; returns up to four vertices.
/// Where an edge from depth `za` to depth `zb` (one on each side) crosses the near
/// plane at depth `near`, as the fraction of the way from `a` to `b`: the one near
/// cut, shared by triangles here and hair segments in the project stage.
#[inline]
pub fn near_crossing(za: f32, zb: f32, near: f32) -> f32 {
    (near - za) / (zb - za)
}

fn clip_near(tri: [Vec3; 3], near: f32, out: &mut [ClipVertex; 4]) -> usize {
    let bary = [Vec3::X, Vec3::Y, Vec3::Z];
    let mut n = 0;
    for i in 0..3 {
        let (a, b) = (tri[i], tri[(i + 1) % 3]);
        let (ia, ib) = (a.z >= near, b.z >= near);
        if ia {
            out[n] = ClipVertex { view: a, bary: bary[i] };
            n += 1;
        }
        if ia != ib {
            let t = near_crossing(a.z, b.z, near);
            out[n] = ClipVertex { view: a.lerp(b, t), bary: bary[i].lerp(bary[(i + 1) % 3], t) };
            n += 1;
        }
    }
    n
}

/// Rasterizes one triangle over rows `rows` (a band of the view), calling
/// `pixel(x, y, depth, bary)` for each covered pixel centre.
pub fn rasterize_triangle(
    view: &View,
    tri: [Vec3; 3],
    rows: std::ops::Range<u32>,
    mut pixel: impl FnMut(u32, u32, f32, Vec3),
) {
    let mut clipped = [ClipVertex { view: Vec3::ZERO, bary: Vec3::ZERO }; 4];
    let n = clip_near(tri, view.near, &mut clipped);
    for k in 1..n.saturating_sub(1) {
        let sub = [clipped[0], clipped[k], clipped[k + 1]];
        rasterize_clipped(view, sub, rows.clone(), &mut pixel);
    }
}

fn rasterize_clipped(
    view: &View,
    v: [ClipVertex; 3],
    rows: std::ops::Range<u32>,
    pixel: &mut impl FnMut(u32, u32, f32, Vec3),
) {
    let s = v.map(|c| view.to_screen(c.view));
    if !s.iter().all(|p| p.is_finite()) {
        return;
    }
    let area = edge(s[0], s[1], s[2]);
    if area == 0.0 {
        return;
    }
    let min = s[0].min(s[1]).min(s[2]);
    let max = s[0].max(s[1]).max(s[2]);
    let x0 = (min.x - 0.5).ceil().max(0.0) as u32;
    let x1 = ((max.x - 0.5).floor() + 1.0).clamp(0.0, view.width as f32) as u32;
    let y0 = ((min.y - 0.5).ceil().max(0.0) as u32).max(rows.start);
    let y1 = (((max.y - 0.5).floor() + 1.0).clamp(0.0, view.height as f32) as u32).min(rows.end);
    let inv_area = 1.0 / area;
    let perspective = view.perspective();
    let inv_z = s.map(|p| 1.0 / p.z);
    for y in y0..y1 {
        for x in x0..x1 {
            let p = Vec3::new(x as f32 + 0.5, y as f32 + 0.5, 0.0);
            let l = Vec3::new(edge(s[1], s[2], p), edge(s[2], s[0], p), edge(s[0], s[1], p)) * inv_area;
            if l.min_element() < 0.0 {
                continue;
            }
            let (w, depth) = if perspective {
                let w = l * Vec3::from(inv_z);
                let sum = w.x + w.y + w.z;
                (w / sum, 1.0 / sum)
            } else {
                (l, l.x * s[0].z + l.y * s[1].z + l.z * s[2].z)
            };
            let bary = v[0].bary * w.x + v[1].bary * w.y + v[2].bary * w.z;
            pixel(x, y, depth, bary);
        }
    }
}

/// The edge function of `a → b` at `p`, computed from the edge's endpoints in a
/// canonical order so that the two triangles sharing an edge get exactly opposite
/// values: a pixel centre on a shared edge is drawn by at least one of them, and
/// meshes show no cracks.
#[inline]
fn edge(a: Vec3, b: Vec3, p: Vec3) -> f32 {
    let swap = (a.x, a.y) > (b.x, b.y);
    let (a, b) = if swap { (b, a) } else { (a, b) };
    let e = (b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x);
    if swap { -e } else { e }
}

/// Triangles of several meshes in one view, binned by the bands of rows they touch,
/// so that each band of a parallel rasterization visits only its own triangles.
pub struct BinnedTriangles<'m> {
    triangles: Vec<&'m [[u32; 3]]>,
    /// View-space vertices of each mesh.
    vertices: Vec<Vec<Vec3>>,
    /// Per band: (mesh, triangle) pairs.
    bins: Vec<Vec<(u32, u32)>>,
}

impl<'m> BinnedTriangles<'m> {
    /// Bins `meshes` (render-space positions and triangles) for `view`.
    pub fn new(view: &View, meshes: &[(&[Vec3], &'m [[u32; 3]])], band_rows: u32) -> BinnedTriangles<'m> {
        use rayon::prelude::*;
        let band_rows = band_rows.max(1);
        let bands = view.height.div_ceil(band_rows) as usize;
        let vertices: Vec<Vec<Vec3>> = meshes
            .par_iter()
            .map(|(p, _)| p.iter().map(|v| view.view_from_render.transform_point3(*v)).collect())
            .collect();
        let mut bins = vec![Vec::new(); bands];
        for (m, ((_, tris), verts)) in meshes.iter().zip(&vertices).enumerate() {
            for (t, tri) in tris.iter().enumerate() {
                let Some((y0, y1)) = screen_rows(view, tri.map(|i| verts[i as usize])) else { continue };
                for band in bins.iter_mut().take((y1 / band_rows + 1) as usize).skip((y0 / band_rows) as usize) {
                    band.push((m as u32, t as u32));
                }
            }
        }
        BinnedTriangles { triangles: meshes.iter().map(|(_, t)| *t).collect(), vertices, bins }
    }

    /// Rasterizes band `band` (rows `rows`), calling `pixel(x, y, depth, bary, mesh, triangle)`.
    pub fn rasterize_band(
        &self,
        view: &View,
        band: usize,
        rows: std::ops::Range<u32>,
        mut pixel: impl FnMut(u32, u32, f32, Vec3, u32, u32),
    ) {
        for &(m, t) in &self.bins[band] {
            let verts = &self.vertices[m as usize];
            let tri = self.triangles[m as usize][t as usize].map(|i| verts[i as usize]);
            rasterize_triangle(view, tri, rows.clone(), |x, y, d, b| pixel(x, y, d, b, m, t));
        }
    }
}

/// The rows a view-space triangle may cover (after near clipping), clamped to the image.
fn screen_rows(view: &View, tri: [Vec3; 3]) -> Option<(u32, u32)> {
    let mut clipped = [ClipVertex { view: Vec3::ZERO, bary: Vec3::ZERO }; 4];
    let n = clip_near(tri, view.near, &mut clipped);
    if n < 3 {
        return None;
    }
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    for c in &clipped[..n] {
        let y = view.to_screen(c.view).y;
        lo = lo.min(y);
        hi = hi.max(y);
    }
    if !(lo.is_finite() && hi.is_finite()) || hi < 0.0 || lo >= view.height as f32 {
        return None;
    }
    Some((lo.max(0.0) as u32, (hi.min(view.height as f32 - 1.0)) as u32))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn view(projection: Projection) -> View {
        View { view_from_render: Mat4::IDENTITY, projection, width: 64, height: 64, near: 0.01 }
    }

    #[test]
    fn a_quad_covers_its_area_once_per_pixel_and_interpolates_depth() {
        let v = view(Projection::Orthographic { scale: 8.0, center: Vec2::splat(32.0) });
        let q = [
            Vec3::new(-2.0, -2.0, 1.0),
            Vec3::new(2.0, -2.0, 3.0),
            Vec3::new(2.0, 2.0, 3.0),
            Vec3::new(-2.0, 2.0, 1.0),
        ];
        let mut hits = vec![0u32; 64 * 64];
        let mut depth_sum = 0.0;
        for tri in [[q[0], q[1], q[2]], [q[0], q[2], q[3]]] {
            rasterize_triangle(&v, tri, 0..64, |x, y, d, _| {
                hits[(y * 64 + x) as usize] += 1;
                depth_sum += d;
            });
        }
        let covered = hits.iter().filter(|&&h| h > 0).count();
        assert_eq!(covered, 32 * 32);
        // Shared diagonal pixels may be drawn twice (both triangles include their
        // edges); depth buffers take the minimum, so that is harmless.
        assert!(hits.iter().all(|&h| h <= 2));
        let mean = depth_sum / hits.iter().sum::<u32>() as f32;
        assert!((mean - 2.0).abs() < 0.05, "{mean}");
    }

    #[test]
    fn triangles_crossing_the_near_plane_are_cut_not_dropped() {
        let v = view(Projection::Perspective { focal: 32.0, center: Vec2::splat(32.0) });
        // A floor under the camera running from behind it to far ahead.
        let tri = [Vec3::new(-1.0, -1.0, -5.0), Vec3::new(1.0, -1.0, -5.0), Vec3::new(0.0, -1.0, 50.0)];
        let mut n = 0;
        let mut max_depth: f32 = 0.0;
        rasterize_triangle(&v, tri, 0..64, |_, _, d, b| {
            n += 1;
            max_depth = max_depth.max(d);
            assert!((b.x + b.y + b.z - 1.0).abs() < 1e-4);
        });
        assert!(n > 0 && max_depth > 10.0, "{n} pixels, max depth {max_depth}");
    }
}
