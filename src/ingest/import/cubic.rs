//! Cubic curves as Bézier segments, and their tessellation into polylines: the
//! geometry the pbrt, USD and Alembic importers share.
//!
//! Input: a curve's control points in one of the cubic bases (Bézier, uniform
//! B-spline, Catmull-Rom; pbrt's quadratics are elevated to cubic exactly) and how
//! its ends are treated ([`Wrap`]). Output: the curve's cubic Bézier segments
//! ([`segments`], [`bezier_segments`]), then the points of their tessellation
//! ([`tessellate`]).
//!
//! Conversions (exact, per segment of control points `p0..p3`):
//! - uniform B-spline → Bézier: `(p0 + 4p1 + p2)/6, (2p1 + p2)/3, (p1 + 2p2)/3,
//!   (p1 + 4p2 + p3)/6`;
//! - Catmull-Rom → Bézier: `p1, p1 + (p2 − p0)/6, p2 − (p3 − p1)/6, p2`.
//!
//! Wrap (as USD `BasisCurves` defines it): `nonperiodic` uses the points as they
//! are (Bézier: 4 + 3k points make k + 1 segments; B-spline and Catmull-Rom: n ≥ 4
//! points, n − 3 segments); `periodic` closes the curve by appending its first
//! point (Bézier: 3k points, k segments) or its first three (B-spline,
//! Catmull-Rom: n segments); `pinned` adds a phantom point `2p0 − p1` before the
//! first and `2pₙ₋₁ − pₙ₋₂` after the last (B-spline, Catmull-Rom), so the curve
//! starts and ends on its end points (a pinned Bézier is a nonperiodic one). A
//! Bézier curve whose count does not fit has its trailing points that complete
//! no segment ignored, as USD's `ComputeSegmentCounts` does ([`segments`]; pbrt's
//! [`bezier_segments`] refuses them).
//!
//! Tessellation: each Bézier segment is split at t = ½ until its control polygon
//! is flat within [`FLATNESS`] of its length, at most [`MAX_DEPTH`] levels deep;
//! the points are evaluated on the curve and consecutive segments share their end
//! points. A strand is limited to [`MAX_STRAND_POINTS`] points; points that
//! overflow to infinity are an error. Cost: linear in the output; memory is the
//! segments of one curve.

use super::MAX_STRAND_POINTS;
use glam::Vec3;

/// A sub-curve is flat when its inner control points lie within this fraction of
/// its control polygon's length from its chord: about 4.6° of turn per piece.
pub const FLATNESS: f32 = 0.01;
/// The deepest subdivision: at most 2^8 = 256 pieces per Bézier segment.
pub const MAX_DEPTH: u32 = 8;

/// A cubic basis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Basis {
    Bezier,
    Bspline,
    CatmullRom,
}

/// How a curve's ends are treated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Wrap {
    Nonperiodic,
    Periodic,
    Pinned,
}

/// The control points of a curve with its wrap applied (see the module doc), for
/// a nonperiodic reading. Also used for per-vertex values (widths) that follow
/// the points.
pub(crate) fn wrapped(cp: &[Vec3], basis: Basis, wrap: Wrap) -> Vec<Vec3> {
    let mut out = Vec::with_capacity(cp.len() + 3);
    match (wrap, basis) {
        (Wrap::Nonperiodic, _) | (Wrap::Pinned, Basis::Bezier) => out.extend_from_slice(cp),
        (Wrap::Periodic, Basis::Bezier) => {
            out.extend_from_slice(cp);
            out.extend(cp.first());
        }
        (Wrap::Periodic, _) => {
            out.extend_from_slice(cp);
            out.extend(cp.iter().cycle().take(3.min(cp.len())));
        }
        (Wrap::Pinned, _) => {
            if cp.len() >= 2 {
                out.push(2.0 * cp[0] - cp[1]);
            }
            out.extend_from_slice(cp);
            if let [.., a, b] = cp {
                out.push(2.0 * *b - *a);
            }
        }
    }
    out
}

/// The Bézier segments of a cubic curve in `basis` with `wrap`.
pub(crate) fn segments(cp: &[Vec3], basis: Basis, wrap: Wrap) -> Result<Vec<[Vec3; 4]>, String> {
    let name = match basis {
        Basis::Bezier => "Bézier",
        Basis::Bspline => "B-spline",
        Basis::CatmullRom => "Catmull-Rom",
    };
    if wrap == Wrap::Periodic && cp.len() < 3 {
        return Err(format!("a periodic cubic {name} curve needs at least 3 control points, found {}", cp.len()));
    }
    // Whole Bézier segments only, as USD counts them (`ComputeSegmentCounts`).
    let cp = match (basis, wrap) {
        (Basis::Bezier, Wrap::Periodic) => &cp[..cp.len() - cp.len() % 3],
        (Basis::Bezier, _) if cp.len() >= 4 => &cp[..cp.len() - (cp.len() - 1) % 3],
        _ => cp,
    };
    let cp = wrapped(cp, basis, wrap);
    match basis {
        Basis::Bezier => bezier_segments(&cp, 3, false),
        Basis::Bspline => bezier_segments(&cp, 3, true),
        Basis::CatmullRom => {
            if cp.len() < 4 {
                return Err(format!("a cubic Catmull-Rom curve needs at least 4 control points, found {}", cp.len()));
            }
            Ok(cp.windows(4).map(|w| [w[1], w[1] + (w[2] - w[0]) / 6.0, w[2] - (w[3] - w[1]) / 6.0, w[2]]).collect())
        }
    }
}

