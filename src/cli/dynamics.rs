//! `pointwise dynamics`: any serial arm of a URDF file evaluated at random
//! joint states — mass matrix, bias and gravity torque, tip pose, Jacobian
//! and J̇q̇ — as one JSON document, for cross-checks against other rigid-body
//! engines (`examples/crosscheck/rigid_body.py` compares it with Pinocchio
//! and MuJoCo).

use super::{CliResult, DynamicsArgs};
use pointwise::model::SerialChain;
use pointwise::rng::SplitMix64;
use pointwise::urdf::{load_arm, Arm};
use serde::Serialize;

/// Most moving joints an arm may have here.
pub const MAX_JOINTS: usize = 8;

/// Rows of a matrix.
fn rows<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> Vec<Vec<f64>> {
    (0..R)
        .map(|r| (0..C).map(|c| m[(r, c)]).collect())
        .collect()
}

/// One evaluated state (SI units; rows of matrices).
#[derive(Debug, Serialize)]
struct Evaluation {
    /// Joint positions (rad or m).
    q: Vec<f64>,
    /// Joint rates (rad/s or m/s).
    qd: Vec<f64>,
    /// M(q).
    mass_matrix: Vec<Vec<f64>>,
    /// h(q, q̇): Coriolis, centripetal and gravity torque (N·m or N).
    bias: Vec<f64>,
    /// g(q) alone.
    gravity_torque: Vec<f64>,
    /// Tip position in the base frame (m).
    tip_position_m: Vec<f64>,
    /// Tip orientation in the base frame (rotation matrix).
    tip_rotation: Vec<Vec<f64>>,
    /// Linear part of the tip Jacobian, base frame (3 x N).
    jacobian_linear: Vec<Vec<f64>>,
    /// Angular part of the tip Jacobian, base frame (3 x N).
    jacobian_angular: Vec<Vec<f64>>,
    /// Linear J̇q̇ of the tip, base frame (m/s²).
    jdot_qdot_linear: Vec<f64>,
    /// Angular J̇q̇ of the tip, base frame (rad/s²).
    jdot_qdot_angular: Vec<f64>,
}

/// The whole output.
#[derive(Debug, Serialize)]
struct Output {
    robot: String,
    base_link: String,
    tip_link: String,
    joints: Vec<String>,
    gravity_m_s2: [f64; 3],
    states: Vec<Evaluation>,
}

/// A random state within the joints' limits: positions uniform within their
/// limits (±π without), rates uniform within ±`max_rate` or the joint's
/// speed limit, whichever is smaller.
fn random_state(arm: &Arm, rng: &mut SplitMix64, max_rate: f64) -> (Vec<f64>, Vec<f64>) {
    let pi = std::f64::consts::PI;
    arm.joints
        .iter()
        .map(|j| {
            let (lo, hi) = j.limits.position.unwrap_or((-pi, pi));
            let rate = j.limits.velocity.unwrap_or(max_rate).min(max_rate);
            (rng.uniform(lo, hi), rng.uniform(-rate, rate))
        })
        .unzip()
}

fn evaluate<const N: usize>(chain: &SerialChain<N>, q: &[f64], qd: &[f64]) -> Evaluation {
    let qv = nalgebra::SVector::<f64, N>::from_column_slice(q);
    let qdv = nalgebra::SVector::<f64, N>::from_column_slice(qd);
    let pose = chain.tip_pose(&qv);
    let (linear, angular) = chain.tip_jacobian(&qv);
    let (jl, ja) = chain.tip_jdot_qdot(&qv, &qdv);
    Evaluation {
        q: q.to_vec(),
        qd: qd.to_vec(),
        mass_matrix: rows(&chain.mass_matrix(&qv)),
        bias: chain.bias(&qv, &qdv).iter().copied().collect(),
        gravity_torque: chain.gravity_torque(&qv).iter().copied().collect(),
        tip_position_m: pose.translation.vector.iter().copied().collect(),
        tip_rotation: rows(pose.rotation.to_rotation_matrix().matrix()),
        jacobian_linear: rows(&linear),
        jacobian_angular: rows(&angular),
        jdot_qdot_linear: jl.iter().copied().collect(),
        jdot_qdot_angular: ja.iter().copied().collect(),
    }
}

/// Evaluates every state with the arm as a chain of `N` joints.
fn evaluate_all<const N: usize>(
    arm: &Arm,
    gravity: nalgebra::Vector3<f64>,
    states: &[(Vec<f64>, Vec<f64>)],
) -> Result<Vec<Evaluation>, Box<dyn std::error::Error>> {
    let chain = arm.chain::<N>(gravity)?;
    Ok(states
        .iter()
        .map(|(q, qd)| evaluate(&chain, q, qd))
        .collect())
}

/// Prints the evaluations as one JSON document on stdout.
pub fn run(args: &DynamicsArgs) -> CliResult {
    let arm = load_arm(&args.urdf, args.tip.as_deref())?;
    let n = arm.joints.len();
    if !(1..=MAX_JOINTS).contains(&n) {
        return Err(format!(
            "{}: the chain to {} has {n} moving joints; pointwise takes 1 to {MAX_JOINTS}",
            args.urdf.display(),
            arm.tip_link
        )
        .into());
    }
    let mut rng = SplitMix64::new(args.seed);
    let states: Vec<_> = (0..args.random)
        .map(|_| random_state(&arm, &mut rng, args.max_rate))
        .collect();
    let gravity = nalgebra::Vector3::from(args.gravity);
    let evaluations = match n {
        1 => evaluate_all::<1>(&arm, gravity, &states),
        2 => evaluate_all::<2>(&arm, gravity, &states),
        3 => evaluate_all::<3>(&arm, gravity, &states),
        4 => evaluate_all::<4>(&arm, gravity, &states),
        5 => evaluate_all::<5>(&arm, gravity, &states),
        6 => evaluate_all::<6>(&arm, gravity, &states),
        7 => evaluate_all::<7>(&arm, gravity, &states),
        _ => evaluate_all::<MAX_JOINTS>(&arm, gravity, &states),
    }?;
    let output = Output {
        robot: arm.name.clone(),
        base_link: arm.base_link.clone(),
        tip_link: arm.tip_link.clone(),
        joints: arm.joints.iter().map(|j| j.name.clone()).collect(),
        gravity_m_s2: args.gravity,
        states: evaluations,
    };
    outln!("{}", serde_json::to_string(&output)?)?;
    Ok(())
}
