//! `pointwise plot FILE.mcap`: Fig. 4–7 from a recording's telemetry (any
//! arm), with the torque bound, the law and the task from the run's
//! configuration (the `pointwise.run` metadata record's `config_toml`; an
//! arm's URDF where the recording says it was).

use super::{data, figures, PlotError, PlotReport};
use crate::config::AnyScenario;
use crate::recording::{self, RecordingError, RUN_METADATA};
use std::path::Path;

fn unreadable(path: &Path, e: RecordingError) -> PlotError {
    PlotError::Io {
        path: path.to_path_buf(),
        source: std::io::Error::new(std::io::ErrorKind::InvalidData, e.to_string()),
    }
}

/// Reads the recording first, then writes the run's figures into `out`.
pub fn plot(input: &Path, out: &Path) -> Result<PlotReport, PlotError> {
    let rows = recording::telemetry_trace(input).map_err(|e| unreadable(input, e))?;
    if rows.is_empty() {
        return Err(PlotError::NothingToPlot {
            dir: input.to_path_buf(),
        });
    }
    let info = recording::info(input).map_err(|e| unreadable(input, e))?;
    let base_dir = input.parent().unwrap_or(Path::new("."));
    let scenario = info
        .metadata
        .get(RUN_METADATA)
        .and_then(|m| m.get("config_toml"))
        .map(|toml| AnyScenario::parse(toml, base_dir));
    let mut notes = Vec::new();
    let run = match &scenario {
        Some(Ok(s)) => data::RunInfo {
            label: s.law_name().to_string(),
            torque_bound_nm: Some(s.torque_max_nm()),
            task: Some(s.task_name().to_string()),
        },
        Some(Err(why)) => {
            notes.push(format!(
                "the recording's run configuration does not load ({why}): Fig. 7 shows no torque bounds"
            ));
            data::RunInfo {
                label: "recording".into(),
                ..data::RunInfo::default()
            }
        }
        None => {
            notes.push(
                "the recording has no run configuration: Fig. 7 shows no torque bounds".into(),
            );
            data::RunInfo {
                label: "recording".into(),
                ..data::RunInfo::default()
            }
        }
    };
    let trace = data::Trace { rows };
    crate::output::create_dir(out)?;
    let mut report = PlotReport {
        notes,
        ..PlotReport::default()
    };
    figures::save_run(out, &trace, &run, &mut report)?;
    Ok(report)
}
