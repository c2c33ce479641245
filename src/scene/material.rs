//! The `material = { … }` table of hair layers and objects.
//!
//! Input: the table's TOML. Output: a Kajiya–Kay [`Material`] (the default model,
//! `model = "kajiya-kay"` or no `model`) or, for hair with `model = "physical"`,
//! the physical fibre's [`FarField`] (Chiang et al. 2016, [`crate::shading::fibre`]).
//! Objects are always Lambert + Blinn–Phong with the Kajiya–Kay keys.
//!
//! Kajiya–Kay keys: `colour` (linear RGB, ≥ 0), `kd`, `ks`, `ka` (≥ 0), `exponent`
//! (≥ 0). Physical keys, each checked, every error naming the hair table's line:
//! - `melanin` ∈ [0, 0.999] (default 0.7, brown): pigment amount, mapped to the
//!   concentration `−ln(1 − melanin)` (0.1 blond, 0.5 light brown, 0.9 black-brown;
//!   0.999 is 6.9, black). `melanin_redness` ∈ [0, 1] (default 0.2): the
//!   pheomelanin share.
//! - `absorption = [r, g, b]` ≥ 0, per unit of fibre diameter (a chord through the
//!   axis at normal incidence transmits `exp(−absorption)`), instead of the
//!   melanin pair (giving both is an error).
//! - `tint = [r, g, b]` each in (0, 1] (default white): a dye, added as absorption
//!   by the paper's colour inversion.
//! - `roughness`, `radial_roughness` ∈ (0, 1] (default 0.3): longitudinal and
//!   azimuthal roughness β and βn (unitless; 0.3 ≈ a 10° longitudinal lobe).
//! - `ior` > 1 (default 1.55, keratin), at most 3.
//! - `tilt_deg` ∈ [−15, 15] (default 2): the cuticle scales' tilt α in degrees.
//! - `coat` ∈ [0, 1] (default 0; a unitless fraction): how much smoother the
//!   primary reflection R (p = 0) is than the rest of the fibre, as Cycles'
//!   Principled Hair's Coat (its `m0_roughness = 1 − coat`): R's longitudinal
//!   roughness is `(1 − coat)·roughness` (clamped to at least 0.001), so its
//!   longitudinal variance is the paper's fit of that; TT, TRT and the residual,
//!   and every lobe's azimuthal roughness, keep `roughness` and
//!   `radial_roughness`. 0 is Chiang et al.'s fibre; 1 a mirror-sharp R (a
//!   shiny fur coat). The fast path's table and the reference's sampler share the
//!   one [`crate::shading::fibre::Fibre`], so both see it.
//! - `multiple_scattering` (default [`DEFAULT_MULTIPLE_SCATTERING`], on): the fast
//!   path adds dual scattering ([`crate::shading::dual`]) — light forward-scattered
//!   through the hair in front and back-scattered by neighbours; `false` leaves
//!   single scattering (too dark for light hair: blond harolongo −8.3 % against
//!   the reference, −0.0 % with it). The reference path-traces multiple
//!   scattering whatever this says (`--max-bounces`).
//!
//! Keys of the other model are errors (`kd` in a physical material, `melanin` in a
//! Kajiya–Kay one).

use super::SceneError;
use super::file::Ctx;
use crate::shading::Material;
use crate::shading::far_field::FarField;
use crate::shading::fibre::{FibreParams, MAX_MELANIN, absorption_from_colour, absorption_from_melanin};
use glam::Vec3;
use serde::Deserialize;
use std::sync::Arc;

/// `multiple_scattering` when the material does not say: on, since it measured
/// closer to the reference on all four real scenes of docs/accuracy.md (and
/// equal on the dark one) for about 1.2–1.4× the single-scattering frame.
pub const DEFAULT_MULTIPLE_SCATTERING: bool = true;

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct MaterialToml {
    model: Option<ModelToml>,
    colour: Option<[f32; 3]>,
    kd: Option<f32>,
    ks: Option<f32>,
    exponent: Option<f32>,
    ka: Option<f32>,
    melanin: Option<f32>,
    melanin_redness: Option<f32>,
    absorption: Option<[f32; 3]>,
    tint: Option<[f32; 3]>,
    roughness: Option<f32>,
    radial_roughness: Option<f32>,
    ior: Option<f32>,
    tilt_deg: Option<f32>,
    coat: Option<f32>,
    multiple_scattering: Option<bool>,
}

