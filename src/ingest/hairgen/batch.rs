//! Growing strands on rayon's threads, in bounded batches pushed in index order.
//!
//! Input and output as [`generate`](super::generate): the same strands, in the same
//! order, bit for bit (strand `i` depends only on the parameters and `(seed, i)`),
//! whatever the thread count. Memory: a batch of about `BATCH_POINTS` points per
//! part, two parts per thread, reused from batch to batch: a few megabytes,
//! independent of the strand count. Cost: generation divides over the threads;
//! the sink still runs on the calling thread, one strand at a time.
//!
//! Why a batch and not a channel to a producer thread: the parts are filled with
//! one `par_iter_mut` and drained in order, with no queue to size and no thread
//! to join on error; the sink (the segment-file writer) already encodes its
//! chunks in parallel when its window fills.

use super::strand::Grower;
use super::{GenError, GenReport, HairParams, StrandSink};
use glam::Vec3;
use rayon::prelude::*;

/// Points grown per part before the parts are handed to the sink.
const BATCH_POINTS: u64 = 1 << 16;
/// Parts per thread, so a slow part does not leave a thread idle for long.
const PARTS_PER_THREAD: usize = 2;

/// Consecutive strands grown by one worker, flat.
#[derive(Default)]
struct Part {
    first: u64,
    end: u64,
    points: Vec<Vec3>,
    radii: Vec<f32>,
    counts: Vec<u32>,
    colours: Vec<Option<[f32; 3]>>,
}

impl Part {
    fn grow(&mut self, grower: &Grower, params: &HairParams) {
        self.points.clear();
        self.radii.clear();
        self.counts.clear();
        self.colours.clear();
        for i in self.first..self.end {
            let count = params.segments_of(i) as u32 + 1;
            self.colours.push(grower.strand(i, count, &mut self.points, &mut self.radii));
            self.counts.push(count);
        }
    }
}

/// Like [`generate`](super::generate), but grows batches of strands in parallel;
/// the sink sees exactly the same calls in the same order.
pub fn generate_parallel<E>(params: &HairParams, sink: &mut StrandSink<'_, E>) -> Result<GenReport, GenError<E>> {
    params.validate().map_err(GenError::Params)?;
    let grower = Grower::new(params);
    let (_, points, _) = params.totals();
    let per_part = (u128::from(BATCH_POINTS) * u128::from(params.strands) / u128::from(points)).max(1) as u64;
    let mut parts: Vec<Part> = (0..rayon::current_num_threads() * PARTS_PER_THREAD).map(|_| Part::default()).collect();
    let mut report = GenReport::EMPTY;
    let mut next = 0;
    while next < params.strands {
        for part in &mut parts {
            part.first = next;
            part.end = (next + per_part).min(params.strands);
            next = part.end;
        }
        parts.par_iter_mut().for_each(|part| part.grow(&grower, params));
        for part in &parts {
            let mut at = 0;
            for (&count, &colour) in part.counts.iter().zip(&part.colours) {
                let range = at..at + count as usize;
                at = range.end;
                report.add(&part.points[range.clone()]);
                sink(&part.points[range.clone()], &part.radii[range], colour).map_err(GenError::Sink)?;
            }
        }
    }
    Ok(report)
}
