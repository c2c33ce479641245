//! The frame renderer against analytic answers: coverage, shading, shadows,
//! visibility, compositing order and plates.

use crate::common;

use common::*;
use glam::Vec3;
use hairblend::render::Compositing;
use hairblend::render::RenderSettings;

const NO_SHADOW: &str = "shadow = { enabled = false }";

/// The red radiance H of the hair at a pixel over a transparent black background:
/// the premultiplied colour divided by alpha (a strand's own segments overlap at
/// their joints, so alpha is not exactly 1 even inside a wide strand).
fn radiance(frame: &hairblend::image::Frame, x: u32, y: u32) -> f32 {
    let p = pixel(frame, x, y);
    if p[3] > 0.0 { p[0] / p[3] } else { 0.0 }
}

/// Ten thin horizontal strands at depth 2, 13 px apart.
#[test]
fn summed_alpha_of_thin_strands_equals_projected_area() {
    let dir = tempfile::tempdir().unwrap();
    let radius = 0.001f32;
    let strands: Vec<_> = (0..10)
        .map(|i| {
            (
                line(Vec3::new(-0.5, -0.6 + 0.12 * i as f32, -2.0), Vec3::new(0.5, -0.6 + 0.12 * i as f32, -2.0), 5),
                radius,
            )
        })
        .collect();
    write_hair(dir.path(), "h.hsf", &strands);
    let s = scene(
        dir.path(),
        &format!(
            "default_lights = false\nambient = [1.0, 1.0, 1.0]\n{}[[hair]]\nfile = \"h.hsf\"\n",
            camera(256, 256, 60.0)
        ),
    );
    let (frame, _) = render(&s);
    let focal = 128.0 / 30f64.to_radians().tan();
    let per_strand = (2.0 * f64::from(radius) * focal / 2.0) * (1.0 * focal / 2.0);
    let want = 10.0 * per_strand;
    let got: f64 = frame.hair_alpha.iter().map(|&a| f64::from(a)).sum();
    assert!((got - want).abs() < 0.02 * want, "summed alpha {got}, projected area {want}");
    // Total alpha agrees with the hair AOV when the background is transparent-free.
    assert!(frame.rgba.iter().all(|p| p.iter().all(|v| v.is_finite())));
}

#[test]
fn a_strand_three_pixels_wide_covers_its_band_fully_and_its_edges_softly() {
    let dir = tempfile::tempdir().unwrap();
    let focal = 128.0 / 30f32.to_radians().tan();
    // Width 3 px at depth 2, centred a quarter pixel below row 127's centre.
    let radius = 1.5 * 2.0 / focal;
    let y = -(0.25 / focal) * 2.0;
    write_hair(dir.path(), "h.hsf", &[(line(Vec3::new(-0.5, y, -2.0), Vec3::new(0.5, y, -2.0), 3), radius)]);
    let s = scene(
        dir.path(),
        &format!(
            "default_lights = false\nambient = [1.0, 1.0, 1.0]\n{}[[hair]]\nfile = \"h.hsf\"\n",
            camera(256, 256, 60.0)
        ),
    );
    let (frame, _) = render(&s);
    // A column away from the joint at x = 128 (there the joint's round cut splits
    // pixels between the two segments, composed with *over*; see `coverage`).
    let column: Vec<f32> = (124..132).map(|row| frame.hair_alpha[(row * 256 + 96) as usize]).collect();
    // Centre line at y = 128.25: band [126.75, 129.75].
    let want = [0.0, 0.0, 0.25, 1.0, 1.0, 0.75, 0.0, 0.0];
    for (k, (g, w)) in column.iter().zip(want).enumerate() {
        assert!((g - w).abs() < 0.02, "row {}: alpha {g}, want {w} (column {column:?})", 124 + k);
    }
}

