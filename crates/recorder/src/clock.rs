//! The time a recorded message is filed under: Unix-epoch nanoseconds, so
//! Foxglove's timeline reads the wall-clock date of the run.
//!
//! * **Realtime**: the sender's CLOCK_MONOTONIC publish stamp plus the offset
//!   Unix − monotonic, read once when the recording starts (and written into
//!   the `pointwise.run` metadata as `unix_minus_monotonic_ns`), so the
//!   spacing of the messages is exactly that of the monotonic stamps.
//! * **Lockstep**: the run's simulated time (the plant's `plant_time_ns`, the
//!   controller's `time_s`) from the run's start instant, which is the Unix
//!   time at which the first message arrived minus its simulated time. A
//!   lockstep recording then plays back at control speed (1.98 s of control
//!   are 1.98 s of timeline), however fast it ran.
//!
//! The monotonic stamps stay in the messages as `publish_time_ns` fields.

use pointwise_driver::config::ClockMode;

/// Unix time now (ns); 0 before 1970.
pub fn unix_now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// Unix minus CLOCK_MONOTONIC now (ns).
pub fn unix_minus_monotonic_ns() -> i128 {
    i128::from(unix_now_ns()) - i128::from(pointwise_driver::ipc::monotonic_ns())
}

/// Maps a message's stamps to its Unix-epoch log time (ns).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TimeBase {
    /// Monotonic stamps plus a fixed offset.
    Realtime {
        /// Unix − CLOCK_MONOTONIC (ns), read once.
        unix_minus_monotonic_ns: i128,
    },
    /// Simulated time from the run's start instant.
    Lockstep {
        /// Unix time of simulated time 0 (ns); set by the first message.
        start_unix_ns: Option<u64>,
    },
}

impl TimeBase {
    /// The time base of a run on `clock`, starting now.
    pub fn new(clock: ClockMode) -> Self {
        match clock {
            ClockMode::Realtime => Self::Realtime {
                unix_minus_monotonic_ns: unix_minus_monotonic_ns(),
            },
            ClockMode::Lockstep => Self::Lockstep {
                start_unix_ns: None,
            },
        }
    }

    /// The log time (Unix ns) of a message published at `monotonic_ns`
    /// whose simulated time is `sim_ns`; `arrived_unix_ns` is when the
    /// recorder received it (anchors a lockstep run at its first message).
    pub fn log_time_ns(&mut self, monotonic_ns: u64, sim_ns: u64, arrived_unix_ns: u64) -> u64 {
        match self {
            Self::Realtime {
                unix_minus_monotonic_ns,
            } => (i128::from(monotonic_ns) + *unix_minus_monotonic_ns)
                .clamp(0, i128::from(u64::MAX)) as u64,
            Self::Lockstep { start_unix_ns } => {
                let start = *start_unix_ns.get_or_insert(arrived_unix_ns.saturating_sub(sim_ns));
                start.saturating_add(sim_ns)
            }
        }
    }

    /// The clock's name as the run metadata records it.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Realtime { .. } => "realtime: CLOCK_MONOTONIC + unix_minus_monotonic_ns",
            Self::Lockstep { .. } => "lockstep: run start + simulated time",
        }
    }
}

/// Simulated time (ns) of a control time `time_s` (s); 0 when not finite or
/// negative.
pub fn sim_ns_of_seconds(time_s: f64) -> u64 {
    if time_s.is_finite() && time_s > 0.0 {
        (time_s * 1e9).round() as u64
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn realtime_adds_the_offset_read_once() {
        let mut t = TimeBase::Realtime {
            unix_minus_monotonic_ns: 1_700_000_000_000_000_000,
        };
        assert_eq!(t.log_time_ns(5, 999, 0), 1_700_000_000_000_000_005);
        assert_eq!(t.log_time_ns(1_005, 0, 7), 1_700_000_000_000_001_005);
    }

    #[test]
    fn lockstep_is_simulated_time_from_the_first_message() {
        let mut t = TimeBase::Lockstep {
            start_unix_ns: None,
        };
        // The first message, at simulated 1 ms, arrives at Unix 10 s.
        assert_eq!(t.log_time_ns(0, 1_000_000, 10_000_000_000), 10_000_000_000);
        // Later ones follow simulated time, whenever they arrive.
        assert_eq!(
            t.log_time_ns(0, 1_981_000_000, 10_100_000_000),
            11_980_000_000
        );
    }

    #[test]
    fn seconds_map_to_nanoseconds_and_bad_ones_to_zero() {
        assert_eq!(sim_ns_of_seconds(1.5), 1_500_000_000);
        assert_eq!(sim_ns_of_seconds(f64::NAN), 0);
        assert_eq!(sim_ns_of_seconds(-1.0), 0);
    }
}
