//! Box-filtered coverage of a hair segment's footprint over pixels.
//!
//! Input: a segment in raster space (endpoints and half-widths in pixels) and the
//! rectangle of pixels to visit (a tile). Output: for every pixel the footprint
//! touches, the area of the pixel it covers (the paper's alpha, before clamping to
//! 1) and the parameter `t` along the segment where that coverage sits, which
//! interpolates colour and depth.
//!
//! Two regimes, both conserving the footprint's area exactly over all pixels:
//! - Hair at most [`THIN`] pixel wide (the usual case) takes the paper's formula,
//!   `projected width × length of the centre line inside the pixel`, walking the
//!   line cell by cell: a few flops per pixel.
//! - Wider hair (close-ups) is the quadrilateral `p0 ± n·h0, p1 ± n·h1` with round
//!   ends, clipped to each pixel row, then to each pixel, and the clipped polygons'
//!   areas taken: a band fully covered inside with soft edges. Every segment ends
//!   in a half-disc beyond `p1`; the first of a strand also starts in one behind
//!   `p0`, and every later one gives up the half-disc inside its start that its
//!   predecessor's end cap already covers. So a strand's segments tile the union of
//!   their capsules — the round tube the reference ray-traces: round tips, round
//!   joints with neither the wedge gap outside a bend nor a double cover inside it
//!   (but a sliver inside a sharp bend), and a strand seen end-on covers its disc.
//!   Half-discs are inscribed 24-gons (1.1 % less area than the disc). A pixel the
//!   arc of a joint crosses takes its coverage as two fragments, `c` and `a − c`,
//!   which *over* composes to `a − c·(a − c)`: up to 0.08 too little in a 3-px
//!   strand's edge row, where a cut straight across at the joint falls on a pixel
//!   boundary and loses nothing. Rejected: that straight cut (9f3e60c's flat ends)
//!   with a round join filling the wedge outside a bend and the inner overlap cut
//!   away — it needs the neighbouring segments' directions, which a 32-byte record
//!   has no room for. Measured against the reference's round tubes
//!   (`wide_strands_have_round_tips_and_joints_like_the_reference_tubes`, strands
//!   3–5 px wide, 1024 spp): hair alpha RMSE 0.0719 → 0.0099, worst pixel 1.0 →
//!   0.28 (what is left is perspective: the width r·f/z does not stretch a tube
//!   seen off the axis), summed coverage −18.7 % → −2.8 %.
//!
//! All arithmetic is relative to an integer origin near the segment, so a
//! 32,768-pixel-wide image loses no precision. Rejected alternatives: the exact
//! clip for thin hair too — it spreads a line straddling a pixel edge over both
//! pixels, which the centre-line formula gives to one, but it made the blend stage
//! of the default scene 4.7× slower (2.68 s against 0.57 s, release, 2 cores);
//! supersampling costs a multiple of the samples and is still approximate. A
//! segment seen exactly end-on has no area here (a cylinder would show a disc).

use glam::Vec2;

/// The most vertices of a [`Poly`]: a half-disc's 13 and one more per clip line.
const MAX_VERTICES: usize = 18;

/// Arc segments of a half-disc.
const ARC: usize = 12;

/// A convex polygon of at most [`MAX_VERTICES`] vertices, on the stack.
#[derive(Clone, Copy)]
struct Poly {
    v: [Vec2; MAX_VERTICES],
    n: usize,
}

impl Poly {
    fn new(points: &[Vec2]) -> Poly {
        let mut v = [Vec2::ZERO; MAX_VERTICES];
        v[..points.len()].copy_from_slice(points);
        Poly { v, n: points.len() }
    }

    /// The half-disc of radius `r` around `c` on the side `u` (unit) points to.
    fn half_disc(c: Vec2, r: f32, u: Vec2) -> Poly {
        let n = u.perp();
        let mut v = [Vec2::ZERO; MAX_VERTICES];
        for (i, p) in v.iter_mut().take(ARC + 1).enumerate() {
            let a = std::f32::consts::PI * (i as f32 / ARC as f32 - 0.5);
            *p = c + (u * a.cos() + n * a.sin()) * r;
        }
        Poly { v, n: if r > 0.0 { ARC + 1 } else { 0 } }
    }

