//! Keyframe tracks: a value per key frame, interpolated between keys.
//!
//! Input: keys `(frame, value)` in strictly increasing frame order and an
//! [`Interpolation`]. Output: [`Track::sample`], the value at any frame.
//!
//! - **Linear** mixes the two keys around the frame: `lerp` for numbers and
//!   vectors, `slerp` along the short arc for rotations.
//! - **Smooth** is a Catmull–Rom spline through the keys, evaluated with the
//!   Barry–Goldman pyramid of mixes, so it takes the real key times into account
//!   (keys need not be evenly spaced: motion at constant speed stays constant,
//!   however the keys are placed) and works unchanged for rotations with `slerp`
//!   as the mix (a spherical Catmull–Rom; no squad control points to build). At
//!   the first and last key a phantom key is reflected through the end key (the
//!   end tangent is the one-sided difference), so a two-key smooth track is
//!   linear.
//! - **Step** holds each key's value until the next key.
//!
//! Before the first key and after the last the track holds the end value. At a
//! key frame the key's value comes back exactly (no rounding), so keyed frames
//! render what the scene file says.
//!
//! Invariants: a [`Track`] has at least one key, finite values, strictly
//! increasing frames; rotation keys are unit quaternions, each flipped into the
//! hemisphere of the one before so that consecutive keys are joined along the
//! short arc. Cost: a binary search and at most six mixes per sample.

use glam::{DQuat, DVec3, DVec4};

/// How a track moves between keys.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Interpolation {
    #[default]
    Linear,
    /// Catmull–Rom.
    Smooth,
    Step,
}

/// A value that can be keyed: it knows how to mix two of itself.
pub trait Animatable: Copy + std::fmt::Debug {
    /// The value a fraction `t` of the way from `a` to `b`; `t` may leave
    /// `[0, 1]` (the smooth pyramid extrapolates).
    fn mix(a: Self, b: Self, t: f64) -> Self;
    /// Whether every component is finite.
    fn is_finite(&self) -> bool;
}

impl Animatable for f64 {
    fn mix(a: f64, b: f64, t: f64) -> f64 {
        a + (b - a) * t
    }
    fn is_finite(&self) -> bool {
        f64::is_finite(*self)
    }
}

impl Animatable for DVec3 {
    fn mix(a: DVec3, b: DVec3, t: f64) -> DVec3 {
        a + (b - a) * t
    }
    fn is_finite(&self) -> bool {
        DVec3::is_finite(*self)
    }
}

impl Animatable for DQuat {
    fn mix(a: DQuat, b: DQuat, t: f64) -> DQuat {
        slerp(a, b, t)
    }
    fn is_finite(&self) -> bool {
        DQuat::is_finite(*self)
    }
}

/// Spherical linear interpolation of unit quaternions along the short arc
/// (`b` is negated when it lies in the other hemisphere, since `q` and `−q` are
/// the same rotation). Near-identical rotations fall back to a normalized lerp,
/// where `sin θ` would lose its digits.
pub fn slerp(a: DQuat, b: DQuat, t: f64) -> DQuat {
    let mut dot = a.dot(b);
    let b = if dot < 0.0 {
        dot = -dot;
        -b
    } else {
        b
    };
    if dot > 0.999_999 {
        let (va, vb) = (DVec4::from(a), DVec4::from(b));
        return DQuat::from_vec4(va + (vb - va) * t).normalize();
    }
    let theta = dot.min(1.0).acos();
    let s = theta.sin();
    let wa = ((1.0 - t) * theta).sin() / s;
    let wb = (t * theta).sin() / s;
    DQuat::from_vec4(DVec4::from(a) * wa + DVec4::from(b) * wb).normalize()
}

/// One key.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Key<T> {
    pub frame: f64,
    pub value: T,
}

/// Why a list of keys cannot make a track; `index` is the offending key.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TrackError {
    #[error("a track needs at least one key")]
    Empty,
    #[error("key {index}: frame {frame} does not come after frame {previous}: keys must be in increasing frame order")]
    OutOfOrder { index: usize, frame: f64, previous: f64 },
    #[error("key {index}: the frame must be finite")]
    BadFrame { index: usize },
    #[error("key {index}: the value must be finite (no NaN or infinity)")]
    NotFinite { index: usize },
}

/// A keyed value.
#[derive(Clone, Debug, PartialEq)]
pub struct Track<T> {
    interpolation: Interpolation,
    keys: Vec<Key<T>>,
}

impl<T: Animatable> Track<T> {
    /// Checks the keys (see the module invariants) and makes a track.
    pub fn new(interpolation: Interpolation, keys: Vec<Key<T>>) -> Result<Track<T>, TrackError> {
        if keys.is_empty() {
            return Err(TrackError::Empty);
        }
        for (index, k) in keys.iter().enumerate() {
            if !k.frame.is_finite() {
                return Err(TrackError::BadFrame { index });
            }
            if !k.value.is_finite() {
                return Err(TrackError::NotFinite { index });
            }
            if index > 0 && k.frame <= keys[index - 1].frame {
                return Err(TrackError::OutOfOrder { index, frame: k.frame, previous: keys[index - 1].frame });
            }
        }
        Ok(Track { interpolation, keys })
    }

