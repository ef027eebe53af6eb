//! The melanin curves of a fit result (FIT.json, schema `melanin-fit/1`, documented in
//! docs/guide/output.md): the part of the file that the fitter writes and the renderer
//! (`melanin render --params`) and the exports read.
//!
//! A fit result holds much more (exposure, light, residuals, quality, the fibre model, ...:
//! melanin-fitting's `result` module writes the whole file, embedding these types). Every reader
//! of the melanin needs only this:
//!
//! ```text
//! {
//!   "schema": "melanin-fit/1",
//!   "regions": {
//!     "NAME": {
//!       "eumelanin":   {"t": [...], "value": [...], "std": [...]},
//!       "pheomelanin": {"t": [...], "value": [...], "std": [...]},
//!       ...                                       the fitter's other per-region keys
//!     }
//!   },
//!   ...                                           the fitter's other keys
//! }
//! ```
//!
//! Units and conventions:
//!
//! * `t`: the knots' positions along the strand, in [0, 1], 0 at the root and 1 at the tip
//!   (arc length over strand length), strictly increasing;
//! * `value`: rho_e (eumelanin) or rho_p (pheomelanin) at the knots, the melanin concentrations
//!   of the absorption formula ([`crate::absorption::sigma_a_rho`]), in [0, 1];
//! * `std`: one standard deviation of each value, in the same units (optional for readers);
//! * the curve's kind is not a key: one knot is a constant, more knots are joined by straight
//!   lines and held constant beyond the first and last ([`CurveKind`]).
//!
//! [`FitCurves::parse`] reads a document and checks it; its messages name the key path
//! (`regions.NAME.eumelanin.value[1] must be a number, ...`). Keys it does not know are ignored:
//! they belong to the fitter.
use crate::error::FitFileError;
use serde::{Serialize, Serializer};
use serde_json::Value;
use std::collections::BTreeMap;

/// The schema tag of a fit result, the value of its `"schema"` key.
pub const SCHEMA: &str = "melanin-fit/1";

/// The `"schema"` key's value: serialises as [`SCHEMA`], so a document holding it cannot carry
/// another tag.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Schema;

impl Serialize for Schema {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(SCHEMA)
    }
}

/// How a curve joins its knots. The file has no key for it: the number of knots decides.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CurveKind {
    /// One knot: the value at every t (its `t` is not used).
    Constant,
    /// Two or more knots: straight lines between them, constant beyond the first and last.
    Linear,
}

/// One melanin curve of a region: `{"t": [...], "value": [...], "std": [...]}`.
///
/// `t` (root 0 to tip 1) and `value` (a melanin concentration in [0, 1]) have one entry per
/// knot; `std`, the values' standard deviations, is written by the fitter and optional when
/// read.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MelaninCurve {
    pub t: Vec<f64>,
    pub value: Vec<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub std: Option<Vec<f64>>,
}

/// The melanin of one region: rho_e(t) and rho_p(t).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RegionCurves {
    pub eumelanin: MelaninCurve,
    pub pheomelanin: MelaninCurve,
}

/// The melanin part of a `melanin-fit/1` document: the schema tag and the curves of every
/// region, keyed (and so sorted) by region name.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct FitCurves {
    pub schema: Schema,
    pub regions: BTreeMap<String, RegionCurves>,
}

/// Err unless `v` is a melanin concentration: finite and in [0, 1]. `what` names it.
pub fn check_rho(what: &str, v: f64) -> Result<(), String> {
    if v.is_finite() && (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(format!("{what} must be in [0, 1], got {v}"))
    }
}

/// Err unless `knots` (t, rho) make a melanin curve: at least one knot, t finite in [0, 1] and
/// strictly increasing, rho by [`check_rho`]. `name` starts every message
/// (`NAME.knots[2]: t = 0.4 does not increase (previous 0.5)`). Scene files' curves follow the
/// same rules.
pub fn check_knots(name: &str, knots: impl IntoIterator<Item = (f64, f64)>) -> Result<(), String> {
    let mut previous: Option<f64> = None;
    for (i, (t, v)) in knots.into_iter().enumerate() {
        if !(t.is_finite() && (0.0..=1.0).contains(&t)) {
            return Err(format!("{name}.knots[{i}]: t must be in [0, 1], got {t}"));
        }
        if let Some(p) = previous.filter(|&p| t <= p) {
            return Err(format!(
                "{name}.knots[{i}]: t = {t} does not increase (previous {p})"
            ));
        }
        check_rho(&format!("{name}.knots[{i}] value"), v)?;
        previous = Some(t);
    }
    match previous {
        None => Err(format!("{name}.knots is empty")),
        Some(_) => Ok(()),
    }
}

