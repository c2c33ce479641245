//! Every importer on the real files of the repository's `data/`: exact counts and
//! bounds from its README, round trips through the segment file and through every export
//! format, and raw against zstd payloads.

mod common;

use common::*;
use glam::Vec3;
use hairblend::export::{self, ExportFormat};
use hairblend::format::SegmentFile;
use hairblend::import::{self, HairFormat, Strand};

/// (file, format, strands, points per strand) from the README table.
const TABLE: &[(&str, HairFormat, u64, u64)] = &[
    ("usc/harolongo.data", HairFormat::Usc, 7905, 21),
    ("cyhair/harolongo.hair", HairFormat::CyHair, 7905, 21),
    ("cyhair/ratboy_mohawk.hair", HairFormat::CyHair, 2228, 32),
    ("tressfx/Ratboy_mohawk_v4.tfx", HairFormat::TressFx4, 2228, 32),
    ("tressfx/sintel_hair_v4.tfx", HairFormat::TressFx4, 228, 32),
    ("tressfx/TestHair1_v3.tfx", HairFormat::TressFx3, 10027, 4),
    ("tressfx/ponytail_back_v3.tfx", HairFormat::TressFx3, 517, 16),
    ("tressfx/ponytail_front_top_v3.tfx", HairFormat::TressFx3, 876, 16),
    ("tressfx/ponytail_side_v3.tfx", HairFormat::TressFx3, 3066, 16),
    ("tressfx/ponytail_tail_v3.tfx", HairFormat::TressFx3, 255, 16),
    ("tressfx_ascii/ruby_short_hair_16_guide.tfx", HairFormat::TressFxAscii, 1867, 16),
    ("tressfx_ascii/ruby_long_hair_16_guide.tfx", HairFormat::TressFxAscii, 3000, 16),
];

#[test]
fn every_real_file_has_the_readme_counts_and_is_detected() {
    for &(file, format, strands, per_strand) in TABLE {
        let path = data(file);
        assert_eq!(import::detect(&path).unwrap(), format, "{file}");
        let (got, report) = read_all(&path, format);
        assert_eq!(report.strands, strands, "{file} strands");
        assert_eq!(report.points, strands * per_strand, "{file} points");
        assert_eq!(report.segments(), strands * (per_strand - 1), "{file} segments");
        assert_eq!(report.dropped_strands, 0, "{file}");
        assert!(got.iter().all(|s| s.points.len() as u64 == per_strand), "{file}");
    }
}

#[test]
fn segment_counts_match_the_readme_table() {
    for (file, format, segments) in [
        ("usc/harolongo.data", HairFormat::Usc, 158_100),
        ("tressfx_ascii/ruby_short_hair_16_guide.tfx", HairFormat::TressFxAscii, 28_005),
        ("tressfx_ascii/ruby_long_hair_16_guide.tfx", HairFormat::TressFxAscii, 45_000),
        ("tressfx/Ratboy_mohawk_v4.tfx", HairFormat::TressFx4, 69_068),
        ("tressfx/sintel_hair_v4.tfx", HairFormat::TressFx4, 7_068),
        ("tressfx/TestHair1_v3.tfx", HairFormat::TressFx3, 30_081),
        ("cyhair/ratboy_mohawk.hair", HairFormat::CyHair, 69_068),
        ("cyhair/harolongo.hair", HairFormat::CyHair, 158_100),
    ] {
        assert_eq!(read_all(&data(file), format).1.segments(), segments, "{file}");
    }
}

#[test]
fn real_bounds_match_the_readme() {
    let harolongo = ([-11.83, -14.26, -18.62], [10.50, 14.20, 4.59], 0.006);
    let ratboy = ([-0.095, 0.214, -0.336], [0.117, 1.110, 0.271], 0.0006);
    for (file, format, (min, max, tol)) in [
        ("usc/harolongo.data", HairFormat::Usc, harolongo),
        ("cyhair/harolongo.hair", HairFormat::CyHair, harolongo),
        ("tressfx/Ratboy_mohawk_v4.tfx", HairFormat::TressFx4, ratboy),
        ("cyhair/ratboy_mohawk.hair", HairFormat::CyHair, ratboy),
        ("tressfx/sintel_hair_v4.tfx", HairFormat::TressFx4, ([-10.6, 20.7, -13.0], [9.8, 47.7, 11.7], 0.06)),
        ("tressfx/TestHair1_v3.tfx", HairFormat::TressFx3, ([-70.0, -71.0, -87.0], [104.0, 128.0, 70.0], 0.6)),
        (
            "tressfx_ascii/ruby_short_hair_16_guide.tfx",
            HairFormat::TressFxAscii,
            ([-46.2, 5.6, -51.4], [50.0, 101.7, 55.2], 0.06),
        ),
        (
            "tressfx_ascii/ruby_long_hair_16_guide.tfx",
            HairFormat::TressFxAscii,
            ([-55.7, -46.4, -58.6], [54.8, 87.4, 33.8], 0.06),
        ),
    ] {
        assert_bounds(&bounds_of(&read_all(&data(file), format).0), min, max, tol);
    }
}

#[test]
fn ponytail_parts_make_the_whole_head() {
    let mut all = Vec::new();
    for part in ["back", "front_top", "side", "tail"] {
        all.extend(read_all(&data(&format!("tressfx/ponytail_{part}_v3.tfx")), HairFormat::TressFx3).0);
    }
    assert_eq!(all.len(), 517 + 876 + 3066 + 255);
    // The README gives this box only "about", to the unit.
    assert_bounds(&bounds_of(&all), [-32.0, -3.0, -36.0], [33.0, 124.0, 78.0], 1.0);
}

