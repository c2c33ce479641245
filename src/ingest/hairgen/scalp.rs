//! Where strands grow: roots spread evenly over a cap of the head ellipsoid.
//!
//! Input: the head (centre, radii), the cap's polar range and the strand count.
//! Output: for strand i, a root on the ellipsoid, its outward normal and its place
//! in the cap (for layering). Cost: O(1) per root after an O(TABLE) setup.
//!
//! The roots are a Fibonacci lattice: strand i sits at `u = (i + 1/2)/N` down the
//! cap and `v = frac(i / phi)` round it, jittered by a fraction of the lattice
//! spacing with the strand's own random numbers. Polar angle is measured from +Y
//! (the top of the head), azimuth from +Z, the way the face looks.
//!
//! The face stays bare: in front the cap's lower edge rises to [`FACE_POLAR_DEG`]
//! (a forehead hairline), blending back to `scalp_max_polar_deg` at the sides, so a
//! cap that reaches below the ears does not grow hair on the face. The azimuth is
//! warped by the inverse of the cap's area per azimuth (a small table) so the
//! density stays even where the cap is cut.
//!
//! Evenness holds on the unit sphere; scaling to the ellipsoid stretches it by the
//! radii ratios, which is invisible for head-like ellipsoids.

use super::rng::Rng;
use glam::Vec3;

/// The polar angle (from the top) of the hairline straight in front of the face.
pub const FACE_POLAR_DEG: f32 = 55.0;
/// Half-width (azimuth from the front) where the hairline is fully raised, and
/// where it is back at the cap's edge.
const FACE_INNER_DEG: f32 = 30.0;
const FACE_OUTER_DEG: f32 = 80.0;
/// Bins of the azimuth warp table.
const TABLE: usize = 512;
/// Root jitter as a fraction of the lattice spacing (below 1/2 keeps neighbours apart).
const JITTER: f64 = 0.35;

/// 1 / golden ratio: the lattice's turn per strand.
const INV_PHI: f64 = 0.618_033_988_749_894_8;

/// One root.
#[derive(Clone, Copy, Debug)]
pub struct Root {
    pub position: Vec3,
    /// Outward unit normal of the ellipsoid at `position`.
    pub normal: Vec3,
    /// 0 at the cap's top edge, 1 at its lower edge.
    pub depth: f32,
}

/// The cap and its precomputed azimuth warp.
pub struct Scalp {
    center: Vec3,
    radii: Vec3,
    cos_min: f64,
    max_polar: f64,
    /// `cdf[k]`: the cap's area share of azimuths below `k / TABLE` of a turn.
    cdf: Vec<f64>,
    count: u64,
    spacing: f64,
}

impl Scalp {
    pub fn new(center: Vec3, radii: Vec3, min_polar_deg: f32, max_polar_deg: f32, count: u64) -> Scalp {
        let (min_polar, max_polar) = (f64::from(min_polar_deg).to_radians(), f64::from(max_polar_deg).to_radians());
        let cos_min = min_polar.cos();
        let mut scalp =
            Scalp { center, radii, cos_min, max_polar, cdf: Vec::with_capacity(TABLE + 1), count, spacing: 0.0 };
        let mut total = 0.0;
        scalp.cdf.push(0.0);
        for k in 0..TABLE {
            let azimuth = (k as f64 + 0.5) / TABLE as f64 * std::f64::consts::TAU;
            total += (cos_min - scalp.lower_edge(azimuth).cos()).max(0.0);
            scalp.cdf.push(total);
        }
        if total > 0.0 {
            scalp.cdf.iter_mut().for_each(|c| *c /= total);
        } else {
            // A degenerate cap (min == max): spread the roots evenly round the ring.
            scalp.cdf.iter_mut().enumerate().for_each(|(k, c)| *c = k as f64 / TABLE as f64);
        }
        scalp.spacing = 1.0 / (count.max(1) as f64).sqrt();
        scalp
    }

