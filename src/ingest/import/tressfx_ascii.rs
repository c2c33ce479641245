//! TressFX 2.0 ASCII `.tfx` files.
//!
//! Input: `key value` header lines (`version 2.0`, `scale S`, `rotation X Y Z`,
//! `translation X Y Z`, `numStrands N`, and others such as `is sorted 1` or
//! `maxNumVerticesInStrand`, which are ignored), then for each strand a line
//! `strand I numVerts K texcoord U V` followed by K lines `x y z`. Numbers may be
//! separated by spaces, tabs or commas (exporters differ); blank lines and lines
//! starting with `#` are skipped.
//!
//! Output: one strand per `strand` block, no radius, no colour. When the header's
//! `scale` or `translation` is not the identity, points are mapped to
//! `scale · p + translation` (the asset's placement, as the TressFX sample applies
//! it). A non-zero `rotation` is [`ImportError::Unsupported`]: its axis order and
//! unit are not pinned down by any reference we trust, and guessing would silently
//! misplace hair; use `hairconv convert --rotate` instead.
//!
//! Invariants: the number of strands read must equal `numStrands` when the header
//! gives it (this catches truncated files); a strand block must hold exactly K
//! point lines. Cost: one pass, one strand in memory.

use super::text::{self, Lines};
use super::{Emitter, ImportError, MAX_STRAND_POINTS, Strand};
use glam::Vec3;

/// The header fields that matter.
struct Header {
    scale: f32,
    translation: Vec3,
    strands: Option<u64>,
}

impl Header {
    fn is_identity(&self) -> bool {
        self.scale == 1.0 && self.translation == Vec3::ZERO
    }
}

pub(crate) fn read(lines: &mut Lines<'_>, out: &mut Emitter<'_, '_>) -> Result<(), ImportError> {
    let mut header = Header { scale: 1.0, translation: Vec3::ZERO, strands: None };
    let mut strand = Strand::default();
    let mut read_strands = 0u64;
    // The header ends at the first `strand` line; its point count is carried over.
    let mut pending = read_header(lines, &mut header)?;
    while let Some(count) = pending {
        strand.clear();
        read_points(lines, count, &header, &mut strand.points)?;
        read_strands += 1;
        out.emit(&strand)?;
        pending = next_strand_line(lines)?;
    }
    if let Some(n) = header.strands
        && n != read_strands
    {
        return Err(lines.invalid(format!("the header declares {n} strands, the file holds {read_strands}")));
    }
    Ok(())
}

/// Reads header lines up to the first `strand` line and returns its point count.
fn read_header(lines: &mut Lines<'_>, header: &mut Header) -> Result<Option<u64>, ImportError> {
    while lines.next_line()? {
        let line = lines.text();
        let mut f = text::fields(line);
        let Some(key) = f.next() else { continue };
        if key.starts_with('#') {
            continue;
        }
        let value = |f: &mut dyn Iterator<Item = &str>, what: &str| -> Result<Vec3, String> {
            let mut v = [0.0f32; 3];
            match text::numbers(f, what, &mut v)? {
                3 => Ok(Vec3::from_array(v)),
                1 => Ok(Vec3::splat(v[0])),
                n => Err(format!("`{what}` needs 1 or 3 numbers, found {n}")),
            }
        };
        match key {
            "strand" => return parse_strand_line(lines, line).map(Some),
            "scale" => {
                let s = value(&mut f, "scale").map_err(|e| lines.invalid(e))?;
                if s.x != s.y || s.y != s.z {
                    return Err(lines.unsupported("a non-uniform scale"));
                }
                header.scale = s.x;
            }
            "rotation" if value(&mut f, "rotation").map_err(|e| lines.invalid(e))? != Vec3::ZERO => {
                return Err(lines.unsupported("a non-zero header rotation; convert with --rotate instead"));
            }
            "translation" => header.translation = value(&mut f, "translation").map_err(|e| lines.invalid(e))?,
            "numStrands" => header.strands = Some(count(lines, f.next(), "numStrands")?),
            _ => {}
        }
    }
    Ok(None)
}

fn count(lines: &Lines<'_>, token: Option<&str>, what: &str) -> Result<u64, ImportError> {
    let token = token.ok_or_else(|| lines.invalid(format!("`{what}` has no value")))?;
    token.parse::<u64>().map_err(|_| lines.invalid(format!("`{what}` value `{token}` is not a count")))
}

/// The point count of a `strand I numVerts K texcoord U V` line.
fn parse_strand_line(lines: &Lines<'_>, line: &str) -> Result<u64, ImportError> {
    let mut f = text::fields(line);
    while let Some(word) = f.next() {
        if word == "numVerts" {
            let n = count(lines, f.next(), "numVerts")?;
            if n > u64::from(MAX_STRAND_POINTS) {
                return Err(lines.invalid(format!("numVerts {n} exceeds the limit of {MAX_STRAND_POINTS}")));
            }
            return Ok(n);
        }
    }
    Err(lines.invalid("`strand` line without `numVerts K`"))
}

