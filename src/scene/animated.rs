//! An animated scene: a static scene plus tracks and per-frame files.
//!
//! Input: a scene file parsed by [`super::file::parse_sequence`]. Output: the
//! [`Scene`] of any frame ([`AnimatedScene::scene_at`]) and, before any frame is
//! rendered, a check of every frame a job will ask for
//! ([`AnimatedScene::check_frames`]): frame in range, every track's value valid
//! at that frame, every per-frame file present.
//!
//! Invariants: the scene of a frame depends only on the scene file, the files it
//! names and the frame number. What no track touches is shared between frames,
//! not rebuilt: static hair layers keep the file opened (or the hair generated)
//! when the scene was loaded, objects keep their meshes, so a frame costs its
//! tracks' evaluation and the opening of its own cache files.
//!
//! Cost: `scene_at` clones the static scene (reference-counted hair and meshes)
//! and maps one file per hair layer with a `{frame}` pattern (header and chunk
//! table checked, no payload read).
//!
//! ```no_run
//! let shot = hairblend::scene::load_sequence("shot.toml".as_ref())?;
//! shot.check_frames(1..=48)?; // every frame's values and files, before any work
//! let scene = shot.scene_at(12)?;
//! # Ok::<(), hairblend::scene::SceneError>(())
//! ```

use super::keys::{Animation, CameraTracks, LightTracks, TransformTracks};
use super::{LightKind, Scene, SceneError, Transform};
use crate::animation::{FramePattern, FrameRange};
use crate::ingest::format::SegmentFile;
use glam::{DMat4, DVec3};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A scene whose camera, lights, transforms and hair files may change per frame.
#[derive(Clone)]
pub struct AnimatedScene {
    pub(super) base: Scene,
    pub(super) animation: Option<Animation>,
    pub(super) camera: CameraTracks,
    pub(super) lights: Vec<LightTracks>,
    pub(super) hair: Vec<HairAnim>,
    pub(super) objects: Vec<ObjectAnim>,
    pub(super) plate: Option<FileSequence>,
    /// `[camera] shutter` and `time_samples` (motion blur, [`super::motion`]).
    pub(super) shutter: Option<super::motion::Shutter>,
    /// What loading chose or noticed (framing, default lights, conversions, warnings).
    pub(super) notices: Vec<super::Notice>,
}

/// How a hair layer changes per frame.
#[derive(Clone)]
pub(super) struct HairAnim {
    pub transform: Transform,
    /// The layer's `units` in scene units, applied before the transform.
    pub unit: f64,
    pub tracks: TransformTracks,
    pub file: Option<FileSequence>,
}

/// How an object changes per frame. A sphere's centre and radius are folded into
/// its transform, the same way for every frame as for a still.
#[derive(Clone)]
pub(super) struct ObjectAnim {
    pub transform: Transform,
    /// The object's `units` in scene units, applied before the transform.
    pub unit: f64,
    pub sphere: Option<(DVec3, f64)>,
    pub tracks: TransformTracks,
}

/// A file named by a `{frame}` pattern.
#[derive(Clone)]
pub(super) struct FileSequence {
    pub pattern: FramePattern,
    /// Relative names are relative to the scene file's folder.
    pub dir: PathBuf,
    pub line: usize,
    pub key: String,
}

impl FileSequence {
    pub fn path(&self, frame: u32) -> PathBuf {
        self.dir.join(self.pattern.expand(frame))
    }
}

/// The world matrix of an object: its transform, with a sphere's centre and radius
/// folded in so that the sphere is tessellated once, at unit size.
pub(super) fn object_matrix(mut transform: Transform, sphere: Option<(DVec3, f64)>) -> DMat4 {
    if let Some((center, radius)) = sphere {
        transform.translate += transform.rotate * (transform.scale * center);
        transform.scale *= radius;
    }
    transform.matrix()
}

impl AnimatedScene {
    /// The static scene (animated values at their static or first-key values).
    pub fn base(&self) -> &Scene {
        &self.base
    }

    /// What loading chose for the user or found suspicious, in order.
    pub fn notices(&self) -> &[super::Notice] {
        &self.notices
    }

