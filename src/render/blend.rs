//! The blend stage: one tile's records, in order, composited onto the plate.
//!
//! Input: a tile's records sorted back to front, the plate (colour and depth of the
//! hairless scene). Output: the tile's final premultiplied RGBA and the hair AOVs
//! (hair-only alpha, nearest hair depth). Each record's footprint coverage is its
//! alpha (clamped to 1); colour and depth are interpolated along the segment; a
//! fragment behind the plate's depth is discarded; the rest is composited with
//! *over*, `P = (1 − A)·P + A·H`, from `P0` = the plate.
//!
//! [`Compositing::Under`] walks the same records front to back with *under* and
//! stops per pixel once it is opaque; with threshold 1 it equals *over* up to
//! rounding. A tile is written by one worker into its own buffers, so tiles blend
//! in parallel without sharing anything mutable. Cost: O(pixels touched) per record.

use crate::image::Plate;
use crate::render::coverage::{PixelRect, segment_coverage};
use crate::render::record::Record;
use crate::render::settings::Compositing;
use glam::{Vec2, Vec3};

/// Depth written to the nearest-hair AOV where no hair is.
pub const NO_HAIR: f32 = f32::INFINITY;

/// A finished tile.
#[derive(Clone, Debug, PartialEq)]
pub struct TileImage {
    pub rect: PixelRect,
    pub rgba: Vec<[f32; 4]>,
    pub hair_alpha: Vec<f32>,
    pub hair_depth: Vec<f32>,
    /// Fragments composited (pixels × records that passed the depth test).
    pub fragments: u64,
    /// Records not even rasterized because the tile was already opaque.
    pub records_skipped: u64,
}

impl TileImage {
    fn from_plate(rect: PixelRect, plate: &Plate) -> TileImage {
        let (w, h) = ((rect.x1 - rect.x0) as usize, (rect.y1 - rect.y0) as usize);
        let mut rgba = Vec::with_capacity(w * h);
        for y in rect.y0..rect.y1 {
            let row = (y * plate.width) as usize;
            rgba.extend_from_slice(&plate.rgba[row + rect.x0 as usize..row + rect.x1 as usize]);
        }
        TileImage {
            rect,
            rgba,
            hair_alpha: vec![0.0; w * h],
            hair_depth: vec![NO_HAIR; w * h],
            fragments: 0,
            records_skipped: 0,
        }
    }

    pub fn width(&self) -> u32 {
        self.rect.x1 - self.rect.x0
    }
}

/// One fragment of one record in one pixel.
struct Fragment {
    index: usize,
    alpha: f32,
    colour: Vec3,
    /// The reciprocal of its camera depth (what is interpolated along the record).
    inv_depth: f32,
}

/// Visits the fragments of `r` inside `rect` that lie in front of the plate, whose
/// nearest depth in `rect` is `nearest_plate`. A record wholly in front of that
/// skips the per-fragment test and its division: every fragment would pass it.
fn fragments(r: &Record, rect: PixelRect, plate: &Plate, nearest_plate: f32, mut f: impl FnMut(Fragment)) {
    let w = rect.x1 - rect.x0;
    let d = r.drawn(Vec2::new(rect.x0 as f32, rect.y0 as f32));
    let (c0, c1) = (d.c0, d.c1);
    // An interpolated 1/z undershoots the smaller end's by a few ulp at most; the
    // margin keeps the shortcut exact.
    let farthest = (1.0 / d.inv_z0).max(1.0 / d.inv_z1);
    let in_front = farthest * (1.0 + 1e-5) < nearest_plate;
    segment_coverage(&d.footprint(), rect, |x, y, area, t| {
        let inv_depth = d.inv_z0 + (d.inv_z1 - d.inv_z0) * t;
        if !in_front && !(1.0 / inv_depth <= plate.depth[(y * plate.width + x) as usize]) {
            return;
        }
        let index = ((y - rect.y0) * w + (x - rect.x0)) as usize;
        f(Fragment { index, alpha: area.min(1.0), colour: c0.lerp(c1, t), inv_depth });
    });
}

