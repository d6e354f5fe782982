//! pointwise: bounded-torque control of robot arms, after Hyun, Suh, Suh, Lim and
//! Kim (1988), "A pointwise PD-optimal control of robotic manipulators for
//! continuous path with bounded inputs".
//!
//! The workspace has three layers, and this crate is the top one:
//!
//! * `pointwise-core` (re-exported here as [`model`], [`path`], [`qp`],
//!   [`law`], [`control`], [`plant`], [`rng`], [`settings`]): the pure control
//!   core. No IPC, no logging, no I/O, no allocation per cycle.
//! * `pointwise-driver` (re-exported as [`driver`], with [`config`], [`ipc`],
//!   [`rt`], [`logging`]): what a hardware driver needs — wire messages,
//!   services, the scenario file, real-time plumbing, the `Hardware` trait and
//!   its runner.
//! * this application: the offline optimal-control bound ([`bound`]), the controller daemon ([`daemon`]), the offline
//!   lockstep simulator and its trace formats ([`sim`]), the paper's experiment
//!   ([`experiment`]), the paper's figures
//!   ([`plot`]), reading recordings back ([`recording`]) and the `pointwise`
//!   command line.

#![warn(missing_docs)]

pub use pointwise_core::{control, law, model, path, plant, qp, rng, settings};
pub use pointwise_driver as driver;
pub use pointwise_driver::{config, ipc, logging, rt, urdf};

pub mod bound;
pub mod daemon;
pub mod experiment;
pub mod output;
pub mod plot;
pub mod recording;
pub mod sim;
