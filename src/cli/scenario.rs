//! `pointwise scenario`: the scenario as the daemons will run it, for drivers
//! written in other languages (docs/driver.md, "The resolved scenario").
//!
//! Without `--resolved` it prints the configuration with every default filled
//! in (TOML, or JSON with `--json`): the file `launch` hands its daemons. With
//! `--resolved` it prints what the library derives from it: service names,
//! substeps, the number of steps, the initial joint state (the inverse
//! kinematics of the path's start) and the settings a driver needs, so that a
//! driver reads them instead of re-implementing defaults and kinematics.

use super::{clock_parser, CliResult, ScenarioArgs};
use clap::Args;
use pointwise::config::arm::{ArmModelError, ArmPlantEffectsPerJoint};
use pointwise::config::{
    ArmScenario, ClockMode, Config, IpcConfig, PlantEffects, RealtimeConfig, SafetyConfig, Scenario,
};
use pointwise::ipc::services::{
    control_settings, event_settings, joint_state_settings, telemetry_settings, torque_settings,
    ControlSettings, EventSettings, PubSubSettings,
};
use pointwise::ipc::{
    ControlRequest, ControlResponse, Message, ServiceNames, Telemetry, TorqueCommand, JOINTS,
    LAYOUT_VERSION, MAX_JOINTS,
};
use pointwise::model::{Elbow, ScaraParams};
use pointwise::path::Path;
use serde::Serialize;

/// Name and version of the `--resolved --json` document; a change that
/// renames or removes a key bumps the version.
pub const SCHEMA: &str = "pointwise_scenario_v1";

/// Name and version of an arm scenario's `--resolved --json` document
/// (docs/driver.md, "The resolved arm scenario"); versioned as [`SCHEMA`].
pub const ARM_SCHEMA: &str = "pointwise_arm_scenario_v1";

/// `pointwise scenario`.
#[derive(Debug, Args)]
pub struct ScenarioShowArgs {
    /// Scenario and overrides.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Clock mode (overrides ipc.clock).
    #[arg(long, value_parser = clock_parser())]
    pub clock: Option<ClockMode>,
    /// Service-name prefix (overrides ipc.prefix).
    #[arg(long)]
    pub prefix: Option<String>,
    /// Print the resolved scenario (derived values) instead of the configuration.
    #[arg(long)]
    pub resolved: bool,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Prints the configuration or the resolved scenario on stdout.
pub fn run(args: &ScenarioShowArgs) -> CliResult {
    if let Some(arm) = args.scenario.arm_scenario() {
        return run_arm(args, arm?);
    }
    let mut config = args.scenario.config()?;
    if let Some(c) = args.clock {
        config.ipc.clock = c;
    }
    if let Some(p) = &args.prefix {
        config.ipc.prefix = p.clone();
    }
    let scenario = Scenario::new(config).map_err(pointwise::config::ConfigError::Invalid)?;
    match (args.resolved, args.json) {
        (false, false) => out!("{}", toml::to_string(&scenario.config)?),
        (false, true) => outln!("{}", serde_json::to_string_pretty(&scenario.config)?),
        (true, false) => out!("{}", text(&Resolved::of(&scenario))),
        (true, true) => outln!(
            "{}",
            serde_json::to_string_pretty(&Resolved::of(&scenario))?
        ),
    }?;
    Ok(())
}

/// `pointwise scenario` on an arm scenario: the overrides applied and the
/// scenario checked again; its URDF by absolute path, so the printed
/// configuration and document hold wherever they are read.
fn run_arm(args: &ScenarioShowArgs, arm: ArmScenario) -> CliResult {
    let mut config = arm.config.clone();
    if let Some(c) = args.clock {
        config.ipc.clock = c;
    }
    if let Some(p) = &args.prefix {
        config.ipc.prefix = p.clone();
    }
    config.robot.urdf = std::fs::canonicalize(&arm.urdf_path)
        .map_err(|e| format!("{}: {e}", arm.urdf_path.display()))?;
    let arm = ArmScenario::new(config, std::path::Path::new(""))
        .map_err(pointwise::config::ConfigError::Invalid)?;
    match (args.resolved, args.json) {
        (false, false) => out!("{}", toml::to_string(&arm.config)?),
        (false, true) => outln!("{}", serde_json::to_string_pretty(&arm.config)?),
        (true, false) => out!("{}", arm_text(&ArmResolved::of(&arm))),
        (true, true) => outln!("{}", serde_json::to_string_pretty(&ArmResolved::of(&arm))?),
    }?;
    Ok(())
}

/// The resolved scenario (`--resolved --json`). Every key is documented in
/// docs/driver.md; `tests/scenario.rs` checks the two against each other.
#[derive(Debug, Serialize)]
struct Resolved<'a> {
    schema: &'static str,
    robot: &'a str,
    ipc: Ipc,
    wire: Wire,
    timing: Timing,
    path: PathOut,
    limits: Limits,
    safety: Safety,
    initial_state: InitialState,
    arm: ScaraParams,
    plant: &'a PlantEffects,
    realtime: &'a RealtimeConfig,
    controller: Controller,
}

