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
//! * every `<visual>` (mesh, box, cylinder, sphere) as a [`LinkVisual`] in
//!   the arm frame it moves with, for a viewer; one with a non-finite pose or
//!   size is left out (it draws nothing, the dynamics never see it);
//! * refused: `floating` and `planar` joints, `mimic` joints on the path, a
//!   file with no single root, a tip that is not a link, a tree whose tip is
//!   not named when it has more than one leaf.
//!
//! What is checked, before anything walks the tree, each refusal a
//! [`UrdfError`] naming the link or joint:
//!
//! * the graph: names unique, every joint's links present, no link the child
//!   of two joints, no loop (a link its own ancestor);
//! * every number of every joint and link is finite (origins, axes,
//!   inertials; a limit may be infinite, which URDF 1.2 uses for "none", but
//!   not NaN), no moving joint has a zero axis, no limit is negative, no
//!   `lower` exceeds its `upper`;
//! * every link's `<inertial>` is a body ([`LinkInertia::is_body`]): mass ≥ 0,
//!   rotational inertia symmetric positive semi-definite with principal
//!   moments obeying the triangle inequality (a point mass or a thin rod is a
//!   body), no inertia without mass;
//! * every *moving* link — the link a moving joint of the path moves, with
//!   everything fixed to it and every subtree off the path folded in — has a
//!   positive mass and, for a revolute joint, a positive inertia about the
//!   joint's axis ([`check_chain`]), so the mass matrix is positive definite
//!   at every configuration. A massless link is fine where it is fixed to the
//!   base (the base carries no dynamics) or fixed to a moving link with mass
//!   (a flange, a TCP frame: it is folded in); a massless link between two
//!   moving joints is refused (give it its mass, as MuJoCo also demands).
//!
//! Parsing uses the `urdf-rs` crate; the dynamics are the core's own
//! ([`pointwise_core::model::chain`]).

use nalgebra::{Isometry3, Matrix3, Translation3, Unit, UnitQuaternion, Vector3};
use pointwise_core::model::chain::check_chain;
use pointwise_core::model::{ChainError, ChainJoint, JointKind, LinkInertia, SerialChain};
use std::collections::{HashMap, HashSet};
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
    /// Two links, or two joints, have the same name.
    DuplicateName {
        /// `link` or `joint`.
        element: &'static str,
        /// The name.
        name: String,
    },
    /// A joint names a link the file does not have.
    UnknownLink {
        /// The joint.
        joint: String,
        /// The link it names.
        link: String,
    },
    /// A link is the child of two joints: the links form no tree.
    TwoParents {
        /// The link.
        link: String,
        /// Two of the joints that name it as their child.
        joints: [String; 2],
    },
    /// The joints form a loop: following the parents from a link comes back to it.
    Loop {
        /// The links of the loop, each the parent of the next (the last the
        /// parent of the first).
        links: Vec<String>,
    },
    /// A number of a joint or link is not finite (NaN or infinite).
    NotFinite {
        /// `joint "name"` or `link "name"`.
        element: String,
        /// Which number (`origin xyz`, `inertial mass`, `limit lower`, ...).
        field: &'static str,
        /// Its value(s), as read.
        value: String,
    },
    /// A moving joint's axis is the zero vector.
    ZeroAxis {
        /// The joint.
        joint: String,
    },
    /// A joint's `<limit>` is impossible: a NaN or negative effort or
    /// velocity, a NaN position limit, or `lower` above `upper`.
    Limit {
        /// The joint.
        joint: String,
        /// What is wrong (one line, with the values).
        problem: String,
    },
    /// A link's own `<inertial>` is no body ([`LinkInertia::is_body`]).
    Inertial {
        /// The link.
        link: String,
    },
    /// A moving link (everything fixed to it folded in) is refused by the
    /// chain ([`check_chain`]): no mass, no inertia about its axis, numbers
    /// too large.
    Chain {
        /// The joint that moves it (`None`: the tip frame).
        joint: Option<String>,
        /// The URDF link (or the tip link).
        link: String,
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
            Self::DuplicateName { element, name } => {
                write!(f, "two {element}s of the URDF are named {name:?}")
            }
            Self::UnknownLink { joint, link } => {
                write!(f, "joint {joint:?} names the link {link:?}, which the URDF does not have")
            }
            Self::TwoParents { link, joints } => write!(
                f,
                "link {link:?} is the child of two joints ({:?} and {:?}): a serial arm's links form a tree",
                joints[0], joints[1]
            ),
            Self::Loop { links } => {
                let mut shown: Vec<String> = links.iter().take(8).map(|l| format!("{l:?}")).collect();
                if links.len() > 8 {
                    shown.push("…".into());
                }
                shown.push(format!("{:?}", links[0]));
                write!(
                    f,
                    "the joints form a loop ({}): a serial arm's links form a tree",
                    shown.join(" → ")
                )
            }
            Self::NotFinite {
                element,
                field,
                value,
            } => write!(f, "{element}: {field} ({value}) is not finite"),
            Self::ZeroAxis { joint } => {
                write!(f, "joint {joint:?}: its axis is the zero vector")
            }
            Self::Limit { joint, problem } => write!(f, "joint {joint:?}: {problem}"),
            Self::Inertial { link } => write!(
                f,
                "link {link:?}: its <inertial> is no body ({})",
                ChainError::ImpossibleInertia { link: 0 }.problem()
            ),
            Self::Chain {
                joint: Some(joint),
                link,
                error,
            } => write!(f, "joint {joint:?} moves link {link:?}: {}", error.problem()),
            Self::Chain {
                joint: None,
                link,
                error,
            } => write!(f, "the tip frame {link:?}: {}", error.problem()),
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
    /// Lowest and highest position (rad or m): `None` for a `continuous`
    /// joint, and where the URDF gives none (both 0, or an infinite one).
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
    /// What the URDF's `<visual>` elements draw, each placed in one of the
    /// arm's frames (for a viewer; the dynamics ignore them).
    pub visuals: Vec<LinkVisual>,
}

