//! Animated scene files: tracks in TOML, per-frame caches, strict errors, and
//! shadow reuse that changes no pixel.

use crate::common;
use common::{animated, animated_error};

use glam::{DQuat, DVec3};
use hairblend::render::reuse::FrameCache;
use hairblend::scene::LightKind;
use std::sync::Arc;

const CAMERA: &str =
    "[camera]\norigin = [0.0, 0.0, 1.0]\ntarget = [0.0, 0.0, 0.0]\nfov_y_deg = 40.0\nwidth = 32\nheight = 32\n";

#[test]
fn tracks_in_the_scene_file_give_each_frame_its_values() {
    let dir = tempfile::tempdir().unwrap();
    let text = r#"[animation]
start = 1
end = 10
fps = 25

[camera]
target = [0.0, 0.0, 0.0]
width = 32
height = 32
animate.origin = { keys = [{ frame = 1, value = [0.0, 0.0, 1.0] }, { frame = 9, value = [0.0, 0.0, 3.0] }] }
animate.fov_y_deg = { interpolation = "step", keys = [{ frame = 1, value = 40.0 }, { frame = 5, value = 20.0 }] }

[[light]]
type = "directional"
direction = [0.0, -1.0, 0.0]
intensity = [1.0, 1.0, 1.0]
[light.animate.direction]
keys = [{ frame = 1, value = [0.0, -2.0, 0.0] }, { frame = 3, value = [-2.0, 0.0, 0.0] }]

[[object]]
type = "sphere"
radius = 0.5
center = [0.0, 1.0, 0.0]
[object.animate.rotate]
interpolation = "smooth"
keys = [{ frame = 1, value = [0.0, 0.0, 0.0, 1.0] }, { frame = 5, value = [0.0, 0.7071067811865476, 0.0, 0.7071067811865476] }]
[object.animate]
translate = { keys = [{ frame = 5, value = [1.0, 0.0, 0.0] }] }
"#;
    let a = animated(dir.path(), text);
    assert_eq!(a.frame_range().map(|r| (r.start, r.end)), Some((1, 10)));
    assert_eq!(a.animation().unwrap().fps, 25.0);
    let s5 = a.scene_at(5).unwrap();
    assert_eq!(s5.camera.origin, DVec3::new(0.0, 0.0, 2.0));
    assert_eq!(s5.camera.fov_y_deg, 20.0);
    assert_eq!(a.scene_at(4).unwrap().camera.fov_y_deg, 40.0);
    assert_eq!(a.scene_at(10).unwrap().camera.origin, DVec3::new(0.0, 0.0, 3.0), "held after the last key");
    // A direction keyed unnormalized is normalized per frame, halfway on frame 2.
    let LightKind::Directional { direction } = a.scene_at(2).unwrap().lights[0].kind else { panic!() };
    let h = std::f64::consts::FRAC_1_SQRT_2;
    assert!((direction - DVec3::new(-h, -h, 0.0)).length() < 1e-12, "{direction}");
    // The sphere's centre turns with the rotation about its transform's origin:
    // 45° about +Y at frame 3 moves (0, 1, 0) nowhere, and the translation holds its one key.
    let m = a.scene_at(3).unwrap().objects[0].world_from_object;
    let c = m.transform_point3(DVec3::ZERO);
    assert!((c - DVec3::new(1.0, 1.0, 0.0)).length() < 1e-12, "{c}");
    let x = m.transform_vector3(DVec3::X) / 0.5;
    let q = DQuat::from_axis_angle(DVec3::Y, 45f64.to_radians());
    assert!((x - q * DVec3::X).length() < 1e-9, "{x}");
    // scene::parse gives the first frame of an animated file.
    let first = hairblend::scene::parse(text, &dir.path().join("scene.toml")).unwrap();
    assert_eq!(first.camera.origin, DVec3::new(0.0, 0.0, 1.0));
}