/// A strand along +x at depth 2, four pixels wide, lit by one directional light.
fn lit_strand(
    dir: &std::path::Path,
    light_dir: Vec3,
    material: &str,
    fov: f32,
    half_length: f32,
) -> hairblend::image::Frame {
    let focal = 128.0 / (fov / 2.0).to_radians().tan();
    let radius = 2.0 * 2.0 / focal;
    let n = 361;
    write_hair(
        dir,
        "h.hsf",
        &[(line(Vec3::new(-half_length, 0.0, -2.0), Vec3::new(half_length, 0.0, -2.0), n), radius)],
    );
    let d = -light_dir;
    let text = format!(
        "ambient = [0.0, 0.0, 0.0]\nbackground = [0.0, 0.0, 0.0, 0.0]\n{}[[light]]\ntype = \"directional\"\ndirection = [{}, {}, {}]\nintensity = [1.0, 1.0, 1.0]\n{NO_SHADOW}\n[[hair]]\nfile = \"h.hsf\"\nmaterial = {material}\n",
        camera(256, 256, fov),
        d.x,
        d.y,
        d.z
    );
    render(&scene(dir, &text)).0
}

#[test]
fn diffuse_term_is_kd_times_sine_of_the_angle_to_the_light() {
    let dir = tempfile::tempdir().unwrap();
    for deg in [30.0f32, 60.0, 90.0] {
        let l = Vec3::new(deg.to_radians().cos(), deg.to_radians().sin(), 0.0);
        let frame = lit_strand(dir.path(), l, "{ colour = [1.0, 1.0, 1.0], kd = 0.8, ks = 0.0, ka = 0.0 }", 60.0, 0.5);
        let h = radiance(&frame, 128, 128);
        let want = 0.8 * deg.to_radians().sin();
        assert!((h - want).abs() < 2e-3, "θ = {deg}°: {h} vs {want}");
    }
}

#[test]
fn specular_highlight_sits_on_the_reflection_cone() {
    // Light at θ = 60° from the tangent; the eye direction at strand point x is
    // (−x, 0, 2)/|·|, so the cone (φ = 120°) is met at x = 2/√3.
    let dir = tempfile::tempdir().unwrap();
    let l = Vec3::new(0.5, 3f32.sqrt() / 2.0, 0.0);
    let frame = lit_strand(
        dir.path(),
        l,
        "{ colour = [1.0, 1.0, 1.0], kd = 0.0, ks = 1.0, exponent = 60.0, ka = 0.0 }",
        90.0,
        1.8,
    );
    let row: Vec<f32> = (0..256).map(|x| radiance(&frame, x, 128)).collect();
    let (peak_x, peak) = row.iter().enumerate().fold((0, 0.0f32), |b, (x, &v)| if v > b.1 { (x, v) } else { b });
    let want_x = 128.0 + (2.0 / 3f32.sqrt()) / 2.0 * 128.0;
    assert!((peak_x as f32 + 0.5 - want_x).abs() < 2.0, "peak at column {peak_x}, cone at {want_x}");
    assert!((peak - 1.0).abs() < 0.03, "peak value {peak}");
    // Far from the cone (the strand's left end) the lobe has died out.
    assert!(row[40] < 0.01, "{}", row[40]);
}

/// A strand at y = 0 under a sphere at y = 0.5, lit from straight above.
fn shadowed_strand(filter: f32) -> Vec<f32> {
    let dir = tempfile::tempdir().unwrap();
    let focal = 128.0 / 30f32.to_radians().tan();
    write_hair(dir.path(), "h.hsf", &[(line(Vec3::new(-0.8, 0.0, -2.0), Vec3::new(0.8, 0.0, -2.0), 161), 4.0 / focal)]);
    let text = format!(
        "ambient = [0.0, 0.0, 0.0]\nbackground = [0.0, 0.0, 0.0, 0.0]\n{}[[light]]\ntype = \"directional\"\ndirection = [0.0, -1.0, 0.0]\nintensity = [1.0, 1.0, 1.0]\nshadow = {{ resolution = 256, bias = 0.01, filter_radius = {filter}, samples = 64 }}\n[[hair]]\nfile = \"h.hsf\"\nmaterial = {{ colour = [1.0, 1.0, 1.0], kd = 1.0, ks = 0.0, ka = 0.0 }}\n[[object]]\ntype = \"sphere\"\ncenter = [0.0, 0.5, -2.0]\nradius = 0.2\n",
        camera(256, 256, 60.0)
    );
    let (frame, _) = render(&scene(dir.path(), &text));
    (0..256).map(|x| radiance(&frame, x, 128)).collect()
}

