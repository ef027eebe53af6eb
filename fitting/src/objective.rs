//! The objective: fitted crop means per (region, t-bin) against the surrogate's prediction.
//!
//! Single pixels are noisy (strand texture, gaps, Monte-Carlo speckle in renders, JPEG noise),
//! so the fit compares MEANS: each region's pixels are grouped into t-bins along root -> tip,
//! and each bin's mean linear RGB is one observation. The bin's prediction is the same mean over
//! its pixels' geometries, which, by the key speed fact, is one 1-D table of sigma_a per bin
//! (the pixel tables combined with the bin's pixel counts per angle bin), shared by R, G and B.
//!
//! The loss is in log radiance: residual = w (ln(P + eps) - ln(O + eps)). Why log:
//! * noise and model error in a photo are roughly proportional to the signal (shot noise,
//!   compression, Monte-Carlo noise, the surrogate's approximations), so a relative error is
//!   the natural unit, and a 1% miss in dark hair (pixel 0.02) counts as much as a 1% miss in
//!   blonde (pixel 0.3); in linear units dark hair would be drowned by bright bins;
//! * the exposure becomes an additive offset ln X, so it is well-conditioned;
//! * eps (1e-3 of the brightest observation) only keeps an empty black bin finite.
//!
//! The weight w = 1 / sqrt(sigma_m^2 + sigma_stat^2) per bin puts residuals in units of their
//! expected error: sigma_m = 1% (model floor), sigma_stat = the relative standard error of the
//! bin mean with pixels correlated over ~16 px (a few strand widths).
use crate::surrogate::{depth_weights, Table1D, Tables};
use melanin_physics::absorption::sigma_a_rho;

/// Relative model-error floor of one bin mean (1%): what the surrogate cannot promise even on
/// noiseless data. It sets the residual scale when the fit is better than that.
pub const MODEL_ERROR: f64 = 0.01;
/// Pixels per statistically independent sample (a 4 x 4 patch: a few strand widths).
pub const PIXELS_PER_SAMPLE: f64 = 16.0;
/// Prior on the ambient-to-light irradiance ratio a (W / E) when fitted: log-normal around
/// 0.01 with a factor of 10 at 1 sigma (from 0.001, a dark studio, to 0.1, an overcast room
/// with a lamp). Real scenes always have some ambient; its level is weakly seen by the data,
/// and the prior keeps it from wandering where the data do not care.
pub const AMBIENT_PRIOR: (f64, f64) = (0.01, std::f64::consts::LN_10);
/// Prior on the scale k_R of the R lobe when fitted: log-normal around 1, factor e^0.5 = 1.65
/// at 1 sigma. The narrow R lobe is the part of the model most sensitive to what the image does
/// not show (the tilt distribution, the cuticle angle, the roughness); for dark hair it is
/// almost the whole signal, and a 1-2% miss in it would otherwise be read as melanin. A free
/// neutral scale lets the fit take the colour from the chromatic part instead.
pub const SPECULAR_PRIOR_STD: f64 = 0.5;
/// Prior on the colour of the ambient relative to the key light, ln(tint_r / tint_g) and
/// ln(tint_b / tint_g), when fitted: normal around 0 (the key's colour) with std 0.3 each. A
/// sky beside the sun is bluer than it (the courtyard HDRI of the photo-like Cycles case: ln
/// tint_b = 0.40, ln tint_r = -0.11), a room lit by a window and a lamp warmer or cooler; a
/// chart or card sees only the sum, so the split is the prior's unless the hair shows it.
pub const TINT_PRIOR_STD: f64 = 0.3;
/// Prior on the front share m of the ambient when fitted (radiance W (1 + m (1.5 d_z - 1)):
/// 0 uniform over the camera half-space, 1 a cosine lobe around the view): normal around 0,
/// std 0.5. Kept in [-2, 1], where the radiance is non-negative.
pub const FRONT_PRIOR_STD: f64 = 0.5;
/// Prior on the up term u of the ambient when fitted (radiance W (1 + u d_y), d_y along camera
/// +y): normal around 0, std 0.5. Kept in [-1, 1].
pub const UP_PRIOR_STD: f64 = 0.5;
/// Prior on the depth D when fitted: log-normal around 1 fibre, factor e at 1 sigma.
pub const DEPTH_PRIOR: (f64, f64) = (1.0, 1.0);
/// Prior on the pheomelanin concentration c_p = rho_p^2 at each knot: half-normal with std 0.25
/// (rho_p 0.5 at 1 std). Hair whose pheomelanin is much of its melanin is red, and its strong
/// red body colour outweighs this prior by far; it decides where the photo cannot tell the two
/// readings of a colour apart. On brown hair the colourless R lobe is most of the light and the
/// body colour a tenth of one channel, so a reading with eumelanin and one with pheomelanin and
/// no eumelanin fit within the percent-level model error (the photo-like Cycles swatch, rho_e
/// 0.28, rho_p 0.12: mean squared residuals 0.273 at rho_e 0.00, rho_p 0.46 and 0.280 at rho_e
/// 0.27, rho_p 0.21), and without a prior that error picks the pheomelanin one.
pub const PHEO_PRIOR_STD: f64 = 0.25;
/// Very weak smoothness prior between neighbouring knots: (c_k - c_{k+1}) / 0.5, c = rho^2.
/// Where the photo sees the knots it changes nothing (a 0.3 jump in rho costs as much as a 0.4%
/// miss in one bin); where it cannot (a knot beyond the crops' t-range) it holds the knot near
/// its neighbour instead of leaving it wherever the start put it, and keeps the Hessian regular.
pub const KNOT_PRIOR_STD: f64 = 0.5;

