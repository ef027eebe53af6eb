//! The suites' cases: the hair, photo format, exposure and tone of each synthetic photo, and
//! the lists of the quick, full and photo-like suites.
use super::*;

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
    type Err = EvalError;
    /// "quick" or "full"; any other name is [`EvalError::Input`].
    fn from_str(s: &str) -> Result<Suite, EvalError> {
        match s {
            "quick" => Ok(Suite::Quick),
            "full" => Ok(Suite::Full),
            _ => Err(EvalError::Input(format!(
                "suite must be \"quick\" or \"full\", got \"{s}\""
            ))),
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
    pub(super) fn ext(self) -> &'static str {
        match self {
            Format::Png => "png",
            Format::Jpeg(_) => "jpg",
            Format::Exr => "exr",
        }
    }
    pub(super) fn label(self) -> String {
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
#[allow(clippy::neg_cmp_op_on_partial_ord)] // `!(a > b)` is true for NaN too, on purpose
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

pub(super) fn region(name: &str, e: Curve, p: Curve, jitter: f64) -> RegionMelanin {
    RegionMelanin {
        name: name.into(),
        eumelanin: e,
        pheomelanin: p,
        jitter,
    }
}

pub(super) fn constant(name: &str, e: f64, p: f64) -> RegionMelanin {
    region(name, Curve::Constant(e), Curve::Constant(p), 0.1)
}

/// The default light: upper right, in front of the hair (camera space).
pub const LIGHT_FRONT: [f64; 3] = [0.3, 0.5, 0.81];

pub(super) fn base(
    name: &'static str,
    what: &'static str,
    regions: Vec<RegionMelanin>,
    full: bool,
) -> Case {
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
pub(super) fn photo_case(
    name: &'static str,
    what: &'static str,
    regions: Vec<RegionMelanin>,
    pl: PhotoLike,
) -> Case {
    Case {
        format: Format::Jpeg(85),
        ambient_known: false,
        exposure: ExposureKind::Auto,
        photo_like: Some(pl),
        ..base(name, what, regions, true)
    }
}

/// A photo-like case's camera: the suite's sky (8 % of the key from each of its directions)
/// through the Filmic-like curve, at an EV offset and white balance, with a chart or none.
fn filmic_photo(ev: f64, white_balance: [f64; 3], chart: bool) -> PhotoLike {
    PhotoLike {
        sky: 0.08,
        tone: Tone::Filmic,
        ev,
        white_balance,
        chart,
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
            vec![constant("hair", 0.20, 0.10)],
            filmic_photo(0.0, [1.0; 3], true),
        ),
        photo_case(
            "photo_chart_warm",
            "blonde, environment + sun, Filmic-like, +1 EV, warm white balance, chart, jpeg 85",
            vec![constant("hair", 0.08, 0.05)],
            filmic_photo(1.0, [1.15, 1.0, 0.8], true),
        ),
        photo_case(
            "photo_chart_dark",
            "dark brown, environment + sun, Filmic-like, -1 EV, chart, jpeg 85",
            vec![constant("hair", 0.32, 0.06)],
            filmic_photo(-1.0, [1.0; 3], true),
        ),
        photo_case(
            "photo_chart_cool",
            "light brown, environment + sun, Filmic-like, cool white balance, chart, jpeg 85",
            vec![constant("hair", 0.14, 0.06)],
            filmic_photo(0.0, [0.85, 1.0, 1.2], true),
        ),
        photo_case(
            "photo_chart_red",
            "red, environment + sun, Filmic-like, +0.5 EV, chart, jpeg 85",
            vec![constant("hair", 0.07, 0.32)],
            filmic_photo(0.5, [1.0; 3], true),
        ),
        Case {
            knots: 3,
            ..photo_case(
                "photo_chart_ombre",
                "ombre rho_e 0.22 -> 0.04, 3 knots, environment + sun, Filmic-like, chart, jpeg 85",
                vec![region(
                    "hair",
                    lin(&[(0.0, 0.22), (1.0, 0.04)]),
                    Curve::Constant(0.06),
                    0.1,
                )],
                filmic_photo(0.0, [1.0; 3], true),
            )
        },
        photo_case(
            "photo_no_reference",
            "brown, environment + sun, Filmic-like, -1 EV, no reference (judged: 2 std)",
            vec![constant("hair", 0.20, 0.10)],
            filmic_photo(-1.0, [1.0; 3], false),
        ),
    ]
}
