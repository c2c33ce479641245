//! The segment file reader's fuzz target.
//!
//! Three checksums (header, chunk table, each payload) guard the structure, so
//! almost every mutation of a real file stops at the first one. The target runs
//! each input twice: as given (the checksum checks themselves), then with every
//! checksum it can locate recomputed ([`fix_checksums`]), so mutated counts,
//! offsets, codecs and payloads reach the checks behind them. Every chunk that
//! opens is read through all of [`ChunkData`](crate::ingest::format::ChunkData)'s
//! accessors, as the renderer reads it.

use crate::ingest::format::SegmentFile;
use crate::ingest::format::layout::{CHUNK_ENTRY_LEN, HEADER_LEN};

/// Runs `data` through the reader as given and with its checksums fixed; `true`
/// if either was accepted by `verify`.
pub fn run(data: &[u8]) -> bool {
    let as_given = read(data);
    let mut fixed = data.to_vec();
    if fix_checksums(&mut fixed) { read(&fixed) || as_given } else { as_given }
}

/// Opens, verifies and reads every chunk of `bytes`; `true` if `verify` passed.
fn read(bytes: &[u8]) -> bool {
    let Ok(file) = SegmentFile::from_bytes(bytes.to_vec(), "fuzz.hsf") else { return false };
    let verified = file.verify().map_err(|e| e.to_string()).is_ok();
    let mut scratch = Vec::new();
    let mut points = Vec::new();
    let mut sum = 0.0f32;
    for index in 0..file.chunks().len() {
        let _ = file.stored_payload(index);
        // Without the checksum first: what a payload that passes it could hold.
        let chunk = match file.chunk(index, &mut scratch) {
            Ok(c) => c,
            Err(e) => {
                let _ = e.to_string();
                continue;
            }
        };
        for strand in chunk.strands() {
            points.clear();
            chunk.strand_points(strand, &mut points);
            sum += points.iter().map(|p| p.x).sum::<f32>();
            if let Some(c) = chunk.colour(strand.index) {
                sum += c[0];
            }
            for i in strand.first..strand.first + strand.count {
                sum += chunk.radius(i) + f32::from(chunk.quantized(i)[0]);
            }
        }
        drop(chunk);
        let _ = file.chunk_checked(index, &mut scratch).map(|c| c.strand_count());
    }
    std::hint::black_box(sum);
    verified
}

/// Recomputes the payload checksum of every chunk entry that names a payload
/// inside the file, then the chunk table's and the header's; `false` if the
/// file is too short or its table offset lies outside it (nothing to fix).
pub fn fix_checksums(bytes: &mut [u8]) -> bool {
    if bytes.len() < HEADER_LEN {
        return false;
    }
    let u32_at = |b: &[u8], at: usize| u32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes"));
    let u64_at = |b: &[u8], at: usize| u64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"));
    let table_at = u64_at(bytes, 92);
    if table_at < HEADER_LEN as u64 || table_at > bytes.len() as u64 {
        return false;
    }
    let table_at = table_at as usize;
    let table_len = (bytes.len() - table_at) / CHUNK_ENTRY_LEN * CHUNK_ENTRY_LEN;
    for entry_at in (table_at..table_at + table_len).step_by(CHUNK_ENTRY_LEN) {
        let offset = u64_at(bytes, entry_at + 56);
        let stored = u64::from(u32_at(bytes, entry_at + 64));
        if let Some(end) = offset.checked_add(stored).filter(|&e| e <= table_at as u64) {
            let crc = crc32fast::hash(&bytes[offset as usize..end as usize]);
            bytes[entry_at + 76..entry_at + 80].copy_from_slice(&crc.to_le_bytes());
        }
    }
    let table_crc = crc32fast::hash(&bytes[table_at..]);
    bytes[100..104].copy_from_slice(&table_crc.to_le_bytes());
    let header_crc = crc32fast::hash(&bytes[..HEADER_LEN - 4]);
    bytes[HEADER_LEN - 4..HEADER_LEN].copy_from_slice(&header_crc.to_le_bytes());
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ingest::format::{SegmentFileWriter, WriterOptions};

    #[test]
    fn fixed_checksums_let_a_changed_field_reach_the_structure_checks() {
        let mut w = SegmentFileWriter::in_memory("t.hsf", WriterOptions::default()).unwrap();
        let pts = [glam::Vec3::ZERO, glam::Vec3::X, glam::Vec3::Y];
        w.push_strand(&pts, crate::ingest::format::RadiusSpec::Constant(0.01), None).unwrap();
        let (bytes, _) = w.finish_to_memory().unwrap();
        let mut copy = bytes.clone();
        assert!(fix_checksums(&mut copy));
        assert_eq!(copy, bytes, "a valid file's checksums are already right");
        assert!(run(&bytes));
        // A payload byte changed: the payload checksum fails, until fixed; then
        // the strand length it changed fails the structure check instead.
        copy[HEADER_LEN] = 1;
        let e = SegmentFile::from_bytes(copy.clone(), "t.hsf").unwrap().verify().unwrap_err().to_string();
        assert!(e.contains("checksum"), "{e}");
        fix_checksums(&mut copy);
        let e = SegmentFile::from_bytes(copy, "t.hsf").unwrap().verify().unwrap_err().to_string();
        assert!(e.contains("has 1 points"), "{e}");
    }
}
