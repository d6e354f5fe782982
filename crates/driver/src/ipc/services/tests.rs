//! Tests on real iceoryx2 shared memory. Every test uses its own unique
//! service prefix (process id + counter + test name) so tests run in parallel,
//! and checks at the end that none of its services or nodes are left behind.

use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;

use super::*;
use crate::ipc::messages::{
    mode, monotonic_ns, status, JointState, LayoutMismatch, Telemetry, TorqueCommand,
    LAYOUT_VERSION,
};
use crate::ipc::{CycleError, SetupError};
use pointwise_core::law::BoundedTorque;

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// Environment variable that arms [`dead_node_helper`] in a child process.
const HELPER_ENV: &str = "POINTWISE_IPC_DEAD_NODE_HELPER";

/// A unique tag for one test, usable in service and node names.
fn unique_tag(test: &str) -> String {
    format!(
        "pwtest_{}_{}_{}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed),
        test
    )
}

struct Fixture {
    tag: String,
    prefix: String,
    names: ServiceNames,
}

impl Fixture {
    fn new(test: &str) -> Self {
        let tag = unique_tag(test);
        let prefix = format!("{tag}/");
        let names = ServiceNames::new(&prefix, "arm");
        Self { tag, prefix, names }
    }

    fn node(&self, role: &str) -> String {
        format!("{}_{role}", self.tag)
    }

    fn plant(&self) -> PlantPorts {
        PlantPorts::open(&self.names, &self.node("plant")).expect("open plant ports")
    }

    fn controller(&self) -> ControllerPorts {
        ControllerPorts::open(&self.names, &self.node("controller")).expect("open controller ports")
    }

    /// Asserts that no service under this prefix and no node of this test exist.
    fn assert_no_leftovers(&self) {
        let mut services = Vec::new();
        IpcService::list(Config::global_config(), |details| {
            let name = details.static_details.name().as_str();
            if name.starts_with(&self.prefix) {
                services.push(name.to_owned());
            }
            CallbackProgression::Continue
        })
        .expect("list services");
        assert!(services.is_empty(), "leftover services: {services:?}");
        let nodes = nodes_named(&self.tag);
        assert!(nodes.is_empty(), "leftover nodes: {nodes:?}");
    }
}

/// Nodes (alive or dead) whose name starts with `prefix`: (name, is_dead).
fn nodes_named(prefix: &str) -> Vec<(String, bool)> {
    let mut found = Vec::new();
    Node::<IpcService>::list(Config::global_config(), |state| {
        let (details, dead) = match &state {
            NodeState::Alive(v) => (v.details().clone(), false),
            NodeState::Dead(v) => (v.details().clone(), true),
            _ => (None, false),
        };
        if let Some(d) = details {
            if d.name().as_str().starts_with(prefix) {
                found.push((d.name().as_str().to_owned(), dead));
            }
        }
        CallbackProgression::Continue
    })
    .expect("list nodes");
    found
}

fn state(seq: u64) -> JointState {
    let mut s = JointState::new(
        seq,
        seq * 1_000_000,
        [0.25 * seq as f64, -1.5],
        [3.0, -0.125 * seq as f64],
    );
    s.status_flags = status::LOCKSTEP;
    s.publish_time_ns = monotonic_ns();
    s
}

fn command(seq: u64, answering: &JointState) -> TorqueCommand {
    let mut c = TorqueCommand::new(seq, mode::ACTIVE, answering, BoundedTorque::ZERO);
    c.tau_nm = [seq as f64, -(seq as f64)];
    c.publish_time_ns = monotonic_ns();
    c
}

#[test]
fn service_names_follow_the_scheme() {
    let n = ServiceNames::new("", "scara1");
    assert_eq!(n.joint_state, "pointwise/scara1/joint_state");
    assert_eq!(n.torque_cmd, "pointwise/scara1/torque_cmd");
    assert_eq!(n.telemetry, "pointwise/scara1/telemetry");
    assert_eq!(n.joint_state_event, "pointwise/scara1/joint_state/event");
    assert_eq!(n.torque_cmd_event, "pointwise/scara1/torque_cmd/event");
    let p = ServiceNames::new("t1/", "scara1");
    assert_eq!(p.joint_state, "t1/pointwise/scara1/joint_state");
}

