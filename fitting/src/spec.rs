//! The fit spec: which pixels are hair of which region, where each region's
//! roots and tips lie (that fixes t), the light, how the exposure is known, the number of knots
//! per curve, and optional fibre and model overrides.
//!
//! JSON form (every object rejects unknown keys; errors name the key):
//! ```json
//! {
//!   "photo": "swatch.png",
//!   "light": {"direction": [0.0, 0.5, 0.866]},
//!   "exposure": {"reference": {"rect": [10, 10, 40, 40], "albedo": 0.18}},
//!   "regions": [
//!     {"name": "front", "rects": [[x, y, w, h]], "root": [x0, y0], "tip": [x1, y1]},
//!     {"name": "back", "mask": "mask.png", "color": "#ff0000", "root": [x0, y0], "tip": [x1, y1]}
//!   ],
//!   "knots": 4
//! }
//! ```
//! `exposure` may instead be `{"chart": {"kind": "colorchecker24", "patches": [[x, y, w, h], ...]}}`
//! or `{"chart": {"patches": [{"rect": [x, y, w, h], "srgb8": [r, g, b]}, ...]}}` (see
//! [`crate::chart`]); `photo_encoding` is `"srgb"`, `"linear"` or `"chart"` (default: sRGB for
//! integer files, linear for float files).
//! Pixel coordinates: x right, y down, origin top-left. `light.direction` is in camera space
//! (x right, y up, z toward the camera), from the hair toward the light.
use crate::chart::{parse_chart, Chart};
use crate::photo::{Decode, Photo};
use glam::DVec3;
use serde::Deserialize;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// A spec error: the message names the key, region or file at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct SpecError(pub String);

