//! Motion blur: `[camera] shutter`, the fast path's averaged sub-frames against the
//! reference's per-sample times, still frames that stay bit-identical, bad input.

use crate::common;

use common::*;
use glam::Vec3;
use hairblend::image::Frame;
use hairblend::reference::ReferenceSettings;
use hairblend::reference::motion::{render_blurred as reference_blurred, times_for};
use hairblend::render::motion::render_blurred;
use hairblend::scene::Scene;
use std::path::Path;

fn fast(scenes: &[Scene]) -> Frame {
    let mut sink = hairblend::image::sink::FrameAssembler::default();
    let settings = hairblend::render::RenderSettings::default();
    render_blurred(scenes, &settings, None, &mut sink, &hairblend::cancel::CancelToken::new())
        .unwrap_or_else(|e| panic!("{e}"));
    sink.into_frame().unwrap()
}

fn reference(scenes: &[Scene], spp: u32) -> Frame {
    let settings = ReferenceSettings { spp, ..Default::default() };
    reference_blurred(scenes, &settings).unwrap_or_else(|e| panic!("{e}")).0
}

/// Per column, the hair alpha summed over the rows.
fn profile(f: &Frame) -> Vec<f64> {
    let w = f.width as usize;
    let mut p = vec![0.0; w];
    for (i, a) in f.hair_alpha.iter().enumerate() {
        p[i % w] += f64::from(*a);
    }
    p
}

/// The blur's width: columns from the first to the last whose summed alpha is
/// over 1 % of the peak column's, and the summed hair alpha (coverage in pixels).
fn width_and_coverage(f: &Frame) -> (f64, f64) {
    let p = profile(f);
    let peak = p.iter().copied().fold(0.0, f64::max);
    let on: Vec<usize> = (0..p.len()).filter(|&i| p[i] > 0.01 * peak).collect();
    let width = on.last().map_or(0.0, |l| (l - on[0] + 1) as f64);
    (width, p.iter().sum())
}

/// The width of the box with the column profile's variance, `sqrt(12 var)`: the
/// blur's width to a fraction of a pixel (a sweep of `S` px gives `S` plus the
/// strand's own width in quadrature).
fn box_width(f: &Frame) -> f64 {
    let p = profile(f);
    let sum: f64 = p.iter().sum();
    let mean = p.iter().enumerate().map(|(i, v)| i as f64 * v).sum::<f64>() / sum;
    let var = p.iter().enumerate().map(|(i, v)| (i as f64 - mean).powi(2) * v).sum::<f64>() / sum;
    (12.0 * var).sqrt()
}

const LOOK: &str = "default_lights = false\nambient = [1.0, 1.0, 1.0]\nbackground = [0.0, 0.0, 0.0, 0.0]\n";

/// A vertical strand at depth 2 moving one unit (≈ 22 px) per frame to the right,
/// by keys on its translate; frame 2 is seen through `camera_extra`'s shutter.
fn keyed_scene(dir: &Path, camera_extra: &str) -> String {
    write_hair(dir, "strand.hsf", &[(line(Vec3::new(0.0, -1.0, -2.0), Vec3::new(0.0, 1.0, -2.0), 8), 0.02)]);
    format!(
        "{LOOK}[animation]\nstart = 1\nend = 3\n{}{camera_extra}\n[[hair]]\nfile = \"strand.hsf\"\nmaterial = {{ colour = [1.0, 1.0, 1.0], ka = 1.0 }}\nanimate.translate = {{ keys = [{{ frame = 1, value = [-1.0, 0.0, 0.0] }}, {{ frame = 3, value = [1.0, 0.0, 0.0] }}] }}\n",
        camera(64, 32, 40.0)
    )
}

