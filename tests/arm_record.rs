//! Recording a URDF arm: the Franka Panda of `config/panda.toml` launched in
//! lockstep with `--record` (controller, plant-sim and recorder as real
//! processes over real iceoryx2 shared memory), and `pointwise record`
//! loading the arm scenario itself. The file is read back with the mcap
//! crate, its Foxglove messages decoded with the Foxglove SDK's own types.

mod common;

use common::*;
use foxglove::messages::{FrameTransforms, PoseInFrame, SceneUpdate};
use foxglove::Decode;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use std::path::Path;
use std::process::Command;
use std::time::Duration;

/// The Panda's frames, base to tip, as its URDF names them (the tip link is
/// `[robot] tip` of config/panda.toml).
const PANDA_FRAMES: [&str; 9] = [
    "panda_link0",
    "panda_link1",
    "panda_link2",
    "panda_link3",
    "panda_link4",
    "panda_link5",
    "panda_link6",
    "panda_link7",
    "panda_hand_tcp",
];

/// Every message of a recording: (topic, data) in file order.
fn messages(path: &Path) -> Vec<(String, Vec<u8>)> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.channel.topic.clone(), m.data.to_vec())
        })
        .collect()
}

fn on<'a>(all: &'a [(String, Vec<u8>)], topic: &str) -> Vec<&'a [u8]> {
    let topic = format!("/pointwise/panda/{topic}");
    all.iter()
        .filter(|(t, _)| *t == topic)
        .map(|(_, d)| d.as_slice())
        .collect()
}

fn json(data: &[u8]) -> serde_json::Value {
    serde_json::from_slice(data).unwrap()
}

/// A telemetry point (`{"x", "y", "z"}`, m).
fn xyz(v: &serde_json::Value) -> Vector3<f64> {
    let c = |k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k} of {v}"));
    Vector3::new(c("x"), c("y"), c("z"))
}

/// The base → tip pose the transforms compose to, following the frame names.
fn base_to_tip(t: &FrameTransforms) -> Isometry3<f64> {
    let mut pose = Isometry3::identity();
    for (f, (parent, child)) in t
        .transforms
        .iter()
        .zip(PANDA_FRAMES.iter().zip(&PANDA_FRAMES[1..]))
    {
        assert_eq!(
            (f.parent_frame_id.as_str(), f.child_frame_id.as_str()),
            (*parent, *child)
        );
        let (d, r) = (f.translation.unwrap(), f.rotation.unwrap());
        pose *= Isometry3::from_parts(
            Translation3::new(d.x, d.y, d.z),
            UnitQuaternion::from_quaternion(Quaternion::new(r.w, r.x, r.y, r.z)),
        );
    }
    assert_eq!(t.transforms.len(), PANDA_FRAMES.len() - 1);
    pose
}

/// Checks a Panda recording of `commands` control cycles (telemetry
/// sequences 1..=commands): every sequence once, 7-joint states, frames by
/// link name composing to the telemetry's tip, tip poses and the scene in
/// the base link's frame.
/// Nanoseconds of a Foxglove timestamp.
fn ns(t: &foxglove::messages::Timestamp) -> u64 {
    u64::from(t.sec()) * 1_000_000_000 + u64::from(t.nsec())
}

/// The mesh files of config/robots/panda, by name.
fn panda_mesh(name: &str) -> Vec<u8> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/robots/panda/meshes/visual");
    std::fs::read(dir.join(name)).unwrap()
}

