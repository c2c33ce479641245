//! The physical hair fibre of Chiang, Bitterli, Tappan & Burley 2016 ("A Practical
//! and Controllable Hair and Fur Model for Production Path Tracing"), at one
//! azimuthal offset `h`.
//!
//! Input: [`FibreParams`] (absorption, roughnesses, index of refraction, cuticle
//! tilt, coat), validated by the scene file. Output: [`Fibre`], whose [`Fibre::value`]
//! is `f(wi, wo)·cos θi` for a ray meeting the fibre at offset `h` ∈ [−1, 1] (the
//! signed distance of the eye ray from the axis in radii), with its lobe sampler
//! [`Fibre::sample`] and density [`Fibre::pdf`]. The far field the renderers shade
//! with, averaged over `h`, is [`super::far_field`].
//!
//! Conventions (pbrt's): directions are unit vectors in the fibre's frame, `x` the
//! tangent, `(y, z)` the normal plane; both `wi` (towards the light) and `wo`
//! (towards the eye) point away from the fibre. `θ` is the longitudinal angle from
//! the normal plane (`sin θ = w·t`), `φ` the azimuth in the normal plane, and the
//! lobes are functions of `φ = φi − φo`. Scattered radiance is
//! `Lo = ∫ f(wi, wo)·Li·cos θi dωi`: `cos θi` — the cosine of the *longitudinal*
//! angle, the sine of the angle to the tangent — is the fibre's projected-area
//! factor, so the value returned here is `Σp Mp·Ap·Np`, without a division.
//!
//! The model, per lobe `p` (0 = R, 1 = TT, 2 = TRT, 3 = the residual of every
//! longer path):
//! - `Mp`: d'Eon et al. 2011's longitudinal lobe with variance `v`, evaluated as
//!   `exp(ln I0(a) − a − (1 − cos(θi + θo'))/v − ln v − ln(1 − e^(−2/v)))` with
//!   `a = cos θi·cos θo'/v`, which stays finite and exact for the low variances
//!   where `I0` and `sinh(1/v)` overflow (`1 − cos` is computed without
//!   cancellation). `θo'` is `θo` shifted by the cuticle tilt α: −2α for R, +α for
//!   TT, +4α for TRT, none for the residual — the R peak leaves the mirror
//!   direction by +2α, TRT by −4α.
//! - `Ap`: Fresnel (unpolarized dielectric, at `cos θo·cos γo`) and Beer–Lambert
//!   absorption along the refracted chord: `A0 = F`, `A1 = (1 − F)²T`,
//!   `A2 = A1·F·T`, `A3 = A2·F·T/(1 − F·T)`, with `T = exp(−σ·cos γt/cos θt)` for
//!   `σ` per unit of fibre *diameter* (a chord through the axis at normal incidence
//!   is one diameter). With `σ = 0` the four sum to 1.
//! - `Np`: the logistic of scale `s` trimmed to [−π, π], centred on
//!   `Φ = 2p·γt − 2γo + pπ`; the residual is uniform, `1/(2π)`.
//! - Roughness mapping (the paper's fits): `v(β) = (0.726β + 0.812β² + 3.7β²⁰)²`
//!   with β the longitudinal roughness: `v(βR)` for R, `v(β)/4` for TT, `4v(β)` for
//!   TRT and the residual; `s = √(π/8)·(0.265βn + 1.194βn² + 5.372βn²²)`.
//! - Coat (Cycles' Principled Hair, Chiang parametrization): the R lobe alone has
//!   the reduced roughness `βR = (1 − coat)·β`, clamped to [0.001, 1] as β is;
//!   `coat` ∈ [0, 1] is a fraction (unitless), 0 the paper's fibre. Only R's
//!   longitudinal variance changes: its azimuthal scale `s`, its Fresnel weight and
//!   every other lobe stay. Cycles' kernel (`bsdf_principled_hair_chiang.h`) evaluates
//!   R with the coated variance but samples it with the uncoated one; here the sampler draws R's `Mp` with the coated
//!   variance too, so [`Fibre::pdf`] is the density of [`Fibre::sample`] at any
//!   coat.
//! - Melanin: `c = −ln(1 − melanin)` split into eumelanin `c·(1 − redness)` and
//!   pheomelanin `c·redness`, times d'Eon et al.'s per-radius coefficients
//!   (0.419, 0.697, 1.37) and (0.187, 0.4, 1.05), doubled to per-diameter. A tint
//!   adds the paper's colour inversion `(ln c / poly(βn))²` (per radius, doubled).
//!
//! Sampling (pbrt's): pick a lobe with probability proportional to the luminance
//! of its `Ap`, sample `Mp` exactly (d'Eon et al. 2013) about the shifted mirror
//! direction, then `Np` by inverting the trimmed logistic; the density is the
//! mixture over every lobe, so any direction's density is [`Fibre::pdf`].
//!
//! Invariants: every output is finite for every input (grazing and degenerate
//! angles included). The model is reciprocal where `|θi| = |θo|` — on the
//! specular cone, where the highlights are — but not elsewhere: `Ap` is
//! evaluated for `θo` only, as in the paper. Cost: per evaluation four `Mp`
//! (an `exp`, a `ln` and a polynomial each), one Fresnel, one `exp` per channel,
//! three logistics.

