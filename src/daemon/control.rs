//! The controller's control service: a thread of its own that serves the
//! robot's request-response service (status, lifecycle, parameters, law
//! switch) and talks to the control loop through a bounded mailbox.
//!
//! The split keeps the cycle clean. Everything that allocates or takes
//! unknown time — receiving requests, parsing TOML values, validating the
//! changed scenario with [`Scenario::new`](crate::config::Scenario::new),
//! formatting answers, logging — happens on the control thread (an arm's
//! change is validated by [`ArmScenario::new`](crate::config::ArmScenario::new),
//! [`ArmParameters`]). The loop,
//! between two cycles, only takes a [`LoopCommand`] out of the mailbox
//! without blocking (`try_recv` on a preallocated bounded channel), applies
//! it (a lifecycle transition, or copies of checked law and safety
//! settings, [`LiveChange`], and a law built inline, without heap
//! allocation) and answers
//! with a [`LoopAck`] (`try_send`). It publishes its figures once per cycle
//! into [`LoopStatus`], a set of atomics the control thread reads.

use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use super::core::{LiveChange, LoopSafety};
use super::parameters::{self, ArmParameters};
use crate::config::{ClockMode, Config};
use crate::control::lifecycle::{Lifecycle, Transition, TransitionRefused};
use crate::ipc::messages::{read_text, write_text};
use crate::ipc::services::{ControlServer, ReceivedRequest};
use crate::ipc::{lifecycle, monotonic_ns, outcome, request, ControlResponse, ServiceNames};
use crate::law::LawKind;

/// One change made through the control service, as the controller's
/// report lists it (`control_log`).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ControlChange {
    /// `activate`, `deactivate`, `stop`, `param set` or `switch`.
    pub request: String,
    /// The parameter's key (`param set`, `switch`: `law.kind`).
    pub key: Option<String>,
    /// The value before (TOML; the lifecycle before for a transition).
    pub old: String,
    /// The value after (TOML; the lifecycle after for a transition).
    pub new: String,
    /// Sequence of the last state answered before the change took effect.
    pub effective_after_state: Option<u64>,
    /// CLOCK_MONOTONIC when the loop had taken it (ns).
    pub applied_ns: u64,
}

/// What the control thread asks of the loop; applied between two cycles.
/// Held inline (not boxed) on purpose: a box would be freed on the loop's
/// thread.
#[derive(Debug, Clone, Copy)]
#[allow(clippy::large_enum_variant)]
pub enum LoopCommand {
    /// A lifecycle transition.
    Transition(Transition),
    /// Run with these law and safety settings from the next cycle on (both
    /// already checked; the law is rebuilt from them).
    Apply(LiveChange),
}

/// The loop's answer to a [`LoopCommand`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopAck {
    /// The lifecycle after the command, or why a transition was refused.
    pub outcome: Result<Lifecycle, TransitionRefused>,
    /// `sequence` of the last state answered before the command took
    /// effect (`u64::MAX` before the first state): every command answering
    /// a later state follows it.
    pub effective_after_state: u64,
}

/// The loop's end of the mailbox.
pub struct ControlMailbox {
    commands: Receiver<LoopCommand>,
    acks: SyncSender<LoopAck>,
}

impl ControlMailbox {
    /// The next command, without blocking and without allocation.
    #[inline]
    pub fn next(&self) -> Option<LoopCommand> {
        self.commands.try_recv().ok()
    }

    /// Answers the command taken last, without blocking and without
    /// allocation (the control thread waits for it; the slot is free).
    #[inline]
    pub fn ack(&self, ack: LoopAck) {
        let _ = self.acks.try_send(ack);
    }
}

/// The control thread's end of the mailbox.
pub struct LoopLink {
    commands: SyncSender<LoopCommand>,
    acks: Receiver<LoopAck>,
}

/// The loop has ended; nothing can be applied any more.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LoopGone;

impl LoopLink {
    /// Sends `command` and waits for the loop's answer (it comes between two
    /// cycles, or within a few ms while the loop waits for a state); `Err`
    /// once the loop has ended or `stop` is set.
    pub fn send(&self, command: LoopCommand, stop: &AtomicBool) -> Result<LoopAck, LoopGone> {
        self.commands.send(command).map_err(|_| LoopGone)?;
        loop {
            match self.acks.recv_timeout(Duration::from_millis(100)) {
                Ok(ack) => return Ok(ack),
                Err(RecvTimeoutError::Timeout) if !stop.load(Ordering::Relaxed) => {}
                Err(_) => return Err(LoopGone),
            }
        }
    }
}

