//! The numerical stress suite: extreme positions, scales, geometry, exponents and
//! image sizes, each against an analytic or float64 answer, with every output
//! value finite.

use crate::common;

use common::*;
use glam::{DVec3, Vec3};
use hairblend::image::Frame;
use hairblend::ingest::format::{RadiusSpec, SegmentFileWriter, WriterOptions};
use hairblend::scene::Scene;

/// Every colour and alpha finite, no depth NaN.
fn assert_finite(f: &Frame, what: &str) {
    assert!(f.rgba.iter().flatten().all(|v| v.is_finite()), "{what}: non-finite colour");
    assert!(f.hair_alpha.iter().all(|v| v.is_finite()), "{what}: non-finite alpha");
    assert!(f.hair_depth.iter().chain(&f.scene_depth).all(|v| !v.is_nan()), "{what}: NaN depth");
}

fn max_diff(a: &Frame, b: &Frame) -> f32 {
    max_abs_diff(a, b).max(a.hair_alpha.iter().zip(&b.hair_alpha).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max))
}

/// Images equal to 2e-3, except at a few shadow-edge pixels where rounding moves
/// one of the 16 percentage-closer samples across the edge (a step of 1/16 of the
/// light's contribution, ≤ 0.06 here).
fn assert_same_up_to_pcf_flips(a: &Frame, b: &Frame, what: &str) {
    let mut flips = 0;
    for (p, q) in a.rgba.iter().zip(&b.rgba) {
        let d = (0..4).map(|c| (p[c] - q[c]).abs()).fold(0.0, f32::max);
        if d > 2e-3 {
            flips += 1;
            assert!(d < 0.06, "{what}: difference {d} is more than one filter sample");
        }
    }
    assert!(flips <= 4, "{what}: {flips} pixels differ");
    let alpha = a.hair_alpha.iter().zip(&b.hair_alpha).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max);
    assert!(alpha < 2e-3, "{what}: hair alpha differs by {alpha}");
}

/// A lit, shadowed mat of hair over a sphere, everything placed by `offset` and
/// scaled by `scale` (camera, hair, objects, lights and bias alike; the spot
/// light's intensity grows with the square of the scale so radiance is unchanged).
fn placed_scene(dir: &std::path::Path, offset: DVec3, scale: f64) -> Scene {
    let strands: Vec<_> = (0..60)
        .map(|i| {
            let z = -0.3 + 0.01 * i as f32;
            (line(Vec3::new(-0.4, 0.35, z), Vec3::new(0.4, 0.3, z + 0.05), 9), 0.002)
        })
        .collect();
    write_hair(dir, "mat.hsf", &strands);
    let p = |v: [f64; 3]| {
        let q = DVec3::from(v) * scale + offset;
        format!("[{:?}, {:?}, {:?}]", q.x, q.y, q.z)
    };
    let text = format!(
        "ambient = [0.05, 0.05, 0.05]\n[camera]\norigin = {}\ntarget = {}\nfov_y_deg = 40\nwidth = 96\nheight = 96\n\
         [[light]]\ntype = \"spot\"\nposition = {}\ndirection = [-0.5, -1.0, -0.2]\ncone_deg = 40.0\nintensity = [{i}, {i}, {i}]\nshadow = {{ resolution = 512, bias = {b:?} }}\n\
         [[light]]\ntype = \"directional\"\ndirection = [0.3, -1.0, -0.4]\nintensity = [0.5, 0.5, 0.5]\nshadow = {{ resolution = 512, bias = {b:?}, technique = \"opacity\", layer_depth = {d:?} }}\n\
         [[hair]]\nfile = \"mat.hsf\"\ntransform = {{ translate = {}, scale = {scale:?} }}\n\
         [[object]]\ntype = \"sphere\"\ncenter = {}\nradius = {:?}\n",
        p([0.0, 0.4, 1.6]),
        p([0.0, 0.0, 0.0]),
        p([1.0, 2.0, 0.5]),
        p([0.0, 0.0, 0.0]),
        p([0.0, 0.0, 0.0]),
        0.25 * scale,
        i = 5.0 * scale * scale,
        b = 0.003 * scale,
        d = 0.01 * scale,
    );
    scene(dir, &text)
}

