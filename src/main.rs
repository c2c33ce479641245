//! The `hairblend` command: render a scene, or describe it.

use clap::{Parser, Subcommand};
use hairblend::animation::{FramePattern, FrameRange};
use hairblend::blend::Compositing;
use hairblend::render::{RenderSettings, RenderStats};
use hairblend::scene::{self, AnimatedScene, Scene};
use hairblend::sequence::{Progress, SequenceJob};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "hairblend",
    version,
    about = "Render explicit hair strands by pixel blending and shadow buffers"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

// Parsed once per run: the size of the render variant does not matter.
#[allow(clippy::large_enum_variant)]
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
    /// Render these frames: N, A-B or A-B:STEP (inclusive). Paths may then hold
    /// `{frame}` or `{frame:04}`; an animated scene renders its whole range without it.
    #[arg(long)]
    frames: Option<FrameRange>,
    /// Skip frames whose output is whole and made from the same inputs.
    #[arg(long)]
    resume: bool,
    /// Go on rendering the other frames when one fails (the exit code still fails).
    #[arg(long)]
    keep_going: bool,
    /// Print nothing but failures.
    #[arg(long, short)]
    quiet: bool,
    /// Append a JSON line per frame (and a summary) to this file.
    #[arg(long)]
    log: Option<PathBuf>,
    /// Rebuild shadow buffers every frame instead of reusing them while lights and
    /// geometry hold still (same images; for measurements).
    #[arg(long)]
    no_reuse: bool,
}

/// Validated render settings and what to do with the result.
struct RenderJob {
    scene: Scene,
    settings: RenderSettings,
    output: PathBuf,
    png: Option<PathBuf>,
    stats: Option<PathBuf>,
    half: bool,
}

fn load_sequence(path: Option<&PathBuf>) -> Result<AnimatedScene, String> {
    match path {
        Some(p) => scene::load_sequence(p),
        None => scene::file::default_sequence(),
    }
    .map_err(|e| e.to_string())
}

/// `hairblend render`: a still, or a sequence of frames.
fn render(args: RenderArgs) -> Result<bool, String> {
    let animated = load_sequence(args.scene.as_ref())?;
    if args.is_sequence(&animated) {
        let job = args.sequence(animated)?;
        let report = hairblend::sequence::run(&job).map_err(|e| e.to_string())?;
        for (frame, e) in &report.failed {
            eprintln!("hairblend: frame {frame} failed: {e}");
        }
        return Ok(report.success());
    }
    let job = args.validate(animated.base().clone())?;
    let output = job.output.clone();
    let s = run_render(job)?;
    eprintln!(
        "{}: {}×{}, {} segments drawn, {:.3} s",
        output.display(),
        s.width,
        s.height,
        s.project.segments_drawn,
        s.seconds.total + s.seconds.write
    );
    Ok(true)
}

impl RenderArgs {
    /// A sequence when asked for frames, resume, a log, or when the scene is animated.
    fn is_sequence(&self, scene: &AnimatedScene) -> bool {
        self.frames.is_some()
            || self.resume
            || self.keep_going
            || self.log.is_some()
            || scene.is_animated()
    }

    fn sequence(self, scene: AnimatedScene) -> Result<SequenceJob, String> {
        self.check_flags()?;
        if self.stats.is_some() {
            return Err(
                "--stats is for a still: a sequence writes its stats with --log FILE.jsonl".into(),
            );
        }
        let frames: Vec<u32> = match (self.frames, scene.frame_range()) {
            (Some(r), _) | (None, Some(r)) => r.frames().collect(),
            (None, None) => vec![scene.first_frame()],
        };
        let pattern = |flag: &str, p: &PathBuf| {
            FramePattern::parse(&p.to_string_lossy()).map_err(|e| format!("{flag}: {e}"))
        };
        let progress = if self.quiet {
            Progress::Quiet
        } else {
            Progress::Auto
        };
        Ok(SequenceJob {
            frames,
            output: pattern("-o", &self.output)?,
            png: self.png.as_ref().map(|p| pattern("--png", p)).transpose()?,
            plate: self
                .plate
                .as_ref()
                .map(|p| pattern("--plate", p))
                .transpose()?,
            shadow_maps: self
                .shadow_maps
                .as_ref()
                .map(|p| pattern("--shadow-maps", p))
                .transpose()?,
            settings: RenderSettings {
                threads: self.threads,
                tile_size: self.tile_size,
                compositing: self.compositing(),
                plate: None,
                shadow_maps: None,
            },
            width: self.width,
            height: self.height,
            half: self.half,
            resume: self.resume,
            keep_going: self.keep_going,
            reuse: !self.no_reuse,
            log: self.log,
            progress,
            scene,
        })
    }

