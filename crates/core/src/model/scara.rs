//! SCARA dynamics in closed form, with kinematics and a damped inverse Jacobian.

use super::{Joint2, Mat2, Task2};
use serde::{Deserialize, Serialize};

/// Physical parameters of the arm (paper Table 1 by default).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScaraParams {
    /// Mass of link 1, a uniform rod (kg).
    pub m1_kg: f64,
    /// Mass of link 2, a uniform rod (kg).
    pub m2_kg: f64,
    /// Tool or payload point mass at the tip (kg).
    pub mt_kg: f64,
    /// Length of link 1 (m).
    pub l1_m: f64,
    /// Length of link 2 (m).
    pub l2_m: f64,
}

impl Default for ScaraParams {
    fn default() -> Self {
        Self::PAPER
    }
}

/// Link masses an arm may have (kg): from a gram to ten tonnes.
pub const LINK_MASS_RANGE_KG: (f64, f64) = (1e-3, 1e4);
/// Payloads an arm may carry (kg): none up to ten tonnes.
pub const PAYLOAD_RANGE_KG: (f64, f64) = (0.0, 1e4);
/// Link lengths an arm may have (m): from a millimetre to ten metres.
pub const LINK_LENGTH_RANGE_M: (f64, f64) = (1e-3, 10.0);

/// A parameter outside the range an arm may have ([`LINK_MASS_RANGE_KG`],
/// [`PAYLOAD_RANGE_KG`], [`LINK_LENGTH_RANGE_M`]), or not finite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScaraParamsError {
    /// Which parameter.
    pub name: &'static str,
    /// The value given.
    pub value: f64,
}

impl ScaraParamsError {
    /// The allowed range of the parameter and its unit.
    pub fn range(&self) -> ((f64, f64), &'static str) {
        match self.name {
            "mt_kg" => (PAYLOAD_RANGE_KG, "kg"),
            "l1_m" | "l2_m" => (LINK_LENGTH_RANGE_M, "m"),
            _ => (LINK_MASS_RANGE_KG, "kg"),
        }
    }
}

impl std::fmt::Display for ScaraParamsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let ((lo, hi), unit) = self.range();
        write!(
            f,
            "{} = {:?} must be a finite number from {lo:?} to {hi:?} {unit}",
            self.name, self.value
        )
    }
}

impl std::error::Error for ScaraParamsError {}

impl ScaraParams {
    /// The paper's arm: m1 = 2.7 kg, m2 = 1.7 kg, mt = 0.6 kg, l1 = 0.4 m, l2 = 0.3 m.
    pub const PAPER: Self = Self {
        m1_kg: 2.7,
        m2_kg: 1.7,
        mt_kg: 0.6,
        l1_m: 0.4,
        l2_m: 0.3,
    };

    /// Checks every parameter against the range an arm may have: link masses
    /// [`LINK_MASS_RANGE_KG`], the payload [`PAYLOAD_RANGE_KG`], link lengths
    /// [`LINK_LENGTH_RANGE_M`] (NaN and infinities fail).
    pub fn validate(&self) -> Result<(), ScaraParamsError> {
        let params = [
            ("m1_kg", self.m1_kg),
            ("m2_kg", self.m2_kg),
            ("mt_kg", self.mt_kg),
            ("l1_m", self.l1_m),
            ("l2_m", self.l2_m),
        ];
        for (name, value) in params {
            let error = ScaraParamsError { name, value };
            let ((lo, hi), _) = error.range();
            if !(value.is_finite() && value >= lo && value <= hi) {
                return Err(error);
            }
        }
        Ok(())
    }

    /// The same arm with every mass scaled by `factor` (lengths are kept: the
    /// controller measures the geometry, it guesses the inertia).
    pub fn with_masses_scaled(&self, factor: f64) -> Self {
        Self {
            m1_kg: self.m1_kg * factor,
            m2_kg: self.m2_kg * factor,
            mt_kg: self.mt_kg * factor,
            ..*self
        }
    }
}

/// Which of the two inverse-kinematics solutions to take.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Elbow {
    /// q2 in (0, pi): the paper scenario's branch.
    #[default]
    Positive,
    /// q2 in (-pi, 0): the mirrored branch.
    Negative,
}