#[test]
fn hair_far_from_the_origin_renders_as_at_the_origin() {
    let dir = tempfile::tempdir().unwrap();
    let (near, _) = render(&placed_scene(dir.path(), DVec3::ZERO, 1.0));
    assert_finite(&near, "origin");
    assert!(near.hair_alpha.iter().sum::<f32>() > 50.0);
    for offset in [1e4, 1e6] {
        let o = DVec3::new(offset, -0.37 * offset, 0.61 * offset);
        let (far, _) = render(&placed_scene(dir.path(), o, 1.0));
        assert_finite(&far, "far");
        assert_same_up_to_pcf_flips(&near, &far, &format!("offset {offset}"));
    }
}

#[test]
fn tiny_and_huge_scenes_render_as_the_unit_scene() {
    let dir = tempfile::tempdir().unwrap();
    let (unit, _) = render(&placed_scene(dir.path(), DVec3::ZERO, 1.0));
    for scale in [1e-4, 1e4] {
        let (f, _) = render(&placed_scene(dir.path(), DVec3::ZERO, scale));
        assert_finite(&f, "scaled");
        assert_same_up_to_pcf_flips(&unit, &f, &format!("scale {scale}"));
    }
}

fn unlit_scene(dir: &std::path::Path, strands: &[(Vec<Vec3>, f32)], width: u32, height: u32) -> Scene {
    write_hair(dir, "h.hsf", strands);
    scene(
        dir,
        &format!(
            "default_lights = false\nambient = [1.0, 1.0, 1.0]\nbackground = [0.0, 0.0, 0.0, 0.0]\n{}[[hair]]\nfile = \"h.hsf\"\nmaterial = {{ colour = [0.5, 0.5, 0.5], ka = 1.0 }}\n",
            camera(width, height, 60.0)
        ),
    )
}

#[test]
fn segments_behind_the_camera_vanish_and_crossing_the_near_plane_keep_their_visible_part() {
    let dir = tempfile::tempdir().unwrap();
    // Wholly behind the camera (which looks down −z).
    let behind =
        unlit_scene(dir.path(), &[(line(Vec3::new(-1.0, 0.0, 0.5), Vec3::new(1.0, 0.1, 3.0), 5), 0.01)], 64, 64);
    let (f, _) = render(&behind);
    assert_finite(&f, "behind");
    assert!(f.hair_alpha.iter().all(|&a| a == 0.0));
    // From behind the camera to 3 in front, 0.1 to the side: its points nearer than
    // z = −0.1 project outside the image (x/|z| ≥ 1 > tan 30°, wider than the
    // strand), so the crossing strand, cut at the near plane, must draw exactly what
    // its part from z = −0.1 on draws.
    let points: Vec<Vec3> = (0..=40).map(|k| Vec3::new(0.1, -0.02, 1.0 - 0.1 * k as f32)).collect();
    let beyond: Vec<Vec3> = points.iter().copied().filter(|p| p.z <= -0.1 + 1e-4).collect();
    let (crossing, stats) = render(&unlit_scene(dir.path(), &[(points, 0.003)], 64, 64));
    let (clean, _) = render(&unlit_scene(dir.path(), &[(beyond, 0.003)], 64, 64));
    assert_finite(&crossing, "crossing");
    assert!(stats.project.segments_clipped == 1, "{:?}", stats.project);
    assert!(clean.hair_alpha.iter().sum::<f32>() > 1.0);
    // The two strands are quantized to different chunk boxes (points move by up to
    // 4 / 131070 ≈ 3e-5, 2e-3 px at depth 1): that is the only difference.
    let d = max_diff(&crossing, &clean);
    assert!(d < 3e-3, "max difference {d}");
    // The reference agrees: nothing from behind, all values finite.
    let s =
        unlit_scene(dir.path(), &[(line(Vec3::new(0.1, -0.02, 1.0), Vec3::new(0.1, -0.02, -3.0), 41), 0.003)], 32, 32);
    let settings = hairblend::reference::ReferenceSettings { spp: 4, ..Default::default() };
    let (r, _) = hairblend::reference::render(&s, &settings).unwrap();
    assert_finite(&r, "reference");
}

