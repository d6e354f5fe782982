//! The `plant-sim` binary on its own, over real shared memory: without a
//! controller it holds the arm at its start and offers state 0 again and
//! again, it stops cleanly on SIGINT, and it refuses bad input in one line.
//!
//! Being an integration test of this package also makes `cargo test
//! --workspace` build the `plant-sim` binary itself, which the root package's
//! daemon tests start next to `pointwise`.

use pointwise_driver::ipc::{status, JointState, ServiceNames, StateObserver};
use pointwise_driver::RESEND_INTERVAL;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The paper scenario's start: at rest on (480, 130) mm.
const Q0: [f64; 2] = [-0.383_054_244_670_802_2, 1.582_046_564_113_100_5];

/// A scratch directory and a service prefix of one test, removed on drop.
struct Scratch {
    dir: PathBuf,
    prefix: String,
}

impl Scratch {
    fn new(name: &str) -> Self {
        let id = std::process::id();
        let dir = std::env::temp_dir().join(format!("plant-sim-test-{name}-{id}"));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Self {
            dir,
            prefix: format!("test-plant-sim-{name}-{id}/"),
        }
    }

    fn write(&self, file: &str, text: &str) -> PathBuf {
        let path = self.dir.join(file);
        std::fs::write(&path, text).unwrap();
        path
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// The child, killed if the test ends while it still runs.
struct Plant(Option<Child>);

impl Plant {
    fn spawn(config: &Path, report: &Path) -> Self {
        let child = Command::new(env!("CARGO_BIN_EXE_plant-sim"))
            .arg("--config")
            .arg(config)
            .arg("--report")
            .arg(report)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("cannot start plant-sim");
        Self(Some(child))
    }

    /// SIGINT, then the exit (at most `timeout`).
    fn interrupt(mut self, timeout: Duration) -> Output {
        let mut child = self.0.take().unwrap();
        // SAFETY: signalling our own child.
        unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
        let start = Instant::now();
        while child.try_wait().unwrap().is_none() {
            if start.elapsed() > timeout {
                let _ = child.kill();
                panic!("plant-sim ignored SIGINT for {timeout:?}");
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        child.wait_with_output().unwrap()
    }
}

impl Drop for Plant {
    fn drop(&mut self) {
        if let Some(c) = self.0.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn run_plant_sim(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_plant-sim"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn a_lone_plant_publishes_its_state_at_rest_and_stops_on_sigint() {
    let scratch = Scratch::new("lone");
    let config = scratch.write(
        "plant.toml",
        &format!(
            "[ipc]\nprefix = \"{}\"\nclock = \"realtime\"\n\
             [realtime]\nfifo_priority = 0\nlock_memory = false\n",
            scratch.prefix
        ),
    );
    let report = scratch.dir.join("plant.json");
    let names = ServiceNames::new(&scratch.prefix, "scara");
    let plant = Plant::spawn(&config, &report);

    // Subscribe once the plant has created its services, then listen 300 ms.
    let start = Instant::now();
    let mut observer = loop {
        match StateObserver::open(&names, "plant-sim-test-observer", 1024) {
            Ok(o) => break o,
            Err(e) => {
                assert!(start.elapsed() < Duration::from_secs(10), "{e}");
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    };
    let mut states: Vec<JointState> = Vec::new();
    let listen = Instant::now();
    while listen.elapsed() < Duration::from_millis(300) {
        observer
            .wait_drain(Duration::from_millis(20), |s| states.push(*s))
            .unwrap();
    }
    drop(observer);
    let out = plant.interrupt(Duration::from_secs(5));

    assert!(
        out.status.success(),
        "plant-sim failed after SIGINT: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Realtime contract: until a controller answers, the plant holds zero
    // torque, does not start its clock, and re-sends state 0 every
    // RESEND_INTERVAL (50 ms) for a controller that attaches late.
    let resend_ms = RESEND_INTERVAL.as_millis() as u64;
    assert!(
        states.len() >= 2,
        "state 0 was not re-sent within 300 ms: {} states",
        states.len()
    );
    for s in &states {
        s.check_layout().unwrap();
        assert_eq!(s.sequence, 0, "the clock started without a controller");
        assert_eq!(s.plant_time_ns, 0);
        assert_eq!(s.status_flags & status::FAULT_MASK, 0);
        assert_eq!(
            s.positions::<2>(),
            Q0,
            "the arm is not at the scenario's start"
        );
        assert_eq!(s.velocities::<2>(), [0.0, 0.0]);
    }
    for pair in states.windows(2) {
        let gap_ms = (pair[1].publish_time_ns - pair[0].publish_time_ns) / 1_000_000;
        assert!(
            gap_ms + 5 >= resend_ms,
            "re-sent after {gap_ms} ms, not every {resend_ms} ms"
        );
    }

    let text = std::fs::read_to_string(&report).expect("no report after SIGINT");
    let report: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(report["clock"].as_str(), Some("realtime"));
    assert_eq!(
        report["periods"].as_u64(),
        Some(0),
        "it integrated without a controller"
    );
    assert_eq!(
        report["states_published"].as_u64(),
        Some(1),
        "re-sends are not new states"
    );
    assert_eq!(report["out_of_bounds_commands"].as_u64(), Some(0));
}

#[test]
fn bad_input_gives_one_error_line_and_a_non_zero_exit() {
    let scratch = Scratch::new("bad");
    let bad_value = scratch.write("bad.toml", "[timing]\ncontrol_period_s = -0.001\n");
    let unknown_key = scratch.write("unknown.toml", "[plant]\nfrobnicate = 1\n");
    let not_toml = scratch.write("broken.toml", "[control\n");
    let missing = scratch.dir.join("missing.toml");
    let cases: [(&Path, &str); 4] = [
        (&bad_value, "control_period_s"),
        (&unknown_key, "frobnicate"),
        (&not_toml, "broken.toml"),
        (&missing, "missing.toml"),
    ];
    for (config, needle) in cases {
        let out = run_plant_sim(&["--config", config.to_str().unwrap()]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{}: {stderr}", config.display());
        let lines: Vec<&str> = stderr.lines().collect();
        assert_eq!(lines.len(), 1, "{}: {stderr}", config.display());
        assert!(
            lines[0].starts_with("plant-sim: error:") && lines[0].contains(needle),
            "{}: {stderr}",
            config.display()
        );
    }
    for args in [
        vec!["--no-such-flag"],
        vec!["--node-name", ""],
        vec!["--config"],
    ] {
        let out = run_plant_sim(&args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(
            out.status.code(),
            Some(2),
            "{args:?}: clap's usage error: {stderr}"
        );
        assert_eq!(stderr.lines().count(), 1, "{args:?}: {stderr}");
        assert!(
            stderr.starts_with("plant-sim: error:"),
            "{args:?}: {stderr}"
        );
    }
}