    fn compositing(&self) -> Compositing {
        if self.under {
            Compositing::Under {
                opaque_at: self.opaque_at,
            }
        } else {
            Compositing::Over
        }
    }

    fn check_flags(&self) -> Result<(), String> {
        if let Some(t) = self.threads
            && !(1..=1024).contains(&t)
        {
            return Err(format!("--threads {t}: must be 1..=1024"));
        }
        if !(1..=4096).contains(&self.tile_size) {
            return Err(format!("--tile-size {}: must be 1..=4096", self.tile_size));
        }
        if !(self.opaque_at > 0.0 && self.opaque_at <= 1.0) {
            return Err(format!(
                "--opaque-at {}: must lie in (0, 1]",
                self.opaque_at
            ));
        }
        Ok(())
    }

    fn validate(self, mut scene: Scene) -> Result<RenderJob, String> {
        self.check_flags()?;
        if let Some(w) = self.width {
            scene.camera.width = w;
        }
        if let Some(h) = self.height {
            scene.camera.height = h;
        }
        scene
            .camera
            .validate()
            .map_err(|e| format!("--width/--height: {e}"))?;
        let compositing = self.compositing();
        let settings = RenderSettings {
            threads: self.threads,
            tile_size: self.tile_size,
            compositing,
            plate: self.plate,
            shadow_maps: self.shadow_maps,
        };
        Ok(RenderJob {
            scene,
            settings,
            output: self.output,
            png: self.png,
            stats: self.stats,
            half: self.half,
        })
    }
}

fn run_render(job: RenderJob) -> Result<RenderStats, String> {
    let (frame, mut stats) =
        hairblend::render::render(&job.scene, &job.settings).map_err(|e| e.to_string())?;
    let t = std::time::Instant::now();
    hairblend::output::write_exr(&frame, &job.output, job.half, &[]).map_err(|e| e.to_string())?;
    if let Some(png) = &job.png {
        hairblend::output::write_png(&frame, png).map_err(|e| e.to_string())?;
    }
    stats.seconds.write = t.elapsed().as_secs_f64();
    if let Some(path) = &job.stats {
        let json = serde_json::to_string_pretty(&stats).expect("stats serialize");
        hairblend::output::write_atomically(path, |tmp| {
            std::fs::write(tmp, json).map_err(|source| hairblend::output::ImageError::Io {
                path: tmp.into(),
                source,
            })
        })
        .map_err(|e| e.to_string())?;
    }
    Ok(stats)
}

fn info(path: Option<&PathBuf>) -> Result<(), String> {
    let animated = load_sequence(path)?;
    if let Some(a) = animated.animation() {
        println!(
            "animation: frames {}-{} at {} fps (values below: frame {})",
            a.start, a.end, a.fps, a.start
        );
    }
    let scene = animated
        .scene_at(animated.first_frame())
        .map_err(|e| e.to_string())?;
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
    println!(
        "ambient: {:?}  background: {:?}",
        scene.ambient.to_array(),
        scene.background
    );
    for l in &scene.lights {
        let s = &l.shadow;
        let shadow = if s.enabled {
            format!(
                "shadow {}² bias {} filter {} px × {} samples",
                s.resolution, s.bias, s.filter_radius, s.samples
            )
        } else {
            "no shadow".into()
        };
        println!(
            "light {}: {:?} intensity {:?}, {shadow}",
            l.name,
            l.kind,
            l.intensity.to_array()
        );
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
    let result = match cli.command {
        Command::Render(args) => render(args),
        Command::Info { scene } => info(scene.as_ref()).map(|_| true),
    };
    match result {
        Ok(true) => ExitCode::SUCCESS,
        // Some frames failed; each was reported as it failed.
        Ok(false) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("hairblend: {e}");
            ExitCode::FAILURE
        }
    }
}
