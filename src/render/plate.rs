//! The scene pass: the hairless image and its depth, the plate the hair is blended onto.
//!
//! Input: the [`FrameSetup`] and the lights' shadows. Output: a [`Plate`] (an image
//! type, [`crate::image`]), premultiplied
//! RGBA and camera depth per pixel. Objects are rasterized into a visibility buffer
//! (depth, object, triangle, barycentrics), then each visible pixel is shaded once —
//! Lambert + Blinn–Phong + ambient, with the composite shadow buffers, so hair
//! shadows the head and the ground. Or the plate is read from an EXR rendered
//! elsewhere ([`crate::image::read_plate`]).
//!
//! One sample per pixel: object edges are aliased, as in the paper, whose subject is
//! the hair. Cost: O(triangles × bands) rasterization plus one shading per pixel.

use crate::image::Plate;
use crate::render::raster::BinnedTriangles;
use crate::render::setup::FrameSetup;
use crate::render::shadow::{LightShadow, Receiver};
use glam::Vec3;
use rayon::prelude::*;

#[derive(Clone, Copy)]
struct Visible {
    depth: f32,
    object: u32,
    triangle: u32,
    bary: Vec3,
}

const BAND_ROWS: u32 = 16;

/// The objects' triangles binned for the camera view, shared by [`depth`] and
/// [`render`] so the frame bins them once.
pub fn bins<'s>(setup: &'s FrameSetup<'_>) -> BinnedTriangles<'s> {
    let meshes: Vec<_> =
        setup.objects.iter().map(|o| (o.positions.as_slice(), o.triangles.triangles.as_slice())).collect();
    BinnedTriangles::new(&setup.view, &meshes, BAND_ROWS)
}

/// Renders the objects of the scene (binned by [`bins`]) into a plate over the background.
pub fn render(setup: &FrameSetup<'_>, bins: &BinnedTriangles<'_>, shadows: &[Option<LightShadow>]) -> Plate {
    let view = &setup.view;
    let (w, h) = (view.width, view.height);
    let mut plate = Plate::uniform(w, h, setup.scene.background);
    if setup.objects.is_empty() {
        return plate;
    }
    let band = (w * BAND_ROWS) as usize;
    plate.rgba.par_chunks_mut(band).zip(plate.depth.par_chunks_mut(band)).enumerate().for_each(|(b, (rgba, depth))| {
        let y0 = b as u32 * BAND_ROWS;
        let y1 = (y0 + BAND_ROWS).min(h);
        let mut vis: Vec<Option<Visible>> = vec![None; ((y1 - y0) * w) as usize];
        bins.rasterize_band(view, b, y0..y1, |x, y, d, bary, object, triangle| {
            let slot = &mut vis[((y - y0) * w + x) as usize];
            if slot.is_none_or(|v| d < v.depth) {
                *slot = Some(Visible { depth: d, object, triangle, bary });
            }
        });
        for (i, v) in vis.iter().enumerate() {
            if let Some(v) = v {
                rgba[i] = shade_pixel(setup, shadows, v);
                depth[i] = v.depth;
            }
        }
    });
    plate
}

fn shade_pixel(setup: &FrameSetup<'_>, shadows: &[Option<LightShadow>], v: &Visible) -> [f32; 4] {
    let o = &setup.objects[v.object as usize];
    let t = o.triangles.triangles[v.triangle as usize];
    let lerp = |a: &[Vec3]| a[t[0] as usize] * v.bary.x + a[t[1] as usize] * v.bary.y + a[t[2] as usize] * v.bary.z;
    let p = lerp(&o.positions);
    let e = (-p).normalize_or(Vec3::Z);
    let mut n = lerp(&o.normals).normalize_or(Vec3::Y);
    if n.dot(e) < 0.0 {
        // Two-sided: the side facing the camera is lit.
        n = -n;
    }
    let c = crate::shading::shade_surface(&o.material, setup.ambient, n, e, p, &setup.lights, |i| {
        shadows[i].as_ref().map_or(1.0, |s| {
            s.visibility(p, Receiver::Surface { normal: n, to_light: setup.lights[i].incident(p).to_light })
        })
    });
    [c.x, c.y, c.z, 1.0]
}

/// The camera depth of the objects alone (`INFINITY` where none is): the same
/// rasterization as [`render`] without shading, for the cull stage, which must run
/// before the shadows the shading needs.
pub fn depth(setup: &FrameSetup<'_>, bins: &BinnedTriangles<'_>) -> Vec<f32> {
    let view = &setup.view;
    let (w, h) = (view.width, view.height);
    let mut depth = vec![f32::INFINITY; w as usize * h as usize];
    depth.par_chunks_mut((w * BAND_ROWS) as usize).enumerate().for_each(|(b, rows)| {
        let y0 = b as u32 * BAND_ROWS;
        let y1 = (y0 + BAND_ROWS).min(h);
        bins.rasterize_band(view, b, y0..y1, |x, y, d, _, _, _| {
            let slot = &mut rows[((y - y0) * w + x) as usize];
            *slot = slot.min(d);
        });
    });
    depth
}
