//! The regression suite (`melanin regress`): fits of synthetic photos with known
//! melanin, rendered by the full strand renderer (never the fitter's surrogate).
//!
//! Each [`Case`] describes a scene (a generated swatch or the TressFX ponytail head, one or two
//! scalp regions with their true rho_e(t) and rho_p(t) and per-strand jitter, one light, an
//! ambient environment) and a camera photo of it (exposure, sensor noise, 8-bit PNG, JPEG or
//! float EXR, optionally a grey card). [`run_case`]:
//!
//! 1. writes the scene JSON and renders it with `melanin_render::integrator::render`, with the
//!    region, t and coverage AOVs;
//! 2. makes the photo: a gain (exposed so that the 99th percentile of the hair or an 18% grey
//!    card, whichever is brighter, sits below clipping), a grey card painted where no hair is,
//!    Poisson-Gaussian sensor noise, then the file format's quantisation, written to disk and
//!    read back through `Photo::open` like any user photo;
//! 3. writes the fit spec a user would write: rectangles (one-region swatches) or painted
//!    masks (two regions, the head) from the AOVs, on swatches inside the hair's bounding box
//!    inset by 12% / 5% (off the sparse outer edge), root and tip points where the AOV's t is
//!    0 and 1, the light (given or "auto"), the exposure (given, the card, or "auto"), the
//!    ambient level where the case gives it, and `model.ambient_behind` for the swatches (they
//!    hang free in the environment, which lights them through the hair from behind too);
//! 4. fits with `run_fit` and the render crate's physics ([`RenderPhysics`]);
//! 5. compares with the truth ([`Tolerance`]) and, in the full suite, re-renders the scene with
//!    the fitted melanin through the same strand renderer to give the Delta E00 a user would
//!    see between the photo and `melanin render SCENE --params FIT.json`.
//!
//! Tolerances: where the photo shows body colour, rho within [`RHO_TOL`] (constant
//! curves, one knot) and root-to-tip curves within [`CURVE_RMS_TOL`] RMS over the observed
//! t-range; where it does not (dark hair), the truth within [`DARK_SIGMAS`] reported std. A
//! part of a strand counts as showing body colour when its red-channel sigma_a is at most
//! that of rho_e = [`DARK_RHO_E`] without pheomelanin (0.86 per radius): beyond it TT, TRT and
//! multiple scattering are absorbed even in red (docs/reference.md, "Uncertainty": dark hair). A
//! failing case is never given a looser tolerance: it fails, and its numbers are in the report.
//! A case may carry a documented `expected_failure` (a stated, reviewed reason); such a case
//! still runs and is reported, and does not fail the suite.
use melanin_fitting::compare;
use melanin_fitting::fit::{run_fit, FitState, DARK_RHO_E};
use melanin_fitting::objective::curve as knot_curve;
use melanin_fitting::photo::{linear_to_srgb, Photo};
use melanin_fitting::physics::RenderPhysics;
use melanin_fitting::spec::FitSpec;
use melanin_fitting::surrogate::SurrogateConfig;
use melanin_physics::absorption::sigma_a_rho;
use melanin_render::generate::Rng;
use melanin_render::integrator::{self, RenderOutput};
use melanin_render::scene::{FitMelanin, Overrides, SceneFile};
use melanin_render::strand_melanin::{Curve, RegionMelanin};
use serde::Serialize;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// rho within this of the truth where the photo shows body colour (one-knot curves).
pub const RHO_TOL: f64 = 0.02;
/// Root-to-tip curves within this RMS of the truth over the observed, body-colour t-range.
pub const CURVE_RMS_TOL: f64 = 0.03;
/// Dark hair: the truth within this many reported standard deviations.
pub const DARK_SIGMAS: f64 = 2.0;
/// Albedo of the painted grey card.
pub const CARD_ALBEDO: f64 = 0.18;
/// Sensor model: photo-electrons at a pixel value of 1 (shot noise) and the read noise in
/// pixel units (linear).
pub const FULL_WELL: f64 = 2000.0;
pub const READ_NOISE: f64 = 0.001;
/// Schema of the JSON report.
pub const SCHEMA: &str = "melanin-regress/1";

/// Which suite.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Suite {
    /// A few small cases that run inside `cargo test` (about 15 s in release on 2 cores).
    Quick,
    /// Every case at full size, with re-renders.
    Full,
}

impl std::str::FromStr for Suite {
    type Err = String;
    fn from_str(s: &str) -> Result<Suite, String> {
        match s {
            "quick" => Ok(Suite::Quick),
            "full" => Ok(Suite::Full),
            _ => Err(format!("suite must be \"quick\" or \"full\", got \"{s}\"")),
        }
    }
}

/// Where the strands come from.
#[derive(Clone, Debug, PartialEq)]
pub enum Hair {
    /// The generated swatch of melanin_render::generate (the Cycles reference layout) with
    /// this many strands.
    Swatch { strands: usize, seed: u64 },
    /// The TressFX ponytail head (data/tressfx_ponytail), seen from behind.
    Ponytail,
}

/// File format of the photo.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Format {
    /// 8-bit sRGB PNG.
    Png,
    /// 8-bit sRGB JPEG at this quality (1-100).
    Jpeg(u8),
    /// Linear float OpenEXR.
    Exr,
}

impl Format {
    fn ext(self) -> &'static str {
        match self {
            Format::Png => "png",
            Format::Jpeg(_) => "jpg",
            Format::Exr => "exr",
        }
    }
    fn label(self) -> String {
        match self {
            Format::Png => "png".into(),
            Format::Jpeg(q) => format!("jpeg{q}"),
            Format::Exr => "exr".into(),
        }
    }
}

/// How the fit learns the exposure.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExposureKind {
    /// Given as a number (the photo's gain times the light's irradiance).
    Value,
    /// From a painted grey card of albedo [`CARD_ALBEDO`].
    Card,
    /// "auto": from the hair's own highlights.
    Auto,
}

/// The tone curve a photo-like case's 8-bit file is encoded with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Tone {
    /// The sRGB transfer curve (what the fitter assumes without a chart).
    Srgb,
    /// A Filmic-like S-curve in log space ([`filmic`]): a camera's or Blender's view transform.
    Filmic,
}

/// Photographic conditions of a case, as a photo has them and a toolkit render does not: an
/// environment besides the key light, a tone curve, an exposure offset, a white balance and a
/// colour chart in frame or none.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhotoLike {
    /// The environment: [`SKY_DIRECTIONS`] directional lights over the upper half of the
    /// camera's half-space, each of this irradiance as a fraction of the key light's (the
    /// uniform ambient of the case stays as well). The fitter knows neither.
    pub sky: f64,
    pub tone: Tone,
    /// Exposure offset in stops applied to the photo (the spec's exposure does not know it).
    pub ev: f64,
    /// Per-channel factor of the camera's white balance (green 1).
    pub white_balance: [f64; 3],
    /// A 24-patch ColorChecker in frame, given to the fitter as `exposure.chart` with
    /// `photo_encoding` "chart"; without it the spec's exposure is "auto" (no reference).
    pub chart: bool,
}

/// Directions of a photo-like case's environment lights, camera space (x right, y up, z toward
/// the camera): a sky brighter above.
pub const SKY_DIRECTIONS: [[f64; 3]; 5] = [
    [0.0, 0.95, 0.3],
    [-0.7, 0.6, 0.4],
    [0.7, 0.6, 0.4],
    [0.0, 0.55, 0.85],
    [0.0, 0.15, 1.0],
];

