//! `pointwise bench latency`: the loop's latency beside the transport's floor.

mod arm_laws;
mod measure;
mod stalls;

use super::{BenchEchoArgs, CliResult, LatencyArgs};
use measure::{Series, WakeStrategy};
use pointwise::config::{ArmConfig, ArmScenario, Config, Scenario, WaitMode};
use pointwise::daemon::ControllerReport;
use pointwise::ipc::ServiceNames;
use pointwise::output::{self, Staged, WriteError};
use pointwise::rt::{LatencyHistogram, Percentiles};
use serde::Serialize;
use stalls::StallReport;
use std::collections::BTreeMap;
use std::io::Write;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

/// Controller core; the bench process (the plant or the ping side) takes the other.
const CONTROLLER_CORE: usize = 1;
const PLANT_CORE: usize = 0;
const FIFO_PRIORITY: u8 = 80;

#[derive(Debug, Serialize)]
struct Ratios {
    loop_over_raw_p50: f64,
    loop_over_raw_p99: f64,
    /// The N = 7 loop against the raw event floor.
    loop_n7_over_raw_p50: f64,
    loop_n7_over_raw_p99: f64,
    /// The N = 7 loop against the N = 2 loop (event, same run).
    loop_n7_over_loop_p50: f64,
    loop_n7_over_loop_p99: f64,
}

#[derive(Debug, Serialize)]
struct Target {
    name: &'static str,
    limit_ns: f64,
    measured_ns: f64,
    met: bool,
}

/// `latency.json`; the names are stable.
#[derive(Debug, Serialize)]
struct LatencyReport {
    date: String,
    duration_s: f64,
    rate_hz: f64,
    sched_fifo: bool,
    wait_mode: &'static str,
    raw_rtt_ns: Percentiles,
    loop_rtt_ns: Percentiles,
    raw_rtt_busy_poll_ns: Percentiles,
    loop_rtt_busy_poll_ns: Percentiles,
    /// The full loop at N = 7 (the Panda), event and busy-poll.
    loop_rtt_n7_ns: Percentiles,
    loop_rtt_n7_busy_poll_ns: Percentiles,
    wakeup_lateness_ns: Percentiles,
    wakeup_lateness_variants_ns: BTreeMap<String, Percentiles>,
    period_error_ns: Percentiles,
    period_error_variants_ns: BTreeMap<String, Percentiles>,
    controller_wakeup_lateness_ns: Percentiles,
    /// The controller report's `compute_ns` (event loop: from taking the
    /// state to the end of the cycle, publishing included), at N = 2 and N = 7.
    controller_compute_ns: Percentiles,
    controller_compute_n7_ns: Percentiles,
    law_compute_ns: BTreeMap<String, Percentiles>,
    /// The N-joint laws' per-cycle compute at N = 2 and N = 7 (in-process).
    arm_law_compute: Vec<arm_laws::ArmLawCompute>,
    overruns: u64,
    stale_states: u64,
    lost_answers: u64,
    /// The N = 7 controller's overruns and stale states (event loop).
    overruns_n7: u64,
    stale_states_n7: u64,
    /// Answers lost in the two N = 7 phases.
    lost_answers_n7: u64,
    platform_stalls: StallReport,
    ratios: Ratios,
    targets: Vec<Target>,
}

fn spawn_echo(me: &std::path::Path, prefix: &str, mode: WaitMode) -> Result<Child, String> {
    Command::new(me)
        .args(["bench-echo", "--prefix", prefix, "--mode"])
        .arg(match mode {
            WaitMode::BusyPoll => "busy-poll",
            WaitMode::Event => "event",
        })
        .spawn()
        .map_err(|e| format!("cannot start the echo process: {e}"))
}

