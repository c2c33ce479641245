//! The fibre against its own integrals: white furnace, sampling consistency,
//! reciprocity where the model has it, and the look of hair (two longitudinal
//! highlights moved by the tilt, TT brighter in light hair).

use super::*;
use crate::shading::far_field::FarField;

fn params(absorption: Vec3, roughness: f32, radial_roughness: f32, tilt_deg: f32) -> FibreParams {
    FibreParams { absorption, roughness, radial_roughness, ior: 1.55, tilt_deg, coat: 0.0 }
}

/// `∫ g(θ, φ) dω` over the sphere by the midpoint rule (`dω = cos θ dθ dφ`).
fn sphere_integral(n_theta: usize, n_phi: usize, mut g: impl FnMut(f32, f32) -> f64) -> f64 {
    let (dt, dp) = (std::f64::consts::PI / n_theta as f64, 2.0 * std::f64::consts::PI / n_phi as f64);
    let mut sum = 0.0;
    for i in 0..n_theta {
        let theta = -std::f64::consts::FRAC_PI_2 + (i as f64 + 0.5) * dt;
        for j in 0..n_phi {
            let phi = -std::f64::consts::PI + (j as f64 + 0.5) * dp;
            sum += g(theta as f32, phi as f32) * theta.cos() * dt * dp;
        }
    }
    sum
}

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
    }
}

#[test]
fn log_i0_matches_the_series() {
    for k in 0..=400 {
        let x = f64::from(k) * 0.125;
        // I0(x) = Σ (x²/4)^i / (i!)², summed until it stops changing.
        let (mut term, mut sum) = (1.0f64, 1.0f64);
        for i in 1..400 {
            term *= x * x / 4.0 / (f64::from(i) * f64::from(i));
            sum += term;
            if term < sum * 1e-17 {
                break;
            }
        }
        let want = sum.ln() - x;
        let got = f64::from(log_i0_minus_x(x as f32));
        assert!((got - want).abs() < 2e-6, "x {x}: {got} vs {want}");
    }
}

#[test]
fn mp_integrates_to_one_and_is_symmetric_down_to_low_variance() {
    for beta in [0.05f32, 0.1, 0.3, 0.6, 1.0] {
        let f = Fibre::new(params(Vec3::ZERO, beta, 0.3, 0.0));
        for p in [1usize, 0, 2] {
            for theta_o in [-1.2f32, -0.4, 0.0, 0.7, 1.45] {
                let (so, co) = theta_o.sin_cos();
                let n = 20_000;
                let mut total = 0.0f64;
                for i in 0..n {
                    let th = -FRAC_PI_2 + (i as f32 + 0.5) * PI / n as f32;
                    let (si, ci) = th.sin_cos();
                    total += f64::from(f.longitudinal(p, si, ci, so, co) * ci) * f64::from(PI / n as f32);
                    let swapped = f.longitudinal(p, so, co, si, ci);
                    let m = f.longitudinal(p, si, ci, so, co);
                    assert!((m - swapped).abs() <= 1e-5 * m.max(1.0), "symmetry β {beta} p {p}");
                }
                assert!((total - 1.0).abs() < 5e-3, "β {beta} lobe {p} θo {theta_o}: ∫Mp cos = {total}");
            }
        }
    }
}

/// The worst |∫ f cos θi dωi − 1| of a non-absorbing fibre at fixed offsets `h`
/// over a few outgoing directions (`n_theta` rows of the sphere), each within 1 %.
fn fixed_h_furnace(f: &Fibre, n_theta: usize) -> f64 {
    let mut worst = 0.0f64;
    for theta_o in [-0.9f32, 0.1, 1.2] {
        let wo = direction(theta_o, 0.4);
        for h in [-0.7f32, 0.0, 0.95] {
            let total = sphere_integral(n_theta, 400, |t, p| f64::from(f.value(h, direction(t, p), wo).x));
            worst = worst.max((total - 1.0).abs());
            assert!((total - 1.0).abs() < 0.01, "{:?} θo {theta_o} h {h}: {total}", f.params);
        }
    }
    worst
}