use glam::Vec3;
use std::f32::consts::{FRAC_PI_2, PI};

/// Largest accepted `melanin`: `−ln(1 − 0.999) ≈ 6.9`, black hair. At 1 the
/// concentration is infinite.
pub const MAX_MELANIN: f32 = 0.999;

/// Eumelanin's absorption per unit concentration and unit fibre radius (d'Eon et
/// al. 2011, used by Chiang et al. 2016).
pub const EUMELANIN: Vec3 = Vec3::new(0.419, 0.697, 1.37);
/// Pheomelanin's, likewise.
pub const PHEOMELANIN: Vec3 = Vec3::new(0.187, 0.4, 1.05);

/// The physical fibre's parameters, validated by the scene file.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FibreParams {
    /// Absorption coefficient per unit fibre diameter, linear RGB, ≥ 0.
    pub absorption: Vec3,
    /// Longitudinal roughness β in (0, 1].
    pub roughness: f32,
    /// Azimuthal roughness βn in (0, 1].
    pub radial_roughness: f32,
    /// Index of refraction of the fibre, > 1 (hair: 1.55).
    pub ior: f32,
    /// Cuticle scale tilt α in degrees (hair: 2–4).
    pub tilt_deg: f32,
    /// The fraction by which the R lobe's longitudinal roughness is reduced, in
    /// [0, 1]: R has `(1 − coat)·roughness` (module doc). 0: Chiang et al.'s fibre.
    pub coat: f32,
}

impl FibreParams {
    /// Brown hair (melanin 0.7, redness 0.2): the defaults of the scene keys.
    pub fn brown() -> FibreParams {
        FibreParams {
            absorption: absorption_from_melanin(0.7, 0.2),
            roughness: 0.3,
            radial_roughness: 0.3,
            ior: 1.55,
            tilt_deg: 2.0,
            coat: 0.0,
        }
    }
}

/// Absorption per unit diameter of a melanin amount in [0, [`MAX_MELANIN`]] and a
/// pheomelanin fraction `redness` in [0, 1].
pub fn absorption_from_melanin(melanin: f32, redness: f32) -> Vec3 {
    let concentration = -(1.0 - melanin.clamp(0.0, MAX_MELANIN)).ln();
    let redness = redness.clamp(0.0, 1.0);
    let per_radius = EUMELANIN * (concentration * (1.0 - redness)) + PHEOMELANIN * (concentration * redness);
    2.0 * per_radius
}

/// Absorption per unit diameter that gives a fibre of radial roughness `beta_n`
/// roughly the colour `c` (each channel in (0, 1]) under multiple scattering: the
/// paper's §4.2 fit, `σ = (ln c / poly(βn))²` per radius.
pub fn absorption_from_colour(c: Vec3, beta_n: f32) -> Vec3 {
    let b = beta_n;
    let poly = 5.969 - 0.215 * b + 2.532 * b * b - 10.73 * b.powi(3) + 5.574 * b.powi(4) + 0.245 * b.powi(5);
    let per_channel = |v: f32| {
        let l = v.clamp(1e-4, 1.0).ln() / poly;
        2.0 * l * l
    };
    Vec3::new(per_channel(c.x), per_channel(c.y), per_channel(c.z))
}

/// The model with its derived constants.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fibre {
    pub params: FibreParams,
    /// Longitudinal variance per lobe (R, TT, TRT, residual).
    v: [f32; 4],
    /// `−ln v − ln(1 − e^(−2/v))`, the log of `Mp`'s normalization.
    log_norm: [f32; 4],
    /// Sine and cosine of the tilt shift added to `θo` per lobe.
    shift: [(f32, f32); 4],
    /// Logistic scale of `Np`.
    s: f32,
}

/// A sampled incident direction, its density (solid angle) and `f·cos θi`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FibreSample {
    pub wi: Vec3,
    pub pdf: f32,
    pub value: Vec3,
}

