//! The reference renderer: supersampled ray tracing of hair as round tubes.
//!
//! Input: a [`Scene`] and [`ReferenceSettings`] (samples per pixel, light radius,
//! bounce limit of physical hair).
//! Output: a [`Frame`] with the fast path's channels, and [`ReferenceStats`].
//!
//! Method: every pixel is box-filtered over `spp` stratified samples (a jittered
//! grid when `spp` is a square, else a jittered Latin hypercube). Each sample's ray
//! meets the hair as round cones — one per segment, radius interpolated, spherical
//! joints ([`intersect::round_cone`]) — and the objects as their exact triangles,
//! through one [`bvh::Bvh`] over segments and one over triangles; the nearest hit is
//! opaque. A hair hit is shaded with Kajiya–Kay (or, for `model = "physical"`, the
//! same far-field fibre as the fast path, [`crate::shading::shade_fibre`], plus
//! the light scattered at up to `max_bounces − 1` more physical fibres, path-traced
//! by [`scatter`] with next event estimation and Russian roulette) and the
//! *segment's* tangent, a
//! surface hit with Lambert + Blinn–Phong and the interpolated normal, both by
//! [`crate::shading`], the fast path's code. Each light's shadow factor is one
//! shadow ray per sample against hair and objects (none for a light whose shadows
//! are disabled, as in the fast path), aimed at a point light or, with
//! `light_radius > 0`, at a point of a disc of that radius facing the shading point
//! (for a directional light the radius is the tangent of the sun's angular radius).
//! So the reference shares the scene, the camera and the lighting model with the
//! fast path and none of its visibility or shadow code.
//!
//! Channels: `rgba` is the mean of the samples' premultiplied colours (a miss takes
//! the background), so alpha counts hits plus background alpha; `hair_alpha` is the
//! fraction of samples whose nearest hit is hair; `hair_depth` the nearest hair
//! depth of any sample; `scene_depth` the objects' depth at the pixel centre, hair
//! ignored (the fast path's plate depth).
//!
//! Invariants: deterministic — sample positions come from a hash of the pixel and
//! sample index, rows are traced independently, so the image is the same on any
//! number of threads; every output value is finite. Shadow rays from a hair start
//! on its axis and skip the segment and its two neighbours (its own tube). Cost:
//! O(spp · (1 + lights) · log segments) rays per pixel; slow by design.

pub mod bvh;
pub mod intersect;
pub mod motion;
pub mod scatter;

use crate::cancel::CancelToken;
use crate::geom::Bounds;
use crate::image::Frame;
use crate::render::setup::{FrameSetup, StrandScratch};
use crate::scene::Scene;
use crate::shading::far_field::FarField;
use crate::shading::{LightSource, Material, shade_fibre, shade_hair, shade_surface};
use bvh::{Bvh, SlabRay};
use glam::{DVec3, Vec3};
use intersect::Ray;
use rayon::prelude::*;
use std::sync::Arc;
use std::time::Instant;

/// How to render the reference.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceSettings {
    /// Samples per pixel (1..=65536).
    pub spp: u32,
    /// Radius of a disc light in scene units (0: point lights).
    pub light_radius: f64,
    /// Worker threads; `None` uses every core.
    pub threads: Option<usize>,
    /// Hair vertices a path from the camera may scatter at on physical fibres
    /// (1..=[`scatter::MAX_BOUNCES`]); 1 is single scattering ([`scatter`]).
    pub max_bounces: u32,
}

impl Default for ReferenceSettings {
    fn default() -> Self {
        ReferenceSettings { spp: 64, light_radius: 0.0, threads: None, max_bounces: scatter::DEFAULT_MAX_BOUNCES }
    }
}

/// Seconds spent building and tracing.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct ReferenceSeconds {
    pub build: f64,
    pub trace: f64,
    pub total: f64,
}

/// What a reference render did.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct ReferenceStats {
    pub width: u32,
    pub height: u32,
    pub spp: u32,
    pub threads: usize,
    pub segments: u64,
    pub triangles: u64,
    pub bvh_nodes: u64,
    pub primary_rays: u64,
    pub shadow_rays: u64,
    pub seconds: ReferenceSeconds,
    /// Output values that were not finite and were replaced (should stay 0).
    pub nonfinite_values: u64,
}