    /// Whether the file has an `[animation]` table.
    pub fn is_animated(&self) -> bool {
        self.animation.is_some()
    }

    pub fn animation(&self) -> Option<&Animation> {
        self.animation.as_ref()
    }

    /// The scene's own frame range, if it is animated.
    pub fn frame_range(&self) -> Option<FrameRange> {
        self.animation.map(|a| FrameRange { start: a.start, end: a.end, step: 1 })
    }

    /// The first frame: the animation's start, or 1 for a still.
    pub fn first_frame(&self) -> u32 {
        self.animation.map_or(1, |a| a.start)
    }

    /// Whether hair layer `i` is the same at every frame (file and transform).
    pub fn hair_is_static(&self, i: usize) -> bool {
        self.hair.get(i).is_some_and(|h| h.file.is_none() && h.tracks.is_empty())
    }

    /// Checks every frame in `frames` without rendering or opening hair: in range,
    /// valid values, per-frame files present. The first problem is the error.
    pub fn check_frames(&self, frames: impl IntoIterator<Item = u32>) -> Result<(), SceneError> {
        for frame in frames {
            self.evaluate(frame)?;
            for h in &self.hair {
                if let Some(f) = &h.file {
                    self.require_file(f, frame)?;
                }
            }
            if let Some(p) = &self.plate {
                self.require_file(p, frame)?;
            }
            self.check_shutter(frame)?;
        }
        Ok(())
    }

    /// The scene at `frame`.
    pub fn scene_at(&self, frame: u32) -> Result<Scene, SceneError> {
        let mut scene = self.evaluate(frame)?;
        for (layer, h) in scene.hair.iter_mut().zip(&self.hair) {
            let Some(f) = &h.file else { continue };
            let path = self.require_file(f, frame)?;
            // The base holds the first frame's file: no need to map it twice.
            if layer.file.path() != path {
                layer.file = Arc::new(SegmentFile::open(&path)?);
            }
        }
        if let Some(p) = &self.plate {
            scene.plate = Some(self.require_file(p, frame)?);
        }
        Ok(scene)
    }

    /// The files frame `frame` reads (hair files and plate), for logs and docs.
    /// Generated hair has no file and is not listed.
    pub fn files_at(&self, frame: u32) -> Vec<PathBuf> {
        let mut out = Vec::new();
        for (layer, h) in self.base.hair.iter().zip(&self.hair) {
            match &h.file {
                Some(f) => out.push(f.path(frame)),
                None if layer.file.path().exists() => out.push(layer.file.path().to_path_buf()),
                None => {}
            }
        }
        if let Some(p) = &self.plate {
            out.push(p.path(frame));
        } else if let Some(p) = &self.base.plate {
            out.push(p.clone());
        }
        out
    }

    pub(super) fn require_file(&self, f: &FileSequence, frame: u32) -> Result<PathBuf, SceneError> {
        let path = f.path(frame);
        if path.is_file() {
            Ok(path)
        } else {
            Err(SceneError::MissingFrame {
                path: self.base.source.clone(),
                line: f.line,
                key: f.key.clone(),
                frame,
                file: path,
                pattern: f.pattern.to_string(),
            })
        }
    }

    pub(super) fn frame_error(&self, line: usize, key: &str, frame: u32, what: impl Into<String>) -> SceneError {
        SceneError::Frame { path: self.base.source.clone(), line, key: key.into(), frame, what: what.into() }
    }

    /// The scene at `frame` with the base's hair files (no file is opened).
    pub(super) fn evaluate(&self, frame: u32) -> Result<Scene, SceneError> {
        self.evaluate_time(frame, f64::from(frame))
    }

