//! The plant's control service: the driver side of `pointwise status`,
//! `activate --plant`, `deactivate --plant` and `stop --plant`, served by the
//! runner for any [`Hardware`](crate::Hardware) on a thread of its own.
//!
//! While the plant is not active (`inactive`, or `stopped` by an operator,
//! latched until `activate`) the runner writes its safe action (zero torque
//! or the damping brake, as for the watchdog) whatever the controller
//! commands, and flags every state [`status::HELD`]. The loop takes
//! transitions out of a preallocated one-slot mailbox between periods,
//! without blocking or allocating, and stores its figures once per period in
//! atomics the control thread reads; the control thread receives, answers
//! and logs.
//!
//! It answers with the same [`ControlResponse`] as a controller; the fields
//! mean the plant's own figures (see docs/driver.md, "The plant's control
//! service").

use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use pointwise_core::control::lifecycle::{Lifecycle, Transition, TransitionRefused};

use crate::config::ClockMode;
use crate::ipc::messages::{read_text, write_text};
use crate::ipc::services::{ControlServer, ReceivedRequest};
use crate::ipc::{lifecycle, monotonic_ns, outcome, request, ControlResponse, ServiceNames};

/// The plant loop's answer to a transition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantAck {
    /// The lifecycle after it, or why it was refused.
    pub outcome: Result<Lifecycle, TransitionRefused>,
    /// `sequence` of the last state published before it took effect
    /// (`u64::MAX` before the first): from the next period on the arm is
    /// held (or commanded again).
    pub effective_after_state: u64,
}

/// The loop's end of the mailbox.
pub(crate) struct PlantMailbox {
    transitions: Receiver<Transition>,
    acks: SyncSender<PlantAck>,
}

impl PlantMailbox {
    /// The next transition, without blocking or allocation.
    #[inline]
    pub(crate) fn next(&self) -> Option<Transition> {
        self.transitions.try_recv().ok()
    }

    /// Answers the transition taken last, without blocking or allocation.
    #[inline]
    pub(crate) fn ack(&self, ack: PlantAck) {
        let _ = self.acks.try_send(ack);
    }
}

/// The plant loop's figures, stored once per period.
#[derive(Debug)]
pub(crate) struct PlantStatus {
    pub(crate) lifecycle: AtomicU32,
    pub(crate) status_flags: AtomicU32,
    pub(crate) periods: AtomicU64,
    pub(crate) missed_deadlines: AtomicU64,
    pub(crate) late_commands: AtomicU64,
    pub(crate) watchdog_trips: AtomicU64,
    pub(crate) safe_periods: AtomicU64,
    pub(crate) last_state_sequence: AtomicU64,
    pub(crate) last_command_ns: AtomicU64,
    pub(crate) rate_hz_bits: AtomicU64,
}

pub(crate) fn lifecycle_code(l: Lifecycle) -> u32 {
    match l {
        Lifecycle::Active => lifecycle::ACTIVE,
        Lifecycle::Inactive => lifecycle::INACTIVE,
        Lifecycle::Stopped => lifecycle::STOPPED,
    }
}

impl PlantStatus {
    fn new() -> Self {
        Self {
            lifecycle: AtomicU32::new(lifecycle::ACTIVE),
            status_flags: AtomicU32::new(0),
            periods: AtomicU64::new(0),
            missed_deadlines: AtomicU64::new(0),
            late_commands: AtomicU64::new(0),
            watchdog_trips: AtomicU64::new(0),
            safe_periods: AtomicU64::new(0),
            last_state_sequence: AtomicU64::new(u64::MAX),
            last_command_ns: AtomicU64::new(0),
            rate_hz_bits: AtomicU64::new(0f64.to_bits()),
        }
    }
}

/// The running plant control thread; stopped and joined on drop.
pub(crate) struct PlantControl {
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<Option<()>>>,
}

/// What [`PlantControl::start`] hands the loop.
pub(crate) struct PlantControlLoopSide {
    pub(crate) mailbox: PlantMailbox,
    pub(crate) status: Arc<PlantStatus>,
}