fn err<T>(msg: impl Into<String>) -> Result<T, SpecError> {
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

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSpec {
    photo: Option<PathBuf>,
    light: Value,
    #[serde(default)]
    exposure: Option<Value>,
    #[serde(default)]
    photo_encoding: Option<Value>,
    regions: Vec<Value>,
    #[serde(default)]
    knots: Option<Value>,
    #[serde(default)]
    fiber: Option<Value>,
    #[serde(default)]
    model: Option<Value>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRegion {
    name: String,
    #[serde(default)]
    rects: Option<Vec<[i64; 4]>>,
    #[serde(default)]
    mask: Option<PathBuf>,
    #[serde(default)]
    color: Option<String>,
    root: [f64; 2],
    tip: [f64; 2],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawModel {
    #[serde(default)]
    tilt_spread_deg: Option<f64>,
    #[serde(default)]
    depth: Option<Value>,
    #[serde(default)]
    ambient: Option<Value>,
    #[serde(default)]
    specular: Option<Value>,
    #[serde(default)]
    ambient_behind: Option<Value>,
    #[serde(default)]
    ambient_tint: Option<Value>,
    #[serde(default)]
    ambient_front: Option<Value>,
    #[serde(default)]
    ambient_up: Option<Value>,
}

/// Maximum knots per curve: more than the t-bins of a crop can identify.
pub const MAX_KNOTS: usize = 16;

impl FitSpec {
    /// Reads a spec file. A relative photo or mask path is taken relative to the spec file;
    /// `photo_override` (the CLI's) wins over the spec's `photo`.
    pub fn from_file(path: &Path, photo_override: Option<&Path>) -> Result<FitSpec, SpecError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| SpecError(format!("cannot read spec {}: {e}", path.display())))?;
        let base = path.parent().unwrap_or(Path::new(""));
        FitSpec::from_json(&text, base, photo_override)
            .map_err(|e| SpecError(format!("spec {}: {}", path.display(), e.0)))
    }

    /// Parses a spec from JSON text; relative paths are joined to `base`.
    pub fn from_json(
        text: &str,
        base: &Path,
        photo_override: Option<&Path>,
    ) -> Result<FitSpec, SpecError> {
        let raw: RawSpec = serde_json::from_str(text).map_err(|e| SpecError(format!("{e}")))?;
        let photo = match (photo_override, raw.photo) {
            (Some(p), _) => p.to_path_buf(),
            (None, Some(p)) => join(base, &p),
            (None, None) => {
                return err("key `photo`: missing (give it in the spec or on the command line)")
            }
        };
        let light = parse_light(&raw.light)?;
        let exposure = match &raw.exposure {
            None => Exposure::Auto,
            Some(v) => parse_exposure(v)?,
        };
        let photo_encoding = match &raw.photo_encoding {
            None => None,
            Some(Value::String(s)) if s == "srgb" => Some(PhotoEncoding::Srgb),
            Some(Value::String(s)) if s == "linear" => Some(PhotoEncoding::Linear),
            Some(Value::String(s)) if s == "chart" => {
                if !matches!(exposure, Exposure::Chart(_)) {
                    return err(
                        "key `photo_encoding`: \"chart\" needs `exposure.chart` (the camera response is fitted to the chart's patches)",
                    );
                }
                Some(PhotoEncoding::Chart)
            }
            Some(v) => {
                return err(format!(
                    "key `photo_encoding`: {v} is not \"srgb\", \"linear\" or \"chart\""
                ))
            }
        };
        let knots = match &raw.knots {
            None => 1,
            Some(v) => match v.as_u64() {
                Some(k) if (1..=MAX_KNOTS as u64).contains(&k) => k as usize,
                _ => {
                    return err(format!(
                        "key `knots`: {v} is not an integer in 1..={MAX_KNOTS}"
                    ))
                }
            },
        };
        let model = match &raw.model {
            None => ModelOptions::default(),
            Some(v) => parse_model(v)?,
        };
        if raw.regions.is_empty() {
            return err("key `regions`: empty (at least one region is needed)");
        }
        let mut regions = Vec::new();
        for (i, rv) in raw.regions.iter().enumerate() {
            let r: RawRegion = serde_json::from_value(rv.clone())
                .map_err(|e| SpecError(format!("regions[{i}]: {e}")))?;
            let label = format!("regions[{i}] (\"{}\")", r.name);
            if r.name.trim().is_empty() {
                return err(format!("regions[{i}]: key `name` is empty"));
            }
            if regions.iter().any(|q: &Region| q.name == r.name) {
                return err(format!("{label}: key `name`: duplicate region name"));
            }
            let area = match (r.rects, r.mask, r.color) {
                (Some(rects), None, None) => {
                    if rects.is_empty() {
                        return err(format!("{label}: key `rects` is empty"));
                    }
                    let mut out = Vec::new();
                    for (j, q) in rects.iter().enumerate() {
                        if q.iter().any(|&v| v < 0) || q[2] == 0 || q[3] == 0 {
                            return err(format!(
                                "{label}: rects[{j}] = {q:?}: x, y must be >= 0 and w, h > 0"
                            ));
                        }
                        out.push([q[0] as usize, q[1] as usize, q[2] as usize, q[3] as usize]);
                    }
                    Area::Rects(out)
                }
                (None, Some(mask), color) => {
                    let color = match color {
                        Some(c) => parse_color(&c)
                            .map_err(|e| SpecError(format!("{label}: key `color`: {e}")))?,
                        None => {
                            return err(format!("{label}: key `color` is required with `mask`"))
                        }
                    };
                    Area::Mask {
                        path: join(base, &mask),
                        color,
                    }
                }
                (Some(_), Some(_), _) => {
                    return err(format!("{label}: give either `rects` or `mask`, not both"))
                }
                (Some(_), None, Some(_)) => {
                    return err(format!("{label}: key `color` only goes with `mask`"))
                }
                (None, None, _) => {
                    return err(format!("{label}: one of `rects` or `mask` is required"))
                }
            };
            check_point(&label, "root", r.root)?;
            check_point(&label, "tip", r.tip)?;
            if (r.root[0] - r.tip[0]).hypot(r.root[1] - r.tip[1]) < 1.0 {
                return err(format!(
                    "{label}: `root` {:?} and `tip` {:?} coincide (they must be at least 1 px apart to fix t)",
                    r.root, r.tip
                ));
            }
            regions.push(Region {
                name: r.name,
                area,
                root: r.root,
                tip: r.tip,
            });
        }
        Ok(FitSpec {
            photo,
            light,
            exposure,
            photo_encoding,
            regions,
            knots,
            fiber: raw.fiber,
            model,
        })
    }

    /// The spec of the flag form `melanin fit PHOTO --rect x,y,w,h --root x,y --tip x,y
    /// --light x,y,z [--exposure E | --reference x,y,w,h,albedo]` (strings as typed).
    #[allow(clippy::too_many_arguments)]
    pub fn from_flags(
        photo: &Path,
        rects: &[String],
        root: &str,
        tip: &str,
        light: Option<&str>,
        exposure: Option<&str>,
        reference: Option<&str>,
        knots: usize,
    ) -> Result<FitSpec, SpecError> {
        if rects.is_empty() {
            return err("--rect: at least one rectangle x,y,w,h is needed");
        }
        let mut rs = Vec::new();
        for r in rects {
            let v = parse_list("--rect", r, 4)?;
            if v.iter().any(|&x| x < 0.0 || x.fract() != 0.0) || v[2] == 0.0 || v[3] == 0.0 {
                return err(format!(
                    "--rect {r}: x, y, w, h must be integers, w and h > 0"
                ));
            }
            rs.push(Value::from(v.iter().map(|&x| x as i64).collect::<Vec<_>>()));
        }
        let root = parse_list("--root", root, 2)?;
        let tip = parse_list("--tip", tip, 2)?;
        let light = match light {
            None | Some("auto") => Value::from("auto"),
            Some("flash") => serde_json::json!({"flash": true}),
            Some(s) => serde_json::json!({"direction": parse_list("--light", s, 3)?}),
        };
        let exposure = match (exposure, reference) {
            (Some(_), Some(_)) => return err("--exposure and --reference exclude each other"),
            (Some("auto"), None) | (None, None) => Value::from("auto"),
            (Some(e), None) => {
                let v = parse_list("--exposure", e, 1)?;
                serde_json::json!({"value": v[0]})
            }
            (None, Some(r)) => {
                let v = parse_list("--reference", r, 5)?;
                if v[..4].iter().any(|&x| x < 0.0 || x.fract() != 0.0) {
                    return err(format!("--reference {r}: x, y, w, h must be integers >= 0"));
                }
                let q: Vec<i64> = v[..4].iter().map(|&x| x as i64).collect();
                serde_json::json!({"reference": {"rect": q, "albedo": v[4]}})
            }
        };
        let json = serde_json::json!({
            "light": light, "exposure": exposure, "knots": knots,
            "regions": [{"name": "hair", "rects": rs, "root": root, "tip": tip}]
        });
        FitSpec::from_json(&json.to_string(), Path::new(""), Some(photo))
    }

    /// Checks the spec against the photo: rectangles inside the photo, masks of its size and not
    /// empty, the reference patch inside the photo.
    pub fn check_against(&self, photo: &Photo) -> Result<(), SpecError> {
        let (w, h) = (photo.width, photo.height);
        let inside = |r: &[usize; 4]| r[0] + r[2] <= w && r[1] + r[3] <= h;
        if let Exposure::Reference { rect, .. } = &self.exposure {
            if !inside(rect) {
                return err(format!(
                    "key `exposure.reference.rect` {rect:?} lies outside the {w}x{h} photo"
                ));
            }
        }
        if let Exposure::Chart(chart) = &self.exposure {
            chart.check_inside(w, h)?;
        }
        for (i, r) in self.regions.iter().enumerate() {
            if let Area::Rects(rs) = &r.area {
                for (j, q) in rs.iter().enumerate() {
                    if !inside(q) {
                        return err(format!(
                            "regions[{i}] (\"{}\"): rects[{j}] = {q:?} lies outside the {w}x{h} photo",
                            r.name
                        ));
                    }
                }
            }
        }
        Ok(())
    }
}

/// Pixels of one region, resolved against a photo.
#[derive(Clone, Debug)]
pub struct RegionPixels {
    /// Indices y * width + x of the usable (not clipped) pixels, sorted, unique.
    pub pixels: Vec<u32>,
    /// Pixels of the region left out because they were clipped.
    pub clipped: usize,
}

/// Resolves each region's pixels (rect union or mask colour), leaving out clipped pixels.
pub fn region_pixels(spec: &FitSpec, photo: &Photo) -> Result<Vec<RegionPixels>, SpecError> {
    spec.check_against(photo)?;
    let (w, h) = (photo.width, photo.height);
    let mut out = Vec::new();
    let mut masks: Vec<(PathBuf, image::RgbImage)> = Vec::new();
    for (i, r) in spec.regions.iter().enumerate() {
        let label = format!("regions[{i}] (\"{}\")", r.name);
        let mut sel = vec![false; w * h];
        match &r.area {
            Area::Rects(rs) => {
                for q in rs {
                    for y in q[1]..q[1] + q[3] {
                        for x in q[0]..q[0] + q[2] {
                            sel[y * w + x] = true;
                        }
                    }
                }
            }
            Area::Mask { path, color } => {
                if !masks.iter().any(|(p, _)| p == path) {
                    let m = image::open(path).map_err(|e| {
                        SpecError(format!(
                            "{label}: key `mask`: cannot read {}: {e}",
                            path.display()
                        ))
                    })?;
                    masks.push((path.clone(), m.to_rgb8()));
                }
                let m = &masks
                    .iter()
                    .find(|(p, _)| p == path)
                    .expect("just inserted")
                    .1;
                if m.width() as usize != w || m.height() as usize != h {
                    return err(format!(
                        "{label}: mask {} is {}x{}, the photo is {w}x{h}",
                        path.display(),
                        m.width(),
                        m.height()
                    ));
                }
                for (x, y, p) in m.enumerate_pixels() {
                    if p.0 == *color {
                        sel[y as usize * w + x as usize] = true;
                    }
                }
            }
        }
        let mut pixels = Vec::new();
        let mut clipped = 0;
        for (k, &s) in sel.iter().enumerate() {
            if s {
                if photo.clipped[k] {
                    clipped += 1;
                } else {
                    pixels.push(k as u32);
                }
            }
        }
        if pixels.is_empty() && clipped == 0 {
            let what = match &r.area {
                Area::Mask { path, color } => format!(
                    "mask {} has no pixel of colour #{:02x}{:02x}{:02x}",
                    path.display(),
                    color[0],
                    color[1],
                    color[2]
                ),
                Area::Rects(_) => "the rects cover no pixel".to_string(),
            };
            return err(format!("{label}: empty region: {what}"));
        }
        if pixels.is_empty() {
            return err(format!(
                "{label}: every one of its {clipped} pixels is clipped"
            ));
        }
        out.push(RegionPixels { pixels, clipped });
    }
    Ok(out)
}

fn join(base: &Path, p: &Path) -> PathBuf {
    if p.is_absolute() || base.as_os_str().is_empty() {
        p.to_path_buf()
    } else {
        base.join(p)
    }
}

fn check_point(label: &str, key: &str, p: [f64; 2]) -> Result<(), SpecError> {
    if p.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        err(format!("{label}: key `{key}` {p:?} is not finite"))
    }
}

