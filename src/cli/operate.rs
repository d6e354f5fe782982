//! The operator's commands: `status`, `activate`, `deactivate`, `stop`,
//! `param get|set|dump` and `switch`, each a request on a robot's control
//! service (iceoryx2 request-response), answered by its controller.

use super::{CliResult, ExitWith};
use clap::{Args, Subcommand};
use pointwise::ipc::messages::read_text;
use pointwise::ipc::services::{list_robots, ControlClient, ControlError, RobotOnMachine};
use pointwise::ipc::{
    fault, lifecycle, outcome, request, status, ControlRequest, ControlResponse, ServiceNames,
    StateObserver,
};
use pointwise::law::LawKind;
use serde::Serialize;
use std::time::Duration;

/// Node name of the operator's tools.
const CLI_NODE: &str = "pointwise-cli";

/// Which robot a request goes to.
#[derive(Debug, Args, Clone)]
pub struct RobotArgs {
    /// The robot (`[robot] name` of its scenario).
    #[arg(value_name = "ROBOT")]
    pub robot: String,
    /// Service-name prefix of the robot (`[ipc] prefix`); without it, the
    /// prefix of the one robot of that name running on this machine.
    #[arg(long)]
    pub prefix: Option<String>,
    /// Seconds to wait for the controller's answer (0 < S <= 60).
    #[arg(long, value_name = "S", default_value_t = 2.0, value_parser = parse_timeout)]
    pub timeout: f64,
    /// Print the whole answer as JSON.
    #[arg(long)]
    pub json: bool,
    /// Ask the robot's plant (its driver's control service) instead of its
    /// controller (activate, deactivate, stop).
    #[arg(long)]
    pub plant: bool,
}

fn parse_timeout(s: &str) -> Result<f64, String> {
    super::parse_seconds(s, 60.0)
}

/// `pointwise param ...`.
#[derive(Debug, Subcommand)]
pub enum ParamCommand {
    /// Print a parameter's value (TOML), e.g. `param get scara law.kv`.
    Get {
        /// Robot and options.
        #[command(flatten)]
        robot: RobotArgs,
        /// Key, e.g. `law.kv` or `law.pd_optimal.horizon_s`.
        key: String,
    },
    /// Change a parameter between two cycles, checked like a config value,
    /// e.g. `param set scara law.kv '[50, 50]'`.
    Set {
        /// Robot and options.
        #[command(flatten)]
        robot: RobotArgs,
        /// Key: `law.*` or one of the live `safety.*` keys.
        key: String,
        /// TOML value, e.g. `[50.0, 50.0]`, `0.01` or `rmac`.
        #[arg(allow_hyphen_values = true)]
        value: String,
    },
    /// Print the live configuration as TOML that `--config` reads back.
    Dump {
        /// Robot and options.
        #[command(flatten)]
        robot: RobotArgs,
    },
}

/// `pointwise switch`.
#[derive(Debug, Args)]
pub struct SwitchArgs {
    /// Robot and options.
    #[command(flatten)]
    pub robot: RobotArgs,
    /// The law to switch to between two cycles.
    #[arg(long, value_parser = super::law_parser())]
    pub law: LawKind,
}

/// `pointwise status`.
#[derive(Debug, Args)]
pub struct StatusArgs {
    /// Print again every second until interrupted.
    #[arg(long)]
    pub watch: bool,
    /// Print JSON (one document per print).
    #[arg(long)]
    pub json: bool,
    /// Seconds to wait for each controller's answer (0 < S <= 60).
    #[arg(long, value_name = "S", default_value_t = 1.0, value_parser = parse_timeout)]
    pub timeout: f64,
    /// Every robot on every host that a bridge reports, over Zenoh from ENDPOINT
    /// (tcp/ADDR:PORT; runs pointwise-bridge status).
    #[arg(long, value_name = "ENDPOINT", conflicts_with = "watch")]
    pub zenoh: Option<String>,
}