/// A Filmic-like display curve: a smoothstep in log2 of the linear value over 12 stops around
/// mid grey (-7 to +5 stops from 0.18), monotone, 0 below and 1 above; 0.18 maps to 0.624.
pub fn filmic(linear: f64) -> f64 {
    if !(linear > 0.0) {
        return 0.0;
    }
    let t = (((linear / 0.18).log2() + 7.0) / 12.0).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// One regression case.
#[derive(Clone, Debug)]
pub struct Case {
    pub name: &'static str,
    /// One line for the table.
    pub what: &'static str,
    pub hair: Hair,
    /// One region, or two (a swatch is then split left / right by a scalp texture; the head by
    /// its spherical UVs, top / back). The curves are the truth.
    pub regions: Vec<RegionMelanin>,
    /// Direction toward the light, camera space (x right, y up, z toward the camera).
    pub light: [f64; 3],
    /// Irradiance of the (white) light.
    pub irradiance: f64,
    /// Ambient environment radiance as a fraction of the light's irradiance.
    pub ambient: f64,
    pub format: Format,
    pub noise: bool,
    pub exposure: ExposureKind,
    /// The fit searches the light direction (spec light "auto").
    pub light_auto: bool,
    /// The spec gives the fitter the scene's ambient level (`model.ambient` = W / E, as for a
    /// capture whose fill-to-key ratio was measured). When false the fitter fits it, and the photo
    /// alone cannot pin it (docs/reference.md, "Ambient" of the fitter): every knot of such a case is
    /// then judged by the honesty rule (truth within [`DARK_SIGMAS`] reported std), not by
    /// [`RHO_TOL`].
    pub ambient_known: bool,
    /// Knots per curve in the fit.
    pub knots: usize,
    /// Image side (square) and samples per pixel.
    pub size: u32,
    pub spp: u32,
    /// Documented, reviewed reason why this case is known to fail; it is still
    /// run and reported but does not fail the suite.
    pub expected_failure: Option<&'static str>,
    /// Photographic conditions (None: a clean toolkit render).
    pub photo_like: Option<PhotoLike>,
}

fn region(name: &str, e: Curve, p: Curve, jitter: f64) -> RegionMelanin {
    RegionMelanin {
        name: name.into(),
        eumelanin: e,
        pheomelanin: p,
        jitter,
    }
}

fn constant(name: &str, e: f64, p: f64) -> RegionMelanin {
    region(name, Curve::Constant(e), Curve::Constant(p), 0.1)
}

/// The default light: upper right, in front of the hair (camera space).
pub const LIGHT_FRONT: [f64; 3] = [0.3, 0.5, 0.81];

fn base(name: &'static str, what: &'static str, regions: Vec<RegionMelanin>, full: bool) -> Case {
    Case {
        name,
        what,
        hair: Hair::Swatch {
            strands: if full { 2000 } else { 1200 },
            seed: 1,
        },
        regions,
        light: LIGHT_FRONT,
        irradiance: 3.0,
        ambient: 0.05,
        format: Format::Png,
        noise: true,
        exposure: ExposureKind::Card,
        light_auto: false,
        ambient_known: true,
        knots: 1,
        size: if full { 256 } else { 128 },
        spp: if full { 16 } else { 4 },
        expected_failure: None,
        photo_like: None,
    }
}

/// A photo-like case (full suite): the swatch under the key light, an environment of
/// `sky`, the fitter told neither the environment nor the ambient (judged: truth within 2 std).
fn photo_case(name: &'static str, what: &'static str, e: f64, p: f64, pl: PhotoLike) -> Case {
    Case {
        format: Format::Jpeg(85),
        ambient_known: false,
        exposure: ExposureKind::Auto,
        photo_like: Some(pl),
        ..base(name, what, vec![constant("hair", e, p)], true)
    }
}

/// The cases of a suite.
pub fn cases(suite: Suite) -> Vec<Case> {
    let lin = |k: &[(f64, f64)]| Curve::Linear(k.to_vec());
    if suite == Suite::Quick {
        // The full suite's darkness ladder, red, an ombre and two regions at a smaller size
        // (8 spp instead of 16; the same 2000-strand swatch at 256 px), about 15 s in release on
        // 2 cores.
        let q = |c: Case| Case { spp: 8, ..c };
        return vec![
            q(base(
                "q_blonde",
                "blonde, grey card, png + noise",
                vec![constant("hair", 0.08, 0.05)],
                true,
            )),
            q(base(
                "q_brown",
                "brown, grey card, png + noise",
                vec![constant("hair", 0.20, 0.10)],
                true,
            )),
            q(base(
                "q_black",
                "black (dark: truth within 2 std)",
                vec![constant("hair", 0.49, 0.02)],
                true,
            )),
            q(Case {
                format: Format::Jpeg(85),
                exposure: ExposureKind::Value,
                ..base(
                    "q_red",
                    "red, exposure given, jpeg 85 + noise",
                    vec![constant("hair", 0.07, 0.30)],
                    true,
                )
            }),
            q(Case {
                knots: 2,
                ..base(
                    "q_ombre",
                    "ombre rho_e 0.20 -> 0.05, 2 knots",
                    vec![region(
                        "hair",
                        lin(&[(0.0, 0.20), (1.0, 0.05)]),
                        Curve::Constant(0.06),
                        0.1,
                    )],
                    true,
                )
            }),
            q(base(
                "q_two_regions",
                "two regions: blonde | brown",
                vec![constant("left", 0.08, 0.05), constant("right", 0.20, 0.10)],
                true,
            )),
            q(Case {
                ambient_known: false,
                ..base(
                    "q_ambient_unknown",
                    "blonde, ambient unknown (judged: truth within 2 std)",
                    vec![constant("hair", 0.08, 0.05)],
                    true,
                )
            }),
        ];
    }
    let f = true;
    vec![
        base(
            "near_white",
            "near-white (platinum)",
            vec![constant("hair", 0.02, 0.02)],
            f,
        ),
        base("blonde", "blonde", vec![constant("hair", 0.08, 0.05)], f),
        Case {
            format: Format::Jpeg(90),
            exposure: ExposureKind::Value,
            ..base(
                "light_brown",
                "light brown, exposure given, jpeg 90",
                vec![constant("hair", 0.14, 0.06)],
                f,
            )
        },
        base(
            "brown",
            "brown (pbrt brown 0.20)",
            vec![constant("hair", 0.20, 0.10)],
            f,
        ),
        base(
            "dark_brown",
            "dark brown (dark: 2 std)",
            vec![constant("hair", 0.32, 0.06)],
            f,
        ),
        base(
            "black",
            "black (pbrt black 0.49; 2 std)",
            vec![constant("hair", 0.49, 0.02)],
            f,
        ),
        base(
            "red",
            "red (pheomelanin)",
            vec![constant("hair", 0.07, 0.32)],
            f,
        ),
        Case {
            knots: 3,
            ..base(
                "ombre",
                "ombre rho_e 0.22 -> 0.04, 3 knots",
                vec![region(
                    "hair",
                    lin(&[(0.0, 0.22), (1.0, 0.04)]),
                    Curve::Constant(0.06),
                    0.1,
                )],
                f,
            )
        },
        // Knots every 0.2 in t: a user choosing knots for hair whose colour visibly steps
        // within a fifth of its length needs a spacing no wider than the step (4 knots, every
        // 0.33, cannot follow it: the fit then put a black knot at t 0.67).
        Case {
            knots: 6,
            ..base(
                "grey_roots",
                "grey roots: rho 0.02 to t 0.25, brown from t 0.45, 6 knots",
                vec![region(
                    "hair",
                    lin(&[(0.0, 0.02), (0.25, 0.02), (0.45, 0.20), (1.0, 0.20)]),
                    lin(&[(0.0, 0.01), (0.25, 0.01), (0.45, 0.08), (1.0, 0.08)]),
                    0.1,
                )],
                f,
            )
        },
        base(
            "two_regions",
            "two scalp regions: blonde | brown",
            vec![constant("left", 0.08, 0.05), constant("right", 0.20, 0.10)],
            f,
        ),
        Case {
            format: Format::Jpeg(75),
            ..base(
                "jitter_jpeg",
                "brown, strand jitter 0.25, jpeg 75 + noise",
                vec![region(
                    "hair",
                    Curve::Constant(0.20),
                    Curve::Constant(0.10),
                    0.25,
                )],
                f,
            )
        },
        Case {
            light: [0.85, 0.2, 0.49],
            ..base(
                "light_side",
                "brown, light from the side",
                vec![constant("hair", 0.20, 0.10)],
                f,
            )
        },
        Case {
            light: [0.0, 0.9, 0.44],
            exposure: ExposureKind::Value,
            ..base(
                "light_top",
                "brown, light from above, exposure given",
                vec![constant("hair", 0.20, 0.10)],
                f,
            )
        },
        // A light behind the hair (z < 0) is not here: the fit spec refuses it ("the light must
        // be on the camera's side of the hair"). The rim light is the most grazing it accepts.
        Case {
            light: [-0.7, 0.6, 0.39],
            exposure: ExposureKind::Value,
            ..base(
                "light_rim",
                "brown, grazing rim light from the upper left, exposure given",
                vec![constant("hair", 0.20, 0.10)],
                f,
            )
        },
        Case {
            light: [0.0, 0.0, 1.0],
            ..base(
                "light_flash",
                "brown, light at the camera",
                vec![constant("hair", 0.20, 0.10)],
                f,
            )
        },
        Case {
            exposure: ExposureKind::Auto,
            ..base(
                "exposure_auto",
                "brown, exposure auto (highlights)",
                vec![constant("hair", 0.20, 0.10)],
                f,
            )
        },
        Case {
            light_auto: true,
            ..base(
                "light_auto",
                "blonde, light auto",
                vec![constant("hair", 0.08, 0.05)],
                f,
            )
        },
        Case {
            format: Format::Exr,
            noise: false,
            ..base(
                "exr_clean",
                "blonde, float exr, no noise",
                vec![constant("hair", 0.08, 0.05)],
                f,
            )
        },
        Case {
            ambient_known: false,
            ..base(
                "ambient_unknown",
                "blonde, ambient unknown to the fitter (judged: 2 std)",
                vec![constant("hair", 0.08, 0.05)],
                f,
            )
        },
        Case {
            ambient_known: false,
            ..base(
                "brown_ambient_unknown",
                "brown, ambient unknown to the fitter (judged: 2 std)",
                vec![constant("hair", 0.20, 0.10)],
                f,
            )
        },
        Case {
            hair: Hair::Ponytail,
            ..base(
                "ponytail_head",
                "TressFX ponytail head, painted mask",
                vec![constant("hair", 0.15, 0.08)],
                f,
            )
        },
        photo_case(
            "photo_chart_filmic",
            "brown, environment + sun, Filmic-like curve, chart, jpeg 85",
            0.20,
            0.10,
            PhotoLike {
                sky: 0.08,
                tone: Tone::Filmic,
                ev: 0.0,
                white_balance: [1.0; 3],
                chart: true,
            },
        ),
        Case {
            expected_failure: Some(
                "the environment is not in the fitter's light model (one key light and a uniform \
                 ambient): on light hair its extra light reads as less melanin, with a std that \
                 does not cover it (rho_e 0.061 +- 0.003 for 0.08)",
            ),
            ..photo_case(
                "photo_chart_warm",
                "blonde, environment + sun, Filmic-like, +1 EV, warm white balance, chart, jpeg 85",
                0.08,
                0.05,
                PhotoLike {
                    sky: 0.08,
                    tone: Tone::Filmic,
                    ev: 1.0,
                    white_balance: [1.15, 1.0, 0.8],
                    chart: true,
                },
            )
        },
        photo_case(
            "photo_no_reference",
            "brown, environment + sun, Filmic-like, -1 EV, no reference (judged: 2 std)",
            0.20,
            0.10,
            PhotoLike {
                sky: 0.08,
                tone: Tone::Filmic,
                ev: -1.0,
                white_balance: [1.0; 3],
                chart: false,
            },
        ),
    ]
}

/// Options of a suite run.
#[derive(Clone, Debug)]
pub struct RegressOptions {
    /// The data folder (for data/tressfx_ponytail).
    pub data_dir: PathBuf,
    /// Keep every case's scene, photo, spec and fit here; None: a temporary folder, removed.
    pub keep_dir: Option<PathBuf>,
    /// Only the cases whose name contains this.
    pub filter: Option<String>,
}

/// The data folder: `./data` when it holds the ponytail, else the workspace's own.
pub fn default_data_dir() -> PathBuf {
    let local = PathBuf::from("data");
    if local.join("tressfx_ponytail").is_dir() {
        return local;
    }
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("data")
}

/// One region's outcome.
#[derive(Clone, Debug, Serialize)]
pub struct RegionReport {
    pub name: String,
    pub knots_t: Vec<f64>,
    /// The truth at the knots (without jitter).
    pub true_e: Vec<f64>,
    pub true_p: Vec<f64>,
    pub fit_e: Vec<f64>,
    pub fit_p: Vec<f64>,
    pub std_e: Vec<f64>,
    pub std_p: Vec<f64>,
    /// Observed t-range of the region's pixels.
    pub t_range: [f64; 2],
    /// "abs" (one knot: |fit - truth|) or "rms" (the curve over the observed body-colour t).
    pub metric: &'static str,
    /// Error of rho_e and rho_p in that metric (NaN where no part shows body colour).
    pub err_e: f64,
    pub err_p: f64,
    /// Largest |fit - truth| / std over the knots where the truth is dark (NaN: none dark).
    pub dark_z: f64,
    /// Share of the observed t-range that shows body colour.
    pub body_fraction: f64,
    /// Quantities outside the tolerance whose reported std exceeds it and covers the error
    /// within [`DARK_SIGMAS`] std: the photo (through the fitter's pixel model, whose error floor
    /// is 1%) does not determine them to the tolerance, and the fit reports that honestly. They
    /// do not fail the case; a fit that misses the tolerance while claiming a std below it does.
    pub undetermined: Vec<String>,
}

/// One case's outcome.
#[derive(Clone, Debug, Serialize)]
pub struct CaseReport {
    pub name: String,
    pub what: String,
    pub pass: bool,
    /// Why it failed (empty when it passed).
    pub failures: Vec<String>,
    pub expected_failure: Option<String>,
    pub regions: Vec<RegionReport>,
    /// The fitter's own quality: Delta E00 of its re-render against the photo (mean).
    pub delta_e00_fit: f64,
    /// Full-strand re-render with the fitted melanin against the clean truth render (mean over
    /// hair pixels, photo exposure); None in the quick suite.
    pub delta_e00_rerender: Option<f64>,
    pub render_seconds: f64,
    pub fit_seconds: f64,
    pub rerender_seconds: Option<f64>,
    /// The photo's gain times the light's irradiance, and the fitted per-channel exposure.
    pub exposure_true: f64,
    pub exposure_fit: [f64; 3],
    pub exposure_source: String,
    pub light_true: [f64; 3],
    pub light_fit: [f64; 3],
    pub photo: String,
    pub warnings: Vec<String>,
}

/// The suite's outcome (the JSON report).
#[derive(Clone, Debug, Serialize)]
pub struct SuiteReport {
    pub schema: &'static str,
    pub suite: Suite,
    pub passed: usize,
    pub failed: usize,
    pub expected_failures: usize,
    pub tolerances: Value,
    /// Seconds to build the fitter's physics (dual-scattering table), once for the suite.
    pub physics_seconds: f64,
    pub total_seconds: f64,
    pub cases: Vec<CaseReport>,
    /// Checks across cases (the std shrinks as the hair lightens); empty when met.
    pub suite_failures: Vec<String>,
}

impl SuiteReport {
    /// True when no case failed (documented expected failures excepted).
    pub fn ok(&self) -> bool {
        self.failed == 0 && self.suite_failures.is_empty()
    }
}

/// Runs a suite. `progress(i, n, report)` is called after each case.
pub fn run_suite(
    suite: Suite,
    opts: &RegressOptions,
    progress: &mut dyn FnMut(usize, usize, &CaseReport),
) -> Result<SuiteReport, String> {
    let t0 = Instant::now();
    let list: Vec<Case> = cases(suite)
        .into_iter()
        .filter(|c| opts.filter.as_deref().is_none_or(|f| c.name.contains(f)))
        .collect();
    if list.is_empty() {
        return Err(format!(
            "no case of the {suite:?} suite matches {:?}",
            opts.filter.as_deref().unwrap_or("")
        ));
    }
    let (root, temporary) = match &opts.keep_dir {
        Some(d) => (d.clone(), false),
        None => (
            std::env::temp_dir().join(format!(
                "melanin-regress-{}-{}",
                std::process::id(),
                unique()
            )),
            true,
        ),
    };
    std::fs::create_dir_all(&root).map_err(|e| format!("cannot create {}: {e}", root.display()))?;
    let tp = Instant::now();
    let physics = Arc::new(RenderPhysics::new(
        melanin_physics::fiber_config::FiberConfig::default(),
    ));
    let physics_seconds = tp.elapsed().as_secs_f64();
    let mut reports = Vec::new();
    let n = list.len();
    let mut result = Ok(());
    for (i, case) in list.iter().enumerate() {
        match run_case(case, suite, &root.join(case.name), &opts.data_dir, &physics) {
            Ok(r) => {
                progress(i, n, &r);
                reports.push(r);
            }
            Err(e) => {
                result = Err(format!("case {}: {e}", case.name));
                break;
            }
        }
    }
    if temporary {
        let _ = std::fs::remove_dir_all(&root);
    }
    result?;
    let suite_failures = std_ladder(&list, &reports);
    let expected_failures = reports
        .iter()
        .filter(|r| !r.pass && r.expected_failure.is_some())
        .count();
    let failed = reports
        .iter()
        .filter(|r| !r.pass && r.expected_failure.is_none())
        .count();
    Ok(SuiteReport {
        schema: SCHEMA,
        suite,
        passed: reports.iter().filter(|r| r.pass).count(),
        failed,
        expected_failures,
        tolerances: json!({
            "rho_abs": RHO_TOL, "curve_rms": CURVE_RMS_TOL, "dark_sigmas": DARK_SIGMAS,
            "body_colour": format!("red sigma_a <= {:.3} per radius (rho_e {DARK_RHO_E}, rho_p 0)", body_limit())
        }),
        physics_seconds,
        total_seconds: t0.elapsed().as_secs_f64(),
        cases: reports,
        suite_failures,
    })
}

/// Cases that differ only in their (constant) melanin: the darkness ladder of the std check.
/// near_white (rho_e 0.02) is not on it: there the std of rho grows again toward rho = 0 for a
/// reason unrelated to darkness (rho = sqrt(c / 33) has an infinite slope at c = 0, so a given
/// std of the concentration c is a large std of rho; uncertainty.rs), measured 0.026 against
/// blonde's 0.011.
pub const LADDER: [&str; 7] = [
    "blonde",
    "brown",
    "dark_brown",
    "black",
    "q_blonde",
    "q_brown",
    "q_black",
];
/// Slack of the std ladder: a darker case's std may fall below a lighter one's by this much.
pub const LADDER_SLACK: f64 = 0.005;

/// The std ladder: the std shrinks as the hair lightens. Over the ladder cases that ran, sorted by
/// true rho_e, the fitted std of rho_e must not fall (beyond [`LADDER_SLACK`]) as rho_e grows.
fn std_ladder(cases: &[Case], reports: &[CaseReport]) -> Vec<String> {
    let mut v: Vec<(f64, f64, &str)> = Vec::new();
    for (c, r) in cases.iter().zip(reports) {
        if LADDER.contains(&c.name) && r.regions.len() == 1 {
            v.push((r.regions[0].true_e[0], r.regions[0].std_e[0], c.name));
        }
    }
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut out = Vec::new();
    for i in 1..v.len() {
        let lighter_max = v[..i].iter().map(|x| x.1).fold(0.0, f64::max);
        if v[i].1 < lighter_max - LADDER_SLACK {
            out.push(format!(
                "std ladder: {} (rho_e {:.2}) reports std {:.3}, below the {:.3} of lighter hair: the std must shrink as the hair lightens",
                v[i].2, v[i].0, v[i].1, lighter_max
            ));
        }
    }
    out
}

fn unique() -> u128 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0)
}

