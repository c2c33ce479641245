//! The integration tests, linked into one binary: a module per area (each was a
//! test binary of its own), the helpers they share in `common`.
//!
//! Run one area with a filter on its module path, e.g. `cargo test --test it golden::`
//! or `cargo test --test it cli::farm::`.

mod common;

mod animation;
mod cli;
mod golden;
mod hairbench;
mod hairconv;
mod hairgen;
mod import_real;
mod motion_blur;
mod mutation;
mod opacity;
mod out_of_core;
mod reference;
mod render_frame;
mod sequence;
mod skips;
mod stress;
