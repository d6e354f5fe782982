//! Rigid-body dynamics of any serial chain of revolute and prismatic joints
//! with gravity: forward kinematics, the tip Jacobian and J̇q̇, the mass
//! matrix, the bias torque and forward dynamics, for a joint count `N` fixed
//! at compile time (everything lives on the stack: nothing allocates).
//!
//! Conventions (after Featherstone, *Rigid Body Dynamics Algorithms*, 2008):
//! link `i` is moved by joint `i`; its frame is the joint's frame after the
//! motion; spatial vectors are `(angular, linear)` pairs expressed in a link's
//! own frame; joints are ordered from the base to the tip. The inverse
//! dynamics is the recursive Newton–Euler algorithm with gravity entered as
//! an acceleration of the base; the mass matrix comes from the
//! composite-rigid-body algorithm (tested against N columns of the inverse
//! dynamics with unit accelerations, `chain/tests.rs`). The exact
//! derivatives of both dynamics with respect to q, q̇ and τ are in
//! `chain/derivatives.rs` ([`SerialChain::forward_dynamics_derivatives`]).
//!
//! The SCARA's closed form ([`Scara`](super::Scara)) stays the reference this
//! module is tested against (`chain/tests.rs`): the same arm built as a
//! chain reproduces it to 1e-12.

use nalgebra::{
    Cholesky, Isometry3, Matrix3, Point3, SMatrix, SVector, Translation3, Unit, UnitQuaternion,
    Vector3, Vector6,
};

mod derivatives;
use super::dynamics::TipKinematics;
pub use derivatives::{ForwardDynamicsDerivatives, InverseDynamicsDerivatives};

/// How a joint moves its link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the axis (q in rad, torque in N·m).
    Revolute,
    /// Translation along the axis (q in m, force in N).
    Prismatic,
}

/// One joint: where it sits on its parent link and how it moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChainJoint {
    /// Revolute or prismatic.
    pub kind: JointKind,
    /// Pose of the joint frame in the parent link's frame at q = 0 (m; the
    /// URDF joint's `origin`).
    pub origin: Isometry3<f64>,
    /// Axis of motion in the joint frame (unit).
    pub axis: Unit<Vector3<f64>>,
}

impl ChainJoint {
    /// Pose of the link this joint moves in the parent link's frame at
    /// joint position `q` (rad, m): the origin, then the rotation about (or
    /// the slide along) the axis.
    pub fn pose(&self, q: f64) -> Isometry3<f64> {
        let motion = match self.kind {
            JointKind::Revolute => Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&self.axis, q),
            ),
            JointKind::Prismatic => Isometry3::from_parts(
                Translation3::from(self.axis.into_inner() * q),
                UnitQuaternion::identity(),
            ),
        };
        self.origin * motion
    }
}

/// Mass properties of one link in its own frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkInertia {
    /// Mass (kg).
    pub mass_kg: f64,
    /// Centre of mass in the link frame (m).
    pub com_m: Vector3<f64>,
    /// Rotational inertia about the centre of mass, in link-frame axes (kg·m²).
    pub inertia_kg_m2: Matrix3<f64>,
}

