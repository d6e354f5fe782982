//! The bridge: an ordinary iceoryx2 subscriber of each robot's joint states,
//! torque commands and telemetry that hands every message (or, with
//! `--rate`, at most one per topic per period) to a network thread, which
//! puts it on Zenoh.
//!
//! ## It never slows the loop
//! The subscribers are passive observers with the services' full buffer and
//! safe overflow, as the recorder's: the daemons never wait for them. The
//! observer thread drains them every millisecond and offers each message to
//! a bounded queue with `try_send`; when the network thread cannot keep up
//! (a slow or dead link blocks its puts) the queue fills and further
//! messages are dropped there and counted (`dropped`), never waited for.
//! Killing the bridge only detaches subscribers, as killing a recorder does.
//!
//! ## Which robots
//! With `--config FILE` (repeatable) the robots those scenarios name, each
//! subscribed at start (before its daemons run, so a run is forwarded from
//! its first message); otherwise every robot that iceoryx2's service
//! discovery finds under `--prefix` (default: none), looked for once a
//! second.

use crate::frame::{self, BridgeStatus, Forwarded, TopicCounts, CONTROL_TOPIC, STATUS_TOPIC};
use crate::link::LinkError;
use pointwise_driver::ipc::services::{list_robots, ControlClient, MAX_OBSERVER_BUFFER};
use pointwise_driver::ipc::{
    cleanup_dead_nodes, ControlRequest, CycleError, IpcError, JointState, Message, Observer,
    ServiceNames, SetupError, Telemetry, TorqueCommand, LAYOUT_VERSION,
};
use pointwise_driver::signals::stop_requested;
use std::collections::HashMap;
use std::fmt;
use std::path::PathBuf;
use std::sync::mpsc::{self, Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::qos::CongestionControl;
use zenoh::{Session, Wait};

/// Attachment (type name) of the bridge's status samples.
pub const STATUS_TYPE_NAME: &str = "pointwise.BridgeStatus";
/// Default length of the queue between the observer and the network thread
/// (messages): about 1.3 s of one robot's three topics at 1 kHz.
pub const DEFAULT_QUEUE: usize = 4096;
/// Interval of the status samples and of the robot discovery.
pub const STATUS_INTERVAL: Duration = Duration::from_secs(1);
/// Sleep between two drains of the subscribers.
pub const POLL_INTERVAL: Duration = Duration::from_millis(1);
/// How long a control request may wait for the controller's answer.
pub const CONTROL_CALL_TIMEOUT: Duration = Duration::from_secs(1);

/// One robot on this host.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RobotRef {
    /// Its iceoryx2 service prefix.
    pub prefix: String,
    /// Its name.
    pub robot: String,
}

/// Which robots a bridge forwards.
#[derive(Debug, Clone)]
pub enum Selection {
    /// Exactly these, subscribed at start.
    Pinned(Vec<RobotRef>),
    /// Every robot found under this prefix, looked for once a second.
    Discover {
        /// The iceoryx2 service prefix (often empty).
        prefix: String,
    },
}

/// How to bridge.
#[derive(Debug, Clone)]
pub struct ForwardOptions {
    /// This host's name in the keys.
    pub host: String,
    /// The robots.
    pub selection: Selection,
    /// At most this many messages per topic and second (Hz); `None`: all.
    pub rate_hz: Option<f64>,
    /// Length of the queue to the network thread (messages).
    pub queue: usize,
    /// Serve the control service on `pointwise/<host>/<robot>/control`
    /// (checked by the caller against the Zenoh configuration).
    pub allow_control: bool,
    /// Created (empty) once every pinned robot is subscribed and the
    /// session is open.
    pub ready_file: Option<PathBuf>,
    /// Stop after this long; `None`: at SIGINT/SIGTERM.
    pub duration: Option<Duration>,
}

/// What a bridge did, summed over its robots.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ForwardStats {
    /// Robots forwarded (count).
    pub robots: usize,
    /// Messages put on Zenoh.
    pub forwarded: TopicCounts,
    /// Messages left out by `--rate`.
    pub decimated: TopicCounts,
    /// Messages the network could not take (queue full), dropped.
    pub dropped: TopicCounts,
    /// Messages refused on shared memory for a foreign layout version.
    pub refused: TopicCounts,
    /// Puts that Zenoh failed (count).
    pub put_errors: u64,
    /// Control requests answered over the network (count).
    pub control_requests: u64,
}