#[derive(Debug, Serialize)]
struct Ipc {
    prefix: String,
    clock: &'static str,
    wait: pointwise::config::WaitMode,
    services: Services,
}

#[derive(Debug, Serialize)]
struct Services {
    joint_state: String,
    joint_state_event: String,
    torque_cmd: String,
    torque_cmd_event: String,
    telemetry: String,
    control: String,
    plant_control: String,
}

#[derive(Debug, Serialize)]
struct Wire {
    layout_version: u32,
    /// The arm's joints: every message's `joint_count`.
    joints: usize,
    /// Entries of every joint array on the wire.
    max_joints: usize,
    messages: Messages,
    pubsub: PubSub,
    event: EventOut,
    /// Settings of both request-response services (control, plant_control).
    request_response: RequestResponseOut,
}

#[derive(Debug, Serialize)]
struct Messages {
    joint_state: MessageOut,
    torque_cmd: MessageOut,
    telemetry: MessageOut,
    control_request: MessageOut,
    control_response: MessageOut,
}

#[derive(Debug, Serialize)]
struct MessageOut {
    type_name: &'static str,
    size_bytes: usize,
    alignment_bytes: usize,
}

impl MessageOut {
    fn of<T: Message>() -> Self {
        Self {
            type_name: T::TYPE_NAME,
            size_bytes: std::mem::size_of::<T>(),
            alignment_bytes: std::mem::align_of::<T>(),
        }
    }
}

#[derive(Debug, Serialize)]
struct PubSub {
    joint_state: PubSubOut,
    torque_cmd: PubSubOut,
    telemetry: PubSubOut,
}

#[derive(Debug, Serialize)]
struct PubSubOut {
    max_publishers: usize,
    max_subscribers: usize,
    max_nodes: usize,
    subscriber_max_buffer_size: usize,
    subscriber_max_borrowed_samples: usize,
    history_size: usize,
    enable_safe_overflow: bool,
}

impl From<PubSubSettings> for PubSubOut {
    fn from(s: PubSubSettings) -> Self {
        Self {
            max_publishers: s.max_publishers,
            max_subscribers: s.max_subscribers,
            max_nodes: s.max_nodes,
            subscriber_max_buffer_size: s.subscriber_max_buffer_size,
            subscriber_max_borrowed_samples: s.subscriber_max_borrowed_samples,
            history_size: s.history_size,
            enable_safe_overflow: s.enable_safe_overflow,
        }
    }
}

#[derive(Debug, Serialize)]
struct EventOut {
    max_notifiers: usize,
    max_listeners: usize,
    max_nodes: usize,
    event_id_max_value: usize,
}

impl From<EventSettings> for EventOut {
    fn from(s: EventSettings) -> Self {
        Self {
            max_notifiers: s.max_notifiers,
            max_listeners: s.max_listeners,
            max_nodes: s.max_nodes,
            event_id_max_value: s.event_id_max_value,
        }
    }
}

#[derive(Debug, Serialize)]
struct RequestResponseOut {
    max_servers: usize,
    max_clients: usize,
    max_nodes: usize,
    max_active_requests_per_client: usize,
    max_loaned_requests: usize,
    max_response_buffer_size: usize,
    max_borrowed_responses_per_pending_response: usize,
    enable_safe_overflow_for_requests: bool,
    enable_safe_overflow_for_responses: bool,
    enable_fire_and_forget_requests: bool,
}

