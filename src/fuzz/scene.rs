//! The scene parser's fuzz target, in a sandbox folder.
//!
//! A scene names files (hair, meshes, plates, `{frame}` patterns) and may
//! generate hair, so a fuzzed scene could read anything on the machine or ask
//! for a billion strands. [`SceneSandbox`] keeps it to its folder: it writes a
//! few small files there (a segment file and two frames of it, a Mitsuba text
//! file that converts into the sandbox's own cache, an OBJ mesh, a plate), and
//! [`SceneSandbox::admits`] passes a scene on to the parser only when every
//! string in it is a plain file name (no `/`, `\`, `..` or `~`, so it can only
//! resolve inside the folder) and its sizes are small: at most
//! [`MAX_GENERATED_POINTS`] generated points per layer, [`MAX_FRAMES`] frames,
//! and a few layers, objects and lights. Those limits are the harness's, for
//! speed and containment: larger values are valid scenes, only slow ones.
//!
//! Text that is not valid TOML is passed on too: the TOML document is parsed
//! whole before any key is looked at, so it can open nothing.

use crate::ingest::format::{RadiusSpec, SegmentFileWriter, WriterOptions};
use crate::ingest::hairgen::HairParams;
use crate::scene;
use std::io;
use std::path::{Path, PathBuf};

/// Most points a fuzzed scene may generate in one hair layer.
pub const MAX_GENERATED_POINTS: u64 = 5_000;
/// Most frames a fuzzed scene's `[animation]` may span.
pub const MAX_FRAMES: i64 = 50;
/// Most `[[hair]]`, `[[object]]` and `[[light]]` tables a fuzzed scene may have.
pub const MAX_TABLES: usize = 4;

/// A folder a fuzzed scene is parsed in (see the module doc).
pub struct SceneSandbox {
    dir: PathBuf,
    cache: PathBuf,
    scene: PathBuf,
}

