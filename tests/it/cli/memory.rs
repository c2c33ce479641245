//! What scene settings and flags would make a frame allocate is refused before any
//! work when it cannot fit `--mem-budget` plus the fixed allowance: exit 1, the file,
//! the line and the setting named with the bytes, and nothing written. Without the
//! check each of these would run for minutes and then abort allocating (exit 134).

use std::path::{Path, PathBuf};

use crate::common::{files_in, hairblend};

/// A light at `resolution` on a small generated head, as a scene file line by line.
fn light(name: &str, resolution: u32) -> String {
    format!(
        "[[light]]\nname = \"{name}\"\ntype = \"directional\"\ndirection = [-0.5, -1.0, -0.3]\nintensity = [0.01, 0.01, 0.01]\nshadow = {{ resolution = {resolution} }}\n"
    )
}

const TINY_HAIR: &str = "[[hair]]\nname = \"h\"\ngenerate = { preset = \"tiny\" }\n";

/// Renders `text` as a scene in a fresh folder with `args`; returns the folder,
/// the stderr, and whether it succeeded.
fn render(text: &str, args: &[&str]) -> (tempfile::TempDir, String, bool) {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("s.toml");
    std::fs::write(&scene, text).unwrap();
    let out = dir.path().join("out").join("x.exr");
    let o = hairblend().arg("render").arg(&scene).arg("-o").arg(&out).args(args).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!o.status.success() || o.status.code() == Some(0), "{err}");
    assert_ne!(o.status.code(), Some(134), "an allocation abort: {err}");
    (dir, err, o.status.success())
}

/// The error's head names the file and the amounts; nothing but the scene is left.
fn assert_refused(dir: &Path, err: &str, wants: &[&str]) {
    let scene: PathBuf = dir.join("s.toml");
    assert!(err.contains(&format!("{}: the scene's settings need", scene.display())), "{err}");
    assert!(err.contains("refused before any work"), "{err}");
    for w in wants {
        assert!(err.contains(w), "the error should name `{w}`: {err}");
    }
    assert_eq!(files_in(dir), ["s.toml"], "no output, temporary or folder is left");
}

#[test]
fn one_light_at_resolution_16384_is_refused_naming_its_line_and_bytes() {
    let (dir, err, ok) = render(&format!("{}{TINY_HAIR}", light("key", 16384)), &[]);
    assert!(!ok);
    // 16384² × (12 + 4 × 8) bytes kept, and 92 more a texel while the view is drawn.
    let wants =
        ["11.0 GiB  line 1: light `key`: shadow buffers (shadow.resolution = 16384, 4 opacity layers)", "23.1 GiB"];
    assert_refused(dir.path(), &err, &wants);
    assert!(err.contains("lower `shadow.resolution`"), "{err}");
}

#[test]
fn a_thousand_shadowed_lights_at_1024_are_refused_as_one_line_with_their_sum() {
    let lights: String = (0..1000).map(|i| light(&format!("l{i}"), 1024)).collect();
    let (dir, err, ok) = render(&format!("{lights}{TINY_HAIR}"), &["--mem-budget", "512MiB"]);
    assert!(!ok);
    // 1000 × 1024² × 44 bytes.
    let wants = [
        "more than the 2.5 GiB allowed (--mem-budget 512.0 MiB plus 2.0 GiB",
        "43.0 GiB  1000 items, the largest 44.0 MiB: line 1: light `l0`: shadow buffers (shadow.resolution = 1024",
        "use fewer shadowed lights",
    ];
    assert_refused(dir.path(), &err, &wants);
}

#[test]
fn generating_1e8_strands_into_memory_is_refused_before_a_strand_is_grown() {
    // A TOML float with no fraction is a count (`1e8` as a person means it).
    for strands in ["1e8", "100000000"] {
        let text = format!("{}[[hair]]\nname = \"scalp\"\ngenerate = {{ strands = {strands} }}\n", light("key", 64));
        let (dir, err, ok) = render(&text, &[]);
        assert!(!ok);
        // 1.6e9 points × 8 bytes and 1e8 strands × 16: 13.4 GiB.
        let wants = [
            "13.4 GiB  line 7: hair layer `scalp`: generated hair in memory (hair[0].generate: strands = 100000000 × points_per_strand = 16",
            "hairgen -o hair.hsf",
        ];
        assert_refused(dir.path(), &err, &wants);
    }
    let (_, err, ok) = render(&format!("{}[[hair]]\ngenerate = {{ strands = 2.5 }}\n", light("key", 64)), &[]);
    assert!(!ok && err.contains("hair[0].generate") && err.contains("whole number"), "{err}");
}

#[test]
fn an_image_too_large_for_memory_is_refused_naming_its_size_and_a_sequence_before_its_first_frame() {
    let text = format!("{}{TINY_HAIR}", light("key", 64));
    let (dir, err, ok) = render(&text, &["--width", "65536", "--height", "65536"]);
    assert!(!ok);
    // 65536² pixels × 20 bytes of plate.
    assert_refused(dir.path(), &err, &["80.0 GiB  plate (colour and depth) (65536×65536 pixels", "--width/--height"]);
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("s.toml");
    std::fs::write(&scene, &text).unwrap();
    let log = dir.path().join("run.jsonl");
    let o = hairblend()
        .arg("render")
        .arg(&scene)
        .args(["--frames", "1-3", "--width", "30000", "--height", "30000", "-o"])
        .arg(dir.path().join("f.{frame}.exr"))
        .arg("--log")
        .arg(&log)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    // A sequence's frames stream into their files like a still's, so the plate is the
    // largest item (no frame in memory, no copy for the writers).
    assert!(err.contains("the scene's settings need") && err.contains("16.8 GiB  plate"), "{err}");
    assert!(!err.contains("frame in memory"), "{err}");
    let left = files_in(dir.path());
    assert!(left.iter().all(|f| f == "s.toml" || f == "run.jsonl"), "no frame begun: {left:?}");
}

#[test]
fn info_shows_the_plan_and_stats_carry_it() {
    let o = hairblend().arg("info").output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success());
    assert!(
        text.contains("memory      the settings need") && text.contains("in the shadow pass, within the"),
        "{text}"
    );
    assert!(
        text.contains("line 15: light `key`: shadow buffers (shadow.resolution = 1024, 4 opacity layers)"),
        "{text}"
    );
    let dir = tempfile::tempdir().unwrap();
    // The default scene with the tiny preset's hair: the plan and the buffers it
    // sizes are the lights', whatever the hair.
    let default = hairblend::scene::file::DEFAULT_SCENE;
    let text = default.replace("generate = { preset = \"default\" }", "generate = { preset = \"tiny\" }");
    assert_ne!(text, default, "the default scene generates its hair");
    let scene = dir.path().join("scene.toml");
    std::fs::write(&scene, text).unwrap();
    let stats = dir.path().join("s.json");
    let o = hairblend()
        .arg("render")
        .arg(&scene)
        .args(["--width", "32", "--height", "24", "-o"])
        .arg(dir.path().join("x.exr"))
        .arg("--stats")
        .arg(&stats)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
    let plan = &json["plan"];
    assert_eq!(plan["peak_stage"], "shadows", "{plan}");
    let kept: u64 = plan["items"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|i| i["kind"] == "shadow_buffers")
        .map(|i| i["bytes"].as_u64().unwrap())
        .sum();
    assert_eq!(kept, json["shadow"]["bytes"].as_u64().unwrap(), "planned and built shadow buffers agree");
}
