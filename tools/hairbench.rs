//! `hairbench`: measuring the renderer. Each subcommand is a thin wrapper over
//! [`hairblend::bench`] and [`hairblend::metrics`]; add new ones as variants of
//! [`Command`].

use clap::{Parser, Subcommand};
use hairblend::metrics::{self, Mask};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "hairbench", version, about = "Measure hairblend: error metrics, time against error")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Compare a test image against a reference: RMSE, PSNR, mean and max absolute
    /// error of RGB and alpha, and mean FLIP.
    Compare(CompareArgs),
    /// Render a scene's reference once (cached), then sweep the fast path's settings,
    /// timing each and measuring its error; write a CSV, a JSON and an SVG plot.
    Tradeoff(hairblend::bench::tradeoff::TradeoffArgs),
    /// Seconds, items per second and share of the frame of every stage, against the
    /// machine's memory speed.
    Throughput(hairblend::bench::throughput::ThroughputArgs),
    /// Time and memory of renders of generated hair of growing size under a budget.
    Scale(hairblend::bench::scale::ScaleArgs),
}

#[derive(clap::Args)]
struct CompareArgs {
    /// The reference EXR.
    reference: PathBuf,
    /// The EXR to measure.
    test: PathBuf,
    /// Which pixels: `all`, or `hair` (where either image has hair.A > 0).
    #[arg(long, default_value = "all", value_parser = parse_mask)]
    mask: Mask,
    /// Skip FLIP (the slowest metric).
    #[arg(long)]
    no_flip: bool,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

fn parse_mask(s: &str) -> Result<Mask, String> {
    match s {
        "all" => Ok(Mask::All),
        "hair" => Ok(Mask::Hair),
        _ => Err(format!("`{s}`: expected `all` or `hair`")),
    }
}

fn compare(args: CompareArgs) -> Result<(), String> {
    let a = metrics::read_exr(&args.reference).map_err(|e| e.to_string())?;
    let b = metrics::read_exr(&args.test).map_err(|e| e.to_string())?;
    let c = metrics::compare(&a, &b, args.mask, !args.no_flip).map_err(|e| e.to_string())?;
    if args.json {
        hairblend::bench::print_line(&serde_json::to_string_pretty(&c).expect("serialize"));
    } else {
        hairblend::bench::print_line(&hairblend::bench::describe(&c));
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // Ctrl-C and SIGTERM stop the render in progress, which removes its temporaries.
    hairblend::stop::install_handler();
    let result = match cli.command {
        Command::Compare(args) => compare(args),
        Command::Tradeoff(args) => hairblend::bench::tradeoff::run(&args),
        Command::Throughput(args) => hairblend::bench::throughput::run(&args),
        Command::Scale(args) => hairblend::bench::scale::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("hairbench: {e}");
            ExitCode::FAILURE
        }
    }
}
