//! `pointwise dynamics`: any serial arm of a URDF file evaluated at random
//! joint states — mass matrix, bias and gravity torque, tip pose, Jacobian
//! and J̇q̇, and with `--derivatives` forward dynamics under a random torque
//! with its derivatives — as one JSON document, for cross-checks against
//! other rigid-body engines (`examples/crosscheck/rigid_body.py` compares it
//! with Pinocchio and MuJoCo).

use super::{CliResult, DynamicsArgs};
use pointwise::model::SerialChain;
use pointwise::rng::SplitMix64;
use pointwise::urdf::{load_arm, Arm};
use serde::Serialize;

/// Most moving joints an arm may have here.
pub const MAX_JOINTS: usize = 8;

/// Largest random torque (N·m or N) of a joint whose URDF gives no effort limit.
const DEFAULT_MAX_TORQUE: f64 = 10.0;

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
    /// With `--derivatives`: forward dynamics at this state and its derivatives.
    #[serde(skip_serializing_if = "Option::is_none")]
    forward_dynamics: Option<ForwardDynamics>,
}

/// Forward dynamics under a random torque and its exact derivatives
/// (`SerialChain::forward_dynamics_derivatives`; rows of matrices, entry
/// (i, j) the derivative of q̈_i by joint j's variable).
#[derive(Debug, Serialize)]
struct ForwardDynamics {
    /// The torque applied (N·m or N).
    tau: Vec<f64>,
    /// q̈ = FD(q, q̇, τ) (rad/s² or m/s²).
    qdd: Vec<f64>,
    /// ∂q̈/∂q (1/s² between like joints).
    d_qdd_d_q: Vec<Vec<f64>>,
    /// ∂q̈/∂q̇ (1/s between like joints).
    d_qdd_d_qd: Vec<Vec<f64>>,
    /// ∂q̈/∂τ = M(q)⁻¹.
    d_qdd_d_tau: Vec<Vec<f64>>,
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

/// A random torque per joint, uniform within ± its URDF effort limit
/// (± [`DEFAULT_MAX_TORQUE`] without one).
fn random_torque(arm: &Arm, rng: &mut SplitMix64) -> Vec<f64> {
    arm.joints
        .iter()
        .map(|j| {
            let bound = j.limits.effort.unwrap_or(DEFAULT_MAX_TORQUE);
            rng.uniform(-bound, bound)
        })
        .collect()
}

/// One random state: positions, rates and, with `--derivatives`, a torque.
struct RandomState {
    q: Vec<f64>,
    qd: Vec<f64>,
    tau: Option<Vec<f64>>,
}

fn evaluate<const N: usize>(
    chain: &SerialChain<N>,
    state: &RandomState,
) -> Result<Evaluation, Box<dyn std::error::Error>> {
    let (q, qd) = (&state.q, &state.qd);
    let qv = nalgebra::SVector::<f64, N>::from_column_slice(q);
    let qdv = nalgebra::SVector::<f64, N>::from_column_slice(qd);
    let pose = chain.tip_pose(&qv);
    let (linear, angular) = chain.tip_jacobian(&qv);
    let (jl, ja) = chain.tip_jdot_qdot(&qv, &qdv);
    let forward_dynamics = match &state.tau {
        None => None,
        Some(tau) => {
            let tauv = nalgebra::SVector::<f64, N>::from_column_slice(tau);
            let d = chain
                .forward_dynamics_derivatives(&qv, &qdv, &tauv)
                .ok_or_else(|| format!("the mass matrix is not positive definite at q = {q:?}"))?;
            Some(ForwardDynamics {
                tau: tau.clone(),
                qdd: d.qdd.iter().copied().collect(),
                d_qdd_d_q: rows(&d.d_qdd_d_q),
                d_qdd_d_qd: rows(&d.d_qdd_d_qd),
                d_qdd_d_tau: rows(&d.d_qdd_d_tau),
            })
        }
    };
    Ok(Evaluation {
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
        forward_dynamics,
    })
}

/// Evaluates every state with the arm as a chain of `N` joints.
fn evaluate_all<const N: usize>(
    arm: &Arm,
    gravity: nalgebra::Vector3<f64>,
    states: &[RandomState],
) -> Result<Vec<Evaluation>, Box<dyn std::error::Error>> {
    let chain = arm.chain::<N>(gravity)?;
    states.iter().map(|s| evaluate(&chain, s)).collect()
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
    let mut states: Vec<_> = (0..args.random)
        .map(|_| {
            let (q, qd) = random_state(&arm, &mut rng, args.max_rate);
            RandomState { q, qd, tau: None }
        })
        .collect();
    // The torques are drawn after every state, so that the states do not
    // depend on --derivatives.
    if args.derivatives {
        for state in &mut states {
            state.tau = Some(random_torque(&arm, &mut rng));
        }
    }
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
