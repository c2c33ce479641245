//! The frame pipeline: scene → shadows → plate → projected records → external sort
//! → blended tile rows → sink.
//!
//! Input: a [`Scene`] and [`RenderSettings`]. Output: finished rows streamed into a
//! [`FrameSink`] (files, or a [`Frame`] in memory) and the [`RenderStats`].
//!
//! Threads: the project stage runs on a rayon pool of `threads` workers and hands
//! record batches through a bounded crossbeam channel to the sorter's thread (the
//! bound is the back-pressure that keeps records in flight within the budget).
//! Blending runs on `threads` workers that claim tile rows in order from an atomic
//! counter, each after taking a token from a bounded channel; the writer, on the
//! calling thread, puts finished rows back in order, hands them to the sink and
//! returns a token per row, so at most `2·threads + 2` rows are ever in flight. No
//! mutex is taken on any hot path.
//!
//! Memory: before any work, [`footprint()`] counts what the scene and the settings
//! make the frame allocate, and a frame whose peak exceeds the budget plus
//! [`crate::memory::plan::FIXED_ALLOWANCE`] is refused ([`RenderError::Memory`]).
//!
//! The image does not depend on the thread count, tile size, budget or spills:
//! stages write disjoint outputs or merge order-independently, and fragments
//! compose in the total order of [`crate::render::record::Record::order`].
//!
//! Out of core: records beyond the sort buffer spill to disk, compressed
//! ([`spill`]). A frame whose spill would not fit the disk's room is made in bands
//! of tile rows ([`bands`]): project, sort and blend run once per band, each band
//! restricted like a cropped render (below), and the sink is finished after the last.
//!
//! A cropped render ([`RenderSettings::crop`], one machine's part of a frame) keeps
//! the whole frame's tile grid and does the camera pass for its region only: chunks
//! whose footprint misses the region's tiles are not read ([`cull::restrict_to_span`]),
//! records are made for the region's tiles only, and only those tiles are blended
//! and sent to the sink, cut to the region. Each tile is blended from the same
//! records in the same order as in the whole frame, so the part's pixels are the
//! whole frame's, bit for bit. What the region cannot restrict stays whole-frame:
//! the depth-only pass, the chunk classification that fits the shadow buffers (a
//! light's buffers must hold every hair casting onto the region, and fitting them
//! to less would move their texels), the shadow pass itself and the plate.

// The modules in data-flow order: shared homes first, then the stages. They are
// public for the stage benches (benches/stages.rs), the tests and the fuzz crate,
// and hidden from the documentation: the API is what this module re-exports and
// defines (`render`, `render_frame`, the settings, stats and errors).
#[doc(hidden)]
pub mod bands;
#[doc(hidden)]
pub mod blend;
#[doc(hidden)]
pub mod coverage;
#[doc(hidden)]
pub mod cull;
#[doc(hidden)]
pub mod error;
#[doc(hidden)]
pub mod fingerprint;
mod footprint;
#[doc(hidden)]
pub mod frustum;
pub mod motion;
#[doc(hidden)]
pub mod plate;
#[doc(hidden)]
pub mod project;
#[doc(hidden)]
pub mod raster;
#[doc(hidden)]
pub mod record;
#[doc(hidden)]
pub mod reuse;
#[doc(hidden)]
pub mod settings;
#[doc(hidden)]
pub mod setup;
mod shade;
#[doc(hidden)]
pub mod shadow;
#[doc(hidden)]
pub mod sort;
#[doc(hidden)]
pub mod spill;
#[doc(hidden)]
pub mod tiles;

pub use error::RenderError;
pub use footprint::{FrameUse, footprint};
pub use reuse::FrameCache;
pub use settings::{Compositing, RenderSettings, Skips};

use crate::cancel::CancelToken;
use crate::image::region::Region;
use crate::image::sink::{FrameAssembler, FrameSink, TileRow};
use crate::image::{Frame, ImageError, Planes, Plate};
use crate::memory::{MemoryBudget, MemorySampler, ResidentMemory};
use crate::render::blend::{BlendMode, TileBlender};
use crate::render::error::check;
use crate::render::project::ProjectStats;
use crate::render::record::{Record, key_tile};
use crate::render::setup::FrameSetup;
use crate::render::shadow::ShadowStats;
use crate::render::sort::{SortStats, SortedRecords, Sorter, SpillSettings};
use crate::render::tiles::{TileSpan, Tiles};
use crate::scene::Scene;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::time::Instant;

