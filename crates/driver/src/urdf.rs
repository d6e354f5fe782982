//! Serial arms from URDF files: the chain of moving joints from the robot's
//! root link to a named tip link, with the links' inertials and the joints'
//! limits, turned into a [`SerialChain`] of the core.
//!
//! What is taken from the file, and how:
//!
//! * the joints on the path from the root link to the tip link, base to tip:
//!   `revolute` and `continuous` (rotation), `prismatic` (translation);
//!   `fixed` joints are folded in (the poses compose, the child's inertial
//!   joins its moving ancestor);
//! * every subtree *off* that path (a gripper's fingers, a camera) is folded
//!   into the moving link it hangs from, its own joints held at zero: a
//!   locked tool is payload;
//! * links fixed to the base (before the first moving joint) carry no
//!   dynamics and are dropped;
//! * `limit effort` → the torque bound (N·m or N), `limit velocity` → the
//!   speed limit, `limit lower/upper` → the position limits (none for a
//!   `continuous` joint);
//! * refused: `floating` and `planar` joints, `mimic` joints on the path, a
//!   file with no single root, a tip that is not a link, a tree whose tip is
//!   not named when it has more than one leaf.
//!
//! Parsing uses the `urdf-rs` crate; the dynamics are the core's own
//! ([`pointwise_core::model::chain`]).

use nalgebra::{Isometry3, Matrix3, Translation3, Unit, UnitQuaternion, Vector3};
use pointwise_core::model::{ChainError, ChainJoint, JointKind, LinkInertia, SerialChain};
use std::collections::HashMap;
use std::path::Path;

/// Gravity of an arm standing on the ground: 9.81 m/s² along −z of its base.
pub const STANDARD_GRAVITY_M_S2: [f64; 3] = [0.0, 0.0, -9.81];

/// Why a URDF file gives no arm.
#[derive(Debug, Clone, PartialEq)]
pub enum UrdfError {
    /// The file could not be read or is not a URDF robot.
    Parse {
        /// The file.
        path: String,
        /// What the parser said (one line).
        message: String,
    },
    /// No link, or more than one, is the child of no joint.
    NoSingleRoot {
        /// The links that are no joint's child.
        roots: Vec<String>,
    },
    /// The tip link named is not a link of the robot.
    UnknownTip {
        /// The name given.
        tip: String,
    },
    /// No tip was named and the tree has several leaves.
    TipNeeded {
        /// The leaves it could be.
        leaves: Vec<String>,
    },
    /// A joint of a kind pointwise does not move.
    UnsupportedJoint {
        /// The joint.
        joint: String,
        /// Its kind (`floating`, `planar`, or a `mimic` joint).
        kind: String,
    },
    /// The chain has a different number of moving joints than asked for.
    JointCount {
        /// Joints the caller's arm type has.
        expected: usize,
        /// Moving joints on the path.
        found: usize,
    },
    /// The chain's numbers do not describe a body ([`ChainError`]).
    Chain {
        /// The joint whose link it is (or `tip`).
        joint: String,
        /// What is wrong.
        error: ChainError,
    },
}

impl std::fmt::Display for UrdfError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Parse { path, message } => write!(f, "cannot read the URDF {path}: {message}"),
            Self::NoSingleRoot { roots } => write!(
                f,
                "a URDF arm needs exactly one root link (the child of no joint); found {}",
                if roots.is_empty() {
                    "none".to_string()
                } else {
                    roots.join(", ")
                }
            ),
            Self::UnknownTip { tip } => write!(f, "no link named {tip:?} in the URDF"),
            Self::TipNeeded { leaves } => write!(
                f,
                "the URDF tree has several end links ({}): name the tip link",
                leaves.join(", ")
            ),
            Self::UnsupportedJoint { joint, kind } => {
                write!(f, "joint {joint:?} is {kind}: only revolute, continuous, prismatic and fixed joints are supported")
            }
            Self::JointCount { expected, found } => write!(
                f,
                "the URDF chain has {found} moving joints, not the {expected} this arm needs"
            ),
            Self::Chain { joint, error } => write!(f, "joint {joint:?}: {error}"),
        }
    }
}

impl std::error::Error for UrdfError {}

