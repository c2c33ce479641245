//! `cargo fuzz run import_tressfx_ascii`: see `fuzz/README.md` and `hairblend::fuzz`.
#![no_main]

use hairblend::fuzz::Target;
use hairblend::ingest::import::HairFormat;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    Target::Import(HairFormat::TressFxAscii).run(data);
});