/// The nearest plate depth in `rect`; −∞ where any is NaN, so that no record
/// takes [`fragments`]' shortcut past a test that would refuse it.
fn nearest_plate_depth(rect: PixelRect, plate: &Plate) -> f32 {
    let mut nearest = f32::INFINITY;
    for y in rect.y0..rect.y1 {
        let row = (y * plate.width) as usize;
        for &z in &plate.depth[row + rect.x0 as usize..row + rect.x1 as usize] {
            if z.is_nan() {
                return f32::NEG_INFINITY;
            }
            nearest = nearest.min(z);
        }
    }
    nearest
}

/// Blends one tile from a stream of its records in drawing order: back to front
/// for [`Compositing::Over`], front to back for [`Compositing::Under`] (the project
/// stage orders the keys to match). Memory is the tile's own buffers, whatever the
/// number of records.
pub struct TileBlender<'p> {
    tile: TileImage,
    plate: &'p Plate,
    nearest_plate: f32,
    mode: Compositing,
    /// Front-to-back accumulation (premultiplied colour and alpha) for *under*.
    under: Vec<[f32; 4]>,
    /// Per pixel, the largest 1/z of its fragments: the nearest hair's depth is its
    /// reciprocal (division rounds monotonically, so `1/max` is exactly `min` of
    /// the fragments' `1/z`), taken once per pixel in [`TileBlender::finish`]
    /// instead of once per fragment; 0 (→ +∞, [`NO_HAIR`]) where none is.
    hair_inv_depth: Vec<f32>,
    /// Pixels whose *under* accumulation reached opacity.
    opaque: usize,
    skip_opaque_tile: bool,
}

/// How a tile is blended: the compositing, and whether a tile that is opaque
/// everywhere (*under* only) skips its remaining records — exact, since every
/// fragment of an opaque pixel is ignored anyway.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BlendMode {
    pub compositing: Compositing,
    pub skip_opaque_tiles: bool,
}

impl<'p> TileBlender<'p> {
    pub fn new(rect: PixelRect, plate: &'p Plate, mode: BlendMode) -> TileBlender<'p> {
        let tile = TileImage::from_plate(rect, plate);
        let under = match mode.compositing {
            Compositing::Over => Vec::new(),
            Compositing::Under { .. } => vec![[0.0; 4]; tile.rgba.len()],
        };
        TileBlender {
            nearest_plate: nearest_plate_depth(rect, plate),
            hair_inv_depth: vec![0.0; tile.rgba.len()],
            tile,
            plate,
            mode: mode.compositing,
            under,
            opaque: 0,
            skip_opaque_tile: mode.skip_opaque_tiles,
        }
    }

    /// Composites one record.
    pub fn push(&mut self, r: &Record) {
        if self.skip_opaque_tile && !self.under.is_empty() && self.opaque == self.under.len() {
            self.tile.records_skipped += 1;
            return;
        }
        let rect = self.tile.rect;
        let tile = &mut self.tile;
        let (opaque, hair_inv_depth, nearest) = (&mut self.opaque, &mut self.hair_inv_depth, self.nearest_plate);
        match self.mode {
            Compositing::Over => fragments(r, rect, self.plate, nearest, |f| {
                let (a, p) = (f.alpha, &mut tile.rgba[f.index]);
                let k = 1.0 - a;
                *p = [k * p[0] + a * f.colour.x, k * p[1] + a * f.colour.y, k * p[2] + a * f.colour.z, k * p[3] + a];
                tile.hair_alpha[f.index] = k * tile.hair_alpha[f.index] + a;
                hair_inv_depth[f.index] = hair_inv_depth[f.index].max(f.inv_depth);
                tile.fragments += 1;
            }),
            Compositing::Under { opaque_at } => {
                let acc = &mut self.under;
                fragments(r, rect, self.plate, nearest, |f| {
                    let p = &mut acc[f.index];
                    if p[3] >= opaque_at {
                        return;
                    }
                    let k = (1.0 - p[3]) * f.alpha;
                    *p = [p[0] + k * f.colour.x, p[1] + k * f.colour.y, p[2] + k * f.colour.z, p[3] + k];
                    hair_inv_depth[f.index] = hair_inv_depth[f.index].max(f.inv_depth);
                    tile.fragments += 1;
                    *opaque += usize::from(p[3] >= opaque_at);
                });
            }
        }
    }

    /// The finished tile.
    pub fn finish(mut self) -> TileImage {
        for (depth, inv) in self.tile.hair_depth.iter_mut().zip(&self.hair_inv_depth) {
            *depth = 1.0 / inv;
        }
        if let Compositing::Under { .. } = self.mode {
            for (i, a) in self.under.iter().enumerate() {
                let k = 1.0 - a[3];
                let p = &mut self.tile.rgba[i];
                *p = [a[0] + k * p[0], a[1] + k * p[1], a[2] + k * p[2], a[3] + k * p[3]];
                self.tile.hair_alpha[i] = a[3];
            }
        }
        self.tile
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::record::Drawn;

    const PLATE: [f32; 4] = [0.2, 0.4, 0.6, 1.0];
    const ALL: PixelRect = PixelRect { x0: 0, y0: 0, x1: 4, y1: 3 };

    /// A record along line `y` across the whole 4×3 tile, of half-width `h`, at `depth`.
    fn record(y: f32, h: f32, depth: f32, colour: [f32; 3]) -> Record {
        let colour = Vec3::from(colour);
        let drawn = Drawn {
            p0: Vec2::new(-8.0, y),
            p1: Vec2::new(12.0, y),
            inv_z0: 1.0 / depth,
            inv_z1: 1.0 / depth,
            h0: h,
            h1: h,
            c0: colour,
            c1: colour,
            first: false,
        };
        Record::new(0, Vec2::ZERO, &drawn, true)
    }

    fn blend(plate: &Plate, compositing: Compositing, skip: bool, records: &[Record]) -> TileImage {
        let mut b = TileBlender::new(ALL, plate, BlendMode { compositing, skip_opaque_tiles: skip });
        for r in records {
            b.push(r);
        }
        b.finish()
    }

    fn close(a: [f32; 4], b: [f32; 4]) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6)
    }

