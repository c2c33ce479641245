//! Deep opacity maps (Yuksel & Keyser 2008) with per-layer deposit moments:
//! semi-transparent hair shadows, the default hair-shadow technique.
//!
//! Input: the crossings of the hair through a light's texels, recorded band by band
//! by [`super::hair`] as it draws each texel's nearest hair depth `z0` (the
//! method's first pass) from them. Output: an [`OpacityMap`]: per texel, the
//! optical depth of the hair accumulated through each of `layers` layers
//! `[z0 + k·d, z0 + (k+1)·d)` behind the texel's own first hair (the last layer reaches to infinity), and
//! where within each layer it rises. The layer depth `d` is a 96th of the hair's
//! bounding-box diagonal unless set: a length of the hair, never of the scene's
//! units. [`OpacityMap::visibility`] looks the optical depth up at the point's depth
//! (rising linearly over the span its layer's deposits occupy), turns it into
//! transmittance `exp(−τ)`, multiplies it by the scene's depth test (objects stay
//! opaque casters), and filters it bilinearly between texel centres at every sample
//! of the light's percentage-closer footprint, so no texel block shows.
//!
//! Opacity of a hair in a texel: the fraction of the texel's area its projection
//! covers, `α = 2r·ℓ / texel²` for a strand of radius `r` whose axis runs a length
//! `ℓ` through the texel — fractional, never a whole texel for a thin hair. `ℓ` is
//! the exact length of the axis inside the texel (a strand's crossing continues
//! across its joints), and the texel receives `τ = −ln(1 − α)`, so that the
//! transmittance of hairs in one texel is `∏(1 − α)`.
//! The binary buffer is the limit `α = 1`.
//!
//! Where a layer's optical depth rises: each deposit also adds `τ·q` and `τ·q²`
//! (`q` its depth in 64ths of a layer), and the rise spans the uniform spread of
//! the same mean and variance ([`rise`]). Hair gathers in part of a layer — a thin
//! shell on a head, the front of the last layer — where the 2008 method's linear
//! rise across the layer shadows a hair by what lies beside it and too little by
//! what lies in front.
//!
//! Measured with `hairbench tradeoff` against the 64-spp reference (shadow RMSE,
//! mean hair luminance; `docs/accuracy.md` has the tables): this design gives paper
//! 0.0243 / +2.4 %, harolongo 0.0292 / −2.4 %, ratboy 0.0089 / −2.5 %, ruby
//! 0.0182 / −0.1 %, and the layer count and depth hardly matter (4–16 layers,
//! ×0.75–×2 the depth: within 0.4 points on paper). Rejected on the way (figures of
//! the design as it stood then):
//! - the linear rise across each layer (2008): paper +6.3 %, shadow 0.0294; with the
//!   last layer ending at its farthest hair, paper +6.9 % and layer settings
//!   mattered by ±3 points;
//! - a hair offset by its depth slope across the footprint as well as its radius:
//!   paper +5.9 % (shadow 0.0281);
//! - layers spread over each texel's own hair, nearest to farthest in front of the
//!   scene: paper 0.0772 and −7.4 %; growing layers (×2, ×4, ×8 per layer) darker
//!   still (−14 %, −18 %, −21 %); the finer of that and the fixed depth per texel:
//!   0.0775 and −13 %;
//! - lengths summed from samples every half texel (e5c9486): paper +2.4 %, shadow
//!   0.0243, against the exact lengths' +2.1 % and 0.0242, at twice the steps;
//! - one opacity per texel touched, whatever the length inside it (9f3e60c):
//!   diagonal strands occluded up to √2 too much;
//! - a first-hair depth drawn one sample per texel (the binary buffer's): texels a
//!   strand only clips held opacity but no first hair, and let all light through;
//! - a bias of 0.5–4 texels: paper brighter by 1.5–10.9 points, shadow error
//!   0.0255–0.0418.
//!
//! Invariants: each band of texels is one worker's and adds its crossings in the
//! hair's list order ([`super::hair`]), so the sums (f64) never depend on the
//! thread count. Cost: one addition per recorded crossing (the walk that records
//! them draws the first-hair depth), `layers` × 8 bytes per texel (24 more while
//! building; a deposit's three sums share a cache line), four texels per filter
//! sample.

