//! The offline bound of a scenario (`pointwise bound`): the torques that
//! minimise its mean or max path error over the whole run, found by
//! [`pointwise_core::offline`] from the torques of a law's run, then replayed
//! through the simulated plant so that the trace and the summary are made
//! exactly as every other run's.

use crate::config::arm::ArmTaskName;
use crate::config::{dispatch, ArmScenario, Scenario, WithJointCount};
use crate::law::{BoundedTorque, LawKind};
use crate::model::Joint2;
use crate::path::Path;
use crate::sim::arm::{run_arm_offline, ArmRunRecord, ArmSummaryBuilder, ArmTraceRow};
use crate::sim::{run_offline, CycleOutcome, LawSpan, RunRecord, SummaryBuilder, TraceRow};
use pointwise_core::arm::{ArmState, ArmTorqueLimits, BoundedArmTorque};
use pointwise_core::control::{ArmLawKind, Joints, SupportedJoints};
use pointwise_core::model::chain::JointVector;
use pointwise_core::model::Scara;
use pointwise_core::offline::{
    ArmOfflineProblem, ArmOfflineSolution, IterationReport, Objective, OfflineError,
    OfflineSettings, StageReport,
};

/// Where the optimiser starts.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BoundStart {
    /// The torques of a `law.kind = "mpc"` run of the scenario (the default:
    /// the closest law to the optimum, so the fewest iterations).
    Mpc,
    /// The torques of a run of the scenario's own law.
    ScenarioLaw,
    /// Zero torque at every step.
    Zero,
    /// The torques of an earlier run of the same scenario: the `trace.csv`
    /// in this directory (of `sim`, lockstep `launch`, or `bound` itself,
    /// to go on from an earlier bound or from the other objective's).
    Run(std::path::PathBuf),
}

impl BoundStart {
    /// The name on the command line (`mpc`, `law`, `zero`).
    pub fn name(&self) -> &'static str {
        match self {
            Self::Mpc => "mpc",
            Self::ScenarioLaw => "law",
            Self::Zero => "zero",
            Self::Run(_) => "run",
        }
    }
}

/// A solved bound: the optimiser's answer, its replay, and the run it
/// started from.
#[derive(Debug, Clone)]
pub struct BoundRun {
    /// The replay of the optimal torques through the simulated plant; its
    /// summary's `law` is `bound-mean` or `bound-max`.
    pub record: RunRecord,
    /// The optimiser's answer.
    pub solution: ArmOfflineSolution<2>,
    /// The run whose torques the optimiser started from (its summary).
    pub start: RunRecord,
}

/// The offline problem of the SCARA `scenario`: the arms' one problem over
/// the SCARA's closed form, on its true plant from its initial state, with
/// its torque bound, its joint rate limits and the desired tip position (in
/// the plane) at every control step t_0 … t_N.
pub fn problem(scenario: &Scenario) -> Result<ArmOfflineProblem<2, Scara>, OfflineError> {
    let desired = (0..=scenario.steps)
        .map(|k| {
            let x = scenario.path.sample(scenario.time_of_step(k)).position;
            [x[0], x[1], 0.0]
        })
        .collect();
    let s = scenario.initial_state;
    ArmOfflineProblem::new(
        scenario.make_plant(),
        ArmTorqueLimits::from(scenario.limits),
        scenario.config.safety.joint_velocity_limit_rad_s,
        ArmState { q: s.q, qd: s.qd },
        desired,
        true,
    )
}

/// The start run and its torques (one per control step).
pub fn start_run(
    scenario: &Scenario,
    start: &BoundStart,
) -> Result<(RunRecord, Vec<Joint2>), BoundError> {
    let record = match start {
        BoundStart::Mpc => {
            let mut config = scenario.config.clone();
            config.law.kind = LawKind::Mpc;
            run_offline(&Scenario::new(config).map_err(|e| BoundError::Config(e.into()))?)
        }
        BoundStart::Run(dir) => {
            let text = start_trace(dir, scenario.steps, 2)?;
            let rows = crate::sim::read_trace_csv(&text)
                .map_err(|e| BoundError::StartRun(format!("{}: {e}", dir.display())))?;
            let torques: Vec<BoundedTorque> = rows[..scenario.steps as usize]
                .iter()
                .map(|r| scenario.limits.bound(&Joint2::from(r.tau)).0)
                .collect();
            replay(scenario, &torques, "run")
        }
        BoundStart::ScenarioLaw => run_offline(scenario),
        BoundStart::Zero => replay(
            scenario,
            &vec![BoundedTorque::ZERO; scenario.steps as usize],
            "zero",
        ),
    };
    let torques = record.rows[..scenario.steps as usize]
        .iter()
        .map(|r| Joint2::from(r.tau))
        .collect();
    Ok((record, torques))
}

