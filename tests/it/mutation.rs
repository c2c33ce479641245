//! Mutation tests: every importer, on a small valid file of its format, with bit
//! flips at many offsets and truncations at many lengths. Each result must be `Ok`
//! or `Err`: a panic (index out of range, overflow, failed allocation) fails the
//! test. The strands that do come out are pushed through the segment file writer,
//! so its checks are exercised by the same inputs.
//!
//! Then the seeded in-tree fuzz test: every target of `hairblend::fuzz` (each
//! importer, the segment file reader, the scene parser, the OBJ mesh reader) on
//! [`FUZZ_RUNS`] mutants of its seeds, from a fixed seed, so CI runs the same
//! inputs every time; and the inputs the long `cargo fuzz` runs found, as
//! regression tests (`fuzz/README.md`).

use crate::common;

use common::data;
use glam::Vec3;
use hairblend::fuzz::seeds::{hair, helix_strands};
use hairblend::fuzz::{self, SceneSandbox, Target};
use hairblend::ingest::import::{self, HairFormat, ImportError, Strand};
use std::cell::RefCell;
use std::path::Path;

/// Imports `bytes` into an in-memory segment file; `Ok` or `Err`, never a panic.
fn run(format: HairFormat, bytes: &[u8]) -> Result<u64, ImportError> {
    fuzz::import_into_segment_file(Path::new("m"), format, bytes)
}

/// Applies truncations and bit flips to `valid`, which must import with `strands` strands.
fn mutate(format: HairFormat, valid: &[u8], strands: u64) {
    assert_eq!(run(format, valid).unwrap_or_else(|e| panic!("{format:?}: {e}")), strands, "{format:?}");
    let step = (valid.len() / 1500).max(1);
    for len in (0..valid.len()).step_by(step) {
        let _ = run(format, &valid[..len]);
    }
    let mut b = valid.to_vec();
    for at in (0..valid.len()).step_by(step) {
        for bit in [0u8, 2, 5, 7] {
            b[at] ^= 1 << bit;
            let _ = run(format, &b);
            b[at] ^= 1 << bit;
        }
        // Whole-byte replacements that text parsers care about.
        for v in [0u8, b'\n', b'-', b'.', 0xff, b'e'] {
            let old = b[at];
            b[at] = v;
            let _ = run(format, &b);
            b[at] = old;
        }
    }
}

/// A cut-down real USC file: its first `n` strands.
fn usc_prefix(n: usize) -> Vec<u8> {
    let all = std::fs::read(data("usc/harolongo.data")).unwrap();
    let mut at = 4;
    for _ in 0..n {
        let k = i32::from_le_bytes(all[at..at + 4].try_into().unwrap()) as usize;
        at += 4 + 12 * k;
    }
    let mut out = (n as i32).to_le_bytes().to_vec();
    out.extend_from_slice(&all[4..at]);
    out
}

/// A cut-down real TressFX binary file: its first `n` strands.
fn tressfx_prefix(file: &str, offset_at: usize, stride: usize, n: u32) -> Vec<u8> {
    let all = std::fs::read(data(file)).unwrap();
    let per = u32::from_le_bytes(all[8..12].try_into().unwrap()) as usize;
    let offset = u32::from_le_bytes(all[offset_at..offset_at + 4].try_into().unwrap()) as usize;
    let mut out = all[..offset + n as usize * per * stride * 4].to_vec();
    out[4..8].copy_from_slice(&n.to_le_bytes());
    out
}

/// A cut-down real TressFX ASCII file: its header and first `n` strands.
fn ascii_prefix(n: usize) -> Vec<u8> {
    let text = std::fs::read_to_string(data("tressfx_ascii/ruby_short_hair_16_guide.tfx")).unwrap();
    let cut = text.find(&format!("strand {n} ")).unwrap();
    text[..cut].replace("numStrands 1867", &format!("numStrands {n}")).into_bytes()
}

#[test]
fn usc_mutations() {
    mutate(HairFormat::Usc, &usc_prefix(12), 12);
}

#[test]
fn tressfx_binary_mutations() {
    mutate(HairFormat::TressFx3, &tressfx_prefix("tressfx/ponytail_tail_v3.tfx", 144, 3, 4), 4);
    mutate(HairFormat::TressFx4, &tressfx_prefix("tressfx/sintel_hair_v4.tfx", 12, 4, 3), 3);
}

#[test]
fn tressfx_ascii_mutations() {
    mutate(HairFormat::TressFxAscii, &ascii_prefix(4), 4);
}

