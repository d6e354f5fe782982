//! The hardware side of a driver: what the runner needs from an arm.

use std::fmt;

use crate::ipc::JOINTS;

/// One reading of the arm's joint sensors.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HardwareState {
    /// Joint angles q1, q2 (rad), in the model's convention (DESIGN.md section 1).
    pub q_rad: [f64; JOINTS],
    /// Joint rates q̇1, q̇2 (rad/s).
    pub qd_rad_s: [f64; JOINTS],
    /// The hardware's own timestamp of the reading (ns). A simulator reports its
    /// simulated time; real hardware its sensor clock (any epoch, monotonic).
    /// It is published as `JointState::plant_time_ns` and only informs: the
    /// controller times its path by the state's sequence number.
    pub time_ns: u64,
}

impl HardwareState {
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

/// An arm the [`run`](super::run) runner can drive: a simulator or a real
/// driver.
///
/// The runner owns the loop, the IPC, the clocks, the watchdog and the torque
/// bound; an implementation only moves numbers between the runner and the
/// device. Required: [`read_state`](Self::read_state) and
/// [`write_torque`](Self::write_torque). Optional hooks have defaults.
///
/// # Real-time rules
/// `read_state`, `write_torque` and `advance` run inside the periodic loop:
/// they must not allocate, log, take locks that a non-real-time thread may
/// hold, or block longer than a small, bounded time (a fraction of the control
/// period). `enable` and `disable` run outside the loop and may do anything.
///
/// # Simulators and real arms
/// A simulator integrates its dynamics in [`advance`](Self::advance), which the
/// runner calls once per control period after writing that period's torque,
/// and says so with [`is_simulated`](Self::is_simulated); only simulators can
/// run in lockstep. On a real arm time passes by itself: keep the default
/// no-op `advance` and let `write_torque` send the torque to the drives at once.
pub trait Hardware {
    /// Reads the joint state now. Called once per control period, right
    /// before the state is published.
    fn read_state(&mut self) -> Result<HardwareState, HardwareError>;

    /// Applies `tau_nm` (N·m) until the next call. The runner guarantees every
    /// component is finite and inside the configured torque bound. Called when
    /// a fresh command arrives and at every period boundary (also with the
    /// watchdog's safe torque), so the same value may be written repeatedly.
    fn write_torque(&mut self, tau_nm: [f64; JOINTS]) -> Result<(), HardwareError>;

    /// Advances a simulator by one control period (s) under the last written
    /// torque. Real hardware keeps the default, which does nothing.
    fn advance(&mut self, _period_s: f64) -> Result<(), HardwareError> {
        Ok(())
    }

    /// True for a simulator whose time only moves in [`advance`](Self::advance):
    /// the precondition of lockstep. Default `false` (real hardware).
    fn is_simulated(&self) -> bool {
        false
    }

    /// Powers the drives before the loop starts (default: nothing to do).
    fn enable(&mut self) -> Result<(), HardwareError> {
        Ok(())
    }

    /// Powers the drives down after the loop ended; the runner has written a
    /// zero torque just before (default: nothing to do).
    fn disable(&mut self) -> Result<(), HardwareError> {
        Ok(())
    }

    /// Extra [`status`](crate::ipc::status) bits the device reports, OR-ed into
    /// every published state (e.g. `FAULT_SENSOR`, `JOINT_LIMIT`). Default none.
    fn status_flags(&self) -> u32 {
        0
    }
}
