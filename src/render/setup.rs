//! Frame setup: the scene moved into render space, once per frame.
//!
//! Input: a [`Scene`]. Output: a [`FrameSetup`] whose every position is in render
//! space — world space translated so the camera sits at the origin — in f32. The
//! translation is applied in f64 before rounding, so a head a million units from
//! the world origin is as precise as one at the origin (camera-relative rendering).
//!
//! Invariants: object vertices, normals and chunk boxes are finite; the camera view
//! looks down +z of its own space. Cost: one pass over object vertices and chunk
//! table entries; no hair payload is read here.

use crate::camera::Camera;
use crate::geom::Bounds;
use crate::render::raster::{Projection, View};
use crate::scene::{HairLayer, Scene};
use crate::shading::{LightSource, Material};
use glam::{DMat4, DVec3, Mat3, Mat4, Vec3};

/// An object's triangles in render space.
pub struct RenderObject {
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    pub triangles: std::sync::Arc<crate::ingest::mesh::Mesh>,
    pub material: Material,
    pub bounds: Bounds,
    /// Planes are large and fitted separately by the shadow pass.
    pub is_plane: bool,
}

/// The affine map of one chunk's dequantized offsets into render space:
/// `p = origin + linear · (q · step)`, with `origin` computed in f64.
#[derive(Clone, Copy, Debug)]
pub struct ChunkTransform {
    pub origin: Vec3,
    pub linear: Mat3,
    pub step: Vec3,
}

/// A hair layer in render space.
pub struct RenderHair<'a> {
    pub layer: &'a HairLayer,
    pub render_from_hair: DMat4,
    /// Per chunk: its box in render space, grown by its largest radius.
    pub chunk_bounds: Vec<Bounds>,
    /// How radii scale from hair space to render space (the transform's mean scale).
    pub radius_scale: f32,
    /// Verify each chunk's checksum on its first read in this process (default on;
    /// [`FrameSetup::verifying`]).
    pub verify: bool,
}

impl RenderHair<'_> {
    pub fn chunk_transform(&self, chunk: usize) -> ChunkTransform {
        let entry = &self.layer.file.chunks()[chunk];
        let origin = self.render_from_hair.transform_point3(entry.bounds.min.as_dvec3());
        ChunkTransform {
            origin: origin.as_vec3(),
            linear: Mat3::from_mat4(self.render_from_hair.as_mat4()),
            step: crate::ingest::format::quantize::step(&entry.bounds),
        }
    }

    pub fn bounds(&self) -> Bounds {
        self.chunk_bounds.iter().fold(Bounds::EMPTY, |a, b| a.union(b))
    }
}

/// Everything a frame's stages share.
pub struct FrameSetup<'a> {
    pub scene: &'a Scene,
    pub camera: Camera,
    /// The camera's view of render space (a rotation: the camera is at the origin).
    pub view: View,
    pub lights: Vec<LightSource>,
    pub ambient: Vec3,
    pub objects: Vec<RenderObject>,
    pub hair: Vec<RenderHair<'a>>,
}

/// Render space is world space translated by `−origin`.
pub fn render_from_world(origin: DVec3) -> DMat4 {
    DMat4::from_translation(-origin)
}

