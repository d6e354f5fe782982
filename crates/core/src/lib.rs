//! The pure control core of pointwise: bounded-torque control of robot arms,
//! after Hyun, Suh, Suh, Lim and Kim (1988), "A pointwise PD-optimal control of
//! robotic manipulators for continuous path with bounded inputs".
//!
//! * [`model`]: the arm's dynamics and kinematics (SI units).
//! * [`path`]: desired tip paths sampled at any time.
//! * [`qp`]: Hildreth's dual QP method, allocation-free.
//! * [`law`]: RMAC, pointwise optimal and pointwise PD-optimal, and the torque bound.
//! * [`arm`]: the same three laws for any serial arm of N joints and a
//!   joint-space, tip-position or tip-pose task, with their own torque bound.
//! * [`control`]: one control cycle, the state gate and the safe action.
//! * [`identification`]: online estimation of the arm's masses for the controller's model.
//! * [`offline`]: the offline optimal-control bound of a run (box DDP).
//! * [`plant`]: the simulated arm (RK4, drive saturation, friction, sensors).
//! * [`settings`]: the validation every settings type of the core shares.
//! * [`rng`]: the seeded generator behind sensor noise.
//!
//! This crate depends on `nalgebra` and `serde` only: no IPC, no logging, no
//! I/O, and nothing allocates inside a control cycle. `tests/check_core_deps.rs`
//! keeps it so.

#![warn(missing_docs)]

pub mod arm;
pub mod control;
pub mod identification;
pub mod law;
pub mod model;
pub mod offline;
pub mod path;
pub mod plant;
pub mod qp;
pub mod rng;
pub mod settings;
