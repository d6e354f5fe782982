//! Zero-copy inter-process communication between the controller and the
//! plant simulator over iceoryx2 shared memory.
//!
//! * [`messages`]: the `#[repr(C)]` message layouts and [`monotonic_ns`].
//! * [`services`]: service names and settings, opening and dead-node
//!   cleanup, the ports of the plant and of the controller (one generic
//!   [`Endpoint`]) and observers.
//! * [`error`]: typed errors, one per phase: [`SetupError`] (opening) and
//!   [`CycleError`] (publish, receive, wait), and [`IpcError`] for either.

pub mod error;
pub mod messages;
pub mod services;

pub use error::{CycleError, IpcError, SetupError};
pub use messages::{
    fault, lifecycle, mode, monotonic_ns, outcome, request, status, ControlRequest,
    ControlResponse, JointState, LayoutMismatch, Message, Refusal, ShapeMismatch, Telemetry,
    TorqueCommand, JOINTS, LAYOUT_VERSION, MAX_JOINTS, MAX_TASK_DIMENSION, SCARA_TASK_DIMENSION,
};
pub use services::{
    cleanup_dead_nodes, CleanupReport, ControllerPorts, Endpoint, IpcNode, IpcService, Observer,
    PlantPorts, ServiceNames, StateObserver, TelemetrySubscriber, Topic, TorqueObserver, WaitMode,
};
