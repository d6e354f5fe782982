//! Setting up: nodes, services opened with their settings read back, the
//! retry while a peer is creating the same service, and the cleanup of nodes
//! whose process died.
//!
//! A peer with another message layout cannot open a service (iceoryx2
//! compares type name, size and alignment), and after opening the settings
//! are read back and must match exactly ([`SetupError::SettingsMismatch`]):
//! iceoryx2 itself only checks that an existing service offers at least what
//! is requested.
//!
//! Everything here allocates and may log; none of it runs in a cycle.

use std::sync::Arc;
use std::time::Duration;

use iceoryx2::node::{NodeCleanupFailure, NodeView};
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

use super::topics::{event_settings, EventSettings, IpcNode, IpcService, PubSubSettings, Topic};
use crate::ipc::error::SetupError;

/// Result of [`cleanup_dead_nodes`].
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct CleanupReport {
    /// Dead nodes found.
    pub dead: usize,
    /// Dead nodes whose stale resources were removed (by us or concurrently by
    /// another process).
    pub cleaned: usize,
    /// Dead nodes another process was still cleaning up after
    /// [`CLEANUP_TIMEOUT`].
    pub skipped: usize,
    /// Dead nodes that could not be cleaned (e.g. insufficient permissions).
    pub failed: usize,
}

/// How long [`cleanup_dead_nodes`] waits per dead node when another thread
/// or process is already cleaning it up.
pub const CLEANUP_TIMEOUT: Duration = Duration::from_secs(1);

/// Attempts per dead node when a cleanup fails half-way (e.g. racing with
/// another process cleaning the same node).
const CLEANUP_ATTEMPTS: u32 = 3;

/// Removes the stale resources (ports, services, shared memory) left behind
/// by nodes whose process died, under the global iceoryx2 config. When
/// another instance is cleaning a node concurrently it waits for it (up to
/// [`CLEANUP_TIMEOUT`] per node), so on `Ok` the dead nodes are gone unless
/// counted in `skipped`/`failed`. Called by
/// [`PlantPorts::open`](super::PlantPorts::open) and
/// [`ControllerPorts::open`](super::ControllerPorts::open) before they
/// create their node; a crashed controller would otherwise keep "owning" the
/// torque service.
pub fn cleanup_dead_nodes() -> Result<CleanupReport, SetupError> {
    let config = pinned_config();
    let mut dead = Vec::new();
    Node::<IpcService>::list(config, |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    })
    .map_err(SetupError::NodeList)?;

    let mut report = CleanupReport {
        dead: dead.len(),
        ..CleanupReport::default()
    };
    for view in dead {
        let id = *view.id();
        let name = view
            .details()
            .as_ref()
            .map(|d| d.name().as_str().to_owned())
            .unwrap_or_default();
        let mut view = view;
        let mut attempts = 0;
        loop {
            attempts += 1;
            match view.blocking_remove_stale_resources(CLEANUP_TIMEOUT) {
                Ok(()) => {
                    report.cleaned += 1;
                    tracing::info!(node = %name, id = ?id, "removed stale resources of dead iceoryx2 node");
                    break;
                }
                Err(NodeCleanupFailure::ResourcesAlreadyCleanedUp) => {
                    report.cleaned += 1;
                    break;
                }
                Err(NodeCleanupFailure::AnotherInstanceIsCleaningUpTheNode) => {
                    report.skipped += 1;
                    break;
                }
                Err(e) => {
                    // A cleanup racing with another process can fail half-way;
                    // look again: gone = the other one finished, still dead =
                    // try once more.
                    match Node::<IpcService>::state_of(config, id) {
                        Ok(None) => {
                            report.cleaned += 1;
                            break;
                        }
                        Ok(Some(NodeState::Dead(again))) if attempts < CLEANUP_ATTEMPTS => {
                            view = again;
                        }
                        _ => {
                            report.failed += 1;
                            tracing::warn!(node = %name, id = ?id, error = %e, "cannot remove stale resources of dead iceoryx2 node");
                            break;
                        }
                    }
                }
            }
        }
    }
    Ok(report)
}

/// [`cleanup_dead_nodes`] before a daemon opens its ports: logs what it did,
/// and a failure only warns (the daemon may still be able to start).
pub(super) fn cleanup_at_startup() {
    match cleanup_dead_nodes() {
        Ok(r) if r.dead > 0 => tracing::info!(?r, "dead-node cleanup"),
        Ok(_) => {}
        Err(e) => tracing::warn!(error = %e, "dead-node cleanup failed, continuing"),
    }
}

/// The iceoryx2 configuration of every pointwise process: iceoryx2's built-in
/// defaults, pinned. iceoryx2 would otherwise read an `iceoryx2.toml` from the
/// working directory's `config/` (and from the user's and the system's config
/// directories), so two daemons started in different directories could open
/// different robots' worlds without either saying so.
pub fn pinned_config() -> &'static Config {
    static PINNED: std::sync::OnceLock<Config> = std::sync::OnceLock::new();
    PINNED.get_or_init(Config::default)
}

/// Creates node `node_name` with iceoryx2's signal handling off (the daemons
/// install their own SIGINT/SIGTERM handlers, a flag the loops poll) and the
/// [`pinned_config`].
pub(super) fn create_node(node_name: &str) -> Result<IpcNode, SetupError> {
    let name = NodeName::new(node_name).map_err(|source| SetupError::InvalidNodeName {
        name: node_name.to_owned(),
        source,
    })?;
    NodeBuilder::new()
        .name(&name)
        .config(pinned_config())
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<IpcService>()
        .map_err(|source| SetupError::NodeCreate {
            node: node_name.to_owned(),
            source,
        })
}

