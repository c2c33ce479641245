//! Motion blur's scenes: a frame's [`Scene`] at times within the camera's shutter.
//!
//! Input: `[camera] shutter = [open, close]` (frames relative to the frame; checked
//! when the file is loaded: finite, `open <= close`, within ±[`MAX_SHUTTER`]) and
//! `time_samples` (1 to [`MAX_TIME_SAMPLES`], default [`DEFAULT_TIME_SAMPLES`]).
//! Output: [`AnimatedScene::shutter_scenes`], the scenes the renderers average
//! (the fast path, [`crate::render::motion`]) or trace a time each
//! ([`crate::reference`]), and [`AnimatedScene::scene_at_time`].
//!
//! Times: `n` samples at the centres of `n` equal parts of `[open, close]`
//! ([`Shutter::times`]), fixed, so a frame renders the same bits every time.
//! At time `frame + t` every track is evaluated at that fractional frame (camera,
//! lights, hair and object transforms); a hair layer with per-frame caches mixes
//! the two frames around the time linearly, point by point, strands and points
//! matched by their order in the files (a different strand or point count is
//! [`SceneError::CacheMismatch`], naming both files). The file frames are clamped
//! to the `[animation]` range (its first frame's shutter opening before it sees the
//! first cache), tracks are not (they hold their end values anyway).
//!
//! Invariants: a shutter that is absent or closed (`open == close`), or a frame in
//! which nothing moves within it (every sample time gives the frame's own camera,
//! lights and matrices and the same cache file), yields the one scene
//! [`AnimatedScene::scene_at`] gives, so it renders bit-identically to a scene
//! without `shutter`.
//!
//! Cost: per sample, the tracks' evaluation and, per layer with caches, one read
//! of both files and one in-memory segment file written (the mixed points
//! re-quantized: within the format's quantization bound of the exact mix). Rejected:
//! mixing inside the renderer's strand loop (it would touch the projector and the
//! reference's tube builder, and the shadow pass, for one feature).

use super::animated::{AnimatedScene, HairAnim};
use super::{Scene, SceneError};
use crate::ingest::format::{RadiusSpec, SegmentFile, SegmentFileWriter, WriterOptions};
use glam::Vec3;
use std::path::Path;
use std::sync::Arc;
use toml::Spanned;

/// Time samples when `[camera]` gives `shutter` but no `time_samples`.
pub const DEFAULT_TIME_SAMPLES: u32 = 8;
/// The most `time_samples` a scene may ask for.
pub const MAX_TIME_SAMPLES: u32 = 256;
/// The furthest a shutter may open or close from its frame, in frames.
pub const MAX_SHUTTER: f64 = 1000.0;

/// The camera's shutter, in frames relative to the frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shutter {
    pub open: f64,
    pub close: f64,
    /// How many times the fast path renders and averages.
    pub time_samples: u32,
    /// The line of `shutter`.
    pub line: usize,
}

impl Shutter {
    /// Whether the shutter stays open for some time (`close > open`).
    pub fn is_open(&self) -> bool {
        self.close > self.open
    }

    /// `n` times: the centres of `n` equal parts of `[open, close]`, in order.
    pub fn times(&self, n: u32) -> Vec<f64> {
        let n = n.max(1);
        (0..n).map(|i| self.open + (self.close - self.open) * ((f64::from(i) + 0.5) / f64::from(n))).collect()
    }
}

/// `[camera] shutter` and `time_samples`, checked (`None`: no `shutter`).
pub(super) fn parse(
    ctx: &super::file::Ctx<'_>,
    shutter: Option<&Spanned<[f64; 2]>>,
    samples: Option<&Spanned<u32>>,
) -> Result<Option<Shutter>, SceneError> {
    let time_samples = match samples {
        None => DEFAULT_TIME_SAMPLES,
        Some(n) if (1..=MAX_TIME_SAMPLES).contains(n.get_ref()) => *n.get_ref(),
        Some(n) => {
            let what = format!("must be 1 to {MAX_TIME_SAMPLES}");
            return Err(ctx.invalid(n.span(), "camera.time_samples", what));
        }
    };
    let Some(s) = shutter else { return Ok(None) };
    let [open, close] = *s.get_ref();
    if !(open.is_finite() && close.is_finite()) {
        return Err(ctx.invalid(s.span(), "camera.shutter", "open and close must be finite"));
    }
    if close < open {
        let what = format!("close {close} comes before open {open}: give [open, close] with open <= close");
        return Err(ctx.invalid(s.span(), "camera.shutter", what));
    }
    if open.abs().max(close.abs()) > MAX_SHUTTER {
        let what = format!("open and close must lie within ±{MAX_SHUTTER} frames");
        return Err(ctx.invalid(s.span(), "camera.shutter", what));
    }
    Ok(Some(Shutter { open, close, time_samples, line: ctx.line(s.span()) }))
}

