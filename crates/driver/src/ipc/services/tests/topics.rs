//! Service names of a robot.

use super::*;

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
