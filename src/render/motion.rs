//! Motion blur in the fast path: a frame as the mean of its sub-frames.
//!
//! Input: the scenes of one frame at its shutter's sample times
//! ([`crate::scene::AnimatedScene::blur_scenes`]: fixed times, the centres of equal
//! parts of the shutter), the settings, an optional [`FrameCache`] and the sink.
//! Output: the frame streamed into the sink, and the stats of its sub-frames
//! (their stage seconds, fragments and reused shadow maps summed).
//!
//! Method: each sub-frame is rendered through [`render`] into an accumulator,
//! which sums premultiplied colour, `hair_alpha` (in f64, in sample order) and takes
//! the minimum of the two depth planes (the nearest hair, or object, seen at any time
//! in the shutter: a depth cannot be averaged between a strand and the background's
//! far depth); then the mean is streamed into the sink in bands of a tile row.
//! One scene is rendered straight into the sink, so a frame whose shutter is closed
//! or in which nothing moves is bit-identical to the frame without `shutter`. The
//! output camera (the EXR header's) is the middle sample's.
//!
//! Invariants: deterministic — the sub-frames are deterministic and are summed in
//! a fixed order, so the frame does not depend on threads, tiles or budget.
//! Sub-frames share shadow buffers through the cache ([`crate::render::reuse`]):
//! a camera move rebuilds no shadow after the first sample, a moving light or moving
//! hair rebuilds them per sample. Without a cache given, one is made for the frame
//! (so every sub-frame's shadows are fitted to the whole scene, as in a sequence).
//!
//! Cost: `n` renders per frame, plus [`ACCUMULATOR_BYTES`] per pixel of accumulator
//! (in each sub-frame's memory plan, `Kind::BlurAccumulator`). Rejected: blurring in the
//! blender (per-fragment times, as in stochastic rasterization), which would touch
//! every stage for one feature and lose *over*'s exact per-tile order.

use crate::camera::Camera;
use crate::cancel::CancelToken;
use crate::image::region::Region;
use crate::image::sink::{FrameSink, TileRow};
use crate::image::{ImageError, Planes};
use crate::render::error::RenderError;
use crate::render::reuse::FrameCache;
use crate::render::settings::RenderSettings;
use crate::render::{RenderStats, render};
use crate::scene::Scene;

/// Renders the mean of `scenes` (the sub-frames of one frame) into `sink`; one
/// scene renders as [`render`] does; none renders nothing (default stats).
pub fn render_blurred(
    scenes: &[Scene],
    settings: &RenderSettings,
    cache: Option<&mut FrameCache>,
    sink: &mut dyn FrameSink,
    cancel: &CancelToken,
) -> Result<RenderStats, RenderError> {
    match scenes {
        [] => Ok(RenderStats::default()),
        [one] => render(one, settings, cache, sink, cancel),
        _ => {
            let start = std::time::Instant::now();
            let mut own = FrameCache::new(true);
            let cache = cache.unwrap_or(&mut own);
            let mut acc = Accumulator::default();
            let mut stats: Option<RenderStats> = None;
            let sub_frame = RenderSettings { blur_sub_frame: true, ..settings.clone() };
            for (i, scene) in scenes.iter().enumerate() {
                acc.sample = i;
                acc.middle = scenes.len() / 2;
                let s = render(scene, &sub_frame, Some(&mut *cache), &mut acc, cancel)?;
                stats = Some(match stats {
                    None => s,
                    Some(total) => add(total, &s),
                });
            }
            acc.emit(scenes.len(), settings.tile_size.max(1), sink)?;
            let mut stats = stats.unwrap_or_default();
            stats.seconds.total = start.elapsed().as_secs_f64();
            Ok(stats)
        }
    }
}

