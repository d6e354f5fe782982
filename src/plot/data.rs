//! Reading what the plots show: `trace.csv` + `summary.json` of a run,
//! `paper.json` of the paper experiment, and loop-latency data of the benchmark.

use super::PlotError;
use crate::sim::{read_trace_csv, TraceRow};
use std::path::Path;

/// A run's trace as the figures see it: the rows of `trace.csv`, read with
/// the trace's own reader ([`crate::sim::read_trace_csv`]), so the plots know
/// no column of their own.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trace {
    /// One row per control step.
    pub rows: Vec<TraceRow>,
}

impl Trace {
    /// One value of every row, in time order, e.g. `trace.column(|r| r.x[0])`.
    pub fn column(&self, value: impl Fn(&TraceRow) -> f64) -> Vec<f64> {
        self.rows.iter().map(value).collect()
    }
}

/// Reads a whole text file, naming it in the error.
fn read_text(path: &Path) -> Result<String, PlotError> {
    std::fs::read_to_string(path).map_err(|source| PlotError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Reads `trace.csv` (header [`crate::sim::TRACE_HEADER`]; columns are found by
/// name, extra columns are ignored); a trace without rows is refused.
pub fn read_trace(path: &Path) -> Result<Trace, PlotError> {
    let text = read_text(path)?;
    let csv = |line: usize, message: String| PlotError::Csv {
        path: path.to_path_buf(),
        line,
        message,
    };
    let rows = read_trace_csv(&text).map_err(|e| csv(e.line, e.problem.to_string()))?;
    if rows.is_empty() {
        return Err(csv(2, "no data rows".into()));
    }
    Ok(Trace { rows })
}

/// What the figures take from `summary.json`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RunInfo {
    /// A label for titles, e.g. `pd-optimal` or `rmac kv=12 kp=36`.
    pub label: String,
    /// Torque bound per joint (N·m), when known.
    pub torque_bound_nm: Option<[f64; 2]>,
}

fn read_json(path: &Path) -> Result<serde_json::Value, PlotError> {
    let text = read_text(path)?;
    serde_json::from_str(&text).map_err(|e| PlotError::Json {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// Reads the label and torque bound from `summary.json`.
pub fn read_summary(path: &Path) -> Result<RunInfo, PlotError> {
    let v = read_json(path)?;
    let law = v["law"].as_str().unwrap_or("run").to_string();
    let gains = match (v["kv"][0].as_f64(), v["kp"][0].as_f64()) {
        (Some(kv), Some(kp)) => format!(" kv={kv} kp={kp}"),
        _ => String::new(),
    };
    let scale = match v["model_scale"].as_f64() {
        Some(s) if s != 1.0 => format!(", model x{s}"),
        _ => String::new(),
    };
    let bound = match (
        v["torque_bound_nm"][0].as_f64(),
        v["torque_bound_nm"][1].as_f64(),
    ) {
        (Some(a), Some(b)) => Some([a, b]),
        _ => None,
    };
    Ok(RunInfo {
        label: format!("{law}{gains}{scale}"),
        torque_bound_nm: bound,
    })
}

/// One line of Fig. 8: a run label and its (model scale, max error mm,
/// mean error mm) points.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepLine {
    /// Run label, e.g. `rmac kv=54 kp=300`.
    pub label: String,
    /// (factor on every mass, max path error (mm), mean path error (mm)),
    /// sorted by factor.
    pub points: Vec<(f64, f64, f64)>,
}

/// Reads the model-error sweep (group `model-error`) from `paper.json`.
pub fn read_sweep(path: &Path) -> Result<Vec<SweepLine>, PlotError> {
    let v = read_json(path)?;
    let bad = |message: &str| PlotError::Json {
        path: path.to_path_buf(),
        message: message.to_string(),
    };
    let runs = v["runs"]
        .as_array()
        .ok_or_else(|| bad("no \"runs\" array"))?;
    let mut lines: Vec<SweepLine> = Vec::new();
    for r in runs {
        if r["spec"]["group"].as_str() != Some("model-error") {
            continue;
        }
        let label = r["spec"]["label"]
            .as_str()
            .ok_or_else(|| bad("a run without spec.label"))?;
        let scale = r["spec"]["model_scale"]
            .as_f64()
            .ok_or_else(|| bad("a run without spec.model_scale"))?;
        let max = r["summary"]["max_path_error_mm"]
            .as_f64()
            .ok_or_else(|| bad("a run without summary.max_path_error_mm"))?;
        let mean = r["summary"]["mean_path_error_mm"]
            .as_f64()
            .ok_or_else(|| bad("a run without summary.mean_path_error_mm"))?;
        match lines.iter_mut().find(|l| l.label == label) {
            Some(l) => l.points.push((scale, max, mean)),
            None => lines.push(SweepLine {
                label: label.to_string(),
                points: vec![(scale, max, mean)],
            }),
        }
    }
    if lines.is_empty() {
        return Err(bad("no runs of group \"model-error\""));
    }
    for l in &mut lines {
        l.points.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    Ok(lines)
}

/// Loop latency as a histogram: (bucket lower edge (ns), count), ascending,
/// plus the bucket width (ns).
#[derive(Debug, Clone, PartialEq)]
pub struct Histogram {
    /// (lower edge (ns), count).
    pub buckets: Vec<(f64, u64)>,
    /// Bucket width (ns).
    pub width_ns: f64,
    /// Where the data came from (file name), for the title.
    pub source: String,
    /// The last bucket also holds every sample above the 99.9th percentile.
    pub tail_clipped: bool,
}

/// Buckets of a histogram built from raw samples.
const SAMPLE_BUCKETS: usize = 60;

fn from_samples(samples: &[f64], source: String) -> Option<Histogram> {
    let finite: Vec<f64> = samples.iter().copied().filter(|s| s.is_finite()).collect();
    if finite.is_empty() {
        return None;
    }
    // Clip the long tail at the 99.9th percentile so the body stays visible;
    // the last bucket collects everything above.
    let mut sorted = finite.clone();
    sorted.sort_by(f64::total_cmp);
    let lo = sorted[0];
    let hi = sorted[((sorted.len() - 1) as f64 * 0.999) as usize].max(lo + 1.0);
    let width = (hi - lo) / SAMPLE_BUCKETS as f64;
    let mut counts = vec![0u64; SAMPLE_BUCKETS];
    for s in finite {
        let b = (((s - lo) / width) as usize).min(SAMPLE_BUCKETS - 1);
        counts[b] += 1;
    }
    Some(Histogram {
        buckets: counts
            .into_iter()
            .enumerate()
            .map(|(i, c)| (lo + i as f64 * width, c))
            .collect(),
        width_ns: width,
        source,
        tail_clipped: true,
    })
}

/// Reads loop latency from `path`: either JSON with a `loop_rtt_ns` array of
/// samples (ns) (also accepted: `loop_rtt_ns.samples`), or CSV with the header
/// `bucket_ns,count` (lower bucket edge in ns, equal widths).
pub fn read_latency(path: &Path) -> Result<Histogram, PlotError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    if path.extension().is_some_and(|e| e == "json") {
        let v = read_json(path)?;
        let arr = v["loop_rtt_ns"]
            .as_array()
            .or_else(|| v["loop_rtt_ns"]["samples"].as_array());
        let samples: Vec<f64> = arr
            .ok_or_else(|| PlotError::Json {
                path: path.to_path_buf(),
                message: "no \"loop_rtt_ns\" array of samples".into(),
            })?
            .iter()
            .filter_map(serde_json::Value::as_f64)
            .collect();
        return from_samples(&samples, name).ok_or_else(|| PlotError::Json {
            path: path.to_path_buf(),
            message: "\"loop_rtt_ns\" holds no numbers".into(),
        });
    }
    let text = read_text(path)?;
    let csv = |line: usize, message: String| PlotError::Csv {
        path: path.to_path_buf(),
        line,
        message,
    };
    let mut lines = text.lines().enumerate();
    let header = lines.next().map(|(_, h)| h.trim()).unwrap_or("");
    if header.replace(' ', "") != "bucket_ns,count" {
        return Err(csv(
            1,
            format!("expected header \"bucket_ns,count\", found {header:?}"),
        ));
    }
    let mut buckets = Vec::new();
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let (b, c) = line
            .split_once(',')
            .ok_or_else(|| csv(i + 1, format!("expected two fields: {line:?}")))?;
        let b: f64 = b
            .trim()
            .parse()
            .map_err(|_| csv(i + 1, format!("bucket_ns: not a number: {:?}", b.trim())))?;
        let c: u64 = c
            .trim()
            .parse()
            .map_err(|_| csv(i + 1, format!("count: not a whole number: {:?}", c.trim())))?;
        buckets.push((b, c));
    }
    if buckets.is_empty() {
        return Err(csv(2, "no data rows".into()));
    }
    buckets.sort_by(|a, b| a.0.total_cmp(&b.0));
    let tail_clipped = fold_tail(&mut buckets);
    let width_ns = buckets
        .windows(2)
        .map(|w| w[1].0 - w[0].0)
        .filter(|w| *w > 0.0)
        .fold(f64::INFINITY, f64::min);
    let width_ns = if width_ns.is_finite() {
        width_ns
    } else {
        1000.0
    };
    Ok(Histogram {
        buckets,
        width_ns,
        source: name,
        tail_clipped,
    })
}

/// Folds the buckets above the one that reaches 99.9 % of the count into
/// it, so a sparse tail (e.g. one sample at 2 ms) does not squash the body.
/// Returns whether anything was folded.
fn fold_tail(buckets: &mut Vec<(f64, u64)>) -> bool {
    let total: u64 = buckets.iter().map(|b| b.1).sum();
    let mut seen = 0u64;
    let Some(keep) = buckets.iter().position(|b| {
        seen += b.1;
        seen as f64 >= 0.999 * total as f64
    }) else {
        return false;
    };
    if keep + 1 >= buckets.len() {
        return false;
    }
    let rest: u64 = buckets[keep + 1..].iter().map(|b| b.1).sum();
    buckets.truncate(keep + 1);
    buckets[keep].1 += rest;
    true
}

/// Latency files looked for in a run directory, in this order: the loop
/// round-trip histogram of `pointwise bench latency --out`, other histogram
/// CSVs, then `latency.json` (used only when it holds a sample array).
pub const LATENCY_FILES: [&str; 5] = [
    "histogram_loop_rtt.csv",
    "latency_histogram.csv",
    "histogram.csv",
    "latency.csv",
    "latency.json",
];

/// The latency file of a run or paper directory, if there is one (see
/// [`LATENCY_FILES`]). A `latency.json` without samples (the benchmark's
/// report holds percentiles) does not count.
pub fn find_latency(dir: &Path) -> Option<std::path::PathBuf> {
    LATENCY_FILES
        .iter()
        .map(|n| dir.join(n))
        .filter(|p| p.is_file())
        .find(|p| p.extension().is_none_or(|e| e != "json") || read_latency(p).is_ok())
}
