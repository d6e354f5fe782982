//! The arm in Foxglove's well-known schemas (the SDK's `foxglove.*` types,
//! protobuf-encoded with their descriptors embedded): frame transforms
//! base → link1 → link2 → tip, a scene with the links and the desired path,
//! tip poses and log lines.
//!
//! Frame names are the link names of `config/scara.urdf`, so Foxglove's URDF
//! layer places that file's links on these transforms.

use foxglove::messages::{
    line_primitive, log, Color, CubePrimitive, FrameTransform, FrameTransforms, LinePrimitive, Log,
    Point3, Pose, PoseInFrame, Quaternion, SceneEntity, SceneUpdate, SpherePrimitive, Timestamp,
    Vector3,
};
use pointwise_core::model::ScaraParams;
use pointwise_core::path::{AnyPath, Path};

/// The arm's base frame (the URDF's root link).
pub const BASE_FRAME: &str = "base";
/// Frame of link 1 (rotated by q1 about the base's z axis).
pub const LINK1_FRAME: &str = "link1";
/// Frame of link 2 (at the elbow, rotated by q2).
pub const LINK2_FRAME: &str = "link2";
/// Frame of the tip (the tool point).
pub const TIP_FRAME: &str = "tip";
/// Points of the desired-path line (count).
pub const PATH_POINTS: usize = 400;
/// Width and height of the drawn links (m).
pub const LINK_WIDTH_M: f64 = 0.04;

/// A Foxglove timestamp of Unix time `ns`.
pub fn timestamp(ns: u64) -> Timestamp {
    Timestamp::new(
        (ns / 1_000_000_000).min(u64::from(u32::MAX)) as u32,
        (ns % 1_000_000_000) as u32,
    )
}

fn vector(x: f64, y: f64, z: f64) -> Vector3 {
    Vector3 { x, y, z }
}

/// Rotation by `angle_rad` about z; the identity when it is not finite (a
/// bad state must not make the scene unreadable).
fn about_z(angle_rad: f64) -> Quaternion {
    let half = if angle_rad.is_finite() {
        0.5 * angle_rad
    } else {
        0.0
    };
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: half.sin(),
        w: half.cos(),
    }
}

fn finite_or_zero(v: f64) -> f64 {
    if v.is_finite() {
        v
    } else {
        0.0
    }
}

/// The SCARA's frames from joint angles `q_rad`: base → link1 (q1 about z),
/// link1 → link2 (l1 along x, q2 about z), link2 → tip (l2 along x).
pub fn frame_transforms(arm: &ScaraParams, q_rad: [f64; 2], time_ns: u64) -> FrameTransforms {
    let at = timestamp(time_ns);
    let transform = |parent: &str, child: &str, along_x_m: f64, angle_rad: f64| FrameTransform {
        timestamp: Some(at),
        parent_frame_id: parent.into(),
        child_frame_id: child.into(),
        translation: Some(vector(along_x_m, 0.0, 0.0)),
        rotation: Some(about_z(angle_rad)),
    };
    FrameTransforms {
        transforms: vec![
            transform(BASE_FRAME, LINK1_FRAME, 0.0, q_rad[0]),
            transform(LINK1_FRAME, LINK2_FRAME, arm.l1_m, q_rad[1]),
            transform(LINK2_FRAME, TIP_FRAME, arm.l2_m, 0.0),
        ],
    }
}

/// A tip point `p` (m, planar) as a pose in the base frame.
pub fn tip_pose(p: [f64; 2], time_ns: u64) -> PoseInFrame {
    PoseInFrame {
        timestamp: Some(timestamp(time_ns)),
        frame_id: BASE_FRAME.into(),
        pose: Some(Pose {
            position: Some(vector(finite_or_zero(p[0]), finite_or_zero(p[1]), 0.0)),
            orientation: Some(about_z(0.0)),
        }),
    }
}

fn color(r: f64, g: f64, b: f64) -> Color {
    Color { r, g, b, a: 1.0 }
}

/// A link drawn as a box from its frame's origin `length_m` along x.
fn link_entity(id: &str, frame: &str, length_m: f64, rgb: Color, time_ns: u64) -> SceneEntity {
    SceneEntity {
        timestamp: Some(timestamp(time_ns)),
        frame_id: frame.into(),
        id: id.into(),
        frame_locked: true,
        cubes: vec![CubePrimitive {
            pose: Some(Pose {
                position: Some(vector(0.5 * length_m, 0.0, 0.0)),
                orientation: Some(about_z(0.0)),
            }),
            size: Some(vector(length_m, LINK_WIDTH_M, LINK_WIDTH_M)),
            color: Some(rgb),
        }],
        spheres: vec![SpherePrimitive {
            pose: Some(Pose {
                position: Some(vector(0.0, 0.0, 0.0)),
                orientation: Some(about_z(0.0)),
            }),
            size: Some(vector(
                1.5 * LINK_WIDTH_M,
                1.5 * LINK_WIDTH_M,
                1.5 * LINK_WIDTH_M,
            )),
            color: Some(color(0.2, 0.2, 0.2)),
        }],
        ..SceneEntity::default()
    }
}