/// The shape of one `<visual>` element (m).
#[derive(Debug, Clone, PartialEq)]
pub enum VisualShape {
    /// A mesh file, its name as the URDF writes it (relative to the URDF's
    /// directory, `file://…` or `package://…`), scaled per axis.
    Mesh {
        /// The `filename` attribute.
        filename: String,
        /// Scale along x, y, z (1 where the URDF gives none).
        scale: [f64; 3],
    },
    /// A box of these edge lengths (m), centred on its origin.
    Box {
        /// Edge lengths along x, y, z (m).
        size_m: [f64; 3],
    },
    /// A cylinder along z, centred on its origin.
    Cylinder {
        /// Radius (m).
        radius_m: f64,
        /// Length along z (m).
        length_m: f64,
    },
    /// A sphere about its origin.
    Sphere {
        /// Radius (m).
        radius_m: f64,
    },
}

/// One `<visual>` of a link, placed in a frame a viewer sees: the base link,
/// a moving joint's link or the tip link ([`Arm::frame_names`]).
#[derive(Debug, Clone, PartialEq)]
pub struct LinkVisual {
    /// The URDF link the visual belongs to.
    pub link: String,
    /// The arm frame it is drawn in: the link itself when it is one of the
    /// arm's frames, else the nearest such ancestor (through fixed joints,
    /// and off-path joints held at zero).
    pub frame: String,
    /// Pose of the shape in `frame` (the link's offset from the frame and
    /// the visual's own origin composed).
    pub pose: Isometry3<f64>,
    /// What it draws.
    pub shape: VisualShape,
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
                    urdf_rs::Geometry::Cylinder { radius, length } => all_finite(&[
                        *radius, *length,
                    ])
                    .then_some(VisualShape::Cylinder {
                        radius_m: *radius,
                        length_m: *length,
                    }),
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
        SerialChain::new(joints, links, self.tip, gravity_m_s2).map_err(|e| self.chain_error(e))
    }

    /// The chain's `error` with the joint and link it is about named.
    fn chain_error(&self, error: ChainError) -> UrdfError {
        match self.joints.get(error.link()) {
            Some(j) => UrdfError::Chain {
                joint: Some(j.name.clone()),
                link: j.link.clone(),
                error,
            },
            None => UrdfError::Chain {
                joint: None,
                link: self.tip_link.clone(),
                error,
            },
        }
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
