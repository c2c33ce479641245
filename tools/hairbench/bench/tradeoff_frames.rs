//! The scenes `hairbench tradeoff` renders: the measured frame ([`Shot`]: the
//! scene's first, at the times of its shutter when it has one), the fast path's
//! frame of them ([`render_scenes`]) and the hair cut finer ([`subdivided`]).
//!
//! Input: the scene text and the size overrides. Output: [`Scene`]s, one per
//! time (one without a shutter, or where nothing moves within it, which renders
//! bit-identically to the still). Cost: per time, what
//! [`AnimatedScene::shutter_scenes`] costs (a mixed segment file per layer with
//! per-frame caches); a subdivision writes one in-memory segment file per layer.

use hairblend::image::Frame;
use hairblend::ingest::format::{RadiusSpec, SegmentFile, SegmentFileWriter, WriterOptions};
use hairblend::render::RenderSettings;
use hairblend::scene::motion::Shutter;
use hairblend::scene::{AnimatedScene, Scene};
use std::path::Path;
use std::sync::Arc;

/// The frame measured: the scene's first, and its shutter if it opens.
pub struct Shot {
    animated: AnimatedScene,
    frame: u32,
    pub shutter: Option<Shutter>,
    /// The frame without blur, with `--width`/`--height` applied.
    pub scene: Scene,
}

impl Shot {
    pub fn new(text: &str, path: &Path, frame_args: &super::super::FrameArgs) -> Result<Shot, String> {
        let animated = hairblend::scene::parse_sequence(text, path).map_err(|e| e.to_string())?;
        let frame = animated.first_frame();
        let mut scene = animated.scene_at(frame).map_err(|e| e.to_string())?;
        frame_args.apply(&mut scene)?;
        let shutter = animated.shutter();
        Ok(Shot { animated, frame, shutter, scene })
    }

    /// The frame's scenes at `n` times within the shutter (one without a shutter,
    /// or where nothing moves), each with the size overrides.
    pub fn scenes(&self, n: u32, frame_args: &super::super::FrameArgs) -> Result<Vec<Scene>, String> {
        if self.shutter.is_none() || n <= 1 {
            return Ok(vec![self.scene.clone()]);
        }
        let mut scenes = self.animated.shutter_scenes(self.frame, n).map_err(|e| e.to_string())?;
        for s in &mut scenes {
            frame_args.apply(s)?;
        }
        Ok(scenes)
    }

    /// The time samples asked for, else the scene's own (1 without a shutter).
    pub fn time_samples(&self, asked: Option<u32>) -> u32 {
        asked.or(self.shutter.map(|s| s.time_samples)).unwrap_or(1)
    }
}

/// The fast path's frame of `scenes` (motion-blurred when there are several);
/// `None` if the render finished without starting its sink (no scenes).
pub fn render_scenes(
    scenes: &[Scene],
    settings: &RenderSettings,
) -> Result<Option<Frame>, hairblend::render::RenderError> {
    let mut sink = hairblend::image::sink::FrameAssembler::default();
    let cancel = hairblend::cancel::CancelToken::new();
    hairblend::render::motion::render_blurred(scenes, settings, None, &mut sink, &cancel)?;
    Ok(sink.into_frame())
}

/// The scene with each segment of every hair layer cut into `n` equal parts.
pub fn subdivided(scene: &Scene, n: u32) -> Result<Scene, String> {
    let mut s = scene.clone();
    for layer in &mut s.hair {
        let name = format!("{} (subdivided ×{n})", layer.file.path().display());
        let options = WriterOptions { preserve_order: true, ..Default::default() };
        let mut w = SegmentFileWriter::in_memory(&name, options).map_err(|e| e.to_string())?;
        let mut buf = Vec::new();
        let (mut points, mut radii) = (Vec::new(), Vec::new());
        for c in 0..layer.file.chunks().len() {
            let data = layer.file.chunk(c, &mut buf).map_err(|e| e.to_string())?;
            for st in data.strands() {
                points.clear();
                radii.clear();
                let idx: Vec<u32> = (st.first..st.first + st.count).collect();
                for k in 0..idx.len() {
                    let (p, r) = (data.point(idx[k]), data.radius(idx[k]));
                    if k + 1 < idx.len() {
                        let (q, rq) = (data.point(idx[k + 1]), data.radius(idx[k + 1]));
                        for j in 0..n {
                            let t = j as f32 / n as f32;
                            points.push(p.lerp(q, t));
                            radii.push(r + (rq - r) * t);
                        }
                    } else {
                        points.push(p);
                        radii.push(r);
                    }
                }
                w.push_strand(&points, RadiusSpec::PerPoint(&radii), data.colour(st.index))
                    .map_err(|e| e.to_string())?;
            }
        }
        let (bytes, _) = w.finish_to_memory().map_err(|e| e.to_string())?;
        layer.file = Arc::new(SegmentFile::from_bytes(bytes, &name).map_err(|e| e.to_string())?);
    }
    Ok(s)
}
