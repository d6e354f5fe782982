//! pointwise: bounded-torque control of robot arms, after Hyun, Suh, Suh, Lim and
//! Kim (1988), "A pointwise PD-optimal control of robotic manipulators for
//! continuous path with bounded inputs".
//!
//! The pure control core — [`model`], [`path`], [`qp`], [`law`], [`control`] —
//! does no I/O and allocates nothing per cycle. Around it: [`config`] (TOML
//! scenarios), [`plant`] (the simulated arm), [`sim`] (the offline lockstep
//! simulator and the trace/summary formats), [`experiment`] (the paper's
//! experiment), [`record`] (MCAP recordings of the shared-memory traffic),
//! [`plot`] (the paper's figures from any run), [`driver`] (the `Hardware`
//! trait and the runner that makes any arm, simulated or real, a plant
//! process) and [`rng`] (the seeded generator behind sensor noise).

#![warn(missing_docs)]

pub mod bench;
pub mod config;
pub mod control;
pub mod daemon;
pub mod driver;
pub mod experiment;
pub mod ipc;
pub mod law;
pub mod logging;
pub mod model;
pub mod path;
pub mod plant;
pub mod plot;
pub mod qp;
pub mod record;
pub mod rng;
pub mod rt;
pub mod sim;