/// One observation: the mean of the pixels of one (region, t-bin).
#[derive(Clone, Debug)]
pub struct Observation {
    pub region: usize,
    /// Mean, min and max t of the bin's pixels.
    pub t: f64,
    pub t_min: f64,
    pub t_max: f64,
    pub pixels: usize,
    /// Mean linear RGB of the photo over the bin.
    pub mean: [f64; 3],
    /// Relative standard deviation of the bin's pixels per channel.
    pub rel_std: [f64; 3],
    /// Response to the light per depth layer, the bin's pixel-weighted mix of angle bins.
    pub light: Vec<Table1D>,
    /// Pixel-weighted R lobe alone (first layer).
    pub r_lobe: f64,
    /// Pixel-weighted sin(alpha) of the strand's in-plane angle: the share of camera +y along
    /// the strand (root -> tip), the weight of the along-strand table in the `d_y` term.
    pub up: f64,
    /// Residual weight 1 / expected relative error.
    pub weight: f64,
}

/// How the exposure enters the pixel model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ExposureModel {
    /// pixel = X radiance with X given (per channel, white balance 1).
    Fixed(f64),
    /// A reference patch: its mean colour and albedo; X_c = mean_c / (albedo (cos_l / pi + a)),
    /// with the patch facing the camera.
    Reference { mean: [f64; 3], albedo: f64 },
    /// Fitted: one ln X, white balance 1.
    Auto,
}

/// Positions of the unknowns in the parameter vector.
#[derive(Clone, Debug)]
pub struct Layout {
    pub regions: usize,
    pub knots: usize,
    pub exposure: Option<usize>,
    pub ambient: Option<usize>,
    pub specular: Option<usize>,
    pub depth: Option<usize>,
    /// Two entries, ln(tint_r / tint_g) and ln(tint_b / tint_g), when the ambient's colour is
    /// fitted.
    pub tint: Option<usize>,
    /// The ambient's front share m, when fitted.
    pub front: Option<usize>,
    /// The ambient's up term u, when fitted.
    pub up: Option<usize>,
    pub len: usize,
}

impl Layout {
    pub fn new(
        regions: usize,
        knots: usize,
        fit_exposure: bool,
        fit_ambient: bool,
        fit_specular: bool,
        fit_depth: bool,
    ) -> Layout {
        let mut i = regions * knots * 2;
        let exposure = fit_exposure.then(|| {
            i += 1;
            i - 1
        });
        let ambient = fit_ambient.then(|| {
            i += 1;
            i - 1
        });
        let specular = fit_specular.then(|| {
            i += 1;
            i - 1
        });
        let depth = fit_depth.then(|| {
            i += 1;
            i - 1
        });
        Layout {
            regions,
            knots,
            exposure,
            ambient,
            specular,
            depth,
            tint: None,
            front: None,
            up: None,
            len: i,
        }
    }

