//! Lights: directional lights of given RGB irradiance and a uniform ambient environment.
//!
//! A directional light's irradiance E is measured on a surface perpendicular to the light. With
//! the project's radiance convention (contract.md), a fibre seen from wo under that light sends
//! L = E * S(wi, wo) * cos(theta_i) toward wo, where theta_i is the light's angle to the fibre's
//! normal plane. The ambient term is a uniform environment of radiance L_env in every direction
//! (what rays that escape the hair see).
use crate::error::SceneError;
use glam::DVec3;
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DirectionalLight {
    /// Unit vector from the hair toward the light.
    pub direction: DVec3,
    /// Linear RGB irradiance, perpendicular to the light.
    pub irradiance: [f64; 3],
}

/// JSON form of a directional light.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightSpec {
    /// From the hair toward the light (any length).
    pub direction: [f64; 3],
    /// Linear RGB irradiance perpendicular to the light.
    pub irradiance: [f64; 3],
}

impl LightSpec {
    /// Validated light; `key` names it in errors (e.g. "lights[0]").
    pub fn to_light(&self, key: &str) -> Result<DirectionalLight, SceneError> {
        let Some(direction) = unit_direction(DVec3::from_array(self.direction)) else {
            return Err(SceneError(format!(
                "{key}.direction must be a finite non-zero vector, got {:?}",
                self.direction
            )));
        };
        check_rgb(&format!("{key}.irradiance"), self.irradiance)?;
        Ok(DirectionalLight {
            direction,
            irradiance: self.irradiance,
        })
    }
}

/// `v / |v|` for any finite non-zero `v`, None for zero or non-finite `v`. Where |v| would
/// overflow (components above ~1e154) or underflow (below ~1e-154), `v` is first divided by
/// its largest component, so [1e200, 1e200, 0] gives (0.707, 0.707, 0), not the zero vector.
pub fn unit_direction(v: DVec3) -> Option<DVec3> {
    if !v.is_finite() {
        return None;
    }
    let len = v.length();
    if len.is_finite() && len > 1e-150 {
        return Some(v.normalize());
    }
    let m = v.abs().max_element();
    if m == 0.0 {
        return None;
    }
    Some((v / m).normalize())
}

/// An RGB triple of finite, non-negative values (radiance, irradiance, colour).
pub fn check_rgb(key: &str, v: [f64; 3]) -> Result<[f64; 3], SceneError> {
    if v.iter().all(|x| x.is_finite() && *x >= 0.0) {
        Ok(v)
    } else {
        Err(SceneError(format!(
            "{key} must be three finite values >= 0, got {v:?}"
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn light_is_normalised_and_validated() {
        let l = LightSpec {
            direction: [0.0, 3.0, 4.0],
            irradiance: [1.0, 2.0, 3.0],
        }
        .to_light("lights[0]")
        .unwrap();
        assert!((l.direction - DVec3::new(0.0, 0.6, 0.8)).length() < 1e-12);
        let e = LightSpec {
            direction: [0.0; 3],
            irradiance: [1.0; 3],
        }
        .to_light("lights[1]")
        .unwrap_err();
        assert!(e.message().contains("lights[1].direction"), "{e}");
        let e = LightSpec {
            direction: [0.0, 0.0, 1.0],
            irradiance: [1.0, -1.0, 0.0],
        }
        .to_light("lights[2]")
        .unwrap_err();
        assert!(e.message().contains("lights[2].irradiance"), "{e}");
    }
}