    /// Keeps the part with `coord(axis) ≥ bound` (`keep_above`) or `≤ bound`.
    fn clip(&self, axis: usize, bound: f32, keep_above: bool) -> Poly {
        let mut out = Poly { v: [Vec2::ZERO; MAX_VERTICES], n: 0 };
        let side = |p: Vec2| {
            if keep_above { p[axis] - bound } else { bound - p[axis] }
        };
        for i in 0..self.n {
            let (a, b) = (self.v[i], self.v[(i + 1) % self.n]);
            let (da, db) = (side(a), side(b));
            if da >= 0.0 && out.n < MAX_VERTICES {
                out.v[out.n] = a;
                out.n += 1;
            }
            if (da >= 0.0) != (db >= 0.0) && out.n < MAX_VERTICES {
                let t = da / (da - db);
                let mut p = a + (b - a) * t;
                // Land exactly on the clip line despite rounding.
                p[axis] = bound;
                out.v[out.n] = p;
                out.n += 1;
            }
        }
        out
    }

    fn range(&self, axis: usize) -> (f32, f32) {
        let mut lo = f32::INFINITY;
        let mut hi = f32::NEG_INFINITY;
        for p in &self.v[..self.n] {
            lo = lo.min(p[axis]);
            hi = hi.max(p[axis]);
        }
        (lo, hi)
    }

    /// Area and area-weighted centroid.
    fn area_centroid(&self) -> (f32, Vec2) {
        if self.n < 3 {
            return (0.0, Vec2::ZERO);
        }
        let mut a2 = 0.0;
        let mut c = Vec2::ZERO;
        let o = self.v[0];
        for i in 1..self.n - 1 {
            let (p, q) = (self.v[i] - o, self.v[i + 1] - o);
            let cross = p.perp_dot(q);
            a2 += cross;
            c += (p + q) * cross;
        }
        if a2 == 0.0 {
            return (0.0, o);
        }
        (0.5 * a2.abs(), o + c / (3.0 * a2))
    }
}

/// A pixel rectangle `[x0, x1) × [y0, y1)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PixelRect {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

/// Hair at most this many pixels wide takes the paper's formula.
pub const THIN: f32 = 1.0;

/// A segment's footprint in raster space: its ends, its half-widths there (pixels),
/// and whether it starts its strand (wide hair rounds that end, see the module doc).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Footprint {
    pub p0: Vec2,
    pub p1: Vec2,
    pub h0: f32,
    pub h1: f32,
    pub first: bool,
}

/// Calls `pixel(x, y, area, t)` for each pixel of `rect` the footprint covers with
/// positive area: the paper's `width × length inside the pixel` for hair at most
/// [`THIN`] pixels wide, the exact clipped area of the round-ended footprint for
/// wider hair.
pub fn segment_coverage(f: &Footprint, rect: PixelRect, pixel: impl FnMut(u32, u32, f32, f32)) {
    let len2 = (f.p1 - f.p0).length_squared();
    if !(len2.is_finite() && f.p0.is_finite() && f.h0 >= 0.0 && f.h1 >= 0.0) || (f.h0 == 0.0 && f.h1 == 0.0) {
        return;
    }
    let wide = 2.0 * f.h0.max(f.h1) > THIN;
    if wide && (len2 > 0.0 || f.first) {
        exact_coverage(f, rect, pixel);
    } else if len2 > 0.0 {
        centerline_coverage(f, rect, pixel);
    }
}

