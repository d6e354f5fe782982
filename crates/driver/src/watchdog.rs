//! The plant-side command watchdog: pure logic, no clock of its own.
//!
//! Time is counted in control periods of the plant. A command is *fresh* when
//! it answers one of the last `timeout` states the plant published: with the
//! latest published state `k` and the command answering state `a`, fresh means
//! `a <= k` and `k - a < timeout`. When the command held at a period boundary
//! is not fresh (or there is none), the watchdog trips and the runner applies
//! the safe action instead of the command.

use crate::config::FaultRecovery;

/// What the watchdog decided for one check.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// The command is fresh: apply it.
    Command,
    /// The command is fresh again after a trip: the fault is cleared, apply it.
    Recovered,
    /// No fresh command: the watchdog trips now; apply the safe action.
    Tripped,
    /// Still tripped (stale command, or latched until an explicit reset).
    SafeAction,
}

impl Verdict {
    /// True when the runner must apply the safe action.
    pub fn is_safe_action(self) -> bool {
        matches!(self, Self::Tripped | Self::SafeAction)
    }
}

/// The command watchdog of a plant or driver.
#[derive(Debug, Clone)]
pub struct CommandWatchdog {
    timeout_periods: u64,
    recovery: FaultRecovery,
    tripped: bool,
}

impl CommandWatchdog {
    /// A watchdog that trips after `timeout_periods` (>= 1; 0 is read as 1)
    /// control periods without a fresh command and leaves the fault as
    /// `recovery` says.
    pub fn new(timeout_periods: u32, recovery: FaultRecovery) -> Self {
        Self {
            timeout_periods: u64::from(timeout_periods.max(1)),
            recovery,
            tripped: false,
        }
    }

    /// True while the safe action is in force.
    pub fn is_tripped(&self) -> bool {
        self.tripped
    }

    /// True when a command answering state `answered` is fresh while the
    /// latest published state is `latest`.
    pub fn is_fresh(&self, latest: u64, answered: u64) -> bool {
        answered <= latest && latest - answered < self.timeout_periods
    }

    /// Checks the command held now (`answered`: the state sequence it answers;
    /// `None` when no command was ever received) against the latest published
    /// state. Idempotent for unchanged inputs apart from the transitions.
    pub fn check(&mut self, latest: u64, answered: Option<u64>) -> Verdict {
        let fresh = answered.is_some_and(|a| self.is_fresh(latest, a));
        match (self.tripped, fresh) {
            (false, true) => Verdict::Command,
            (false, false) => {
                self.tripped = true;
                Verdict::Tripped
            }
            (true, true) if self.recovery == FaultRecovery::OnFreshInput => {
                self.tripped = false;
                Verdict::Recovered
            }
            (true, _) => Verdict::SafeAction,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fresh_within_the_timeout_only() {
        let w = CommandWatchdog::new(3, FaultRecovery::OnFreshInput);
        assert!(w.is_fresh(10, 10));
        assert!(w.is_fresh(10, 8));
        assert!(!w.is_fresh(10, 7));
        assert!(
            !w.is_fresh(10, 11),
            "an answer to a future state is not fresh"
        );
    }

    #[test]
    fn trips_once_and_recovers_on_fresh_input() {
        let mut w = CommandWatchdog::new(3, FaultRecovery::OnFreshInput);
        assert_eq!(w.check(0, Some(0)), Verdict::Command);
        assert_eq!(w.check(2, Some(0)), Verdict::Command);
        assert_eq!(w.check(3, Some(0)), Verdict::Tripped);
        assert_eq!(w.check(4, Some(0)), Verdict::SafeAction);
        assert!(w.is_tripped());
        assert_eq!(w.check(4, Some(4)), Verdict::Recovered);
        assert_eq!(w.check(4, Some(4)), Verdict::Command);
        assert!(!w.is_tripped());
    }

    #[test]
    fn no_command_at_all_trips() {
        let mut w = CommandWatchdog::new(1, FaultRecovery::OnFreshInput);
        assert_eq!(w.check(0, None), Verdict::Tripped);
    }

    #[test]
    fn explicit_reset_latches() {
        let mut w = CommandWatchdog::new(2, FaultRecovery::ExplicitReset);
        assert_eq!(w.check(5, Some(3)), Verdict::Tripped);
        assert_eq!(w.check(6, Some(6)), Verdict::SafeAction);
        assert!(w.is_tripped());
    }
}
