//! Typed errors of the IPC layer, one per phase.
//!
//! * [`SetupError`]: what setting up can return — creating a node, opening
//!   (or creating) a service and reading its settings back, creating a port,
//!   validating a name or a buffer, the dead-node cleanup. Returned by the
//!   `open` functions and by [`cleanup_dead_nodes`](super::cleanup_dead_nodes);
//!   never by a port's cycle.
//! * [`CycleError`]: what the hot path can return — loaning, sending and
//!   notifying on publish, receiving and waiting on receive, and the refusal of
//!   a message with a foreign layout. Building one never allocates: service
//!   names are held as `Arc<str>` (shared with the port), so an error only
//!   bumps a reference count.
//! * [`IpcError`]: either of them, for a caller that sets up and runs with one
//!   error type (e.g. the latency bench); it converts from both.

use std::fmt;
use std::sync::Arc;

use iceoryx2::node::{NodeCreationFailure, NodeListFailure};
use iceoryx2::port::listener::{ListenerCreateError, ListenerWaitError};
use iceoryx2::port::notifier::{NotifierCreateError, NotifierNotifyError};
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::port::{LoanError, ReceiveError, SendError};
use iceoryx2::prelude::SemanticStringError;
use iceoryx2::service::builder::event::EventOpenOrCreateError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;
use iceoryx2::service::builder::request_response::RequestResponseOpenOrCreateError;
use iceoryx2::service::port_factory::client::ClientCreateError;
use iceoryx2::service::port_factory::server::ServerCreateError;
use iceoryx2::service::service_name::ServiceNameError;
use iceoryx2::service::ServiceListError;

/// Why setting up the IPC layer failed: a node, service or port could not be
/// made, a name or buffer size is invalid, an existing service has foreign
/// settings or already has its one publisher, or the dead-node cleanup could
/// not list the nodes.
///
/// Everything here happens before a loop starts; building one may allocate.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum SetupError {
    /// A service name built from prefix and robot is not a valid iceoryx2 service name.
    InvalidServiceName {
        /// The offending name.
        name: String,
        /// Why iceoryx2 rejected it.
        source: ServiceNameError,
    },
    /// The node name is not a valid iceoryx2 node name.
    InvalidNodeName {
        /// The offending name.
        name: String,
        /// Why iceoryx2 rejected it.
        source: SemanticStringError,
    },
    /// iceoryx2's root directory belongs to another user. iceoryx2 makes
    /// its files readable by their owner only, so processes of different
    /// users cannot share a robot's services: the one that came first owns
    /// them. Run every process of a robot as one user, or give each user (or
    /// robot) its own directory with [`ROOT_ENV`](crate::ipc::services::setup::ROOT_ENV).
    ForeignRoot {
        /// The directory.
        path: String,
        /// Its owner's uid.
        owner: u32,
        /// Its permission bits.
        mode: u32,
        /// This process's effective uid.
        uid: u32,
    },
    /// [`ROOT_ENV`](crate::ipc::services::setup::ROOT_ENV) is set to something
    /// that is not an absolute directory path iceoryx2 accepts.
    InvalidRoot {
        /// The value (capped).
        value: String,
    },
    /// The iceoryx2 node could not be created.
    NodeCreate {
        /// Requested node name.
        node: String,
        /// iceoryx2 failure.
        source: NodeCreationFailure,
    },
    /// Listing the iceoryx2 nodes (dead-node cleanup) failed.
    NodeList(NodeListFailure),
    /// A publish-subscribe service could not be opened or created (e.g. a peer
    /// created it with another message type or incompatible settings).
    OpenPubSub {
        /// Service name.
        service: Arc<str>,
        /// iceoryx2 failure.
        source: PublishSubscribeOpenOrCreateError,
    },
    /// An event service could not be opened or created.
    OpenEvent {
        /// Service name.
        service: Arc<str>,
        /// iceoryx2 failure.
        source: EventOpenOrCreateError,
    },
    /// An existing service was created with settings other than this build's
    /// (e.g. by an older build or a foreign tool).
    SettingsMismatch {
        /// Service name.
        service: Arc<str>,
        /// Settings of the existing service.
        found: String,
        /// Settings this build requires.
        expected: String,
    },
    /// The torque-command service already has its one publisher.
    TorqueServiceOwned {
        /// Service name.
        service: Arc<str>,
    },
    /// The joint-state service already has its one publisher.
    StateServiceOwned {
        /// Service name.
        service: Arc<str>,
    },
    /// A request-response service (the control service) could not be opened
    /// or created.
    OpenRequestResponse {
        /// Service name.
        service: Arc<str>,
        /// iceoryx2 failure.
        source: RequestResponseOpenOrCreateError,
    },
    /// The control service already has its one server (another controller).
    ControlServiceOwned {
        /// Service name.
        service: Arc<str>,
    },
    /// A server port could not be created.
    CreateServer {
        /// Service name.
        service: Arc<str>,
        /// iceoryx2 failure.
        source: ServerCreateError,
    },
    /// A client port could not be created.
    CreateClient {
        /// Service name.
        service: Arc<str>,
        /// iceoryx2 failure.
        source: ClientCreateError,
    },
    /// Listing the iceoryx2 services (robot discovery) failed.
    ServiceList(ServiceListError),
    /// A publisher port could not be created.
    CreatePublisher {
        /// Service name.
        service: Arc<str>,
        /// iceoryx2 failure.
        source: PublisherCreateError,
    },
    /// A subscriber port could not be created.
    CreateSubscriber {
        /// Service name.
        service: Arc<str>,
        /// iceoryx2 failure.
        source: SubscriberCreateError,
    },
    /// A notifier port could not be created.
    CreateNotifier {
        /// Service name.
        service: Arc<str>,
        /// iceoryx2 failure.
        source: NotifierCreateError,
    },
    /// A listener port could not be created.
    CreateListener {
        /// Service name.
        service: Arc<str>,
        /// iceoryx2 failure.
        source: ListenerCreateError,
    },
    /// A requested subscriber buffer is outside `1..=max`.
    InvalidBufferSize {
        /// Service name.
        service: Arc<str>,
        /// Requested buffer size (messages).
        requested: usize,
        /// Largest supported buffer size (messages).
        max: usize,
    },
    /// No peer answered on a service within the start-up time. The ports
    /// themselves never return it; a tool that waits for its peer before it
    /// starts (e.g. the latency bench) does.
    PeerMissing {
        /// The service nobody answered on.
        service: Arc<str>,
    },
}

