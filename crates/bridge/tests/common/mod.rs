//! Helpers of the bridge's tests: the real binaries, a scratch directory and
//! an iceoryx2 service prefix per test, free loopback ports, children killed
//! on drop.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The `pointwise-bridge` binary cargo built for these tests.
pub fn bridge_bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_pointwise-bridge"))
}

/// A binary of the workspace beside the bridge (`pointwise`, `plant-sim`),
/// which `cargo test --workspace` builds.
pub fn sibling(name: &str) -> PathBuf {
    let p = bridge_bin().with_file_name(name);
    assert!(
        p.is_file(),
        "{} is missing: run the tests with `cargo test --workspace`",
        p.display()
    );
    p
}

/// A free TCP port on 127.0.0.1.
pub fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    l.local_addr().unwrap().port()
}

/// A scratch directory and a service prefix of one test, removed on drop.
pub struct TestEnv {
    pub dir: PathBuf,
    pub prefix: String,
    /// This test's host name in the Zenoh keys.
    pub host: String,
}

impl TestEnv {
    pub fn new(name: &str) -> Self {
        let pid = std::process::id();
        let dir = std::env::temp_dir().join(format!("pointwise-bridge-test-{name}-{pid}"));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Self {
            dir,
            prefix: format!("test-bridge-{name}-{pid}/"),
            host: format!("{name}-{pid}"),
        }
    }

    /// A scenario: the paper's defaults under `prefix_tail` of this test's
    /// prefix, on `clock`, without SCHED_FIFO or memory locking.
    pub fn config(&self, file: &str, prefix_tail: &str, clock: &str) -> PathBuf {
        let path = self.dir.join(file);
        let text = format!(
            "[ipc]\nprefix = \"{}{prefix_tail}\"\nclock = \"{clock}\"\n[realtime]\nfifo_priority = 0\nlock_memory = false\n",
            self.prefix
        );
        std::fs::write(&path, text).unwrap();
        path
    }

    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }
}

impl Drop for TestEnv {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// A child process killed (SIGKILL) if the test ends while it still runs.
pub struct Daemon {
    pub child: Option<Child>,
    pub name: &'static str,
}

impl Daemon {
    pub fn spawn(name: &'static str, cmd: &mut Command) -> Self {
        let child = cmd
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {name}: {e}"));
        Self {
            child: Some(child),
            name,
        }
    }

    pub fn pid(&self) -> i32 {
        self.child.as_ref().unwrap().id() as i32
    }

    pub fn signal(&self, sig: i32) {
        // SAFETY: signalling our own child by its pid.
        unsafe { libc::kill(self.pid(), sig) };
    }

    pub fn is_running(&mut self) -> bool {
        matches!(self.child.as_mut().unwrap().try_wait(), Ok(None))
    }

    /// Waits up to `timeout` for the exit and returns the output.
    pub fn wait(mut self, timeout: Duration) -> Output {
        let start = Instant::now();
        while self.is_running() {
            if start.elapsed() > timeout {
                self.signal(libc::SIGKILL);
                let out = self.child.take().unwrap().wait_with_output().unwrap();
                panic!(
                    "{} did not exit within {timeout:?}; stderr: {}",
                    self.name,
                    String::from_utf8_lossy(&out.stderr)
                );
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        self.child.take().unwrap().wait_with_output().unwrap()
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Waits until `path` exists; panics after `timeout`.
pub fn wait_for_file(path: &Path, timeout: Duration, who: &mut Daemon) {
    let start = Instant::now();
    while !path.exists() {
        assert!(
            who.is_running(),
            "{} exited before creating {}",
            who.name,
            path.display()
        );
        assert!(
            start.elapsed() < timeout,
            "{} not created within {timeout:?}",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Asserts the process succeeded, showing its stderr otherwise.
pub fn assert_success(name: &str, out: &Output) {
    assert!(
        out.status.success(),
        "{name} failed ({}): {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Starts a bridge with `args` and waits until it is subscribed and listening.
pub fn start_bridge(env: &TestEnv, tag: &str, args: &[&str]) -> Daemon {
    let ready = env.path(&format!("{tag}.ready"));
    let mut bridge = Daemon::spawn(
        "pointwise-bridge",
        Command::new(bridge_bin())
            .args(args)
            .arg("--ready-file")
            .arg(&ready),
    );
    wait_for_file(&ready, Duration::from_secs(20), &mut bridge);
    bridge
}

/// A Zenoh peer session of the test itself, connected to `port`.
pub fn session_to(port: u16) -> zenoh::Session {
    use pointwise_bridge::link;
    let config = link::zenoh_config(&link::LinkOptions {
        zenoh_config: None,
        listen: Vec::new(),
        connect: vec![format!("tcp/127.0.0.1:{port}")],
    })
    .unwrap();
    link::open(config).unwrap()
}

/// Reads a JSON file.
pub fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}
