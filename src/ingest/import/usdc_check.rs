//! A structural check of a USD crate file (`.usdc`) before openusd reads it.
//!
//! Why: openusd 0.6.0's crate reader sizes its buffers from counts it reads from
//! the file without checking them against the file's length, so one corrupted
//! count can make it ask for terabytes — an allocation failure aborts the
//! process, which no error handling can catch. (Its other failures on malformed
//! input are panics; [`super::usd`] catches those.) This module reads every such
//! count first and refuses the file when one cannot fit.
//!
//! Input: the file's bytes. Checked, in the order openusd reads them: the 88-byte
//! bootstrap (`PXR-USDC`, a version openusd reads: 0.4.0 up to 0.12, the offset
//! of the table of contents); the table (1–63 sections, each inside the file);
//! the counts and compressed blocks at the head of the `TOKENS`, `STRINGS`,
//! `FIELDS`, `FIELDSETS`, `PATHS` and `SPECS` sections (each block inside its
//! section; each count within what its block can expand to — LZ4 expands at most
//! 255-fold); then every value the `FIELDS` section points to (decompressed with
//! `lz4_flex`, as openusd does): an array's element count against the bytes after
//! it, a vector's or dictionary's count likewise, and the times and values of
//! time samples, one level down; no value may be an array and inlined at once
//! (openusd's release build reads such a payload as an offset).
//!
//! Output: `Ok`, or the byte offset and what does not fit. Not checked: values
//! inside dictionaries and list-ops of references and payloads (their items are
//! records, not counted arrays). Cost: one pass over the section heads and the
//! value headers; memory is the `FIELDS` value table (8 bytes a field).

/// The most LZ4 expands its input (a block of runs of one byte).
const LZ4_RATIO: u64 = 255;
const ARRAY: u64 = 1 << 63;
const INLINED: u64 = 1 << 62;
const COMPRESSED: u64 = 1 << 61;
const PAYLOAD: u64 = (1 << 48) - 1;

/// What does not fit, and where.
pub(crate) type Problem = (u64, String);

struct Crate<'a> {
    bytes: &'a [u8],
    version: (u8, u8, u8),
}

impl Crate<'_> {
    fn len(&self) -> u64 {
        self.bytes.len() as u64
    }

    fn u64(&self, at: u64, what: &str) -> Result<u64, Problem> {
        let s = self.take(at, 8, what)?;
        Ok(u64::from_le_bytes(s.try_into().expect("8 bytes")))
    }

    fn u32(&self, at: u64, what: &str) -> Result<u64, Problem> {
        let s = self.take(at, 4, what)?;
        Ok(u64::from(u32::from_le_bytes(s.try_into().expect("4 bytes"))))
    }

    fn take(&self, at: u64, n: u64, what: &str) -> Result<&[u8], Problem> {
        match at.checked_add(n) {
            Some(end) if end <= self.len() => Ok(&self.bytes[at as usize..end as usize]),
            _ => Err((at, format!("{what}: {n} bytes at byte {at} run past the end of the {}-byte file", self.len()))),
        }
    }

    /// A compressed block at `at` (a `u64` size, then the bytes) that must end by
    /// `end` and expand to `want` bytes; returns where it ends.
    fn block(&self, at: u64, end: u64, want: u64, what: &str) -> Result<(u64, &[u8]), Problem> {
        let size = self.u64(at, what)?;
        let data_end = (at + 8).checked_add(size).filter(|&e| e <= end).ok_or_else(|| {
            (at, format!("{what}: a {size}-byte compressed block runs past the end of its section at byte {end}"))
        })?;
        if want > LZ4_RATIO * size + 64 {
            return Err((at, format!("{what}: {want} bytes cannot come out of a {size}-byte compressed block")));
        }
        Ok((data_end, &self.bytes[(at + 8) as usize..data_end as usize]))
    }

    /// An integer-coded block of `count` integers: at least a common value and 2
    /// bits a value before LZ4 (openusd allocates 4¼ bytes a value for it).
    fn ints(&self, at: u64, end: u64, count: u64, what: &str) -> Result<u64, Problem> {
        let least = if count == 0 { 0 } else { count.div_ceil(4).saturating_add(4) };
        Ok(self.block(at, end, least, what)?.0)
    }

    /// A `u64` count at `at` of items of `size` bytes that follow it within `end`.
    fn counted(&self, at: u64, end: u64, size: u64, what: &str) -> Result<u64, Problem> {
        let count = self.u64(at, what)?;
        if count.saturating_mul(size) > end.saturating_sub(at + 8) {
            return Err((
                at,
                format!(
                    "{what}: {count} items of {size} bytes do not fit in the {} bytes after",
                    end.saturating_sub(at + 8)
                ),
            ));
        }
        Ok(count)
    }
}

