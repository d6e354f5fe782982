//! The ports of the two daemons and of passive observers.
//!
//! * [`Endpoint<In, Out>`](Endpoint): one daemon's side of the loop. It
//!   publishes `Out` and wakes the peer, and receives `In`, woken by the
//!   peer. The plant and the controller are the same thing with the topics
//!   swapped: [`PlantPorts`] publishes joint states and receives torque
//!   commands, [`ControllerPorts`] the other way round, and the controller
//!   also publishes [`Telemetry`] (its second output). Each alias has its own
//!   `open` and names the generic methods after its topics
//!   (`publish_state` is [`Endpoint::publish`] on the plant,
//!   `next_state` is [`Endpoint::next`] on the controller, and so on).
//! * [`Observer<T>`](Observer): a passive subscriber of one topic with its
//!   own node (loggers, tools, tests), made of the same subscriber and
//!   wake-up as an endpoint's input.
//!
//! ## Foreign layouts and other arms
//! Every receive function drains the subscriber completely. A message whose
//! `layout_version` differs from [`LAYOUT_VERSION`](crate::ipc::messages::LAYOUT_VERSION),
//! or whose `joint_count` is not the endpoint's arm's, or which carries a
//! non-zero entry past its joint count
//! ([`Message::check`](crate::ipc::Message::check)), is refused: dropped and
//! counted (`refused_messages`, `last_refused`), and
//! the call goes on as if it had not come. The receiving daemon keeps
//! running and keeps its safe behaviour for that cycle (a controller without
//! a state, a plant without a command: their timeouts decide).
//!
//! ## Hot path
//! Publishing (`publish`, `publish_telemetry`), receiving (`latest`, `drain`)
//! and waiting (`wait`, `next`, `wait_drain`, `wait_latest`), under their
//! generic or their topic names, do not log and add no heap allocation of
//! their own. Receiving and waiting are allocation-free once connected (the
//! first receive after a publisher connects lets iceoryx2 update its
//! connections, which allocates; later ones do not). Publishing is not
//! quite: iceoryx2 0.10 itself allocates one small shared-state object per
//! loaned sample (`Publisher::loan_uninit` → `ChunkMutSharedState::new`, an
//! `Rc::new`), and no public API avoids it. Service and port setup (`open`)
//! allocates and may log.
//!
//! ## Threads
//! `ipc::Service` ports are single-threaded: create the port structs on the
//! thread that uses them.

use std::sync::Arc;
use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::publisher::PublisherCreateError;

use super::port::{Inbox, Outbox, WaitMode};
use super::setup::{cleanup_at_startup, create_node};
use super::topics::{IpcNode, IpcService, ServiceNames, Topic, PORT_BUFFER};
use crate::ipc::error::{CycleError, SetupError};
use crate::ipc::messages::Refusal;
use crate::ipc::messages::{JointState, Telemetry, TorqueCommand};

/// One daemon's ports: the publisher of `Out` (with the notifier that wakes
/// the peer), the subscriber of `In` (with the listener on the peer's
/// wake-up event, buffer [`PORT_BUFFER`]) and, for the controller, the
/// telemetry publisher. Opened through [`PlantPorts::open`] or
/// [`ControllerPorts::open`].
pub struct Endpoint<In: Topic, Out: Topic> {
    output: Outbox<Out>,
    /// The controller's telemetry; `None` for the plant.
    telemetry: Option<Outbox<Telemetry>>,
    input: Inbox<In>,
    // Dropped last: ports first, then the node that owns them.
    node: IpcNode,
}

/// The plant's (a driver's) endpoint: publishes joint states and wakes the
/// controller, receives torque commands.
pub type PlantPorts = Endpoint<TorqueCommand, JointState>;

/// The controller's endpoint: receives joint states, publishes torque
/// commands (waking the plant) and telemetry.
pub type ControllerPorts = Endpoint<JointState, TorqueCommand>;

/// What tells the two endpoints apart beyond their topics.
struct Role {
    /// The error when the `Out` service already has its one publisher.
    owned: fn(Arc<str>) -> SetupError,
    /// Whether the endpoint also publishes telemetry.
    telemetry: bool,
}