    /// The layout with the environment's colour (two entries), front share and up term
    /// appended where fitted.
    pub fn with_environment(mut self, tint: bool, front: bool, up: bool) -> Layout {
        let mut i = self.len;
        let mut take = |on: bool, n: usize| {
            on.then(|| {
                i += n;
                i - n
            })
        };
        self.tint = take(tint, 2);
        self.front = take(front, 1);
        self.up = take(up, 1);
        self.len = i;
        self
    }

    /// The environment entries of `other` appended to this layout.
    pub fn with_environment_of(self, other: &Layout) -> Layout {
        self.with_environment(
            other.tint.is_some(),
            other.front.is_some(),
            other.up.is_some(),
        )
    }
    /// Index of knot k of region r: eumelanin (`pheo` false) or pheomelanin.
    pub fn knot(&self, r: usize, pheo: bool, k: usize) -> usize {
        r * self.knots * 2 + if pheo { self.knots } else { 0 } + k
    }
}

/// Physical values of a parameter vector (the solver's unconstrained vector decoded).
#[derive(Clone, Debug, PartialEq)]
pub struct Physical {
    /// rho_e and rho_p at the knots, per region: [region][knot].
    pub rho_e: Vec<Vec<f64>>,
    pub rho_p: Vec<Vec<f64>>,
    /// Per-channel exposure X_c (pixel = X_c radiance per unit light irradiance).
    pub exposure: [f64; 3],
    /// Ambient radiance over light irradiance, W / E.
    pub ambient: f64,
    /// Scale of the R lobe (1 = the model's own).
    pub specular: f64,
    /// Mean depth in fibres to the light.
    pub depth: f64,
    /// The ambient's shape and colour.
    pub env: Environment,
}

/// What the ambient is besides its level: radiance toward a fibre from direction d (camera
/// space) per channel c, in units of the key light's irradiance,
/// W tint_c (1 + front (1.5 d_z - 1) + up d_y) over the camera half-space (uniform behind the
/// hair, where `model.ambient_behind` lets it in). Neither shape term changes the irradiance of
/// a surface facing the camera (a card or chart patch), so its reading stays albedo (E cos / pi
/// + W tint_c).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Environment {
    /// Colour of the ambient relative to the key light, green 1.
    pub tint: [f64; 3],
    /// Front share m: 0 uniform, 1 a cosine lobe around the view axis, < 0 toward grazing.
    pub front: f64,
    /// Up term u along camera +y: > 0 brighter above.
    pub up: f64,
}

impl Default for Environment {
    /// A uniform ambient of the key light's colour.
    fn default() -> Self {
        Environment {
            tint: [1.0; 3],
            front: 0.0,
            up: 0.0,
        }
    }
}

/// Map of an unconstrained u to rho = sin^2(u) in [0, 1]: smooth, periodic, no saturation, and
/// d rho / d u = sin(2u) vanishes only at the bounds, where rho = 0 is reached at u = 0 (the
/// solver starts away from it; see solver.rs).
#[inline]
pub fn rho_of(u: f64) -> f64 {
    u.sin().powi(2)
}
/// Inverse of [`rho_of`] on [0, pi/2].
pub fn u_of(rho: f64) -> f64 {
    rho.clamp(0.0, 1.0).sqrt().asin()
}

/// Knot positions t_k = k / (K - 1) (a single knot sits at t = 0 and holds everywhere).
pub fn knot_ts(k: usize) -> Vec<f64> {
    if k <= 1 {
        vec![0.0]
    } else {
        (0..k).map(|i| i as f64 / (k - 1) as f64).collect()
    }
}

/// Piecewise-linear curve through `values` at [`knot_ts`], evaluated at t in [0, 1].
pub fn curve(values: &[f64], t: f64) -> f64 {
    let k = values.len();
    if k == 1 {
        return values[0];
    }
    let x = (t.clamp(0.0, 1.0) * (k - 1) as f64).min((k - 1) as f64 - 1e-12);
    let i = x as usize;
    let u = x - i as f64;
    values[i] * (1.0 - u) + values[i + 1] * u
}

