use super::*;

fn scenario_err(text: &str) -> String {
    let c = Config::parse(text).expect("parses");
    Scenario::new(c).unwrap_err().to_string()
}

#[test]
fn paper_toml_is_the_default_and_gives_1982_steps() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/paper.toml"
    ))
    .unwrap();
    let c = Config::parse(&text).unwrap();
    assert_eq!(c, Config::default());
    let s = Scenario::new(c).unwrap();
    assert_eq!(s.steps, 1982);
    assert_eq!(s.substeps, 10);
    let tip = s.true_model.forward_kinematics(&s.initial_state.q);
    assert!((tip - pointwise_core::model::Task2::new(0.48, 0.13)).norm() < 1e-12);
    assert!(s.initial_state.q[1] > 0.0);
}

#[test]
fn unknown_keys_are_rejected_with_the_line() {
    let e = Config::parse("[timing]\ncontrol_period = 0.001\n").unwrap_err();
    assert!(e.contains("line 2") && e.contains("control_period"), "{e}");
    assert!(Config::parse("[nonsense]\n").is_err());
}

#[test]
fn bad_values_name_their_field() {
    let cases = [
        ("[arm]\nm1_kg = -1.0\n", "arm.m1_kg"),
        ("[arm]\nl2_m = 0.0\n", "arm.l2_m"),
        ("[controller_model]\nmass_scale = 0.0\n", "controller_model.mass_scale"),
        ("[timing]\ncontrol_period_s = 0.0\n", "timing.control_period_s"),
        ("[timing]\ncontrol_period_s = -0.001\n", "timing.control_period_s"),
        ("[timing]\nplant_step_s = 0.0003\n", "timing.plant_step_s"),
        ("[limits]\ntorque_max_nm = [-1.0, 2.0]\n", "limits.torque_max_nm[0]"),
        ("[path]\nkind = \"circle\"\ncenter_m = [0.9, 0.0]\nradius_m = 0.03\nspeed_m_s = 0.1\nlaps = 1.0\n", "path"),
        ("[path]\nkind = \"line\"\nstart_m = [0.6, 0.0]\nend_m = [0.7, 0.0]\nduration_s = 1.0\n", "path"),
        ("[law]\nq_weights = [0.0, 1.0]\n", "law.q_weights"),
        ("[law.pd_optimal]\nhorizon_s = 0.0\n", "law.pd_optimal.horizon_s"),
        ("[law.pd_optimal]\nmax_horizon_s = 0.001\n", "law.pd_optimal.max_horizon_s"),
        ("[law.pd_optimal]\ntarget_overdrive = 0.5\n", "law.pd_optimal.target_overdrive"),
        ("[law.pd_optimal]\nhorizon_release_s = 0.0\n", "law.pd_optimal.horizon_release_s"),
        ("[law.qp]\nmax_sweeps = 0\n", "law.qp.max_sweeps"),
        ("[realtime]\nspin_finish_s = 0.01\n", "realtime.spin_finish_s"),
        ("[robot]\nname = \"a b\"\n", "robot.name"),
        ("[law]\nkp = [1.0, -1.0]\n", "law.kp[1]"),
        ("[law.qp]\ntolerance = nan\n", "law.qp.tolerance"),
        ("[law.singularity]\nmax_damping_m = 0.0\n", "law.singularity.max_damping_m"),
        ("[law.pointwise_optimal]\nridge_relative = -1.0\n", "law.pointwise_optimal.ridge_relative"),
        ("[law.pd_optimal]\ntorque_rate_limit_nm_s = [1.0, 0.0]\n", "law.pd_optimal.torque_rate_limit_nm_s[1]"),
        ("[plant]\ncoulomb_friction_nm = [0.0, -0.1]\n", "plant.coulomb_friction_nm[1]"),
        ("[safety]\ncommand_timeout_periods = 0\n", "safety.command_timeout_periods"),
        ("[safety]\njoint_position_limits_rad = [[1.0, 0.0], [-3.0, 3.0]]\n", "safety.joint_position_limits_rad[0]"),
        ("[realtime]\nfifo_priority = 100\n", "realtime.fifo_priority"),
        ("[ipc]\nprefix = \"a b\"\n", "ipc.prefix"),
        ("[identification]\nfilter_time_constant_s = 0.0\n", "identification.filter_time_constant_s"),
        ("[identification]\nmethod = \"rls\"\nforgetting_time_constant_s = -1.0\n", "identification.forgetting_time_constant_s"),
        ("[identification]\nprior_std_relative = nan\n", "identification.prior_std_relative"),
        ("[identification]\nresidual_std_relative = inf\n", "identification.residual_std_relative"),
    ];
    for (text, field) in cases {
        let e = scenario_err(text);
        assert!(e.starts_with(&format!("{field}:")), "{text:?} gave {e:?}");
        assert!(!e.contains('\n'));
    }
}

