//! The control cycle allocates nothing: a counting global allocator watches
//! `Controller::step` (law, QP, model, path, bound check and the online
//! identification of the model's masses) for every law, every serial-chain
//! algorithm of the core for N = 2 and N = 7, and every N-joint arm law
//! (`pointwise_core::arm`) at N = 2 and N = 7, and a change through the
//! control service's mailbox (a law rebuilt between two cycles) for the
//! SCARA and for the Panda, and the Panda's cycle identifying its tip
//! payload online.

use nalgebra::{Isometry3, Matrix3, SVector, Translation3, UnitQuaternion, Vector3};
use pointwise::config::{Config, IdentificationMethod, Scenario};
use pointwise::law::{LawKind, PdTarget};
use pointwise::model::{scara_chain, ChainJoint, JointKind, LinkInertia, ScaraParams, SerialChain};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

// SAFETY: forwards to the system allocator; only counts on the calling thread.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> u64 {
    ALLOCATIONS.with(|c| c.get())
}

#[test]
fn a_control_cycle_allocates_nothing_for_any_law() {
    for (law, target, identification) in [
        (LawKind::Rmac, PdTarget::Horizon, IdentificationMethod::Off),
        (
            LawKind::PointwiseOptimal,
            PdTarget::Horizon,
            IdentificationMethod::Off,
        ),
        (
            LawKind::PdOptimal,
            PdTarget::Horizon,
            IdentificationMethod::Off,
        ),
        (
            LawKind::PdOptimal,
            PdTarget::FeasibleHorizon,
            IdentificationMethod::Off,
        ),
        (LawKind::Mpc, PdTarget::Horizon, IdentificationMethod::Off),
        (LawKind::Mpc, PdTarget::Horizon, IdentificationMethod::Rls),
        (
            LawKind::PdOptimal,
            PdTarget::Horizon,
            IdentificationMethod::Rls,
        ),
    ] {
        let mut config = Config::default();
        config.law.kind = law;
        config.identification.method = identification;
        // A wrong model, so that the estimate moves.
        config.controller_model.mass_scale = 0.5;
        config.law.pd_optimal.target = target;
        config.law.pd_optimal.joint_velocity_limit_rad_s = Some([5.0, 5.0]);
        config.law.pd_optimal.torque_rate_limit_nm_s = Some([1000.0, 1000.0]);
        let scenario = Scenario::new(config).unwrap();
        let mut controller = scenario.make_controller();
        let mut plant = scenario.make_plant();
        let before = allocations();
        let mut bounded = 0;
        for k in 0..=scenario.steps {
            let state = plant.measure();
            let step = controller.step(scenario.time_of_step(k), &state);
            bounded += usize::from(controller.limits().contains(&step.tau.nm()));
            plant.step(&step.tau);
        }
        let used = allocations() - before;
        assert_eq!(
            used,
            0,
            "{} (identification {}): {used} allocations in {} cycles",
            law.name(),
            identification.name(),
            scenario.steps + 1
        );
        assert_eq!(bounded as u64, scenario.steps + 1);
    }
}

/// Every algorithm at a few states; returns a checksum so nothing is
/// optimised away.
fn exercise<const N: usize>(chain: &SerialChain<N>) -> f64 {
    let mut sum = 0.0;
    for k in 0..50 {
        let t = k as f64 * 0.1;
        let q = SVector::<f64, N>::from_fn(|i, _| (t + i as f64).sin());
        let qd = SVector::<f64, N>::from_fn(|i, _| (t * 2.0 + i as f64).cos());
        let tau = chain.inverse_dynamics(&q, &qd, &qd);
        sum += tau.sum() + chain.bias(&q, &qd).sum() + chain.gravity_torque(&q).sum();
        sum += chain.mass_matrix(&q).sum();
        sum += chain
            .forward_dynamics(&q, &qd, &tau)
            .map_or(0.0, |a| a.sum());
        let (linear, angular) = chain.tip_jacobian(&q);
        let (jl, ja) = chain.tip_jdot_qdot(&q, &qd);
        sum += linear.sum() + angular.sum() + jl.sum() + ja.sum();
        sum += chain.tip_position(&q).sum() + chain.kinetic_energy(&q, &qd);
    }
    sum
}

