//! Absolute deadlines on CLOCK_MONOTONIC: the next deadline advances by the
//! period from the previous one, never "a period from now", so the loop does
//! not drift; an optional spin finish trades a little CPU for low jitter.

/// Nanoseconds on CLOCK_MONOTONIC, comparable across processes on one machine.
#[inline]
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until `deadline_ns` on CLOCK_MONOTONIC (absolute; retried on EINTR).
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: clock_nanosleep reads `ts`; the remainder pointer may be null with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            return;
        }
    }
}

/// A periodic schedule of absolute deadlines `start + k * period`.
#[derive(Debug, Clone)]
pub struct DeadlineTimer {
    next_ns: u64,
    period_ns: u64,
    spin_ns: u64,
    missed: u64,
}

impl DeadlineTimer {
    /// First deadline at `start_ns`, then every `period_ns`; the last `spin_ns`
    /// before each deadline are busy-waited instead of slept.
    pub fn new(start_ns: u64, period_ns: u64, spin_ns: u64) -> Self {
        Self {
            next_ns: start_ns,
            period_ns: period_ns.max(1),
            spin_ns: spin_ns.min(period_ns),
            missed: 0,
        }
    }

    /// The deadline the next [`DeadlineTimer::wait`] waits for (ns).
    pub fn next_deadline_ns(&self) -> u64 {
        self.next_ns
    }

    /// The period (ns).
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// Deadlines skipped because the loop was already past them.
    pub fn missed(&self) -> u64 {
        self.missed
    }

    /// Moves the schedule so that the next deadline is `next_ns` (and every
    /// period after it), e.g. to follow the phase of another process's clock.
    /// A `next_ns` less than a period in the past is kept, so the next
    /// [`DeadlineTimer::wait`] returns at once (late) and the loop catches up
    /// with the phase now; one further in the past moves forward by whole
    /// periods to that last period. (Moving a just-missed deadline a whole
    /// period ahead would keep a loop that answers late in its late phase.)
    pub fn realign(&mut self, next_ns: u64) {
        let now = monotonic_ns();
        let mut next = next_ns;
        if next + self.period_ns <= now {
            next += (now - next) / self.period_ns * self.period_ns;
        }
        self.next_ns = next;
    }

    /// Waits for the next deadline and returns (deadline, lateness of the
    /// wake-up in ns). If the loop is already more than a period late, the
    /// missed deadlines are skipped (counted) rather than run back to back.
    pub fn wait(&mut self) -> (u64, i64) {
        let deadline = self.next_ns;
        if self.spin_ns > 0 {
            let coarse = deadline.saturating_sub(self.spin_ns);
            if monotonic_ns() < coarse {
                sleep_until_ns(coarse);
            }
            while monotonic_ns() < deadline {
                std::hint::spin_loop();
            }
        } else {
            sleep_until_ns(deadline);
        }
        let now = monotonic_ns();
        self.next_ns = deadline + self.period_ns;
        if now >= self.next_ns {
            let behind = (now - self.next_ns) / self.period_ns + 1;
            self.missed += behind;
            self.next_ns += behind * self.period_ns;
        }
        (deadline, now as i64 - deadline as i64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deadlines_advance_by_the_period_and_never_wake_early() {
        let start = monotonic_ns() + 1_000_000;
        let mut t = DeadlineTimer::new(start, 500_000, 50_000);
        for k in 0..5 {
            // A stall of the test thread (a loaded machine) skips deadlines;
            // the skipped ones are counted and the grid is kept.
            let skipped = t.missed();
            let (d, late) = t.wait();
            assert_eq!(d, start + (k + skipped) * 500_000);
            assert!(late >= 0);
        }
    }

    #[test]
    fn realign_to_a_just_missed_deadline_wakes_at_once() {
        let mut t = DeadlineTimer::new(monotonic_ns() + 10_000_000, 1_000_000, 0);
        let now = monotonic_ns();
        t.realign(now - 300_000);
        assert_eq!(t.next_deadline_ns(), now - 300_000);
        let (_, late) = t.wait();
        assert!(late >= 300_000, "late {late}");
        t.realign(monotonic_ns() - 5_500_000);
        let behind = monotonic_ns() - t.next_deadline_ns();
        assert!(behind < 1_000_000, "still {behind} ns behind");
    }

    #[test]
    fn a_stalled_loop_skips_and_counts_missed_deadlines() {
        let start = monotonic_ns();
        let mut t = DeadlineTimer::new(start, 100_000, 0);
        t.wait();
        sleep_until_ns(start + 1_050_000);
        t.wait();
        assert!(t.missed() >= 9, "missed {}", t.missed());
        assert!(t.next_deadline_ns() > monotonic_ns() - 100_000);
    }
}