#[test]
fn a_sphere_shadows_the_hair_below_it_and_the_penumbra_widens_with_the_filter() {
    let sharp = shadowed_strand(1.0);
    let soft = shadowed_strand(8.0);
    // The sphere (radius 0.2) covers |x| < 0.2 → columns 128 ± 22.
    assert!(sharp[128] < 0.02, "umbra: {}", sharp[128]);
    assert!(sharp[128 - 60] > 0.98 && sharp[128 + 60] > 0.98, "outside: {} {}", sharp[68], sharp[188]);
    let penumbra = |row: &[f32]| row.iter().filter(|&&v| v > 0.05 && v < 0.95).count();
    assert!(penumbra(&soft) > penumbra(&sharp) + 4, "penumbra {} vs {}", penumbra(&soft), penumbra(&sharp));
}

/// A head (sphere) with a mat of hair above it, lit from above and in front.
fn head_scene(dir: &std::path::Path, with_hair: bool) -> hairblend::scene::Scene {
    let strands: Vec<_> = (0..400)
        .map(|i| {
            let z = -3.4 + 0.8 * (i as f32 / 400.0);
            (line(Vec3::new(-0.6, 0.55, z), Vec3::new(0.6, 0.55, z), 9), 0.002)
        })
        .collect();
    write_hair(dir, "mat.hsf", &strands);
    let hair = if with_hair { "[[hair]]\nfile = \"mat.hsf\"\n" } else { "" };
    let text = format!(
        "ambient = [0.05, 0.05, 0.05]\n[camera]\norigin = [0.0, 0.0, 0.0]\ntarget = [0.0, -0.1, -3.0]\nfov_y_deg = 40\nwidth = 128\nheight = 128\n[[light]]\ntype = \"directional\"\ndirection = [0.0, -1.0, -0.3]\nintensity = [1.0, 1.0, 1.0]\nshadow = {{ resolution = 512, bias = 0.005 }}\n{hair}[[object]]\ntype = \"sphere\"\ncenter = [0.0, 0.0, -3.0]\nradius = 0.5\n"
    );
    scene(dir, &text)
}

#[test]
fn hair_shadows_the_head_beneath_it() {
    let dir = tempfile::tempdir().unwrap();
    let (with, _) = render(&head_scene(dir.path(), true));
    let (without, _) = render(&head_scene(dir.path(), false));
    // Head pixels the hair does not cover in either image.
    let mut sums = (0.0f64, 0.0f64, 0usize);
    for i in 0..with.rgba.len() {
        if with.scene_depth[i].is_finite() && with.hair_alpha[i] == 0.0 {
            sums.0 += f64::from(with.rgba[i][0]);
            sums.1 += f64::from(without.rgba[i][0]);
            sums.2 += 1;
        }
    }
    assert!(sums.2 > 1000, "{} head pixels", sums.2);
    assert!(sums.0 < 0.9 * sums.1, "with hair {} vs without {}", sums.0, sums.1);
}