/// Replays `torques` (one per control step) through the scenario's plant,
/// sampling k = 0..=N as [`run_offline`] does; the summary's `law` is `name`
/// and its gain and target fields are null.
pub fn replay(scenario: &Scenario, torques: &[BoundedTorque], name: &str) -> RunRecord {
    let mut plant = scenario.make_plant();
    let mut builder = SummaryBuilder::new(scenario);
    let mut rows = Vec::with_capacity(scenario.steps as usize + 1);
    for k in 0..=scenario.steps as usize {
        let measured = plant.measure();
        let t_s = scenario.time_of_step(k as u64);
        let desired = scenario.path.sample(t_s);
        let tip = scenario.controller_model.forward_kinematics(&measured.q);
        // The last sample has no period after it: it holds zero torque.
        let tau = torques.get(k).copied().unwrap_or(BoundedTorque::ZERO);
        let (tau, at_bound, _) = scenario.limits.bound(&tau.nm());
        let row = TraceRow {
            t: t_s,
            xd: desired.position.into(),
            x: tip.into(),
            e: (desired.position - tip).into(),
            q: measured.q.into(),
            qd: measured.qd.into(),
            tau: tau.to_array(),
            gains: [0.0; 4],
            qp_iterations: 0,
        };
        let outcome = CycleOutcome {
            torque_at_bound: at_bound,
            ..CycleOutcome::default()
        };
        builder.add(&row, &outcome);
        rows.push(row);
        if k < scenario.steps as usize {
            plant.step(&tau.into());
        }
    }
    let mut summary = builder.finish();
    summary.law = name.to_string();
    summary.laws = vec![LawSpan::starting(name)];
    summary.kv = None;
    summary.kp = None;
    summary.pd_target = None;
    summary.horizon_s = None;
    RunRecord { summary, rows }
}

/// The text of `dir/trace.csv` when it is a run of `steps` control steps
/// (`steps + 1` samples) of an arm of `joints` joints, read from its header
/// (`tau1…` columns); else why not, in one line.
fn start_trace(dir: &std::path::Path, steps: u64, joints: usize) -> Result<String, BoundError> {
    let path = dir.join("trace.csv");
    let refuse = |why: String| BoundError::StartRun(format!("{}: {why}", path.display()));
    let text = std::fs::read_to_string(&path).map_err(|e| refuse(e.to_string()))?;
    let header = text.lines().next().unwrap_or("");
    let torques = (1..)
        .take_while(|i| {
            header
                .split(',')
                .any(|c| c == format!("tau{i}") || c == format!("tau{i}_nm"))
        })
        .count();
    if torques != joints {
        return Err(refuse(format!(
            "a run of {torques} joints' torques; this scenario's arm has {joints}"
        )));
    }
    let samples = text.lines().count().saturating_sub(1) as u64;
    if samples != steps + 1 {
        return Err(refuse(format!(
            "{samples} samples; this scenario's run has {} (a realtime run that skipped periods cannot start a bound)",
            steps + 1
        )));
    }
    Ok(text)
}

/// Why a bound could not be computed.
#[derive(Debug)]
pub enum BoundError {
    /// The start run's scenario did not validate.
    Config(crate::config::ConfigError),
    /// The optimiser refused the problem.
    Offline(OfflineError),
    /// The start run's trace could not be read or is not of this scenario.
    StartRun(String),
}

impl std::fmt::Display for BoundError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Config(e) => write!(f, "{e}"),
            Self::Offline(e) => write!(f, "offline bound: {e}"),
            Self::StartRun(e) => write!(f, "start run: {e}"),
        }
    }
}

impl std::error::Error for BoundError {}

