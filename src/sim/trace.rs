//! `trace.csv`: one [`TraceRow`] per control step, and the one table that
//! says which column holds which value.
//!
//! The per-cycle values travel through a few shapes, each written down once:
//!
//! * [`ArmControlStep`] (the core) is what a cycle computes;
//!   [`fill_telemetry`] is the one conversion from it to the wire.
//! * [`Telemetry`] (the wire, `#[repr(C)]`, layout pinned and versioned) is
//!   what crosses the shared memory; the recorder's JSON form of it is a table
//!   of its own (`pointwise_recorder::messages`, derived schemas).
//! * [`TraceRow`] is a sample of a run. [`TraceRow::from`] a telemetry record
//!   is the one conversion into it, and the offline simulator goes through the
//!   same conversion ([`TraceRow::new`] fills a telemetry record first), so a
//!   run and a launch build their rows the same way.
//! * `trace.csv` (a documented format: header and column order are stable) is
//!   the table in `trace_columns!` below: each column's name beside the value
//!   of the row it holds. The header ([`TRACE_HEADER`]), the writer
//!   ([`write_trace_csv`]) and the reader ([`read_trace_csv`]) are generated
//!   from it, so a column is named once and cannot be written in one order
//!   and read in another. The plots read their traces with the same reader.
//!
//! The macro generates only those three functions; the row stays a plain
//! struct with its documentation, and the table reads like the format's
//! documentation.

use crate::control::ArmControlStep;
use crate::ipc::Telemetry;
use pointwise_core::arm::ArmState;
use pointwise_driver::wire::fill_telemetry;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::io::Write;

/// One control step of a run, as written to `trace.csv`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TraceRow {
    /// Control time t_k (s).
    pub t: f64,
    /// Desired tip position (m).
    pub xd: [f64; 2],
    /// Measured tip position (m).
    pub x: [f64; 2],
    /// Tip error x_d − x (m).
    pub e: [f64; 2],
    /// Joint angles (rad).
    pub q: [f64; 2],
    /// Joint rates (rad/s).
    pub qd: [f64; 2],
    /// Commanded torque (N·m).
    pub tau: [f64; 2],
    /// Gains (kv1, kv2 in 1/s; kp1, kp2 in 1/s²).
    pub gains: [f64; 4],
    /// QP sweeps.
    pub qp_iterations: u32,
}

impl TraceRow {
    /// The row for one cycle on the measured state: the row of the telemetry
    /// record the controller daemon would publish for it.
    pub fn new(step: &ArmControlStep<2>, measured: &ArmState<2>) -> Self {
        let mut telemetry = Telemetry::default();
        fill_telemetry(
            &mut telemetry,
            step,
            &measured.q.into(),
            &measured.qd.into(),
        );
        Self::from(&telemetry)
    }

    /// Path error: Euclidean distance to the desired point (m).
    pub fn path_error_m(&self) -> f64 {
        self.e[0].hypot(self.e[1])
    }
}

impl From<&Telemetry> for TraceRow {
    /// The sample a telemetry record describes.
    fn from(t: &Telemetry) -> Self {
        Self {
            t: t.time_s,
            xd: [t.desired_tip_m[0], t.desired_tip_m[1]],
            x: [t.actual_tip_m[0], t.actual_tip_m[1]],
            e: [t.error_m[0], t.error_m[1]],
            q: t.positions::<2>(),
            qd: t.velocities::<2>(),
            tau: t.torques::<2>(),
            gains: t.scara_gains(),
            qp_iterations: t.qp_iterations,
        }
    }
}

