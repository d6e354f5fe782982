//! Reading what the plots show: `trace.csv` + `summary.json` of a run,
//! `paper.json` of the paper experiment, and loop-latency data of the benchmark.

use super::PlotError;
use crate::rt::{LatencyHistogram, Percentiles};
use crate::sim::arm::read_arm_trace_csv;
use crate::sim::{read_trace_csv, ArmTraceRow};
use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use serde::Deserialize;
use std::path::Path;

/// A run's trace as the figures see it, of any arm: one row per control
/// step in the arm trace's shape ([`ArmTraceRow`]; a SCARA trace's rows
/// converted to it), read with the traces' own readers, so the plots know no
/// column of their own.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trace {
    /// One row per control step.
    pub rows: Vec<ArmTraceRow>,
}

impl Trace {
    /// One value of every row, in time order, e.g. `trace.column(|r| r.tau_nm[0])`.
    pub fn column(&self, value: impl Fn(&ArmTraceRow) -> f64) -> Vec<f64> {
        self.rows.iter().map(value).collect()
    }

    /// The arm's joint count (of the first row).
    pub fn joints(&self) -> usize {
        self.rows.first().map_or(0, |r| r.joint_count as usize)
    }

    /// The task's dimension: how many gains per kind each row holds.
    pub fn task_dimension(&self) -> usize {
        self.rows.first().map_or(0, |r| r.task_dimension as usize)
    }

    /// True when every desired and actual tip point lies in the base's x-y
    /// plane (z = 0 exactly, as the SCARA's): the figures then draw x and y.
    pub fn in_base_plane(&self) -> bool {
        self.rows
            .iter()
            .all(|r| r.desired_tip_m[2] == 0.0 && r.actual_tip_m[2] == 0.0)
    }

    /// The plane the tip path is drawn in ([`TipPlane`]).
    pub fn tip_plane(&self) -> TipPlane {
        if self.in_base_plane() {
            return TipPlane::BASE_XY;
        }
        TipPlane::fitted(
            self.rows
                .iter()
                .flat_map(|r| [r.desired_tip_m, r.actual_tip_m])
                .map(Vector3::from),
        )
    }
}

/// The plane a 3-D tip path is drawn in: through `origin_m`, spanned by the
/// unit vectors `u` and `v` (base frame), `u × v` its normal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TipPlane {
    /// A point of the plane (m).
    pub origin_m: Vector3<f64>,
    /// The first in-plane axis.
    pub u: Vector3<f64>,
    /// The second in-plane axis.
    pub v: Vector3<f64>,
    /// True for the base's own x-y plane (u = x, v = y, origin at the base).
    pub base_xy: bool,
}

impl TipPlane {
    /// The base's x-y plane.
    pub const BASE_XY: Self = Self {
        origin_m: Vector3::new(0.0, 0.0, 0.0),
        u: Vector3::new(1.0, 0.0, 0.0),
        v: Vector3::new(0.0, 1.0, 0.0),
        base_xy: true,
    };

    /// The plane that fits `points` best (least squares: through their
    /// centroid, normal to the direction they scatter least in). Its `u` is
    /// the base axis (x, then y, then z) that lies most in the plane,
    /// projected into it, so a circle is drawn the same way up in every run;
    /// for a path close to a line (one scatter direction 10× the next) `u`
    /// is that direction. `v` completes the right-handed `u, v, normal`,
    /// every axis signed so that its largest component is positive.
    pub fn fitted(points: impl Iterator<Item = Vector3<f64>> + Clone) -> Self {
        let count = points.clone().count().max(1) as f64;
        let origin_m = points.clone().sum::<Vector3<f64>>() / count;
        let scatter: Matrix3<f64> = points
            .map(|p| (p - origin_m) * (p - origin_m).transpose())
            .sum();
        let eigen = SymmetricEigen::new(scatter);
        let mut order = [0, 1, 2];
        order.sort_by(|&a, &b| eigen.eigenvalues[b].total_cmp(&eigen.eigenvalues[a]));
        let signed = |a: Vector3<f64>| {
            let largest = a.iter().copied().max_by(|x, y| x.abs().total_cmp(&y.abs()));
            if largest.unwrap_or(0.0) < 0.0 {
                -a
            } else {
                a
            }
        };
        let direction = |i: usize| -> Vector3<f64> { eigen.eigenvectors.column(order[i]).into() };
        let (first, second) = (eigen.eigenvalues[order[0]], eigen.eigenvalues[order[1]]);
        let (u, normal) = if first > 10.0 * second {
            let u = signed(direction(0));
            (u, signed(u.cross(&direction(1))))
        } else {
            let normal = signed(direction(2));
            let in_plane = |a: Vector3<f64>| a - normal * normal.dot(&a);
            let u =
                (0..3)
                    .map(|i| in_plane(Vector3::ith(i, 1.0)))
                    .fold(Vector3::zeros(), |best, a| {
                        if a.norm() > best.norm() + 1e-9 {
                            a
                        } else {
                            best
                        }
                    });
            (signed(u.normalize()), normal)
        };
        Self {
            origin_m,
            u,
            v: normal.cross(&u),
            base_xy: false,
        }
    }

