//! `hairgen`: procedural hair into a segment file.
//!
//! A thin layer over [`hairblend::ingest::hairgen`]: a preset, overridden by flags, checked
//! as a whole ([`HairParams::validate`]) before any work, then streamed through the
//! segment-file writer (which writes under a temporary name and renames when whole).
//! `-o` must end in `.hsf` and not be a folder; its folder is made when missing and
//! removed again if the run fails ([`hairblend::files::destination`], as every tool does).
//! Bad flags or values exit non-zero with a message naming the flag or field.

use clap::Parser;
use hairblend::files::destination;
use hairblend::ingest::format::layout::MAX_STRAND_POINTS;
use hairblend::ingest::format::{Codec, WriterOptions};
use hairblend::ingest::hairgen::{self, HairParams, PRESET_NAMES, Style};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// Generate procedural hair (LeBlanc et al. 1991 scale) into a segment file (.hsf).
///
/// Flags override the preset. With a preset that fixes the total segment count
/// (paper), --strands scales that total in proportion unless --segments-total or
/// --points-per-strand is given.
#[derive(Parser, Debug)]
#[command(name = "hairgen", version, allow_negative_numbers = true, after_help = preset_table())]
struct Cli {
    /// The segment file to write, ending in .hsf; its folder is made when missing.
    #[arg(short, long, value_name = "OUT.hsf")]
    output: PathBuf,
    /// The parameter set to start from (the values of each are listed below).
    #[arg(long, default_value = "default", value_parser = PRESET_NAMES)]
    preset: String,
    /// Strands to grow; with their points at most 2^36 points, and a file that fits
    /// the free space of the output's file system [default: the preset's].
    #[arg(long, value_name = "N")]
    strands: Option<u64>,
    /// Points per strand, at least 2; clears the preset's --segments-total
    /// [default: the preset's].
    #[arg(long, value_name = "N", conflicts_with = "segments_total")]
    points_per_strand: Option<u32>,
    /// Spread exactly this many segments over the strands [default: the preset's;
    /// only paper has one].
    #[arg(long, value_name = "N")]
    segments_total: Option<u64>,
    /// Random seed: the same seed and parameters give the same file, byte for byte
    /// [default: the preset's, 1991].
    #[arg(long, value_name = "N")]
    seed: Option<u64>,
    /// Strand shape: straight, wavy (a planar sine wave) or curly (a helix)
    /// [default: the preset's].
    #[arg(long, value_enum)]
    style: Option<StyleArg>,
    /// Strand length in metres, positive [default: the preset's].
    #[arg(long, value_name = "M")]
    length: Option<f32>,
    /// Root radius in metres, positive [default: the preset's].
    #[arg(long, value_name = "M")]
    radius: Option<f32>,
    /// 0 = straight out along the scalp normal, 1 = hangs down strongly
    /// [default: the preset's].
    #[arg(long, value_name = "G")]
    gravity: Option<f32>,
    /// A spherical head of this radius in metres [default: the preset's head].
    #[arg(long, value_name = "M", conflicts_with = "head_radii")]
    head_radius: Option<f32>,
    /// Ellipsoid head semi-axes in metres [default: the preset's].
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_vec3, allow_hyphen_values = true)]
    head_radii: Option<[f32; 3]>,
    /// Linear RGB colour stored per strand [default: the preset's; paper stores none].
    #[arg(long, value_name = "R,G,B", value_parser = parse_vec3, allow_hyphen_values = true)]
    colour: Option<[f32; 3]>,
    /// Chunk compression: raw (or none), zstd (level 3) or zstd:LEVEL (1-22)
    /// [default: raw].
    #[arg(long, value_name = "CODEC", value_parser = parse_codec)]
    compress: Option<Codec>,
    /// The most points per chunk, 2 to 4194304 [default: 65536].
    #[arg(long, value_name = "N")]
    chunk_points: Option<u32>,
}

/// `--style`, as clap lists and parses it.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum StyleArg {
    Straight,
    Wavy,
    Curly,
}

impl From<StyleArg> for Style {
    fn from(s: StyleArg) -> Style {
        match s {
            StyleArg::Straight => Style::Straight,
            StyleArg::Wavy => Style::Wavy,
            StyleArg::Curly => Style::Curly,
        }
    }
}

/// The values each preset gives, for `--help`: what a flag left out means.
fn preset_table() -> String {
    let mut text = String::from("Presets (the defaults of the flags above):\n");
    for name in PRESET_NAMES {
        let Some(p) = HairParams::preset(name) else { continue };
        let points = match p.segments_total {
            Some(total) => format!("{total} segments in all"),
            None => format!("{} points each", p.points_per_strand),
        };
        let colour = p.colour.map_or("no colour".to_string(), |c| format!("colour {},{},{}", c[0], c[1], c[2]));
        let [x, y, z] = p.head_radii;
        text += &format!(
            "  {name:<8} {} strands, {points}, seed {}, {}, length {} m, radius {} m, gravity {}, head {x},{y},{z} m, {colour}\n",
            p.strands,
            p.seed,
            format!("{:?}", p.style).to_lowercase(),
            p.length,
            p.radius,
            p.gravity
        );
    }
    text
}