impl LinkInertia {
    /// No mass at all (a massless link).
    pub const ZERO: Self = Self {
        mass_kg: 0.0,
        com_m: Vector3::new(0.0, 0.0, 0.0),
        inertia_kg_m2: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// A point mass `mass_kg` at `at_m` (link frame).
    pub fn point(mass_kg: f64, at_m: Vector3<f64>) -> Self {
        Self {
            mass_kg,
            com_m: at_m,
            inertia_kg_m2: Matrix3::zeros(),
        }
    }

    /// Whether every number is finite.
    pub fn is_finite(&self) -> bool {
        self.mass_kg.is_finite()
            && self.com_m.iter().all(|x| x.is_finite())
            && self.inertia_kg_m2.iter().all(|x| x.is_finite())
    }

    /// Whether these finite numbers describe a body: a mass ≥ 0 and a
    /// rotational inertia that is symmetric positive *semi*-definite with
    /// principal moments obeying the triangle inequality (a thin rod or a
    /// point mass is a body), and no inertia without mass.
    pub fn is_body(&self) -> bool {
        self.mass_kg >= 0.0
            && inertia_is_physical(&self.inertia_kg_m2)
            && (self.mass_kg > 0.0 || self.inertia_kg_m2.iter().all(|x| *x == 0.0))
    }

    /// Rotational inertia about the point `at_m` (link frame), by the
    /// parallel-axis theorem (kg·m²).
    pub fn inertia_about(&self, at_m: &Vector3<f64>) -> Matrix3<f64> {
        let d = self.com_m - at_m;
        self.inertia_kg_m2
            + (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * self.mass_kg
    }

    /// This link with `other` rigidly attached, `other`'s frame at `pose` in
    /// this link's frame: how a fixed joint is folded into its parent.
    pub fn merged(&self, other: &LinkInertia, pose: &Isometry3<f64>) -> Self {
        let rotation = pose.rotation.to_rotation_matrix();
        let moved = LinkInertia {
            mass_kg: other.mass_kg,
            com_m: (pose * Point3::from(other.com_m)).coords,
            inertia_kg_m2: rotation.matrix() * other.inertia_kg_m2 * rotation.matrix().transpose(),
        };
        let mass_kg = self.mass_kg + moved.mass_kg;
        if mass_kg <= 0.0 {
            return Self::ZERO;
        }
        let com_m = (self.com_m * self.mass_kg + moved.com_m * moved.mass_kg) / mass_kg;
        Self {
            mass_kg,
            com_m,
            inertia_kg_m2: self.inertia_about(&com_m) + moved.inertia_about(&com_m),
        }
    }

    /// The spatial momentum `(angular about the frame origin, linear)` of the
    /// link moving with spatial velocity `(w, v)` (rad/s, m/s of the origin).
    fn momentum(&self, w: &Vector3<f64>, v: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        let linear = (v + w.cross(&self.com_m)) * self.mass_kg;
        let angular = self.inertia_kg_m2 * w + self.com_m.cross(&linear);
        (angular, linear)
    }
}

/// A rigid body's inertia about a frame's origin, in that frame: mass m
/// (kg), first moment h = m c (kg·m) and rotational inertia about the
/// origin (kg·m²). Unlike [`LinkInertia`] it adds and moves without
/// dividing by the mass, as the composite-rigid-body algorithm needs.
#[derive(Debug, Clone, Copy)]
struct SpatialInertia {
    mass_kg: f64,
    first_moment: Vector3<f64>,
    about_origin: Matrix3<f64>,
}

impl SpatialInertia {
    const ZERO: Self = Self {
        mass_kg: 0.0,
        first_moment: Vector3::new(0.0, 0.0, 0.0),
        about_origin: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    fn of(link: &LinkInertia) -> Self {
        Self {
            mass_kg: link.mass_kg,
            first_moment: link.com_m * link.mass_kg,
            about_origin: link.inertia_about(&Vector3::zeros()),
        }
    }

    /// The same body seen from a frame in which this frame has rotation `r`
    /// and origin `p`.
    fn moved(&self, r: &Matrix3<f64>, p: &Vector3<f64>) -> Self {
        let h = r * self.first_moment;
        let m = self.mass_kg;
        // I' = R I Rᵀ + (2 h·p + m |p|²) 1 − (h pᵀ + p hᵀ + m p pᵀ).
        let cross_terms = h * p.transpose() + p * h.transpose() + p * p.transpose() * m;
        Self {
            mass_kg: m,
            first_moment: h + p * m,
            about_origin: r * self.about_origin * r.transpose()
                + Matrix3::identity() * (2.0 * h.dot(p) + m * p.norm_squared())
                - cross_terms,
        }
    }

    fn add(&mut self, other: &Self) {
        self.mass_kg += other.mass_kg;
        self.first_moment += other.first_moment;
        self.about_origin += other.about_origin;
    }

    /// Spatial momentum `(angular about the origin, linear)` at spatial
    /// velocity `(w, v)`.
    fn momentum(&self, w: &Vector3<f64>, v: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        let linear = v * self.mass_kg + w.cross(&self.first_moment);
        let angular = self.about_origin * w + self.first_moment.cross(v);
        (angular, linear)
    }
}

/// A spatial vector `(angular, linear)` from its two halves.
pub(crate) fn spatial(angular: &Vector3<f64>, linear: &Vector3<f64>) -> Vector6<f64> {
    Vector6::new(
        angular.x, angular.y, angular.z, linear.x, linear.y, linear.z,
    )
}

/// The spatial motion cross product `x × y` of `(angular, linear)` vectors.
pub(crate) fn cross_motion(x: &Vector6<f64>, y: &Vector6<f64>) -> Vector6<f64> {
    let (xw, xv) = (x.fixed_rows::<3>(0), x.fixed_rows::<3>(3));
    let (yw, yv) = (y.fixed_rows::<3>(0), y.fixed_rows::<3>(3));
    spatial(&xw.cross(&yw), &(xw.cross(&yv) + xv.cross(&yw)))
}

/// The spatial force cross product `x ×* f` of a motion and a force
/// `(moment, force)`.
pub(crate) fn cross_force(x: &Vector6<f64>, f: &Vector6<f64>) -> Vector6<f64> {
    let (xw, xv) = (x.fixed_rows::<3>(0), x.fixed_rows::<3>(3));
    let (n, f) = (f.fixed_rows::<3>(0), f.fixed_rows::<3>(3));
    spatial(&(xw.cross(&n) + xv.cross(&f)), &xw.cross(&f))
}

/// Why a chain cannot be built: what is wrong with which link.
///
/// The rule a chain's links must follow, checked by [`SerialChain::new`]:
/// every number finite; every link a body ([`LinkInertia::is_body`]); and
/// every link *moving*, so each has a positive mass and, when its joint is
/// revolute, a positive rotational inertia about that joint's axis. Then the
/// mass matrix is positive definite at every configuration: were q̇ ≠ 0 of
/// zero kinetic energy, the first joint with q̇ᵢ ≠ 0 would turn (or slide)
/// its link alone from a resting parent, and that link's kinetic energy is
/// ½ I_axis q̇ᵢ² (or ½ m q̇ᵢ²) > 0. A massless frame belongs folded into the
/// link it is fixed to (what the URDF reader does), not as a link of its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChainError {
    /// A number of link `link` (0 = the first moving link) or its joint is
    /// not finite (`link` = N: the tip frame or the gravity).
    NotFinite {
        /// Which link (or its joint).
        link: usize,
    },
    /// Link `link` is no body ([`LinkInertia::is_body`]).
    ImpossibleInertia {
        /// Which link.
        link: usize,
    },
    /// Link `link` has no mass: its joint would move nothing, and the mass
    /// matrix would be singular.
    NoMass {
        /// Which link.
        link: usize,
    },
    /// Link `link` has no rotational inertia about its revolute joint's axis
    /// (a point mass or a thin rod on the axis): the joint would turn nothing.
    NoInertiaAboutAxis {
        /// Which link.
        link: usize,
    },
    /// Link `link`'s mass or inertia, at the chain's distances, overflows the
    /// dynamics (f64): absurdly large numbers.
    TooLarge {
        /// Which link.
        link: usize,
    },
    /// Next to the rest of the chain, joint `link` moves almost nothing: the
    /// mass matrix is singular in floating point (its Cholesky pivot of
    /// joint `link` is below [`MIN_PIVOT_RELATIVE`] of its largest diagonal
    /// entry at a configuration [`SerialChain::new`] tries), as when the
    /// masses, inertias and lengths span too many orders of magnitude.
    IllConditioned {
        /// Which link.
        link: usize,
    },
    /// The mass matrix's column of joint `link` differs from what inverse
    /// dynamics gives for a unit acceleration of that joint (beyond
    /// [`MAX_SELF_CHECK_RELATIVE`]), at a configuration
    /// [`SerialChain::check_dynamics_self_consistent`] tries: two
    /// algorithms over the same model
    /// disagree, which no model can cause; a miscompiled build can (with
    /// rustc 1.95 and `-C target-feature=+avx2`, 2026-12-24, the mass matrix
    /// of a 7-joint chain came out wrong by 3e-4).
    Inconsistent {
        /// Which link.
        link: usize,
    },
}

impl ChainError {
    /// The link the error is about (0 = the first moving link; N = the tip
    /// frame or the gravity).
    pub fn link(&self) -> usize {
        match *self {
            Self::NotFinite { link }
            | Self::ImpossibleInertia { link }
            | Self::NoMass { link }
            | Self::NoInertiaAboutAxis { link }
            | Self::TooLarge { link }
            | Self::IllConditioned { link }
            | Self::Inconsistent { link } => link,
        }
    }

    /// What is wrong, without the link's number (for callers that name the
    /// link themselves).
    pub fn problem(&self) -> &'static str {
        match self {
            Self::NotFinite { .. } => "a value is not finite",
            Self::ImpossibleInertia { .. } => {
                "no body has this mass and inertia (a negative mass, an inertia without mass, or \
                 an inertia that is not symmetric positive semi-definite with principal moments \
                 obeying the triangle inequality)"
            }
            Self::NoMass { .. } => {
                "the link has no mass (no <inertial>, or mass 0), so its joint moves nothing and \
                 the mass matrix is singular: give it its mass, or fix it to a link that has one"
            }
            Self::NoInertiaAboutAxis { .. } => {
                "the link has no rotational inertia about its joint's axis (a point mass or a thin \
                 rod on the axis), so the joint turns nothing and the mass matrix is singular"
            }
            Self::TooLarge { .. } => {
                "the mass, inertia or distances are too large for the dynamics to be computed \
                 (the mass matrix overflows)"
            }
            Self::IllConditioned { .. } => {
                "next to the rest of the chain the joint moves almost nothing, so the mass \
                 matrix is singular in floating point: the masses, inertias and lengths span \
                 too many orders of magnitude"
            }
            Self::Inconsistent { .. } => {
                "the mass matrix and inverse dynamics of the chain disagree, which no model can \
                 cause: this build computes the dynamics wrongly (was it compiled with \
                 -C target-cpu=native or target features the tests never ran with?)"
            }
        }
    }
}

impl std::fmt::Display for ChainError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "link {}: {}", self.link(), self.problem())
    }
}

