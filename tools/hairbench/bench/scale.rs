//! `hairbench scale`: time and memory against the number of segments, under a budget.
//!
//! Input: sizes (segments) and [`ScaleArgs`]. Output: per size, the wall time of a
//! `hairblend render` of generated hair (the paper preset, scaled to the size, on
//! a head, at 1920×1080 with one shadowed light), segments per second, peak total
//! and anonymous resident memory, bytes spilled, the fixed costs the renderer
//! reports and the bands of tile rows it made the frame in — a table on stdout and
//! `scale.json` in the work folder.
//!
//! Each size renders in a child process, so each peak is its own (a process's
//! high-water mark never goes down). The hair is generated once per size and kept
//! in the work folder for reruns. Cost: generating and rendering every size.

use hairblend::files::destination::Destinations;
use hairblend::ingest::format::WriterOptions;
use hairblend::ingest::hairgen::{HairParams, write_file};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// Arguments of `hairbench scale`.
#[derive(clap::Args, Clone, Debug)]
pub struct ScaleArgs {
    /// Segment counts, comma-separated; k, M and G suffixes allowed.
    #[arg(long, value_delimiter = ',', default_value = "1M,10M,100M", value_name = "N,...")]
    pub sizes: Vec<String>,
    /// The memory budget of every render (as `hairblend render --mem-budget`).
    #[arg(long, default_value = "256MiB", value_name = "SIZE")]
    pub mem_budget: String,
    /// Where the hair files (kept for reruns), scenes, images, spills and `scale.json`
    /// go; made when missing.
    #[arg(long, default_value = "hairbench-scale", value_name = "DIR")]
    pub dir: PathBuf,
    /// Image width of every render in pixels.
    #[arg(long, default_value_t = 1920, value_name = "W")]
    pub width: u32,
    /// Image height of every render in pixels.
    #[arg(long, default_value_t = 1080, value_name = "H")]
    pub height: u32,
    /// Worker threads of each render [default: all cores].
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
}

/// One size's figures.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ScaleRow {
    pub segments: u64,
    pub file_bytes: u64,
    pub wall_seconds: f64,
    pub segments_per_second: f64,
    pub peak_total: u64,
    pub peak_anonymous: u64,
    pub bytes_spilled: u64,
    pub runs_spilled: u64,
    pub budget: u64,
    pub fixed_costs: u64,
    /// Bands of tile rows the frame was made in (1: one pass).
    pub bands: u64,
    pub stats: serde_json::Value,
}

fn parse_count(s: &str) -> Result<u64, String> {
    let t = s.trim();
    let (n, scale) = match t.chars().last() {
        Some('k' | 'K') => (&t[..t.len() - 1], 1e3),
        Some('M') => (&t[..t.len() - 1], 1e6),
        Some('G') => (&t[..t.len() - 1], 1e9),
        _ => (t, 1.0),
    };
    let v: f64 = n.parse().map_err(|_| format!("`{s}` is not a segment count (e.g. 10M)"))?;
    if !(v * scale >= 1000.0 && v * scale < 1e13) {
        return Err(format!("`{s}`: segment counts must lie in 1k..10T"));
    }
    Ok((v * scale) as u64)
}

/// The hair of `segments` segments: the paper preset's strands and head, scaled.
fn hair_params(segments: u64) -> HairParams {
    let paper = HairParams::preset("paper").expect("the paper preset exists");
    let per_strand =
        hairblend::ingest::hairgen::PAPER_SEGMENTS as f64 / hairblend::ingest::hairgen::PAPER_STRANDS as f64;
    let strands = ((segments as f64 / per_strand).round() as u64).max(1);
    HairParams { strands, segments_total: Some(segments), ..paper }
}

fn scene_text(width: u32, height: u32) -> String {
    format!(
        r#"# hairbench scale: generated hair on a head, one shadowed light.
ambient = [0.05, 0.05, 0.06]
background = [0.1, 0.1, 0.12]

[camera]
origin = [0.0, -0.02, 0.75]
target = [0.0, -0.06, 0.0]
fov_y_deg = 40.0
width = {width}
height = {height}

[[light]]
type = "directional"
direction = [0.4, -0.7, -0.6]
intensity = [1.6, 1.55, 1.5]
shadow = {{ resolution = 2048, bias = 0.002, filter_radius = 1.5, samples = 16 }}

[[hair]]
file = "hair.hsf"
material = {{ colour = [0.32, 0.2, 0.1], kd = 0.8, ks = 0.3, exponent = 60.0 }}

[[object]]
type = "sphere"
radius = 0.098
material = {{ colour = [0.75, 0.55, 0.45] }}
"#
    )
}

