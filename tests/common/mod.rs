//! Helpers of the integration tests: the real binaries, a private service
//! prefix and a scratch directory per test, child processes killed on drop.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The `pointwise` binary cargo built for these tests.
pub fn pointwise_bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_pointwise"))
}

/// The `plant-sim` binary, built beside `pointwise` by `cargo test --workspace`
/// (cargo builds a package's binary for its integration tests, and
/// `plant-sim/tests/` has some).
pub fn plant_bin() -> PathBuf {
    let p = pointwise_bin().with_file_name("plant-sim");
    assert!(
        p.is_file(),
        "{} is missing: run the tests with `cargo test --workspace`",
        p.display()
    );
    p
}

/// A scratch directory and a service prefix of one test, removed on drop.
pub struct TestEnv {
    pub dir: PathBuf,
    pub prefix: String,
}

impl TestEnv {
    pub fn new(name: &str) -> Self {
        let prefix = format!("test-{name}-{}/", std::process::id());
        let dir =
            std::env::temp_dir().join(format!("pointwise-test-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Self { dir, prefix }
    }

    /// Writes a scenario: the paper's defaults with this test's prefix, plus `extra` TOML.
    pub fn config(&self, file: &str, clock: &str, extra: &str) -> PathBuf {
        let path = self.dir.join(file);
        let text = format!(
            "[ipc]\nprefix = \"{}\"\nclock = \"{clock}\"\n{extra}\n",
            self.prefix
        );
        std::fs::write(&path, text).unwrap();
        path
    }

    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }
}

impl Drop for TestEnv {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// A child process killed (SIGKILL) if the test ends while it still runs.
pub struct Daemon {
    pub child: Option<Child>,
    pub name: &'static str,
}

impl Daemon {
    pub fn spawn(name: &'static str, cmd: &mut Command) -> Self {
        let child = cmd
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {name}: {e}"));
        Self {
            child: Some(child),
            name,
        }
    }

    pub fn pid(&self) -> i32 {
        self.child.as_ref().unwrap().id() as i32
    }

    pub fn signal(&self, sig: i32) {
        // SAFETY: signalling our own child.
        unsafe { libc::kill(self.pid(), sig) };
    }

    pub fn is_running(&mut self) -> bool {
        self.child.as_mut().unwrap().try_wait().unwrap().is_none()
    }

