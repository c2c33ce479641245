//! Sequences from the command line: frame ranges, farm splits, resume after a
//! kill, invalidation, failures.

use std::path::{Path, PathBuf};

use crate::common::sequence_logs::{assert_same_files, log_lines, statuses};
use crate::common::{files_in, hairblend};
use std::process::Stdio;

/// A 24-frame orbit of a tiny head of hair, with shadows at 128². The hair turns
/// between frames 12 and 16 (so shadows are rebuilt there and reused elsewhere)
/// and the key light dims in steps.
fn orbit_scene(size: u32) -> String {
    format!(
        r#"
ambient = [0.05, 0.05, 0.05]
background = [0.1, 0.1, 0.12]

[animation]
start = 1
end = 24
fps = 24

[camera]
target = [0.0, -0.03, 0.0]
fov_y_deg = 40.0
width = {size}
height = {size}

[camera.animate.origin]
interpolation = "smooth"
keys = [
  {{ frame = 1, value = [0.0, 0.05, 0.6] }},
  {{ frame = 7, value = [0.6, 0.05, 0.0] }},
  {{ frame = 13, value = [0.0, 0.05, -0.6] }},
  {{ frame = 19, value = [-0.6, 0.05, 0.0] }},
  {{ frame = 25, value = [0.0, 0.05, 0.6] }},
]

[[light]]
name = "key"
type = "spot"
position = [0.5, 0.8, 0.6]
direction = [-0.5, -0.8, -0.6]
cone_deg = 30.0
shadow = {{ resolution = 128 }}
[light.animate.intensity]
interpolation = "step"
keys = [{{ frame = 1, value = [3.0, 3.0, 3.0] }}, {{ frame = 10, value = [2.0, 2.0, 2.0] }}]

[[light]]
name = "sky"
type = "directional"
direction = [0.3, -1.0, -0.2]
intensity = [0.5, 0.5, 0.6]
shadow = {{ resolution = 128 }}

[[hair]]
generate = {{ preset = "tiny" }}
[hair.animate.rotate_axis_deg]
keys = [
  {{ frame = 12, value = [0.0, 1.0, 0.0, 0.0] }},
  {{ frame = 16, value = [0.0, 1.0, 0.0, 40.0] }},
]

[[object]]
name = "head"
type = "sphere"
radius = 0.09

[[object]]
name = "ground"
type = "plane"
point = [0.0, -0.3, 0.0]
size = 2.0
"#
    )
}