use super::ShadowMap;
use crate::geom::floor_i64;
use crate::render::setup::FrameSetup;
use crate::scene::ShadowSettings;
use glam::{Vec2, Vec3};

/// The largest opacity one hair has in one texel (keeps τ finite).
const MAX_ALPHA: f32 = 0.999;

/// The opacity layers of one shadow view.
pub struct OpacityMap {
    pub layers: u32,
    /// The reciprocal of the depth of one layer (view depth units, render space).
    pub inv_layer_depth: f32,
    /// Per texel, `layers` values, together so that a lookup reads one cache line.
    pub cells: Vec<Layer>,
}

/// One layer of one texel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Layer {
    /// The optical depth accumulated from `z0` to the far end of the layer
    /// (non-decreasing over a texel's layers).
    pub optical_depth: f32,
    /// Where the layer's own optical depth rises: from `rise[0]` to `rise[1]`, in
    /// units of a layer's depth `/ STEPS_PER_LAYER` from the layer's start ([`rise`]).
    pub rise: [u16; 2],
}

impl Layer {
    /// A layer with no hair.
    pub const CLEAR: Layer = Layer { optical_depth: 0.0, rise: [0, STEPS_PER_LAYER as u16] };
}

// The memory plan counts a finished layer and its three build-time sums with these
// sizes; a change of either type must change the plan too.
const _: () = assert!(std::mem::size_of::<Layer>() as u64 == crate::memory::plan::OPACITY_LAYER_BYTES);
const _: () = assert!(std::mem::size_of::<[f64; 3]>() as u64 == crate::memory::plan::OPACITY_SUM_BYTES);

/// Depth resolution of the deposit moments: this many steps per layer.
const STEPS_PER_LAYER: f32 = 64.0;

/// The automatic layer depth is the hair's bounding-box diagonal over this: a
/// length of the hair itself, so the layers scale with the scene. Measured in
/// `hairbench tradeoff` (`layer_depth` rows): from ×0.75 to ×2 of it the paper
/// scene's shadow RMSE stays within 0.0243–0.0245 and its luminance within 0.4
/// points; ×0.5 and below the layers end before the hair does (+3.9 % at ×0.5).
const LAYER_DEPTH_DIVISOR: f32 = 96.0;

/// The layer depth a setting asks for, in render units: its own, or a 96th of the
/// hair's bounding-box diagonal.
pub fn layer_depth(setup: &FrameSetup<'_>, settings: &ShadowSettings) -> f32 {
    if settings.layer_depth > 0.0 {
        return settings.layer_depth;
    }
    let b = setup.hair.iter().fold(crate::geom::Bounds::EMPTY, |a, h| a.union(&h.bounds()));
    (b.extent().length() / LAYER_DEPTH_DIVISOR).max(f32::MIN_POSITIVE)
}

/// Where a layer's optical depth rises, from the first two moments of its deposits'
/// depths (weighted by their optical depth, in steps from the layer's start): over
/// the uniform spread with the same mean and variance, `mean ± √3·σ`, at least a
/// step wide, inside the layer (the last layer reaches as far as its hair). Linear
/// across the whole layer — the 2008 method's assumption — shadows a hair by the
/// hair beside it in the texel and not yet by the hair in front of it wherever the
/// hair gathers in part of a layer.
fn rise(tau: f64, m1: f64, m2: f64, last: bool) -> [u16; 2] {
    if !(tau > 0.0) {
        return [0, STEPS_PER_LAYER as u16];
    }
    let mean = m1 / tau;
    let sigma = (m2 / tau - mean * mean).max(0.0).sqrt();
    let end = if last { f64::from(u16::MAX) } else { f64::from(STEPS_PER_LAYER) };
    let lo = (mean - 3f64.sqrt() * sigma).clamp(0.0, end - 1.0);
    let hi = (mean + 3f64.sqrt() * sigma).clamp(lo + 1.0, end);
    [lo as u16, hi.ceil() as u16]
}

/// How a view's optical depth is layered, and the arithmetic of its deposits.
#[derive(Clone, Copy, Debug)]
pub struct Layering {
    pub layers: u32,
    /// The reciprocal of the depth of one layer (view depth units, render space).
    pub inv_layer_depth: f32,
}

