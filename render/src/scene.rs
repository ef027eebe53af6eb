//! Scene files (JSON): hair source, transform, fibre parameters, scalp regions with melanin
//! curves, camera, lights, ambient, background and render settings.
//!
//! Every object rejects unknown keys (serde's message names the key); values are validated
//! with messages naming the key (`render.spp must be at least 1, got -1`); files are resolved
//! relative to the scene file and named in errors. The schema is documented in
//! docs/guide/scenes.md and by example in data/swatch.json and data/head.json.
use crate::bvh::{Bvh, FiberGeometry};
use crate::camera::{Camera, CameraSpec};
use crate::dual_scattering::TableResolution;
use crate::generate::{self, HeadSpec, SwatchSpec};
use crate::hair_file;
use crate::integrator::{
    DualScattering, FibreCount, Mode, RenderScene, RenderSettings, Shading, StrandAbsorption,
};
use crate::light::{check_rgb, DirectionalLight, LightSpec};
use crate::scalp::ScalpSpec;
use crate::strand_melanin::{Curve, RegionMelanin, StrandMelanin};
use crate::strands::{HairModel, Transform, UvProjection};
use crate::tfx::{self, TfxOptions};
use melanin_physics::fiber_config::FiberConfig;
use melanin_physics::fit_file::{CurveKind, FitCurves, MelaninCurve};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Largest image [`SceneFile::settings`] accepts ([`crate::camera::MAX_PIXELS`]); larger sizes
/// are refused with an error naming the keys, before any buffer is sized.
pub use crate::camera::MAX_PIXELS;

/// Largest `render.grid_voxels` [`SceneFile::settings`] accepts (2^26 = 67 M voxels; the
/// default is 200 000).
pub const MAX_GRID_VOXELS: u64 = 1 << 26;

pub use crate::error::SceneError;

fn err<T>(m: impl Into<String>) -> Result<T, SceneError> {
    Err(SceneError(m.into()))
}

/// Where the strands come from: exactly one of `swatch`, `head` or `file`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HairSpec {
    /// A generated flat swatch (generate.rs; every key optional).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub swatch: Option<SwatchSpec>,
    /// A generated head (generate.rs; every key optional).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub head: Option<HeadSpec>,
    /// A hair file, relative to the scene file: .hair (Cem Yuksel), .tfx or .tfxproj (TressFX).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<PathBuf>,
    /// Fibre radius in world units after the transform, replacing the source's radius.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
    /// Root UV projection for a file ("spherical" or "planar"); default: the reader's own
    /// (the file's UVs, else spherical about the fitted head centre).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uv: Option<UvProjection>,
    /// Applied to the strands (scale, rotate_deg, translate).
    #[serde(default)]
    pub transform: Transform,
}

/// Integer-valued settings are read as i64 so that a negative value is reported with its key
/// rather than as a bare serde type error.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RenderSpec {
    pub width: i64,
    pub height: i64,
    #[serde(default = "default_spp")]
    pub spp: i64,
    /// "dual", "single" or "path".
    #[serde(default = "default_mode")]
    pub mode: String,
    #[serde(default = "default_seed")]
    pub seed: i64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_bounces: Option<i64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rr_start: Option<i64>,
    /// "rays" (exact shadow-ray counts, default) or "grid" (density grid).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fibre_count: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ambient_directions: Option<i64>,
    /// "grid" (default) or "rays" (exact counts per ambient direction: slow).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ambient_count: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grid_voxels: Option<i64>,
    /// `dual` and `single`: "per-fibre-counts" (default), "per-fibre-ambient", "per-sample" or "per-fibre"; see
    /// `integrator::Shading`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shading: Option<String>,
}

fn default_spp() -> i64 {
    16
}
fn default_mode() -> String {
    "dual".into()
}
fn default_seed() -> i64 {
    1
}

