//! Decode speed of segment files through the memory map, raw and zstd.
//!
//! Converts `data/usc/harolongo.data` (in the repository) once into a temporary directory
//! (raw and zstd), then times decoding every chunk and dequantizing every point.
//! Criterion reports the time per full pass and the throughput in points/s.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use glam::Vec3;
use hairblend::ingest::convert::{self, ConvertRequest, ConvertSettings};
use hairblend::ingest::format::SegmentFile;
use std::hint::black_box;
use std::path::{Path, PathBuf};

fn convert_to(input: &Path, out: PathBuf, compress: &str) -> SegmentFile {
    let req = ConvertRequest {
        inputs: vec![input.to_path_buf()],
        output: out,
        compress: Some(compress.to_string()),
        ..Default::default()
    };
    let settings = ConvertSettings::from_request(&req).expect("valid settings");
    convert::convert(&settings).expect("harolongo converts");
    SegmentFile::open(&req.output).expect("the converted file opens")
}

/// Decodes every chunk and sums its points (so nothing is optimized away).
fn decode_all(file: &SegmentFile, scratch: &mut Vec<u8>) -> Vec3 {
    let mut sum = Vec3::ZERO;
    for c in 0..file.chunks().len() {
        let chunk = file.chunk(c, scratch).expect("chunk decodes");
        for i in 0..chunk.point_count() {
            sum += chunk.point(i);
        }
    }
    sum
}

fn bench(c: &mut Criterion) {
    let input = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/data/usc/harolongo.data"));
    assert!(input.is_file(), "{} is missing: the bench reads it from data/ of the repository", input.display());
    let dir = tempfile::tempdir().expect("temporary directory");
    let files = [
        ("raw", convert_to(input, dir.path().join("raw.hsf"), "raw")),
        ("zstd", convert_to(input, dir.path().join("zstd.hsf"), "zstd")),
    ];
    let mut group = c.benchmark_group("decode_harolongo");
    group.throughput(Throughput::Elements(files[0].1.header().point_count));
    for (name, file) in &files {
        let mut scratch = Vec::new();
        group.bench_function(*name, |b| b.iter(|| black_box(decode_all(file, &mut scratch))));
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
