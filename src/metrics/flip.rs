//! LDR-ꟻLIP (Andersson et al. 2020, *FLIP: A Difference Evaluator for Alternating
//! Images*): a per-pixel perceptual difference in [0, 1] between two sRGB images.
//!
//! Input: a reference and a test image, sRGB-encoded values in [0, 1], and the
//! observer's pixels per degree (67.02 for the paper's 0.7 m from a 0.7 m wide
//! 3840-pixel monitor). Output: the error map; its mean is the usual single number.
//!
//! Method, as published: (colour) both images go to YCxCz, each opponent channel is
//! filtered with its contrast-sensitivity Gaussian(s), the result is clamped to the
//! RGB gamut, taken to L*a*b*, Hunt-adjusted (a, b scaled by 0.01·L) and compared with
//! HyAB (|ΔL| + ‖Δab‖), raised to 0.7 and mapped to [0, 1] with a knee at 0.4 of the
//! green–blue distance; (features) edges and points of the luminance are found with
//! first and second Gaussian derivatives (σ = ½·0.082°), and their magnitude
//! difference, over √2, raised to 0.5 is `ΔE_f`; FLIP = `ΔE_c^(1 − ΔE_f)`. Image borders
//! are extended by clamping. Validated against NVIDIA's implementation
//! (`flip-evaluator` 1.7) on synthetic images, see the tests.
//!
//! Cost: separable convolutions, O(pixels × (kernel radius ≈ 10 at 67 ppd)).

use rayon::prelude::*;

/// The default pixels per degree: 0.7 m from a 0.7 m wide monitor of 3840 pixels.
pub fn default_ppd() -> f32 {
    0.7 * (3840.0 / 0.7) * (std::f32::consts::PI / 180.0)
}

const QC: f32 = 0.7;
const PC: f32 = 0.4;
const PT: f32 = 0.95;
const GW: f32 = 0.082;
const QF: f32 = 0.5;

const ILLUMINANT: [f32; 3] = [0.950_428_5, 1.0, 1.088_900_4];

fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) }
}

fn linear_to_xyz(c: [f32; 3]) -> [f32; 3] {
    let m = [
        [10135552.0 / 24577794.0, 8788810.0 / 24577794.0, 4435075.0 / 24577794.0],
        [2613072.0 / 12288897.0, 8788810.0 / 12288897.0, 887015.0 / 12288897.0],
        [1425312.0 / 73733382.0, 8788810.0 / 73733382.0, 70074185.0 / 73733382.0],
    ];
    mat(&m, c)
}

fn xyz_to_linear(c: [f32; 3]) -> [f32; 3] {
    let m = [
        [3.241_003_3, -1.537_398_9, -0.498_615_87],
        [-0.969_224_3, 1.875_930_1, 0.041_554_224],
        [0.055_639_423, -0.204_011_2, 1.057_148_9],
    ];
    mat(&m, c)
}

fn mat(m: &[[f32; 3]; 3], c: [f32; 3]) -> [f32; 3] {
    [0, 1, 2].map(|i| m[i][0] * c[0] + m[i][1] * c[1] + m[i][2] * c[2])
}

fn xyz_to_ycxcz(c: [f32; 3]) -> [f32; 3] {
    let [x, y, z] = [0, 1, 2].map(|i| c[i] / ILLUMINANT[i]);
    [116.0 * y - 16.0, 500.0 * (x - y), 200.0 * (y - z)]
}

fn ycxcz_to_xyz(c: [f32; 3]) -> [f32; 3] {
    let y = (c[0] + 16.0) / 116.0;
    let x = y + c[1] / 500.0;
    let z = y - c[2] / 200.0;
    [x * ILLUMINANT[0], y * ILLUMINANT[1], z * ILLUMINANT[2]]
}

fn xyz_to_lab(c: [f32; 3]) -> [f32; 3] {
    let delta = 6.0f32 / 29.0;
    let f = |v: f32| {
        if v > delta * delta * delta { v.cbrt() } else { v / (3.0 * delta * delta) + 4.0 / 29.0 }
    };
    let [x, y, z] = [0, 1, 2].map(|i| f(c[i] / ILLUMINANT[i]));
    [116.0 * y - 16.0, 500.0 * (x - y), 200.0 * (y - z)]
}

fn hunt(lab: [f32; 3]) -> [f32; 3] {
    [lab[0], 0.01 * lab[0] * lab[1], 0.01 * lab[0] * lab[2]]
}

