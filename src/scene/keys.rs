//! The scene file's animation tables: `[animation]` and each item's `animate`.
//!
//! Input: the TOML of an `[animation]` table and of `camera.animate`,
//! `light.animate`, `hair.animate` and `object.animate` (the README shows the
//! syntax). Output: checked [`Tracked`] tracks, each remembering its line so that
//! a value that goes wrong at some frame (a direction interpolated through zero)
//! is reported at the line that keyed it.
//!
//! Strictness is the scene file's: unknown keys and wrong types are errors with
//! their line; a key frame out of order, a NaN or infinite value, a frame number
//! out of range are errors naming the key's line.

use super::animated::{AnimatedScene, FileSequence};
use super::file::{Ctx, ScaleToml};
use super::{SceneError, Transform};
use crate::animation::FramePattern;
use crate::animation::track::align_hemispheres;
use crate::animation::{Animatable, Interpolation, Key, MAX_FRAME, Track, TrackError};
use glam::{DQuat, DVec3};
use serde::Deserialize;
use std::path::PathBuf;
use toml::Spanned;

/// `[animation]`: the frames the scene is animated over.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct AnimationToml {
    start: i64,
    end: i64,
    fps: Option<f64>,
}

/// The scene's frame range and rate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Animation {
    pub start: u32,
    pub end: u32,
    pub fps: f64,
    /// Line of the `[animation]` table.
    pub line: usize,
}

#[derive(Deserialize, Clone, Copy, Default)]
#[serde(rename_all = "lowercase")]
enum InterpolationToml {
    #[default]
    Linear,
    Smooth,
    Step,
}

/// One track: `{ interpolation = "smooth", keys = [{ frame = 1, value = … }, …] }`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct TrackToml<V> {
    #[serde(default)]
    interpolation: InterpolationToml,
    keys: Vec<Spanned<KeyToml<V>>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct KeyToml<V> {
    frame: i64,
    value: V,
}

