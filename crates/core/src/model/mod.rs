//! Rigid-body model of the arm: a SCARA's planar part (two revolute joints about
//! vertical axes, so gravity does not load them), uniform rods and a tip payload.
//!
//! Everything here is pure, allocation-free and in SI units (kg, m, rad, s, N·m).

pub mod chain;
mod dynamics;
mod scara;

pub use chain::{scara_chain, ChainError, ChainJoint, JointKind, LinkInertia, SerialChain};
pub use dynamics::{ArmDynamics, TipKinematics};
pub use scara::{
    Elbow, InverseKinematicsError, Scara, ScaraParams, ScaraParamsError, LINK_LENGTH_RANGE_M,
    LINK_MASS_RANGE_KG, PAYLOAD_RANGE_KG,
};

use nalgebra::{Matrix2, Vector2};

/// Joint-space vector of the two joints (rad, rad/s, rad/s² or N·m by context).
pub type Joint2 = Vector2<f64>;
/// Task-space vector of the tip in the plane (m, m/s or m/s² by context).
pub type Task2 = Vector2<f64>;
/// A 2x2 matrix (mass matrix, Jacobian).
pub type Mat2 = Matrix2<f64>;

/// Joint positions and velocities of the arm.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointState2 {
    /// Joint angles q (rad).
    pub q: Joint2,
    /// Joint rates qd (rad/s).
    pub qd: Joint2,
}
