//! `pointwise bound` as a user meets it: the paper scenario's offline bound
//! for both objectives, written like a `sim` run, never worse than the mpc
//! run it starts from, a box KKT point, inside the torque bound, drawn by
//! `pointwise plot`; one error line and a non-zero exit for bad input.

mod common;

use common::*;
use pointwise::sim::read_trace_csv;
use std::process::Command;

fn bound(args: &[&str]) -> std::process::Output {
    Command::new(pointwise_bin())
        .arg("bound")
        .args(args)
        .output()
        .unwrap()
}

/// Runs the bound of the paper scenario for `objective` into `dir` and checks
/// what every bound must satisfy; returns (summary.json, bound.json).
fn solve(env: &TestEnv, objective: &str, dir: &str) -> (serde_json::Value, serde_json::Value) {
    let cfg = env.config("paper.toml", "lockstep", "");
    let out = env.path(dir);
    let output = Command::new(pointwise_bin())
        .args(["bound", "--objective", objective, "--max-iterations", "120"])
        .arg("--config")
        .arg(&cfg)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_success(&format!("bound --objective {objective}"), &output);
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(stdout.contains("iterations in"), "{stdout}");
    assert!(
        stdout.contains(&format!("bound-{objective}: 1983 of 1983 samples")),
        "{stdout}"
    );
    let summary = read_json(&out.join("summary.json"));
    let report = read_json(&out.join("bound.json"));
    assert_eq!(summary["law"], format!("bound-{objective}"));
    assert_eq!(report["objective"], objective);
    // A box KKT point of the last stage's cost.
    let pg = report["projected_gradient_max"].as_f64().unwrap();
    let g0 = report["gradient_max"].as_f64().unwrap();
    // (120 iterations a stage, not the default 60: the mean's last stage
    // then ends on its own KKT test, 1e-4, after 84, not at the cap.)
    assert!(
        pg <= 1e-3 * g0,
        "projected gradient {pg} against the gradient {g0}"
    );
    // The replayed torques are inside the bound, and the trace is a run's.
    let rows = read_trace_csv(&std::fs::read_to_string(out.join("trace.csv")).unwrap()).unwrap();
    assert_eq!(rows.len(), 1983);
    for r in &rows {
        assert!(
            r.tau[0].abs() <= 4.0 && r.tau[1].abs() <= 2.0,
            "{:?}",
            r.tau
        );
    }
    (summary, report)
}

#[test]
fn the_paper_scenarios_bounds_improve_on_their_mpc_start() {
    let env = TestEnv::new("bound-paper");
    let (mean, report) = solve(&env, "mean", "mean");
    let start_mean = report["start_mean_path_error_mm"].as_f64().unwrap();
    let got_mean = mean["mean_path_error_mm"].as_f64().unwrap();
    assert!(got_mean <= start_mean, "{got_mean} > mpc's {start_mean}");
    // The IPOPT figure is 0.2152 mm: a local optimum is at or above
    // the global one, and ours is within 0.5 % of it.
    assert!(got_mean <= 0.2152 * 1.005, "{got_mean}");

    let (max, report) = solve(&env, "max", "max");
    let start_max = report["start_max_path_error_mm"].as_f64().unwrap();
    let got_max = max["max_path_error_mm"].as_f64().unwrap();
    assert!(got_max <= start_max, "{got_max} > mpc's {start_max}");
    assert!(got_max <= 5.4321 * 1.001, "{got_max}");
    // The mean bound's max and the max bound's mean are no better than the
    // other bound's: each bound is the best of its own objective.
    assert!(mean["max_path_error_mm"].as_f64().unwrap() >= got_max);
    assert!(max["mean_path_error_mm"].as_f64().unwrap() >= got_mean);

    let figs = env.path("figs");
    let out = Command::new(pointwise_bin())
        .arg("plot")
        .arg(env.path("mean"))
        .arg("--out")
        .arg(&figs)
        .output()
        .unwrap();
    assert_success("plot bound", &out);
    assert!(figs.join("fig6_xy_errors.png").is_file());
}

#[test]
fn bad_arguments_are_one_line_errors() {
    let env = TestEnv::new("bound-bad");
    let out_dir = env.path("out");
    let out_dir = out_dir.to_str().unwrap();
    let out = bound(&["--objective", "median", "--out", out_dir]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("expected mean or max"), "{err}");

    let out = bound(&["--max-iterations", "0", "--out", out_dir]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.contains("max_iterations_per_stage"), "{err}");
    assert!(!env.path("out").join("summary.json").exists());
}

