//! The chain algorithms against the SCARA's closed form, a pendulum's
//! textbook torque, and — on random 7-joint arms with prismatic joints,
//! offsets and tilted axes — against identities that do not share their
//! code path: the links' kinetic energy, finite differences of the tip
//! position and of J q̇, the Lagrangian form of the bias torque, forward
//! dynamics inverting inverse dynamics, and the exact derivatives of both
//! dynamics against central differences (also on the SCARA, with and without
//! a prismatic quill under gravity).

use super::*;
use crate::model::{JointState2, Scara, ScaraParams};
use crate::rng::SplitMix64;
use nalgebra::{Matrix2, Vector2};

/// |a - b| <= tol * max(1, |b|) elementwise, with a message naming `what`.
fn assert_close<const R: usize, const C: usize>(
    what: &str,
    a: &SMatrix<f64, R, C>,
    b: &SMatrix<f64, R, C>,
    tol: f64,
) {
    for (x, y) in a.iter().zip(b.iter()) {
        assert!(
            (x - y).abs() <= tol * y.abs().max(1.0),
            "{what}: {a} differs from {b} beyond {tol}"
        );
    }
}

fn random_state<const N: usize>(
    rng: &mut SplitMix64,
    speed: f64,
) -> (JointVector<N>, JointVector<N>) {
    let q = JointVector::<N>::from_fn(|_, _| rng.uniform(-3.1, 3.1));
    let qd = JointVector::<N>::from_fn(|_, _| rng.uniform(-speed, speed));
    (q, qd)
}

#[test]
fn the_scara_built_as_a_chain_reproduces_the_closed_form_to_1e_12() {
    let mut rng = SplitMix64::new(11);
    for params in [
        ScaraParams::PAPER,
        ScaraParams {
            m1_kg: 3.0,
            m2_kg: 0.7,
            mt_kg: 0.0,
            l1_m: 0.9,
            l2_m: 0.35,
        },
    ] {
        let scara = Scara::new(params).unwrap();
        let chain = scara_chain(&params).unwrap();
        for _ in 0..1000 {
            let (q, qd) = random_state::<2>(&mut rng, 10.0);
            let state = JointState2 {
                q: Vector2::new(q[0], q[1]),
                qd: Vector2::new(qd[0], qd[1]),
            };
            let m: Matrix2<f64> = chain.mass_matrix(&q);
            assert_close("mass matrix", &m, &scara.mass_matrix(&state.q), 1e-12);
            assert_close(
                "bias",
                &chain.bias(&q, &qd),
                &scara.bias(&state.q, &state.qd),
                1e-12,
            );
            let tip = chain.tip_position(&q);
            assert_close(
                "tip",
                &Vector2::new(tip.x, tip.y),
                &scara.forward_kinematics(&state.q),
                1e-12,
            );
            assert!(tip.z.abs() <= 1e-15, "the SCARA's tip stays in its plane");
            let (linear, _) = chain.tip_jacobian(&q);
            assert_close(
                "jacobian",
                &linear.fixed_rows::<2>(0).into_owned(),
                &scara.jacobian(&state.q),
                1e-12,
            );
            let (jdqd, _) = chain.tip_jdot_qdot(&q, &qd);
            assert_close(
                "jdot qdot",
                &Vector2::new(jdqd.x, jdqd.y),
                &scara.jdot_qdot(&state.q, &state.qd),
                1e-12,
            );
            let tau = JointVector::<2>::new(rng.uniform(-4.0, 4.0), rng.uniform(-2.0, 2.0));
            let qdd = chain.forward_dynamics(&q, &qd, &tau).unwrap();
            assert_close(
                "forward dynamics",
                &qdd,
                &scara.forward_dynamics(&state.q, &state.qd, &Vector2::new(tau[0], tau[1])),
                1e-12,
            );
        }
    }
}

