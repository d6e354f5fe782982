//! Per-cycle compute of the N-joint laws (`pointwise_core::arm`), in-process:
//! at N = 2 on the paper's SCARA as a chain (the planar tip on the paper's
//! circle) and at N = 7 on the Franka Panda of
//! `config/robots/panda/panda.urdf` (built into the binary; the tip
//! position on a 10 cm circle at 0.5 m/s in front of the ready posture, with
//! the null-space posture term). Each law runs the closed loop against its
//! own model (the core's `ArmPlant`, RK4 at a tenth of the 1 ms period) and each cycle's
//! task linearisation plus law step (with the path ahead, which only the
//! MPC reads) is timed.

use pointwise::ipc::monotonic_ns;
use pointwise::rt::{LatencySamples, Percentiles};
use pointwise_core::arm::{
    ArmLaw, ArmMpc, ArmMpcSettings, ArmPdOptimal, ArmPdOptimalSettings, ArmPointwiseOptimal,
    ArmPointwiseOptimalSettings, ArmRmac, ArmRmacSettings, ArmState, ArmTask, ArmTorqueLimits,
    NullSpacePosture, PlanarTipTask, TaskPreview, TipPositionTask,
};
use pointwise_core::model::chain::{JointVector, SerialChain};
use pointwise_core::model::{scara_chain, Elbow, Scara, ScaraParams, Task2};
use pointwise_core::path::{Circle, Circle3, Path, SpacePath};
use pointwise_core::plant::{ArmPlant, ArmPlantEffects, ArmPlantOptions};
use serde::Serialize;

/// The Panda's URDF, as vendored.
pub(super) const PANDA_URDF: &str = include_str!("../../../config/robots/panda/panda.urdf");
/// The Panda's published torque limits (N·m).
const PANDA_LIMITS_NM: [f64; 7] = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0];
/// The Panda's ready posture (rad).
const PANDA_READY_RAD: [f64; 7] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
/// Control period (s) and plant sub-steps per period.
const PERIOD_S: f64 = 1e-3;
const SUBSTEPS: usize = 10;

/// One law's compute figures.
#[derive(Debug, Clone, Serialize)]
pub struct ArmLawCompute {
    /// Joints.
    pub joints: usize,
    /// The arm (`scara-chain` or `panda`).
    pub arm: &'static str,
    /// The task (`planar-tip` or `tip-position`).
    pub task: &'static str,
    /// The law (`rmac`, `pointwise-optimal`, `pd-optimal`, `mpc`).
    pub law: &'static str,
    /// Per-cycle compute (ns).
    pub compute_ns: Percentiles,
}

/// Runs `law` `repeats` times over `steps` cycles in closed loop and times
/// every cycle's linearisation and step.
#[allow(clippy::too_many_arguments)]
fn time_law<const N: usize, const M: usize, T: ArmTask<N, M>>(
    law: &mut impl ArmLaw<N, M>,
    chain: &SerialChain<N>,
    task: &T,
    start: ArmState<N>,
    steps: usize,
    desired: impl Fn(f64) -> T::Desired,
    repeats: u32,
) -> Result<Percentiles, String> {
    let mut samples = LatencySamples::with_capacity(steps * repeats as usize);
    for _ in 0..repeats {
        law.reset();
        let options = ArmPlantOptions {
            step_s: PERIOD_S / SUBSTEPS as f64,
            substeps: SUBSTEPS as u32,
            effects: ArmPlantEffects::default(),
        };
        let mut plant = ArmPlant::new(*chain, options, start);
        let mut state = start;
        for k in 0..steps {
            let t_s = k as f64 * PERIOD_S;
            let t0 = monotonic_ns();
            let linearised = task.linearise(chain, &state, &desired(t_s));
            let preview = TaskPreview {
                task,
                sample: |ahead: f64| desired(t_s + ahead),
                remaining_s: f64::INFINITY,
            };
            let out =
                std::hint::black_box(law.step_with_preview(chain, &state, &linearised, &preview));
            samples.record((monotonic_ns() - t0) as i64);
            plant.step(&out.torque);
            state = plant.true_state();
            if !(state.q.iter().chain(state.qd.iter()).all(|v| v.is_finite())) {
                return Err("the arm's mass matrix became singular".to_string());
            }
        }
    }
    Ok(samples.percentiles())
}