impl ForwardStats {
    /// One line for stderr.
    pub fn line(&self) -> String {
        format!(
            "bridge: {} robot(s); forwarded {} (joint_state {}, torque_cmd {}, telemetry {}); dropped {} the network could not take; decimated {}; refused {} of a foreign layout; {} put errors; {} control requests",
            self.robots,
            self.forwarded.total(),
            self.forwarded.joint_state,
            self.forwarded.torque_cmd,
            self.forwarded.telemetry,
            self.dropped.total(),
            self.decimated.total(),
            self.refused.total(),
            self.put_errors,
            self.control_requests,
        )
    }
}

/// A bridge failure.
#[derive(Debug)]
pub enum BridgeError {
    /// The Zenoh side.
    Link(LinkError),
    /// The iceoryx2 side.
    Ipc(IpcError),
    /// The ready file could not be written.
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A robot or host name that cannot be a key chunk.
    Name(String),
}

impl fmt::Display for BridgeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Link(e) => write!(f, "{e}"),
            Self::Ipc(e) => write!(f, "{e}"),
            Self::Io { path, source } => write!(f, "cannot write {}: {source}", path.display()),
            Self::Name(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for BridgeError {}

impl From<LinkError> for BridgeError {
    fn from(e: LinkError) -> Self {
        Self::Link(e)
    }
}
impl From<SetupError> for BridgeError {
    fn from(e: SetupError) -> Self {
        Self::Ipc(e.into())
    }
}
impl From<CycleError> for BridgeError {
    fn from(e: CycleError) -> Self {
        Self::Ipc(e.into())
    }
}

/// One sample for the network thread.
struct Outgoing {
    key: Arc<str>,
    type_name: &'static str,
    payload: Vec<u8>,
}

/// Lets at most one message per `interval` through.
#[derive(Debug, Clone, Copy)]
struct Decimator {
    interval: Option<Duration>,
    next_due: Option<Instant>,
}

impl Decimator {
    fn new(rate_hz: Option<f64>) -> Self {
        Self {
            interval: rate_hz.map(|r| Duration::from_secs_f64(1.0 / r)),
            next_due: None,
        }
    }

    fn admit(&mut self, now: Instant) -> bool {
        let Some(interval) = self.interval else {
            return true;
        };
        if self.next_due.is_some_and(|due| now < due) {
            return false;
        }
        self.next_due = Some(now + interval);
        true
    }
}

/// One topic of one robot: its observer, key and counters.
struct Lane<T: Forwarded> {
    observer: Observer<T>,
    key: Arc<str>,
    gate: Decimator,
}

impl<T: Forwarded> Lane<T> {
    fn open(
        names: &ServiceNames,
        node: &str,
        key: String,
        rate_hz: Option<f64>,
    ) -> Result<Self, SetupError> {
        Ok(Self {
            observer: Observer::open(names, node, MAX_OBSERVER_BUFFER)?,
            key: key.into(),
            gate: Decimator::new(rate_hz),
        })
    }

    /// Drains the observer into the queue; never blocks.
    fn pump(
        &mut self,
        tx: &SyncSender<Outgoing>,
        counts: &mut RobotCounts,
    ) -> Result<(), CycleError> {
        let now = Instant::now();
        let (gate, key) = (&mut self.gate, &self.key);
        self.observer.drain(|m| {
            let count = |c: &mut TopicCounts| *c.of_mut(T::TOPIC).expect("a forwarded topic") += 1;
            if !gate.admit(now) {
                count(&mut counts.decimated);
                return;
            }
            let out = Outgoing {
                key: key.clone(),
                type_name: T::TYPE_NAME,
                payload: frame::bytes_of(m).to_vec(),
            };
            match tx.try_send(out) {
                Ok(()) => count(&mut counts.forwarded),
                Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                    count(&mut counts.dropped)
                }
            }
        })?;
        *counts.refused.of_mut(T::TOPIC).expect("a forwarded topic") =
            self.observer.refused_messages();
        Ok(())
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct RobotCounts {
    forwarded: TopicCounts,
    decimated: TopicCounts,
    dropped: TopicCounts,
    refused: TopicCounts,
}

/// One robot forwarded.
struct Forwarding {
    robot: RobotRef,
    joint_state: Lane<JointState>,
    torque_cmd: Lane<TorqueCommand>,
    telemetry: Lane<Telemetry>,
    status_key: Arc<str>,
    counts: RobotCounts,
    since: Instant,
    next_status: Instant,
}

impl Forwarding {
    fn open(
        host: &str,
        robot: RobotRef,
        index: usize,
        rate_hz: Option<f64>,
    ) -> Result<Self, BridgeError> {
        frame::check_key_chunk("robot", &robot.robot).map_err(BridgeError::Name)?;
        let names = ServiceNames::new(&robot.prefix, &robot.robot);
        let node = |topic: &str| format!("pointwise-bridge-{}-{index}-{topic}", std::process::id());
        let key = |topic: &str| frame::key(host, &robot.robot, topic);
        let now = Instant::now();
        Ok(Self {
            joint_state: Lane::open(&names, &node("js"), key(JointState::TOPIC), rate_hz)?,
            torque_cmd: Lane::open(&names, &node("tq"), key(TorqueCommand::TOPIC), rate_hz)?,
            telemetry: Lane::open(&names, &node("tl"), key(Telemetry::TOPIC), rate_hz)?,
            status_key: key(STATUS_TOPIC).into(),
            robot,
            counts: RobotCounts::default(),
            since: now,
            next_status: now,
        })
    }

    fn pump(&mut self, tx: &SyncSender<Outgoing>) -> Result<(), CycleError> {
        self.joint_state.pump(tx, &mut self.counts)?;
        self.torque_cmd.pump(tx, &mut self.counts)?;
        self.telemetry.pump(tx, &mut self.counts)
    }

    fn status(&self, options: &ForwardOptions) -> BridgeStatus {
        BridgeStatus {
            host: options.host.clone(),
            robot: self.robot.robot.clone(),
            prefix: self.robot.prefix.clone(),
            layout_version: LAYOUT_VERSION,
            unix_minus_monotonic_ns: unix_minus_monotonic_ns(),
            rate_hz: options.rate_hz,
            forwarded: self.counts.forwarded,
            decimated: self.counts.decimated,
            dropped: self.counts.dropped,
            refused: self.counts.refused,
            control: options.allow_control,
            uptime_s: self.since.elapsed().as_secs_f64(),
        }
    }

    /// Offers the status sample when it is due (or `force`); never blocks.
    fn offer_status(&mut self, tx: &SyncSender<Outgoing>, options: &ForwardOptions, force: bool) {
        let now = Instant::now();
        if !force && now < self.next_status {
            return;
        }
        self.next_status = now + STATUS_INTERVAL;
        if let Ok(json) = serde_json::to_vec(&self.status(options)) {
            let _ = tx.try_send(Outgoing {
                key: self.status_key.clone(),
                type_name: STATUS_TYPE_NAME,
                payload: json,
            });
        }
    }
}

/// Unix time minus CLOCK_MONOTONIC on this host (ns).
pub fn unix_minus_monotonic_ns() -> i128 {
    pointwise_recorder::clock::unix_minus_monotonic_ns()
}

/// The network thread: puts every queued sample until the queue closes.
fn network(session: Session, rx: Receiver<Outgoing>) -> u64 {
    let mut publishers: HashMap<Arc<str>, zenoh::pubsub::Publisher<'static>> = HashMap::new();
    let mut errors = 0u64;
    for out in rx {
        if !publishers.contains_key(&out.key) {
            match session
                .declare_publisher(out.key.to_string())
                .congestion_control(CongestionControl::Block)
                .wait()
            {
                Ok(p) => {
                    publishers.insert(out.key.clone(), p);
                }
                Err(e) => {
                    errors += 1;
                    tracing::warn!("cannot declare a publisher on {}: {e}", out.key);
                    continue;
                }
            }
        }
        let publisher = &publishers[&out.key];
        if publisher
            .put(out.payload)
            .attachment(out.type_name)
            .wait()
            .is_err()
        {
            errors += 1;
        }
    }
    errors
}

/// The control thread: answers `pointwise/<host>/*/control` queries by
/// calling the robot's control service on this host. `robots` maps the
/// robots forwarded to their prefixes.
fn control(
    session: Session,
    host: String,
    robots: Arc<Mutex<HashMap<String, String>>>,
    stop: Arc<std::sync::atomic::AtomicBool>,
) -> Result<u64, LinkError> {
    use std::sync::atomic::Ordering;
    let key = frame::key(&host, "*", CONTROL_TOPIC);
    let queryable = session
        .declare_queryable(&key)
        .wait()
        .map_err(|e| LinkError::Declare {
            key: key.clone(),
            reason: e.to_string(),
        })?;
    let mut clients: HashMap<String, ControlClient> = HashMap::new();
    let mut answered = 0u64;
    while !stop.load(Ordering::Relaxed) {
        let Ok(Some(query)) = queryable.recv_timeout(Duration::from_millis(100)) else {
            continue;
        };
        let reply_key = query.key_expr().clone();
        let robot = frame::split_key(reply_key.as_str()).map(|(_, r, _)| r.to_owned());
        let prefix = robot
            .as_ref()
            .and_then(|r| robots.lock().ok().and_then(|m| m.get(r).cloned()));
        let answer: Result<Vec<u8>, String> = match (robot, prefix) {
            (Some(robot), Some(prefix)) => {
                let request = frame::decode::<ControlRequest>(
                    query.attachment().map(|a| a.to_bytes()).as_deref(),
                    &query
                        .payload()
                        .map(|p| p.to_bytes().to_vec())
                        .unwrap_or_default(),
                )
                .map_err(|r| r.to_string());
                request.and_then(|request| {
                    if !clients.contains_key(&robot) {
                        let names = ServiceNames::new(&prefix, &robot);
                        let node = format!("pointwise-bridge-{}-control", std::process::id());
                        let client =
                            ControlClient::open(&names, &node).map_err(|e| e.to_string())?;
                        clients.insert(robot.clone(), client);
                    }
                    let client = clients.get_mut(&robot).expect("inserted above");
                    match client.call(request, CONTROL_CALL_TIMEOUT) {
                        Ok(response) => Ok(frame::bytes_of(&response).to_vec()),
                        Err(e) => {
                            // A controller restarted: open afresh next time.
                            clients.remove(&robot);
                            Err(e.to_string())
                        }
                    }
                })
            }
            _ => Err(format!("no robot forwarded at {reply_key}")),
        };
        answered += 1;
        let sent = match answer {
            Ok(bytes) => query
                .reply(reply_key, bytes)
                .attachment(<pointwise_driver::ipc::ControlResponse as Message>::TYPE_NAME)
                .wait(),
            Err(reason) => query.reply_err(reason).wait(),
        };
        if let Err(e) = sent {
            tracing::warn!("cannot answer a control request: {e}");
        }
    }
    Ok(answered)
}

/// The robots discovery finds under `prefix`, with valid key names.
fn discover(prefix: &str) -> Result<Vec<RobotRef>, SetupError> {
    Ok(list_robots()?
        .into_iter()
        .filter(|r| r.prefix == prefix && !r.state_nodes.is_empty())
        .map(|r| RobotRef {
            prefix: r.prefix,
            robot: r.robot,
        })
        .collect())
}

/// Bridges until SIGINT/SIGTERM (install the handlers first) or
/// `options.duration`; returns what it did.
pub fn run(session: Session, options: &ForwardOptions) -> Result<ForwardStats, BridgeError> {
    frame::check_key_chunk("host", &options.host).map_err(BridgeError::Name)?;
    match cleanup_dead_nodes() {
        Ok(report) => tracing::debug!("dead-node cleanup: {report:?}"),
        Err(e) => tracing::warn!("dead-node cleanup failed: {e}"),
    }
    let mut robots: Vec<Forwarding> = Vec::new();
    let prefixes: Arc<Mutex<HashMap<String, String>>> = Arc::default();
    let add = |robots: &mut Vec<Forwarding>, r: RobotRef| -> Result<(), BridgeError> {
        if robots.iter().any(|f| f.robot == r) {
            return Ok(());
        }
        if let Some(f) = robots.iter().find(|f| f.robot.robot == r.robot) {
            return Err(BridgeError::Name(format!(
                "robot {} is already forwarded from prefix {:?}; the keys carry no prefix, so one bridge forwards one robot of a name",
                r.robot, f.robot.prefix
            )));
        }
        let index = robots.len();
        let forwarding = Forwarding::open(&options.host, r.clone(), index, options.rate_hz)?;
        if let Ok(mut m) = prefixes.lock() {
            m.insert(r.robot.clone(), r.prefix.clone());
        }
        tracing::info!(
            "bridge: forwarding robot {} (prefix {:?}) to {}",
            r.robot,
            r.prefix,
            frame::key(&options.host, &r.robot, "*")
        );
        robots.push(forwarding);
        Ok(())
    };
    if let Selection::Pinned(list) = &options.selection {
        for r in list {
            add(&mut robots, r.clone())?;
        }
    }

    let (tx, rx) = mpsc::sync_channel::<Outgoing>(options.queue.max(1));
    let net_session = session.clone();
    let network = std::thread::Builder::new()
        .name("bridge-network".into())
        .spawn(move || network(net_session, rx))
        .map_err(|e| BridgeError::Link(LinkError::Open(e.to_string())))?;
    let stop_control = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let control_thread = if options.allow_control {
        let (session, host, map, stop) = (
            session.clone(),
            options.host.clone(),
            prefixes.clone(),
            stop_control.clone(),
        );
        Some(
            std::thread::Builder::new()
                .name("bridge-control".into())
                .spawn(move || control(session, host, map, stop))
                .map_err(|e| BridgeError::Link(LinkError::Open(e.to_string())))?,
        )
    } else {
        None
    };
    for r in &mut robots {
        r.offer_status(&tx, options, true);
    }
    if let Some(ready) = &options.ready_file {
        std::fs::write(ready, b"").map_err(|source| BridgeError::Io {
            path: ready.clone(),
            source,
        })?;
    }

    let start = Instant::now();
    let mut next_scan = start;
    // Robots discovery found but could not forward (a name that is no key
    // chunk, a port that did not open): warned about once each.
    let mut passed_over: Vec<RobotRef> = Vec::new();
    let result = loop {
        let stopping = stop_requested() || options.duration.is_some_and(|d| start.elapsed() >= d);
        if let Selection::Discover { prefix } = &options.selection {
            if Instant::now() >= next_scan {
                next_scan = Instant::now() + STATUS_INTERVAL;
                match discover(prefix) {
                    Ok(found) => {
                        for r in found {
                            if passed_over.contains(&r) {
                                continue;
                            }
                            if let Err(e) = add(&mut robots, r.clone()) {
                                tracing::warn!("bridge: not forwarding robot {}: {e}", r.robot);
                                passed_over.push(r);
                            }
                        }
                    }
                    Err(e) => tracing::warn!("bridge: robot discovery failed: {e}"),
                }
            }
        }
        let mut failed = None;
        for r in &mut robots {
            if let Err(e) = r.pump(&tx) {
                failed = Some(e);
                break;
            }
            r.offer_status(&tx, options, stopping);
        }
        if let Some(e) = failed {
            break Err(BridgeError::from(e));
        }
        if stopping {
            break Ok(());
        }
        std::thread::sleep(POLL_INTERVAL);
    };
    drop(tx);
    let put_errors = network.join().unwrap_or(0);
    stop_control.store(true, std::sync::atomic::Ordering::Relaxed);
    let control_requests = match control_thread.map(|t| t.join()) {
        Some(Ok(Ok(n))) => n,
        Some(Ok(Err(e))) => return Err(e.into()),
        _ => 0,
    };
    result?;
    let _ = session.close().wait();
    let mut stats = ForwardStats {
        robots: robots.len(),
        put_errors,
        control_requests,
        ..ForwardStats::default()
    };
    for r in &robots {
        let add = |a: &mut TopicCounts, b: &TopicCounts| {
            a.joint_state += b.joint_state;
            a.torque_cmd += b.torque_cmd;
            a.telemetry += b.telemetry;
        };
        add(&mut stats.forwarded, &r.counts.forwarded);
        add(&mut stats.decimated, &r.counts.decimated);
        add(&mut stats.dropped, &r.counts.dropped);
        add(&mut stats.refused, &r.counts.refused);
    }
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_decimator_lets_one_message_per_period_through() {
        let mut d = Decimator::new(Some(100.0));
        let t0 = Instant::now();
        assert!(d.admit(t0));
        assert!(!d.admit(t0 + Duration::from_millis(5)));
        assert!(!d.admit(t0 + Duration::from_micros(9_999)));
        assert!(d.admit(t0 + Duration::from_millis(10)));
        let mut all = Decimator::new(None);
        assert!((0..1000).all(|_| all.admit(t0)));
    }
}
