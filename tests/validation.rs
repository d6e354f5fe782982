//! Scenarios refused before anything starts, from the outside.
//!
//! * URDF validation: a Panda whose link has two parents (which used to make
//!   `check`, `sim` and `dynamics` hang while memory grew) and a Panda
//!   without `<inertial>` elements (which used to run, NaN from the first
//!   step, and report 0 mm) are refused by every command that reads a URDF,
//!   with one line naming the link or joint, exit 1.
//! * A property test: 520 mutations of the Panda's and the UR5's URDFs
//!   (an element deleted or duplicated, a joint re-parented, a number set to
//!   NaN, negated, made huge or zero) through the library entry points the
//!   commands use — the arm loaded and its dynamics evaluated at a few
//!   states as `dynamics` does, the arm scenario validated and run for 50
//!   steps as `check` and `sim` do — each in a thread with a 2 s deadline:
//!   a typed error of one line, or finite numbers; never a hang, a panic or
//!   a NaN. Then 40 of them through the real binaries (`check`, `dynamics
//!   --urdf`, and every third through `sim`), 2 s each: exit 0, or one line.
//! * Reach: a Panda circle beyond the arm's reach, a joint path beyond a
//!   limit and a SCARA circle through the hole of its annulus are refused by
//!   every command that reads a scenario, naming the first such point.

mod common;

use common::{panda_config, plant_bin, pointwise_bin, set_line, Daemon, TestEnv};
use nalgebra::{SVector, Vector3};
use pointwise::config::ArmScenario;
use pointwise::rng::SplitMix64;
use pointwise::urdf::{load_arm, Arm};
use proptest::prelude::*;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;

const PANDA_URDF: &str = include_str!("../config/robots/panda/panda.urdf");
const UR5_URDF: &str = include_str!("../config/robots/ur5/ur5_robot.urdf");

/// How long one command, or one library case, may take.
const DEADLINE: Duration = Duration::from_secs(2);

/// One of the two arms the mutations start from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Robot {
    Panda,
    Ur5,
}

impl Robot {
    fn urdf(self) -> &'static str {
        match self {
            Self::Panda => PANDA_URDF,
            Self::Ur5 => UR5_URDF,
        }
    }

    fn tip(self) -> &'static str {
        match self {
            Self::Panda => "panda_hand_tcp",
            Self::Ur5 => "tool0",
        }
    }

    fn name(self) -> &'static str {
        match self {
            Self::Panda => "panda",
            Self::Ur5 => "ur5",
        }
    }

    /// Writes the URDF `urdf` and an arm scenario on it (a 50 ms run of
    /// config/panda.toml's circle, or of a UR5 version of it) into the
    /// test's directory as `<stem>.urdf` and `<stem>.toml`; returns both
    /// paths.
    fn write(self, env: &TestEnv, stem: &str, urdf: &str) -> (PathBuf, PathBuf) {
        let urdf_path = env.path(&format!("{stem}.urdf"));
        std::fs::write(&urdf_path, urdf).unwrap();
        let mut text = std::fs::read_to_string(panda_config(env, "lockstep")).unwrap();
        text = set_line(
            &text,
            "urdf = ",
            &format!("{:?}", urdf_path.display().to_string()),
        );
        text = set_line(&text, "plant_step_s = ", "0.0001\nduration_s = 0.05");
        if self == Self::Ur5 {
            text = set_line(&text, "name = ", "\"ur5\"");
            text = set_line(&text, "tip = ", "\"tool0\"");
            text = set_line(
                &text,
                "torque_max_nm = ",
                "[150.0, 150.0, 150.0, 28.0, 28.0, 28.0]",
            );
            text = set_line(&text, "normal = ", "[0.0, 0.0, 1.0]");
            text = set_line(&text, "start_direction = ", "[1.0, 0.0, 0.0]");
            text = set_line(
                &text,
                "q_rad = ",
                "[0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]",
            );
        }
        let config = env.path(&format!("{stem}.toml"));
        std::fs::write(&config, text).unwrap();
        (urdf_path, config)
    }
}

