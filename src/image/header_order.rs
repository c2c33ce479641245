//! The attribute order of the OpenEXR files we write: by name.
//!
//! Input: the bytes the `exr` crate writes for a single-part file. Output: the same
//! bytes, except that the header's attributes are in the order of their names.
//!
//! Why: `exr` keeps a header's custom attributes in a `HashMap` whose hasher is
//! seeded at random, and writes them in its iteration order. A part of a frame
//! (`--region`, three text attributes) came out in different bytes from run to run:
//! the same pixels and attributes, in another order. OpenEXR lets attributes come in
//! any order, so sorting them costs readers nothing and makes the bytes a function
//! of the render.
//!
//! How: a writer between `exr` and the file holds the bytes back until the header
//! is whole (the empty name that ends its attribute list), sorts the attributes,
//! and from then on lets everything through. The header keeps its length, so every
//! byte offset written later (the offset table's) still holds. Bytes that are not
//! a single-part header it understands (another magic number, a multi-part file, a
//! seek or flush before the header ends, a header past [`MAX_HEADER`]) pass as they
//! came.
//!
//! Rejected alternatives: one text attribute holding all of ours (it changes the
//! attributes `merge` and users read); rewriting the header once the file is written
//! (its temporary is open for writing only, and it would take a second pass).
//!
//! Cost: one header (well under a kilobyte) held and parsed once.

use std::io::{self, Seek, SeekFrom, Write};

/// The most header bytes held back; a longer header passes unsorted.
pub const MAX_HEADER: usize = 1 << 20;

/// The magic number that opens every OpenEXR file, as stored (little-endian).
const MAGIC: [u8; 4] = [0x76, 0x2f, 0x31, 0x01];
/// The version field's multi-part bit (bit 12).
const MULTI_PART: u32 = 0x1000;

/// What the bytes held so far are.
#[derive(Debug, PartialEq)]
enum Header {
    /// A header not yet whole.
    Partial,
    /// A whole header: its attributes' byte ranges, and where it ends (past the
    /// empty name).
    Whole { attributes: Vec<std::ops::Range<usize>>, end: usize },
    /// Not a header this writer sorts.
    Other,
}

/// Parses `bytes` as the start of a single-part OpenEXR file.
fn parse(bytes: &[u8]) -> Header {
    if bytes.len() < 8 {
        return if MAGIC.starts_with(&bytes[..bytes.len().min(4)]) { Header::Partial } else { Header::Other };
    }
    let version = u32::from_le_bytes([bytes[4], bytes[5], bytes[6], bytes[7]]);
    if bytes[..4] != MAGIC || version & MULTI_PART != 0 {
        return Header::Other;
    }
    let mut attributes = Vec::new();
    let mut at = 8;
    loop {
        // name\0 type\0 size (i32, little-endian) value
        let Some(name) = bytes[at..].iter().position(|&b| b == 0) else { return Header::Partial };
        if name == 0 {
            return Header::Whole { attributes, end: at + 1 };
        }
        let Some(kind) = bytes[at + name + 1..].iter().position(|&b| b == 0) else { return Header::Partial };
        let size_at = at + name + 1 + kind + 1;
        let Some(size) = bytes.get(size_at..size_at + 4) else { return Header::Partial };
        let Ok(size) = usize::try_from(i32::from_le_bytes([size[0], size[1], size[2], size[3]])) else {
            return Header::Other;
        };
        let end = size_at + 4 + size;
        if end > bytes.len() {
            return Header::Partial;
        }
        attributes.push(at..end);
        at = end;
    }
}

/// `bytes` with the header's attributes in name order; the rest as it is.
fn sorted(bytes: &[u8], attributes: &[std::ops::Range<usize>], end: usize) -> Vec<u8> {
    let name = |r: &std::ops::Range<usize>| {
        let a = &bytes[r.clone()];
        &a[..a.iter().position(|&b| b == 0).unwrap_or(a.len())]
    };
    let mut order = attributes.to_vec();
    order.sort_by(|a, b| name(a).cmp(name(b)));
    let mut out = Vec::with_capacity(bytes.len());
    out.extend_from_slice(&bytes[..8]);
    for r in order {
        out.extend_from_slice(&bytes[r]);
    }
    out.extend_from_slice(&bytes[end - 1..]);
    out
}

