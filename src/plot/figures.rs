//! Drawing the figures on any plotters backend, and saving each as PNG + SVG.

use super::data::{Histogram, RunInfo, SweepLine, Trace};
use super::{PlotError, PlotReport};
use crate::output;
use crate::sim::ArmTraceRow;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::io::Write;
use std::path::Path;
use std::sync::Once;

/// Font family every text uses (registered from the embedded DejaVu Sans).
const FONT: &str = "sans-serif";
const TITLE_PT: u32 = 26;
const LABEL_PT: u32 = 20;
const TICK_PT: u32 = 16;
const LEGEND_PT: u32 = 17;

/// Colour-blind-friendly categorical palette.
const PALETTE: [RGBColor; 9] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(23, 190, 207),
];
const DESIRED: RGBColor = RGBColor(20, 20, 20);

static FONT_ONCE: Once = Once::new();

fn ensure_font() {
    FONT_ONCE.call_once(|| {
        // Only fails for a corrupt font file; the crate ships a valid one.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
        let _ = plotters::style::register_font(FONT, FontStyle::Bold, dejavu::sans::bold());
    });
}

/// One figure with its data.
pub(super) enum Figure<'a> {
    /// Fig. 4: desired vs actual tip path.
    TipPath(&'a Trace, &'a RunInfo),
    /// Fig. 5: gains over time.
    Gains(&'a Trace, &'a RunInfo),
    /// Fig. 6: the tip's x and y (and z) errors over time.
    XyErrors(&'a Trace, &'a RunInfo),
    /// Fig. 7: torques against their bounds.
    Torques(&'a Trace, &'a RunInfo),
    /// Fig. 8: path error against model scale.
    ModelError(&'a [SweepLine]),
    /// Loop-latency histogram.
    Latency(&'a Histogram),
    /// Tip error (mm) over time, one line per run: (title, t (s), lines).
    TipErrors(&'a str, &'a [f64], &'a [(String, Vec<f64>)]),
}

type DrawResult = Result<(), String>;

fn e<E: std::error::Error + Send + Sync>(err: DrawingAreaErrorKind<E>) -> String {
    err.to_string()
}

impl Figure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        root.fill(&WHITE).map_err(e)?;
        match self {
            Self::TipPath(t, i) => tip_path(root, t, i),
            Self::Gains(t, i) => gains(root, t, i),
            Self::XyErrors(t, i) => xy_errors(root, t, i),
            Self::Torques(t, i) => torques(root, t, i),
            Self::ModelError(l) => model_error(root, l),
            Self::Latency(h) => latency(root, h),
            Self::TipErrors(title, t, lines) => tip_errors(root, title, t, lines),
        }
    }
}

/// Draws `fig` twice, as `out/stem.png` and `out/stem.svg`.
pub(super) fn save(
    out: &Path,
    stem: &str,
    size: (u32, u32),
    fig: &Figure<'_>,
    report: &mut PlotReport,
) -> Result<(), PlotError> {
    ensure_font();
    let draw_err = |message: String| PlotError::Draw {
        figure: stem.to_string(),
        message,
    };
    let png_path = out.join(format!("{stem}.png"));
    let svg_path = out.join(format!("{stem}.svg"));
    // plotters' own encoder writes the PNG (it picks PNG by the extension,
    // which the temporary name keeps).
    // The RGB image, PNG-encoded with the `png` crate: plotters' own encoder
    // (image 0.24 at its default settings) wrote files 3 to 5 times larger.
    let mut rgb = vec![255u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        fig.draw(&root).map_err(draw_err)?;
        root.present().map_err(|x| draw_err(x.to_string()))?;
    }
    let png = encode_png(size, &rgb).map_err(draw_err)?;
    let staged_png = output::stage(&png_path, |f| f.write_all(&png))?;
    // Text as glyph outlines, so the SVG carries the PNG's font (svg_text).
    let mut svg = String::new();
    let outlines = super::svg_text::Outlines::default();
    {
        let backend = super::svg_text::OutlinedText::new(
            SVGBackend::with_string(&mut svg, size),
            outlines.clone(),
        )
        .map_err(draw_err)?;
        let root = backend.into_drawing_area();
        fig.draw(&root).map_err(draw_err)?;
        root.present().map_err(|x| draw_err(x.to_string()))?;
    }
    let svg =
        super::svg_text::OutlinedText::<SVGBackend>::finish(&svg, &outlines).map_err(draw_err)?;
    // Both in full under temporary names, then both put in place: a full disk
    // leaves no partial PNG or SVG.
    let staged_svg = output::stage(&svg_path, |f| f.write_all(svg.as_bytes()))?;
    output::commit_all([staged_png, staged_svg])?;
    report.written.push(png_path);
    report.written.push(svg_path);
    Ok(())
}

