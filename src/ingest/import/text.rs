//! Line-by-line reading of text hair formats, with bounded memory.
//!
//! Input: any `BufRead`. Output: one `&str` line at a time (without its `\n` or
//! `\r\n`) and its 1-based number, for error messages. Invariants: a line longer than
//! [`MAX_LINE`] bytes is an error, not an allocation, so a file without newlines
//! cannot exhaust memory; a line that is not UTF-8 is an error naming it. Cost: one
//! copy of each line into a reused buffer.

use super::ImportError;
use crate::error::Place;
use std::io::{BufRead, Read};
use std::path::Path;

/// The longest line accepted, in bytes (without the newline).
pub const MAX_LINE: usize = 1 << 20;

/// A stream of lines of one file: [`next_line`](Lines::next_line) advances,
/// [`text`](Lines::text) is the current line (so errors can be built while it is
/// borrowed).
pub(crate) struct Lines<'a> {
    input: &'a mut dyn BufRead,
    path: &'a Path,
    text: String,
    line: u64,
}

impl<'a> Lines<'a> {
    pub fn new(path: &'a Path, input: &'a mut dyn BufRead) -> Lines<'a> {
        Lines { input, path, text: String::with_capacity(256), line: 0 }
    }

    /// Reads the next line; `false` at the end of the input.
    pub fn next_line(&mut self) -> Result<bool, ImportError> {
        // The line's buffer is reused: taken out as bytes, checked, put back as text.
        let mut buf = std::mem::take(&mut self.text).into_bytes();
        buf.clear();
        // `take` bounds the read: a byte or two past the limit tells "too long"
        // apart from "exactly the limit" plus its line ending.
        let limit = MAX_LINE as u64 + 2;
        let n =
            (&mut *self.input).take(limit).read_until(b'\n', &mut buf).map_err(|e| ImportError::io(self.path, e))?;
        if n == 0 {
            return Ok(false);
        }
        self.line += 1;
        if buf.last() == Some(&b'\n') {
            buf.pop();
            if buf.last() == Some(&b'\r') {
                buf.pop();
            }
        }
        if buf.len() > MAX_LINE {
            return Err(self.invalid(format!("line is longer than {MAX_LINE} bytes")));
        }
        match String::from_utf8(buf) {
            Ok(s) => {
                self.text = s;
                Ok(true)
            }
            Err(e) => Err(self.invalid(format!("not UTF-8 text (byte {} of the line)", e.utf8_error().valid_up_to()))),
        }
    }

    /// The current line, without its line ending.
    pub fn text(&self) -> &str {
        &self.text
    }

    /// An error at the line last returned.
    pub fn invalid(&self, what: impl Into<String>) -> ImportError {
        ImportError::invalid(self.path, Place::Line(self.line), what)
    }

    /// An unsupported feature at the line last returned.
    pub fn unsupported(&self, what: impl Into<String>) -> ImportError {
        ImportError::Unsupported { path: self.path.to_path_buf(), place: Place::Line(self.line), what: what.into() }
    }
}

/// The fields of a line: separated by whitespace and/or commas (exporters differ).
pub(crate) fn fields(line: &str) -> Fields<'_> {
    Fields { line, at: 0 }
}

/// The iterator of [`fields`]. It scans bytes, not chars: the separators are
/// ASCII, so every cut falls on a char boundary, and a byte scan is several times
/// faster than `str::split` with a char predicate (it was the hottest part of
/// reading a large Mitsuba file).
pub(crate) struct Fields<'a> {
    line: &'a str,
    at: usize,
}

fn is_separator(b: u8) -> bool {
    b.is_ascii_whitespace() || b == b','
}

impl<'a> Iterator for Fields<'a> {
    type Item = &'a str;

    fn next(&mut self) -> Option<&'a str> {
        let bytes = self.line.as_bytes();
        let start = self.at + bytes.get(self.at..)?.iter().position(|&b| !is_separator(b))?;
        let len = bytes[start..].iter().position(|&b| is_separator(b)).unwrap_or(bytes.len() - start);
        self.at = start + len;
        self.line.get(start..start + len)
    }
}

/// Parses a finite f32; the error text names what was expected.
pub(crate) fn finite(token: &str, what: &str) -> Result<f32, String> {
    match token.parse::<f32>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(format!("{what} `{token}` is not finite")),
        Err(_) => Err(format!("{what} `{token}` is not a number")),
    }
}

/// Parses up to `N` finite numbers from `tokens` into `out`, returning how many
/// there were; more than `N` is an error.
pub(crate) fn numbers<'t, const N: usize>(
    tokens: impl Iterator<Item = &'t str>,
    what: &str,
    out: &mut [f32; N],
) -> Result<usize, String> {
    let mut n = 0;
    for t in tokens {
        if n == N {
            return Err(format!("more than {N} numbers in a {what}"));
        }
        out[n] = finite(t, what)?;
        n += 1;
    }
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lines_of(text: &[u8]) -> Vec<Result<String, String>> {
        let mut input: &[u8] = text;
        let mut lines = Lines::new(Path::new("t.txt"), &mut input);
        let mut out = Vec::new();
        loop {
            match lines.next_line() {
                Ok(true) => out.push(Ok(lines.text().to_string())),
                Ok(false) => break,
                Err(e) => {
                    out.push(Err(e.to_string()));
                    break;
                }
            }
        }
        out
    }

    #[test]
    fn splits_lines_and_strips_crlf() {
        let got = lines_of(b"a b\r\nc\n\nd");
        let want: Vec<Result<String, String>> = ["a b", "c", "", "d"].iter().map(|s| Ok(s.to_string())).collect();
        assert_eq!(got, want);
    }

    #[test]
    fn long_line_is_an_error_naming_it() {
        let mut text = b"ok\n".to_vec();
        text.extend(std::iter::repeat_n(b'x', MAX_LINE + 10));
        let got = lines_of(&text);
        let e = got[1].as_ref().unwrap_err();
        assert!(e.contains("line 2") && e.contains("longer"), "{e}");
    }

    #[test]
    fn non_utf8_is_an_error_naming_the_line() {
        let got = lines_of(b"1 2 3\n\xff\xfe\n");
        let e = got[1].as_ref().unwrap_err();
        assert!(e.contains("t.txt") && e.contains("line 2") && e.contains("UTF-8"), "{e}");
    }

    #[test]
    fn fields_split_on_commas_tabs_and_spaces() {
        let f: Vec<&str> = fields("1.0,2.0\t 3 ,, 4").collect();
        assert_eq!(f, ["1.0", "2.0", "3", "4"]);
        let f: Vec<&str> = fields(" ,é 1\u{a0}2, ").collect();
        assert_eq!(f, ["é", "1\u{a0}2"], "only ASCII separators split");
        assert_eq!(fields("").count(), 0);
        assert!(finite("nan", "x").is_err());
        assert!(finite("inf", "x").is_err());
        assert!(finite("1e40", "x").is_err(), "overflows f32 to infinity");
    }
}
