//! Scalp regions from a colour-coded texture (as in Nagasawa et al. 2018, figure 2): each strand's root
//! UV picks a texel, the texel's colour picks a region name from a table.
//!
//! Texture space: u along the columns (left to right), v along the rows (top to bottom), both
//! [0, 1] over the whole image; with the spherical root UVs of `strands.rs`, the image centre
//! column is the front of the head, the left and right edges the back, the top row the crown.
//! Lookup is nearest-texel; u wraps around (it is an azimuth), v clamps to the edge rows.
//!
//! Colour matching: a texel belongs to the table colour nearest to it (largest per-channel
//! difference) if that difference is at most `tolerance` (default 24 of 255, which absorbs
//! JPEG and resampling noise while keeping clearly different colours apart). A texel matching
//! no colour belongs to `default_region` when the table names one, otherwise it has no region
//! ([`ScalpMap::region_of`] returns None and [`ScalpMap::assign`] reports an error).
//!
//! Table JSON (`data/scalp_regions.json` is an example):
//!
//! ```json
//! { "texture": "scalp_regions.png", "tolerance": 24, "default_region": "back",
//!   "regions": [ { "name": "front", "colour": "#ff0000" },
//!                { "name": "back",  "colour": [0, 0, 255] } ] }
//! ```
//!
//! `texture` is relative to the JSON file's folder (or, inside a scene, to the scene's).

use crate::error::SceneError;
use crate::strands::{GeometryError, HairModel};
use image::RgbImage;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// An 8-bit sRGB colour as written in the table: `"#rrggbb"` or `[r, g, b]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Colour(pub [u8; 3]);

impl Serialize for Colour {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let [r, g, b] = self.0;
        s.serialize_str(&format!("#{r:02x}{g:02x}{b:02x}"))
    }
}

impl<'de> Deserialize<'de> for Colour {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let v = serde_json::Value::deserialize(d)?;
        parse_colour(&v).map(Colour).map_err(D::Error::custom)
    }
}

fn parse_colour(v: &serde_json::Value) -> Result<[u8; 3], SceneError> {
    match v {
        serde_json::Value::String(s) => {
            let h = s.strip_prefix('#').unwrap_or(s);
            if h.len() != 6 || !h.bytes().all(|c| c.is_ascii_hexdigit()) {
                return Err(SceneError(format!(
                    "colour {s:?} is not of the form \"#rrggbb\""
                )));
            }
            let byte = |i: usize| u8::from_str_radix(&h[i..i + 2], 16).map_err(|e| e.to_string());
            Ok([byte(0)?, byte(2)?, byte(4)?])
        }
        serde_json::Value::Array(a) if a.len() == 3 => {
            let mut out = [0u8; 3];
            for (o, x) in out.iter_mut().zip(a) {
                *o =
                    x.as_u64().filter(|&c| c <= 255).ok_or_else(|| {
                        format!("colour component {x} is not an integer in 0..=255")
                    })? as u8;
            }
            Ok(out)
        }
        other => Err(SceneError(format!(
            "colour {other} must be \"#rrggbb\" or [r, g, b] with 0..=255"
        ))),
    }
}

/// One row of the colour -> region table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegionColour {
    pub name: String,
    pub colour: Colour,
}

fn default_tolerance() -> u8 {
    24
}

/// The scalp-map part of a scene or of a table file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScalpSpec {
    /// The colour-coded PNG (or any format the `image` crate reads), relative to the base folder.
    pub texture: PathBuf,
    pub regions: Vec<RegionColour>,
    /// Largest per-channel difference (0..=255) for a texel to match a table colour.
    #[serde(default = "default_tolerance")]
    pub tolerance: u8,
    /// Region of texels that match no colour; None = they have no region.
    #[serde(default)]
    pub default_region: Option<String>,
}

