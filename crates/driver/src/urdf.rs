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
//! Parsing uses the `urdf-rs` crate, and only with the crate's `urdf`
//! feature: `load_arm` and `parse_arm` exist only then. Without it the
//! types below remain (an [`Arm`] can be built by hand), and an arm scenario
//! refuses to load with [`UrdfError::FeatureMissing`]. The dynamics are the
//! core's own ([`pointwise_core::model::chain`]).
//!
//! [`check_chain`]: pointwise_core::model::chain::check_chain

use nalgebra::{Isometry3, Vector3};
use pointwise_core::model::{ChainError, ChainJoint, JointKind, LinkInertia, SerialChain};
use std::path::Path;

#[cfg(feature = "urdf")]
mod read;
#[cfg(feature = "urdf")]
pub use read::{load_arm, parse_arm};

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
    /// chain ([`check_chain`](pointwise_core::model::chain::check_chain)):
    /// no mass, no inertia about its axis, numbers too large.
    Chain {
        /// The joint that moves it (`None`: the tip frame).
        joint: Option<String>,
        /// The URDF link (or the tip link).
        link: String,
        /// What is wrong.
        error: ChainError,
    },
    /// This build of pointwise-driver reads no URDF: it was built without
    /// its `urdf` feature.
    FeatureMissing {
        /// The URDF file that was to be read.
        path: String,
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
            Self::FeatureMissing { path } => write!(
                f,
                "cannot read the URDF {path}: this build of pointwise-driver lacks its `urdf` feature (depend on it with features = [\"urdf\"])"
            ),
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
/// a moving joint's link or the tip link.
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

/// The arm of the URDF file `path` (see `load_arm`), or, in a build
/// without the `urdf` feature, [`UrdfError::FeatureMissing`].
pub(crate) fn read_arm(path: &Path, tip: Option<&str>) -> Result<Arm, UrdfError> {
    #[cfg(feature = "urdf")]
    return load_arm(path, tip);
    #[cfg(not(feature = "urdf"))]
    {
        let _ = tip;
        Err(UrdfError::FeatureMissing {
            path: path.display().to_string(),
        })
    }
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
        let chain = SerialChain::new(joints, links, self.tip, gravity_m_s2)
            .map_err(|e| self.chain_error(e))?;
        chain
            .check_dynamics_self_consistent()
            .map_err(|e| self.chain_error(e))?;
        Ok(chain)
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

#[cfg(all(test, feature = "urdf"))]
mod tests;
