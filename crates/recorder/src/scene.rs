//! The arm in Foxglove's well-known schemas (the SDK's `foxglove.*` types,
//! protobuf-encoded with their descriptors embedded): frame transforms from
//! the base through each joint's link to the tip, a scene with the links and
//! the desired path, tip poses and log lines.
//!
//! Frame names are the URDF's link names (for the SCARA those of
//! `config/scara.urdf`: base, link1, link2, tip; for an arm scenario its
//! URDF's base link, joint links and tip link), so Foxglove's URDF layer
//! places that file's links on these transforms.

use crate::view::{ArmView, ViewModel};
use foxglove::messages::{
    line_primitive, log, Color, CubePrimitive, CylinderPrimitive, FrameTransform, FrameTransforms,
    LinePrimitive, Log, ModelPrimitive, Point3, Pose, PoseInFrame, Quaternion, SceneEntity,
    SceneUpdate, SpherePrimitive, Timestamp, Vector3,
};
use nalgebra::Isometry3;
use pointwise_driver::urdf::VisualShape;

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

/// The arm's frames at joint positions `q` (rad, m; the first
/// `view.joints.len()` are used): one transform per joint, parent frame →
/// its link, then the tip's fixed one. For the SCARA: base → link1 (q1 about
/// z), link1 → link2 (l1 along x, q2 about z), link2 → tip (l2 along x).
/// A non-finite entry of `q` gives that joint no motion.
pub fn frame_transforms(view: &ArmView, q: &[f64], time_ns: u64) -> FrameTransforms {
    let at = timestamp(time_ns);
    FrameTransforms {
        transforms: view
            .frames()
            .zip(view.frame_poses(q))
            .map(|((parent, child), pose)| {
                let d = pose.translation.vector;
                let r = pose.rotation;
                FrameTransform {
                    timestamp: Some(at),
                    parent_frame_id: parent.into(),
                    child_frame_id: child.into(),
                    translation: Some(vector(d.x, d.y, d.z)),
                    rotation: Some(Quaternion {
                        x: r.i,
                        y: r.j,
                        z: r.k,
                        w: r.w,
                    }),
                }
            })
            .collect(),
    }
}

/// A tip point `p` (m) as a pose in the base frame `base_frame`; a
/// non-finite coordinate shows as 0.
pub fn tip_pose(base_frame: &str, p: [f64; 3], time_ns: u64) -> PoseInFrame {
    PoseInFrame {
        timestamp: Some(timestamp(time_ns)),
        frame_id: base_frame.into(),
        pose: Some(Pose {
            position: Some(vector(
                finite_or_zero(p[0]),
                finite_or_zero(p[1]),
                finite_or_zero(p[2]),
            )),
            orientation: Some(about_z(0.0)),
        }),
    }
}

fn color(r: f64, g: f64, b: f64) -> Color {
    Color { r, g, b, a: 1.0 }
}

/// Shortest link drawn (m): a joint placed at its parent's origin (the
/// SCARA's first) has no link of its own to draw.
pub const MIN_LINK_LENGTH_M: f64 = 1e-9;

/// Colours the links take in turn.
const LINK_COLORS: [(f64, f64, f64); 4] = [
    (0.2, 0.4, 0.9),
    (0.9, 0.5, 0.1),
    (0.3, 0.7, 0.7),
    (0.7, 0.3, 0.7),
];

