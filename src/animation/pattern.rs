//! Frame-numbered file names and frame ranges.
//!
//! A [`FramePattern`] is a path with `{frame}` fields: `{frame}` is the frame
//! number in decimal, `{frame:04}` zero-pads it to four digits (any width 1–9;
//! wider numbers keep all their digits), `{{` and `}}` are literal braces. A
//! pattern without a field names the same file at every frame. The same syntax
//! serves scene files (per-frame hair caches, plates), `hairblend render -o` and
//! `hairconv convert`.
//!
//! A [`FrameRange`] is what `--frames` takes: `N`, `A-B` or `A-B:STEP`, inclusive,
//! frame numbers in `0..=MAX_FRAME`.
//!
//! Invariants: expansion is a pure function of the pattern and the frame;
//! [`FramePattern::frame_of`] inverts it exactly (a name matches only if expanding
//! the frame it decodes gives the name back). Cost: linear in the pattern length;
//! [`FramePattern::scan`] reads one directory.

use std::fmt;
use std::path::{Path, PathBuf};

/// The largest frame number (seven digits: far past any shot, small enough that
/// a range can be checked frame by frame before rendering).
pub const MAX_FRAME: u32 = 9_999_999;

#[derive(Clone, Debug, PartialEq, Eq)]
enum Part {
    Literal(String),
    Frame { width: usize },
}

/// A file name with `{frame}` fields.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FramePattern {
    text: String,
    parts: Vec<Part>,
}

/// Why a pattern does not parse; `at` is a byte offset in the pattern.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum PatternError {
    #[error("`{pattern}`: byte {at}: `{{` is not closed (write `{{{{` for a literal brace)")]
    Unclosed { pattern: String, at: usize },
    #[error("`{pattern}`: byte {at}: stray `}}` (write `}}}}` for a literal brace)")]
    Stray { pattern: String, at: usize },
    #[error(
        "`{pattern}`: byte {at}: unknown field `{{{field}}}`: the fields are `{{frame}}` and `{{frame:0N}}` (N = 1..9 digits)"
    )]
    Unknown { pattern: String, at: usize, field: String },
}

impl FramePattern {
    pub fn parse(text: &str) -> Result<FramePattern, PatternError> {
        let mut parts = Vec::new();
        let mut literal = String::new();
        let mut chars = text.char_indices().peekable();
        while let Some((at, c)) = chars.next() {
            match c {
                '{' if chars.peek().map(|p| p.1) == Some('{') => {
                    chars.next();
                    literal.push('{');
                }
                '}' if chars.peek().map(|p| p.1) == Some('}') => {
                    chars.next();
                    literal.push('}');
                }
                '}' => {
                    return Err(PatternError::Stray { pattern: text.into(), at });
                }
                '{' => {
                    let rest = &text[at + 1..];
                    let Some(close) = rest.find('}') else {
                        return Err(PatternError::Unclosed { pattern: text.into(), at });
                    };
                    let field = &rest[..close];
                    let width = field_width(field).ok_or_else(|| PatternError::Unknown {
                        pattern: text.into(),
                        at,
                        field: field.into(),
                    })?;
                    if !literal.is_empty() {
                        parts.push(Part::Literal(std::mem::take(&mut literal)));
                    }
                    parts.push(Part::Frame { width });
                    // Skip the field and its closing brace.
                    while chars.peek().is_some_and(|&(i, _)| i <= at + 1 + close) {
                        chars.next();
                    }
                }
                c => literal.push(c),
            }
        }
        if !literal.is_empty() {
            parts.push(Part::Literal(literal));
        }
        Ok(FramePattern { text: text.into(), parts })
    }

    /// The pattern as written.
    pub fn as_str(&self) -> &str {
        &self.text
    }

    /// Whether the pattern names a different file per frame.
    pub fn has_frame(&self) -> bool {
        self.parts.iter().any(|p| matches!(p, Part::Frame { .. }))
    }

