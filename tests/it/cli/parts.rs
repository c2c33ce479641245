//! One frame across many machines: `hairblend render --part I/N` and `--region`,
//! then `hairblend merge`, against the whole frame bit for bit; the README's Slurm
//! recipe run as written; and every bad input refused, naming its file, with
//! nothing written.

use std::path::{Path, PathBuf};

use crate::common::{files_in, hairblend};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// A small frame with everything a part must get right: hair in many chunks (so a
/// part leaves some unread), a head and a ground that the hair shadows, and a light
/// whose buffer is fitted to the visible hair. It reads `hair.hsf` ([`write_hair`]).
fn scene_text(width: u32, height: u32) -> String {
    format!(
        r#"
[camera]
origin = [0.05, 0.05, 0.5]
target = [0.0, -0.03, 0.0]
fov_y_deg = 40.0
width = {width}
height = {height}
[[light]]
name = "key"
type = "directional"
direction = [-0.4, -0.7, -0.6]
intensity = [2.0, 2.0, 2.0]
shadow = {{ resolution = 64 }}
[[hair]]
file = "hair.hsf"
[[object]]
name = "head"
type = "sphere"
radius = 0.09
[[object]]
name = "ground"
type = "plane"
point = [0.0, -0.2, 0.0]
size = 2.0
"#
    )
}

