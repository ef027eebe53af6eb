//! The fit result, schema `melanin-fit/1` (documented in docs/guide/output.md), written atomically.
//!
//! ```text
//! {
//!   "schema": "melanin-fit/1",
//!   "photo": "...", "width": W, "height": H,
//!   "regions": {
//!     "NAME": {
//!       "eumelanin":   {"t": [...], "value": [...], "std": [...]},     rho units, [0, 1]
//!       "pheomelanin": {"t": [...], "value": [...], "std": [...]},
//!       "sigma_a": {"t": [...], "rgb": [[r, g, b], ...]},             per unit fibre radius
//!       "pbrt": {"t": [...], "eumelanin": [...], "pheomelanin": [...]},   concentrations 33 rho^2
//!       "blender": {"t": [...], "melanin": [...], "melanin_redness": [...], "absorption": [[...]]},
//!       "pixels": N, "clipped": N, "t_range": [t0, t1],
//!       "bins": [{"t": t, "pixels": N, "observed": [r, g, b], "predicted": [r, g, b]}, ...]
//!     }
//!   },
//!   "exposure": {"value": E, "rel_std": s, "source": "value" | "reference" | "chart" | "highlights"},
//!   "photo_encoding": "srgb" | "linear" | "chart",
//!   "chart": {                                                   only with exposure "chart"
//!     "kind": "colorchecker24" | "custom", "gains": [r, g, b],
//!     "delta_e00_mean": m, "delta_e00_max": M,
//!     "patches": [{"name": "...", "delta_e00": d, "used": true, "measured": [r, g, b],
//!                  "reference": [r, g, b]}, ...],
//!     "response": {"code": [...], "linear": [...], "code_range": [lo, hi],
//!                  "end_slopes": [s0, s1]}                      only with photo_encoding "chart"
//!   },
//!   "white_balance": [r, g, b],
//!   "light": {"direction": [x, y, z], "source": "given" | "flash" | "fitted",
//!             "spread_deg": a, "directions_plausible": n, "directions_scored": m},
//!                                                               the last three with light "auto"
//!   "ambient": a, "ambient_fit": {"source": "given" | "fitted", "log_std": s}, "depth": D,
//!   "specular": k,
//!   "loss": L, "iterations": N, "seconds": S,
//!   "quality": {
//!     "delta_e00_per_pixel_mean": m, "delta_e00_per_pixel_p95": p,
//!     "regions": {"NAME": {"delta_e00_mean_colour": d, "delta_e00_per_pixel_mean": m}}
//!   },
//!   "fiber": {"model": "chiang" | "marschner", ...},             the fibre model fitted with
//!   "warnings": ["...", ...]
//! }
//! ```
//!
//! `fiber` is optional for readers: results written before it was added lack it.
//!
//! The schema tag and the melanin curves (`regions.NAME.eumelanin` / `pheomelanin`) are
//! [`melanin_physics::fit_file`]'s types, the ones the renderer and the exports read back.
use crate::compare::Quality;
use crate::error::OutputError;
use crate::fit::{FitState, RegionResult};
use melanin_physics::absorption::{sigma_a_rho, to_blender, to_pbrt, Melanin};
use melanin_physics::fit_file::{MelaninCurve, RegionCurves, Schema};
use serde::Serialize;
use std::collections::BTreeMap;

pub use melanin_physics::fit_file::SCHEMA;

#[derive(Serialize)]
pub struct SigmaCurve {
    pub t: Vec<f64>,
    pub rgb: Vec<[f64; 3]>,
}

#[derive(Serialize)]
pub struct PbrtCurve {
    pub t: Vec<f64>,
    pub eumelanin: Vec<f64>,
    pub pheomelanin: Vec<f64>,
}

#[derive(Serialize)]
pub struct BlenderCurve {
    pub t: Vec<f64>,
    pub melanin: Vec<f64>,
    pub melanin_redness: Vec<f64>,
    pub absorption: Vec<[f64; 3]>,
}

