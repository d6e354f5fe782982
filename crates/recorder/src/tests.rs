use super::*;
use crate::clock::TimeBase;
use crate::messages::JointStateMessage;
use pointwise_core::law::BoundedTorque;
use pointwise_driver::ipc::{fault, JointState, Telemetry, TorqueCommand};
use std::path::{Path, PathBuf};

/// Unix − monotonic offset of the synthetic runs below (ns).
const OFFSET_NS: i128 = 1_765_000_000_000_000_000;

fn scratch(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("pointwise-recorder-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join("run.mcap")
}

fn view() -> ArmView {
    ArmView::of_scara(&pointwise_driver::config::Scenario::new(Default::default()).unwrap())
}

fn create(path: &Path, time: TimeBase) -> Result<Recording, RecordError> {
    let outputs = Outputs {
        file: Some(path.to_path_buf()),
        live: None,
        transform_interval: None,
    };
    Recording::create("scara", &outputs, view(), time, BTreeMap::new())
}

fn realtime() -> TimeBase {
    TimeBase::Realtime {
        unix_minus_monotonic_ns: OFFSET_NS,
    }
}

/// Messages per fed cycle: joint state, command, telemetry, transforms and
/// two tip poses.
const PER_CYCLE: u64 = 6;

fn feed(rec: &mut Recording, from: u64, to: u64) {
    for k in from..to {
        let mut s = JointState::new(k, k * 1_000_000, [0.1, 0.2], [0.0, 0.0]);
        s.publish_time_ns = 1000 + k;
        rec.joint_state(&s, 2000 + 10 * k).unwrap();
        let mut c = TorqueCommand::scara(k + 1, 0, &s, BoundedTorque::ZERO);
        c.tau_nm = pointwise_driver::ipc::messages::padded([k as f64 * 0.001, -0.5]);
        c.publish_time_ns = 1500 + k;
        rec.torque_command(&c, 2001 + 10 * k).unwrap();
        let mut t = Telemetry::new(k + 1, k, k as f64 * 1e-3);
        t.actual_tip_m = [0.48, 0.13 + k as f64 * 1e-4, 0.0];
        t.publish_time_ns = 1700 + k;
        rec.telemetry(&t, 2002 + 10 * k).unwrap();
    }
}

#[test]
fn a_recording_path_in_missing_directories_is_created() {
    let base = scratch("nested");
    let path = base.parent().unwrap().join("a/b/run.mcap");
    let mut rec = create(&path, realtime()).unwrap();
    feed(&mut rec, 0, 3);
    rec.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    // Three cycles and the scene with the first.
    assert_eq!(
        mcap::MessageStream::new(&bytes).unwrap().count() as u64,
        3 * PER_CYCLE + 1
    );
    // A path under a regular file cannot be created: a clear error, no panic.
    let under_file = path.join("x.mcap");
    let Err(err) = create(&under_file, realtime()) else {
        panic!("created a file under a file");
    };
    assert!(err.to_string().contains("x.mcap"), "{err}");
    let _ = std::fs::remove_dir_all(base.parent().unwrap());
}

#[test]
fn sequence_gaps_count_as_dropped_resends_and_restarts_do_not() {
    let mut c = ChannelStats::default();
    for s in [5, 6, 6, 9, 10, 2, 3] {
        c.observe(s);
    }
    assert_eq!(c.received, 7);
    assert_eq!(c.dropped, 2, "7 and 8 were skipped");
    assert_eq!(c.resent, 1);
    assert_eq!(c.restarts, 1);
    assert_eq!(c.first_sequence, Some(5));
    assert_eq!(c.last_sequence, Some(3));
}

#[test]
fn a_finished_file_has_summary_channels_schemas_metadata_and_unix_times() {
    let path = scratch("finished");
    let mut rec = create(&path, realtime()).unwrap();
    feed(&mut rec, 0, 50);
    let stats = rec.finish().unwrap();
    assert_eq!(stats.messages_written, 50 * PER_CYCLE + 1);
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    let mut topics: Vec<(String, String, String, String)> = summary
        .channels
        .values()
        .map(|c| {
            let s = c.schema.as_ref().unwrap();
            (
                c.topic.clone(),
                s.name.clone(),
                s.encoding.clone(),
                c.message_encoding.clone(),
            )
        })
        .collect();
    topics.sort();
    let t = Topics::new("scara");
    let json = |topic: String, name: &str| (topic, name.into(), "jsonschema".into(), "json".into());
    let proto =
        |topic: String, name: &str| (topic, name.into(), "protobuf".into(), "protobuf".into());
    let mut expected = vec![
        json(t.joint_state, "pointwise.JointState"),
        json(t.telemetry, "pointwise.Telemetry"),
        json(t.torque_cmd, "pointwise.TorqueCommand"),
        proto(t.transforms, "foxglove.FrameTransforms"),
        proto(t.scene, "foxglove.SceneUpdate"),
        proto(t.tip_actual, "foxglove.PoseInFrame"),
        proto(t.tip_desired, "foxglove.PoseInFrame"),
    ];
    expected.sort();
    // The log channel has no message yet (no bit changed), so it may be absent.
    topics.retain(|c| !c.0.ends_with("/log"));
    assert_eq!(topics, expected);
    assert_eq!(
        summary.stats.as_ref().unwrap().message_count,
        50 * PER_CYCLE + 1
    );
    let names: Vec<&str> = summary
        .metadata_indexes
        .iter()
        .map(|m| m.name.as_str())
        .collect();
    assert_eq!(names, vec![sink::RUN_METADATA, sink::RECORDER_METADATA]);
    let meta = mcap::read::metadata(&bytes, &summary.metadata_indexes[1]).unwrap();
    assert_eq!(meta.metadata["torque_cmd.received"], "50");
    assert_eq!(meta.metadata["dropped"], "0");

    let unix = |monotonic: u64| (i128::from(monotonic) + OFFSET_NS) as u64;
    let (mut torque, mut telemetry) = (0, 0);
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        // Log and publish time: the sender's monotonic stamp mapped to Unix.
        assert_eq!(m.publish_time, m.log_time);
        assert!(m.log_time > 1_700_000_000_000_000_000, "Unix epoch ns");
        let topic = m.channel.topic.as_str();
        if topic.ends_with("torque_cmd") {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            let k = v["state_sequence"].as_u64().unwrap();
            assert_eq!(m.log_time, unix(1500 + k));
            assert_eq!(v["publish_time_ns"].as_u64(), Some(1500 + k));
            assert_eq!(v["tau_nm"][0].as_f64().unwrap(), k as f64 * 0.001);
            torque += 1;
        } else if topic.ends_with("telemetry") {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            let k = v["state_sequence"].as_u64().unwrap();
            assert_eq!(m.log_time, unix(1700 + k));
            assert_eq!(v["faults"]["overrun"], false);
            telemetry += 1;
        }
    }
    assert_eq!((torque, telemetry), (50, 50));
    let _ = std::fs::remove_dir_all(path.parent().unwrap());
}

