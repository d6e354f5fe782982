//! The daemons' shells around the pure core: the controller's fixed-rate loop
//! over iceoryx2, shutdown on SIGINT/SIGTERM, per-run reports, and the
//! conversion between the core's values and the wire messages.

pub mod controller;
pub mod report;
pub mod wire;

pub use report::{ControllerReport, PlantReport};

use std::sync::atomic::{AtomicBool, Ordering};

static STOP_REQUESTED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_termination_signal(_: libc::c_int) {
    STOP_REQUESTED.store(true, Ordering::SeqCst);
}

/// Installs SIGINT and SIGTERM handlers that only raise a flag (async-signal-safe);
/// the loops poll [`stop_requested`] and shut down cleanly.
pub fn install_signal_handlers() {
    for signal in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: the handler only stores to an atomic, which is async-signal-safe;
        // the sigaction struct is fully initialised before use.
        unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = on_termination_signal as *const () as usize;
            libc::sigemptyset(&mut action.sa_mask);
            action.sa_flags = 0;
            libc::sigaction(signal, &action, std::ptr::null_mut());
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

/// A daemon's failure, one line for the user.
#[derive(Debug)]
pub enum DaemonError {
    /// Shared-memory transport failure.
    Ipc(crate::ipc::IpcError),
    /// Report file could not be written.
    Report(String),
}

impl std::fmt::Display for DaemonError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Ipc(e) => write!(f, "{e}"),
            Self::Report(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for DaemonError {}

impl From<crate::ipc::IpcError> for DaemonError {
    fn from(e: crate::ipc::IpcError) -> Self {
        Self::Ipc(e)
    }
}