/// Seconds spent in each stage.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct StageSeconds {
    pub setup: f64,
    /// The depth-only pass of the objects and the chunk classification.
    pub cull: f64,
    pub shadow: f64,
    pub scene: f64,
    /// Projecting and shading, including handing records to the sorter (and the
    /// spills that happen meanwhile).
    pub project: f64,
    /// Sorting the last in-memory buffer.
    pub sort: f64,
    /// Merging, blending and writing rows (they overlap: rows stream into the sink,
    /// so writing has no stage of its own).
    pub blend: f64,
    pub total: f64,
}

/// Memory that does not grow with the hair, in bytes.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct FixedCosts {
    pub shadow_buffers: u64,
    pub plate: u64,
    /// Tile rows being blended or waiting for the writer.
    pub rows_in_flight: u64,
}

/// What a render did.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct RenderStats {
    pub width: u32,
    pub height: u32,
    pub threads: usize,
    pub seconds: StageSeconds,
    pub cull: crate::render::cull::CullStats,
    pub shadow: ShadowStats,
    pub project: ProjectStats,
    pub sort: SortStats,
    pub budget: Option<MemoryBudget>,
    pub fixed: FixedCosts,
    pub memory: ResidentMemory,
    /// What the settings size, as planned before any work ([`footprint()`]).
    pub plan: Option<crate::memory::plan::Footprint>,
    pub tiles: u32,
    pub tiles_with_hair: u32,
    pub fragments: u64,
    /// Records of tiles already opaque, not rasterized (*under* only).
    pub records_skipped_opaque: u64,
    /// Output values that were not finite and were replaced (should stay 0).
    pub nonfinite_values: u64,
    /// Shadow buffers taken from the previous frame instead of built
    /// (a render given a [`FrameCache`]).
    pub shadow_maps_reused: u32,
    /// Bands of tile rows the camera pass made, sorted and blended one after another
    /// ([`bands`]); 1 where the frame's records fit the sort buffer and the disk.
    /// The project and sort counts are summed over the bands.
    pub bands: u32,
}

/// Renders one frame of `scene` with `settings`, streaming finished rows into
/// `sink`: the one way into the pipeline (sequences, stills, benchmarks and tests all
/// come through here). With a `cache`, what the previous frame of a sequence left
/// there is reused (shadow buffers while lights and geometry are unchanged, see
/// [`reuse`]); the image depends only on the scene and the settings, not on what is
/// cached, but its shadow buffers are fitted to the whole scene rather than to the
/// camera, so it can differ from an uncached still in shadow sharpness. Once
/// `cancel` is cancelled the render stops at its next check with
/// [`RenderError::Interrupted`], and the sink's temporaries are removed.
pub fn render(
    scene: &Scene,
    settings: &RenderSettings,
    cache: Option<&mut FrameCache>,
    sink: &mut dyn FrameSink,
    cancel: &CancelToken,
) -> Result<RenderStats, RenderError> {
    let threads = settings.threads.unwrap_or_else(rayon::current_num_threads).max(1);
    // Settings are checked before any work, even before the workers are started.
    let budget = MemoryBudget::checked(settings.mem_budget)?;
    let frame_use = match (&cache, sink.holds_frame()) {
        (Some(_), _) => FrameUse::Sequence,
        (None, true) => FrameUse::InMemory,
        (None, false) => FrameUse::Streamed,
    };
    let plan = footprint(scene, settings, threads, frame_use);
    plan.check(settings.mem_budget)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|source| RenderError::ThreadPool { threads, source })?;
    let sampler = MemorySampler::start();
    let job = Job { scene, settings, threads, budget, cancel };
    let mut stats = pool.install(|| render_on_pool(&job, cache, sink))?;
    stats.plan = Some(plan);
    stats.memory = sampler.finish();
    Ok(stats)
}

/// [`render`] into a [`Frame`] in memory, uncached and not cancellable: a
/// convenience for tests, benchmarks and library users who want pixels, not files.
pub fn render_frame(scene: &Scene, settings: &RenderSettings) -> Result<(Frame, RenderStats), RenderError> {
    let mut sink = FrameAssembler::default();
    let stats = render(scene, settings, None, &mut sink, &CancelToken::new())?;
    Ok((sink.into_frame().expect("a finished render started its sink"), stats))
}

/// What every step of one render reads.
struct Job<'a> {
    scene: &'a Scene,
    settings: &'a RenderSettings,
    threads: usize,
    budget: MemoryBudget,
    cancel: &'a CancelToken,
}