/// Fig. 4–7 of one run into `out`, each as PNG and SVG.
pub(super) fn save_run(
    out: &Path,
    trace: &Trace,
    info: &RunInfo,
    report: &mut PlotReport,
) -> Result<(), PlotError> {
    use super::{SIZE_PX, SQUARE_PX};
    use Figure::*;
    for (stem, size, fig) in [
        ("fig4_tip_path", SQUARE_PX, TipPath(trace, info)),
        ("fig5_gains", SIZE_PX, Gains(trace, info)),
        ("fig6_xy_errors", SIZE_PX, XyErrors(trace, info)),
        (
            "fig7_torques",
            torques_size(trace.joints()),
            Torques(trace, info),
        ),
    ] {
        save(out, stem, size, &fig, report)?;
    }
    Ok(())
}

/// The PNG file of an RGB image, in memory.
fn encode_png(size: (u32, u32), rgb: &[u8]) -> Result<Vec<u8>, String> {
    let mut bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut bytes, size.0, size.1);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().map_err(|e| e.to_string())?;
    writer.write_image_data(rgb).map_err(|e| e.to_string())?;
    writer.finish().map_err(|e| e.to_string())?;
    Ok(bytes)
}

/// (min, max) of the finite values, padded by `pad` of the span; never empty.
fn range<'a>(values: impl IntoIterator<Item = &'a f64>, pad: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for &v in values {
        if v.is_finite() {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let span = hi - lo;
    let span = if span > 0.0 { span } else { lo.abs().max(1.0) };
    (lo - pad * span, hi + pad * span)
}

/// A tick label: at most four decimals, trailing zeros dropped.
fn tick(v: &f64) -> String {
    let s = format!("{v:.4}");
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    };
    if s == "-0" {
        "0".into()
    } else {
        s
    }
}

fn line_style(c: RGBColor, width: u32) -> ShapeStyle {
    c.stroke_width(width)
}

fn legend_box<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> DrawResult {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.6))
        .label_font((FONT, LEGEND_PT))
        .draw()
        .map_err(e)
}

/// One time-series panel: `lines` against `t`, dashed horizontal `bounds`.
#[allow(clippy::too_many_arguments)]
fn time_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    y_desc: &str,
    t: &[f64],
    lines: &[(&str, &[f64], RGBColor)],
    bounds: &[(f64, &str)],
    legend: SeriesLabelPosition,
    x_desc: bool,
) -> DrawResult {
    let (t0, t1) = range(t, 0.0);
    let mut ys: Vec<f64> = lines.iter().flat_map(|l| l.1.iter().copied()).collect();
    ys.extend(bounds.iter().map(|b| b.0));
    let (y0, y1) = range(&ys, 0.08);
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, LABEL_PT + 2))
        .margin(12)
        .x_label_area_size(if x_desc { 48 } else { 30 })
        .y_label_area_size(84)
        .build_cartesian_2d(t0..t1, y0..y1)
        .map_err(e)?;
    let mut mesh = chart.configure_mesh();
    mesh.y_desc(y_desc)
        .x_label_formatter(&tick)
        .y_label_formatter(&tick)
        .label_style((FONT, TICK_PT))
        .axis_desc_style((FONT, LABEL_PT))
        .light_line_style(BLACK.mix(0.05));
    if x_desc {
        mesh.x_desc("t (s)");
    }
    mesh.draw().map_err(e)?;
    for (i, &(value, label)) in bounds.iter().enumerate() {
        let style = BLACK.mix(0.55).stroke_width(2);
        let s = chart
            .draw_series(DashedLineSeries::new(
                vec![(t0, value), (t1, value)],
                10,
                6,
                style,
            ))
            .map_err(e)?;
        if i == 0 {
            s.label(label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
        }
    }
    for &(label, ys, color) in lines {
        let style = line_style(color, 2);
        chart
            .draw_series(LineSeries::new(
                t.iter().copied().zip(ys.iter().copied()),
                style,
            ))
            .map_err(e)?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
    }
    legend_box(&mut chart, legend)
}