/// [`fixed_h_furnace`] for the far field (averaged over `h`), whose albedo must be 1
/// too.
fn far_field_furnace(ff: &FarField, n_theta: usize) -> f64 {
    let mut worst = 0.0f64;
    for theta_o in [-1.3f32, -0.5, 0.0, 0.8] {
        let (so, co) = theta_o.sin_cos();
        let total = sphere_integral(n_theta, 256, |t, p| {
            let (si, ci) = t.sin_cos();
            f64::from(ff.value_at(si, ci, so, co, p.abs()).y)
        });
        worst = worst.max((total - 1.0).abs());
        assert!((total - 1.0).abs() < 0.01, "far field {:?} θo {theta_o}: {total}", ff.fibre.params);
        assert!((ff.albedo(so).y - 1.0).abs() < 1e-3, "albedo {}", ff.albedo(so));
    }
    worst
}

#[test]
fn fibre_white_furnace_at_fixed_h_conserves_energy() {
    let mut worst = 0.0f64;
    for beta in [0.15f32, 0.3, 0.7] {
        for beta_n in [0.2f32, 0.5, 0.9] {
            let f = Fibre::new(params(Vec3::ZERO, beta, beta_n, 0.0));
            worst = worst.max(fixed_h_furnace(&f, 400));
        }
    }
    eprintln!("fixed-h furnace: worst |∫ f cos θi dωi − 1| = {worst:.5}");
}

#[test]
fn far_field_white_furnace_conserves_energy_and_the_albedo_matches() {
    let mut worst = 0.0f64;
    for beta in [0.15f32, 0.3, 0.7] {
        for beta_n in [0.2f32, 0.5, 0.9] {
            let ff = FarField::new(params(Vec3::ZERO, beta, beta_n, 0.0));
            worst = worst.max(far_field_furnace(&ff, 500));
        }
    }
    eprintln!("far-field furnace: worst |∫ f̄ cos θi dωi − 1| = {worst:.5}");
    // With the tilt the shifted Mp loses a little at grazing angles: still 1 %.
    let ff = FarField::new(params(Vec3::ZERO, 0.3, 0.3, 3.0));
    let total = sphere_integral(500, 256, |t, p| {
        let (si, ci) = t.sin_cos();
        f64::from(ff.value_at(si, ci, 0.3f32.sin(), 0.3f32.cos(), p.abs()).x)
    });
    assert!((total - 1.0).abs() < 0.01, "tilted: {total}");
}

#[test]
fn far_field_table_matches_a_fine_h_quadrature() {
    for beta_n in [0.2f32, 0.3, 0.6] {
        let p = params(absorption_from_melanin(0.3, 0.2), 0.3, beta_n, 2.0);
        let (table, fine) = (FarField::new(p), FarField::with_nodes(p, 4096));
        let fibre = Fibre::new(p);
        // The rejected alternative: a 16-node midpoint rule in γ per shading.
        let quad16 = |wi: Vec3, wo: Vec3| {
            let dg = PI / 16.0;
            (0..16)
                .map(|k| {
                    let g = -FRAC_PI_2 + (k as f32 + 0.5) * dg;
                    fibre.value(g.sin(), wi, wo).x * 0.5 * g.cos() * dg
                })
                .sum::<f32>()
        };
        let (mut peak, mut worst, mut worst16) = (0.0f32, 0.0f32, 0.0f32);
        for i in 0..60 {
            let (ti, to) = (-1.4 + 0.047 * i as f32, 1.3 - 0.043 * i as f32);
            for k in 0..90 {
                let phi = PI * k as f32 / 89.0;
                let (si, ci) = ti.sin_cos();
                let (so, co) = to.sin_cos();
                let a = table.value_at(si, ci, so, co, phi).x;
                let b = fine.value_at(si, ci, so, co, phi).x;
                peak = peak.max(b);
                worst = worst.max((a - b).abs());
                if k % 3 == 0 {
                    worst16 = worst16.max((quad16(direction(ti, phi), direction(to, 0.0)) - b).abs());
                }
            }
        }
        eprintln!(
            "βn {beta_n}: vs 4096 nodes, worst error: table {worst:.4}, 16 nodes {worst16:.4}, of peak {peak:.4}"
        );
        assert!(worst < 0.002 * peak, "βn {beta_n}: {worst} vs peak {peak}");
    }
}

