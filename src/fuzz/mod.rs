//! Fuzz harnesses: one entry point per input parser, shared by the `cargo fuzz`
//! targets in `fuzz/` and the seeded in-tree fuzz test (`tests/it/mutation.rs`).
//!
//! The rule they check is the project's: no input makes a parser panic, abort,
//! hang or allocate memory sized by a number it did not check — every input is
//! read or refused with an error naming the file and the place. A [`Target`]
//! runs one input through one parser and everything downstream of it that a
//! render would run (an import goes on into the segment file writer and back
//! through the reader's checks), and says whether the input was accepted. A
//! panic is the finding: the harness never catches one.
//!
//! Targets: every importer format (`import_*`), the segment file reader
//! ([`segment`]: as given, and again with its checksums made to match so the
//! structure checks behind them are reached), the scene parser ([`scene`], in a
//! sandbox folder it cannot read out of) and the OBJ mesh reader. [`seeds`]
//! builds each target's starting inputs from the repository's `data/`;
//! [`mutate`] is the deterministic mutator of the in-tree fuzz test, for
//! machines without `cargo fuzz` (libFuzzer does its own mutation).

pub mod mutate;
pub mod scene;
pub mod seeds;
pub mod segment;

use crate::ingest::format::{RadiusSpec, SegmentFile, SegmentFileWriter, WriterOptions};
use crate::ingest::import::{self, HairFormat, ImportError, Strand};
use crate::ingest::mesh::Mesh;
use std::path::Path;

pub use mutate::{Campaign, Mutator, campaign};
pub use scene::SceneSandbox;

/// One parser under test.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Target {
    /// An importer, from memory ([`import::import_bytes`]) into the segment writer.
    Import(HairFormat),
    /// [`SegmentFile::from_bytes`], `verify` and every chunk's accessors.
    SegmentFile,
    /// [`crate::scene::parse_sequence_with`] in a [`SceneSandbox`].
    Scene,
    /// [`Mesh::read_obj`].
    MeshObj,
}

impl Target {
    /// Every target, importers first, in the order of [`HairFormat::ALL`].
    pub const ALL: [Target; 13] = [
        Target::Import(HairFormat::TressFxAscii),
        Target::Import(HairFormat::TressFx3),
        Target::Import(HairFormat::TressFx4),
        Target::Import(HairFormat::CyHair),
        Target::Import(HairFormat::Usc),
        Target::Import(HairFormat::Obj),
        Target::Import(HairFormat::Pbrt),
        Target::Import(HairFormat::Mitsuba),
        Target::Import(HairFormat::Usd),
        Target::Import(HairFormat::Alembic),
        Target::SegmentFile,
        Target::Scene,
        Target::MeshObj,
    ];

    /// The name of the `cargo fuzz` target (and of its corpus folder).
    pub fn name(self) -> &'static str {
        match self {
            Target::Import(HairFormat::TressFxAscii) => "import_tressfx_ascii",
            Target::Import(HairFormat::TressFx3) => "import_tressfx3",
            Target::Import(HairFormat::TressFx4) => "import_tressfx4",
            Target::Import(HairFormat::CyHair) => "import_hair",
            Target::Import(HairFormat::Usc) => "import_usc",
            Target::Import(HairFormat::Obj) => "import_obj",
            Target::Import(HairFormat::Pbrt) => "import_pbrt",
            Target::Import(HairFormat::Mitsuba) => "import_mitsuba",
            Target::Import(HairFormat::Usd) => "import_usd",
            Target::Import(HairFormat::Alembic) => "import_alembic",
            Target::SegmentFile => "segment_file",
            Target::Scene => "scene",
            Target::MeshObj => "mesh_obj",
        }
    }

    /// The target called `name`.
    pub fn from_name(name: &str) -> Option<Target> {
        Target::ALL.into_iter().find(|t| t.name() == name)
    }

    /// Runs `data` through this target; `true` if it was accepted. The scene
    /// target needs a sandbox folder: use [`SceneSandbox::run`] for it (here it
    /// is refused, `false`).
    pub fn run(self, data: &[u8]) -> bool {
        match self {
            Target::Import(format) => import(format, data),
            Target::SegmentFile => segment::run(data),
            Target::MeshObj => mesh_obj(data),
            Target::Scene => false,
        }
    }
}

/// Imports `data` as `format` into an in-memory segment file (small chunks, so
/// several are written), then reads that file back through every check.
pub fn import(format: HairFormat, data: &[u8]) -> bool {
    let name = Path::new("fuzz").with_extension(format.name());
    // Formatting the error runs its Display code, which names file and place.
    import_into_segment_file(&name, format, data).map_err(|e| e.to_string()).is_ok()
}

/// [`import`]'s work, with the strands written: `Ok` or `Err`, never a panic
/// (the mutation tests' check too). `name` names the input in errors.
pub fn import_into_segment_file(name: &Path, format: HairFormat, data: &[u8]) -> Result<u64, ImportError> {
    let options = WriterOptions { chunk_points: 64, ..Default::default() };
    let mut writer = SegmentFileWriter::in_memory("fuzz.hsf", options)?;
    let report = import::import_bytes(name, data, format, &mut |s: &Strand| {
        let radius = match &s.radii {
            Some(r) => RadiusSpec::PerPoint(r),
            None => RadiusSpec::Constant(0.01),
        };
        writer.push_strand(&s.points, radius, s.colour)?;
        Ok(())
    })?;
    let (bytes, _) = writer.finish_to_memory()?;
    SegmentFile::from_bytes(bytes, "fuzz.hsf")?.verify()?;
    Ok(report.strands)
}

/// Reads `data` as an OBJ mesh.
pub fn mesh_obj(data: &[u8]) -> bool {
    let mut input = data;
    Mesh::read_obj(Path::new("fuzz.obj"), &mut input).map_err(|e| e.to_string()).is_ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn target_names_round_trip_and_are_unique() {
        for t in Target::ALL {
            assert_eq!(Target::from_name(t.name()), Some(t));
        }
        let mut names: Vec<_> = Target::ALL.iter().map(|t| t.name()).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), Target::ALL.len());
        for f in HairFormat::ALL {
            assert!(Target::ALL.contains(&Target::Import(f)), "{f:?} has no target");
        }
    }
}
