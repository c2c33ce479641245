//! pbrt-v3 and pbrt-v4 scene files: the `Shape "curve"` directives.
//!
//! Input: a whole pbrt file, read as a token stream. Every `Shape "curve"` is
//! read with its parameters:
//! - `"point P"` / `"point3 P"`: control points. For the default cubic Bézier basis
//!   a curve of n segments has 4 + 3(n − 1) points; `"string basis" "bspline"` (n + 3
//!   points) is converted to Bézier segments; `"integer degree" 2` (quadratic) is
//!   elevated to cubic exactly. Other degrees and bases are `Unsupported`.
//! - `"float width"`, or `"float width0"` / `"float width1"`: diameters at the start
//!   and end of the whole curve, interpolated linearly along it as pbrt does; the
//!   radius is width / 2. A missing width0/width1 falls back to `width`, and that to
//!   pbrt's default of 1, once any width is given; a curve with no width at all has
//!   no radius (the converter's default applies).
//! - `"string type"`: `flat`, `cylinder` and `ribbon` are accepted (the segment file
//!   renders them alike); ribbon normals, `splitdepth` and other parameters are
//!   skipped.
//!
//! All other directives (including other shapes, transforms, materials, `Include`)
//! are skipped with their parameter lists. Transforms are **not** applied: points
//! are kept in the curve's object space.
//!
//! Output: one strand per `Shape "curve"`: each Bézier segment is tessellated by
//! adaptive subdivision (split at t = ½ until the control polygon is flat within
//! [`FLATNESS`] of its length, at most [`MAX_DEPTH`] levels), and consecutive
//! segments are joined, sharing their end points. Cost: one pass; memory is one
//! curve's parameters and its tessellation.

use super::pbrt_tokens::{Kind, Tokens, is_directive};
use super::{Emitter, ImportError, MAX_STRAND_POINTS, Strand};
use glam::Vec3;
use std::io::BufRead;
use std::path::Path;

/// A sub-curve is flat when its inner control points lie within this fraction of
/// its control polygon's length from its chord: about 4.6° of turn per piece.
pub const FLATNESS: f32 = 0.01;
/// The deepest subdivision: at most 2^8 = 256 pieces per Bézier segment.
pub const MAX_DEPTH: u32 = 8;
/// The most numbers in one parameter list (three per point of the longest strand):
/// a runaway list errors out.
const MAX_VALUES: usize = 3 * MAX_STRAND_POINTS as usize;

/// The parameters of one curve that matter.
#[derive(Default)]
struct Curve {
    points: Vec<f32>,
    width: Option<f32>,
    width0: Option<f32>,
    width1: Option<f32>,
    degree: Option<f32>,
    basis: Option<String>,
    kind: Option<String>,
    line: u64,
}

pub(crate) fn read(path: &Path, input: &mut dyn BufRead, out: &mut Emitter<'_, '_>) -> Result<(), ImportError> {
    let mut tokens = Tokens::new(path, input);
    let mut strand = Strand::default();
    let mut pending: Option<String> = None;
    loop {
        let directive = match pending.take() {
            Some(d) => d,
            None => match tokens.next()? {
                None => return Ok(()),
                Some(Kind::Word) if is_directive(tokens.text()) => tokens.text().to_string(),
                Some(_) => {
                    return Err(tokens.invalid(format!("expected a directive, found `{}`", tokens.text())));
                }
            },
        };
        if directive == "Shape" {
            let line = tokens.line();
            if tokens.next()? != Some(Kind::Str) {
                return Err(tokens.invalid("`Shape` needs a quoted shape name"));
            }
            if tokens.text() == "curve" {
                let mut curve = Curve { line, ..Default::default() };
                pending = read_params(&mut tokens, Some(&mut curve))?;
                strand.clear();
                tessellate_curve(&tokens, &curve, &mut strand)?;
                out.emit(&strand)?;
                continue;
            }
        }
        pending = read_params(&mut tokens, None)?;
    }
}

/// Reads tokens up to the next directive (returned) or the end of the file. With a
/// curve, `"type name" value` parameters are parsed into it; without, everything is
/// skipped.
fn read_params(tokens: &mut Tokens<'_>, mut curve: Option<&mut Curve>) -> Result<Option<String>, ImportError> {
    loop {
        match tokens.next()? {
            None => return Ok(None),
            Some(Kind::Word) if is_directive(tokens.text()) => {
                return Ok(Some(tokens.text().to_string()));
            }
            Some(Kind::Str) => {
                if let Some(c) = curve.as_deref_mut() {
                    let decl = tokens.text().to_string();
                    read_param(tokens, &decl, c)?;
                }
            }
            Some(_) if curve.is_none() => {}
            Some(_) => {
                return Err(tokens.invalid(format!("expected a parameter, found `{}`", tokens.text())));
            }
        }
    }
}

/// The values of one parameter: a single token or a bracketed list.
enum Values {
    Numbers(Vec<f32>),
    Strings(Vec<String>),
}

fn read_values(tokens: &mut Tokens<'_>, what: &str) -> Result<Values, ImportError> {
    let mut numbers = Vec::new();
    let mut strings = Vec::new();
    let mut value = |tokens: &Tokens<'_>, kind: Kind| -> Result<(), ImportError> {
        match kind {
            Kind::Str => strings.push(tokens.text().to_string()),
            Kind::Word => {
                let t = tokens.text();
                let v = match t {
                    "true" => 1.0,
                    "false" => 0.0,
                    _ => super::text::finite(t, what).map_err(|e| tokens.invalid(e))?,
                };
                if numbers.len() == MAX_VALUES {
                    return Err(tokens.invalid(format!("`{what}` has more than {MAX_VALUES} values")));
                }
                numbers.push(v);
            }
            _ => return Err(tokens.invalid(format!("unexpected `{}` in `{what}`", tokens.text()))),
        }
        Ok(())
    };
    match tokens.next()? {
        Some(Kind::Open) => loop {
            match tokens.next()? {
                Some(Kind::Close) => break,
                None => {
                    return Err(tokens.invalid(format!("the file ends inside the values of `{what}`")));
                }
                Some(kind) => value(tokens, kind)?,
            }
        },
        Some(kind @ (Kind::Str | Kind::Word)) => value(tokens, kind)?,
        _ => return Err(tokens.invalid(format!("`{what}` has no value"))),
    }
    Ok(if strings.is_empty() { Values::Numbers(numbers) } else { Values::Strings(strings) })
}

