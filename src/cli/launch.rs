//! `pointwise launch`: the plant (plant-sim, or any driver given with
//! `--plant`) and the controller as two child processes on two cores, the
//! scenario run to its end (or until Ctrl-C), and the run's trace and summary
//! built from the telemetry that crossed the shared memory. The daemons'
//! reports add the loop statistics; when a daemon fails, the trace and summary
//! are still written (then launch fails), and a daemon that left no report
//! has its figures shown as unknown (`null`), not 0.

use super::{check_tracking, summary_line, CliResult, ExitWith, LaunchArgs};
use pointwise::config::{ClockMode, Scenario};
use pointwise::daemon::report::{read_report, ReportReadError};
use pointwise::daemon::wire::trace_row;
use pointwise::daemon::{stop_requested, ControllerReport, PlantReport};
use pointwise::ipc::messages::fault;
use pointwise::ipc::services::MAX_OBSERVER_BUFFER;
use pointwise::ipc::{ServiceNames, TelemetrySubscriber};
use pointwise::rt::Percentiles;
use pointwise::sim::arm::{write_arm_trace_csv, ArmTraceRow};
use pointwise::sim::{
    laws_text, ArmSummary, ArmSummaryBuilder, RunRecord, Summary, SummaryBuilder, TraceRow,
};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus};
use std::time::{Duration, Instant};

/// `summary.json` of a launched run: the offline keys plus the loop
/// statistics. A figure from a daemon that left no report is `null` (unknown),
/// never 0; so are `controller` and `plant`, the reports themselves.
#[derive(Debug, Serialize)]
struct LaunchSummary<'a> {
    #[serde(flatten)]
    summary: &'a Summary,
    clock: ClockMode,
    /// Telemetry records lost between controller and launcher.
    telemetry_dropped: u64,
    /// Safe-action answers to a state already answered (no newer state came
    /// in time): counted here, not traced as rows of their own.
    safe_reanswers: u64,
    /// Full-loop round trip, plant state publish to torque receipt (ns; plant).
    loop_rtt_ns: Option<Percentiles>,
    /// Controller wake-up lateness against its deadlines (ns; controller).
    wakeup_lateness_ns: Option<Percentiles>,
    /// Controller compute time per cycle (ns; controller).
    compute_ns: Option<Percentiles>,
    /// Controller overruns.
    overruns: Option<u64>,
    /// Controller deadlines without a newer state.
    stale_states: Option<u64>,
    /// Plant periods integrated with a late command.
    late_commands: Option<u64>,
    /// Commands the plant clipped.
    out_of_bounds_commands: Option<u64>,
    /// Both daemons had SCHED_FIFO (false as soon as one is known not to).
    sched_fifo: Option<bool>,
    controller: Option<&'a ControllerReport>,
    plant: Option<&'a PlantReport>,
}

/// The environment variable naming the `pointwise` binary that runs the
/// daemons, set for the plant so it resolves the scenario with the same
/// build (docs/driver.md, "How a launched plant finds its scenario").
pub const BINARY_ENV: &str = "POINTWISE_BIN";

/// The lean controller daemon's binary (`src/bin/pointwise-controller.rs`),
/// beside this one.
pub const CONTROLLER_BINARY: &str = "pointwise-controller";

/// The recorder's binary (crate `pointwise-recorder`), beside this one.
pub const RECORDER_BINARY: &str = "pointwise-recorder";

/// Where the sibling binary `name` is: next to this executable (cargo puts the
/// workspace's binaries in one target directory).
pub fn sibling_binary(name: &str) -> Result<PathBuf, String> {
    let me = std::env::current_exe().map_err(|e| format!("cannot locate this executable: {e}"))?;
    let dir = me.parent().ok_or("executable has no parent directory")?;
    let candidate = dir.join(name);
    if candidate.is_file() {
        return Ok(candidate);
    }
    // Test binaries live one level deeper (target/<profile>/deps).
    if let Some(up) = dir.parent().map(|d| d.join(name)).filter(|p| p.is_file()) {
        return Ok(up);
    }
    Err(format!(
        "{name} not found next to {}; build the whole workspace (cargo build --release --workspace)",
        me.display()
    ))
}

struct Children {
    plant: Child,
    controller: Child,
    signalled: bool,
}

