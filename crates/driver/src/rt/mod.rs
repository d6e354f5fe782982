//! Real-time plumbing for the daemons: absolute-deadline timing on the
//! monotonic clock, CPU pinning, SCHED_FIFO and mlockall with clean fallbacks,
//! and latency statistics collected without allocating in the loop.

mod stats;
mod timer;

pub use stats::{
    LatencyHistogram, LatencySamples, Percentiles, HIGHEST_TRACKABLE_NS, SIGNIFICANT_DIGITS,
};
pub use timer::{monotonic_ns, sleep_until_ns, DeadlineTimer};

/// Number of online CPU cores of the machine.
pub fn online_cores() -> usize {
    // SAFETY: sysconf has no memory effects.
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
    usize::try_from(n).unwrap_or(1).max(1)
}

/// Lets the calling thread run on every online core again and drops SCHED_FIFO
/// (e.g. before spawning children, which inherit both).
pub fn release_realtime() {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET writes inside it;
    // sched_setaffinity and sched_setscheduler read their arguments only.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for c in 0..online_cores() {
            libc::CPU_SET(c, &mut set);
        }
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
        let param = libc::sched_param { sched_priority: 0 };
        libc::sched_setscheduler(0, libc::SCHED_OTHER, &param);
    }
}

/// What a daemon got of the real-time settings it asked for.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RealtimeGrant {
    /// Core the thread is pinned to, if pinning succeeded.
    pub pinned_core: Option<usize>,
    /// Whether SCHED_FIFO was granted.
    pub sched_fifo: bool,
    /// Whether mlockall succeeded.
    pub memory_locked: bool,
    /// One line per refused request, for the daemon to log once.
    pub warnings: Vec<String>,
}

/// Applies the real-time settings to the calling thread; what the OS refuses is
/// reported in `warnings` and the daemon carries on without it.
pub fn apply_realtime(core: Option<usize>, fifo_priority: u8, lock_memory: bool) -> RealtimeGrant {
    let mut grant = RealtimeGrant::default();
    if let Some(core) = core {
        // Count the machine's cores, not the calling thread's current affinity
        // (which is what core_affinity::get_core_ids lists).
        let online = online_cores();
        if core >= online {
            grant.warnings.push(format!(
                "core {core} does not exist ({online} cores); running unpinned"
            ));
        } else if core_affinity::set_for_current(core_affinity::CoreId { id: core }) {
            grant.pinned_core = Some(core);
        } else {
            grant
                .warnings
                .push(format!("could not pin to core {core}; running unpinned"));
        }
    }
    if fifo_priority > 0 {
        let param = libc::sched_param {
            sched_priority: i32::from(fifo_priority),
        };
        // SAFETY: sched_setscheduler reads `param` only; pid 0 is the calling thread.
        let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        if rc == 0 {
            grant.sched_fifo = true;
        } else {
            grant.warnings.push(format!(
                "SCHED_FIFO priority {fifo_priority} refused ({}); using the normal scheduler",
                std::io::Error::last_os_error()
            ));
        }
    }
    if lock_memory {
        // SAFETY: mlockall takes flags only.
        let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        if rc == 0 {
            grant.memory_locked = true;
        } else {
            grant.warnings.push(format!(
                "mlockall refused ({}); memory may page",
                std::io::Error::last_os_error()
            ));
        }
    }
    grant
}