/// A value a mutated number takes.
#[derive(Debug, Clone, Copy)]
enum Value {
    Nan,
    Negative,
    Huge,
    Absurd,
    Zero,
}

/// One change to a URDF's text; indices wrap around the counts found.
#[derive(Debug, Clone, Copy)]
enum Mutation {
    /// Removes the element at this index (every element in document order,
    /// `<robot>` aside).
    Delete(usize),
    /// Writes that element twice.
    Duplicate(usize),
    /// Hangs the joint at the first index from the link at the second.
    Reparent(usize, usize),
    /// Sets the number at this index (every number of every attribute).
    Number(usize, Value),
}

/// Byte ranges of every element inside `<robot>`, in document order (a
/// URDF never nests an element in one of its own name).
fn elements(text: &str) -> Vec<Range<usize>> {
    let mut spans = Vec::new();
    let mut at = 0;
    while let Some(i) = text[at..].find('<') {
        let start = at + i;
        at = start + 1;
        let rest = &text[start + 1..];
        if rest.starts_with(['/', '!', '?']) {
            continue;
        }
        let name = &rest[..rest
            .find(|c: char| c.is_whitespace() || c == '>' || c == '/')
            .unwrap()];
        if name == "robot" {
            continue;
        }
        let tag_end = start + 1 + rest.find('>').unwrap() + 1;
        let end = if text[..tag_end].ends_with("/>") {
            tag_end
        } else {
            let close = format!("</{name}>");
            tag_end + text[tag_end..].find(&close).unwrap() + close.len()
        };
        spans.push(start..end);
    }
    spans
}

/// Byte ranges of the values of every attribute `attribute="..."`.
fn attribute_values(text: &str, attribute: &str) -> Vec<Range<usize>> {
    let key = format!("{attribute}=\"");
    text.match_indices(&key)
        .map(|(i, _)| {
            let start = i + key.len();
            start..start + text[start..].find('"').unwrap()
        })
        .collect()
}

/// Byte ranges of every number of every numeric attribute.
fn numbers(text: &str) -> Vec<Range<usize>> {
    let mut spans = Vec::new();
    let mut at = 0;
    while let Some(i) = text[at..].find("=\"") {
        let start = at + i + 2;
        let end = start + text[start..].find('"').unwrap();
        let value = &text[start..end];
        if value.split_whitespace().all(|t| t.parse::<f64>().is_ok()) {
            let mut offset = start;
            for token in value.split_whitespace() {
                let from = offset + text[offset..].find(token).unwrap();
                spans.push(from..from + token.len());
                offset = from + token.len();
            }
        }
        at = end + 1;
    }
    spans
}

impl Mutation {
    /// What the change does to `text`: the first line that differs, before and after.
    fn describe(self, text: &str) -> String {
        let after = self.apply(text);
        let changed = text.lines().zip(after.lines()).find(|(a, b)| a != b);
        match changed {
            Some((a, b)) => format!("{self:?}: {:?} → {:?}", a.trim(), b.trim()),
            None => format!("{self:?} (at the end)"),
        }
    }

