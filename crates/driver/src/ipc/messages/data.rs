//! The loop's messages: the plant's [`JointState`], the controller's
//! [`TorqueCommand`] and its [`Telemetry`], with their layout pins.

use iceoryx2::prelude::ZeroCopySend;
use pointwise_core::arm::BoundedArmTorque;
use pointwise_core::law::BoundedTorque;

use super::*;

/// Joint state published by the plant once per plant step.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("pointwise_JointState_v2")]
pub struct JointState {
    /// Layout version of this message (unitless, must equal [`LAYOUT_VERSION`]).
    pub layout_version: u32,
    /// Plant status bits (unitless bit set, see [`status`]).
    pub status_flags: u32,
    /// Plant publication counter, +1 per published state (count).
    pub sequence: u64,
    /// Plant's own clock at the sampled state (ns); simulated time in lockstep.
    pub plant_time_ns: u64,
    /// CLOCK_MONOTONIC when the state was published (ns, see [`monotonic_ns`]).
    pub publish_time_ns: u64,
    /// Joints of the arm, 1..=[`MAX_JOINTS`] (count).
    pub joint_count: u32,
    /// Reserved: senders write 0, receivers ignore it (a layout that gives
    /// it a meaning bumps [`LAYOUT_VERSION`]).
    pub reserved: u32,
    /// Joint positions q1..qN (rad, m for a prismatic joint); 0.0 past `joint_count`.
    pub q_rad: [f64; MAX_JOINTS],
    /// Joint velocities q̇1..q̇N (rad/s, m/s); 0.0 past `joint_count`.
    pub qd_rad_s: [f64; MAX_JOINTS],
}

impl JointState {
    /// A state of an `N`-joint arm with this build's layout version, no
    /// status bits and `publish_time_ns == 0`. Stamp `publish_time_ns`
    /// (normally with [`monotonic_ns`]) right before publishing.
    pub const fn new<const N: usize>(
        sequence: u64,
        plant_time_ns: u64,
        q_rad: [f64; N],
        qd_rad_s: [f64; N],
    ) -> Self {
        Self {
            layout_version: LAYOUT_VERSION,
            status_flags: 0,
            sequence,
            plant_time_ns,
            publish_time_ns: 0,
            joint_count: N as u32,
            reserved: 0,
            q_rad: padded(q_rad),
            qd_rad_s: padded(qd_rad_s),
        }
    }

    /// The first `N` joint positions (rad); check the shape first.
    #[inline]
    pub const fn positions<const N: usize>(&self) -> [f64; N] {
        leading(&self.q_rad)
    }

    /// The first `N` joint velocities (rad/s); check the shape first.
    #[inline]
    pub const fn velocities<const N: usize>(&self) -> [f64; N] {
        leading(&self.qd_rad_s)
    }

    /// `Ok` when the message speaks this build's [`LAYOUT_VERSION`].
    #[inline]
    pub fn check_layout(&self) -> Result<(), LayoutMismatch> {
        Message::check_layout(self)
    }
}

impl Default for JointState {
    /// A SCARA (2-joint) state at rest at 0.
    fn default() -> Self {
        Self::new(0, 0, [0.0; JOINTS], [0.0; JOINTS])
    }
}

impl Message for JointState {
    const TYPE_NAME: &'static str = "pointwise_JointState_v2";
    #[inline]
    fn layout_version(&self) -> u32 {
        self.layout_version
    }
    #[inline]
    fn check_shape(&self, joints: Option<u32>) -> Result<(), ShapeMismatch> {
        check_joint_arrays(
            Self::TYPE_NAME,
            self.joint_count,
            joints,
            &[("q_rad", &self.q_rad), ("qd_rad_s", &self.qd_rad_s)],
        )
    }
}

