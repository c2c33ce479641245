//! Crops of a frame: the pixels one machine of a farm renders (`--region`,
//! `--part`), and the header attributes that mark a file as such a part.
//!
//! Input: a [`Crop`] — a pixel [`Region`] `[x0, x1) × [y0, y1)`, or the
//! [`Part`] `I/N` — and the frame's size and tile side. Output: the [`Region`] to
//! render, or a [`CropError`] by cause. A part is a horizontal band of whole tile
//! rows: the frame's `R = ⌈height / tile⌉` tile rows are dealt out as evenly as
//! integers allow, part `I` taking rows `⌊I·R/N⌋ .. ⌊(I+1)·R/N⌋`, so every part has
//! at least one row (hence `N ≤ R`) and the parts tile the frame exactly.
//!
//! Parts are counted from 0 (`0/N` .. `N−1/N`), as Slurm's `$SLURM_ARRAY_TASK_ID`
//! counts with `--array=0-(N-1)`.
//!
//! Invariant: a resolved region is non-empty and inside the frame. Cost: O(1).

use std::fmt;
use std::str::FromStr;

/// The header attribute holding the fingerprint of the frame a part belongs to.
pub const FINGERPRINT_ATTRIBUTE: &str = "hairblend.part.fingerprint";
/// The header attribute holding the whole frame's size, `WxH`.
pub const FRAME_ATTRIBUTE: &str = "hairblend.part.frame";
/// The header attribute holding the part's region, `X0,Y0,X1,Y1`.
pub const REGION_ATTRIBUTE: &str = "hairblend.part.region";

/// The pixels `[x0, x1) × [y0, y1)` of a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Region {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

impl Region {
    /// The whole of a `width` × `height` frame.
    pub fn whole(width: u32, height: u32) -> Region {
        Region { x0: 0, y0: 0, x1: width, y1: height }
    }

    pub fn width(&self) -> u32 {
        self.x1.saturating_sub(self.x0)
    }

    pub fn height(&self) -> u32 {
        self.y1.saturating_sub(self.y0)
    }

    pub fn pixels(&self) -> u64 {
        u64::from(self.width()) * u64::from(self.height())
    }

    pub fn is_empty(&self) -> bool {
        self.pixels() == 0
    }

    /// Whether this is all of a `width` × `height` frame.
    pub fn is_whole(&self, width: u32, height: u32) -> bool {
        *self == Region::whole(width, height)
    }

    /// The pixels both regions hold, if any.
    pub fn overlap(&self, other: &Region) -> Option<Region> {
        let r = Region {
            x0: self.x0.max(other.x0),
            y0: self.y0.max(other.y0),
            x1: self.x1.min(other.x1),
            y1: self.y1.min(other.y1),
        };
        (r.x0 < r.x1 && r.y0 < r.y1).then_some(r)
    }

    /// Whether pixel column `x0..x1` and line `y0..y1` of a rectangle meet this region.
    pub fn meets(&self, x0: u32, y0: u32, x1: u32, y1: u32) -> bool {
        x0 < self.x1 && self.x0 < x1 && y0 < self.y1 && self.y0 < y1
    }
}

impl fmt::Display for Region {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{},{},{},{}", self.x0, self.y0, self.x1, self.y1)
    }
}

/// A crop's text that does not parse.
#[derive(Debug, PartialEq, Eq, thiserror::Error)]
#[error("{given:?} is not {expected}")]
pub struct CropSyntax {
    pub given: String,
    pub expected: &'static str,
}

impl FromStr for Region {
    type Err = CropSyntax;
    fn from_str(s: &str) -> Result<Region, CropSyntax> {
        let bad = || CropSyntax { given: s.into(), expected: "X0,Y0,X1,Y1 (four whole numbers of pixels)" };
        let v: Vec<u32> = s.split(',').map(|p| p.trim().parse::<u32>()).collect::<Result<_, _>>().map_err(|_| bad())?;
        let [x0, y0, x1, y1] = v[..] else { return Err(bad()) };
        Ok(Region { x0, y0, x1, y1 })
    }
}

/// The `index`-th (from 0) of `count` horizontal bands of whole tile rows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Part {
    pub index: u32,
    pub count: u32,
}

impl fmt::Display for Part {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl FromStr for Part {
    type Err = CropSyntax;
    fn from_str(s: &str) -> Result<Part, CropSyntax> {
        let bad = || CropSyntax { given: s.into(), expected: "I/N (part I, from 0, of N)" };
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) = (i.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
        Ok(Part { index, count })
    }
}

/// What of the frame to render.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Crop {
    Region(Region),
    Part(Part),
}