#[test]
fn a_pendulum_under_gravity_needs_its_textbook_torque() {
    let (m, l, g) = (2.0, 0.8, 9.81);
    let rod = LinkInertia {
        mass_kg: m,
        com_m: Vector3::new(l / 2.0, 0.0, 0.0),
        inertia_kg_m2: Matrix3::from_diagonal(&Vector3::new(
            0.0,
            m * l * l / 12.0,
            m * l * l / 12.0,
        )),
    };
    let joint = ChainJoint {
        kind: JointKind::Revolute,
        origin: Isometry3::identity(),
        axis: Vector3::y_axis(),
    };
    let tip = Isometry3::translation(l, 0.0, 0.0);
    let chain = SerialChain::new([joint], [rod], tip, Vector3::new(0.0, 0.0, -g)).unwrap();
    for q in [-1.2, 0.0, 0.4, 2.5] {
        let q = JointVector::<1>::new(q);
        // Rotating about +y by q lowers the rod: V = -m g (l/2) sin q.
        let expected = -m * g * (l / 2.0) * q[0].cos();
        assert!((chain.gravity_torque(&q)[0] - expected).abs() < 1e-12);
        assert!((chain.mass_matrix(&q)[(0, 0)] - m * l * l / 3.0).abs() < 1e-12);
        // Held still by exactly that torque, it does not accelerate.
        let qdd = chain
            .forward_dynamics(
                &q,
                &JointVector::<1>::zeros(),
                &JointVector::<1>::new(expected),
            )
            .unwrap();
        assert!(qdd[0].abs() < 1e-12);
    }
}

/// A physical inertia: principal moments obeying the triangle inequality,
/// turned by a random rotation.
fn random_inertia(rng: &mut SplitMix64) -> Matrix3<f64> {
    let a = rng.uniform(0.005, 0.2);
    let b = rng.uniform(0.005, 0.2);
    let c = rng.uniform((a - b).abs(), a + b);
    let r = random_rotation(rng).to_rotation_matrix();
    r.matrix() * Matrix3::from_diagonal(&Vector3::new(a, b, c)) * r.matrix().transpose()
}

fn random_rotation(rng: &mut SplitMix64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(
        rng.uniform(-3.1, 3.1),
        rng.uniform(-1.5, 1.5),
        rng.uniform(-3.1, 3.1),
    )
}

fn random_vector(rng: &mut SplitMix64, size: f64) -> Vector3<f64> {
    Vector3::new(
        rng.uniform(-size, size),
        rng.uniform(-size, size),
        rng.uniform(-size, size),
    )
}

/// A 7-joint arm with random offsets, tilted axes, two prismatic joints and
/// random links, under gravity along a random direction.
pub(crate) fn random_arm(rng: &mut SplitMix64) -> SerialChain<7> {
    let joints = std::array::from_fn(|i| ChainJoint {
        kind: if i == 2 || i == 5 {
            JointKind::Prismatic
        } else {
            JointKind::Revolute
        },
        origin: Isometry3::from_parts(
            Translation3::from(random_vector(rng, 0.3)),
            random_rotation(rng),
        ),
        axis: Unit::new_normalize(random_vector(rng, 1.0) + Vector3::new(0.0, 0.0, 0.1)),
    });
    let links = std::array::from_fn(|_| LinkInertia {
        mass_kg: rng.uniform(0.2, 4.0),
        com_m: random_vector(rng, 0.15),
        inertia_kg_m2: random_inertia(rng),
    });
    let tip = Isometry3::from_parts(
        Translation3::from(random_vector(rng, 0.1)),
        random_rotation(rng),
    );
    SerialChain::new(joints, links, tip, random_vector(rng, 9.81)).unwrap()
}

/// Potential energy −Σ m gᵀ c of the links' centres of mass (J).
fn potential_energy<const N: usize>(chain: &SerialChain<N>, q: &JointVector<N>) -> f64 {
    chain
        .link_frames(q)
        .iter()
        .zip(chain.links())
        .map(|(frame, link)| {
            let com = frame * Point3::from(link.com_m);
            -link.mass_kg * chain.gravity_m_s2().dot(&com.coords)
        })
        .sum()
}

