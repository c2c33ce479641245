//! Local illumination: Kajiya–Kay for hair, Lambert + Blinn–Phong for surfaces, and
//! the light each kind of light delivers to a point; the physical fibre of Chiang
//! et al. 2016 for hair whose material says `model = "physical"` ([`fibre`], seen
//! from far in [`far_field`], shaded by [`shade_fibre`], or with the fast path's
//! dual scattering by [`dual::shade_fibre_dual`]).
//!
//! Shared by the fast path and the reference renderer, so that they differ only in
//! visibility and shadows, never in the lighting model.
//!
//! Hair (per light i, at a point with unit tangent t):
//! `H = ka·La·c + Σi Si·Li·(kd·c·sin θ + ks·max(0, sin θ·sin φ − (t·l)(t·e))^n)`
//! with θ the angle from t to the light direction l and φ the angle from t to the
//! eye direction e. The specular term is `max(0, −cos(θ+φ))^n`: it peaks where
//! θ + φ = π, i.e. when the eye lies on the cone of mirror directions of l around
//! the hair axis (φ measured to the eye, as in the paper). The colour c scales the
//! diffuse and ambient terms only, so highlights take the light's colour.

pub mod dual;
pub mod far_field;
pub mod fibre;

use far_field::FarField;
use glam::Vec3;

/// Reflectance parameters of hair or a surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    /// Diffuse (and ambient) reflectance, linear RGB.
    pub colour: Vec3,
    pub kd: f32,
    pub ks: f32,
    pub exponent: f32,
    pub ka: f32,
}

impl Material {
    /// Brown hair with a soft highlight.
    pub const HAIR: Material =
        Material { colour: Vec3::new(0.35, 0.22, 0.12), kd: 0.7, ks: 0.25, exponent: 40.0, ka: 1.0 };
    /// A matte grey surface.
    pub const SURFACE: Material =
        Material { colour: Vec3::new(0.6, 0.6, 0.6), kd: 0.9, ks: 0.05, exponent: 20.0, ka: 1.0 };
}

/// The diffuse and specular factors of Kajiya–Kay for one light: the caller
/// weights them by `kd·c` and `ks`.
#[inline]
pub fn kajiya_kay(t: Vec3, l: Vec3, e: Vec3, exponent: f32) -> (f32, f32) {
    let cos_tl = t.dot(l).clamp(-1.0, 1.0);
    let cos_te = t.dot(e).clamp(-1.0, 1.0);
    let sin_tl = (1.0 - cos_tl * cos_tl).max(0.0).sqrt();
    let sin_te = (1.0 - cos_te * cos_te).max(0.0).sqrt();
    let cone = (sin_tl * sin_te - cos_tl * cos_te).max(0.0);
    (sin_tl, spec_power(cone, exponent))
}

/// `x^n` for `x` in [0, 1], finite for every exponent (0^0 is taken as 1).
#[inline]
fn spec_power(x: f32, n: f32) -> f32 {
    if x <= 0.0 { if n == 0.0 { 1.0 } else { 0.0 } } else { x.min(1.0).powf(n) }
}

/// Lambert and Blinn–Phong factors for a surface with unit normal n.
#[inline]
pub fn blinn_phong(n: Vec3, l: Vec3, e: Vec3, exponent: f32) -> (f32, f32) {
    let ndl = n.dot(l);
    if ndl <= 0.0 {
        return (0.0, 0.0);
    }
    let h = (l + e).normalize_or_zero();
    (ndl, spec_power(n.dot(h).max(0.0), exponent))
}

/// What a light delivers at a point: the unit direction towards the light and the
/// incident radiance `Li` (RGB), already including distance and cone falloff.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Incident {
    pub to_light: Vec3,
    pub radiance: Vec3,
}

/// A light placed in render space (world translated so the camera is at the origin).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LightSource {
    /// `direction` is the unit direction the light travels.
    Directional { direction: Vec3, intensity: Vec3 },
    /// `intensity` per unit solid angle: Li = intensity / d².
    Point { position: Vec3, intensity: Vec3 },
    /// A point light restricted to a cone around `direction`: full inside
    /// `cos_inner`, smoothly falling to zero at `cos_outer`.
    Spot { position: Vec3, direction: Vec3, intensity: Vec3, cos_inner: f32, cos_outer: f32 },
}

