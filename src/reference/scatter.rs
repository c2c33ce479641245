//! Multiple scattering inside physical hair for the reference renderer: a path
//! traced from each camera hit on a `model = "physical"` fibre through the hair.
//!
//! Input: the camera hit's shading point (its tube's axis point, tangent, the
//! direction to the eye) and its far-field fibre, a per-sample seed and the bounce
//! limit. Output: the radiance carried to the eye by light that scattered at 2 or
//! more hair vertices, to be added to the single-scattering term that
//! [`crate::shading::shade_fibre`] gives at the camera hit (bounce 1: unchanged,
//! so `max_bounces = 1` is today's reference bit for bit — nothing is added).
//!
//! Method: at each hair vertex the next direction is drawn from the fibre's own
//! lobe sampler ([`crate::shading::fibre::Fibre::sample`]) at an offset `h`
//! uniform over [−1, 1] — the far field is `½∫ f(h) dh`, so drawing `h` with the
//! direction makes `f(h)·cos θ / pdf(h)` an unbiased estimate of the far field's
//! integral, the same lobe the direct term shades with. The ray leaves the tube's
//! axis point and skips the segment and its neighbours (its own tube, as shadow
//! rays do); where it meets another physical fibre, next event estimation adds
//! each light through the far field with one shadow ray per light (the camera
//! hit's lighting code, [`crate::shading::shade_fibre`], with no ambient). After
//! [`ROULETTE_AFTER`] vertices Russian roulette ends a path with probability
//! `1 − min(1, max channel of the throughput)` and divides the survivors by their
//! survival probability, so the estimate stays unbiased.
//!
//! What ends a path: the bounce limit, roulette, a zero or non-finite sample, a
//! miss (ambient is the unoccluded `La·albedo` of the first vertex, already the
//! whole sphere's, so escaping paths add nothing), or a hit on a surface or on a
//! Kajiya–Kay strand (only physical fibres scatter; Kajiya–Kay hair and objects
//! keep their direct lighting and here act as absorbers).
//!
//! Invariants: deterministic — every random number is a hash of the pixel, the
//! sample, the vertex and its use; every output finite (non-finite terms are
//! dropped). Cost: per extra vertex one bounce ray and one shadow ray per shadowed
//! light; paths on blond hair reach the limit most often.
//!
//! Rejected: evaluating each vertex at the tube's actual `h` (from the hit point)
//! — the camera hit uses the far field, so the first bounce would shade with a
//! different lobe than single scattering and `max_bounces = 1` would no longer be
//! the single-scattering reference.

use super::{Hit, Ray, Skip, World, hash, intersect, slab, unit};
use crate::shading::fibre::finite_or_zero;
use crate::shading::shade_fibre;
use glam::{DVec3, Vec3};

/// Default `max_bounces`: where the blond patch's mean luminance is within 1 % of
/// 64 bounces (`docs/accuracy.md`, multiple scattering).
pub const DEFAULT_MAX_BOUNCES: u32 = 16;
/// Largest accepted `max_bounces`.
pub const MAX_BOUNCES: u32 = 1024;
/// Vertices shaded before Russian roulette may end a path.
pub const ROULETTE_AFTER: u32 = 3;

/// A hair vertex of a path.
#[derive(Clone, Copy)]
pub(super) struct Vertex {
    /// The tube's axis point nearest the hit: where the next rays start.
    pub axis: DVec3,
    pub tangent: Vec3,
    /// Unit direction back along the path (towards the eye for the camera hit).
    pub wo: Vec3,
    pub tube: u32,
}

