//! The PNG preview's exposure and tone curve from the command line: they change
//! the PNG exactly as `hairblend::image::preview` says, and never a bit of the EXR.

use hairblend::image::preview::{Preview, Tone};
use std::path::{Path, PathBuf};

use crate::common::{files_in, hairblend};

/// A small head of hair under a key light bright enough that its highlights and
/// the lit sphere go well above 1, where clip and filmic part.
fn bright_scene(dir: &Path) -> PathBuf {
    let text = r#"
ambient = [0.05, 0.05, 0.05]
background = [0.1, 0.1, 0.12]
[camera]
origin = [0.0, 0.05, 0.6]
target = [0.0, -0.03, 0.0]
fov_y_deg = 40.0
width = 40
height = 32
[[light]]
name = "key"
type = "directional"
direction = [-0.4, -0.7, -0.6]
intensity = [6.0, 5.0, 4.0]
shadow = { resolution = 64 }
[[hair]]
generate = { preset = "tiny" }
[[object]]
name = "head"
type = "sphere"
radius = 0.09
"#;
    let path = dir.join("scene.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn render(scene: &Path, exr: &Path, png: Option<&Path>, extra: &[&str]) -> std::process::Output {
    let mut cmd = hairblend();
    cmd.arg("render").arg(scene).arg("-o").arg(exr).args(["--threads", "2"]);
    if let Some(png) = png {
        cmd.arg("--png").arg(png);
    }
    cmd.args(extra).output().unwrap()
}

/// The PNG's RGB bytes and its text chunks.
fn read_png(path: &Path) -> (Vec<u8>, Vec<(String, String)>) {
    let file = std::fs::File::open(path).unwrap();
    let mut reader = png::Decoder::new(std::io::BufReader::new(file)).read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb, "the preview is RGB, the frame over black");
    buf.truncate(info.buffer_size());
    let text = reader.info().uncompressed_latin1_text.iter().map(|c| (c.keyword.clone(), c.text.clone())).collect();
    (buf, text)
}

/// What the PNG must hold: every channel of the EXR's (premultiplied, linear)
/// colour through the preview.
fn expected_png(exr: &Path, preview: Preview) -> Vec<u8> {
    let plate = hairblend::image::read_plate(exr).unwrap().plate;
    plate.rgba.iter().flat_map(|p| [0, 1, 2].map(|c| preview.encode(p[c]))).collect()
}

#[test]
fn exposure_and_tone_change_the_png_exactly_and_never_the_exr() {
    let dir = tempfile::tempdir().unwrap();
    let scene = bright_scene(dir.path());
    let cases: [(&str, &[&str], Preview); 5] = [
        ("default", &[], Preview::default()),
        ("clip", &["--tone", "clip"], Preview::CLIP),
        ("clip_up", &["--tone", "clip", "--exposure", "1"], Preview::new(1.0, Tone::Clip).unwrap()),
        ("filmic_down", &["--exposure", "-2", "--tone", "filmic"], Preview::new(-2.0, Tone::Filmic).unwrap()),
        ("filmic_up", &["--exposure", "1.5"], Preview::new(1.5, Tone::Filmic).unwrap()),
    ];
    let mut exrs = Vec::new();
    let mut pngs = Vec::new();
    for (name, flags, preview) in cases {
        let (exr, png) = (dir.path().join(format!("{name}.exr")), dir.path().join(format!("{name}.png")));
        let o = render(&scene, &exr, Some(&png), flags);
        assert!(o.status.success(), "{name}: {}", String::from_utf8_lossy(&o.stderr));
        let (bytes, text) = read_png(&png);
        assert_eq!(bytes, expected_png(&exr, preview), "{name}: the PNG is the EXR through {preview:?}");
        assert!(text.contains(&("hairblend.preview".into(), preview.describe())), "{name}: {text:?}");
        exrs.push(std::fs::read(&exr).unwrap());
        pngs.push(bytes);
    }
    for (i, exr) in exrs.iter().enumerate() {
        assert!(exr == &exrs[0], "EXR {i} differs: exposure and tone touch only the PNG");
    }
    for i in 0..pngs.len() {
        for j in 0..i {
            assert_ne!(pngs[i], pngs[j], "PNGs {j} and {i} should differ");
        }
    }
    // The scene is bright: clip blows pixels out that filmic keeps below white.
    let plate = hairblend::image::read_plate(&dir.path().join("default.exr")).unwrap().plate;
    let hot = plate.rgba.iter().filter(|p| p[0] > 1.0 && p[0] < 6.0).count();
    assert!(hot > 10, "{hot} pixels between 1 and 6");
    let white = |bytes: &[u8]| bytes.iter().step_by(3).filter(|&&r| r == 255).count();
    assert!(white(&pngs[1]) >= hot, "clip: every red channel above 1 is 255");
    assert!(white(&pngs[0]) < white(&pngs[1]) / 4, "filmic: {} vs clip {}", white(&pngs[0]), white(&pngs[1]));
    // Two stops down is darker than the default everywhere, brighter nowhere.
    assert!(pngs[3].iter().zip(&pngs[0]).all(|(d, n)| d <= n));
}

