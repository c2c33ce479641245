//! Helpers shared by the integration tests: small hair files, scenes and renders,
//! the real data files, and matching strands order-independently.
#![allow(dead_code)]

pub mod sequence_logs;

use glam::Vec3;
use hairblend::geom::Bounds;
use hairblend::image::Frame;
use hairblend::ingest::convert::{self, ConvertRequest, ConvertSettings};
use hairblend::ingest::format::{RadiusSpec, SegmentFile, SegmentFileWriter, WriterOptions, quantize};
use hairblend::ingest::hairgen::{self, HairParams};
use hairblend::ingest::import::{self, HairFormat, ImportReport, Strand};
use hairblend::render::{RenderSettings, RenderStats};
use hairblend::scene::Scene;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::sync::{LazyLock, OnceLock};

/// The `hairblend` command as built for these tests.
pub fn hairblend() -> Command {
    Command::new(env!("CARGO_BIN_EXE_hairblend"))
}

/// How long [`wait_for`] waits: far longer than anything it waits for takes, so
/// that a loaded machine slows a test down instead of failing it.
pub const DEADLINE_SECONDS: u64 = 600;

/// Polls `done` every few milliseconds until it holds. Panics naming `what` when
/// `child` ends first, or after [`DEADLINE_SECONDS`].
pub fn wait_for(child: &mut Child, what: &str, mut done: impl FnMut() -> bool) {
    let start = std::time::Instant::now();
    while !done() {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("the child ended ({status}) before {what}");
        }
        assert!(start.elapsed().as_secs() < DEADLINE_SECONDS, "no {what} within {DEADLINE_SECONDS} s");
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
}

/// Sends `signal` to `child` with one system call (no shell to start between the
/// moment waited for and the signal, and no procps needed).
pub fn signal(child: &Child, signal: rustix::process::Signal) {
    rustix::process::kill_process(rustix::process::Pid::from_child(child), signal).unwrap();
}

/// The CPU time this thread has used, in seconds: a bound on work that a loaded
/// machine does not stretch the way it stretches wall-clock time.
pub fn thread_cpu_seconds() -> f64 {
    let mut t = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `t` is a valid timespec for the call to fill.
    assert_eq!(unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &raw mut t) }, 0);
    t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
}

/// The names in `dir`, sorted (to check that no temporary or partial file is left).
pub fn files_in(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> =
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    names
}

/// The embedded default scene (what `hairblend render` renders without a scene
/// file: 30,000 generated strands), generated once per test binary; each call
/// returns a copy to change (the generated hair in it is shared, read-only).
pub fn default_scene() -> Scene {
    static DEFAULT: LazyLock<Scene> =
        LazyLock::new(|| hairblend::scene::file::default_scene().unwrap_or_else(|e| panic!("{e}")));
    DEFAULT.clone()
}

/// The segment file of the `tiny` preset with the default writer options (what
/// `hairgen --preset tiny` writes), generated once per test binary.
pub fn tiny_hair() -> &'static [u8] {
    static TINY: OnceLock<Vec<u8>> = OnceLock::new();
    TINY.get_or_init(|| {
        let params = HairParams::preset("tiny").unwrap();
        hairgen::write_memory(&params, "tiny", WriterOptions::default()).unwrap()
    })
}

/// Writes `dir/name` with the bytes `make` writes to a file of that name in a
/// scratch folder; `make` runs once per test binary (`cell` keeps its bytes): for
/// hair files that several tests generate or convert the same way.
pub fn write_cached(cell: &OnceLock<Vec<u8>>, dir: &Path, name: &str, make: impl FnOnce(&Path)) -> PathBuf {
    let bytes = cell.get_or_init(|| {
        let scratch = tempfile::tempdir().unwrap();
        let path = scratch.path().join(name);
        make(&path);
        std::fs::read(&path).unwrap()
    });
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    path
}

/// Writes strands (points, constant radius) to `dir/name`.
pub fn write_hair(dir: &Path, name: &str, strands: &[(Vec<Vec3>, f32)]) -> PathBuf {
    let path = dir.join(name);
    let mut w = SegmentFileWriter::create(&path, WriterOptions::default()).unwrap();
    for (points, radius) in strands {
        w.push_strand(points, RadiusSpec::Constant(*radius), None).unwrap();
    }
    w.finish().unwrap();
    path
}

/// A straight strand from `a` to `b` with `n` points.
pub fn line(a: Vec3, b: Vec3, n: usize) -> Vec<Vec3> {
    (0..n).map(|i| a.lerp(b, i as f32 / (n - 1) as f32)).collect()
}

/// Parses scene text as if it were `dir/scene.toml`.
pub fn scene(dir: &Path, text: &str) -> Scene {
    hairblend::scene::parse(text, &dir.join("scene.toml")).unwrap_or_else(|e| panic!("{e}"))
}

