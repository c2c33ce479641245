//! The `hairconv` binary end to end: convert, info, verify, export, and its errors
//! (message naming the file and place, non-zero exit, no partial output).

use crate::common;

use common::data;
use common::files_in as names;
use hairblend::ingest::format::SegmentFile;
use std::path::Path;
use std::process::{Command, Output};

fn hairconv(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hairconv")).args(args).output().expect("hairconv runs")
}

fn text(o: &Output) -> (String, String) {
    (String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

/// Asserts a run failed with stderr containing every one of `words`.
fn assert_fails(o: &Output, words: &[&str]) {
    let (out, err) = text(o);
    assert!(!o.status.success(), "expected failure; stdout {out}");
    for w in words {
        assert!(err.contains(w), "stderr lacks `{w}`: {err}");
    }
}

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

#[test]
fn convert_prints_a_report_and_info_reads_it_back() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("h.hsf");
    let input = data("usc/harolongo.data");
    let o = hairconv(&["convert", p(&input), "-o", p(&out), "--compress", "zstd:5", "--chunk-points", "8000"]);
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stderr}");
    for want in [
        "strands          7905",
        "points           166005",
        "segments         158100",
        "dropped strands  0",
        "MB/s",
        "points/s",
    ] {
        assert!(stdout.contains(want), "report lacks `{want}`: {stdout}");
    }
    assert_eq!(names(dir.path()), ["h.hsf"]);

    let o = hairconv(&["info", p(&out), "--json"]);
    assert!(o.status.success());
    let info: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(info["strands"], 7905);
    assert_eq!(info["points"], 166005);
    assert_eq!(info["segments"], 158100);
    assert!(info["chunks"].as_u64().unwrap() >= 21, "8000-point chunks");
    assert!(info["compression_ratio"].as_f64().unwrap() > 1.0);
    let rel = info["worst_relative_error"].as_f64().unwrap();
    assert!(rel > 0.9 / 131070.0 && rel < 1.1 / 131070.0, "{rel}");
    // USC files carry no radius: one is chosen from the hair's scale and reported.
    // 7,905 strands are dense: the floor, a 10,000th of the box diagonal (≈ 40 µm
    // on this ≈ 43 cm head, in centimetres).
    assert!(stdout.contains("radius chosen    0.00"), "{stdout}");
    let h = SegmentFile::open(&out).unwrap().header().clone();
    let diagonal = (h.bounds.max - h.bounds.min).length();
    let r = info["radius_min"].as_f64().unwrap() as f32;
    assert!((r / diagonal - 1e-4).abs() < 1e-6, "{r} for a diagonal of {diagonal}");
    assert_eq!(info["radius_max"].as_f64().unwrap() as f32, r);

    let o = hairconv(&["info", p(&out)]);
    assert!(text(&o).0.contains("quantization error"));
    let o = hairconv(&["verify", p(&out)]);
    assert!(o.status.success(), "{}", text(&o).1);
}

#[test]
fn transform_flags_move_the_bounds() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m.hsf");
    let input = data("tressfx/Ratboy_mohawk_v4.tfx");
    let o = hairconv(&[
        "convert",
        p(&input),
        "-o",
        p(&out),
        "--scale",
        "100",
        "--rotate",
        "0,1,0,180",
        "--translate",
        "-1,2,3",
        "--radius",
        "0.01",
    ]);
    assert!(o.status.success(), "{}", text(&o).1);
    let h = SegmentFile::open(&out).unwrap().header().clone();
    // x → -100x - 1, y → 100y + 2, z → -100z + 3 (a half turn about y).
    let want_min = [-0.117 * 100.0 - 1.0, 0.214 * 100.0 + 2.0, -0.271 * 100.0 + 3.0];
    for (got, want) in h.bounds.min.to_array().iter().zip(want_min) {
        assert!((got - want).abs() < 0.06, "{got} vs {want}");
    }
    assert_eq!(h.max_radius, 0.01, "--radius is in output units, not scaled");
}