#[test]
fn a_sequence_tones_its_pngs_and_resume_remakes_a_png_made_with_other_settings() {
    let dir = tempfile::tempdir().unwrap();
    let scene = bright_scene(dir.path());
    let out = dir.path().join("out");
    let (exr, png) = (out.join("f.{frame:04}.exr"), out.join("f.{frame:04}.png"));
    let log = dir.path().join("log.jsonl");
    let run = |flags: &[&str]| {
        let mut all = vec!["--frames", "1-2", "--resume", "--quiet", "--log", log.to_str().unwrap()];
        all.extend_from_slice(flags);
        let o = render(&scene, &exr, Some(&png), &all);
        assert!(o.status.success(), "{flags:?}: {}", String::from_utf8_lossy(&o.stderr));
        let text = std::fs::read_to_string(&log).unwrap();
        let last: Vec<serde_json::Value> =
            text.lines().rev().skip(1).take(2).map(|l| serde_json::from_str(l).unwrap()).collect();
        last.iter().map(|l| l["status"].as_str().unwrap().to_string()).collect::<Vec<_>>()
    };
    assert_eq!(run(&[]), ["rendered", "rendered"]);
    let exr1 = std::fs::read(out.join("f.0001.exr")).unwrap();
    let png1 = std::fs::read(out.join("f.0001.png")).unwrap();
    assert_eq!(run(&[]), ["skipped", "skipped"], "same settings: current");
    // Another exposure: the PNGs are stale (the EXRs' fingerprints cannot tell).
    assert_eq!(run(&["--exposure", "-1", "--tone", "clip"]), ["rendered", "rendered"]);
    assert_eq!(std::fs::read(out.join("f.0001.exr")).unwrap(), exr1, "the EXR is the same, bit for bit");
    assert_ne!(std::fs::read(out.join("f.0001.png")).unwrap(), png1);
    let want = expected_png(&out.join("f.0002.exr"), Preview::new(-1.0, Tone::Clip).unwrap());
    assert_eq!(read_png(&out.join("f.0002.png")).0, want);
    assert_eq!(run(&["--exposure", "-1", "--tone", "clip"]), ["skipped", "skipped"]);
}

#[test]
fn bad_preview_flags_are_refused_naming_the_flag_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let scene = bright_scene(dir.path());
    let out = dir.path().join("out");
    std::fs::create_dir(&out).unwrap();
    let (exr, png) = (out.join("x.exr"), out.join("x.png"));
    let cases: [(&[&str], bool, &[&str]); 7] = [
        (&["--exposure", "21"], true, &["--exposure 21", "-20 to 20"]),
        (&["--exposure", "-20.5"], true, &["--exposure -20.5", "-20 to 20"]),
        (&["--exposure", "nan"], true, &["--exposure NaN", "finite"]),
        (&["--exposure", "inf"], true, &["--exposure inf", "finite"]),
        (&["--exposure", "bright"], true, &["--exposure", "bright"]),
        (&["--tone", "aces"], true, &["--tone", "'aces'", "clip, filmic"]),
        (&["--exposure", "1"], false, &["--png"]),
    ];
    for (flags, with_png, wants) in cases {
        let o = render(&scene, &exr, with_png.then_some(png.as_path()), flags);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{flags:?} should fail");
        for w in wants {
            assert!(err.contains(w), "{flags:?}: {err:?} should name {w:?}");
        }
        assert!(files_in(&out).is_empty(), "{flags:?}: nothing written");
    }
    // The help gives the values and the defaults.
    let help = String::from_utf8(hairblend().args(["render", "--help"]).output().unwrap().stdout).unwrap();
    for w in ["--exposure <EV>", "--tone <clip|filmic>", "[default: 0]", "[default: filmic]", "-20 to 20"] {
        assert!(help.contains(w), "help should say {w:?}:\n{help}");
    }
}