/// Parses animated scene text as if it were `dir/scene.toml`.
pub fn animated(dir: &Path, text: &str) -> hairblend::scene::AnimatedScene {
    hairblend::scene::parse_sequence(text, &dir.join("scene.toml")).unwrap_or_else(|e| panic!("{e}"))
}

/// The error animated scene text `dir/scene.toml` must give.
pub fn animated_error(dir: &Path, text: &str) -> String {
    match hairblend::scene::parse_sequence(text, &dir.join("scene.toml")) {
        Ok(_) => panic!("should fail:\n{text}"),
        Err(e) => e.to_string(),
    }
}

pub fn render(scene: &Scene) -> (Frame, RenderStats) {
    render_with(scene, &RenderSettings::default())
}

pub fn render_with(scene: &Scene, settings: &RenderSettings) -> (Frame, RenderStats) {
    hairblend::render::render_frame(scene, settings).unwrap_or_else(|e| panic!("{e}"))
}

/// A camera at the origin looking down −z.
pub fn camera(width: u32, height: u32, fov: f32) -> String {
    format!(
        "[camera]\norigin = [0.0, 0.0, 0.0]\ntarget = [0.0, 0.0, -1.0]\nup = [0.0, 1.0, 0.0]\nfov_y_deg = {fov}\nwidth = {width}\nheight = {height}\n"
    )
}

pub fn pixel(frame: &Frame, x: u32, y: u32) -> [f32; 4] {
    frame.rgba[(y * frame.width + x) as usize]
}

pub fn max_abs_diff(a: &Frame, b: &Frame) -> f32 {
    a.rgba.iter().flatten().zip(b.rgba.iter().flatten()).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

/// Writes a PNG of |a − b| × `gain` for a failing comparison, and returns its path.
pub fn write_diff(a: &Frame, b: &Frame, name: &str, gain: f32) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("diffs");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}.diff.png"));
    let mut diff = a.clone();
    for (d, o) in diff.rgba.iter_mut().zip(&b.rgba) {
        for c in 0..3 {
            d[c] = ((d[c] - o[c]).abs() * gain).min(1.0);
        }
        d[3] = 1.0;
    }
    // Clipped: a difference image shows |a − b| × gain as it is.
    hairblend::image::sink::write_png(&diff, &path, hairblend::image::preview::Preview::CLIP, &[]).unwrap();
    path
}

/// A file of the real-data set in `data/` of the repository (see `data/README.md`);
/// panics (fails the test) when it is missing.
pub fn data(rel: &str) -> PathBuf {
    let path = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/data/")).join(rel);
    assert!(
        path.is_file(),
        "test data {} is missing: the tests read it from data/ of the repository (see data/README.md)",
        path.display()
    );
    path
}

/// Every strand of a file, in file order.
pub fn read_all(path: &Path, format: HairFormat) -> (Vec<Strand>, ImportReport) {
    let mut strands = Vec::new();
    let report = import::import(path, format, &mut |s: &Strand| {
        strands.push(s.clone());
        Ok(())
    })
    .unwrap_or_else(|e| panic!("{e}"));
    (strands, report)
}

pub fn bounds_of(strands: &[Strand]) -> Bounds {
    let mut b = Bounds::EMPTY;
    for s in strands {
        for &p in &s.points {
            b.extend(p);
        }
    }
    b
}

/// Asserts `b` equals the README's rounded box within `tol`.
pub fn assert_bounds(b: &Bounds, min: [f32; 3], max: [f32; 3], tol: f32) {
    let ok = (b.min - Vec3::from(min)).abs().cmple(Vec3::splat(tol)).all()
        && (b.max - Vec3::from(max)).abs().cmple(Vec3::splat(tol)).all();
    assert!(ok, "bounds {} .. {} differ from {min:?} .. {max:?} by more than {tol}", b.min, b.max);
}

/// Converts inputs to `out` with the library driver.
pub fn convert_to(inputs: &[&Path], out: &Path, compress: Option<&str>) -> convert::ConvertReport {
    let req = ConvertRequest {
        inputs: inputs.iter().map(|p| p.to_path_buf()).collect(),
        output: out.to_path_buf(),
        compress: compress.map(str::to_string),
        chunk_points: Some(20_000),
        ..Default::default()
    };
    let settings = ConvertSettings::from_request(&req).unwrap_or_else(|e| panic!("{e}"));
    convert::convert(&settings).unwrap_or_else(|e| panic!("{e}"))
}