impl<In: Topic, Out: Topic> Endpoint<In, Out> {
    /// Cleans up dead nodes, creates node `node_name` and opens the ports in
    /// this order: the `Out` publisher (first, so that a second owner fails
    /// before it disturbs the first), the telemetry publisher if the role has
    /// one, the `In` subscriber and its listener.
    fn open_as(
        names: &ServiceNames,
        node_name: &str,
        joints: usize,
        role: Role,
    ) -> Result<Self, SetupError> {
        cleanup_at_startup();
        let node = create_node(node_name)?;
        let output = Outbox::open(&node, names, role.owned)?;
        let telemetry = if role.telemetry {
            Some(Outbox::open(&node, names, |service| {
                SetupError::CreatePublisher {
                    service,
                    source: PublisherCreateError::ExceedsMaxSupportedPublishers,
                }
            })?)
        } else {
            None
        };
        let input = Inbox::open(&node, names, PORT_BUFFER, Some(joints as u32))?;
        Ok(Self {
            output,
            telemetry,
            input,
            node,
        })
    }

    /// Publishes `msg` exactly as given (stamp `publish_time_ns` before the
    /// call) and wakes the peer. Never blocks (safe overflow).
    #[inline]
    pub fn publish(&mut self, msg: &Out) -> Result<(), CycleError> {
        self.output.publish(msg)
    }

    /// Drains everything received and returns the newest message, or `None`
    /// when nothing arrived since the last call.
    #[inline]
    pub fn latest(&mut self) -> Result<Option<In>, CycleError> {
        self.input.latest()
    }

    /// Waits up to `timeout` for a message (woken by the peer's event), then
    /// drains and returns the newest. `None` = timeout. Returns at once when
    /// a message is already queued.
    #[inline]
    pub fn wait(&mut self, timeout: Duration) -> Result<Option<In>, CycleError> {
        self.input.wait_latest(timeout)
    }

    /// One wait for a message, as `mode` says: a single poll
    /// ([`WaitMode::BusyPoll`], with a spin hint when nothing came) or an
    /// event wait of up to `max_wait` ([`WaitMode::Event`]; a signal ends it
    /// early with `None`, so the caller can check its stop flag).
    #[inline]
    pub fn next(&mut self, mode: WaitMode, max_wait: Duration) -> Result<Option<In>, CycleError> {
        self.input.next(mode, max_wait)
    }

    /// Drains everything received through `f`, oldest first; returns how many.
    #[inline]
    pub fn drain(&mut self, f: impl FnMut(&In)) -> Result<usize, CycleError> {
        self.input.drain(f)
    }

    /// Messages received and refused so far for a foreign layout version or
    /// another arm's joint count.
    pub fn refused_messages(&self) -> u64 {
        self.input.refused()
    }

    /// The most recent refusal (which message, why), if any.
    pub fn last_refused(&self) -> Option<Refusal> {
        self.input.last_refused()
    }

    /// Listener of the input's wake-up event, e.g. to attach to a `WaitSet`
    /// (`Some` for both daemons: joint states and torque commands have one).
    /// `latest`, `wait`, `next` and `drain` consume its notifications.
    pub fn listener(&self) -> Option<&Listener<IpcService>> {
        self.input.listener()
    }

    /// The iceoryx2 node owning the ports.
    pub fn node(&self) -> &IpcNode {
        &self.node
    }
}

impl PlantPorts {
    /// Cleans up dead nodes, creates node `node_name` and opens the ports of
    /// the plant of an arm of `joints` joints (torque commands for another
    /// count are refused). Fails with [`SetupError::StateServiceOwned`] when
    /// another plant already publishes joint states for this robot.
    pub fn open(names: &ServiceNames, node_name: &str, joints: usize) -> Result<Self, SetupError> {
        let role = Role {
            owned: |service| SetupError::StateServiceOwned { service },
            telemetry: false,
        };
        Self::open_as(names, node_name, joints, role)
    }

    /// [`publish`](Endpoint::publish) a joint state; wakes the controller.
    #[inline]
    pub fn publish_state(&mut self, state: &JointState) -> Result<(), CycleError> {
        self.publish(state)
    }

    /// [`latest`](Endpoint::latest) torque command.
    #[inline]
    pub fn latest_torque(&mut self) -> Result<Option<TorqueCommand>, CycleError> {
        self.latest()
    }

    /// [`wait`](Endpoint::wait) for a torque command.
    #[inline]
    pub fn wait_torque(&mut self, timeout: Duration) -> Result<Option<TorqueCommand>, CycleError> {
        self.wait(timeout)
    }

    /// [`next`](Endpoint::next) torque command.
    #[inline]
    pub fn next_torque(
        &mut self,
        mode: WaitMode,
        max_wait: Duration,
    ) -> Result<Option<TorqueCommand>, CycleError> {
        self.next(mode, max_wait)
    }

    /// [`drain`](Endpoint::drain) the torque commands.
    #[inline]
    pub fn drain_torque(&mut self, f: impl FnMut(&TorqueCommand)) -> Result<usize, CycleError> {
        self.drain(f)
    }
}