/// Which cache file(s) a time reads: frames `a` and `b` mixed by `w` (`w == 0`: `a` alone).
#[derive(Clone, Copy, Debug, PartialEq)]
struct FileMix {
    a: u32,
    b: u32,
    w: f64,
}

impl AnimatedScene {
    /// The shutter, when it opens (`None`: no motion blur).
    pub fn shutter(&self) -> Option<Shutter> {
        self.shutter.filter(Shutter::is_open)
    }

    /// The scene of `frame` at time `frame + t` (see the module doc).
    pub fn scene_at_time(&self, frame: u32, t: f64) -> Result<Scene, SceneError> {
        if t == 0.0 {
            return self.scene_at(frame);
        }
        let time = f64::from(frame) + t;
        let mut scene = self.evaluate_time(frame, time)?;
        for (layer, h) in scene.hair.iter_mut().zip(&self.hair) {
            let Some(f) = &h.file else { continue };
            let mix = self.file_mix(time);
            let a = self.require_file(f, mix.a)?;
            let open = |p: &Path| SegmentFile::open(p).map_err(|e| hair_error(self, h, e));
            let file_a = if layer.file.path() == a { layer.file.clone() } else { Arc::new(open(&a)?) };
            layer.file = if mix.w == 0.0 {
                file_a
            } else {
                let b = self.require_file(f, mix.b)?;
                Arc::new(self.mix_files(h, &file_a, &open(&b)?, mix.w as f32)?)
            };
        }
        if let Some(p) = &self.plate {
            scene.plate = Some(self.require_file(p, frame)?);
        }
        Ok(scene)
    }

    /// The scenes of `frame` at `n` times within the shutter; one scene, the
    /// frame's own, when there is no shutter or nothing moves within it.
    pub fn shutter_scenes(&self, frame: u32, n: u32) -> Result<Vec<Scene>, SceneError> {
        match self.shutter() {
            Some(s) if n > 1 && self.moves(frame, &s.times(n))? => {
                s.times(n).into_iter().map(|t| self.scene_at_time(frame, t)).collect()
            }
            _ => Ok(vec![self.scene_at(frame)?]),
        }
    }

    /// The scenes the fast path renders for `frame`: `time_samples` of them.
    pub fn blur_scenes(&self, frame: u32) -> Result<Vec<Scene>, SceneError> {
        self.shutter_scenes(frame, self.shutter().map_or(1, |s| s.time_samples))
    }

    /// Whether anything differs from the frame itself at any of `times`.
    fn moves(&self, frame: u32, times: &[f64]) -> Result<bool, SceneError> {
        let own = self.evaluate(frame)?;
        let cached = self.hair.iter().any(|h| h.file.is_some());
        for &t in times {
            let time = f64::from(frame) + t;
            if cached && self.file_mix(time) != (FileMix { a: frame, b: frame, w: 0.0 }) {
                return Ok(true);
            }
            let s = self.evaluate_time(frame, time)?;
            let hair = own.hair.iter().zip(&s.hair).any(|(a, b)| a.world_from_hair != b.world_from_hair);
            let objects = own.objects.iter().zip(&s.objects).any(|(a, b)| a.world_from_object != b.world_from_object);
            if s.camera != own.camera || s.lights != own.lights || hair || objects {
                return Ok(true);
            }
        }
        Ok(false)
    }

    /// Checks what `frame`'s shutter samples need: values valid, cache files present.
    pub(super) fn check_shutter(&self, frame: u32) -> Result<(), SceneError> {
        let Some(s) = self.shutter() else { return Ok(()) };
        for t in s.times(s.time_samples) {
            let time = f64::from(frame) + t;
            self.evaluate_time(frame, time)?;
            let mix = self.file_mix(time);
            for f in self.hair.iter().filter_map(|h| h.file.as_ref()) {
                self.require_file(f, mix.a)?;
                if mix.w > 0.0 {
                    self.require_file(f, mix.b)?;
                }
            }
        }
        Ok(())
    }

