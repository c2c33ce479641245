//! The reference renderer against analytic answers and against the fast path.

use crate::common;

use common::*;
use glam::Vec3;
use hairblend::reference::{ReferenceSettings, render as reference};

fn ref_render(s: &hairblend::scene::Scene, spp: u32) -> hairblend::image::Frame {
    let settings = ReferenceSettings { spp, ..Default::default() };
    reference(s, &settings).unwrap_or_else(|e| panic!("{e}")).0
}

/// Overlap of `[a, b]` with `[lo, hi]`.
fn overlap(a: f64, b: f64, lo: f64, hi: f64) -> f64 {
    (b.min(hi) - a.max(lo)).max(0.0)
}

/// A long horizontal tube at depth 2 seen by a 64×32 camera: its silhouette is
/// the band between the two planes through the eye tangent to the cylinder,
/// rows `cy − f·tan(α0 ± β)` with `α0` the elevation of the axis and
/// `β = asin(r / D)`, so each pixel's exact coverage is the band's overlap with it.
fn tube_scene(dir: &std::path::Path) -> (hairblend::scene::Scene, Vec<f64>) {
    let (w, h, fov) = (64u32, 32u32, 60.0f64);
    let focal = f64::from(h) * 0.5 / (fov.to_radians() * 0.5).tan();
    let centre_row = 16.3;
    let y0 = 2.0 * (16.0 - centre_row) / focal;
    let r = 0.35 * (y0 * y0 + 4.0f64).sqrt() / focal;
    write_hair(dir, "tube.hsf", &[(vec![Vec3::new(-4.0, y0 as f32, -2.0), Vec3::new(4.0, y0 as f32, -2.0)], r as f32)]);
    let text = format!(
        "default_lights = false\nambient = [1.0, 1.0, 1.0]\nbackground = [0.0, 0.0, 0.0, 0.0]\n{}[[hair]]\nfile = \"tube.hsf\"\nmaterial = {{ colour = [1.0, 1.0, 1.0], ka = 1.0 }}\n",
        camera(w, h, fov as f32)
    );
    let d = (y0 * y0 + 4.0).sqrt();
    let (alpha0, beta) = ((y0 / 2.0).atan(), (r / d).asin());
    let top = 16.0 - focal * (alpha0 + beta).tan();
    let bottom = 16.0 - focal * (alpha0 - beta).tan();
    let rows = (0..h).map(|j| overlap(f64::from(j), f64::from(j) + 1.0, top, bottom)).collect();
    (scene(dir, &text), rows)
}

#[test]
fn a_single_tube_agrees_with_its_analytic_coverage_and_converges() {
    let dir = tempfile::tempdir().unwrap();
    let (s, rows) = tube_scene(dir.path());
    assert!((rows.iter().sum::<f64>() - 0.7).abs() < 0.01, "band {rows:?}");
    let mut errors = Vec::new();
    for spp in [1u32, 4, 16, 64, 256] {
        let f = ref_render(&s, spp);
        let mut sum = 0.0;
        let mut worst: f64 = 0.0;
        for y in 0..32 {
            for x in 0..64 {
                let i = (y * 64 + x) as usize;
                let e = (f64::from(f.hair_alpha[i]) - rows[y as usize]).abs();
                sum += e;
                worst = worst.max(e);
                // Radiance 1 over transparent black: colour equals alpha.
                assert!((f.rgba[i][0] - f.hair_alpha[i]).abs() < 1e-6);
                assert!((f.rgba[i][3] - f.hair_alpha[i]).abs() < 1e-6);
            }
        }
        let mean = sum / (64.0 * 2.0);
        errors.push((spp, mean, worst));
    }
    for w in errors.windows(2) {
        assert!(w[1].1 < w[0].1, "error must fall as spp grows: {errors:?}");
    }
    let (_, mean, worst) = errors[errors.len() - 1];
    assert!(mean < 0.01 && worst < 0.08, "256 spp: {errors:?}");
    // The mean over the band's rows is unbiased: the total matches to 0.2 %.
    let f = ref_render(&s, 256);
    let total: f64 = f.hair_alpha.iter().map(|&a| f64::from(a)).sum();
    let want = 64.0 * rows.iter().sum::<f64>();
    assert!((total - want).abs() < 2e-3 * want, "{total} vs {want}");
}