fn parse_light(v: &Value) -> Result<Light, SpecError> {
    match v {
        Value::String(s) if s == "auto" => Ok(Light::Auto),
        Value::Object(m) => {
            if let Some(k) = m.keys().find(|k| *k != "direction" && *k != "flash") {
                return err(format!("key `light`: unknown key `{k}` (expected `direction` or `flash`)"));
            }
            match (m.get("direction"), m.get("flash")) {
                (Some(d), None) => {
                    let a: [f64; 3] = serde_json::from_value(d.clone()).map_err(|_| {
                        SpecError(format!("key `light.direction`: {d} is not an array of 3 numbers"))
                    })?;
                    let d = DVec3::from_array(a);
                    if !d.is_finite() || d.length() < 1e-9 {
                        return err(format!("key `light.direction`: {a:?} is not a nonzero finite vector"));
                    }
                    let d = d.normalize();
                    if d.z <= 0.0 {
                        // The hair seen by the camera would be lit from behind only; the model
                        // of the pixel (front-lit volume) does not hold there.
                        return err(format!(
                            "key `light.direction`: {a:?} points away from the camera (z <= 0); \
                             the light must be on the camera's side of the hair"
                        ));
                    }
                    Ok(Light::Direction(d))
                }
                (None, Some(Value::Bool(true))) => Ok(Light::Flash),
                (None, Some(f)) => err(format!("key `light.flash`: {f} (only `true` is meaningful)")),
                _ => err("key `light`: give exactly one of `direction` or `flash`"),
            }
        }
        other => err(format!(
            "key `light`: {other} is not \"auto\", {{\"direction\": [x, y, z]}} or {{\"flash\": true}}"
        )),
    }
}

