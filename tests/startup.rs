//! Start-up faults with the real processes: a daemon killed -9 while iceoryx2
//! creates its node and services, and an iceoryx2 directory of another user.
//!
//! Each test uses its own iceoryx2 root (`POINTWISE_IOX2_ROOT`) besides its
//! own service prefix, so it can look at every file iceoryx2 left and never
//! touches `/tmp/iceoryx2` of other runs.

mod common;

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::*;

const ROOT_ENV: &str = "POINTWISE_IOX2_ROOT";

/// Files under `dir` still in iceoryx2's "being created" mode 0600 whose
/// name ends in `suffix`.
fn locked_files(dir: &Path, suffix: &str) -> usize {
    std::fs::read_dir(dir)
        .map(|entries| {
            entries
                .flatten()
                .filter(|e| e.file_name().to_string_lossy().ends_with(suffix))
                .filter(|e| {
                    e.metadata()
                        .map(|m| m.is_file() && m.permissions().mode() & 0o777 == 0o600)
                        .unwrap_or(false)
                })
                .count()
        })
        .unwrap_or(0)
}

/// Runs `pointwise launch --config cfg` with iceoryx2 root `root` to its end
/// (at most 20 s: a hang fails the test with the stuck stacks).
fn launch_in(cfg: &Path, root: &Path) -> std::process::Output {
    let mut launch = Command::new(pointwise_bin());
    launch
        .args(["launch", "--config"])
        .arg(cfg)
        .env(ROOT_ENV, root);
    Daemon::spawn("launch", &mut launch).wait(Duration::from_secs(20))
}

