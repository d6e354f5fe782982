//! The offline bound of any arm of `N` joints, over any model of it
//! ([`ArmDynamics`]: a [`SerialChain`] read from a URDF, or the paper's
//! SCARA in closed form), solved by the dense DDP ([`super::dense`]).
//!
//! **Problem.** Torques τ_0 … τ_{N−1}, each held over one control period and
//! boxed by the bound; the state follows the true arm's [`ArmPlant`] (the
//! same RK4 code, friction and end stops as every simulation); the tip error
//! of sample k is x_d(t_k) − x(q_k), in the plane (x, y) for a planar task
//! and in 3-D otherwise (the summaries' definitions).
//!
//! **Joint rate limits.** The safety layer refuses a state beyond a joint's
//! rate limit, so no law may use one: the cost adds, per sample and joint,
//! w (|q̇_i| − (1 − m) v_i)² where |q̇_i| exceeds (1 − m) v_i, with
//! w = [`RATE_PENALTY`] and the margin m = [`RATE_MARGIN`], so that the
//! optimum stays within the limits (the solution reports the largest ratio
//! |q̇_i| / v_i it reached).
//!
//! **Derivatives.** The tangent of the RK4 period map, propagated through
//! every stage of every substep with the chain's exact forward-dynamics
//! derivatives ([`ArmDynamics::forward_dynamics_derivatives`]; the chain's
//! are checked against Pinocchio). Coulomb friction and the end stops add nothing to
//! them (zero derivative wherever defined).

use super::cost::SampleCost;
use super::dense::{self, DenseProblem};
use super::{schedule, Objective, OfflineError, OfflineSettings, StageReport};
use crate::arm::{ArmState, ArmTorqueLimits, BoundedArmTorque};
use crate::model::chain::{JointVector, SerialChain};
use crate::model::ArmDynamics;
use crate::plant::ArmPlant;
use nalgebra::{DMatrix, DVector, SVector};

/// Weight of the joint-rate penalty (per (rad/s)², in the cost's units: the
/// cost of a sample is of the order of its tip error in mm).
pub const RATE_PENALTY: f64 = 1e5;
/// The penalty starts this fraction below each joint's rate limit.
pub const RATE_MARGIN: f64 = 0.01;

/// The optimum found for an arm, and how it was reached.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmOfflineSolution<const N: usize> {
    /// One torque per control step, inside the bound by its type.
    pub torques: Vec<BoundedArmTorque<N>>,
    /// The tip error (mm) of every sample k = 0..=N under them.
    pub tip_errors_mm: Vec<f64>,
    /// The continuation stages, in order.
    pub stages: Vec<StageReport>,
    /// Largest |projected gradient| of the last stage's cost (per N·m).
    pub projected_gradient_max: f64,
    /// Largest |gradient| component of the same cost (per N·m).
    pub gradient_max: f64,
    /// Largest |q̇_i| / v_i over the samples (1 = at a rate limit; 0 when no
    /// joint has one).
    pub rate_ratio_max: f64,
}

impl<const N: usize> ArmOfflineSolution<N> {
    /// The largest tip error (mm).
    pub fn max_tip_error_mm(&self) -> f64 {
        self.tip_errors_mm.iter().copied().fold(0.0, f64::max)
    }

    /// The mean tip error over the samples (mm).
    pub fn mean_tip_error_mm(&self) -> f64 {
        self.tip_errors_mm.iter().sum::<f64>() / self.tip_errors_mm.len() as f64
    }
}

/// The offline optimal-control problem of one run of an `N`-joint arm
/// whose true model is `D`.
#[derive(Debug, Clone)]
pub struct ArmOfflineProblem<const N: usize, D = SerialChain<N>> {
    plant: ArmPlant<N, D>,
    limits: ArmTorqueLimits<N>,
    max: DVector<f64>,
    rate_limit_rad_s: [f64; N],
    initial: ArmState<N>,
    desired_tip_m: Vec<[f64; 3]>,
    planar: bool,
}