#[derive(Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
enum ModelToml {
    KajiyaKay,
    Physical,
}

impl MaterialToml {
    /// The first Kajiya–Kay key given.
    fn kajiya_kay_key(&self) -> Option<&'static str> {
        [
            ("colour", self.colour.is_some()),
            ("kd", self.kd.is_some()),
            ("ks", self.ks.is_some()),
            ("exponent", self.exponent.is_some()),
            ("ka", self.ka.is_some()),
        ]
        .into_iter()
        .find_map(|(k, given)| given.then_some(k))
    }

    /// The first physical key given.
    fn physical_key(&self) -> Option<&'static str> {
        [
            ("melanin", self.melanin.is_some()),
            ("melanin_redness", self.melanin_redness.is_some()),
            ("absorption", self.absorption.is_some()),
            ("tint", self.tint.is_some()),
            ("roughness", self.roughness.is_some()),
            ("radial_roughness", self.radial_roughness.is_some()),
            ("ior", self.ior.is_some()),
            ("tilt_deg", self.tilt_deg.is_some()),
            ("coat", self.coat.is_some()),
            ("multiple_scattering", self.multiple_scattering.is_some()),
        ]
        .into_iter()
        .find_map(|(k, given)| given.then_some(k))
    }
}

/// `lo ≤ x ≤ hi` (or `lo < x` with `open_lo`), false for NaN.
fn within(x: f32, lo: f32, hi: f32, open_lo: bool) -> bool {
    x.is_finite() && x <= hi && if open_lo { x > lo } else { x >= lo }
}

