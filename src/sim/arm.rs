//! The offline run of an arm scenario (any URDF arm, N joints), its trace
//! and its summary.
//!
//! * [`ArmTraceRow`] is one control step in the shape of the arm telemetry
//!   (wire v2): every field is a `Telemetry` v2 field, with the fixed
//!   8-entry arrays of the wire (unused entries 0). [`ArmTraceRow::new`]
//!   fills it from the core's [`ArmControlStep`]; a telemetry record maps to
//!   it field by field.
//! * `trace.csv` of an arm run: [`arm_trace_header`] and
//!   [`format_arm_trace_row`] are the one definition of its columns (only
//!   the first `joint_count` joint entries and `task_dimension` task entries
//!   are written), floats in Rust's shortest round-trip form.
//! * `summary.json`: [`ArmSummary`].

use crate::config::{dispatch, ArmScenario, WithJointCount};
use crate::output::{self, WriteError};
use pointwise_core::arm::ArmState;
use pointwise_core::control::{ArmControlStep, Joints, SupportedJoints, MAX_TASK_DIMENSION};
use pointwise_core::law::Fallback;
use pointwise_core::settings::SettingsError;
use pointwise_driver::wire::{fallback_code, qp_status_code};
use serde::{Deserialize, Serialize};
use std::io::Write;

/// Most joints a trace row holds (the wire's `MAX_JOINTS`).
pub const MAX_TRACE_JOINTS: usize = 8;

/// One control step of an arm run, field for field a `Telemetry` v2 record.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ArmTraceRow {
    /// Control time t_k (s).
    pub time_s: f64,
    /// Desired tip position, base frame (m).
    pub desired_tip_m: [f64; 3],
    /// Measured tip position (m).
    pub actual_tip_m: [f64; 3],
    /// Tip error desired − actual (m).
    pub error_m: [f64; 3],
    /// Joints N.
    pub joint_count: u32,
    /// Task dimension m.
    pub task_dimension: u32,
    /// The law's task error (m, rad); entries >= m are 0.
    pub task_error: [f64; MAX_TASK_DIMENSION],
    /// Measured joint positions (rad, m); entries >= N are 0.
    pub q_rad: [f64; MAX_TRACE_JOINTS],
    /// Measured joint rates (rad/s, m/s).
    pub qd_rad_s: [f64; MAX_TRACE_JOINTS],
    /// Commanded torque (N·m, N).
    pub tau_nm: [f64; MAX_TRACE_JOINTS],
    /// Velocity gains per task coordinate (1/s).
    pub kv_per_s: [f64; MAX_TASK_DIMENSION],
    /// Position gains per task coordinate (1/s²).
    pub kp_per_s2: [f64; MAX_TASK_DIMENSION],
    /// QP sweeps.
    pub qp_iterations: u32,
    /// QP outcome code (`pointwise_driver::wire::qp_status_code`).
    pub qp_status: u32,
    /// Bit i set when joint i's torque is at its bound.
    pub active_bounds: u32,
    /// Fallback code (`pointwise_driver::wire::fallback_code`).
    pub fallback: u32,
}

impl ArmTraceRow {
    /// The row for one cycle on the measured state.
    pub fn new<const N: usize>(step: &ArmControlStep<N>, measured: &ArmState<N>) -> Self {
        let mut row = Self {
            time_s: step.t_s,
            desired_tip_m: step.desired_tip_m,
            actual_tip_m: step.actual_tip_m,
            error_m: step.error_m,
            joint_count: N as u32,
            task_dimension: step.task_dimension,
            task_error: step.task_error,
            kv_per_s: step.kv_per_s,
            kp_per_s2: step.kp_per_s2,
            qp_iterations: step.qp_iterations,
            qp_status: qp_status_code(step.qp_status),
            active_bounds: step.active_bounds,
            fallback: fallback_code(step.fallback),
            ..Self::default()
        };
        let tau = step.tau.nm();
        for i in 0..N.min(MAX_TRACE_JOINTS) {
            row.q_rad[i] = measured.q[i];
            row.qd_rad_s[i] = measured.qd[i];
            row.tau_nm[i] = tau[i];
        }
        row
    }

