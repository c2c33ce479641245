//! The cull stage: which chunks of hair a frame needs at all.
//!
//! Input: the [`FrameSetup`] (chunk boxes in render space, grown by their largest
//! radius) and, when the scene has objects, the farthest scene depth of every tile
//! from a depth-only pass of the camera. Output: per chunk, whether it is outside
//! the camera frustum, hidden behind the scene (its nearest point is farther than
//! the farthest scene depth of every tile its box projects to), or visible; and the
//! box of what is visible, to which the shadow buffers are fitted.
//!
//! Both tests are exact: an outside chunk's segments would all be culled as off
//! screen, a hidden chunk's fragments would all fail the depth test. So a chunk the
//! camera does not need is never read, decoded or shaded by the project stage (the
//! shadow pass decides separately, per light view, with [`crate::render::frustum::chunk_reaches_view`]).
//! Cost: eight corner transforms per chunk and a max over the tiles it covers.

use crate::geom::Bounds;
use crate::render::tiles::Tiles;
use crate::render::raster::{Projection, View};
use crate::render::frustum::in_camera_view;
use crate::render::setup::FrameSetup;
use glam::Vec3;

/// What the camera needs of one chunk.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChunkState {
    Outside,
    Hidden,
    Visible,
}

/// The farthest scene depth in each tile (`INFINITY` where any pixel is empty).
#[derive(Clone, Debug, PartialEq)]
pub struct TileDepths {
    pub tiles: Tiles,
    pub max: Vec<f32>,
}

impl TileDepths {
    pub fn new(depth: &[f32], tiles: Tiles) -> TileDepths {
        let mut max = vec![0.0f32; tiles.count() as usize];
        for (t, m) in max.iter_mut().enumerate() {
            let r = tiles.rect(t as u32);
            for y in r.y0..r.y1 {
                let row = (y * tiles.width) as usize;
                for &d in &depth[row + r.x0 as usize..row + r.x1 as usize] {
                    *m = m.max(d);
                }
            }
        }
        TileDepths { tiles, max }
    }

    /// The farthest scene depth over the tiles touching pixels `[x0, x1] × [y0, y1]`.
    pub fn max_over(&self, x0: f32, y0: f32, x1: f32, y1: f32) -> f32 {
        let t = &self.tiles;
        let s = t.size as f32;
        let cx0 = (x0.max(0.0) / s) as u32;
        let cy0 = (y0.max(0.0) / s) as u32;
        let cx1 = ((x1.max(0.0) / s) as u32).min(t.columns - 1);
        let cy1 = ((y1.max(0.0) / s) as u32).min(t.rows - 1);
        let mut m = 0.0f32;
        for ty in cy0..=cy1 {
            for tx in cx0..=cx1 {
                m = m.max(self.max[(ty * t.columns + tx) as usize]);
            }
        }
        m
    }
}

/// Counts of the cull stage.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct CullStats {
    pub chunks: u64,
    pub outside_view: u64,
    pub hidden: u64,
}

/// Classifies every chunk of every layer.
pub fn classify(setup: &FrameSetup<'_>, depths: Option<&TileDepths>, stats: &mut CullStats) -> Vec<Vec<ChunkState>> {
    let view = &setup.view;
    setup
        .hair
        .iter()
        .map(|h| {
            h.chunk_bounds
                .iter()
                .map(|b| {
                    let state = chunk_state(view, b, depths);
                    stats.chunks += 1;
                    stats.outside_view += (state == ChunkState::Outside) as u64;
                    stats.hidden += (state == ChunkState::Hidden) as u64;
                    state
                })
                .collect()
        })
        .collect()
}

/// Whether the camera may see each object (its box is neither outside the frustum
/// nor behind the scene everywhere it projects; an object never hides itself,
/// since its own depth is part of the tile bounds).
/// A plane is judged by its part inside the frustum (its whole box usually reaches
/// behind the camera, which would make it visible by default).
pub fn visible_objects(setup: &FrameSetup<'_>, depths: Option<&TileDepths>) -> Vec<bool> {
    setup
        .objects
        .iter()
        .map(|o| {
            let b = if o.is_plane { in_camera_view(setup, o) } else { o.bounds };
            !b.is_empty() && chunk_state(&setup.view, &b, depths) == ChunkState::Visible
        })
        .collect()
}

/// The box of the visible chunks.
pub fn visible_bounds(setup: &FrameSetup<'_>, states: &[Vec<ChunkState>]) -> Bounds {
    let mut out = Bounds::EMPTY;
    for (h, s) in setup.hair.iter().zip(states) {
        for (b, st) in h.chunk_bounds.iter().zip(s) {
            if *st == ChunkState::Visible {
                out = out.union(b);
            }
        }
    }
    out
}

fn chunk_state(view: &View, b: &Bounds, depths: Option<&TileDepths>) -> ChunkState {
    let Projection::Perspective { focal, .. } = view.projection else { return ChunkState::Visible };
    let corners = b.corners().map(|c| view.view_from_render.transform_point3(c));
    // Two pixels of guard band: a segment's footprint is clipped 2 px outside the image.
    let tx = (view.width as f32 * 0.5 + 2.0) / focal;
    let ty = (view.height as f32 * 0.5 + 2.0) / focal;
    let outside = |f: &dyn Fn(Vec3) -> bool| corners.iter().all(|&c| f(c));
    if outside(&|c| c.z < view.near)
        || outside(&|c| c.x > c.z * tx)
        || outside(&|c| -c.x > c.z * tx)
        || outside(&|c| c.y > c.z * ty)
        || outside(&|c| -c.y > c.z * ty)
    {
        return ChunkState::Outside;
    }
    let Some(depths) = depths else { return ChunkState::Visible };
    if corners.iter().any(|c| c.z < view.near) {
        return ChunkState::Visible;
    }
    let (mut lo, mut hi) = (glam::Vec2::splat(f32::INFINITY), glam::Vec2::splat(f32::NEG_INFINITY));
    let mut nearest = f32::INFINITY;
    for c in corners {
        let s = view.to_screen(c);
        lo = lo.min(s.truncate());
        hi = hi.max(s.truncate());
        nearest = nearest.min(c.z);
    }
    if nearest > depths.max_over(lo.x - 2.0, lo.y - 2.0, hi.x + 2.0, hi.y + 2.0) {
        ChunkState::Hidden
    } else {
        ChunkState::Visible
    }
}

