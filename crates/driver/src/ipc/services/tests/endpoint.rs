//! The ports at work: round trips, waits and their timeouts, the newest
//! message, foreign layouts, observers, telemetry that never blocks.

use std::time::{Duration, Instant};

use super::*;
use crate::ipc::messages::{LayoutMismatch, Refusal, ShapeMismatch, Telemetry, LAYOUT_VERSION};
use crate::ipc::monotonic_ns;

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
            let mut plant = PlantPorts::open(&names, &node, 2).expect("plant");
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
fn foreign_layout_is_refused() {
    let fx = Fixture::new("layout");
    {
        let mut plant = fx.plant();
        let mut ctrl = fx.controller();

        let mut bad = state(1);
        bad.layout_version = 7;
        plant.publish_state(&bad).expect("publish foreign layout");
        // Refused: dropped and counted, and the receive goes on as if it had
        // not come (no error that would end the receiving daemon).
        assert_eq!(ctrl.latest_state().expect("no error"), None);
        assert_eq!(ctrl.refused_messages(), 1);
        let refusal = ctrl.last_refused().expect("the refusal is kept");
        assert_eq!(
            refusal,
            Refusal::Layout(LayoutMismatch {
                message: "pointwise_JointState_v2",
                found: 7,
                expected: LAYOUT_VERSION,
            })
        );
        assert_eq!(
            refusal.to_string(),
            "message layout version 7, this build speaks 2"
        );

        // Another arm's state (3 joints for a 2-joint controller) and a
        // state with a non-zero entry past its count: refused and counted
        // the same way.
        let mut three = JointState::new(3, 0, [0.1, 0.2, 0.3], [0.0; 3]);
        three.publish_time_ns = monotonic_ns();
        plant.publish_state(&three).expect("publish 3 joints");
        assert_eq!(ctrl.latest_state().expect("no error"), None);
        assert_eq!(ctrl.refused_messages(), 2);
        assert_eq!(
            ctrl.last_refused(),
            Some(Refusal::Shape(ShapeMismatch::JointCount {
                message: "pointwise_JointState_v2",
                found: 3,
                expected: Some(2),
            }))
        );
        let mut stray = state(3);
        stray.qd_rad_s[5] = 1.0;
        plant.publish_state(&stray).expect("publish stray entry");
        assert_eq!(ctrl.latest_state().expect("no error"), None);
        assert_eq!(ctrl.refused_messages(), 3);
        assert!(matches!(
            ctrl.last_refused(),
            Some(Refusal::Shape(ShapeMismatch::UnusedEntry {
                field: "qd_rad_s",
                index: 5,
                ..
            }))
        ));

        // The refused message is consumed; good messages flow again.
        let good = state(2);
        plant.publish_state(&good).expect("publish");
        assert_eq!(ctrl.latest_state().expect("good state"), Some(good));

        let mut bad_cmd = command(1, &good);
        bad_cmd.layout_version = 0;
        ctrl.publish_torque(&bad_cmd)
            .expect("publish foreign torque");
        let good_cmd = command(2, &good);
        ctrl.publish_torque(&good_cmd).expect("publish");
        assert_eq!(
            plant.wait_torque(Duration::from_secs(5)).expect("no error"),
            Some(good_cmd),
            "the foreign command is skipped, the good one after it taken"
        );
        assert_eq!(plant.refused_messages(), 1);
        assert_eq!(
            plant
                .last_refused()
                .and_then(|r| r.layout())
                .map(|m| m.found),
            Some(0)
        );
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
fn endpoint_methods_serve_both_daemons() {
    let fx = Fixture::new("endpoint");
    {
        let mut plant = fx.plant();
        let mut ctrl = fx.controller();
        assert!(plant.listener().is_some() && ctrl.listener().is_some());
        let telemetry =
            TelemetrySubscriber::open(&fx.names, &fx.node("logger"), 4).expect("telemetry sub");
        assert!(telemetry.listener().is_none(), "telemetry has no event");

        let s = state(4);
        plant.publish(&s).expect("publish state");
        let got = ctrl
            .next(WaitMode::Event, Duration::from_secs(5))
            .expect("next state");
        assert_eq!(got, Some(s));
        let c = command(1, &s);
        ctrl.publish(&c).expect("publish torque");
        let mut seen = Vec::new();
        assert_eq!(plant.drain(|c| seen.push(*c)).expect("drain"), 1);
        assert_eq!(seen, vec![c]);
        assert_eq!(plant.latest().expect("latest"), None);
        assert_eq!(plant.wait(Duration::ZERO).expect("wait"), None);
        assert_eq!(
            plant
                .next(WaitMode::BusyPoll, Duration::ZERO)
                .expect("poll"),
            None
        );
    }
    fx.assert_no_leftovers();
}