impl Layering {
    /// The layering a setting asks for: at least one layer, of [`layer_depth`].
    pub fn of(setup: &FrameSetup<'_>, settings: &ShadowSettings) -> Layering {
        Layering { layers: settings.layers.max(1), inv_layer_depth: 1.0 / layer_depth(setup, settings) }
    }

    /// Adds a strand's crossing of `texel` (opacity `alpha`, entered at depth `z`,
    /// behind the texel's first hair at `z0`) to the band's texel-major `sums`: its
    /// optical depth and its moments, in the layer it falls in.
    #[inline]
    pub fn add(self, texel: usize, alpha: f32, z: f32, z0: f32, sums: &mut [[f64; 3]]) {
        let tau = optical_depth(alpha);
        // `z0` is finite wherever hair deposits (the depth pass took the same
        // crossings); the maximum also clears a NaN.
        let u = ((z - z0) * self.inv_layer_depth).max(0.0);
        // Through i32: one instruction, and the value is in range.
        let layer = u.min(self.layers as f32 - 1.0) as i32 as usize;
        // A step is 1/64 of a layer ([`rise`] stops the last layer's at u16::MAX).
        let q = f64::from((u - layer as f32) * STEPS_PER_LAYER);
        let tau = f64::from(tau);
        let [sum, m1, m2] = &mut sums[texel * self.layers as usize + layer];
        *sum += tau;
        *m1 += tau * q;
        *m2 += tau * q * q;
    }

    /// Turns a band's sums (texel-major, `layers` per texel) into its layers: prefix
    /// sums over the layers — the optical depth through the end of each — and where
    /// within each layer its optical depth rises.
    pub fn finish(self, sums: &[[f64; 3]], cells: &mut [Layer]) {
        let n = self.layers as usize;
        for (sums, cells) in sums.chunks_exact(n).zip(cells.chunks_exact_mut(n)) {
            let mut total = 0.0f64;
            for (k, (&[tau, m1, m2], cell)) in sums.iter().zip(cells.iter_mut()).enumerate() {
                total += tau;
                *cell = Layer { optical_depth: total as f32, rise: rise(tau, m1, m2, k + 1 == n) };
            }
        }
    }

    /// The map of finished `cells`.
    pub fn map(self, cells: Vec<Layer>) -> OpacityMap {
        OpacityMap { layers: self.layers, inv_layer_depth: self.inv_layer_depth, cells }
    }
}

/// `−ln(1 − α)` for an opacity `α ≥ 0` (capped at [`MAX_ALPHA`]). Thin hair
/// crosses texels with small `α`, where six terms of the series are within 0.1 %
/// of the logarithm (at `α = 0.4`, far less below) and cost a fraction of it;
/// denser crossings take the logarithm.
#[inline]
fn optical_depth(alpha: f32) -> f32 {
    let a = alpha.min(MAX_ALPHA);
    if a < 0.4 {
        a * (1.0 + a * (1.0 / 2.0 + a * (1.0 / 3.0 + a * (1.0 / 4.0 + a * (1.0 / 5.0 + a * (1.0 / 6.0))))))
    } else {
        -(1.0 - a).ln()
    }
}

/// The four texels around a point at fraction `t` past a texel centre, as offsets
/// and bilinear weights.
#[inline]
fn corners(t: Vec2) -> [(usize, usize, f32); 4] {
    let (u, v) = (1.0 - t.x, 1.0 - t.y);
    [(0, 0, u * v), (1, 0, t.x * v), (0, 1, u * t.y), (1, 1, t.x * t.y)]
}

/// `v` rounded down, without the library call `f32::floor` is on CPUs without
/// SSE4.1 (the lookups' hot path; exact below 2^24, where every texel lies).
#[inline]
fn floor(v: Vec2) -> Vec2 {
    Vec2::new(floor_i64(v.x) as f32, floor_i64(v.y) as f32)
}