#[test]
fn a_flipped_payload_byte_fails_verify_naming_the_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("f.hsf");
    let input = data("tressfx/TestHair1_v3.tfx");
    assert!(hairconv(&["convert", p(&input), "-o", p(&out), "--chunk-points", "4000"]).status.success());
    let file = SegmentFile::open(&out).unwrap();
    let chunk = &file.chunks()[3];
    let at = chunk.offset as usize + chunk.stored_size as usize / 2;
    drop(file);
    let mut bytes = std::fs::read(&out).unwrap();
    bytes[at] ^= 0x10;
    std::fs::write(&out, &bytes).unwrap();
    assert_fails(&hairconv(&["verify", p(&out)]), &["f.hsf", "chunk 3", "checksum"]);
}

#[test]
fn export_writes_each_format_and_it_converts_back() {
    let dir = tempfile::tempdir().unwrap();
    let hsf = dir.path().join("s.hsf");
    let input = data("tressfx/sintel_hair_v4.tfx");
    assert!(hairconv(&["convert", p(&input), "-o", p(&hsf)]).status.success());
    for name in ["s.txt", "s.hair", "s.obj"] {
        let out = dir.path().join(name);
        let o = hairconv(&["export", p(&hsf), "-o", p(&out)]);
        assert!(o.status.success(), "{}", text(&o).1);
        let back = dir.path().join(format!("{name}.hsf"));
        let o = hairconv(&["convert", p(&out), "-o", p(&back)]);
        assert!(text(&o).0.contains("strands          228"), "{name}: {}", text(&o).1);
    }
    // The extension picks the format: an unknown one is refused, --format or not,
    // and --format must agree with it.
    let o = hairconv(&["export", p(&hsf), "-o", p(&dir.path().join("x.abc"))]);
    assert_fails(&o, &["x.abc", ".abc", ".obj"]);
    let o = hairconv(&["export", p(&hsf), "-o", p(&dir.path().join("x.abc")), "--format", "obj"]);
    assert_fails(&o, &["x.abc", ".abc"]);
    let o = hairconv(&["export", p(&hsf), "-o", p(&dir.path().join("x.txt")), "--format", "obj"]);
    assert_fails(&o, &["--format obj", "x.txt"]);
    let o = hairconv(&["export", p(&hsf), "-o", p(&dir.path().join("x.obj")), "--format", "obj"]);
    assert!(o.status.success(), "{}", text(&o).1);
    assert!(!dir.path().join("x.abc").exists() && !dir.path().join("x.txt").exists());
}

#[test]
fn errors_name_the_file_and_place_and_leave_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o.hsf");
    // A missing input.
    let missing = dir.path().join("nope.data");
    assert_fails(&hairconv(&["convert", p(&missing), "-o", p(&out)]), &["nope.data"]);
    // A truncated HAIR file: the error names the header field that does not fit.
    let cut = dir.path().join("cut.hair");
    let bytes = std::fs::read(data("cyhair/harolongo.hair")).unwrap();
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    assert_fails(&hairconv(&["convert", p(&cut), "-o", p(&out)]), &["cut.hair", "byte 8", "do not fit"]);
    // Garbage in the middle of a text file: the error names the line.
    let bad = dir.path().join("bad.tfx");
    let mut t = std::fs::read_to_string(data("tressfx_ascii/ruby_short_hair_16_guide.tfx")).unwrap();
    t = t.replacen("19.6351 80.6315 23.2766", "19.6351 eighty 23.2766", 1);
    std::fs::write(&bad, t).unwrap();
    assert_fails(&hairconv(&["convert", p(&bad), "-o", p(&out)]), &["bad.tfx", "line 13", "eighty"]);
    // A good input followed by a bad one: nothing is written.
    let good = data("tressfx/sintel_hair_v4.tfx");
    assert_fails(&hairconv(&["convert", p(&good), p(&bad), "-o", p(&out)]), &["bad.tfx"]);
    // Bad flags are refused before any work.
    assert_fails(&hairconv(&["convert", p(&good), "-o", p(&out), "--scale", "0"]), &["--scale"]);
    assert_fails(&hairconv(&["convert", p(&good), "-o", p(&out), "--translate", "1,2"]), &["--translate"]);
    assert_fails(&hairconv(&["convert", p(&good), "-o", p(&out), "--compress", "lz4"]), &["--compress"]);
    assert_fails(&hairconv(&["convert", p(&good), "-o", p(&out), "--format", "fbx"]), &["fbx"]);
    assert_fails(&hairconv(&["verify", p(&bad)]), &["bad.tfx", "magic"]);
    assert_eq!(names(dir.path()), ["bad.tfx", "cut.hair"], "no output, no temporary file");
}