/// A bent strand lit from the side, with or without repeated points.
fn bent(dir: &std::path::Path, points: Vec<Vec3>) -> Frame {
    write_hair(dir, "h.hsf", &[(points, 0.004)]);
    let text = format!(
        "ambient = [0.1, 0.1, 0.1]\nbackground = [0.0, 0.0, 0.0, 0.0]\n{}[[light]]\ntype = \"directional\"\ndirection = [0.2, -1.0, -0.3]\nintensity = [1.0, 1.0, 1.0]\nshadow = {{ enabled = false }}\n[[hair]]\nfile = \"h.hsf\"\nmaterial = {{ colour = [0.8, 0.6, 0.4], kd = 0.8, ks = 0.4, exponent = 20.0 }}\n",
        camera(96, 96, 50.0)
    );
    render(&scene(dir, &text)).0
}

#[test]
fn zero_length_segments_and_repeated_points_change_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let clean: Vec<Vec3> = (0..8)
        .map(|k| {
            let t = k as f32 / 7.0;
            Vec3::new(-0.6 + 1.2 * t, 0.3 * (3.0 * t).sin() - 0.1, -2.0 - 0.2 * t)
        })
        .collect();
    let mut repeated = Vec::new();
    for (k, p) in clean.iter().enumerate() {
        for _ in 0..=(k % 3) {
            repeated.push(*p);
        }
    }
    let a = bent(dir.path(), clean.clone());
    let b = bent(dir.path(), repeated);
    assert_finite(&b, "repeated");
    let d = max_diff(&a, &b);
    assert!(d < 1e-5, "max difference {d}");
    // A strand whose points all coincide covers nothing.
    let c = bent(dir.path(), vec![clean[3]; 5]);
    assert_finite(&c, "point strand");
    assert!(c.hair_alpha.iter().all(|&v| v == 0.0));
}

#[test]
fn tangents_parallel_to_the_light_and_to_the_eye_shade_as_kajiya_kay_says() {
    let dir = tempfile::tempdir().unwrap();
    // Along x, lit along x: sin θ = 0, and the eye is nearly perpendicular, so only
    // the ambient term remains: H = ka·La·c.
    write_hair(dir.path(), "h.hsf", &[(line(Vec3::new(-1.0, 0.0, -2.0), Vec3::new(1.0, 0.0, -2.0), 201), 0.05)]);
    let light = |d: [f32; 3]| {
        format!(
            "ambient = [0.2, 0.2, 0.2]\nbackground = [0.0, 0.0, 0.0, 0.0]\n{}[[light]]\ntype = \"directional\"\ndirection = [{}, {}, {}]\nintensity = [1.0, 1.0, 1.0]\nshadow = {{ enabled = false }}\n[[hair]]\nfile = \"h.hsf\"\nmaterial = {{ colour = [0.5, 0.4, 0.3], kd = 0.8, ks = 0.5, exponent = 60.0, ka = 1.0 }}\n",
            camera(64, 64, 60.0),
            d[0],
            d[1],
            d[2]
        )
    };
    let (f, _) = render(&scene(dir.path(), &light([-1.0, 0.0, 0.0])));
    assert_finite(&f, "light-parallel");
    for x in 24..40 {
        let p = pixel(&f, x, 32);
        assert!(p[3] > 0.5);
        assert!((p[0] / p[3] - 0.2 * 0.5).abs() < 1e-4, "column {x}: {}", p[0] / p[3]);
    }
    // Along the view axis, lit from above: sin θ = 1 and sin φ ≈ 0.02, so
    // H = ka·La·c + kd·c (the lobe sin φ^60 vanishes).
    write_hair(dir.path(), "h.hsf", &[(line(Vec3::new(0.05, 0.0, -1.0), Vec3::new(0.05, 0.0, -3.0), 41), 0.01)]);
    let (f, _) = render(&scene(dir.path(), &light([0.0, -1.0, 0.0])));
    assert_finite(&f, "eye-parallel");
    let want = (0.2 + 0.8) * 0.5;
    let mut seen = 0;
    for (p, a) in f.rgba.iter().zip(&f.hair_alpha) {
        if *a > 0.05 {
            seen += 1;
            assert!((p[0] / a - want).abs() < 2e-3, "{} vs {want}", p[0] / a);
        }
    }
    assert!(seen >= 3, "{seen} pixels");
}