/// Red-channel sigma_a of rho_e = DARK_RHO_E: the limit of "body colour" (module doc).
pub fn body_limit() -> f64 {
    sigma_a_rho(DARK_RHO_E, 0.0)[0]
}

/// True where the truth shows body colour at t.
fn shows_body(r: &RegionMelanin, t: f64) -> bool {
    let (e, p) = r.rho(t);
    sigma_a_rho(e, p)[0] <= body_limit()
}

/// The scene of a case, as scene-file JSON (written beside the photo so that `melanin render`
/// reproduces it), and the camera-space -> world rotation.
fn scene_json(
    case: &Case,
    data_dir: &Path,
    full_melanin: &[RegionMelanin],
) -> Result<Value, String> {
    let (hair, camera, scalp) = match &case.hair {
        Hair::Swatch { strands, seed } => (
            json!({"swatch": {"seed": seed, "strands": strands, "points_per_strand": 49}}),
            json!({"projection": "orthographic", "position": [-4.0, 0.0, 100.0], "look_at": [-4.0, 0.0, 0.0], "ortho_scale": 30.0}),
            (case.regions.len() == 2).then(|| {
                json!({"texture": "scalp.png", "regions": [
                    {"name": case.regions[0].name, "colour": "#ff0000"},
                    {"name": case.regions[1].name, "colour": "#0000ff"}]})
            }),
        ),
        Hair::Ponytail => {
            let p = data_dir.join("tressfx_ponytail").join("ponytail.tfxproj");
            if !p.is_file() {
                return Err(format!(
                    "{} not found (give the data folder with --data)",
                    p.display()
                ));
            }
            let abs = std::fs::canonicalize(&p).map_err(|e| format!("{}: {e}", p.display()))?;
            if case.regions.len() != 1 {
                return Err("the ponytail case has one region".into());
            }
            (
                json!({"file": abs}),
                json!({"projection": "orthographic", "position": [0.0, 80.0, -300.0], "look_at": [0.0, 80.0, 0.0], "ortho_scale": 120.0}),
                None,
            )
        }
    };
    let cam_spec: melanin_render::camera::CameraSpec =
        serde_json::from_value(camera.clone()).map_err(|e| e.to_string())?;
    let cam = cam_spec.to_camera(case.size, case.size)?;
    let l = glam::DVec3::from_array(case.light).normalize();
    let world = cam.right * l.x + cam.up * l.y + cam.back * l.z;
    let e = case.irradiance;
    let a = case.ambient * e;
    let mut lights =
        vec![json!({"direction": [world.x, world.y, world.z], "irradiance": [e, e, e]})];
    for (d, irradiance) in sky_lights(case) {
        let w = cam.right * d.x + cam.up * d.y + cam.back * d.z;
        lights.push(json!({"direction": [w.x, w.y, w.z], "irradiance": [irradiance, irradiance, irradiance]}));
    }
    let mut scene = json!({
        "hair": hair,
        "regions": serde_json::to_value(full_melanin).map_err(|e| e.to_string())?,
        "jitter_seed": 7,
        "camera": camera,
        "lights": lights,
        "ambient": [a, a, a],
        "background": [0.02 * e, 0.02 * e, 0.02 * e],
        "render": {"width": case.size, "height": case.size, "spp": case.spp, "mode": "dual", "seed": 3}
    });
    if let Some(s) = scalp {
        scene["scalp"] = s;
    }
    Ok(scene)
}

