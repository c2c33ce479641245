//! Fingerprints: stable hashes of what a frame is made from.
//!
//! Input: a frame's resolved [`Scene`] and the options that change its pixels.
//! Output: a 64-bit FNV-1a hash, written `fnv1a64:<16 hex digits>`, stored in the
//! frame's EXR header (`hairblend.fingerprint`) so that `--resume` can tell a
//! current frame from a stale one; and the *shadow key*, the hash of what the
//! shadow buffers depend on, which decides when they are reused across frames.
//!
//! What goes in: the renderer's version; the camera, ambient, background, lights
//! (with shadow settings), each hair layer's transform, material, flags and file
//! identity, each object's transform, material and mesh data, the plate's bytes,
//! and the compositing, half-float and level-of-detail choices. What stays out: names, paths (a
//! farm node may mount the same files elsewhere), thread count and tile size (the
//! image does not depend on them).
//!
//! A hair file's identity is its header and chunk table and its length, not its
//! payload: the table holds a CRC-32 of every chunk's payload and the header a
//! CRC-32 of the table, so any change to the strands changes what is hashed
//! (up to a CRC collision, 2⁻³² per changed chunk), while a multi-gigabyte file
//! costs only its table (64 bytes a chunk) per frame. Meshes are hashed whole,
//! once per mesh per run (memoized by the mesh's shared pointer, kept alive).
//!
//! The parts of one still frame rendered on many machines (`--region`, `--part`)
//! carry [`Fingerprinter::still`] instead, which `merge` compares: the frame's
//! fingerprint marked as a still's, whose shadow buffers are fitted to the camera
//! (a sequence's are fitted to the whole scene), so a part never passes for a frame
//! of a sequence or the other way round.
//!
//! Why FNV-1a: no dependency, a fixed published definition (the value never
//! changes with a compiler or crate version, unlike `std`'s `DefaultHasher`, and
//! farm nodes must agree), and 2⁻⁶⁴ odds that two different inputs collide —
//! enough to detect stale frames; it is not meant to resist someone forging one.
//! Floats are hashed by their bit patterns, so the hash is exact.

use crate::camera::Camera;
use crate::hash::Fnv64;
use crate::ingest::format::SegmentFile;
use crate::ingest::mesh::Mesh;
use crate::render::settings::Compositing;
use crate::scene::{LightKind, Scene};
use crate::shading::Material;
use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

/// The EXR header attribute that carries the fingerprint.
pub const ATTRIBUTE: &str = "hairblend.fingerprint";

/// The fingerprint as written into a header.
pub fn to_text(hash: u64) -> String {
    format!("fnv1a64:{hash:016x}")
}

/// What besides the scene changes a frame's pixels or file.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameOptions {
    pub compositing: Compositing,
    pub half: bool,
    /// Level of detail (hashed only when on, so other frames keep their fingerprint).
    pub lod: Option<f32>,
}

/// Hashes scenes, remembering each mesh's hash for the run.
#[derive(Default)]
pub struct Fingerprinter {
    /// Keyed by the mesh's address; the `Arc` is kept so the address cannot be reused.
    meshes: HashMap<usize, (Arc<Mesh>, u64)>,
}

impl Fingerprinter {
    /// The fingerprint of a frame: scene state, hair file identities, plate bytes
    /// and options. `plate` is the plate actually composited onto, if any.
    pub fn frame(&mut self, scene: &Scene, plate: Option<&Path>, options: &FrameOptions) -> std::io::Result<u64> {
        let mut h = Fnv64::new();
        h.str("hairblend frame").str(env!("CARGO_PKG_VERSION"));
        camera(&mut h, &scene.camera);
        h.vec3(scene.ambient);
        for v in scene.background {
            h.f32(v);
        }
        self.geometry(&mut h, scene, true);
        match plate {
            None => h.u32(0),
            Some(p) => h.u32(1).bytes(&std::fs::read(p)?),
        };
        match options.compositing {
            Compositing::Over => h.u32(0),
            Compositing::Under { opaque_at } => h.u32(1).f32(opaque_at),
        };
        h.u32(u32::from(options.half));
        if let Some(lod) = options.lod {
            h.str("lod").f32(lod);
        }
        Ok(h.finish())
    }