/// The scene file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneSpec {
    pub hair: HairSpec,
    /// The fibre model and its parameters (melanin_physics::fiber_config; every key optional).
    #[serde(default)]
    pub fiber: FiberConfig,
    /// A colour-coded scalp texture and its colour -> region table (texture relative to the
    /// scene file). Without it there must be exactly one region, used for every strand.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scalp: Option<ScalpSpec>,
    /// Melanin per region: name, eumelanin and pheomelanin (a number or knots over t), jitter.
    pub regions: Vec<RegionMelanin>,
    /// Seed of the per-strand melanin jitter.
    #[serde(default = "default_seed")]
    pub jitter_seed: i64,
    pub camera: CameraSpec,
    #[serde(default)]
    pub lights: Vec<LightSpec>,
    /// Uniform environment radiance, linear RGB.
    #[serde(default)]
    pub ambient: [f64; 3],
    /// Seen by camera rays that miss the hair, linear RGB.
    #[serde(default)]
    pub background: [f64; 3],
    pub render: RenderSpec,
}

/// A parsed scene file and the folder its relative paths start from.
#[derive(Clone, Debug)]
pub struct SceneFile {
    pub spec: SceneSpec,
    pub path: PathBuf,
    pub base_dir: PathBuf,
}

/// Command-line overrides of the scene's render settings.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Overrides {
    pub mode: Option<Mode>,
    pub spp: Option<u32>,
    pub width: Option<u32>,
    pub height: Option<u32>,
}