/// Torque command published by the controller in answer to a [`JointState`].
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("pointwise_TorqueCommand_v2")]
pub struct TorqueCommand {
    /// Layout version of this message (unitless, must equal [`LAYOUT_VERSION`]).
    pub layout_version: u32,
    /// Controller mode bits (unitless bit set, see [`mode`]).
    pub mode_flags: u32,
    /// Controller publication counter, +1 per published command (count).
    pub sequence: u64,
    /// `sequence` of the [`JointState`] this command answers (count).
    pub state_sequence: u64,
    /// `publish_time_ns` of the answered [`JointState`], echoed (ns, CLOCK_MONOTONIC).
    pub state_publish_time_ns: u64,
    /// CLOCK_MONOTONIC when the command was published (ns, see [`monotonic_ns`]).
    pub publish_time_ns: u64,
    /// Joints of the arm, 1..=[`MAX_JOINTS`] (count).
    pub joint_count: u32,
    /// Reserved: senders write 0, receivers ignore it (a layout that gives
    /// it a meaning bumps [`LAYOUT_VERSION`]).
    pub reserved: u32,
    /// Joint torques τ1..τN (N·m, N for a prismatic joint); 0.0 past `joint_count`.
    pub tau_nm: [f64; MAX_JOINTS],
}

impl TorqueCommand {
    /// A command answering `state` with a torque of an `N`-joint arm that
    /// has passed the limit check: copies the state's `sequence` and
    /// `publish_time_ns`; `publish_time_ns` of the command is left 0 (stamp
    /// it right before publishing). The receiver bounds the torque again: a
    /// message on the wire is anybody's.
    pub fn new<const N: usize>(
        sequence: u64,
        mode_flags: u32,
        state: &JointState,
        tau: BoundedArmTorque<N>,
    ) -> Self {
        Self {
            layout_version: LAYOUT_VERSION,
            mode_flags,
            sequence,
            state_sequence: state.sequence,
            state_publish_time_ns: state.publish_time_ns,
            publish_time_ns: 0,
            joint_count: N as u32,
            reserved: 0,
            tau_nm: padded(tau.to_array()),
        }
    }

    /// [`new`](Self::new) for the SCARA's 2-joint [`BoundedTorque`].
    pub fn scara(sequence: u64, mode_flags: u32, state: &JointState, tau: BoundedTorque) -> Self {
        let mut c = Self::new(
            sequence,
            mode_flags,
            state,
            BoundedArmTorque::<JOINTS>::zero(),
        );
        c.tau_nm = padded(tau.to_array());
        c
    }

    /// The first `N` joint torques (N·m); check the shape first.
    #[inline]
    pub const fn torques<const N: usize>(&self) -> [f64; N] {
        leading(&self.tau_nm)
    }

    /// `Ok` when the message speaks this build's [`LAYOUT_VERSION`].
    #[inline]
    pub fn check_layout(&self) -> Result<(), LayoutMismatch> {
        Message::check_layout(self)
    }
}

impl Default for TorqueCommand {
    /// A SCARA (2-joint) zero-torque command answering nothing.
    fn default() -> Self {
        Self {
            layout_version: LAYOUT_VERSION,
            mode_flags: 0,
            sequence: 0,
            state_sequence: 0,
            state_publish_time_ns: 0,
            publish_time_ns: 0,
            joint_count: JOINTS as u32,
            reserved: 0,
            tau_nm: [0.0; MAX_JOINTS],
        }
    }
}

impl Message for TorqueCommand {
    const TYPE_NAME: &'static str = "pointwise_TorqueCommand_v2";
    #[inline]
    fn layout_version(&self) -> u32 {
        self.layout_version
    }
    #[inline]
    fn check_shape(&self, joints: Option<u32>) -> Result<(), ShapeMismatch> {
        check_joint_arrays(
            Self::TYPE_NAME,
            self.joint_count,
            joints,
            &[("tau_nm", &self.tau_nm)],
        )
    }
}