    /// A track that holds one value.
    pub fn constant(value: T) -> Track<T> {
        Track { interpolation: Interpolation::Step, keys: vec![Key { frame: 0.0, value }] }
    }

    pub fn keys(&self) -> &[Key<T>] {
        &self.keys
    }

    pub fn interpolation(&self) -> Interpolation {
        self.interpolation
    }

    /// The value at `frame` (held before the first key and after the last).
    pub fn sample(&self, frame: f64) -> T {
        let keys = &self.keys;
        let n = keys.len();
        // `i` = the number of keys at or before `frame`.
        let i = keys.partition_point(|k| k.frame <= frame);
        if i == 0 {
            return keys[0].value;
        }
        if i == n || keys[i - 1].frame == frame {
            return keys[i - 1].value;
        }
        let (a, b) = (&keys[i - 1], &keys[i]);
        match self.interpolation {
            Interpolation::Step => a.value,
            Interpolation::Linear => T::mix(a.value, b.value, (frame - a.frame) / (b.frame - a.frame)),
            Interpolation::Smooth => {
                let before = if i >= 2 { keys[i - 2] } else { reflect(b, a) };
                let after = if i + 1 < n { keys[i + 1] } else { reflect(a, b) };
                barry_goldman([before, *a, *b, after], frame)
            }
        }
    }
}

/// The phantom key beyond `end`, mirroring `inner` through it in time and value.
fn reflect<T: Animatable>(inner: &Key<T>, end: &Key<T>) -> Key<T> {
    Key { frame: 2.0 * end.frame - inner.frame, value: T::mix(inner.value, end.value, 2.0) }
}

/// Catmull–Rom between `k[1]` and `k[2]` at `t`, by the Barry–Goldman pyramid.
fn barry_goldman<T: Animatable>(k: [Key<T>; 4], t: f64) -> T {
    let f = |i: usize, j: usize, a: T, b: T| T::mix(a, b, (t - k[i].frame) / (k[j].frame - k[i].frame));
    let a1 = f(0, 1, k[0].value, k[1].value);
    let a2 = f(1, 2, k[1].value, k[2].value);
    let a3 = f(2, 3, k[2].value, k[3].value);
    let b1 = f(0, 2, a1, a2);
    let b2 = f(1, 3, a2, a3);
    f(1, 2, b1, b2)
}