/// An error rendering the reference.
#[derive(Debug, thiserror::Error)]
pub enum ReferenceError {
    #[error(transparent)]
    Hair(#[from] crate::ingest::format::FormatError),
    #[error("spp {spp}: must be 1..=65536")]
    Spp { spp: u32 },
    #[error("light radius {radius}: must be finite and non-negative")]
    LightRadius { radius: f64 },
    #[error("max bounces {bounces}: must be 1..={}", scatter::MAX_BOUNCES)]
    MaxBounces { bounces: u32 },
    /// The worker pool could not be started.
    #[error("cannot start {threads} threads: {source}")]
    ThreadPool { threads: usize, source: rayon::ThreadPoolBuildError },
    /// A motion-blurred reference ([`motion`]) was given no scene.
    #[error("no scene to trace: a blurred frame needs its scenes at one time at least")]
    NoScenes,
    /// The caller's cancel token was set (Ctrl-C): stopped at the next row of pixels.
    #[error("interrupted")]
    Interrupted,
}

/// One hair segment as a round cone, in render space.
#[derive(Clone, Copy, Debug)]
struct Tube {
    a: Vec3,
    b: Vec3,
    ra: f32,
    rb: f32,
    strand: u32,
    /// Segment index within its strand.
    index: u32,
}

#[derive(Clone, Copy, Debug)]
struct Tri {
    p: [Vec3; 3],
    n: [Vec3; 3],
    object: u32,
}

/// What a ray may not hit: its own tube (a hair's shadow ray) or triangle.
#[derive(Clone, Copy, PartialEq)]
enum Skip {
    Strand { strand: u32, index: u32 },
    Triangle(u32),
}

#[derive(Clone, Copy)]
enum Hit {
    Hair { t: f64, tube: u32 },
    Surface { t: f64, tri: u32, u: f64, v: f64 },
}

/// The scene as the reference sees it.
struct World {
    tubes: Vec<Tube>,
    /// Per strand: its material (the file's colour applied where asked).
    strands: Vec<Material>,
    /// Per strand: its layer's physical fibre, where `model = "physical"`.
    fibres: Vec<Option<Arc<FarField>>>,
    tris: Vec<Tri>,
    objects: Vec<Material>,
    hair_bvh: Bvh,
    tri_bvh: Bvh,
    lights: Vec<LightSource>,
    shadowed: Vec<bool>,
    ambient: Vec3,
    background: [f32; 4],
    light_radius: f64,
    /// Hair vertices per path on physical fibres ([`scatter`]).
    max_bounces: u32,
}

/// Renders the reference image of `scene`.
pub fn render(scene: &Scene, settings: &ReferenceSettings) -> Result<(Frame, ReferenceStats), ReferenceError> {
    render_cancellable(scene, settings, &CancelToken::new())
}

/// [`render`], stopping with [`ReferenceError::Interrupted`] at the next row of
/// pixels once `cancel` is set (a reference frame can take hours).
pub fn render_cancellable(
    scene: &Scene,
    settings: &ReferenceSettings,
    cancel: &CancelToken,
) -> Result<(Frame, ReferenceStats), ReferenceError> {
    let (pool, threads) = checked_pool(settings)?;
    pool.install(|| render_on_pool(scene, settings, threads, cancel))
}

/// The settings checked, and the pool of their threads (and its size) to render on.
fn checked_pool(settings: &ReferenceSettings) -> Result<(rayon::ThreadPool, usize), ReferenceError> {
    if !(1..=65536).contains(&settings.spp) {
        return Err(ReferenceError::Spp { spp: settings.spp });
    }
    if !(settings.light_radius.is_finite() && settings.light_radius >= 0.0) {
        return Err(ReferenceError::LightRadius { radius: settings.light_radius });
    }
    if !(1..=scatter::MAX_BOUNCES).contains(&settings.max_bounces) {
        return Err(ReferenceError::MaxBounces { bounces: settings.max_bounces });
    }
    let threads = settings.threads.unwrap_or_else(rayon::current_num_threads).max(1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|source| ReferenceError::ThreadPool { threads, source })?;
    Ok((pool, threads))
}

fn render_on_pool(
    scene: &Scene,
    settings: &ReferenceSettings,
    threads: usize,
    cancel: &CancelToken,
) -> Result<(Frame, ReferenceStats), ReferenceError> {
    let start = Instant::now();
    let setup = FrameSetup::new(scene);
    let world = World::build(&setup, settings.light_radius, settings.max_bounces)?;
    let mut stats = ReferenceStats {
        width: setup.camera.width,
        height: setup.camera.height,
        spp: settings.spp,
        threads,
        segments: world.tubes.len() as u64,
        triangles: world.tris.len() as u64,
        bvh_nodes: (world.hair_bvh.node_count() + world.tri_bvh.node_count()) as u64,
        ..Default::default()
    };
    stats.seconds.build = start.elapsed().as_secs_f64();
    let trace_start = Instant::now();
    let camera = CameraRays::new(&setup);
    let (w, h) = (setup.camera.width, setup.camera.height);
    let rows: Vec<(Vec<PixelOut>, u64)> = (0..h)
        .into_par_iter()
        .map_init(Scratch::default, |scratch, y| {
            let mut shadow_rays = 0u64;
            if cancel.is_cancelled() {
                return (Vec::new(), 0);
            }
            let row = (0..w)
                .map(|x| world.pixel(&camera, x, y, (settings.spp, &|_| true), scratch, &mut shadow_rays))
                .collect();
            (row, shadow_rays)
        })
        .collect();
    if cancel.is_cancelled() {
        return Err(ReferenceError::Interrupted);
    }
    let n = w as usize * h as usize;
    let mut frame = Frame {
        width: w,
        height: h,
        rgba: Vec::with_capacity(n),
        scene_depth: Vec::with_capacity(n),
        hair_alpha: Vec::with_capacity(n),
        hair_depth: Vec::with_capacity(n),
        camera: setup.camera.clone(),
    };
    for (row, shadow_rays) in rows {
        stats.shadow_rays += shadow_rays;
        for p in row {
            frame.rgba.push(p.rgba);
            frame.hair_alpha.push(p.hair_alpha);
            frame.hair_depth.push(p.hair_depth);
            frame.scene_depth.push(p.scene_depth);
        }
    }
    stats.primary_rays = n as u64 * (u64::from(settings.spp) + 1);
    stats.nonfinite_values = crate::image::zero_nonfinite(&mut frame.rgba, &mut frame.hair_alpha);
    stats.seconds.trace = trace_start.elapsed().as_secs_f64();
    stats.seconds.total = start.elapsed().as_secs_f64();
    Ok((frame, stats))
}

impl World {
    fn build(setup: &FrameSetup<'_>, light_radius: f64, max_bounces: u32) -> Result<World, ReferenceError> {
        let mut tubes = Vec::new();
        let mut strands = Vec::new();
        let mut fibres = Vec::new();
        let mut scratch = StrandScratch::default();
        for hair in &setup.hair {
            let layer = hair.layer;
            for chunk in 0..hair.chunk_bounds.len() {
                hair.for_each_strand(chunk, &mut scratch, |s| {
                    let mut material = layer.material;
                    if layer.use_file_colours
                        && let Some(c) = s.colour
                    {
                        material.colour = Vec3::from(c);
                    }
                    let strand = strands.len() as u32;
                    strands.push(material);
                    fibres.push(layer.fibre.clone());
                    for k in 1..s.points.len() {
                        let (a, b) = (s.points[k - 1], s.points[k]);
                        // A zero-length segment has no tangent; its neighbours' end
                        // spheres cover its point (the fast path draws nothing either).
                        if a == b || !(a.is_finite() && b.is_finite()) {
                            continue;
                        }
                        tubes.push(Tube {
                            a,
                            b,
                            ra: s.radii[k - 1].max(0.0),
                            rb: s.radii[k].max(0.0),
                            strand,
                            index: k as u32 - 1,
                        });
                    }
                })?;
            }
        }
        let mut tris = Vec::new();
        let mut objects = Vec::new();
        for (oi, o) in setup.objects.iter().enumerate() {
            objects.push(o.material);
            for t in &o.triangles.triangles {
                let p = t.map(|i| o.positions[i as usize]);
                if !p.iter().all(|v| v.is_finite()) {
                    continue;
                }
                tris.push(Tri { p, n: t.map(|i| o.normals[i as usize]), object: oi as u32 });
            }
        }
        let tube_boxes: Vec<Bounds> = tubes
            .par_iter()
            .map(|t| {
                let mut b = Bounds::EMPTY;
                b.extend(t.a - Vec3::splat(t.ra));
                b.extend(t.a + Vec3::splat(t.ra));
                b.extend(t.b - Vec3::splat(t.rb));
                b.extend(t.b + Vec3::splat(t.rb));
                b
            })
            .collect();
        let tri_boxes: Vec<Bounds> = tris
            .iter()
            .map(|t| {
                let mut b = Bounds::EMPTY;
                t.p.iter().for_each(|p| b.extend(*p));
                b
            })
            .collect();
        let (hair_bvh, tri_bvh) = rayon::join(|| Bvh::build(&tube_boxes), || Bvh::build(&tri_boxes));
        Ok(World {
            tubes,
            strands,
            fibres,
            tris,
            objects,
            hair_bvh,
            tri_bvh,
            lights: setup.lights.clone(),
            shadowed: setup.scene.lights.iter().map(|l| l.shadow.enabled).collect(),
            ambient: setup.ambient,
            background: setup.scene.background,
            light_radius,
            max_bounces,
        })
    }

