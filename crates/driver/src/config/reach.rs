//! Reach before running: an arm scenario whose path the arm certainly cannot
//! follow is refused before anything starts, naming the first point it
//! cannot reach (its time along the path and its coordinates).
//!
//! The path is sampled at every control step t_k = k T, k = 0..=steps (the
//! instants the controller asks it for), and each sample is checked against
//! a bound that only ever says "unreachable" when it is, so that no scenario
//! a run could follow is refused:
//!
//! * a tip path of the `tip-position` and `pose` tasks: the tip is never
//!   farther from the first moving joint's axis point (its origin, which no
//!   joint moves) than the sum of the distances along the chain from there
//!   to the tip, plus every prismatic joint's travel (no bound when one has
//!   no limits);
//! * a tip path of the `planar-tip` task: the same bound on the x-y distance;
//!   and when every joint is revolute about an axis parallel to the base's z
//!   (a planar arm, such as the SCARA), the exact annulus
//!   `max(0, 2 max lᵢ − Σ lᵢ) ≤ r ≤ Σ lᵢ` of its link lengths lᵢ in the plane
//!   (`|l1 − l2| ≤ r ≤ l1 + l2` for two links);
//! * a joint path (`joint-quintic`, `joint-trajectory`): every joint inside
//!   its URDF position limits and its `[safety]` position limits.
//!
//! Joint limits along a tip path are not checked: which posture the law
//! takes on the way is not known before the run.

use super::arm::{ArmScenario, ArmTaskName};
use crate::urdf::Arm;
use nalgebra::{Matrix3, Vector2, Vector3};
use pointwise_core::control::ArmPath;
use pointwise_core::model::JointKind;
use pointwise_core::path::JointPath;
use pointwise_core::settings::SettingsError;

/// Relative slack of the bounds: a point on the boundary (the stretched arm)
/// is not refused for rounding.
const SLACK: f64 = 1e-9;

/// Where the arm's tip can certainly not be.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ReachBound {
    /// The first moving joint's axis point, in the base frame (m).
    pub centre_m: Vector3<f64>,
    /// Largest distance of the tip from `centre_m` (m); `None` when a
    /// prismatic joint has no position limits.
    pub outer_m: Option<f64>,
    /// For a planar arm (every joint revolute about an axis parallel to the
    /// base's z): the smallest and largest x-y distance of the tip from the
    /// first axis (m).
    pub planar_m: Option<(f64, f64)>,
}

impl ReachBound {
    /// The bound of `arm` (its URDF limits give the prismatic joints' travel).
    pub(crate) fn of(arm: &Arm) -> Option<Self> {
        let first = arm.joints.first()?;
        let centre_m = first.joint.origin.translation.vector;
        let mut outer = Some(arm.tip.translation.vector.norm());
        for (i, j) in arm.joints.iter().enumerate() {
            let offset = if i == 0 {
                0.0
            } else {
                j.joint.origin.translation.vector.norm()
            };
            let travel = match j.joint.kind {
                JointKind::Revolute => Some(0.0),
                JointKind::Prismatic => j.limits.position.map(|(lo, hi)| lo.abs().max(hi.abs())),
            };
            outer = match (outer, travel) {
                (Some(sum), Some(t)) => Some(sum + offset + t),
                _ => None,
            };
        }
        Some(Self {
            centre_m,
            outer_m: outer,
            planar_m: planar_annulus(arm),
        })
    }
}

/// The annulus of a planar arm: every joint revolute about an axis parallel
/// to the base's z. Its links then only turn in the x-y plane, each vector
/// from one axis to the next (and from the last to the tip) keeping its x-y
/// length lᵢ, so the tip's x-y distance from the first axis spans exactly
/// `[max(0, 2 max lᵢ − Σ lᵢ), Σ lᵢ]` (joint limits can only shrink it).
fn planar_annulus(arm: &Arm) -> Option<(f64, f64)> {
    // Link frames' rotations in the base frame at q = 0.
    let mut rotation = Matrix3::identity();
    let mut lengths = Vec::with_capacity(arm.joints.len());
    for (i, j) in arm.joints.iter().enumerate() {
        if j.joint.kind != JointKind::Revolute {
            return None;
        }
        if i > 0 {
            let v = rotation * j.joint.origin.translation.vector;
            lengths.push(Vector2::new(v.x, v.y).norm());
        }
        rotation *= j.joint.origin.rotation.to_rotation_matrix().matrix();
        let axis = rotation * j.joint.axis.into_inner();
        if axis.cross(&Vector3::z()).norm() > 1e-9 {
            return None;
        }
    }
    let v = rotation * arm.tip.translation.vector;
    lengths.push(Vector2::new(v.x, v.y).norm());
    let sum: f64 = lengths.iter().sum();
    let longest = lengths.iter().copied().fold(0.0, f64::max);
    Some(((2.0 * longest - sum).max(0.0), sum))
}

/// The point `p` (m) with its coordinates, for an error.
fn point(p: &[f64]) -> String {
    let coords: Vec<String> = p.iter().map(|x| format!("{x:.4}")).collect();
    format!("({}) m", coords.join(", "))
}