/// The objective: observations, tables and the parameter layout.
pub struct Objective<'a> {
    pub obs: Vec<Observation>,
    pub tables: &'a Tables,
    pub layout: Layout,
    pub exposure: ExposureModel,
    /// Depth when not fitted (the start when fitted).
    pub depth_fixed: f64,
    /// Ambient when not fitted (the start when fitted).
    pub ambient_fixed: f64,
    /// R-lobe scale when not fitted (the start when fitted).
    pub specular_fixed: f64,
    /// The environment's shape and colour where not fitted (the start where fitted).
    pub env_fixed: Environment,
    /// Cosine of the light to the reference patch normal (+z).
    pub card_cos: f64,
    /// The ambient table (its per-direction occlusion integrated in, see surrogate.rs).
    pub ambient_tab: Table1D,
    /// Per observation: its light depth per unit of the depth parameter (1 unless
    /// [`Objective::set_depth_scales`] gave the occlusion law's values).
    pub depth_scale: Vec<f64>,
    /// With the depth fixed: per observation, the weight of the directly lit layer (tables
    /// merged), and the per-layer tables before the merge (to merge again for new scales).
    merged: Option<(Vec<f64>, Vec<Vec<Table1D>>)>,
    eps: f64,
}

impl<'a> Objective<'a> {
    pub fn new(
        obs: Vec<Observation>,
        tables: &'a Tables,
        layout: Layout,
        exposure: ExposureModel,
        depth_fixed: f64,
        ambient_fixed: f64,
        specular_fixed: f64,
    ) -> Objective<'a> {
        let maxo = obs.iter().flat_map(|o| o.mean).fold(0.0f64, f64::max);
        let eps = (1e-3 * maxo).max(1e-9);
        let card_cos = tables.light_dir.z.max(0.0);
        let (ambient_tab, depth_scale) = (tables.ambient.clone(), vec![1.0; obs.len()]);
        let merged = layout
            .depth
            .is_none()
            .then(|| (Vec::new(), obs.iter().map(|o| o.light.clone()).collect()));
        let mut obj = Objective {
            obs,
            tables,
            layout,
            exposure,
            depth_fixed,
            ambient_fixed,
            specular_fixed,
            env_fixed: Environment::default(),
            card_cos,
            ambient_tab,
            depth_scale,
            merged,
            eps,
        };
        obj.merge_layers();
        obj
    }

    /// Gives each observation its own light depth, `depth_scale[i]` times the depth parameter
    /// (the occlusion law: the light crosses more fibres toward grazing directions across the
    /// strands). Merges the layer tables again when the depth is fixed.
    pub fn set_depth_scales(&mut self, scales: Vec<f64>) {
        assert_eq!(
            scales.len(),
            self.obs.len(),
            "one depth scale per observation"
        );
        self.depth_scale = scales;
        self.merge_layers();
    }

    /// With the depth fixed: one table per observation, its layers weighted by its own depth.
    fn merge_layers(&mut self) {
        let layers = self.tables.config.layers;
        if let Some((lit, orig)) = &mut self.merged {
            lit.clear();
            for ((o, t), k) in self.obs.iter_mut().zip(orig.iter()).zip(&self.depth_scale) {
                let dw = depth_weights(self.depth_fixed * k, layers);
                o.light = vec![Table1D::combine(
                    &self.tables.grid,
                    dw.iter().copied().zip(t.iter()),
                )];
                lit.push(dw[0]);
            }
        }
    }

    /// Mean depth in fibres to the light of observation `i` for `ph`.
    pub fn light_depth(&self, ph: &Physical, i: usize) -> f64 {
        ph.depth * self.depth_scale[i]
    }

    /// Pixel-weighted mean depth to the light over all observations.
    pub fn mean_light_depth(&self, ph: &Physical) -> f64 {
        let n: f64 = self.obs.iter().map(|o| o.pixels as f64).sum();
        let d: f64 = self
            .obs
            .iter()
            .enumerate()
            .map(|(i, o)| o.pixels as f64 * self.light_depth(ph, i))
            .sum();
        if n > 0.0 {
            d / n
        } else {
            ph.depth
        }
    }

    /// Decodes a parameter vector.
    pub fn physical(&self, p: &[f64]) -> Physical {
        let l = &self.layout;
        let mut rho_e = vec![vec![0.0; l.knots]; l.regions];
        let mut rho_p = vec![vec![0.0; l.knots]; l.regions];
        for r in 0..l.regions {
            for k in 0..l.knots {
                rho_e[r][k] = rho_of(p[l.knot(r, false, k)]);
                rho_p[r][k] = rho_of(p[l.knot(r, true, k)]);
            }
        }
        // The clamps keep exp finite on L-BFGS's first, unscaled trial step (a huge step then
        // gives a huge but finite cost, and the line search backs off); they are far outside
        // any physical value (ambient ratio 2e4, depth 20 fibres, exposure e^60).
        let ambient = l
            .ambient
            .map(|i| p[i].clamp(-40.0, 10.0).exp())
            .unwrap_or(self.ambient_fixed);
        let depth = l
            .depth
            .map(|i| p[i].clamp(-10.0, 3.0).exp())
            .unwrap_or(self.depth_fixed);
        let mut env = self.env_fixed;
        if let Some(i) = l.tint {
            let (r, b) = (p[i].clamp(-5.0, 5.0), p[i + 1].clamp(-5.0, 5.0));
            env.tint = [r.exp(), 1.0, b.exp()];
        }
        if let Some(i) = l.front {
            env.front = p[i].clamp(-2.0, 1.0);
        }
        if let Some(i) = l.up {
            env.up = p[i].clamp(-1.0, 1.0);
        }
        let exposure = match self.exposure {
            ExposureModel::Fixed(x) => [x; 3],
            ExposureModel::Auto => {
                [p[l.exposure.expect("auto exposure has a parameter")]
                    .clamp(-60.0, 60.0)
                    .exp(); 3]
            }
            ExposureModel::Reference { mean, albedo } => {
                [0, 1, 2].map(|c| mean[c] / self.card_irradiance(albedo, ambient, &env, c))
            }
        };
        let specular = l
            .specular
            .map(|i| p[i].clamp(-10.0, 5.0).exp())
            .unwrap_or(self.specular_fixed);
        Physical {
            rho_e,
            rho_p,
            exposure,
            ambient,
            specular,
            depth,
            env,
        }
    }

    /// Radiance of a reference patch of `albedo` facing the camera in channel c per unit key
    /// irradiance: albedo (cos / pi + W tint_c) (the environment's shape terms add nothing there).
    pub fn card_irradiance(&self, albedo: f64, ambient: f64, env: &Environment, c: usize) -> f64 {
        albedo * (self.card_cos / std::f64::consts::PI + ambient * env.tint[c])
    }

    /// Encodes physical values (the inverse of [`Objective::physical`] for the fitted entries).
    pub fn encode(&self, ph: &Physical) -> Vec<f64> {
        let l = &self.layout;
        let mut p = vec![0.0; l.len];
        for r in 0..l.regions {
            for k in 0..l.knots {
                p[l.knot(r, false, k)] = u_of(ph.rho_e[r][k]);
                p[l.knot(r, true, k)] = u_of(ph.rho_p[r][k]);
            }
        }
        if let Some(i) = l.exposure {
            p[i] = ph.exposure[1].max(1e-30).ln();
        }
        if let Some(i) = l.ambient {
            p[i] = ph.ambient.max(1e-12).ln();
        }
        if let Some(i) = l.specular {
            p[i] = ph.specular.max(1e-6).ln();
        }
        if let Some(i) = l.depth {
            p[i] = ph.depth.max(1e-6).ln();
        }
        if let Some(i) = l.tint {
            let g = ph.env.tint[1].max(1e-12);
            p[i] = (ph.env.tint[0].max(1e-12) / g).ln();
            p[i + 1] = (ph.env.tint[2].max(1e-12) / g).ln();
        }
        if let Some(i) = l.front {
            p[i] = ph.env.front;
        }
        if let Some(i) = l.up {
            p[i] = ph.env.up;
        }
        p
    }

    /// sigma_a of region r at t.
    pub fn sigma_at(&self, ph: &Physical, r: usize, t: f64) -> [f64; 3] {
        sigma_a_rho(curve(&ph.rho_e[r], t), curve(&ph.rho_p[r], t))
    }

    /// Predicted radiance (per unit light irradiance, before exposure) of one channel for
    /// tables `light` (per layer) with R lobe `r_lobe` at sigma_a `s`, with depth weights `dw`
    /// and physical values `ph` (ambient level, R-lobe scale).
    /// The channel is green's (tint 1) and the strand's up share 0; [`Objective::response_of`]
    /// gives any channel of an observation.
    #[inline]
    pub fn response(
        &self,
        light: &[Table1D],
        r_lobe: f64,
        w: &(Vec<f64>, f64),
        ph: &Physical,
        s: f64,
    ) -> f64 {
        self.response_in(light, r_lobe, 0.0, w, ph, s, 1)
    }

    /// [`Objective::response`] of observation `o` in channel c.
    #[inline]
    pub fn response_of(
        &self,
        o: &Observation,
        w: &(Vec<f64>, f64),
        ph: &Physical,
        s: f64,
        c: usize,
    ) -> f64 {
        self.response_in(&o.light, o.r_lobe, o.up, w, ph, s, c)
    }

    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn response_in(
        &self,
        light: &[Table1D],
        r_lobe: f64,
        up: f64,
        w: &(Vec<f64>, f64),
        ph: &Physical,
        s: f64,
        c: usize,
    ) -> f64 {
        let ambient = ph.ambient;
        let (dw, lit) = (&w.0, w.1);
        // The R lobe reaches the camera from the directly lit points only (layer 0).
        let mut v = (ph.specular - 1.0) * r_lobe * lit;
        for (j, w) in dw.iter().enumerate() {
            if *w > 0.0 {
                v += w * light[j].eval(s);
            }
        }
        if ambient > 0.0 {
            v += environment_response(self.tables, &self.ambient_tab, ph, up, s, c);
        }
        // A weakened R lobe (specular < 1) must not take the radiance below 0.
        v.max(0.0)
    }

    /// Weights of the stored depth layers of observation `i` and the weight of its directly lit
    /// layer for `ph`. With the depth fixed, the layers were merged into one table at
    /// construction (a fit evaluates one table per channel instead of one per layer).
    pub fn weights(&self, ph: &Physical, i: usize) -> (Vec<f64>, f64) {
        match &self.merged {
            Some((lit, _)) => (vec![1.0], lit[i]),
            None => {
                let dw = depth_weights(self.light_depth(ph, i), self.tables.config.layers);
                let lit = dw[0];
                (dw, lit)
            }
        }
    }

    /// Predicted pixel means of every observation.
    pub fn predict(&self, ph: &Physical) -> Vec<[f64; 3]> {
        self.obs
            .iter()
            .enumerate()
            .map(|(i, o)| {
                let dw = self.weights(ph, i);
                let s = self.sigma_at(ph, o.region, o.t);
                [0, 1, 2].map(|c| ph.exposure[c] * self.response_of(o, &dw, ph, s[c], c))
            })
            .collect()
    }

    /// Residual vector: 3 per observation, then the priors.
    pub fn residuals(&self, p: &[f64]) -> Vec<f64> {
        let ph = self.physical(p);
        self.residuals_of(&ph, p)
    }

    fn residuals_of(&self, ph: &Physical, p: &[f64]) -> Vec<f64> {
        let pred = self.predict(ph);
        let mut r = Vec::with_capacity(self.obs.len() * 3 + self.layout.len);
        for (o, pr) in self.obs.iter().zip(&pred) {
            for (pc, oc) in pr.iter().zip(&o.mean) {
                // A bin mean at or below 0 (float noise around black) is read as 0.
                r.push(o.weight * ((pc + self.eps).ln() - (oc.max(0.0) + self.eps).ln()));
            }
        }
        let l = &self.layout;
        if let Some(i) = l.ambient {
            r.push((p[i] - AMBIENT_PRIOR.0.ln()) / AMBIENT_PRIOR.1);
        }
        if let Some(i) = l.specular {
            r.push(p[i] / SPECULAR_PRIOR_STD);
        }
        if let Some(i) = l.depth {
            r.push((p[i] - self.depth_fixed.max(1e-3).ln()) / DEPTH_PRIOR.1);
        }
        if let Some(i) = l.tint {
            r.push(p[i] / TINT_PRIOR_STD);
            r.push(p[i + 1] / TINT_PRIOR_STD);
        }
        if let Some(i) = l.front {
            r.push(p[i] / FRONT_PRIOR_STD);
        }
        if let Some(i) = l.up {
            r.push(p[i] / UP_PRIOR_STD);
        }
        for reg in 0..l.regions {
            for k in 0..l.knots {
                r.push(ph.rho_p[reg][k].powi(2) / PHEO_PRIOR_STD);
            }
        }
        for reg in 0..l.regions {
            for k in 1..l.knots {
                r.push((ph.rho_e[reg][k].powi(2) - ph.rho_e[reg][k - 1].powi(2)) / KNOT_PRIOR_STD);
                r.push((ph.rho_p[reg][k].powi(2) - ph.rho_p[reg][k - 1].powi(2)) / KNOT_PRIOR_STD);
            }
        }
        r
    }

    /// The solver vector p mapped to the uncertainty vector q: knot entries become the
    /// concentrations c = rho^2 (smooth through rho = 0, unlike rho itself, whose effect on
    /// sigma_a has zero slope there), the other entries stay as they are (logs).
    pub fn to_q(&self, p: &[f64]) -> Vec<f64> {
        let l = &self.layout;
        let mut q = p.to_vec();
        for r in 0..l.regions {
            for pheo in [false, true] {
                for k in 0..l.knots {
                    let i = l.knot(r, pheo, k);
                    q[i] = rho_of(p[i]).powi(2);
                }
            }
        }
        q
    }

    /// Residuals as a function of q (see [`Objective::to_q`]); c < 0 is read as 0.
    pub fn residuals_q(&self, q: &[f64]) -> Vec<f64> {
        let l = &self.layout;
        let mut p = q.to_vec();
        for r in 0..l.regions {
            for pheo in [false, true] {
                for k in 0..l.knots {
                    let i = l.knot(r, pheo, k);
                    p[i] = u_of(q[i].max(0.0).sqrt());
                }
            }
        }
        self.residuals(&p)
    }

    /// Sum of squared residuals. A non-finite cost (which should not happen) is returned as a
    /// huge finite one, so that a line search backs off instead of looping on NaN.
    pub fn cost(&self, p: &[f64]) -> f64 {
        let c: f64 = self.residuals(p).iter().map(|v| v * v).sum();
        if c.is_finite() {
            c
        } else {
            1e300
        }
    }

    /// Number of data residuals (3 per observation).
    pub fn n_data(&self) -> usize {
        self.obs.len() * 3
    }
}