#[test]
fn every_exr_compression_reads_back_the_same_pixels() {
    use hairblend::image::sink::{ExrCompression, ExrEncoding};
    let dir = tempfile::tempdir().unwrap();
    let (frame, _) = render(&head_scene(dir.path(), true));
    let mut files = Vec::new();
    for name in ExrCompression::NAMES {
        let compression: ExrCompression = name.parse().unwrap();
        assert_eq!(compression.name(), name);
        let path = dir.path().join(format!("{name}.exr"));
        hairblend::image::sink::write_exr(&frame, &path, ExrEncoding { half: false, compression }, &[]).unwrap();
        let layer = hairblend::image::read_layer(&path).unwrap();
        let samples: Vec<_> = layer.channel_data.list.iter().map(|c| c.sample_data.clone()).collect();
        files.push((name, std::fs::metadata(&path).unwrap().len(), samples));
    }
    let (_, stored, pixels) = &files[0];
    for (name, size, samples) in &files[1..] {
        assert!(samples == pixels, "{name} reads back other pixels than none");
        assert!(size < stored, "{name}: {size} bytes, uncompressed {stored}");
    }
    assert!("lzw".parse::<ExrCompression>().unwrap_err().to_string().contains("one of none, rle, zips, zip, piz"));
}

#[test]
fn hair_behind_an_opaque_sphere_is_hidden_and_in_front_is_seen() {
    let dir = tempfile::tempdir().unwrap();
    for (depth, seen) in [(-2.0f32, true), (-4.0, false)] {
        write_hair(dir.path(), "h.hsf", &[(line(Vec3::new(-3.0, 0.0, depth), Vec3::new(3.0, 0.0, depth), 31), 0.01)]);
        let text = format!(
            "default_lights = false\nambient = [1.0, 1.0, 1.0]\n{}[[hair]]\nfile = \"h.hsf\"\n[[object]]\ntype = \"sphere\"\ncenter = [0.0, 0.0, -3.0]\nradius = 0.5\n",
            camera(128, 128, 60.0)
        );
        let (frame, _) = render(&scene(dir.path(), &text));
        let row = 64 * 128;
        let over_sphere = frame.hair_alpha[row + 64] + frame.hair_alpha[row + 63];
        let beside = frame.hair_alpha[row + 5] + frame.hair_alpha[row + 4];
        assert!(frame.scene_depth[row + 64].is_finite());
        assert!(beside > 0.0, "hair beside the sphere is always visible");
        assert_eq!(over_sphere > 0.0, seen, "hair at depth {} over the sphere: alpha {over_sphere}", -depth);
    }
}

#[test]
fn front_to_back_under_equals_back_to_front_over() {
    let dir = tempfile::tempdir().unwrap();
    let s = head_scene(dir.path(), true);
    let (over, _) = render(&s);
    let settings = RenderSettings { compositing: Compositing::Under { opaque_at: 1.0 }, ..Default::default() };
    let (under, _) = render_with(&s, &settings);
    let d = max_abs_diff(&over, &under);
    assert!(d < 1e-5, "max difference {d}");
    assert!(over.hair_alpha.iter().zip(&under.hair_alpha).all(|(a, b)| (a - b).abs() < 1e-5));
}

#[test]
fn hair_composited_on_a_saved_plate_matches_the_direct_render() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = head_scene(dir.path(), true);
    for l in &mut s.lights {
        // Plate mode cannot put the hair's shadow on the plate.
        l.shadow.enabled = false;
    }
    let (direct, _) = render(&s);
    let mut bare = s.clone();
    bare.hair.clear();
    let (plate, _) = render(&bare);
    let plate_path = dir.path().join("plate.exr");
    hairblend::image::sink::write_exr(&plate, &plate_path, Default::default(), &[]).unwrap();
    let mut hair_only = s.clone();
    hair_only.objects.clear();
    let settings = RenderSettings { plate: Some(plate_path), ..Default::default() };
    let (composited, _) = render_with(&hair_only, &settings);
    let d = max_abs_diff(&direct, &composited);
    assert!(d < 1e-5, "max difference {d}; diff image {}", write_diff(&direct, &composited, "plate", 100.0).display());
}

