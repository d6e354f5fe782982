//! Model error and start states of arm scenarios, end to end with the real
//! `pointwise` binary on the Panda and the UR5: an unknown 2 kg payload in
//! the plant (larger tip error than the exact model, every torque inside
//! the bound), a start tip 1 cm off the path (the first row's tip error is
//! 1 cm, and the arm converges), `motion = "with-path"` against at rest,
//! the daemons in lockstep running both (and the identification) as the
//! offline simulator does, the payload identified online (`--identification
//! rls`: a lower tip error, its 2 kg found), PD-optimal's rate rows and
//! `feasible-horizon` target, and bad payloads, offsets and identification
//! settings refused with one line naming the field.

mod common;

use common::{
    assert_success, column, peaks, pointwise_bin, rate_peaks, read_json, read_trace, run_pointwise,
    take_turn, TestEnv,
};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The two arms: scenario file, its URDF, torque limits (N·m).
const ARMS: [(&str, &str, &[f64]); 2] = [
    (
        "config/panda.toml",
        "robots/panda/panda.urdf",
        &[87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0],
    ),
    (
        "config/ur5.toml",
        "robots/ur5/ur5_robot.urdf",
        &[150.0, 150.0, 150.0, 28.0, 28.0, 28.0],
    ),
];

fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(path)
}

fn pointwise(args: &[&str]) -> Output {
    Command::new(pointwise_bin()).args(args).output().unwrap()
}