#[test]
fn specular_exponents_1_and_10000_match_float64() {
    use hairblend::shading::kajiya_kay;
    for n in [1.0f32, 10_000.0] {
        let mut worst = 0.0f64;
        for k in 0..2000u64 {
            let h = |s: u64| (hairblend::reference::hash(k, s) >> 11) as f64 / (1u64 << 53) as f64;
            let dir = |a: f64, b: f64| {
                let (z, phi) = (2.0 * a - 1.0, std::f64::consts::TAU * b);
                let r = (1.0 - z * z).sqrt();
                DVec3::new(r * phi.cos(), r * phi.sin(), z)
            };
            let (t, l) = (dir(h(1), h(2)), dir(h(3), h(4)));
            // Half the eyes near the mirror cone, where the lobe is large.
            let e = if k % 2 == 0 {
                let m = (2.0 * t * t.dot(l) - l) * -1.0;
                (m + dir(h(5), h(6)) * 0.002).normalize()
            } else {
                dir(h(5), h(6))
            };
            let (ct, ce) = (t.dot(l), t.dot(e));
            let cone = ((1.0 - ct * ct).max(0.0).sqrt() * (1.0 - ce * ce).max(0.0).sqrt() - ct * ce).max(0.0);
            let want = cone.min(1.0).powf(f64::from(n));
            let (_, got) = kajiya_kay(t.as_vec3(), l.as_vec3(), e.as_vec3(), n);
            assert!(got.is_finite());
            // x^n amplifies the base's f32 rounding n times.
            let tol = 1e-6 + want * f64::from(n) * 4e-7;
            worst = worst.max((f64::from(got) - want).abs() / tol);
        }
        assert!(worst <= 1.0, "exponent {n}: error {worst} × tolerance");
    }
    // And a render with the sharpest lobe stays finite and bounded.
    let dir = tempfile::tempdir().unwrap();
    write_hair(dir.path(), "h.hsf", &[(line(Vec3::new(-1.5, 0.0, -2.0), Vec3::new(1.5, 0.0, -2.0), 301), 0.02)]);
    let text = format!(
        "ambient = [0.0, 0.0, 0.0]\nbackground = [0.0, 0.0, 0.0, 0.0]\n{}[[light]]\ntype = \"directional\"\ndirection = [-0.5, -0.866, 0.0]\nintensity = [1.0, 1.0, 1.0]\nshadow = {{ enabled = false }}\n[[hair]]\nfile = \"h.hsf\"\nmaterial = {{ colour = [1.0, 1.0, 1.0], kd = 0.0, ks = 1.0, exponent = 10000.0, ka = 0.0 }}\n",
        camera(128, 64, 90.0)
    );
    let (f, _) = render(&scene(dir.path(), &text));
    assert_finite(&f, "exponent 10000");
    assert!(f.rgba.iter().all(|p| p[0] <= p[3] + 1e-6), "radiance above ks·L");
}