/// Headers claiming billions of items must fail with a message, not by trying to
/// allocate for them: run under a 1 GiB address-space limit, where an allocation
/// sized by the claimed count (16 GiB or more) would abort the process.
#[test]
fn hostile_headers_fail_cleanly_under_a_memory_limit() {
    let dir = tempfile::tempdir().unwrap();
    let mut hair = b"HAIR".to_vec();
    for v in [u32::MAX, u32::MAX, 3, 0] {
        hair.extend(v.to_le_bytes());
    }
    hair.resize(1024, 0);
    let mut usc = i32::MAX.to_le_bytes().to_vec();
    usc.extend([0u8; 1020]);
    let mut usc2 = 1i32.to_le_bytes().to_vec();
    usc2.extend(i32::MAX.to_le_bytes());
    usc2.extend([0u8; 1016]);
    let mut tfx4 = 4.0f32.to_le_bytes().to_vec();
    for v in [u32::MAX, 32, 160] {
        tfx4.extend(v.to_le_bytes());
    }
    tfx4.resize(1024, 0);
    let ascii = "version 2.0\nnumStrands 4000000000\nstrand 0 numVerts 4000000000 texcoord 0 0\n1 2 3\n";
    let ascii2 = "version 2.0\nnumStrands 4000000000\nstrand 0 numVerts 4000000 texcoord 0 0\n1 2 3\n";
    let cases: [(&str, &[u8], &str); 6] = [
        ("a2.tfx", ascii2.as_bytes(), "line 4"),
        ("h.hair", &hair, "byte 4"),
        ("u.data", &usc, "byte 0"),
        ("u2.data", &usc2, "byte 4"),
        ("t.tfx", &tfx4, "byte 160"),
        ("a.tfx", ascii.as_bytes(), "line 3"),
    ];
    for (name, bytes, place) in cases {
        let input = dir.path().join(name);
        std::fs::write(&input, bytes).unwrap();
        let out = dir.path().join("o.hsf");
        let o = Command::new("sh")
            .arg("-c")
            .arg("ulimit -v 1048576 && exec \"$0\" \"$@\"")
            .arg(env!("CARGO_BIN_EXE_hairconv"))
            .args(["convert", p(&input), "-o", p(&out)])
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(1), "{name}: a clean error, not an abort: {}", text(&o).1);
        assert_fails(&o, &[name, place]);
        assert!(!out.exists());
    }
}

/// Writes frames of a little OBJ cache: frame `f` holds `f` strands of 3 points.
fn write_obj_frames(dir: &Path, frames: &[u32]) {
    for &f in frames {
        let mut text = String::new();
        for s in 0..f {
            for k in 0..3 {
                text += &format!("v {s} {k} {f}\n");
            }
            let first = 3 * s + 1;
            text += &format!("l {} {} {}\n", first, first + 1, first + 2);
        }
        std::fs::write(dir.join(format!("hair.{f:04}.obj")), text).unwrap();
    }
}

#[test]
fn a_sequence_converts_every_frame_with_the_same_pattern() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    let cache = dir.path().join("cache");
    std::fs::create_dir_all(&sim).unwrap();
    std::fs::create_dir_all(&cache).unwrap();
    write_obj_frames(&sim, &[1, 2, 3]);
    let input = format!("{}/hair.{{frame:04}}.obj", sim.display());
    let output = format!("{}/hair.{{frame:04}}.hsf", cache.display());
    let o = hairconv(&["convert", &input, "-o", &output, "--frames", "1-3"]);
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stderr}");
    assert!(stdout.contains("frame 2: ") && stdout.contains("frames           3"), "{stdout}");
    assert_eq!(names(&cache), ["hair.0001.hsf", "hair.0002.hsf", "hair.0003.hsf"]);
    for f in 1..=3u32 {
        let file = SegmentFile::open(&cache.join(format!("hair.{f:04}.hsf"))).unwrap();
        assert_eq!(file.header().strand_count, u64::from(f), "frame {f} has its own strands");
        assert!((file.header().bounds.max.z - f as f32).abs() < 1e-3);
    }

    // Without --frames the pattern converts every frame it finds.
    write_obj_frames(&sim, &[4]);
    let o = hairconv(&["convert", &input, "-o", &output]);
    assert!(o.status.success(), "{}", text(&o).1);
    assert_eq!(names(&cache).len(), 4);
    assert!(text(&o).0.contains("frames           4"));
}

