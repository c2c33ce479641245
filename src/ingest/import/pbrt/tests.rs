//! Synthetic pbrt scenes: tessellation, widths, bases, degrees and errors.

use super::*;
use crate::ingest::import::{HairFormat, ImportReport, import_bytes};

fn parse(text: &str) -> Result<(Vec<Strand>, ImportReport), ImportError> {
    let mut got = Vec::new();
    let r = import_bytes(Path::new("s.pbrt"), text.as_bytes(), HairFormat::Pbrt, &mut |s: &Strand| {
        got.push(s.clone());
        Ok(())
    })?;
    Ok((got, r))
}

#[test]
fn a_straight_bezier_is_one_segment() {
    let (s, _) = parse("Shape \"curve\" \"point P\" [0 0 0 0 1 0 0 2 0 0 3 0] \"float width\" [0.2]").unwrap();
    assert_eq!(s.len(), 1);
    assert_eq!(s[0].points, vec![Vec3::ZERO, Vec3::new(0.0, 3.0, 0.0)]);
    assert_eq!(s[0].radii.as_deref(), Some(&[0.1, 0.1][..]), "radius = width / 2");
}

#[test]
fn a_curved_bezier_is_more_segments_with_points_on_the_curve() {
    // A quarter circle of radius 1 (the usual 0.5523 handle length).
    let k = 0.552_284_8;
    let text = format!(
        "Shape \"curve\" \"point3 P\" [1 0 0  1 {k} 0  {k} 1 0  0 1 0] \"float width0\" 0.4 \"float width1\" 0"
    );
    let (s, _) = parse(&text).unwrap();
    let pts = &s[0].points;
    assert!(pts.len() > 8, "{} points", pts.len());
    for p in pts {
        assert!((p.length() - 1.0).abs() < 1e-3, "{p} lies on the unit circle");
    }
    let chord_error = pts.windows(2).map(|w| 1.0 - ((w[0] + w[1]) * 0.5).length()).fold(0.0f32, f32::max);
    assert!(chord_error < 0.01, "flat pieces: sagitta {chord_error}");
    let r = s[0].radii.as_ref().unwrap();
    assert!((r[0] - 0.2).abs() < 1e-6 && r[r.len() - 1].abs() < 1e-6, "widths interpolate along the curve");
    assert!(r.windows(2).all(|w| w[1] <= w[0]));
}

#[test]
fn multi_segment_curves_join_into_one_strand() {
    let text = "Shape \"curve\" \"point P\" [0 0 0 0 1 0 0 2 0 0 3 0  0 4 0 0 5 0 0 6 0]";
    let (s, _) = parse(text).unwrap();
    assert_eq!(s.len(), 1);
    assert_eq!(s[0].points.len(), 3, "two straight segments share their middle point");
    assert_eq!(s[0].radii, None, "no width: the converter's default applies");
}

#[test]
fn bspline_and_quadratic_curves_convert() {
    let text = "Shape \"curve\" \"string basis\" \"bspline\" \"point P\" [0 0 0 0 1 0 0 2 0 0 3 0 0 4 0]";
    let (s, _) = parse(text).unwrap();
    let p = &s[0].points;
    assert!((p[0] - Vec3::new(0.0, 1.0, 0.0)).length() < 1e-6, "a B-spline starts near its second point");
    assert!((p[p.len() - 1] - Vec3::new(0.0, 3.0, 0.0)).length() < 1e-6);
    let text = "Shape \"curve\" \"integer degree\" [2] \"point P\" [0 0 0 1 1 0 2 0 0]";
    let (s, _) = parse(text).unwrap();
    let top = s[0].points.iter().map(|p| p.y).fold(0.0f32, f32::max);
    assert!((top - 0.5).abs() < 0.01, "the quadratic's apex is at y = 0.5, got {top}");
}

#[test]
fn other_directives_and_shapes_are_skipped() {
    let text = "# scene\nLookAt 0 0 5  0 0 0  0 1 0\nCamera \"perspective\" \"float fov\" 45\nWorldBegin\n\
        AttributeBegin\n  Material \"hair\" \"float eumelanin\" 1.3 \"bool x\" true\n\
        Shape \"trianglemesh\" \"point3 P\" [0 0 0 1 0 0 0 1 0] \"integer indices\" [0 1 2]\n\
        Shape \"curve\" \"string type\" \"cylinder\" \"point P\" [0 0 0 0 1 0 0 2 0 0 3 0] \"float width\" 0.1\n\
        Shape \"curve\" \"string type\" \"ribbon\" \"normal N\" [0 0 1 0 0 1] \"point P\" [1 0 0 1 1 0 1 2 0 1 3 0]\n\
        AttributeEnd\n";
    let (s, r) = parse(text).unwrap();
    assert_eq!((s.len(), r.strands), (2, 2));
    assert_eq!(s[1].points[0].x, 1.0);
}

#[test]
fn bad_curves_are_errors_naming_the_line() {
    for (text, want) in [
        ("WorldBegin\nShape \"curve\" \"point P\" [0 0 0 1 1 1 2 2 2 3 3 3 4 4 4]", "line 2"),
        ("Shape \"curve\" \"point P\" [0 0 0 1 1 1 2 2 2 3 3 nan]", "line 1"),
        ("\n\nShape \"curve\" \"point P\" [0 0 0 1 1 1 2 2 2 3 3 3] \"float width\" -1", "negative"),
        ("Shape \"curve\" \"point P\" [0 0 0 1 1 1 2 2 2 3 3 3", "ends inside"),
        ("Shape \"curve\" \"float width\" 1", "P"),
        ("Shape \"curve\" \"point P\" [0 0 0 1 1 1 2 2 2 3 3 3] ]", "expected a parameter"),
        ("Shape \"curve\" \"point P\" [0 0 0 1 1 1 2 2 2 3 3 3] \"integer degree\" 4", "unsupported"),
        ("Shape \"curve\" \"point P\" [0 0 0 1 1 1 2 2 2 3 3 3] \"string basis\" \"catmull\"", "unsupported"),
        ("1 2 3", "expected a directive"),
    ] {
        let e = parse(text).unwrap_err().to_string();
        assert!(e.contains("s.pbrt") && e.contains(want), "{text:?}: {e}");
    }
}

#[test]
fn flatness_test_rejects_folded_and_curved_polygons() {
    let straight = [Vec3::ZERO, Vec3::X, Vec3::X * 2.0, Vec3::X * 3.0];
    assert!(is_flat(&straight));
    let folded = [Vec3::ZERO, Vec3::X * 5.0, Vec3::X * 2.0, Vec3::X * 3.0];
    assert!(!is_flat(&folded));
    let bent = [Vec3::ZERO, Vec3::Y, Vec3::X + Vec3::Y, Vec3::X];
    assert!(!is_flat(&bent));
    let point = [Vec3::ONE; 4];
    assert!(is_flat(&point));
}
