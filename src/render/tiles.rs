//! The tile grid of an image: the unit of binning, sorting and blending.
//!
//! Input: the image size and the tile side. Output: tile indices in row-major
//! order and the pixel rectangle of each. Invariant: every index fits the 32 bits
//! the sort key gives it ([`crate::render::record::sort_key`]), so a grid of more
//! than `u32::MAX` tiles is refused when it is made, not wrapped. Cost: O(1).
//!
//! A cropped render (one machine's part of a frame) keeps the whole frame's grid
//! and works on the [`TileSpan`] of tiles that meet its region, so its tiles are
//! the whole frame's tiles, blended from the same records.

use crate::image::region::Region;
use crate::render::coverage::PixelRect;

/// The tile grid of an image.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Tiles {
    pub size: u32,
    pub width: u32,
    pub height: u32,
    pub columns: u32,
    pub rows: u32,
}

/// The largest tile side: a blend record holds its positions relative to its tile
/// in 16 bits ([`crate::render::record`]), and a tile's buffers are meant to stay
/// in one core's cache (256² pixels are 1 MiB of colour already).
pub const MAX_TILE_SIZE: u32 = 256;

/// A tile grid that cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum TooManyTiles {
    /// More tiles than a sort key can index.
    #[error(
        "{width}x{height} pixels in tiles of {size} make {count} tiles, more than the {} a frame can have; use a larger --tile-size",
        u32::MAX
    )]
    Count { width: u32, height: u32, size: u32, count: u64 },
    /// Tiles wider than a record reaches across.
    #[error(
        "tiles of {size} pixels are larger than the {MAX_TILE_SIZE} a blend record reaches across; use a smaller --tile-size"
    )]
    Size { size: u32 },
}

impl Tiles {
    /// The grid of a `width` × `height` image in tiles of side `size` (1 to
    /// [`MAX_TILE_SIZE`]; 0 is taken as 1).
    pub fn new(width: u32, height: u32, size: u32) -> Result<Tiles, TooManyTiles> {
        let size = size.max(1);
        if size > MAX_TILE_SIZE {
            return Err(TooManyTiles::Size { size });
        }
        let (columns, rows) = (width.div_ceil(size), height.div_ceil(size));
        let count = u64::from(columns) * u64::from(rows);
        if count > u64::from(u32::MAX) {
            return Err(TooManyTiles::Count { width, height, size, count });
        }
        Ok(Tiles { size, width, height, columns, rows })
    }

    pub fn count(&self) -> u32 {
        // Cannot overflow: `new` refused grids of more than u32::MAX tiles.
        self.columns * self.rows
    }

    /// The pixels of tile `index`.
    /// The top-left pixel of tile `index`: the origin of its records' positions.
    pub fn origin(&self, index: u32) -> glam::Vec2 {
        let r = self.rect(index);
        glam::Vec2::new(r.x0 as f32, r.y0 as f32)
    }

    pub fn rect(&self, index: u32) -> PixelRect {
        let (tx, ty) = (index % self.columns, index / self.columns);
        PixelRect {
            x0: tx * self.size,
            y0: ty * self.size,
            x1: ((tx + 1) * self.size).min(self.width),
            y1: ((ty + 1) * self.size).min(self.height),
        }
    }
}

/// The tiles `[tx0, tx1) × [ty0, ty1)` of a grid (columns and rows).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TileSpan {
    pub columns: u32,
    pub tx0: u32,
    pub ty0: u32,
    pub tx1: u32,
    pub ty1: u32,
}

impl TileSpan {
    pub fn rows(&self) -> u32 {
        self.ty1 - self.ty0
    }

    pub fn count(&self) -> u32 {
        (self.tx1 - self.tx0) * self.rows()
    }

    /// Whether tile `index` of the grid is in the span.
    #[inline]
    pub fn contains(&self, index: u32) -> bool {
        let (tx, ty) = (index % self.columns, index / self.columns);
        (self.tx0..self.tx1).contains(&tx) && (self.ty0..self.ty1).contains(&ty)
    }