/// Generates [`TRACE_HEADER`], `COLUMNS`, `write_row` and `parse_row` from
/// the column table: `"name" => field` or `"name" => field[index]`.
macro_rules! trace_columns {
    (
        $first:literal => $first_field:ident $([$first_index:literal])?
        $(, $name:literal => $field:ident $([$index:literal])?)* $(,)?
    ) => {
        /// Header of `trace.csv`; one row per control step, SI units.
        pub const TRACE_HEADER: &str = concat!($first $(, ",", $name)*);

        /// The column names, in file order.
        const COLUMNS: &[&str] = &[$first $(, $name)*];

        /// Writes one row, floats in Rust's shortest round-trip form (their
        /// `Display`, as `trace.csv` always held them; csv's own float
        /// formatting (ryu) would write `1.0` for `1`).
        fn write_row<W: Write>(w: &mut csv::Writer<W>, r: &TraceRow) -> csv::Result<()> {
            w.write_field(r.$first_field $([$first_index])?.to_string())?;
            $(w.write_field(r.$field $([$index])?.to_string())?;)*
            w.write_record(None::<&[u8]>)
        }

        /// Parses one row from its cells in [`COLUMNS`] order.
        fn parse_row<'a>(
            mut cells: impl Iterator<Item = &'a str>,
        ) -> Result<TraceRow, TraceCsvProblem> {
            let mut r = TraceRow::default();
            r.$first_field $([$first_index])? = cell($first, cells.next())?;
            $(r.$field $([$index])? = cell($name, cells.next())?;)*
            Ok(r)
        }
    };
}

trace_columns! {
    "t" => t,
    "xd" => xd[0], "yd" => xd[1],
    "x" => x[0], "y" => x[1],
    "ex" => e[0], "ey" => e[1],
    "q1" => q[0], "q2" => q[1],
    "qd1" => qd[0], "qd2" => qd[1],
    "tau1" => tau[0], "tau2" => tau[1],
    "kv1" => gains[0], "kv2" => gains[1], "kp1" => gains[2], "kp2" => gains[3],
    "qp_iterations" => qp_iterations,
}

/// Parses the cell of `column`.
pub(crate) fn cell<T: std::str::FromStr>(
    column: &str,
    text: Option<&str>,
) -> Result<T, TraceCsvProblem> {
    let text = text.unwrap_or_default().trim();
    text.parse().map_err(|_| TraceCsvProblem::NotANumber {
        column: column.to_string(),
        text: text.to_string(),
    })
}

/// Writes the trace as CSV with [`TRACE_HEADER`] through a `csv::Writer`;
/// floats in Rust's shortest round-trip form, so the file holds every bit of
/// every value.
pub fn write_trace_csv(w: &mut impl Write, rows: &[TraceRow]) -> std::io::Result<()> {
    let mut csv = csv_writer(w);
    csv.write_record(COLUMNS).map_err(io_error)?;
    for r in rows {
        write_row(&mut csv, r).map_err(io_error)?;
    }
    csv.flush()
}

/// The I/O error inside a csv error (so that a full disk is told as one).
pub fn io_error(e: csv::Error) -> std::io::Error {
    match e.into_kind() {
        csv::ErrorKind::Io(io) => io,
        other => std::io::Error::other(format!("{other:?}")),
    }
}

/// The writer of `trace.csv`: `\n` line ends, as the file always had.
fn csv_writer<W: Write>(w: W) -> csv::Writer<W> {
    csv::WriterBuilder::new()
        .terminator(csv::Terminator::Any(b'\n'))
        .from_writer(w)
}

/// What is wrong with a line of `trace.csv` text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TraceCsvProblem {
    /// The text has no header line.
    Empty,
    /// The CSV reader refused the text (its message).
    Malformed(String),
    /// The header lacks a column the format needs.
    MissingColumn(String),
    /// A row has another number of fields than the header.
    FieldCount {
        /// Fields in the row.
        found: usize,
        /// Fields in the header.
        header: usize,
    },
    /// A cell does not parse as its column's type.
    NotANumber {
        /// The column.
        column: String,
        /// The cell, trimmed.
        text: String,
    },
}

impl fmt::Display for TraceCsvProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Empty => write!(f, "empty file, expected a header"),
            Self::Malformed(message) => write!(f, "not CSV: {message}"),
            Self::MissingColumn(name) => write!(f, "missing column {name:?}"),
            Self::FieldCount { found, header } => {
                write!(f, "{found} fields, the header has {header}")
            }
            Self::NotANumber { column, text } => {
                write!(f, "column {column:?}: not a number: {text:?}")
            }
        }
    }
}

