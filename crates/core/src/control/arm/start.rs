//! The arm's state at t = 0 for a tip task: a posture whose tip sits at the
//! path's start point plus an offset (inverse kinematics from a guess,
//! [`crate::arm::ik`]), at rest or with the joint rates that give the task
//! the path's start rate.

use super::{ArmPath, ArmTaskKind};
use crate::arm::ik::{self, IkError};
use crate::arm::{ArmState, PlanarTipTask, TipPoseTask, TipPositionTask};
use crate::law::SingularityDamping;
use crate::model::chain::{JointVector, SerialChain};
use crate::path::{JointPath, PathSample, PointSample, PoseSample};
use nalgebra::Vector3;

/// Why no start state was found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StartError {
    /// A tip offset was asked of the joint task, which has no tip target.
    OffsetOfJointTask,
    /// The tip task's inverse kinematics failed.
    Ik(IkError),
}

impl std::fmt::Display for StartError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::OffsetOfJointTask => {
                write!(f, "the joint task has no tip target to offset")
            }
            Self::Ik(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for StartError {}

impl From<IkError> for StartError {
    fn from(e: IkError) -> Self {
        Self::Ik(e)
    }
}

/// The state of `chain` at t = 0 for `task` on `path`: the posture `guess`
/// when `tip_offset_m` is `None`, else the posture (found from `guess`,
/// inside `limits`) whose tip is at the path's start point plus the offset
/// (base frame, m; the planar task uses its x and y; the pose task also
/// holds its orientation). At rest, or when `with_path`, moving with the
/// path: `q̇ = J# ẋ_d(0)` for a tip task (damped as the laws damp it,
/// `damping`), the path's joint rates for the joint task.
#[allow(clippy::too_many_arguments)]
pub fn start_state<const N: usize>(
    chain: &SerialChain<N>,
    path: &ArmPath<N>,
    task: ArmTaskKind,
    guess: &JointVector<N>,
    tip_offset_m: Option<Vector3<f64>>,
    with_path: bool,
    limits: &[[f64; 2]; N],
    damping: &SingularityDamping,
) -> Result<ArmState<N>, StartError> {
    let point = match path {
        ArmPath::Joint(p) => {
            if tip_offset_m.is_some() {
                return Err(StartError::OffsetOfJointTask);
            }
            let qd = if with_path {
                p.sample(0.0).velocity
            } else {
                JointVector::<N>::zeros()
            };
            return Ok(ArmState { q: *guess, qd });
        }
        ArmPath::Line(_) | ArmPath::Circle(_) | ArmPath::Planar(_) => {
            path.point(0.0).unwrap_or(PointSample {
                position: Vector3::zeros(),
                velocity: Vector3::zeros(),
                acceleration: Vector3::zeros(),
            })
        }
    };
    let target = PointSample {
        position: point.position + tip_offset_m.unwrap_or_else(Vector3::zeros),
        ..point
    };
    macro_rules! solve {
        ($task:expr, $desired:expr) => {{
            let desired = $desired;
            let q = match tip_offset_m {
                Some(_) => ik::solve(chain, &$task, &desired, guess, limits)?,
                None => *guess,
            };
            let qd = if with_path {
                ik::rates_for(chain, &$task, &desired, &q, damping)
            } else {
                JointVector::<N>::zeros()
            };
            ArmState { q, qd }
        }};
    }
    Ok(match task {
        ArmTaskKind::Joint => ArmState {
            q: *guess,
            qd: JointVector::<N>::zeros(),
        },
        ArmTaskKind::PlanarTip => solve!(PlanarTipTask, PathSample::from(target)),
        ArmTaskKind::TipPosition => solve!(TipPositionTask, target),
        ArmTaskKind::Pose { orientation } => solve!(
            TipPoseTask,
            PoseSample::fixed_orientation(target, orientation)
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::chain::{ChainJoint, JointKind, LinkInertia};
    use crate::path::Circle3;
    use nalgebra::{Isometry3, Matrix3};

    /// A 3-joint arm under gravity: a vertical axis, then two horizontal
    /// ones (a shoulder and an elbow), 0.4 m links.
    fn arm() -> SerialChain<3> {
        let link = LinkInertia {
            mass_kg: 2.0,
            com_m: Vector3::new(0.2, 0.0, 0.0),
            inertia_kg_m2: Matrix3::from_diagonal(&Vector3::new(0.01, 0.03, 0.03)),
        };
        let joint = |origin, axis| ChainJoint {
            kind: JointKind::Revolute,
            origin,
            axis,
        };
        SerialChain::new(
            [
                joint(Isometry3::identity(), Vector3::z_axis()),
                joint(Isometry3::translation(0.0, 0.0, 0.3), Vector3::y_axis()),
                joint(Isometry3::translation(0.4, 0.0, 0.0), Vector3::y_axis()),
            ],
            [link; 3],
            Isometry3::translation(0.4, 0.0, 0.0),
            Vector3::new(0.0, 0.0, -9.81),
        )
        .unwrap()
    }

    fn circle(chain: &SerialChain<3>, q: &JointVector<3>) -> ArmPath<3> {
        let tip = chain.tip_position(q);
        let d = Vector3::x();
        ArmPath::Circle(Circle3::new(tip - d * 0.1, 0.1, 0.5, 1.0, Vector3::z(), d).unwrap())
    }

    const FREE: [[f64; 2]; 3] = [[f64::NEG_INFINITY, f64::INFINITY]; 3];

    #[test]
    fn an_offset_start_puts_the_tip_at_the_path_start_plus_the_offset() {
        let chain = arm();
        let guess = JointVector::<3>::new(0.1, -0.5, 1.0);
        let path = circle(&chain, &guess);
        let start = path.point(0.0).unwrap().position;
        let offset = Vector3::new(0.01, -0.004, 0.003);
        let state = start_state(
            &chain,
            &path,
            ArmTaskKind::TipPosition,
            &guess,
            Some(offset),
            false,
            &FREE,
            &SingularityDamping::default(),
        )
        .unwrap();
        assert!((chain.tip_position(&state.q) - (start + offset)).norm() < 1e-10);
        assert!(state.q != guess);
        assert_eq!(state.qd, JointVector::<3>::zeros());
        // No offset: the guess itself.
        let plain = start_state(
            &chain,
            &path,
            ArmTaskKind::TipPosition,
            &guess,
            None,
            false,
            &FREE,
            &SingularityDamping::default(),
        )
        .unwrap();
        assert_eq!(plain.q, guess);
    }

    #[test]
    fn with_path_gives_the_tip_the_paths_start_velocity() {
        let chain = arm();
        let guess = JointVector::<3>::new(0.1, -0.5, 1.0);
        let path = circle(&chain, &guess);
        let v = path.point(0.0).unwrap().velocity;
        assert!(v.norm() > 0.4);
        for task in [ArmTaskKind::TipPosition, ArmTaskKind::PlanarTip] {
            let state = start_state(
                &chain,
                &path,
                task,
                &guess,
                None,
                true,
                &FREE,
                &SingularityDamping::default(),
            )
            .unwrap();
            let (linear, _) = chain.tip_jacobian(&state.q);
            let tip_velocity = linear * state.qd;
            let dims = if task == ArmTaskKind::PlanarTip { 2 } else { 3 };
            for i in 0..dims {
                assert!(
                    (tip_velocity[i] - v[i]).abs() < 1e-9,
                    "{task:?}: {tip_velocity} vs {v}"
                );
            }
        }
    }

    #[test]
    fn an_unreachable_offset_and_a_posture_beyond_a_limit_are_refused() {
        let chain = arm();
        let guess = JointVector::<3>::new(0.1, -0.5, 1.0);
        let path = circle(&chain, &guess);
        let far = start_state(
            &chain,
            &path,
            ArmTaskKind::TipPosition,
            &guess,
            Some(Vector3::new(2.0, 0.0, 0.0)),
            false,
            &FREE,
            &SingularityDamping::default(),
        );
        assert!(
            matches!(far, Err(StartError::Ik(IkError::NotConverged { .. }))),
            "{far:?}"
        );
        // Joint 1 may not turn at all: an offset sideways needs it.
        let mut limits = FREE;
        limits[0] = [0.1, 0.1];
        let blocked = start_state(
            &chain,
            &path,
            ArmTaskKind::TipPosition,
            &guess,
            Some(Vector3::new(0.0, 0.02, 0.0)),
            false,
            &limits,
            &SingularityDamping::default(),
        );
        assert!(
            matches!(
                blocked,
                Err(StartError::Ik(IkError::OutsideLimits { joint: 0, .. }))
            ),
            "{blocked:?}"
        );
    }
}
