//! The shadow pass: one composite depth buffer per light, hair and scene combined.
//!
//! Input: the [`FrameSetup`] (objects, hair layers, lights in render space) and each
//! light's shadow settings. Output: a [`LightShadow`] per shadowed light: one view
//! (directional: orthographic; spot and point: perspective) or six (a point light
//! inside what it lights gets a cube), each with the scene's depth, the hair's depth
//! and their per-texel minimum, the composite buffer of LeBlanc et al.
//! [`LightShadow::visibility`] is percentage-closer filtering (Reeves et al. 1987)
//! of a point's light-space depth against the composite buffer.
//!
//! Fitting: a view covers the *receivers* the camera can see — the hair, the bounded
//! objects, and the part of each plane inside the camera frustum — and reaches back
//! to every caster towards the light, so texels are not spent on ground nobody sees.
//!
//! Stages: [`fit_views`], the scene's depth per band of rows, then the hair
//! ([`hair`]: its depth and, for deep opacity maps, its [`opacity`] layers).
//!
//! Invariants: the buffers depend only on the geometry, never on thread count —
//! every band of rows is one worker's. For binary buffers hair is drawn one texel
//! wide (its radius is far below a texel in every scene we know); deep opacity
//! maps take each hair's exact crossings and width. Every offset of a lookup is
//! scale-free: a number of texel footprints at the point ([`DepthBias`]), a
//! surface's normal offset in texels, a hair's own radius ([`Receiver`]).
//! Cost: O(triangles × bands) for the scene, O(segment length in texels) per hair
//! segment.

mod hair;
pub mod opacity;

use crate::geom::{Bounds, floor_i64};
use crate::render::frustum::{chunk_reaches_view, in_camera_view};
use crate::render::raster::{BinnedTriangles, Projection, View};
use crate::render::setup::FrameSetup;
use crate::scene::ShadowSettings;
use crate::shading::LightSource;
use glam::{Mat4, Vec2, Vec3, Vec4};
use opacity::{Layering, OpacityMap};
use rayon::prelude::*;

/// Depth of an empty texel.
pub const EMPTY: f32 = f32::INFINITY;

/// One shadow view of a light and its buffers.
pub struct ShadowMap {
    pub view: View,
    /// Per texel, the depths of the hairless scene and of the nearest hair.
    pub depths: Vec<TexelDepths>,
    /// Per-texel minimum of the two.
    pub composite: Vec<f32>,
}

/// A shadow texel's two depths, side by side so that a deep opacity lookup reads
/// both from one cache line (measured: two separate planes were two misses per
/// texel, the lookups' hottest loads).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TexelDepths {
    /// Depth of the hairless scene.
    pub scene: f32,
    /// Depth of the nearest hair.
    pub hair: f32,
}

/// The shadow of one light: its maps and its filter.
pub struct LightShadow {
    pub maps: Vec<ShadowMap>,
    pub bias: DepthBias,
    /// Percentage-closer sample offsets in texels, and their bounds.
    pub pattern: Vec<Vec2>,
    pub pattern_bounds: [Vec2; 2],
    /// Deep opacity maps, one per map, when the light's technique asks for them.
    pub opacity: Vec<OpacityMap>,
}

/// What a shadow lookup is for, so that it does not shadow itself.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Receiver {
    /// A point of a surface with its unit normal and the unit direction to the light.
    Surface { normal: Vec3, to_light: Vec3 },
    /// A point on a hair's axis and the hair's radius (render units). Measured
    /// and rejected: clearing the strand's own depth slope across the filter
    /// footprint as well (paper scene +2.9 → +5.9 % too bright, harolongo −2.2 →
    /// 0.0 %, shadow RMSE 0.0264 → 0.0281 and 0.0308 → 0.0311).
    Hair { radius: f32 },
}

/// How far a lookup moves towards the light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DepthBias {
    /// Texel footprints at the point's depth: scale-free.
    Texels(f32),
    /// Scene (render) units: the paper's bias.
    Units(f32),
}

