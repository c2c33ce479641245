//! The logic of the `hairbench` program (the binary only parses arguments):
//! comparing renders, sweeping settings for time against error, and measuring
//! throughput per stage and scaling with the hair's size.
//!
//! [`tradeoff`] renders a scene's reference once (cached), then the fast path at
//! many settings, timing and measuring each; [`plot`] draws the result as SVG;
//! [`realdata`] prepares the segment files of the real-data benchmark scenes.

pub mod plot;
pub mod realdata;
pub mod scale;
pub mod throughput;
pub mod tradeoff;

use hairblend::metrics::{Comparison, Mask};

/// One line of text per comparison, for people.
pub fn describe(c: &Comparison) -> String {
    let mask = match c.mask {
        Mask::All => "all pixels",
        Mask::Hair => "hair pixels",
    };
    let mut s = format!(
        "{} {mask}\nRGB    RMSE {:.6}  PSNR {:.2} dB  mean |e| {:.6}  max |e| {:.6}\nalpha  RMSE {:.6}  PSNR {:.2} dB  mean |e| {:.6}  max |e| {:.6}",
        c.pixels,
        c.rgb.rmse,
        c.rgb.psnr,
        c.rgb.mean_abs,
        c.rgb.max_abs,
        c.alpha.rmse,
        c.alpha.psnr,
        c.alpha.mean_abs,
        c.alpha.max_abs
    );
    if let Some(e) = &c.coverage {
        s += &format!(
            "\nhair.A RMSE {:.6}  PSNR {:.2} dB  mean |e| {:.6}  max |e| {:.6}  (the hair's coverage)",
            e.rmse, e.psnr, e.mean_abs, e.max_abs
        );
    }
    s += &format!("\nluminance {:+.2} % of the reference's", c.luminance_pct);
    if let Some(f) = c.flip {
        s += &format!("\nFLIP   mean {f:.6}");
    }
    s
}

/// Prints a line to stdout, quietly giving up when the reader has gone (a pipe
/// into `head`), instead of `println!`'s panic: [`hairblend::console::print_line`].
pub use hairblend::console::print_line;

/// Image size and thread overrides shared by the subcommands that render a scene.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct FrameArgs {
    /// Override the image width in pixels [default: the scene's].
    #[arg(long, value_name = "W")]
    pub width: Option<u32>,
    /// Override the image height in pixels [default: the scene's].
    #[arg(long, value_name = "H")]
    pub height: Option<u32>,
    /// Worker threads [default: all cores].
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
}

impl FrameArgs {
    /// Applies the size overrides to `scene`'s camera and checks the result.
    pub fn apply(&self, scene: &mut hairblend::scene::Scene) -> Result<(), String> {
        if let Some(w) = self.width {
            scene.camera.width = w;
        }
        if let Some(h) = self.height {
            scene.camera.height = h;
        }
        scene.camera.validate().map_err(|e| format!("--width/--height: {e}"))
    }
}
