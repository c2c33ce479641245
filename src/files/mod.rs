//! The file system, in one place: read-only memory maps of inputs and their stamps
//! ([`mmap`], the crate's one `unsafe` module), checks of output paths before any
//! work ([`destination`]), every output written whole through a temporary
//! ([`atomic`]), and the temporaries of killed runs ([`litter`]).

pub mod atomic;
pub mod destination;
pub mod litter;
pub mod mmap;