/// Attenuations and azimuths of the lobes at one `h` and `θo`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Paths {
    pub a: [Vec3; 4],
    pub gamma_o: f32,
    pub gamma_t: f32,
}

impl Fibre {
    pub fn new(params: FibreParams) -> Fibre {
        let variance = |b: f32| (0.726 * b + 0.812 * b * b + 3.7 * b.powi(20)).powi(2);
        let b = params.roughness.clamp(1e-3, 1.0);
        let coat = if params.coat.is_finite() { params.coat.clamp(0.0, 1.0) } else { 0.0 };
        let b_r = ((1.0 - coat) * b).clamp(1e-3, 1.0);
        let v0 = variance(b);
        let v = [variance(b_r), 0.25 * v0, 4.0 * v0, 4.0 * v0];
        let log_norm = v.map(|v| -v.ln() - (-(-2.0 / v).exp_m1()).ln());
        let alpha = params.tilt_deg.to_radians();
        let shift = [-2.0 * alpha, alpha, 4.0 * alpha, 0.0].map(f32::sin_cos);
        let bn = params.radial_roughness.clamp(1e-3, 1.0);
        let s = (PI / 8.0).sqrt() * (0.265 * bn + 1.194 * bn * bn + 5.372 * bn.powi(22));
        Fibre { params, v, log_norm, shift, s }
    }

    /// Longitudinal variance of lobe `p` (0..4).
    pub fn variance(&self, p: usize) -> f32 {
        self.v[p.min(3)]
    }

    /// Logistic scale of the azimuthal lobes.
    pub fn logistic_scale(&self) -> f32 {
        self.s
    }

    /// `Mp` of lobe `p` for `θi` and the unshifted `θo`.
    #[inline]
    pub(crate) fn longitudinal(&self, p: usize, sin_i: f32, cos_i: f32, sin_o: f32, cos_o: f32) -> f32 {
        let (ss, cs) = self.shift[p];
        let sin_op = sin_o * cs + cos_o * ss;
        let cos_op = (cos_o * cs - sin_o * ss).abs();
        mp(self.v[p], self.log_norm[p], sin_i, cos_i, sin_op, cos_op)
    }

    /// `Mp` of lobe `p` with `extra` added to its variance (a lobe widened by
    /// scattering on the way, [`super::dual`]); `p = 4` is an unshifted lobe of
    /// variance `extra` alone.
    #[inline]
    pub(crate) fn longitudinal_widened(
        &self,
        p: usize,
        extra: f32,
        sin_i: f32,
        cos_i: f32,
        sin_o: f32,
        cos_o: f32,
    ) -> f32 {
        let (v, (ss, cs)) = if p < 4 { (self.v[p] + extra, self.shift[p]) } else { (extra, (0.0, 1.0)) };
        let v = v.max(1e-4);
        let log_norm = -v.ln() - (-(-2.0 / v).exp_m1()).ln();
        let sin_op = sin_o * cs + cos_o * ss;
        let cos_op = (cos_o * cs - sin_o * ss).abs();
        mp(v, log_norm, sin_i, cos_i, sin_op, cos_op)
    }

    /// The four attenuations at offset `h` for the eye at `θo`, with `γo` and `γt`.
    pub(crate) fn paths(&self, sin_o: f32, cos_o: f32, h: f32) -> Paths {
        let eta = self.params.ior;
        let h = h.clamp(-1.0, 1.0);
        let cos_gamma_o = (1.0 - h * h).max(0.0).sqrt();
        let gamma_o = h.asin();
        let sin_t = sin_o / eta;
        let cos_t = (1.0 - sin_t * sin_t).max(1e-12).sqrt();
        // The refractive index of the projection onto the normal plane (Bravais).
        let eta_p = (eta * eta - sin_o * sin_o).max(0.0).sqrt() / cos_o.max(1e-6);
        let sin_gamma_t = (h / eta_p).clamp(-1.0, 1.0);
        let cos_gamma_t = (1.0 - sin_gamma_t * sin_gamma_t).max(0.0).sqrt();
        let t = (-self.params.absorption * (cos_gamma_t / cos_t)).exp();
        let f = fresnel_dielectric(cos_o * cos_gamma_o, eta);
        let a0 = Vec3::splat(f);
        let a1 = (1.0 - f) * (1.0 - f) * t;
        let a2 = a1 * f * t;
        let a3 = a2 * f * t / (Vec3::ONE - f * t).max(Vec3::splat(1e-7));
        Paths { a: [a0, a1, a2, a3], gamma_o, gamma_t: sin_gamma_t.asin() }
    }

