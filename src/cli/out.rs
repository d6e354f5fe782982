//! What the command line prints. Every line a command prints on stdout goes
//! through [`outln!`] / [`out!`], which return a [`StdoutError`] instead of
//! panicking as `println!` does: stdout on a full disk (`> /dev/full`) is
//! then one error line and exit 1, and a closed pipe (`pointwise info FILE
//! | head -1`) ends the process as it ends coreutils, quietly, by the
//! SIGPIPE it ignored ([`exit_quietly_on_broken_pipe`]). Lines on stderr go
//! through [`errln!`], which drops what cannot be written (there is nowhere
//! left to say it).
//!
//! Why a write function and not SIGPIPE's default disposition restored at
//! the start of `main`: this binary is also the controller daemon and the
//! launcher, and a signal from a socket write inside the IPC must never end
//! a process that holds an arm; here only stdout's own closed pipe does.

use std::fmt;
use std::io::{self, Write};

/// A line on stdout: `outln!("{} samples", n)?`.
macro_rules! outln {
    () => {
        $crate::cli::out::stdout(format_args!("\n"))
    };
    ($($arg:tt)*) => {
        $crate::cli::out::stdout(format_args!("{}\n", format_args!($($arg)*)))
    };
}

/// Text on stdout without a line end: `out!("{text}")?`.
macro_rules! out {
    ($($arg:tt)*) => {
        $crate::cli::out::stdout(format_args!($($arg)*))
    };
}

/// A line on stderr; dropped when stderr cannot take it.
macro_rules! errln {
    ($($arg:tt)*) => {
        $crate::cli::out::stderr(format_args!("{}\n", format_args!($($arg)*)))
    };
}

/// Stdout could not be written.
#[derive(Debug)]
pub struct StdoutError(pub io::Error);

impl StdoutError {
    /// Whether the reader of the pipe went away (EPIPE).
    pub fn broken_pipe(&self) -> bool {
        self.0.kind() == io::ErrorKind::BrokenPipe
    }
}

impl fmt::Display for StdoutError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if pointwise::output::is_disk_full(&self.0) {
            write!(f, "cannot write to stdout: disk full")
        } else {
            write!(f, "cannot write to stdout: {}", self.0)
        }
    }
}

impl std::error::Error for StdoutError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.0)
    }
}

/// Writes `args` to stdout and flushes it.
pub fn stdout(args: fmt::Arguments) -> Result<(), StdoutError> {
    let mut out = io::stdout().lock();
    out.write_fmt(args)
        .and_then(|()| out.flush())
        .map_err(StdoutError)
}

/// Writes `bytes` to stdout and flushes it.
pub fn stdout_bytes(bytes: &[u8]) -> Result<(), StdoutError> {
    let mut out = io::stdout().lock();
    out.write_all(bytes)
        .and_then(|()| out.flush())
        .map_err(StdoutError)
}

/// Writes `args` to stderr, dropping what cannot be written.
pub fn stderr(args: fmt::Arguments) {
    let _ = io::stderr().lock().write_fmt(args);
}

/// When `e` is a closed pipe on stdout, ends the process as coreutils end:
/// by SIGPIPE (default disposition, so the shell sees 128 + 13), without a
/// word. Returns otherwise.
pub fn exit_quietly_on_broken_pipe(e: &(dyn std::error::Error + 'static)) {
    if e.downcast_ref::<StdoutError>()
        .is_some_and(StdoutError::broken_pipe)
    {
        // SAFETY: resetting a signal's disposition and raising it in this
        // process; nothing runs after it but the exit below, if it returns.
        unsafe {
            libc::signal(libc::SIGPIPE, libc::SIG_DFL);
            libc::raise(libc::SIGPIPE);
        }
        std::process::exit(128 + libc::SIGPIPE);
    }
}