    /// The name of `frame`'s file.
    pub fn expand(&self, frame: u32) -> String {
        let mut out = String::with_capacity(self.text.len() + 8);
        for p in &self.parts {
            match p {
                Part::Literal(s) => out.push_str(s),
                Part::Frame { width } => out.push_str(&format!("{frame:0width$}")),
            }
        }
        out
    }

    /// [`FramePattern::expand`] as a path.
    pub fn path(&self, frame: u32) -> PathBuf {
        PathBuf::from(self.expand(frame))
    }

    /// The frame whose file is `name` (a whole path, written as the pattern is), if any.
    pub fn frame_of(&self, name: &str) -> Option<u32> {
        let mut rest = name;
        let mut frame = None;
        for p in &self.parts {
            match p {
                Part::Literal(s) => rest = rest.strip_prefix(s.as_str())?,
                Part::Frame { .. } => {
                    let digits = rest.bytes().take_while(u8::is_ascii_digit).count();
                    let f: u32 = rest[..digits].parse().ok()?;
                    if frame.is_some_and(|g| g != f) {
                        return None;
                    }
                    frame = Some(f);
                    rest = &rest[digits..];
                }
            }
        }
        let f = frame?;
        (rest.is_empty() && f <= MAX_FRAME && self.expand(f) == name).then_some(f)
    }

    /// The frames whose files exist, in frame order, found by listing the folder.
    /// The folder part of the pattern must not hold a field.
    pub fn scan(&self) -> std::io::Result<Vec<(u32, PathBuf)>> {
        let path = Path::new(&self.text);
        let dir = path.parent().filter(|d| !d.as_os_str().is_empty());
        let dir_text = dir.map(|d| d.to_string_lossy().into_owned());
        if dir_text.as_deref().is_some_and(|d| d.contains('{')) {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!("`{}`: only the file name may hold {{frame}}", self.text),
            ));
        }
        let mut found = Vec::new();
        for entry in std::fs::read_dir(dir.unwrap_or(Path::new(".")))? {
            let entry = entry?;
            let Ok(file) = entry.file_name().into_string() else {
                continue;
            };
            let name = match &dir_text {
                Some(d) => Path::new(d).join(&file).to_string_lossy().into_owned(),
                None => file,
            };
            if let Some(f) = self.frame_of(&name)
                && entry.file_type()?.is_file()
            {
                found.push((f, PathBuf::from(name)));
            }
        }
        found.sort();
        Ok(found)
    }
}

impl fmt::Display for FramePattern {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.text)
    }
}

/// `frame` → 0 (no padding), `frame:0N` → N.
fn field_width(field: &str) -> Option<usize> {
    let spec = match field.split_once(':') {
        None if field == "frame" => return Some(0),
        Some(("frame", spec)) => spec,
        _ => return None,
    };
    let digits = spec.strip_prefix('0')?;
    match digits.parse::<usize>() {
        Ok(w) if (1..=9).contains(&w) && digits.len() == 1 => Some(w),
        _ => None,
    }
}

/// A frame that has no file, found before any work started.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("frame {frame}: no file {} (from the pattern `{pattern}`)", path.display())]
pub struct MissingFrame {
    pub frame: u32,
    pub path: PathBuf,
    pub pattern: String,
}

/// One frame of a file-to-file sequence job (e.g. `hairconv convert`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SequenceItem {
    pub frame: u32,
    pub input: PathBuf,
    pub output: PathBuf,
}

/// Pairs each frame's input file with its output file, checking first that every
/// input exists (so a conversion fails before it writes anything). An output
/// pattern without a field is refused for more than one frame.
pub fn expand_sequence(
    input: &FramePattern,
    output: &FramePattern,
    frames: impl IntoIterator<Item = u32>,
) -> Result<Vec<SequenceItem>, ExpandError> {
    let frames: Vec<u32> = frames.into_iter().collect();
    if frames.len() > 1 && !output.has_frame() {
        return Err(ExpandError::OneOutput { pattern: output.to_string(), frames: frames.len() });
    }
    // Each frame's input is checked as it is expanded, so a range of millions of
    // frames whose first is missing fails at once.
    let mut items = Vec::new();
    for frame in frames {
        let path = input.path(frame);
        if !path.is_file() {
            return Err(ExpandError::Missing(MissingFrame { frame, path, pattern: input.to_string() }));
        }
        items.push(SequenceItem { frame, input: path, output: output.path(frame) });
    }
    Ok(items)
}