/// A tip position the arm cannot reach.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InverseKinematicsError {
    /// Distance of the point from the base (m).
    pub distance_m: f64,
    /// Smallest reachable distance |l1 - l2| (m).
    pub min_reach_m: f64,
    /// Largest reachable distance l1 + l2 (m).
    pub max_reach_m: f64,
}

impl std::fmt::Display for InverseKinematicsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "point at {:.4} m from the base is outside the arm's reach [{:.4}, {:.4}] m",
            self.distance_m, self.min_reach_m, self.max_reach_m
        )
    }
}

impl std::error::Error for InverseKinematicsError {}

/// The arm's model: closed-form dynamics `tau = M(q) qdd + c(q, qd)` and kinematics.
///
/// With c2 = cos q2, s2 = sin q2:
/// `M11 = m1 l1²/3 + m2 (l1² + l2²/3 + l1 l2 c2) + mt (l1² + l2² + 2 l1 l2 c2)`,
/// `M12 = m2 (l2²/3 + l1 l2 c2 / 2) + mt (l2² + l1 l2 c2)`,
/// `M22 = m2 l2²/3 + mt l2²`, `g = (m2/2 + mt) l1 l2 s2`,
/// `c = (-g (2 qd1 qd2 + qd2²), g qd1²)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scara {
    params: ScaraParams,
    /// Constant part of M11 (kg·m²).
    a11: f64,
    /// Coefficient of cos q2 in M11 (kg·m²).
    b11: f64,
    /// Constant part of M12 (kg·m²).
    a12: f64,
    /// Coefficient of cos q2 in M12 (kg·m²).
    b12: f64,
    /// M22 (kg·m²).
    m22: f64,
    /// Coefficient of sin q2 in the Coriolis/centripetal terms (kg·m²).
    g: f64,
}

impl Scara {
    /// Builds the model from validated parameters.
    pub fn new(params: ScaraParams) -> Result<Self, ScaraParamsError> {
        params.validate()?;
        let ScaraParams {
            m1_kg: m1,
            m2_kg: m2,
            mt_kg: mt,
            l1_m: l1,
            l2_m: l2,
        } = params;
        Ok(Self {
            params,
            a11: m1 * l1 * l1 / 3.0 + m2 * (l1 * l1 + l2 * l2 / 3.0) + mt * (l1 * l1 + l2 * l2),
            b11: m2 * l1 * l2 + 2.0 * mt * l1 * l2,
            a12: m2 * l2 * l2 / 3.0 + mt * l2 * l2,
            b12: m2 * l1 * l2 / 2.0 + mt * l1 * l2,
            m22: m2 * l2 * l2 / 3.0 + mt * l2 * l2,
            g: (m2 / 2.0 + mt) * l1 * l2,
        })
    }

    /// The parameters this model was built from.
    pub fn params(&self) -> &ScaraParams {
        &self.params
    }

    /// `(b11, b12, g)`: the coefficients of cos q2 in M11 and M12 and of
    /// sin q2 in the velocity products (kg·m²), for the derivatives.
    pub(crate) fn coefficients(&self) -> (f64, f64, f64) {
        (self.b11, self.b12, self.g)
    }

    /// Mass matrix M(q) (kg·m²), symmetric positive definite.
    pub fn mass_matrix(&self, q: &Joint2) -> Mat2 {
        let c2 = q[1].cos();
        let m11 = self.a11 + self.b11 * c2;
        let m12 = self.a12 + self.b12 * c2;
        Mat2::new(m11, m12, m12, self.m22)
    }

    /// Coriolis and centripetal torque c(q, qd) (N·m).
    pub fn bias(&self, q: &Joint2, qd: &Joint2) -> Joint2 {
        let g = self.g * q[1].sin();
        Joint2::new(
            -g * (2.0 * qd[0] * qd[1] + qd[1] * qd[1]),
            g * qd[0] * qd[0],
        )
    }

    /// Coriolis matrix C(q, qd) with c = C qd, chosen so that Mdot - 2C is skew-symmetric.
    pub fn coriolis_matrix(&self, q: &Joint2, qd: &Joint2) -> Mat2 {
        let g = self.g * q[1].sin();
        Mat2::new(-g * qd[1], -g * (qd[0] + qd[1]), g * qd[0], 0.0)
    }

