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
    for w in ["camera      given: origin (0.2800, 0.1000, 0.7200)", "hair        scalp", "30000 strands", "light       key: spot", "object      head", "bounds"] {
        assert!(text.contains(w), "info lacks `{w}`: {text}");
    }
    assert!(!text.contains("DVec3") && !text.contains("Spot {"), "no Rust debug structures: {text}");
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
fn a_hair_file_that_cannot_be_read_names_the_scene_line() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("junk.bin"), b"not hair at all").unwrap();
    for (file, words) in [
        ("missing.hsf", vec!["scene.toml: line 8: `hair[0].file`", "missing.hsf"]),
        ("junk.bin", vec!["scene.toml: line 8: `hair[0].file`", "junk.bin", "cannot tell the hair format"]),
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

/// `hairblend render HAIR` with a raw format: converted once into the cache (the
/// folder `HAIRBLEND_CACHE_DIR` names), framed, lit by the default rig; the next
/// render reads the cache; a scene's `file =` takes the raw format the same way.
#[test]
fn a_raw_hair_file_renders_without_a_scene_through_the_cache() {
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("cache");
    let raw = dir.path().join("hair.tfx");
    std::fs::copy(hairblend_data("tressfx/ponytail_tail_v3.tfx"), &raw).unwrap();
    let run = |args: &[&std::ffi::OsStr]| {
        let o = hairblend().args(args).env("HAIRBLEND_CACHE_DIR", &cache).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(o.status.success(), "{args:?}: {err}");
        (String::from_utf8_lossy(&o.stdout).into_owned(), err)
    };
    let out = dir.path().join("x.exr");
    let (_, err) = run(&["render".as_ref(), raw.as_os_str(), "-o".as_ref(), out.as_os_str(), "--width".as_ref(), "64".as_ref(), "--height".as_ref(), "64".as_ref()]);
    for w in ["note: converted", "255 strands", "chose", "framed the hair", "three-point rig", "2. segments drawn"] {
        if w.starts_with("2.") {
            assert!(err.contains("segments drawn") && !err.contains(" 0 segments drawn"), "{err}");
        } else {
            assert!(err.contains(w), "stderr lacks `{w}`: {err}");
        }
    }
    assert_eq!(files_in(&cache).len(), 1, "one converted file");
    let (_, again) = run(&["render".as_ref(), raw.as_os_str(), "-o".as_ref(), out.as_os_str(), "--width".as_ref(), "64".as_ref(), "--height".as_ref(), "64".as_ref()]);
    assert!(!again.contains("converted") && again.contains("framed"), "read from the cache: {again}");
    let scene = dir.path().join("scene.toml");
    std::fs::write(&scene, "[camera]\nwidth = 64\nheight = 48\n[[hair]]\nfile = \"hair.tfx\"\n").unwrap();
    let (json, _) = run(&["info".as_ref(), scene.as_os_str(), "--json".as_ref()]);
    let info: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(info["camera"]["framed"], true);
    assert_eq!((info["camera"]["width"].as_u64(), info["camera"]["height"].as_u64()), (Some(64), Some(48)));
    assert_eq!(info["hair"][0]["strands"], 255);
    assert_eq!(info["lights"].as_array().unwrap().len(), 3);
    let b = &info["bounds"];
    assert!(b["diagonal"].as_f64().unwrap() > 10.0, "the ponytail's box, in its centimetres: {b}");
    let (text, _) = run(&["info".as_ref(), scene.as_os_str()]);
    for w in ["camera      framed", "bounds", "light       key: directional", "255 strands"] {
        assert!(text.contains(w), "info lacks `{w}`: {text}");
    }
    assert_eq!(files_in(&cache).len(), 1, "the scene's file = reads the same cache entry");
}

/// A camera that sees no hair warns; `--strict` makes that (and a hair layer
/// without strands) an error before anything is written.
#[test]
fn no_hair_in_view_warns_and_strict_refuses_with_nothing_written() {
    let dir = tempfile::tempdir().unwrap();
    let hair = dir.path().join("h.obj");
    std::fs::write(&hair, "v 0 0 0\nv 0 1 0\nv 0 2 0\nl 1 2 3\n").unwrap();
    let scene = dir.path().join("scene.toml");
    std::fs::write(
        &scene,
        "[camera]\norigin = [0, 1, 5]\ntarget = [0, 1, 10]\nwidth = 16\nheight = 16\n[[hair]]\nfile = \"h.obj\"\n",
    )
    .unwrap();
    let out = dir.path().join("x.exr");
    let render = |strict: bool| {
        let mut c = hairblend();
        c.arg("render").arg(&scene).arg("-o").arg(&out).env("HAIRBLEND_CACHE_DIR", dir.path().join("cache"));
        if strict {
            c.arg("--strict");
        }
        c.output().unwrap()
    };
    let o = render(true);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("no hair lies in the camera's view") && err.contains("--strict"), "{err}");
    assert!(!out.exists(), "nothing written");
    let o = render(false);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success() && err.contains("warning: no hair lies in the camera's view"), "{err}");
    assert!(out.exists());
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

/// A file truncated while it is mapped: the page past its new end faults, and the
/// guard turns the SIGBUS into an error naming the file and exit status 1. The
/// test runs itself as the child that maps, truncates and reads.
#[test]
fn a_file_truncated_under_its_map_is_an_error_naming_it_not_a_sigbus() {
    const CHILD: &str = "HAIRBLEND_TEST_TRUNCATE_CHILD";
    if let Some(path) = std::env::var_os(CHILD) {
        let path = std::path::PathBuf::from(path);
        let map = hairblend::mmap::MappedFile::open(&path).unwrap();
        std::fs::OpenOptions::new().write(true).open(&path).unwrap().set_len(0).unwrap();
        let last = map.bytes()[map.bytes().len() - 1];
        println!("read {last} past the end");
        std::process::exit(0);
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("victim.hsf");
    std::fs::write(&path, vec![7u8; 3 << 16]).unwrap();
    let o = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "a_file_truncated_under_its_map_is_an_error_naming_it_not_a_sigbus", "--nocapture"])
        .env(CHILD, &path)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    use std::os::unix::process::ExitStatusExt;
    assert_eq!((o.status.code(), o.status.signal()), (Some(1), None), "{err}");
    assert!(err.contains("victim.hsf: the file was truncated while it was being read"), "{err}");
}