#[test]
fn the_chain_algorithms_allocate_nothing_for_two_and_seven_joints() {
    let scara = scara_chain(&ScaraParams::PAPER).unwrap();
    let joint = |i: usize| ChainJoint {
        kind: if i == 3 {
            JointKind::Prismatic
        } else {
            JointKind::Revolute
        },
        origin: Isometry3::from_parts(
            Translation3::new(0.0, 0.05, 0.3),
            UnitQuaternion::from_euler_angles(if i % 2 == 0 { 1.57 } else { -1.57 }, 0.0, 0.0),
        ),
        axis: Vector3::z_axis(),
    };
    let link = LinkInertia {
        mass_kg: 2.0,
        com_m: Vector3::new(0.0, 0.02, 0.1),
        inertia_kg_m2: Matrix3::from_diagonal(&Vector3::new(0.02, 0.02, 0.01)),
    };
    let arm = SerialChain::new(
        std::array::from_fn(joint),
        [link; 7],
        Isometry3::translation(0.0, 0.0, 0.1),
        Vector3::new(0.0, 0.0, -9.81),
    )
    .unwrap();
    let before = allocations();
    let checksum = exercise(&scara) + exercise(&arm);
    let used = allocations() - before;
    assert!(checksum.is_finite());
    assert_eq!(used, 0, "{used} allocations");
}

#[test]
fn a_change_through_the_control_mailbox_allocates_nothing_in_the_loop() {
    use pointwise::control::lifecycle::{Lifecycle, Transition};
    use pointwise::daemon::control::{mailbox, LoopAck, LoopCommand};
    use pointwise::daemon::core::{LiveChange, LoopSafety};
    use pointwise_core::control::ArmLawKind;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    let scenario = Scenario::new(Config::default()).unwrap();
    let mut controller = scenario.make_controller();
    let mut plant = scenario.make_plant();
    let (link, loop_side) = mailbox();
    let stop = Arc::new(AtomicBool::new(false));
    // The control thread's side: a gain change with a switch, another
    // switch, then a stop.
    let sender_stop = stop.clone();
    let sender = std::thread::spawn(move || {
        let mut settings = pointwise::law::LawSettings {
            kind: LawKind::Rmac,
            kv: [54.0, 54.0],
            kp: [300.0, 300.0],
            ..Default::default()
        };
        let apply = |law: pointwise::law::LawSettings| {
            LoopCommand::Apply(LiveChange {
                law: law.choice(0.001),
                safety: LoopSafety::scara(&Default::default()),
            })
        };
        let first = link.send(apply(settings), &sender_stop);
        settings.kind = LawKind::PdOptimal;
        let second = link.send(apply(settings), &sender_stop);
        let third = link.send(LoopCommand::Transition(Transition::Stop), &sender_stop);
        (first, second, third)
    });
    let before = allocations();
    let mut applied = 0;
    let mut lifecycle = Lifecycle::Active;
    let started = std::time::Instant::now();
    let mut k = 0u64;
    // Every step of the path, and on (the circle goes on) until the three
    // commands came, for at most 20 s of a loaded machine.
    while (k <= scenario.steps || applied < 3) && started.elapsed().as_secs() < 20 {
        // Between two cycles, as the controller's loop does.
        if let Some(command) = loop_side.next() {
            let outcome = match command {
                LoopCommand::Apply(LiveChange { law, .. }) => {
                    controller.set_law(&law).expect("a checked law");
                    Ok(lifecycle)
                }
                LoopCommand::Transition(t) => lifecycle.after(t).inspect(|l| lifecycle = *l),
            };
            loop_side.ack(LoopAck {
                outcome,
                effective_after_state: k,
            });
            applied += 1;
        }
        let state = plant.measure();
        let step = controller.step(scenario.time_of_step(k), &state);
        plant.step(&step.tau);
        if applied < 3 {
            // Give the sender time to queue the next command.
            std::thread::yield_now();
        }
        k += 1;
    }
    let used = allocations() - before;
    // A sender still waiting (the loop gave up) ends instead of hanging.
    stop.store(true, Ordering::Relaxed);
    drop(loop_side);
    let (first, second, third) = sender.join().unwrap();
    assert_eq!(applied, 3, "the three commands arrived during the run");
    assert!(first.is_ok() && second.is_ok());
    assert_eq!(third.unwrap().outcome, Ok(Lifecycle::Stopped));
    assert_eq!(controller.law_kind(), ArmLawKind::PdOptimal);
    assert_eq!(used, 0, "{used} allocations in the loop thread");
}