/// One region of the result: its melanin curves (first in the object, as `eumelanin` and
/// `pheomelanin`, each with its `std`), then what the fitter adds.
#[derive(Serialize)]
pub struct RegionJson {
    #[serde(flatten)]
    pub melanin: RegionCurves,
    pub sigma_a: SigmaCurve,
    pub pbrt: PbrtCurve,
    pub blender: BlenderCurve,
    pub pixels: usize,
    pub clipped: usize,
    pub t_range: [f64; 2],
    /// The fitted crop means: per t-bin, its mean t, pixel count, observed and predicted
    /// linear RGB (the photo's units).
    pub bins: Vec<BinJson>,
}

#[derive(Serialize)]
pub struct BinJson {
    pub t: f64,
    pub pixels: usize,
    pub observed: [f64; 3],
    pub predicted: [f64; 3],
}

#[derive(Serialize)]
pub struct ExposureJson {
    pub value: f64,
    pub rel_std: f64,
    pub source: &'static str,
}

/// One chart patch: its Delta E00 against the reference, whether it entered the gains, and
/// its linear albedo as measured and as published.
#[derive(Serialize)]
pub struct ChartPatchJson {
    pub name: String,
    pub delta_e00: f64,
    pub used: bool,
    pub measured: [f64; 3],
    pub reference: [f64; 3],
}

/// Samples of the fitted camera response: code (display-referred, [0, 1]) -> linear value
/// (green albedo 1 of the chart reads 1), the codes the chart covered, and the log-log slopes
/// the curve is continued with outside them.
#[derive(Serialize)]
pub struct ResponseJson {
    pub code: Vec<f64>,
    pub linear: Vec<f64>,
    pub code_range: [f64; 2],
    pub end_slopes: [f64; 2],
}

/// The chart's calibration (exposure "chart").
#[derive(Serialize)]
pub struct ChartJson {
    pub kind: &'static str,
    pub gains: [f64; 3],
    pub delta_e00_mean: f64,
    pub delta_e00_max: f64,
    pub patches: Vec<ChartPatchJson>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub response: Option<ResponseJson>,
}

/// Codes at which the response is sampled for the report.
pub const RESPONSE_CODES: [f64; 12] = [
    0.02, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.98,
];

#[derive(Serialize)]
pub struct LightJson {
    pub direction: [f64; 3],
    pub source: &'static str,
    /// Light "auto": the largest angle, degrees, between the chosen direction and a direction
    /// that fits about as well (light_search.rs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub spread_deg: Option<f64>,
    /// Light "auto": how many directions fit about as well (the chosen one included), and how
    /// many the search scored.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub directions_plausible: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub directions_scored: Option<usize>,
}

/// Delta E00 of the fit against the photo (compare.rs).
#[derive(Serialize)]
pub struct QualityJson {
    /// Surrogate per-pixel Delta E00 over all fitted pixels: mean and 95th percentile.
    pub delta_e00_per_pixel_mean: f64,
    pub delta_e00_per_pixel_p95: f64,
    pub regions: BTreeMap<String, RegionQualityJson>,
}

#[derive(Serialize)]
pub struct RegionQualityJson {
    /// Region-mean colour, photo against the strand re-render (absent when not re-rendered).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub delta_e00_mean_colour: Option<f64>,
    pub delta_e00_per_pixel_mean: f64,
}

/// How the ambient level was known: given by the spec, or fitted (with the std of its log).
#[derive(Serialize)]
pub struct AmbientJson {
    pub source: &'static str,
    pub log_std: f64,
}

/// The ambient's colour and shape (docs/guide/output.md): tint relative to the key light
/// (green 1), front share (0 uniform, 1 a cosine lobe around the view), up term along camera +y.
#[derive(Serialize)]
pub struct EnvironmentJson {
    pub tint: [f64; 3],
    pub front: f64,
    pub up: f64,
}

#[derive(Serialize)]
pub struct FitJson {
    /// Always [`SCHEMA`].
    pub schema: Schema,
    pub photo: String,
    pub width: usize,
    pub height: usize,
    pub regions: BTreeMap<String, RegionJson>,
    pub exposure: ExposureJson,
    /// How the photo was decoded: "srgb", "linear" or "chart" (the fitted response).
    pub photo_encoding: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub chart: Option<ChartJson>,
    pub white_balance: [f64; 3],
    pub light: LightJson,
    pub ambient: f64,
    pub ambient_fit: AmbientJson,
    pub environment: EnvironmentJson,
    pub depth: f64,
    /// The R-lobe scale (fitted, or the spec's `model.specular`).
    pub specular: f64,
    pub loss: f64,
    pub iterations: u64,
    pub seconds: f64,
    pub quality: QualityJson,
    /// The fibre model the fit used, the scene files' `"fiber"` object with every key
    /// (angles in degrees). Absent only if the spec's `fiber` fails to parse, which the fit
    /// itself rejects earlier.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fiber: Option<serde_json::Value>,
    pub warnings: Vec<String>,
}