impl<'a> FrameSetup<'a> {
    pub fn new(scene: &'a Scene) -> FrameSetup<'a> {
        let camera = scene.camera.clone();
        let render_from_world = render_from_world(camera.origin);
        let camera_from_render = camera.camera_from_world() * render_from_world.inverse();
        let raster = camera.raster_projection();
        let view = View {
            view_from_render: camera_from_render.as_mat4(),
            projection: Projection::Perspective { focal: raster.focal, center: raster.center },
            width: camera.width,
            height: camera.height,
            near: camera.near() as f32,
        };
        let objects = scene
            .objects
            .iter()
            .map(|o| {
                let m = render_from_world * o.world_from_object;
                let normal_m = m.inverse().transpose().as_mat4();
                let positions: Vec<Vec3> =
                    o.mesh.positions.iter().map(|p| m.transform_point3(p.as_dvec3()).as_vec3()).collect();
                let normals =
                    o.mesh.normals.iter().map(|n| normal_m.transform_vector3(*n).normalize_or(Vec3::Y)).collect();
                let mut bounds = Bounds::EMPTY;
                for &p in &positions {
                    bounds.extend(p);
                }
                RenderObject {
                    positions,
                    normals,
                    triangles: o.mesh.clone(),
                    material: o.material,
                    bounds,
                    is_plane: o.mesh.triangles.len() == 2,
                }
            })
            .collect();
        let hair = scene
            .hair
            .iter()
            .map(|layer| {
                let render_from_hair = render_from_world * layer.world_from_hair;
                let m = render_from_hair.as_mat4();
                let scale = mean_scale(&render_from_hair);
                let radius_scale = scale * layer.radius_scale;
                let chunk_bounds = layer
                    .file
                    .chunks()
                    .iter()
                    .map(|c| {
                        let origin = render_from_hair.transform_point3(c.bounds.min.as_dvec3()).as_vec3();
                        let local = Bounds::new(Vec3::ZERO, c.bounds.extent());
                        let b = local.transformed(&Mat4::from_mat3(Mat3::from_mat4(m)));
                        Bounds::new(b.min + origin, b.max + origin).grown(c.max_radius * radius_scale)
                    })
                    .collect();
                RenderHair { layer, render_from_hair, chunk_bounds, radius_scale, verify: true }
            })
            .collect();
        FrameSetup {
            scene,
            lights: scene.lights.iter().map(|l| l.source(camera.origin)).collect(),
            ambient: scene.ambient,
            camera,
            view,
            objects,
            hair,
        }
    }
}

impl FrameSetup<'_> {
    /// Whether hair chunks are checksum-verified on their first read (on by default).
    pub fn verifying(mut self, verify: bool) -> Self {
        self.hair.iter_mut().for_each(|h| h.verify = verify);
        self
    }
}

/// The geometric mean of a transform's axis scales, applied to radii.
fn mean_scale(m: &DMat4) -> f32 {
    let s = DVec3::new(m.x_axis.truncate().length(), m.y_axis.truncate().length(), m.z_axis.truncate().length());
    (s.x * s.y * s.z).cbrt() as f32
}

/// Reusable buffers for decoding strands of a chunk (one per worker).
#[derive(Default)]
pub struct StrandScratch {
    bytes: Vec<u8>,
    points: Vec<Vec3>,
    radii: Vec<f32>,
}

/// One strand of a chunk in render space.
pub struct StrandRef<'s> {
    pub points: &'s [Vec3],
    pub radii: &'s [f32],
    pub colour: Option<[f32; 3]>,
    /// Index in the layer's file of the strand's first point (a stable id).
    pub first_point: u64,
}

impl RenderHair<'_> {
    /// Decodes chunk `chunk` and calls `f` for each strand, in file order; with
    /// [`verify`](Self::verify), the chunk's checksum is checked on its first read.
    pub fn for_each_strand(
        &self,
        chunk: usize,
        scratch: &mut StrandScratch,
        mut f: impl FnMut(StrandRef<'_>),
    ) -> Result<(), crate::ingest::format::FormatError> {
        let t = self.chunk_transform(chunk);
        let file = &self.layer.file;
        let data = if self.verify {
            file.chunk_checked(chunk, &mut scratch.bytes)?
        } else {
            file.chunk(chunk, &mut scratch.bytes)?
        };
        let first_point = data.entry.first_point;
        for s in data.strands() {
            scratch.points.clear();
            scratch.radii.clear();
            for i in s.first..s.first + s.count {
                let q = data.quantized(i);
                let local = Vec3::new(f32::from(q[0]), f32::from(q[1]), f32::from(q[2])) * t.step;
                scratch.points.push(t.origin + t.linear * local);
                scratch.radii.push(data.radius(i) * self.radius_scale);
            }
            f(StrandRef {
                points: &scratch.points,
                radii: &scratch.radii,
                colour: data.colour(s.index),
                first_point: first_point + u64::from(s.first),
            });
        }
        Ok(())
    }
}