/// The environment's share of a pixel's radiance per unit key irradiance in channel c, at
/// sigma_a `s`, for a strand mix whose up share is `up` (pixel-weighted sin of the in-plane
/// angle): W tint_c (uniform + front m + along u up), with `uniform` the uniform table (the
/// objective's own copy).
pub fn environment_response(
    tables: &Tables,
    uniform: &Table1D,
    ph: &Physical,
    up: f64,
    s: f64,
    c: usize,
) -> f64 {
    let e = &ph.env;
    let mut v = uniform.eval(s);
    if e.front != 0.0 {
        v += e.front * tables.ambient_front.eval(s);
    }
    if e.up != 0.0 && up != 0.0 {
        v += e.up * up * tables.ambient_along.eval(s);
    }
    ph.ambient * e.tint[c] * v
}

/// The spec's environment: the given (or starting) values and which of tint, front share and
/// up term are fitted.
pub fn environment_of(m: &crate::spec::ModelOptions) -> (Environment, (bool, bool, bool)) {
    use crate::spec::Given;
    let mut e = Environment::default();
    let tint = match m.ambient_tint {
        Given::Fixed(t) => {
            e.tint = t;
            false
        }
        Given::Fit => true,
    };
    let scalar = |g: Given<f64>, slot: &mut f64| match g {
        Given::Fixed(x) => {
            *slot = x;
            false
        }
        Given::Fit => true,
    };
    let front = scalar(m.ambient_front, &mut e.front);
    let up = scalar(m.ambient_up, &mut e.up);
    (e, (tint, front, up))
}