/// A photo-like case's environment lights: unit direction (camera space) and irradiance.
fn sky_lights(case: &Case) -> Vec<(glam::DVec3, f64)> {
    match case.photo_like {
        Some(pl) if pl.sky > 0.0 => SKY_DIRECTIONS
            .iter()
            .map(|d| {
                (
                    glam::DVec3::from_array(*d).normalize(),
                    pl.sky * case.irradiance,
                )
            })
            .collect(),
        _ => Vec::new(),
    }
}

/// The radiance of a Lambertian patch of albedo `albedo` facing the camera under the case's
/// lights and ambient: albedo (sum_l E_l max(0, n . l) / pi + W), n = +z (the fitter's model of
/// its grey card).
fn lambert_radiance(case: &Case, albedo: f64) -> f64 {
    let l = glam::DVec3::from_array(case.light).normalize();
    let mut e = case.irradiance * l.z.max(0.0);
    for (d, irradiance) in sky_lights(case) {
        e += irradiance * d.z.max(0.0);
    }
    albedo * (e / std::f64::consts::PI + case.ambient * case.irradiance)
}

/// The scene-file JSON of a case (what `prepare_case` writes as scene.json).
pub fn scene_json_pub(case: &Case, data_dir: &Path) -> Result<Value, String> {
    scene_json(case, data_dir, &case.regions)
}

/// A left | right scalp texture for the swatch's planar UVs (u along the root line).
fn write_scalp_texture(path: &Path) -> Result<(), String> {
    let mut img = image::RgbImage::new(64, 4);
    for (x, _, p) in img.enumerate_pixels_mut() {
        *p = if x < 32 {
            image::Rgb([255, 0, 0])
        } else {
            image::Rgb([0, 0, 255])
        };
    }
    melanin_fitting::photo::save_atomic(
        path,
        &image::DynamicImage::ImageRgb8(img),
        image::ImageFormat::Png,
    )
}

fn render_scene(path: &Path) -> Result<(SceneFile, RenderOutput), String> {
    let sf = SceneFile::load(path).map_err(|e| e.to_string())?;
    let out = render_file(&sf)?;
    Ok((sf, out))
}

fn render_file(sf: &SceneFile) -> Result<RenderOutput, String> {
    let (scene, settings, _) = sf.build(&Overrides::default()).map_err(|e| e.to_string())?;
    integrator::render(&scene, &settings, &|_, _| {})
}

/// The photo of a render: gain, card, noise, file format. Returns (path, gain).
struct PhotoPlan {
    gain: f64,
    card: Option<[usize; 4]>,
    card_radiance: [f64; 3],
    /// The ColorChecker's 24 patch rects in chart order and their radiances (photo-like).
    chart: Vec<([usize; 4], [f64; 3])>,
}

/// A hair-free square of side `s` px with a 2 px margin (first in scan order), if any.
fn free_square(out: &RenderOutput, s: usize, skip: Option<[usize; 4]>) -> Option<[usize; 4]> {
    let w = out.image.width as usize;
    let h = out.image.height as usize;
    let clear = |x: usize, y: usize| {
        out.coverage[y * w + x] == 0.0
            && skip.is_none_or(|[sx, sy, sw, sh]| {
                !((sx..sx + sw + 2).contains(&(x + 2)) && (sy..sy + sh + 2).contains(&(y + 2)))
            })
    };
    for y in (2..h.saturating_sub(s + 2)).step_by((s / 2).max(1)) {
        for x in (2..w.saturating_sub(s + 2)).step_by((s / 2).max(1)) {
            if (y - 2..y + s + 2).all(|yy| (x - 2..x + s + 2).all(|xx| clear(xx, yy))) {
                return Some([x, y, s, s]);
            }
        }
    }
    None
}

fn plan_photo(case: &Case, out: &RenderOutput) -> Result<PhotoPlan, String> {
    let w = out.image.width as usize;
    let h = out.image.height as usize;
    let mut hair: Vec<f64> = out
        .image
        .pixels
        .iter()
        .zip(&out.coverage)
        .filter(|(_, &c)| c >= 0.5)
        .map(|(p, _)| p[0].max(p[1]).max(p[2]))
        .collect();
    if hair.len() < 100 {
        return Err(format!("only {} hair pixels in the render", hair.len()));
    }
    hair.sort_by(|a, b| a.total_cmp(b));
    let p99 = hair[(hair.len() as f64 * 0.99) as usize];
    // A Lambertian card facing the camera: L = albedo (E cos / pi + W) (the fitter's model).
    let card_l = lambert_radiance(case, CARD_ALBEDO);
    // Expose so that neither the hair's 99th percentile nor the card is near clipping.
    let raw = (0.8 / p99).min(0.5 / card_l);
    let gain = snap2(raw);
    let card = if case.exposure == ExposureKind::Card {
        let s = (w.min(h) / 10).max(6);
        let mut found = None;
        'scan: for y in (2..h.saturating_sub(s + 2)).step_by(s / 2) {
            for x in (2..w.saturating_sub(s + 2)).step_by(s / 2) {
                let free = (y - 2..y + s + 2)
                    .all(|yy| (x - 2..x + s + 2).all(|xx| out.coverage[yy * w + xx] == 0.0));
                if free {
                    found = Some([x, y, s, s]);
                    break 'scan;
                }
            }
        }
        Some(found.ok_or("no hair-free square for the grey card")?)
    } else {
        None
    };
    // The chart: 6 rows x 4 columns of patches (the classic chart turned by 90 degrees), in a
    // hair-free square beside the card.
    let mut chart = Vec::new();
    if case.photo_like.is_some_and(|pl| pl.chart) {
        let p = (w.min(h) / 40).max(4);
        let side = 6 * (p + 1) + 1;
        let [x0, y0, _, _] =
            free_square(out, side, card).ok_or("no hair-free square for the colour chart")?;
        for (k, (_, srgb8)) in melanin_fitting::chart::COLORCHECKER24.iter().enumerate() {
            // Classic order row by row (4 rows of 6); turned: classic column -> grid row.
            let (row, col) = (k % 6, k / 6);
            let rect = [x0 + 1 + col * (p + 1), y0 + 1 + row * (p + 1), p, p];
            let albedo = srgb8.map(|c| melanin_fitting::photo::srgb_to_linear(c as f64 / 255.0));
            chart.push((rect, albedo.map(|a| lambert_radiance(case, a))));
        }
    }
    Ok(PhotoPlan {
        gain,
        card,
        card_radiance: [card_l; 3],
        chart,
    })
}

