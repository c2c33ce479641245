//! hairblend: a streaming, out-of-core renderer for explicit hair strands, after
//! LeBlanc, Turner and Thalmann, *Rendering Hair using Pixel Blending and Shadow
//! Buffers* (1991).
//!
//! The library is organised by pipeline stage, in data-flow order (see
//! `docs/design.md`, whose module graph is checked to have no import cycle): hair is
//! converted into the segment file by [`ingest`] (importers of other formats, the
//! converter, procedural hair, exporters); a [`scene`] file places it with lights,
//! objects and a camera; a frame is rendered by [`render::render`], which runs the
//! stages of `src/render/` and streams finished rows into a sink of [`image::sink`];
//! [`sequence`] renders frame ranges with resume and logs; [`reference`](mod@reference) ray-traces
//! the same scene for error figures, which [`metrics`] computes.
//!
//! The API, in brief:
//! - [`scene::load`], [`scene::load_sequence`], [`scene::LoadOptions`] — scene files;
//! - [`render::render`] (scene, [`RenderSettings`], an optional [`render::FrameCache`],
//!   a sink, a [`CancelToken`]) — the one way into the pipeline, with
//!   [`render::render_frame`] for a [`Frame`] in memory;
//! - [`image::sink`] — the EXR and PNG streams, their tee, the whole-frame writers;
//! - [`ingest::convert`], [`ingest::hairgen`], [`ingest::export`],
//!   [`ingest::format::SegmentFile`] — hair in and out;
//! - [`sequence::run`] — a frame range as `hairblend render` runs it;
//! - every error is an enum by cause ([`error::IoError`] the one I/O shape).
//!
//! Modules marked hidden (the stages, file-system helpers, fuzz targets) are public
//! for the benches, tests and tools of this repository, not as API.
//!
//! ```no_run
//! let scene = hairblend::scene::file::default_scene()?;
//! let (frame, stats) = hairblend::render::render_frame(&scene, &Default::default())?;
//! hairblend::image::sink::write_exr(&frame, "out.exr".as_ref(), Default::default(), &[])?;
//! println!("{} fragments in {:.2} s", stats.fragments, stats.seconds.total);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! A sequence streamed frame by frame, reusing shadow buffers while lights and
//! geometry hold still, and cancellable from another thread:
//!
//! ```no_run
//! use hairblend::image::sink::ExrStream;
//! let shot = hairblend::scene::load_sequence("shot.toml".as_ref())?;
//! let mut cache = hairblend::render::FrameCache::new(true);
//! let cancel = hairblend::CancelToken::new();
//! for frame in shot.frame_range().unwrap().frames() {
//!     let scene = shot.scene_at(frame)?;
//!     let path = format!("out/{frame:04}.exr");
//!     let mut exr = ExrStream::create(path.as_ref(), Default::default(), &[]);
//!     let stats = hairblend::render::render(&scene, &Default::default(), Some(&mut cache), &mut exr, &cancel)?;
//!     println!("frame {frame}: {} shadow buffers reused", stats.shadow_maps_reused);
//! }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

// The lint set is Cargo.toml's `[lints]` table.
// `unsafe` is refused everywhere but in `files::mmap`, which allows it for its
// memory maps and their SIGBUS guard, each block with a `// SAFETY:` comment.
#![deny(unsafe_code)]

pub mod animation;
pub mod camera;
pub mod cancel;
#[doc(hidden)]
pub mod console;
pub mod error;
#[doc(hidden)]
pub mod files;
#[doc(hidden)]
pub mod fuzz;
#[doc(hidden)]
pub mod geom;
#[doc(hidden)]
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

pub use cancel::CancelToken;
pub use error::{IoError, Place};
pub use image::{Frame, Plate};
pub use render::{RenderError, RenderSettings, RenderStats};
pub use scene::{AnimatedScene, LoadOptions, Scene, SceneError};