impl DepthBias {
    pub fn of(settings: &ShadowSettings) -> DepthBias {
        settings.bias.map_or(DepthBias::Texels(settings.bias_texels), DepthBias::Units)
    }

    /// The bias in render units for a lookup at view depth `z` of `view`.
    #[inline]
    fn at(self, view: &View, z: f32) -> f32 {
        match self {
            DepthBias::Texels(k) => k * view.texel_size(z),
            DepthBias::Units(b) => b,
        }
    }
}

/// Counts of the shadow pass, for the stats.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct ShadowStats {
    pub maps: u32,
    pub texels: u64,
    pub hair_segments: u64,
    pub triangles: u64,
    pub bytes: u64,
    /// Chunks a light view did not need, summed over views.
    pub chunks_culled: u64,
    /// Lights with shadows off (no pass at all).
    pub lights_without_shadows: u32,
}

/// What a shadow view is fitted to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Receivers<'a> {
    /// The receivers the camera sees — the hair the cull stage kept (`hair`), the
    /// objects it may see (`objects`), planes clipped to the frustum: the sharpest
    /// buffers for one frame.
    Visible { hair: &'a Bounds, objects: &'a [bool] },
    /// Whole receivers, whatever the camera sees: the buffers do not depend on the
    /// camera, so a sequence can reuse them while the camera moves
    /// ([`crate::render::reuse`]).
    Scene,
}

/// Builds the shadow of every light; `None` where shadows are off. The views are
/// fitted to `receivers`. With `cull_casters`, a chunk that cannot write a texel
/// any receiver looks at is not drawn (binary buffers come out the same; opacity
/// layers lose only what such hair, beyond the farthest receiver, adds to the
/// moments of the layer it shares with one).
pub fn build(
    setup: &FrameSetup<'_>,
    settings: &[ShadowSettings],
    receivers: Receivers<'_>,
    cull_casters: bool,
    stats: &mut ShadowStats,
) -> Result<Vec<Option<LightShadow>>, crate::ingest::format::FormatError> {
    let interest = interest(setup, &receivers);
    let mut out = Vec::new();
    for (light, s) in setup.lights.iter().zip(settings) {
        if !s.enabled || interest.casters.is_empty() || interest.receivers.is_empty() {
            stats.lights_without_shadows += u32::from(!s.enabled);
            out.push(None);
            continue;
        }
        let mut maps = Vec::new();
        let mut opacity = Vec::new();
        let bias = DepthBias::of(s);
        let layering = (s.technique == crate::scene::ShadowTechnique::Opacity).then(|| Layering::of(setup, s));
        for view in fit_views(light, s.resolution, &interest) {
            let far = cull_casters.then(|| receivers_far(&view, &interest.receivers, bias));
            let (map, o) = draw_map(setup, view, far, layering, stats)?;
            stats.maps += 1;
            stats.texels += map.composite.len() as u64;
            stats.bytes += 3 * 4 * map.composite.len() as u64;
            if let Some(o) = o {
                stats.bytes += o.bytes();
                opacity.push(o);
            }
            maps.push(map);
        }
        let pattern = vogel_disc(s.samples, s.filter_radius);
        let pattern_bounds = opacity::pattern_bounds(&pattern);
        out.push(Some(LightShadow { maps, bias, pattern, pattern_bounds, opacity }));
    }
    Ok(out)
}

/// `n` offsets spread evenly over a disc of `radius` (Vogel's golden-angle spiral).
pub fn vogel_disc(n: u32, radius: f32) -> Vec<Vec2> {
    if n <= 1 || radius == 0.0 {
        return vec![Vec2::ZERO];
    }
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    (0..n)
        .map(|i| {
            let r = radius * ((i as f32 + 0.5) / n as f32).sqrt();
            let a = i as f32 * golden;
            Vec2::new(r * a.cos(), r * a.sin())
        })
        .collect()
}

