//! `hairbench tradeoff`: time against error over the fast path's settings.
//!
//! Input: a scene file and [`TradeoffArgs`]. Output, in the output folder:
//! `tradeoff.csv`, `tradeoff.json` (every row, the reference's settings and
//! cost), `tradeoff.svg` (time against the chosen error with the Pareto front),
//! and PNG previews of the reference and of the scene's own settings.
//!
//! Method: the reference ([`hairblend::reference`]) is rendered once and cached under a
//! hash of everything it depends on (scene text, hair bytes, size, spp, light
//! radius); so is an unshadowed reference. Then each [`Setting`] — the scene's own
//! settings, and one knob at a time away from them ([`sweep`]) — is rendered `runs`
//! times; its time is the median wall time of [`hairblend::render::render`], its error
//! is measured against the reference: RGB RMSE and mean FLIP over all pixels and
//! over hair pixels, and the *shadow error*, the RMSE of (render − unshadowed
//! render) against (reference − unshadowed reference), which isolates what the
//! shadow technique contributes, and the mean luminance over hair pixels against the
//! reference's (signed, in percent) (the unshadowed render uses the setting's own
//! level of detail and compositing, so it isolates the shadows there too). Knobs
//! are plain functions from a name to settings, one more arm in [`knob`] each:
//! the shadow buffers (`resolution`, `filter`, `samples`, `bias` in texels),
//! the technique (`technique`: the paper's binary buffer, deep opacity maps;
//! `buffer_bias`: the buffer with 9f3e60c's scene-unit biases), deep opacity maps
//! (`layers`, `layer_depth`: multiples of the automatic depth, `opacity_resolution`), geometry
//! (`subdivide`), tiling (`tile`), level of detail (`lod`: about N layers of
//! coverage per pixel), front-to-back compositing with early termination
//! (`opaque_at`: *under*, a pixel done at that alpha) and the exact skips (`skips`:
//! all off, against the default row's all on — the same image, so the same error,
//! at a different time).
//!
//! Cost: the reference (minutes, once), then `runs` renders and one FLIP per setting.

use super::plot::{Point, pareto_front, svg};
use hairblend::files::destination::Destinations;
use hairblend::image::Frame;
use hairblend::ingest::format::{RadiusSpec, SegmentFile, SegmentFileWriter, WriterOptions};
use hairblend::metrics::{self, Image, Mask};
use hairblend::reference::ReferenceSettings;
use hairblend::render::Compositing;
use hairblend::render::RenderSettings;
use hairblend::render::Skips;
use hairblend::scene::{Scene, ShadowSettings, ShadowTechnique};
use std::collections::HashMap;
use std::collections::hash_map::Entry;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// Arguments of `hairbench tradeoff`.
#[derive(clap::Args, Clone, Debug)]
pub struct TradeoffArgs {
    /// The scene file (TOML). `# hairbench-source:` comments name real data to convert first.
    pub scene: PathBuf,
    /// Folder for the table, the plot and the previews (made when missing).
    #[arg(short, long, default_value = "tradeoff", value_name = "DIR")]
    pub out: PathBuf,
    /// Folder of cached references (made when missing) [default: `hairbench-cache`
    /// beside the output folder].
    #[arg(long, value_name = "DIR")]
    pub cache: Option<PathBuf>,
    /// Reference samples per pixel.
    #[arg(long, default_value_t = 64, value_name = "N")]
    pub spp: u32,
    /// Reference light radius (see `hairblend render --light-radius`).
    #[arg(long, default_value_t = 0.0, value_name = "R")]
    pub light_radius: f64,
    /// Renders per setting (the median time is reported), at least 1.
    #[arg(long, default_value_t = 3, value_name = "N")]
    pub runs: u32,
    #[command(flatten)]
    pub frame: super::FrameArgs,
    // The knobs are named as typed on the command line (this is `--help` text).
    #[allow(clippy::doc_markdown)]
    /// Only these knobs, comma-separated: resolution, filter, samples, technique,
    /// layers, layer_depth, opacity_resolution, subdivide, tile, lod, opaque_at, skips
    /// [default: all].
    #[arg(long, value_delimiter = ',', value_name = "KNOB,...")]
    pub knobs: Vec<String>,
    /// The error plotted.
    #[arg(long, default_value = "flip", value_parser = ["rmse", "rmse_hair", "flip", "flip_hair", "shadow_rmse"])]
    pub plot: String,
}

