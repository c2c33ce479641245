//! `cargo fuzz run scene`: see `fuzz/README.md` and `hairblend::fuzz::scene`.
//! Scenes are parsed in a sandbox folder of this process in the temporary folder
//! (`hairblend-fuzz-scene-PID`, a few KB, left there at exit).
#![no_main]

use hairblend::fuzz::SceneSandbox;
use libfuzzer_sys::fuzz_target;
use std::sync::OnceLock;

static SANDBOX: OnceLock<SceneSandbox> = OnceLock::new();

fn sandbox() -> &'static SceneSandbox {
    SANDBOX.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("hairblend-fuzz-scene-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        SceneSandbox::new(&dir).unwrap_or_else(|e| panic!("cannot make the sandbox {}: {e}", dir.display()))
    })
}

fuzz_target!(|data: &[u8]| {
    sandbox().run(data);
});
