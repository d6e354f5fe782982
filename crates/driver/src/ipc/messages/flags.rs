//! Bit flags and codes of the messages' fields.

/// Bit flags of [`JointState::status_flags`] (set by the plant).
pub mod status {
    /// The plant's command watchdog fired: no fresh torque command arrived in
    /// time, so the plant applies its safe fallback torque (zero / braking).
    pub const FAULT_WATCHDOG: u32 = 1 << 0;
    /// A (simulated) joint sensor is faulty; `q_rad`/`qd_rad_s` are unreliable.
    pub const FAULT_SENSOR: u32 = 1 << 1;
    /// The last applied torque command exceeded the actuator limits and was
    /// clipped by the plant.
    pub const SATURATED_COMMAND: u32 = 1 << 2;
    /// The plant runs in lockstep with the controller: `plant_time_ns` is
    /// simulated time that only advances once a command answering the previous
    /// state arrived.
    pub const LOCKSTEP: u32 = 1 << 3;
    /// The torque command applied during the last step was older than the
    /// previous state (the controller did not answer the latest state).
    pub const STALE_COMMAND: u32 = 1 << 4;
    /// A joint reached its mechanical limit during the last step.
    pub const JOINT_LIMIT: u32 = 1 << 5;
    /// The driver holds the arm with its safe action whatever it is
    /// commanded: inactive, or stopped by an operator through its control
    /// service (latched until activated).
    pub const HELD: u32 = 1 << 6;
    /// The arm's own brakes hold it: the driver engaged them for its safe
    /// action (watchdog or lifecycle) and writes zero torque meanwhile.
    pub const BRAKED: u32 = 1 << 7;
    /// All bits that denote a fault (as opposed to informational bits).
    pub const FAULT_MASK: u32 = FAULT_WATCHDOG | FAULT_SENSOR;
}

/// Bit flags of [`TorqueCommand::mode_flags`] (set by the controller).
pub mod mode {
    /// Normal closed-loop bounded-torque control.
    pub const ACTIVE: u32 = 1 << 0;
    /// The controller is bringing the arm to rest (damping-only command);
    /// the plant should keep applying the command.
    pub const SAFE_STOP: u32 = 1 << 1;
    /// The controller refused the state this command answers (or has had no
    /// fresh state for the state timeout); `tau_nm` is its safe action (zero
    /// torque or the damping brake, inside the bound): apply it. Always with
    /// [`SAFE_STOP`].
    pub const FAULT: u32 = 1 << 2;
    /// At least one torque component sits on its bound.
    pub const SATURATED: u32 = 1 << 3;
    /// The QP did not produce a usable solution; a fallback law computed `tau_nm`.
    pub const FALLBACK: u32 = 1 << 4;
    /// The controller is inactive (lifecycle): `tau_nm` is its safe action,
    /// held until it is activated. Always with [`SAFE_STOP`].
    pub const INACTIVE: u32 = 1 << 5;
    /// An operator stopped the controller (`pointwise stop`): `tau_nm` is its
    /// safe action, latched until it is activated. Always with [`SAFE_STOP`].
    pub const OPERATOR_STOP: u32 = 1 << 6;
}