/// Two significant digits (a photographer's exposure, and a readable number in the spec).
fn snap2(v: f64) -> f64 {
    let d = 10f64.powf(v.log10().floor() - 1.0);
    (v / d).round() * d
}

/// Standard normal deviate (Box-Muller).
fn gauss(rng: &mut Rng) -> f64 {
    let u1 = rng.next_f64().max(1e-300);
    let u2 = rng.next_f64();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

fn write_photo(
    case: &Case,
    out: &RenderOutput,
    plan: &PhotoPlan,
    path: &Path,
) -> Result<(), String> {
    let w = out.image.width;
    let h = out.image.height;
    let mut rng = Rng::new(0x5eed_0000 + case.name.len() as u64 * 977 + case.size as u64);
    let mut lin: Vec<[f64; 3]> = out
        .image
        .pixels
        .iter()
        .map(|p| p.map(|v| v * plan.gain))
        .collect();
    if let Some([x0, y0, s, _]) = plan.card {
        for y in y0..y0 + s {
            for x in x0..x0 + s {
                lin[y * w as usize + x] = plan.card_radiance.map(|v| v * plan.gain);
            }
        }
    }
    for ([x0, y0, pw, ph], radiance) in &plan.chart {
        for y in *y0..y0 + ph {
            for x in *x0..x0 + pw {
                lin[y * w as usize + x] = radiance.map(|v| v * plan.gain);
            }
        }
    }
    if let Some(pl) = case.photo_like {
        let k = 2f64.powf(pl.ev);
        for p in &mut lin {
            for c in 0..3 {
                p[c] *= k * pl.white_balance[c];
            }
        }
    }
    let tone = case.photo_like.map_or(Tone::Srgb, |pl| pl.tone);
    if case.noise {
        for p in &mut lin {
            for v in p.iter_mut() {
                let s = (v.max(0.0) / FULL_WELL + READ_NOISE * READ_NOISE).sqrt();
                *v = (*v + s * gauss(&mut rng)).max(0.0);
            }
        }
    }
    let img = match case.format {
        Format::Exr => {
            let mut b = image::Rgb32FImage::new(w, h);
            for (i, px) in b.pixels_mut().enumerate() {
                *px = image::Rgb(lin[i].map(|v| v as f32));
            }
            image::DynamicImage::ImageRgb32F(b)
        }
        _ => {
            let mut b = image::RgbImage::new(w, h);
            for (i, px) in b.pixels_mut().enumerate() {
                *px = image::Rgb(lin[i].map(|v| {
                    let code = match tone {
                        Tone::Srgb => linear_to_srgb(v),
                        Tone::Filmic => filmic(v),
                    };
                    (code * 255.0).round() as u8
                }));
            }
            image::DynamicImage::ImageRgb8(b)
        }
    };
    match case.format {
        Format::Png => melanin_fitting::photo::save_atomic(path, &img, image::ImageFormat::Png),
        Format::Exr => melanin_fitting::photo::save_atomic(path, &img, image::ImageFormat::OpenExr),
        Format::Jpeg(q) => melanin_render::atomic_file::replace_with(path, |tmp| {
            let f = std::fs::File::create(tmp).map_err(|e| e.to_string())?;
            let mut wr = std::io::BufWriter::new(f);
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut wr, q)
                .encode_image(&img)
                .map_err(|e| e.to_string())?;
            std::io::Write::flush(&mut wr).map_err(|e| e.to_string())
        }),
    }
}

/// Pixel centroid of the region's hair pixels with t in [lo, hi].
fn centroid(out: &RenderOutput, r: usize, lo: f64, hi: f64) -> Option<[f64; 2]> {
    let w = out.image.width as usize;
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0usize);
    for (i, (&t, reg)) in out.t.iter().zip(&out.region).enumerate() {
        if *reg == Some(r) && out.coverage[i] >= 0.5 && t >= lo && t <= hi {
            sx += (i % w) as f64 + 0.5;
            sy += (i / w) as f64 + 0.5;
            n += 1;
        }
    }
    (n > 0).then(|| [sx / n as f64, sy / n as f64])
}

/// The fit spec regions a user would draw, from the AOVs: on a one-region swatch a rectangle
/// inside its hair, on a two-region swatch painted masks (eroded by a pixel) inside the inset
/// rectangle of all the hair, on the head a painted mask.
fn spec_regions(case: &Case, out: &RenderOutput, dir: &Path) -> Result<Vec<Value>, String> {
    let w = out.image.width as usize;
    let h = out.image.height as usize;
    let mut regions = Vec::new();
    let mut mask_img: Option<image::RgbImage> = None;
    // The crop a user draws on a swatch: the hair's bounding box inset by 12% of its width and
    // 5% of its height, which keeps the sparse outer edge (fewer fibres behind, hence less
    // shadowed than the dense interior the occlusion law describes; README "Known limits") out.
    // One region: that rectangle of its own hair. Several: the painted masks inside the
    // rectangle of all the hair (the swatch's outer edge is the same for every region).
    let inset_box = |sel: &dyn Fn(usize) -> bool| -> Option<[usize; 4]> {
        let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0, 0);
        for i in (0..w * h).filter(|&i| sel(i)) {
            let (x, y) = (i % w, i / w);
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        if x1 <= x0 || y1 <= y0 {
            return None;
        }
        let (bw, bh) = ((x1 - x0 + 1) as f64, (y1 - y0 + 1) as f64);
        let (mx, my) = ((0.12 * bw).round() as usize, (0.05 * bh).round() as usize);
        Some([x0 + mx, y0 + my, x1 + 1 - x0 - 2 * mx, y1 + 1 - y0 - 2 * my])
    };
    let all_hair = inset_box(&|i: usize| out.region[i].is_some() && out.coverage[i] >= 0.5);
    for (r, reg) in case.regions.iter().enumerate() {
        let root =
            centroid(out, r, 0.0, 0.06).ok_or(format!("region {}: no root pixels", reg.name))?;
        let tip =
            centroid(out, r, 0.94, 1.0).ok_or(format!("region {}: no tip pixels", reg.name))?;
        let mut v = json!({"name": reg.name, "root": root, "tip": tip});
        let sel = |i: usize| out.region[i] == Some(r) && out.coverage[i] >= 0.5;
        // One region: a rectangle inside its pixels' bounding box, as a user would draw it.
        // Several: a painted mask, because the strays of one region reach into the other's
        // bounding box (two_regions: half of the left box was right-region hair).
        match case.hair {
            Hair::Swatch { .. } if case.regions.len() == 1 => {
                let b = inset_box(&sel).ok_or(format!("region {}: no pixels", reg.name))?;
                v["rects"] = json!([b]);
            }
            _ => {
                let m = mask_img.get_or_insert_with(|| image::RgbImage::new(w as u32, h as u32));
                let colour = if r == 0 { [255u8, 0, 0] } else { [0, 0, 255] };
                // Swatches: only inside the inset rectangle of all the hair (above).
                let in_box = |i: usize| match (&case.hair, all_hair) {
                    (Hair::Swatch { .. }, Some([bx, by, bw, bh])) => {
                        (bx..bx + bw).contains(&(i % w)) && (by..by + bh).contains(&(i / w))
                    }
                    _ => true,
                };
                let strong =
                    |i: usize| out.region[i] == Some(r) && out.coverage[i] >= 0.75 && in_box(i);
                for y in 1..h - 1 {
                    for x in 1..w - 1 {
                        let i = y * w + x;
                        if strong(i)
                            && strong(i - 1)
                            && strong(i + 1)
                            && strong(i - w)
                            && strong(i + w)
                        {
                            m.put_pixel(x as u32, y as u32, image::Rgb(colour));
                        }
                    }
                }
                v["mask"] = json!("mask.png");
                v["color"] = json!(format!(
                    "#{:02x}{:02x}{:02x}",
                    colour[0], colour[1], colour[2]
                ));
            }
        }
        regions.push(v);
    }
    if let Some(m) = mask_img {
        melanin_fitting::photo::save_atomic(
            &dir.join("mask.png"),
            &image::DynamicImage::ImageRgb8(m),
            image::ImageFormat::Png,
        )?;
    }
    Ok(regions)
}

pub use melanin_fitting::result::write_json_atomic;

/// Writes a suite report (JSON) atomically.
pub fn write_report(report: &SuiteReport, path: &Path) -> Result<(), String> {
    write_json_atomic(path, report)
}

/// A case's scene, render and photo, and the fit spec a user would write for it.
pub struct CasePhoto {
    pub scene: SceneFile,
    /// The clean render (linear radiance) with its AOVs.
    pub render: RenderOutput,
    pub render_seconds: f64,
    /// Photo value per unit radiance, and the exposure the spec gives (gain x irradiance).
    pub gain: f64,
    pub exposure_true: f64,
    pub card: Option<[usize; 4]>,
    pub photo_path: PathBuf,
    pub spec_path: PathBuf,
    /// The spec's JSON (written to `spec_path`).
    pub spec_json: Value,
}

