//! What the services of a robot are: their names, the settings each is
//! opened with, the message each carries (the [`Topic`] trait) and the
//! iceoryx2 service type they share.
//!
//! Per robot there are three publish-subscribe services and two event
//! services (all `ipc::Service`: POSIX shared memory, inter-process):
//!
//! | service                                 | payload           | publisher      | subscribers           |
//! |-----------------------------------------|-------------------|----------------|-----------------------|
//! | `{prefix}pointwise/{robot}/joint_state` | [`JointState`]    | plant (1)      | controller, observers |
//! | `{prefix}pointwise/{robot}/torque_cmd`  | [`TorqueCommand`] | controller (1) | plant, observers      |
//! | `{prefix}pointwise/{robot}/telemetry`   | [`Telemetry`]     | controller (1) | loggers, observers    |
//! | `.../joint_state/event`                 | wake-up event     | plant          | controller, observers |
//! | `.../torque_cmd/event`                  | wake-up event     | controller     | plant, observers      |
//!
//! Every service is opened with the settings returned by one function
//! ([`joint_state_settings`], [`torque_settings`], [`telemetry_settings`],
//! [`event_settings`]), so the result is the same whichever process creates
//! it first; [`setup`](super::setup) reads them back after opening.
//!
//! All three pub-sub services use *safe overflow*: when a subscriber's buffer
//! is full the publisher replaces the oldest queued message. Publishing
//! therefore never blocks, whatever the subscribers do (slow, stuck or dead).

use iceoryx2::prelude::*;

use crate::ipc::messages::{JointState, Message, Telemetry, TorqueCommand};

/// The iceoryx2 service type used for all pointwise services: shared memory,
/// inter-process, single-threaded ports.
pub type IpcService = ipc::Service;

/// iceoryx2 node type used by all ports.
pub type IpcNode = Node<IpcService>;

/// Subscriber buffer (messages) of the ports the daemons use themselves: the
/// controller's joint-state subscriber and the plant's torque subscriber.
/// They only need the newest message; a few slots keep a burst from being
/// overwritten before it is drained.
pub const PORT_BUFFER: usize = 4;

/// Largest subscriber buffer (messages) an observer or telemetry subscriber
/// may ask for. This is the services' `subscriber_max_buffer_size`.
pub const MAX_OBSERVER_BUFFER: usize = 4096;

/// Samples a subscriber may hold at once. Receive functions copy the payload
/// out and release the sample immediately, so 2 is plenty.
pub const MAX_BORROWED: usize = 2;

/// Samples a publisher may loan at once (one is loaned, written and sent).
pub const MAX_LOANS: usize = 2;

/// Nodes (processes, or node instances in tests) that may open one service.
pub const MAX_NODES: usize = 16;

/// Names of the services of one robot.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceNames {
    /// Robot name as given.
    pub robot: String,
    /// `{prefix}pointwise/{robot}/joint_state`
    pub joint_state: String,
    /// `{prefix}pointwise/{robot}/torque_cmd`
    pub torque_cmd: String,
    /// `{prefix}pointwise/{robot}/telemetry`
    pub telemetry: String,
    /// `{prefix}pointwise/{robot}/joint_state/event`: notified after each state.
    pub joint_state_event: String,
    /// `{prefix}pointwise/{robot}/torque_cmd/event`: notified after each command.
    pub torque_cmd_event: String,
    /// `{prefix}pointwise/{robot}/control`: the controller's request-response
    /// control service (status, lifecycle, parameters).
    pub control: String,
    /// `{prefix}pointwise/{robot}/plant_control`: the plant's (driver's)
    /// request-response control service (status, lifecycle).
    pub plant_control: String,
}

impl ServiceNames {
    /// Service names for `robot`. `prefix` is normally empty; tests pass a
    /// unique prefix (it is prepended verbatim, so end it with `/` or `_`).
    pub fn new(prefix: &str, robot: &str) -> Self {
        let base = format!("{prefix}pointwise/{robot}");
        let joint_state = format!("{base}/joint_state");
        let torque_cmd = format!("{base}/torque_cmd");
        Self {
            robot: robot.to_owned(),
            joint_state_event: format!("{joint_state}/event"),
            torque_cmd_event: format!("{torque_cmd}/event"),
            telemetry: format!("{base}/telemetry"),
            control: format!("{base}/control"),
            plant_control: format!("{base}/plant_control"),
            joint_state,
            torque_cmd,
        }
    }
}

/// Settings of a publish-subscribe service (see the `*_settings` functions).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PubSubSettings {
    /// Publishers allowed at once.
    pub max_publishers: usize,
    /// Subscribers allowed at once.
    pub max_subscribers: usize,
    /// Nodes allowed to open the service at once.
    pub max_nodes: usize,
    /// Largest buffer (messages) a subscriber may request.
    pub subscriber_max_buffer_size: usize,
    /// Samples a subscriber may hold at once.
    pub subscriber_max_borrowed_samples: usize,
    /// Messages a newly connected subscriber receives from the past.
    pub history_size: usize,
    /// Full subscriber buffers drop their oldest message instead of blocking
    /// the publisher.
    pub enable_safe_overflow: bool,
}