    /// Waits for the exit (at most `timeout`), returning the output. On a
    /// timeout the panic shows, besides stderr, where the process and its
    /// descendants were stuck (their kernel state and, with gdb installed,
    /// every thread's stack).
    pub fn wait(mut self, timeout: Duration) -> Output {
        let start = Instant::now();
        while self.is_running() {
            if start.elapsed() > timeout {
                let stuck = describe_process_tree(self.pid());
                self.signal(libc::SIGKILL);
                let out = self.child.take().unwrap().wait_with_output().unwrap();
                panic!(
                    "{} did not stop within {timeout:?}; stderr:\n{}\nwhere it was stuck:\n{stuck}",
                    self.name,
                    String::from_utf8_lossy(&out.stderr)
                );
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        self.child.take().unwrap().wait_with_output().unwrap()
    }
}

/// Pids of the living children of `pid` (from `/proc/*/stat`).
fn children_of(pid: i32) -> Vec<i32> {
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    dir.flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<i32>().ok())
        .filter(|p| {
            std::fs::read_to_string(format!("/proc/{p}/stat"))
                .ok()
                // The field after the parenthesised name: state, then ppid.
                .and_then(|s| s.rsplit_once(')').map(|(_, rest)| rest.to_string()))
                .and_then(|rest| rest.split_whitespace().nth(1)?.parse::<i32>().ok())
                == Some(pid)
        })
        .collect()
}

/// The command line, kernel wait channel and thread stacks of `pid` and its
/// descendants, for a test that found a process hanging.
pub fn describe_process_tree(pid: i32) -> String {
    let mut out = String::new();
    let mut todo = vec![pid];
    while let Some(p) = todo.pop() {
        let read = |f: &str| std::fs::read_to_string(format!("/proc/{p}/{f}")).unwrap_or_default();
        out += &format!(
            "--- pid {p}: {} (wchan {})\n",
            read("cmdline").replace('\0', " ").trim(),
            read("wchan")
        );
        match Command::new("gdb")
            .args(["-p", &p.to_string(), "-batch", "-ex", "thread apply all bt"])
            .stdin(Stdio::null())
            .output()
        {
            Ok(o) => {
                let text = String::from_utf8_lossy(&o.stdout);
                out += &text
                    .lines()
                    .filter(|l| l.starts_with('#') || l.starts_with("Thread"))
                    .collect::<Vec<_>>()
                    .join("\n");
                out += "\n";
            }
            Err(e) => out += &format!("(no stacks: gdb: {e})\n"),
        }
        todo.extend(children_of(p));
    }
    out
}

impl Drop for Daemon {
    fn drop(&mut self) {
        if let Some(c) = self.child.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Asserts a process succeeded, showing its stderr otherwise.
pub fn assert_success(name: &str, out: &Output) {
    assert!(
        out.status.success(),
        "{name} failed with {}:\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Reads a JSON file.
pub fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// Waits until `path` exists (a daemon's report) or panics after `timeout`.
pub fn wait_for_file(path: &Path, timeout: Duration) {
    let start = Instant::now();
    while !path.exists() {
        assert!(
            start.elapsed() < timeout,
            "{} never appeared",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// The daemon tests of one test binary take turns: on two cores, daemons of
/// parallel tests (SCHED_FIFO loops, lockstep runs at full speed) would disturb
/// each other's timing.
static TURN: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Waits for this test's turn; the turn ends when the guard drops.
pub fn take_turn() -> std::sync::MutexGuard<'static, ()> {
    TURN.lock().unwrap_or_else(|e| e.into_inner())
}

/// Starts `pointwise controller --config CFG --report REPORT` (with `--hold`:
/// it keeps running after the path's end, until a signal).
pub fn spawn_controller(cfg: &Path, report: &Path, hold: bool) -> Daemon {
    let mut cmd = Command::new(pointwise_bin());
    cmd.arg("controller");
    if hold {
        cmd.arg("--hold");
    }
    cmd.arg("--config").arg(cfg).arg("--report").arg(report);
    Daemon::spawn("controller", &mut cmd)
}

/// Starts `plant-sim --config CFG [--report REPORT]`.
pub fn spawn_plant(cfg: &Path, report: Option<&Path>) -> Daemon {
    let mut cmd = Command::new(plant_bin());
    cmd.arg("--config").arg(cfg);
    if let Some(r) = report {
        cmd.arg("--report").arg(r);
    }
    Daemon::spawn("plant-sim", &mut cmd)
}

/// Runs `pointwise ARGS... --config CFG --out OUT` to completion and asserts it
/// succeeded.
pub fn run_pointwise(args: &[&str], cfg: &Path, out: &Path) -> Output {
    let output = Command::new(pointwise_bin())
        .args(args)
        .arg("--config")
        .arg(cfg)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert_success(&format!("pointwise {}", args.join(" ")), &output);
    output
}

/// Asserts every command is finite and within the paper's bounds, (4, 2) N·m.
pub fn assert_bounded(cmds: &[pointwise::ipc::TorqueCommand]) {
    for c in cmds {
        assert!(
            c.tau_nm.iter().all(|t| t.is_finite())
                && c.tau_nm[0].abs() <= 4.0
                && c.tau_nm[1].abs() <= 2.0,
            "unsafe command {c:?}"
        );
    }
}

/// Sets `key = value` in the file's text, where the key's line starts with
/// `key = `: the file's own line must be there.
pub fn set_line(text: &str, key_line: &str, value: &str) -> String {
    let line = text
        .lines()
        .find(|l| l.starts_with(key_line))
        .unwrap_or_else(|| panic!("the scenario file has no {key_line:?} line"));
    text.replace(line, &format!("{key_line}{value}"))
}

/// `config/panda.toml` with this test's service prefix and clock (lockstep
/// without real-time privileges, so parallel tests do not starve each
/// other), its URDF found by absolute path.
pub fn panda_config(env: &TestEnv, clock: &str) -> PathBuf {
    arm_config(env, "panda", "robots/panda/panda.urdf", clock)
}

/// `config/ur5.toml` as [`panda_config`] makes the Panda's.
pub fn ur5_config(env: &TestEnv, clock: &str) -> PathBuf {
    arm_config(env, "ur5", "robots/ur5/ur5_robot.urdf", clock)
}

/// `config/NAME.toml` (`panda` or `ur5`, lockstep) with `laps` laps of its
/// circle instead of its own.
pub fn arm_config_laps(env: &TestEnv, name: &str, laps: f64) -> PathBuf {
    let urdf = match name {
        "panda" => "robots/panda/panda.urdf",
        _ => "robots/ur5/ur5_robot.urdf",
    };
    let path = arm_config(env, name, urdf, "lockstep");
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, set_line(&text, "laps = ", &format!("{laps:?}"))).unwrap();
    path
}

/// `config/NAME.toml`, whose URDF line is `urdf = "URDF"`, as
/// [`panda_config`] makes the Panda's.
fn arm_config(env: &TestEnv, name: &str, urdf: &str, clock: &str) -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join(format!("config/{name}.toml"))).unwrap();
    let absolute = root.join("config").join(urdf);
    let text = text.replace(
        &format!("urdf = {urdf:?}"),
        &format!("urdf = {:?}", absolute.display().to_string()),
    );
    assert!(
        text.contains(&absolute.display().to_string()),
        "the URDF line moved"
    );
    let mut text = set_line(&text, "prefix = ", &format!("{:?}", env.prefix));
    text = set_line(&text, "clock = ", &format!("{clock:?}"));
    if clock == "lockstep" {
        text = set_line(&text, "fifo_priority = ", "0");
        text = set_line(&text, "lock_memory = ", "false");
    }
    let path = env.path(&format!("{name}-{clock}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// `None` when `python3 -c "import MODULES"` succeeds, else why not (its
/// error, or why python3 did not run): the tests that need PyPI packages
/// skip, or fail under `POINTWISE_REQUIRE_CROSSCHECKS=1`, with that reason.
pub fn python_imports_missing(modules: &str) -> Option<String> {
    match Command::new("python3")
        .args(["-c", &format!("import {modules}")])
        .output()
    {
        Ok(o) if o.status.success() => None,
        Ok(o) => Some(String::from_utf8_lossy(&o.stderr).trim().to_string()),
        Err(e) => Some(format!("python3: {e}")),
    }
}

/// `examples/python/validate_recording.py` on the MCAP file `path` (every
/// message checked against its schema by packages this project did not
/// write); asserts it succeeds and returns its JSON report.
pub fn validate_recording(path: &Path) -> serde_json::Value {
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/python/validate_recording.py"
    );
    let out = Command::new("python3")
        .arg(script)
        .arg(path)
        .output()
        .unwrap();
    assert_success("validate_recording.py", &out);
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Collects every message of a topic on a thread of its own until
/// finished; what arrived so far can be looked at meanwhile.
pub struct Collector<T: Copy + Send + 'static> {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    seen: std::sync::Arc<std::sync::Mutex<Vec<T>>>,
    handle: std::thread::JoinHandle<()>,
}

impl<T: pointwise::ipc::Topic + Copy + Send + 'static> Collector<T> {
    /// Starts a thread that observes the topic `T` of `names` with node
    /// `node` and drains it every 5 ms; returns once the observer is open.
    fn start(names: &pointwise::ipc::ServiceNames, node: &'static str) -> Self {
        use std::sync::atomic::{AtomicBool, Ordering};
        use std::sync::{Arc, Mutex};
        let stop = Arc::new(AtomicBool::new(false));
        let seen = Arc::new(Mutex::new(Vec::new()));
        let (flag, sink, names) = (stop.clone(), seen.clone(), names.clone());
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let handle = std::thread::spawn(move || {
            let mut observer = pointwise::ipc::Observer::<T>::open(&names, node, 4096).unwrap();
            ready_tx.send(()).unwrap();
            loop {
                let last = flag.load(Ordering::Relaxed);
                observer.drain(|m| sink.lock().unwrap().push(*m)).unwrap();
                if last {
                    break;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
        });
        ready_rx.recv().unwrap();
        Self { stop, seen, handle }
    }
}

impl<T: Copy + Send + 'static> Collector<T> {
    /// The newest message so far, if any.
    pub fn last(&self) -> Option<T> {
        self.seen.lock().unwrap().last().copied()
    }

    /// Stops collecting; every message received, in order.
    pub fn finish(self) -> Vec<T> {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        self.handle.join().unwrap();
        std::mem::take(&mut *self.seen.lock().unwrap())
    }
}

/// Every torque command published on the robot's service.
pub fn collect_commands(
    names: &pointwise::ipc::ServiceNames,
) -> Collector<pointwise::ipc::TorqueCommand> {
    Collector::start(names, "test-commands")
}

/// Every telemetry record published on the robot's service.
pub fn collect_telemetry(
    names: &pointwise::ipc::ServiceNames,
) -> Collector<pointwise::ipc::Telemetry> {
    Collector::start(names, "test-telemetry")
}

/// Every joint state published on the robot's service.
pub fn collect_states(
    names: &pointwise::ipc::ServiceNames,
) -> Collector<pointwise::ipc::JointState> {
    Collector::start(names, "test-states")
}

/// Expands the `{a,b,...}` groups a documented key may hold (applied
/// repeatedly, so several groups multiply).
fn expand_key(key: &str) -> Vec<String> {
    let Some(open) = key.find('{') else {
        return vec![key.to_owned()];
    };
    let close = open + key[open..].find('}').expect("closing brace");
    key[open + 1..close]
        .split(',')
        .flat_map(|alt| expand_key(&format!("{}{alt}{}", &key[..open], &key[close + 1..])))
        .collect()
}

/// The keys (first column, `{a,b}` expanded) of the first `| key |` table
/// after the line `heading` in docs/driver.md.
pub fn driver_md_keys(heading: &str) -> std::collections::BTreeSet<String> {
    let doc = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/driver.md"))
        .unwrap();
    doc.lines()
        .skip_while(|l| *l != heading)
        .skip_while(|l| !l.starts_with("| key |"))
        .skip(2)
        .take_while(|l| l.starts_with('|'))
        .flat_map(|l| {
            let key = l.trim_matches('|').split('|').next().unwrap();
            expand_key(key.trim().trim_matches('`'))
        })
        .collect()
}

/// Runs `pointwise COMMAND --config CFG --out OUT ARGS...` to its end,
/// whatever its exit.
pub fn pointwise_run(command: &str, cfg: &Path, out: &Path, args: &[&str]) -> Output {
    Command::new(pointwise_bin())
        .arg(command)
        .arg("--config")
        .arg(cfg)
        .arg("--out")
        .arg(out)
        .args(args)
        .output()
        .unwrap()
}

/// A plant setting that drives a run non-finite: a sensor noise of 1e308
/// (rad), whose every draw beyond 1.8 σ overflows the measured angle to
/// ±inf. The true state stays finite; the measured one does not.
pub const NON_FINITE_NOISE_RAD: &str = "1e308";

/// Runs `COMMAND` (`sim` or `launch`) on `cfg`, a scenario that goes
/// non-finite, into `out`, and asserts the verdict: exit 4, one
/// `error: non-finite run: ...` line naming the step K, `non_finite` in
/// summary.json, the error figures unknown (`null`, the key `error_key`)
/// and the summary line saying so; every trace row before K finite, and
/// row K not when the cause is the state or the tip error (a law's
/// non-finite torque is traced as the zero the bound commanded). Returns
/// (K, the `non_finite` object).
pub fn assert_non_finite_run(
    command: &str,
    cfg: &Path,
    out: &Path,
    args: &[&str],
    error_key: &str,
) -> (u64, serde_json::Value) {
    let run = pointwise_run(command, cfg, out, args);
    let err = String::from_utf8_lossy(&run.stderr);
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert_eq!(run.status.code(), Some(4), "{command}: {stdout}\n{err}");
    let errors: Vec<&str> = err.lines().filter(|l| l.starts_with("error: ")).collect();
    assert_eq!(errors.len(), 1, "{command}: {err}");
    let s = read_json(&out.join("summary.json"));
    let verdict = s["non_finite"].clone();
    let step = verdict["step"]
        .as_u64()
        .unwrap_or_else(|| panic!("{command}: {s}"));
    assert!(
        errors[0].starts_with("error: non-finite run: ")
            && errors[0].contains(&format!(" at step {step} ")),
        "{command}: {err}"
    );
    assert!(
        stdout.contains(&format!("unknown (non-finite from step {step})")),
        "{command}: {stdout}"
    );
    assert!(
        s[error_key].is_null(),
        "{command}: {error_key} is {}",
        s[error_key]
    );
    let trace = std::fs::read_to_string(out.join("trace.csv")).unwrap();
    let first = trace.lines().skip(1).position(|row| {
        row.split(',')
            .any(|cell| !cell.parse::<f64>().unwrap().is_finite())
    });
    if verdict["cause"] == "torque" {
        assert!(
            first.is_none_or(|k| k as u64 >= step),
            "{command}: {first:?}"
        );
    } else {
        assert_eq!(
            first,
            Some(step as usize),
            "{command}: the first non-finite row"
        );
    }
    (step, verdict)
}

/// Runs `COMMAND` (`sim` or `launch`) on `cfg`, a scenario that loses its
/// path, into `out`, and asserts the verdict every arm shares: exit 3, one
/// `warning: tracking lost at step K: ...` line and no error,
/// `tracking_lost` true in summary.json. Returns K.
pub fn assert_lost_path(command: &str, cfg: &Path, out: &Path, args: &[&str]) -> u64 {
    let run = pointwise_run(command, cfg, out, args);
    let err = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(3), "{command}: {err}");
    let warnings: Vec<&str> = err
        .lines()
        .filter(|l| l.starts_with("warning: tracking lost at step "))
        .collect();
    assert_eq!(warnings.len(), 1, "{command}: {err}");
    assert!(!err.contains("error:"), "{command}: {err}");
    let s = read_json(&out.join("summary.json"));
    assert_eq!(s["tracking_lost"], true, "{command}");
    let step = s["tracking_lost_step"].as_u64().unwrap();
    assert_eq!(
        warnings[0],
        format!(
            "warning: tracking lost at step {step}: the path error stayed above 20 mm for 0.1 s \
             (tracking.lost_error_m, tracking.lost_after_s)"
        ),
        "{command}"
    );
    step
}

/// A `trace.csv`'s header and rows as numbers (every row as long as the
/// header).
pub fn read_trace(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| {
            l.split(',')
                .map(|c| c.parse::<f64>().unwrap())
                .collect::<Vec<_>>()
        })
        .collect::<Vec<_>>();
    for r in &rows {
        assert_eq!(r.len(), header.len());
    }
    (header, rows)
}

/// The index of column `name` of a trace's header.
pub fn column(header: &[String], name: &str) -> usize {
    header.iter().position(|h| h == name).unwrap()
}

/// Per joint i = 1, 2, … while column `name(i)` exists: its peak |value|
/// and its largest change from one row to the next.
pub fn peaks(
    header: &[String],
    rows: &[Vec<f64>],
    name: impl Fn(usize) -> String,
) -> Vec<(f64, f64)> {
    let joints = (1..).take_while(|i| header.contains(&name(*i))).count();
    (1..=joints)
        .map(|i| {
            let c = column(header, &name(i));
            let peak = rows.iter().map(|r| r[c].abs()).fold(0.0, f64::max);
            let change = rows
                .windows(2)
                .map(|w| (w[1][c] - w[0][c]).abs())
                .fold(0.0, f64::max);
            (peak, change)
        })
        .collect()
}

/// The rates of the joints (`qd{i}_rad_s`): peak per joint.
pub fn rate_peaks(header: &[String], rows: &[Vec<f64>]) -> Vec<f64> {
    peaks(header, rows, |i| format!("qd{i}_rad_s"))
        .iter()
        .map(|p| p.0)
        .collect()
}
