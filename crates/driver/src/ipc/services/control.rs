//! The control service of a robot: iceoryx2 request-response between
//! operator tools (clients: `pointwise status`, `activate`, `param`, …) and
//! the robot's controller (the one server), and the discovery of every robot
//! on the machine.
//!
//! | service | kind | request / response | server | clients |
//! |---|---|---|---|---|
//! | `{prefix}pointwise/{robot}/control` | request-response | [`ControlRequest`] / [`ControlResponse`] | the controller (one) | tools |
//!
//! The service is opened with [`control_settings`] and the settings are read
//! back, as for every other service. A server never blocks on a client:
//! responses use safe overflow (a client that does not read loses its oldest
//! response), and so do requests. Clients only *open* the service: a tool
//! never creates a control service for a robot that has no controller.
//!
//! Like every port here, servers and clients are single-threaded: create
//! them on the thread that uses them. Everything here may allocate; the
//! controller polls its server on a thread of its own, outside its cycle.

use std::time::{Duration, Instant};

use iceoryx2::active_request::ActiveRequest;
use iceoryx2::node::NodeView;
use iceoryx2::port::client::Client;
use iceoryx2::port::server::Server;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::request_response::{
    RequestResponseOpenError, RequestResponseOpenOrCreateError as E,
};
use iceoryx2::service::port_factory::request_response::PortFactory as RequestResponseFactory;
use iceoryx2::service::port_factory::server::ServerCreateError;

use super::setup::{create_node, pinned_config, retry_while_in_creation};
use super::topics::{IpcNode, IpcService, ServiceNames, MAX_NODES};
use crate::ipc::error::SetupError;
use crate::ipc::messages::{
    monotonic_ns, write_text, ControlRequest, ControlResponse, LayoutMismatch, Message,
};

/// Settings of the request-response control service (see [`control_settings`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ControlSettings {
    /// Servers allowed at once: the robot's one controller.
    pub max_servers: usize,
    /// Clients (tools) allowed at once.
    pub max_clients: usize,
    /// Nodes allowed to open the service at once.
    pub max_nodes: usize,
    /// Requests one client may have in flight.
    pub max_active_requests_per_client: usize,
    /// Requests one client may loan at once.
    pub max_loaned_requests: usize,
    /// Responses buffered per request.
    pub max_response_buffer_size: usize,
    /// Responses a client may hold at once per request.
    pub max_borrowed_responses_per_pending_response: usize,
    /// A full request buffer drops its oldest request.
    pub enable_safe_overflow_for_requests: bool,
    /// A full response buffer drops its oldest response: the server never
    /// waits for a client.
    pub enable_safe_overflow_for_responses: bool,
    /// Requests without a response are not allowed.
    pub enable_fire_and_forget_requests: bool,
}

/// The control service's settings: one server, up to 8 clients, one
/// request in flight per client (two may be loaned), two responses buffered,
/// safe overflow both ways, no fire-and-forget.
pub const fn control_settings() -> ControlSettings {
    ControlSettings {
        max_servers: 1,
        max_clients: 8,
        max_nodes: MAX_NODES,
        max_active_requests_per_client: 2,
        max_loaned_requests: 2,
        max_response_buffer_size: 2,
        max_borrowed_responses_per_pending_response: 2,
        enable_safe_overflow_for_requests: true,
        enable_safe_overflow_for_responses: true,
        enable_fire_and_forget_requests: false,
    }
}

type ControlFactory = RequestResponseFactory<IpcService, ControlRequest, (), ControlResponse, ()>;

