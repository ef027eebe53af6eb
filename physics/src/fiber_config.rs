//! The `"fiber"` JSON object of scene files and fit specs: which fibre model, with which
//! parameters. The same object, parsed by the same code, in both places.
//!
//! ```json
//! { "model": "chiang", "eta": 1.55, "beta_m": 0.3, "beta_n": 0.3, "alpha_deg": 2 }
//! { "model": "marschner", "eta": 1.55, "alpha_r_deg": -5, "beta_r_deg": 7.5 }
//! ```
//!
//! Every key is optional: a missing `model` means [`DEFAULT_MODEL`], a missing parameter its
//! model's default. An unknown model, an unknown key, or a value out of range is an error that
//! names it.
//!
//! Chiang's keys are pbrt-v3/v4's names for the `hair` material. Blender's Principled Hair BSDF
//! uses the same numbers under other names: IOR = `eta`, Roughness = `beta_m`, Radial Roughness
//! = `beta_n`, Offset = `alpha_deg` (degrees, positive moves the R highlight toward the root,
//! in Blender as in pbrt). `tilt_side` says which angle the tilt rotates: `"view"` (the
//! default, pbrt's form, energy-exact) or `"light"` (Blender Cycles 3.x's form; use it to match
//! Cycles renders); see [`crate::chiang`], "Cuticle tilt". The Marschner keys are [`FiberSpec`]'s; Marschner's cuticle tilt
//! `alpha_r_deg` has the opposite sign convention (negative is toward the root).
use crate::chiang::{Chiang, ChiangParams, TiltSide};
use crate::error::ParamError;
use crate::fiber::Fiber;
use crate::marschner::{FiberParams, FiberSpec, Marschner};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

/// The model a `"fiber"` object without a `model` key means.
pub const DEFAULT_MODEL: &str = "chiang";

/// The model names `model` accepts.
pub const MODELS: [&str; 2] = ["marschner", "chiang"];

/// A fibre model and its parameters, as the `"fiber"` JSON object gives them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FiberConfig {
    Marschner(FiberParams),
    Chiang(ChiangParams),
}

impl Default for FiberConfig {
    fn default() -> FiberConfig {
        FiberConfig::default_for(DEFAULT_MODEL).expect("DEFAULT_MODEL is one of MODELS")
    }
}

/// JSON form of [`ChiangParams`], angle in degrees.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ChiangSpec {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    eta: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    beta_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    beta_n: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    alpha_deg: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    tilt_side: Option<String>,
}

const CHIANG_KEYS: [&str; 5] = ["eta", "beta_m", "beta_n", "alpha_deg", "tilt_side"];
const MARSCHNER_KEYS: [&str; 8] = [
    "eta",
    "alpha_r_deg",
    "beta_r_deg",
    "glint_scale",
    "caustic_width_deg",
    "caustic_fade",
    "caustic_limit",
    "eccentricity",
];

impl FiberConfig {
    /// The defaults of the model named `model` (one of [`MODELS`]).
    pub fn default_for(model: &str) -> Result<FiberConfig, ParamError> {
        match model {
            "marschner" => Ok(FiberConfig::Marschner(FiberParams::default())),
            "chiang" => Ok(FiberConfig::Chiang(ChiangParams::default())),
            other => Err(ParamError(format!(
                "`model` = \"{other}\" is not a fibre model (valid: {})",
                MODELS.join(", ")
            ))),
        }
    }

