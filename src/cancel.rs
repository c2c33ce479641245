//! Cancellation: a token that long work polls, owned by whoever started the work.
//!
//! Input: [`CancelToken::cancel`], called by the owner (a Ctrl-C handler that a
//! command-line tool installs with [`cancel_on_signals`], a UI, a farm wrapper, a
//! test). Output: [`CancelToken::is_cancelled`] turns true for every clone of that
//! token, and only for them. The renderer, the segment-file writer (and so
//! conversion, `hairgen` and a scene's `generate`), the exporters, the hair cache
//! and the sequence driver check it between strands, chunks, rows and frames, return
//! their "interrupted" error, and remove their temporaries as the error unwinds.
//!
//! Invariants: a token only goes from live to cancelled; a fresh token
//! ([`CancelToken::new`], or `Default`) is live whatever happened to others, so a
//! library user can cancel one render and start the next in the same process. There
//! is no process-wide flag. Cost: a relaxed atomic load per check, cheap enough to
//! make per strand.
//!
//! Rejected: the process-wide `static STOP` this replaces (after one Ctrl-C or
//! `request_stop`, every later render in the process failed); passing
//! `&AtomicBool` (nothing says who may set it, and it cannot be stored in settings
//! that outlive the caller's frame).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// A cancellation flag shared by its clones.
#[derive(Clone, Debug, Default)]
pub struct CancelToken(Arc<AtomicBool>);

impl CancelToken {
    /// A live token, unrelated to every other.
    pub fn new() -> CancelToken {
        CancelToken::default()
    }

    /// Asks all work holding a clone of this token to stop at its next check.
    pub fn cancel(&self) {
        self.0.store(true, Ordering::Relaxed);
    }

    /// Whether [`cancel`](Self::cancel) was called on this token or a clone.
    #[inline]
    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

/// Makes Ctrl-C and SIGTERM cancel `token` instead of killing the process (for the
/// binaries; a library user decides for itself). Best effort: `ctrlc` allows one
/// handler per process, and a second call is ignored (the first token stays the
/// one signals cancel).
pub fn cancel_on_signals(token: &CancelToken) {
    let token = token.clone();
    let _ = ctrlc::set_handler(move || token.cancel());
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cancelling_one_token_leaves_others_live() {
        let a = CancelToken::new();
        let clone = a.clone();
        let b = CancelToken::new();
        assert!(!a.is_cancelled());
        clone.cancel();
        assert!(a.is_cancelled() && clone.is_cancelled());
        assert!(!b.is_cancelled(), "a fresh token is live whatever happened to others");
        assert!(!CancelToken::default().is_cancelled());
    }
}
