//! Importers: hair formats people have, read strand by strand.
//!
//! Input: a file in one of the supported formats. Output: a stream of [`Strand`]s
//! handed to a sink (usually a [`crate::format::SegmentFileWriter`]). Text formats
//! are parsed as a stream, line by line, never loaded whole; binary formats are read
//! through a memory map. Every count read from a file is checked against the file's
//! length before anything is allocated from it.
//!
//! Errors name the file and the place (line or byte offset). Strands with fewer
//! than two points are dropped and counted, not fatal.

use crate::error::Place;
use crate::format::FormatError;
use glam::Vec3;
use std::path::{Path, PathBuf};

/// One strand as an importer produces it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Strand {
    pub points: Vec<Vec3>,
    /// A radius per point, when the format has one (HAIR thickness is halved).
    pub radii: Option<Vec<f32>>,
    /// A linear RGB colour, when the format has one.
    pub colour: Option<[f32; 3]>,
}

/// The supported input formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HairFormat {
    TressFxAscii,
    TressFx3,
    TressFx4,
    CyHair,
    Usc,
    Obj,
    Pbrt,
    Mitsuba,
}

/// What an import read.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ImportReport {
    pub strands: u64,
    pub points: u64,
    /// Strands with fewer than two points, skipped.
    pub dropped_strands: u64,
    pub bytes_read: u64,
}

/// An error reading a hair file.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{}: {place}: {what}", path.display())]
    Invalid { path: PathBuf, place: Place, what: String },
    #[error("{}: {place}: unsupported: {what}", path.display())]
    Unsupported { path: PathBuf, place: Place, what: String },
    #[error(transparent)]
    Output(#[from] FormatError),
}

impl ImportError {
    pub fn invalid(path: &Path, place: Place, what: impl Into<String>) -> ImportError {
        ImportError::Invalid { path: path.to_path_buf(), place, what: what.into() }
    }
    pub fn io(path: &Path, source: std::io::Error) -> ImportError {
        ImportError::Io { path: path.to_path_buf(), source }
    }
}