/// A controller's answer, as printed with `--json`.
#[derive(Debug, Serialize)]
pub struct AnswerOut {
    /// `done` or `refused`.
    pub outcome: &'static str,
    /// The answer's text.
    pub text: String,
    /// `active`, `inactive` or `stopped`.
    pub lifecycle: &'static str,
    /// The law running.
    pub law: String,
    /// `realtime` or `lockstep`.
    pub clock: &'static str,
    /// Sequence of the last state answered before a change took effect.
    pub effective_after_state: Option<u64>,
    /// Controller's process id.
    pub server_pid: u32,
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
    /// Changes through the control service so far.
    pub changes: u64,
    /// Cycles per second over the last second (Hz).
    pub rate_hz: f64,
    /// Sequence of the last state.
    pub last_state_sequence: Option<u64>,
    /// Age of the last state at answering (ms).
    pub last_state_age_ms: Option<f64>,
    /// Names of the telemetry fault bits of the last cycle.
    pub faults: Vec<&'static str>,
    /// The plant's watchdog as its last state says: `ok`, `tripped`, or
    /// `unknown` before the first state.
    pub watchdog: &'static str,
    /// Request round trip measured by this client (ms).
    pub round_trip_ms: f64,
    /// CLOCK_MONOTONIC when the request was sent (ns).
    pub sent_ns: u64,
    /// CLOCK_MONOTONIC when the controller sent the answer (ns).
    pub answered_ns: u64,
}

impl AnswerOut {
    fn of(r: &ControlResponse, sent_ns: u64, received_ns: u64) -> Self {
        let known = |v: u64| (v != u64::MAX).then_some(v);
        Self {
            outcome: if r.outcome == outcome::DONE {
                "done"
            } else {
                "refused"
            },
            text: read_text(&r.text).unwrap_or("").to_owned(),
            lifecycle: match r.lifecycle {
                lifecycle::ACTIVE => "active",
                lifecycle::INACTIVE => "inactive",
                _ => "stopped",
            },
            law: read_text(&r.law).unwrap_or("?").to_owned(),
            clock: if r.clock == 1 { "lockstep" } else { "realtime" },
            effective_after_state: known(r.effective_after_state),
            server_pid: r.server_pid,
            cycles: r.cycles,
            overruns: r.overruns,
            stale_states: r.stale_states,
            state_faults: r.state_faults,
            safe_commands: r.safe_commands,
            changes: r.changes,
            rate_hz: r.rate_hz,
            last_state_sequence: known(r.last_state_sequence),
            last_state_age_ms: known(r.last_state_age_ns).map(|ns| ns as f64 * 1e-6),
            faults: fault::NAMES
                .iter()
                .filter(|(bit, _)| r.fault_flags & bit != 0)
                .map(|(_, name)| *name)
                .collect(),
            watchdog: match known(r.last_state_sequence) {
                None => "unknown",
                Some(_) if r.plant_status_flags & status::FAULT_WATCHDOG != 0 => "tripped",
                Some(_) => "ok",
            },
            round_trip_ms: received_ns.saturating_sub(sent_ns) as f64 * 1e-6,
            sent_ns,
            answered_ns: r.publish_time_ns,
        }
    }
}

/// The prefix of robot `robot`: `given`, or else found by discovery — the
/// prefix of the one robot of that name on this machine, none (`""`) when
/// no robot of that name runs (the request then says there is no
/// controller), and an error listing them when several do.
pub fn discover_prefix(robot: &str, given: Option<&str>) -> Result<String, String> {
    if let Some(p) = given {
        return Ok(p.to_owned());
    }
    let found: Vec<RobotOnMachine> = list_robots()
        .map_err(|e| e.to_string())?
        .into_iter()
        .filter(|r| r.robot == robot)
        .collect();
    match found.as_slice() {
        [] => Ok(String::new()),
        [one] => Ok(one.prefix.clone()),
        several => Err(format!(
            "robot {robot:?} runs under {} prefixes ({}); choose one with --prefix",
            several.len(),
            several
                .iter()
                .map(|r| format!("{:?}", r.prefix))
                .collect::<Vec<_>>()
                .join(", ")
        )),
    }
}

