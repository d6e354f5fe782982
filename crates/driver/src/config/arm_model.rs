//! Model error of an arm scenario: what the controller's model gets wrong
//! about the true arm, and what the true arm carries that the controller
//! does not know.
//!
//! * `[controller_model]`: `mass_scale` (one factor on every link's mass and
//!   inertia, as before), `link_mass_scale` and `link_inertia_scale` (one
//!   factor for all moving links or one per link, base to tip: the link's
//!   mass alone, its rotational inertia about its centre of mass alone) and
//!   `payload` (a body the controller believes the tip carries);
//! * `[plant] payload`: a body the true arm carries at its tip, unknown to
//!   the controller unless `[controller_model] payload` says so.
//!
//! A payload is a rigid body in the tip frame: mass (kg), centre of mass
//! (m, tip-frame coordinates) and rotational inertia about that centre
//! (kg·m², tip-frame axes; 3 numbers for a diagonal, or the URDF's 6
//! `ixx ixy ixz iyy iyz izz`; default: a point mass). It is merged into the
//! last moving link at the tip frame's pose
//! ([`SerialChain::with_tip_payload`]). Every number is checked, a refusal
//! naming its field; a payload's inertia must be one a body can have, the
//! URDF reader's rule ([`LinkInertia::is_body`]).

use super::arm::PerAxis;
use super::scenario::MASS_SCALE_RANGE;
use nalgebra::{Matrix3, Vector3};
use pointwise_core::model::chain::{ChainError, SerialChain};
use pointwise_core::model::LinkInertia;
use pointwise_core::settings::SettingsError;
use serde::{Deserialize, Serialize};

/// The `[controller_model]` table of an arm scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmModelConfig {
    /// Factor on every link mass and inertia of the URDF arm in the
    /// controller's model (dimensionless; 1 = exact).
    pub mass_scale: f64,
    /// Factor on each moving link's mass alone (its centre of mass and its
    /// inertia about it stay), one for all or one per link base to tip, on
    /// top of `mass_scale`.
    pub link_mass_scale: PerAxis,
    /// Factor on each moving link's rotational inertia about its centre of
    /// mass alone, one for all or one per link base to tip, on top of
    /// `mass_scale`.
    pub link_inertia_scale: PerAxis,
    /// A body the controller's model carries at the tip frame (not scaled
    /// by the factors above); default none.
    pub payload: Option<PayloadConfig>,
}

impl Default for ArmModelConfig {
    fn default() -> Self {
        Self {
            mass_scale: 1.0,
            link_mass_scale: PerAxis::Same(1.0),
            link_inertia_scale: PerAxis::Same(1.0),
            payload: None,
        }
    }
}

/// A rigid body at the tip frame, as a scenario file gives it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PayloadConfig {
    /// Mass (kg, >= 0).
    pub mass_kg: f64,
    /// Centre of mass in the tip frame (m); default its origin.
    #[serde(default)]
    pub com_m: [f64; 3],
    /// Rotational inertia about the centre of mass in tip-frame axes
    /// (kg·m²): `[ixx, iyy, izz]` (a diagonal) or `[ixx, ixy, ixz, iyy,
    /// iyz, izz]` (the URDF's order); default none (a point mass).
    #[serde(default)]
    pub inertia_kg_m2: Option<Vec<f64>>,
}

/// A payload resolved: the body, its inertia as a full matrix.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct TipPayload {
    /// Mass (kg).
    pub mass_kg: f64,
    /// Centre of mass in the tip frame (m).
    pub com_m: [f64; 3],
    /// Rotational inertia about the centre of mass, tip-frame axes (kg·m²).
    pub inertia_kg_m2: [[f64; 3]; 3],
}

impl TipPayload {
    /// The body as the chain takes it.
    pub fn inertia(&self) -> LinkInertia {
        LinkInertia {
            mass_kg: self.mass_kg,
            com_m: Vector3::from(self.com_m),
            inertia_kg_m2: Matrix3::from_fn(|r, c| self.inertia_kg_m2[r][c]),
        }
    }
}

impl From<&LinkInertia> for TipPayload {
    /// The body's numbers (an identified payload, for a summary).
    fn from(body: &LinkInertia) -> Self {
        let i = &body.inertia_kg_m2;
        Self {
            mass_kg: body.mass_kg,
            com_m: body.com_m.into(),
            inertia_kg_m2: std::array::from_fn(|r| std::array::from_fn(|c| i[(r, c)])),
        }
    }
}