impl SceneSandbox {
    /// Makes `dir` (which should be a fresh temporary folder) a sandbox: writes
    /// the files the seed scenes name into it.
    pub fn new(dir: &Path) -> io::Result<SceneSandbox> {
        std::fs::create_dir_all(dir)?;
        let hsf = small_segment_file().map_err(io::Error::other)?;
        for name in ["hair.hsf", "hair.0001.hsf", "hair.0002.hsf"] {
            std::fs::write(dir.join(name), &hsf)?;
        }
        std::fs::write(dir.join("strands.txt"), "0 0 0 0.01\n0 1 0 0.01\n0 2 0.5 0.01\n\n1 0 0\n1 1 0.2\n")?;
        std::fs::write(
            dir.join("mesh.obj"),
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n",
        )?;
        std::fs::write(dir.join("plate.exr"), b"")?;
        Ok(SceneSandbox { dir: dir.to_path_buf(), cache: dir.join("cache"), scene: dir.join("scene.toml") })
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Parses `data` as a scene in the sandbox, when [`admits`](Self::admits)
    /// allows it, and builds its first and last frames; `true` if it parsed.
    pub fn run(&self, data: &[u8]) -> bool {
        let text = String::from_utf8_lossy(data);
        if !self.admits(&text) {
            return false;
        }
        let anim = match scene::parse_sequence_with(
            &text,
            &self.scene,
            &scene::LoadOptions { cache_dir: self.cache.clone(), ..Default::default() },
        ) {
            Ok(a) => a,
            Err(e) => {
                let _ = e.to_string();
                return false;
            }
        };
        for notice in anim.notices() {
            let _ = notice.to_string();
        }
        if let Some(range) = anim.frame_range() {
            for frame in [range.start, range.end] {
                let _ = anim.scene_at(frame).map_err(|e| e.to_string());
                let _ = anim.files_at(frame);
            }
        }
        true
    }

    /// Whether `text` stays inside the sandbox and small (see the module doc).
    pub fn admits(&self, text: &str) -> bool {
        let Ok(doc) = text.parse::<toml::Table>() else { return true };
        let value = toml::Value::Table(doc);
        if !strings_are_plain_names(&value) {
            return false;
        }
        let toml::Value::Table(doc) = value else { unreachable!("made a table above") };
        let count = |key: &str| doc.get(key).and_then(|v| v.as_array()).map_or(0, std::vec::Vec::len);
        if ["hair", "object", "light"].iter().any(|k| count(k) > MAX_TABLES) {
            return false;
        }
        if let Some(a) = doc.get("animation").and_then(|a| a.as_table()) {
            let frame = |k: &str| a.get(k).and_then(toml::Value::as_integer);
            if let (Some(start), Some(end)) = (frame("start"), frame("end"))
                && end.saturating_sub(start) > MAX_FRAMES
            {
                return false;
            }
        }
        let layers = doc.get("hair").and_then(|h| h.as_array()).map_or(&[][..], |a| a.as_slice());
        layers.iter().filter_map(|h| h.get("generate")?.as_table()).all(generates_little)
    }
}

/// Whether every string anywhere in `v` is a plain file name.
fn strings_are_plain_names(v: &toml::Value) -> bool {
    match v {
        toml::Value::String(s) => !(s.contains(['/', '\\', '\0']) || s.contains("..") || s.starts_with('~')),
        toml::Value::Array(a) => a.iter().all(strings_are_plain_names),
        toml::Value::Table(t) => t.values().all(strings_are_plain_names),
        _ => true,
    }
}

/// Whether a `generate` table asks for at most [`MAX_GENERATED_POINTS`]
/// points, merged over its preset as the scene parser merges it; a table the
/// parser will refuse (unknown preset, wrong types) is let through.
fn generates_little(table: &toml::Table) -> bool {
    let mut table = table.clone();
    let preset = match table.remove("preset") {
        None => "default".to_string(),
        Some(toml::Value::String(s)) => s,
        Some(_) => return true,
    };
    let Some(base) = HairParams::preset(&preset) else { return true };
    let Ok(mut merged) = toml::Table::try_from(&base) else { return true };
    merged.extend(table);
    match merged.try_into::<HairParams>() {
        Ok(params) => params.validate().is_err() || params.totals().1 <= MAX_GENERATED_POINTS,
        Err(_) => true,
    }
}

/// A two-strand segment file with radii and colours, in two chunks.
fn small_segment_file() -> Result<Vec<u8>, crate::ingest::format::FormatError> {
    let options = WriterOptions { chunk_points: 4, ..Default::default() };
    let mut w = SegmentFileWriter::in_memory("hair.hsf", options)?;
    let a = [glam::Vec3::ZERO, glam::Vec3::new(0.0, 0.1, 0.0), glam::Vec3::new(0.01, 0.2, 0.0)];
    let b = [glam::Vec3::new(0.05, 0.0, 0.0), glam::Vec3::new(0.05, 0.1, 0.02)];
    w.push_strand(&a, RadiusSpec::PerPoint(&[0.002, 0.0015, 0.001]), Some([0.3, 0.2, 0.1]))?;
    w.push_strand(&b, RadiusSpec::Constant(0.001), None)?;
    Ok(w.finish_to_memory()?.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sandbox_refuses_paths_out_of_it_and_large_scenes() {
        let dir = std::env::temp_dir().join(format!("hairblend-fuzz-sandbox-test-{}", std::process::id()));
        let sandbox = SceneSandbox::new(&dir).unwrap();
        let hair = |file: &str| format!("[[hair]]\nfile = \"{file}\"\n");
        assert!(sandbox.admits(&hair("hair.hsf")));
        assert!(sandbox.run(hair("hair.hsf").as_bytes()));
        assert!(sandbox.run(hair("strands.txt").as_bytes()), "converted into the sandbox's cache");
        assert!(dir.join("cache").read_dir().unwrap().next().is_some());
        for escape in ["/etc/passwd", "../hair.hsf", "..", "a\\\\b", "~/x", "cache/x.hsf"] {
            assert!(!sandbox.admits(&hair(escape)), "{escape}");
        }
        assert!(!sandbox.admits("[[object]]\ntype = \"mesh\"\nfile = \"/tmp/m.obj\"\n"));
        assert!(!sandbox.admits("plate = \"../p.exr\"\n"));
        assert!(!sandbox.admits("[[hair]]\ngenerate = { preset = \"default\" }\n"));
        assert!(sandbox.admits("[[hair]]\ngenerate = { preset = \"tiny\", strands = 20 }\n"));
        assert!(
            !sandbox.admits("[[hair]]\ngenerate = { preset = \"tiny\", strands = 20, points_per_strand = 4000 }\n")
        );
        assert!(!sandbox.admits("[animation]\nstart = 1\nend = 9999999\n"));
        assert!(!sandbox.admits(&"[[light]]\ntype = \"point\"\n".repeat(MAX_TABLES + 1)));
        assert!(sandbox.admits("not [toml"), "parsed whole before any file is named");
        assert!(!sandbox.run(b"not [toml"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
