//! The recorder as a user meets it: `pointwise launch --record` and
//! `pointwise record`, read back with the mcap crate's reader.

mod common;

use common::*;
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

/// Lockstep, no real-time privileges, 0.3 s of the paper's scenario (300 steps).
const SHORT: &str =
    "[realtime]\nfifo_priority = 0\nlock_memory = false\n[timing]\nduration_s = 0.3\n";

fn trace_rows(dir: &std::path::Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(dir.join("trace.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

struct Recording {
    bytes: Vec<u8>,
}

impl Recording {
    fn read(path: &std::path::Path) -> Self {
        Self {
            bytes: std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
        }
    }

    fn summary(&self) -> mcap::Summary {
        mcap::Summary::read(&self.bytes)
            .expect("a readable summary")
            .expect("the file was finished")
    }

    /// (topic, log_time, publish_time, JSON) of every message, in file order
    /// (`null` for the protobuf-encoded `foxglove.*` channels).
    fn messages(&self) -> Vec<(String, u64, u64, serde_json::Value)> {
        mcap::MessageStream::new(&self.bytes)
            .unwrap()
            .map(|m| {
                let m = m.unwrap();
                let v = if m.channel.message_encoding == "json" {
                    serde_json::from_slice(&m.data).unwrap()
                } else {
                    serde_json::Value::Null
                };
                (m.channel.topic.clone(), m.log_time, m.publish_time, v)
            })
            .collect()
    }

    fn metadata(&self, name: &str) -> BTreeMap<String, String> {
        let summary = self.summary();
        let index = summary
            .metadata_indexes
            .iter()
            .find(|m| m.name == name)
            .unwrap_or_else(|| panic!("no metadata record {name}"));
        mcap::read::metadata(&self.bytes, index).unwrap().metadata
    }
}

/// Starts `pointwise record FLAGS --config CFG --out PATH` and waits until it
/// has subscribed to every topic (its ready file appears).
fn start_recorder(env: &TestEnv, cfg: &Path, path: &Path, flags: &[&str]) -> Daemon {
    let ready = env.path("ready");
    let _ = std::fs::remove_file(&ready);
    let recorder = Daemon::spawn(
        "record",
        Command::new(pointwise_bin())
            .arg("record")
            .args(flags)
            .arg("--config")
            .arg(cfg)
            .arg("--out")
            .arg(path)
            .arg("--ready-file")
            .arg(&ready),
    );
    wait_for_file(&ready, Duration::from_secs(10));
    recorder
}

#[test]
fn launch_records_every_message_with_schemas_and_the_exact_torques() {
    let _turn = take_turn();
    let env = TestEnv::new("record-launch");
    let cfg = env.config("short.toml", "lockstep", SHORT);
    let (mcap_path, run) = (env.path("run.mcap"), env.path("run"));
    let out = Command::new(pointwise_bin())
        .args(["launch", "--config"])
        .arg(&cfg)
        .arg("--record")
        .arg(&mcap_path)
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap();
    assert_success("launch --record", &out);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("record: recorded") && stderr.contains("dropped 0"),
        "{stderr}"
    );

    let rows = trace_rows(&run);
    assert_eq!(rows.len(), 301, "k = 0..=300");
    let rec = Recording::read(&mcap_path);
    let summary = rec.summary();

    // Channels and schemas.
    let mut channels: Vec<(String, String, String, String)> = summary
        .channels
        .values()
        .map(|c| {
            let s = c.schema.as_ref().expect("every channel has a schema");
            (
                c.topic.clone(),
                c.message_encoding.clone(),
                s.name.clone(),
                s.encoding.clone(),
            )
        })
        .collect();
    channels.sort();
    let expect = |topic: &str, schema: &str| {
        let (message, schema_encoding) = if schema.starts_with("pointwise.") {
            ("json", "jsonschema")
        } else {
            ("protobuf", "protobuf")
        };
        (
            format!("/pointwise/scara/{topic}"),
            message.to_string(),
            schema.to_string(),
            schema_encoding.to_string(),
        )
    };
    // The log channel carries lines only when a bit set changes.
    channels.retain(|c| !c.0.ends_with("/log"));
    assert_eq!(
        channels,
        vec![
            expect("joint_state", "pointwise.JointState"),
            expect("scene", "foxglove.SceneUpdate"),
            expect("telemetry", "pointwise.Telemetry"),
            expect("tip/actual", "foxglove.PoseInFrame"),
            expect("tip/desired", "foxglove.PoseInFrame"),
            expect("torque_cmd", "pointwise.TorqueCommand"),
            expect("transforms", "foxglove.FrameTransforms"),
        ]
    );
    for s in summary
        .schemas
        .values()
        .filter(|s| s.encoding == "jsonschema")
    {
        let schema: serde_json::Value = serde_json::from_slice(&s.data).unwrap();
        assert_eq!(schema["type"], "object", "{}", s.name);
        let properties = schema["properties"].as_object().unwrap();
        assert_eq!(
            schema["required"].as_array().unwrap().len(),
            properties.len(),
            "{}: every field required",
            s.name
        );
    }

    // Counts: one state, one command and one telemetry record per step.
    let msgs = rec.messages();
    let count = |suffix: &str| msgs.iter().filter(|m| m.0.ends_with(suffix)).count();
    assert_eq!(count("/torque_cmd"), rows.len());
    assert_eq!(count("/telemetry"), rows.len());
    assert_eq!(count("/tip/actual"), rows.len());
    assert!(count("/joint_state") >= rows.len());
    let stats = summary.stats.as_ref().unwrap();
    assert_eq!(stats.message_count as usize, msgs.len());
    let meta = rec.metadata("pointwise.recorder");
    assert_eq!(meta["dropped"], "0", "{meta:?}");
    assert_eq!(meta["torque_cmd.received"], rows.len().to_string());
    assert_eq!(meta["stop_reason"], "signal");
    let run_meta = rec.metadata("pointwise.run");
    assert_eq!(run_meta["robot"], "scara");
    assert_eq!(run_meta["ipc_prefix"], env.prefix);

    // Every torque equals what the controller sent (the trace of the same run
    // holds it in shortest round-trip form), and the times are right: log
    // and publish time are Unix-epoch ns, in lockstep the run's start plus
    // simulated time.
    let first_log_time = msgs.iter().map(|m| m.1).min().unwrap();
    assert!(first_log_time > 1_577_836_800_000_000_000, "Unix epoch");
    let mut k = 0;
    for (topic, log_time, publish_time, v) in &msgs {
        if topic.ends_with("/torque_cmd") {
            let state = v["state_sequence"].as_u64().unwrap() as usize;
            assert_eq!(state, k, "commands answer states 0, 1, 2, ...");
            let row = &rows[state];
            for j in 0..2 {
                let tau = v["tau_nm"][j].as_f64().unwrap();
                assert_eq!(
                    tau.to_bits(),
                    row[11 + j].to_bits(),
                    "step {state} joint {j}: {tau} vs {}",
                    row[11 + j]
                );
            }
            assert_eq!(publish_time, log_time);
            assert!(
                v["publish_time_ns"].as_u64().unwrap() > 0,
                "monotonic stamp kept"
            );
            k += 1;
        }
        if topic.ends_with("/telemetry") {
            let seq = v["sequence"].as_u64().unwrap() as usize;
            let row = &rows[seq - 1];
            assert_eq!(v["time_s"].as_f64().unwrap(), row[0]);
            assert_eq!(v["actual_tip_m"]["x"].as_f64().unwrap(), row[3]);
            assert_eq!(v["actual_tip_m"]["y"].as_f64().unwrap(), row[4]);
            assert_eq!(publish_time, log_time);
            let since_start = (log_time - first_log_time) as f64 * 1e-9;
            assert!(
                (since_start - row[0]).abs() < 1e-6,
                "{since_start} vs t = {}",
                row[0]
            );
        }
    }
    assert_eq!(k, rows.len());
}

#[test]
fn record_alone_finishes_its_file_on_sigterm_and_at_its_duration() {
    let _turn = take_turn();
    let env = TestEnv::new("record-alone");
    let cfg = env.config("c.toml", "lockstep", SHORT);
    // --duration: no daemons, an empty but complete file.
    let path = env.path("empty.mcap");
    let out = Command::new(pointwise_bin())
        .args(["record", "--duration", "0.3", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&path)
        .output()
        .unwrap();
    assert_success("record --duration", &out);
    let rec = Recording::read(&path);
    // The SDK's writer puts a channel and its schema into the file with the
    // channel's first message: a file without messages lists none.
    assert!(rec.summary().channels.is_empty());
    assert_eq!(
        rec.metadata("pointwise.recorder")["stop_reason"],
        "duration"
    );
    assert!(rec.messages().is_empty());

    // SIGTERM while a lockstep plant and controller run against it.
    let path = env.path("term.mcap");
    let recorder = start_recorder(&env, &cfg, &path, &[]);
    let controller = Daemon::spawn(
        "controller",
        Command::new(pointwise_bin())
            .args(["controller", "--config"])
            .arg(&cfg),
    );
    let plant = Command::new(plant_bin())
        .arg("--config")
        .arg(&cfg)
        .output()
        .unwrap();
    assert_success("plant-sim", &plant);
    assert_success("controller", &controller.wait(Duration::from_secs(10)));
    std::thread::sleep(Duration::from_millis(100));
    recorder.signal(libc::SIGTERM);
    let out = recorder.wait(Duration::from_secs(10));
    assert_success("record", &out);
    let rec = Recording::read(&path);
    let meta = rec.metadata("pointwise.recorder");
    assert_eq!(meta["stop_reason"], "signal");
    assert_eq!(meta["telemetry.received"], "301", "{meta:?}");
    assert_eq!(meta["dropped"], "0", "{meta:?}");
}

#[test]
fn a_stuck_recorder_never_blocks_the_loop_and_counts_what_it_dropped() {
    let _turn = take_turn();
    let env = TestEnv::new("record-stuck");
    let cfg = env.config("c.toml", "lockstep", SHORT);
    let path = env.path("stuck.mcap");
    let recorder = start_recorder(&env, &cfg, &path, &["--from-start", "--buffer", "16"]);
    let controller_report = env.path("controller.json");
    let controller = Daemon::spawn(
        "controller",
        Command::new(pointwise_bin())
            .args(["controller", "--config"])
            .arg(&cfg)
            .arg("--report")
            .arg(&controller_report),
    );
    // Let the recorder connect to the controller's publishers (it polls every
    // millisecond), then freeze it for the whole run: its 16-message buffers
    // overflow at once.
    std::thread::sleep(Duration::from_millis(500));
    recorder.signal(libc::SIGSTOP);
    let plant_report = env.path("plant.json");
    let plant = Command::new(plant_bin())
        .arg("--config")
        .arg(&cfg)
        .arg("--report")
        .arg(&plant_report)
        .output()
        .unwrap();
    let controller = controller.wait(Duration::from_secs(10));
    recorder.signal(libc::SIGCONT);
    assert_success("plant-sim beside a stopped recorder", &plant);
    assert_success("controller beside a stopped recorder", &controller);
    // The loop did not notice: every cycle, every command in time.
    let c = read_json(&controller_report);
    assert_eq!(c["cycles"], 301, "{c}");
    let p = read_json(&plant_report);
    assert_eq!(p["late_commands"], 0, "{p}");

    std::thread::sleep(Duration::from_millis(100));
    recorder.signal(libc::SIGINT);
    let out = recorder.wait(Duration::from_secs(10));
    assert_success("record", &out);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("recorder fell behind"), "{stderr}");

    // What the buffer held is recorded; everything else is counted as dropped.
    let rec = Recording::read(&path);
    let meta = rec.metadata("pointwise.recorder");
    let n = |k: &str| meta[k].parse::<u64>().unwrap();
    for topic in ["torque_cmd", "telemetry"] {
        let received = n(&format!("{topic}.received"));
        assert!((1..=16).contains(&received), "{topic}: {meta:?}");
        assert_eq!(
            n(&format!("{topic}.last_sequence")),
            301,
            "{topic}: {meta:?}"
        );
        assert_eq!(
            received + n(&format!("{topic}.dropped")),
            301,
            "{topic}: every command is recorded or counted: {meta:?}"
        );
    }
    let torques = rec
        .messages()
        .iter()
        .filter(|m| m.0.ends_with("/torque_cmd"))
        .count() as u64;
    assert_eq!(torques, n("torque_cmd.received"));
}

#[test]
fn after_sigkill_the_file_holds_everything_up_to_the_last_flush() {
    let _turn = take_turn();
    let env = TestEnv::new("record-kill");
    let cfg = env.config("c.toml", "lockstep", SHORT);
    let path = env.path("killed.mcap");
    let recorder = start_recorder(&env, &cfg, &path, &["--flush-ms", "50"]);
    let run = env.path("run");
    let out = Command::new(pointwise_bin())
        .args(["launch", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap();
    assert_success("launch", &out);
    // Several flush intervals after the run's last message, no chance to finish.
    std::thread::sleep(Duration::from_millis(400));
    recorder.signal(libc::SIGKILL);
    let _ = recorder.wait(Duration::from_secs(10));

    let rec = Recording::read(&path);
    assert!(
        matches!(mcap::Summary::read(&rec.bytes), Ok(None)),
        "a killed recorder's file ends with a footer but has no summary"
    );
    let mut torques = 0;
    for m in mcap::MessageStream::new(&rec.bytes).unwrap() {
        match m {
            Ok(m) if m.channel.topic.ends_with("/torque_cmd") => torques += 1,
            Ok(_) => {}
            Err(e) => panic!("the file up to the last flush is complete MCAP: {e}"),
        }
    }
    assert_eq!(
        torques,
        trace_rows(&run).len(),
        "every flushed command is there"
    );
}

/// Reads a killed recorder's file with the Python `mcap` package (PyPI), a
/// reader this project did not write, both ways: its non-indexed stream reader
/// and `make_reader(f).iter_messages()` (indexed; it falls back to a linear
/// scan when the file has no summary). Either raising fails the script.
const PYTHON_READER: &str = r#"
import json, sys
from mcap.reader import make_reader
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader

topics, stream, torques, last_log_time = {}, 0, [], 0
with open(sys.argv[1], "rb") as f:
    for r in StreamReader(f).records:
        if isinstance(r, Channel):
            topics[r.id] = r.topic
        elif isinstance(r, Message):
            stream += 1
            last_log_time = max(last_log_time, r.log_time)
            if topics[r.channel_id].endswith("/torque_cmd"):
                torques.append(json.loads(r.data)["sequence"])
with open(sys.argv[1], "rb") as f:
    indexed = sum(1 for _ in make_reader(f).iter_messages())
print(json.dumps({"stream": stream, "indexed": indexed, "torques": torques,
                  "last_log_time": last_log_time}))
"#;

/// Unix time now (ns), the clock of the recording's log times.
fn unix_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

#[test]
fn a_standard_python_reader_reads_a_recording_killed_mid_run_up_to_its_last_flush() {
    let python = Command::new("python3").args(["-c", "import mcap"]).output();
    if !python.is_ok_and(|o| o.status.success()) {
        eprintln!(
            "skipped: python3 cannot `import mcap` (install it with `python3 -m pip install mcap`)"
        );
        return;
    }
    let _turn = take_turn();
    let env = TestEnv::new("record-kill-python");
    let cfg = env.config(
        "c.toml",
        "realtime",
        "[realtime]\nfifo_priority = 0\nlock_memory = false\n[timing]\nduration_s = 2.0\n",
    );
    let path = env.path("killed.mcap");
    let flush_ms = 100;
    let recorder = start_recorder(&env, &cfg, &path, &["--flush-ms", &flush_ms.to_string()]);
    let launch = Daemon::spawn(
        "launch",
        Command::new(pointwise_bin())
            .args(["launch", "--config"])
            .arg(&cfg),
    );
    // About half-way through the 2 s run (1983 steps at 1 kHz).
    std::thread::sleep(Duration::from_millis(1200));
    let killed_at = unix_ns();
    recorder.signal(libc::SIGKILL);
    let _ = recorder.wait(Duration::from_secs(10));
    assert_success("launch", &launch.wait(Duration::from_secs(20)));

    // The Rust reading: every message, no error.
    let rec = Recording::read(&path);
    let msgs = rec.messages();
    let rust_torques: Vec<u64> = msgs
        .iter()
        .filter(|m| m.0.ends_with("/torque_cmd"))
        .map(|m| m.3["sequence"].as_u64().unwrap())
        .collect();

    let out = Command::new("python3")
        .args(["-c", PYTHON_READER])
        .arg(&path)
        .output()
        .unwrap();
    assert_success("the Python mcap reader", &out);
    let py: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let (stream, indexed) = (
        py["stream"].as_u64().unwrap(),
        py["indexed"].as_u64().unwrap(),
    );
    let py_torques: Vec<u64> = py["torques"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    eprintln!(
        "killed recorder: Python read {stream} messages (stream) and {indexed} (make_reader), {} torque commands; Rust read {} messages, {} torque commands",
        py_torques.len(),
        msgs.len(),
        rust_torques.len()
    );
    assert_eq!(stream as usize, msgs.len(), "Python and Rust read the same");
    assert_eq!(indexed, stream, "the indexed reader reads them too");
    assert_eq!(py_torques, rust_torques);

    // Plausible: the controller's commands 1, 2, 3, ... without a gap, the
    // run was killed in its middle, and the last flush was at most one flush
    // interval (plus a poll and scheduling slack) before the kill.
    assert!(
        py_torques
            .iter()
            .enumerate()
            .all(|(k, &s)| s == k as u64 + 1),
        "commands 1, 2, 3, ... without a gap: {py_torques:?}"
    );
    assert!(
        (500..1900).contains(&py_torques.len()),
        "killed mid-run: {} commands",
        py_torques.len()
    );
    let last = py["last_log_time"].as_u64().unwrap();
    let behind_ms = killed_at.saturating_sub(last) as f64 * 1e-6;
    assert!(
        behind_ms < f64::from(flush_ms) + 60.0,
        "the file ends {behind_ms:.1} ms before the kill: more than one flush interval is missing"
    );
}

#[test]
fn record_refuses_bad_arguments_in_one_line() {
    let _turn = take_turn();
    let env = TestEnv::new("record-bad");
    // Usage errors: one line, exit 2 (as docs/src/reference/exit-codes.md
    // promises), never a panic.
    for args in [
        vec!["record", "--duration=-1", "--out"],
        vec!["record", "--duration", "1e300", "--out"],
        vec!["record", "--duration", "1e20", "--out"],
        vec!["record", "--duration", "nan", "--out"],
        vec!["record", "--flush-ms", "0", "--out"],
        vec!["record", "--buffer", "5000", "--out"],
        vec!["record", "--buffer", "0", "--out"],
    ] {
        let out = Command::new(pointwise_bin())
            .args(&args)
            .arg(env.path("x.mcap"))
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(
            err.starts_with("error: ") && !err.contains("panicked"),
            "{err}"
        );
        assert!(
            err.contains(args[1].trim_start_matches("--").split('=').next().unwrap()),
            "{err}"
        );
        assert!(!env.path("x.mcap").exists(), "{args:?} started recording");
    }
    // A missing directory is made; a path under a regular file cannot be.
    let cfg = env.config("c.toml", "lockstep", "");
    let unwritable = cfg.join("x.mcap");
    let out = Command::new(pointwise_bin())
        .args(["record", "--duration", "0.1", "--out"])
        .arg(&unwritable)
        .arg("--config")
        .arg(&cfg)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains(&format!("cannot write {}", unwritable.display())),
        "{err}"
    );
    let nested = env.path("new/dir/x.mcap");
    let out = Command::new(pointwise_bin())
        .args(["record", "--duration", "0.1", "--out"])
        .arg(&nested)
        .arg("--config")
        .arg(&cfg)
        .output()
        .unwrap();
    assert_success("record into a new directory", &out);
    assert!(nested.is_file());
}