/// Every strand of a segment file as (points, radii, colour), in file order, and
/// the largest per-axis quantization bound of its chunks.
pub fn decode_all(file: &SegmentFile) -> (Vec<Strand>, Vec3) {
    let mut out = Vec::new();
    let mut scratch = Vec::new();
    let mut bound = Vec3::ZERO;
    for c in 0..file.chunks().len() {
        bound = bound.max(quantize::point_error_bound(&file.chunks()[c].bounds));
        let data = file.chunk(c, &mut scratch).unwrap_or_else(|e| panic!("{e}"));
        for s in data.strands() {
            let mut points = Vec::new();
            data.strand_points(s, &mut points);
            let radii = Some((s.first..s.first + s.count).map(|i| data.radius(i)).collect());
            out.push(Strand { points, radii, colour: data.colour(s.index) });
        }
    }
    (out, bound)
}

/// Checks that every strand of `want` has a distinct partner in `got` with the same
/// point count and every point within `tol` per axis; strands may be in any order
/// (the writer reorders them by Morton code). Returns the partners' indices.
pub fn match_strands(want: &[Strand], got: &[Strand], tol: Vec3) -> Vec<usize> {
    assert_eq!(want.len(), got.len(), "strand counts differ");
    let mut by_x: Vec<usize> = (0..got.len()).collect();
    by_x.sort_by(|&a, &b| got[a].points[0].x.total_cmp(&got[b].points[0].x));
    let xs: Vec<f32> = by_x.iter().map(|&i| got[i].points[0].x).collect();
    let mut used = vec![false; got.len()];
    let close = |a: &Strand, b: &Strand| {
        a.points.len() == b.points.len()
            && a.points.iter().zip(&b.points).all(|(p, q)| (*p - *q).abs().cmple(tol).all())
    };
    let mut partners = Vec::with_capacity(want.len());
    for (k, s) in want.iter().enumerate() {
        let x = s.points[0].x;
        let lo = xs.partition_point(|&v| v < x - tol.x);
        let hi = xs.partition_point(|&v| v <= x + tol.x);
        let found = (lo..hi).map(|j| by_x[j]).find(|&j| !used[j] && close(s, &got[j]));
        let j = found.unwrap_or_else(|| panic!("strand {k} (root {}) has no partner within {tol}", s.points[0]));
        used[j] = true;
        partners.push(j);
    }
    partners
}

/// USC-HairSalon's harolongo (7,905 strands) converted into `dir` in metres (scale
/// 0.01, radius 40 µm), on a head sphere fitted to its roots over a ground plane,
/// with a key spot and a rim light, both shadowed: `bench/scenes/harolongo.toml`
/// framed closer, at `size`×`size`, with `shadow_resolution`-texel buffers. The
/// conversion runs once per test binary.
pub fn harolongo_scene(dir: &Path, size: u32, shadow_resolution: u32) -> Scene {
    static HSF: OnceLock<Vec<u8>> = OnceLock::new();
    write_cached(&HSF, dir, "harolongo.hsf", |hsf| {
        let req = ConvertRequest {
            inputs: vec![data("usc/harolongo.data")],
            output: hsf.to_path_buf(),
            scale: Some(0.01),
            radius: Some("4e-5".into()),
            ..Default::default()
        };
        let settings = ConvertSettings::from_request(&req).unwrap_or_else(|e| panic!("{e}"));
        convert::convert(&settings).unwrap_or_else(|e| panic!("{e}"));
    });
    let shadow = format!("{{ resolution = {shadow_resolution}, bias = 0.002, filter_radius = 1.5, samples = 16 }}");
    let text = format!(
        r#"
ambient = [0.04, 0.04, 0.05]
background = [0.09, 0.1, 0.12]

[camera]
origin = [0.4, 0.14, -0.62]
target = [0.0, -0.015, -0.06]
fov_y_deg = 30.0
width = {size}
height = {size}

[[light]]
name = "key"
type = "spot"
position = [0.75, 0.85, -0.8]
direction = [-0.75, -0.85, 0.75]
cone_deg = 24.0
penumbra_deg = 6.0
intensity = [5.0, 4.7, 4.3]
shadow = {shadow}

[[light]]
name = "rim"
type = "directional"
direction = [-0.35, -0.55, -0.75]
intensity = [1.1, 1.05, 1.0]
shadow = {shadow}

[[hair]]
name = "harolongo"
file = "harolongo.hsf"
material = {{ colour = [0.3, 0.18, 0.09], kd = 0.8, ks = 0.35, exponent = 60.0, ka = 1.0 }}

[[object]]
name = "head"
type = "sphere"
center = [-0.0005, 0.05, -0.064]
radius = 0.082
material = {{ colour = [0.75, 0.55, 0.45], kd = 0.9, ks = 0.08, exponent = 30.0 }}

[[object]]
name = "ground"
type = "plane"
point = [0.0, -0.2, 0.0]
normal = [0.0, 1.0, 0.0]
size = 4.0
material = {{ colour = [0.45, 0.45, 0.42], kd = 0.9, ks = 0.0 }}
"#
    );
    scene(dir, &text)
}