/// Renders a case and writes its photo and fit spec in `dir` (created).
pub fn prepare_case(case: &Case, dir: &Path, data_dir: &Path) -> Result<CasePhoto, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let scene = scene_json(case, data_dir, &case.regions)?;
    if scene.get("scalp").is_some() {
        write_scalp_texture(&dir.join("scalp.png"))?;
    }
    let scene_path = dir.join("scene.json");
    write_json_atomic(&scene_path, &scene)?;
    let t = Instant::now();
    let (sf, out) = render_scene(&scene_path)?;
    let render_seconds = t.elapsed().as_secs_f64();

    let plan = plan_photo(case, &out)?;
    let photo_path = dir.join(format!("photo.{}", case.format.ext()));
    write_photo(case, &out, &plan, &photo_path)?;

    let exposure_true = plan.gain * case.irradiance;
    let exposure = match case.exposure {
        ExposureKind::Value => json!({"value": exposure_true}),
        ExposureKind::Card => {
            json!({"reference": {"rect": plan.card.expect("card placed"), "albedo": CARD_ALBEDO}})
        }
        ExposureKind::Auto => json!("auto"),
    };
    let exposure = if plan.chart.is_empty() {
        exposure
    } else {
        let rects: Vec<[usize; 4]> = plan.chart.iter().map(|c| c.0).collect();
        json!({"chart": {"kind": "colorchecker24", "patches": rects}})
    };
    let light = if case.light_auto {
        json!("auto")
    } else {
        json!({"direction": case.light})
    };
    let mut spec_json = json!({
        "photo": photo_path.file_name().and_then(|n| n.to_str()).unwrap_or("photo"),
        "light": light,
        "exposure": exposure,
        "regions": spec_regions(case, &out, dir)?,
        "knots": case.knots,
    });
    if !plan.chart.is_empty() {
        spec_json["photo_encoding"] = json!("chart");
    }
    let mut model = serde_json::Map::new();
    if case.ambient_known {
        model.insert("ambient".into(), json!(case.ambient));
    }
    // The swatches hang free in a uniform environment, which also lights them through the hair from
    // behind (docs/reference.md, "Ambient" of the fitter): what a user states for such a photo. The
    // fitter then uses its calibrated count of fibres behind (spec::BEHIND_FIBRES).
    if matches!(case.hair, Hair::Swatch { .. }) && case.ambient > 0.0 {
        model.insert("ambient_behind".into(), json!(true));
    }
    if !model.is_empty() {
        spec_json["model"] = Value::Object(model);
    }
    let spec_path = dir.join("spec.json");
    write_json_atomic(&spec_path, &spec_json)?;
    Ok(CasePhoto {
        scene: sf,
        render: out,
        render_seconds,
        gain: plan.gain,
        exposure_true,
        card: plan.card,
        photo_path,
        spec_path,
        spec_json,
    })
}

/// Runs one case in `dir` (created). Errors are failures of the machinery (a render or a
/// file), not of the fit's accuracy, which the report carries.
pub fn run_case(
    case: &Case,
    suite: Suite,
    dir: &Path,
    data_dir: &Path,
    physics: &Arc<RenderPhysics>,
) -> Result<CaseReport, String> {
    let cp = prepare_case(case, dir, data_dir)?;
    let (sf, out, render_seconds, exposure_true, spec_path) = (
        &cp.scene,
        &cp.render,
        cp.render_seconds,
        cp.exposure_true,
        &cp.spec_path,
    );
    let l = glam::DVec3::from_array(case.light).normalize();
    // The fitter refusing the spec or the photo is a failed case, not a broken suite.
    let fitted = FitSpec::from_file(spec_path, None)
        .map_err(|e| e.to_string())
        .and_then(|spec| {
            let photo = melanin_fitting::fit::open_photo(&spec).map_err(|e| e.to_string())?;
            let state = fit_with_deadline(spec, photo.clone(), physics.clone(), FIT_TIMEOUT)?;
            Ok((photo, state))
        });
    let (photo, state) = match fitted {
        Ok(v) => v,
        Err(e) => {
            return Ok(CaseReport {
                name: case.name.into(),
                what: case.what.into(),
                pass: false,
                failures: vec![format!("the fit failed: {e}")],
                expected_failure: case.expected_failure.map(String::from),
                regions: Vec::new(),
                delta_e00_fit: f64::NAN,
                delta_e00_rerender: None,
                render_seconds,
                fit_seconds: f64::NAN,
                rerender_seconds: None,
                exposure_true,
                exposure_fit: [f64::NAN; 3],
                exposure_source: String::new(),
                light_true: l.to_array(),
                light_fit: [f64::NAN; 3],
                photo: photo_label(case),
                warnings: Vec::new(),
            })
        }
    };
    let quality = compare::quality(&state, &photo);
    let doc = melanin_fitting::result::to_json(&state, &quality);
    melanin_fitting::result::write_json(&doc, &dir.join("fit.json"))?;

    let mut failures = Vec::new();
    let regions: Vec<RegionReport> = case
        .regions
        .iter()
        .zip(&state.regions)
        .map(|(truth, fit)| judge(truth, fit, case.knots, !case.ambient_known, &mut failures))
        .collect();

    let (delta_e00_rerender, rerender_seconds) = if suite == Suite::Full {
        let t = Instant::now();
        let de = rerender_delta_e(sf, &state, out, cp.gain)?;
        (Some(de), Some(t.elapsed().as_secs_f64()))
    } else {
        (None, None)
    };
    Ok(CaseReport {
        name: case.name.into(),
        what: case.what.into(),
        pass: failures.is_empty(),
        failures,
        expected_failure: case.expected_failure.map(String::from),
        regions,
        delta_e00_fit: quality.delta_e00_per_pixel_mean,
        delta_e00_rerender,
        render_seconds,
        fit_seconds: state.seconds,
        rerender_seconds,
        exposure_true,
        exposure_fit: state.physical.exposure,
        exposure_source: state.exposure_source.into(),
        light_true: l.to_array(),
        light_fit: state.light_dir.to_array(),
        photo: photo_label(case),
        warnings: state.warnings.clone(),
    })
}

fn photo_label(case: &Case) -> String {
    format!(
        "{} {}x{} {} spp{}",
        case.format.label(),
        case.size,
        case.size,
        case.spp,
        if case.noise { " + noise" } else { "" }
    )
}

/// Seconds a case's fit may take before the suite records it as failed and moves on.
pub const FIT_TIMEOUT: f64 = 180.0;

/// Runs the fit on its own thread and waits at most `timeout` seconds. A fit that does not
/// finish is abandoned (its thread runs on until the process ends) and reported as an error.
fn fit_with_deadline(
    spec: FitSpec,
    photo: Photo,
    physics: Arc<RenderPhysics>,
    timeout: f64,
) -> Result<FitState, String> {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let r = run_fit(
            &spec,
            &photo,
            physics.as_ref(),
            SurrogateConfig::default(),
            &mut |_| {},
        )
        .map_err(|e| e.to_string());
        let _ = tx.send(r);
    });
    match rx.recv_timeout(std::time::Duration::from_secs_f64(timeout)) {
        Ok(r) => r,
        Err(std::sync::mpsc::RecvTimeoutError::Timeout) => Err(format!(
            "the fit did not finish within {timeout:.0} s (abandoned)"
        )),
        Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => Err("the fit panicked".into()),
    }
}

