//! The control cycle allocates nothing: a counting global allocator watches
//! `Controller::step` (law, QP, model, path and bound check) for every law.

use pointwise::config::{Config, Scenario};
use pointwise::law::{LawKind, PdTarget};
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
    for (law, target) in [
        (LawKind::Rmac, PdTarget::Horizon),
        (LawKind::PointwiseOptimal, PdTarget::Horizon),
        (LawKind::PdOptimal, PdTarget::Horizon),
        (LawKind::PdOptimal, PdTarget::FeasibleHorizon),
        (LawKind::Mpc, PdTarget::Horizon),
    ] {
        let mut config = Config::default();
        config.law.kind = law;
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
            "{}: {used} allocations in {} cycles",
            law.name(),
            scenario.steps + 1
        );
        assert_eq!(bounded as u64, scenario.steps + 1);
    }
}