/// One configuration of the fast path; `None` keeps the scene's value.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Setting {
    pub knob: String,
    pub value: String,
    pub resolution: Option<u32>,
    pub filter_radius: Option<f32>,
    pub samples: Option<u32>,
    pub technique: Option<ShadowTechnique>,
    pub layers: Option<u32>,
    pub layer_depth_scale: Option<f32>,
    pub bias_texels: Option<f32>,
    /// An explicit bias in scene units (the paper's).
    pub bias_units: Option<f32>,
    /// Each segment cut into this many (shading at every new point).
    pub subdivide: u32,
    pub tile_size: u32,
    /// Level of detail: about this many layers of coverage per pixel.
    pub lod: Option<f32>,
    /// Composite with *under*, a pixel finished at this alpha (`None`: *over*).
    pub opaque_at: Option<f32>,
    /// Every exact skip off ([`Skips::NONE`]); the default is all on.
    pub no_skips: bool,
}

impl Setting {
    fn base() -> Setting {
        Setting {
            knob: "default".into(),
            value: "scene".into(),
            subdivide: 1,
            tile_size: RenderSettings::default().tile_size,
            ..Default::default()
        }
    }

    fn with(knob: &str, value: &impl ToString, f: impl FnOnce(&mut Setting)) -> Setting {
        let mut s = Setting::base();
        s.knob = knob.into();
        s.value = value.to_string();
        f(&mut s);
        s
    }

    /// The render settings of this setting.
    fn render_settings(&self, threads: Option<usize>) -> RenderSettings {
        RenderSettings {
            threads,
            tile_size: self.tile_size,
            compositing: match self.opaque_at {
                Some(opaque_at) => Compositing::Under { opaque_at },
                None => Compositing::Over,
            },
            skips: if self.no_skips { Skips::NONE } else { Skips::ALL },
            lod: self.lod,
            ..Default::default()
        }
    }

    /// What the image depends on besides the shadow knobs (tiles and skips are
    /// exact): settings with the same key share an unshadowed render.
    fn image_key(&self) -> (u32, Option<u32>, Option<u32>) {
        (self.subdivide, self.lod.map(f32::to_bits), self.opaque_at.map(f32::to_bits))
    }

    pub fn label(&self) -> String {
        if self.knob == "default" { "default".into() } else { format!("{}={}", self.knob, self.value) }
    }

    /// The scene with this setting's shadow knobs applied to every light.
    fn apply(&self, scene: &Scene, auto_layer_depth: f32) -> Scene {
        let mut s = scene.clone();
        for l in &mut s.lights {
            let sh = &mut l.shadow;
            if let Some(v) = self.resolution {
                sh.resolution = v;
            }
            if let Some(v) = self.filter_radius {
                sh.filter_radius = v;
            }
            if let Some(v) = self.samples {
                sh.samples = v;
            }
            if let Some(v) = self.technique {
                sh.technique = v;
            }
            if let Some(v) = self.layers {
                sh.layers = v;
            }
            if let Some(k) = self.layer_depth_scale {
                let base = if sh.layer_depth > 0.0 { sh.layer_depth } else { auto_layer_depth };
                sh.layer_depth = base * k;
            }
            if let Some(v) = self.bias_texels {
                sh.bias_texels = v;
            }
            if let Some(v) = self.bias_units {
                sh.bias = Some(v);
            }
        }
        s
    }
}

/// The knobs [`sweep`] knows, in order.
pub const KNOBS: [&str; 14] = [
    "resolution",
    "filter",
    "samples",
    "bias",
    "technique",
    "buffer_bias",
    "layers",
    "layer_depth",
    "opacity_resolution",
    "subdivide",
    "tile",
    "lod",
    "opaque_at",
    "skips",
];

