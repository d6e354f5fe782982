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

use super::record::LawSpan;
use super::trace::{cell, read_named_columns, TraceCsvError, TraceCsvProblem, TraceRow};
use super::verdict::{self, NonFinite, NonFiniteMonitor, Sample};
use crate::config::arm::TipPayload;
use crate::config::{dispatch, ArmScenario, WithJointCount};
use crate::ipc::Telemetry;
use crate::output::{self, WriteError};
use pointwise_core::arm::ArmState;
use pointwise_core::control::arm::tracked_error;
use pointwise_core::control::tracking::{TrackingMonitor, TrackingSettings};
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

/// Reads an arm `trace.csv` (the columns of [`arm_trace_header`]; the joint
/// count and task dimension are those of the header's `q{i}_rad` and
/// `task_error{i}` columns): exactly the rows [`write_arm_trace_csv`] wrote,
/// found by name like the SCARA's trace (extra columns ignored).
pub fn read_arm_trace_csv(text: &str) -> Result<Vec<ArmTraceRow>, TraceCsvError> {
    let shape = std::cell::Cell::new((0, 0));
    read_named_columns(
        text,
        |header| {
            let count = |name: &dyn Fn(usize) -> String| {
                (1..)
                    .take_while(|i| header.contains(&name(*i).as_str()))
                    .count()
            };
            let joints = count(&|i| format!("q{i}_rad")).min(MAX_TRACE_JOINTS);
            let task_dimension = count(&|i| format!("task_error{i}")).min(MAX_TASK_DIMENSION);
            shape.set((joints, task_dimension));
            if joints == 0 {
                return Err(TraceCsvProblem::MissingColumn("q1_rad".into()));
            }
            Ok(arm_trace_header(joints, task_dimension))
        },
        |cells| {
            let (joints, task_dimension) = shape.get();
            let mut next = |row: &mut f64| -> Result<(), TraceCsvProblem> {
                let (name, text) = cells.next().unwrap_or_default();
                *row = cell(name, Some(text))?;
                Ok(())
            };
            let mut r = ArmTraceRow {
                joint_count: joints as u32,
                task_dimension: task_dimension as u32,
                ..ArmTraceRow::default()
            };
            next(&mut r.time_s)?;
            for v in [&mut r.desired_tip_m, &mut r.actual_tip_m, &mut r.error_m] {
                v.iter_mut().try_for_each(&mut next)?;
            }
            r.task_error[..task_dimension]
                .iter_mut()
                .try_for_each(&mut next)?;
            for v in [&mut r.q_rad, &mut r.qd_rad_s, &mut r.tau_nm] {
                v[..joints].iter_mut().try_for_each(&mut next)?;
            }
            r.kv_per_s[..task_dimension]
                .iter_mut()
                .try_for_each(&mut next)?;
            r.kp_per_s2[..task_dimension]
                .iter_mut()
                .try_for_each(&mut next)?;
            for v in [
                &mut r.qp_iterations,
                &mut r.qp_status,
                &mut r.active_bounds,
                &mut r.fallback,
            ] {
                let (name, text) = cells.next().unwrap_or_default();
                *v = cell(name, Some(text))?;
            }
            Ok(r)
        },
    )
}

impl From<&Telemetry> for ArmTraceRow {
    /// The arm trace row a telemetry record describes (field for field).
    fn from(t: &Telemetry) -> Self {
        Self {
            time_s: t.time_s,
            desired_tip_m: t.desired_tip_m,
            actual_tip_m: t.actual_tip_m,
            error_m: t.error_m,
            joint_count: t.joint_count,
            task_dimension: t.task_dimension,
            task_error: t.task_error,
            q_rad: t.q_rad,
            qd_rad_s: t.qd_rad_s,
            tau_nm: t.tau_nm,
            kv_per_s: t.kv_per_s,
            kp_per_s2: t.kp_per_s2,
            qp_iterations: t.qp_iterations,
            qp_status: t.qp_status,
            active_bounds: t.active_bounds,
            fallback: t.fallback,
        }
    }
}

