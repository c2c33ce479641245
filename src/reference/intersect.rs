//! Exact ray intersection with the reference renderer's primitives, in f64.
//!
//! Input: a ray (origin, unit direction, parameter interval) and a primitive — a
//! hair segment as a *round cone* (two spheres of radii `ra`, `rb` at the segment's
//! ends joined by the cone tangent to both), or a triangle. Output: the ray
//! parameter of the first point where the ray enters the primitive, if it lies in
//! the interval.
//!
//! Why a round cone: consecutive segments of a strand share their end spheres, so a
//! strand is a smooth tube with spherical joints and no cracks or bulges, and a
//! segment of constant radius is an exact capsule. (Where the radius changes, the
//! tangent cone touches each sphere slightly off its end plane, so the surface's
//! radius is the linear interpolation of `ra` and `rb` only up to a term of order
//! `(ra − rb)² / length²`, far below any hair's taper.)
//!
//! Invariants: everything is computed in f64 relative to a point on the ray near
//! the primitive, so a hair a few micrometres thick a metre away (radius / distance
//! ≈ 1e-5) loses no precision; no NaN escapes (degenerate inputs miss). A ray that
//! starts inside a primitive does not hit it. Cost: a few dozen flops per test.

use glam::DVec3;

/// A ray in f64: `origin + t·dir` for `t` in `[t_min, t_max]`, `dir` of unit length.
#[derive(Clone, Copy, Debug)]
pub struct Ray {
    pub origin: DVec3,
    pub dir: DVec3,
}

/// The first `t ≥ t_min` (and `≤ t_max`) at which the ray enters the round cone of
/// spheres `(a, ra)` and `(b, rb)`.
pub fn round_cone(ray: &Ray, a: DVec3, b: DVec3, ra: f64, rb: f64, t_min: f64, t_max: f64) -> Option<f64> {
    if !(ra >= 0.0 && rb >= 0.0) || (ra == 0.0 && rb == 0.0) {
        return None;
    }
    // Move the origin to the foot of `a` on the ray: the quadratics below then work
    // with lengths of the size of the segment, not of the distance to the camera.
    let shift = (a - ray.origin).dot(ray.dir);
    let o = ray.origin + ray.dir * shift;
    let d = ray.dir;
    let (lo, hi) = (t_min - shift, t_max - shift);
    let found = round_cone_local(o, d, a, b, ra, rb)?;
    (found >= lo && found <= hi).then_some(found + shift)
}

/// The entry parameter (of either sign) of the round cone for a ray from `o` along
/// unit `d`, or `None` if the line misses it. The caller rejects entries before its
/// `t_min`, which is how a ray starting inside misses.
fn round_cone_local(o: DVec3, d: DVec3, a: DVec3, b: DVec3, ra: f64, rb: f64) -> Option<f64> {
    let ba = b - a;
    let oa = o - a;
    let ob = o - b;
    let rr = ra - rb;
    let m0 = ba.dot(ba);
    let m1 = ba.dot(oa);
    let m2 = ba.dot(d);
    let m3 = d.dot(oa);
    let m5 = oa.dot(oa);
    let m6 = ob.dot(d);
    let m7 = ob.dot(ob);
    let d2 = m0 - rr * rr;
    if d2 > 0.0 {
        // The cone's body: a quadratic whose first root is the entry point, valid
        // where the contact parameter y falls between the two spheres.
        let k2 = d2 - m2 * m2;
        let k1 = d2 * m3 - m1 * m2 + m2 * rr * ra;
        let k0 = d2 * m5 - m1 * m1 + m1 * rr * ra * 2.0 - m0 * ra * ra;
        let h = k1 * k1 - k0 * k2;
        if k2 > d2 * 1e-12 && h >= 0.0 {
            let t = (-h.sqrt() - k1) / k2;
            let y = m1 - ra * rr + t * m2;
            if y > 0.0 && y < d2 && t.is_finite() {
                return Some(t);
            }
        }
    }
    // The end spheres (one contains the other when d2 ≤ 0; the larger wins).
    let mut best: Option<f64> = None;
    for (oc, mc, r) in [(m3, m5, ra), (m6, m7, rb)] {
        let h = oc * oc - mc + r * r;
        if h > 0.0 {
            let t = -oc - h.sqrt();
            if t.is_finite() && best.is_none_or(|b| t < b) {
                best = Some(t);
            }
        }
    }
    best
}

/// Möller–Trumbore: `(t, u, v)` with the hit at `(1 − u − v)·p0 + u·p1 + v·p2`.
/// Both windings hit.
pub fn triangle(ray: &Ray, p0: DVec3, p1: DVec3, p2: DVec3, t_min: f64, t_max: f64) -> Option<(f64, f64, f64)> {
    let e1 = p1 - p0;
    let e2 = p2 - p0;
    let pv = ray.dir.cross(e2);
    let det = e1.dot(pv);
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let inv = 1.0 / det;
    let tv = ray.origin - p0;
    let u = tv.dot(pv) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let qv = tv.cross(e1);
    let v = ray.dir.dot(qv) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(qv) * inv;
    (t >= t_min && t <= t_max).then_some((t, u, v))
}