fn title_area<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
) -> Result<DrawingArea<DB, Shift>, String> {
    root.titled(title, (FONT, TITLE_PT).into_font().style(FontStyle::Bold))
        .map_err(e)
}

fn tip_path<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    tr: &Trace,
    info: &RunInfo,
) -> DrawResult {
    let plane = tr.tip_plane();
    let title = if plane.base_xy {
        format!("Fig. 4  Tip path, desired vs actual ({})", info.label)
    } else {
        format!(
            "Fig. 4  Tip path in its plane, desired vs actual ({})",
            info.label
        )
    };
    let area = title_area(root, &title)?;
    let project = |p: fn(&ArmTraceRow) -> [f64; 3]| -> (Vec<f64>, Vec<f64>) {
        tr.rows.iter().map(|r| plane.project_mm(&p(r))).unzip()
    };
    let (dx, dy) = project(|r| r.desired_tip_m);
    let (ax, ay) = project(|r| r.actual_tip_m);
    let (x0, x1) = range(dx.iter().chain(&ax), 0.0);
    let (y0, y1) = range(dy.iter().chain(&ay), 0.0);
    // Equal scales: a square range around the centre of both paths.
    let half = 0.5 * (x1 - x0).max(y1 - y0) * 1.12;
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let axis = |name: &str, a: &nalgebra::Vector3<f64>| {
        if plane.base_xy {
            format!("{name} (mm)")
        } else {
            format!("{name} (mm), along ({:.2}, {:.2}, {:.2})", a[0], a[1], a[2])
        }
    };
    let (x_desc, y_desc) = if plane.base_xy {
        (axis("x", &plane.u), axis("y", &plane.v))
    } else {
        (axis("u", &plane.u), axis("v", &plane.v))
    };
    let mut chart = ChartBuilder::on(&area)
        .margin(16)
        .x_label_area_size(52)
        .y_label_area_size(72)
        .build_cartesian_2d(cx - half..cx + half, cy - half..cy + half)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_label_formatter(&tick)
        .y_label_formatter(&tick)
        .label_style((FONT, TICK_PT))
        .axis_desc_style((FONT, LABEL_PT))
        .light_line_style(BLACK.mix(0.05))
        .draw()
        .map_err(e)?;
    let desired = line_style(DESIRED, 2);
    chart
        .draw_series(DashedLineSeries::new(
            dx.iter()
                .copied()
                .zip(dy.iter().copied())
                .collect::<Vec<_>>(),
            8,
            5,
            desired,
        ))
        .map_err(e)?
        .label("desired x_d(t)")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], desired));
    let actual = line_style(PALETTE[1], 2);
    chart
        .draw_series(LineSeries::new(
            ax.iter().copied().zip(ay.iter().copied()),
            actual,
        ))
        .map_err(e)?
        .label("actual x(t)")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], actual));
    let start = (dx[0], dy[0]);
    let marker = PALETTE[0].filled();
    chart
        .draw_series(std::iter::once(Circle::new(start, 6, marker)))
        .map_err(e)?
        .label(format!("start ({:.0}, {:.0}) mm", start.0, start.1))
        .legend(move |(x, y)| Circle::new((x + 12, y), 5, marker));
    legend_box(&mut chart, SeriesLabelPosition::UpperRight)
}

fn gains<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    tr: &Trace,
    info: &RunInfo,
) -> DrawResult {
    let area = title_area(root, &format!("Fig. 5  Gains over time ({})", info.label))?;
    let panels = area.split_evenly((2, 1));
    let t = tr.column(|r| r.time_s);
    let m = tr.task_dimension();
    let label = |kind: &str, i: usize| match info.axis_name(i, m) {
        name if name.is_empty() => format!("{kind}{}", i + 1),
        name => format!("{kind}{} ({name})", i + 1),
    };
    let kv: Vec<(String, Vec<f64>)> = (0..m)
        .map(|i| (label("kv", i), tr.column(|r| r.kv_per_s[i])))
        .collect();
    let kp: Vec<(String, Vec<f64>)> = (0..m)
        .map(|i| (label("kp", i), tr.column(|r| r.kp_per_s2[i])))
        .collect();
    time_panel(
        &panels[0],
        "velocity gains",
        "kv (1/s)",
        &t,
        &colored(&kv),
        &[],
        SeriesLabelPosition::UpperRight,
        false,
    )?;
    time_panel(
        &panels[1],
        "position gains",
        "kp (1/s²)",
        &t,
        &colored(&kp),
        &[],
        SeriesLabelPosition::UpperRight,
        true,
    )
}

