//! `cargo fuzz run segment_file`: see `fuzz/README.md` and `hairblend::fuzz`.
#![no_main]

use hairblend::fuzz::Target;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    Target::SegmentFile.run(data);
});