/// The Panda's controller as the daemon runs it (`ArmCore`), taking a gain
/// change, a law switch and a safety change from the control thread's
/// side (checked there by the arm scenario's validation) through the
/// mailbox between two cycles: the loop's thread allocates nothing.
#[test]
fn an_arm_change_through_the_control_mailbox_allocates_nothing_in_the_loop() {
    use pointwise::config::ArmScenario;
    use pointwise::daemon::control::{mailbox, LoopAck, LoopCommand};
    use pointwise::daemon::core::{ArmCore, ControlCore};
    use pointwise::daemon::parameters::ArmParameters;
    use pointwise_core::control::ArmLawKind;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/panda.toml");
    let scenario = ArmScenario::load(&path).unwrap();
    let mut core = ArmCore {
        controller: scenario.make_controller::<7>().unwrap(),
    };
    let limits = scenario.limits::<7>().unwrap();
    let mut safe = scenario
        .safety
        .response(scenario.controller_chain::<7>().unwrap(), limits);
    let mut plant = scenario.make_plant::<7>().unwrap();
    let parameters = ArmParameters::new(scenario.clone());
    let (link, loop_side) = mailbox();
    let stop = Arc::new(AtomicBool::new(false));
    let sender_stop = stop.clone();
    let sender = std::thread::spawn(move || {
        let mut p = parameters;
        let mut acks = Vec::new();
        for (key, value) in [
            ("law.kv_per_s", "50"),
            ("law.kind", "rmac"),
            ("safety.damping_nm_s_rad", "2.0"),
        ] {
            p = p.set(key, value).unwrap();
            acks.push(
                link.send(LoopCommand::Apply(p.change()), &sender_stop)
                    .is_ok(),
            );
        }
        acks
    });
    let mut telemetry = pointwise::ipc::Telemetry::default();
    let before = allocations();
    let mut applied = 0;
    let started = std::time::Instant::now();
    let mut k = 0u64;
    let mut damping = [0.0; 7];
    while (k <= scenario.steps || applied < 3) && started.elapsed().as_secs() < 30 {
        if let Some(command) = loop_side.next() {
            let LoopCommand::Apply(change) = command else {
                unreachable!("only changes are sent")
            };
            let safety = core.apply(&change).expect("an arm change");
            safe = safe.reconfigured(
                safety.safe_action,
                safety.damping_nm_s_rad,
                safety.hold_gains,
                limits,
            );
            damping = safety.damping_nm_s_rad;
            loop_side.ack(LoopAck {
                outcome: Ok(pointwise::control::lifecycle::Lifecycle::Active),
                effective_after_state: k,
            });
            applied += 1;
        }
        let state = plant.measure();
        let q: [f64; 7] = std::array::from_fn(|i| state.q[i]);
        let qd: [f64; 7] = std::array::from_fn(|i| state.qd[i]);
        let step = core.cycle(scenario.time_of_step(k), &q, &qd, &mut telemetry);
        plant.step(&step.tau);
        if applied < 3 {
            std::thread::yield_now();
        }
        k += 1;
    }
    let used = allocations() - before;
    stop.store(true, Ordering::Relaxed);
    drop(loop_side);
    let acks = sender.join().unwrap();
    assert_eq!(applied, 3, "the three changes arrived during the run");
    assert_eq!(acks, [true; 3]);
    assert_eq!(core.controller.law_kind(), ArmLawKind::Rmac);
    assert_eq!(telemetry.kv_per_s[..3], [50.0; 3], "RMAC runs the new gain");
    assert_eq!(damping, [2.0; 7]);
    assert_eq!(used, 0, "{used} allocations in the loop thread");
}

