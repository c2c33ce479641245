//! The frame pipeline: scene → shadows → plate → projected records → sorted → blended tiles.
//!
//! Input: a [`Scene`] and [`RenderSettings`]. Output: a [`Frame`] in memory and its
//! [`RenderStats`]. Each stage is its own module; this one only sequences them,
//! times them and runs them on a thread pool of the requested size. The image does
//! not depend on the thread count or the tile size: every stage either writes
//! disjoint outputs or merges with an order-independent operation, and hair
//! fragments compose in the total order of [`crate::record::Record::order`].

use crate::blend::{Compositing, TileImage, blend_tile};
use crate::output::{Frame, ImageError};
use crate::plate::Plate;
use crate::project::{ProjectStats, Tiles};
use crate::scene::Scene;
use crate::setup::FrameSetup;
use crate::shadow::ShadowStats;
use rayon::prelude::*;
use std::path::PathBuf;
use std::time::Instant;

/// How to render (everything that is not the scene).
#[derive(Clone, Debug, PartialEq)]
pub struct RenderSettings {
    /// Worker threads; `None` uses every core.
    pub threads: Option<usize>,
    /// Side of a square tile in pixels.
    pub tile_size: u32,
    pub compositing: Compositing,
    /// Composite onto this EXR instead of rendering the scene's objects.
    pub plate: Option<PathBuf>,
    /// Write each light's composite shadow buffer into this folder.
    pub shadow_maps: Option<PathBuf>,
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            threads: None,
            tile_size: 32,
            compositing: Compositing::Over,
            plate: None,
            shadow_maps: None,
        }
    }
}

/// An error rendering a frame.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error(transparent)]
    Hair(#[from] crate::format::FormatError),
    #[error(transparent)]
    Image(#[from] ImageError),
    #[error("{0}")]
    Settings(String),
}

/// Seconds spent in each stage.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct StageSeconds {
    pub setup: f64,
    pub shadow: f64,
    pub scene: f64,
    pub project: f64,
    pub sort: f64,
    pub blend: f64,
    pub write: f64,
    pub total: f64,
}

/// What a render did.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct RenderStats {
    pub width: u32,
    pub height: u32,
    pub threads: usize,
    pub seconds: StageSeconds,
    pub shadow: ShadowStats,
    pub project: ProjectStats,
    pub tiles: u32,
    pub tiles_with_hair: u32,
    pub fragments: u64,
    /// Output values that were not finite and were replaced (should stay 0).
    pub nonfinite_values: u64,
    /// Shadow buffers taken from the previous frame instead of built
    /// ([`render_with_cache`]).
    pub shadow_maps_reused: u32,
}

/// Renders one frame of `scene`.
pub fn render(
    scene: &Scene,
    settings: &RenderSettings,
) -> Result<(Frame, RenderStats), RenderError> {
    let (pool, threads) = thread_pool(settings)?;
    pool.install(|| render_on_pool(scene, settings, threads, None))
}

/// Renders one frame of a sequence, reusing from `cache` what the previous frame
/// left there (shadow buffers, while lights and geometry are unchanged; see
/// [`crate::reuse`]). The image depends only on the scene and the settings, not on
/// what is cached; its shadow buffers are fitted to the whole scene rather than
/// to the camera, so it can differ from [`render`]'s still in shadow sharpness.
pub fn render_with_cache(
    scene: &Scene,
    settings: &RenderSettings,
    cache: &mut crate::reuse::FrameCache,
) -> Result<(Frame, RenderStats), RenderError> {
    let (pool, threads) = thread_pool(settings)?;
    pool.install(|| render_on_pool(scene, settings, threads, Some(cache)))
}

/// A pool of the requested size, and that size.
fn thread_pool(settings: &RenderSettings) -> Result<(rayon::ThreadPool, usize), RenderError> {
    let threads = settings
        .threads
        .unwrap_or_else(rayon::current_num_threads)
        .max(1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| RenderError::Settings(format!("cannot start {threads} threads: {e}")))?;
    Ok((pool, threads))
}

