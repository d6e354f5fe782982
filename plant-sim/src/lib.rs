//! The plant daemon: the simulated arm as one [`Hardware`] implementation run
//! by the library's driver runner ([`pointwise_driver::run_simulator`]).
//!
//! [`SimulatedArm`] wraps the pure plant model ([`pointwise_core::plant::ArmPlant`],
//! a URDF arm's chain or the SCARA's closed form):
//! `write_torque` holds the command (zero-order hold), `advance` integrates
//! one control period with RK4 at the plant step, and `read_state` returns
//! what the (optionally quantised and noisy) sensors measure. Everything
//! else — IPC, realtime and lockstep clocks, deadlines, the torque bound and
//! the command watchdog — is the runner's. In lockstep the floating-point
//! sequence is the offline simulator's, so `pointwise launch --clock
//! lockstep` equals `pointwise sim` bit for bit.

#![warn(missing_docs)]

use pointwise_core::arm::BoundedArmTorque;
use pointwise_core::control::{Joints, SupportedJoints};
use pointwise_core::model::{ArmDynamics, Scara, SerialChain};
use pointwise_core::plant::ArmPlant;
use pointwise_core::settings::SettingsError;
use pointwise_driver::config::{dispatch, ArmScenario, Scenario, WithJointCount};
use pointwise_driver::PlantReport;
use pointwise_driver::RunnerConfig;
use pointwise_driver::{
    run_simulator, DriverError, Hardware, HardwareError, HardwareState, Simulator,
};

/// Options of one plant run beyond the scenario.
#[derive(Debug, Clone, Default)]
pub struct PlantRunOptions {
    /// Node name (defaults to `pointwise-plant`).
    pub node_name: Option<String>,
    /// Stay up at the end of the path: keep publishing states (the arm
    /// integrated under the commands it gets) until a signal.
    pub hold: bool,
}

/// A simulated arm of `N` joints as hardware: the core's [`ArmPlant`] over
/// the true arm's model `D` (a URDF arm's chain: RK4 on its forward
/// dynamics, gravity, per-joint friction and sensor effects; or the SCARA's
/// closed form) under a held torque.
#[derive(Debug, Clone)]
pub struct SimulatedArm<const N: usize, D = SerialChain<N>> {
    plant: ArmPlant<N, D>,
    held: BoundedArmTorque<N>,
    control_period_s: f64,
}

impl SimulatedArm<2, Scara> {
    /// The SCARA scenario's true arm at its initial state, holding zero torque.
    pub fn scara(scenario: &Scenario) -> Self {
        Self {
            plant: scenario.make_plant(),
            held: BoundedArmTorque::zero(),
            control_period_s: scenario.control_period_s,
        }
    }
}

impl<const N: usize> SimulatedArm<N> {
    /// The arm scenario's true arm at its initial state, holding zero torque.
    pub fn new(scenario: &ArmScenario) -> Result<Self, SettingsError> {
        Ok(Self {
            plant: scenario.make_plant::<N>()?,
            held: BoundedArmTorque::zero(),
            control_period_s: scenario.control_period_s,
        })
    }
}

impl<const N: usize, D> SimulatedArm<N, D> {
    /// The wrapped plant model.
    pub fn plant(&self) -> &ArmPlant<N, D> {
        &self.plant
    }
}

impl<const N: usize, D: ArmDynamics<N>> Hardware<N> for SimulatedArm<N, D> {
    fn read_state(&mut self) -> Result<HardwareState<N>, HardwareError> {
        let m = self.plant.measure();
        // Simulated time, computed as the controller computes t_k = k T.
        let t_s = self.plant.periods() as f64 * self.control_period_s;
        Ok(HardwareState {
            q_rad: m.q.into(),
            qd_rad_s: m.qd.into(),
            time_ns: (t_s * 1e9).round() as u64,
        })
    }

    fn write_torque(&mut self, tau: BoundedArmTorque<N>) -> Result<(), HardwareError> {
        self.held = tau;
        Ok(())
    }

    /// `JOINT_LIMIT` while a joint sits on its end stop (a URDF arm's
    /// limits; the SCARA's plant has none).
    fn status_flags(&self) -> u32 {
        if self.plant.at_end_stop() {
            pointwise_driver::ipc::status::JOINT_LIMIT
        } else {
            0
        }
    }
}

impl<const N: usize, D: ArmDynamics<N>> Simulator<N> for SimulatedArm<N, D> {
    /// Integrates one control period (the scenario fixes the substeps).
    fn advance(&mut self, _period_s: f64) -> Result<(), HardwareError> {
        self.plant.step(&self.held);
        Ok(())
    }
}

/// Why an arm plant run failed.
#[derive(Debug)]
pub enum ArmPlantError {
    /// The scenario could not build the plant (names the field).
    Settings(SettingsError),
    /// The driver runner failed.
    Driver(DriverError),
}

impl std::fmt::Display for ArmPlantError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Settings(e) => write!(f, "{e}"),
            Self::Driver(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for ArmPlantError {}

struct ArmRun<'a>(&'a PlantRunOptions);

impl WithJointCount for ArmRun<'_> {
    type Output = Result<PlantReport, ArmPlantError>;
    fn run<const N: usize>(self, scenario: &ArmScenario) -> Self::Output
    where
        Joints<N>: SupportedJoints<N>,
    {
        let mut config = RunnerConfig::<N>::from_arm_scenario(scenario).ok_or_else(|| {
            ArmPlantError::Settings(SettingsError::new("robot.urdf", "joint count mismatch"))
        })?;
        if let Some(name) = &self.0.node_name {
            config.node_name = name.clone();
        }
        if self.0.hold {
            config.steps = None;
        }
        let mut arm = SimulatedArm::<N>::new(scenario).map_err(ArmPlantError::Settings)?;
        run_simulator(&mut arm, scenario.config.ipc.clock, &config).map_err(ArmPlantError::Driver)
    }
}

/// Runs the plant daemon for an arm scenario (any URDF arm, its joint
/// count dispatched) through the scenario or until a signal.
pub fn run_arm(
    scenario: &ArmScenario,
    options: &PlantRunOptions,
) -> Result<PlantReport, ArmPlantError> {
    dispatch(scenario, ArmRun(options)).map_err(ArmPlantError::Settings)?
}

/// Runs the plant daemon through the scenario (k = 0..=N) or until a signal.
pub fn run(scenario: &Scenario, options: &PlantRunOptions) -> Result<PlantReport, DriverError> {
    let mut config = pointwise_driver::RunnerConfig::from_scenario(scenario);
    if let Some(name) = &options.node_name {
        config.node_name = name.clone();
    }
    if options.hold {
        config.steps = None;
    }
    let mut arm = SimulatedArm::scara(scenario);
    run_simulator(&mut arm, scenario.config.ipc.clock, &config)
}