/// The cubic Bézier segments of a curve's control points: Bézier of degree 2 or 3
/// (`d + 1 + dk` points), or uniform B-spline of degree 2 or 3 (n ≥ d + 1 points).
pub(crate) fn bezier_segments(cp: &[Vec3], degree: usize, bspline: bool) -> Result<Vec<[Vec3; 4]>, String> {
    let n = cp.len();
    if n < degree + 1 {
        return Err(format!("a degree-{degree} curve needs at least {} control points, found {n}", degree + 1));
    }
    let segments: Vec<[Vec3; 4]> = match (bspline, degree) {
        (false, d) => {
            if !(n - 1).is_multiple_of(d) {
                return Err(format!("a degree-{d} Bézier curve needs {} + {d}k control points, found {n}", d + 1));
            }
            cp.windows(d + 1)
                .step_by(d)
                .map(|w| if d == 3 { [w[0], w[1], w[2], w[3]] } else { elevate(w[0], w[1], w[2]) })
                .collect()
        }
        (true, 3) => cp
            .windows(4)
            .map(|w| {
                let (p0, p1, p2, p3) = (w[0], w[1], w[2], w[3]);
                [(p0 + 4.0 * p1 + p2) / 6.0, (2.0 * p1 + p2) / 3.0, (p1 + 2.0 * p2) / 3.0, (p1 + 4.0 * p2 + p3) / 6.0]
            })
            .collect(),
        (true, _) => cp.windows(3).map(|w| elevate((w[0] + w[1]) * 0.5, w[1], (w[1] + w[2]) * 0.5)).collect(),
    };
    Ok(segments)
}

/// Appends the tessellation of consecutive Bézier `segments` to `points`, calling
/// `at(i, t)` for each point appended (segment `i`, parameter `t` in it), so the
/// caller can add values interpolated along the curve.
pub(crate) fn tessellate(
    segments: &[[Vec3; 4]],
    points: &mut Vec<Vec3>,
    mut at: impl FnMut(usize, f32),
) -> Result<(), String> {
    let mut params = Vec::new();
    for (i, b) in segments.iter().enumerate() {
        params.clear();
        if i == 0 {
            params.push(0.0);
        }
        flatten(b, 0.0, 1.0, 0, &mut params);
        if points.len() + params.len() > MAX_STRAND_POINTS as usize {
            return Err(format!("the tessellated curve has more than {MAX_STRAND_POINTS} points"));
        }
        for &t in &params {
            points.push(eval(b, t));
            at(i, t);
        }
    }
    if !points.iter().all(|p| p.is_finite()) {
        return Err("the curve's points overflow".into());
    }
    Ok(())
}

/// The cubic Bézier equal to a quadratic one.
fn elevate(a: Vec3, b: Vec3, c: Vec3) -> [Vec3; 4] {
    [a, a + (b - a) * (2.0 / 3.0), c + (b - c) * (2.0 / 3.0), c]
}

/// The point at `t` of a cubic Bézier.
pub(crate) fn eval(b: &[Vec3; 4], t: f32) -> Vec3 {
    let s = 1.0 - t;
    b[0] * (s * s * s) + b[1] * (3.0 * s * s * t) + b[2] * (3.0 * s * t * t) + b[3] * (t * t * t)
}

/// Whether a Bézier's control polygon is flat within [`FLATNESS`] of its length.
pub(crate) fn is_flat(b: &[Vec3; 4]) -> bool {
    let length = b[0].distance(b[1]) + b[1].distance(b[2]) + b[2].distance(b[3]);
    if length <= f32::MIN_POSITIVE {
        return true;
    }
    let tolerance = FLATNESS * length;
    let chord = b[3] - b[0];
    let c2 = chord.length_squared();
    [b[1], b[2]].iter().all(|&p| {
        let d = p - b[0];
        if c2 <= f32::MIN_POSITIVE {
            return d.length() <= tolerance;
        }
        let t = d.dot(chord) / c2;
        // An inner point beyond the chord's ends folds the curve back on itself.
        let along = (-FLATNESS..=1.0 + FLATNESS).contains(&t);
        along && (d - chord * t).length() <= tolerance
    })
}