impl Children {
    /// Starts the controller ([`CONTROLLER_BINARY`]) and then the plant
    /// (`plant_bin` with `plant_args`, told `me` in [`BINARY_ENV`]), both on
    /// `config` and each writing its report to `reports` (plant,
    /// controller); when the plant cannot start, the controller is
    /// interrupted.
    fn start(
        me: &Path,
        plant_bin: &Path,
        plant_args: &[String],
        config: &Path,
        reports: (&Path, &Path),
    ) -> Result<Self, String> {
        let controller_bin = sibling_binary(CONTROLLER_BINARY)?;
        let controller = dies_with_launcher(&mut Command::new(&controller_bin))
            .arg("--config")
            .arg(config)
            .arg("--report")
            .arg(reports.1)
            .spawn()
            .map_err(|e| format!("cannot start the controller: {e}"))?;
        let plant = dies_with_launcher(&mut Command::new(plant_bin))
            .env(BINARY_ENV, me)
            .args(plant_args)
            .arg("--config")
            .arg(config)
            .arg("--report")
            .arg(reports.0)
            .spawn();
        match plant {
            Ok(plant) => Ok(Self {
                plant,
                controller,
                signalled: false,
            }),
            Err(e) => {
                super::interrupt(&controller);
                Err(format!("cannot start {}: {e}", plant_bin.display()))
            }
        }
    }

    fn forward_stop(&mut self) {
        if self.signalled {
            return;
        }
        self.signalled = true;
        for child in [&self.controller, &self.plant] {
            super::interrupt(child);
        }
    }

    /// Drains telemetry into `absorb` until both daemons have exited, and
    /// returns their exit statuses (plant, controller). Once one side is gone
    /// (done or failed), the other gets a moment to finish on its own, then
    /// SIGINT (at once if something failed or the user asked), then SIGKILL.
    fn run_to_exit(
        &mut self,
        telemetry: &mut TelemetrySubscriber,
        absorb: &mut impl FnMut(&pointwise::ipc::Telemetry),
    ) -> Result<(Option<ExitStatus>, Option<ExitStatus>), Box<dyn std::error::Error>> {
        let (mut plant_status, mut controller_status) = (None, None);
        let mut wind_down: Option<Instant> = None;
        while plant_status.is_none() || controller_status.is_none() {
            match telemetry.wait_drain(Duration::from_millis(5), &mut *absorb) {
                Ok(_) | Err(pointwise::ipc::CycleError::Interrupted { .. }) => {}
                Err(e) => return Err(e.into()),
            }
            if stop_requested() {
                self.forward_stop();
            }
            if plant_status.is_none() {
                plant_status = self.plant.try_wait()?;
            }
            if controller_status.is_none() {
                controller_status = self.controller.try_wait()?;
            }
            let failed = [plant_status, controller_status]
                .iter()
                .any(|s| s.is_some_and(|s| !s.success()));
            if plant_status.is_some() || controller_status.is_some() {
                let since = wind_down.get_or_insert_with(Instant::now).elapsed();
                if failed || stop_requested() || since > Duration::from_secs(2) {
                    self.forward_stop();
                }
                if since > Duration::from_secs(5) {
                    let _ = self.plant.kill();
                    let _ = self.controller.kill();
                }
            }
        }
        while telemetry.drain(&mut *absorb)? > 0 {}
        Ok((plant_status, controller_status))
    }
}

/// The recorder child of `launch --record`: its own process group, so a Ctrl-C
/// on the terminal reaches it only through the launcher, after the daemons
/// have stopped and everything they sent is recorded.
struct RecorderChild {
    child: Option<Child>,
}