/// Rounds to 6 significant digits: the JSON should not pretend to 17.
fn r6(v: f64) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return if v.is_finite() { 0.0 } else { v };
    }
    let d = 6 - v.abs().log10().ceil() as i32;
    let m = 10f64.powi(d);
    (v * m).round() / m
}

/// `v` with every number rounded by [`r6`] (degrees converted from radians carry noise in the
/// 16th digit).
fn round_numbers(v: serde_json::Value) -> serde_json::Value {
    use serde_json::Value;
    match v {
        Value::Number(n) => n
            .as_f64()
            .map_or(Value::Number(n), |x| serde_json::json!(r6(x))),
        Value::Array(a) => Value::Array(a.into_iter().map(round_numbers).collect()),
        Value::Object(m) => {
            Value::Object(m.into_iter().map(|(k, x)| (k, round_numbers(x))).collect())
        }
        other => other,
    }
}

/// A region's melanin curves as written: knots, values and std rounded to 6 significant digits.
pub fn region_curves(reg: &RegionResult) -> RegionCurves {
    let t: Vec<f64> = reg.knots_t.iter().map(|&v| r6(v)).collect();
    let curve = |value: &[f64], std: &[f64]| MelaninCurve {
        t: t.clone(),
        value: value.iter().map(|&v| r6(v)).collect(),
        std: Some(std.iter().map(|&v| r6(v)).collect()),
    };
    RegionCurves {
        eumelanin: curve(&reg.rho_e, &reg.std_e),
        pheomelanin: curve(&reg.rho_p, &reg.std_p),
    }
}

