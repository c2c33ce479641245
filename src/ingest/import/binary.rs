//! Checked little-endian reads from a binary hair file held in a memory map.
//!
//! Input: the file's bytes. Output: integers, floats and sub-slices at byte
//! offsets. Invariant: every read is bounds-checked with overflow-free arithmetic,
//! and a failed read is an [`ImportError::Invalid`] naming the byte offset and what
//! was being read, so importers never index past a slice. Cost: none beyond the
//! read itself.

use super::ImportError;
use crate::error::Place;
use glam::Vec3;
use std::path::Path;

/// A binary file's bytes and its name, for errors.
#[derive(Clone, Copy)]
pub(crate) struct Bytes<'a> {
    pub data: &'a [u8],
    pub path: &'a Path,
}

impl<'a> Bytes<'a> {
    pub fn new(path: &'a Path, data: &'a [u8]) -> Bytes<'a> {
        Bytes { data, path }
    }

    pub fn len(&self) -> u64 {
        self.data.len() as u64
    }

    /// An error at byte `at`.
    pub fn invalid(&self, at: u64, what: impl Into<String>) -> ImportError {
        ImportError::invalid(self.path, Place::Byte(at), what)
    }

    /// `count` items of `size` bytes at `at`, or an error if they run past the end.
    pub fn slice(&self, at: u64, count: u64, size: u64, what: &str) -> Result<&'a [u8], ImportError> {
        let end = count.checked_mul(size).and_then(|n| n.checked_add(at));
        match end {
            Some(end) if end <= self.len() => Ok(&self.data[at as usize..end as usize]),
            _ => Err(self.invalid(
                at,
                format!("{what}: {count} × {size} bytes at byte {at} run past the end of the {}-byte file", self.len()),
            )),
        }
    }

    fn array<const N: usize>(&self, at: u64, what: &str) -> Result<[u8; N], ImportError> {
        let s = self.slice(at, 1, N as u64, what)?;
        let mut out = [0u8; N];
        out.copy_from_slice(s);
        Ok(out)
    }

    pub fn u32(&self, at: u64, what: &str) -> Result<u32, ImportError> {
        self.array(at, what).map(u32::from_le_bytes)
    }

    pub fn u64(&self, at: u64, what: &str) -> Result<u64, ImportError> {
        self.array(at, what).map(u64::from_le_bytes)
    }

    pub fn i32(&self, at: u64, what: &str) -> Result<i32, ImportError> {
        self.array(at, what).map(i32::from_le_bytes)
    }

    pub fn f32(&self, at: u64, what: &str) -> Result<f32, ImportError> {
        self.array(at, what).map(f32::from_le_bytes)
    }
}

/// The f32 at item `i` of a slice of little-endian f32s (length checked by the caller).
#[inline]
pub(crate) fn f32_at(s: &[u8], i: usize) -> f32 {
    let b = &s[4 * i..4 * i + 4];
    f32::from_le_bytes([b[0], b[1], b[2], b[3]])
}

/// Point `i` of a slice of points of `stride` f32s (x, y, z first).
#[inline]
pub(crate) fn point_at(s: &[u8], i: usize, stride: usize) -> Vec3 {
    let k = i * stride;
    Vec3::new(f32_at(s, k), f32_at(s, k + 1), f32_at(s, k + 2))
}

/// Appends `count` points of `stride` f32s from `s` starting at item `first` to
/// `out`, checking each is finite. `base` is the byte offset of `s` in the file,
/// for the error.
pub(crate) fn read_points(
    file: &Bytes<'_>,
    s: &[u8],
    base: u64,
    first: usize,
    count: usize,
    stride: usize,
    out: &mut Vec<Vec3>,
) -> Result<(), ImportError> {
    for i in first..first + count {
        let p = point_at(s, i, stride);
        if !p.is_finite() {
            let at = base + (i * stride * 4) as u64;
            return Err(file.invalid(at, format!("point {i} is not finite: {p}")));
        }
        out.push(p);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_past_the_end_are_errors_naming_the_offset() {
        let data = [1u8, 0, 0, 0, 2];
        let b = Bytes::new(Path::new("b.bin"), &data);
        assert_eq!(b.u32(0, "x").unwrap(), 1);
        let e = b.u32(2, "count").unwrap_err().to_string();
        assert!(e.contains("byte 2") && e.contains("count"), "{e}");
        assert!(b.slice(0, u64::MAX, 12, "points").is_err(), "overflow is an error, not a wrap");
        assert!(b.slice(u64::MAX, 1, 1, "points").is_err());
    }
}
