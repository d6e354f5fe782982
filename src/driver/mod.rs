//! Drivers: how an arm — simulated or real — becomes the plant process the
//! controller talks to. The wire contract is written down in `docs/driver.md`.
//!
//! * [`Hardware`]: the small trait a driver implements (read the joint state,
//!   write a torque; optional `advance`, `enable`, `disable` hooks).
//! * [`run`]: the runner that owns the loop for any [`Hardware`]: the
//!   iceoryx2 ports, both clocks (realtime and lockstep), the absolute-deadline
//!   timing, the torque bound (every written torque is clipped and finite), the
//!   plant watchdog with its safe action, and the [`PlantReport`](crate::daemon::PlantReport).
//! * [`CommandWatchdog`] and [`safe_torque`]: the watchdog's pure logic.
//!
//! `plant-sim` is one implementation (the RK4 arm of [`crate::plant`]); a
//! driver for a real arm is another, in a crate of its own that depends on
//! this library.

mod hardware;
mod runner;
mod watchdog;

pub use hardware::{Hardware, HardwareError, HardwareState};
pub use runner::{run, DriverError, RunnerConfig, FINAL_ANSWER_WAIT, RESEND_INTERVAL};
pub use watchdog::{safe_torque, CommandWatchdog, Verdict};

#[cfg(test)]
mod contract_tests;

#[cfg(test)]
mod tests;