/// Compares one region's fit with its truth (module doc, tolerances); appends failures.
///
/// `honesty_only`: the photo cannot pin this case's light (unknown ambient): every observed knot
/// is judged by the dark-hair rule (truth within [`DARK_SIGMAS`] std), none by the tolerance.
fn judge(
    truth: &RegionMelanin,
    fit: &melanin_fitting::fit::RegionResult,
    knots: usize,
    honesty_only: bool,
    failures: &mut Vec<String>,
) -> RegionReport {
    let kt = fit.knots_t.clone();
    let true_e: Vec<f64> = kt.iter().map(|&t| truth.rho(t).0).collect();
    let true_p: Vec<f64> = kt.iter().map(|&t| truth.rho(t).1).collect();
    let (t0, t1) = (fit.t_min.clamp(0.0, 1.0), fit.t_max.clamp(0.0, 1.0));
    // Dense samples of the observed t-range.
    const N: usize = 65;
    let ts: Vec<f64> = (0..N)
        .map(|i| t0 + (t1 - t0) * i as f64 / (N - 1) as f64)
        .collect();
    let body: Vec<f64> = ts
        .iter()
        .copied()
        .filter(|&t| shows_body(truth, t))
        .collect();
    let body_fraction = body.len() as f64 / N as f64;
    let name = &fit.name;
    let (metric, err_e, err_p) = if knots <= 1 {
        (
            "abs",
            (fit.rho_e[0] - true_e[0]).abs(),
            (fit.rho_p[0] - true_p[0]).abs(),
        )
    } else {
        let rms = |vals: &[f64], tr: &dyn Fn(f64) -> f64| -> f64 {
            if body.is_empty() {
                return f64::NAN;
            }
            (body
                .iter()
                .map(|&t| (knot_curve(vals, t) - tr(t)).powi(2))
                .sum::<f64>()
                / body.len() as f64)
                .sqrt()
        };
        (
            "rms",
            rms(&fit.rho_e, &|t| truth.rho(t).0),
            rms(&fit.rho_p, &|t| truth.rho(t).1),
        )
    };
    let mut undetermined = Vec::new();
    if !body.is_empty() && !honesty_only {
        let tol = if knots <= 1 { RHO_TOL } else { CURVE_RMS_TOL };
        let show_body_knot = knots > 1 || shows_body(truth, kt[0]);
        if show_body_knot {
            for (what, err, std) in [("rho_e", err_e, &fit.std_e), ("rho_p", err_p, &fit.std_p)] {
                if err <= tol {
                    continue;
                }
                // The fitter's own std over the observed knots (RMS for curves).
                let s = (std.iter().map(|v| v * v).sum::<f64>() / std.len().max(1) as f64).sqrt();
                // A std of 0.5 or more spans all of [0, 1] at 2 std: that is a failed fit of
                // body colour, not an honest "cannot tell".
                if s > tol && s < 0.5 && err <= DARK_SIGMAS * s {
                    undetermined.push(format!(
                        "{name}: {what} {metric} error {err:.3} > {tol} but within {DARK_SIGMAS} std ({s:.3}): the photo does not determine it to the tolerance, and the fit says so"
                    ));
                } else {
                    failures.push(format!(
                        "{name}: {what} {metric} error {err:.3} > {tol} (std {s:.3})"
                    ));
                }
            }
        }
    }
    // Dark knots: within the observed range (the fitter warns about the others) and dark.
    let h = if knots > 1 {
        0.5 / (knots - 1) as f64
    } else {
        0.5
    };
    let mut dark_z = f64::NAN;
    for k in 0..kt.len() {
        let inside = knots <= 1 || (kt[k] >= fit.t_min - h && kt[k] <= fit.t_max + h);
        if !inside || (!honesty_only && shows_body(truth, kt[k])) {
            continue;
        }
        for (what, f, tr, s) in [
            ("rho_e", fit.rho_e[k], true_e[k], fit.std_e[k]),
            ("rho_p", fit.rho_p[k], true_p[k], fit.std_p[k]),
        ] {
            let z = (f - tr).abs() / s.max(1e-12);
            dark_z = if dark_z.is_nan() { z } else { dark_z.max(z) };
            if z > DARK_SIGMAS {
                failures.push(format!("{name}: dark knot t {:.2}: {what} {f:.3} +- {s:.3}, truth {tr:.3} ({z:.1} std > {DARK_SIGMAS})", kt[k]));
            }
        }
    }
    RegionReport {
        name: name.clone(),
        knots_t: kt,
        true_e,
        true_p,
        fit_e: fit.rho_e.clone(),
        fit_p: fit.rho_p.clone(),
        std_e: fit.std_e.clone(),
        std_p: fit.std_p.clone(),
        t_range: [fit.t_min, fit.t_max],
        metric,
        err_e,
        err_p,
        dark_z,
        body_fraction,
        undetermined,
    }
}

/// The fitted melanin as scene curves (linear between knots; a constant for one knot).
pub fn fitted_melanin(state: &FitState) -> FitMelanin {
    let c = |t: &[f64], v: &[f64]| {
        if v.len() == 1 {
            Curve::Constant(v[0].clamp(0.0, 1.0))
        } else {
            Curve::Linear(
                t.iter()
                    .zip(v)
                    .map(|(&t, &v)| (t, v.clamp(0.0, 1.0)))
                    .collect(),
            )
        }
    };
    FitMelanin {
        regions: state
            .regions
            .iter()
            .map(|r| {
                (
                    r.name.clone(),
                    c(&r.knots_t, &r.rho_e),
                    c(&r.knots_t, &r.rho_p),
                )
            })
            .collect(),
    }
}

/// Mean Delta E00 over hair pixels (coverage >= 0.5) between the clean truth render and a
/// re-render with the fitted melanin (same geometry, samples and lights), both at the photo's
/// gain.
fn rerender_delta_e(
    sf: &SceneFile,
    state: &FitState,
    truth: &RenderOutput,
    gain: f64,
) -> Result<f64, String> {
    let mut sf2 = sf.clone();
    let _ = sf2.apply_fit(&fitted_melanin(state));
    let out = render_file(&sf2)?;
    Ok(image_delta_e(
        &truth.image.pixels,
        &out.image.pixels,
        &truth.coverage,
        gain,
    ))
}

/// Mean Delta E00 between two linear images over pixels with coverage >= 0.5, at `gain`;
/// NaN when the images or the coverage differ in size.
pub fn image_delta_e(a: &[[f64; 3]], b: &[[f64; 3]], coverage: &[f64], gain: f64) -> f64 {
    if a.len() != b.len() || a.len() != coverage.len() {
        return f64::NAN;
    }
    let (mut s, mut n) = (0.0, 0usize);
    for i in 0..a.len() {
        if coverage[i] >= 0.5 {
            s += compare::delta_e00(a[i].map(|v| v * gain), b[i].map(|v| v * gain));
            n += 1;
        }
    }
    if n == 0 {
        f64::NAN
    } else {
        s / n as f64
    }
}

/// The rows of the suite table: one per knot of each region (true and fitted values with std),
/// the errors, Delta E00 and times on the first row of a case.
fn table_cells(report: &SuiteReport) -> (Vec<&'static str>, Vec<Vec<String>>) {
    let head = vec![
        "case",
        "region",
        "t",
        "true rho_e",
        "fit rho_e",
        "true rho_p",
        "fit rho_p",
        "err e",
        "err p",
        "dE fit",
        "dE rerender",
        "render s",
        "fit s",
        "verdict",
    ];
    let mut rows = Vec::new();
    for c in &report.cases {
        let verdict = if c.pass {
            "pass".to_string()
        } else if c.expected_failure.is_some() {
            "expected failure".to_string()
        } else {
            "FAIL".to_string()
        };
        if c.regions.is_empty() {
            let mut r = vec![String::new(); head.len()];
            r[0] = c.name.clone();
            r[13] = verdict;
            rows.push(r);
            continue;
        }
        for (i, reg) in c.regions.iter().enumerate() {
            for k in 0..reg.knots_t.len() {
                let first = i == 0 && k == 0;
                let err = |v: f64| {
                    if v.is_nan() {
                        "dark".to_string()
                    } else {
                        format!("{v:.3} {}", reg.metric)
                    }
                };
                rows.push(vec![
                    if first { c.name.clone() } else { String::new() },
                    if k == 0 {
                        reg.name.clone()
                    } else {
                        String::new()
                    },
                    if reg.knots_t.len() > 1 {
                        format!("{:.2}", reg.knots_t[k])
                    } else {
                        "all".into()
                    },
                    format!("{:.3}", reg.true_e[k]),
                    format!("{:.3} +- {:.3}", reg.fit_e[k], reg.std_e[k]),
                    format!("{:.3}", reg.true_p[k]),
                    format!("{:.3} +- {:.3}", reg.fit_p[k], reg.std_p[k]),
                    if k == 0 {
                        err(reg.err_e)
                    } else {
                        String::new()
                    },
                    if k == 0 {
                        err(reg.err_p)
                    } else {
                        String::new()
                    },
                    if first {
                        format!("{:.2}", c.delta_e00_fit)
                    } else {
                        String::new()
                    },
                    if first {
                        c.delta_e00_rerender
                            .map_or("-".into(), |v| format!("{v:.2}"))
                    } else {
                        String::new()
                    },
                    if first {
                        format!("{:.1}", c.render_seconds)
                    } else {
                        String::new()
                    },
                    if first {
                        format!("{:.2}", c.fit_seconds)
                    } else {
                        String::new()
                    },
                    if first {
                        verdict.clone()
                    } else {
                        String::new()
                    },
                ]);
            }
        }
    }
    (head, rows)
}

/// Failures, notes and the summary line (what `--quiet` prints).
pub fn summary(report: &SuiteReport) -> String {
    let mut s = String::new();
    for c in report.cases.iter().filter(|c| !c.pass) {
        s += &format!(
            "{} {}: {}{}\n",
            if c.expected_failure.is_some() {
                "expected failure"
            } else {
                "FAIL"
            },
            c.name,
            c.failures.join("; "),
            c.expected_failure
                .as_ref()
                .map_or(String::new(), |w| format!(" ({w})"))
        );
    }
    for c in &report.cases {
        for r in &c.regions {
            for u in &r.undetermined {
                s += &format!("undetermined {}: {u}\n", c.name);
            }
            if r.std_e.iter().chain(&r.std_p).any(|&v| 2.0 * v >= 1.0) {
                s += &format!("note: {} region {}: a std of 0.5 or more says nothing (2 std spans all of [0, 1]): the dark-hair check passes trivially there\n", c.name, r.name);
            }
        }
    }
    for f in &report.suite_failures {
        s += &format!("SUITE FAIL: {f}\n");
    }
    s += &format!(
        "{} passed, {} failed{} of {} ({} suite, {:.1} s; fitter physics table {:.2} s once)\n",
        report.passed,
        report.failed,
        if report.expected_failures > 0 {
            format!(", {} expected failures", report.expected_failures)
        } else {
            String::new()
        },
        report.cases.len(),
        if report.suite == Suite::Quick {
            "quick"
        } else {
            "full"
        },
        report.total_seconds,
        report.physics_seconds
    );
    s
}