/// A filter's average of `texel(x, y)` around screen position `s`: bilinear
/// between texel centres at every sample of `pattern` (offsets in texels, within
/// `bounds`, see [`pattern_bounds`]), `outside` beyond the view. The samples'
/// bilinear weights are gathered per texel first, so that each texel of the
/// footprint is evaluated once (a 16-sample footprint of radius 1.5 touches 25
/// texels, against 64 lookups one sample at a time).
#[inline]
fn gather<T>(s: Vec3, pattern: &[Vec2], bounds: [Vec2; 2], outside: T, texel: impl Fn(i64, i64) -> T) -> T
where
    T: Copy + Default + std::ops::Add<Output = T> + std::ops::Mul<f32, Output = T> + std::ops::Div<f32, Output = T>,
{
    if !(s.x.is_finite() && s.y.is_finite()) {
        return outside;
    }
    let n = pattern.len() as f32;
    // Texel centres sit at +0.5; the gathered square starts at the texel left of
    // and above the footprint's lowest sample.
    let centre = Vec2::new(s.x, s.y);
    let origin = floor(centre + bounds[0] - 0.5);
    let span = floor(centre + bounds[1] - 0.5) - origin + 2.0;
    let bilinear = |f: Vec2| {
        let f = f - 0.5;
        let cell = floor(f);
        let (x0, y0) = (cell.x as i64, cell.y as i64);
        let [a, b, c, d] = corners(f - cell).map(|(dx, dy, weight)| texel(x0 + dx as i64, y0 + dy as i64) * weight);
        a + b + c + d
    };
    if span.max_element() > GATHER as f32 {
        return pattern.iter().fold(T::default(), |sum, o| sum + bilinear(centre + *o)) / n;
    }
    let mut weights = [[0.0f32; GATHER]; GATHER];
    for o in pattern {
        let f = centre + *o - 0.5 - origin;
        // In range by construction; the clamp only guards against rounding.
        let cell = floor(f);
        let (x, y) = ((cell.x as usize).min(GATHER - 2), (cell.y as usize).min(GATHER - 2));
        for (dx, dy, weight) in corners(f - cell) {
            weights[y + dy][x + dx] += weight;
        }
    }
    let (x0, y0) = (origin.x as i64, origin.y as i64);
    let mut sum = T::default();
    for (dy, row) in weights.iter().enumerate().take(span.y as usize) {
        for (dx, &weight) in row.iter().enumerate().take(span.x as usize) {
            if weight != 0.0 {
                sum = sum + texel(x0 + dx as i64, y0 + dy as i64) * weight;
            }
        }
    }
    sum / n
}

/// The index of texel `(x, y)` of `map`'s view; `None` outside it.
#[inline]
fn texel_index(map: &ShadowMap, x: i64, y: i64) -> Option<usize> {
    let (w, h) = (i64::from(map.view.width), i64::from(map.view.height));
    (x >= 0 && y >= 0 && x < w && y < h).then(|| (y * w + x) as usize)
}

/// The lowest and highest offsets of a filter pattern: the footprint
/// [`OpacityMap::visibility`] gathers, computed once per light.
pub fn pattern_bounds(pattern: &[Vec2]) -> [Vec2; 2] {
    let (lo, hi) = pattern.iter().fold((Vec2::MAX, Vec2::MIN), |(lo, hi), o| (lo.min(*o), hi.max(*o)));
    [lo, hi]
}

/// The side of the square of texels [`OpacityMap::visibility`] gathers a filter's
/// weights into; footprints wider than it take one lookup per sample.
const GATHER: usize = 8;

impl OpacityMap {
    /// The hair's optical depth at texel `index` (first hair at `z0`) for a point at
    /// view depth `z`.
    #[inline]
    pub fn optical_depth_at(&self, z0: f32, index: usize, z: f32) -> f32 {
        if !(z > z0) {
            return 0.0;
        }
        let n = self.layers as usize;
        let layers = &self.cells[index * n..(index + 1) * n];
        let u = (z - z0) * self.inv_layer_depth;
        let k = (u as usize).min(n - 1);
        let [lo, hi] = layers[k].rise;
        let q = (u - k as f32) * STEPS_PER_LAYER;
        let f = ((q - f32::from(lo)) / f32::from(hi - lo)).clamp(0.0, 1.0);
        let before = if k == 0 { 0.0 } else { layers[k - 1].optical_depth };
        before + (layers[k].optical_depth - before) * f
    }

