//! Segment files for the real-data benchmark scenes, made from the repository's `data/`.
//!
//! Input: a scene file whose comments name a source, e.g.
//! `# hairbench-source: ../../data/usc/harolongo.data usc harolongo.hsf radius=0.004`
//! — `FROM FORMAT TO [radius=R]`, paths relative to the scene. `FORMAT` is any name
//! `hairconv convert --format` takes (`usc`, `hair`, `tressfx4`, `obj`, …) or `auto`
//! (detected from the contents and extension). `radius=R` gives every strand radius
//! R in the file's units (as `hairconv convert --force-radius R`), replacing the
//! file's radii (some files' thickness is a placeholder); without it strands keep
//! their file's radii and radius-less formats get hairconv's automatic radius.
//!
//! Output: the `.hsf` beside the scene, written once (skipped when it exists and is
//! newer than its source) by [`hairblend::ingest::convert`] — the importers `hairconv` uses —
//! through a temporary name, so a failed conversion leaves no file.
//!
//! Errors name the scene file and line (a bad source line) or the data file and
//! place (a bad source). Cost: one pass over the source.

use hairblend::ingest::convert::{self, ConvertRequest, ConvertSettings};
use hairblend::ingest::import::HairFormat;
use std::path::{Path, PathBuf};

/// One conversion a scene asks for.
#[derive(Clone, Debug, PartialEq)]
pub struct Source {
    pub from: PathBuf,
    /// `None`: detect the format.
    pub format: Option<HairFormat>,
    pub to: PathBuf,
    /// Every strand's radius, when given.
    pub radius: Option<f32>,
}

const TAG: &str = "# hairbench-source:";

/// The `# hairbench-source:` lines of a scene's text, paths resolved against `dir`.
pub fn sources(text: &str, dir: &Path) -> Result<Vec<Source>, String> {
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        if let Some(rest) = line.trim().strip_prefix(TAG) {
            out.push(source(rest, dir).map_err(|what| format!("line {}: hairbench-source: {what}", n + 1))?);
        }
    }
    Ok(out)
}

/// One source line after the tag.
fn source(rest: &str, dir: &Path) -> Result<Source, String> {
    let words: Vec<&str> = rest.split_whitespace().collect();
    let [from, format, to, options @ ..] = words.as_slice() else {
        return Err("expected `FROM FORMAT TO [radius=R]`".into());
    };
    let format = match *format {
        "auto" => None,
        name => Some(HairFormat::from_name(name).ok_or_else(|| {
            let names: Vec<&str> = HairFormat::ALL.iter().map(|f| f.name()).collect();
            format!("format `{name}`: expected auto or one of {}", names.join(", "))
        })?),
    };
    let mut radius = None;
    for w in options {
        match w.strip_prefix("radius=").map(str::parse::<f32>) {
            Some(Ok(r)) if r.is_finite() && r > 0.0 => radius = Some(r),
            _ => return Err(format!("`{w}`: expected radius=R with R > 0")),
        }
    }
    Ok(Source { from: dir.join(from), format, to: dir.join(to), radius })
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

/// The conversion `hairconv convert FROM -o TO [--format F] [--force-radius R]` does.
pub fn settings(s: &Source) -> Result<ConvertSettings, String> {
    let request = ConvertRequest {
        inputs: vec![s.from.clone()],
        output: s.to.clone(),
        format: s.format.map(|f| f.name().to_string()),
        force_radius: s.radius.map(|r| r.to_string()),
        ..Default::default()
    };
    ConvertSettings::from_request(&request).map_err(|e| e.to_string())
}

fn convert(s: &Source) -> Result<(), String> {
    convert::convert(&settings(s)?).map(|_| ()).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn source_lines_parse_and_bad_ones_name_the_line() {
        let src = sources("# hairbench-source: a.data usc a.hsf radius=0.5\n", Path::new("d")).unwrap();
        let want =
            Source { from: "d/a.data".into(), format: Some(HairFormat::Usc), to: "d/a.hsf".into(), radius: Some(0.5) };
        assert_eq!(src, [want]);
        let src = sources("x = 1\n  # hairbench-source: h.tfx auto h.hsf\n", Path::new(".")).unwrap();
        assert_eq!((src[0].format, src[0].radius), (None, None));
        assert_eq!(
            sources("# hairbench-source: a cyhair b\n", Path::new(".")).unwrap()[0].format,
            Some(HairFormat::CyHair)
        );
        let src =
            sources("# hairbench-source: h.usdc usd h.hsf\n# hairbench-source: c.abc alembic c.hsf\n", Path::new("."));
        let formats: Vec<_> = src.unwrap().iter().map(|s| s.format).collect();
        assert_eq!(formats, [Some(HairFormat::Usd), Some(HairFormat::Alembic)]);
        for (line, want) in [
            ("# hairbench-source: a.data fbx a.hsf", "fbx"),
            ("# hairbench-source: a.data usc", "expected `FROM"),
            ("# hairbench-source: a.data usc a.hsf radius=-1", "radius=-1"),
            ("# hairbench-source: a.data usc a.hsf thick", "thick"),
        ] {
            let e = sources(&format!("\n{line}\n"), Path::new(".")).unwrap_err();
            assert!(e.contains("line 2") && e.contains(want), "{e}");
        }
    }

    #[test]
    fn usd_and_alembic_sources_convert() {
        let dir = tempfile::tempdir().unwrap();
        let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("data");
        let scene = dir.path().join("s.toml");
        let text = format!(
            "# hairbench-source: {} auto u.hsf radius=0.01\n# hairbench-source: {} alembic a.hsf\n",
            data.join("usd/tinyusdz_hair-blender-2.83.usdc").display(),
            data.join("alembic/cortex_curves.abc").display()
        );
        std::fs::write(&scene, text).unwrap();
        assert_eq!(prepare(&scene).unwrap().len(), 2);
        let strands = |name: &str| {
            hairblend::ingest::format::SegmentFile::open(&dir.path().join(name)).unwrap().header().strand_count
        };
        assert_eq!((strands("u.hsf"), strands("a.hsf")), (10, 3));
    }

    #[test]
    fn the_radius_replaces_the_files_and_a_bad_source_names_its_place() {
        let dir = tempfile::tempdir().unwrap();
        let from = dir.path().join("h.txt");
        std::fs::write(&from, "0 0 0 0.25\n0 1 0 0.25\n\n0 0 1 0.5\nbad 1 1 0.5\n").unwrap();
        let to = dir.path().join("h.hsf");
        let s = Source { from: from.clone(), format: None, to: to.clone(), radius: Some(0.01) };
        let e = convert(&s).unwrap_err();
        assert!(e.contains("h.txt") && e.contains("line 5"), "{e}");
        assert!(!to.exists(), "no partial output");
        std::fs::write(&from, "0 0 0 0.25\n0 1 0 0.25\n").unwrap();
        convert(&s).unwrap();
        let h = hairblend::ingest::format::SegmentFile::open(&to).unwrap().header().clone();
        assert_eq!((h.strand_count, h.min_radius, h.max_radius), (1, 0.01, 0.01));
        let scene = dir.path().join("scene.toml");
        std::fs::write(&scene, "# hairbench-source: h.txt mitsuba h.hsf radius=0.01\n").unwrap();
        assert!(prepare(&scene).unwrap().is_empty(), "up to date: not converted again");
    }
}
