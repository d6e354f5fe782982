//! The two daemons over real iceoryx2 shared memory, as real processes.

mod common;

use common::*;
use std::process::Command;
use std::time::{Duration, Instant};

/// Lockstep tests need no real-time privileges; keep them off so parallel tests
/// do not starve each other on a 2-core machine.
const NO_FIFO: &str = "[realtime]\nfifo_priority = 0\nlock_memory = false\n";

fn trace(dir: &std::path::Path) -> String {
    std::fs::read_to_string(dir.join("trace.csv")).unwrap()
}

#[test]
fn lockstep_launch_equals_the_offline_simulator_bit_for_bit() {
    let _turn = take_turn();
    let env = TestEnv::new("lockstep");
    // The last case identifies the masses of a model off by x1.5 online:
    // the same estimate in the controller daemon as in the simulator.
    let identified: &[&str] = &["--identification", "rls", "--model-scale", "1.5"];
    for (law, extra) in [
        ("pd-optimal", &[][..]),
        ("pointwise-optimal", &[]),
        ("rmac", &[]),
        ("mpc", &[]),
        ("mpc", identified),
    ] {
        let cfg = env.config("lockstep.toml", "lockstep", NO_FIFO);
        let name = format!("{law}{}", extra.len());
        let (ipc, offline) = (
            env.path(&format!("ipc-{name}")),
            env.path(&format!("offline-{name}")),
        );
        let with = |command: &'static str| {
            let mut args = vec![command, "--law", law];
            args.extend_from_slice(extra);
            args
        };
        run_pointwise(&with("launch"), &cfg, &ipc);
        run_pointwise(&with("sim"), &cfg, &offline);
        let (a, b) = (trace(&ipc), trace(&offline));
        assert_eq!(a.lines().count(), 1984, "header + k = 0..=1982");
        assert!(
            a == b,
            "{law}: the lockstep trace differs from the offline one"
        );
        let s = read_json(&ipc.join("summary.json"));
        let o = read_json(&offline.join("summary.json"));
        for key in [
            "max_path_error_mm",
            "mean_path_error_mm",
            "max_abs_torque_nm",
            "qp_iterations_max",
        ] {
            assert_eq!(s[key], o[key], "{law}: {key}");
        }
        assert_eq!(s["telemetry_dropped"], 0);
        assert_eq!(s["out_of_bounds_commands"], 0);
        assert!(s["loop_rtt_ns"]["count"].as_u64().unwrap() >= 1982);
        assert_report_keys_documented(&s);
    }
}

/// The controller's report, as `launch` puts it under `controller`, has
/// exactly the keys docs/driver.md lists for it, and the plant's under
/// `plant` those of its table.
fn assert_report_keys_documented(summary: &serde_json::Value) {
    for (key, heading) in [
        ("controller", "### The controller's report"),
        ("plant", "### The plant's report"),
    ] {
        let report = summary[key]
            .as_object()
            .unwrap_or_else(|| panic!("summary.json has no {key} report: {summary}"));
        let printed: std::collections::BTreeSet<String> = report.keys().cloned().collect();
        let documented = driver_md_keys(heading);
        assert_eq!(
            printed.difference(&documented).collect::<Vec<_>>(),
            Vec::<&String>::new(),
            "{key} report keys missing from docs/driver.md"
        );
        assert_eq!(
            documented.difference(&printed).collect::<Vec<_>>(),
            Vec::<&String>::new(),
            "{key} report keys documented but not written"
        );
    }
}

