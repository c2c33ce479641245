//! The arguments of `hairblend render`, and their translation into validated
//! settings: a still's [`RenderJob`] or a sequence's [`SequenceJob`]; and those of
//! `hairblend merge` ([`MergeArgs`]).

use hairblend::animation::{FramePattern, FrameRange};
use hairblend::files::destination::{self, DestinationError, Destinations, Extensions};
use hairblend::image::preview::{Preview, Tone};
use hairblend::image::region::{Crop, Part, Region};
use hairblend::image::sink::{ExrCompression, ExrEncoding};
use hairblend::reference::ReferenceSettings;
use hairblend::render::Compositing;
use hairblend::render::RenderSettings;
use hairblend::render::Skips;
use hairblend::render::tiles::MAX_TILE_SIZE;
use hairblend::scene::{AnimatedScene, Scene};
use hairblend::sequence::{Progress, SequenceJob};
use std::path::PathBuf;

/// `-o` of a render: an OpenEXR, named so.
const EXR_NAME: Extensions =
    Extensions { expected: &["exr"], hint: "-o writes an OpenEXR; for a PNG preview add --png FILE.png" };
/// `--png`: the preview, named so.
const PNG_NAME: Extensions =
    Extensions { expected: &["png"], hint: "--png writes an sRGB PNG preview; the EXR goes to -o FILE.exr" };

