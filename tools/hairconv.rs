//! `hairconv`: convert hair files to the segment file (`.hsf`), inspect, verify and
//! export it.
//!
//! A thin command-line layer: clap parses the flags into the library's raw request
//! types, the library validates them ([`hairblend::convert::ConvertPlan`]) and
//! does the work. Every error is printed on stderr naming the file and the place in
//! it, and the exit status is non-zero; outputs are written under a temporary name
//! and renamed only when complete, so a failed run leaves no partial file.

use clap::{Parser, Subcommand};
use hairblend::convert::{self, ConvertPlan, ConvertRequest};
use hairblend::export::{self, ExportFormat};
use hairblend::format::SegmentFile;
use hairblend::info;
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
    Convert(ConvertRequest),
    /// Print counts, sizes, compression and quantization precision of a .hsf file.
    Info {
        file: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Check every checksum and structure of a .hsf file.
    Verify { file: PathBuf },
    /// Export a .hsf file to Mitsuba text (.txt), Cem Yuksel HAIR (.hair), OBJ (.obj)
    /// or USD text (.usda: linear BasisCurves, widths as diameters, Y up).
    Export {
        file: PathBuf,
        #[arg(short, long)]
        output: PathBuf,
        /// mitsuba, hair, obj or usda; from the output's extension when absent.
        #[arg(long)]
        format: Option<String>,
    },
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
        Command::Convert(request) => match ConvertPlan::from_request(&request)? {
            ConvertPlan::Single(settings) => out!("{}", convert::convert(&settings)?),
            ConvertPlan::Sequence(plan) => {
                let mut line = |job: &_, report: &_| outln!("{}", convert::sequence::frame_line(job, report));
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
            let format = match format {
                Some(name) => ExportFormat::from_name(&name)
                    .ok_or_else(|| format!("--format: unknown export format `{name}` (mitsuba, hair, obj or usda)"))?,
                None => ExportFormat::from_path(&output).ok_or_else(|| {
                    format!("{}: cannot tell the export format from the extension; use --format", output.display())
                })?,
            };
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