    /// The light passing texel `index` to a point at view depth `depth`: 0 behind the
    /// scene, else the hair's transmittance.
    #[inline]
    fn transmittance(&self, map: &ShadowMap, index: usize, depth: f32) -> f32 {
        let depths = map.depths[index];
        if depth > depths.scene {
            return 0.0;
        }
        let tau = self.optical_depth_at(depths.hair, index, depth);
        if tau > 0.0 { (-tau).exp() } else { 1.0 }
    }

    /// The light reaching a point at screen position `s` and (biased) depth `depth` of
    /// `map`'s view: the transmittance, bilinearly filtered between texel centres,
    /// averaged over the filter `pattern` (offsets in texels, within `bounds`, see
    /// [`pattern_bounds`]). Outside the view nothing casts. The samples' bilinear
    /// weights are gathered per texel first, so that each texel of the footprint is
    /// evaluated once (a 16-sample footprint of radius 1.5 touches 25 texels, against
    /// 64 lookups one sample at a time).
    pub fn visibility(&self, map: &ShadowMap, s: Vec3, depth: f32, pattern: &[Vec2], bounds: [Vec2; 2]) -> f32 {
        gather(s, pattern, bounds, 1.0, |x, y| self.texel(map, x, y, depth))
    }

    /// [`OpacityMap::visibility`] and, filtered with the same weights, the chance
    /// that other hair lies behind the point in its texel, `1 − exp(−τ_behind)`
    /// with `τ_behind` the optical depth from `own` beyond the point — the
    /// receiving hair's own thickness — and a depth step of the layers (where its
    /// own deposit has risen) to the texel's last layer (0 outside the view).
    #[allow(clippy::too_many_arguments)]
    pub fn visibility_and_behind(
        &self,
        map: &ShadowMap,
        s: Vec3,
        depth: f32,
        own: f32,
        pattern: &[Vec2],
        bounds: [Vec2; 2],
    ) -> (f32, f32) {
        let beyond = depth + own.max(0.0) + 1.0 / (self.inv_layer_depth * STEPS_PER_LAYER);
        let both = gather(s, pattern, bounds, Vec2::new(1.0, 0.0), |x, y| {
            let Some(index) = texel_index(map, x, y) else {
                return Vec2::new(1.0, 0.0);
            };
            let total = self.cells[(index + 1) * self.layers as usize - 1].optical_depth;
            let before = self.optical_depth_at(map.depths[index].hair, index, beyond);
            Vec2::new(self.transmittance(map, index, depth), -(-(total - before).max(0.0)).exp_m1())
        });
        (both.x, both.y)
    }

    /// The transmittance at `f` (texel units), bilinear between texel centres: one
    /// sample's lookup, which the gathered filter must equal.
    #[cfg(test)]
    fn bilinear(&self, map: &ShadowMap, f: Vec2, depth: f32) -> f32 {
        let f = f - 0.5;
        let cell = floor(f);
        let (x0, y0) = (cell.x as i64, cell.y as i64);
        corners(f - cell)
            .iter()
            .map(|&(dx, dy, weight)| weight * self.texel(map, x0 + dx as i64, y0 + dy as i64, depth))
            .sum()
    }

    /// The transmittance of texel `(x, y)`; 1 outside the view.
    #[inline]
    fn texel(&self, map: &ShadowMap, x: i64, y: i64, depth: f32) -> f32 {
        texel_index(map, x, y).map_or(1.0, |index| self.transmittance(map, index, depth))
    }