/// The settings of one knob, each one step away from the scene's own.
pub fn knob(name: &str) -> Option<Vec<Setting>> {
    let opacity = Some(ShadowTechnique::Opacity);
    let buffer = Some(ShadowTechnique::Buffer);
    Some(match name {
        "resolution" => [256u32, 512, 2048, 4096].map(|r| Setting::with(name, &r, |s| s.resolution = Some(r))).to_vec(),
        "filter" => [0.0f32, 0.75, 3.0, 6.0].map(|f| Setting::with(name, &f, |s| s.filter_radius = Some(f))).to_vec(),
        "samples" => [1u32, 2, 8, 16, 64].map(|n| Setting::with(name, &n, |s| s.samples = Some(n))).to_vec(),
        "bias" => {
            [0.0f32, 0.5, 2.0, 4.0].map(|b| Setting::with("bias_texels", &b, |s| s.bias_texels = Some(b))).to_vec()
        }
        "technique" => vec![
            Setting::with(name, &"buffer", |s| {
                s.technique = buffer;
                s.samples = Some(ShadowSettings::default_samples(ShadowTechnique::Buffer));
            }),
            Setting::with(name, &"opacity", |s| s.technique = opacity),
        ],
        // The paper's buffer with the scene-unit biases 9f3e60c used (its default 0.002).
        "buffer_bias" => [0.0005f32, 0.002, 0.008]
            .map(|b| {
                Setting::with("buffer+bias_units", &b, |s| {
                    s.technique = buffer;
                    s.samples = Some(ShadowSettings::default_samples(ShadowTechnique::Buffer));
                    s.bias_units = Some(b);
                })
            })
            .to_vec(),
        "layers" => [1u32, 2, 8, 16]
            .map(|n| {
                Setting::with("opacity+layers", &n, |s| {
                    s.technique = opacity;
                    s.layers = Some(n);
                })
            })
            .to_vec(),
        // Layer depths around the automatic one (a 96th of the hair's diagonal);
        // ×1.5 is 9f3e60c's (a 64th).
        "layer_depth" => [0.125f32, 0.25, 0.5, 0.75, 1.5, 2.0]
            .map(|k| {
                Setting::with("opacity+layer_depth", &format!("x{k}"), |s| {
                    s.technique = opacity;
                    s.layer_depth_scale = Some(k);
                })
            })
            .to_vec(),
        "opacity_resolution" => [256u32, 512, 2048]
            .map(|r| {
                Setting::with("opacity+resolution", &r, |s| {
                    s.technique = opacity;
                    s.resolution = Some(r);
                })
            })
            .to_vec(),
        "subdivide" => [2u32, 4].map(|n| Setting::with(name, &n, |s| s.subdivide = n)).to_vec(),
        "tile" => [8u32, 16, 64, 128].map(|t| Setting::with(name, &t, |s| s.tile_size = t)).to_vec(),
        "lod" => [16.0f32, 8.0, 4.0, 2.0, 1.0].map(|l| Setting::with(name, &l, |s| s.lod = Some(l))).to_vec(),
        "opaque_at" => {
            [1.0f32, 0.999, 0.995, 0.99].map(|a| Setting::with(name, &a, |s| s.opaque_at = Some(a))).to_vec()
        }
        "skips" => vec![Setting::with(name, &"none", |s| s.no_skips = true)],
        _ => return None,
    })
}

/// The scene's own settings followed by every asked knob's settings.
pub fn sweep(knobs: &[String]) -> Result<Vec<Setting>, String> {
    let names: Vec<String> =
        if knobs.is_empty() { KNOBS.iter().map(std::string::ToString::to_string).collect() } else { knobs.to_vec() };
    let mut out = vec![Setting::base()];
    for n in &names {
        out.extend(knob(n).ok_or_else(|| format!("unknown knob `{n}`; known: {}", KNOBS.join(", ")))?);
    }
    Ok(out)
}