fn parse_exposure(v: &Value) -> Result<Exposure, SpecError> {
    match v {
        Value::String(s) if s == "auto" => Ok(Exposure::Auto),
        Value::Object(m) => {
            if let Some(k) = m
                .keys()
                .find(|k| *k != "value" && *k != "reference" && *k != "chart")
            {
                return err(format!("key `exposure`: unknown key `{k}` (expected `value`, `reference` or `chart`)"));
            }
            if let Some(c) = m.get("chart") {
                if m.len() > 1 {
                    return err("key `exposure`: give exactly one of `value`, `reference` or `chart`");
                }
                return Ok(Exposure::Chart(parse_chart(c)?));
            }
            match (m.get("value"), m.get("reference")) {
                (Some(e), None) => match e.as_f64() {
                    Some(x) if x.is_finite() && x > 0.0 => Ok(Exposure::Value(x)),
                    _ => err(format!("key `exposure.value`: {e} is not a positive number")),
                },
                (None, Some(Value::Object(r))) => {
                    if let Some(k) = r.keys().find(|k| *k != "rect" && *k != "albedo") {
                        return err(format!("key `exposure.reference`: unknown key `{k}` (expected `rect`, `albedo`)"));
                    }
                    let rect = r.get("rect").ok_or_else(|| SpecError("key `exposure.reference.rect`: missing".into()))?;
                    let q: [i64; 4] = serde_json::from_value(rect.clone()).map_err(|_| {
                        SpecError(format!("key `exposure.reference.rect`: {rect} is not [x, y, w, h] integers"))
                    })?;
                    if q.iter().any(|&v| v < 0) || q[2] == 0 || q[3] == 0 {
                        return err(format!("key `exposure.reference.rect`: {q:?}: x, y >= 0 and w, h > 0"));
                    }
                    let a = r.get("albedo").and_then(|a| a.as_f64());
                    match a {
                        Some(a) if a > 0.0 && a <= 1.0 => Ok(Exposure::Reference {
                            rect: [q[0] as usize, q[1] as usize, q[2] as usize, q[3] as usize],
                            albedo: a,
                        }),
                        _ => err(format!(
                            "key `exposure.reference.albedo`: {} is not a number in (0, 1]",
                            r.get("albedo").map(|v| v.to_string()).unwrap_or("missing".into())
                        )),
                    }
                }
                (None, Some(o)) => err(format!("key `exposure.reference`: {o} is not an object")),
                _ => err("key `exposure`: give exactly one of `value`, `reference` or `chart`"),
            }
        }
        other => err(format!(
            "key `exposure`: {other} is not \"auto\", {{\"value\": E}}, {{\"reference\": {{...}}}} or {{\"chart\": {{...}}}}"
        )),
    }
}

