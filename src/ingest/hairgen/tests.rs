//! Unit tests of the generator: counts, parameter checks, geometry, determinism.

use super::*;

type Strand = (Vec<Vec3>, Vec<f32>, Option<[f32; 3]>);

fn collect(params: &HairParams) -> Vec<Strand> {
    let mut out = Vec::new();
    generate::<()>(params, &mut |p, r, c| {
        out.push((p.to_vec(), r.to_vec(), c));
        Ok(())
    })
    .unwrap();
    out
}

fn tiny() -> HairParams {
    HairParams::preset("tiny").unwrap()
}

#[test]
fn every_preset_is_valid_and_named() {
    for name in PRESET_NAMES {
        let p = HairParams::preset(name).unwrap_or_else(|| panic!("preset {name}"));
        p.validate().unwrap_or_else(|e| panic!("preset {name}: {e}"));
    }
    assert_eq!(HairParams::preset("nope"), None);
    assert_eq!(HairParams::default(), HairParams::preset("default").unwrap());
    let (strands, _, _) = HairParams::default().totals();
    assert!((20_000..=40_000).contains(&strands));
}

#[test]
fn paper_segments_are_spread_evenly_and_sum_exactly() {
    let p = HairParams::preset("paper").unwrap();
    let counts: Vec<u64> = (0..p.strands).map(|i| p.segments_of(i)).collect();
    assert_eq!(counts.iter().sum::<u64>(), PAPER_SEGMENTS);
    assert_eq!(counts.iter().filter(|&&c| c == 8).count(), 99_070);
    assert_eq!(counts.iter().filter(|&&c| c == 7).count(), 2_538);
    // Evenly by index: every run of 100 strands holds 97 to 98 of the 8-segment ones.
    for run in counts.chunks(100).filter(|r| r.len() == 100) {
        let eights = run.iter().filter(|&&c| c == 8).count();
        assert!((97..=98).contains(&eights), "{eights}");
    }
    assert_eq!(p.totals(), (PAPER_STRANDS, PAPER_SEGMENTS + PAPER_STRANDS, PAPER_SEGMENTS));
}

#[test]
fn segments_total_is_exact_for_awkward_counts() {
    for (strands, total) in [(1, 1), (3, 10), (7, 7), (1000, 1001), (1000, 1999), (13, 1_000_003)] {
        let p = HairParams { strands, segments_total: Some(total), ..tiny() };
        let sum: u64 = (0..strands).map(|i| p.segments_of(i)).sum();
        assert_eq!(sum, total, "{strands} strands, {total} segments");
        let report = generate::<()>(&p, &mut |pts, _, _| {
            assert!(pts.len() >= 2);
            Ok(())
        })
        .unwrap();
        assert_eq!((report.strands, report.segments), (strands, total));
    }
}

#[test]
fn validate_names_the_bad_field() {
    let cases: Vec<(&str, HairParams)> = vec![
        ("strands", HairParams { strands: 0, ..tiny() }),
        ("points_per_strand", HairParams { points_per_strand: 1, ..tiny() }),
        ("segments_total", HairParams { segments_total: Some(10), ..tiny() }),
        ("segments_total", HairParams { strands: 1, segments_total: Some(1 << 40), ..tiny() }),
        ("segments_total", HairParams { strands: 1 << 62, segments_total: Some(u64::MAX), ..tiny() }),
        ("strands", HairParams { strands: u64::MAX, points_per_strand: 3, ..tiny() }),
        ("head_center", HairParams { head_center: [0.0, f32::NAN, 0.0], ..tiny() }),
        ("head_radii", HairParams { head_radii: [0.1, 0.0, 0.1], ..tiny() }),
        ("scalp_max_polar_deg", HairParams { scalp_max_polar_deg: 200.0, ..tiny() }),
        ("scalp_max_polar_deg", HairParams { scalp_min_polar_deg: 50.0, scalp_max_polar_deg: 40.0, ..tiny() }),
        ("scalp_min_polar_deg", HairParams { scalp_min_polar_deg: -1.0, ..tiny() }),
        ("length", HairParams { length: 0.0, ..tiny() }),
        ("length_jitter", HairParams { length_jitter: 1.0, ..tiny() }),
        ("radius", HairParams { radius: -1.0, ..tiny() }),
        ("tip_radius_scale", HairParams { tip_radius_scale: f32::INFINITY, ..tiny() }),
        ("wave_amplitude", HairParams { wave_amplitude: -0.1, ..tiny() }),
        ("gravity", HairParams { gravity: f32::NAN, ..tiny() }),
        ("colour", HairParams { colour: Some([0.1, -0.2, 0.3]), ..tiny() }),
        ("colour", HairParams { colour: Some([0.1, f32::NAN, 0.3]), ..tiny() }),
        ("colour_jitter", HairParams { colour_jitter: 2.0, ..tiny() }),
    ];
    for (field, p) in cases {
        let e = p.validate().expect_err(field);
        assert_eq!(e.field, field, "{e}");
        let sink_called = std::cell::Cell::new(false);
        let r = generate::<()>(&p, &mut |_, _, _| {
            sink_called.set(true);
            Ok(())
        });
        assert!(matches!(r, Err(GenError::Params(_))) && !sink_called.get(), "{field}");
    }
}

