//! Deep opacity maps against the reference renderer and the binary buffer.

use crate::common;

use common::*;
use glam::Vec3;
use hairblend::reference::{ReferenceSettings, render as reference};

/// A mat of thin parallel strands 0.3 above a white ground, lit at 45°; the
/// camera looks straight down at ground in the mat's shadow but not under it. The
/// shadow buffer (64 texels over the part of the mat that shadows what the camera
/// sees) has texels a few times wider than the strands, the case where a binary
/// buffer fails: a texel holding any hair blocks all the light.
fn mat_scene(dir: &std::path::Path, technique: &str) -> hairblend::scene::Scene {
    let strands: Vec<_> = (0..100)
        .map(|i| {
            let x = -0.5 + 0.01 * i as f32;
            (line(Vec3::new(x, 0.3, -0.5), Vec3::new(x, 0.3, 0.5), 11), 0.001)
        })
        .collect();
    write_hair(dir, "mat.hsf", &strands);
    let text = format!(
        "ambient = [0.0, 0.0, 0.0]\n[camera]\norigin = [0.65, 3.0, 0.0]\ntarget = [0.65, 0.0, 0.0]\nup = [0.0, 0.0, -1.0]\nfov_y_deg = 4.0\nwidth = 32\nheight = 32\n[[light]]\ntype = \"directional\"\ndirection = [1.0, -1.0, 0.0]\nintensity = [1.0, 1.0, 1.0]\nshadow = {{ resolution = 64, bias = 0.002, filter_radius = 1.5, samples = 16, technique = \"{technique}\", layers = 4, layer_depth = 0.01 }}\n[[hair]]\nfile = \"mat.hsf\"\n[[object]]\ntype = \"plane\"\npoint = [0.0, 0.0, 0.0]\nnormal = [0.0, 1.0, 0.0]\nsize = 4.0\nmaterial = {{ colour = [1.0, 1.0, 1.0], kd = 1.0, ks = 0.0 }}\n"
    );
    scene(dir, &text)
}

fn mean_red(f: &hairblend::image::Frame) -> f64 {
    assert!(f.hair_alpha.iter().all(|&a| a == 0.0), "no hair in view");
    f.rgba.iter().map(|p| f64::from(p[0])).sum::<f64>() / f.rgba.len() as f64
}

#[test]
fn opacity_shadows_of_thin_hair_match_the_reference_where_the_buffer_is_too_dark() {
    let dir = tempfile::tempdir().unwrap();
    let buffer = mean_red(&render(&mat_scene(dir.path(), "buffer")).0);
    let opacity = mean_red(&render(&mat_scene(dir.path(), "opacity")).0);
    let settings = ReferenceSettings { spp: 16, ..Default::default() };
    let truth = mean_red(&reference(&mat_scene(dir.path(), "buffer"), &settings).unwrap().0);
    // Unshadowed the ground would be cos 45° = 0.707; the mat blocks 2r/(s·sin 45°)
    // ≈ 28 % of the light.
    let lit = std::f64::consts::FRAC_1_SQRT_2;
    eprintln!("ground radiance: reference {truth:.4}, opacity {opacity:.4}, buffer {buffer:.4}");
    assert!((truth / lit - 0.717).abs() < 0.03, "reference transmits {}", truth / lit);
    assert!(buffer < 0.8 * truth, "the binary buffer is too dark: {buffer} vs {truth}");
    assert!((opacity - truth).abs() < 0.06 * truth, "opacity {opacity}, reference {truth}, buffer {buffer}");
}

#[test]
fn opacity_maps_do_not_depend_on_threads() {
    let dir = tempfile::tempdir().unwrap();
    let s = mat_scene(dir.path(), "opacity");
    let one = render_with(&s, &hairblend::render::RenderSettings { threads: Some(1), ..Default::default() }).0;
    let three = render_with(&s, &hairblend::render::RenderSettings { threads: Some(3), ..Default::default() }).0;
    assert_eq!(one.rgba, three.rgba);
}

#[test]
fn bad_opacity_settings_are_errors_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    for (shadow, key) in [
        ("technique = \"deep\"", "technique"),
        ("technique = \"opacity\", layers = 0", "shadow.layers"),
        ("technique = \"opacity\", layer_depth = -1.0", "shadow.layer_depth"),
    ] {
        let text = format!(
            "{}[[light]]\ntype = \"directional\"\ndirection = [0.0, -1.0, 0.0]\nintensity = [1.0, 1.0, 1.0]\nshadow = {{ {shadow} }}\n",
            camera(8, 8, 40.0)
        );
        let e = hairblend::scene::parse(&text, &dir.path().join("s.toml"))
            .err()
            .unwrap_or_else(|| panic!("{shadow} must fail"))
            .to_string();
        assert!(e.contains(key), "{shadow}: {e}");
    }
}
