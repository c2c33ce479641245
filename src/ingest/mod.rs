//! Hair in and out: the segment file ([`format`](mod@format)) and everything that writes or
//! reads it — the importers of other hair formats ([`import`]), the converter that
//! drives them ([`convert`]), procedural hair ([`hairgen`]), the exporters
//! ([`export`]), the inspector ([`info`]) — and the OBJ meshes a scene places
//! beside the hair ([`mesh`]).
//!
//! Imports flow one way: `import`, `hairgen` and `export` use `format`; `convert`
//! uses `import` and `format`; nothing here knows about scenes or rendering.

pub mod convert;
pub mod export;
pub mod format;
pub mod hairgen;
pub mod import;
pub mod info;
pub mod mesh;