impl ScalpSpec {
    /// Reads a table JSON file (see the module docs).
    pub fn from_json_file(path: impl AsRef<Path>) -> Result<ScalpSpec, GeometryError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| GeometryError::io(path, e))?;
        serde_json::from_str(&text).map_err(|e| GeometryError::format(path, e.to_string()))
    }

    /// Loads the texture (`base_dir`/`texture`) and builds the map.
    pub fn load(&self, base_dir: &Path) -> Result<ScalpMap, GeometryError> {
        let p = base_dir.join(&self.texture);
        if !p.exists() {
            return Err(GeometryError::io(
                &p,
                std::io::Error::new(std::io::ErrorKind::NotFound, "scalp texture not found"),
            ));
        }
        let img = image::open(&p)
            .map_err(|e| {
                GeometryError::format(&p, format!("cannot decode the scalp texture: {e}"))
            })?
            .to_rgb8();
        ScalpMap::from_image(&img, self).map_err(|e| match e {
            GeometryError::Invalid(m) => GeometryError::format(&p, m),
            other => other,
        })
    }
}

/// A loaded scalp map: the region index of every texel, precomputed.
#[derive(Clone, Debug)]
pub struct ScalpMap {
    width: u32,
    height: u32,
    names: Vec<String>,
    /// Region index per texel, row-major; u16::MAX = none.
    texel_region: Vec<u16>,
    /// Texels per region (last entry: texels with no region).
    coverage: Vec<usize>,
}

const NO_REGION: u16 = u16::MAX;

impl ScalpMap {
    /// Reads a table JSON file and its texture (relative to the JSON's folder).
    pub fn load(table_json: impl AsRef<Path>) -> Result<ScalpMap, GeometryError> {
        let path = table_json.as_ref();
        let spec = ScalpSpec::from_json_file(path)?;
        spec.load(path.parent().unwrap_or(Path::new(".")))
    }

    /// Builds the map from an image and the table. Err for an empty image or table, duplicate
    /// names or colours, a default region not in the table, or a texture where no texel
    /// matches any table colour.
    pub fn from_image(img: &RgbImage, spec: &ScalpSpec) -> Result<ScalpMap, GeometryError> {
        let (w, h) = img.dimensions();
        if w == 0 || h == 0 {
            return Err(GeometryError::Invalid("the scalp texture is empty".into()));
        }
        if spec.regions.is_empty() {
            return Err(GeometryError::Invalid(
                "the scalp table lists no regions".into(),
            ));
        }
        if spec.regions.len() >= NO_REGION as usize {
            return Err(GeometryError::Invalid("too many scalp regions".into()));
        }
        let mut names: Vec<String> = Vec::new();
        for (i, r) in spec.regions.iter().enumerate() {
            if r.name.is_empty() {
                return Err(GeometryError::Invalid(format!(
                    "scalp region {i} has an empty name"
                )));
            }
            if names.contains(&r.name) {
                return Err(GeometryError::Invalid(format!(
                    "scalp region name {:?} is listed twice",
                    r.name
                )));
            }
            if let Some(j) = spec.regions[..i].iter().position(|o| o.colour == r.colour) {
                return Err(GeometryError::Invalid(format!(
                    "scalp regions {:?} and {:?} have the same colour",
                    spec.regions[j].name, r.name
                )));
            }
            names.push(r.name.clone());
        }
        let default = match &spec.default_region {
            Some(d) => Some(names.iter().position(|n| n == d).ok_or_else(|| {
                GeometryError::Invalid(format!(
                    "default_region {d:?} is not one of the scalp regions {names:?}"
                ))
            })? as u16),
            None => None,
        };
        let colours: Vec<[u8; 3]> = spec.regions.iter().map(|r| r.colour.0).collect();
        let mut coverage = vec![0usize; names.len() + 1];
        let mut matched_any = false;
        let texel_region: Vec<u16> = img
            .pixels()
            .map(|p| {
                let best = colours
                    .iter()
                    .enumerate()
                    .map(|(i, c)| (i, (0..3).map(|k| c[k].abs_diff(p.0[k])).max().unwrap_or(0)))
                    .min_by_key(|&(_, d)| d);
                let r = match best {
                    Some((i, d)) if d <= spec.tolerance => {
                        matched_any = true;
                        i as u16
                    }
                    _ => default.unwrap_or(NO_REGION),
                };
                let slot = if r == NO_REGION {
                    names.len()
                } else {
                    r as usize
                };
                coverage[slot] += 1;
                r
            })
            .collect();
        if !matched_any {
            return Err(GeometryError::Invalid(format!(
                "no texel of the scalp texture matches any table colour within tolerance {} \
                 (table: {:?})",
                spec.tolerance,
                spec.regions
                    .iter()
                    .map(|r| (&r.name, r.colour.0))
                    .collect::<Vec<_>>()
            )));
        }
        Ok(ScalpMap {
            width: w,
            height: h,
            names,
            texel_region,
            coverage,
        })
    }