#[test]
fn the_reference_does_not_depend_on_threads() {
    let dir = tempfile::tempdir().unwrap();
    let (s, _) = tube_scene(dir.path());
    let one = reference(&s, &ReferenceSettings { spp: 9, threads: Some(1), ..Default::default() }).unwrap().0;
    let three = reference(&s, &ReferenceSettings { spp: 9, threads: Some(3), ..Default::default() }).unwrap().0;
    assert_eq!(one.rgba, three.rgba);
    assert_eq!(one.hair_alpha, three.hair_alpha);
}

#[test]
fn a_cancelled_reference_stops_with_an_error_and_an_uncancelled_one_is_the_same_frame() {
    use hairblend::cancel::CancelToken;
    use hairblend::reference::{ReferenceError, render_cancellable};
    let dir = tempfile::tempdir().unwrap();
    let (s, _) = tube_scene(dir.path());
    let settings = ReferenceSettings { spp: 4, threads: Some(2), ..Default::default() };
    let token = CancelToken::new();
    let kept = render_cancellable(&s, &settings, &token).unwrap().0;
    assert_eq!(kept.rgba, reference(&s, &settings).unwrap().0.rgba);
    token.cancel();
    let Err(e) = render_cancellable(&s, &settings, &token) else { panic!("a cancelled reference rendered") };
    assert!(matches!(e, ReferenceError::Interrupted), "{e}");
}

/// Thin strands, lit and unlit, with a sphere behind: the fast path and the
/// reference must agree on summed coverage and on the hair's radiance.
#[test]
fn the_fast_path_and_the_reference_agree_on_coverage_and_shading() {
    let dir = tempfile::tempdir().unwrap();
    let strands: Vec<_> = (0..8)
        .map(|i| {
            let y = -0.5 + 0.13 * i as f32;
            (line(Vec3::new(-0.6, y, -2.0), Vec3::new(0.6, y + 0.05, -2.1), 9), 0.002)
        })
        .collect();
    write_hair(dir.path(), "h.hsf", &strands);
    let text = format!(
        "ambient = [0.1, 0.1, 0.1]\nbackground = [0.0, 0.0, 0.0, 0.0]\n{}[[light]]\ntype = \"directional\"\ndirection = [0.3, -0.5, -1.0]\nintensity = [1.0, 1.0, 1.0]\nshadow = {{ enabled = false }}\n[[hair]]\nfile = \"h.hsf\"\nmaterial = {{ colour = [0.8, 0.6, 0.4], kd = 0.7, ks = 0.3, exponent = 20.0 }}\n",
        camera(96, 96, 50.0)
    );
    let s = scene(dir.path(), &text);
    let (fast, _) = render(&s);
    let refr = ref_render(&s, 64);
    let sum = |f: &hairblend::image::Frame| f.hair_alpha.iter().map(|&a| f64::from(a)).sum::<f64>();
    let (a, b) = (sum(&fast), sum(&refr));
    assert!((a - b).abs() < 0.03 * b, "coverage: fast {a}, reference {b}");
    // Coverage-weighted mean radiance (premultiplied colour over alpha, summed).
    let colour = |f: &hairblend::image::Frame| f.rgba.iter().map(|p| f64::from(p[0])).sum::<f64>();
    let (ca, cb) = (colour(&fast) / a, colour(&refr) / b);
    assert!((ca - cb).abs() < 0.03 * cb, "radiance: fast {ca}, reference {cb}");
    assert!(refr.rgba.iter().flatten().all(|v| v.is_finite()));
}

