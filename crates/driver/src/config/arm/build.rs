//! What an [`ArmScenario`] builds for its joint count N: the true, the
//! controller's and the plant's chains, the bound, the start state, the
//! path and task, the controller and the plant.

use super::*;
use resolve::Check;

impl ArmScenario {
    fn check_joints<const N: usize>(&self) -> Result<(), SettingsError> {
        if N == self.joint_count {
            Ok(())
        } else {
            Err(invalid(
                "robot.urdf",
                format!("the arm has {} joints, not {N}", self.joint_count),
            ))
        }
    }

    /// The true arm as a chain of `N` joints.
    pub fn true_chain<const N: usize>(&self) -> Result<SerialChain<N>, SettingsError> {
        self.check_joints::<N>()?;
        self.arm
            .chain::<N>(Vector3::from(self.config.robot.gravity_m_s2))
            .map_err(|e| invalid("robot.urdf", e.to_string()))
    }

    /// The controller's model: the true arm (the URDF's; not the plant's
    /// payload) with `[controller_model]`'s error applied
    /// ([`ArmModelError::apply`]).
    pub fn controller_chain<const N: usize>(&self) -> Result<SerialChain<N>, SettingsError> {
        self.model_error
            .apply(&self.true_chain::<N>()?)
            .map_err(|e| self.model_chain_error("controller_model", e))
    }

    /// The arm the plant simulates: the URDF's, carrying `[plant] payload`.
    pub fn plant_chain<const N: usize>(&self) -> Result<SerialChain<N>, SettingsError> {
        let chain = self.true_chain::<N>()?;
        if !self.plant_effects.has_payload {
            return Ok(chain);
        }
        chain
            .with_tip_payload(&self.plant_effects.payload.inertia())
            .map_err(|e| self.model_chain_error("plant.payload", e))
    }

    /// A chain error of a model built under `field`, its link named.
    fn model_chain_error(&self, field: &str, e: ChainError) -> SettingsError {
        let link = self
            .arm
            .joints
            .get(e.link())
            .map_or(self.arm.tip_link.as_str(), |j| j.link.as_str());
        invalid(field, format!("link {link:?}: {}", e.problem()))
    }

    /// The posture the path is placed from: `[start] q_rad` (the start
    /// posture itself unless `tip_offset_m` moves the tip away from it).
    pub(super) fn placement_posture<const N: usize>(
        &self,
    ) -> Result<JointVector<N>, SettingsError> {
        self.check_joints::<N>()?;
        Ok(JointVector::<N>::from_fn(|i, _| self.config.start.q_rad[i]))
    }

    /// The torque bound of `N` joints.
    pub fn limits<const N: usize>(&self) -> Result<ArmTorqueLimits<N>, SettingsError> {
        self.check_joints::<N>()?;
        ArmTorqueLimits::new(std::array::from_fn(|i| self.torque_max_nm[i]))
            .map_err(|e| invalid(format!("limits.torque_max_nm[{}]", e.joint), e.to_string()))
    }

    /// The state at t = 0.
    pub fn initial_state<const N: usize>(&self) -> Result<ArmState<N>, SettingsError> {
        self.check_joints::<N>()?;
        Ok(ArmState {
            q: JointVector::<N>::from_fn(|i, _| self.start_q[i]),
            qd: JointVector::<N>::from_fn(|i, _| self.start_qd[i]),
        })
    }