fn hyab(a: [f32; 3], b: [f32; 3]) -> f32 {
    (a[0] - b[0]).abs() + ((a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// The HyAB distance between green and blue, raised to `QC`: the largest colour error.
fn max_distance() -> f32 {
    let g = hunt(xyz_to_lab(linear_to_xyz([0.0, 1.0, 0.0])));
    let b = hunt(xyz_to_lab(linear_to_xyz([0.0, 0.0, 1.0])));
    hyab(g, b).powf(QC)
}

/// A single-channel image.
struct Plane {
    w: usize,
    h: usize,
    v: Vec<f32>,
}

impl Plane {
    /// Convolves rows with `kx` then columns with `ky` (odd lengths, centred),
    /// clamping coordinates at the borders.
    fn separable(&self, kx: &[f32], ky: &[f32]) -> Plane {
        let (w, h) = (self.w, self.h);
        let (rx, ry) = ((kx.len() / 2) as isize, (ky.len() / 2) as isize);
        let mut tmp = vec![0.0f32; w * h];
        tmp.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            let src = &self.v[y * w..(y + 1) * w];
            for (x, out) in row.iter_mut().enumerate() {
                let mut s = 0.0;
                for (k, wgt) in kx.iter().enumerate() {
                    let xx = (x as isize + k as isize - rx).clamp(0, w as isize - 1) as usize;
                    s += wgt * src[xx];
                }
                *out = s;
            }
        });
        let mut v = vec![0.0f32; w * h];
        v.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            for (k, wgt) in ky.iter().enumerate() {
                let yy = (y as isize + k as isize - ry).clamp(0, h as isize - 1) as usize;
                let src = &tmp[yy * w..(yy + 1) * w];
                for (o, s) in row.iter_mut().zip(src) {
                    *o += wgt * s;
                }
            }
        });
        Plane { w, h, v }
    }
}

/// One Gaussian term `a·√(π/b)·exp(−π²x²/b)` of a contrast sensitivity function,
/// sampled at `x = i/ppd` degrees for `|i| ≤ radius`.
fn csf_term(a: f32, b: f32, ppd: f32, radius: isize) -> (Vec<f32>, f32) {
    let pi = std::f32::consts::PI;
    let k: Vec<f32> = (-radius..=radius)
        .map(|i| {
            let x = i as f32 / ppd;
            (-pi * pi * x * x / b).exp()
        })
        .collect();
    let sum: f32 = k.iter().sum();
    // The 2D term is a·√(π/b)·k(x)·k(y): its total is a·√(π/b)·sum².
    (k.iter().map(|v| v / sum).collect(), a * (pi / b).sqrt() * sum * sum)
}

/// Filters one YCxCz channel with its CSF: a normalized sum of one or two Gaussians.
fn csf_filter(p: &Plane, terms: &[(f32, f32)], ppd: f32, radius: isize) -> Plane {
    let parts: Vec<(Vec<f32>, f32)> =
        terms.iter().filter(|(a, _)| *a != 0.0).map(|&(a, b)| csf_term(a, b, ppd, radius)).collect();
    let total: f32 = parts.iter().map(|p| p.1).sum();
    let mut out = Plane { w: p.w, h: p.h, v: vec![0.0; p.v.len()] };
    for (k, weight) in &parts {
        let f = p.separable(k, k);
        for (o, v) in out.v.iter_mut().zip(&f.v) {
            *o += v * weight / total;
        }
    }
    out
}

/// The 1D Gaussian and its first and second derivatives for feature detection, each
/// normalized as published: the Gaussian to sum 1, the derivatives so that their
/// positive and negative weights each sum to ±1.
fn feature_kernels(ppd: f32) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let sd = 0.5 * GW * ppd;
    let radius = (3.0 * sd).ceil() as isize;
    let xs: Vec<f32> = (-radius..=radius).map(|i| i as f32).collect();
    let g: Vec<f32> = xs.iter().map(|x| (-x * x / (2.0 * sd * sd)).exp()).collect();
    let sum: f32 = g.iter().sum();
    let gn: Vec<f32> = g.iter().map(|v| v / sum).collect();
    let balance = |k: Vec<f32>| {
        let pos: f32 = k.iter().filter(|v| **v > 0.0).sum();
        let neg: f32 = -k.iter().filter(|v| **v < 0.0).sum::<f32>();
        k.into_iter()
            .map(|v| {
                if v > 0.0 {
                    v / pos
                } else if v < 0.0 {
                    v / neg
                } else {
                    0.0
                }
            })
            .collect::<Vec<f32>>()
    };
    let d1 = balance(xs.iter().zip(&g).map(|(x, g)| -x * g).collect());
    let d2 = balance(xs.iter().zip(&g).map(|(x, g)| (x * x / (sd * sd) - 1.0) * g).collect());
    (gn, d1, d2)
}