/// A warning naming the fitted environment terms (`model.ambient_tint`, `ambient_front`,
/// `ambient_up`) whose std `std_q` (the uncertainty vector's, same layout) is still more than
/// half their prior's: the photo did not tell them apart, and their priors set them.
#[allow(clippy::neg_cmp_op_on_partial_ord)] // `!(a > b)` is true for NaN too, on purpose
pub fn environment_unidentified(layout: &Layout, std_q: &[f64], ph: &Physical) -> Option<String> {
    let mut loose = Vec::new();
    let open = |i: usize, prior: f64| std_q.get(i).is_none_or(|s| !(*s <= 0.5 * prior));
    if let Some(i) = layout.tint {
        if open(i, TINT_PRIOR_STD) || open(i + 1, TINT_PRIOR_STD) {
            loose.push(format!(
                "`model.ambient_tint` (fitted {:.2}, {:.2}, {:.2})",
                ph.env.tint[0], ph.env.tint[1], ph.env.tint[2]
            ));
        }
    }
    if let Some(i) = layout.front {
        if open(i, FRONT_PRIOR_STD) {
            loose.push(format!(
                "`model.ambient_front` (fitted {:.2})",
                ph.env.front
            ));
        }
    }
    if let Some(i) = layout.up {
        if open(i, UP_PRIOR_STD) {
            loose.push(format!("`model.ambient_up` (fitted {:.2})", ph.env.up));
        }
    }
    (!loose.is_empty()).then(|| {
        format!(
            "environment unidentified: the photo hardly constrains {}; the priors set them, and the melanin std includes that uncertainty; give them if the scene's light is known",
            loose.join(", ")
        )
    })
}