impl From<ControlSettings> for RequestResponseOut {
    fn from(s: ControlSettings) -> Self {
        Self {
            max_servers: s.max_servers,
            max_clients: s.max_clients,
            max_nodes: s.max_nodes,
            max_active_requests_per_client: s.max_active_requests_per_client,
            max_loaned_requests: s.max_loaned_requests,
            max_response_buffer_size: s.max_response_buffer_size,
            max_borrowed_responses_per_pending_response: s
                .max_borrowed_responses_per_pending_response,
            enable_safe_overflow_for_requests: s.enable_safe_overflow_for_requests,
            enable_safe_overflow_for_responses: s.enable_safe_overflow_for_responses,
            enable_fire_and_forget_requests: s.enable_fire_and_forget_requests,
        }
    }
}

#[derive(Debug, Serialize)]
struct Timing {
    control_period_s: f64,
    plant_step_s: f64,
    substeps: u32,
    steps: u64,
    samples: u64,
    time_of_step: &'static str,
    last_step_time_s: f64,
}

#[derive(Debug, Serialize)]
struct PathOut {
    kind: &'static str,
    start_m: [f64; 2],
    duration_s: f64,
    elbow: Elbow,
}

#[derive(Debug, Serialize)]
struct Limits {
    torque_max_nm: Vec<f64>,
}

#[derive(Debug, Serialize)]
struct Safety {
    command_timeout_periods: u32,
    command_timeout_s: f64,
    state_timeout_periods: u32,
    state_timeout_s: f64,
    safe_action: pointwise::config::SafeAction,
    damping_nm_s_rad: Vec<f64>,
    hold_frequency_rad_s: f64,
    hold_damping_ratio: f64,
    recovery: pointwise::config::FaultRecovery,
    joint_position_limits_rad: Vec<[f64; 2]>,
    joint_velocity_limit_rad_s: Vec<f64>,
}

impl Safety {
    /// The common settings with the per-joint values `damping`, `position`
    /// and `velocity`, the timeouts also in seconds at `period_s`.
    fn of(
        common: &SafetyConfig,
        period_s: f64,
        damping: &[f64],
        position: &[[f64; 2]],
        velocity: &[f64],
    ) -> Self {
        Self {
            command_timeout_periods: common.command_timeout_periods,
            command_timeout_s: common.command_timeout_periods as f64 * period_s,
            state_timeout_periods: common.state_timeout_periods,
            state_timeout_s: common.state_timeout_periods as f64 * period_s,
            safe_action: common.safe_action,
            damping_nm_s_rad: damping.to_vec(),
            hold_frequency_rad_s: common.hold_frequency_rad_s,
            hold_damping_ratio: common.hold_damping_ratio,
            recovery: common.recovery,
            joint_position_limits_rad: position.to_vec(),
            joint_velocity_limit_rad_s: velocity.to_vec(),
        }
    }
}

#[derive(Debug, Serialize)]
struct InitialState {
    q_rad: Vec<f64>,
    qd_rad_s: Vec<f64>,
}

#[derive(Debug, Serialize)]
struct Controller {
    law: &'static str,
    model: ScaraParams,
}

impl Ipc {
    fn of(ipc: &IpcConfig, robot: &str) -> Self {
        let names = ServiceNames::new(&ipc.prefix, robot);
        Self {
            prefix: ipc.prefix.clone(),
            clock: ipc.clock.name(),
            wait: ipc.wait,
            services: Services {
                joint_state: names.joint_state,
                joint_state_event: names.joint_state_event,
                torque_cmd: names.torque_cmd,
                torque_cmd_event: names.torque_cmd_event,
                telemetry: names.telemetry,
                control: names.control,
                plant_control: names.plant_control,
            },
        }
    }
}

impl Wire {
    fn of(joints: usize) -> Self {
        Self {
            layout_version: LAYOUT_VERSION,
            joints,
            max_joints: MAX_JOINTS,
            messages: Messages {
                joint_state: MessageOut::of::<pointwise::ipc::JointState>(),
                torque_cmd: MessageOut::of::<TorqueCommand>(),
                telemetry: MessageOut::of::<Telemetry>(),
                control_request: MessageOut::of::<ControlRequest>(),
                control_response: MessageOut::of::<ControlResponse>(),
            },
            pubsub: PubSub {
                joint_state: joint_state_settings().into(),
                torque_cmd: torque_settings().into(),
                telemetry: telemetry_settings().into(),
            },
            event: event_settings().into(),
            request_response: control_settings().into(),
        }
    }
}

