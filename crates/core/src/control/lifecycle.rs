//! The controller's lifecycle, pure: whether the law may command the arm
//! (`active`), or the safe action holds it (`inactive`, or `stopped` by an
//! operator, latched until an explicit activation). ros2_control's
//! active / inactive controller states, plus the operator's stop.

/// Where a controller's lifecycle stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Lifecycle {
    /// The law commands the arm (states the supervisor admits).
    #[default]
    Active,
    /// The safe action answers every state; `activate` hands back to the law.
    Inactive,
    /// Stopped by an operator: the safe action answers every state, latched
    /// until `activate` (a `deactivate` does not leave it).
    Stopped,
}

impl Lifecycle {
    /// Its name, as the control service and the logs spell it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Active => "active",
            Self::Inactive => "inactive",
            Self::Stopped => "stopped",
        }
    }

    /// True when the law may command the arm.
    pub fn is_active(self) -> bool {
        self == Self::Active
    }

    /// The state after `transition`, or why it is refused.
    pub fn after(self, transition: Transition) -> Result<Self, TransitionRefused> {
        match (self, transition) {
            (_, Transition::Activate) => Ok(Self::Active),
            (_, Transition::Stop) => Ok(Self::Stopped),
            (Self::Stopped, Transition::Deactivate) => Err(TransitionRefused::StoppedLatched),
            (_, Transition::Deactivate) => Ok(Self::Inactive),
        }
    }
}

/// The path's clock under the lifecycle, by state sequence numbers: the
/// path pauses while the law does not command (inactive or stopped) and, on
/// `activate`, resumes at the point where it was left: re-timed, not
/// skipped ahead, so the law picks up from a desired point next to the
/// held arm rather than from wherever the path would have got to meanwhile.
/// A run that starts inactive starts its path at the activation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PathClock {
    /// Plant periods (sequence numbers) spent paused so far.
    paused_steps: u64,
    /// The sequence at which the pause in progress began.
    paused_at: Option<u64>,
}

impl PathClock {
    /// A clock for a run whose lifecycle starts as `start` (sequence 0).
    pub fn new(start: Lifecycle) -> Self {
        Self {
            paused_steps: 0,
            paused_at: (!start.is_active()).then_some(0),
        }
    }

    /// The path step the law runs at state `sequence`: the sequence less
    /// the periods paused (frozen at its last value while paused).
    pub fn path_step(&self, sequence: u64) -> u64 {
        self.paused_at
            .map_or(sequence, |at| at.min(sequence))
            .saturating_sub(self.paused_steps)
    }

    /// The lifecycle became `after`, the last state received being
    /// `last_sequence` (`None`: none yet).
    pub fn lifecycle_changed(&mut self, after: Lifecycle, last_sequence: Option<u64>) {
        let now = last_sequence.unwrap_or(0);
        match (self.paused_at, after.is_active()) {
            (None, false) => self.paused_at = Some(now),
            (Some(at), true) => {
                self.paused_steps += now.saturating_sub(at);
                self.paused_at = None;
            }
            _ => {}
        }
    }
}

/// A lifecycle request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transition {
    /// Hand the arm to the law (also leaves `stopped`).
    Activate,
    /// Hold the arm with the safe action until `activate`.
    Deactivate,
    /// The safe action now, latched until `activate`.
    Stop,
}

/// Why a lifecycle request was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TransitionRefused {
    /// A stopped controller only leaves `stopped` through `activate`.
    StoppedLatched,
}

impl std::fmt::Display for TransitionRefused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::StoppedLatched => {
                f.write_str("stopped by an operator; only activate leaves the stop")
            }
        }
    }
}

impl std::error::Error for TransitionRefused {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_path_pauses_while_not_active_and_resumes_where_it_was_left() {
        let mut clock = PathClock::new(Lifecycle::Active);
        assert_eq!(clock.path_step(100), 100);
        clock.lifecycle_changed(Lifecycle::Stopped, Some(100));
        assert_eq!(clock.path_step(101), 100, "frozen while stopped");
        assert_eq!(clock.path_step(900), 100);
        // A deactivate while stopped changes nothing.
        clock.lifecycle_changed(Lifecycle::Inactive, Some(500));
        clock.lifecycle_changed(Lifecycle::Active, Some(1000));
        assert_eq!(clock.path_step(1001), 101, "resumes at the next path step");
        assert_eq!(clock.path_step(1500), 600);
        // A run that starts inactive starts its path at the activation.
        let mut late = PathClock::new(Lifecycle::Inactive);
        assert_eq!(late.path_step(40), 0);
        late.lifecycle_changed(Lifecycle::Active, Some(40));
        assert_eq!(late.path_step(41), 1);
    }

    #[test]
    fn a_stop_is_left_only_by_activate() {
        let stopped = Lifecycle::Active.after(Transition::Stop).unwrap();
        assert_eq!(stopped, Lifecycle::Stopped);
        assert_eq!(
            stopped.after(Transition::Deactivate),
            Err(TransitionRefused::StoppedLatched)
        );
        assert_eq!(stopped.after(Transition::Stop), Ok(Lifecycle::Stopped));
        assert_eq!(stopped.after(Transition::Activate), Ok(Lifecycle::Active));
    }

    #[test]
    fn deactivate_and_activate_toggle_and_only_active_runs_the_law() {
        let inactive = Lifecycle::Active.after(Transition::Deactivate).unwrap();
        assert_eq!(inactive, Lifecycle::Inactive);
        assert!(!inactive.is_active() && !Lifecycle::Stopped.is_active());
        assert_eq!(
            inactive.after(Transition::Deactivate),
            Ok(Lifecycle::Inactive)
        );
        assert!(inactive.after(Transition::Activate).unwrap().is_active());
        assert_eq!(inactive.after(Transition::Stop), Ok(Lifecycle::Stopped));
    }
}