impl<const N: usize, D: ArmDynamics<N> + Clone + Sync> ArmOfflineProblem<N, D> {
    /// The run from `initial` along the desired tip positions (m, base
    /// frame) at t_0 … t_N on the true arm `plant` (its state is set at
    /// every step), torques boxed by `limits`, joint rates within
    /// `rate_limit_rad_s` (infinite: none); the error in the x-y plane when
    /// `planar`.
    pub fn new(
        plant: ArmPlant<N, D>,
        limits: ArmTorqueLimits<N>,
        rate_limit_rad_s: [f64; N],
        initial: ArmState<N>,
        desired_tip_m: Vec<[f64; 3]>,
        planar: bool,
    ) -> Result<Self, OfflineError> {
        super::check_run(
            desired_tip_m.iter().map(|x| x.as_slice()),
            initial.q.iter().chain(initial.qd.iter()),
        )?;
        Ok(Self {
            plant,
            max: DVector::from_column_slice(limits.max_nm().as_slice()),
            limits,
            rate_limit_rad_s,
            initial,
            desired_tip_m,
            planar,
        })
    }

    /// The same problem with other joint rate limits (rad/s; infinite: none).
    pub fn clone_with_rate_limits(&self, rate_limit_rad_s: [f64; N]) -> Self {
        Self {
            rate_limit_rad_s,
            ..self.clone()
        }
    }

    fn chain(&self) -> &D {
        self.plant.chain()
    }

    /// The tip error (mm) of every sample under `torques`.
    pub fn tip_errors_mm(&self, torques: &[JointVector<N>]) -> Vec<f64> {
        let states = self.rollout(&to_dense(torques));
        states
            .iter()
            .enumerate()
            .map(|(k, x)| {
                let e = self.error_mm(k, &joints(x).0);
                if self.planar {
                    e[0].hypot(e[1])
                } else {
                    e.norm()
                }
            })
            .collect()
    }

    /// The largest |q̇_i| / v_i of the samples under `torques`.
    pub fn rate_ratio_max(&self, torques: &[JointVector<N>]) -> f64 {
        let states = self.rollout(&to_dense(torques));
        states
            .iter()
            .flat_map(|x| {
                let qd = joints::<N>(x).1;
                (0..N).map(move |i| qd[i].abs() / self.rate_limit_rad_s[i])
            })
            .fold(0.0, f64::max)
    }

    /// x_d(t_k) − x(q) of sample k (mm, 3-D).
    fn error_mm(&self, k: usize, q: &JointVector<N>) -> nalgebra::Vector3<f64> {
        (nalgebra::Vector3::from(self.desired_tip_m[k])
            - self.chain().tip_pose(q).translation.vector)
            * 1e3
    }

    /// The state's rate under `tau` with the plant's friction, its Jacobian
    /// in the state (2N × 2N) and in the torque (2N × N).
    fn derivative(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        tau: &JointVector<N>,
    ) -> (JointVector<N>, DMatrix<f64>, DMatrix<f64>) {
        let e = &self.plant.options().effects;
        let mut applied = *tau;
        for i in 0..N {
            applied[i] -= e.viscous_friction_nm_s_rad[i] * qd[i];
            if e.coulomb_friction_nm[i] > 0.0 && qd[i] != 0.0 {
                applied[i] -= e.coulomb_friction_nm[i] * qd[i].signum();
            }
        }
        let mut f = DMatrix::zeros(2 * N, 2 * N);
        let mut g = DMatrix::zeros(2 * N, N);
        let Some(d) = self.chain().forward_dynamics_derivatives(q, qd, &applied) else {
            f.fill(f64::NAN);
            return (JointVector::repeat(f64::NAN), f, g);
        };
        let viscous = JointVector::<N>::from(e.viscous_friction_nm_s_rad);
        for i in 0..N {
            f[(i, N + i)] = 1.0;
            for j in 0..N {
                f[(N + i, j)] = d.d_qdd_d_q[(i, j)];
                f[(N + i, N + j)] = d.d_qdd_d_qd[(i, j)] - d.d_qdd_d_tau[(i, j)] * viscous[j];
                g[(N + i, j)] = d.d_qdd_d_tau[(i, j)];
            }
        }
        (d.qdd, f, g)
    }

