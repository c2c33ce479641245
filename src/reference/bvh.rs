//! A bounding volume hierarchy over boxes, for the reference renderer's rays.
//!
//! Input: one axis-aligned box per primitive (hair segment or triangle). Output: a
//! flat tree whose leaves hold runs of [`Bvh::order`], built with a binned surface
//! area heuristic; [`Bvh::visit`] walks the nodes a ray's interval reaches, nearest
//! child first, and lets the caller test each primitive and shorten the interval.
//!
//! Invariants: every primitive is in exactly one leaf; a leaf holds at most
//! [`LEAF_MAX`] primitives unless their centroids coincide, and then the run is
//! split in halves by index so no leaf grows without bound (a hundred thousand hairs
//! through one point stay cheap). Boxes are padded by a relative epsilon so an f32
//! slab test never loses a primitive the f64 test would hit. The build is
//! sequential and depends only on the boxes: the same input gives the same tree.
//! Cost: O(n log n) to build; a ray visits O(log n) nodes in open space.

use crate::geom::Bounds;
use glam::Vec3;

/// Most primitives in a leaf (when they can be separated).
pub const LEAF_MAX: usize = 4;
const BINS: usize = 12;

#[derive(Clone, Copy, Debug)]
struct Node {
    min: Vec3,
    max: Vec3,
    /// Inner node: index of the left child (the right one follows it); leaf: first
    /// index into `order`.
    start: u32,
    /// 0 for an inner node, else the number of primitives in the leaf.
    count: u32,
}

/// The tree.
pub struct Bvh {
    nodes: Vec<Node>,
    /// Primitive indices in leaf order.
    pub order: Vec<u32>,
}

/// A ray prepared for slab tests, in f32.
#[derive(Clone, Copy, Debug)]
pub struct SlabRay {
    pub origin: Vec3,
    pub inv_dir: Vec3,
}

impl SlabRay {
    pub fn new(origin: Vec3, dir: Vec3) -> SlabRay {
        // A zero component becomes a tiny one of the same sign: the slab test then
        // yields ±∞ bounds, never NaN.
        let safe = |v: f32| {
            if v.abs() < 1e-30 { if v.is_sign_negative() { -1e-30 } else { 1e-30 } } else { v }
        };
        SlabRay { origin, inv_dir: Vec3::new(1.0 / safe(dir.x), 1.0 / safe(dir.y), 1.0 / safe(dir.z)) }
    }

    /// The entry parameter into the box if the ray meets it within `[t_min, t_max]`.
    #[inline]
    fn enter(&self, min: Vec3, max: Vec3, t_min: f32, t_max: f32) -> Option<f32> {
        let a = (min - self.origin) * self.inv_dir;
        let b = (max - self.origin) * self.inv_dir;
        let near = a.min(b).max_element().max(t_min);
        let far = a.max(b).min_element().min(t_max);
        (near <= far).then_some(near)
    }
}

impl Bvh {
    /// Builds the tree over `boxes` (empty boxes are never hit).
    pub fn build(boxes: &[Bounds]) -> Bvh {
        let padded: Vec<Bounds> = boxes
            .iter()
            .map(|b| {
                let pad = (b.min.abs().max(b.max.abs()).max_element() * 4e-7).max(1e-30);
                b.grown(pad)
            })
            .collect();
        let centroids: Vec<Vec3> = padded.iter().map(super::super::geom::Bounds::center).collect();
        let mut order: Vec<u32> = (0..boxes.len() as u32).collect();
        let mut nodes = Vec::with_capacity(boxes.len().max(1) * 2 / LEAF_MAX + 1);
        nodes.push(Node { min: Vec3::ZERO, max: Vec3::ZERO, start: 0, count: 0 });
        // Explicit stack of (node, start, end): no recursion depth to overflow.
        let mut stack = vec![(0usize, 0usize, order.len())];
        while let Some((node, start, end)) = stack.pop() {
            let mut bounds = Bounds::EMPTY;
            let mut cbounds = Bounds::EMPTY;
            for &i in &order[start..end] {
                bounds = bounds.union(&padded[i as usize]);
                cbounds.extend(centroids[i as usize]);
            }
            let (min, max) = if bounds.is_empty() {
                (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY))
            } else {
                (bounds.min, bounds.max)
            };
            let n = end - start;
            let leaf = Node { min, max, start: start as u32, count: n as u32 };
            if n <= LEAF_MAX {
                nodes[node] = leaf;
                continue;
            }
            let mid = split(&mut order[start..end], &padded, &centroids, &cbounds).map_or(start + n / 2, |m| start + m);
            let left = nodes.len();
            nodes.push(leaf);
            nodes.push(leaf);
            nodes[node] = Node { min, max, start: left as u32, count: 0 };
            stack.push((left + 1, mid, end));
            stack.push((left, start, mid));
        }
        Bvh { nodes, order }
    }

    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Walks the nodes the ray reaches within `[t_min, *t_max]`, nearest first, and
    /// calls `hit(primitive, t_max)` for each primitive of each leaf reached; `hit`
    /// may lower `*t_max` (a closer hit found) and returns `true` to stop at once.
    pub fn visit(&self, ray: &SlabRay, t_min: f32, t_max: &mut f32, mut hit: impl FnMut(u32, &mut f32) -> bool) {
        if self.order.is_empty() {
            return;
        }
        // Deep trees (unbalanced SAH splits) spill onto the heap; nothing is dropped.
        let mut stack: smallvec::SmallVec<[u32; 64]> = smallvec::SmallVec::new();
        let root = &self.nodes[0];
        if ray.enter(root.min, root.max, t_min, *t_max).is_none() {
            return;
        }
        let mut current = 0u32;
        loop {
            let node = &self.nodes[current as usize];
            if node.count > 0 {
                let s = node.start as usize;
                for &p in &self.order[s..s + node.count as usize] {
                    if hit(p, t_max) {
                        return;
                    }
                }
            } else {
                let (l, r) = (node.start, node.start + 1);
                let (nl, nr) = (&self.nodes[l as usize], &self.nodes[r as usize]);
                let tl = ray.enter(nl.min, nl.max, t_min, *t_max);
                let tr = ray.enter(nr.min, nr.max, t_min, *t_max);
                match (tl, tr) {
                    (Some(a), Some(b)) => {
                        let (first, second) = if a <= b { (l, r) } else { (r, l) };
                        stack.push(second);
                        current = first;
                        continue;
                    }
                    (Some(_), None) => {
                        current = l;
                        continue;
                    }
                    (None, Some(_)) => {
                        current = r;
                        continue;
                    }
                    (None, None) => {}
                }
            }
            // Pop the next node still in reach.
            loop {
                let Some(next) = stack.pop() else { return };
                let n = &self.nodes[next as usize];
                if ray.enter(n.min, n.max, t_min, *t_max).is_some() {
                    current = next;
                    break;
                }
            }
        }
    }
}