    // Half a pixel wide (alpha 0.5 in each pixel of line 1), red, at depth 2; a
    // quarter pixel wide (alpha 0.25), blue, at depth 1.
    fn far() -> Record {
        record(1.5, 0.25, 2.0, [1.0, 0.0, 0.0])
    }
    fn near() -> Record {
        record(1.5, 0.125, 1.0, [0.0, 0.0, 1.0])
    }

    #[test]
    fn over_composites_back_to_front_onto_the_plate() {
        let plate = Plate::uniform(4, 3, PLATE);
        let tile = blend(&plate, Compositing::Over, true, &[far(), near()]);
        // (1 − 0.5)·plate + 0.5·red, then (1 − 0.25)·that + 0.25·blue.
        let want = [0.45, 0.15, 0.475, 1.0];
        for x in 0..4 {
            let i = 4 + x;
            assert!(close(tile.rgba[i], want), "pixel ({x}, 1): {:?}", tile.rgba[i]);
            assert!((tile.hair_alpha[i] - 0.625).abs() < 1e-6, "{}", tile.hair_alpha[i]);
            assert_eq!(tile.hair_depth[i], 1.0, "the nearest hair");
        }
        for i in (0..4).chain(8..12) {
            assert_eq!((tile.rgba[i], tile.hair_alpha[i], tile.hair_depth[i]), (PLATE, 0.0, NO_HAIR));
        }
        assert_eq!((tile.fragments, tile.records_skipped), (8, 0));
    }

    #[test]
    fn under_front_to_back_equals_over_back_to_front() {
        let plate = Plate::uniform(4, 3, PLATE);
        let over = blend(&plate, Compositing::Over, true, &[far(), near()]);
        let under = blend(&plate, Compositing::Under { opaque_at: 1.0 }, true, &[near(), far()]);
        assert!(over.rgba.iter().zip(&under.rgba).all(|(a, b)| close(*a, *b)), "{:?} vs {:?}", over.rgba, under.rgba);
        assert!(over.hair_alpha.iter().zip(&under.hair_alpha).all(|(a, b)| (a - b).abs() < 1e-6));
        assert_eq!((over.hair_depth, over.fragments), (under.hair_depth, under.fragments));
    }

