//! The `hairblend` command as a user runs it.

use std::process::Command;

fn hairblend() -> Command {
    Command::new(env!("CARGO_BIN_EXE_hairblend"))
}

fn files_in(dir: &std::path::Path) -> Vec<String> {
    let mut names: Vec<String> =
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    names.sort();
    names
}

#[test]
fn renders_the_default_scene_with_preview_and_stats() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("frame.exr");
    let status = hairblend()
        .args(["render", "-o"])
        .arg(&out)
        .args(["--width", "96", "--height", "80", "--png"])
        .arg(dir.path().join("frame.png"))
        .arg("--stats")
        .arg(dir.path().join("stats.json"))
        .status()
        .unwrap();
    assert!(status.success());
    assert_eq!(files_in(dir.path()), ["frame.exr", "frame.png", "stats.json"], "no temporary files are left");
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("stats.json")).unwrap()).unwrap();
    assert!(stats["project"]["segments_drawn"].as_u64().unwrap() > 1000);
    assert_eq!(stats["width"], 96);

    use exr::prelude::{ReadChannels, ReadLayers, read};
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .all_layers()
        .all_attributes()
        .from_file(&out)
        .unwrap();
    let layer = &image.layer_data[0];
    let names: Vec<String> = layer.channel_data.list.iter().map(|c| c.name.to_string()).collect();
    assert_eq!(names, ["A", "B", "G", "R", "Z", "hair.A", "hair.Z"]);
    assert!(layer.attributes.world_to_camera.is_some() && layer.attributes.world_to_normalized_device.is_some());
    for c in &layer.channel_data.list {
        assert!(c.sample_data.values_as_f32().all(f32::is_finite), "channel {} is finite", c.name);
    }
}

#[test]
fn a_bad_scene_is_an_error_naming_line_and_key_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("s.toml");
    let out = dir.path().join("x.exr");
    let camera = "[camera]\norigin = [0, 0, 1]\ntarget = [0, 0, 0]\nfov_y_deg = 30\nwidth = 8\nheight = 8\n";
    for (text, wants) in [
        (
            format!("{camera}[[light]]\ntype = \"point\"\nposition = [0, 1, 0]\nintensity = [1, 1, 1]\ncolour = 3\n"),
            vec!["line 11", "colour"],
        ),
        (format!("{camera}[[object]]\ntype = \"sphere\"\nradius = \"big\"\n"), vec!["line 9", "radius"]),
        (format!("{camera}[[object]]\ntype = \"sphere\"\nradius = -1.0\n"), vec!["line 7", "object[0].radius"]),
        (format!("{camera}[[hair]]\nfile = \"missing.hsf\"\n"), vec!["missing.hsf"]),
    ] {
        std::fs::write(&scene, &text).unwrap();
        let o = hairblend().arg("render").arg(&scene).arg("-o").arg(&out).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{text}");
        for w in wants {
            assert!(err.contains(w), "error {err:?} should name {w:?}");
        }
        assert_eq!(files_in(dir.path()), ["s.toml"]);
    }
}

#[test]
fn info_describes_the_scene_without_rendering() {
    let o = hairblend().arg("info").output().unwrap();
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("hair scalp") && text.contains("30000 strands"), "{text}");
    assert!(text.contains("light key") && text.contains("object head"), "{text}");
}