    /// The cache frames around `time`, clamped to the animation's range.
    fn file_mix(&self, time: f64) -> FileMix {
        let (start, end) = self.animation.map_or((1, 1), |a| (a.start, a.end));
        let time = time.clamp(f64::from(start), f64::from(end));
        let a = time.floor();
        let w = time - a;
        let a = a as u32;
        if w == 0.0 { FileMix { a, b: a, w } } else { FileMix { a, b: a + 1, w } }
    }

    /// `a`'s strands moved the fraction `w` of the way to `b`'s.
    fn mix_files(&self, h: &HairAnim, a: &SegmentFile, b: &SegmentFile, w: f32) -> Result<SegmentFile, SceneError> {
        let mismatch = |what: String| {
            let f = h.file.as_ref().expect("a layer with caches");
            SceneError::CacheMismatch {
                path: self.base.source.clone(),
                line: f.line,
                key: f.key.clone(),
                files: Box::new([a.path().to_path_buf(), b.path().to_path_buf()]),
                what,
            }
        };
        let (sa, sb) =
            (strands(a).map_err(|e| hair_error(self, h, e))?, strands(b).map_err(|e| hair_error(self, h, e))?);
        if sa.len() != sb.len() {
            return Err(mismatch(format!("{} strands against {}", sa.len(), sb.len())));
        }
        let options = WriterOptions { preserve_order: true, ..WriterOptions::default() };
        let name = format!("{}~{}@{w}", a.path().display(), b.path().display());
        let err = |e| hair_error(self, h, e);
        let mut out = SegmentFileWriter::in_memory(&name, options).map_err(err)?;
        let (mut points, mut radii) = (Vec::new(), Vec::new());
        for (i, (x, y)) in sa.iter().zip(&sb).enumerate() {
            if x.points.len() != y.points.len() {
                return Err(mismatch(format!("strand {i} has {} points against {}", x.points.len(), y.points.len())));
            }
            points.clear();
            points.extend(x.points.iter().zip(&y.points).map(|(p, q)| p.lerp(*q, w)));
            radii.clear();
            radii.extend(x.radii.iter().zip(&y.radii).map(|(r, s)| r + (s - r) * w));
            out.push_strand(&points, RadiusSpec::PerPoint(&radii), x.colour).map_err(err)?;
        }
        let (bytes, _) = out.finish_to_memory().map_err(err)?;
        SegmentFile::from_bytes(bytes, &name).map_err(err)
    }
}

fn hair_error(scene: &AnimatedScene, h: &HairAnim, e: crate::ingest::format::FormatError) -> SceneError {
    let (line, key) = h.file.as_ref().map_or((0, "hair".to_string()), |f| (f.line, f.key.clone()));
    SceneError::HairFile { path: scene.base.source.clone(), line, key, source: Box::new(e) }
}

/// One strand as stored.
struct Strand {
    points: Vec<Vec3>,
    radii: Vec<f32>,
    colour: Option<[f32; 3]>,
}

/// Every strand of `file`, in file order.
fn strands(file: &SegmentFile) -> Result<Vec<Strand>, crate::ingest::format::FormatError> {
    let mut out = Vec::with_capacity(file.header().strand_count as usize);
    let mut scratch = Vec::new();
    for c in 0..file.chunks().len() {
        let data = file.chunk_checked(c, &mut scratch)?;
        for s in data.strands() {
            let mut points = Vec::with_capacity(s.count as usize);
            data.strand_points(s, &mut points);
            let radii = (s.first..s.first + s.count).map(|i| data.radius(i)).collect();
            out.push(Strand { points, radii, colour: data.colour(s.index) });
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_are_the_centres_of_equal_parts() {
        let s = Shutter { open: -0.25, close: 0.25, time_samples: 4, line: 1 };
        assert_eq!(s.times(4), vec![-0.1875, -0.0625, 0.0625, 0.1875]);
        assert_eq!(s.times(1), vec![0.0]);
        assert!(!Shutter { close: -0.25, ..s }.is_open());
    }
}
