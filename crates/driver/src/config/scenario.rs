//! A validated configuration turned into the parts a run needs.

use super::{Config, PathConfig};
use pointwise_core::control::Controller;
use pointwise_core::law::{
    AnyLaw, LawKind, PdOptimal, PdOptimalSettings, PointwiseOptimal, PointwiseOptimalSettings,
    Rmac, RmacSettings, TorqueLimits,
};
use pointwise_core::model::{Elbow, JointState2, Scara, ScaraParams, Task2};
use pointwise_core::path::{AnyPath, Circle, Path, QuinticLine};
use pointwise_core::plant::{Plant, PlantOptions};
use pointwise_core::qp::HildrethSettings;

/// Smallest |sin q2| allowed along the path: closer to the stretched or folded
/// arm, the Jacobian is too ill-conditioned to track a path through (about 1.1°).
pub const MIN_PATH_MANIPULABILITY: f64 = 0.02;

/// An out-of-range configuration value: which field and why, on one line.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioError {
    /// Dotted field name, e.g. `timing.plant_step_s`.
    pub field: String,
    /// What is wrong with it.
    pub message: String,
}

impl std::fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.field, self.message)
    }
}

impl std::error::Error for ScenarioError {}

fn invalid(field: impl Into<String>, message: impl Into<String>) -> ScenarioError {
    ScenarioError {
        field: field.into(),
        message: message.into(),
    }
}

fn positive(field: &str, v: f64) -> Result<f64, ScenarioError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(invalid(field, format!("{v} must be a finite number > 0")))
    }
}

fn non_negative(field: &str, v: f64) -> Result<f64, ScenarioError> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(invalid(field, format!("{v} must be a finite number >= 0")))
    }
}

fn non_negative2(field: &str, v: &[f64; 2]) -> Result<(), ScenarioError> {
    for (i, x) in v.iter().enumerate() {
        non_negative(&format!("{field}[{i}]"), *x)?;
    }
    Ok(())
}

fn positive2(field: &str, v: &[f64; 2]) -> Result<(), ScenarioError> {
    for (i, x) in v.iter().enumerate() {
        positive(&format!("{field}[{i}]"), *x)?;
    }
    Ok(())
}

/// Everything a run needs, validated: models, path, bound, timing, start state.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// The configuration it was built from.
    pub config: Config,
    /// The true arm (plant).
    pub true_model: Scara,
    /// The controller's model.
    pub controller_model: Scara,
    /// The desired path.
    pub path: AnyPath,
    /// The torque bound.
    pub limits: TorqueLimits,
    /// Control period T (s).
    pub control_period_s: f64,
    /// Plant RK4 steps per control period.
    pub substeps: u32,
    /// Number of control steps N (the run samples k = 0..=N).
    pub steps: u64,
    /// Initial joint state: at rest on the path's start point.
    pub initial_state: JointState2,
}

impl Scenario {
    /// Validates `config` and builds the run's parts.
    pub fn new(config: Config) -> Result<Self, ScenarioError> {
        let name = &config.robot.name;
        if name.is_empty()
            || !name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            return Err(invalid(
                "robot.name",
                format!("{name:?} must be non-empty ASCII letters, digits, '-' or '_'"),
            ));
        }
        let true_model = Scara::new(config.arm)
            .map_err(|e| invalid(format!("arm.{}", e.name), e.to_string()))?;
        let cm = &config.controller_model;
        positive("controller_model.mass_scale", cm.mass_scale)?;
        let scaled = config.arm.with_masses_scaled(cm.mass_scale);
        let controller_params = ScaraParams {
            m1_kg: cm.m1_kg.unwrap_or(scaled.m1_kg),
            m2_kg: cm.m2_kg.unwrap_or(scaled.m2_kg),
            mt_kg: cm.mt_kg.unwrap_or(scaled.mt_kg),
            l1_m: cm.l1_m.unwrap_or(scaled.l1_m),
            l2_m: cm.l2_m.unwrap_or(scaled.l2_m),
        };
        let controller_model = Scara::new(controller_params)
            .map_err(|e| invalid(format!("controller_model.{}", e.name), e.to_string()))?;
        let limits = TorqueLimits::new(config.limits.torque_max_nm)
            .map_err(|e| invalid(format!("limits.torque_max_nm[{}]", e.joint), e.to_string()))?;

        let t = &config.timing;
        let control_period_s = positive("timing.control_period_s", t.control_period_s)?;
        let plant_step_s = positive("timing.plant_step_s", t.plant_step_s)?;
        let ratio = control_period_s / plant_step_s;
        let substeps = ratio.round();
        if !(substeps >= 1.0 && (ratio - substeps).abs() <= 1e-9 * ratio && substeps <= 1e6) {
            return Err(invalid(
                "timing.plant_step_s",
                format!(
                    "{plant_step_s} s must divide timing.control_period_s = {control_period_s} s a whole number of times"
                ),
            ));
        }