#[test]
fn a_missing_frame_is_an_error_before_any_output() {
    let dir = tempfile::tempdir().unwrap();
    write_obj_frames(dir.path(), &[1, 2, 4]);
    let input = format!("{}/hair.{{frame:04}}.obj", dir.path().display());
    let output = format!("{}/out.{{frame}}.hsf", dir.path().display());
    let o = hairconv(&["convert", &input, "-o", &output, "--frames", "1-4"]);
    assert_fails(&o, &["frame 3", "hair.0003.obj"]);
    assert_eq!(names(dir.path()), ["hair.0001.obj", "hair.0002.obj", "hair.0004.obj"], "no output at all");
    // One output file for several frames, and an output pattern with nothing to expand.
    let one = dir.path().join("one.hsf");
    assert_fails(&hairconv(&["convert", &input, "-o", p(&one), "--frames", "1-2"]), &["one.hsf", "{frame}"]);
    let plain = dir.path().join("hair.0001.obj");
    assert_fails(&hairconv(&["convert", p(&plain), "-o", &output]), &["out.{frame}.hsf", "--frames"]);
    assert_fails(&hairconv(&["convert", &input, "-o", &output, "--frames", "4-1"]), &["--frames", "reversed"]);
    assert_eq!(names(dir.path()).len(), 3);
}

#[test]
fn usd_and_alembic_convert_by_detection_or_by_name() {
    let dir = tempfile::tempdir().unwrap();
    for (file, format, strands) in [
        ("usd/arnoldusd_test0189_houdini_hair_linear.usda", "usd", "strands          2484"),
        ("usd/tinyusdz_curves-blender-2.93.usdc", "usd", "strands          72"),
        ("alembic/cortex_curves.abc", "alembic", "strands          3"),
    ] {
        let input = data(file);
        let out = dir.path().join("x.hsf");
        for extra in [&[][..], &["--format", format][..]] {
            let o = hairconv(&[&["convert", p(&input), "-o", p(&out)][..], extra].concat());
            let (stdout, stderr) = text(&o);
            assert!(o.status.success() && stdout.contains(strands), "{file} {extra:?}: {stdout} {stderr}");
            if format == "usd" {
                assert!(stdout.contains("file units       1 m per unit"), "{stdout}");
            }
        }
        assert_eq!(SegmentFile::open(&out).unwrap().verify().unwrap().strands, strands[17..].parse::<u64>().unwrap());
    }
    // A USD file under another name is still USD (contents first), and a truncated one is an
    // error naming the file, with no output left behind.
    let renamed = dir.path().join("hair.bin");
    std::fs::copy(data("usd/tinyusdz_hair-blender-2.83.usdc"), &renamed).unwrap();
    assert!(hairconv(&["convert", p(&renamed), "-o", p(&dir.path().join("r.hsf"))]).status.success());
    let bytes = std::fs::read(data("usd/tinyusdz_hair-blender-2.83.usda")).unwrap();
    let cut = dir.path().join("cut.usda");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let out = dir.path().join("cut.hsf");
    assert_fails(&hairconv(&["convert", p(&cut), "-o", p(&out)]), &["cut.usda", "USD"]);
    let bytes = std::fs::read(data("alembic/cortex_curves.abc")).unwrap();
    let cut = dir.path().join("cut.abc");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    assert_fails(&hairconv(&["convert", p(&cut), "-o", p(&out)]), &["cut.abc", "byte"]);
    assert!(!out.exists());
}

