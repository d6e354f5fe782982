//! Whether a run has lost its path: one definition, used by the controller's
//! cycle (the telemetry flag) and by every run summary.
//!
//! **Lost** means: the path error (the Euclidean distance from the tip to the
//! desired point at the same instant) has stayed above
//! [`TrackingSettings::lost_error_m`] at every sample for at least
//! [`TrackingSettings::lost_after_s`]. The run is lost from the first sample
//! at which that holds, and stays lost. Samples whose tip is unknown (a
//! non-finite error) neither count nor break a streak.

use crate::settings::{non_negative, positive, SettingsError};
use serde::{Deserialize, Serialize};

/// When a run counts as having lost its path (the `[tracking]` table).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackingSettings {
    /// Path error above which a sample is off the path (m); default 0.02 m.
    pub lost_error_m: f64,
    /// How long the error must stay above `lost_error_m` (s); default 0.1 s.
    pub lost_after_s: f64,
}

impl Default for TrackingSettings {
    fn default() -> Self {
        Self {
            lost_error_m: 0.02,
            lost_after_s: 0.1,
        }
    }
}

impl TrackingSettings {
    /// Checks that the error threshold is > 0 and the time >= 0.
    pub fn validate(&self) -> Result<(), SettingsError> {
        positive("lost_error_m", self.lost_error_m)?;
        non_negative("lost_after_s", self.lost_after_s).map(|_| ())
    }
}

/// Watches the path error sample by sample; pure and allocation-free.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingMonitor {
    settings: TrackingSettings,
    /// Time of the first sample of the current streak above the threshold (s).
    above_since_s: Option<f64>,
    /// The time of the sample at which tracking was lost (s).
    lost_at_s: Option<f64>,
}

impl TrackingMonitor {
    /// A monitor that has seen nothing.
    pub fn new(settings: TrackingSettings) -> Self {
        Self {
            settings,
            above_since_s: None,
            lost_at_s: None,
        }
    }

    /// Feeds the sample at time `t_s` (s) with path error `error_m` (m);
    /// returns true when tracking is lost at or before this sample.
    pub fn observe(&mut self, t_s: f64, error_m: f64) -> bool {
        if self.lost_at_s.is_some() {
            return true;
        }
        if !error_m.is_finite() {
            return false;
        }
        if error_m > self.settings.lost_error_m {
            let since = *self.above_since_s.get_or_insert(t_s);
            if t_s - since >= self.settings.lost_after_s {
                self.lost_at_s = Some(t_s);
            }
        } else {
            self.above_since_s = None;
        }
        self.lost_at_s.is_some()
    }

    /// The time (s) of the sample at which tracking was lost, if it was.
    pub fn lost_at_s(&self) -> Option<f64> {
        self.lost_at_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn monitor() -> TrackingMonitor {
        TrackingMonitor::new(TrackingSettings {
            lost_error_m: 0.01,
            lost_after_s: 0.003,
        })
    }

    #[test]
    fn lost_only_after_the_error_stays_above_for_the_whole_time() {
        let mut m = monitor();
        // Above for 2 ms, back on the path, then above for 3 ms.
        let errors = [0.0, 0.02, 0.02, 0.02, 0.0, 0.02, 0.02, 0.02, 0.02, 0.0];
        let lost: Vec<bool> = errors
            .iter()
            .enumerate()
            .map(|(k, e)| m.observe(k as f64 * 1e-3, *e))
            .collect();
        assert_eq!(
            lost,
            [false, false, false, false, false, false, false, false, true, true]
        );
        assert_eq!(m.lost_at_s(), Some(8e-3));
    }

    #[test]
    fn unknown_samples_neither_count_nor_break_a_streak() {
        let mut m = monitor();
        assert!(!m.observe(0.0, 0.02));
        assert!(!m.observe(0.001, f64::NAN));
        assert!(!m.observe(0.002, 0.02));
        assert!(m.observe(0.003, 0.02));
        let mut never = monitor();
        for k in 0..100 {
            assert!(!never.observe(k as f64 * 1e-3, f64::NAN));
        }
        assert_eq!(never.lost_at_s(), None);
    }

    #[test]
    fn bad_settings_name_their_field() {
        let bad = TrackingSettings {
            lost_error_m: 0.0,
            ..TrackingSettings::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "lost_error_m");
        let bad = TrackingSettings {
            lost_after_s: f64::NAN,
            ..TrackingSettings::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "lost_after_s");
    }
}