#[derive(clap::Args)]
pub struct RenderArgs {
    /// The scene file (`.toml`), or a hair file of any format hairconv reads
    /// (rendered framed and lit by default) [default: the embedded default scene].
    #[arg(value_name = "SCENE.toml|HAIR")]
    pub scene: Option<PathBuf>,
    /// The OpenEXR to write, ending in .exr (a `{frame}` pattern for a sequence);
    /// its folder is made when missing.
    #[arg(short, long, value_name = "OUT.exr")]
    pub output: PathBuf,
    /// Also write an sRGB PNG preview here, ending in .png (see --exposure and
    /// --tone; the EXR stays linear) [default: none].
    #[arg(long, value_name = "P.png")]
    pub png: Option<PathBuf>,
    /// PNG preview exposure in stops, -20 to 20: the linear colour is multiplied by
    /// 2^EV before the tone curve; the EXR is not touched [default: 0].
    #[arg(long, value_name = "EV", allow_negative_numbers = true)]
    pub exposure: Option<f32>,
    /// PNG preview tone curve: `filmic` (the ACES fitted curve: highlights roll off,
    /// reaching white at 7.24) or `clip` (clamped at 1); the EXR is not touched
    /// [default: filmic].
    #[arg(long, value_name = "clip|filmic")]
    pub tone: Option<Tone>,
    /// Write render statistics as JSON here (a still only) [default: none].
    #[arg(long, value_name = "S.json")]
    pub stats: Option<PathBuf>,
    /// Worker threads, 1 to 1024 [default: all cores].
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// Override the camera's image width in pixels [default: the scene's].
    #[arg(long, value_name = "W")]
    pub width: Option<u32>,
    /// Override the camera's image height in pixels [default: the scene's].
    #[arg(long, value_name = "H")]
    pub height: Option<u32>,
    /// Write colour and alpha as half floats (depth stays float).
    #[arg(long)]
    pub half: bool,
    /// EXR compression: none, rle, zips, zip or piz (all lossless).
    #[arg(long, default_value = "zip", value_name = "METHOD")]
    pub exr_compression: ExrCompression,
    /// Tile side in pixels, 1 to 4096.
    #[arg(long, default_value_t = 32, value_name = "N")]
    pub tile_size: u32,
    /// Composite onto this EXR (RGBA + a depth channel) instead of the scene's objects
    /// [default: the scene's plate, if any].
    #[arg(long, value_name = "BEAUTY.exr")]
    pub plate: Option<PathBuf>,
    /// Composite front to back with *under* (stops per pixel once opaque) instead of *over*.
    #[arg(long)]
    pub under: bool,
    /// With --under: alpha at which a pixel counts as opaque, in (0, 1] (1 = exact).
    #[arg(long, default_value_t = 1.0, value_name = "A")]
    pub opaque_at: f32,
    /// Write each light's composite shadow buffer as an EXR depth map into this folder
    /// (made when missing) [default: none].
    #[arg(long, value_name = "DIR")]
    pub shadow_maps: Option<PathBuf>,
    /// Memory for everything that grows with the hair, e.g. 256MiB, at least 1MiB
    /// [default: a quarter of RAM, at most 1 GiB].
    #[arg(long, value_parser = hairblend::memory::parse_size, value_name = "SIZE")]
    pub mem_budget: Option<u64>,
    /// Where sort spills go [default: the system temporary folder].
    #[arg(long, value_name = "DIR")]
    pub tmp_dir: Option<PathBuf>,
    /// Turn every exact skip off (the image stays the same; for checking and timing).
    #[arg(long)]
    pub no_skip: bool,
    /// Read chunks outside the camera frustum or hidden behind the scene anyway.
    #[arg(long)]
    pub no_chunk_cull: bool,
    /// Draw every chunk into every shadow buffer.
    #[arg(long)]
    pub no_shadow_cull: bool,
    /// Keep records that the scene hides in their tile.
    #[arg(long)]
    pub no_depth_cull: bool,
    /// With --under, rasterize records of tiles that are already opaque.
    #[arg(long)]
    pub no_opaque_skip: bool,
    /// Level of detail: where hair piles up, keep about this many layers of
    /// coverage per pixel (a deterministic fraction of the strands, widened); positive
    /// [default: off, every strand drawn].
    #[arg(long, value_name = "LAYERS")]
    pub lod: Option<f32>,
    /// The most bytes spilled at once, e.g. 10G: a frame whose records would spill more
    /// is rendered in bands of tile rows planned to spill less each, and a band that
    /// spills more fails [default: three quarters of the free disk plans the bands; no limit].
    #[arg(long, value_parser = hairblend::memory::parse_size, value_name = "SIZE")]
    pub spill_limit: Option<u64>,
    /// Render the slow, exact reference instead: supersampled ray tracing of the hair
    /// as round tubes, with shadow rays; of a sequence (--frames, an animated scene)
    /// frame by frame, motion-blurred through a [camera] shutter (each sample at its
    /// own time).
    #[arg(long)]
    pub reference: bool,
    /// With --reference: samples per pixel, 1 to 65536.
    #[arg(long, default_value_t = 64, value_name = "N")]
    pub spp: u32,
    /// With --reference: radius of each point light as a disc (scene units; for a
    /// directional light the tangent of its angular radius). 0 = point lights.
    #[arg(long, default_value_t = 0.0, value_name = "R")]
    pub light_radius: f64,
    /// With --reference: hair vertices a path may scatter at on physical fibres
    /// (multiple scattering), 1 to 1024; 1 is single scattering. Kajiya-Kay hair and
    /// surfaces are lit directly whatever this is.
    #[arg(long, default_value_t = hairblend::reference::scatter::DEFAULT_MAX_BOUNCES, value_name = "N")]
    pub max_bounces: u32,
    /// Render these frames: N, A-B or A-B:STEP (inclusive). Paths may then hold
    /// `{frame}` or `{frame:04}` [default: a still, or an animated scene's whole range].
    #[arg(long, value_name = "FRAMES")]
    pub frames: Option<FrameRange>,
    /// Skip frames whose output is whole and made from the same inputs.
    #[arg(long)]
    pub resume: bool,
    /// Go on rendering the other frames when one fails (the exit code still fails).
    #[arg(long)]
    pub keep_going: bool,
    /// Print nothing but failures and warnings.
    #[arg(long, short)]
    pub quiet: bool,
    /// Make every warning an error (no hair in view, a hair layer without strands),
    /// with nothing written.
    #[arg(long)]
    pub strict: bool,
    /// Append a JSON line per frame (and a summary) to this file, each naming this
    /// run (makes a sequence) [default: none].
    #[arg(long, value_name = "RUN.jsonl")]
    pub log: Option<PathBuf>,
    /// Rebuild shadow buffers every frame instead of reusing them while lights and
    /// geometry hold still (same images; for measurements).
    #[arg(long)]
    pub no_reuse: bool,
    /// Render only the pixels [X0, X1) × [Y0, Y1) of the frame: one machine's part,
    /// an EXR whose data window is the region, for `hairblend merge` (no --png)
    /// [default: the whole frame].
    #[arg(long, value_name = "X0,Y0,X1,Y1", conflicts_with = "part")]
    pub region: Option<Region>,
    /// Render part I of N, counted from 0 (0/N to N-1/N, as `$SLURM_ARRAY_TASK_ID`
    /// counts with --array=0-(N-1)): a band of whole tile rows, the frame's rows
    /// dealt out evenly; at most as many parts as rows. For `hairblend merge`
    /// [default: the whole frame].
    #[arg(long, value_name = "I/N")]
    pub part: Option<Part>,
    /// Do not verify the hair chunks' CRC-32 checksums as they are first read (for
    /// files checked elsewhere, e.g. by `hairconv verify`; --reference always verifies).
    #[arg(long)]
    pub no_verify: bool,
}

