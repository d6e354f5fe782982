//! Where the tail latency comes from: time taken away from a thread that is
//! runnable, pinned and (when granted) the highest-priority SCHED_FIFO task
//! on its core.
//!
//! The probe sleeps to each absolute deadline, then spins for most of the
//! period reading CLOCK_MONOTONIC back to back. Consecutive reads are tens of
//! nanoseconds apart; a gap of more than [`GAP_THRESHOLD_NS`] is time the
//! thread did not run. Three counters say who took it: the thread's
//! involuntary context switches (`getrusage`, the Linux scheduler preempting
//! it), the core's local timer interrupts (`/proc/interrupts`) and its
//! interrupt and steal time (`/proc/stat`, tick-sampled and coarse). Gaps with
//! no involuntary switch happened below the scheduler: in interrupt handlers,
//! or with the vCPU not running at all.
//! Sleeping a quarter of each period keeps the probe clear of the kernel's
//! real-time throttling (`sched_rt_runtime_us`), which would otherwise stop a
//! SCHED_FIFO spinner for 50 ms every second.

use pointwise::daemon::stop_requested;
use pointwise::rt::{monotonic_ns, DeadlineTimer, LatencySamples, Percentiles};
use serde::Serialize;

/// A gap between two clock reads longer than this (ns) counts as a stall.
pub const GAP_THRESHOLD_NS: u64 = 10_000;

/// Share of each period the probe spins (the rest it sleeps).
pub const SPIN_SHARE: f64 = 0.75;

/// Room for this many stall lengths per period, allocated before the probe.
pub const GAPS_KEPT_PER_PERIOD: u64 = 8;

/// Interrupt and steal time of one core over the probe (ms), from `/proc/stat`
/// (whose resolution is one clock tick, usually 10 ms).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct CoreTimeMs {
    /// Time in hardware interrupt handlers.
    pub irq: f64,
    /// Time in softirq handlers.
    pub softirq: f64,
    /// Time the hypervisor ran something else while this vCPU wanted to run.
    pub steal: f64,
}

/// What the stall probe saw.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct StallReport {
    /// Core the probe ran on.
    pub core: usize,
    /// Whether it ran under SCHED_FIFO.
    pub sched_fifo: bool,
    /// Wall-clock length of the probe, sleeps included (ns).
    pub duration_ns: u64,
    /// Time spent spinning, stalls included (ns).
    pub spun_ns: u64,
    /// Sum of the stalls (ns).
    pub stalled_ns: u64,
    /// Stalls longer than 10 µs, 100 µs and 1 ms (counts).
    pub gaps_over_10us: u64,
    /// See `gaps_over_10us`.
    pub gaps_over_100us: u64,
    /// See `gaps_over_10us`.
    pub gaps_over_1ms: u64,
    /// Lengths of the stalls (ns), of the first [`GAPS_KEPT_PER_PERIOD`] ×
    /// periods of them (the counters above count them all).
    pub gap_ns: Percentiles,
    /// Involuntary context switches of the probe thread while it ran (count).
    pub involuntary_switches: u64,
    /// Local (APIC) timer interrupts on the core while the probe ran
    /// (count; `None` when `/proc/interrupts` could not be read).
    pub local_timer_interrupts: Option<u64>,
    /// The core's interrupt and steal time over the probe; `None` when
    /// `/proc/stat` could not be read.
    pub core_time_ms: Option<CoreTimeMs>,
}

impl StallReport {
    /// Share of the spinning time the thread did not run.
    pub fn stalled_share(&self) -> f64 {
        if self.spun_ns == 0 {
            0.0
        } else {
            self.stalled_ns as f64 / self.spun_ns as f64
        }
    }
}

/// Runs the probe on the calling thread for `count` periods of `period_ns`
/// (pin it and set its priority first); `core` and `sched_fifo` only label
/// the report.
pub fn probe_stalls(core: usize, sched_fifo: bool, period_ns: u64, count: u64) -> StallReport {
    let spin_ns = (period_ns as f64 * SPIN_SHARE) as u64;
    let mut gaps = LatencySamples::with_capacity(
        count.saturating_mul(GAPS_KEPT_PER_PERIOD).min(1 << 22) as usize,
    );
    let mut report = StallReport {
        core,
        sched_fifo,
        ..StallReport::default()
    };
    let switches_before = involuntary_switches();
    let core_before = read_core_ticks(core);
    let timers_before = read_local_timer_count(core);
    let began = monotonic_ns();
    let mut timer = DeadlineTimer::new(began + period_ns, period_ns, 0);
    for _ in 0..count {
        if stop_requested() {
            break;
        }
        let (deadline, _) = timer.wait();
        let end = deadline + spin_ns;
        let mut previous = monotonic_ns();
        let start = previous;
        while previous < end {
            let now = monotonic_ns();
            let gap = now - previous;
            if gap > GAP_THRESHOLD_NS {
                report.stalled_ns += gap;
                report.gaps_over_10us += 1;
                report.gaps_over_100us += u64::from(gap > 100_000);
                report.gaps_over_1ms += u64::from(gap > 1_000_000);
                gaps.record(gap as i64);
            }
            previous = now;
        }
        report.spun_ns += previous.saturating_sub(start);
    }
    report.duration_ns = monotonic_ns() - began;
    report.involuntary_switches = involuntary_switches().saturating_sub(switches_before);
    report.local_timer_interrupts = match (timers_before, read_local_timer_count(core)) {
        (Some(a), Some(b)) => Some(b.saturating_sub(a)),
        _ => None,
    };
    report.core_time_ms = match (core_before, read_core_ticks(core)) {
        (Some(a), Some(b)) => Some(ticks_to_ms(a, b)),
        _ => None,
    };
    report.gap_ns = gaps.percentiles();
    report
}