/// The arm's scenario `file` (its URDF `urdf`) with `replace` applied
/// (pairs of old, new text) and `append` added at its end, written to the
/// test's directory as `name`.
fn variant(
    env: &TestEnv,
    (file, urdf): (&str, &str),
    name: &str,
    replace: &[(&str, &str)],
    append: &str,
) -> PathBuf {
    let mut text = std::fs::read_to_string(repo(file)).unwrap();
    let absolute = repo("config").join(urdf);
    text = text.replace(
        &format!("urdf = \"{urdf}\""),
        &format!("urdf = {:?}", absolute.display().to_string()),
    );
    for (old, new) in replace {
        assert!(text.contains(old), "{old:?} is not in {file}");
        text = text.replace(old, new);
    }
    text.push_str(append);
    let path = env.path(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// Runs `pointwise sim` on `config` into `out`: the trace's header and
/// rows, and the summary.
fn sim(config: &Path, out: &Path) -> (Vec<String>, Vec<Vec<f64>>, Value) {
    sim_with(config, out, &[])
}

/// [`sim`] with the options `extra`.
fn sim_with(config: &Path, out: &Path, extra: &[&str]) -> (Vec<String>, Vec<Vec<f64>>, Value) {
    let mut args = vec![
        "sim",
        "--config",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let run = pointwise(&args);
    assert_success("pointwise sim", &run);
    let (header, rows) = read_trace(&out.join("trace.csv"));
    (header, rows, read_json(&out.join("summary.json")))
}

/// The tip error |x_d − x| of `row` (m).
fn tip_error_m(header: &[String], row: &[f64]) -> f64 {
    ["ex_m", "ey_m", "ez_m"]
        .iter()
        .map(|c| row[column(header, c)].powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Every torque of every row inside `limits`, and the summary agrees.
fn assert_torques_within(header: &[String], rows: &[Vec<f64>], summary: &Value, limits: &[f64]) {
    for (i, limit) in limits.iter().enumerate() {
        let col = column(header, &format!("tau{}_nm", i + 1));
        for (k, r) in rows.iter().enumerate() {
            assert!(
                r[col].is_finite() && r[col].abs() <= *limit,
                "row {k}: tau{} = {} outside ±{limit}",
                i + 1,
                r[col]
            );
        }
    }
    assert_eq!(summary["torques_outside_bound"], 0);
    assert_eq!(
        summary["torques_checked"].as_u64().unwrap(),
        (rows.len() * limits.len()) as u64
    );
}

fn number(summary: &Value, key: &str) -> f64 {
    summary[key].as_f64().unwrap()
}

/// Half a lap (0.63 s) instead of two: enough to see each effect.
const SHORT: (&str, &str) = ("laps = 2.0", "laps = 0.5");

/// The unknown payload: 2 kg, 5 cm along the tip frame's z, a small body.
const PAYLOAD: &str = "\n[plant.payload]\nmass_kg = 2.0\ncom_m = [0.0, 0.0, 0.05]\n\
                       inertia_kg_m2 = [0.002, 0.002, 0.001]\n";

#[test]
fn an_unknown_payload_makes_the_tip_error_larger_and_every_torque_stays_bounded() {
    let env = TestEnv::new("arm-payload");
    for (file, urdf, limits) in ARMS {
        let exact = variant(&env, (file, urdf), "exact.toml", &[SHORT], "");
        let loaded = variant(&env, (file, urdf), "loaded.toml", &[SHORT], PAYLOAD);
        let (_, exact_rows, exact) = sim(&exact, &env.path("exact"));
        let (header, rows, loaded) = sim(&loaded, &env.path("loaded"));
        assert_eq!(rows.len(), exact_rows.len(), "{file}: the run finishes");
        assert_torques_within(&header, &rows, &loaded, limits);
        for key in ["mean_tip_error_mm", "max_tip_error_second_half_mm"] {
            assert!(
                number(&loaded, key) > 2.0 * number(&exact, key),
                "{file}: {key} {} with the payload, {} exact",
                loaded[key],
                exact[key]
            );
        }
        assert!(loaded["tracking_lost_at_s"].is_null(), "{file}: {loaded}");
        // The controller told of the payload tracks as well as exact again
        // once the (heavier) start is over.
        let told = variant(
            &env,
            (file, urdf),
            "told.toml",
            &[SHORT],
            &format!("{PAYLOAD}\n[controller_model.payload]\nmass_kg = 2.0\ncom_m = [0.0, 0.0, 0.05]\ninertia_kg_m2 = [0.002, 0.002, 0.001]\n"),
        );
        let (_, _, told) = sim(&told, &env.path("told"));
        let key = "max_tip_error_second_half_mm";
        assert!(
            number(&told, key) < 0.1 * number(&loaded, key),
            "{file}: {key} {} told, {} not told",
            told[key],
            loaded[key]
        );
    }
}

#[test]
fn identifying_an_unknown_payload_online_lowers_the_tip_error_and_finds_its_mass() {
    let env = TestEnv::new("arm-identify");
    for (file, urdf, limits) in ARMS {
        let loaded = variant(&env, (file, urdf), "loaded.toml", &[SHORT], PAYLOAD);
        let (_, _, off) = sim(&loaded, &env.path("off"));
        let (header, rows, on) = sim_with(&loaded, &env.path("on"), &["--identification", "rls"]);
        assert_torques_within(&header, &rows, &on, limits);
        let key = "mean_tip_error_mm";
        assert!(
            number(&on, key) < 0.7 * number(&off, key),
            "{file}: {key} {} identified, {} not",
            on[key],
            off[key]
        );
        let mass = on["identified_payload"]["mass_kg"].as_f64().unwrap();
        assert!((mass - 2.0).abs() < 0.1, "{file}: identified {mass} kg");
        assert!(off["identified_payload"].is_null(), "{file}: {off}");
    }
}

#[test]
fn a_start_tip_off_the_path_starts_there_and_converges() {
    let env = TestEnv::new("arm-offset");
    for (file, urdf, limits) in ARMS {
        let offset = [0.006, 0.0, -0.008];
        let config = variant(
            &env,
            (file, urdf),
            "offset.toml",
            &[
                ("laps = 2.0", "laps = 1.0"),
                (
                    "qd_rad_s = 0.0",
                    "qd_rad_s = 0.0\ntip_offset_m = [0.006, 0.0, -0.008]",
                ),
            ],
            "",
        );
        let (header, rows, summary) = sim(&config, &env.path("offset"));
        // Row 0: the path's start point (where the unmoved posture has its
        // tip), the tip 1 cm from it by the offset.
        let first = &rows[0];
        let e = tip_error_m(&header, first);
        assert!((e - 0.01).abs() < 1e-9, "{file}: start error {e} m");
        for (axis, o) in ["ex_m", "ey_m", "ez_m"].iter().zip(offset) {
            assert!((first[column(&header, axis)] + o).abs() < 1e-9, "{file}");
        }
        assert_torques_within(&header, &rows, &summary, limits);
        assert!(
            number(&summary, "max_tip_error_second_half_mm") < 0.1,
            "{file}: {summary}"
        );
        // The resolved scenario starts at the posture found.
        let resolved = pointwise(&[
            "scenario",
            "--config",
            config.to_str().unwrap(),
            "--resolved",
            "--json",
        ]);
        assert_success("scenario --resolved --json", &resolved);
        let r: Value = serde_json::from_slice(&resolved.stdout).unwrap();
        let q0: Vec<f64> = r["initial_state"]["q_rad"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        for (i, q) in q0.iter().enumerate() {
            let traced = first[column(&header, &format!("q{}_rad", i + 1))];
            assert!(
                (traced - q).abs() < 1e-12,
                "{file}: q{} {traced} vs {q}",
                i + 1
            );
        }
    }
}

#[test]
fn starting_with_the_path_gives_a_smaller_start_up_error_than_at_rest() {
    let env = TestEnv::new("arm-with-path");
    for (file, urdf, limits) in ARMS {
        let at_rest = variant(
            &env,
            (file, urdf),
            "rest.toml",
            &[SHORT, ("qd_rad_s = 0.0", "motion = \"at-rest\"")],
            "",
        );
        let moving = variant(
            &env,
            (file, urdf),
            "moving.toml",
            &[SHORT, ("qd_rad_s = 0.0", "motion = \"with-path\"")],
            "",
        );
        let (_, rest_rows, rest) = sim(&at_rest, &env.path("rest"));
        let (header, rows, moving) = sim(&moving, &env.path("moving"));
        // At rest: the very start of the file's own run.
        let plain = variant(&env, (file, urdf), "plain.toml", &[SHORT], "");
        let (_, plain_rows, _) = sim(&plain, &env.path("plain"));
        assert_eq!(rest_rows, plain_rows, "{file}: at-rest is the file's start");
        // The joints start moving (the tip at the path's 0.5 m/s).
        let joints = limits.len();
        let rates: f64 = (1..=joints)
            .map(|i| rows[0][column(&header, &format!("qd{i}_rad_s"))].abs())
            .sum();
        assert!(rates > 0.1, "{file}: {rates} rad/s");
        assert_torques_within(&header, &rows, &moving, limits);
        let (r, m) = (
            number(&rest, "max_tip_error_mm"),
            number(&moving, "max_tip_error_mm"),
        );
        assert!(m < 0.5 * r, "{file}: {m} mm with the path, {r} mm at rest");
    }
}

#[test]
fn the_daemons_in_lockstep_run_a_payload_identified_online_and_an_offset_start_as_sim_does() {
    let _turn = take_turn();
    let env = TestEnv::new("arm-model-launch");
    for (file, urdf, _) in ARMS {
        let prefix = format!("prefix = \"{}\"", env.prefix);
        let config = variant(
            &env,
            (file, urdf),
            "launch.toml",
            &[
                SHORT,
                ("prefix = \"\"", &prefix),
                ("clock = \"realtime\"", "clock = \"lockstep\""),
                (
                    "qd_rad_s = 0.0",
                    "tip_offset_m = [0.0, 0.0, 0.01]\nmotion = \"with-path\"",
                ),
            ],
            &format!("{PAYLOAD}\n[identification]\nmethod = \"rls\"\n"),
        );
        let (ipc, offline) = (env.path("ipc"), env.path("offline"));
        run_pointwise(&["launch"], &config, &ipc);
        run_pointwise(&["sim"], &config, &offline);
        let a = std::fs::read(ipc.join("trace.csv")).unwrap();
        assert!(
            a == std::fs::read(offline.join("trace.csv")).unwrap(),
            "{file}: the lockstep trace differs from the offline one"
        );
        assert_eq!(
            read_json(&ipc.join("summary.json"))["torques_outside_bound"],
            0
        );
    }
}

/// A bad variant: text replaced, text appended, the field its error names.
type BadCase<'a> = (&'a [(&'a str, &'a str)], &'a str, &'a str);

#[test]
fn bad_payloads_scales_and_offsets_are_refused_with_one_line_naming_the_field() {
    let env = TestEnv::new("arm-model-bad");
    let out = env.path("out");
    let arm = (ARMS[0].0, ARMS[0].1);
    let cases: [BadCase; 9] = [
        (
            &[],
            "\n[identification]\nmethod = \"rls\"\npayload_radius_m = 0.0\n",
            "identification.payload_radius_m",
        ),
        (
            &[],
            "\n[identification]\nmethod = \"kalman\"\n",
            "(method = \"kalman\"): unknown variant `kalman`, expected `off` or `rls`",
        ),
        (
            &[],
            "\n[plant.payload]\nmass_kg = 2.0\ninertia_kg_m2 = [0.1, 0.1, 0.3]\n",
            "plant.payload.inertia_kg_m2",
        ),
        (
            &[],
            "\n[plant.payload]\nmass_kg = -2.0\n",
            "plant.payload.mass_kg",
        ),
        (
            &[],
            "\n[controller_model.payload]\nmass_kg = 1.0\ninertia_kg_m2 = [0.1, 0.0, 0.0, -0.1, 0.0, 0.1]\n",
            "controller_model.payload.inertia_kg_m2",
        ),
        (
            &[(
                "link_mass_scale = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]",
                "link_mass_scale = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.0]",
            )],
            "",
            "controller_model.link_mass_scale[6]",
        ),
        (
            &[(
                "link_inertia_scale = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]",
                "link_inertia_scale = [1.0, 1.0]",
            )],
            "",
            "controller_model.link_inertia_scale",
        ),
        (
            &[("qd_rad_s = 0.0", "tip_offset_m = [0.0, 0.0, 2.0]")],
            "",
            "start.tip_offset_m",
        ),
        (
            &[("qd_rad_s = 0.0", "qd_rad_s = 0.1\nmotion = \"with-path\"")],
            "",
            "start.motion",
        ),
    ];
    for (k, (replace, append, needle)) in cases.iter().enumerate() {
        let config = variant(&env, arm, &format!("bad{k}.toml"), replace, append);
        let run = pointwise(&[
            "sim",
            "--config",
            config.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(!run.status.success(), "{needle}: succeeded");
        assert!(stderr.contains(needle), "{needle}: {stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "{needle}: {stderr}");
    }
}

/// The torques (`tau{i}_nm`): largest change per period per joint.
fn torque_steps(header: &[String], rows: &[Vec<f64>]) -> Vec<f64> {
    peaks(header, rows, |i| format!("tau{i}_nm"))
        .iter()
        .map(|p| p.1)
        .collect()
}

#[test]
fn pd_optimal_rate_rows_hold_their_limits_and_feasible_horizon_runs_on_both_arms() {
    let env = TestEnv::new("arm-pd-rows");
    // Per arm: the start (the UR5's 2 cm off the path, so that joint 3
    // overshoots; the Panda's joint 2 overshoots from its ready posture),
    // the joint whose rate is limited and the limit (rad/s) — above what
    // the path itself needs, below the start-up overshoot.
    let cases = [
        (ARMS[0], ("qd_rad_s = 0.0", "qd_rad_s = 0.0"), 1, "1.6", 1.6),
        (
            ARMS[1],
            (
                "qd_rad_s = 0.0",
                "qd_rad_s = 0.0\ntip_offset_m = [0.0, 0.0, -0.02]",
            ),
            2,
            "[10.0, 10.0, 1.0, 10.0, 10.0, 10.0]",
            1.0,
        ),
    ];
    let horizon = ("horizon_s = 0.005", "horizon_s = 0.005");
    for ((file, urdf, limits), start, joint, rows_key, limit) in cases {
        let arm = (file, urdf);
        let free = variant(&env, arm, "free.toml", &[SHORT, start], "");
        let (header, rows, _) = sim(&free, &env.path("free"));
        let free_rate = rate_peaks(&header, &rows)[joint];
        let free_step = torque_steps(&header, &rows)
            .iter()
            .copied()
            .fold(0.0, f64::max);
        assert!(
            free_rate > 1.1 * limit,
            "{file}: joint {} peaks at {free_rate}",
            joint + 1
        );
        assert!(
            free_step > 40.0,
            "{file}: torque steps up to {free_step} N·m"
        );

        let velocity_row = format!("horizon_s = 0.005\njoint_velocity_limit_rad_s = {rows_key}");
        let config = variant(
            &env,
            arm,
            "velocity.toml",
            &[SHORT, start, (horizon.0, &velocity_row)],
            "",
        );
        let (header, rows, summary) = sim(&config, &env.path("velocity"));
        assert_torques_within(&header, &rows, &summary, limits);
        let rate = rate_peaks(&header, &rows)[joint];
        // The rows limit the rate one period ahead by the controller's
        // (here exact) model, integrated by Euler: the plant's RK4 lands
        // within a fraction of a per cent of it.
        assert!(
            rate <= limit * 1.002,
            "{file}: joint {} at {rate} rad/s",
            joint + 1
        );
        assert!(summary["tracking_lost_at_s"].is_null(), "{file}: {summary}");

        let rate_row = "horizon_s = 0.005\ntorque_rate_limit_nm_s = 20000.0";
        let config = variant(
            &env,
            arm,
            "rate.toml",
            &[SHORT, start, (horizon.0, rate_row)],
            "",
        );
        let (header, rows, summary) = sim(&config, &env.path("rate"));
        assert_torques_within(&header, &rows, &summary, limits);
        // Every step whose QP was solved changes each torque by at most
        // 20 N·m (one 1 ms period at 20 000 N·m/s), to the solver's
        // tolerance; a step at the sweep cap or infeasible may not (a few
        // during the start-up).
        let status = column(&header, "qp_status");
        let solved: Vec<bool> = rows.iter().map(|r| r[status] == 1.0).collect();
        let unsolved = solved.iter().filter(|s| !**s).count();
        assert!(
            unsolved * 20 <= rows.len(),
            "{file}: {unsolved} of {} QPs not solved",
            rows.len()
        );
        for i in 0..limits.len() {
            let c = column(&header, &format!("tau{}_nm", i + 1));
            for k in 1..rows.len() {
                let step = (rows[k][c] - rows[k - 1][c]).abs();
                assert!(
                    !solved[k] || step <= 20.0 + 1e-4,
                    "{file}: row {k}: tau{} steps by {step} N·m",
                    i + 1
                );
            }
        }
        assert!(summary["tracking_lost_at_s"].is_null(), "{file}: {summary}");

        let target = ("target = \"horizon\"", "target = \"feasible-horizon\"");
        let config = variant(&env, arm, "feasible.toml", &[SHORT, start, target], "");
        let (header, rows, summary) = sim(&config, &env.path("feasible"));
        assert_torques_within(&header, &rows, &summary, limits);
        assert!(summary["tracking_lost_at_s"].is_null(), "{file}: {summary}");
        assert!(
            number(&summary, "max_tip_error_second_half_mm") < 0.01,
            "{file}: {summary}"
        );
        let kv = column(&header, "kv1_per_s");
        assert!(rows.iter().any(|r| r[kv] > 0.0), "{file}: no feedback");
    }
}
