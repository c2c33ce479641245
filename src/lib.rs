//! hairblend: a streaming, out-of-core renderer for explicit hair strands, after
//! LeBlanc, Turner and Thalmann, *Rendering Hair using Pixel Blending and Shadow
//! Buffers* (1991).
//!
//! The library is organised by pipeline stage, in data-flow order (see `README.md`
//! and `docs/design.md`): hair is converted into the segment file ([`mod@format`]) by the
//! importers ([`import`]) or generated ([`hairgen`]); a frame is rendered from a
//! [`scene`] by [`render::render`], which runs [`setup`], [`shadow`], [`plate`],
//! [`project`], [`sort`], [`blend`] and hands the result to [`output`].
//!
//! ```no_run
//! let scene = hairblend::scene::file::default_scene()?;
//! let (frame, stats) = hairblend::render::render_frame(&scene, &Default::default())?;
//! hairblend::image::sink::write_exr(&frame, "out.exr".as_ref(), Default::default(), &[])?;
//! println!("{} fragments in {:.2} s", stats.fragments, stats.seconds.total);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

// NaN-safe range checks are written `!(x >= lo && x <= hi)` on purpose: a NaN
// fails them, where the suggested `partial_cmp` rewrites would be easy to get wrong.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// `unsafe` is refused everywhere but in `files::mmap`, which allows it for its
// memory maps and their SIGBUS guard, each block with a `// SAFETY:` comment.
#![deny(unsafe_code)]

pub mod animation;
pub mod cancel;
pub mod camera;
pub mod console;
pub mod error;
pub mod files;
pub mod fuzz;
pub mod geom;
pub mod hash;
pub mod image;
pub mod ingest;
pub mod memory;
pub mod metrics;
pub mod reference;
pub mod render;
pub mod scene;
pub mod sequence;
pub mod shading;


pub use error::Place;
