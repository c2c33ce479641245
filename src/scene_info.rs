//! `hairblend info`: what a scene holds, resolved — the camera (framed or given),
//! the lights (given or the default rig), every hair layer's counts and world box,
//! the objects and the box of everything, and the memory its settings plan for a
//! still at the default budget — as text for people or JSON for tools.

use hairblend::scene::framing::{self, SceneBox};
use hairblend::scene::{AnimatedScene, LightKind, ShadowTechnique};
use serde::Serialize;
use std::fmt::{self, Display, Write as _};

#[derive(Serialize)]
pub struct SceneInfo {
    scene: String,
    animation: Option<AnimationInfo>,
    camera: CameraInfo,
    ambient: [f32; 3],
    background: [f32; 4],
    lights: Vec<LightInfo>,
    hair: Vec<HairInfo>,
    objects: Vec<ObjectInfo>,
    /// The world box of every hair layer and object (planes included).
    bounds: Option<BoxInfo>,
    /// What loading chose or noticed, as printed on stderr by `render`.
    notices: Vec<String>,
    memory: MemoryInfo,
}

/// The memory plan of rendering the scene as a still with the default settings
/// ([`hairblend::render::footprint`]).
#[derive(Serialize)]
struct MemoryInfo {
    /// Bytes the settings size at the frame's peak, and the stage of that peak.
    peak_bytes: u64,
    peak_stage: hairblend::memory::plan::Stage,
    /// The default budget, and what the settings may take with it.
    budget_bytes: u64,
    limit_bytes: u64,
    /// The largest items alive at the peak: what, whose, bytes.
    largest: Vec<(String, u64)>,
}

#[derive(Serialize)]
struct AnimationInfo {
    start: u32,
    end: u32,
    fps: f64,
}

#[derive(Serialize)]
struct CameraInfo {
    origin: [f64; 3],
    target: [f64; 3],
    up: [f64; 3],
    fov_y_deg: f64,
    width: u32,
    height: u32,
    /// Whether the camera was framed (the scene gave no origin and target).
    framed: bool,
}

#[derive(Serialize)]
struct LightInfo {
    name: String,
    kind: &'static str,
    position: Option<[f64; 3]>,
    direction: Option<[f64; 3]>,
    intensity: [f32; 3],
    /// `None`: casts no shadow.
    shadow: Option<String>,
}

#[derive(Serialize)]
struct HairInfo {
    name: String,
    file: String,
    strands: u64,
    points: u64,
    segments: u64,
    chunks: u32,
    radius: [f32; 2],
    bounds: Option<BoxInfo>,
}

#[derive(Serialize)]
struct ObjectInfo {
    name: String,
    triangles: usize,
    bounds: Option<BoxInfo>,
}

#[derive(Serialize, Clone, Copy)]
struct BoxInfo {
    min: [f64; 3],
    max: [f64; 3],
    diagonal: f64,
}

impl BoxInfo {
    fn of(b: &SceneBox) -> Option<BoxInfo> {
        (!b.is_empty()).then(|| BoxInfo { min: b.min.to_array(), max: b.max.to_array(), diagonal: b.diagonal() })
    }
}

impl SceneInfo {
    /// The information of `animated` at its first frame.
    pub fn of(animated: &AnimatedScene) -> Result<SceneInfo, String> {
        let scene = animated.scene_at(animated.first_frame()).map_err(|e| e.to_string())?;
        let c = &scene.camera;
        let framed = animated.notices().iter().any(|n| matches!(n, hairblend::scene::Notice::FramedCamera { .. }));
        let mut all = SceneBox::EMPTY;
        let hair = scene
            .hair
            .iter()
            .map(|h| {
                let hd = h.file.header();
                let b = framing::hair_box(&h.file, &h.world_from_hair);
                all = all.union(&b);
                HairInfo {
                    name: h.name.clone(),
                    file: h.file.path().display().to_string(),
                    strands: hd.strand_count,
                    points: hd.point_count,
                    segments: hd.segment_count,
                    chunks: hd.chunk_count,
                    radius: [hd.min_radius * h.radius_scale, hd.max_radius * h.radius_scale],
                    bounds: BoxInfo::of(&b),
                }
            })
            .collect();
        let objects = scene
            .objects
            .iter()
            .map(|o| {
                let b = framing::mesh_box(&o.mesh, &o.world_from_object);
                all = all.union(&b);
                ObjectInfo { name: o.name.clone(), triangles: o.mesh.triangles.len(), bounds: BoxInfo::of(&b) }
            })
            .collect();
        let settings = hairblend::render::RenderSettings::default();
        let threads = rayon::current_num_threads();
        let plan = hairblend::render::footprint(&scene, &settings, threads, hairblend::render::FrameUse::Streamed);
        let memory = MemoryInfo {
            peak_bytes: plan.peak_bytes,
            peak_stage: plan.peak_stage,
            budget_bytes: settings.mem_budget,
            limit_bytes: hairblend::memory::plan::Footprint::limit(settings.mem_budget),
            largest: plan.largest(3).into_iter().map(|i| (i.to_string(), i.bytes)).collect(),
        };
        Ok(SceneInfo {
            scene: scene.source.display().to_string(),
            animation: animated.animation().map(|a| AnimationInfo { start: a.start, end: a.end, fps: a.fps }),
            camera: CameraInfo {
                origin: c.origin.to_array(),
                target: c.target.to_array(),
                up: c.up.to_array(),
                fov_y_deg: c.fov_y_deg,
                width: c.width,
                height: c.height,
                framed,
            },
            ambient: scene.ambient.to_array(),
            background: scene.background,
            lights: scene.lights.iter().map(light_info).collect(),
            hair,
            objects,
            bounds: BoxInfo::of(&all),
            notices: animated.notices().iter().map(std::string::ToString::to_string).collect(),
            memory,
        })
    }
}

