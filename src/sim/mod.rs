//! The offline simulator: controller and plant in one process, in lockstep.
//! The controller runs at the control rate with zero-order hold; the plant
//! integrates RK4 at its finer step. Also the trace and summary formats that
//! every run (offline or over IPC) writes.

pub mod arm;
mod record;
mod trace;
pub mod verdict;

pub use record::{laws_text, CycleOutcome, LawSpan, RunRecord, Summary, SummaryBuilder};
pub use trace::{
    io_error as csv_io_error, read_trace_csv, write_trace_csv, TraceCsvError, TraceCsvProblem,
    TraceRow, TRACE_HEADER,
};

pub use arm::{run_arm_offline, ArmRunRecord, ArmSummary, ArmSummaryBuilder, ArmTraceRow};
pub use verdict::NonFinite;

use crate::config::Scenario;

/// Runs the scenario's N control steps and samples k = 0..=N.
///
/// At each k the controller sees the plant's measured state at t_k; for k < N
/// the plant then integrates one period under that torque.
pub fn run_offline(scenario: &Scenario) -> RunRecord {
    let mut controller = scenario.make_controller();
    let mut plant = scenario.make_plant();
    let mut builder = SummaryBuilder::new(scenario);
    let mut rows = Vec::with_capacity(scenario.steps as usize + 1);
    for k in 0..=scenario.steps {
        let measured = plant.measure();
        let step = controller.step(scenario.time_of_step(k), &measured);
        let row = TraceRow::new(&step, &measured);
        builder.add(&row, &CycleOutcome::from(&step));
        rows.push(row);
        if k < scenario.steps {
            plant.step(&step.tau);
        }
    }
    builder.set_identified_masses_kg(controller.identification().map(|id| id.masses_kg()));
    RunRecord {
        summary: builder.finish(),
        rows,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    #[test]
    fn a_run_whose_state_goes_non_finite_says_where_and_has_unknown_error_figures() {
        use verdict::{NonFiniteCause, NonFiniteReaction};
        let scenario = Scenario::new(Config::default()).unwrap();
        let full = run_offline(&scenario);
        let mut builder = SummaryBuilder::new(&scenario);
        for (k, row) in full.rows.iter().enumerate() {
            let mut row = *row;
            // From step 10 on the measured q2 is NaN, and so is the tip; the
            // controller daemon answers such a state with its safe action.
            if k >= 10 {
                row.q[1] = f64::NAN;
                row.e = [f64::NAN; 2];
            }
            builder.add_answer(&row, &CycleOutcome::default(), k >= 10);
        }
        let s = builder.finish();
        assert_eq!(
            s.non_finite,
            Some(NonFinite {
                step: 10,
                time_s: full.rows[10].t,
                cause: NonFiniteCause::State,
                reaction: NonFiniteReaction::SafeAction,
            })
        );
        assert!(s.max_path_error_mm.is_nan() && s.mean_path_error_mm.is_nan());
        let json = serde_json::to_value(&s).unwrap();
        assert!(json["max_path_error_mm"].is_null(), "{json}");
        assert!(json["max_path_error_second_half_mm"].is_null(), "{json}");
        assert_eq!(json["non_finite"]["cause"], "state");
        assert_eq!(full.summary.non_finite, None);
    }

    #[test]
    fn a_run_cut_before_its_second_half_has_no_second_half_figure() {
        let scenario = Scenario::new(Config::default()).unwrap();
        let full = run_offline(&scenario);
        assert_eq!(full.summary.samples, scenario.steps + 1);
        let second = full
            .summary
            .max_path_error_second_half_mm
            .expect("a complete run has a second half");
        assert!(second > 0.0 && second <= full.summary.max_path_error_mm);

        let kept = full.rows.len() * 2 / 5;
        let mut cut = SummaryBuilder::new(&scenario);
        for row in &full.rows[..kept] {
            cut.add(row, &CycleOutcome::default());
        }
        let s = cut.finish();
        assert_eq!(s.samples, kept as u64);
        assert_eq!(s.max_path_error_second_half_mm, None);
        assert_eq!(
            s.final_path_error_mm,
            full.rows[kept - 1].path_error_m() * 1e3
        );
    }
}