    /// Minimises `objective` from the torques `start` (one per control step,
    /// clipped into the bound), calling `on_iteration` after every
    /// iteration with the stage's index.
    pub fn solve(
        &self,
        objective: Objective,
        settings: &OfflineSettings,
        start: &[JointVector<N>],
        mut on_iteration: impl FnMut(usize, &super::IterationReport),
    ) -> Result<ArmOfflineSolution<N>, OfflineError> {
        super::check_start(settings, self.steps(), start.iter().map(|t| t.as_slice()))?;
        let mut torques: Vec<DVector<f64>> = to_dense(start)
            .into_iter()
            .map(|u| u.zip_map(&self.max, |v, m| v.clamp(-m, m)))
            .collect();
        let states = self.rollout(&torques);
        if let Some(step) = states.iter().position(|x| !x.iter().all(|v| v.is_finite())) {
            return Err(OfflineError::Diverged { step });
        }
        let errors = |torques: &[DVector<f64>]| self.tip_errors_mm(&from_dense(torques));
        let mut stages = Vec::new();
        let plan = schedule(objective);
        let last = plan.len() - 1;
        let mut final_cost = plan[0];
        for (index, mut cost) in plan.into_iter().enumerate() {
            if let SampleCost::PowerError { power, .. } = cost {
                let scale_mm = errors(&torques)
                    .iter()
                    .copied()
                    .fold(0.0, f64::max)
                    .max(1e-6);
                cost = SampleCost::PowerError { power, scale_mm };
            }
            let dense_settings = settings.stage(index == last);
            let start_figure_mm = cost.figure_mm(self.mean_cost(&cost, &self.rollout(&torques)));
            let (status, iterations) =
                dense::minimise(self, &cost, dense_settings, &mut torques, &mut |report| {
                    on_iteration(index, report)
                });
            stages.push(StageReport {
                cost,
                start_figure_mm,
                end_figure_mm: cost.figure_mm(self.mean_cost(&cost, &self.rollout(&torques))),
                iterations,
                status,
            });
            final_cost = cost;
        }
        let states = self.rollout(&torques);
        let mut lin = Vec::new();
        dense::linearise_all(self, &states, &torques, &mut lin);
        let gradient = dense::adjoint_gradient(self, &final_cost, &states, &lin);
        let fixed = from_dense(&torques);
        Ok(ArmOfflineSolution {
            projected_gradient_max: dense::projected_gradient_max(&self.max, &torques, &gradient),
            gradient_max: gradient.iter().map(|g| g.amax()).fold(0.0, f64::max),
            tip_errors_mm: self.tip_errors_mm(&fixed),
            rate_ratio_max: self.rate_ratio_max(&fixed),
            torques: fixed.iter().map(|t| self.limits.bound(t).0).collect(),
            stages,
        })
    }
}

impl<const N: usize, D: ArmDynamics<N> + Clone + Sync> DenseProblem for ArmOfflineProblem<N, D> {
    fn steps(&self) -> usize {
        self.desired_tip_m.len() - 1
    }

    fn torque_max(&self) -> &DVector<f64> {
        &self.max
    }

    fn initial(&self) -> DVector<f64> {
        state_vector(&self.initial.q, &self.initial.qd)
    }

    fn step(&self, x: &DVector<f64>, u: &DVector<f64>) -> DVector<f64> {
        let (q, qd) = joints(x);
        let mut plant = self.plant.clone();
        plant.set_state(ArmState { q, qd });
        let tau = JointVector::<N>::from_column_slice(u.as_slice());
        plant.step(&self.limits.bound(&tau).0);
        let s = plant.true_state();
        state_vector(&s.q, &s.qd)
    }