impl std::error::Error for ChainError {}

/// Whether `inertia` about the centre of mass is one a body can have.
fn inertia_is_physical(inertia: &Matrix3<f64>) -> bool {
    let scale = inertia.abs().max().max(f64::MIN_POSITIVE);
    let tolerance = 1e-9 * scale;
    if (inertia - inertia.transpose()).abs().max() > tolerance {
        return false;
    }
    let moments = inertia.symmetric_eigenvalues();
    let (a, b, c) = (moments[0], moments[1], moments[2]);
    moments.iter().all(|m| *m >= -tolerance)
        && a + b >= c - tolerance
        && b + c >= a - tolerance
        && a + c >= b - tolerance
}

/// Largest difference between a mass-matrix column and the inverse
/// dynamics of a unit joint acceleration that
/// [`SerialChain::check_dynamics_self_consistent`] accepts, relative to
/// the largest diagonal entry plus the largest gravity torque (rounding
/// leaves about 1e-15).
pub const MAX_SELF_CHECK_RELATIVE: f64 = 1e-9;

/// Smallest Cholesky pivot of the mass matrix, relative to its largest
/// diagonal entry, that [`SerialChain::new`] accepts (1e-12: the Panda's
/// and the UR5's are above 1e-3 everywhere; below it, forward dynamics
/// keeps fewer than four significant digits).
pub const MIN_PIVOT_RELATIVE: f64 = 1e-12;

/// Smallest rotational inertia about a revolute joint's axis, relative to
/// the link's own scale (half the trace of its inertia about the joint's
/// origin), that still counts as turning a body: below it the inertia is
/// rounding noise of a point or rod on the axis.
const MIN_AXIAL_INERTIA_RELATIVE: f64 = 1e-9;