impl From<&TraceRow> for ArmTraceRow {
    /// A SCARA trace row in the arm's shape: two joints, the tip in the
    /// plane z = 0, two task coordinates (x, y) with their gains (QP status,
    /// bounds and fallback, which the SCARA's trace does not hold, 0).
    fn from(r: &TraceRow) -> Self {
        let mut row = Self {
            time_s: r.t,
            desired_tip_m: [r.xd[0], r.xd[1], 0.0],
            actual_tip_m: [r.x[0], r.x[1], 0.0],
            error_m: [r.e[0], r.e[1], 0.0],
            joint_count: 2,
            task_dimension: 2,
            qp_iterations: r.qp_iterations,
            ..Self::default()
        };
        row.task_error[..2].copy_from_slice(&r.e);
        row.q_rad[..2].copy_from_slice(&r.q);
        row.qd_rad_s[..2].copy_from_slice(&r.qd);
        row.tau_nm[..2].copy_from_slice(&r.tau);
        row.kv_per_s[..2].copy_from_slice(&r.gains[..2]);
        row.kp_per_s2[..2].copy_from_slice(&r.gains[2..]);
        row
    }
}

/// The summary of an arm run (`summary.json`; a launch adds its loop
/// figures beside these keys).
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
    /// Every law the run used, in order, each from the step it first
    /// answered (the SCARA's key; an arm's controller takes no switch, so
    /// one entry).
    #[serde(default)]
    pub laws: Vec<LawSpan>,
    /// Factor on the masses of the controller's model.
    pub mass_scale: f64,
    /// Control steps N (samples k = 0..=N).
    pub steps: u64,
    /// Samples summarised (N + 1 for a complete run; one per control step
    /// answered for a launch).
    pub samples: u64,
    /// Largest tip error, 3-D distance (mm); unknown (NaN, `null` in JSON)
    /// when the run went non-finite (see `non_finite`), as are the other
    /// error figures.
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
    /// Commanded torques checked against the bound (every joint of every
    /// step; of a launch, of every command published).
    pub torques_checked: u64,
    /// Of those, outside the bound or not finite (0: every torque in bound).
    pub torques_outside_bound: u64,
    /// Mean QP sweeps per step.
    pub qp_iterations_mean: f64,
    /// Largest QP sweeps in one step.
    pub qp_iterations_max: u32,
    /// Steps that used a fallback answer.
    pub fallbacks: u64,
    /// True when the run lost its path (the SCARA's rule and key: the
    /// tracked tip error stayed above `tracking.lost_error_m` for
    /// `tracking.lost_after_s`).
    pub tracking_lost: bool,
    /// The control step at which the path was lost; null when it was not.
    pub tracking_lost_step: Option<u64>,
    /// When the path was lost (s), if it was.
    pub tracking_lost_at_s: Option<f64>,
    /// Where the run first went non-finite and how the controller answered
    /// it; null when it stayed finite (see [`crate::sim::verdict`]).
    pub non_finite: Option<NonFinite>,
    /// The payload on the tip (mass, centre of mass and inertia about it,
    /// tip frame) as identified online at the run's end (`[identification]
    /// method = "rls"`); omitted when identification is off or the run's
    /// figures came over IPC.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub identified_payload: Option<TipPayload>,
}

impl ArmSummary {
    /// The warning line of a run that lost its path (without `warning: `),
    /// in the SCARA's form, or `None` when it kept it.
    pub fn tracking_lost_warning(&self, tracking: &TrackingSettings) -> Option<String> {
        verdict::tracking_lost_warning(self.tracking_lost_step, tracking)
    }

    /// The tip error figures of a summary line: `tip error max X mm, mean Y
    /// mm`, or where the run went non-finite.
    pub fn tip_error_text(&self) -> String {
        match &self.non_finite {
            Some(n) => format!("tip error unknown ({})", n.figure()),
            None => format!(
                "tip error max {:.3} mm, mean {:.3} mm",
                self.max_tip_error_mm, self.mean_tip_error_mm
            ),
        }
    }
}