#[test]
fn realtime_launch_tracks_within_twice_the_offline_error() {
    let _turn = take_turn();
    let env = TestEnv::new("realtime");
    let cfg = env.config("rt.toml", "realtime", "");
    let (ipc, offline) = (env.path("ipc"), env.path("offline"));
    run_pointwise(&["launch"], &cfg, &ipc);
    run_pointwise(&["sim"], &cfg, &offline);
    let s = read_json(&ipc.join("summary.json"));
    let o = read_json(&offline.join("summary.json"));
    let (rt_max, off_max) = (
        s["max_path_error_mm"].as_f64().unwrap(),
        o["max_path_error_mm"].as_f64().unwrap(),
    );
    let (rt_mean, off_mean) = (
        s["mean_path_error_mm"].as_f64().unwrap(),
        o["mean_path_error_mm"].as_f64().unwrap(),
    );
    assert!(
        rt_max <= 2.0 * off_max,
        "realtime max {rt_max} mm vs offline {off_max} mm"
    );
    assert!(
        rt_mean <= 2.0 * off_mean,
        "realtime mean {rt_mean} mm vs offline {off_mean} mm"
    );
    for (i, bound) in [4.0, 2.0].iter().enumerate() {
        assert!(s["max_abs_torque_nm"][i].as_f64().unwrap() <= *bound);
    }
    // Most cycles were recorded; a loaded machine's stalls may cost a few
    // (1894 of 1982 with both cores busy beside the SCHED_FIFO daemons).
    let (samples, steps) = (s["samples"].as_u64().unwrap(), s["steps"].as_u64().unwrap());
    assert!(
        samples * 10 >= steps * 9,
        "{samples} samples of {steps} steps: {s}"
    );
}

#[test]
fn a_second_controller_is_refused_and_the_first_keeps_running() {
    let _turn = take_turn();
    let env = TestEnv::new("second");
    let cfg = env.config("c.toml", "lockstep", NO_FIFO);
    let report = env.path("first.json");
    let mut first = spawn_controller(&cfg, &report, true);
    std::thread::sleep(Duration::from_millis(500));
    assert!(first.is_running());
    let second = Command::new(pointwise_bin())
        .args(["controller", "--config"])
        .arg(&cfg)
        .output()
        .unwrap();
    assert!(!second.status.success());
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(err.contains("another controller already owns"), "{err}");
    assert_eq!(
        err.lines().filter(|l| l.starts_with("error:")).count(),
        1,
        "{err}"
    );
    assert!(first.is_running(), "the first controller must be untouched");
    // The first still controls: a lockstep plant runs the whole scenario against it.
    let plant = Command::new(plant_bin())
        .arg("--config")
        .arg(&cfg)
        .output()
        .unwrap();
    assert_success("plant-sim", &plant);
    first.signal(libc::SIGINT);
    let out = first.wait(Duration::from_secs(10));
    assert_success("controller", &out);
    let r = read_json(&report);
    assert_eq!(r["cycles"], 1983, "{r}");
    assert_eq!(r["stop_reason"], "signal");
}

#[test]
fn the_controller_restarts_mid_run_and_reattaches() {
    let _turn = take_turn();
    let env = TestEnv::new("ctlrestart");
    let cfg = env.config("c.toml", "realtime", "[timing]\nduration_s = 3.0\n");
    let plant_report = env.path("plant.json");
    let plant = spawn_plant(&cfg, Some(&plant_report));
    let first_report = env.path("c1.json");
    let first = spawn_controller(&cfg, &first_report, false);
    std::thread::sleep(Duration::from_millis(800));
    first.signal(libc::SIGTERM);
    assert_success("first controller", &first.wait(Duration::from_secs(5)));
    let r1 = read_json(&first_report);
    assert_eq!(r1["stop_reason"], "signal");
    let answered_first = r1["last_state_sequence"].as_u64().unwrap();
    assert!(answered_first > 100, "{r1}");

    let second_report = env.path("c2.json");
    let second = spawn_controller(&cfg, &second_report, false);
    assert_success("plant-sim", &plant.wait(Duration::from_secs(20)));
    assert_success("second controller", &second.wait(Duration::from_secs(10)));
    let r2 = read_json(&second_report);
    assert_eq!(r2["stop_reason"], "end-of-path", "{r2}");
    assert_eq!(r2["last_state_sequence"], 3000);
    assert!(r2["cycles"].as_u64().unwrap() > 1000, "{r2}");
    let p = read_json(&plant_report);
    assert_eq!(p["periods"], 3000);
    assert_eq!(p["out_of_bounds_commands"], 0);
}