/// Checks the numbers of a chain of `joints` moving `links` (base to tip,
/// one link per joint), the tip frame `tip` on the last link and the gravity
/// `gravity_m_s2`: the rule of [`ChainError`]. [`SerialChain::new`] runs it;
/// a reader of a file with a joint count known only at run time (the URDF
/// reader) runs it on its slices. `links` is as long as `joints`.
pub fn check_chain(
    joints: &[ChainJoint],
    links: &[LinkInertia],
    tip: &Isometry3<f64>,
    gravity_m_s2: &Vector3<f64>,
) -> Result<(), ChainError> {
    for (i, (joint, link)) in joints.iter().zip(links).enumerate() {
        let finite = joint
            .origin
            .translation
            .vector
            .iter()
            .all(|x| x.is_finite())
            && joint.origin.rotation.coords.iter().all(|x| x.is_finite())
            && joint.axis.iter().all(|x| x.is_finite())
            && link.is_finite();
        if !finite {
            return Err(ChainError::NotFinite { link: i });
        }
        if !link.is_body() {
            return Err(ChainError::ImpossibleInertia { link: i });
        }
        if link.mass_kg <= 0.0 {
            return Err(ChainError::NoMass { link: i });
        }
        if joint.kind == JointKind::Revolute {
            // About the axis through the link frame's origin.
            let about = link.inertia_about(&Vector3::zeros());
            let axis = joint.axis.into_inner();
            let axial = axis.dot(&(about * axis));
            if !about.trace().is_finite() {
                return Err(ChainError::TooLarge { link: i });
            }
            if !(axial.is_finite() && axial > MIN_AXIAL_INERTIA_RELATIVE * about.trace() / 2.0) {
                return Err(ChainError::NoInertiaAboutAxis { link: i });
            }
        }
    }
    let tip_finite = tip.translation.vector.iter().all(|x| x.is_finite())
        && tip.rotation.coords.iter().all(|x| x.is_finite());
    if !tip_finite || !gravity_m_s2.iter().all(|x| x.is_finite()) {
        return Err(ChainError::NotFinite { link: joints.len() });
    }
    // Every entry of M(q) is at most Σ (tr I + m (r + |c|)²) and every
    // gravity torque at most Σ m |g| (r + |c|), with r the chain's length
    // (prismatic travel aside): both must be finite.
    let length_m: f64 = joints
        .iter()
        .map(|j| j.origin.translation.vector.norm())
        .sum::<f64>()
        + tip.translation.vector.norm();
    let (mut inertia_sum, mut gravity_sum) = (0.0_f64, 0.0_f64);
    for (i, link) in links.iter().enumerate() {
        let arm_m = length_m + link.com_m.norm();
        inertia_sum += link.inertia_kg_m2.trace() + link.mass_kg * arm_m * arm_m;
        gravity_sum += link.mass_kg * gravity_m_s2.norm() * arm_m;
        if !(inertia_sum.is_finite() && gravity_sum.is_finite()) {
            return Err(ChainError::TooLarge { link: i });
        }
    }
    Ok(())
}

/// Joint-space vector of an `N`-joint chain (rad or m, their rates, N·m or N).
pub type JointVector<const N: usize> = SVector<f64, N>;
/// Joint-space matrix of an `N`-joint chain (the mass matrix: kg·m², kg).
pub type JointMatrix<const N: usize> = SMatrix<f64, N, N>;
/// A 3-by-N Jacobian (linear: m/rad or 1; angular: 1 or 0).
pub type Jacobian3<const N: usize> = SMatrix<f64, 3, N>;

/// A serial arm of `N` moving joints, a tip frame on its last link and the
/// gravity it moves in. Pure and allocation-free.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SerialChain<const N: usize> {
    joints: [ChainJoint; N],
    links: [LinkInertia; N],
    tip: Isometry3<f64>,
    gravity_m_s2: Vector3<f64>,
}

/// The pose of every link in its parent's frame at one configuration.
struct LinkPoses<const N: usize> {
    /// Rotation of link i's frame in its parent's frame.
    rotation: [Matrix3<f64>; N],
    /// Origin of link i's frame in its parent's frame (m).
    position: [Vector3<f64>; N],
}

/// Spatial velocity and acceleration of every link, in its own frame.
struct LinkMotion<const N: usize> {
    velocity: [(Vector3<f64>, Vector3<f64>); N],
    acceleration: [(Vector3<f64>, Vector3<f64>); N],
}

impl<const N: usize> SerialChain<N> {
    /// A chain of `joints` moving `links`, with the tip frame at `tip` in the
    /// last link's frame and gravity `gravity_m_s2` in the base frame (e.g.
    /// `(0, 0, -9.81)`; zero for an arm whose axes are vertical), refused
    /// by [`check_chain`] when the numbers break the rule of [`ChainError`].
    pub fn new(
        joints: [ChainJoint; N],
        links: [LinkInertia; N],
        tip: Isometry3<f64>,
        gravity_m_s2: Vector3<f64>,
    ) -> Result<Self, ChainError> {
        check_chain(&joints, &links, &tip, &gravity_m_s2)?;
        let chain = Self {
            joints,
            links,
            tip,
            gravity_m_s2,
        };
        chain.check_conditioning()?;
        Ok(chain)
    }

    /// Refuses a mass matrix that is singular in floating point
    /// ([`ChainError::IllConditioned`]), judged at q = 0 and at three fixed
    /// configurations with every revolute joint turned (prismatic joints at
    /// 0), by the pivots of its Cholesky factorisation, base to tip.
    fn check_conditioning(&self) -> Result<(), ChainError> {
        for q in self.check_configurations() {
            let m = self.mass_matrix(&q);
            let largest = (0..N).map(|i| m[(i, i)]).fold(0.0, f64::max);
            let mut l = JointMatrix::<N>::zeros();
            for j in 0..N {
                let pivot = m[(j, j)] - (0..j).map(|k| l[(j, k)] * l[(j, k)]).sum::<f64>();
                if !(pivot.is_finite() && pivot > MIN_PIVOT_RELATIVE * largest) {
                    return Err(ChainError::IllConditioned { link: j });
                }
                l[(j, j)] = pivot.sqrt();
                for i in j + 1..N {
                    let dot: f64 = (0..j).map(|k| l[(i, k)] * l[(j, k)]).sum();
                    l[(i, j)] = (m[(i, j)] - dot) / l[(j, j)];
                }
            }
        }
        Ok(())
    }