fn stop(child: &mut Child) {
    super::interrupt(child);
    let start = Instant::now();
    while child.try_wait().ok().flatten().is_none() {
        if start.elapsed() > Duration::from_secs(5) {
            let _ = child.kill();
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let _ = child.wait();
}

fn raw_floor(
    me: &std::path::Path,
    prefix: &str,
    mode: WaitMode,
    period_ns: u64,
    spin_ns: u64,
    count: u64,
) -> Result<Series, Box<dyn std::error::Error>> {
    let names = ServiceNames::new(prefix, "bench");
    // Children inherit the scheduler and affinity: spawn them before this
    // process takes its core at SCHED_FIFO, or a busy-polling parent starves them.
    let mut child = spawn_echo(me, prefix, mode)?;
    measure::pin_self(PLANT_CORE, FIFO_PRIORITY);
    let result = measure::ping(
        &names,
        mode,
        period_ns,
        spin_ns,
        count,
        &mut measure::NoPlant,
    );
    pointwise::rt::release_realtime();
    stop(&mut child);
    Ok(result?)
}

/// The full loop on the SCARA: `base` at `args.rate` for `args.duration`
/// against the real `pointwise controller`, this process the plant.
fn full_loop(
    me: &std::path::Path,
    base: &Config,
    prefix: &str,
    mode: WaitMode,
    args: &LatencyArgs,
    work: &std::path::Path,
) -> Result<(Series, ControllerReport), Box<dyn std::error::Error>> {
    let config = measure::loop_config(base, prefix, args.rate, args.duration, mode);
    let scenario =
        Scenario::new(config.clone()).map_err(pointwise::config::ConfigError::Invalid)?;
    let cfg_path = work.join("loop.toml");
    std::fs::write(&cfg_path, toml::to_string(&config)?)?;
    let run = LoopRun {
        config: &cfg_path,
        report: &work.join("controller.json"),
        names: ServiceNames::new(prefix, &config.robot.name),
        mode,
        period_ns: (scenario.control_period_s * 1e9).round() as u64,
        spin_ns: (config.realtime.spin_finish_s * 1e9).round() as u64,
        steps: scenario.steps,
    };
    run.drive(me, &mut measure::ArmLoop::scara(&scenario))
}

/// The Panda's scenario (`config/panda.toml`), built into the binary so the
/// bench runs from any directory.
const PANDA_SCENARIO: &str = include_str!("../../../config/panda.toml");

/// The full loop at N = 7: the Panda scenario of `config/panda.toml` at
/// `args.rate` for `args.duration` against the real `pointwise controller`
/// (its PD-optimal law on the tip circle), this process the plant
/// (`ArmPlant<7>`). The scenario and its URDF are written into `work`.
fn full_loop_n7(
    me: &std::path::Path,
    prefix: &str,
    mode: WaitMode,
    args: &LatencyArgs,
    work: &std::path::Path,
) -> Result<(Series, ControllerReport), Box<dyn std::error::Error>> {
    let mut base = ArmConfig::parse(PANDA_SCENARIO)
        .map_err(|e| format!("the built-in Panda scenario does not parse: {e}"))?;
    let urdf = "panda.urdf";
    std::fs::write(work.join(urdf), arm_laws::PANDA_URDF)?;
    base.robot.urdf = urdf.into();
    let config = measure::arm_loop_config(&base, prefix, args.rate, args.duration, mode);
    let scenario = ArmScenario::new(config.clone(), work)
        .map_err(|e| format!("the Panda loop scenario: {e}"))?;
    let cfg_path = work.join("loop-n7.toml");
    std::fs::write(&cfg_path, toml::to_string(&config)?)?;
    let run = LoopRun {
        config: &cfg_path,
        report: &work.join("controller-n7.json"),
        names: ServiceNames::new(prefix, &config.robot.name),
        mode,
        period_ns: (scenario.control_period_s * 1e9).round() as u64,
        spin_ns: (config.realtime.spin_finish_s * 1e9).round() as u64,
        steps: scenario.steps,
    };
    run.drive(me, &mut measure::ArmLoop::<7>::new(&scenario)?)
}

/// One full-loop phase: the controller's scenario file and report, the
/// services, and the pacing of this process's plant side.
struct LoopRun<'a> {
    /// The scenario file the controller reads.
    config: &'a std::path::Path,
    /// Where the controller writes its report.
    report: &'a std::path::Path,
    /// The loop's services.
    names: ServiceNames,
    /// How both sides wait.
    mode: WaitMode,
    /// Control period (ns).
    period_ns: u64,
    /// The last part of each period spun instead of slept (ns).
    spin_ns: u64,
    /// States published after the warm-up (count).
    steps: u64,
}

impl LoopRun<'_> {
    /// Spawns the real `pointwise controller` on the scenario file, plays
    /// `plant` against it from the plant core, and returns the round trips
    /// and the controller's report.
    fn drive<const N: usize>(
        &self,
        me: &std::path::Path,
        plant: &mut impl measure::LoopPlant<N>,
    ) -> Result<(Series, ControllerReport), Box<dyn std::error::Error>> {
        let _ = std::fs::remove_file(self.report);
        let mut child = Command::new(me)
            .args(["controller", "--config"])
            .arg(self.config)
            .arg("--report")
            .arg(self.report)
            .env("POINTWISE_LOG", "warn")
            .spawn()
            .map_err(|e| format!("cannot start the controller: {e}"))?;
        measure::pin_self(PLANT_CORE, FIFO_PRIORITY);
        let series = measure::ping(
            &self.names,
            self.mode,
            self.period_ns,
            self.spin_ns,
            self.steps,
            plant,
        );
        pointwise::rt::release_realtime();
        let start = Instant::now();
        while child.try_wait()?.is_none() && start.elapsed() < Duration::from_secs(3) {
            std::thread::sleep(Duration::from_millis(10));
        }
        stop(&mut child);
        let series = series?;
        // Without the report the overrun target cannot be judged: say so, never 0.
        let report: ControllerReport = pointwise::daemon::report::read_report(self.report)
            .map_err(|e| format!("the loop's controller left no usable report ({e})"))?;
        Ok((series, report))
    }
}

