//! Real-time plumbing for the daemons: absolute-deadline timing on the
//! monotonic clock, CPU pinning, SCHED_FIFO and mlockall with clean fallbacks,
//! and latency statistics collected without allocating in the loop.

mod stats;
mod timer;

pub use stats::{LatencySamples, Percentiles};
pub use timer::{monotonic_ns, sleep_until_ns, DeadlineTimer};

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
        let available = core_affinity::get_core_ids().unwrap_or_default();
        match available.iter().find(|c| c.id == core) {
            Some(id) if core_affinity::set_for_current(*id) => grant.pinned_core = Some(core),
            Some(_) => grant
                .warnings
                .push(format!("could not pin to core {core}; running unpinned")),
            None => grant.warnings.push(format!(
                "core {core} does not exist ({} cores); running unpinned",
                available.len()
            )),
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