/// Refuses the scenario's path of an `N`-joint arm when it certainly leaves
/// the arm's reach or its joint limits, at the first control step that does.
pub(crate) fn check_reach<const N: usize>(
    scenario: &ArmScenario,
    path: &ArmPath<N>,
) -> Result<(), SettingsError> {
    let refuse = |message: String| Err(SettingsError::new("path", message));
    let period_s = scenario.control_period_s;
    let times = (0..=scenario.steps).map(|k| k as f64 * period_s);
    let arm = &scenario.arm;
    if let ArmPath::Joint(trajectory) = path {
        let limits = &scenario.safety.joint_position_limits_rad;
        for t in times {
            let q = trajectory.sample(t).position;
            for (i, j) in arm.joints.iter().enumerate() {
                let unit = match j.joint.kind {
                    JointKind::Revolute => "rad",
                    JointKind::Prismatic => "m",
                };
                let (within, which, lo, hi) = match j.limits.position {
                    Some((lo, hi)) if !(lo..=hi).contains(&q[i]) => {
                        (false, "its URDF limits", lo, hi)
                    }
                    _ => {
                        let [lo, hi] = limits[i];
                        let within = (lo..=hi).contains(&q[i]);
                        (within, "safety.joint_position_limits_rad", lo, hi)
                    }
                };
                if !within {
                    return refuse(format!(
                        "at t = {t:.3} s joint {} ({}) would be at {:.4} {unit}, outside {which} [{lo:.4}, {hi:.4}] {unit}",
                        i + 1,
                        j.name,
                        q[i]
                    ));
                }
            }
        }
        return Ok(());
    }
    let Some(bound) = ReachBound::of(arm) else {
        return Ok(());
    };
    let first = &arm.joints[0].name;
    let planar = scenario.config.task.kind == ArmTaskName::PlanarTip;
    for t in times {
        let Some(sample) = path.point(t) else {
            return Ok(());
        };
        let x = sample.position;
        if planar {
            let r = (x - bound.centre_m).xy().norm();
            let axis = point(bound.centre_m.xy().as_slice());
            let here = point(x.xy().as_slice());
            if let Some((inner, outer)) = bound.planar_m {
                if r > outer * (1.0 + SLACK) || r < inner * (1.0 - SLACK) {
                    return refuse(format!(
                        "at t = {t:.3} s the point {here} is {r:.4} m from joint {first}'s axis at {axis}, outside the arm's reach [{inner:.4}, {outer:.4}] m"
                    ));
                }
            } else if let Some(outer) = bound.outer_m {
                if r > outer * (1.0 + SLACK) {
                    return refuse(format!(
                        "at t = {t:.3} s the point {here} is {r:.4} m (in x-y) from joint {first}'s origin at {axis}, beyond the arm's reach of {outer:.4} m"
                    ));
                }
            }
        } else if let Some(outer) = bound.outer_m {
            let r = (x - bound.centre_m).norm();
            if r > outer * (1.0 + SLACK) {
                return refuse(format!(
                    "at t = {t:.3} s the point {} is {r:.4} m from joint {first}'s origin at {}, beyond the arm's reach of {outer:.4} m",
                    point(x.as_slice()),
                    point(bound.centre_m.as_slice())
                ));
            }
        }
    }
    Ok(())
}

// The project's arms come from their URDF files: only with the reader.
#[cfg(all(test, feature = "urdf"))]
mod tests {
    use super::*;
    use crate::config::ArmConfig;
    use std::path::Path;