/// Node directories under `root/nodes/`.
fn node_dirs(root: &Path) -> Vec<String> {
    std::fs::read_dir(root.join("nodes"))
        .map(|entries| {
            entries
                .flatten()
                .filter(|e| e.path().is_dir())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default()
}

#[test]
fn a_daemon_killed_during_start_up_never_blocks_the_next_start() {
    let _turn = take_turn();
    let env = TestEnv::new("startup-kill");
    let root = env.path("iox");
    let cfg = env.config("c.toml", "lockstep", "");
    let mut kills = 0;
    let mut half_created_configs = 0;
    let mut slowest = Duration::ZERO;
    // Kill a plant or a controller 0..40 ms after its start, at delays spread
    // over that range, then run a whole scenario; stop after enough kills
    // that left a half-created static config (the fsync iceoryx2 does inside
    // that window lasts milliseconds on a disk-backed directory).
    while kills < 80 && !(kills >= 20 && half_created_configs >= 3) {
        let delay = Duration::from_millis((kills as u64 * 7) % 41);
        let mut cmd = if kills % 2 == 0 {
            Command::new(plant_bin())
        } else {
            let mut c = Command::new(pointwise_bin());
            c.arg("controller");
            c
        };
        let mut victim = cmd
            .arg("--config")
            .arg(&cfg)
            .env(ROOT_ENV, &root)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(delay);
        victim.kill().unwrap();
        victim.wait().unwrap();
        kills += 1;
        if locked_files(&root.join("services"), ".service") > 0 {
            half_created_configs += 1;
        }

        let start = Instant::now();
        let run = launch_in(&cfg, &root);
        let took = start.elapsed();
        slowest = slowest.max(took);
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert_success(
            &format!("launch after kill {kills} at {delay:?} (took {took:?})"),
            &run,
        );
        assert!(
            !stderr.contains("cannot remove stale resources"),
            "kill {kills} at {delay:?}: a dead node's resources could not be removed:\n{stderr}"
        );
    }
    eprintln!(
        "{kills} kills at start-up, {half_created_configs} left a half-created static config; \
         every next launch ran, the slowest in {slowest:?}"
    );
    // Every node that died was cleaned up by a later start (a half-created
    // node directory once it is older than iceoryx2's creation timeout, 1 s,
    // or 10 s when its half-written details do not name their process); the
    // launches exited cleanly, so no node of a living process is left.
    let last_launch = |wait: Duration| {
        std::thread::sleep(wait);
        assert_success("last launch", &launch_in(&cfg, &root));
    };
    last_launch(Duration::from_millis(1100));
    if node_dirs(&root).iter().any(|d| {
        locked_files(&root.join("nodes").join(d), ".details") == 1
            && std::fs::read_dir(root.join("nodes").join(d)).map_or(0, |e| e.count()) == 1
    }) {
        last_launch(Duration::from_secs(10));
    }
    // No node directory keeps a file. Left alone (see the fault table,
    // docs/src/reference/faults.md): an empty directory of a node killed
    // while iceoryx2 created its monitor token, which iceoryx2 reports as
    // already cleaned up.
    let with_files: Vec<String> = node_dirs(&root)
        .into_iter()
        .flat_map(|d| {
            let dir = root.join("nodes").join(&d);
            std::fs::read_dir(&dir)
                .into_iter()
                .flatten()
                .flatten()
                .map(move |e| {
                    let mode = e
                        .metadata()
                        .map(|m| m.permissions().mode() & 0o777)
                        .unwrap_or(0);
                    format!("{d}/{} ({mode:o})", e.file_name().to_string_lossy())
                })
        })
        .collect();
    assert!(
        with_files.is_empty(),
        "node directories with files left: {with_files:?}"
    );
    if half_created_configs == 0 {
        eprintln!(
            "note: no kill hit iceoryx2's creation window here (fast fsync?); \
             the recovery path was not exercised"
        );
    }
}

/// The shared-memory dynamic configs (`/dev/shm/*.dynamic`) process `pid`
/// has mapped: its services'.
fn mapped_dynamic_configs(pid: i32) -> Vec<std::path::PathBuf> {
    let maps = std::fs::read_to_string(format!("/proc/{pid}/maps")).unwrap_or_default();
    let mut v: Vec<std::path::PathBuf> = maps
        .lines()
        .filter_map(|l| l.split_whitespace().nth(5))
        .filter(|f| f.starts_with("/dev/shm/") && f.ends_with(".dynamic"))
        .map(Into::into)
        .collect();
    v.sort();
    v.dedup();
    v
}

/// The state a process killed between making a service's shared memory and
/// sizing it leaves (reproduced exactly: a real controller's services with
/// their dynamic configs emptied after a kill -9). iceoryx2 0.10 waits for
/// ever for such a segment to get a size, so before the fix every later
/// start hung in its dead-node cleanup with nothing on stderr (the rare hang
/// of `a_daemon_killed_during_start_up_never_blocks_the_next_start`).
#[test]
fn a_service_killed_before_its_shared_memory_was_sized_never_hangs_the_next_start() {
    let _turn = take_turn();
    let env = TestEnv::new("startup-empty-shm");
    let root = env.path("iox");
    let cfg = env.config("c.toml", "lockstep", "");
    let mut cmd = Command::new(pointwise_bin());
    cmd.arg("controller")
        .arg("--config")
        .arg(&cfg)
        .env(ROOT_ENV, &root);
    let controller = Daemon::spawn("controller", &mut cmd);
    // Up when every service it made (one static config each) is mapped.
    let start = Instant::now();
    let segments = loop {
        let mapped = mapped_dynamic_configs(controller.pid());
        let services = std::fs::read_dir(root.join("services"))
            .map(|d| d.count())
            .unwrap_or(0);
        if mapped.len() >= 3 && mapped.len() == services {
            break mapped;
        }
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "the controller never opened its services ({} mapped, {services} static configs)",
            mapped.len()
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    controller.signal(libc::SIGKILL);
    let _ = controller.wait(Duration::from_secs(5));
    for s in &segments {
        std::fs::OpenOptions::new()
            .write(true)
            .open(s)
            .and_then(|f| f.set_len(0))
            .unwrap_or_else(|e| panic!("cannot empty {}: {e}", s.display()));
    }

    let run = launch_in(&cfg, &root);
    assert_success("launch after the emptied services", &run);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.contains("removed the empty dynamic config"),
        "the empty segments were not reported:\n{stderr}"
    );
    let left: Vec<_> = segments.iter().filter(|s| s.exists()).collect();
    assert!(left.is_empty(), "empty segments left: {left:?}");
}

/// A uid that is not ours, for `setpriv`.
const OTHER_UID: u32 = 12345;

fn is_root() -> bool {
    // SAFETY: geteuid has no preconditions.
    unsafe { libc::geteuid() == 0 }
}

/// Whether `setpriv` can run our binaries as [`OTHER_UID`] (it must reach
/// them through directories others may traverse).
fn other_user_can_run(bin: &Path) -> bool {
    Command::new("setpriv")
        .args([
            &format!("--reuid={OTHER_UID}"),
            &format!("--regid={OTHER_UID}"),
            "--clear-groups",
        ])
        .arg(bin)
        .arg("--version")
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

#[test]
fn another_users_iceoryx2_directory_is_named_at_start_up() {
    let _turn = take_turn();
    if !is_root() {
        eprintln!("skipped: needs root to make a directory of another uid (chown, setpriv)");
        return;
    }
    let env = TestEnv::new("startup-foreign");
    std::fs::set_permissions(&env.dir, std::fs::Permissions::from_mode(0o755)).unwrap();
    // The other user's home for iceoryx2: it creates `iox` in it.
    let theirs = env.path("theirs");
    std::fs::create_dir(&theirs).unwrap();
    std::os::unix::fs::chown(&theirs, Some(OTHER_UID), Some(OTHER_UID)).unwrap();
    let root = theirs.join("iox");
    let cfg = env.config("c.toml", "lockstep", "");
    std::fs::set_permissions(&cfg, std::fs::Permissions::from_mode(0o644)).unwrap();

    // Another user is first: with setpriv a real plant of that user creates
    // the directory; without, a directory that user owns stands in for it.
    let mut other_plant = None;
    if other_user_can_run(&plant_bin()) {
        let mut cmd = Command::new("setpriv");
        cmd.args([
            &format!("--reuid={OTHER_UID}"),
            &format!("--regid={OTHER_UID}"),
            "--clear-groups",
        ])
        .arg(plant_bin())
        .arg("--config")
        .arg(&cfg)
        .env(ROOT_ENV, &root);
        other_plant = Some(Daemon::spawn("other user's plant-sim", &mut cmd));
        let start = Instant::now();
        while !root.join("services").exists() {
            assert!(
                start.elapsed() < Duration::from_secs(5),
                "other user's plant never started"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    } else {
        eprintln!(
            "note: setpriv cannot run the binaries as uid {OTHER_UID}; using a chowned directory"
        );
        std::fs::create_dir(&root).unwrap();
        std::fs::set_permissions(&root, std::fs::Permissions::from_mode(0o750)).unwrap();
        std::os::unix::fs::chown(&root, Some(OTHER_UID), Some(OTHER_UID)).unwrap();
    }
    assert_eq!(std::fs::metadata(&root).unwrap().uid(), OTHER_UID);

    // Our controller and our plant both refuse at once, naming owner and mode.
    for (name, mut cmd) in [
        ("controller", {
            let mut c = Command::new(pointwise_bin());
            c.arg("controller");
            c
        }),
        ("plant-sim", Command::new(plant_bin())),
    ] {
        cmd.arg("--config").arg(&cfg).env(ROOT_ENV, &root);
        let start = Instant::now();
        let out = Daemon::spawn(name, &mut cmd).wait(Duration::from_secs(10));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success(),
            "{name} started in another user's directory"
        );
        assert!(
            stderr.contains(&format!("belongs to uid {OTHER_UID} (mode 0750)"))
                && stderr.contains(ROOT_ENV),
            "{name} does not name the owner and the way out:\n{stderr}"
        );
        assert!(
            start.elapsed() < Duration::from_secs(2),
            "{name} took {:?} to refuse",
            start.elapsed()
        );
    }

    // Separated, each user runs its own robot.
    let ours = env.path("iox-ours");
    let run = launch_in(&cfg, &ours);
    assert_success("launch in our own iceoryx2 directory", &run);
    if let Some(p) = other_plant {
        // Stopped, not killed: it removes its shared memory (in /dev/shm,
        // not in the test directory) as it exits.
        p.signal(libc::SIGTERM);
        let out = p.wait(Duration::from_secs(10));
        assert!(out.status.success(), "other user's plant: {out:?}");
    }
}