impl Timing {
    /// `steps` periods of `period_s`, each integrated in `substeps` steps.
    fn of(period_s: f64, substeps: u32, steps: u64) -> Self {
        Self {
            control_period_s: period_s,
            // What the plants integrate with: T divided into whole substeps.
            plant_step_s: period_s / substeps as f64,
            substeps,
            steps,
            samples: steps + 1,
            time_of_step: "k * control_period_s",
            last_step_time_s: steps as f64 * period_s,
        }
    }
}

impl<'a> Resolved<'a> {
    fn of(s: &'a Scenario) -> Self {
        let c: &Config = &s.config;
        let (kind, elbow) = match c.path {
            pointwise::config::PathConfig::Circle { elbow, .. } => ("circle", elbow),
            pointwise::config::PathConfig::Line { elbow, .. } => ("line", elbow),
        };
        let sf = &c.safety;
        Self {
            schema: SCHEMA,
            robot: &c.robot.name,
            ipc: Ipc::of(&c.ipc, &c.robot.name),
            wire: Wire::of(JOINTS),
            timing: Timing::of(s.control_period_s, s.substeps, s.steps),
            path: PathOut {
                kind,
                start_m: s.path.sample(0.0).position.into(),
                duration_s: s.path.duration_s(),
                elbow,
            },
            limits: Limits {
                torque_max_nm: <[f64; 2]>::from(s.limits.max_nm()).to_vec(),
            },
            safety: Safety::of(
                sf,
                s.control_period_s,
                &sf.damping_nm_s_rad,
                &sf.joint_position_limits_rad,
                &sf.joint_velocity_limit_rad_s,
            ),
            initial_state: InitialState {
                q_rad: <[f64; 2]>::from(s.initial_state.q).to_vec(),
                qd_rad_s: <[f64; 2]>::from(s.initial_state.qd).to_vec(),
            },
            arm: *s.true_model.params(),
            plant: &c.plant,
            realtime: &c.realtime,
            controller: Controller {
                law: c.law.kind.name(),
                model: *s.controller_model.params(),
            },
        }
    }
}

/// The name serde gives a unit enum variant (`zero-torque`, `busy-poll`, ...).
fn name<T: Serialize>(v: &T) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|v| v.as_str().map(str::to_owned))
        .unwrap_or_default()
}

/// `on JOINT_STATE and TORQUE_CMD (CLOCK, WAIT wait)`.
fn services_text(ipc: &Ipc) -> String {
    format!(
        "on {} and {} ({}, {} wait)",
        ipc.services.joint_state,
        ipc.services.torque_cmd,
        ipc.clock,
        name(&ipc.wait)
    )
}

/// The `timing:` line.
fn timing_text(t: &Timing) -> String {
    format!(
        "timing: T = {} s, plant step {} s ({} substeps), K = {} steps, t_k = k T up to {} s",
        t.control_period_s, t.plant_step_s, t.substeps, t.steps, t.last_step_time_s
    )
}

/// The `safety:` line.
fn safety_text(sf: &Safety) -> String {
    format!(
        "safety: command timeout {} periods, state timeout {} periods, safe action {}, recovery {}",
        sf.command_timeout_periods,
        sf.state_timeout_periods,
        name(&sf.safe_action),
        name(&sf.recovery)
    )
}

/// The short human-readable form of `--resolved`.
fn text(r: &Resolved) -> String {
    let q = &r.initial_state.q_rad;
    let tau = &r.limits.torque_max_nm;
    format!(
        "robot {} {}\n{}\n\
         path: {} from ({}, {}) m, {} s, {} elbow\n\
         limits: |tau| <= ({}, {}) N·m\n{}\n\
         initial state: q = ({}, {}) rad, at rest\n\
         controller: {}\n",
        r.robot,
        services_text(&r.ipc),
        timing_text(&r.timing),
        r.path.kind,
        r.path.start_m[0],
        r.path.start_m[1],
        r.path.duration_s,
        name(&r.path.elbow),
        tau[0],
        tau[1],
        safety_text(&r.safety),
        q[0],
        q[1],
        r.controller.law,
    )
}

