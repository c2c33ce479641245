//! Deep opacity maps (Yuksel & Keyser 2008): semi-transparent hair shadows.
//!
//! Input: a light's shadow view with its depth buffers (the nearest hair depth per
//! texel, `z0`, is the method's first pass) and the hair of the frame. Output: an
//! [`OpacityMap`]: per texel, the optical depth of the hair accumulated through each
//! of `layers` layers `[z0 + k·d, z0 + (k+1)·d)` behind the first hair (the last
//! layer reaches to infinity). [`OpacityMap::visibility`] interpolates the optical
//! depth linearly in depth between layer boundaries, turns it into transmittance
//! `exp(−τ)`, multiplies it by the scene's depth test (objects stay opaque casters),
//! and averages over the light's percentage-closer footprint.
//!
//! Opacity of a hair in a texel: the fraction of the texel its projected width
//! covers, `α = min(2r / texel, 0.999)` at the segment's depth — a hair crossing a
//! texel blocks a strip `2r` wide across it; the segment's length within the texel
//! is taken as one texel (the rasterizer marks each texel a segment passes through
//! once). Each hair adds `τ = −ln(1 − α)`, so that the transmittance of hairs in one
//! texel is exactly `∏(1 − α)`. The binary buffer is the limit `α = 1`.
//!
//! Invariants: accumulation is an atomic, saturating integer add of τ in units of
//! 2⁻¹², which is order-independent, so the map never depends on the thread count; a strand's
//! consecutive segments do not count their shared joint texel twice. Cost: one
//! more pass over the hair per view (the depth pass is the buffer technique's
//! own), `layers` f32 per texel.

use crate::raster::View;
use crate::scene::ShadowSettings;
use crate::setup::{FrameSetup, StrandScratch};
use crate::shadow::ShadowMap;
use glam::{Vec2, Vec3};
use rayon::prelude::*;
use std::sync::atomic::{AtomicU32, Ordering};

/// Fixed-point units of accumulated optical depth: 2⁻¹² (a hair of opacity 0.01
/// rounds by 1 %, one of 0.16 — a 40 µm hair in a 0.5 mm texel — by 0.1 %).
const UNIT: f64 = (1u64 << 12) as f64;
/// The largest opacity one hair has in one texel (keeps τ finite).
const MAX_ALPHA: f32 = 0.999;

/// The opacity layers of one shadow view.
pub struct OpacityMap {
    pub layers: u32,
    /// Depth of one layer, in the view's depth units (render space).
    pub layer_depth: f32,
    /// Per texel, `layers` values: the optical depth accumulated from `z0` to the far
    /// end of each layer (non-decreasing).
    pub optical_depth: Vec<f32>,
}

/// The layer depth a setting asks for, in render units.
pub fn layer_depth(setup: &FrameSetup<'_>, settings: &ShadowSettings) -> f32 {
    if settings.layer_depth > 0.0 {
        return settings.layer_depth;
    }
    let b = setup.hair.iter().fold(crate::geom::Bounds::EMPTY, |a, h| a.union(&h.bounds()));
    (b.extent().length() / 64.0).max(1e-12)
}

/// Builds the opacity layers of `map` from every hair segment.
pub fn build(
    setup: &FrameSetup<'_>,
    map: &ShadowMap,
    settings: &ShadowSettings,
) -> Result<OpacityMap, crate::format::FormatError> {
    let layers = settings.layers.max(1);
    let d = layer_depth(setup, settings);
    let view = &map.view;
    let texels = view.width as usize * view.height as usize;
    // Layer-major planes: most of a segment's texels fall in one layer, so its
    // writes stay within one plane the size of a depth buffer (cache-friendly).
    let acc: Vec<AtomicU32> = (0..texels * layers as usize).map(|_| AtomicU32::new(0)).collect();
    let target = Target { texels, view, z0: &map.hair_depth, layers, layer_depth: d, acc: &acc };
    for hair in &setup.hair {
        let chunks: Vec<usize> = (0..hair.chunk_bounds.len()).collect();
        chunks
            .par_iter()
            .map_init(StrandScratch::default, |scratch, &c| {
                hair.for_each_strand(c, scratch, |s| {
                    let mut last = usize::MAX;
                    for k in 1..s.points.len() {
                        let r = 0.5 * (s.radii[k - 1] + s.radii[k]);
                        last = target.segment(s.points[k - 1], s.points[k], r, last);
                    }
                })
            })
            .collect::<Result<Vec<()>, _>>()?;
    }
    // Prefix sums over the layers, texel-major: the optical depth through the end
    // of each layer.
    let mut optical_depth = Vec::with_capacity(acc.len());
    for t in 0..texels {
        let mut sum = 0u64;
        for k in 0..layers as usize {
            sum += acc[k * texels + t].load(Ordering::Relaxed) as u64;
            optical_depth.push((sum as f64 / UNIT) as f32);
        }
    }
    Ok(OpacityMap { layers, layer_depth: d, optical_depth })
}

/// Where a pass writes: the view, the first-hair depths and the accumulators.
struct Target<'a> {
    texels: usize,
    view: &'a View,
    z0: &'a [f32],
    layers: u32,
    layer_depth: f32,
    acc: &'a [AtomicU32],
}