#[test]
fn the_image_does_not_depend_on_threads_or_tile_size() {
    let dir = tempfile::tempdir().unwrap();
    let s = head_scene(dir.path(), true);
    let (a, _) = render_with(&s, &RenderSettings { threads: Some(1), tile_size: 16, ..Default::default() });
    let (b, _) = render_with(&s, &RenderSettings { threads: Some(3), tile_size: 64, ..Default::default() });
    assert_eq!(a.rgba, b.rgba);
    assert_eq!(a.hair_depth, b.hair_depth);
}

/// The paper-like head scene with every length multiplied by `s`: positions, radii
/// (through the hair's transform), sizes; point-light intensities ×s² so that the
/// irradiance holds. Every shadow setting is left at its default.
fn scaled_head_scene(dir: &std::path::Path, s: f64) -> hairblend::scene::Scene {
    let v = |x: f64, y: f64, z: f64| format!("[{}, {}, {}]", x * s, y * s, z * s);
    let text = format!(
        "ambient = [0.04, 0.04, 0.05]\nbackground = [0.09, 0.1, 0.12]\n\
         [camera]\norigin = {}\ntarget = {}\nfov_y_deg = 40.0\nwidth = 96\nheight = 96\n\
         [[light]]\ntype = \"spot\"\nposition = {}\ndirection = [-0.7, -0.9, -0.9]\ncone_deg = 24.0\npenumbra_deg = 6.0\nintensity = [{i}, {i}, {i}]\nshadow = {{ resolution = 256 }}\n\
         [[light]]\ntype = \"point\"\nposition = {}\nintensity = [{j}, {j}, {j}]\nshadow = {{ resolution = 256 }}\n\
         [[light]]\ntype = \"directional\"\ndirection = [-0.35, -0.55, 0.75]\nintensity = [1.1, 1.05, 1.0]\nshadow = {{ resolution = 256 }}\n\
         [[hair]]\ngenerate = {{ preset = \"paper\", strands = 3000, segments_total = 24000 }}\ntransform = {{ scale = {s} }}\n\
         [[object]]\ntype = \"sphere\"\ncenter = {}\nradius = {}\n\
         [[object]]\ntype = \"plane\"\npoint = {}\nnormal = [0.0, 1.0, 0.0]\nsize = {}\n",
        v(0.3, 0.08, 0.7),
        v(0.0, -0.08, 0.0),
        v(0.7, 0.85, 0.9),
        v(-0.5, 0.3, 0.6),
        v(0.0, 0.0, 0.0),
        0.098 * s,
        v(0.0, -0.32, 0.0),
        4.0 * s,
        i = 5.0 * s * s,
        j = 0.3 * s * s,
    );
    scene(dir, &text)
}

#[test]
fn the_default_image_does_not_depend_on_the_scenes_units() {
    let dir = tempfile::tempdir().unwrap();
    let (unit, _) = render(&scaled_head_scene(dir.path(), 1.0));
    let lit_hair = unit.hair_alpha.iter().filter(|a| **a > 0.5).count();
    assert!(lit_hair > 300, "{lit_hair} hair pixels");
    let luminance =
        |f: &hairblend::image::Frame| f.rgba.iter().map(|p| 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2]).sum::<f32>();
    // A power of two scales every float exactly: nothing may depend on the units,
    // so the image is the same to the bit.
    for s in [1.0 / 1024.0, 1024.0] {
        let (scaled, _) = render(&scaled_head_scene(dir.path(), s));
        assert!(unit.rgba == scaled.rgba, "scale {s}: max |Δ| {}", max_abs_diff(&unit, &scaled));
    }
    // Other scales round differently, and a few samples land in the next shadow
    // texel: differences at the level of that rounding, none in brightness.
    for s in [0.001, 10.0, 1000.0] {
        let (scaled, _) = render(&scaled_head_scene(dir.path(), s));
        let max = max_abs_diff(&unit, &scaled);
        let mean =
            unit.rgba.iter().flatten().zip(scaled.rgba.iter().flatten()).map(|(a, b)| (a - b).abs()).sum::<f32>()
                / (unit.rgba.len() * 4) as f32;
        let brightness = luminance(&scaled) / luminance(&unit) - 1.0;
        if max > 0.05 || mean > 3e-4 || brightness.abs() > 1e-4 {
            let diff = write_diff(&unit, &scaled, &format!("scale_{s}"), 20.0);
            panic!(
                "scale {s}: max |Δ| {max}, mean |Δ| {mean}, brightness {brightness:+e} (diff ×20: {})",
                diff.display()
            );
        }
    }
}