#[test]
fn the_plant_restarts_mid_run_and_the_controller_follows() {
    let _turn = take_turn();
    let env = TestEnv::new("plantrestart");
    let cfg = env.config("c.toml", "realtime", "[timing]\nduration_s = 1.0\n");
    let report = env.path("controller.json");
    let controller = spawn_controller(&cfg, &report, true);
    let first = spawn_plant(&cfg, None);
    std::thread::sleep(Duration::from_millis(500));
    first.signal(libc::SIGINT);
    assert_success("first plant", &first.wait(Duration::from_secs(5)));
    let second_report = env.path("plant2.json");
    let second = Command::new(plant_bin())
        .arg("--config")
        .arg(&cfg)
        .arg("--report")
        .arg(&second_report)
        .output()
        .unwrap();
    assert_success("second plant", &second);
    let p = read_json(&second_report);
    assert_eq!(p["periods"], 1000);
    assert_eq!(p["stop_reason"], "end-of-path");
    // The second plant's every state was answered (it waits for the first answer).
    assert!(p["loop_rtt_ns"]["count"].as_u64().unwrap() > 900, "{p}");
    controller.signal(libc::SIGINT);
    assert_success("controller", &controller.wait(Duration::from_secs(5)));
    let r = read_json(&report);
    assert!(r["plant_restarts"].as_u64().unwrap() >= 1, "{r}");
    assert_eq!(r["last_state_sequence"], 1000);
}

/// Process ids whose command line mentions `marker`.
fn processes_mentioning(marker: &str) -> Vec<u32> {
    std::fs::read_dir("/proc")
        .unwrap()
        .filter_map(|e| e.ok()?.file_name().to_str()?.parse::<u32>().ok())
        .filter(|pid| {
            std::fs::read(format!("/proc/{pid}/cmdline"))
                .map(|c| String::from_utf8_lossy(&c).contains(marker))
                .unwrap_or(false)
        })
        .collect()
}

#[test]
fn killing_launch_stops_both_daemons_and_the_controller_leaves_the_safe_action() {
    let _turn = take_turn();
    let env = TestEnv::new("launch-kill9");
    let cfg = env.config("rt.toml", "realtime", "[timing]\nduration_s = 10.0\n");
    let launch = Daemon::spawn(
        "launch",
        Command::new(pointwise_bin())
            .args(["launch", "--config"])
            .arg(&cfg)
            .arg("--out")
            .arg(env.path("run")),
    );
    let marker = format!("pointwise-launch-{}", launch.pid());
    std::thread::sleep(Duration::from_millis(1000));
    let names = pointwise::ipc::ServiceNames::new(&env.prefix, "scara");
    let mut observer = pointwise::ipc::TorqueObserver::open(&names, "test-observer", 4096).unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let children = processes_mentioning(&marker);
    assert!(children.len() >= 2, "children {children:?}");
    let mut commands = Vec::new();
    observer.drain(|c| commands.push(*c)).unwrap();
    assert!(!commands.is_empty(), "the run was not under way");
    let killed = Instant::now();
    launch.signal(libc::SIGKILL);
    let _ = launch.wait(Duration::from_secs(5));
    while !processes_mentioning(&marker).is_empty() {
        assert!(
            killed.elapsed() < Duration::from_secs(5),
            "daemons outlived their killed launcher: {:?}",
            processes_mentioning(&marker)
        );
        observer.drain(|c| commands.push(*c)).unwrap();
        std::thread::sleep(Duration::from_millis(10));
    }
    println!(
        "daemons gone {:.1} ms after kill -9 of launch",
        killed.elapsed().as_secs_f64() * 1e3
    );
    observer.drain(|c| commands.push(*c)).unwrap();
    let last = commands.last().unwrap();
    assert!(
        last.mode_flags & pointwise::ipc::mode::SAFE_STOP != 0,
        "the controller's last command was not the safe action: {last:?}"
    );
    assert!(commands
        .iter()
        .all(|c| c.tau_nm.iter().all(|t| t.is_finite())
            && c.tau_nm[0].abs() <= 4.0
            && c.tau_nm[1].abs() <= 2.0));
    // A launcher killed with -9 cannot remove its work directory.
    let _ = std::fs::remove_dir_all(std::env::temp_dir().join(&marker));
}

