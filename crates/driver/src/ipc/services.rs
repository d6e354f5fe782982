//! iceoryx2 services and ports of one robot.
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
//! it first. A peer with another message layout cannot open it (iceoryx2
//! compares type name, size and alignment), and after opening the settings
//! are read back and must match exactly ([`SetupError::SettingsMismatch`]):
//! iceoryx2 itself only checks that an existing service offers at least what
//! is requested.
//!
//! All three pub-sub services use *safe overflow*: when a subscriber's buffer
//! is full the publisher replaces the oldest queued message. Publishing
//! therefore never blocks, whatever the subscribers do (slow, stuck or dead).
//!
//! ## Foreign layouts
//! Every receive function drains the subscriber completely. A message whose
//! `layout_version` differs from [`LAYOUT_VERSION`](super::messages::LAYOUT_VERSION)
//! is refused: it is counted (see `refused_messages`) and, after the drain,
//! the call returns `Err(CycleError::Layout(..))` instead of its result. (Since
//! each service allows only one publisher, a mix of layouts in one drain does
//! not happen in practice.)
//!
//! ## Hot path
//! `publish_*`, `latest_*`, `wait_*` and `drain` do not log and add no heap
//! allocation of their own. Receiving (`latest_*`, `wait_*`, `drain`) is
//! allocation-free. Publishing is not quite: iceoryx2 0.10 itself allocates
//! one small shared-state object per loaned sample (`Publisher::loan_uninit`
//! → `ChunkMutSharedState::new`, an `Rc::new`), and no public API avoids it.
//! Service and port setup (`open`) allocates and may log.
//!
//! ## Threads
//! `ipc::Service` ports are single-threaded: create the port structs on the
//! thread that uses them.

use std::sync::Arc;
use std::time::{Duration, Instant};

use iceoryx2::node::{NodeCleanupFailure, NodeView};
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::port::subscriber::{Subscriber, SubscriberCreateError};
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

use super::error::{CycleError, SetupError};
use super::messages::{JointState, Message, Telemetry, TorqueCommand};
use serde::{Deserialize, Serialize};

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

/// Interval used by [`Observer::wait_drain`] on services that have no wake-up event
/// (telemetry): the subscriber is polled this often.
pub const POLL_INTERVAL: Duration = Duration::from_millis(1);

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