/// Sends one request to `robot` and returns its answer (refused or done).
fn call(robot: &RobotArgs, kind: u32, key: &str, value: &str) -> Result<AnswerOut, OperateError> {
    call_raw(robot, kind, key, value).map(|(a, _)| a)
}

/// Why a request got no answer: the robot's prefix could not be found, or
/// the request failed on the wire.
#[derive(Debug)]
pub enum OperateError {
    /// Discovery found the robot's name under several prefixes, or failed.
    Prefix(String),
    /// The control service did not answer.
    Control(ControlError),
}

impl std::fmt::Display for OperateError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Prefix(why) => f.write_str(why),
            Self::Control(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for OperateError {}

impl From<ControlError> for OperateError {
    fn from(e: ControlError) -> Self {
        Self::Control(e)
    }
}

/// [`call`], also returning the answer's raw `plant_status_flags`.
fn call_raw(
    robot: &RobotArgs,
    kind: u32,
    key: &str,
    value: &str,
) -> Result<(AnswerOut, u32), OperateError> {
    let prefix =
        discover_prefix(&robot.robot, robot.prefix.as_deref()).map_err(OperateError::Prefix)?;
    let mut names = ServiceNames::new(&prefix, &robot.robot);
    if robot.plant {
        names.control = names.plant_control.clone();
    }
    let mut client = match ControlClient::open(&names, CLI_NODE) {
        Err(ControlError::NoController { service }) if robot.plant => {
            return Err(ControlError::Transport {
                service,
                reason: "no plant with a control service runs for this robot".into(),
            }
            .into())
        }
        other => other?,
    };
    let sent = pointwise::ipc::monotonic_ns();
    let r = client.call(
        ControlRequest::new(kind, 0, &robot.robot, key, value),
        Duration::from_secs_f64(robot.timeout),
    )?;
    Ok((
        AnswerOut::of(&r, sent, pointwise::ipc::monotonic_ns()),
        r.plant_status_flags,
    ))
}

/// Prints an answer (`--json`, or `plain` of it); a refusal is an error
/// line and exit 1.
fn report(robot: &RobotArgs, a: AnswerOut, plain: impl Fn(&AnswerOut) -> String) -> CliResult {
    if robot.json {
        outln!("{}", serde_json::to_string(&a)?)?;
    } else if a.outcome == "done" {
        let text = plain(&a);
        if text.ends_with('\n') {
            out!("{text}")?;
        } else {
            outln!("{text}")?;
        }
    }
    if a.outcome == "refused" {
        return Err(Box::new(ExitWith {
            code: 1,
            message: format!("{} refused: {}", robot.robot, a.text),
        }));
    }
    Ok(())
}

fn changed(robot: &RobotArgs) -> impl Fn(&AnswerOut) -> String + '_ {
    move |a| match a.effective_after_state {
        Some(s) => format!("{}: {} (from the state after {s})", robot.robot, a.text),
        None => format!("{}: {} (before the first state)", robot.robot, a.text),
    }
}

/// `pointwise activate|deactivate|stop ROBOT`.
pub fn lifecycle(robot: &RobotArgs, kind: u32) -> CliResult {
    let a = call(robot, kind, "", "")?;
    report(robot, a, changed(robot))
}

/// `pointwise param ...`.
pub fn param(command: &ParamCommand) -> CliResult {
    match command {
        ParamCommand::Get { robot, key } => {
            let a = call(robot, request::PARAM_GET, key, "")?;
            report(robot, a, |a| a.text.clone())
        }
        ParamCommand::Set { robot, key, value } => {
            let a = call(robot, request::PARAM_SET, key, value)?;
            report(robot, a, changed(robot))
        }
        ParamCommand::Dump { robot } => {
            let a = call(robot, request::PARAM_DUMP, "", "")?;
            report(robot, a, |a| a.text.clone())
        }
    }
}

/// `pointwise switch ROBOT --law KIND`.
pub fn switch(args: &SwitchArgs) -> CliResult {
    let a = call(&args.robot, request::SWITCH, "", args.law.name())?;
    report(&args.robot, a, changed(&args.robot))
}