#[test]
fn random_seven_joint_arms_satisfy_identities_that_share_no_code_path() {
    let mut rng = SplitMix64::new(5);
    let h = 1e-6;
    for _ in 0..200 {
        let arm = random_arm(&mut rng);
        let (q, qd) = random_state::<7>(&mut rng, 2.0);
        let m = arm.mass_matrix(&q);
        assert!(m.cholesky().is_some(), "M positive definite");
        // ½ q̇ᵀ M q̇ against the links' own momenta.
        let energy = arm.kinetic_energy(&q, &qd);
        assert!((0.5 * qd.dot(&(m * qd)) - energy).abs() <= 1e-10 * energy.max(1.0));

        let unit = |j: usize| {
            let mut e = JointVector::<7>::zeros();
            e[j] = 1.0;
            e
        };
        // The Jacobian against central differences of the tip position.
        let (linear, angular) = arm.tip_jacobian(&q);
        for j in 0..7 {
            let diff = (arm.tip_position(&(q + unit(j) * h))
                - arm.tip_position(&(q - unit(j) * h)))
                / (2.0 * h);
            assert_close(
                "jacobian column",
                &diff,
                &linear.column(j).into_owned(),
                1e-6,
            );
        }
        // J̇ q̇ against the derivative of J q̇ along q + t q̇.
        let (jdqd, jdqd_angular) = arm.tip_jdot_qdot(&q, &qd);
        let (lp, ap) = arm.tip_jacobian(&(q + qd * h));
        let (lm, am) = arm.tip_jacobian(&(q - qd * h));
        assert_close("jdot qdot", &((lp - lm) * qd / (2.0 * h)), &jdqd, 1e-5);
        assert_close(
            "jdot qdot, angular",
            &((ap - am) * qd / (2.0 * h)),
            &jdqd_angular,
            1e-5,
        );
        let _ = angular;

        // Lagrange: h = Ṁ q̇ − ½ ∂(q̇ᵀ M q̇)/∂q + ∂V/∂q.
        let mdot = (arm.mass_matrix(&(q + qd * h)) - arm.mass_matrix(&(q - qd * h))) / (2.0 * h);
        let mut lagrange = mdot * qd;
        for j in 0..7 {
            let (up, down) = (q + unit(j) * h, q - unit(j) * h);
            let dke = (arm.mass_matrix(&up) - arm.mass_matrix(&down)) / (2.0 * h);
            let dv = (potential_energy(&arm, &up) - potential_energy(&arm, &down)) / (2.0 * h);
            lagrange[j] += -0.5 * qd.dot(&(dke * qd)) + dv;
        }
        assert_close("bias by Lagrange", &lagrange, &arm.bias(&q, &qd), 1e-5);

        // Forward dynamics inverts inverse dynamics.
        let tau = JointVector::<7>::from_fn(|_, _| rng.uniform(-20.0, 20.0));
        let qdd = arm.forward_dynamics(&q, &qd, &tau).unwrap();
        assert_close(
            "inverse of forward",
            &arm.inverse_dynamics(&q, &qd, &qdd),
            &tau,
            1e-9,
        );
    }
}

#[test]
fn folding_a_fixed_link_in_adds_mass_and_moves_the_centre() {
    let a = LinkInertia::point(1.0, Vector3::zeros());
    let b = LinkInertia::point(3.0, Vector3::zeros());
    let merged = a.merged(&b, &Isometry3::translation(0.4, 0.0, 0.0));
    assert_eq!(merged.mass_kg, 4.0);
    assert!((merged.com_m - Vector3::new(0.3, 0.0, 0.0)).norm() < 1e-15);
    // Two points 0.4 m apart: m1 m2 / (m1 + m2) d² about the perpendicular axes.
    let reduced = 1.0 * 3.0 / 4.0 * 0.16;
    let expected = Matrix3::from_diagonal(&Vector3::new(0.0, reduced, reduced));
    assert_close("merged inertia", &merged.inertia_kg_m2, &expected, 1e-15);
    // A turned child: its inertia turns with it.
    let rod = LinkInertia {
        mass_kg: 2.0,
        com_m: Vector3::zeros(),
        inertia_kg_m2: Matrix3::from_diagonal(&Vector3::new(0.0, 0.5, 0.5)),
    };
    let turned = LinkInertia::ZERO.merged(
        &rod,
        &Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
        ),
    );
    let expected = Matrix3::from_diagonal(&Vector3::new(0.5, 0.0, 0.5));
    assert_close("turned inertia", &turned.inertia_kg_m2, &expected, 1e-15);
}