    /// The configurations the construction's checks try: q = 0 and three
    /// fixed ones with every revolute joint turned (prismatic joints at 0).
    fn check_configurations(&self) -> [JointVector<N>; 4] {
        let mut rng = crate::rng::SplitMix64::new(0x5eed);
        std::array::from_fn(|sample| {
            JointVector::<N>::from_fn(|i, _| {
                let turned = sample > 0 && self.joints[i].kind == JointKind::Revolute;
                if turned {
                    rng.uniform(-std::f64::consts::PI, std::f64::consts::PI)
                } else {
                    0.0
                }
            })
        })
    }

    /// Refuses a build that computes this chain's dynamics wrongly
    /// ([`ChainError::Inconsistent`]): at the configurations
    /// [`SerialChain::new`] tries, the mass matrix must be what inverse
    /// dynamics gives. Two algorithms over one model that disagree mean a
    /// miscompiled build, not a bad model. A loader runs it once (the URDF
    /// loader does); [`SerialChain::new`] does not, since a controller
    /// identifying its payload builds a chain every cycle.
    pub fn check_dynamics_self_consistent(&self) -> Result<(), ChainError> {
        for q in self.check_configurations() {
            self.check_mass_matrix_against_inverse_dynamics(&q, &self.mass_matrix(&q))?;
        }
        Ok(())
    }

    /// Refuses a build whose mass matrix `m` at `q` is not what inverse
    /// dynamics gives ([`ChainError::Inconsistent`]): column j is the
    /// torque of a unit acceleration of joint j at rest, less the torque at
    /// rest.
    fn check_mass_matrix_against_inverse_dynamics(
        &self,
        q: &JointVector<N>,
        m: &JointMatrix<N>,
    ) -> Result<(), ChainError> {
        let largest = m.diagonal().max();
        let zero = JointVector::<N>::zeros();
        // Inverse dynamics at q with the link poses computed once.
        let poses = self.link_poses(q);
        let torque_for =
            |qdd: &JointVector<N>| self.newton_euler(&poses, &zero, qdd, -self.gravity_m_s2);
        let at_rest = torque_for(&zero);
        let scale = 1.0 + largest + at_rest.amax();
        for j in 0..N {
            let mut unit = zero;
            unit[j] = 1.0;
            let column = torque_for(&unit) - at_rest;
            let difference = (column - m.column(j)).amax();
            if difference.is_nan() || difference > MAX_SELF_CHECK_RELATIVE * scale {
                return Err(ChainError::Inconsistent { link: j });
            }
        }
        Ok(())
    }

    /// The joints, base to tip.
    pub fn joints(&self) -> &[ChainJoint; N] {
        &self.joints
    }

    /// The links' mass properties, base to tip.
    pub fn links(&self) -> &[LinkInertia; N] {
        &self.links
    }

    /// The tip frame's pose in the last link's frame (m).
    pub fn tip(&self) -> &Isometry3<f64> {
        &self.tip
    }

    /// Gravity in the base frame (m/s²).
    pub fn gravity_m_s2(&self) -> Vector3<f64> {
        self.gravity_m_s2
    }

    /// This chain with every link's mass and inertia multiplied by `factor`
    /// (a model error; the kinematics stays).
    pub fn with_masses_scaled(&self, factor: f64) -> Self {
        let mut scaled = *self;
        for link in &mut scaled.links {
            link.mass_kg *= factor;
            link.inertia_kg_m2 *= factor;
        }
        scaled
    }

    /// This chain with link `i`'s mass multiplied by `mass_factor[i]` and
    /// its rotational inertia about its centre of mass by
    /// `inertia_factor[i]` (a model error per link; the centres of mass and
    /// the kinematics stay), checked again by [`check_chain`]. Any factors
    /// > 0 keep every link a body; factors of 1 give this chain exactly.
    pub fn with_links_scaled(
        &self,
        mass_factor: &[f64; N],
        inertia_factor: &[f64; N],
    ) -> Result<Self, ChainError> {
        let mut scaled = *self;
        for ((link, m), i) in scaled.links.iter_mut().zip(mass_factor).zip(inertia_factor) {
            link.mass_kg *= m;
            link.inertia_kg_m2 *= *i;
        }
        Self::new(scaled.joints, scaled.links, scaled.tip, scaled.gravity_m_s2)
    }

    /// This chain carrying `payload`, a rigid body given in the tip frame
    /// (its centre of mass in tip-frame coordinates, its inertia about that
    /// centre in tip-frame axes), merged into the last link at the tip
    /// frame's pose ([`LinkInertia::merged`]), checked again by
    /// [`check_chain`]. A chain of no joints carries nothing.
    pub fn with_tip_payload(&self, payload: &LinkInertia) -> Result<Self, ChainError> {
        if !payload.is_finite() {
            return Err(ChainError::NotFinite { link: N });
        }
        if !payload.is_body() {
            return Err(ChainError::ImpossibleInertia { link: N });
        }
        let mut carried = *self;
        if let Some(last) = carried.links.last_mut() {
            *last = last.merged(payload, &self.tip);
        }
        Self::new(
            carried.joints,
            carried.links,
            carried.tip,
            carried.gravity_m_s2,
        )
    }