/// Each named series with the palette's colour of its place.
fn colored(series: &[(String, Vec<f64>)]) -> Vec<(&str, &[f64], RGBColor)> {
    series
        .iter()
        .enumerate()
        .map(|(i, (l, ys))| (l.as_str(), ys.as_slice(), PALETTE[i % PALETTE.len()]))
        .collect()
}

fn xy_errors<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    tr: &Trace,
    info: &RunInfo,
) -> DrawResult {
    let area = title_area(root, &format!("Fig. 6  Tip errors ({})", info.label))?;
    let panels = area.split_evenly((2, 1));
    let t = tr.column(|r| r.time_s);
    // x and y for a path in the base's plane (the SCARA's), x, y and z else.
    let axes: &[(usize, &str)] = if tr.in_base_plane() {
        &[(0, "x"), (1, "y")]
    } else {
        &[(0, "x"), (1, "y"), (2, "z")]
    };
    let errors: Vec<(String, Vec<f64>)> = axes
        .iter()
        .map(|&(i, name)| (format!("e_{name}"), tr.column(|r| r.error_m[i] * 1e3)))
        .collect();
    let title = if axes.len() == 2 {
        "x and y errors, desired − actual"
    } else {
        "x, y and z errors, desired − actual"
    };
    let lines = colored(&errors);
    time_panel(
        &panels[0],
        title,
        "error (mm)",
        &t,
        &lines,
        &[],
        SeriesLabelPosition::UpperRight,
        false,
    )?;
    // The same errors on a log scale: the transient and the steady state.
    const FLOOR_MM: f64 = 1e-6;
    let abs = |v: &[f64]| -> Vec<f64> { v.iter().map(|x| x.abs().max(FLOOR_MM)).collect() };
    let magnitudes: Vec<(String, Vec<f64>)> = errors
        .iter()
        .map(|(l, ys)| (format!("|{l}|"), abs(ys)))
        .collect();
    let path: Vec<f64> = tr
        .rows
        .iter()
        .map(|r| {
            let e = r.error_m.map(|v| v * 1e3);
            (e[0].hypot(e[1]).hypot(e[2])).max(FLOOR_MM)
        })
        .collect();
    let (_, hi) = range(&path, 0.0);
    let (t0, t1) = range(&t, 0.0);
    let mut chart = ChartBuilder::on(&panels[1])
        .caption("magnitudes, log scale", (FONT, LABEL_PT + 2))
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(84)
        .build_cartesian_2d(t0..t1, labelled_decades(FLOOR_MM, hi * 2.0).log_scale())
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc("|error| (mm)")
        .x_label_formatter(&tick)
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .label_style((FONT, TICK_PT))
        .axis_desc_style((FONT, LABEL_PT))
        .light_line_style(BLACK.mix(0.05))
        .draw()
        .map_err(e)?;
    let all = magnitudes
        .iter()
        .enumerate()
        .map(|(i, (l, ys))| (l.as_str(), ys, PALETTE[i]))
        .chain(std::iter::once(("path error |e|", &path, DESIRED)));
    for (label, ys, color) in all {
        let style = line_style(color, if label.starts_with("path") { 2 } else { 1 });
        chart
            .draw_series(LineSeries::new(
                t.iter().copied().zip(ys.iter().copied()),
                style,
            ))
            .map_err(e)?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
    }
    legend_box(&mut chart, SeriesLabelPosition::UpperRight)
}