impl fmt::Display for SetupError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::InvalidServiceName { name, source } => {
                write!(f, "invalid iceoryx2 service name {name:?}: {source}")
            }
            Self::InvalidNodeName { name, source } => {
                write!(f, "invalid iceoryx2 node name {name:?}: {source}")
            }
            Self::ForeignRoot {
                path,
                owner,
                mode,
                uid,
            } => write!(
                f,
                "iceoryx2's directory {path} belongs to uid {owner} (mode {mode:04o}), not to this \
                 user (uid {uid}): another user started a robot first and its services are not \
                 shared across users; run every process of a robot as one user, or give each \
                 user its own directory with {}=/path (the same for every process of the robot)",
                crate::ipc::services::setup::ROOT_ENV
            ),
            Self::InvalidRoot { value } => write!(
                f,
                "{}={value:?} is not an absolute directory path iceoryx2 accepts",
                crate::ipc::services::setup::ROOT_ENV
            ),
            Self::NodeCreate { node, source } => {
                write!(f, "cannot create iceoryx2 node {node:?}: {source}")
            }
            Self::NodeList(source) => {
                write!(
                    f,
                    "cannot list iceoryx2 nodes for dead-node cleanup: {source}"
                )
            }
            Self::OpenPubSub { service, source } => {
                write!(f, "cannot open or create service {service}: {source}")
            }
            Self::OpenEvent { service, source } => {
                write!(f, "cannot open or create event service {service}: {source}")
            }
            Self::SettingsMismatch {
                service,
                found,
                expected,
            } => write!(
                f,
                "service {service} exists with settings {found}, this build requires {expected}"
            ),
            Self::TorqueServiceOwned { service } => {
                write!(f, "another controller already owns {service}")
            }
            Self::StateServiceOwned { service } => {
                write!(f, "another plant already owns {service}")
            }
            Self::OpenRequestResponse { service, source } => {
                write!(
                    f,
                    "cannot open request-response service {service}: {source}"
                )
            }
            Self::ControlServiceOwned { service } => {
                write!(f, "another controller already serves {service}")
            }
            Self::CreateServer { service, source } => {
                write!(f, "cannot create server on {service}: {source}")
            }
            Self::CreateClient { service, source } => {
                write!(f, "cannot create client on {service}: {source}")
            }
            Self::ServiceList(source) => write!(f, "cannot list iceoryx2 services: {source}"),
            Self::CreatePublisher { service, source } => {
                write!(f, "cannot create publisher on {service}: {source}")
            }
            Self::CreateSubscriber { service, source } => {
                write!(f, "cannot create subscriber on {service}: {source}")
            }
            Self::CreateNotifier { service, source } => {
                write!(f, "cannot create notifier on {service}: {source}")
            }
            Self::CreateListener { service, source } => {
                write!(f, "cannot create listener on {service}: {source}")
            }
            Self::InvalidBufferSize {
                service,
                requested,
                max,
            } => write!(
                f,
                "subscriber buffer of {requested} messages on {service} is outside 1..={max}"
            ),
            Self::PeerMissing { service } => write!(f, "no peer answered on {service}"),
        }
    }
}