#[test]
fn joint_state_and_torque_round_trip() {
    let fx = Fixture::new("round_trip");
    {
        let mut plant = fx.plant();
        let mut ctrl = fx.controller();

        let s = state(7);
        plant.publish_state(&s).expect("publish state");
        let got = ctrl.latest_state().expect("receive state");
        assert_eq!(got, Some(s));
        assert_eq!(ctrl.latest_state().expect("receive again"), None);

        let c = command(3, &s);
        ctrl.publish_torque(&c).expect("publish torque");
        let got = plant.latest_torque().expect("receive torque");
        assert_eq!(got, Some(c));
        assert_eq!(got.map(|c| c.state_sequence), Some(7));
        assert_eq!(plant.refused_messages(), 0);
        assert_eq!(ctrl.refused_messages(), 0);
    }
    fx.assert_no_leftovers();
}

#[test]
fn short_waits_keep_their_timeout() {
    let fx = Fixture::new("short_wait");
    {
        let mut plant = fx.plant();
        let _ctrl = fx.controller();
        // iceoryx2 0.10 would read a timeout below 1 µs as "no timeout" and
        // block until the next notification; with no peer publishing, forever.
        for timeout in [
            Duration::ZERO,
            Duration::from_nanos(1),
            Duration::from_nanos(999),
        ] {
            let start = Instant::now();
            assert_eq!(plant.wait_torque(timeout).expect("wait"), None);
            assert!(start.elapsed() < Duration::from_millis(500), "{timeout:?}");
        }
        // Its socket timeout also rounds 0.5 ms up to whole scheduler ticks,
        // so every such wait took 4-12 ms; the ppoll-based wait keeps it. A
        // loaded machine may still make some waits late, so the test asks
        // only that most are not (the broken wait fails all 20).
        let late = (0..20)
            .filter(|_| {
                let start = Instant::now();
                assert_eq!(
                    plant.wait_torque(Duration::from_micros(500)).expect("wait"),
                    None
                );
                start.elapsed() > Duration::from_millis(3)
            })
            .count();
        assert!(late < 10, "{late} of 20 waits of 0.5 ms took over 3 ms");
    }
    fx.assert_no_leftovers();
}

#[test]
fn second_controller_fails_with_torque_service_owned() {
    // Empty prefix, unique robot: checks the production name format.
    let tag = unique_tag("owned");
    let names = ServiceNames::new("", &tag);
    {
        let mut plant = PlantPorts::open(&names, &format!("{tag}_plant")).expect("plant");
        let mut first =
            ControllerPorts::open(&names, &format!("{tag}_ctrl1")).expect("first controller");

        let err = ControllerPorts::open(&names, &format!("{tag}_ctrl2"))
            .err()
            .expect("second controller must fail");
        assert!(
            matches!(&err, SetupError::TorqueServiceOwned { service } if **service == names.torque_cmd),
            "{err:?}"
        );
        assert_eq!(
            err.to_string(),
            format!("another controller already owns pointwise/{tag}/torque_cmd")
        );

        // The first controller still works in both directions.
        let s = state(1);
        plant.publish_state(&s).expect("publish state");
        assert_eq!(first.latest_state().expect("state"), Some(s));
        let c = command(1, &s);
        first.publish_torque(&c).expect("publish torque");
        assert_eq!(plant.latest_torque().expect("torque"), Some(c));
    }
    let nodes = nodes_named(&tag);
    assert!(nodes.is_empty(), "leftover nodes: {nodes:?}");
    let mut services = Vec::new();
    IpcService::list(Config::global_config(), |d| {
        if d.static_details.name().as_str().contains(&tag) {
            services.push(d.static_details.name().as_str().to_owned());
        }
        CallbackProgression::Continue
    })
    .expect("list services");
    assert!(services.is_empty(), "leftover services: {services:?}");
}

#[test]
fn second_plant_fails_with_state_service_owned() {
    let fx = Fixture::new("plant_owned");
    {
        let mut first = fx.plant();
        let err = PlantPorts::open(&fx.names, &fx.node("plant2"))
            .err()
            .expect("second plant must fail");
        assert!(
            matches!(err, SetupError::StateServiceOwned { .. }),
            "{err:?}"
        );
        assert_eq!(
            err.to_string(),
            format!("another plant already owns {}", fx.names.joint_state)
        );
        first
            .publish_state(&state(1))
            .expect("first plant still publishes");
    }
    fx.assert_no_leftovers();
}