    /// The text with this change made.
    fn apply(self, text: &str) -> String {
        let mut out = text.to_string();
        match self {
            Self::Delete(i) => {
                let spans = elements(text);
                out.replace_range(spans[i % spans.len()].clone(), "");
            }
            Self::Duplicate(i) => {
                let spans = elements(text);
                let span = spans[i % spans.len()].clone();
                out.insert_str(span.end, &text[span]);
            }
            Self::Reparent(joint, link) => {
                let parents: Vec<_> = attribute_values(text, "link")
                    .into_iter()
                    .filter(|r| text[..r.start].ends_with("<parent link=\""))
                    .collect();
                let links: Vec<String> = elements(text)
                    .into_iter()
                    .filter(|r| text[r.start..].starts_with("<link "))
                    .map(|r| {
                        let name = attribute_values(&text[r.clone()], "name").remove(0);
                        text[r][name].to_string()
                    })
                    .collect();
                out.replace_range(
                    parents[joint % parents.len()].clone(),
                    &links[link % links.len()],
                );
            }
            Self::Number(i, value) => {
                let spans = numbers(text);
                let span = spans[i % spans.len()].clone();
                let old = &text[span.clone()];
                let new = match value {
                    Value::Nan => "NaN".to_string(),
                    Value::Negative => match old.strip_prefix('-') {
                        Some(positive) => positive.to_string(),
                        None => format!("-{old}"),
                    },
                    Value::Huge => "1e9".to_string(),
                    Value::Absurd => "1e300".to_string(),
                    Value::Zero => "0".to_string(),
                };
                out.replace_range(span, &new);
            }
        }
        out
    }
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let value = prop_oneof![
        Just(Value::Nan),
        Just(Value::Negative),
        Just(Value::Huge),
        Just(Value::Absurd),
        Just(Value::Zero),
    ];
    prop_oneof![
        1 => any::<usize>().prop_map(Mutation::Delete),
        1 => any::<usize>().prop_map(Mutation::Duplicate),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(j, l)| Mutation::Reparent(j, l)),
        // Most of a URDF is numbers: most mutations are, too.
        3 => (any::<usize>(), value).prop_map(|(i, v)| Mutation::Number(i, v)),
    ]
}

/// Runs `case` in a thread and returns what it returns; a panic is an
/// error. A case that does not return by the deadline ends the whole test
/// process at once, naming `what`: the thread cannot be stopped, and a hang
/// of this kind eats memory.
fn within_deadline(
    what: String,
    case: impl FnOnce() -> Result<(), String> + Send + 'static,
) -> Result<(), String> {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(std::panic::catch_unwind(std::panic::AssertUnwindSafe(case)));
    });
    match rx.recv_timeout(DEADLINE) {
        Ok(Ok(result)) => result,
        Ok(Err(_)) => Err(format!("{what}: panicked")),
        Err(_) => {
            eprintln!("{what}: no answer within {DEADLINE:?}");
            std::process::exit(1);
        }
    }
}

/// A refusal's text must be one line.
fn one_line(what: &str, error: &dyn std::fmt::Display) -> Result<(), String> {
    let text = error.to_string();
    if text.is_empty() || text.contains('\n') {
        return Err(format!("{what}: the error is not one line: {text:?}"));
    }
    Ok(())
}

fn finite<'a>(what: &str, values: impl IntoIterator<Item = &'a f64>) -> Result<(), String> {
    match values.into_iter().find(|v| !v.is_finite()) {
        Some(v) => Err(format!("{what} is {v}")),
        None => Ok(()),
    }
}

/// What `pointwise dynamics` computes, at a few states within the limits:
/// every number finite, and forward dynamics defined.
fn evaluate<const N: usize>(arm: &Arm) -> Result<(), String> {
    let chain = match arm.chain::<N>(Vector3::new(0.0, 0.0, -9.81)) {
        Ok(chain) => chain,
        Err(e) => return one_line("chain", &e),
    };
    let mut rng = SplitMix64::new(5);
    for _ in 0..4 {
        let q = SVector::<f64, N>::from_fn(|i, _| {
            let (lo, hi) = arm.joints[i].limits.position.unwrap_or((-3.0, 3.0));
            rng.uniform(lo, hi)
        });
        let qd = SVector::<f64, N>::from_fn(|_, _| rng.uniform(-1.0, 1.0));
        finite("M", chain.mass_matrix(&q).iter())?;
        finite("h", chain.bias(&q, &qd).iter())?;
        finite("tip", chain.tip_position(&q).iter())?;
        finite("J", chain.tip_jacobian(&q).0.iter())?;
        let qdd = chain
            .forward_dynamics(&q, &qd, &SVector::zeros())
            .ok_or("the mass matrix is singular")?;
        finite("qdd", qdd.iter())?;
    }
    Ok(())
}

