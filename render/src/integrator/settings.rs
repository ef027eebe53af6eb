//! What a render is given and what it returns: the shading modes and options
//! ([`RenderSettings`]), the scene as the integrators see it ([`RenderScene`]), the image with
//! its AOVs and statistics ([`RenderOutput`]).
use super::*;
use crate::error::SceneError;

/// Shading mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Marschner single scattering + Zinke dual scattering.
    Dual,
    /// Marschner single scattering with hard shadows, no multiple scattering.
    Single,
    /// Brute-force path tracing among the fibres (the reference).
    Path,
}

impl std::str::FromStr for Mode {
    type Err = SceneError;
    fn from_str(s: &str) -> Result<Mode, SceneError> {
        match s {
            "dual" => Ok(Mode::Dual),
            "single" => Ok(Mode::Single),
            "path" => Ok(Mode::Path),
            _ => Err(SceneError(format!(
                "mode must be \"dual\", \"single\" or \"path\", got \"{s}\""
            ))),
        }
    }
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::Dual => "dual",
            Mode::Single => "single",
            Mode::Path => "path",
        }
    }
}

/// How `dual` and `single` modes shade a pixel's camera samples (`path` always shades every
/// sample: its noise is its random walk, not the coverage).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shading {
    /// Every camera hit is shaded (lights, dual terms, ambient) on its own.
    PerSample,
    /// Decoupled shading (as MSAA and REYES renderers shade): a pixel's camera hits are
    /// grouped by fibre element (strand, segment) and each group is shaded once, at the
    /// group's hit nearest the centroid of its hits' entry points, weighted by the number of
    /// hits in the group. The far-field fibre model is the same across a fibre's width and the
    /// tangent is the segment's, so within a pixel the hits of one segment differ only in
    /// their light counts (shadow edges), ambient grid lookups and t along the strand: the
    /// representative's values stand for all of them (docs/reference.md "Shading per fibre element" measures the difference: the shadow edges, about 0.5 mean per-pixel
    /// Delta E00 on the bench crop).
    PerFibre,
    /// As [`Shading::PerFibre`] for the ambient term only (one lookup per fibre element per
    /// pixel, at the same representative); the lights (fibre counts, Marschner and dual
    /// scattering) per sample, so shadow edges inside the pixel are resolved exactly. The
    /// ambient is smooth across a fibre's width (density grids): on the bench crop it differs
    /// from per-sample by 0.01 mean per-pixel Delta E00 at convergence.
    PerFibreAmbient,
    /// As [`Shading::PerFibre`], except that every sample keeps its own fibre counts toward
    /// the lights (its visibility: shadow edges inside the pixel stay exact, as with
    /// [`Shading::PerFibreAmbient`]); the lights' Marschner and dual-scattering response is
    /// evaluated once per group and distinct set of counts, at the representative's frame
    /// (tangent, t, wo), and the ambient once per group. What is shared is the far-field
    /// response, which within a pixel's part of one segment varies only with the blended
    /// tangent and t (docs/reference.md "Shading per fibre element" measures it).
    PerFibreCounts,
}

impl std::str::FromStr for Shading {
    type Err = SceneError;
    fn from_str(s: &str) -> Result<Shading, SceneError> {
        match s {
            "per-sample" => Ok(Shading::PerSample),
            "per-fibre" => Ok(Shading::PerFibre),
            "per-fibre-ambient" => Ok(Shading::PerFibreAmbient),
            "per-fibre-counts" => Ok(Shading::PerFibreCounts),
            _ => Err(SceneError(format!("shading must be \"per-sample\", \"per-fibre\", \"per-fibre-ambient\" or \"per-fibre-counts\", got \"{s}\""))),
        }
    }
}

impl Shading {
    pub fn name(self) -> &'static str {
        match self {
            Shading::PerSample => "per-sample",
            Shading::PerFibre => "per-fibre",
            Shading::PerFibreAmbient => "per-fibre-ambient",
            Shading::PerFibreCounts => "per-fibre-counts",
        }
    }

    /// The lights' part of the shading of a pixel whose hits [`group_hits`] grouped per fibre
    /// element: calls `f(frame, count, weight)` for every light evaluation the integrator makes,
    /// with `frame` the sample whose tangent, t and wo the response is evaluated with, `count`
    /// the sample whose fibre counts (visibility) it uses (indices into
    /// [`PixelSamples::samples`]) and `weight` the hits it stands for. The planner's
    /// `split_light` evaluates the lights through it; `render_pixel` makes the same
    /// evaluations in its own loops (with a cache of responses for per-fibre-counts), and the
    /// planner's test checks the two agree to 1e-9 for every shading.
    pub(crate) fn light_points(self, px: &PixelSamples, mut f: impl FnMut(usize, usize, u32)) {
        match self {
            Shading::PerFibre => px.groups.iter().for_each(|g| f(g.rep, g.rep, g.weight)),
            Shading::PerSample | Shading::PerFibreAmbient | Shading::PerFibreCounts => {
                for (i, s) in px.samples.iter().enumerate() {
                    if s.is_some() {
                        let frame = if self == Shading::PerFibreCounts {
                            px.groups[px.member[i] as usize].rep
                        } else {
                            i
                        };
                        f(frame, i, 1);
                    }
                }
            }
        }
    }
}