#[test]
fn wait_state_times_out_then_wakes_on_publish() {
    let fx = Fixture::new("wait_state");
    {
        let mut ctrl = fx.controller();

        let t0 = Instant::now();
        let got = ctrl
            .wait_state(Duration::from_millis(50))
            .expect("wait without publisher");
        assert_eq!(got, None);
        assert!(t0.elapsed() >= Duration::from_millis(50));

        // A plant in another thread publishes after a delay; the event must
        // wake the controller long before its generous timeout.
        let names = fx.names.clone();
        let node = fx.node("plant");
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let (done_tx, done_rx) = std::sync::mpsc::channel::<()>();
        let plant_thread = std::thread::spawn(move || {
            let mut plant = PlantPorts::open(&names, &node).expect("plant");
            ready_tx.send(()).expect("signal ready");
            std::thread::sleep(Duration::from_millis(100));
            plant.publish_state(&state(42)).expect("publish");
            // Keep the plant alive until the controller has received.
            let _ = done_rx.recv_timeout(Duration::from_secs(10));
        });
        ready_rx
            .recv_timeout(Duration::from_secs(10))
            .expect("plant ready");

        let t0 = Instant::now();
        let got = ctrl.wait_state(Duration::from_secs(10)).expect("wait");
        let waited = t0.elapsed();
        done_tx.send(()).expect("release plant");
        plant_thread.join().expect("plant thread");

        assert_eq!(got.map(|s| s.sequence), Some(42));
        assert!(waited < Duration::from_secs(5), "waited {waited:?}");

        // Already queued: returns at once.
        assert_eq!(ctrl.wait_state(Duration::ZERO).expect("wait zero"), None);
    }
    fx.assert_no_leftovers();
}

#[test]
fn wait_torque_returns_queued_command_at_once() {
    let fx = Fixture::new("wait_torque");
    {
        let mut plant = fx.plant();
        let mut ctrl = fx.controller();
        assert_eq!(
            plant
                .wait_torque(Duration::from_millis(20))
                .expect("wait empty"),
            None
        );
        let c = command(5, &JointState::default());
        ctrl.publish_torque(&c).expect("publish");
        let t0 = Instant::now();
        assert_eq!(
            plant.wait_torque(Duration::from_secs(5)).expect("wait"),
            Some(c)
        );
        assert!(t0.elapsed() < Duration::from_secs(1));
    }
    fx.assert_no_leftovers();
}

#[test]
fn latest_torque_keeps_the_newest() {
    let fx = Fixture::new("latest_torque");
    {
        let mut plant = fx.plant();
        let mut ctrl = fx.controller();
        let s = state(1);
        for seq in 1..=3 {
            ctrl.publish_torque(&command(seq, &s)).expect("publish");
        }
        let got = plant.latest_torque().expect("latest");
        assert_eq!(got.map(|c| c.sequence), Some(3));
        assert_eq!(plant.latest_torque().expect("latest again"), None);

        // More than the subscriber buffer: overflow drops the oldest, the
        // newest survives and publishing never fails.
        for seq in 10..=50 {
            ctrl.publish_torque(&command(seq, &s))
                .expect("publish burst");
        }
        let got = plant.latest_torque().expect("latest after burst");
        assert_eq!(got.map(|c| c.sequence), Some(50));
    }
    fx.assert_no_leftovers();
}

#[test]
fn torque_observer_sees_every_command() {
    let fx = Fixture::new("torque_observer");
    {
        let mut ctrl = fx.controller();
        let mut observer =
            TorqueObserver::open(&fx.names, &fx.node("observer"), 4096).expect("observer");
        let s = state(1);
        for seq in 0..1000 {
            ctrl.publish_torque(&command(seq, &s)).expect("publish");
        }
        let mut seen = Vec::new();
        let n = observer
            .wait_drain(Duration::from_secs(5), |c| seen.push(c.sequence))
            .expect("drain");
        assert_eq!(n, 1000);
        assert_eq!(seen, (0..1000).collect::<Vec<_>>());
    }
    fx.assert_no_leftovers();
}

