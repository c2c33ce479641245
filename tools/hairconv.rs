//! `hairconv`: convert hair files to the segment file (`.hsf`), inspect, verify and
//! export it.
//!
//! A thin command-line layer: clap parses the flags into the library's raw request
//! types, the library validates them ([`hairblend::ingest::convert::ConvertPlan`]) and
//! does the work. Every error is printed on stderr naming the file and the place in
//! it, and the exit status is non-zero; every output is checked before any work
//! ([`hairblend::files::destination`]: its folder made when missing, its extension the
//! format's), written under a temporary name and renamed only when complete, so a
//! failed run leaves no file (and no folder it made). A conversion that writes no
//! strand or drops strands warns on stderr; `--strict` refuses it.

use clap::{Parser, Subcommand};
use hairblend::files::destination::{self, Extensions};
use hairblend::ingest::convert::{self, ConvertPlan, ConvertReport, ConvertRequest};
use hairblend::ingest::export::{self, ExportFormat};
use hairblend::ingest::format::SegmentFile;
use hairblend::ingest::info;
use hairblend::{out, outln};
use std::path::PathBuf;
use std::process::ExitCode;

/// `hairconv convert`'s flags, as clap parses them into the library's
/// [`ConvertRequest`] (clap stays out of the library).
#[derive(clap::Args)]
struct ConvertArgs {
    /// Input files; several are merged into one output. `{frame}` or `{frame:04}`
    /// makes a sequence (every frame found, or those of --frames).
    #[arg(required = true, value_name = "IN")]
    inputs: Vec<PathBuf>,
    /// The segment file to write, ending in .hsf (a `{frame}` pattern for a
    /// sequence); its folder is made when missing.
    #[arg(short, long, value_name = "OUT.hsf")]
    output: PathBuf,
    /// Input format: tressfx-ascii, tressfx3, tressfx4, hair, usc, obj, pbrt, mitsuba,
    /// usd or alembic [default: detected from the file's first bytes and extension].
    #[arg(long, value_name = "FORMAT")]
    format: Option<String>,
    /// Uniform scale, applied first; non-zero [default: 1].
    #[arg(long, allow_hyphen_values = true, value_name = "S")]
    scale: Option<f32>,
    /// Translation, applied last [default: 0,0,0].
    #[arg(long, allow_hyphen_values = true, value_name = "X,Y,Z")]
    translate: Option<String>,
    /// Rotation by DEGREES about the axis through the origin, after the scale
    /// [default: none].
    #[arg(long, allow_hyphen_values = true, value_name = "AX,AY,AZ,DEGREES")]
    rotate: Option<String>,
    /// Radius of strands whose format has none: a length in output units, or with a
    /// unit (`40um`, `0.04mm`; needs --units) [default: chosen from the hair's own
    /// scale and printed: A/2ΣL within 1e-4..5e-3 of its box diagonal].
    #[arg(long, allow_hyphen_values = true, value_name = "R")]
    radius: Option<String>,
    /// Give every strand this radius (output units, or with a unit as --radius),
    /// ignoring the file's radii: for files whose thickness is a placeholder
    /// [default: none].
    #[arg(long, allow_hyphen_values = true, value_name = "R")]
    force_radius: Option<String>,
    /// The unit of the input's coordinates: m, cm or mm. The output is then in
    /// metres [default: none; coordinates are kept as they are].
    #[arg(long, value_name = "m|cm|mm")]
    units: Option<String>,
    /// Payload compression: raw (or none), zstd (level 3) or zstd:LEVEL (at most
    /// 22) [default: raw].
    #[arg(long, value_name = "CODEC")]
    compress: Option<String>,
    /// The most points per chunk, 2 to 4194304 (a longer strand gets a chunk of its
    /// own) [default: 65536].
    #[arg(long, value_name = "N")]
    chunk_points: Option<u32>,
    /// Frames of a sequence: N, A-B or A-B:STEP (inclusive); each input must exist
    /// [default: every frame the first input pattern finds].
    #[arg(long, value_name = "FRAMES")]
    frames: Option<String>,
}

impl ConvertArgs {
    /// The library's request, with `--strict` and the binary's cancel token.
    fn request(self, strict: bool) -> ConvertRequest {
        ConvertRequest {
            inputs: self.inputs,
            output: self.output,
            format: self.format,
            scale: self.scale,
            translate: self.translate,
            rotate: self.rotate,
            radius: self.radius,
            force_radius: self.force_radius,
            units: self.units,
            compress: self.compress,
            chunk_points: self.chunk_points,
            frames: self.frames,
            strict,
            cancel: cancel().clone(),
        }
    }
}