#[test]
fn hair_rewrites_hold_the_same_geometry_as_their_sources() {
    for (hair, source, format) in [
        ("cyhair/harolongo.hair", "usc/harolongo.data", HairFormat::Usc),
        ("cyhair/ratboy_mohawk.hair", "tressfx/Ratboy_mohawk_v4.tfx", HairFormat::TressFx4),
    ] {
        let (a, _) = read_all(&data(hair), HairFormat::CyHair);
        let (b, _) = read_all(&data(source), format);
        let pa: Vec<Vec<Vec3>> = a.iter().map(|s| s.points.clone()).collect();
        let pb: Vec<Vec<Vec3>> = b.iter().map(|s| s.points.clone()).collect();
        assert_eq!(pa, pb, "{hair}");
        // Flags 0x3: radius and colour come from the header's defaults.
        assert!(a.iter().all(|s| s.colour == Some([0.45, 0.3, 0.15])));
        assert!(a[0].radii.as_ref().unwrap().iter().all(|&r| r > 0.0));
    }
}

#[test]
fn hsf_round_trip_keeps_bounds_and_points_within_the_quantization_bound() {
    let dir = tempfile::tempdir().unwrap();
    for &(file, format, ..) in TABLE {
        let path = data(file);
        let (original, _) = read_all(&path, format);
        let out = dir.path().join("t.hsf");
        let report = convert_to(&[&path], &out, None);
        assert_eq!(report.strands, original.len() as u64, "{file}");
        let hsf = SegmentFile::open(&out).unwrap();
        hsf.verify().unwrap();
        let want = bounds_of(&original);
        assert_eq!(hsf.header().bounds, want, "{file}: the header box is the input's box");
        let (decoded, bound) = decode_all(&hsf);
        let got = bounds_of(&decoded);
        assert!((got.min - want.min).abs().cmple(bound).all(), "{file}: {} vs {}", got.min, want.min);
        assert!((got.max - want.max).abs().cmple(bound).all(), "{file}: {} vs {}", got.max, want.max);
        match_strands(&original, &decoded, bound);
    }
}

#[test]
fn raw_and_zstd_files_decode_to_the_same_points() {
    let dir = tempfile::tempdir().unwrap();
    let input = data("usc/harolongo.data");
    let (raw, z) = (dir.path().join("raw.hsf"), dir.path().join("z.hsf"));
    convert_to(&[&input], &raw, None);
    convert_to(&[&input], &z, Some("zstd:3"));
    let (raw, z) = (SegmentFile::open(&raw).unwrap(), SegmentFile::open(&z).unwrap());
    assert!(z.bytes().len() < raw.bytes().len(), "zstd is smaller");
    z.verify().unwrap();
    assert_eq!(decode_all(&raw).0, decode_all(&z).0);
}

/// Exports `hsf` to every format, re-imports each, and matches it to `original`.
fn export_round_trip(original: &[Strand], hsf: &SegmentFile, dir: &std::path::Path) {
    let (decoded, bound) = decode_all(hsf);
    for (name, format, import_as) in [
        ("out.txt", ExportFormat::Mitsuba, HairFormat::Mitsuba),
        ("out.hair", ExportFormat::Hair, HairFormat::CyHair),
        ("out.obj", ExportFormat::Obj, HairFormat::Obj),
    ] {
        let out = dir.join(name);
        export::export(hsf, &out, format).unwrap();
        assert_eq!(import::detect(&out).unwrap(), import_as);
        let (back, report) = read_all(&out, import_as);
        assert_eq!(report.strands, original.len() as u64, "{name}");
        // The exported values are the decoded ones, exactly (shortest round-trip text).
        for (b, d) in back.iter().zip(&decoded) {
            assert_eq!(b.points, d.points, "{name}");
            if import_as != HairFormat::Obj {
                assert_eq!(b.radii, d.radii, "{name}: radius (HAIR: thickness / 2)");
            }
        }
        // And they are the original points within the quantization bound, in any order.
        match_strands(original, &back, bound);
    }
}

#[test]
fn export_then_reimport_gives_the_points_within_the_quantization_bound() {
    let dir = tempfile::tempdir().unwrap();
    for (file, format) in [("usc/harolongo.data", HairFormat::Usc), ("cyhair/ratboy_mohawk.hair", HairFormat::CyHair)] {
        let path = data(file);
        let (original, _) = read_all(&path, format);
        let hsf_path = dir.path().join("t.hsf");
        convert_to(&[&path], &hsf_path, Some("zstd"));
        let hsf = SegmentFile::open(&hsf_path).unwrap();
        export_round_trip(&original, &hsf, dir.path());
        if format == HairFormat::CyHair {
            let (back, _) = read_all(&dir.path().join("out.hair"), HairFormat::CyHair);
            for s in &back {
                let c = s.colour.unwrap();
                assert!((Vec3::from(c) - Vec3::new(0.45, 0.3, 0.15)).abs().max_element() < 1e-6, "{c:?}");
            }
        }
    }
}

#[test]
fn several_inputs_merge_into_one_file() {
    let dir = tempfile::tempdir().unwrap();
    let parts: Vec<_> =
        ["back", "front_top", "side", "tail"].iter().map(|p| data(&format!("tressfx/ponytail_{p}_v3.tfx"))).collect();
    let refs: Vec<&std::path::Path> = parts.iter().map(|p| p.as_path()).collect();
    let out = dir.path().join("head.hsf");
    let report = convert_to(&refs, &out, None);
    assert_eq!(report.strands, 517 + 876 + 3066 + 255);
    assert_eq!(report.points, report.strands * 16);
    assert_eq!(SegmentFile::open(&out).unwrap().header().strand_count, report.strands);
}
