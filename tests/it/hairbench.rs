//! The `hairbench` command as a user runs it: compare and tradeoff.

use crate::common;

use common::*;
use glam::Vec3;
use std::process::Command;

fn hairbench() -> Command {
    Command::new(env!("CARGO_BIN_EXE_hairbench"))
}

/// A small lit, shadowed scene on disk.
fn scene_file(dir: &std::path::Path) -> std::path::PathBuf {
    let strands: Vec<_> = (0..30)
        .map(|i| {
            let z = -2.3 + 0.02 * i as f32;
            (line(Vec3::new(-0.5, 0.2, z), Vec3::new(0.5, 0.25, z), 6), 0.002)
        })
        .collect();
    write_hair(dir, "h.hsf", &strands);
    let text = format!(
        "{}[[light]]\ntype = \"directional\"\ndirection = [0.2, -1.0, -0.3]\nintensity = [1.0, 1.0, 1.0]\nshadow = {{ resolution = 128 }}\n[[hair]]\nfile = \"h.hsf\"\n[[object]]\ntype = \"sphere\"\ncenter = [0.0, -0.2, -2.0]\nradius = 0.3\n",
        camera(32, 32, 50.0)
    );
    let path = dir.join("s.toml");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn tradeoff_writes_its_table_plot_and_cache_and_compare_reads_exrs() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene_file(dir.path());
    let out = dir.path().join("out");
    let cache = dir.path().join("cache");
    let run = || {
        hairbench()
            .arg("tradeoff")
            .arg(&scene)
            .arg("-o")
            .arg(&out)
            .arg("--cache")
            .arg(&cache)
            .args(["--spp", "4", "--runs", "1", "--knobs", "technique,tile"])
            .output()
            .unwrap()
    };
    let first = run();
    let err = String::from_utf8_lossy(&first.stderr);
    assert!(first.status.success(), "{err}");
    assert!(err.contains("reference: rendering"), "{err}");
    let csv = std::fs::read_to_string(out.join("tradeoff.csv")).unwrap();
    // Header, the scene's own settings, buffer and opacity, four tile sizes.
    assert_eq!(csv.lines().count(), 1 + 1 + 2 + 4, "{csv}");
    assert!(csv.lines().nth(2).unwrap().starts_with("technique,buffer,"));
    assert!(csv.lines().nth(3).unwrap().starts_with("technique,opacity,"));
    let svg = std::fs::read_to_string(out.join("tradeoff.svg")).unwrap();
    assert_eq!(svg.matches("<circle").count(), 7);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("tradeoff.json")).unwrap()).unwrap();
    assert_eq!(json["rows"].as_array().unwrap().len(), 7);
    assert!(json["rows"].as_array().unwrap().iter().any(|r| r["pareto"] == true));
    // The second run finds both references in the cache.
    let second = run();
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(second.status.success() && err.matches("reference: cached").count() == 2, "{err}");

    // compare: a render against itself and against the reference.
    let s = hairblend::scene::load(&scene).unwrap();
    let (fast, _) = render(&s);
    let fast_path = dir.path().join("fast.exr");
    hairblend::image::sink::write_exr(&fast, &fast_path, Default::default(), &[]).unwrap();
    let (refr, _) =
        hairblend::reference::render(&s, &hairblend::reference::ReferenceSettings { spp: 4, ..Default::default() })
            .unwrap();
    let ref_path = dir.path().join("ref.exr");
    hairblend::image::sink::write_exr(&refr, &ref_path, Default::default(), &[]).unwrap();
    let same = hairbench().arg("compare").arg(&fast_path).arg(&fast_path).arg("--json").output().unwrap();
    assert!(same.status.success());
    let c: serde_json::Value = serde_json::from_slice(&same.stdout).unwrap();
    assert_eq!(c["rgb"]["rmse"], 0.0);
    assert_eq!(c["flip"], 0.0);
    let diff = hairbench().arg("compare").arg(&ref_path).arg(&fast_path).args(["--mask", "hair"]).output().unwrap();
    let text = String::from_utf8_lossy(&diff.stdout);
    assert!(diff.status.success() && text.contains("hair pixels") && text.contains("FLIP"), "{text}");
    // Errors name what is wrong, never panic.
    let bad = hairbench().arg("compare").arg(&ref_path).arg(dir.path().join("missing.exr")).output().unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("missing.exr"));
    let bad = hairbench().arg("tradeoff").arg(&scene).args(["--knobs", "nonsense"]).output().unwrap();
    assert!(!bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("unknown knob"));
}

#[test]
fn tradeoff_and_scale_check_their_folders_before_work_and_a_failed_run_leaves_none() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene_file(dir.path());
    let before = std::fs::read_dir(dir.path()).unwrap().count();
    // A file where a folder is wanted: refused naming it, before the reference.
    for (sub, flag) in [("tradeoff", "-o"), ("tradeoff", "--cache"), ("scale", "--dir")] {
        let mut c = hairbench();
        c.arg(sub);
        if sub == "tradeoff" {
            c.arg(&scene);
        }
        if flag == "--cache" {
            c.arg("-o").arg(dir.path().join("new/out"));
        }
        let o = c.arg(flag).arg(&scene).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(&format!("{flag} {}: is a file", scene.display())), "{err}");
        assert!(!err.contains("reference: rendering"), "refused before any work: {err}");
    }
    // Folders made for a run whose scene then fails are removed again.
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[camera]\nwidth = \"wide\"\n").unwrap();
    let (out, cache) = (dir.path().join("new/out"), dir.path().join("new/cache"));
    let o = hairbench().arg("tradeoff").arg(&bad).arg("-o").arg(&out).arg("--cache").arg(&cache).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("bad.toml"), "{err}");
    assert!(!dir.path().join("new").exists(), "no folder is left");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), before + 1, "only bad.toml was added");
    // The folders are made where the user names them (the run itself is the first test's).
    let o = hairbench()
        .arg("tradeoff")
        .arg(&scene)
        .arg("-o")
        .arg(&out)
        .arg("--cache")
        .arg(&cache)
        .args(["--spp", "1", "--runs", "1", "--knobs", "tile", "--width", "8", "--height", "8"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.join("tradeoff.csv").is_file() && cache.is_dir());
}
