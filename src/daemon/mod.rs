//! The daemons' shells around the pure core: the controller's fixed-rate loop
//! over iceoryx2, shutdown on SIGINT/SIGTERM, per-run reports, and the
//! conversion between the core's values and the wire messages.

pub mod control;
pub mod controller;
pub mod core;
pub mod parameters;
pub mod report;
pub mod wire;

pub use pointwise_driver::report::PlantReport;
pub use report::ControllerReport;

pub use pointwise_driver::signals::{install_signal_handlers, request_stop, stop_requested};

/// A daemon's failure, one line for the user.
#[derive(Debug)]
pub enum DaemonError {
    /// Shared-memory transport failure.
    Ipc(crate::ipc::IpcError),
    /// Report file could not be written.
    Report(String),
    /// The scenario could not build the controller (names the field).
    Scenario(String),
}

impl std::fmt::Display for DaemonError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Ipc(e) => write!(f, "{e}"),
            Self::Report(e) => write!(f, "{e}"),
            Self::Scenario(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for DaemonError {}

impl From<pointwise_driver::report::ReportWriteError> for DaemonError {
    fn from(e: pointwise_driver::report::ReportWriteError) -> Self {
        Self::Report(e.to_string())
    }
}

impl From<crate::ipc::IpcError> for DaemonError {
    fn from(e: crate::ipc::IpcError) -> Self {
        Self::Ipc(e)
    }
}

impl From<crate::ipc::SetupError> for DaemonError {
    fn from(e: crate::ipc::SetupError) -> Self {
        Self::Ipc(e.into())
    }
}

impl From<crate::ipc::CycleError> for DaemonError {
    fn from(e: crate::ipc::CycleError) -> Self {
        Self::Ipc(e.into())
    }
}