#[test]
fn lockstep_files_messages_under_simulated_time_from_the_first_arrival() {
    let path = scratch("lockstep");
    let mut rec = create(
        &path,
        TimeBase::Lockstep {
            start_unix_ns: None,
        },
    )
    .unwrap();
    // 100 cycles of 1 ms simulated time that "arrive" within 100 µs.
    for k in 0..100u64 {
        let s = JointState::new(k, k * 1_000_000, [0.1, 0.2], [0.0, 0.0]);
        rec.joint_state(&s, 1_765_000_000_000_000_000 + k * 1000)
            .unwrap();
        let t = Telemetry::new(k + 1, k, k as f64 * 1e-3);
        rec.telemetry(&t, 1_765_000_000_000_000_000 + k * 1000 + 1)
            .unwrap();
    }
    rec.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic.ends_with("joint_state") {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            let k = v["sequence"].as_u64().unwrap();
            assert_eq!(m.log_time, 1_765_000_000_000_000_000 + k * 1_000_000);
        }
    }
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let s = summary.stats.unwrap();
    assert_eq!(
        s.message_end_time - s.message_start_time,
        99_000_000,
        "99 ms of control time, not the 0.1 ms it took"
    );
    let _ = std::fs::remove_dir_all(path.parent().unwrap());
}