    fn tube_hit(&self, i: u32, ray: &Ray, t_min: f64, t_max: f64) -> Option<f64> {
        let t = &self.tubes[i as usize];
        intersect::round_cone(ray, t.a.as_dvec3(), t.b.as_dvec3(), f64::from(t.ra), f64::from(t.rb), t_min, t_max)
    }

    fn tri_hit(&self, i: u32, ray: &Ray, t_min: f64, t_max: f64) -> Option<(f64, f64, f64)> {
        let t = &self.tris[i as usize];
        let [p0, p1, p2] = t.p.map(glam::Vec3::as_dvec3);
        intersect::triangle(ray, p0, p1, p2, t_min, t_max)
    }

    fn skipped(&self, skip: Skip, tube: u32) -> bool {
        match skip {
            Skip::Strand { strand, index } => {
                let t = &self.tubes[tube as usize];
                t.strand == strand && t.index.abs_diff(index) <= 1
            }
            Skip::Triangle(_) => false,
        }
    }

    /// The nearest hit in `[t_min, t_max]`, hair and objects (or objects only).
    fn nearest(&self, ray: &Ray, t_min: f64, t_max: f64, with_hair: bool) -> Option<Hit> {
        let slab = slab(ray);
        let mut best: Option<Hit> = None;
        let mut best_t = t_max;
        let f32_bound = |t: f64| {
            if t.is_finite() { (t * (1.0 + 1e-6)) as f32 + 1e-30 } else { f32::INFINITY }
        };
        let mut bound = f32_bound(best_t);
        if with_hair {
            self.hair_bvh.visit(&slab, t_min as f32 * 0.999, &mut bound, |i, bound| {
                if let Some(t) = self.tube_hit(i, ray, t_min, best_t) {
                    best_t = t;
                    best = Some(Hit::Hair { t, tube: i });
                    *bound = f32_bound(t);
                }
                false
            });
        }
        let mut bound = f32_bound(best_t);
        self.tri_bvh.visit(&slab, t_min as f32 * 0.999, &mut bound, |i, bound| {
            if let Some((t, u, v)) = self.tri_hit(i, ray, t_min, best_t) {
                best_t = t;
                best = Some(Hit::Surface { t, tri: i, u, v });
                *bound = f32_bound(t);
            }
            false
        });
        best
    }

