//! A straight line with a quintic (minimum-jerk) time law: rest to rest.

use super::{Path, PathSample};
use crate::model::Task2;

/// Straight segment from `start_m` to `end_m` in `duration_s`, with
/// s(u) = 10u³ − 15u⁴ + 6u⁵ so velocity and acceleration are zero at both ends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuinticLine {
    start_m: Task2,
    end_m: Task2,
    duration_s: f64,
}

impl QuinticLine {
    /// Builds the line; `None` unless the duration is positive and the points finite.
    pub fn new(start_m: Task2, end_m: Task2, duration_s: f64) -> Option<Self> {
        let finite = start_m.iter().chain(end_m.iter()).all(|v| v.is_finite());
        (finite && duration_s.is_finite() && duration_s > 0.0).then_some(Self {
            start_m,
            end_m,
            duration_s,
        })
    }

    /// Start point (m).
    pub fn start_m(&self) -> Task2 {
        self.start_m
    }

    /// End point (m).
    pub fn end_m(&self) -> Task2 {
        self.end_m
    }
}

impl Path for QuinticLine {
    fn sample(&self, t_s: f64) -> PathSample {
        let big_t = self.duration_s;
        let u = (t_s / big_t).clamp(0.0, 1.0);
        let (u2, u3) = (u * u, u * u * u);
        let s = u3 * (10.0 - 15.0 * u + 6.0 * u2);
        let ds = 30.0 * u2 * (1.0 - u) * (1.0 - u) / big_t;
        let dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (big_t * big_t);
        let d = self.end_m - self.start_m;
        PathSample {
            position: self.start_m + d * s,
            velocity: d * ds,
            acceleration: d * dds,
        }
    }

    fn duration_s(&self) -> f64 {
        self.duration_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_is_rest_to_rest() {
        let l = QuinticLine::new(Task2::new(0.4, 0.1), Task2::new(0.3, 0.3), 2.0).unwrap();
        for t in [0.0, 2.0, 5.0] {
            let s = l.sample(t);
            assert!(s.velocity.norm() < 1e-15 && s.acceleration.norm() < 1e-15);
        }
        assert!((l.sample(2.0).position - Task2::new(0.3, 0.3)).norm() < 1e-15);
        assert!((l.sample(1.0).position - Task2::new(0.35, 0.2)).norm() < 1e-15);
    }
}