impl LightSource {
    /// The light arriving at `p`.
    #[inline]
    pub fn incident(&self, p: Vec3) -> Incident {
        match *self {
            LightSource::Directional { direction, intensity } => Incident { to_light: -direction, radiance: intensity },
            LightSource::Point { position, intensity } => {
                let (to_light, inv_d2) = towards(position, p);
                Incident { to_light, radiance: intensity * inv_d2 }
            }
            LightSource::Spot { position, direction, intensity, cos_inner, cos_outer } => {
                let (to_light, inv_d2) = towards(position, p);
                let cos = (-to_light).dot(direction);
                let falloff = smoothstep(cos_outer, cos_inner, cos);
                Incident { to_light, radiance: intensity * (inv_d2 * falloff) }
            }
        }
    }
}

/// Unit vector from `p` to `light` and 1/d², finite even at d = 0.
#[inline]
fn towards(light: Vec3, p: Vec3) -> (Vec3, f32) {
    let d = light - p;
    let d2 = d.length_squared();
    if d2 > 0.0 && d2.is_finite() { (d / d2.sqrt(), 1.0 / d2) } else { (Vec3::Y, 0.0) }
}

#[inline]
fn smoothstep(e0: f32, e1: f32, x: f32) -> f32 {
    if e1 <= e0 {
        return if x >= e1 { 1.0 } else { 0.0 };
    }
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// `h` plus, for each light that delivers light at `p`, in order, what `term`
/// makes of it and its shadow factor `shadow(i)` (asked only of those lights).
#[inline]
pub(crate) fn add_lights<S>(
    mut h: Vec3,
    lights: &[LightSource],
    p: Vec3,
    mut shadow: impl FnMut(usize) -> S,
    mut term: impl FnMut(&Incident, S) -> Option<Vec3>,
) -> Vec3 {
    for (i, light) in lights.iter().enumerate() {
        let inc = light.incident(p);
        if inc.radiance == Vec3::ZERO {
            continue;
        }
        if let Some(c) = term(&inc, shadow(i)) {
            h += c;
        }
    }
    h
}

/// Hair radiance at a point: ambient plus each light's Kajiya–Kay term scaled by
/// its shadow factor `shadow(i)` in [0, 1].
#[inline]
pub fn shade_hair(
    m: &Material,
    ambient: Vec3,
    t: Vec3,
    e: Vec3,
    p: Vec3,
    lights: &[LightSource],
    shadow: impl FnMut(usize) -> f32,
) -> Vec3 {
    add_lights(ambient * m.colour * m.ka, lights, p, shadow, |inc, s| {
        if s <= 0.0 {
            return None;
        }
        let (diffuse, spec) = if m.ks == 0.0 {
            (kajiya_kay_diffuse(t, inc.to_light), 0.0)
        } else {
            kajiya_kay(t, inc.to_light, e, m.exponent)
        };
        Some(inc.radiance * s * (m.colour * (m.kd * diffuse) + Vec3::splat(m.ks * spec)))
    })
}

/// Physical hair radiance at a point with unit tangent `t`, the eye along `e`:
/// `La·Σp Āp(θo) + Σi Si·Li·f̄(l, e)·cos θi` ([`far_field`]; `cos θi` is the
/// cosine of the light's longitudinal angle, the fibre's projected-area factor).
/// Finite for every input; deterministic.
#[inline]
pub fn shade_fibre(
    f: &FarField,
    ambient: Vec3,
    t: Vec3,
    e: Vec3,
    p: Vec3,
    lights: &[LightSource],
    shadow: impl FnMut(usize) -> f32,
) -> Vec3 {
    let h = add_lights(ambient * f.albedo(t.dot(e)), lights, p, shadow, |inc, s| {
        (s > 0.0).then(|| inc.radiance * s * f.value(t, inc.to_light, e))
    });
    fibre::finite_or_zero(h)
}

#[inline]
fn kajiya_kay_diffuse(t: Vec3, l: Vec3) -> f32 {
    let c = t.dot(l).clamp(-1.0, 1.0);
    (1.0 - c * c).max(0.0).sqrt()
}

/// Surface radiance: ambient plus Lambert + Blinn–Phong per light, shadowed.
#[inline]
pub fn shade_surface(
    m: &Material,
    ambient: Vec3,
    n: Vec3,
    e: Vec3,
    p: Vec3,
    lights: &[LightSource],
    mut shadow: impl FnMut(usize) -> f32,
) -> Vec3 {
    let mut c = ambient * m.colour * m.ka;
    for (i, light) in lights.iter().enumerate() {
        let inc = light.incident(p);
        let (diffuse, spec) = blinn_phong(n, inc.to_light, e, m.exponent);
        if diffuse <= 0.0 || inc.radiance == Vec3::ZERO {
            continue;
        }
        let s = shadow(i);
        c += inc.radiance * s * (m.colour * (m.kd * diffuse) + Vec3::splat(m.ks * spec));
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn diffuse_is_sine_of_angle_to_light() {
        let t = Vec3::X;
        for deg in [0.0f32, 30.0, 60.0, 90.0, 135.0] {
            let l = Vec3::new(deg.to_radians().cos(), deg.to_radians().sin(), 0.0);
            let (d, _) = kajiya_kay(t, l, Vec3::Z, 10.0);
            assert!((d - deg.to_radians().sin()).abs() < 1e-6, "{deg}: {d}");
        }
    }

    #[test]
    fn specular_peaks_on_the_reflection_cone() {
        // Light at θ = 60° from the tangent; the mirror cone holds directions at
        // 180° − 60° = 120° from the tangent, whatever their azimuth.
        let t = Vec3::X;
        let theta = 60f32.to_radians();
        let l = Vec3::new(theta.cos(), theta.sin(), 0.0);
        for azimuth in [0.0f32, 45.0, 90.0, 200.0] {
            let phi = 120f32.to_radians();
            let a = azimuth.to_radians();
            let e = Vec3::new(phi.cos(), phi.sin() * a.cos(), phi.sin() * a.sin());
            let (_, s) = kajiya_kay(t, l, e, 50.0);
            assert!((s - 1.0).abs() < 1e-5, "azimuth {azimuth}: {s}");
        }
        // Off the cone by 10° the lobe falls: cos(10°)^50.
        let phi = 110f32.to_radians();
        let e = Vec3::new(phi.cos(), phi.sin(), 0.0);
        let (_, s) = kajiya_kay(t, l, e, 50.0);
        assert!((s - 10f32.to_radians().cos().powf(50.0)).abs() < 1e-4, "{s}");
        // The eye at the light's own direction is far from the cone.
        let (_, s) = kajiya_kay(t, l, l, 50.0);
        assert!(s < 1e-6);
    }

    #[test]
    fn shade_hair_is_finite_for_degenerate_inputs() {
        let lights = [
            LightSource::Directional { direction: -Vec3::X, intensity: Vec3::ONE },
            LightSource::Point { position: Vec3::ZERO, intensity: Vec3::ONE },
        ];
        for t in [Vec3::X, Vec3::ZERO] {
            for n in [1.0, 10_000.0, 0.0] {
                let m = Material { exponent: n, ..Material::HAIR };
                let h = shade_hair(&m, Vec3::splat(0.1), t, Vec3::X, Vec3::ZERO, &lights, |_| 1.0);
                assert!(h.is_finite(), "{t} {n}: {h}");
            }
        }
    }

    #[test]
    fn spot_cone_falls_off_and_point_light_follows_inverse_square() {
        let spot = LightSource::Spot {
            position: Vec3::ZERO,
            direction: Vec3::NEG_Y,
            intensity: Vec3::ONE,
            cos_inner: 20f32.to_radians().cos(),
            cos_outer: 30f32.to_radians().cos(),
        };
        assert!((spot.incident(Vec3::new(0.0, -2.0, 0.0)).radiance.x - 0.25).abs() < 1e-6);
        let outside = Vec3::new(2.0, -2.0, 0.0);
        assert_eq!(spot.incident(outside).radiance, Vec3::ZERO);
    }
}