/// Strands 3–5 px wide — straight, bent by 30°, and nearly end-on — whose hair
/// alpha the fast path must give as the reference's round tubes do: round tips
/// and joints (flat ends missed up to a whole pixel there), a disc end-on.
fn wide_strands(dir: &std::path::Path) -> hairblend::scene::Scene {
    // One pixel at depth 2 of a 64-row, 40° camera.
    let px = 2.0 * 2.0 * 20f32.to_radians().tan() / 64.0;
    let z = -2.0;
    let strands = [
        (vec![Vec3::new(-0.9, 0.45, z), Vec3::new(-0.3, 0.45, z)], 2.0 * px),
        (vec![Vec3::new(-0.9, 0.0, z), Vec3::new(-0.55, 0.0, z), Vec3::new(-0.25, -0.17, z)], 1.5 * px),
        (vec![Vec3::new(0.5, 0.2, -1.9), Vec3::new(0.52, 0.21, -2.0), Vec3::new(0.54, 0.22, -2.1)], 2.5 * px),
    ];
    write_hair(dir, "wide.hsf", &strands);
    let text = format!(
        "default_lights = false\nambient = [1.0, 1.0, 1.0]\nbackground = [0.0, 0.0, 0.0, 0.0]\n{}[[hair]]\nfile = \"wide.hsf\"\nmaterial = {{ colour = [1.0, 1.0, 1.0], ka = 1.0 }}\n",
        camera(96, 64, 40.0)
    );
    scene(dir, &text)
}

#[test]
fn wide_strands_have_round_tips_and_joints_like_the_reference_tubes() {
    let dir = tempfile::tempdir().unwrap();
    let s = wide_strands(dir.path());
    let (fast, _) = render(&s);
    let refr = ref_render(&s, 256);
    let (mut worst, mut sum) = (0.0f64, 0.0f64);
    for (a, b) in fast.hair_alpha.iter().zip(&refr.hair_alpha) {
        let e = (f64::from(*a) - f64::from(*b)).abs();
        worst = worst.max(e);
        sum += e;
    }
    let total = |f: &hairblend::image::Frame| f.hair_alpha.iter().map(|&a| f64::from(a)).sum::<f64>();
    let (a, b) = (total(&fast), total(&refr));
    // Flat ends (e5c9486) missed whole pixels at the tips (worst 1.0) and 19 % of
    // the coverage. What is left is perspective: the fast path's width r·f/z does
    // not stretch a tube seen off the axis (its silhouette widens by about 1/cos
    // of the angle), 0.28 at the tip 24° off it; the reference's noise at 256 spp
    // is about 0.03 a pixel.
    assert!(worst < 0.3, "worst pixel {worst}, summed error {sum} of {b}");
    assert!(sum < 0.04 * b, "summed error {sum} of {b}");
    assert!((a - b).abs() < 0.04 * b, "coverage: fast {a}, reference {b}");
}

/// A strand under a sphere lit from above: shadow rays darken the umbra, leave
/// the rest lit, and a disc light softens the edge.
#[test]
fn shadow_rays_cast_the_sphere_on_the_hair_and_a_disc_light_softens_them() {
    let dir = tempfile::tempdir().unwrap();
    let focal = 64.0 / 30f32.to_radians().tan();
    write_hair(dir.path(), "h.hsf", &[(line(Vec3::new(-0.8, 0.0, -2.0), Vec3::new(0.8, 0.0, -2.0), 81), 3.0 / focal)]);
    let text = format!(
        "ambient = [0.0, 0.0, 0.0]\nbackground = [0.0, 0.0, 0.0, 0.0]\n{}[[light]]\ntype = \"point\"\nposition = [0.0, 3.0, -2.0]\nintensity = [9.0, 9.0, 9.0]\n[[hair]]\nfile = \"h.hsf\"\nmaterial = {{ colour = [1.0, 1.0, 1.0], kd = 1.0, ks = 0.0, ka = 0.0 }}\n[[object]]\ntype = \"sphere\"\ncenter = [0.0, 0.5, -2.0]\nradius = 0.2\n",
        camera(128, 128, 60.0)
    );
    let s = scene(dir.path(), &text);
    let row = |f: &hairblend::image::Frame| -> Vec<f32> {
        (0..128)
            .map(|x| {
                let p = pixel(f, x, 64);
                if p[3] > 0.0 { p[0] / p[3] } else { 0.0 }
            })
            .collect()
    };
    let hard = row(&ref_render(&s, 16));
    let soft_settings = ReferenceSettings { spp: 16, light_radius: 0.4, ..Default::default() };
    let soft = row(&reference(&s, &soft_settings).unwrap().0);
    // Umbra under the sphere: the shadow of radius 0.2·3/2.5 = 0.24 → ±15 columns.
    assert!(hard[64] < 1e-3, "umbra {}", hard[64]);
    assert!(hard[30] > 0.8 && hard[98] > 0.8, "lit {} {}", hard[30], hard[98]);
    let partial = |r: &[f32]| r.iter().filter(|&&v| v > 0.05 && v < 0.85).count();
    assert!(partial(&soft) > partial(&hard) + 4, "penumbra {} vs {}", partial(&soft), partial(&hard));
}