    fn linearise(&self, x: &DVector<f64>, u: &DVector<f64>) -> (DMatrix<f64>, DMatrix<f64>) {
        let tau = JointVector::<N>::from_column_slice(u.as_slice())
            .zip_map(&self.limits.max_nm(), |v, m| v.clamp(-m, m));
        let options = self.plant.options();
        let dt = options.step_s;
        let (mut q, mut qd) = joints(x);
        // The tangent d(state)/d(state at t_k, torque): 2N × 3N.
        let mut d = DMatrix::zeros(2 * N, 3 * N);
        d.view_mut((0, 0), (2 * N, 2 * N)).fill_with_identity();
        let stage = |q: &JointVector<N>,
                     qd: &JointVector<N>,
                     d_in: &DMatrix<f64>|
         -> (JointVector<N>, DMatrix<f64>) {
            let (qdd, f, g) = self.derivative(q, qd, &tau);
            let mut dd = &f * d_in;
            let mut torque = dd.view_mut((0, 2 * N), (2 * N, N));
            torque += &g;
            (qdd, dd)
        };
        for _ in 0..options.substeps {
            let (a1, d1) = stage(&q, &qd, &d);
            let k1 = (qd, a1);
            let (q2, qd2) = (q + k1.0 * (dt / 2.0), qd + k1.1 * (dt / 2.0));
            let (a2, d2) = stage(&q2, &qd2, &(&d + &d1 * (dt / 2.0)));
            let k2 = (qd2, a2);
            let (q3, qd3) = (q + k2.0 * (dt / 2.0), qd + k2.1 * (dt / 2.0));
            let (a3, d3) = stage(&q3, &qd3, &(&d + &d2 * (dt / 2.0)));
            let k3 = (qd3, a3);
            let (q4, qd4) = (q + k3.0 * dt, qd + k3.1 * dt);
            let (a4, d4) = stage(&q4, &qd4, &(&d + &d3 * dt));
            let k4 = (qd4, a4);
            d += (d1 + d2 * 2.0 + d3 * 2.0 + d4) * (dt / 6.0);
            q += (k1.0 + k2.0 * 2.0 + k3.0 * 2.0 + k4.0) * (dt / 6.0);
            qd += (k1.1 + k2.1 * 2.0 + k3.1 * 2.0 + k4.1) * (dt / 6.0);
        }
        (
            d.columns(0, 2 * N).into_owned(),
            d.columns(2 * N, N).into_owned(),
        )
    }

    fn sample_value(&self, cost: &SampleCost, k: usize, x: &DVector<f64>) -> f64 {
        let (q, qd) = joints(x);
        let e = self.error_mm(k, &q);
        let value = if self.planar {
            cost.evaluate(&SVector::<f64, 2>::new(e[0], e[1])).0
        } else {
            cost.evaluate(&e).0
        };
        (value + self.rate_penalty(&qd)) / self.desired_tip_m.len() as f64
    }

    fn sample(
        &self,
        cost: &SampleCost,
        k: usize,
        x: &DVector<f64>,
    ) -> (f64, DVector<f64>, DMatrix<f64>) {
        let (q, qd) = joints(x);
        let weight = 1.0 / self.desired_tip_m.len() as f64;
        let e = self.error_mm(k, &q);
        // e_mm = 1000 (x_d − x(q)): d e_mm / d q = −1000 J(q).
        let jacobian = self.chain().tip_kinematics_at_rest(&q).jacobian_linear * -1e3;
        let mut g = DVector::zeros(2 * N);
        let mut h = DMatrix::zeros(2 * N, 2 * N);
        let value = if self.planar {
            let (v, ge, he) = cost.evaluate(&SVector::<f64, 2>::new(e[0], e[1]));
            let j = jacobian.fixed_rows::<2>(0);
            g.rows_mut(0, N).copy_from(&(j.transpose() * ge * weight));
            h.view_mut((0, 0), (N, N))
                .copy_from(&(j.transpose() * he * j * weight));
            v
        } else {
            let (v, ge, he) = cost.evaluate(&e);
            g.rows_mut(0, N)
                .copy_from(&(jacobian.transpose() * ge * weight));
            h.view_mut((0, 0), (N, N))
                .copy_from(&(jacobian.transpose() * he * jacobian * weight));
            v
        };
        for i in 0..N {
            let excess = self.rate_excess(i, qd[i]);
            if excess > 0.0 {
                g[N + i] += 2.0 * RATE_PENALTY * excess * qd[i].signum() * weight;
                h[(N + i, N + i)] += 2.0 * RATE_PENALTY * weight;
            }
        }
        ((value + self.rate_penalty(&qd)) * weight, g, h)
    }
}

impl<const N: usize, D> ArmOfflineProblem<N, D> {
    /// How far joint i's |rate| is past where its penalty starts (rad/s;
    /// 0 or less inside, and for a joint without a limit).
    fn rate_excess(&self, i: usize, qd: f64) -> f64 {
        let start = (1.0 - RATE_MARGIN) * self.rate_limit_rad_s[i];
        if start.is_finite() {
            qd.abs() - start
        } else {
            0.0
        }
    }