impl RecorderChild {
    /// Starts `pointwise-recorder record` (to the file `out`, live on
    /// `live`, or both) and waits until it has subscribed to every topic.
    fn start(
        recorder: &Path,
        config: &Path,
        out: Option<&Path>,
        live: Option<std::net::SocketAddr>,
        work: &Path,
    ) -> Result<Self, Box<dyn std::error::Error>> {
        use std::os::unix::process::CommandExt;
        let ready = work.join("recorder.ready");
        let mut command = Command::new(recorder);
        command.arg("record").arg("--config").arg(config);
        if let Some(out) = out {
            command.arg("--out").arg(out);
        }
        if let Some(addr) = live {
            command.arg(format!("--live={addr}"));
        }
        let child = command
            .arg("--ready-file")
            .arg(&ready)
            .arg("--stop-with-parent")
            .arg("--from-start")
            .process_group(0)
            .spawn()
            .map_err(|e| format!("cannot start the recorder: {e}"))?;
        let mut me = Self { child: Some(child) };
        let started = Instant::now();
        while !ready.exists() {
            let child = me.child.as_mut().expect("running");
            if let Ok(Some(status)) = child.try_wait() {
                me.child = None;
                return Err(match status.code() {
                    // It said why in its own error line.
                    Some(code) if code != 0 => said_why(),
                    _ => format!("the recorder stopped before it was ready: {status}").into(),
                });
            }
            if started.elapsed() > Duration::from_secs(10) {
                return Err("the recorder was not ready within 10 s".into());
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(me)
    }

    /// SIGINT, then waits for the recorder to finish its file (kills it after 10 s).
    fn stop(&mut self) -> Result<ExitStatus, String> {
        let Some(mut child) = self.child.take() else {
            return Err("the recorder is not running".into());
        };
        super::interrupt(&child);
        let started = Instant::now();
        loop {
            if let Some(status) = child.try_wait().map_err(|e| e.to_string())? {
                return Ok(status);
            }
            if started.elapsed() > Duration::from_secs(10) {
                let _ = child.kill();
                let _ = child.wait();
                return Err(
                    "the recorder did not finish its file within 10 s and was killed".into(),
                );
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

impl Drop for RecorderChild {
    fn drop(&mut self) {
        if self.child.is_some() {
            let _ = self.stop();
        }
    }
}

/// `--record FILE`: fails before anything starts, in one line, when the
/// file cannot be written (missing parent directories are made, as for
/// `--out`).
fn check_record_file(args: &LaunchArgs) -> Result<(), String> {
    if let Some(out) = &args.record {
        let cannot = |e: std::io::Error| format!("cannot write {}: {e}", out.display());
        if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(cannot)?;
        }
        std::fs::File::create(out).map_err(cannot)?;
    }
    Ok(())
}

impl RecorderChild {
    /// The recorder `--record` / `--foxglove` ask for, on the children's
    /// scenario file `config` (SCARA or arm: the recorder reads either), or
    /// `None`. Call it before the daemons start: it subscribes first, so it
    /// misses nothing.
    fn for_launch(
        args: &LaunchArgs,
        config: &Path,
        work: &Path,
    ) -> Result<Option<Self>, Box<dyn std::error::Error>> {
        if args.record.is_none() && args.foxglove.is_none() {
            return Ok(None);
        }
        Self::start(
            &sibling_binary(RECORDER_BINARY)?,
            config,
            args.record.as_deref(),
            args.foxglove,
            work,
        )
        .map(Some)
    }
}

/// The launch's verdict on how the recorder ended (`recorded`: its exit, if
/// one ran): when it failed, exit 1 and an error saying the file may be
/// incomplete (or the live view stopped early), unless the recorder said
/// what happened itself (it exited with an error status after its own
/// error line): one line per cause.
fn recorder_outcome(args: &LaunchArgs, recorded: Option<Result<ExitStatus, String>>) -> CliResult {
    let Some(result) = recorded else {
        return Ok(());
    };
    let what = match &args.record {
        Some(path) => format!("{} may be incomplete", path.display()),
        None => "the live view stopped early".into(),
    };
    match result {
        Ok(status) if status.success() => Ok(()),
        Ok(status) if status.code().is_some() => Err(said_why()),
        Ok(status) => Err(format!("the recorder failed ({status}); {what}").into()),
        Err(e) => Err(format!("{e}; {what}").into()),
    }
}

/// A failure its process has already told in its own error line: exit 1,
/// nothing more printed.
fn said_why() -> Box<dyn std::error::Error> {
    ExitWith {
        code: 1,
        message: String::new(),
    }
    .into()
}

fn describe(status: Option<ExitStatus>) -> String {
    match status {
        Some(s) => s.to_string(),
        None => "still running".into(),
    }
}

/// Makes the child receive SIGTERM when this launcher dies, however it dies
/// (`kill -9` included, via `PR_SET_PDEATHSIG`): the daemons then stop as on
/// Ctrl-C, the controller with its safe action, so no child outlives its
/// launcher and keeps an arm moving. A launcher that died before the child
/// armed the signal makes the child refuse to start.
fn dies_with_launcher(command: &mut Command) -> &mut Command {
    use std::os::unix::process::CommandExt;
    // SAFETY: getpid has no preconditions.
    let launcher = unsafe { libc::getpid() };
    // SAFETY: the hook runs in the forked child before exec and only makes
    // two async-signal-safe system calls; it allocates nothing (the errors
    // are raw OS error codes).
    unsafe {
        command.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            if libc::getppid() != launcher {
                return Err(std::io::Error::from_raw_os_error(libc::ESRCH));
            }
            Ok(())
        })
    }
}

/// The plant's program and arguments: `--plant`'s command split at
/// whitespace, or this build's `plant-sim`.
fn plant_command(plant: Option<&str>) -> Result<(PathBuf, Vec<String>), String> {
    match plant {
        Some(command) => {
            let mut words = command.split_whitespace().map(str::to_owned);
            let program = words.next().ok_or("--plant: empty command")?;
            Ok((PathBuf::from(program), words.collect()))
        }
        None => Ok((sibling_binary("plant-sim")?, Vec::new())),
    }
}

/// What a launch counts of the telemetry it reads, either format.
#[derive(Debug, Default)]
struct TelemetryTally {
    /// Sequence number of the last record.
    last_sequence: u64,
    /// Records lost between controller and launcher.
    dropped: u64,
    /// Safe-action answers to a state already answered.
    reanswers: u64,
    /// The state the last record answered.
    last_state: Option<u64>,
}

impl TelemetryTally {
    /// Counts `t`; true when it is the first answer to its state: one trace
    /// row per control step. The safe action that answers the same state
    /// again (no newer state came) is counted, not traced a second time.
    fn first_answer(&mut self, t: &pointwise::ipc::Telemetry) -> bool {
        if t.sequence > self.last_sequence + 1 {
            self.dropped += t.sequence - self.last_sequence - 1;
        }
        self.last_sequence = t.sequence;
        if self.last_state == Some(t.state_sequence) {
            self.reanswers += 1;
            return false;
        }
        self.last_state = Some(t.state_sequence);
        true
    }
}

/// How the daemons of a launch ended: each one's exit, the recorder's
/// outcome and the two reports (`None` for a daemon that left none, with a
/// warning saying why).
struct DaemonsEnded {
    plant_status: Option<ExitStatus>,
    controller_status: Option<ExitStatus>,
    recorded: Option<Result<ExitStatus, String>>,
    plant: Option<PlantReport>,
    controller: Option<ControllerReport>,
}

impl DaemonsEnded {
    /// The launch's verdict once its trace and summary are written and
    /// shown: interrupted (exit 130, how far it got of `expected` samples),
    /// a daemon that failed, no control step at all (`samples` 0), then the
    /// recorder's outcome.
    fn verdict(self, args: &LaunchArgs, samples: u64, expected: u64) -> CliResult {
        if stop_requested() {
            return Err(ExitWith {
                code: INTERRUPTED_EXIT,
                message: format!(
                    "launch interrupted: the run stopped after {samples} of {expected} samples"
                ),
            }
            .into());
        }
        let ok = self.plant_status.is_some_and(|s| s.success())
            && self.controller_status.is_some_and(|s| s.success());
        if !ok {
            return Err(format!(
                "launch failed: plant {}, controller {}",
                describe(self.plant_status),
                describe(self.controller_status)
            )
            .into());
        }
        if samples == 0 {
            return Err("launch failed: the daemons ended without a single control step".into());
        }
        recorder_outcome(args, self.recorded)
    }
}

/// The one orchestration of a launch, for a scenario of either format: the
/// plant's command, `--record` and `--out` checked first; the children's
/// scenario (`config_text`, TOML) written to a work directory; the
/// telemetry subscribed and the recorder started before the daemons, so
/// that nothing is missed; then the controller and the plant run to their
/// exit, every telemetry record handed to `absorb`, and their reports read.
fn run_daemons(
    args: &LaunchArgs,
    config_text: &str,
    names: &ServiceNames,
    absorb: &mut impl FnMut(&pointwise::ipc::Telemetry),
) -> Result<DaemonsEnded, Box<dyn std::error::Error>> {
    let (plant_bin, plant_args) = plant_command(args.plant.as_deref())?;
    check_record_file(args)?;
    if let Some(dir) = &args.out {
        // Found before the run, not after it: the directory must be writable.
        pointwise::output::check_writable_dir(dir).map_err(|e| e.to_string())?;
    }
    let me = std::env::current_exe()?;
    let work_dir = WorkDir::create()?;
    let work = work_dir.0.clone();
    let config_path = work.join("scenario.toml");
    std::fs::write(&config_path, config_text)?;
    let plant_report = work.join("plant.json");
    let controller_report = work.join("controller.json");

    pointwise::daemon::install_signal_handlers();
    let mut telemetry = TelemetrySubscriber::open(names, "pointwise-launch", MAX_OBSERVER_BUFFER)?;
    let mut recorder = RecorderChild::for_launch(args, &config_path, &work)?;
    let mut children = Children::start(
        &me,
        &plant_bin,
        &plant_args,
        &config_path,
        (&plant_report, &controller_report),
    )?;
    let (plant_status, controller_status) = children.run_to_exit(&mut telemetry, absorb)?;
    let recorded = recorder.as_mut().map(RecorderChild::stop);
    let plant = read_report::<PlantReport>(&plant_report);
    let controller = read_report::<ControllerReport>(&controller_report);
    drop(work_dir);
    for (who, status, report) in [
        ("plant", plant_status, plant.as_ref().err()),
        ("controller", controller_status, controller.as_ref().err()),
    ] {
        if let Some(e) = report {
            errln!("warning: {}", no_report(who, status, e));
        }
    }
    Ok(DaemonsEnded {
        plant_status,
        controller_status,
        recorded,
        plant: plant.ok(),
        controller: controller.ok(),
    })
}

/// `pointwise launch`: a SCARA scenario here, an arm scenario by
/// [`run_arm`]; both through [`run_daemons`].
pub fn run(args: &LaunchArgs) -> CliResult {
    if let Some(arm) = args.scenario.arm_scenario() {
        return run_arm(args, arm?);
    }
    let mut config = args.scenario.config()?;
    if let Some(c) = args.clock {
        config.ipc.clock = c;
    }
    if let Some(p) = &args.prefix {
        config.ipc.prefix = p.clone();
    }
    let scenario =
        Scenario::new(config.clone()).map_err(pointwise::config::ConfigError::Invalid)?;
    let names = ServiceNames::new(&config.ipc.prefix, &config.robot.name);
    let mut builder = SummaryBuilder::new(&scenario);
    let mut rows: Vec<TraceRow> = Vec::with_capacity(scenario.steps as usize + 1);
    let mut tally = TelemetryTally::default();
    let mut absorb = |t: &pointwise::ipc::Telemetry| {
        if !tally.first_answer(t) {
            return;
        }
        let (row, diagnostics) = trace_row(t);
        builder.add_answer(&row, &diagnostics, t.fault_flags & fault::SAFE_STOP != 0);
        rows.push(row);
    };

    let ended = run_daemons(args, &toml::to_string(&config)?, &names, &mut absorb)?;
    let (plant, controller) = (ended.plant.as_ref(), ended.controller.as_ref());

    // What was seen is written and shown even when a daemon failed: the trace
    // up to its end, and the figures of a daemon without a report as unknown.
    let mut summary = builder.finish();
    if let Some(c) = controller {
        summary.laws = c.laws(&summary.law, scenario.control_period_s);
    }
    let launch = LaunchSummary {
        summary: &summary,
        clock: config.ipc.clock,
        telemetry_dropped: tally.dropped,
        safe_reanswers: tally.reanswers,
        loop_rtt_ns: plant.map(|p| p.loop_rtt_ns),
        wakeup_lateness_ns: controller.map(|c| c.wakeup_lateness_ns),
        compute_ns: controller.map(|c| c.compute_ns),
        overruns: controller.map(|c| c.overruns),
        stale_states: controller.map(|c| c.stale_states),
        late_commands: plant.map(|p| p.late_commands),
        out_of_bounds_commands: plant.map(|p| p.out_of_bounds_commands),
        sched_fifo: match (controller, plant) {
            (Some(c), Some(p)) => Some(c.sched_fifo && p.sched_fifo),
            (Some(r), None) if !r.sched_fifo => Some(false),
            (None, Some(r)) if !r.sched_fifo => Some(false),
            _ => None,
        },
        controller,
        plant,
    };
    // Each file whole or not at all; the error names the file and says when
    // the disk is full. The summary is printed either way, then the error.
    let written = match &args.out {
        Some(dir) => write_launch(dir, &summary, rows, &launch),
        None => Ok(()),
    };
    outln!("{}", summary_line(&summary))?;
    outln!("{}", loop_line(&launch))?;
    written?;
    ended.verdict(args, summary.samples, scenario.steps + 1)?;
    check_tracking(&summary, &scenario)
}

/// Writes a SCARA launch's DIR/trace.csv and DIR/summary.json (the offline
/// keys and the loop's).
fn write_launch(
    dir: &Path,
    summary: &Summary,
    rows: Vec<TraceRow>,
    launch: &LaunchSummary,
) -> CliResult {
    let record = RunRecord {
        summary: summary.clone(),
        rows,
    };
    record.write_to(dir)?;
    let json = serde_json::to_string_pretty(launch)? + "\n";
    pointwise::output::write_bytes(&dir.join("summary.json"), json.as_bytes())?;
    Ok(())
}

/// `pointwise launch`'s exit status for a run stopped by SIGINT or SIGTERM
/// (files written, summary printed, but the run is not complete): 130, as a
/// shell reports a command ended by Ctrl-C.
pub const INTERRUPTED_EXIT: u8 = 130;

/// The launcher's private directory (the children's scenario and reports),
/// removed whatever way the launcher returns.
struct WorkDir(PathBuf);

impl WorkDir {
    fn create() -> std::io::Result<Self> {
        let dir = std::env::temp_dir().join(format!("pointwise-launch-{}", std::process::id()));
        std::fs::create_dir_all(&dir)?;
        Ok(Self(dir))
    }
}

impl Drop for WorkDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Why `who`'s figures are unknown, on one line.
fn no_report(who: &str, status: Option<ExitStatus>, e: &ReportReadError) -> String {
    use std::os::unix::process::ExitStatusExt;
    match e {
        ReportReadError::Missing { .. } => {
            let how = match status {
                Some(s) if s.signal().is_some() => "was killed",
                _ => "ended",
            };
            format!(
                "the {who} left no report: it {how} ({}) before writing one; its figures are unknown",
                describe(status)
            )
        }
        _ => format!("the {who}'s report is unusable ({e}); its figures are unknown"),
    }
}

/// The loop statistics line; a figure whose daemon left no report shows as `unknown`.
fn loop_line(launch: &LaunchSummary) -> String {
    let us = |p: Option<Percentiles>| match p {
        Some(p) => format!(
            "p50 {:.1} p99 {:.1} max {:.1} us",
            p.p50 / 1e3,
            p.p99 / 1e3,
            p.max / 1e3
        ),
        None => UNKNOWN.into(),
    };
    let count = |n: Option<u64>| n.map_or_else(|| UNKNOWN.into(), |n| n.to_string());
    format!(
        "loop ({}): round trip {}; controller wake-up lateness {}; compute {}; overruns {}, stale states {}, late commands {}, telemetry dropped {}, SCHED_FIFO {}",
        launch.clock,
        us(launch.loop_rtt_ns),
        us(launch.wakeup_lateness_ns),
        us(launch.compute_ns),
        count(launch.overruns),
        count(launch.stale_states),
        count(launch.late_commands),
        launch.telemetry_dropped,
        match launch.sched_fifo {
            Some(true) => "granted",
            Some(false) => "not granted",
            None => UNKNOWN,
        }
    )
}

/// How a figure from a missing report is shown.
const UNKNOWN: &str = "unknown";

/// The summary of an arm launch (`summary.json` beside the arm trace): the
/// offline run's keys ([`ArmSummary`], built the same way from the traced
/// rows, its torques checked on every command) plus the loop's figures.
#[derive(Debug, Serialize)]
struct ArmLaunchSummary<'a> {
    #[serde(flatten)]
    summary: &'a ArmSummary,
    clock: ClockMode,
    /// Telemetry records examined: one per published command (with
    /// `telemetry_dropped` 0, every command the controller published).
    commands_checked: u64,
    telemetry_dropped: u64,
    safe_reanswers: u64,
    loop_rtt_ns: Option<Percentiles>,
    compute_ns: Option<Percentiles>,
    overruns: Option<u64>,
    stale_states: Option<u64>,
    /// Commands the plant received outside the bound (it checks every one).
    out_of_bounds_commands: Option<u64>,
    states_published: Option<u64>,
}

/// `pointwise launch` on an arm scenario: the controller and plant-sim on
/// the arm, the arm trace from telemetry, the summary; with `--record` /
/// `--foxglove` the recorder, as for the SCARA (frames by the URDF's link
/// names).
fn run_arm(args: &LaunchArgs, mut arm: pointwise::config::ArmScenario) -> CliResult {
    if let Some(c) = args.clock {
        arm.config.ipc.clock = c;
    }
    if let Some(p) = &args.prefix {
        arm.config.ipc.prefix = p.clone();
        arm.config
            .ipc
            .validate()
            .map_err(|e| pointwise::config::ConfigError::Invalid(e.within("ipc")))?;
    }
    // The children read the scenario from the work directory: its URDF by
    // the absolute path it was found at.
    let mut config = arm.config.clone();
    config.robot.urdf = std::fs::canonicalize(&arm.urdf_path)?;
    let names = ServiceNames::new(&config.ipc.prefix, &config.robot.name);
    let joints = arm.joint_count();
    let mut builder = ArmSummaryBuilder::new(&arm);
    let mut rows: Vec<ArmTraceRow> = Vec::with_capacity(arm.steps as usize + 1);
    let mut tally = TelemetryTally::default();
    let mut checked = 0u64;
    let mut absorb = |t: &pointwise::ipc::Telemetry| {
        checked += 1;
        builder.check_torque(&t.tau_nm[..joints.min(t.tau_nm.len())]);
        if !tally.first_answer(t) {
            return;
        }
        let row = ArmTraceRow::from(t);
        builder.add(&row, t.fault_flags & fault::SAFE_STOP != 0);
        rows.push(row);
    };
    let ended = run_daemons(args, &toml::to_string(&config)?, &names, &mut absorb)?;
    let (plant, controller) = (ended.plant.as_ref(), ended.controller.as_ref());
    let mut arm_summary = builder.finish();
    if let Some(c) = controller {
        arm_summary.laws = c.laws(&arm_summary.law, arm.control_period_s);
    }
    let summary = ArmLaunchSummary {
        summary: &arm_summary,
        clock: config.ipc.clock,
        commands_checked: checked,
        telemetry_dropped: tally.dropped,
        safe_reanswers: tally.reanswers,
        loop_rtt_ns: plant.map(|p| p.loop_rtt_ns),
        compute_ns: controller.map(|c| c.compute_ns),
        overruns: controller.map(|c| c.overruns),
        stale_states: controller.map(|c| c.stale_states),
        out_of_bounds_commands: plant.map(|p| p.out_of_bounds_commands),
        states_published: plant.map(|p| p.states_published),
    };
    let written = match &args.out {
        Some(dir) => write_arm_launch(dir, &arm, &rows, &summary),
        None => Ok(()),
    };
    outln!(
        "{} ({} joints, {}): {} samples, {}; overruns {}, \
         torques outside the bound: {} traced, {} at the plant{}",
        arm_summary.robot,
        arm_summary.joints,
        summary.clock,
        arm_summary.samples,
        arm_summary.tip_error_text(),
        summary.overruns.map_or("unknown".into(), |o| o.to_string()),
        arm_summary.torques_outside_bound,
        summary
            .out_of_bounds_commands
            .map_or("unknown".into(), |o| o.to_string()),
        laws_text(&arm_summary.laws),
    )?;
    written?;
    ended.verdict(args, rows.len() as u64, arm.steps + 1)?;
    super::run_verdict(
        arm_summary.non_finite.as_ref(),
        arm_summary.tracking_lost_warning(&config.tracking),
    )
}

/// Writes an arm launch's DIR/trace.csv and DIR/summary.json.
fn write_arm_launch(
    dir: &Path,
    arm: &pointwise::config::ArmScenario,
    rows: &[ArmTraceRow],
    summary: &ArmLaunchSummary,
) -> CliResult {
    pointwise::output::create_dir(dir)?;
    let mut csv = Vec::new();
    write_arm_trace_csv(&mut csv, arm.joint_count(), arm.task_dimension(), rows)?;
    pointwise::output::write_bytes(&dir.join("trace.csv"), &csv)?;
    let json = serde_json::to_string_pretty(summary)? + "\n";
    pointwise::output::write_bytes(&dir.join("summary.json"), json.as_bytes())?;
    Ok(())
}