    pub fn bytes(&self) -> u64 {
        std::mem::size_of_val(self.cells.as_slice()) as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_layer_rises_where_its_deposits_are() {
        // One deposit 10 steps into a layer: a one-step rise there.
        assert_eq!(rise(100.0, 1000.0, 10_000.0, false), [10, 11]);
        // Deposits spread evenly over steps 0..64: the whole layer.
        let (w, m1, m2) = (0..64).map(f64::from).fold((0.0, 0.0, 0.0), |(w, a, b), q| (w + 1.0, a + q, b + q * q));
        let [lo, hi] = rise(w, m1, m2, false);
        assert!(lo == 0 && (63..=64).contains(&hi), "{lo}..{hi}");
        // The last layer may reach beyond one layer; no deposit: even.
        assert_eq!(rise(1.0, 300.0, 90_000.0, true), [300, 301]);
        assert_eq!(rise(0.0, 0.0, 0.0, false), [0, 64]);
    }

    #[test]
    fn the_series_matches_the_logarithm() {
        for k in 1..1000 {
            let a = k as f32 / 1000.0;
            let exact = -(1.0 - f64::from(a.min(MAX_ALPHA))).ln();
            let got = f64::from(optical_depth(a));
            assert!((got - exact).abs() <= 0.001 * exact, "α {a}: {got} vs {exact}");
        }
    }

    #[test]
    fn gathered_filtering_equals_one_lookup_per_sample() {
        use crate::render::raster::{Projection, View};
        use crate::render::shadow::TexelDepths;
        let view = View {
            view_from_render: glam::Mat4::IDENTITY,
            projection: Projection::Orthographic { scale: 1.0, center: Vec2::ZERO },
            width: 12,
            height: 9,
            near: 0.0,
        };
        let n = 12 * 9;
        // Hair at depth 1 with texel-varying optical depth; a wall at depth 5 on the right.
        let hair_depth = vec![1.0; n];
        let scene_depth: Vec<f32> = (0..n).map(|i| if i % 12 > 8 { 5.0 } else { f32::INFINITY }).collect();
        let depths = scene_depth.iter().zip(&hair_depth).map(|(&scene, &hair)| TexelDepths { scene, hair }).collect();
        let map = ShadowMap { view, composite: hair_depth.clone(), depths };
        let opacity = OpacityMap {
            layers: 2,
            inv_layer_depth: 1.0,
            cells: (0..n)
                .flat_map(|i| [0.1 * (i % 7) as f32, 0.3 * (i % 5) as f32])
                .map(|optical_depth| Layer { optical_depth, rise: [0, 64] })
                .collect(),
        };
        let pattern = crate::render::shadow::vogel_disc(16, 1.5);
        for (x, y, z) in [(5.3, 4.7, 2.5), (0.2, 0.1, 1.5), (11.9, 8.8, 6.0), (9.5, 4.5, 4.0)] {
            let s = Vec3::new(x, y, 0.0);
            let one_by_one: f32 =
                pattern.iter().map(|o| opacity.bilinear(&map, Vec2::new(x, y) + *o, z)).sum::<f32>() / 16.0;
            let gathered = opacity.visibility(&map, s, z, &pattern, pattern_bounds(&pattern));
            assert!((gathered - one_by_one).abs() < 1e-5, "({x}, {y}, {z}): {gathered} vs {one_by_one}");
        }
    }

    #[test]
    fn optical_depth_interpolates_between_layer_boundaries() {
        // Layer 0 rises evenly, layer 1 over its middle half, the last over two layers.
        let m = OpacityMap {
            layers: 3,
            inv_layer_depth: 1.0,
            cells: [(0.5, [0, 64]), (1.5, [16, 48]), (2.0, [0, 128])]
                .map(|(optical_depth, rise)| Layer { optical_depth, rise })
                .to_vec(),
        };
        let z0 = 10.0;
        assert_eq!(m.optical_depth_at(z0, 0, 9.0), 0.0);
        assert_eq!(m.optical_depth_at(z0, 0, 10.0), 0.0);
        assert!((m.optical_depth_at(z0, 0, 10.5) - 0.25).abs() < 1e-6);
        assert!((m.optical_depth_at(z0, 0, 11.1) - 0.5).abs() < 1e-6);
        assert!((m.optical_depth_at(z0, 0, 11.5) - 1.0).abs() < 1e-6);
        assert!((m.optical_depth_at(z0, 0, 11.9) - 1.5).abs() < 1e-6);
        assert!((m.optical_depth_at(z0, 0, 12.5) - 1.625).abs() < 1e-6);
        assert!((m.optical_depth_at(z0, 0, 13.5) - 1.875).abs() < 1e-6);
        assert_eq!(m.optical_depth_at(z0, 0, 100.0), 2.0);
        assert_eq!(m.optical_depth_at(f32::INFINITY, 0, 100.0), 0.0);
    }
}