/// A mailbox of one slot each way (preallocated; neither end allocates).
pub fn mailbox() -> (LoopLink, ControlMailbox) {
    let (commands_tx, commands_rx) = sync_channel(1);
    let (acks_tx, acks_rx) = sync_channel(1);
    (
        LoopLink {
            commands: commands_tx,
            acks: acks_rx,
        },
        ControlMailbox {
            commands: commands_rx,
            acks: acks_tx,
        },
    )
}

/// The loop's figures, written by the loop once per cycle (relaxed atomic
/// stores, no allocation), read by the control thread for status answers.
#[derive(Debug)]
pub struct LoopStatus {
    lifecycle: AtomicU32,
    fault_flags: AtomicU32,
    plant_status_flags: AtomicU32,
    cycles: AtomicU64,
    overruns: AtomicU64,
    stale_states: AtomicU64,
    state_faults: AtomicU64,
    safe_commands: AtomicU64,
    last_state_sequence: AtomicU64,
    last_state_publish_ns: AtomicU64,
    rate_hz_bits: AtomicU64,
}

/// The figures of one cycle, as the loop hands them to [`LoopStatus::record`].
#[derive(Debug, Clone, Copy, Default)]
pub struct CycleFigures {
    /// Lifecycle now.
    pub lifecycle: Option<Lifecycle>,
    /// Telemetry fault bits of this cycle.
    pub fault_flags: u32,
    /// `status_flags` of the last state.
    pub plant_status_flags: u32,
    /// Cycles so far.
    pub cycles: u64,
    /// Overruns so far.
    pub overruns: u64,
    /// Periods without a fresh state so far.
    pub stale_states: u64,
    /// Refused states so far.
    pub state_faults: u64,
    /// Safe commands so far.
    pub safe_commands: u64,
    /// (sequence, publish time in ns) of the last state, if any.
    pub last_state: Option<(u64, u64)>,
}

fn lifecycle_code(l: Lifecycle) -> u32 {
    match l {
        Lifecycle::Active => lifecycle::ACTIVE,
        Lifecycle::Inactive => lifecycle::INACTIVE,
        Lifecycle::Stopped => lifecycle::STOPPED,
    }
}

impl LoopStatus {
    /// Status before the first cycle.
    pub fn new(start: Lifecycle) -> Self {
        Self {
            lifecycle: AtomicU32::new(lifecycle_code(start)),
            fault_flags: AtomicU32::new(0),
            plant_status_flags: AtomicU32::new(0),
            cycles: AtomicU64::new(0),
            overruns: AtomicU64::new(0),
            stale_states: AtomicU64::new(0),
            state_faults: AtomicU64::new(0),
            safe_commands: AtomicU64::new(0),
            last_state_sequence: AtomicU64::new(u64::MAX),
            last_state_publish_ns: AtomicU64::new(0),
            rate_hz_bits: AtomicU64::new(0f64.to_bits()),
        }
    }

    /// Stores one cycle's figures (loop side, no allocation).
    #[inline]
    pub fn record(&self, f: &CycleFigures) {
        let r = Ordering::Relaxed;
        if let Some(l) = f.lifecycle {
            self.lifecycle.store(lifecycle_code(l), r);
        }
        self.fault_flags.store(f.fault_flags, r);
        self.plant_status_flags.store(f.plant_status_flags, r);
        self.cycles.store(f.cycles, r);
        self.overruns.store(f.overruns, r);
        self.stale_states.store(f.stale_states, r);
        self.state_faults.store(f.state_faults, r);
        self.safe_commands.store(f.safe_commands, r);
        if let Some((seq, at)) = f.last_state {
            self.last_state_sequence.store(seq, r);
            self.last_state_publish_ns.store(at, r);
        }
    }

    /// Stores the lifecycle alone (after a transition).
    #[inline]
    pub fn set_lifecycle(&self, l: Lifecycle) {
        self.lifecycle.store(lifecycle_code(l), Ordering::Relaxed);
    }

    /// Stores the cycle rate measured over the last second (Hz).
    #[inline]
    pub fn set_rate(&self, hz: f64) {
        self.rate_hz_bits.store(hz.to_bits(), Ordering::Relaxed);
    }

    /// The lifecycle's name as stored.
    fn lifecycle_name(&self) -> &'static str {
        match self.lifecycle.load(Ordering::Relaxed) {
            lifecycle::ACTIVE => "active",
            lifecycle::INACTIVE => "inactive",
            _ => "stopped",
        }
    }

    /// Fills the status fields of `r` (time of answering: now).
    fn fill(&self, r: &mut ControlResponse) {
        let o = Ordering::Relaxed;
        r.lifecycle = self.lifecycle.load(o);
        r.fault_flags = self.fault_flags.load(o);
        r.plant_status_flags = self.plant_status_flags.load(o);
        r.cycles = self.cycles.load(o);
        r.overruns = self.overruns.load(o);
        r.stale_states = self.stale_states.load(o);
        r.state_faults = self.state_faults.load(o);
        r.safe_commands = self.safe_commands.load(o);
        r.last_state_sequence = self.last_state_sequence.load(o);
        r.last_state_age_ns = if r.last_state_sequence == u64::MAX {
            u64::MAX
        } else {
            monotonic_ns().saturating_sub(self.last_state_publish_ns.load(o))
        };
        r.rate_hz = f64::from_bits(self.rate_hz_bits.load(o));
    }
}