fn read_param(tokens: &mut Tokens<'_>, decl: &str, curve: &mut Curve) -> Result<(), ImportError> {
    let mut parts = decl.split_ascii_whitespace();
    let (Some(ty), Some(name), None) = (parts.next(), parts.next(), parts.next()) else {
        return Err(tokens.invalid(format!("parameter `{decl}` is not `type name`")));
    };
    let values = read_values(tokens, name)?;
    let one_number = |values: &Values| -> Result<f32, ImportError> {
        match values {
            Values::Numbers(v) if v.len() == 1 => Ok(v[0]),
            _ => Err(tokens.invalid(format!("`{name}` needs one number"))),
        }
    };
    let one_string = |values: Values| -> Result<String, ImportError> {
        match values {
            Values::Strings(mut v) if v.len() == 1 => Ok(v.remove(0)),
            _ => Err(tokens.invalid(format!("`{name}` needs one string"))),
        }
    };
    match (ty, name) {
        ("point" | "point3", "P") => match values {
            Values::Numbers(v) => curve.points = v,
            Values::Strings(_) => return Err(tokens.invalid("`P` needs numbers")),
        },
        ("float", "width") => curve.width = Some(width(tokens, one_number(&values)?)?),
        ("float", "width0") => curve.width0 = Some(width(tokens, one_number(&values)?)?),
        ("float", "width1") => curve.width1 = Some(width(tokens, one_number(&values)?)?),
        ("integer", "degree") => curve.degree = Some(one_number(&values)?),
        ("string", "basis") => curve.basis = Some(one_string(values)?),
        ("string", "type") => curve.kind = Some(one_string(values)?),
        _ => {}
    }
    Ok(())
}

fn width(tokens: &Tokens<'_>, w: f32) -> Result<f32, ImportError> {
    if w < 0.0 {
        return Err(tokens.invalid(format!("width {w} is negative")));
    }
    Ok(w)
}

/// Turns a curve's parameters into one strand.
fn tessellate_curve(tokens: &Tokens<'_>, curve: &Curve, strand: &mut Strand) -> Result<(), ImportError> {
    let at = |what: String| ImportError::invalid(tokens.path(), crate::Place::Line(curve.line), what);
    let unsupported = |what: String| ImportError::unsupported(tokens.path(), crate::Place::Line(curve.line), what);
    if let Some(kind) = curve.kind.as_deref()
        && !matches!(kind, "flat" | "cylinder" | "ribbon")
    {
        return Err(unsupported(format!("curve type `{kind}`")));
    }
    let degree = match curve.degree {
        None => 3,
        Some(d) if d == 2.0 || d == 3.0 => d as usize,
        Some(d) => return Err(unsupported(format!("curve degree {d}"))),
    };
    let bspline = match curve.basis.as_deref() {
        None | Some("bezier") => false,
        Some("bspline") => true,
        Some(b) => return Err(unsupported(format!("curve basis `{b}`"))),
    };
    if curve.points.is_empty() || !curve.points.len().is_multiple_of(3) {
        return Err(at(format!("curve `P` has {} numbers, not a non-empty multiple of 3", curve.points.len())));
    }
    let cp: Vec<Vec3> = curve.points.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect();
    let segments = bezier_segments(&cp, degree, bspline).map_err(at)?;
    let widths = curve.width.or(curve.width0).or(curve.width1).map(|_| {
        let w = curve.width.unwrap_or(1.0);
        (curve.width0.unwrap_or(w), curve.width1.unwrap_or(w))
    });
    if widths.is_none() {
        strand.radii = None;
    }
    let mut params = Vec::new();
    let n = segments.len() as f32;
    for (i, b) in segments.iter().enumerate() {
        params.clear();
        if i == 0 {
            params.push(0.0);
        }
        flatten(b, 0.0, 1.0, 0, &mut params);
        if strand.points.len() + params.len() > MAX_STRAND_POINTS as usize {
            return Err(at(format!("the tessellated curve has more than {MAX_STRAND_POINTS} points")));
        }
        for &t in &params {
            strand.points.push(eval(b, t));
            if let Some((w0, w1)) = widths {
                let u = (i as f32 + t) / n;
                strand.radii.get_or_insert_with(Vec::new).push(0.5 * (w0 + (w1 - w0) * u));
            }
        }
    }
    if !strand.points.iter().all(|p| p.is_finite()) {
        return Err(at("the curve's points overflow".into()));
    }
    Ok(())
}

/// The cubic Bézier segments of a curve's control points.
fn bezier_segments(cp: &[Vec3], degree: usize, bspline: bool) -> Result<Vec<[Vec3; 4]>, String> {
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

/// The cubic Bézier equal to a quadratic one.
fn elevate(a: Vec3, b: Vec3, c: Vec3) -> [Vec3; 4] {
    [a, a + (b - a) * (2.0 / 3.0), c + (b - c) * (2.0 / 3.0), c]
}

fn eval(b: &[Vec3; 4], t: f32) -> Vec3 {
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
mod tests;