    /// The scene of `frame` with every track at the fractional frame `time` (a
    /// motion-blur sample; errors name `frame`), with the base's hair files.
    pub(super) fn evaluate_time(&self, frame: u32, time: f64) -> Result<Scene, SceneError> {
        if let Some(a) = &self.animation
            && !(a.start..=a.end).contains(&frame)
        {
            return Err(SceneError::OutOfRange {
                path: self.base.source.clone(),
                line: a.line,
                frame,
                start: a.start,
                end: a.end,
            });
        }
        let mut scene = self.base.clone();
        let c = &self.camera;
        if !c.is_empty() {
            let cam = &mut scene.camera;
            if let Some(t) = &c.origin {
                cam.origin = t.at_time(time);
            }
            if let Some(t) = &c.target {
                cam.target = t.at_time(time);
            }
            if let Some(t) = &c.up {
                cam.up = t.at_time(time);
            }
            if let Some(t) = &c.fov_y_deg {
                cam.fov_y_deg = t.at_time(time);
            }
            cam.validate()
                .map_err(|e| self.frame_error(c.line().unwrap_or(0), "camera.animate", frame, e.to_string()))?;
        }
        for (light, tracks) in scene.lights.iter_mut().zip(&self.lights) {
            if tracks.is_empty() {
                continue;
            }
            if let Some(t) = &tracks.intensity {
                let v = t.at_time(time);
                if !(v.is_finite() && v.min_element() >= 0.0) {
                    return Err(self.frame_error(
                        t.line,
                        &t.key,
                        frame,
                        "the intensity is negative here (a smooth track overshooting?)",
                    ));
                }
                light.intensity = v.as_vec3();
            }
            let direction = |d: &mut DVec3| -> Result<(), SceneError> {
                if let Some(t) = &tracks.direction {
                    let v = t.at_time(time);
                    if !(v.is_finite() && v.length() > 1e-12) {
                        return Err(self.frame_error(
                            t.line,
                            &t.key,
                            frame,
                            "the direction is zero here (keys pointing opposite ways?)",
                        ));
                    }
                    *d = v.normalize();
                }
                Ok(())
            };
            match &mut light.kind {
                LightKind::Directional { direction: d } => direction(d)?,
                LightKind::Point { position } => {
                    if let Some(t) = &tracks.position {
                        *position = t.at_time(time);
                    }
                }
                LightKind::Spot { position, direction: d, .. } => {
                    if let Some(t) = &tracks.position {
                        *position = t.at_time(time);
                    }
                    direction(d)?;
                }
            }
        }
        for (layer, h) in scene.hair.iter_mut().zip(&self.hair) {
            if !h.tracks.is_empty() {
                let t = self.transform_at(&h.tracks, &h.transform, frame, time)?;
                layer.world_from_hair = t.in_units(h.unit).matrix();
            }
        }
        for (object, o) in scene.objects.iter_mut().zip(&self.objects) {
            if !o.tracks.is_empty() {
                let t = self.transform_at(&o.tracks, &o.transform, frame, time)?;
                object.world_from_object = object_matrix(t.in_units(o.unit), o.sphere);
            }
        }
        Ok(scene)
    }

    fn transform_at(
        &self,
        tracks: &TransformTracks,
        base: &Transform,
        frame: u32,
        time: f64,
    ) -> Result<Transform, SceneError> {
        let t = tracks.at_time(base, time);
        if let Some(s) = &tracks.scale
            && !(t.scale.is_finite() && t.scale.min_element() > 0.0)
        {
            return Err(self.frame_error(
                s.line,
                &s.key,
                frame,
                "the scale is not positive here (a smooth track overshooting?)",
            ));
        }
        if !(t.translate.is_finite() && t.rotate.is_finite()) {
            let line = tracks.line().unwrap_or(0);
            return Err(self.frame_error(line, "transform", frame, "not finite"));
        }
        Ok(t)
    }
}

/// Reads and validates an animated (or still) scene file, with the default
/// [`LoadOptions`](super::LoadOptions).
pub fn load_sequence(path: &Path) -> Result<AnimatedScene, SceneError> {
    load_sequence_with(path, &super::LoadOptions::default())
}

/// Reads and validates an animated (or still) scene file with `options`
/// ([`super::file::parse_sequence_with`]).
pub fn load_sequence_with(path: &Path, options: &super::LoadOptions) -> Result<AnimatedScene, SceneError> {
    let text = std::fs::read_to_string(path).map_err(crate::error::IoError::at(path))?;
    super::file::parse_sequence_with(&text, path, options)
}