/// Tip errors of several runs over time (mm): linear, and on a log scale
/// (the transient and the steady state), in the style of Fig. 6.
fn tip_errors<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    t: &[f64],
    lines: &[(String, Vec<f64>)],
) -> DrawResult {
    let area = title_area(root, title)?;
    let panels = area.split_evenly((2, 1));
    let colored: Vec<(&str, &[f64], RGBColor)> = lines
        .iter()
        .enumerate()
        .map(|(i, (label, ys))| {
            let color = if label.starts_with("pd-optimal") {
                DESIRED
            } else {
                PALETTE[i % PALETTE.len()]
            };
            (label.as_str(), ys.as_slice(), color)
        })
        .collect();
    time_panel(
        &panels[0],
        "tip error |x_d − x|",
        "error (mm)",
        t,
        &colored,
        &[],
        SeriesLabelPosition::UpperRight,
        false,
    )?;
    const FLOOR_MM: f64 = 1e-6;
    let logs: Vec<Vec<f64>> = lines
        .iter()
        .map(|(_, ys)| ys.iter().map(|v| v.abs().max(FLOOR_MM)).collect())
        .collect();
    let (_, hi) = range(logs.iter().flatten(), 0.0);
    let (t0, t1) = range(t, 0.0);
    let mut chart = ChartBuilder::on(&panels[1])
        .caption("log scale", (FONT, LABEL_PT + 2))
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(84)
        .build_cartesian_2d(t0..t1, labelled_decades(FLOOR_MM, hi * 2.0).log_scale())
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc("error (mm)")
        .x_label_formatter(&tick)
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .label_style((FONT, TICK_PT))
        .axis_desc_style((FONT, LABEL_PT))
        .light_line_style(BLACK.mix(0.05))
        .draw()
        .map_err(e)?;
    // Earlier runs wider, so that a run hidden under a later one that
    // coincides with it (RMAC and pointwise optimal where no bound binds)
    // shows as a band around it.
    let count = colored.len() as u32;
    for (i, ((label, _, color), ys)) in colored.iter().zip(&logs).enumerate() {
        let style = line_style(*color, 2 + 3 * (count - 1 - i as u32));
        chart
            .draw_series(LineSeries::new(
                t.iter().copied().zip(ys.iter().copied()),
                style,
            ))
            .map_err(e)?
            .label(*label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
    }
    legend_box(&mut chart, SeriesLabelPosition::UpperRight)
}

/// Size of Fig. 7 for `joints` joints (pixels): one panel per joint, two
/// stacked for two joints, two columns for more.
pub(super) fn torques_size(joints: usize) -> (u32, u32) {
    if joints <= 2 {
        super::SIZE_PX
    } else {
        let rows = joints.div_ceil(2) as u32;
        (
            super::SIZE_PX.0 + 300,
            (230 * rows + 60).max(super::SIZE_PX.1),
        )
    }
}

fn torques<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    tr: &Trace,
    info: &RunInfo,
) -> DrawResult {
    let area = title_area(
        root,
        &format!("Fig. 7  Joint torques and their bounds ({})", info.label),
    )?;
    let n = tr.joints();
    let (rows, cols) = if n <= 2 {
        (n.max(1), 1)
    } else {
        (n.div_ceil(2), 2)
    };
    let panels = area.split_evenly((rows, cols));
    let t = tr.column(|r| r.time_s);
    for (j, panel) in panels.iter().enumerate().take(n) {
        let bound = info
            .torque_bound_nm
            .as_ref()
            .and_then(|b| b.get(j).copied());
        let label = format!("bound ±{} N·m", bound.unwrap_or(0.0));
        let bounds: Vec<(f64, &str)> = match bound {
            Some(b) => vec![(b, label.as_str()), (-b, label.as_str())],
            None => vec![],
        };
        // The time axis is named under the lowest panel of each column.
        let lowest = j + cols >= n;
        time_panel(
            panel,
            &format!("joint {}", j + 1),
            &format!("τ{} (N·m)", j + 1),
            &t,
            &[(
                &format!("τ{}", j + 1),
                &tr.column(|r| r.tau_nm[j]),
                PALETTE[j % PALETTE.len()],
            )],
            &bounds,
            SeriesLabelPosition::UpperRight,
            lowest,
        )?;
    }
    Ok(())
}

/// How a Fig. 8 line is drawn. Lines that coincide (RMAC and pointwise
/// optimal wherever the bound does not bind; PD-optimal and the fixed-gain
/// control run) must both stay visible: the laws without a QP in the torques
/// (RMAC, PD-optimal) are wide pale bands with large discs, drawn first; the
/// pointwise-optimal lines are thin, dashed and full colour with small
/// hollow squares, drawn on top, so a coinciding pair shows as a dashed line
/// inside a band.
#[derive(Clone, Copy)]
struct SweepStyle {
    color: RGBColor,
    /// Thin dashed line with squares on top (pointwise optimal), or a wide
    /// pale band with discs underneath.
    on_top: bool,
}