/// The library side of one mutated robot: the `dynamics` command's load and
/// evaluation, and the arm scenario's validation and a 50-step run.
fn library_case(urdf: PathBuf, config: PathBuf, tip: &'static str) -> Result<(), String> {
    match load_arm(&urdf, Some(tip)) {
        Err(e) => one_line("load_arm", &e)?,
        Ok(arm) => match arm.joints.len() {
            1 => evaluate::<1>(&arm)?,
            2 => evaluate::<2>(&arm)?,
            3 => evaluate::<3>(&arm)?,
            4 => evaluate::<4>(&arm)?,
            5 => evaluate::<5>(&arm)?,
            6 => evaluate::<6>(&arm)?,
            7 => evaluate::<7>(&arm)?,
            8 => evaluate::<8>(&arm)?,
            _ => {} // `dynamics` refuses it by its count
        },
    }
    let scenario = match ArmScenario::load(&config) {
        Ok(s) => s,
        Err(e) => return one_line("scenario", &e),
    };
    let record = match pointwise::sim::run_arm_offline(&scenario) {
        Ok(r) => r,
        Err(e) => return one_line("run", &e),
    };
    let s = &record.summary;
    finite(
        "the run's tip error",
        [s.max_tip_error_mm, s.mean_tip_error_mm].iter(),
    )?;
    for row in &record.rows {
        finite("a state", row.q_rad.iter().chain(&row.qd_rad_s))?;
        finite("a torque", row.tau_nm.iter())?;
    }
    if s.torques_outside_bound > 0 {
        return Err(format!(
            "{} torques outside the bound",
            s.torques_outside_bound
        ));
    }
    Ok(())
}

