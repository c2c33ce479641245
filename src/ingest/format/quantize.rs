//! Quantization of points and radii to 16-bit integers local to a chunk's box.
//!
//! A coordinate `x` in `[min, min + extent]` is stored as
//! `q = round((x - min) / extent · 65535)` and read back as `min + q · step` with
//! `step = extent / 65535`, so the error is at most `step / 2 = extent / 131070`
//! plus the rounding of the f32 result. Quantizing runs in f64 so the only f32
//! error is that final rounding.

use crate::geom::Bounds;
use glam::Vec3;

pub const LEVELS: f64 = 65535.0;

/// The largest error per axis of a point quantized to `bounds`, including the f32
/// rounding of the dequantized value.
pub fn point_error_bound(bounds: &Bounds) -> Vec3 {
    let half_step = bounds.extent() / 131070.0;
    let magnitude = bounds.min.abs().max(bounds.max.abs());
    half_step + magnitude * (2.0 * f32::EPSILON)
}

/// Quantizes one coordinate to a u16 in `[lo, lo + extent]`.
pub fn quantize(x: f32, lo: f32, extent: f32) -> u16 {
    if extent <= 0.0 {
        return 0;
    }
    let t = ((f64::from(x) - f64::from(lo)) / f64::from(extent) * LEVELS).round();
    t.clamp(0.0, LEVELS) as u16
}

/// The per-axis dequantization step of a box.
pub fn step(bounds: &Bounds) -> Vec3 {
    (bounds.extent().as_dvec3() / LEVELS).as_vec3()
}

/// Dequantizes a point; `step` comes from [`step`].
#[inline]
pub fn dequantize(q: [u16; 3], min: Vec3, step: Vec3) -> Vec3 {
    min + Vec3::new(f32::from(q[0]), f32::from(q[1]), f32::from(q[2])) * step
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_error_within_bound() {
        let b = Bounds::new(Vec3::new(-11.83, -14.26, -18.62), Vec3::new(10.5, 14.2, 4.59));
        let bound = point_error_bound(&b);
        let s = step(&b);
        let mut worst = Vec3::ZERO;
        for i in 0..10_000 {
            let t = (i as f32 * 0.618_034).fract();
            let p = b.min + b.extent() * Vec3::new(t, (t * 7.0).fract(), (t * 13.0).fract());
            let q = [
                quantize(p.x, b.min.x, b.extent().x),
                quantize(p.y, b.min.y, b.extent().y),
                quantize(p.z, b.min.z, b.extent().z),
            ];
            worst = worst.max((dequantize(q, b.min, s) - p).abs());
        }
        assert!(worst.cmple(bound).all(), "worst {worst} bound {bound}");
        // The bound is tight: a random sample gets close to half a step.
        assert!(worst.x > 0.9 * b.extent().x / 131070.0);
    }

    #[test]
    fn flat_axis_quantizes_to_zero() {
        assert_eq!(quantize(3.0, 3.0, 0.0), 0);
        assert_eq!(quantize(5.0, 0.0, 1.0), 65535);
    }
}