#[test]
fn export_usda_and_convert_it_back() {
    let dir = tempfile::tempdir().unwrap();
    let hsf = dir.path().join("s.hsf");
    assert!(hairconv(&["convert", p(&data("tressfx/sintel_hair_v4.tfx")), "-o", p(&hsf)]).status.success());
    let usda = dir.path().join("s.usda");
    let o = hairconv(&["export", p(&hsf), "-o", p(&usda)]);
    assert!(o.status.success() && text(&o).0.contains("228 strands, 7296 points"), "{}", text(&o).1);
    let head = std::fs::read_to_string(&usda).unwrap();
    for want in [
        "#usda 1.0",
        "upAxis = \"Y\"",
        "def BasisCurves \"hair\"",
        "uniform token type = \"linear\"",
        "interpolation = \"vertex\"",
    ] {
        assert!(head.contains(want), "the usda lacks `{want}`");
    }
    let back = dir.path().join("back.hsf");
    let o = hairconv(&["convert", p(&usda), "-o", p(&back)]);
    assert!(
        text(&o).0.contains("strands          228") && text(&o).0.contains("points           7296"),
        "{}",
        text(&o).1
    );
    let o = hairconv(&["export", p(&hsf), "-o", p(&dir.path().join("s.usd")), "--format", "usda"]);
    assert!(o.status.success(), "{}", text(&o).1);
    assert!(std::fs::read_to_string(dir.path().join("s.usd")).unwrap().starts_with("#usda 1.0"), ".usd is USD text");
}

/// Pixar's USD (`pip install usd-core`) reads the exported usda back: the same curve
/// and point counts, vertex widths, Y up. Skipped, with the reason printed, where
/// python3 or its `pxr` module is absent.
#[test]
fn pixar_usd_reads_the_exported_usda() {
    match Command::new("python3").args(["-c", "import pxr"]).output() {
        Err(e) => {
            eprintln!("SKIPPED pixar_usd_reads_the_exported_usda: python3 cannot run ({e})");
            return;
        }
        Ok(o) if !o.status.success() => {
            eprintln!("SKIPPED pixar_usd_reads_the_exported_usda: python3 has no `pxr` (pip install usd-core)");
            return;
        }
        Ok(_) => {}
    }
    let dir = tempfile::tempdir().unwrap();
    let hsf = dir.path().join("h.hsf");
    assert!(hairconv(&["convert", p(&data("usc/harolongo.data")), "-o", p(&hsf)]).status.success());
    let usda = dir.path().join("h.usda");
    assert!(hairconv(&["export", p(&hsf), "-o", p(&usda)]).status.success());
    let script = "import sys\nfrom pxr import Usd, UsdGeom\n\
        s = Usd.Stage.Open(sys.argv[1])\n\
        c = UsdGeom.BasisCurves(s.GetPrimAtPath('/hair'))\n\
        n = c.GetCurveVertexCountsAttr().Get()\n\
        print(len(n), sum(n), len(c.GetPointsAttr().Get()), len(c.GetWidthsAttr().Get()),\n\
              c.GetWidthsInterpolation(), UsdGeom.GetStageUpAxis(s), c.GetTypeAttr().Get(),\n\
              round(c.GetWidthsAttr().Get()[0], 6), c.GetPointsAttr().Get()[0][1] != 0)\n";
    let o = Command::new("python3").args(["-c", script, p(&usda)]).output().unwrap();
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stderr}");
    assert_eq!(stdout.trim(), "7905 166005 166005 166005 vertex Y linear 0.007 True", "{stderr}");
}

