//! Fibre parameters of the Marschner model: Marschner, Jensen, Cammarano, Worley, Hanrahan 2003,
//! "Light scattering from human hair fibers" (SIGGRAPH), table 1. Radians inside; the JSON form ([`FiberSpec`]) uses
//! degrees (`*_deg` keys).
use crate::error::ParamError;
use serde::{Deserialize, Serialize};

/// Parameters of one fibre population (Marschner 2003, table 1). All angles in radians.
///
/// The defaults ([`FiberParams::default`]) are taken from Marschner's table 1:
///
/// | field           | default  | table 1 range | why this value                                   |
/// |-----------------|----------|---------------|--------------------------------------------------|
/// | `eta`           | 1.55     | 1.55          | keratin (the paper's value)                      |
/// | `alpha_r`       | -5 deg   | -10 .. -5 deg | the end of the range nearest to measured cuticle tilts of about 3 deg (R shift = 2 x tilt; pbrt and Chiang 2016 use 2 deg, d'Eon 2011 3 deg) |
/// | `beta_r`        | 7.5 deg  | 5 .. 10 deg   | middle of the range                              |
/// | `glint_scale`   | 0.5      | 0.5 .. 5      | the lowest value of the range. The caustic fade removes most of the TRT lobe; k_G = 0.5 gives back about half of it, k_G = 1 about all of it. Measured (docs/reference.md, "Marschner et al. 2003"): with the energy normalisation k_G = 1 keeps the white furnace <= 1.0005 and raises the swatch furnace 0.40 -> 0.51 (path mode, with the residual lobe), but the fitter then misses black hair in tests/fit_renders.rs (rho_e 0.06 for 0.5, no dark-hair warning), so 0.5 stays the default until the fitter copes |
/// | `caustic_width` | 15 deg   | 10 .. 25 deg  | inside the range                                 |
/// | `caustic_fade`  | 0.3      | 0.2 .. 0.4    | middle of the range                              |
/// | `caustic_limit` | 0.5      | 0.5           | the paper's value                                |
/// | `eccentricity`  | 1        | 0.85 .. 1     | round fibre: the analytic cylinder, no orientation averaging |
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FiberParams {
    /// Refractive index of the cortex (Marschner: 1.55). Must be > 1.
    pub eta: f64,
    /// Longitudinal shift alpha_R of the R lobe (cuticle tilt), radians. Negative (Marschner's
    /// sign) moves the R highlight toward the fibre root, with the tangent pointing root -> tip.
    /// TT shifts by -alpha_r/2 and TRT by -3 alpha_r/2.
    pub alpha_r: f64,
    /// Longitudinal width beta_R of the R lobe: the standard deviation in theta_h, radians.
    /// TT uses beta_r/2 and TRT 2 beta_r. Must be > 0.
    pub beta_r: f64,
    /// k_G, scale of the TRT glint that replaces the caustic (Marschner: 0.5 .. 5).
    pub glint_scale: f64,
    /// w_c, azimuthal width (standard deviation in phi) of the caustic fade and of the glint,
    /// radians (Marschner: 10 .. 25 deg).
    pub caustic_width: f64,
    /// Delta eta', the range of eta' above 2 over which the merged caustic fades out
    /// (Marschner: 0.2 .. 0.4).
    pub caustic_fade: f64,
    /// Delta h_M, the upper limit of the h-width Delta h of the glint (Marschner: 0.5).
    pub caustic_limit: f64,
    /// a, ratio of the axes of the elliptical cross-section (1 = round; Marschner: 0.85 .. 1).
    /// Only the TRT lobe sees it (Marschner sec. 4.4).
    pub eccentricity: f64,
}

impl Default for FiberParams {
    fn default() -> Self {
        FiberParams {
            eta: 1.55,
            alpha_r: (-5.0f64).to_radians(),
            beta_r: 7.5f64.to_radians(),
            glint_scale: 0.5,
            caustic_width: 15.0f64.to_radians(),
            caustic_fade: 0.3,
            caustic_limit: 0.5,
            eccentricity: 1.0,
        }
    }
}

/// Smallest and largest accepted eccentricity. eta*_1 = 1 + (eta - 1)(2 a^2 - 1) stays above 1
/// only for a > 1/sqrt(2); the bound 0.75 keeps a margin, and 1/0.75 is the same ellipse turned
/// by 90 degrees.
pub const ECCENTRICITY_MIN: f64 = 0.75;
pub const ECCENTRICITY_MAX: f64 = 1.0 / 0.75;