    #[test]
    fn hair_behind_the_plate_is_discarded_and_hair_at_its_depth_is_kept() {
        let mut plate = Plate::uniform(4, 3, PLATE);
        plate.depth.fill(1.5);
        let tile = blend(&plate, Compositing::Over, true, &[far(), near()]);
        assert!(close(tile.rgba[5], [0.15, 0.3, 0.7, 1.0]), "only the near record: {:?}", tile.rgba[5]);
        assert!((tile.hair_alpha[5] - 0.25).abs() < 1e-6 && tile.fragments == 4, "{}", tile.hair_alpha[5]);
        plate.depth.fill(1.0);
        assert_eq!(
            blend(&plate, Compositing::Over, true, &[near()]).fragments,
            4,
            "at the plate's depth is not behind it"
        );
    }

    #[test]
    fn an_opaque_tile_skips_its_remaining_records_only_under_under_with_the_skip_on() {
        let plate = Plate::uniform(4, 3, PLATE);
        // Ten pixels wide: every pixel of the tile covered whole.
        let wall = record(1.5, 5.0, 1.0, [0.5, 0.5, 0.5]);
        let under = Compositing::Under { opaque_at: 1.0 };
        let skipped = blend(&plate, under, true, &[wall, far(), near()]);
        assert_eq!((skipped.records_skipped, skipped.fragments), (2, 12));
        assert!(skipped.rgba.iter().all(|p| close(*p, [0.5, 0.5, 0.5, 1.0])), "{:?}", skipped.rgba);
        let kept = blend(&plate, under, false, &[wall, far(), near()]);
        assert_eq!((kept.records_skipped, kept.fragments), (0, 12), "opaque pixels take no fragment either way");
        assert_eq!(kept.rgba, skipped.rgba);
        assert_eq!(blend(&plate, Compositing::Over, true, &[wall, far()]).records_skipped, 0, "over never skips");
    }

    #[test]
    fn a_tile_starts_as_its_part_of_the_plate() {
        let mut plate = Plate::uniform(6, 4, PLATE);
        for (i, p) in plate.rgba.iter_mut().enumerate() {
            *p = [i as f32, 0.0, 0.0, 1.0];
        }
        let rect = PixelRect { x0: 2, y0: 1, x1: 5, y1: 3 };
        for compositing in [Compositing::Over, Compositing::Under { opaque_at: 1.0 }] {
            let tile = TileBlender::new(rect, &plate, BlendMode { compositing, skip_opaque_tiles: true }).finish();
            let red: Vec<f32> = tile.rgba.iter().map(|p| p[0]).collect();
            assert_eq!(red, [8.0, 9.0, 10.0, 14.0, 15.0, 16.0], "{compositing:?}");
            assert_eq!((tile.width(), tile.hair_alpha, tile.hair_depth), (3, vec![0.0; 6], vec![NO_HAIR; 6]));
        }
    }

    #[test]
    fn the_plate_hides_what_lies_behind_it_and_nothing_in_front() {
        // The left two columns of line 1 are a surface at depth 1.5, the rest far.
        let mut plate = Plate::uniform(4, 3, PLATE);
        for x in 0..2 {
            plate.depth[4 + x] = 1.5;
        }
        // At depth 2 the record is behind the near surface there: tested per fragment.
        let behind = blend(&plate, Compositing::Over, true, &[far()]);
        assert_eq!(behind.fragments, 2);
        let alpha: Vec<bool> = behind.hair_alpha[4..8].iter().map(|a| (a - 0.5).abs() < 1e-6).collect();
        assert_eq!(alpha, [false, false, true, true], "{:?}", behind.hair_alpha);
        assert_eq!(behind.hair_depth[4..8], [NO_HAIR, NO_HAIR, 2.0, 2.0]);
        // At depth 1 it is in front of the whole tile: every fragment, untested.
        let front = blend(&plate, Compositing::Over, true, &[near()]);
        assert_eq!((front.fragments, front.hair_depth[4..8].to_vec()), (4, vec![1.0; 4]));
        // A NaN in the plate refuses the shortcut (the per-fragment test refuses NaN).
        plate.depth[4] = f32::NAN;
        assert_eq!(blend(&plate, Compositing::Over, true, &[near()]).fragments, 3);
    }
}
