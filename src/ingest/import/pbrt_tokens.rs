//! A streaming tokenizer for pbrt scene files.
//!
//! Input: any `BufRead`. Output: tokens one at a time — bare words (directive
//! names, numbers, `true`/`false`), quoted strings, `[` and `]` — with the line each
//! starts on. `#` starts a comment to the end of the line. Invariants: a token is at
//! most [`MAX_LINE`](super::MAX_LINE) bytes (longer is an error, not an
//! allocation); strings must be UTF-8 and end on their line. Cost: one pass over
//! the bytes; the token text lives in one reused buffer.

use super::ImportError;
use crate::error::Place;
use std::io::BufRead;
use std::path::Path;

/// The kind of a token; its text is [`Tokens::text`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Kind {
    /// A bare word: a directive name, a number, `true` or `false`.
    Word,
    /// A quoted string, without its quotes.
    Str,
    Open,
    Close,
}

pub(crate) struct Tokens<'a> {
    input: &'a mut dyn BufRead,
    path: &'a Path,
    /// The line the next byte is on.
    next_line: u64,
    /// The line the last token started on.
    token_line: u64,
    text: String,
}

impl<'a> Tokens<'a> {
    pub fn new(path: &'a Path, input: &'a mut dyn BufRead) -> Tokens<'a> {
        Tokens { input, path, next_line: 1, token_line: 1, text: String::new() }
    }

    /// The text of the last `Word` or `Str` token.
    pub fn text(&self) -> &str {
        &self.text
    }

    /// An error at the last token's line.
    pub fn invalid(&self, what: impl Into<String>) -> ImportError {
        ImportError::invalid(self.path, Place::Line(self.token_line), what)
    }

    /// The line the last token started on.
    pub fn line(&self) -> u64 {
        self.token_line
    }

    pub fn path(&self) -> &'a Path {
        self.path
    }

    fn peek(&mut self) -> Result<Option<u8>, ImportError> {
        loop {
            match self.input.fill_buf() {
                Ok(buf) => return Ok(buf.first().copied()),
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(ImportError::io(self.path, e)),
            }
        }
    }

    fn bump(&mut self) {
        self.input.consume(1);
    }

    /// Skips whitespace and comments.
    fn skip_blank(&mut self) -> Result<(), ImportError> {
        let mut in_comment = false;
        while let Some(b) = self.peek()? {
            if b == b'\n' {
                self.next_line += 1;
                in_comment = false;
            } else if b == b'#' {
                in_comment = true;
            } else if !in_comment && !b.is_ascii_whitespace() {
                return Ok(());
            }
            self.bump();
        }
        Ok(())
    }

    /// The next token, or `None` at the end of the input.
    pub fn next(&mut self) -> Result<Option<Kind>, ImportError> {
        self.skip_blank()?;
        self.token_line = self.next_line;
        let Some(b) = self.peek()? else {
            return Ok(None);
        };
        match b {
            b'[' => {
                self.bump();
                Ok(Some(Kind::Open))
            }
            b']' => {
                self.bump();
                Ok(Some(Kind::Close))
            }
            b'"' => {
                self.bump();
                self.string().map(|()| Some(Kind::Str))
            }
            _ => self.word().map(|()| Some(Kind::Word)),
        }
    }

    fn push_limited(&self, bytes: &mut Vec<u8>, b: u8) -> Result<(), ImportError> {
        if bytes.len() >= super::MAX_LINE {
            return Err(self.invalid(format!("a token longer than {} bytes", super::MAX_LINE)));
        }
        bytes.push(b);
        Ok(())
    }

    fn word(&mut self) -> Result<(), ImportError> {
        let mut bytes = std::mem::take(&mut self.text).into_bytes();
        bytes.clear();
        while let Some(b) = self.peek()? {
            if b.is_ascii_whitespace() || matches!(b, b'[' | b']' | b'"' | b'#') {
                break;
            }
            self.push_limited(&mut bytes, b)?;
            self.bump();
        }
        self.finish_text(bytes)
    }

    fn string(&mut self) -> Result<(), ImportError> {
        let mut bytes = std::mem::take(&mut self.text).into_bytes();
        bytes.clear();
        loop {
            match self.peek()? {
                None | Some(b'\n') => return Err(self.invalid("a string does not end on its line")),
                Some(b'"') => {
                    self.bump();
                    return self.finish_text(bytes);
                }
                Some(b) => {
                    self.push_limited(&mut bytes, b)?;
                    self.bump();
                }
            }
        }
    }

    fn finish_text(&mut self, bytes: Vec<u8>) -> Result<(), ImportError> {
        match String::from_utf8(bytes) {
            Ok(s) => {
                self.text = s;
                Ok(())
            }
            Err(_) => Err(self.invalid("a token is not UTF-8 text")),
        }
    }
}

/// Whether a bare word names a directive (not a number or a boolean).
pub(crate) fn is_directive(word: &str) -> bool {
    word.starts_with(|c: char| c.is_ascii_alphabetic()) && word != "true" && word != "false"
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tokens(text: &str) -> Result<Vec<(Kind, String, u64)>, String> {
        let mut input = text.as_bytes();
        let mut t = Tokens::new(Path::new("s.pbrt"), &mut input);
        let mut out = Vec::new();
        while let Some(k) = t.next().map_err(|e| e.to_string())? {
            out.push((k, t.text().to_string(), t.token_line));
        }
        Ok(out)
    }

    #[test]
    fn splits_words_strings_brackets_and_skips_comments() {
        let got = tokens("Shape \"curve\" # a comment [ 1 ]\n\"point P\" [0 -1.5e2]").unwrap();
        let kinds: Vec<Kind> = got.iter().map(|t| t.0).collect();
        use Kind::*;
        assert_eq!(kinds, [Word, Str, Str, Open, Word, Word, Close]);
        assert_eq!(got[1].1, "curve");
        assert_eq!(got[2].1, "point P");
        assert_eq!(got[5].1, "-1.5e2");
        assert_eq!(got[2].2, 2, "line of the token");
    }

    #[test]
    fn unterminated_string_is_an_error_naming_the_line() {
        let e = tokens("WorldBegin\n\"oops\n").unwrap_err();
        assert!(e.contains("s.pbrt") && e.contains("line 2"), "{e}");
        assert!(is_directive("Shape") && !is_directive("-1") && !is_directive("true"));
    }
}
