//! USC-HairSalon `.data` files.
//!
//! Input (little-endian): i32 strand count, then per strand an i32 point count and
//! that many f32×3 points. Strands of 0 or 1 point occur in the data set and mean
//! "no hair at this scalp sample": they are dropped and counted.
//!
//! Output: one strand per hair, no radius, no colour. Invariants: the strand count
//! is checked against the file length (each strand needs at least its 4-byte
//! count) and each point count against the bytes left, before anything is read;
//! negative counts and trailing bytes are errors naming the byte offset. Cost: one
//! pass over the map, one strand in memory.

use super::binary::{self, Bytes};
use super::{Emitter, ImportError, MAX_STRAND_POINTS, Strand};

pub(crate) fn read(file: &Bytes<'_>, out: &mut Emitter<'_, '_>) -> Result<(), ImportError> {
    let strands = file.i32(0, "strand count")?;
    let strands = u64::try_from(strands).map_err(|_| file.invalid(0, format!("negative strand count {strands}")))?;
    if strands.saturating_mul(4) > file.len() - 4 {
        return Err(file.invalid(0, format!("{strands} strands cannot fit in the {}-byte file", file.len())));
    }
    let mut at = 4u64;
    let mut strand = Strand::default();
    for _ in 0..strands {
        let n = file.i32(at, "point count")?;
        let n = u64::try_from(n).map_err(|_| file.invalid(at, format!("negative point count {n}")))?;
        if n > u64::from(MAX_STRAND_POINTS) {
            return Err(file.invalid(at, format!("{n} points exceed the limit of {MAX_STRAND_POINTS} per strand")));
        }
        let points = file.slice(at + 4, n, 12, "points")?;
        strand.clear();
        binary::read_points(file, points, at + 4, 0, n as usize, 3, &mut strand.points)?;
        out.emit(&strand)?;
        at += 4 + 12 * n;
    }
    if at != file.len() {
        return Err(file.invalid(at, format!("{} bytes follow the last strand", file.len() - at)));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use crate::ingest::import::{HairFormat, ImportReport, Strand, import_bytes};
    use std::path::Path;

    fn file(counts: &[i32]) -> Vec<u8> {
        let mut b = (counts.len() as i32).to_le_bytes().to_vec();
        for &n in counts {
            b.extend(n.to_le_bytes());
            for k in 0..n.max(0) * 3 {
                b.extend((k as f32).to_le_bytes());
            }
        }
        b
    }

    fn parse(b: &[u8]) -> Result<ImportReport, String> {
        import_bytes(Path::new("u.data"), b, HairFormat::Usc, &mut |_: &Strand| Ok(())).map_err(|e| e.to_string())
    }

    #[test]
    fn short_strands_are_dropped_and_counted() {
        let r = parse(&file(&[0, 1, 3, 2])).unwrap();
        assert_eq!((r.strands, r.points, r.dropped_strands), (2, 5, 2));
    }

    #[test]
    fn hostile_counts_are_errors_naming_the_offset() {
        let mut b = file(&[2]);
        b[0..4].copy_from_slice(&i32::MAX.to_le_bytes());
        assert!(parse(&b).unwrap_err().contains("byte 0"));
        let mut b = file(&[2]);
        b[4..8].copy_from_slice(&i32::MAX.to_le_bytes());
        assert!(parse(&b).unwrap_err().contains("byte 4"), "the count is at byte 4");
        let mut b = file(&[2]);
        b[4..8].copy_from_slice(&(-5i32).to_le_bytes());
        assert!(parse(&b).unwrap_err().contains("negative"));
        let mut b = file(&[2]);
        b.push(0);
        assert!(parse(&b).unwrap_err().contains("follow the last strand"));
    }
}