/// The edge and point feature magnitudes of a luminance plane.
fn features(y: &Plane, k: &(Vec<f32>, Vec<f32>, Vec<f32>)) -> (Vec<f32>, Vec<f32>) {
    let (g, d1, d2) = k;
    let ex = y.separable(d1, g);
    let ey = y.separable(g, d1);
    let px = y.separable(d2, g);
    let py = y.separable(g, d2);
    let mag = |a: &Plane, b: &Plane| a.v.iter().zip(&b.v).map(|(x, y)| x.hypot(*y)).collect();
    (mag(&ex, &ey), mag(&px, &py))
}

/// The FLIP error map of `test` against `reference` (row-major sRGB in [0, 1],
/// `width × height`), for an observer at `ppd` pixels per degree.
pub fn flip_map(reference: &[[f32; 3]], test: &[[f32; 3]], width: usize, height: usize, ppd: f32) -> Vec<f32> {
    assert_eq!(reference.len(), width * height);
    assert_eq!(test.len(), width * height);
    if width == 0 || height == 0 {
        return Vec::new();
    }
    let clamp01 = |c: [f32; 3]| c.map(|v| if v.is_finite() { v.clamp(0.0, 1.0) } else { 0.0 });
    let to_ycxcz = |img: &[[f32; 3]]| -> [Plane; 3] {
        let ycc: Vec<[f32; 3]> =
            img.iter().map(|c| xyz_to_ycxcz(linear_to_xyz(clamp01(*c).map(srgb_to_linear)))).collect();
        [0, 1, 2].map(|i| Plane { w: width, h: height, v: ycc.iter().map(|c| c[i]).collect() })
    };
    let (r, t) = (to_ycxcz(reference), to_ycxcz(test));
    // Contrast sensitivity: (a1, b1), (a2, b2) per channel: achromatic, red–green,
    // blue–yellow.
    let csf: [[(f32, f32); 2]; 3] =
        [[(1.0, 0.0047), (0.0, 1e-5)], [(1.0, 0.0053), (0.0, 1e-5)], [(34.1, 0.04), (13.5, 0.025)]];
    let max_b = 0.04f32;
    let pi = std::f32::consts::PI;
    let radius = (3.0 * (max_b / (2.0 * pi * pi)).sqrt() * ppd).ceil() as isize;
    let filtered = |planes: &[Plane; 3]| -> Vec<[f32; 3]> {
        let f: Vec<Plane> = (0..3).map(|i| csf_filter(&planes[i], &csf[i], ppd, radius)).collect();
        (0..width * height)
            .map(|p| {
                let rgb = xyz_to_linear(ycxcz_to_xyz([f[0].v[p], f[1].v[p], f[2].v[p]]));
                hunt(xyz_to_lab(linear_to_xyz(rgb.map(|v| v.clamp(0.0, 1.0)))))
            })
            .collect()
    };
    let (rl, tl) = (filtered(&r), filtered(&t));
    let kernels = feature_kernels(ppd);
    let gray = |p: &[Plane; 3]| Plane { w: width, h: height, v: p[0].v.iter().map(|y| (y + 16.0) / 116.0).collect() };
    let (re, rp) = features(&gray(&r), &kernels);
    let (te, tp) = features(&gray(&t), &kernels);
    let cmax = max_distance();
    (0..width * height)
        .map(|i| {
            let dc = hyab(rl[i], tl[i]).powf(QC);
            let ec = if dc < PC * cmax {
                PT / (PC * cmax) * dc
            } else {
                PT + (dc - PC * cmax) / (cmax - PC * cmax) * (1.0 - PT)
            };
            let df = (re[i] - te[i]).abs().max((rp[i] - tp[i]).abs());
            let ef = (df / std::f32::consts::SQRT_2).powf(QF);
            let v = ec.powf(1.0 - ef);
            if v.is_finite() { v.clamp(0.0, 1.0) } else { 0.0 }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic test images: a smooth colour gradient with a few sharp bars
    /// (reference) and the same with noise, a shifted bar and a colour shift (test).
    pub(crate) fn test_images(w: usize, h: usize) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
        let mut r = Vec::new();
        let mut t = Vec::new();
        for y in 0..h {
            for x in 0..w {
                let (u, v) = (x as f32 / w as f32, y as f32 / h as f32);
                let bar = if (x / 7) % 3 == 0 { 0.35 } else { 0.0 };
                let c = [0.2 + 0.6 * u, 0.3 + 0.4 * v, (0.8 - 0.5 * u * v).clamp(0.0, 1.0)];
                r.push(c.map(|k| (k + bar).min(1.0)));
                let h = crate::reference::hash(x as u64, y as u64);
                let noise = ((h >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 0.1;
                let bar_t = if ((x + 2) / 7) % 3 == 0 { 0.35 } else { 0.0 };
                let shift = if x > w / 2 { [0.05, -0.03, 0.0] } else { [0.0; 3] };
                t.push([0, 1, 2].map(|i| (c[i] + bar_t + noise + shift[i]).clamp(0.0, 1.0)));
            }
        }
        (r, t)
    }

    #[test]
    fn identical_images_have_no_error_and_the_kernels_are_normalized() {
        let (r, _) = test_images(40, 30);
        let m = flip_map(&r, &r, 40, 30, default_ppd());
        assert!(m.iter().all(|&v| v == 0.0));
        let (g, d1, d2) = feature_kernels(default_ppd());
        assert!((g.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        for d in [&d1, &d2] {
            let pos: f32 = d.iter().filter(|v| **v > 0.0).sum();
            assert!((pos - 1.0).abs() < 1e-5 && d.iter().sum::<f32>().abs() < 1e-5);
        }
        // Pure green against pure blue is the largest colour error: FLIP 1.
        let m = flip_map(&[[0.0, 1.0, 0.0]], &[[0.0, 0.0, 1.0]], 1, 1, default_ppd());
        assert!(m[0] > 0.99, "{}", m[0]);
    }

    /// Values computed by NVIDIA's implementation (`flip-evaluator` 1.7 from PyPI,
    /// `evaluate(reference, test, "LDR")` at its default 67.02 ppd) on
    /// `test_images`, dumped by `dump_flip_test_images`: the mean and four pixels
    /// `(x, y, value)` — corners test the border handling. Ours agree to 1e-5 on
    /// every pixel.
    /// (x, y, value) of one pixel.
    type Pixel = (usize, usize, f32);
    const NVIDIA: [(usize, usize, f64, [Pixel; 4]); 2] = [
        (
            64,
            48,
            0.365_983_128_547_668_46,
            [(0, 0, 0.090_621_07), (63, 47, 0.430_629_58), (32, 24, 0.166_602_3), (3, 17, 0.219_585_43)],
        ),
        (
            23,
            31,
            0.339_304_655_790_329,
            [(0, 0, 0.088_568_29), (22, 30, 0.269_536_4), (11, 15, 0.202_469_3), (3, 17, 0.228_951_36)],
        ),
    ];

    #[test]
    fn agrees_with_nvidia_flip_on_synthetic_images() {
        for (w, h, want, pixels) in NVIDIA {
            let (r, t) = test_images(w, h);
            let m = flip_map(&r, &t, w, h, default_ppd());
            let mean = m.iter().map(|&v| f64::from(v)).sum::<f64>() / m.len() as f64;
            assert!((mean - want).abs() < 1e-5, "{w}×{h}: mean FLIP {mean}, NVIDIA {want}");
            for (x, y, v) in pixels {
                let got = m[y * w + x];
                assert!((got - v).abs() < 2e-5, "{w}×{h} ({x}, {y}): {got} vs NVIDIA {v}");
            }
        }
    }
}

/// Writes the synthetic test images as raw little-endian f32 RGB for the script
/// that computes NVIDIA's values: `FLIP_DUMP=dir cargo test --lib dump_flip -- --ignored`.
#[cfg(test)]
#[test]
#[ignore = "writes the test images for NVIDIA's tool; run by hand with FLIP_DUMP=dir"]
fn dump_flip_test_images() {
    let dir = std::env::var("FLIP_DUMP").expect("FLIP_DUMP=dir");
    for (w, h) in [(64usize, 48usize), (23, 31)] {
        let (r, t) = tests::test_images(w, h);
        let m = flip_map(&r, &t, w, h, default_ppd());
        let bytes: Vec<u8> = m.iter().flat_map(|v| v.to_le_bytes()).collect();
        std::fs::write(format!("{dir}/ours_{w}x{h}.f32"), bytes).unwrap();
        for (name, img) in [("ref", r), ("test", t)] {
            let bytes: Vec<u8> = img.iter().flatten().flat_map(|v| v.to_le_bytes()).collect();
            std::fs::write(format!("{dir}/{name}_{w}x{h}.f32"), bytes).unwrap();
        }
    }
}
