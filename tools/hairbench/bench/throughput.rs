//! `hairbench throughput`: seconds and items per second of every stage.
//!
//! Input: a scene file and [`ThroughputArgs`]. Output: a table on stdout (and JSON
//! with `--json`): per stage the median seconds over `runs` renders, the items it
//! processed (chunks, shadow segments and texels, pixels, segments, records,
//! fragments), items per second, and the stage's share of the frame; and, measured
//! in the same run, the time to read the hair files' bytes through the memory map
//! and to copy them in memory, so each stage can be quoted as a multiple of what
//! merely touching its input costs on this machine; and the bytes and seconds of
//! the chunk checksums each run verified.
//!
//! Renders stream into a temporary EXR, as `hairblend render` does, so the blend
//! figure includes the writer it overlaps with; each run verifies the checksum of
//! every hair chunk it reads, as a fresh `hairblend render` process does
//! (`--no-verify` measures without). Cost: `runs` renders.

use crate::cancel;
use hairblend::image::sink::ExrStream;
use hairblend::render::{RenderSettings, RenderStats};
use hairblend::scene::Scene;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `hairbench throughput`.
#[derive(clap::Args, Clone, Debug)]
pub struct ThroughputArgs {
    /// The scene file (TOML); the embedded default scene without one.
    pub scene: Option<PathBuf>,
    /// Renders; medians are reported.
    #[arg(long, default_value_t = 5, value_name = "N")]
    pub runs: usize,
    #[command(flatten)]
    pub frame: super::FrameArgs,
    /// Turn every exact skip off (to measure what the skips save).
    #[arg(long)]
    pub no_skip: bool,
    /// Do not verify hair chunk checksums (to measure what verifying costs; with it,
    /// every run verifies each chunk it reads once, as a fresh `hairblend render` does).
    #[arg(long)]
    pub no_verify: bool,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// EXR compression of the streamed frame: none, rle, zips, zip or piz.
    #[arg(long, default_value = "zip", value_name = "METHOD")]
    pub exr_compression: hairblend::image::sink::ExrCompression,
}

/// One stage's figures.
#[derive(Clone, Debug, serde::Serialize)]
pub struct StageRow {
    pub stage: &'static str,
    pub seconds: f64,
    pub items: u64,
    pub unit: &'static str,
    pub per_second: f64,
    pub share: f64,
}

/// What `hairbench throughput` measured.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Throughput {
    pub scene: String,
    pub runs: usize,
    pub total_seconds: f64,
    pub stages: Vec<StageRow>,
    pub hair_bytes: u64,
    /// Reading every hair byte through the memory map (GB/s).
    pub mmap_read_gb_per_s: f64,
    /// Copying the same bytes in memory (GB/s).
    pub memcpy_gb_per_s: f64,
    /// The frame's time as a multiple of reading its hair bytes once.
    pub frame_over_read: f64,
    /// Stored hair bytes whose checksums a run verified (0 with `--no-verify`).
    pub checksum_bytes: u64,
    /// Median seconds a run spent verifying them (summed over threads).
    pub checksum_seconds: f64,
    pub last_stats: RenderStats,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() { 0.0 } else { v[v.len() / 2] }
}