/// The size of one element of an array of crate type `ty` (0: not an array type).
fn element_size(ty: u64) -> u64 {
    match ty {
        1 | 2 => 1,
        3 | 4 | 8 | 10 | 11 | 12 | 57 => 4,
        5 | 6 | 9 | 56 => 8,
        7 => 2,
        16 | 19 | 27 | 13 => 32,
        17 | 30 | 28 => 16,
        18 | 29 => 8,
        20 | 22 => 8,
        21 => 4,
        23 => 24,
        24 | 26 => 12,
        25 => 6,
        14 => 72,
        15 => 128,
        _ => 1,
    }
}

/// Checks `bytes`, a crate file, as described in the module doc.
pub(crate) fn check(bytes: &[u8]) -> Result<(), Problem> {
    if bytes.len() < 88 || !bytes.starts_with(b"PXR-USDC") {
        return Err((0, "not a USD crate file: no 88-byte `PXR-USDC` bootstrap".into()));
    }
    let version = (bytes[8], bytes[9], bytes[10]);
    if !((0, 4, 0)..(0, 13, 0)).contains(&version) {
        let (a, b, c) = version;
        return Err((8, format!("crate version {a}.{b}.{c}; openusd reads 0.4.0 to 0.12")));
    }
    let file = Crate { bytes, version };
    let toc = file.u64(16, "the table of contents' offset")?;
    let count = file.u64(toc, "the section count")?;
    if !(1..64).contains(&count) {
        return Err((toc, format!("{count} sections; a crate file has 1 to 63")));
    }
    let mut sections: Vec<(&[u8], u64, u64)> = Vec::new();
    for i in 0..count {
        let at = toc + 8 + 32 * i;
        let name = file.take(at, 16, "a section name")?;
        let name = &name[..name.iter().position(|&b| b == 0).unwrap_or(16)];
        let (start, size) = (file.u64(at + 16, "a section start")?, file.u64(at + 24, "a section size")?);
        if start.checked_add(size).is_none_or(|e| e > file.len()) {
            return Err((
                at,
                format!("section `{}` ({size} bytes at {start}) runs past the end", String::from_utf8_lossy(name)),
            ));
        }
        sections.push((name, start, start + size));
    }
    let find = |name: &str| sections.iter().find(|s| s.0 == name.as_bytes()).map(|s| (s.1, s.2));
    if let Some((at, end)) = find("TOKENS") {
        let count = file.u64(at, "the token count")?;
        let size = file.u64(at + 8, "the tokens' size")?;
        file.block(at + 16, end, size, "the tokens")?;
        if count > size.saturating_add(1) {
            return Err((at, format!("{count} tokens cannot fit in {size} bytes")));
        }
    }
    if let Some((at, end)) = find("STRINGS") {
        file.counted(at, end, 4, "the strings")?;
    }
    let mut reps = Vec::new();
    if let Some((at, end)) = find("FIELDS") {
        let count = file.u64(at, "the field count")?;
        let next = file.ints(at + 8, end, count, "the field tokens")?;
        let (_, block) = file.block(next, end, count.saturating_mul(8), "the field values")?;
        let mut out = vec![0u8; (count * 8) as usize];
        match block.split_first() {
            Some((0, lz4)) => {
                let n = lz4_flex::block::decompress_into(lz4, &mut out)
                    .map_err(|e| (next, format!("the field values: {e}")))?;
                out.truncate(n - n % 8);
            }
            _ => return Err((next, "the field values are not one LZ4 block".into())),
        }
        reps = out.chunks_exact(8).map(|c| u64::from_le_bytes(c.try_into().expect("8 bytes"))).collect();
        // openusd reads an inlined array's payload as a file offset (only its debug
        // builds assert against it), so its count would come from anywhere.
        if let Some(i) = reps.iter().position(|r| r & INLINED != 0 && r & ARRAY != 0) {
            return Err((next, format!("field value {i} is marked both an array and inlined")));
        }
    }
    if let Some((at, end)) = find("FIELDSETS") {
        let count = file.u64(at, "the fieldset count")?;
        file.ints(at + 8, end, count, "the fieldsets")?;
    }
    if let Some((at, end)) = find("PATHS") {
        let paths = file.u64(at, "the path count")?;
        let count = file.u64(at + 8, "the encoded path count")?;
        if paths.max(count) > 4 * LZ4_RATIO * (end - at) {
            return Err((at, format!("{} paths cannot fit in a {}-byte section", paths.max(count), end - at)));
        }
        let mut next = at + 16;
        for what in ["the path indices", "the path element tokens", "the path jumps"] {
            next = file.ints(next, end, count, what)?;
        }
    }
    if let Some((at, end)) = find("SPECS") {
        let count = file.u64(at, "the spec count")?;
        let mut next = at + 8;
        for what in ["the spec paths", "the spec fieldsets", "the spec types"] {
            next = file.ints(next, end, count, what)?;
        }
    }
    reps.iter().try_for_each(|&rep| value(&file, rep, 0))
}