#[test]
fn embedded_settings_tables_refuse_unknown_keys_and_keep_their_defaults() {
    for table in [
        "law.qp",
        "law.pd_optimal",
        "law.pointwise_optimal",
        "law.singularity",
        "plant",
        "safety",
        "identification",
    ] {
        let e = Config::parse(&format!("[{table}]\nno_such_key = 1\n")).unwrap_err();
        assert!(e.contains("no_such_key"), "[{table}] gave {e:?}");
    }
    // Keys the law tables do not own (the shared ones, filled in when the law
    // is built) are unknown there too.
    assert!(Config::parse("[law.pd_optimal]\nq_weights = [1.0, 1.0]\n").is_err());
    let c = Config::parse("[law.qp]\nmax_sweeps = 50\n").unwrap();
    assert_eq!(c.law.qp.max_sweeps, 50);
    assert_eq!(c.law.qp.tolerance, 1e-7, "an omitted key keeps its default");
    assert_eq!(Config::parse("").unwrap(), Config::default());
    let c = Config::parse("[identification]\nmethod = \"rls\"\n").unwrap();
    assert_eq!(c.identification.method, IdentificationMethod::Rls);
    assert_eq!(c.identification.filter_time_constant_s, 0.02);
    assert!(Config::parse("[identification]\nmethod = \"kalman\"\n").is_err());
}

#[test]
fn values_no_arm_has_are_refused_and_blame_the_field_that_was_set() {
    let cases = [
        ("[limits]\ntorque_max_nm = [0.0, 0.0]\n", "limits.torque_max_nm[0]"),
        ("[limits]\ntorque_max_nm = [4.0, 2.0, -7.0]\n", "torque_max_nm"),
        ("[limits]\ntorque_max_nm = [4.0]\n", "torque_max_nm"),
        ("[safety]\ndamping_nm_s_rad = [0.5, 0.2, nan]\n", "damping_nm_s_rad"),
        ("[safety]\njoint_position_limits_rad = [[-3.0, 3.0], [-3.0, 3.0], [3.0, -3.0]]\n", "joint_position_limits_rad"),
        ("[safety]\njoint_position_limits_rad = [[-3.0, 3.0, 1.0], [-3.0, 3.0]]\n", "joint_position_limits_rad"),
        ("[law]\nkv = [1.0, 2.0, 3.0]\n", "kv"),
        ("[law.pd_optimal]\ntorque_rate_limit_nm_s = [1.0, 2.0, 3.0]\n", "torque_rate_limit_nm_s"),
        ("[plant]\nviscous_friction_nm_s_rad = [0.0]\n", "viscous_friction_nm_s_rad"),
        ("[arm]\nm1_kg = 1e308\n", "arm.m1_kg"),
        ("[arm]\nl1_m = 1e308\n", "arm.l1_m"),
        ("[controller_model]\nmass_scale = 1e-320\n", "controller_model.mass_scale"),
        ("[controller_model]\nmass_scale = 1e308\n", "controller_model.mass_scale"),
        ("[controller_model]\nm2_kg = 1e9\n", "controller_model.m2_kg"),
        ("[timing]\nduration_s = 1000000.0\n", "timing.duration_s"),
        ("[path]\nkind = \"circle\"\ncenter_m = [0.45, 0.13]\nradius_m = 0.03\nspeed_m_s = 1e-300\nlaps = 2.0\n", "path"),
        ("[path]\nkind = \"circle\"\ncenter_m = [0.45, 0.13]\nradius_m = 0.03\nspeed_m_s = 0.19\nlaps = 1e5\n", "path"),
    ];
    for (text, field) in cases {
        let e = match Config::parse(text) {
            Err(parse) => parse,
            Ok(c) => Scenario::new(c).unwrap_err().to_string(),
        };
        assert!(e.contains(field), "{text:?} gave {e:?}, not naming {field}");
        assert!(!e.contains('\n') && e.len() < 400, "{text:?} gave {e:?}");
    }
    // Arm parameters at the edge of the ranges still make a scenario.
    let c = Config::parse("[arm]\nmt_kg = 0.0\n").unwrap();
    assert!(Scenario::new(c).is_ok());
}

