//! The generator through its public API, the segment file it writes, and the command.

use glam::Vec3;
use hairblend::ingest::format::{Codec, SegmentFile, WriterOptions};
use hairblend::ingest::hairgen::{self, GenError, HairParams, PAPER_SEGMENTS, PAPER_STRANDS, Style};
use std::process::Command;

use crate::common::files_in as names;

fn tiny() -> HairParams {
    HairParams::preset("tiny").unwrap()
}

fn small_window() -> WriterOptions {
    WriterOptions { chunk_points: 4096, window_points: 20_000, ..Default::default() }
}

#[test]
fn paper_preset_counts_match_the_paper() {
    let p = HairParams::preset("paper").unwrap();
    let (mut strands, mut segments) = (0u64, 0u64);
    let report = hairgen::generate::<()>(&p, &mut |pts, _, _| {
        strands += 1;
        segments += pts.len() as u64 - 1;
        Ok(())
    })
    .unwrap();
    assert_eq!((strands, segments), (101_608, 810_326));
    assert_eq!((report.strands, report.segments), (PAPER_STRANDS, PAPER_SEGMENTS));
    assert_eq!(p.head_radii, [0.1; 3]);
    assert_eq!(p.radius, 3.5e-5);
}

#[test]
fn paper_file_header_holds_the_counts() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("paper.hsf");
    let p = HairParams::preset("paper").unwrap();
    let summary = hairgen::write_file(&p, &path, WriterOptions::default()).unwrap();
    let file = SegmentFile::open(&path).unwrap();
    let h = file.header();
    assert_eq!((h.strand_count, h.segment_count, h.point_count), (101_608, 810_326, 101_608 + 810_326));
    assert_eq!((summary.strands, summary.segments), (101_608, 810_326));
    assert_eq!(summary.bytes, std::fs::metadata(&path).unwrap().len());
    assert!((h.min_radius - 3.5e-5).abs() < 1e-9 && (h.max_radius - 3.5e-5).abs() < 1e-9);
    file.verify().unwrap();
    // Nothing is left under a temporary name.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

#[test]
fn same_seed_gives_the_same_bytes_and_another_seed_other_bytes() {
    let p = HairParams { strands: 3000, ..HairParams::default() };
    let a = hairgen::write_memory(&p, "a.hsf", small_window()).unwrap();
    let b = hairgen::write_memory(&p, "b.hsf", small_window()).unwrap();
    assert_eq!(a, b);
    let c = hairgen::write_memory(&HairParams { seed: 7, ..p.clone() }, "c.hsf", small_window()).unwrap();
    assert_eq!(a.len(), c.len());
    assert_ne!(a, c);
}

#[test]
fn output_does_not_depend_on_the_thread_count() {
    // The writer encodes chunks in parallel; the generator is per strand. Neither may leak scheduling.
    let p = HairParams { strands: 2000, style: Style::Curly, ..HairParams::default() };
    let run = |threads| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| hairgen::write_memory(&p, "t.hsf", small_window()).unwrap())
    };
    assert_eq!(run(1), run(4));
}

#[test]
fn written_points_stay_outside_the_head_and_roots_on_the_cap() {
    let p = HairParams { colour: Some([0.3, 0.2, 0.1]), ..tiny() };
    let bytes =
        hairgen::write_memory(&p, "tiny.hsf", WriterOptions { codec: Codec::Zstd(3), ..small_window() }).unwrap();
    let file = SegmentFile::from_bytes(bytes, "tiny.hsf").unwrap();
    assert_eq!(file.header().strand_count, p.strands);
    let (c, r) = (Vec3::from(p.head_center), Vec3::from(p.head_radii));
    let (mut scratch, mut pts) = (Vec::new(), Vec::new());
    for k in 0..file.chunks().len() {
        let chunk = file.chunk(k, &mut scratch).unwrap();
        // Quantization moves a point by at most half a step of the chunk box.
        let tolerance = chunk.entry.bounds.extent().max_element() / 65535.0 / r.min_element();
        for s in chunk.strands() {
            chunk.strand_points(s, &mut pts);
            assert!(pts.iter().all(|q| q.is_finite() && ((*q - c) / r).length() >= 1.0 - 2.0 * tolerance));
            let root = ((pts[0] - c) / r).normalize();
            assert!(root.y.acos().to_degrees() <= p.scalp_max_polar_deg + 0.1);
            assert!((chunk.radius(s.first) - p.radius).abs() <= p.radius * 1e-4);
            assert!(chunk.colour(s.index).is_some());
        }
    }
}