/// Why a file-to-file sequence cannot be expanded ([`expand_sequence`]); not to be
/// confused with [`crate::sequence::SequenceError`], a render sequence's.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ExpandError {
    #[error(transparent)]
    Missing(MissingFrame),
    #[error("`{pattern}` names one file for {frames} frames: put `{{frame}}` (e.g. `{{frame:04}}`) in it")]
    OneOutput { pattern: String, frames: usize },
}

/// Inclusive frames `start..=end`, every `step`-th.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameRange {
    pub start: u32,
    pub end: u32,
    pub step: u32,
}

/// Why a frame range does not parse.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum RangeError {
    #[error("frame range `{0}`: expected N, A-B or A-B:STEP with frame numbers 0..={MAX_FRAME}")]
    Syntax(String),
    #[error("frame range `{0}` is reversed: the first frame must not come after the last")]
    Reversed(String),
    #[error("frame range `{0}`: the step must be at least 1")]
    ZeroStep(String),
}

impl FrameRange {
    pub fn single(frame: u32) -> FrameRange {
        FrameRange { start: frame, end: frame, step: 1 }
    }

    /// The frames in order.
    pub fn frames(&self) -> impl Iterator<Item = u32> + use<> {
        (self.start..=self.end).step_by(self.step.max(1) as usize)
    }

    pub fn len(&self) -> usize {
        ((self.end - self.start) / self.step.max(1)) as usize + 1
    }

    pub fn is_empty(&self) -> bool {
        false
    }
}

impl std::str::FromStr for FrameRange {
    type Err = RangeError;

    fn from_str(s: &str) -> Result<FrameRange, RangeError> {
        let syntax = || RangeError::Syntax(s.into());
        let number = |t: &str| -> Result<u32, RangeError> {
            let t = t.trim();
            if t.is_empty() || !t.bytes().all(|b| b.is_ascii_digit()) {
                return Err(syntax());
            }
            t.parse::<u32>().ok().filter(|&f| f <= MAX_FRAME).ok_or_else(syntax)
        };
        let (range, step) = match s.split_once(':') {
            Some((r, st)) => (r, number(st)?),
            None => (s, 1),
        };
        let (start, end) = if let Some((a, b)) = range.split_once('-') {
            (number(a)?, number(b)?)
        } else {
            let f = number(range)?;
            (f, f)
        };
        if step == 0 {
            return Err(RangeError::ZeroStep(s.into()));
        }
        if start > end {
            return Err(RangeError::Reversed(s.into()));
        }
        Ok(FrameRange { start, end, step })
    }
}

