//! The `hairblend` command: render a scene, or describe it.

use clap::{Parser, Subcommand};
use hairblend::blend::Compositing;
use hairblend::project::Skips;
use hairblend::render::{RenderSettings, RenderStats};
use hairblend::scene::{self, Scene};
use hairblend::write::{ExrStream, FrameSink, PngStream, Tee};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "hairblend", version, about = "Render explicit hair strands by pixel blending and shadow buffers")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene (or the embedded default scene) to an EXR.
    Render(RenderArgs),
    /// Print what a scene holds without rendering it.
    Info {
        /// The scene file (TOML); the default scene without one.
        scene: Option<PathBuf>,
    },
}

#[derive(clap::Args)]
struct RenderArgs {
    /// The scene file (TOML); the embedded default scene without one.
    scene: Option<PathBuf>,
    /// The EXR to write.
    #[arg(short, long)]
    output: PathBuf,
    /// Also write an sRGB PNG preview here.
    #[arg(long)]
    png: Option<PathBuf>,
    /// Write render statistics as JSON here.
    #[arg(long)]
    stats: Option<PathBuf>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Override the camera's image width (and height, with --height).
    #[arg(long)]
    width: Option<u32>,
    #[arg(long)]
    height: Option<u32>,
    /// Write colour and alpha as half floats (depth stays float).
    #[arg(long)]
    half: bool,
    /// Tile side in pixels.
    #[arg(long, default_value_t = 32)]
    tile_size: u32,
    /// Composite onto this EXR (RGBA + a depth channel) instead of the scene's objects.
    #[arg(long)]
    plate: Option<PathBuf>,
    /// Composite front to back with *under* (stops per pixel once opaque) instead of *over*.
    #[arg(long)]
    under: bool,
    /// With --under: alpha at which a pixel counts as opaque (1 = exact).
    #[arg(long, default_value_t = 1.0)]
    opaque_at: f32,
    /// Write each light's composite shadow buffer as an EXR depth map into this folder.
    #[arg(long)]
    shadow_maps: Option<PathBuf>,
    /// Memory for everything that grows with the hair, e.g. 256MiB (default: a quarter of RAM, at most 1 GiB).
    #[arg(long, value_parser = hairblend::memory::parse_size)]
    mem_budget: Option<u64>,
    /// Where sort spills go (default: the system temporary folder).
    #[arg(long)]
    tmp_dir: Option<PathBuf>,
    /// Turn every exact skip off (the image stays the same; for checking and timing).
    #[arg(long)]
    no_skip: bool,
    /// Read chunks outside the camera frustum or hidden behind the scene anyway.
    #[arg(long)]
    no_chunk_cull: bool,
    /// Draw every chunk into every shadow buffer.
    #[arg(long)]
    no_shadow_cull: bool,
    /// Keep records that the scene hides in their tile.
    #[arg(long)]
    no_depth_cull: bool,
    /// With --under, rasterize records of tiles that are already opaque.
    #[arg(long)]
    no_opaque_skip: bool,
    /// Level of detail: where hair piles up, keep about this many layers of
    /// coverage per pixel (a deterministic fraction of the strands, widened).
    #[arg(long)]
    lod: Option<f32>,
    /// Fail rather than spill more than this many bytes, e.g. 10G.
    #[arg(long, value_parser = hairblend::memory::parse_size)]
    spill_limit: Option<u64>,
    /// Render the slow, exact reference instead: supersampled ray tracing of the hair
    /// as round tubes, with shadow rays.
    #[arg(long)]
    reference: bool,
    /// With --reference: samples per pixel.
    #[arg(long, default_value_t = 64)]
    spp: u32,
    /// With --reference: radius of each point light as a disc (scene units; for a
    /// directional light the tangent of its angular radius). 0 = point lights.
    #[arg(long, default_value_t = 0.0)]
    light_radius: f64,
}