#[test]
fn impossible_links_are_refused_with_the_link_named() {
    let joint = ChainJoint {
        kind: JointKind::Revolute,
        origin: Isometry3::identity(),
        axis: Vector3::z_axis(),
    };
    let ok = LinkInertia::point(1.0, Vector3::new(0.1, 0.0, 0.0));
    let build = |second: LinkInertia| {
        SerialChain::new(
            [joint, joint],
            [ok, second],
            Isometry3::identity(),
            Vector3::zeros(),
        )
    };
    assert!(build(ok).is_ok());
    let negative = LinkInertia::point(-1.0, Vector3::zeros());
    assert_eq!(
        build(negative),
        Err(ChainError::ImpossibleInertia { link: 1 })
    );
    let triangle = LinkInertia {
        mass_kg: 1.0,
        com_m: Vector3::zeros(),
        inertia_kg_m2: Matrix3::from_diagonal(&Vector3::new(0.1, 0.1, 0.5)),
    };
    assert_eq!(
        build(triangle),
        Err(ChainError::ImpossibleInertia { link: 1 })
    );
    let mut skew = triangle;
    skew.inertia_kg_m2 = Matrix3::from_diagonal(&Vector3::new(0.1, 0.1, 0.1));
    skew.inertia_kg_m2[(0, 1)] = 0.05;
    assert_eq!(build(skew), Err(ChainError::ImpossibleInertia { link: 1 }));
    let nan = LinkInertia::point(f64::NAN, Vector3::zeros());
    assert_eq!(build(nan), Err(ChainError::NotFinite { link: 1 }));
    let ghost = LinkInertia {
        mass_kg: 0.0,
        ..triangle
    };
    assert_eq!(build(ghost), Err(ChainError::ImpossibleInertia { link: 1 }));
}

/// A joint must move something: a massless link, or a revolute joint that
/// turns a point or a rod on its own axis, makes the mass matrix singular
/// and is refused; the same point on a prismatic joint, or off the axis, is
/// fine.
#[test]
fn a_joint_that_moves_nothing_is_refused_with_its_link_named() {
    let joint = |kind| ChainJoint {
        kind,
        origin: Isometry3::identity(),
        axis: Vector3::z_axis(),
    };
    let ok = LinkInertia::point(1.0, Vector3::new(0.1, 0.0, 0.0));
    let build = |kind, second: LinkInertia| {
        SerialChain::new(
            [joint(JointKind::Revolute), joint(kind)],
            [ok, second],
            Isometry3::identity(),
            Vector3::new(0.0, 0.0, -9.81),
        )
    };
    let on_axis = LinkInertia::point(1.0, Vector3::new(0.0, 0.0, 0.3));
    let rod_on_axis = LinkInertia {
        inertia_kg_m2: Matrix3::from_diagonal(&Vector3::new(0.01, 0.01, 0.0)),
        ..on_axis
    };
    use JointKind::{Prismatic, Revolute};
    assert_eq!(
        build(Revolute, LinkInertia::ZERO),
        Err(ChainError::NoMass { link: 1 })
    );
    assert_eq!(
        build(Revolute, on_axis),
        Err(ChainError::NoInertiaAboutAxis { link: 1 })
    );
    assert_eq!(
        build(Revolute, rod_on_axis),
        Err(ChainError::NoInertiaAboutAxis { link: 1 })
    );
    assert!(build(Prismatic, on_axis).is_ok());
    let chain = build(
        Revolute,
        LinkInertia::point(1.0, Vector3::new(0.0, 0.01, 0.3)),
    )
    .unwrap();
    let q = JointVector::<2>::new(0.3, -1.0);
    assert!(Cholesky::new(chain.mass_matrix(&q)).is_some());
    let huge = LinkInertia::point(1e300, Vector3::new(1e10, 0.0, 0.0));
    assert_eq!(build(Revolute, huge), Err(ChainError::TooLarge { link: 1 }));
    // A second link a thousand kilometres out: regular on paper, singular in f64.
    let far = SerialChain::new(
        [
            joint(Revolute),
            ChainJoint {
                origin: Isometry3::translation(1e6, 0.0, 0.0),
                ..joint(Revolute)
            },
        ],
        [ok, ok],
        Isometry3::identity(),
        Vector3::zeros(),
    );
    assert_eq!(far, Err(ChainError::IllConditioned { link: 1 }));
    let error = build(Revolute, LinkInertia::ZERO).unwrap_err();
    assert_eq!(error.link(), 1);
    assert!(
        error
            .to_string()
            .starts_with("link 1: the link has no mass"),
        "{error}"
    );
}

