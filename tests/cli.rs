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

/// A small scene beside a tiny generated hair file of several chunks; returns the
/// scene's path and the hair file's.
fn small_hair_scene(dir: &std::path::Path) -> (std::path::PathBuf, std::path::PathBuf) {
    use hairblend::format::WriterOptions;
    use hairblend::hairgen::{self, HairParams};
    let hair = dir.join("tiny.hsf");
    let params = HairParams::preset("tiny").unwrap();
    hairgen::write_file(&params, &hair, WriterOptions { chunk_points: 200, ..Default::default() }).unwrap();
    let scene = dir.join("scene.toml");
    let text = "[camera]\norigin = [0.28, 0.1, 0.72]\ntarget = [0.0, -0.06, 0.0]\nfov_y_deg = 38\nwidth = 48\nheight = 48\n\
        [[light]]\nname = \"key\"\ntype = \"directional\"\ndirection = [-0.5, -0.6, -0.6]\nintensity = [1, 1, 1]\n\
        shadow = { resolution = 64 }\n[[hair]]\nfile = \"tiny.hsf\"\n";
    std::fs::write(&scene, text).unwrap();
    (scene, hair)
}

#[test]
fn a_corrupt_chunk_fails_the_render_naming_it_and_writes_nothing_unless_no_verify() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, hair) = small_hair_scene(dir.path());
    let file = hairblend::format::SegmentFile::open(&hair).unwrap();
    assert!(file.chunks().len() >= 4);
    let chunk = &file.chunks()[3];
    // A byte of the quantized points: the structure still holds, the checksum does not.
    let at = chunk.offset as usize + 4 * chunk.strand_count as usize + 7;
    drop(file);
    let mut bytes = std::fs::read(&hair).unwrap();
    bytes[at] ^= 0x20;
    std::fs::write(&hair, &bytes).unwrap();
    let inputs = files_in(dir.path());

    let out = dir.path().join("frame.exr");
    let render = |extra: &[&str]| {
        hairblend()
            .arg("render")
            .arg(&scene)
            .arg("-o")
            .arg(&out)
            .arg("--png")
            .arg(dir.path().join("frame.png"))
            .args(["--no-skip"])
            .args(extra)
            .output()
            .unwrap()
    };
    let o = render(&[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("tiny.hsf") && err.contains("chunk 3") && err.contains("checksum"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(files_in(dir.path()), inputs, "no output and no temporary file");

    let o = render(&["--no-verify"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.is_file());
}

#[test]
fn a_memory_budget_below_the_minimum_is_an_error_saying_the_minimum() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, _) = small_hair_scene(dir.path());
    let out = dir.path().join("x.exr");
    let o =
        hairblend().arg("render").arg(&scene).arg("-o").arg(&out).args(["--mem-budget", "512KiB"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("--mem-budget") && err.contains("minimum of 1 MiB"), "{err}");
    assert!(!out.exists());
    let settings = hairblend::render::RenderSettings { mem_budget: 1000, ..Default::default() };
    let scene = hairblend::scene::load(&scene).unwrap();
    let e = hairblend::render::render(&scene, &settings).expect_err("refused").to_string();
    assert!(e.contains("minimum of 1 MiB"), "{e}");
}

#[test]
fn outputs_that_cannot_be_written_are_refused_before_the_render() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, _) = small_hair_scene(dir.path());
    let out = dir.path().join("x.exr");
    let missing = dir.path().join("missing");
    let (stats, png) = (missing.join("s.json"), missing.join("p.png"));
    let cases: [(&[&std::ffi::OsStr], &str); 4] = [
        (&[dir.path().as_os_str()], "is a folder"),
        (&[out.as_os_str(), "--stats".as_ref(), stats.as_os_str()], "does not exist"),
        (&[out.as_os_str(), "--png".as_ref(), png.as_os_str()], "does not exist"),
        (&[out.as_os_str(), "--shadow-maps".as_ref(), scene.as_os_str()], "is a file"),
    ];
    for (args, what) in cases {
        let o = hairblend().arg("render").arg(&scene).arg("-o").args(args).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(what), "{args:?}: {err}");
        assert!(!out.exists() && !missing.exists(), "{args:?} wrote before refusing");
    }
    assert_eq!(files_in(dir.path()).len(), 2, "no probe or temporary file is left: {:?}", files_in(dir.path()));
}

