//! TressFX binary `.tfx` files, versions 3 and 4.
//!
//! Input (little-endian): f32 version (3.0 or 4.0), u32 strand count, u32 points
//! per strand. Version 3 keeps the byte offset of the points in the u32 at byte
//! 144, each point f32×3; version 4 keeps it in the u32 at byte 12, each point
//! f32×4 (w is an inverse mass, 0 at the root, and is ignored). Every strand has
//! the same number of points. Other arrays (UVs, thickness, colour) that may follow
//! are ignored: in the files seen they are absent or placeholders.
//!
//! Output: one strand per hair, no radius, no colour. Invariant: the points array
//! (strands × points × stride) is checked to lie inside the file with checked
//! arithmetic before any point is read; with fewer than 2 points per strand the
//! array is empty whatever the strand count, and every strand is counted as
//! dropped at once. Cost: one pass over the map.

use super::binary::{self, Bytes};
use super::{Emitter, ImportError, MAX_STRAND_POINTS, Strand};

pub(crate) fn read(file: &Bytes<'_>, version: u32, out: &mut Emitter<'_, '_>) -> Result<(), ImportError> {
    let found = file.f32(0, "version")?;
    if found != version as f32 {
        return Err(file.invalid(0, format!("version {found}, expected {version}.0")));
    }
    let strands = u64::from(file.u32(4, "strand count")?);
    let per_strand = u64::from(file.u32(8, "points per strand")?);
    if per_strand > u64::from(MAX_STRAND_POINTS) {
        return Err(file.invalid(8, format!("{per_strand} points per strand exceed the limit of {MAX_STRAND_POINTS}")));
    }
    let (offset_at, stride, header_len) = if version == 3 { (144, 3, 148) } else { (12, 4, 16) };
    let offset = u64::from(file.u32(offset_at, "points offset")?);
    if offset < header_len {
        return Err(file.invalid(offset_at, format!("points offset {offset} lies inside the {header_len}-byte header")));
    }
    let total = strands
        .checked_mul(per_strand)
        .ok_or_else(|| file.invalid(4, format!("{strands} strands × {per_strand} points overflow")))?;
    let points = file.slice(offset, total, 4 * stride as u64, "points")?;
    if per_strand < 2 {
        // Every strand is dropped, and none takes a byte: count them without a
        // loop over a strand count no file length bounds (4 billion, at most).
        out.report.dropped_strands += strands;
        return Ok(());
    }
    let mut strand = Strand::default();
    for s in 0..strands as usize {
        strand.clear();
        let first = s * per_strand as usize;
        binary::read_points(file, points, offset, first, per_strand as usize, stride, &mut strand.points)?;
        out.emit(&strand)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use crate::ingest::import::{HairFormat, Strand, import_bytes};
    use std::path::Path;

    /// A version-4 file with `strands` strands of `n` points.
    fn v4(strands: u32, n: u32) -> Vec<u8> {
        let mut b = Vec::new();
        b.extend(4.0f32.to_le_bytes());
        b.extend(strands.to_le_bytes());
        b.extend(n.to_le_bytes());
        b.extend(160u32.to_le_bytes());
        b.resize(160, 0);
        for k in 0..strands * n {
            for v in [k as f32, 1.0, 2.0, 0.0] {
                b.extend(v.to_le_bytes());
            }
        }
        b
    }

    #[test]
    fn reads_equal_length_strands() {
        let mut got = Vec::new();
        let r = import_bytes(Path::new("a.tfx"), &v4(3, 4), HairFormat::TressFx4, &mut |s: &Strand| {
            got.push(s.points.clone());
            Ok(())
        })
        .unwrap();
        assert_eq!((r.strands, r.points), (3, 12));
        assert_eq!(got[2][3].x, 11.0);
    }

    #[test]
    fn huge_counts_are_errors_naming_the_offset() {
        let mut b = v4(3, 4);
        b[4..8].copy_from_slice(&u32::MAX.to_le_bytes());
        b[8..12].copy_from_slice(&u32::MAX.to_le_bytes());
        let e = import_bytes(Path::new("a.tfx"), &b, HairFormat::TressFx4, &mut |_: &Strand| Ok(()))
            .unwrap_err()
            .to_string();
        assert!(e.contains("byte 8") && e.contains("limit"), "{e}");
        let mut b = v4(3, 4);
        b[4..8].copy_from_slice(&u32::MAX.to_le_bytes());
        let e = import_bytes(Path::new("a.tfx"), &b, HairFormat::TressFx4, &mut |_: &Strand| Ok(()))
            .unwrap_err()
            .to_string();
        assert!(e.contains("byte 160") && e.contains("past the end"), "{e}");
    }
}