    /// Whether anything blocks the ray within `(0, t_max)`.
    fn occluded(&self, ray: &Ray, t_max: f64, skip: Skip) -> bool {
        let slab = slab(ray);
        let mut blocked = false;
        let mut bound = if t_max.is_finite() { t_max as f32 * 1.000_001 } else { f32::INFINITY };
        self.hair_bvh.visit(&slab, 0.0, &mut bound, |i, _| {
            if !self.skipped(skip, i) && self.tube_hit(i, ray, 0.0, t_max).is_some() {
                blocked = true;
            }
            blocked
        });
        if blocked {
            return true;
        }
        let mut bound = if t_max.is_finite() { t_max as f32 * 1.000_001 } else { f32::INFINITY };
        self.tri_bvh.visit(&slab, 0.0, &mut bound, |i, _| {
            if skip != Skip::Triangle(i) && self.tri_hit(i, ray, 0.0, t_max).is_some() {
                blocked = true;
            }
            blocked
        });
        blocked
    }

    /// The shadow factor (0 or 1) of light `l` at `origin`, aimed through the disc
    /// sample `(u1, u2)`.
    fn light_visibility(&self, l: usize, origin: DVec3, skip: Skip, (u1, u2): (f64, f64), count: &mut u64) -> f32 {
        if !self.shadowed[l] {
            return 1.0;
        }
        *count += 1;
        let disc = |axis: DVec3, radius: f64| {
            let (s, t) = axis.any_orthonormal_pair();
            let r = radius * u1.sqrt();
            let phi = std::f64::consts::TAU * u2;
            (s * phi.cos() + t * phi.sin()) * r
        };
        let (dir, t_max) = match self.lights[l] {
            LightSource::Directional { direction, .. } => {
                let w = -direction.as_dvec3().normalize();
                let w = if self.light_radius > 0.0 { (w + disc(w, self.light_radius)).normalize() } else { w };
                (w, f64::INFINITY)
            }
            LightSource::Point { position, .. } | LightSource::Spot { position, .. } => {
                let c = position.as_dvec3();
                let axis = (c - origin).normalize_or(DVec3::Y);
                let q = if self.light_radius > 0.0 { c + disc(axis, self.light_radius) } else { c };
                let d = q - origin;
                let len = d.length();
                if !(len > 0.0 && len.is_finite()) {
                    return 1.0;
                }
                (d / len, len * (1.0 - 1e-9))
            }
        };
        let ray = Ray { origin, dir };
        if self.occluded(&ray, t_max, skip) { 0.0 } else { 1.0 }
    }

