//! A validated configuration turned into the parts a run needs.

use super::{Config, PathConfig, StartMotion};
use pointwise_core::arm::ArmTorqueLimits;
use pointwise_core::control::hold::SafeResponse;
use pointwise_core::control::{ArmController, ArmPath, ArmTaskKind, ScaraController};
use pointwise_core::law::TorqueLimits;
use pointwise_core::model::{
    scara_chain, Elbow, Joint2, JointState2, Scara, ScaraParams, SerialChain, Task2,
};
use pointwise_core::path::{AnyPath, Circle, Path, QuinticLine};
use pointwise_core::plant::{ArmPlant, PlantOptions};
use pointwise_core::settings::{positive, SettingsError};

/// Smallest |sin q2| allowed along the path: closer to the stretched or folded
/// arm, the Jacobian is too ill-conditioned to track a path through (about 1.1°).
pub const MIN_PATH_MANIPULABILITY: f64 = 0.02;

/// An out-of-range configuration value: which field and why, on one line.
pub type ScenarioError = SettingsError;

/// Most control steps one run may have (about 2 h 47 min at 1 kHz). Every
/// run keeps one trace row per step in memory (144 bytes each, so 1.4 GB at
/// this bound); a longer run is refused before anything starts rather than
/// aborting when the memory runs out. A controller that must run for longer
/// runs with `--hold`, which keeps no trace.
pub const MAX_STEPS: u64 = 10_000_000;

/// Largest torque bound a joint may have (N·m).
pub const MAX_TORQUE_NM: f64 = 1e5;

/// Range of the controller model's mass factor (dimensionless).
pub const MASS_SCALE_RANGE: (f64, f64) = (1e-3, 1e3);

fn invalid(field: impl Into<String>, message: impl Into<String>) -> ScenarioError {
    SettingsError::new(field, message)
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
    /// Initial joint state, from the `[start]` table: by default at rest on
    /// the path's start point.
    pub initial_state: JointState2,
}

impl Scenario {
    /// Validates `config` and builds the run's parts: each table checks
    /// itself (its errors named by their key path), then the checks that span
    /// tables (reach of the path, the start inside the joint limits).
    pub fn new(config: Config) -> Result<Self, ScenarioError> {
        config.robot.validate().map_err(|e| e.within("robot"))?;
        let true_model = Scara::new(config.arm)
            .map_err(|e| invalid(format!("arm.{}", e.name), e.to_string()))?;
        let controller_model = controller_model(&config)?;
        for (i, &t) in config.limits.torque_max_nm.iter().enumerate() {
            if !(t.is_finite() && t > 0.0 && t <= MAX_TORQUE_NM) {
                return Err(invalid(
                    format!("limits.torque_max_nm[{i}]"),
                    format!("{t:?} N·m must be a finite number > 0 and <= {MAX_TORQUE_NM:?} (a joint without torque cannot follow a path)"),
                ));
            }
        }
        let limits = TorqueLimits::new(config.limits.torque_max_nm)
            .map_err(|e| invalid(format!("limits.torque_max_nm[{}]", e.joint), e.to_string()))?;
        let substeps = config.timing.validate().map_err(|e| e.within("timing"))?;
        let control_period_s = config.timing.control_period_s;
        let (path, elbow) = build_path(&config.path)?;
        // The run's length comes from timing.duration_s, or else from the path.
        let (duration_s, duration_field) = match config.timing.duration_s {
            Some(d) => (positive("timing.duration_s", d)?, "timing.duration_s"),
            None => (path.duration_s(), "path"),
        };
        let steps = (duration_s / control_period_s + 1e-9).floor();
        if !(steps >= 1.0 && steps <= MAX_STEPS as f64) {
            return Err(invalid(
                duration_field,
                format!(
                    "a run of {duration_s:?} s gives {steps:?} control steps; a run has 1 to {MAX_STEPS} (set timing.duration_s, or run the controller with --hold)"
                ),
            ));
        }
        let steps = steps as u64;
        check_reach(&true_model, &path, elbow, control_period_s, steps)?;
        let initial_state = initial_state(&config, &true_model, &path, elbow)?;
        let q0 = initial_state.q;
        config
            .tracking
            .validate()
            .map_err(|e| e.within("tracking"))?;
        config.law.validate().map_err(|e| e.within("law"))?;
        config
            .identification
            .validate()
            .map_err(|e| e.within("identification"))?;
        config.plant.validate().map_err(|e| e.within("plant"))?;
        config.safety.validate().map_err(|e| e.within("safety"))?;
        for (i, [lo, hi]) in config.safety.joint_position_limits_rad.iter().enumerate() {
            if !(lo..=hi).contains(&&q0[i]) {
                return Err(invalid(
                    format!("safety.joint_position_limits_rad[{i}]"),
                    format!("[{lo:?}, {hi:?}] excludes the start angle {:.4} rad", q0[i]),
                ));
            }
        }
        for (i, vmax) in config.safety.joint_velocity_limit_rad_s.iter().enumerate() {
            let qd0 = initial_state.qd[i];
            if qd0.abs() > *vmax {
                return Err(invalid(
                    "start.motion",
                    format!("the start rate of joint {} is {qd0:.4} rad/s, beyond safety.joint_velocity_limit_rad_s[{i}] = {vmax:?}", i + 1),
                ));
            }
        }
        config
            .realtime
            .validate(control_period_s)
            .map_err(|e| e.within("realtime"))?;
        config.ipc.validate().map_err(|e| e.within("ipc"))?;

        let scenario = Self {
            true_model,
            controller_model,
            path,
            limits,
            control_period_s,
            substeps,
            steps,
            initial_state,
            config,
        };
        // The one controller core checks the law again, as it will at
        // every start: a law it refuses is refused here, naming its field.
        scenario.controller()?;
        Ok(scenario)
    }