fn us(p: &Percentiles) -> String {
    format!(
        "{:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>9.1} {:>8}",
        p.p50 / 1e3,
        p.p90 / 1e3,
        p.p99 / 1e3,
        p.p999 / 1e3,
        p.max / 1e3,
        p.count
    )
}

/// Width of the buckets of the histogram CSVs (ns).
const BUCKET_NS: u64 = 1000;

/// One row of a histogram CSV.
#[derive(Serialize)]
struct BucketRow {
    /// Lower edge of the bucket (ns).
    bucket_ns: u64,
    /// Samples in the bucket.
    count: u64,
}

/// One row of `samples_loop_rtt.csv`.
#[derive(Serialize)]
struct RttRow {
    /// Round trip (ns).
    rtt_ns: i64,
}

/// Writes `rows` as CSV with a header from their field names.
fn write_csv<T: Serialize>(
    f: &mut impl std::io::Write,
    rows: impl IntoIterator<Item = T>,
) -> std::io::Result<()> {
    let mut w = csv::Writer::from_writer(f);
    for row in rows {
        w.serialize(row).map_err(pointwise::sim::csv_io_error)?;
    }
    w.flush()
}

/// Stages `path` as a histogram CSV (`bucket_ns,count`, 1 µs buckets, only
/// those that hold samples, up to the maximum) of `samples`, bucketed by an
/// HDR histogram.
fn stage_histogram(path: &std::path::Path, samples: &[i64]) -> Result<Staged, WriteError> {
    let buckets = LatencyHistogram::of(samples).buckets(BUCKET_NS);
    output::stage(path, |f| {
        write_csv(
            f,
            buckets
                .into_iter()
                .map(|(bucket_ns, count)| BucketRow { bucket_ns, count }),
        )
    })
}

/// The measured phases, each `--duration` long: four wake-up variants, the
/// stall probe, two raw floors, two SCARA loops and two N = 7 loops.
const PHASES: u32 = 11;

/// The N = 7 loop's targets, as the N = 2 loop's but with the N = 7 law's
/// compute added, each against its own raw floor (`raw` and `loop7` are
/// (event, busy-poll)):
/// * p50 <= raw p50 + 2 µs + law p50: the N = 2 target's 2 µs budget holds
///   the SCARA law (a microsecond or two at p50) and the controller's own
///   work; at N = 7 the law and its task linearisation alone take several
///   µs (`law7`, the N = 7 PD-optimal law timed in-process in the same run,
///   the law the Panda scenario runs), which a loop that adds nothing but
///   its compute to the floor spends on top of that budget;
/// * p99 <= 2 x raw p99 + law p99, with the N = 7 law's p99;
/// * zero controller overruns in the event loop.
fn n7_targets(
    raw: (&Percentiles, &Percentiles),
    loop7: (&Percentiles, &Percentiles),
    law7: &Percentiles,
    overruns_event: u64,
) -> Vec<Target> {
    let row = |name, limit_ns: f64, measured_ns: f64| Target {
        name,
        limit_ns,
        measured_ns,
        met: measured_ns <= limit_ns,
    };
    vec![
        row(
            "loop p50 <= raw p50 + 2 us + law p50 (event, N = 7)",
            raw.0.p50 + 2000.0 + law7.p50,
            loop7.0.p50,
        ),
        row(
            "loop p99 <= 2 x raw p99 + law p99 (event, N = 7)",
            2.0 * raw.0.p99 + law7.p99,
            loop7.0.p99,
        ),
        row(
            "loop p50 <= raw p50 + 2 us + law p50 (busy-poll, N = 7)",
            raw.1.p50 + 2000.0 + law7.p50,
            loop7.1.p50,
        ),
        row(
            "loop p99 <= 2 x raw p99 + law p99 (busy-poll, N = 7)",
            2.0 * raw.1.p99 + law7.p99,
            loop7.1.p99,
        ),
        Target {
            name: "zero deadline misses (controller overruns, event loop, N = 7)",
            limit_ns: 0.0,
            measured_ns: overruns_event as f64,
            met: overruns_event == 0,
        },
    ]
}