/// One closed loop on one arm and task: what the three laws share.
struct LoopSetup<'a, const N: usize, T, D> {
    arm: &'static str,
    task_name: &'static str,
    chain: &'a SerialChain<N>,
    task: T,
    start: ArmState<N>,
    steps: usize,
    desired: D,
    limits: ArmTorqueLimits<N>,
    posture: Option<NullSpacePosture<N>>,
    /// Each joint's rate limit (rad/s; infinite: none), for the MPC.
    rate_limits: [f64; N],
    /// Reference gains of RMAC and pointwise optimal (1/s, 1/s²).
    kv_kp: (f64, f64),
}

/// Times RMAC, pointwise optimal (QP rows `PO_ROWS` = 2 N, also the MPC's
/// state size), PD-optimal (gains `PD_GAINS`, rows `PD_ROWS`) and the MPC
/// on `setup`, `repeats` runs each.
fn time_three_laws<
    const N: usize,
    const M: usize,
    const PO_ROWS: usize,
    const PD_GAINS: usize,
    const PD_ROWS: usize,
    T: ArmTask<N, M>,
    D: Fn(f64) -> T::Desired + Copy,
>(
    setup: &LoopSetup<'_, N, T, D>,
    repeats: u32,
    out: &mut Vec<ArmLawCompute>,
) -> Result<(), String> {
    let s = setup;
    let (kv, kp) = s.kv_kp;
    let mut figures = Vec::with_capacity(4);
    figures.push(("rmac", {
        let mut law = ArmRmac::<N, M>::new(ArmRmacSettings::uniform(kv, kp), s.limits, s.posture);
        time_law(
            &mut law, s.chain, &s.task, s.start, s.steps, s.desired, repeats,
        )
    }?));
    figures.push(("pointwise-optimal", {
        let settings = ArmPointwiseOptimalSettings::uniform(kv, kp);
        let mut law = ArmPointwiseOptimal::<N, M, PO_ROWS>::new(settings, s.limits, s.posture);
        time_law(
            &mut law, s.chain, &s.task, s.start, s.steps, s.desired, repeats,
        )
    }?));
    figures.push(("pd-optimal", {
        let settings = ArmPdOptimalSettings::default();
        let mut law = ArmPdOptimal::<N, M, PD_GAINS, PD_ROWS>::new(settings, s.limits, s.posture);
        time_law(
            &mut law, s.chain, &s.task, s.start, s.steps, s.desired, repeats,
        )
    }?));
    figures.push(("mpc", {
        let mut law = ArmMpc::<N, M, PO_ROWS>::new(
            ArmMpcSettings::default(),
            s.limits,
            s.rate_limits,
            s.posture,
        );
        time_law(
            &mut law, s.chain, &s.task, s.start, s.steps, s.desired, repeats,
        )
    }?));
    for (law, compute_ns) in figures {
        out.push(ArmLawCompute {
            joints: N,
            arm: s.arm,
            task: s.task_name,
            law,
            compute_ns,
        });
    }
    Ok(())
}