// ---- dead-node cleanup ---------------------------------------------------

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
/// [`PlantPorts::open`] and [`ControllerPorts::open`] before they create their
/// node; a crashed controller would otherwise keep "owning" the torque service.
pub fn cleanup_dead_nodes() -> Result<CleanupReport, SetupError> {
    let config = Config::global_config();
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

fn cleanup_at_startup() {
    match cleanup_dead_nodes() {
        Ok(r) if r.dead > 0 => tracing::info!(?r, "dead-node cleanup"),
        Ok(_) => {}
        Err(e) => tracing::warn!(error = %e, "dead-node cleanup failed, continuing"),
    }
}

// ---- setup helpers -------------------------------------------------------

fn create_node(node_name: &str) -> Result<IpcNode, SetupError> {
    let name = NodeName::new(node_name).map_err(|source| SetupError::InvalidNodeName {
        name: node_name.to_owned(),
        source,
    })?;
    // The daemons install their own SIGINT/SIGTERM handlers (a flag the loops poll).
    NodeBuilder::new()
        .name(&name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<IpcService>()
        .map_err(|source| SetupError::NodeCreate {
            node: node_name.to_owned(),
            source,
        })
}

fn service_name(name: &str) -> Result<ServiceName, SetupError> {
    ServiceName::new(name).map_err(|source| SetupError::InvalidServiceName {
        name: name.to_owned(),
        source,
    })
}

type PubSubService<T> = PubSubFactory<IpcService, T, ()>;

fn open_pubsub<T: Topic>(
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

fn open_event(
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

/// Publisher (+ optional wake-up notifier) of one topic.
struct Outbox<T: Topic> {
    publisher: Publisher<IpcService, T, ()>,
    notifier: Option<(Notifier<IpcService>, Arc<str>)>,
    service: Arc<str>,
}

impl<T: Topic> Outbox<T> {
    /// `owned` builds the error returned when the service already has its
    /// publisher.
    fn open(
        node: &IpcNode,
        names: &ServiceNames,
        owned: fn(Arc<str>) -> SetupError,
    ) -> Result<Self, SetupError> {
        let (factory, service) = open_pubsub::<T>(node, T::service_name(names))?;
        let publisher = factory
            .publisher_builder()
            .max_loaned_samples(MAX_LOANS)
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|source| match source {
                PublisherCreateError::ExceedsMaxSupportedPublishers => owned(service.clone()),
                source => SetupError::CreatePublisher {
                    service: service.clone(),
                    source,
                },
            })?;
        let notifier = match T::event_name(names) {
            Some(event_name) => {
                let (event, event_service) = open_event(node, event_name)?;
                let notifier = event.notifier_builder().create().map_err(|source| {
                    SetupError::CreateNotifier {
                        service: event_service.clone(),
                        source,
                    }
                })?;
                Some((notifier, event_service))
            }
            None => None,
        };
        Ok(Self {
            publisher,
            notifier,
            service,
        })
    }

    /// Loans a sample, writes `msg` into shared memory in place, sends it and
    /// then signals the wake-up event. No logging; the only heap allocation is
    /// the one iceoryx2 0.10 makes inside `loan_uninit`.
    #[inline]
    fn publish(&self, msg: &T) -> Result<(), CycleError> {
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|source| CycleError::Loan {
                service: self.service.clone(),
                source,
            })?;
        sample
            .write_payload(*msg)
            .send()
            .map_err(|source| CycleError::Send {
                service: self.service.clone(),
                source,
            })?;
        if let Some((notifier, event_service)) = &self.notifier {
            notifier.notify().map_err(|source| CycleError::Notify {
                service: event_service.clone(),
                source,
            })?;
        }
        Ok(())
    }
}

/// Listener on a wake-up event service.
struct Wakeup {
    listener: Listener<IpcService>,
    /// The listener's socket, for waits with a precise timeout.
    fd: libc::c_int,
    service: Arc<str>,
}

impl Wakeup {
    fn open(node: &IpcNode, event_name: &str) -> Result<Self, SetupError> {
        let (event, service) = open_event(node, event_name)?;
        let listener =
            event
                .listener_builder()
                .create()
                .map_err(|source| SetupError::CreateListener {
                    service: service.clone(),
                    source,
                })?;
        // SAFETY: reading the descriptor's number; it stays valid as long as
        // the listener, which this struct owns.
        let fd = unsafe { listener.file_descriptor().native_handle() };
        Ok(Self {
            listener,
            fd,
            service,
        })
    }

    fn open_for<T: Topic>(
        node: &IpcNode,
        names: &ServiceNames,
    ) -> Result<Option<Self>, SetupError> {
        T::event_name(names)
            .map(|event_name| Self::open(node, event_name))
            .transpose()
    }

    #[inline]
    fn error(&self, source: ListenerWaitError) -> CycleError {
        match source {
            ListenerWaitError::InterruptSignal => CycleError::Interrupted {
                service: self.service.clone(),
            },
            source => CycleError::Wait {
                service: self.service.clone(),
                source,
            },
        }
    }

    /// Consumes pending notifications without blocking, so that a WaitSet
    /// attached to the listener does not fire again for drained messages.
    #[inline]
    fn consume(&self) -> Result<(), CycleError> {
        self.listener
            .try_wait(|_| {})
            .map(|_| ())
            .map_err(|e| self.error(e))
    }

    /// Blocks until notified or `timeout` passed (`Duration::MAX` = forever).
    ///
    /// A finite wait polls the listener's socket with `ppoll(2)`, whose
    /// timeout runs on a high-resolution timer, then consumes the events
    /// without blocking. iceoryx2 0.10's own `timed_wait` uses a socket
    /// receive timeout instead, which the kernel rounds up to whole scheduler
    /// ticks (a 0.9 ms wait lasts about 7.5 ms at HZ = 250) and which reads a
    /// timeout below 1 µs as "no timeout" (blocking until the next
    /// notification, forever if the peer died). No allocation, no logging.
    #[inline]
    fn wait(&self, timeout: Duration) -> Result<(), CycleError> {
        if timeout == Duration::MAX {
            return self
                .listener
                .blocking_wait(|_| {})
                .map(|_| ())
                .map_err(|e| self.error(e));
        }
        let ts = libc::timespec {
            tv_sec: timeout.as_secs().min(libc::time_t::MAX as u64) as libc::time_t,
            tv_nsec: timeout.subsec_nanos() as libc::c_long,
        };
        let mut pfd = libc::pollfd {
            fd: self.fd,
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one valid pollfd, a valid timespec, no signal mask change.
        let rc = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
        if rc < 0 {
            if std::io::Error::last_os_error().raw_os_error() == Some(libc::EINTR) {
                return Err(CycleError::Interrupted {
                    service: self.service.clone(),
                });
            }
            // Not expected; fall back to iceoryx2's own (coarser) wait.
            return self
                .listener
                .timed_wait(|_| {}, timeout)
                .map(|_| ())
                .map_err(|e| self.error(e));
        }
        self.consume()
    }
}

/// Subscriber of one topic.
struct Inbox<T: Topic> {
    subscriber: Subscriber<IpcService, T, ()>,
    service: Arc<str>,
    refused: u64,
}

impl<T: Topic> Inbox<T> {
    fn open(node: &IpcNode, names: &ServiceNames, buffer: usize) -> Result<Self, SetupError> {
        let (factory, service) = open_pubsub::<T>(node, T::service_name(names))?;
        let max = T::settings().subscriber_max_buffer_size;
        if buffer == 0 || buffer > max {
            return Err(SetupError::InvalidBufferSize {
                service,
                requested: buffer,
                max,
            });
        }
        let history = T::settings().history_size.min(buffer);
        let subscriber = factory
            .subscriber_builder()
            .buffer_size(buffer)
            .history_request(history)
            .create()
            .map_err(
                |source: SubscriberCreateError| SetupError::CreateSubscriber {
                    service: service.clone(),
                    source,
                },
            )?;
        Ok(Self {
            subscriber,
            service,
            refused: 0,
        })
    }

    /// Receives everything queued; calls `f` for every message with the right
    /// layout. Returns the number of accepted messages, or the first layout
    /// mismatch after the drain.
    #[inline]
    fn drain(&mut self, mut f: impl FnMut(&T)) -> Result<usize, CycleError> {
        let mut accepted = 0;
        let mut mismatch = None;
        loop {
            let sample = self
                .subscriber
                .receive()
                .map_err(|source| CycleError::Receive {
                    service: self.service.clone(),
                    source,
                })?;
            let Some(sample) = sample else { break };
            let msg: T = *sample.payload();
            drop(sample);
            match msg.check_layout() {
                Ok(()) => {
                    accepted += 1;
                    f(&msg);
                }
                Err(m) => {
                    self.refused += 1;
                    mismatch.get_or_insert(m);
                }
            }
        }
        match mismatch {
            Some(m) => Err(CycleError::Layout(m)),
            None => Ok(accepted),
        }
    }

    /// Consumes pending wake-ups, then drains through `f`.
    #[inline]
    fn drain_with(
        &mut self,
        wakeup: Option<&Wakeup>,
        f: impl FnMut(&T),
    ) -> Result<usize, CycleError> {
        if let Some(w) = wakeup {
            w.consume()?;
        }
        self.drain(f)
    }

    /// Consumes pending wake-ups, drains, returns the newest message.
    #[inline]
    fn latest_with(&mut self, wakeup: Option<&Wakeup>) -> Result<Option<T>, CycleError> {
        let mut newest = None;
        self.drain_with(wakeup, |m| newest = Some(*m))?;
        Ok(newest)
    }

    /// Blocks until at least one message is available or `timeout` passed,
    /// then drains everything through `f`. Returns the number drained
    /// (0 = timeout). Without a wake-up event the subscriber is polled every
    /// [`POLL_INTERVAL`].
    fn wait_drain_with(
        &mut self,
        wakeup: Option<&Wakeup>,
        timeout: Duration,
        mut f: impl FnMut(&T),
    ) -> Result<usize, CycleError> {
        let n = self.drain_with(wakeup, &mut f)?;
        if n > 0 {
            return Ok(n);
        }
        let deadline = Instant::now().checked_add(timeout);
        loop {
            let remaining = match deadline {
                Some(d) => {
                    let now = Instant::now();
                    if now >= d {
                        return Ok(0);
                    }
                    d - now
                }
                None => Duration::MAX,
            };
            match wakeup {
                Some(w) => w.wait(remaining)?,
                None => std::thread::sleep(remaining.min(POLL_INTERVAL)),
            }
            let n = self.drain(&mut f)?;
            if n > 0 {
                return Ok(n);
            }
        }
    }

    /// Like [`Inbox::wait_drain_with`] but keeps only the newest message.
    #[inline]
    fn wait_latest_with(
        &mut self,
        wakeup: Option<&Wakeup>,
        timeout: Duration,
    ) -> Result<Option<T>, CycleError> {
        let mut newest = None;
        self.wait_drain_with(wakeup, timeout, |m| newest = Some(*m))?;
        Ok(newest)
    }
}

// ---- plant side ----------------------------------------------------------

/// How a process waits for new data on a port.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum WaitMode {
    /// Sleep on an iceoryx2 event until data arrives.
    #[default]
    Event,
    /// Spin on the subscriber: lowest latency, one core busy.
    BusyPoll,
}

/// A busy poll that found nothing tells the CPU it is spinning.
#[inline]
fn spin_if_none<T>(got: Result<Option<T>, CycleError>) -> Result<Option<T>, CycleError> {
    if matches!(got, Ok(None)) {
        std::hint::spin_loop();
    }
    got
}

/// A signal that ended an event wait is "nothing yet", not an error.
#[inline]
fn none_if_interrupted<T>(got: Result<Option<T>, CycleError>) -> Result<Option<T>, CycleError> {
    match got {
        Err(CycleError::Interrupted { .. }) => Ok(None),
        other => other,
    }
}

/// Ports of the plant simulator: joint-state publisher (+ notifier on the
/// state event) and torque-command subscriber (+ listener on the torque event).
pub struct PlantPorts {
    state: Outbox<JointState>,
    torque: Inbox<TorqueCommand>,
    torque_wakeup: Wakeup,
    // Dropped last: ports first, then the node that owns them.
    node: IpcNode,
}

impl PlantPorts {
    /// Cleans up dead nodes, creates node `node_name` and opens the plant's
    /// ports. Fails with [`SetupError::StateServiceOwned`] when another plant
    /// already publishes joint states for this robot.
    pub fn open(names: &ServiceNames, node_name: &str) -> Result<Self, SetupError> {
        cleanup_at_startup();
        let node = create_node(node_name)?;
        let state = Outbox::open(&node, names, |service| SetupError::StateServiceOwned {
            service,
        })?;
        let torque = Inbox::open(&node, names, PORT_BUFFER)?;
        let torque_wakeup = Wakeup::open(&node, &names.torque_cmd_event)?;
        Ok(Self {
            state,
            torque,
            torque_wakeup,
            node,
        })
    }

    /// Publishes `state` exactly as given (stamp `publish_time_ns` before the
    /// call) and wakes the controller.
    #[inline]
    pub fn publish_state(&mut self, state: &JointState) -> Result<(), CycleError> {
        self.state.publish(state)
    }

    /// Drains all received torque commands and returns the newest, or `None`
    /// when nothing arrived since the last call.
    #[inline]
    pub fn latest_torque(&mut self) -> Result<Option<TorqueCommand>, CycleError> {
        self.torque.latest_with(Some(&self.torque_wakeup))
    }

    /// Waits up to `timeout` for a torque command (woken by the torque event),
    /// then drains and returns the newest. `None` = timeout. Returns at once
    /// when a command is already queued.
    #[inline]
    pub fn wait_torque(&mut self, timeout: Duration) -> Result<Option<TorqueCommand>, CycleError> {
        self.torque
            .wait_latest_with(Some(&self.torque_wakeup), timeout)
    }

    /// One wait for a torque command, as `mode` says: a single poll
    /// ([`WaitMode::BusyPoll`], with a spin hint when nothing came) or an
    /// event wait of up to `max_wait` ([`WaitMode::Event`]; a signal ends it
    /// early with `None`, so the caller can check its stop flag).
    #[inline]
    pub fn next_torque(
        &mut self,
        mode: WaitMode,
        max_wait: Duration,
    ) -> Result<Option<TorqueCommand>, CycleError> {
        match mode {
            WaitMode::BusyPoll => spin_if_none(self.latest_torque()),
            WaitMode::Event => none_if_interrupted(self.wait_torque(max_wait)),
        }
    }

    /// Drains all received torque commands through `f`, oldest first.
    #[inline]
    pub fn drain_torque(&mut self, f: impl FnMut(&TorqueCommand)) -> Result<usize, CycleError> {
        self.torque.drain_with(Some(&self.torque_wakeup), f)
    }

    /// Torque commands refused so far for a foreign layout version.
    pub fn refused_messages(&self) -> u64 {
        self.torque.refused
    }

    /// Listener of the torque event, e.g. to attach to a `WaitSet`.
    /// `latest_torque`/`drain_torque`/`wait_torque` consume its notifications.
    pub fn torque_listener(&self) -> &Listener<IpcService> {
        &self.torque_wakeup.listener
    }

    /// The iceoryx2 node owning the ports.
    pub fn node(&self) -> &IpcNode {
        &self.node
    }
}

// ---- controller side -----------------------------------------------------

/// Ports of the controller: torque-command publisher (+ notifier), telemetry
/// publisher, joint-state subscriber (+ listener on the state event).
pub struct ControllerPorts {
    torque: Outbox<TorqueCommand>,
    telemetry: Outbox<Telemetry>,
    state: Inbox<JointState>,
    state_wakeup: Wakeup,
    node: IpcNode,
}

impl ControllerPorts {
    /// Cleans up dead nodes, creates node `node_name` and opens the
    /// controller's ports. The torque publisher is created first: when another
    /// controller already owns the torque service this fails with
    /// [`SetupError::TorqueServiceOwned`] and leaves the owner undisturbed.
    pub fn open(names: &ServiceNames, node_name: &str) -> Result<Self, SetupError> {
        cleanup_at_startup();
        let node = create_node(node_name)?;
        let torque = Outbox::open(&node, names, |service| SetupError::TorqueServiceOwned {
            service,
        })?;
        let telemetry = Outbox::open(&node, names, |service| SetupError::CreatePublisher {
            service,
            source: PublisherCreateError::ExceedsMaxSupportedPublishers,
        })?;
        let state = Inbox::open(&node, names, PORT_BUFFER)?;
        let state_wakeup = Wakeup::open(&node, &names.joint_state_event)?;
        Ok(Self {
            torque,
            telemetry,
            state,
            state_wakeup,
            node,
        })
    }

    /// Drains all received joint states and returns the newest, or `None`
    /// when nothing arrived since the last call.
    #[inline]
    pub fn latest_state(&mut self) -> Result<Option<JointState>, CycleError> {
        self.state.latest_with(Some(&self.state_wakeup))
    }

    /// Waits up to `timeout` for a joint state (woken by the state event),
    /// then drains and returns the newest. `None` = timeout. Returns at once
    /// when a state is already queued.
    #[inline]
    pub fn wait_state(&mut self, timeout: Duration) -> Result<Option<JointState>, CycleError> {
        self.state
            .wait_latest_with(Some(&self.state_wakeup), timeout)
    }

    /// One wait for a joint state, as `mode` says: a single poll
    /// ([`WaitMode::BusyPoll`], with a spin hint when nothing came) or an
    /// event wait of up to `max_wait` ([`WaitMode::Event`]; a signal ends it
    /// early with `None`, so the caller can check its stop flag).
    #[inline]
    pub fn next_state(
        &mut self,
        mode: WaitMode,
        max_wait: Duration,
    ) -> Result<Option<JointState>, CycleError> {
        match mode {
            WaitMode::BusyPoll => spin_if_none(self.latest_state()),
            WaitMode::Event => none_if_interrupted(self.wait_state(max_wait)),
        }
    }

    /// Drains all received joint states through `f`, oldest first.
    #[inline]
    pub fn drain_states(&mut self, f: impl FnMut(&JointState)) -> Result<usize, CycleError> {
        self.state.drain_with(Some(&self.state_wakeup), f)
    }

    /// Publishes `cmd` exactly as given (stamp `publish_time_ns` before the
    /// call) and wakes the plant.
    #[inline]
    pub fn publish_torque(&mut self, cmd: &TorqueCommand) -> Result<(), CycleError> {
        self.torque.publish(cmd)
    }

    /// Publishes one telemetry record. Never blocks: a full subscriber loses
    /// its oldest record (safe overflow); with no subscriber the record is
    /// simply dropped.
    #[inline]
    pub fn publish_telemetry(&mut self, telemetry: &Telemetry) -> Result<(), CycleError> {
        self.telemetry.publish(telemetry)
    }

    /// Joint states refused so far for a foreign layout version.
    pub fn refused_messages(&self) -> u64 {
        self.state.refused
    }

    /// Listener of the joint-state event, e.g. to attach to a `WaitSet`.
    /// `latest_state`/`drain_states`/`wait_state` consume its notifications.
    pub fn state_listener(&self) -> &Listener<IpcService> {
        &self.state_wakeup.listener
    }

    /// The iceoryx2 node owning the ports.
    pub fn node(&self) -> &IpcNode {
        &self.node
    }
}

// ---- observers -----------------------------------------------------------

/// A passive subscriber of one topic with its own node, for loggers, tools
/// and tests. With a buffer of `n` it sees every message as long as it drains
/// before `n` accumulate (older ones are overwritten otherwise).
pub struct Observer<T: Topic> {
    inbox: Inbox<T>,
    wakeup: Option<Wakeup>,
    node: IpcNode,
}

/// Subscriber of the telemetry service.
pub type TelemetrySubscriber = Observer<Telemetry>;
/// Observer of the torque-command service (sees every command with a large buffer).
pub type TorqueObserver = Observer<TorqueCommand>;
/// Observer of the joint-state service.
pub type StateObserver = Observer<JointState>;

impl<T: Topic> Observer<T> {
    /// Creates node `node_name` and subscribes with a buffer of `buffer`
    /// messages (`1..=MAX_OBSERVER_BUFFER`); also listens on the topic's
    /// wake-up event when it has one.
    pub fn open(names: &ServiceNames, node_name: &str, buffer: usize) -> Result<Self, SetupError> {
        let node = create_node(node_name)?;
        let inbox = Inbox::open(&node, names, buffer)?;
        let wakeup = Wakeup::open_for::<T>(&node, names)?;
        Ok(Self {
            inbox,
            wakeup,
            node,
        })
    }

    /// Calls `f` for every queued message, oldest first; returns how many.
    pub fn drain(&mut self, f: impl FnMut(&T)) -> Result<usize, CycleError> {
        self.inbox.drain_with(self.wakeup.as_ref(), f)
    }

    /// Drains and returns the newest queued message.
    pub fn latest(&mut self) -> Result<Option<T>, CycleError> {
        self.inbox.latest_with(self.wakeup.as_ref())
    }

    /// Waits up to `timeout` until at least one message is queued, then
    /// drains all of them through `f`; returns how many (0 = timeout). Topics
    /// with a wake-up event block on it; telemetry is polled every
    /// [`POLL_INTERVAL`].
    pub fn wait_drain(
        &mut self,
        timeout: Duration,
        f: impl FnMut(&T),
    ) -> Result<usize, CycleError> {
        self.inbox.wait_drain_with(self.wakeup.as_ref(), timeout, f)
    }

    /// Like [`Observer::wait_drain`] but returns only the newest message.
    pub fn wait_latest(&mut self, timeout: Duration) -> Result<Option<T>, CycleError> {
        self.inbox.wait_latest_with(self.wakeup.as_ref(), timeout)
    }

    /// Messages refused so far for a foreign layout version.
    pub fn refused_messages(&self) -> u64 {
        self.inbox.refused
    }

    /// Listener of the topic's wake-up event (`None` for telemetry).
    pub fn listener(&self) -> Option<&Listener<IpcService>> {
        self.wakeup.as_ref().map(|w| &w.listener)
    }

    /// The iceoryx2 node owning the subscriber.
    pub fn node(&self) -> &IpcNode {
        &self.node
    }
}

#[cfg(test)]
mod tests;