/// Opens the control service `name` (creates it when `create`), reads the
/// settings back and refuses any difference.
fn open_control(node: &IpcNode, name: &str, create: bool) -> Result<ControlFactory, SetupError> {
    let s = control_settings();
    let sname = ServiceName::new(name).map_err(|source| SetupError::InvalidServiceName {
        name: name.to_owned(),
        source,
    })?;
    let service = retry_while_in_creation(
        &sname,
        MessagingPattern::RequestResponse,
        || {
            let b = node
                .service_builder(&sname)
                .request_response::<ControlRequest, ControlResponse>()
                .max_servers(s.max_servers)
                .max_clients(s.max_clients)
                .max_nodes(s.max_nodes)
                .max_active_requests_per_client(s.max_active_requests_per_client)
                .max_loaned_requests(s.max_loaned_requests)
                .max_response_buffer_size(s.max_response_buffer_size)
                .max_borrowed_responses_per_pending_response(
                    s.max_borrowed_responses_per_pending_response,
                )
                .enable_safe_overflow_for_requests(s.enable_safe_overflow_for_requests)
                .enable_safe_overflow_for_responses(s.enable_safe_overflow_for_responses)
                .enable_fire_and_forget_requests(s.enable_fire_and_forget_requests);
            if create {
                b.open_or_create()
            } else {
                b.open().map_err(E::RequestResponseOpenError)
            }
        },
        |e| {
            create
                && matches!(
                    e,
                    E::RequestResponseOpenError(
                        RequestResponseOpenError::HangsInCreation
                            | RequestResponseOpenError::DoesNotExist
                    )
                )
        },
    )
    .map_err(|source| SetupError::OpenRequestResponse {
        service: name.into(),
        source,
    })?;
    let c = service.static_config();
    let found = ControlSettings {
        max_servers: c.max_servers(),
        max_clients: c.max_clients(),
        max_nodes: c.max_nodes(),
        max_active_requests_per_client: c.max_active_requests_per_client(),
        max_loaned_requests: c.max_loaned_requests(),
        max_response_buffer_size: c.max_response_buffer_size(),
        max_borrowed_responses_per_pending_response: c
            .max_borrowed_responses_per_pending_response(),
        enable_safe_overflow_for_requests: c.has_safe_overflow_for_requests(),
        enable_safe_overflow_for_responses: c.has_safe_overflow_for_responses(),
        enable_fire_and_forget_requests: c.does_support_fire_and_forget_requests(),
    };
    if found != s {
        return Err(SetupError::SettingsMismatch {
            service: name.into(),
            found: format!("{found:?}"),
            expected: format!("{s:?}"),
        });
    }
    Ok(service)
}

/// The controller's side: the one server of a robot's control service, with
/// a node of its own (so it can live on its own thread).
pub struct ControlServer {
    server: Server<IpcService, ControlRequest, (), ControlResponse, ()>,
    refused: u64,
    // Dropped last: the port first, then the node that owns it.
    _node: IpcNode,
}

/// A received request, answered with [`ControlServer::respond`].
pub struct ReceivedRequest {
    /// The request (copied out of shared memory).
    pub request: ControlRequest,
    active: ActiveRequest<IpcService, ControlRequest, (), ControlResponse, ()>,
}

impl ControlServer {
    /// Creates node `node_name`, opens (or creates) the control service of
    /// `names` and its server. Fails with [`SetupError::ControlServiceOwned`]
    /// when another controller serves this robot.
    pub fn open(names: &ServiceNames, node_name: &str) -> Result<Self, SetupError> {
        let node = create_node(node_name)?;
        let factory = open_control(&node, &names.control, true)?;
        let server = factory
            .server_builder()
            .create()
            .map_err(|source| match source {
                ServerCreateError::ExceedsMaxSupportedServers => SetupError::ControlServiceOwned {
                    service: names.control.as_str().into(),
                },
                source => SetupError::CreateServer {
                    service: names.control.as_str().into(),
                    source,
                },
            })?;
        Ok(Self {
            server,
            refused: 0,
            _node: node,
        })
    }