/// Steps one arm law along a circle `steps` times and returns a checksum.
fn step_arm_law<const N: usize, const M: usize, T: pointwise_core::arm::ArmTask<N, M>>(
    law: &mut impl pointwise_core::arm::ArmLaw<N, M>,
    task: &T,
    chain: &SerialChain<N>,
    desired: impl Fn(f64) -> T::Desired,
) -> f64 {
    let mut sum = 0.0;
    for k in 0..200 {
        let t = k as f64 * 1e-3;
        let state = pointwise_core::arm::ArmState {
            q: SVector::<f64, N>::from_fn(|i, _| 0.3 + 0.2 * (t + i as f64).sin()),
            qd: SVector::<f64, N>::from_fn(|i, _| 0.5 * (2.0 * t + i as f64).cos()),
        };
        let out = pointwise_core::arm::control_step(law, chain, task, &state, &desired(t));
        sum += out.torque.nm().sum() + out.kv.sum() + out.kp.sum();
    }
    sum
}

#[test]
fn the_arm_laws_allocate_nothing_for_two_and_seven_joints() {
    use pointwise_core::arm::*;
    use pointwise_core::path::{Circle, Circle3, Path, PoseSample, SpacePath};
    let scara = scara_chain(&ScaraParams::PAPER).unwrap();
    let urdf =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/robots/panda/panda.urdf");
    let panda = pointwise_driver::urdf::load_arm(&urdf, Some("panda_hand_tcp"))
        .unwrap()
        .chain::<7>(Vector3::new(0.0, 0.0, -9.81))
        .unwrap();
    let planar = Circle::new(nalgebra::Vector2::new(0.45, 0.13), 0.03, 0.1902, 0.0, 2.0).unwrap();
    let circle = Circle3::new(
        Vector3::new(0.3, 0.0, 0.5),
        0.1,
        0.5,
        1.0,
        Vector3::x(),
        Vector3::y(),
    )
    .unwrap();
    let l2 = ArmTorqueLimits::new([4.0, 2.0]).unwrap();
    let l7 = ArmTorqueLimits::new([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]).unwrap();
    let posture = Some(NullSpacePosture {
        posture: SVector::<f64, 7>::from_element(0.3),
        stiffness_1_s2: 25.0,
        damping_1_s: 10.0,
    });
    let mut rmac2 = ArmRmac::new(ArmRmacSettings::uniform(12.0, 36.0), l2, None);
    let mut po2 = ArmPointwiseOptimal::<2, 2, 4>::new(
        ArmPointwiseOptimalSettings::uniform(12.0, 36.0),
        l2,
        None,
    );
    let mut pd2 = ArmPdOptimal::<2, 2, 4, 12>::new(ArmPdOptimalSettings::default(), l2, None);
    let mut rmac7 = ArmRmac::new(ArmRmacSettings::uniform(40.0, 400.0), l7, posture);
    let mut po7 = ArmPointwiseOptimal::<7, 3, 14>::new(
        ArmPointwiseOptimalSettings::uniform(40.0, 400.0),
        l7,
        posture,
    );
    let mut pd7 = ArmPdOptimal::<7, 3, 6, 34>::new(ArmPdOptimalSettings::default(), l7, posture);
    let mut pose7 = ArmPdOptimal::<7, 6, 12, 40>::new(ArmPdOptimalSettings::default(), l7, posture);
    let orientation = panda
        .tip_pose(&SVector::<f64, 7>::from_element(0.3))
        .rotation;
    let before = allocations();
    let planar_goal = |t: f64| planar.sample(t);
    let point_goal = |t: f64| circle.sample(t);
    let checksum = step_arm_law(&mut rmac2, &PlanarTipTask, &scara, planar_goal)
        + step_arm_law(&mut po2, &PlanarTipTask, &scara, planar_goal)
        + step_arm_law(&mut pd2, &PlanarTipTask, &scara, planar_goal)
        + step_arm_law(&mut rmac7, &TipPositionTask, &panda, point_goal)
        + step_arm_law(&mut po7, &TipPositionTask, &panda, point_goal)
        + step_arm_law(&mut pd7, &TipPositionTask, &panda, point_goal)
        + step_arm_law(&mut pose7, &TipPoseTask, &panda, |t| {
            PoseSample::fixed_orientation(circle.sample(t), orientation)
        });
    let used = allocations() - before;
    assert!(checksum.is_finite());
    assert_eq!(used, 0, "{used} allocations");
}

