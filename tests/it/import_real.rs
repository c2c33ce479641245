//! Every importer on the real files of the repository's `data/`: exact counts and
//! bounds from its README, round trips through the segment file and through every export
//! format, and raw against zstd payloads.

use crate::common;

use common::*;
use glam::Vec3;
use hairblend::ingest::export::{self, ExportFormat};
use hairblend::ingest::format::SegmentFile;
use hairblend::ingest::import::{self, HairFormat, Strand};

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
        export::export(hsf, &out, format, &Default::default()).unwrap();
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
    let refs: Vec<&std::path::Path> = parts.iter().map(std::path::PathBuf::as_path).collect();
    let out = dir.path().join("head.hsf");
    let report = convert_to(&refs, &out, None);
    assert_eq!(report.strands, 517 + 876 + 3066 + 255);
    assert_eq!(report.points, report.strands * 16);
    assert_eq!(SegmentFile::open(&out).unwrap().header().strand_count, report.strands);
}

/// (file, strands, points) of the USD and Alembic files. Linear curves keep their
/// points (the data README's counts); cubic ones are tessellated as pbrt curves are,
/// so their point counts are what the tessellation gives (stated here; the strand
/// counts are the README's).
const CURVES: &[(&str, HairFormat, u64, u64)] = &[
    ("usd/arnoldusd_test0189_houdini_hair_linear.usda", HairFormat::Usd, 2484, 22_356),
    ("usd/derived_arnoldusd_test0189_houdini_hair_linear.usdc", HairFormat::Usd, 2484, 22_356),
    // Cubic Bézier, 28,357 control points (7 per curve, 2 segments each).
    ("usd/openusd_BasisCurves3_bezier.usda", HairFormat::Usd, 4051, 115_623),
    // Cubic B-spline, 9 control points per curve (6 segments each).
    ("usd/tinyusdz_hair-blender-2.83.usda", HairFormat::Usd, 10, 70),
    ("usd/tinyusdz_hair-blender-2.83.usdc", HairFormat::Usd, 10, 70),
    ("usd/tinyusdz_curves-blender-2.93.usdc", HairFormat::Usd, 72, 4_758),
    // Linear 2 + B-spline 4 (one segment) + periodic B-spline 11 (closed: 11 segments).
    ("alembic/cortex_curves.abc", HairFormat::Alembic, 3, 320),
    // Cubic Bézier of 8 and 4 vertices (2 + 1 whole segments); the points are junk.
    ("alembic/alembic_pybind_curves1.abc", HairFormat::Alembic, 2, 64),
];

#[test]
fn usd_and_alembic_files_have_the_readme_strand_counts_and_are_detected() {
    for &(file, format, strands, points) in CURVES {
        let path = data(file);
        assert_eq!(import::detect(&path).unwrap(), format, "{file}");
        let (got, report) = read_all(&path, format);
        assert_eq!((report.strands, report.points, report.dropped_strands), (strands, points, 0), "{file}");
        assert_eq!(got.iter().map(|s| s.points.len() as u64).sum::<u64>(), points);
        if file.contains("linear") {
            assert!(got.iter().all(|s| s.points.len() == 9), "{file}: 9 points per curve");
        }
    }
}

#[test]
fn usd_bounds_and_the_text_and_crate_files_agree() {
    // The linear hair's box is its `extent` (Houdini wrote it); the Bézier twigs'
    // box is their `extent` too (the extremes are curve end points).
    let (usda, _) = read_all(&data(CURVES[0].0), HairFormat::Usd);
    let (usdc, _) = read_all(&data(CURVES[1].0), HairFormat::Usd);
    assert_eq!(usda, usdc, "usda and its usdc export read alike, radii included");
    assert_bounds(&bounds_of(&usda), [-5.0, 0.0, -5.0000005], [5.000001, 0.62500006, 5.000001], 1e-6);
    let (twigs, _) = read_all(&data(CURVES[2].0), HairFormat::Usd);
    assert_bounds(&bounds_of(&twigs), [-757.876, -620.348, 179.269], [670.704, 681.716, 1811.84], 1e-3);
    let (a, _) = read_all(&data(CURVES[3].0), HairFormat::Usd);
    let (b, _) = read_all(&data(CURVES[4].0), HairFormat::Usd);
    assert_eq!(a, b, "Blender 2.83: usda and usdc");
    for (file, min, max) in [
        (CURVES[3].0, [-0.841, 0.442, -0.782], [0.969, 3.418, 0.871]),
        (CURVES[5].0, [-0.923, -1.461, -1.196], [1.345, 1.700, 0.995]),
        ("alembic/cortex_curves.abc", [-3.79, 0.0, -1.0], [2.0, 0.0, 1.0]),
    ] {
        assert_bounds(&bounds_of(&read_all(&data(file), import::detect(&data(file)).unwrap()).0), min, max, 2e-3);
    }
}