#[test]
fn a_cache_pattern_opens_each_frames_file_and_static_layers_are_shared() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("sim")).unwrap();
    for f in 1..=3 {
        let x = f as f32 * 0.1;
        let strand = common::line(glam::Vec3::new(x, 0.0, 0.0), glam::Vec3::new(x, 0.5, 0.0), 4);
        common::write_hair(dir.path(), &format!("sim/hair.{f:04}.hsf"), &[(strand, 0.001)]);
    }
    let text = format!(
        "[animation]\nstart = 1\nend = 3\n{CAMERA}[[hair]]\nfile = \"sim/hair.{{frame:04}}.hsf\"\n[[hair]]\ngenerate = {{ preset = \"tiny\" }}\n"
    );
    let a = animated(dir.path(), &text);
    let (s1, s3) = (a.scene_at(1).unwrap(), a.scene_at(3).unwrap());
    assert!(s1.hair[0].file.path().ends_with("sim/hair.0001.hsf"));
    assert!(s3.hair[0].file.path().ends_with("sim/hair.0003.hsf"));
    assert!(Arc::ptr_eq(&s1.hair[1].file, &s3.hair[1].file), "generated once, shared");
    assert!(!a.hair_is_static(0) && a.hair_is_static(1));
    assert_eq!(a.files_at(2), [dir.path().join("sim/hair.0002.hsf")]);
    // A missing frame is found when the scene is loaded, with line and path.
    std::fs::remove_file(dir.path().join("sim/hair.0002.hsf")).unwrap();
    let e = animated_error(dir.path(), &text);
    assert!(e.contains("line 10") && e.contains("frame 2") && e.contains("sim/hair.0002.hsf"), "{e}");
}

#[test]
fn animation_tables_are_strict_and_errors_name_the_line() {
    let dir = tempfile::tempdir().unwrap();
    let anim = "[animation]\nstart = 1\nend = 4\n";
    let key = |v: &str| format!("keys = [{{ frame = 1, value = {v} }}]");
    for (text, wants) in [
        (
            format!("{anim}{CAMERA}animate.origin = {{ keys = [{{ frame = 1, valeu = [0, 0, 1] }}] }}\n"),
            vec!["line 10", "valeu"],
        ),
        (format!("{anim}{CAMERA}animate.origin = {{ keys = [] }}\n"), vec!["line 10", "at least one key"]),
        (
            format!("{anim}{CAMERA}animate.origin = {{ keys = [{{ frame = -1, value = [0, 0, 1] }}] }}\n"),
            vec!["line 10", "frame -1"],
        ),
        (
            format!(
                "{anim}{CAMERA}animate.origin = {{ interpolation = \"smooth\", keys = [{{ frame = 1, value = [0, 0, 1] }}, {{ frame = 3, value = [0, 0, inf] }}] }}\n"
            ),
            vec!["line 10", "keys[1]", "finite"],
        ),
        (
            format!("{CAMERA}animate.origin = {{ {} }}\n", key("[0, 0, 1]")),
            vec!["line 7", "camera.animate", "[animation]"],
        ),
        (format!("{CAMERA}[[hair]]\nfile = \"h.{{frame}}.hsf\"\n"), vec!["line 7", "hair[0].file", "[animation]"]),
        (format!("{anim}{CAMERA}[[hair]]\nfile = \"h.{{frme}}.hsf\"\n"), vec!["line 10", "unknown field `{frme}`"]),
        (
            format!(
                "{anim}{CAMERA}[[light]]\ntype = \"directional\"\ndirection = [0, -1, 0]\nintensity = [1, 1, 1]\nanimate.position = {{ {} }}\n",
                key("[0, 1, 0]")
            ),
            vec!["line 10", "light[0].animate.position", "no position"],
        ),
        (
            format!(
                "{anim}{CAMERA}[[object]]\ntype = \"sphere\"\nradius = 1\nanimate.rotate = {{ {} }}\nanimate.rotate_axis_deg = {{ {} }}\n",
                key("[0, 0, 0, 1]"),
                key("[0, 1, 0, 5]")
            ),
            vec!["line 10", "not both"],
        ),
        (
            format!(
                "{anim}{CAMERA}[[object]]\ntype = \"sphere\"\nradius = 1\nanimate.rotate = {{ {} }}\n",
                key("[0, 0, 0, 2]")
            ),
            vec!["line 13", "unit quaternion"],
        ),
        (
            format!("{anim}{CAMERA}[[object]]\ntype = \"sphere\"\nradius = 1\nanimate.scale = {{ {} }}\n", key("0")),
            vec!["line 13", "positive"],
        ),
        (
            format!("{anim}{CAMERA}[[object]]\ntype = \"sphere\"\nradius = 1\nanimate.spin = {{ {} }}\n", key("1")),
            vec!["spin"],
        ),
        (
            "[animation]\nstart = 1\nend = 4\n[camera]\ntarget = [0, 0, 0]\nfov_y_deg = 40.0\nwidth = 8\nheight = 8\n"
                .to_string(),
            vec!["camera.origin", "missing"],
        ),
    ] {
        let e = animated_error(dir.path(), &text);
        for w in wants {
            assert!(e.contains(w), "{e:?} should name {w:?} in\n{text}");
        }
    }
}