/// The composite-rigid-body mass matrix equals the one built from N columns
/// of the inverse dynamics (unit accelerations, no velocity, no gravity),
/// the method it replaced, on random 7-joint arms.
#[test]
fn the_composite_rigid_body_mass_matrix_equals_inverse_dynamics_columns() {
    let mut rng = SplitMix64::new(0xC4BA);
    for _ in 0..200 {
        let arm = random_arm(&mut rng).with_gravity_removed_for_test();
        let (q, _) = random_state::<7>(&mut rng, 0.0);
        let zero = JointVector::<7>::zeros();
        let columns = JointMatrix::<7>::from_fn(|i, j| {
            let mut unit = zero;
            unit[j] = 1.0;
            arm.inverse_dynamics(&q, &zero, &unit)[i]
        });
        let m = arm.mass_matrix(&q);
        assert_close("mass matrix", &m, &columns, 1e-12);
        assert_eq!(m, m.transpose());
    }
}

impl SerialChain<7> {
    /// This chain without gravity (so that inverse dynamics at rest is M q̈).
    fn with_gravity_removed_for_test(&self) -> Self {
        let mut c = *self;
        c.gravity_m_s2 = Vector3::zeros();
        c
    }
}

/// max |a − b| / max |b|: the relative difference the Pinocchio cross-check
/// uses (`examples/crosscheck/rigid_body.py`).
fn relative_difference<const R: usize, const C: usize>(
    a: &SMatrix<f64, R, C>,
    b: &SMatrix<f64, R, C>,
) -> f64 {
    (a - b).abs().max() / b.abs().max().max(f64::MIN_POSITIVE)
}

/// Central differences of `f` along every joint: column j is
/// (f(x + h e_j) − f(x − h e_j)) / 2h.
fn central_differences<const N: usize>(
    x: &JointVector<N>,
    h: f64,
    f: impl Fn(&JointVector<N>) -> JointVector<N>,
) -> JointMatrix<N> {
    let mut d = JointMatrix::<N>::zeros();
    for j in 0..N {
        let mut up = *x;
        let mut down = *x;
        up[j] += h;
        down[j] -= h;
        d.set_column(j, &((f(&up) - f(&down)) / (2.0 * h)));
    }
    d
}

