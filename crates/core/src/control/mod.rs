//! One control cycle, shared by the offline simulator and the controller daemon:
//! sample the path at t_k, run the law on the measured state, check the torque.

pub mod arm;
pub mod hold;
pub mod lifecycle;
pub mod safety;
pub mod supervisor;
#[cfg(test)]
mod tests;
pub mod tracking;

use crate::model::Scara;

pub use arm::{
    ArmControlStep, ArmController, ArmLawChoice, ArmLawKind, ArmMpcChoice, ArmMpcWeights, ArmPath,
    ArmTaskKind, Joints, SupportedJoints, MAX_TASK_DIMENSION, SUPPORTED_JOINT_COUNTS,
};

/// The paper's SCARA's controller: the one controller core on the SCARA's
/// closed form, tracking the tip's x-y on an [`ArmPath::Planar`] path, its
/// masses identified online when asked ([`RlsInertia`](crate::identification::RlsInertia)).
pub type ScaraController = ArmController<2, Scara>;