    /// Control time t_k = k T (s), computed the same way by every process.
    pub fn time_of_step(&self, k: u64) -> f64 {
        k as f64 * self.control_period_s
    }

    /// A fresh controller: the one controller core on the controller's
    /// model, tracking the tip's x-y on the path, with a fresh law, the
    /// bound, the tracking verdict, the run's end (t_N) and, when
    /// `[identification]` asks for it, a fresh estimate of the model's masses.
    pub fn make_controller(&self) -> ScaraController {
        self.controller()
            .expect("Scenario::new has built this scenario's controller")
    }

    /// [`make_controller`](Self::make_controller), or the setting the
    /// controller refuses (`law.<field>`, `tracking.<field>`).
    fn controller(&self) -> Result<ScaraController, ScenarioError> {
        Ok(ArmController::new(
            self.controller_model,
            ArmPath::Planar(self.path),
            ArmTaskKind::PlanarTip,
            &self.config.law.choice(self.control_period_s),
            None,
            self.arm_limits(),
            self.config.tracking,
        )?
        .with_run_end(self.time_of_step(self.steps))
        .with_identification(self.config.identification.build(
            &self.controller_model,
            &self.limits,
            self.control_period_s,
        )))
    }

    /// The torque bound as the arm torque type (the same numbers).
    pub fn arm_limits(&self) -> ArmTorqueLimits<2> {
        ArmTorqueLimits::new(self.limits.max_nm().into())
            .expect("a validated scenario's torque limits are finite and >= 0")
    }

    /// The true arm as a chain (vertical axes: no gravity load).
    pub fn true_chain(&self) -> SerialChain<2> {
        scara_chain(self.true_model.params()).expect("a validated SCARA is a valid chain")
    }

    /// The controller's model as a chain.
    pub fn controller_chain(&self) -> SerialChain<2> {
        scara_chain(self.controller_model.params()).expect("a validated SCARA is a valid chain")
    }

    /// The scenario's safe action on `model` (the arm's dynamics, for the
    /// hold) under the scenario's torque bound.
    pub fn safe_response(&self, model: SerialChain<2>) -> SafeResponse<2> {
        let safety = &self.config.safety;
        SafeResponse::new(
            safety.safe_action,
            safety.damping_nm_s_rad,
            safety.hold_gains(),
            model,
            self.arm_limits(),
        )
    }

    /// A fresh plant at the initial state: the one arm plant over the true
    /// SCARA's closed form.
    pub fn make_plant(&self) -> ArmPlant<2, Scara> {
        let options = PlantOptions {
            step_s: self.control_period_s / self.substeps as f64,
            substeps: self.substeps,
            effects: self.config.plant,
        };
        ArmPlant::new(self.true_model, options.into(), self.initial_state.into())
    }
}