#[test]
fn usd_widths_are_diameters_and_a_file_without_widths_has_no_radii() {
    let (s, _) = read_all(&data(CURVES[0].0), HairFormat::Usd);
    // The first curve's widths in the file: 0.07, 0.07, 0.07, 0.06986867, …, 0.014.
    let r = s[0].radii.as_ref().unwrap();
    assert_eq!((r[0], r[3], r[8]), (0.035, 0.06986867 / 2.0, 0.007));
    let (twigs, _) = read_all(&data(CURVES[2].0), HairFormat::Usd);
    assert!(twigs.iter().all(|s| s.radii.as_ref().is_some_and(|r| r.iter().all(|&r| r > 0.0))));
    let (blender, _) = read_all(&data(CURVES[3].0), HairFormat::Usd);
    assert!(blender.iter().all(|s| s.radii.is_none()), "no widths: the converter's --radius applies");
    // Alembic: `width` per vertex, 0.2 … 1.6 on the first curve, 0.25 … 1.0 on the second.
    let (abc, _) = read_all(&data("alembic/alembic_pybind_curves1.abc"), HairFormat::Alembic);
    let (r0, r1) = (abc[0].radii.as_ref().unwrap(), abc[1].radii.as_ref().unwrap());
    assert_eq!((r0[0], r1[0], r1[r1.len() - 1]), (0.1, 0.125, 0.5));
    assert!((r0[r0.len() - 1] - 0.7).abs() < 1e-6, "the 8th vertex completes no Bézier segment");
}

/// Imports `text` as the USD file `name` (in memory).
fn usd_text(name: &str, text: &str) -> Result<Vec<Strand>, String> {
    let mut got = Vec::new();
    import::import_bytes(std::path::Path::new(name), text.as_bytes(), HairFormat::Usd, &mut |s: &Strand| {
        got.push(s.clone());
        Ok(())
    })
    .map_err(|e| e.to_string())?;
    Ok(got)
}

#[test]
fn z_up_files_come_out_y_up() {
    let text = std::fs::read_to_string(data(CURVES[3].0)).unwrap();
    assert!(text.contains("upAxis = \"Z\""));
    let z_up = usd_text("z.usda", &text).unwrap();
    let y_up = usd_text("y.usda", &text.replace("upAxis = \"Z\"", "upAxis = \"Y\"")).unwrap();
    for (a, b) in z_up.iter().zip(&y_up) {
        for (p, q) in a.points.iter().zip(&b.points) {
            assert_eq!(*p, Vec3::new(q.x, q.z, -q.y));
        }
    }
    // Blender's hair grows along +Z from the plane z = 0: after the turn, along +Y.
    assert!(z_up.iter().all(|s| s.points[0].y.abs() < 0.5 && s.points.last().unwrap().y > s.points[0].y + 1.0));
    let e = usd_text("x.usda", &text.replace("upAxis = \"Z\"", "upAxis = \"X\"")).unwrap_err();
    assert!(e.contains("x.usda") && e.contains("upAxis"), "{e}");
}

const SAMPLED: &str = r#"#usda 1.0
(
    metersPerUnit = 0.01
)
def Xform "groom"
{
    double3 xformOp:translate = (10, 0, 0)
    uniform token[] xformOpOrder = ["xformOp:translate"]
    def BasisCurves "hair"
    {
        uniform token type = "cubic"
        uniform token basis = "catmullRom"
        uniform token wrap = "WRAP"
        int[] curveVertexCounts = [4]
        point3f[] points.timeSamples = {
            3: [(0, 0, 3), (1, 0, 3), (1, 1, 3), (0, 1, 3)],
            1: [(0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)],
        }
        float[] widths = [0.5] (interpolation = "constant")
    }
}
"#;