#[test]
fn a_hundred_thousand_hairs_in_one_pixel_blend_as_in_float64() {
    let dir = tempfile::tempdir().unwrap();
    // 100,000 identical horizontal hairs at depth 2 crossing pixel (32, 32), each
    // covering 1e-4 of it, alternating two colours in the file. Ties in depth are
    // drawn in the order of the records' other bits, the colours last: every hair
    // of one colour, then every hair of the other.
    let n = 100_000usize;
    let focal = 32.0 / 30f64.to_radians().tan();
    let alpha = 1e-4f64;
    let radius = alpha * 2.0 / (2.0 * focal);
    let y = -(0.5 / focal) * 2.0;
    let (x0, x1) = ((28.0 - 32.0) / focal * 2.0, (36.0 - 32.0) / focal * 2.0);
    let path = dir.path().join("stack.hsf");
    let options = WriterOptions { preserve_order: true, ..Default::default() };
    let mut w = SegmentFileWriter::create(&path, options).unwrap();
    let colours = [[0.9f32, 0.2, 0.1], [0.1, 0.3, 0.95]];
    for i in 0..n {
        let pts = [Vec3::new(x0 as f32, y as f32, -2.0), Vec3::new(x1 as f32, y as f32, -2.0)];
        w.push_strand(&pts, RadiusSpec::Constant(radius as f32), Some(colours[i % 2])).unwrap();
    }
    w.finish().unwrap();
    let text = format!(
        "default_lights = false\nambient = [1.0, 1.0, 1.0]\nbackground = [0.2, 0.2, 0.2, 1.0]\n{}[[hair]]\nfile = \"stack.hsf\"\nfile_colours = true\nmaterial = {{ ka = 1.0 }}\n",
        camera(64, 64, 60.0)
    );
    let (f, stats) = render(&scene(dir.path(), &text));
    assert_finite(&f, "stack");
    assert_eq!(stats.project.segments_drawn, n as u64);
    // Which colour's records come first: two records that differ in colour alone.
    let record = |c: [f32; 3]| {
        let d = hairblend::render::record::Drawn {
            p0: glam::Vec2::ZERO,
            p1: glam::Vec2::ONE,
            inv_z0: 0.5,
            inv_z1: 0.5,
            h0: 0.1,
            h1: 0.1,
            c0: c.into(),
            c1: c.into(),
            first: false,
        };
        hairblend::render::record::Record::new(0, glam::Vec2::ZERO, &d, true)
    };
    let first = usize::from(record(colours[1]).order() < record(colours[0]).order());
    // Float64: over, back to front, from the background.
    let mut p = [0.2f64, 0.2, 0.2, 1.0];
    let mut hair = 0.0f64;
    for i in 0..n {
        let c = colours[if i < n / 2 { first } else { 1 - first }];
        for k in 0..3 {
            p[k] = (1.0 - alpha) * p[k] + alpha * f64::from(c[k]);
        }
        p[3] = (1.0 - alpha) * p[3] + alpha;
        hair = (1.0 - alpha) * hair + alpha;
    }
    // Each over step rounds by at most ε = 2⁻²³ of the pixel's value, and over
    // forgets old errors at the rate α: the drift stays below about ε / α.
    let tolerance = f64::from(f32::EPSILON) / alpha;
    let got = pixel(&f, 32, 32);
    for k in 0..4 {
        let e = (f64::from(got[k]) - p[k]).abs();
        assert!(e < tolerance, "channel {k}: {} vs float64 {} (error {e}, bound {tolerance})", got[k], p[k]);
    }
    let ha = f64::from(f.hair_alpha[32 * 64 + 32]);
    assert!((ha - hair).abs() < tolerance, "hair alpha {ha} vs {hair}");
}

#[test]
fn a_32768_pixel_wide_image_keeps_coverage_exact_at_its_far_edge() {
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (32_768u32, 8u32);
    // fov 60° over 8 rows: focal = 4 / tan 30°; a strand at depth 2 spanning the
    // whole width, centred on row 4's centre, 0.3 px wide.
    let focal = 4.0 / 30f64.to_radians().tan();
    let half_width = 16_384.0 / focal * 2.0;
    let radius = 0.15 * 2.0 / focal;
    let y = -(0.5 / focal) * 2.0;
    let s = unlit_scene(
        dir.path(),
        &[(
            line(
                Vec3::new(-1.2 * half_width as f32, y as f32, -2.0),
                Vec3::new(1.2 * half_width as f32, y as f32, -2.0),
                257,
            ),
            radius as f32,
        )],
        w,
        h,
    );
    let (f, _) = render(&s);
    assert_finite(&f, "wide");
    // Columns without a vertex: at a joint the two segments' fragments compose with
    // over, 1 − (1 − a)(1 − b) < a + b, the method's own approximation.
    for x in [0u32, 1, 16_383, 16_385, 32_000, 32_766, 32_767] {
        let a = f.hair_alpha[(4 * w + x) as usize];
        assert!((a - 0.3).abs() < 2e-3, "column {x}: alpha {a}");
    }
    let total: f64 = f.hair_alpha.iter().map(|&a| f64::from(a)).sum();
    assert!((total - 0.3 * f64::from(w)).abs() < 1e-3 * 0.3 * f64::from(w), "{total}");
}

