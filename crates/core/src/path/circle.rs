//! A circle traversed counter-clockwise at constant tip speed (the paper's path).

use super::{Path, PathSample};
use crate::model::Task2;

/// Circle of radius `radius_m` about `center_m`, run counter-clockwise at
/// `speed_m_s` from `start_angle_rad`, for `laps` laps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    center_m: Task2,
    radius_m: f64,
    start_angle_rad: f64,
    /// Angular rate about the centre (rad/s).
    omega_rad_s: f64,
    duration_s: f64,
}

impl Circle {
    /// Builds the circle; `None` unless radius, speed and laps are positive and finite.
    pub fn new(
        center_m: Task2,
        radius_m: f64,
        speed_m_s: f64,
        start_angle_rad: f64,
        laps: f64,
    ) -> Option<Self> {
        let ok = |v: f64| v.is_finite() && v > 0.0;
        let finite_centre = center_m.iter().all(|v| v.is_finite());
        if !(ok(radius_m)
            && ok(speed_m_s)
            && ok(laps)
            && start_angle_rad.is_finite()
            && finite_centre)
        {
            return None;
        }
        let omega_rad_s = speed_m_s / radius_m;
        Some(Self {
            center_m,
            radius_m,
            start_angle_rad,
            omega_rad_s,
            duration_s: laps * std::f64::consts::TAU / omega_rad_s,
        })
    }

    /// Centre (m).
    pub fn center_m(&self) -> Task2 {
        self.center_m
    }

    /// Radius (m).
    pub fn radius_m(&self) -> f64 {
        self.radius_m
    }
}

impl Path for Circle {
    fn sample(&self, t_s: f64) -> PathSample {
        let t = t_s.clamp(0.0, self.duration_s);
        let moving = (0.0..=self.duration_s).contains(&t_s);
        let theta = self.start_angle_rad + self.omega_rad_s * t;
        let (s, c) = theta.sin_cos();
        let r = self.radius_m;
        let w = if moving { self.omega_rad_s } else { 0.0 };
        PathSample {
            position: self.center_m + Task2::new(r * c, r * s),
            velocity: Task2::new(-r * w * s, r * w * c),
            acceleration: Task2::new(-r * w * w * c, -r * w * w * s),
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
    fn paper_circle_starts_at_480_130_mm_and_takes_two_laps_in_1_98_s() {
        let c = Circle::new(Task2::new(0.45, 0.13), 0.03, 0.1902, 0.0, 2.0).unwrap();
        let s = c.sample(0.0);
        assert!((s.position - Task2::new(0.48, 0.13)).norm() < 1e-15);
        assert!((s.velocity - Task2::new(0.0, 0.1902)).norm() < 1e-15);
        assert!((c.duration_s() - 1.98208).abs() < 1e-5);
        assert!((s.acceleration.norm() - 0.1902f64.powi(2) / 0.03).abs() < 1e-12);
    }

    #[test]
    fn bad_circle_is_refused() {
        assert!(Circle::new(Task2::new(0.45, 0.13), 0.0, 0.19, 0.0, 2.0).is_none());
        assert!(Circle::new(Task2::new(0.45, 0.13), 0.03, f64::NAN, 0.0, 2.0).is_none());
    }
}
