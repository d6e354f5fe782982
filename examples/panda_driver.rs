//! A driver for a 7-joint arm (the Franka Panda of `config/panda.toml`)
//! on the `pointwise-driver` crate: copy it to start a driver of your own.
//!
//! ```sh
//! cargo build --release && cargo build --release --example panda_driver
//! pointwise launch --config config/panda.toml --plant target/release/examples/panda_driver
//! # or by hand, beside `pointwise controller --config config/panda.toml`:
//! target/release/examples/panda_driver --config config/panda.toml --report plant.json
//! ```
//!
//! The file has two parts. *What your hardware does* stands in for the
//! arm's own I/O (encoders, drives): here a simulated Panda, the scenario's
//! URDF as the core's `SerialChain` integrated with RK4. *The driver* is what
//! you write for a real arm: the `Hardware<7>` trait over that I/O, and a
//! `main` that loads the scenario and hands the arm to the library's runner,
//! which owns the loop, the deadlines, the watchdog and the torque bound.

use std::path::PathBuf;
use std::process::ExitCode;

use pointwise_core::arm::BoundedArmTorque;
use pointwise_core::model::chain::JointVector;
use pointwise_core::model::SerialChain;
use pointwise_driver::config::ArmScenario;
use pointwise_driver::{
    report, run_simulator, Hardware, HardwareError, HardwareState, RunnerConfig, Simulator,
};

// ---------------------------------------------------------------------------
// What your hardware does: replace this part with your arm's bus.
// ---------------------------------------------------------------------------

/// A simulated Panda: the URDF's rigid-body dynamics (gravity included)
/// under a torque the drives hold until the next one arrives. Ideal: no
/// friction, sensor effects or end stops (`plant-sim` has them).
struct SimulatedPanda {
    chain: SerialChain<7>,
    q: JointVector<7>,
    qd: JointVector<7>,
    tau: JointVector<7>,
    /// RK4 step (s) and steps per control period.
    step_s: f64,
    substeps: u32,
    time_ns: u64,
}

impl SimulatedPanda {
    /// Powers up at the scenario's start posture.
    fn open(scenario: &ArmScenario) -> Result<Self, Box<dyn std::error::Error>> {
        let start = scenario.initial_state::<7>()?;
        Ok(Self {
            chain: scenario.true_chain::<7>()?,
            q: start.q,
            qd: start.qd,
            tau: JointVector::zeros(),
            step_s: scenario.control_period_s / f64::from(scenario.substeps),
            substeps: scenario.substeps,
            time_ns: 0,
        })
    }

    /// The encoders: angles (rad), rates (rad/s) and the device clock (ns).
    fn encoders(&self) -> ([f64; 7], [f64; 7], u64) {
        (self.q.into(), self.qd.into(), self.time_ns)
    }

    /// The drives: apply these joint torques (N·m) until told otherwise.
    fn drive(&mut self, tau_nm: [f64; 7]) {
        self.tau = JointVector::from(tau_nm);
    }

    /// Lets `period_s` pass: RK4 on q̈ = M(q)⁻¹ (τ − c(q, q̇) − g(q)).
    fn advance(&mut self, period_s: f64) {
        let f = |q: &JointVector<7>, qd: &JointVector<7>| {
            let qdd = self.chain.forward_dynamics(q, qd, &self.tau);
            (*qd, qdd.unwrap_or(JointVector::repeat(f64::NAN)))
        };
        let h = self.step_s;
        for _ in 0..self.substeps {
            let (q, qd) = (self.q, self.qd);
            let k1 = f(&q, &qd);
            let k2 = f(&(q + k1.0 * (h / 2.0)), &(qd + k1.1 * (h / 2.0)));
            let k3 = f(&(q + k2.0 * (h / 2.0)), &(qd + k2.1 * (h / 2.0)));
            let k4 = f(&(q + k3.0 * h), &(qd + k3.1 * h));
            self.q += (k1.0 + k2.0 * 2.0 + k3.0 * 2.0 + k4.0) * (h / 6.0);
            self.qd += (k1.1 + k2.1 * 2.0 + k3.1 * 2.0 + k4.1) * (h / 6.0);
        }
        self.time_ns += (period_s * 1e9).round() as u64;
    }
}

// ---------------------------------------------------------------------------
// The driver: what you write for your arm.
// ---------------------------------------------------------------------------

/// The Panda as the runner sees it. On a real arm this holds the bus handle.
struct PandaDriver {
    arm: SimulatedPanda,
}

impl Hardware<7> for PandaDriver {
    // Both run inside the control loop: no allocation, no logging, bounded time.
    fn read_state(&mut self) -> Result<HardwareState<7>, HardwareError> {
        let (q_rad, qd_rad_s, time_ns) = self.arm.encoders();
        Ok(HardwareState {
            q_rad,
            qd_rad_s,
            time_ns,
        })
    }

    fn write_torque(&mut self, tau: BoundedArmTorque<7>) -> Result<(), HardwareError> {
        // Finite and inside the scenario's bound by its type.
        self.arm.drive(tau.to_array());
        Ok(())
    }
}

/// Only because the arm above is simulated: the runner lets each period pass
/// (`advance`), which also makes lockstep possible. A real arm moves by
/// itself: drop this impl and call `pointwise_driver::run(&mut driver, &config)`.
impl Simulator<7> for PandaDriver {
    fn advance(&mut self, period_s: f64) -> Result<(), HardwareError> {
        self.arm.advance(period_s);
        Ok(())
    }
}

/// `--config FILE` (default `config/panda.toml`) and `--report FILE`, the
/// arguments `pointwise launch --plant` appends.
fn parse_args() -> Result<(PathBuf, Option<PathBuf>), String> {
    let (mut config, mut report) = (PathBuf::from("config/panda.toml"), None);
    let mut args = std::env::args_os().skip(1);
    while let Some(arg) = args.next() {
        let mut value = || {
            args.next()
                .map(PathBuf::from)
                .ok_or(format!("{arg:?} needs a file"))
        };
        match arg.to_str() {
            Some("--config") => config = value()?,
            Some("--report") => report = Some(value()?),
            _ => {
                return Err(format!(
                    "unknown argument {arg:?} (use --config FILE --report FILE)"
                ))
            }
        }
    }
    Ok((config, report))
}

fn run(config: PathBuf, report: Option<PathBuf>) -> Result<(), Box<dyn std::error::Error>> {
    let scenario = ArmScenario::load(&config)?;
    let runner = RunnerConfig::<7>::from_arm_scenario(&scenario)
        .ok_or("the scenario's arm does not have 7 joints")?;
    let mut driver = PandaDriver {
        arm: SimulatedPanda::open(&scenario)?,
    };
    pointwise_driver::signals::install_signal_handlers(); // SIGINT, SIGTERM: stop
    let plant_report = run_simulator(&mut driver, scenario.config.ipc.clock, &runner)?;
    if let Some(path) = report {
        report::write_report(&path, &plant_report)?;
    }
    Ok(())
}

fn main() -> ExitCode {
    pointwise_driver::logging::init();
    let outcome = match parse_args() {
        Ok((config, report)) => run(config, report),
        Err(usage) => {
            eprintln!("panda_driver: {usage}");
            return ExitCode::from(2);
        }
    };
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("panda_driver: error: {e}");
            ExitCode::FAILURE
        }
    }
}
