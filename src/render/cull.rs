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
//!
//! A cropped render (one part of a frame) classifies against the whole frame first
//! — what is visible anywhere fits the shadow buffers, so a part's shadows are the
//! whole frame's — and then [`restrict_to_span`] marks `OutsideRegion` the visible
//! chunks whose footprint on screen misses every tile of the part: exact too, their
//! records would all fall in other tiles.

use crate::geom::Bounds;
use crate::render::frustum::in_camera_view;
use crate::render::raster::{Projection, View};
use crate::render::setup::FrameSetup;
use crate::render::tiles::{TileSpan, Tiles};
use glam::Vec3;

/// What the camera needs of one chunk.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChunkState {
    Outside,
    Hidden,
    Visible,
    /// Visible in the frame, but not in the region a cropped render makes.
    OutsideRegion,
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
    /// Visible chunks outside a cropped render's region.
    pub outside_region: u64,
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
                    stats.outside_view += u64::from(state == ChunkState::Outside);
                    stats.hidden += u64::from(state == ChunkState::Hidden);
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

/// Marks `OutsideRegion` each visible chunk none of whose records can fall in a
/// tile of `span`: its [`screen_reach`] misses the span's pixels.
pub fn restrict_to_span(
    setup: &FrameSetup<'_>,
    states: &mut [Vec<ChunkState>],
    tiles: Tiles,
    span: TileSpan,
    stats: &mut CullStats,
) {
    let px = span.pixels(tiles.size);
    for (h, layer) in setup.hair.iter().zip(states.iter_mut()) {
        let chunks = h.layer.file.chunks();
        for ((b, st), entry) in h.chunk_bounds.iter().zip(layer.iter_mut()).zip(chunks) {
            if *st != ChunkState::Visible {
                continue;
            }
            let Some((lo, hi)) = screen_reach(&setup.view, b, entry.max_radius * h.radius_scale) else { continue };
            let misses = hi.x < px.x0 as f32 || hi.y < px.y0 as f32 || lo.x >= px.x1 as f32 || lo.y >= px.y1 as f32;
            if misses {
                *st = ChunkState::OutsideRegion;
                stats.outside_region += 1;
            }
        }
    }
}

