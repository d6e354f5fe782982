//! A full disk, for real: each test mounts a small tmpfs (as root; skipped
//! with a message otherwise) and lets `sim`, `launch`, `paper`, `plot` and
//! `record` write into it. Each must say in one line that the disk is full and
//! name the file, and leave no partial file under a real name. A full
//! device too: a private twin of `/dev/full` (made with mknod in the
//! test's directory, so that a writer that removes what it cannot write
//! removes nothing of the machine's) for `record --out` and the daemons'
//! `--report`.

mod common;

use common::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;

/// Lockstep, no real-time privileges, 0.3 s of the paper's scenario.
const SHORT: &str =
    "[realtime]\nfifo_priority = 0\nlock_memory = false\n[timing]\nduration_s = 0.3\n";

/// A tmpfs of a few pages, unmounted on drop.
struct FullDisk {
    dir: PathBuf,
}

impl FullDisk {
    /// Mounts a tmpfs of `size_kib` KiB at `dir`; `None` (after saying why)
    /// when mounting is refused.
    fn mount(dir: PathBuf, size_kib: u32) -> Option<Self> {
        std::fs::create_dir_all(&dir).unwrap();
        let out = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size_kib}k"), "tmpfs"])
            .arg(&dir)
            .output();
        match out {
            Ok(o) if o.status.success() => Some(Self { dir }),
            Ok(o) => {
                eprintln!(
                    "skipped: cannot mount a tmpfs to fill (needs root): {}",
                    String::from_utf8_lossy(&o.stderr).trim()
                );
                None
            }
            Err(e) => {
                eprintln!("skipped: cannot run mount: {e}");
                None
            }
        }
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }
}

impl Drop for FullDisk {
    fn drop(&mut self) {
        let ok = Command::new("umount")
            .arg(&self.dir)
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            let _ = Command::new("umount").arg("-l").arg(&self.dir).status();
        }
    }
}

/// Asserts `out` failed (exit 1) with exactly one stderr line, `error: LINE`.
fn one_error_line(what: &str, out: &Output) -> String {
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "{what}: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error: ")).collect();
    assert_eq!(lines.len(), 1, "{what}: {err}");
    lines[0].trim_start_matches("error: ").to_string()
}

