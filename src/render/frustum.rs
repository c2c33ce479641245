//! Frustum tests shared by the cull stage and the shadow pass: what part of an
//! object the camera sees ([`in_camera_view`]), whether a hair chunk can reach a
//! light view's image ([`chunk_reaches_view`]), and polygon clipping
//! ([`clip_polygon`]).
//!
//! A shared home: the cull stage and the shadow pass both ask these questions, so
//! neither owns them (they used to import each other). Input: the frame setup, a
//! view, boxes and polygons in render space. Output: boxes and booleans;
//! conservative (a chunk that might reach a view is kept). Cost: O(triangles) for
//! an object, O(1) per chunk.

use crate::geom::Bounds;
use crate::render::raster::{Projection, View};
use crate::render::setup::{FrameSetup, RenderObject};
use glam::{Vec3, Vec4};

/// The box of the part of an object's triangles inside the camera frustum.
pub fn in_camera_view(setup: &FrameSetup<'_>, o: &RenderObject) -> Bounds {
    let mut b = Bounds::EMPTY;
    for t in &o.triangles.triangles {
        let poly: Vec<Vec3> = t.iter().map(|&i| o.positions[i as usize]).collect();
        for p in clip_to_camera(setup, poly) {
            b.extend(p);
        }
    }
    b
}

/// The part of a render-space polygon inside the camera frustum.
fn clip_to_camera(setup: &FrameSetup<'_>, poly: Vec<Vec3>) -> Vec<Vec3> {
    let view = &setup.view;
    let Projection::Perspective { focal, .. } = view.projection else {
        return poly;
    };
    let tx = view.width as f32 * 0.5 / focal;
    let ty = view.height as f32 * 0.5 / focal;
    let mut v: Vec<Vec3> = poly.iter().map(|p| view.view_from_render.transform_point3(*p)).collect();
    for plane in [
        Vec4::new(0.0, 0.0, 1.0, -view.near),
        Vec4::new(-1.0, 0.0, tx, 0.0),
        Vec4::new(1.0, 0.0, tx, 0.0),
        Vec4::new(0.0, -1.0, ty, 0.0),
        Vec4::new(0.0, 1.0, ty, 0.0),
    ] {
        v = clip_polygon(&v, plane);
    }
    let render_from_view = view.view_from_render.inverse();
    v.into_iter().map(|p| render_from_view.transform_point3(p)).collect()
}

/// Sutherland–Hodgman: keeps the part of `poly` where `plane·(p, 1) ≥ 0`.
pub fn clip_polygon(poly: &[Vec3], plane: Vec4) -> Vec<Vec3> {
    let side = |p: Vec3| plane.truncate().dot(p) + plane.w;
    let mut out = Vec::with_capacity(poly.len() + 2);
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        let (da, db) = (side(a), side(b));
        if da >= 0.0 {
            out.push(a);
        }
        if (da >= 0.0) != (db >= 0.0) {
            out.push(a.lerp(b, da / (da - db)));
        }
    }
    out
}

/// Whether a chunk can write a texel of a light view that matters: its box
/// reaches the view's image, and it is not entirely farther from the light than
/// every receiver (`receivers_far` is the farthest receiver depth in the view).
pub fn chunk_reaches_view(view: &View, b: &Bounds, receivers_far: f32) -> bool {
    let corners = b.corners().map(|c| view.view_from_render.transform_point3(c));
    let nearest = corners.iter().map(|c| c.z).fold(f32::INFINITY, f32::min);
    if nearest > receivers_far || corners.iter().all(|c| c.z < view.near) {
        return false;
    }
    if corners.iter().any(|c| c.z < view.near) {
        return true;
    }
    let (mut lo, mut hi) = (glam::Vec2::splat(f32::INFINITY), glam::Vec2::splat(f32::NEG_INFINITY));
    for c in corners {
        let s = view.to_screen(c).truncate();
        lo = lo.min(s);
        hi = hi.max(s);
    }
    !(hi.x < -1.0 || hi.y < -1.0 || lo.x > view.width as f32 + 1.0 || lo.y > view.height as f32 + 1.0)
}