/// The tiny preset's 300 strands in chunks of 64 points: 30 chunks.
fn write_hair(dir: &Path) {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_hairgen"))
        .args(["--preset", "tiny", "--chunk-points", "64", "-o"])
        .arg(dir.join("hair.hsf"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn write_scene(dir: &Path) -> PathBuf {
    write_hair(dir);
    let path = dir.join("shot.toml");
    std::fs::write(&path, scene_text(96, 72)).unwrap();
    path
}

/// Runs `hairblend` with `args`; returns (success, stderr).
fn run(dir: &Path, args: &[&str]) -> (bool, String) {
    let o = hairblend().current_dir(dir).args(args).output().unwrap();
    (o.status.success(), String::from_utf8_lossy(&o.stderr).into_owned())
}

fn ok(dir: &Path, args: &[&str]) {
    let (success, err) = run(dir, args);
    assert!(success, "hairblend {args:?}: {err}");
}

/// Every channel of an EXR, by name, as bit patterns; the data window; the display window.
struct Pixels {
    channels: Vec<(String, Vec<u32>)>,
    data: (i32, i32, usize, usize),
    display: (usize, usize),
}

fn pixels(path: &Path) -> Pixels {
    use exr::prelude::{FlatSamples, ReadChannels, ReadLayers, read};
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .unwrap();
    let layer = &image.layer_data;
    let channels = layer
        .channel_data
        .list
        .iter()
        .map(|c| {
            let bits = match &c.sample_data {
                FlatSamples::F16(v) => v.iter().map(|h| u32::from(h.to_bits())).collect(),
                FlatSamples::F32(v) => v.iter().map(|f| f.to_bits()).collect(),
                FlatSamples::U32(v) => v.clone(),
            };
            (c.name.to_string(), bits)
        })
        .collect();
    let p = layer.attributes.layer_position;
    let d = image.attributes.display_window.size;
    Pixels { channels, data: (p.0, p.1, layer.size.0, layer.size.1), display: (d.0, d.1) }
}

/// Every channel of `part` equals the same pixels of `whole`, bit for bit.
fn assert_part_of(part: &Pixels, whole: &Pixels) {
    let (x0, y0, w, h) = part.data;
    let (ww, _) = whole.display;
    assert_eq!(part.display, whole.display, "the part's display window is the frame");
    assert_eq!(part.channels.len(), whole.channels.len());
    for ((name, p), (wname, full)) in part.channels.iter().zip(&whole.channels) {
        assert_eq!(name, wname);
        for y in 0..h {
            for x in 0..w {
                let at = (y0 as usize + y) * ww + x0 as usize + x;
                assert_eq!(p[y * w + x], full[at], "channel {name} at ({}, {})", x0 as usize + x, y0 as usize + y);
            }
        }
    }
}

fn assert_same_pixels(a: &Pixels, b: &Pixels) {
    assert_eq!((a.data, a.display), (b.data, b.display));
    for ((na, va), (nb, vb)) in a.channels.iter().zip(&b.channels) {
        assert_eq!(na, nb);
        let differ = va.iter().zip(vb).filter(|(x, y)| x != y).count();
        assert_eq!(differ, 0, "channel {na}: {differ} values differ");
    }
}

#[test]
fn three_parts_and_uneven_regions_merge_into_the_whole_frame_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_scene(d);
    ok(d, &["render", "shot.toml", "-o", "whole.exr", "--tile-size", "16"]);
    let whole = pixels(&d.join("whole.exr"));
    let alpha = &whole.channels.iter().find(|(n, _)| n == "hair.A").unwrap().1;
    assert!(alpha.iter().filter(|&&a| f32::from_bits(a) > 0.0).count() > 200, "the frame has hair to get right");

    // 72 lines in tiles of 16 make 5 rows: parts of 1, 2 and 2 rows (from 0, as Slurm counts).
    for i in 0..3 {
        let (part, out, stats) = (format!("{i}/3"), format!("p{i}.exr"), format!("p{i}.json"));
        ok(d, &["render", "shot.toml", "--part", &part, "-o", &out, "--tile-size", "16", "--stats", &stats]);
    }
    // The first and last parts leave chunks unread: the test holds that cull to its pixels.
    let stats = |i: u32| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(d.join(format!("p{i}.json"))).unwrap()).unwrap()
    };
    for i in [0, 2] {
        let s = stats(i);
        assert!(s["cull"]["outside_region"].as_u64().unwrap() >= 5, "part {i}: {}", s["cull"]);
        assert_eq!(s["project"]["chunks_skipped"], s["cull"]["outside_region"]);
    }
    let bands: Vec<_> = (0..3).map(|i| pixels(&d.join(format!("p{i}.exr")))).collect();
    assert_eq!(bands.iter().map(|p| p.data).collect::<Vec<_>>(), [(0, 0, 96, 16), (0, 16, 96, 32), (0, 48, 96, 24)]);
    for part in &bands {
        assert_part_of(part, &whole);
    }
    ok(d, &["merge", "p2.exr", "p0.exr", "p1.exr", "-o", "merged.exr"]);
    assert_same_pixels(&pixels(&d.join("merged.exr")), &whole);

    // Uneven regions that cut through tiles, rendered with another tile size and thread count.
    let regions = ["0,0,37,29", "37,0,96,29", "0,29,96,72"];
    for (i, r) in regions.iter().enumerate() {
        ok(d, &["render", "shot.toml", "--region", r, "-o", &format!("r{i}.exr"), "--threads", "1"]);
        assert_part_of(&pixels(&d.join(format!("r{i}.exr"))), &whole);
    }
    ok(d, &["merge", "r0.exr", "r1.exr", "r2.exr", "-o", "out/merged_regions.exr"]);
    assert_same_pixels(&pixels(&d.join("out/merged_regions.exr")), &whole);
    assert!(files_in(&d.join("out")) == ["merged_regions.exr"], "no temporary file is left");
}

/// A part's header holds three text attributes, which the `exr` crate keeps in a
/// randomly seeded map: the file's bytes must not depend on that map's order.
#[test]
fn a_part_renders_to_the_same_bytes_every_time() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_scene(d);
    let runs: Vec<Vec<u8>> = (0..4)
        .map(|i| {
            let out = format!("p{i}.exr");
            ok(d, &["render", "shot.toml", "--part", "1/3", "-o", &out, "--tile-size", "16"]);
            std::fs::read(d.join(out)).unwrap()
        })
        .collect();
    for (i, bytes) in runs.iter().enumerate().skip(1) {
        assert!(*bytes == runs[0], "run {i} wrote other bytes than run 0");
    }
}