/// The exact derivatives of forward and inverse dynamics against central
/// differences (step 1e-6) at `(q, qd, tau)`, to `tolerance` relative; returns
/// the largest relative difference. Also checks that the comparison can fail:
/// each reference is far from zero and not symmetric, so neither a zero
/// matrix nor the transposed derivative would pass.
fn check_derivatives_against_differences<const N: usize>(
    chain: &SerialChain<N>,
    q: &JointVector<N>,
    qd: &JointVector<N>,
    tau: &JointVector<N>,
    tolerance: f64,
) -> f64 {
    let h = 1e-6;
    let fd = |q: &JointVector<N>, qd: &JointVector<N>, tau: &JointVector<N>| {
        chain.forward_dynamics(q, qd, tau).unwrap()
    };
    let exact = chain.forward_dynamics_derivatives(q, qd, tau).unwrap();
    assert_eq!(exact.qdd, fd(q, qd, tau), "the same q̈ as forward_dynamics");
    let id = chain.inverse_dynamics_derivatives(q, qd, &exact.qdd);
    assert_close("τ = ID(q, q̇, FD(q, q̇, τ))", &id.tau, tau, 1e-9);
    let pairs = [
        (
            "∂q̈/∂q",
            exact.d_qdd_d_q,
            central_differences(q, h, |x| fd(x, qd, tau)),
        ),
        (
            "∂q̈/∂q̇",
            exact.d_qdd_d_qd,
            central_differences(qd, h, |x| fd(q, x, tau)),
        ),
        (
            "∂q̈/∂τ",
            exact.d_qdd_d_tau,
            central_differences(tau, h, |x| fd(q, qd, x)),
        ),
        (
            "∂τ/∂q",
            id.d_tau_d_q,
            central_differences(q, h, |x| chain.inverse_dynamics(x, qd, &exact.qdd)),
        ),
        (
            "∂τ/∂q̇",
            id.d_tau_d_qd,
            central_differences(qd, h, |x| chain.inverse_dynamics(q, x, &exact.qdd)),
        ),
    ];
    let mut worst = 0.0_f64;
    for (what, exact, differences) in pairs {
        let d = relative_difference(&exact, &differences);
        assert!(
            d <= tolerance,
            "{what}: {exact} differs from central differences {differences} by {d:.2e}"
        );
        worst = worst.max(d);
        assert!(differences.abs().max() > 1e-3, "{what} is not trivial");
        if what != "∂q̈/∂τ" {
            assert!(
                relative_difference(&exact.transpose(), &differences) > 100.0 * tolerance,
                "{what}: its transpose would pass too"
            );
        }
    }
    worst
}

#[test]
fn dynamics_derivatives_of_random_seven_joint_arms_match_central_differences() {
    let mut rng = SplitMix64::new(0xD1FF);
    let mut worst = 0.0_f64;
    for _ in 0..50 {
        let arm = random_arm(&mut rng);
        let (q, qd) = random_state::<7>(&mut rng, 2.0);
        let tau = JointVector::<7>::from_fn(|_, _| rng.uniform(-20.0, 20.0));
        worst = worst.max(check_derivatives_against_differences(
            &arm, &q, &qd, &tau, 1e-6,
        ));
    }
    eprintln!("largest relative difference from central differences: {worst:.2e}");
}

#[test]
fn dynamics_derivatives_of_the_scara_match_central_differences() {
    let mut rng = SplitMix64::new(0x5CA7A);
    let paper = scara_chain(&ScaraParams::PAPER).unwrap();
    // A SCARA with its vertical quill: a prismatic joint along z under
    // gravity, and a wrist turning about it.
    let rod = |mass_kg: f64, length_m: f64| LinkInertia {
        mass_kg,
        com_m: Vector3::new(length_m / 2.0, 0.0, 0.0),
        inertia_kg_m2: Matrix3::from_diagonal(&Vector3::new(
            1e-4,
            mass_kg * length_m * length_m / 12.0,
            mass_kg * length_m * length_m / 12.0,
        )),
    };
    let joint = |kind, x_m: f64| ChainJoint {
        kind,
        origin: Isometry3::translation(x_m, 0.0, 0.0),
        axis: Vector3::z_axis(),
    };
    let quill = LinkInertia {
        mass_kg: 0.8,
        com_m: Vector3::new(0.0, 0.0, -0.1),
        inertia_kg_m2: Matrix3::from_diagonal(&Vector3::new(3e-3, 3e-3, 1e-4)),
    };
    let wrist = LinkInertia {
        mass_kg: 0.5,
        com_m: Vector3::new(0.02, 0.01, -0.03),
        inertia_kg_m2: Matrix3::from_diagonal(&Vector3::new(8e-4, 6e-4, 5e-4)),
    };
    use JointKind::{Prismatic, Revolute};
    let with_quill = SerialChain::new(
        [
            joint(Revolute, 0.0),
            joint(Revolute, 0.4),
            joint(Prismatic, 0.3),
            joint(Revolute, 0.0),
        ],
        [rod(3.0, 0.4), rod(1.5, 0.3), quill, wrist],
        Isometry3::translation(0.0, 0.0, -0.15),
        Vector3::new(0.0, 0.0, -9.81),
    )
    .unwrap();
    for _ in 0..50 {
        let (q, qd) = random_state::<2>(&mut rng, 5.0);
        let tau = JointVector::<2>::new(rng.uniform(-4.0, 4.0), rng.uniform(-2.0, 2.0));
        check_derivatives_against_differences(&paper, &q, &qd, &tau, 1e-6);
        let (mut q, qd) = random_state::<4>(&mut rng, 2.0);
        q[2] = rng.uniform(-0.2, 0.0);
        let tau = JointVector::<4>::from_fn(|_, _| rng.uniform(-5.0, 5.0));
        check_derivatives_against_differences(&with_quill, &q, &qd, &tau, 1e-6);
        // The quill slides along the turning axes: it carries 1.3 kg against
        // gravity, decoupled from the rest, so q̈₃ = τ₃ / 1.3 kg − 9.81 m/s²
        // whatever the other joints do.
        let d = with_quill
            .forward_dynamics_derivatives(&q, &qd, &tau)
            .unwrap();
        assert!((d.qdd[2] - (tau[2] / 1.3 - 9.81)).abs() < 1e-12);
        assert!((d.d_qdd_d_tau[(2, 2)] - 1.0 / 1.3).abs() < 1e-12);
        let others = d.d_qdd_d_q.row(2).abs().max() + d.d_qdd_d_qd.row(2).abs().max();
        assert!(
            others < 1e-12,
            "the quill's q̈ depends on nothing but τ₃: {others}"
        );
    }
}