#[test]
fn launch_fails_clearly_and_leaves_nothing_behind_when_no_run_happens() {
    let _turn = take_turn();
    let env = TestEnv::new("launch-early");
    let cfg = env.config("lk.toml", "lockstep", "");
    // Runs launch with `args` and returns its output, checking that its own
    // work directory (named after its pid) is gone afterwards.
    let launch = |args: &[&str]| {
        let child = Command::new(pointwise_bin())
            .arg("launch")
            .args(args)
            .arg("--config")
            .arg(&cfg)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let work = std::env::temp_dir().join(format!("pointwise-launch-{}", child.id()));
        let out = child.wait_with_output().unwrap();
        assert!(!work.exists(), "{args:?} left {} behind", work.display());
        out
    };
    // --out under a regular file: refused before anything starts, in one line.
    let started = Instant::now();
    let unwritable = cfg.join("run");
    let out = launch(&["--out", unwritable.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("cannot write"), "{err}");
    assert!(
        started.elapsed() < Duration::from_secs(2),
        "found only after a run"
    );
    // A plant that cannot start: one error line, the work directory removed.
    let out = launch(&["--plant", "/nonexistent/plant"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot start /nonexistent/plant"));
    // A plant that exits at once without publishing: no run happened, so no success.
    let out = launch(&["--plant", "true"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("without a single control step"), "{err}");
    // The plant finds its scenario as docs/driver.md says: `--config FILE`,
    // resolved by the binary `$POINTWISE_BIN` names (launch's own).
    let script = env.path("resolve.sh");
    let resolved = env.path("resolved.json");
    std::fs::write(
        &script,
        format!(
            "[ \"$1\" = --config ] || exit 9\n\"$POINTWISE_BIN\" scenario --resolved --json --config \"$2\" > {}\n",
            resolved.display()
        ),
    )
    .unwrap();
    let out = launch(&["--plant", &format!("sh {}", script.display())]);
    assert_eq!(out.status.code(), Some(1), "the plant published nothing");
    let doc: serde_json::Value = serde_json::from_slice(&std::fs::read(&resolved).unwrap())
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stderr)));
    assert_eq!(doc["ipc"]["prefix"], env.prefix.as_str());
    assert_eq!(doc["ipc"]["clock"], "lockstep");
}

#[test]
fn an_iceoryx2_toml_in_the_working_directory_cannot_separate_plant_and_controller() {
    let _turn = take_turn();
    let env = TestEnv::new("pinned-iox2");
    let cfg = env.config("lk.toml", "lockstep", "[timing]\nduration_s = 0.05\n");
    // iceoryx2 on its own would read this file in the plant's directory and
    // put the plant's services in another world (another file prefix and root).
    let elsewhere = env.path("plant-dir");
    std::fs::create_dir_all(elsewhere.join("config")).unwrap();
    std::fs::write(
        elsewhere.join("config/iceoryx2.toml"),
        "[global]\nprefix = \"pwother_\"\nroot-path = \"/tmp/pwtest-other-iceoryx2/\"\n",
    )
    .unwrap();
    let plant_report = env.path("plant.json");
    let plant = Daemon::spawn(
        "plant-sim",
        Command::new(plant_bin())
            .current_dir(&elsewhere)
            .arg("--config")
            .arg(&cfg)
            .arg("--report")
            .arg(&plant_report),
    );
    let controller = spawn_controller(&cfg, &env.path("controller.json"), false);
    assert_success("controller", &controller.wait(Duration::from_secs(20)));
    assert_success("plant", &plant.wait(Duration::from_secs(20)));
    let r = read_json(&plant_report);
    assert_eq!(r["stop_reason"], "end-of-path", "{r}");
    assert_eq!(r["states_published"], 51, "{r}");
    let _ = std::fs::remove_dir_all("/tmp/pwtest-other-iceoryx2/");
}

#[test]
fn a_frozen_plant_gives_one_trace_row_per_step_with_the_safe_reanswers_counted() {
    let _turn = take_turn();
    let env = TestEnv::new("launch-reanswer");
    let cfg = env.config("rt.toml", "realtime", "[timing]\nduration_s = 1.5\n");
    let out = env.path("run");
    let launch = Daemon::spawn(
        "launch",
        Command::new(pointwise_bin())
            .args(["launch", "--config"])
            .arg(&cfg)
            .arg("--out")
            .arg(&out),
    );
    let marker = format!("pointwise-launch-{}", launch.pid());
    std::thread::sleep(Duration::from_millis(500));
    let plant = processes_mentioning(&marker)
        .into_iter()
        .find(|pid| {
            std::fs::read(format!("/proc/{pid}/cmdline"))
                .map(|c| String::from_utf8_lossy(&c).contains("plant-sim"))
                .unwrap_or(false)
        })
        .expect("the plant runs");
    // Freeze the plant for 30 ms: the controller re-answers its last state
    // with the safe action every period after the state timeout.
    unsafe { libc::kill(plant as libc::pid_t, libc::SIGSTOP) };
    std::thread::sleep(Duration::from_millis(30));
    unsafe { libc::kill(plant as libc::pid_t, libc::SIGCONT) };
    assert_success("launch", &launch.wait(Duration::from_secs(30)));
    let s = read_json(&out.join("summary.json"));
    assert!(s["safe_reanswers"].as_u64().unwrap() >= 10, "{s}");
    let text = trace(&out);
    let times: Vec<f64> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(times.len() as u64, s["samples"].as_u64().unwrap());
    assert!(
        times.windows(2).all(|w| w[1] > w[0]),
        "a control step appears twice in the trace"
    );
    assert!(
        s["samples"].as_u64().unwrap() <= s["steps"].as_u64().unwrap() + 1,
        "{s}"
    );
}

#[test]
fn interrupting_launch_stops_both_daemons_and_keeps_every_file_whole() {
    let _turn = take_turn();
    for (signal, name) in [(libc::SIGINT, "sigint"), (libc::SIGTERM, "sigterm")] {
        let env = TestEnv::new(&format!("launch-{name}"));
        let cfg = env.config("rt.toml", "realtime", "[timing]\nduration_s = 10.0\n");
        let out = env.path("run");
        // The recording's directory does not exist yet: launch makes it.
        let mcap_path = out.join("recordings/run.mcap");
        let launch = Daemon::spawn(
            "launch",
            Command::new(pointwise_bin())
                .args(["launch", "--config"])
                .arg(&cfg)
                .arg("--out")
                .arg(&out)
                .arg("--record")
                .arg(&mcap_path),
        );
        let marker = format!("pointwise-launch-{}", launch.pid());
        // Controller and plant (and the recorder) run with the marker in their
        // arguments; they start once the recorder has subscribed, which takes
        // longer on a loaded machine.
        let deadline = Instant::now() + Duration::from_secs(20);
        let mut children = processes_mentioning(&marker);
        while children.len() < 3 && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(50));
            children = processes_mentioning(&marker);
        }
        assert!(children.len() >= 3, "{name}: children {children:?}");
        std::thread::sleep(Duration::from_millis(1000));
        launch.signal(signal);
        let output = launch.wait(Duration::from_secs(30));
        // Interrupted: files written and summary printed, but a distinct status.
        assert_eq!(output.status.code(), Some(130), "{name}: {output:?}");
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(
            stderr.contains("error: launch interrupted: the run stopped after"),
            "{name}: {stderr}"
        );
        assert_eq!(
            processes_mentioning(&marker),
            Vec::<u32>::new(),
            "{name}: a daemon outlived launch"
        );

        let s = read_json(&out.join("summary.json"));
        for daemon in ["controller", "plant"] {
            assert_eq!(s[daemon]["stop_reason"], "signal", "{name}: {s}");
        }
        let samples = s["samples"].as_u64().unwrap();
        assert!(
            samples > 300 && samples < 5000,
            "{name}: {samples} samples in about 1 s"
        );
        assert!(s["max_path_error_second_half_mm"].is_null(), "{name}: {s}");
        assert_eq!(s["out_of_bounds_commands"], 0);

        // The trace holds every sample, each a whole row of finite numbers.
        let text = trace(&out);
        let rows: Vec<Vec<f64>> = text
            .lines()
            .skip(1)
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect();
        assert_eq!(rows.len() as u64, samples, "{name}");
        assert!(rows
            .iter()
            .all(|r| r.len() == 18 && r.iter().all(|v| v.is_finite())));
        assert!(rows
            .iter()
            .all(|r| r[11].abs() <= 4.0 && r[12].abs() <= 2.0));

        // The recording is finished: summary and footer written, every command in it.
        let bytes = std::fs::read(&mcap_path).unwrap();
        let summary = mcap::Summary::read(&bytes)
            .unwrap()
            .expect("an MCAP summary: the recorder finished its file");
        let stats = summary.stats.expect("MCAP statistics");
        assert!(stats.message_count >= 3 * samples, "{name}: {stats:?}");
    }
}

