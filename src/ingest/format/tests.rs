//! Round trips and corruption checks of the segment file.

use super::*;
use glam::Vec3;

/// One strand as a test writes and reads it: (points, radii, colour).
type Strand = (Vec<Vec3>, Vec<f32>, Option<[f32; 3]>);

fn helix(seed: u32, n: usize) -> Vec<Vec3> {
    (0..n)
        .map(|k| {
            let t = k as f32 * 0.3 + seed as f32;
            Vec3::new(t.cos() + seed as f32 * 0.1, k as f32 * 0.05, t.sin())
        })
        .collect()
}

fn write(options: WriterOptions, strands: &[Strand]) -> (Vec<u8>, WriteSummary) {
    let mut w = SegmentFileWriter::in_memory("test.hsf", options).unwrap();
    for (p, r, c) in strands {
        w.push_strand(p, RadiusSpec::PerPoint(r), *c).unwrap();
    }
    w.finish_to_memory().unwrap()
}

fn sample(n: u32) -> Vec<Strand> {
    (0..n)
        .map(|s| {
            let len = 2 + (s as usize * 7) % 30;
            let p = helix(s, len);
            let r = (0..len).map(|k| 0.01 + 0.001 * k as f32).collect();
            (p, r, if s % 3 == 0 { Some([s as f32 / n as f32, 0.5, 0.25]) } else { None })
        })
        .collect()
}

/// All strands of a file as (points, radii, colour), in file order.
fn read_all(file: &SegmentFile) -> Vec<Strand> {
    let mut out = Vec::new();
    let mut scratch = Vec::new();
    for c in 0..file.chunks().len() {
        let data = file.chunk(c, &mut scratch).unwrap();
        for s in data.strands() {
            let mut pts = Vec::new();
            data.strand_points(s, &mut pts);
            let radii = (s.first..s.first + s.count).map(|i| data.radius(i)).collect();
            out.push((pts, radii, data.colour(s.index)));
        }
    }
    out
}

#[test]
fn round_trip_within_quantization_bound_raw_and_zstd() {
    let input = sample(500);
    let opts = WriterOptions { chunk_points: 512, window_points: 2000, ..Default::default() };
    let (raw_bytes, summary) = write(opts.clone(), &input);
    let (z_bytes, _) = write(WriterOptions { codec: Codec::Zstd(3), ..opts }, &input);
    assert!(z_bytes.len() < raw_bytes.len());
    let total_points: usize = input.iter().map(|s| s.0.len()).sum();
    assert_eq!(summary.strands, 500);
    assert_eq!(summary.points, total_points as u64);
    assert_eq!(summary.segments, total_points as u64 - 500);

    let raw = SegmentFile::from_bytes(raw_bytes, "raw.hsf").unwrap();
    let z = SegmentFile::from_bytes(z_bytes, "z.hsf").unwrap();
    raw.verify().unwrap();
    z.verify().unwrap();
    let a = read_all(&raw);
    assert_eq!(a, read_all(&z), "raw and zstd decode to the same points");
    assert!(raw.chunks().iter().all(|c| c.point_count <= 512));

    // Match strands to the input by their nearest root (the writer reorders by Morton code).
    let bounds: Vec<Vec3> = raw
        .chunks()
        .iter()
        .flat_map(|c| std::iter::repeat_n(quantize::point_error_bound(&c.bounds), c.strand_count as usize))
        .collect();
    let nearest = |root: Vec3| {
        (0..a.len()).min_by(|&i, &j| a[i].0[0].distance(root).total_cmp(&a[j].0[0].distance(root))).unwrap()
    };
    let got: Vec<_> = input.iter().map(|s| (&a[nearest(s.0[0])], bounds[nearest(s.0[0])])).collect();
    for (want, (have, bound)) in input.iter().zip(got) {
        assert_eq!(want.0.len(), have.0.len());
        for (p, q) in want.0.iter().zip(&have.0) {
            assert!((*p - *q).abs().cmple(bound).all(), "{p} vs {q}");
        }
        for (r, s) in want.1.iter().zip(&have.1) {
            assert!((r - s).abs() <= 0.04 / 131070.0 + 1e-7, "{r} vs {s}");
        }
        if want.2.is_some() {
            assert_eq!(want.2, have.2);
        }
    }
}

#[test]
fn same_input_same_bytes() {
    let input = sample(300);
    let opts = WriterOptions { chunk_points: 300, codec: Codec::Zstd(5), ..Default::default() };
    assert_eq!(write(opts.clone(), &input).0, write(opts, &input).0);
}