impl LightShadow {
    /// The fraction of the filter footprint around `p` (render space) that sees
    /// the light: 1 lit, 0 in full shadow. The lookup moves towards the light by the
    /// bias, and by what the receiver needs to miss itself ([`Receiver`]).
    pub fn visibility(&self, p: Vec3, receiver: Receiver) -> f32 {
        let Some((index, map, s, depth)) = self.lookup(p, receiver) else {
            return 1.0;
        };
        match self.opacity.get(index) {
            Some(opacity) => opacity.visibility(map, s, depth, &self.pattern, self.pattern_bounds),
            None => self.binary_visibility(map, s, depth),
        }
    }

    /// Percentage-closer filtering of the binary buffer at screen position `s`.
    fn binary_visibility(&self, map: &ShadowMap, s: Vec3, depth: f32) -> f32 {
        let view = &map.view;
        let (w, h) = (i64::from(view.width), i64::from(view.height));
        let mut lit = 0u32;
        for o in &self.pattern {
            let x = floor_i64(s.x + o.x);
            let y = floor_i64(s.y + o.y);
            if x < 0 || y < 0 || x >= w || y >= h || depth <= map.composite[(y * w + x) as usize] {
                lit += 1;
            }
        }
        lit as f32 / self.pattern.len() as f32
    }

    /// [`LightShadow::visibility`] and the chance that hair lies behind the point,
    /// away from the light ([`OpacityMap::visibility_and_behind`]); a binary buffer
    /// knows nothing of what is behind its first hair and gives 1.
    pub fn visibility_and_behind(&self, p: Vec3, receiver: Receiver) -> (f32, f32) {
        let Some((index, map, s, depth)) = self.lookup(p, receiver) else {
            return (1.0, 0.0);
        };
        let Some(opacity) = self.opacity.get(index) else {
            return (self.binary_visibility(map, s, depth), 1.0);
        };
        // The receiving hair itself lies behind its lookup (made on its near side);
        // it is no neighbour to scatter back from.
        let own = match receiver {
            Receiver::Hair { radius } => 2.0 * radius,
            Receiver::Surface { .. } => 0.0,
        };
        opacity.visibility_and_behind(map, s, depth, own, &self.pattern, self.pattern_bounds)
    }

    /// A key that orders lookups by the texels they read: the map that sees `p`,
    /// then the Morton order of the block of its view it projects into, the view
    /// cut into 128 × 128 blocks (8 × 8 texels at 1024²); below
    /// [`LightShadow::texel_order_keys`]. Lookups in key order revisit cache
    /// lines; the key orders only, every lookup is the same whatever the order.
    pub fn texel_order(&self, p: Vec3) -> u32 {
        let Some((index, map)) = self.pick(p) else {
            return 0;
        };
        let view = &map.view;
        let s = view.to_screen(view.view_from_render.transform_point3(p));
        // NaN is block 0.
        let block =
            |x: f32, size: u32| (x * (ORDER_BLOCKS as f32 / size as f32)).clamp(0.0, ORDER_BLOCKS as f32 - 1.0) as u32;
        let (bx, by) = (block(s.x, view.width), block(s.y, view.height));
        (index as u32) << (2 * ORDER_BITS) | morton_spread(bx) | morton_spread(by) << 1
    }

    /// The number of keys [`LightShadow::texel_order`] gives.
    pub fn texel_order_keys(&self) -> usize {
        self.maps.len() * ORDER_KEYS_PER_MAP
    }

    /// Where a lookup for `p` goes: the map (and its index), the screen position in
    /// it and the biased depth; `None` where no map sees the point.
    fn lookup(&self, p: Vec3, receiver: Receiver) -> Option<(usize, &ShadowMap, Vec3, f32)> {
        let (index, map) = self.pick(p)?;
        let view = &map.view;
        let mut q = view.view_from_render.transform_point3(p);
        let mut own = 0.0;
        match receiver {
            Receiver::Surface { normal, to_light } => {
                // Moved along the normal by a texel and a half, more at grazing light
                // (where a texel spans more depth), against acne. Measured and
                // rejected: the filter's reach (2.5 texels at the defaults) — no
                // acne less, the ratboy scene's shadow error 4 % larger.
                let slope = 1.0 / normal.dot(to_light).abs().max(0.1);
                let offset = normal * (1.5 * slope * view.texel_size(q.z));
                q = view.view_from_render.transform_point3(p + offset);
            }
            // A hair's own axis lies its radius behind its near side.
            Receiver::Hair { radius } => own = radius,
        }
        if q.z <= view.near || !q.is_finite() {
            return None;
        }
        let s = view.to_screen(q);
        Some((index, map, s, q.z - self.bias.at(view, q.z) - own))
    }