#[test]
fn the_command_renders_the_reference_and_rejects_bad_flags() {
    let dir = tempfile::tempdir().unwrap();
    let (_, _) = tube_scene(dir.path());
    let text = format!(
        "default_lights = false\nambient = [1.0, 1.0, 1.0]\n{}[[hair]]\nfile = \"tube.hsf\"\n",
        camera(32, 16, 60.0)
    );
    let scene_path = dir.path().join("tube.toml");
    std::fs::write(&scene_path, text).unwrap();
    let out = dir.path().join("ref.exr");
    let run = |extra: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_hairblend"))
            .arg("render")
            .arg(&scene_path)
            .arg("-o")
            .arg(&out)
            .args(extra)
            .output()
            .unwrap()
    };
    let ok = run(&["--reference", "--spp", "4", "--light-radius", "0.1"]);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    assert!(String::from_utf8_lossy(&ok.stderr).contains("reference at 4 spp"));
    let plate = hairblend::image::read_plate(&out).unwrap().plate;
    assert_eq!((plate.width, plate.height), (32, 16));
    for bad in [
        &["--spp", "4"][..],
        &["--reference", "--spp", "0"],
        &["--reference", "--light-radius", "-1"],
        &["--reference", "--under"],
    ] {
        let r = run(bad);
        assert!(!r.status.success(), "{bad:?} must fail");
    }
}

/// The strands of the shading comparison lit by a key light behind them and
/// shaded with the physical fibre of `melanin`.
fn physical_strands(dir: &std::path::Path, melanin: f32, shadows: bool) -> hairblend::scene::Scene {
    let strands: Vec<_> = (0..8)
        .map(|i| {
            let y = -0.5 + 0.13 * i as f32;
            (line(Vec3::new(-0.6, y, -2.0), Vec3::new(0.6, y + 0.05, -2.1), 9), 0.002)
        })
        .collect();
    write_hair(dir, "h.hsf", &strands);
    let text = format!(
        "ambient = [0.05, 0.05, 0.05]\nbackground = [0.0, 0.0, 0.0, 0.0]\n{}[[light]]\ntype = \"directional\"\ndirection = [0.3, -0.5, -1.0]\nintensity = [1.0, 1.0, 1.0]\nshadow = {{ enabled = {shadows} }}\n[[light]]\ntype = \"directional\"\ndirection = [-0.2, -0.3, 1.0]\nintensity = [0.8, 0.8, 0.8]\nshadow = {{ enabled = {shadows} }}\n[[hair]]\nfile = \"h.hsf\"\nmaterial = {{ model = \"physical\", melanin = {melanin}, roughness = 0.3, radial_roughness = 0.4, tilt_deg = 2.0 }}\n",
        camera(96, 96, 50.0)
    );
    scene(dir, &text)
}

/// Coverage-weighted mean luminance of the hair (premultiplied colour over alpha).
fn hair_luminance(f: &hairblend::image::Frame) -> f64 {
    let alpha: f64 = f.hair_alpha.iter().map(|&a| f64::from(a)).sum();
    let lum: f64 =
        f.rgba.iter().map(|p| 0.2126 * f64::from(p[0]) + 0.7152 * f64::from(p[1]) + 0.0722 * f64::from(p[2])).sum();
    lum / alpha
}

#[test]
fn the_physical_fibre_renders_alike_in_the_fast_path_and_the_reference() {
    let dir = tempfile::tempdir().unwrap();
    let s = physical_strands(dir.path(), 0.5, false);
    let (fast, _) = render(&s);
    let refr = ref_render(&s, 16);
    let (a, b) = (hair_luminance(&fast), hair_luminance(&refr));
    eprintln!("physical: fast {a:.5}, reference {b:.5} ({:+.2} %)", 100.0 * (a - b) / b);
    assert!(a > 0.0 && fast.rgba.iter().flatten().all(|v| v.is_finite()));
    // The same far-field lobe in both, shadows off: what differs is visibility
    // (coverage, the point tangents against the segments'). Measured −0.3 %.
    assert!((a - b).abs() < 0.03 * b, "fast {a}, reference {b}");
}