/// Computes the bound of `scenario` for `objective` from `start`, calling
/// `on_iteration(stage, report)` after every optimiser iteration.
pub fn run_bound(
    scenario: &Scenario,
    objective: Objective,
    start: &BoundStart,
    settings: &OfflineSettings,
    on_iteration: impl FnMut(usize, &IterationReport),
) -> Result<BoundRun, BoundError> {
    let problem = problem(scenario).map_err(BoundError::Offline)?;
    let (start, torques) = start_run(scenario, start)?;
    let solution = problem
        .solve(objective, settings, &torques, on_iteration)
        .map_err(BoundError::Offline)?;
    let name = format!("bound-{}", objective.name());
    let optimum: Vec<BoundedTorque> = solution
        .torques
        .iter()
        .map(|t| scenario.limits.bound(&t.nm()).0)
        .collect();
    let record = replay(scenario, &optimum, &name);
    Ok(BoundRun {
        record,
        solution,
        start,
    })
}

/// A solved bound of a URDF arm: the replay of its torques, the run it
/// started from, and the optimiser's report.
#[derive(Debug, Clone)]
pub struct ArmBoundRun {
    /// The replay of the optimal torques through the scenario's plant; its
    /// summary's `law` is `bound-mean` or `bound-max`.
    pub record: ArmRunRecord,
    /// The run whose torques the optimiser started from.
    pub start: ArmRunRecord,
    /// The continuation stages.
    pub stages: Vec<StageReport>,
    /// Largest |projected gradient| of the last stage's cost (per N·m).
    pub projected_gradient_max: f64,
    /// Largest |gradient| component of the same cost (per N·m).
    pub gradient_max: f64,
    /// Largest |q̇_i| / v_i of the replay's samples (the scenario's joint
    /// rate limits; 1 = at a limit).
    pub rate_ratio_max: f64,
}

/// Computes the bound of the arm `scenario` for `objective` from `start`
/// (the scenario's law or zero; arms have no mpc law yet), calling
/// `on_iteration(stage, report)` after every optimiser iteration. The
/// bound keeps every joint within the scenario's rate limits.
pub fn run_arm_bound(
    scenario: &ArmScenario,
    objective: Objective,
    start: &BoundStart,
    settings: &OfflineSettings,
    on_iteration: &mut dyn FnMut(usize, &IterationReport),
) -> Result<ArmBoundRun, BoundError> {
    dispatch(
        scenario,
        ArmBound {
            objective,
            start,
            settings,
            on_iteration,
        },
    )
    .map_err(|e| BoundError::Config(crate::config::ConfigError::Invalid(e)))?
}

struct ArmBound<'a> {
    objective: Objective,
    start: &'a BoundStart,
    settings: &'a OfflineSettings,
    on_iteration: &'a mut dyn FnMut(usize, &IterationReport),
}

impl WithJointCount for ArmBound<'_> {
    type Output = Result<ArmBoundRun, BoundError>;

    fn run<const N: usize>(self, scenario: &ArmScenario) -> Self::Output
    where
        Joints<N>: SupportedJoints<N>,
    {
        let invalid = |e| BoundError::Config(crate::config::ConfigError::Invalid(e));
        let controller = scenario.make_controller::<N>().map_err(invalid)?;
        let rest = ArmState {
            q: JointVector::<N>::zeros(),
            qd: JointVector::<N>::zeros(),
        };
        let desired = (0..=scenario.steps)
            .map(|k| controller.observe(scenario.time_of_step(k), &rest).0)
            .collect();
        let rate_limits = scenario.safety.state_limits::<N>().velocity_rad_s;
        let problem = ArmOfflineProblem::new(
            scenario.make_plant::<N>().map_err(invalid)?,
            scenario.limits::<N>().map_err(invalid)?,
            rate_limits,
            scenario.initial_state::<N>().map_err(invalid)?,
            desired,
            scenario.config.task.kind == ArmTaskName::PlanarTip,
        )
        .map_err(BoundError::Offline)?;
        let steps = scenario.steps as usize;
        let start = match self.start {
            BoundStart::Mpc => {
                let mass_scale = scenario.config.controller_model.mass_scale;
                let mpc = scenario
                    .with_law_and_mass_scale(ArmLawKind::Mpc, mass_scale)
                    .map_err(invalid)?;
                run_arm_offline(&mpc).map_err(invalid)?
            }
            BoundStart::ScenarioLaw => run_arm_offline(scenario).map_err(invalid)?,
            BoundStart::Zero => {
                replay_arm::<N>(scenario, &vec![BoundedArmTorque::zero(); steps], "zero")
                    .map_err(invalid)?
            }
            BoundStart::Run(dir) => {
                let text = start_trace(dir, scenario.steps, N)?;
                let rows = crate::sim::arm::read_arm_trace_csv(&text)
                    .map_err(|e| BoundError::StartRun(format!("{}: {e}", dir.display())))?;
                let limits = scenario.limits::<N>().map_err(invalid)?;
                let torques: Vec<BoundedArmTorque<N>> = rows[..steps]
                    .iter()
                    .map(|r| {
                        limits
                            .bound(&JointVector::<N>::from_fn(|i, _| r.tau_nm[i]))
                            .0
                    })
                    .collect();
                replay_arm::<N>(scenario, &torques, "run").map_err(invalid)?
            }
        };
        let torques: Vec<JointVector<N>> = start.rows[..steps]
            .iter()
            .map(|r| JointVector::<N>::from_fn(|i, _| r.tau_nm[i]))
            .collect();
        let on_iteration = self.on_iteration;
        let solution = problem
            .solve(self.objective, self.settings, &torques, |stage, report| {
                on_iteration(stage, report)
            })
            .map_err(BoundError::Offline)?;
        let name = format!("bound-{}", self.objective.name());
        let record = replay_arm::<N>(scenario, &solution.torques, &name).map_err(invalid)?;
        let rate_ratio_max = record
            .rows
            .iter()
            .flat_map(|r| (0..N).map(move |i| r.qd_rad_s[i].abs() / rate_limits[i]))
            .fold(0.0, f64::max);
        Ok(ArmBoundRun {
            record,
            start,
            stages: solution.stages,
            projected_gradient_max: solution.projected_gradient_max,
            gradient_max: solution.gradient_max,
            rate_ratio_max,
        })
    }
}