    /// The tip's distance from the desired point (m).
    pub fn tip_error_m(&self) -> f64 {
        let e = self.error_m;
        (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt()
    }
}

/// The column names of an arm `trace.csv` for `joints` joints and a task of
/// dimension `task_dimension`, in file order.
pub fn arm_trace_header(joints: usize, task_dimension: usize) -> Vec<String> {
    let mut h: Vec<String> = ["time_s", "xd_m", "yd_m", "zd_m", "x_m", "y_m", "z_m"]
        .into_iter()
        .chain(["ex_m", "ey_m", "ez_m"])
        .map(String::from)
        .collect();
    h.extend((1..=task_dimension).map(|i| format!("task_error{i}")));
    h.extend((1..=joints).map(|i| format!("q{i}_rad")));
    h.extend((1..=joints).map(|i| format!("qd{i}_rad_s")));
    h.extend((1..=joints).map(|i| format!("tau{i}_nm")));
    h.extend((1..=task_dimension).map(|i| format!("kv{i}_per_s")));
    h.extend((1..=task_dimension).map(|i| format!("kp{i}_per_s2")));
    h.extend(
        ["qp_iterations", "qp_status", "active_bounds", "fallback"]
            .into_iter()
            .map(String::from),
    );
    h
}

/// The cells of one row, in [`arm_trace_header`] order for the row's own
/// joint count and task dimension; floats in Rust's shortest round-trip
/// form (their `Display`), so the file holds every bit of every value.
pub fn format_arm_trace_row(r: &ArmTraceRow) -> Vec<String> {
    let n = (r.joint_count as usize).min(MAX_TRACE_JOINTS);
    let m = (r.task_dimension as usize).min(MAX_TASK_DIMENSION);
    let mut cells = vec![r.time_s.to_string()];
    for v in [r.desired_tip_m, r.actual_tip_m, r.error_m] {
        cells.extend(v.iter().map(f64::to_string));
    }
    cells.extend(r.task_error[..m].iter().map(f64::to_string));
    for v in [&r.q_rad, &r.qd_rad_s, &r.tau_nm] {
        cells.extend(v[..n].iter().map(f64::to_string));
    }
    cells.extend(r.kv_per_s[..m].iter().map(f64::to_string));
    cells.extend(r.kp_per_s2[..m].iter().map(f64::to_string));
    cells.extend(
        [r.qp_iterations, r.qp_status, r.active_bounds, r.fallback]
            .iter()
            .map(u32::to_string),
    );
    cells
}

/// Writes an arm trace: the header, then one line per row, `\n` line ends.
pub fn write_arm_trace_csv(
    w: &mut impl Write,
    joints: usize,
    task_dimension: usize,
    rows: &[ArmTraceRow],
) -> std::io::Result<()> {
    writeln!(w, "{}", arm_trace_header(joints, task_dimension).join(","))?;
    for r in rows {
        writeln!(w, "{}", format_arm_trace_row(r).join(","))?;
    }
    Ok(())
}

/// The summary of an arm run (`summary.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmSummary {
    /// Robot name.
    pub robot: String,
    /// Joints N.
    pub joints: usize,
    /// Task (`joint`, `planar-tip`, `tip-position`, `pose`).
    pub task: String,
    /// Law name.
    pub law: String,
    /// Factor on the masses of the controller's model.
    pub mass_scale: f64,
    /// Control steps N (samples k = 0..=N).
    pub steps: u64,
    /// Largest tip error, 3-D distance (mm).
    pub max_tip_error_mm: f64,
    /// Mean tip error (mm).
    pub mean_tip_error_mm: f64,
    /// Largest tip error over the second half of the run (mm).
    pub max_tip_error_second_half_mm: f64,
    /// Largest |task error| coordinate over the run (m or rad).
    pub max_abs_task_error: f64,
    /// Largest |τ_i| per joint (N·m, N).
    pub max_abs_torque_nm: Vec<f64>,
    /// Torque bound per joint (N·m, N).
    pub torque_bound_nm: Vec<f64>,
    /// Largest |τ_i| / τ_max,i over every joint and step (<= 1).
    pub max_torque_ratio: f64,
    /// Fraction of samples with some joint's torque at its bound.
    pub saturated_fraction: f64,
    /// Commanded torques checked against the bound (every joint of every step).
    pub torques_checked: u64,
    /// Of those, outside the bound or not finite (0: every torque in bound).
    pub torques_outside_bound: u64,
    /// Mean QP sweeps per step.
    pub qp_iterations_mean: f64,
    /// Largest QP sweeps in one step.
    pub qp_iterations_max: u32,
    /// Steps that used a fallback answer.
    pub fallbacks: u64,
    /// When the path was lost (s), if it was.
    pub tracking_lost_at_s: Option<f64>,
}

/// A finished arm run: its summary and trace.
#[derive(Debug, Clone)]
pub struct ArmRunRecord {
    /// The summary.
    pub summary: ArmSummary,
    /// One row per sample k = 0..=N.
    pub rows: Vec<ArmTraceRow>,
}

impl ArmRunRecord {
    /// Writes DIR/trace.csv and DIR/summary.json (both staged, then put in place).
    pub fn write_to(&self, dir: &std::path::Path) -> Result<(), WriteError> {
        output::create_dir(dir)?;
        let (n, m) = self.rows.first().map_or((0, 0), |r| {
            (r.joint_count as usize, r.task_dimension as usize)
        });
        let trace = output::stage(&dir.join("trace.csv"), |f| {
            write_arm_trace_csv(f, n, m, &self.rows)
        })?;
        let json = serde_json::to_string_pretty(&self.summary).map_err(std::io::Error::other);
        let summary = output::stage(&dir.join("summary.json"), |f| {
            f.write_all((json? + "\n").as_bytes())
        })?;
        output::commit_all([trace, summary])
    }
}