/// The base-frame Jacobian `(linear, angular)` of the point `at_m` of link
/// `link` (its own frame), column by column from the joint axes.
fn point_jacobian<const N: usize>(
    chain: &SerialChain<N>,
    q: &JointVector<N>,
    link: usize,
    at_m: &Vector3<f64>,
) -> (Jacobian3<N>, Jacobian3<N>) {
    let frames = chain.link_frames(q);
    let point = (frames[link] * Point3::from(*at_m)).coords;
    let mut linear = Jacobian3::<N>::zeros();
    let mut angular = Jacobian3::<N>::zeros();
    for (j, frame) in frames.iter().enumerate().take(link + 1) {
        let axis = frame.rotation * chain.joints()[j].axis.into_inner();
        match chain.joints()[j].kind {
            JointKind::Revolute => {
                linear.set_column(j, &axis.cross(&(point - frame.translation.vector)));
                angular.set_column(j, &axis);
            }
            JointKind::Prismatic => linear.set_column(j, &axis),
        }
    }
    (linear, angular)
}

#[test]
fn scaling_one_links_mass_or_inertia_changes_the_mass_matrix_by_that_links_share() {
    let mut rng = SplitMix64::new(23);
    let chain = random_arm(&mut rng);
    let ones = [1.0; 7];
    assert_eq!(chain.with_links_scaled(&ones, &ones).unwrap(), chain);
    // Link 3 (index 2): its mass times 1.5, then its inertia times 0.4.
    let mut mass = ones;
    mass[2] = 1.5;
    let mut inertia = ones;
    inertia[2] = 0.4;
    let heavier = chain.with_links_scaled(&mass, &ones).unwrap();
    let rounder = chain.with_links_scaled(&ones, &inertia).unwrap();
    let link = chain.links()[2];
    for _ in 0..20 {
        let (q, _) = random_state::<7>(&mut rng, 0.0);
        let (jc, jw) = point_jacobian(&chain, &q, 2, &link.com_m);
        let m = chain.mass_matrix(&q);
        // A link's share: m J_cᵀ J_c (its mass at its centre) plus
        // J_ωᵀ R I Rᵀ J_ω (its inertia about the centre).
        let expected = m + jc.transpose() * jc * (0.5 * link.mass_kg);
        assert_close("mass x1.5", &heavier.mass_matrix(&q), &expected, 1e-12);
        let r = chain.link_frames(&q)[2].rotation.to_rotation_matrix();
        let turned = r.matrix() * link.inertia_kg_m2 * r.matrix().transpose();
        let expected = m - jw.transpose() * turned * jw * 0.6;
        assert_close("inertia x0.4", &rounder.mass_matrix(&q), &expected, 1e-12);
        // Neither changes the kinematics, and the inertia alone not gravity.
        assert_eq!(heavier.tip_pose(&q), chain.tip_pose(&q));
        assert_close(
            "gravity",
            &rounder.gravity_torque(&q),
            &chain.gravity_torque(&q),
            1e-12,
        );
    }
}

