//! Joint-space trajectories of an `N`-joint arm: one quintic segment between
//! two joint states, and a multi-segment trajectory through waypoints.

use crate::model::chain::JointVector;

/// The desired joint motion at one instant (rad or m, their rates and
/// accelerations).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointSample<const N: usize> {
    /// Desired joint positions q_d (rad, m).
    pub position: JointVector<N>,
    /// Desired joint rates q̇_d (rad/s, m/s).
    pub velocity: JointVector<N>,
    /// Desired joint accelerations q̈_d (rad/s², m/s²).
    pub acceleration: JointVector<N>,
}

impl<const N: usize> JointSample<N> {
    /// Standing still at `position`.
    pub fn at_rest(position: JointVector<N>) -> Self {
        Self {
            position,
            velocity: JointVector::<N>::zeros(),
            acceleration: JointVector::<N>::zeros(),
        }
    }
}

/// A joint trajectory parameterised by time. Pure and allocation-free.
pub trait JointPath<const N: usize> {
    /// The desired joint motion at `t_s` (s) after the start; before 0 and
    /// after [`JointPath::duration_s`] the trajectory rests at its end points.
    fn sample(&self, t_s: f64) -> JointSample<N>;
    /// How long the trajectory runs (s).
    fn duration_s(&self) -> f64;
}

/// Why a joint trajectory cannot be built.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum JointPathError {
    /// A waypoint, velocity or acceleration is not finite.
    NotFinite,
    /// Segment `segment`'s duration is not a finite number > 0 (s).
    BadDuration {
        /// Which segment (0-based).
        segment: usize,
        /// The duration given (s).
        duration_s: f64,
    },
    /// The waypoints do not match the durations (one more waypoint than
    /// durations, at least two), or there are more segments than the
    /// trajectory's capacity.
    BadCount {
        /// Waypoints given.
        waypoints: usize,
        /// Durations given.
        durations: usize,
        /// Largest number of segments the trajectory holds.
        capacity: usize,
    },
}

impl std::fmt::Display for JointPathError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NotFinite => write!(
                f,
                "a joint waypoint, velocity or acceleration is not finite"
            ),
            Self::BadDuration {
                segment,
                duration_s,
            } => write!(
                f,
                "segment {segment}: duration {duration_s:?} s must be a finite number > 0"
            ),
            Self::BadCount {
                waypoints,
                durations,
                capacity,
            } => write!(
                f,
                "{waypoints} waypoints and {durations} durations: need one more waypoint than \
                 durations, and 1 to {capacity} segments"
            ),
        }
    }
}

impl std::error::Error for JointPathError {}

/// A quintic polynomial per joint from `(q0, q̇0, q̈0)` at t = 0 to
/// `(q1, q̇1, q̈1)` at t = T: position, velocity and acceleration are
/// continuous at both ends. Outside `[0, T]` it rests at the end point
/// (velocity and acceleration zero).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointQuintic<const N: usize> {
    /// Coefficients c0..c5 of `q(t) = Σ c_k t^k` per joint.
    coefficients: [JointVector<N>; 6],
    /// The end position exactly (the polynomial reaches it to rounding).
    end: JointVector<N>,
    duration_s: f64,
}

impl<const N: usize> JointQuintic<N> {
    /// The quintic between two joint states `start` and `end` in `duration_s`.
    pub fn new(
        start: &JointSample<N>,
        end: &JointSample<N>,
        duration_s: f64,
    ) -> Result<Self, JointPathError> {
        let finite = [start, end].iter().all(|s| {
            s.position
                .iter()
                .chain(s.velocity.iter())
                .chain(s.acceleration.iter())
                .all(|v| v.is_finite())
        });
        if !finite {
            return Err(JointPathError::NotFinite);
        }
        if !(duration_s.is_finite() && duration_s > 0.0) {
            return Err(JointPathError::BadDuration {
                segment: 0,
                duration_s,
            });
        }
        let t = duration_s;
        let (t2, t3) = (t * t, t * t * t);
        let h = end.position - start.position;
        let (v0, v1) = (start.velocity, end.velocity);
        let (a0, a1) = (start.acceleration, end.acceleration);
        let c3 = (h * 20.0 - (v1 * 8.0 + v0 * 12.0) * t - (a0 * 3.0 - a1) * t2) / (2.0 * t3);
        let c4 =
            (h * -30.0 + (v1 * 14.0 + v0 * 16.0) * t + (a0 * 3.0 - a1 * 2.0) * t2) / (2.0 * t3 * t);
        let c5 = (h * 12.0 - (v1 + v0) * (6.0 * t) + (a1 - a0) * t2) / (2.0 * t3 * t2);
        Ok(Self {
            coefficients: [start.position, v0, a0 * 0.5, c3, c4, c5],
            end: end.position,
            duration_s,
        })
    }