#[test]
fn short_strands_are_dropped_and_counted() {
    let mut w = SegmentFileWriter::in_memory("t.hsf", WriterOptions::default()).unwrap();
    w.push_strand(&[Vec3::ZERO], RadiusSpec::Constant(0.1), None).unwrap();
    w.push_strand(&[], RadiusSpec::Constant(0.1), None).unwrap();
    w.push_strand(&[Vec3::ZERO, Vec3::X], RadiusSpec::Constant(0.1), None).unwrap();
    let (bytes, s) = w.finish_to_memory().unwrap();
    assert_eq!((s.strands, s.dropped_strands, s.segments), (1, 2, 1));
    let f = SegmentFile::from_bytes(bytes, "t.hsf").unwrap();
    assert!(!f.chunks()[0].has_radii(), "a constant radius needs no array");
    assert_eq!(f.header().max_radius, 0.1);
}

#[test]
fn bad_strands_are_errors_naming_the_strand() {
    let mut w = SegmentFileWriter::in_memory("t.hsf", WriterOptions::default()).unwrap();
    let e = w.push_strand(&[Vec3::ZERO, Vec3::NAN], RadiusSpec::Constant(0.1), None).unwrap_err();
    assert!(e.to_string().contains("strand 0"), "{e}");
    let e = w.push_strand(&[Vec3::ZERO, Vec3::X], RadiusSpec::Constant(-1.0), None).unwrap_err();
    assert!(e.to_string().contains("strand 1") && e.to_string().contains("negative"), "{e}");
}

#[test]
fn empty_file_is_valid() {
    let w = SegmentFileWriter::in_memory("e.hsf", WriterOptions::default()).unwrap();
    let (bytes, s) = w.finish_to_memory().unwrap();
    assert_eq!(s.chunks, 0);
    let f = SegmentFile::from_bytes(bytes, "e.hsf").unwrap();
    assert_eq!(f.header().point_count, 0);
    f.verify().unwrap();
}

#[test]
fn flipped_payload_byte_fails_verify_naming_the_chunk() {
    let (mut bytes, _) = write(WriterOptions { chunk_points: 256, ..Default::default() }, &sample(200));
    let f = SegmentFile::from_bytes(bytes.clone(), "f.hsf").unwrap();
    let target = f.chunks()[2].offset as usize + 10;
    bytes[target] ^= 0x40;
    let f = SegmentFile::from_bytes(bytes, "f.hsf").unwrap();
    let e = f.verify().unwrap_err().to_string();
    assert!(e.contains("chunk 2") && e.contains("checksum"), "{e}");
}

#[test]
fn every_truncation_and_bit_flip_is_ok_or_err() {
    let (bytes, _) =
        write(WriterOptions { chunk_points: 128, codec: Codec::Zstd(1), ..Default::default() }, &sample(40));
    let check = |b: Vec<u8>| {
        if let Ok(f) = SegmentFile::from_bytes(b, "m.hsf") {
            let _ = f.verify();
            let mut scratch = Vec::new();
            for c in 0..f.chunks().len() {
                if let Ok(d) = f.chunk(c, &mut scratch) {
                    for s in d.strands() {
                        let mut v = Vec::new();
                        d.strand_points(s, &mut v);
                    }
                }
            }
        }
    };
    for len in (0..bytes.len()).step_by(7) {
        check(bytes[..len].to_vec());
    }
    for at in (0..bytes.len()).step_by(3) {
        for bit in [0, 3, 7] {
            let mut b = bytes.clone();
            b[at] ^= 1 << bit;
            check(b);
        }
    }
}

#[test]
fn header_errors_name_the_place() {
    let e = SegmentFile::from_bytes(b"nope".to_vec(), "x.hsf").err().unwrap().to_string();
    assert!(e.contains("x.hsf") && e.contains("shorter"), "{e}");
    let (mut bytes, _) = write(WriterOptions::default(), &sample(5));
    bytes[0] = b'X';
    let e = SegmentFile::from_bytes(bytes, "x.hsf").err().unwrap().to_string();
    assert!(e.contains("byte 0") && e.contains("magic"), "{e}");
}

