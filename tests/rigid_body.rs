//! pointwise's rigid-body algorithms against Pinocchio and MuJoCo on the
//! Franka Panda and the UR5 (and the SCARA against Pinocchio: MuJoCo refuses
//! its ideal rods, whose moment about their own axis is zero), on 1000
//! random states each: `examples/crosscheck/rigid_body.py` fails above a
//! relative difference of 1e-9, and above 1e-8 for the derivatives of
//! forward dynamics against Pinocchio's `computeABADerivatives` (∂q̈/∂q,
//! ∂q̈/∂q̇, M⁻¹).
//!
//! Needs `python3` with the PyPI packages `pin` and `mujoco`. Without them
//! the test says so and passes, unless `POINTWISE_REQUIRE_CROSSCHECKS=1`
//! (set by `.ci/run`, which installs them) makes a missing engine a failure.

mod common;

use common::*;
use std::process::Command;

/// `None` when python3 can import both engines, else why not.
fn engines_missing() -> Option<String> {
    python_imports_missing("pinocchio, mujoco")
}

fn crosscheck(urdf: &str, tip: &str, engines: &str) {
    if let Some(why) = engines_missing() {
        let required = std::env::var("POINTWISE_REQUIRE_CROSSCHECKS").is_ok_and(|v| v == "1");
        assert!(!required, "POINTWISE_REQUIRE_CROSSCHECKS=1 but: {why}");
        eprintln!("SKIPPED: needs python3 with `pip install pin mujoco` ({why})");
        return;
    }
    let root = env!("CARGO_MANIFEST_DIR");
    let out = Command::new("python3")
        .arg(format!("{root}/examples/crosscheck/rigid_body.py"))
        .arg("--pointwise")
        .arg(pointwise_bin())
        .args(["--urdf", &format!("{root}/{urdf}"), "--tip", tip])
        .args(["--states", "1000", "--engines", engines])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    eprintln!("{stdout}");
    assert!(
        out.status.success(),
        "{urdf}: differences beyond 1e-9 (1e-8 for the derivatives):\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Every quantity was compared, by every engine asked for.
    for engine in engines.split(',') {
        let lines = stdout
            .lines()
            .filter(|l| l.trim_start().starts_with(engine));
        assert!(
            lines.count() >= 6,
            "{engine} compared too little:\n{stdout}"
        );
    }
    if engines.contains("pinocchio") {
        for quantity in ["forward dynamics", "ddq/dq", "ddq/dv", "ddq/dtau (Minv)"] {
            assert!(
                stdout.lines().any(|l| l
                    .trim_start()
                    .starts_with(&format!("pinocchio {quantity} "))),
                "{quantity} was not compared with Pinocchio:\n{stdout}"
            );
        }
    }
}

#[test]
fn the_panda_matches_pinocchio_and_mujoco() {
    crosscheck(
        "config/robots/panda/panda.urdf",
        "panda_hand_tcp",
        "pinocchio,mujoco",
    );
}

#[test]
fn the_ur5_matches_pinocchio_and_mujoco() {
    crosscheck(
        "config/robots/ur5/ur5_robot.urdf",
        "tool0",
        "pinocchio,mujoco",
    );
}

#[test]
fn the_scara_urdf_matches_pinocchio() {
    crosscheck("config/scara.urdf", "tip", "pinocchio");
}

#[test]
fn bad_input_to_the_dynamics_command_gives_one_error_line() {
    let env = TestEnv::new("dynamics-bad");
    let fork = env.path("fork.urdf");
    std::fs::write(
        &fork,
        "<robot name=\"r\"><link name=\"a\"/><link name=\"b\"/><link name=\"c\"/>\
         <joint name=\"j1\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/>\
         <limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint>\
         <joint name=\"j2\" type=\"floating\"><parent link=\"a\"/><child link=\"c\"/></joint></robot>",
    )
    .unwrap();
    let panda = format!(
        "{}/config/robots/panda/panda.urdf",
        env!("CARGO_MANIFEST_DIR")
    );
    let fork = fork.to_string_lossy().into_owned();
    for (args, code, needle) in [
        (vec!["--urdf", "/nonexistent.urdf"], 1, "/nonexistent.urdf"),
        (vec!["--urdf", &fork], 1, "name the tip link"),
        (vec!["--urdf", &fork, "--tip", "c"], 1, "floating"),
        (vec!["--urdf", &panda, "--tip", "nowhere"], 1, "\"nowhere\""),
        (vec!["--urdf", &panda, "--gravity", "0,0"], 2, "--gravity"),
        (
            vec!["--urdf", &panda, "--gravity", "0,0,nan"],
            2,
            "--gravity",
        ),
        (vec!["--urdf", &panda, "--random", "-1"], 2, "--random"),
    ] {
        let out = Command::new(pointwise_bin())
            .arg("dynamics")
            .args(&args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(code), "{args:?}: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "{args:?}: {stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
    }
}