/// The paper's box filter for thin hair: each pixel the centre line crosses gets
/// the line's width (at the middle of the crossing) times the length inside it.
/// The line is walked cell by cell (Amanatides–Woo), in coordinates relative to
/// an integer origin near `p0`.
fn centerline_coverage(f: &Footprint, rect: PixelRect, mut pixel: impl FnMut(u32, u32, f32, f32)) {
    let Footprint { p0, p1, h0, h1, .. } = *f;
    let origin = p0.floor();
    let (a, d) = (p0 - origin, p1 - p0);
    let len = d.length();
    let lo = Vec2::new(rect.x0 as f32, rect.y0 as f32) - origin;
    let hi = Vec2::new(rect.x1 as f32, rect.y1 as f32) - origin;
    let (mut t0, mut t1) = (0.0f32, 1.0f32);
    for axis in 0..2 {
        if d[axis] == 0.0 {
            if a[axis] < lo[axis] || a[axis] >= hi[axis] {
                return;
            }
            continue;
        }
        let (u, v) = ((lo[axis] - a[axis]) / d[axis], (hi[axis] - a[axis]) / d[axis]);
        t0 = t0.max(u.min(v));
        t1 = t1.min(u.max(v));
    }
    if !(t0 < t1) {
        return;
    }
    let start = a + d * t0;
    let cell = [cell_of(start.x, d.x), cell_of(start.y, d.y)];
    let step = [d.x.signum(), d.y.signum()];
    // Crossing parameters are computed from the boundary itself, never accumulated,
    // so a pixel gets the same interval whichever tile the walk started in.
    let crossing = |axis: usize, cell: f32| {
        if d[axis] > 0.0 {
            (cell + 1.0 - a[axis]) / d[axis]
        } else if d[axis] < 0.0 {
            (cell - a[axis]) / d[axis]
        } else {
            f32::INFINITY
        }
    };
    let mut cell = cell;
    let mut next = [crossing(0, cell[0]), crossing(1, cell[1])];
    let mut t_in = t0;
    // A line crosses at most |dx| + |dy| + 2 cells; the cap guards against rounding.
    for _ in 0..(d.x.abs() + d.y.abs()) as usize + 4 {
        let t_out = next[0].min(next[1]).min(t1);
        if t_out > t_in {
            let tm = 0.5 * (t_in + t_out);
            let width = 2.0 * (h0 + (h1 - h0) * tm);
            let (x, y) = ((cell[0] + origin.x) as i64, (cell[1] + origin.y) as i64);
            if x >= i64::from(rect.x0) && x < i64::from(rect.x1) && y >= i64::from(rect.y0) && y < i64::from(rect.y1) {
                pixel(x as u32, y as u32, width * (t_out - t_in) * len, tm);
            }
        }
        if t_out >= t1 {
            break;
        }
        t_in = t_out;
        let axis = usize::from(next[0] > next[1]);
        cell[axis] += step[axis];
        next[axis] = crossing(axis, cell[axis]);
    }
}

/// The cell of coordinate `v` for a line moving in direction `d` (a point exactly
/// on a boundary belongs to the cell the line enters).
fn cell_of(v: f32, d: f32) -> f32 {
    let f = v.floor();
    if d < 0.0 && f == v { f - 1.0 } else { f }
}