/// A crop that does not fit the frame, by cause.
#[derive(Debug, PartialEq, Eq, thiserror::Error)]
pub enum CropError {
    #[error("--region {region}: empty (X1 must exceed X0 and Y1 must exceed Y0)")]
    Empty { region: Region },
    #[error("--region {region}: outside the {width}x{height} image (X1 at most {width}, Y1 at most {height})")]
    Outside { region: Region, width: u32, height: u32 },
    #[error("--part {part}: N must be at least 1")]
    NoParts { part: Part },
    #[error("--part {part}: parts count from 0, so I must be below N (0 to {})", part.count.saturating_sub(1))]
    IndexOutOfRange { part: Part },
    #[error(
        "--part {part}: the {height}-line image has {rows} rows of {tile}-pixel tiles, fewer than {} parts; use at most {rows} parts (or a smaller --tile-size)",
        part.count
    )]
    MorePartsThanRows { part: Part, rows: u32, height: u32, tile: u32 },
}

impl Crop {
    /// The region of a `width` × `height` frame in tiles of side `tile` this crop names.
    pub fn resolve(self, width: u32, height: u32, tile: u32) -> Result<Region, CropError> {
        match self {
            Crop::Region(region) => {
                if region.x0 >= region.x1 || region.y0 >= region.y1 {
                    return Err(CropError::Empty { region });
                }
                if region.x1 > width || region.y1 > height {
                    return Err(CropError::Outside { region, width, height });
                }
                Ok(region)
            }
            Crop::Part(part) => {
                let tile = tile.max(1);
                let rows = height.div_ceil(tile);
                if part.count == 0 {
                    return Err(CropError::NoParts { part });
                }
                if part.index >= part.count {
                    return Err(CropError::IndexOutOfRange { part });
                }
                if part.count > rows {
                    return Err(CropError::MorePartsThanRows { part, rows, height, tile });
                }
                let row = |i: u32| (u64::from(i) * u64::from(rows) / u64::from(part.count)) as u32;
                let (r0, r1) = (row(part.index), row(part.index + 1));
                let y = |r: u32| (u64::from(r) * u64::from(tile)).min(u64::from(height)) as u32;
                Ok(Region { x0: 0, y0: y(r0), x1: width, y1: y(r1) })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn regions_and_parts_parse_and_print_back() {
        let r: Region = "1, 2,30,40".parse().unwrap();
        assert_eq!(r, Region { x0: 1, y0: 2, x1: 30, y1: 40 });
        assert_eq!(r.to_string(), "1,2,30,40");
        assert!("1,2,3".parse::<Region>().is_err());
        assert!("1,2,3,-4".parse::<Region>().is_err());
        assert_eq!("3/8".parse::<Part>().unwrap(), Part { index: 3, count: 8 });
        assert!("3".parse::<Part>().is_err() && "a/2".parse::<Part>().is_err());
    }

    #[test]
    fn parts_are_bands_of_whole_tile_rows_that_tile_the_frame() {
        // 100 lines in tiles of 32: rows 0-31, 32-63, 64-95, 96-99.
        for n in 1..=4 {
            let mut next = 0;
            for i in 0..n {
                let r = Crop::Part(Part { index: i, count: n }).resolve(50, 100, 32).unwrap();
                assert_eq!((r.x0, r.x1, r.y0), (0, 50, next), "part {i}/{n}");
                assert!(r.y1 > r.y0 && (r.y1.is_multiple_of(32) || r.y1 == 100));
                next = r.y1;
            }
            assert_eq!(next, 100);
        }
        let third = |i| Crop::Part(Part { index: i, count: 3 }).resolve(50, 100, 32).unwrap();
        assert_eq!([third(0).y1, third(1).y1, third(2).y1], [32, 64, 100]);
    }

    #[test]
    fn crops_that_do_not_fit_the_frame_are_refused_by_cause() {
        let region = |x0, y0, x1, y1| Crop::Region(Region { x0, y0, x1, y1 }).resolve(64, 48, 16);
        assert_eq!(region(0, 0, 64, 48), Ok(Region::whole(64, 48)));
        assert!(matches!(region(5, 0, 5, 10), Err(CropError::Empty { .. })));
        assert!(matches!(region(0, 9, 10, 3), Err(CropError::Empty { .. })));
        assert!(matches!(region(0, 0, 65, 10), Err(CropError::Outside { .. })));
        assert!(matches!(region(0, 40, 10, 49), Err(CropError::Outside { .. })));
        let part = |index, count| Crop::Part(Part { index, count }).resolve(64, 48, 16);
        assert!(matches!(part(0, 0), Err(CropError::NoParts { .. })));
        assert!(matches!(part(3, 3), Err(CropError::IndexOutOfRange { .. })));
        let e = part(0, 4).unwrap_err();
        assert!(matches!(e, CropError::MorePartsThanRows { rows: 3, .. }), "{e}");
        assert_eq!(part(2, 3), Ok(Region { x0: 0, y0: 32, x1: 64, y1: 48 }));
    }
}
