//! Animation: keyframe tracks and frame-numbered files.
//!
//! Input: keys and patterns as the scene file ([`crate::scene::animated`]) and the
//! command line give them. Output: values at a frame ([`Track::sample`]) and file
//! names at a frame ([`FramePattern::expand`]). Nothing here reads a scene or
//! renders; the per-frame scene is built by [`crate::scene::AnimatedScene`] and
//! the frame loop is [`crate::sequence`].
//!
//! Invariants: everything is a pure function of its inputs and the frame number,
//! so a frame evaluates the same whichever machine, range or order renders it.

pub mod pattern;
pub mod track;

pub use pattern::{FramePattern, FrameRange, MAX_FRAME, MissingFrame, PatternError, RangeError};
pub use track::{Animatable, Interpolation, Key, Track, TrackError, slerp};