impl SceneFile {
    /// Reads and parses a scene file (no other file is touched yet).
    pub fn load(path: &Path) -> Result<SceneFile, SceneError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| SceneError(format!("{}: cannot read the scene: {e}", path.display())))?;
        SceneFile::parse(&text, path)
    }

    /// Parses scene JSON; `path` names it in errors and sets the base folder.
    pub fn parse(text: &str, path: &Path) -> Result<SceneFile, SceneError> {
        let spec: SceneSpec = serde_json::from_str(text)
            .map_err(|e| SceneError(format!("{}: {e}", path.display())))?;
        let base_dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Ok(SceneFile {
            spec,
            path: path.to_path_buf(),
            base_dir,
        })
    }

    /// Replaces the melanin curves of the regions named in a `melanin-fit/1` result. Returns
    /// warnings (scene regions the fit does not cover keep their own melanin; fit regions the
    /// scene does not have are ignored).
    pub fn apply_fit(&mut self, fit: &FitMelanin) -> Vec<String> {
        let mut warnings = Vec::new();
        for r in &mut self.spec.regions {
            match fit.regions.iter().find(|f| f.0 == r.name) {
                Some((_, e, p)) => {
                    r.eumelanin = e.clone();
                    r.pheomelanin = p.clone();
                }
                None => warnings.push(format!(
                    "region \"{}\" is not in the fit: it keeps the scene's melanin",
                    r.name
                )),
            }
        }
        for (name, _, _) in &fit.regions {
            if !self.spec.regions.iter().any(|r| &r.name == name) {
                warnings.push(format!(
                    "fit region \"{name}\" is not a region of the scene: ignored"
                ));
            }
        }
        warnings
    }

    /// The render settings after command-line overrides, validated: an image of at most
    /// [`MAX_PIXELS`] pixels, a density grid of at most [`MAX_GRID_VOXELS`] voxels.
    pub fn settings(&self, o: &Overrides) -> Result<(RenderSettings, u32, u32), SceneError> {
        let r = &self.spec.render;
        let pos = |key: &str, v: i64, min: i64| -> Result<u32, SceneError> {
            if v < min || v > u32::MAX as i64 {
                return err(format!("render.{key} must be an integer >= {min}, got {v}"));
            }
            Ok(v as u32)
        };
        let mut s = RenderSettings {
            spp: pos("spp", r.spp, 1)?,
            mode: r
                .mode
                .parse::<Mode>()
                .map_err(|e| SceneError(format!("render.{e}")))?,
            seed: if r.seed < 0 {
                return err(format!("render.seed must be >= 0, got {}", r.seed));
            } else {
                r.seed as u64
            },
            ..RenderSettings::default()
        };
        if let Some(v) = r.max_bounces {
            s.max_bounces = pos("max_bounces", v, 1)?;
        }
        if let Some(v) = r.rr_start {
            s.rr_start = pos("rr_start", v, 0)?;
        }
        if let Some(v) = r.ambient_directions {
            s.ambient_directions = pos("ambient_directions", v, 1)? as usize;
        }
        if let Some(v) = r.grid_voxels {
            s.grid_voxels = pos("grid_voxels", v, 64)? as usize;
            if s.grid_voxels as u64 > MAX_GRID_VOXELS {
                return err(format!(
                    "render.grid_voxels must be at most {MAX_GRID_VOXELS}, got {v}"
                ));
            }
        }
        let count = |key: &str, f: &str| match f {
            "rays" => Ok(FibreCount::Rays),
            "grid" => Ok(FibreCount::Grid),
            _ => err(format!(
                "render.{key} must be \"rays\" or \"grid\", got \"{f}\""
            )),
        };
        if let Some(f) = &r.fibre_count {
            s.fibre_count = count("fibre_count", f)?;
        }
        if let Some(f) = &r.ambient_count {
            s.ambient_count = count("ambient_count", f)?;
        }
        if let Some(f) = &r.shading {
            s.shading = f
                .parse::<Shading>()
                .map_err(|e| SceneError(format!("render.{e}")))?;
        }
        let mut w = pos("width", r.width, 1)?;
        let mut h = pos("height", r.height, 1)?;
        if let Some(m) = o.mode {
            s.mode = m;
        }
        if let Some(v) = o.spp {
            if v == 0 {
                return err("--spp must be at least 1");
            }
            s.spp = v;
        }
        if let Some(v) = o.width {
            w = v;
        }
        if let Some(v) = o.height {
            h = v;
        }
        if w == 0 || h == 0 {
            return err(format!("image size must be positive, got {w} x {h}"));
        }
        if w as u64 * h as u64 > MAX_PIXELS {
            return err(format!(
                "image size render.width x render.height (or --width x --height) = {w} x {h} = {} \
                 pixels exceeds the limit of {MAX_PIXELS} (16384 x 16384)",
                w as u64 * h as u64
            ));
        }
        s.validate()?;
        Ok((s, w, h))
    }

    fn resolve(&self, p: &Path) -> PathBuf {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.base_dir.join(p)
        }
    }

    /// Loads (or generates) the strands, transformed.
    pub fn hair_model(&self) -> Result<HairModel, SceneError> {
        let h = &self.spec.hair;
        let sources = h.swatch.is_some() as u8 + h.head.is_some() as u8 + h.file.is_some() as u8;
        if sources != 1 {
            return err(format!(
                "{}: hair must have exactly one of \"swatch\", \"head\" or \"file\" (found {sources})",
                self.path.display()
            ));
        }
        let geo = |e: crate::strands::GeometryError| SceneError(e.to_string());
        let mut model = if let Some(s) = &h.swatch {
            generate::swatch(s).map_err(geo)?
        } else if let Some(s) = &h.head {
            generate::head(s).map_err(geo)?
        } else {
            let file = h.file.as_ref().expect("one source");
            let p = self.resolve(file);
            if !p.exists() {
                return err(format!("hair.file: {} does not exist", p.display()));
            }
            let ext = p
                .extension()
                .and_then(|e| e.to_str())
                .map(str::to_ascii_lowercase)
                .unwrap_or_default();
            let mut m = match ext.as_str() {
                "hair" => hair_file::read_hair(&p).map_err(geo)?,
                "tfx" => tfx::read_tfx(&p).map_err(geo)?,
                "tfxproj" => {
                    tfx::read_tfxproj(&p, &TfxOptions::default())
                        .map_err(geo)?
                        .model
                }
                _ => {
                    return err(format!(
                        "hair.file: {} must be a .hair, .tfx or .tfxproj file",
                        p.display()
                    ))
                }
            };
            if let Some(uv) = h.uv {
                m.assign_uv(uv);
            }
            m
        };
        model.transform(&h.transform).map_err(geo)?;
        if let Some(r) = h.radius {
            model
                .set_radius(r)
                .map_err(|e| SceneError(format!("hair.radius: {e}")))?;
        }
        if model.strands.is_empty() {
            return err("hair: the model has no strands");
        }
        // The transform is checked (finite, scale > 0) but its result can still overflow or
        // collapse (scale 1e308, 1e-300): the renderer must never see such points.
        model.validate().map_err(|e| {
            SceneError(format!(
                "hair: the model after hair.transform and hair.radius is not renderable ({e}); \
                 use a transform.scale of ordinary magnitude"
            ))
        })?;
        Ok(model)
    }

    /// Everything the scene file describes, validated and loaded, before the strands go into a
    /// BVH: settings (after `overrides`), camera, lights, ambient, background, fibre
    /// parameters, the hair model and its per-strand melanin. The shared first half of
    /// [`SceneFile::build`] and of the planner's culled build.
    pub fn parts(&self, overrides: &Overrides) -> Result<SceneParts, SceneError> {
        let (settings, width, height) = self.settings(overrides)?;
        let sp = &self.spec;
        let camera = sp.camera.to_camera(width, height)?;
        let lights = sp
            .lights
            .iter()
            .enumerate()
            .map(|(i, l)| l.to_light(&format!("lights[{i}]")))
            .collect::<Result<Vec<_>, _>>()?;
        let ambient = check_rgb("ambient", sp.ambient)?;
        let background = check_rgb("background", sp.background)?;
        if sp.jitter_seed < 0 {
            return err(format!("jitter_seed must be >= 0, got {}", sp.jitter_seed));
        }
        let params = sp.fiber;
        let model = self.hair_model()?;
        let scalp = match &sp.scalp {
            None => None,
            Some(s) => Some(
                s.load(&self.base_dir)
                    .map_err(|e| SceneError(format!("scalp: {e}")))?,
            ),
        };
        if sp.regions.is_empty() {
            return err("regions: at least one region is needed");
        }
        let melanin = StrandMelanin::for_model(
            &model,
            sp.regions.clone(),
            scalp.as_ref(),
            sp.jitter_seed as u64,
        )
        .map_err(|e| SceneError(format!("regions: {e}")))?;
        let region_colours = region_colours(&melanin, sp.scalp.as_ref());
        Ok(SceneParts {
            settings,
            width,
            height,
            camera,
            lights,
            ambient,
            background,
            params,
            model,
            melanin,
            region_colours,
        })
    }

    /// Builds the renderable scene (geometry in a BVH, melanin per strand, shading model with
    /// the default dual-scattering table): [`SceneFile::parts`] then [`SceneParts::assemble`]
    /// with every strand.
    pub fn build(
        &self,
        overrides: &Overrides,
    ) -> Result<(RenderScene, RenderSettings, SceneInfo), SceneError> {
        self.parts(overrides)?
            .assemble(None, TableResolution::default())
    }
}