#[test]
fn bad_parameters_are_refused_before_a_file_appears() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.hsf");
    let e = hairgen::write_file(&HairParams { points_per_strand: 1, ..tiny() }, &path, WriterOptions::default())
        .unwrap_err();
    assert!(e.to_string().contains("points_per_strand"), "{e}");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    let r = hairgen::generate::<()>(&HairParams { radius: f32::NAN, ..tiny() }, &mut |_, _, _| Ok(()));
    assert!(matches!(r, Err(GenError::Params(e)) if e.field == "radius"));
}

#[test]
fn memory_does_not_grow_with_the_strand_count() {
    // Two million strands into a sink that only counts. The generator hands every strand
    // over in the same two buffers, so it cannot be accumulating strands behind the sink.
    let p = HairParams { strands: 2_000_000, points_per_strand: 3, ..tiny() };
    let (mut count, mut buffers) = (0u64, None);
    hairgen::generate::<()>(&p, &mut |pts, radii, _| {
        let here = (pts.as_ptr() as usize, radii.as_ptr() as usize);
        assert_eq!(*buffers.get_or_insert(here), here);
        count += 1;
        Ok(())
    })
    .unwrap();
    assert_eq!(count, 2_000_000);
}

fn hairgen_cmd(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_hairgen")).args(args).output().unwrap()
}

#[test]
fn cli_writes_a_file_with_the_requested_counts() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cli.hsf");
    let o = out.to_str().unwrap();
    let run =
        hairgen_cmd(&["-o", o, "--preset", "tiny", "--strands", "123", "--points-per-strand", "5", "--seed", "3"]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(stdout.contains("123 strands") && stdout.contains("615 points") && stdout.contains("492 segments"));
    let h = SegmentFile::open(&out).unwrap().header().clone();
    assert_eq!((h.strand_count, h.point_count), (123, 615));
    let same = hairgen::write_memory(
        &HairParams { strands: 123, points_per_strand: 5, seed: 3, ..tiny() },
        "x.hsf",
        WriterOptions::default(),
    )
    .unwrap();
    assert_eq!(std::fs::read(&out).unwrap(), same, "the command writes what the library writes");
}

#[test]
fn cli_scales_the_paper_total_with_strands_and_compresses() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("paper.hsf");
    let args = ["-o", out.to_str().unwrap(), "--preset", "paper", "--strands", "1000", "--compress", "zstd:5"];
    let run = hairgen_cmd(&args);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let file = SegmentFile::open(&out).unwrap();
    // 810,326 / 101,608 segments per strand, rounded: 7,975 for 1,000 strands.
    assert_eq!((file.header().strand_count, file.header().segment_count), (1000, 7975));
    assert!(file.chunks().iter().any(|c| c.codec.name() == "zstd"));
}

#[test]
fn cli_rejects_bad_flags_with_a_nonzero_exit() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bad.hsf");
    let o = out.to_str().unwrap();
    let cases: [(&[&str], &str); 10] = [
        (&["--points-per-strand", "1"], "points-per-strand"),
        (
            &["--strands", "100000000000"],
            "points (a segment file of at least 11.2 TB), more than the limit of 68719476736",
        ),
        (&["--strands", "0"], "strands"),
        (&["--radius", "-1"], "radius"),
        (&["--gravity", "nan"], "gravity"),
        (&["--style", "frizzy"], "style"),
        (&["--head-radii", "0.1,0.1"], "head-radii"),
        (&["--compress", "lz4"], "compress"),
        (&["--preset", "bald"], "preset"),
        (&["--chunk-points", "1"], "chunk-points"),
    ];
    for (args, flag) in cases {
        let run = hairgen_cmd(&[&["-o", o], args].concat());
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(!run.status.success(), "{args:?} was accepted");
        assert!(stderr.contains(flag), "{args:?}: {stderr}");
    }
    assert!(!hairgen_cmd(&["--preset", "tiny"]).status.success(), "no output path");
    assert!(!hairgen_cmd(&["-o", o, "--points-per-strand", "4", "--segments-total", "9"]).status.success());
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "a refused run wrote nothing");
}

