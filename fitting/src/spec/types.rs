//! The spec's types: its error, light, exposure, model options, regions and photo encoding.
use super::*;

/// A spec error: the message names the key, region or file at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct SpecError(pub String);

pub(super) fn err<T>(msg: impl Into<String>) -> Result<T, SpecError> {
    Err(SpecError(msg.into()))
}

/// The light of the photo.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Light {
    /// A distant light; unit vector from the hair toward the light, camera space.
    Direction(DVec3),
    /// A light at the camera (direction +z in camera space).
    Flash,
    /// Unknown: the fitter searches the direction too.
    Auto,
}

impl Light {
    /// The fixed direction, if any.
    pub fn direction(&self) -> Option<DVec3> {
        match self {
            Light::Direction(d) => Some(*d),
            Light::Flash => Some(DVec3::Z),
            Light::Auto => None,
        }
    }
}

/// How the exposure is known.
#[derive(Clone, Debug, PartialEq)]
pub enum Exposure {
    /// pixel = E x radiance, where the radiance is that of the hair under a light of unit
    /// irradiance (so E includes the light's irradiance and the camera's exposure).
    Value(f64),
    /// A diffuse patch of known albedo facing the camera, lit by the same light (and ambient):
    /// gives exposure and white balance. Rect in pixels [x, y, w, h].
    Reference { rect: [usize; 4], albedo: f64 },
    /// A colour chart facing the camera, lit like a reference patch: gives exposure and white
    /// balance from all its patches (and the camera response, with `photo_encoding` "chart").
    Chart(Chart),
    /// From the colourless R highlight of the hair itself (warned when there is none).
    Auto,
}

/// Depth of the hair volume: the mean number of fibres between a visible point and the light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Depth {
    /// The occlusion law `surrogate::occlusion_depth` of the light's direction relative to
    /// each strand direction (DEFAULT_DEPTH at the calibration direction).
    Auto,
    /// The same number of fibres for every strand direction.
    Fixed(f64),
    /// The law scaled by one fitted factor (its start and prior centre: 1).
    Fit,
}

/// Scale of the model's R lobe (1 = as modelled).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Specular {
    Fixed(f64),
    Fit,
}

/// Ambient radiance over the light's irradiance (W / E).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Ambient {
    Fixed(f64),
    Fit,
}

/// A model quantity that is given or fitted (with its prior).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Given<T> {
    Fixed(T),
    Fit,
}

/// Options of the pixel model (key `model`, all optional).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelOptions {
    /// Standard deviation of the unseen tilt of the strands out of the image plane, radians.
    pub tilt_spread: f64,
    /// Depth of the hair volume (see [`Depth`]).
    pub depth: Depth,
    /// Ambient level (see [`Ambient`]).
    pub ambient: Ambient,
    /// Scale of the R lobe (see [`Specular`]).
    pub specular: Specular,
    /// Fibres between a visible point and the environment straight behind the hair (key
    /// `model.ambient_behind`): 0 (default, `false`): nothing lights the hair from behind (a
    /// head, a dark backdrop); `true`: [`BEHIND_FIBRES`], a swatch hanging free in the
    /// environment; a number: that count.
    pub behind_fibres: f64,
    /// Colour of the ambient relative to the key light, green 1 (key `model.ambient_tint`).
    pub ambient_tint: Given<[f64; 3]>,
    /// Front share of the ambient, 0 uniform, 1 a cosine lobe around the view (key
    /// `model.ambient_front`).
    pub ambient_front: Given<f64>,
    /// Up term of the ambient along camera +y (key `model.ambient_up`).
    pub ambient_up: Given<f64>,
}

/// Default spread of the out-of-plane tilt: 6 degrees, the rms slope of gently wavy hair lying
/// on a head or a swatch (depth waves of 0.1-0.35 mm amplitude over 5-12 mm, as in the Cycles
/// swatches and the strand generator, have an rms slope of about 6.6 degrees).
pub const DEFAULT_TILT_SPREAD_DEG: f64 = 6.0;