    /// The desired motion, placed against the posture `[start] q_rad` of
    /// the true arm (a `tip_offset_m` moves the arm's start, not the path).
    pub fn path<const N: usize>(&self) -> Result<ArmPath<N>, SettingsError> {
        let chain = self.true_chain::<N>()?;
        let placement = self.placement_posture::<N>()?;
        let tip = chain.tip_position(&placement);
        let bad = |e: pointwise_core::path::SpacePathError| invalid("path", e.to_string());
        let joint_path = |waypoints: &[Vec<f64>], durations: &[f64], field: &str| {
            let mut points = vec![placement];
            for (k, w) in waypoints.iter().enumerate() {
                if w.len() != N {
                    return Err(invalid(
                        format!("path.{field}[{k}]"),
                        format!("has {} values; the arm has {N} joints", w.len()),
                    ));
                }
                finite_each(&format!("path.{field}[{k}]"), w)?;
                points.push(JointVector::<N>::from_fn(|i, _| w[i]));
            }
            JointTrajectory::<N, MAX_JOINT_SEGMENTS>::through(&points, durations)
                .map(ArmPath::Joint)
                .map_err(|e| invalid("path", e.to_string()))
        };
        match &self.config.path {
            ArmPathConfig::Circle {
                center_m,
                radius_m,
                speed_m_s,
                laps,
                normal,
                start_direction,
            } => {
                let n = vector("path.normal", normal)?;
                let d = vector("path.start_direction", start_direction)?;
                positive("path.radius_m", *radius_m)?;
                positive("path.speed_m_s", *speed_m_s)?;
                positive("path.laps", *laps)?;
                let center = match center_m {
                    Some(c) => vector("path.center_m", c)?,
                    None => {
                        let unit_n = n
                            .try_normalize(1e-12)
                            .ok_or_else(|| invalid("path.normal", "must not be the zero vector"))?;
                        let u = (d - unit_n * unit_n.dot(&d))
                            .try_normalize(1e-12)
                            .ok_or_else(|| {
                                invalid(
                                    "path.start_direction",
                                    "must not be parallel to path.normal",
                                )
                            })?;
                        tip - u * *radius_m
                    }
                };
                Circle3::new(center, *radius_m, *speed_m_s, *laps, n, d)
                    .map(ArmPath::Circle)
                    .map_err(bad)
            }
            ArmPathConfig::Line {
                start_m,
                end_m,
                duration_s,
            } => {
                let from = match start_m {
                    Some(s) => vector("path.start_m", s)?,
                    None => tip,
                };
                let to = vector("path.end_m", end_m)?;
                positive("path.duration_s", *duration_s)?;
                Line3::new(from, to, *duration_s)
                    .map(ArmPath::Line)
                    .map_err(bad)
            }
            ArmPathConfig::JointQuintic {
                end_rad,
                duration_s,
            } => {
                positive("path.duration_s", *duration_s)?;
                joint_path(std::slice::from_ref(end_rad), &[*duration_s], "end_rad")
            }
            ArmPathConfig::JointTrajectory {
                waypoints_rad,
                durations_s,
            } => {
                if waypoints_rad.len() != durations_s.len()
                    || waypoints_rad.is_empty()
                    || waypoints_rad.len() > MAX_JOINT_SEGMENTS
                {
                    return Err(invalid(
                        "path.waypoints_rad",
                        format!(
                            "{} waypoints and {} durations: give 1 to {MAX_JOINT_SEGMENTS} waypoints, one duration each",
                            waypoints_rad.len(),
                            durations_s.len()
                        ),
                    ));
                }
                for (k, d) in durations_s.iter().enumerate() {
                    positive(&format!("path.durations_s[{k}]"), *d)?;
                }
                joint_path(waypoints_rad, durations_s, "waypoints_rad")
            }
        }
    }

    /// The task, with the pose task's orientation resolved.
    pub fn task<const N: usize>(&self) -> Result<ArmTaskKind, SettingsError> {
        Ok(match self.config.task.kind {
            ArmTaskName::Joint => ArmTaskKind::Joint,
            ArmTaskName::PlanarTip => ArmTaskKind::PlanarTip,
            ArmTaskName::TipPosition => ArmTaskKind::TipPosition,
            ArmTaskName::Pose => ArmTaskKind::Pose {
                orientation: match self.config.task.orientation_rotation_vector_rad {
                    Some(v) => UnitQuaternion::from_scaled_axis(vector(
                        "task.orientation_rotation_vector_rad",
                        &v,
                    )?),
                    None => {
                        tip_orientation(&self.true_chain::<N>()?, &self.placement_posture::<N>()?)
                    }
                },
            },
        })
    }

    /// The null-space posture term, if the scenario has one.
    pub fn posture<const N: usize>(&self) -> Result<Option<NullSpacePosture<N>>, SettingsError> {
        let Some(p) = &self.config.posture else {
            return Ok(None);
        };
        let posture = match &p.posture_rad {
            Some(v) if v.len() != N => {
                return Err(invalid(
                    "posture.posture_rad",
                    format!("has {} values; the arm has {N} joints", v.len()),
                ))
            }
            Some(v) => JointVector::<N>::from_fn(|i, _| v[i]),
            None => self.initial_state::<N>()?.q,
        };
        let posture = NullSpacePosture {
            posture,
            stiffness_1_s2: p.stiffness_1_s2,
            damping_1_s: p.damping_1_s,
        };
        posture.validate().map_err(|e| e.within("posture"))?;
        Ok(Some(posture))
    }