#[test]
fn hair_mutations_with_every_flag_combination() {
    let strands = helix_strands(3, 5);
    for flags in (0u32..32).filter(|f| f & 2 != 0) {
        mutate(HairFormat::CyHair, &hair(flags, &strands), 3);
    }
    // A flags-0x3 file with real geometry, as in the data set.
    let (real, _) = common::read_all(&data("cyhair/ratboy_mohawk.hair"), HairFormat::CyHair);
    let real: Vec<Vec<Vec3>> = real.into_iter().take(3).map(|s| s.points).collect();
    mutate(HairFormat::CyHair, &hair(3, &real), 3);
}

#[test]
fn obj_mutations() {
    let text = "# polylines\nv 0 0 0\nv 0 1 0\nv 0 2 0.5\nvt 0 0\nl 1 2 3\no second\n\
        v 1 0 0\nv 1 1 0\nv 1 2 0\nl -3/1 -2/1 -1/1\nv 2 0 0\nv 2 1 0\nl 7 8\nl 8 1\nf 1 2 3\n";
    mutate(HairFormat::Obj, text.as_bytes(), 3);
}

#[test]
fn pbrt_mutations() {
    let text = "# curves\nLookAt 0 0 5 0 0 0 0 1 0\nWorldBegin\nAttributeBegin\n\
        Material \"hair\" \"float eumelanin\" [ 1.3 ]\n\
        Shape \"curve\" \"string type\" [ \"cylinder\" ] \"point3 P\" [ 0 0 0 0.5 1 0 -0.5 2 0 0 3 0 ] \"float width0\" [ 0.02 ] \"float width1\" [ 0.01 ]\n\
        Shape \"curve\" \"string basis\" \"bspline\" \"point P\" [ 1 0 0 1.5 1 0 0.5 2 0 1 3 0 1 4 1 ] \"float width\" 0.01\n\
        Shape \"curve\" \"integer degree\" 2 \"point P\" [ 2 0 0 3 1 0 2 2 0 ] \"string type\" \"flat\"\n\
        Shape \"trianglemesh\" \"point3 P\" [ 0 0 0 1 0 0 0 1 0 ] \"integer indices\" [ 0 1 2 ]\n\
        AttributeEnd\n";
    mutate(HairFormat::Pbrt, text.as_bytes(), 3);
}

#[test]
fn mitsuba_mutations() {
    let text = "# x y z radius\n0 0 0 0.01\n0 1 0 0.01\n0 2 0.5 0.005\n\n1 0 0\n1 1 0\n\n\n2,0,0,0.1\n2,1,0,0.1\n";
    mutate(HairFormat::Mitsuba, text.as_bytes(), 3);
}

#[test]
fn usd_mutations() {
    // Blender's hair as text and as a crate file: 10 cubic B-spline curves each.
    for file in ["usd/tinyusdz_hair-blender-2.83.usda", "usd/tinyusdz_hair-blender-2.83.usdc"] {
        mutate(HairFormat::Usd, &std::fs::read(data(file)).unwrap(), 10);
    }
}

#[test]
fn a_usd_array_marked_inlined_is_refused_before_openusd_reads_it() {
    // One bit of the crate file's compressed field values: a token becomes an
    // "inlined array", whose payload openusd's release build takes for an offset.
    let mut bytes = std::fs::read(data("usd/tinyusdz_hair-blender-2.83.usdc")).unwrap();
    bytes[2618] ^= 0x80;
    let e = run(HairFormat::Usd, &bytes).unwrap_err().to_string();
    assert!(e.contains("marked both an array and inlined"), "{e}");
}

#[test]
fn a_usdz_package_imports_from_memory_under_any_name() {
    // openusd opens a usdz root as `ROOT.usdz[FIRST]` through its resolver, whose
    // default reads ROOT from disk: bytes from memory (the fuzz harness, a file
    // renamed `.usd`) must be served their first entry from memory instead.
    let usdc = std::fs::read(data("usd/tinyusdz_hair-blender-2.83.usdc")).unwrap();
    let package = fuzz::seeds::usdz("hair.usdc", &usdc);
    assert_eq!(run(HairFormat::Usd, &package).unwrap_or_else(|e| panic!("{e}")), 10);
    mutate(HairFormat::Usd, &package, 10);
}

#[test]
fn alembic_mutations() {
    mutate(HairFormat::Alembic, &std::fs::read(data("alembic/cortex_curves.abc")).unwrap(), 3);
    mutate(HairFormat::Alembic, &std::fs::read(data("alembic/alembic_pybind_curves1.abc")).unwrap(), 2);
}