#[test]
fn blond_physical_hair_is_brighter_than_dark_hair() {
    let dir = tempfile::tempdir().unwrap();
    let blond = hair_luminance(&render(&physical_strands(dir.path(), 0.1, true)).0);
    let dark = hair_luminance(&render(&physical_strands(dir.path(), 0.9, true)).0);
    eprintln!("hair luminance: melanin 0.1 {blond:.5}, 0.9 {dark:.5}, ratio {:.2}", blond / dark);
    // Measured 7.4×: TT and TRT carry most of a light fibre's light.
    assert!(blond > 5.0 * dark, "blond {blond}, dark {dark}");
}

/// A dense patch of horizontal strands, about 3 deep, of the physical fibre of
/// `melanin`, lit from the front and above and from behind.
fn dense_patch(dir: &std::path::Path, melanin: f32, extra: &str) -> hairblend::scene::Scene {
    let mut strands = Vec::new();
    // Thinner than a shadow-map texel, as real hair is (the fast path's opacity
    // maps deposit a hair along its axis).
    // Placed at random (a fixed LCG) in a slab 0.016 deep: 4000 strands cover the
    // patch about 3.2 times over, so a light ray crosses about 3 of them.
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut next = || {
        seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (seed >> 40) as f32 / (1u64 << 24) as f32
    };
    for _ in 0..4000 {
        let y = -0.25 + 0.5 * next();
        let z = -2.0 - 0.016 * next();
        strands.push((line(Vec3::new(-0.3, y, z), Vec3::new(0.3, y + 0.01, z), 7), 0.0002));
    }
    write_hair(dir, "patch.hsf", &strands);
    let text = format!(
        "ambient = [0.0, 0.0, 0.0]\nbackground = [0.0, 0.0, 0.0, 0.0]\n{}[[light]]\ntype = \"directional\"\ndirection = [0.2, -0.6, -1.0]\nintensity = [1.0, 1.0, 1.0]\n[[light]]\ntype = \"directional\"\ndirection = [-0.1, -0.2, 1.0]\nintensity = [0.6, 0.6, 0.6]\n[[hair]]\nfile = \"patch.hsf\"\nmaterial = {{ model = \"physical\", melanin = {melanin}, roughness = 0.3, radial_roughness = 0.3, tilt_deg = 2.0{extra} }}\n",
        camera(40, 40, 16.0)
    );
    scene(dir, &text)
}

fn bounces_render(s: &hairblend::scene::Scene, spp: u32, max_bounces: u32) -> hairblend::image::Frame {
    let settings = ReferenceSettings { spp, max_bounces, ..Default::default() };
    reference(s, &settings).unwrap_or_else(|e| panic!("{e}")).0
}

#[test]
fn multiple_scattering_brightens_blond_hair_and_converges_over_bounces() {
    let dir = tempfile::tempdir().unwrap();
    let s = dense_patch(dir.path(), 0.15, "");
    let lum: Vec<(u32, f64)> =
        [1u32, 2, 4, 8, 16, 64].iter().map(|&n| (n, hair_luminance(&bounces_render(&s, 9, n)))).collect();
    eprintln!("blond patch luminance over bounces: {lum:?}");
    let l = |n: u32| lum.iter().find(|p| p.0 == n).unwrap().1;
    // The same seeds per vertex: a higher limit only adds vertices, so the
    // luminance cannot fall.
    for w in lum.windows(2) {
        assert!(w[1].1 >= w[0].1, "{lum:?}");
    }
    // Measured (9 spp): 0.0799, 0.1360, 0.1907, 0.2163, 0.2213, 0.2215.
    assert!(l(2) > 1.5 * l(1), "a second bounce brightens blond hair: {lum:?}");
    assert!(l(16) > 2.5 * l(1), "{lum:?}");
    assert!((l(64) - l(16)).abs() < 0.01 * l(64), "16 bounces within 1 % of 64: {lum:?}");
    let dark = dense_patch(dir.path(), 0.9, "");
    let (d1, d16) = (hair_luminance(&bounces_render(&dark, 9, 1)), hair_luminance(&bounces_render(&dark, 9, 16)));
    eprintln!("dark patch: 1 bounce {d1:.5}, 16 bounces {d16:.5}");
    // Measured +15 % (blond: +177 %): dark hair absorbs what it transmits.
    assert!(d16 >= d1 && d16 < 1.3 * d1, "{d1} {d16}");
}