fn check(name: &str, v: f64, ok: bool, range: &str) -> Result<(), ParamError> {
    if !v.is_finite() {
        return Err(ParamError(format!(
            "fibre parameter `{name}` = {v} is not a finite number"
        )));
    }
    if !ok {
        return Err(ParamError(format!(
            "fibre parameter `{name}` = {v} is out of range: must be {range}"
        )));
    }
    Ok(())
}

impl FiberParams {
    /// Checks every field for finiteness and for the range in which the model is defined.
    /// The error names the field, its value and the valid range (radians for angles).
    pub fn validate(&self) -> Result<(), ParamError> {
        let max_alpha = 30f64.to_radians();
        let max_beta = 45f64.to_radians();
        check(
            "eta",
            self.eta,
            self.eta > 1.0 && self.eta <= 4.0,
            "in (1, 4]",
        )?;
        check(
            "alpha_r",
            self.alpha_r,
            self.alpha_r.abs() <= max_alpha,
            "within +-30 deg (+-0.5236 rad)",
        )?;
        check(
            "beta_r",
            self.beta_r,
            self.beta_r > 0.0 && self.beta_r <= max_beta,
            "in (0, 45 deg] (0 .. 0.7854 rad); a zero width is a delta, which has no density",
        )?;
        check(
            "glint_scale",
            self.glint_scale,
            (0.0..=100.0).contains(&self.glint_scale),
            "in [0, 100]",
        )?;
        check(
            "caustic_width",
            self.caustic_width,
            self.caustic_width > 0.0 && self.caustic_width <= std::f64::consts::FRAC_PI_2,
            "in (0, 90 deg] (0 .. 1.5708 rad)",
        )?;
        check(
            "caustic_fade",
            self.caustic_fade,
            self.caustic_fade > 0.0 && self.caustic_fade <= 10.0,
            "in (0, 10]",
        )?;
        check(
            "caustic_limit",
            self.caustic_limit,
            (0.0..=2.0).contains(&self.caustic_limit),
            "in [0, 2] (a width in h, which spans [-1, 1])",
        )?;
        check(
            "eccentricity",
            self.eccentricity,
            (ECCENTRICITY_MIN..=ECCENTRICITY_MAX).contains(&self.eccentricity),
            "in [0.75, 1.3333]",
        )?;
        Ok(())
    }
}

/// JSON form of [`FiberParams`]: every key optional (missing keys take the defaults), angles in
/// degrees, unknown keys rejected.
///
/// ```json
/// { "eta": 1.55, "alpha_r_deg": -5, "beta_r_deg": 7.5, "glint_scale": 0.5,
///   "caustic_width_deg": 15, "caustic_fade": 0.3, "caustic_limit": 0.5, "eccentricity": 1 }
/// ```
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FiberSpec {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eta: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha_r_deg: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beta_r_deg: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub glint_scale: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub caustic_width_deg: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub caustic_fade: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub caustic_limit: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eccentricity: Option<f64>,
}

impl FiberSpec {
    /// The parameters, with defaults for missing keys, degrees converted to radians, validated.
    pub fn to_params(&self) -> Result<FiberParams, ParamError> {
        let d = FiberParams::default();
        let p = FiberParams {
            eta: self.eta.unwrap_or(d.eta),
            alpha_r: self.alpha_r_deg.map_or(d.alpha_r, f64::to_radians),
            beta_r: self.beta_r_deg.map_or(d.beta_r, f64::to_radians),
            glint_scale: self.glint_scale.unwrap_or(d.glint_scale),
            caustic_width: self
                .caustic_width_deg
                .map_or(d.caustic_width, f64::to_radians),
            caustic_fade: self.caustic_fade.unwrap_or(d.caustic_fade),
            caustic_limit: self.caustic_limit.unwrap_or(d.caustic_limit),
            eccentricity: self.eccentricity.unwrap_or(d.eccentricity),
        };
        // Name the JSON key (degrees) in the message, not the internal field.
        p.validate().map_err(|e| {
            ParamError(
                e.0.replace("`alpha_r`", "`alpha_r_deg` (as radians)")
                    .replace("`beta_r`", "`beta_r_deg` (as radians)")
                    .replace("`caustic_width`", "`caustic_width_deg` (as radians)"),
            )
        })?;
        Ok(p)
    }

