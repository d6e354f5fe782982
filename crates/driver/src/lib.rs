//! pointwise's driver crate: everything a hardware driver needs to make an arm —
//! simulated or real — the plant process the controller talks to, and nothing
//! for plots, recordings or the command line. The wire contract is written
//! down in `docs/driver.md`.
//!
//! * [`ipc`]: the wire messages (`#[repr(C)]`, zero-copy) and the iceoryx2
//!   services of a robot.
//! * [`config`]: the scenario file (TOML) that the controller and every plant
//!   of a robot read, validated into a [`config::Scenario`].
//! * [`rt`]: absolute deadlines, pinning, SCHED_FIFO, mlockall, statistics.
//! * [`Hardware`]: the small trait a driver implements (read the joint state,
//!   write a bounded torque; optional `enable`, `disable` hooks), and
//!   [`Simulator`], the hardware whose time the runner advances.
//! * [`run`] and [`run_simulator`]: the runner that owns the loop for any
//!   [`Hardware`] (realtime) or [`Simulator`] (realtime or lockstep): the
//!   iceoryx2 ports, the absolute-deadline timing, the torque bound (every
//!   received command is bounded once, into a
//!   [`BoundedTorque`](pointwise_core::law::BoundedTorque)), the plant
//!   watchdog with its safe action, and the [`PlantReport`].
//! * [`CommandWatchdog`]: the watchdog's pure logic; the safe action it
//!   starts is the core's [`SafeResponse`](pointwise_core::control::hold::SafeResponse).
//! * [`signals`], [`logging`], [`report`]: a daemon's shutdown flag, its log
//!   set-up and its run report.
//! * [`urdf`]: serial arms from URDF files, as the core's
//!   [`SerialChain`](pointwise_core::model::SerialChain).
//!
//! # Features
//!
//! * `urdf` (off by default): reading URDF files (`urdf::load_arm`,
//!   `urdf::parse_arm`), and with it the arm scenarios (`[robot] urdf =
//!   ...`). It brings `urdf-rs` and the three XML parsers below it. Without
//!   it everything else is here — the wire messages, the services, the
//!   SCARA scenario, the runner, [`Hardware`], the watchdog — and loading an
//!   arm scenario fails with
//!   [`ConfigError::UrdfFeatureMissing`](config::ConfigError::UrdfFeatureMissing).
//!   A driver of a URDF arm depends on
//!   `pointwise-driver = { ..., features = ["urdf"] }`.
//!
//! `plant-sim` is one implementation (the RK4 arm of
//! [`pointwise_core::plant`]); a driver for a real arm is another, in a crate
//! of its own that depends on this one and on `pointwise-core`.

#![warn(missing_docs)]

pub mod config;
mod hardware;
pub mod ipc;
pub mod logging;
mod plant_control;
pub mod report;
pub mod rt;
mod runner;
pub mod signals;
pub mod urdf;
mod watchdog;
pub mod wire;

pub use plant_control::PlantAck;
pub use report::{PlantReport, StopReason};

pub use hardware::{Hardware, HardwareError, HardwareState, Simulator};
pub use runner::{
    run, run_simulator, DriverError, RunnerConfig, FINAL_ANSWER_WAIT, RESEND_INTERVAL,
};
pub use watchdog::{CommandWatchdog, Verdict};

#[cfg(test)]
mod contract_tests;

#[cfg(test)]
mod tests;
