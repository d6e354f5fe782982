//! The hardware side of a driver: what the runner needs from an arm.

use std::fmt;

use pointwise_core::arm::BoundedArmTorque;

/// One reading of the joint sensors of an arm of `N` joints.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HardwareState<const N: usize> {
    /// Joint positions q1..qN (rad; m for a prismatic joint), in the model's
    /// convention (DESIGN.md section 1).
    pub q_rad: [f64; N],
    /// Joint rates q̇1..q̇N (rad/s; m/s).
    pub qd_rad_s: [f64; N],
    /// The hardware's own timestamp of the reading (ns). A simulator reports its
    /// simulated time; real hardware its sensor clock (any epoch, monotonic).
    /// It is published as `JointState::plant_time_ns` and only informs: the
    /// controller times its path by the state's sequence number.
    pub time_ns: u64,
}

impl<const N: usize> Default for HardwareState<N> {
    /// At rest at 0, time 0.
    fn default() -> Self {
        Self {
            q_rad: [0.0; N],
            qd_rad_s: [0.0; N],
            time_ns: 0,
        }
    }
}

impl<const N: usize> HardwareState<N> {
    /// True when every angle and rate is finite.
    pub fn is_finite(&self) -> bool {
        self.q_rad
            .iter()
            .chain(self.qd_rad_s.iter())
            .all(|v| v.is_finite())
    }
}

/// A failure reported by a [`Hardware`] implementation.
///
/// The variants carry `&'static str` descriptions so that building an error on
/// the real-time path never allocates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum HardwareError {
    /// Talking to the device failed (bus timeout, lost link, short read).
    Communication {
        /// What failed, e.g. `"encoder read timed out"`.
        what: &'static str,
    },
    /// The device reports a fault of its own (drive fault, over-temperature).
    Device {
        /// Device-specific fault code.
        code: u32,
        /// What the code means.
        what: &'static str,
    },
    /// The device refused to enable or disable.
    Enable {
        /// Why.
        what: &'static str,
    },
}

impl fmt::Display for HardwareError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Communication { what } => write!(f, "hardware communication failed: {what}"),
            Self::Device { code, what } => write!(f, "hardware fault {code}: {what}"),
            Self::Enable { what } => write!(f, "hardware refused to enable/disable: {what}"),
        }
    }
}

impl std::error::Error for HardwareError {}

/// An arm of `N` joints (1..=[`MAX_JOINTS`](crate::ipc::MAX_JOINTS)) the
/// [`run`](super::run) runner can drive: a real arm, or (with
/// [`Simulator`]) a simulated one. The driver author picks `N` as the arm's
/// number of actuated joints; the SCARA of the paper is `Hardware<2>`.
///
/// The runner owns the loop, the IPC, the clocks, the watchdog and the torque
/// bound; an implementation only moves numbers between the runner and the
/// device. Required: [`read_state`](Self::read_state) and
/// [`write_torque`](Self::write_torque). Optional hooks have defaults.
///
/// # Real-time rules
/// `read_state`, `write_torque` and a simulator's `advance` run inside the periodic loop:
/// they must not allocate, log, take locks that a non-real-time thread may
/// hold, or block longer than a small, bounded time (a fraction of the control
/// period). `enable` and `disable` run outside the loop and may do anything.
///
/// # Simulators and real arms
/// On a real arm time passes by itself: `write_torque` sends the torque to the
/// drives at once, and [`run`](super::run) keeps the realtime clock. A
/// simulator also implements [`Simulator`], whose `advance` the runner calls
/// once per control period after writing that period's torque; only a
/// simulator can run in lockstep, and [`run_simulator`](super::run_simulator)
/// is the only runner that offers it, so the compiler checks the rule.
pub trait Hardware<const N: usize> {
    /// Reads the joint state now. Called once per control period, right
    /// before the state is published.
    fn read_state(&mut self) -> Result<HardwareState<N>, HardwareError>;

    /// Applies `tau` until the next call. Its type guarantees every component
    /// is finite and inside the configured torque bound (the runner bounds
    /// each received command once). Called when a fresh command arrives and at
    /// every period boundary (also with the watchdog's safe torque), so the
    /// same value may be written repeatedly.
    fn write_torque(&mut self, tau: BoundedArmTorque<N>) -> Result<(), HardwareError>;

    /// Powers the drives before the loop starts (default: nothing to do).
    fn enable(&mut self) -> Result<(), HardwareError> {
        Ok(())
    }

    /// Powers the drives down after the loop ended; the runner has written a
    /// zero torque just before (default: nothing to do).
    fn disable(&mut self) -> Result<(), HardwareError> {
        Ok(())
    }

    /// Engages (`engaged = true`) or releases the arm's own brakes, if it
    /// has any, and says whether they hold the arm now. The runner engages
    /// them at the first period of its safe action (watchdog tripped, or the
    /// lifecycle holding the arm) and releases them when commands apply
    /// again; while they hold, it writes zero torque instead of its
    /// configured safe action and sets [`status::BRAKED`](crate::ipc::status::BRAKED)
    /// in every state. Runs inside the loop (the real-time rules apply: a
    /// brake command is sent, not awaited). Default: no brakes (`false`):
    /// the runner's safe action (`hold`, `damping` or `zero-torque`) is what
    /// keeps the arm.
    fn set_brakes(&mut self, engaged: bool) -> Result<bool, HardwareError> {
        let _ = engaged;
        Ok(false)
    }

    /// Extra [`status`](crate::ipc::status) bits the device reports, OR-ed into
    /// every published state (e.g. `FAULT_SENSOR`, `JOINT_LIMIT`). Default none.
    fn status_flags(&self) -> u32 {
        0
    }
}

/// A simulated arm: [`Hardware`] whose time moves only when the runner
/// advances it, which is what lockstep needs.
///
/// Lockstep is only offered by [`run_simulator`](super::run_simulator), so
/// real hardware cannot be asked for it; this does not compile:
///
/// ```compile_fail
/// use pointwise_driver::{run_simulator, Hardware, HardwareError, HardwareState, RunnerConfig};
/// use pointwise_driver::config::{ClockMode, Scenario};
/// use pointwise_core::arm::BoundedArmTorque;
///
/// struct RealArm;
/// impl Hardware<2> for RealArm {
///     fn read_state(&mut self) -> Result<HardwareState<2>, HardwareError> {
///         Ok(HardwareState::default())
///     }
///     fn write_torque(&mut self, _tau: BoundedArmTorque<2>) -> Result<(), HardwareError> {
///         Ok(())
///     }
/// }
///
/// let scenario = Scenario::new(Default::default()).unwrap();
/// let config = RunnerConfig::from_scenario(&scenario);
/// // error: `RealArm` is not a `Simulator`
/// let _ = run_simulator(&mut RealArm, ClockMode::Lockstep, &config);
/// ```
///
/// # Real-time rules
/// `advance` runs inside the periodic loop under the same rules as
/// [`Hardware::read_state`] and [`Hardware::write_torque`].
pub trait Simulator<const N: usize>: Hardware<N> {
    /// Advances the simulation by one control period (s) under the last
    /// written torque. Called once per period, after that period's torque is
    /// written and before the next state is read.
    fn advance(&mut self, period_s: f64) -> Result<(), HardwareError>;
}