#[derive(Parser)]
#[command(name = "hairconv", version, about = "Convert, inspect, verify and export hair segment files")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Convert hair files (TressFX, HAIR, USC, OBJ, pbrt, Mitsuba, USD, Alembic) into one .hsf file,
    /// or a whole sequence: `hairconv convert 'sim/h.{frame:04}.obj' -o 'cache/h.{frame:04}.hsf'`.
    Convert {
        #[command(flatten)]
        request: ConvertArgs,
        /// Refuse, writing nothing, a conversion that writes no strand or drops
        /// strands (fewer than 2 points) [default: warn and write].
        #[arg(long)]
        strict: bool,
    },
    /// Print counts, sizes, compression and quantization precision of a .hsf file.
    Info {
        /// The segment file to describe.
        #[arg(value_name = "FILE.hsf")]
        file: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Check every checksum and structure of a .hsf file.
    Verify {
        /// The segment file to check.
        #[arg(value_name = "FILE.hsf")]
        file: PathBuf,
    },
    /// Export a .hsf file to Mitsuba text (.txt), Cem Yuksel HAIR (.hair), OBJ (.obj)
    /// or USD text (.usda or .usd: linear BasisCurves, widths as diameters, Y up).
    Export {
        /// The segment file to export.
        #[arg(value_name = "FILE.hsf")]
        file: PathBuf,
        /// The file to write; its extension picks the format (.txt, .hair, .obj, .usda
        /// or .usd); its folder is made when missing.
        #[arg(short, long, value_name = "OUT")]
        output: PathBuf,
        /// The format, which must agree with the extension of -o [default: the
        /// extension's].
        #[arg(long, value_parser = export_formats())]
        format: Option<String>,
    },
}

/// The export format names, with the older spellings as hidden aliases.
fn export_formats() -> clap::builder::PossibleValuesParser {
    use clap::builder::PossibleValue;
    clap::builder::PossibleValuesParser::new([
        PossibleValue::new("mitsuba").alias("txt"),
        PossibleValue::new("hair").alias("cyhair"),
        PossibleValue::new("obj"),
        PossibleValue::new("usda").alias("usd"),
    ])
}

/// The extensions `hairconv export -o` takes.
const EXPORT_NAME: Extensions = Extensions {
    expected: &["txt", "hair", "obj", "usda", "usd"],
    hint: "the extension picks the export format: .txt (Mitsuba), .hair, .obj, .usda or .usd (USD text)",
};

/// Warns on stderr about a conversion the user probably did not mean.
fn warn(output: &std::path::Path, report: &ConvertReport) {
    if let Some(w) = report.warning() {
        eprintln!("hairconv: warning: {}: {w} (--strict refuses this)", output.display());
    }
}

/// The token Ctrl-C and SIGTERM cancel, connected to the signals first thing in
/// `main`.
fn cancel() -> &'static hairblend::cancel::CancelToken {
    static TOKEN: std::sync::OnceLock<hairblend::cancel::CancelToken> = std::sync::OnceLock::new();
    TOKEN.get_or_init(hairblend::cancel::CancelToken::new)
}

fn main() -> ExitCode {
    // Ctrl-C and SIGTERM stop a conversion or export at its next strand or chunk;
    // the unfinished output's temporary file is removed and the exit is non-zero.
    // (First of all, before the flags are parsed: a signal that comes before the
    // handler kills the process with nothing cleaned.)
    hairblend::cancel::cancel_on_signals(cancel());
    let cli = Cli::parse();
    match run(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("hairconv: error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(command: Command) -> Result<(), Box<dyn std::error::Error>> {
    match command {
        Command::Convert { request, strict } => match ConvertPlan::from_request(&request.request(strict))? {
            ConvertPlan::Single(settings) => {
                let report = convert::convert(&settings)?;
                out!("{report}");
                warn(&settings.output, &report);
            }
            ConvertPlan::Sequence(plan) => {
                let mut line = |job: &convert::FrameConversion, report: &ConvertReport| {
                    outln!("{}", convert::sequence::frame_line(job, report));
                    warn(&job.settings.output, report);
                };
                out!("{}", convert::convert_sequence(&plan, &mut line)?);
            }
        },
        Command::Info { file, json } => {
            let info = info::inspect(&SegmentFile::open(&file)?);
            if json {
                outln!("{}", serde_json::to_string_pretty(&info)?);
            } else {
                out!("{info}");
            }
        }
        Command::Verify { file } => {
            let report = SegmentFile::open(&file)?.verify()?;
            outln!(
                "{}: ok: {} chunks, {} strands, {} points, {} payload bytes checked",
                file.display(),
                report.chunks,
                report.strands,
                report.points,
                report.stored_bytes
            );
        }
        Command::Export { file, output, format } => {
            // The extension picks the format, so a file's name never lies about it.
            destination::check_name("-o", &output, Some(EXPORT_NAME))?;
            let by_name = ExportFormat::from_path(&output)
                .ok_or_else(|| format!("-o {}: no export format has this extension", output.display()))?;
            if let Some(name) = format
                && ExportFormat::from_name(&name) != Some(by_name)
            {
                return Err(format!(
                    "--format {name}: -o {} names another format by its extension; give one that agrees",
                    output.display()
                )
                .into());
            }
            let format = by_name;
            let report = export::export(&SegmentFile::open(&file)?, &output, format, cancel())?;
            outln!(
                "{}: {} strands, {} points, {} bytes",
                output.display(),
                report.strands,
                report.points,
                report.bytes
            );
        }
    }
    Ok(())
}
