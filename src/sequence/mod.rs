//! The frame loop: a range of frames of a scene rendered to numbered files.
//!
//! Input: a [`SequenceJob`] — an [`AnimatedScene`], the frames, output patterns
//! and what to do on resume and failure. Output: one EXR (and optional PNG) per
//! frame, a JSON-lines log, progress on the terminal, and a [`SequenceReport`].
//!
//! The log is appended to, so it may hold several runs: every line of a run,
//! the summary included, carries the same `run` id (start time and process id).
//! Every frame asked for gets a line: `rendered`, `skipped`, `failed`, or
//! `not_attempted` for frames never begun (after a failure without `keep_going`,
//! or after the job's cancel token is cancelled — Ctrl-C — which ends the run even
//! with `keep_going`).
//!
//! Order of work: every frame the job asks for is checked before the first is
//! rendered (frame in range, values valid, per-frame files present, outputs
//! distinct, and the memory plan of the settings within the budget:
//! [`crate::render::footprint`]), so a bad scene fails at once, naming its line or
//! the missing file;
//! then every frame's outputs are checked ([`Destinations`]: not a folder, the
//! folders made when missing and able to take a file) and stale temporaries of
//! the job's outputs removed (a killed run leaves them); then frame by frame:
//! scene, fingerprint, resume check, then the render through the one entry point
//! ([`crate::render::render`], with the frame cache), its rows streamed into the
//! PNG and the EXR as they are blended (no frame is held in memory). A frame with
//! motion blur (`[camera] shutter`, something moving within it) is its sub-frames'
//! scenes ([`AnimatedScene::blur_scenes`]) averaged by
//! [`crate::render::motion::render_blurred`], which holds one frame of sums; its
//! fingerprint folds the sub-frames' in order. With [`SequenceJob::reference`]
//! each frame is the reference instead ([`crate::reference::motion`]: a blurred
//! frame traced at `min(spp, 64)` times within the shutter, each pixel sample at
//! its own), held in memory and written PNG first, then EXR; its fingerprint folds
//! in the reference's settings, so resume never takes a fast frame for it.
//!
//! Invariants:
//! - *Frames are independent.* A frame's pixels depend on the scene file, the
//!   files it names and the frame number, never on the frames rendered before it
//!   (shadow reuse gives bit-identical buffers, see [`crate::render::reuse`]), so ranges
//!   split across machines give the same files, byte for byte, as one run.
//! - *Files appear whole.* Each file is written under a temporary name and renamed
//!   when complete; the PNG is written before the EXR, so an EXR under its final
//!   name means its frame is done (a frame whose EXR fails loses its PNG too).
//!   Finished frames stay when a later one fails; a folder the run made that is
//!   still empty when the run fails is removed again.
//! - *Resume trusts only what it checks.* A frame is skipped only if its EXR reads
//!   back whole, carries the fingerprint of this frame's inputs
//!   ([`crate::render::fingerprint`]), and its PNG (when asked for) decodes and carries the
//!   same fingerprint and preview settings (exposure, tone curve) in text chunks.
//! - The EXR header carries exactly one extra attribute: the exr crate writes
//!   extra attributes in hash-map order, so two would make the bytes differ from
//!   run to run.
//!
//! Cost: per frame, the render, plus a fingerprint (hair headers and chunk tables)
//! and, on resume, one read of the existing EXR.

use crate::animation::FramePattern;
use crate::error::IoError;
use crate::files::destination::{DestinationError, Destinations};
use crate::image::sink::{ExrStream, FrameSink, PngStream, Tee};
use crate::render::FrameCache;
use crate::render::fingerprint::{self, Fingerprinter, FrameOptions};
use crate::render::{RenderSettings, RenderStats};
use crate::scene::{AnimatedScene, Scene, SceneError};
use std::collections::BTreeSet;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// How progress is shown.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Progress {
    /// A bar when stdout is a terminal, lines otherwise.
    Auto,
    Bar,
    /// One line per frame on stdout.
    Lines,
    /// Nothing but failures (on stderr).
    Quiet,
}