/// One robot in `pointwise status`.
#[derive(Debug, Serialize)]
struct RobotStatus {
    prefix: String,
    robot: String,
    /// Joints of the arm as its plant reports them (`joint_count` of its
    /// newest joint state), if a state arrived within the status window.
    joints: Option<u32>,
    /// The processes that run the robot's plant (or driver): those that
    /// receive its torque commands and publish its joint states through one
    /// node, other than the controller; observers are not listed.
    plant_processes: Vec<String>,
    /// The controller's answer, if one answered.
    controller: Option<AnswerOut>,
    /// Why no controller answered.
    controller_missing: Option<String>,
    /// The plant's own answer (a plant run by the driver runner), if one answered.
    plant: Option<PlantOut>,
}

/// A plant's answer, its fields named as docs/driver.md's plant control
/// table maps them.
#[derive(Debug, Serialize)]
struct PlantOut {
    lifecycle: &'static str,
    clock: &'static str,
    pid: u32,
    periods: u64,
    missed_deadlines: u64,
    late_commands: u64,
    watchdog_trips: u64,
    safe_periods: u64,
    rate_hz: f64,
    last_state_sequence: Option<u64>,
    last_fresh_command_age_ms: Option<f64>,
    watchdog: &'static str,
    round_trip_ms: f64,
}

impl PlantOut {
    fn of(a: &AnswerOut, status_flags: u32) -> Self {
        Self {
            lifecycle: a.lifecycle,
            clock: a.clock,
            pid: a.server_pid,
            periods: a.cycles,
            missed_deadlines: a.overruns,
            late_commands: a.stale_states,
            watchdog_trips: a.state_faults,
            safe_periods: a.safe_commands,
            rate_hz: a.rate_hz,
            last_state_sequence: a.last_state_sequence,
            last_fresh_command_age_ms: a.last_state_age_ms,
            watchdog: if status_flags & status::FAULT_WATCHDOG != 0 {
                "tripped"
            } else {
                "ok"
            },
            round_trip_ms: a.round_trip_ms,
        }
    }
}

fn robot_status(found: &RobotOnMachine, timeout: f64) -> RobotStatus {
    let args = RobotArgs {
        robot: found.robot.clone(),
        prefix: Some(found.prefix.clone()),
        timeout,
        json: false,
        plant: false,
    };
    let (controller, missing) = if found.has_control {
        match call(&args, request::STATUS, "", "") {
            Ok(a) => (Some(a), None),
            Err(e) => (None, Some(e.to_string())),
        }
    } else {
        (None, Some("no controller".to_owned()))
    };
    let plant = if found.has_plant_control {
        let plant_args = RobotArgs {
            plant: true,
            ..args.clone()
        };
        call_raw(&plant_args, request::STATUS, "", "")
            .ok()
            .map(|(a, flags)| PlantOut::of(&a, flags))
    } else {
        None
    };
    let server_pid = controller.as_ref().map(|c| c.server_pid as i32);
    let plant_processes = found
        .loop_nodes()
        .iter()
        .filter(|n| Some(n.pid) != server_pid)
        .map(|n| format!("{}:{}", n.name, n.pid))
        .collect();
    RobotStatus {
        prefix: found.prefix.clone(),
        robot: found.robot.clone(),
        joints: joint_count(found, timeout.min(JOINT_COUNT_WINDOW_S)),
        plant_processes,
        controller,
        controller_missing: missing,
        plant,
    }
}

/// How long `status` waits for a robot's next joint state to read its joint
/// count (s): a few periods of any plant that runs.
const JOINT_COUNT_WINDOW_S: f64 = 0.1;

/// `joint_count` of the next joint state of `found` within `window_s`
/// seconds (its service keeps the newest state for a new subscriber), or
/// `None` when none arrives or the service has no subscriber slot free.
fn joint_count(found: &RobotOnMachine, window_s: f64) -> Option<u32> {
    if found.state_nodes.is_empty() {
        return None;
    }
    let names = ServiceNames::new(&found.prefix, &found.robot);
    let mut observer = StateObserver::open(&names, "pointwise-cli-status", 1).ok()?;
    let state = observer
        .wait_latest(Duration::from_secs_f64(window_s))
        .ok()??;
    Some(state.joint_count)
}

