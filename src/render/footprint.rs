//! The memory plan of one frame: every allocation the scene and the settings size,
//! counted before any work.
//!
//! Input: the [`Scene`], the [`RenderSettings`], the worker count and what becomes
//! of the finished rows ([`FrameUse`]). Output: a [`Footprint`] of plan items
//! ([`crate::memory::plan`]): the scene's own (every shadowed light's buffers, the
//! shadow pass's scratch: [`crate::scene::budget`]), the hair generated into memory,
//! and the frame's: the plate (or a plate file's channels while read), the objects'
//! depth pass, the per-tile tables, the project workers' record batches, the tile
//! rows in flight and the blend workers' tiles, a frame held in memory and, in a
//! sequence, its copy for the writers.
//!
//! Lifetimes, as the renderer has them: the shadow buffers of every light are built
//! before the plate and kept to the end of the frame (a sequence keeps them for the
//! next); the plate lives from the objects' shading (from the start, when read from
//! a file) to the end; records, rows and tiles live in their stages. The budget's
//! own allotments (sort buffer, records in flight, merge buffers) are not items: they
//! are the budget.
//!
//! Invariants: exact for the shadow buffers of directional and spot lights, the
//! generated hair, the plate and the rows in flight (`RenderStats::fixed` reports
//! what was allocated; a test compares them); upper bounds elsewhere (a point light
//! counts a cube; scratch counts its largest case).
//!
//! Cost: O(lights + layers); reads the header of a plate file, nothing else.

use super::RenderSettings;
use crate::memory::plan::{Footprint, Item, Kind, Stage, Stages};
use crate::scene::Scene;
use std::path::Path;

/// What becomes of the finished rows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameUse {
    /// Streamed into files as they come (the command's still).
    Streamed,
    /// Assembled into a [`crate::image::Frame`] in memory ([`super::render`]).
    InMemory,
    /// Streamed into files as they come while the shadow buffers stay for the next
    /// frame (a sequence: rendered with a [`super::FrameCache`]).
    Sequence,
}

/// Bytes per pixel of the plate: premultiplied RGBA and depth, `f32` each.
const PLATE_BYTES: u64 = std::mem::size_of::<[f32; 4]>() as u64 + 4;
/// Bytes per pixel of a tile row and of a frame: RGBA, hair alpha, hair depth,
/// scene depth.
const ROW_BYTES: u64 = std::mem::size_of::<[f32; 4]>() as u64 + 3 * 4;
/// Bytes per pixel of a blend worker's tile: its RGBA, hair alpha and depth, the
/// nearest hair's 1/z, and the accumulator of *under*.
const TILE_BYTES: u64 = 2 * std::mem::size_of::<[f32; 4]>() as u64 + 3 * 4;
/// Bytes per tile of the per-tile tables: the cull's farthest depth (4), the sort's
/// counts, starts and cursor while it partitions (24), the in-memory run's starts
/// (8) and the slices it sorts in parallel (16); rounded up.
const TILE_TABLE_BYTES: u64 = 64;
/// Bytes per pixel of the plate shading's per-band visibility (an optional depth,
/// object, triangle and barycentric coordinates).
const SHADING_BYTES: u64 = 32;
/// Rows of one band of the plate's shading (`plate.rs`).
const SHADING_ROWS: u64 = 16;
/// Lines an EXR stream holds beyond the band in hand (`write.rs`).
const EXR_BLOCK_LINES: u64 = 16;