impl World {
    /// The light scattered at vertices 2..=`max_bounces` of the path from the
    /// camera hit `first`, seeded by `seed`. Zero when `max_bounces ≤ 1`.
    pub(super) fn multiple_scattering(
        &self,
        first: Vertex,
        seed: u64,
        max_bounces: u32,
        shadow_rays: &mut u64,
    ) -> Vec3 {
        let mut sum = Vec3::ZERO;
        let mut throughput = Vec3::ONE;
        let mut v = first;
        for vertex in 1..max_bounces {
            let Some(far) = self.fibres[self.tubes[v.tube as usize].strand as usize].as_deref() else {
                break;
            };
            let key = hash(seed, u64::from(vertex));
            let r = |k: u64| unit(hash(key, k)) as f32;
            let (u, w) = v.tangent.any_orthonormal_pair();
            let local = Vec3::new(v.wo.dot(v.tangent), v.wo.dot(u), v.wo.dot(w));
            let h = 2.0 * r(0) - 1.0;
            let s = far.fibre.sample(h, local, [r(1), r(2), r(3), r(4)]);
            if s.pdf.is_nan() || s.pdf <= 0.0 || s.pdf.is_infinite() {
                break;
            }
            throughput *= s.value / s.pdf;
            if !throughput.is_finite() {
                break;
            }
            if vertex >= ROULETTE_AFTER {
                let survive = throughput.max_element().min(1.0);
                if survive <= 0.0 || r(5) >= survive {
                    break;
                }
                throughput /= survive;
            }
            let dir = (v.tangent * s.wi.x + u * s.wi.y + w * s.wi.z).as_dvec3().normalize_or_zero();
            if dir == DVec3::ZERO {
                break;
            }
            let tb = &self.tubes[v.tube as usize];
            let ray = Ray { origin: v.axis, dir };
            let Some(Hit::Hair { t, tube }) =
                self.nearest_skipping(&ray, Skip::Strand { strand: tb.strand, index: tb.index })
            else {
                break;
            };
            let next = &self.tubes[tube as usize];
            let Some(next_far) = self.fibres[next.strand as usize].as_deref() else {
                break;
            };
            let p = ray.origin + ray.dir * t;
            let (a, b) = (next.a.as_dvec3(), next.b.as_dvec3());
            let tangent = (b - a).normalize_or_zero().as_vec3();
            let (_, axis) = intersect::closest_on_segment(a, b, p);
            let skip = Skip::Strand { strand: next.strand, index: next.index };
            let wo = (-ray.dir).as_vec3();
            let light_sample = |l: usize| {
                let k = hash(key, 16 + 2 * l as u64);
                (unit(k), unit(hash(k, 1)))
            };
            let direct = shade_fibre(next_far, Vec3::ZERO, tangent, wo, p.as_vec3(), &self.lights, |l| {
                self.light_visibility(l, axis, skip, light_sample(l), shadow_rays)
            });
            sum += finite_or_zero(throughput * direct);
            v = Vertex { axis, tangent, wo, tube };
        }
        finite_or_zero(sum)
    }

    /// The nearest hit along a ray leaving a hair's axis, its own tube skipped.
    fn nearest_skipping(&self, ray: &Ray, skip: Skip) -> Option<Hit> {
        let slab = slab(ray);
        let mut best: Option<Hit> = None;
        let mut best_t = f64::INFINITY;
        let f32_bound = |t: f64| {
            if t.is_finite() { (t * (1.0 + 1e-6)) as f32 + 1e-30 } else { f32::INFINITY }
        };
        let mut bound = f32::INFINITY;
        self.hair_bvh.visit(&slab, 0.0, &mut bound, |i, bound| {
            if !self.skipped(skip, i)
                && let Some(t) = self.tube_hit(i, ray, 0.0, best_t)
            {
                best_t = t;
                best = Some(Hit::Hair { t, tube: i });
                *bound = f32_bound(t);
            }
            false
        });
        let mut bound = f32_bound(best_t);
        self.tri_bvh.visit(&slab, 0.0, &mut bound, |i, bound| {
            if let Some((t, u, v)) = self.tri_hit(i, ray, 0.0, best_t) {
                best_t = t;
                best = Some(Hit::Surface { t, tri: i, u, v });
                *bound = f32_bound(t);
            }
            false
        });
        best
    }
}