impl fmt::Display for FrameRange {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}-{}", self.start, self.end)?;
        if self.step != 1 {
            write!(f, ":{}", self.step)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_expand_with_and_without_padding() {
        let p = FramePattern::parse("cache/hair.{frame:04}.hsf").unwrap();
        assert!(p.has_frame());
        assert_eq!(p.expand(7), "cache/hair.0007.hsf");
        assert_eq!(p.expand(12345), "cache/hair.12345.hsf");
        let p = FramePattern::parse("f{frame}_{frame:03}.exr").unwrap();
        assert_eq!(p.expand(5), "f5_005.exr");
        let p = FramePattern::parse("{{literal}}/{frame:09}").unwrap();
        assert_eq!(p.expand(42), "{literal}/000000042");
        let still = FramePattern::parse("out.exr").unwrap();
        assert!(!still.has_frame());
        assert_eq!(still.expand(3), "out.exr");
    }

    #[test]
    fn malformed_patterns_name_the_place() {
        for (text, want) in [
            ("a{frame", "byte 1"),
            ("a}b", "stray"),
            ("x.{fram}.hsf", "unknown field `{fram}`"),
            ("x.{frame:4}.hsf", "unknown field"),
            ("x.{frame:010}.hsf", "unknown field"),
            ("x.{frame:0}.hsf", "unknown field"),
            ("x.{}.hsf", "unknown field"),
        ] {
            let e = FramePattern::parse(text).unwrap_err().to_string();
            assert!(e.contains(want), "{text}: {e}");
        }
    }

    #[test]
    fn frame_of_inverts_expand_exactly() {
        let p = FramePattern::parse("out/f.{frame:04}.exr").unwrap();
        assert_eq!(p.frame_of("out/f.0012.exr"), Some(12));
        assert_eq!(p.frame_of("out/f.12345.exr"), Some(12345));
        assert_eq!(p.frame_of("out/f.012.exr"), None, "not the padded name");
        assert_eq!(p.frame_of("out/f.0012.exr.tmp-99"), None);
        assert_eq!(p.frame_of("out/g.0012.exr"), None);
        let two = FramePattern::parse("{frame}-{frame}").unwrap();
        assert_eq!(two.frame_of("3-3"), Some(3));
        assert_eq!(two.frame_of("3-4"), None);
    }

    #[test]
    fn scan_finds_the_existing_frames_in_order() {
        let dir = tempfile::tempdir().unwrap();
        for f in [3, 1, 10] {
            std::fs::write(dir.path().join(format!("h.{f:04}.hsf")), b"").unwrap();
        }
        std::fs::write(dir.path().join("h.0002.hsf.tmp-1"), b"").unwrap();
        std::fs::write(dir.path().join("other.txt"), b"").unwrap();
        let text = format!("{}/h.{{frame:04}}.hsf", dir.path().display());
        let p = FramePattern::parse(&text).unwrap();
        let frames: Vec<u32> = p.scan().unwrap().into_iter().map(|(f, _)| f).collect();
        assert_eq!(frames, [1, 3, 10]);
    }

    #[test]
    fn sequences_pair_inputs_and_outputs_and_name_a_missing_frame() {
        let dir = tempfile::tempdir().unwrap();
        for f in 1..=3 {
            std::fs::write(dir.path().join(format!("in.{f}.hair")), b"").unwrap();
        }
        let d = dir.path().display();
        let input = FramePattern::parse(&format!("{d}/in.{{frame}}.hair")).unwrap();
        let output = FramePattern::parse(&format!("{d}/out.{{frame:04}}.hsf")).unwrap();
        let items = expand_sequence(&input, &output, 1..=3).unwrap();
        assert_eq!(items[2].output, dir.path().join("out.0003.hsf"));
        let e = expand_sequence(&input, &output, 1..=4).unwrap_err();
        assert!(e.to_string().contains("frame 4") && e.to_string().contains("in.4.hair"), "{e}");
        let one = FramePattern::parse("out.hsf").unwrap();
        assert!(matches!(expand_sequence(&input, &one, 1..=3), Err(ExpandError::OneOutput { frames: 3, .. })));
    }

    #[test]
    fn frame_ranges_parse_and_refuse_empty_or_reversed_ones() {
        let r: FrameRange = "1-240:10".parse().unwrap();
        assert_eq!(r.frames().collect::<Vec<_>>()[..3], [1, 11, 21]);
        assert_eq!(r.frames().last(), Some(231));
        assert_eq!(r.len(), 24);
        assert_eq!(r.to_string(), "1-240:10");
        let one: FrameRange = "17".parse().unwrap();
        assert_eq!(one.frames().collect::<Vec<_>>(), [17]);
        assert_eq!("5-5".parse::<FrameRange>().unwrap().len(), 1);
        assert!(matches!("240-1".parse::<FrameRange>(), Err(RangeError::Reversed(_))));
        assert!(matches!("1-10:0".parse::<FrameRange>(), Err(RangeError::ZeroStep(_))));
        for bad in ["", "-", "1-", "a-b", "-3-4", "1-2-3", "1.5", "99999999"] {
            assert!(matches!(bad.parse::<FrameRange>(), Err(RangeError::Syntax(_))), "{bad}");
        }
    }
}