/// Puts every rotation key into the hemisphere of the key before it, so that
/// the mixes between neighbours follow the short arc.
pub fn align_hemispheres(keys: &mut [Key<DQuat>]) {
    for i in 1..keys.len() {
        if keys[i - 1].value.dot(keys[i].value) < 0.0 {
            keys[i].value = -keys[i].value;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn keys<T: Copy>(v: &[(f64, T)]) -> Vec<Key<T>> {
        v.iter().map(|&(frame, value)| Key { frame, value }).collect()
    }

    fn track(i: Interpolation, v: &[(f64, f64)]) -> Track<f64> {
        Track::new(i, keys(v)).unwrap()
    }

    #[test]
    fn linear_step_and_hold_at_the_ends() {
        let t = track(Interpolation::Linear, &[(1.0, 0.0), (11.0, 10.0), (21.0, 0.0)]);
        assert_eq!(t.sample(6.0), 5.0);
        assert_eq!(t.sample(16.0), 5.0);
        assert_eq!(t.sample(0.0), 0.0);
        assert_eq!(t.sample(-100.0), 0.0);
        assert_eq!(t.sample(11.0), 10.0);
        assert_eq!(t.sample(1000.0), 0.0);
        let s = track(Interpolation::Step, &[(1.0, 2.0), (5.0, 7.0)]);
        assert_eq!(s.sample(4.999), 2.0);
        assert_eq!(s.sample(5.0), 7.0);
        assert_eq!(s.sample(9.0), 7.0);
    }

    #[test]
    fn smooth_matches_hand_computed_catmull_rom() {
        // Evenly spaced keys of t³ at t = 0, 1, 2, 3 (frames ×4). On [1, 2] the
        // tangents are (8 − 0)/2 = 4 and (27 − 1)/2 = 13; the cubic Hermite at
        // s = 1/4 is 27/32·1 + 9/64·4 + 5/32·8 − 3/64·13 = 2.046875.
        let t = track(Interpolation::Smooth, &[(0.0, 0.0), (4.0, 1.0), (8.0, 8.0), (12.0, 27.0)]);
        assert!((t.sample(5.0) - 2.046875).abs() < 1e-12, "{}", t.sample(5.0));
        assert!((t.sample(6.0) - 3.375).abs() < 1e-12);
        assert_eq!(t.sample(8.0), 8.0);
        // The last segment uses the phantom key 2·27 − 8 = 46 at frame 16:
        // tangents (27 − 1)/2 = 13 and (46 − 8)/2 = 19 (per 4 frames), so the
        // midpoint is (8 + 27)/2 + (13 − 19)/8 = 16.75.
        assert!((t.sample(10.0) - 16.75).abs() < 1e-12, "{}", t.sample(10.0));
    }

    #[test]
    fn smooth_keeps_constant_speed_with_uneven_keys_and_two_keys_are_linear() {
        let t = track(Interpolation::Smooth, &[(0.0, 0.0), (1.0, 1.0), (7.0, 7.0), (8.0, 8.0)]);
        for f in [0.5, 2.0, 3.5, 6.0, 7.5] {
            assert!((t.sample(f) - f).abs() < 1e-12, "{f}: {}", t.sample(f));
        }
        let two = track(Interpolation::Smooth, &[(2.0, 1.0), (6.0, 3.0)]);
        assert!((two.sample(3.0) - 1.5).abs() < 1e-15);
    }

    #[test]
    fn vectors_interpolate_per_component() {
        let t = Track::new(
            Interpolation::Linear,
            keys(&[(0.0, DVec3::new(0.0, 2.0, -4.0)), (4.0, DVec3::new(4.0, 2.0, 0.0))]),
        )
        .unwrap();
        assert_eq!(t.sample(1.0), DVec3::new(1.0, 2.0, -3.0));
    }

    fn about_y(deg: f64) -> DQuat {
        DQuat::from_axis_angle(DVec3::Y, deg.to_radians())
    }

    fn same_rotation(a: DQuat, b: DQuat) -> bool {
        a.dot(b).abs() > 1.0 - 1e-12
    }

    #[test]
    fn slerp_takes_the_short_arc() {
        // 0° to 200° about +Y: the short way is 160° the other way round, so the
        // midpoint is −80°, not +100°.
        let mid = slerp(about_y(0.0), about_y(200.0), 0.5);
        assert!(same_rotation(mid, about_y(-80.0)), "{mid:?}");
        // A key given as −q (the same rotation) changes nothing.
        let mid = slerp(DQuat::IDENTITY, -about_y(90.0), 0.5);
        assert!(same_rotation(mid, about_y(45.0)), "{mid:?}");
        let p = mid * DVec3::X;
        let want = DVec3::new(45f64.to_radians().cos(), 0.0, -45f64.to_radians().sin());
        assert!((p - want).length() < 1e-12, "{p}");
        // The ends are the keys.
        assert!(same_rotation(slerp(about_y(10.0), about_y(70.0), 0.0), about_y(10.0)));
        assert!(same_rotation(slerp(about_y(10.0), about_y(70.0), 1.0), about_y(70.0)));
        // Nearly equal rotations do not divide by sin θ ≈ 0.
        let q = slerp(about_y(1e-9), about_y(2e-9), 0.5);
        assert!(q.is_finite() && same_rotation(q, about_y(1.5e-9)));
    }

    #[test]
    fn rotation_tracks_hold_the_ends_and_keep_constant_angular_speed() {
        let mut k = keys(&[(1.0, about_y(0.0)), (2.0, about_y(30.0)), (4.0, about_y(90.0))]);
        align_hemispheres(&mut k);
        let smooth = Track::new(Interpolation::Smooth, k.clone()).unwrap();
        assert!(same_rotation(smooth.sample(3.0), about_y(60.0)));
        assert!(same_rotation(smooth.sample(1.5), about_y(15.0)));
        assert_eq!(smooth.sample(0.0), k[0].value);
        assert_eq!(smooth.sample(4.0), k[2].value);
        assert_eq!(smooth.sample(9.0), k[2].value);
        let linear = Track::new(Interpolation::Linear, k).unwrap();
        assert!(same_rotation(linear.sample(3.0), about_y(60.0)));
    }

    #[test]
    fn hemispheres_are_aligned_so_a_track_never_takes_the_long_way() {
        let mut k = keys(&[(0.0, about_y(170.0)), (1.0, -about_y(190.0))]);
        assert!(k[0].value.dot(k[1].value) < 0.0);
        align_hemispheres(&mut k);
        assert!(k[0].value.dot(k[1].value) > 0.0);
        let t = Track::new(Interpolation::Smooth, k).unwrap();
        assert!(same_rotation(t.sample(0.5), about_y(180.0)));
    }

    #[test]
    fn bad_keys_are_refused_with_the_key_index() {
        let e = Track::new(Interpolation::Linear, keys(&[(1.0, 0.0), (3.0, 1.0), (2.0, 2.0)]));
        assert!(matches!(e, Err(TrackError::OutOfOrder { index: 2, .. })), "{e:?}");
        let e = Track::new(Interpolation::Linear, keys(&[(1.0, 0.0), (1.0, 1.0)]));
        assert!(matches!(e, Err(TrackError::OutOfOrder { index: 1, .. })));
        let e = Track::new(Interpolation::Linear, keys(&[(1.0, 0.0), (2.0, f64::NAN)]));
        assert_eq!(e, Err(TrackError::NotFinite { index: 1 }));
        let e = Track::<f64>::new(Interpolation::Linear, vec![]);
        assert_eq!(e, Err(TrackError::Empty));
    }
}