    /// Region names, in table order; a region index indexes this.
    pub fn region_names(&self) -> &[String] {
        &self.names
    }

    /// Index of a region by name.
    pub fn region_index(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// Texture size (width, height) in texels.
    pub fn dimensions(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Fraction of texels in each region, in table order (those with no region excluded).
    pub fn coverage(&self) -> Vec<f64> {
        let total = (self.width as f64) * (self.height as f64);
        self.coverage[..self.names.len()]
            .iter()
            .map(|&c| c as f64 / total)
            .collect()
    }

    /// The region at a root UV (nearest texel; u wraps, v clamps), or None when that texel
    /// matches no table colour and the table has no default region, or the UV is not finite.
    pub fn region_of(&self, uv: [f64; 2]) -> Option<usize> {
        if !(uv[0].is_finite() && uv[1].is_finite()) {
            return None;
        }
        let u = uv[0].rem_euclid(1.0);
        let x = ((u * self.width as f64) as i64).clamp(0, self.width as i64 - 1) as usize;
        let y =
            ((uv[1] * self.height as f64).floor() as i64).clamp(0, self.height as i64 - 1) as usize;
        let r = self.texel_region[y * self.width as usize + x];
        (r != NO_REGION).then_some(r as usize)
    }

    /// The region of every strand of `model` by its root UV. Err naming the count and the
    /// first strand whose root has no region.
    pub fn assign(&self, model: &HairModel) -> Result<Vec<usize>, GeometryError> {
        let mut out = Vec::with_capacity(model.strands.len());
        let mut missing = 0usize;
        let mut first = None;
        for (i, s) in model.strands.iter().enumerate() {
            match self.region_of(s.root_uv) {
                Some(r) => out.push(r),
                None => {
                    missing += 1;
                    first.get_or_insert((i, s.root_uv));
                    out.push(0);
                }
            }
        }
        if let Some((i, uv)) = first {
            return Err(GeometryError::Invalid(format!(
                "{missing} strand root(s) fall on scalp texels of no region (first: strand {i} at \
                 uv {uv:?}); paint them a table colour or set \"default_region\""
            )));
        }
        Ok(out)
    }
}

/// Colour of the "front" region of [`example_texture`].
pub const EXAMPLE_FRONT: [u8; 3] = [255, 0, 0];
/// Colour of the "back" region (the rest of the head) of [`example_texture`].
pub const EXAMPLE_BACK: [u8; 3] = [0, 0, 255];

/// The example scalp texture of `data/scalp_regions.png`: "front" (red) where the spherical
/// root direction faces forward, d.z > 0.3 (with d from [`crate::strands::spherical_direction`]),
/// i.e. the forehead, fringe and front temples; "back" (blue) everywhere else: crown, sides
/// behind the temples and the back. The boundary is thus a smooth curve in UV centred on the
/// middle column, like the front/rest split of Nagasawa et al. 2018, figure 2.
pub fn example_texture(width: u32, height: u32) -> RgbImage {
    RgbImage::from_fn(width, height, |x, y| {
        let uv = [
            (x as f64 + 0.5) / width as f64,
            (y as f64 + 0.5) / height as f64,
        ];
        let d = crate::strands::spherical_direction(uv);
        image::Rgb(if d.z > 0.3 {
            EXAMPLE_FRONT
        } else {
            EXAMPLE_BACK
        })
    })
}

/// The table of [`example_texture`] (texture file name `scalp_regions.png`).
pub fn example_spec() -> ScalpSpec {
    ScalpSpec {
        texture: PathBuf::from("scalp_regions.png"),
        regions: vec![
            RegionColour {
                name: "front".into(),
                colour: Colour(EXAMPLE_FRONT),
            },
            RegionColour {
                name: "back".into(),
                colour: Colour(EXAMPLE_BACK),
            },
        ],
        tolerance: default_tolerance(),
        default_region: None,
    }
}