/// Controller telemetry, one message per control cycle.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("pointwise_Telemetry_v2")]
pub struct Telemetry {
    /// Layout version of this message (unitless, must equal [`LAYOUT_VERSION`]).
    pub layout_version: u32,
    /// Controller fault bits of this cycle (unitless bit set, see [`fault`]).
    pub fault_flags: u32,
    /// Telemetry counter, +1 per published message (count).
    pub sequence: u64,
    /// `sequence` of the [`JointState`] used in this cycle (count).
    pub state_sequence: u64,
    /// Control time t_k of this cycle (s).
    pub time_s: f64,
    /// Joints of the arm, 1..=[`MAX_JOINTS`] (count).
    pub joint_count: u32,
    /// Coordinates of the law's task, 1..=[`MAX_TASK_DIMENSION`] (count):
    /// 2 for the SCARA's planar tip, 3 for a tip position, 6 for a pose, N
    /// for a joint-space task.
    pub task_dimension: u32,
    /// Desired tip position x, y, z in the base frame (m); the planar SCARA has z = 0.
    pub desired_tip_m: [f64; 3],
    /// Actual tip position x, y, z from forward kinematics (m).
    pub actual_tip_m: [f64; 3],
    /// Tip position error desired − actual, x, y, z (m).
    pub error_m: [f64; 3],
    /// The law's task error x_d − x in its own task coordinates (SCARA: x,
    /// y in m; pose: 3 position in m, 3 rotation vector in rad; joint task:
    /// the joint errors); 0.0 past `task_dimension`.
    pub task_error: [f64; MAX_TASK_DIMENSION],
    /// Joint positions used in this cycle (rad); 0.0 past `joint_count`.
    pub q_rad: [f64; MAX_JOINTS],
    /// Joint velocities used in this cycle (rad/s); 0.0 past `joint_count`.
    pub qd_rad_s: [f64; MAX_JOINTS],
    /// Commanded joint torques (N·m); 0.0 past `joint_count`.
    pub tau_nm: [f64; MAX_JOINTS],
    /// The law's velocity gains per task coordinate (1/s; SCARA: kv1, kv2);
    /// 0.0 past `task_dimension`.
    pub kv_per_s: [f64; MAX_TASK_DIMENSION],
    /// The law's position gains per task coordinate (1/s²; SCARA: kp1,
    /// kp2); 0.0 past `task_dimension`.
    pub kp_per_s2: [f64; MAX_TASK_DIMENSION],
    /// QP solver iterations in this cycle (count).
    pub qp_iterations: u32,
    /// QP solver status code (unitless enum code, defined by the QP module).
    pub qp_status: u32,
    /// Bit mask of the joints whose torque sits on its bound (bit i: joint i).
    pub active_bounds: u32,
    /// Fallback law in use: 0 = QP solution used, otherwise fallback id (unitless).
    pub fallback: u32,
    /// Compute time of this cycle, wake-up to publish (ns).
    pub compute_ns: u64,
    /// Actual wake-up minus scheduled wake-up (ns, negative = early).
    pub wakeup_lateness_ns: i64,
    /// Cycles that overran their period since start (count).
    pub overruns: u64,
    /// Cycles that ran on a stale joint state since start (count).
    pub stale_states: u64,
    /// Control cycles since start (count).
    pub cycles: u64,
    /// CLOCK_MONOTONIC when the record was published (ns, see [`monotonic_ns`]).
    pub publish_time_ns: u64,
}

