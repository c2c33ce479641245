//! Named parameter sets. Units are metres; every head is centred at the origin,
//! looks along +Z and has Y up.

use super::{HairParams, Style};

/// The names [`HairParams::preset`] knows, for help texts and error messages.
pub const PRESET_NAMES: [&str; 5] = ["default", "paper", "tiny", "long", "curly"];

/// Hair strands in LeBlanc et al. (1991)'s head of hair.
pub const PAPER_STRANDS: u64 = 101_608;
/// Segments in LeBlanc et al. (1991)'s head of hair.
pub const PAPER_SEGMENTS: u64 = 810_326;

/// A medium-length, slightly wavy brown head of hair: the renderer's default scene,
/// made for a 1024x1024 portrait of a 0.1 m head at the origin.
pub fn default_params() -> HairParams {
    HairParams {
        strands: 30_000,
        points_per_strand: 16,
        segments_total: None,
        seed: 1991,
        head_center: [0.0, 0.0, 0.0],
        head_radii: [0.09, 0.1, 0.1],
        scalp_min_polar_deg: 0.0,
        scalp_max_polar_deg: 105.0,
        length: 0.24,
        length_jitter: 0.15,
        radius: 4.0e-5,
        tip_radius_scale: 0.6,
        style: Style::Wavy,
        wave_amplitude: 0.004,
        wave_frequency: 2.0,
        gravity: 1.0,
        jitter: 0.15,
        colour: Some([0.28, 0.16, 0.08]),
        colour_jitter: 0.15,
    }
}

/// The paper's hair: 101,608 straight hairs of 0.07 mm width in 810,326 segments
/// on a sphere of radius 0.1 m, shoulder length, hanging under gravity. The colour
/// is left to the scene (the paper treats it as a material parameter).
fn paper() -> HairParams {
    HairParams {
        strands: PAPER_STRANDS,
        points_per_strand: 9,
        segments_total: Some(PAPER_SEGMENTS),
        seed: 1991,
        head_radii: [0.1, 0.1, 0.1],
        scalp_max_polar_deg: 110.0,
        length: 0.25,
        length_jitter: 0.1,
        radius: 3.5e-5,
        tip_radius_scale: 1.0,
        style: Style::Straight,
        wave_amplitude: 0.0,
        jitter: 0.1,
        colour: None,
        colour_jitter: 0.0,
        ..default_params()
    }
}

/// A few hundred short strands: cheap enough for any test.
fn tiny() -> HairParams {
    HairParams { strands: 300, points_per_strand: 6, length: 0.1, ..default_params() }
}

fn long() -> HairParams {
    HairParams {
        strands: 40_000,
        points_per_strand: 28,
        scalp_max_polar_deg: 110.0,
        length: 0.45,
        wave_amplitude: 0.003,
        wave_frequency: 3.0,
        colour: Some([0.45, 0.3, 0.15]),
        ..default_params()
    }
}

fn curly() -> HairParams {
    HairParams {
        strands: 25_000,
        points_per_strand: 48,
        length: 0.2,
        style: Style::Curly,
        wave_amplitude: 0.007,
        wave_frequency: 6.0,
        gravity: 0.6,
        jitter: 0.25,
        colour: Some([0.12, 0.07, 0.04]),
        ..default_params()
    }
}

/// The preset called `name`, if there is one.
pub fn preset(name: &str) -> Option<HairParams> {
    Some(match name {
        "default" => default_params(),
        "paper" => paper(),
        "tiny" => tiny(),
        "long" => long(),
        "curly" => curly(),
        _ => return None,
    })
}