    /// The model's name, as `model` spells it.
    pub fn name(&self) -> &'static str {
        match self {
            FiberConfig::Marschner(_) => "marschner",
            FiberConfig::Chiang(_) => "chiang",
        }
    }

    /// Parses and validates a `"fiber"` object. Errors name the offending key (without the
    /// `fiber.` prefix, which the caller adds).
    pub fn from_json(v: &Value) -> Result<FiberConfig, ParamError> {
        let Value::Object(obj) = v else {
            return Err(ParamError(format!("must be a JSON object, got {v}")));
        };
        let mut rest: Map<String, Value> = obj.clone();
        let model = match rest.remove("model") {
            None => DEFAULT_MODEL.to_string(),
            Some(Value::String(s)) => s,
            Some(other) => {
                return Err(ParamError(format!("`model` must be a string, got {other}")))
            }
        };
        let other_keys: &[&str] = match model.as_str() {
            "marschner" => &CHIANG_KEYS,
            "chiang" => &MARSCHNER_KEYS,
            _ => &[],
        };
        let own_keys: &[&str] = if model == "chiang" {
            &CHIANG_KEYS
        } else {
            &MARSCHNER_KEYS
        };
        for k in rest.keys() {
            if !own_keys.contains(&k.as_str()) && other_keys.contains(&k.as_str()) {
                let belongs = if model == "chiang" {
                    "marschner"
                } else {
                    "chiang"
                };
                return Err(ParamError(format!(
                    "key `{k}` is a parameter of the {belongs} model, not of `model` = \"{model}\" \
                     (set \"model\": \"{belongs}\", or use {})",
                    own_keys.join(", ")
                )));
            }
        }
        let rest = Value::Object(rest);
        match FiberConfig::default_for(&model)? {
            FiberConfig::Marschner(_) => {
                let s: FiberSpec =
                    serde_json::from_value(rest).map_err(|e| ParamError(e.to_string()))?;
                Ok(FiberConfig::Marschner(s.to_params()?))
            }
            FiberConfig::Chiang(d) => {
                if let Some(t) = rest.get("tilt_side").filter(|t| !t.is_string()) {
                    return Err(ParamError(format!(
                        "`tilt_side` must be \"view\" or \"light\", got {t}"
                    )));
                }
                let s: ChiangSpec =
                    serde_json::from_value(rest).map_err(|e| ParamError(e.to_string()))?;
                let p = ChiangParams {
                    eta: s.eta.unwrap_or(d.eta),
                    beta_m: s.beta_m.unwrap_or(d.beta_m),
                    beta_n: s.beta_n.unwrap_or(d.beta_n),
                    alpha: s.alpha_deg.map_or(d.alpha, f64::to_radians),
                    tilt_side: match &s.tilt_side {
                        None => d.tilt_side,
                        Some(t) => TiltSide::from_name(t)?,
                    },
                };
                p.validate()
                    .map_err(|e| ParamError(e.0.replace("`alpha`", "`alpha_deg` (as radians)")))?;
                Ok(FiberConfig::Chiang(p))
            }
        }
    }

    /// The JSON object with every key present (`model` first in meaning; angles in degrees).
    pub fn to_json(&self) -> Value {
        let (name, mut v) = match self {
            FiberConfig::Marschner(p) => (
                "marschner",
                serde_json::to_value(FiberSpec::from_params(p)).expect("plain numbers"),
            ),
            FiberConfig::Chiang(p) => (
                "chiang",
                serde_json::to_value(ChiangSpec {
                    eta: Some(p.eta),
                    beta_m: Some(p.beta_m),
                    beta_n: Some(p.beta_n),
                    alpha_deg: Some(p.alpha.to_degrees()),
                    tilt_side: Some(p.tilt_side.name().to_string()),
                })
                .expect("plain numbers"),
            ),
        };
        if let Value::Object(m) = &mut v {
            m.insert("model".into(), Value::String(name.into()));
        }
        v
    }

    /// Ok, or Err naming the first parameter out of range (the model's own `validate`).
    pub fn validate(&self) -> Result<(), ParamError> {
        match self {
            FiberConfig::Marschner(p) => p.validate(),
            FiberConfig::Chiang(p) => p.validate(),
        }
    }

    /// The model itself, with its tables (Chiang's far-field tables, Marschner's residual and
    /// energy tables). Errors only for parameters that fail validation.
    pub fn build(&self) -> Result<Fiber, ParamError> {
        match self {
            FiberConfig::Marschner(p) => Ok(Fiber::Marschner(Marschner::try_new(*p)?)),
            FiberConfig::Chiang(p) => Ok(Fiber::Chiang(Chiang::try_new(*p)?)),
        }
    }
}

impl From<FiberParams> for FiberConfig {
    fn from(p: FiberParams) -> FiberConfig {
        FiberConfig::Marschner(p)
    }
}

impl From<ChiangParams> for FiberConfig {
    fn from(p: ChiangParams) -> FiberConfig {
        FiberConfig::Chiang(p)
    }
}

