//! A run's verdicts beyond its figures, one definition for every summary
//! (the SCARA's and any arm's, offline or launched): whether the run went
//! **non-finite** ([`NonFiniteMonitor`]) and the warning of a run that
//! **lost its path** ([`tracking_lost_warning`]; the rule itself is
//! `pointwise_core::control::tracking`).
//!
//! A run is non-finite from the first sample whose measured state (any
//! joint position or rate), tip error or torque (the commanded one, or the
//! law's before the bound replaced it by zero) is NaN or infinite. Such a
//! run failed: its error figures are unknown (NaN in memory, `null` in
//! `summary.json`), never the 0 that NaN comparisons would leave behind.

use pointwise_core::control::tracking::TrackingSettings;
use serde::{Deserialize, Serialize};

/// What was not finite at the first non-finite sample (the first of these
/// that was, in this order).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum NonFiniteCause {
    /// A measured joint position or rate.
    State,
    /// The tip error (the state was finite: the model's tip was not).
    TipError,
    /// The torque: the law's output was not finite (the bound commanded
    /// zero instead) or the commanded torque itself.
    Torque,
}

impl NonFiniteCause {
    /// What it says in a message: `the measured state`, ...
    pub fn describe(self) -> &'static str {
        match self {
            Self::State => "the measured state",
            Self::TipError => "the tip error",
            Self::Torque => "the law's torque",
        }
    }
}

/// How the controller answered the first non-finite sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum NonFiniteReaction {
    /// The controller refused the state and commanded its safe action (the
    /// controller daemon's state supervisor; a launched run).
    SafeAction,
    /// The law ran and its output was not finite: the bound commanded zero
    /// torque (the offline simulator, which has no state supervisor).
    ZeroTorque,
    /// The law ran and answered with a finite torque.
    Law,
}

impl NonFiniteReaction {
    /// What it says in a message.
    pub fn describe(self) -> &'static str {
        match self {
            Self::SafeAction => "answered with the safe action",
            Self::ZeroTorque => "answered with zero torque (the law's output was not finite)",
            Self::Law => "answered by the law",
        }
    }
}

/// The `non_finite` verdict of a summary: where the run first went
/// non-finite and what answered it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NonFinite {
    /// The control step k of the first non-finite sample.
    pub step: u64,
    /// Its control time t_k (s).
    pub time_s: f64,
    /// What was not finite.
    pub cause: NonFiniteCause,
    /// How the controller answered it.
    pub reaction: NonFiniteReaction,
}

impl NonFinite {
    /// The error line of a non-finite run (without `error: `).
    pub fn message(&self) -> String {
        format!(
            "non-finite run: {} was not finite at step {} (t = {:.3} s), {}; the error figures are unknown",
            self.cause.describe(),
            self.step,
            self.time_s,
            self.reaction.describe()
        )
    }

    /// The error figure of a summary line: `non-finite from step K`.
    pub fn figure(&self) -> String {
        format!("non-finite from step {}", self.step)
    }
}

/// One sample as the monitor checks it.
#[derive(Debug, Clone, Copy)]
pub struct Sample<'a> {
    /// Control step k.
    pub step: u64,
    /// Control time t_k (s).
    pub time_s: f64,
    /// Measured joint positions (rad, m), the arm's joints only.
    pub q: &'a [f64],
    /// Measured joint rates (rad/s, m/s).
    pub qd: &'a [f64],
    /// Tip error (m).
    pub error_m: &'a [f64],
    /// Commanded torque (N·m, N).
    pub tau: &'a [f64],
    /// The law's output was not finite and was replaced by zero (the
    /// `zero-torque` fallback).
    pub law_torque_zeroed: bool,
    /// The sample was answered with the safe action.
    pub safe_action: bool,
}

/// Finds the first non-finite sample of a run; pure, allocation-free.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct NonFiniteMonitor {
    first: Option<NonFinite>,
}