fn render_on_pool(
    scene: &Scene,
    settings: &RenderSettings,
    threads: usize,
    cache: Option<&mut crate::reuse::FrameCache>,
) -> Result<(Frame, RenderStats), RenderError> {
    let start = Instant::now();
    let mut stats = RenderStats {
        threads,
        ..Default::default()
    };
    let mut clock = Instant::now();
    let mut lap = |slot: &mut f64| {
        *slot = clock.elapsed().as_secs_f64();
        clock = Instant::now();
    };
    let plate_file = settings.plate.clone().or_else(|| scene.plate.clone());
    let loaded = plate_file
        .as_deref()
        .map(crate::output::read_plate)
        .transpose()?;
    let mut scene = scene.clone();
    if let Some(l) = &loaded {
        if let Some(c) = &l.camera {
            scene.camera = c.clone();
        }
        scene.camera.width = l.plate.width;
        scene.camera.height = l.plate.height;
    }
    let setup = FrameSetup::new(&scene);
    let (w, h) = (setup.camera.width, setup.camera.height);
    stats.width = w;
    stats.height = h;
    lap(&mut stats.seconds.setup);

    let shadow_settings: Vec<_> = scene.lights.iter().map(|l| l.shadow.clone()).collect();
    let built;
    let shadows = match cache {
        None => {
            built = crate::shadow::build(&setup, &shadow_settings, &mut stats.shadow)?;
            &built[..]
        }
        Some(cache) => {
            stats.shadow_maps_reused =
                cache.prepare(&scene, &shadow_settings, &mut stats.shadow)?;
            cache.shadows()
        }
    };
    if let Some(dir) = &settings.shadow_maps {
        write_shadow_maps(dir, &scene, shadows)?;
    }
    lap(&mut stats.seconds.shadow);

    let plate = match loaded {
        Some(l) => l.plate,
        None => crate::plate::render(&setup, shadows),
    };
    lap(&mut stats.seconds.scene);

    let tiles = Tiles::new(w, h, settings.tile_size);
    let (mut records, project_stats) = crate::project::project(&setup, shadows, tiles)?;
    stats.project = project_stats;
    lap(&mut stats.seconds.project);

    crate::sort::sort_records(&mut records);
    let ranges = crate::sort::tile_ranges(&records, tiles.count());
    lap(&mut stats.seconds.sort);

    let images: Vec<TileImage> = (0..tiles.count())
        .into_par_iter()
        .map(|t| {
            blend_tile(
                tiles.rect(t),
                &records[ranges[t as usize].clone()],
                &plate,
                settings.compositing,
            )
        })
        .collect();
    stats.tiles = tiles.count();
    stats.tiles_with_hair = ranges.iter().filter(|r| !r.is_empty()).count() as u32;
    stats.fragments = images.iter().map(|t| t.fragments).sum();
    let mut frame = assemble(&setup, &plate, &images);
    stats.nonfinite_values = sanitize(&mut frame);
    lap(&mut stats.seconds.blend);
    stats.seconds.total = start.elapsed().as_secs_f64();
    Ok((frame, stats))
}

/// Copies finished tiles into a full frame.
fn assemble(setup: &FrameSetup<'_>, plate: &Plate, tiles: &[TileImage]) -> Frame {
    let (w, h) = (plate.width, plate.height);
    let n = w as usize * h as usize;
    let mut frame = Frame {
        width: w,
        height: h,
        rgba: vec![[0.0; 4]; n],
        scene_depth: plate.depth.clone(),
        hair_alpha: vec![0.0; n],
        hair_depth: vec![f32::INFINITY; n],
        camera: setup.camera.clone(),
    };
    for t in tiles {
        let tw = t.width() as usize;
        for (row, y) in (t.rect.y0..t.rect.y1).enumerate() {
            let at = (y * w + t.rect.x0) as usize;
            let src = row * tw..(row + 1) * tw;
            frame.rgba[at..at + tw].copy_from_slice(&t.rgba[src.clone()]);
            frame.hair_alpha[at..at + tw].copy_from_slice(&t.hair_alpha[src.clone()]);
            frame.hair_depth[at..at + tw].copy_from_slice(&t.hair_depth[src]);
        }
    }
    frame
}

/// Replaces non-finite colour and alpha by 0 (a last guard; counted, should never fire).
fn sanitize(frame: &mut Frame) -> u64 {
    let mut count = 0;
    for v in frame
        .rgba
        .iter_mut()
        .flatten()
        .chain(frame.hair_alpha.iter_mut())
    {
        if !v.is_finite() {
            *v = 0.0;
            count += 1;
        }
    }
    count
}

/// Writes every composite shadow buffer as `<dir>/<light>[.<face>].exr`.
fn write_shadow_maps(
    dir: &std::path::Path,
    scene: &Scene,
    shadows: &[Option<crate::shadow::LightShadow>],
) -> Result<(), RenderError> {
    std::fs::create_dir_all(dir).map_err(|source| ImageError::Io {
        path: dir.into(),
        source,
    })?;
    let render_from_world = crate::setup::render_from_world(scene.camera.origin);
    for (light, shadow) in scene.lights.iter().zip(shadows) {
        let Some(shadow) = shadow else { continue };
        for (face, map) in shadow.maps.iter().enumerate() {
            let name = if shadow.maps.len() == 1 {
                format!("{}.exr", light.name)
            } else {
                format!("{}.{face}.exr", light.name)
            };
            let view_from_world = map.view.view_from_render.as_dmat4() * render_from_world;
            crate::output::write_depth_map(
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