#[test]
fn usd_time_samples_transforms_catmull_rom_and_wrap() {
    let open = usd_text("s.usda", &SAMPLED.replace("WRAP", "nonperiodic")).unwrap();
    assert_eq!(open.len(), 1);
    let p = &open[0].points;
    // Catmull-Rom runs through its inner points: (1,0) to (1,1), at the earliest sample (z = 1),
    // moved by the parent's translate.
    assert_eq!((p[0], p[p.len() - 1]), (Vec3::new(11.0, 0.0, 1.0), Vec3::new(11.0, 1.0, 1.0)));
    assert!(open[0].radii.as_ref().unwrap().iter().all(|&r| r == 0.25));
    let closed = usd_text("s.usda", &SAMPLED.replace("WRAP", "periodic")).unwrap();
    let c = &closed[0].points;
    assert!(c.len() > p.len() && c[0] == c[c.len() - 1], "periodic: four segments, closed");
    let pinned = usd_text("s.usda", &SAMPLED.replace("WRAP", "pinned")).unwrap();
    let q = &pinned[0].points;
    assert_eq!((q[0], q[q.len() - 1]), (Vec3::new(10.0, 0.0, 1.0), Vec3::new(10.0, 1.0, 1.0)), "pinned: end to end");
    let e = usd_text("s.usda", SAMPLED).unwrap_err();
    assert!(e.contains("s.usda") && e.contains("WRAP"), "an unknown wrap is an error: {e}");
    let good = SAMPLED.replace("WRAP", "nonperiodic");
    let r = import::import_bytes(
        std::path::Path::new("s.usda"),
        good.as_bytes(),
        HairFormat::Usd,
        &mut |_: &Strand| Ok(()),
    );
    assert_eq!(r.unwrap().meters_per_unit, Some(0.01));
}

#[test]
fn a_usdz_package_reads_like_its_layer() {
    let dir = tempfile::tempdir().unwrap();
    for layer in [CURVES[1].0, CURVES[3].0] {
        let bytes = std::fs::read(data(layer)).unwrap();
        let name = std::path::Path::new(layer).file_name().unwrap().to_str().unwrap();
        let mut zip = openusd::usdz::ArchiveWriter::new(std::io::Cursor::new(Vec::new()));
        zip.add_layer(name, &bytes).unwrap();
        let usdz = dir.path().join("hair.usdz");
        std::fs::write(&usdz, zip.finish().unwrap().into_inner()).unwrap();
        assert_eq!(import::detect(&usdz).unwrap(), HairFormat::Usd);
        assert_eq!(read_all(&usdz, HairFormat::Usd).0, read_all(&data(layer), HairFormat::Usd).0, "{layer}");
    }
}

#[test]
fn bad_usd_curves_are_errors_naming_the_file_and_the_prim() {
    let good = SAMPLED.replace("WRAP", "nonperiodic");
    for (from, to, want) in [
        ("[4]", "[5]", "add up to at least 5"),
        ("[4]", "[-4]", "negative"),
        ("[0.5] (interpolation = \"constant\")", "[0.5, 1]", "needs 4"),
        ("[0.5]", "[-0.5]", "not a finite width"),
        ("\"catmullRom\"", "\"hermite\"", "unsupported"),
        ("\"cubic\"", "\"quadratic\"", "quadratic"),
        ("int[] curveVertexCounts", "float[] curveVertexCounts", "not int[]"),
    ] {
        let e = usd_text("b.usda", &good.replace(from, to)).unwrap_err();
        assert!(e.contains("b.usda") && e.contains("/groom/hair") && e.contains(want), "{to}: {e}");
    }
    let e = usd_text("b.usda", &good.replace("def Xform", "def Xform Xform")).unwrap_err();
    assert!(e.contains("b.usda: line 5: USD") && e.contains("Xform"), "{e}");
    let e = usd_text("b.usda", "not usd at all").unwrap_err();
    assert!(e.contains("b.usda") && e.contains("not a USD file"), "{e}");
}

#[test]
fn exported_usda_imports_back_with_the_same_counts_points_and_radii() {
    let dir = tempfile::tempdir().unwrap();
    for (file, format) in [("tressfx/sintel_hair_v4.tfx", HairFormat::TressFx4), (CURVES[0].0, HairFormat::Usd)] {
        let path = data(file);
        let (original, _) = read_all(&path, format);
        let hsf_path = dir.path().join("t.hsf");
        convert_to(&[&path], &hsf_path, Some("zstd"));
        let hsf = SegmentFile::open(&hsf_path).unwrap();
        let (decoded, bound) = decode_all(&hsf);
        let out = dir.path().join("out.usda");
        let report = export::export(&hsf, &out, ExportFormat::Usda, &Default::default()).unwrap();
        assert_eq!((report.strands, report.points), (hsf.header().strand_count, hsf.header().point_count));
        assert_eq!(import::detect(&out).unwrap(), HairFormat::Usd);
        let (back, r) = read_all(&out, HairFormat::Usd);
        assert_eq!(
            (r.strands, r.points),
            (original.len() as u64, original.iter().map(|s| s.points.len() as u64).sum())
        );
        assert_eq!(back, decoded, "{file}: exactly the decoded points and radii (widths = 2 · radius)");
        match_strands(&original, &back, bound);
    }
}