impl Serialize for FiberConfig {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.to_json().serialize(s)
    }
}

impl<'de> Deserialize<'de> for FiberConfig {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<FiberConfig, D::Error> {
        let v = Value::deserialize(d)?;
        FiberConfig::from_json(&v).map_err(|e| serde::de::Error::custom(format!("fiber: {e}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn missing_model_is_the_default_and_keys_default() {
        assert_eq!(
            FiberConfig::from_json(&json!({})).unwrap().name(),
            DEFAULT_MODEL
        );
        let c = FiberConfig::from_json(&json!({"model": "chiang", "beta_m": 0.25})).unwrap();
        let FiberConfig::Chiang(p) = c else {
            panic!("{c:?}")
        };
        assert_eq!(p.beta_m, 0.25);
        assert_eq!(p.beta_n, ChiangParams::default().beta_n);
        assert!((p.alpha - 2f64.to_radians()).abs() < 1e-15);
    }

    #[test]
    fn round_trips_through_json() {
        for c in [
            FiberConfig::from_json(&json!({"model": "chiang", "eta": 1.6, "beta_m": 0.2, "beta_n": 0.5, "alpha_deg": -3})).unwrap(),
            FiberConfig::from_json(&json!({"model": "marschner", "alpha_r_deg": -4, "beta_r_deg": 9})).unwrap(),
        ] {
            let back = FiberConfig::from_json(&c.to_json()).unwrap();
            match (c, back) {
                (FiberConfig::Chiang(a), FiberConfig::Chiang(b)) => {
                    assert!((a.alpha - b.alpha).abs() < 1e-15 && a.eta == b.eta && a.beta_m == b.beta_m && a.beta_n == b.beta_n)
                }
                (FiberConfig::Marschner(a), FiberConfig::Marschner(b)) => {
                    assert!((a.alpha_r - b.alpha_r).abs() < 1e-15 && (a.beta_r - b.beta_r).abs() < 1e-15 && a.eta == b.eta)
                }
                (a, b) => panic!("{a:?} -> {b:?}"),
            }
        }
    }

    #[test]
    fn errors_name_the_key() {
        let cases = [
            (json!({"model": "kajiya"}), "kajiya"),
            (json!({"model": 3}), "model"),
            (json!({"model": "chiang", "beta_q": 0.3}), "beta_q"),
            (json!({"model": "chiang", "beta_m": 2.0}), "beta_m"),
            (json!({"model": "chiang", "alpha_deg": 45}), "alpha_deg"),
            (json!({"model": "chiang", "eta": 1.0}), "eta"),
            (
                json!({"model": "chiang", "tilt_side": "cuticle"}),
                "tilt_side",
            ),
            (json!({"model": "chiang", "tilt_side": 1}), "tilt_side"),
            (json!({"model": "chiang", "beta_r_deg": 8}), "beta_r_deg"),
            (json!({"model": "marschner", "beta_n": 0.3}), "beta_n"),
            (json!({"model": "marschner", "beta_r_deg": 0}), "beta_r"),
            (json!([1, 2]), "object"),
        ];
        for (v, key) in cases {
            let e = FiberConfig::from_json(&v).unwrap_err();
            assert!(e.message().contains(key), "{v}: {e}");
        }
    }

    #[test]
    fn tilt_side_is_read_and_written() {
        let c = FiberConfig::from_json(&json!({"model": "chiang", "tilt_side": "light"})).unwrap();
        let FiberConfig::Chiang(p) = &c else {
            panic!("{c:?}")
        };
        assert_eq!(p.tilt_side, TiltSide::Light);
        assert_eq!(c.to_json()["tilt_side"], "light");
        assert_eq!(FiberConfig::from_json(&c.to_json()).unwrap(), c);
        let d = FiberConfig::from_json(&json!({"model": "chiang"})).unwrap();
        assert_eq!(d.to_json()["tilt_side"], "view");
    }

    #[test]
    fn builds_the_named_model() {
        use crate::fiber_model::FiberModel;
        for m in MODELS {
            let f = FiberConfig::default_for(m).unwrap().build().unwrap();
            assert_eq!(f.name(), m);
        }
    }
}