/// Opacity of the wide bands and their discs.
const BAND_ALPHA: f64 = 0.4;
/// Width of a band (pixels).
const BAND_WIDTH: u32 = 7;
/// Radius of a band's discs (pixels).
const DISC_RADIUS: u32 = 7;
/// Half the side of a pointwise-optimal square (pixels).
const SQUARE_HALF: i32 = 4;

impl SweepStyle {
    fn line(&self) -> ShapeStyle {
        if self.on_top {
            line_style(self.color, 2)
        } else {
            self.color.mix(BAND_ALPHA).stroke_width(BAND_WIDTH)
        }
    }

    fn disc(&self) -> ShapeStyle {
        self.color.mix(BAND_ALPHA).filled()
    }
}

fn sweep_style(label: &str, i: usize) -> SweepStyle {
    let color = if label.starts_with("pd-optimal") && label.contains("feasible") {
        PALETTE[8]
    } else if label.starts_with("pd-optimal") {
        DESIRED
    } else if label.starts_with("mpc") {
        PALETTE[5]
    } else if label.contains("kv=1 ") {
        PALETTE[0]
    } else if label.contains("kv=12 ") {
        PALETTE[1]
    } else if label.contains("kv=54 ") {
        PALETTE[2]
    } else if label.contains("kv=400 ") {
        PALETTE[4]
    } else {
        PALETTE[(5 + i) % PALETTE.len()]
    };
    SweepStyle {
        color,
        on_top: label.starts_with("pointwise-optimal"),
    }
}

/// `lo..hi` widened by a hair, so that plotters' log axis, which labels the
/// powers of ten inside its range and computes them with rounding error,
/// labels a decade that starts or ends exactly at `lo` or `hi`.
fn labelled_decades(lo: f64, hi: f64) -> std::ops::Range<f64> {
    lo * (1.0 - 1e-9)..hi * (1.0 + 1e-9)
}

/// Decade-aligned log range around the positive values.
fn decades(values: &[f64]) -> (f64, f64) {
    let (lo, hi) = range(values.iter().filter(|v| **v > 0.0), 0.0);
    let lo = 10f64.powf(lo.max(1e-9).log10().floor());
    let hi = 10f64.powf(hi.max(lo * 10.0).log10().ceil());
    (lo, hi)
}

