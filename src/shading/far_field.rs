//! The physical fibre seen from far: [`super::fibre`] averaged over the azimuthal
//! offset `h` ∈ [−1, 1], tabulated once per material.
//!
//! Why average: a shaded point of the fast path is a thin fibre covering a
//! fraction of a pixel, so every `h` of its width contributes equally (the eye
//! ray's offset is uniform over the projected width); the point has no `h` of its
//! own. `Mp` does not depend on `h`, so the average is
//! `f̄·cos θi = Σp Mp(θi, θo') · N̄p(θo, φ)` with `N̄p = ½∫ Ap(h)·Np(φ; h) dh`, a
//! function of the eye's longitudinal angle and of the azimuth difference only —
//! and even in `φ`, since `h → −h` mirrors `Φ`. [`FarField::new`] tabulates `N̄p`
//! for R, TT and TRT on 33 rows of `θo` ∈ [0°, 90°] × 64 bins of `φ` ∈ [0, π],
//! each entry the exact mean of `Np` over its bin (from the trimmed logistic's
//! distribution function, so no `h` node is missed however narrow the lobe)
//! summed over 256 midpoint nodes of `γo` = asin `h` (which makes the integrand
//! smooth at `h` = ±1), plus the residual's `Ā3/(2π)` and the albedo `Σp Āp` per
//! row. [`FarField::value`] interpolates the table bilinearly; four `Mp` are
//! evaluated exactly.
//!
//! Error (measured by `far_field_table_matches_a_fine_h_quadrature`, melanin 0.3,
//! β = 0.3, over 5400 direction pairs): against the same table built from 4096
//! `h` nodes the worst difference is 0.01 % of the lobe's peak for βn ∈ {0.2, 0.3,
//! 0.6}; the white furnace holds to 2·10⁻⁵. Rejected: a fixed 16-node `h`
//! quadrature per shading (as first planned), Np point-sampled — its worst error
//! is 28 % of the peak at βn = 0.2, 2.6 % at 0.3, 0.5 % at 0.6 (narrow TRT
//! caustics alias into bands), at ~16× the cost of the table lookup.
//!
//! Ambient: a uniform ambient `La` scatters to `La·Σp Āp(θo)` exactly (each
//! `Mp·Np` integrates to 1 over the sphere), so ambient is `La` × the row's albedo
//! — the hair's ambient self-occlusion is left out, as with Kajiya–Kay.
//!
//! Dual scattering ([`super::dual`]) reads more per-row tables built here from
//! `N̄p`: the albedo's forward (`|φ| > π/2`) and back halves `af`, `ab`, the
//! lobes' variances averaged by those shares, and `N̄p` averaged over a half
//! circle of azimuths about each bin (another 33 × 64 × 3 RGB entries).
//!
//! Cost: building, 33 × 256 × 3 × 65 logistic distributions, once per material at
//! scene load; a value, four `Mp`, an `acos`, an `atan2` and three bilinear
//! lookups. On `bench/scenes/paper_full_physical.toml` the project+shade stage
//! took 0.96–1.30× Kajiya–Kay's (noisy 2-core machine). Memory: 2 × 33 × 64 × 3 RGB
//! entries, 152 KiB per material.

use super::fibre::{Fibre, FibreParams, finite_or_zero, logistic_cdf, wrap_pi};
use glam::Vec3;
use std::f32::consts::{FRAC_PI_2, PI};

/// Rows of `θo` from 0 to π/2 inclusive.
pub(crate) const ROWS: usize = 33;
/// Bins of `φ` over [0, π].
pub(crate) const BINS: usize = 64;
/// Midpoint nodes of `γo` over (−π/2, π/2).
const H_NODES: usize = 256;

/// The `h`-averaged fibre of one material.
#[derive(Clone, Debug, PartialEq)]
pub struct FarField {
    pub fibre: Fibre,
    /// `N̄p` for p = 0, 1, 2: `[p][row][bin]`.
    azimuthal: Vec<Vec3>,
    /// `Ā3/(2π)` per row.
    residual: [Vec3; ROWS],
    /// `Σp Āp` per row.
    albedo: [Vec3; ROWS],
    /// Dual scattering in the fast path (`multiple_scattering` in the material;
    /// [`super::dual`]).
    pub multiple_scattering: bool,
    /// Per row: the fractions of the albedo scattered forward (`|φ| > π/2`) and
    /// back, `af` and `ab` ([`super::dual`]).
    pub(crate) forward: [Vec3; ROWS],
    pub(crate) back: [Vec3; ROWS],
    /// Per row: the mean longitudinal variance of the forward and the backward
    /// scattering, each lobe's variance weighted by its share (luminance).
    pub(crate) forward_variance: [f32; ROWS],
    pub(crate) back_variance: [f32; ROWS],
    /// `N̄p` averaged over a half circle of azimuths about each bin, `[p][row][bin]`
    /// (p = 0, 1, 2): the lobes for light spread in azimuth by forward scattering.
    pub(crate) spread: Vec<Vec3>,
}

