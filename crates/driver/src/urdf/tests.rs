//! The URDF reader on the project's own files: the SCARA matches the
//! closed-form model, the Panda and the UR5 give their published joints and
//! limits, and files that describe no serial arm are refused by name.

use super::*;
use nalgebra::SVector;
use pointwise_core::model::{scara_chain, ScaraParams};
use pointwise_core::rng::SplitMix64;

fn config_file(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../config")
        .join(name)
}

#[test]
fn the_scara_urdf_is_the_closed_form_arm_to_1e_12() {
    let arm = load_arm(&config_file("scara.urdf"), None).unwrap();
    assert_eq!(arm.tip_link, "tip");
    let names: Vec<&str> = arm.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, ["shoulder", "elbow"]);
    assert_eq!(arm.joints[0].limits.effort, Some(4.0));
    assert_eq!(arm.joints[1].limits.effort, Some(2.0));
    let from_file = arm.chain::<2>(Vector3::new(0.0, 0.0, -9.81)).unwrap();
    let reference = scara_chain(&ScaraParams::PAPER).unwrap();
    let mut rng = SplitMix64::new(3);
    for _ in 0..1000 {
        let q = SVector::<f64, 2>::from_fn(|_, _| rng.uniform(-3.0, 3.0));
        let qd = SVector::<f64, 2>::from_fn(|_, _| rng.uniform(-10.0, 10.0));
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs().max(1.0);
        let (m, mr) = (from_file.mass_matrix(&q), reference.mass_matrix(&q));
        assert!(
            m.iter().zip(mr.iter()).all(|(a, b)| close(*a, *b)),
            "{m} vs {mr}"
        );
        // Gravity along the axes loads neither joint.
        let (h, hr) = (from_file.bias(&q, &qd), reference.bias(&q, &qd));
        assert!(
            h.iter().zip(hr.iter()).all(|(a, b)| close(*a, *b)),
            "{h} vs {hr}"
        );
        let (t, tr) = (from_file.tip_position(&q), reference.tip_position(&q));
        assert!(
            t.iter().zip(tr.iter()).all(|(a, b)| close(*a, *b)),
            "{t} vs {tr}"
        );
    }
}

#[test]
fn the_panda_has_seven_joints_under_its_published_limits() {
    let arm = load_arm(
        &config_file("robots/panda/panda.urdf"),
        Some("panda_hand_tcp"),
    )
    .unwrap();
    assert_eq!(arm.base_link, "panda_link0");
    assert_eq!(arm.joints.len(), 7);
    let effort: Vec<f64> = arm
        .joints
        .iter()
        .map(|j| j.limits.effort.unwrap())
        .collect();
    assert_eq!(effort, [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]);
    assert_eq!(arm.joints[3].limits.position, Some((-3.0718, -0.0698)));
    assert_eq!(arm.joints[5].limits.velocity, Some(2.61));
    // The hand (0.73 kg) and both fingers (0.015 kg each) ride on link 7
    // (0.735522 kg) as payload, whichever link of the hand is the tip.
    let link7 = &arm.joints[6].inertia;
    assert!((link7.mass_kg - (0.735522 + 0.73 + 2.0 * 0.015)).abs() < 1e-12);
    let at_flange = load_arm(&config_file("robots/panda/panda.urdf"), Some("panda_link7")).unwrap();
    assert_eq!(&at_flange.joints[6].inertia, link7);
    let chain = arm.chain::<7>(Vector3::new(0.0, 0.0, -9.81)).unwrap();
    // Stretched upright, the tip is about a metre above the base.
    let tip = chain.tip_position(&SVector::<f64, 7>::zeros());
    assert!(tip.z > 0.8 && tip.z < 1.1, "{tip}");
    assert!(matches!(
        arm.chain::<6>(Vector3::zeros()),
        Err(UrdfError::JointCount {
            expected: 6,
            found: 7
        })
    ));
}

#[test]
fn the_ur5_has_six_joints_from_its_world_link() {
    let arm = load_arm(&config_file("robots/ur5/ur5_robot.urdf"), Some("tool0")).unwrap();
    assert_eq!(arm.base_link, "world");
    assert_eq!(arm.joints.len(), 6);
    assert_eq!(arm.joints[0].name, "shoulder_pan_joint");
    assert_eq!(arm.joints[5].name, "wrist_3_joint");
    assert!(arm.chain::<6>(Vector3::new(0.0, 0.0, -9.81)).is_ok());
}

#[test]
fn files_that_are_no_serial_arm_are_refused_by_name() {
    let link = |name: &str| format!("<link name=\"{name}\"/>");
    let joint = |name: &str, kind: &str, parent: &str, child: &str| {
        format!(
            "<joint name=\"{name}\" type=\"{kind}\"><parent link=\"{parent}\"/>\
             <child link=\"{child}\"/><axis xyz=\"0 0 1\"/>\
             <limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint>"
        )
    };
    let robot = |body: String| format!("<robot name=\"r\">{body}</robot>");

    let floating = robot(link("a") + &link("b") + &joint("free", "floating", "a", "b"));
    assert_eq!(
        parse_arm(&floating, None),
        Err(UrdfError::UnsupportedJoint {
            joint: "free".into(),
            kind: "floating".into()
        })
    );
    let two_roots = robot(link("a") + &link("b"));
    assert!(matches!(
        parse_arm(&two_roots, None),
        Err(UrdfError::NoSingleRoot { roots }) if roots.len() == 2
    ));
    let fork = robot(
        link("a")
            + &link("b")
            + &link("c")
            + &joint("j1", "revolute", "a", "b")
            + &joint("j2", "revolute", "a", "c"),
    );
    assert!(matches!(
        parse_arm(&fork, None),
        Err(UrdfError::TipNeeded { .. })
    ));
    assert_eq!(
        parse_arm(&fork, Some("nowhere")),
        Err(UrdfError::UnknownTip {
            tip: "nowhere".into()
        })
    );
    // Named, a fork is fine: the other branch is payload.
    assert_eq!(parse_arm(&fork, Some("c")).unwrap().joints.len(), 1);
    assert!(matches!(
        parse_arm("<robot", None),
        Err(UrdfError::Parse { .. })
    ));
}
