//! `cargo fuzz run mesh_obj`: see `fuzz/README.md` and `hairblend::fuzz`.
#![no_main]

use hairblend::fuzz::Target;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    Target::MeshObj.run(data);
});