    /// Pose of link `i` in its parent's frame at joint position `qi`.
    fn joint_pose(&self, i: usize, qi: f64) -> Isometry3<f64> {
        self.joints[i].pose(qi)
    }

    /// Pose of each link in its parent at joint positions `q`.
    fn link_poses(&self, q: &JointVector<N>) -> LinkPoses<N> {
        let mut rotation = [Matrix3::identity(); N];
        let mut position = [Vector3::zeros(); N];
        for i in 0..N {
            let pose = self.joint_pose(i, q[i]);
            rotation[i] = *pose.rotation.to_rotation_matrix().matrix();
            position[i] = pose.translation.vector;
        }
        LinkPoses { rotation, position }
    }

    /// The joint's motion subspace `(angular, linear)` in its link's frame.
    fn subspace(&self, i: usize) -> (Vector3<f64>, Vector3<f64>) {
        let axis = self.joints[i].axis.into_inner();
        match self.joints[i].kind {
            JointKind::Revolute => (axis, Vector3::zeros()),
            JointKind::Prismatic => (Vector3::zeros(), axis),
        }
    }

    /// Velocities and accelerations of every link (the forward pass of the
    /// Newton–Euler algorithm), with the base accelerating at
    /// `base_acceleration` (linear, base frame; `-gravity` enters gravity).
    fn link_motion(
        &self,
        poses: &LinkPoses<N>,
        qd: &JointVector<N>,
        qdd: &JointVector<N>,
        base_acceleration: Vector3<f64>,
    ) -> LinkMotion<N> {
        let zero = (Vector3::zeros(), Vector3::zeros());
        let mut velocity = [zero; N];
        let mut acceleration = [zero; N];
        let (mut w, mut v) = (Vector3::zeros(), Vector3::zeros());
        let (mut dw, mut dv) = (Vector3::zeros(), base_acceleration);
        for i in 0..N {
            let (r, p) = (&poses.rotation[i], &poses.position[i]);
            let rt = r.transpose();
            // The parent's motion seen from this link's frame.
            let (w_in, v_in) = (rt * w, rt * (v + w.cross(p)));
            let (dw_in, dv_in) = (rt * dw, rt * (dv + dw.cross(p)));
            let (s_w, s_v) = self.subspace(i);
            let (jw, jv) = (s_w * qd[i], s_v * qd[i]);
            w = w_in + jw;
            v = v_in + jv;
            // a = X a_parent + S qdd + v × (S qd).
            dw = dw_in + s_w * qdd[i] + w.cross(&jw);
            dv = dv_in + s_v * qdd[i] + w.cross(&jv) + v.cross(&jw);
            velocity[i] = (w, v);
            acceleration[i] = (dw, dv);
        }
        LinkMotion {
            velocity,
            acceleration,
        }
    }

    /// The joint torques (forces for prismatic joints) that give `qdd` at
    /// `(q, qd)` with the base accelerating at `base_acceleration`.
    fn newton_euler(
        &self,
        poses: &LinkPoses<N>,
        qd: &JointVector<N>,
        qdd: &JointVector<N>,
        base_acceleration: Vector3<f64>,
    ) -> JointVector<N> {
        let motion = self.link_motion(poses, qd, qdd, base_acceleration);
        let mut tau = JointVector::<N>::zeros();
        // The force the child exerts through its joint, in the child's frame.
        let (mut n_child, mut f_child) = (Vector3::zeros(), Vector3::zeros());
        for i in (0..N).rev() {
            let (w, v) = &motion.velocity[i];
            let (dw, dv) = &motion.acceleration[i];
            let link = &self.links[i];
            let (ia_n, ia_f) = link.momentum(dw, dv);
            let (h_n, h_f) = link.momentum(w, v);
            // f = I a + v ×* (I v), plus what the child needs.
            let mut n = ia_n + w.cross(&h_n) + v.cross(&h_f) + n_child;
            let mut f = ia_f + w.cross(&h_f) + f_child;
            let (s_w, s_v) = self.subspace(i);
            tau[i] = s_w.dot(&n) + s_v.dot(&f);
            // Into the parent's frame.
            let (r, p) = (&poses.rotation[i], &poses.position[i]);
            f = r * f;
            n = r * n + p.cross(&f);
            (n_child, f_child) = (n, f);
        }
        tau
    }

    /// Inverse dynamics with gravity: the torque that gives `qdd` (N·m, N).
    pub fn inverse_dynamics(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        qdd: &JointVector<N>,
    ) -> JointVector<N> {
        self.newton_euler(&self.link_poses(q), qd, qdd, -self.gravity_m_s2)
    }

    /// Bias torque h(q, q̇): Coriolis, centripetal and gravity (N·m, N).
    pub fn bias(&self, q: &JointVector<N>, qd: &JointVector<N>) -> JointVector<N> {
        self.inverse_dynamics(q, qd, &JointVector::<N>::zeros())
    }

    /// Gravity torque g(q) alone (N·m, N).
    pub fn gravity_torque(&self, q: &JointVector<N>) -> JointVector<N> {
        let zero = JointVector::<N>::zeros();
        self.inverse_dynamics(q, &zero, &zero)
    }