/// A single layer of strands lit at 45° along their length: no strand shadows
/// another, so every hair point is fully lit — unless the shadow shadows a
/// strand with its own depth (acne). `bias`: the paper's binary buffer with that
/// bias in scene units; `None`: the default shadows.
fn lit_layer(dir: &std::path::Path, bias: Option<f32>, shadows: bool) -> Frame {
    let strands: Vec<_> = (0..40)
        .map(|i| {
            let z = -2.4 + 0.02 * i as f32;
            (line(Vec3::new(-0.6, -0.1, z), Vec3::new(0.6, 0.1, z), 25), 0.0006)
        })
        .collect();
    write_hair(dir, "layer.hsf", &strands);
    let text = format!(
        "ambient = [0.0, 0.0, 0.0]\nbackground = [0.0, 0.0, 0.0, 0.0]\n{}[[light]]\ntype = \"directional\"\ndirection = [1.0, -1.0, 0.0]\nintensity = [1.0, 1.0, 1.0]\nshadow = {{ enabled = {shadows}, resolution = 1024, filter_radius = 1.5, samples = 16{buffer} }}\n[[hair]]\nfile = \"layer.hsf\"\nmaterial = {{ colour = [1.0, 1.0, 1.0], kd = 1.0, ks = 0.0, ka = 0.0 }}\n",
        camera(128, 128, 40.0),
        buffer = bias.map_or(String::new(), |b| format!(", technique = \"buffer\", bias = {b:?}"))
    );
    render(&scene(dir, &text)).0
}

/// Hair pixels of `f` darker than the unshadowed render's.
fn acne(f: &Frame, unshadowed: &Frame) -> usize {
    let mut n = 0;
    let mut dark = 0;
    for (p, q) in f.rgba.iter().zip(&unshadowed.rgba) {
        if q[3] > 0.03 {
            n += 1;
            dark += usize::from(p[0] < 0.98 * q[0]);
        }
    }
    assert!(n > 100, "{n} hair pixels");
    dark
}

#[test]
fn a_shadow_bias_sweep_shows_no_acne_on_a_lit_hair_layer_and_the_default_needs_none() {
    let dir = tempfile::tempdir().unwrap();
    let unshadowed = lit_layer(dir.path(), None, false);
    // The default shadows need no bias: a strand's own opacity in the texels in
    // front of it along its length (here a whole texel wide) darkens it by a sixth
    // at most, never to black.
    let f = lit_layer(dir.path(), None, true);
    let worst =
        f.rgba.iter().zip(&unshadowed.rgba).filter(|(_, q)| q[3] > 0.03).map(|(p, q)| p[0] / q[0]).fold(1.0, f32::min);
    assert!(worst > 0.8, "default shadows: a hair pixel at {worst} of its unshadowed value");
    // The light's view spans the layer's 0.99 across the light (+2 % margins) in
    // 1024 texels: 1.0e-3 per texel. Along a strand the light depth changes by
    // 0.714 per unit across, so a lookup's footprint (radius 1.5 texels, plus half
    // a texel of rounding) sees its own strand up to 2 × 0.714 × 1.0e-3 = 1.4e-3
    // nearer: the bias and the lookup's own offset (the radius, 0.6e-3) must cover
    // that, and from there up nothing is in shadow.
    let floor = 1.4e-3f32 - 0.6e-3;
    for k in [1.25f32, 1.5, 2.0, 4.0, 8.0, 16.0] {
        let f = lit_layer(dir.path(), Some(floor * k), true);
        assert_finite(&f, "bias sweep");
        let dark = acne(&f, &unshadowed);
        assert_eq!(dark, 0, "bias {}: {dark} hair pixels in their own shadow", floor * k);
    }
    // Below the floor the strand shadows itself: the sweep does test something.
    let f = lit_layer(dir.path(), Some(0.0), true);
    assert!(acne(&f, &unshadowed) > 100);
}

