//! Growing one strand: a guide curve bent by gravity and kept off the head, plus
//! a wave or curl displaced across it.
//!
//! Input: validated [`HairParams`], a strand index and its point count. Output: the
//! strand's points and radii appended to caller-owned buffers (which the caller
//! reuses: no allocation per strand once they have grown), and its colour. Cost: O(points), a few square
//! roots and one sine per point.
//!
//! Invariants: the root is on the head ellipsoid inside the scalp cap; every other
//! point is outside the ellipsoid grown by [`SHELL_MIN`] of the head's mean radius;
//! the root radius is exactly `radius`. Everything is a function of `(seed, index)`.
//!
//! The guide starts along the scalp normal, leaned (in proportion to gravity) along
//! a combing direction: away from a centre parting that runs from the forehead to
//! the crown, and down and back elsewhere, so hair falls beside the face instead of
//! over it. Each step turns the direction toward -Y by `1 - exp(-gravity *
//! BEND_PER_METRE * step)`, which makes the curve independent of the point count.
//! A guide point inside the head grown by the strand's shell is pushed out radially
//! (in the ellipsoid's own coordinates) and the direction follows, so hair slides
//! over the head. The shell is thicker for roots higher on the cap, so hair from the
//! crown lies over hair from below (volume, and fewer strands crossing).

use super::rng::Rng;
use super::scalp::Scalp;
use super::{HairParams, Style};
use glam::Vec3;
use std::f32::consts::TAU;

/// Gravity's turning rate at `gravity = 1`, per metre of strand.
const BEND_PER_METRE: f32 = 18.0;
/// How far (per unit of gravity) the root direction leans from the normal into the combing direction.
const COMB: f32 = 1.4;
/// The innermost and the extra (crown) offset of strands off the head, in head radii.
pub const SHELL_MIN: f32 = 0.01;
const SHELL_SPAN: f32 = 0.09;
/// The fraction of the strand over which a wave grows from nothing to full amplitude.
const WAVE_RAMP: f32 = 0.2;
/// Per-channel colour variation relative to the overall brightness variation.
const TINT: f32 = 0.3;

/// Everything derived from the parameters once, shared by all strands.
pub struct Grower {
    params: HairParams,
    center: Vec3,
    radii: Vec3,
    scale: f32,
    scalp: Scalp,
}

impl Grower {
    pub fn new(params: &HairParams) -> Grower {
        let (center, radii) = (Vec3::from(params.head_center), Vec3::from(params.head_radii));
        let scalp = Scalp::new(center, radii, params.scalp_min_polar_deg, params.scalp_max_polar_deg, params.strands);
        Grower { params: params.clone(), center, radii, scale: (radii.x + radii.y + radii.z) / 3.0, scalp }
    }

    /// Grows strand `index` with `count` (>= 2) points, appending them to `points` and `radii`.
    pub fn strand(&self, index: u64, count: u32, points: &mut Vec<Vec3>, radii: &mut Vec<f32>) -> Option<[f32; 3]> {
        let p = &self.params;
        let mut rng = Rng::for_strand(p.seed, index);
        // The order of the draws below is part of the file format's stability: keep it.
        let root = self.scalp.root(index, &mut rng);
        let length = p.length * (1.0 + p.length_jitter * rng.signed());
        let shell = self.scale * (SHELL_MIN + SHELL_SPAN * (1.0 - root.depth) * rng.unit());
        let lean = random_unit(&mut rng) * p.jitter;
        let phase = rng.unit() * TAU;
        let wave_axis = random_unit(&mut rng);
        let colour = p.colour.map(|c| jitter_colour(c, p.colour_jitter, &mut rng));

        let step = length / (count - 1) as f32;
        let bend = 1.0 - (-p.gravity * BEND_PER_METRE * step).exp();
        let shell_radii = self.radii + Vec3::splat(shell);
        let floor_radii = self.radii + Vec3::splat(self.scale * SHELL_MIN);
        let mut dir = (root.normal + comb(root.normal) * (p.gravity * COMB) + lean).normalize_or(root.normal);
        let mut across = (wave_axis - dir * dir.dot(wave_axis)).normalize_or(dir.any_orthonormal_vector());
        let mut guide = root.position;

        points.push(root.position);
        radii.push(p.radius);
        for k in 1..count {
            let t = k as f32 / (count - 1) as f32;
            dir = dir.lerp(Vec3::NEG_Y, bend).normalize_or(dir);
            let next = push_out(guide + dir * step, self.center, shell_radii);
            dir = (next - guide).normalize_or(dir);
            guide = next;
            across = (across - dir * dir.dot(across)).normalize_or(dir.any_orthonormal_vector());
            let offset = self.wave(t, phase, dir, across);
            points.push(push_out(guide + offset, self.center, floor_radii));
            radii.push(p.radius * (1.0 + (p.tip_radius_scale - 1.0) * t));
        }
        colour
    }