fn parse_model(v: &Value) -> Result<ModelOptions, SpecError> {
    let raw: RawModel =
        serde_json::from_value(v.clone()).map_err(|e| SpecError(format!("key `model`: {e}")))?;
    let mut m = ModelOptions::default();
    if let Some(t) = raw.tilt_spread_deg {
        if !(0.0..=60.0).contains(&t) {
            return err(format!(
                "key `model.tilt_spread_deg`: {t} is not in [0, 60]"
            ));
        }
        m.tilt_spread = t.to_radians();
    }
    if let Some(d) = raw.depth {
        m.depth = match &d {
            Value::String(s) if s == "fit" => Depth::Fit,
            Value::String(s) if s == "auto" => Depth::Auto,
            Value::Number(n) => match n.as_f64() {
                Some(x) if (0.0..=20.0).contains(&x) => Depth::Fixed(x),
                _ => return err(format!("key `model.depth`: {d} is not in [0, 20]")),
            },
            _ => {
                return err(format!(
                    "key `model.depth`: {d} is not a number, \"auto\" or \"fit\""
                ))
            }
        };
    }
    if let Some(a) = raw.ambient {
        m.ambient = match fixed_or_fit("model.ambient", &a, 10.0)? {
            Some(x) => Ambient::Fixed(x),
            None => Ambient::Fit,
        };
    }
    if let Some(a) = raw.specular {
        m.specular = match fixed_or_fit("model.specular", &a, 10.0)? {
            Some(x) => Specular::Fixed(x),
            None => Specular::Fit,
        };
    }
    if let Some(b) = raw.ambient_behind {
        m.behind_fibres = match &b {
            Value::Bool(true) => BEHIND_FIBRES,
            Value::Bool(false) => 0.0,
            Value::Number(n) => match n.as_f64() {
                Some(x) if (0.0..=200.0).contains(&x) => x,
                _ => {
                    return err(format!(
                        "key `model.ambient_behind`: {b} is not in [0, 200]"
                    ))
                }
            },
            _ => {
                return err(format!(
                    "key `model.ambient_behind`: {b} is not true, false or a number of fibres"
                ))
            }
        };
    }
    if let Some(v) = raw.ambient_tint {
        m.ambient_tint = match &v {
            Value::String(s) if s == "fit" => Given::Fit,
            Value::Array(a) => {
                let c: Vec<f64> = a.iter().filter_map(Value::as_f64).collect();
                if c.len() != 3 || a.len() != 3 || c.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
                    return err(format!(
                        "key `model.ambient_tint`: {v} is not three positive numbers [r, g, b]"
                    ));
                }
                let g = c[1];
                if c.iter().any(|x| !(1e-2..=1e2).contains(&(x / g))) {
                    return err(format!(
                        "key `model.ambient_tint`: {v}: a channel is more than 100 times another"
                    ));
                }
                Given::Fixed([c[0] / g, 1.0, c[2] / g])
            }
            _ => {
                return err(format!(
                    "key `model.ambient_tint`: {v} is not [r, g, b] or \"fit\""
                ))
            }
        };
    }
    m.ambient_front = given_in(
        "model.ambient_front",
        raw.ambient_front,
        -2.0,
        1.0,
        m.ambient_front,
    )?;
    m.ambient_up = given_in("model.ambient_up", raw.ambient_up, -1.0, 1.0, m.ambient_up)?;
    Ok(m)
}

/// A model key that is a number in [lo, hi] or "fit"; `default` when absent.
fn given_in(
    key: &str,
    v: Option<Value>,
    lo: f64,
    hi: f64,
    default: Given<f64>,
) -> Result<Given<f64>, SpecError> {
    match v {
        None => Ok(default),
        Some(Value::String(s)) if s == "fit" => Ok(Given::Fit),
        Some(Value::Number(n)) => match n.as_f64() {
            Some(x) if (lo..=hi).contains(&x) => Ok(Given::Fixed(x)),
            _ => err(format!("key `{key}`: {n} is not in [{lo}, {hi}]")),
        },
        Some(v) => err(format!("key `{key}`: {v} is not a number or \"fit\"")),
    }
}

/// A model key that is a number in [0, max] (Some) or "fit" (None).
fn fixed_or_fit(key: &str, v: &Value, max: f64) -> Result<Option<f64>, SpecError> {
    match v {
        Value::String(s) if s == "fit" => Ok(None),
        Value::Number(n) => match n.as_f64() {
            Some(x) if (0.0..=max).contains(&x) => Ok(Some(x)),
            _ => err(format!("key `{key}`: {v} is not in [0, {max}]")),
        },
        _ => err(format!("key `{key}`: {v} is not a number or \"fit\"")),
    }
}

