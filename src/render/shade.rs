//! Shading a group of hair points: every light's shadow lookups in the order of
//! that light's texels, then each point's colour.
//!
//! Input: the points of whole strands (render space, with their tangents, radii
//! and colours), at most about [`GROUP_POINTS`] at a time, gathered by
//! [`crate::render::project`]; the lights' shadows. Output: each point's colour,
//! the same bits as shading the points one by one in strand order (each lookup is
//! the same function of its point; only the order they are made in changes).
//!
//! Why the order: a deep-opacity lookup reads about sixteen texels of a map that
//! is tens of megabytes per light (1024² texels, 40 bytes each with the default
//! four layers). Along a strand consecutive points lie tens of texels apart in a
//! light's view, so in strand order nearly every texel read is a cache miss
//! (measured with `perf annotate` on the paper scene: three quarters of the
//! lookups' samples on the two loads of a texel's depths and layers, the lookups a
//! quarter of the frame). Sorted by the 4×4-texel block they start in (Morton
//! order, so that neighbouring blocks stay near), lookups of nearby points of the
//! group share their texels' cache lines.
//!
//! Cost: per light and group, a sort of one 64-bit key per point that light
//! reaches; `lights × 8` bytes per point for the light values.

use crate::render::setup::FrameSetup;
use crate::render::shadow::{LightShadow, Receiver};
use crate::scene::HairLayer;
use crate::shading::dual::{LightThroughHair, shade_fibre_dual};
use crate::shading::{Material, shade_fibre, shade_hair};
use glam::Vec3;

/// Points gathered before a group is shaded: enough that a light's lookups
/// revisit the texels they read (about 1,800 strands of the paper's hair), few
/// enough that a worker's group stays a few megabytes.
pub const GROUP_POINTS: usize = 32_768;

/// Bytes of a group's point, its light values and its sort key, per light; the
/// memory plan counts [`GROUP_POINTS`] of these per worker.
pub const fn group_bytes(lights: usize) -> u64 {
    let point = std::mem::size_of::<ShadePoint>();
    let per_light = std::mem::size_of::<LightThroughHair>() + std::mem::size_of::<u64>();
    ((point + lights * per_light) * GROUP_POINTS) as u64
}

/// A point to shade, in render space.
#[derive(Clone, Copy, Debug)]
struct ShadePoint {
    p: Vec3,
    tangent: Vec3,
    /// The hair's radius there (render units), as its shadow lookups take it.
    radius: f32,
    /// Its strand's colour (Kajiya–Kay; the file's colour where the layer uses it).
    colour: Vec3,
}

/// A worker's group of points, reused from group to group.
#[derive(Default)]
pub struct ShadeGroup {
    points: Vec<ShadePoint>,
    /// Per light, then per point: what reaches the point.
    lit: Vec<LightThroughHair>,
    /// A light's lookups in texel order: key in the high half, point in the low.
    order: Vec<u64>,
}

impl ShadeGroup {
    /// The number of points gathered.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn clear(&mut self) {
        self.points.clear();
    }

    /// Adds a point; its colour is the `len()` before the call in [`ShadeGroup::shade`].
    pub fn push(&mut self, p: Vec3, tangent: Vec3, radius: f32, colour: Vec3) {
        self.points.push(ShadePoint { p, tangent, radius, colour });
    }

    /// Shades every point of the group with `layer`'s material, handing each
    /// point's index and colour to `colour`.
    pub fn shade(
        &mut self,
        setup: &FrameSetup<'_>,
        shadows: &[Option<LightShadow>],
        layer: &HairLayer,
        mut colour: impl FnMut(usize, Vec3),
    ) {
        let n = self.points.len();
        let dual = layer.fibre.as_deref().is_some_and(|f| f.multiple_scattering);
        // A light without shadow maps knows nothing of the hair behind: the back
        // term at full strength, as the paper has it.
        self.lit.clear();
        self.lit.resize(setup.lights.len() * n, LightThroughHair { transmittance: 1.0, behind: 1.0 });
        for (l, shadow) in shadows.iter().enumerate() {
            let Some(shadow) = shadow else { continue };
            self.look_up(setup, l, shadow, dual);
        }
        for (j, pt) in self.points.iter().enumerate() {
            let lit = |l: usize| self.lit[l * n + j];
            let (p, t) = (pt.p, pt.tangent);
            let e = (-p).normalize_or(Vec3::Z);
            let c = match layer.fibre.as_deref() {
                None => {
                    let material = Material { colour: pt.colour, ..layer.material };
                    shade_hair(&material, setup.ambient, t, e, p, &setup.lights, |l| lit(l).transmittance)
                }
                Some(fibre) if dual => shade_fibre_dual(fibre, setup.ambient, t, e, p, &setup.lights, lit),
                Some(fibre) => shade_fibre(fibre, setup.ambient, t, e, p, &setup.lights, |l| lit(l).transmittance),
            };
            colour(j, c);
        }
    }

    /// Light `l`'s lookups for the points it reaches, in the order of its texels.
    fn look_up(&mut self, setup: &FrameSetup<'_>, l: usize, shadow: &LightShadow, dual: bool) {
        let n = self.points.len();
        let light = &setup.lights[l];
        self.order.clear();
        for (j, pt) in self.points.iter().enumerate() {
            // Shading asks for a shadow only where the light delivers light.
            if light.incident(pt.p).radiance != Vec3::ZERO {
                self.order.push(u64::from(shadow.texel_order(pt.p)) << 32 | j as u64);
            }
        }
        self.order.sort_unstable();
        let lit = &mut self.lit[l * n..(l + 1) * n];
        for &key in &self.order {
            let pt = &self.points[key as u32 as usize];
            let receiver = Receiver::Hair { radius: pt.radius };
            lit[key as u32 as usize] = if dual {
                let (transmittance, behind) = shadow.visibility_and_behind(pt.p, receiver);
                LightThroughHair { transmittance, behind }
            } else {
                LightThroughHair { transmittance: shadow.visibility(pt.p, receiver), behind: 1.0 }
            };
        }
    }
}
