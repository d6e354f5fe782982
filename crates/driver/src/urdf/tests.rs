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
fn visuals_are_drawn_in_the_frame_of_the_nearest_arm_link() {
    let arm = load_arm(
        &config_file("robots/panda/panda.urdf"),
        Some("panda_hand_tcp"),
    )
    .unwrap();
    // link0..link7, the hand and two fingers: one mesh each.
    assert_eq!(arm.visuals.len(), 11);
    let of = |link: &str| arm.visuals.iter().find(|v| v.link == link).unwrap();
    for i in 0..=7 {
        let v = of(&format!("panda_link{i}"));
        assert_eq!(v.frame, v.link);
        assert_eq!(v.pose, Isometry3::identity());
        assert_eq!(
            v.shape,
            VisualShape::Mesh {
                filename: format!("meshes/visual/link{i}.dae"),
                scale: [1.0; 3]
            }
        );
    }
    // The hand hangs from link7 through link8 (0.107 m along z) and the
    // hand joint (-45° about z); the left finger 0.0584 m further along z.
    let hand = of("panda_hand");
    assert_eq!(hand.frame, "panda_link7");
    assert!((hand.pose.translation.vector - Vector3::new(0.0, 0.0, 0.107)).norm() < 1e-12);
    let turned = hand.pose.rotation * Vector3::x();
    let expected = Vector3::new(1.0, -1.0, 0.0) / 2f64.sqrt();
    assert!((turned - expected).norm() < 1e-12, "{turned}");
    let finger = of("panda_leftfinger");
    assert_eq!(finger.frame, "panda_link7");
    assert!(
        (finger.pose.translation.vector - Vector3::new(0.0, 0.0, 0.107 + 0.0584)).norm() < 1e-12
    );
    // A primitive shape and a visual with a NaN origin (dropped, not drawn at NaN).
    let boxed = panda_with(
        "<visual><geometry><mesh filename=\"meshes/visual/link3.dae\"/></geometry></visual>",
        "<visual><origin xyz=\"0 0 0.1\"/><geometry><box size=\"0.1 0.2 0.3\"/></geometry></visual>\
         <visual><origin xyz=\"NaN 0 0\"/><geometry><sphere radius=\"0.05\"/></geometry></visual>",
    )
    .unwrap();
    let link3: Vec<_> = boxed
        .visuals
        .iter()
        .filter(|v| v.link == "panda_link3")
        .collect();
    assert_eq!(link3.len(), 1);
    assert_eq!(
        link3[0].shape,
        VisualShape::Box {
            size_m: [0.1, 0.2, 0.3]
        }
    );
    assert_eq!(
        link3[0].pose.translation.vector,
        Vector3::new(0.0, 0.0, 0.1)
    );
}