#[test]
fn a_moving_strand_blurs_as_wide_and_covers_as_much_as_in_the_reference() {
    let dir = tempfile::tempdir().unwrap();
    let shot = animated(dir.path(), &keyed_scene(dir.path(), "shutter = [-0.25, 0.25]\ntime_samples = 16"));
    let scenes = shot.blur_scenes(2).unwrap();
    assert_eq!(scenes.len(), 16, "the strand moves within the shutter");
    let f = fast(&scenes);
    let spp = 64;
    let r = reference(&shot.shutter_scenes(2, times_for(spp)).unwrap(), spp);
    let (fw, fc) = width_and_coverage(&f);
    let (rw, rc) = width_and_coverage(&r);
    let (fb, rb) = (box_width(&f), box_width(&r));
    let d8 = tempfile::tempdir().unwrap();
    let f8 = fast(&animated(d8.path(), &keyed_scene(d8.path(), "shutter = [-0.25, 0.25]")).blur_scenes(2).unwrap());
    let (f8w, f8c, f8b) = (width_and_coverage(&f8).0, width_and_coverage(&f8).1, box_width(&f8));
    eprintln!(
        "blur width fast {fw} px ({fb:.3} box), reference {rw} px ({rb:.3} box); coverage fast {fc:.3}, reference {rc:.3}; 8 samples: {f8w} px ({f8b:.3} box), coverage {f8c:.3}"
    );
    assert!((fb / rb - 1.0).abs() <= 0.05, "box width: fast {fb} against reference {rb}");
    assert!((f8b / rb - 1.0).abs() <= 0.05, "box width at 8 samples: {f8b} against reference {rb}");
    // Half a frame at 22 px a frame is an 11 px sweep: unblurred the strand is ~2 px.
    assert!(rw > 9.0, "the reference blurs: {rw} px");
    assert!((fw / rw - 1.0).abs() <= 0.05, "width: fast {fw} against reference {rw}");
    assert!((fc / rc - 1.0).abs() <= 0.05, "coverage: fast {fc} against reference {rc}");
    // Unblurred, the same frame is the strand alone.
    let (sw, sc) = width_and_coverage(&fast(&[shot.scene_at(2).unwrap()]));
    eprintln!("unblurred: {sw} px, coverage {sc:.3}");
    assert!(sw < 0.4 * fw, "the still strand is narrow: {sw} px against {fw}");
    assert!((sc / fc - 1.0).abs() <= 0.05, "blur keeps the coverage: {sc} against {fc}");
}

#[test]
fn per_frame_caches_are_mixed_between_the_frames_around_each_time() {
    let dir = tempfile::tempdir().unwrap();
    for (frame, x) in [(1, -1.0f32), (2, 0.0), (3, 1.0)] {
        let strand = line(Vec3::new(x, -1.0, -2.0), Vec3::new(x, 1.0, -2.0), 8);
        write_hair(dir.path(), &format!("h.{frame:04}.hsf"), &[(strand, 0.02)]);
    }
    let cached = format!(
        "{LOOK}[animation]\nstart = 1\nend = 3\n{}shutter = [-0.25, 0.25]\n\n[[hair]]\nfile = \"h.{{frame:04}}.hsf\"\nmaterial = {{ colour = [1.0, 1.0, 1.0], ka = 1.0 }}\n",
        camera(64, 32, 40.0)
    );
    let shot = animated(dir.path(), &cached);
    shot.check_frames(1..=3).unwrap();
    let scenes = shot.blur_scenes(2).unwrap();
    assert_eq!(scenes.len(), 8, "the default time_samples");
    let from_caches = width_and_coverage(&fast(&scenes));
    let keyed = animated(dir.path(), &keyed_scene(dir.path(), "shutter = [-0.25, 0.25]"));
    let from_keys = width_and_coverage(&fast(&keyed.blur_scenes(2).unwrap()));
    eprintln!("caches {from_caches:?}, keys {from_keys:?}");
    assert_eq!(from_caches.0, from_keys.0, "the same sweep");
    assert!((from_caches.1 / from_keys.1 - 1.0).abs() < 0.02, "{from_caches:?} against {from_keys:?}");
    // A third frame with another strand count cannot be mixed, naming both files.
    let extra = line(Vec3::new(0.5, -1.0, -2.0), Vec3::new(0.5, 1.0, -2.0), 8);
    let strand = line(Vec3::new(1.0, -1.0, -2.0), Vec3::new(1.0, 1.0, -2.0), 8);
    write_hair(dir.path(), "h.0003.hsf", &[(strand, 0.02), (extra, 0.02)]);
    let e = animated(dir.path(), &cached).blur_scenes(2).err().expect("counts differ").to_string();
    assert!(e.contains("h.0002.hsf") && e.contains("h.0003.hsf") && e.contains("1 strands against 2"), "{e}");
    // Without the shutter the frames are never mixed.
    let off = cached.replace("shutter = [-0.25, 0.25]", "");
    assert_eq!(animated(dir.path(), &off).blur_scenes(2).unwrap().len(), 1);
}

/// The frame's bits, through the blurred entry point.
fn bits(scenes: &[Scene]) -> Vec<u32> {
    let f = fast(scenes);
    f.rgba.iter().flatten().chain(&f.hair_alpha).chain(&f.hair_depth).map(|v| v.to_bits()).collect()
}