/// `name` as an iceoryx2 service name.
fn service_name(name: &str) -> Result<ServiceName, SetupError> {
    ServiceName::new(name).map_err(|source| SetupError::InvalidServiceName {
        name: name.to_owned(),
        source,
    })
}

/// An opened publish-subscribe service of `T`, ready to make ports.
type PubSubService<T> = PubSubFactory<IpcService, T, ()>;

/// Opens (or creates) the publish-subscribe service `name` of `T` with
/// [`Topic::settings`], reads the settings back and refuses any difference.
/// Returns the service and its name, shared with every error of its ports.
pub(super) fn open_pubsub<T: Topic>(
    node: &IpcNode,
    name: &str,
) -> Result<(PubSubService<T>, Arc<str>), SetupError> {
    use iceoryx2::service::builder::publish_subscribe::{
        PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError as E,
    };
    let s = T::settings();
    let sname = service_name(name)?;
    let service = retry_while_in_creation(
        || {
            node.service_builder(&sname)
                .publish_subscribe::<T>()
                .max_publishers(s.max_publishers)
                .max_subscribers(s.max_subscribers)
                .max_nodes(s.max_nodes)
                .subscriber_max_buffer_size(s.subscriber_max_buffer_size)
                .subscriber_max_borrowed_samples(s.subscriber_max_borrowed_samples)
                .history_size(s.history_size)
                .enable_safe_overflow(s.enable_safe_overflow)
                .open_or_create()
        },
        |e| {
            matches!(
                e,
                E::PublishSubscribeOpenError(PublishSubscribeOpenError::HangsInCreation)
            )
        },
    )
    .map_err(|source| SetupError::OpenPubSub {
        service: name.into(),
        source,
    })?;
    // iceoryx2 only checks that an existing service offers *at least* what is
    // requested; insist on the exact settings (e.g. max_publishers == 1).
    let c = service.static_config();
    let found = PubSubSettings {
        max_publishers: c.max_publishers(),
        max_subscribers: c.max_subscribers(),
        max_nodes: c.max_nodes(),
        subscriber_max_buffer_size: c.subscriber_max_buffer_size(),
        subscriber_max_borrowed_samples: c.subscriber_max_borrowed_samples(),
        history_size: c.history_size(),
        enable_safe_overflow: c.has_safe_overflow(),
    };
    if found != s {
        return Err(SetupError::SettingsMismatch {
            service: name.into(),
            found: format!("{found:?}"),
            expected: format!("{s:?}"),
        });
    }
    Ok((service, name.into()))
}

/// How long a service that another process is creating at the same moment
/// may stay "in creation" before opening gives up.
pub const CREATION_WAIT: Duration = Duration::from_secs(2);

/// Calls `open` again while it fails because another process is creating the
/// same service right now (two daemons starting together), up to [`CREATION_WAIT`].
fn retry_while_in_creation<S, E>(
    mut open: impl FnMut() -> Result<S, E>,
    in_creation: impl Fn(&E) -> bool,
) -> Result<S, E> {
    let start = std::time::Instant::now();
    loop {
        match open() {
            Err(e) if in_creation(&e) && start.elapsed() < CREATION_WAIT => {
                std::thread::sleep(Duration::from_millis(5));
            }
            other => return other,
        }
    }
}

/// Opens (or creates) the event service `name` with [`event_settings`]
/// (no deadline, no notifier events), reads the settings back and refuses any
/// difference. Returns the service and its name.
pub(super) fn open_event(
    node: &IpcNode,
    name: &str,
) -> Result<(EventFactory<IpcService>, Arc<str>), SetupError> {
    use iceoryx2::service::builder::event::{EventOpenError, EventOpenOrCreateError as E};
    let s = event_settings();
    let sname = service_name(name)?;
    let service = retry_while_in_creation(
        || {
            node.service_builder(&sname)
                .event()
                .max_notifiers(s.max_notifiers)
                .max_listeners(s.max_listeners)
                .max_nodes(s.max_nodes)
                .event_id_max_value(s.event_id_max_value)
                .disable_deadline()
                .disable_notifier_created_event()
                .disable_notifier_dropped_event()
                .disable_notifier_dead_event()
                .open_or_create()
        },
        |e| matches!(e, E::EventOpenError(EventOpenError::HangsInCreation)),
    )
    .map_err(|source| SetupError::OpenEvent {
        service: name.into(),
        source,
    })?;
    let c = service.static_config();
    let found = EventSettings {
        max_notifiers: c.max_notifiers(),
        max_listeners: c.max_listeners(),
        max_nodes: c.max_nodes(),
        event_id_max_value: c.event_id_max_value(),
    };
    let extras_off = c.deadline().is_none()
        && c.notifier_created_event().is_none()
        && c.notifier_dropped_event().is_none()
        && c.notifier_dead_event().is_none();
    if found != s || !extras_off {
        return Err(SetupError::SettingsMismatch {
            service: name.into(),
            found: format!("{c:?}"),
            expected: format!("{s:?} without deadline or notifier events"),
        });
    }
    Ok((service, name.into()))
}