#[test]
fn a_killed_plant_leaves_no_report_and_launch_shows_its_figures_as_unknown() {
    let _turn = take_turn();
    let env = TestEnv::new("launch-kill");
    let extra = format!("{NO_FIFO}[timing]\nduration_s = 10.0\n");
    let cfg = env.config("rt.toml", "realtime", &extra);
    let out = env.path("run");
    let launch = Daemon::spawn(
        "launch",
        Command::new(pointwise_bin())
            .args(["launch", "--config"])
            .arg(&cfg)
            .arg("--out")
            .arg(&out),
    );
    let marker = format!("pointwise-launch-{}", launch.pid());
    std::thread::sleep(Duration::from_millis(1500));
    let plant: Vec<u32> = processes_mentioning(&marker)
        .into_iter()
        .filter(|pid| {
            std::fs::read(format!("/proc/{pid}/cmdline"))
                .is_ok_and(|c| String::from_utf8_lossy(&c).contains("plant-sim"))
        })
        .collect();
    assert_eq!(plant.len(), 1, "the plant among {marker}'s children");
    // SAFETY: kill has no memory preconditions; the pid is the plant's.
    unsafe { libc::kill(plant[0] as i32, libc::SIGKILL) };
    let output = launch.wait(Duration::from_secs(30));
    let (stdout, stderr) = (
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr),
    );
    assert!(!output.status.success(), "a killed plant fails the launch");
    assert!(
        stderr.contains("warning: the plant left no report: it was killed (signal: 9"),
        "{stderr}"
    );
    let errors: Vec<&str> = stderr.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(errors.len(), 1, "{stderr}");
    assert!(
        errors[0].contains("launch failed: plant signal: 9"),
        "{stderr}"
    );
    assert!(stdout.contains("round trip unknown"), "{stdout}");
    assert!(stdout.contains("late commands unknown"), "{stdout}");

    // What was seen is written: the plant's figures null, the controller's known.
    let s = read_json(&out.join("summary.json"));
    for key in [
        "plant",
        "loop_rtt_ns",
        "late_commands",
        "out_of_bounds_commands",
    ] {
        assert!(s[key].is_null(), "{key}: {s}");
    }
    assert_eq!(s["controller"]["stop_reason"], "signal", "{s}");
    assert!(s["overruns"].is_u64() && s["stale_states"].is_u64(), "{s}");
    assert_eq!(
        s["sched_fifo"], false,
        "the controller ran without SCHED_FIFO"
    );
    let samples = s["samples"].as_u64().unwrap();
    assert!(samples > 300, "{samples} samples in 1.5 s");
    assert_eq!(trace(&out).lines().count() as u64, samples + 1);
}