/// Validated render settings and what to do with the result.
struct RenderJob {
    scene: Scene,
    settings: RenderSettings,
    /// Render the reference with these settings instead of the fast path.
    reference: Option<hairblend::reference::ReferenceSettings>,
    output: PathBuf,
    png: Option<PathBuf>,
    stats: Option<PathBuf>,
    half: bool,
}

fn load_scene(path: Option<&PathBuf>) -> Result<Scene, String> {
    match path {
        Some(p) => scene::load(p),
        None => scene::file::default_scene(),
    }
    .map_err(|e| e.to_string())
}

impl RenderArgs {
    fn validate(self) -> Result<RenderJob, String> {
        if let Some(t) = self.threads
            && !(1..=1024).contains(&t)
        {
            return Err(format!("--threads {t}: must be 1..=1024"));
        }
        if !(1..=4096).contains(&self.tile_size) {
            return Err(format!("--tile-size {}: must be 1..=4096", self.tile_size));
        }
        if let Some(l) = self.lod
            && !(l.is_finite() && l > 0.0)
        {
            return Err(format!("--lod {l}: must be a positive number of coverage layers"));
        }
        if !(self.opaque_at > 0.0 && self.opaque_at <= 1.0) {
            return Err(format!("--opaque-at {}: must lie in (0, 1]", self.opaque_at));
        }
        if self.reference && (self.plate.is_some() || self.under || self.shadow_maps.is_some()) {
            return Err("--reference traces the whole scene: --plate, --under and --shadow-maps do not apply".into());
        }
        if !self.reference && (self.spp != 64 || self.light_radius != 0.0) {
            return Err("--spp and --light-radius need --reference".into());
        }
        if !(1..=65536).contains(&self.spp) {
            return Err(format!("--spp {}: must be 1..=65536", self.spp));
        }
        if !(self.light_radius.is_finite() && self.light_radius >= 0.0) {
            return Err(format!("--light-radius {}: must be finite and non-negative", self.light_radius));
        }
        let reference = self.reference.then(|| hairblend::reference::ReferenceSettings {
            spp: self.spp,
            light_radius: self.light_radius,
            threads: self.threads,
        });
        let mut scene = load_scene(self.scene.as_ref())?;
        if let Some(w) = self.width {
            scene.camera.width = w;
        }
        if let Some(h) = self.height {
            scene.camera.height = h;
        }
        scene.camera.validate().map_err(|e| format!("--width/--height: {e}"))?;
        let compositing = if self.under { Compositing::Under { opaque_at: self.opaque_at } } else { Compositing::Over };
        let settings = RenderSettings {
            threads: self.threads,
            tile_size: self.tile_size,
            compositing,
            plate: self.plate,
            shadow_maps: self.shadow_maps,
            mem_budget: self.mem_budget.unwrap_or_else(hairblend::memory::default_budget),
            tmp_dir: self.tmp_dir,
            spill_limit: self.spill_limit,
            skips: Skips {
                chunks: !(self.no_skip || self.no_chunk_cull),
                shadow_casters: !(self.no_skip || self.no_shadow_cull),
                behind_scene: !(self.no_skip || self.no_depth_cull),
                opaque_tiles: !(self.no_skip || self.no_opaque_skip),
            },
            lod: self.lod,
        };
        Ok(RenderJob {
            scene,
            settings,
            reference,
            output: self.output,
            png: self.png,
            stats: self.stats,
            half: self.half,
        })
    }
}

/// What the render printed in the end: size, what was drawn, seconds.
struct Summary {
    width: u32,
    height: u32,
    drawn: String,
    seconds: f64,
}