    /// Mass matrix M(q) (kg·m², kg·m, kg), exactly symmetric, by the
    /// composite-rigid-body algorithm: the inertia of each link with
    /// everything beyond it, `I_j`, gives column j as the force `I_j S_j`
    /// carried back to the base, read by each joint on the way.
    pub fn mass_matrix(&self, q: &JointVector<N>) -> JointMatrix<N> {
        self.mass_matrix_of(&self.link_poses(q))
    }

    /// [`SerialChain::mass_matrix`] at the link `poses` of a configuration.
    fn mass_matrix_of(&self, poses: &LinkPoses<N>) -> JointMatrix<N> {
        let mut composite = [SpatialInertia::ZERO; N];
        for i in (0..N).rev() {
            composite[i] = SpatialInertia::of(&self.links[i]);
            if i + 1 < N {
                let beyond = composite[i + 1].moved(&poses.rotation[i + 1], &poses.position[i + 1]);
                composite[i].add(&beyond);
            }
        }
        let mut m = JointMatrix::<N>::zeros();
        for j in 0..N {
            let (s_w, s_v) = self.subspace(j);
            let (mut n, mut f) = composite[j].momentum(&s_w, &s_v);
            m[(j, j)] = s_w.dot(&n) + s_v.dot(&f);
            for i in (0..j).rev() {
                // From link i + 1's frame into link i's.
                let (r, p) = (&poses.rotation[i + 1], &poses.position[i + 1]);
                f = r * f;
                n = r * n + p.cross(&f);
                let (s_w, s_v) = self.subspace(i);
                m[(i, j)] = s_w.dot(&n) + s_v.dot(&f);
                m[(j, i)] = m[(i, j)];
            }
        }
        m
    }

    /// Forward dynamics: q̈ under `tau`, or `None` when the mass matrix is
    /// not positive definite (a joint that moves no mass).
    pub fn forward_dynamics(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
        tau: &JointVector<N>,
    ) -> Option<JointVector<N>> {
        let rhs = tau - self.bias(q, qd);
        Cholesky::new(self.mass_matrix(q)).map(|c| c.solve(&rhs))
    }

    /// Pose of every link frame in the base frame at `q`.
    pub fn link_frames(&self, q: &JointVector<N>) -> [Isometry3<f64>; N] {
        self.frames_seeing_poses(q, |_, _| {})
    }

    /// Each link's pose in its parent ([`SerialChain::link_poses`]) and in
    /// the base ([`SerialChain::link_frames`]), from one evaluation of each
    /// joint's pose: bit for bit what the two give apart.
    fn poses_and_frames(&self, q: &JointVector<N>) -> (LinkPoses<N>, [Isometry3<f64>; N]) {
        let mut rotation = [Matrix3::identity(); N];
        let mut position = [Vector3::zeros(); N];
        let frames = self.frames_seeing_poses(q, |i, pose| {
            rotation[i] = *pose.rotation.to_rotation_matrix().matrix();
            position[i] = pose.translation.vector;
        });
        (LinkPoses { rotation, position }, frames)
    }

    /// The link frames in the base at `q`, handing each link's pose in its
    /// parent to `see` on the way (the one pass behind
    /// [`SerialChain::link_frames`] and `poses_and_frames`).
    fn frames_seeing_poses(
        &self,
        q: &JointVector<N>,
        mut see: impl FnMut(usize, &Isometry3<f64>),
    ) -> [Isometry3<f64>; N] {
        let mut frames = [Isometry3::identity(); N];
        let mut parent = Isometry3::identity();
        for (i, frame) in frames.iter_mut().enumerate() {
            let pose = self.joint_pose(i, q[i]);
            see(i, &pose);
            parent *= pose;
            *frame = parent;
        }
        frames
    }

    /// Mass matrix and bias at `(q, q̇)` with the link poses computed once;
    /// each is bit for bit [`SerialChain::mass_matrix`] and
    /// [`SerialChain::bias`].
    pub fn mass_and_bias(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
    ) -> (JointMatrix<N>, JointVector<N>) {
        let poses = self.link_poses(q);
        let bias = self.newton_euler(&poses, qd, &JointVector::<N>::zeros(), -self.gravity_m_s2);
        (self.mass_matrix_of(&poses), bias)
    }

    /// The tip's pose, Jacobian and J̇q̇ at `(q, q̇)` from one pass over the
    /// links: bit for bit [`SerialChain::tip_pose`],
    /// [`SerialChain::tip_jacobian`] and [`SerialChain::tip_jdot_qdot`].
    pub fn tip_kinematics(&self, q: &JointVector<N>, qd: &JointVector<N>) -> TipKinematics<N> {
        let (poses, frames) = self.poses_and_frames(q);
        let (jacobian_linear, jacobian_angular) = self.tip_jacobian_of(&frames);
        let (jdot_qdot_linear, jdot_qdot_angular) = self.tip_jdot_qdot_of(&poses, &frames, qd);
        TipKinematics {
            pose: self.tip_in_base(&frames),
            jacobian_linear,
            jacobian_angular,
            jdot_qdot_linear,
            jdot_qdot_angular,
        }
    }

    /// [`SerialChain::tip_kinematics`] at rest (q̇ = 0) without the pass
    /// for J̇q̇, which is zero there: the same pose and Jacobian bit for bit.
    pub fn tip_kinematics_at_rest(&self, q: &JointVector<N>) -> TipKinematics<N> {
        let frames = self.link_frames(q);
        let (jacobian_linear, jacobian_angular) = self.tip_jacobian_of(&frames);
        TipKinematics {
            pose: self.tip_in_base(&frames),
            jacobian_linear,
            jacobian_angular,
            jdot_qdot_linear: Vector3::zeros(),
            jdot_qdot_angular: Vector3::zeros(),
        }
    }