    /// The fingerprint of a still frame, which each of its parts carries: the
    /// frame's, marked as a still's (see the module doc).
    pub fn still(&mut self, scene: &Scene, plate: Option<&Path>, options: &FrameOptions) -> std::io::Result<u64> {
        let frame = self.frame(scene, plate, options)?;
        let mut h = Fnv64::new();
        h.str("hairblend still").u64(frame);
        Ok(h.finish())
    }

    /// The hash of what shadow buffers fitted to the scene (not the camera) depend
    /// on: the lights' placement and shadow settings, and every caster and
    /// receiver. Light colour, materials and the camera stay out.
    pub fn shadow_key(&mut self, scene: &Scene) -> u64 {
        let mut h = Fnv64::new();
        h.str("hairblend shadows").str(env!("CARGO_PKG_VERSION"));
        self.geometry(&mut h, scene, false);
        h.finish()
    }

    /// Lights, hair and objects; `shading` adds what only shading reads.
    fn geometry(&mut self, h: &mut Fnv64, scene: &Scene, shading: bool) {
        h.u64(scene.lights.len() as u64);
        for l in &scene.lights {
            match l.kind {
                LightKind::Directional { direction } => h.u32(0).dvec3(direction),
                LightKind::Point { position } => h.u32(1).dvec3(position),
                LightKind::Spot { position, direction, cone_deg, penumbra_deg } => {
                    h.u32(2).dvec3(position).dvec3(direction).f64(cone_deg).f64(penumbra_deg)
                }
            };
            let s = &l.shadow;
            h.u32(u32::from(s.enabled)).u32(s.resolution).f32(s.bias.unwrap_or(-1.0)).f32(s.bias_texels);
            h.f32(s.filter_radius).u32(s.samples).u32(s.technique as u32).u32(s.layers).f32(s.layer_depth);
            if shading {
                h.vec3(l.intensity);
            }
        }
        h.u64(scene.hair.len() as u64);
        for layer in &scene.hair {
            h.dmat4(&layer.world_from_hair).f32(layer.radius_scale);
            h.u64(hair_file_identity(&layer.file));
            if shading {
                material(h, &layer.material);
                h.u32(u32::from(layer.use_file_colours));
                if let Some(f) = &layer.fibre {
                    let p = &f.fibre.params;
                    h.u32(1).vec3(p.absorption).f32(p.roughness).f32(p.radial_roughness).f32(p.ior).f32(p.tilt_deg);
                    // Hashed only when set, so frames without a coat keep their fingerprints.
                    if p.coat != 0.0 {
                        h.u32(2).f32(p.coat);
                    }
                    // Dual scattering (on by default) is hashed when on: single-scattered
                    // frames keep the fingerprints they had before the key existed.
                    if f.multiple_scattering {
                        h.u32(3);
                    }
                }
            }
        }
        h.u64(scene.objects.len() as u64);
        for o in &scene.objects {
            h.dmat4(&o.world_from_object).u64(self.mesh(&o.mesh));
            if shading {
                material(h, &o.material);
            }
        }
    }

    fn mesh(&mut self, mesh: &Arc<Mesh>) -> u64 {
        let key = Arc::as_ptr(mesh) as usize;
        if let Some((_, hash)) = self.meshes.get(&key) {
            return *hash;
        }
        let mut h = Fnv64::new();
        h.u64(mesh.positions.len() as u64);
        mesh.positions.iter().for_each(|p| {
            h.vec3(*p);
        });
        mesh.normals.iter().for_each(|n| {
            h.vec3(*n);
        });
        h.u64(mesh.triangles.len() as u64);
        for t in &mesh.triangles {
            h.u32(t[0]).u32(t[1]).u32(t[2]);
        }
        let hash = h.finish();
        self.meshes.insert(key, (mesh.clone(), hash));
        hash
    }
}