/// A validated still render and what to do with the result.
pub struct RenderJob {
    pub scene: Scene,
    pub settings: RenderSettings,
    pub reference: Option<ReferenceSettings>,
    pub output: PathBuf,
    pub png: Option<PathBuf>,
    pub stats: Option<PathBuf>,
    /// How the EXR is stored.
    pub exr: ExrEncoding,
    /// How the PNG is made from the linear frame.
    pub preview: Preview,
}

impl RenderArgs {
    fn exr_encoding(&self) -> ExrEncoding {
        ExrEncoding { half: self.half, compression: self.exr_compression }
    }

    /// A sequence when asked for frames, resume, a log, or when the scene is animated.
    pub fn is_sequence(&self, scene: &AnimatedScene) -> bool {
        self.frames.is_some() || self.resume || self.keep_going || self.log.is_some() || scene.is_animated()
    }

    /// The PNG preview's exposure and tone curve, checked: they need `--png`.
    fn preview(&self) -> Result<Preview, String> {
        if self.png.is_none() && (self.exposure.is_some() || self.tone.is_some()) {
            return Err(
                "--exposure and --tone shape the PNG preview: give --png FILE.png too (the EXR stays linear)".into()
            );
        }
        let exposure = self.exposure.unwrap_or(0.0);
        Preview::new(exposure, self.tone.unwrap_or_default()).map_err(|e| format!("--exposure {exposure}: {e}"))
    }

    fn compositing(&self) -> Compositing {
        if self.under { Compositing::Under { opaque_at: self.opaque_at } } else { Compositing::Over }
    }

    /// The settings a still and every frame of a sequence share.
    fn settings(&self) -> RenderSettings {
        let no = |flag: bool| !(self.no_skip || flag);
        RenderSettings {
            threads: self.threads,
            tile_size: self.tile_size,
            compositing: self.compositing(),
            plate: None,
            shadow_maps: None,
            mem_budget: self.mem_budget.unwrap_or_else(hairblend::memory::default_budget),
            tmp_dir: self.tmp_dir.clone(),
            spill_limit: self.spill_limit,
            skips: Skips {
                chunks: no(self.no_chunk_cull),
                shadow_casters: no(self.no_shadow_cull),
                behind_scene: no(self.no_depth_cull),
                opaque_tiles: no(self.no_opaque_skip),
            },
            lod: self.lod,
            verify_checksums: !self.no_verify,
            crop: None,
            blur_sub_frame: false,
        }
    }

