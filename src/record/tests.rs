use super::*;
use crate::ipc::{JointState, Telemetry, TorqueCommand};
use crate::law::BoundedTorque;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pointwise-record-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join("run.mcap")
}

fn feed(sink: &mut McapSink, from: u64, to: u64) {
    for k in from..to {
        let mut s = JointState::new(k, k * 1_000_000, [0.1, 0.2], [0.0, 0.0]);
        s.publish_time_ns = 1000 + k;
        sink.joint_state(&s, 2000 + 10 * k).unwrap();
        let mut c = TorqueCommand::new(k + 1, 0, &s, BoundedTorque::ZERO);
        c.tau_nm = [k as f64 * 0.001, -0.5];
        c.publish_time_ns = 1500 + k;
        sink.torque_command(&c, 2001 + 10 * k).unwrap();
        let mut t = Telemetry::new(k + 1, k, k as f64 * 1e-3);
        t.actual_tip_m = [0.48, 0.13 + k as f64 * 1e-4];
        t.publish_time_ns = 1700 + k;
        sink.telemetry(&t, 2002 + 10 * k).unwrap();
    }
}

#[test]
fn a_recording_path_in_missing_directories_is_created() {
    let base = scratch("nested");
    let path = base.parent().unwrap().join("a/b/run.mcap");
    let mut sink = McapSink::create(&path, "scara", BTreeMap::new()).unwrap();
    feed(&mut sink, 0, 3);
    sink.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(mcap::MessageStream::new(&bytes).unwrap().count(), 3 * 5);
    // A path under a regular file cannot be created: a clear error, no panic.
    let under_file = path.join("x.mcap");
    let Err(err) = McapSink::create(&under_file, "scara", BTreeMap::new()) else {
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
fn a_finished_file_has_summary_channels_schemas_and_metadata() {
    let path = scratch("finished");
    let mut sink = McapSink::create(&path, "scara", BTreeMap::new()).unwrap();
    feed(&mut sink, 0, 50);
    let stats = sink.finish().unwrap();
    assert_eq!(stats.messages_written, 250);
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    let mut topics: Vec<(String, String, String)> = summary
        .channels
        .values()
        .map(|c| {
            let s = c.schema.as_ref().unwrap();
            (c.topic.clone(), s.name.clone(), s.encoding.clone())
        })
        .collect();
    topics.sort();
    let t = Topics::new("scara");
    assert_eq!(
        topics,
        vec![
            (
                t.joint_state,
                "pointwise.JointState".into(),
                "jsonschema".into()
            ),
            (
                t.telemetry,
                "pointwise.Telemetry".into(),
                "jsonschema".into()
            ),
            (
                t.tip_actual,
                "foxglove.PoseInFrame".into(),
                "jsonschema".into()
            ),
            (
                t.tip_desired,
                "foxglove.PoseInFrame".into(),
                "jsonschema".into()
            ),
            (
                t.torque_cmd,
                "pointwise.TorqueCommand".into(),
                "jsonschema".into()
            ),
        ]
    );
    assert_eq!(summary.stats.as_ref().unwrap().message_count, 250);
    let names: Vec<&str> = summary
        .metadata_indexes
        .iter()
        .map(|m| m.name.as_str())
        .collect();
    assert_eq!(names, vec![writer::RUN_METADATA, writer::RECORDER_METADATA]);
    let rec = mcap::read::metadata(&bytes, &summary.metadata_indexes[1]).unwrap();
    assert_eq!(rec.metadata["torque_cmd.received"], "50");
    assert_eq!(rec.metadata["dropped"], "0");

    let (mut torque, mut telemetry, mut poses) = (0, 0, 0);
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        assert_eq!(m.channel.message_encoding, "json");
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        let topic = m.channel.topic.as_str();
        if topic.ends_with("torque_cmd") {
            let k = v["state_sequence"].as_u64().unwrap();
            assert_eq!(m.log_time, 2001 + 10 * k);
            assert_eq!(m.publish_time, 1500 + k);
            assert_eq!(v["tau_nm"][0].as_f64().unwrap(), k as f64 * 0.001);
            torque += 1;
        } else if topic.ends_with("telemetry") {
            let k = v["state_sequence"].as_u64().unwrap();
            assert_eq!(m.log_time, 2002 + 10 * k);
            assert_eq!(m.publish_time, 1700 + k);
            assert_eq!(v["publish_time_ns"].as_u64(), Some(1700 + k));
            telemetry += 1;
        } else if topic.contains("tip") {
            // A pose is stamped with the telemetry record it came from.
            let k = m.sequence as u64 - 1;
            assert_eq!(m.publish_time, 1700 + k);
            assert_eq!(v["timestamp"]["nsec"].as_u64(), Some(1700 + k));
            poses += 1;
        }
    }
    assert_eq!((torque, telemetry, poses), (50, 50, 100));
    let _ = std::fs::remove_dir_all(path.parent().unwrap());
}

#[test]
fn after_a_kill_everything_up_to_the_last_flush_is_readable() {
    let path = scratch("killed");
    let mut sink = McapSink::create(&path, "scara", BTreeMap::new()).unwrap();
    feed(&mut sink, 0, 40);
    sink.flush().unwrap();
    // Written after the last flush: held in memory, never on disk.
    feed(&mut sink, 40, 45);
    // What a SIGKILL leaves: the file as it is now.
    let bytes = std::fs::read(&path).unwrap();
    std::mem::forget(sink); // never finished
    assert!(
        matches!(mcap::Summary::read(&bytes), Ok(None)),
        "a footer without a summary section"
    );
    let mut ok = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        m.unwrap_or_else(|e| panic!("complete MCAP up to the flush: {e}"));
        ok += 1;
    }
    assert_eq!(ok, 40 * 5, "every message up to the flush, nothing after");
    let _ = std::fs::remove_dir_all(path.parent().unwrap());
}
