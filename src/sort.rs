//! The sort stage: blend records into drawing order, and the per-tile ranges.
//!
//! Input: records in id order. Output: the same records ordered by
//! [`Record::order`] — tile, then far to near, then id — and for each tile the
//! range of its records. Because the order is total, the result is the same
//! whatever the thread count. Cost: an in-memory parallel sort, O(n log n).

use crate::record::{Record, key_tile};
use rayon::prelude::*;
use std::ops::Range;

/// Sorts records into drawing order.
pub fn sort_records(records: &mut [Record]) {
    records.par_sort_unstable_by_key(Record::order);
}

/// The range of records of each of `tile_count` tiles in sorted `records`.
pub fn tile_ranges(records: &[Record], tile_count: u32) -> Vec<Range<usize>> {
    let mut ranges = Vec::with_capacity(tile_count as usize);
    let mut start = 0;
    for tile in 0..tile_count {
        let end = start + records[start..].partition_point(|r| key_tile(r.key) <= tile);
        ranges.push(start..end);
        start = end;
    }
    ranges
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::sort_key;
    use glam::Vec2;

    fn rec(tile: u32, depth: f32, id: u64) -> Record {
        Record {
            key: sort_key(tile, depth),
            id,
            p0: Vec2::ZERO,
            p1: Vec2::ONE,
            inv_z0: 1.0,
            inv_z1: 1.0,
            h0: 0.1,
            h1: 0.1,
            c0: [0.0; 3],
            c1: [0.0; 3],
        }
    }

    #[test]
    fn records_order_by_tile_then_back_to_front_then_id() {
        let mut r = vec![
            rec(1, 2.0, 0),
            rec(0, 1.0, 5),
            rec(0, 3.0, 9),
            rec(0, 1.0, 2),
            rec(2, 1.0, 1),
        ];
        sort_records(&mut r);
        let got: Vec<(u32, u64)> = r.iter().map(|x| (key_tile(x.key), x.id)).collect();
        assert_eq!(got, vec![(0, 9), (0, 2), (0, 5), (1, 0), (2, 1)]);
        assert_eq!(tile_ranges(&r, 4), vec![0..3, 3..4, 4..5, 5..5]);
    }
}