/// The camera the frame is rendered with (a plate may bring its own) and the loaded plate.
fn output_camera(
    scene: &Scene,
    settings: &RenderSettings,
) -> Result<(crate::camera::Camera, Option<Plate>), RenderError> {
    let plate_file = settings.plate.clone().or_else(|| scene.plate.clone());
    let loaded = plate_file.as_deref().map(crate::image::read_plate).transpose()?;
    let mut camera = scene.camera.clone();
    let plate = loaded.map(|l| {
        if let Some(c) = l.camera {
            camera = c;
        }
        camera.width = l.plate.width;
        camera.height = l.plate.height;
        l.plate
    });
    Ok((camera, plate))
}

fn render_on_pool(
    job: &Job<'_>,
    cache: Option<&mut FrameCache>,
    sink: &mut dyn FrameSink,
) -> Result<RenderStats, RenderError> {
    let Job { scene, settings, threads, budget, cancel } = *job;
    let start = Instant::now();
    let mut stats = RenderStats { threads, ..Default::default() };
    let mut clock = Instant::now();
    let mut lap = |slot: &mut f64| {
        *slot += clock.elapsed().as_secs_f64();
        clock = Instant::now();
    };
    let (camera, loaded_plate) = output_camera(scene, settings)?;
    let whole = Region::whole(camera.width, camera.height);
    let region = match settings.crop {
        Some(crop) => crop.resolve(camera.width, camera.height, settings.tile_size)?,
        None => whole,
    };
    sink.start_region(&camera, region)?;
    let mut scene = scene.clone();
    scene.camera = camera;
    let setup = FrameSetup::new(&scene).verifying(settings.verify_checksums);
    let (w, h) = (setup.camera.width, setup.camera.height);
    (stats.width, stats.height) = (w, h);
    lap(&mut stats.seconds.setup);

    let tiles = Tiles::new(w, h, settings.tile_size)?;
    // Binned once for the depth-only pass here and the shaded scene pass below.
    let bins = crate::render::plate::bins(&setup);
    // A plate from elsewhere brings its depth; rendered objects get a depth-only pass.
    let scene_depth = match &loaded_plate {
        Some(p) => Some(p.depth.clone()),
        None if !setup.objects.is_empty() => Some(crate::render::plate::depth(&setup, &bins)),
        None => None,
    };
    let tile_depths = scene_depth.as_deref().map(|d| crate::render::cull::TileDepths::new(d, tiles));
    drop(scene_depth);
    let mut chunk_states = crate::render::cull::classify(&setup, tile_depths.as_ref(), &mut stats.cull);
    // Fitted to what the whole frame sees, so that a part's shadows are the frame's.
    let visible_hair = crate::render::cull::visible_bounds(&setup, &chunk_states);
    let span = tiles.span(region);
    // Level of detail widens strands beyond their radius: its chunks keep their state.
    if region != whole && settings.lod.is_none() {
        crate::render::cull::restrict_to_span(&setup, &mut chunk_states, tiles, span, &mut stats.cull);
    }
    let visible_objects = crate::render::cull::visible_objects(&setup, tile_depths.as_ref());
    lap(&mut stats.seconds.cull);

    let shadow_settings: Vec<_> = scene.lights.iter().map(|l| l.shadow.clone()).collect();
    let built;
    let shadows = match cache {
        None => {
            built = crate::render::shadow::build(
                &setup,
                &shadow_settings,
                crate::render::shadow::Receivers::Visible { hair: &visible_hair, objects: &visible_objects },
                settings.skips.shadow_casters,
                &mut stats.shadow,
            )?;
            &built[..]
        }
        Some(cache) => {
            stats.shadow_maps_reused =
                cache.prepare(&scene, &shadow_settings, settings.verify_checksums, &mut stats.shadow)?;
            cache.shadows()
        }
    };
    if let Some(dir) = &settings.shadow_maps {
        write_shadow_maps(dir, &scene, shadows)?;
    }
    stats.fixed.shadow_buffers = stats.shadow.bytes;
    lap(&mut stats.seconds.shadow);
    check(cancel)?;

    let plate = match loaded_plate {
        Some(p) => p,
        None => crate::render::plate::render(&setup, &bins, shadows),
    };
    stats.fixed.plate = plate.rgba.len() as u64 * 20;
    lap(&mut stats.seconds.scene);
    check(cancel)?;

    stats.budget = Some(budget);
    let spill =
        SpillSettings { dir: settings.tmp_dir.clone().unwrap_or_else(std::env::temp_dir), limit: settings.spill_limit };
    // Spill folders of killed runs go now, whether or not this frame spills.
    crate::files::litter::clean_spills(&spill.dir);
    let buffer = crate::render::sort::buffer_records(budget.sort_buffer);
    let capacity = bands::capacity(buffer, &spill.dir, spill.limit);
    let frame = crate::render::project::ProjectInput {
        setup: &setup,
        shadows,
        tiles,
        span,
        back_to_front: settings.compositing == Compositing::Over,
        chunks: &chunk_states,
        tile_depths: tile_depths.as_ref(),
        skips: settings.skips,
        lod: settings.lod,
        cancel,
    };
    let bands = bands::plan(&frame, capacity)?;
    stats.bands = bands.len() as u32;
    // Planning bands bins a sample of the strands: the project stage's work.
    lap(&mut stats.seconds.project);
    for band in bands {
        let restricted;
        let states = if band != span && settings.lod.is_none() {
            // Counted once, for the frame's region above; a band's are not the frame's.
            let mut scratch = crate::render::cull::CullStats::default();
            let mut states = chunk_states.clone();
            crate::render::cull::restrict_to_span(&setup, &mut states, tiles, band, &mut scratch);
            restricted = states;
            &restricted
        } else {
            &chunk_states
        };
        let input = crate::render::project::ProjectInput { span: band, chunks: states, ..frame };
        camera_band(job, &input, &plate, region, &spill, &mut stats, sink)?;
    }
    // The hair's last read is done: a file changed before now fails the frame, so a
    // frame that is written was made from one version of each file.
    for layer in &scene.hair {
        layer.file.check_unchanged()?;
    }
    sink.finish()?;
    stats.tiles = span.count();
    stats.seconds.total = start.elapsed().as_secs_f64();
    Ok(stats)
}