    fn config_dir() -> &'static Path {
        Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../config"))
    }

    /// config/panda.toml with `[path]` replaced by `path` (a whole table;
    /// the task `joint` for a joint path).
    fn panda(path: &str) -> Result<ArmScenario, String> {
        panda_with_safety(path, "")
    }

    /// [`panda`] with the `[safety]` keys `safety` added.
    fn panda_with_safety(path: &str, safety: &str) -> Result<ArmScenario, String> {
        let file = std::fs::read_to_string(config_dir().join("panda.toml")).unwrap();
        let (start, end) = (file.find("[path]").unwrap(), file.find("[law]").unwrap());
        let mut text = format!("{}{path}\n{}", &file[..start], &file[end..]);
        if path.contains("joint-") {
            text = text.replace("kind = \"tip-position\"", "kind = \"joint\"");
        }
        let text = text.replacen("\n[safety]", &format!("\n[safety]\n{safety}\n#"), 1);
        ArmScenario::new(ArmConfig::parse(&text)?, config_dir()).map_err(|e| e.to_string())
    }

    /// The SCARA of config/scara.urdf on the planar task, tracing `path`.
    fn scara(path: &str) -> Result<ArmScenario, String> {
        let text = format!(
            "[robot]\nname = \"scara-arm\"\nurdf = \"scara.urdf\"\ntip = \"tip\"\n\
             gravity_m_s2 = [0.0, 0.0, 0.0]\n[limits]\ntorque_max_nm = [4.0, 2.0]\n\
             [task]\nkind = \"planar-tip\"\n{path}\n[start]\nq_rad = [-0.38266, 1.58205]\n"
        );
        ArmScenario::new(ArmConfig::parse(&text)?, config_dir()).map_err(|e| e.to_string())
    }

    #[test]
    fn the_bounds_of_the_project_s_arms() {
        let scara = scara(
            "[path]\nkind = \"circle\"\ncenter_m = [0.45, 0.13, 0.0]\nradius_m = 0.03\n\
             speed_m_s = 0.1902\nlaps = 2.0\nnormal = [0.0, 0.0, 1.0]\nstart_direction = [1.0, 0.0, 0.0]",
        )
        .unwrap();
        let bound = ReachBound::of(&scara.arm).unwrap();
        let (inner, outer) = bound.planar_m.unwrap();
        assert!((inner - 0.1).abs() < 1e-12 && (outer - 0.7).abs() < 1e-12);
        let panda = panda_default();
        let bound = ReachBound::of(&panda.arm).unwrap();
        assert_eq!(bound.centre_m, Vector3::new(0.0, 0.0, 0.333));
        // 0.316 + 0.0825 + |(-0.0825, 0.384)| + 0.088 + 0.107 + 0.1034 m.
        let outer = bound.outer_m.unwrap();
        let expected = 0.316 + 0.0825 + 0.0825f64.hypot(0.384) + 0.088 + 0.107 + 0.1034;
        assert!((outer - expected).abs() < 1e-12, "{outer}");
        assert_eq!(bound.planar_m, None);
    }

    fn panda_default() -> ArmScenario {
        ArmScenario::load(&config_dir().join("panda.toml")).unwrap()
    }

    #[test]
    fn a_tip_circle_beyond_the_panda_s_reach_is_refused_at_its_first_such_step() {
        let error = panda(
            "[path]\nkind = \"circle\"\nradius_m = 0.8\nspeed_m_s = 0.5\nlaps = 1.0\n\
             normal = [0.8660254037844387, 0.0, 0.5]\nstart_direction = [0.0, 1.0, 0.0]",
        )
        .unwrap_err();
        assert!(
            error.starts_with("path: at t = ")
                && error.contains("beyond the arm's reach of 1.0897 m"),
            "{error}"
        );
        // The time named is the first control step beyond: the one before is not.
        let t: f64 = error["path: at t = ".len()..]
            .split(' ')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        assert!(t > 0.5 && t < 5.0, "{t}");
        // A line out of reach, from the start tip.
        let error = panda("[path]\nkind = \"line\"\nend_m = [1.5, 0.0, 0.5]\nduration_s = 2.0")
            .unwrap_err();
        assert!(error.contains("beyond the arm's reach"), "{error}");
        assert!(
            panda("[path]\nkind = \"line\"\nend_m = [0.5, 0.1, 0.5]\nduration_s = 2.0").is_ok()
        );
    }

    #[test]
    fn a_joint_path_beyond_a_limit_is_refused_naming_the_joint() {
        let error = panda(
            "[path]\nkind = \"joint-quintic\"\nend_rad = [0.0, -0.785, 0.0, 0.5, 0.0, 1.571, 0.785]\nduration_s = 2.0",
        )
        .unwrap_err();
        assert!(
            error.starts_with("path: at t = ")
                && error.contains("joint 4 (panda_joint4) would be at -0.06")
                && error.contains("outside its URDF limits [-3.0718, -0.0698] rad"),
            "{error}"
        );
        let error = panda_with_safety(
            "[path]\nkind = \"joint-trajectory\"\n\
             waypoints_rad = [[0.5, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785], [0.5, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]]\n\
             durations_s = [1.0, 1.0]",
            "joint_position_limits_rad = [[-0.4, 0.4], [-1.7628, 1.7628], [-2.8973, 2.8973], \
             [-3.0718, -0.0698], [-2.8973, 2.8973], [-0.0175, 3.7525], [-2.8973, 2.8973]]",
        );
        let error = error.unwrap_err();
        assert!(
            error.contains("joint 1 (panda_joint1) would be at 0.40")
                && error.contains("safety.joint_position_limits_rad"),
            "{error}"
        );
    }

    #[test]
    fn a_planar_circle_through_the_scara_s_hole_or_beyond_its_reach_is_refused() {
        let circle = |centre: &str, radius: f64| {
            scara(&format!(
                "[path]\nkind = \"circle\"\ncenter_m = [{centre}, 0.0]\nradius_m = {radius}\n\
                 speed_m_s = 0.1902\nlaps = 1.0\nnormal = [0.0, 0.0, 1.0]\nstart_direction = [1.0, 0.0, 0.0]"
            ))
        };
        assert!(circle("0.45, 0.13", 0.03).is_ok());
        // Starts at 0.3 m from the shoulder, passes within 0.05 m of it.
        let error = circle("0.175, 0.0", 0.125).unwrap_err();
        assert!(
            error.contains("from joint shoulder's axis at (0.0000, 0.0000) m, outside the arm's reach [0.1000, 0.7000] m"),
            "{error}"
        );
        let error = circle("0.55, 0.0", 0.2).unwrap_err();
        assert!(
            error.contains("outside the arm's reach [0.1000, 0.7000] m"),
            "{error}"
        );
    }
}