    /// The map whose view axis points most directly at `p` (the only one, or a cube face).
    fn pick(&self, p: Vec3) -> Option<(usize, &ShadowMap)> {
        self.maps.iter().enumerate().max_by(|(_, a), (_, b)| {
            let za = a.view.view_from_render.transform_point3(p);
            let zb = b.view.view_from_render.transform_point3(p);
            (za.z / za.length()).total_cmp(&(zb.z / zb.length()))
        })
    }
}

/// Blocks a side of a view in the lookups' order ([`LightShadow::texel_order`]).
const ORDER_BITS: u32 = 7;
const ORDER_BLOCKS: u32 = 1 << ORDER_BITS;
/// The keys of the lookups' order per map.
pub const ORDER_KEYS_PER_MAP: usize = 1 << (2 * ORDER_BITS);

/// The bits of a 7-bit `x` spread to the even bits of the result.
fn morton_spread(x: u32) -> u32 {
    let mut x = x & (ORDER_BLOCKS - 1);
    x = (x | x << 4) & 0x0f0f_0f0f;
    x = (x | x << 2) & 0x3333_3333;
    (x | x << 1) & 0x5555_5555
}

/// What a light's views must cover, in render space.
struct Interest {
    /// What the camera sees: hair, bounded objects, planes clipped to the frustum.
    receivers: Bounds,
    /// Hair and bounded objects: only they are fitted, since a point outside every
    /// fitted caster's shadow is lit whatever the buffer says. Planes still draw
    /// into the buffers, but a plane's shadow outside the fitted region is lost.
    casters: Bounds,
    /// Everything, planes included: sets the depth range.
    all: Bounds,
}

fn interest(setup: &FrameSetup<'_>, fit: &Receivers<'_>) -> Interest {
    let (visible_hair, visible_objects) = match fit {
        Receivers::Visible { hair, objects } => (**hair, Some(*objects)),
        Receivers::Scene => (setup.hair.iter().fold(Bounds::EMPTY, |b, h| b.union(&h.bounds())), None),
    };
    let mut receivers = visible_hair;
    let mut casters = Bounds::EMPTY;
    let mut all = Bounds::EMPTY;
    for h in &setup.hair {
        casters = casters.union(&h.bounds());
    }
    for (i, o) in setup.objects.iter().enumerate() {
        all = all.union(&o.bounds);
        if !o.is_plane {
            casters = casters.union(&o.bounds);
            continue;
        }
        if visible_objects.is_none() {
            receivers = receivers.union(&o.bounds);
            continue;
        }
        if visible_objects.is_none_or(|v| v[i]) {
            receivers = receivers.union(&in_camera_view(setup, o));
        }
    }
    for (i, o) in setup.objects.iter().enumerate().filter(|(_, o)| !o.is_plane) {
        if visible_objects.is_none_or(|v| v[i]) {
            receivers = receivers.union(&o.bounds);
        }
    }
    Interest { receivers, casters, all: all.union(&receivers).union(&casters) }
}

/// The farthest depth of a receiver in `view`, plus a margin for the bias and the
/// normal offset of surface lookups.
fn receivers_far(view: &View, receivers: &Bounds, bias: DepthBias) -> f32 {
    let b = receivers.transformed(&view.view_from_render);
    b.max.z + bias.at(view, b.max.z) + 0.02 * (b.max.z - b.min.z).abs() + 4.0 * view.texel_size(b.max.z)
}

