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
//! quarter of the frame). Sorted by the block of the light's view they fall in
//! (128 × 128 blocks, in Morton order so that neighbouring blocks stay near),
//! lookups of nearby points of the group share their texels' cache lines.
//!
//! Cost: per light and group, a counting sort of the points that light reaches
//! by their block (two passes over the points and one over the blocks' counts);
//! `lights × 8 + 12` bytes per point.

use crate::render::setup::FrameSetup;
use crate::render::shadow::{LightShadow, ORDER_KEYS_PER_MAP, Receiver};
use crate::scene::HairLayer;
use crate::shading::dual::{LightThroughHair, shade_fibre_dual};
use crate::shading::{Material, shade_fibre, shade_hair};
use glam::Vec3;

/// Points gathered (whole strands, the group's and those no drawable segment
/// needs) before a group is shaded: enough that a light's lookups
/// revisit the texels they read (about 1,800 strands of the paper's hair), few
/// enough that a worker's group stays a few megabytes.
pub const GROUP_POINTS: usize = 32_768;

/// Bytes of a worker's group: [`GROUP_POINTS`] points with their light values
/// and sort keys, and the counts of the sort (at most six maps, a point light's
/// cube); the memory plan counts one per worker.
pub const fn group_bytes(lights: usize) -> u64 {
    let point = std::mem::size_of::<ShadePoint>() + std::mem::size_of::<(u32, u32)>() + 4;
    let lit = lights * std::mem::size_of::<LightThroughHair>();
    ((point + lit) * GROUP_POINTS + 4 * (6 * ORDER_KEYS_PER_MAP + 1)) as u64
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
    /// A light's lookups in texel order: each point's key, then the points.
    keys: Vec<(u32, u32)>,
    starts: Vec<u32>,
    order: Vec<u32>,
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

    /// Light `l`'s lookups for the points it reaches, in the order of its texels:
    /// a counting sort by [`LightShadow::texel_order`] (measured with cachegrind
    /// on the paper scene, one light: about 9 million instructions, against 80
    /// million for a comparison sort of 64-bit keys of 4×4-texel blocks, which
    /// ordered the lookups no better).
    fn look_up(&mut self, setup: &FrameSetup<'_>, l: usize, shadow: &LightShadow, dual: bool) {
        let n = self.points.len();
        let light = &setup.lights[l];
        self.keys.clear();
        self.starts.clear();
        self.starts.resize(shadow.texel_order_keys() + 1, 0);
        for (j, pt) in self.points.iter().enumerate() {
            // Shading asks for a shadow only where the light delivers light.
            if light.incident(pt.p).radiance != Vec3::ZERO {
                let key = shadow.texel_order(pt.p);
                self.keys.push((key, j as u32));
                self.starts[key as usize + 1] += 1;
            }
        }
        for k in 1..self.starts.len() {
            self.starts[k] += self.starts[k - 1];
        }
        self.order.clear();
        self.order.resize(self.keys.len(), 0);
        for &(key, j) in &self.keys {
            self.order[self.starts[key as usize] as usize] = j;
            self.starts[key as usize] += 1;
        }
        let lit = &mut self.lit[l * n..(l + 1) * n];
        for &j in &self.order {
            let pt = &self.points[j as usize];
            let receiver = Receiver::Hair { radius: pt.radius };
            lit[j as usize] = if dual {
                let (transmittance, behind) = shadow.visibility_and_behind(pt.p, receiver);
                LightThroughHair { transmittance, behind }
            } else {
                LightThroughHair { transmittance: shadow.visibility(pt.p, receiver), behind: 1.0 }
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::shadow::{Receivers, ShadowStats};

    /// A group shades its points as each point shaded alone, in strand order,
    /// would: the same bits, with real shadows of two lights (one a spot whose
    /// cone leaves some points unlit), for Kajiya–Kay and the physical fibre.
    #[test]
    fn a_group_shades_each_point_as_it_would_alone() {
        let lights = "[[light]]\ntype = \"spot\"\nposition = [0.3, 0.4, 0.5]\ndirection = [-0.3, -0.4, -0.5]\n\
                      cone_deg = 8\nintensity = [3, 3, 3]\n\
                      [[light]]\ntype = \"directional\"\ndirection = [0.5, -0.3, -0.6]\nintensity = [1, 1, 1]\n";
        for material in ["", "material = { model = \"physical\", melanin = 0.3 }\n"] {
            let text = format!(
                "[camera]\norigin = [0, 0, 0.6]\ntarget = [0, 0, 0]\nfov_y_deg = 40\nwidth = 32\nheight = 32\n\
                 {lights}[[hair]]\ngenerate = {{ preset = \"paper\", strands = 400 }}\n{material}"
            );
            let scene = crate::scene::parse(&text, std::path::Path::new("group.toml")).unwrap();
            let setup = FrameSetup::new(&scene);
            let settings: Vec<_> = scene.lights.iter().map(|l| l.shadow.clone()).collect();
            let shadows =
                crate::render::shadow::build(&setup, &settings, Receivers::Scene, false, &mut ShadowStats::default())
                    .unwrap();
            let layer = &scene.hair[0];
            let mut group = ShadeGroup::default();
            let mut points = Vec::new();
            setup.hair[0]
                .for_each_strand(0, &mut Default::default(), |s| {
                    for (i, (&p, &r)) in s.points.iter().zip(s.radii).enumerate() {
                        let t = (s.points[(i + 1).min(s.points.len() - 1)] - s.points[i.saturating_sub(1)]).normalize();
                        group.push(p, t, r, layer.material.colour);
                        points.push((p, t, r));
                    }
                })
                .unwrap();
            let mut colours = vec![Vec3::NAN; points.len()];
            group.shade(&setup, &shadows, layer, |j, c| colours[j] = c);
            let mut unlit = 0;
            for (&(p, t, r), got) in points.iter().zip(&colours) {
                let e = (-p).normalize_or(Vec3::Z);
                let receiver = Receiver::Hair { radius: r };
                let alone = match layer.fibre.as_deref() {
                    None => shade_hair(&layer.material, setup.ambient, t, e, p, &setup.lights, |l| {
                        shadows[l].as_ref().unwrap().visibility(p, receiver)
                    }),
                    Some(fibre) => shade_fibre_dual(fibre, setup.ambient, t, e, p, &setup.lights, |l| {
                        let (transmittance, behind) = shadows[l].as_ref().unwrap().visibility_and_behind(p, receiver);
                        LightThroughHair { transmittance, behind }
                    }),
                };
                assert_eq!(got.to_array().map(f32::to_bits), alone.to_array().map(f32::to_bits), "{p}");
                unlit += usize::from(setup.lights[0].incident(p).radiance == Vec3::ZERO);
            }
            assert!(
                points.len() > 1000 && unlit > 0 && unlit < points.len(),
                "{} points, {unlit} outside the cone",
                points.len()
            );
        }
    }
}