#[test]
fn a_start_off_the_path_is_the_same_in_plant_sim_and_sim() {
    let _turn = take_turn();
    let env = TestEnv::new("start-state");
    let start = "[start]\ntip_offset_m = [0.004, -0.002]\nmotion = \"with-path\"\n";
    let cfg = env.config("start.toml", "lockstep", &format!("{NO_FIFO}\n{start}"));
    let (ipc, offline) = (env.path("ipc"), env.path("offline"));
    run_pointwise(&["launch"], &cfg, &ipc);
    run_pointwise(&["sim"], &cfg, &offline);
    let (a, b) = (trace(&ipc), trace(&offline));
    assert!(a == b, "the lockstep trace differs from the offline one");
    // Row 0: the tip 4.47 mm off the start point, moving at the path's
    // start velocity, so the first velocity error is zero.
    let row0: Vec<f64> = a
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    assert!(
        ((row0[5] - -0.004).abs() < 1e-12) && ((row0[6] - 0.002).abs() < 1e-12),
        "{row0:?}"
    );
    assert!(
        row0[9] != 0.0 && row0[10] != 0.0,
        "moving at the start: {row0:?}"
    );
}

#[test]
fn a_run_that_goes_non_finite_fails_with_exit_4_at_its_first_step_in_sim_and_launch() {
    let _turn = take_turn();
    let env = TestEnv::new("non-finite");
    let noise = format!(
        "[timing]\nduration_s = 0.1\n[plant]\nposition_noise_rad = {NON_FINITE_NOISE_RAD}\nnoise_seed = 3\n"
    );
    let cfg = env.config("nan.toml", "lockstep", &format!("{NO_FIFO}\n{noise}"));
    let key = "max_path_error_mm";
    let (sim_step, sim) = assert_non_finite_run("sim", &cfg, &env.path("sim"), &[], key);
    let (launch_step, launch) =
        assert_non_finite_run("launch", &cfg, &env.path("launch"), &[], key);
    assert_eq!(
        sim_step, launch_step,
        "the same measured state goes non-finite"
    );
    assert_eq!(sim["cause"], launch["cause"]);
    // The controller daemon refuses the state and answers it with its safe
    // action; the offline loop has no supervisor, and the bound zeroes the
    // law's non-finite torque.
    assert_eq!(launch["reaction"], "safe-action", "{launch}");
    assert_eq!(sim["reaction"], "zero-torque", "{sim}");
}