/// A writer that sorts the attributes of the OpenEXR header written through it
/// (see the module doc).
pub struct SortedHeader<W> {
    inner: W,
    /// The bytes held back while the header is not whole; `None` once let through.
    held: Option<Vec<u8>>,
}

impl<W: Write> SortedHeader<W> {
    pub fn new(inner: W) -> SortedHeader<W> {
        SortedHeader { inner, held: Some(Vec::new()) }
    }

    /// Lets the held bytes through as they came.
    fn release(&mut self) -> io::Result<()> {
        match self.held.take() {
            Some(held) => self.inner.write_all(&held),
            None => Ok(()),
        }
    }
}

impl<W: Write> Write for SortedHeader<W> {
    fn write(&mut self, bytes: &[u8]) -> io::Result<usize> {
        let Some(held) = &mut self.held else { return self.inner.write(bytes) };
        held.extend_from_slice(bytes);
        match parse(held) {
            Header::Partial if held.len() <= MAX_HEADER => {}
            Header::Whole { attributes, end } => {
                let out = sorted(held, &attributes, end);
                self.held = None;
                self.inner.write_all(&out)?;
            }
            Header::Partial | Header::Other => self.release()?,
        }
        Ok(bytes.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        self.release()?;
        self.inner.flush()
    }
}

impl<W: Write + Seek> Seek for SortedHeader<W> {
    fn seek(&mut self, to: SeekFrom) -> io::Result<u64> {
        self.release()?;
        self.inner.seek(to)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn attribute(name: &str, kind: &str, value: &[u8]) -> Vec<u8> {
        let mut a = Vec::new();
        for part in [name.as_bytes(), b"\0", kind.as_bytes(), b"\0"] {
            a.extend_from_slice(part);
        }
        a.extend_from_slice(&(value.len() as i32).to_le_bytes());
        a.extend_from_slice(value);
        a
    }

    /// A single-part file's first bytes: the header of `names` in this order, its
    /// end, and some bytes after it.
    fn file(names: &[&str]) -> Vec<u8> {
        let mut f = MAGIC.to_vec();
        f.extend_from_slice(&2u32.to_le_bytes());
        for n in names {
            f.extend(attribute(n, "string", format!("value of {n}").as_bytes()));
        }
        f.push(0);
        f.extend_from_slice(b"\x07offset table and blocks\0\0");
        f
    }

    fn through(bytes: &[u8], piece: usize) -> Vec<u8> {
        let mut w = SortedHeader::new(Vec::new());
        for p in bytes.chunks(piece) {
            w.write_all(p).unwrap();
        }
        w.flush().unwrap();
        w.inner
    }

    #[test]
    fn the_headers_attributes_come_out_in_name_order_and_the_rest_unchanged() {
        let shuffled = file(&["hairblend.part.region", "channels", "hairblend.part.frame", "compression"]);
        let want = file(&["channels", "compression", "hairblend.part.frame", "hairblend.part.region"]);
        assert_eq!(shuffled.len(), want.len());
        for piece in [1, 3, 7, 4096] {
            assert_eq!(through(&shuffled, piece), want, "written {piece} bytes at a time");
        }
    }

    #[test]
    fn bytes_it_does_not_understand_pass_as_they_came() {
        let mut multi_part = file(&["b", "a"]);
        multi_part[5] |= 0x10;
        let mut not_exr = file(&["b", "a"]);
        not_exr[0] = b'P';
        let mut negative = file(&["b", "a"]);
        negative[8 + 2 + 7..8 + 2 + 7 + 4].copy_from_slice(&(-1i32).to_le_bytes());
        for bytes in [multi_part, not_exr, negative, b"\x76\x2f".to_vec()] {
            assert_eq!(through(&bytes, 5), bytes);
        }
        // A seek before the header is whole lets the held bytes through first.
        let f = file(&["b", "a"]);
        let mut w = SortedHeader::new(io::Cursor::new(Vec::new()));
        w.write_all(&f[..12]).unwrap();
        w.seek(SeekFrom::End(0)).unwrap();
        w.write_all(&f[12..]).unwrap();
        assert_eq!(w.inner.into_inner(), f);
    }
}
