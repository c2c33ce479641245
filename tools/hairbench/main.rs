//! `hairbench`: measuring the renderer. Each subcommand is a thin wrapper over
//! [`bench`](mod@bench), [`hairblend::metrics`] and [`hairblend::fuzz`]; add new ones as variants of
//! [`Command`].

mod bench;

use clap::{Parser, Subcommand};
use hairblend::fuzz::{self, SceneSandbox, Target};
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
    Tradeoff(crate::bench::tradeoff::TradeoffArgs),
    /// Seconds, items per second and share of the frame of every stage, against the
    /// machine's memory speed.
    Throughput(crate::bench::throughput::ThroughputArgs),
    /// Time and memory of renders of generated hair of growing size under a budget.
    Scale(crate::bench::scale::ScaleArgs),
    /// Write every fuzz target's seed inputs (built from `data/`) as the `cargo fuzz`
    /// corpus: one folder per target under OUT (see fuzz/README.md).
    FuzzCorpus(FuzzCorpusArgs),
    /// Run the in-tree seeded mutation fuzzer (no coverage feedback; for machines
    /// without `cargo fuzz`) on a target for a number of executions; a panic is a
    /// finding, and its input is written to `fuzz-crash-TARGET-N.bin`.
    Fuzz(FuzzArgs),
}

#[derive(clap::Args)]
struct FuzzCorpusArgs {
    /// The folder to write `TARGET/seed-N` files into (usually `fuzz/corpus`).
    out: PathBuf,
    /// The repository's data folder, which the seeds are cut from.
    #[arg(long, default_value = "data")]
    data: PathBuf,
}

#[derive(clap::Args)]
struct FuzzArgs {
    /// A target name (`import_usc`, `segment_file`, `scene`, ...; see fuzz/README.md) or `all`.
    target: String,
    /// Executions per target, the seeds included.
    #[arg(long, default_value_t = 100_000)]
    runs: u64,
    /// The mutator's seed: the same seed gives the same inputs.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Longest input, in bytes.
    #[arg(long, default_value_t = 16_384)]
    max_len: usize,
    /// The repository's data folder, which the seeds are cut from.
    #[arg(long, default_value = "data")]
    data: PathBuf,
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

fn compare(args: &CompareArgs) -> Result<(), String> {
    let a = metrics::read_exr(&args.reference).map_err(|e| e.to_string())?;
    let b = metrics::read_exr(&args.test).map_err(|e| e.to_string())?;
    let c = metrics::compare(&a, &b, args.mask, !args.no_flip).map_err(|e| e.to_string())?;
    if args.json {
        crate::bench::print_line(&serde_json::to_string_pretty(&c).expect("serialize"));
    } else {
        crate::bench::print_line(&crate::bench::describe(&c));
    }
    Ok(())
}

fn fuzz_targets(name: &str) -> Result<Vec<Target>, String> {
    if name == "all" {
        return Ok(Target::ALL.to_vec());
    }
    let names = || Target::ALL.iter().map(|t| t.name()).collect::<Vec<_>>().join(", ");
    Target::from_name(name)
        .map(|t| vec![t])
        .ok_or_else(|| format!("no fuzz target `{name}`: expected all, {}", names()))
}

fn fuzz_corpus(args: &FuzzCorpusArgs) -> Result<(), String> {
    for target in Target::ALL {
        let seeds = fuzz::seeds::seeds(target, &args.data).map_err(|e| format!("{}: {e}", args.data.display()))?;
        let dir = args.out.join(target.name());
        std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        for (i, seed) in seeds.iter().enumerate() {
            let path = dir.join(format!("seed-{i}"));
            std::fs::write(&path, seed).map_err(|e| format!("{}: {e}", path.display()))?;
        }
        crate::bench::print_line(&format!("{}: {} seeds in {}", target.name(), seeds.len(), dir.display()));
    }
    Ok(())
}

fn fuzz(args: &FuzzArgs) -> Result<(), String> {
    let sandbox_dir = std::env::temp_dir().join(format!("hairblend-fuzz-scene-{}", std::process::id()));
    let mut sandbox = None;
    for target in fuzz_targets(&args.target)? {
        let seeds = fuzz::seeds::seeds(target, &args.data).map_err(|e| format!("{}: {e}", args.data.display()))?;
        if target == Target::Scene && sandbox.is_none() {
            let made = SceneSandbox::new(&sandbox_dir).map_err(|e| format!("{}: {e}", sandbox_dir.display()))?;
            sandbox = Some(made);
        }
        let last = std::cell::RefCell::new((0, Vec::new()));
        let start = std::time::Instant::now();
        let run = |data: &[u8]| match (&sandbox, target) {
            (Some(s), Target::Scene) => s.run(data),
            _ => target.run(data),
        };
        let record = |n: u64, data: &[u8]| {
            let mut l = last.borrow_mut();
            l.0 = n;
            l.1.clear();
            l.1.extend_from_slice(data);
        };
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            fuzz::campaign(&seeds, args.runs, args.seed, args.max_len, record, run)
        }));
        let Ok(c) = outcome else {
            if sandbox.is_some() {
                let _ = std::fs::remove_dir_all(&sandbox_dir);
            }
            let (n, input) = &*last.borrow();
            let path = PathBuf::from(format!("fuzz-crash-{}-{n}.bin", target.name()));
            std::fs::write(&path, input).map_err(|e| format!("{}: {e}", path.display()))?;
            return Err(format!("{}: execution {n} panicked; its input is in {}", target.name(), path.display()));
        };
        let seconds = start.elapsed().as_secs_f64();
        crate::bench::print_line(&format!(
            "{}: {} executions ({} accepted), seed {}, {seconds:.1} s, no finding",
            target.name(),
            c.executions,
            c.accepted,
            args.seed
        ));
    }
    if sandbox.is_some() {
        let _ = std::fs::remove_dir_all(&sandbox_dir);
    }
    Ok(())
}

/// The token Ctrl-C and SIGTERM cancel, connected to the signals first thing in
/// `main`.
pub(crate) fn cancel() -> &'static hairblend::cancel::CancelToken {
    static TOKEN: std::sync::OnceLock<hairblend::cancel::CancelToken> = std::sync::OnceLock::new();
    TOKEN.get_or_init(hairblend::cancel::CancelToken::new)
}

fn main() -> ExitCode {
    // Ctrl-C and SIGTERM stop the render in progress, which removes its temporaries.
    // (First of all, before the flags are parsed: a signal that comes before the
    // handler kills the process with nothing cleaned.)
    hairblend::cancel::cancel_on_signals(cancel());
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Compare(args) => compare(&args),
        Command::Tradeoff(args) => crate::bench::tradeoff::run(&args),
        Command::Throughput(args) => crate::bench::throughput::run(&args),
        Command::Scale(args) => crate::bench::scale::run(&args),
        Command::FuzzCorpus(args) => fuzz_corpus(&args),
        Command::Fuzz(args) => fuzz(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("hairbench: {e}");
            ExitCode::FAILURE
        }
    }
}