/// Accumulates an [`ArmSummary`] sample by sample, without storing the
/// rows: the one summary of an arm run, offline ([`run_arm_offline`]) or
/// launched (from telemetry).
#[derive(Debug, Clone)]
pub struct ArmSummaryBuilder {
    summary: ArmSummary,
    totals: Totals,
    tracking: TrackingMonitor,
    non_finite: NonFiniteMonitor,
    planar: bool,
    control_period_s: f64,
}

impl ArmSummaryBuilder {
    /// An empty summary of this scenario.
    pub fn new(scenario: &ArmScenario) -> Self {
        use crate::config::arm::ArmTaskName;
        let config = &scenario.config;
        let n = scenario.joint_count();
        Self {
            summary: ArmSummary {
                robot: config.robot.name.clone(),
                joints: n,
                task: scenario.config.task.kind.name().into(),
                law: config.law.kind.name().into(),
                laws: vec![LawSpan::starting(config.law.kind.name())],
                mass_scale: config.controller_model.mass_scale,
                steps: scenario.steps,
                samples: 0,
                max_tip_error_mm: 0.0,
                mean_tip_error_mm: 0.0,
                max_tip_error_second_half_mm: 0.0,
                max_abs_task_error: 0.0,
                max_abs_torque_nm: vec![0.0; n],
                torque_bound_nm: scenario.torque_max_nm.clone(),
                max_torque_ratio: 0.0,
                saturated_fraction: 0.0,
                torques_checked: 0,
                torques_outside_bound: 0,
                qp_iterations_mean: 0.0,
                qp_iterations_max: 0,
                fallbacks: 0,
                tracking_lost: false,
                tracking_lost_step: None,
                tracking_lost_at_s: None,
                non_finite: None,
                identified_payload: None,
            },
            totals: Totals::default(),
            tracking: TrackingMonitor::new(config.tracking),
            non_finite: NonFiniteMonitor::default(),
            planar: config.task.kind == ArmTaskName::PlanarTip,
            control_period_s: scenario.control_period_s,
        }
    }

    /// Checks one commanded torque (its first `joints` entries) against the
    /// bound: every command, also those a launch does not trace.
    pub fn check_torque(&mut self, tau_nm: &[f64]) {
        let s = &mut self.summary;
        for ((tau, bound), max) in tau_nm
            .iter()
            .zip(&s.torque_bound_nm)
            .zip(&mut s.max_abs_torque_nm)
        {
            s.torques_checked += 1;
            if !(tau.is_finite() && tau.abs() <= *bound) {
                s.torques_outside_bound += 1;
            }
            *max = max.max(tau.abs());
            if *bound > 0.0 {
                s.max_torque_ratio = s.max_torque_ratio.max(tau.abs() / bound);
            }
        }
    }

    /// Adds one sample (a control step); `safe_action`: the controller
    /// answered it with its safe action.
    pub fn add(&mut self, row: &ArmTraceRow, safe_action: bool) {
        let n = self.summary.joints.min(MAX_TRACE_JOINTS);
        let step = verdict::step_of(row.time_s, self.control_period_s);
        self.non_finite.observe(&Sample {
            step,
            time_s: row.time_s,
            q: &row.q_rad[..n],
            qd: &row.qd_rad_s[..n],
            error_m: &row.error_m,
            tau: &row.tau_nm[..n],
            law_torque_zeroed: row.fallback == fallback_code(Fallback::ZeroTorque),
            safe_action,
        });
        let s = &mut self.summary;
        s.samples += 1;
        self.totals.add(row, step * 2 >= s.steps);
        let tracked = tracked_error(self.planar, &row.error_m);
        if !s.tracking_lost && self.tracking.observe(row.time_s, tracked) {
            s.tracking_lost = true;
            s.tracking_lost_step = Some(step);
            s.tracking_lost_at_s = Some(row.time_s);
        }
    }

    /// Records the payload the controller identified online.
    pub fn set_identified_payload(&mut self, payload: Option<TipPayload>) {
        self.summary.identified_payload = payload;
    }