/// Runs every measurement and prints (and with `--out` writes) the report.
/// `pointwise bench latency`: every phase measured, then the figures
/// printed and, with `--out`, written.
pub fn latency(args: &LatencyArgs) -> CliResult {
    let base = match &args.config {
        Some(p) => Config::load(p)?,
        None => Config::default(),
    };
    // An unwritable --out is found before the minutes of measuring, not after.
    if let Some(dir) = &args.out {
        output::check_writable_dir(dir)?;
    }
    pointwise::daemon::install_signal_handlers();
    let m = measure_all(&base, args)?;
    let targets = targets(&m)?;
    print_figures(&m, &targets)?;
    if let Some(dir) = &args.out {
        write_outputs(dir, args, &m, targets)?;
    }
    Ok(())
}

/// Every figure of one bench run.
struct Measured {
    /// Each SCARA law's compute (in-process).
    law: Vec<(pointwise::law::LawKind, Percentiles)>,
    /// The N-joint laws at N = 2 and N = 7 (in-process).
    arm_law: Vec<arm_laws::ArmLawCompute>,
    /// Wake-up lateness per strategy (and SCHED_FIFO).
    variants: BTreeMap<String, Percentiles>,
    /// Period error per strategy.
    period_errors: BTreeMap<String, Percentiles>,
    /// Whether SCHED_FIFO was granted.
    fifo_granted: bool,
    /// What stalls a pinned SCHED_FIFO thread.
    stalls: StallReport,
    raw_busy: Series,
    raw_event: Series,
    loop_busy: Series,
    report_busy: ControllerReport,
    loop_event: Series,
    report_event: ControllerReport,
    loop7_busy: Series,
    report7_busy: ControllerReport,
    loop7_event: Series,
    report7_event: ControllerReport,
}

/// The phases, in order: law compute, wake-up lateness, stalls, the
/// transport's floor and the full loop at N = 2 and N = 7.
fn measure_all(base: &Config, args: &LatencyArgs) -> Result<Measured, Box<dyn std::error::Error>> {
    let me = std::env::current_exe()?;
    let prefix = format!("bench-{}/", std::process::id());
    let work = std::env::temp_dir().join(format!("pointwise-bench-{}", std::process::id()));
    std::fs::create_dir_all(&work)?;
    let period_ns = (1e9 / args.rate).round() as u64;
    let count = (args.duration * args.rate).round() as u64;
    let spin_ns = ((base.realtime.spin_finish_s * 1e9).round() as u64).min(period_ns / 2);
    errln!(
        "bench: {} s per phase at {} Hz, {PHASES} phases (about {:.0} s)",
        args.duration,
        args.rate,
        PHASES as f64 * args.duration + 2.0
    );

    // 1. Each law's compute time, in-process.
    let law = measure::law_compute(base, 5)?;
    // 1b. The N-joint laws at N = 2 (SCARA chain) and N = 7 (Panda).
    let arm_law = arm_laws::arm_law_compute(5)?;

    // 2. Wake-up lateness on the controller's core, four ways.
    let (variants, period_errors, fifo_granted) = wakeup_variants(period_ns, spin_ns, count);

    // 2b. What stalls a pinned SCHED_FIFO thread on this machine, and who takes the time.
    let probe_fifo = measure::pin_self(CONTROLLER_CORE, FIFO_PRIORITY).sched_fifo;
    let stalls = stalls::probe_stalls(CONTROLLER_CORE, probe_fifo, period_ns, count);
    pointwise::rt::release_realtime();

    // 3. Transport floor and 4. full loop, busy-poll then event, plant side on core 0.
    let raw = |name: &str, mode| {
        raw_floor(
            &me,
            &format!("{prefix}{name}/"),
            mode,
            period_ns,
            spin_ns,
            count,
        )
    };
    let raw_busy = raw("raw-busy", WaitMode::BusyPoll)?;
    let raw_event = raw("raw-event", WaitMode::Event)?;
    let full =
        |name: &str, mode| full_loop(&me, base, &format!("{prefix}{name}/"), mode, args, &work);
    let (loop_busy, report_busy) = full("loop-busy", WaitMode::BusyPoll)?;
    let (loop_event, report_event) = full("loop-event", WaitMode::Event)?;
    // 5. The full loop at N = 7 (the Panda), busy-poll then event.
    let full7 =
        |name: &str, mode| full_loop_n7(&me, &format!("{prefix}{name}/"), mode, args, &work);
    let (loop7_busy, report7_busy) = full7("loop7-busy", WaitMode::BusyPoll)?;
    let (loop7_event, report7_event) = full7("loop7-event", WaitMode::Event)?;
    let _ = std::fs::remove_dir_all(&work);
    Ok(Measured {
        law,
        arm_law,
        variants,
        period_errors,
        fifo_granted,
        stalls,
        raw_busy,
        raw_event,
        loop_busy,
        report_busy,
        loop_event,
        report_event,
        loop7_busy,
        report7_busy,
        loop7_event,
        report7_event,
    })
}