/// Names of the entries of `dir`, sorted.
fn entries(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .map(|d| {
            d.map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

#[test]
fn sim_on_a_full_disk_says_so_and_leaves_no_partial_trace() {
    let env = TestEnv::new("disk-sim");
    let Some(disk) = FullDisk::mount(env.path("mnt"), 200) else {
        return;
    };
    let run = disk.path("run");
    let out = Command::new(pointwise_bin())
        .args(["sim", "--out"])
        .arg(&run)
        .output()
        .unwrap();
    let line = one_error_line("sim", &out);
    assert_eq!(
        line,
        format!("disk full: {} not written", run.join("trace.csv").display())
    );
    assert_eq!(entries(&run), Vec::<String>::new(), "nothing partial left");
}

#[test]
fn launch_on_a_full_disk_says_so_and_leaves_no_partial_trace() {
    let _turn = take_turn();
    let env = TestEnv::new("disk-launch");
    let cfg = env.config("c.toml", "lockstep", SHORT);
    let Some(disk) = FullDisk::mount(env.path("mnt"), 64) else {
        return;
    };
    let run = disk.path("run");
    let out = Command::new(pointwise_bin())
        .args(["launch", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap();
    let line = one_error_line("launch", &out);
    assert_eq!(
        line,
        format!("disk full: {} not written", run.join("trace.csv").display())
    );
    assert_eq!(entries(&run), Vec::<String>::new(), "nothing partial left");
    // The run's summary is printed all the same.
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.starts_with("pd-optimal: 301 of 301 samples, path error max ")
            && stdout.contains("\nloop (lockstep): round trip "),
        "{stdout}"
    );
}

#[test]
fn launch_record_on_a_full_disk_says_so_in_one_line() {
    let _turn = take_turn();
    let env = TestEnv::new("disk-launch-record");
    let cfg = env.config("c.toml", "realtime", SHORT);
    let Some(disk) = FullDisk::mount(env.path("mnt"), 64) else {
        return;
    };
    let path = disk.path("run.mcap");
    let out = Command::new(pointwise_bin())
        .args(["launch", "--config"])
        .arg(&cfg)
        .arg("--record")
        .arg(&path)
        .output()
        .unwrap();
    // The recorder's line, and not the launcher's about the same cause.
    let line = one_error_line("launch --record", &out);
    assert!(
        line.starts_with(&format!("disk full: {} ", path.display())),
        "{line}"
    );
}

/// A character device like `/dev/full` (every write: ENOSPC) in `dir`;
/// `None` (after saying why) when mknod is refused.
fn full_device(dir: &Path) -> Option<PathBuf> {
    let path = dir.join("full");
    let made = Command::new("mknod")
        .arg(&path)
        .args(["c", "1", "7"])
        .output();
    match made {
        Ok(o) if o.status.success() => Some(path),
        Ok(o) => {
            eprintln!(
                "skipped: cannot make a full device (needs root): {}",
                String::from_utf8_lossy(&o.stderr).trim()
            );
            None
        }
        Err(e) => {
            eprintln!("skipped: cannot run mknod: {e}");
            None
        }
    }
}

/// Whether `path` is (still) a character device.
fn is_char_device(path: &Path) -> bool {
    use std::os::unix::fs::FileTypeExt;
    std::fs::metadata(path).is_ok_and(|m| m.file_type().is_char_device())
}

#[test]
fn record_to_a_full_device_says_so_every_time_and_leaves_the_device() {
    let env = TestEnv::new("full-record");
    let cfg = env.config("c.toml", "realtime", SHORT);
    let Some(full) = full_device(&env.dir) else {
        return;
    };
    // Twice: a recorder that removed the device after the first failure
    // would write the second recording into a regular file in its place.
    for attempt in 1..=2 {
        let out = Command::new(pointwise_bin())
            .args(["record", "--duration", "1", "--config"])
            .arg(&cfg)
            .arg("--out")
            .arg(&full)
            .output()
            .unwrap();
        let line = one_error_line(&format!("record, attempt {attempt}"), &out);
        assert_eq!(line, format!("disk full: {} not written", full.display()));
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.lines().count(), 1, "only that line: {err}");
        assert!(
            is_char_device(&full),
            "attempt {attempt} removed the device"
        );
    }
}

#[test]
fn both_daemons_say_a_full_report_device_in_one_line() {
    let _turn = take_turn();
    let env = TestEnv::new("full-report");
    let cfg = env.config("c.toml", "lockstep", SHORT);
    let Some(full) = full_device(&env.dir) else {
        return;
    };
    let controller = spawn_controller(&cfg, &full, false);
    let plant = spawn_plant(&cfg, Some(&full));
    let expected = format!("disk full: {} not written", full.display());
    for (name, out) in [
        ("plant-sim", plant.wait(Duration::from_secs(30))),
        ("controller", controller.wait(Duration::from_secs(30))),
    ] {
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{name}: {err}");
        let errors: Vec<&str> = err.lines().filter(|l| l.contains("error: ")).collect();
        assert_eq!(errors.len(), 1, "{name}: {err}");
        assert!(
            errors[0].ends_with(&format!("error: {expected}")),
            "{name}: {err}"
        );
    }
    assert!(is_char_device(&full));
}

#[test]
fn bench_on_a_full_disk_says_so_and_leaves_none_of_its_files() {
    let _turn = take_turn();
    let env = TestEnv::new("disk-bench");
    // Four pages: room for the write probe and the first files, not for all.
    let Some(disk) = FullDisk::mount(env.path("mnt"), 16) else {
        return;
    };
    let dir = disk.path("bench");
    let out = Command::new(pointwise_bin())
        .args(["bench", "latency", "--duration", "0.2", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    let line = one_error_line("bench latency", &out);
    assert!(
        line.starts_with(&format!("disk full: {}/", dir.display()))
            && line.ends_with(" not written"),
        "{line}"
    );
    // All or nothing: not even the small latency.json was put in place.
    assert_eq!(entries(&dir), Vec::<String>::new(), "nothing partial left");
}

#[test]
fn paper_on_a_full_disk_says_so_and_leaves_neither_file() {
    let env = TestEnv::new("disk-paper");
    // paper.md (2.5 kB) fits, paper.json (64 kB) does not.
    let Some(disk) = FullDisk::mount(env.path("mnt"), 32) else {
        return;
    };
    let dir = disk.path("paper");
    let out = Command::new(pointwise_bin())
        .args(["paper", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    let line = one_error_line("paper", &out);
    assert_eq!(
        line,
        format!(
            "disk full: {} not written",
            dir.join("paper.json").display()
        )
    );
    assert_eq!(entries(&dir), Vec::<String>::new(), "nothing partial left");
}

#[test]
fn plot_on_a_full_disk_names_the_figure_and_leaves_only_complete_files() {
    let env = TestEnv::new("disk-plot");
    let run = env.path("run");
    let sim = Command::new(pointwise_bin())
        .args(["sim", "--out"])
        .arg(&run)
        .output()
        .unwrap();
    assert_success("sim", &sim);
    // Room for the first figure or two, not for all four.
    let Some(disk) = FullDisk::mount(env.path("mnt"), 200) else {
        return;
    };
    let figs = disk.path("figs");
    let out = Command::new(pointwise_bin())
        .arg("plot")
        .arg(&run)
        .arg("--out")
        .arg(&figs)
        .output()
        .unwrap();
    let line = one_error_line("plot", &out);
    assert!(
        line.starts_with(&format!("disk full: {}/fig", figs.display()))
            && line.ends_with(" not written"),
        "{line}"
    );
    let left = entries(&figs);
    assert!(!left.is_empty(), "the first figure fits: {left:?}");
    for name in &left {
        let bytes = std::fs::read(figs.join(name)).unwrap();
        if let Some(stem) = name.strip_suffix(".png") {
            assert!(
                bytes.ends_with(b"IEND\xAE\x42\x60\x82"),
                "{name} is complete"
            );
            assert!(left.contains(&format!("{stem}.svg")), "{name} has its SVG");
        } else if let Some(stem) = name.strip_suffix(".svg") {
            assert!(
                bytes.trim_ascii_end().ends_with(b"</svg>"),
                "{name} is complete"
            );
            assert!(left.contains(&format!("{stem}.png")), "{name} has its PNG");
        } else {
            panic!("{name}: a partial or temporary file is left");
        }
    }
    assert!(
        !line.contains(&left[0][..left[0].len() - 4]),
        "the failed figure is not among those left: {line} vs {left:?}"
    );
}

#[test]
fn record_on_a_full_disk_says_so_and_keeps_a_readable_file_of_what_it_says() {
    let _turn = take_turn();
    let env = TestEnv::new("disk-record");
    // Realtime, so that the run's messages spread over many 20 ms flushes
    // (a lockstep run can end inside one flush that then does not fit).
    let cfg = env.config("c.toml", "realtime", SHORT);
    // Room for the header and some flushes of a 300-step run (about 500 kB),
    // not for all.
    let Some(disk) = FullDisk::mount(env.path("mnt"), 256) else {
        return;
    };
    let path = disk.path("run.mcap");
    let ready = env.path("ready");
    let recorder = Daemon::spawn(
        "record",
        Command::new(pointwise_bin())
            .args(["record", "--flush-ms", "20", "--config"])
            .arg(&cfg)
            .arg("--out")
            .arg(&path)
            .arg("--ready-file")
            .arg(&ready),
    );
    wait_for_file(&ready, Duration::from_secs(10));
    let run = Command::new(pointwise_bin())
        .args(["launch", "--config"])
        .arg(&cfg)
        .output()
        .unwrap();
    assert_success("launch beside a recorder on a full disk", &run);
    std::thread::sleep(Duration::from_millis(300));
    recorder.signal(libc::SIGTERM);
    let out = recorder.wait(Duration::from_secs(10));
    let line = one_error_line("record", &out);
    let prefix = format!(
        "disk full: {} is incomplete: it holds the first ",
        path.display()
    );
    assert!(line.starts_with(&prefix), "{line}");
    let said: usize = line[prefix.len()..]
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(said > 100, "{line}");

    // The file holds exactly what the line says, readable to its end.
    let bytes = std::fs::read(&path).unwrap();
    let mut read = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        m.unwrap_or_else(|e| panic!("message {read}: {e}"));
        read += 1;
    }
    assert_eq!(read, said, "{line}");
    assert_eq!(entries(&disk.dir), vec!["run.mcap".to_string()]);
}