/// The memory plan of rendering `scene` with `settings` on `threads` workers.
///
/// A plate file's size comes from its header; a header that cannot be read leaves
/// the plate out here, and reading the plate then fails with the reason.
pub fn footprint(scene: &Scene, settings: &RenderSettings, threads: usize, frame_use: FrameUse) -> Footprint {
    let t = threads.max(1) as u64;
    let last = if frame_use == FrameUse::Sequence { Stage::Write } else { Stage::Blend };
    let mut items = Vec::new();
    for layer in &scene.hair {
        let bytes = layer.file.resident_bytes();
        if bytes > 0 {
            let h = layer.file.header();
            let setting = format!("{} strands, {} points", h.strand_count, h.point_count);
            let item = Item::new(Kind::GeneratedHair, Stages::from_to(Stage::Load, last), bytes, setting);
            items.push(item.owned_by(format!("hair layer `{}`", layer.name), 0));
        }
    }
    let kept = Stages::from_to(Stage::Shadows, last);
    items.extend(crate::scene::budget::shadow_items(&scene.lights, kept, !scene.hair.is_empty(), t));
    if settings.shadow_maps.is_some() {
        let texels =
            scene.lights.iter().filter(|l| l.shadow.enabled).map(|l| u64::from(l.shadow.resolution).pow(2)).max();
        if let Some(texels) = texels {
            // A copy of the composite buffer and the EXR writer's own, per view.
            let setting = "--shadow-maps: the largest view, copied and encoded";
            items.push(Item::new(Kind::ShadowMapFiles, Stages::of(&[Stage::Shadows]), texels * 8, setting));
        }
    }
    let plate_file = settings.plate.clone().or_else(|| scene.plate.clone());
    let plate_header = plate_file.as_deref().and_then(plate_size);
    let (w, h) = match plate_header {
        Some((w, h, _)) => (w, h),
        None => (u64::from(scene.camera.width), u64::from(scene.camera.height)),
    };
    let pixels = w * h;
    let image = match (&plate_file, plate_header) {
        (Some(p), Some(_)) => format!("{w}×{h} pixels, the plate {}", p.display()),
        _ => format!("{w}×{h} pixels: [camera] width, height (or --width, --height)"),
    };
    if let Some((_, _, channel_bytes)) = plate_header {
        items.push(Item::new(Kind::Plate, Stages::from_to(Stage::Cull, Stage::Blend), pixels * PLATE_BYTES, &image));
        // Every channel as stored, and the colour and depth copied out as `f32`.
        let read = pixels * (channel_bytes + PLATE_BYTES);
        items.push(Item::new(Kind::PlateRead, Stages::of(&[Stage::Cull]), read, &image));
        items.push(Item::new(Kind::SceneDepth, Stages::of(&[Stage::Cull]), pixels * 4, &image));
    } else {
        if !scene.objects.is_empty() {
            items.push(Item::new(Kind::SceneDepth, Stages::of(&[Stage::Cull]), pixels * 4, &image));
            let bands = SHADING_ROWS.min(h) * w * SHADING_BYTES;
            items.push(Item::new(Kind::PlateShading, Stages::of(&[Stage::Plate]), t * bands, &image));
        }
        items.push(Item::new(Kind::Plate, Stages::from_to(Stage::Plate, Stage::Blend), pixels * PLATE_BYTES, &image));
    }
    let size = u64::from(settings.tile_size.max(1));
    let tiles = w.div_ceil(size) * h.div_ceil(size);
    let setting = format!("--tile-size {size}: {tiles} tiles of the {w}×{h} image");
    let project_to_blend = Stages::from_to(Stage::Project, Stage::Blend);
    items.push(Item::new(Kind::TileTables, project_to_blend, tiles * TILE_TABLE_BYTES, setting));
    let batch = crate::render::project::worker_bytes(scene.lights.len());
    let setting = format!(
        "--threads {t}: a batch of {} records and a group of {} points to shade each",
        crate::render::project::BATCH_RECORDS,
        crate::render::shade::GROUP_POINTS
    );
    items.push(Item::new(Kind::RecordBatches, Stages::of(&[Stage::Project]), t * batch, setting));
    // The blend's window of rows, one more in the writer's hand and one cloned for a
    // second file, and the EXR stream's block.
    let row = w * size.min(h) * ROW_BYTES;
    let rows = (2 * t + 2 + 2) * row + EXR_BLOCK_LINES.min(h) * w * ROW_BYTES;
    let setting = format!("--threads {t} × --tile-size {size} lines of {w} pixels");
    items.push(Item::new(Kind::RowsInFlight, Stages::of(&[Stage::Blend]), rows, &setting));
    let tile = size.min(w) * size.min(h) * TILE_BYTES;
    items.push(Item::new(Kind::BlendTiles, Stages::of(&[Stage::Blend]), t * tile, &setting));
    if frame_use == FrameUse::InMemory {
        items.push(Item::new(Kind::FrameInMemory, Stages::from_to(Stage::Blend, last), pixels * ROW_BYTES, &image));
    }
    if settings.blur_sub_frame {
        let setting = format!("[camera] shutter: the sub-frames' sums, {image}");
        let all = Stages::from_to(Stage::Load, last);
        items.push(Item::new(Kind::BlurAccumulator, all, pixels * crate::render::motion::ACCUMULATOR_BYTES, setting));
    }
    Footprint::new(&scene.source, items)
}