    /// Checks every output before any work, the same way every tool does
    /// ([`hairblend::files::destination`]): `-o` must end in `.exr` and `--png` in `.png`
    /// (the extension picks the format); `-o`, `--png`, `--stats` and `--log` must
    /// not be folders, `--shadow-maps` not a file. Then the folders of a still's
    /// outputs are made when missing and probed (a pattern's are checked per frame
    /// by the sequence). The returned guard removes what a failed run wrote, and
    /// the folders it made if empty, unless it is kept.
    pub fn check_outputs(&self) -> Result<Destinations, String> {
        let files = [("-o", Some(&self.output)), ("--png", self.png.as_ref()), ("--stats", self.stats.as_ref())];
        let files: Vec<(&'static str, &PathBuf)> = files.into_iter().filter_map(|(f, p)| Some((f, p?))).collect();
        let named = |flag| match flag {
            "-o" => Some(EXR_NAME),
            "--png" => Some(PNG_NAME),
            _ => None,
        };
        // Names first, so a refusal comes before any folder is made.
        for &(flag, path) in &files {
            destination::check_name(flag, path, named(flag)).map_err(|e| e.to_string())?;
        }
        if let Some(log) = &self.log {
            destination::check_name("--log", log, None).map_err(|e| e.to_string())?;
        }
        if let Some(dir) = &self.shadow_maps
            && dir.exists()
            && !dir.is_dir()
        {
            return Err(DestinationError::IsAFile { flag: "--shadow-maps", path: dir.clone() }.to_string());
        }
        let mut outputs = Destinations::new();
        let still = |p: &PathBuf| !p.to_string_lossy().contains('{');
        for (flag, path) in files.into_iter().filter(|(_, p)| still(p)) {
            outputs.file(flag, path).map_err(|e| e.to_string())?;
        }
        if let Some(log) = self.log.as_ref().filter(|p| still(p)) {
            outputs.kept_file("--log", log).map_err(|e| e.to_string())?;
        }
        if let Some(dir) = self.shadow_maps.as_ref().filter(|p| still(p)) {
            outputs.folder("--shadow-maps", dir).map_err(|e| e.to_string())?;
        }
        Ok(outputs)
    }

    fn check_flags(&self) -> Result<(), String> {
        if let Some(t) = self.threads
            && !(1..=1024).contains(&t)
        {
            return Err(format!("--threads {t}: must be 1..=1024"));
        }
        if let Some(b) = self.mem_budget
            && b < hairblend::memory::MIN_BUDGET
        {
            return Err(format!(
                "--mem-budget: {b} bytes is below the minimum of 1 MiB ({} bytes)",
                hairblend::memory::MIN_BUDGET
            ));
        }
        if !(1..=MAX_TILE_SIZE).contains(&self.tile_size) {
            return Err(format!("--tile-size {}: must be 1..={MAX_TILE_SIZE}", self.tile_size));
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
        if !self.reference
            && (self.spp != 64
                || self.light_radius != 0.0
                || self.max_bounces != hairblend::reference::scatter::DEFAULT_MAX_BOUNCES)
        {
            return Err("--spp, --light-radius and --max-bounces need --reference".into());
        }
        if !(1..=65536).contains(&self.spp) {
            return Err(format!("--spp {}: must be 1..=65536", self.spp));
        }
        if !(self.light_radius.is_finite() && self.light_radius >= 0.0) {
            return Err(format!("--light-radius {}: must be finite and non-negative", self.light_radius));
        }
        if !(1..=hairblend::reference::scatter::MAX_BOUNCES).contains(&self.max_bounces) {
            return Err(format!(
                "--max-bounces {}: must be 1..={}",
                self.max_bounces,
                hairblend::reference::scatter::MAX_BOUNCES
            ));
        }
        Ok(())
    }

    /// With `--reference`, its settings (a still's, or every frame's of a sequence).
    fn reference_settings(&self) -> Option<ReferenceSettings> {
        self.reference.then_some(ReferenceSettings {
            spp: self.spp,
            light_radius: self.light_radius,
            threads: self.threads,
            max_bounces: self.max_bounces,
        })
    }

    /// The part of the frame asked for, if any.
    fn crop(&self) -> Option<Crop> {
        self.region.map(Crop::Region).or(self.part.map(Crop::Part))
    }

    /// A still render of `scene`.
    pub fn still(self, mut scene: Scene) -> Result<RenderJob, String> {
        self.check_flags()?;
        let crop = self.crop();
        if crop.is_some() && (self.png.is_some() || self.reference) {
            return Err("--region and --part write an OpenEXR part for `hairblend merge`: --png and --reference do not apply (merge the parts, then make a preview of the frame)".into());
        }
        if let Some(w) = self.width {
            scene.camera.width = w;
        }
        if let Some(h) = self.height {
            scene.camera.height = h;
        }
        scene.camera.validate().map_err(|e| format!("--width/--height: {e}"))?;
        let reference = self.reference_settings();
        let settings = RenderSettings {
            plate: self.plate.clone(),
            shadow_maps: self.shadow_maps.clone(),
            crop,
            ..self.settings()
        };
        let (exr, preview) = (self.exr_encoding(), self.preview()?);
        Ok(RenderJob {
            scene,
            settings,
            reference,
            output: self.output,
            png: self.png,
            stats: self.stats,
            exr,
            preview,
        })
    }

    /// A sequence of frames of `scene`.
    pub fn sequence(self, scene: AnimatedScene) -> Result<SequenceJob, String> {
        self.check_flags()?;
        if self.stats.is_some() {
            return Err("--stats is for a still: a sequence writes its stats with --log FILE.jsonl".into());
        }
        if self.crop().is_some() {
            return Err("--region and --part split one still frame: not with --frames, --resume, --keep-going, --log or an animated scene".into());
        }
        let frames: Vec<u32> = match (self.frames, scene.frame_range()) {
            (Some(r), _) | (None, Some(r)) => r.frames().collect(),
            (None, None) => vec![scene.first_frame()],
        };
        let pattern =
            |flag: &str, p: &PathBuf| FramePattern::parse(&p.to_string_lossy()).map_err(|e| format!("{flag}: {e}"));
        Ok(SequenceJob {
            frames,
            output: pattern("-o", &self.output)?,
            png: self.png.as_ref().map(|p| pattern("--png", p)).transpose()?,
            plate: self.plate.as_ref().map(|p| pattern("--plate", p)).transpose()?,
            shadow_maps: self.shadow_maps.as_ref().map(|p| pattern("--shadow-maps", p)).transpose()?,
            settings: self.settings(),
            width: self.width,
            height: self.height,
            exr: self.exr_encoding(),
            preview: self.preview()?,
            resume: self.resume,
            keep_going: self.keep_going,
            reuse: !self.no_reuse,
            log: self.log.clone(),
            progress: if self.quiet { Progress::Quiet } else { Progress::Auto },
            cancel: crate::cancel().clone(),
            reference: self.reference_settings(),
            scene,
        })
    }
}

#[derive(clap::Args)]
pub struct MergeArgs {
    /// The parts of one frame (from `hairblend render --region` or `--part`), in any order.
    #[arg(required = true, value_name = "PART.exr")]
    pub parts: Vec<PathBuf>,
    /// The frame to write, ending in .exr; its folder is made when missing.
    #[arg(short, long, value_name = "FRAME.exr")]
    pub output: PathBuf,
}

impl MergeArgs {
    /// Checks `-o` as a render's is checked; the guard removes it on failure.
    pub fn check_outputs(&self) -> Result<Destinations, String> {
        destination::check_name("-o", &self.output, Some(EXR_NAME)).map_err(|e| e.to_string())?;
        let mut outputs = Destinations::new();
        outputs.file("-o", &self.output).map_err(|e| e.to_string())?;
        Ok(outputs)
    }
}
