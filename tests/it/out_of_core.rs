//! Bounded memory: the same bits whatever the threads, budget or spills; clean
//! failures; no half-written outputs.

use crate::common::{self, hairblend};

use hairblend::render::RenderSettings;
use std::path::Path;

fn render_file(dir: &Path, name: &str, extra: &[&str]) -> Vec<u8> {
    let out = dir.join(name);
    let o = hairblend()
        .args(["render", "--width", "160", "--height", "128", "-o"])
        .arg(&out)
        .arg("--tmp-dir")
        .arg(dir)
        .args(extra)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::read(out).unwrap()
}

#[test]
fn threads_budgets_and_spills_give_bit_identical_files() {
    let dir = tempfile::tempdir().unwrap();
    let reference = render_file(dir.path(), "a.exr", &["--threads", "2"]);
    for (name, args) in [
        ("b.exr", vec!["--threads", "1"]),
        ("c.exr", vec!["--threads", "3", "--tile-size", "16"]),
        ("d.exr", vec!["--threads", "2", "--mem-budget", "1MiB"]),
        ("e.exr", vec!["--threads", "3", "--mem-budget", "1MiB", "--tile-size", "64"]),
    ] {
        assert!(render_file(dir.path(), name, &args) == reference, "{name} ({args:?}) differs from the reference");
    }
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| !n.ends_with(".exr"))
        .collect();
    assert!(leftovers.is_empty(), "spill folders left behind: {leftovers:?}");
}

#[test]
fn a_tiny_budget_really_spills_and_a_large_one_does_not() {
    let mut scene = common::default_scene();
    scene.camera.width = 96;
    scene.camera.height = 96;
    let dir = tempfile::tempdir().unwrap();
    let small = RenderSettings { mem_budget: 1 << 20, tmp_dir: Some(dir.path().into()), ..Default::default() };
    let (a, sa) = common::render_with(&scene, &small);
    let (b, sb) = common::render_with(&scene, &RenderSettings { mem_budget: 1 << 30, ..small.clone() });
    assert!(sa.sort.runs_spilled > 5 && sa.sort.bytes_spilled > 1 << 20, "{:?}", sa.sort);
    assert_eq!(sb.sort.runs_spilled, 0);
    assert_eq!(sa.sort.records, sb.sort.records);
    assert!(a.rgba == b.rgba && a.hair_alpha == b.hair_alpha && a.hair_depth == b.hair_depth);
    assert!(sa.memory.peak_anonymous > 0 && sa.budget.unwrap().total == 1 << 20);
}

#[test]
fn a_failing_spill_is_a_clean_error_that_leaves_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.exr");
    let spills = dir.path().join("spills");
    std::fs::create_dir(&spills).unwrap();
    let o = hairblend()
        .args(["render", "--width", "96", "--height", "96", "--mem-budget", "1MiB", "--spill-limit", "2MiB"])
        // One tile row: a band cannot be cut smaller than it, so the limit is reached.
        .args(["--tile-size", "128", "-o"])
        .arg(&out)
        .arg("--tmp-dir")
        .arg(&spills)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("spill limit"), "{err}");
    assert_eq!(std::fs::read_dir(&spills).unwrap().count(), 0, "spill files removed");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "no output, no temporary output");

    // A spill folder that cannot be created: the error names it.
    let o = hairblend()
        .args(["render", "--width", "96", "--height", "96", "--mem-budget", "1MiB", "-o"])
        .arg(&out)
        .arg("--tmp-dir")
        .arg(dir.path().join("missing/deeper"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("missing/deeper"), "{err}");
    assert!(!out.exists());
}

/// SIGKILL while the render writes its EXR and spills: nothing under the final
/// name; then the next run into the same folders removes what the killed one left
/// (its temporary EXR and its spill folder, whose owner is dead and whose locks are
/// free), and only that.
#[test]
fn a_killed_render_leaves_no_file_under_the_final_name_and_the_next_run_cleans_its_litter() {
    let dir = tempfile::tempdir().unwrap();
    let spills = dir.path().join("spills");
    std::fs::create_dir(&spills).unwrap();
    let out = dir.path().join("killed.exr");
    let render = |out: &std::path::Path, size: &str| {
        let mut c = hairblend();
        c.args(["render", "--width", size, "--height", size, "--mem-budget", "1MiB", "-o"]).arg(out);
        c.arg("--tmp-dir").arg(&spills).stderr(std::process::Stdio::null());
        c
    };
    let mut child = render(&out, "1024").spawn().unwrap();
    let litter = || {
        let tmp = std::fs::read_dir(dir.path())
            .unwrap()
            .filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().contains(".tmp-"))
            .count();
        (tmp, std::fs::read_dir(&spills).unwrap().count())
    };
    // Wait until the render writes its temporary EXR while it holds spilled runs, then kill it.
    common::wait_for(&mut child, "a temporary EXR beside spilled runs", || {
        let (tmp, spilled) = litter();
        tmp > 0 && spilled > 0
    });
    child.kill().unwrap();
    let status = child.wait().unwrap();
    assert!(!status.success(), "the render was killed before it finished");
    assert!(!out.exists(), "no output under its final name");
    assert_eq!(litter(), (1, 1), "the killed run's temporary EXR and spill folder");
    // Another job's live temporary beside them stays.
    let alive = dir.path().join(format!("other.exr.tmp-{}", std::process::id()));
    std::fs::write(&alive, b"in progress").unwrap();
    assert!(render(&dir.path().join("next.exr"), "16").status().unwrap().success());
    assert_eq!(litter(), (1, 0), "only the live temporary is left");
    assert!(alive.exists());
}

