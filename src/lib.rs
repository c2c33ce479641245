//! hairblend: a streaming, out-of-core renderer for explicit hair strands, after
//! LeBlanc, Turner and Thalmann, *Rendering Hair using Pixel Blending and Shadow
//! Buffers* (1991).
//!
//! The library is organised by pipeline stage (see `README.md` and `DESIGN.md`):
//! hair is converted into the segment file ([`format`]) by the importers
//! ([`import`]) or generated ([`hairgen`]); a frame is rendered from a scene
//! ([`scene`]) by the stages in data-flow order.

pub mod convert;
pub mod error;
pub mod export;
pub mod format;
pub mod geom;
pub mod import;
pub mod info;
pub mod mmap;

pub use error::Place;