#[test]
fn fibre_sampler_density_integrates_to_one_and_matches_its_samples() {
    for (beta, beta_n, h) in [(0.2f32, 0.3f32, 0.3f32), (0.5, 0.7, -0.8), (0.3, 0.2, 0.0)] {
        sampler_matches_density(&Fibre::new(params(absorption_from_melanin(0.3, 0.3), beta, beta_n, 2.0)), h);
    }
}

/// The sampler against its density for the eye at θo = 0.35, φo = 1: the density
/// integrates to 1, the samples' estimate of `∫ f cos θi` matches the quadrature,
/// and an 8 × 8 histogram in (sin θ, φ) matches the density's mass per bin.
fn sampler_matches_density(f: &Fibre, h: f32) {
    let wo = direction(0.35, 1.0);
    let pdf_total = sphere_integral(400, 400, |t, p| f64::from(f.pdf(h, direction(t, p), wo)));
    assert!((pdf_total - 1.0).abs() < 0.01, "∫ pdf = {pdf_total}");
    let uniform = sphere_integral(400, 400, |t, p| f64::from(f.value(h, direction(t, p), wo).y));
    // Monte Carlo with the sampler, and a histogram of the samples against the pdf.
    let (n, bins) = (200_000, 8usize);
    let mut rng = Rng(7);
    let mut estimate = 0.0f64;
    let mut counts = vec![0u32; bins * bins];
    for _ in 0..n {
        let s = f.sample(h, wo, [rng.next(), rng.next(), rng.next(), rng.next()]);
        assert!(s.pdf > 0.0 && s.pdf.is_finite() && s.value.is_finite(), "{s:?}");
        let pdf = f.pdf(h, s.wi, wo);
        assert!((pdf - s.pdf).abs() <= 1e-4 * pdf, "returned pdf {} vs {pdf}", s.pdf);
        estimate += f64::from(s.value.y / s.pdf) / f64::from(n);
        let (sin, _, phi) = angles(s.wi);
        let bi = (((sin + 1.0) * 0.5 * bins as f32) as usize).min(bins - 1);
        let bj = (((phi + PI) / (2.0 * PI) * bins as f32) as usize).min(bins - 1);
        counts[bi * bins + bj] += 1;
    }
    assert!((estimate - uniform).abs() < 0.02 * uniform, "sampled {estimate} vs quadrature {uniform}");
    for bi in 0..bins {
        for bj in 0..bins {
            // The pdf's mass over the bin, by a finer quadrature in (sin θ, φ).
            let m = 24;
            let mut mass = 0.0f64;
            for a in 0..m {
                let sin = -1.0 + 2.0 * ((bi * m + a) as f32 + 0.5) / (bins * m) as f32;
                for b in 0..m {
                    let phi = -PI + 2.0 * PI * ((bj * m + b) as f32 + 0.5) / (bins * m) as f32;
                    let w = direction(sin.asin(), phi);
                    let cell = (2.0 / (bins * m) as f64) * (2.0 * std::f64::consts::PI / (bins * m) as f64);
                    mass += f64::from(f.pdf(h, w, wo)) * cell;
                }
            }
            let got = f64::from(counts[bi * bins + bj]) / f64::from(n);
            let sigma = (mass / f64::from(n)).sqrt();
            assert!((got - mass).abs() < 5.0 * sigma + 0.002, "bin ({bi}, {bj}): {got} vs {mass}");
        }
    }
}

/// `f̄(θi, θo) = f̄(θo, θi)` on the specular cone θo = −θi (where |θi| = |θo|, so
/// Ap(θo) = Ap(θi), and Mp is symmetric), at 2000 random angles.
fn reciprocal_on_the_specular_cone(ff: &FarField, rng: &mut Rng) {
    for _ in 0..2000 {
        let ti = (rng.next() - 0.5) * 3.0;
        let phi = rng.next() * PI;
        let (si, ci) = ti.sin_cos();
        let a = ff.value_at(si, ci, -si, ci, phi);
        let b = ff.value_at(-si, ci, si, ci, phi);
        assert!((a - b).abs().max_element() <= 1e-5 * a.max_element().max(1e-3), "{ti} {phi}: {a} vs {b}");
    }
}

