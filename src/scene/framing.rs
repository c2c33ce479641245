//! Framing: the camera and lights a scene gets when it gives none.
//!
//! Input: the world-space boxes of a scene's hair layers and finite objects (see
//! [`SceneBox`]), and the camera keys the scene did give. Output: a [`Camera`]
//! that sees the whole box, and a three-point rig of directional lights placed
//! from that camera. Also the exact-but-cheap test of whether a camera can see any
//! hair at all ([`sees_hair`]), for the "nothing visible" warning.
//!
//! The rule (written in the README too):
//! - **Camera**: a three-quarter view — from the front (+Z), turned 30° towards
//!   +X and raised 15° — looking at the centre of the box, `up` +Y, `fov_y_deg`
//!   30°, 1024×1024 unless the scene says otherwise, at the nearest distance from
//!   which every corner of the box falls within the middle 90 % of the image on
//!   both axes. Planes are backdrops and do not count (a 10-m ground would
//!   shrink the head to a dot); spheres and meshes do.
//! - **Lights**: a key from the upper left in front of the camera, a weak cool fill
//!   from the right, and a rim from behind and above, all directional (so the rig is
//!   free of the scene's units and distances), all shadowed with the default deep
//!   opacity maps; directions are relative to the camera's view at the first frame
//!   and then fixed in the world.
//!
//! Invariants: the framed camera passes [`Camera::validate`]; framing depends only
//! on the box and the given keys, never on the order of layers or on threads.
//! Cost: one pass over each layer's chunk table and each object's vertices.

use super::{Light, LightKind, ShadowSettings};
use crate::camera::Camera;
use crate::ingest::format::SegmentFile;
use crate::ingest::mesh::Mesh;
use glam::{DMat4, DVec3, Vec3};

/// The default vertical field of view, degrees.
pub const DEFAULT_FOV_Y_DEG: f64 = 30.0;
/// The default image size.
pub const DEFAULT_SIZE: (u32, u32) = (1024, 1024);
/// The framed view: turned this far from +Z towards +X, degrees.
const AZIMUTH_DEG: f64 = 30.0;
/// The framed view: raised this far above the horizontal, degrees.
const ELEVATION_DEG: f64 = 15.0;
/// The share of each image axis the box may fill.
const FILL: f64 = 0.9;

/// A world-space axis-aligned box, in f64 (scenes far from the origin keep their
/// precision).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SceneBox {
    pub min: DVec3,
    pub max: DVec3,
}

impl SceneBox {
    pub const EMPTY: SceneBox = SceneBox { min: DVec3::splat(f64::INFINITY), max: DVec3::splat(f64::NEG_INFINITY) };

    pub fn is_empty(&self) -> bool {
        !(self.min.cmple(self.max).all())
    }

    pub fn extend(&mut self, p: DVec3) {
        if p.is_finite() {
            self.min = self.min.min(p);
            self.max = self.max.max(p);
        }
    }

    pub fn union(&self, other: &SceneBox) -> SceneBox {
        SceneBox { min: self.min.min(other.min), max: self.max.max(other.max) }
    }

    pub fn center(&self) -> DVec3 {
        (self.min + self.max) * 0.5
    }

    pub fn diagonal(&self) -> f64 {
        if self.is_empty() { 0.0 } else { (self.max - self.min).length() }
    }

    fn corners(&self) -> [DVec3; 8] {
        let (a, b) = (self.min, self.max);
        std::array::from_fn(|i| {
            DVec3::new(
                if i & 1 == 0 { a.x } else { b.x },
                if i & 2 == 0 { a.y } else { b.y },
                if i & 4 == 0 { a.z } else { b.z },
            )
        })
    }

    /// The box of the points `b_from_a` takes this box's corners to.
    fn transformed(&self, b_from_a: &DMat4) -> SceneBox {
        let mut out = SceneBox::EMPTY;
        if !self.is_empty() {
            self.corners().iter().for_each(|&c| out.extend(b_from_a.transform_point3(c)));
        }
        out
    }
}

