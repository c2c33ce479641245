//! Mitsuba curve text files (the `linearcurve`/`bsplinecurve` and hair format).
//!
//! Input: one control point per line, `x y z radius` or `x y z` (numbers separated
//! by spaces, tabs or commas); a blank line ends a strand; lines starting with `#`
//! are comments (and do not end a strand), and `#` after the numbers starts one.
//!
//! Output: one strand per block of point lines; a radius per point when the lines
//! carry one (Mitsuba's radius is a radius, not a width), no colour. A strand must
//! not mix 3- and 4-number lines: a missing radius would be a guess. Invariants:
//! coordinates finite, radii finite and non-negative, else `Invalid` naming the
//! line. Cost: one pass, one strand in memory.

use super::text::{self, Lines};
use super::{Emitter, ImportError, MAX_STRAND_POINTS, Strand};
use glam::Vec3;

pub(crate) fn read(lines: &mut Lines<'_>, out: &mut Emitter<'_, '_>) -> Result<(), ImportError> {
    let mut strand = Strand { radii: Some(Vec::new()), ..Default::default() };
    // Whether the current strand's lines carry a radius; `None` before its first line.
    let mut with_radius: Option<bool> = None;
    while lines.next_line()? {
        let line = lines.text();
        let trimmed = line.trim_start();
        if trimmed.starts_with('#') {
            continue;
        }
        // A comment after the numbers is allowed too.
        let trimmed = trimmed.split('#').next().unwrap_or("");
        let mut v = [0.0f32; 4];
        let n = text::numbers(text::fields(trimmed), "point", &mut v).map_err(|e| lines.invalid(e))?;
        match n {
            0 => {
                finish(&mut strand, with_radius.take(), out)?;
                continue;
            }
            3 | 4 => {}
            _ => {
                return Err(lines.invalid(format!("a point needs `x y z` or `x y z radius`, found {n} numbers")));
            }
        }
        let has_radius = n == 4;
        if *with_radius.get_or_insert(has_radius) != has_radius {
            return Err(lines.invalid("the strand mixes points with and without a radius"));
        }
        if has_radius && v[3] < 0.0 {
            return Err(lines.invalid(format!("radius {} is negative", v[3])));
        }
        if strand.points.len() >= MAX_STRAND_POINTS as usize {
            return Err(lines.invalid(format!("a strand longer than {MAX_STRAND_POINTS} points")));
        }
        strand.points.push(Vec3::new(v[0], v[1], v[2]));
        if let Some(r) = &mut strand.radii {
            r.push(v[3]);
        }
    }
    finish(&mut strand, with_radius, out)
}

/// Emits the strand built so far (if any) and empties it for the next.
fn finish(strand: &mut Strand, with_radius: Option<bool>, out: &mut Emitter<'_, '_>) -> Result<(), ImportError> {
    let Some(with_radius) = with_radius else {
        return Ok(());
    };
    // Radii are collected for every line; a strand without them hides the buffer.
    let hidden = if with_radius { None } else { strand.radii.take() };
    let result = out.emit(strand);
    if hidden.is_some() {
        strand.radii = hidden;
    }
    strand.clear();
    result
}

#[cfg(test)]
mod tests {
    use crate::ingest::import::{HairFormat, ImportError, ImportReport, Strand, import_bytes};
    use std::path::Path;

    fn parse(text: &str) -> Result<(Vec<Strand>, ImportReport), ImportError> {
        let mut got = Vec::new();
        let r = import_bytes(Path::new("m.txt"), text.as_bytes(), HairFormat::Mitsuba, &mut |s: &Strand| {
            got.push(s.clone());
            Ok(())
        })?;
        Ok((got, r))
    }

    #[test]
    fn strands_split_on_blank_lines_with_and_without_radius() {
        let (s, r) =
            parse("# head\n0 0 0 0.1 # root\n0 1 0 0.2\n\n\n1 0 0\n# mid-strand comment\n1 1 0\n1 2 0\n\n5 5 5\n")
                .unwrap();
        assert_eq!(s.len(), 2);
        assert_eq!(s[0].radii.as_deref(), Some(&[0.1, 0.2][..]));
        assert_eq!(s[1].radii, None);
        assert_eq!(s[1].points.len(), 3);
        assert_eq!(r.dropped_strands, 1, "the one-point strand");
    }

    #[test]
    fn errors_name_the_line() {
        for (text, line) in [
            ("0 0 0 1\n0 1 0\n", "line 2"),
            ("0 0 0 -1\n", "line 1"),
            ("0 0\n", "line 1"),
            ("0 0 0\n0 0 NaN\n", "line 2"),
            ("0 0 0\nx y z\n", "line 2"),
        ] {
            let e = parse(text).unwrap_err().to_string();
            assert!(e.contains("m.txt") && e.contains(line), "{text:?}: {e}");
        }
    }
}
