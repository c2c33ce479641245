//! Small geometric types shared by every stage: axis-aligned boxes.

use glam::Vec3;

/// An axis-aligned bounding box. The empty box has `min > max` on every axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    pub min: Vec3,
    pub max: Vec3,
}

impl Bounds {
    /// The box that contains nothing; `extend` grows it.
    pub const EMPTY: Bounds = Bounds { min: Vec3::splat(f32::INFINITY), max: Vec3::splat(f32::NEG_INFINITY) };

    pub fn new(min: Vec3, max: Vec3) -> Bounds {
        Bounds { min, max }
    }

    pub fn is_empty(&self) -> bool {
        !(self.min.x <= self.max.x && self.min.y <= self.max.y && self.min.z <= self.max.z)
    }

    pub fn extend(&mut self, p: Vec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }

    pub fn union(&self, other: &Bounds) -> Bounds {
        Bounds { min: self.min.min(other.min), max: self.max.max(other.max) }
    }

    /// The box grown by `r` on every side.
    pub fn grown(&self, r: f32) -> Bounds {
        Bounds { min: self.min - Vec3::splat(r), max: self.max + Vec3::splat(r) }
    }

    pub fn extent(&self) -> Vec3 {
        if self.is_empty() { Vec3::ZERO } else { self.max - self.min }
    }

    pub fn center(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }

    /// The eight corners, for transforming a box into another space.
    pub fn corners(&self) -> [Vec3; 8] {
        let (a, b) = (self.min, self.max);
        [
            Vec3::new(a.x, a.y, a.z),
            Vec3::new(b.x, a.y, a.z),
            Vec3::new(a.x, b.y, a.z),
            Vec3::new(b.x, b.y, a.z),
            Vec3::new(a.x, a.y, b.z),
            Vec3::new(b.x, a.y, b.z),
            Vec3::new(a.x, b.y, b.z),
            Vec3::new(b.x, b.y, b.z),
        ]
    }

    /// The box of `self` after an affine transform.
    pub fn transformed(&self, m: &glam::Mat4) -> Bounds {
        if self.is_empty() {
            return *self;
        }
        let mut out = Bounds::EMPTY;
        for c in self.corners() {
            out.extend(m.transform_point3(c));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_box_grows_to_points() {
        let mut b = Bounds::EMPTY;
        assert!(b.is_empty());
        b.extend(Vec3::new(1.0, 2.0, 3.0));
        b.extend(Vec3::new(-1.0, 0.0, 5.0));
        assert!(!b.is_empty());
        assert_eq!(b.min, Vec3::new(-1.0, 0.0, 3.0));
        assert_eq!(b.extent(), Vec3::new(2.0, 2.0, 2.0));
    }
}

/// `x.floor() as i64` without a call into libm (x86-64's baseline has no
/// rounding instruction): the truncation, stepped down for negative fractions.
/// Saturates like `as` for huge values; NaN gives 0.
#[inline]
pub fn floor_i64(x: f32) -> i64 {
    let i = x as i64;
    if (i as f32) > x { i - 1 } else { i }
}

#[cfg(test)]
mod floor_tests {
    #[test]
    fn floor_matches_the_library() {
        for x in [-2.5f32, -2.0, -0.1, 0.0, 0.3, 1.0, 7.999, 1e9, -1e9] {
            assert_eq!(super::floor_i64(x), x.floor() as i64, "{x}");
        }
        assert_eq!(super::floor_i64(f32::NAN), 0);
    }
}