#[test]
fn a_file_without_newlines_is_an_error_not_an_allocation() {
    let long = vec![b'1'; hairblend::ingest::import::MAX_LINE * 2];
    for format in [HairFormat::Mitsuba, HairFormat::Obj, HairFormat::TressFxAscii, HairFormat::Pbrt] {
        let e = run(format, &long).unwrap_err().to_string();
        assert!(e.contains("longer than"), "{format:?}: {e}");
    }
}

/// Executions per target in the seeded fuzz test: a short, fixed budget (the
/// long runs are `cargo fuzz`'s, see `fuzz/README.md`).
const FUZZ_RUNS: u64 = 10_000;

/// Runs the seeded fuzzer on `target`: every seed must be accepted, no mutant
/// may panic (the panic names the execution and the input).
fn seeded_fuzz(target: Target) {
    let data_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("data");
    let seeds = fuzz::seeds::seeds(target, &data_dir).unwrap();
    let sandbox_dir = tempfile::tempdir().unwrap();
    let sandbox = SceneSandbox::new(sandbox_dir.path()).unwrap();
    let run = |d: &[u8]| if target == Target::Scene { sandbox.run(d) } else { target.run(d) };
    for (i, seed) in seeds.iter().enumerate() {
        assert!(run(seed), "{}: seed {i} is not accepted", target.name());
    }
    let last = RefCell::new((0u64, Vec::new()));
    let record = |n: u64, d: &[u8]| *last.borrow_mut() = (n, d.to_vec());
    // The seed of the mutator differs per target, and is fixed.
    let seed = target.name().bytes().fold(14u64, |h, b| h.wrapping_mul(31).wrapping_add(u64::from(b)));
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        fuzz::campaign(&seeds, FUZZ_RUNS, seed, 16_384, record, run)
    }));
    let c = outcome.unwrap_or_else(|_| {
        let (n, input) = &*last.borrow();
        panic!(
            "{}: execution {n} (seed {seed}) panicked on input {:?}",
            target.name(),
            input.escape_ascii().to_string()
        )
    });
    assert_eq!(c.executions, FUZZ_RUNS);
    println!("{}: {} executions, {} accepted", target.name(), c.executions, c.accepted);
}

macro_rules! seeded_fuzz_tests {
    ($($name:ident: $target:expr,)*) => {
        $(
            #[test]
            fn $name() {
                seeded_fuzz($target);
            }
        )*
        /// The targets the tests above fuzz.
        const SEEDED_FUZZ_TARGETS: &[Target] = &[$($target),*];
    };
}

seeded_fuzz_tests! {
    seeded_fuzz_import_tressfx_ascii: Target::Import(HairFormat::TressFxAscii),
    seeded_fuzz_import_tressfx3: Target::Import(HairFormat::TressFx3),
    seeded_fuzz_import_tressfx4: Target::Import(HairFormat::TressFx4),
    seeded_fuzz_import_hair: Target::Import(HairFormat::CyHair),
    seeded_fuzz_import_usc: Target::Import(HairFormat::Usc),
    seeded_fuzz_import_obj: Target::Import(HairFormat::Obj),
    seeded_fuzz_import_pbrt: Target::Import(HairFormat::Pbrt),
    seeded_fuzz_import_mitsuba: Target::Import(HairFormat::Mitsuba),
    seeded_fuzz_import_usd: Target::Import(HairFormat::Usd),
    seeded_fuzz_import_alembic: Target::Import(HairFormat::Alembic),
    seeded_fuzz_segment_file: Target::SegmentFile,
    seeded_fuzz_scene: Target::Scene,
    seeded_fuzz_mesh_obj: Target::MeshObj,
}

#[test]
fn every_fuzz_target_has_a_seeded_test() {
    // A target added to `Target::ALL` needs a line in `seeded_fuzz_tests!`.
    assert_eq!(SEEDED_FUZZ_TARGETS, Target::ALL.as_slice());
}