    /// Rest to rest from `start` to `end` (rad, m) in `duration_s`.
    pub fn rest_to_rest(
        start: JointVector<N>,
        end: JointVector<N>,
        duration_s: f64,
    ) -> Result<Self, JointPathError> {
        Self::new(
            &JointSample::at_rest(start),
            &JointSample::at_rest(end),
            duration_s,
        )
    }

    /// The polynomial at `t` (s) inside `[0, T]`.
    fn evaluate(&self, t: f64) -> JointSample<N> {
        let c = &self.coefficients;
        let position = c[0] + (c[1] + (c[2] + (c[3] + (c[4] + c[5] * t) * t) * t) * t) * t;
        let velocity =
            c[1] + (c[2] * 2.0 + (c[3] * 3.0 + (c[4] * 4.0 + c[5] * (5.0 * t)) * t) * t) * t;
        let acceleration = c[2] * 2.0 + (c[3] * 6.0 + (c[4] * 12.0 + c[5] * (20.0 * t)) * t) * t;
        JointSample {
            position,
            velocity,
            acceleration,
        }
    }
}

impl<const N: usize> JointPath<N> for JointQuintic<N> {
    fn sample(&self, t_s: f64) -> JointSample<N> {
        if t_s < 0.0 {
            JointSample::at_rest(self.coefficients[0])
        } else if t_s > self.duration_s {
            JointSample::at_rest(self.end)
        } else {
            self.evaluate(t_s)
        }
    }

    fn duration_s(&self) -> f64 {
        self.duration_s
    }
}

/// Up to `S` quintic segments through waypoints, at rest at the first and
/// the last. At an intermediate waypoint each joint passes with the mean of
/// the two neighbouring segments' average rates when they have the same
/// sign, and stops (rate 0) when they do not or either is zero, so no joint
/// overshoots a waypoint; the acceleration there is 0. Position, velocity
/// and acceleration are continuous throughout.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointTrajectory<const N: usize, const S: usize> {
    segments: [JointQuintic<N>; S],
    /// Start time of each segment (s).
    starts_s: [f64; S],
    count: usize,
    duration_s: f64,
}

impl<const N: usize, const S: usize> JointTrajectory<N, S> {
    /// The trajectory through `waypoints` (rad, m), segment `i` taking
    /// `durations_s[i]` (s). Built once, before a run (the slices are read,
    /// nothing is kept of them).
    pub fn through(
        waypoints: &[JointVector<N>],
        durations_s: &[f64],
    ) -> Result<Self, JointPathError> {
        let count = durations_s.len();
        if waypoints.len() != count + 1 || count == 0 || count > S {
            return Err(JointPathError::BadCount {
                waypoints: waypoints.len(),
                durations: count,
                capacity: S,
            });
        }
        if !waypoints.iter().all(|w| w.iter().all(|v| v.is_finite())) {
            return Err(JointPathError::NotFinite);
        }
        for (segment, &duration_s) in durations_s.iter().enumerate() {
            if !(duration_s.is_finite() && duration_s > 0.0) {
                return Err(JointPathError::BadDuration {
                    segment,
                    duration_s,
                });
            }
        }
        let slope = |i: usize| (waypoints[i + 1] - waypoints[i]) / durations_s[i];
        let via_velocity = |k: usize| -> JointVector<N> {
            if k == 0 || k == count {
                return JointVector::<N>::zeros();
            }
            let (before, after) = (slope(k - 1), slope(k));
            JointVector::<N>::from_fn(|j, _| {
                if before[j] * after[j] > 0.0 {
                    0.5 * (before[j] + after[j])
                } else {
                    0.0
                }
            })
        };
        let placeholder = JointQuintic::rest_to_rest(waypoints[0], waypoints[0], 1.0)?;
        let mut segments = [placeholder; S];
        let mut starts_s = [0.0; S];
        let mut t = 0.0;
        for i in 0..count {
            let from = JointSample {
                velocity: via_velocity(i),
                ..JointSample::at_rest(waypoints[i])
            };
            let to = JointSample {
                velocity: via_velocity(i + 1),
                ..JointSample::at_rest(waypoints[i + 1])
            };
            segments[i] = JointQuintic::new(&from, &to, durations_s[i]).map_err(|e| match e {
                JointPathError::BadDuration { duration_s, .. } => JointPathError::BadDuration {
                    segment: i,
                    duration_s,
                },
                other => other,
            })?;
            starts_s[i] = t;
            t += durations_s[i];
        }
        Ok(Self {
            segments,
            starts_s,
            count,
            duration_s: t,
        })
    }

    /// Number of segments.
    pub fn segment_count(&self) -> usize {
        self.count
    }
}

impl<const N: usize, const S: usize> JointPath<N> for JointTrajectory<N, S> {
    fn sample(&self, t_s: f64) -> JointSample<N> {
        let last = self.count - 1;
        if t_s > self.duration_s {
            return self.segments[last].sample(f64::INFINITY);
        }
        let i = (0..last)
            .find(|&i| t_s < self.starts_s[i + 1])
            .unwrap_or(last);
        self.segments[i].sample(t_s - self.starts_s[i])
    }