#[test]
fn a_fifo_as_input_is_refused_instead_of_blocking() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("pipe.obj");
    assert!(Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let hsf_fifo = dir.path().join("pipe.hsf");
    assert!(Command::new("mkfifo").arg(&hsf_fifo).status().unwrap().success());
    let scene = dir.path().join("scene.toml");
    let camera = "[camera]\norigin = [0, 0, 1]\ntarget = [0, 0, 0]\nfov_y_deg = 30\nwidth = 8\nheight = 8\n";
    std::fs::write(&scene, format!("{camera}[[hair]]\nfile = \"pipe.hsf\"\n")).unwrap();
    let out = dir.path().join("out.hsf");
    // Each run must end by itself (a blocked open would hang): poll, then kill.
    let finish = |cmd: &mut Command| -> Output {
        let mut child = cmd.stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::piped()).spawn().unwrap();
        let start = std::time::Instant::now();
        while child.try_wait().unwrap().is_none() {
            if start.elapsed().as_secs() > 120 {
                let _ = child.kill();
                panic!("{cmd:?} blocked on the FIFO");
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        child.wait_with_output().unwrap()
    };
    let detect = ["convert", p(&fifo), "-o", p(&out)];
    assert_fails(&finish(Command::new(env!("CARGO_BIN_EXE_hairconv")).args(detect)), &["pipe.obj", "FIFO"]);
    let with_format = ["convert", p(&fifo), "--format", "obj", "-o", p(&out)];
    assert_fails(&finish(Command::new(env!("CARGO_BIN_EXE_hairconv")).args(with_format)), &["pipe.obj", "FIFO"]);
    assert_fails(&finish(Command::new(env!("CARGO_BIN_EXE_hairconv")).args(["info", p(&hsf_fifo)])), &["FIFO"]);
    let exr = dir.path().join("x.exr");
    let render = ["render", p(&scene), "-o", p(&exr)];
    assert_fails(&finish(Command::new(env!("CARGO_BIN_EXE_hairblend")).args(render)), &["pipe.hsf", "FIFO"]);
    assert_eq!(names(dir.path()), ["pipe.hsf", "pipe.obj", "scene.toml"], "nothing written");
}

#[test]
fn units_convert_to_metres_and_lengths_may_carry_their_unit() {
    let dir = tempfile::tempdir().unwrap();
    let input = data("usc/harolongo.data");
    let (cm, m) = (dir.path().join("cm.hsf"), dir.path().join("m.hsf"));
    let o = hairconv(&["convert", p(&input), "-o", p(&cm)]);
    assert!(o.status.success(), "{}", text(&o).1);
    let o = hairconv(&["convert", p(&input), "-o", p(&m), "--units", "cm"]);
    assert!(o.status.success(), "{}", text(&o).1);
    let (a, b) = (SegmentFile::open(&cm).unwrap().header().clone(), SegmentFile::open(&m).unwrap().header().clone());
    assert!((b.bounds.max - a.bounds.max * 0.01).length() < 1e-5, "centimetres became metres");
    assert!((b.max_radius / a.max_radius - 0.01).abs() < 1e-4, "the chosen radius is free of units");
    let o = hairconv(&["convert", p(&input), "-o", p(&m), "--units", "cm", "--radius", "40um"]);
    assert!(o.status.success(), "{}", text(&o).1);
    assert!((SegmentFile::open(&m).unwrap().header().max_radius - 4e-5).abs() < 1e-9);
    let o = hairconv(&["convert", p(&input), "-o", p(&dir.path().join("x.hsf")), "--radius", "40um"]);
    assert_fails(&o, &["--radius 40um", "--units"]);
    let o = hairconv(&["convert", p(&input), "-o", p(&dir.path().join("x.hsf")), "--units", "ft"]);
    assert_fails(&o, &["--units ft", "m, cm or mm"]);
    assert_eq!(names(dir.path()), ["cm.hsf", "m.hsf"]);
}

#[test]
fn a_negative_radius_is_our_error_not_an_unknown_flag() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o.hsf");
    let input = data("tressfx/TestHair1_v3.tfx");
    for flag in ["--radius", "--force-radius"] {
        let o = hairconv(&["convert", p(&input), "-o", p(&out), flag, "-1"]);
        assert_fails(&o, &[flag, "-1 must be finite and not negative"]);
    }
    assert!(names(dir.path()).is_empty(), "{:?}", names(dir.path()));
}

