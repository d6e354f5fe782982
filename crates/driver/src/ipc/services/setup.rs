//! Setting up: nodes, services opened with their settings read back, the
//! retry while a peer is creating the same service, and the cleanup of nodes
//! whose process died.
//!
//! A peer with another message layout cannot open a service (iceoryx2 0.10
//! requires the same type name and size, and an alignment no larger than the
//! service's), and after opening the settings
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

use super::stale::{
    remove_empty_dynamic_configs, remove_locked_node_files, remove_orphan_node_dirs,
    remove_stale_static_config, StaleConfig,
};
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
        // A node killed while iceoryx2 wrote one of its tags leaves that file
        // locked; iceoryx2 does not list it, so its cleanup (ours, or the one
        // iceoryx2 runs when a node is created) cannot remove the node's
        // directory and fails with `InternalError`, for ever. The node is
        // dead: remove those first.
        let locked = remove_locked_node_files(config, &id);
        if locked > 0 {
            tracing::info!(node = %name, id = ?id, files = locked, "removed half-created files of dead iceoryx2 node");
        }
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
    if check_root().is_err() {
        return; // create_node will say why
    }
    match cleanup_dead_nodes() {
        Ok(r) if r.dead > 0 => tracing::info!(?r, "dead-node cleanup"),
        Ok(_) => {}
        Err(e) => tracing::warn!(error = %e, "dead-node cleanup failed, continuing"),
    }
    let config = pinned_config();
    let orphans = remove_orphan_node_dirs(config, config.global.creation_timeout);
    if orphans > 0 {
        tracing::info!(
            directories = orphans,
            "removed node directories of processes killed while creating their node"
        );
    }
}

/// Environment variable that moves iceoryx2's root directory (default
/// `/tmp/iceoryx2/`) for this process: set it to the same absolute path for
/// every process of a robot (plant, controller, recorder) to give a user or a
/// robot a world of its own, e.g. `POINTWISE_IOX2_ROOT=/tmp/iceoryx2-$USER/`.
/// Processes with different roots never see each other's services.
pub const ROOT_ENV: &str = "POINTWISE_IOX2_ROOT";

/// The root directory [`ROOT_ENV`] asks for: `None` when it is unset or
/// empty, `Err` when it is not an absolute path iceoryx2 accepts.
fn root_setting() -> Result<Option<Path>, SetupError> {
    let Some(value) = std::env::var_os(ROOT_ENV).filter(|v| !v.is_empty()) else {
        return Ok(None);
    };
    let invalid = || SetupError::InvalidRoot {
        value: value.to_string_lossy().chars().take(200).collect(),
    };
    let bytes = value.as_encoded_bytes();
    if bytes.first() != Some(&b'/') {
        return Err(invalid());
    }
    let mut with_slash = bytes.to_vec();
    if with_slash.last() != Some(&b'/') {
        with_slash.push(b'/');
    }
    Path::new(&with_slash).map(Some).map_err(|_| invalid())
}

/// The iceoryx2 configuration of every pointwise process: iceoryx2's built-in
/// defaults, pinned, with the root directory of [`ROOT_ENV`] if it is set
/// (an invalid value is refused by [`create_node`] before anything opens).
/// iceoryx2 would otherwise read an `iceoryx2.toml` from the working
/// directory's `config/` (and from the user's and the system's config
/// directories), so two daemons started in different directories could open
/// different robots' worlds without either saying so.
pub fn pinned_config() -> &'static Config {
    static PINNED: std::sync::OnceLock<Config> = std::sync::OnceLock::new();
    PINNED.get_or_init(|| {
        let mut config = Config::default();
        if let Ok(Some(root)) = root_setting() {
            config.global.set_root_path(&root);
        }
        config
    })
}

/// Refuses to start in an iceoryx2 root directory of another user
/// ([`SetupError::ForeignRoot`]): iceoryx2 creates it on first use, mode
/// 0750, and its files readable by their owner only, so whoever came first
/// would silently own every robot's services. A root that does not exist yet
/// is fine (this process will create it).
fn check_root() -> Result<(), SetupError> {
    use std::os::unix::fs::MetadataExt;
    root_setting()?;
    let path = pinned_config().global.root_path().to_string();
    let Ok(meta) = std::fs::metadata(&path) else {
        return Ok(());
    };
    // SAFETY: geteuid has no preconditions.
    let uid = unsafe { libc::geteuid() };
    if meta.uid() == uid {
        return Ok(());
    }
    Err(SetupError::ForeignRoot {
        path,
        owner: meta.uid(),
        mode: meta.mode() & 0o7777,
        uid,
    })
}

/// Creates node `node_name` with iceoryx2's signal handling off (the daemons
/// install their own SIGINT/SIGTERM handlers, a flag the loops poll) and the
/// [`pinned_config`].
///
/// Fails with [`SetupError::ForeignRoot`] when iceoryx2's root directory
/// belongs to another user.
pub(super) fn create_node(node_name: &str) -> Result<IpcNode, SetupError> {
    check_root()?;
    // Before iceoryx2's own dead-node cleanup inside `create`, which would
    // wait for ever on such a segment.
    remove_empty_dynamic_configs(pinned_config());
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
        &sname,
        MessagingPattern::PublishSubscribe,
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
        // open_or_create reports a creation that hung past iceoryx2's
        // timeout as the first error it met, DoesNotExist, when its own
        // create attempt lost the race to that creator.
        |e| {
            matches!(
                e,
                E::PublishSubscribeOpenError(
                    PublishSubscribeOpenError::HangsInCreation
                        | PublishSubscribeOpenError::DoesNotExist
                )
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

/// Calls `open` again while it fails because the service is "in creation",
/// up to [`CREATION_WAIT`]: another process is creating the same service
/// right now (two daemons starting together), or one was killed while
/// creating it. In the latter case the locked static config it left would
/// block every open for ever; once it is older than iceoryx2's own creation
/// timeout and no living node holds a tag of the service it is removed
/// ([`remove_stale_static_config`]) and the wait starts again.
pub(super) fn retry_while_in_creation<S, E>(
    name: &ServiceName,
    pattern: MessagingPattern,
    mut open: impl FnMut() -> Result<S, E>,
    in_creation: impl Fn(&E) -> bool,
) -> Result<S, E> {
    let config = pinned_config();
    let mut start = std::time::Instant::now();
    loop {
        match open() {
            Err(e) if in_creation(&e) => {
                let min_age = config.global.creation_timeout;
                if remove_stale_static_config(config, name, pattern, min_age)
                    == StaleConfig::Removed
                {
                    start = std::time::Instant::now();
                } else if start.elapsed() < CREATION_WAIT {
                    std::thread::sleep(Duration::from_millis(5));
                } else {
                    return Err(e);
                }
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
        &sname,
        MessagingPattern::Event,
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
        |e| {
            matches!(
                e,
                E::EventOpenError(EventOpenError::HangsInCreation | EventOpenError::DoesNotExist)
            )
        },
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