/// `trace.csv` text that [`read_trace_csv`] refused: where and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TraceCsvError {
    /// 1-based line number.
    pub line: usize,
    /// What is wrong there.
    pub problem: TraceCsvProblem,
}

impl fmt::Display for TraceCsvError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "line {}: {}", self.line, self.problem)
    }
}

impl std::error::Error for TraceCsvError {}

/// Reads `trace.csv` text with a `csv::Reader` (quoted fields and CRLF line
/// ends are read too): the columns of [`TRACE_HEADER`] are found by name in
/// the header (extra columns are ignored), blank lines are skipped. Gives
/// back exactly the rows [`write_trace_csv`] wrote.
pub fn read_trace_csv(text: &str) -> Result<Vec<TraceRow>, TraceCsvError> {
    read_named_columns(
        text,
        |_| Ok(COLUMNS.iter().map(|c| c.to_string()).collect()),
        |cells| parse_row(cells.map(|(_, text)| text)),
    )
}

/// The one CSV reader behind every trace format: `columns` names, from the
/// header, the columns a row is read from (each looked up by name; extra
/// columns are ignored); `parse` makes a row of their `(name, cell)` pairs
/// in that order. Blank lines are skipped; a row with another field count
/// than the header is refused.
pub(crate) fn read_named_columns<R>(
    text: &str,
    columns: impl FnOnce(&[&str]) -> Result<Vec<String>, TraceCsvProblem>,
    mut parse: impl FnMut(&mut dyn Iterator<Item = (&str, &str)>) -> Result<R, TraceCsvProblem>,
) -> Result<Vec<R>, TraceCsvError> {
    let at = |line: usize| move |problem| TraceCsvError { line, problem };
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let mut records = reader.records();
    let malformed = |e: csv::Error| {
        let line = e.position().map_or(1, |p| p.line() as usize);
        at(line)(TraceCsvProblem::Malformed(e.to_string()))
    };
    let header = match records.next() {
        Some(h) => h.map_err(malformed)?,
        None => return Err(at(1)(TraceCsvProblem::Empty)),
    };
    let header_line = header.position().map_or(1, |p| p.line() as usize);
    let header_names: Vec<&str> = header.iter().collect();
    let names = columns(&header_names).map_err(at(header_line))?;
    let index = names
        .iter()
        .map(|name| {
            header
                .iter()
                .position(|h| h == name)
                .ok_or_else(|| TraceCsvProblem::MissingColumn(name.clone()))
        })
        .collect::<Result<Vec<usize>, _>>()
        .map_err(at(header_line))?;
    let mut rows = Vec::new();
    for record in records {
        let record = record.map_err(malformed)?;
        if record.len() == 1 && record[0].is_empty() {
            continue; // a line of blanks
        }
        let line = record.position().map_or(0, |p| p.line() as usize);
        if record.len() != header.len() {
            return Err(at(line)(TraceCsvProblem::FieldCount {
                found: record.len(),
                header: header.len(),
            }));
        }
        let mut cells = names
            .iter()
            .zip(&index)
            .map(|(n, &c)| (n.as_str(), &record[c]));
        rows.push(parse(&mut cells).map_err(at(line))?);
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A row whose every value differs from every other and has a long
    /// shortest form, so a column written from the wrong field, skipped or
    /// rounded shows.
    fn distinct_row(k: u32) -> TraceRow {
        let v = |i: u32| (f64::from(k) + 1.0) * std::f64::consts::PI / f64::from(i + 2) - 0.5;
        TraceRow {
            t: v(0),
            xd: [v(1), v(2)],
            x: [v(3), v(4)],
            e: [v(5), v(6)],
            q: [v(7), v(8)],
            qd: [v(9), v(10)],
            tau: [v(11), -v(12)],
            gains: [v(13), v(14), v(15), v(16)],
            qp_iterations: 7 + k,
        }
    }

    #[test]
    fn the_header_is_the_documented_one() {
        assert_eq!(
            TRACE_HEADER,
            "t,xd,yd,x,y,ex,ey,q1,q2,qd1,qd2,tau1,tau2,kv1,kv2,kp1,kp2,qp_iterations"
        );
    }

    #[test]
    fn rows_round_trip_bit_for_bit() {
        let rows: Vec<TraceRow> = (0..5).map(distinct_row).collect();
        let mut text = Vec::new();
        write_trace_csv(&mut text, &rows).unwrap();
        let text = String::from_utf8(text).unwrap();
        let back = read_trace_csv(&text).unwrap();
        assert_eq!(back.len(), rows.len());
        for (a, b) in rows.iter().zip(&back) {
            // Bits, so that -0.0 and every last digit count.
            let bits = |r: &TraceRow| {
                let mut w = csv_writer(Vec::new());
                write_row(&mut w, r).unwrap();
                w.into_inner().unwrap()
            };
            assert_eq!(bits(a), bits(b));
            assert_eq!(a, b);
        }
    }

    #[test]
    fn a_row_writes_its_values_in_header_order() {
        let row = TraceRow {
            t: 0.5,
            xd: [1.0, 2.0],
            x: [3.0, 4.0],
            e: [5.0, 6.0],
            q: [7.0, 8.0],
            qd: [9.0, 10.0],
            tau: [11.0, 12.0],
            gains: [13.0, 14.0, 15.0, 16.0],
            qp_iterations: 17,
        };
        let mut text = csv_writer(Vec::new());
        write_row(&mut text, &row).unwrap();
        assert_eq!(
            String::from_utf8(text.into_inner().unwrap()).unwrap(),
            "0.5,1,2,3,4,5,6,7,8,9,10,11,12,13,14,15,16,17\n"
        );
    }

    #[test]
    fn columns_are_found_by_name_and_extras_ignored() {
        let mut names: Vec<&str> = COLUMNS.to_vec();
        names.reverse();
        names.insert(3, "note");
        let row = distinct_row(1);
        let mut cells = csv_writer(Vec::new());
        write_row(&mut cells, &row).unwrap();
        let cells = String::from_utf8(cells.into_inner().unwrap()).unwrap();
        let mut values: Vec<&str> = cells.trim_end().split(',').collect();
        values.reverse();
        values.insert(3, "whatever");
        let text = format!("{}\n\n{}\n", names.join(","), values.join(","));
        assert_eq!(read_trace_csv(&text).unwrap(), vec![row]);
    }

    #[test]
    fn quoted_fields_and_crlf_line_ends_are_read() {
        let row = distinct_row(2);
        let mut text = Vec::new();
        write_trace_csv(&mut text, &[row]).unwrap();
        let text = String::from_utf8(text).unwrap();
        let (header, values) = text.trim_end().split_once('\n').unwrap();
        let quoted: Vec<String> = values.split(',').map(|v| format!("\"{v}\"")).collect();
        let crlf = format!("{header}\r\n{}\r\n", quoted.join(","));
        assert_eq!(read_trace_csv(&crlf).unwrap(), vec![row]);
    }

    #[test]
    fn bad_text_names_its_line_and_column() {
        assert_eq!(
            read_trace_csv("").unwrap_err(),
            TraceCsvError {
                line: 1,
                problem: TraceCsvProblem::Empty
            }
        );
        assert_eq!(
            read_trace_csv("t,x,y\n0,1,2\n").unwrap_err().to_string(),
            "line 1: missing column \"xd\""
        );
        let ok = format!("{TRACE_HEADER}\n0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0\n");
        assert_eq!(read_trace_csv(&ok).unwrap().len(), 1);
        let short = format!("{TRACE_HEADER}\n0,0\n");
        assert_eq!(
            read_trace_csv(&short).unwrap_err().to_string(),
            "line 2: 2 fields, the header has 18"
        );
        let oops = ok.replacen("0,0,0,0,0", "0,0,0,oops,0", 1);
        assert_eq!(
            read_trace_csv(&oops).unwrap_err().to_string(),
            "line 2: column \"x\": not a number: \"oops\""
        );
        let fraction = format!("{TRACE_HEADER}\n0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,1.5\n");
        assert_eq!(
            read_trace_csv(&fraction).unwrap_err().problem,
            TraceCsvProblem::NotANumber {
                column: "qp_iterations".into(),
                text: "1.5".into()
            }
        );
    }
}