fn model_error<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    lines: &[SweepLine],
) -> DrawResult {
    let area = title_area(
        root,
        "Fig. 8  Path error against model error (factor on every mass of the controller's model)",
    )?;
    let (w, _) = area.dim_in_pixel();
    let (plots, legend_area) = area.split_horizontally(w.saturating_sub(330));
    let panels = plots.split_evenly((1, 2));
    let styles: Vec<SweepStyle> = lines
        .iter()
        .enumerate()
        .map(|(i, l)| sweep_style(&l.label, i))
        .collect();
    let scales: Vec<f64> = lines
        .iter()
        .flat_map(|l| l.points.iter().map(|p| p.0))
        .collect();
    let (s0, s1) = range(&scales, 0.05);
    for (p, what) in ["maximum path error", "mean path error"]
        .into_iter()
        .enumerate()
    {
        let value = |pt: &(f64, f64, f64)| if p == 0 { pt.1 } else { pt.2 };
        let all: Vec<f64> = lines
            .iter()
            .flat_map(|l| l.points.iter().map(value))
            .collect();
        let (lo, hi) = decades(&all);
        let mut chart = ChartBuilder::on(&panels[p])
            .caption(what, (FONT, LABEL_PT + 2))
            .margin(14)
            .x_label_area_size(48)
            .y_label_area_size(72)
            .build_cartesian_2d(s0..s1, labelled_decades(lo, hi).log_scale())
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("model mass factor (1 = exact)")
            .y_desc(format!("{what} (mm)"))
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .label_style((FONT, TICK_PT))
            .axis_desc_style((FONT, LABEL_PT))
            .light_line_style(BLACK.mix(0.05))
            .draw()
            .map_err(e)?;
        // Bands first, the thin dashed lines over them.
        for on_top in [false, true] {
            for (l, st) in lines
                .iter()
                .zip(&styles)
                .filter(|(_, st)| st.on_top == on_top)
            {
                let pts: Vec<(f64, f64)> = l
                    .points
                    .iter()
                    .map(|pt| (pt.0, value(pt).max(lo)))
                    .collect();
                if st.on_top {
                    chart
                        .draw_series(DashedLineSeries::new(pts.clone(), 9, 6, st.line()))
                        .map_err(e)?;
                    let hollow = st.color.stroke_width(2);
                    chart
                        .draw_series(pts.iter().map(|&(x, y)| {
                            EmptyElement::at((x, y))
                                + Rectangle::new(
                                    [(-SQUARE_HALF, -SQUARE_HALF), (SQUARE_HALF, SQUARE_HALF)],
                                    hollow,
                                )
                        }))
                        .map_err(e)?;
                } else {
                    chart
                        .draw_series(LineSeries::new(pts.iter().copied(), st.line()))
                        .map_err(e)?;
                    chart
                        .draw_series(
                            pts.iter()
                                .map(|&pt| Circle::new(pt, DISC_RADIUS, st.disc())),
                        )
                        .map_err(e)?;
                }
            }
        }
    }
    // The legend, beside the panels.
    let row = 30i32;
    let top = 70i32;
    let font = (FONT, LEGEND_PT).into_font();
    for (i, (l, st)) in lines.iter().zip(&styles).enumerate() {
        let y = top + row * i as i32;
        if st.on_top {
            for k in 0..3 {
                legend_area
                    .draw(&PathElement::new(
                        vec![(10 + 14 * k, y), (19 + 14 * k, y)],
                        st.line(),
                    ))
                    .map_err(e)?;
            }
            legend_area
                .draw(&Rectangle::new(
                    [
                        (29 - SQUARE_HALF, y - SQUARE_HALF),
                        (29 + SQUARE_HALF, y + SQUARE_HALF),
                    ],
                    st.color.stroke_width(2),
                ))
                .map_err(e)?;
        } else {
            legend_area
                .draw(&PathElement::new(vec![(10, y), (48, y)], st.line()))
                .map_err(e)?;
            legend_area
                .draw(&Circle::new((29, y), DISC_RADIUS, st.disc()))
                .map_err(e)?;
        }
        legend_area
            .draw(&Text::new(l.label.clone(), (58, y - 9), font.clone()))
            .map_err(e)?;
    }
    let note_y = top + row * lines.len() as i32 + 20;
    for (k, text) in [
        "pale band, discs: RMAC",
        "dashed, squares: pointwise optimal",
        "colour: fixed gains (kv, kp)",
        "grey band: PD-optimal (no fixed gains)",
        "a dashed line inside a band: equal",
    ]
    .iter()
    .enumerate()
    {
        legend_area
            .draw(&Text::new(
                text.to_string(),
                (10, note_y + 24 * k as i32),
                (FONT, TICK_PT).into_font().color(&BLACK.mix(0.7)),
            ))
            .map_err(e)?;
    }
    Ok(())
}

/// At most this many bars: finer buckets are merged for display.
const MAX_BARS: f64 = 200.0;

