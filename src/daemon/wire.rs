//! The trace row and law diagnostics a telemetry record describes (how
//! `pointwise launch` sees a run); the row's conversion is
//! [`TraceRow::from`], the wire conversions themselves live in
//! [`pointwise_driver::wire`].

pub use pointwise_driver::wire::*;

use crate::ipc::Telemetry;
use crate::law::LawDiagnostics;
use crate::sim::TraceRow;

/// The trace row and diagnostics a telemetry record describes.
pub fn trace_row(t: &Telemetry) -> (TraceRow, LawDiagnostics) {
    let diagnostics = LawDiagnostics {
        gains: t.scara_gains(),
        qp_iterations: t.qp_iterations,
        qp_status: qp_status_from_code(t.qp_status),
        qp_active_rows: 0,
        torque_at_bound: t.active_bounds,
        fallback: fallback_from_code(t.fallback),
        jacobian_damping_m: 0.0,
    };
    (TraceRow::from(t), diagnostics)
}