#[test]
fn sigterm_stops_hairgen_and_removes_its_temporary_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("big.hsf");
    // 20 million strands (160 million points): minutes of work, far more than the
    // test waits for. The temporary file grows once the first window is written.
    let mut child = Command::new(env!("CARGO_BIN_EXE_hairgen"))
        .args(["--preset", "paper", "--strands", "20000000", "-o"])
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let temporaries = || -> Vec<std::fs::DirEntry> {
        std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap())
            .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
            .collect()
    };
    let start = std::time::Instant::now();
    loop {
        let writing = temporaries().iter().any(|e| e.metadata().is_ok_and(|m| m.len() > 0));
        if writing {
            break;
        }
        assert!(child.try_wait().unwrap().is_none(), "hairgen ended before it was signalled");
        assert!(start.elapsed().as_secs() < 300, "hairgen wrote nothing in 300 s");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    // The shell's own `kill`, so the test needs no procps on the machine.
    let pid = child.id().to_string();
    assert!(Command::new("sh").args(["-c", &format!("kill -TERM {pid}")]).status().unwrap().success());
    let start = std::time::Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed().as_secs() > 300 {
            let _ = child.kill();
            panic!("hairgen did not stop within 300 s of SIGTERM");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("interrupted") && !err.contains("panicked"), "{err}");
    assert!(temporaries().is_empty(), "no temporary file is left");
    assert!(!out.exists(), "no output under the final name");
}

#[test]
fn hairgen_refuses_strands_whose_file_cannot_fit_the_free_disk() {
    let dir = tempfile::tempdir().unwrap();
    let fs = rustix::fs::statvfs(dir.path()).unwrap();
    let free = fs.f_bavail * fs.f_frsize;
    // 6 points a strand take at least 40 bytes; ask for 10 % more than fits.
    let strands = free / 40 + free / 400 + 1;
    if strands * 6 > hairgen::MAX_POINTS {
        eprintln!("skipped: {free} bytes free is more than the point limit can fill");
        return;
    }
    let out = dir.path().join("huge.hsf");
    let n = strands.to_string();
    let start = std::time::Instant::now();
    let run = hairgen_cmd(&["-o", out.to_str().unwrap(), "--strands", &n, "--points-per-strand", "6"]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success() && err.contains("GB are free"), "{err}");
    // The message names the counts that size the file, and what to change.
    assert!(err.contains(&format!("{n} strands of {} points in all need at least", strands * 6)), "{err}");
    assert!(err.contains("fewer --strands"), "{err}");
    assert!(start.elapsed().as_secs() < 60, "refused before any work");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "nothing written");
}

#[test]
fn cli_checks_its_output_before_work_and_a_failed_run_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().join("out");
    std::fs::create_dir(&folder).unwrap();
    let path = |p: &std::path::Path| p.to_str().unwrap().to_string();
    // -o a folder: refused naming it, before the strands are grown.
    let run = hairgen_cmd(&["--preset", "tiny", "-o", &path(&folder)]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success() && err.contains(&format!("-o {}: is a folder", path(&folder))), "{err}");
    assert!(!err.contains(".tmp-"), "{err}");
    assert!(names(&folder).is_empty() && names(dir.path()) == ["out"], "no temporary file in it or beside it");
    // Another format's extension is refused, naming it.
    let obj = dir.path().join("h.obj");
    let run = hairgen_cmd(&["--preset", "tiny", "-o", &path(&obj)]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success() && err.contains("h.obj") && err.contains("must end in .hsf"), "{err}");
    assert!(!obj.exists());
    // A missing folder is made.
    let deep = dir.path().join("new/sub/h.hsf");
    let run = hairgen_cmd(&["--preset", "tiny", "-o", &path(&deep)]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    assert_eq!(SegmentFile::open(&deep).unwrap().header().strand_count, 300);
    // A run that fails while writing (a 1 KiB file size limit; the file is ~19 KB)
    // after its folder was made leaves neither the file nor the folder.
    let gone = dir.path().join("gone/deeper/h.hsf");
    let run = Command::new("sh")
        .arg("-c")
        .arg("trap '' XFSZ; ulimit -f 2; exec \"$0\" \"$@\"")
        .arg(env!("CARGO_BIN_EXE_hairgen"))
        .args(["--preset", "tiny", "-o", &path(&gone)])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success() && err.contains("h.hsf") && !err.contains(".tmp-"), "{err}");
    assert_eq!(names(dir.path()), ["new", "out"], "no `gone` folder");
}

/// In a table (a scene's `generate`), a count may be written as a float with no
/// fraction, as TOML writes `1e8`; a fraction or a negative count is refused.
#[test]
fn counts_in_a_table_may_be_whole_floats() {
    let params = |text: &str| toml::from_str::<HairParams>(text).map_err(|e| e.message().to_string());
    let p = params("strands = 3e2\npoints_per_strand = 8.0\nsegments_total = 2.1e3").unwrap();
    assert_eq!((p.strands, p.points_per_strand, p.segments_total), (300, 8, Some(2100)));
    assert!(params("strands = 2.5").unwrap_err().contains("whole number"));
    assert!(params("strands = -3").unwrap_err().contains("at least 0"));
    assert!(params("points_per_strand = 1e10").unwrap_err().contains("too large"));
}