#[test]
fn a_tip_payload_adds_its_weight_through_the_tip_jacobian_and_its_inertia() {
    let mut rng = SplitMix64::new(29);
    let chain = random_arm(&mut rng);
    let gravity = chain.gravity_m_s2();
    // A 2 kg point mass at the tip frame's origin.
    let point = chain
        .with_tip_payload(&LinkInertia::point(2.0, Vector3::zeros()))
        .unwrap();
    // A 1.3 kg body off the tip frame's origin, with its own inertia (tip axes).
    let body = LinkInertia {
        mass_kg: 1.3,
        com_m: Vector3::new(0.02, -0.01, 0.05),
        inertia_kg_m2: random_inertia(&mut rng),
    };
    let carrying = chain.with_tip_payload(&body).unwrap();
    let tip = chain.tip;
    for _ in 0..20 {
        let (q, _) = random_state::<7>(&mut rng, 0.0);
        let (jt, _) = chain.tip_jacobian(&q);
        // Holding 2 kg more at the tip takes −J_tipᵀ (2 kg g).
        let expected = chain.gravity_torque(&q) - jt.transpose() * (gravity * 2.0);
        assert_close("gravity", &point.gravity_torque(&q), &expected, 1e-12);
        let expected = chain.mass_matrix(&q) + jt.transpose() * jt * 2.0;
        assert_close("point mass", &point.mass_matrix(&q), &expected, 1e-12);
        // The body: its mass at its centre and its inertia, turned into the base.
        let centre = (tip * Point3::from(body.com_m)).coords;
        let (jc, jw) = point_jacobian(&chain, &q, 6, &centre);
        let r = (chain.link_frames(&q)[6] * tip)
            .rotation
            .to_rotation_matrix();
        let turned = r.matrix() * body.inertia_kg_m2 * r.matrix().transpose();
        let expected = chain.mass_matrix(&q)
            + jc.transpose() * jc * body.mass_kg
            + jw.transpose() * turned * jw;
        assert_close("body", &carrying.mass_matrix(&q), &expected, 1e-12);
        let expected = chain.gravity_torque(&q) - jc.transpose() * (gravity * body.mass_kg);
        assert_close(
            "body gravity",
            &carrying.gravity_torque(&q),
            &expected,
            1e-12,
        );
    }
    // No body has moments (1, 1, 3): the triangle inequality fails.
    let impossible = LinkInertia {
        mass_kg: 1.0,
        com_m: Vector3::zeros(),
        inertia_kg_m2: Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 3.0)),
    };
    assert_eq!(
        chain.with_tip_payload(&impossible),
        Err(ChainError::ImpossibleInertia { link: 7 })
    );
    assert_eq!(
        chain.with_tip_payload(&LinkInertia::point(f64::NAN, Vector3::zeros())),
        Err(ChainError::NotFinite { link: 7 })
    );
}

/// The construction's self-check compares the mass matrix with inverse
/// dynamics: the true matrix passes, and one entry off by 1e-6 of the
/// largest diagonal entry is refused, naming its column's joint.
#[test]
fn the_self_check_refuses_a_mass_matrix_that_inverse_dynamics_contradicts() {
    let mut rng = SplitMix64::new(0x5e1f);
    for _ in 0..20 {
        let arm = random_arm(&mut rng);
        assert_eq!(arm.check_dynamics_self_consistent(), Ok(()));
        let (q, _) = random_state::<7>(&mut rng, 0.0);
        let m = arm.mass_matrix(&q);
        let largest = m.diagonal().max();
        assert_eq!(
            arm.check_mass_matrix_against_inverse_dynamics(&q, &m),
            Ok(())
        );
        let j = (rng.uniform(0.0, 7.0) as usize).min(6);
        let mut wrong = m;
        wrong[(j, j)] += 1e-6 * largest;
        assert_eq!(
            arm.check_mass_matrix_against_inverse_dynamics(&q, &wrong),
            Err(ChainError::Inconsistent { link: j })
        );
    }
}
