//! A batch of curves sharing one set of arrays — a USD `BasisCurves` prim or an
//! Alembic curve object — turned into strands.
//!
//! Input: a [`Batch`]: the vertex count of each curve, all their points (already
//! in output space), the curve kind (linear, or cubic in a [`Basis`]), the
//! [`Wrap`] and the widths ([`Widths`], diameters, as both formats define them).
//! Output: one strand per curve, handed to the [`Emitter`] in order. Linear
//! curves keep their points (a periodic one repeats its first point at the end);
//! cubic curves are tessellated by [`super::cubic`], exactly as pbrt curves are
//! (a Bézier curve's trailing vertices that complete no segment are ignored, as
//! USD counts segments). Radius = width / 2 × `width_scale` (the transform's
//! scale).
//!
//! Widths by interpolation: `Constant` (one value), `Uniform` (one per curve),
//! `Vertex` (one per point; on a cubic curve interpolated by the curve's own
//! basis, negative overshoot clamped to 0) and `Varying` (one per segment end:
//! segments + 1 per nonperiodic curve, segments per periodic one; linear
//! between them). A count that does not fit its interpolation is an error, as is
//! a negative or non-finite width.
//!
//! Invariants: the counts are checked before any strand is made (each ≥ 0, their
//! sum equal to the number of points, so nothing indexes out of range); errors are
//! built by the caller's `err`, which names the file and the place (prim or
//! object path, byte offset). Cost: one pass; memory is one curve's segments and
//! tessellation.

use super::cubic::{self, Basis, Wrap};
use super::{Emitter, ImportError, Strand};
use glam::Vec3;

/// How a batch's curves are interpolated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Kind {
    Linear,
    Cubic(Basis),
}

/// The widths (diameters) of a batch, by interpolation.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Widths<'a> {
    None,
    Constant(f32),
    Uniform(&'a [f32]),
    Vertex(&'a [f32]),
    Varying(&'a [f32]),
}

/// The arrays of one batch of curves.
pub(crate) struct Batch<'a> {
    pub counts: &'a [i64],
    pub points: &'a [Vec3],
    pub kind: Kind,
    pub wrap: Wrap,
    pub widths: Widths<'a>,
    /// Multiplies every radius (the scale of the transform applied to the points).
    pub width_scale: f32,
}

/// The number of segments of a curve of `n` points (`None`: too few points).
fn segment_count(kind: Kind, wrap: Wrap, n: usize) -> Option<usize> {
    match (kind, wrap) {
        (Kind::Linear, Wrap::Periodic) => (n >= 2).then_some(n),
        (Kind::Linear, _) => (n >= 2).then(|| n - 1),
        (Kind::Cubic(Basis::Bezier), Wrap::Periodic) => (n >= 3).then_some(n / 3),
        (Kind::Cubic(Basis::Bezier), _) => (n >= 4).then(|| (n - 1) / 3),
        (Kind::Cubic(_), Wrap::Periodic) => (n >= 3).then_some(n),
        (Kind::Cubic(_), Wrap::Pinned) => (n >= 2).then(|| n - 1),
        (Kind::Cubic(_), Wrap::Nonperiodic) => (n >= 4).then(|| n - 3),
    }
}

/// The number of varying values of a curve of `segments` segments.
fn varying_count(wrap: Wrap, segments: usize) -> usize {
    if wrap == Wrap::Periodic { segments } else { segments + 1 }
}

/// Checks the counts and widths of `batch` against its points.
fn check(batch: &Batch<'_>, err: &dyn Fn(String) -> ImportError) -> Result<(), ImportError> {
    let mut total: u64 = 0;
    let mut varying: u64 = 0;
    for (i, &n) in batch.counts.iter().enumerate() {
        let Ok(n) = u64::try_from(n) else {
            return Err(err(format!("curveVertexCounts: curve {i} has a negative vertex count {n}")));
        };
        total = total.saturating_add(n);
        if total > batch.points.len() as u64 {
            break;
        }
        if let Some(s) = segment_count(batch.kind, batch.wrap, n as usize) {
            varying += varying_count(batch.wrap, s) as u64;
        } else if n >= 2 || batch.kind != Kind::Linear {
            return Err(err(format!(
                "curve {i}: {n} vertices do not make a {} {} curve",
                wrap_name(batch.wrap),
                kind_name(batch.kind)
            )));
        } else {
            varying += n;
        }
    }
    if total != batch.points.len() as u64 {
        return Err(err(format!(
            "the vertex counts of the {} curves add up to {}{total}, but there are {} points",
            batch.counts.len(),
            if total > batch.points.len() as u64 { "at least " } else { "" },
            batch.points.len()
        )));
    }
    let (values, want, what): (&[f32], u64, &str) = match &batch.widths {
        Widths::None => return Ok(()),
        Widths::Constant(w) => (std::slice::from_ref(w), 1, "constant"),
        Widths::Uniform(w) => (w, batch.counts.len() as u64, "uniform (one per curve)"),
        Widths::Vertex(w) => (w, total, "vertex (one per point)"),
        Widths::Varying(w) => (w, varying, "varying (one per segment end)"),
    };
    if values.len() as u64 != want {
        return Err(err(format!("widths: {} values, but {what} interpolation needs {want}", values.len())));
    }
    if let Some((i, w)) = values.iter().enumerate().find(|(_, w)| !(w.is_finite() && **w >= 0.0)) {
        return Err(err(format!("widths: value {i} is {w}, not a finite width ≥ 0")));
    }
    Ok(())
}

fn kind_name(kind: Kind) -> &'static str {
    match kind {
        Kind::Linear => "linear",
        Kind::Cubic(Basis::Bezier) => "cubic Bézier",
        Kind::Cubic(Basis::Bspline) => "cubic B-spline",
        Kind::Cubic(Basis::CatmullRom) => "cubic Catmull-Rom",
    }
}