#[test]
fn a_huge_robot_name_gives_a_short_error() {
    let mut c = Config::default();
    c.robot.name = "x".repeat(10_000_000);
    let e = Scenario::new(c).unwrap_err().to_string();
    assert!(
        e.starts_with("robot.name:") && e.len() < 200,
        "{} chars",
        e.len()
    );
    assert!(e.contains("10000000 characters"), "{e}");
    let mut c = Config::default();
    c.robot.name = "a".repeat(super::MAX_ROBOT_NAME);
    assert!(
        Scenario::new(c).is_ok(),
        "a name of the longest length is fine"
    );
}

#[test]
fn a_line_through_the_stretched_arm_is_a_singularity() {
    let e = scenario_err(
        "[path]\nkind = \"line\"\nstart_m = [0.5, 0.0]\nend_m = [0.69999, 0.0]\nduration_s = 1.0\n",
    );
    assert!(e.contains("singularity"), "{e}");
}

#[test]
fn controller_model_overrides_one_parameter() {
    let c = Config::parse("[controller_model]\nmass_scale = 0.5\nl1_m = 0.41\n").unwrap();
    let s = Scenario::new(c).unwrap();
    let p = s.controller_model.params();
    assert_eq!(p.m1_kg, 2.7 * 0.5);
    assert_eq!(p.l1_m, 0.41);
    assert_eq!(s.true_model.params().l1_m, 0.4);
}

mod fuzz {
    use super::*;
    use proptest::prelude::*;

    fn number() -> impl Strategy<Value = f64> {
        prop_oneof![
            -10.0..10.0f64,
            Just(0.0),
            Just(-0.0),
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY),
            Just(1e308),
            Just(-1e-300),
        ]
    }

    fn toml_number(v: f64) -> String {
        if v.is_nan() {
            "nan".into()
        } else if v.is_infinite() {
            if v > 0.0 {
                "inf".into()
            } else {
                "-inf".into()
            }
        } else {
            format!("{v:?}")
        }
    }

    const FIELDS: [&str; 18] = [
        "[arm]\nm1_kg",
        "[arm]\nl2_m",
        "[controller_model]\nmass_scale",
        "[limits]\ntorque_max_nm = [1.0, ",
        "[timing]\ncontrol_period_s",
        "[timing]\nplant_step_s",
        "[timing]\nduration_s",
        "[law]\nq_weights = [1.0, ",
        "[law.pd_optimal]\nhorizon_s",
        "[law.pd_optimal]\nridge_relative",
        "[law.qp]\ntolerance",
        "[law.singularity]\nthreshold_m",
        "[plant]\nencoder_resolution_rad",
        "[realtime]\nspin_finish_s",
        "[safety]\ndamping_nm_s_rad = [1.0, ",
        "[safety]\njoint_velocity_limit_rad_s = [1.0, ",
        "[identification]\nmethod = \"rls\"\nfilter_time_constant_s",
        "[identification]\nmethod = \"rls\"\nprior_std_relative",
    ];

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(500))]

        /// Arbitrary text never panics the parser; an error is one line.
        #[test]
        fn parser_never_panics(text in "\\PC{0,200}") {
            if let Err(e) = Config::parse(&text) {
                prop_assert!(!e.contains('\n'));
            }
        }

        /// Any value in any numeric field is either accepted into a scenario
        /// whose first control step is bounded, or refused with a one-line
        /// error naming a field; nothing panics.
        #[test]
        fn every_numeric_field_is_validated(field in 0usize..FIELDS.len(), v in number()) {
            let f = FIELDS[field];
            let text = if f.ends_with(", ") {
                format!("{f}{}]\n", toml_number(v))
            } else {
                format!("{f} = {}\n", toml_number(v))
            };
            let Ok(config) = Config::parse(&text) else { return Ok(()) };
            match Scenario::new(config) {
                Ok(s) => {
                    let mut c = s.make_controller();
                    let step = c.step(0.0, &s.initial_state.into());
                    prop_assert!(s.limits.contains(&step.tau.nm()));
                }
                Err(e) => {
                    let msg = e.to_string();
                    prop_assert!(!msg.contains('\n') && msg.contains(':'), "{msg}");
                }
            }
        }
    }
}

