//! The paper's figures for any run, as PNG and SVG (plotters).
//!
//! [`plot_dir`] takes a run directory (`trace.csv` + `summary.json`, as
//! `pointwise sim --out` or `pointwise launch --out` write them) or a paper
//! directory (`paper.json` of `pointwise paper --out`) or a benchmark directory
//! (`histogram_loop_rtt.csv` of `pointwise bench latency --out`) and writes into the
//! output directory, each as `.png` and `.svg`:
//!
//! | file                    | from          | shows (after Hyun et al. 1988)                  |
//! |-------------------------|---------------|-------------------------------------------------|
//! | `fig4_tip_path`         | `trace.csv`   | desired vs actual tip path, mm (Fig. 4)         |
//! | `fig5_gains`            | `trace.csv`   | the gains kv (1/s) and kp (1/s²) per task axis over time (Fig. 5) |
//! | `fig6_xy_errors`        | `trace.csv`   | x and y (and z) tip errors over time, mm (Fig. 6) |
//! | `fig7_torques`          | `trace.csv`   | every joint's torque against its bound, N·m (Fig. 7)|
//! | `fig8_model_error`      | `paper.json`  | max and mean path error against model scale, every law (Fig. 8) |
//! | `latency_histogram`     | latency file  | loop round trip histogram, µs                   |
//!
//! Any arm's run or recording is drawn (its trace read into the arm trace's
//! row shape, [`data::Trace`]): Fig. 7 has a panel per joint (two columns
//! beyond two joints), and a tip path outside the base's x-y plane is drawn
//! in the plane that fits it ([`data::TipPlane`]), its axes named in base
//! coordinates. The SCARA's figures are those of the paper, unchanged.
//!
//! The latency figure needs a histogram CSV (`bucket_ns,count`:
//! `histogram_loop_rtt.csv` as `pointwise bench latency --out` writes it, or
//! `latency_histogram.csv`) or a `latency.json` with a `loop_rtt_ns` array of
//! samples in the input directory, or a file named explicitly; without one it
//! is skipped with a note.
//!
//! Text is drawn with DejaVu Sans embedded from the `dejavu` crate, so no
//! system font library or font file is needed.

pub mod data;
mod figures;
mod from_recording;
mod svg_text;

use std::fmt;
use std::path::{Path, PathBuf};

/// A plotting failure.
#[derive(Debug)]
pub enum PlotError {
    /// The input directory does not exist.
    NoInput {
        /// The path given.
        path: PathBuf,
    },
    /// The input directory holds neither a run nor a paper report.
    NothingToPlot {
        /// The directory.
        dir: PathBuf,
    },
    /// A file could not be read or written.
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A CSV file is malformed.
    Csv {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A JSON file is malformed or lacks a field.
    Json {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// An output file could not be written (nothing partial is left under
    /// its name; a full disk says so).
    Write(crate::output::WriteError),
    /// Drawing or encoding a figure failed.
    Draw {
        /// The figure's file stem.
        figure: String,
        /// What failed.
        message: String,
    },
}

impl fmt::Display for PlotError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NoInput { path } => write!(f, "{}: no such directory", path.display()),
            Self::NothingToPlot { dir } => write!(
                f,
                "{}: nothing to plot (expected trace.csv from `pointwise sim/launch --out`, paper.json from `pointwise paper --out` or histogram_loop_rtt.csv from `pointwise bench latency --out`)",
                dir.display()
            ),
            Self::Io { path, source } => write!(f, "{}: {source}", path.display()),
            Self::Csv {
                path,
                line,
                message,
            } => write!(f, "{} line {line}: {message}", path.display()),
            Self::Json { path, message } => write!(f, "{}: {message}", path.display()),
            Self::Write(e) => write!(f, "{e}"),
            Self::Draw { figure, message } => write!(f, "cannot draw {figure}: {message}"),
        }
    }
}

impl std::error::Error for PlotError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io { source, .. } => Some(source),
            Self::Write(e) => Some(e),
            _ => None,
        }
    }
}

impl From<crate::output::WriteError> for PlotError {
    fn from(e: crate::output::WriteError) -> Self {
        Self::Write(e)
    }
}