    fn duration_s(&self) -> f64 {
        self.duration_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn check_derivatives<const N: usize>(path: &impl JointPath<N>) {
        let h = 1e-6;
        for i in 1..400 {
            let t = path.duration_s() * i as f64 / 400.0;
            let s = path.sample(t);
            let (before, after) = (path.sample(t - h), path.sample(t + h));
            let dp = (after.position - before.position) / (2.0 * h);
            let dv = (after.velocity - before.velocity) / (2.0 * h);
            assert!((dp - s.velocity).norm() < 1e-6, "velocity at t = {t}");
            assert!(
                (dv - s.acceleration).norm() < 1e-4,
                "acceleration at t = {t}"
            );
        }
    }

    #[test]
    fn a_quintic_meets_its_boundary_states_and_is_consistent_in_between() {
        let start = JointSample {
            position: Vector3::new(0.1, -0.4, 1.0),
            velocity: Vector3::new(0.5, 0.0, -0.2),
            acceleration: Vector3::new(0.0, 1.0, 0.3),
        };
        let end = JointSample {
            position: Vector3::new(-0.7, 0.4, 1.2),
            velocity: Vector3::new(0.0, 0.3, 0.1),
            acceleration: Vector3::new(-2.0, 0.0, 0.5),
        };
        let quintic = JointQuintic::new(&start, &end, 1.7).unwrap();
        let at = |t: f64| quintic.evaluate(t);
        for (got, want) in [(at(0.0), start), (at(1.7), end)] {
            assert!((got.position - want.position).norm() < 1e-12);
            assert!((got.velocity - want.velocity).norm() < 1e-12);
            assert!((got.acceleration - want.acceleration).norm() < 1e-11);
        }
        check_derivatives(&quintic);
        assert_eq!(quintic.sample(9.0), JointSample::at_rest(end.position));
        assert_eq!(quintic.sample(-1.0), JointSample::at_rest(start.position));
    }

    #[test]
    fn a_multi_segment_trajectory_passes_its_waypoints_smoothly_without_overshoot() {
        let waypoints = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.5, -0.5),
            Vector3::new(2.0, 0.2, -0.5),
            Vector3::new(1.0, 0.2, 0.5),
        ];
        let durations = [1.0, 0.8, 1.5];
        let path = JointTrajectory::<3, 4>::through(&waypoints, &durations).unwrap();
        assert_eq!(path.segment_count(), 3);
        assert!((path.duration_s() - 3.3).abs() < 1e-15);
        let mut t = 0.0;
        for (k, w) in waypoints.iter().enumerate() {
            assert!((path.sample(t).position - w).norm() < 1e-12, "waypoint {k}");
            if k < durations.len() {
                t += durations[k];
            }
        }
        // Joint 0 keeps moving through waypoint 1 (slopes 1 and 1.25 rad/s);
        // joint 1 reverses there and stops; joint 2 has a zero slope after it.
        let via = path.sample(1.0);
        assert!((via.velocity - Vector3::new(1.125, 0.0, 0.0)).norm() < 1e-12);
        check_derivatives(&path);
        let end = path.sample(10.0);
        assert_eq!(end, JointSample::at_rest(waypoints[3]));
        // Joint 1 never leaves [0, 0.5] (no overshoot at its stop).
        for i in 0..=330 {
            let q1 = path.sample(i as f64 * 0.01).position[1];
            assert!((-1e-12..=0.5 + 1e-12).contains(&q1), "q1 = {q1}");
        }
    }

    #[test]
    fn bad_trajectories_are_refused_with_the_reason() {
        let w = [Vector3::zeros(), Vector3::new(1.0, 0.0, 0.0)];
        assert_eq!(
            JointTrajectory::<3, 4>::through(&w, &[1.0, 1.0]).unwrap_err(),
            JointPathError::BadCount {
                waypoints: 2,
                durations: 2,
                capacity: 4
            }
        );
        assert!(matches!(
            JointTrajectory::<3, 4>::through(&w, &[f64::NAN]),
            Err(JointPathError::BadDuration { segment: 0, duration_s }) if duration_s.is_nan()
        ));
        assert!(matches!(
            JointTrajectory::<3, 4>::through(&w, &[0.0]),
            Err(JointPathError::BadDuration { segment: 0, .. })
        ));
        let nan = [Vector3::zeros(), Vector3::new(f64::NAN, 0.0, 0.0)];
        assert_eq!(
            JointTrajectory::<3, 4>::through(&nan, &[1.0]).unwrap_err(),
            JointPathError::NotFinite
        );
        let too_many = [Vector3::zeros(); 6];
        assert!(matches!(
            JointTrajectory::<3, 4>::through(&too_many, &[1.0; 5]),
            Err(JointPathError::BadCount { capacity: 4, .. })
        ));
    }
}
