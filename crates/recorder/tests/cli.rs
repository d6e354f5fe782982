//! The `pointwise-recorder` binary as a user (or `pointwise record`, `launch
//! --record`) runs it: bad input is one line and a non-zero status. This test
//! target also makes `cargo test --workspace` build the binary, which the
//! application's integration tests start through `launch --record`.

use std::path::PathBuf;
use std::process::{Command, Output};

fn recorder(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pointwise-recorder"))
        .args(args)
        .output()
        .expect("the recorder binary runs")
}

fn one_error_line(output: &Output) -> String {
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    stderr
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "pointwise-recorder-cli-{}-{name}",
        std::process::id()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn help_lists_record_and_replay() {
    let output = recorder(&["--help"]);
    assert!(output.status.success());
    let text = String::from_utf8_lossy(&output.stdout);
    assert!(text.contains("record") && text.contains("replay"), "{text}");
}

#[test]
fn a_missing_config_is_one_line_and_exit_1() {
    let dir = scratch("missing-config");
    let out = dir.join("run.mcap");
    let output = recorder(&[
        "record",
        "--config",
        dir.join("nope.toml").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--duration",
        "0.1",
    ]);
    assert_eq!(output.status.code(), Some(1), "{output:?}");
    assert!(one_error_line(&output).starts_with("error: "));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn replaying_a_file_that_is_not_mcap_is_one_line_and_exit_1() {
    let dir = scratch("not-mcap");
    let file = dir.join("junk.mcap");
    std::fs::write(&file, b"this is not an MCAP file").unwrap();
    let output = recorder(&["replay", file.to_str().unwrap(), "--live", "127.0.0.1:0"]);
    assert_eq!(output.status.code(), Some(1), "{output:?}");
    assert!(one_error_line(&output).contains("junk.mcap"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_values_are_refused_before_anything_starts() {
    for args in [
        vec!["record", "--live", "--duration", "-1"],
        vec!["record", "--live", "--buffer", "0"],
        vec!["replay", "x.mcap", "--rate", "0"],
    ] {
        let output = recorder(&args);
        assert_eq!(output.status.code(), Some(2), "{args:?}: {output:?}");
        one_error_line(&output);
    }
}