#[test]
fn one_thin_hair_darkens_the_ground_partly_and_the_paper_buffer_blackens_it() {
    let dir = tempfile::tempdir().unwrap();
    // A hair about a third of a shadow texel wide (the view fits the hair's 2-unit
    // shadow column, texels ≈ 2/256), 0.2 above a ground plane lit straight from
    // above; no percentage-closer filter, so only the occlusion itself is seen.
    write_hair(dir.path(), "one.hsf", &[(line(Vec3::new(-1.0, 0.2, -3.0), Vec3::new(1.0, 0.2, -3.0), 9), 0.0015)]);
    let ground = |technique: &str| {
        let text = format!(
            "ambient = [0.0, 0.0, 0.0]\n[camera]\norigin = [0.0, 3.0, -1.5]\ntarget = [0.0, 0.0, -3.0]\nfov_y_deg = 30\nwidth = 128\nheight = 128\n\
             [[light]]\ntype = \"directional\"\ndirection = [0.0, -1.0, 0.0]\nintensity = [1.0, 1.0, 1.0]\nshadow = {{ resolution = 256, technique = \"{technique}\", filter_radius = 0.0, samples = 1 }}\n\
             [[hair]]\nfile = \"one.hsf\"\n[[object]]\ntype = \"plane\"\npoint = [0.0, 0.0, -3.0]\nnormal = [0.0, 1.0, 0.0]\nsize = 4.0\n"
        );
        let (frame, _) = render(&scene(dir.path(), &text));
        // The darkest ground pixel the hair itself does not cover.
        (0..frame.rgba.len())
            .filter(|&i| frame.hair_alpha[i] == 0.0 && frame.scene_depth[i].is_finite())
            .map(|i| frame.rgba[i][0])
            .fold(f32::INFINITY, f32::min)
    };
    let lit = 0.9 * 0.6; // kd · colour of the default surface, n·l = 1.
    let fractional = ground("opacity");
    assert!(fractional > 0.5 * lit && fractional < 0.99 * lit, "deep opacity: darkest ground {fractional} of {lit}");
    let binary = ground("buffer");
    assert!(binary < 0.05 * lit, "binary buffer: darkest ground {binary}");
}

#[test]
fn a_mesh_seen_from_its_back_is_shaded_like_its_front() {
    // One quad facing away from the camera (its winding's normal is −z, the camera
    // looks down −z from the origin) and the same quad facing it, lit from the
    // camera's side: both sides shade the same, lit, not black.
    let dir = tempfile::tempdir().unwrap();
    let centre = |faces: &str| {
        std::fs::write(dir.path().join("quad.obj"), format!("v -1 -1 -3\nv 1 -1 -3\nv 1 1 -3\nv -1 1 -3\n{faces}"))
            .unwrap();
        let text = format!(
            "ambient = [0.0, 0.0, 0.0]\n{}[[light]]\ntype = \"directional\"\ndirection = [0.0, 0.0, -1.0]\nintensity = [1.0, 1.0, 1.0]\n[[object]]\ntype = \"mesh\"\nfile = \"quad.obj\"\nmaterial = {{ colour = [0.6, 0.6, 0.6], kd = 0.9, ks = 0.0 }}\n",
            camera(32, 32, 30.0)
        );
        let (frame, _) = render(&scene(dir.path(), &text));
        pixel(&frame, 16, 16)[0]
    };
    let front = centre("f 1 2 3\nf 1 3 4\n");
    let back = centre("f 1 3 2\nf 1 4 3\n");
    assert!((front - 0.54).abs() < 1e-3, "front {front}");
    assert!((back - front).abs() < 1e-6, "back {back} vs front {front}");
}