    /// `Np` of lobe `p < 3` at azimuth difference `phi`.
    #[inline]
    pub(crate) fn azimuthal(&self, p: usize, phi: f32, gamma_o: f32, gamma_t: f32) -> f32 {
        trimmed_logistic(wrap_pi(phi - lobe_azimuth(p, gamma_o, gamma_t)), self.s)
    }

    /// `f(wi, wo)·cos θi` at offset `h`, RGB.
    pub fn value(&self, h: f32, wi: Vec3, wo: Vec3) -> Vec3 {
        let (sin_i, cos_i, phi_i) = angles(wi);
        let (sin_o, cos_o, phi_o) = angles(wo);
        let paths = self.paths(sin_o, cos_o, h);
        let phi = phi_i - phi_o;
        let mut sum = Vec3::ZERO;
        for p in 0..3 {
            let m = self.longitudinal(p, sin_i, cos_i, sin_o, cos_o);
            sum += paths.a[p] * (m * self.azimuthal(p, phi, paths.gamma_o, paths.gamma_t));
        }
        sum += paths.a[3] * (self.longitudinal(3, sin_i, cos_i, sin_o, cos_o) / (2.0 * PI));
        finite_or_zero(sum)
    }

    /// The probability of choosing each lobe: its `Ap`'s luminance share.
    fn lobe_weights(paths: &Paths) -> [f32; 4] {
        let lum = paths.a.map(luminance);
        let total: f32 = lum.iter().sum();
        if total > 0.0 && total.is_finite() { lum.map(|l| l / total) } else { [1.0, 0.0, 0.0, 0.0] }
    }

    /// The sampler's density (per unit solid angle) of `wi` for the eye at `wo`.
    pub fn pdf(&self, h: f32, wi: Vec3, wo: Vec3) -> f32 {
        let (sin_i, cos_i, phi_i) = angles(wi);
        let (sin_o, cos_o, phi_o) = angles(wo);
        let paths = self.paths(sin_o, cos_o, h);
        let w = Self::lobe_weights(&paths);
        let phi = phi_i - phi_o;
        let mut pdf = 0.0;
        for (p, wp) in w.iter().enumerate() {
            let n = if p < 3 { self.azimuthal(p, phi, paths.gamma_o, paths.gamma_t) } else { 1.0 / (2.0 * PI) };
            pdf += wp * self.longitudinal(p, sin_i, cos_i, sin_o, cos_o) * n;
        }
        if pdf.is_finite() { pdf } else { 0.0 }
    }

    /// Samples `wi` for the eye at `wo` from four uniform numbers in [0, 1).
    pub fn sample(&self, h: f32, wo: Vec3, u: [f32; 4]) -> FibreSample {
        let (sin_o, cos_o, phi_o) = angles(wo);
        let paths = self.paths(sin_o, cos_o, h);
        let w = Self::lobe_weights(&paths);
        let mut p = 0;
        let mut acc = w[0];
        while p < 3 && u[0] >= acc {
            p += 1;
            acc += w[p];
        }
        // Mp about the mirror of the shifted θo.
        let (ss, cs) = self.shift[p];
        let sin_op = sin_o * cs + cos_o * ss;
        let cos_op = (cos_o * cs - sin_o * ss).abs();
        let v = self.v[p];
        let u1 = u[1].max(1e-5);
        let cos_theta = (1.0 + v * (u1 + (1.0 - u1) * (-2.0 / v).exp()).ln()).clamp(-1.0, 1.0);
        let sin_theta = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
        let cos_spin = (2.0 * PI * u[2]).cos();
        let sin_i = (-cos_theta * sin_op + sin_theta * cos_spin * cos_op).clamp(-1.0, 1.0);
        let cos_i = (1.0 - sin_i * sin_i).max(0.0).sqrt();
        let dphi = if p < 3 {
            lobe_azimuth(p, paths.gamma_o, paths.gamma_t) + sample_trimmed_logistic(u[3], self.s)
        } else {
            2.0 * PI * u[3]
        };
        let phi_i = phi_o + dphi;
        let wi = Vec3::new(sin_i, cos_i * phi_i.cos(), cos_i * phi_i.sin());
        FibreSample { wi, pdf: self.pdf(h, wi, wo), value: self.value(h, wi, wo) }
    }
}

/// `sin θ`, `cos θ` and `φ` of a direction in the fibre frame (x the tangent).
#[inline]
pub(crate) fn angles(w: Vec3) -> (f32, f32, f32) {
    let sin = w.x.clamp(-1.0, 1.0);
    let cos = (1.0 - sin * sin).max(0.0).sqrt();
    (sin, cos, w.z.atan2(w.y))
}