/// The arm's state at t = 0 (the `[start]` table): the tip at the path's
/// start point plus `tip_offset_m`, on the path's elbow branch, at rest or
/// with the joint rates that give the tip the path's start velocity.
fn initial_state(
    config: &Config,
    model: &Scara,
    path: &AnyPath,
    elbow: Elbow,
) -> Result<JointState2, ScenarioError> {
    let start = &config.start;
    for (i, v) in start.tip_offset_m.iter().enumerate() {
        if !v.is_finite() {
            return Err(invalid(
                format!("start.tip_offset_m[{i}]"),
                format!("{v:?} m must be a finite number"),
            ));
        }
    }
    let path_start = path.sample(0.0);
    let offset = Task2::from(start.tip_offset_m);
    let tip = path_start.position + offset;
    let field = if offset == Task2::zeros() {
        "path"
    } else {
        "start.tip_offset_m"
    };
    let q = model.inverse_kinematics(&tip, elbow).map_err(|e| {
        invalid(
            field,
            format!("start point ({:.4}, {:.4}) m: {e}", tip[0], tip[1]),
        )
    })?;
    if model.manipulability(&q) < MIN_PATH_MANIPULABILITY {
        return Err(invalid(
            field,
            format!(
                "start point ({:.4}, {:.4}) m is at a singularity (|sin q2| = {:.4} < {MIN_PATH_MANIPULABILITY})",
                tip[0],
                tip[1],
                model.manipulability(&q)
            ),
        ));
    }
    let qd = match start.motion {
        StartMotion::AtRest => Joint2::zeros(),
        StartMotion::WithPath => model
            .jacobian(&q)
            .try_inverse()
            .map(|inv| inv * path_start.velocity)
            .ok_or_else(|| invalid("start.motion", "the Jacobian at the start is singular"))?,
    };
    Ok(JointState2 { q, qd })
}

/// The controller's model: the true arm with every mass scaled, unless a
/// parameter is set on its own.
fn controller_model(config: &Config) -> Result<Scara, ScenarioError> {
    let cm = &config.controller_model;
    let (lo, hi) = MASS_SCALE_RANGE;
    if !(cm.mass_scale.is_finite() && cm.mass_scale >= lo && cm.mass_scale <= hi) {
        return Err(invalid(
            "controller_model.mass_scale",
            format!(
                "{:?} must be a finite number from {lo:?} to {hi:?}",
                cm.mass_scale
            ),
        ));
    }
    let scaled = config.arm.with_masses_scaled(cm.mass_scale);
    let params = ScaraParams {
        m1_kg: cm.m1_kg.unwrap_or(scaled.m1_kg),
        m2_kg: cm.m2_kg.unwrap_or(scaled.m2_kg),
        mt_kg: cm.mt_kg.unwrap_or(scaled.mt_kg),
        l1_m: cm.l1_m.unwrap_or(scaled.l1_m),
        l2_m: cm.l2_m.unwrap_or(scaled.l2_m),
    };
    let overridden = |name: &str| match name {
        "m1_kg" => cm.m1_kg.is_some(),
        "m2_kg" => cm.m2_kg.is_some(),
        "mt_kg" => cm.mt_kg.is_some(),
        "l1_m" => cm.l1_m.is_some(),
        "l2_m" => cm.l2_m.is_some(),
        _ => false,
    };
    Scara::new(params).map_err(|e| {
        if overridden(e.name) {
            invalid(format!("controller_model.{}", e.name), e.to_string())
        } else {
            // A parameter not set here came from scaling the true arm.
            invalid(
                "controller_model.mass_scale",
                format!("{:?} scales the arm's {e}", cm.mass_scale),
            )
        }
    })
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

/// Rejects paths that leave the arm's reach (the annulus
/// `|l1 − l2| ≤ r ≤ l1 + l2`) or pass near a singularity, at the first
/// control step t_k = k T (k = 0..=steps) that does: the instants the
/// controller asks the path for.
fn check_reach(
    model: &Scara,
    path: &AnyPath,
    elbow: Elbow,
    control_period_s: f64,
    steps: u64,
) -> Result<(), ScenarioError> {
    for k in 0..=steps {
        let t = k as f64 * control_period_s;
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