/// `total` with `s`'s per-stage seconds, fragments and counts added.
fn add(mut total: RenderStats, s: &RenderStats) -> RenderStats {
    let (t, u) = (&mut total.seconds, &s.seconds);
    t.setup += u.setup;
    t.cull += u.cull;
    t.shadow += u.shadow;
    t.scene += u.scene;
    t.project += u.project;
    t.sort += u.sort;
    t.blend += u.blend;
    total.fragments += s.fragments;
    total.shadow_maps_reused += s.shadow_maps_reused;
    total.nonfinite_values += s.nonfinite_values;
    total.project.segments_drawn = total.project.segments_drawn.max(s.project.segments_drawn);
    total
}

/// Bytes per pixel of the [`Accumulator`]: colour and hair alpha in `f64`, the two
/// depths in `f32`.
pub const ACCUMULATOR_BYTES: u64 = 4 * 8 + 8 + 2 * 4;

/// Sums the sub-frames' rows.
#[derive(Default)]
struct Accumulator {
    /// The sub-frame being rendered, and the one whose camera the frame keeps.
    sample: usize,
    middle: usize,
    camera: Option<(Camera, Region)>,
    /// Pixels of the current sub-frame received so far.
    cursor: usize,
    rgba: Vec<[f64; 4]>,
    hair_alpha: Vec<f64>,
    hair_depth: Vec<f32>,
    scene_depth: Vec<f32>,
}

impl FrameSink for Accumulator {
    fn start(&mut self, camera: &Camera) -> Result<(), ImageError> {
        self.start_region(camera, Region::whole(camera.width, camera.height))
    }

    fn start_region(&mut self, camera: &Camera, region: Region) -> Result<(), ImageError> {
        self.cursor = 0;
        if self.sample == 0 {
            let n = region.width() as usize * region.height() as usize;
            self.rgba = vec![[0.0; 4]; n];
            self.hair_alpha = vec![0.0; n];
            self.hair_depth = vec![f32::INFINITY; n];
            self.scene_depth = vec![f32::INFINITY; n];
        }
        if self.sample == 0 || self.sample == self.middle {
            self.camera = Some((camera.clone(), region));
        }
        Ok(())
    }

    fn row(&mut self, row: TileRow) -> Result<(), ImageError> {
        let p = &row.planes;
        let at = self.cursor;
        let end = (at + p.len()).min(self.rgba.len());
        for (i, k) in (at..end).enumerate() {
            for (sum, v) in self.rgba[k].iter_mut().zip(p.rgba[i]) {
                *sum += f64::from(v);
            }
            self.hair_alpha[k] += f64::from(p.hair_alpha[i]);
            self.hair_depth[k] = self.hair_depth[k].min(p.hair_depth[i]);
            self.scene_depth[k] = self.scene_depth[k].min(p.scene_depth[i]);
        }
        self.cursor = end;
        Ok(())
    }

    fn finish(&mut self) -> Result<(), ImageError> {
        Ok(())
    }
}

impl Accumulator {
    /// Streams the mean of `n` sub-frames into `sink`, `band` lines a row.
    fn emit(&self, n: usize, band: u32, sink: &mut dyn FrameSink) -> Result<(), ImageError> {
        let Some((camera, region)) = &self.camera else { return Ok(()) };
        sink.start_region(camera, *region)?;
        let inv = 1.0 / n as f64;
        let (w, h) = (region.width() as usize, region.height());
        let mut y = 0;
        while y < h {
            let y1 = (y + band).min(h);
            let range = y as usize * w..y1 as usize * w;
            let planes = Planes {
                rgba: self.rgba[range.clone()].iter().map(|c| c.map(|v| (v * inv) as f32)).collect(),
                hair_alpha: self.hair_alpha[range.clone()].iter().map(|&a| (a * inv) as f32).collect(),
                hair_depth: self.hair_depth[range.clone()].to_vec(),
                scene_depth: self.scene_depth[range].to_vec(),
            };
            sink.row(TileRow { y0: region.y0 + y, y1: region.y0 + y1, planes })?;
            y = y1;
        }
        sink.finish()
    }
}