    /// A fresh controller for `N` joints (identifying its payload when
    /// `[identification]` asks for it).
    pub fn make_controller<const N: usize>(&self) -> Result<ArmController<N>, SettingsError>
    where
        Joints<N>: SupportedJoints<N>,
    {
        Ok(ArmController::new(
            self.controller_chain::<N>()?,
            self.path::<N>()?,
            self.task::<N>()?,
            &self.law,
            self.posture::<N>()?,
            self.limits::<N>()?,
            self.config.tracking,
        )?
        .with_identification(self.identification::<N>()?)
        .with_run_end(self.time_of_step(self.steps)))
    }

    /// When `[identification]` asks for it, a fresh estimate of the tip
    /// payload: on the controller's links (`[controller_model]`'s scales),
    /// starting at `[controller_model] payload` (none when absent).
    pub fn identification<const N: usize>(&self) -> Result<Option<RlsPayload<N>>, SettingsError> {
        if self.config.identification.method == crate::config::IdentificationMethod::Off {
            return Ok(None);
        }
        let base = self
            .model_error
            .apply_to_links(&self.true_chain::<N>()?)
            .map_err(|e| self.model_chain_error("controller_model", e))?;
        let prior = if self.model_error.has_payload {
            self.model_error.payload.inertia()
        } else {
            LinkInertia::ZERO
        };
        self.config
            .identification
            .build(&base, &prior, &self.limits::<N>()?, self.control_period_s)
            .map_err(|e| self.model_chain_error("controller_model.payload", e))
    }

    /// A fresh plant for `N` joints at the initial state.
    pub fn make_plant<const N: usize>(&self) -> Result<ArmPlant<N>, SettingsError> {
        self.check_joints::<N>()?;
        let e = &self.plant_effects;
        let each = |v: &[f64]| -> [f64; N] { std::array::from_fn(|i| v[i]) };
        let options = ArmPlantOptions {
            step_s: self.control_period_s / self.substeps as f64,
            substeps: self.substeps,
            effects: ArmPlantEffects {
                viscous_friction_nm_s_rad: each(&e.viscous_friction_nm_s_rad),
                coulomb_friction_nm: each(&e.coulomb_friction_nm),
                encoder_resolution_rad: each(&e.encoder_resolution_rad),
                position_noise_rad: each(&e.position_noise_rad),
                velocity_noise_rad_s: each(&e.velocity_noise_rad_s),
                noise_seed: e.noise_seed,
            },
        };
        options.validate().map_err(|e| e.within("plant"))?;
        Ok(ArmPlant::new(
            self.plant_chain::<N>()?,
            options,
            self.initial_state::<N>()?,
        )
        .with_end_stops(self.end_stops_rad::<N>()))
    }

    /// The arm's end stops per joint (rad, m): the URDF's position limits,
    /// none (infinite) for a joint without them. The simulated plant stops
    /// its joints there; the safety layer's position limits may be tighter.
    pub fn end_stops_rad<const N: usize>(&self) -> [[f64; 2]; N] {
        std::array::from_fn(|i| {
            self.arm.joints[i]
                .limits
                .position
                .map_or([f64::NEG_INFINITY, f64::INFINITY], |(lo, hi)| [lo, hi])
        })
    }

    /// The same scenario with another law kind and model mass scale (for a
    /// comparison), checked again.
    pub fn with_law_and_mass_scale(
        &self,
        kind: ArmLawKind,
        mass_scale: f64,
    ) -> Result<Self, SettingsError> {
        let mut config = self.config.clone();
        config.law.kind = kind;
        config.controller_model.mass_scale = mass_scale;
        let mut copy = self.clone();
        copy.config = config;
        copy.law.kind = kind;
        check_scale("controller_model.mass_scale", mass_scale)?;
        copy.model_error.mass_scale = mass_scale;
        dispatch(&copy, Check)??;
        Ok(copy)
    }
}