impl PlantControl {
    /// Starts the thread serving `names.plant_control` with node
    /// `node_name`; fails (before the loop starts) when the service cannot
    /// be served, e.g. `ControlServiceOwned` for a second plant.
    pub(crate) fn start(
        names: &ServiceNames,
        node_name: &str,
        clock: ClockMode,
    ) -> Result<(Self, PlantControlLoopSide), crate::ipc::SetupError> {
        let (t_tx, t_rx) = sync_channel(1);
        let (a_tx, a_rx) = sync_channel(1);
        let status = Arc::new(PlantStatus::new());
        let stop = Arc::new(AtomicBool::new(false));
        let served = Served {
            robot: names.robot.clone(),
            clock,
            status: status.clone(),
            transitions: t_tx,
            acks: a_rx,
            stop: stop.clone(),
            changes: 0,
        };
        let control_names = ServiceNames {
            control: names.plant_control.clone(),
            ..names.clone()
        };
        let handle = ControlServer::spawn_serving(
            &control_names,
            node_name,
            "plant-control",
            move |server| serve(server, served),
        )?;
        Ok((
            Self {
                stop,
                handle: Some(handle),
            },
            PlantControlLoopSide {
                mailbox: PlantMailbox {
                    transitions: t_rx,
                    acks: a_tx,
                },
                status,
            },
        ))
    }
}

impl Drop for PlantControl {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

struct Served {
    robot: String,
    clock: ClockMode,
    status: Arc<PlantStatus>,
    transitions: SyncSender<Transition>,
    acks: Receiver<PlantAck>,
    stop: Arc<AtomicBool>,
    changes: u64,
}

/// How often the plant's control thread looks for a request.
const SERVE_POLL: Duration = Duration::from_micros(200);

fn serve(server: &mut ControlServer, mut s: Served) {
    let stop = s.stop.clone();
    server.serve_until(&stop, SERVE_POLL, "plant control service", |received| {
        s.answer(received)
    });
}

impl Served {
    fn response(&self, text: &str) -> ControlResponse {
        let o = Ordering::Relaxed;
        let st = &self.status;
        let mut r = ControlResponse {
            clock: match self.clock {
                ClockMode::Realtime => 0,
                ClockMode::Lockstep => 1,
            },
            server_pid: std::process::id(),
            changes: self.changes,
            lifecycle: st.lifecycle.load(o),
            fault_flags: st.status_flags.load(o),
            plant_status_flags: st.status_flags.load(o),
            cycles: st.periods.load(o),
            overruns: st.missed_deadlines.load(o),
            stale_states: st.late_commands.load(o),
            state_faults: st.watchdog_trips.load(o),
            safe_commands: st.safe_periods.load(o),
            last_state_sequence: st.last_state_sequence.load(o),
            rate_hz: f64::from_bits(st.rate_hz_bits.load(o)),
            ..ControlResponse::default()
        };
        let last_command = st.last_command_ns.load(o);
        if last_command != 0 {
            r.last_state_age_ns = monotonic_ns().saturating_sub(last_command);
        }
        r.text_len = write_text(&mut r.text, text) as u32;
        r
    }

    fn refused(&self, reason: &str) -> ControlResponse {
        tracing::warn!(%reason, "plant control request refused");
        let mut r = self.response(reason);
        r.outcome = outcome::REFUSED;
        r
    }

    fn answer(&mut self, received: &ReceivedRequest) -> ControlResponse {
        let q = &received.request;
        let Some(robot) = read_text(&q.robot) else {
            return self.refused("the robot's name must be UTF-8");
        };
        if robot != self.robot {
            return self.refused(&format!(
                "this plant is robot {:?}, not {robot:?}",
                self.robot
            ));
        }
        let transition = match q.kind {
            request::STATUS => return self.response(""),
            request::ACTIVATE => Transition::Activate,
            request::DEACTIVATE => Transition::Deactivate,
            request::STOP => Transition::Stop,
            request::PARAM_GET | request::PARAM_SET | request::PARAM_DUMP | request::SWITCH => {
                return self
                    .refused("a plant has no live parameters or laws (ask the robot's controller)")
            }
            other => return self.refused(&format!("unknown request kind {other}")),
        };
        if self.transitions.send(transition).is_err() {
            return self.refused("the plant is stopping");
        }
        let ack = loop {
            match self.acks.recv_timeout(Duration::from_millis(100)) {
                Ok(ack) => break ack,
                Err(RecvTimeoutError::Timeout) if !self.stop.load(Ordering::Relaxed) => {}
                Err(_) => return self.refused("the plant is stopping"),
            }
        };
        match ack.outcome {
            Ok(after) => {
                self.changes += 1;
                self.status
                    .lifecycle
                    .store(lifecycle_code(after), Ordering::Relaxed);
                tracing::info!(
                    lifecycle = after.name(),
                    effective_after_state = ack.effective_after_state,
                    "plant {}",
                    after.name()
                );
                let mut r = self.response(after.name());
                r.effective_after_state = ack.effective_after_state;
                r
            }
            Err(e) => self.refused(&e.to_string()),
        }
    }
}
