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
use hairblend::ingest::convert::{self, ConvertPlan, ConvertReport, ConvertRequest};
use hairblend::files::destination::{self, Extensions};
use hairblend::ingest::export::{self, ExportFormat};
use hairblend::ingest::format::SegmentFile;
use hairblend::ingest::info;
use hairblend::{out, outln};
use std::path::PathBuf;
use std::process::ExitCode;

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
        request: ConvertRequest,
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

fn main() -> ExitCode {
    let cli = Cli::parse();
    // Ctrl-C and SIGTERM stop a conversion or export at its next strand or chunk;
    // the unfinished output's temporary file is removed and the exit is non-zero.
    hairblend::stop::install_handler();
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
        Command::Convert { request, strict } => match ConvertPlan::from_request(&ConvertRequest { strict, ..request })?
        {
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
            let report = export::export(&SegmentFile::open(&file)?, &output, format)?;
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