/// Parses "#rrggbb" (or "rrggbb").
pub fn parse_color(s: &str) -> Result<[u8; 3], String> {
    let h = s.strip_prefix('#').unwrap_or(s);
    if h.len() != 6 || !h.chars().all(|c| c.is_ascii_hexdigit()) {
        return Err(format!("\"{s}\" is not a colour #rrggbb"));
    }
    let b = |i: usize| u8::from_str_radix(&h[i..i + 2], 16).expect("checked hex");
    Ok([b(0), b(2), b(4)])
}

/// Parses a comma-separated list of `n` finite numbers (a CLI flag value).
pub fn parse_list(flag: &str, s: &str, n: usize) -> Result<Vec<f64>, SpecError> {
    let v: Result<Vec<f64>, _> = s.split(',').map(|x| x.trim().parse::<f64>()).collect();
    match v {
        Ok(v) if v.len() == n && v.iter().all(|x| x.is_finite()) => Ok(v),
        _ => err(format!("{flag} {s}: expected {n} comma-separated numbers")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<FitSpec, SpecError> {
        FitSpec::from_json(s, Path::new("/specs"), None)
    }

    const GOOD: &str = r##"{
        "photo": "swatch.png",
        "light": {"direction": [0.0, 0.5, 0.866]},
        "exposure": {"reference": {"rect": [1, 2, 3, 4], "albedo": 0.18}},
        "regions": [
            {"name": "front", "rects": [[0, 0, 8, 8]], "root": [4, 0], "tip": [4, 8]},
            {"name": "back", "mask": "mask.png", "color": "#ff0000", "root": [0, 0], "tip": [0, 9]}
        ],
        "knots": 4
    }"##;

    #[test]
    fn good_spec_parses_with_relative_paths() {
        let s = parse(GOOD).unwrap();
        assert_eq!(s.photo, PathBuf::from("/specs/swatch.png"));
        assert_eq!(s.knots, 4);
        assert_eq!(
            s.exposure,
            Exposure::Reference {
                rect: [1, 2, 3, 4],
                albedo: 0.18
            }
        );
        let d = s.light.direction().unwrap();
        assert!((d.length() - 1.0).abs() < 1e-12);
        assert_eq!(
            s.regions[1].area,
            Area::Mask {
                path: PathBuf::from("/specs/mask.png"),
                color: [255, 0, 0]
            }
        );
        // A CLI photo wins.
        let s2 =
            FitSpec::from_json(GOOD, Path::new("/specs"), Some(Path::new("other.exr"))).unwrap();
        assert_eq!(s2.photo, PathBuf::from("other.exr"));
    }

    #[test]
    fn light_and_exposure_forms() {
        let mk = |light: &str, exp: &str| {
            parse(&format!(
                r#"{{"photo": "p.png", "light": {light}, "exposure": {exp},
                 "regions": [{{"name": "a", "rects": [[0,0,1,1]], "root": [0,0], "tip": [0,5]}}]}}"#
            ))
        };
        assert_eq!(mk(r#""auto""#, r#""auto""#).unwrap().light, Light::Auto);
        assert_eq!(
            mk(r#"{"flash": true}"#, r#"{"value": 2.5}"#).unwrap().light,
            Light::Flash
        );
        assert_eq!(
            mk(r#"{"flash": true}"#, r#"{"value": 2.5}"#)
                .unwrap()
                .exposure,
            Exposure::Value(2.5)
        );
        for (l, e, key) in [
            (r#"{"dir": [0,0,1]}"#, r#""auto""#, "dir"),
            (r#"{"direction": [0,0,-1]}"#, r#""auto""#, "light.direction"),
            (r#"{"direction": [0,0]}"#, r#""auto""#, "light.direction"),
            (r#""sun""#, r#""auto""#, "light"),
            (r#""auto""#, r#"{"value": -1}"#, "exposure.value"),
            (
                r#""auto""#,
                r#"{"reference": {"rect": [0,0,1,1], "albedo": 2}}"#,
                "albedo",
            ),
            (
                r#""auto""#,
                r#"{"reference": {"rect": [0,0,1,1], "albedo": 0.5, "x": 1}}"#,
                "`x`",
            ),
        ] {
            let e = mk(l, e).unwrap_err().0;
            assert!(e.contains(key), "{e} should name {key}");
        }
    }

    #[test]
    fn chart_exposure_and_photo_encoding_keys() {
        let rects: Vec<String> = (0..24).map(|i| format!("[{}, 0, 4, 4]", 4 * i)).collect();
        let cc = format!(
            r#"{{"chart": {{"kind": "colorchecker24", "patches": [{}]}}}}"#,
            rects.join(", ")
        );
        let mk = |exp: &str, enc: &str| {
            parse(&format!(
                r#"{{"photo": "p.png", "light": "auto", "exposure": {exp}, {enc}
                 "regions": [{{"name": "a", "rects": [[0,0,1,1]], "root": [0,0], "tip": [0,5]}}]}}"#
            ))
        };
        let s = mk(&cc, r#""photo_encoding": "chart","#).unwrap();
        assert_eq!(s.photo_encoding, Some(PhotoEncoding::Chart));
        match &s.exposure {
            Exposure::Chart(c) => {
                assert_eq!(c.patches.len(), 24);
                assert_eq!(c.patches[23].name, "black 2");
            }
            other => panic!("expected a chart, got {other:?}"),
        }
        assert_eq!(mk(&cc, "").unwrap().photo_encoding, None);
        assert_eq!(
            mk(r#""auto""#, r#""photo_encoding": "linear","#)
                .unwrap()
                .photo_encoding,
            Some(PhotoEncoding::Linear)
        );
        for (exp, enc, key) in [
            (
                r#""auto""#,
                r#""photo_encoding": "chart","#,
                "photo_encoding",
            ),
            (
                r#"{"value": 2}"#,
                r#""photo_encoding": "chart","#,
                "exposure.chart",
            ),
            (
                r#""auto""#,
                r#""photo_encoding": "gamma22","#,
                "photo_encoding",
            ),
            (r#""auto""#, r#""photo_encoding": 1,"#, "photo_encoding"),
            (
                r#"{"chart": {"kind": "colorchecker24", "patches": [[0, 0, 4, 4]]}}"#,
                "",
                "exposure.chart.patches",
            ),
            (
                r#"{"chart": {"patches": [{"rect": [0, 0, 2, 2], "srgb8": [1, 2]}]}, "value": 1}"#,
                "",
                "exactly one",
            ),
        ] {
            let e = mk(exp, enc).unwrap_err().0;
            assert!(e.contains(key), "{e} should name {key}");
        }
        // A patch outside the photo is named by the check against it.
        let s = mk(&cc, "").unwrap();
        let photo = Photo::from_linear(95, 10, vec![[0.1; 3]; 950]);
        let e = s.check_against(&photo).unwrap_err().0;
        assert!(
            e.contains("exposure.chart.patches[23]") && e.contains("outside"),
            "{e}"
        );
    }

    #[test]
    fn bad_regions_are_named() {
        let reg = |r: &str| {
            parse(&format!(
                r#"{{"photo": "p.png", "light": "auto", "regions": [{r}]}}"#
            ))
        };
        let cases = [
            (
                r##"{"name": "a", "rects": [[0,0,1,1]], "root": [0,0], "tip": [0,5], "colour": "#fff"}"##,
                "colour",
            ),
            (
                r#"{"name": "a", "rects": [[0,0,1,1]], "root": [3,3], "tip": [3,3]}"#,
                "coincide",
            ),
            (
                r#"{"name": "a", "rects": [[0,0,0,1]], "root": [0,0], "tip": [0,5]}"#,
                "rects[0]",
            ),
            (
                r#"{"name": "a", "root": [0,0], "tip": [0,5]}"#,
                "`rects` or `mask`",
            ),
            (
                r#"{"name": "a", "mask": "m.png", "root": [0,0], "tip": [0,5]}"#,
                "`color`",
            ),
            (
                r#"{"name": "a", "mask": "m.png", "color": "red", "root": [0,0], "tip": [0,5]}"#,
                "`color`",
            ),
        ];
        for (r, key) in cases {
            let e = reg(r).unwrap_err().0;
            assert!(
                e.contains(key) && e.contains("regions[0]"),
                "{e} should name {key}"
            );
        }
        let e = parse(r#"{"photo": "p.png", "light": "auto", "regions": [], "knots": 2}"#)
            .unwrap_err()
            .0;
        assert!(e.contains("regions"), "{e}");
        let e = parse(r#"{"photo": "p.png", "light": "auto", "regionz": []}"#)
            .unwrap_err()
            .0;
        assert!(e.contains("regionz"), "{e}");
        let e = parse(r#"{"light": "auto", "regions": [{"name": "a", "rects": [[0,0,1,1]], "root": [0,0], "tip": [0,5]}]}"#)
            .unwrap_err()
            .0;
        assert!(e.contains("photo"), "{e}");
    }

    #[test]
    fn rect_outside_photo_and_empty_mask() {
        let photo = Photo::from_linear(10, 10, vec![[0.1; 3]; 100]);
        let s = parse(
            r#"{"photo": "p.png", "light": "auto",
                "regions": [{"name": "a", "rects": [[5,5,6,2]], "root": [0,0], "tip": [0,5]}]}"#,
        )
        .unwrap();
        let e = region_pixels(&s, &photo).unwrap_err().0;
        assert!(e.contains("outside") && e.contains("rects[0]"), "{e}");

        let d = std::env::temp_dir().join(format!("melanin_spec_{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let mut m = image::RgbImage::new(10, 10);
        m.put_pixel(2, 3, image::Rgb([255, 0, 0]));
        m.save(d.join("m.png")).unwrap();
        let mk = |c: &str| {
            FitSpec::from_json(
                &format!(
                    r#"{{"photo": "p.png", "light": "auto",
                    "regions": [{{"name": "a", "mask": "m.png", "color": "{c}", "root": [0,0], "tip": [0,5]}}]}}"#
                ),
                &d,
                None,
            )
            .unwrap()
        };
        let px = region_pixels(&mk("#ff0000"), &photo).unwrap();
        assert_eq!(px[0].pixels, vec![32]);
        let e = region_pixels(&mk("#00ff00"), &photo).unwrap_err().0;
        assert!(e.contains("empty region") && e.contains("#00ff00"), "{e}");
    }

    #[test]
    fn model_keys() {
        let mk = |m: &str| {
            parse(&format!(
                r#"{{"photo": "p.png", "light": "auto", "model": {m},
                 "regions": [{{"name": "a", "rects": [[0,0,1,1]], "root": [0,0], "tip": [0,5]}}]}}"#
            ))
        };
        let s =
            mk(r#"{"ambient": 0.02, "specular": "fit", "depth": "fit", "tilt_spread_deg": 10}"#)
                .unwrap();
        assert_eq!(s.model.ambient, Ambient::Fixed(0.02));
        assert_eq!(s.model.specular, Specular::Fit);
        assert_eq!(s.model.depth, Depth::Fit);
        assert_eq!(s.model.behind_fibres, 0.0, "nothing behind by default");
        assert_eq!(
            s.model.ambient_tint,
            Given::Fixed([1.0; 3]),
            "the key's colour"
        );
        assert_eq!(s.model.ambient_front, Given::Fixed(0.0), "uniform");
        let e =
            mk(r#"{"ambient_tint": [0.9, 1.2, 1.8], "ambient_front": "fit", "ambient_up": 0.5}"#)
                .unwrap()
                .model;
        // The tint is relative to green.
        assert_eq!(e.ambient_tint, Given::Fixed([0.75, 1.0, 1.5]));
        assert_eq!(e.ambient_front, Given::Fit);
        assert_eq!(e.ambient_up, Given::Fixed(0.5));
        assert_eq!(
            mk(r#"{"ambient_tint": "fit"}"#).unwrap().model.ambient_tint,
            Given::Fit
        );
        assert_eq!(
            mk(r#"{"ambient_behind": true}"#)
                .unwrap()
                .model
                .behind_fibres,
            BEHIND_FIBRES
        );
        assert_eq!(
            mk(r#"{"ambient_behind": 5}"#).unwrap().model.behind_fibres,
            5.0
        );
        for (m, key) in [
            (r#"{"ambient_behind": "yes"}"#, "model.ambient_behind"),
            (r#"{"ambient_behind": -2}"#, "model.ambient_behind"),
            (r#"{"ambient": -1}"#, "model.ambient"),
            (r#"{"specular": "yes"}"#, "model.specular"),
            (r#"{"depth": 50}"#, "model.depth"),
            (r#"{"tilt": 3}"#, "tilt"),
            (r#"{"ambient_tint": [1, 1]}"#, "model.ambient_tint"),
            (r#"{"ambient_tint": [1, 0, 1]}"#, "model.ambient_tint"),
            (r#"{"ambient_tint": [1, 1, 500]}"#, "model.ambient_tint"),
            (r#"{"ambient_tint": "blue"}"#, "model.ambient_tint"),
            (r#"{"ambient_front": 1.5}"#, "model.ambient_front"),
            (r#"{"ambient_front": "yes"}"#, "model.ambient_front"),
            (r#"{"ambient_up": -2}"#, "model.ambient_up"),
            (r#"{"ambient_up": [0]}"#, "model.ambient_up"),
        ] {
            let e = mk(m).unwrap_err().0;
            assert!(e.contains(key), "{e} should name {key}");
        }
    }

    #[test]
    fn flag_form() {
        let s = FitSpec::from_flags(
            Path::new("a.jpg"),
            &["1,2,3,4".into()],
            "2,2",
            "2,40",
            Some("0,0.5,0.866"),
            None,
            Some("5,5,4,4,0.18"),
            3,
        )
        .unwrap();
        assert_eq!(s.regions[0].area, Area::Rects(vec![[1, 2, 3, 4]]));
        assert_eq!(
            s.exposure,
            Exposure::Reference {
                rect: [5, 5, 4, 4],
                albedo: 0.18
            }
        );
        assert_eq!(s.knots, 3);
        let e = FitSpec::from_flags(
            Path::new("a.jpg"),
            &["1,2,3".into()],
            "2,2",
            "2,4",
            None,
            None,
            None,
            1,
        )
        .unwrap_err()
        .0;
        assert!(e.contains("--rect"), "{e}");
    }
}