/// The world box of a hair file placed by `world_from_hair`: the union of its
/// chunk boxes (tighter than the header's box under a rotation).
pub fn hair_box(file: &SegmentFile, world_from_hair: &DMat4) -> SceneBox {
    let grow = f64::from(file.header().max_radius.max(0.0));
    file.chunks().iter().fold(SceneBox::EMPTY, |acc, c| {
        let b = SceneBox {
            min: c.bounds.min.as_dvec3() - DVec3::splat(grow),
            max: c.bounds.max.as_dvec3() + DVec3::splat(grow),
        };
        acc.union(&b.transformed(world_from_hair))
    })
}

/// The world box of a mesh placed by `world_from_object`.
pub fn mesh_box(mesh: &Mesh, world_from_object: &DMat4) -> SceneBox {
    let mut out = SceneBox::EMPTY;
    for p in &mesh.positions {
        out.extend(world_from_object.transform_point3(p.as_dvec3()));
    }
    out
}

/// The camera the rule above gives for `scene_box`, keeping the given `up`, field
/// of view and size. `None` when the box is empty or has no extent.
pub fn frame(scene_box: &SceneBox, up: DVec3, fov_y_deg: f64, width: u32, height: u32) -> Option<Camera> {
    let diagonal = scene_box.diagonal();
    if !(diagonal > 0.0 && diagonal.is_finite()) {
        return None;
    }
    let (az, el) = (AZIMUTH_DEG.to_radians(), ELEVATION_DEG.to_radians());
    let towards_camera = DVec3::new(az.sin() * el.cos(), el.sin(), az.cos() * el.cos());
    let target = scene_box.center();
    let probe =
        Camera { origin: target + towards_camera, target, up, fov_y_deg, width: width.max(1), height: height.max(1) };
    let (r, u, f) = probe.basis();
    let tan_y = probe.tan_half_fov() * FILL;
    let tan_x = tan_y * f64::from(probe.width) / f64::from(probe.height);
    // Distance from the target along −f at which every corner fits: a corner at
    // (x, y, z) in the view basis about the target is at depth d + z.
    let distance = scene_box
        .corners()
        .iter()
        .map(|&c| {
            let q = c - target;
            let (x, y, z) = (q.dot(r), q.dot(u), q.dot(f));
            (x.abs() / tan_x).max(y.abs() / tan_y) - z
        })
        .fold(0.0f64, f64::max)
        .max(diagonal * 0.01);
    let camera = Camera { origin: target - f * distance, ..probe };
    camera.validate().ok().map(|()| camera)
}

/// The default three-point rig for `camera` (see the module doc).
pub fn three_point_rig(camera: &Camera) -> Vec<Light> {
    let (r, u, f) = camera.basis();
    // Each light's direction is the way it travels: from where it stands, in the
    // camera's basis (−f is towards the camera), into the scene.
    let light = |name: &str, towards_light: DVec3, intensity: [f32; 3], resolution: u32| Light {
        name: name.into(),
        kind: LightKind::Directional { direction: -towards_light.normalize() },
        intensity: Vec3::from(intensity),
        shadow: ShadowSettings { resolution, ..ShadowSettings::default() },
        line: 0,
    };
    vec![
        light("key", -0.55 * r + 0.65 * u - 0.5 * f, [2.4, 2.3, 2.15], 1024),
        light("fill", 0.8 * r + 0.1 * u - 0.6 * f, [0.3, 0.33, 0.4], 512),
        light("rim", 0.25 * r + 0.6 * u + 0.75 * f, [1.1, 1.05, 1.0], 1024),
    ]
}