#[test]
fn half_float_parts_merge_into_the_half_float_frame() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_scene(d);
    ok(d, &["render", "shot.toml", "-o", "whole.exr", "--half", "--exr-compression", "piz"]);
    for i in 0..2 {
        let (part, out) = (format!("{i}/2"), format!("p{i}.exr"));
        ok(d, &["render", "shot.toml", "--part", &part, "-o", &out, "--half", "--exr-compression", "piz"]);
    }
    ok(d, &["merge", "p0.exr", "p1.exr", "-o", "merged.exr"]);
    assert_same_pixels(&pixels(&d.join("merged.exr")), &pixels(&d.join("whole.exr")));
}

/// Runs a command that must fail: its error names `names`, and the folder holds
/// only what it held before.
fn refused(d: &Path, args: &[&str], names: &[&str]) {
    let before = files_in(d);
    let (success, err) = run(d, args);
    assert!(!success, "hairblend {args:?} should fail");
    for n in names {
        assert!(err.contains(n), "hairblend {args:?}: the error {err:?} should name {n:?}");
    }
    assert_eq!(files_in(d), before, "hairblend {args:?} wrote nothing");
}

#[test]
fn a_bad_region_or_part_is_refused_naming_the_output_and_nothing_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_scene(d);
    let render = |flag: &'static str, value: &'static str| ["render", "shot.toml", flag, value, "-o", "part.exr"];
    refused(d, &render("--region", "0,0,97,10"), &["part.exr", "outside the 96x72 image"]);
    refused(d, &render("--region", "10,0,10,10"), &["part.exr", "empty"]);
    refused(d, &render("--region", "1,2,3"), &["X0,Y0,X1,Y1"]);
    refused(d, &render("--part", "3/3"), &["part.exr", "I must be below N"]);
    refused(d, &render("--part", "0/0"), &["part.exr", "N must be at least 1"]);
    // 72 lines make 3 rows of the default 32-pixel tiles.
    refused(d, &render("--part", "0/4"), &["part.exr", "3 rows", "fewer than 4 parts"]);
    refused(d, &["render", "shot.toml", "--part", "0/2", "-o", "p.exr", "--png", "p.png"], &["--png"]);
    refused(d, &["render", "shot.toml", "--part", "0/2", "--region", "0,0,8,8", "-o", "p.exr"], &["--region"]);
    refused(d, &["render", "shot.toml", "--part", "0/2", "--frames", "1-2", "-o", "p.{frame}.exr"], &["--frames"]);
}

#[test]
fn merge_refuses_overlaps_gaps_other_frames_and_files_that_are_not_parts() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_scene(d);
    let other = d.join("other.toml");
    std::fs::write(&other, scene_text(96, 72).replace("radius = 0.09", "radius = 0.1")).unwrap();
    std::fs::write(d.join("wide.toml"), scene_text(100, 72)).unwrap();
    for (scene, region, out) in [
        ("shot.toml", "0,0,96,40", "top.exr"),
        ("shot.toml", "0,40,96,72", "bottom.exr"),
        ("shot.toml", "0,30,96,72", "lower.exr"),
        ("shot.toml", "0,40,50,72", "bottom_left.exr"),
        ("other.toml", "0,40,96,72", "other_bottom.exr"),
        ("wide.toml", "0,40,96,72", "wide_bottom.exr"),
    ] {
        ok(d, &["render", scene, "--region", region, "-o", out]);
    }
    ok(d, &["render", "shot.toml", "-o", "whole.exr"]);
    let mut truncated = std::fs::read(d.join("bottom.exr")).unwrap();
    truncated.truncate(truncated.len() / 2);
    std::fs::write(d.join("truncated.exr"), truncated).unwrap();
    std::fs::write(d.join("garbage.exr"), b"not an image at all").unwrap();

    let merge = |parts: &[&'static str]| {
        let mut args = vec!["merge"];
        args.extend_from_slice(parts);
        args.extend(["-o", "frame.exr"]);
        args
    };
    ok(d, &merge(&["top.exr", "bottom.exr"]));
    std::fs::remove_file(d.join("frame.exr")).unwrap();
    refused(d, &merge(&["top.exr", "lower.exr"]), &["top.exr", "lower.exr", "overlap", "0,30,96,40"]);
    refused(d, &merge(&["top.exr", "bottom_left.exr"]), &["uncovered", "1472 pixels", "x 50, y 40"]);
    refused(d, &merge(&["top.exr", "other_bottom.exr"]), &["other_bottom.exr", "another scene or other settings"]);
    refused(d, &merge(&["top.exr", "wide_bottom.exr"]), &["wide_bottom.exr", "100x72 frame", "96x72"]);
    refused(d, &merge(&["top.exr", "whole.exr"]), &["whole.exr", "not a part", "hairblend.part.fingerprint"]);
    refused(d, &merge(&["top.exr", "truncated.exr"]), &["truncated.exr"]);
    refused(d, &merge(&["top.exr", "garbage.exr"]), &["garbage.exr", "not a readable OpenEXR"]);
    refused(d, &merge(&["top.exr", "missing.exr"]), &["missing.exr"]);
    refused(d, &["merge", "top.exr", "bottom.exr", "-o", "frame.png"], &["frame.png", ".exr"]);
}