        let (path, elbow) = build_path(&config.path)?;
        let duration_s = match t.duration_s {
            Some(d) => positive("timing.duration_s", d)?,
            None => path.duration_s(),
        };
        let steps = (duration_s / control_period_s + 1e-9).floor();
        if !(1.0..=1e9).contains(&steps) {
            return Err(invalid(
                "timing.duration_s",
                format!("{duration_s} s gives {steps} control steps; need 1 to 1e9"),
            ));
        }
        let steps = steps as u64;
        check_reach(&true_model, &path, elbow, duration_s)?;
        let start = path.sample(0.0).position;
        let q0 = true_model
            .inverse_kinematics(&start, elbow)
            .map_err(|e| invalid("path", format!("start point: {e}")))?;

        let law = &config.law;
        if !pointwise_core::law::check_weights(&law.q_weights) {
            return Err(invalid(
                "law.q_weights",
                "each weight must be a finite number > 0",
            ));
        }
        non_negative2("law.kv", &law.kv)?;
        non_negative2("law.kp", &law.kp)?;
        let pd = &law.pd_optimal;
        positive("law.pd_optimal.horizon_s", pd.horizon_s)?;
        non_negative("law.pd_optimal.ridge_relative", pd.ridge_relative)?;
        non_negative(
            "law.pointwise_optimal.ridge_relative",
            law.pointwise_optimal.ridge_relative,
        )?;
        if let Some(v) = &pd.joint_velocity_limit_rad_s {
            positive2("law.pd_optimal.joint_velocity_limit_rad_s", v)?;
        }
        if let Some(v) = &pd.torque_rate_limit_nm_s {
            positive2("law.pd_optimal.torque_rate_limit_nm_s", v)?;
        }
        positive("law.qp.tolerance", law.qp.tolerance)?;
        if law.qp.max_sweeps == 0 {
            return Err(invalid("law.qp.max_sweeps", "0 must be at least 1"));
        }
        if !law.singularity.is_valid() {
            return Err(invalid(
                "law.singularity",
                "threshold_m and max_damping_m must be finite numbers > 0",
            ));
        }

        let p = &config.plant;
        non_negative2(
            "plant.viscous_friction_nm_s_rad",
            &p.viscous_friction_nm_s_rad,
        )?;
        non_negative2("plant.coulomb_friction_nm", &p.coulomb_friction_nm)?;
        non_negative("plant.encoder_resolution_rad", p.encoder_resolution_rad)?;
        non_negative("plant.position_noise_rad", p.position_noise_rad)?;
        non_negative("plant.velocity_noise_rad_s", p.velocity_noise_rad_s)?;