impl FarField {
    pub fn new(params: FibreParams) -> FarField {
        FarField::with_nodes(params, H_NODES)
    }

    /// The table with `nodes` midpoint nodes in `γo` (tests compare node counts).
    pub fn with_nodes(params: FibreParams, nodes: usize) -> FarField {
        let fibre = Fibre::new(params);
        let nodes = nodes.max(2);
        let mut azimuthal = vec![Vec3::ZERO; 3 * ROWS * BINS];
        let mut residual = [Vec3::ZERO; ROWS];
        let mut albedo = [Vec3::ZERO; ROWS];
        let dgamma = PI / nodes as f32;
        let dphi = PI / BINS as f32;
        let s = fibre.logistic_scale();
        let (lo, hi) = (logistic_cdf(-PI, s), logistic_cdf(PI, s));
        let cdf = |x: f32| (logistic_cdf(x, s) - lo) / (hi - lo);
        let mut edges = [0.0f32; BINS + 1];
        for row in 0..ROWS {
            let theta_o = FRAC_PI_2 * row as f32 / (ROWS - 1) as f32;
            let (sin_o, cos_o) = theta_o.sin_cos();
            for k in 0..nodes {
                let gamma = -FRAC_PI_2 + (k as f32 + 0.5) * dgamma;
                // ½∫ dh over [−1, 1] = ½∫ cos γ dγ.
                let weight = 0.5 * gamma.cos() * dgamma;
                let paths = fibre.paths(sin_o, cos_o, gamma.sin());
                for p in 0..3 {
                    let centre = super::fibre::lobe_azimuth(p, paths.gamma_o, paths.gamma_t);
                    for (j, e) in edges.iter_mut().enumerate() {
                        *e = cdf(wrap_pi(j as f32 * dphi - centre));
                    }
                    let out = &mut azimuthal[(p * ROWS + row) * BINS..][..BINS];
                    let a = paths.a[p] * (weight / dphi);
                    for (j, o) in out.iter_mut().enumerate() {
                        let (c0, c1) = (edges[j], edges[j + 1]);
                        // A bin that straddles the wrap at ±π takes both ends.
                        let mass = if c1 >= c0 { c1 - c0 } else { 1.0 - c0 + c1 };
                        *o += a * mass;
                    }
                }
                residual[row] += paths.a[3] * (weight / (2.0 * PI));
                albedo[row] += (paths.a[0] + paths.a[1] + paths.a[2] + paths.a[3]) * weight;
            }
        }
        let mut forward = [Vec3::ZERO; ROWS];
        let mut back = [Vec3::ZERO; ROWS];
        let mut forward_variance = [0.0; ROWS];
        let mut back_variance = [0.0; ROWS];
        let mut spread = vec![Vec3::ZERO; 3 * ROWS * BINS];
        for row in 0..ROWS {
            let (mut wf, mut wb, mut vf, mut vb) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
            for p in 0..4 {
                // Each half of [0, π] over both signs of φ: 2·Σ N̄p·dφ.
                let (f, b) = if p < 3 {
                    let t = &azimuthal[(p * ROWS + row) * BINS..][..BINS];
                    let sum = |bins: &[Vec3]| bins.iter().copied().sum::<Vec3>() * (2.0 * dphi);
                    (sum(&t[BINS / 2..]), sum(&t[..BINS / 2]))
                } else {
                    (residual[row] * PI, residual[row] * PI)
                };
                forward[row] += f;
                back[row] += b;
                let (lf, lb) = (super::fibre::luminance(f), super::fibre::luminance(b));
                wf += lf;
                wb += lb;
                vf += lf * fibre.variance(p);
                vb += lb * fibre.variance(p);
            }
            forward_variance[row] = if wf > 0.0 { vf / wf } else { fibre.variance(1) };
            back_variance[row] = if wb > 0.0 { vb / wb } else { fibre.variance(0) };
            for p in 0..3 {
                let t = &azimuthal[(p * ROWS + row) * BINS..][..BINS];
                // φ ↦ N̄p(|φ|): bins reflect at 0 and at π.
                let at = |j: isize| {
                    let j = if j < 0 {
                        -j - 1
                    } else if j >= BINS as isize {
                        2 * BINS as isize - 1 - j
                    } else {
                        j
                    };
                    t[j as usize]
                };
                let half = BINS as isize / 2;
                for b in 0..BINS {
                    let sum: Vec3 = (-half..half).map(|k| at(b as isize + k)).sum();
                    spread[(p * ROWS + row) * BINS + b] = sum / BINS as f32;
                }
            }
        }
        FarField {
            fibre,
            azimuthal,
            residual,
            albedo,
            multiple_scattering: false,
            forward,
            back,
            forward_variance,
            back_variance,
            spread,
        }
    }