/// Generates (once) and renders one size.
fn run_size(args: &ScaleArgs, segments: u64, hairblend: &Path) -> Result<ScaleRow, String> {
    let dir = args.dir.join(format!("{segments}"));
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let hair = dir.join("hair.hsf");
    if !hair.exists() {
        eprintln!("generating {segments} segments into {}", hair.display());
        write_file(&hair_params(segments), &hair, WriterOptions::default()).map_err(|e| e.to_string())?;
    }
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, scene_text(args.width, args.height)).map_err(|e| format!("{}: {e}", scene.display()))?;
    let stats_path = dir.join("stats.json");
    let mut cmd = Command::new(hairblend);
    cmd.arg("render").arg(&scene).arg("-o").arg(dir.join("frame.exr"));
    cmd.args(["--mem-budget", &args.mem_budget]).arg("--stats").arg(&stats_path).arg("--tmp-dir").arg(&dir);
    if let Some(t) = args.threads {
        cmd.args(["--threads", &t.to_string()]);
    }
    let start = Instant::now();
    let out = cmd.output().map_err(|e| format!("{}: {e}", hairblend.display()))?;
    let wall = start.elapsed().as_secs_f64();
    if !out.status.success() {
        return Err(format!("render of {segments} segments failed: {}", String::from_utf8_lossy(&out.stderr)));
    }
    let text = std::fs::read_to_string(&stats_path).map_err(|e| format!("{}: {e}", stats_path.display()))?;
    let stats: serde_json::Value = serde_json::from_str(&text).map_err(|e| e.to_string())?;
    let get = |path: &[&str]| path.iter().fold(&stats, |v, k| &v[*k]).as_u64().unwrap_or(0);
    let fixed = get(&["fixed", "shadow_buffers"]) + get(&["fixed", "plate"]) + get(&["fixed", "rows_in_flight"]);
    Ok(ScaleRow {
        segments,
        file_bytes: std::fs::metadata(&hair).map_or(0, |m| m.len()),
        wall_seconds: wall,
        segments_per_second: segments as f64 / wall,
        peak_total: get(&["memory", "peak_total"]),
        peak_anonymous: get(&["memory", "peak_anonymous"]),
        bytes_spilled: get(&["sort", "bytes_spilled"]),
        runs_spilled: get(&["sort", "runs_spilled"]),
        budget: get(&["budget", "total"]),
        fixed_costs: fixed,
        bands: get(&["bands"]),
        stats,
    })
}

/// Runs `hairbench scale`.
pub fn run(args: &ScaleArgs) -> Result<(), String> {
    let sizes = args.sizes.iter().map(|s| parse_count(s)).collect::<Result<Vec<_>, _>>()?;
    let hairblend = std::env::current_exe().map_err(|e| e.to_string())?.with_file_name("hairblend");
    if !hairblend.exists() {
        return Err(format!("{} not found: build it with `cargo build --release`", hairblend.display()));
    }
    // The generated hair is kept for reruns, so the folder's files stay either way.
    let mut outputs = Destinations::new();
    outputs.kept_folder("--dir", &args.dir).map_err(|e| e.to_string())?;
    let mib = |b: u64| b as f64 / f64::from(1 << 20);
    super::print_line(&format!(
        "{:>13} {:>10} {:>12} {:>11} {:>11} {:>11} {:>11} {:>6}",
        "segments", "seconds", "segments/s", "peak MiB", "anon MiB", "spilled MiB", "fixed MiB", "bands"
    ));
    let mut rows = Vec::new();
    for &n in &sizes {
        let r = run_size(args, n, &hairblend)?;
        super::print_line(&format!(
            "{:>13} {:>10.2} {:>12.3e} {:>11.1} {:>11.1} {:>11.1} {:>11.1} {:>6}",
            r.segments,
            r.wall_seconds,
            r.segments_per_second,
            mib(r.peak_total),
            mib(r.peak_anonymous),
            mib(r.bytes_spilled),
            mib(r.fixed_costs),
            r.bands
        ));
        rows.push(r);
    }
    let json = args.dir.join("scale.json");
    let text = serde_json::to_string_pretty(&rows).expect("serialize");
    hairblend::files::atomic::write(&json, text.as_bytes()).map_err(|e| e.to_string())?;
    outputs.keep();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_parse_with_suffixes_and_sizes_are_exact() {
        assert_eq!(parse_count("10M"), Ok(10_000_000));
        assert_eq!(parse_count("1.5k"), Ok(1500));
        assert!(parse_count("ten").is_err());
        assert_eq!(hair_params(1_000_000).totals().2, 1_000_000);
    }
}