    /// Forward dynamics: joint acceleration qdd (rad/s²) under torque `tau` (N·m).
    pub fn forward_dynamics(&self, q: &Joint2, qd: &Joint2, tau: &Joint2) -> Joint2 {
        solve2(&self.mass_matrix(q), &(tau - self.bias(q, qd)))
    }

    /// Inverse dynamics: torque (N·m) that produces `qdd` (rad/s²).
    pub fn inverse_dynamics(&self, q: &Joint2, qd: &Joint2, qdd: &Joint2) -> Joint2 {
        self.mass_matrix(q) * qdd + self.bias(q, qd)
    }

    /// Kinetic energy 1/2 qd' M qd (J).
    pub fn kinetic_energy(&self, q: &Joint2, qd: &Joint2) -> f64 {
        0.5 * qd.dot(&(self.mass_matrix(q) * qd))
    }

    /// Tip position (m) from joint angles.
    pub fn forward_kinematics(&self, q: &Joint2) -> Task2 {
        let (l1, l2) = (self.params.l1_m, self.params.l2_m);
        let q12 = q[0] + q[1];
        Task2::new(
            l1 * q[0].cos() + l2 * q12.cos(),
            l1 * q[0].sin() + l2 * q12.sin(),
        )
    }

    /// Jacobian J(q) = d x / d q (m/rad).
    pub fn jacobian(&self, q: &Joint2) -> Mat2 {
        let (l1, l2) = (self.params.l1_m, self.params.l2_m);
        let q12 = q[0] + q[1];
        let (s1, c1) = q[0].sin_cos();
        let (s12, c12) = q12.sin_cos();
        Mat2::new(-l1 * s1 - l2 * s12, -l2 * s12, l1 * c1 + l2 * c12, l2 * c12)
    }

    /// Tip velocity J(q) qd (m/s).
    pub fn tip_velocity(&self, q: &Joint2, qd: &Joint2) -> Task2 {
        self.jacobian(q) * qd
    }

    /// The velocity-product term Jdot(q, qd) qd of the tip acceleration (m/s²).
    pub fn jdot_qdot(&self, q: &Joint2, qd: &Joint2) -> Task2 {
        let (l1, l2) = (self.params.l1_m, self.params.l2_m);
        let q12 = q[0] + q[1];
        let w1 = qd[0];
        let w12 = qd[0] + qd[1];
        Task2::new(
            -l1 * q[0].cos() * w1 * w1 - l2 * q12.cos() * w12 * w12,
            -l1 * q[0].sin() * w1 * w1 - l2 * q12.sin() * w12 * w12,
        )
    }

    /// |sin q2|: the Jacobian's determinant over l1 l2; 0 at the stretched and
    /// folded singularities, 1 with the elbow at a right angle.
    pub fn manipulability(&self, q: &Joint2) -> f64 {
        q[1].sin().abs()
    }

    /// Inverse kinematics on the chosen elbow branch.
    pub fn inverse_kinematics(
        &self,
        tip: &Task2,
        elbow: Elbow,
    ) -> Result<Joint2, InverseKinematicsError> {
        let (l1, l2) = (self.params.l1_m, self.params.l2_m);
        let r2 = tip.norm_squared();
        let cos_q2 = (r2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2);
        if !(cos_q2.is_finite() && (-1.0..=1.0).contains(&cos_q2)) {
            return Err(InverseKinematicsError {
                distance_m: r2.sqrt(),
                min_reach_m: (l1 - l2).abs(),
                max_reach_m: l1 + l2,
            });
        }
        let sin_abs = (1.0 - cos_q2 * cos_q2).max(0.0).sqrt();
        let sin_q2 = match elbow {
            Elbow::Positive => sin_abs,
            Elbow::Negative => -sin_abs,
        };
        let q2 = sin_q2.atan2(cos_q2);
        let q1 = tip[1].atan2(tip[0]) - (l2 * sin_q2).atan2(l1 + l2 * cos_q2);
        Ok(Joint2::new(q1, q2))
    }
}