impl std::error::Error for SetupError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::InvalidServiceName { source, .. } => Some(source),
            Self::InvalidNodeName { source, .. } => Some(source),
            Self::NodeCreate { source, .. } => Some(source),
            Self::NodeList(source) => Some(source),
            Self::OpenPubSub { source, .. } => Some(source),
            Self::OpenEvent { source, .. } => Some(source),
            Self::CreatePublisher { source, .. } => Some(source),
            Self::CreateSubscriber { source, .. } => Some(source),
            Self::CreateNotifier { source, .. } => Some(source),
            Self::CreateListener { source, .. } => Some(source),
            Self::OpenRequestResponse { source, .. } => Some(source),
            Self::CreateServer { source, .. } => Some(source),
            Self::CreateClient { source, .. } => Some(source),
            Self::ServiceList(source) => Some(source),
            Self::TorqueServiceOwned { .. }
            | Self::ControlServiceOwned { .. }
            | Self::ForeignRoot { .. }
            | Self::InvalidRoot { .. }
            | Self::SettingsMismatch { .. }
            | Self::StateServiceOwned { .. }
            | Self::InvalidBufferSize { .. }
            | Self::PeerMissing { .. } => None,
        }
    }
}

/// Why one publish, receive or wait of a port failed.
///
/// This is the hot path's error: building one never allocates (the service
/// name is an `Arc<str>` shared with the port) and nothing here logs.
/// [`CycleError::Interrupted`] is not a transport failure: it asks the caller
/// to check for shutdown and wait again. (A message of a foreign layout is no
/// error of the receiving cycle at all: it is dropped and counted.)
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum CycleError {
    /// No shared-memory sample could be loaned for publishing.
    Loan {
        /// Service name.
        service: Arc<str>,
        /// iceoryx2 failure.
        source: LoanError,
    },
    /// A sample could not be delivered.
    Send {
        /// Service name.
        service: Arc<str>,
        /// iceoryx2 failure.
        source: SendError,
    },
    /// The wake-up event could not be signalled.
    Notify {
        /// Event service name.
        service: Arc<str>,
        /// iceoryx2 failure.
        source: NotifierNotifyError,
    },
    /// Receiving from a subscriber failed.
    Receive {
        /// Service name.
        service: Arc<str>,
        /// iceoryx2 failure.
        source: ReceiveError,
    },
    /// Waiting on the wake-up event failed.
    Wait {
        /// Event service name.
        service: Arc<str>,
        /// iceoryx2 failure.
        source: ListenerWaitError,
    },
    /// Waiting on the wake-up event was interrupted by a signal (e.g. SIGINT
    /// when a handler is installed); check for shutdown and retry.
    Interrupted {
        /// Event service name.
        service: Arc<str>,
    },
}

impl fmt::Display for CycleError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Loan { service, source } => {
                write!(f, "cannot loan a sample on {service}: {source}")
            }
            Self::Send { service, source } => write!(f, "cannot send on {service}: {source}"),
            Self::Notify { service, source } => {
                write!(f, "cannot notify on {service}: {source}")
            }
            Self::Receive { service, source } => {
                write!(f, "cannot receive on {service}: {source}")
            }
            Self::Wait { service, source } => write!(f, "cannot wait on {service}: {source}"),
            Self::Interrupted { service } => {
                write!(f, "wait on {service} was interrupted by a signal")
            }
        }
    }
}

impl std::error::Error for CycleError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Loan { source, .. } => Some(source),
            Self::Send { source, .. } => Some(source),
            Self::Notify { source, .. } => Some(source),
            Self::Receive { source, .. } => Some(source),
            Self::Wait { source, .. } => Some(source),
            Self::Interrupted { .. } => None,
        }
    }
}

/// A [`SetupError`] or a [`CycleError`], for a caller that opens ports and
/// runs them behind one error type. It displays as the error it holds and
/// hands out that error's source.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum IpcError {
    /// Setting up failed.
    Setup(SetupError),
    /// A publish, receive or wait failed.
    Cycle(CycleError),
}

impl fmt::Display for IpcError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Setup(e) => e.fmt(f),
            Self::Cycle(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for IpcError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Setup(e) => e.source(),
            Self::Cycle(e) => e.source(),
        }
    }
}

impl From<SetupError> for IpcError {
    fn from(e: SetupError) -> Self {
        Self::Setup(e)
    }
}

impl From<CycleError> for IpcError {
    fn from(e: CycleError) -> Self {
        Self::Cycle(e)
    }
}