/// One measured setting.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Row {
    pub label: String,
    pub setting: Setting,
    /// Median wall time of the render (s).
    pub seconds: f64,
    /// The fastest run (s): less disturbed by other work on a shared machine.
    pub seconds_min: f64,
    pub runs: Vec<f64>,
    pub rmse: f64,
    pub psnr: f64,
    pub rmse_hair: f64,
    pub flip: f64,
    pub flip_hair: f64,
    pub shadow_rmse: f64,
    /// Mean luminance over hair pixels against the reference's, in percent (signed).
    pub lum_hair_pct: f64,
    pub pareto: bool,
}

impl Row {
    pub fn metric(&self, name: &str) -> Option<f64> {
        Some(match name {
            "rmse" => self.rmse,
            "rmse_hair" => self.rmse_hair,
            "flip" => self.flip,
            "flip_hair" => self.flip_hair,
            "shadow_rmse" => self.shadow_rmse,
            "lum_hair_pct" => self.lum_hair_pct.abs(),
            _ => return None,
        })
    }
}

/// FNV-1a, 64 bits: a stable hash for cache keys.
fn fnv(hash: &mut u64, bytes: &[u8]) {
    for &b in bytes {
        *hash ^= u64::from(b);
        *hash = hash.wrapping_mul(0x0100_0000_01b3);
    }
}

/// The cache key of a reference render of `scene` (text `text`).
fn reference_key(text: &str, scene: &Scene, settings: &ReferenceSettings, shadows: bool) -> String {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    fnv(&mut h, b"hairblend-reference-v1");
    fnv(&mut h, text.as_bytes());
    for layer in &scene.hair {
        fnv(&mut h, layer.file.bytes());
    }
    fnv(&mut h, &scene.camera.width.to_le_bytes());
    fnv(&mut h, &scene.camera.height.to_le_bytes());
    fnv(&mut h, &settings.spp.to_le_bytes());
    fnv(&mut h, &settings.light_radius.to_le_bytes());
    fnv(&mut h, &settings.max_bounces.to_le_bytes());
    fnv(&mut h, &[u8::from(shadows)]);
    format!("{h:016x}")
}

fn without_shadows(scene: &Scene) -> Scene {
    let mut s = scene.clone();
    for l in &mut s.lights {
        l.shadow.enabled = false;
    }
    s
}

/// The reference of `scene`, from the cache or rendered (and cached).
fn cached_reference(
    cache: &Path,
    key: &str,
    scene: &Scene,
    settings: &ReferenceSettings,
) -> Result<(Image, serde_json::Value), String> {
    let exr = cache.join(format!("{key}.exr"));
    let json = cache.join(format!("{key}.json"));
    if let (Ok(img), Ok(text)) = (metrics::read_exr(&exr), std::fs::read_to_string(&json)) {
        eprintln!("reference: cached {}", exr.display());
        let stats = serde_json::from_str(&text).unwrap_or(serde_json::Value::Null);
        return Ok((img, stats));
    }
    eprintln!("reference: rendering {}×{} at {} spp…", scene.camera.width, scene.camera.height, settings.spp);
    let (frame, stats) = hairblend::reference::render(scene, settings).map_err(|e| e.to_string())?;
    eprintln!("reference: {:.1} s", stats.seconds.total);
    std::fs::create_dir_all(cache).map_err(|e| format!("{}: {e}", cache.display()))?;
    hairblend::image::sink::write_exr(&frame, &exr, Default::default(), &[]).map_err(|e| e.to_string())?;
    let value = serde_json::to_value(&stats).expect("serialize");
    write_text(&json, &serde_json::to_string_pretty(&value).expect("serialize"))?;
    Ok((Image::from(&frame), value))
}

fn write_text(path: &Path, text: &str) -> Result<(), String> {
    hairblend::files::atomic::write(path, text.as_bytes()).map_err(|e| e.to_string())
}