/// Wake-up lateness and period error on the controller's core for both
/// wake strategies, without and with SCHED_FIFO; and whether FIFO was granted.
fn wakeup_variants(
    period_ns: u64,
    spin_ns: u64,
    count: u64,
) -> (
    BTreeMap<String, Percentiles>,
    BTreeMap<String, Percentiles>,
    bool,
) {
    let _grant = measure::pin_self(CONTROLLER_CORE, 0);
    let mut variants = BTreeMap::new();
    let mut period_errors = BTreeMap::new();
    let mut fifo_granted = false;
    for fifo in [false, true] {
        if fifo {
            fifo_granted = measure::pin_self(CONTROLLER_CORE, FIFO_PRIORITY).sched_fifo;
        }
        for strategy in [WakeStrategy::SleepOnly, WakeStrategy::SleepThenSpin] {
            let w = measure::wakeup_lateness(period_ns, spin_ns, count, strategy);
            let name = format!(
                "{}{}",
                match strategy {
                    WakeStrategy::SleepOnly => "sleep-only",
                    WakeStrategy::SleepThenSpin => "sleep-then-spin",
                },
                if fifo && fifo_granted {
                    "+fifo"
                } else if fifo {
                    "+fifo-refused"
                } else {
                    ""
                }
            );
            period_errors.insert(name.clone(), w.period_error);
            variants.insert(name, w.lateness);
        }
        pointwise::rt::release_realtime();
    }
    pointwise::rt::release_realtime();
    (variants, period_errors, fifo_granted)
}

/// The headline variant of a wake-up figure: sleep-then-spin under
/// SCHED_FIFO when granted.
fn headline(figures: &BTreeMap<String, Percentiles>) -> Percentiles {
    figures
        .get("sleep-then-spin+fifo")
        .or_else(|| {
            figures
                .iter()
                .find(|(k, _)| k.starts_with("sleep-then-spin"))
                .map(|(_, p)| p)
        })
        .copied()
        .unwrap_or_default()
}