    /// The summary so far.
    pub fn finish(&self) -> ArmSummary {
        let t = &self.totals;
        let mut s = self.summary.clone();
        let samples = s.samples.max(1) as f64;
        s.max_tip_error_mm = t.max_error_m * 1e3;
        s.mean_tip_error_mm = t.error_sum_m / t.error_samples.max(1) as f64 * 1e3;
        s.max_tip_error_second_half_mm = t.max_second_half_m * 1e3;
        s.max_abs_task_error = t.max_task_error;
        s.saturated_fraction = t.saturated as f64 / samples;
        s.qp_iterations_mean = t.sweeps as f64 / samples;
        s.qp_iterations_max = t.sweeps_max;
        s.fallbacks = t.fallbacks;
        s.non_finite = self.non_finite.first();
        if s.non_finite.is_some() {
            // Unknown, not the figures of the samples that stayed finite.
            s.max_tip_error_mm = f64::NAN;
            s.mean_tip_error_mm = f64::NAN;
            s.max_tip_error_second_half_mm = f64::NAN;
            s.max_abs_task_error = f64::NAN;
        }
        s
    }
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
        let mut rows = Vec::with_capacity(scenario.steps as usize + 1);
        let mut summary = ArmSummaryBuilder::new(scenario);
        for k in 0..=scenario.steps {
            let measured = plant.measure();
            let step = controller.step(scenario.time_of_step(k), &measured);
            summary.check_torque(&step.tau.to_array());
            let row = ArmTraceRow::new(&step, &measured);
            summary.add(&row, false);
            rows.push(row);
            if k < scenario.steps {
                plant.step(&step.tau);
            }
        }
        summary.set_identified_payload(
            controller
                .identification()
                .map(|id| TipPayload::from(id.payload())),
        );
        let summary = summary.finish();
        Ok(ArmRunRecord { summary, rows })
    }
}