fn check_library(robot: Robot, mutation: Mutation, env: &TestEnv) -> Result<(), String> {
    let urdf = mutation.apply(robot.urdf());
    let (urdf, config) = robot.write(env, robot.name(), &urdf);
    let what = format!("{robot:?} {}", mutation.describe(robot.urdf()));
    within_deadline(what.clone(), move || {
        library_case(urdf, config, robot.tip())
    })
    .map_err(|e| format!("{what}: {e}"))
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 260,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn mutated_panda_urdfs_give_one_error_line_or_finite_numbers(m in mutation()) {
        let env = TestEnv::new("mutate-panda");
        check_library(Robot::Panda, m, &env).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn mutated_ur5_urdfs_give_one_error_line_or_finite_numbers(m in mutation()) {
        let env = TestEnv::new("mutate-ur5");
        check_library(Robot::Ur5, m, &env).map_err(TestCaseError::fail)?;
    }
}

/// Runs a command to its end (at most [`DEADLINE`]).
fn run(name: &'static str, cmd: &mut Command) -> Output {
    Daemon::spawn(name, cmd).wait(DEADLINE)
}

/// A command's end as the mutation test allows it: exit 0 with no NaN in
/// its output, exit 1 with one `error:` line, or (a run that lost its path)
/// exit 3 with one `warning: tracking lost` line.
fn assert_one_outcome(what: &str, out: &Output) {
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = stderr.lines().collect();
    let fine = match out.status.code() {
        Some(0) => !stdout.contains("NaN") && !stdout.contains("null"),
        Some(1) => lines.len() == 1 && lines[0].starts_with("error: "),
        Some(3) => lines.len() == 1 && lines[0].starts_with("warning: tracking lost"),
        _ => false,
    };
    assert!(
        fine,
        "{what}: {}\nstdout: {}\nstderr: {stderr}",
        out.status,
        stdout.chars().take(300).collect::<String>()
    );
}

#[test]
fn forty_mutated_urdfs_through_the_binaries_end_within_two_seconds_with_one_outcome() {
    let env = TestEnv::new("mutate-bin");
    let mut rng = SplitMix64::new(23);
    let mut pick = || rng.uniform(0.0, 1e9) as usize;
    for case in 0..40 {
        let robot = if case % 2 == 0 {
            Robot::Panda
        } else {
            Robot::Ur5
        };
        let value = [
            Value::Nan,
            Value::Negative,
            Value::Huge,
            Value::Absurd,
            Value::Zero,
        ][case % 5];
        let mutation = match case % 8 {
            0 => Mutation::Delete(pick()),
            1 => Mutation::Duplicate(pick()),
            2 => Mutation::Reparent(pick(), pick()),
            _ => Mutation::Number(pick(), value),
        };
        let (urdf, config) =
            robot.write(&env, &format!("case{case}"), &mutation.apply(robot.urdf()));
        let what = format!("{robot:?} {}", mutation.describe(robot.urdf()));
        let check = run(
            "pointwise check",
            Command::new(pointwise_bin())
                .arg("check")
                .arg("--config")
                .arg(&config),
        );
        assert_one_outcome(&format!("check, {what}"), &check);
        let dynamics = run(
            "pointwise dynamics",
            Command::new(pointwise_bin())
                .args(["dynamics", "--random", "3", "--tip", robot.tip(), "--urdf"])
                .arg(&urdf),
        );
        assert_one_outcome(&format!("dynamics, {what}"), &dynamics);
        if case % 3 == 0 {
            let sim = run(
                "pointwise sim",
                Command::new(pointwise_bin())
                    .arg("sim")
                    .arg("--config")
                    .arg(&config),
            );
            assert_one_outcome(&format!("sim, {what}"), &sim);
        }
    }
}

/// Every command that reads a scenario (and, with `urdf`, `dynamics` on
/// the URDF and its tip) refuses `config` within [`DEADLINE`]: exit 1 and
/// one stderr line holding every one of `needles`.
fn refused_by_every_command(config: &Path, urdf: Option<(&Path, &str)>, needles: &[&str]) {
    let mut commands: Vec<(&'static str, Command)> = Vec::new();
    for sub in ["check", "sim", "scenario", "controller", "launch"] {
        let mut cmd = Command::new(pointwise_bin());
        cmd.arg(sub).arg("--config").arg(config);
        if sub == "launch" {
            cmd.args(["--clock", "lockstep"]);
        }
        commands.push((sub, cmd));
    }
    let mut plant = Command::new(plant_bin());
    plant.arg("--config").arg(config);
    commands.push(("plant-sim", plant));
    if let Some((urdf, tip)) = urdf {
        let mut cmd = Command::new(pointwise_bin());
        cmd.args(["dynamics", "--tip", tip, "--urdf"]).arg(urdf);
        commands.push(("dynamics", cmd));
    }
    for (name, mut cmd) in commands {
        let out = run(name, &mut cmd);
        let stderr = String::from_utf8_lossy(&out.stderr);
        let lines: Vec<&str> = stderr.lines().collect();
        assert_eq!(out.status.code(), Some(1), "{name}: {stderr}");
        assert_eq!(lines.len(), 1, "{name}: {stderr}");
        for needle in needles {
            assert!(
                lines[0].contains(needle),
                "{name}: {needle:?} not in {stderr}"
            );
        }
    }
}

#[test]
fn a_link_with_two_parents_is_refused_by_every_command_instead_of_hanging() {
    let env = TestEnv::new("urdf-two-parents");
    // Link 7 holds link 3 as well: a loop through two parents of link 3.
    let urdf = PANDA_URDF.replace(
        "</robot>",
        "<joint name=\"back\" type=\"fixed\"><parent link=\"panda_link7\"/>\
         <child link=\"panda_link3\"/></joint></robot>",
    );
    let (urdf, config) = Robot::Panda.write(&env, "two-parents", &urdf);
    refused_by_every_command(
        &config,
        Some((&urdf, "panda_hand_tcp")),
        &["link \"panda_link3\" is the child of two joints (\"panda_joint3\" and \"back\")"],
    );
    // Re-parented into its own subtree: a loop with one parent each.
    let urdf = PANDA_URDF.replacen(
        "<parent link=\"panda_link2\" />",
        "<parent link=\"panda_link6\" />",
        1,
    );
    let (urdf, config) = Robot::Panda.write(&env, "loop", &urdf);
    refused_by_every_command(
        &config,
        Some((&urdf, "panda_hand_tcp")),
        &["the joints form a loop (\"panda_link3\" → \"panda_link4\""],
    );
}

#[test]
fn a_urdf_without_inertials_is_refused_by_every_command_instead_of_running_nan() {
    let env = TestEnv::new("urdf-no-inertials");
    let mut urdf = PANDA_URDF.to_string();
    while let Some(start) = urdf.find("<inertial>") {
        let end = urdf.find("</inertial>").unwrap() + "</inertial>".len();
        urdf.replace_range(start..end, "");
    }
    let (urdf, config) = Robot::Panda.write(&env, "no-inertials", &urdf);
    refused_by_every_command(
        &config,
        Some((&urdf, "panda_hand_tcp")),
        &["joint \"panda_joint1\" moves link \"panda_link1\": the link has no mass"],
    );
}

#[test]
fn paths_beyond_the_arm_s_reach_or_limits_are_refused_by_every_command_naming_the_point() {
    let env = TestEnv::new("reach");
    let panda = std::fs::read_to_string(panda_config(&env, "lockstep")).unwrap();
    // The Panda's circle, 1.5 m in radius: it leaves the ~1.09 m sphere.
    let far = env.path("far.toml");
    std::fs::write(&far, set_line(&panda, "radius_m = ", "1.5")).unwrap();
    refused_by_every_command(
        &far,
        None,
        &[
            "path: at t = ",
            " s the point (",
            ") m is ",
            "beyond the arm's reach of 1.0897 m",
        ],
    );
    // A joint quintic to q4 = 0.5 rad, beyond the URDF's -0.0698.
    let (path, law) = (panda.find("[path]").unwrap(), panda.find("[law]").unwrap());
    let joint = format!(
        "{}[path]\nkind = \"joint-quintic\"\nend_rad = [0.0, -0.785, 0.0, 0.5, 0.0, 1.571, 0.785]\n\
         duration_s = 1.0\n\n{}",
        &panda[..path],
        &panda[law..]
    )
    .replace("kind = \"tip-position\"", "kind = \"joint\"");
    let joint_path = env.path("joint.toml");
    std::fs::write(&joint_path, joint).unwrap();
    refused_by_every_command(
        &joint_path,
        None,
        &[
            "joint 4 (panda_joint4) would be at",
            "outside its URDF limits [-3.0718, -0.0698] rad",
        ],
    );
    // The SCARA of config/scara.urdf on its planar task, a circle passing
    // 0.05 m from its shoulder: inside |l1 - l2| = 0.1 m.
    let scara = env.path("scara.toml");
    std::fs::write(
        &scara,
        format!(
            "[robot]\nname = \"scara-arm\"\nurdf = {:?}\ntip = \"tip\"\ngravity_m_s2 = [0.0, 0.0, 0.0]\n\
             [limits]\ntorque_max_nm = [4.0, 2.0]\n[task]\nkind = \"planar-tip\"\n\
             [path]\nkind = \"circle\"\ncenter_m = [0.175, 0.0, 0.0]\nradius_m = 0.125\nspeed_m_s = 0.1902\nlaps = 1.0\n\
             normal = [0.0, 0.0, 1.0]\nstart_direction = [1.0, 0.0, 0.0]\n\
             [start]\nq_rad = [-1.0, 2.0]\n[ipc]\nprefix = {:?}\nclock = \"lockstep\"\n\
             [realtime]\nfifo_priority = 0\nlock_memory = false\n",
            Path::new(env!("CARGO_MANIFEST_DIR")).join("config/scara.urdf").display().to_string(),
            env.prefix
        ),
    )
    .unwrap();
    refused_by_every_command(
        &scara,
        None,
        &["from joint shoulder's axis at (0.0000, 0.0000) m, outside the arm's reach [0.1000, 0.7000] m"],
    );
}