/// The bound of a short run of a URDF arm (the first 5 % of its circle, a
/// few iterations): written as an arm run, never worse than the law's run
/// it starts from, inside the torque bound and within every joint's rate
/// limit.
#[test]
fn an_arm_bound_improves_on_its_law_inside_both_limits() {
    let env = TestEnv::new("bound-arm");
    for (robot, cfg, joints, limits) in [
        (
            "panda",
            panda_config(&env, "lockstep"),
            7,
            &[87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0][..],
        ),
        (
            "ur5",
            ur5_config(&env, "lockstep"),
            6,
            &[150.0, 150.0, 150.0, 28.0, 28.0, 28.0][..],
        ),
    ] {
        let text = std::fs::read_to_string(&cfg).unwrap();
        std::fs::write(&cfg, set_line(&text, "laps = ", "0.05")).unwrap();
        let out = env.path(robot);
        let output = Command::new(pointwise_bin())
            .args(["bound", "--max-iterations", "4", "--config"])
            .arg(&cfg)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert_success(&format!("bound {robot}"), &output);
        let stdout = String::from_utf8_lossy(&output.stdout);
        assert!(stdout.contains("start (law)"), "{stdout}");
        assert!(stdout.contains("of its limit"), "{stdout}");
        let summary = read_json(&out.join("summary.json"));
        let report = read_json(&out.join("bound.json"));
        assert_eq!(summary["law"], "bound-mean");
        assert_eq!(summary["joints"], joints);
        assert_eq!(summary["torques_outside_bound"], 0);
        let (start, mean) = (
            report["start_mean_path_error_mm"].as_f64().unwrap(),
            report["mean_path_error_mm"].as_f64().unwrap(),
        );
        assert!(
            mean < start,
            "{robot}: bound {mean} mm, its start {start} mm"
        );
        assert_eq!(summary["mean_tip_error_mm"].as_f64().unwrap(), mean);
        let ratio = report["joint_rate_ratio_max"].as_f64().unwrap();
        assert!(
            ratio <= 1.0,
            "{robot}: a joint at {ratio} of its rate limit"
        );
        let text = std::fs::read_to_string(out.join("trace.csv")).unwrap();
        let rows = pointwise::sim::arm::read_arm_trace_csv(&text).unwrap();
        assert_eq!(rows.len() as u64, summary["samples"].as_u64().unwrap());
        for r in &rows {
            for (tau, max) in r.tau_nm.iter().zip(limits) {
                assert!(
                    tau.is_finite() && tau.abs() <= *max,
                    "{robot}: {:?}",
                    r.tau_nm
                );
            }
        }
        // From the arm's mpc run: no worse than it, inside both limits
        // (the rate penalty needs a few iterations: after 2 the Panda's
        // bound was at 1.028 of a rate limit, after 6 at 0.991).
        let mpc_out = env.path("mpc");
        let output = Command::new(pointwise_bin())
            .args([
                "bound",
                "--start",
                "mpc",
                "--max-iterations",
                "6",
                "--config",
            ])
            .arg(&cfg)
            .arg("--out")
            .arg(&mpc_out)
            .output()
            .unwrap();
        assert_success(&format!("bound --start mpc {robot}"), &output);
        let report = read_json(&mpc_out.join("bound.json"));
        let (start, mean) = (
            report["start_mean_path_error_mm"].as_f64().unwrap(),
            report["mean_path_error_mm"].as_f64().unwrap(),
        );
        assert!(mean <= start, "{robot}: bound {mean} mm, mpc {start} mm");
        assert!(report["joint_rate_ratio_max"].as_f64().unwrap() <= 1.0);
    }
}

/// `--start DIR`: a bound goes on from an earlier run of the same scenario
/// (here an earlier bound), never worse than it, and a run of another
/// arm, or one with samples missing, is refused in one line.
#[test]
fn a_bound_goes_on_from_an_earlier_run_and_refuses_another_scenarios() {
    let env = TestEnv::new("bound-from-run");
    let cfg = env.config("paper.toml", "lockstep", "");
    let solve = |start: Option<&std::path::Path>, dir: &str| {
        let out = env.path(dir);
        let mut cmd = Command::new(pointwise_bin());
        cmd.args(["bound", "--max-iterations", "5", "--config"])
            .arg(&cfg)
            .arg("--out")
            .arg(&out);
        if let Some(s) = start {
            cmd.arg("--start").arg(s);
        }
        let output = cmd.output().unwrap();
        (output, out)
    };
    let (first, first_dir) = solve(None, "first");
    assert_success("bound", &first);
    let (second, second_dir) = solve(Some(&first_dir), "second");
    assert_success("bound --start DIR", &second);
    let before = read_json(&first_dir.join("summary.json"));
    let report = read_json(&second_dir.join("bound.json"));
    let after = read_json(&second_dir.join("summary.json"));
    assert_eq!(report["start"], "run");
    assert_eq!(
        report["start_mean_path_error_mm"], before["mean_path_error_mm"],
        "the start is the earlier bound's own replay"
    );
    let (b, a) = (
        before["mean_path_error_mm"].as_f64().unwrap(),
        after["mean_path_error_mm"].as_f64().unwrap(),
    );
    assert!(a <= b, "{a} after {b}");

    let refused = |out: std::process::Output, words: &[&str]| {
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        for w in words {
            assert!(err.contains(w), "{w:?} not in {err}");
        }
    };
    let panda = panda_config(&env, "lockstep");
    let output = Command::new(pointwise_bin())
        .args(["bound", "--max-iterations", "1", "--config"])
        .arg(&panda)
        .arg("--start")
        .arg(&first_dir)
        .arg("--out")
        .arg(env.path("panda"))
        .output()
        .unwrap();
    refused(output, &["trace.csv", "2 joints", "has 7"]);
    let short = env.path("short");
    std::fs::create_dir_all(&short).unwrap();
    let text = std::fs::read_to_string(first_dir.join("trace.csv")).unwrap();
    let cut: Vec<&str> = text.lines().take(1000).collect();
    std::fs::write(short.join("trace.csv"), cut.join("\n") + "\n").unwrap();
    let (output, _) = solve(Some(&short), "from-short");
    refused(output, &["999 samples", "1983"]);
}