    /// Row coordinate of the eye's longitudinal angle.
    #[inline]
    pub(crate) fn row(sin_o: f32, cos_o: f32) -> (usize, f32) {
        let x = sin_o.abs().atan2(cos_o) * ((ROWS - 1) as f32 / FRAC_PI_2);
        let x = x.clamp(0.0, (ROWS - 1) as f32);
        let r = (x as usize).min(ROWS - 2);
        (r, x - r as f32)
    }

    /// `Σp Āp` for the eye at `sin θo`: what a uniform unit ambient scatters back.
    pub fn albedo(&self, sin_o: f32) -> Vec3 {
        let sin_o = sin_o.clamp(-1.0, 1.0);
        let (r, fr) = Self::row(sin_o, (1.0 - sin_o * sin_o).max(0.0).sqrt());
        self.albedo[r].lerp(self.albedo[r + 1], fr)
    }

    /// `f̄(wi, wo)·cos θi` for unit `wi` (to the light) and `wo` (to the eye) about
    /// the unit tangent `t`, in any frame.
    pub fn value(&self, t: Vec3, wi: Vec3, wo: Vec3) -> Vec3 {
        let a = fibre_angles(t, wi, wo);
        self.value_at(a.sin_i, a.cos_i, a.sin_o, a.cos_o, a.phi)
    }

    /// `f̄·cos θi` from the angles, `phi` ∈ [0, π] (the value is even in `φ`).
    pub fn value_at(&self, sin_i: f32, cos_i: f32, sin_o: f32, cos_o: f32, phi: f32) -> Vec3 {
        let (r, fr) = Self::row(sin_o, cos_o);
        let (b, fb) = bin(phi);
        let f = &self.fibre;
        let mut sum = Vec3::ZERO;
        for p in 0..3 {
            let m = f.longitudinal(p, sin_i, cos_i, sin_o, cos_o);
            if m == 0.0 {
                continue;
            }
            let t = &self.azimuthal[p * ROWS * BINS..][..ROWS * BINS];
            let at = |row: usize| t[row * BINS + b].lerp(t[row * BINS + b + 1], fb);
            sum += at(r).lerp(at(r + 1), fr) * m;
        }
        sum += self.residual[r].lerp(self.residual[r + 1], fr) * f.longitudinal(3, sin_i, cos_i, sin_o, cos_o);
        finite_or_zero(sum)
    }

    /// The residual's `Ā3/(2π)` at row coordinate `(r, fr)`.
    #[inline]
    pub(crate) fn residual_at(&self, r: usize, fr: f32) -> Vec3 {
        self.residual[r].lerp(self.residual[r + 1], fr)
    }
}

/// Bin coordinate of `φ`: the lower bin and the fraction towards the next.
#[inline]
pub(crate) fn bin(phi: f32) -> (usize, f32) {
    let x = (phi.abs().min(PI) * (BINS as f32 / PI) - 0.5).clamp(0.0, (BINS - 1) as f32);
    let b = (x as usize).min(BINS - 2);
    (b, x - b as f32)
}

/// The fibre's angles of `wi` (to the light) and `wo` (to the eye) about a unit
/// tangent ([`fibre_angles`]).
#[derive(Clone, Copy, Debug)]
pub struct FibreAngles {
    pub sin_i: f32,
    pub cos_i: f32,
    pub sin_o: f32,
    pub cos_o: f32,
    /// The azimuth between them, and its cosine.
    pub cos_phi: f32,
    pub phi: f32,
}

/// The angles of `wi` and `wo` about the unit tangent `t`. Directions along the
/// tangent have no azimuth: any φ gives the same value in the limit, since
/// Mp · cos θ → 0 there, so they take φ = 0.
#[inline]
pub fn fibre_angles(t: Vec3, wi: Vec3, wo: Vec3) -> FibreAngles {
    let sin_i = t.dot(wi).clamp(-1.0, 1.0);
    let sin_o = t.dot(wo).clamp(-1.0, 1.0);
    let cos_i = (1.0 - sin_i * sin_i).max(0.0).sqrt();
    let cos_o = (1.0 - sin_o * sin_o).max(0.0).sqrt();
    let denom = cos_i * cos_o;
    let cos_phi = if denom > 1e-6 { ((wi.dot(wo) - sin_i * sin_o) / denom).clamp(-1.0, 1.0) } else { 1.0 };
    FibreAngles { sin_i, cos_i, sin_o, cos_o, cos_phi, phi: cos_phi.acos() }
}
