//! Cem Yuksel's HAIR files (`.hair`).
//!
//! Input (little-endian): a 128-byte header — `HAIR`, u32 strands, u32 points, u32
//! flags, u32 default segments, f32 default thickness, f32 default transparency,
//! f32×3 default colour, 88 bytes of text — then, for each flag bit set and in this
//! order, the arrays: u16 segments per strand (bit 1), f32×3 points (bit 2), f32
//! thickness per point (bit 4), f32 transparency per point (bit 8), f32×3 colour
//! per point (bit 16).
//!
//! Output: one strand per hair with
//! - `segments + 1` points (the header's default segments when bit 1 is clear);
//! - a radius per point of thickness / 2 (thickness is a diameter, as pbrt and
//!   Yuksel's own viewer read it), the header's default thickness when bit 4 is clear;
//! - a strand colour equal to the **mean** of its points' colours (the strand is
//!   shaded with one colour, and the mean is what the strand looks like from a
//!   distance; the root alone is often darker), or the header's default colour when
//!   bit 16 is clear.
//!
//! Transparency is checked to be finite but not kept: the segment file has no
//! transparency. A file without the points array (bit 2) is `Unsupported`.
//!
//! Invariants: all array sizes are computed with checked arithmetic and checked
//! against the file length before anything is read, so a header claiming billions
//! of points in a small file is an error naming byte 8; the segment counts must add
//! up to the point count. Cost: one pass over the map, one strand in memory.

use super::binary::{self, Bytes};
use super::{Emitter, ImportError, Strand};
use glam::Vec3;

const HEADER_LEN: u64 = 128;
pub const FLAG_SEGMENTS: u32 = 1;
pub const FLAG_POINTS: u32 = 2;
pub const FLAG_THICKNESS: u32 = 4;
pub const FLAG_TRANSPARENCY: u32 = 8;
pub const FLAG_COLOURS: u32 = 16;

struct Header {
    strands: u64,
    points: u64,
    flags: u32,
    default_segments: u32,
    default_thickness: f32,
    default_colour: [f32; 3],
}