#[test]
fn ctrl_c_stops_the_render_and_removes_spills_and_temporary_files() {
    let dir = tempfile::tempdir().unwrap();
    let spills = dir.path().join("spills");
    std::fs::create_dir(&spills).unwrap();
    let out = dir.path().join("x.exr");
    let mut child = hairblend()
        .args(["render", "--width", "1024", "--height", "1024", "--mem-budget", "1MiB", "-o"])
        .arg(&out)
        .arg("--tmp-dir")
        .arg(&spills)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    common::wait_for(&mut child, "a spill", || std::fs::read_dir(&spills).unwrap().count() > 0);
    common::signal(&child, rustix::process::Signal::INT);
    let o = child.wait_with_output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("interrupted"), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read_dir(&spills).unwrap().count(), 0, "spill folder removed");
    let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names, ["spills"], "no output and no temporary output");
}

/// Real data (harolongo, 158,100 segments): the same bits in memory with 1, 2 and
/// 3 threads and with a 1 MiB budget that forces the sort to spill (2 and 3 threads).
#[test]
fn real_data_renders_bit_identically_across_threads_and_spills() {
    let dir = tempfile::tempdir().unwrap();
    let scene = common::harolongo_scene(dir.path(), 128, 512);
    let base = RenderSettings { threads: Some(2), ..Default::default() };
    let (want, s0) = common::render_with(&scene, &base);
    assert_eq!(s0.sort.runs_spilled, 0, "the default budget holds it in memory");
    let spills = dir.path().join("spills");
    std::fs::create_dir(&spills).unwrap();
    for (name, settings) in [
        ("1 thread", RenderSettings { threads: Some(1), ..base.clone() }),
        ("3 threads", RenderSettings { threads: Some(3), ..base.clone() }),
        ("1 MiB", RenderSettings { mem_budget: 1 << 20, tmp_dir: Some(spills.clone()), ..base.clone() }),
        (
            "3 threads, 1 MiB",
            RenderSettings { threads: Some(3), mem_budget: 1 << 20, tmp_dir: Some(spills.clone()), ..base.clone() },
        ),
        (
            "16-pixel tiles, 1 MiB, 2 MiB of spill: bands",
            RenderSettings {
                tile_size: 16,
                mem_budget: 1 << 20,
                tmp_dir: Some(spills.clone()),
                spill_limit: Some(2 << 20),
                ..base.clone()
            },
        ),
        (
            "8-pixel tiles, 2 MiB, 768 KiB of spill (less than a run): bands that do not spill",
            RenderSettings {
                tile_size: 8,
                mem_budget: 2 << 20,
                tmp_dir: Some(spills.clone()),
                spill_limit: Some(768 << 10),
                ..base.clone()
            },
        ),
        (
            "3 threads, 16-pixel tiles, 1 MiB, 3 MiB of spill: bands",
            RenderSettings {
                threads: Some(3),
                tile_size: 16,
                mem_budget: 1 << 20,
                tmp_dir: Some(spills.clone()),
                spill_limit: Some(3 << 20),
                ..base.clone()
            },
        ),
    ] {
        let (got, stats) = common::render_with(&scene, &settings);
        match settings.spill_limit {
            // Bands that hold a sort buffer and the spill limit each, at most.
            Some(limit) => {
                assert!(stats.bands >= 2, "{name}: {} bands", stats.bands);
                assert!(stats.sort.bytes_spilled <= u64::from(stats.bands) * limit, "{name}: {:?}", stats.sort);
                if limit < 1 << 20 {
                    assert_eq!(stats.sort.runs_spilled, 0, "{name}: {:?}", stats.sort);
                }
            }
            None if settings.mem_budget == 1 << 20 => {
                assert_eq!(stats.bands, 1, "{name}: the disk holds the spill");
                assert!(stats.sort.runs_spilled > 0, "{name}: the small budget spills: {:?}", stats.sort);
            }
            None => assert_eq!(stats.bands, 1, "{name}"),
        }
        if settings.tile_size == base.tile_size {
            assert_eq!(stats.sort.records, s0.sort.records, "{name}");
        }
        assert!(got.rgba == want.rgba, "{name}: rgba differs");
        assert!(got.hair_alpha == want.hair_alpha, "{name}: hair_alpha differs");
        assert!(got.hair_depth == want.hair_depth, "{name}: hair_depth differs");
    }
    assert_eq!(std::fs::read_dir(&spills).unwrap().count(), 0, "spill files removed");
}