/// Columns of `status`'s table.
const COLUMNS: usize = 17;

fn status_table(robots: &[RobotStatus]) -> String {
    let mut rows = vec![[
        "ROBOT",
        "PREFIX",
        "JOINTS",
        "PLANT",
        "PLANT_STATE",
        "CONTROLLER",
        "STATE",
        "CLOCK",
        "LAW",
        "RATE_HZ",
        "AGE_MS",
        "CYCLES",
        "OVERRUNS",
        "STALE",
        "REFUSED",
        "WATCHDOG",
        "FAULTS",
    ]
    .map(String::from)];
    for r in robots {
        let plant = if r.plant_processes.is_empty() {
            "-".to_owned()
        } else {
            r.plant_processes.join(",")
        };
        let prefix = if r.prefix.is_empty() { "-" } else { &r.prefix };
        let joints = r.joints.map_or("-".to_owned(), |n| n.to_string());
        let plant_state = r.plant.as_ref().map_or("-".to_owned(), |p| {
            format!("{}/trips:{}", p.lifecycle, p.watchdog_trips)
        });
        match &r.controller {
            Some(c) => rows.push([
                r.robot.clone(),
                prefix.to_owned(),
                joints,
                plant,
                plant_state,
                format!("pid:{}", c.server_pid),
                c.lifecycle.to_owned(),
                c.clock.to_owned(),
                c.law.clone(),
                format!("{:.1}", c.rate_hz),
                c.last_state_age_ms
                    .map_or("-".into(), |ms| format!("{ms:.1}")),
                c.cycles.to_string(),
                c.overruns.to_string(),
                c.stale_states.to_string(),
                c.state_faults.to_string(),
                c.watchdog.to_owned(),
                if c.faults.is_empty() {
                    "-".into()
                } else {
                    c.faults.join("|")
                },
            ]),
            None => {
                let mut row: [String; COLUMNS] = Default::default();
                row[0] = r.robot.clone();
                row[1] = prefix.to_owned();
                row[2] = joints;
                row[3] = plant;
                row[4] = plant_state;
                row[5] = r.controller_missing.clone().unwrap_or_default();
                for cell in row.iter_mut().skip(6) {
                    *cell = "-".into();
                }
                rows.push(row);
            }
        }
    }
    let widths: Vec<usize> = (0..COLUMNS)
        .map(|i| rows.iter().map(|r| r[i].chars().count()).max().unwrap_or(0))
        .collect();
    let mut out = String::new();
    for row in &rows {
        let line: Vec<String> = row
            .iter()
            .zip(&widths)
            .map(|(c, w)| format!("{c:<w$}"))
            .collect();
        out.push_str(line.join("  ").trim_end());
        out.push('\n');
    }
    out
}

/// `pointwise status [--watch]`: every robot on this machine.
pub fn status(args: &StatusArgs) -> CliResult {
    if let Some(endpoint) = &args.zenoh {
        let mut bridge: Vec<std::ffi::OsString> =
            vec!["status".into(), "--connect".into(), endpoint.into()];
        bridge.extend(["--window".into(), format!("{}", 1.0 + args.timeout).into()]);
        if args.json {
            bridge.push("--json".into());
        }
        return super::record::exec_bridge(bridge);
    }
    if args.watch {
        pointwise::daemon::install_signal_handlers();
    }
    loop {
        let robots: Vec<RobotStatus> = list_robots()?
            .iter()
            .map(|r| robot_status(r, args.timeout))
            .collect();
        if args.json {
            outln!("{}", serde_json::to_string(&robots)?)?;
        } else if robots.is_empty() {
            outln!("no robot is running on this machine")?;
        } else {
            out!("{}", status_table(&robots))?;
        }
        if !args.watch {
            return Ok(());
        }
        for _ in 0..20 {
            if pointwise::daemon::stop_requested() {
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        if !args.json {
            outln!()?;
        }
    }
}