#[test]
fn generate_reuses_one_pair_of_buffers() {
    // No allocation per strand: every strand arrives in the same two buffers.
    let p = HairParams { segments_total: Some(300 * 7 + 150), ..tiny() };
    let mut first: Option<(*const Vec3, *const f32)> = None;
    generate::<()>(&p, &mut |pts, r, _| {
        let here = (pts.as_ptr(), r.as_ptr());
        assert_eq!(*first.get_or_insert(here), here, "strand buffers were reallocated");
        Ok(())
    })
    .unwrap();
}

#[test]
fn parallel_generation_gives_the_same_calls_in_the_same_order() {
    let p = HairParams { strands: 5000, segments_total: Some(5000 * 9 + 1234), style: Style::Wavy, ..tiny() };
    let want = collect(&p);
    for threads in [1, 3] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let mut got = Vec::new();
        let report = pool
            .install(|| {
                generate_parallel::<()>(&p, &mut |pts, r, c| {
                    got.push((pts.to_vec(), r.to_vec(), c));
                    Ok(())
                })
            })
            .unwrap();
        assert!(got == want, "{threads} threads");
        assert_eq!((report.strands, report.segments), (5000, 5000 * 9 + 1234));
    }
    let mut seen = 0;
    let r = generate_parallel(&p, &mut |_, _, _| {
        seen += 1;
        if seen == 3000 { Err("full") } else { Ok(()) }
    });
    assert!(matches!(r, Err(GenError::Sink("full"))) && seen == 3000);
}

#[test]
fn sink_errors_stop_generation() {
    let mut seen = 0;
    let r = generate(&tiny(), &mut |_, _, _| {
        seen += 1;
        if seen == 5 { Err("full") } else { Ok(()) }
    });
    assert!(matches!(r, Err(GenError::Sink("full"))));
    assert_eq!(seen, 5);
}

#[test]
fn points_are_finite_outside_the_head_and_rooted_on_the_cap() {
    let shapes = [
        tiny(),
        HairParams { style: Style::Curly, wave_amplitude: 0.02, head_center: [0.3, 1.5, -0.2], ..tiny() },
        HairParams { head_radii: [0.07, 0.12, 0.09], scalp_min_polar_deg: 20.0, gravity: 3.0, ..tiny() },
        HairParams { gravity: 0.0, jitter: 2.0, scalp_max_polar_deg: 180.0, ..tiny() },
    ];
    for p in shapes {
        let (c, r) = (Vec3::from(p.head_center), Vec3::from(p.head_radii));
        for (pts, _, _) in collect(&p) {
            let root = (pts[0] - c) / r;
            assert!((root.length() - 1.0).abs() < 1e-5, "root off the scalp: {root}");
            let polar = root.normalize().y.clamp(-1.0, 1.0).acos().to_degrees();
            assert!(polar >= p.scalp_min_polar_deg - 1e-2 && polar <= p.scalp_max_polar_deg + 1e-2, "{polar}");
            for q in &pts[1..] {
                assert!(q.is_finite());
                assert!(((*q - c) / r).length() >= 1.0 + SHELL_MIN * 0.5, "point inside the head: {q}");
            }
        }
    }
}