impl SceneParts {
    /// The second half of every scene build ([`SceneFile::build`] and the planner's culled
    /// build): the strands whose `keep` flag is set (every strand for None) into the BVH, the
    /// fibre model with a dual-scattering table of resolution `table`, and the melanin per kept
    /// strand (a culled strand set keeps each strand's melanin and jitter, which are seeded by
    /// its index in the full model). Errors when no strand is kept or `table` is invalid.
    pub fn assemble(
        self,
        keep: Option<&[bool]>,
        table: TableResolution,
    ) -> Result<(RenderScene, RenderSettings, SceneInfo), SceneError> {
        table.validate().map_err(|e| SceneError(e.0))?;
        let SceneParts {
            settings,
            camera,
            lights,
            ambient,
            background,
            params,
            model,
            melanin,
            region_colours,
            ..
        } = self;
        if keep.is_some_and(|k| k.len() != model.strands.len()) {
            return err(format!(
                "internal: a keep list of {} flags for {} strands",
                keep.map_or(0, |k| k.len()),
                model.strands.len()
            ));
        }
        let mut geom = FiberGeometry::new();
        let mut map = Vec::with_capacity(model.strands.len());
        for (i, s) in model.strands.iter().enumerate() {
            if keep.is_none_or(|k| k[i]) {
                geom.push_strand(&s.points, &s.t_at_points(), s.radius);
                map.push(i);
            }
        }
        if map.is_empty() {
            return err("no strand is in view (every strand was culled)");
        }
        let info = SceneInfo {
            strands: map.len(),
            segments: geom.segment_count(),
            region_names: melanin.regions().iter().map(|r| r.name.clone()).collect(),
            region_colours,
        };
        let absorption: Box<dyn StrandAbsorption> = if map.len() == model.strands.len() {
            Box::new(melanin)
        } else {
            Box::new(CulledAbsorption {
                inner: melanin,
                map,
            })
        };
        let scene = RenderScene {
            bvh: Bvh::build(geom),
            camera,
            lights,
            ambient,
            background,
            shading: DualScattering::with_resolution(
                params
                    .build()
                    .map_err(|e| SceneError(format!("fiber: {e}")))?,
                table,
            ),
            absorption,
        };
        Ok((scene, settings, info))
    }
}