/// A sequence to render.
pub struct SequenceJob {
    pub scene: AnimatedScene,
    pub frames: Vec<u32>,
    pub output: FramePattern,
    pub png: Option<FramePattern>,
    /// A plate per frame (or one plate) to composite onto, overriding the scene's.
    pub plate: Option<FramePattern>,
    /// A folder per frame for the shadow buffers.
    pub shadow_maps: Option<FramePattern>,
    /// Everything but the plate and shadow-map folder, which are per frame.
    pub settings: RenderSettings,
    pub width: Option<u32>,
    pub height: Option<u32>,
    /// How the frames' EXRs are stored.
    pub exr: crate::image::sink::ExrEncoding,
    /// How the PNGs (with `png`) are made from the linear frames; the EXRs do not
    /// depend on it.
    pub preview: crate::image::preview::Preview,
    pub resume: bool,
    pub keep_going: bool,
    /// Reuse shadow buffers across frames (off: rebuild the same buffers every frame).
    pub reuse: bool,
    /// Append one JSON object per frame here (and a summary), each with the run's id.
    pub log: Option<PathBuf>,
    pub progress: Progress,
    /// Cancelled: the frame being rendered stops, the frames not yet begun are not
    /// attempted (the binary cancels it on Ctrl-C and SIGTERM).
    pub cancel: crate::cancel::CancelToken,
    /// Render each frame with the reference instead of the fast path
    /// (`--reference`; `settings` then only sizes the up-front checks).
    pub reference: Option<crate::reference::ReferenceSettings>,
}

/// What a run did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SequenceReport {
    pub rendered: Vec<u32>,
    pub skipped: Vec<u32>,
    pub failed: Vec<(u32, String)>,
    /// Frames not started: an earlier one failed (without `keep_going`), or a stop
    /// was requested ([`crate::cancel`], e.g. Ctrl-C).
    pub not_attempted: Vec<u32>,
    /// Whether a stop was requested (Ctrl-C): the run ended early, or its last frame was cut short.
    pub interrupted: bool,
    pub seconds: f64,
}

impl SequenceReport {
    /// Whether every frame was rendered or found current.
    pub fn success(&self) -> bool {
        self.failed.is_empty() && self.not_attempted.is_empty()
    }
}