    /// The polar angle of the cap's lower edge at `azimuth` (radians from +Z).
    fn lower_edge(&self, azimuth: f64) -> f64 {
        let face = f64::from(FACE_POLAR_DEG).to_radians();
        if self.max_polar <= face {
            return self.max_polar;
        }
        let (inner, outer) =
            (f64::from(FACE_INNER_DEG).to_radians().cos(), f64::from(FACE_OUTER_DEG).to_radians().cos());
        let t = ((azimuth.cos() - outer) / (inner - outer)).clamp(0.0, 1.0);
        let w = t * t * (3.0 - 2.0 * t);
        self.max_polar - (self.max_polar - face) * w
    }

    /// The azimuth (radians) whose area share is `v` in [0, 1].
    fn azimuth_at(&self, v: f64) -> f64 {
        let k = self.cdf.partition_point(|&c| c <= v).clamp(1, TABLE) - 1;
        let (lo, hi) = (self.cdf[k], self.cdf[k + 1]);
        let f = if hi > lo { ((v - lo) / (hi - lo)).clamp(0.0, 1.0) } else { 0.5 };
        (k as f64 + f) / TABLE as f64 * std::f64::consts::TAU
    }

    /// The root of strand `index`, drawing its jitter from `rng`.
    pub fn root(&self, index: u64, rng: &mut Rng) -> Root {
        let n = self.count.max(1) as f64;
        let u = ((index as f64 + 0.5) / n + (rng.unit_f64() - 0.5) * JITTER * self.spacing).clamp(0.0, 1.0);
        let v = (index as f64 * INV_PHI + (rng.unit_f64() - 0.5) * JITTER * self.spacing).rem_euclid(1.0);
        let azimuth = self.azimuth_at(v);
        let cos_max = self.lower_edge(azimuth).cos().min(self.cos_min);
        let cos_polar = self.cos_min - u * (self.cos_min - cos_max);
        let sin_polar = (1.0 - cos_polar * cos_polar).max(0.0).sqrt();
        let s = Vec3::new((sin_polar * azimuth.sin()) as f32, cos_polar as f32, (sin_polar * azimuth.cos()) as f32);
        Root { position: self.center + self.radii * s, normal: (s / self.radii).normalize_or(Vec3::Y), depth: u as f32 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Polar angle (degrees from +Y) of `p` on the ellipsoid's unit-sphere parametrisation.
    fn polar_deg(center: Vec3, radii: Vec3, p: Vec3) -> f32 {
        let s = ((p - center) / radii).normalize_or(Vec3::Y);
        s.y.clamp(-1.0, 1.0).acos().to_degrees()
    }

    fn roots(scalp: &Scalp, n: u64) -> Vec<Root> {
        (0..n).map(|i| scalp.root(i, &mut Rng::for_strand(1, i))).collect()
    }

    #[test]
    fn roots_lie_on_the_cap_and_off_the_face() {
        let (c, r) = (Vec3::new(0.0, 1.0, 0.0), Vec3::new(0.09, 0.11, 0.1));
        let scalp = Scalp::new(c, r, 10.0, 110.0, 5000);
        for root in roots(&scalp, 5000) {
            let q = (root.position - c) / r;
            assert!((q.length() - 1.0).abs() < 1e-5);
            let polar = polar_deg(c, r, root.position);
            assert!((10.0 - 1e-3..=110.0 + 1e-3).contains(&polar), "polar {polar}");
            let front = q.z / (q.x * q.x + q.z * q.z).sqrt();
            if front > FACE_INNER_DEG.to_radians().cos() {
                assert!(polar <= FACE_POLAR_DEG + 1e-3, "hair on the face at polar {polar}");
            }
            assert!(root.normal.dot(q) > 0.0);
        }
    }

    #[test]
    fn roots_are_spread_evenly_by_area() {
        // On a sphere cap without the face cut, equal-area halves hold equal counts.
        let scalp = Scalp::new(Vec3::ZERO, Vec3::ONE, 0.0, 50.0, 20_000);
        let rs = roots(&scalp, 20_000);
        let cos_mid = f32::midpoint(1.0, 50f32.to_radians().cos());
        let upper = rs.iter().filter(|r| r.position.y > cos_mid).count();
        assert!((upper as i64 - 10_000).abs() < 200, "{upper} of 20000 in the upper half");
        let east = rs.iter().filter(|r| r.position.x > 0.0).count();
        assert!((east as i64 - 10_000).abs() < 200, "{east} of 20000 in the east half");
    }
}
