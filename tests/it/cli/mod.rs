//! The `hairblend` command as a user runs it.

use std::process::Command;

mod farm;
mod memory;
mod parts;
mod preview;

use crate::common::data as hairblend_data;
use crate::common::{files_in, hairblend};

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
    for w in [
        "camera      given: origin (0.2800, 0.1000, 0.7200)",
        "hair        scalp",
        "30000 strands",
        "light       key: spot",
        "object      head",
        "bounds",
    ] {
        assert!(text.contains(w), "info lacks `{w}`: {text}");
    }
    assert!(!text.contains("DVec3") && !text.contains("Spot {"), "no Rust debug structures: {text}");
}

/// A small scene beside a tiny generated hair file of several chunks; returns the
/// scene's path and the hair file's (the hair is generated once per test binary).
fn small_hair_scene(dir: &std::path::Path) -> (std::path::PathBuf, std::path::PathBuf) {
    use hairblend::ingest::format::WriterOptions;
    use hairblend::ingest::hairgen::{self, HairParams};
    static TINY: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    let hair = crate::common::write_cached(&TINY, dir, "tiny.hsf", |path| {
        let params = HairParams::preset("tiny").unwrap();
        hairgen::write_file(&params, path, WriterOptions { chunk_points: 200, ..Default::default() }).unwrap();
    });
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
    let file = hairblend::ingest::format::SegmentFile::open(&hair).unwrap();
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
    let e = hairblend::render::render_frame(&scene, &settings).expect_err("refused").to_string();
    assert!(e.contains("minimum of 1 MiB"), "{e}");
}

#[test]
fn outputs_that_cannot_be_written_are_refused_before_the_render() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, _) = small_hair_scene(dir.path());
    let out = dir.path().join("x.exr");
    let (as_png, as_exr) = (dir.path().join("x.png"), dir.path().join("p.exr"));
    let missing = dir.path().join("missing");
    let later = missing.join("x.exr");
    let cases: [(&[&std::ffi::OsStr], &str); 6] = [
        (&[dir.path().as_os_str()], "is a folder"),
        (&[out.as_os_str(), "--stats".as_ref(), dir.path().as_os_str()], "--stats"),
        (&[out.as_os_str(), "--shadow-maps".as_ref(), scene.as_os_str()], "is a file"),
        // The extension of -o picks the format: only OpenEXR goes there.
        (&[as_png.as_os_str()], "must end in .exr, not .png: -o writes an OpenEXR; for a PNG preview add --png"),
        (&[out.as_os_str(), "--png".as_ref(), as_exr.as_os_str()], "--png"),
        // Refused by name before the missing folder of another output is made.
        (&[later.as_os_str(), "--png".as_ref(), as_exr.as_os_str()], "must end in .png"),
    ];
    for (args, what) in cases {
        let o = hairblend().arg("render").arg(&scene).arg("-o").args(args).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(what), "{args:?}: {err}");
        assert!(!out.exists() && !missing.exists() && !as_png.exists(), "{args:?} wrote before refusing");
    }
    assert_eq!(files_in(dir.path()).len(), 2, "no probe or temporary file is left: {:?}", files_in(dir.path()));
}

/// Runs `cmd` under a file size limit of `blocks` × 512 bytes, where writing past
/// it fails with an error (EFBIG) instead of killing the process (SIGXFSZ ignored).
fn with_file_size_limit(blocks: u32, cmd: &Command) -> std::process::Output {
    let mut sh = Command::new("sh");
    sh.arg("-c").arg(format!("trap '' XFSZ; ulimit -f {blocks}; exec \"$0\" \"$@\"")).arg(cmd.get_program());
    sh.args(cmd.get_args()).output().unwrap()
}