/// The bench's targets, each with its limit and what was measured.
fn targets(m: &Measured) -> Result<Vec<Target>, String> {
    let pd_p99 = m
        .law
        .iter()
        .find(|(k, _)| k.name() == "pd-optimal")
        .map_or(0.0, |(_, p)| p.p99);
    let wake = headline(&m.variants);
    let (raw, lp) = (&m.raw_event.percentiles, &m.loop_event.percentiles);
    let (raw_busy, loop_busy) = (&m.raw_busy, &m.loop_busy);
    let report_event = &m.report_event;
    let (lp7, lp7_busy) = (&m.loop7_event.percentiles, &m.loop7_busy.percentiles);
    let law7 = m
        .arm_law
        .iter()
        .find(|f| f.joints == 7 && f.law == "pd-optimal")
        .map(|f| f.compute_ns)
        .ok_or("no N = 7 PD-optimal compute figure")?;
    let mut targets = vec![
        Target {
            name: "loop p50 <= raw p50 + 2 us (event)",
            limit_ns: raw.p50 + 2000.0,
            measured_ns: lp.p50,
            met: lp.p50 <= raw.p50 + 2000.0,
        },
        Target {
            name: "loop p99 <= 2 x raw p99 + law p99 (event)",
            limit_ns: 2.0 * raw.p99 + pd_p99,
            measured_ns: lp.p99,
            met: lp.p99 <= 2.0 * raw.p99 + pd_p99,
        },
        Target {
            name: "loop p50 <= raw p50 + 2 us (busy-poll)",
            limit_ns: raw_busy.percentiles.p50 + 2000.0,
            measured_ns: loop_busy.percentiles.p50,
            met: loop_busy.percentiles.p50 <= raw_busy.percentiles.p50 + 2000.0,
        },
        Target {
            name: "loop p99 <= 2 x raw p99 + law p99 (busy-poll)",
            limit_ns: 2.0 * raw_busy.percentiles.p99 + pd_p99,
            measured_ns: loop_busy.percentiles.p99,
            met: loop_busy.percentiles.p99 <= 2.0 * raw_busy.percentiles.p99 + pd_p99,
        },
        Target {
            name: "wake-up lateness p99 < 20 us (sleep-then-spin, SCHED_FIFO)",
            limit_ns: 20_000.0,
            measured_ns: wake.p99,
            met: wake.p99 < 20_000.0,
        },
        Target {
            name: "zero deadline misses (controller overruns, event loop)",
            limit_ns: 0.0,
            measured_ns: report_event.overruns as f64,
            met: report_event.overruns == 0,
        },
    ];
    targets.extend(n7_targets(
        (raw, &raw_busy.percentiles),
        (lp7, lp7_busy),
        &law7,
        m.report7_event.overruns,
    ));
    Ok(targets)
}

/// The figures and the targets, one line each, to stdout.
fn print_figures(m: &Measured, targets: &[Target]) -> Result<(), crate::cli::out::StdoutError> {
    let Measured {
        law,
        arm_law,
        variants,
        period_errors,
        fifo_granted,
        stalls,
        raw_busy,
        raw_event,
        loop_busy,
        report_busy,
        loop_event,
        report_event,
        loop7_busy,
        report7_busy,
        loop7_event,
        report7_event,
    } = m;
    let (raw, lp) = (&raw_event.percentiles, &loop_event.percentiles);
    let (lp7, lp7_busy) = (&loop7_event.percentiles, &loop7_busy.percentiles);
    outln!(
        "{:<40} {:>8} {:>8} {:>8} {:>8} {:>9} {:>8}",
        "figure (us)",
        "p50",
        "p90",
        "p99",
        "p99.9",
        "max",
        "count"
    )?;
    let line = |name: &str, p: &Percentiles| outln!("{name:<40} {}", us(p));
    line("raw rtt, busy-poll", &raw_busy.percentiles)?;
    line("loop rtt, busy-poll", &loop_busy.percentiles)?;
    line("raw rtt, event", &raw_event.percentiles)?;
    line("loop rtt, event", &loop_event.percentiles)?;
    line("loop rtt, busy-poll, N=7", lp7_busy)?;
    line("loop rtt, event, N=7", lp7)?;
    for (k, p) in variants {
        line(&format!("wake-up lateness, {k}"), p)?;
    }
    for (k, p) in period_errors {
        line(&format!("period error, {k}"), p)?;
    }
    line(
        "controller wake-up (event loop)",
        &report_event.wakeup_lateness_ns,
    )?;
    line("controller compute (event loop)", &report_event.compute_ns)?;
    line(
        "controller compute (event loop), N=7",
        &report7_event.compute_ns,
    )?;
    for (k, p) in law {
        line(&format!("law compute, {}", k.name()), p)?;
    }
    for f in arm_law {
        line(
            &format!("arm N={} {} {}", f.joints, f.task, f.law),
            &f.compute_ns,
        )?;
    }
    outln!(
        "ratio loop/raw: busy-poll p50 {:.2} p99 {:.2}; event p50 {:.2} p99 {:.2}",
        loop_busy.percentiles.p50 / raw_busy.percentiles.p50,
        loop_busy.percentiles.p99 / raw_busy.percentiles.p99,
        lp.p50 / raw.p50,
        lp.p99 / raw.p99
    )?;
    outln!(
        "ratio loop N=7/raw: busy-poll p50 {:.2} p99 {:.2}; event p50 {:.2} p99 {:.2}",
        lp7_busy.p50 / raw_busy.percentiles.p50,
        lp7_busy.p99 / raw_busy.percentiles.p99,
        lp7.p50 / raw.p50,
        lp7.p99 / raw.p99
    )?;
    outln!(
        "ratio loop N=7/loop N=2: busy-poll p50 {:.2} p99 {:.2}; event p50 {:.2} p99 {:.2}",
        lp7_busy.p50 / loop_busy.percentiles.p50,
        lp7_busy.p99 / loop_busy.percentiles.p99,
        lp7.p50 / lp.p50,
        lp7.p99 / lp.p99
    )?;
    outln!(
        "controller: overruns {} (busy-poll {}), stale states {} (busy-poll {}); lost answers {}; SCHED_FIFO {}",
        report_event.overruns,
        report_busy.overruns,
        report_event.stale_states,
        report_busy.stale_states,
        raw_busy.lost + raw_event.lost + loop_busy.lost + loop_event.lost,
        if *fifo_granted { "granted" } else { "refused" }
    )?;
    outln!(
        "controller N=7: overruns {} (busy-poll {}), stale states {} (busy-poll {}); lost answers {}",
        report7_event.overruns,
        report7_busy.overruns,
        report7_event.stale_states,
        report7_busy.stale_states,
        loop7_busy.lost + loop7_event.lost,
    )?;
    print_stalls(stalls)?;
    for t in targets {
        let (unit, scale) = if t.name.starts_with("zero") {
            ("", 1.0)
        } else {
            (" us", 1e3)
        };
        outln!(
            "target {}: {} (measured {:.1}{unit}, limit {:.1}{unit})",
            t.name,
            if t.met { "met" } else { "MISSED" },
            t.measured_ns / scale,
            t.limit_ns / scale
        )?;
    }
    Ok(())
}