#[test]
fn state_observer_gets_history_and_wakes() {
    let fx = Fixture::new("state_observer");
    {
        let mut plant = fx.plant();
        plant
            .publish_state(&state(1))
            .expect("publish before observer");
        let mut observer =
            StateObserver::open(&fx.names, &fx.node("observer"), 16).expect("observer");
        // History (1) is delivered when the publisher next updates its
        // connections, i.e. on its next publish.
        plant.publish_state(&state(2)).expect("publish");
        let mut seen = Vec::new();
        observer
            .wait_drain(Duration::from_secs(5), |s| seen.push(s.sequence))
            .expect("drain");
        assert_eq!(seen, vec![1, 2]);
    }
    fx.assert_no_leftovers();
}

#[test]
fn telemetry_never_blocks_without_or_with_full_subscriber() {
    let fx = Fixture::new("telemetry");
    {
        let mut ctrl = fx.controller();
        let t0 = Instant::now();
        for seq in 0..100 {
            ctrl.publish_telemetry(&Telemetry::new(seq, seq, seq as f64 * 1e-3))
                .expect("publish without subscriber");
        }

        let mut sub =
            TelemetrySubscriber::open(&fx.names, &fx.node("logger"), 4).expect("telemetry sub");
        // Never drained while publishing: the buffer is full after 4.
        for seq in 0..10_000 {
            ctrl.publish_telemetry(&Telemetry::new(seq, seq, seq as f64 * 1e-3))
                .expect("publish into full subscriber");
        }
        assert!(t0.elapsed() < Duration::from_secs(10), "publishing blocked");

        let mut seen = Vec::new();
        let n = sub.drain(|t| seen.push(t.sequence)).expect("drain");
        assert_eq!(n, 4);
        assert_eq!(seen, vec![9996, 9997, 9998, 9999]);

        // Telemetry has no event: wait polls.
        ctrl.publish_telemetry(&Telemetry::new(10_000, 0, 0.0))
            .expect("publish");
        let got = sub.wait_latest(Duration::from_secs(5)).expect("wait");
        assert_eq!(got.map(|t| t.sequence), Some(10_000));
        assert_eq!(
            sub.wait_latest(Duration::from_millis(5))
                .expect("wait empty"),
            None
        );
    }
    fx.assert_no_leftovers();
}

#[test]
fn foreign_layout_is_refused() {
    let fx = Fixture::new("layout");
    {
        let mut plant = fx.plant();
        let mut ctrl = fx.controller();

        let mut bad = state(1);
        bad.layout_version = 7;
        plant.publish_state(&bad).expect("publish foreign layout");
        let err = ctrl
            .latest_state()
            .expect_err("foreign layout must be refused");
        assert_eq!(
            err,
            CycleError::Layout(LayoutMismatch {
                message: "pointwise_JointState_v1",
                found: 7,
                expected: LAYOUT_VERSION,
            })
        );
        assert_eq!(
            err.to_string(),
            "refused pointwise_JointState_v1: message layout version 7, this build speaks 1"
        );
        assert_eq!(ctrl.refused_messages(), 1);

        // The refused message is consumed; good messages flow again.
        let good = state(2);
        plant.publish_state(&good).expect("publish");
        assert_eq!(ctrl.latest_state().expect("good state"), Some(good));

        let mut bad_cmd = command(1, &good);
        bad_cmd.layout_version = 0;
        ctrl.publish_torque(&bad_cmd)
            .expect("publish foreign torque");
        assert!(matches!(
            plant.wait_torque(Duration::from_secs(5)),
            Err(CycleError::Layout(LayoutMismatch { found: 0, .. }))
        ));
        assert_eq!(plant.refused_messages(), 1);
    }
    fx.assert_no_leftovers();
}

#[test]
fn observer_buffer_is_validated() {
    let fx = Fixture::new("buffer");
    {
        for bad in [0, MAX_OBSERVER_BUFFER + 1] {
            let err = TorqueObserver::open(&fx.names, &fx.node("observer"), bad)
                .err()
                .expect("invalid buffer must fail");
            assert!(
                matches!(err, SetupError::InvalidBufferSize { requested, max: MAX_OBSERVER_BUFFER, .. } if requested == bad),
                "{err:?}"
            );
        }
        TorqueObserver::open(&fx.names, &fx.node("observer"), MAX_OBSERVER_BUFFER)
            .expect("max buffer is fine");
    }
    fx.assert_no_leftovers();
}

