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
//! segments are joined, sharing their end points; the conversions and the
//! tessellation live in [`super::cubic`], shared with the USD and Alembic
//! importers. Cost: one pass; memory is one curve's parameters and its
//! tessellation.

#[cfg(test)]
use super::cubic::is_flat;
pub use super::cubic::{FLATNESS, MAX_DEPTH};
use super::cubic::{bezier_segments, tessellate};
use super::pbrt_tokens::{Kind, Tokens, is_directive};
use super::{Emitter, ImportError, MAX_STRAND_POINTS, Strand};
use glam::Vec3;
use std::io::BufRead;
use std::path::Path;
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
    let n = segments.len() as f32;
    let radii = &mut strand.radii;
    tessellate(&segments, &mut strand.points, |i, t| {
        if let Some((w0, w1)) = widths {
            let u = (i as f32 + t) / n;
            radii.get_or_insert_with(Vec::new).push(0.5 * (w0 + (w1 - w0) * u));
        }
    })
    .map_err(at)
}

#[cfg(test)]
mod tests;