#[test]
fn one_bounce_is_single_scattering_and_a_lone_strand_gains_nothing() {
    let dir = tempfile::tempdir().unwrap();
    // A lone straight strand: no bounce ray meets another fibre, so every bounce
    // limit gives the single-scattering image bit for bit.
    write_hair(dir.path(), "one.hsf", &[(line(Vec3::new(-0.6, 0.0, -2.0), Vec3::new(0.6, 0.05, -2.1), 9), 0.01)]);
    let text = format!(
        "ambient = [0.05, 0.05, 0.05]\nbackground = [0.0, 0.0, 0.0, 0.0]\n{}[[light]]\ntype = \"directional\"\ndirection = [0.3, -0.5, -1.0]\nintensity = [1.0, 1.0, 1.0]\n[[hair]]\nfile = \"one.hsf\"\nmaterial = {{ model = \"physical\", melanin = 0.1 }}\n",
        camera(48, 24, 50.0)
    );
    let s = scene(dir.path(), &text);
    let one = bounces_render(&s, 4, 1);
    let many = bounces_render(&s, 4, 32);
    assert!(one.rgba.iter().flatten().any(|&v| v > 0.0));
    assert_eq!(one.rgba, many.rgba);
    // The limit is validated.
    for bad in [0u32, 1025] {
        let e = reference(&s, &ReferenceSettings { max_bounces: bad, ..Default::default() }).unwrap_err();
        assert!(e.to_string().contains("max bounces"), "{e}");
    }
}

#[test]
fn dual_scattering_scatters_nothing_back_onto_a_lone_strand() {
    // Local back scattering comes from the hair behind a point; a lone strand has
    // none, so dual scattering may add only the (absent) forward part. With the
    // paper's back term at full strength it was 70 % brighter here (0.0254 against
    // 0.0149).
    let dir = tempfile::tempdir().unwrap();
    write_hair(dir.path(), "one.hsf", &[(line(Vec3::new(-0.6, 0.0, -2.0), Vec3::new(0.6, 0.05, -2.1), 9), 0.002)]);
    let lum = |dual: bool| {
        let text = format!(
            "ambient = [0.0, 0.0, 0.0]\nbackground = [0.0, 0.0, 0.0, 0.0]\n{}[[light]]\ntype = \"directional\"\ndirection = [0.3, -0.5, -1.0]\nintensity = [1.0, 1.0, 1.0]\n[[hair]]\nfile = \"one.hsf\"\nmaterial = {{ model = \"physical\", melanin = 0.15, multiple_scattering = {dual} }}\n",
            camera(96, 48, 50.0)
        );
        hair_luminance(&render(&scene(dir.path(), &text)).0)
    };
    let (single, dual) = (lum(false), lum(true));
    eprintln!("lone blond strand: single {single:.6}, dual {dual:.6}");
    assert!(single > 0.0);
    assert!(dual >= single && dual < 1.005 * single, "single {single}, dual {dual}");
}

/// Mean luminance over the pixels where `mask` has hair (alpha over 0.5).
fn masked_luminance(f: &hairblend::image::Frame, mask: &hairblend::image::Frame) -> f64 {
    let (mut sum, mut n) = (0.0f64, 0u32);
    for (p, &a) in f.rgba.iter().zip(&mask.hair_alpha) {
        if a > 0.5 {
            sum += 0.2126 * f64::from(p[0]) + 0.7152 * f64::from(p[1]) + 0.0722 * f64::from(p[2]);
            n += 1;
        }
    }
    assert!(n > 100, "{n} hair pixels");
    sum / f64::from(n)
}