/// Projects, sorts and blends one band of tile rows (all of the span's in a frame
/// of one band), handing its rows to `sink` and adding its counts and times to `stats`.
fn camera_band(
    job: &Job<'_>,
    input: &crate::render::project::ProjectInput<'_>,
    plate: &Plate,
    region: Region,
    spill: &SpillSettings,
    stats: &mut RenderStats,
    sink: &mut dyn FrameSink,
) -> Result<(), RenderError> {
    let Job { settings, threads, budget, cancel, .. } = *job;
    let mut clock = Instant::now();
    let mut lap = |slot: &mut f64| {
        *slot += clock.elapsed().as_secs_f64();
        clock = Instant::now();
    };
    let (sorter, project_stats) = project_and_collect(input, budget, spill.clone())?;
    stats.project = stats.project + project_stats;
    lap(&mut stats.seconds.project);

    let sorted = sorter.finish();
    stats.sort = stats.sort + sorted.stats;
    lap(&mut stats.seconds.sort);

    let (tiles, band) = (input.tiles, input.span);
    let window = 2 * threads + 2;
    stats.fixed.rows_in_flight = (window as u64) * u64::from(region.width()) * u64::from(tiles.size) * 28;
    let mode = BlendMode { compositing: settings.compositing, skip_opaque_tiles: settings.skips.opaque_tiles };
    let rows = RowJob { sorted: &sorted, plate, tiles, span: band, region, mode, cancel };
    let blended = blend_rows(&rows, threads, window, sink)?;
    stats.tiles_with_hair += blended.tiles_with_hair;
    stats.fragments += blended.fragments;
    stats.nonfinite_values += blended.nonfinite;
    stats.records_skipped_opaque += blended.records_skipped;
    lap(&mut stats.seconds.blend);
    Ok(())
}

/// Runs the project stage, feeding a sorter on its own thread.
fn project_and_collect(
    input: &crate::render::project::ProjectInput<'_>,
    budget: MemoryBudget,
    spill: SpillSettings,
) -> Result<(Sorter, ProjectStats), RenderError> {
    let batch_bytes = (crate::render::project::BATCH_RECORDS * crate::render::record::RECORD_BYTES) as u64;
    let capacity = (budget.in_flight / batch_bytes).max(2) as usize;
    let (tx, rx) = crossbeam::channel::bounded::<Vec<Record>>(capacity);
    // Emptied batches go back to the workers; one that finds none allocates. A
    // batch is allocated only when none is spare, so there are never more than
    // the channel's, the sorter's and one per worker: what the plan counts.
    let (spare_tx, spare_rx) = crossbeam::channel::bounded::<Vec<Record>>(capacity);
    let mut sorter = Sorter::new(input.tiles.count(), budget.sort_buffer, spill);
    std::thread::scope(|scope| {
        let consumer = scope.spawn(move || -> Result<Sorter, RenderError> {
            for mut batch in rx {
                sorter.push(&batch)?;
                batch.clear();
                // A full pool frees the batch.
                let _ = spare_tx.try_send(batch);
                check(input.cancel)?;
            }
            Ok(sorter)
        });
        let emit = |batch: Vec<Record>| {
            tx.send(batch).map_err(|_| RenderError::Interrupted)?;
            Ok(spare_rx.try_recv().unwrap_or_else(|_| Vec::with_capacity(crate::render::project::BATCH_RECORDS)))
        };
        let projected = crate::render::project::project(input, &emit);
        drop(tx);
        let sorter = consumer.join().map_err(|_| RenderError::WorkerPanicked { stage: "sorter" })?;
        // The sorter's own error explains a failed hand-over, so it comes first.
        let sorter = sorter?;
        Ok((sorter, projected?))
    })
}