#[test]
fn values_that_go_wrong_between_keys_are_found_at_load_naming_line_and_frame() {
    let dir = tempfile::tempdir().unwrap();
    let text = format!(
        "[animation]\nstart = 1\nend = 5\n{CAMERA}[[light]]\ntype = \"directional\"\nintensity = [1, 1, 1]\n[light.animate.direction]\nkeys = [{{ frame = 1, value = [1, 0, 0] }}, {{ frame = 5, value = [-1, 0, 0] }}]\n"
    );
    let e = animated_error(dir.path(), &text);
    assert!(e.contains("line 13") && e.contains("at frame 3") && e.contains("direction"), "{e}");
}

/// Reusing shadow buffers across frames changes no pixel: every frame of a moving
/// camera renders bit-identical with a warm cache and with a cold one.
#[test]
fn reused_shadow_buffers_render_the_same_image_as_rebuilt_ones() {
    let dir = tempfile::tempdir().unwrap();
    let text = r#"[animation]
start = 1
end = 6
[camera]
target = [0.0, -0.03, 0.0]
fov_y_deg = 40.0
width = 64
height = 64
[camera.animate.origin]
interpolation = "smooth"
keys = [{ frame = 1, value = [0.0, 0.05, 0.6] }, { frame = 4, value = [0.6, 0.3, 0.0] }, { frame = 6, value = [0.1, 0.0, -0.6] }]
[[light]]
type = "spot"
position = [0.5, 0.8, 0.6]
direction = [-0.5, -0.8, -0.6]
intensity = [3.0, 3.0, 3.0]
shadow = { resolution = 128 }
[[light]]
type = "point"
position = [-0.6, 0.4, 0.3]
intensity = [0.4, 0.4, 0.4]
shadow = { resolution = 128 }
[[light]]
type = "directional"
direction = [0.3, -1.0, -0.2]
intensity = [0.5, 0.5, 0.6]
shadow = { resolution = 128 }
[[hair]]
generate = { preset = "tiny" }
[[object]]
type = "sphere"
radius = 0.09
[[object]]
type = "plane"
point = [0.0, -0.3, 0.0]
size = 2.0
"#;
    let a = animated(dir.path(), text);
    let settings = hairblend::render::RenderSettings::default();
    let mut warm = FrameCache::new(true);
    let mut reused = 0;
    for f in 1..=6 {
        let scene = a.scene_at(f).unwrap();
        let (x, sx) = render_cached(&scene, &settings, &mut warm).unwrap();
        let (y, sy) = render_cached(&scene, &settings, &mut FrameCache::new(true)).unwrap();
        let (z, _) = render_cached(&scene, &settings, &mut FrameCache::new(false)).unwrap();
        assert_eq!(sy.shadow_maps_reused, 0);
        reused += sx.shadow_maps_reused;
        let bits = |fr: &hairblend::image::Frame| -> Vec<u32> {
            fr.rgba
                .iter()
                .flatten()
                .chain(&fr.hair_alpha)
                .chain(&fr.hair_depth)
                .chain(&fr.scene_depth)
                .map(|v| v.to_bits())
                .collect()
        };
        assert!(bits(&x) == bits(&y) && bits(&y) == bits(&z), "frame {f} differs");
        // Hair does shadow the ground in this scene (the buffers are not empty).
        assert!(sy.shadow.hair_segments > 0);
    }
    assert_eq!(reused, 5 * 3, "three buffers reused on frames 2-6");
}

/// One frame through the pipeline's entry point with a frame cache, into memory.
fn render_cached(
    scene: &hairblend::scene::Scene,
    settings: &hairblend::render::RenderSettings,
    cache: &mut FrameCache,
) -> Result<(hairblend::image::Frame, hairblend::render::RenderStats), hairblend::render::RenderError> {
    let mut sink = hairblend::image::sink::FrameAssembler::default();
    let cancel = hairblend::cancel::CancelToken::new();
    let stats = hairblend::render::render(scene, settings, Some(cache), &mut sink, &cancel)?;
    Ok((sink.into_frame().expect("a finished render started its sink"), stats))
}