#[test]
fn gravity_pulls_tips_below_roots() {
    let mean_drop = |gravity| {
        let strands = collect(&HairParams { gravity, ..tiny() });
        strands.iter().map(|(p, _, _)| p[0].y - p[p.len() - 1].y).sum::<f32>() / strands.len() as f32
    };
    let (none, some, strong) = (mean_drop(0.0), mean_drop(0.5), mean_drop(1.0));
    assert!(none < some && some < strong, "{none} {some} {strong}");
    assert!(strong > 0.05, "tips should hang well below the roots: {strong}");
}

#[test]
fn without_gravity_strands_stick_straight_out_along_the_normal() {
    let p = HairParams { gravity: 0.0, jitter: 0.0, style: Style::Straight, ..tiny() };
    let r = Vec3::from(p.head_radii);
    for (pts, _, _) in collect(&p) {
        let normal = (pts[0] / (r * r)).normalize();
        let along = (pts[pts.len() - 1] - pts[0]).normalize();
        assert!(along.dot(normal) > 0.9999, "{along} vs {normal}");
    }
}

#[test]
fn radius_is_the_parameter_at_the_root_and_tapers_to_the_tip() {
    let p = HairParams { radius: 3.5e-5, tip_radius_scale: 0.25, ..tiny() };
    for (pts, radii, _) in collect(&p) {
        assert_eq!(radii.len(), pts.len());
        assert_eq!(radii[0], 3.5e-5);
        assert!((radii[radii.len() - 1] - 3.5e-5 * 0.25).abs() < 1e-10);
        assert!(radii.windows(2).all(|w| w[1] <= w[0]));
    }
}

#[test]
fn colour_is_absent_or_varies_within_the_jitter() {
    assert!(collect(&HairParams { colour: None, ..tiny() }).iter().all(|s| s.2.is_none()));
    let base = [0.4, 0.2, 0.1];
    let strands = collect(&HairParams { colour: Some(base), colour_jitter: 0.2, ..tiny() });
    let colours: Vec<[f32; 3]> = strands.iter().map(|s| s.2.unwrap()).collect();
    for c in &colours {
        for k in 0..3 {
            assert!(c[k] >= base[k] * 0.74 && c[k] <= base[k] * 1.28, "{c:?}");
        }
    }
    assert!(colours.iter().any(|c| c != &colours[0]));
}

#[test]
fn same_seed_same_strands_and_another_seed_others() {
    let p = HairParams { style: Style::Curly, ..tiny() };
    assert_eq!(collect(&p), collect(&p));
    let other = collect(&HairParams { seed: p.seed + 1, ..p.clone() });
    assert_ne!(collect(&p), other);
}

#[test]
fn lengths_follow_the_parameter() {
    let p = HairParams { gravity: 0.0, jitter: 0.0, length_jitter: 0.2, length: 0.3, ..tiny() };
    let lengths: Vec<f32> =
        collect(&p).iter().map(|(pts, _, _)| pts.windows(2).map(|w| w[0].distance(w[1])).sum()).collect();
    let mean = lengths.iter().sum::<f32>() / lengths.len() as f32;
    assert!((mean - 0.3).abs() < 0.01, "{mean}");
    assert!(lengths.iter().all(|&l| (0.3 * 0.8 - 1e-3..=0.3 * 1.2 + 0.01).contains(&l)));
}

#[test]
fn params_deserialize_over_the_default_preset() {
    let p: HairParams = toml::from_str("strands = 12\nstyle = \"curly\"\ncolour = [0.1, 0.2, 0.3]").unwrap();
    assert_eq!(
        p,
        HairParams { strands: 12, style: Style::Curly, colour: Some([0.1, 0.2, 0.3]), ..HairParams::default() }
    );
    assert!(toml::from_str::<HairParams>("strandz = 12").is_err());
    assert!(toml::from_str::<HairParams>("style = \"Curly\"").is_err());
}