/// Replays `torques` (one per control step) through the arm scenario's
/// plant, sampling k = 0..=N as [`run_arm_offline`] does (the tip and its
/// error from the controller's model, as a run's); the summary's `law` is
/// `name`.
pub fn replay_arm<const N: usize>(
    scenario: &ArmScenario,
    torques: &[BoundedArmTorque<N>],
    name: &str,
) -> Result<ArmRunRecord, pointwise_core::settings::SettingsError>
where
    Joints<N>: SupportedJoints<N>,
{
    let controller = scenario.make_controller::<N>()?;
    let mut plant = scenario.make_plant::<N>()?;
    let limits = scenario.limits::<N>()?;
    let mut builder = ArmSummaryBuilder::new(scenario);
    let mut rows = Vec::with_capacity(scenario.steps as usize + 1);
    for k in 0..=scenario.steps as usize {
        let measured = plant.measure();
        let t_s = scenario.time_of_step(k as u64);
        let (desired_tip_m, actual_tip_m, error_m) = controller.observe(t_s, &measured);
        // The last sample has no period after it: it holds zero torque.
        let tau = torques.get(k).copied().unwrap_or(BoundedArmTorque::zero());
        builder.check_torque(&tau.to_array());
        let mut row = ArmTraceRow {
            time_s: t_s,
            desired_tip_m,
            actual_tip_m,
            error_m,
            joint_count: N as u32,
            active_bounds: limits.bound(&tau.nm()).1,
            ..ArmTraceRow::default()
        };
        for i in 0..N {
            row.q_rad[i] = measured.q[i];
            row.qd_rad_s[i] = measured.qd[i];
            row.tau_nm[i] = tau.nm()[i];
        }
        builder.add(&row, false);
        rows.push(row);
        if k < scenario.steps as usize {
            plant.step(&tau);
        }
    }
    let mut summary = builder.finish();
    summary.law = name.to_string();
    summary.laws = vec![LawSpan::starting(name)];
    Ok(ArmRunRecord { summary, rows })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    #[test]
    fn replaying_a_runs_torques_reproduces_the_run() {
        let scenario = Scenario::new(Config::default()).unwrap();
        let (start, torques) = start_run(&scenario, &BoundStart::ScenarioLaw).unwrap();
        let bounded: Vec<BoundedTorque> =
            torques.iter().map(|t| scenario.limits.bound(t).0).collect();
        let replayed = replay(&scenario, &bounded, "replay");
        for (a, b) in start.rows.iter().zip(&replayed.rows) {
            assert_eq!(a.x, b.x);
            assert_eq!(a.e, b.e);
        }
        assert_eq!(
            start.summary.mean_path_error_mm,
            replayed.summary.mean_path_error_mm
        );
        assert_eq!(replayed.summary.law, "replay");
    }
}
