//! Error metrics between two renders: RMSE, PSNR, mean and max absolute error of
//! colour and alpha, and mean ꟻLIP, over all pixels or only those the hair touches.
//!
//! Input: two [`Image`]s of the same size — frames in memory or EXRs read with
//! [`read_exr`] (`R G B A`, and `hair.A` when present). Output: a [`Comparison`].
//!
//! Conventions: colour is compared as stored (linear, premultiplied); PSNR uses a
//! peak of 1 (the LDR white) and is capped at [`PSNR_CAP`] dB for identical images so
//! that every number is finite. FLIP compares the sRGB previews (premultiplied
//! colour over black, clamped to [0, 1], as `--png … --tone clip` writes them) at
//! 67 pixels per degree; it is computed over the whole image (it filters spatially) and averaged
//! over the mask. The hair mask is the union of the two images' `hair.A > 0`.
//! Cost: a few passes over the pixels; FLIP dominates (separable filters of radius
//! ≈ 10 pixels).

pub mod flip;

use crate::image::{Frame, ImageError};
use std::path::Path;

/// PSNR reported for identical images (dB).
pub const PSNR_CAP: f64 = 200.0;

/// The channels compared.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    /// Premultiplied RGBA.
    pub rgba: Vec<[f32; 4]>,
    /// Hair-only alpha, when the image has it.
    pub hair_alpha: Option<Vec<f32>>,
}

impl From<&Frame> for Image {
    fn from(f: &Frame) -> Image {
        Image { width: f.width, height: f.height, rgba: f.rgba.clone(), hair_alpha: Some(f.hair_alpha.clone()) }
    }
}

/// Which pixels are compared.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Mask {
    All,
    /// Pixels where either image has hair (`hair.A > 0`).
    Hair,
}

/// Errors of one group of channels.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Errors {
    pub rmse: f64,
    pub psnr: f64,
    pub mean_abs: f64,
    pub max_abs: f64,
}

/// The comparison of two images.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Comparison {
    pub mask: Mask,
    pub pixels: u64,
    pub rgb: Errors,
    pub alpha: Errors,
    /// The hair's coverage (`hair.A`) over the mask, where both images have it: the
    /// error of the hair's geometry alone, whatever its shading.
    pub coverage: Option<Errors>,
    /// Mean FLIP over the mask, when asked for.
    pub flip: Option<f64>,
    /// The test's mean luminance over the mask against the reference's, in percent
    /// (signed: −45 is 45 % too dark).
    pub luminance_pct: f64,
}

/// An error comparing images.
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    #[error(transparent)]
    Image(#[from] ImageError),
    #[error("sizes differ: {}×{} and {}×{}", reference.0, reference.1, test.0, test.1)]
    Sizes { reference: (u32, u32), test: (u32, u32) },
    /// `--mask hair` compares where either image has hair, so both need its alpha.
    #[error("--mask hair needs a hair.A channel in both images")]
    NoHairAlpha,
}

/// Accumulates squared and absolute errors in f64.
#[derive(Default)]
struct Acc {
    n: u64,
    sq: f64,
    abs: f64,
    max: f64,
}

impl Acc {
    fn add(&mut self, a: f32, b: f32) {
        let d = (f64::from(a) - f64::from(b)).abs();
        let d = if d.is_finite() { d } else { f64::MAX.sqrt() };
        self.n += 1;
        self.sq += d * d;
        self.abs += d;
        self.max = self.max.max(d);
    }

    fn errors(&self) -> Errors {
        if self.n == 0 {
            return Errors::default();
        }
        let mse = self.sq / self.n as f64;
        let psnr = if mse > 0.0 { (10.0 * (1.0 / mse).log10()).min(PSNR_CAP) } else { PSNR_CAP };
        Errors { rmse: mse.sqrt(), psnr, mean_abs: self.abs / self.n as f64, max_abs: self.max }
    }
}

/// The mask of pixels to compare.
fn mask_of(a: &Image, b: &Image, mask: Mask) -> Result<Vec<bool>, CompareError> {
    let n = a.rgba.len();
    match mask {
        Mask::All => Ok(vec![true; n]),
        Mask::Hair => {
            let (Some(ha), Some(hb)) = (&a.hair_alpha, &b.hair_alpha) else {
                return Err(CompareError::NoHairAlpha);
            };
            Ok(ha.iter().zip(hb).map(|(x, y)| *x > 0.0 || *y > 0.0).collect())
        }
    }
}

/// Compares `test` against `reference`.
pub fn compare(reference: &Image, test: &Image, mask: Mask, with_flip: bool) -> Result<Comparison, CompareError> {
    if (reference.width, reference.height) != (test.width, test.height) {
        let (reference, test) = ((reference.width, reference.height), (test.width, test.height));
        return Err(CompareError::Sizes { reference, test });
    }
    let m = mask_of(reference, test, mask)?;
    let (mut rgb, mut alpha) = (Acc::default(), Acc::default());
    let (mut lum_ref, mut lum_test) = (0.0f64, 0.0f64);
    for ((p, q), _) in reference.rgba.iter().zip(&test.rgba).zip(&m).filter(|(_, k)| **k) {
        for c in 0..3 {
            rgb.add(p[c], q[c]);
        }
        alpha.add(p[3], q[3]);
        lum_ref += luminance(p);
        lum_test += luminance(q);
    }
    let luminance_pct = if lum_ref > 0.0 { 100.0 * (lum_test / lum_ref - 1.0) } else { 0.0 };
    let coverage = match (&reference.hair_alpha, &test.hair_alpha) {
        (Some(a), Some(b)) => {
            let mut acc = Acc::default();
            for ((x, y), _) in a.iter().zip(b).zip(&m).filter(|(_, k)| **k) {
                acc.add(*x, *y);
            }
            Some(acc.errors())
        }
        _ => None,
    };
    let flip = with_flip.then(|| {
        let map = flip_map(reference, test);
        let (sum, n) =
            map.iter().zip(&m).filter(|(_, k)| **k).fold((0.0f64, 0u64), |(s, n), (v, _)| (s + f64::from(*v), n + 1));
        if n > 0 { sum / n as f64 } else { 0.0 }
    });
    Ok(Comparison { mask, pixels: alpha.n, rgb: rgb.errors(), alpha: alpha.errors(), coverage, flip, luminance_pct })
}