#[test]
fn fibre_far_field_is_reciprocal_on_the_specular_cone() {
    let ff = FarField::new(params(absorption_from_melanin(0.4, 0.3), 0.25, 0.3, 0.0));
    let mut rng = Rng(3);
    reciprocal_on_the_specular_cone(&ff, &mut rng);
    // Off the cone Ap follows θo only; the asymmetry stays bounded (measured).
    let mut worst = 0.0f32;
    for _ in 0..2000 {
        let (ti, to, phi) = ((rng.next() - 0.5) * 2.0, (rng.next() - 0.5) * 2.0, rng.next() * PI);
        let (si, ci) = ti.sin_cos();
        let (so, co) = to.sin_cos();
        let a = ff.value_at(si, ci, so, co, phi).y;
        let b = ff.value_at(so, co, si, ci, phi).y;
        worst = worst.max((a - b).abs() / a.max(b).max(0.05));
    }
    eprintln!("off-cone reciprocity: worst relative difference {worst:.3}");
    assert!(worst < 0.5, "{worst}");
}

/// Local maxima of `g` over θo in degrees, with their values.
fn peaks(lo: f32, hi: f32, step: f32, g: impl Fn(f32) -> f32) -> Vec<(f32, f32)> {
    let n = ((hi - lo) / step) as usize;
    let v: Vec<f32> = (0..=n).map(|i| g((lo + step * i as f32).to_radians())).collect();
    (1..n).filter(|&i| v[i] > v[i - 1] && v[i] >= v[i + 1]).map(|i| (lo + step * i as f32, v[i])).collect()
}

#[test]
fn fibre_tilt_moves_r_by_two_alpha_and_trt_by_minus_four_alpha() {
    let theta_i = 30f32.to_radians();
    let (si, ci) = theta_i.sin_cos();
    let peak_of = |f: &Fibre, p: usize| {
        let m = peaks(-89.0, 89.0, 0.02, |t| f.longitudinal(p, si, ci, t.sin(), t.cos()));
        m.iter().copied().fold((0.0, 0.0), |a, b| if b.1 > a.1 { b } else { a }).0
    };
    let alpha = 3.0;
    let flat = Fibre::new(params(Vec3::ZERO, 0.2, 0.3, 0.0));
    let tilted = Fibre::new(params(Vec3::ZERO, 0.2, 0.3, alpha));
    for (p, want) in [(0usize, 2.0 * alpha), (1, -alpha), (2, -4.0 * alpha)] {
        let (a, b) = (peak_of(&flat, p), peak_of(&tilted, p));
        eprintln!("lobe {p}: peak {a:.2}° untilted, {b:.2}° tilted (shift {:.2}°, model {want}°)", b - a);
        // The untilted lobe peaks at the mirror direction, −θi (within the skew of
        // cos θ·Mp for a wide lobe); the tilt moves it by the model's shift.
        assert!((a + 30.0).abs() < 2.5, "lobe {p}: {a}");
        assert!((b - a - want).abs() < 0.1 * want.abs(), "lobe {p}: shift {} vs {want}", b - a);
    }
}

#[test]
fn fibre_hair_shows_two_longitudinal_highlights_and_light_hair_transmits_more() {
    // Smooth, strongly tilted, medium-brown fibre, eye on the light's side.
    let alpha = 4.0f32;
    let ff = FarField::new(params(absorption_from_melanin(0.3, 0.2), 0.1, 0.3, alpha));
    let theta_i = 20f32.to_radians();
    let (si, ci) = theta_i.sin_cos();
    let profile = |t: f32| ff.value_at(si, ci, t.sin(), t.cos(), 0.3).y;
    let found = peaks(-89.0, 89.0, 0.1, profile);
    let max = found.iter().map(|p| p.1).fold(0.0, f32::max);
    let strong: Vec<_> = found.into_iter().filter(|p| p.1 > 0.05 * max).collect();
    eprintln!("longitudinal highlights at φ = 0.3: {strong:?}");
    assert_eq!(strong.len(), 2, "{strong:?}");
    // R at −θi + 2α, TRT at −θi − 4α (the wider TRT lobe's peak sits nearer 0).
    assert!((strong[1].0 - (-20.0 + 2.0 * alpha)).abs() < 1.5, "R {strong:?}");
    assert!((strong[0].0 - (-20.0 - 4.0 * alpha)).abs() < 3.0, "TRT {strong:?}");
    // Forward scattering (φ = π, θo = −θi − α: the TT peak), light vs dark hair.
    let tt = |melanin: f32| {
        let f = FarField::new(params(absorption_from_melanin(melanin, 0.2), 0.3, 0.3, 2.0));
        let t = -theta_i - 2f32.to_radians();
        f.value_at(si, ci, t.sin(), t.cos(), PI)
    };
    let (blond, dark) = (tt(0.1), tt(0.9));
    eprintln!("TT at the forward peak: melanin 0.1 {blond}, 0.9 {dark}");
    assert!(blond.y > 10.0 * dark.y && blond.x > blond.z, "{blond} vs {dark}");
}