/// Runs an N-joint controller against an N-joint plant for `steps` cycles
/// (measure, step, integrate); returns a checksum.
fn arm_loop<const N: usize>(
    controller: &mut pointwise_core::control::ArmController<N>,
    plant: &mut pointwise_core::plant::ArmPlant<N>,
    steps: usize,
) -> f64
where
    pointwise_core::control::Joints<N>: pointwise_core::control::SupportedJoints<N>,
{
    let mut sum = 0.0;
    for k in 0..steps {
        let measured = plant.measure();
        let step = controller.step(k as f64 * 1e-3, &measured);
        sum += step.tau.nm().sum() + step.kv_per_s.iter().sum::<f64>() + step.task_error[0];
        plant.step(&step.tau);
    }
    sum
}

#[test]
fn the_arm_controller_and_plant_allocate_nothing_for_two_and_seven_joints() {
    use pointwise_core::arm::{ArmState, ArmTorqueLimits, NullSpacePosture};
    use pointwise_core::control::arm::tip_orientation;
    use pointwise_core::control::tracking::TrackingSettings;
    use pointwise_core::control::{ArmController, ArmLawChoice, ArmLawKind, ArmPath, ArmTaskKind};
    use pointwise_core::path::{Circle3, JointTrajectory};
    use pointwise_core::plant::{ArmPlant, ArmPlantEffects, ArmPlantOptions};
    let urdf =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/robots/panda/panda.urdf");
    let panda = pointwise_driver::urdf::load_arm(&urdf, Some("panda_hand_tcp"))
        .unwrap()
        .chain::<7>(Vector3::new(0.0, 0.0, -9.81))
        .unwrap();
    let scara = scara_chain(&ScaraParams::PAPER).unwrap();
    let ready = SVector::<f64, 7>::from([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]);
    let tip = panda.tip_position(&ready);
    let circle = Circle3::new(
        tip - Vector3::y() * 0.1,
        0.1,
        0.5,
        1.0,
        Vector3::x(),
        Vector3::y(),
    )
    .unwrap();
    let planar = Circle3::new(
        Vector3::new(0.45, 0.13, 0.0),
        0.03,
        0.1902,
        2.0,
        Vector3::z(),
        Vector3::x(),
    )
    .unwrap();
    let effects = |seed| ArmPlantEffects {
        viscous_friction_nm_s_rad: [0.01; 7],
        coulomb_friction_nm: [0.01; 7],
        encoder_resolution_rad: [1e-6; 7],
        position_noise_rad: [1e-6; 7],
        velocity_noise_rad_s: [1e-5; 7],
        noise_seed: seed,
    };
    let options7 = ArmPlantOptions {
        step_s: 1e-4,
        substeps: 10,
        effects: effects(3),
    };
    let e = effects(4);
    let options2 = ArmPlantOptions {
        step_s: 1e-4,
        substeps: 10,
        effects: ArmPlantEffects::<2> {
            viscous_friction_nm_s_rad: [0.01; 2],
            coulomb_friction_nm: [0.01; 2],
            encoder_resolution_rad: [1e-6; 2],
            position_noise_rad: [1e-6; 2],
            velocity_noise_rad_s: [1e-5; 2],
            noise_seed: e.noise_seed,
        },
    };
    let l7 = ArmTorqueLimits::new([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]).unwrap();
    let l2 = ArmTorqueLimits::new([4.0, 2.0]).unwrap();
    let posture = Some(NullSpacePosture {
        posture: ready,
        stiffness_1_s2: 25.0,
        damping_1_s: 10.0,
    });
    let joint_path = JointTrajectory::through(&[ready, ready * 0.9, ready], &[0.5, 0.5]).unwrap();
    let scara_start = ArmState {
        q: SVector::<f64, 2>::new(-0.3, 1.2),
        qd: SVector::<f64, 2>::zeros(),
    };
    let mut checksum = 0.0;
    let mut used = 0;
    for kind in ArmLawKind::ALL {
        let law = ArmLawChoice {
            kind,
            ..ArmLawChoice::default()
        };
        for (task, path) in [
            (ArmTaskKind::TipPosition, ArmPath::Circle(circle)),
            (
                ArmTaskKind::Pose {
                    orientation: tip_orientation(&panda, &ready),
                },
                ArmPath::Circle(circle),
            ),
            (ArmTaskKind::Joint, ArmPath::Joint(joint_path)),
        ] {
            let mut c = ArmController::new(
                panda.with_masses_scaled(0.8),
                path,
                task,
                &law,
                posture,
                l7,
                TrackingSettings::default(),
            )
            .unwrap();
            let start = ArmState {
                q: ready,
                qd: SVector::<f64, 7>::zeros(),
            };
            let mut plant = ArmPlant::new(panda, options7, start);
            let before = allocations();
            checksum += arm_loop(&mut c, &mut plant, 100);
            used += allocations() - before;
        }
        let mut c = ArmController::new(
            scara,
            ArmPath::Circle(planar),
            ArmTaskKind::PlanarTip,
            &law,
            None,
            l2,
            TrackingSettings::default(),
        )
        .unwrap();
        let mut plant = ArmPlant::new(scara, options2, scara_start);
        let before = allocations();
        checksum += arm_loop(&mut c, &mut plant, 100);
        used += allocations() - before;
    }
    assert!(checksum.is_finite());
    assert_eq!(used, 0, "{used} allocations");
}

