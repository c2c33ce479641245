//! The PNG preview's look: exposure, a tone curve, and the sRGB encoding.
//!
//! Input: a linear, scene-referred colour channel of the frame (premultiplied, as
//! the EXR holds it) and a [`Preview`] — an exposure in stops and a [`Tone`] curve.
//! Output: the 8-bit sRGB value the PNG stores. Only the PNG passes through here:
//! the EXR stays linear and is written from the same rows untouched, so
//! `--exposure` and `--tone` never change an EXR's bytes.
//!
//! The order is fixed: `v · 2^EV`, then the curve (which maps `[0, ∞)` into
//! `[0, 1]`), then the sRGB transfer function, then rounding to 8 bits.
//!
//! **Alpha.** The PNG is RGB: the frame composited over black. Over black the
//! premultiplied colour *is* the colour on screen, so the curve applies to it as
//! it is. Un-premultiplying first would tone each pixel as if it were opaque and
//! then darken the result by alpha, which is not how the composite looks: a thin
//! hair's edge pixel would come out darker than the same light seen through it.
//!
//! **The filmic curve** is Krzysztof Narkowicz's fit of the ACES reference
//! rendering and output transforms (ODT∘RRT, Rec. 709, gamma removed), published
//! 2016-01-06 ("ACES Filmic Tone Mapping Curve", CC0/MIT):
//! `f(x) = x(2.51x + 0.03) / (x(2.43x + 0.59) + 0.14)`, clamped to `[0, 1]`.
//! Why this one: it approximates the ACES curve that Unreal Engine 4 made its
//! default and is what most viewers offer as "ACES", so a user recognises the look;
//! it has no parameters to pick (Hable's Uncharted 2 curve needs a white point and
//! an exposure bias, and without them looks flat); its data were pre-exposed so
//! that 1.0 maps to about 0.80, so a scene lit for the clipped preview keeps
//! roughly its brightness (mid-grey 0.18 shows as 0.27: a little brighter, with
//! more contrast; on the default scene at 256² the mean PNG byte rises 9 % and no
//! channel reaches 255, where clip saturates 1 % of them); and its shoulder rolls
//! highlights off smoothly up to white at `x ≈ 7.24` (+2.86 stops above 1), where
//! `clip` loses everything above 1.0. It is per channel, so a saturated highlight
//! drifts towards white (and slightly over-saturates on the way, as its author
//! notes): the usual look of a game or viewer preview, not a colour-managed grade —
//! the EXR is for that.
//!
//! **Default:** [`Tone::Filmic`] at 0 EV. The PNG is a preview, and a preview that
//! blows out specular highlights on hair (the Kajiya–Kay lobe routinely goes
//! above 1) hides exactly what one looks at. [`Tone::Clip`] (clamp to `[0, 1]`, the
//! earlier behaviour) stays for comparing against other renderers' plain sRGB
//! output and for difference images.
//!
//! Invariants: the curve is non-decreasing on `[0, ∞)` (its derivative's
//! numerator is `1.408x² + 0.7028x + 0.0042 > 0`), maps 0 to 0, and returns a
//! value in `[0, 1]` for every input — NaN and negative values give 0, `+∞` and
//! huge values give 1 — so no input makes a PNG byte undefined.

/// The largest exposure, in stops, either way. 2^±20 spans a million to one,
/// beyond any useful preview, and keeps `2^EV` far from f32's range.
pub const MAX_EXPOSURE: f32 = 20.0;

/// How linear values become display values in `[0, 1]`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Tone {
    /// Clamp to `[0, 1]`: everything above 1 is white.
    Clip,
    /// The ACES fitted curve (Narkowicz): a toe, and a shoulder to white at ≈ 7.24.
    #[default]
    Filmic,
}

impl Tone {
    pub const NAMES: [&'static str; 2] = ["clip", "filmic"];
    const ALL: [Tone; 2] = [Tone::Clip, Tone::Filmic];

    pub fn name(self) -> &'static str {
        // `ALL` lists the variants in declaration order, as `NAMES` names them.
        Self::NAMES[self as usize]
    }

    /// The curve at `x` (linear, after exposure): a display value in `[0, 1]`.
    pub fn apply(self, x: f32) -> f32 {
        match self {
            Tone::Clip => {
                if x.is_nan() {
                    0.0
                } else {
                    x.clamp(0.0, 1.0)
                }
            }
            Tone::Filmic => aces_fitted(x),
        }
    }
}

