//! `pointwise sim`: one offline run (a SCARA scenario or an arm scenario).

use super::{check_tracking, summary_line, CliResult, SimArgs};

/// Runs the scenario in-process and reports it.
pub fn run(args: &SimArgs) -> CliResult {
    if let Some(arm) = args.scenario.arm_scenario() {
        return run_arm(&arm?, args);
    }
    let scenario = args.scenario.scenario()?;
    let record = pointwise::sim::run_offline(&scenario);
    // The error names the file and says when the disk is full; the summary
    // is printed either way, then the error.
    let written = args.out.as_ref().map_or(Ok(()), |dir| record.write_to(dir));
    outln!("{}", summary_line(&record.summary))?;
    written?;
    check_tracking(&record.summary, &scenario)
}

/// The arm scenario's offline run: DIR/trace.csv (the arm trace) and
/// DIR/summary.json.
fn run_arm(scenario: &pointwise::config::ArmScenario, args: &SimArgs) -> CliResult {
    let record = pointwise::sim::run_arm_offline(scenario)
        .map_err(pointwise::config::ConfigError::Invalid)?;
    let written = args.out.as_ref().map_or(Ok(()), |dir| record.write_to(dir));
    outln!("{}", arm_summary_line(&record.summary))?;
    written?;
    let s = &record.summary;
    if s.torques_outside_bound > 0 {
        return Err(format!(
            "{} of {} torques outside the bound",
            s.torques_outside_bound, s.torques_checked
        )
        .into());
    }
    super::run_verdict(
        s.non_finite.as_ref(),
        s.tracking_lost_warning(&scenario.config.tracking),
    )
}

/// One line describing an arm run.
pub fn arm_summary_line(s: &pointwise::sim::ArmSummary) -> String {
    format!(
        "{} ({} joints, {}), {} x{}: {}{}; \
         peak |tau|/tau_max {:.3}, saturated {:.1}% of steps, {} torques checked, {} outside the bound{}",
        s.robot,
        s.joints,
        s.task,
        s.law,
        s.mass_scale,
        s.tip_error_text(),
        match s.non_finite {
            None => format!(", second half max {:.3} mm", s.max_tip_error_second_half_mm),
            Some(_) => String::new(),
        },
        s.max_torque_ratio,
        s.saturated_fraction * 100.0,
        s.torques_checked,
        s.torques_outside_bound,
        match &s.identified_payload {
            Some(p) => format!(
                ", identified payload {:.4} kg at ({:.4}, {:.4}, {:.4}) m",
                p.mass_kg, p.com_m[0], p.com_m[1], p.com_m[2]
            ),
            None => String::new(),
        }
    )
}