    /// The next request, without blocking; `None` when none is waiting. A
    /// request of a foreign layout version is answered here, with
    /// [`unsupported_layout`] (outcome
    /// [`UNSUPPORTED_LAYOUT`](crate::ipc::outcome::UNSUPPORTED_LAYOUT)), and
    /// counted; the caller never sees it.
    pub fn receive(&mut self) -> Result<Option<ReceivedRequest>, String> {
        loop {
            let Some(active) = self.server.receive().map_err(|e| e.to_string())? else {
                return Ok(None);
            };
            let request = *active.payload();
            if let Err(mismatch) = request.check_layout() {
                self.refused += 1;
                let received = ReceivedRequest { request, active };
                if let Err(e) = self.respond(received, &unsupported_layout(&mismatch)) {
                    tracing::warn!(error = %e, "cannot refuse a request of another layout");
                }
                continue;
            }
            return Ok(Some(ReceivedRequest { request, active }));
        }
    }

    /// Sends `response` (stamped now) to the client of `received`.
    pub fn respond(
        &self,
        received: ReceivedRequest,
        response: &ControlResponse,
    ) -> Result<(), String> {
        let mut r = *response;
        r.request_sequence = received.request.sequence;
        r.publish_time_ns = monotonic_ns();
        received.active.send_copy(r).map_err(|e| e.to_string())
    }

    /// Requests of a foreign layout version (answered with
    /// [`unsupported_layout`]).
    pub fn refused_requests(&self) -> u64 {
        self.refused
    }

    /// Opens the server of `names.control` on a thread of its own named
    /// `thread`, then runs `serve` on it; returns once the server is open
    /// (or could not be: its error, and the thread is joined). `serve`'s
    /// result is the thread's.
    pub fn spawn_serving<T: Send + 'static>(
        names: &ServiceNames,
        node_name: &str,
        thread: &str,
        serve: impl FnOnce(&mut ControlServer) -> T + Send + 'static,
    ) -> Result<std::thread::JoinHandle<Option<T>>, SetupError> {
        let (ready_tx, ready_rx) = std::sync::mpsc::sync_channel(1);
        let service: std::sync::Arc<str> = names.control.as_str().into();
        let (names, node_name) = (names.clone(), node_name.to_owned());
        let handle = std::thread::Builder::new()
            .name(thread.into())
            .spawn(move || match ControlServer::open(&names, &node_name) {
                Ok(mut server) => {
                    let _ = ready_tx.send(Ok(()));
                    Some(serve(&mut server))
                }
                Err(e) => {
                    let _ = ready_tx.send(Err(e));
                    None
                }
            })
            .expect("spawn a control-service thread");
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(handle),
            Ok(Err(e)) => {
                let _ = handle.join();
                Err(e)
            }
            Err(_) => {
                let _ = handle.join();
                // The thread ended without a word (it panicked).
                Err(SetupError::PeerMissing { service })
            }
        }
    }

    /// Answers every request with `answer` until `stop` is set, looking for
    /// one every `poll` (this thread is not the control loop's: it may
    /// block, log and allocate). Failures to receive or respond are logged
    /// (receiving once), naming the service as `who`.
    pub fn serve_until(
        &mut self,
        stop: &std::sync::atomic::AtomicBool,
        poll: std::time::Duration,
        who: &str,
        mut answer: impl FnMut(&ReceivedRequest) -> ControlResponse,
    ) {
        let mut warned = false;
        while !stop.load(std::sync::atomic::Ordering::Relaxed) {
            match self.receive() {
                Ok(Some(received)) => {
                    let response = answer(&received);
                    if let Err(e) = self.respond(received, &response) {
                        tracing::warn!(error = %e, "{who}: cannot send a response");
                    }
                }
                Ok(None) => std::thread::sleep(poll),
                Err(e) => {
                    if !warned {
                        tracing::warn!(error = %e, "{who}: cannot receive");
                        warned = true;
                    }
                    std::thread::sleep(std::time::Duration::from_millis(10));
                }
            }
        }
    }
}