#[test]
fn fibre_values_stay_finite_for_degenerate_directions() {
    let f = Fibre::new(coated(absorption_from_melanin(0.99, 1.0), 0.001, 0.001, 15.0, 1.0));
    let ff = FarField::new(f.params);
    let dirs = [Vec3::X, -Vec3::X, Vec3::Y, Vec3::new(1.0, 1e-7, 0.0).normalize(), Vec3::ZERO, Vec3::NAN];
    for &wi in &dirs {
        for &wo in &dirs {
            for h in [-1.0, 0.0, 1.0, f32::NAN] {
                assert!(f.value(h, wi, wo).is_finite() && f.pdf(h, wi, wo).is_finite(), "{wi} {wo} {h}");
            }
            for t in [Vec3::X, Vec3::Z, Vec3::ZERO] {
                assert!(ff.value(t, wi, wo).is_finite(), "{t} {wi} {wo}");
            }
        }
    }
}

/// The parameters with a coat.
fn coated(absorption: Vec3, roughness: f32, radial_roughness: f32, tilt_deg: f32, coat: f32) -> FibreParams {
    FibreParams { coat, ..params(absorption, roughness, radial_roughness, tilt_deg) }
}

#[test]
fn a_coated_fibre_conserves_energy_samples_its_density_and_stays_reciprocal() {
    // White furnace at fixed h and seen from far, coat 0.7 (R's β 0.3 → 0.09).
    let mut worst = 0.0f64;
    for (beta, beta_n) in [(0.3f32, 0.3f32), (0.6, 0.5)] {
        let f = Fibre::new(coated(Vec3::ZERO, beta, beta_n, 2.0, 0.7));
        worst = worst.max(fixed_h_furnace(&f, 600));
        worst = worst.max(far_field_furnace(&FarField::new(f.params), 600));
    }
    eprintln!("coat 0.7 furnace: worst |∫ f cos θi dωi − 1| = {worst:.5}");
    // The sampler draws R with the coated variance: its histogram is its density.
    for h in [0.3f32, -0.8] {
        sampler_matches_density(&Fibre::new(coated(absorption_from_melanin(0.3, 0.3), 0.3, 0.3, 2.0, 0.7)), h);
    }
    // Reciprocal on the specular cone, as without a coat.
    let ff = FarField::new(coated(absorption_from_melanin(0.4, 0.3), 0.25, 0.3, 0.0, 0.7));
    reciprocal_on_the_specular_cone(&ff, &mut Rng(5));
}

/// The peak and the standard deviation (degrees) of a lobe sampled over θ in degrees.
fn peak_and_width(lo: f32, hi: f32, step: f32, g: impl Fn(f32) -> f32) -> (f32, f64) {
    let n = ((hi - lo) / step) as usize;
    let v: Vec<(f64, f64)> =
        (0..=n).map(|i| lo + step * i as f32).map(|d| (f64::from(d), f64::from(g(d.to_radians())))).collect();
    let peak = v.iter().map(|p| p.1).fold(0.0, f64::max) as f32;
    let sum: f64 = v.iter().map(|p| p.1).sum();
    let mean = v.iter().map(|p| p.0 * p.1).sum::<f64>() / sum;
    let var = v.iter().map(|p| (p.0 - mean).powi(2) * p.1).sum::<f64>() / sum;
    (peak, var.sqrt())
}