fn light_info(l: &hairblend::scene::Light) -> LightInfo {
    let (kind, position, direction) = match l.kind {
        LightKind::Directional { direction } => ("directional", None, Some(direction.to_array())),
        LightKind::Point { position } => ("point", Some(position.to_array()), None),
        LightKind::Spot { position, direction, .. } => ("spot", Some(position.to_array()), Some(direction.to_array())),
    };
    let s = &l.shadow;
    let shadow = s.enabled.then(|| {
        let technique = match s.technique {
            ShadowTechnique::Opacity => format!("deep opacity maps, {} layers", s.layers),
            ShadowTechnique::Buffer => "binary buffer".into(),
        };
        let bias = s.bias.map_or(format!("{} texels", s.bias_texels), |b| format!("{b} scene units"));
        format!("{}² {technique}, bias {bias}, filter {} texels × {} samples", s.resolution, s.filter_radius, s.samples)
    });
    LightInfo { name: l.name.clone(), kind, position, direction, intensity: l.intensity.to_array(), shadow }
}

/// A vector with few digits, for people.
fn v3(v: [f64; 3]) -> String {
    format!("({:.4}, {:.4}, {:.4})", v[0], v[1], v[2])
}

fn boxed(b: &Option<BoxInfo>) -> String {
    b.map_or("empty".into(), |b| format!("{} .. {} (diagonal {:.4})", v3(b.min), v3(b.max), b.diagonal))
}

impl Display for SceneInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "scene       {}", self.scene)?;
        if let Some(a) = &self.animation {
            writeln!(f, "animation   frames {}-{} at {} fps (values below: frame {})", a.start, a.end, a.fps, a.start)?;
        }
        let c = &self.camera;
        let how = if c.framed { "framed" } else { "given" };
        writeln!(f, "camera      {how}: origin {} → target {}, up {}", v3(c.origin), v3(c.target), v3(c.up))?;
        writeln!(f, "            fov_y {}°, {}×{}", c.fov_y_deg, c.width, c.height)?;
        writeln!(f, "bounds      {}", boxed(&self.bounds))?;
        let [r, g, b] = self.ambient;
        writeln!(f, "ambient     ({r}, {g}, {b}); background {:?}", self.background)?;
        for l in &self.lights {
            let mut place = String::new();
            if let Some(p) = l.position {
                let _ = write!(place, " at {}", v3(p));
            }
            if let Some(d) = l.direction {
                let _ = write!(place, " towards {}", v3(d));
            }
            let [r, g, b] = l.intensity;
            let shadow = l.shadow.as_deref().unwrap_or("no shadow");
            writeln!(f, "light       {}: {}{place}, intensity ({r}, {g}, {b}); {shadow}", l.name, l.kind)?;
        }
        for h in &self.hair {
            writeln!(f, "hair        {}: {}", h.name, h.file)?;
            writeln!(
                f,
                "            {} strands, {} points, {} segments, {} chunks, radius {}..{}",
                h.strands, h.points, h.segments, h.chunks, h.radius[0], h.radius[1]
            )?;
            writeln!(f, "            bounds {}", boxed(&h.bounds))?;
        }
        for o in &self.objects {
            writeln!(f, "object      {}: {} triangles, bounds {}", o.name, o.triangles, boxed(&o.bounds))?;
        }
        let m = &self.memory;
        let size = hairblend::memory::plan::size;
        let fits = if m.peak_bytes <= m.limit_bytes { "within" } else { "OVER" };
        writeln!(
            f,
            "memory      the settings need {} {}, {fits} the {} allowed at the default --mem-budget {}",
            size(m.peak_bytes),
            m.peak_stage.describe(),
            size(m.limit_bytes),
            size(m.budget_bytes)
        )?;
        for (what, bytes) in &m.largest {
            writeln!(f, "            {:>10}  {what}", size(*bytes))?;
        }
        for n in &self.notices {
            writeln!(f, "note        {n}")?;
        }
        Ok(())
    }
}