#[test]
fn a_frame_in_which_nothing_moves_renders_bit_identically_with_and_without_a_shutter() {
    let dir = tempfile::tempdir().unwrap();
    write_hair(dir.path(), "strand.hsf", &[(line(Vec3::new(0.0, -1.0, -2.0), Vec3::new(0.3, 1.0, -2.0), 8), 0.02)]);
    let still = format!(
        "{}shutter = [-0.25, 0.25]\n\n[[light]]\ntype = \"directional\"\ndirection = [0.0, -1.0, -1.0]\nintensity = [1.0, 1.0, 1.0]\n\n[[hair]]\nfile = \"strand.hsf\"\n",
        camera(64, 32, 40.0)
    );
    let without = still.replace("shutter = [-0.25, 0.25]\n", "");
    let a = animated(dir.path(), &still);
    assert!(a.shutter().is_some());
    let blurred = a.blur_scenes(1).unwrap();
    assert_eq!(blurred.len(), 1, "a still renders once");
    assert_eq!(bits(&blurred), bits(&animated(dir.path(), &without).blur_scenes(1).unwrap()));
    // Animated, but held within this frame's shutter (a step key at frame 5).
    let held = format!(
        "[animation]\nstart = 1\nend = 9\n{still}animate.translate = {{ interpolation = \"step\", keys = [{{ frame = 1, value = [0.0, 0.0, 0.0] }}, {{ frame = 5, value = [0.5, 0.0, 0.0] }}] }}\n"
    );
    let h = animated(dir.path(), &held);
    assert_eq!(h.blur_scenes(3).unwrap().len(), 1, "nothing moves around frame 3");
    assert_eq!(h.blur_scenes(5).unwrap().len(), 8, "the step falls within frame 5's shutter");
    let h_off = animated(dir.path(), &held.replace("shutter = [-0.25, 0.25]\n", ""));
    assert_eq!(bits(&h.blur_scenes(3).unwrap()), bits(&h_off.blur_scenes(3).unwrap()));
    // A closed shutter is no blur either.
    let closed = animated(dir.path(), &held.replace("[-0.25, 0.25]", "[0.1, 0.1]"));
    assert!(closed.shutter().is_none() && closed.blur_scenes(5).unwrap().len() == 1);
    assert_eq!(bits(&closed.blur_scenes(5).unwrap()), bits(&h_off.blur_scenes(5).unwrap()));
}

#[test]
fn bad_shutters_are_errors_naming_their_line() {
    let dir = tempfile::tempdir().unwrap();
    let with = |extra: &str| format!("{}{extra}\n", camera(8, 8, 40.0));
    let e = animated_error(dir.path(), &with("shutter = [0.25, -0.25]"));
    assert!(e.contains("line 8") && e.contains("camera.shutter") && e.contains("before open"), "{e}");
    let e = animated_error(dir.path(), &with("shutter = [nan, 0.25]"));
    assert!(e.contains("line 8") && e.contains("finite"), "{e}");
    let e = animated_error(dir.path(), &with("shutter = [-inf, 0.25]"));
    assert!(e.contains("line 8") && e.contains("finite"), "{e}");
    let e = animated_error(dir.path(), &with("shutter = [0.0, 0.5]\ntime_samples = 0"));
    assert!(e.contains("line 9") && e.contains("camera.time_samples"), "{e}");
    let e = animated_error(dir.path(), &with("shutter = [0.0]"));
    assert!(e.contains("shutter"), "{e}");
}