#[test]
fn outputs_go_into_folders_made_for_them_and_a_failed_render_leaves_neither_files_nor_folders() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, hair) = small_hair_scene(dir.path());
    let inputs = files_in(dir.path());
    let new = dir.path().join("new");
    let still_with = |stats: bool, args: &[&str]| {
        let mut c = hairblend();
        c.arg("render").arg(&scene).args(["--width", "1", "--height", "1", "--half", "--exr-compression", "none"]);
        c.arg("-o").arg(new.join("a/x.exr")).arg("--png").arg(new.join("b/x.png"));
        if stats {
            c.arg("--stats").arg(new.join("s.json"));
        }
        c.args(args);
        c
    };
    let still = |args: &[&str]| still_with(true, args);
    let o = still(&[]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(files_in(&new), ["a", "b", "s.json"]);
    assert_eq!((files_in(&new.join("a")), files_in(&new.join("b"))), (vec!["x.exr".into()], vec!["x.png".into()]));
    let sizes: Vec<u64> =
        ["a/x.exr", "b/x.png", "s.json"].map(|f| std::fs::metadata(new.join(f)).unwrap().len()).into();
    std::fs::remove_dir_all(&new).unwrap();

    // The stats fail while being written, after the EXR and the PNG were renamed
    // into place: those go again, and so do the folders made for them.
    assert!(sizes[0].max(sizes[1]) <= 1024 && sizes[2] > 1024, "the limit falls between: {sizes:?}");
    let o = with_file_size_limit(2, &still(&[]));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("s.json") && !err.contains(".tmp-"), "{err}");
    assert!(!new.exists(), "{:?}", files_in(&new));
    // The EXR fails while being written: the PNG streaming beside it goes too.
    let o = with_file_size_limit(1, &still_with(false, &[]));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("x.exr") && !err.contains(".tmp-"), "{err}");
    assert!(!new.exists(), "{:?}", files_in(&new));

    // A run that fails on its input after the folders were made: a bad scene, and a
    // corrupt chunk met while rendering.
    let o = still(&[]).arg("--width").arg("0").output().unwrap();
    assert!(!o.status.success() && !new.exists());
    let mut bytes = std::fs::read(&hair).unwrap();
    let n = bytes.len();
    bytes[n / 2] ^= 0x20;
    std::fs::write(&hair, &bytes).unwrap();
    let o = still(&["--no-skip"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("tiny.hsf"), "{err}");
    assert!(!new.exists(), "{:?}", files_in(&new));

    // A sequence makes its folder too, and removes it when its frames fail.
    let o = hairblend()
        .arg("render")
        .arg(&scene)
        .args(["--frames", "1-2", "--no-skip", "-o"])
        .arg(new.join("f.{frame}.exr"))
        .output()
        .unwrap();
    assert!(!o.status.success() && !new.exists(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(files_in(dir.path()), inputs);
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
    let (_, err) = run(&[
        "render".as_ref(),
        raw.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
        "--width".as_ref(),
        "64".as_ref(),
        "--height".as_ref(),
        "64".as_ref(),
    ]);
    for w in ["note: converted", "255 strands", "chose", "framed the hair", "three-point rig", "2. segments drawn"] {
        if w.starts_with("2.") {
            assert!(err.contains("segments drawn") && !err.contains(" 0 segments drawn"), "{err}");
        } else {
            assert!(err.contains(w), "stderr lacks `{w}`: {err}");
        }
    }
    assert_eq!(files_in(&cache).len(), 1, "one converted file");
    let (_, again) = run(&[
        "render".as_ref(),
        raw.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
        "--width".as_ref(),
        "64".as_ref(),
        "--height".as_ref(),
        "64".as_ref(),
    ]);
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
    assert!(
        !o.status.success() && err.contains("no hair lies in the camera's view") && err.contains("--strict"),
        "{err}"
    );
    assert!(!out.exists(), "nothing written");
    let o = render(false);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success() && err.contains("warning: no hair lies in the camera's view"), "{err}");
    assert!(out.exists());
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
        let map = hairblend::files::mmap::MappedFile::open(&path).unwrap();
        std::fs::OpenOptions::new().write(true).open(&path).unwrap().set_len(0).unwrap();
        let last = map.bytes()[map.bytes().len() - 1];
        println!("read {last} past the end");
        std::process::exit(0);
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("victim.hsf");
    std::fs::write(&path, vec![7u8; 3 << 16]).unwrap();
    // This test's name as the harness knows it: its module path without the crate's.
    let name = format!(
        "{}::a_file_truncated_under_its_map_is_an_error_naming_it_not_a_sigbus",
        module_path!().split_once("::").unwrap().1
    );
    let o = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", &name, "--nocapture"])
        .env(CHILD, &path)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    use std::os::unix::process::ExitStatusExt;
    assert_eq!((o.status.code(), o.status.signal()), (Some(1), None), "{err}");
    assert!(err.contains("victim.hsf: the file was truncated while it was being read"), "{err}");
}

/// Each option of `-h`'s Options and Arguments sections with its help text
/// (clap puts the text on the flag's line, or on the next lines when flags are long).
fn help_entries(help: &str) -> Vec<(String, String)> {
    let mut entries: Vec<(String, String)> = Vec::new();
    let mut in_list = false;
    for line in help.lines() {
        if line == "Options:" || line == "Arguments:" {
            in_list = true;
            continue;
        }
        if !line.starts_with(' ') {
            in_list = false;
            continue;
        }
        if !in_list {
            continue;
        }
        let body = line.trim_start();
        let indent = line.len() - body.len();
        if indent <= 6 && (body.starts_with('-') || body.starts_with('<') || body.starts_with('[')) {
            let (flag, text) = body.split_once("  ").unwrap_or((body, ""));
            entries.push((flag.trim().to_string(), text.trim().to_string()));
        } else if let Some(last) = entries.last_mut() {
            last.1 = format!("{} {}", last.1, body).trim().to_string();
        }
    }
    entries
}

#[test]
fn every_option_of_every_tool_says_what_it_is_its_values_and_its_default() {
    let tools: [(&str, &[&str]); 13] = [
        (env!("CARGO_BIN_EXE_hairblend"), &["render"]),
        (env!("CARGO_BIN_EXE_hairblend"), &["merge"]),
        (env!("CARGO_BIN_EXE_hairblend"), &["info"]),
        (env!("CARGO_BIN_EXE_hairconv"), &["convert"]),
        (env!("CARGO_BIN_EXE_hairconv"), &["info"]),
        (env!("CARGO_BIN_EXE_hairconv"), &["verify"]),
        (env!("CARGO_BIN_EXE_hairconv"), &["export"]),
        (env!("CARGO_BIN_EXE_hairgen"), &[]),
        (env!("CARGO_BIN_EXE_hairbench"), &["compare"]),
        (env!("CARGO_BIN_EXE_hairbench"), &["tradeoff"]),
        (env!("CARGO_BIN_EXE_hairbench"), &["throughput"]),
        (env!("CARGO_BIN_EXE_hairbench"), &["scale"]),
        (env!("CARGO_BIN_EXE_hairbench"), &[]),
    ];
    let mut all = std::collections::HashMap::new();
    for (bin, sub) in tools {
        let o = Command::new(bin).args(sub).arg("-h").output().unwrap();
        assert!(o.status.success());
        let name = format!("{} {}", std::path::Path::new(bin).file_name().unwrap().to_string_lossy(), sub.join(" "));
        let entries = help_entries(&String::from_utf8_lossy(&o.stdout));
        assert!(entries.len() >= 2, "{name}: {entries:?}");
        for (flag, text) in &entries {
            assert!(!text.is_empty(), "{name} {flag}: no help text");
            // An optional value says what it is when left out. Left alone: required
            // outputs and positional inputs.
            let optional_value =
                flag.starts_with("--") && flag.contains('<') || flag.contains(", --") && flag.contains('<');
            let exempt = ["--output"].iter().any(|e| flag.contains(e));
            if optional_value && !exempt {
                assert!(text.contains("[default: ") || text.contains("possible values"), "{name} {flag}: {text}");
            }
            all.insert(
                format!("{name} {}", flag.split([' ', ',']).find(|w| w.starts_with('-')).unwrap_or(flag)),
                text.clone(),
            );
        }
    }
    let has = |key: &str, want: &str| {
        let text = all.get(key).unwrap_or_else(|| panic!("no {key}: {:?}", all.keys().collect::<Vec<_>>()));
        assert!(text.contains(want), "{key}: `{want}` not in {text}");
    };
    has("hairgen  --style", "[possible values: straight, wavy, curly]");
    has("hairgen  --strands", "[default: the preset's]");
    has("hairgen  --seed", "[default: the preset's, 1991]");
    has("hairgen  --compress", "[default: raw]");
    has("hairgen  --chunk-points", "[default: 65536]");
    has("hairconv convert --compress", "[default: raw]");
    has("hairconv convert --chunk-points", "[default: 65536]");
    has("hairconv convert --strict", "nothing");
    has("hairconv export --format", "[possible values: mitsuba, hair, obj, usda]");
    has("hairblend render --height", "[default: the scene's]");
    has("hairblend render -o", ".exr");
    has("hairbench tradeoff --plot", "[possible values: rmse, rmse_hair, flip, flip_hair, shadow_rmse]");
}
