//! `pointwise plot` as a user meets it: figures for a run and for the paper
//! experiment, the latency histogram when there is data, one error line for
//! bad input.

mod common;

use common::*;
use std::path::Path;
use std::process::{Command, Output};

const PNG_MAGIC: &[u8] = b"\x89PNG\r\n\x1a\n";

fn pointwise(args: &[&str], paths: &[&Path]) -> Output {
    let mut cmd = Command::new(pointwise_bin());
    cmd.args(args);
    for p in paths {
        cmd.arg(p);
    }
    cmd.output().unwrap()
}

/// The PNG is a real image of the expected size, the SVG a complete document,
/// both with more than a blank canvas in them.
fn assert_figure(dir: &Path, stem: &str, width: u32, height: u32) {
    let png = std::fs::read(dir.join(format!("{stem}.png")))
        .unwrap_or_else(|e| panic!("{stem}.png: {e}"));
    assert!(png.starts_with(PNG_MAGIC), "{stem}.png is not a PNG");
    assert_eq!(&png[12..16], b"IHDR");
    let w = u32::from_be_bytes(png[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(png[20..24].try_into().unwrap());
    assert_eq!((w, h), (width, height), "{stem}.png size");
    assert!(png.len() > 20_000, "{stem}.png is only {} bytes", png.len());
    let svg = std::fs::read_to_string(dir.join(format!("{stem}.svg"))).unwrap();
    assert!(
        svg.contains("<svg") && svg.trim_end().ends_with("</svg>"),
        "{stem}.svg"
    );
    assert!(svg.len() > 10_000, "{stem}.svg is only {} bytes", svg.len());
    // Text is drawn as outlines of the embedded font, each with its string
    // as a title: no <text> that a viewer would draw in a font of its own.
    assert!(
        !svg.contains("<text"),
        "{stem}.svg leaves text to the viewer's font"
    );
    assert!(
        svg.matches("<title>").count() > 5 && svg.contains("\" d=\"M"),
        "{stem}.svg has no text outlines (axes, legend)"
    );
}

#[test]
fn a_run_gets_figures_4_to_7_and_the_paper_figure_8() {
    let env = TestEnv::new("plot-figures");
    let (run, paper, figs) = (env.path("run"), env.path("paper"), env.path("figs"));
    assert_success("sim", &pointwise(&["sim", "--out"], &[&run]));
    let out = pointwise(&["plot"], &[&run, Path::new("--out"), &figs]);
    assert_success("plot run", &out);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("latency histogram skipped"), "{stderr}");
    assert_figure(&figs, "fig4_tip_path", 900, 860);
    for stem in ["fig5_gains", "fig6_xy_errors", "fig7_torques"] {
        assert_figure(&figs, stem, 1100, 750);
    }
    assert!(!figs.join("latency_histogram.png").exists());
    let svg = std::fs::read_to_string(figs.join("fig7_torques.svg")).unwrap();
    assert!(svg.contains("N·m"), "torque axis names its unit");
    assert!(svg.contains("t (s)"), "time axis names its unit");

    assert_success("paper", &pointwise(&["paper", "--out"], &[&paper]));
    assert_success(
        "plot paper",
        &pointwise(&["plot"], &[&paper, Path::new("--out"), &figs]),
    );
    assert_figure(&figs, "fig8_model_error", 1500, 750);
    let svg = std::fs::read_to_string(figs.join("fig8_model_error.svg")).unwrap();
    for law in [
        "rmac kv=54 kp=300",
        "pointwise-optimal kv=54 kp=300",
        "pd-optimal",
    ] {
        assert!(svg.contains(law), "Fig. 8 legend names {law}");
    }
}

/// The figure's SVG, whose text outlines carry their strings as titles.
fn svg(dir: &Path, stem: &str) -> String {
    std::fs::read_to_string(dir.join(format!("{stem}.svg"))).unwrap()
}

/// Fig. 4–7 of a URDF arm: the tip path in its own plane, x, y and z
/// errors, a torque panel with its bound for every joint.
fn assert_arm_figures(figs: &Path, joints: usize, bounds_nm: &[&str]) {
    assert_figure(figs, "fig4_tip_path", 900, 860);
    for stem in ["fig5_gains", "fig6_xy_errors"] {
        assert_figure(figs, stem, 1100, 750);
    }
    let rows = joints.div_ceil(2) as u32;
    assert_figure(figs, "fig7_torques", 1400, (230 * rows + 60).max(750));
    let tip = svg(figs, "fig4_tip_path");
    assert!(
        tip.contains("in its plane") && tip.contains("along ("),
        "Fig. 4 names its plane"
    );
    assert!(
        svg(figs, "fig6_xy_errors").contains("e_z"),
        "Fig. 6 draws z"
    );
    let gains = svg(figs, "fig5_gains");
    assert!(
        gains.contains("kv3 (z)") && !gains.contains("kv4"),
        "Fig. 5: one gain per axis"
    );
    let torques = svg(figs, "fig7_torques");
    let last = format!("joint {joints}");
    assert!(torques.contains(&last), "Fig. 7 has a panel for {last}");
    assert!(
        !torques.contains(&format!("joint {}", joints + 1)),
        "Fig. 7 draws no joint the arm lacks"
    );
    for bound in bounds_nm {
        assert!(
            torques.contains(&format!("bound ±{bound} N·m")),
            "bound ±{bound}"
        );
    }
}

#[test]
fn an_arm_run_and_its_recording_get_a_torque_panel_per_joint_and_the_path_in_its_plane() {
    let env = TestEnv::new("plot-arm");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for (file, joints, bounds) in [
        ("config/panda.toml", 7, &["87", "12"][..]),
        ("config/ur5.toml", 6, &["150", "28"][..]),
    ] {
        let (run, figs) = (env.path("run"), env.path("figs"));
        let cfg = root.join(file);
        assert_success(
            file,
            &pointwise(&["sim", "--config"], &[&cfg, Path::new("--out"), &run]),
        );
        assert_success(
            "plot arm run",
            &pointwise(&["plot"], &[&run, Path::new("--out"), &figs]),
        );
        assert_arm_figures(&figs, joints, bounds);
        std::fs::remove_dir_all(&run).unwrap();
        std::fs::remove_dir_all(&figs).unwrap();
    }
    // A recording of a launch: the same figures from its telemetry, the
    // bound from its run configuration.
    let (mcap, figs) = (env.path("panda.mcap"), env.path("rec-figs"));
    let cfg = panda_config(&env, "lockstep");
    let out = Command::new(pointwise_bin())
        .args(["launch", "--config"])
        .arg(&cfg)
        .arg("--record")
        .arg(&mcap)
        .output()
        .unwrap();
    assert_success("launch --record", &out);
    let out = pointwise(&["plot"], &[&mcap, Path::new("--out"), &figs]);
    assert_success("plot recording", &out);
    assert!(
        !String::from_utf8_lossy(&out.stderr).contains("no torque bounds"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_arm_figures(&figs, 7, &["87", "12"]);
}

#[test]
fn latency_data_in_either_format_gives_a_histogram() {
    let env = TestEnv::new("plot-latency");
    let run = env.path("run");
    assert_success("sim", &pointwise(&["sim", "--out"], &[&run]));
    let samples: Vec<u64> = (0..5000u64).map(|i| 20_000 + (i * 7919) % 15_000).collect();
    std::fs::write(
        run.join("latency.json"),
        serde_json::json!({ "loop_rtt_ns": samples }).to_string(),
    )
    .unwrap();
    let figs = env.path("figs-json");
    assert_success(
        "plot",
        &pointwise(&["plot"], &[&run, Path::new("--out"), &figs]),
    );
    assert_figure(&figs, "latency_histogram", 1100, 750);

    let csv = env.path("hist.csv");
    let mut text = String::from("bucket_ns,count\n");
    for b in 0..40u64 {
        text.push_str(&format!("{},{}\n", 10_000 + 1000 * b, (b * 37) % 400));
    }
    std::fs::write(&csv, text).unwrap();
    let figs = env.path("figs-csv");
    let out = pointwise(
        &["plot"],
        &[
            &run,
            Path::new("--out"),
            &figs,
            Path::new("--latency"),
            &csv,
        ],
    );
    assert_success("plot --latency", &out);
    assert_figure(&figs, "latency_histogram", 1100, 750);

    // A benchmark directory: the percentile report latency.json beside the
    // histogram CSV of `pointwise bench latency --out`: the histogram with
    // the report's percentiles marked.
    let bench = env.path("bench");
    std::fs::create_dir_all(&bench).unwrap();
    std::fs::copy(&csv, bench.join("histogram_loop_rtt.csv")).unwrap();
    std::fs::write(
        bench.join("latency.json"),
        r#"{"loop_rtt_ns": {"p50": 30000.0, "p90": 40000.0, "p99": 48000.0,
            "p999": 49000.0, "max": 49500.0, "count": 7000}}"#,
    )
    .unwrap();
    let figs = env.path("figs-bench");
    let out = pointwise(&["plot"], &[&bench, Path::new("--out"), &figs]);
    assert_success("plot bench dir", &out);
    assert_figure(&figs, "latency_histogram", 1100, 750);
    let svg = std::fs::read_to_string(figs.join("latency_histogram.svg")).unwrap();
    for mark in ["p50 30 µs", "p99 48 µs", "p99.9 49 µs"] {
        assert!(svg.contains(&format!("<title>{mark}</title>")), "{mark}");
    }
    assert!(!figs.join("fig4_tip_path.png").exists());

    // Without its samples or histogram beside it, the report alone is refused.
    std::fs::remove_file(bench.join("histogram_loop_rtt.csv")).unwrap();
    let out = pointwise(
        &["plot"],
        &[
            &run,
            Path::new("--out"),
            &figs,
            Path::new("--latency"),
            &bench.join("latency.json"),
        ],
    );
    assert_one_error_line(&out, "must be beside it");
}

#[test]
fn the_samples_csv_gives_a_histogram_whose_overflow_bar_is_labelled() {
    let env = TestEnv::new("plot-overflow");
    let dir = env.path("bench");
    std::fs::create_dir_all(&dir).unwrap();
    // 20 000 round trips near 100 µs and 40 slow ones, 2 to 30 ms: the slow
    // 0.2 % are folded into the last bar, which says so.
    let mut text = String::from("rtt_ns\n");
    for i in 0..20_040u64 {
        let ns = if i % 501 == 500 {
            2_000_000 + (i * 7919) % 28_000_000
        } else {
            90_000 + (i * 104_729) % 20_000
        };
        text.push_str(&format!("{ns}\n"));
    }
    std::fs::write(dir.join("samples_loop_rtt.csv"), text).unwrap();
    let figs = env.path("figs");
    let out = pointwise(&["plot"], &[&dir, Path::new("--out"), &figs]);
    assert_success("plot samples", &out);
    assert_figure(&figs, "latency_histogram", 1100, 750);
    let svg = std::fs::read_to_string(figs.join("latency_histogram.svg")).unwrap();
    let legend = svg
        .split("<title>")
        .find(|t| t.starts_with("last bar: "))
        .unwrap_or_else(|| panic!("no overflow legend in the figure"));
    assert!(legend.contains("cycles ≥ "), "{legend}");
    assert!(svg.contains("<title>≥ "), "the bar itself is labelled");
    assert!(
        svg.contains("<title>p50 "),
        "percentiles of the samples are marked"
    );

    // A samples file with a bad value names its line.
    std::fs::write(dir.join("samples_loop_rtt.csv"), "rtt_ns\n100\nslow\n").unwrap();
    let out = pointwise(&["plot"], &[&dir, Path::new("--out"), &figs]);
    assert_one_error_line(&out, "samples_loop_rtt.csv line 3");
}

/// Exit 1, one `error:` line naming the problem, no panic.
fn assert_one_error_line(out: &Output, needle: &str) {
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.starts_with("error: "), "{err}");
    assert!(err.contains(needle), "expected {needle:?} in {err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn bad_input_gives_one_clear_error_line() {
    let env = TestEnv::new("plot-bad");
    let figs = env.path("figs");
    let out = pointwise(
        &["plot"],
        &[&env.path("missing"), Path::new("--out"), &figs],
    );
    assert_one_error_line(&out, "no such directory");

    let empty = env.path("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let out = pointwise(&["plot"], &[&empty, Path::new("--out"), &figs]);
    assert_one_error_line(&out, "nothing to plot");

    let bad = env.path("bad");
    std::fs::create_dir_all(&bad).unwrap();
    std::fs::write(
        bad.join("trace.csv"),
        "t,xd,yd,x,y,ex,ey,q1,q2,qd1,qd2,tau1,tau2,kv1,kv2,kp1,kp2,qp_iterations\n\
         0,0.48,0.13,0.48,0.13,0,0,0,1,0,0,0,0,0,0,0,0,0\n\
         0.001,0.48,0.13,oops,0.13,0,0,0,1,0,0,0,0,0,0,0,0,0\n",
    )
    .unwrap();
    let out = pointwise(&["plot"], &[&bad, Path::new("--out"), &figs]);
    assert_one_error_line(&out, "trace.csv line 3: column \"x\": not a number");

    std::fs::write(bad.join("trace.csv"), "t,x,y\n0,1,2\n").unwrap();
    let out = pointwise(&["plot"], &[&bad, Path::new("--out"), &figs]);
    assert_one_error_line(&out, "missing column \"xd\"");

    std::fs::remove_file(bad.join("trace.csv")).unwrap();
    std::fs::write(bad.join("paper.json"), "{ not json").unwrap();
    let out = pointwise(&["plot"], &[&bad, Path::new("--out"), &figs]);
    assert_one_error_line(&out, "paper.json");

    let run = env.path("run");
    assert_success("sim", &pointwise(&["sim", "--out"], &[&run]));
    let csv = env.path("hist.csv");
    std::fs::write(&csv, "ns,n\n1,2\n").unwrap();
    let out = pointwise(
        &["plot"],
        &[
            &run,
            Path::new("--out"),
            &figs,
            Path::new("--latency"),
            &csv,
        ],
    );
    assert_one_error_line(
        &out,
        "expected header \"bucket_ns,count\" (a histogram) or \"rtt_ns\" (samples)",
    );
    assert!(
        !figs.join("fig4_tip_path.png").exists(),
        "bad input writes no figure"
    );
}