#[test]
fn a_coat_sharpens_the_r_highlight_alone_by_the_reduced_roughness() {
    // β = 0.3, coat = 0.7: R's roughness 0.09, its variance the fit of 0.09.
    let fit = |b: f32| (0.726 * b + 0.812 * b * b + 3.7 * b.powi(20)).powi(2);
    let (v0, vr) = (fit(0.3), fit(0.09));
    let bare = Fibre::new(coated(absorption_from_melanin(0.7, 0.2), 0.3, 0.3, 2.0, 0.0));
    let coat = Fibre::new(coated(absorption_from_melanin(0.7, 0.2), 0.3, 0.3, 2.0, 0.7));
    assert!((coat.variance(0) - vr).abs() < 1e-7 && (bare.variance(0) - v0).abs() < 1e-6);
    let theta_i = 30f32.to_radians();
    let (si, ci) = theta_i.sin_cos();
    // TT, TRT and the residual are untouched, bit for bit.
    for p in 1..4 {
        for k in 0..90 {
            let t = (-89.0 + 2.0 * k as f32).to_radians();
            assert_eq!(bare.longitudinal(p, si, ci, t.sin(), t.cos()), coat.longitudinal(p, si, ci, t.sin(), t.cos()));
        }
    }
    // R's longitudinal lobe over θo: narrower and higher by about √(v0/vR) = 4.04
    // (the lobe is near-Gaussian of variance v where v is small). Measured: peak
    // 1.614 → 6.412 (×3.97), standard deviation 18.01° → 4.13° (÷4.36; √vR is
    // 4.12°; the wide uncoated lobe is skewed by cos θ, so its width is not √v0).
    let lobe = |f: &Fibre| peak_and_width(-89.0, 89.0, 0.02, |t| f.longitudinal(0, si, ci, t.sin(), t.cos()));
    let ((p0, w0), (p1, w1)) = (lobe(&bare), lobe(&coat));
    let want = (v0 / vr).sqrt();
    eprintln!(
        "R lobe: peak {p0:.4} → {p1:.4} (×{:.3}), width {w0:.3}° → {w1:.3}° (÷{:.3}); √(v0/vR) = {want:.3}, √vR = {:.3}°",
        p1 / p0,
        w0 / w1,
        vr.sqrt().to_degrees()
    );
    assert!((w1 - f64::from(vr.sqrt().to_degrees())).abs() < 0.03 * w1, "coated width {w1}° vs √vR");
    assert!((p1 / p0 - want).abs() < 0.1 * want, "peak ratio {} vs {want}", p1 / p0);
    assert!((w0 / w1 - f64::from(want)).abs() < 0.1 * f64::from(want), "width ratio {} vs {want}", w0 / w1);
    // Seen from far (the fast path's table, the reference's camera hit): the
    // backward highlight at φ = 0 rises where R dominates it, and the table is the
    // h-average of the coated fibre itself.
    let (ffb, ffc) = (FarField::new(bare.params), FarField::new(coat.params));
    let profile = |ff: &FarField| peak_and_width(-89.0, 89.0, 0.05, |t| ff.value_at(si, ci, t.sin(), t.cos(), 0.0).y);
    let ((q0, _), (q1, _)) = (profile(&ffb), profile(&ffc));
    eprintln!("far field at φ = 0: peak {q0:.4} → {q1:.4} (×{:.3})", q1 / q0);
    // Measured 0.0234 → 0.0797 (×3.41: TRT and the residual share the peak).
    assert!(q1 > 2.5 * q0, "{q0} → {q1}");
    // The table against ½∫ f(h) dh of the fibre the reference samples, by 1024
    // midpoint nodes in γ: the coat reaches both paths the same way.
    let mut worst = 0.0f32;
    for i in 0..20 {
        let to = -1.3 + 0.13 * i as f32;
        for k in 0..10 {
            let phi = PI * k as f32 / 9.0;
            let dg = PI / 1024.0;
            let avg: f32 = (0..1024)
                .map(|j| {
                    let g = -FRAC_PI_2 + (j as f32 + 0.5) * dg;
                    coat.value(g.sin(), direction(theta_i, phi), direction(to, 0.0)).y * 0.5 * g.cos() * dg
                })
                .sum();
            worst = worst.max((ffc.value_at(si, ci, to.sin(), to.cos(), phi).y - avg).abs());
        }
    }
    eprintln!("coated table vs the fibre's h-average: worst {worst:.5} of peak {q1:.4}");
    // Measured 0.42 % of the peak (the table's φ bins against point values).
    assert!(worst < 0.01 * q1, "table vs the fibre's h-average: {worst} of {q1}");
}
