//! The serial-chain algorithms allocate nothing, for the SCARA (N = 2) and a
//! 7-joint arm: a counting global allocator watches every one of them.

use nalgebra::{Isometry3, Matrix3, SVector, Translation3, UnitQuaternion, Vector3};
use pointwise_core::model::{
    scara_chain, ChainJoint, JointKind, LinkInertia, ScaraParams, SerialChain,
};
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