/// The inputs the `cargo fuzz` runs found (`fuzz/README.md`), as libFuzzer wrote
/// them, each through its target: every one must end, in well under a second.
#[test]
fn cargo_fuzz_findings_stay_fixed() {
    let found: [(Target, &[u8]); 4] = [
        (
            Target::Import(HairFormat::TressFx3),
            include_bytes!("../fuzz_regressions/import_tressfx3-timeout-strands-of-no-points"),
        ),
        (
            Target::Import(HairFormat::TressFx4),
            include_bytes!("../fuzz_regressions/import_tressfx4-timeout-strands-of-no-points"),
        ),
        (Target::Import(HairFormat::Usd), include_bytes!("../fuzz_regressions/import_usd-crash-usdz-offset-overflow")),
        (
            Target::Import(HairFormat::Usd),
            include_bytes!("../fuzz_regressions/import_usd-timeout-malformed-xform-op-name"),
        ),
    ];
    for (target, input) in found {
        // CPU time, which load does not stretch; and a generous bound on the wall
        // clock for work that blocks or runs elsewhere.
        let (start, cpu) = (std::time::Instant::now(), common::thread_cpu_seconds());
        target.run(input);
        let seconds = common::thread_cpu_seconds() - cpu;
        assert!(seconds < 1.0, "{}: {seconds:.1} s", target.name());
        assert!(start.elapsed().as_secs() < common::DEADLINE_SECONDS, "{}", target.name());
    }
}

#[test]
fn tressfx_strands_of_no_points_are_counted_not_looped_over() {
    // The import_tressfx3/4 timeouts: a header stating millions of strands of 0
    // points, whose points array is empty, so no file length bounds the count.
    for (format, version, offset_at, header_len) in
        [(HairFormat::TressFx3, 3.0f32, 144, 148), (HairFormat::TressFx4, 4.0, 12, 16)]
    {
        for per_strand in [0u32, 1] {
            let mut b = vec![0u8; header_len];
            b[..4].copy_from_slice(&version.to_le_bytes());
            b[4..8].copy_from_slice(&u32::MAX.to_le_bytes());
            b[8..12].copy_from_slice(&per_strand.to_le_bytes());
            b[offset_at..offset_at + 4].copy_from_slice(&(header_len as u32).to_le_bytes());
            b.extend(vec![0u8; 12 * per_strand as usize]);
            let start = common::thread_cpu_seconds();
            let r = import::import_bytes(Path::new("t.tfx"), &b, format, &mut |_: &Strand| Ok(()));
            if per_strand == 0 {
                let r = r.unwrap_or_else(|e| panic!("{format:?}: {e}"));
                assert_eq!((r.strands, r.dropped_strands), (0, u64::from(u32::MAX)), "{format:?}");
            } else {
                // One point a strand: the points array runs past the end.
                assert!(r.is_err(), "{format:?}");
            }
            assert!(common::thread_cpu_seconds() - start < 1.0, "{format:?}");
        }
    }
}

#[test]
fn a_usdc_offset_past_the_end_inside_a_usdz_is_an_error_not_an_overflow() {
    // The import_usd crash: a usdz whose crate layer states a table of contents
    // at an offset near 2^64; its place (package offset + that) overflowed.
    let usdc = std::fs::read(data("usd/tinyusdz_hair-blender-2.83.usdc")).unwrap();
    let mut package = fuzz::seeds::usdz("hair.usdc", &usdc);
    let base = package.windows(8).position(|w| w == b"PXR-USDC").unwrap();
    package[base + 16..base + 24].copy_from_slice(&(u64::MAX - 4).to_le_bytes());
    let e = run(HairFormat::Usd, &package).unwrap_err().to_string();
    assert!(e.contains("the section count") && e.contains("run past the end"), "{e}");
}

#[test]
fn a_malformed_xform_op_name_is_an_error_not_a_hang() {
    // The second import_usd finding (a timeout): an `xformOpOrder` entry that is
    // not an attribute name sent openusd up a path that never reached the root.
    let text = "#usda 1.0\ndef Xform \"A\" {\n    uniform token[] xformOpOrder = [\"xformOp:tran1, -0.8), (2\"]\n\
        def BasisCurves \"C\" {\n        uniform token type = \"linear\"\n        int[] curveVertexCounts = [2]\n\
        point3f[] points = [(0, 0, 0), (0, 1, 0)]\n    }\n}\n";
    let e = run(HairFormat::Usd, text.as_bytes()).unwrap_err().to_string();
    assert!(e.contains("/A/C") && e.contains("is not an attribute name"), "{e}");
    // Well-formed names, `!invert!` and `!resetXformStack!` still read.
    let good = text.replace("xformOp:tran1, -0.8), (2", "!resetXformStack!\", \"!invert!xformOp:translate");
    let good = good.replace(
        "uniform token[] xformOpOrder",
        "double3 xformOp:translate = (1, 2, 3)\n    uniform token[] xformOpOrder",
    );
    assert_eq!(run(HairFormat::Usd, good.as_bytes()).unwrap_or_else(|e| panic!("{e}\n{good}")), 1);
}