/// Involuntary context switches of the calling thread so far.
fn involuntary_switches() -> u64 {
    // SAFETY: getrusage writes one rusage struct we own.
    unsafe {
        let mut usage: libc::rusage = std::mem::zeroed();
        if libc::getrusage(libc::RUSAGE_THREAD, &mut usage) == 0 {
            usage.ru_nivcsw as u64
        } else {
            0
        }
    }
}

/// irq, softirq and steal ticks of one core (USER_HZ).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct CoreTicks {
    irq: u64,
    softirq: u64,
    steal: u64,
}

fn read_core_ticks(core: usize) -> Option<CoreTicks> {
    parse_core_ticks(&std::fs::read_to_string("/proc/stat").ok()?, core)
}

/// The `cpuN` line of a `/proc/stat` text: user nice system idle iowait irq
/// softirq steal ...
fn parse_core_ticks(stat: &str, core: usize) -> Option<CoreTicks> {
    let label = format!("cpu{core}");
    let line = stat
        .lines()
        .find(|l| l.split_whitespace().next() == Some(label.as_str()))?;
    let fields: Vec<u64> = line
        .split_whitespace()
        .skip(1)
        .map(|f| f.parse().ok())
        .collect::<Option<_>>()?;
    Some(CoreTicks {
        irq: *fields.get(5)?,
        softirq: *fields.get(6)?,
        steal: *fields.get(7)?,
    })
}

fn read_local_timer_count(core: usize) -> Option<u64> {
    parse_local_timer_count(&std::fs::read_to_string("/proc/interrupts").ok()?, core)
}

/// Core `core`'s column of the `LOC:` row of a `/proc/interrupts` text.
fn parse_local_timer_count(interrupts: &str, core: usize) -> Option<u64> {
    let mut lines = interrupts.lines();
    let column = lines
        .next()?
        .split_whitespace()
        .position(|c| c == format!("CPU{core}"))?;
    let row = lines.find(|l| l.trim_start().starts_with("LOC:"))?;
    row.split_whitespace().nth(1 + column)?.parse().ok()
}

fn ticks_to_ms(before: CoreTicks, after: CoreTicks) -> CoreTimeMs {
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    let ms_per_tick = if hz > 0 { 1e3 / hz as f64 } else { 10.0 };
    let ms = |a: u64, b: u64| b.saturating_sub(a) as f64 * ms_per_tick;
    CoreTimeMs {
        irq: ms(before.irq, after.irq),
        softirq: ms(before.softirq, after.softirq),
        steal: ms(before.steal, after.steal),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn proc_stat_lines_are_read_per_core() {
        let stat = "cpu  1434521 0 119141 550618 3171 0 5695 4317 0 0\n\
                    cpu0 714621 0 51301 284860 1445 7 2228 2131 0 0\n\
                    cpu1 719899 0 67839 265757 1725 3 3466 2185 0 0\n\
                    intr 16122197 0 0\n";
        assert_eq!(
            parse_core_ticks(stat, 1),
            Some(CoreTicks {
                irq: 3,
                softirq: 3466,
                steal: 2185
            })
        );
        assert_eq!(parse_core_ticks(stat, 0).unwrap().steal, 2131);
        assert_eq!(parse_core_ticks(stat, 2), None);
        assert_eq!(parse_core_ticks("cpu0 1 2 3\n", 0), None, "too few fields");
    }

    #[test]
    fn proc_interrupts_local_timer_column() {
        let text = "           CPU0       CPU1       \n\
                    \x20 25:          0          1   PCI-MSIX-0000:00:02.0   0-edge      virtio0\n\
                    LOC:    6962212    5868002   Local timer interrupts\n\
                    RES:     302021     313151   Rescheduling interrupts\n";
        assert_eq!(parse_local_timer_count(text, 0), Some(6_962_212));
        assert_eq!(parse_local_timer_count(text, 1), Some(5_868_002));
        assert_eq!(parse_local_timer_count(text, 2), None);
        assert_eq!(parse_local_timer_count("CPU0\nRES: 1\n", 0), None);
    }

    #[test]
    fn the_probe_accounts_for_its_spinning_time() {
        // Pinned, so that the core's counters are the probe's.
        let pinned = pointwise::rt::apply_realtime(Some(0), 0, false).pinned_core == Some(0);
        let r = probe_stalls(0, false, 1_000_000, 20);
        pointwise::rt::release_realtime();
        // 20 windows of up to 750 µs (less when a wake-up was late).
        assert!(
            r.spun_ns > 0 && r.spun_ns < 20 * 1_000_000 + r.stalled_ns,
            "{r:?}"
        );
        assert!(r.stalled_ns <= r.spun_ns && r.spun_ns <= r.duration_ns);
        assert!(r.duration_ns >= 20 * 1_000_000, "20 periods of 1 ms: {r:?}");
        assert!(r.gaps_over_1ms <= r.gaps_over_100us && r.gaps_over_100us <= r.gaps_over_10us);
        assert_eq!(
            r.gap_ns.count,
            r.gaps_over_10us.min(20 * GAPS_KEPT_PER_PERIOD)
        );
        if r.gaps_over_10us > 0 {
            assert!(r.gap_ns.max >= GAP_THRESHOLD_NS as f64);
        }
        assert!(r.core_time_ms.is_some(), "/proc/stat is readable on Linux");
        // Waking from 20 sleeps takes at least 20 timer interrupts on x86
        // (another architecture has no LOC row, and then no count).
        if pinned && cfg!(target_arch = "x86_64") {
            assert!(r.local_timer_interrupts.unwrap() >= 20, "{r:?}");
        }
    }
}
