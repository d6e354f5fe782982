//! The reader itself (the `urdf` feature): the URDF file parsed by
//! `urdf-rs`, checked, and walked from the root link to the tip into an
//! [`Arm`].

use super::{Arm, ArmJoint, JointLimits, LinkVisual, UrdfError, VisualShape};
use nalgebra::{Isometry3, Matrix3, Translation3, Unit, UnitQuaternion, Vector3};
use pointwise_core::model::chain::check_chain;
use pointwise_core::model::{ChainJoint, JointKind, LinkInertia};
use std::collections::{HashMap, HashSet};
use std::path::Path;

/// A URDF pose (`xyz`, `rpy` as fixed-axis roll, pitch, yaw) as an isometry.
fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = p.xyz.0;
    let [roll, pitch, yaw] = p.rpy.0;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

/// A link's inertial in its own frame (the inertial's origin applied).
fn inertia(link: &urdf_rs::Link) -> LinkInertia {
    let i = &link.inertial.inertia;
    let at = pose(&link.inertial.origin);
    let local = Matrix3::new(
        i.ixx, i.ixy, i.ixz, //
        i.ixy, i.iyy, i.iyz, //
        i.ixz, i.iyz, i.izz,
    );
    let r = at.rotation.to_rotation_matrix();
    LinkInertia {
        mass_kg: link.inertial.mass.value,
        com_m: at.translation.vector,
        inertia_kg_m2: r.matrix() * local * r.matrix().transpose(),
    }
}

/// Refuses a NaN or infinite number `values` of `element` (its `field`).
fn finite(
    element: impl Fn() -> String,
    field: &'static str,
    values: &[f64],
) -> Result<(), UrdfError> {
    if values.iter().all(|v| v.is_finite()) {
        return Ok(());
    }
    let value = values
        .iter()
        .map(|v| v.to_string())
        .collect::<Vec<_>>()
        .join(" ");
    Err(UrdfError::NotFinite {
        element: element(),
        field,
        value,
    })
}

/// The graph checks, before anything walks the tree: unique names, every
/// joint's links present, one parent per link, no loop.
fn check_graph(robot: &urdf_rs::Robot) -> Result<(), UrdfError> {
    let mut links = HashSet::new();
    for l in &robot.links {
        if !links.insert(l.name.as_str()) {
            return Err(UrdfError::DuplicateName {
                element: "link",
                name: l.name.clone(),
            });
        }
    }
    let mut joints = HashSet::new();
    let mut parent_of: HashMap<&str, &urdf_rs::Joint> = HashMap::new();
    for j in &robot.joints {
        if !joints.insert(j.name.as_str()) {
            return Err(UrdfError::DuplicateName {
                element: "joint",
                name: j.name.clone(),
            });
        }
        for link in [&j.parent.link, &j.child.link] {
            if !links.contains(link.as_str()) {
                return Err(UrdfError::UnknownLink {
                    joint: j.name.clone(),
                    link: link.clone(),
                });
            }
        }
        if let Some(first) = parent_of.insert(j.child.link.as_str(), j) {
            return Err(UrdfError::TwoParents {
                link: j.child.link.clone(),
                joints: [first.name.clone(), j.name.clone()],
            });
        }
    }
    // One parent each: a link whose chain of parents does not end within
    // as many steps as there are links is on, or below, a loop.
    let parent = |link: &str| parent_of.get(link).map(|j| j.parent.link.as_str());
    let mut rooted: HashSet<&str> = HashSet::new();
    for l in &robot.links {
        let mut walked = Vec::new();
        let mut at = Some(l.name.as_str());
        while let Some(link) = at {
            if rooted.contains(link) || walked.len() > robot.links.len() {
                break;
            }
            walked.push(link);
            at = parent(link);
        }
        if walked.len() > robot.links.len() {
            // `link` is on the loop now: go round it once.
            let start = walked[walked.len() - 1];
            let mut cycle = vec![start.to_string()];
            let mut next = parent(start);
            while let Some(link) = next.filter(|n| *n != start) {
                cycle.push(link.to_string());
                next = parent(link);
            }
            cycle.reverse();
            return Err(UrdfError::Loop { links: cycle });
        }
        rooted.extend(walked);
    }
    Ok(())
}

