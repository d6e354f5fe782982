//! `pointwise-bridge bench`: what the bridge costs, measured in one run on
//! the loopback interface with the real binaries.
//!
//! 1. **Added latency**: a telemetry record published on shared memory (by
//!    a controller's ports opened here), one at a time at 1 kHz, until it
//!    arrives over Zenoh from a bridge process: CLOCK_MONOTONIC at receipt
//!    minus the record's own publish stamp (p50, p99, max).
//! 2. **Throughput**: records published as fast as the publisher can, in
//!    bursts; delivered messages per second over Zenoh (first publish to
//!    last receipt) and how many were lost (overwritten on shared memory or
//!    dropped at the bridge's queue).
//! 3. **The controller's loop round trip with and without the bridge**:
//!    `pointwise launch` of the paper's scenario in real time, alternately
//!    without a bridge and with one forwarding every message to a Zenoh
//!    subscriber here; the medians of the runs' `loop_rtt_ns` p50 and p99
//!    and their ratios.

use crate::forward::STATUS_TYPE_NAME;
use crate::frame;
use crate::link::{self, LinkOptions};
use crate::remote::{Inbound, Received};
use hdrhistogram::Histogram;
use pointwise_driver::ipc::{monotonic_ns, ControllerPorts, ServiceNames, Telemetry, JOINTS};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// `bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Records of the latency phase (one at a time, 1 kHz).
    #[arg(long, value_name = "N", default_value_t = 2000,
          value_parser = clap::value_parser!(u64).range(10..=1_000_000))]
    pub latency_messages: u64,
    /// Records of the throughput phase.
    #[arg(long, value_name = "N", default_value_t = 200_000,
          value_parser = clap::value_parser!(u64).range(1000..=100_000_000))]
    pub throughput_messages: u64,
    /// Real-time runs of the paper's scenario per side (with and without the bridge; ~2 s each).
    #[arg(long, value_name = "N", default_value_t = 3,
          value_parser = clap::value_parser!(u32).range(0..=100))]
    pub runs: u32,
}

/// A bench failure (one line).
#[derive(Debug)]
pub struct BenchError(String);

impl std::fmt::Display for BenchError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "bench: {}", self.0)
    }
}

impl std::error::Error for BenchError {}

fn err(e: impl std::fmt::Display) -> BenchError {
    BenchError(e.to_string())
}

/// A free TCP port on 127.0.0.1 (bound, then released).
pub fn free_port() -> Result<u16, BenchError> {
    let l = std::net::TcpListener::bind("127.0.0.1:0").map_err(err)?;
    Ok(l.local_addr().map_err(err)?.port())
}

/// A bridge child process, stopped with SIGTERM on drop.
struct BridgeChild {
    child: Child,
    stderr: PathBuf,
}

impl BridgeChild {
    fn spawn(args: &[String], dir: &Path, tag: &str) -> Result<Self, BenchError> {
        let exe = std::env::current_exe().map_err(err)?;
        let ready = dir.join(format!("{tag}.ready"));
        let stderr = dir.join(format!("{tag}.stderr"));
        let child = Command::new(exe)
            .args(args)
            .arg("--ready-file")
            .arg(&ready)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&stderr).map_err(err)?)
            .spawn()
            .map_err(err)?;
        let mut me = Self { child, stderr };
        let start = Instant::now();
        while !ready.exists() {
            if let Ok(Some(status)) = me.child.try_wait() {
                return Err(BenchError(format!(
                    "the bridge exited ({status}): {}",
                    std::fs::read_to_string(&me.stderr)
                        .unwrap_or_default()
                        .trim()
                )));
            }
            if start.elapsed() > Duration::from_secs(20) {
                return Err(err("the bridge did not get ready within 20 s"));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        Ok(me)
    }

    /// SIGTERM, wait, and its last stderr line (its counts).
    fn stop(mut self) -> String {
        // SAFETY: signalling our own child by its pid.
        unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
        let _ = self.child.wait();
        std::fs::read_to_string(&self.stderr)
            .unwrap_or_default()
            .lines()
            .last()
            .unwrap_or_default()
            .to_owned()
    }
}