    fn pixel(
        &self,
        cam: &CameraRays,
        x: u32,
        y: u32,
        (spp, keep): (u32, &dyn Fn(usize) -> bool),
        scratch: &mut Scratch,
        shadow_rays: &mut u64,
    ) -> PixelOut {
        let key = u64::from(y) << 32 | u64::from(x);
        let n = spp as usize;
        stratified(n, hash(key, 1), &mut scratch.pixel, &mut scratch.perm);
        let lights = self.lights.len();
        scratch.light.clear();
        for l in 0..lights {
            let mut set = Vec::new();
            stratified(n, hash(key, 2 + 2 * l as u64), &mut set, &mut scratch.perm);
            // Shuffle which camera sample gets which light sample (decorrelates them).
            shuffle(&mut set, hash(key, 3 + 2 * l as u64));
            scratch.light.push(set);
        }
        let mut sum = [0.0f64; 4];
        let mut hair_hits = 0u32;
        let mut hair_depth = f64::INFINITY;
        // Motion blur traces a pixel's samples a time at a time (`motion`); the
        // means are over all `n` samples, so the parts add up to the pixel.
        for s in (0..n).filter(|&s| keep(s)) {
            let (jx, jy) = scratch.pixel[s];
            let (ray, dz) = cam.ray(f64::from(x) + jx, f64::from(y) + jy);
            let t_min = cam.near / dz;
            match self.nearest(&ray, t_min, f64::INFINITY, true) {
                None => {
                    for (c, b) in sum.iter_mut().zip(self.background) {
                        *c += f64::from(b);
                    }
                }
                Some(hit) => {
                    let seed = hash(key, PATH_SEED ^ s as u64);
                    let (c, depth, hair) = self.shade(&ray, hit, dz, |l| scratch.light[l][s], seed, shadow_rays);
                    sum[0] += f64::from(c.x);
                    sum[1] += f64::from(c.y);
                    sum[2] += f64::from(c.z);
                    sum[3] += 1.0;
                    if hair {
                        hair_hits += 1;
                        hair_depth = hair_depth.min(depth);
                    }
                }
            }
        }
        let inv = 1.0 / n as f64;
        let (centre, dz) = cam.ray(f64::from(x) + 0.5, f64::from(y) + 0.5);
        let scene_depth = match self.nearest(&centre, cam.near / dz, f64::INFINITY, false) {
            Some(Hit::Surface { t, .. }) => (t * dz) as f32,
            _ => f32::INFINITY,
        };
        PixelOut {
            rgba: sum.map(|v| (v * inv) as f32),
            hair_alpha: (f64::from(hair_hits) * inv) as f32,
            hair_depth: hair_depth as f32,
            scene_depth,
        }
    }

