//! The `hairblend` command: render a scene (a still, a part of one, or a sequence),
//! merge the parts of a frame, or describe a scene.

mod cli;
mod scene_info;

use clap::{Parser, Subcommand};
use cli::{MergeArgs, RenderArgs, RenderJob};
use hairblend::cancel::CancelToken;
use hairblend::image::sink::{ExrStream, FrameSink, PngStream, Tee};
use hairblend::outln;
use hairblend::render::RenderStats;
use hairblend::scene::{self, AnimatedScene};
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
    /// Merge the parts of one frame (`render --region` or `--part`) into the whole
    /// frame's EXR, bit for bit the pixels of a whole render.
    Merge(MergeArgs),
    /// Print what a scene holds, resolved (framed camera, default lights, bounds),
    /// without rendering it.
    Info {
        /// The scene file (TOML), or a hair file of any format hairconv reads; the
        /// embedded default scene without one.
        scene: Option<PathBuf>,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}

/// Loads a scene file (`.toml`), a hair file of any other format (framed and lit
/// by default), or the embedded default scene. A scene file's shadow buffers and
/// generated hair are checked against `mem_budget` before any hair is generated.
fn load_sequence(path: Option<&PathBuf>, mem_budget: u64) -> Result<AnimatedScene, String> {
    let options = scene::LoadOptions { mem_budget, cancel: cancel().clone(), ..Default::default() };
    match path {
        Some(p) if p.extension().is_some_and(|x| x == "toml") => scene::load_sequence_with(p, &options),
        Some(p) => scene::file::hair_file_sequence(p, &options),
        None => scene::file::default_sequence(),
    }
    .map_err(|e| e.to_string())
}

/// Prints a warning, or with `strict` makes it the error (`after` ends its text).
fn warn(what: impl std::fmt::Display, strict: bool, after: &str) -> Result<(), String> {
    if strict {
        return Err(format!("{what} (a warning; --strict makes it an error{after})"));
    }
    eprintln!("hairblend: warning: {what}");
    Ok(())
}

/// Prints what loading chose and found (unless `quiet`, which keeps warnings);
/// with `strict`, a warning is the error.
fn report_notices(animated: &AnimatedScene, quiet: bool, strict: bool) -> Result<(), String> {
    for n in animated.notices() {
        if n.is_warning() {
            warn(n, strict, "")?;
        } else if !quiet {
            eprintln!("hairblend: note: {n}");
        }
    }
    Ok(())
}

/// Warns (or with `strict` refuses) when the camera of `scene` sees none of its hair.
fn check_hair_in_view(scene: &scene::Scene, strict: bool) -> Result<(), String> {
    let seen = scene.hair.iter().any(|h| scene::framing::sees_hair(&scene.camera, &h.file, &h.world_from_hair));
    if scene.hair.is_empty() || seen {
        return Ok(());
    }
    let what = "no hair lies in the camera's view (check the camera's origin, target and fov_y_deg, or leave them out to frame the hair)";
    warn(what, strict, "")
}

/// `hairblend render`: a still, or a sequence of frames. `Ok(false)`: some frames failed.
fn render(args: RenderArgs) -> Result<bool, String> {
    // Dropped on any failure below: what the run wrote and the folders it made go.
    let outputs = args.check_outputs()?;
    let budget = args.mem_budget.unwrap_or_else(hairblend::memory::default_budget);
    let animated = load_sequence(args.scene.as_ref(), budget)?;
    report_notices(&animated, args.quiet, args.strict)?;
    check_hair_in_view(animated.base(), args.strict)?;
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
    let strict = args.strict;
    let job = args.still(animated.base().clone())?;
    let has_hair = !job.scene.hair.is_empty();
    let output = job.output.clone();
    // The EXR is renamed into place before the PNG and the stats are finished: a
    // failure of either removes it again (through `outputs`).
    let s = run_render(&job)?;
    if has_hair && s.segments == 0 {
        // An error here drops `outputs`, which removes what this run wrote.
        let what = "no hair was drawn: every strand is outside the view or hidden behind the objects";
        warn(what, strict, "; nothing written")?;
    }
    outputs.keep();
    eprintln!("{}: {}×{}, {}, {:.3} s", output.display(), s.width, s.height, s.drawn, s.seconds);
    Ok(true)
}

/// What the render printed in the end: size, what was drawn, seconds.
struct Summary {
    width: u32,
    height: u32,
    drawn: String,
    /// Hair segments that reached the image.
    segments: u64,
    seconds: f64,
}