/// The answer to a request of another layout version: outcome
/// [`UNSUPPORTED_LAYOUT`](crate::ipc::outcome::UNSUPPORTED_LAYOUT), this
/// server's `layout_version`, its process id, and `text` naming both
/// versions; every other field keeps its default (it describes nothing).
pub fn unsupported_layout(mismatch: &LayoutMismatch) -> ControlResponse {
    let mut r = ControlResponse {
        outcome: crate::ipc::outcome::UNSUPPORTED_LAYOUT,
        server_pid: std::process::id(),
        ..ControlResponse::default()
    };
    let text = format!(
        "unsupported layout version {}: this server speaks {}",
        mismatch.found, mismatch.expected
    );
    r.text_len = write_text(&mut r.text, &text) as u32;
    r
}

/// Why a request to a robot's controller got no answer.
#[derive(Debug, Clone, PartialEq)]
pub enum ControlError {
    /// No controller serves this robot (the service does not exist).
    NoController {
        /// The service looked for.
        service: String,
    },
    /// Opening the service or the client failed.
    Setup(SetupError),
    /// Sending the request or receiving the response failed.
    Transport {
        /// The service.
        service: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// No response within the timeout.
    Timeout {
        /// The service.
        service: String,
        /// How long the client waited.
        waited: Duration,
    },
    /// The response speaks another layout version.
    Layout(LayoutMismatch),
    /// The server answered that it does not speak the request's layout
    /// version.
    UnsupportedLayout {
        /// The service.
        service: String,
        /// The server's own layout version (the response's `layout_version`).
        server: u32,
        /// The request's.
        request: u32,
    },
}

impl std::fmt::Display for ControlError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NoController { service } => {
                write!(f, "no controller serves this robot (no service {service})")
            }
            Self::Setup(e) => write!(f, "{e}"),
            Self::Transport { service, reason } => write!(f, "{service}: {reason}"),
            Self::Timeout { service, waited } => write!(
                f,
                "the controller did not answer on {service} within {:.1} s",
                waited.as_secs_f64()
            ),
            Self::Layout(m) => write!(f, "controller's response: {m}"),
            Self::UnsupportedLayout {
                service,
                server,
                request,
            } => write!(
                f,
                "{service} speaks layout version {server}, not the request's {request}"
            ),
        }
    }
}

impl std::error::Error for ControlError {}

impl From<SetupError> for ControlError {
    fn from(e: SetupError) -> Self {
        Self::Setup(e)
    }
}

/// An operator tool's side: a client of one robot's control service.
pub struct ControlClient {
    client: Client<IpcService, ControlRequest, (), ControlResponse, ()>,
    service: String,
    sequence: u64,
    // Dropped last.
    _node: IpcNode,
}

impl ControlClient {
    /// Opens the existing control service of `names` with node `node_name`;
    /// [`ControlError::NoController`] when it does not exist.
    pub fn open(names: &ServiceNames, node_name: &str) -> Result<Self, ControlError> {
        let node = create_node(node_name)?;
        let factory = match open_control(&node, &names.control, false) {
            Ok(f) => f,
            Err(SetupError::OpenRequestResponse {
                source: E::RequestResponseOpenError(RequestResponseOpenError::DoesNotExist),
                ..
            }) => {
                return Err(ControlError::NoController {
                    service: names.control.clone(),
                })
            }
            Err(e) => return Err(e.into()),
        };
        let client = factory.client_builder().create().map_err(|source| {
            ControlError::Setup(SetupError::CreateClient {
                service: names.control.as_str().into(),
                source,
            })
        })?;
        Ok(Self {
            client,
            service: names.control.clone(),
            sequence: 0,
            _node: node,
        })
    }