/// The three laws' figures at N = 2 and N = 7, `repeats` runs each.
pub fn arm_law_compute(repeats: u32) -> Result<Vec<ArmLawCompute>, String> {
    let mut out = Vec::new();

    // N = 2: the paper's arm and circle, the paper's gains and bounds.
    let params = ScaraParams::default();
    let scara = Scara::new(params).map_err(|e| e.to_string())?;
    let chain2 = scara_chain(&params).map_err(|e| e.to_string())?;
    let circle = Circle::new(Task2::new(0.45, 0.13), 0.03, 0.1902, 0.0, 2.0)
        .ok_or("the paper's circle is invalid")?;
    let q0 = scara
        .inverse_kinematics(&circle.sample(0.0).position, Elbow::Positive)
        .map_err(|e| format!("the paper's circle starts out of reach: {e:?}"))?;
    let start2 = ArmState {
        q: q0,
        qd: JointVector::<2>::zeros(),
    };
    let limits2 = ArmTorqueLimits::new([4.0, 2.0]).map_err(|e| e.to_string())?;
    let steps2 = (circle.duration_s() / PERIOD_S).round() as usize;
    let scara_loop = LoopSetup {
        arm: "scara-chain",
        task_name: "planar-tip",
        chain: &chain2,
        task: PlanarTipTask,
        start: start2,
        steps: steps2,
        desired: |t: f64| circle.sample(t),
        limits: limits2,
        posture: None,
        rate_limits: [f64::INFINITY; 2],
        kv_kp: (54.0, 300.0),
    };
    time_three_laws::<2, 2, 4, 4, 12, _, _>(&scara_loop, repeats, &mut out)?;

    // N = 7: the Panda on a 3-D circle under its published limits.
    let arm = pointwise_driver::urdf::parse_arm(PANDA_URDF, Some("panda_hand_tcp"))
        .map_err(|e| e.to_string())?;
    let panda = arm
        .chain::<7>(nalgebra::Vector3::new(0.0, 0.0, -9.81))
        .map_err(|e| e.to_string())?;
    let rate_limits: [f64; 7] = std::array::from_fn(|i| {
        arm.joints[i]
            .limits
            .velocity
            .filter(|v| *v > 0.0)
            .unwrap_or(f64::INFINITY)
    });
    let ready = JointVector::<7>::from(PANDA_READY_RAD);
    let start7 = ArmState {
        q: ready,
        qd: JointVector::<7>::zeros(),
    };
    let tilt = 30f64.to_radians();
    let along = nalgebra::Vector3::new(0.0, 1.0, 0.0);
    let circle3 = Circle3::new(
        panda.tip_position(&ready) - along * 0.1,
        0.1,
        0.5,
        1.0,
        nalgebra::Vector3::new(tilt.cos(), 0.0, tilt.sin()),
        along,
    )
    .map_err(|e| e.to_string())?;
    let steps7 = (circle3.duration_s() / PERIOD_S).round() as usize;
    let limits7 = ArmTorqueLimits::new(PANDA_LIMITS_NM).map_err(|e| e.to_string())?;
    let posture = Some(NullSpacePosture {
        posture: ready,
        stiffness_1_s2: 25.0,
        damping_1_s: 10.0,
    });
    let panda_loop = LoopSetup {
        arm: "panda",
        task_name: "tip-position",
        chain: &panda,
        task: TipPositionTask,
        start: start7,
        steps: steps7,
        desired: |t: f64| circle3.sample(t),
        limits: limits7,
        posture,
        rate_limits,
        kv_kp: (40.0, 400.0),
    };
    time_three_laws::<7, 3, 14, 6, 34, _, _>(&panda_loop, repeats, &mut out)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_arm_law_is_timed_at_two_and_seven_joints() {
        let figures = arm_law_compute(1).unwrap();
        assert_eq!(figures.len(), 8);
        for f in &figures {
            // One closed loop: two laps of the paper's circle (1.98 s) or
            // one lap of the Panda's (1.26 s), at 1 kHz.
            let steps = if f.joints == 2 { 1982 } else { 1257 };
            assert_eq!(f.compute_ns.count, steps, "{f:?}");
            assert!(f.compute_ns.p50 > 0.0 && f.compute_ns.p99 >= f.compute_ns.p50);
        }
        assert_eq!(figures.iter().filter(|f| f.joints == 7).count(), 4);
    }
}