fn wrap_name(wrap: Wrap) -> &'static str {
    match wrap {
        Wrap::Nonperiodic => "nonperiodic",
        Wrap::Periodic => "periodic",
        Wrap::Pinned => "pinned",
    }
}

/// Hands every curve of `batch` to `out` as a strand.
pub(crate) fn emit(
    batch: &Batch<'_>,
    out: &mut Emitter<'_, '_>,
    err: &dyn Fn(String) -> ImportError,
) -> Result<(), ImportError> {
    check(batch, err)?;
    let mut strand = Strand::default();
    let (mut first, mut first_varying) = (0usize, 0usize);
    for (i, &n) in batch.counts.iter().enumerate() {
        let n = n as usize;
        let cp = &batch.points[first..first + n];
        let segments = segment_count(batch.kind, batch.wrap, n).unwrap_or(0);
        strand.clear();
        let half = 0.5 * batch.width_scale;
        let width = |w: f32| Some(half * w.max(0.0));
        match batch.kind {
            Kind::Linear => {
                strand.points.extend_from_slice(cp);
                if batch.wrap == Wrap::Periodic && n >= 2 {
                    strand.points.push(cp[0]);
                }
                let len = strand.points.len();
                let per_point = |w: &[f32]| -> Vec<f32> { (0..len).map(|k| half * w[k % n]).collect() };
                let radii = match batch.widths {
                    Widths::None => None,
                    Widths::Constant(w) => Some(vec![half * w; len]),
                    Widths::Uniform(w) => Some(vec![half * w[i]; len]),
                    Widths::Vertex(w) => Some(per_point(&w[first..first + n])),
                    // On a linear curve the varying values sit on the vertices, like vertex ones.
                    Widths::Varying(w) => Some(per_point(&w[first_varying..first_varying + n])),
                };
                strand.radii = radii;
            }
            Kind::Cubic(basis) => {
                let segs = cubic::segments(cp, basis, batch.wrap).map_err(|e| err(format!("curve {i}: {e}")))?;
                let width_segs = match batch.widths {
                    Widths::Vertex(w) => {
                        let as_points: Vec<Vec3> =
                            w[first..first + n].iter().map(|&w| Vec3::new(w, 0.0, 0.0)).collect();
                        Some(
                            cubic::segments(&as_points, basis, batch.wrap)
                                .map_err(|e| err(format!("curve {i}: {e}")))?,
                        )
                    }
                    _ => None,
                };
                let varying = match batch.widths {
                    Widths::Varying(w) => &w[first_varying..first_varying + varying_count(batch.wrap, segments)],
                    _ => &[][..],
                };
                let mut radii = Vec::new();
                cubic::tessellate(&segs, &mut strand.points, |s, t| {
                    let w = match batch.widths {
                        Widths::None => None,
                        Widths::Constant(w) => width(w),
                        Widths::Uniform(w) => width(w[i]),
                        Widths::Vertex(_) => width_segs.as_ref().map(|b| half * cubic::eval(&b[s], t).x.max(0.0)),
                        Widths::Varying(_) => {
                            let (a, b) = (varying[s], varying[(s + 1) % varying.len()]);
                            width(a + (b - a) * t)
                        }
                    };
                    radii.extend(w);
                })
                .map_err(|e| err(format!("curve {i}: {e}")))?;
                strand.radii = (!radii.is_empty()).then_some(radii);
            }
        }
        if !strand.points.iter().all(|p| p.is_finite()) {
            return Err(err(format!("curve {i}: a point is not finite")));
        }
        out.emit(&strand)?;
        first += n;
        first_varying += segment_count(batch.kind, batch.wrap, n).map_or(n, |s| varying_count(batch.wrap, s));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ingest::import::ImportReport;
    use std::path::Path;

    fn run(batch: &Batch<'_>) -> Result<(Vec<Strand>, ImportReport), String> {
        let mut got = Vec::new();
        let mut sink = |s: &Strand| -> Result<(), ImportError> {
            got.push(s.clone());
            Ok(())
        };
        let mut out = Emitter::new(&mut sink);
        let err = |what: String| ImportError::invalid(Path::new("c"), crate::Place::Object("/c".into()), what);
        emit(batch, &mut out, &err).map_err(|e| e.to_string())?;
        let report = out.report;
        Ok((got, report))
    }

    fn batch<'a>(counts: &'a [i64], points: &'a [Vec3], kind: Kind, widths: Widths<'a>) -> Batch<'a> {
        Batch { counts, points, kind, wrap: Wrap::Nonperiodic, widths, width_scale: 1.0 }
    }

    fn line(n: usize) -> Vec<Vec3> {
        (0..n).map(|i| Vec3::new(0.0, i as f32, 0.0)).collect()
    }

    #[test]
    fn linear_curves_keep_their_points_and_halve_their_widths() {
        let p = line(5);
        let (s, r) = run(&batch(&[3, 2], &p, Kind::Linear, Widths::Vertex(&[2.0, 1.0, 0.0, 4.0, 4.0]))).unwrap();
        assert_eq!((r.strands, r.points), (2, 5));
        assert_eq!(s[0].radii.as_deref(), Some(&[1.0, 0.5, 0.0][..]));
        assert_eq!(s[1].points, p[3..]);
        let (s, _) = run(&batch(&[3, 2], &p, Kind::Linear, Widths::Uniform(&[2.0, 6.0]))).unwrap();
        assert_eq!(s[1].radii.as_deref(), Some(&[3.0, 3.0][..]));
        let mut closed = batch(&[3, 2], &p, Kind::Linear, Widths::Constant(1.0));
        closed.wrap = Wrap::Periodic;
        let (s, _) = run(&closed).unwrap();
        assert_eq!((s[0].points.len(), s[0].points[3]), (4, p[0]), "a periodic linear curve is closed");
    }

    #[test]
    fn cubic_widths_follow_the_basis() {
        let p = line(7);
        let w = [2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0];
        let (s, _) = run(&batch(&[7], &p, Kind::Cubic(Basis::Bezier), Widths::Vertex(&w))).unwrap();
        assert_eq!(s[0].points, vec![p[0], p[3], p[6]]);
        assert_eq!(s[0].radii.as_deref(), Some(&[1.0, 1.0, 1.0][..]));
        let (s, _) = run(&batch(&[7], &p, Kind::Cubic(Basis::Bezier), Widths::Varying(&[0.0, 2.0, 4.0]))).unwrap();
        assert_eq!(s[0].radii.as_deref(), Some(&[0.0, 1.0, 2.0][..]), "varying: one per segment end");
        let (s, _) = run(&batch(&[7], &p, Kind::Cubic(Basis::Bspline), Widths::None)).unwrap();
        assert!((s[0].points[0] - p[1]).length() < 1e-6 && s[0].radii.is_none());
    }

    #[test]
    fn bad_counts_and_widths_are_errors() {
        let p = line(4);
        for (counts, kind, widths, want) in [
            (&[3, 2][..], Kind::Linear, Widths::None, "add up to at least 5"),
            (&[3][..], Kind::Linear, Widths::None, "add up to 3"),
            (&[-1, 5][..], Kind::Linear, Widths::None, "negative"),
            (&[4][..], Kind::Linear, Widths::Vertex(&[1.0]), "needs 4"),
            (&[4][..], Kind::Linear, Widths::Constant(-1.0), "not a finite width"),
            (&[4][..], Kind::Linear, Widths::Constant(f32::NAN), "not a finite width"),
            (&[4][..], Kind::Cubic(Basis::Bezier), Widths::Varying(&[1.0]), "needs 2"),
            (&[2, 2][..], Kind::Cubic(Basis::Bspline), Widths::None, "curve 0: 2 vertices"),
        ] {
            let e = run(&batch(counts, &p, kind, widths)).unwrap_err();
            assert!(e.contains(want) && e.contains("/c"), "{counts:?}: {e}");
        }
        let (_, r) = run(&batch(&[1, 3], &p, Kind::Linear, Widths::None)).unwrap();
        assert_eq!((r.strands, r.dropped_strands), (1, 1), "a one-point linear curve is dropped");
    }
}
