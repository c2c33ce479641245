//! Where in an input a problem was found.
//!
//! Every error the crate reports about a file names the file and a [`Place`] in
//! it, so a user can open the file at that spot. Each boundary (segment file,
//! importers, scene, render) has its own error enum, split by cause as exrs does:
//! invalid data, unsupported feature, I/O.

use std::fmt;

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