/// What [`plot_dir`] did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlotReport {
    /// Files written, in order.
    pub written: Vec<PathBuf>,
    /// Figures skipped, and why (one line each).
    pub notes: Vec<String>,
}

/// Figure size (pixels) of the PNGs and the SVG viewport.
pub const SIZE_PX: (u32, u32) = (1100, 750);
/// Size of the model-error figure: two panels and a legend (pixels).
pub const WIDE_PX: (u32, u32) = (1500, 750);
/// Size of the square tip-path figure (pixels).
pub const SQUARE_PX: (u32, u32) = (900, 860);

/// The figures of an arm comparison (`pointwise compare`) into `out`
/// (created), each as PNG and SVG: `tip_errors` (the tip error of each run
/// in `lines` over time `t_s`, under `title`) and `model_error` (the sweep,
/// drawn as Fig. 8).
pub fn plot_arm_comparison(
    out: &Path,
    title: &str,
    t_s: &[f64],
    lines: &[(String, Vec<f64>)],
    sweep: &[data::SweepLine],
) -> Result<PlotReport, PlotError> {
    crate::output::create_dir(out)?;
    let mut report = PlotReport::default();
    let fig = figures::Figure::TipErrors(title, t_s, lines);
    figures::save(out, "tip_errors", SIZE_PX, &fig, &mut report)?;
    let fig = figures::Figure::ModelError(sweep);
    figures::save(out, "model_error", WIDE_PX, &fig, &mut report)?;
    Ok(report)
}

/// Plots everything `input` (a run or paper directory, or a recording
/// `FILE.mcap`: Fig. 4–7 from its telemetry) holds into `out`
/// (created). `latency` names a latency file explicitly; otherwise one is
/// looked for in `input` (see [`data::find_latency`]).
pub fn plot_dir(input: &Path, out: &Path, latency: Option<&Path>) -> Result<PlotReport, PlotError> {
    if input.is_file() && input.extension().is_some_and(|e| e == "mcap") {
        return from_recording::plot(input, out);
    }
    if !input.is_dir() {
        return Err(PlotError::NoInput {
            path: input.to_path_buf(),
        });
    }
    let trace_path = input.join("trace.csv");
    let paper_path = input.join("paper.json");
    let (has_run, has_paper) = (trace_path.is_file(), paper_path.is_file());
    let latency_path = latency
        .map(Path::to_path_buf)
        .or_else(|| data::find_latency(input));
    if !has_run && !has_paper && latency_path.is_none() {
        return Err(PlotError::NothingToPlot {
            dir: input.to_path_buf(),
        });
    }
    // Read everything before writing anything: bad input writes no figure.
    let run = if has_run {
        let trace = data::read_trace(&trace_path)?;
        let summary_path = input.join("summary.json");
        let info = if summary_path.is_file() {
            data::read_summary(&summary_path)?
        } else {
            data::RunInfo {
                label: "run".into(),
                ..data::RunInfo::default()
            }
        };
        Some((trace, info))
    } else {
        None
    };
    let sweep = if has_paper {
        Some(data::read_sweep(&paper_path)?)
    } else {
        None
    };
    let hist = latency_path
        .as_deref()
        .map(data::read_latency)
        .transpose()?;

    crate::output::create_dir(out)?;
    let mut report = PlotReport::default();
    if let Some((trace, info)) = &run {
        if info.torque_bound_nm.is_none() {
            report
                .notes
                .push("no summary.json beside trace.csv: Fig. 7 shows no torque bounds".into());
        }
        figures::save_run(out, trace, info, &mut report)?;
    }
    if let Some(lines) = &sweep {
        let fig = figures::Figure::ModelError(lines);
        figures::save(out, "fig8_model_error", WIDE_PX, &fig, &mut report)?;
    }
    match &hist {
        Some(h) => {
            let fig = figures::Figure::Latency(h);
            figures::save(out, "latency_histogram", SIZE_PX, &fig, &mut report)?;
        }
        None => report.notes.push(format!(
            "loop-latency histogram skipped: no latency.json, histogram_loop_rtt.csv, samples_loop_rtt.csv or latency_histogram.csv in {} (pass --latency FILE)",
            input.display()
        )),
    }
    Ok(report)
}