impl PayloadConfig {
    /// Checks every number (errors name `field`'s keys) and resolves the body.
    pub fn resolve(&self, field: &str) -> Result<TipPayload, SettingsError> {
        let key = |k: &str| format!("{field}.{k}");
        if !(self.mass_kg.is_finite() && self.mass_kg >= 0.0) {
            return Err(SettingsError::new(
                key("mass_kg"),
                format!("{:?} kg must be a finite number >= 0", self.mass_kg),
            ));
        }
        for (i, c) in self.com_m.iter().enumerate() {
            if !c.is_finite() {
                return Err(SettingsError::new(
                    format!("{}[{i}]", key("com_m")),
                    format!("{c:?} m must be a finite number"),
                ));
            }
        }
        let m = match self.inertia_kg_m2.as_deref() {
            None => [0.0; 6],
            Some(&[xx, yy, zz]) => [xx, 0.0, 0.0, yy, 0.0, zz],
            Some(&[xx, xy, xz, yy, yz, zz]) => [xx, xy, xz, yy, yz, zz],
            Some(other) => {
                return Err(SettingsError::new(
                    key("inertia_kg_m2"),
                    format!(
                        "has {} values; give 3 (ixx, iyy, izz: a diagonal) or 6 (ixx, ixy, ixz, iyy, iyz, izz)",
                        other.len()
                    ),
                ))
            }
        };
        if let Some(v) = m.iter().find(|v| !v.is_finite()) {
            return Err(SettingsError::new(
                key("inertia_kg_m2"),
                format!("{v:?} kg·m² must be a finite number"),
            ));
        }
        let [xx, xy, xz, yy, yz, zz] = m;
        let payload = TipPayload {
            mass_kg: self.mass_kg,
            com_m: self.com_m,
            inertia_kg_m2: [[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]],
        };
        if !payload.inertia().is_body() {
            return Err(SettingsError::new(
                key("inertia_kg_m2"),
                ChainError::ImpossibleInertia { link: 0 }.problem(),
            ));
        }
        Ok(payload)
    }
}

/// The controller's model error resolved for the arm's links.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ArmModelError {
    /// Factor on every link's mass and inertia.
    pub mass_scale: f64,
    /// Factor on each link's mass alone, base to tip.
    pub link_mass_scale: Vec<f64>,
    /// Factor on each link's rotational inertia alone, base to tip.
    pub link_inertia_scale: Vec<f64>,
    /// The body the controller's model carries at the tip (zero mass: none).
    pub payload: TipPayload,
    /// Whether a payload was given (a zero one is not merged: the chain
    /// stays bit for bit the URDF's).
    #[serde(skip)]
    pub has_payload: bool,
}

impl ArmModelConfig {
    /// Checks every value for an arm of `links` moving links (errors name
    /// their field under `controller_model`) and resolves them.
    pub fn resolve(&self, links: usize) -> Result<ArmModelError, SettingsError> {
        let within = |e: SettingsError| e.within("controller_model");
        check_scale("mass_scale", self.mass_scale).map_err(within)?;
        let per_link = |name: &str, v: &PerAxis| -> Result<Vec<f64>, SettingsError> {
            let values = v.resolve(name, links)?;
            for (i, s) in values.iter().enumerate() {
                check_scale(&format!("{name}[{i}]"), *s)?;
            }
            Ok(values)
        };
        let link_mass_scale = per_link("link_mass_scale", &self.link_mass_scale).map_err(within)?;
        let link_inertia_scale =
            per_link("link_inertia_scale", &self.link_inertia_scale).map_err(within)?;
        let payload = resolve_payload(self.payload.as_ref(), "controller_model.payload")?;
        Ok(ArmModelError {
            mass_scale: self.mass_scale,
            link_mass_scale,
            link_inertia_scale,
            payload: payload.unwrap_or_default(),
            has_payload: payload.is_some(),
        })
    }
}

impl ArmModelError {
    /// `true_arm` as the controller's model sees it: every link scaled by
    /// `mass_scale`, each by its own factors, then the payload merged in.
    pub fn apply<const N: usize>(
        &self,
        true_arm: &SerialChain<N>,
    ) -> Result<SerialChain<N>, ChainError> {
        let scaled = self.apply_to_links(true_arm)?;
        if self.has_payload {
            scaled.with_tip_payload(&self.payload.inertia())
        } else {
            Ok(scaled)
        }
    }

    /// `true_arm`'s links as the controller's model sees them (the scales
    /// of [`apply`](Self::apply)), without the payload: what an online
    /// identification of the payload starts from.
    pub fn apply_to_links<const N: usize>(
        &self,
        true_arm: &SerialChain<N>,
    ) -> Result<SerialChain<N>, ChainError> {
        let each = |v: &[f64]| -> [f64; N] { std::array::from_fn(|i| v[i]) };
        true_arm
            .with_masses_scaled(self.mass_scale)
            .with_links_scaled(
                &each(&self.link_mass_scale),
                &each(&self.link_inertia_scale),
            )
    }
}

