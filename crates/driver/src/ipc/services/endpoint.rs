//! The ports of the two daemons and of passive observers.
//!
//! ## Foreign layouts
//! Every receive function drains the subscriber completely. A message whose
//! `layout_version` differs from [`LAYOUT_VERSION`](crate::ipc::messages::LAYOUT_VERSION)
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

use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::publisher::PublisherCreateError;

use super::port::{none_if_interrupted, spin_if_none, Inbox, Outbox, WaitMode, Wakeup};
use super::setup::{cleanup_at_startup, create_node};
use super::topics::{IpcNode, IpcService, ServiceNames, Topic, PORT_BUFFER};
use crate::ipc::error::{CycleError, SetupError};
use crate::ipc::messages::{JointState, Telemetry, TorqueCommand};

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
    /// [`POLL_INTERVAL`](super::POLL_INTERVAL).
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