    /// Pose of the tip frame in the base frame at `q`.
    pub fn tip_pose(&self, q: &JointVector<N>) -> Isometry3<f64> {
        self.tip_in_base(&self.link_frames(q))
    }

    /// The tip frame in the base frame, from the link `frames`.
    fn tip_in_base(&self, frames: &[Isometry3<f64>; N]) -> Isometry3<f64> {
        match frames.last() {
            Some(last) => last * self.tip,
            None => self.tip,
        }
    }

    /// Tip position in the base frame (m).
    pub fn tip_position(&self, q: &JointVector<N>) -> Vector3<f64> {
        self.tip_pose(q).translation.vector
    }

    /// The tip's geometric Jacobian in the base frame: `(linear, angular)`,
    /// so that the tip's velocity is `linear q̇` (m/s) and its angular
    /// velocity `angular q̇` (rad/s).
    pub fn tip_jacobian(&self, q: &JointVector<N>) -> (Jacobian3<N>, Jacobian3<N>) {
        self.tip_jacobian_of(&self.link_frames(q))
    }

    /// [`SerialChain::tip_jacobian`] from the link `frames` in the base.
    fn tip_jacobian_of(&self, frames: &[Isometry3<f64>; N]) -> (Jacobian3<N>, Jacobian3<N>) {
        let tip = self.tip_in_base(frames).translation.vector;
        let mut linear = Jacobian3::<N>::zeros();
        let mut angular = Jacobian3::<N>::zeros();
        for (i, frame) in frames.iter().enumerate() {
            let axis = frame.rotation * self.joints[i].axis.into_inner();
            match self.joints[i].kind {
                JointKind::Revolute => {
                    linear.set_column(i, &axis.cross(&(tip - frame.translation.vector)));
                    angular.set_column(i, &axis);
                }
                JointKind::Prismatic => linear.set_column(i, &axis),
            }
        }
        (linear, angular)
    }

    /// The velocity-product part of the tip's acceleration, `J̇ q̇`, in the
    /// base frame: `(linear m/s², angular rad/s²)`.
    pub fn tip_jdot_qdot(
        &self,
        q: &JointVector<N>,
        qd: &JointVector<N>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let (poses, frames) = self.poses_and_frames(q);
        self.tip_jdot_qdot_of(&poses, &frames, qd)
    }

    /// [`SerialChain::tip_jdot_qdot`] from the link `poses` in their
    /// parents and `frames` in the base.
    fn tip_jdot_qdot_of(
        &self,
        poses: &LinkPoses<N>,
        frames: &[Isometry3<f64>; N],
        qd: &JointVector<N>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        if N == 0 {
            return (Vector3::zeros(), Vector3::zeros());
        }
        let zero = JointVector::<N>::zeros();
        let motion = self.link_motion(poses, qd, &zero, Vector3::zeros());
        let (w, v) = motion.velocity[N - 1];
        let (dw, dv) = motion.acceleration[N - 1];
        // From the spatial acceleration of the frame to the classical
        // acceleration of the tip point, in the last link's frame.
        let r = self.tip.translation.vector;
        let tip_velocity = v + w.cross(&r);
        let linear = dv + dw.cross(&r) + w.cross(&tip_velocity);
        let to_base = frames[N - 1].rotation;
        (to_base * linear, to_base * dw)
    }

    /// Kinetic energy ½ q̇ᵀ M q̇ (J), from the links' own velocities.
    pub fn kinetic_energy(&self, q: &JointVector<N>, qd: &JointVector<N>) -> f64 {
        let poses = self.link_poses(q);
        let motion = self.link_motion(&poses, qd, &JointVector::<N>::zeros(), Vector3::zeros());
        motion
            .velocity
            .iter()
            .zip(&self.links)
            .map(|((w, v), link)| {
                let (angular, linear) = link.momentum(w, v);
                0.5 * (w.dot(&angular) + v.dot(&linear))
            })
            .sum()
    }
}

/// The paper's SCARA ([`ScaraParams`](super::ScaraParams)) as a chain: two
/// revolute joints about vertical axes (no gravity load), uniform rods
/// (inertia m l²/12 about their centre) and the payload folded into link 2
/// as a point mass at the tip.
pub fn scara_chain(params: &super::ScaraParams) -> Result<SerialChain<2>, ChainError> {
    let rod = |mass_kg: f64, length_m: f64| {
        let across = mass_kg * length_m * length_m / 12.0;
        LinkInertia {
            mass_kg,
            com_m: Vector3::new(length_m / 2.0, 0.0, 0.0),
            inertia_kg_m2: Matrix3::from_diagonal(&Vector3::new(0.0, across, across)),
        }
    };
    let tip = Isometry3::translation(params.l2_m, 0.0, 0.0);
    let link2 = rod(params.m2_kg, params.l2_m)
        .merged(&LinkInertia::point(params.mt_kg, Vector3::zeros()), &tip);
    let vertical = |origin| ChainJoint {
        kind: JointKind::Revolute,
        origin,
        axis: Vector3::z_axis(),
    };
    SerialChain::new(
        [
            vertical(Isometry3::identity()),
            vertical(Isometry3::translation(params.l1_m, 0.0, 0.0)),
        ],
        [rod(params.m1_kg, params.l1_m), link2],
        tip,
        Vector3::zeros(),
    )
}

#[cfg(test)]
pub(crate) mod tests;