type TrackOf<V> = Option<Spanned<TrackToml<V>>>;

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct CameraAnimate {
    pub origin: TrackOf<[f64; 3]>,
    pub target: TrackOf<[f64; 3]>,
    pub up: TrackOf<[f64; 3]>,
    pub fov_y_deg: TrackOf<f64>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct LightAnimate {
    pub position: TrackOf<[f64; 3]>,
    pub direction: TrackOf<[f64; 3]>,
    pub intensity: TrackOf<[f64; 3]>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct TransformAnimate {
    translate: TrackOf<[f64; 3]>,
    rotate: TrackOf<[f64; 4]>,
    rotate_axis_deg: TrackOf<[f64; 4]>,
    scale: TrackOf<ScaleToml>,
}

/// A track and where it was written.
#[derive(Clone, Debug)]
pub struct Tracked<T> {
    pub track: Track<T>,
    pub line: usize,
    /// The dotted key, e.g. `camera.animate.origin`.
    pub key: String,
}

impl<T: Animatable> Tracked<T> {
    pub fn at(&self, frame: u32) -> T {
        self.track.sample(f64::from(frame))
    }

    /// The value at a fractional frame `time` (motion blur's sample times).
    pub fn at_time(&self, time: f64) -> T {
        self.track.sample(time)
    }
}

/// The camera's tracks.
#[derive(Clone, Debug, Default)]
pub struct CameraTracks {
    pub origin: Option<Tracked<DVec3>>,
    pub target: Option<Tracked<DVec3>>,
    pub up: Option<Tracked<DVec3>>,
    pub fov_y_deg: Option<Tracked<f64>>,
}

/// A light's tracks.
#[derive(Clone, Debug, Default)]
pub struct LightTracks {
    pub position: Option<Tracked<DVec3>>,
    pub direction: Option<Tracked<DVec3>>,
    pub intensity: Option<Tracked<DVec3>>,
}

/// A hair layer's or object's transform tracks; each replaces its part of the
/// static transform.
#[derive(Clone, Debug, Default)]
pub struct TransformTracks {
    pub translate: Option<Tracked<DVec3>>,
    pub rotate: Option<Tracked<DQuat>>,
    pub scale: Option<Tracked<DVec3>>,
}

impl CameraTracks {
    pub fn is_empty(&self) -> bool {
        self.origin.is_none() && self.target.is_none() && self.up.is_none() && self.fov_y_deg.is_none()
    }
    /// The first track's line, for errors about the camera as a whole.
    pub fn line(&self) -> Option<usize> {
        [
            self.origin.as_ref().map(|t| t.line),
            self.target.as_ref().map(|t| t.line),
            self.up.as_ref().map(|t| t.line),
            self.fov_y_deg.as_ref().map(|t| t.line),
        ]
        .into_iter()
        .flatten()
        .min()
    }
}

impl LightTracks {
    pub fn is_empty(&self) -> bool {
        self.position.is_none() && self.direction.is_none() && self.intensity.is_none()
    }
}

impl TransformTracks {
    pub fn is_empty(&self) -> bool {
        self.translate.is_none() && self.rotate.is_none() && self.scale.is_none()
    }

    /// `base` with the animated parts replaced by their values at `frame`.
    pub fn at(&self, base: &Transform, frame: u32) -> Transform {
        self.at_time(base, f64::from(frame))
    }

    /// `base` with the animated parts replaced by their values at fractional frame `time`.
    pub fn at_time(&self, base: &Transform, time: f64) -> Transform {
        Transform {
            translate: self.translate.as_ref().map_or(base.translate, |t| t.at_time(time)),
            rotate: self.rotate.as_ref().map_or(base.rotate, |t| t.at_time(time)),
            scale: self.scale.as_ref().map_or(base.scale, |t| t.at_time(time)),
        }
    }

    /// The line of the first track, for errors about the transform as a whole.
    pub fn line(&self) -> Option<usize> {
        [
            self.translate.as_ref().map(|t| t.line),
            self.rotate.as_ref().map(|t| t.line),
            self.scale.as_ref().map(|t| t.line),
        ]
        .into_iter()
        .flatten()
        .min()
    }
}

/// The first key's value of a track, to stand in for a static value the file leaves out.
pub(super) fn first_value<V: Clone>(t: &TrackOf<V>) -> Option<V> {
    t.as_ref().and_then(|t| t.get_ref().keys.first().map(|k| k.get_ref().value.clone()))
}

impl Ctx<'_> {
    /// A file name as a `{frame}` pattern, relative to the scene's folder.
    pub(super) fn file_pattern(
        &self,
        span: std::ops::Range<usize>,
        key: &str,
        text: &str,
    ) -> Result<FileSequence, SceneError> {
        let pattern = FramePattern::parse(text).map_err(|e| self.invalid(span.clone(), key, e.to_string()))?;
        Ok(FileSequence { pattern, dir: self.dir.to_path_buf(), line: self.line(span), key: key.into() })
    }

    /// The file a pattern names for the static scene (the animation's first frame).
    pub(super) fn first_path(&self, f: &FileSequence) -> PathBuf {
        f.path(self.first_frame.unwrap_or(1))
    }

    /// Tracks and `{frame}` patterns need a frame range to check them against.
    pub(super) fn refuse_animation_without_range(&self, a: &AnimatedScene) -> Result<(), SceneError> {
        let mut lines: Vec<(usize, String)> = Vec::new();
        if let Some(l) = a.camera.line() {
            lines.push((l, "camera.animate".into()));
        }
        for (i, l) in a.lights.iter().enumerate() {
            let first = [&l.position, &l.direction, &l.intensity].into_iter().flatten().map(|t| t.line).min();
            if let Some(line) = first {
                lines.push((line, format!("light[{i}].animate")));
            }
        }
        for (i, h) in a.hair.iter().enumerate() {
            if let Some(l) = h.tracks.line() {
                lines.push((l, format!("hair[{i}].animate")));
            }
            if let Some(f) = &h.file {
                lines.push((f.line, f.key.clone()));
            }
        }
        for (i, o) in a.objects.iter().enumerate() {
            if let Some(l) = o.tracks.line() {
                lines.push((l, format!("object[{i}].animate")));
            }
        }
        if let Some(p) = &a.plate {
            lines.push((p.line, p.key.clone()));
        }
        match lines.into_iter().min() {
            None => Ok(()),
            Some((line, key)) => Err(SceneError::Invalid {
                path: self.path.into(),
                line,
                key,
                what: "keys and `{frame}` patterns need an `[animation]` table with `start` and `end`".into(),
            }),
        }
    }

    pub(super) fn animation(&self, a: &Spanned<AnimationToml>) -> Result<Animation, SceneError> {
        let t = a.get_ref();
        let bad = |key: &str, what: String| self.invalid(a.span(), &format!("animation.{key}"), what);
        let frame = |key: &str, v: i64| {
            u32::try_from(v)
                .ok()
                .filter(|&f| f <= MAX_FRAME)
                .ok_or_else(|| bad(key, format!("{v} is not a frame number 0..={MAX_FRAME}")))
        };
        let (start, end) = (frame("start", t.start)?, frame("end", t.end)?);
        if start > end {
            return Err(bad(
                "end",
                format!("the frame range {start}-{end} is reversed: `end` must not come before `start`"),
            ));
        }
        let fps = t.fps.unwrap_or(24.0);
        if !(fps.is_finite() && fps > 0.0) {
            return Err(bad("fps", "must be finite and positive".into()));
        }
        Ok(Animation { start, end, fps, line: self.line(a.span()) })
    }

    /// Checks a track's keys and converts their values with `convert`.
    fn track<V, T: Animatable>(
        &self,
        key: &str,
        t: &TrackOf<V>,
        convert: impl Fn(&V) -> Result<T, String>,
        fix: impl FnOnce(&mut [Key<T>]),
    ) -> Result<Option<Tracked<T>>, SceneError> {
        let Some(t) = t else { return Ok(None) };
        let track = t.get_ref();
        let key_line = |i: usize| track.keys.get(i).map_or(t.span(), toml::Spanned::span);
        let bad = |i: usize, what: String| self.invalid(key_line(i), &format!("{key}.keys[{i}]"), what);
        let mut keys = Vec::with_capacity(track.keys.len());
        for (i, k) in track.keys.iter().enumerate() {
            let k = k.get_ref();
            let frame = u32::try_from(k.frame)
                .ok()
                .filter(|&f| f <= MAX_FRAME)
                .ok_or_else(|| bad(i, format!("frame {} is not a frame number 0..={MAX_FRAME}", k.frame)))?;
            let value = convert(&k.value).map_err(|e| bad(i, e))?;
            keys.push(Key { frame: f64::from(frame), value });
        }
        fix(&mut keys);
        let interpolation = match track.interpolation {
            InterpolationToml::Linear => Interpolation::Linear,
            InterpolationToml::Smooth => Interpolation::Smooth,
            InterpolationToml::Step => Interpolation::Step,
        };
        let track = Track::new(interpolation, keys).map_err(|e| match e {
            TrackError::Empty => self.invalid(t.span(), &format!("{key}.keys"), "a track needs at least one key"),
            TrackError::OutOfOrder { index, frame, previous } => bad(
                index,
                format!("frame {frame} does not come after frame {previous}: keys must be in increasing frame order"),
            ),
            TrackError::BadFrame { index } | TrackError::NotFinite { index } => {
                bad(index, "must be finite (no NaN or infinity)".into())
            }
        })?;
        Ok(Some(Tracked { track, line: self.line(t.span()), key: key.into() }))
    }

    fn vec_track(&self, key: &str, t: &TrackOf<[f64; 3]>) -> Result<Option<Tracked<DVec3>>, SceneError> {
        self.track(key, t, |v| finite(DVec3::from(*v)), |_| {})
    }

    pub(super) fn camera_tracks(&self, a: &CameraAnimate) -> Result<CameraTracks, SceneError> {
        Ok(CameraTracks {
            origin: self.vec_track("camera.animate.origin", &a.origin)?,
            target: self.vec_track("camera.animate.target", &a.target)?,
            up: self.vec_track("camera.animate.up", &a.up)?,
            fov_y_deg: self.track("camera.animate.fov_y_deg", &a.fov_y_deg, |v| finite(*v), |_| {})?,
        })
    }

    /// A light's tracks; `has_position` / `has_direction` say what its type has.
    pub(super) fn light_tracks(
        &self,
        i: usize,
        span: std::ops::Range<usize>,
        a: &LightAnimate,
        has_position: bool,
        has_direction: bool,
    ) -> Result<LightTracks, SceneError> {
        let key = |k: &str| format!("light[{i}].animate.{k}");
        if a.position.is_some() && !has_position {
            return Err(self.invalid(span, &key("position"), "a directional light has no position"));
        }
        if a.direction.is_some() && !has_direction {
            return Err(self.invalid(span, &key("direction"), "a point light has no direction"));
        }
        Ok(LightTracks {
            position: self.vec_track(&key("position"), &a.position)?,
            direction: self.vec_track(&key("direction"), &a.direction)?,
            intensity: self.track(
                &key("intensity"),
                &a.intensity,
                |v| {
                    let v = finite(DVec3::from(*v))?;
                    if v.min_element() < 0.0 {
                        return Err("intensity must be non-negative".into());
                    }
                    Ok(v)
                },
                |_| {},
            )?,
        })
    }

    pub(super) fn transform_tracks(
        &self,
        prefix: &str,
        span: std::ops::Range<usize>,
        a: &TransformAnimate,
    ) -> Result<TransformTracks, SceneError> {
        let key = |k: &str| format!("{prefix}.animate.{k}");
        let rotate = match (&a.rotate, &a.rotate_axis_deg) {
            (Some(_), Some(_)) => {
                return Err(self.invalid(span, &key("rotate"), "animate `rotate` or `rotate_axis_deg`, not both"));
            }
            (Some(_), None) => self.track(
                &key("rotate"),
                &a.rotate,
                |&[x, y, z, w]| {
                    let q = DQuat::from_xyzw(x, y, z, w);
                    if !(q.is_finite() && (q.length() - 1.0).abs() < 1e-3) {
                        return Err("must be a unit quaternion [x, y, z, w]".into());
                    }
                    Ok(q.normalize())
                },
                align_hemispheres,
            )?,
            _ => self.track(
                &key("rotate_axis_deg"),
                &a.rotate_axis_deg,
                |&[x, y, z, deg]| {
                    let axis = DVec3::new(x, y, z);
                    if !(axis.is_finite() && axis.length() > 0.0 && deg.is_finite()) {
                        return Err("needs a finite, non-zero axis and finite degrees".into());
                    }
                    Ok(DQuat::from_axis_angle(axis.normalize(), deg.to_radians()))
                },
                align_hemispheres,
            )?,
        };
        Ok(TransformTracks {
            translate: self.vec_track(&key("translate"), &a.translate)?,
            rotate,
            scale: self.track(
                &key("scale"),
                &a.scale,
                |s| {
                    let s = match s {
                        ScaleToml::Uniform(s) => DVec3::splat(*s),
                        ScaleToml::PerAxis(s) => DVec3::from(*s),
                    };
                    if !(s.is_finite() && s.min_element() > 0.0) {
                        return Err("scale must be finite and positive".into());
                    }
                    Ok(s)
                },
                |_| {},
            )?,
        })
    }
}

fn finite<T: Animatable>(v: T) -> Result<T, String> {
    if v.is_finite() { Ok(v) } else { Err("must be finite (no NaN or infinity)".into()) }
}