fn run_render(job: RenderJob) -> Result<Summary, String> {
    if let Some(settings) = &job.reference {
        let (frame, mut stats) = hairblend::reference::render(&job.scene, settings).map_err(|e| e.to_string())?;
        let t = std::time::Instant::now();
        write_frame(&job, &frame)?;
        stats.seconds.total += t.elapsed().as_secs_f64();
        if let Some(path) = &job.stats {
            write_json(path, &stats)?;
        }
        return Ok(Summary {
            width: stats.width,
            height: stats.height,
            drawn: format!(
                "reference at {} spp, {} segments, {} shadow rays",
                stats.spp, stats.segments, stats.shadow_rays
            ),
            seconds: stats.seconds.total,
        });
    }
    // The fast path streams rows into the files as they are blended.
    let camera = hairblend::render::frame_camera(&job.scene, &job.settings).map_err(|e| e.to_string())?;
    let mut sinks: Vec<Box<dyn FrameSink>> = Vec::new();
    sinks.push(Box::new(ExrStream::create(&job.output, &camera, job.half, &[]).map_err(|e| e.to_string())?));
    if let Some(png) = &job.png {
        sinks.push(Box::new(PngStream::create(png, camera.width, camera.height).map_err(|e| e.to_string())?));
    }
    let stats = hairblend::render::render_to(&job.scene, &job.settings, &mut Tee(sinks)).map_err(|e| e.to_string())?;
    if let Some(path) = &job.stats {
        write_json(path, &stats)?;
    }
    let s: &RenderStats = &stats;
    Ok(Summary {
        width: s.width,
        height: s.height,
        drawn: format!("{} segments drawn", s.project.segments_drawn),
        seconds: s.seconds.total,
    })
}

fn write_frame(job: &RenderJob, frame: &hairblend::output::Frame) -> Result<(), String> {
    hairblend::output::write_exr(frame, &job.output, job.half, &[]).map_err(|e| e.to_string())?;
    if let Some(png) = &job.png {
        hairblend::output::write_png(frame, png).map_err(|e| e.to_string())?;
    }
    Ok(())
}

fn write_json(path: &std::path::Path, value: &impl serde::Serialize) -> Result<(), String> {
    let json = serde_json::to_string_pretty(value).expect("stats serialize");
    hairblend::output::write_atomically(path, |tmp| {
        std::fs::write(tmp, json).map_err(|source| hairblend::output::ImageError::Io { path: tmp.into(), source })
    })
    .map_err(|e| e.to_string())
}

fn info(path: Option<&PathBuf>) -> Result<(), String> {
    let scene = load_scene(path)?;
    let c = &scene.camera;
    println!("scene: {}", scene.source.display());
    println!(
        "camera: origin {:?} target {:?} up {:?} fov_y {}° {}×{}",
        c.origin.to_array(),
        c.target.to_array(),
        c.up.to_array(),
        c.fov_y_deg,
        c.width,
        c.height
    );
    println!("ambient: {:?}  background: {:?}", scene.ambient.to_array(), scene.background);
    for l in &scene.lights {
        let s = &l.shadow;
        let shadow = if s.enabled {
            format!("shadow {}² bias {} filter {} px × {} samples", s.resolution, s.bias, s.filter_radius, s.samples)
        } else {
            "no shadow".into()
        };
        println!("light {}: {:?} intensity {:?}, {shadow}", l.name, l.kind, l.intensity.to_array());
    }
    for h in &scene.hair {
        let hd = h.file.header();
        println!(
            "hair {}: {} — {} strands, {} points, {} segments, {} chunks",
            h.name,
            h.file.path().display(),
            hd.strand_count,
            hd.point_count,
            hd.segment_count,
            hd.chunk_count
        );
    }
    for o in &scene.objects {
        println!("object {}: {} triangles", o.name, o.mesh.triangles.len());
    }
    if let Some(p) = &scene.plate {
        println!("plate: {}", p.display());
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // Ctrl-C and SIGTERM stop the render at its next check; it then removes its
    // temporary files and spills before exiting with an error.
    let _ = ctrlc::set_handler(hairblend::render::request_stop);
    let result = match cli.command {
        Command::Render(args) => args.validate().and_then(|job| {
            let output = job.output.clone();
            run_render(job)
                .map(|s| eprintln!("{}: {}×{}, {}, {:.3} s", output.display(), s.width, s.height, s.drawn, s.seconds))
        }),
        Command::Info { scene } => info(scene.as_ref()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("hairblend: {e}");
            ExitCode::FAILURE
        }
    }
}
