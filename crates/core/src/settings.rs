//! What every settings type of the core shares: one error that names the
//! offending field, and range checks written positively so that NaN fails them.
//!
//! Each settings struct (`HildrethSettings`, `LawSettings`, `PlantEffects`,
//! `SafetyConfig`, …) derives `Deserialize` with its defaults and checks itself
//! in a `validate()`; a caller that embeds one names it with
//! [`SettingsError::within`], so the error reads as the TOML key path.

use std::fmt;

/// An out-of-range settings value: which field and why, on one line.
#[derive(Debug, Clone, PartialEq)]
pub struct SettingsError {
    /// Dotted field name, e.g. `timing.plant_step_s` or `law.qp.tolerance`.
    pub field: String,
    /// What is wrong with it.
    pub message: String,
}

impl SettingsError {
    /// An error of `field`.
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            message: message.into(),
        }
    }

    /// The same error, with its field inside the table `prefix`
    /// (`tolerance` within `law.qp` reads `law.qp.tolerance`).
    pub fn within(mut self, prefix: &str) -> Self {
        self.field = if self.field.is_empty() {
            prefix.to_string()
        } else {
            format!("{prefix}.{}", self.field)
        };
        self
    }
}

impl fmt::Display for SettingsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.field, self.message)
    }
}

impl std::error::Error for SettingsError {}

/// `v` if it is a finite number > 0.
pub fn positive(field: &str, v: f64) -> Result<f64, SettingsError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(SettingsError::new(
            field,
            format!("{v:?} must be a finite number > 0"),
        ))
    }
}

/// `v` if it is a finite number >= 0.
pub fn non_negative(field: &str, v: f64) -> Result<f64, SettingsError> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(SettingsError::new(
            field,
            format!("{v:?} must be a finite number >= 0"),
        ))
    }
}

/// Every element finite and > 0; the error names the element (`field[i]`).
pub fn positive_each(field: &str, v: &[f64]) -> Result<(), SettingsError> {
    for (i, x) in v.iter().enumerate() {
        positive(&format!("{field}[{i}]"), *x)?;
    }
    Ok(())
}

/// Every element finite and >= 0; the error names the element (`field[i]`).
pub fn non_negative_each(field: &str, v: &[f64]) -> Result<(), SettingsError> {
    for (i, x) in v.iter().enumerate() {
        non_negative(&format!("{field}[{i}]"), *x)?;
    }
    Ok(())
}

/// A count that must be at least 1.
pub fn at_least_one(field: &str, v: u32) -> Result<u32, SettingsError> {
    if v >= 1 {
        Ok(v)
    } else {
        Err(SettingsError::new(field, format!("{v} must be at least 1")))
    }
}

/// Serde readers for fixed-size arrays that insist on the exact length: a
/// settings list with an element too many or too few is an error naming the
/// expected length, never silently cut (serde's own arrays let some formats,
/// TOML among them, drop extra elements). Use with
/// `#[serde(deserialize_with = "...")]`.
pub mod exact {
    use serde::de::{Deserialize, Deserializer, Error};

    fn sized<E: Error, T, const N: usize>(v: Vec<T>) -> Result<[T; N], E> {
        let len = v.len();
        v.try_into()
            .map_err(|_| E::invalid_length(len, &format!("a list of exactly {N} numbers").as_str()))
    }

    /// `[T; N]` from a list of exactly N values.
    pub fn array<'de, D, T, const N: usize>(d: D) -> Result<[T; N], D::Error>
    where
        D: Deserializer<'de>,
        T: Deserialize<'de>,
    {
        sized(Vec::<T>::deserialize(d)?)
    }

    /// `Option<[T; N]>`: absent, or a list of exactly N values.
    pub fn option_array<'de, D, T, const N: usize>(d: D) -> Result<Option<[T; N]>, D::Error>
    where
        D: Deserializer<'de>,
        T: Deserialize<'de>,
    {
        Option::<Vec<T>>::deserialize(d)?.map(sized).transpose()
    }

    /// `[[T; M]; N]` from a list of exactly N lists of exactly M values.
    pub fn array_of_arrays<'de, D, T, const N: usize, const M: usize>(
        d: D,
    ) -> Result<[[T; M]; N], D::Error>
    where
        D: Deserializer<'de>,
        T: Deserialize<'de>,
    {
        let rows = Vec::<Vec<T>>::deserialize(d)?
            .into_iter()
            .map(sized::<D::Error, T, M>)
            .collect::<Result<Vec<_>, _>>()?;
        sized(rows)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nan_and_infinity_fail_every_range_check() {
        for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert!(positive("x", v).is_err());
            assert!(non_negative("x", v).is_err());
        }
        assert_eq!(positive("x", 0.0).unwrap_err().field, "x");
        assert_eq!(non_negative("x", 0.0), Ok(0.0));
        assert_eq!(non_negative("x", -1e-300).unwrap_err().field, "x");
    }

    #[test]
    fn element_errors_name_the_element_and_nest_under_their_table() {
        let e = positive_each("kv", &[1.0, f64::NAN]).unwrap_err();
        assert_eq!(e.field, "kv[1]");
        assert_eq!(
            e.within("law").to_string(),
            "law.kv[1]: NaN must be a finite number > 0"
        );
        assert_eq!(
            at_least_one("n", 0).unwrap_err().within("a.b").field,
            "a.b.n"
        );
    }
}