/// `None` for the "no state yet" marker `u64::MAX`.
fn known(v: u64) -> Option<u64> {
    (v != u64::MAX).then_some(v)
}

/// How often the control thread looks for a request.
pub const SERVE_POLL: Duration = Duration::from_micros(200);

/// The running control thread; stopped and joined on drop.
pub struct ControlThread {
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<Option<Vec<ControlChange>>>>,
}

/// The live configuration the control thread reads and changes (one
/// value, held by the control thread: its size does not matter).
#[allow(clippy::large_enum_variant)]
pub enum Live {
    /// A SCARA scenario's whole configuration.
    Scara(Config),
    /// An arm scenario's live parameters.
    Arm(ArmParameters),
}

impl Live {
    fn get(&self, key: &str) -> Result<String, String> {
        match self {
            Self::Scara(c) => parameters::get(c, key),
            Self::Arm(a) => a.get(key),
        }
        .map_err(|e| e.to_string())
    }

    fn dump(&self) -> Result<String, String> {
        match self {
            Self::Scara(c) => toml::to_string(c).map_err(|e| e.to_string()),
            Self::Arm(a) => Ok(a.dump()),
        }
    }

    /// The configuration with `key` set to `text`, checked, and what the
    /// loop applies for it.
    fn set(&self, key: &str, text: &str) -> Result<(Self, LiveChange), String> {
        match self {
            Self::Scara(c) => {
                let candidate = parameters::set(c, key, text).map_err(|e| e.to_string())?;
                let change = LiveChange {
                    law: candidate.law.choice(candidate.timing.control_period_s),
                    safety: LoopSafety::scara(&candidate.safety),
                };
                Ok((Self::Scara(candidate), change))
            }
            Self::Arm(a) => {
                let candidate = a.set(key, text).map_err(|e| e.to_string())?;
                let change = candidate.change();
                Ok((Self::Arm(candidate), change))
            }
        }
    }

    /// The name of the law `name` names, as `law.kind` takes it.
    fn law_named(&self, name: &str) -> Result<&'static str, String> {
        match self {
            Self::Scara(_) => LawKind::from_name(name)
                .map(LawKind::name)
                .ok_or_else(|| format!("unknown law {name:?}")),
            Self::Arm(_) => ArmParameters::law_named(name).map(|k| k.name()),
        }
    }

    fn law_name(&self) -> &'static str {
        match self {
            Self::Scara(c) => c.law.kind.name(),
            Self::Arm(a) => a.law_name(),
        }
    }
}

/// What the control thread serves.
struct Served {
    robot: String,
    /// The live configuration.
    live: Live,
    /// Name of the law running.
    law_name: &'static str,
    clock: ClockMode,
    status: Arc<LoopStatus>,
    link: LoopLink,
    stop: Arc<AtomicBool>,
    changes: u64,
    log: Vec<ControlChange>,
}

impl ControlThread {
    /// Starts the thread: it creates its own node `node_name` and the
    /// server of `names.control` (failing here, e.g. with
    /// `ControlServiceOwned`, before the loop starts), then serves requests
    /// until dropped. `live` is the configuration the controller starts with.
    pub fn start(
        names: &ServiceNames,
        node_name: &str,
        clock: ClockMode,
        live: Live,
        law_name: &'static str,
        status: Arc<LoopStatus>,
        link: LoopLink,
    ) -> Result<Self, crate::ipc::SetupError> {
        let stop = Arc::new(AtomicBool::new(false));
        let served = Served {
            robot: names.robot.clone(),
            clock,
            live,
            law_name,
            status,
            link,
            stop: stop.clone(),
            changes: 0,
            log: Vec::new(),
        };
        let ready = names.control.clone();
        let handle = ControlServer::spawn_serving(names, node_name, "control", move |server| {
            tracing::info!("control service {ready} ready");
            serve(server, served)
        })?;
        Ok(Self {
            stop,
            handle: Some(handle),
        })
    }
}

impl ControlThread {
    /// Stops the thread and returns every change it made, in order.
    pub fn finish(mut self) -> Vec<ControlChange> {
        self.stop.store(true, Ordering::Relaxed);
        self.handle
            .take()
            .and_then(|h| h.join().ok().flatten())
            .unwrap_or_default()
    }
}