/// The screen box a chunk's records can reach: its box's image, grown by the
/// widest footprint any of its segments can have (`f·r/z` at the box's nearest
/// depth, with `r` its largest radius `max_radius`) and a margin. `None` (it may
/// reach anywhere) for a box reaching behind the near plane or a light-like
/// projection.
fn screen_reach(view: &View, b: &Bounds, max_radius: f32) -> Option<(glam::Vec2, glam::Vec2)> {
    let Projection::Perspective { focal, .. } = view.projection else { return None };
    let corners = b.corners().map(|c| view.view_from_render.transform_point3(c));
    let nearest = corners.iter().map(|c| c.z).fold(f32::INFINITY, f32::min);
    if !(nearest >= view.near) {
        return None;
    }
    let (mut lo, mut hi) = (glam::Vec2::splat(f32::INFINITY), glam::Vec2::splat(f32::NEG_INFINITY));
    for c in corners {
        let s = view.to_screen(c).truncate();
        (lo, hi) = (lo.min(s), hi.max(s));
    }
    // The bin's reach (half-width + 0.5 px) and 2 px for rounding.
    let g = focal * max_radius / nearest + 2.5;
    g.is_finite().then(|| (lo - glam::Vec2::splat(g), hi + glam::Vec2::splat(g)))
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::frustum::chunk_reaches_view;
    use glam::{Mat4, Vec2};

    /// A 5×3 depth image in tiles of 2: its depths are the pixel indices, but for
    /// an empty pixel in the last tile.
    fn depths() -> TileDepths {
        let mut d: Vec<f32> = (0..15).map(|i| i as f32).collect();
        d[14] = f32::INFINITY;
        TileDepths::new(&d, Tiles::new(5, 3, 2).unwrap())
    }

    #[test]
    fn a_tiles_depth_is_its_farthest_pixel_and_infinite_where_one_is_empty() {
        assert_eq!(depths().max, [6.0, 8.0, 9.0, 11.0, 13.0, f32::INFINITY]);
    }

    #[test]
    fn the_depth_over_a_box_is_the_farthest_of_the_tiles_it_touches() {
        let d = depths();
        assert_eq!(d.max_over(0.0, 0.0, 1.0, 1.0), 6.0);
        assert_eq!(d.max_over(2.5, 0.0, 3.9, 1.0), 8.0);
        assert_eq!(d.max_over(2.0, 2.0, 3.0, 3.0), 13.0);
        assert_eq!(d.max_over(1.9, 1.9, 2.1, 2.1), 13.0, "four tiles meet there");
        assert_eq!(d.max_over(-10.0, -10.0, 1.0, 1.0), 6.0, "clamped to the image");
        assert_eq!(d.max_over(0.0, 0.0, 100.0, 100.0), f32::INFINITY);
    }

    /// A 100×100 camera at the origin looking down +z, 50 px per unit at depth 1.
    fn view() -> View {
        View {
            view_from_render: Mat4::IDENTITY,
            projection: Projection::Perspective { focal: 50.0, center: Vec2::new(50.0, 50.0) },
            width: 100,
            height: 100,
            near: 0.01,
        }
    }

    fn boxed(min: [f32; 3], max: [f32; 3]) -> Bounds {
        Bounds::new(Vec3::from(min), Vec3::from(max))
    }

    #[test]
    fn chunks_outside_the_frustum_or_behind_the_scene_are_not_needed() {
        let v = view();
        let ahead = boxed([-0.1, -0.1, 4.0], [0.1, 0.1, 5.0]);
        assert_eq!(chunk_state(&v, &ahead, None), ChunkState::Visible);
        assert_eq!(chunk_state(&v, &boxed([-0.1, -0.1, -3.0], [0.1, 0.1, -2.0]), None), ChunkState::Outside);
        assert_eq!(chunk_state(&v, &boxed([10.0, -0.1, 4.0], [11.0, 0.1, 5.0]), None), ChunkState::Outside);
        assert_eq!(chunk_state(&v, &boxed([-0.1, -9.0, 4.0], [0.1, -8.0, 5.0]), None), ChunkState::Outside);
        // At depth 5 the image ends at x = 5 and the 2 px guard band at 5.2.
        assert_eq!(chunk_state(&v, &boxed([5.1, -0.1, 5.0], [6.0, 0.1, 5.0]), None), ChunkState::Visible);
        assert_eq!(chunk_state(&v, &boxed([5.3, -0.1, 5.0], [6.0, 0.1, 5.0]), None), ChunkState::Outside);
        // A wall at depth 1 hides it, unless a tile it projects to is empty.
        let tiles = Tiles::new(100, 100, 10).unwrap();
        let mut wall = vec![1.0; 100 * 100];
        let hidden = TileDepths::new(&wall, tiles);
        assert_eq!(chunk_state(&v, &ahead, Some(&hidden)), ChunkState::Hidden);
        for y in 50..60 {
            wall[y * 100 + 50..y * 100 + 60].fill(f32::INFINITY);
        }
        assert_eq!(chunk_state(&v, &ahead, Some(&TileDepths::new(&wall, tiles))), ChunkState::Visible);
        // Reaching behind the near plane it cannot be judged by its projection.
        let through = boxed([-0.1, -0.1, -1.0], [0.1, 0.1, 5.0]);
        assert_eq!(chunk_state(&v, &through, Some(&hidden)), ChunkState::Visible);
    }

    #[test]
    fn a_chunk_reaches_a_light_view_only_in_its_image_and_in_front_of_its_receivers() {
        let v = view();
        let ahead = boxed([-0.1, -0.1, 4.0], [0.1, 0.1, 5.0]);
        assert!(chunk_reaches_view(&v, &ahead, 10.0));
        assert!(!chunk_reaches_view(&v, &ahead, 3.0), "wholly beyond the farthest receiver");
        assert!(!chunk_reaches_view(&v, &boxed([10.0, -0.1, 4.0], [11.0, 0.1, 5.0]), 10.0), "beside the image");
        assert!(!chunk_reaches_view(&v, &boxed([-0.1, -0.1, -3.0], [0.1, 0.1, -2.0]), 10.0), "behind the light");
        assert!(chunk_reaches_view(&v, &boxed([-0.1, -0.1, -1.0], [0.1, 0.1, 1.0]), 10.0), "through its near plane");
    }
}