/// The exact area of the round-ended footprint inside each pixel: the quadrilateral,
/// the half-disc beyond `p1`, and at `p0` a half-disc added behind it (`first`)
/// or taken out of its inside (the predecessor's cap covers it). A segment of no
/// length is the disc a strand seen end-on covers (first) or nothing.
fn exact_coverage(f: &Footprint, rect: PixelRect, mut pixel: impl FnMut(u32, u32, f32, f32)) {
    let Footprint { p0, p1, h0, h1, first } = *f;
    let d = p1 - p0;
    let len2 = d.length_squared();
    let origin = p0.floor();
    let (a, b) = (p0 - origin, p1 - origin);
    let u = if len2 > 0.0 { d / len2.sqrt() } else { Vec2::X };
    let n = u.perp();
    let start = if first { (Poly::half_disc(a, h0, -u), 1.0) } else { (Poly::half_disc(a, h0, u), -1.0) };
    let pieces =
        [(Poly::new(&[a + n * h0, b + n * h1, b - n * h1, a - n * h0]), 1.0), (Poly::half_disc(b, h1, u), 1.0), start];
    let (ylo, yhi) = pieces.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), (p, _)| {
        let (l, h) = p.range(1);
        (lo.min(l), hi.max(h))
    });
    let row0 = ((ylo + origin.y).floor().max(rect.y0 as f32)) as i64;
    let row1 = ((yhi + origin.y).ceil().min(rect.y1 as f32)) as i64;
    for y in row0..row1 {
        let ly = (y as f32) - origin.y;
        let rows = pieces.map(|(p, sign)| (p.clip(1, ly, true).clip(1, ly + 1.0, false), sign));
        let (xlo, xhi) =
            rows.iter().filter(|(r, _)| r.n >= 3).fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), (r, _)| {
                let (l, h) = r.range(0);
                (lo.min(l), hi.max(h))
            });
        if !(xlo <= xhi) {
            continue;
        }
        let col0 = ((xlo + origin.x).floor().max(rect.x0 as f32)) as i64;
        let col1 = ((xhi + origin.x).ceil().min(rect.x1 as f32)) as i64;
        for x in col0..col1 {
            let lx = (x as f32) - origin.x;
            let (mut area, mut moment) = (0.0f32, Vec2::ZERO);
            for (row, sign) in rows.iter().filter(|(r, _)| r.n >= 3) {
                let (part, centroid) = row.clip(0, lx, true).clip(0, lx + 1.0, false).area_centroid();
                area += sign * part;
                moment += centroid * (sign * part);
            }
            // Rounding can leave a sliver where the start's half-disc is taken out.
            if area > 1e-6 {
                let t = if len2 > 0.0 { ((moment / area - a).dot(d) / len2).clamp(0.0, 1.0) } else { 1.0 };
                pixel(x as u32, y as u32, area.min(1.0), t);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ALL: PixelRect = PixelRect { x0: 0, y0: 0, x1: 1 << 16, y1: 1 << 16 };

    fn fp(p0: Vec2, p1: Vec2, h0: f32, h1: f32, first: bool) -> Footprint {
        Footprint { p0, p1, h0, h1, first }
    }

    fn total(p0: Vec2, p1: Vec2, h0: f32, h1: f32, rect: PixelRect) -> f64 {
        let mut sum = 0.0f64;
        segment_coverage(&fp(p0, p1, h0, h1, false), rect, |_, _, a, _| sum += f64::from(a));
        sum
    }

    #[test]
    fn areas_sum_to_the_footprint() {
        for (p0, p1, h) in [
            (Vec2::new(10.3, 10.7), Vec2::new(17.9, 13.2), 0.13),
            (Vec2::new(5.5, 5.5), Vec2::new(5.5, 25.5), 1.5),
            (Vec2::new(3.0, 40.0), Vec2::new(30.0, 2.0), 0.02),
        ] {
            let want = f64::from((p1 - p0).length()) * 2.0 * f64::from(h);
            let got = total(p0, p1, h, h, ALL);
            assert!((got - want).abs() < 1e-4 * want.max(1.0), "{got} vs {want}");
        }
        // Tapering: a trapezoid of mean half-width 0.5, with the end's half-disc
        // (an inscribed half 24-gon, 6·r²·sin 15°) and without the start's.
        let got = total(Vec2::new(2.2, 2.2), Vec2::new(12.2, 2.2), 0.2, 0.8, ALL);
        let want = 10.0 + 6.0 * 15f64.to_radians().sin() * (0.64 - 0.04);
        assert!((got - want).abs() < 1e-4, "{got} vs {want}");
    }

    #[test]
    fn wide_strands_have_round_tips_joints_and_an_end_on_disc() {
        let half_disc = |r: f64| 6.0 * 15f64.to_radians().sin() * r * r;
        let strand = |points: &[Vec2], h: f32| {
            let mut sum = 0.0f64;
            for (k, w) in points.windows(2).enumerate() {
                segment_coverage(&fp(w[0], w[1], h, h, k == 0), ALL, |_, _, a, _| sum += f64::from(a));
            }
            sum
        };
        // A straight strand of two segments: its body and two round tips, the joint
        // counted once.
        let (a, b, c) = (Vec2::new(10.3, 20.2), Vec2::new(20.3, 20.2), Vec2::new(30.3, 20.2));
        let want = 20.0 * 4.0 + 2.0 * half_disc(2.0);
        assert!((strand(&[a, b, c], 2.0) - want).abs() < 1e-3, "{} vs {want}", strand(&[a, b, c], 2.0));
        // Bent by 30°: the same to a sliver inside the bend (the wedge outside is filled).
        let bent = b + Vec2::new(30f32.to_radians().cos(), 30f32.to_radians().sin()) * 10.0;
        let got = strand(&[a, b, bent], 2.0);
        assert!((got - want).abs() < 0.01 * want, "{got} vs {want}");
        // Seen end-on (no length on screen): the disc.
        let got = strand(&[b, b], 2.0);
        assert!((got - 2.0 * half_disc(2.0)).abs() < 1e-3, "{got}");
        // Thin hair keeps the paper's formula: no caps.
        assert!((strand(&[a, b, c], 0.3) - 20.0 * 0.6).abs() < 1e-3);
    }

    #[test]
    fn a_three_pixel_band_is_covered_inside_and_soft_at_the_edges() {
        // Horizontal hair 3 px wide centred on y = 10.25 spans [8.75, 11.75]: rows 9
        // and 10 are inside, rows 8 and 11 covered a quarter and three quarters.
        let mut rows = std::collections::BTreeMap::new();
        segment_coverage(&fp(Vec2::new(0.0, 10.25), Vec2::new(20.0, 10.25), 1.5, 1.5, false), ALL, |x, y, a, _| {
            if x == 10 {
                rows.insert(y, a);
            }
        });
        let want = [(8, 0.25), (9, 1.0), (10, 1.0), (11, 0.75)];
        assert_eq!(rows.len(), 4, "{rows:?}");
        for (y, a) in want {
            assert!((rows[&y] - a).abs() < 1e-5, "row {y}: {}", rows[&y]);
        }
    }

    #[test]
    fn the_rectangle_restricts_pixels_and_the_parameter_runs_along() {
        let rect = PixelRect { x0: 4, y0: 0, x1: 8, y1: 8 };
        let mut ts = Vec::new();
        segment_coverage(&fp(Vec2::new(0.0, 2.5), Vec2::new(16.0, 2.5), 0.1, 0.1, false), rect, |x, _, _, t| {
            assert!((4..8).contains(&x));
            ts.push((x, t));
        });
        assert_eq!(ts.len(), 4);
        for (x, t) in ts {
            assert!((t - (x as f32 + 0.5) / 16.0).abs() < 1e-5);
        }
    }

    #[test]
    fn every_pixel_gets_the_same_coverage_whatever_the_tiling() {
        for (p0, p1, h) in [
            (Vec2::new(1.3, 2.7), Vec2::new(61.9, 37.2), 0.2),
            (Vec2::new(60.1, 1.1), Vec2::new(0.7, 62.5), 0.45),
            (Vec2::new(3.3, 40.0), Vec2::new(59.0, 39.0), 1.7),
        ] {
            let collect = |size: u32| {
                let mut all = std::collections::BTreeMap::new();
                for ty in 0..64 / size {
                    for tx in 0..64 / size {
                        let rect = PixelRect { x0: tx * size, y0: ty * size, x1: (tx + 1) * size, y1: (ty + 1) * size };
                        segment_coverage(&fp(p0, p1, h, h, true), rect, |x, y, a, t| {
                            assert!(all.insert((x, y), (a.to_bits(), t.to_bits())).is_none());
                        });
                    }
                }
                all
            };
            assert_eq!(collect(8), collect(64));
            assert_eq!(collect(16), collect(32));
        }
    }

    #[test]
    fn far_from_the_origin_precision_holds() {
        let base = Vec2::new(32_000.3, 17.4);
        let got = total(base, base + Vec2::new(3.7, 1.1), 0.05, 0.05, ALL);
        let want = f64::from(Vec2::new(3.7, 1.1).length()) * 0.1;
        assert!((got - want).abs() < 1e-3 * want, "{got} vs {want}");
    }

    #[test]
    fn degenerate_segments_cover_nothing_and_never_panic() {
        let p = Vec2::new(3.0, 3.0);
        assert_eq!(total(p, p, 1.0, 1.0, ALL), 0.0);
        assert_eq!(total(p, Vec2::new(f32::NAN, 1.0), 1.0, 1.0, ALL), 0.0);
        assert!(total(p, Vec2::new(1e30, 1.0), 1.0, 1.0, PixelRect { x0: 0, y0: 0, x1: 64, y1: 64 }).is_finite());
    }
}
