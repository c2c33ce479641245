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
//! (`opaque_at`: *under*, a pixel done at that alpha), the exact skips (`skips`:
//! all off, against the default row's all on — the same image, so the same error,
//! at a different time), and two knobs only some scenes have ([`Scope`]): the fast
//! path's dual scattering (`multiple_scattering`: off, on — rows only where a hair
//! layer is `model = "physical"`) and motion blur's sub-frames (`time_samples`: 1,
//! 2, 4, 8, 16 — rows only where `[camera]` has a `shutter`). Elsewhere such a knob
//! yields no rows, and the run says so on stderr.
//!
//! The frame measured is the scene's first; with an open shutter both the
//! reference ([`hairblend::reference::motion`], at `min(spp, 64)` times) and every
//! row ([`hairblend::render::motion`], at the row's `time_samples`, else the
//! scene's) render it motion-blurred, every other knob applied to each sub-frame.
//!
//! Cost: the reference (minutes, once), then `runs` renders and one FLIP per setting.

use super::plot::{Point, pareto_front, svg};
use frames::{Shot, render_scenes, subdivided};
use hairblend::files::destination::Destinations;
use hairblend::image::Frame;
use hairblend::metrics::{self, Image, Mask};
use hairblend::reference::ReferenceSettings;
use hairblend::render::Compositing;
use hairblend::render::RenderSettings;
use hairblend::render::Skips;
use hairblend::scene::motion::Shutter;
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
    /// Only these knobs, comma-separated: resolution, filter, samples, bias, technique,
    /// buffer_bias, layers, layer_depth, opacity_resolution, subdivide, tile, lod,
    /// opaque_at, skips, multiple_scattering (physical hair only), time_samples (scenes
    /// with a [camera] shutter only) [default: all].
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
    /// Dual scattering in every physical hair layer's fast path on or off.
    pub multiple_scattering: Option<bool>,
    /// Motion blur's sub-frames (the scene's `time_samples` otherwise).
    pub time_samples: Option<u32>,
}

/// What a scene offers the knobs that only some scenes have.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Scope {
    /// A hair layer is `model = "physical"` (`multiple_scattering`).
    pub physical: bool,
    /// `[camera]` has an open `shutter` (`time_samples`).
    pub shutter: bool,
}

impl Scope {
    pub fn of(scene: &Scene, shutter: Option<Shutter>) -> Scope {
        Scope { physical: scene.hair.iter().any(|h| h.fibre.is_some()), shutter: shutter.is_some() }
    }
}

/// What a row's image depends on besides the shadow knobs ([`Setting::image_key`]).
type ImageKey = (u32, Option<u32>, Option<u32>, Option<bool>, Option<u32>);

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
    fn image_key(&self) -> ImageKey {
        (
            self.subdivide,
            self.lod.map(f32::to_bits),
            self.opaque_at.map(f32::to_bits),
            self.multiple_scattering,
            self.time_samples,
        )
    }

    /// Whether the scene has what this setting changes; `None`: it does, else why not.
    pub fn missing(&self, scope: Scope) -> Option<&'static str> {
        if self.multiple_scattering.is_some() && !scope.physical {
            return Some("no hair layer is `model = \"physical\"`: dual scattering is the physical fibre's");
        }
        if self.time_samples.is_some() && !scope.shutter {
            return Some("the scene's `[camera]` has no open `shutter`: nothing to blur");
        }
        None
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
        if let Some(on) = self.multiple_scattering {
            for f in s.hair.iter_mut().filter_map(|h| h.fibre.as_mut()) {
                Arc::make_mut(f).multiple_scattering = on;
            }
        }
        s
    }
}

/// The knobs [`sweep`] knows, in order.
pub const KNOBS: [&str; 16] = [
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
    "multiple_scattering",
    "time_samples",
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
        // Physical hair only ([`Setting::missing`]).
        "multiple_scattering" => [("off", false), ("on", true)]
            .map(|(v, on)| Setting::with(name, &v, |s| s.multiple_scattering = Some(on)))
            .to_vec(),
        // Scenes with a shutter only; 1 is the frame without blur.
        "time_samples" => [1u32, 2, 4, 8, 16].map(|n| Setting::with(name, &n, |s| s.time_samples = Some(n))).to_vec(),
        _ => return None,
    })
}