/// Checks a Panda recording of `commands` control cycles whose transforms
/// were recorded at `transform_hz` (`None`: every cycle, 1 kHz).
fn check_panda_recording(path: &Path, commands: u64, transform_hz: Option<u64>) {
    let all = messages(path);
    let telemetry: Vec<serde_json::Value> = on(&all, "telemetry").into_iter().map(json).collect();
    let mut sequences: Vec<u64> = telemetry
        .iter()
        .map(|t| t["sequence"].as_u64().unwrap())
        .collect();
    sequences.sort_unstable();
    assert_eq!(
        sequences,
        (1..=commands).collect::<Vec<_>>(),
        "every telemetry sequence once"
    );
    let states = on(&all, "joint_state");
    assert!(states.len() as u64 >= commands);
    for s in &states {
        let s = json(s);
        assert_eq!(s["joint_count"], 7, "{s}");
        assert_eq!(s["q_rad"].as_array().unwrap().len(), 7, "{s}");
    }
    let transforms = on(&all, "transforms");
    let actual = on(&all, "tip/actual");
    let desired = on(&all, "tip/desired");
    assert_eq!(actual.len(), telemetry.len());
    assert_eq!(desired.len(), telemetry.len());
    let n = telemetry.len();
    // One transforms message per telemetry record (or one per 1/HZ of
    // control time, the first with the first record), the two poses always.
    let every = transform_hz.map_or(1, |hz| 1000 / hz) as usize;
    assert_eq!(
        transforms.len(),
        n.div_ceil(every),
        "every {every}th record"
    );
    let decoded: Vec<FrameTransforms> = transforms
        .iter()
        .map(|d| FrameTransforms::decode(*d).unwrap())
        .collect();
    let stamp = |f: &FrameTransforms| ns(f.transforms[0].timestamp.as_ref().unwrap());
    let time_ns = |k: usize| (telemetry[k]["time_s"].as_f64().unwrap() * 1e9).round() as u64;
    for (j, f) in decoded.iter().enumerate() {
        let since_first = stamp(f) - stamp(&decoded[0]);
        assert_eq!(
            since_first,
            time_ns(j * every) - time_ns(0),
            "transforms {j}"
        );
    }
    let m = decoded.len();
    let mut moved = 0.0_f64;
    for (j, k) in [0, m / 4, m / 2, 3 * m / 4, m - 1].map(|j| (j, j * every)) {
        let tip = xyz(&telemetry[k]["actual_tip_m"]);
        let composed = base_to_tip(&decoded[j]).translation.vector;
        assert!(
            (composed - tip).norm() < 1e-9,
            "record {k}: frames give {composed}, telemetry {tip}"
        );
        for (pose, field) in [(actual[k], "actual_tip_m"), (desired[k], "desired_tip_m")] {
            let pose = PoseInFrame::decode(pose).unwrap();
            assert_eq!(pose.frame_id, PANDA_FRAMES[0]);
            let p = pose.pose.unwrap().position.unwrap();
            let want = xyz(&telemetry[k][field]);
            assert_eq!([p.x, p.y, p.z], [want.x, want.y, want.z], "record {k}");
        }
        moved = moved.max((tip - xyz(&telemetry[0]["actual_tip_m"])).norm());
    }
    // The circle's 10 cm radius: the tip did go round, in 3-D.
    assert!(moved > 0.05, "the tip moved {moved} m");

    let scenes = on(&all, "scene");
    assert!(!scenes.is_empty());
    let scene = SceneUpdate::decode(scenes[0]).unwrap();
    let path = scene
        .entities
        .iter()
        .find(|e| e.id == "desired_path")
        .unwrap();
    assert_eq!(path.frame_id, PANDA_FRAMES[0]);
    let points = &path.lines[0].points;
    assert!(points.len() > 100);
    // The tilted circle: its points are not in one horizontal plane.
    let (lo, hi) = points.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| {
        (lo.min(p.z), hi.max(p.z))
    });
    assert!(hi - lo > 0.05, "path z from {lo} to {hi}");
    // The Panda is drawn by its meshes, so the scene has no link boxes.
    assert!(scene.entities.iter().all(|e| e.cubes.is_empty()));

    // Its true geometry, once: every URDF visual locked to its frame, the
    // mesh files' bytes embedded as COLLADA.
    let models = on(&all, "model");
    assert_eq!(models.len(), 1, "the meshes are recorded once");
    let model = SceneUpdate::decode(models[0]).unwrap();
    assert_eq!(model.entities.len(), 11);
    for e in &model.entities {
        assert!(
            PANDA_FRAMES.contains(&e.frame_id.as_str()),
            "{}",
            e.frame_id
        );
        assert!(e.frame_locked);
        let [m] = e.models.as_slice() else {
            panic!("{}: {} models", e.id, e.models.len())
        };
        assert_eq!(m.media_type, "model/vnd.collada+xml");
        assert!(!m.override_color);
        let link = e.id.split('/').next().unwrap();
        let file = match link {
            "panda_hand" => "hand.dae".to_string(),
            "panda_leftfinger" | "panda_rightfinger" => "finger.dae".to_string(),
            other => format!("{}.dae", other.trim_start_matches("panda_")),
        };
        assert!(
            m.data == panda_mesh(&file),
            "{}: not the bytes of {file}",
            e.id
        );
    }
}

/// `None` when python3 has the three packages, else why not.
fn python_packages_missing() -> Option<String> {
    python_imports_missing("mcap, jsonschema, google.protobuf")
}

