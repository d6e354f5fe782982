//! Tip paths in 3-D space: a straight line with a quintic time law and a
//! circle in any plane, and the 6-D pose sample (the paths' point with an
//! orientation) that a pose task follows.

use nalgebra::{Unit, UnitQuaternion, Vector3};

/// The desired motion of a point in 3-D (m, m/s, m/s², base frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointSample {
    /// Desired position (m).
    pub position: Vector3<f64>,
    /// Desired velocity (m/s).
    pub velocity: Vector3<f64>,
    /// Desired acceleration (m/s²).
    pub acceleration: Vector3<f64>,
}

/// The desired pose of the tip frame: its origin's motion and its
/// orientation with angular velocity and acceleration (base frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseSample {
    /// The motion of the tip frame's origin.
    pub point: PointSample,
    /// Desired orientation of the tip frame in the base frame.
    pub orientation: UnitQuaternion<f64>,
    /// Desired angular velocity (rad/s).
    pub angular_velocity: Vector3<f64>,
    /// Desired angular acceleration (rad/s²).
    pub angular_acceleration: Vector3<f64>,
}

impl PoseSample {
    /// `point` with the tip held at a fixed `orientation`.
    pub fn fixed_orientation(point: PointSample, orientation: UnitQuaternion<f64>) -> Self {
        Self {
            point,
            orientation,
            angular_velocity: Vector3::zeros(),
            angular_acceleration: Vector3::zeros(),
        }
    }
}

/// A 3-D tip path parameterised by time. Pure and allocation-free.
pub trait SpacePath {
    /// The desired motion at `t_s` (s) after the start; before 0 and after
    /// [`SpacePath::duration_s`] the path rests at its end points.
    fn sample(&self, t_s: f64) -> PointSample;
    /// How long the path runs (s).
    fn duration_s(&self) -> f64;
}

/// Why a 3-D path cannot be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpacePathError {
    /// A point or direction is not finite.
    NotFinite,
    /// Radius, speed, laps or duration is not a finite number > 0.
    NotPositive {
        /// Which value: `radius_m`, `speed_m_s`, `laps` or `duration_s`.
        field: &'static str,
    },
    /// The circle's normal is zero, or its start direction is parallel to it.
    NoPlane,
}

impl std::fmt::Display for SpacePathError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NotFinite => write!(f, "a point or direction of the path is not finite"),
            Self::NotPositive { field } => write!(f, "{field} must be a finite number > 0"),
            Self::NoPlane => write!(
                f,
                "the circle's normal is zero or its start direction is parallel to it"
            ),
        }
    }
}

impl std::error::Error for SpacePathError {}

fn finite(v: &Vector3<f64>) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn positive(field: &'static str, v: f64) -> Result<f64, SpacePathError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(SpacePathError::NotPositive { field })
    }
}

/// A straight segment in 3-D from `start_m` to `end_m` in `duration_s` with
/// the minimum-jerk time law s(u) = 10u³ − 15u⁴ + 6u⁵: at rest at both ends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Line3 {
    start_m: Vector3<f64>,
    end_m: Vector3<f64>,
    duration_s: f64,
}

impl Line3 {
    /// The line; the points must be finite and the duration > 0 (s).
    pub fn new(
        start_m: Vector3<f64>,
        end_m: Vector3<f64>,
        duration_s: f64,
    ) -> Result<Self, SpacePathError> {
        if !(finite(&start_m) && finite(&end_m)) {
            return Err(SpacePathError::NotFinite);
        }
        Ok(Self {
            start_m,
            end_m,
            duration_s: positive("duration_s", duration_s)?,
        })
    }
}

impl SpacePath for Line3 {
    fn sample(&self, t_s: f64) -> PointSample {
        let big_t = self.duration_s;
        let u = (t_s / big_t).clamp(0.0, 1.0);
        let s = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
        let ds = 30.0 * u * u * (1.0 - u) * (1.0 - u) / big_t;
        let dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (big_t * big_t);
        let d = self.end_m - self.start_m;
        PointSample {
            position: self.start_m + d * s,
            velocity: d * ds,
            acceleration: d * dds,
        }
    }

    fn duration_s(&self) -> f64 {
        self.duration_s
    }
}

/// A circle of radius `radius_m` about `center_m` in the plane normal to
/// `normal`, run at constant speed counter-clockwise about the normal (right
/// hand), starting at `center + radius · u` where `u` is the start direction
/// projected into the plane. With normal z and start direction x this is
/// the paper's planar [`Circle`](super::Circle).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle3 {
    center_m: Vector3<f64>,
    radius_m: f64,
    /// Unit vector from the centre to the start point.
    u: Vector3<f64>,
    /// Unit vector a quarter turn further on (normal × u).
    v: Vector3<f64>,
    /// Angular rate about the centre (rad/s).
    omega_rad_s: f64,
    duration_s: f64,
}

impl Circle3 {
    /// The circle; radius (m), speed (m/s) and laps must be > 0, the start
    /// direction must not be parallel to the normal.
    pub fn new(
        center_m: Vector3<f64>,
        radius_m: f64,
        speed_m_s: f64,
        laps: f64,
        normal: Vector3<f64>,
        start_direction: Vector3<f64>,
    ) -> Result<Self, SpacePathError> {
        if !(finite(&center_m) && finite(&normal) && finite(&start_direction)) {
            return Err(SpacePathError::NotFinite);
        }
        let radius_m = positive("radius_m", radius_m)?;
        let speed_m_s = positive("speed_m_s", speed_m_s)?;
        let laps = positive("laps", laps)?;
        let n = Unit::try_new(normal, 1e-12).ok_or(SpacePathError::NoPlane)?;
        let in_plane = start_direction - n.into_inner() * n.dot(&start_direction);
        let u = Unit::try_new(in_plane, 1e-12 * start_direction.norm().max(1e-300))
            .ok_or(SpacePathError::NoPlane)?
            .into_inner();
        let omega_rad_s = speed_m_s / radius_m;
        Ok(Self {
            center_m,
            radius_m,
            u,
            v: n.cross(&u),
            omega_rad_s,
            duration_s: laps * std::f64::consts::TAU / omega_rad_s,
        })
    }

