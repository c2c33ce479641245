//! Helpers shared by the integration tests: small hair files, scenes and renders.
#![allow(dead_code)]

use glam::Vec3;
use hairblend::format::{RadiusSpec, SegmentFileWriter, WriterOptions};
use hairblend::output::Frame;
use hairblend::render::{RenderSettings, RenderStats};
use hairblend::scene::Scene;
use std::path::{Path, PathBuf};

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

pub fn render(scene: &Scene) -> (Frame, RenderStats) {
    render_with(scene, &RenderSettings::default())
}

pub fn render_with(scene: &Scene, settings: &RenderSettings) -> (Frame, RenderStats) {
    hairblend::render::render(scene, settings).unwrap_or_else(|e| panic!("{e}"))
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
    hairblend::output::write_png(&diff, &path).unwrap();
    path
}
