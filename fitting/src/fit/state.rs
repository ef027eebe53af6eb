//! What a fit produces: its errors, the fitted curves per region, the observations with their
//! predictions, the end points of random starts, and the whole fit state with its per-pixel
//! prediction.
use crate::binning::RegionGeometry;
use crate::objective::Physical;
use crate::spec::{FitSpec, SpecError, DEFAULT_DEPTH};
use crate::surrogate::{depth_weights, Tables};
use glam::DVec3;

/// Errors of a fit: bad input (spec against photo) or an impossible fit.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    #[error("{0}")]
    Spec(#[from] SpecError),
    #[error("{0}")]
    Input(String),
}

/// Fitted curves of one region.
#[derive(Clone, Debug)]
pub struct RegionResult {
    pub name: String,
    pub knots_t: Vec<f64>,
    pub rho_e: Vec<f64>,
    pub rho_p: Vec<f64>,
    pub std_e: Vec<f64>,
    pub std_p: Vec<f64>,
    /// Usable and clipped pixels.
    pub pixels: usize,
    pub clipped: usize,
    /// Observed t-range of the region's pixels.
    pub t_min: f64,
    pub t_max: f64,
}

/// One observation with its fitted prediction (for reports).
#[derive(Clone, Debug)]
pub struct ObservationReport {
    pub region: usize,
    pub t: f64,
    pub pixels: usize,
    pub observed: [f64; 3],
    pub predicted: [f64; 3],
}

/// Where one random start of the solver ended ([`crate::solver::FitOptions::random_starts`]).
#[derive(Clone, Debug)]
pub struct StartEnd {
    /// rho_e and rho_p at the knots, per region: [region][knot].
    pub rho_e: Vec<Vec<f64>>,
    pub rho_p: Vec<Vec<f64>>,
    /// Its cost, and the cost of the answer (the best of all starts).
    pub cost: f64,
}

/// Everything a fit produced; result.rs writes it as `melanin-fit/1`, compare.rs draws it.
pub struct FitState {
    pub spec: FitSpec,
    pub width: usize,
    pub height: usize,
    pub regions: Vec<RegionResult>,
    pub geometry: Vec<RegionGeometry>,
    pub tables: Tables,
    pub physical: Physical,
    /// Whether the light's depth follows the occlusion law per strand direction (`model.depth`
    /// "auto" or "fit"; `physical.depth` is then its factor times DEFAULT_DEPTH), and the
    /// pixel-weighted mean depth to the light over the fitted bins.
    pub depth_law: bool,
    pub mean_light_depth: f64,
    pub observations: Vec<ObservationReport>,
    /// The light direction used (camera space) and how it was known.
    pub light_dir: DVec3,
    pub light_source: &'static str,
    /// Light "auto": the search's spread and counts (None for a given light).
    pub light_search: Option<crate::light_search::SearchReport>,
    /// "value", "reference", "chart" or "highlights".
    pub exposure_source: &'static str,
    /// What the chart said (exposure "chart"): gains, per-patch residuals.
    pub chart: Option<crate::chart::ChartCalibration>,
    /// How the photo was decoded: "srgb" or "linear" (or "chart", with `response`).
    pub decoding: &'static str,
    /// The camera response the photo was linearised with (`photo_encoding` "chart").
    pub response: Option<crate::response::Response>,
    /// Relative std of the exposure (0 when given).
    pub exposure_rel_std: f64,
    /// "given" (spec `model.ambient` a number) or "fitted".
    pub ambient_source: &'static str,
    /// Std of ln(ambient) (0 when given): 0.1 is 10%.
    pub ambient_log_std: f64,
    /// End points of the random starts (empty unless asked for), and the cost of the answer.
    pub random_starts: Vec<StartEnd>,
    pub random_seed: u64,
    pub best_cost: f64,
    /// Mean squared weighted residual of the data (1 = as good as the noise model expects).
    pub loss: f64,
    pub iterations: u64,
    /// Wall seconds of the fit itself (everything after the photo is decoded).
    pub seconds: f64,
    /// (stage, seconds).
    pub times: Vec<(String, f64)>,
    pub warnings: Vec<String>,
    pub noise: f64,
}

impl FitState {
    /// Per-pixel prediction of region r (the surrogate's pixel model with the fitted melanin,
    /// exposure, ambient and depth): (pixel index, linear RGB).
    pub fn predict_pixels(&self, r: usize) -> Vec<(u32, [f64; 3])> {
        self.predict_pixels_every(r, 1)
    }

    /// [`FitState::predict_pixels`] for every `step`-th pixel of region r (in the region's
    /// pixel order, the first included; `step` 0 is read as 1): the same values, on a subset.
    pub fn predict_pixels_every(&self, r: usize, step: usize) -> Vec<(u32, [f64; 3])> {
        let ph = &self.physical;
        use rayon::prelude::*;
        self.geometry[r]
            .pixels
            .par_iter()
            .step_by(step.max(1))
            .map(|p| {
                // The pixel's own light depth (its angle bin's, by the occlusion law, unless the
                // spec gave one number).
                let k = if self.depth_law {
                    self.tables.light_depth[p.bin as usize] / DEFAULT_DEPTH
                } else {
                    1.0
                };
                let dw = depth_weights(ph.depth * k, self.tables.config.layers);
                let t = p.t as f64;
                let s = melanin_physics::absorption::sigma_a_rho(
                    crate::objective::curve(&ph.rho_e[r], t),
                    crate::objective::curve(&ph.rho_p[r], t),
                );
                let light = self.tables.light[p.bin as usize]
                    .as_ref()
                    .expect("needed bin built");
                let r_lobe = self.tables.r_lobe[p.bin as usize];
                let up =
                    crate::surrogate::bin_centre(p.bin as usize, self.tables.config.angle_bins)
                        .sin();
                let v = [0, 1, 2].map(|c| {
                    let mut v = (ph.specular - 1.0) * r_lobe * dw[0];
                    // As in Objective::response: no negative radiance.
                    for (j, w) in dw.iter().enumerate() {
                        v += w * light[j].eval(s[c]);
                    }
                    v += crate::objective::environment_response(
                        &self.tables,
                        &self.tables.ambient,
                        ph,
                        up,
                        s[c],
                        c,
                    );
                    ph.exposure[c] * v.max(0.0)
                });
                (p.index, v)
            })
            .collect()
    }

    /// White balance: the per-channel exposure over its mean (1, 1, 1 unless a reference patch
    /// set it).
    pub fn white_balance(&self) -> [f64; 3] {
        let e = self.physical.exposure;
        let m = (e[0] + e[1] + e[2]) / 3.0;
        e.map(|v| v / m)
    }
}