    /// Radiance at a hit, its camera depth, and whether it is hair.
    fn shade(
        &self,
        ray: &Ray,
        hit: Hit,
        dz: f64,
        light_sample: impl Fn(usize) -> (f64, f64),
        seed: u64,
        shadow_rays: &mut u64,
    ) -> (Vec3, f64, bool) {
        let e = (-ray.dir).as_vec3();
        match hit {
            Hit::Hair { t, tube } => {
                let tb = &self.tubes[tube as usize];
                let p = ray.origin + ray.dir * t;
                let (a, b) = (tb.a.as_dvec3(), tb.b.as_dvec3());
                let tangent = (b - a).normalize_or_zero().as_vec3();
                let (_, axis) = intersect::closest_on_segment(a, b, p);
                let skip = Skip::Strand { strand: tb.strand, index: tb.index };
                let m = &self.strands[tb.strand as usize];
                let shadow = |l| self.light_visibility(l, axis, skip, light_sample(l), shadow_rays);
                let c = match self.fibres[tb.strand as usize].as_deref() {
                    None => shade_hair(m, self.ambient, tangent, e, p.as_vec3(), &self.lights, shadow),
                    Some(f) => {
                        let single = shade_fibre(f, self.ambient, tangent, e, p.as_vec3(), &self.lights, shadow);
                        if self.max_bounces > 1 {
                            let first = scatter::Vertex { axis, tangent, wo: e, tube };
                            single + self.multiple_scattering(first, seed, self.max_bounces, shadow_rays)
                        } else {
                            single
                        }
                    }
                };
                (c, t * dz, true)
            }
            Hit::Surface { t, tri, u, v } => {
                let tr = &self.tris[tri as usize];
                let p = ray.origin + ray.dir * t;
                let [p0, p1, p2] = tr.p.map(glam::Vec3::as_dvec3);
                let ng = (p1 - p0).cross(p2 - p0).normalize_or(DVec3::Y);
                let w = 1.0 - u - v;
                let mut n = (tr.n[0] * w as f32 + tr.n[1] * u as f32 + tr.n[2] * v as f32).normalize_or(ng.as_vec3());
                if n.dot(e) < 0.0 {
                    // Two-sided, as the fast path's plate: the side facing the camera is lit.
                    n = -n;
                }
                let size = (p1 - p0).length().max((p2 - p0).length());
                let eps = size * 1e-5 + p.length() * 1e-9;
                let m = &self.objects[tr.object as usize];
                let pf = p.as_vec3();
                let c = shade_surface(m, self.ambient, n, e, pf, &self.lights, |l| {
                    let to_light = self.lights[l].incident(pf).to_light.as_dvec3();
                    let side = if ng.dot(to_light) >= 0.0 { 1.0 } else { -1.0 };
                    self.light_visibility(l, p + ng * (side * eps), Skip::Triangle(tri), light_sample(l), shadow_rays)
                });
                (c, t * dz, false)
            }
        }
    }
}

fn slab(ray: &Ray) -> SlabRay {
    SlabRay::new(ray.origin.as_vec3(), ray.dir.as_vec3())
}

/// Primary rays of the camera in render space (the camera sits at the origin).
struct CameraRays {
    right: DVec3,
    up: DVec3,
    forward: DVec3,
    focal: f64,
    cx: f64,
    cy: f64,
    near: f64,
}

impl CameraRays {
    fn new(setup: &FrameSetup<'_>) -> CameraRays {
        let c = &setup.camera;
        let (right, up, forward) = c.basis();
        CameraRays {
            right,
            up,
            forward,
            focal: c.focal_px(),
            cx: f64::from(c.width) * 0.5,
            cy: f64::from(c.height) * 0.5,
            near: c.near(),
        }
    }