fn write_scene(dir: &Path, text: &str) -> PathBuf {
    let path = dir.join("scene.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn render(scene: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    hairblend()
        .arg("render")
        .arg(scene)
        .arg("-o")
        .arg(out.join("frame.{frame:04}.exr"))
        .args(["--threads", "2"])
        .args(extra)
        .output()
        .unwrap()
}

fn exr_names(frames: impl IntoIterator<Item = u32>) -> Vec<String> {
    frames.into_iter().map(|f| format!("frame.{f:04}.exr")).collect()
}

#[test]
fn a_sequence_split_into_three_ranges_equals_one_run_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path(), &orbit_scene(64));
    let (one, split) = (dir.path().join("one"), dir.path().join("split"));
    let log = dir.path().join("one.jsonl");
    let o = render(&scene, &one, &["--frames", "1-24", "--quiet", "--log", log.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(o.stdout.is_empty(), "--quiet prints nothing");
    for range in ["1-8", "9-16", "17-24"] {
        let o = render(&scene, &split, &["--frames", range, "--quiet"]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let names = exr_names(1..=24);
    assert_eq!(files_in(&one), names);
    assert_eq!(files_in(&split), names);
    assert_same_files(&one, &split, &names);
    // The single run reused shadow buffers where lights and hair held still
    // (frames 2–12 and 17–24), and rebuilt them while the hair turned.
    let lines = log_lines(&log);
    let reused: Vec<u64> = lines
        .iter()
        .filter(|l| l["reused"]["shadow_maps"].as_u64().unwrap_or(0) > 0)
        .map(|l| l["frame"].as_u64().unwrap())
        .collect();
    let want: Vec<u64> = (2..=12).chain(17..=24).collect();
    assert_eq!(reused, want);
    let summary = lines.last().unwrap();
    assert_eq!(summary["success"], true);
    assert_eq!(summary["rendered"], 24);
    // Frames carry their fingerprint; frames that differ have different ones.
    let fp: Vec<&str> = lines[..24].iter().map(|l| l["fingerprint"].as_str().unwrap()).collect();
    assert!(fp[0].starts_with("fnv1a64:") && fp[0] != fp[1]);
}

#[test]
fn a_killed_run_resumes_to_the_same_frames_and_leaves_no_temporaries() {
    let dir = tempfile::tempdir().unwrap();
    // Bigger frames than the other tests so that the kill lands mid-sequence.
    let scene = write_scene(dir.path(), &orbit_scene(192));
    let (whole, killed) = (dir.path().join("whole"), dir.path().join("killed"));
    let o = render(&scene, &whole, &["--frames", "1-24:2", "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let mut child = hairblend()
        .arg("render")
        .arg(&scene)
        .arg("-o")
        .arg(killed.join("frame.{frame:04}.exr"))
        .args(["--frames", "1-24:2", "--quiet", "--threads", "2"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Killed once the first frame is written, however long that takes.
    let first = killed.join("frame.0001.exr");
    crate::common::wait_for(&mut child, "the first frame", || first.exists());
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let done = files_in(&killed).iter().filter(|n| n.ends_with(".exr")).count();
    assert!((1..12).contains(&done), "killed after {done} of 12 frames");
    // A write cut short by the kill leaves a temporary like this one.
    std::fs::write(killed.join("frame.0023.exr.tmp-4242"), b"partial").unwrap();
    std::fs::write(killed.join("unrelated.tmp-1"), b"not ours").unwrap();

    let log = dir.path().join("resume.jsonl");
    let o = render(&scene, &killed, &["--frames", "1-24:2", "--resume", "--log", log.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("frame 1 (1/12): skipped"), "{stdout}");
    let mut names = exr_names((1..=24).step_by(2));
    assert_same_files(&whole, &killed, &names);
    names.push("unrelated.tmp-1".into());
    names.sort();
    assert_eq!(files_in(&killed), names, "no stray temporaries of ours");
    let s = statuses(&log_lines(&log));
    let skipped = s.iter().filter(|(_, st)| st == "skipped").count();
    assert_eq!(skipped, done, "every finished frame is skipped, the rest rendered");
}

#[test]
fn changing_the_scene_invalidates_exactly_the_frames_it_changes() {
    let dir = tempfile::tempdir().unwrap();
    let text = orbit_scene(48);
    let scene = write_scene(dir.path(), &text);
    let out = dir.path().join("out");
    let log = dir.path().join("log.jsonl");
    let args = ["--frames", "7-12", "--resume", "--quiet", "--log", log.to_str().unwrap()];
    assert!(render(&scene, &out, &args).status.success());
    let frames_with = |status: &str| -> Vec<u64> {
        let lines = log_lines(&log);
        let s = statuses(&lines);
        s[s.len() - 6..].iter().filter(|(_, st)| st == status).map(|(f, _)| *f).collect()
    };
    assert_eq!(frames_with("rendered"), [7, 8, 9, 10, 11, 12]);
    // Nothing changed: everything is current.
    assert!(render(&scene, &out, &args).status.success());
    assert_eq!(frames_with("skipped"), [7, 8, 9, 10, 11, 12]);
    // The key light's second step (frames 10 on) changes.
    write_scene(dir.path(), &text.replace("value = [2.0, 2.0, 2.0]", "value = [2.5, 2.0, 2.0]"));
    assert!(render(&scene, &out, &args).status.success());
    assert_eq!(frames_with("rendered"), [10, 11, 12]);
    assert_eq!(frames_with("skipped"), [7, 8, 9]);
    // An option that changes the file (half floats) changes every frame.
    let mut half = args.to_vec();
    half.push("--half");
    assert!(render(&scene, &out, &half).status.success());
    assert_eq!(frames_with("rendered"), [7, 8, 9, 10, 11, 12]);
    // A frame on disk that does not read back whole is rendered again.
    let f9 = out.join("frame.0009.exr");
    let bytes = std::fs::read(&f9).unwrap();
    std::fs::write(&f9, &bytes[..bytes.len() / 2]).unwrap();
    assert!(render(&scene, &out, &half).status.success());
    assert_eq!(frames_with("rendered"), [9]);
    assert_eq!(std::fs::read(&f9).unwrap(), bytes);
}

#[test]
fn a_still_scene_renders_the_same_image_at_every_frame() {
    let dir = tempfile::tempdir().unwrap();
    let text = orbit_scene(32);
    // Cut the animation out: camera origin static, no tracks.
    let start = text.find("[animation]").unwrap();
    let end = text.find("[camera]").unwrap();
    let mut still = format!("{}{}", &text[..start], &text[end..]);
    for table in ["[camera.animate.origin]", "[light.animate.intensity]", "[hair.animate.rotate_axis_deg]"] {
        let at = still.find(table).unwrap();
        let stop = still[at..].find("]\n\n").map(|i| at + i + 2).unwrap();
        still.replace_range(at..stop, "");
    }
    let still = still
        .replace("[camera]\n", "[camera]\norigin = [0.0, 0.05, 0.6]\n")
        .replace("cone_deg = 30.0\n", "cone_deg = 30.0\nintensity = [3.0, 3.0, 3.0]\n");
    let scene = write_scene(dir.path(), &still);
    let out = dir.path().join("out");
    let o = render(&scene, &out, &["--frames", "3-5"]);
    assert!(o.status.success(), "{}\n{still}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("frame 3 (1/3): rendered"), "one line per frame: {stdout}");
    let a = std::fs::read(out.join("frame.0003.exr")).unwrap();
    assert_eq!(a, std::fs::read(out.join("frame.0005.exr")).unwrap());
}

#[test]
fn a_failing_frame_is_reported_and_keep_going_renders_the_others() {
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("cache");
    std::fs::create_dir(&cache).unwrap();
    let bytes = crate::common::tiny_hair();
    for f in 1..=4 {
        std::fs::write(cache.join(format!("hair.{f:04}.hsf")), bytes).unwrap();
    }
    // Frame 3's cache exists but is not a segment file: only reading it can tell.
    std::fs::write(cache.join("hair.0003.hsf"), b"not hair").unwrap();
    let text = orbit_scene(24)
        .replace("end = 24", "end = 4")
        .replace("generate = { preset = \"tiny\" }", "file = \"cache/hair.{frame:04}.hsf\"");
    let scene = write_scene(dir.path(), &text);
    let out = dir.path().join("out");
    let log = dir.path().join("log.jsonl");
    let o = render(&scene, &out, &["--keep-going", "--log", log.to_str().unwrap()]);
    assert!(!o.status.success(), "a failed frame fails the run");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("frame 3") && err.contains("hair.0003.hsf"), "{err}");
    assert_eq!(files_in(&out), exr_names([1, 2, 4]));
    let lines = log_lines(&log);
    let summary = lines.last().unwrap();
    assert_eq!(summary["failed"][0]["frame"], 3);
    assert_eq!(summary["success"], false);
    // Without --keep-going the run stops at the failure.
    let out2 = dir.path().join("out2");
    let o = render(&scene, &out2, &[]);
    assert!(!o.status.success());
    assert_eq!(files_in(&out2), exr_names([1, 2]));
}

#[test]
fn bad_sequences_fail_before_any_frame_naming_the_line_or_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let text = orbit_scene(16);
    let cache_scene = text.replace("generate = { preset = \"tiny\" }", "file = \"cache/hair.{frame:04}.hsf\"");
    std::fs::create_dir(dir.path().join("cache")).unwrap();
    let bytes = crate::common::tiny_hair();
    for f in (1..=24).filter(|&f| f != 17) {
        std::fs::write(dir.path().join(format!("cache/hair.{f:04}.hsf")), bytes).unwrap();
    }
    let cases: Vec<(String, Vec<&str>, Vec<&str>)> = vec![
        (cache_scene, vec![], vec!["line 44", "hair[0].file", "frame 17", "hair.0017.hsf"]),
        (
            text.replace("{ frame = 13,", "{ frame = 3,"),
            vec![],
            vec!["line 21", "camera.animate.origin.keys[2]", "increasing frame order"],
        ),
        (
            text.replace("value = [0.6, 0.05, 0.0]", "value = [nan, 0.05, 0.0]"),
            vec![],
            vec!["line 20", "keys[1]", "finite"],
        ),
        (text.replace("end = 24", "end = 0"), vec![], vec!["line 5", "reversed"]),
        (text.clone(), vec!["--frames", "9-3"], vec!["reversed"]),
        (text.clone(), vec!["--frames", ""], vec!["frame range"]),
        (text.clone(), vec!["--frames", "20-30"], vec!["line 5", "frame 25", "1-24"]),
        (text.replace("interpolation = \"step\"", "interpolation = \"cubic\""), vec![], vec!["line 34", "cubic"]),
        (text.replace("[camera.animate.origin]", "[camera.animate.orign]"), vec![], vec!["orign"]),
    ];
    for (i, (scene_text, extra, wants)) in cases.into_iter().enumerate() {
        let case = dir.path().join(format!("case{i}"));
        std::fs::create_dir(&case).unwrap();
        let scene = dir.path().join(format!("case{i}.toml"));
        std::fs::write(&scene, &scene_text).unwrap();
        let o = render(&scene, &case, &extra);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "case {i} should fail");
        for w in wants {
            assert!(err.contains(w), "case {i}: {err:?} should name {w:?}");
        }
        assert!(files_in(&case).is_empty(), "case {i}: nothing rendered");
    }
    // One output name for many frames.
    let scene = write_scene(dir.path(), &text);
    let o = hairblend()
        .arg("render")
        .arg(&scene)
        .args(["--frames", "1-2", "-o"])
        .arg(dir.path().join("one.exr"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("{frame}"));
}