/// Blends every tile row of the span on `threads` workers and hands rows to `sink` in order.
fn blend_rows(
    job: &RowJob<'_>,
    threads: usize,
    window: usize,
    sink: &mut dyn FrameSink,
) -> Result<RowCounts, RenderError> {
    let span = job.span;
    let (tokens_tx, tokens_rx) = crossbeam::channel::bounded::<()>(window);
    for _ in 0..window {
        tokens_tx.send(()).expect("room for every token");
    }
    let (rows_tx, rows_rx) = crossbeam::channel::unbounded::<Result<(u32, TileRow, RowCounts), RenderError>>();
    let next_row = AtomicU32::new(0);
    let failed = AtomicBool::new(false);
    std::thread::scope(|scope| {
        for _ in 0..threads {
            let (tokens_rx, rows_tx, next_row, failed) = (tokens_rx.clone(), rows_tx.clone(), &next_row, &failed);
            scope.spawn(move || {
                while tokens_rx.recv().is_ok() && !failed.load(Ordering::Relaxed) {
                    // Counted from the span's first row, as the writer counts them.
                    let row = next_row.fetch_add(1, Ordering::Relaxed);
                    if row >= span.rows() {
                        break;
                    }
                    let result = check(job.cancel).and_then(|()| blend_row(span.ty0 + row, job));
                    if result.is_err() {
                        failed.store(true, Ordering::Relaxed);
                    }
                    if rows_tx.send(result.map(|(r, c)| (row, r, c))).is_err() {
                        break;
                    }
                }
            });
        }
        drop(rows_tx);
        let written = write_in_order(rows_rx, span.rows(), &tokens_tx, sink);
        failed.store(true, Ordering::Relaxed);
        // Wake workers waiting for a token so they see the end.
        for _ in 0..threads {
            let _ = tokens_tx.try_send(());
        }
        written
    })
}

/// What the blend workers read.
struct RowJob<'a> {
    sorted: &'a SortedRecords,
    plate: &'a Plate,
    tiles: Tiles,
    /// The tiles to blend, and the pixels of them to hand on.
    span: TileSpan,
    region: Region,
    mode: BlendMode,
    cancel: &'a CancelToken,
}

#[derive(Clone, Copy, Default)]
struct RowCounts {
    tiles_with_hair: u32,
    fragments: u64,
    nonfinite: u64,
    records_skipped: u64,
}

/// Receives rows in any order and hands them to the sink in order (the sink is
/// finished by the caller, after the frame's last band).
// Takes the receiver: when this returns (an error included) the channel closes,
// and the workers' sends fail instead of blocking.
#[allow(clippy::needless_pass_by_value)]
fn write_in_order(
    rows: crossbeam::channel::Receiver<Result<(u32, TileRow, RowCounts), RenderError>>,
    total: u32,
    tokens: &crossbeam::channel::Sender<()>,
    sink: &mut dyn FrameSink,
) -> Result<RowCounts, RenderError> {
    let mut waiting = std::collections::BTreeMap::new();
    let mut next = 0u32;
    let mut counts = RowCounts::default();
    while next < total {
        let Ok(received) = rows.recv() else {
            return Err(RenderError::BlendStopped);
        };
        let (index, row, c) = received?;
        waiting.insert(index, row);
        counts.tiles_with_hair += c.tiles_with_hair;
        counts.fragments += c.fragments;
        counts.nonfinite += c.nonfinite;
        counts.records_skipped += c.records_skipped;
        while let Some(row) = waiting.remove(&next) {
            sink.row(row)?;
            next += 1;
            let _ = tokens.try_send(());
        }
    }
    Ok(counts)
}