#[test]
fn hairblend_render_blurs_an_animated_frame_as_the_library_does() {
    let dir = tempfile::tempdir().unwrap();
    let text = keyed_scene(dir.path(), "shutter = [-0.25, 0.25]");
    std::fs::write(dir.path().join("scene.toml"), &text).unwrap();
    let out = dir.path().join("f.{frame}.exr");
    let status = hairblend()
        .arg("render")
        .arg(dir.path().join("scene.toml"))
        .args(["--frames", "2", "-o"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    let image = hairblend::metrics::read_exr(&dir.path().join("f.2.exr")).unwrap();
    let alpha = image.hair_alpha.expect("hair.A");
    let want = fast(&animated(dir.path(), &text).blur_scenes(2).unwrap());
    let diff = alpha.iter().zip(&want.hair_alpha).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(diff < 2e-3, "the file's hair.A against the library's: {diff}");
    let f = Frame { hair_alpha: alpha, ..want };
    assert!(width_and_coverage(&f).0 >= 9.0, "the written frame is blurred: {:?}", width_and_coverage(&f));
}

#[test]
fn hairblend_render_reference_renders_the_blurred_frames_of_a_sequence() {
    let dir = tempfile::tempdir().unwrap();
    let text = keyed_scene(dir.path(), "shutter = [-0.25, 0.25]");
    let path = dir.path().join("scene.toml");
    std::fs::write(&path, &text).unwrap();
    let run = |extra: &[&str]| {
        let o = hairblend()
            .arg("render")
            .arg(&path)
            .args(["--frames", "2", "-o"])
            .arg(dir.path().join("out/f.{frame:04}.exr"))
            .arg("--png")
            .arg(dir.path().join("out/f.{frame:04}.png"))
            .arg("--log")
            .arg(dir.path().join("run.jsonl"))
            .args(["--threads", "2", "--quiet", "--resume"])
            .args(extra)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        assert!(o.status.success(), "{err}");
        let log = std::fs::read_to_string(dir.path().join("run.jsonl")).unwrap();
        let last: serde_json::Value = serde_json::from_str(log.lines().rev().nth(1).unwrap()).unwrap();
        (hairblend::metrics::read_exr(&dir.path().join("out/f.0002.exr")).unwrap(), last)
    };
    let flags = ["--reference", "--spp", "16"];
    let (img, line) = run(&flags);
    assert_eq!((line["status"].as_str(), line["reference"].as_bool()), (Some("rendered"), Some(true)), "{line}");
    assert!(dir.path().join("out/f.0002.png").is_file());
    // The library's blurred reference of frame 2, bit for bit.
    let shot = animated(dir.path(), &text);
    let want = reference(&shot.shutter_scenes(2, times_for(16)).unwrap(), 16);
    assert_eq!(img.rgba, want.rgba);
    assert_eq!(img.hair_alpha.as_deref(), Some(&want.hair_alpha[..]));
    // Blurred: the 11 px sweep, not the ~2 px strand.
    let (width, _) = width_and_coverage(&want);
    assert!(width > 9.0, "the reference blurs: {width} px");
    // Resumed with the same settings it is current; the fast path's frame is
    // another frame (the fingerprint folds the reference's settings in).
    let (_, line) = run(&flags);
    assert_eq!(line["status"].as_str(), Some("skipped"), "{line}");
    let (_, line) = run(&["--reference", "--spp", "4"]);
    assert_eq!(line["status"].as_str(), Some("rendered"), "other spp: {line}");
    let (fast, line) = run(&[]);
    assert_eq!((line["status"].as_str(), line.get("reference")), (Some("rendered"), None), "{line}");
    assert_ne!(fast.rgba, want.rgba);
}

#[test]
fn a_blurred_frame_plans_the_sums_of_its_sub_frames() {
    let dir = tempfile::tempdir().unwrap();
    let shot = animated(dir.path(), &keyed_scene(dir.path(), "shutter = [-0.25, 0.25]"));
    let scenes = shot.blur_scenes(2).unwrap();
    assert_eq!(scenes.len(), 8);
    let accumulator = |stats: &hairblend::render::RenderStats| {
        let plan = stats.plan.as_ref().expect("a plan");
        plan.items
            .iter()
            .filter(|i| i.kind == hairblend::memory::plan::Kind::BlurAccumulator)
            .map(|i| i.bytes)
            .sum::<u64>()
    };
    let settings = hairblend::render::RenderSettings::default();
    let cancel = hairblend::cancel::CancelToken::new();
    let mut sink = hairblend::image::sink::FrameAssembler::default();
    let blurred = render_blurred(&scenes, &settings, None, &mut sink, &cancel).unwrap();
    // 64 × 32 pixels of colour and alpha in f64 and two depths in f32.
    assert_eq!(accumulator(&blurred), 64 * 32 * 48);
    let mut sink = hairblend::image::sink::FrameAssembler::default();
    let still = render_blurred(&scenes[..1], &settings, None, &mut sink, &cancel).unwrap();
    assert_eq!(accumulator(&still), 0, "one scene renders straight into the sink");
    // Alive at the sub-frame's peak, whichever stage that is.
    let plan = blurred.plan.unwrap();
    let item = plan.items.iter().find(|i| i.kind == hairblend::memory::plan::Kind::BlurAccumulator).unwrap();
    assert!(item.stages.contains(plan.peak_stage), "{:?}", plan.peak_stage);
}