/// A rotation whose +z is `forward`, placed at `eye`.
fn look_along(eye: Vec3, forward: Vec3) -> Mat4 {
    let f = forward.normalize();
    let up = if f.y.abs() < 0.99 { Vec3::Y } else { Vec3::X };
    let r = f.cross(up).normalize();
    let u = r.cross(f);
    let rot = Mat4::from_cols(
        Vec4::new(r.x, u.x, f.x, 0.0),
        Vec4::new(r.y, u.y, f.y, 0.0),
        Vec4::new(r.z, u.z, f.z, 0.0),
        Vec4::W,
    );
    rot * Mat4::from_translation(-eye)
}

/// The views that cover the casters' shadows on the receivers, from `light`.
fn fit_views(light: &LightSource, res: u32, interest: &Interest) -> Vec<View> {
    let center = Vec2::splat(res as f32 * 0.5);
    let casters = &interest.casters;
    match *light {
        LightSource::Directional { direction, .. } => {
            let rot = look_along(Vec3::ZERO, direction);
            let r = interest.receivers.transformed(&rot);
            let c = casters.transformed(&rot);
            // Only where a caster's shadow column meets a receiver can a point be shadowed.
            let lo = r.min.truncate().max(c.min.truncate());
            let hi = r.max.truncate().min(c.max.truncate()).max(lo);
            let extent = (hi - lo).max_element().max(c.extent().max_element() * 1e-3).max(1e-20);
            let margin = extent * 0.02;
            let z0 = interest.all.transformed(&rot).min.z.max(c.min.z - extent) - margin;
            let mid = (lo + hi) * 0.5;
            let view_from_render = Mat4::from_translation(-Vec3::new(mid.x, mid.y, z0)) * rot;
            vec![View {
                view_from_render,
                projection: Projection::Orthographic { scale: res as f32 / (extent + 2.0 * margin), center },
                width: res,
                height: res,
                near: 0.0,
            }]
        }
        LightSource::Spot { position, direction, cos_outer, .. } => {
            let cone = cos_outer.clamp(-1.0, 1.0).acos();
            let half = max_angle(position, direction, casters).min(cone);
            vec![perspective_view(position, direction, half * 1.02 + 1e-3, res, casters)]
        }
        LightSource::Point { position, .. } => {
            let axis = (casters.center() - position).normalize_or(Vec3::NEG_Y);
            let half = max_angle(position, axis, casters);
            if casters.grown(casters.extent().max_element() * 0.01).contains(position) || half > 1.1 {
                [Vec3::X, Vec3::NEG_X, Vec3::Y, Vec3::NEG_Y, Vec3::Z, Vec3::NEG_Z]
                    .into_iter()
                    .map(|axis| perspective_view(position, axis, 47.5f32.to_radians(), res, casters))
                    .collect()
            } else {
                vec![perspective_view(position, axis, half * 1.02 + 1e-3, res, casters)]
            }
        }
    }
}

/// The largest angle between `axis` and a corner of `b` seen from `eye`.
fn max_angle(eye: Vec3, axis: Vec3, b: &Bounds) -> f32 {
    let axis = axis.normalize();
    b.corners().iter().map(|c| (*c - eye).normalize_or(axis).dot(axis).clamp(-1.0, 1.0).acos()).fold(0.0, f32::max)
}

fn perspective_view(eye: Vec3, axis: Vec3, half: f32, res: u32, receivers: &Bounds) -> View {
    let half = half.clamp(1e-4, 85f32.to_radians());
    let distance = (receivers.center() - eye).length().max(receivers.extent().length());
    View {
        view_from_render: look_along(eye, axis),
        projection: Projection::Perspective {
            focal: res as f32 * 0.5 / half.tan(),
            center: Vec2::splat(res as f32 * 0.5),
        },
        width: res,
        height: res,
        near: distance * 1e-4,
    }
}

trait Contains {
    fn contains(&self, p: Vec3) -> bool;
}

impl Contains for Bounds {
    fn contains(&self, p: Vec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }
}

/// Rows per band of parallel scene rasterization.
const BAND_ROWS: u32 = 32;

