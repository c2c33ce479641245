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

/// The rows of `tradeoff.csv` as (knob, value, fields by column name).
fn csv_rows(csv: &str) -> Vec<(String, String, std::collections::HashMap<String, String>)> {
    let mut lines = csv.lines();
    let head: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let map = head.iter().cloned().zip(f.iter().map(|s| (*s).to_string())).collect();
            (f[0].to_string(), f[1].to_string(), map)
        })
        .collect()
}

fn tradeoff(dir: &std::path::Path, scene: &std::path::Path, knobs: &str, spp: u32) -> (String, String) {
    let o = hairbench()
        .arg("tradeoff")
        .arg(scene)
        .arg("-o")
        .arg(dir.join("out"))
        .arg("--cache")
        .arg(dir.join("cache"))
        .args(["--spp", &spp.to_string(), "--runs", "1", "--threads", "2", "--knobs", knobs])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{err}");
    (std::fs::read_to_string(dir.join("out/tradeoff.csv")).unwrap(), err)
}

#[test]
fn tradeoff_sweeps_multiple_scattering_on_physical_hair_and_time_samples_through_a_shutter() {
    let knobs = "multiple_scattering,time_samples";
    // A dense blond patch of physical fibres (about 3 deep), lit from the front.
    let dir = tempfile::tempdir().unwrap();
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut next = || {
        seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (seed >> 40) as f32 / (1u64 << 24) as f32
    };
    let strands: Vec<_> = (0..4000)
        .map(|_| {
            let (y, z) = (-0.25 + 0.5 * next(), -2.0 - 0.016 * next());
            (line(Vec3::new(-0.3, y, z), Vec3::new(0.3, y + 0.01, z), 7), 0.0002)
        })
        .collect();
    write_hair(dir.path(), "patch.hsf", &strands);
    let blond = dir.path().join("blond.toml");
    std::fs::write(
        &blond,
        format!(
            "ambient = [0.0, 0.0, 0.0]\nbackground = [0.0, 0.0, 0.0, 0.0]\n{}[[light]]\ntype = \"directional\"\ndirection = [0.2, -0.6, -1.0]\nintensity = [1.0, 1.0, 1.0]\n[[hair]]\nfile = \"patch.hsf\"\nmaterial = {{ model = \"physical\", melanin = 0.15 }}\n",
            camera(24, 24, 16.0)
        ),
    )
    .unwrap();
    let (csv, err) = tradeoff(dir.path(), &blond, knobs, 4);
    assert!(err.contains("knob `time_samples`: no rows") && err.contains("shutter"), "{err}");
    let rows = csv_rows(&csv);
    let labels: Vec<(&str, &str)> = rows.iter().map(|r| (r.0.as_str(), r.1.as_str())).collect();
    assert_eq!(labels, [("default", "scene"), ("multiple_scattering", "off"), ("multiple_scattering", "on")]);
    let lum = |i: usize| rows[i].2["lum_hair_pct"].parse::<f64>().unwrap();
    eprintln!("blond patch, hair luminance against the reference: off {:+.2} %, on {:+.2} %", lum(1), lum(2));
    assert_eq!(lum(0), lum(2), "the scene's own setting is the default, on");
    // Dual scattering brings back the light single scattering misses in blond hair
    // (measured −76.5 % off, +27.5 % on, against a 4-spp reference, with the back
    // term at full strength everywhere; now −76.5 % and −20.2 %).
    assert!(lum(2) > lum(1) + 10.0, "on is brighter: {} vs {}", lum(2), lum(1));

    // A vertical strand moving one unit (≈ 22 px) per frame, through the shutter
    // [0, 0.5] of frame 1: an 11 px sweep.
    let dir = tempfile::tempdir().unwrap();
    write_hair(dir.path(), "strand.hsf", &[(line(Vec3::new(0.0, -1.0, -2.0), Vec3::new(0.0, 1.0, -2.0), 8), 0.02)]);
    let moving = dir.path().join("moving.toml");
    std::fs::write(
        &moving,
        format!(
            "default_lights = false\nambient = [1.0, 1.0, 1.0]\nbackground = [0.0, 0.0, 0.0, 0.0]\n[animation]\nstart = 1\nend = 3\n{}shutter = [0.0, 0.5]\n[[hair]]\nfile = \"strand.hsf\"\nmaterial = {{ colour = [1.0, 1.0, 1.0], ka = 1.0 }}\nanimate.translate = {{ keys = [{{ frame = 1, value = [-1.0, 0.0, 0.0] }}, {{ frame = 3, value = [1.0, 0.0, 0.0] }}] }}\n",
            camera(64, 32, 40.0)
        ),
    )
    .unwrap();
    // 64 spp: the reference at 64 times, finer than any row.
    let (csv, err) = tradeoff(dir.path(), &moving, knobs, 64);
    assert!(err.contains("knob `multiple_scattering`: no rows") && err.contains("physical"), "{err}");
    assert!(err.contains("times in the shutter"), "the reference is blurred: {err}");
    let rows = csv_rows(&csv);
    let values: Vec<&str> = rows.iter().map(|r| r.1.as_str()).collect();
    assert_eq!(values, ["scene", "1", "2", "4", "8", "16"]);
    let rmse = |i: usize| rows[i].2["rmse"].parse::<f64>().unwrap();
    let all: Vec<f64> = (0..rows.len()).map(rmse).collect();
    eprintln!("moving strand, RMSE against the blurred reference: {all:?}");
    // One time sample is the unblurred strand, far from the blurred reference;
    // each doubling comes closer (measured 0.104, 0.071, 0.045, 0.027, 0.021), and
    // the default row is the scene's own 8.
    assert!((1..5).all(|i| rmse(i + 1) < rmse(i)), "{all:?}");
    assert!(rmse(1) > 4.0 * rmse(5), "{all:?}");
    assert_eq!(rmse(0), rmse(4), "the scene's time_samples are the default 8");
}