/// The number checks of every joint and link: finite origins, axes and
/// inertials, non-zero axes of moving joints, possible limits, inertials
/// that are bodies.
fn check_numbers(robot: &urdf_rs::Robot) -> Result<(), UrdfError> {
    use urdf_rs::JointType as T;
    for j in &robot.joints {
        let element = || format!("joint {:?}", j.name);
        finite(element, "origin xyz", &j.origin.xyz.0)?;
        finite(element, "origin rpy", &j.origin.rpy.0)?;
        if j.joint_type == T::Fixed {
            continue;
        }
        finite(element, "axis xyz", &j.axis.xyz.0)?;
        if j.axis.xyz.0.iter().all(|v| *v == 0.0) {
            return Err(UrdfError::ZeroAxis {
                joint: j.name.clone(),
            });
        }
        let l = &j.limit;
        let refuse = |problem: String| UrdfError::Limit {
            joint: j.name.clone(),
            problem,
        };
        for (name, v) in [("effort", l.effort), ("velocity", l.velocity)] {
            if v.is_nan() || v < 0.0 {
                return Err(refuse(format!("limit {name} {v} must be a number >= 0")));
            }
        }
        for (name, v) in [("lower", l.lower), ("upper", l.upper)] {
            if v.is_nan() {
                return Err(refuse(format!("limit {name} is NaN")));
            }
        }
        if j.joint_type != T::Continuous && l.lower > l.upper {
            return Err(refuse(format!(
                "limit lower {} is above limit upper {}",
                l.lower, l.upper
            )));
        }
    }
    for l in &robot.links {
        let element = || format!("link {:?}", l.name);
        let i = &l.inertial;
        finite(element, "inertial origin xyz", &i.origin.xyz.0)?;
        finite(element, "inertial origin rpy", &i.origin.rpy.0)?;
        finite(element, "inertial mass", &[i.mass.value])?;
        let t = &i.inertia;
        finite(
            element,
            "inertial inertia",
            &[t.ixx, t.ixy, t.ixz, t.iyy, t.iyz, t.izz],
        )?;
        if !inertia(l).is_body() {
            return Err(UrdfError::Inertial {
                link: l.name.clone(),
            });
        }
    }
    Ok(())
}

/// The robot's tree: joints by their child link, children by parent link.
struct Tree<'a> {
    links: HashMap<&'a str, &'a urdf_rs::Link>,
    parent_joint: HashMap<&'a str, &'a urdf_rs::Joint>,
    child_joints: HashMap<&'a str, Vec<&'a urdf_rs::Joint>>,
}

impl<'a> Tree<'a> {
    fn new(robot: &'a urdf_rs::Robot) -> Self {
        let mut child_joints: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
        for j in &robot.joints {
            child_joints
                .entry(j.parent.link.as_str())
                .or_default()
                .push(j);
        }
        Self {
            links: robot.links.iter().map(|l| (l.name.as_str(), l)).collect(),
            parent_joint: robot
                .joints
                .iter()
                .map(|j| (j.child.link.as_str(), j))
                .collect(),
            child_joints,
        }
    }

    fn link_inertia(&self, name: &str) -> LinkInertia {
        self.links
            .get(name)
            .map_or(LinkInertia::ZERO, |l| inertia(l))
    }