/// The limits a URDF gives one joint (absent ones are `None`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointLimits {
    /// Largest torque (N·m) or force (N) the actuator exerts.
    pub effort: Option<f64>,
    /// Largest speed (rad/s or m/s).
    pub velocity: Option<f64>,
    /// Lowest and highest position (rad or m).
    pub position: Option<(f64, f64)>,
}

/// One moving joint of the arm, as the URDF describes it.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmJoint {
    /// The joint's name in the URDF.
    pub name: String,
    /// The link it moves (with what is fixed to it folded in).
    pub link: String,
    /// Where it sits and how it moves.
    pub joint: ChainJoint,
    /// Mass properties of the link it moves, in that link's frame.
    pub inertia: LinkInertia,
    /// Its limits.
    pub limits: JointLimits,
}

/// A serial arm read from a URDF: its moving joints base to tip and the tip
/// frame, ready to become a [`SerialChain`].
#[derive(Debug, Clone, PartialEq)]
pub struct Arm {
    /// The robot's name in the URDF.
    pub name: String,
    /// The root link (the base frame).
    pub base_link: String,
    /// The tip link (the tip frame).
    pub tip_link: String,
    /// Moving joints, base to tip.
    pub joints: Vec<ArmJoint>,
    /// Pose of the tip frame in the last moving link's frame.
    pub tip: Isometry3<f64>,
}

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
                let [x, y, z] = j.axis.xyz.0;
                let axis = Unit::try_new(Vector3::new(x, y, z), 1e-12).ok_or_else(|| {
                    UrdfError::Chain {
                        joint: j.name.clone(),
                        error: ChainError::NotFinite { link: joints.len() },
                    }
                })?;
                let l = &j.limit;
                let given = |v: f64| (v > 0.0 && v.is_finite()).then_some(v);
                let position = (j.joint_type != urdf_rs::JointType::Continuous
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
    Ok(Arm {
        name: robot.name.clone(),
        base_link: root.clone(),
        tip_link: tip,
        joints,
        tip: pending,
    })
}

impl Arm {
    /// The arm as a chain of exactly `N` joints moving in gravity
    /// `gravity_m_s2` (base frame, m/s²).
    pub fn chain<const N: usize>(
        &self,
        gravity_m_s2: Vector3<f64>,
    ) -> Result<SerialChain<N>, UrdfError> {
        if self.joints.len() != N {
            return Err(UrdfError::JointCount {
                expected: N,
                found: self.joints.len(),
            });
        }
        let joints = std::array::from_fn(|i| self.joints[i].joint);
        let links = std::array::from_fn(|i| self.joints[i].inertia);
        SerialChain::new(joints, links, self.tip, gravity_m_s2).map_err(|error| {
            let joint = match error {
                ChainError::NotFinite { link } | ChainError::ImpossibleInertia { link } => self
                    .joints
                    .get(link)
                    .map_or_else(|| "tip".to_string(), |j| j.name.clone()),
            };
            UrdfError::Chain { joint, error }
        })
    }

    /// True when gravity `gravity_m_s2` (base frame, m/s²) loads some joint
    /// at some pose: a revolute joint whose axis is not parallel to gravity,
    /// or a prismatic one not perpendicular to it. Judged at q = 0, which is
    /// exact: while every joint before it turns about the vertical, a
    /// joint's angle with gravity does not depend on the pose. The paper's
    /// SCARA (vertical axes) is not loaded; the Panda and the UR5 are.
    pub fn gravity_loads_a_joint(&self, gravity_m_s2: &Vector3<f64>) -> bool {
        // A scenario's gravity is checked finite before it gets here.
        let g = gravity_m_s2.norm();
        if g == 0.0 {
            return false;
        }
        let down = gravity_m_s2 / g;
        let mut frame = Isometry3::identity();
        self.joints.iter().any(|j| {
            // At q = 0 a joint's motion is the identity: its link's frame
            // is its origin.
            frame *= j.joint.origin;
            let axis = frame.rotation * j.joint.axis.into_inner();
            match j.joint.kind {
                JointKind::Revolute => axis.cross(&down).norm() > 1e-9,
                JointKind::Prismatic => axis.dot(&down).abs() > 1e-9,
            }
        })
    }
}

#[cfg(test)]
mod tests;