/// Draws one view: the scene's depth, and the hair's depth and opacity
/// ([`hair::draw`]).
fn draw_map(
    setup: &FrameSetup<'_>,
    view: View,
    cull_beyond: Option<f32>,
    layering: Option<Layering>,
    stats: &mut ShadowStats,
) -> Result<(ShadowMap, Option<OpacityMap>), crate::ingest::format::FormatError> {
    let (w, h) = (view.width as usize, view.height as usize);
    let mut scene_depth = vec![EMPTY; w * h];
    let meshes: Vec<_> =
        setup.objects.iter().map(|o| (o.positions.as_slice(), o.triangles.triangles.as_slice())).collect();
    let bins = BinnedTriangles::new(&view, &meshes, BAND_ROWS);
    scene_depth.par_chunks_mut(w * BAND_ROWS as usize).enumerate().for_each(|(band, rows)| {
        let y0 = band as u32 * BAND_ROWS;
        let y1 = (y0 + BAND_ROWS).min(view.height);
        bins.rasterize_band(&view, band, y0..y1, |x, y, d, _, _, _| {
            let texel = &mut rows[(y - y0) as usize * w + x as usize];
            *texel = texel.min(d);
        });
    });
    stats.triangles += setup.objects.iter().map(|o| o.triangles.triangles.len() as u64).sum::<u64>();
    let mut work: Vec<(usize, usize)> = Vec::new();
    for (l, hair) in setup.hair.iter().enumerate() {
        let before = work.len();
        work.extend(
            (0..hair.chunk_bounds.len())
                .filter(|&c| cull_beyond.is_none_or(|far| chunk_reaches_view(&view, &hair.chunk_bounds[c], far)))
                .map(|c| (l, c)),
        );
        stats.chunks_culled += (hair.chunk_bounds.len() - (work.len() - before)) as u64;
    }
    let hair = hair::draw(setup, &view, &work, layering)?;
    stats.hair_segments += hair.segments;
    let composite = scene_depth.iter().zip(&hair.depth).map(|(a, b)| a.min(*b)).collect();
    let depths = scene_depth.iter().zip(&hair.depth).map(|(&scene, &hair)| TexelDepths { scene, hair }).collect();
    Ok((ShadowMap { view, depths, composite }, hair.opacity))
}

impl ShadowMap {
    /// NDC from view space (x, y in [-1, 1] across the buffer after the divide by
    /// w), the `worldToNDC` convention of [`crate::camera::Camera::ndc_from_world`].
    pub fn ndc_from_view(&self) -> glam::DMat4 {
        use glam::{DMat4, DVec4};
        let half = f64::from(self.view.width) * 0.5;
        match self.view.projection {
            Projection::Perspective { focal, .. } => {
                let s = f64::from(focal) / half;
                let n = f64::from(self.view.near);
                DMat4::from_cols(
                    DVec4::new(s, 0.0, 0.0, 0.0),
                    DVec4::new(0.0, s, 0.0, 0.0),
                    DVec4::new(0.0, 0.0, 1.0, 1.0),
                    DVec4::new(0.0, 0.0, -n, 0.0),
                )
            }
            Projection::Orthographic { scale, .. } => {
                DMat4::from_diagonal(DVec4::new(f64::from(scale) / half, f64::from(scale) / half, 1.0, 1.0))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vogel_disc_stays_inside_its_radius_and_is_centred() {
        let p = vogel_disc(64, 2.0);
        assert_eq!(p.len(), 64);
        assert!(p.iter().all(|o| o.length() <= 2.0 + 1e-5));
        let mean = p.iter().copied().sum::<Vec2>() / 64.0;
        assert!(mean.length() < 0.1, "{mean}");
    }

    #[test]
    fn clipping_keeps_the_inside_half() {
        let square = [
            Vec3::new(-1.0, -1.0, 0.0),
            Vec3::new(1.0, -1.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(-1.0, 1.0, 0.0),
        ];
        let half = crate::render::frustum::clip_polygon(&square, Vec4::new(1.0, 0.0, 0.0, 0.0));
        let max_x = half.iter().map(|p| p.x).fold(f32::MIN, f32::max);
        let min_x = half.iter().map(|p| p.x).fold(f32::MAX, f32::min);
        assert_eq!((min_x, max_x), (0.0, 1.0));
        assert_eq!(half.len(), 4);
    }
}