    /// The pixels the span's tiles cover (possibly past the image's last tile).
    pub fn pixels(&self, size: u32) -> Region {
        let px = |t: u32| t.saturating_mul(size);
        Region { x0: px(self.tx0), y0: px(self.ty0), x1: px(self.tx1), y1: px(self.ty1) }
    }
}

impl Tiles {
    /// The tiles that hold a pixel of `region` (non-empty, inside the image).
    pub fn span(&self, region: Region) -> TileSpan {
        TileSpan {
            columns: self.columns,
            tx0: region.x0 / self.size,
            ty0: region.y0 / self.size,
            tx1: region.x1.div_ceil(self.size).min(self.columns),
            ty1: region.y1.div_ceil(self.size).min(self.rows),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiles_cover_the_image_once_and_the_last_ones_are_cut_to_it() {
        let t = Tiles::new(100, 70, 32).unwrap();
        assert_eq!((t.columns, t.rows, t.count()), (4, 3, 12));
        assert_eq!(t.rect(0), PixelRect { x0: 0, y0: 0, x1: 32, y1: 32 });
        assert_eq!(t.rect(3), PixelRect { x0: 96, y0: 0, x1: 100, y1: 32 });
        assert_eq!(t.rect(6), PixelRect { x0: 64, y0: 32, x1: 96, y1: 64 });
        assert_eq!(t.rect(11), PixelRect { x0: 96, y0: 64, x1: 100, y1: 70 });
        let mut hits = vec![0u32; 100 * 70];
        for i in 0..t.count() {
            let r = t.rect(i);
            for y in r.y0..r.y1 {
                for x in r.x0..r.x1 {
                    hits[(y * 100 + x) as usize] += 1;
                }
            }
        }
        assert!(hits.iter().all(|&h| h == 1), "every pixel in exactly one tile");
        assert_eq!(Tiles::new(64, 64, 32).unwrap().count(), 4, "an exact fit has no partial tiles");
        assert_eq!(Tiles::new(3, 2, 0).unwrap().size, 1, "a size of 0 is taken as 1");
    }

    #[test]
    fn a_regions_span_is_the_tiles_holding_its_pixels() {
        let t = Tiles::new(100, 70, 32).unwrap();
        let all = t.span(Region::whole(100, 70));
        assert_eq!((all.count(), all.rows()), (12, 3));
        assert!((0..12).all(|i| all.contains(i)));
        let s = t.span(Region { x0: 31, y0: 32, x1: 65, y1: 64 });
        assert_eq!((s.tx0, s.tx1, s.ty0, s.ty1), (0, 3, 1, 2));
        let inside: Vec<u32> = (0..12).filter(|&i| s.contains(i)).collect();
        assert_eq!(inside, [4, 5, 6]);
        assert_eq!(s.pixels(32), Region { x0: 0, y0: 32, x1: 96, y1: 64 });
    }

    #[test]
    fn a_grid_of_more_than_u32_max_tiles_is_refused_not_wrapped() {
        let err = Tiles::new(65536, 65536, 1).unwrap_err();
        assert!(matches!(err, TooManyTiles::Count { count, .. } if count == 1u64 << 32), "{err}");
        assert!(Tiles::new(65536, 65535, 1).is_ok());
        assert_eq!(Tiles::new(65536, 65536, 2).unwrap().count(), 1 << 30);
    }

    #[test]
    fn tiles_wider_than_a_record_reaches_are_refused() {
        assert!(Tiles::new(1000, 1000, MAX_TILE_SIZE).is_ok());
        let err = Tiles::new(1000, 1000, MAX_TILE_SIZE + 1).unwrap_err();
        assert!(matches!(err, TooManyTiles::Size { size: 257 }), "{err}");
    }
}