fn run_render(job: &RenderJob) -> Result<Summary, String> {
    if let Some(settings) = &job.reference {
        let (frame, mut stats) =
            hairblend::reference::render_cancellable(&job.scene, settings, cancel()).map_err(|e| e.to_string())?;
        let t = std::time::Instant::now();
        hairblend::image::sink::write_exr(&frame, &job.output, job.exr, &[]).map_err(|e| e.to_string())?;
        if let Some(png) = &job.png {
            hairblend::image::sink::write_png(&frame, png, job.preview, &[]).map_err(|e| e.to_string())?;
        }
        stats.seconds.total += t.elapsed().as_secs_f64();
        if let Some(path) = &job.stats {
            write_json(path, &stats)?;
        }
        let drawn =
            format!("reference at {} spp, {} segments, {} shadow rays", stats.spp, stats.segments, stats.shadow_rays);
        let segments = stats.segments;
        return Ok(Summary { width: stats.width, height: stats.height, drawn, segments, seconds: stats.seconds.total });
    }
    // The fast path streams rows into the files as they are blended. A part carries
    // the fingerprint of its frame, which `merge` compares.
    let mut tag = Vec::new();
    if job.settings.crop.is_some() {
        let plate = job.settings.plate.clone().or_else(|| job.scene.plate.clone());
        let options = hairblend::render::fingerprint::FrameOptions {
            compositing: job.settings.compositing,
            half: job.exr.half,
            lod: job.settings.lod,
        };
        let fingerprint = hairblend::render::fingerprint::Fingerprinter::default()
            .still(&job.scene, plate.as_deref(), &options)
            .map_err(|e| format!("{}: {e}", plate.as_deref().unwrap_or(std::path::Path::new("?")).display()))?;
        let text = hairblend::render::fingerprint::to_text(fingerprint);
        tag.push((hairblend::image::region::FINGERPRINT_ATTRIBUTE.to_string(), text));
    }
    let mut sinks: Vec<Box<dyn FrameSink>> = vec![Box::new(ExrStream::create(&job.output, job.exr, &tag))];
    if let Some(png) = &job.png {
        sinks.push(Box::new(PngStream::create(png, job.preview, &[])));
    }
    let stats =
        hairblend::render::render(&job.scene, &job.settings, None, &mut Tee(sinks), cancel()).map_err(|e| match e {
            hairblend::RenderError::Crop(_) => format!("{}: {e}", job.output.display()),
            e => e.to_string(),
        })?;
    if let Some(path) = &job.stats {
        write_json(path, &stats)?;
    }
    let s: &RenderStats = &stats;
    let drawn = format!("{} segments drawn", s.project.segments_drawn);
    let segments = s.project.segments_drawn;
    Ok(Summary { width: s.width, height: s.height, drawn, segments, seconds: s.seconds.total })
}

fn write_json(path: &std::path::Path, value: &impl serde::Serialize) -> Result<(), String> {
    let json = serde_json::to_string_pretty(value).expect("stats serialize");
    hairblend::files::atomic::write(path, json.as_bytes()).map_err(|e| e.to_string())
}

/// `hairblend merge`: the parts into the frame, or nothing written.
fn merge(args: &MergeArgs) -> Result<(), String> {
    let outputs = args.check_outputs()?;
    let options = hairblend::image::merge::MergeOptions::default();
    let report = hairblend::image::merge::merge(&args.parts, &args.output, options).map_err(|e| e.to_string())?;
    outputs.keep();
    eprintln!("{}: {}×{}, merged from {} parts", args.output.display(), report.width, report.height, report.parts);
    Ok(())
}

fn info(path: Option<&PathBuf>, json: bool) -> Result<(), String> {
    let info = scene_info::SceneInfo::of(&load_sequence(path, hairblend::memory::default_budget())?)?;
    if json {
        outln!("{}", serde_json::to_string_pretty(&info).expect("scene info serializes"));
    } else {
        hairblend::out!("{info}");
    }
    Ok(())
}

/// The token Ctrl-C and SIGTERM cancel: the binary's own, made and connected to
/// the signals first thing in `main` (the library keeps no process-wide state).
fn cancel() -> &'static CancelToken {
    static TOKEN: std::sync::OnceLock<CancelToken> = std::sync::OnceLock::new();
    TOKEN.get_or_init(CancelToken::new)
}

fn main() -> ExitCode {
    // Ctrl-C and SIGTERM stop the render at its next check; it then removes its
    // temporary files and spills before exiting with an error.
    // (First of all, before the flags are parsed: a signal that comes before the
    // handler kills the process with nothing cleaned.)
    hairblend::cancel::cancel_on_signals(cancel());
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Render(args) => render(args),
        Command::Merge(args) => merge(&args).map(|()| true),
        Command::Info { scene, json } => info(scene.as_ref(), json).map(|()| true),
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