    /// Every `<visual>` of the robot with a finite pose and size, placed in
    /// the nearest of `frames` at or above its link (joints between held at
    /// zero, so their motion is their origin).
    fn visuals(&self, robot: &urdf_rs::Robot, frames: &HashSet<&str>) -> Vec<LinkVisual> {
        let mut visuals = Vec::new();
        for link in &robot.links {
            if link.visual.is_empty() {
                continue;
            }
            // The link's pose in the frame it is drawn in.
            let mut at = link.name.as_str();
            let mut offset = Isometry3::identity();
            while !frames.contains(at) {
                let Some(j) = self.parent_joint.get(at) else {
                    break;
                };
                offset = pose(&j.origin) * offset;
                at = j.parent.link.as_str();
            }
            if !frames.contains(at) {
                continue;
            }
            for v in &link.visual {
                let all_finite = |xs: &[f64]| xs.iter().all(|x| x.is_finite());
                let shape = match &v.geometry {
                    urdf_rs::Geometry::Mesh { filename, scale } => {
                        let scale = scale.as_ref().map_or([1.0; 3], |s| s.0);
                        all_finite(&scale).then(|| VisualShape::Mesh {
                            filename: filename.clone(),
                            scale,
                        })
                    }
                    urdf_rs::Geometry::Box { size } => {
                        all_finite(&size.0).then_some(VisualShape::Box { size_m: size.0 })
                    }
                    urdf_rs::Geometry::Cylinder { radius, length } => {
                        all_finite(&[*radius, *length]).then_some(VisualShape::Cylinder {
                            radius_m: *radius,
                            length_m: *length,
                        })
                    }
                    urdf_rs::Geometry::Sphere { radius } => radius
                        .is_finite()
                        .then_some(VisualShape::Sphere { radius_m: *radius }),
                    _ => None,
                };
                let placed = offset * pose(&v.origin);
                let finite = all_finite(placed.translation.vector.as_slice())
                    && all_finite(placed.rotation.coords.as_slice());
                if let (Some(shape), true) = (shape, finite) {
                    visuals.push(LinkVisual {
                        link: link.name.clone(),
                        frame: at.to_string(),
                        pose: placed,
                        shape,
                    });
                }
            }
        }
        visuals
    }

    /// The inertia of everything hanging from `link` except through the
    /// joint `skip`, joints held at zero, in `link`'s frame (the link itself
    /// not included).
    fn subtree_inertia(&self, link: &str, skip: Option<&str>) -> LinkInertia {
        let mut total = LinkInertia::ZERO;
        for j in self.child_joints.get(link).into_iter().flatten() {
            if Some(j.name.as_str()) == skip {
                continue;
            }
            let child = j.child.link.as_str();
            let below = self
                .link_inertia(child)
                .merged(&self.subtree_inertia(child, None), &Isometry3::identity());
            total = total.merged(&below, &pose(&j.origin));
        }
        total
    }
}

/// Reads the arm of the URDF file `path` from its root link to `tip` (a
/// link name; `None` when the tree has a single end link).
pub fn load_arm(path: &Path, tip: Option<&str>) -> Result<Arm, UrdfError> {
    let robot = urdf_rs::read_file(path).map_err(|e| UrdfError::Parse {
        path: path.display().to_string(),
        message: e.to_string().lines().next().unwrap_or("").to_string(),
    })?;
    arm_of(&robot, tip)
}

/// Parses the URDF text `xml` (see [`load_arm`]).
pub fn parse_arm(xml: &str, tip: Option<&str>) -> Result<Arm, UrdfError> {
    let robot = urdf_rs::read_from_string(xml).map_err(|e| UrdfError::Parse {
        path: "<text>".into(),
        message: e.to_string().lines().next().unwrap_or("").to_string(),
    })?;
    arm_of(&robot, tip)
}