/// The JSON document of a fit.
pub fn to_json(state: &FitState, quality: &Quality) -> FitJson {
    let mut regions = BTreeMap::new();
    for (ri, reg) in state.regions.iter().enumerate() {
        let bins = state
            .observations
            .iter()
            .filter(|o| o.region == ri)
            .map(|o| BinJson {
                t: r6(o.t),
                pixels: o.pixels,
                observed: o.observed.map(r6),
                predicted: o.predicted.map(r6),
            })
            .collect();
        let t: Vec<f64> = reg.knots_t.iter().map(|&v| r6(v)).collect();
        let mel: Vec<Melanin> = reg
            .rho_e
            .iter()
            .zip(&reg.rho_p)
            .map(|(&e, &p)| Melanin {
                eumelanin: e,
                pheomelanin: p,
            })
            .collect();
        let sig: Vec<[f64; 3]> = mel
            .iter()
            .map(|m| sigma_a_rho(m.eumelanin, m.pheomelanin).map(r6))
            .collect();
        let pbrt: Vec<_> = mel.iter().map(|&m| to_pbrt(m)).collect();
        let bl: Vec<_> = mel.iter().map(|&m| to_blender(m)).collect();
        regions.insert(
            reg.name.clone(),
            RegionJson {
                melanin: region_curves(reg),
                sigma_a: SigmaCurve {
                    t: t.clone(),
                    rgb: sig,
                },
                pbrt: PbrtCurve {
                    t: t.clone(),
                    eumelanin: pbrt.iter().map(|p| r6(p.eumelanin)).collect(),
                    pheomelanin: pbrt.iter().map(|p| r6(p.pheomelanin)).collect(),
                },
                blender: BlenderCurve {
                    t,
                    melanin: bl.iter().map(|b| r6(b.melanin)).collect(),
                    melanin_redness: bl.iter().map(|b| r6(b.melanin_redness)).collect(),
                    absorption: bl.iter().map(|b| b.absorption.map(r6)).collect(),
                },
                pixels: reg.pixels,
                clipped: reg.clipped,
                t_range: [r6(reg.t_min), r6(reg.t_max)],
                bins,
            },
        );
    }
    let e = state.physical.exposure;
    let d = state.light_dir;
    FitJson {
        schema: Schema,
        photo: state.spec.photo.display().to_string(),
        width: state.width,
        height: state.height,
        regions,
        exposure: ExposureJson {
            value: r6((e[0] + e[1] + e[2]) / 3.0),
            rel_std: r6(state.exposure_rel_std),
            source: state.exposure_source,
        },
        photo_encoding: match state.response {
            Some(_) => "chart",
            None => state.decoding,
        },
        chart: state.chart.as_ref().map(|c| ChartJson {
            kind: c.kind,
            gains: c.gains.map(r6),
            delta_e00_mean: r6(c.mean_delta_e00),
            delta_e00_max: r6(c.max_delta_e00),
            patches: c
                .patches
                .iter()
                .map(|p| ChartPatchJson {
                    name: p.name.clone(),
                    delta_e00: r6(p.delta_e00),
                    used: p.used,
                    measured: p.measured.map(r6),
                    reference: p.reference.map(r6),
                })
                .collect(),
            response: state.response.as_ref().map(|r| ResponseJson {
                code: RESPONSE_CODES.to_vec(),
                linear: RESPONSE_CODES.iter().map(|&p| r6(r.linear(p))).collect(),
                code_range: r.code_range().map(r6),
                end_slopes: r.end_slopes().map(r6),
            }),
        }),
        white_balance: state.white_balance().map(r6),
        light: LightJson {
            direction: [r6(d.x), r6(d.y), r6(d.z)],
            source: state.light_source,
            spread_deg: state.light_search.as_ref().map(|r| r6(r.spread_deg)),
            directions_plausible: state.light_search.as_ref().map(|r| r.plausible),
            directions_scored: state.light_search.as_ref().map(|r| r.scored),
        },
        ambient: r6(state.physical.ambient),
        ambient_fit: AmbientJson {
            source: state.ambient_source,
            log_std: r6(state.ambient_log_std),
        },
        environment: EnvironmentJson {
            tint: state.physical.env.tint.map(r6),
            front: r6(state.physical.env.front),
            up: r6(state.physical.env.up),
        },
        depth: r6(state.mean_light_depth),
        specular: r6(state.physical.specular),
        loss: r6(state.loss),
        iterations: state.iterations,
        seconds: r6(state.seconds),
        quality: QualityJson {
            delta_e00_per_pixel_mean: r6(quality.delta_e00_per_pixel_mean),
            delta_e00_per_pixel_p95: r6(quality.delta_e00_per_pixel_p95),
            regions: state
                .regions
                .iter()
                .zip(&quality.regions)
                .map(|(reg, q)| {
                    (
                        reg.name.clone(),
                        RegionQualityJson {
                            delta_e00_mean_colour: q.delta_e00_mean_colour.map(r6),
                            delta_e00_per_pixel_mean: r6(q.delta_e00_per_pixel_mean),
                        },
                    )
                })
                .collect(),
        },
        fiber: crate::physics::RenderPhysics::params_from_spec(state.spec.fiber.as_ref())
            .ok()
            .map(|c| round_numbers(c.to_json())),
        warnings: state.warnings.clone(),
    }
}

/// Writes the JSON atomically (a temporary file beside it, then rename).
pub fn write_json(doc: &FitJson, path: &std::path::Path) -> Result<(), OutputError> {
    write_json_atomic(path, doc)
}