fn readme() -> String {
    std::fs::read_to_string(Path::new(ROOT).join("README.md")).unwrap()
}

#[test]
fn the_readmes_slurm_parts_recipe_renders_a_frame_that_matches_the_whole_one() {
    let script = std::fs::read_to_string(Path::new(ROOT).join("scripts/slurm_parts.sh")).unwrap();
    assert!(readme().contains(&format!("```bash\n{script}```")), "README shows scripts/slurm_parts.sh, unchanged");
    let directives: Vec<&str> = script.lines().filter_map(|l| l.strip_prefix("#SBATCH ")).collect();
    assert!(directives.contains(&"--array=0-7"), "{directives:?}");
    assert!(script.contains("PARTS=8"), "--array=0-7 is 8 parts, counted from 0");
    // The merge job of the README's submission, as its --wrap runs it.
    let text = readme();
    let submit =
        text.lines().find(|l| l.contains("--dependency=afterok") && l.contains("--wrap")).expect("a merge job");
    let merge_command = submit.split('\'').nth(1).expect("--wrap 'COMMAND'");
    assert!(text.contains("jid=$(sbatch --parsable scripts/slurm_parts.sh)"));

    let dir = tempfile::tempdir().unwrap();
    let shot = dir.path().join("shot");
    std::fs::create_dir_all(&shot).unwrap();
    // 8 parts need at least 8 rows of 32-pixel tiles: 256 lines.
    std::fs::write(shot.join("shot.toml"), scene_text(40, 256)).unwrap();
    write_hair(&shot);
    let bin = dir.path().join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    std::os::unix::fs::symlink(env!("CARGO_BIN_EXE_hairblend"), bin.join("hairblend")).unwrap();
    let path = format!("{}:{}", bin.display(), std::env::var("PATH").unwrap_or_default());
    for task in 0..8 {
        let o = std::process::Command::new("bash")
            .arg(Path::new(ROOT).join("scripts/slurm_parts.sh"))
            .current_dir(&shot)
            .env("PATH", &path)
            .env("SLURM_ARRAY_TASK_ID", task.to_string())
            .env("SLURM_CPUS_PER_TASK", "1")
            .output()
            .unwrap();
        assert!(o.status.success(), "task {task}: {}", String::from_utf8_lossy(&o.stderr));
    }
    assert_eq!(files_in(&shot.join("parts")).len(), 8);
    let o = std::process::Command::new("bash")
        .args(["-c", merge_command])
        .current_dir(&shot)
        .env("PATH", &path)
        .output()
        .unwrap();
    assert!(o.status.success(), "{merge_command}: {}", String::from_utf8_lossy(&o.stderr));
    ok(&shot, &["render", "shot.toml", "-o", "whole.exr"]);
    assert_same_pixels(&pixels(&shot.join("shot.exr")), &pixels(&shot.join("whole.exr")));
}