/// Depth of the hair volume: mean fibres between a visible point and the light at the
/// calibration direction `surrogate::DEPTH_REFERENCE` (the light of data/swatch.json, 31.4 deg
/// off the view), measured there by shadow rays from the surface point the camera ray entered:
/// 0.343 (`cargo run --release -p melanin-fitting --example occlusion -- data/swatch.json
/// 82,25,92,205`, line "scene light"; fitting/examples/depth_calibration.rs gives 0.342 on the
/// same scene, with P(n) = 0.78, 0.146, 0.045, 0.018, ...). Other directions follow
/// `surrogate::occlusion_depth`. 0.75 when the shadow rays started at the fibre axis.
pub const DEFAULT_DEPTH: f64 = 0.34;

/// Fibres straight behind a visible point of a free-hanging swatch (`model.ambient_behind`
/// true): 12.4 on the calibration swatch data/swatch.json (2000 strands; quartiles 10 / 12 /
/// 15), by shadow rays from the surface point the camera ray entered (`cargo run --release -p
/// melanin-fitting --example occlusion -- data/swatch.json 82,25,92,205`, section "behind the
/// hair"). Other directions behind: `surrogate::behind_depth`.
pub const BEHIND_FIBRES: f64 = 12.4;

impl Default for ModelOptions {
    fn default() -> Self {
        ModelOptions {
            tilt_spread: DEFAULT_TILT_SPREAD_DEG.to_radians(),
            depth: Depth::Auto,
            ambient: Ambient::Fit,
            specular: Specular::Fit,
            behind_fibres: 0.0,
            ambient_tint: Given::Fixed([1.0; 3]),
            ambient_front: Given::Fixed(0.0),
            ambient_up: Given::Fixed(0.0),
        }
    }
}

/// Which pixels a region covers.
#[derive(Clone, Debug, PartialEq)]
pub enum Area {
    /// Rectangles [x, y, w, h] in pixels.
    Rects(Vec<[usize; 4]>),
    /// A colour-coded mask image of the photo's size; the pixels of exactly this colour.
    Mask { path: PathBuf, color: [u8; 3] },
}

/// One scalp region of the spec.
#[derive(Clone, Debug, PartialEq)]
pub struct Region {
    pub name: String,
    pub area: Area,
    /// Image point of the roots (t = 0) and of the tips (t = 1), pixels.
    pub root: [f64; 2],
    pub tip: [f64; 2],
}

/// How the photo's stored values are decoded (key `photo_encoding`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PhotoEncoding {
    /// The sRGB curve (default for integer files).
    Srgb,
    /// Linear (default for float files).
    Linear,
    /// The camera response fitted to `exposure.chart`.
    Chart,
}

impl PhotoEncoding {
    /// How the photo file is decoded before any response is applied.
    pub fn decode(self) -> Decode {
        match self {
            PhotoEncoding::Srgb => Decode::Srgb,
            PhotoEncoding::Linear => Decode::Linear,
            PhotoEncoding::Chart => Decode::Code,
        }
    }
}

/// A parsed fit spec.
#[derive(Clone, Debug, PartialEq)]
pub struct FitSpec {
    /// The photo (absolute, or relative to the working directory).
    pub photo: PathBuf,
    pub light: Light,
    pub exposure: Exposure,
    /// How to decode the photo (None: by the file's kind).
    pub photo_encoding: Option<PhotoEncoding>,
    pub regions: Vec<Region>,
    /// Control points per curve, evenly spread over t in [0, 1] (1 = constant).
    pub knots: usize,
    /// Fibre overrides, the JSON of melanin_physics::fiber::FiberSpec (parsed by the fitter).
    pub fiber: Option<Value>,
    pub model: ModelOptions,
}

/// Maximum knots per curve: more than the t-bins of a crop can identify.
pub const MAX_KNOTS: usize = 16;