impl std::str::FromStr for Tone {
    type Err = crate::error::UnknownName;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let at = Self::NAMES.iter().position(|n| n.eq_ignore_ascii_case(s));
        let unknown = || crate::error::UnknownName { what: "tone curve", given: s.into(), choices: &Self::NAMES };
        at.map(|i| Self::ALL[i]).ok_or_else(unknown)
    }
}

/// Where the fitted curve reaches 1: the larger root of `0.08x² − 0.56x − 0.14`.
/// Above it the formula exceeds 1 (its limit is 2.51/2.43) and is clamped; testing
/// it first also keeps `x·x` from overflowing to ∞/∞ for huge inputs.
const ACES_WHITE: f32 = 7.241_657;

/// Narkowicz's ACES fit, `x(2.51x + 0.03) / (x(2.43x + 0.59) + 0.14)`, clamped to `[0, 1]`.
pub fn aces_fitted(x: f32) -> f32 {
    // `!(x > 0)` also catches NaN: no light, no colour.
    if !(x > 0.0) {
        return 0.0;
    }
    if x >= ACES_WHITE {
        return 1.0;
    }
    let y = x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14);
    y.clamp(0.0, 1.0)
}

/// The sRGB transfer function of a display value in `[0, 1]`, to 8 bits.
pub fn srgb8(v: f32) -> u8 {
    let v = if v.is_finite() { v.clamp(0.0, 1.0) } else { 0.0 };
    let s = if v <= 0.003_130_8 { 12.92 * v } else { 1.055 * v.powf(1.0 / 2.4) - 0.055 };
    (s * 255.0 + 0.5) as u8
}

/// Why a preview setting was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PreviewError {
    #[error("{0} stops: must be a finite number from -{MAX_EXPOSURE} to {MAX_EXPOSURE}")]
    Exposure(f32),
}

/// How the PNG preview is made from the linear frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Preview {
    exposure: f32,
    tone: Tone,
    /// `2^exposure`, computed once.
    scale: f32,
}

impl Default for Preview {
    /// Filmic at 0 EV (see the module doc for why).
    fn default() -> Preview {
        Preview { exposure: 0.0, tone: Tone::Filmic, scale: 1.0 }
    }
}

impl Preview {
    /// The plain preview: no exposure, clamped at 1 (for difference images and
    /// comparisons with other renderers' sRGB output).
    pub const CLIP: Preview = Preview { exposure: 0.0, tone: Tone::Clip, scale: 1.0 };

    /// A preview `exposure` stops brighter (negative: darker) through `tone`.
    pub fn new(exposure: f32, tone: Tone) -> Result<Preview, PreviewError> {
        if !(exposure.is_finite() && exposure.abs() <= MAX_EXPOSURE) {
            return Err(PreviewError::Exposure(exposure));
        }
        // `+ 0.0` makes −0 into 0, so both describe the same preview.
        let exposure = exposure + 0.0;
        Ok(Preview { exposure, tone, scale: exposure.exp2() })
    }

    pub fn exposure(&self) -> f32 {
        self.exposure
    }

    pub fn tone(&self) -> Tone {
        self.tone
    }

    /// The display value in `[0, 1]` of a linear channel value.
    pub fn display(&self, linear: f32) -> f32 {
        self.tone.apply(linear * self.scale)
    }

    /// The PNG byte of a linear channel value.
    pub fn encode(&self, linear: f32) -> u8 {
        srgb8(self.display(linear))
    }

