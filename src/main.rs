//! The `hairblend` command: render a scene (a still or a sequence), or describe it.

mod cli;

use clap::{Parser, Subcommand};
use cli::{RenderArgs, RenderJob};
use hairblend::outln;
use hairblend::render::RenderStats;
use hairblend::scene::{self, AnimatedScene};
use hairblend::write::{ExrStream, FrameSink, PngStream, Tee};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "hairblend", version, about = "Render explicit hair strands by pixel blending and shadow buffers")]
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

fn load_sequence(path: Option<&PathBuf>) -> Result<AnimatedScene, String> {
    match path {
        Some(p) => scene::load_sequence(p),
        None => scene::file::default_sequence(),
    }
    .map_err(|e| e.to_string())
}

/// `hairblend render`: a still, or a sequence of frames. `Ok(false)`: some frames failed.
fn render(args: RenderArgs) -> Result<bool, String> {
    // Dropped on any failure below: what the run wrote and the folders it made go.
    let outputs = args.check_outputs()?;
    let animated = load_sequence(args.scene.as_ref())?;
    if args.is_sequence(&animated) {
        let job = args.sequence(animated)?;
        let report = hairblend::sequence::run(&job).map_err(|e| e.to_string())?;
        for (frame, e) in &report.failed {
            eprintln!("hairblend: frame {frame} failed: {e}");
        }
        if report.success() {
            outputs.keep();
        }
        return Ok(report.success());
    }
    let job = args.still(animated.base().clone())?;
    let output = job.output.clone();
    // The EXR is renamed into place before the PNG and the stats are finished: a
    // failure of either removes it again (through `outputs`).
    let s = run_render(job)?;
    outputs.keep();
    eprintln!("{}: {}×{}, {}, {:.3} s", output.display(), s.width, s.height, s.drawn, s.seconds);
    Ok(true)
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
        hairblend::output::write_exr(&frame, &job.output, job.exr, &[]).map_err(|e| e.to_string())?;
        if let Some(png) = &job.png {
            hairblend::output::write_png(&frame, png).map_err(|e| e.to_string())?;
        }
        stats.seconds.total += t.elapsed().as_secs_f64();
        if let Some(path) = &job.stats {
            write_json(path, &stats)?;
        }
        let drawn =
            format!("reference at {} spp, {} segments, {} shadow rays", stats.spp, stats.segments, stats.shadow_rays);
        return Ok(Summary { width: stats.width, height: stats.height, drawn, seconds: stats.seconds.total });
    }
    // The fast path streams rows into the files as they are blended.
    let mut sinks: Vec<Box<dyn FrameSink>> = vec![Box::new(ExrStream::create(&job.output, job.exr, &[]))];
    if let Some(png) = &job.png {
        sinks.push(Box::new(PngStream::create(png)));
    }
    let stats = hairblend::render::render_to(&job.scene, &job.settings, &mut Tee(sinks)).map_err(|e| e.to_string())?;
    if let Some(path) = &job.stats {
        write_json(path, &stats)?;
    }
    let s: &RenderStats = &stats;
    let drawn = format!("{} segments drawn", s.project.segments_drawn);
    Ok(Summary { width: s.width, height: s.height, drawn, seconds: s.seconds.total })
}

fn write_json(path: &std::path::Path, value: &impl serde::Serialize) -> Result<(), String> {
    let json = serde_json::to_string_pretty(value).expect("stats serialize");
    hairblend::output::write_atomically(path, |tmp| {
        std::fs::write(tmp, json).map_err(|source| hairblend::output::ImageError::Io { path: path.into(), source })
    })
    .map_err(|e| e.to_string())
}

fn info(path: Option<&PathBuf>) -> Result<(), String> {
    let animated = load_sequence(path)?;
    if let Some(a) = animated.animation() {
        outln!("animation: frames {}-{} at {} fps (values below: frame {})", a.start, a.end, a.fps, a.start);
    }
    let scene = animated.scene_at(animated.first_frame()).map_err(|e| e.to_string())?;
    let c = &scene.camera;
    outln!("scene: {}", scene.source.display());
    outln!(
        "camera: origin {:?} target {:?} up {:?} fov_y {}° {}×{}",
        c.origin.to_array(),
        c.target.to_array(),
        c.up.to_array(),
        c.fov_y_deg,
        c.width,
        c.height
    );
    outln!("ambient: {:?}  background: {:?}", scene.ambient.to_array(), scene.background);
    for l in &scene.lights {
        let s = &l.shadow;
        let shadow = if s.enabled {
            let bias = s.bias.map_or(format!("{} texels", s.bias_texels), |b| format!("{b} scene units"));
            let technique = match s.technique {
                hairblend::scene::ShadowTechnique::Opacity => format!("deep opacity, {} layers", s.layers),
                hairblend::scene::ShadowTechnique::Buffer => "binary buffer".into(),
            };
            format!(
                "shadow {}² {technique}, bias {bias}, filter {} px × {} samples",
                s.resolution, s.filter_radius, s.samples
            )
        } else {
            "no shadow".into()
        };
        outln!("light {}: {:?} intensity {:?}, {shadow}", l.name, l.kind, l.intensity.to_array());
    }
    for h in &scene.hair {
        let hd = h.file.header();
        outln!(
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
        outln!("object {}: {} triangles", o.name, o.mesh.triangles.len());
    }
    if let Some(p) = &scene.plate {
        outln!("plate: {}", p.display());
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // Ctrl-C and SIGTERM stop the render at its next check; it then removes its
    // temporary files and spills before exiting with an error.
    hairblend::stop::install_handler();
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