#[test]
fn fault_changes_become_log_lines() {
    let path = scratch("faults");
    let mut rec = create(&path, realtime()).unwrap();
    for (k, flags) in [0, 0, fault::QP_FAILED, fault::QP_FAILED, 0]
        .into_iter()
        .enumerate()
    {
        let mut t = Telemetry::new(k as u64 + 1, k as u64, k as f64 * 1e-3);
        t.fault_flags = flags;
        rec.telemetry(&t, 0).unwrap();
    }
    rec.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let logs: Vec<Vec<u8>> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic.ends_with("/log"))
        .map(|m| m.data.into_owned())
        .collect();
    assert_eq!(logs.len(), 2, "raised once, cleared once");
    // The protobuf strings are readable in the bytes.
    let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
    assert!(
        text(&logs[0]).contains("set qp_failed"),
        "{}",
        text(&logs[0])
    );
    assert!(text(&logs[1]).contains("cleared qp_failed"));
    let _ = std::fs::remove_dir_all(path.parent().unwrap());
}

#[test]
fn after_a_kill_everything_up_to_the_last_flush_is_readable() {
    let path = scratch("killed");
    let mut rec = create(&path, realtime()).unwrap();
    feed(&mut rec, 0, 40);
    rec.flush().unwrap();
    // Written after the last flush: held in memory, never on disk.
    feed(&mut rec, 40, 45);
    // What a SIGKILL leaves: the file as it is now.
    let bytes = std::fs::read(&path).unwrap();
    std::mem::forget(rec); // never finished
    assert!(
        matches!(mcap::Summary::read(&bytes), Ok(None)),
        "a footer without a summary section"
    );
    let mut ok = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        m.unwrap_or_else(|e| panic!("complete MCAP up to the flush: {e}"));
        ok += 1;
    }
    assert_eq!(
        ok,
        40 * PER_CYCLE + 1,
        "every message up to the flush, nothing after"
    );
    let _ = std::fs::remove_dir_all(path.parent().unwrap());
}

#[test]
fn a_live_only_recording_writes_no_file_and_serves_on_a_port() {
    let outputs = Outputs {
        file: None,
        live: Some("127.0.0.1:0".parse().unwrap()),
        transform_interval: None,
    };
    let mut rec =
        Recording::create("scara", &outputs, view(), realtime(), BTreeMap::new()).unwrap();
    assert!(rec.live_port().is_some_and(|p| p != 0));
    feed(&mut rec, 0, 2);
    assert_eq!(rec.stats().messages_written, 2 * PER_CYCLE + 1);
    rec.finish().unwrap();
    let _ = JointStateMessage::from(&JointState::default());
}

#[test]
fn lockstep_commands_take_the_time_of_the_state_they_answer_even_drained_late() {
    let path = scratch("lockstep-commands");
    let mut rec = create(
        &path,
        TimeBase::Lockstep {
            start_unix_ns: None,
        },
    )
    .unwrap();
    let arrived = 1_765_000_000_000_000_000;
    // The recorder drains three states before the three commands that
    // answer them.
    let states: Vec<JointState> = (0..3)
        .map(|k| JointState::new(k, k * 1_000_000, [0.1, 0.2], [0.0, 0.0]))
        .collect();
    for s in &states {
        rec.joint_state(s, arrived).unwrap();
    }
    for (k, s) in states.iter().enumerate() {
        let c = TorqueCommand::scara(k as u64 + 1, 0, s, BoundedTorque::ZERO);
        rec.torque_command(&c, arrived + 5).unwrap();
    }
    rec.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let mut times = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic.ends_with("torque_cmd") {
            times.push(m.log_time - arrived);
        }
    }
    assert_eq!(times, [0, 1_000_000, 2_000_000]);
    let _ = std::fs::remove_dir_all(path.parent().unwrap());
}

#[test]
fn the_model_topic_is_known_by_its_name_alone() {
    assert!(Topics::is_model(&Topics::new("panda").model));
    for other in [
        Topics::new("panda").scene,
        "/pointwise//model".to_string(),
        "/pointwise/a/b/model".to_string(),
        "/other/panda/model".to_string(),
    ] {
        assert!(!Topics::is_model(&other), "{other}");
    }
}
