//! The `pointwise` command line as a user meets it: files, keys, errors, exit codes.

mod common;

use common::*;
use std::process::Command;

const SUMMARY_KEYS: [&str; 10] = [
    "law",
    "steps",
    "max_path_error_mm",
    "mean_path_error_mm",
    "max_abs_torque_nm",
    "bound_active_fraction",
    "qp_iterations_mean",
    "qp_iterations_max",
    "qp_capped",
    "qp_infeasible",
];

#[test]
fn sim_writes_the_trace_and_the_summary_with_stable_names() {
    let env = TestEnv::new("cli-sim");
    let out_dir = env.path("run");
    let out = Command::new(pointwise_bin())
        .args([
            "sim",
            "--law",
            "rmac",
            "--kv",
            "54",
            "--kp",
            "300",
            "--model-scale",
            "0.5",
            "--out",
        ])
        .arg(&out_dir)
        .output()
        .unwrap();
    assert_success("sim", &out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(stdout.lines().count(), 1, "one-line summary: {stdout}");
    assert!(stdout.starts_with("rmac: 1983 of 1983 samples"), "{stdout}");

    let trace = std::fs::read_to_string(out_dir.join("trace.csv")).unwrap();
    let mut lines = trace.lines();
    assert_eq!(
        lines.next().unwrap(),
        "t,xd,yd,x,y,ex,ey,q1,q2,qd1,qd2,tau1,tau2,kv1,kv2,kp1,kp2,qp_iterations"
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 1983);
    assert_eq!(rows[0][1..3], [0.48, 0.13]);
    assert!(rows
        .iter()
        .all(|r| r.len() == 18 && r[11].abs() <= 4.0 && r[12].abs() <= 2.0));
    assert!(rows.iter().all(|r| r[13] == 54.0 && r[15] == 300.0));

    let s = read_json(&out_dir.join("summary.json"));
    for key in SUMMARY_KEYS {
        assert!(!s[key].is_null(), "missing {key} in {s}");
    }
    assert_eq!(s["law"], "rmac");
    assert_eq!(s["steps"], 1982);
    assert_eq!(s["model_scale"], 0.5);
    assert_eq!(s["max_abs_torque_nm"].as_array().unwrap().len(), 2);
}

fn run_with_config(env: &TestEnv, text: &str) -> std::process::Output {
    let path = env.path("bad.toml");
    std::fs::write(&path, text).unwrap();
    Command::new(pointwise_bin())
        .args(["sim", "--config"])
        .arg(&path)
        .output()
        .unwrap()
}

#[test]
fn bad_input_gives_one_error_line_and_a_non_zero_exit() {
    let env = TestEnv::new("cli-bad");
    let cases = [
        ("[arm]\nm2_kg = 0.0\n", "arm.m2_kg"),
        ("[timing]\nplant_step_s = 0.00015\n", "timing.plant_step_s"),
        ("[limits]\ntorque_max_nm = [4.0, -2.0]\n", "limits.torque_max_nm[1]"),
        ("[path]\nkind = \"circle\"\ncenter_m = [0.75, 0.0]\nradius_m = 0.03\nspeed_m_s = 0.1\nlaps = 1.0\n", "outside the arm's reach"),
        ("[timing]\nbogus = 1\n", "unknown field `bogus`"),
        ("[timing\n", "bad.toml"),
    ];
    for (text, needle) in cases {
        let out = run_with_config(&env, text);
        assert_eq!(out.status.code(), Some(1), "{text:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        let lines: Vec<&str> = err.lines().collect();
        assert_eq!(lines.len(), 1, "{text:?} gave {err:?}");
        assert!(
            lines[0].starts_with("error: ") && lines[0].contains(needle),
            "{text:?} gave {err:?}"
        );
        assert!(!err.contains("panicked"));
    }
    let missing = Command::new(pointwise_bin())
        .args(["sim", "--config", "/nonexistent/scenario.toml"])
        .output()
        .unwrap();
    assert_eq!(missing.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&missing.stderr).contains("cannot read /nonexistent/scenario.toml")
    );
    let bad_law = Command::new(pointwise_bin())
        .args(["sim", "--law", "pid"])
        .output()
        .unwrap();
    assert_eq!(bad_law.status.code(), Some(2));
    let err = String::from_utf8_lossy(&bad_law.stderr);
    assert!(
        err.contains("invalid value 'pid' for '--law <LAW>'")
            && err.contains("[possible values: rmac, pointwise-optimal, pd-optimal, mpc]"),
        "{err}"
    );
}

/// `pointwise-controller ARGS...`, the lean controller daemon `launch` runs.
fn lean_controller(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_pointwise-controller"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn the_lean_controller_says_a_bad_command_line_or_file_in_one_line() {
    for (args, code, needle) in [
        (vec!["--bogus"], 2, "--bogus"),
        (
            vec!["--clock", "sometimes"],
            2,
            "unknown clock \"sometimes\"",
        ),
        (
            vec!["--config", "/nonexistent/scenario.toml"],
            1,
            "/nonexistent/scenario.toml",
        ),
    ] {
        let out = lean_controller(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(code), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
        assert!(
            err.starts_with("pointwise-controller: ") && err.contains(needle),
            "{args:?}: {err}"
        );
    }
    let help = lean_controller(&["--help"]);
    assert!(help.status.success());
    assert!(String::from_utf8_lossy(&help.stdout).contains("--report <FILE>"));
}

#[test]
fn usage_errors_are_one_line_with_exit_2_and_help_still_prints() {
    for (args, needle) in [
        (vec!["sim", "--bogus"], "--bogus"),
        (vec!["sim", "--kv"], "--kv"),
        (vec!["model", "--q", "1,2"], "--qd"),
        (vec!["model", "--qd", "1,2"], "--q"),
        (vec!["launch", "--clock", "sometimes"], "--clock"),
        (vec!["no-such-command"], "no-such-command"),
        (vec!["controller", "--node-name", ""], "--node-name"),
    ] {
        let out = Command::new(pointwise_bin()).args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
        assert!(
            err.starts_with("error: ") && err.contains(needle),
            "{args:?}: {err}"
        );
    }
    // A negative gain is a value, refused by the config check naming its field.
    let out = Command::new(pointwise_bin())
        .args(["sim", "--kv", "-1"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.starts_with("error: invalid config: law.kv[0]:"),
        "{err}"
    );
    let help = Command::new(pointwise_bin())
        .args(["sim", "--help"])
        .output()
        .unwrap();
    assert_eq!(help.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&help.stdout).contains("Usage: pointwise sim"));
}

#[test]
fn paper_writes_every_run_and_reproduces_the_settled_points() {
    let env = TestEnv::new("cli-paper");
    let dir = env.path("paper");
    let out = Command::new(pointwise_bin())
        .arg("paper")
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    assert_success("paper", &out);
    let md = std::fs::read_to_string(dir.join("paper.md")).unwrap();
    assert!(md.contains("## Model error (Fig. 8)"));
    let report = read_json(&dir.join("paper.json"));
    let runs = report["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 79);
    // The offline bounds are reference rows that no law beats on the exact model.
    let bounds = report["bounds"].as_array().unwrap();
    assert_eq!(bounds.len(), 2);
    let bound = |objective: &str, key: &str| {
        bounds.iter().find(|b| b["objective"] == objective).unwrap()["summary"][key]
            .as_f64()
            .unwrap()
    };
    for r in runs.iter().filter(|r| r["spec"]["model_scale"] == 1.0) {
        let s = &r["summary"];
        assert!(s["mean_path_error_mm"].as_f64().unwrap() >= bound("mean", "mean_path_error_mm"));
        assert!(s["max_path_error_mm"].as_f64().unwrap() >= bound("max", "max_path_error_mm"));
    }
    assert!(
        md.contains("lower bound: min of the mean (offline, `pointwise bound --objective mean`)")
    );
    let find = |label: &str, scale: f64| {
        runs.iter()
            .find(|r| r["spec"]["label"] == label && r["spec"]["model_scale"] == scale)
            .unwrap_or_else(|| panic!("no run {label} at {scale}"))["summary"]
            .clone()
    };
    let mean = |label: &str, scale: f64| find(label, scale)["mean_path_error_mm"].as_f64().unwrap();
    // The literal target switches feedback off: the arm leaves the circle.
    assert!(
        find("pd-optimal literal target", 1.0)["max_path_error_mm"]
            .as_f64()
            .unwrap()
            > 100.0
    );
    // PD-optimal tracks better than every fixed paper gain, with an exact model.
    for g in ["kv=1 kp=1", "kv=12 kp=36", "kv=54 kp=300"] {
        assert!(mean("pd-optimal", 1.0) < mean(&format!("rmac {g}"), 1.0));
        assert!(mean("pd-optimal", 1.0) < mean(&format!("pointwise-optimal {g}"), 1.0));
    }
    // Beyond the paper: the feasible-horizon target and the model-predictive
    // law both track the circle with less mean error than the paper's law,
    // without a larger maximum error, at every model scale of the sweep.
    for scale in [0.3, 0.5, 0.7, 1.0, 1.2, 1.5] {
        assert!(
            mean("pd-optimal feasible-horizon target", scale) < mean("pd-optimal", scale),
            "{scale}"
        );
        assert!(mean("mpc", scale) < mean("pd-optimal", scale), "{scale}");
    }
    let max = |label: &str| find(label, 1.0)["max_path_error_mm"].as_f64().unwrap();
    assert!(max("mpc") <= max("pd-optimal"));
    assert!(mean("mpc", 1.0) < mean("pd-optimal feasible-horizon target", 1.0));
    // With the masses identified online, the model-predictive law tracks at
    // every model scale within 1 % of its exact-model mean error.
    let exact = mean("mpc", 1.0);
    for scale in [0.3, 0.5, 0.7, 1.0, 1.2, 1.5] {
        let identified = mean("mpc, rls identification", scale);
        assert!(
            identified <= 1.01 * exact,
            "x{scale}: {identified} mm against {exact} mm"
        );
    }
    // Every run stays inside the torque bound.
    for r in runs {
        let t = &r["summary"]["max_abs_torque_nm"];
        assert!(
            t[0].as_f64().unwrap() <= 4.0 && t[1].as_f64().unwrap() <= 2.0,
            "{r}"
        );
    }
}

#[test]
fn check_prints_a_scenario_that_reads_back_the_same_and_refuses_bad_files_in_one_line() {
    let env = TestEnv::new("cli-check");
    let file = env.config(
        "partial.toml",
        "lockstep",
        "[law]\nkind = \"rmac\"\nkv = [54.0, 54.0]\n",
    );
    let first = Command::new(pointwise_bin())
        .args(["check", "--config"])
        .arg(&file)
        .output()
        .unwrap();
    assert_success("check", &first);
    let text = String::from_utf8(first.stdout.clone()).unwrap();
    assert!(
        text.starts_with("# valid: robot \"scara\", 1982 control steps"),
        "{text}"
    );
    assert!(
        text.contains("kind = \"rmac\"") && text.contains("kv = [54.0, 54.0]"),
        "{text}"
    );
    // Every default is filled in: the resolved file says what the daemons run.
    assert!(
        text.contains("[safety]") && text.contains("control_period_s = 0.001"),
        "{text}"
    );
    let resolved = env.path("resolved.toml");
    std::fs::write(&resolved, &text).unwrap();
    let second = Command::new(pointwise_bin())
        .args(["check", "--config"])
        .arg(&resolved)
        .output()
        .unwrap();
    assert_success("check of the resolved file", &second);
    assert_eq!(String::from_utf8(second.stdout).unwrap(), text);

    let bad = env.config("bad.toml", "lockstep", "[law]\nkv = [nan, 1.0]\n");
    let out = Command::new(pointwise_bin())
        .args(["check", "--config"])
        .arg(&bad)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.starts_with("error: invalid config: law.kv[0]"), "{err}");
    assert!(out.stdout.is_empty());

    let out = Command::new(pointwise_bin()).arg("check").output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(String::from_utf8_lossy(&out.stderr).lines().count(), 1);
}

#[test]
fn help_lists_the_values_of_every_closed_option() {
    let help = Command::new(pointwise_bin())
        .args(["launch", "--help"])
        .output()
        .unwrap();
    assert_success("launch --help", &help);
    let text = String::from_utf8_lossy(&help.stdout);
    for value in [
        "rmac:",
        "pointwise-optimal:",
        "pd-optimal:",
        "mpc:",
        "realtime:",
        "lockstep:",
    ] {
        assert!(
            text.contains(value),
            "launch --help does not list {value}\n{text}"
        );
    }
}

#[test]
fn completions_are_printed_for_each_shell_and_know_the_laws() {
    for (shell, marker) in [
        ("bash", "_pointwise()"),
        ("zsh", "#compdef pointwise"),
        ("fish", "complete -c pointwise"),
    ] {
        let out = Command::new(pointwise_bin())
            .args(["completions", shell])
            .output()
            .unwrap();
        assert_success(&format!("completions {shell}"), &out);
        let script = String::from_utf8_lossy(&out.stdout);
        assert!(script.contains(marker), "{shell}: no {marker:?}");
        for word in ["launch", "pd-optimal", "pointwise-optimal", "lockstep"] {
            assert!(script.contains(word), "{shell} completion lacks {word}");
        }
    }
    // A bash that sources the script completes `pointwise sim --law p`.
    let bash = Command::new(pointwise_bin())
        .args(["completions", "bash"])
        .output()
        .unwrap();
    let env = TestEnv::new("completions");
    let script = env.path("pointwise.bash");
    std::fs::write(&script, &bash.stdout).unwrap();
    let probe = format!(
        "source {}; COMP_WORDS=(pointwise sim --law p); COMP_CWORD=3; COMP_LINE='pointwise sim --law p'; \
         COMP_POINT=${{#COMP_LINE}}; _pointwise pointwise p --law; printf '%s\\n' \"${{COMPREPLY[@]}}\"",
        script.display()
    );
    if let Ok(out) = Command::new("bash").args(["-c", &probe]).output() {
        let words = String::from_utf8_lossy(&out.stdout);
        let mut got: Vec<&str> = words.split_whitespace().collect();
        got.sort_unstable();
        assert_eq!(got, ["pd-optimal", "pointwise-optimal"], "{out:?}");
    }
    let bad = Command::new(pointwise_bin())
        .args(["completions", "tcsh"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
}

/// Stderr of a short lockstep launch with `vars` set (and neither log
/// variable inherited from the test's environment).
fn launch_log(name: &str, vars: &[(&str, &str)]) -> String {
    let env = TestEnv::new(name);
    let cfg = env.config("log.toml", "lockstep", "[timing]\nduration_s = 0.05\n");
    let mut cmd = Command::new(pointwise_bin());
    cmd.args(["launch", "--config"])
        .arg(&cfg)
        .env_remove("RUST_LOG")
        .env_remove("POINTWISE_LOG");
    for (k, v) in vars {
        cmd.env(k, v);
    }
    let out = cmd.output().unwrap();
    assert_success(&format!("launch with {vars:?}"), &out);
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn rust_log_filters_the_daemons_logs_and_pointwise_log_is_its_alias() {
    const CONTROLLER: &str = "controller attached to";
    const PLANT: &str = "plant publishing on";
    let default = launch_log("log-default", &[]);
    assert!(
        default.contains(CONTROLLER) && default.contains(PLANT),
        "{default}"
    );
    let quiet = launch_log("log-rust-warn", &[("RUST_LOG", "warn")]);
    assert!(
        !quiet.contains(CONTROLLER) && !quiet.contains(PLANT),
        "{quiet}"
    );
    let alias = launch_log("log-alias-warn", &[("POINTWISE_LOG", "warn")]);
    assert!(
        !alias.contains(CONTROLLER) && !alias.contains(PLANT),
        "{alias}"
    );
    // RUST_LOG wins over the alias; a directive per crate works.
    let per_crate = launch_log(
        "log-per-crate",
        &[
            ("RUST_LOG", "warn,pointwise::daemon=info"),
            ("POINTWISE_LOG", "error"),
        ],
    );
    assert!(per_crate.contains(CONTROLLER), "{per_crate}");
    assert!(
        !per_crate.contains(PLANT),
        "pointwise_driver stays at warn: {per_crate}"
    );
}

/// The commands that print on stdout, each with the arguments to print
/// something (an MCAP file of no messages for `info`, made in `env`).
fn printing_commands(env: &TestEnv) -> Vec<Vec<String>> {
    let mcap = env.path("empty.mcap");
    let mut writer = mcap::Writer::new(std::fs::File::create(&mcap).unwrap()).unwrap();
    writer.finish().unwrap();
    let paper = concat!(env!("CARGO_MANIFEST_DIR"), "/config/paper.toml");
    let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/config/scara.urdf");
    [
        vec!["info", mcap.to_str().unwrap()],
        vec!["completions", "bash"],
        vec!["check", "--config", paper],
        vec!["scenario", "--resolved"],
        vec!["model", "--random", "3"],
        vec!["dynamics", "--urdf", urdf],
        vec!["sim", "--config", paper],
    ]
    .into_iter()
    .map(|a| a.into_iter().map(String::from).collect())
    .collect()
}

#[test]
fn printing_commands_end_quietly_on_a_closed_pipe_as_coreutils_do() {
    use std::os::fd::{FromRawFd, OwnedFd};
    use std::os::unix::process::ExitStatusExt;
    let env = TestEnv::new("cli-pipe");
    for args in printing_commands(&env) {
        // A pipe whose reader is gone before the first line (`| head -1`
        // after its line, without the race).
        let mut fds = [0; 2];
        // SAFETY: pipe2 fills two new descriptors, owned below.
        assert_eq!(unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) }, 0);
        // SAFETY: both descriptors are new and owned by nothing else.
        let (reader, writer) =
            unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) };
        drop(reader);
        let out = Command::new(pointwise_bin())
            .args(&args)
            .stdout(writer)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(
            out.status.signal(),
            Some(libc::SIGPIPE),
            "{args:?}: {:?} {err}",
            out.status
        );
        assert!(
            !err.contains("panicked") && !err.contains("error"),
            "{args:?}: {err}"
        );
    }
}

#[test]
fn printing_commands_on_a_full_stdout_say_so_in_one_line() {
    let env = TestEnv::new("cli-full-stdout");
    for args in printing_commands(&env) {
        let full = std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .unwrap();
        let out = Command::new(pointwise_bin())
            .args(&args)
            .stdout(full)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert_eq!(
            err.trim_end(),
            "error: cannot write to stdout: disk full",
            "{args:?}"
        );
    }
}