#[test]
fn a_run_that_loses_the_path_says_so_and_exits_3_in_sim_and_launch() {
    let _turn = take_turn();
    let env = TestEnv::new("tracking-lost");
    // PD-optimal with the paper's 5 ms horizon loses the 250 mm/s circle.
    let fast = "[path]\nkind = \"circle\"\ncenter_m = [0.45, 0.13]\nradius_m = 0.03\nspeed_m_s = 0.25\nlaps = 1.0\n";
    let cfg = env.config("fast.toml", "lockstep", &format!("{NO_FIFO}\n{fast}"));
    let steps: Vec<u64> = ["sim", "launch"]
        .iter()
        .map(|c| assert_lost_path(c, &cfg, &env.path(c), &[]))
        .collect();
    assert_eq!(
        steps[0], steps[1],
        "sim and launch lose the path at the same step"
    );
    // The same circle with RMAC at (54, 300) keeps it: exit 0, flag false.
    let kept = env.path("kept");
    run_pointwise(
        &["sim", "--law", "rmac", "--kv", "54", "--kp", "300"],
        &cfg,
        &kept,
    );
    let s = read_json(&kept.join("summary.json"));
    assert_eq!(
        (s["tracking_lost"].clone(), s["tracking_lost_step"].clone()),
        (false.into(), serde_json::Value::Null)
    );
}