/// Blends the span's tiles of one tile row from the merged record stream; the row
/// handed on is their pixels inside the region.
fn blend_row(row: u32, job: &RowJob<'_>) -> Result<(TileRow, RowCounts), RenderError> {
    let RowJob { sorted, plate, tiles, span, region, mode, .. } = *job;
    let (t0, t1) = (row * tiles.columns + span.tx0, row * tiles.columns + span.tx1);
    let y0 = (row * tiles.size).max(region.y0);
    let y1 = ((row + 1) * tiles.size).min(tiles.height).min(region.y1);
    let (w, x0) = (region.width() as usize, region.x0 as usize);
    let n = w * (y1 - y0) as usize;
    let mut scene_depth = Vec::with_capacity(n);
    for y in y0..y1 {
        let at = y as usize * tiles.width as usize + x0;
        scene_depth.extend_from_slice(&plate.depth[at..at + w]);
    }
    let mut out = TileRow {
        y0,
        y1,
        planes: Planes {
            rgba: vec![[0.0; 4]; n],
            hair_alpha: vec![0.0; n],
            hair_depth: vec![f32::INFINITY; n],
            scene_depth,
        },
    };
    let mut counts = RowCounts::default();
    let mut merge = sorted.merge(t0..t1)?;
    let mut next = merge.next_record()?;
    for t in t0..t1 {
        let mut blender = TileBlender::new(tiles.rect(t), plate, mode);
        let mut any = false;
        while let Some(r) = next.filter(|r| key_tile(r.key) == t) {
            blender.push(&r);
            any = true;
            next = merge.next_record()?;
        }
        counts.tiles_with_hair += u32::from(any);
        let tile = blender.finish();
        counts.fragments += tile.fragments;
        counts.records_skipped += tile.records_skipped;
        // The tile's columns and lines inside the region (all of them in a whole frame).
        let tw = tile.width() as usize;
        let (cx0, cx1) = (tile.rect.x0.max(region.x0) as usize, tile.rect.x1.min(region.x1) as usize);
        for y in tile.rect.y0.max(y0)..tile.rect.y1.min(y1) {
            let dst = (y - y0) as usize * w + cx0 - x0;
            let from = (y - tile.rect.y0) as usize * tw + cx0 - tile.rect.x0 as usize;
            let (src, tw) = (from..from + cx1 - cx0, cx1 - cx0);
            out.planes.rgba[dst..dst + tw].copy_from_slice(&tile.rgba[src.clone()]);
            out.planes.hair_alpha[dst..dst + tw].copy_from_slice(&tile.hair_alpha[src.clone()]);
            out.planes.hair_depth[dst..dst + tw].copy_from_slice(&tile.hair_depth[src]);
        }
    }
    counts.nonfinite = crate::image::zero_nonfinite(&mut out.planes.rgba, &mut out.planes.hair_alpha);
    Ok((out, counts))
}