impl MelaninCurve {
    /// How the knots are joined: [`CurveKind::Constant`] for one knot, else
    /// [`CurveKind::Linear`].
    pub fn kind(&self) -> CurveKind {
        if self.t.len() == 1 {
            CurveKind::Constant
        } else {
            CurveKind::Linear
        }
    }

    /// The knots (t, value).
    pub fn knots(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.t.iter().copied().zip(self.value.iter().copied())
    }

    /// Err unless the curve is valid: `t` and `value` non-empty and of equal length; one knot's
    /// value by [`check_rho`]; more knots by [`check_knots`]. `name` (the key path, e.g.
    /// `regions.front.eumelanin`) starts every message. `std` is not checked.
    pub fn validate(&self, name: &str) -> Result<(), String> {
        let (t, value) = (&self.t, &self.value);
        if t.is_empty() || t.len() != value.len() {
            return Err(format!(
                "{name}: t and value must be non-empty and of equal length ({} vs {})",
                t.len(),
                value.len()
            ));
        }
        match self.kind() {
            CurveKind::Constant => check_rho(name, value[0]),
            CurveKind::Linear => check_knots(name, self.knots()),
        }
    }

    /// Reads the curve at key path `name` from its JSON object and validates it
    /// ([`MelaninCurve::validate`]). `t` is checked before `value`, each element in order; `std`
    /// is kept when it is an array of numbers and dropped otherwise (nothing reads it, and a
    /// fit whose std came out NaN, written as null, stays readable).
    pub fn from_value(name: &str, c: &Value) -> Result<MelaninCurve, String> {
        let numbers = |k: &str| -> Result<Vec<f64>, String> {
            c.get(k)
                .and_then(Value::as_array)
                .ok_or_else(|| format!("{name}.{k} must be an array of numbers"))?
                .iter()
                .enumerate()
                .map(|(i, x)| {
                    x.as_f64().ok_or_else(|| {
                        // JSON has no NaN or infinity: encoders write them as null.
                        let hint = if x.is_null() {
                            " (null: a NaN or an infinity is written as null)"
                        } else {
                            ""
                        };
                        format!("{name}.{k}[{i}] must be a number, got {x}{hint}")
                    })
                })
                .collect()
        };
        let t = numbers("t")?;
        let value = numbers("value")?;
        let std = c
            .get("std")
            .and_then(Value::as_array)
            .and_then(|a| a.iter().map(Value::as_f64).collect());
        let curve = MelaninCurve { t, value, std };
        curve.validate(name)?;
        Ok(curve)
    }
}

impl RegionCurves {
    /// Reads region `name`'s curves from its JSON object: `eumelanin`, then `pheomelanin`
    /// ([`MelaninCurve::from_value`]).
    pub fn from_value(name: &str, r: &Value) -> Result<RegionCurves, String> {
        let curve = |key: &str| {
            let c = r
                .get(key)
                .ok_or_else(|| format!("regions.{name}.{key} is missing"))?;
            MelaninCurve::from_value(&format!("regions.{name}.{key}"), c)
        };
        Ok(RegionCurves {
            eumelanin: curve("eumelanin")?,
            pheomelanin: curve("pheomelanin")?,
        })
    }
}

impl FitCurves {
    /// Parses a fit result's text: JSON, then [`FitCurves::from_value`].
    pub fn parse(text: &str) -> Result<FitCurves, FitFileError> {
        let v: Value = serde_json::from_str(text).map_err(|e| FitFileError(e.to_string()))?;
        FitCurves::from_value(&v)
    }