impl Target<'_> {
    /// Adds the segment `a`–`b` (render space, mean radius `r`) to every texel it
    /// passes through, except `skip` (the previous segment's last texel). Returns the
    /// last texel written.
    fn segment(&self, a: Vec3, b: Vec3, r: f32, skip: usize) -> usize {
        let view = self.view;
        let mut a = view.view_from_render.transform_point3(a);
        let mut b = view.view_from_render.transform_point3(b);
        if (a.z < view.near && b.z < view.near) || !(a.is_finite() && b.is_finite()) {
            return usize::MAX;
        }
        if a.z < view.near {
            a = a.lerp(b, (view.near - a.z) / (b.z - a.z));
        } else if b.z < view.near {
            b = b.lerp(a, (view.near - b.z) / (a.z - b.z));
        }
        let (sa, sb) = (view.to_screen(a), view.to_screen(b));
        if !(sa.is_finite() && sb.is_finite()) {
            return usize::MAX;
        }
        // The same stepping as the depth pass: two samples per texel, capped.
        let span = (sb - sa).truncate().abs().max_element();
        let steps = ((span * 2.0).ceil() as u32).clamp(1, 1 << 16);
        // One opacity per segment, at its middle: a texel's size changes little along
        // one segment, and this keeps the logarithm out of the per-texel loop.
        let alpha = (2.0 * r / view.texel_size(0.5 * (a.z + b.z))).clamp(0.0, MAX_ALPHA);
        if !(alpha > 0.0) {
            return skip;
        }
        let units = (-(1.0 - alpha as f64).ln() * UNIT).round() as u32;
        let (w, h) = (view.width as i64, view.height as i64);
        let mut last = skip;
        for i in 0..=steps {
            let t = i as f32 / steps as f32;
            let s = sa.lerp(sb, t);
            // Truncation is floor for the non-negative coordinates kept (and cheaper).
            if !(s.x >= 0.0 && s.y >= 0.0) {
                continue;
            }
            let (x, y) = (s.x as i64, s.y as i64);
            if x >= w || y >= h {
                continue;
            }
            let index = (y * w + x) as usize;
            if index == last {
                continue;
            }
            last = index;
            let z = a.z + (b.z - a.z) * t;
            let z0 = self.z0[index];
            let layer =
                if z0.is_finite() && z > z0 { (((z - z0) / self.layer_depth) as u32).min(self.layers - 1) } else { 0 };
            // Saturating, so a pathological pile of hair cannot wrap around to clear.
            let cell = &self.acc[layer as usize * self.texels + index];
            let _ = cell.fetch_update(Ordering::Relaxed, Ordering::Relaxed, |v| Some(v.saturating_add(units)));
        }
        last
    }
}

impl OpacityMap {
    /// The hair's optical depth at texel `index` for a point at view depth `z`.
    #[inline]
    pub fn optical_depth_at(&self, z0: f32, index: usize, z: f32) -> f32 {
        if !(z > z0) {
            return 0.0;
        }
        let n = self.layers as usize;
        let layers = &self.optical_depth[index * n..(index + 1) * n];
        let u = (z - z0) / self.layer_depth;
        if !(u < n as f32) {
            return layers[n - 1];
        }
        let k = u as usize;
        let before = if k == 0 { 0.0 } else { layers[k - 1] };
        before + (layers[k] - before) * (u - k as f32)
    }

    /// The light reaching a point at screen position `s` and (biased) depth `depth` of
    /// `map`'s view: the hair's transmittance times the scene's depth test, averaged
    /// over the filter `pattern` (offsets in texels).
    pub fn visibility(&self, map: &ShadowMap, s: Vec3, depth: f32, pattern: &[Vec2]) -> f32 {
        let (w, h) = (map.view.width as i64, map.view.height as i64);
        let mut lit = 0.0f32;
        for o in pattern {
            let (fx, fy) = (s.x + o.x, s.y + o.y);
            // Outside the view nothing casts; truncation is floor inside it.
            if !(fx >= 0.0 && fy >= 0.0 && fx < w as f32 && fy < h as f32) {
                lit += 1.0;
                continue;
            }
            let (x, y) = ((fx as i64).min(w - 1), (fy as i64).min(h - 1));
            let index = (y * w + x) as usize;
            if depth > map.scene_depth[index] {
                continue;
            }
            let tau = self.optical_depth_at(map.hair_depth[index], index, depth);
            lit += (-tau).exp();
        }
        lit / pattern.len() as f32
    }

    pub fn bytes(&self) -> u64 {
        4 * self.optical_depth.len() as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn optical_depth_interpolates_between_layer_boundaries() {
        let m = OpacityMap { layers: 3, layer_depth: 1.0, optical_depth: vec![0.5, 1.5, 2.0] };
        let z0 = 10.0;
        assert_eq!(m.optical_depth_at(z0, 0, 9.0), 0.0);
        assert_eq!(m.optical_depth_at(z0, 0, 10.0), 0.0);
        assert!((m.optical_depth_at(z0, 0, 10.5) - 0.25).abs() < 1e-6);
        assert!((m.optical_depth_at(z0, 0, 11.5) - 1.0).abs() < 1e-6);
        assert!((m.optical_depth_at(z0, 0, 12.5) - 1.75).abs() < 1e-6);
        assert_eq!(m.optical_depth_at(z0, 0, 100.0), 2.0);
        assert_eq!(m.optical_depth_at(f32::INFINITY, 0, 100.0), 0.0);
    }
}