/// Writes every composite shadow buffer as `<dir>/<light>[.<face>].exr`.
fn write_shadow_maps(
    dir: &std::path::Path,
    scene: &Scene,
    shadows: &[Option<crate::render::shadow::LightShadow>],
) -> Result<(), RenderError> {
    std::fs::create_dir_all(dir).map_err(crate::error::IoError::at(dir)).map_err(ImageError::from)?;
    let render_from_world = crate::render::setup::render_from_world(scene.camera.origin);
    for (light, shadow) in scene.lights.iter().zip(shadows) {
        let Some(shadow) = shadow else { continue };
        for (face, map) in shadow.maps.iter().enumerate() {
            let name = if shadow.maps.len() == 1 {
                format!("{}.exr", light.name)
            } else {
                format!("{}.{face}.exr", light.name)
            };
            let view_from_world = map.view.view_from_render.as_dmat4() * render_from_world;
            crate::image::write_depth_map(
                &dir.join(name),
                map.view.width,
                map.view.height,
                &map.composite,
                &view_from_world,
                &(map.ndc_from_view() * view_from_world),
            )?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec2;

    fn row_of(y0: u32, y1: u32, width: usize) -> TileRow {
        let n = width * (y1 - y0) as usize;
        TileRow {
            y0,
            y1,
            planes: Planes {
                rgba: vec![[0.0; 4]; n],
                hair_alpha: vec![0.0; n],
                hair_depth: vec![f32::INFINITY; n],
                scene_depth: vec![f32::INFINITY; n],
            },
        }
    }

    #[test]
    fn sanitize_zeroes_and_counts_only_non_finite_colour_and_alpha() {
        let mut row = row_of(0, 1, 3);
        row.planes.rgba =
            vec![[0.5, f32::NAN, 1.0, 1.0], [f32::INFINITY, 0.25, f32::NEG_INFINITY, 0.5], [0.1, 0.2, 0.3, 0.4]];
        row.planes.hair_alpha = vec![0.5, f32::NAN, 1.0];
        row.planes.hair_depth = vec![f32::INFINITY, 2.0, f32::INFINITY];
        assert_eq!(crate::image::zero_nonfinite(&mut row.planes.rgba, &mut row.planes.hair_alpha), 4);
        assert_eq!(row.planes.rgba, vec![[0.5, 0.0, 1.0, 1.0], [0.0, 0.25, 0.0, 0.5], [0.1, 0.2, 0.3, 0.4]]);
        assert_eq!(row.planes.hair_alpha, vec![0.5, 0.0, 1.0]);
        assert_eq!(row.planes.hair_depth, vec![f32::INFINITY, 2.0, f32::INFINITY], "no hair stays at infinite depth");
    }

    /// A sink that records the rows it gets.
    #[derive(Default)]
    struct Rows {
        y0s: Vec<u32>,
        finished: u32,
    }

    impl FrameSink for Rows {
        fn start(&mut self, _: &crate::camera::Camera) -> Result<(), ImageError> {
            Ok(())
        }
        fn row(&mut self, row: TileRow) -> Result<(), ImageError> {
            assert_eq!(self.finished, 0, "a row after the finish");
            self.y0s.push(row.y0);
            Ok(())
        }
        fn finish(&mut self) -> Result<(), ImageError> {
            self.finished += 1;
            Ok(())
        }
    }

    fn counts(k: u32) -> RowCounts {
        RowCounts {
            tiles_with_hair: k,
            fragments: 10 * u64::from(k),
            nonfinite: 100 * u64::from(k),
            records_skipped: 1000 * u64::from(k),
        }
    }

    #[test]
    fn rows_arriving_out_of_order_reach_the_sink_in_order_with_their_counts_summed() {
        let (tx, rx) = crossbeam::channel::unbounded();
        let (tokens_tx, tokens_rx) = crossbeam::channel::bounded(8);
        for i in [2u32, 0, 3, 1] {
            tx.send(Ok((i, row_of(4 * i, 4 * i + 4, 2), counts(i + 1)))).unwrap();
        }
        let mut sink = Rows::default();
        let c = write_in_order(rx, 4, &tokens_tx, &mut sink).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(sink.y0s, [0, 4, 8, 12]);
        assert_eq!(sink.finished, 0, "the sink is finished after the last band, by the caller");
        assert_eq!((c.tiles_with_hair, c.fragments, c.nonfinite, c.records_skipped), (10, 100, 1000, 10_000));
        assert_eq!(tokens_rx.try_iter().count(), 4, "a token back for every row written");
    }

    #[test]
    fn a_failed_row_ends_the_writing_before_the_rows_after_it_and_the_finish() {
        let (tx, rx) = crossbeam::channel::unbounded();
        let (tokens_tx, tokens_rx) = crossbeam::channel::bounded(8);
        tx.send(Ok((1, row_of(4, 8, 2), counts(1)))).unwrap();
        tx.send(Err(RenderError::WorkerPanicked { stage: "row 0" })).unwrap();
        tx.send(Ok((0, row_of(0, 4, 2), counts(1)))).unwrap();
        let mut sink = Rows::default();
        let e = write_in_order(rx, 2, &tokens_tx, &mut sink).err().expect("the row's error comes through");
        assert_eq!(e.to_string(), "the row 0 thread panicked");
        assert_eq!((sink.y0s.len(), sink.finished, tokens_rx.try_iter().count()), (0, 0, 0));
    }

    #[test]
    fn workers_that_stop_before_the_last_row_are_an_error_not_a_short_frame() {
        let (tx, rx) = crossbeam::channel::unbounded();
        let (tokens_tx, _tokens_rx) = crossbeam::channel::bounded(8);
        tx.send(Ok((0, row_of(0, 4, 2), counts(1)))).unwrap();
        drop(tx);
        let mut sink = Rows::default();
        let e = write_in_order(rx, 2, &tokens_tx, &mut sink).err().expect("a row is missing");
        assert!(e.to_string().contains("stopped early"), "{e}");
        assert_eq!((sink.y0s, sink.finished), (vec![0], 0));
    }

    /// A thin horizontal record across `tile` on line `y`, at `depth`.
    fn record(tiles: Tiles, tile: u32, y: f32, depth: f32, colour: [f32; 3]) -> Record {
        let r = tiles.rect(tile);
        let d = crate::render::record::Drawn {
            p0: Vec2::new(r.x0 as f32 + 0.5, y),
            p1: Vec2::new(r.x1 as f32 - 0.5, y),
            inv_z0: 1.0 / depth,
            inv_z1: 1.0 / depth,
            h0: 0.25,
            h1: 0.25,
            c0: colour.into(),
            c1: colour.into(),
            first: false,
        };
        Record::new(tile, tiles.origin(tile), &d, true)
    }

    #[test]
    fn a_blended_row_is_its_tiles_blended_one_by_one_and_put_in_place() {
        // 20×12 pixels in tiles of 8: three columns (the last 4 wide), two rows (the last 4 high).
        let tiles = Tiles::new(20, 12, 8).unwrap();
        let mut plate = Plate::uniform(20, 12, [0.1, 0.2, 0.3, 1.0]);
        for (i, d) in plate.depth.iter_mut().enumerate() {
            *d = 10.0 + i as f32;
        }
        let records = [
            record(tiles, 3, 9.5, 2.0, [1.0, 0.0, 0.0]),
            record(tiles, 3, 9.5, 1.0, [0.0, 0.0, 1.0]),
            record(tiles, 5, 10.5, 1.5, [0.0, 1.0, 0.0]),
            record(tiles, 0, 2.5, 1.0, [1.0, 1.0, 1.0]),
        ];
        let spill = SpillSettings { dir: std::env::temp_dir(), limit: None };
        let mut sorter = Sorter::new(tiles.count(), 1 << 20, spill);
        sorter.push(&records).unwrap();
        let sorted = sorter.finish();
        let mode = BlendMode { compositing: Compositing::Over, skip_opaque_tiles: true };
        let cancel = CancelToken::new();
        let (region, span) = (Region::whole(20, 12), tiles.span(Region::whole(20, 12)));
        let job = RowJob { sorted: &sorted, plate: &plate, tiles, span, region, mode, cancel: &cancel };
        let (row, counts) = blend_row(1, &job).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((row.y0, row.y1, row.planes.rgba.len()), (8, 12, 20 * 4));
        assert_eq!(row.planes.scene_depth, plate.depth[8 * 20..12 * 20]);
        assert_eq!(counts.tiles_with_hair, 2, "tiles 3 and 5; tile 0's record is the other row's");
        // Each tile as a blender makes it alone from its records, far to near.
        let mut fragments = 0;
        for (t, own) in [(3, &records[..2]), (4, &records[..0]), (5, &records[2..3])] {
            let mut blender = TileBlender::new(tiles.rect(t), &plate, mode);
            for r in own {
                blender.push(r);
            }
            let tile = blender.finish();
            fragments += tile.fragments;
            for y in tile.rect.y0..tile.rect.y1 {
                for x in tile.rect.x0..tile.rect.x1 {
                    let i = ((y - 8) * 20 + x) as usize;
                    let k = ((y - tile.rect.y0) * tile.width() + x - tile.rect.x0) as usize;
                    assert_eq!(row.planes.rgba[i], tile.rgba[k], "pixel ({x}, {y})");
                    assert_eq!(
                        (row.planes.hair_alpha[i], row.planes.hair_depth[i]),
                        (tile.hair_alpha[k], tile.hair_depth[k])
                    );
                }
            }
        }
        assert_eq!(counts.fragments, fragments);
        assert!(
            row.planes.hair_alpha[(10 - 8) * 20 + 18] > 0.0 && row.planes.hair_alpha[20 + 4] > 0.0,
            "both records drew"
        );
        assert_eq!(row.planes.hair_alpha[20 + 12], 0.0, "tile 4 has none");
    }

    #[test]
    fn a_cancelled_render_stops_and_the_next_render_in_the_process_runs() {
        let text = "[[hair]]\ngenerate = { preset = \"tiny\" }\n";
        let scene = crate::scene::parse(text, std::path::Path::new("tiny.toml")).unwrap();
        let settings = super::RenderSettings { threads: Some(1), ..Default::default() };
        let cancelled = CancelToken::new();
        cancelled.cancel();
        let mut sink = crate::image::sink::FrameAssembler::default();
        let err = super::render(&scene, &settings, None, &mut sink, &cancelled).unwrap_err();
        assert!(matches!(err, RenderError::Interrupted), "{err}");
        assert!(sink.into_frame().is_none_or(|f| f.hair_alpha.iter().all(|&a| a == 0.0)));
        // The token was this render's own: the next one, with a fresh token, runs.
        let (frame, stats) = super::render_frame(&scene, &settings).unwrap();
        assert!(stats.fragments > 0 && frame.hair_alpha.iter().any(|&a| a > 0.0));
    }
}