/// The scene with each segment of every hair layer cut into `n` equal parts.
fn subdivided(scene: &Scene, n: u32) -> Result<Scene, String> {
    let mut s = scene.clone();
    for layer in &mut s.hair {
        let name = format!("{} (subdivided ×{n})", layer.file.path().display());
        let options = WriterOptions { preserve_order: true, ..Default::default() };
        let mut w = SegmentFileWriter::in_memory(&name, options).map_err(|e| e.to_string())?;
        let mut buf = Vec::new();
        let (mut points, mut radii) = (Vec::new(), Vec::new());
        for c in 0..layer.file.chunks().len() {
            let data = layer.file.chunk(c, &mut buf).map_err(|e| e.to_string())?;
            for st in data.strands() {
                points.clear();
                radii.clear();
                let idx: Vec<u32> = (st.first..st.first + st.count).collect();
                for k in 0..idx.len() {
                    let (p, r) = (data.point(idx[k]), data.radius(idx[k]));
                    if k + 1 < idx.len() {
                        let (q, rq) = (data.point(idx[k + 1]), data.radius(idx[k + 1]));
                        for j in 0..n {
                            let t = j as f32 / n as f32;
                            points.push(p.lerp(q, t));
                            radii.push(r + (rq - r) * t);
                        }
                    } else {
                        points.push(p);
                        radii.push(r);
                    }
                }
                w.push_strand(&points, RadiusSpec::PerPoint(&radii), data.colour(st.index))
                    .map_err(|e| e.to_string())?;
            }
        }
        let (bytes, _) = w.finish_to_memory().map_err(|e| e.to_string())?;
        layer.file = Arc::new(SegmentFile::from_bytes(bytes, &name).map_err(|e| e.to_string())?);
    }
    Ok(s)
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n == 0 {
        0.0
    } else if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

/// RMSE of `(a − a0) − (b − b0)` over the colour channels.
fn difference_rmse(a: &Image, a0: &Image, b: &Image, b0: &Image) -> f64 {
    let mut sum = 0.0f64;
    let mut n = 0u64;
    for i in 0..a.rgba.len() {
        for c in 0..3 {
            let d = f64::from(a.rgba[i][c] - a0.rgba[i][c]) - f64::from(b.rgba[i][c] - b0.rgba[i][c]);
            sum += d * d;
            n += 1;
        }
    }
    if n == 0 { 0.0 } else { (sum / n as f64).sqrt() }
}

/// Runs the whole tradeoff for `args`.
pub fn run(args: &TradeoffArgs) -> Result<(), String> {
    if args.runs == 0 {
        return Err("--runs must be at least 1".into());
    }
    let settings = sweep(&args.knobs)?;
    let cache =
        args.cache.clone().unwrap_or_else(|| args.out.parent().unwrap_or(Path::new(".")).join("hairbench-cache"));
    // Both folders before any work; a failed run removes what it wrote to -o (and
    // the folders it made, if empty), and keeps the cached references.
    let mut outputs = Destinations::new();
    outputs.folder("-o", &args.out).map_err(|e| e.to_string())?;
    outputs.kept_folder("--cache", &cache).map_err(|e| e.to_string())?;
    for p in super::realdata::prepare(&args.scene)? {
        eprintln!("converted {}", p.display());
    }
    let text = std::fs::read_to_string(&args.scene).map_err(|e| format!("{}: {e}", args.scene.display()))?;
    let mut scene = hairblend::scene::parse(&text, &args.scene).map_err(|e| e.to_string())?;
    args.frame.apply(&mut scene)?;
    let reference = ReferenceSettings {
        spp: args.spp,
        light_radius: args.light_radius,
        threads: args.frame.threads,
        ..Default::default()
    };
    let key = reference_key(&text, &scene, &reference, true);
    let (ref_img, ref_stats) = cached_reference(&cache, &key, &scene, &reference)?;
    let bare = without_shadows(&scene);
    let key0 = reference_key(&text, &bare, &reference, false);
    let (ref0, _) = cached_reference(&cache, &key0, &bare, &reference)?;
    let auto_depth = hairblend::render::shadow::opacity::layer_depth(
        &hairblend::render::setup::FrameSetup::new(&scene),
        &scene.lights.first().map(|l| l.shadow.clone()).unwrap_or_default(),
    );
    let mut subdivisions: HashMap<u32, Scene> = HashMap::new();
    let mut unshadowed: HashMap<(u32, Option<u32>, Option<u32>), Image> = HashMap::new();
    let mut rows = Vec::new();
    for (i, setting) in settings.iter().enumerate() {
        if let Entry::Vacant(e) = subdivisions.entry(setting.subdivide) {
            e.insert(if setting.subdivide > 1 { subdivided(&scene, setting.subdivide)? } else { scene.clone() });
        }
        let base = &subdivisions[&setting.subdivide];
        let render_settings = setting.render_settings(args.frame.threads);
        if let Entry::Vacant(e) = unshadowed.entry(setting.image_key()) {
            let (f, _) =
                hairblend::render::render_frame(&without_shadows(base), &render_settings).map_err(|e| e.to_string())?;
            e.insert(Image::from(&f));
        }
        let s = setting.apply(base, auto_depth);
        let mut times = Vec::new();
        let mut frame: Option<Frame> = None;
        for _ in 0..args.runs {
            let t = Instant::now();
            match hairblend::render::render_frame(&s, &render_settings) {
                Ok((f, _)) => frame = Some(f),
                // A setting the memory plan refuses (a 4096² opacity map of a 1000²
                // frame) is a row left out, not the end of the sweep.
                Err(hairblend::render::RenderError::Memory(e)) if i > 0 => {
                    eprintln!("{:<28} left out: {}", setting.label(), e.to_string().lines().next().unwrap_or(""));
                    break;
                }
                Err(e) => return Err(e.to_string()),
            }
            times.push(t.elapsed().as_secs_f64());
        }
        let Some(frame) = frame else { continue };
        if i == 0 {
            // Clipped, not filmic: the previews show what ꟻLIP compared.
            hairblend::image::sink::write_png(
                &frame,
                &args.out.join("default.png"),
                hairblend::image::preview::Preview::CLIP,
                &[],
            )
            .map_err(|e| e.to_string())?;
        }
        let img = Image::from(&frame);
        let all = metrics::compare(&ref_img, &img, Mask::All, false).map_err(|e| e.to_string())?;
        let hair = metrics::compare(&ref_img, &img, Mask::Hair, false).map_err(|e| e.to_string())?;
        let flip_map = metrics::flip_map(&ref_img, &img);
        let mask: Vec<bool> =
            ref_img.hair_alpha.iter().flatten().zip(&frame.hair_alpha).map(|(a, b)| *a > 0.0 || *b > 0.0).collect();
        let mean = |keep: &dyn Fn(usize) -> bool| {
            let (s, n) = flip_map
                .iter()
                .enumerate()
                .filter(|(k, _)| keep(*k))
                .fold((0.0f64, 0u64), |(s, n), (_, v)| (s + f64::from(*v), n + 1));
            if n == 0 { 0.0 } else { s / n as f64 }
        };
        let row = Row {
            label: setting.label(),
            setting: setting.clone(),
            seconds: median(&times),
            seconds_min: times.iter().copied().fold(f64::INFINITY, f64::min),
            runs: times,
            rmse: all.rgb.rmse,
            psnr: all.rgb.psnr,
            rmse_hair: hair.rgb.rmse,
            flip: mean(&|_| true),
            flip_hair: mean(&|k| mask[k]),
            shadow_rmse: difference_rmse(&img, &unshadowed[&setting.image_key()], &ref_img, &ref0),
            lum_hair_pct: hair.luminance_pct,
            pareto: false,
        };
        eprintln!(
            "{:<28} {:>8.3} s  rmse {:.5}  rmse(hair) {:.5}  flip {:.5}  flip(hair) {:.5}  shadow {:.5}  lum(hair) {:+.1} %",
            row.label, row.seconds, row.rmse, row.rmse_hair, row.flip, row.flip_hair, row.shadow_rmse, row.lum_hair_pct
        );
        rows.push(row);
    }
    let metric = args.plot.as_str();
    rows.first()
        .and_then(|r| r.metric(metric))
        .ok_or_else(|| format!("--plot {metric}: expected rmse, rmse_hair, flip, flip_hair or shadow_rmse"))?;
    let coords: Vec<(f64, f64)> = rows.iter().map(|r| (r.seconds, r.metric(metric).unwrap())).collect();
    for i in pareto_front(&coords) {
        rows[i].pareto = true;
    }
    write_outputs(args, &scene, &ref_stats, &reference, &rows, metric)?;
    let preview = Frame {
        width: ref_img.width,
        height: ref_img.height,
        rgba: ref_img.rgba.clone(),
        scene_depth: vec![f32::INFINITY; ref_img.rgba.len()],
        hair_alpha: ref_img.hair_alpha.clone().unwrap_or_default(),
        hair_depth: vec![f32::INFINITY; ref_img.rgba.len()],
        camera: scene.camera.clone(),
    };
    hairblend::image::sink::write_png(
        &preview,
        &args.out.join("reference.png"),
        hairblend::image::preview::Preview::CLIP,
        &[],
    )
    .map_err(|e| e.to_string())?;
    outputs.keep();
    Ok(())
}

fn write_outputs(
    args: &TradeoffArgs,
    scene: &Scene,
    ref_stats: &serde_json::Value,
    reference: &ReferenceSettings,
    rows: &[Row],
    metric: &str,
) -> Result<(), String> {
    let mut csv = String::from(
        "knob,value,seconds,seconds_min,rmse,psnr,rmse_hair,flip,flip_hair,shadow_rmse,lum_hair_pct,pareto\n",
    );
    for r in rows {
        csv += &format!(
            "{},{},{:.4},{:.4},{:.6},{:.3},{:.6},{:.6},{:.6},{:.6},{:.2},{}\n",
            r.setting.knob,
            r.setting.value,
            r.seconds,
            r.seconds_min,
            r.rmse,
            r.psnr,
            r.rmse_hair,
            r.flip,
            r.flip_hair,
            r.shadow_rmse,
            r.lum_hair_pct,
            r.pareto
        );
    }
    write_text(&args.out.join("tradeoff.csv"), &csv)?;
    let json = serde_json::json!({
        "scene": args.scene.display().to_string(),
        "width": scene.camera.width,
        "height": scene.camera.height,
        "runs": args.runs,
        "plot_metric": metric,
        "reference": {
            "spp": reference.spp,
            "light_radius": reference.light_radius,
            "stats": ref_stats,
        },
        "rows": rows,
    });
    write_text(&args.out.join("tradeoff.json"), &serde_json::to_string_pretty(&json).expect("serialize"))?;
    let points: Vec<Point> = rows
        .iter()
        .map(|r| Point { label: r.label.clone(), seconds: r.seconds, error: r.metric(metric).unwrap_or(0.0) })
        .collect();
    let name = args.scene.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_default();
    let title = format!(
        "{name}: time against {metric} ({}×{}, reference {} spp)",
        scene.camera.width, scene.camera.height, reference.spp
    );
    write_text(&args.out.join("tradeoff.svg"), &svg(&title, metric, &points))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sweep_starts_with_the_scene_and_knows_its_knobs() {
        let all = sweep(&[]).unwrap();
        assert_eq!(all[0].label(), "default");
        assert!(all.iter().any(|s| s.technique == Some(ShadowTechnique::Opacity)));
        assert!(sweep(&["nonsense".into()]).is_err());
        for k in KNOBS {
            assert!(knob(k).is_some_and(|v| !v.is_empty()), "{k}");
        }
        let exact = |k: &str| {
            knob(k).unwrap().iter().map(super::Setting::image_key).all(|key| key == Setting::base().image_key())
        };
        assert!(exact("tile") && exact("skips") && exact("resolution"), "share the default's unshadowed render");
        assert!(!exact("lod") && !exact("opaque_at") && !exact("subdivide"));
        let under = knob("opaque_at").unwrap()[1].render_settings(None);
        assert_eq!(under.compositing, Compositing::Under { opaque_at: 0.999 });
        assert_eq!(knob("skips").unwrap()[0].render_settings(Some(2)).skips, Skips::NONE);
        assert_eq!(knob("lod").unwrap()[4].render_settings(None).lod, Some(1.0));
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
    }
}