    /// Reads the melanin of a parsed fit result: `schema` must be [`SCHEMA`], `regions` an
    /// object keyed by region name whose regions are read in name order
    /// ([`RegionCurves::from_value`]); the first fault is the error. Other keys are ignored.
    /// An empty `regions` is accepted.
    pub fn from_value(v: &Value) -> Result<FitCurves, FitFileError> {
        match v.get("schema").and_then(Value::as_str) {
            Some(SCHEMA) => {}
            Some(other) => {
                return Err(FitFileError(format!(
                    "schema is \"{other}\", expected \"{SCHEMA}\""
                )))
            }
            None => {
                return Err(FitFileError(format!(
                    "no \"schema\": \"{SCHEMA}\" key: not a melanin fit result"
                )))
            }
        }
        let regions = v.get("regions").and_then(Value::as_object).ok_or_else(|| {
            FitFileError("\"regions\" must be an object keyed by region name".into())
        })?;
        let mut out = BTreeMap::new();
        for (name, r) in regions {
            out.insert(
                name.clone(),
                RegionCurves::from_value(name, r).map_err(FitFileError)?,
            );
        }
        Ok(FitCurves {
            schema: Schema,
            regions: out,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use serde_json::json;

    fn curve(t: &[f64], value: &[f64]) -> MelaninCurve {
        MelaninCurve {
            t: t.to_vec(),
            value: value.to_vec(),
            std: None,
        }
    }

    #[test]
    fn writes_the_documented_layout() {
        let mut doc = FitCurves::default();
        doc.regions.insert(
            "front".into(),
            RegionCurves {
                eumelanin: MelaninCurve {
                    std: Some(vec![0.01, 0.02]),
                    ..curve(&[0.0, 1.0], &[0.4, 0.1])
                },
                pheomelanin: curve(&[0.5], &[0.05]),
            },
        );
        assert_eq!(
            serde_json::to_value(&doc).unwrap(),
            json!({
                "schema": "melanin-fit/1",
                "regions": {"front": {
                    "eumelanin": {"t": [0.0, 1.0], "value": [0.4, 0.1], "std": [0.01, 0.02]},
                    "pheomelanin": {"t": [0.5], "value": [0.05]}
                }}
            })
        );
        let r = &doc.regions["front"];
        assert_eq!(r.eumelanin.kind(), CurveKind::Linear);
        assert_eq!(r.pheomelanin.kind(), CurveKind::Constant);
    }

    #[test]
    fn reads_numbers_ignores_other_keys_and_keeps_a_usable_std() {
        let text = json!({
            "schema": "melanin-fit/1",
            "exposure": {"value": 2.0},
            "regions": {
                "b": {"eumelanin": {"t": [0, 1], "value": [0.5, 0], "std": [0.1, null]},
                      "pheomelanin": {"t": [7], "value": [1], "std": "x"},
                      "pixels": 12},
                "a": {"eumelanin": {"t": [0], "value": [0.2], "std": [0.01]},
                      "pheomelanin": {"t": [0], "value": [0]}}
            }
        })
        .to_string();
        let doc = FitCurves::parse(&text).unwrap();
        assert_eq!(doc.regions.keys().collect::<Vec<_>>(), ["a", "b"]);
        let b = &doc.regions["b"];
        assert_eq!(b.eumelanin, curve(&[0.0, 1.0], &[0.5, 0.0]));
        // One knot: a constant whose t is not checked (as it is not used).
        assert_eq!(b.pheomelanin, curve(&[7.0], &[1.0]));
        assert_eq!(doc.regions["a"].eumelanin.std, Some(vec![0.01]));
        assert!(
            FitCurves::parse(r#"{"schema": "melanin-fit/1", "regions": {}}"#)
                .unwrap()
                .regions
                .is_empty()
        );
    }

    /// Every fault the reader reports, with its exact message.
    #[test]
    fn bad_documents_are_rejected_naming_the_key() {
        let ok = json!({"t": [0], "value": [0.1]});
        let doc = |regions: Value| json!({"schema": "melanin-fit/1", "regions": regions});
        let one = |e: Value| doc(json!({"a": {"eumelanin": e, "pheomelanin": ok}}));
        let cases: Vec<(String, &str)> = vec![
            ("{".into(), "EOF while parsing an object at line 1 column 1"),
            (
                "[1]".into(),
                "no \"schema\": \"melanin-fit/1\" key: not a melanin fit result",
            ),
            (
                json!({"schema": 1, "regions": {}}).to_string(),
                "no \"schema\": \"melanin-fit/1\" key: not a melanin fit result",
            ),
            (
                json!({"schema": "other/2", "regions": 5}).to_string(),
                "schema is \"other/2\", expected \"melanin-fit/1\"",
            ),
            (
                json!({"schema": "melanin-fit/1"}).to_string(),
                "\"regions\" must be an object keyed by region name",
            ),
            (
                doc(json!([1])).to_string(),
                "\"regions\" must be an object keyed by region name",
            ),
            (
                doc(json!({"a": {"eumelanin": ok}})).to_string(),
                "regions.a.pheomelanin is missing",
            ),
            (
                doc(json!({"a": 3})).to_string(),
                "regions.a.eumelanin is missing",
            ),
            (
                one(json!({"value": [0.1]})).to_string(),
                "regions.a.eumelanin.t must be an array of numbers",
            ),
            (
                one(json!([0.1])).to_string(),
                "regions.a.eumelanin.t must be an array of numbers",
            ),
            (
                one(json!({"t": [0], "value": 0.1})).to_string(),
                "regions.a.eumelanin.value must be an array of numbers",
            ),
            (
                one(json!({"t": [0, "x"], "value": [0.1]})).to_string(),
                "regions.a.eumelanin.t[1] must be a number, got \"x\"",
            ),
            (
                one(json!({"t": [0, 1], "value": [0.1, null]})).to_string(),
                "regions.a.eumelanin.value[1] must be a number, got null \
                 (null: a NaN or an infinity is written as null)",
            ),
            (
                one(json!({"t": [0, 1], "value": [0.1]})).to_string(),
                "regions.a.eumelanin: t and value must be non-empty and of equal length \
                 (2 vs 1)",
            ),
            (
                one(json!({"t": [], "value": []})).to_string(),
                "regions.a.eumelanin: t and value must be non-empty and of equal length \
                 (0 vs 0)",
            ),
            (
                one(json!({"t": [0], "value": [1.5]})).to_string(),
                "regions.a.eumelanin must be in [0, 1], got 1.5",
            ),
            (
                one(json!({"t": [0, 1.5], "value": [0.1, 0.2]})).to_string(),
                "regions.a.eumelanin.knots[1]: t must be in [0, 1], got 1.5",
            ),
            (
                one(json!({"t": [0.5, 0.5], "value": [0.1, 0.2]})).to_string(),
                "regions.a.eumelanin.knots[1]: t = 0.5 does not increase (previous 0.5)",
            ),
            (
                one(json!({"t": [0, 1], "value": [0.1, -0.2]})).to_string(),
                "regions.a.eumelanin.knots[1] value must be in [0, 1], got -0.2",
            ),
            // The first fault in reading order: eumelanin before pheomelanin, regions by name.
            (
                doc(json!({
                    "b": {"eumelanin": ok},
                    "a": {"eumelanin": {"t": [0], "value": [2]}}
                }))
                .to_string(),
                "regions.a.eumelanin must be in [0, 1], got 2",
            ),
        ];
        for (text, message) in cases {
            let e = FitCurves::parse(&text).unwrap_err();
            assert_eq!(e.to_string(), message, "{text}");
        }
    }

    #[test]
    fn knot_rules() {
        assert_eq!(check_knots("c", []).unwrap_err(), "c.knots is empty");
        assert!(check_knots("c", [(0.0, 0.0), (1.0, 1.0)]).is_ok());
        assert_eq!(
            check_knots("c", [(f64::NAN, 0.5)]).unwrap_err(),
            "c.knots[0]: t must be in [0, 1], got NaN"
        );
        assert_eq!(
            check_rho("c", f64::INFINITY).unwrap_err(),
            "c must be in [0, 1], got inf"
        );
    }

    /// A valid curve of 1 to 8 knots: t strictly increasing in [0, 1], values in [0, 1].
    fn valid_curve() -> impl Strategy<Value = MelaninCurve> {
        (1usize..=8)
            .prop_flat_map(|n| {
                (
                    proptest::collection::vec(0.0..=1.0f64, n),
                    proptest::collection::vec(0.0..=1.0f64, n),
                    proptest::option::of(proptest::collection::vec(0.0..1.0f64, n)),
                )
            })
            .prop_map(|(mut t, value, std)| {
                t.sort_by(f64::total_cmp);
                t.dedup();
                let n = t.len();
                MelaninCurve {
                    t,
                    value: value[..n].to_vec(),
                    std: std.map(|s| s[..n].to_vec()),
                }
            })
    }

    proptest! {
        /// Written, then read: the same curves, bit for bit.
        #[test]
        fn write_then_parse_is_the_identity(
            regions in proptest::collection::btree_map(
                "[a-z ]{1,6}",
                (valid_curve(), valid_curve()),
                0..4,
            ),
            pretty in any::<bool>(),
        ) {
            let doc = FitCurves {
                schema: Schema,
                regions: regions
                    .into_iter()
                    .map(|(k, (e, p))| (k, RegionCurves { eumelanin: e, pheomelanin: p }))
                    .collect(),
            };
            let text = if pretty {
                serde_json::to_string_pretty(&doc).unwrap()
            } else {
                serde_json::to_string(&doc).unwrap()
            };
            prop_assert_eq!(FitCurves::parse(&text).unwrap(), doc);
        }
    }
}
