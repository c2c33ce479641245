//! The pinhole camera and its transforms, in the convention of `docs/design.md`.
//!
//! Basis: `f = normalize(target − origin)`, `r = normalize(f × up)`, `u = r × f`.
//! Camera space is x along r, y along u, z along f (depth): left-handed, y up,
//! z forward, as OpenEXR's `worldToCamera` expects. Raster space has x from the
//! left edge and y from the top edge; pixel (i, j) covers `[i, i+1) × [j, j+1)`.
//!
//! Transforms are composed in f64 ([`glam::DMat4`]) and only the composed result is
//! rounded to f32, so hair far from the origin keeps its precision when the camera
//! is near it.

use glam::{DMat4, DVec3, DVec4, Vec2, Vec3};

/// A perspective camera.
#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    pub origin: DVec3,
    pub target: DVec3,
    pub up: DVec3,
    /// Full vertical field of view in degrees.
    pub fov_y_deg: f64,
    pub width: u32,
    pub height: u32,
}

/// Depth of the near clipping plane relative to the camera's scale (see [`Camera::near`]).
const NEAR_FRACTION: f64 = 1e-4;

/// The least angle between `up` and the view direction (either way) a camera
/// accepts: closer, a change of `up` by a hundredth of a degree can roll the image
/// by a degree or more.
pub const MIN_UP_ANGLE_DEG: f64 = 1.0;

/// Why a camera cannot be used.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CameraError {
    #[error("origin, target and up must be finite, with target ≠ origin and up not along the view")]
    NoBasis,
    /// `up` nearly along the view leaves the roll to rounding; `off` is its angle.
    #[error(
        "up is {off:.3}° from the view direction; it must be at least {MIN_UP_ANGLE_DEG}° away (the roll is undefined along the view)"
    )]
    UpAlongView { off: f64 },
    #[error("fov_y_deg {fov} must lie in (0, 179)")]
    FieldOfView { fov: f64 },
    #[error("image size {width}×{height} must be 1..=65536 on each side")]
    ImageSize { width: u32, height: u32 },
}

impl Camera {
    /// The right, up and forward unit vectors.
    pub fn basis(&self) -> (DVec3, DVec3, DVec3) {
        let f = (self.target - self.origin).normalize();
        let r = f.cross(self.up).normalize();
        let u = r.cross(f);
        (r, u, f)
    }

    /// Checks that the camera defines a basis and an image.
    pub fn validate(&self) -> Result<(), CameraError> {
        let (r, u, f) = self.basis();
        if !(r.is_finite() && u.is_finite() && f.is_finite()) {
            return Err(CameraError::NoBasis);
        }
        // Nearly along the view, `up` leaves the roll to rounding: refused, with its angle.
        let angle = f.angle_between(self.up.normalize()).to_degrees();
        let off = angle.min(180.0 - angle);
        if !(off >= MIN_UP_ANGLE_DEG) {
            return Err(CameraError::UpAlongView { off });
        }
        if !(self.fov_y_deg > 0.0 && self.fov_y_deg < 179.0) {
            return Err(CameraError::FieldOfView { fov: self.fov_y_deg });
        }
        if self.width == 0 || self.height == 0 || self.width > 1 << 16 || self.height > 1 << 16 {
            return Err(CameraError::ImageSize { width: self.width, height: self.height });
        }
        Ok(())
    }

    /// World to camera space.
    pub fn camera_from_world(&self) -> DMat4 {
        let (r, u, f) = self.basis();
        let rot = DMat4::from_cols(
            DVec4::new(r.x, u.x, f.x, 0.0),
            DVec4::new(r.y, u.y, f.y, 0.0),
            DVec4::new(r.z, u.z, f.z, 0.0),
            DVec4::W,
        );
        rot * DMat4::from_translation(-self.origin)
    }

    /// `tan(fov_y / 2)`.
    pub fn tan_half_fov(&self) -> f64 {
        (self.fov_y_deg.to_radians() * 0.5).tan()
    }

    /// Focal length in pixels: a unit length at depth 1 spans this many pixels.
    pub fn focal_px(&self) -> f64 {
        f64::from(self.height) / (2.0 * self.tan_half_fov())
    }

    /// The near clipping depth, small against the distance to the target so that
    /// scenes of any scale clip the same way.
    pub fn near(&self) -> f64 {
        (self.target - self.origin).length() * NEAR_FRACTION
    }

    /// The raster projection of a camera-space point (valid for `p.z > 0`).
    pub fn raster_projection(&self) -> RasterProjection {
        RasterProjection {
            focal: self.focal_px() as f32,
            center: Vec2::new(self.width as f32 * 0.5, self.height as f32 * 0.5),
        }
    }

    /// The OpenEXR `worldToNDC` matrix: x and y in [-1, 1] across the screen
    /// window after the divide by w = depth; z/w = 1 − near/depth.
    pub fn ndc_from_world(&self) -> DMat4 {
        let t = self.tan_half_fov();
        let a = f64::from(self.width) / f64::from(self.height);
        let n = self.near();
        let ndc_from_camera = DMat4::from_cols(
            DVec4::new(1.0 / (t * a), 0.0, 0.0, 0.0),
            DVec4::new(0.0, 1.0 / t, 0.0, 0.0),
            DVec4::new(0.0, 0.0, 1.0, 1.0),
            DVec4::new(0.0, 0.0, -n, 0.0),
        );
        ndc_from_camera * self.camera_from_world()
    }