#[test]
fn checked_reads_verify_each_chunk_once_and_name_the_bad_one() {
    let (mut bytes, _) = write(WriterOptions { chunk_points: 256, ..Default::default() }, &sample(200));
    let good = SegmentFile::from_bytes(bytes.clone(), "f.hsf").unwrap();
    let chunks = good.chunks().len();
    assert!(chunks > 3);
    // Several threads, several passes: every checked read succeeds and sets its bit.
    std::thread::scope(|s| {
        for _ in 0..4 {
            s.spawn(|| {
                let mut scratch = Vec::new();
                for pass in 0..2 {
                    for c in 0..chunks {
                        assert_eq!(
                            good.chunk_checked(c, &mut scratch).unwrap().strand_count(),
                            good.chunks()[c].strand_count
                        );
                        assert!(good.is_checked(c), "pass {pass}");
                    }
                }
            });
        }
    });
    good.forget_checked();
    assert!((0..chunks).all(|c| !good.is_checked(c)));

    // A point byte of chunk 2 flipped: the structure still holds, the checksum does not.
    let c2 = &good.chunks()[2];
    let target = c2.offset as usize + 4 * c2.strand_count as usize + 1;
    bytes[target] ^= 0x40;
    let bad = SegmentFile::from_bytes(bytes, "f.hsf").unwrap();
    let mut scratch = Vec::new();
    for _ in 0..2 {
        let e = bad.chunk_checked(2, &mut scratch).err().expect("a checksum mismatch").to_string();
        assert!(e.contains("f.hsf") && e.contains("chunk 2") && e.contains("checksum"), "{e}");
        assert!(!bad.is_checked(2), "a failed chunk is checked again on every read");
    }
    assert!(bad.chunk(2, &mut scratch).is_ok(), "unverified reads do not look at the checksum");
    assert!(bad.chunk_checked(1, &mut scratch).is_ok() && bad.is_checked(1));
}

/// Reads every strand of every chunk the way the renderer does; any error is fine.
fn read_everything(f: &SegmentFile) -> usize {
    let mut scratch = Vec::new();
    let mut points = 0;
    for c in 0..f.chunks().len() {
        for checked in [true, false] {
            let d = if checked { f.chunk_checked(c, &mut scratch) } else { f.chunk(c, &mut scratch) };
            if let Ok(d) = d {
                let mut v = Vec::new();
                for s in d.strands() {
                    d.strand_points(s, &mut v);
                    for i in s.first..s.first + s.count {
                        let _ = d.radius(i);
                        points += 1;
                    }
                    let _ = d.colour(s.index);
                }
            }
        }
    }
    points
}

#[test]
fn a_mapped_file_rewritten_in_place_gives_errors_or_checked_data_never_a_panic() {
    use std::os::unix::fs::FileExt;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("live.hsf");
    let mut w = SegmentFileWriter::create(&path, WriterOptions { chunk_points: 256, ..Default::default() }).unwrap();
    for (p, r, c) in sample(120) {
        w.push_strand(&p, RadiusSpec::PerPoint(&r), c).unwrap();
    }
    w.finish().unwrap();
    let len = std::fs::metadata(&path).unwrap().len() as usize;
    let rewrite = |fill: &mut dyn FnMut(usize) -> u8| {
        let bytes: Vec<u8> = (0..len).map(&mut *fill).collect();
        let out = std::fs::OpenOptions::new().write(true).open(&path).unwrap();
        out.write_all_at(&bytes, 0).unwrap();
    };

    let f = SegmentFile::open(&path).unwrap();
    let header = f.header().clone();
    let table = f.chunks().to_vec();
    let mut scratch = Vec::new();
    let view = f.chunk(0, &mut scratch).unwrap();
    // Same length, every byte replaced while the view above is live: strand
    // lengths of 0xffffffff, a header and a chunk table of garbage.
    rewrite(&mut |_| 0xff);
    let mut seen = 0u64;
    for s in view.strands() {
        assert!(s.count >= 2);
        for i in s.first..s.first + s.count {
            let _ = view.point(i);
            let _ = view.radius(i);
        }
        seen += u64::from(s.count);
    }
    assert_eq!(seen, u64::from(view.point_count()), "the view keeps the lengths it checked");
    drop(view);
    assert_eq!((f.header(), f.chunks()), (&header, &table[..]), "header and table were read once and kept");
    assert_eq!(read_everything(&f), 0, "every chunk is refused");

    // Other rewrites of the same length: whatever they do, reading never panics.
    for seed in 0..8u64 {
        let mut x = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
        rewrite(&mut |i| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            if seed % 2 == 0 && i % 5 != 0 { 0 } else { x as u8 }
        });
        read_everything(&f);
    }
}
