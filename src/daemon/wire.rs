//! The trace row and cycle outcome a telemetry record describes (how
//! `pointwise launch` sees a run); the row's conversion is
//! [`TraceRow::from`], the wire conversions themselves live in
//! [`pointwise_driver::wire`].

pub use pointwise_driver::wire::*;

use crate::ipc::Telemetry;
use crate::sim::{CycleOutcome, TraceRow};

/// The trace row and diagnostics a telemetry record describes.
pub fn trace_row(t: &Telemetry) -> (TraceRow, CycleOutcome) {
    let outcome = CycleOutcome {
        torque_at_bound: t.active_bounds,
        qp_status: qp_status_from_code(t.qp_status),
        fallback: fallback_from_code(t.fallback),
    };
    (TraceRow::from(t), outcome)
}