/// A shadow resolution whose buffers cannot fit the budget plus its allowance is
/// refused by the loader, before any hair is generated, naming the file, the line,
/// the light, the setting and the bytes; a scene changed after loading is refused
/// by the render the same way, before any work.
#[test]
fn a_shadow_resolution_over_what_memory_holds_is_refused_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    write_hair(dir.path(), "h.hsf", &[(line(Vec3::new(-1.0, 0.0, -3.0), Vec3::new(1.0, 0.0, -3.0), 5), 0.01)]);
    let text = |resolution: u32| {
        format!(
            "{}[[light]]\nname = \"huge\"\ntype = \"directional\"\ndirection = [0.0, -1.0, 0.0]\nintensity = [1.0, 1.0, 1.0]\nshadow = {{ resolution = {resolution} }}\n[[hair]]\nfile = \"h.hsf\"\n",
            camera(32, 32, 30.0)
        )
    };
    let path = dir.path().join("scene.toml");
    // 16384² texels × (12 + 4 layers × 8) bytes kept: 11.0 GiB.
    let kept = "line 8: light `huge`: shadow buffers (shadow.resolution = 16384, 4 opacity layers)";
    let err = hairblend::scene::parse_sequence_with(
        &text(16384),
        &path,
        &hairblend::scene::LoadOptions { mem_budget: 1 << 30, ..Default::default() },
    )
    .err()
    .expect("refused")
    .to_string();
    assert!(err.starts_with(&format!("{}: the scene's settings need", path.display())), "{err}");
    assert!(err.contains(&format!("    11.0 GiB  {kept}")), "{err}");
    assert!(err.contains("more than the 3.0 GiB allowed (--mem-budget 1.0 GiB plus 2.0 GiB"), "{err}");
    // A budget that holds them loads the scene.
    assert!(
        hairblend::scene::parse_sequence_with(
            &text(16384),
            &path,
            &hairblend::scene::LoadOptions { mem_budget: 40 << 30, ..Default::default() }
        )
        .is_ok()
    );

    let mut loaded = scene(dir.path(), &text(64));
    loaded.lights[0].shadow.resolution = 16384;
    let err = hairblend::render::render_frame(&loaded, &Default::default()).expect_err("refused").to_string();
    assert!(err.contains(kept) && err.contains("refused before any work"), "{err}");
}