/// Renders `scene` `runs` times and measures its stages and the machine's memory speed.
pub fn measure(
    scene: &Scene,
    settings: &RenderSettings,
    runs: usize,
    compression: hairblend::image::sink::ExrCompression,
) -> Result<Throughput, String> {
    let dir = tempfile_dir()?;
    let out = dir.join("throughput.exr");
    let mut all = Vec::new();
    let mut checksums = Vec::new();
    for _ in 0..runs.max(1) {
        // Each run pays the checksums a fresh process pays, not only the first.
        scene.hair.iter().for_each(|h| h.file.forget_checked());
        let encoding = hairblend::image::sink::ExrEncoding { half: false, compression };
        let mut sink = ExrStream::create(&out, encoding, &[]);
        match hairblend::render::render(scene, settings, None, &mut sink, cancel()) {
            Ok(stats) => {
                all.push(stats);
                checksums.push(
                    scene.hair.iter().map(|h| h.file.checked_work()).fold((0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1)),
                );
            }
            Err(e) => {
                drop(sink);
                let _ = std::fs::remove_dir_all(&dir);
                return Err(e.to_string());
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    let last = all.last().expect("at least one run").clone();
    let med = |f: fn(&RenderStats) -> f64| median(all.iter().map(f).collect());
    let total = med(|s| s.seconds.total);
    let pixels = u64::from(last.width) * u64::from(last.height);
    let rows: Vec<(&'static str, f64, u64, &'static str)> = vec![
        ("setup", med(|s| s.seconds.setup), scene.hair.iter().map(|h| h.file.chunks().len() as u64).sum(), "chunks"),
        ("cull", med(|s| s.seconds.cull), last.cull.chunks, "chunks"),
        ("shadow", med(|s| s.seconds.shadow), last.shadow.hair_segments, "segments"),
        ("scene", med(|s| s.seconds.scene), pixels, "pixels"),
        ("project+shade", med(|s| s.seconds.project), last.project.segments_read, "segments"),
        ("sort", med(|s| s.seconds.sort), last.sort.records, "records"),
        ("blend+write", med(|s| s.seconds.blend), last.fragments, "fragments"),
    ];
    let stages = rows
        .into_iter()
        .map(|(stage, seconds, items, unit)| StageRow {
            stage,
            seconds,
            items,
            unit,
            per_second: if seconds > 0.0 { items as f64 / seconds } else { 0.0 },
            share: if total > 0.0 { seconds / total } else { 0.0 },
        })
        .collect();
    let (hair_bytes, read_s, copy_s) = memory_speed(scene);
    let gbps = |s: f64| if s > 0.0 { hair_bytes as f64 / s / 1e9 } else { 0.0 };
    Ok(Throughput {
        scene: scene.source.display().to_string(),
        runs: all.len(),
        total_seconds: total,
        stages,
        hair_bytes,
        mmap_read_gb_per_s: gbps(read_s),
        memcpy_gb_per_s: gbps(copy_s),
        frame_over_read: if read_s > 0.0 { total / read_s } else { 0.0 },
        checksum_bytes: checksums.iter().map(|c| c.0).max().unwrap_or(0),
        checksum_seconds: median(checksums.iter().map(|c| c.1).collect()),
        last_stats: last,
    })
}

fn tempfile_dir() -> Result<PathBuf, String> {
    let dir = std::env::temp_dir().join(format!("hairbench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    Ok(dir)
}

/// Bytes of every hair file, and the median seconds to read them through the map
/// (summing them as u64 words, so every byte is touched) and to copy them.
fn memory_speed(scene: &Scene) -> (u64, f64, f64) {
    let files: Vec<&[u8]> = scene.hair.iter().map(|h| h.file.bytes()).collect();
    let bytes: u64 = files.iter().map(|f| f.len() as u64).sum();
    let read = median(
        (0..5)
            .map(|_| {
                let t = Instant::now();
                let mut sum = 0u64;
                for f in &files {
                    for w in f.chunks_exact(8) {
                        sum = sum.wrapping_add(u64::from_le_bytes(w.try_into().expect("8 bytes")));
                    }
                }
                std::hint::black_box(sum);
                t.elapsed().as_secs_f64()
            })
            .collect(),
    );
    let mut buffer = Vec::with_capacity(files.iter().map(|f| f.len()).max().unwrap_or(0));
    let copy = median(
        (0..5)
            .map(|_| {
                let t = Instant::now();
                for f in &files {
                    buffer.clear();
                    buffer.extend_from_slice(f);
                    std::hint::black_box(&buffer);
                }
                t.elapsed().as_secs_f64()
            })
            .collect(),
    );
    (bytes, read, copy)
}

/// The table for people.
pub fn describe(t: &Throughput) -> String {
    let mut s = format!("{} — median of {} runs: {:.3} s per frame\n", t.scene, t.runs, t.total_seconds);
    s += &format!("{:<14} {:>9} {:>12} {:<10} {:>14} {:>7}\n", "stage", "seconds", "items", "", "items/s", "share");
    for r in &t.stages {
        s += &format!(
            "{:<14} {:>9.4} {:>12} {:<10} {:>14.3e} {:>6.1}%\n",
            r.stage,
            r.seconds,
            r.items,
            r.unit,
            r.per_second,
            100.0 * r.share
        );
    }
    s += &format!(
        "hair files: {} bytes; read through the map {:.2} GB/s, memcpy {:.2} GB/s; the frame costs {:.0}× reading its hair once",
        t.hair_bytes, t.mmap_read_gb_per_s, t.memcpy_gb_per_s, t.frame_over_read
    );
    if t.checksum_bytes > 0 {
        let share = if t.total_seconds > 0.0 { 100.0 * t.checksum_seconds / t.total_seconds } else { 0.0 };
        s += &format!(
            "\nchecksums: {} stored bytes verified per run in {:.4} s ({share:.3}% of the frame)",
            t.checksum_bytes, t.checksum_seconds
        );
    }
    s
}

/// Runs `hairbench throughput`.
pub fn run(args: &ThroughputArgs) -> Result<(), String> {
    let mut scene = match &args.scene {
        Some(p) => hairblend::scene::load(p),
        None => hairblend::scene::file::default_scene(),
    }
    .map_err(|e| e.to_string())?;
    args.frame.apply(&mut scene)?;
    let mut settings =
        RenderSettings { threads: args.frame.threads, verify_checksums: !args.no_verify, ..Default::default() };
    if args.no_skip {
        settings.skips = hairblend::render::Skips::NONE;
    }
    let t = measure(&scene, &settings, args.runs, args.exr_compression)?;
    if args.json {
        crate::bench::print_line(&serde_json::to_string_pretty(&t).expect("serialize"));
    } else {
        crate::bench::print_line(&describe(&t));
    }
    Ok(())
}