#[test]
fn dual_scattering_brings_real_blond_hair_to_the_multiple_scattering_reference() {
    // USC-HairSalon's harolongo, blond physical hair on a head (the scene of
    // docs/accuracy.md's table, at 384² and 256 spp: off −8.3 %, on −0.0 %), here
    // at 96² and 16 spp over the pixels the reference's hair covers more than half
    // (the dense ones): measured off −28.1 %, on −0.04 %.
    // The scene file as it is, beside its hair converted as its `hairbench-source`
    // line says (`bench/scenes/*.hsf` are made by the tool, not kept).
    let dir = tempfile::tempdir().unwrap();
    let bench = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("bench/scenes");
    let req = hairblend::ingest::convert::ConvertRequest {
        inputs: vec![data("usc/harolongo.data")],
        output: dir.path().join("harolongo.hsf"),
        format: Some("usc".into()),
        force_radius: Some("0.004".into()),
        ..Default::default()
    };
    let settings = hairblend::ingest::convert::ConvertSettings::from_request(&req).unwrap_or_else(|e| panic!("{e}"));
    hairblend::ingest::convert::convert(&settings).unwrap_or_else(|e| panic!("{e}"));
    let text = std::fs::read_to_string(bench.join("harolongo_blond.toml")).unwrap();
    assert!(text.contains("# hairbench-source: ../../data/usc/harolongo.data usc harolongo.hsf radius=0.004"));
    let mut s = scene(dir.path(), &text);
    (s.camera.width, s.camera.height) = (96, 96);
    let truth = bounces_render(&s, 16, 16);
    let on = masked_luminance(&render(&s).0, &truth);
    s.hair[0].fibre = s.hair[0].fibre.as_deref().map(|f| {
        let mut single = f.clone();
        single.multiple_scattering = false;
        std::sync::Arc::new(single)
    });
    let off = masked_luminance(&render(&s).0, &truth);
    let t = masked_luminance(&truth, &truth);
    let pct = |v: f64| 100.0 * (v / t - 1.0);
    eprintln!("harolongo blond at 96²: single {:+.2} %, dual {:+.2} %", pct(off), pct(on));
    assert!(pct(off) < -10.0, "single scattering is too dark: {:+.2} %", pct(off));
    assert!(pct(on).abs() < 3.0, "dual scattering within 3 %: {:+.2} %", pct(on));
}

#[test]
fn dual_scattering_brings_the_fast_path_to_the_multiple_scattering_reference() {
    let dir = tempfile::tempdir().unwrap();
    let mut rows = Vec::new();
    for melanin in [0.15f32, 0.8] {
        let single = hair_luminance(&render(&dense_patch(dir.path(), melanin, ", multiple_scattering = false")).0);
        let dual = hair_luminance(&render(&dense_patch(dir.path(), melanin, ", multiple_scattering = true")).0);
        let truth = hair_luminance(&bounces_render(&dense_patch(dir.path(), melanin, ""), 9, 16));
        eprintln!(
            "melanin {melanin}: fast single {single:.5} ({:+.1} %), dual {dual:.5} ({:+.1} %), reference {truth:.5}",
            100.0 * (single / truth - 1.0),
            100.0 * (dual / truth - 1.0)
        );
        rows.push((single, dual, truth));
    }
    // Measured: blond single −51.9 %, dual −19.7 %; dark (0.8) +1.9 %, +10.1 % (the
    // fast path's single scattering is already brighter than the reference's
    // there; dual scattering adds +8 %, the reference's bounces +15 %). This
    // uniform slab of random strands is harder than real hair: on the four real
    // scenes of docs/accuracy.md dual scattering is within 1.3 % (a test below
    // checks one), and with Zinke et al.'s back term at full strength (which put
    // this slab at −0.9 %) real blond hair came out 9 % too bright.
    let (s, d, t) = rows[0];
    assert!(d > 1.5 * s, "dual scattering brightens blond hair: {rows:?}");
    assert!((d - t).abs() < 0.2 * t, "within 20 % of the reference: {rows:?}");
    let (s, d, _) = rows[1];
    assert!(d >= s && d < 1.2 * s, "dark hair gains little: {rows:?}");
}