/// An arm scenario resolved (`--resolved --json` on a `[robot] urdf = ...`
/// file). The keys it shares with [`Resolved`] mean the same, with one entry
/// per joint; docs/driver.md lists every key, `tests/scenario.rs` checks it.
#[derive(Debug, Serialize)]
struct ArmResolved<'a> {
    schema: &'static str,
    robot: &'a str,
    ipc: Ipc,
    wire: Wire,
    timing: Timing,
    task: TaskOut,
    path: ArmPathOut,
    limits: Limits,
    safety: Safety,
    initial_state: InitialState,
    urdf: UrdfOut,
    plant: &'a ArmPlantEffectsPerJoint,
    realtime: &'a RealtimeConfig,
    controller: ArmControllerOut<'a>,
}

#[derive(Debug, Serialize)]
struct TaskOut {
    kind: pointwise::config::arm::ArmTaskName,
    dimension: usize,
}

#[derive(Debug, Serialize)]
struct ArmPathOut {
    kind: &'static str,
}

#[derive(Debug, Serialize)]
struct UrdfOut {
    path: String,
    base_link: String,
    tip_link: String,
    joint_names: Vec<String>,
    gravity_m_s2: [f64; 3],
}

#[derive(Debug, Serialize)]
struct ArmControllerOut<'a> {
    law: &'static str,
    model: &'a ArmModelError,
}

impl<'a> ArmResolved<'a> {
    fn of(s: &'a ArmScenario) -> Self {
        use pointwise::config::arm::ArmPathConfig;
        let c = &s.config;
        let sf = &s.safety;
        Self {
            schema: ARM_SCHEMA,
            robot: &c.robot.name,
            ipc: Ipc::of(&c.ipc, &c.robot.name),
            wire: Wire::of(s.joint_count()),
            timing: Timing::of(s.control_period_s, s.substeps, s.steps),
            task: TaskOut {
                kind: c.task.kind,
                dimension: s.task_dimension(),
            },
            path: ArmPathOut {
                kind: match c.path {
                    ArmPathConfig::Circle { .. } => "circle",
                    ArmPathConfig::Line { .. } => "line",
                    ArmPathConfig::JointQuintic { .. } => "joint-quintic",
                    ArmPathConfig::JointTrajectory { .. } => "joint-trajectory",
                },
            },
            limits: Limits {
                torque_max_nm: s.torque_max_nm.clone(),
            },
            safety: Safety::of(
                &sf.common,
                s.control_period_s,
                &sf.damping_nm_s_rad,
                &sf.joint_position_limits_rad,
                &sf.joint_velocity_limit_rad_s,
            ),
            initial_state: InitialState {
                q_rad: s.start_q.clone(),
                qd_rad_s: s.start_qd.clone(),
            },
            urdf: UrdfOut {
                path: s.urdf_path.display().to_string(),
                base_link: s.arm.base_link.clone(),
                tip_link: s.arm.tip_link.clone(),
                joint_names: s.arm.joints.iter().map(|j| j.name.clone()).collect(),
                gravity_m_s2: c.robot.gravity_m_s2,
            },
            plant: &s.plant_effects,
            realtime: &c.realtime,
            controller: ArmControllerOut {
                law: c.law.kind.name(),
                model: &s.model_error,
            },
        }
    }
}

/// Numbers as a short list: `(a, b, c)`.
fn list(values: &[f64]) -> String {
    let items: Vec<String> = values.iter().map(f64::to_string).collect();
    format!("({})", items.join(", "))
}

/// The short human-readable form of `--resolved` for an arm scenario.
fn arm_text(r: &ArmResolved) -> String {
    format!(
        "robot {} ({} joints of {}, tip {}) {}\n{}\n\
         task: {} (dimension {}), path {}\n\
         limits: |tau| <= {} N·m\n{}\n\
         initial state: q = {} rad, qd = {} rad/s\n\
         controller: {}, model masses x {}, link masses x {}, link inertias x {}, payload {} kg\n\
         plant payload: {} kg\n",
        r.robot,
        r.wire.joints,
        r.urdf.path,
        r.urdf.tip_link,
        services_text(&r.ipc),
        timing_text(&r.timing),
        name(&r.task.kind),
        r.task.dimension,
        r.path.kind,
        list(&r.limits.torque_max_nm),
        safety_text(&r.safety),
        list(&r.initial_state.q_rad),
        list(&r.initial_state.qd_rad_s),
        r.controller.law,
        r.controller.model.mass_scale,
        list(&r.controller.model.link_mass_scale),
        list(&r.controller.model.link_inertia_scale),
        r.controller.model.payload.mass_kg,
        r.plant.payload.mass_kg,
    )
}