/// `units` on a layer and an object scale them into the scene's unit before their
/// transform: a layer in centimetres renders bit for bit as the same layer scaled
/// by 0.01 in a metre scene, and a millimetre scene of metre layers is the same
/// picture in other numbers. A camera gives only what it needs: `fov_y_deg`, the
/// size and `up` default to 30°, 1024² and +Y.
#[test]
fn units_scale_layers_and_objects_and_camera_keys_default() {
    let dir = tempfile::tempdir().unwrap();
    let strands: Vec<(Vec<Vec3>, f32)> = (0..40)
        .map(|i| (line(Vec3::new(-20.0 + i as f32, -10.0, -5.0), Vec3::new(-15.0 + i as f32, 10.0, 5.0), 6), 0.3))
        .collect();
    write_hair(dir.path(), "cm.hsf", &strands);
    let cam = "[camera]\norigin = [0.0, 0.0, 0.8]\ntarget = [0.0, 0.0, 0.0]\nwidth = 48\nheight = 40\n";
    let light = "[[light]]\ntype = \"directional\"\ndirection = [0.3, -1.0, -0.5]\nintensity = [1.0, 1.0, 1.0]\n";
    let object =
        |radius: f64| format!("[[object]]\ntype = \"sphere\"\nradius = {radius}\ncenter = [0, 0, {}]\n", -2.0 * radius);
    let in_units = scene(
        dir.path(),
        &format!("{cam}{light}[[hair]]\nfile = \"cm.hsf\"\nunits = \"cm\"\n{}units = \"cm\"\n", object(5.0)),
    );
    let scaled = scene(
        dir.path(),
        &format!("{cam}{light}[[hair]]\nfile = \"cm.hsf\"\ntransform = {{ scale = 0.01 }}\n{}", object(0.05)),
    );
    assert_eq!(in_units.hair[0].world_from_hair, scaled.hair[0].world_from_hair);
    let (a, b) = (render(&in_units).0, render(&scaled).0);
    assert!(a.rgba == b.rgba && a.hair_alpha == b.hair_alpha, "cm layer = layer scaled by 0.01");
    let mm = scene(
        dir.path(),
        &format!(
            "units = \"mm\"\n[camera]\norigin = [0.0, 0.0, 800.0]\ntarget = [0.0, 0.0, 0.0]\nwidth = 48\nheight = 40\n{light}[[hair]]\nfile = \"cm.hsf\"\nunits = \"cm\"\n"
        ),
    );
    let m = mm.hair[0].world_from_hair.transform_point3(glam::DVec3::ONE);
    assert!((m - glam::DVec3::splat(10.0)).length() < 1e-9, "1 cm is 10 mm: {m}");
    assert_eq!((in_units.camera.fov_y_deg, in_units.camera.up), (30.0, glam::DVec3::Y));
    let sized = scene(dir.path(), &format!("{light}[camera]\norigin = [0.0, 0.0, 0.8]\ntarget = [0.0, 0.0, 0.0]\n"));
    assert_eq!((sized.camera.width, sized.camera.height), (1024, 1024));
    let e = hairblend::scene::parse("[camera]\norigin = [0, 0, 1]\n", &dir.path().join("s.toml")).err().unwrap();
    assert!(e.to_string().contains("camera.target") && e.to_string().contains("neither to frame"), "{e}");
    let e = hairblend::scene::parse("units = \"ft\"\n", &dir.path().join("s.toml")).err().unwrap();
    assert!(e.to_string().contains("ft"), "{e}");
}

/// A hair file rewritten in place after the scene opened it (here with its own
/// bytes: the inode stays, the modification time moves) fails the render naming
/// the file, instead of drawing a mix of two versions.
#[test]
fn a_hair_file_rewritten_under_a_render_fails_it_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let hair =
        write_hair(dir.path(), "h.hsf", &[(line(Vec3::new(-0.5, 0.0, -2.0), Vec3::new(0.5, 0.0, -2.0), 8), 0.01)]);
    let s = scene(dir.path(), &format!("{}[[hair]]\nfile = \"h.hsf\"\n", camera(32, 32, 60.0)));
    assert!(hairblend::render::render_frame(&s, &Default::default()).is_ok());
    let bytes = std::fs::read(&hair).unwrap();
    // Rewritten until its modification time moves (which file systems keep in
    // steps of a few milliseconds, some of seconds).
    let (before, start) = (std::fs::metadata(&hair).unwrap().modified().unwrap(), std::time::Instant::now());
    while std::fs::metadata(&hair).unwrap().modified().unwrap() == before {
        assert!(start.elapsed().as_secs() < DEADLINE_SECONDS, "the modification time never moved");
        std::thread::sleep(std::time::Duration::from_millis(20));
        std::fs::write(&hair, &bytes).unwrap();
    }
    let e = hairblend::render::render_frame(&s, &Default::default()).expect_err("a changed file fails the render");
    let text = e.to_string();
    assert!(text.contains("h.hsf") && text.contains("changed while it was being read"), "{text}");
}