/// Rec. 709 luminance of a pixel's (premultiplied) colour.
fn luminance(p: &[f32; 4]) -> f64 {
    0.2126 * f64::from(p[0]) + 0.7152 * f64::from(p[1]) + 0.0722 * f64::from(p[2])
}

/// The sRGB preview of premultiplied colour over black, in [0, 1].
pub fn srgb_preview(img: &Image) -> Vec<[f32; 3]> {
    img.rgba
        .iter()
        .map(|p| {
            [p[0], p[1], p[2]].map(|v| {
                let v = if v.is_finite() { v.clamp(0.0, 1.0) } else { 0.0 };
                if v <= 0.003_130_8 { 12.92 * v } else { 1.055 * v.powf(1.0 / 2.4) - 0.055 }
            })
        })
        .collect()
}

/// The per-pixel FLIP map of the two images' sRGB previews.
pub fn flip_map(reference: &Image, test: &Image) -> Vec<f32> {
    flip::flip_map(
        &srgb_preview(reference),
        &srgb_preview(test),
        reference.width as usize,
        reference.height as usize,
        flip::default_ppd(),
    )
}

/// Reads the `R G B A` (and `hair.A`, if present) channels of an EXR.
pub fn read_exr(path: &Path) -> Result<Image, CompareError> {
    let bad = |what: String| ImageError::Invalid { path: path.into(), what };
    let layer = &crate::image::read_layer(path)?;
    let (w, h) = (layer.size.0, layer.size.1);
    let channel = |name: &str| -> Option<Vec<f32>> {
        layer
            .channel_data
            .list
            .iter()
            .find(|c| c.name.eq_case_insensitive(name))
            .map(|c| c.sample_data.values_as_f32().collect())
    };
    let [r, g, b] = ["R", "G", "B"].map(channel);
    let (Some(r), Some(g), Some(b)) = (r, g, b) else {
        return Err(bad("no R, G and B channels".into()).into());
    };
    let a = channel("A");
    let rgba = (0..w * h).map(|i| [r[i], g[i], b[i], a.as_ref().map_or(1.0, |a| a[i])]).collect();
    Ok(Image { width: w as u32, height: h as u32, rgba, hair_alpha: channel("hair.A") })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(w: u32, h: u32, f: impl Fn(u32, u32) -> [f32; 4]) -> Image {
        let mut rgba = Vec::new();
        for y in 0..h {
            for x in 0..w {
                rgba.push(f(x, y));
            }
        }
        Image {
            width: w,
            height: h,
            hair_alpha: Some(rgba.iter().map(|p| if p[3] < 1.0 { p[3] } else { 0.0 }).collect()),
            rgba,
        }
    }

    #[test]
    fn errors_of_a_known_difference() {
        let a = image(10, 10, |_, _| [0.5, 0.5, 0.5, 1.0]);
        let b = image(10, 10, |x, _| if x == 0 { [0.6, 0.5, 0.5, 1.0] } else { [0.5, 0.5, 0.5, 1.0] });
        let c = compare(&a, &b, Mask::All, false).unwrap();
        // 10 of 300 colour values differ by 0.1.
        let mse = 10.0 * 0.01 / 300.0;
        assert!((c.rgb.rmse - f64::sqrt(mse)).abs() < 1e-7);
        assert!((c.rgb.psnr - 10.0 * (1.0 / mse).log10()).abs() < 1e-5);
        assert!((c.rgb.max_abs - 0.1).abs() < 1e-6 && (c.rgb.mean_abs - 1.0 / 300.0).abs() < 1e-7);
        assert_eq!(c.alpha.rmse, 0.0);
        assert_eq!(c.alpha.psnr, PSNR_CAP);
        assert_eq!(c.pixels, 100);
    }

    #[test]
    fn the_hair_mask_keeps_pixels_with_hair_in_either_image() {
        let a = image(4, 1, |x, _| if x == 1 { [0.2, 0.2, 0.2, 0.5] } else { [0.0, 0.0, 0.0, 1.0] });
        let b = image(4, 1, |x, _| if x == 2 { [0.4, 0.2, 0.2, 0.5] } else { [0.0, 0.0, 0.0, 1.0] });
        let c = compare(&a, &b, Mask::Hair, true).unwrap();
        assert_eq!(c.pixels, 2);
        assert!(c.flip.unwrap() > 0.0);
        // Coverage 0.5 against 0 in each of the two pixels.
        let coverage = c.coverage.unwrap();
        assert!((coverage.rmse - 0.5).abs() < 1e-9 && (coverage.max_abs - 0.5).abs() < 1e-9, "{coverage:?}");
        let mut no_hair = a.clone();
        no_hair.hair_alpha = None;
        assert!(compare(&no_hair, &b, Mask::Hair, false).is_err());
        assert_eq!(compare(&no_hair, &b, Mask::All, false).unwrap().coverage, None);
        assert!(compare(&a, &image(3, 1, |_, _| [0.0; 4]), Mask::All, false).is_err());
    }
}