/// Writes any serialisable value as pretty JSON, atomically (a temporary file beside it, then rename):
/// the fit result, the regression and bench reports, the suite's scenes and specs.
pub fn write_json_atomic(path: &std::path::Path, v: &impl Serialize) -> Result<(), OutputError> {
    let text = serde_json::to_string_pretty(v).map_err(|error| OutputError::Encode {
        path: path.to_path_buf(),
        error,
    })? + "\n";
    melanin_render::atomic_file::write_bytes(path, text.as_bytes()).map_err(|error| {
        OutputError::Io {
            path: path.to_path_buf(),
            error,
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use melanin_physics::fit_file::FitCurves;
    use melanin_render::scene::FitMelanin;
    use melanin_render::strand_melanin::Curve;
    use proptest::prelude::*;

    /// A fitted region of `n` evenly spaced knots (as the fitter places them).
    fn region(name: &str, rho_e: Vec<f64>, rho_p: Vec<f64>, std: Vec<f64>) -> RegionResult {
        let n = rho_e.len();
        RegionResult {
            name: name.into(),
            knots_t: (0..n)
                .map(|i| {
                    if n == 1 {
                        0.5
                    } else {
                        i as f64 / (n - 1) as f64
                    }
                })
                .collect(),
            rho_e,
            rho_p,
            std_e: std.clone(),
            std_p: std,
            pixels: 10,
            clipped: 0,
            t_min: 0.0,
            t_max: 1.0,
        }
    }

    /// The region object as the result writes it, around the curves.
    fn region_json(reg: &RegionResult) -> RegionJson {
        RegionJson {
            melanin: region_curves(reg),
            sigma_a: SigmaCurve {
                t: vec![],
                rgb: vec![],
            },
            pbrt: PbrtCurve {
                t: vec![],
                eumelanin: vec![],
                pheomelanin: vec![],
            },
            blender: BlenderCurve {
                t: vec![],
                melanin: vec![],
                melanin_redness: vec![],
                absorption: vec![],
            },
            pixels: reg.pixels,
            clipped: reg.clipped,
            t_range: [reg.t_min, reg.t_max],
            bins: vec![],
        }
    }

    #[test]
    fn a_region_starts_with_its_melanin_curves() {
        let reg = region("a", vec![0.4, 0.1], vec![0.05, 0.06], vec![0.01, 0.02]);
        let text = serde_json::to_string(&region_json(&reg)).unwrap();
        assert!(
            text.starts_with(
                r#"{"eumelanin":{"t":[0.0,1.0],"value":[0.4,0.1],"std":[0.01,0.02]},"pheomelanin":{"t":[0.0,1.0],"value":[0.05,0.06],"std":[0.01,0.02]},"sigma_a":"#
            ),
            "{text}"
        );
    }

    proptest! {
        /// What the result writes, the shared reader reads back: the rounded curves, and the
        /// renderer's curves through them.
        #[test]
        fn written_curves_read_back_equal(
            knots in proptest::collection::vec((0.0..=1.0f64, 0.0..=1.0f64, 0.0..=1.0f64), 1..6),
            names in proptest::collection::btree_set("[a-z_ ]{1,8}", 1..4),
        ) {
            let e: Vec<f64> = knots.iter().map(|k| k.0).collect();
            let p: Vec<f64> = knots.iter().map(|k| k.1).collect();
            let std: Vec<f64> = knots.iter().map(|k| k.2).collect();
            let regions: Vec<RegionResult> =
                names.iter().map(|n| region(n, e.clone(), p.clone(), std.clone())).collect();
            let doc = serde_json::json!({
                "schema": Schema,
                "photo": "p.png",
                "regions": regions
                    .iter()
                    .map(|r| (r.name.clone(), region_json(r)))
                    .collect::<BTreeMap<_, _>>(),
            });
            let text = serde_json::to_string_pretty(&doc).unwrap();
            let back = FitCurves::parse(&text).unwrap();
            prop_assert_eq!(back.regions.len(), regions.len());
            for r in &regions {
                prop_assert_eq!(&back.regions[&r.name], &region_curves(r));
            }
            let scene = FitMelanin::parse(&text, std::path::Path::new("F.json")).unwrap();
            for ((name, ce, cp), r) in scene.regions.iter().zip(&regions) {
                prop_assert_eq!(name, &r.name);
                let want = |v: &[f64]| {
                    if v.len() == 1 {
                        Curve::Constant(r6(v[0]))
                    } else {
                        Curve::Linear(r.knots_t.iter().zip(v).map(|(&t, &v)| (r6(t), r6(v))).collect())
                    }
                };
                prop_assert_eq!(ce, &want(&r.rho_e));
                prop_assert_eq!(cp, &want(&r.rho_p));
            }
        }
    }

    #[test]
    fn rounding_keeps_six_digits() {
        assert_eq!(r6(0.123456789), 0.123457);
        assert_eq!(r6(1234.56789), 1234.57);
        assert_eq!(r6(0.0), 0.0);
        assert_eq!(r6(-2.5e-7), -2.5e-7);
    }
}