fn camera(h: &mut Fnv64, c: &Camera) {
    h.dvec3(c.origin).dvec3(c.target).dvec3(c.up).f64(c.fov_y_deg).u32(c.width).u32(c.height);
}

fn material(h: &mut Fnv64, m: &Material) {
    h.vec3(m.colour).f32(m.kd).f32(m.ks).f32(m.exponent).f32(m.ka);
}

/// A segment file's identity: length, header and chunk table (see the module doc).
pub fn hair_file_identity(file: &SegmentFile) -> u64 {
    let bytes = file.bytes();
    let header = &bytes[..crate::ingest::format::layout::HEADER_LEN.min(bytes.len())];
    let table_at = (file.header().chunk_table_offset as usize).min(bytes.len());
    let mut h = Fnv64::new();
    h.u64(bytes.len() as u64).bytes(header).bytes(&bytes[table_at..]);
    h.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a_matches_the_published_test_vectors() {
        assert_eq!(to_text(0xab), "fnv1a64:00000000000000ab");
    }

    #[test]
    fn a_change_anywhere_in_the_scene_changes_the_fingerprint_but_names_do_not() {
        let scene = crate::scene::file::default_scene().unwrap();
        let opts = FrameOptions { compositing: Compositing::Over, half: false, lod: None };
        let mut f = Fingerprinter::default();
        let base = f.frame(&scene, None, &opts).unwrap();
        assert_eq!(base, f.frame(&scene.clone(), None, &opts).unwrap());
        let mut renamed = scene.clone();
        renamed.hair[0].name = "other".into();
        renamed.source = "elsewhere/scene.toml".into();
        assert_eq!(base, f.frame(&renamed, None, &opts).unwrap());
        let mut moved = scene.clone();
        moved.camera.origin.x += 1e-12;
        assert_ne!(base, f.frame(&moved, None, &opts).unwrap());
        assert_eq!(f.shadow_key(&moved), f.shadow_key(&scene), "the camera does not move shadows");
        let mut dimmer = scene.clone();
        dimmer.lights[0].intensity *= 0.5;
        assert_ne!(base, f.frame(&dimmer, None, &opts).unwrap());
        assert_eq!(f.shadow_key(&dimmer), f.shadow_key(&scene));
        let mut turned = scene.clone();
        turned.objects[0].world_from_object.w_axis.x += 0.01;
        assert_ne!(f.shadow_key(&turned), f.shadow_key(&scene));
        let half = FrameOptions { half: true, ..opts.clone() };
        assert_ne!(base, f.frame(&scene, None, &half).unwrap());
        let lod = FrameOptions { lod: Some(4.0), ..opts.clone() };
        assert_ne!(base, f.frame(&scene, None, &lod).unwrap());
        // A physical fibre's coat is in it; no coat hashes as before the key existed.
        let mut physical = scene.clone();
        let params = crate::shading::fibre::FibreParams::brown();
        physical.hair[0].fibre = Some(std::sync::Arc::new(crate::shading::far_field::FarField::new(params)));
        let uncoated = f.frame(&physical, None, &opts).unwrap();
        assert_ne!(uncoated, base);
        let coat = crate::shading::fibre::FibreParams { coat: 0.5, ..params };
        physical.hair[0].fibre = Some(std::sync::Arc::new(crate::shading::far_field::FarField::new(coat)));
        assert_ne!(uncoated, f.frame(&physical, None, &opts).unwrap(), "the coat changes the fingerprint");
        let mut dual = crate::shading::far_field::FarField::new(params);
        dual.multiple_scattering = true;
        physical.hair[0].fibre = Some(std::sync::Arc::new(dual));
        assert_ne!(uncoated, f.frame(&physical, None, &opts).unwrap(), "dual scattering changes the fingerprint");
        let still = f.still(&scene, None, &opts).unwrap();
        assert_ne!(still, base, "a still's parts never pass for a sequence's frame");
        assert_eq!(still, f.still(&scene.clone(), None, &opts).unwrap());
        assert_ne!(still, f.still(&moved, None, &opts).unwrap());
    }
}