impl Telemetry {
    /// An all-zero telemetry record of the SCARA (2 joints, task dimension
    /// 2) with this build's layout version; set `joint_count` and
    /// `task_dimension` for another arm.
    pub const fn new(sequence: u64, state_sequence: u64, time_s: f64) -> Self {
        Self {
            layout_version: LAYOUT_VERSION,
            fault_flags: 0,
            sequence,
            state_sequence,
            time_s,
            joint_count: JOINTS as u32,
            task_dimension: SCARA_TASK_DIMENSION as u32,
            desired_tip_m: [0.0; 3],
            actual_tip_m: [0.0; 3],
            error_m: [0.0; 3],
            task_error: [0.0; MAX_TASK_DIMENSION],
            q_rad: [0.0; MAX_JOINTS],
            qd_rad_s: [0.0; MAX_JOINTS],
            tau_nm: [0.0; MAX_JOINTS],
            kv_per_s: [0.0; MAX_TASK_DIMENSION],
            kp_per_s2: [0.0; MAX_TASK_DIMENSION],
            qp_iterations: 0,
            qp_status: 0,
            active_bounds: 0,
            fallback: 0,
            compute_ns: 0,
            wakeup_lateness_ns: 0,
            overruns: 0,
            stale_states: 0,
            cycles: 0,
            publish_time_ns: 0,
        }
    }

    /// The first `N` joint positions (rad).
    #[inline]
    pub const fn positions<const N: usize>(&self) -> [f64; N] {
        leading(&self.q_rad)
    }

    /// The first `N` joint velocities (rad/s).
    #[inline]
    pub const fn velocities<const N: usize>(&self) -> [f64; N] {
        leading(&self.qd_rad_s)
    }

    /// The first `N` commanded joint torques (N·m).
    #[inline]
    pub const fn torques<const N: usize>(&self) -> [f64; N] {
        leading(&self.tau_nm)
    }

    /// The SCARA's gains kv1, kv2 (1/s), kp1, kp2 (1/s²), in the order of
    /// the SCARA trace's `gains` columns.
    #[inline]
    pub const fn scara_gains(&self) -> [f64; 4] {
        [
            self.kv_per_s[0],
            self.kv_per_s[1],
            self.kp_per_s2[0],
            self.kp_per_s2[1],
        ]
    }

    /// Sets the SCARA's gains from kv1, kv2 (1/s), kp1, kp2 (1/s²); the
    /// other entries become 0.0.
    #[inline]
    pub const fn set_scara_gains(&mut self, gains: [f64; 4]) {
        self.kv_per_s = padded([gains[0], gains[1]]);
        self.kp_per_s2 = padded([gains[2], gains[3]]);
    }

    /// Sets the planar SCARA's tip positions x, y (m) with z = 0 and its
    /// task error (the planar tip error x, y).
    #[inline]
    pub const fn set_planar_tip(
        &mut self,
        desired_m: [f64; 2],
        actual_m: [f64; 2],
        error_m: [f64; 2],
    ) {
        self.desired_tip_m = [desired_m[0], desired_m[1], 0.0];
        self.actual_tip_m = [actual_m[0], actual_m[1], 0.0];
        self.error_m = [error_m[0], error_m[1], 0.0];
        self.task_error = padded(error_m);
    }

    /// `Ok` when the message speaks this build's [`LAYOUT_VERSION`].
    #[inline]
    pub fn check_layout(&self) -> Result<(), LayoutMismatch> {
        Message::check_layout(self)
    }
}

impl Default for Telemetry {
    fn default() -> Self {
        Self::new(0, 0, 0.0)
    }
}

impl Message for Telemetry {
    const TYPE_NAME: &'static str = "pointwise_Telemetry_v2";
    #[inline]
    fn layout_version(&self) -> u32 {
        self.layout_version
    }
    #[inline]
    fn check_shape(&self, joints: Option<u32>) -> Result<(), ShapeMismatch> {
        check_joint_arrays(
            Self::TYPE_NAME,
            self.joint_count,
            joints,
            &[
                ("q_rad", &self.q_rad),
                ("qd_rad_s", &self.qd_rad_s),
                ("tau_nm", &self.tau_nm),
            ],
        )?;
        let m = self.task_dimension;
        if m as usize > MAX_TASK_DIMENSION {
            return Err(ShapeMismatch::TaskDimension { found: m });
        }
        check_unused(
            Self::TYPE_NAME,
            m as usize,
            &[
                ("task_error", &self.task_error),
                ("kv_per_s", &self.kv_per_s),
                ("kp_per_s2", &self.kp_per_s2),
            ],
        )
    }
}