/// Runs the scenario's N control steps in-process and samples k = 0..=N:
/// at each k the controller sees the plant's measured state at t_k; for
/// k < N the plant then integrates one period under that torque (zero-order
/// hold). Every torque is checked against the scenario's bound.
pub fn run_arm_offline(scenario: &ArmScenario) -> Result<ArmRunRecord, SettingsError> {
    dispatch(scenario, Offline)?
}

struct Offline;

impl WithJointCount for Offline {
    type Output = Result<ArmRunRecord, SettingsError>;

    fn run<const N: usize>(self, scenario: &ArmScenario) -> Self::Output
    where
        Joints<N>: SupportedJoints<N>,
    {
        let mut controller = scenario.make_controller::<N>()?;
        let mut plant = scenario.make_plant::<N>()?;
        let limits = scenario.limits::<N>()?;
        let bound = limits.max_nm();
        let mut rows = Vec::with_capacity(scenario.steps as usize + 1);
        let mut s = Totals::default();
        let mut max_tau = vec![0.0f64; N];
        for k in 0..=scenario.steps {
            let measured = plant.measure();
            let step = controller.step(scenario.time_of_step(k), &measured);
            let tau = step.tau.nm();
            for i in 0..N {
                s.checked += 1;
                if !(tau[i].is_finite() && tau[i].abs() <= bound[i]) {
                    s.outside += 1;
                }
                max_tau[i] = max_tau[i].max(tau[i].abs());
                if bound[i] > 0.0 {
                    s.max_ratio = s.max_ratio.max(tau[i].abs() / bound[i]);
                }
            }
            let row = ArmTraceRow::new(&step, &measured);
            s.add(&row, k * 2 >= scenario.steps);
            rows.push(row);
            if k < scenario.steps {
                plant.step(&step.tau);
            }
        }
        let samples = rows.len() as f64;
        let config = &scenario.config;
        let summary = ArmSummary {
            robot: config.robot.name.clone(),
            joints: N,
            task: task_name(scenario).into(),
            law: config.law.kind.name().into(),
            mass_scale: config.controller_model.mass_scale,
            steps: scenario.steps,
            max_tip_error_mm: s.max_error_m * 1e3,
            mean_tip_error_mm: s.error_sum_m / s.error_samples.max(1) as f64 * 1e3,
            max_tip_error_second_half_mm: s.max_second_half_m * 1e3,
            max_abs_task_error: s.max_task_error,
            max_abs_torque_nm: max_tau,
            torque_bound_nm: bound.iter().copied().collect(),
            max_torque_ratio: s.max_ratio,
            saturated_fraction: s.saturated as f64 / samples,
            torques_checked: s.checked,
            torques_outside_bound: s.outside,
            qp_iterations_mean: s.sweeps as f64 / samples,
            qp_iterations_max: s.sweeps_max,
            fallbacks: s.fallbacks,
            tracking_lost_at_s: controller.tracking_lost_at_s(),
        };
        Ok(ArmRunRecord { summary, rows })
    }
}

fn task_name(scenario: &ArmScenario) -> &'static str {
    use crate::config::arm::ArmTaskName;
    match scenario.config.task.kind {
        ArmTaskName::Joint => "joint",
        ArmTaskName::PlanarTip => "planar-tip",
        ArmTaskName::TipPosition => "tip-position",
        ArmTaskName::Pose => "pose",
    }
}

#[derive(Default)]
struct Totals {
    max_error_m: f64,
    max_second_half_m: f64,
    error_sum_m: f64,
    error_samples: u64,
    max_task_error: f64,
    saturated: u64,
    sweeps: u64,
    sweeps_max: u32,
    fallbacks: u64,
    checked: u64,
    outside: u64,
    max_ratio: f64,
}

impl Totals {
    fn add(&mut self, row: &ArmTraceRow, second_half: bool) {
        let e = row.tip_error_m();
        if e.is_finite() {
            self.max_error_m = self.max_error_m.max(e);
            if second_half {
                self.max_second_half_m = self.max_second_half_m.max(e);
            }
            self.error_sum_m += e;
            self.error_samples += 1;
        }
        for v in &row.task_error[..row.task_dimension as usize] {
            if v.is_finite() {
                self.max_task_error = self.max_task_error.max(v.abs());
            }
        }
        if row.active_bounds != 0 {
            self.saturated += 1;
        }
        self.sweeps += u64::from(row.qp_iterations);
        self.sweeps_max = self.sweeps_max.max(row.qp_iterations);
        if row.fallback != fallback_code(Fallback::None) {
            self.fallbacks += 1;
        }
    }
}