impl Drop for ControlThread {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

fn serve(server: &mut ControlServer, mut s: Served) -> Vec<ControlChange> {
    let stop = s.stop.clone();
    server.serve_until(&stop, SERVE_POLL, "control service", |received| {
        s.answer(received)
    });
    s.log
}

impl Served {
    fn response(&self) -> ControlResponse {
        let mut r = ControlResponse {
            clock: match self.clock {
                ClockMode::Realtime => 0,
                ClockMode::Lockstep => 1,
            },
            server_pid: std::process::id(),
            changes: self.changes,
            ..ControlResponse::default()
        };
        self.status.fill(&mut r);
        write_text(&mut r.law, self.law_name);
        r
    }

    fn done(&self, text: &str) -> ControlResponse {
        let mut r = self.response();
        r.text_len = write_text(&mut r.text, text) as u32;
        r
    }

    fn refused(&self, reason: &str) -> ControlResponse {
        let mut r = self.done(reason);
        r.outcome = outcome::REFUSED;
        r
    }

    fn answer(&mut self, received: &ReceivedRequest) -> ControlResponse {
        let q = &received.request;
        let (Some(robot), Some(key), Some(value)) =
            (read_text(&q.robot), read_text(&q.key), read_text(&q.value))
        else {
            return self.refused("robot, key and value must be UTF-8");
        };
        if robot != self.robot {
            let reason = format!(
                "this controller serves robot {:?}, not {robot:?}",
                self.robot
            );
            tracing::warn!(%reason, "control request refused");
            return self.refused(&reason);
        }
        let result = match q.kind {
            request::STATUS => Ok(self.done("")),
            request::ACTIVATE => self.transition(Transition::Activate),
            request::DEACTIVATE => self.transition(Transition::Deactivate),
            request::STOP => self.transition(Transition::Stop),
            request::PARAM_GET => self.live.get(key).map(|v| self.done(&v)),
            request::PARAM_DUMP => self.live.dump().map(|t| self.done(&t)),
            request::PARAM_SET => self.set(key, value),
            request::SWITCH => match self.live.law_named(value) {
                Ok(name) => self.set("law.kind", name),
                Err(reason) => Err(reason),
            },
            other => Err(format!("unknown request kind {other}")),
        };
        result.unwrap_or_else(|reason| {
            tracing::warn!(kind = q.kind, key, value, %reason, "control request refused");
            self.refused(&reason)
        })
    }

    fn transition(&mut self, t: Transition) -> Result<ControlResponse, String> {
        // Read before the loop applies it: the loop sets the shared status
        // itself, so after the ack it already holds the new lifecycle.
        let before = self.status.lifecycle_name();
        let ack = self
            .link
            .send(LoopCommand::Transition(t), &self.stop)
            .map_err(|_| "the controller is stopping".to_string())?;
        let after = ack.outcome.map_err(|e| e.to_string())?;
        self.changes += 1;
        self.log.push(ControlChange {
            request: match t {
                Transition::Activate => "activate",
                Transition::Deactivate => "deactivate",
                Transition::Stop => "stop",
            }
            .into(),
            key: None,
            old: before.into(),
            new: after.name().into(),
            effective_after_state: known(ack.effective_after_state),
            applied_ns: monotonic_ns(),
        });
        self.status.set_lifecycle(after);
        tracing::info!(
            lifecycle = after.name(),
            effective_after_state = ack.effective_after_state,
            "controller {}",
            after.name()
        );
        let mut r = self.done(after.name());
        r.lifecycle = lifecycle_code(after);
        r.effective_after_state = ack.effective_after_state;
        Ok(r)
    }

    fn set(&mut self, key: &str, value: &str) -> Result<ControlResponse, String> {
        let (candidate, change) = self.live.set(key, value)?;
        let old = self.live.get(key).unwrap_or_else(|_| "(unset)".into());
        let new = candidate.get(key).unwrap_or_default();
        let ack = self
            .link
            .send(LoopCommand::Apply(change), &self.stop)
            .map_err(|_| "the controller is stopping".to_string())?;
        self.law_name = candidate.law_name();
        self.live = candidate;
        self.changes += 1;
        self.log.push(ControlChange {
            request: if key == "law.kind" {
                "switch"
            } else {
                "param set"
            }
            .into(),
            key: Some(key.to_owned()),
            old: old.clone(),
            new: new.clone(),
            effective_after_state: known(ack.effective_after_state),
            applied_ns: monotonic_ns(),
        });
        tracing::info!(
            key,
            old = %old,
            new = %new,
            law = self.law_name,
            effective_after_state = ack.effective_after_state,
            "parameter changed"
        );
        let mut r = self.done(&format!("{key} = {new}"));
        r.effective_after_state = ack.effective_after_state;
        Ok(r)
    }
}
