//! Standard output of the command-line tools, quiet when its reader goes away.
//!
//! Input: text from [`outln!`](crate::outln) and [`out!`](crate::out) (the tools'
//! `println!` and `print!`). Output: the text on stdout; once a write fails
//! because the reader has gone (`hairconv info f.hsf | head -1`: `EPIPE`, as Rust
//! ignores `SIGPIPE`), later writes are skipped and the tool finishes its work and
//! exits as it would have, instead of `println!`'s panic and backtrace (exit 101).
//!
//! Invariant: only a closed pipe is swallowed; any other write error (a full
//! disk behind a redirect) is reported on stderr once. Cost: one locked write per
//! call, as `println!`.

use std::fmt;
use std::io::{ErrorKind, Write};
use std::sync::atomic::{AtomicBool, Ordering};

static CLOSED: AtomicBool = AtomicBool::new(false);

/// Writes `args` to stdout; see the module notes on a closed pipe.
pub fn write(args: fmt::Arguments<'_>) {
    if CLOSED.load(Ordering::Relaxed) {
        return;
    }
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_fmt(args).and_then(|()| out.flush()) {
        // Report a failure that is not the reader going away, once.
        if e.kind() != ErrorKind::BrokenPipe && !CLOSED.load(Ordering::Relaxed) {
            eprintln!("stdout: {e}");
        }
        CLOSED.store(true, Ordering::Relaxed);
    }
}

/// Whether stdout's reader has gone (or writing to it failed).
pub fn closed() -> bool {
    CLOSED.load(Ordering::Relaxed)
}

/// Prints a line to stdout, quietly giving up when the reader has gone.
pub fn print_line(text: &str) {
    write(format_args!("{text}\n"));
}

/// `println!` for the tools: quiet when stdout's reader has gone ([`crate::console`]).
#[macro_export]
macro_rules! outln {
    () => { $crate::console::write(format_args!("\n")) };
    ($($arg:tt)*) => { $crate::console::write(format_args!("{}\n", format_args!($($arg)*))) };
}

/// `print!` for the tools: quiet when stdout's reader has gone ([`crate::console`]).
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => { $crate::console::write(format_args!($($arg)*)) };
}