/// The longitudinal lobe (d'Eon et al. 2011) in its stable log form (module doc).
#[inline]
pub(crate) fn mp(v: f32, log_norm: f32, sin_i: f32, cos_i: f32, sin_o: f32, cos_o: f32) -> f32 {
    let a = cos_i * cos_o / v;
    let c = cos_i * cos_o - sin_i * sin_o;
    let s = sin_i * cos_o + cos_i * sin_o;
    let one_minus_c = if c > 0.0 { s * s / (1.0 + c) } else { 1.0 - c };
    let m = (log_i0_minus_x(a) - one_minus_c / v + log_norm).exp();
    if m.is_finite() { m } else { 0.0 }
}

/// `ln I0(x) − x` for x ≥ 0 (Abramowitz & Stegun 9.8.1–2, relative error of `I0`
/// below 2·10⁻⁷), finite where `I0` itself overflows.
#[inline]
pub(crate) fn log_i0_minus_x(x: f32) -> f32 {
    let x = x.max(0.0);
    if x < 3.75 {
        let t = (x / 3.75) * (x / 3.75);
        let i0 = 1.0
            + t * (3.5156229 + t * (3.0899424 + t * (1.2067492 + t * (0.2659732 + t * (0.0360768 + t * 0.0045813)))));
        i0.ln() - x
    } else {
        let t = 3.75 / x;
        let p = 0.3989423
            + t * (0.01328592
                + t * (0.00225319
                    + t * (-0.00157565
                        + t * (0.00916281
                            + t * (-0.02057706 + t * (0.02635537 + t * (-0.01647633 + t * 0.00392377)))))));
        p.ln() - 0.5 * x.ln()
    }
}

/// The unpolarized Fresnel reflectance of a dielectric of index `eta` > 1 seen from
/// outside at `cos_i` ∈ [0, 1].
#[inline]
pub(crate) fn fresnel_dielectric(cos_i: f32, eta: f32) -> f32 {
    let cos_i = cos_i.clamp(0.0, 1.0);
    let sin_t = (1.0 - cos_i * cos_i).max(0.0).sqrt() / eta;
    let cos_t = (1.0 - sin_t * sin_t).max(0.0).sqrt();
    let rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    let rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    0.5 * (rs * rs + rp * rp)
}

/// `Φ(p)`, the azimuth where lobe `p` leaves a smooth fibre.
#[inline]
pub(crate) fn lobe_azimuth(p: usize, gamma_o: f32, gamma_t: f32) -> f32 {
    let p = p as f32;
    2.0 * p * gamma_t - 2.0 * gamma_o + p * PI
}

/// `x` moved into [−π, π] by whole turns.
#[inline]
pub(crate) fn wrap_pi(x: f32) -> f32 {
    let y = x - 2.0 * PI * (x / (2.0 * PI)).round();
    y.clamp(-PI, PI)
}

/// The logistic density of scale `s`, written to stay finite for tiny `s`.
#[inline]
fn logistic(x: f32, s: f32) -> f32 {
    let e = (-x.abs() / s).exp();
    e / (s * (1.0 + e) * (1.0 + e))
}

#[inline]
pub(crate) fn logistic_cdf(x: f32, s: f32) -> f32 {
    1.0 / (1.0 + (-x / s).exp())
}

/// The logistic renormalized over [−π, π].
#[inline]
pub(crate) fn trimmed_logistic(x: f32, s: f32) -> f32 {
    logistic(x, s) / (logistic_cdf(PI, s) - logistic_cdf(-PI, s))
}

/// Inverts the trimmed logistic's distribution at `u` ∈ [0, 1).
fn sample_trimmed_logistic(u: f32, s: f32) -> f32 {
    let lo = logistic_cdf(-PI, s);
    let k = logistic_cdf(PI, s) - lo;
    let x = -s * (1.0 / (u * k + lo) - 1.0).ln();
    if x.is_finite() { x.clamp(-PI, PI) } else { 0.0 }
}

#[inline]
pub(crate) fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

#[inline]
pub(crate) fn finite_or_zero(c: Vec3) -> Vec3 {
    if c.is_finite() { c } else { Vec3::ZERO }
}

/// The direction at longitudinal angle `theta` and azimuth `phi` in the fibre frame.
pub fn direction(theta: f32, phi: f32) -> Vec3 {
    let theta = theta.clamp(-FRAC_PI_2, FRAC_PI_2);
    Vec3::new(theta.sin(), theta.cos() * phi.cos(), theta.cos() * phi.sin())
}

#[cfg(test)]
#[path = "fibre_tests.rs"]
mod tests;
