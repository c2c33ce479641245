//! Dual scattering (Zinke, Yuksel, Weber & Keyser 2008) for the physical fibre in
//! the fast path: the light that reaches a hair point through other hairs by
//! forward scattering, and the light scattered back to it by its neighbours.
//!
//! Input: a [`FarField`] (its per-row forward/back fractions `af`, `ab`, mean
//! lobe variances and azimuth-spread lobes, tabulated by [`FarField::new`]), the
//! point's tangent, eye and light directions, and the deep opacity map's
//! transmittance `S = exp(−τ)` of each light at the point and the chance of hair
//! behind it ([`LightThroughHair`]). Output: radiance,
//! finite for every input.
//!
//! Global multiple scattering: `τ` is the expected number of hairs a light ray
//! crosses on its way to the point (a deep opacity map deposits `−ln(1 − α)` for a
//! hair covering a fraction `α` of a texel, so a hair met in full counts one: the
//! per-hair optical depth is 1). With the crossings Poisson-distributed (`S` is the
//! chance of none), Zinke's forward transmittance `af^n` averages to
//! `Tf = exp(−τ·(1 − af))`; the light that crossed at least one hair is
//! `df·(Tf − S)` (df = [`FORWARD_DENSITY`], the paper's 0.7), arriving spread in longitude by
//! `σf² = n̄·v̄f` (`n̄ = τ/(1 − e^(−τ))`, the mean count given one crossing, `v̄f` the
//! forward lobes' mean variance) and in azimuth over the half circle about the
//! light: the fibre's lobes widened by `σf²` and averaged over that half circle
//! ([`FarField`]'s spread table).
//!
//! Local back scattering (the paper's eqs. for `Āb` and `σ̄b²`, from `af`, `ab`
//! and the mean variances): `db·Āb·M(θi, θo; σ̄b²)·max(0, cos φ)/2`, db =
//! [`BACK_DENSITY`] — a lobe about the mirror direction back towards the light,
//! for the direct light with weight `S` and, widened by `σf²`, for the scattered
//! light with the paper's `π·db`. The paper's back-scattering shift `Δb` and the
//! forward shift are left out (they move the lobes by a few degrees).
//!
//! The paper's `Āb` sums back scattering from hair behind the point as if there
//! were always hair behind it; here `db` is weighted by the chance that there is,
//! `1 − exp(−τ_behind)` from the same deep opacity map (the optical depth past
//! the point's own fibre to the texel's last layer,
//! [`crate::render::shadow::LightShadow::visibility_and_behind`]). At full strength
//! everywhere a lone blond strand came out 70 % brighter than single scattering
//! (its own neighbourless back term), sparse blond Ruby +6.1 % against the
//! reference, blond harolongo +9.0 %; weighted, +0.0 %, +1.25 % and −0.03 %
//! (docs/accuracy.md).
//!
//! So per light `Li·(S·(f̄ + db·fb) + df·(Tf − S)·(f̄G + π·db·fbG))`; with τ = 0
//! (no hair in front) the scattered part vanishes and only the back term is added.
//!
//! Cost: per light, the far field (four `Mp`), four widened `Mp` and three more
//! bilinear lookups, two `exp` per channel and a `ln`.

use super::LightSource;
use super::far_field::{BINS, FarField, ROWS, bin};
use super::fibre::{finite_or_zero, luminance};
use glam::Vec3;
use std::f32::consts::PI;

/// Zinke et al.'s forward density factor `df`, their 0.7. Measured on four real
/// scenes against the 256-spp, 16-bounce reference (docs/accuracy.md, multiple
/// scattering), with the back term weighted by the hair behind: 0.7 and 0.7 keep
/// every scene within 1.3 % (blond harolongo −0.0 %, FLIP 0.0995); 1.0 and 1.0
/// put blond harolongo at +5.4 % (FLIP 0.150), 1.0 and 0.7 at +2.0 % (0.109).
pub const FORWARD_DENSITY: f32 = 0.7;
/// Zinke et al.'s backward density factor `db`, their 0.7 (see [`FORWARD_DENSITY`]).
pub const BACK_DENSITY: f32 = 0.7;

/// Physical hair radiance with dual scattering: [`super::shade_fibre`] with each
/// light's `shadow(i)` giving the transmittance of the hair in front, read as its
/// optical depth, and the chance of hair behind (module doc).
#[inline]
pub fn shade_fibre_dual(
    f: &FarField,
    ambient: Vec3,
    t: Vec3,
    e: Vec3,
    p: Vec3,
    lights: &[LightSource],
    shadow: impl FnMut(usize) -> LightThroughHair,
) -> Vec3 {
    let h = super::add_lights(ambient * f.albedo(t.dot(e)), lights, p, shadow, |inc, light| {
        let s = light.transmittance.min(1.0);
        // An object in the way (the map's depth test) stops the light altogether.
        (!s.is_nan() && s > 0.0).then(|| inc.radiance * dual_value(f, t, inc.to_light, e, s, light.behind))
    });
    finite_or_zero(h)
}

/// What a light's deep opacity map says at a hair point: the transmittance of the
/// hair in front, and the chance that hair lies behind the point (away from the
/// light), which local back scattering needs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightThroughHair {
    pub transmittance: f32,
    pub behind: f32,
}

