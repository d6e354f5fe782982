use super::*;

#[test]
fn type_names_match_iceoryx2_type_names() {
    // SAFETY: `type_name` is only unsafe because implementors promise
    // uniqueness; calling it is harmless.
    unsafe {
        assert_eq!(
            <JointState as ZeroCopySend>::type_name(),
            JointState::TYPE_NAME
        );
        assert_eq!(
            <TorqueCommand as ZeroCopySend>::type_name(),
            TorqueCommand::TYPE_NAME
        );
        assert_eq!(
            <Telemetry as ZeroCopySend>::type_name(),
            Telemetry::TYPE_NAME
        );
    }
    for name in [
        JointState::TYPE_NAME,
        TorqueCommand::TYPE_NAME,
        Telemetry::TYPE_NAME,
    ] {
        assert!(name.ends_with(&format!("_v{LAYOUT_VERSION}")), "{name}");
    }
}

#[test]
fn control_texts_round_trip_and_are_cut_at_a_character_boundary() {
    let r = ControlRequest::new(request::PARAM_SET, 3, "scara", "law.kv", "[50.0, 50.0]");
    assert_eq!(read_text(&r.robot), Some("scara"));
    assert_eq!(read_text(&r.key), Some("law.kv"));
    assert_eq!(read_text(&r.value), Some("[50.0, 50.0]"));
    let mut field = [0u8; 8];
    write_text(&mut field, "aé€bcdef");
    // 7 bytes fit; '€' (3 bytes from offset 3) ends at 6, 'b' at 7.
    assert_eq!(read_text(&field), Some("aé€b"));
    write_text(&mut field, "ab");
    assert_eq!(read_text(&field), Some("ab"), "old bytes are cleared");
    field[0] = 0xff;
    assert_eq!(read_text(&field), None);
    unsafe {
        assert_eq!(
            <ControlRequest as ZeroCopySend>::type_name(),
            ControlRequest::TYPE_NAME
        );
        assert_eq!(
            <ControlResponse as ZeroCopySend>::type_name(),
            ControlResponse::TYPE_NAME
        );
    }
}

#[test]
fn defaults_speak_this_layout() {
    assert_eq!(JointState::default().check_layout(), Ok(()));
    assert_eq!(TorqueCommand::default().check_layout(), Ok(()));
    assert_eq!(Telemetry::default().check_layout(), Ok(()));
}

#[test]
fn layout_mismatch_is_typed_and_one_line() {
    let s = JointState {
        layout_version: 7,
        ..JointState::default()
    };
    let err = s.check_layout().unwrap_err();
    assert_eq!(
        err,
        LayoutMismatch {
            message: "pointwise_JointState_v2",
            found: 7,
            expected: 2
        }
    );
    assert_eq!(
        err.to_string(),
        "message layout version 7, this build speaks 2"
    );
}

#[test]
fn constructors_fill_n_joints_and_zero_the_rest() {
    let s = JointState::new(1, 2, [0.1, 0.2, 0.3], [1.0, 2.0, 3.0]);
    assert_eq!(s.joint_count, 3);
    assert_eq!(s.positions::<3>(), [0.1, 0.2, 0.3]);
    assert_eq!(s.q_rad[3..], [0.0; 5]);
    assert_eq!(s.qd_rad_s[3..], [0.0; 5]);
    let limits = pointwise_core::arm::ArmTorqueLimits::new([87.0; 7]).unwrap();
    let tau = limits
        .bound(&[100.0, -1.0, 2.0, 3.0, 4.0, 5.0, -90.0].into())
        .0;
    let c = TorqueCommand::new(4, mode::ACTIVE, &s, tau);
    assert_eq!(c.joint_count, 7);
    assert_eq!(c.torques::<7>(), [87.0, -1.0, 2.0, 3.0, 4.0, 5.0, -87.0]);
    assert_eq!(c.tau_nm[7], 0.0);
    assert_eq!(s.check(Some(3)), Ok(()));
    assert_eq!(c.check(Some(7)), Ok(()));
    assert_eq!(c.check(None), Ok(()));
    let t = Telemetry::default();
    assert_eq!((t.joint_count, t.task_dimension), (2, 2));
    assert_eq!(t.check(Some(2)), Ok(()));
}

