//! Every exact skip leaves the image bit-identical to the render without it, and
//! every skip counter moves when its case is present.

use crate::common;

use hairblend::ingest::format::WriterOptions;
use hairblend::ingest::hairgen::{HairParams, write_file};
use hairblend::render::Compositing;
use hairblend::render::Skips;
use hairblend::render::{RenderSettings, RenderStats};
use hairblend::scene::Scene;
use std::path::Path;
use std::sync::OnceLock;

/// A head of 3,000 generated strands in small chunks, so culling has chunks to
/// skip (generated once per test binary).
fn hair_file(dir: &Path) {
    static HAIR: OnceLock<Vec<u8>> = OnceLock::new();
    common::write_cached(&HAIR, dir, "hair.hsf", |path| {
        let params = HairParams { strands: 3000, ..HairParams::preset("default").unwrap() };
        write_file(&params, path, WriterOptions { chunk_points: 512, ..Default::default() }).unwrap();
    });
}

fn head_scene(dir: &Path, camera: &str, extra: &str) -> Scene {
    let fov = if camera == FRONT { 35 } else { 15 };
    let text = format!(
        r#"background = [0.1, 0.1, 0.1]
[camera]
{camera}
fov_y_deg = {fov}
width = 128
height = 128

[[light]]
type = "directional"
direction = [0.3, -0.6, -0.7]
intensity = [1.0, 1.0, 1.0]
shadow = {{ resolution = 256, bias = 0.003 }}

[[light]]
type = "point"
position = [-0.5, 0.4, 0.8]
intensity = [0.3, 0.3, 0.3]
shadow = {{ enabled = false }}

[[hair]]
file = "hair.hsf"

[[object]]
type = "sphere"
radius = 1.0
transform = {{ scale = [0.085, 0.1, 0.095] }}
{extra}"#
    );
    common::scene(dir, &text)
}

const FRONT: &str = "origin = [0.0, 0.0, 0.8]\ntarget = [0.0, -0.05, 0.0]";

/// Renders with every skip and with none; asserts the same bits; returns both stats.
fn same_with_and_without_skips(scene: &Scene, compositing: Compositing) -> (RenderStats, RenderStats) {
    // Small tiles, so some lie wholly on the head.
    let on = RenderSettings { compositing, tile_size: 8, ..Default::default() };
    let off = RenderSettings { skips: Skips::NONE, ..on.clone() };
    let (a, sa) = common::render_with(scene, &on);
    let (b, sb) = common::render_with(scene, &off);
    assert!(a.rgba == b.rgba, "colour differs with skips off");
    assert!(a.hair_alpha == b.hair_alpha && a.hair_depth == b.hair_depth, "hair AOVs differ with skips off");
    assert!(a.scene_depth == b.scene_depth);
    (sa, sb)
}

#[test]
fn hair_behind_the_head_is_dropped_per_tile_and_lights_without_shadows_get_no_pass() {
    let dir = tempfile::tempdir().unwrap();
    hair_file(dir.path());
    let (on, off) = same_with_and_without_skips(&head_scene(dir.path(), FRONT, ""), Compositing::Over);
    assert!(on.project.records_behind_scene > 100, "{:?}", on.project);
    assert_eq!(off.project.records_behind_scene, 0);
    assert!(on.sort.records < off.sort.records);
    assert_eq!(on.shadow.lights_without_shadows, 1);
    assert_eq!(on.shadow.maps, 1, "one pass, for the shadowed light only");
}

#[test]
fn chunks_outside_the_view_are_never_read() {
    let dir = tempfile::tempdir().unwrap();
    hair_file(dir.path());
    // A narrow view of the right side of the head: the left side is out of the frustum.
    let close = "origin = [0.13, 0.0, 0.6]\ntarget = [0.13, 0.0, 0.0]";
    let (on, off) = same_with_and_without_skips(&head_scene(dir.path(), close, ""), Compositing::Over);
    assert!(on.cull.outside_view > 10, "{:?}", on.cull);
    assert!(on.cull.outside_view + on.cull.hidden < on.cull.chunks);
    assert_eq!(on.project.chunks_skipped, on.cull.outside_view + on.cull.hidden);
    assert_eq!(off.project.chunks_skipped, 0);
    assert!(on.project.points_shaded < off.project.points_shaded);
}

#[test]
fn a_wall_hides_every_chunk_and_the_light_draws_none_of_them() {
    let dir = tempfile::tempdir().unwrap();
    hair_file(dir.path());
    let wall = "[[object]]\ntype = \"plane\"\npoint = [0.0, 0.0, 0.4]\nnormal = [0.0, 0.0, 1.0]\nsize = 3.0\n";
    let (on, off) = same_with_and_without_skips(&head_scene(dir.path(), FRONT, wall), Compositing::Over);
    assert_eq!(on.cull.hidden + on.cull.outside_view, on.cull.chunks, "{:?}", on.cull);
    assert_eq!(on.project.points_shaded, 0);
    assert!(off.project.points_shaded > 10_000);
    // The light shines from the camera's side: behind the wall nothing it sees receives.
    assert!(on.shadow.chunks_culled > 0, "{:?}", on.shadow);
}

#[test]
fn opaque_tiles_skip_their_remaining_records_with_under() {
    let dir = tempfile::tempdir().unwrap();
    hair_file(dir.path());
    // Thick hair: radius ×60 makes the head of hair opaque in many tiles.
    let mut scene = head_scene(dir.path(), FRONT, "");
    scene.hair[0].radius_scale = 60.0;
    let under = Compositing::Under { opaque_at: 1.0 };
    let (on, off) = same_with_and_without_skips(&scene, under);
    assert!(on.records_skipped_opaque > 0, "no record skipped");
    assert_eq!(off.records_skipped_opaque, 0);
}

#[test]
fn level_of_detail_keeps_a_fraction_and_preserves_coverage() {
    let dir = tempfile::tempdir().unwrap();
    hair_file(dir.path());
    let scene = head_scene(dir.path(), FRONT, "");
    let (full, s_full) = common::render(&scene);
    let lod = RenderSettings { lod: Some(0.02), ..Default::default() };
    let (reduced, s_lod) = common::render_with(&scene, &lod);
    assert!(s_lod.project.lod_strands_dropped > 300, "{:?}", s_lod.project);
    assert_eq!(s_full.project.lod_strands_dropped, 0);
    let coverage = |f: &hairblend::image::Frame| f.hair_alpha.iter().map(|&a| f64::from(a)).sum::<f64>();
    let (a, b) = (coverage(&full), coverage(&reduced));
    assert!((a - b).abs() < 0.15 * a, "hair coverage {a} with all strands, {b} with level of detail");
}