// ---- layout pins ---------------------------------------------------------

const _: () = assert!(core::mem::size_of::<JointState>() == 168);
const _: () = assert!(core::mem::align_of::<JointState>() == 8);
const _: () = {
    use core::mem::offset_of;
    assert!(offset_of!(JointState, layout_version) == 0);
    assert!(offset_of!(JointState, status_flags) == 4);
    assert!(offset_of!(JointState, sequence) == 8);
    assert!(offset_of!(JointState, plant_time_ns) == 16);
    assert!(offset_of!(JointState, publish_time_ns) == 24);
    assert!(offset_of!(JointState, joint_count) == 32);
    assert!(offset_of!(JointState, reserved) == 36);
    assert!(offset_of!(JointState, q_rad) == 40);
    assert!(offset_of!(JointState, qd_rad_s) == 104);
};

const _: () = assert!(core::mem::size_of::<TorqueCommand>() == 112);
const _: () = assert!(core::mem::align_of::<TorqueCommand>() == 8);
const _: () = {
    use core::mem::offset_of;
    assert!(offset_of!(TorqueCommand, layout_version) == 0);
    assert!(offset_of!(TorqueCommand, mode_flags) == 4);
    assert!(offset_of!(TorqueCommand, sequence) == 8);
    assert!(offset_of!(TorqueCommand, state_sequence) == 16);
    assert!(offset_of!(TorqueCommand, state_publish_time_ns) == 24);
    assert!(offset_of!(TorqueCommand, publish_time_ns) == 32);
    assert!(offset_of!(TorqueCommand, joint_count) == 40);
    assert!(offset_of!(TorqueCommand, reserved) == 44);
    assert!(offset_of!(TorqueCommand, tau_nm) == 48);
};

const _: () = assert!(core::mem::size_of::<Telemetry>() == 560);
const _: () = assert!(core::mem::align_of::<Telemetry>() == 8);
const _: () = {
    use core::mem::offset_of;
    assert!(offset_of!(Telemetry, layout_version) == 0);
    assert!(offset_of!(Telemetry, fault_flags) == 4);
    assert!(offset_of!(Telemetry, sequence) == 8);
    assert!(offset_of!(Telemetry, state_sequence) == 16);
    assert!(offset_of!(Telemetry, time_s) == 24);
    assert!(offset_of!(Telemetry, joint_count) == 32);
    assert!(offset_of!(Telemetry, task_dimension) == 36);
    assert!(offset_of!(Telemetry, desired_tip_m) == 40);
    assert!(offset_of!(Telemetry, actual_tip_m) == 64);
    assert!(offset_of!(Telemetry, error_m) == 88);
    assert!(offset_of!(Telemetry, task_error) == 112);
    assert!(offset_of!(Telemetry, q_rad) == 176);
    assert!(offset_of!(Telemetry, qd_rad_s) == 240);
    assert!(offset_of!(Telemetry, tau_nm) == 304);
    assert!(offset_of!(Telemetry, kv_per_s) == 368);
    assert!(offset_of!(Telemetry, kp_per_s2) == 432);
    assert!(offset_of!(Telemetry, qp_iterations) == 496);
    assert!(offset_of!(Telemetry, qp_status) == 500);
    assert!(offset_of!(Telemetry, active_bounds) == 504);
    assert!(offset_of!(Telemetry, fallback) == 508);
    assert!(offset_of!(Telemetry, compute_ns) == 512);
    assert!(offset_of!(Telemetry, wakeup_lateness_ns) == 520);
    assert!(offset_of!(Telemetry, overruns) == 528);
    assert!(offset_of!(Telemetry, stale_states) == 536);
    assert!(offset_of!(Telemetry, cycles) == 544);
    assert!(offset_of!(Telemetry, publish_time_ns) == 552);
};