/// The absorption of a culled model: strand i of the culled BVH is strand `map[i]` of the full
/// model, so per-strand jitter (seeded by the full model's index) is unchanged.
pub struct CulledAbsorption {
    pub inner: StrandMelanin,
    pub map: Vec<usize>,
}

impl StrandAbsorption for CulledAbsorption {
    fn sigma_a(&self, strand: usize, t: f64) -> [f64; 3] {
        self.inner.sigma_a(self.map[strand], t)
    }
    fn region(&self, strand: usize) -> usize {
        self.inner.region_of_strand(self.map[strand])
    }
}

/// The validated, loaded parts of a scene file, from [`SceneFile::parts`].
pub struct SceneParts {
    pub settings: RenderSettings,
    /// Image size in pixels (after overrides).
    pub width: u32,
    pub height: u32,
    pub camera: Camera,
    pub lights: Vec<DirectionalLight>,
    pub ambient: [f64; 3],
    pub background: [f64; 3],
    pub params: FiberConfig,
    pub model: HairModel,
    pub melanin: StrandMelanin,
    /// Colour of each region in the region AOV (as [`SceneInfo::region_colours`]).
    pub region_colours: Vec<[u8; 3]>,
}

/// Facts about a built scene, for messages and AOVs.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneInfo {
    pub strands: usize,
    pub segments: usize,
    pub region_names: Vec<String>,
    /// Colour of each region in the region AOV: its scalp table colour, else a fixed palette.
    pub region_colours: Vec<[u8; 3]>,
}

fn region_colours(m: &StrandMelanin, scalp: Option<&ScalpSpec>) -> Vec<[u8; 3]> {
    const PALETTE: [[u8; 3]; 6] = [
        [255, 0, 0],
        [0, 0, 255],
        [0, 200, 0],
        [255, 200, 0],
        [200, 0, 255],
        [0, 200, 200],
    ];
    m.regions()
        .iter()
        .enumerate()
        .map(|(i, r)| {
            scalp
                .and_then(|s| s.regions.iter().find(|c| c.name == r.name))
                .map(|c| c.colour.0)
                .unwrap_or(PALETTE[i % PALETTE.len()])
        })
        .collect()
}

/// The renderer reads per-strand absorption through [`StrandAbsorption`].
impl StrandAbsorption for StrandMelanin {
    fn sigma_a(&self, strand: usize, t: f64) -> [f64; 3] {
        StrandMelanin::sigma_a(self, strand, t)
    }
    fn region(&self, strand: usize) -> usize {
        self.region_of_strand(strand)
    }
}

/// Melanin curves read from a `melanin-fit/1` result: (region name, eumelanin, pheomelanin),
/// sorted by region name.
#[derive(Clone, Debug, PartialEq)]
pub struct FitMelanin {
    pub regions: Vec<(String, Curve, Curve)>,
}

impl FitMelanin {
    /// Reads a fit result. Only `schema` and `regions` are read; other keys (exposure,
    /// residuals, ...) belong to the fitter and are ignored.
    pub fn load(path: &Path) -> Result<FitMelanin, SceneError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| SceneError(format!("{}: cannot read the fit: {e}", path.display())))?;
        FitMelanin::parse(&text, path)
    }

    /// Parses a fit result with [`FitCurves::parse`] (its checks and messages, prefixed with
    /// `path`) and turns its curves into scene curves ([`FitMelanin::from_curves`]).
    pub fn parse(text: &str, path: &Path) -> Result<FitMelanin, SceneError> {
        let doc =
            FitCurves::parse(text).map_err(|e| SceneError(format!("{}: {e}", path.display())))?;
        Ok(FitMelanin::from_curves(&doc))
    }

    /// The scene curves of a fit's melanin (as [`FitCurves::parse`] checked them): one knot a
    /// [`Curve::Constant`], more a [`Curve::Linear`] through them ([`CurveKind`]).
    pub fn from_curves(doc: &FitCurves) -> FitMelanin {
        let curve = |c: &MelaninCurve| match (c.kind(), c.value.first()) {
            (CurveKind::Constant, Some(&v)) => Curve::Constant(v),
            _ => Curve::Linear(c.knots().collect()),
        };
        FitMelanin {
            regions: doc
                .regions
                .iter()
                .map(|(name, r)| (name.clone(), curve(&r.eumelanin), curve(&r.pheomelanin)))
                .collect(),
        }
    }
}