/// A payload given under `field`, checked, or `None`.
pub(crate) fn resolve_payload(
    payload: Option<&PayloadConfig>,
    field: &str,
) -> Result<Option<TipPayload>, SettingsError> {
    payload.map(|p| p.resolve(field)).transpose()
}

/// A model factor: finite and inside [`MASS_SCALE_RANGE`].
pub(crate) fn check_scale(field: &str, scale: f64) -> Result<(), SettingsError> {
    let (lo, hi) = MASS_SCALE_RANGE;
    if scale.is_finite() && scale >= lo && scale <= hi {
        Ok(())
    } else {
        Err(SettingsError::new(
            field,
            format!("{scale:?} must be a finite number in [{lo:?}, {hi:?}]"),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn payload(mass_kg: f64, inertia: Option<Vec<f64>>) -> PayloadConfig {
        PayloadConfig {
            mass_kg,
            com_m: [0.0, 0.0, 0.05],
            inertia_kg_m2: inertia,
        }
    }

    #[test]
    fn a_payload_reads_as_a_point_a_diagonal_or_the_urdfs_six_numbers() {
        let point = payload(2.0, None).resolve("plant.payload").unwrap();
        assert_eq!(point.inertia_kg_m2, [[0.0; 3]; 3]);
        assert_eq!(point.com_m, [0.0, 0.0, 0.05]);
        let diagonal = payload(2.0, Some(vec![0.01, 0.02, 0.025]))
            .resolve("plant.payload")
            .unwrap();
        assert_eq!(diagonal.inertia_kg_m2[1], [0.0, 0.02, 0.0]);
        let full = payload(2.0, Some(vec![0.01, 0.001, 0.0, 0.02, 0.0, 0.025]))
            .resolve("plant.payload")
            .unwrap();
        assert_eq!(full.inertia_kg_m2[0], [0.01, 0.001, 0.0]);
        assert_eq!(full.inertia_kg_m2[1], [0.001, 0.02, 0.0]);
    }

    #[test]
    fn a_bad_payload_is_refused_with_its_field_named() {
        let field = |p: PayloadConfig| p.resolve("plant.payload").unwrap_err().field;
        assert_eq!(field(payload(-1.0, None)), "plant.payload.mass_kg");
        assert_eq!(field(payload(f64::NAN, None)), "plant.payload.mass_kg");
        // Moments (1, 1, 3) break the triangle inequality; a negative one
        // is not positive semi-definite; 4 numbers are neither form.
        for inertia in [
            vec![1.0, 1.0, 3.0],
            vec![-0.1, 0.2, 0.2],
            vec![0.1, 0.5, 0.0, 0.1, 0.0, 0.1],
            vec![0.1, 0.1, 0.1, 0.1],
            vec![0.1, f64::INFINITY, 0.1],
        ] {
            assert_eq!(
                field(payload(2.0, Some(inertia.clone()))),
                "plant.payload.inertia_kg_m2",
                "{inertia:?}"
            );
        }
        // No inertia without mass.
        assert_eq!(
            field(payload(0.0, Some(vec![0.1, 0.1, 0.1]))),
            "plant.payload.inertia_kg_m2"
        );
        let mut off = payload(1.0, None);
        off.com_m[1] = f64::NAN;
        assert_eq!(field(off), "plant.payload.com_m[1]");
        let error = payload(2.0, Some(vec![1.0, 1.0, 3.0]))
            .resolve("plant.payload")
            .unwrap_err();
        assert!(error.to_string().contains("triangle inequality"), "{error}");
    }

    #[test]
    fn per_link_scales_are_checked_per_link() {
        let model = ArmModelConfig {
            link_mass_scale: PerAxis::Each(vec![1.0, 0.0, 1.0]),
            ..ArmModelConfig::default()
        };
        assert_eq!(
            model.resolve(3).unwrap_err().field,
            "controller_model.link_mass_scale[1]"
        );
        assert_eq!(
            model.resolve(7).unwrap_err().field,
            "controller_model.link_mass_scale"
        );
        let model = ArmModelConfig {
            link_inertia_scale: PerAxis::Same(f64::NAN),
            ..ArmModelConfig::default()
        };
        assert_eq!(
            model.resolve(3).unwrap_err().field,
            "controller_model.link_inertia_scale[0]"
        );
        let resolved = ArmModelConfig::default().resolve(3).unwrap();
        assert_eq!(resolved.link_mass_scale, [1.0; 3]);
        assert!(!resolved.has_payload);
    }
}