        let sf = &config.safety;
        if sf.command_timeout_periods == 0 {
            return Err(invalid(
                "safety.command_timeout_periods",
                "0 must be at least 1",
            ));
        }
        if sf.state_timeout_periods == 0 {
            return Err(invalid(
                "safety.state_timeout_periods",
                "0 must be at least 1",
            ));
        }
        non_negative2("safety.damping_nm_s_rad", &sf.damping_nm_s_rad)?;
        positive2(
            "safety.joint_velocity_limit_rad_s",
            &sf.joint_velocity_limit_rad_s,
        )?;
        for (i, [lo, hi]) in sf.joint_position_limits_rad.iter().enumerate() {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(invalid(
                    format!("safety.joint_position_limits_rad[{i}]"),
                    format!("[{lo}, {hi}] must be finite with lower < upper"),
                ));
            }
            if !(lo..=hi).contains(&&q0[i]) {
                return Err(invalid(
                    format!("safety.joint_position_limits_rad[{i}]"),
                    format!("[{lo}, {hi}] excludes the start angle {:.4} rad", q0[i]),
                ));
            }
        }

        let rt = &config.realtime;
        if rt.fifo_priority > 99 {
            return Err(invalid(
                "realtime.fifo_priority",
                format!("{} must be 0 (off) or 1..=99", rt.fifo_priority),
            ));
        }
        let spin = non_negative("realtime.spin_finish_s", rt.spin_finish_s)?;
        if spin >= control_period_s {
            return Err(invalid(
                "realtime.spin_finish_s",
                format!("{spin} s must be shorter than the control period {control_period_s} s"),
            ));
        }
        if !config
            .ipc
            .prefix
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_/.".contains(c))
        {
            return Err(invalid(
                "ipc.prefix",
                "may hold only ASCII letters, digits, '-', '_', '/' and '.'",
            ));
        }

        Ok(Self {
            true_model,
            controller_model,
            path,
            limits,
            control_period_s,
            substeps: substeps as u32,
            steps,
            initial_state: JointState2 {
                q: q0,
                qd: Default::default(),
            },
            config,
        })
    }

    /// Control time t_k = k T (s), computed the same way by every process.
    pub fn time_of_step(&self, k: u64) -> f64 {
        k as f64 * self.control_period_s
    }

    /// Hildreth settings from the config.
    pub fn qp_settings(&self) -> HildrethSettings {
        let q = &self.config.law.qp;
        HildrethSettings {
            tolerance: q.tolerance,
            max_sweeps: q.max_sweeps,
            warm_start: q.warm_start,
        }
    }

    /// A fresh instance of the configured law.
    pub fn make_law(&self) -> AnyLaw {
        let law = &self.config.law;
        let damping = law.singularity;
        match law.kind {
            LawKind::Rmac => AnyLaw::Rmac(Rmac::new(
                RmacSettings {
                    kv: law.kv,
                    kp: law.kp,
                    damping,
                },
                self.limits,
            )),
            LawKind::PointwiseOptimal => AnyLaw::PointwiseOptimal(PointwiseOptimal::new(
                PointwiseOptimalSettings {
                    kv: law.kv,
                    kp: law.kp,
                    q_weights: law.q_weights,
                    ridge_relative: law.pointwise_optimal.ridge_relative,
                    damping,
                    qp: self.qp_settings(),
                },
                self.limits,
            )),
            LawKind::PdOptimal => {
                let pd = &law.pd_optimal;
                AnyLaw::PdOptimal(PdOptimal::new(
                    PdOptimalSettings {
                        q_weights: law.q_weights,
                        target: pd.target,
                        horizon_s: pd.horizon_s,
                        ridge_relative: pd.ridge_relative,
                        control_period_s: self.control_period_s,
                        joint_velocity_limit_rad_s: pd.joint_velocity_limit_rad_s,
                        torque_rate_limit_nm_s: pd.torque_rate_limit_nm_s,
                        damping,
                        qp: self.qp_settings(),
                    },
                    self.limits,
                ))
            }
        }
    }

    /// A fresh controller: the controller's model, the path, a fresh law and the bound.
    pub fn make_controller(&self) -> Controller {
        Controller::new(
            self.controller_model,
            self.path,
            self.make_law(),
            self.limits,
        )
    }

    /// A fresh plant at the initial state.
    pub fn make_plant(&self) -> Plant {
        let p = &self.config.plant;
        Plant::new(
            self.true_model,
            self.limits,
            PlantOptions {
                step_s: self.control_period_s / self.substeps as f64,
                substeps: self.substeps,
                viscous_friction_nm_s_rad: p.viscous_friction_nm_s_rad,
                coulomb_friction_nm: p.coulomb_friction_nm,
                encoder_resolution_rad: p.encoder_resolution_rad,
                position_noise_rad: p.position_noise_rad,
                velocity_noise_rad_s: p.velocity_noise_rad_s,
                noise_seed: p.noise_seed,
            },
            self.initial_state,
        )
    }
}

fn build_path(cfg: &PathConfig) -> Result<(AnyPath, Elbow), ScenarioError> {
    match *cfg {
        PathConfig::Circle {
            center_m,
            radius_m,
            speed_m_s,
            start_angle_rad,
            laps,
            elbow,
        } => {
            positive("path.radius_m", radius_m)?;
            positive("path.speed_m_s", speed_m_s)?;
            positive("path.laps", laps)?;
            let c = Circle::new(
                Task2::from(center_m),
                radius_m,
                speed_m_s,
                start_angle_rad,
                laps,
            )
            .ok_or_else(|| invalid("path", "circle parameters must be finite"))?;
            Ok((AnyPath::Circle(c), elbow))
        }
        PathConfig::Line {
            start_m,
            end_m,
            duration_s,
            elbow,
        } => {
            positive("path.duration_s", duration_s)?;
            let l = QuinticLine::new(Task2::from(start_m), Task2::from(end_m), duration_s)
                .ok_or_else(|| invalid("path", "line end points must be finite"))?;
            Ok((AnyPath::Line(l), elbow))
        }
    }
}

/// Rejects paths that leave the arm's reach or pass near a singularity.
fn check_reach(
    model: &Scara,
    path: &AnyPath,
    elbow: Elbow,
    duration_s: f64,
) -> Result<(), ScenarioError> {
    let samples = 2000;
    for i in 0..=samples {
        let t = duration_s * i as f64 / samples as f64;
        let x = path.sample(t).position;
        let q = model.inverse_kinematics(&x, elbow).map_err(|e| {
            invalid(
                "path",
                format!("at t = {t:.3} s, ({:.4}, {:.4}) m: {e}", x[0], x[1]),
            )
        })?;
        if model.manipulability(&q) < MIN_PATH_MANIPULABILITY {
            return Err(invalid(
                "path",
                format!(
                    "at t = {t:.3} s, ({:.4}, {:.4}) m passes through a singularity (|sin q2| = {:.4} < {MIN_PATH_MANIPULABILITY})",
                    x[0],
                    x[1],
                    model.manipulability(&q)
                ),
            ));
        }
    }
    Ok(())
}