    /// Sends `request` (numbered and stamped here) and waits up to `timeout`
    /// for its response, polling every 50 µs.
    pub fn call(
        &mut self,
        mut request: ControlRequest,
        timeout: Duration,
    ) -> Result<ControlResponse, ControlError> {
        let transport = |reason: String| ControlError::Transport {
            service: self.service.clone(),
            reason,
        };
        self.sequence += 1;
        request.sequence = self.sequence;
        request.send_time_ns = monotonic_ns();
        let started = Instant::now();
        let pending = self
            .client
            .send_copy(request)
            .map_err(|e| transport(e.to_string()))?;
        loop {
            if let Some(response) = pending.receive().map_err(|e| transport(e.to_string()))? {
                let r = *response.payload();
                if r.outcome == crate::ipc::outcome::UNSUPPORTED_LAYOUT {
                    return Err(ControlError::UnsupportedLayout {
                        service: self.service.clone(),
                        server: r.layout_version,
                        request: request.layout_version,
                    });
                }
                r.check_layout().map_err(ControlError::Layout)?;
                if r.request_sequence == request.sequence {
                    return Ok(r);
                }
            }
            if started.elapsed() >= timeout {
                return Err(ControlError::Timeout {
                    service: self.service.clone(),
                    waited: timeout,
                });
            }
            std::thread::sleep(Duration::from_micros(50));
        }
    }
}

/// One process attached to a robot's services.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AttachedNode {
    /// iceoryx2 node name, e.g. `pointwise-plant`.
    pub name: String,
    /// Process id.
    pub pid: i32,
}

/// A robot found on this machine by [`list_robots`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RobotOnMachine {
    /// The service-name prefix (`ipc.prefix`), possibly empty.
    pub prefix: String,
    /// The robot's name.
    pub robot: String,
    /// Whether a control service exists (a controller serves it, or did).
    pub has_control: bool,
    /// Whether a plant control service exists (a plant served by the
    /// driver runner serves it, or did).
    pub has_plant_control: bool,
    /// Living nodes attached to its joint-state service (plant, controller,
    /// observers), sorted by name.
    pub state_nodes: Vec<AttachedNode>,
    /// Living nodes attached to its torque-command service (controller,
    /// plant, observers), sorted by name.
    pub command_nodes: Vec<AttachedNode>,
    /// Living nodes attached to its telemetry service (controller,
    /// subscribers), sorted by name.
    pub telemetry_nodes: Vec<AttachedNode>,
    /// Living nodes attached to its control service.
    pub control_nodes: Vec<AttachedNode>,
    /// Living nodes attached to its plant control service.
    pub plant_control_nodes: Vec<AttachedNode>,
}

impl RobotOnMachine {
    /// The nodes that both receive its joint states and its torque
    /// commands through one node, as a plant's (driver's) ports and the
    /// controller's do; observers (the recorder, `topic echo`, tests) open
    /// one node per topic and are not among them. The controller is, when
    /// one runs: tell it by its control service's process id.
    pub fn loop_nodes(&self) -> Vec<AttachedNode> {
        self.state_nodes
            .iter()
            .filter(|n| self.command_nodes.contains(n))
            .cloned()
            .collect()
    }
}

/// `(prefix, robot, service)` of a pointwise service name
/// `{prefix}pointwise/{robot}/{service}`, where `service` has no `/`.
fn split_service_name(name: &str) -> Option<(&str, &str, &str)> {
    let (head, service) = name.rsplit_once('/')?;
    let (head, robot) = head.rsplit_once('/')?;
    let prefix = head.strip_suffix("pointwise")?;
    if !(prefix.is_empty() || prefix.ends_with('/') || prefix.ends_with('_')) || robot.is_empty() {
        return None;
    }
    Some((prefix, robot, service))
}