/// The table of a suite (plain text, aligned columns), failures and notes below it.
pub fn table(report: &SuiteReport) -> String {
    let (head, rows) = table_cells(report);
    let mut w: Vec<usize> = head.iter().map(|h| h.len()).collect();
    for r in &rows {
        for (i, c) in r.iter().enumerate() {
            w[i] = w[i].max(c.chars().count());
        }
    }
    let line = |cells: Vec<String>| -> String {
        let mut l = String::new();
        for (i, c) in cells.iter().enumerate() {
            let pad = w[i] - c.chars().count();
            // Numbers right-aligned, names left-aligned.
            if i <= 1 || i == cells.len() - 1 {
                l += &format!("{c}{}  ", " ".repeat(pad));
            } else {
                l += &format!("{}{c}  ", " ".repeat(pad));
            }
        }
        l.trim_end().to_string() + "\n"
    };
    let mut s = line(head.iter().map(|h| h.to_string()).collect());
    for r in rows {
        s += &line(r);
    }
    s + &summary(report)
}

/// The same table in Markdown (for the README).
pub fn table_markdown(report: &SuiteReport) -> String {
    let (head, rows) = table_cells(report);
    let mut s = format!(
        "| {} |\n|{}|\n",
        head.join(" | "),
        head.iter().map(|_| "---").collect::<Vec<_>>().join("|")
    );
    for r in rows {
        s += &format!("| {} |\n", r.join(" | "));
    }
    s + "\n"
        + &summary(report)
            .lines()
            .map(|l| format!("{l}  \n"))
            .collect::<String>()
}

#[cfg(test)]
mod tests {

    #[test]
    fn filmic_curve_is_monotone_and_s_shaped() {
        assert_eq!(filmic(0.0), 0.0);
        assert_eq!(filmic(f64::NAN), 0.0);
        assert!((filmic(0.18) - 0.6238).abs() < 1e-3, "{}", filmic(0.18));
        assert_eq!(filmic(0.18 * 2f64.powi(6)), 1.0);
        let mut last = 0.0;
        for i in 1..=400 {
            let v = filmic(0.001 * 1.02f64.powi(i));
            assert!(v >= last);
            last = v;
        }
        // S-shaped in log2: steeper at mid grey than near either end.
        let slope = |x: f64| filmic(x * 1.1) - filmic(x);
        assert!(slope(0.18) > slope(0.18 / 64.0) && slope(0.18) > slope(0.18 * 16.0));
    }

    use super::*;

    #[test]
    fn body_colour_limit_separates_brown_from_black() {
        let r = |e, p| RegionMelanin::constant("x", e, p);
        assert!(shows_body(&r(0.20, 0.10), 0.5));
        assert!(
            shows_body(&r(0.07, 0.32), 0.5),
            "red hair shows body colour in red"
        );
        assert!(!shows_body(&r(0.32, 0.06), 0.5));
        assert!(!shows_body(&r(0.49, 0.02), 0.5));
    }

    #[test]
    fn judge_flags_errors_beyond_tolerance_and_dark_outside_two_std() {
        let fit = |e: f64, p: f64, se: f64| melanin_fitting::fit::RegionResult {
            name: "hair".into(),
            knots_t: vec![0.0],
            rho_e: vec![e],
            rho_p: vec![p],
            std_e: vec![se],
            std_p: vec![se],
            pixels: 1000,
            clipped: 0,
            t_min: 0.05,
            t_max: 0.95,
        };
        let brown = RegionMelanin::constant("hair", 0.20, 0.10);
        let mut f = Vec::new();
        let r = judge(&brown, &fit(0.215, 0.09, 0.01), 1, false, &mut f);
        assert!(f.is_empty(), "{f:?}");
        assert!((r.err_e - 0.015).abs() < 1e-12);
        judge(&brown, &fit(0.225, 0.10, 0.01), 1, false, &mut f);
        assert_eq!(f.len(), 1, "{f:?}");
        // Dark: 0.40 +- 0.06 against 0.49 is 1.5 std (pass); +- 0.03 is 3 std (fail).
        let black = RegionMelanin::constant("hair", 0.49, 0.02);
        let mut f = Vec::new();
        judge(&black, &fit(0.40, 0.02, 0.06), 1, false, &mut f);
        assert!(f.is_empty(), "{f:?}");
        judge(&black, &fit(0.40, 0.02, 0.03), 1, false, &mut f);
        assert_eq!(f.len(), 1, "{f:?}");
        // Body colour missed by 0.04: a failure when the fit claims std 0.01, "undetermined"
        // (not a failure) when it reports std 0.03 (0.04 < 2 x 0.03), a failure again at 0.019.
        let mut f = Vec::new();
        let r = judge(&brown, &fit(0.24, 0.10, 0.01), 1, false, &mut f);
        assert_eq!((f.len(), r.undetermined.len()), (1, 0), "{f:?}");
        let mut f = Vec::new();
        let r = judge(&brown, &fit(0.24, 0.10, 0.03), 1, false, &mut f);
        assert_eq!((f.len(), r.undetermined.len()), (0, 1), "{f:?}");
        let mut f = Vec::new();
        judge(&brown, &fit(0.24, 0.10, 0.019), 1, false, &mut f);
        assert_eq!(f.len(), 1, "{f:?}");
        // A body-colour std of 0.5 or more is no information: a failure, not "undetermined".
        let mut f = Vec::new();
        judge(&brown, &fit(0.60, 0.10, 0.6), 1, false, &mut f);
        assert_eq!(f.len(), 1, "{f:?}");
        // Unknown ambient: body colour is judged by 2 std only.
        let mut f = Vec::new();
        judge(&brown, &fit(0.24, 0.13, 0.03), 1, true, &mut f);
        assert!(f.is_empty(), "{f:?}");
        judge(&brown, &fit(0.30, 0.10, 0.03), 1, true, &mut f);
        assert_eq!(f.len(), 1, "{f:?}");
    }

    #[test]
    fn curve_rms_uses_only_the_observed_body_colour_range() {
        // Truth 0.2 -> 0.0; a fit exact at t in [0, 0.5] but observed only there.
        let truth = RegionMelanin {
            name: "hair".into(),
            eumelanin: Curve::Linear(vec![(0.0, 0.2), (1.0, 0.0)]),
            pheomelanin: Curve::Constant(0.05),
            jitter: 0.0,
        };
        let fit = melanin_fitting::fit::RegionResult {
            name: "hair".into(),
            knots_t: vec![0.0, 0.5, 1.0],
            rho_e: vec![0.2, 0.1, 0.5],
            rho_p: vec![0.05, 0.05, 0.05],
            std_e: vec![0.01; 3],
            std_p: vec![0.01; 3],
            pixels: 1000,
            clipped: 0,
            t_min: 0.0,
            t_max: 0.5,
        };
        let mut f = Vec::new();
        let r = judge(&truth, &fit, 3, false, &mut f);
        assert!(r.err_e < 1e-9 && f.is_empty(), "{} {f:?}", r.err_e);
        let fit = melanin_fitting::fit::RegionResult { t_max: 1.0, ..fit };
        let r = judge(&truth, &fit, 3, false, &mut f);
        assert!(r.err_e > 0.1 && !f.is_empty());
    }

    #[test]
    fn snap_keeps_two_digits() {
        assert_eq!(snap2(3.456), 3.5);
        assert!((snap2(0.01234) - 0.012).abs() < 1e-15);
        assert_eq!(snap2(123.0), 120.0);
    }
    fn report_with(name: &str, true_e: f64, std_e: f64) -> CaseReport {
        CaseReport {
            name: name.into(),
            what: String::new(),
            pass: true,
            failures: vec![],
            expected_failure: None,
            regions: vec![RegionReport {
                name: "hair".into(),
                knots_t: vec![0.0],
                true_e: vec![true_e],
                true_p: vec![0.05],
                fit_e: vec![true_e],
                fit_p: vec![0.05],
                std_e: vec![std_e],
                std_p: vec![0.01],
                t_range: [0.0, 1.0],
                metric: "abs",
                err_e: 0.0,
                err_p: 0.0,
                dark_z: f64::NAN,
                body_fraction: 1.0,
                undetermined: Vec::new(),
            }],
            delta_e00_fit: 0.0,
            delta_e00_rerender: None,
            render_seconds: 0.0,
            fit_seconds: 0.0,
            rerender_seconds: None,
            exposure_true: 1.0,
            exposure_fit: [1.0; 3],
            exposure_source: String::new(),
            light_true: [0.0, 0.0, 1.0],
            light_fit: [0.0, 0.0, 1.0],
            photo: String::new(),
            warnings: vec![],
        }
    }

    #[test]
    fn std_ladder_requires_std_to_grow_with_darkness() {
        let all = cases(Suite::Full);
        let pick: Vec<Case> = ["blonde", "brown", "black", "red"]
            .iter()
            .map(|n| all.iter().find(|c| c.name == *n).unwrap().clone())
            .collect();
        let good = vec![
            report_with("blonde", 0.08, 0.01),
            report_with("brown", 0.2, 0.03),
            report_with("black", 0.49, 0.3),
            report_with("red", 0.07, 0.5),
        ];
        assert!(
            std_ladder(&pick, &good).is_empty(),
            "red is not on the ladder"
        );
        let bad = vec![
            report_with("blonde", 0.08, 0.01),
            report_with("brown", 0.2, 0.05),
            report_with("black", 0.49, 0.02),
            report_with("red", 0.07, 0.5),
        ];
        let f = std_ladder(&pick, &bad);
        assert_eq!(f.len(), 1, "{f:?}");
        assert!(f[0].contains("black"), "{f:?}");
    }
}