/// A problem found before any frame was rendered (or writing the log).
#[derive(Debug, thiserror::Error)]
pub enum SequenceError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error("no frames to render")]
    NoFrames,
    /// An output pattern without `{frame}` for several frames (`flag` names it).
    #[error("{flag} `{pattern}` names one file for {frames} frames: put `{{frame}}` (e.g. `{{frame:04}}`) in it")]
    OneOutput { flag: &'static str, pattern: String, frames: usize },
    #[error("a frame is listed twice")]
    FrameTwice,
    #[error("--plate: {0}")]
    MissingPlate(crate::animation::pattern::MissingFrame),
    /// The scene's camera with `--width`/`--height` applied.
    #[error("--width/--height: {0}")]
    Camera(#[from] crate::camera::CameraError),
    #[error(transparent)]
    Io(#[from] IoError),
    #[error(transparent)]
    Destination(#[from] DestinationError),
    /// What the settings size cannot fit the memory budget plus its allowance.
    #[error(transparent)]
    Memory(#[from] Box<crate::memory::plan::OverBudget>),
}

/// Why one frame failed (the report and the log keep its text).
#[derive(Debug, thiserror::Error)]
enum FrameError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// The plate could not be read for the fingerprint.
    #[error(transparent)]
    Io(#[from] IoError),
    #[error(transparent)]
    Render(#[from] crate::render::RenderError),
    #[error(transparent)]
    Image(#[from] crate::image::ImageError),
    #[error(transparent)]
    Reference(#[from] crate::reference::ReferenceError),
}

/// Why a frame on disk is not current ([`is_current`]): resume renders it again.
#[derive(Debug, thiserror::Error)]
pub enum NotCurrent {
    #[error("no file")]
    NoFile,
    /// The EXR does not read back whole.
    #[error("{}: {source}", path.display())]
    Exr { path: PathBuf, source: exr::error::Error },
    /// The PNG does not decode.
    #[error("{}: {source}", path.display())]
    Png { path: PathBuf, source: png::DecodingError },
    #[error("{}: PNG too large", path.display())]
    PngTooLarge { path: PathBuf },
    #[error(transparent)]
    Io(#[from] IoError),
    /// Made from other inputs (or by a version that wrote no fingerprint).
    #[error("{}: fingerprint {found:?} is not {wanted}", path.display())]
    Fingerprint { path: PathBuf, found: Option<String>, wanted: String },
    /// A PNG made with other preview settings (exposure, tone curve).
    #[error("{}: preview {made:?} is not {wanted}", path.display())]
    Preview { path: PathBuf, made: Option<String>, wanted: String },
}

/// How one frame ended.
enum Outcome {
    Rendered { stats: Box<RenderStats>, seconds: f64, fingerprint: String },
    Reference { stats: Box<crate::reference::ReferenceStats>, seconds: f64, fingerprint: String },
    Skipped { fingerprint: String },
}

/// Renders the job's frames; per-frame failures are in the report, problems
/// found up front are the error.
pub fn run(job: &SequenceJob) -> Result<SequenceReport, SequenceError> {
    let start = Instant::now();
    check(job)?;
    let mut outputs = Destinations::new();
    // The log records the failures, so it stays whatever happens.
    if let Some(path) = &job.log {
        outputs.kept_file("--log", path)?;
    }
    prepare_outputs(job, &mut outputs)?;
    let mut log = match &job.log {
        None => None,
        Some(path) => Some(open_log(path)?),
    };
    let run = run_id();
    let display = Display::new(job.progress, job.frames.len());
    let mut cache = FrameCache::new(job.reuse);
    let mut fingerprints = Fingerprinter::default();
    let mut report = SequenceReport::default();
    for (index, &frame) in job.frames.iter().enumerate() {
        // Checked before each frame: after Ctrl-C the frames not yet begun are not
        // attempted, even with --keep-going (each would only fail "interrupted").
        if job.cancel.is_cancelled() {
            report.not_attempted = job.frames[index..].to_vec();
            break;
        }
        let t = Instant::now();
        let result = render_frame(job, frame, &mut cache, &mut fingerprints, &mut |stage| display.stage(frame, stage));
        let output = job.output.path(frame);
        let mut line = serde_json::json!({
            "run": run,
            "frame": frame,
            "output": output,
            "seconds": t.elapsed().as_secs_f64(),
        });
        match result {
            Ok(Outcome::Rendered { stats, seconds, fingerprint }) => {
                display.done(
                    index,
                    frame,
                    &format!("rendered {} in {seconds:.3} s{}", output.display(), reuse_note(&stats)),
                );
                line["status"] = "rendered".into();
                line["fingerprint"] = fingerprint.into();
                line["reused"] = serde_json::json!({
                    "shadow_maps": stats.shadow_maps_reused,
                    "static_hair_layers": static_layers(&job.scene),
                });
                line["files_read"] = serde_json::json!(job.scene.files_at(frame));
                line["stats"] = serde_json::to_value(&*stats).unwrap_or_default();
                report.rendered.push(frame);
            }
            Ok(Outcome::Reference { stats, seconds, fingerprint }) => {
                let what = format!("rendered {} in {seconds:.3} s (reference, {} spp)", output.display(), stats.spp);
                display.done(index, frame, &what);
                line["status"] = "rendered".into();
                line["reference"] = true.into();
                line["fingerprint"] = fingerprint.into();
                line["files_read"] = serde_json::json!(job.scene.files_at(frame));
                line["stats"] = serde_json::to_value(&*stats).unwrap_or_default();
                report.rendered.push(frame);
            }
            Ok(Outcome::Skipped { fingerprint }) => {
                display.done(index, frame, &format!("skipped, {} is current", output.display()));
                line["status"] = "skipped".into();
                line["fingerprint"] = fingerprint.into();
                report.skipped.push(frame);
            }
            Err(e) => {
                let e = e.to_string();
                display.failed(index, frame, &e);
                line["status"] = "failed".into();
                line["error"] = e.clone().into();
                report.failed.push((frame, e));
            }
        }
        if let Some(log) = &mut log {
            write_log(log, job, &line)?;
        }
        if !report.failed.is_empty() && !job.keep_going {
            report.not_attempted = job.frames[index + 1..].to_vec();
            break;
        }
    }
    // Also when the stop cut a frame short and, without `keep_going`, ended the run.
    report.interrupted = job.cancel.is_cancelled();
    report.seconds = start.elapsed().as_secs_f64();
    display.finish(&report);
    if let Some(log) = &mut log {
        // A line per frame never begun, so the log accounts for every frame asked for.
        let reason = if report.interrupted { "stop requested (Ctrl-C or SIGTERM)" } else { "an earlier frame failed" };
        for &frame in &report.not_attempted {
            let line = serde_json::json!({
                "run": run,
                "frame": frame,
                "output": job.output.path(frame),
                "status": "not_attempted",
                "reason": reason,
            });
            write_log(log, job, &line)?;
        }
        let summary = serde_json::json!({
            "run": run,
            "summary": true,
            "frames": job.frames.len(),
            "rendered": report.rendered.len(),
            "skipped": report.skipped.len(),
            "failed": report.failed.iter().map(|(f, e)| serde_json::json!({"frame": f, "error": e})).collect::<Vec<_>>(),
            "not_attempted": report.not_attempted,
            "interrupted": report.interrupted,
            "success": report.success(),
            "seconds": report.seconds,
        });
        write_log(log, job, &summary)?;
    }
    if report.success() {
        outputs.keep();
    }
    Ok(report)
}

fn reuse_note(stats: &RenderStats) -> String {
    match stats.shadow_maps_reused {
        0 => String::new(),
        n => format!(", {n} shadow buffer{} reused", if n == 1 { "" } else { "s" }),
    }
}

fn static_layers(scene: &AnimatedScene) -> usize {
    (0..scene.base().hair.len()).filter(|&i| scene.hair_is_static(i)).count()
}

/// Everything that can be known before the first frame.
fn check(job: &SequenceJob) -> Result<(), SequenceError> {
    if job.frames.is_empty() {
        return Err(SequenceError::NoFrames);
    }
    let several = job.frames.len() > 1;
    for (flag, p) in
        [("-o", Some(&job.output)), ("--png", job.png.as_ref()), ("--shadow-maps", job.shadow_maps.as_ref())]
    {
        if let Some(p) = p
            && several
            && !p.has_frame()
        {
            return Err(SequenceError::OneOutput { flag, pattern: p.to_string(), frames: job.frames.len() });
        }
    }
    let distinct: BTreeSet<&u32> = job.frames.iter().collect();
    if distinct.len() != job.frames.len() {
        return Err(SequenceError::FrameTwice);
    }
    job.scene.check_frames(job.frames.iter().copied())?;
    if let Some(p) = &job.plate {
        for &f in &job.frames {
            if !p.path(f).is_file() {
                let missing =
                    crate::animation::pattern::MissingFrame { frame: f, path: p.path(f), pattern: p.to_string() };
                return Err(SequenceError::MissingPlate(missing));
            }
        }
    }
    let mut camera = job.scene.base().camera.clone();
    camera.width = job.width.unwrap_or(camera.width);
    camera.height = job.height.unwrap_or(camera.height);
    camera.validate()?;
    // The memory plan of the first frame: lights, shadow settings, the image size
    // and the generated hair hold for every frame, so a run that cannot fit is
    // refused before any frame is begun (each frame's render checks its own again).
    let mut scene = job.scene.base().clone();
    scene.camera = camera;
    let settings = RenderSettings {
        plate: job.plate.as_ref().map(|p| p.path(job.frames[0])),
        shadow_maps: job.shadow_maps.as_ref().map(|p| p.path(job.frames[0])),
        // A frame the shutter blurs holds its sub-frames' sums beside each of them.
        blur_sub_frame: job.scene.shutter().is_some_and(|s| s.time_samples > 1),
        ..job.settings.clone()
    };
    let threads = settings.threads.unwrap_or_else(rayon::current_num_threads).max(1);
    crate::render::footprint(&scene, &settings, threads, crate::render::FrameUse::Sequence)
        .check(settings.mem_budget)?;
    Ok(())
}

/// Checks every frame's outputs (making their folders); checking a folder removes
/// the litter killed runs left there, never a live job's (`crate::files::litter`).
/// Frames are kept outputs: a finished frame stays when a later one fails.
fn prepare_outputs(job: &SequenceJob, checked: &mut Destinations) -> Result<(), SequenceError> {
    for &f in &job.frames {
        for (flag, p) in [("-o", Some(&job.output)), ("--png", job.png.as_ref())] {
            if let Some(p) = p {
                checked.kept_file(flag, &p.path(f))?;
            }
        }
        if let Some(p) = &job.shadow_maps {
            checked.kept_folder("--shadow-maps", &p.path(f))?;
        }
    }
    Ok(())
}

fn render_frame(
    job: &SequenceJob,
    frame: u32,
    cache: &mut FrameCache,
    fingerprints: &mut Fingerprinter,
    stage: &mut dyn FnMut(&str),
) -> Result<Outcome, FrameError> {
    stage("loading");
    // Motion blur: the frame's scenes at its shutter's times (one without blur);
    // the reference's times are its own.
    let mut scenes: Vec<Scene> = match &job.reference {
        Some(r) => job.scene.shutter_scenes(frame, crate::reference::motion::times_for(r.spp))?,
        None => job.scene.blur_scenes(frame)?,
    };
    for scene in &mut scenes {
        scene.camera.width = job.width.unwrap_or(scene.camera.width);
        scene.camera.height = job.height.unwrap_or(scene.camera.height);
    }
    let scene = &scenes[0];
    let mut settings = job.settings.clone();
    settings.plate = job.plate.as_ref().map(|p| p.path(frame));
    settings.shadow_maps = job.shadow_maps.as_ref().map(|p| p.path(frame));
    let plate = settings.plate.clone().or_else(|| scene.plate.clone());
    let options = FrameOptions { compositing: settings.compositing, half: job.exr.half, lod: settings.lod };
    let mut fingerprint = 0;
    for (i, scene) in scenes.iter().enumerate() {
        let f = fingerprints
            .frame(scene, plate.as_deref(), &options)
            .map_err(IoError::at(plate.as_deref().unwrap_or(Path::new("?"))))?;
        // One scene keeps its own fingerprint; sub-frames fold theirs in order.
        fingerprint = if i == 0 { f } else { crate::hash::Fnv64::new().u64(fingerprint).u64(f).finish() };
    }
    if let Some(r) = &job.reference {
        let mut h = crate::hash::Fnv64::new();
        h.u64(fingerprint).str("reference").u32(r.spp).f64(r.light_radius).u32(r.max_bounces);
        fingerprint = h.finish();
    }
    let fingerprint = fingerprint::to_text(fingerprint);
    let exr = job.output.path(frame);
    let png = job.png.as_ref().map(|p| p.path(frame));
    if job.resume {
        stage("checking");
        if is_current(&exr, png.as_deref().map(|p| (p, &job.preview)), &fingerprint).is_ok() {
            return Ok(Outcome::Skipped { fingerprint });
        }
    }
    stage("rendering");
    let t = Instant::now();
    let tag = [(fingerprint::ATTRIBUTE.to_string(), fingerprint.clone())];
    // The reference's frame is whole in memory when written: the PNG first, so
    // that the EXR, renamed into place last, marks a finished frame.
    if let Some(r) = &job.reference {
        let (image, stats) = crate::reference::motion::render_blurred_cancellable(&scenes, r, &job.cancel)?;
        let tag = [(fingerprint::ATTRIBUTE, fingerprint.clone())];
        if let Some(png) = &png {
            crate::image::sink::write_png(&image, png, job.preview, &tag)?;
        }
        if let Err(e) = crate::image::sink::write_exr(&image, &exr, job.exr, &tag) {
            if let Some(png) = &png {
                let _ = std::fs::remove_file(png);
            }
            return Err(e.into());
        }
        return Ok(Outcome::Reference { stats: Box::new(stats), seconds: t.elapsed().as_secs_f64(), fingerprint });
    }
    // Rows stream into the files as they are blended, as a still's do: the PNG
    // first, so that the EXR, renamed into place last, marks a finished frame.
    let mut sinks: Vec<Box<dyn FrameSink>> = Vec::new();
    if let Some(png) = &png {
        sinks.push(Box::new(PngStream::create(png, job.preview, &tag)));
    }
    sinks.push(Box::new(ExrStream::create(&exr, job.exr, &tag)));
    let rendered = crate::render::motion::render_blurred(&scenes, &settings, Some(cache), &mut Tee(sinks), &job.cancel);
    let stats = match rendered {
        Ok(stats) => stats,
        Err(e) => {
            // A frame is its EXR: without it, its PNG is no finished output either.
            if let Some(png) = &png {
                let _ = std::fs::remove_file(png);
            }
            return Err(e.into());
        }
    };
    Ok(Outcome::Rendered { stats: Box::new(stats), seconds: t.elapsed().as_secs_f64(), fingerprint })
}

/// Whether the frame on disk is whole and made from the same inputs; with a PNG,
/// that it decodes and carries the same fingerprint and preview settings. The
/// error says why not.
pub fn is_current(
    exr: &Path,
    png: Option<(&Path, &crate::image::preview::Preview)>,
    fingerprint: &str,
) -> Result<(), NotCurrent> {
    if !exr.is_file() {
        return Err(NotCurrent::NoFile);
    }
    let unreadable = |source| NotCurrent::Exr { path: exr.into(), source };
    let meta = exr::meta::MetaData::read_from_file(exr, false).map_err(unreadable)?;
    let found = meta
        .headers
        .first()
        .and_then(|h| h.own_attributes.other.get(&exr::prelude::Text::from(fingerprint::ATTRIBUTE)))
        .and_then(|v| match v {
            exr::prelude::AttributeValue::Text(t) => Some(t.to_string()),
            _ => None,
        });
    if found.as_deref() != Some(fingerprint) {
        return Err(NotCurrent::Fingerprint { path: exr.into(), found, wanted: fingerprint.into() });
    }
    use exr::prelude::{ReadChannels, ReadLayers};
    exr::prelude::read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .all_layers()
        .all_attributes()
        .from_file(exr)
        .map_err(unreadable)?;
    if let Some((png, preview)) = png {
        let file = std::fs::File::open(png).map_err(IoError::at(png))?;
        let undecodable = |source| NotCurrent::Png { path: png.into(), source };
        let mut reader = png::Decoder::new(std::io::BufReader::new(file)).read_info().map_err(undecodable)?;
        let text = |key: &str| {
            let chunks = &reader.info().uncompressed_latin1_text;
            chunks.iter().find(|c| c.keyword == key).map(|c| c.text.clone())
        };
        // The EXR does not depend on the preview settings, so only the PNG can say
        // whether it was made with these (and from this frame's inputs).
        let (made, wanted) = (text(crate::image::sink::PNG_PREVIEW_KEY), preview.describe());
        if made.as_deref() != Some(wanted.as_str()) {
            return Err(NotCurrent::Preview { path: png.into(), made, wanted });
        }
        let found = text(fingerprint::ATTRIBUTE);
        if found.as_deref() != Some(fingerprint) {
            return Err(NotCurrent::Fingerprint { path: png.into(), found, wanted: fingerprint.into() });
        }
        let size = reader.output_buffer_size().ok_or_else(|| NotCurrent::PngTooLarge { path: png.into() })?;
        reader.next_frame(&mut vec![0; size]).map_err(undecodable)?;
    }
    Ok(())
}

/// This run's id in the log: its start (UTC, to the second) and the process id,
/// unique among runs appending to one log; a second run in the same process
/// gets `.2`, and so on.
fn run_id() -> String {
    static RUNS: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
    let n = RUNS.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let (y, m, d) = civil_date(secs / 86_400);
    let t = secs % 86_400;
    let mut id = format!("{y:04}{m:02}{d:02}T{:02}{:02}{:02}Z-{}", t / 3600, t / 60 % 60, t % 60, std::process::id());
    if n > 1 {
        id.push_str(&format!(".{n}"));
    }
    id
}

/// The proleptic Gregorian date of a day count since 1970-01-01 (Hinnant's
/// `civil_from_days`), so that the id reads as a time without a date crate.
fn civil_date(days: u64) -> (u64, u64, u64) {
    let z = days + 719_468;
    let era = z / 146_097;
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    (yoe + era * 400 + u64::from(m <= 2), m, d)
}

/// Opens the log for appending (its folder was made when it was checked).
fn open_log(path: &Path) -> Result<std::fs::File, SequenceError> {
    std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(|source| SequenceError::Io(IoError::new(path, source)))
}

/// Appends one line, whole, so a killed run leaves complete lines behind.
fn write_log(log: &mut std::fs::File, job: &SequenceJob, value: &serde_json::Value) -> Result<(), SequenceError> {
    let mut line = value.to_string();
    line.push('\n');
    log.write_all(line.as_bytes())
        .map_err(|source| SequenceError::Io(IoError::new(job.log.clone().unwrap_or_default(), source)))
}

/// The terminal side: a bar, lines, or silence.
struct Display {
    bar: Option<indicatif::ProgressBar>,
    lines: bool,
    total: usize,
}

impl Display {
    fn new(progress: Progress, total: usize) -> Display {
        use std::io::IsTerminal;
        let progress = match progress {
            Progress::Auto if std::io::stdout().is_terminal() => Progress::Bar,
            Progress::Auto => Progress::Lines,
            p => p,
        };
        let bar = (progress == Progress::Bar).then(|| {
            let bar =
                indicatif::ProgressBar::with_draw_target(Some(total as u64), indicatif::ProgressDrawTarget::stdout());
            if let Ok(style) = indicatif::ProgressStyle::with_template(
                "{elapsed_precise} [{wide_bar}] {pos}/{len} frames · {msg} · ETA {eta}",
            ) {
                bar.set_style(style.progress_chars("=> "));
            }
            // Frames take seconds: keep the clock and the ETA moving between them.
            bar.enable_steady_tick(std::time::Duration::from_millis(500));
            bar
        });
        Display { bar, lines: progress == Progress::Lines, total }
    }

    fn stage(&self, frame: u32, stage: &str) {
        if let Some(bar) = &self.bar {
            bar.set_message(format!("frame {frame}: {stage}"));
        }
    }

    fn done(&self, index: usize, frame: u32, what: &str) {
        if let Some(bar) = &self.bar {
            bar.inc(1);
        }
        if self.lines {
            crate::outln!("frame {frame} ({}/{}): {what}", index + 1, self.total);
        }
    }

    fn failed(&self, index: usize, frame: u32, error: &str) {
        let text = format!("frame {frame} ({}/{}): FAILED: {error}", index + 1, self.total);
        match &self.bar {
            Some(bar) => {
                bar.suspend(|| eprintln!("{text}"));
                bar.inc(1);
            }
            None => eprintln!("{text}"),
        }
    }

    fn finish(&self, report: &SequenceReport) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
        if self.bar.is_some() || self.lines {
            crate::outln!(
                "{} rendered, {} skipped (current), {} failed{} in {:.1} s",
                report.rendered.len(),
                report.skipped.len(),
                report.failed.len(),
                if report.not_attempted.is_empty() {
                    String::new()
                } else {
                    format!(", {} not attempted", report.not_attempted.len())
                },
                report.seconds
            );
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn run_ids_read_as_dates() {
        assert_eq!(super::civil_date(0), (1970, 1, 1));
        assert_eq!(super::civil_date(11_016), (2000, 2, 29));
        assert_eq!(super::civil_date(19_723), (2024, 1, 1));
        assert_eq!(super::civil_date(20_454), (2026, 1, 1));
        // Start time to the second, then the process; a second run in the same
        // process (and second) is told apart by a counter.
        let (a, b) = (super::run_id(), super::run_id());
        let pid = format!("Z-{}", std::process::id());
        for id in [&a, &b] {
            let (time, rest) = id.split_at(15);
            assert!(time.as_bytes()[8] == b'T' && time.bytes().filter(u8::is_ascii_digit).count() == 14, "{id}");
            assert!(rest.starts_with(&pid), "{id}");
        }
        assert!(b.rsplit_once('.').is_some_and(|(_, n)| n.parse::<u32>().unwrap() >= 2), "{b}");
        assert_ne!(a, b);
    }
}