/// Appends the parameters (in `(t0, t1]`, mapped from the sub-curve's `(0, 1]`) of the
/// end points of the flat pieces of `b`.
fn flatten(b: &[Vec3; 4], t0: f32, t1: f32, depth: u32, out: &mut Vec<f32>) {
    if depth >= MAX_DEPTH || is_flat(b) {
        out.push(t1);
        return;
    }
    let (left, right) = split(b);
    let mid = 0.5 * (t0 + t1);
    flatten(&left, t0, mid, depth + 1, out);
    flatten(&right, mid, t1, depth + 1, out);
}

/// de Casteljau split at t = ½.
fn split(b: &[Vec3; 4]) -> ([Vec3; 4], [Vec3; 4]) {
    let ab = (b[0] + b[1]) * 0.5;
    let bc = (b[1] + b[2]) * 0.5;
    let cd = (b[2] + b[3]) * 0.5;
    let abc = (ab + bc) * 0.5;
    let bcd = (bc + cd) * 0.5;
    let mid = (abc + bcd) * 0.5;
    ([b[0], ab, abc, mid], [mid, bcd, cd, b[3]])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(n: usize) -> Vec<Vec3> {
        (0..n).map(|i| Vec3::new(0.0, i as f32, 0.0)).collect()
    }

    #[test]
    fn catmull_rom_passes_through_its_inner_points() {
        let cp = [Vec3::ZERO, Vec3::X, Vec3::new(2.0, 1.0, 0.0), Vec3::new(3.0, 1.0, 0.0), Vec3::new(4.0, 0.0, 0.0)];
        let s = segments(&cp, Basis::CatmullRom, Wrap::Nonperiodic).unwrap();
        assert_eq!(s.len(), 2);
        assert_eq!((s[0][0], s[0][3], s[1][3]), (cp[1], cp[2], cp[3]));
        let pinned = segments(&cp, Basis::CatmullRom, Wrap::Pinned).unwrap();
        assert_eq!((pinned.len(), pinned[0][0], pinned[3][3]), (4, cp[0], cp[4]), "pinned reaches the ends");
    }

    #[test]
    fn wraps_give_the_usd_segment_counts() {
        let six = line(6);
        let count = |b, w| segments(&six, b, w).map(|s| s.len());
        assert_eq!(count(Basis::Bspline, Wrap::Nonperiodic), Ok(3));
        assert_eq!(count(Basis::Bspline, Wrap::Periodic), Ok(6));
        assert_eq!(count(Basis::Bspline, Wrap::Pinned), Ok(5));
        assert_eq!(count(Basis::CatmullRom, Wrap::Periodic), Ok(6));
        assert_eq!(count(Basis::Bezier, Wrap::Periodic), Ok(2));
        assert_eq!(count(Basis::Bezier, Wrap::Nonperiodic), Ok(1), "6 = 4 + 3 · 0, 2 left over");
        assert_eq!(segments(&line(8), Basis::Bezier, Wrap::Periodic).map(|s| s.len()), Ok(2));
        assert!(segments(&line(3), Basis::Bezier, Wrap::Nonperiodic).is_err());
        assert!(bezier_segments(&six, 3, false).is_err(), "pbrt's rule: 6 is not 4 + 3k");
        assert_eq!(segments(&line(7), Basis::Bezier, Wrap::Pinned).map(|s| s.len()), Ok(2));
        let closed = segments(&[Vec3::ZERO, Vec3::X, Vec3::Y], Basis::Bezier, Wrap::Periodic).unwrap();
        assert_eq!(closed[0][3], Vec3::ZERO, "a periodic Bézier ends where it starts");
        assert!(segments(&line(2), Basis::Bspline, Wrap::Periodic).is_err());
        assert!(segments(&line(3), Basis::CatmullRom, Wrap::Nonperiodic).is_err());
    }

    #[test]
    fn tessellation_reports_each_parameter() {
        let s = segments(&line(7), Basis::Bezier, Wrap::Nonperiodic).unwrap();
        let (mut points, mut params) = (Vec::new(), Vec::new());
        tessellate(&s, &mut points, |i, t| params.push((i, t))).unwrap();
        assert_eq!(points, vec![Vec3::ZERO, Vec3::Y * 3.0, Vec3::Y * 6.0]);
        assert_eq!(params, vec![(0, 0.0), (0, 1.0), (1, 1.0)]);
        let overflowing = [[Vec3::ZERO, Vec3::X, Vec3::X * 2.0, Vec3::X * f32::INFINITY]];
        assert!(tessellate(&overflowing, &mut Vec::new(), |_, _| {}).is_err());
    }
}