/// The size of a plate EXR (its largest layer) and its bytes per pixel, from the
/// header alone; `None` when the header cannot be read.
fn plate_size(path: &Path) -> Option<(u64, u64, u64)> {
    let meta = exr::meta::MetaData::read_from_file(path, false).ok()?;
    meta.headers
        .iter()
        .map(|h| (h.layer_size.0 as u64, h.layer_size.1 as u64, h.channels.bytes_per_pixel as u64))
        .max_by_key(|&(w, h, _)| w * h)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::memory::plan::Kind;

    /// The plan a render made against what it allocated: the shadow buffers (their
    /// actual lengths, summed by the shadow pass), the plate and the generated hair
    /// exactly; the rows in flight as the blend's window plus the writers' two rows
    /// and the EXR stream's block.
    #[test]
    fn the_plan_matches_what_a_small_frame_allocates() {
        let mut scene = crate::scene::file::default_scene().unwrap();
        (scene.camera.width, scene.camera.height) = (72, 56);
        for (light, resolution) in scene.lights.iter_mut().zip([96, 64, 80]) {
            light.shadow.resolution = resolution;
        }
        let settings = RenderSettings { threads: Some(2), tile_size: 16, ..Default::default() };
        let (_, stats) = crate::render::render_frame(&scene, &settings).unwrap();
        let plan = stats.plan.as_ref().expect("the render keeps its plan");
        let sum = |kind: Kind| plan.items.iter().filter(|i| i.kind == kind).map(|i| i.bytes).sum::<u64>();
        // A spot light and two directional lights: one view each, as planned.
        assert_eq!(stats.shadow.maps, 3);
        assert_eq!(sum(Kind::ShadowBuffers), stats.shadow.bytes);
        assert_eq!(sum(Kind::Plate), stats.fixed.plate);
        assert_eq!(sum(Kind::GeneratedHair), scene.hair[0].file.bytes().len() as u64);
        let block = 16 * 72 * 28;
        let writers = 2 * 72 * 16 * 28;
        assert_eq!(sum(Kind::RowsInFlight), stats.fixed.rows_in_flight + writers + block);
        assert_eq!(sum(Kind::FrameInMemory), 72 * 56 * 28, "render() assembles the frame in memory");
        assert!(plan.peak_bytes >= stats.shadow.bytes + stats.fixed.plate);
    }

    #[test]
    fn a_streamed_still_holds_no_frame_and_a_sequence_keeps_its_shadows_while_writing() {
        let scene = crate::scene::file::default_scene().unwrap();
        let settings = RenderSettings::default();
        let kinds = |u: FrameUse| footprint(&scene, &settings, 4, u).items.iter().map(|i| i.kind).collect::<Vec<_>>();
        assert!(!kinds(FrameUse::Streamed).contains(&Kind::FrameInMemory));
        assert!(kinds(FrameUse::InMemory).contains(&Kind::FrameInMemory));
        assert!(!kinds(FrameUse::Sequence).contains(&Kind::FrameInMemory), "a sequence's frames stream");
        let seq = footprint(&scene, &settings, 4, FrameUse::Sequence);
        let shadows = seq.items.iter().find(|i| i.kind == Kind::ShadowBuffers).unwrap();
        assert!(shadows.stages.contains(Stage::Write), "the cache keeps them for the next frame");
    }
}