/// Every hair file of `data/` (but the Alembic file whose points are uninitialised
/// memory, as its README row says), rendered as `hairblend render FILE` renders
/// it — converted through the cache, no camera, no lights: the framed camera and
/// the default rig — at 256²: the hair covers 5–80 % of the image (pixels whose
/// hair alpha is at least 1/255, visible in an 8-bit preview) — all but
/// `cortex_curves.abc`, whose three test curves (a 2-point line, a 4-point
/// B-spline, an 11-point circle, in a flat box) cover 1.3 % at the rule's thickest
/// radius, a 200th of the box diagonal (3.6 % at a 50th, which turns the 10-strand
/// Blender files into ropes: rejected); every segment is in view; the image is
/// finite.
#[test]
fn every_real_hair_file_renders_framed_and_lit_without_a_scene() {
    let files = [
        "usc/harolongo.data",
        "cyhair/harolongo.hair",
        "cyhair/ratboy_mohawk.hair",
        "tressfx/Ratboy_mohawk_v4.tfx",
        "tressfx/sintel_hair_v4.tfx",
        "tressfx/TestHair1_v3.tfx",
        "tressfx/ponytail_back_v3.tfx",
        "tressfx/ponytail_front_top_v3.tfx",
        "tressfx/ponytail_side_v3.tfx",
        "tressfx/ponytail_tail_v3.tfx",
        "tressfx_ascii/ruby_short_hair_16_guide.tfx",
        "tressfx_ascii/ruby_long_hair_16_guide.tfx",
        "usd/arnoldusd_test0189_houdini_hair_linear.usda",
        "usd/derived_arnoldusd_test0189_houdini_hair_linear.usdc",
        "usd/openusd_BasisCurves3_bezier.usda",
        "usd/tinyusdz_curves-blender-2.93.usdc",
        "usd/tinyusdz_hair-blender-2.83.usda",
        "usd/tinyusdz_hair-blender-2.83.usdc",
        "alembic/cortex_curves.abc",
    ];
    let dir = tempfile::tempdir().unwrap();
    let mut report = Vec::new();
    for rel in files {
        let (file, converted) =
            hairblend::scene::hair_cache::open(&data(rel), dir.path(), &Default::default()).unwrap();
        let chosen = match converted {
            Some(hairblend::scene::Notice::Converted { radius, .. }) => radius,
            other => panic!("{rel}: converted into the cache: {other:?}"),
        };
        let scene_text = format!("[camera]\nwidth = 256\nheight = 256\n[[hair]]\nfile = {:?}\n", file.path());
        let animated = hairblend::scene::parse_sequence(&scene_text, &dir.path().join("scene.toml")).unwrap();
        let framed = animated.notices().iter().any(|n| matches!(n, hairblend::scene::Notice::FramedCamera { .. }));
        let lit = animated.notices().iter().any(|n| matches!(n, hairblend::scene::Notice::DefaultLights { .. }));
        assert!(framed && lit, "{rel}: {:?}", animated.notices());
        let (frame, stats) = render(animated.base());
        let covered =
            frame.hair_alpha.iter().filter(|&&a| a >= 1.0 / 255.0).count() as f64 / frame.hair_alpha.len() as f64;
        let h = file.header();
        let diagonal = (h.bounds.max - h.bounds.min).length();
        if let Some(r) = chosen {
            // A radius the converter chose: the rule's, within its bounds of the box.
            let ratio = f64::from(r / diagonal);
            let (lo, hi) = (hairblend::ingest::convert::AUTO_RADIUS_MIN, hairblend::ingest::convert::AUTO_RADIUS_MAX);
            assert!(ratio >= lo * 0.999 && ratio <= hi * 1.001, "{rel}: radius {r} is {ratio:.2e} of {diagonal}");
            assert_eq!(h.max_radius, r);
        }
        report.push(format!(
            "{rel}: {:.1} % covered, radius {:.2e} of the diagonal, {} segments drawn",
            covered * 100.0,
            h.max_radius / diagonal,
            stats.project.segments_drawn
        ));
        assert!(stats.project.segments_drawn == h.segment_count, "{rel}: the framed camera sees every segment");
        assert!(frame.rgba.iter().all(|p| p.iter().all(|c| c.is_finite())));
        let least = if rel.ends_with("cortex_curves.abc") { 0.01 } else { 0.05 };
        assert!((least..=0.8).contains(&covered), "{}", report.join("\n"));
    }
    println!("{}", report.join("\n"));
}