fn arm_of(robot: &urdf_rs::Robot, tip: Option<&str>) -> Result<Arm, UrdfError> {
    check_graph(robot)?;
    check_numbers(robot)?;
    let tree = Tree::new(robot);
    let roots: Vec<String> = robot
        .links
        .iter()
        .filter(|l| !tree.parent_joint.contains_key(l.name.as_str()))
        .map(|l| l.name.clone())
        .collect();
    let [root] = roots.as_slice() else {
        return Err(UrdfError::NoSingleRoot { roots });
    };
    let tip = match tip {
        Some(t) if tree.links.contains_key(t) => t.to_string(),
        Some(t) => return Err(UrdfError::UnknownTip { tip: t.into() }),
        None => {
            let leaves: Vec<String> = robot
                .links
                .iter()
                .filter(|l| !tree.child_joints.contains_key(l.name.as_str()))
                .map(|l| l.name.clone())
                .collect();
            match leaves.as_slice() {
                [one] => one.clone(),
                _ => return Err(UrdfError::TipNeeded { leaves }),
            }
        }
    };
    // The joints from the root to the tip.
    let mut path = Vec::new();
    let mut at = tip.as_str();
    while let Some(j) = tree.parent_joint.get(at) {
        path.push(*j);
        at = j.parent.link.as_str();
    }
    path.reverse();

    let mut joints: Vec<ArmJoint> = Vec::new();
    // Pose of the current frame in the last moving link's frame (or in the
    // base frame before the first moving joint).
    let mut pending = Isometry3::identity();
    for (k, j) in path.iter().enumerate() {
        let unsupported = |kind: &str| UrdfError::UnsupportedJoint {
            joint: j.name.clone(),
            kind: kind.into(),
        };
        if j.mimic.is_some() {
            return Err(unsupported("a mimic joint"));
        }
        let kind = match j.joint_type {
            urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                Some(JointKind::Revolute)
            }
            urdf_rs::JointType::Prismatic => Some(JointKind::Prismatic),
            urdf_rs::JointType::Fixed => None,
            urdf_rs::JointType::Floating => return Err(unsupported("floating")),
            urdf_rs::JointType::Planar => return Err(unsupported("planar")),
            _ => return Err(unsupported("of an unknown type")),
        };
        let child = j.child.link.as_str();
        let next_on_path = path.get(k + 1).map(|n| n.name.as_str());
        // The child link with everything off the path folded in.
        let carried = tree.link_inertia(child).merged(
            &tree.subtree_inertia(child, next_on_path),
            &Isometry3::identity(),
        );
        match kind {
            None => {
                pending *= pose(&j.origin);
                if let Some(last) = joints.last_mut() {
                    last.inertia = last.inertia.merged(&carried, &pending);
                }
            }
            Some(kind) => {
                // Finite and not zero (checked); scaled first where its norm
                // would overflow or vanish.
                let axis = Vector3::from(j.axis.xyz.0);
                let axis = Unit::try_new(axis, 1e-12)
                    .filter(|a| a.iter().all(|x| x.is_finite()))
                    .unwrap_or_else(|| Unit::new_normalize(axis / axis.amax()));
                let l = &j.limit;
                let given = |v: f64| (v > 0.0 && v.is_finite()).then_some(v);
                let position = (j.joint_type != urdf_rs::JointType::Continuous
                    && l.lower.is_finite()
                    && l.upper.is_finite()
                    && l.lower < l.upper)
                    .then_some((l.lower, l.upper));
                joints.push(ArmJoint {
                    name: j.name.clone(),
                    link: child.to_string(),
                    joint: ChainJoint {
                        kind,
                        origin: pending * pose(&j.origin),
                        axis,
                    },
                    inertia: carried,
                    limits: JointLimits {
                        effort: given(l.effort),
                        velocity: given(l.velocity),
                        position,
                    },
                });
                pending = Isometry3::identity();
            }
        }
    }
    let chain_joints: Vec<ChainJoint> = joints.iter().map(|j| j.joint).collect();
    let links: Vec<LinkInertia> = joints.iter().map(|j| j.inertia).collect();
    let mut frames: HashSet<&str> = joints.iter().map(|j| j.link.as_str()).collect();
    frames.insert(root.as_str());
    frames.insert(tip.as_str());
    let visuals = tree.visuals(robot, &frames);
    let arm = Arm {
        name: robot.name.clone(),
        base_link: root.clone(),
        tip_link: tip,
        joints,
        tip: pending,
        visuals,
    };
    // The moving links as the chain will see them (gravity comes later).
    check_chain(&chain_joints, &links, &arm.tip, &Vector3::zeros())
        .map_err(|error| arm.chain_error(error))?;
    Ok(arm)
}