    /// The in-plane coordinates of `p_m` (mm): x and y for the base plane.
    pub fn project_mm(&self, p_m: &[f64; 3]) -> (f64, f64) {
        if self.base_xy {
            return (p_m[0] * 1e3, p_m[1] * 1e3);
        }
        let d = Vector3::from(*p_m) - self.origin_m;
        (d.dot(&self.u) * 1e3, d.dot(&self.v) * 1e3)
    }
}

/// Reads a whole text file, naming it in the error.
fn read_text(path: &Path) -> Result<String, PlotError> {
    std::fs::read_to_string(path).map_err(|source| PlotError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Reads `trace.csv` of any run: an arm's (header with `time_s`, read by
/// [`read_arm_trace_csv`]) or the SCARA's ([`crate::sim::TRACE_HEADER`],
/// read by [`read_trace_csv`]); columns are found by name, extra columns are
/// ignored; a trace without rows is refused.
pub fn read_trace(path: &Path) -> Result<Trace, PlotError> {
    let text = read_text(path)?;
    let csv = |line: usize, message: String| PlotError::Csv {
        path: path.to_path_buf(),
        line,
        message,
    };
    let header = text.lines().next().unwrap_or_default();
    let rows = if header
        .split(',')
        .any(|c| c.trim().trim_matches('"') == "time_s")
    {
        read_arm_trace_csv(&text)
    } else {
        read_trace_csv(&text).map(|rows| rows.iter().map(ArmTraceRow::from).collect())
    }
    .map_err(|e| csv(e.line, e.problem.to_string()))?;
    if rows.is_empty() {
        return Err(csv(2, "no data rows".into()));
    }
    Ok(Trace { rows })
}

/// What the figures take from `summary.json` (or a recording's
/// configuration).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RunInfo {
    /// A label for titles, e.g. `pd-optimal` or `rmac kv=12 kp=36`.
    pub label: String,
    /// Torque bound per joint (N·m), when known.
    pub torque_bound_nm: Option<Vec<f64>>,
    /// The task (`joint`, `planar-tip`, `tip-position`, `pose`), when known:
    /// names the gains' axes.
    pub task: Option<String>,
}

impl RunInfo {
    /// The name of task axis `i` (0-based) of a task of `dimension`: x, y
    /// (z) for a tip task, then rx, ry, rz for a pose, q1.. for joints;
    /// x and y for an unknown task of two (the SCARA's summary names none).
    pub fn axis_name(&self, i: usize, dimension: usize) -> String {
        const TIP: [&str; 6] = ["x", "y", "z", "rx", "ry", "rz"];
        match self.task.as_deref() {
            Some("joint") => format!("q{}", i + 1),
            Some(_) => TIP.get(i).map_or_else(String::new, |s| s.to_string()),
            None if dimension == 2 => TIP[i].to_string(),
            None => String::new(),
        }
    }
}

fn read_json(path: &Path) -> Result<serde_json::Value, PlotError> {
    let text = read_text(path)?;
    serde_json::from_str(&text).map_err(|e| PlotError::Json {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// Reads the label, torque bound and task from `summary.json` (a SCARA's
/// or an arm's).
pub fn read_summary(path: &Path) -> Result<RunInfo, PlotError> {
    let v = read_json(path)?;
    let law = v["law"].as_str().unwrap_or("run").to_string();
    let gains = match (v["kv"][0].as_f64(), v["kp"][0].as_f64()) {
        (Some(kv), Some(kp)) => format!(" kv={kv} kp={kp}"),
        _ => String::new(),
    };
    let scale = match v["model_scale"].as_f64().or(v["mass_scale"].as_f64()) {
        Some(s) if s != 1.0 => format!(", model x{s}"),
        _ => String::new(),
    };
    let bound = v["torque_bound_nm"]
        .as_array()
        .and_then(|b| {
            b.iter()
                .map(serde_json::Value::as_f64)
                .collect::<Option<Vec<f64>>>()
        })
        .filter(|b| !b.is_empty());
    Ok(RunInfo {
        label: format!("{law}{gains}{scale}"),
        torque_bound_nm: bound,
        task: v["task"].as_str().map(String::from),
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
    /// The last bucket also holds the slow tail, when it was folded into it.
    pub overflow: Option<Overflow>,
    /// Percentiles to mark (from the samples, or from the benchmark's
    /// `latency.json`), when known.
    pub percentiles: Option<Percentiles>,
}

/// The slow tail folded into a histogram's last bucket, so that a few very
/// slow cycles do not squash the body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Overflow {
    /// Lower edge of the last bucket (ns): it holds every sample from here up.
    pub from_ns: f64,
    /// Samples in the last bucket, its own and the folded ones.
    pub count: u64,
    /// Largest sample (or the lower edge of the last bucket of a CSV) (ns).
    pub max_ns: f64,
}

/// Buckets of a histogram built from raw samples, up to its 99.9th percentile.
const SAMPLE_BUCKETS: u64 = 60;

/// The histogram of raw samples (ns), bucketed by an HDR histogram: 60
/// buckets up to the 99.9th percentile, the slower 0.1 % folded into the last.
fn from_samples(samples: &[i64], source: String) -> Option<Histogram> {
    if samples.is_empty() {
        return None;
    }
    let hdr = LatencyHistogram::of(samples);
    let p = hdr.percentiles();
    let lo = samples.iter().copied().min().unwrap_or(0).max(0) as u64;
    let width = nice_width((p.p999 as u64).saturating_sub(lo) / SAMPLE_BUCKETS);
    let mut buckets: Vec<(f64, u64)> = hdr
        .buckets(width)
        .into_iter()
        .map(|(edge, n)| (edge as f64, n))
        .collect();
    let folded = fold_tail(&mut buckets, p.max);
    Some(Histogram {
        buckets,
        width_ns: width as f64,
        source,
        overflow: folded,
        percentiles: Some(p),
    })
}

/// The smallest of 1, 2 or 5 times a power of ten (ns) that is at least
/// `raw_ns` (and at least 1 ns): bucket widths a reader can add up.
fn nice_width(raw_ns: u64) -> u64 {
    let mut decade = 1u64;
    loop {
        for m in [1, 2, 5] {
            if m * decade >= raw_ns {
                return m * decade;
            }
        }
        decade = decade.saturating_mul(10);
    }
}

/// One row of a `bucket_ns,count` histogram CSV.
#[derive(Debug, Deserialize)]
struct BucketRow {
    bucket_ns: f64,
    count: u64,
}

/// One row of the benchmark's `samples_loop_rtt.csv`.
#[derive(Debug, Deserialize)]
struct SampleRow {
    rtt_ns: i64,
}

/// The rows of a CSV file with a header, read with `csv` + serde; an error
/// names the line and what is wrong.
fn read_csv_rows<T: serde::de::DeserializeOwned>(
    path: &Path,
    text: &str,
) -> Result<Vec<T>, PlotError> {
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let mut rows = Vec::new();
    for row in reader.deserialize() {
        rows.push(row.map_err(|e: csv::Error| PlotError::Csv {
            path: path.to_path_buf(),
            line: e.position().map_or(1, |p| p.line() as usize),
            message: match e.kind() {
                csv::ErrorKind::Deserialize { err, .. } => err.to_string(),
                _ => e.to_string(),
            },
        })?);
    }
    if rows.is_empty() {
        return Err(PlotError::Csv {
            path: path.to_path_buf(),
            line: 2,
            message: "no data rows".into(),
        });
    }
    Ok(rows)
}

/// The headers the latency CSVs may have.
const BUCKET_HEADER: &str = "bucket_ns,count";
const SAMPLE_HEADER: &str = "rtt_ns";

/// Reads loop latency from `path`:
/// * CSV with the header `bucket_ns,count` (lower bucket edge in ns, equal
///   widths; `histogram_loop_rtt.csv` of `pointwise bench latency --out`);
/// * CSV with the header `rtt_ns`, one sample (ns) per line
///   (`samples_loop_rtt.csv` of the benchmark);
/// * JSON with a `loop_rtt_ns` array of samples (ns) (also accepted:
///   `loop_rtt_ns.samples`);
/// * the benchmark's `latency.json`, whose `loop_rtt_ns` holds percentiles:
///   the histogram is then drawn from the `samples_loop_rtt.csv` (or else the
///   `histogram_loop_rtt.csv`) beside it, with the report's percentiles marked.
pub fn read_latency(path: &Path) -> Result<Histogram, PlotError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    if path.extension().is_some_and(|e| e == "json") {
        return read_latency_json(path, name);
    }
    let text = read_text(path)?;
    let header: String = text
        .lines()
        .next()
        .unwrap_or("")
        .trim_start_matches('\u{feff}')
        .chars()
        .filter(|c| !c.is_whitespace())
        .collect();
    if header == SAMPLE_HEADER {
        let samples: Vec<i64> = read_csv_rows::<SampleRow>(path, &text)?
            .into_iter()
            .map(|r| r.rtt_ns)
            .collect();
        return from_samples(&samples, name).ok_or_else(|| PlotError::Csv {
            path: path.to_path_buf(),
            line: 2,
            message: "no data rows".into(),
        });
    }
    if header != BUCKET_HEADER {
        return Err(PlotError::Csv {
            path: path.to_path_buf(),
            line: 1,
            message: format!(
                "expected header \"{BUCKET_HEADER}\" (a histogram) or \"{SAMPLE_HEADER}\" (samples), found {:?}",
                text.lines().next().unwrap_or("")
            ),
        });
    }
    let mut buckets: Vec<(f64, u64)> = read_csv_rows::<BucketRow>(path, &text)?
        .into_iter()
        .map(|r| (r.bucket_ns, r.count))
        .collect();
    buckets.sort_by(|a, b| a.0.total_cmp(&b.0));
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
    let max_ns = buckets.last().map_or(0.0, |b| b.0);
    let overflow = fold_tail(&mut buckets, max_ns);
    Ok(Histogram {
        buckets,
        width_ns,
        source: name,
        overflow,
        percentiles: None,
    })
}

/// A JSON latency file: a sample array, or the benchmark's report with the
/// samples or histogram beside it.
fn read_latency_json(path: &Path, name: String) -> Result<Histogram, PlotError> {
    let bad = |message: String| PlotError::Json {
        path: path.to_path_buf(),
        message,
    };
    let v = read_json(path)?;
    let field = &v["loop_rtt_ns"];
    if let Some(arr) = field.as_array().or_else(|| field["samples"].as_array()) {
        let samples: Vec<i64> = arr
            .iter()
            .filter_map(serde_json::Value::as_f64)
            .filter(|s| s.is_finite())
            .map(|s| s.round() as i64)
            .collect();
        return from_samples(&samples, name)
            .ok_or_else(|| bad("\"loop_rtt_ns\" holds no numbers".into()));
    }
    let percentiles: Percentiles = serde_json::from_value(field.clone()).map_err(|e| {
        bad(format!(
            "\"loop_rtt_ns\" is neither an array of samples nor the benchmark's percentiles ({e})"
        ))
    })?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let beside = BESIDE_REPORT
        .iter()
        .map(|n| dir.join(n))
        .find(|p| p.is_file())
        .ok_or_else(|| {
            bad(format!(
                "holds the loop's percentiles only; its {} or {} must be beside it",
                BESIDE_REPORT[0], BESIDE_REPORT[1]
            ))
        })?;
    let mut h = read_latency(&beside)?;
    h.source = format!("{name} + {}", h.source);
    h.percentiles = Some(percentiles);
    Ok(h)
}

/// The files of `pointwise bench latency --out` that hold what its
/// `latency.json` summarises, in the order they are used.
const BESIDE_REPORT: [&str; 2] = ["samples_loop_rtt.csv", "histogram_loop_rtt.csv"];

/// Folds the buckets above the one that reaches 99.9 % of the count into
/// it, so a sparse tail (e.g. one sample at 2 ms) does not squash the body.
/// Returns what was folded, `max_ns` being the largest sample.
fn fold_tail(buckets: &mut Vec<(f64, u64)>, max_ns: f64) -> Option<Overflow> {
    let total: u64 = buckets.iter().map(|b| b.1).sum();
    let mut seen = 0u64;
    let keep = buckets.iter().position(|b| {
        seen += b.1;
        seen as f64 >= 0.999 * total as f64
    })?;
    if keep + 1 >= buckets.len() {
        return None;
    }
    let rest: u64 = buckets[keep + 1..].iter().map(|b| b.1).sum();
    buckets.truncate(keep + 1);
    buckets[keep].1 += rest;
    Some(Overflow {
        from_ns: buckets[keep].0,
        count: buckets[keep].1,
        max_ns,
    })
}

/// Latency files looked for in a run directory, in this order: the
/// benchmark's report (`pointwise bench latency --out`: its samples with its
/// percentiles), its loop round-trip histogram or samples alone, other
/// histogram CSVs.
pub const LATENCY_FILES: [&str; 6] = [
    "latency.json",
    "histogram_loop_rtt.csv",
    "samples_loop_rtt.csv",
    "latency_histogram.csv",
    "histogram.csv",
    "latency.csv",
];

/// The latency file of a run or paper directory, if there is one (see
/// [`LATENCY_FILES`]). A `latency.json` that cannot be drawn (neither
/// samples nor the benchmark's files beside it) does not count.
pub fn find_latency(dir: &Path) -> Option<std::path::PathBuf> {
    LATENCY_FILES
        .iter()
        .map(|n| dir.join(n))
        .filter(|p| p.is_file())
        .find(|p| p.extension().is_none_or(|e| e != "json") || read_latency(p).is_ok())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tilted_circle_is_drawn_in_its_own_plane_the_same_way_up() {
        // The Panda's plane: normal 30 degrees up from +x; base y lies in it.
        let normal = Vector3::new(0.75f64.sqrt(), 0.0, 0.5);
        let (a, b) = (Vector3::y(), normal.cross(&Vector3::y()));
        let centre = Vector3::new(0.4, -0.1, 0.5);
        let circle = (0..400).map(|i| {
            let phi = f64::from(i) * std::f64::consts::TAU / 400.0;
            centre + (a * phi.cos() + b * phi.sin()) * 0.1
        });
        let plane = TipPlane::fitted(circle.clone());
        assert!((plane.origin_m - centre).norm() < 1e-12);
        assert!((plane.u - Vector3::y()).norm() < 1e-9, "u = {}", plane.u);
        assert!(
            (plane.u.cross(&plane.v) - normal).norm() < 1e-9,
            "v = {}",
            plane.v
        );
        for p in circle {
            let (x, y) = plane.project_mm(&p.into());
            assert!((x.hypot(y) - 100.0).abs() < 1e-9);
        }
        // A line: u along it, whatever the base axes.
        let dir = Vector3::new(1.0, 2.0, 2.0) / 3.0;
        let line = (0..50).map(|i| centre + dir * (f64::from(i) * 1e-3));
        assert!((TipPlane::fitted(line).u - dir).norm() < 1e-9);
        // The base plane keeps the coordinates as they are.
        assert_eq!(
            TipPlane::BASE_XY.project_mm(&[0.1, -0.2, 0.0]),
            (100.0, -200.0)
        );
    }

    #[test]
    fn bucket_widths_are_one_two_or_five_times_a_power_of_ten() {
        let got: Vec<u64> = [0, 1, 3, 7, 19_343, 50_000, 50_001]
            .into_iter()
            .map(nice_width)
            .collect();
        assert_eq!(got, [1, 1, 5, 10, 20_000, 50_000, 100_000]);
    }

    #[test]
    fn a_sparse_tail_is_folded_into_the_last_bucket_and_described() {
        let mut buckets: Vec<(f64, u64)> = (0..10).map(|i| (f64::from(i) * 1e3, 1000)).collect();
        buckets.push((2e6, 3));
        buckets.push((9e6, 2));
        let o = fold_tail(&mut buckets, 9.4e6).expect("a tail to fold");
        assert_eq!(buckets.len(), 10);
        assert_eq!(o.from_ns, 9e3);
        assert_eq!(o.count, 1005);
        assert_eq!(o.max_ns, 9.4e6);
        assert_eq!(buckets.iter().map(|b| b.1).sum::<u64>(), 10_005);
        let mut dense: Vec<(f64, u64)> = (0..10).map(|i| (f64::from(i), 5)).collect();
        assert_eq!(fold_tail(&mut dense, 9.0), None, "nothing sparse to fold");
    }
}