/// The point of segment `a`–`b` nearest to `p` and its parameter in [0, 1].
pub fn closest_on_segment(a: DVec3, b: DVec3, p: DVec3) -> (f64, DVec3) {
    let ab = b - a;
    let len2 = ab.length_squared();
    let s = if len2 > 0.0 { ((p - a).dot(ab) / len2).clamp(0.0, 1.0) } else { 0.0 };
    (s, a + ab * s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ray(o: [f64; 3], d: [f64; 3]) -> Ray {
        Ray { origin: DVec3::from(o), dir: DVec3::from(d).normalize() }
    }

    #[test]
    fn a_capsule_is_hit_on_its_side_and_its_caps() {
        let (a, b) = (DVec3::new(-1.0, 0.0, 0.0), DVec3::new(1.0, 0.0, 0.0));
        // Side: straight down onto the axis from y = 5.
        let t = round_cone(&ray([0.3, 5.0, 0.0], [0.0, -1.0, 0.0]), a, b, 0.25, 0.25, 0.0, 1e9);
        assert!((t.unwrap() - 4.75).abs() < 1e-12, "{t:?}");
        // Grazing the side at distance 0.2 from the axis: enters at √(0.25² − 0.2²) before.
        let t = round_cone(&ray([0.3, 5.0, 0.2], [0.0, -1.0, 0.0]), a, b, 0.25, 0.25, 0.0, 1e9);
        assert!((t.unwrap() - (5.0 - 0.15)).abs() < 1e-12, "{t:?}");
        // End-on: the cap sphere at b.
        let t = round_cone(&ray([5.0, 0.0, 0.0], [-1.0, 0.0, 0.0]), a, b, 0.25, 0.25, 0.0, 1e9);
        assert!((t.unwrap() - 3.75).abs() < 1e-12, "{t:?}");
        // Misses.
        assert!(round_cone(&ray([0.3, 5.0, 0.3], [0.0, -1.0, 0.0]), a, b, 0.25, 0.25, 0.0, 1e9).is_none());
        assert!(round_cone(&ray([1.3, 5.0, 0.0], [0.0, -1.0, 0.0]), a, b, 0.25, 0.25, 0.0, 1e9).is_none());
        // Behind the ray, or starting inside: no hit.
        assert!(round_cone(&ray([0.0, 5.0, 0.0], [0.0, 1.0, 0.0]), a, b, 0.25, 0.25, 0.0, 1e9).is_none());
        assert!(round_cone(&ray([0.0, 0.0, 0.0], [0.0, 1.0, 0.0]), a, b, 0.25, 0.25, 0.0, 1e9).is_none());
    }

    #[test]
    fn a_tapered_cone_has_its_radius_between_the_ends() {
        let (a, b) = (DVec3::new(0.0, 0.0, 0.0), DVec3::new(10.0, 0.0, 0.0));
        for x in [2.0, 5.0, 8.0] {
            let t = round_cone(&ray([x, 5.0, 0.0], [0.0, -1.0, 0.0]), a, b, 0.2, 0.1, 0.0, 1e9).unwrap();
            let want = 0.2 + (0.1 - 0.2) * x / 10.0;
            assert!(((5.0 - t) - want).abs() < 1e-4, "x {x}: radius {} vs {want}", 5.0 - t);
        }
        // One sphere swallowing the other: a sphere.
        let t = round_cone(&ray([0.0, 5.0, 0.0], [0.0, -1.0, 0.0]), a, DVec3::new(0.05, 0.0, 0.0), 0.5, 0.1, 0.0, 1e9);
        assert!((t.unwrap() - 4.5).abs() < 1e-12);
    }

    #[test]
    fn thin_hair_far_away_keeps_its_width() {
        // 20 µm radius hair 1000 units away along the ray.
        let (a, b) = (DVec3::new(-0.01, 1000.0, 0.0), DVec3::new(0.01, 1000.0, 0.0));
        let r = 2e-5;
        for (z, hit) in [(0.0, true), (1.9e-5, true), (2.1e-5, false)] {
            let got = round_cone(&ray([0.0, 0.0, z], [0.0, 1.0, 0.0]), a, b, r, r, 0.0, 1e9);
            assert_eq!(got.is_some(), hit, "offset {z}: {got:?}");
        }
    }

    #[test]
    fn triangles_hit_inside_only() {
        let (p0, p1, p2) = (DVec3::ZERO, DVec3::X, DVec3::Y);
        let (t, u, v) = triangle(&ray([0.25, 0.25, 2.0], [0.0, 0.0, -1.0]), p0, p1, p2, 0.0, 1e9).unwrap();
        assert!((t - 2.0).abs() < 1e-12 && (u - 0.25).abs() < 1e-12 && (v - 0.25).abs() < 1e-12);
        assert!(triangle(&ray([0.75, 0.75, 2.0], [0.0, 0.0, -1.0]), p0, p1, p2, 0.0, 1e9).is_none());
        assert!(triangle(&ray([0.25, 0.25, 2.0], [0.0, 0.0, 1.0]), p0, p1, p2, 0.0, 1e9).is_none());
    }
}