/// Bit flags of [`Telemetry::fault_flags`] (set by the controller).
pub mod fault {
    /// The state answered was stale (older than the state timeout) or stamped
    /// further in the future than that.
    pub const STALE_STATE: u32 = 1 << 0;
    /// A cycle since the previous telemetry record ended past its deadline
    /// (realtime).
    pub const OVERRUN: u32 = 1 << 1;
    /// The law's QP gave no usable solution and a fallback computed the
    /// torque (as `TorqueCommand` mode `FALLBACK`).
    pub const QP_FAILED: u32 = 1 << 2;
    /// The plant reported a fault in `JointState::status_flags`.
    pub const PLANT_FAULT: u32 = 1 << 3;
    /// No fresh joint state arrived for the state timeout.
    pub const NO_STATE: u32 = 1 << 4;
    /// The controller commanded its safe action this cycle.
    pub const SAFE_STOP: u32 = 1 << 5;
    /// The state was non-finite, outside the joint position/velocity limits,
    /// or flagged `FAULT_SENSOR` by the driver.
    pub const BAD_STATE: u32 = 1 << 6;
    /// The state's sequence went backwards or jumped too far ahead.
    pub const OUT_OF_SEQUENCE: u32 = 1 << 7;
    /// A fault is latched until restart (`recovery = "explicit-reset"`).
    pub const LATCHED: u32 = 1 << 8;
    /// The controller is inactive (lifecycle) and commands its safe action.
    pub const INACTIVE: u32 = 1 << 9;
    /// An operator stopped the controller; the safe action is latched until
    /// it is activated.
    pub const OPERATOR_STOP: u32 = 1 << 10;
    /// The first cycle after a change through the control service: new
    /// parameters, another law, or a lifecycle transition.
    pub const RECONFIGURED: u32 = 1 << 11;
    /// The run has lost its path: the path error stayed above
    /// `tracking.lost_error_m` for `tracking.lost_after_s`; set from that
    /// cycle on (the controller keeps commanding the law's torque).
    pub const TRACKING_LOST: u32 = 1 << 12;

    /// Every fault bit with its name, in bit order (for status lines and logs).
    pub const NAMES: [(u32, &str); 13] = [
        (STALE_STATE, "STALE_STATE"),
        (OVERRUN, "OVERRUN"),
        (QP_FAILED, "QP_FAILED"),
        (PLANT_FAULT, "PLANT_FAULT"),
        (NO_STATE, "NO_STATE"),
        (SAFE_STOP, "SAFE_STOP"),
        (BAD_STATE, "BAD_STATE"),
        (OUT_OF_SEQUENCE, "OUT_OF_SEQUENCE"),
        (LATCHED, "LATCHED"),
        (INACTIVE, "INACTIVE"),
        (OPERATOR_STOP, "OPERATOR_STOP"),
        (RECONFIGURED, "RECONFIGURED"),
        (TRACKING_LOST, "TRACKING_LOST"),
    ];
}

/// Codes of [`ControlRequest::kind`].
pub mod request {
    /// The controller's status; changes nothing.
    pub const STATUS: u32 = 1;
    /// Hand the arm to the law (also leaves a stop and opens a latched fault).
    pub const ACTIVATE: u32 = 2;
    /// Hold the arm with the safe action until `ACTIVATE`.
    pub const DEACTIVATE: u32 = 3;
    /// The safe action now, latched until `ACTIVATE`.
    pub const STOP: u32 = 4;
    /// The value of the parameter `key` (TOML value in `text`).
    pub const PARAM_GET: u32 = 5;
    /// Set the parameter `key` to the TOML value `value`.
    pub const PARAM_SET: u32 = 6;
    /// The whole live configuration as TOML (in `text`).
    pub const PARAM_DUMP: u32 = 7;
    /// Switch the law to the kind named in `value` (bumpless, between two cycles).
    pub const SWITCH: u32 = 8;
}

/// Codes of [`ControlResponse::outcome`].
pub mod outcome {
    /// Done (or, for a status or a get, answered).
    pub const DONE: u32 = 0;
    /// Refused; `text` says why and nothing changed.
    pub const REFUSED: u32 = 1;
    /// The request's `layout_version` is not this server's: nothing was
    /// done, and the response's `layout_version` is the version the server
    /// speaks (`text` says both). `layout_version` and `outcome` keep their
    /// offsets (0 and 4) in every layout version.
    pub const UNSUPPORTED_LAYOUT: u32 = 2;
}

/// Codes of [`ControlResponse::lifecycle`].
pub mod lifecycle {
    /// The law commands the arm.
    pub const ACTIVE: u32 = 0;
    /// The safe action holds the arm until activated.
    pub const INACTIVE: u32 = 1;
    /// Stopped by an operator, latched until activated.
    pub const STOPPED: u32 = 2;
}