#[test]
fn another_joint_count_or_a_used_unused_entry_is_refused() {
    let s = JointState::new(1, 2, [0.1, 0.2], [0.0, 0.0]);
    assert_eq!(
        s.check(Some(7)),
        Err(Refusal::Shape(ShapeMismatch::JointCount {
            message: "pointwise_JointState_v2",
            found: 2,
            expected: Some(7)
        }))
    );
    assert_eq!(
        s.check(Some(7)).unwrap_err().to_string(),
        "message for 2 joints, this arm has 7"
    );
    let mut wide = s;
    wide.joint_count = 9;
    assert!(matches!(
        wide.check(None),
        Err(Refusal::Shape(ShapeMismatch::JointCount {
            found: 9,
            expected: None,
            ..
        }))
    ));
    let mut c = TorqueCommand::default();
    c.tau_nm[2] = f64::NAN;
    assert_eq!(
        c.check(Some(2)),
        Err(Refusal::Shape(ShapeMismatch::UnusedEntry {
            message: "pointwise_TorqueCommand_v2",
            field: "tau_nm",
            index: 2
        }))
    );
    c.tau_nm[2] = -0.0;
    assert_eq!(c.check(Some(2)), Ok(()), "-0.0 is 0.0");
    let mut t = Telemetry::default();
    t.kp_per_s2[5] = 1.0;
    assert!(matches!(
        t.check(None),
        Err(Refusal::Shape(ShapeMismatch::UnusedEntry {
            field: "kp_per_s2",
            index: 5,
            ..
        }))
    ));
    t.kp_per_s2[5] = 0.0;
    t.task_dimension = 9;
    assert!(matches!(
        t.check(None),
        Err(Refusal::Shape(ShapeMismatch::TaskDimension { found: 9 }))
    ));
    // The layout is checked first.
    let mut old = wide;
    old.layout_version = 1;
    assert!(matches!(old.check(Some(2)), Err(Refusal::Layout(_))));
}

#[test]
fn scara_helpers_round_trip() {
    let mut t = Telemetry::default();
    t.set_scara_gains([1.0, 2.0, 3.0, 4.0]);
    assert_eq!(t.scara_gains(), [1.0, 2.0, 3.0, 4.0]);
    assert_eq!(t.kv_per_s[..2], [1.0, 2.0]);
    assert_eq!(t.kp_per_s2[..2], [3.0, 4.0]);
    t.set_planar_tip([0.5, 0.1], [0.4, 0.2], [0.1, -0.1]);
    assert_eq!(t.desired_tip_m, [0.5, 0.1, 0.0]);
    assert_eq!(t.task_error[..3], [0.1, -0.1, 0.0]);
    assert_eq!(t.check(Some(2)), Ok(()));
}

#[test]
fn torque_command_answers_state() {
    let mut s = JointState::new(41, 5, [0.1, 0.2], [0.0, 0.0]);
    s.publish_time_ns = 1234;
    let limits = pointwise_core::law::TorqueLimits::new([4.0, 2.0]).unwrap();
    let (tau, _, _) = limits.bound(&pointwise_core::model::Joint2::new(1.0, -1.0));
    let c = TorqueCommand::scara(9, mode::ACTIVE, &s, tau);
    assert_eq!(c.torques::<2>(), [1.0, -1.0]);
    assert_eq!(c.state_sequence, 41);
    assert_eq!(c.state_publish_time_ns, 1234);
    assert_eq!(c.sequence, 9);
    assert_eq!(c.layout_version, LAYOUT_VERSION);
}

#[test]
fn monotonic_is_monotonic_and_nonzero() {
    let a = monotonic_ns();
    let b = monotonic_ns();
    assert!(a > 0);
    assert!(b >= a);
}
