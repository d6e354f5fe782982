//! Shutdown on SIGINT and SIGTERM: the handlers only raise a flag, and every
//! loop (the driver runner, the controller daemon) polls it between cycles.
//!
//! The handlers are registered with `signal-hook` (its `flag` module stores to
//! an atomic and nothing else, which is async-signal-safe), instead of raw
//! `sigaction` calls.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, LazyLock};

/// The flag both signals raise; shared with signal-hook's handlers.
static STOP_REQUESTED: LazyLock<Arc<AtomicBool>> =
    LazyLock::new(|| Arc::new(AtomicBool::new(false)));

/// Installs SIGINT and SIGTERM handlers that only raise a flag; the loops poll
/// [`stop_requested`] and shut down cleanly. Calling it again adds nothing
/// observable (the same flag is raised twice).
pub fn install_signal_handlers() {
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        // Registration only fails for signals that may not be handled
        // (SIGKILL, SIGSTOP, ...), never for these two.
        if let Err(e) = signal_hook::flag::register(signal, Arc::clone(&STOP_REQUESTED)) {
            tracing::warn!("cannot handle signal {signal}: {e}");
        }
    }
}

/// True once SIGINT or SIGTERM arrived (or [`request_stop`] was called).
pub fn stop_requested() -> bool {
    STOP_REQUESTED.load(Ordering::SeqCst)
}

/// Asks the running loop to stop, as a signal would.
pub fn request_stop() {
    STOP_REQUESTED.store(true, Ordering::SeqCst);
}