/// Every path under `dir`, relative, sorted: nothing may be left anywhere, not
/// even a temporary file or an empty folder.
fn tree(dir: &Path) -> Vec<String> {
    fn walk(root: &Path, at: &Path, out: &mut Vec<String>) {
        for e in std::fs::read_dir(at).unwrap() {
            let path = e.unwrap().path();
            out.push(path.strip_prefix(root).unwrap().to_string_lossy().into_owned());
            if path.is_dir() {
                walk(root, &path, out);
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, dir, &mut out);
    out.sort();
    out
}

#[test]
fn outputs_are_checked_before_work_made_where_missing_and_a_failed_run_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let input = data("tressfx/sintel_hair_v4.tfx");
    let hsf = dir.path().join("s.hsf");
    assert!(hairconv(&["convert", p(&input), "-o", p(&hsf), "--chunk-points", "2000"]).status.success());
    // -o a folder: refused naming it, before any work, for convert and export alike.
    let folder = dir.path().join("out");
    std::fs::create_dir(&folder).unwrap();
    for o in [hairconv(&["convert", p(&input), "-o", p(&folder)]), hairconv(&["export", p(&hsf), "-o", p(&folder)])] {
        assert_fails(&o, &[&format!("-o {}: is a folder", p(&folder))]);
        assert!(!text(&o).1.contains(".tmp-"), "the error names the user's path: {}", text(&o).1);
    }
    // The extension of -o picks the format: convert writes only .hsf.
    let obj = dir.path().join("x.obj");
    assert_fails(&hairconv(&["convert", p(&input), "-o", p(&obj)]), &["x.obj", "must end in .hsf", "hairconv export"]);
    assert_eq!(tree(dir.path()), ["out", "s.hsf"], "no temporary file in the folder or beside it");

    // A missing folder is made, as deep as named.
    let deep = dir.path().join("new/sub/s.hsf");
    assert!(hairconv(&["convert", p(&input), "-o", p(&deep)]).status.success());
    assert_eq!(SegmentFile::open(&deep).unwrap().header().strand_count, 228);
    let exported = dir.path().join("exp/s.obj");
    assert!(hairconv(&["export", p(&hsf), "-o", p(&exported)]).status.success());
    assert!(std::fs::read_to_string(&exported).unwrap().contains("\nl "));

    // A run that fails after its folder was made leaves neither the file nor the folder:
    // a truncated input, a good input followed by it, a corrupt chunk met by export.
    let cut = dir.path().join("cut.hair");
    let bytes = std::fs::read(data("cyhair/harolongo.hair")).unwrap();
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let gone = dir.path().join("gone/deeper/x.hsf");
    assert_fails(&hairconv(&["convert", p(&cut), "-o", p(&gone)]), &["cut.hair", "byte 8"]);
    assert_fails(&hairconv(&["convert", p(&input), p(&cut), "-o", p(&gone)]), &["cut.hair"]);
    let corrupt = dir.path().join("corrupt.hsf");
    let file = SegmentFile::open(&hsf).unwrap();
    let at = file.chunks()[2].offset as usize + file.chunks()[2].stored_size as usize / 2;
    drop(file);
    let mut bytes = std::fs::read(&hsf).unwrap();
    bytes[at] ^= 0x10;
    std::fs::write(&corrupt, &bytes).unwrap();
    let gone_obj = dir.path().join("gone/x.obj");
    assert_fails(&hairconv(&["export", p(&corrupt), "-o", p(&gone_obj)]), &["corrupt.hsf", "chunk 2", "checksum"]);
    std::fs::remove_file(&corrupt).unwrap();
    assert_eq!(
        tree(dir.path()),
        ["cut.hair", "exp", "exp/s.obj", "new", "new/sub", "new/sub/s.hsf", "out", "s.hsf"],
        "no `gone` folder, no temporary file"
    );
}

#[test]
fn the_readme_sequence_example_makes_its_cache_folder() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    std::fs::create_dir(&sim).unwrap();
    let frames: Vec<u32> = (1..=48).collect();
    write_obj_frames(&sim, &frames);
    // README, section hairconv, word for word; `cache/` does not exist.
    let readme =
        "hairconv convert 'sim/hair.{frame:04}.obj' -o 'cache/hair.{frame:04}.hsf' --frames 1-48 --radius 0.0035";
    assert!(std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap().contains(readme));
    let o = Command::new(env!("CARGO_BIN_EXE_hairconv"))
        .current_dir(dir.path())
        .args(["convert", "sim/hair.{frame:04}.obj", "-o", "cache/hair.{frame:04}.hsf", "--frames", "1-48"])
        .args(["--radius", "0.0035"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o).1);
    let cache = dir.path().join("cache");
    assert_eq!(names(&cache).len(), 48);
    assert_eq!(SegmentFile::open(&cache.join("hair.0048.hsf")).unwrap().header().strand_count, 48);

    // A sequence whose first frame fails leaves no folder; a later failure keeps
    // the finished frames whole (and names the frame and the file, never a temporary).
    let bad = dir.path().join("bad");
    std::fs::create_dir(&bad).unwrap();
    write_obj_frames(&bad, &[1, 2]);
    std::fs::write(bad.join("hair.0001.obj"), "v 0 0 0\nv 0 1 0\nl 1 9\n").unwrap();
    let input = format!("{}/hair.{{frame:04}}.obj", bad.display());
    let out = dir.path().join("cache2");
    let o = hairconv(&["convert", &input, "-o", &format!("{}/h.{{frame}}.hsf", out.display()), "--frames", "1-2"]);
    assert_fails(&o, &["frame 1", "hair.0001.obj", "line 3"]);
    assert!(!text(&o).1.contains(".tmp-"));
    assert!(!out.exists(), "the folder made for the run is gone with it");
    std::fs::write(bad.join("hair.0001.obj"), "v 0 0 0\nv 0 1 0\nl 1 2\n").unwrap();
    std::fs::write(bad.join("hair.0002.obj"), "v 0 0 0\nv 0 1 0\nl 1 9\n").unwrap();
    let o = hairconv(&["convert", &input, "-o", &format!("{}/h.{{frame}}.hsf", out.display()), "--frames", "1-2"]);
    assert_fails(&o, &["frame 2", "hair.0002.obj"]);
    assert_eq!(names(&out), ["h.1.hsf"]);
    // The pattern's extension is checked as a single output's is.
    let o = hairconv(&["convert", &input, "-o", &format!("{}/h.{{frame}}.obj", out.display()), "--frames", "1-2"]);
    assert_fails(&o, &["h.{frame}.obj", "must end in .hsf"]);
}