/// Where each array lies (byte offsets), `None` when absent.
struct Arrays<'a> {
    segments: Option<(&'a [u8], u64)>,
    points: (&'a [u8], u64),
    thickness: Option<(&'a [u8], u64)>,
    transparency: Option<(&'a [u8], u64)>,
    colours: Option<(&'a [u8], u64)>,
}

fn read_header(file: &Bytes<'_>) -> Result<Header, ImportError> {
    let magic = file.slice(0, 1, 4, "magic")?;
    if magic != b"HAIR" {
        return Err(file.invalid(0, "wrong magic (not a HAIR file)"));
    }
    let h = Header {
        strands: u64::from(file.u32(4, "strand count")?),
        points: u64::from(file.u32(8, "point count")?),
        flags: file.u32(12, "flags")?,
        default_segments: file.u32(16, "default segments")?,
        default_thickness: file.f32(20, "default thickness")?,
        default_colour: [file.f32(28, "colour")?, file.f32(32, "colour")?, file.f32(36, "colour")?],
    };
    file.slice(0, 1, HEADER_LEN, "header")?;
    if h.flags & !31 != 0 {
        return Err(file.invalid(12, format!("unknown flag bits {:#x}", h.flags & !31)));
    }
    if h.flags & FLAG_POINTS == 0 {
        return Err(super::ImportError::unsupported(file.path, crate::Place::Byte(12), "a HAIR file without points"));
    }
    if h.flags & FLAG_THICKNESS == 0 && !(h.default_thickness.is_finite() && h.default_thickness >= 0.0) {
        return Err(file.invalid(20, format!("default thickness {} is negative or not finite", h.default_thickness)));
    }
    if h.flags & FLAG_COLOURS == 0 && !h.default_colour.iter().all(|c| c.is_finite()) {
        return Err(file.invalid(28, "default colour is not finite"));
    }
    Ok(h)
}

/// Lays the arrays out after the header, checking each fits in the file.
fn arrays<'a>(file: &Bytes<'a>, h: &Header) -> Result<Arrays<'a>, ImportError> {
    let mut at = HEADER_LEN;
    let mut take = |bit: u32, count: u64, size: u64, what: &str| -> Result<Option<(&'a [u8], u64)>, ImportError> {
        if h.flags & bit == 0 {
            return Ok(None);
        }
        // Name the header field whose count does not fit, so the user sees the cause.
        let field = if bit == FLAG_SEGMENTS { 4 } else { 8 };
        let s = file.slice(at, count, size, what).map_err(|_| {
            file.invalid(
                field,
                format!(
                    "{count} {what} ({size} bytes each, from byte {at}) do not fit in the {}-byte file",
                    file.len()
                ),
            )
        })?;
        let start = at;
        at += s.len() as u64;
        Ok(Some((s, start)))
    };
    let segments = take(FLAG_SEGMENTS, h.strands, 2, "segment counts")?;
    let points = take(FLAG_POINTS, h.points, 12, "points")?.expect("points flag checked");
    let thickness = take(FLAG_THICKNESS, h.points, 4, "thickness values")?;
    let transparency = take(FLAG_TRANSPARENCY, h.points, 4, "transparency values")?;
    let colours = take(FLAG_COLOURS, h.points, 12, "colours")?;
    Ok(Arrays { segments, points, thickness, transparency, colours })
}

pub(crate) fn read(file: &Bytes<'_>, out: &mut Emitter<'_, '_>) -> Result<(), ImportError> {
    let h = read_header(file)?;
    let a = arrays(file, &h)?;
    if a.segments.is_none() {
        let implied = (u64::from(h.default_segments) + 1).checked_mul(h.strands);
        if implied != Some(h.points) {
            return Err(file.invalid(
                16,
                format!("{} strands of {} segments do not make {} points", h.strands, h.default_segments, h.points),
            ));
        }
    }
    let mut strand = Strand { radii: Some(Vec::new()), ..Default::default() };
    let mut first = 0u64;
    for s in 0..h.strands as usize {
        let segments = match a.segments {
            Some((seg, _)) => u64::from(u16::from_le_bytes([seg[2 * s], seg[2 * s + 1]])),
            None => u64::from(h.default_segments),
        };
        let count = segments + 1;
        if first + count > h.points {
            let at = a.segments.map_or(16, |(_, base)| base + 2 * s as u64);
            return Err(file.invalid(at, format!("strand {s} runs past the header's {} points", h.points)));
        }
        strand.clear();
        read_strand(file, &h, &a, first as usize, count as usize, &mut strand)?;
        out.emit(&strand)?;
        first += count;
    }
    if first != h.points {
        return Err(file.invalid(8, format!("the strands hold {first} points, the header says {}", h.points)));
    }
    Ok(())
}

fn read_strand(
    file: &Bytes<'_>,
    h: &Header,
    a: &Arrays<'_>,
    first: usize,
    count: usize,
    strand: &mut Strand,
) -> Result<(), ImportError> {
    let (pts, base) = a.points;
    binary::read_points(file, pts, base, first, count, 3, &mut strand.points)?;
    let radii = strand.radii.get_or_insert_with(Vec::new);
    for i in first..first + count {
        let t = match a.thickness {
            Some((th, base)) => {
                let t = binary::f32_at(th, i);
                if !(t.is_finite() && t >= 0.0) {
                    return Err(file.invalid(base + 4 * i as u64, format!("thickness {t} is negative or not finite")));
                }
                t
            }
            None => h.default_thickness,
        };
        radii.push(t * 0.5);
        if let Some((tr, base)) = a.transparency
            && !binary::f32_at(tr, i).is_finite()
        {
            return Err(file.invalid(base + 4 * i as u64, "transparency is not finite"));
        }
    }
    strand.colour = Some(match a.colours {
        Some((c, base)) => {
            let mut sum = Vec3::ZERO;
            for i in first..first + count {
                let v = binary::point_at(c, i, 3);
                if !v.is_finite() {
                    return Err(file.invalid(base + 12 * i as u64, format!("colour {v} is not finite")));
                }
                sum += v;
            }
            (sum / count as f32).to_array()
        }
        None => h.default_colour,
    });
    Ok(())
}

/// Builds a HAIR file in memory (for tests and the exporter's checks).
#[cfg(test)]
pub(crate) mod build {
    use super::*;

    /// Strands as (points, thickness, transparency, colour per point), written with `flags`.
    pub fn hair(flags: u32, strands: &[(Vec<Vec3>, f32, [f32; 3])]) -> Vec<u8> {
        let points: u32 = strands.iter().map(|s| s.0.len() as u32).sum();
        let mut b = Vec::new();
        b.extend(b"HAIR");
        b.extend((strands.len() as u32).to_le_bytes());
        b.extend(points.to_le_bytes());
        b.extend(flags.to_le_bytes());
        let default_segments = strands.first().map_or(0, |s| s.0.len() as u32 - 1);
        b.extend(default_segments.to_le_bytes());
        for v in [0.2f32, 1.0, 0.1, 0.2, 0.3] {
            b.extend(v.to_le_bytes());
        }
        b.resize(128, 0);
        if flags & FLAG_SEGMENTS != 0 {
            for s in strands {
                b.extend((s.0.len() as u16 - 1).to_le_bytes());
            }
        }
        let per_point = |b: &mut Vec<u8>, f: &dyn Fn(usize, usize) -> Vec<f32>| {
            for (k, s) in strands.iter().enumerate() {
                for i in 0..s.0.len() {
                    for v in f(k, i) {
                        b.extend(v.to_le_bytes());
                    }
                }
            }
        };
        per_point(&mut b, &|k, i| strands[k].0[i].to_array().to_vec());
        if flags & FLAG_THICKNESS != 0 {
            per_point(&mut b, &|k, i| vec![strands[k].1 * (1.0 + i as f32)]);
        }
        if flags & FLAG_TRANSPARENCY != 0 {
            per_point(&mut b, &|_, _| vec![0.5]);
        }
        if flags & FLAG_COLOURS != 0 {
            per_point(&mut b, &|k, i| {
                let c = strands[k].2;
                vec![c[0] * i as f32, c[1], c[2]]
            });
        }
        b
    }
}

#[cfg(test)]
mod tests {
    use super::build::hair;
    use super::*;
    use crate::ingest::import::{HairFormat, import_bytes};
    use std::path::Path;

    fn sample() -> Vec<(Vec<Vec3>, f32, [f32; 3])> {
        (0..3).map(|k| ((0..4).map(|i| Vec3::new(k as f32, i as f32, 0.0)).collect(), 0.1, [0.5, 0.25, 1.0])).collect()
    }

    fn parse(bytes: &[u8]) -> Result<Vec<Strand>, ImportError> {
        let mut got = Vec::new();
        import_bytes(Path::new("t.hair"), bytes, HairFormat::CyHair, &mut |s: &Strand| {
            got.push(s.clone());
            Ok(())
        })?;
        Ok(got)
    }

    #[test]
    fn every_flag_combination_reads() {
        for flags in (0..32).filter(|f| f & FLAG_POINTS != 0) {
            let got = parse(&hair(flags, &sample())).unwrap_or_else(|e| panic!("flags {flags}: {e}"));
            assert_eq!(got.len(), 3, "flags {flags}");
            assert_eq!(got[2].points[3], Vec3::new(2.0, 3.0, 0.0));
            let r = got[0].radii.as_ref().unwrap();
            if flags & FLAG_THICKNESS != 0 {
                assert_eq!(r[1], 0.1, "thickness 0.2 halved, flags {flags}");
            } else {
                assert_eq!(r[1], 0.1, "default thickness 0.2 halved, flags {flags}");
            }
            let c = got[0].colour.unwrap();
            if flags & FLAG_COLOURS != 0 {
                assert_eq!(c, [0.75, 0.25, 1.0], "mean of the point colours, flags {flags}");
            } else {
                assert_eq!(c, [0.1, 0.2, 0.3], "header default colour, flags {flags}");
            }
        }
    }

    #[test]
    fn no_points_is_unsupported() {
        let e = parse(&hair(FLAG_SEGMENTS, &[])).unwrap_err();
        assert!(matches!(e, ImportError::Unsupported { .. }), "{e}");
    }

    #[test]
    fn four_billion_points_in_a_small_file_is_an_error_naming_the_field() {
        let mut b = hair(FLAG_SEGMENTS | FLAG_POINTS, &sample());
        b[8..12].copy_from_slice(&u32::MAX.to_le_bytes());
        let e = parse(&b).unwrap_err().to_string();
        assert!(e.contains("byte 8") && e.contains("4294967295"), "{e}");
    }

    #[test]
    fn segment_counts_must_add_up() {
        let mut b = hair(FLAG_SEGMENTS | FLAG_POINTS, &sample());
        b[128] = 9;
        let e = parse(&b).unwrap_err().to_string();
        assert!(e.contains("past the header"), "{e}");
    }
}
