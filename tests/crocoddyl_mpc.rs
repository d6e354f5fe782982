//! pointwise's arm MPC against crocoddyl's box-FDDP MPC on the Panda's
//! circle (issue 25), a short run: `examples/crosscheck/crocoddyl_mpc.py
//! --laps 0.1` runs both in closed loop on the same RK4 plant and the same
//! task, and this test holds its checks and the comparison's direction:
//!
//! * the script's circle is the desired path in pointwise's own trace (to
//!   1e-12 m), and its plant fed pointwise's torques reproduces pointwise's
//!   tip path (to 1e-8 m): the two MPCs really face the same problem;
//! * both runs stay finite; pointwise's mean tip error is no worse than
//!   crocoddyl's at the same horizon (on this start-up-heavy short run
//!   crocoddyl's is about 1.3 times pointwise's; over two laps 2.2 times);
//! * the solve times are printed, not asserted (shared machines).
//!
//! Needs a Python with crocoddyl 3.2.1 and pin 4.0.0 named by
//! `CROCODDYL_PYTHON` (`.ci/run` makes that virtual environment). Without
//! it the test says so and passes, unless `POINTWISE_REQUIRE_CROSSCHECKS=1`.

mod common;

use common::*;
use std::process::Command;

#[test]
fn pointwise_mpc_is_no_worse_than_crocoddyl_on_a_short_panda_run() {
    let Ok(python) = std::env::var("CROCODDYL_PYTHON") else {
        let required = std::env::var("POINTWISE_REQUIRE_CROSSCHECKS").is_ok_and(|v| v == "1");
        assert!(
            !required,
            "POINTWISE_REQUIRE_CROSSCHECKS=1 but CROCODDYL_PYTHON is not set"
        );
        eprintln!(
            "SKIPPED: set CROCODDYL_PYTHON to a Python with crocoddyl==3.2.1 pin==4.0.0 \
             (see examples/crosscheck/crocoddyl_mpc.py)"
        );
        return;
    };
    let env = TestEnv::new("crocoddyl-mpc");
    let report = env.path("report.json");
    let root = env!("CARGO_MANIFEST_DIR");
    let out = Command::new(&python)
        .arg(format!("{root}/examples/crosscheck/crocoddyl_mpc.py"))
        .arg("--pointwise")
        .arg(pointwise_bin())
        .args(["--laps", "0.1", "--json"])
        .arg(&report)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    eprintln!("{stdout}");
    assert!(
        out.status.success(),
        "the comparison failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let figure = |run: &str, key: &str| {
        json[run][key]
            .as_f64()
            .unwrap_or_else(|| panic!("{run}.{key} missing or not a number in {json}"))
    };
    let check = |key: &str| json["checks"][key].as_f64().unwrap();
    assert!(
        check("desired_path_max_difference_m") < 1e-12,
        "the script's circle is not pointwise's: {}",
        json["checks"]
    );
    assert!(
        check("replay_max_tip_difference_m") < 1e-8,
        "the script's plant does not reproduce pointwise's: {}",
        json["checks"]
    );
    let pointwise_mean = figure("pointwise", "mean_tip_error_mm");
    let crocoddyl_mean = figure("crocoddyl", "mean_tip_error_mm");
    for (run, v) in [("pointwise", pointwise_mean), ("crocoddyl", crocoddyl_mean)] {
        assert!(v.is_finite() && v > 0.0, "{run}'s mean tip error is {v}");
    }
    assert!(
        pointwise_mean <= crocoddyl_mean,
        "pointwise's mean tip error {pointwise_mean} mm is worse than crocoddyl's {crocoddyl_mean} mm"
    );
}
