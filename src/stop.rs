//! Stopping on SIGINT and SIGTERM: one process-wide flag that long work polls.
//!
//! Input: the signal (through [`install_handler`], which every command-line tool
//! calls first) or a direct [`request`]. Output: [`requested`] turns true; the
//! renderer, the segment-file writer (and so `hairconv convert`, `hairgen` and a
//! scene's `generate`) and the exporters check it between strands, chunks and
//! rows, return an "interrupted" error, and their temporaries are removed as the
//! error unwinds (writers remove their `.tmp-PID` file when dropped unfinished).
//! The tool then exits non-zero.
//!
//! Invariant: the flag only ever goes from false to true in a process. Cost: a
//! relaxed atomic load per check, cheap enough to make per strand.

use std::sync::atomic::{AtomicBool, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);

/// Asks all work in this process to stop at its next check.
pub fn request() {
    STOP.store(true, Ordering::Relaxed);
}

/// Whether [`request`] was called (or a signal arrived).
#[inline]
pub fn requested() -> bool {
    STOP.load(Ordering::Relaxed)
}

/// Makes Ctrl-C and SIGTERM call [`request`] instead of killing the process.
/// Best effort: a second handler in the same process is refused by `ctrlc` and
/// ignored here (the first one already sets the same flag).
pub fn install_handler() {
    let _ = ctrlc::set_handler(request);
}