#[test]
fn files_that_are_no_serial_arm_are_refused_by_name() {
    let link = |name: &str| {
        format!(
            "<link name=\"{name}\"><inertial><mass value=\"1\"/>\
             <inertia ixx=\"0.01\" ixy=\"0\" ixz=\"0\" iyy=\"0.01\" iyz=\"0\" izz=\"0.01\"/>\
             </inertial></link>"
        )
    };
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

/// The Panda's URDF text.
fn panda_text() -> String {
    std::fs::read_to_string(config_file("robots/panda/panda.urdf")).unwrap()
}

/// The URDF `text` with the `<inertial>` of the link `link` removed.
fn without_inertial(text: &str, link: &str) -> String {
    let at = text.find(&format!("<link name=\"{link}\">")).unwrap();
    let start = at + text[at..].find("<inertial>").unwrap();
    let end = start + text[start..].find("</inertial>").unwrap() + "</inertial>".len();
    assert!(
        !text[at..start].contains("</link>"),
        "{link} has an inertial"
    );
    format!("{}{}", &text[..start], &text[end..])
}

/// The Panda with `from` replaced by `to` (once; `from` must be there).
fn panda_with(from: &str, to: &str) -> Result<Arm, UrdfError> {
    let text = panda_text();
    assert!(text.contains(from), "{from:?} is not in the Panda's URDF");
    parse_arm(&text.replacen(from, to, 1), Some("panda_hand_tcp"))
}

#[test]
fn graphs_that_are_no_tree_are_refused_before_any_walk() {
    // A link with two parents: joint 7 also ends at link 3.
    let second_parent = "<joint name=\"extra\" type=\"fixed\"><parent link=\"panda_link7\"/>\
                         <child link=\"panda_link3\"/></joint></robot>";
    assert_eq!(
        panda_with("</robot>", second_parent),
        Err(UrdfError::TwoParents {
            link: "panda_link3".into(),
            joints: ["panda_joint3".into(), "extra".into()]
        })
    );
    // Re-parented: joint 3 hangs link 3 from link 5, its own descendant.
    let looped = panda_with(
        "<parent link=\"panda_link2\" />",
        "<parent link=\"panda_link5\" />",
    )
    .unwrap_err();
    assert_eq!(
        looped,
        UrdfError::Loop {
            links: vec![
                "panda_link3".into(),
                "panda_link4".into(),
                "panda_link5".into()
            ]
        }
    );
    assert!(
        looped.to_string().contains(
            "loop (\"panda_link3\" → \"panda_link4\" → \"panda_link5\" → \"panda_link3\")"
        ),
        "{looped}"
    );
    let own_parent = panda_with(
        "<parent link=\"panda_link2\" />",
        "<parent link=\"panda_link3\" />",
    );
    assert_eq!(
        own_parent,
        Err(UrdfError::Loop {
            links: vec!["panda_link3".into()]
        })
    );
    assert_eq!(
        panda_with(
            "<child link=\"panda_link4\" />",
            "<child link=\"panda_link44\" />"
        ),
        Err(UrdfError::UnknownLink {
            joint: "panda_joint4".into(),
            link: "panda_link44".into()
        })
    );
    assert_eq!(
        panda_with("</robot>", "<link name=\"panda_link2\"/></robot>"),
        Err(UrdfError::DuplicateName {
            element: "link",
            name: "panda_link2".into()
        })
    );
}

#[test]
fn numbers_no_arm_has_are_refused_naming_their_joint_or_link() {
    let not_finite = panda_with("xyz=\"0 -0.316 0\"", "xyz=\"0 NaN 0\"").unwrap_err();
    assert_eq!(
        not_finite.to_string(),
        "joint \"panda_joint3\": origin xyz (0 NaN 0) is not finite"
    );
    assert!(matches!(
        panda_with("<mass value=\"3.228604\" />", "<mass value=\"inf\" />"),
        Err(UrdfError::NotFinite { element, field: "inertial mass", .. }) if element == "link \"panda_link3\""
    ));
    assert_eq!(
        panda_with("<axis xyz=\"0 0 1\" />", "<axis xyz=\"0 0 0\" />"),
        Err(UrdfError::ZeroAxis {
            joint: "panda_joint1".into()
        })
    );
    let upside_down = panda_with(
        "lower=\"-3.0718\" upper=\"-0.0698\"",
        "lower=\"-0.0698\" upper=\"-3.0718\"",
    )
    .unwrap_err();
    assert_eq!(
        upside_down.to_string(),
        "joint \"panda_joint4\": limit lower -0.0698 is above limit upper -3.0718"
    );
    assert!(matches!(
        panda_with("lower=\"-3.0718\"", "lower=\"nan\""),
        Err(UrdfError::Limit { joint, .. }) if joint == "panda_joint4"
    ));
    assert!(matches!(
        panda_with("effort=\"12.0\"", "effort=\"-12.0\""),
        Err(UrdfError::Limit { joint, .. }) if joint == "panda_joint5"
    ));
    // Link 4: izz above ixx + iyy.
    assert_eq!(
        panda_with("izz=\"0.028323\"", "izz=\"0.5\""),
        Err(UrdfError::Inertial {
            link: "panda_link4".into()
        })
    );
}

#[test]
fn a_moving_link_without_mass_is_refused_and_a_massless_flange_is_not() {
    // No <inertial> anywhere: the first moving link has no mass.
    let mut bare = panda_text();
    while let Some(start) = bare.find("<inertial>") {
        let end = bare.find("</inertial>").unwrap() + "</inertial>".len();
        bare.replace_range(start..end, "");
    }
    assert!(bare.contains("<link name=\"panda_link7\">"));
    let error = parse_arm(&bare, Some("panda_hand_tcp")).unwrap_err();
    assert!(
        matches!(&error, UrdfError::Chain { joint: Some(j), link, error: ChainError::NoMass { link: 0 } }
            if j == "panda_joint1" && link == "panda_link1"),
        "{error:?}"
    );
    assert!(
        error
            .to_string()
            .starts_with("joint \"panda_joint1\" moves link \"panda_link1\": the link has no mass"),
        "{error}"
    );
    // Link 5 alone massless: refused by name, though the links beyond it
    // would keep the mass matrix regular.
    let error = parse_arm(
        &without_inertial(&panda_text(), "panda_link5"),
        Some("panda_hand_tcp"),
    );
    assert!(
        matches!(&error, Err(UrdfError::Chain { joint: Some(j), error: ChainError::NoMass { link: 4 }, .. })
            if j == "panda_joint5"),
        "{error:?}"
    );
    // A mass without its inertia is fine (a point); an inertia without mass is no body.
    assert!(matches!(
        panda_with("<mass value=\"1.225946\" />", "<mass value=\"0\" />"),
        Err(UrdfError::Inertial { link }) if link == "panda_link5"
    ));
    // The flange (link 8) and the TCP frame have no mass, and without its
    // inertial neither has the hand: all are fixed to link 7, which carries them.
    let handless = parse_arm(
        &without_inertial(&panda_text(), "panda_hand"),
        Some("panda_hand_tcp"),
    );
    assert!(handless.is_ok(), "{handless:?}");
    assert!(load_arm(
        &config_file("robots/panda/panda.urdf"),
        Some("panda_hand_tcp")
    )
    .is_ok());
}