/// Partitions `order` by the cheapest binned-SAH plane; returns the split index
/// (strictly inside), or `None` when no plane separates the centroids.
fn split(order: &mut [u32], boxes: &[Bounds], centroids: &[Vec3], cbounds: &Bounds) -> Option<usize> {
    let extent = cbounds.extent();
    let axis = if extent.x >= extent.y && extent.x >= extent.z {
        0
    } else if extent.y >= extent.z {
        1
    } else {
        2
    };
    if !(extent[axis] > 0.0) {
        return None;
    }
    let (lo, scale) = (cbounds.min[axis], BINS as f32 / extent[axis]);
    let bin_of = |i: u32| ((centroids[i as usize][axis] - lo) * scale).clamp(0.0, (BINS - 1) as f32) as usize;
    let mut counts = [0usize; BINS];
    let mut bins = [Bounds::EMPTY; BINS];
    for &i in order.iter() {
        let b = bin_of(i);
        counts[b] += 1;
        bins[b] = bins[b].union(&boxes[i as usize]);
    }
    let area = |b: &Bounds| {
        let e = b.extent();
        e.x * e.y + e.y * e.z + e.z * e.x
    };
    // Sweep from the right for the suffix areas, then from the left for the cost.
    let mut right_area = [0.0f32; BINS];
    let mut acc = Bounds::EMPTY;
    for k in (1..BINS).rev() {
        acc = acc.union(&bins[k]);
        right_area[k] = area(&acc);
    }
    let mut best = (f32::INFINITY, 0usize);
    let (mut left, mut left_count) = (Bounds::EMPTY, 0usize);
    for k in 1..BINS {
        left = left.union(&bins[k - 1]);
        left_count += counts[k - 1];
        let right_count = order.len() - left_count;
        if left_count == 0 || right_count == 0 {
            continue;
        }
        let cost = area(&left) * left_count as f32 + right_area[k] * right_count as f32;
        if cost < best.0 {
            best = (cost, k);
        }
    }
    if best.1 == 0 {
        return None;
    }
    // Stable partition keeps the build deterministic and the leaves in input order.
    let (mut l, mut r): (Vec<u32>, Vec<u32>) = order.iter().partition(|&&i| bin_of(i) < best.1);
    let m = l.len();
    l.append(&mut r);
    order.copy_from_slice(&l);
    Some(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_box_a_ray_crosses_is_visited() {
        // A 10×10×10 grid of unit-ish boxes; a diagonal ray must reach every box it
        // crosses, and a brute-force slab test says which those are.
        let mut boxes = Vec::new();
        for i in 0..1000 {
            let p = Vec3::new((i % 10) as f32, ((i / 10) % 10) as f32, (i / 100) as f32) * 1.5;
            boxes.push(Bounds::new(p, p + Vec3::splat(1.0)));
        }
        let bvh = Bvh::build(&boxes);
        let mut seen = vec![0u32; boxes.len()];
        for &i in &bvh.order {
            seen[i as usize] += 1;
        }
        assert!(seen.iter().all(|&s| s == 1));
        let ray = SlabRay::new(Vec3::new(-1.0, -0.5, -0.7), Vec3::new(1.0, 0.9, 0.8).normalize());
        let mut visited = vec![false; boxes.len()];
        let mut t_max = f32::INFINITY;
        bvh.visit(&ray, 0.0, &mut t_max, |p, _| {
            visited[p as usize] = true;
            false
        });
        for (i, b) in boxes.iter().enumerate() {
            if ray.enter(b.min, b.max, 0.0, f32::INFINITY).is_some() {
                assert!(visited[i], "box {i} crossed but not visited");
            }
        }
    }

    #[test]
    fn coincident_boxes_still_split_into_small_leaves() {
        let boxes = vec![Bounds::new(Vec3::ZERO, Vec3::ONE); 10_000];
        let bvh = Bvh::build(&boxes);
        assert!(bvh.nodes.iter().all(|n| n.count as usize <= LEAF_MAX));
        let ray = SlabRay::new(Vec3::new(0.5, 0.5, -1.0), Vec3::Z);
        let (mut n, mut t_max) = (0, f32::INFINITY);
        bvh.visit(&ray, 0.0, &mut t_max, |_, _| {
            n += 1;
            n == 10
        });
        assert_eq!(n, 10, "stops when asked");
    }
}