    /// The JSON form of a parameter set (all keys present).
    pub fn from_params(p: &FiberParams) -> FiberSpec {
        FiberSpec {
            eta: Some(p.eta),
            alpha_r_deg: Some(p.alpha_r.to_degrees()),
            beta_r_deg: Some(p.beta_r.to_degrees()),
            glint_scale: Some(p.glint_scale),
            caustic_width_deg: Some(p.caustic_width.to_degrees()),
            caustic_fade: Some(p.caustic_fade),
            caustic_limit: Some(p.caustic_limit),
            eccentricity: Some(p.eccentricity),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_in_marschner_table_1() {
        let p = FiberParams::default();
        p.validate().unwrap();
        assert!((-10.0..=-5.0).contains(&p.alpha_r.to_degrees().round()));
        assert!((5.0..=10.0).contains(&p.beta_r.to_degrees()));
        assert!((0.5..=5.0).contains(&p.glint_scale));
        assert!((10.0..=25.0).contains(&p.caustic_width.to_degrees()));
        assert!((0.2..=0.4).contains(&p.caustic_fade));
    }

    #[test]
    fn validate_rejects_bad_values() {
        let d = FiberParams::default();
        let bad = [
            FiberParams { beta_r: 0.0, ..d },
            FiberParams { beta_r: -0.1, ..d },
            FiberParams {
                beta_r: f64::NAN,
                ..d
            },
            FiberParams { eta: 1.0, ..d },
            FiberParams { eta: 0.5, ..d },
            FiberParams {
                eta: f64::INFINITY,
                ..d
            },
            FiberParams {
                alpha_r: f64::NAN,
                ..d
            },
            FiberParams { alpha_r: 1.0, ..d },
            FiberParams {
                glint_scale: -1.0,
                ..d
            },
            FiberParams {
                caustic_width: 0.0,
                ..d
            },
            FiberParams {
                caustic_fade: 0.0,
                ..d
            },
            FiberParams {
                caustic_limit: -0.1,
                ..d
            },
            FiberParams {
                eccentricity: 0.5,
                ..d
            },
            FiberParams {
                eccentricity: f64::NEG_INFINITY,
                ..d
            },
        ];
        for p in bad {
            let e = p.validate();
            assert!(e.is_err(), "{p:?} should be rejected");
        }
        let msg = FiberParams { beta_r: 0.0, ..d }.validate().unwrap_err();
        assert!(
            msg.message().contains("beta_r") && msg.message().contains('0'),
            "{msg}"
        );
        let msg = FiberParams { eta: f64::NAN, ..d }.validate().unwrap_err();
        assert!(
            msg.message().contains("eta") && msg.message().contains("finite"),
            "{msg}"
        );
    }

    #[test]
    fn spec_json_round_trip_and_defaults() {
        let s: FiberSpec = serde_json::from_str("{}").unwrap();
        assert_eq!(s.to_params().unwrap(), FiberParams::default());
        let s: FiberSpec =
            serde_json::from_str(r#"{"alpha_r_deg": -7, "beta_r_deg": 5, "eta": 1.6}"#).unwrap();
        let p = s.to_params().unwrap();
        assert!((p.alpha_r - (-7f64).to_radians()).abs() < 1e-15);
        assert!((p.beta_r - 5f64.to_radians()).abs() < 1e-15);
        assert_eq!(p.eta, 1.6);
        let back = FiberSpec::from_params(&p).to_params().unwrap();
        assert!((back.alpha_r - p.alpha_r).abs() < 1e-15 && back.eta == p.eta);
        let json = serde_json::to_string(&FiberSpec::from_params(&p)).unwrap();
        let again: FiberSpec = serde_json::from_str(&json).unwrap();
        assert_eq!(again.to_params().unwrap().eta, 1.6);
    }

    #[test]
    fn spec_rejects_unknown_keys_and_bad_values() {
        let e = serde_json::from_str::<FiberSpec>(r#"{"eta": 1.55, "beta_deg": 5}"#).unwrap_err();
        assert!(e.to_string().contains("beta_deg"), "{e}");
        let s: FiberSpec = serde_json::from_str(r#"{"beta_r_deg": 0}"#).unwrap();
        let e = s.to_params().unwrap_err();
        assert!(e.message().contains("beta_r_deg"), "{e}");
        assert!(serde_json::from_str::<FiberSpec>(r#"{"eta": "x"}"#).is_err());
    }
}