impl Ctx<'_> {
    /// A Kajiya–Kay material (objects, and hair without `model = "physical"`).
    pub(super) fn material(
        &self,
        span: std::ops::Range<usize>,
        key: &str,
        base: Material,
        m: &MaterialToml,
    ) -> Result<Material, SceneError> {
        if m.model == Some(ModelToml::Physical) {
            return Err(self.invalid(span, &format!("{key}.model"), "the physical fibre model is for hair only"));
        }
        if let Some(k) = m.physical_key() {
            return Err(self.invalid(span, &format!("{key}.{k}"), "belongs to `model = \"physical\"` (hair only)"));
        }
        let out = Material {
            colour: m.colour.map_or(base.colour, Vec3::from),
            kd: m.kd.unwrap_or(base.kd),
            ks: m.ks.unwrap_or(base.ks),
            exponent: m.exponent.unwrap_or(base.exponent),
            ka: m.ka.unwrap_or(base.ka),
        };
        let ok = out.colour.is_finite()
            && out.colour.min_element() >= 0.0
            && [out.kd, out.ks, out.ka].iter().all(|v| v.is_finite() && *v >= 0.0)
            && out.exponent.is_finite()
            && out.exponent >= 0.0;
        if !ok {
            return Err(self.invalid(span, key, "colour, kd, ks, ka and exponent must be finite and non-negative"));
        }
        Ok(out)
    }

    /// A hair layer's material: Kajiya–Kay, or the physical fibre's table as well.
    pub(super) fn hair_material(
        &self,
        span: std::ops::Range<usize>,
        key: &str,
        m: &MaterialToml,
    ) -> Result<(Material, Option<Arc<FarField>>), SceneError> {
        if m.model != Some(ModelToml::Physical) {
            return Ok((self.material(span, key, Material::HAIR, m)?, None));
        }
        if let Some(k) = m.kajiya_kay_key() {
            return Err(self.invalid(
                span,
                &format!("{key}.{k}"),
                "belongs to the Kajiya–Kay model, not `model = \"physical\"`",
            ));
        }
        let params = self.fibre_params(span, key, m)?;
        let mut far = FarField::new(params);
        far.multiple_scattering = m.multiple_scattering.unwrap_or(DEFAULT_MULTIPLE_SCATTERING);
        Ok((Material::HAIR, Some(Arc::new(far))))
    }

    fn fibre_params(
        &self,
        span: std::ops::Range<usize>,
        key: &str,
        m: &MaterialToml,
    ) -> Result<FibreParams, SceneError> {
        let bad = |k: &str, what: &str| self.invalid(span.clone(), &format!("{key}.{k}"), what);
        let check = |k: &str, v: Option<f32>, default: f32, lo: f32, hi: f32, open_lo: bool, what: &str| {
            let v = v.unwrap_or(default);
            if within(v, lo, hi, open_lo) { Ok(v) } else { Err(bad(k, what)) }
        };
        let melanin = check("melanin", m.melanin, 0.7, 0.0, MAX_MELANIN, false, "must lie in [0, 0.999]")?;
        let redness = check("melanin_redness", m.melanin_redness, 0.2, 0.0, 1.0, false, "must lie in [0, 1]")?;
        let roughness = check("roughness", m.roughness, 0.3, 0.0, 1.0, true, "must lie in (0, 1]")?;
        let radial = check("radial_roughness", m.radial_roughness, 0.3, 0.0, 1.0, true, "must lie in (0, 1]")?;
        let ior = check("ior", m.ior, 1.55, 1.0, 3.0, true, "must lie in (1, 3]")?;
        let tilt_deg = check("tilt_deg", m.tilt_deg, 2.0, -15.0, 15.0, false, "must lie in [-15, 15] degrees")?;
        let coat = check("coat", m.coat, 0.0, 0.0, 1.0, false, "must lie in [0, 1] (a fraction of `roughness`)")?;
        let mut absorption = match m.absorption {
            Some(_) if m.melanin.is_some() || m.melanin_redness.is_some() => {
                return Err(bad("absorption", "give `absorption` or the melanin pair, not both"));
            }
            Some(a) => {
                let a = Vec3::from(a);
                if !(a.is_finite() && a.min_element() >= 0.0) {
                    return Err(bad("absorption", "must be finite and non-negative (per unit of fibre diameter)"));
                }
                a
            }
            None => absorption_from_melanin(melanin, redness),
        };
        if let Some(t) = m.tint {
            let t = Vec3::from(t);
            if !(t.is_finite() && t.min_element() > 0.0 && t.max_element() <= 1.0) {
                return Err(bad("tint", "each channel must lie in (0, 1]"));
            }
            absorption += absorption_from_colour(t, radial);
        }
        Ok(FibreParams { absorption, roughness, radial_roughness: radial, ior, tilt_deg, coat })
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    /// A scene whose hair table starts on line 2, its material `m` on line 4.
    fn parse_material(m: &str) -> Result<crate::scene::Scene, String> {
        let text = format!(
            "default_lights = false\n[[hair]]\ngenerate = {{ preset = \"default\", strands = 4 }}\nmaterial = {{ {m} }}\n"
        );
        crate::scene::parse(&text, Path::new("t.toml")).map_err(|e| e.to_string())
    }

    #[test]
    fn physical_materials_parse_and_kajiya_kay_stays_the_default() {
        let s = parse_material("model = \"physical\", melanin = 0.35, melanin_redness = 0.5, tint = [1, 1, 1], roughness = 0.3, radial_roughness = 0.3, coat = 0.0, ior = 1.55, tilt_deg = 2.0").unwrap();
        let f = s.hair[0].fibre.as_ref().expect("physical");
        assert_eq!(f.fibre.params.absorption, crate::shading::fibre::absorption_from_melanin(0.35, 0.5));
        let s = parse_material("model = \"physical\", absorption = [0.2, 0.4, 0.8]").unwrap();
        assert_eq!(s.hair[0].fibre.as_ref().unwrap().fibre.params.absorption, glam::Vec3::new(0.2, 0.4, 0.8));
        assert_eq!(s.hair[0].fibre.as_ref().unwrap().multiple_scattering, super::DEFAULT_MULTIPLE_SCATTERING);
        assert_eq!(s.hair[0].fibre.as_ref().unwrap().fibre.params.coat, 0.0, "coat defaults to 0");
        // A coat reaches the fibre: R's variance is that of (1 − coat)·β, TT's stays β's.
        let coated = parse_material("model = \"physical\", roughness = 0.3, coat = 0.7").unwrap();
        let f = &coated.hair[0].fibre.as_ref().unwrap().fibre;
        let bare = crate::shading::fibre::Fibre::new(s.hair[0].fibre.as_ref().unwrap().fibre.params);
        assert_eq!(f.params.coat, 0.7);
        let fit = |b: f32| (0.726 * b + 0.812 * b * b + 3.7 * b.powi(20)).powi(2);
        assert!((f.variance(0) - fit((1.0 - 0.7) * 0.3)).abs() < 1e-6, "{}", f.variance(0));
        assert!((bare.variance(0) - fit(0.3)).abs() < 1e-6);
        assert_eq!(
            (f.variance(1), f.variance(2), f.variance(3)),
            (bare.variance(1), bare.variance(2), bare.variance(3))
        );
        for c in [0.0, 1.0] {
            assert!(parse_material(&format!("model = \"physical\", coat = {c}")).is_ok(), "coat {c} is in range");
        }
        for on in [true, false] {
            let s = parse_material(&format!("model = \"physical\", multiple_scattering = {on}")).unwrap();
            assert_eq!(s.hair[0].fibre.as_ref().unwrap().multiple_scattering, on);
        }
        assert!(parse_material("multiple_scattering = true").err().unwrap().contains("multiple_scattering"));
        for kk in ["kd = 0.5", "model = \"kajiya-kay\", kd = 0.5"] {
            let s = parse_material(kk).unwrap();
            assert!(s.hair[0].fibre.is_none());
            assert_eq!(s.hair[0].material.kd, 0.5);
        }
    }

    #[test]
    fn bad_physical_materials_are_errors_naming_the_line_and_key() {
        let p = "model = \"physical\", ";
        let cases = [
            (format!("{p}melanin = -0.1"), "material.melanin"),
            (format!("{p}melanin = 1.0"), "material.melanin"),
            (format!("{p}melanin_redness = 1.5"), "material.melanin_redness"),
            (format!("{p}roughness = 0.0"), "material.roughness"),
            (format!("{p}roughness = 1.2"), "material.roughness"),
            (format!("{p}radial_roughness = 0.0"), "material.radial_roughness"),
            (format!("{p}radial_roughness = 1.01"), "material.radial_roughness"),
            (format!("{p}ior = 1.0"), "material.ior"),
            (format!("{p}coat = 1.5"), "material.coat"),
            (format!("{p}coat = -0.1"), "material.coat"),
            (format!("{p}coat = nan"), "must lie in [0, 1]"),
            (format!("{p}absorption = [0.1, -0.1, 0.2]"), "material.absorption"),
            (format!("{p}absorption = [0.1, 0.1, 0.2], melanin = 0.3"), "not both"),
            (format!("{p}tint = [0, 1, 1]"), "material.tint"),
            (format!("{p}tilt_deg = 40"), "material.tilt_deg"),
            (format!("{p}kd = 0.5"), "material.kd"),
            (format!("{p}colour = [1, 1, 1]"), "material.colour"),
            ("melanin = 0.3".to_string(), "material.melanin"),
            ("model = \"kajiya-kay\", roughness = 0.3".to_string(), "material.roughness"),
            (format!("{p}melanin = nan"), "material.melanin"),
        ];
        for (m, want) in cases {
            let e = parse_material(&m).err().unwrap_or_else(|| panic!("accepted: {m}"));
            assert!(e.contains("line 2") && e.contains(want), "{m}: {e}");
        }
        // An unknown model and an unknown key are syntax errors with their line.
        for m in ["model = \"marschner\"", "model = \"physical\", shine = 1"] {
            let e = parse_material(m).err().unwrap_or_else(|| panic!("accepted: {m}"));
            assert!(e.contains("line 4"), "{m}: {e}");
        }
    }
}