/// Every robot on this machine (under the [`pinned_config`] root) with a
/// joint-state, control or plant control service, found through iceoryx2's service
/// discovery, sorted by prefix and robot; with the living processes attached.
/// A robot whose services only dead processes hold is left out.
pub fn list_robots() -> Result<Vec<RobotOnMachine>, SetupError> {
    let mut robots: Vec<RobotOnMachine> = Vec::new();
    iceoryx2::service::ipc::Service::list(pinned_config(), |details| {
        let name = details.static_details.name().as_str().to_owned();
        let Some((prefix, robot, service)) = split_service_name(&name) else {
            return CallbackProgression::Continue;
        };
        use iceoryx2::service::static_config::messaging_pattern::MessagingPattern as Pattern;
        let pattern = details.static_details.messaging_pattern();
        let is_state = service == "joint_state" && matches!(pattern, Pattern::PublishSubscribe(_));
        let is_command = service == "torque_cmd" && matches!(pattern, Pattern::PublishSubscribe(_));
        let is_telemetry =
            service == "telemetry" && matches!(pattern, Pattern::PublishSubscribe(_));
        let is_control = service == "control" && matches!(pattern, Pattern::RequestResponse(_));
        let is_plant_control =
            service == "plant_control" && matches!(pattern, Pattern::RequestResponse(_));
        if !(is_state || is_command || is_telemetry || is_control || is_plant_control) {
            return CallbackProgression::Continue;
        }
        let nodes: Vec<AttachedNode> = details
            .dynamic_details
            .iter()
            .flat_map(|d| d.nodes.iter())
            .filter_map(|state| match state {
                NodeState::Alive(view) => Some(AttachedNode {
                    name: view
                        .details()
                        .as_ref()
                        .map(|d| d.name().as_str().to_owned())
                        .unwrap_or_default(),
                    pid: view
                        .id()
                        .pid::<IpcService>()
                        .map(|p| p.value())
                        .unwrap_or(0),
                }),
                _ => None,
            })
            .collect();
        let at = match robots
            .iter()
            .position(|r| r.prefix == prefix && r.robot == robot)
        {
            Some(i) => i,
            None => {
                robots.push(RobotOnMachine {
                    prefix: prefix.to_owned(),
                    robot: robot.to_owned(),
                    has_control: false,
                    has_plant_control: false,
                    state_nodes: Vec::new(),
                    command_nodes: Vec::new(),
                    telemetry_nodes: Vec::new(),
                    control_nodes: Vec::new(),
                    plant_control_nodes: Vec::new(),
                });
                robots.len() - 1
            }
        };
        let r = &mut robots[at];
        if is_plant_control {
            r.has_plant_control = true;
            r.plant_control_nodes = nodes;
        } else if is_control {
            r.has_control = true;
            r.control_nodes = nodes;
            r.control_nodes.sort_by(|a, b| a.name.cmp(&b.name));
        } else if is_command {
            r.command_nodes = nodes;
            r.command_nodes.sort_by(|a, b| a.name.cmp(&b.name));
        } else if is_telemetry {
            r.telemetry_nodes = nodes;
            r.telemetry_nodes.sort_by(|a, b| a.name.cmp(&b.name));
        } else {
            r.state_nodes = nodes;
            r.state_nodes.sort_by(|a, b| a.name.cmp(&b.name));
        }
        CallbackProgression::Continue
    })
    .map_err(SetupError::ServiceList)?;
    // Services only dead processes hold are leftovers (removed by the next
    // daemon's dead-node cleanup), not robots.
    robots.retain(|r| {
        !(r.state_nodes.is_empty()
            && r.command_nodes.is_empty()
            && r.telemetry_nodes.is_empty()
            && r.control_nodes.is_empty()
            && r.plant_control_nodes.is_empty())
    });
    robots.sort_by(|a, b| (&a.prefix, &a.robot).cmp(&(&b.prefix, &b.robot)));
    Ok(robots)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn service_names_split_into_prefix_robot_and_service() {
        assert_eq!(
            split_service_name("pointwise/scara/control"),
            Some(("", "scara", "control"))
        );
        assert_eq!(
            split_service_name("test-a-1/pointwise/arm2/joint_state"),
            Some(("test-a-1/", "arm2", "joint_state"))
        );
        assert_eq!(
            split_service_name("pointwise/scara/joint_state/event"),
            None
        );
        assert_eq!(split_service_name("xpointwise/scara/control"), None);
        assert_eq!(split_service_name("other/thing"), None);
    }
}
