//! The `[safety]`, `[ipc]` and `[realtime]` tables of an arm scenario:
//! defaults from the URDF, overrides, and refusals naming their field.
//! The Panda's URDF is read: these run with the crate's `urdf` feature
//! (`cargo test --workspace` has it; so has `-p pointwise-driver --features urdf`).
#![cfg(feature = "urdf")]

use pointwise_driver::config::{ArmConfig, ArmScenario};
use std::path::Path;

fn config_dir() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../config"))
}

/// config/panda.toml without its daemon tables (`[ipc]`, `[realtime]`,
/// `[safety]`, the file's last ones: their defaults), plus `extra`.
fn panda_with(extra: &str) -> Result<ArmScenario, String> {
    let file = std::fs::read_to_string(config_dir().join("panda.toml")).unwrap();
    let tables = file
        .find("\n[ipc]")
        .expect("config/panda.toml has an [ipc] table");
    let text = file[..tables].to_string() + "\n" + extra;
    let config = ArmConfig::parse(&text)?;
    ArmScenario::new(config, config_dir()).map_err(|e| e.to_string())
}

#[test]
fn the_file_as_written_gives_the_defaults() {
    let file = ArmScenario::load(&config_dir().join("panda.toml")).unwrap();
    let defaults = panda_with("").unwrap();
    assert_eq!(file.safety, defaults.safety);
    assert_eq!(file.config.ipc, defaults.config.ipc);
    assert_eq!(file.config.realtime, defaults.config.realtime);
}

#[test]
fn the_state_limits_default_to_the_urdf_and_damping_to_one_value_per_joint() {
    let s = panda_with("").unwrap();
    let safety = &s.safety;
    assert_eq!(safety.damping_nm_s_rad, vec![0.5; 7]);
    for (i, j) in s.arm.joints.iter().enumerate() {
        let (lo, hi) = j
            .limits
            .position
            .expect("every Panda joint has position limits");
        assert_eq!(safety.joint_position_limits_rad[i], [lo, hi]);
        assert_eq!(
            safety.joint_velocity_limit_rad_s[i],
            j.limits.velocity.unwrap()
        );
    }
    let limits = safety.state_limits::<7>();
    assert_eq!(
        limits.velocity_rad_s.to_vec(),
        safety.joint_velocity_limit_rad_s
    );
    assert_eq!(s.config.ipc.prefix, "");
}

#[test]
fn safety_values_can_be_given_per_joint_or_once() {
    let s = panda_with(
        "[safety]\nsafe_action = \"damping\"\ndamping_nm_s_rad = [1, 2, 3, 4, 5, 6, 7]\n\
         joint_velocity_limit_rad_s = 1.5\nstate_timeout_periods = 5\n\
         joint_position_limits_rad = [[-1, 1], [-1, 1], [-1, 1], [-3, -0.1], [-1, 1], [0, 3], [-1, 1]]\n\
         [ipc]\nprefix = \"p/\"\n[realtime]\nfifo_priority = 0\n",
    )
    .unwrap();
    assert_eq!(s.safety.damping::<7>(), [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]);
    assert_eq!(s.safety.joint_velocity_limit_rad_s, vec![1.5; 7]);
    assert_eq!(s.safety.joint_position_limits_rad[3], [-3.0, -0.1]);
    assert_eq!(s.safety.common.state_timeout_periods, 5);
    assert_eq!(s.config.ipc.prefix, "p/");
    assert_eq!(s.config.realtime.fifo_priority, 0);
}

#[test]
fn bad_safety_values_are_refused_naming_the_field() {
    for (extra, field) in [
        ("[safety]\ndamping_nm_s_rad = [1, 2]", "safety.damping_nm_s_rad"),
        ("[safety]\ndamping_nm_s_rad = -1", "safety.damping_nm_s_rad[0]"),
        (
            "[safety]\njoint_velocity_limit_rad_s = 0",
            "safety.joint_velocity_limit_rad_s[0]",
        ),
        (
            "[safety]\njoint_position_limits_rad = [[0, 1]]",
            "safety.joint_position_limits_rad",
        ),
        (
            "[safety]\njoint_position_limits_rad = [[1, 0], [0, 1], [0, 1], [0, 1], [0, 1], [0, 1], [0, 1]]",
            "safety.joint_position_limits_rad[0]",
        ),
        ("[safety]\nstate_timeout_periods = 0", "safety.state_timeout_periods"),
        ("[safety]\ncommand_timeout_periods = 0", "safety.command_timeout_periods"),
        ("[ipc]\nprefix = \"a b\"", "ipc.prefix"),
        ("[realtime]\nfifo_priority = 100", "realtime.fifo_priority"),
        ("[realtime]\nspin_finish_s = 0.5", "realtime.spin_finish_s"),
    ] {
        let e = panda_with(extra).expect_err(extra);
        assert!(e.contains(field), "{extra}: {e}");
    }
    let e = panda_with("[safety]\nbrake = 1").expect_err("unknown key");
    assert!(e.contains("brake"), "{e}");
}