#[test]
fn invalid_names_are_typed_errors() {
    let long = "x".repeat(300);
    let fx = Fixture::new("names");
    let err = PlantPorts::open(&ServiceNames::new(&fx.prefix, &long), &fx.node("plant"))
        .err()
        .expect("too long service name");
    assert!(
        matches!(err, SetupError::InvalidServiceName { .. }),
        "{err:?}"
    );
    assert!(!err.to_string().contains('\n'));
    fx.assert_no_leftovers();
}

#[test]
fn dead_node_cleanup_runs() {
    let report = cleanup_dead_nodes().expect("cleanup");
    assert_eq!(report.dead, report.cleaned + report.skipped + report.failed);
}

/// Child-process half of [`dead_node_cleanup_removes_crashed_plant`]: opens a
/// plant and exits without dropping it. Does nothing unless armed by
/// [`HELPER_ENV`], so running ignored tests is harmless.
#[test]
#[ignore = "helper, run in a child process by dead_node_cleanup_removes_crashed_plant"]
fn dead_node_helper() {
    let Ok(tag) = std::env::var(HELPER_ENV) else {
        return;
    };
    let names = ServiceNames::new(&format!("{tag}/"), "arm");
    let mut plant = PlantPorts::open(&names, &format!("{tag}_plant")).expect("plant");
    plant.publish_state(&state(1)).expect("publish");
    // Die without running destructors: the node and its services go stale.
    std::process::exit(0);
}

#[test]
fn dead_node_cleanup_removes_crashed_plant() {
    let fx = Fixture::new("dead_node");
    let module = module_path!();
    let module = module.split_once("::").map_or(module, |(_, rest)| rest);
    let helper = format!("{module}::dead_node_helper");
    let status = Command::new(std::env::current_exe().expect("test binary"))
        .args([helper.as_str(), "--exact", "--ignored", "--test-threads=1"])
        .env(HELPER_ENV, &fx.tag)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .expect("run helper");
    assert!(status.success(), "helper failed: {status}");

    // The helper's node is dead now (unless a concurrent node creation in
    // another test already cleaned it up, which iceoryx2 does by default).
    let before = nodes_named(&fx.tag);
    assert!(before.iter().all(|(_, dead)| *dead), "{before:?}");

    let report = cleanup_dead_nodes().expect("cleanup");
    assert!(report.failed == 0, "{report:?}");
    let after = nodes_named(&fx.tag);
    assert!(after.is_empty(), "dead node survived cleanup: {after:?}");

    // The state service is free again for a new plant.
    {
        let mut plant = fx.plant();
        plant.publish_state(&state(2)).expect("publish");
    }
    fx.assert_no_leftovers();
}

#[test]
fn service_with_foreign_settings_is_refused() {
    let fx = Fixture::new("settings");
    {
        // A foreign tool creates the torque service like this build does but
        // allowing two publishers: iceoryx2 alone would accept it.
        let s = torque_settings();
        let node = NodeBuilder::new()
            .name(&NodeName::new(&fx.node("foreign")).expect("node name"))
            .create::<IpcService>()
            .expect("node");
        let _service = node
            .service_builder(&ServiceName::new(&fx.names.torque_cmd).expect("service name"))
            .publish_subscribe::<TorqueCommand>()
            .max_publishers(2)
            .max_subscribers(s.max_subscribers)
            .max_nodes(s.max_nodes)
            .subscriber_max_buffer_size(s.subscriber_max_buffer_size)
            .subscriber_max_borrowed_samples(s.subscriber_max_borrowed_samples)
            .history_size(s.history_size)
            .enable_safe_overflow(s.enable_safe_overflow)
            .open_or_create()
            .expect("foreign service");
        let err = ControllerPorts::open(&fx.names, &fx.node("controller"))
            .err()
            .expect("foreign settings must be refused");
        assert!(
            matches!(&err, SetupError::SettingsMismatch { service, .. } if **service == fx.names.torque_cmd),
            "{err:?}"
        );
        assert!(!err.to_string().contains('\n'), "{err}");
    }
    fx.assert_no_leftovers();
}