/// The dual-scattering value for one light of transmittance `s` ∈ (0, 1], with hair
/// behind the point with probability `behind` ∈ [0, 1].
pub fn dual_value(f: &FarField, t: Vec3, wi: Vec3, wo: Vec3, s: f32, behind: f32) -> Vec3 {
    let super::far_field::FibreAngles { sin_i, cos_i, sin_o, cos_o, cos_phi, phi } =
        super::far_field::fibre_angles(t, wi, wo);
    let direct = f.value_at(sin_i, cos_i, sin_o, cos_o, phi);
    // The forward and back fractions at the light's longitudinal angle.
    let (rd, frd) = FarField::row(sin_i, cos_i);
    let af = f.forward[rd].lerp(f.forward[rd + 1], frd).min(Vec3::splat(0.999));
    let ab = f.back[rd].lerp(f.back[rd + 1], frd);
    let vf = f.forward_variance[rd] + (f.forward_variance[rd + 1] - f.forward_variance[rd]) * frd;
    let vb = f.back_variance[rd] + (f.back_variance[rd + 1] - f.back_variance[rd]) * frd;
    let af2 = af * af;
    let one = Vec3::ONE - af2;
    let ab3 = ab * ab * ab;
    let back_albedo = ab * af2 / one + ab3 * af2 / (one * one * one);
    let (l1, l3) = (luminance(ab), luminance(ab3));
    let sd = if l1 + l3 > 0.0 {
        (l1 * (2.0 * vf + vb).sqrt() + l3 * (2.0 * vf + 3.0 * vb).sqrt()) / (l1 + l3)
    } else {
        vb.sqrt()
    };
    let var_b = (1.0 + BACK_DENSITY * luminance(af2)) * sd * sd;
    let back_azimuth = 0.5 * cos_phi.max(0.0);
    let back = |extra: f32| {
        back_albedo * (f.fibre.longitudinal_widened(4, var_b + extra, sin_i, cos_i, sin_o, cos_o) * back_azimuth)
    };
    // Back scattering needs neighbours behind the point to scatter from.
    let db = BACK_DENSITY * if behind.is_nan() { 1.0 } else { behind.clamp(0.0, 1.0) };
    let mut v = (direct + db * back(0.0)) * s;
    let tau = -s.ln();
    let tf = (-(Vec3::ONE - af) * tau).exp();
    let w = (tf - Vec3::splat(s)).max(Vec3::ZERO) * FORWARD_DENSITY;
    if w.max_element() > 0.0 {
        let n = if tau > 1e-4 { tau / -(-tau).exp_m1() } else { 1.0 };
        let var_f = n * vf;
        let (r, fr) = FarField::row(sin_o, cos_o);
        let (b, fb) = bin(phi);
        let mut spread = Vec3::ZERO;
        for p in 0..3 {
            let m = f.fibre.longitudinal_widened(p, var_f, sin_i, cos_i, sin_o, cos_o);
            let table = &f.spread[p * ROWS * BINS..][..ROWS * BINS];
            let at = |row: usize| table[row * BINS + b].lerp(table[row * BINS + b + 1], fb);
            spread += at(r).lerp(at(r + 1), fr) * m;
        }
        spread += f.residual_at(r, fr) * f.fibre.longitudinal_widened(3, var_f, sin_i, cos_i, sin_o, cos_o);
        v += w * (spread + PI * db * back(var_f));
    }
    finite_or_zero(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shading::fibre::{FibreParams, absorption_from_melanin, direction};

    fn far(melanin: f32) -> FarField {
        FarField::new(FibreParams { absorption: absorption_from_melanin(melanin, 0.2), ..FibreParams::brown() })
    }

    #[test]
    fn forward_and_back_fractions_split_the_albedo_and_blond_forward_scatters_more() {
        for m in [0.1f32, 0.5, 0.9] {
            let f = far(m);
            for row in [0, 10, 20, 32] {
                let sum = f.forward[row] + f.back[row];
                let sin = (std::f32::consts::FRAC_PI_2 * row as f32 / 32.0).sin();
                let a = f.albedo(sin);
                assert!((sum - a).abs().max_element() < 1e-3 * a.max_element().max(1e-3), "{m} {row}: {sum} {a}");
            }
        }
        let (blond, dark) = (far(0.1), far(0.9));
        // Blond: most light goes on through (TT); dark hair absorbs it. The back
        // half holds only part of R (a cylinder mirrors into every azimuth).
        let (fb, fd) = (luminance(blond.forward[8]), luminance(dark.forward[8]));
        assert!(fb > 0.5 && fd < 0.3 * fb, "{fb} {fd}");
        assert!(luminance(blond.back[8]) < 0.2 * fb, "{}", blond.back[8]);
    }

    #[test]
    fn dual_scattering_adds_light_behind_hair_and_nothing_deep_in_dark_hair() {
        let t = Vec3::X;
        let wi = direction(0.3, 2.6);
        let wo = direction(-0.2, 0.0);
        let blond = far(0.1);
        let single = blond.value(t, wi, wo);
        // In the open (s = 1) only the back term adds: a little.
        let open = dual_value(&blond, t, wi, wo, 1.0, 1.0);
        assert!(open.cmpge(single).all() && luminance(open) < 1.5 * luminance(single), "{open} {single}");
        // Behind 4 hairs (S = e^−4): single scattering keeps e^−4 of the light,
        // blond forward scattering keeps far more.
        let s = (-4.0f32).exp();
        let deep = dual_value(&blond, t, wi, wo, s, 1.0);
        assert!(luminance(deep) > 5.0 * luminance(single * s), "{deep} {}", single * s);
        let dark = far(0.9);
        let d = dual_value(&dark, t, wi, wo, s, 1.0);
        let d0 = dark.value(t, wi, wo) * s;
        assert!(luminance(d) < 3.0 * luminance(d0) + 1e-3 * luminance(dark.value(t, wi, wo)), "{d} {d0}");
        for s in [0.0f32, 1e-30, 0.5, 1.0, f32::NAN] {
            assert!(dual_value(&blond, t, wi, wo, s.max(1e-38), 0.5).is_finite());
        }
    }
}