/// A link drawn as a box from its frame's origin to `to_m` (the next
/// frame's origin, in this frame), with a joint sphere at the origin.
fn link_entity(frame: &str, to_m: Vector3, rgb: Color, time_ns: u64) -> SceneEntity {
    let length_m = (to_m.x * to_m.x + to_m.y * to_m.y + to_m.z * to_m.z).sqrt();
    let toward = nalgebra::Vector3::new(to_m.x, to_m.y, to_m.z);
    // The box's x axis along the link (a half turn about z when it points back).
    let along = nalgebra::UnitQuaternion::rotation_between(&nalgebra::Vector3::x(), &toward)
        .unwrap_or_else(|| {
            nalgebra::UnitQuaternion::from_axis_angle(
                &nalgebra::Vector3::z_axis(),
                std::f64::consts::PI,
            )
        });
    SceneEntity {
        timestamp: Some(timestamp(time_ns)),
        frame_id: frame.into(),
        id: frame.into(),
        frame_locked: true,
        cubes: vec![CubePrimitive {
            pose: Some(Pose {
                position: Some(vector(0.5 * to_m.x, 0.5 * to_m.y, 0.5 * to_m.z)),
                orientation: Some(Quaternion {
                    x: along.i,
                    y: along.j,
                    z: along.k,
                    w: along.w,
                }),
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

fn pose_of(at: &Isometry3<f64>) -> Pose {
    let (d, r) = (at.translation.vector, at.rotation);
    Pose {
        position: Some(vector(d.x, d.y, d.z)),
        orientation: Some(Quaternion {
            x: r.i,
            y: r.j,
            z: r.k,
            w: r.w,
        }),
    }
}

/// Colour of a URDF box, cylinder or sphere (a mesh keeps its own materials).
const PRIMITIVE_GRAY: (f64, f64, f64) = (0.75, 0.75, 0.78);

/// One URDF visual as a scene entity locked to its frame, its id the link's
/// name and the visual's index among all of them.
fn model_entity(index: usize, model: &ViewModel, time_ns: u64) -> SceneEntity {
    let v = &model.visual;
    let pose = Some(pose_of(&v.pose));
    let (r, g, b) = PRIMITIVE_GRAY;
    let gray = Some(color(r, g, b));
    let mut entity = SceneEntity {
        timestamp: Some(timestamp(time_ns)),
        frame_id: v.frame.clone(),
        id: format!("{}/visual{index}", v.link),
        frame_locked: true,
        ..SceneEntity::default()
    };
    match (&v.shape, &model.mesh) {
        (VisualShape::Mesh { scale, .. }, Some(mesh)) => entity.models.push(ModelPrimitive {
            pose,
            scale: Some(vector(scale[0], scale[1], scale[2])),
            color: gray,
            override_color: false,
            url: String::new(),
            media_type: mesh.media_type.into(),
            data: mesh.bytes.clone(),
        }),
        // A mesh whose file was not read is not a model of the view.
        (VisualShape::Mesh { .. }, None) => {}
        (VisualShape::Box { size_m }, _) => entity.cubes.push(CubePrimitive {
            pose,
            size: Some(vector(size_m[0], size_m[1], size_m[2])),
            color: gray,
        }),
        (VisualShape::Cylinder { radius_m, length_m }, _) => {
            entity.cylinders.push(CylinderPrimitive {
                pose,
                size: Some(vector(2.0 * radius_m, 2.0 * radius_m, *length_m)),
                bottom_scale: 1.0,
                top_scale: 1.0,
                color: gray,
            })
        }
        (VisualShape::Sphere { radius_m }, _) => entity.spheres.push(SpherePrimitive {
            pose,
            size: Some(vector(2.0 * radius_m, 2.0 * radius_m, 2.0 * radius_m)),
            color: gray,
        }),
    }
    entity
}

/// The arm's true geometry (`/pointwise/<robot>/model`): every URDF visual
/// as an entity locked to its frame, meshes embedded in the message, so a
/// viewer draws the arm from the recording alone. Sent once (and to each
/// live viewer that subscribes), since meshes are large; `None` when the
/// view has no models (the SCARA, or a URDF without visuals).
pub fn model(view: &ArmView, time_ns: u64) -> Option<SceneUpdate> {
    (!view.models.is_empty()).then(|| SceneUpdate {
        deletions: Vec::new(),
        entities: view
            .models
            .iter()
            .enumerate()
            .map(|(i, m)| model_entity(i, m, time_ns))
            .collect(),
    })
}

/// The scene: the desired path as a line strip in the base frame and, when
/// the view has no [`model`] of the arm, each link as a box from its
/// frame's origin to the next frame's (locked to its frame, its id the
/// frame's name).
pub fn scene(view: &ArmView, time_ns: u64) -> SceneUpdate {
    let points = view
        .path_m
        .iter()
        .map(|p| Point3 {
            x: p[0],
            y: p[1],
            z: p[2],
        })
        .collect();
    let desired_path = SceneEntity {
        timestamp: Some(timestamp(time_ns)),
        frame_id: view.base_frame.clone(),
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
    let boxes = view.models.is_empty();
    let mut entities: Vec<SceneEntity> = view
        .link_segments()
        .filter(|_| boxes)
        .filter(|(_, d)| d.norm() >= MIN_LINK_LENGTH_M)
        .enumerate()
        .map(|(i, (frame, d))| {
            let (r, g, b) = LINK_COLORS[i % LINK_COLORS.len()];
            link_entity(frame, vector(d.x, d.y, d.z), color(r, g, b), time_ns)
        })
        .collect();
    entities.push(desired_path);
    SceneUpdate {
        deletions: Vec::new(),
        entities,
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
    use pointwise_core::model::{Scara, ScaraParams};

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

    fn scara_view() -> ArmView {
        let scenario =
            pointwise_driver::config::Scenario::new(pointwise_driver::config::Config::default())
                .unwrap();
        ArmView::of_scara(&scenario)
    }

    #[test]
    fn the_transforms_put_the_tip_where_the_kinematics_do() {
        let arm = ScaraParams::PAPER;
        let view = ArmView::scara(&arm, &scara_view_path());
        let model = Scara::new(arm).unwrap();
        for q in [[0.0, 0.0], [0.3, 1.2], [-2.0, 2.9], [3.0, -0.5]] {
            let t = frame_transforms(&view, &q, 5);
            let tip = tip_of(&t);
            let expected =
                model.forward_kinematics(&pointwise_core::model::Joint2::new(q[0], q[1]));
            assert!((tip[0] - expected[0]).abs() < 1e-12, "{q:?}");
            assert!((tip[1] - expected[1]).abs() < 1e-12, "{q:?}");
            assert_eq!(
                t.transforms
                    .iter()
                    .map(|f| (f.parent_frame_id.as_str(), f.child_frame_id.as_str()))
                    .collect::<Vec<_>>(),
                [
                    (BASE_FRAME, LINK1_FRAME),
                    (LINK1_FRAME, LINK2_FRAME),
                    (LINK2_FRAME, TIP_FRAME)
                ]
            );
            // Rotations about z only, translations along x only: the planar arm.
            for f in &t.transforms {
                let (d, r) = (f.translation.unwrap(), f.rotation.unwrap());
                assert_eq!((d.y, d.z, r.x, r.y), (0.0, 0.0, 0.0, 0.0));
            }
        }
    }

    fn scara_view_path() -> pointwise_core::path::AnyPath {
        pointwise_driver::config::Scenario::new(pointwise_driver::config::Config::default())
            .unwrap()
            .path
    }

    #[test]
    fn the_scara_scene_draws_its_two_links_along_x_and_the_path_at_z_0() {
        let view = scara_view();
        let arm = ScaraParams::PAPER;
        let update = scene(&view, 7);
        let ids: Vec<_> = update.entities.iter().map(|e| e.id.as_str()).collect();
        assert_eq!(ids, ["link1", "link2", "desired_path"]);
        for (entity, length) in update.entities.iter().zip([arm.l1_m, arm.l2_m]) {
            let cube = &entity.cubes[0];
            let at = cube.pose.unwrap().position.unwrap();
            let size = cube.size.unwrap();
            assert_eq!((at.x, at.y, at.z), (0.5 * length, 0.0, 0.0));
            assert_eq!(
                (size.x, size.y, size.z),
                (length, LINK_WIDTH_M, LINK_WIDTH_M)
            );
            let r = cube.pose.unwrap().orientation.unwrap();
            assert_eq!((r.x, r.y, r.z, r.w), (0.0, 0.0, 0.0, 1.0));
        }
        let path = &update.entities[2].lines[0].points;
        assert_eq!(path.len(), PATH_POINTS);
        assert!(path.iter().all(|p| p.z == 0.0));
    }

    #[test]
    fn a_bad_angle_gives_an_identity_rotation_not_nan() {
        let t = frame_transforms(&scara_view(), &[f64::NAN, f64::INFINITY], 0);
        for f in &t.transforms {
            let r = f.rotation.as_ref().unwrap();
            assert_eq!((r.z, r.w), (0.0, 1.0));
        }
        // Too few positions: the missing joints do not move.
        let t = frame_transforms(&scara_view(), &[], 0);
        assert_eq!(t.transforms.len(), 3);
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
            let t = frame_transforms(&scara_view(), &[q1, q2], 1);
            for f in &t.transforms {
                let r = f.rotation.as_ref().unwrap();
                let d = f.translation.as_ref().unwrap();
                proptest::prop_assert!([r.x, r.y, r.z, r.w, d.x, d.y, d.z].iter().all(|v| v.is_finite()));
                let norm = (r.x * r.x + r.y * r.y + r.z * r.z + r.w * r.w).sqrt();
                proptest::prop_assert!((norm - 1.0).abs() < 1e-12);
            }
            let p = tip_pose(BASE_FRAME, [x, y, q1], 1).pose.unwrap().position.unwrap();
            proptest::prop_assert!(p.x.is_finite() && p.y.is_finite() && p.z.is_finite());
        }
    }

    #[test]
    fn timestamps_split_nanoseconds() {
        let t = timestamp(1_765_000_000_123_456_789);
        assert_eq!((t.sec(), t.nsec()), (1_765_000_000, 123_456_789));
    }
}