    /// Rebuilds a camera from OpenEXR `worldToCamera` and `worldToNDC` matrices (as
    /// written by [`camera_from_world`](Self::camera_from_world) and
    /// [`ndc_from_world`](Self::ndc_from_world), or by another renderer using the same
    /// conventions) and an image size.
    pub fn from_exr_matrices(
        camera_from_world: DMat4,
        ndc_from_world: DMat4,
        width: u32,
        height: u32,
    ) -> Option<Camera> {
        let world_from_camera = camera_from_world.inverse();
        let origin = world_from_camera.transform_point3(DVec3::ZERO);
        let forward = world_from_camera.transform_vector3(DVec3::Z).normalize();
        let up = world_from_camera.transform_vector3(DVec3::Y).normalize();
        let ndc_from_camera = ndc_from_world * world_from_camera;
        // y_ndc · w = y / t with w = depth: the (1, 1) entry is 1/t.
        let inv_t = ndc_from_camera.y_axis.y;
        let camera = Camera {
            origin,
            target: origin + forward,
            up,
            fov_y_deg: (2.0 * (1.0 / inv_t).atan()).to_degrees(),
            width,
            height,
        };
        camera.validate().ok().map(|()| camera)
    }
}

/// Camera space → raster space for a perspective camera.
#[derive(Clone, Copy, Debug)]
pub struct RasterProjection {
    pub focal: f32,
    pub center: Vec2,
}

impl RasterProjection {
    #[inline]
    pub fn project(&self, p: Vec3) -> Vec2 {
        let inv_z = 1.0 / p.z;
        Vec2::new(self.center.x + p.x * inv_z * self.focal, self.center.y - p.y * inv_z * self.focal)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(serde::Deserialize)]
    struct Vectors {
        cameras: Vec<Case>,
    }
    #[derive(serde::Deserialize)]
    struct Case {
        camera: CameraJson,
        points: Vec<PointJson>,
    }
    #[derive(serde::Deserialize)]
    struct CameraJson {
        origin: [f64; 3],
        target: [f64; 3],
        up: [f64; 3],
        fov_y_deg: f64,
        width: u32,
        height: u32,
    }
    #[derive(serde::Deserialize)]
    struct PointJson {
        world: [f64; 3],
        x: f64,
        y: f64,
        z: f64,
    }

    #[test]
    fn projects_the_shared_test_vectors() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/data/camera_vectors.json");
        let text = std::fs::read_to_string(path)
            .unwrap_or_else(|e| panic!("{path}: {e} (the camera test vectors are in data/ of the repository)"));
        let vectors: Vectors = serde_json::from_str(&text).unwrap();
        assert_eq!(vectors.cameras.len(), 3);
        for case in vectors.cameras {
            let c = case.camera;
            let camera = Camera {
                origin: c.origin.into(),
                target: c.target.into(),
                up: c.up.into(),
                fov_y_deg: c.fov_y_deg,
                width: c.width,
                height: c.height,
            };
            let m = camera.camera_from_world();
            let focal = camera.focal_px();
            for p in case.points {
                let q = m.transform_point3(DVec3::from(p.world));
                let x = f64::from(camera.width) * 0.5 + q.x / q.z * focal;
                let y = f64::from(camera.height) * 0.5 - q.y / q.z * focal;
                assert!((q.z - p.z).abs() < 1e-9, "depth {} vs {}", q.z, p.z);
                assert!((x - p.x).abs() < 1e-6 && (y - p.y).abs() < 1e-6, "({x}, {y}) vs ({}, {})", p.x, p.y);
                let r = camera.raster_projection().project(q.as_vec3());
                assert!((f64::from(r.x) - p.x).abs() < 1e-3 && (f64::from(r.y) - p.y).abs() < 1e-3);
            }
        }
    }

    #[test]
    fn an_up_nearly_along_the_view_is_refused_with_its_angle() {
        let camera = |up: DVec3| Camera {
            origin: DVec3::ZERO,
            target: DVec3::new(0.0, -1.0, 0.0),
            up,
            fov_y_deg: 40.0,
            width: 64,
            height: 64,
        };
        // 0.3° from straight down (looking down, up = +y tilted by 0.3°).
        let near = DVec3::new(0.3f64.to_radians().sin(), 0.3f64.to_radians().cos(), 0.0);
        let e = camera(near).validate().unwrap_err().to_string();
        assert!(e.contains("0.300°") && e.contains("at least 1°"), "{e}");
        assert!(camera(DVec3::Y).validate().is_err());
        assert!(camera(DVec3::Z).validate().is_ok());
        let tilted = DVec3::new(2f64.to_radians().sin(), 2f64.to_radians().cos(), 0.0);
        assert!(camera(tilted).validate().is_ok());
    }

    #[test]
    fn exr_matrices_round_trip_the_camera() {
        let camera = Camera {
            origin: DVec3::new(1.0, 2.0, 3.0),
            target: DVec3::new(0.0, 0.5, 0.0),
            up: DVec3::new(0.1, 1.0, 0.0),
            fov_y_deg: 35.0,
            width: 640,
            height: 360,
        };
        let back = Camera::from_exr_matrices(camera.camera_from_world(), camera.ndc_from_world(), 640, 360).unwrap();
        let p = DVec3::new(0.3, -0.2, 0.7);
        let a = camera.camera_from_world().transform_point3(p);
        let b = back.camera_from_world().transform_point3(p);
        assert!((a - b).length() < 1e-9);
        assert!((back.fov_y_deg - 35.0).abs() < 1e-9);
    }
}