impl NonFiniteMonitor {
    /// Checks one sample; keeps the first non-finite one.
    pub fn observe(&mut self, s: &Sample) {
        if self.first.is_some() {
            return;
        }
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        let cause = if !(finite(s.q) && finite(s.qd)) {
            NonFiniteCause::State
        } else if !finite(s.error_m) {
            NonFiniteCause::TipError
        } else if s.law_torque_zeroed || !finite(s.tau) {
            NonFiniteCause::Torque
        } else {
            return;
        };
        let reaction = if s.safe_action {
            NonFiniteReaction::SafeAction
        } else if s.law_torque_zeroed {
            NonFiniteReaction::ZeroTorque
        } else {
            NonFiniteReaction::Law
        };
        self.first = Some(NonFinite {
            step: s.step,
            time_s: s.time_s,
            cause,
            reaction,
        });
    }

    /// The first non-finite sample, if there was one.
    pub fn first(&self) -> Option<NonFinite> {
        self.first
    }
}

/// The control step of the sample at `time_s` (s) for period `period_s` (s).
pub fn step_of(time_s: f64, period_s: f64) -> u64 {
    (time_s / period_s).round() as u64
}

/// The warning line of a run that lost its path at `step` (without
/// `warning: `), or `None` when it kept it: one form for every arm.
pub fn tracking_lost_warning(step: Option<u64>, tracking: &TrackingSettings) -> Option<String> {
    let step = step?;
    Some(format!(
        "tracking lost at step {step}: the path error stayed above {} mm for {} s (tracking.lost_error_m, tracking.lost_after_s)",
        tracking.lost_error_m * 1e3,
        tracking.lost_after_s
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample<'a>(q: &'a [f64], e: &'a [f64], tau: &'a [f64]) -> Sample<'a> {
        Sample {
            step: 7,
            time_s: 0.007,
            q,
            qd: &[0.0, 0.0],
            error_m: e,
            tau,
            law_torque_zeroed: false,
            safe_action: false,
        }
    }

    #[test]
    fn the_first_non_finite_sample_is_kept_with_its_cause_and_reaction() {
        let mut m = NonFiniteMonitor::default();
        m.observe(&sample(&[0.1, 0.2], &[0.0, 0.0], &[1.0, 1.0]));
        assert_eq!(m.first(), None);
        let mut s = sample(&[f64::NAN, 0.2], &[f64::NAN, 0.0], &[0.0, 0.0]);
        s.safe_action = true;
        m.observe(&s);
        let later = Sample {
            step: 9,
            ..sample(&[0.0, 0.0], &[0.0, 0.0], &[f64::INFINITY, 0.0])
        };
        m.observe(&later);
        let first = m.first().unwrap();
        assert_eq!((first.step, first.time_s), (7, 0.007));
        assert_eq!(first.cause, NonFiniteCause::State);
        assert_eq!(first.reaction, NonFiniteReaction::SafeAction);
        assert_eq!(
            first.message(),
            "non-finite run: the measured state was not finite at step 7 (t = 0.007 s), answered with the safe action; the error figures are unknown"
        );
    }

    #[test]
    fn a_zeroed_law_torque_and_a_non_finite_tip_count_too() {
        let mut m = NonFiniteMonitor::default();
        let mut s = sample(&[0.0, 0.0], &[0.0, 0.0], &[0.0, 0.0]);
        s.law_torque_zeroed = true;
        m.observe(&s);
        let first = m.first().unwrap();
        assert_eq!(
            (first.cause, first.reaction),
            (NonFiniteCause::Torque, NonFiniteReaction::ZeroTorque)
        );
        let mut m = NonFiniteMonitor::default();
        m.observe(&sample(&[0.0, 0.0], &[0.0, f64::NEG_INFINITY], &[0.0, 0.0]));
        let first = m.first().unwrap();
        assert_eq!(
            (first.cause, first.reaction),
            (NonFiniteCause::TipError, NonFiniteReaction::Law)
        );
    }

    #[test]
    fn the_verdict_serialises_with_kebab_case_names() {
        let v = NonFinite {
            step: 1,
            time_s: 0.001,
            cause: NonFiniteCause::TipError,
            reaction: NonFiniteReaction::SafeAction,
        };
        assert_eq!(
            serde_json::to_string(&v).unwrap(),
            r#"{"step":1,"time_s":0.001,"cause":"tip-error","reaction":"safe-action"}"#
        );
    }
}
