//! Segment files for the real-data benchmark scenes, made from the shared data.
//!
//! Input: a scene file whose comments name a source, e.g.
//! `# hairbench-source: ../../../shared/data/usc/harolongo.data usc harolongo.hsf radius=0.004`
//! (paths relative to the scene; formats `usc` — USC-HairSalon `.data` — and `hair`
//! — Cem Yuksel's HAIR, points only). Output: the `.hsf` beside the scene, written
//! once (skipped when it exists and is newer than its source).
//!
//! Why here and not in the importers: the benchmark must run before the importer
//! branch lands; these two readers are the minimum (point lists, a constant radius)
//! and check every count against the file's length. Replace with the importers
//! when they are available. Cost: one pass over the source.

use crate::format::{RadiusSpec, SegmentFileWriter, WriterOptions};
use glam::Vec3;
use std::path::{Path, PathBuf};

/// One conversion a scene asks for.
#[derive(Clone, Debug, PartialEq)]
pub struct Source {
    pub from: PathBuf,
    pub format: String,
    pub to: PathBuf,
    pub radius: f32,
}

/// The `# hairbench-source:` lines of a scene's text, paths resolved against `dir`.
pub fn sources(text: &str, dir: &Path) -> Result<Vec<Source>, String> {
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let Some(rest) = line.trim().strip_prefix("# hairbench-source:") else {
            continue;
        };
        let words: Vec<&str> = rest.split_whitespace().collect();
        let bad = |what: &str| format!("line {}: hairbench-source: {what}", n + 1);
        if words.len() < 3 {
            return Err(bad("expected `FROM FORMAT TO [radius=R]`"));
        }
        let mut radius = 4e-5f32;
        for w in &words[3..] {
            match w.strip_prefix("radius=").map(str::parse::<f32>) {
                Some(Ok(r)) if r.is_finite() && r > 0.0 => radius = r,
                _ => return Err(bad(&format!("`{w}`: expected radius=R with R > 0"))),
            }
        }
        if !matches!(words[1], "usc" | "hair") {
            return Err(bad(&format!("format `{}`: expected usc or hair", words[1])));
        }
        out.push(Source { from: dir.join(words[0]), format: words[1].to_string(), to: dir.join(words[2]), radius });
    }
    Ok(out)
}

/// Converts every source of the scene at `scene_path` whose output is missing or stale.
pub fn prepare(scene_path: &Path) -> Result<Vec<PathBuf>, String> {
    let text = std::fs::read_to_string(scene_path).map_err(|e| format!("{}: {e}", scene_path.display()))?;
    let dir = scene_path.parent().unwrap_or(Path::new("."));
    let mut written = Vec::new();
    for s in sources(&text, dir).map_err(|e| format!("{}: {e}", scene_path.display()))? {
        let modified = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
        if let (Some(to), Some(from)) = (modified(&s.to), modified(&s.from))
            && to >= from
        {
            continue;
        }
        convert(&s)?;
        written.push(s.to);
    }
    Ok(written)
}

fn convert(s: &Source) -> Result<(), String> {
    let bytes = std::fs::read(&s.from).map_err(|e| format!("{}: {e}", s.from.display()))?;
    let strands = match s.format.as_str() {
        "usc" => read_usc(&bytes),
        _ => read_hair(&bytes),
    }
    .map_err(|e| format!("{}: {e}", s.from.display()))?;
    let options = WriterOptions::default();
    let mut w = SegmentFileWriter::create(&s.to, options).map_err(|e| e.to_string())?;
    for points in strands.iter().filter(|p| p.len() >= 2) {
        w.push_strand(points, RadiusSpec::Constant(s.radius), None).map_err(|e| e.to_string())?;
    }
    w.finish().map_err(|e| e.to_string())?;
    Ok(())
}

struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Cursor<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8], String> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len());
        let Some(end) = end else {
            return Err(format!("byte {}: truncated (need {n} more bytes)", self.at));
        };
        let s = &self.bytes[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn u32(&mut self) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }
    fn f32x3(&mut self) -> Result<Vec3, String> {
        let b = self.take(12)?;
        let f = |i: usize| f32::from_le_bytes(b[i..i + 4].try_into().unwrap());
        let p = Vec3::new(f(0), f(4), f(8));
        if !p.is_finite() {
            return Err(format!("byte {}: point is not finite", self.at - 12));
        }
        Ok(p)
    }
}

/// USC-HairSalon `.data`: i32 strand count, then per strand an i32 point count and
/// that many f32×3 points.
pub fn read_usc(bytes: &[u8]) -> Result<Vec<Vec<Vec3>>, String> {
    let mut c = Cursor { bytes, at: 0 };
    let n = c.u32()? as usize;
    if n > bytes.len() / 4 {
        return Err(format!("{n} strands cannot fit in {} bytes", bytes.len()));
    }
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let k = c.u32()? as usize;
        if k > (bytes.len() - c.at) / 12 {
            return Err(format!("byte {}: {k} points run past the end", c.at - 4));
        }
        out.push((0..k).map(|_| c.f32x3()).collect::<Result<_, _>>()?);
    }
    Ok(out)
}

/// Cem Yuksel's HAIR: a 128-byte header (`HAIR`, strands, points, flags, default
/// segments, …), then the segments array (flag 1) and the points (flag 2).
pub fn read_hair(bytes: &[u8]) -> Result<Vec<Vec<Vec3>>, String> {
    let mut c = Cursor { bytes, at: 0 };
    if c.take(4)? != b"HAIR" {
        return Err("byte 0: not a HAIR file".into());
    }
    let strands = c.u32()? as usize;
    let points = c.u32()? as usize;
    let flags = c.u32()?;
    let default_segments = c.u32()? as usize;
    c.at = 128;
    if flags & 2 == 0 {
        return Err("byte 12: the file has no points".into());
    }
    if strands > bytes.len() / 2 || points > bytes.len() / 12 {
        return Err(format!("{strands} strands / {points} points cannot fit in the file"));
    }
    let segments: Vec<usize> = if flags & 1 != 0 {
        let b = c.take(2 * strands)?;
        b.chunks(2).map(|s| u16::from_le_bytes([s[0], s[1]]) as usize).collect()
    } else {
        vec![default_segments; strands]
    };
    let total: usize = segments.iter().map(|s| s + 1).sum();
    if total != points {
        return Err(format!("segments say {total} points, the header {points}"));
    }
    let mut out = Vec::with_capacity(strands);
    for s in segments {
        out.push((0..=s).map(|_| c.f32x3()).collect::<Result<_, _>>()?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn readers_check_their_counts() {
        let mut usc = Vec::new();
        usc.extend(1u32.to_le_bytes());
        usc.extend(2u32.to_le_bytes());
        for v in [0f32, 0.0, 0.0, 1.0, 2.0, 3.0] {
            usc.extend(v.to_le_bytes());
        }
        let s = read_usc(&usc).unwrap();
        assert_eq!(s, vec![vec![Vec3::ZERO, Vec3::new(1.0, 2.0, 3.0)]]);
        assert!(read_usc(&usc[..usc.len() - 1]).is_err());
        let mut huge = usc.clone();
        huge[4..8].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(read_usc(&huge).is_err());
        let mut hair = b"HAIR".to_vec();
        for v in [1u32, 2, 3, 1] {
            hair.extend(v.to_le_bytes());
        }
        hair.resize(128, 0);
        hair.extend(1u16.to_le_bytes());
        for v in [0f32, 0.0, 0.0, 1.0, 2.0, 3.0] {
            hair.extend(v.to_le_bytes());
        }
        assert_eq!(read_hair(&hair).unwrap(), s);
        assert!(read_hair(&hair[..140]).is_err());
        let src = sources("# hairbench-source: a.data usc a.hsf radius=0.5\n", Path::new("d")).unwrap();
        assert_eq!(src[0].to, Path::new("d/a.hsf"));
        assert_eq!(src[0].radius, 0.5);
        assert!(sources("# hairbench-source: a.data obj a.hsf\n", Path::new(".")).is_err());
    }
}