/// Skips blank and comment lines to the next `strand` line; `None` at the end.
fn next_strand_line(lines: &mut Lines<'_>) -> Result<Option<u64>, ImportError> {
    while lines.next_line()? {
        let line = lines.text();
        match text::fields(line).next() {
            // Blank and comment lines: read on.
            None => {}
            Some(w) if w.starts_with('#') => {}
            Some("strand") => return parse_strand_line(lines, line).map(Some),
            Some(w) => return Err(lines.invalid(format!("expected a `strand` line, found `{w}`"))),
        }
    }
    Ok(None)
}

fn read_points(lines: &mut Lines<'_>, count: u64, header: &Header, points: &mut Vec<Vec3>) -> Result<(), ImportError> {
    let mut read = 0u64;
    while read < count {
        if !lines.next_line()? {
            return Err(lines.invalid(format!("the file ends after {read} of the strand's {count} points")));
        }
        let line = lines.text();
        let mut v = [0.0f32; 4];
        let n = text::numbers(text::fields(line), "point", &mut v).map_err(|e| lines.invalid(e))?;
        match n {
            0 => continue,
            // A fourth value (a w some exporters add) is ignored.
            3 | 4 => {}
            _ => return Err(lines.invalid(format!("a point needs 3 numbers, found {n}"))),
        }
        let mut p = Vec3::new(v[0], v[1], v[2]);
        if !header.is_identity() {
            p = p * header.scale + header.translation;
            if !p.is_finite() {
                return Err(lines.invalid("the point overflows after the header's scale and translation"));
            }
        }
        points.push(p);
        read += 1;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use crate::ingest::import::{HairFormat, ImportError, Strand, import_bytes};
    use std::path::Path;

    fn parse(text: &str) -> Result<Vec<Strand>, ImportError> {
        let mut got = Vec::new();
        import_bytes(Path::new("t.tfx"), text.as_bytes(), HairFormat::TressFxAscii, &mut |s: &Strand| {
            got.push(s.clone());
            Ok(())
        })?;
        Ok(got)
    }

    const BASIC: &str = "version 2.0\nscale 1.0\nrotation 0 0 0\ntranslation 0 0 0\nis sorted 1\n\
        numStrands 2\nstrand 0 numVerts 2 texcoord 0.0 0.0\n1 2 3\n4 5 6\n\
        strand 1 numVerts 3 texcoord 0.5 000000\n0 0 0\n0 1 0\n0 2 0\n";

    #[test]
    fn reads_strands_and_ignores_unknown_keys() {
        let s = parse(BASIC).unwrap();
        assert_eq!(s.len(), 2);
        assert_eq!(s[0].points[1].to_array(), [4.0, 5.0, 6.0]);
        assert_eq!(s[1].points.len(), 3);
    }

    #[test]
    fn commas_tabs_and_crlf_parse() {
        let text = BASIC.replace("1 2 3", "1,2,3").replace("4 5 6", "4\t5\t6").replace('\n', "\r\n");
        assert_eq!(parse(&text).unwrap()[0].points[0].to_array(), [1.0, 2.0, 3.0]);
        let text = BASIC.replace("1 2 3", "1.0, 2.0, 3.0");
        assert_eq!(parse(&text).unwrap()[0].points[0].to_array(), [1.0, 2.0, 3.0]);
    }

    #[test]
    fn header_scale_and_translation_are_applied() {
        let text = BASIC.replace("scale 1.0", "scale 2").replace("translation 0 0 0", "translation 1 0 -1");
        let s = parse(&text).unwrap();
        assert_eq!(s[0].points[0].to_array(), [3.0, 4.0, 5.0]);
    }

    #[test]
    fn rotation_is_unsupported_and_errors_name_the_line() {
        let e = parse(&BASIC.replace("rotation 0 0 0", "rotation 0 90 0")).unwrap_err();
        assert!(matches!(e, ImportError::Unsupported { .. }), "{e}");
        let e = parse(&BASIC.replace("4 5 6", "4 nan 6")).unwrap_err().to_string();
        assert!(e.contains("t.tfx") && e.contains("line 9"), "{e}");
        let e = parse(&BASIC.replace("numStrands 2", "numStrands 3")).unwrap_err().to_string();
        assert!(e.contains("declares 3"), "{e}");
        let e = parse(&BASIC[..BASIC.len() - 6]).unwrap_err().to_string();
        assert!(e.contains("ends after 2"), "{e}");
    }
}
