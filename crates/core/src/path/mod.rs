//! Desired tip paths with analytic position, velocity and acceleration: the
//! planar paths of the SCARA experiment ([`Circle`], [`QuinticLine`]), 3-D
//! tip paths for any serial arm ([`Circle3`] in any plane, [`Line3`]), and
//! joint-space trajectories ([`JointQuintic`], [`JointTrajectory`]).

mod circle;
mod joint;
mod line;
mod space;

pub use circle::Circle;
pub use joint::{JointPath, JointPathError, JointQuintic, JointSample, JointTrajectory};
pub use line::QuinticLine;
pub use space::{Circle3, Line3, PointSample, PoseSample, SpacePath, SpacePathError};

use crate::model::Task2;

/// The desired tip motion at one instant (m, m/s, m/s²).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PathSample {
    /// Desired tip position x_d (m).
    pub position: Task2,
    /// Desired tip velocity xdot_d (m/s).
    pub velocity: Task2,
    /// Desired tip acceleration xdd_d (m/s²).
    pub acceleration: Task2,
}

impl From<PointSample> for PathSample {
    /// The point's motion in the base's x-y plane (its z dropped).
    fn from(p: PointSample) -> Self {
        Self {
            position: p.position.xy(),
            velocity: p.velocity.xy(),
            acceleration: p.acceleration.xy(),
        }
    }
}

impl From<PathSample> for PointSample {
    /// The planar motion as a point's in 3-D, at z = 0.
    fn from(s: PathSample) -> Self {
        let lift = |v: Task2| nalgebra::Vector3::new(v.x, v.y, 0.0);
        Self {
            position: lift(s.position),
            velocity: lift(s.velocity),
            acceleration: lift(s.acceleration),
        }
    }
}

/// A tip path parameterised by time. Implementations are pure and allocation-free.
pub trait Path {
    /// The desired motion at time `t_s` (s) after the path's start. Before 0 and
    /// after `duration_s` the path holds its end points.
    fn sample(&self, t_s: f64) -> PathSample;
    /// How long the path runs (s).
    fn duration_s(&self) -> f64;
}

/// One of the built-in paths, dispatched without a heap allocation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AnyPath {
    /// A circle at constant tip speed.
    Circle(Circle),
    /// A straight line with a quintic time law.
    Line(QuinticLine),
}

impl Path for AnyPath {
    fn sample(&self, t_s: f64) -> PathSample {
        match self {
            Self::Circle(p) => p.sample(t_s),
            Self::Line(p) => p.sample(t_s),
        }
    }

    fn duration_s(&self) -> f64 {
        match self {
            Self::Circle(p) => p.duration_s(),
            Self::Line(p) => p.duration_s(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Velocity and acceleration are the derivatives of position.
    pub(crate) fn check_derivatives(path: &impl Path) {
        let h = 1e-6;
        let n = 200;
        for i in 1..n {
            let t = path.duration_s() * i as f64 / n as f64;
            let s = path.sample(t);
            let dp = (path.sample(t + h).position - path.sample(t - h).position) / (2.0 * h);
            let dv = (path.sample(t + h).velocity - path.sample(t - h).velocity) / (2.0 * h);
            assert!((dp - s.velocity).norm() < 1e-6, "velocity at t={t}");
            assert!((dv - s.acceleration).norm() < 1e-5, "acceleration at t={t}");
        }
    }

    #[test]
    fn both_paths_have_consistent_derivatives() {
        check_derivatives(&AnyPath::Circle(
            Circle::new(Task2::new(0.45, 0.13), 0.03, 0.1902, 0.0, 2.0).unwrap(),
        ));
        check_derivatives(&AnyPath::Line(
            QuinticLine::new(Task2::new(0.45, 0.1), Task2::new(0.3, 0.35), 1.5).unwrap(),
        ));
    }
}