/// Checks the counts of one value.
fn value(file: &Crate<'_>, rep: u64, depth: u32) -> Result<(), Problem> {
    let (ty, at) = ((rep >> 48) & 0xff, rep & PAYLOAD);
    if rep & INLINED != 0 || at == 0 {
        return Ok(());
    }
    let len = file.len();
    if rep & ARRAY != 0 {
        let mut pos = at;
        if file.version < (0, 5, 0) {
            pos += 4;
        }
        let (count, pos) = if file.version < (0, 7, 0) {
            (file.u32(pos, "an array's length")?, pos + 4)
        } else {
            (file.u64(pos, "an array's length")?, pos + 8)
        };
        // As openusd decides: ints compress from crate 0.5.0, floats from 0.6.0.
        let compressible = match ty {
            3..=6 => file.version >= (0, 5, 0),
            7..=9 => file.version >= (0, 6, 0),
            _ => false,
        };
        let compressed = rep & COMPRESSED != 0 && count >= 4 && compressible;
        if !compressed {
            if count.saturating_mul(element_size(ty)) > len.saturating_sub(pos) {
                return Err((
                    at,
                    format!("an array of {count} elements does not fit in the {} bytes after it", len - pos.min(len)),
                ));
            }
        } else if matches!(ty, 7..=9) {
            let code = file.take(pos, 1, "a compressed array's code")?[0];
            match code {
                b'i' => {
                    file.ints(pos + 1, len, count, "a compressed array")?;
                }
                b't' => {
                    let lut = file.u32(pos + 1, "a lookup table's size")?;
                    let after = pos + 5 + lut * element_size(ty);
                    if after > len {
                        return Err((pos, format!("a lookup table of {lut} values runs past the end")));
                    }
                    file.ints(after, len, count, "a compressed array's indices")?;
                }
                c => return Err((pos, format!("compressed array code {c}"))),
            }
        } else {
            file.ints(pos, len, count, "a compressed array")?;
        }
        return Ok(());
    }
    match ty {
        // Token, path, double, string and layer-offset vectors.
        40 | 41 | 50 => file.counted(at, len, 4, "a vector").map(drop),
        48 => file.counted(at, len, 8, "a vector").map(drop),
        49 => file.counted(at, len, 16, "a vector").map(drop),
        // A dictionary: each entry is a string index, an offset and a value.
        31 => file.counted(at, len, 20, "a dictionary").map(drop),
        // List-ops of tokens, strings, paths and integers: a header byte, then counted lists.
        32..=34 | 36..=39 => {
            let header = file.take(at, 1, "a list-op header")?[0];
            let size = if matches!(ty, 37 | 39) { 8 } else { 4 };
            let mut pos = at + 1;
            for bit in [1u8, 2, 4, 8, 16, 32, 64] {
                if bit != 1 && header & bit != 0 {
                    let n = file.counted(pos, len, size, "a list-op's items")?;
                    pos += 8 + n * size;
                }
            }
            Ok(())
        }
        46 if depth < 2 => {
            let offset = file.u64(at, "a time-sample offset")? as i64;
            let times = at
                .checked_add_signed(offset)
                .filter(|&p| p < len)
                .ok_or((at, "a time-sample offset points outside the file".to_string()))?;
            value(file, file.u64(times, "the sample times")?, depth + 1)?;
            let offset = file.u64(times + 8, "a time-sample offset")? as i64;
            let values = (times + 8)
                .checked_add_signed(offset)
                .filter(|&p| p < len)
                .ok_or((times, "a time-sample offset points outside the file".to_string()))?;
            let count = file.counted(values, len, 8, "the sample values")?;
            (0..count).try_for_each(|i| value(file, file.u64(values + 8 + 8 * i, "a sample value")?, depth + 1))
        }
        _ => Ok(()),
    }
}