/// `latency.json`, the histograms and the round-trip samples as CSV (all
/// staged before any is put in place), and the histogram figures, in `dir`.
fn write_outputs(
    dir: &std::path::Path,
    args: &LatencyArgs,
    m: &Measured,
    targets: Vec<Target>,
) -> CliResult {
    let (raw, lp) = (&m.raw_event.percentiles, &m.loop_event.percentiles);
    let (lp7, lp7_busy) = (&m.loop7_event.percentiles, &m.loop7_busy.percentiles);
    let (raw_busy, raw_event, loop_busy, loop_event) =
        (&m.raw_busy, &m.raw_event, &m.loop_busy, &m.loop_event);
    let (loop7_busy, loop7_event) = (&m.loop7_busy, &m.loop7_event);
    let (report_event, report7_event) = (&m.report_event, &m.report7_event);
    let report = LatencyReport {
        date: date_utc(),
        duration_s: args.duration,
        rate_hz: args.rate,
        sched_fifo: m.fifo_granted,
        wait_mode: "event",
        raw_rtt_ns: raw_event.percentiles,
        loop_rtt_ns: loop_event.percentiles,
        raw_rtt_busy_poll_ns: raw_busy.percentiles,
        loop_rtt_busy_poll_ns: loop_busy.percentiles,
        loop_rtt_n7_ns: *lp7,
        loop_rtt_n7_busy_poll_ns: *lp7_busy,
        wakeup_lateness_ns: headline(&m.variants),
        wakeup_lateness_variants_ns: m.variants.clone(),
        period_error_ns: headline(&m.period_errors),
        period_error_variants_ns: m.period_errors.clone(),
        controller_wakeup_lateness_ns: report_event.wakeup_lateness_ns,
        controller_compute_ns: report_event.compute_ns,
        controller_compute_n7_ns: report7_event.compute_ns,
        law_compute_ns: m
            .law
            .iter()
            .map(|(k, p)| (k.name().to_string(), *p))
            .collect(),
        arm_law_compute: m.arm_law.clone(),
        overruns: report_event.overruns,
        stale_states: report_event.stale_states,
        lost_answers: raw_busy.lost + raw_event.lost + loop_busy.lost + loop_event.lost,
        overruns_n7: report7_event.overruns,
        stale_states_n7: report7_event.stale_states,
        lost_answers_n7: loop7_busy.lost + loop7_event.lost,
        platform_stalls: m.stalls,
        ratios: Ratios {
            loop_over_raw_p50: lp.p50 / raw.p50,
            loop_over_raw_p99: lp.p99 / raw.p99,
            loop_n7_over_raw_p50: lp7.p50 / raw.p50,
            loop_n7_over_raw_p99: lp7.p99 / raw.p99,
            loop_n7_over_loop_p50: lp7.p50 / lp.p50,
            loop_n7_over_loop_p99: lp7.p99 / lp.p99,
        },
        targets,
    };
    // Every file is written in full before any is put in place: a full
    // disk leaves none of them half-new (see `pointwise::output`).
    let json = serde_json::to_string_pretty(&report)? + "\n";
    output::commit_all([
        output::stage(&dir.join("latency.json"), |f| f.write_all(json.as_bytes()))?,
        stage_histogram(&dir.join("histogram_raw_rtt.csv"), &raw_event.samples)?,
        stage_histogram(&dir.join("histogram_loop_rtt.csv"), &loop_event.samples)?,
        // The loop's round trips in cycle order, to see when the slow ones happen.
        output::stage(&dir.join("samples_loop_rtt.csv"), |f| {
            write_csv(
                f,
                loop_event.samples.iter().map(|&rtt_ns| RttRow { rtt_ns }),
            )
        })?,
        stage_histogram(
            &dir.join("histogram_raw_rtt_busy_poll.csv"),
            &raw_busy.samples,
        )?,
        stage_histogram(
            &dir.join("histogram_loop_rtt_busy_poll.csv"),
            &loop_busy.samples,
        )?,
        stage_histogram(&dir.join("histogram_loop_rtt_n7.csv"), &loop7_event.samples)?,
        stage_histogram(
            &dir.join("histogram_loop_rtt_n7_busy_poll.csv"),
            &loop7_busy.samples,
        )?,
    ])?;
    // The loop round-trip histogram as PNG and SVG (plotters), from the
    // samples, with the report's percentiles marked.
    let figures = pointwise::plot::plot_dir(dir, dir, Some(&dir.join("latency.json")))?;
    for note in &figures.notes {
        errln!("{note}");
    }
    outln!(
        "wrote {}/latency.json, histogram_*.csv and {} figure file(s)",
        dir.display(),
        figures.written.len()
    )?;
    Ok(())
}

