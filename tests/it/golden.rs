//! Small golden images, compared with a tolerance; a failing comparison writes the
//! render and a diff image under the target folder. `HAIRBLEND_BLESS=1` rewrites them.
//! One generated scene (the default) and one of real data (harolongo, converted by
//! the importer), so the whole path from a file people have to pixels is pinned.

use crate::common;

use hairblend::image::sink::write_exr;
use hairblend::image::{Frame, read_plate};
use hairblend::render::RenderSettings;
use std::path::{Path, PathBuf};

fn golden_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden").join(format!("{name}.exr"))
}

/// Compares `frame` with the golden image `name`: RMSE and the largest difference
/// over RGBA must stay within the tolerances (goldens are stored as half floats).
fn check_golden(frame: &Frame, name: &str) {
    let path = golden_path(name);
    if std::env::var_os("HAIRBLEND_BLESS").is_some() {
        write_exr(frame, &path, hairblend::image::sink::ExrEncoding { half: true, ..Default::default() }, &[]).unwrap();
        return;
    }
    let golden = read_plate(&path).unwrap_or_else(|e| panic!("{e} (run with HAIRBLEND_BLESS=1 to create it)")).plate;
    assert_eq!((golden.width, golden.height), (frame.width, frame.height));
    let mut sum = 0.0f64;
    let mut worst = 0.0f32;
    for (a, b) in frame.rgba.iter().zip(&golden.rgba) {
        for c in 0..4 {
            let d = (a[c] - b[c]).abs();
            sum += f64::from(d).powi(2);
            worst = worst.max(d);
        }
    }
    let rmse = (sum / (4.0 * frame.rgba.len() as f64)).sqrt();
    if rmse > 2e-3 || worst > 0.05 {
        let golden_frame = Frame { rgba: golden.rgba.clone(), ..frame.clone() };
        let diff = common::write_diff(frame, &golden_frame, name, 10.0);
        let actual = diff.with_file_name(format!("{name}.actual.exr"));
        write_exr(frame, &actual, Default::default(), &[]).unwrap();
        panic!(
            "{name}: RMSE {rmse:.5}, max {worst:.4} against {}; diff {}, render {}",
            path.display(),
            diff.display(),
            actual.display()
        );
    }
}

#[test]
fn default_scene_matches_its_golden_image() {
    let mut scene = common::default_scene();
    scene.camera.width = 128;
    scene.camera.height = 128;
    let (frame, stats) = common::render_with(&scene, &RenderSettings::default());
    assert_eq!(stats.nonfinite_values, 0);
    check_golden(&frame, "default_128");
}

#[test]
fn harolongo_on_a_head_matches_its_golden_image() {
    let dir = tempfile::tempdir().unwrap();
    let scene = common::harolongo_scene(dir.path(), 128, 1024);
    let (frame, stats) = common::render_with(&scene, &RenderSettings::default());
    assert_eq!(stats.nonfinite_values, 0);
    let covered = frame.hair_alpha.iter().filter(|&&a| a > 0.5).count();
    assert!(covered > 128 * 128 / 10, "the hair covers much of the frame: {covered} pixels");
    check_golden(&frame, "harolongo_128");
}