impl ControllerPorts {
    /// Cleans up dead nodes, creates node `node_name` and opens the ports of
    /// the controller of an arm of `joints` joints (joint states for another
    /// count are refused). The torque publisher is created first: when
    /// another controller already owns the torque service this fails with
    /// [`SetupError::TorqueServiceOwned`] and leaves the owner undisturbed.
    pub fn open(names: &ServiceNames, node_name: &str, joints: usize) -> Result<Self, SetupError> {
        let role = Role {
            owned: |service| SetupError::TorqueServiceOwned { service },
            telemetry: true,
        };
        Self::open_as(names, node_name, joints, role)
    }

    /// [`publish`](Endpoint::publish) a torque command; wakes the plant.
    #[inline]
    pub fn publish_torque(&mut self, cmd: &TorqueCommand) -> Result<(), CycleError> {
        self.publish(cmd)
    }

    /// Publishes one telemetry record. Never blocks: a full subscriber loses
    /// its oldest record (safe overflow); with no subscriber the record is
    /// simply dropped.
    #[inline]
    pub fn publish_telemetry(&mut self, telemetry: &Telemetry) -> Result<(), CycleError> {
        match &self.telemetry {
            Some(outbox) => outbox.publish(telemetry),
            // Not reached: `ControllerPorts::open` always opens it.
            None => Ok(()),
        }
    }

    /// [`latest`](Endpoint::latest) joint state.
    #[inline]
    pub fn latest_state(&mut self) -> Result<Option<JointState>, CycleError> {
        self.latest()
    }

    /// [`wait`](Endpoint::wait) for a joint state.
    #[inline]
    pub fn wait_state(&mut self, timeout: Duration) -> Result<Option<JointState>, CycleError> {
        self.wait(timeout)
    }

    /// [`next`](Endpoint::next) joint state.
    #[inline]
    pub fn next_state(
        &mut self,
        mode: WaitMode,
        max_wait: Duration,
    ) -> Result<Option<JointState>, CycleError> {
        self.next(mode, max_wait)
    }

    /// [`drain`](Endpoint::drain) the joint states.
    #[inline]
    pub fn drain_states(&mut self, f: impl FnMut(&JointState)) -> Result<usize, CycleError> {
        self.drain(f)
    }
}

/// A passive subscriber of one topic with its own node, for loggers, tools
/// and tests. With a buffer of `n` it sees every message as long as it drains
/// before `n` accumulate (older ones are overwritten otherwise).
pub struct Observer<T: Topic> {
    input: Inbox<T>,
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
    /// wake-up event when it has one. Takes messages of any joint count up
    /// to `MAX_JOINTS` (still refusing non-zero unused entries).
    pub fn open(names: &ServiceNames, node_name: &str, buffer: usize) -> Result<Self, SetupError> {
        let node = create_node(node_name)?;
        let input = Inbox::open(&node, names, buffer, None)?;
        Ok(Self { input, node })
    }

    /// Calls `f` for every queued message, oldest first; returns how many.
    pub fn drain(&mut self, f: impl FnMut(&T)) -> Result<usize, CycleError> {
        self.input.drain(f)
    }

    /// Drains and returns the newest queued message.
    pub fn latest(&mut self) -> Result<Option<T>, CycleError> {
        self.input.latest()
    }

    /// Waits up to `timeout` until at least one message is queued, then
    /// drains all of them through `f`; returns how many (0 = timeout). Topics
    /// with a wake-up event block on it; telemetry is polled every
    /// [`POLL_INTERVAL`](super::POLL_INTERVAL).
    pub fn wait_drain(
        &mut self,
        timeout: Duration,
        f: impl FnMut(&T),
    ) -> Result<usize, CycleError> {
        self.input.wait_drain(timeout, f)
    }

    /// Like [`Observer::wait_drain`] but returns only the newest message.
    pub fn wait_latest(&mut self, timeout: Duration) -> Result<Option<T>, CycleError> {
        self.input.wait_latest(timeout)
    }

    /// Messages refused so far for a foreign layout version or a bad shape.
    pub fn refused_messages(&self) -> u64 {
        self.input.refused()
    }

    /// The most recent refusal (which message, why), if any.
    pub fn last_refused(&self) -> Option<Refusal> {
        self.input.last_refused()
    }

    /// Listener of the topic's wake-up event (`None` for telemetry).
    pub fn listener(&self) -> Option<&Listener<IpcService>> {
        self.input.listener()
    }

    /// The iceoryx2 node owning the subscriber.
    pub fn node(&self) -> &IpcNode {
        &self.node
    }
}