#[test]
fn an_arm_cycle_identifying_its_payload_allocates_nothing() {
    use pointwise::config::arm::PayloadConfig;
    use pointwise::config::{ArmConfig, ArmScenario};
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/panda.toml");
    let mut config = ArmConfig::load(&path).unwrap();
    config.identification.method = IdentificationMethod::Rls;
    // An unknown payload, so that the estimate moves.
    config.plant.payload = Some(PayloadConfig {
        mass_kg: 2.0,
        com_m: [0.0, 0.0, 0.05],
        inertia_kg_m2: Some(vec![0.002, 0.002, 0.001]),
    });
    let scenario = ArmScenario::new(config, path.parent().unwrap()).unwrap();
    let mut controller = scenario.make_controller::<7>().unwrap();
    let mut plant = scenario.make_plant::<7>().unwrap();
    let before = allocations();
    for k in 0..=scenario.steps {
        let state = plant.measure();
        let step = controller.step(scenario.time_of_step(k), &state);
        plant.step(&step.tau);
    }
    let used = allocations() - before;
    assert_eq!(
        used,
        0,
        "{used} allocations in {} cycles",
        scenario.steps + 1
    );
    let mass = controller.identification().unwrap().payload().mass_kg;
    assert!((mass - 2.0).abs() < 0.1, "identified {mass} kg");
}