/// The stall probe's lines: how much time a spinning thread lost, and to whom.
fn print_stalls(s: &StallReport) -> Result<(), crate::cli::out::StdoutError> {
    outln!(
        "stalls of a pinned {} spinner on core {} ({:.0} % of each period, {:.2} s spun): \
         {} over 10 us, {} over 100 us, {} over 1 ms, longest {:.1} us, {:.3} % of the time lost",
        if s.sched_fifo {
            "SCHED_FIFO"
        } else {
            "SCHED_OTHER"
        },
        s.core,
        stalls::SPIN_SHARE * 100.0,
        s.spun_ns as f64 / 1e9,
        s.gaps_over_10us,
        s.gaps_over_100us,
        s.gaps_over_1ms,
        s.gap_ns.max / 1e3,
        s.stalled_share() * 100.0
    )?;
    let timers = s.local_timer_interrupts.map_or("unknown".to_string(), |n| {
        format!(
            "{n} ({:.0} per s, {:.1} us lost per interrupt)",
            n as f64 / (s.duration_ns as f64 / 1e9).max(1e-9),
            s.stalled_ns as f64 / 1e3 / (n.max(1) as f64)
        )
    });
    let ticks = s
        .core_time_ms
        .map_or("/proc/stat unreadable".to_string(), |t| {
            format!(
                "irq {:.0} ms, softirq {:.0} ms, steal {:.0} ms (tick-sampled)",
                t.irq, t.softirq, t.steal
            )
        });
    outln!(
        "  who: scheduler preemptions {}; core {} local timer interrupts {timers}; {ticks}",
        s.involuntary_switches,
        s.core
    )
}

fn date_utc() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = (secs / 86_400) as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}")
}

/// The hidden echo side of the raw ping-pong.
pub fn echo(args: &BenchEchoArgs) -> CliResult {
    pointwise::daemon::install_signal_handlers();
    let grant = measure::pin_self(CONTROLLER_CORE, FIFO_PRIORITY);
    for w in &grant.warnings {
        tracing::warn!("{w}");
    }
    let mode = WaitMode::from(args.mode);
    measure::echo(&ServiceNames::new(&args.prefix, "bench"), mode)?;
    Ok(())
}
