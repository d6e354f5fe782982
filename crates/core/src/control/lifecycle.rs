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
