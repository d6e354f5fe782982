//! iceoryx2 services and ports of one robot, in four parts:
//!
//! * [`topics`]: what the services are — names, settings, the [`Topic`] of
//!   each message, and the service table.
//! * [`setup`]: opening nodes and services (settings read back), the retry
//!   while a peer is creating a service, and [`cleanup_dead_nodes`].
//! * [`endpoint`]: the ports — one generic [`Endpoint`], opened as the
//!   plant's [`PlantPorts`] or the controller's [`ControllerPorts`], and the
//!   passive [`Observer`]; the foreign-layout rule, the hot-path promises and
//!   the threading rule.
//! * `port` (private): the publisher, subscriber and listener internals both
//!   are made of.
//!
//! Everything public is re-exported here.

pub mod control;
pub mod endpoint;
mod port;
pub mod setup;
mod stale;
pub mod topics;

pub use control::{
    control_settings, list_robots, unsupported_layout, AttachedNode, ControlClient, ControlError,
    ControlServer, ControlSettings, ReceivedRequest, RobotOnMachine,
};
pub use endpoint::{
    ControllerPorts, Endpoint, Observer, PlantPorts, StateObserver, TelemetrySubscriber,
    TorqueObserver,
};
pub use port::{WaitMode, POLL_INTERVAL};
pub use setup::{cleanup_dead_nodes, pinned_config, CleanupReport, CLEANUP_TIMEOUT, CREATION_WAIT};
pub use topics::{check_node_name, MAX_NODE_NAME};
pub use topics::{
    event_settings, joint_state_settings, telemetry_settings, torque_settings, EventSettings,
    IpcNode, IpcService, PubSubSettings, ServiceNames, Topic, MAX_BORROWED, MAX_LOANS, MAX_NODES,
    MAX_OBSERVER_BUFFER, PORT_BUFFER,
};

#[cfg(test)]
mod tests;
