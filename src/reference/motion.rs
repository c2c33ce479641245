//! Motion blur in the reference: each pixel sample traced at its own time.
//!
//! Input: the scenes of one frame at `M` fixed times within the shutter
//! ([`crate::scene::AnimatedScene::shutter_scenes`] with `M` = [`times_for`]`(spp)`,
//! the centres of `M` equal parts of the shutter), and the reference settings.
//! Output: the frame and its stats, as [`super::render`] gives them.
//!
//! Method: sample `s` of pixel `(x, y)` is traced at time `(s + o) mod M`, where
//! `o` is a hash of the pixel: with `spp` a multiple of `M`, every pixel spends the
//! same number of samples at each time (stratified in time per pixel), and the
//! pixel's jittered positions are dealt to the times in a different order from pixel
//! to pixel. The times are traced one after another: one world (tubes, triangles,
//! their BVHs, in that time's render space) is built, every pixel traces its samples
//! of that time, and the world is dropped, so memory stays one world's. Each part
//! is a sum over its samples divided by `spp`; the parts add up in time order
//! (colour, `hair_alpha`), the depths take the minimum over the times (the fast
//! path's convention, [`crate::render::motion`]).
//!
//! Rejected: a BVH per sample (a rebuild per ray) or a 4D (space-time) BVH — the
//! first costs `spp` builds per pixel, the second a new traversal beside the other
//! helper's; `M` fixed times cost `M` builds per frame, and with `M = min(spp, 64)`
//! the reference's time quantization is well below the fast path's (8 samples).
//!
//! Invariants: deterministic, as [`super::render`]; one scene renders exactly as
//! [`super::render`] does. A cancel token stops it at the next row of pixels
//! ([`render_blurred_cancellable`], what `hairblend render --reference` of a
//! sequence calls, frame by frame).

use super::{CameraRays, PixelOut, ReferenceError, ReferenceSettings, ReferenceStats, Scratch, World, hash};
use crate::cancel::CancelToken;
use crate::image::Frame;
use crate::render::setup::FrameSetup;
use crate::scene::Scene;
use rayon::prelude::*;
use std::time::Instant;

/// How many times the reference traces a blurred frame at: `min(spp, 64)`.
pub fn times_for(spp: u32) -> u32 {
    spp.clamp(1, 64)
}

/// The reference image of the frame whose times within the shutter are `scenes`
/// (one scene: [`super::render`]; none: [`ReferenceError::NoScenes`]).
pub fn render_blurred(
    scenes: &[Scene],
    settings: &ReferenceSettings,
) -> Result<(Frame, ReferenceStats), ReferenceError> {
    render_blurred_cancellable(scenes, settings, &CancelToken::new())
}

/// [`render_blurred`], stopping with [`ReferenceError::Interrupted`] at the next
/// row of pixels once `cancel` is set (as [`super::render_cancellable`]).
pub fn render_blurred_cancellable(
    scenes: &[Scene],
    settings: &ReferenceSettings,
    cancel: &CancelToken,
) -> Result<(Frame, ReferenceStats), ReferenceError> {
    match scenes {
        [] => Err(ReferenceError::NoScenes),
        [one] => super::render_cancellable(one, settings, cancel),
        _ => {
            let (pool, threads) = super::checked_pool(settings)?;
            pool.install(|| on_pool(scenes, settings, threads, cancel))
        }
    }
}

fn on_pool(
    scenes: &[Scene],
    settings: &ReferenceSettings,
    threads: usize,
    cancel: &CancelToken,
) -> Result<(Frame, ReferenceStats), ReferenceError> {
    let start = Instant::now();
    let m = scenes.len();
    let mut frame: Option<Frame> = None;
    let mut stats = ReferenceStats { spp: settings.spp, threads, ..Default::default() };
    for (slot, scene) in scenes.iter().enumerate() {
        let t = Instant::now();
        let setup = FrameSetup::new(scene);
        let world = World::build(&setup, settings.light_radius, settings.max_bounces)?;
        stats.seconds.build += t.elapsed().as_secs_f64();
        stats.segments = stats.segments.max(world.tubes.len() as u64);
        stats.triangles = stats.triangles.max(world.tris.len() as u64);
        stats.bvh_nodes = stats.bvh_nodes.max((world.hair_bvh.node_count() + world.tri_bvh.node_count()) as u64);
        let t = Instant::now();
        let camera = CameraRays::new(&setup);
        let (w, h) = (setup.camera.width, setup.camera.height);
        let rows: Vec<(Vec<PixelOut>, u64)> = (0..h)
            .into_par_iter()
            .map_init(Scratch::default, |scratch, y| {
                let mut rays = 0u64;
                if cancel.is_cancelled() {
                    return (Vec::new(), 0);
                }
                let row = (0..w)
                    .map(|x| {
                        let offset = (hash(u64::from(y) << 32 | u64::from(x), 0x6d6f_7469_6f6e) % m as u64) as usize;
                        let keep = |s: usize| (s + offset) % m == slot;
                        world.pixel(&camera, x, y, (settings.spp, &keep), scratch, &mut rays)
                    })
                    .collect();
                (row, rays)
            })
            .collect();
        if cancel.is_cancelled() {
            return Err(ReferenceError::Interrupted);
        }
        let f = frame.get_or_insert_with(|| Frame {
            width: w,
            height: h,
            rgba: vec![[0.0; 4]; w as usize * h as usize],
            scene_depth: vec![f32::INFINITY; w as usize * h as usize],
            hair_alpha: vec![0.0; w as usize * h as usize],
            hair_depth: vec![f32::INFINITY; w as usize * h as usize],
            camera: setup.camera.clone(),
        });
        if slot == m / 2 {
            f.camera = setup.camera.clone();
        }
        let pixels = rows.into_iter().flat_map(|(row, rays)| {
            stats.shadow_rays += rays;
            row
        });
        for (k, p) in pixels.enumerate().take(f.rgba.len()) {
            for (sum, v) in f.rgba[k].iter_mut().zip(p.rgba) {
                *sum += v;
            }
            f.hair_alpha[k] += p.hair_alpha;
            f.hair_depth[k] = f.hair_depth[k].min(p.hair_depth);
            f.scene_depth[k] = f.scene_depth[k].min(p.scene_depth);
        }
        stats.seconds.trace += t.elapsed().as_secs_f64();
    }
    let mut frame = frame.ok_or(ReferenceError::NoScenes)?;
    (stats.width, stats.height) = (frame.width, frame.height);
    let n = frame.rgba.len() as u64;
    stats.primary_rays = n * (u64::from(settings.spp) + m as u64);
    stats.nonfinite_values = crate::image::zero_nonfinite(&mut frame.rgba, &mut frame.hair_alpha);
    stats.seconds.total = start.elapsed().as_secs_f64();
    Ok((frame, stats))
}
