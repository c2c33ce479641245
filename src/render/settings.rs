//! How to render: everything that is not the scene ([`RenderSettings`]), with the
//! two choices several stages read — how records are composited ([`Compositing`])
//! and which exact skips are on ([`Skips`]).
//!
//! A shared home: the stages, the frame's memory plan and the fingerprint of a
//! frame's inputs read these types, so they live below all of them rather than in
//! the stage that reads them first. Plain data; validated where a render starts.

use crate::image::region::Crop;
use std::path::PathBuf;

/// How records are composited.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Compositing {
    /// Back to front with *over* (the paper).
    Over,
    /// Front to back with *under*, skipping a pixel once its alpha reaches `opaque_at`.
    Under { opaque_at: f32 },
}

/// Which exact skips are on (all by default; `hairblend render --no-skip` turns
/// them off, and the image stays bit-identical).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Skips {
    /// Chunks outside the camera frustum or hidden behind the scene are not read.
    pub chunks: bool,
    /// Per light, chunks that cannot write a texel any receiver looks at are not drawn.
    pub shadow_casters: bool,
    /// Records wholly behind the scene's farthest depth in their tile are dropped.
    pub behind_scene: bool,
    /// With *under*, a tile whose pixels are all opaque skips its remaining records.
    pub opaque_tiles: bool,
}

impl Skips {
    pub const ALL: Skips = Skips { chunks: true, shadow_casters: true, behind_scene: true, opaque_tiles: true };
    pub const NONE: Skips = Skips { chunks: false, shadow_casters: false, behind_scene: false, opaque_tiles: false };
}

impl Default for Skips {
    fn default() -> Self {
        Skips::ALL
    }
}

/// How to render (everything that is not the scene).
#[derive(Clone, Debug, PartialEq)]
pub struct RenderSettings {
    /// Worker threads; `None` uses every core.
    pub threads: Option<usize>,
    /// Side of a square tile in pixels.
    pub tile_size: u32,
    pub compositing: Compositing,
    /// Composite onto this EXR instead of rendering the scene's objects.
    pub plate: Option<PathBuf>,
    /// Write each light's composite shadow buffer into this folder.
    pub shadow_maps: Option<PathBuf>,
    /// Bytes for everything that grows with the hair (see [`MemoryBudget`](crate::memory::MemoryBudget)).
    pub mem_budget: u64,
    /// Where sort spills go (default: the system temporary folder).
    pub tmp_dir: Option<PathBuf>,
    /// The most bytes the sort may have spilled at once (per band, [`crate::render::bands`]).
    pub spill_limit: Option<u64>,
    /// The exact skips (all on by default).
    pub skips: Skips,
    /// Level of detail: keep about this many layers of hair coverage per pixel.
    pub lod: Option<f32>,
    /// Verify each hair chunk's CRC-32 the first time the process reads it (see
    /// [`crate::ingest::format::SegmentFile::chunk_checked`]); a mismatch fails the render
    /// before anything is written. Off for files checked elsewhere.
    pub verify_checksums: bool,
    /// Render only this part of the frame (`None`: all of it); its pixels are
    /// bit-identical to the same pixels of the whole frame.
    pub crop: Option<Crop>,
    /// This render is a sub-frame of a motion-blurred frame, whose sums of the
    /// sub-frames stay alive beside it (counted in its memory plan).
    pub blur_sub_frame: bool,
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            threads: None,
            tile_size: 32,
            compositing: Compositing::Over,
            plate: None,
            shadow_maps: None,
            mem_budget: crate::memory::default_budget(),
            tmp_dir: None,
            spill_limit: None,
            skips: Skips::ALL,
            lod: None,
            verify_checksums: true,
            crop: None,
            blur_sub_frame: false,
        }
    }
}