#[test]
fn the_start_table_moves_the_tip_off_the_path_and_sets_it_moving() {
    use pointwise_core::path::Path as _;
    let default = Scenario::new(Config::default()).unwrap();
    let c = Config::parse("[start]\ntip_offset_m = [0.0, 0.0]\nmotion = \"at-rest\"\n").unwrap();
    assert_eq!(
        Scenario::new(c).unwrap().initial_state,
        default.initial_state,
        "the written-out default is the default, bit for bit"
    );
    let c =
        Config::parse("[start]\ntip_offset_m = [-0.01, 0.02]\nmotion = \"with-path\"\n").unwrap();
    let s = Scenario::new(c).unwrap();
    let start = s.path.sample(0.0);
    let tip = s.true_model.forward_kinematics(&s.initial_state.q);
    let offset = tip - start.position;
    assert!((offset - pointwise_core::model::Task2::new(-0.01, 0.02)).norm() < 1e-12);
    let tip_velocity = s.true_model.jacobian(&s.initial_state.q) * s.initial_state.qd;
    assert!(
        (tip_velocity - start.velocity).norm() < 1e-12,
        "{tip_velocity}"
    );
    assert!(s.initial_state.q[1] > 0.0, "on the path's elbow branch");
    // The plant starts there.
    assert_eq!(s.make_plant().true_state(), s.initial_state.into());
}

#[test]
fn bad_start_and_tracking_values_name_their_field() {
    for (text, field) in [
        ("[start]\ntip_offset_m = [0.5, 0.0]\n", "start.tip_offset_m"),
        (
            "[start]\ntip_offset_m = [nan, 0.0]\n",
            "start.tip_offset_m[0]",
        ),
        ("[start]\nmotion = \"sideways\"\n", "motion"),
        ("[tracking]\nlost_error_m = 0.0\n", "tracking.lost_error_m"),
        ("[tracking]\nlost_after_s = -1.0\n", "tracking.lost_after_s"),
    ] {
        let e = match Config::parse(text) {
            Ok(c) => Scenario::new(c).unwrap_err().to_string(),
            Err(e) => e,
        };
        assert!(e.contains(field), "{text:?} gave {e}");
    }
}

/// Without the `urdf` feature (`cargo test -p pointwise-driver`; a workspace
/// build turns it on): an arm scenario is refused with the typed error, in
/// one line naming the feature, and the SCARA scenario still loads.
#[cfg(not(feature = "urdf"))]
#[test]
fn without_the_urdf_feature_an_arm_scenario_is_refused_and_the_scara_loads() {
    let config = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../config"));
    let panda = config.join("panda.toml");
    let e = AnyScenario::load(Some(&panda), None).unwrap_err();
    assert!(
        matches!(&e, ConfigError::UrdfFeatureMissing { path } if *path == panda),
        "{e:?}"
    );
    let line = e.to_string();
    assert_eq!(line.lines().count(), 1, "{line}");
    assert!(line.contains("lacks its `urdf` feature"), "{line}");
    // The scenario built from parsed TOML says it in its `robot.urdf` field.
    let text = std::fs::read_to_string(&panda).unwrap();
    let e = ArmScenario::new(ArmConfig::parse(&text).unwrap(), config).unwrap_err();
    assert!(
        e.to_string()
            .starts_with("robot.urdf: cannot read the URDF")
            && e.to_string().contains("lacks its `urdf` feature"),
        "{e}"
    );
    let scara = AnyScenario::load(Some(&config.join("paper.toml")), None).unwrap();
    assert!(matches!(scara, AnyScenario::Scara(s) if s.steps == 1982));
}