    /// The settings as text, stored in the PNG (`hairblend.preview`) so that a
    /// resumed sequence can tell a preview made with other settings.
    pub fn describe(&self) -> String {
        format!("tone={} exposure={}", self.tone.name(), self.exposure)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 0, tiny, around 1 and the shoulder, and far beyond it.
    fn samples() -> Vec<f32> {
        let mut xs = vec![0.0, 1e-30, 1e-6, 1e-4];
        xs.extend((1..=20_000).map(|i| i as f32 * 5e-4)); // 0.0005 … 10, increasing
        xs.extend([100.0, 1e6, 1e20, 1e30, f32::MAX, f32::INFINITY]);
        xs
    }

    #[test]
    fn both_curves_are_monotone_start_at_zero_and_stay_in_zero_to_one() {
        for tone in Tone::ALL {
            assert_eq!(tone.apply(0.0), 0.0, "{tone:?}");
            let ys: Vec<f32> = samples().into_iter().map(|x| tone.apply(x)).collect();
            for (i, w) in ys.windows(2).enumerate() {
                assert!(w[1] >= w[0], "{tone:?} decreases after sample {i}: {} then {}", w[0], w[1]);
            }
            assert!(ys.iter().all(|y| (0.0..=1.0).contains(y)), "{tone:?}");
            assert_eq!(*ys.last().unwrap(), 1.0, "{tone:?}: +∞ is white");
            for bad in [f32::NAN, -1.0, -f32::MAX, f32::NEG_INFINITY] {
                assert_eq!(tone.apply(bad), 0.0, "{tone:?} at {bad}");
            }
        }
    }

    #[test]
    fn the_filmic_curve_is_narkowiczs_fit_and_keeps_highlights_apart() {
        // Published values of the fit (1 → ~0.8: the data were pre-exposed).
        assert!((aces_fitted(1.0) - 2.54 / 3.16).abs() < 1e-6);
        assert!((aces_fitted(0.18) - 0.086_724 / 0.324_932).abs() < 1e-5);
        // Strictly increasing below white: values clip would merge stay distinct.
        let (a, b, c) = (aces_fitted(1.5), aces_fitted(3.0), aces_fitted(6.0));
        assert!(a < b && b < c && c < 1.0, "{a} {b} {c}");
        assert_eq!(Tone::Clip.apply(1.5), Tone::Clip.apply(6.0));
        // White where the formula reaches 1, and continuous there.
        assert!((aces_fitted(ACES_WHITE * 0.9999) - 1.0).abs() < 1e-4);
        assert_eq!(aces_fitted(ACES_WHITE), 1.0);
        // The toe: darker than linear near black, so blacks stay black.
        assert!(aces_fitted(0.01) < 0.01);
    }

    #[test]
    fn one_stop_of_exposure_is_a_doubling_of_the_linear_value() {
        for tone in Tone::ALL {
            let base = Preview::new(0.0, tone).unwrap();
            let up = Preview::new(1.0, tone).unwrap();
            let down = Preview::new(-3.0, tone).unwrap();
            for x in [0.0, 0.01, 0.1, 0.3, 0.5, 0.7, 2.0, 5.0] {
                assert_eq!(up.display(x), base.display(2.0 * x), "{tone:?} at {x}");
                assert_eq!(down.display(x), base.display(x / 8.0), "{tone:?} at {x}");
            }
        }
        // The clipped preview at +1 EV turns 0.3 into sRGB of 0.6.
        assert_eq!(Preview::new(1.0, Tone::Clip).unwrap().encode(0.3), srgb8(0.6));
        assert_eq!(Preview::CLIP.encode(0.3), srgb8(0.3));
    }

    #[test]
    fn every_input_encodes_to_a_byte_at_every_allowed_exposure() {
        for ev in [-MAX_EXPOSURE, -1.5, 0.0, 7.0, MAX_EXPOSURE] {
            for tone in Tone::ALL {
                let p = Preview::new(ev, tone).unwrap();
                for x in samples().into_iter().chain([f32::NAN, -5.0]) {
                    let d = p.display(x);
                    assert!((0.0..=1.0).contains(&d), "{tone:?} {ev} EV at {x}: {d}");
                    let _ = p.encode(x);
                }
                assert_eq!(p.encode(f32::MAX), 255);
                assert_eq!(p.encode(0.0), 0);
            }
        }
    }

    #[test]
    fn bad_exposures_and_tone_names_are_refused_naming_the_choices() {
        for ev in [f32::NAN, f32::INFINITY, -f32::INFINITY, 20.5, -21.0, 1e9] {
            assert!(Preview::new(ev, Tone::Filmic).is_err(), "{ev}");
        }
        assert!(Preview::new(20.0, Tone::Filmic).is_ok() && Preview::new(-20.0, Tone::Clip).is_ok());
        let e = Preview::new(30.0, Tone::Clip).unwrap_err().to_string();
        assert!(e.contains("30") && e.contains("-20") && e.contains("20"), "{e}");
        assert_eq!("Filmic".parse::<Tone>(), Ok(Tone::Filmic));
        assert_eq!("clip".parse::<Tone>(), Ok(Tone::Clip));
        let e = "aces".parse::<Tone>().unwrap_err().to_string();
        assert!(e.contains("'aces'") && e.contains("clip, filmic"), "{e}");
        assert_eq!(Preview::default().describe(), "tone=filmic exposure=0");
        assert_eq!(Preview::new(-1.5, Tone::Clip).unwrap().describe(), "tone=clip exposure=-1.5");
    }
}