/// Solves the 2x2 system `a x = b` by Cramer's rule (a is the SPD mass matrix here).
fn solve2(a: &Mat2, b: &Joint2) -> Joint2 {
    let det = a[(0, 0)] * a[(1, 1)] - a[(0, 1)] * a[(1, 0)];
    Joint2::new(
        (a[(1, 1)] * b[0] - a[(0, 1)] * b[1]) / det,
        (a[(0, 0)] * b[1] - a[(1, 0)] * b[0]) / det,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn paper() -> Scara {
        Scara::new(ScaraParams::PAPER).unwrap()
    }

    /// Lagrangian of the arm computed from scratch (link centres of mass and
    /// rotational inertia), independent of the closed form under test.
    fn lagrangian(p: &ScaraParams, q: &Joint2, qd: &Joint2) -> f64 {
        let (l1, l2) = (p.l1_m, p.l2_m);
        let v = |r1: f64, r2: f64| {
            // velocity of the point at distance r1 along link 1 then r2 along link 2
            let vx = -r1 * q[0].sin() * qd[0] - r2 * (q[0] + q[1]).sin() * (qd[0] + qd[1]);
            let vy = r1 * q[0].cos() * qd[0] + r2 * (q[0] + q[1]).cos() * (qd[0] + qd[1]);
            vx * vx + vy * vy
        };
        let link1 =
            0.5 * p.m1_kg * v(l1 / 2.0, 0.0) + 0.5 * (p.m1_kg * l1 * l1 / 12.0) * qd[0].powi(2);
        let link2 = 0.5 * p.m2_kg * v(l1, l2 / 2.0)
            + 0.5 * (p.m2_kg * l2 * l2 / 12.0) * (qd[0] + qd[1]).powi(2);
        let tip = 0.5 * p.mt_kg * v(l1, l2);
        link1 + link2 + tip
    }

    /// Euler-Lagrange torque by central differences of the Lagrangian.
    fn numerical_torque(p: &ScaraParams, q: &Joint2, qd: &Joint2, qdd: &Joint2) -> Joint2 {
        let h = 1e-5;
        let dl_dqd = |q: &Joint2, qd: &Joint2, i: usize| {
            let mut a = *qd;
            let mut b = *qd;
            a[i] += h;
            b[i] -= h;
            (lagrangian(p, q, &a) - lagrangian(p, q, &b)) / (2.0 * h)
        };
        let dt = 1e-5;
        let mut tau = Joint2::zeros();
        for i in 0..2 {
            // d/dt of dL/dqd_i along the trajectory (q + qd t, qd + qdd t)
            let fwd = dl_dqd(&(q + qd * dt), &(qd + qdd * dt), i);
            let bwd = dl_dqd(&(q - qd * dt), &(qd - qdd * dt), i);
            let ddt = (fwd - bwd) / (2.0 * dt);
            let mut a = *q;
            let mut b = *q;
            a[i] += h;
            b[i] -= h;
            let dl_dq = (lagrangian(p, &a, qd) - lagrangian(p, &b, qd)) / (2.0 * h);
            tau[i] = ddt - dl_dq;
        }
        tau
    }

    proptest! {
        #[test]
        fn closed_form_matches_numerical_lagrangian(
            q1 in -3.0..3.0f64, q2 in -3.0..3.0f64,
            w1 in -3.0..3.0f64, w2 in -3.0..3.0f64,
            a1 in -10.0..10.0f64, a2 in -10.0..10.0f64,
        ) {
            let p = ScaraParams::PAPER;
            let m = Scara::new(p).unwrap();
            let (q, qd, qdd) = (Joint2::new(q1, q2), Joint2::new(w1, w2), Joint2::new(a1, a2));
            let closed = m.inverse_dynamics(&q, &qd, &qdd);
            let numeric = numerical_torque(&p, &q, &qd, &qdd);
            prop_assert!((closed - numeric).norm() < 1e-5 * (1.0 + closed.norm()),
                "closed {closed:?} numeric {numeric:?}");
        }

        #[test]
        fn mdot_minus_2c_is_skew(q1 in -3.0..3.0f64, q2 in -3.0..3.0f64, w1 in -3.0..3.0f64, w2 in -3.0..3.0f64) {
            let m = paper();
            let (q, qd) = (Joint2::new(q1, q2), Joint2::new(w1, w2));
            let h = 1e-6;
            let mdot = (m.mass_matrix(&(q + qd * h)) - m.mass_matrix(&(q - qd * h))) / (2.0 * h);
            let n = mdot - 2.0 * m.coriolis_matrix(&q, &qd);
            prop_assert!((n + n.transpose()).norm() < 1e-7);
            prop_assert!((m.coriolis_matrix(&q, &qd) * qd - m.bias(&q, &qd)).norm() < 1e-12);
        }

        #[test]
        fn ik_then_fk_round_trips(q1 in -3.0..3.0f64, q2 in 0.05..3.09f64) {
            let m = paper();
            let q = Joint2::new(q1, q2);
            let tip = m.forward_kinematics(&q);
            let back = m.inverse_kinematics(&tip, Elbow::Positive).unwrap();
            prop_assert!((m.forward_kinematics(&back) - tip).norm() < 1e-12);
            prop_assert!((back[1] - q2).abs() < 1e-7);
            let mirrored = m.inverse_kinematics(&tip, Elbow::Negative).unwrap();
            prop_assert!(mirrored[1] < 0.0);
            prop_assert!((m.forward_kinematics(&mirrored) - tip).norm() < 1e-12);
        }

        #[test]
        fn jacobian_and_jdot_match_finite_differences(q1 in -3.0..3.0f64, q2 in -3.0..3.0f64, w1 in -3.0..3.0f64, w2 in -3.0..3.0f64) {
            let m = paper();
            let (q, qd) = (Joint2::new(q1, q2), Joint2::new(w1, w2));
            let h = 1e-6;
            let v_num = (m.forward_kinematics(&(q + qd * h)) - m.forward_kinematics(&(q - qd * h))) / (2.0 * h);
            prop_assert!((v_num - m.tip_velocity(&q, &qd)).norm() < 1e-8);
            let jd_num = (m.jacobian(&(q + qd * h)) - m.jacobian(&(q - qd * h))) / (2.0 * h) * qd;
            prop_assert!((jd_num - m.jdot_qdot(&q, &qd)).norm() < 1e-7);
        }
    }

    #[test]
    fn energy_is_conserved_under_zero_torque() {
        let m = paper();
        let mut q = Joint2::new(0.3, 1.1);
        let mut qd = Joint2::new(2.0, -3.0);
        let e0 = m.kinetic_energy(&q, &qd);
        let dt = 1e-4;
        let f = |q: &Joint2, qd: &Joint2| (*qd, m.forward_dynamics(q, qd, &Joint2::zeros()));
        for _ in 0..20_000 {
            let (k1q, k1v) = f(&q, &qd);
            let (k2q, k2v) = f(&(q + k1q * dt / 2.0), &(qd + k1v * dt / 2.0));
            let (k3q, k3v) = f(&(q + k2q * dt / 2.0), &(qd + k2v * dt / 2.0));
            let (k4q, k4v) = f(&(q + k3q * dt), &(qd + k3v * dt));
            q += (k1q + 2.0 * k2q + 2.0 * k3q + k4q) * dt / 6.0;
            qd += (k1v + 2.0 * k2v + 2.0 * k3v + k4v) * dt / 6.0;
        }
        let e1 = m.kinetic_energy(&q, &qd);
        assert!(
            (e1 - e0).abs() < 1e-9 * e0,
            "energy drifted from {e0} to {e1}"
        );
    }

    #[test]
    fn unreachable_point_is_an_error() {
        let m = paper();
        let err = m
            .inverse_kinematics(&Task2::new(0.8, 0.0), Elbow::Positive)
            .unwrap_err();
        assert!((err.max_reach_m - 0.7).abs() < 1e-12);
        assert!(m
            .inverse_kinematics(&Task2::new(0.05, 0.0), Elbow::Positive)
            .is_err());
    }

    #[test]
    fn bad_params_are_rejected() {
        let mut p = ScaraParams::PAPER;
        p.l2_m = 0.0;
        assert_eq!(Scara::new(p).unwrap_err().name, "l2_m");
        p = ScaraParams::PAPER;
        p.m1_kg = f64::NAN;
        assert_eq!(Scara::new(p).unwrap_err().name, "m1_kg");
        p = ScaraParams::PAPER;
        p.mt_kg = 0.0;
        assert!(Scara::new(p).is_ok());
    }
}