/// The scene's own settings followed by every asked knob's settings that the
/// scene has ([`Setting::missing`]), and a note for each knob left without rows.
pub fn sweep(knobs: &[String], scope: Scope) -> Result<(Vec<Setting>, Vec<String>), String> {
    let names: Vec<String> =
        if knobs.is_empty() { KNOBS.iter().map(std::string::ToString::to_string).collect() } else { knobs.to_vec() };
    let mut out = vec![Setting::base()];
    let mut notes = Vec::new();
    for n in &names {
        let rows = knob(n).ok_or_else(|| format!("unknown knob `{n}`; known: {}", KNOBS.join(", ")))?;
        if let Some(why) = rows.first().and_then(|r| r.missing(scope)) {
            notes.push(format!("knob `{n}`: no rows: {why}"));
        }
        out.extend(rows.into_iter().filter(|r| r.missing(scope).is_none()));
    }
    Ok((out, notes))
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
/// `scenes`: the frame's scenes at the reference's times (one without blur, keyed
/// as before; with blur every time's hair bytes as well, so no unblurred reference
/// cached under the same text is taken for a blurred one).
fn reference_key(text: &str, scenes: &[Scene], settings: &ReferenceSettings, shadows: bool) -> String {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    fnv(&mut h, b"hairblend-reference-v1");
    fnv(&mut h, text.as_bytes());
    let Some(scene) = scenes.first() else { return format!("{h:016x}") };
    for layer in &scene.hair {
        fnv(&mut h, layer.file.bytes());
    }
    if scenes.len() > 1 {
        fnv(&mut h, b"motion-blur");
        fnv(&mut h, &(scenes.len() as u64).to_le_bytes());
        for layer in scenes.iter().flat_map(|s| &s.hair) {
            fnv(&mut h, layer.file.bytes());
        }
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
    scenes: &[Scene],
    settings: &ReferenceSettings,
) -> Result<(Image, serde_json::Value), String> {
    let scene = scenes.first().ok_or("no scene to render")?;
    let exr = cache.join(format!("{key}.exr"));
    let json = cache.join(format!("{key}.json"));
    if let (Ok(img), Ok(text)) = (metrics::read_exr(&exr), std::fs::read_to_string(&json)) {
        eprintln!("reference: cached {}", exr.display());
        let stats = serde_json::from_str(&text).unwrap_or(serde_json::Value::Null);
        return Ok((img, stats));
    }
    let times = if scenes.len() > 1 { format!(", {} times in the shutter", scenes.len()) } else { String::new() };
    eprintln!("reference: rendering {}×{} at {} spp{times}…", scene.camera.width, scene.camera.height, settings.spp);
    let (frame, stats) = hairblend::reference::motion::render_blurred(scenes, settings).map_err(|e| e.to_string())?;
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
    // Unknown knobs are refused before any work; which rows the scene has, once it is read.
    sweep(&args.knobs, Scope::default())?;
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
    let shot = Shot::new(&text, &args.scene, &args.frame)?;
    let scene = shot.scene.clone();
    let (settings, notes) = sweep(&args.knobs, Scope::of(&scene, shot.shutter))?;
    for n in &notes {
        eprintln!("{n}");
    }
    let reference = ReferenceSettings {
        spp: args.spp,
        light_radius: args.light_radius,
        threads: args.frame.threads,
        ..Default::default()
    };
    // With a shutter, the reference traces each sample at its own time.
    let ref_scenes = shot.scenes(hairblend::reference::motion::times_for(args.spp), &args.frame)?;
    let key = reference_key(&text, &ref_scenes, &reference, true);
    let (ref_img, ref_stats) = cached_reference(&cache, &key, &ref_scenes, &reference)?;
    let bare: Vec<Scene> = ref_scenes.iter().map(without_shadows).collect();
    let key0 = reference_key(&text, &bare, &reference, false);
    let (ref0, _) = cached_reference(&cache, &key0, &bare, &reference)?;
    drop((ref_scenes, bare));
    let auto_depth = hairblend::render::shadow::opacity::layer_depth(
        &hairblend::render::setup::FrameSetup::new(&scene),
        &scene.lights.first().map(|l| l.shadow.clone()).unwrap_or_default(),
    );
    // The frame's scenes per (subdivision, time samples): one scene without blur.
    let mut subdivisions: HashMap<(u32, u32), Vec<Scene>> = HashMap::new();
    let mut unshadowed: HashMap<ImageKey, Image> = HashMap::new();
    let mut rows = Vec::new();
    for (i, setting) in settings.iter().enumerate() {
        let at = (setting.subdivide, shot.time_samples(setting.time_samples));
        if let Entry::Vacant(e) = subdivisions.entry(at) {
            let scenes = shot.scenes(at.1, &args.frame)?;
            e.insert(if at.0 > 1 {
                scenes.iter().map(|s| subdivided(s, at.0)).collect::<Result<_, _>>()?
            } else {
                scenes
            });
        }
        let base = &subdivisions[&at];
        let render_settings = setting.render_settings(args.frame.threads);
        if let Entry::Vacant(e) = unshadowed.entry(setting.image_key()) {
            let bare: Vec<Scene> = base.iter().map(|s| without_shadows(&setting.apply(s, auto_depth))).collect();
            let f = render_scenes(&bare, &render_settings).map_err(|e| e.to_string())?;
            e.insert(Image::from(&f.ok_or("the unshadowed render made no frame")?));
        }
        let s: Vec<Scene> = base.iter().map(|b| setting.apply(b, auto_depth)).collect();
        let mut times = Vec::new();
        let mut frame: Option<Frame> = None;
        for _ in 0..args.runs {
            let t = Instant::now();
            match render_scenes(&s, &render_settings) {
                Ok(Some(f)) => frame = Some(f),
                Ok(None) => return Err(format!("{}: the render made no frame", setting.label())),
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

#[path = "tradeoff_frames.rs"]
mod frames;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sweep_starts_with_the_scene_and_knows_its_knobs() {
        let (all, notes) = sweep(&[], Scope { physical: true, shutter: true }).unwrap();
        assert_eq!(all[0].label(), "default");
        assert!(all.iter().any(|s| s.technique == Some(ShadowTechnique::Opacity)));
        assert!(notes.is_empty(), "{notes:?}");
        assert!(sweep(&["nonsense".into()], Scope::default()).is_err());
        // The knobs only some scenes have: no rows elsewhere, and a note saying why.
        let knobs = ["multiple_scattering".to_string(), "time_samples".to_string()];
        let (rows, notes) = sweep(&knobs, Scope::default()).unwrap();
        assert_eq!(rows.len(), 1, "the default row alone");
        assert!(notes[0].contains("physical") && notes[1].contains("shutter"), "{notes:?}");
        let (rows, notes) = sweep(&knobs, Scope { physical: true, shutter: false }).unwrap();
        let labels: Vec<String> = rows.iter().map(Setting::label).collect();
        assert_eq!(labels, ["default", "multiple_scattering=off", "multiple_scattering=on"]);
        assert_eq!(notes.len(), 1);
        let (rows, _) = sweep(&knobs, Scope { physical: false, shutter: true }).unwrap();
        let samples: Vec<Option<u32>> = rows.iter().map(|r| r.time_samples).collect();
        assert_eq!(samples, [None, Some(1), Some(2), Some(4), Some(8), Some(16)]);
        for k in KNOBS {
            assert!(knob(k).is_some_and(|v| !v.is_empty()), "{k}");
        }
        let exact = |k: &str| {
            knob(k).unwrap().iter().map(super::Setting::image_key).all(|key| key == Setting::base().image_key())
        };
        assert!(exact("tile") && exact("skips") && exact("resolution"), "share the default's unshadowed render");
        assert!(!exact("lod") && !exact("opaque_at") && !exact("subdivide"));
        assert!(!exact("multiple_scattering") && !exact("time_samples"), "their own unshadowed renders");
        let under = knob("opaque_at").unwrap()[1].render_settings(None);
        assert_eq!(under.compositing, Compositing::Under { opaque_at: 0.999 });
        assert_eq!(knob("skips").unwrap()[0].render_settings(Some(2)).skips, Skips::NONE);
        assert_eq!(knob("lod").unwrap()[4].render_settings(None).lod, Some(1.0));
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
    }
}