/// Per-observation weight 1 / sqrt(MODEL_ERROR^2 + sigma_stat^2), sigma_stat the relative
/// standard error of the mean over `pixels` correlated pixels (largest of the channels).
pub fn observation_weight(rel_std: [f64; 3], pixels: usize) -> f64 {
    let n_eff = (pixels as f64 / PIXELS_PER_SAMPLE).max(1.0);
    let s = rel_std.iter().fold(0.0f64, |a, &b| a.max(b)) / n_eff.sqrt();
    1.0 / (MODEL_ERROR * MODEL_ERROR + s * s).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rho_map_round_trips_and_stays_in_range() {
        for i in 0..=20 {
            let r = i as f64 / 20.0;
            assert!((rho_of(u_of(r)) - r).abs() < 1e-12);
        }
        for u in [-7.0, -1.0, 0.3, 2.0, 11.0] {
            let r = rho_of(u);
            assert!((0.0..=1.0).contains(&r));
        }
    }

    #[test]
    fn curve_is_piecewise_linear_through_knots() {
        let v = [0.4, 0.1, 0.3];
        let ts = knot_ts(3);
        for (t, x) in ts.iter().zip(v) {
            assert!((curve(&v, *t) - x).abs() < 1e-9);
        }
        assert!((curve(&v, 0.25) - 0.25).abs() < 1e-12);
        assert_eq!(curve(&[0.2], 0.7), 0.2);
        assert_eq!(curve(&v, -1.0), 0.4);
    }

    #[test]
    fn weights_fall_with_noise_and_rise_with_pixels() {
        let a = observation_weight([0.3; 3], 1600);
        let b = observation_weight([0.3; 3], 160);
        let c = observation_weight([0.6, 0.3, 0.3], 1600);
        assert!(a > b && a > c);
        assert!(observation_weight([0.0; 3], 10) <= 1.0 / MODEL_ERROR + 1e-9);
    }
}