    /// The rate penalty of a sample with joint rates `qd` (unweighted).
    fn rate_penalty(&self, qd: &JointVector<N>) -> f64 {
        (0..N)
            .map(|i| self.rate_excess(i, qd[i]).max(0.0).powi(2) * RATE_PENALTY)
            .sum()
    }
}

/// (q, q̇) of a state vector (q first).
fn joints<const N: usize>(x: &DVector<f64>) -> (JointVector<N>, JointVector<N>) {
    (
        JointVector::<N>::from_column_slice(&x.as_slice()[..N]),
        JointVector::<N>::from_column_slice(&x.as_slice()[N..]),
    )
}

fn state_vector<const N: usize>(q: &JointVector<N>, qd: &JointVector<N>) -> DVector<f64> {
    DVector::from_iterator(2 * N, q.iter().chain(qd.iter()).copied())
}

fn to_dense<const N: usize>(torques: &[JointVector<N>]) -> Vec<DVector<f64>> {
    torques
        .iter()
        .map(|t| DVector::from_column_slice(t.as_slice()))
        .collect()
}

fn from_dense<const N: usize>(torques: &[DVector<f64>]) -> Vec<JointVector<N>> {
    torques
        .iter()
        .map(|t| JointVector::<N>::from_column_slice(t.as_slice()))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::chain::{ChainJoint, JointKind, LinkInertia};
    use crate::plant::{ArmPlantEffects, ArmPlantOptions};
    use nalgebra::{Isometry3, Matrix3, Unit, Vector3};

    /// A three-joint arm in gravity: shoulder and elbow about y (loaded by
    /// gravity), a wrist about the forearm's axis, 0.4 m and 0.3 m links.
    fn arm() -> SerialChain<3> {
        let joint = |x: f64, axis: Vector3<f64>| ChainJoint {
            kind: JointKind::Revolute,
            origin: Isometry3::translation(x, 0.0, 0.0),
            axis: Unit::new_normalize(axis),
        };
        let rod = |mass_kg: f64, length_m: f64| LinkInertia {
            mass_kg,
            com_m: Vector3::new(length_m / 2.0, 0.0, 0.0),
            inertia_kg_m2: Matrix3::from_diagonal(&Vector3::new(
                mass_kg * length_m * length_m / 24.0,
                mass_kg * length_m * length_m / 12.0,
                mass_kg * length_m * length_m / 12.0,
            )),
        };
        SerialChain::new(
            [
                joint(0.0, Vector3::y()),
                joint(0.4, Vector3::y()),
                joint(0.3, Vector3::x()),
            ],
            [rod(2.0, 0.4), rod(1.5, 0.3), rod(0.5, 0.1)],
            Isometry3::translation(0.1, 0.0, 0.02),
            Vector3::new(0.0, 0.0, -9.81),
        )
        .unwrap()
    }

    fn plant(initial: ArmState<3>) -> ArmPlant<3> {
        let options = ArmPlantOptions {
            step_s: 1e-4,
            substeps: 10,
            effects: ArmPlantEffects {
                viscous_friction_nm_s_rad: [0.05, 0.1, 0.02],
                ..ArmPlantEffects::default()
            },
        };
        ArmPlant::new(arm(), options, initial)
    }

    const LIMITS: [f64; 3] = [40.0, 25.0, 3.0];

    /// A run of `steps` periods: the tip moving 0.2 m/s along +z from where
    /// it starts, the arm at rest in a bent posture.
    fn problem(steps: usize, rate_limit_rad_s: [f64; 3]) -> ArmOfflineProblem<3> {
        let initial = ArmState {
            q: JointVector::<3>::new(-0.6, 1.2, 0.3),
            qd: JointVector::<3>::zeros(),
        };
        let start = arm().tip_position(&initial.q);
        let desired = (0..=steps)
            .map(|k| (start + Vector3::z() * (0.2 * k as f64 * 1e-3)).into())
            .collect();
        ArmOfflineProblem::new(
            plant(initial),
            ArmTorqueLimits::new(LIMITS).unwrap(),
            rate_limit_rad_s,
            initial,
            desired,
            false,
        )
        .unwrap()
    }

    #[test]
    fn the_period_map_tangent_matches_central_differences() {
        let p = problem(4, [f64::INFINITY; 3]);
        let x = DVector::from_row_slice(&[-0.5, 1.1, 0.4, 0.8, -1.5, 2.0]);
        let u = DVector::from_row_slice(&[5.0, -3.0, 0.7]);
        let (a, b) = p.linearise(&x, &u);
        let h = 1e-6;
        for j in 0..6 {
            let mut plus = x.clone();
            let mut minus = x.clone();
            plus[j] += h;
            minus[j] -= h;
            let column = (p.step(&plus, &u) - p.step(&minus, &u)) / (2.0 * h);
            let scale = column.amax().max(1.0);
            assert!((column - a.column(j)).amax() < 1e-6 * scale, "A column {j}");
        }
        for j in 0..3 {
            let mut plus = u.clone();
            let mut minus = u.clone();
            plus[j] += h;
            minus[j] -= h;
            let column = (p.step(&x, &plus) - p.step(&x, &minus)) / (2.0 * h);
            let scale = column.amax().max(1e-3);
            assert!((column - b.column(j)).amax() < 1e-6 * scale, "B column {j}");
        }
    }

    /// Gravity compensation at the start posture, every step.
    fn holding_torques(steps: usize) -> Vec<JointVector<3>> {
        let q0 = JointVector::<3>::new(-0.6, 1.2, 0.3);
        vec![arm().gravity_torque(&q0); steps]
    }

    #[test]
    fn the_bound_beats_its_start_inside_the_torque_box_at_a_kkt_point() {
        let p = problem(80, [f64::INFINITY; 3]);
        let start = holding_torques(80);
        let before = p.tip_errors_mm(&start);
        let mean = |e: &[f64]| e.iter().sum::<f64>() / e.len() as f64;
        let settings = OfflineSettings {
            max_iterations_per_stage: 40,
            ..OfflineSettings::default()
        };
        let s = p
            .solve(Objective::MeanPathError, &settings, &start, |_, _| {})
            .unwrap();
        assert!(
            s.mean_tip_error_mm() < 0.2 * mean(&before),
            "{} vs {}",
            s.mean_tip_error_mm(),
            mean(&before)
        );
        for t in &s.torques {
            for (v, m) in t.nm().iter().zip(LIMITS) {
                assert!(v.abs() <= m);
            }
        }
        assert!(
            s.projected_gradient_max <= 1e-3 * s.gradient_max,
            "{} of {}",
            s.projected_gradient_max,
            s.gradient_max
        );
        // The reported errors are those of the torques replayed.
        let replayed: Vec<JointVector<3>> = s.torques.iter().map(|t| t.nm()).collect();
        assert_eq!(p.tip_errors_mm(&replayed), s.tip_errors_mm);
    }

    #[test]
    fn the_bound_keeps_every_joint_within_its_rate_limit() {
        let free = problem(80, [f64::INFINITY; 3]);
        let start = holding_torques(80);
        let settings = OfflineSettings {
            max_iterations_per_stage: 40,
            ..OfflineSettings::default()
        };
        let unconstrained = free
            .solve(Objective::MeanPathError, &settings, &start, |_, _| {})
            .unwrap();
        let peak: Vec<f64> = (0..3)
            .map(|i| {
                let torques: Vec<JointVector<3>> =
                    unconstrained.torques.iter().map(|t| t.nm()).collect();
                let mut limit = [f64::INFINITY; 3];
                limit[i] = 1.0;
                free.clone_with_rate_limits(limit).rate_ratio_max(&torques)
            })
            .collect();
        // Limit the joint that moves fastest to 60 % of its peak rate.
        let fastest = (0..3).max_by(|&a, &b| peak[a].total_cmp(&peak[b])).unwrap();
        let mut limits = [f64::INFINITY; 3];
        limits[fastest] = 0.6 * peak[fastest];
        let limited = free.clone_with_rate_limits(limits);
        let s = limited
            .solve(Objective::MeanPathError, &settings, &start, |_, _| {})
            .unwrap();
        assert!(s.rate_ratio_max <= 1.0, "rate ratio {}", s.rate_ratio_max);
        assert!(s.mean_tip_error_mm() > unconstrained.mean_tip_error_mm());
    }
}