fn latency<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, h: &Histogram) -> DrawResult {
    let area = title_area(
        root,
        &format!(
            "Loop round trip, state publish to torque receipt ({})",
            h.source
        ),
    )?;
    let us = |ns: f64| ns * 1e-3;
    let first = h.buckets.first().map_or(0.0, |b| b.0);
    let last = h.buckets.last().map_or(0.0, |b| b.0);
    // Merge buckets so that the bars stay visible.
    let factor = (((last - first) / h.width_ns + 1.0) / MAX_BARS)
        .ceil()
        .max(1.0);
    let width = h.width_ns * factor;
    let mut bars: Vec<(f64, u64)> = Vec::new();
    for &(lo, c) in &h.buckets {
        let edge = first + ((lo - first) / width).floor() * width;
        match bars.last_mut() {
            Some(b) if b.0 == edge => b.1 += c,
            _ => bars.push((edge, c)),
        }
    }
    // The folded tail is the last bar, drawn apart and labelled.
    let overflow_bar = h.overflow.and_then(|_| bars.pop());
    let x0 = us(first);
    let x1 = us(last + width).max(x0 + 1e-3);
    let top = bars
        .iter()
        .chain(&overflow_bar)
        .map(|b| b.1)
        .max()
        .unwrap_or(1)
        .max(1) as f64;
    let total: u64 = bars.iter().chain(&overflow_bar).map(|b| b.1).sum();
    // Log counts: the body and the rare slow cycles both show; room above
    // the bars for the labels.
    const BASE: f64 = 0.8;
    let y_top = top * 12.0;
    let mut chart = ChartBuilder::on(&area)
        .margin(16)
        .x_label_area_size(52)
        .y_label_area_size(84)
        .build_cartesian_2d(x0..x1, labelled_decades(BASE, y_top).log_scale())
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("round trip (µs)")
        .x_label_formatter(&tick)
        .y_label_formatter(&|v| format!("{v:.0}"))
        .y_desc("cycles per bar (count, log scale)")
        .label_style((FONT, TICK_PT))
        .axis_desc_style((FONT, LABEL_PT))
        .light_line_style(BLACK.mix(0.05))
        .draw()
        .map_err(e)?;
    let fill = PALETTE[0].mix(0.8).filled();
    chart
        .draw_series(
            bars.iter()
                .map(|&(lo, c)| Rectangle::new([(us(lo), BASE), (us(lo + width), c as f64)], fill)),
        )
        .map_err(e)?
        .label(format!("{total} cycles, bars of {} µs", tick(&us(width))))
        .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 20, y + 6)], fill));
    if let (Some((lo, c)), Some(o)) = (overflow_bar, h.overflow) {
        let tail = PALETTE[3].filled();
        let label = format!(
            "last bar: {c} cycles ≥ {} µs (slowest {:.0} µs)",
            tick(&us(lo)),
            us(o.max_ns.max(lo))
        );
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(us(lo), BASE), (us(lo + width), c as f64)],
                tail,
            )))
            .map_err(e)?
            .label(label)
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 20, y + 6)], tail));
        // On the bar itself: where it starts.
        chart
            .draw_series(std::iter::once(Text::new(
                format!("≥ {} µs", tick(&us(lo))),
                (us(lo + width), c as f64 * 1.6),
                (FONT, TICK_PT)
                    .into_font()
                    .color(&BLACK)
                    .pos(Pos::new(HPos::Right, VPos::Bottom)),
            )))
            .map_err(e)?;
    }
    if let Some(p) = h.percentiles {
        for (k, (name, value)) in [("p50", p.p50), ("p99", p.p99), ("p99.9", p.p999)]
            .into_iter()
            .enumerate()
        {
            let color = PALETTE[[2, 4, 1][k]];
            let style = color.stroke_width(2);
            let x = us(value);
            let text = format!("{name} {} µs", tick(&x.round()));
            if x > x1 {
                // Beyond the last bar: in the legend only.
                chart
                    .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())
                    .map_err(e)?
                    .label(format!("{text} (beyond the axis)"))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
                continue;
            }
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(x, BASE), (x, y_top)],
                    8,
                    5,
                    style,
                ))
                .map_err(e)?
                .label(text)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
        }
    }
    legend_box(&mut chart, SeriesLabelPosition::UpperRight)
}

#[cfg(test)]
mod tests {
    use super::*;
    use plotters::coord::combinators::LogCoord;
    use plotters::coord::ranged1d::Ranged;

    /// The powers of ten plotters labels on a log axis over `range`.
    fn labelled_powers(range: std::ops::Range<f64>) -> Vec<f64> {
        let axis: LogCoord<f64> = range.log_scale().into();
        axis.key_points(12)
            .into_iter()
            .filter(|v: &f64| (v.log10() - v.log10().round()).abs() < 1e-9)
            .collect()
    }

    #[test]
    fn every_decade_of_a_log_axis_is_labelled_at_both_ends() {
        let powers = labelled_powers(labelled_decades(0.1, 100.0));
        assert_eq!(powers.len(), 4, "{powers:?}");
        assert!((powers[0] - 0.1).abs() < 1e-12, "{powers:?}");
        let bare = labelled_powers(0.1..100.0);
        assert!(bare.len() < 4, "plotters alone drops a decade: {bare:?}");
    }
}
