//! Where in an input a problem was found.
//!
//! Every error the crate reports about a file names the file and a [`Place`] in
//! it, so a user can open the file at that spot. Each boundary (segment file,
//! importers, scene, render) has its own error enum, split by cause as exrs does:
//! invalid data, unsupported feature, I/O. An I/O failure has one shape
//! everywhere: [`IoError`], the path it concerns (the output the user named, never
//! a temporary) and the system's error.

use std::fmt;
use std::path::{Path, PathBuf};

/// A position inside an input file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Place {
    /// The file as a whole (its length, its kind).
    Whole,
    /// A byte offset from the start of the file.
    Byte(u64),
    /// A 1-based line number of a text file.
    Line(u64),
    /// A chunk of a segment file, by index.
    Chunk(u32),
    /// A byte offset inside a chunk's payload.
    ChunkByte(u32, u64),
    /// An object of a scene file by its path (a USD prim, an Alembic object).
    Object(String),
}

impl fmt::Display for Place {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Place::Whole => write!(f, "file"),
            Place::Byte(b) => write!(f, "byte {b}"),
            Place::Line(l) => write!(f, "line {l}"),
            Place::Chunk(c) => write!(f, "chunk {c}"),
            Place::ChunkByte(c, b) => write!(f, "chunk {c}, payload byte {b}"),
            Place::Object(path) => write!(f, "{path}"),
        }
    }
}

/// A failed file-system operation on `path`: the one I/O shape every error enum
/// wraps (`#[error(transparent)] Io(#[from] IoError)`), so each says "which file,
/// and what the system said" the same way.
#[derive(Debug, thiserror::Error)]
#[error("{}: {source}", path.display())]
pub struct IoError {
    pub path: PathBuf,
    #[source]
    pub source: std::io::Error,
}

impl IoError {
    pub fn new(path: impl Into<PathBuf>, source: std::io::Error) -> IoError {
        IoError { path: path.into(), source }
    }

    /// The mapping `map_err` takes: `.map_err(IoError::at(path))?`.
    pub fn at(path: &Path) -> impl FnOnce(std::io::Error) -> IoError + '_ {
        move |source| IoError { path: path.to_path_buf(), source }
    }
}

/// A name that is none of a setting's choices (`--tone aces`).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown {what} '{given}' (one of {})", choices.join(", "))]
pub struct UnknownName {
    /// What was being named ("tone curve").
    pub what: &'static str,
    pub given: String,
    pub choices: &'static [&'static str],
}
