//! `pointwise plot FILE.mcap`: Fig. 4–7 from a recording's telemetry, with
//! the torque bound and the law from the run's configuration (the
//! `pointwise.run` metadata record's `config_toml`).

use super::{data, figures, PlotError, PlotReport, SIZE_PX, SQUARE_PX};
use crate::config::Config;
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
    let config = info
        .metadata
        .get(RUN_METADATA)
        .and_then(|m| m.get("config_toml"))
        .and_then(|toml| Config::parse(toml).ok());
    let run = data::RunInfo {
        label: config
            .as_ref()
            .map_or_else(|| "recording".into(), |c| c.law.kind.name().to_string()),
        torque_bound_nm: config.as_ref().map(|c| c.limits.torque_max_nm),
    };
    let trace = data::Trace { rows };
    crate::output::create_dir(out)?;
    let mut report = PlotReport::default();
    if run.torque_bound_nm.is_none() {
        report
            .notes
            .push("the recording has no run configuration: Fig. 7 shows no torque bounds".into());
    }
    use figures::Figure::*;
    for (stem, size, fig) in [
        ("fig4_tip_path", SQUARE_PX, TipPath(&trace, &run)),
        ("fig5_gains", SIZE_PX, Gains(&trace, &run)),
        ("fig6_xy_errors", SIZE_PX, XyErrors(&trace, &run)),
        ("fig7_torques", SIZE_PX, Torques(&trace, &run)),
    ] {
        figures::save(out, stem, size, &fig, &mut report)?;
    }
    Ok(report)
}