    /// Centre (m).
    pub fn center_m(&self) -> Vector3<f64> {
        self.center_m
    }

    /// Radius (m).
    pub fn radius_m(&self) -> f64 {
        self.radius_m
    }
}

impl SpacePath for Circle3 {
    fn sample(&self, t_s: f64) -> PointSample {
        let t = t_s.clamp(0.0, self.duration_s);
        let moving = (0.0..=self.duration_s).contains(&t_s);
        let (s, c) = (self.omega_rad_s * t).sin_cos();
        let r = self.radius_m;
        let w = if moving { self.omega_rad_s } else { 0.0 };
        let radial = self.u * c + self.v * s;
        let tangential = self.v * c - self.u * s;
        PointSample {
            position: self.center_m + radial * r,
            velocity: tangential * (r * w),
            acceleration: radial * (-r * w * w),
        }
    }

    fn duration_s(&self) -> f64 {
        self.duration_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Task2;
    use crate::path::{Circle, Path};

    fn check_derivatives(path: &impl SpacePath) {
        let h = 1e-6;
        for i in 1..200 {
            let t = path.duration_s() * i as f64 / 200.0;
            let s = path.sample(t);
            let (before, after) = (path.sample(t - h), path.sample(t + h));
            let dp = (after.position - before.position) / (2.0 * h);
            let dv = (after.velocity - before.velocity) / (2.0 * h);
            assert!((dp - s.velocity).norm() < 1e-6, "velocity at t = {t}");
            assert!(
                (dv - s.acceleration).norm() < 1e-5,
                "acceleration at t = {t}"
            );
        }
    }

    #[test]
    fn a_circle_in_the_xy_plane_is_the_papers_planar_circle() {
        let planar = Circle::new(Task2::new(0.45, 0.13), 0.03, 0.1902, 0.0, 2.0).unwrap();
        let spatial = Circle3::new(
            Vector3::new(0.45, 0.13, 0.2),
            0.03,
            0.1902,
            2.0,
            Vector3::z(),
            Vector3::x(),
        )
        .unwrap();
        assert!((spatial.duration_s() - planar.duration_s()).abs() < 1e-15);
        for i in 0..=100 {
            let t = 2.1 * i as f64 / 100.0;
            let (a, b) = (planar.sample(t), spatial.sample(t));
            assert!((b.position.xy() - a.position).norm() < 1e-15);
            assert!((b.velocity.xy() - a.velocity).norm() < 1e-15);
            assert!((b.acceleration.xy() - a.acceleration).norm() < 1e-14);
            assert_eq!(
                (b.position.z, b.velocity.z, b.acceleration.z),
                (0.2, 0.0, 0.0)
            );
        }
    }

    #[test]
    fn a_tilted_circle_stays_in_its_plane_at_its_radius_and_speed() {
        let normal = Vector3::new(1.0, -0.5, 2.0);
        let centre = Vector3::new(0.5, 0.0, 0.4);
        let c = Circle3::new(centre, 0.1, 0.5, 1.0, normal, Vector3::new(0.0, 1.0, 0.0)).unwrap();
        let n = normal.normalize();
        for i in 0..=50 {
            let s = c.sample(c.duration_s() * i as f64 / 50.0);
            let radial = s.position - centre;
            assert!((radial.norm() - 0.1).abs() < 1e-15);
            assert!(radial.dot(&n).abs() < 1e-15);
            assert!((s.velocity.norm() - 0.5).abs() < 1e-14);
            // Counter-clockwise about the normal.
            assert!(radial.cross(&s.velocity).dot(&n) > 0.0);
        }
        check_derivatives(&c);
        assert_eq!(c.sample(99.0).velocity, Vector3::zeros());
    }

    #[test]
    fn a_3d_line_is_rest_to_rest_and_consistent() {
        let l = Line3::new(
            Vector3::new(0.3, 0.1, 0.5),
            Vector3::new(0.5, -0.2, 0.3),
            1.5,
        )
        .unwrap();
        for t in [0.0, 1.5, 4.0] {
            let s = l.sample(t);
            assert!(s.velocity.norm() < 1e-15 && s.acceleration.norm() < 1e-15);
        }
        assert!((l.sample(0.75).position - Vector3::new(0.4, -0.05, 0.4)).norm() < 1e-15);
        check_derivatives(&l);
    }

    #[test]
    fn bad_3d_paths_are_refused_with_the_reason() {
        let o = Vector3::zeros();
        assert_eq!(
            Circle3::new(o, 0.0, 0.5, 1.0, Vector3::z(), Vector3::x()),
            Err(SpacePathError::NotPositive { field: "radius_m" })
        );
        assert_eq!(
            Circle3::new(o, 0.1, 0.5, 1.0, Vector3::z(), Vector3::z() * 3.0),
            Err(SpacePathError::NoPlane)
        );
        assert_eq!(
            Circle3::new(o, 0.1, 0.5, 1.0, o, Vector3::x()),
            Err(SpacePathError::NoPlane)
        );
        assert_eq!(
            Line3::new(o, Vector3::new(f64::NAN, 0.0, 0.0), 1.0),
            Err(SpacePathError::NotFinite)
        );
        assert_eq!(
            Line3::new(o, o, -1.0),
            Err(SpacePathError::NotPositive {
                field: "duration_s"
            })
        );
    }
}