    /// The unit ray through raster point `(x, y)` and `dz`, camera depth per unit `t`.
    fn ray(&self, x: f64, y: f64) -> (Ray, f64) {
        let d = self.right * ((x - self.cx) / self.focal) + self.up * (-(y - self.cy) / self.focal) + self.forward;
        let len = d.length();
        (Ray { origin: DVec3::ZERO, dir: d / len }, 1.0 / len)
    }
}

#[derive(Default)]
struct Scratch {
    pixel: Vec<(f64, f64)>,
    light: Vec<Vec<(f64, f64)>>,
    perm: Vec<(u64, u32)>,
}

struct PixelOut {
    rgba: [f32; 4],
    hair_alpha: f32,
    hair_depth: f32,
    scene_depth: f32,
}

/// The hash word of a sample's path seed (the light samples use 2 + 2l, 3 + 2l).
const PATH_SEED: u64 = 0x9A7E_0000_0000_0000;

/// SplitMix64's finalizer over two words: a deterministic, well-mixed hash.
pub fn hash(a: u64, b: u64) -> u64 {
    crate::hash::mix64(a.wrapping_mul(crate::hash::GOLDEN_GAMMA) ^ b.wrapping_add(0x632B_E59B_D9B4_E019))
}

/// A uniform number in [0, 1) from a hash.
fn unit(h: u64) -> f64 {
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// `n` stratified points in the unit square: a jittered `m × m` grid when `n = m²`,
/// else a jittered Latin hypercube (one point per row and per column stratum).
fn stratified(n: usize, key: u64, out: &mut Vec<(f64, f64)>, perm: &mut Vec<(u64, u32)>) {
    out.clear();
    let m = (n as f64).sqrt().round() as usize;
    if m * m == n {
        for s in 0..n {
            let h = hash(key, s as u64);
            let (i, j) = (s % m, s / m);
            out.push(((i as f64 + unit(h)) / m as f64, (j as f64 + unit(hash(h, 7))) / m as f64));
        }
    } else {
        perm.clear();
        perm.extend((0..n as u32).map(|k| (hash(key ^ 0x5555, u64::from(k)), k)));
        perm.sort_unstable();
        for (s, &(_, k)) in perm.iter().enumerate() {
            let h = hash(key, s as u64);
            out.push(((s as f64 + unit(h)) / n as f64, (f64::from(k) + unit(hash(h, 7))) / n as f64));
        }
    }
}

/// A deterministic Fisher–Yates shuffle.
fn shuffle<T>(v: &mut [T], key: u64) {
    for i in (1..v.len()).rev() {
        let j = (hash(key, i as u64) % (i as u64 + 1)) as usize;
        v.swap(i, j);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stratified_points_fill_every_stratum_once() {
        let mut out = Vec::new();
        let mut perm = Vec::new();
        for n in [16usize, 10] {
            stratified(n, 42, &mut out, &mut perm);
            assert_eq!(out.len(), n);
            let m = (n as f64).sqrt().round() as usize;
            let (cols, rows) = if m * m == n { (m, m) } else { (n, n) };
            let mut seen = vec![0; cols * rows];
            for &(x, y) in &out {
                assert!((0.0..1.0).contains(&x) && (0.0..1.0).contains(&y));
                seen[(y * rows as f64) as usize * cols + (x * cols as f64) as usize] += 1;
            }
            assert!(seen.iter().all(|&s| s <= 1));
            // Every column stratum holds exactly one point.
            for c in 0..cols {
                let k = out.iter().filter(|p| (p.0 * cols as f64) as usize == c).count();
                assert_eq!(k, n / cols);
            }
        }
    }
}