/// Joint-state service: one plant per robot (`max_publishers = 1`), history 1
/// so that a controller (or observer) that starts after the plant receives the
/// latest state as soon as the plant publishes next, safe overflow.
pub const fn joint_state_settings() -> PubSubSettings {
    PubSubSettings {
        max_publishers: 1,
        max_subscribers: 4,
        max_nodes: MAX_NODES,
        subscriber_max_buffer_size: MAX_OBSERVER_BUFFER,
        subscriber_max_borrowed_samples: MAX_BORROWED,
        history_size: 1,
        enable_safe_overflow: true,
    }
}

/// Torque-command service: exactly one controller (`max_publishers = 1`),
/// history 0 (a restarted plant must never apply an old command), up to 4
/// subscribers with buffers up to [`MAX_OBSERVER_BUFFER`] so a test observer
/// can see every command, safe overflow.
pub const fn torque_settings() -> PubSubSettings {
    PubSubSettings {
        max_publishers: 1,
        max_subscribers: 4,
        max_nodes: MAX_NODES,
        subscriber_max_buffer_size: MAX_OBSERVER_BUFFER,
        subscriber_max_borrowed_samples: MAX_BORROWED,
        history_size: 0,
        enable_safe_overflow: true,
    }
}

/// Telemetry service: one controller, up to 4 subscribers (loggers, tools),
/// history 0, safe overflow: a slow or stuck subscriber loses its oldest
/// records and the controller never blocks.
pub const fn telemetry_settings() -> PubSubSettings {
    PubSubSettings {
        max_publishers: 1,
        max_subscribers: 4,
        max_nodes: MAX_NODES,
        subscriber_max_buffer_size: MAX_OBSERVER_BUFFER,
        subscriber_max_borrowed_samples: MAX_BORROWED,
        history_size: 0,
        enable_safe_overflow: true,
    }
}

/// Settings of an event (wake-up) service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EventSettings {
    /// Notifiers allowed at once.
    pub max_notifiers: usize,
    /// Listeners allowed at once.
    pub max_listeners: usize,
    /// Nodes allowed to open the service at once.
    pub max_nodes: usize,
    /// Largest event id (only the default id 0 is used).
    pub event_id_max_value: usize,
}

/// Both wake-up event services: no deadline, no notifier created/dropped/dead
/// events (a wake-up always means "a message was sent").
pub const fn event_settings() -> EventSettings {
    EventSettings {
        max_notifiers: 2,
        max_listeners: 8,
        max_nodes: MAX_NODES,
        event_id_max_value: 15,
    }
}

/// Binds a message type to its service. Implemented for [`JointState`],
/// [`TorqueCommand`] and [`Telemetry`].
pub trait Topic: Message {
    /// Name of the pub-sub service carrying this message.
    fn service_name(names: &ServiceNames) -> &str;
    /// Name of the wake-up event service, if the topic has one.
    fn event_name(names: &ServiceNames) -> Option<&str>;
    /// Settings of the pub-sub service.
    fn settings() -> PubSubSettings;
}

impl Topic for JointState {
    fn service_name(names: &ServiceNames) -> &str {
        &names.joint_state
    }
    fn event_name(names: &ServiceNames) -> Option<&str> {
        Some(&names.joint_state_event)
    }
    fn settings() -> PubSubSettings {
        joint_state_settings()
    }
}

impl Topic for TorqueCommand {
    fn service_name(names: &ServiceNames) -> &str {
        &names.torque_cmd
    }
    fn event_name(names: &ServiceNames) -> Option<&str> {
        Some(&names.torque_cmd_event)
    }
    fn settings() -> PubSubSettings {
        torque_settings()
    }
}

impl Topic for Telemetry {
    fn service_name(names: &ServiceNames) -> &str {
        &names.telemetry
    }
    fn event_name(_names: &ServiceNames) -> Option<&str> {
        None
    }
    fn settings() -> PubSubSettings {
        telemetry_settings()
    }
}

/// Longest iceoryx2 node name a pointwise process takes (characters).
pub const MAX_NODE_NAME: usize = 64;

/// Checks a node name given on a command line: 1 to [`MAX_NODE_NAME`] ASCII
/// letters, digits, `-`, `_` or `.` (an empty name was accepted before and
/// made every node of a robot indistinguishable).
pub fn check_node_name(name: &str) -> Result<(), String> {
    let ok = (1..=MAX_NODE_NAME).contains(&name.len())
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c));
    if ok {
        Ok(())
    } else {
        let shown: String = name.chars().take(40).collect();
        Err(format!(
            "{shown:?} must be 1 to {MAX_NODE_NAME} ASCII letters, digits, '-', '_' or '.'"
        ))
    }
}