/// The scene: the two links (locked to their frames) and the desired path
/// as a line strip in the base frame, sampled at [`PATH_POINTS`] instants
/// over the path's duration.
pub fn scene(arm: &ScaraParams, path: &AnyPath, time_ns: u64) -> SceneUpdate {
    let duration = path.duration_s();
    let points = (0..PATH_POINTS)
        .map(|i| {
            let t = duration * i as f64 / (PATH_POINTS - 1) as f64;
            let p = path.sample(t).position;
            Point3 {
                x: p[0],
                y: p[1],
                z: 0.0,
            }
        })
        .collect();
    let desired_path = SceneEntity {
        timestamp: Some(timestamp(time_ns)),
        frame_id: BASE_FRAME.into(),
        id: "desired_path".into(),
        frame_locked: true,
        lines: vec![LinePrimitive {
            r#type: line_primitive::Type::LineStrip as i32,
            pose: Some(Pose {
                position: Some(vector(0.0, 0.0, 0.0)),
                orientation: Some(about_z(0.0)),
            }),
            thickness: 0.002,
            scale_invariant: false,
            points,
            color: Some(color(0.1, 0.7, 0.2)),
            ..LinePrimitive::default()
        }],
        ..SceneEntity::default()
    };
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![
            link_entity(
                "link1",
                LINK1_FRAME,
                arm.l1_m,
                color(0.2, 0.4, 0.9),
                time_ns,
            ),
            link_entity(
                "link2",
                LINK2_FRAME,
                arm.l2_m,
                color(0.9, 0.5, 0.1),
                time_ns,
            ),
            desired_path,
        ],
    }
}

/// Severity of a [`log_line`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Severity {
    /// A state change (mode entered or left, a fault cleared).
    Info,
    /// A fault raised.
    Warning,
}

/// A `foxglove.Log` line from `name` (e.g. `controller`).
pub fn log_line(severity: Severity, name: &str, message: String, time_ns: u64) -> Log {
    Log {
        timestamp: Some(timestamp(time_ns)),
        level: match severity {
            Severity::Info => log::Level::Info,
            Severity::Warning => log::Level::Warning,
        } as i32,
        message,
        name: name.into(),
        file: String::new(),
        line: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pointwise_core::model::Scara;

    /// Composes the transforms into the tip position in the base frame.
    fn tip_of(t: &FrameTransforms) -> [f64; 2] {
        let (mut x, mut y, mut angle) = (0.0, 0.0, 0.0_f64);
        for f in &t.transforms {
            let d = f.translation.as_ref().unwrap();
            let r = f.rotation.as_ref().unwrap();
            x += angle.cos() * d.x - angle.sin() * d.y;
            y += angle.sin() * d.x + angle.cos() * d.y;
            angle += 2.0 * r.z.atan2(r.w);
        }
        [x, y]
    }

    #[test]
    fn the_transforms_put_the_tip_where_the_kinematics_do() {
        let arm = ScaraParams::PAPER;
        let model = Scara::new(arm).unwrap();
        for q in [[0.0, 0.0], [0.3, 1.2], [-2.0, 2.9], [3.0, -0.5]] {
            let t = frame_transforms(&arm, q, 5);
            let tip = tip_of(&t);
            let expected =
                model.forward_kinematics(&pointwise_core::model::Joint2::new(q[0], q[1]));
            assert!((tip[0] - expected[0]).abs() < 1e-12, "{q:?}");
            assert!((tip[1] - expected[1]).abs() < 1e-12, "{q:?}");
            assert_eq!(
                t.transforms
                    .iter()
                    .map(|f| f.child_frame_id.as_str())
                    .collect::<Vec<_>>(),
                [LINK1_FRAME, LINK2_FRAME, TIP_FRAME]
            );
        }
    }

    #[test]
    fn a_bad_angle_gives_an_identity_rotation_not_nan() {
        let t = frame_transforms(&ScaraParams::PAPER, [f64::NAN, f64::INFINITY], 0);
        for f in &t.transforms {
            let r = f.rotation.as_ref().unwrap();
            assert_eq!((r.z, r.w), (0.0, 1.0));
        }
    }

    fn any_float() -> impl proptest::strategy::Strategy<Value = f64> {
        use proptest::prelude::*;
        prop_oneof![
            -1e6..1e6f64,
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY),
            any::<f64>(),
        ]
    }

    proptest::proptest! {
        /// Whatever a (bad) state holds, the frames and poses a viewer gets
        /// are finite, with unit quaternions.
        #[test]
        fn transforms_and_poses_are_finite_for_any_state(
            q1 in any_float(), q2 in any_float(), x in any_float(), y in any_float()
        ) {
            let t = frame_transforms(&ScaraParams::PAPER, [q1, q2], 1);
            for f in &t.transforms {
                let r = f.rotation.as_ref().unwrap();
                let d = f.translation.as_ref().unwrap();
                proptest::prop_assert!([r.x, r.y, r.z, r.w, d.x, d.y, d.z].iter().all(|v| v.is_finite()));
                let norm = (r.x * r.x + r.y * r.y + r.z * r.z + r.w * r.w).sqrt();
                proptest::prop_assert!((norm - 1.0).abs() < 1e-12);
            }
            let p = tip_pose([x, y], 1).pose.unwrap().position.unwrap();
            proptest::prop_assert!(p.x.is_finite() && p.y.is_finite());
        }
    }

    #[test]
    fn timestamps_split_nanoseconds() {
        let t = timestamp(1_765_000_000_123_456_789);
        assert_eq!((t.sec(), t.nsec()), (1_765_000_000, 123_456_789));
    }
}
