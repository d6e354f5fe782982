//! The plant daemon: the simulated arm as one [`Hardware`] implementation run
//! by the library's driver runner ([`pointwise_driver::run_simulator`]).
//!
//! [`SimulatedArm`] wraps the pure plant model ([`pointwise_core::plant::Plant`]):
//! `write_torque` holds the command (zero-order hold), `advance` integrates
//! one control period with RK4 at the plant step, and `read_state` returns
//! what the (optionally quantised and noisy) sensors measure. Everything
//! else — IPC, realtime and lockstep clocks, deadlines, the torque bound and
//! the command watchdog — is the runner's. In lockstep the floating-point
//! sequence is the offline simulator's, so `pointwise launch --clock
//! lockstep` equals `pointwise sim` bit for bit.

#![warn(missing_docs)]

use pointwise_core::arm::BoundedArmTorque;
use pointwise_core::law::BoundedTorque;
use pointwise_core::plant::Plant;
use pointwise_driver::config::Scenario;
use pointwise_driver::PlantReport;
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

/// The simulated SCARA arm as hardware: RK4 integration under a held torque.
#[derive(Debug, Clone)]
pub struct SimulatedArm {
    plant: Plant,
    held: BoundedTorque,
    control_period_s: f64,
}

impl SimulatedArm {
    /// The scenario's true arm at its initial state, holding zero torque.
    pub fn new(scenario: &Scenario) -> Self {
        Self {
            plant: scenario.make_plant(),
            held: BoundedTorque::ZERO,
            control_period_s: scenario.control_period_s,
        }
    }

    /// The wrapped plant model.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }
}

/// The SCARA: two joints.
impl Hardware<2> for SimulatedArm {
    fn read_state(&mut self) -> Result<HardwareState<2>, HardwareError> {
        let m = self.plant.measure();
        // Simulated time, computed as the controller computes t_k = k T.
        let t_s = self.plant.periods() as f64 * self.control_period_s;
        Ok(HardwareState {
            q_rad: m.q.into(),
            qd_rad_s: m.qd.into(),
            time_ns: (t_s * 1e9).round() as u64,
        })
    }

    fn write_torque(&mut self, tau: BoundedArmTorque<2>) -> Result<(), HardwareError> {
        self.held = BoundedTorque::from(tau);
        Ok(())
    }
}

impl Simulator<2> for SimulatedArm {
    /// Integrates one control period (the plant's substeps are fixed by the
    /// scenario, so `period_s` equals the scenario's control period).
    fn advance(&mut self, _period_s: f64) -> Result<(), HardwareError> {
        self.plant.step(&self.held);
        Ok(())
    }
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
    let mut arm = SimulatedArm::new(scenario);
    run_simulator(&mut arm, scenario.config.ipc.clock, &config)
}