/// The token Ctrl-C and SIGTERM cancel, connected to the signals first thing in
/// `main`.
fn cancel() -> &'static hairblend::cancel::CancelToken {
    static TOKEN: std::sync::OnceLock<hairblend::cancel::CancelToken> = std::sync::OnceLock::new();
    TOKEN.get_or_init(hairblend::cancel::CancelToken::new)
}

fn main() -> ExitCode {
    // Ctrl-C and SIGTERM stop the generation at its next strand; the unfinished
    // output's temporary file is removed and the exit is non-zero.
    // (First of all, before the flags are parsed: a signal that comes before the
    // handler kills the process with nothing cleaned.)
    hairblend::cancel::cancel_on_signals(cancel());
    let cli = Cli::parse();
    match run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("hairgen: error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: &Cli) -> Result<(), String> {
    // The name first: a folder or another format's extension is refused before anything.
    destination::check_name("-o", &cli.output, Some(hairblend::ingest::convert::HSF_NAME))
        .map_err(|e| e.to_string())?;
    let params = params_from(cli)?;
    let options = options_from(cli)?;
    let started = Instant::now();
    let summary = hairgen::write_file(&params, &cli.output, options).map_err(|e| e.to_string())?;
    hairblend::outln!(
        "{}: {} strands, {} points, {} segments, {} bytes, {:.2} s",
        cli.output.display(),
        summary.strands,
        summary.points,
        summary.segments,
        summary.bytes,
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// The preset with the flags applied, validated.
fn params_from(cli: &Cli) -> Result<HairParams, String> {
    let mut p = HairParams::preset(&cli.preset).ok_or_else(|| format!("unknown preset {:?}", cli.preset))?;
    if let Some(n) = cli.strands {
        // Keep a fixed-total preset's segments per strand (paper: ~7.98).
        if let (Some(total), None) = (p.segments_total, cli.segments_total) {
            let scaled = (u128::from(total) * u128::from(n) + u128::from(p.strands) / 2) / u128::from(p.strands.max(1));
            p.segments_total = Some(u64::try_from(scaled).map_err(|_| format!("--strands {n} is too many"))?);
        }
        p.strands = n;
    }
    if let Some(k) = cli.points_per_strand {
        p.points_per_strand = k;
        p.segments_total = None;
    }
    if cli.segments_total.is_some() {
        p.segments_total = cli.segments_total;
    }
    macro_rules! set {
        ($($field:ident),*) => { $(if let Some(v) = cli.$field { p.$field = v; })* };
    }
    set!(seed, length, radius, gravity, head_radii);
    if let Some(s) = cli.style {
        p.style = s.into();
    }
    if let Some(r) = cli.head_radius {
        p.head_radii = [r; 3];
    }
    if cli.colour.is_some() {
        p.colour = cli.colour;
    }
    p.validate().map_err(|e| {
        let flag = format!("--{}", e.field.replace('_', "-"));
        format!("{flag}: {}", e.what)
    })?;
    Ok(p)
}

fn options_from(cli: &Cli) -> Result<WriterOptions, String> {
    let mut options = WriterOptions { cancel: cancel().clone(), ..WriterOptions::default() };
    if let Some(codec) = cli.compress {
        options.codec = codec;
    }
    if let Some(n) = cli.chunk_points {
        if !(2..=MAX_STRAND_POINTS).contains(&n) {
            return Err(format!("--chunk-points: must be 2 to {MAX_STRAND_POINTS}, got {n}"));
        }
        options.chunk_points = n;
    }
    Ok(options)
}

fn parse_vec3(s: &str) -> Result<[f32; 3], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let [x, y, z] = parts.as_slice() else {
        return Err(format!("expected three comma-separated numbers, got {} value(s)", parts.len()));
    };
    let num = |v: &str| v.parse::<f32>().map_err(|e| format!("{v:?}: {e}"));
    Ok([num(x)?, num(y)?, num(z)?])
}

fn parse_codec(s: &str) -> Result<Codec, String> {
    match s.split_once(':') {
        None if s == "raw" || s == "none" => Ok(Codec::Raw),
        None if s == "zstd" => Ok(Codec::Zstd(3)),
        Some(("zstd", level)) => match level.parse::<i32>() {
            Ok(l) if (1..=22).contains(&l) => Ok(Codec::Zstd(l)),
            _ => Err(format!("zstd level must be 1 to 22, got {level:?}")),
        },
        _ => Err("expected raw, zstd or zstd:LEVEL".into()),
    }
}