#[test]
fn empty_conversions_warn_and_strict_refuses_writing_nothing() {
    let dir = tempfile::tempdir().unwrap();
    // Mitsuba text: strands end at blank lines; a one-point strand is dropped.
    let none = dir.path().join("none.txt");
    std::fs::write(&none, "0 0 0\n\n1 1 1\n").unwrap();
    let some = dir.path().join("some.txt");
    std::fs::write(&some, "0 0 0\n0 1 0\n\n5 5 5\n").unwrap();
    let out = |name: &str| dir.path().join(name);

    let o = hairconv(&["convert", p(&none), "-o", p(&out("a.hsf"))]);
    assert!(o.status.success(), "without --strict the file is written");
    let err = text(&o).1;
    assert!(
        err.contains("warning") && err.contains("a.hsf: no strands written (all 2 had fewer than 2 points)"),
        "{err}"
    );
    let o = hairconv(&["convert", p(&some), "-o", p(&out("b.hsf"))]);
    assert!(o.status.success() && text(&o).1.contains("b.hsf: 1 of 2 strands dropped"), "{}", text(&o).1);
    assert_eq!(SegmentFile::open(&out("b.hsf")).unwrap().header().strand_count, 1);

    assert_fails(
        &hairconv(&["convert", p(&none), "-o", p(&out("new/c.hsf")), "--strict"]),
        &["c.hsf", "no strands written", "--strict"],
    );
    assert_fails(&hairconv(&["convert", p(&some), "-o", p(&out("d.hsf")), "--strict"]), &["1 of 2 strands dropped"]);
    let good = data("tressfx/sintel_hair_v4.tfx");
    let o = hairconv(&["convert", p(&good), "-o", p(&out("e.hsf")), "--strict"]);
    assert!(o.status.success() && !text(&o).1.contains("warning"), "{}", text(&o).1);

    // In a sequence, the frame is named; the frames before it stay.
    std::fs::copy(&some, out("f.1.txt")).unwrap();
    std::fs::copy(&none, out("f.2.txt")).unwrap();
    let input = format!("{}/f.{{frame}}.txt", dir.path().display());
    let output = format!("{}/seq/f.{{frame}}.hsf", dir.path().display());
    let o = hairconv(&["convert", &input, "-o", &output]);
    assert!(o.status.success() && text(&o).1.contains("f.2.hsf: no strands written"), "{}", text(&o).1);
    std::fs::remove_dir_all(out("seq")).unwrap();
    std::fs::write(out("f.1.txt"), "0 0 0\n0 1 0\n").unwrap();
    assert_fails(&hairconv(&["convert", &input, "-o", &output, "--strict"]), &["frame 2", "no strands written"]);
    assert_eq!(names(&out("seq")), ["f.1.hsf"]);
    assert_eq!(names(dir.path()), ["a.hsf", "b.hsf", "e.hsf", "f.1.txt", "f.2.txt", "none.txt", "seq", "some.txt"]);
}
