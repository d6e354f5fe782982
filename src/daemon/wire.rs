//! The trace row a telemetry record describes (the recorder's and the plots'
//! view of a run); the wire conversions themselves live in
//! [`pointwise_driver::wire`].

pub use pointwise_driver::wire::*;

use crate::ipc::Telemetry;
use crate::law::LawDiagnostics;
use crate::sim::TraceRow;

/// The trace row and diagnostics a telemetry record describes.
pub fn trace_row(t: &Telemetry) -> (TraceRow, LawDiagnostics) {
    let row = TraceRow {
        t: t.time_s,
        xd: t.desired_tip_m,
        x: t.actual_tip_m,
        e: t.error_m,
        q: t.q_rad,
        qd: t.qd_rad_s,
        tau: t.tau_nm,
        gains: t.gains,
        qp_iterations: t.qp_iterations,
    };
    let diagnostics = LawDiagnostics {
        gains: t.gains,
        qp_iterations: t.qp_iterations,
        qp_status: qp_status_from_code(t.qp_status),
        qp_active_rows: 0,
        torque_at_bound: t.active_bounds,
        fallback: fallback_from_code(t.fallback),
        jacobian_damping_m: 0.0,
    };
    (row, diagnostics)
}