#[test]
fn a_lockstep_panda_launch_records_every_cycle_in_3d_by_urdf_link_names() {
    let _turn = take_turn();
    let env = TestEnv::new("arm-record");
    let cfg = panda_config(&env, "lockstep");
    let (dir, path) = (env.path("run"), env.path("panda.mcap"));
    let out = Command::new(pointwise_bin())
        .args(["launch", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&dir)
        .arg("--record")
        .arg(&path)
        .output()
        .unwrap();
    assert_success("launch --record", &out);
    let s = read_json(&dir.join("summary.json"));
    assert_eq!(s["telemetry_dropped"], 0);
    assert_eq!(s["samples"], 2514);
    let commands = s["commands_checked"].as_u64().unwrap();
    check_panda_recording(&path, commands, None);

    // The run metadata names the arm's URDF by absolute path.
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let index = summary
        .metadata_indexes
        .iter()
        .find(|m| m.name == "pointwise.run")
        .unwrap();
    let run = mcap::read::metadata(&bytes, index).unwrap().metadata;
    assert_eq!(run["robot"], "panda");
    assert_eq!(run["clock"], "lockstep");
    let urdf = std::fs::canonicalize(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("config/robots/panda/panda.urdf"),
    )
    .unwrap();
    assert!(
        run["config_toml"].contains(&format!("urdf = {:?}", urdf.display().to_string())),
        "{}",
        run["config_toml"]
    );

    // info reads it: every channel counted, complete, nothing dropped.
    let out = Command::new(pointwise_bin())
        .arg("info")
        .arg(&path)
        .output()
        .unwrap();
    assert_success("info", &out);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("complete:  yes"), "{text}");
    assert!(text.contains("recorder:  dropped 0 "), "{text}");
    for topic in ["telemetry", "transforms", "torque_cmd"] {
        let line = text
            .lines()
            .find(|l| {
                l.trim_start()
                    .starts_with(&format!("/pointwise/panda/{topic} "))
            })
            .unwrap_or_else(|| panic!("no {topic} in {text}"));
        let count: u64 = line.split_whitespace().nth(1).unwrap().parse().unwrap();
        assert_eq!(count, commands, "{line}");
    }

    // Every message validates against its channel's schema, independently.
    if let Some(why) = python_packages_missing() {
        let required = std::env::var("POINTWISE_REQUIRE_CROSSCHECKS").is_ok_and(|v| v == "1");
        assert!(!required, "POINTWISE_REQUIRE_CROSSCHECKS=1 but: {why}");
        eprintln!("SKIPPED the Python check: needs `pip install mcap jsonschema protobuf` ({why})");
        return;
    }
    let v = validate_recording(&path);
    assert_eq!(v["by_schema"]["pointwise.Telemetry"], commands, "{v}");
    assert_eq!(v["by_schema"]["foxglove.FrameTransforms"], commands, "{v}");
    assert_eq!(v["by_schema"]["foxglove.PoseInFrame"], 2 * commands, "{v}");
    assert_eq!(v["messages"], v["validated"], "{v}");
}

#[test]
fn pointwise_record_loads_an_arm_scenario_and_records_its_launch() {
    let _turn = take_turn();
    let env = TestEnv::new("arm-record-cli");
    let cfg = panda_config(&env, "lockstep");
    let (path, ready) = (env.path("panda.mcap"), env.path("ready"));
    let recorder = Daemon::spawn(
        "record",
        Command::new(pointwise_bin())
            .args([
                "record",
                "--from-start",
                "--transform-hz",
                "250",
                "--config",
            ])
            .arg(&cfg)
            .arg("--out")
            .arg(&path)
            .arg("--ready-file")
            .arg(&ready),
    );
    wait_for_file(&ready, Duration::from_secs(20));
    let dir = env.path("run");
    run_pointwise(&["launch"], &cfg, &dir);
    recorder.signal(libc::SIGINT);
    let out = recorder.wait(Duration::from_secs(20));
    assert_success("record", &out);
    let s = read_json(&dir.join("summary.json"));
    assert_eq!(s["telemetry_dropped"], 0);
    check_panda_recording(&path, s["commands_checked"].as_u64().unwrap(), Some(250));

    // A broken arm scenario is one line naming the field, nothing recorded.
    let bad = env.path("bad.toml");
    let text = std::fs::read_to_string(&cfg).unwrap();
    let urdf_line = text.lines().find(|l| l.starts_with("urdf = ")).unwrap();
    std::fs::write(&bad, text.replace(urdf_line, "urdf = \"missing.urdf\"")).unwrap();
    let missing = env.path("never.mcap");
    let out = Command::new(pointwise_bin())
        .args(["record", "--duration", "1", "--config"])
        .arg(&bad)
        .arg("--out")
        .arg(&missing)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("robot.urdf"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(!missing.exists());
}
