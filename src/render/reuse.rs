//! Reuse across frames: shadow buffers kept while the lights and the geometry
//! hold still, whatever the camera does.
//!
//! Input: each frame's [`Scene`], in any order. Output: the frame's shadows for
//! [`crate::render::render`] with a cache, built or taken from the previous frame,
//! and how many buffers were reused.
//!
//! Two things would tie a shadow buffer to the camera, and both are removed here:
//! - *Fit.* A still fits its views to what the camera sees; here they are fitted
//!   to the whole scene ([`crate::render::shadow::Receivers::Scene`]).
//! - *Render space.* A still builds its buffers in render space (the world
//!   translated so the camera sits at the origin, for f32 precision); here they
//!   are built in *anchor space*, the world translated so the centre of the hair
//!   (or of the objects, without hair) sits at the origin — as precise, since the
//!   anchor lies among the geometry, and fixed while the geometry is. Each frame
//!   then only re-expresses every view in its own render space: `view_from_render
//!   = view_from_anchor · translate(camera origin − anchor)`, composed in f64.
//!
//! Invariant: a reused buffer is bit-identical to the one a fresh build would
//! give for that frame (the build reads nothing of the camera), so a frame's
//! image does not depend on which frame ran before it — split ranges on a farm
//! give the same files as one run. The reuse key is
//! [`crate::render::fingerprint::Fingerprinter::shadow_key`] (lights' placement and
//! shadow settings, transforms and identities of every hair file and mesh); the
//! anchor is a function of the same state.
//!
//! Cost: one hash of the light and geometry state per frame (hair files: header
//! and chunk table only); a rebuild costs what a still's shadow pass costs; a
//! reuse costs a matrix per shadow view. Memory: one frame's shadow buffers,
//! kept between frames.

use crate::ingest::format::FormatError;
use crate::render::fingerprint::Fingerprinter;
use crate::render::setup::FrameSetup;
use crate::render::shadow::{LightShadow, Receivers, ShadowStats};
use crate::scene::{Scene, ShadowSettings};
use glam::{DMat4, DVec3, Mat4};

/// What a sequence keeps from one frame to the next.
pub struct FrameCache {
    reuse: bool,
    key: Option<u64>,
    anchor: DVec3,
    shadows: Vec<Option<LightShadow>>,
    /// Per light, per map: the view in anchor space, as built.
    views: Vec<Vec<Mat4>>,
    fingerprints: Fingerprinter,
}

impl FrameCache {
    /// A cache that reuses shadow buffers when `reuse`, or rebuilds them every frame
    /// (the same camera-independent buffers, for comparison and measurement).
    pub fn new(reuse: bool) -> FrameCache {
        FrameCache {
            reuse,
            key: None,
            anchor: DVec3::ZERO,
            shadows: Vec::new(),
            views: Vec::new(),
            fingerprints: Fingerprinter::default(),
        }
    }

    /// Makes [`FrameCache::shadows`] hold `scene`'s shadows in `scene`'s render
    /// space; returns how many shadow buffers were reused rather than built.
    /// `verify`: check hair chunk checksums on their first read (as the render does).
    pub fn prepare(
        &mut self,
        scene: &Scene,
        settings: &[ShadowSettings],
        verify: bool,
        stats: &mut ShadowStats,
    ) -> Result<u32, FormatError> {
        let key = self.fingerprints.shadow_key(scene);
        let reused = self.reuse && self.key == Some(key);
        if !reused {
            self.key = None;
            self.anchor = anchor(scene);
            let mut anchored = scene.clone();
            let c = &mut anchored.camera;
            let forward = c.target - c.origin;
            c.origin = self.anchor;
            c.target = self.anchor + forward;
            let setup = FrameSetup::new(&anchored).verifying(verify);
            // The old buffers go before the new are built, so a rebuild never holds
            // two sets (the memory plan counts one).
            self.shadows = Vec::new();
            self.shadows = crate::render::shadow::build(&setup, settings, Receivers::Scene, true, stats)?;
            self.views = self
                .shadows
                .iter()
                .map(|s| s.iter().flat_map(|s| s.maps.iter().map(|m| m.view.view_from_render)).collect())
                .collect();
            self.key = Some(key);
        }
        let render_from_anchor = DMat4::from_translation(scene.camera.origin - self.anchor);
        for (shadow, views) in self.shadows.iter_mut().zip(&self.views) {
            for (map, view) in shadow.iter_mut().flat_map(|s| s.maps.iter_mut()).zip(views) {
                map.view.view_from_render = (view.as_dmat4() * render_from_anchor).as_mat4();
            }
        }
        Ok(if reused { self.shadows.iter().flatten().map(|s| s.maps.len() as u32).sum() } else { 0 })
    }

    /// The shadows [`FrameCache::prepare`] made ready.
    pub fn shadows(&self) -> &[Option<LightShadow>] {
        &self.shadows
    }
}

/// The centre of the hair's world bounds (of the objects' without hair; the world
/// origin for an empty scene), in f64.
fn anchor(scene: &Scene) -> DVec3 {
    let mut bounds = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
    for h in &scene.hair {
        let b = h.file.header().bounds;
        add_box(&mut bounds, &h.world_from_hair, b.min.as_dvec3(), b.max.as_dvec3());
    }
    if !bounds.0.is_finite() {
        for o in &scene.objects {
            let mut b = crate::geom::Bounds::EMPTY;
            o.mesh.positions.iter().for_each(|p| b.extend(*p));
            add_box(&mut bounds, &o.world_from_object, b.min.as_dvec3(), b.max.as_dvec3());
        }
    }
    let (lo, hi) = bounds;
    if lo.is_finite() && hi.is_finite() { (lo + hi) * 0.5 } else { DVec3::ZERO }
}

/// Grows `bounds` by the corners of the box `min..max` moved by `m`.
fn add_box(bounds: &mut (DVec3, DVec3), m: &DMat4, min: DVec3, max: DVec3) {
    if !(min.is_finite() && max.is_finite()) {
        return;
    }
    for i in 0..8 {
        let c = DVec3::new(
            if i & 1 == 0 { min.x } else { max.x },
            if i & 2 == 0 { min.y } else { max.y },
            if i & 4 == 0 { min.z } else { max.z },
        );
        let p = m.transform_point3(c);
        bounds.0 = bounds.0.min(p);
        bounds.1 = bounds.1.max(p);
    }
}