/// Whether any chunk of `file` placed by `world_from_hair` lies at least partly
/// inside `camera`'s view frustum (conservative: a chunk box that straddles a
/// corner of the frustum counts as seen).
pub fn sees_hair(camera: &Camera, file: &SegmentFile, world_from_hair: &DMat4) -> bool {
    let camera_from_hair = camera.camera_from_world() * *world_from_hair;
    let tan_y = camera.tan_half_fov();
    let tan_x = tan_y * f64::from(camera.width) / f64::from(camera.height);
    file.chunks().iter().any(|c| {
        let b = SceneBox { min: c.bounds.min.as_dvec3(), max: c.bounds.max.as_dvec3() }.transformed(&camera_from_hair);
        let corners = b.corners();
        // Outside when every corner is beyond the same plane of the frustum.
        let planes: [&dyn Fn(DVec3) -> bool; 5] =
            [&|p| p.z <= 0.0, &|p| p.x > p.z * tan_x, &|p| -p.x > p.z * tan_x, &|p| p.y > p.z * tan_y, &|p| {
                -p.y > p.z * tan_y
            }];
        !planes.iter().any(|outside| corners.iter().all(|&p| outside(p)))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_box() -> SceneBox {
        SceneBox { min: DVec3::new(-0.1, 0.0, -0.1), max: DVec3::new(0.1, 0.3, 0.1) }
    }

    /// Projects `p` with `camera`: raster coordinates.
    fn raster(camera: &Camera, p: DVec3) -> (f64, f64) {
        let q = camera.camera_from_world().transform_point3(p);
        let t = camera.tan_half_fov();
        let (w, h) = (f64::from(camera.width), f64::from(camera.height));
        let x = (q.x / (q.z * t * w / h) + 1.0) * 0.5 * w;
        let y = (1.0 - q.y / (q.z * t)) * 0.5 * h;
        (x, y)
    }

    #[test]
    fn the_framed_box_fills_the_middle_of_the_image_and_touches_its_margin() {
        for (w, h) in [(1024, 1024), (1920, 1080), (600, 1000)] {
            let b = unit_box();
            let c = frame(&b, DVec3::Y, DEFAULT_FOV_Y_DEG, w, h).unwrap();
            c.validate().unwrap();
            let (mut worst_x, mut worst_y) = (0.0f64, 0.0f64);
            for p in b.corners() {
                let (x, y) = raster(&c, p);
                worst_x = worst_x.max((x / f64::from(w) - 0.5).abs() * 2.0);
                worst_y = worst_y.max((y / f64::from(h) - 0.5).abs() * 2.0);
            }
            assert!(worst_x <= FILL + 1e-9 && worst_y <= FILL + 1e-9, "{worst_x} {worst_y}");
            assert!((worst_x.max(worst_y) - FILL).abs() < 1e-6, "tight on one axis: {worst_x} {worst_y}");
        }
    }

    #[test]
    fn framing_is_free_of_units_and_position() {
        let b = unit_box();
        let scaled = SceneBox { min: b.min * 100.0 + 7.0, max: b.max * 100.0 + 7.0 };
        let (c, d) = (frame(&b, DVec3::Y, 30.0, 512, 512).unwrap(), frame(&scaled, DVec3::Y, 30.0, 512, 512).unwrap());
        assert!(((d.origin - 7.0) / 100.0 - c.origin).length() < 1e-9);
        assert!(frame(&SceneBox::EMPTY, DVec3::Y, 30.0, 512, 512).is_none());
        let point = SceneBox { min: DVec3::ONE, max: DVec3::ONE };
        assert!(frame(&point, DVec3::Y, 30.0, 512, 512).is_none());
    }

    #[test]
    fn the_rig_lights_from_the_front_left_and_the_rim_from_behind() {
        let c = frame(&unit_box(), DVec3::Y, 30.0, 512, 512).unwrap();
        let (r, _, f) = c.basis();
        let rig = three_point_rig(&c);
        let dir = |i: usize| match rig[i].kind {
            LightKind::Directional { direction } => direction,
            _ => unreachable!(),
        };
        assert_eq!(rig.len(), 3);
        assert!(dir(0).dot(f) > 0.0 && dir(0).dot(r) > 0.0, "the key travels away from the camera, rightwards");
        assert!(dir(2).dot(f) < 0.0, "the rim travels towards the camera");
        assert!(rig.iter().all(|l| l.shadow.enabled));
        assert!(rig[0].intensity.x > rig[2].intensity.x && rig[2].intensity.x > rig[1].intensity.x);
    }
}