#[test]
fn a_hair_file_that_cannot_be_read_names_the_scene_line_and_a_raw_format_says_how_to_convert() {
    let dir = tempfile::tempdir().unwrap();
    let raw = dir.path().join("hair.tfx");
    std::fs::copy(hairblend_data("tressfx/TestHair1_v3.tfx"), &raw).unwrap();
    for (file, words) in [
        ("missing.hsf", vec!["scene.toml: line 8: `hair[0].file`", "missing.hsf"]),
        ("hair.tfx", vec!["scene.toml: line 8: `hair[0].file`", "wrong magic", "hairconv convert", "hair.hsf"]),
    ] {
        let scene = dir.path().join("scene.toml");
        let text = format!(
            "[camera]\norigin = [0, 0, 1]\ntarget = [0, 0, 0]\nfov_y_deg = 40\nwidth = 8\nheight = 8\n\n[[hair]]\nfile = \"{file}\"\n"
        );
        std::fs::write(&scene, text).unwrap();
        let o = hairblend().arg("render").arg(&scene).arg("-o").arg(dir.path().join("x.exr")).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{err}");
        for w in words {
            assert!(err.contains(w), "{file}: stderr lacks `{w}`: {err}");
        }
    }
}

fn hairblend_data(rel: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data").join(rel)
}

/// Runs a tool with stdout into a pipe whose reader is already closed.
fn into_closed_pipe(cmd: &mut Command) -> std::process::Output {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    cmd.stdout(writer).stderr(std::process::Stdio::piped()).stdin(std::process::Stdio::null());
    let o = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("panicked") && !err.contains("Broken pipe"), "{cmd:?}: {err}");
    use std::os::unix::process::ExitStatusExt;
    assert!(
        o.status.code() == Some(0) || o.status.code() == Some(141) || o.status.signal() == Some(13),
        "{cmd:?}: {:?} {err}",
        o.status
    );
    o
}

#[test]
fn every_tool_exits_quietly_into_a_closed_pipe() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, hair) = small_hair_scene(dir.path());
    let bin = |name: &str| {
        Command::new(match name {
            "hairconv" => env!("CARGO_BIN_EXE_hairconv"),
            "hairgen" => env!("CARGO_BIN_EXE_hairgen"),
            "hairbench" => env!("CARGO_BIN_EXE_hairbench"),
            _ => env!("CARGO_BIN_EXE_hairblend"),
        })
    };
    into_closed_pipe(bin("hairblend").arg("info").arg(&scene));
    into_closed_pipe(bin("hairconv").arg("info").arg(&hair));
    into_closed_pipe(bin("hairconv").args(["info", "--json"]).arg(&hair));
    into_closed_pipe(bin("hairconv").arg("verify").arg(&hair));
    let txt = dir.path().join("tiny.txt");
    into_closed_pipe(bin("hairconv").arg("export").arg(&hair).arg("-o").arg(&txt));
    let converted = dir.path().join("back.hsf");
    into_closed_pipe(bin("hairconv").arg("convert").arg(&txt).arg("-o").arg(&converted));
    assert!(converted.is_file(), "the work is done even though nobody reads the report");
    let generated = dir.path().join("gen.hsf");
    into_closed_pipe(bin("hairgen").args(["--preset", "tiny", "-o"]).arg(&generated));
    assert!(generated.is_file());
    let exr = dir.path().join("a.exr");
    assert!(bin("hairblend").arg("render").arg(&scene).arg("-o").arg(&exr).status().unwrap().success());
    into_closed_pipe(bin("hairbench").args(["compare", "--no-flip"]).arg(&exr).arg(&exr));
    let frames = dir.path().join("f{frame}.exr");
    into_closed_pipe(bin("hairblend").arg("render").arg(&scene).arg("-o").arg(&frames).args(["--frames", "1-2"]));
    assert!(dir.path().join("f2.exr").is_file());
}