#[derive(Debug, Clone, Default)]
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::verdict::{NonFiniteCause, NonFiniteReaction};

    /// A row whose every written value differs, with long shortest forms.
    fn distinct_row(joints: usize, task_dimension: usize, k: u32) -> ArmTraceRow {
        let mut v = (0..)
            .map(|i: u32| (f64::from(k) + 1.0) * std::f64::consts::PI / f64::from(i + 2) - 0.5);
        let mut r = ArmTraceRow {
            time_s: v.next().unwrap(),
            joint_count: joints as u32,
            task_dimension: task_dimension as u32,
            qp_iterations: 3 + k,
            qp_status: 1,
            active_bounds: 5,
            fallback: 2,
            ..ArmTraceRow::default()
        };
        for a in [&mut r.desired_tip_m, &mut r.actual_tip_m, &mut r.error_m] {
            a.iter_mut().for_each(|x| *x = v.next().unwrap());
        }
        for a in [&mut r.task_error, &mut r.kv_per_s, &mut r.kp_per_s2] {
            a[..task_dimension]
                .iter_mut()
                .for_each(|x| *x = v.next().unwrap());
        }
        for a in [&mut r.q_rad, &mut r.qd_rad_s, &mut r.tau_nm] {
            a[..joints].iter_mut().for_each(|x| *x = -v.next().unwrap());
        }
        r
    }

    #[test]
    fn arm_traces_of_any_shape_read_back_bit_for_bit() {
        for (joints, task_dimension) in [(7, 3), (6, 6), (2, 2), (3, 3)] {
            let rows: Vec<ArmTraceRow> = (0..4)
                .map(|k| distinct_row(joints, task_dimension, k))
                .collect();
            let mut text = Vec::new();
            write_arm_trace_csv(&mut text, joints, task_dimension, &rows).unwrap();
            let back = read_arm_trace_csv(std::str::from_utf8(&text).unwrap()).unwrap();
            assert_eq!(back, rows, "{joints} joints, task {task_dimension}");
        }
        let err = read_arm_trace_csv("time_s,x_m\n0,1\n").unwrap_err();
        assert_eq!(err.to_string(), "line 1: missing column \"q1_rad\"");
        let mut text = Vec::new();
        write_arm_trace_csv(&mut text, 2, 2, &[distinct_row(2, 2, 0)]).unwrap();
        let text = String::from_utf8(text).unwrap();
        let bad = text.replacen("\n", "\nnope,", 1);
        let bad = bad.replacen(&format!("nope,{}", distinct_row(2, 2, 0).time_s), "nope", 1);
        assert_eq!(
            read_arm_trace_csv(&bad).unwrap_err().to_string(),
            "line 2: column \"time_s\": not a number: \"nope\""
        );
    }

    #[test]
    fn a_scara_row_in_the_arm_shape_keeps_every_value() {
        let scara = TraceRow {
            t: 0.25,
            xd: [1.0, 2.0],
            x: [3.0, 4.0],
            e: [5.0, 6.0],
            q: [7.0, 8.0],
            qd: [9.0, 10.0],
            tau: [11.0, 12.0],
            gains: [13.0, 14.0, 15.0, 16.0],
            qp_iterations: 17,
        };
        let r = ArmTraceRow::from(&scara);
        assert_eq!((r.joint_count, r.task_dimension), (2, 2));
        assert_eq!(r.time_s, 0.25);
        assert_eq!(r.desired_tip_m, [1.0, 2.0, 0.0]);
        assert_eq!(r.actual_tip_m, [3.0, 4.0, 0.0]);
        assert_eq!(&r.task_error[..2], &[5.0, 6.0]);
        assert_eq!(&r.tau_nm[..3], &[11.0, 12.0, 0.0]);
        assert_eq!(&r.kv_per_s[..2], &[13.0, 14.0]);
        assert_eq!(&r.kp_per_s2[..2], &[15.0, 16.0]);
        assert_eq!(r.qp_iterations, 17);
    }

    fn panda() -> ArmScenario {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/panda.toml");
        ArmScenario::load(&path).unwrap()
    }

    #[test]
    fn the_builder_over_a_run_s_rows_and_torques_gives_its_offline_summary() {
        let scenario = panda();
        let record = run_arm_offline(&scenario).unwrap();
        let mut again = ArmSummaryBuilder::new(&scenario);
        for row in &record.rows {
            again.check_torque(&row.tau_nm[..7]);
            again.add(row, false);
        }
        assert_eq!(again.finish(), record.summary);
        assert_eq!(record.summary.samples, scenario.steps + 1);
        assert_eq!(record.summary.non_finite, None);
    }

    #[test]
    fn a_plant_state_set_to_nan_makes_a_non_finite_run_with_unknown_error_figures() {
        let scenario = panda();
        let mut controller = scenario.make_controller::<7>().unwrap();
        let mut plant = scenario.make_plant::<7>().unwrap();
        let mut summary = ArmSummaryBuilder::new(&scenario);
        for k in 0..=100u64 {
            if k == 40 {
                let mut state = plant.true_state();
                state.q[3] = f64::NAN;
                plant.set_state(state);
            }
            let measured = plant.measure();
            let step = controller.step(scenario.time_of_step(k), &measured);
            summary.check_torque(&step.tau.to_array());
            summary.add(&ArmTraceRow::new(&step, &measured), false);
            plant.step(&step.tau);
        }
        let s = summary.finish();
        let n = s.non_finite.expect("a verdict");
        assert_eq!((n.step, n.cause), (40, NonFiniteCause::State));
        // The bound replaced the law's non-finite torque by zero.
        assert_eq!(n.reaction, NonFiniteReaction::ZeroTorque);
        assert_eq!(s.torques_outside_bound, 0);
        // Not the 0 mm (or the figures of steps 0..39) NaN comparisons leave.
        assert!(s.max_tip_error_mm.is_nan() && s.mean_tip_error_mm.is_nan());
        let json = serde_json::to_value(&s).unwrap();
        assert!(json["max_tip_error_mm"].is_null() && json["mean_tip_error_mm"].is_null());
        assert_eq!(json["non_finite"]["step"], 40);
        assert_eq!(
            s.tip_error_text(),
            "tip error unknown (non-finite from step 40)"
        );
    }
}