/// The largest image the camera takes, and the most threads with the largest tile
/// on a wide one, are refused before any work (before a worker is started) when
/// what they size cannot fit memory, the error naming the size and the settings.
#[test]
fn settings_that_size_more_than_memory_holds_are_refused_naming_them() {
    let dir = tempfile::tempdir().unwrap();
    let mut scene =
        unlit_scene(dir.path(), &[(line(Vec3::new(-1.0, 0.0, -3.0), Vec3::new(1.0, 0.0, -3.0), 4), 0.01)], 32, 32);
    (scene.camera.width, scene.camera.height) = (65536, 65536);
    let err = hairblend::render::render_frame(&scene, &Default::default()).expect_err("refused").to_string();
    // 65536² pixels × 20 bytes of plate, and as much again in memory for the frame.
    assert!(err.contains("80.0 GiB  plate (colour and depth) (65536×65536 pixels"), "{err}");
    assert!(err.contains("frame in memory") && err.contains("render a smaller image"), "{err}");
    (scene.camera.width, scene.camera.height) = (16384, 4096);
    let settings = hairblend::render::RenderSettings { threads: Some(1024), tile_size: 256, ..Default::default() };
    let err = hairblend::render::render_frame(&scene, &settings).expect_err("refused").to_string();
    // (2 × 1024 + 4) rows of 16384 × 256 pixels × 28 bytes, and the 16 lines of an EXR block.
    let rows = (2 * 1024 + 4) * 16384u64 * 256 * 28 + 16 * 16384 * 28;
    let listed = format!(
        "{}  tile rows in flight (--threads 1024 × --tile-size 256 lines of 16384 pixels)",
        hairblend::memory::plan::size(rows)
    );
    assert!(err.contains(&listed), "{err}");
    assert!(err.contains("use fewer --threads"), "{err}");
}

#[test]
fn segments_longer_than_a_record_holds_draw_whole_in_every_tile_size() {
    // One straight segment across a 2048-pixel-wide image (longer than the 128 px
    // a record holds, and than its 16 bits reach: it must go in pieces), thin; then
    // one so wide it is capped.
    let dir = tempfile::tempdir().unwrap();
    let ends = line(Vec3::new(-7.2, 0.1, -1.0), Vec3::new(7.2, 0.1, -1.0), 2);
    write_hair(dir.path(), "thin.hsf", &[(ends.clone(), 0.002)]);
    write_hair(dir.path(), "wide.hsf", &[(ends, 5.0)]);
    let text = |file: &str| {
        format!(
            "default_lights = false\nambient = [1.0, 1.0, 1.0]\nbackground = [0.0, 0.0, 0.0, 0.0]\n{}[[hair]]\nfile = \"{file}\"\nmaterial = {{ ka = 1.0 }}\n",
            camera(2048, 256, 90.0)
        )
    };
    for file in ["thin.hsf", "wide.hsf"] {
        let scene = scene(dir.path(), &text(file));
        let frames: Vec<Frame> = [8, 100, 256]
            .map(|tile_size| {
                render_with(&scene, &hairblend::render::RenderSettings { tile_size, ..Default::default() }).0
            })
            .into();
        let bits = |f: &Frame| (f.rgba.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>(), f.hair_alpha.clone());
        assert!(
            frames.windows(2).all(|w| bits(&w[0]) == bits(&w[1])),
            "{file}: the same bits in tiles of 8, 100 and 256"
        );
        let alpha: f64 = frames[0].hair_alpha.iter().map(|&a| f64::from(a)).sum();
        // The axis runs 14.4 × 128 = 1843.2 px; the thin strand is 2·0.002·128 =
        // 0.512 px wide; the wide one (1280 px, capped at 960, round ends) covers
        // every pixel.
        let want = if file == "thin.hsf" { 1843.2 * 0.512 } else { 2048.0 * 256.0 };
        assert!((alpha - want).abs() < 0.01 * want, "{file}: summed coverage {alpha}, want {want}");
    }
}