/// How `dual` mode finds n, the fibres between a shading point and a directional light.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FibreCount {
    /// Exact: a shadow ray through the BVH counting distinct fibre crossings.
    Rays,
    /// The expected count from a density grid (one per light), trilinearly interpolated.
    Grid,
}

/// Per-strand absorption: sigma_a (per unit radius, RGB) at t along a strand, and the strand's
/// region index (for the region AOV).
pub trait StrandAbsorption: Send + Sync {
    fn sigma_a(&self, strand: usize, t: f64) -> [f64; 3];
    fn region(&self, strand: usize) -> usize;
}

/// The same sigma_a for every strand and t (tests, simple scenes).
pub struct UniformAbsorption(pub [f64; 3]);

impl StrandAbsorption for UniformAbsorption {
    fn sigma_a(&self, _strand: usize, _t: f64) -> [f64; 3] {
        self.0
    }
    fn region(&self, _strand: usize) -> usize {
        0
    }
}

/// Everything a render needs, with the geometry already in a BVH.
pub struct RenderScene {
    pub bvh: Bvh,
    pub camera: Camera,
    pub lights: Vec<DirectionalLight>,
    /// Uniform environment radiance, linear RGB.
    pub ambient: [f64; 3],
    /// What camera rays that miss the hair see, linear RGB.
    pub background: [f64; 3],
    pub shading: DualScattering,
    pub absorption: Box<dyn StrandAbsorption>,
}

/// Render settings besides the camera's image size.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderSettings {
    pub spp: u32,
    pub mode: Mode,
    pub seed: u64,
    /// Path mode: the longest path (Russian roulette ends most paths far earlier).
    pub max_bounces: u32,
    /// Path mode: bounces before Russian roulette starts.
    pub rr_start: u32,
    pub fibre_count: FibreCount,
    /// Directions used for the ambient occlusion estimate of `dual` and `single`.
    pub ambient_directions: usize,
    /// How the ambient estimate finds the fibres toward each of its directions: the density
    /// grids (default) or exact shadow rays (one per direction per sample: slow, a check).
    pub ambient_count: FibreCount,
    /// Voxel budget of each density grid.
    pub grid_voxels: usize,
    /// `dual` with `FibreCount::Rays`: the light's fibre count stops at the cap of
    /// [`DualScattering::count_cap`] for this bound (the light through that many fibres is at
    /// most `count_bound` of the unattenuated light in every channel; the radiance then differs
    /// from exact counting by at most `count_bound` d_f times the scattered light's shading).
    /// 0 (the default): exact counts, except that with d_f = 0 (global scattering off) the
    /// count is an any-hit test, which is exact.
    pub count_bound: f64,
    /// `dual` and `single`: shade every camera hit, or share work once per fibre element per
    /// pixel (everything but each sample's light counts: the default, whose difference from
    /// per-sample is negligible; the ambient only; or all of it), docs/reference.md "    /// shading per fibre per pixel"; see [`Shading`]. Ignored by `path`.
    pub shading: Shading,
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            spp: 16,
            mode: Mode::Dual,
            seed: 1,
            max_bounces: 256,
            rr_start: 6,
            fibre_count: FibreCount::Rays,
            ambient_directions: 16,
            ambient_count: FibreCount::Grid,
            grid_voxels: 200_000,
            count_bound: 0.0,
            shading: Shading::PerFibreCounts,
        }
    }
}

impl RenderSettings {
    pub fn validate(&self) -> Result<(), SceneError> {
        if self.spp == 0 {
            return Err("render.spp must be at least 1".into());
        }
        if self.max_bounces == 0 {
            return Err("render.max_bounces must be at least 1".into());
        }
        if self.ambient_directions == 0 || self.ambient_directions > 256 {
            return Err(SceneError(format!(
                "render.ambient_directions must be in 1..=256, got {}",
                self.ambient_directions
            )));
        }
        if !(self.count_bound >= 0.0 && self.count_bound < 1.0) {
            return Err(SceneError(format!(
                "render.count_bound must be in [0, 1), got {}",
                self.count_bound
            )));
        }
        if self.grid_voxels < 64 {
            return Err(SceneError(format!(
                "render.grid_voxels must be at least 64, got {}",
                self.grid_voxels
            )));
        }
        Ok(())
    }
}

/// Timing and counts of one render.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RenderStats {
    /// Density grids and other set-up, seconds.
    pub setup_seconds: f64,
    /// The image loop, seconds.
    pub render_seconds: f64,
    pub samples: u64,
    pub hair_samples: u64,
    /// Shadings done: one per hair sample, except `dual` and `single` with
    /// [`Shading::PerFibre`], one per fibre element per pixel (with
    /// [`Shading::PerFibreAmbient`] and an environment, or [`Shading::PerFibreCounts`]: the
    /// ambient evaluations, one per fibre element per pixel; the lights' counts are evaluated
    /// once per hair sample, and with per-fibre-ambient their response too).
    pub shadings: u64,
}

/// The image and its AOVs (per pixel, row-major from the top left).
pub struct RenderOutput {
    pub image: Image,
    /// Fraction of the pixel's samples that met a fibre.
    pub coverage: Vec<f64>,
    /// Mean t (0 root, 1 tip) of the fibre samples; NaN where no sample met a fibre.
    pub t: Vec<f64>,
    /// The region index met by most of the pixel's fibre samples.
    pub region: Vec<Option<usize>>,
    pub stats: RenderStats,
}