    /// The displacement across the guide at parameter `t` along the strand.
    fn wave(&self, t: f32, phase: f32, dir: Vec3, across: Vec3) -> Vec3 {
        let p = &self.params;
        if p.style == Style::Straight || p.wave_amplitude == 0.0 {
            return Vec3::ZERO;
        }
        let ramp = (t / WAVE_RAMP).min(1.0);
        let amplitude = p.wave_amplitude * ramp * ramp * (3.0 - 2.0 * ramp);
        let angle = TAU * p.wave_frequency * t + phase;
        match p.style {
            Style::Wavy => across * (amplitude * angle.sin()),
            Style::Curly => (across * angle.cos() + dir.cross(across) * angle.sin()) * amplitude,
            Style::Straight => Vec3::ZERO,
        }
    }
}

/// The combing direction at a root with outward normal `n`, tangent to the scalp:
/// sideways away from a centre parting on the front and top, down and back elsewhere.
fn comb(n: Vec3) -> Vec3 {
    let side = if n.x >= 0.0 { 0.9 } else { -0.9 } * (n.y + n.z).clamp(0.0, 1.0);
    let flow = Vec3::new(side, -0.6, -0.35);
    (flow - n * n.dot(flow)).normalize_or_zero()
}

/// `p`, moved radially onto the ellipsoid `(center, radii)` if it is inside it.
fn push_out(p: Vec3, center: Vec3, radii: Vec3) -> Vec3 {
    let q = (p - center) / radii;
    let l2 = q.length_squared();
    if l2 >= 1.0 {
        return p;
    }
    let l = l2.sqrt();
    let on = if l > 1e-6 { q / l } else { Vec3::Y };
    center + radii * on
}

/// A uniformly random unit vector.
fn random_unit(rng: &mut Rng) -> Vec3 {
    let z = rng.signed();
    let a = rng.unit() * TAU;
    let r = (1.0 - z * z).max(0.0).sqrt();
    Vec3::new(r * a.cos(), r * a.sin(), z)
}

/// `base` with its brightness varied by up to `amount` and each channel by `TINT` of that.
fn jitter_colour(base: [f32; 3], amount: f32, rng: &mut Rng) -> [f32; 3] {
    let brightness = 1.0 + amount * rng.signed();
    base.map(|c| (c * brightness * (1.0 + TINT * amount * rng.signed())).max(0.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn push_out_moves_inside_points_onto_the_surface_only() {
        let (c, r) = (Vec3::new(1.0, 0.0, 0.0), Vec3::new(1.0, 2.0, 3.0));
        let outside = Vec3::new(3.0, 0.0, 0.0);
        assert_eq!(push_out(outside, c, r), outside);
        let moved = push_out(Vec3::new(1.0, 1.0, 0.0), c, r);
        assert!((moved - Vec3::new(1.0, 2.0, 0.0)).length() < 1e-6);
        let centre = push_out(c, c, r);
        assert!((((centre - c) / r).length() - 1.0).abs() < 1e-6);
    }

    #[test]
    fn comb_is_tangent_and_parts_in_the_middle() {
        for n in [Vec3::Y, Vec3::Z, Vec3::new(0.3, 0.8, 0.5).normalize(), Vec3::NEG_Z] {
            let f = comb(n);
            assert!(f.dot(n).abs() < 1e-5);
            assert!((f.length() - 1.0).abs() < 1e-5);
        }
        let left = comb(Vec3::new(-0.1, 0.7, 0.7).normalize());
        let right = comb(Vec3::new(0.1, 0.7, 0.7).normalize());
        assert!(left.x < 0.0 && right.x > 0.0);
    }
}