impl Drop for BridgeChild {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

fn session_to(port: u16) -> Result<zenoh::Session, BenchError> {
    let config = link::zenoh_config(&LinkOptions {
        zenoh_config: None,
        listen: Vec::new(),
        connect: vec![format!("tcp/127.0.0.1:{port}")],
    })
    .map_err(err)?;
    link::open(config).map_err(err)
}

/// Waits for the bridge's status sample: the route to this subscriber exists.
fn wait_for_route(inbound: &mut Inbound) -> Result<(), BenchError> {
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(10) {
        if let Some((_, _, Received::Status(_))) = inbound.recv(Duration::from_millis(100)) {
            return Ok(());
        }
    }
    Err(BenchError(format!(
        "no {STATUS_TYPE_NAME} sample within 10 s"
    )))
}

fn us(ns: u64) -> f64 {
    ns as f64 * 1e-3
}

fn latency_and_throughput(args: &BenchArgs, dir: &Path) -> Result<(), BenchError> {
    let pid = std::process::id();
    let prefix = format!("bench-bridge-{pid}/");
    let (robot, host) = ("bench", "bench-host");
    let port = free_port()?;
    let bridge = BridgeChild::spawn(
        &[
            "--robot".into(),
            robot.into(),
            "--prefix".into(),
            prefix.clone(),
            "--host".into(),
            host.into(),
            "--listen".into(),
            format!("tcp/127.0.0.1:{port}"),
        ],
        dir,
        "bridge-a",
    )?;
    let names = ServiceNames::new(&prefix, robot);
    let mut ports = ControllerPorts::open(&names, &format!("pointwise-bench-bridge-{pid}"), JOINTS)
        .map_err(err)?;
    let session = session_to(port)?;
    let mut inbound = Inbound::open(&session, &frame::key(host, robot, "*")).map_err(err)?;
    wait_for_route(&mut inbound)?;

    // 1. Added latency, one record at a time.
    let mut hist = Histogram::<u64>::new(3).map_err(err)?;
    let mut lost = 0u64;
    let mut sequence = 0u64;
    let mut next = Instant::now();
    for _ in 0..args.latency_messages {
        sequence += 1;
        let t = Telemetry {
            sequence,
            publish_time_ns: monotonic_ns(),
            ..Telemetry::default()
        };
        ports.publish_telemetry(&t).map_err(err)?;
        let deadline = Instant::now() + Duration::from_millis(200);
        let mut got = false;
        while let Some(left) = deadline.checked_duration_since(Instant::now()) {
            if let Some((_, _, Received::Telemetry(m))) = inbound.recv(left) {
                if m.sequence == sequence {
                    let _ = hist.record(monotonic_ns().saturating_sub(m.publish_time_ns));
                    got = true;
                    break;
                }
            }
        }
        if !got {
            lost += 1;
        }
        next += Duration::from_millis(1);
        if let Some(wait) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
    }
    println!(
        "latency  shared-memory publish -> Zenoh receipt over loopback, {} records at 1 kHz: p50 {:.1} us, p90 {:.1} us, p99 {:.1} us, max {:.1} us ({} lost)",
        hist.len(),
        us(hist.value_at_quantile(0.5)),
        us(hist.value_at_quantile(0.9)),
        us(hist.value_at_quantile(0.99)),
        us(hist.max()),
        lost
    );

    // 2. Throughput: bursts as fast as the publisher goes, receipts drained in between.
    const BURST: u64 = 256;
    let first = sequence + 1;
    let last = sequence + args.throughput_messages;
    let mut received = 0u64;
    let mut last_receipt = Instant::now();
    let start = Instant::now();
    let mut drain = |inbound: &mut Inbound, wait: Duration| -> bool {
        match inbound.recv(wait) {
            Some((_, _, Received::Telemetry(m))) if (first..=last).contains(&m.sequence) => {
                received += 1;
                last_receipt = Instant::now();
                true
            }
            Some(_) => true,
            None => false,
        }
    };
    while sequence < last {
        for _ in 0..BURST.min(last - sequence) {
            sequence += 1;
            let t = Telemetry {
                sequence,
                publish_time_ns: monotonic_ns(),
                ..Telemetry::default()
            };
            ports.publish_telemetry(&t).map_err(err)?;
        }
        while drain(&mut inbound, Duration::ZERO) {}
    }
    let offered_s = start.elapsed().as_secs_f64();
    while drain(&mut inbound, Duration::from_millis(500)) {}
    let span = last_receipt.duration_since(start).as_secs_f64();
    let n = args.throughput_messages;
    println!(
        "throughput  {} records of {} bytes offered in {:.3} s ({:.0}/s): {} delivered over Zenoh in {:.3} s = {:.0} messages/s ({:.2} us each), {} lost",
        n,
        std::mem::size_of::<Telemetry>(),
        offered_s,
        n as f64 / offered_s,
        received,
        span,
        received as f64 / span,
        1e6 * span / received.max(1) as f64,
        n - received.min(n)
    );
    drop(inbound);
    let _ = zenoh::Wait::wait(session.close());
    drop(ports);
    println!("  {}", bridge.stop());
    Ok(())
}

/// `loop_rtt_ns` p50, p99 and overruns of one launch's summary.
fn launch(pointwise: &Path, cfg: &Path, out: &Path) -> Result<(f64, f64, u64), BenchError> {
    let output = Command::new(pointwise)
        .args(["launch", "--config"])
        .arg(cfg)
        .arg("--out")
        .arg(out)
        .stdin(Stdio::null())
        .output()
        .map_err(err)?;
    if !output.status.success() {
        return Err(BenchError(format!(
            "pointwise launch failed: {}",
            String::from_utf8_lossy(&output.stderr).trim()
        )));
    }
    let text = std::fs::read_to_string(out.join("summary.json")).map_err(err)?;
    let s: serde_json::Value = serde_json::from_str(&text).map_err(err)?;
    let rtt = &s["loop_rtt_ns"];
    match (
        rtt["p50"].as_f64(),
        rtt["p99"].as_f64(),
        s["overruns"].as_u64(),
    ) {
        (Some(p50), Some(p99), Some(o)) => Ok((p50, p99, o)),
        _ => Err(err("summary.json has no loop_rtt_ns p50/p99 or overruns")),
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn loop_round_trip(args: &BenchArgs, dir: &Path) -> Result<(), BenchError> {
    let exe = std::env::current_exe().map_err(err)?;
    let pointwise = exe.with_file_name("pointwise");
    if !pointwise.is_file() || !exe.with_file_name("plant-sim").is_file() {
        return Err(BenchError(format!(
            "{} and plant-sim must be built beside this binary (cargo build --release --workspace)",
            pointwise.display()
        )));
    }
    let pid = std::process::id();
    let mut sides: [Vec<(f64, f64, u64)>; 2] = Default::default();
    let mut forwarded = 0u64;
    for run in 0..args.runs {
        for (side, with_bridge) in [(0, false), (1, true)] {
            let prefix = format!("bench-loop-{pid}-{run}-{side}/");
            let cfg = dir.join(format!("loop-{run}-{side}.toml"));
            std::fs::write(
                &cfg,
                format!("[ipc]\nprefix = \"{prefix}\"\nclock = \"realtime\"\n"),
            )
            .map_err(err)?;
            let out = dir.join(format!("loop-{run}-{side}"));
            let result = if with_bridge {
                let port = free_port()?;
                let bridge = BridgeChild::spawn(
                    &[
                        "--config".into(),
                        cfg.display().to_string(),
                        "--host".into(),
                        "bench-loop".into(),
                        "--listen".into(),
                        format!("tcp/127.0.0.1:{port}"),
                    ],
                    dir,
                    &format!("bridge-loop-{run}"),
                )?;
                let session = session_to(port)?;
                let mut inbound =
                    Inbound::open(&session, &frame::key("bench-loop", "*", "*")).map_err(err)?;
                wait_for_route(&mut inbound)?;
                let stop = Arc::new(AtomicBool::new(false));
                let count = Arc::new(AtomicU64::new(0));
                let (s, c) = (stop.clone(), count.clone());
                let receiver = std::thread::spawn(move || {
                    while !s.load(Ordering::Relaxed) {
                        if inbound.recv(Duration::from_millis(50)).is_some() {
                            c.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                });
                let r = launch(&pointwise, &cfg, &out);
                std::thread::sleep(Duration::from_millis(200));
                stop.store(true, Ordering::Relaxed);
                let _ = receiver.join();
                forwarded += count.load(Ordering::Relaxed);
                let _ = zenoh::Wait::wait(session.close());
                bridge.stop();
                r
            } else {
                launch(&pointwise, &cfg, &out)
            }?;
            println!(
                "  run {run} {}: loop_rtt p50 {:.1} us, p99 {:.1} us, overruns {}",
                if with_bridge {
                    "with bridge   "
                } else {
                    "without bridge"
                },
                result.0 * 1e-3,
                result.1 * 1e-3,
                result.2
            );
            sides[side].push(result);
        }
    }
    if args.runs == 0 {
        return Ok(());
    }
    let med = |side: usize, pick: fn(&(f64, f64, u64)) -> f64| {
        median(sides[side].iter().map(pick).collect())
    };
    let (p50_without, p50_with) = (med(0, |r| r.0), med(1, |r| r.0));
    let (p99_without, p99_with) = (med(0, |r| r.1), med(1, |r| r.1));
    println!(
        "loop round trip, median of {} real-time runs each: without bridge p50 {:.1} us p99 {:.1} us; with bridge p50 {:.1} us p99 {:.1} us; ratio with/without p50 {:.3}, p99 {:.3} ({} samples received over Zenoh during the runs with the bridge)",
        args.runs,
        p50_without * 1e-3,
        p99_without * 1e-3,
        p50_with * 1e-3,
        p99_with * 1e-3,
        p50_with / p50_without,
        p99_with / p99_without,
        forwarded
    );
    Ok(())
}

/// Runs the three measurements and prints their figures.
pub fn run(args: &BenchArgs) -> Result<(), BenchError> {
    let dir = std::env::temp_dir().join(format!("pointwise-bridge-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(err)?;
    let result = latency_and_throughput(args, &dir).and_then(|()| loop_round_trip(args, &dir));
    let _ = std::fs::remove_dir_all(&dir);
    result
}
