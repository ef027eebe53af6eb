//! The fast model of a pixel (docs/reference.md, "Pixel model": a channel's radiance is a fixed
//! 1-D function of that channel's sigma_a, tabulated once).
//!
//! A pixel of the photo sees hair fibres whose geometry is fixed by the image: the camera looks
//! along -z (orthographic, view direction wo = +z in camera space), the strand tangent u follows
//! the image orientation (orientation.rs) and an unseen tilt out of the image plane, and the
//! light comes from the spec's direction. For such a fixed geometry every term of the forward
//! model (Marschner 2003 R, TT, TRT; Zinke 2008 dual scattering) depends on a colour channel only
//! through that channel's scalar sigma_a, so the pixel's radiance per unit light irradiance is a
//! fixed 1-D function f_g(sigma_a), the same for R, G and B. We tabulate it once per geometry
//! bin on a grid in ln(1 + sigma_a), after which every objective evaluation is a few table
//! lookups instead of a render.
//!
//! What the table integrates:
//! * the out-of-plane tilt tau of the strand: a Gauss-Hermite quadrature over a normal
//!   distribution of stated spread (spec `model.tilt_spread_deg`);
//! * the depth of the hair volume: a visible fibre point lies behind n other fibres toward the
//!   light, n = 0, 1, 2, ... with mean D, distributed as counted on swatches ([`depth_weights`]:
//!   a share lit directly, the rest geometric beyond one fibre; the first layer is lit
//!   directly, deeper ones through the volume), each n evaluated by dual scattering with
//!   `n_fibres = n`. Tables are kept per n so that D can be fitted;
//! * an ambient term: a uniform environment of radiance W over the camera's half-space
//!   (z > 0; behind the hair there is more hair or the head). Its response per unit W,
//!   integral of shade(wi) over the half-space, is tabulated too, with the occlusion of each
//!   ambient direction by the hair in front of the fibre ([`occlusion_depth`]: few fibres toward
//!   the camera, many toward grazing directions across the strands, few along them). For the
//!   view along +z that integral does not depend on the in-plane angle of the strand (the
//!   half-space is symmetric about z and the occlusion law is written in the strand's own
//!   in-plane axes), only on the tilt, so one ambient table serves all angle bins;
//! * two shape terms of the environment, tabulated the same way ([`AmbientTables`]): a front
//!   term (1.5 d_z - 1, light nearer the view axis at the same irradiance of a facing surface)
//!   and an along-strand term (d . tangent), which a strand at in-plane angle alpha sees as
//!   sin(alpha) of a brighter-above term d_y (its across part vanishes by mirror symmetry).
use glam::DVec3;
use melanin_physics::dual_scattering::ENVIRONMENT_BACK_SHARE;
use rayon::prelude::*;

/// The physics the surrogate tabulates: one channel of the forward model of melanin-render
/// (physics.rs adapts Marschner + dual scattering to it).
pub trait PixelPhysics: Sync {
    /// Radiance toward `wo` per unit irradiance of a distant light in direction `wi` (measured
    /// perpendicular to the light), for a fibre with tangent `tangent` (root -> tip) and
    /// absorption `sigma_a` (per unit radius), behind `n_fibres` fibres toward the light.
    /// Units: 1/sr (the multiplier of E in L).
    fn shade(&self, wi: DVec3, wo: DVec3, tangent: DVec3, sigma_a: f64, n_fibres: f64) -> f64;
    /// Three channels in one call (the implementation may share work between them).
    fn shade3(
        &self,
        wi: DVec3,
        wo: DVec3,
        tangent: DVec3,
        sigma_a: [f64; 3],
        n_fibres: f64,
    ) -> [f64; 3] {
        sigma_a.map(|s| self.shade(wi, wo, tangent, s, n_fibres))
    }
    /// The R lobe alone (single surface reflection, independent of sigma_a), same units.
    fn shade_r(&self, wi: DVec3, wo: DVec3, tangent: DVec3) -> f64;
    /// [`PixelPhysics::shade3`] for one direction of an environment: the local backscatter
    /// (if the model has one) scaled by `back_share` (the renderer's
    /// `ENVIRONMENT_BACK_SHARE` times the probability of hair beyond the point along the
    /// light's travel). Models without a local backscatter ignore it.
    fn shade3_environment(
        &self,
        wi: DVec3,
        wo: DVec3,
        tangent: DVec3,
        sigma_a: [f64; 3],
        n_fibres: f64,
        back_share: f64,
    ) -> [f64; 3] {
        let _ = back_share;
        self.shade3(wi, wo, tangent, sigma_a, n_fibres)
    }
}

/// Largest sigma_a tabulated, per unit radius: rho_e = rho_p = 1 gives 33 (1.37 + 1.05) = 79.9
/// in blue. Beyond it the body colour is absorbed to below 1e-30 and the response is constant.
pub const SIGMA_MAX: f64 = 80.0;

/// The scale s0 of the table grid's coordinate x = ln(1 + sigma_a / s0), per unit radius: the
/// grid is uniform in sigma_a well below s0 and logarithmic above. Light hair's response falls
/// steeply near sigma_a = 0 (its long multiple-scattering paths: a factor 2.4 between sigma_a
/// 0 and 0.1 for a blonde swatch); with 48 nodes and s0 = 0.05 the tables follow it and the
/// darker hair's slow fall alike to about 1e-3 at the midpoints between nodes
/// (`eval/examples/pixel_model_at_truth.rs`), where s0 = 1 errs by 15 % at sigma_a 0.05.
pub const SIGMA_SCALE: f64 = 0.05;

/// A uniform grid in x = ln(1 + sigma_a / [`SIGMA_SCALE`]) on [0, x(SIGMA_MAX)]: the response
/// changes fastest at small sigma_a (blonde) and slowly for dark hair, and the grid follows that.
#[derive(Clone, Debug)]
pub struct SigmaGrid {
    pub n: usize,
    h: f64,
}

impl SigmaGrid {
    pub fn new(n: usize) -> SigmaGrid {
        assert!(n >= 4, "SigmaGrid needs at least 4 nodes");
        SigmaGrid {
            n,
            h: grid_x(SIGMA_MAX) / (n - 1) as f64,
        }
    }
    /// sigma_a of node i.
    pub fn sigma(&self, i: usize) -> f64 {
        grid_sigma(i as f64 * self.h)
    }
}

/// The grid coordinate x = ln(1 + sigma_a / SIGMA_SCALE) of sigma_a >= 0.
#[inline]
pub fn grid_x(sigma_a: f64) -> f64 {
    (sigma_a / SIGMA_SCALE).ln_1p()
}

/// sigma_a at grid coordinate x (the inverse of [`grid_x`]).
#[inline]
pub fn grid_sigma(x: f64) -> f64 {
    SIGMA_SCALE * x.exp_m1()
}

/// A 1-D function of sigma_a tabulated on a [`SigmaGrid`], evaluated by Catmull-Rom cubic
/// interpolation in the grid coordinate [`grid_x`] (C1, so finite-difference gradients of the objective are
/// smooth), constant beyond SIGMA_MAX.
#[derive(Clone, Debug)]
pub struct Table1D {
    pub values: Vec<f64>,
    h: f64,
}

impl Table1D {
    pub fn new(grid: &SigmaGrid, values: Vec<f64>) -> Table1D {
        assert_eq!(values.len(), grid.n);
        Table1D { values, h: grid.h }
    }

    /// A weighted sum of tables on the same grid.
    pub fn combine<'a>(
        grid: &SigmaGrid,
        parts: impl Iterator<Item = (f64, &'a Table1D)>,
    ) -> Table1D {
        let mut v = vec![0.0; grid.n];
        for (w, t) in parts {
            for (a, b) in v.iter_mut().zip(&t.values) {
                *a += w * b;
            }
        }
        Table1D::new(grid, v)
    }

    /// Value at sigma_a (negative sigma_a is treated as 0: no emission in a fibre).
    #[inline]
    pub fn eval(&self, sigma_a: f64) -> f64 {
        let n = self.values.len();
        let x = grid_x(sigma_a.max(0.0)) / self.h;
        if x.is_nan() || x >= (n - 1) as f64 {
            return self.values[n - 1];
        }
        let i = x as usize;
        let u = x - i as f64;
        let p1 = self.values[i];
        let p2 = self.values[i + 1];
        // Linear extrapolation of the end nodes keeps the end intervals cubic without overshoot.
        let p0 = if i > 0 {
            self.values[i - 1]
        } else {
            2.0 * p1 - p2
        };
        let p3 = if i + 2 < n {
            self.values[i + 2]
        } else {
            2.0 * p2 - p1
        };
        let u2 = u * u;
        let u3 = u2 * u;
        0.5 * (2.0 * p1
            + (p2 - p0) * u
            + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * u2
            + (3.0 * (p1 - p2) + p3 - p0) * u3)
    }
}

/// Resolution of the tables.
#[derive(Clone, Copy, Debug)]
pub struct SurrogateConfig {
    /// Bins of the in-plane strand angle over the full circle (the sign is root -> tip).
    pub angle_bins: usize,
    /// Gauss-Hermite nodes over the tilt distribution (1, 3 or 5).
    pub tilt_nodes: usize,
    /// Standard deviation of the tilt, radians.
    pub tilt_spread: f64,
    /// Nodes of the sigma_a grid.
    pub sigma_nodes: usize,
    /// Depth layers n = 0 .. layers-1 (fibres to the light).
    pub layers: usize,
    /// Gauss-Legendre nodes in cos(polar angle) and azimuth steps of the ambient half-space.
    pub ambient_polar: usize,
    pub ambient_azimuth: usize,
    /// Fibres between a visible point and the environment straight behind the hair (0: no
    /// light from behind, a head or a dark backdrop; spec `model.ambient_behind`). Other
    /// directions behind follow [`behind_depth`].
    pub behind_fibres: f64,
}

impl Default for SurrogateConfig {
    fn default() -> Self {
        SurrogateConfig {
            angle_bins: 36,
            tilt_nodes: 5,
            tilt_spread: crate::spec::DEFAULT_TILT_SPREAD_DEG.to_radians(),
            sigma_nodes: 48,
            layers: 8,
            ambient_polar: 4,
            ambient_azimuth: 8,
            behind_fibres: 0.0,
        }
    }
}

impl SurrogateConfig {
    /// A coarse table set for searching the light direction (light "auto").
    pub fn coarse(&self) -> SurrogateConfig {
        SurrogateConfig {
            tilt_nodes: 3.min(self.tilt_nodes),
            sigma_nodes: 24,
            layers: 5,
            ambient_polar: 3,
            ambient_azimuth: 6,
            ..*self
        }
    }
}

/// Gauss-Hermite nodes and weights for E[f(tau)], tau ~ N(0, spread^2) (Abramowitz & Stegun
/// table 25.10, weights divided by sqrt(pi)).
pub fn tilt_quadrature(nodes: usize, spread: f64) -> Vec<(f64, f64)> {
    let s2 = std::f64::consts::SQRT_2 * spread;
    let sp = std::f64::consts::PI.sqrt();
    let base: Vec<(f64, f64)> = match nodes {
        0 | 1 => vec![(0.0, sp)],
        2 | 3 => vec![
            (-1.224_744_871_391_589, 0.295_408_975_150_919),
            (0.0, 1.181_635_900_603_677),
            (1.224_744_871_391_589, 0.295_408_975_150_919),
        ],
        _ => vec![
            (-2.020_182_870_456_086, 0.019_953_242_059_046),
            (-0.958_572_464_613_819, 0.393_619_323_152_241),
            (0.0, 0.945_308_720_482_942),
            (0.958_572_464_613_819, 0.393_619_323_152_241),
            (2.020_182_870_456_086, 0.019_953_242_059_046),
        ],
    };
    if spread <= 0.0 {
        return vec![(0.0, 1.0)];
    }
    base.into_iter().map(|(x, w)| (x * s2, w / sp)).collect()
}

/// Mean number of fibres crossed by a path that crosses at least one, as the mean count d
/// falls to 0: a shadowed point of a swatch lies behind 1.55 fibres on average however little
/// of the hair is shadowed (measured by fitting/examples/depth_calibration.rs on
/// data/swatch.json: P(n) = 0.78, 0.146, 0.045, 0.018, mean 0.342; and on the Cycles dev set's
/// swatch: 0.757, 0.158, 0.053, 0.020, mean 0.382). See [`depth_weights`].
pub const OCCLUDED_DEPTH_MIN: f64 = 0.45;

/// Weights of the depth layers n = 0 .. layers-1 for mean depth `d` (fibres to the light), a
/// geometric distribution with its own weight at 0: given n >= 1 the count is 1 + a geometric
/// number of mean m1 - 1, where m1 = 1 + sqrt(d^2 + OCCLUDED_DEPTH_MIN^2), and P(0) = 1 - d / m1
/// so that the mean is d. For large d this is the plain geometric distribution of mean d
/// (m1 -> 1 + d); for small d the lit share stays higher than the geometric 1 / (1 + d), as
/// counted on swatches: P(0) 0.76 measured against 0.72 geometric at d = 0.38, and at the
/// occlusion example's directions 0.57 / 0.45 / 0.27 for 0.58 / 0.46 / 0.30 measured (0.55 /
/// 0.43 / 0.26 geometric) at means 0.83 / 1.34 / 2.80. The direct single scattering, which
/// only the lit share gets, is the largest term of dark hair. Truncated at `layers` and
/// renormalised.
pub fn depth_weights(d: f64, layers: usize) -> Vec<f64> {
    if d.is_nan() || d <= 0.0 {
        let mut w = vec![0.0; layers];
        w[0] = 1.0;
        return w;
    }
    let m1 = 1.0 + (d * d + OCCLUDED_DEPTH_MIN * OCCLUDED_DEPTH_MIN).sqrt();
    let p0 = 1.0 - d / m1;
    let q = 1.0 - 1.0 / m1;
    let mut w: Vec<f64> = (0..layers)
        .map(|n| {
            if n == 0 {
                p0
            } else {
                (1.0 - p0) * (1.0 - q) * q.powi(n as i32 - 1)
            }
        })
        .collect();
    let s: f64 = w.iter().sum();
    for v in &mut w {
        *v /= s;
    }
    w
}

/// Camera-space tangent of a strand at in-plane camera angle `alpha` (radians from +x toward
/// +y, camera y up) tilted by `tau` out of the image plane (toward the camera for tau > 0).
pub fn tangent(alpha: f64, tau: f64) -> DVec3 {
    DVec3::new(tau.cos() * alpha.cos(), tau.cos() * alpha.sin(), tau.sin())
}

/// Centre of angle bin `b` of `bins` over [0, 2 pi): b 2 pi / bins, so that the commonest
/// strand directions (vertical and horizontal) sit at bin centres when `bins` is a multiple of 4.
pub fn bin_centre(b: usize, bins: usize) -> f64 {
    b as f64 * std::f64::consts::TAU / bins as f64
}

/// The bin of camera angle `alpha` (nearest centre).
pub fn angle_bin(alpha: f64, bins: usize) -> usize {
    ((alpha.rem_euclid(std::f64::consts::TAU) / std::f64::consts::TAU * bins as f64).round()
        as usize)
        % bins
}

/// The tabulated responses for one light direction.
#[derive(Clone, Debug)]
pub struct Tables {
    pub config: SurrogateConfig,
    pub grid: SigmaGrid,
    pub light_dir: DVec3,
    /// Per angle bin (None where no pixel needs it), per depth layer: response to the light.
    pub light: Vec<Option<Vec<Table1D>>>,
    /// Per angle bin: the R lobe alone (first layer), averaged over the tilt.
    pub r_lobe: Vec<f64>,
    /// Per angle bin: the light's mean depth by the occlusion law, [`occlusion_depth`] at the
    /// bin's strand angle (0 where not needed).
    pub light_depth: Vec<f64>,
    /// Response to a uniform ambient radiance over the camera half-space, with each direction's
    /// own occlusion ([`occlusion_depth`]) integrated in (one table for all bins and depths).
    pub ambient: Table1D,
    /// Response to the front term of the environment ([`AmbientTables::front`]).
    pub ambient_front: Table1D,
    /// Response to the along-strand term ([`AmbientTables::along`]); a strand at in-plane angle
    /// alpha sees the environment's `d_y` term as sin(alpha) times it.
    pub ambient_along: Table1D,
}

/// Builds the tables for the bins marked in `needed` (length `config.angle_bins`).
pub fn build_tables(
    physics: &dyn PixelPhysics,
    light_dir: DVec3,
    needed: &[bool],
    config: SurrogateConfig,
) -> Tables {
    let ambient = build_ambient(physics, config);
    build_tables_with_ambient(physics, light_dir, needed, config, ambient)
}

/// The sigma_a grid split in triples, so the physics can share the root solving of each
/// geometry between three nodes.
fn triples(grid: &SigmaGrid) -> Vec<[f64; 3]> {
    let sig: Vec<f64> = (0..grid.n).map(|i| grid.sigma(i)).collect();
    sig.chunks(3)
        .map(|c| [c[0], *c.get(1).unwrap_or(&c[0]), *c.get(2).unwrap_or(&c[0])])
        .collect()
}

/// Response over the grid for one geometry and depth layer: of a light, or with `back_share`
/// of one direction of an environment ([`PixelPhysics::shade3_environment`]).
fn eval_curve(
    physics: &dyn PixelPhysics,
    grid: &SigmaGrid,
    tr: &[[f64; 3]],
    wi: DVec3,
    u: DVec3,
    n: f64,
    back_share: Option<f64>,
) -> Vec<f64> {
    let mut v = Vec::with_capacity(grid.n + 2);
    for t in tr {
        v.extend_from_slice(&match back_share {
            None => physics.shade3(wi, DVec3::Z, u, *t, n),
            Some(b) => physics.shade3_environment(wi, DVec3::Z, u, *t, n, b),
        });
    }
    v.truncate(grid.n);
    v
}

/// Mean number of fibres between a visible fibre point and a distant direction `d` (camera
/// space, d.z > 0; the key light or an ambient direction), for a strand at in-plane camera angle
/// `alpha` (radians from +x toward +y): the one occlusion law of the fitter,
/// D(d) = DEFAULT_DEPTH g(d) / g(DEPTH_REFERENCE), g = OFFSET + |d_across| / d_z + ALONG |d_along| / d_z,
/// the count growing with the sideways offset of the path ACROSS the strands (|d_across| / d_z
/// per unit depth) and barely ALONG them. DEFAULT_DEPTH is the count measured at
/// [`DEPTH_REFERENCE`], so the law equals it there. OFFSET and ALONG were measured by shadow
/// rays from the surface point the camera ray entered (as the renderer counts) on
/// the calibration swatch data/swatch.json (fitting/examples/occlusion.rs, rect 82,25,92,205):
/// mean counts 0 toward the camera, 0.31 / 0.58 / 0.89 / 1.41 / 2.95 / 8.44 at 15 / 30 / 45 / 60 /
/// 75 / 85 deg across the strands and 0.02 / 0.04 / 0.08 / 0.14 / 0.28 / 0.91 along them, P(n)
/// close to geometric in every direction; least squares 0.062 + 0.739 across + 0.071 along;
/// half-way between the axes (azimuth 45 deg) the law is within 0.12 of the counts at 30-75 deg.
pub fn occlusion_depth(d: DVec3, alpha: f64) -> f64 {
    let d = d.normalize_or_zero();
    let (c, s) = (alpha.cos(), alpha.sin());
    let g = |along: f64, across: f64, z: f64| {
        let z = z.max(0.02);
        AMBIENT_DEPTH_OFFSET + across.abs() / z + AMBIENT_DEPTH_ALONG * along.abs() / z
    };
    let [ra, rc, rz] = DEPTH_REFERENCE;
    crate::spec::DEFAULT_DEPTH * g(d.x * c + d.y * s, d.y * c - d.x * s, d.z) / g(ra, rc, rz)
}
/// Mean fibres between a visible fibre point and a direction `d` BEHIND the hair (d.z < 0),
/// for a strand at in-plane angle `alpha`, when `straight` fibres lie straight behind it: a
/// path through a layer of strands crosses as many of them as its length projected on the
/// plane across the strands, straight |d_across, d_z| / |d_z|. Measured on the calibration
/// swatch data/swatch.json (fitting/examples/occlusion.rs, section "behind the hair"): 12.4
/// straight back; across 14.3 / 24.2 at 150 / 120 deg (law 14.4 / 24.9); along the strands
/// 12.5 at 120-150 deg (law 12.4).
pub fn behind_depth(d: DVec3, alpha: f64, straight: f64) -> f64 {
    let d = d.normalize_or_zero();
    let (c, s) = (alpha.cos(), alpha.sin());
    let across = d.y * c - d.x * s;
    let z = d.z.abs().max(0.02);
    straight * (across * across + z * z).sqrt() / z
}

/// Nodes and weights over the fibre count of a path behind the hair of mean `n`: the counts
/// spread about their mean (quartiles 10 / 12 / 15 straight back on the calibration swatch),
/// and the light they let through, about a_f^n, is convex in n, so the mean count alone
/// underestimates it (by a quarter for a blonde's a_f = 0.85 at n = 12.4). Three nodes
/// n -+ sqrt(3 n) with weights 1/6, 2/3, 1/6 match the mean and variance of a Poisson count of
/// mean n (the renderer's model of the counts toward the environment); the lower node is kept
/// at 0 or above.
fn count_spread(n: f64) -> [(f64, f64); 3] {
    let d = (3.0 * n.max(0.0)).sqrt();
    [
        ((n - d).max(0.0), 1.0 / 6.0),
        (n, 2.0 / 3.0),
        (n + d, 1.0 / 6.0),
    ]
}

/// The share of d_b the local backscatter of the environment's light from the camera's side
/// gets in the ambient tables when the environment also reaches the hair from behind
/// (`model.ambient_behind`); without that it is the renderer's `ENVIRONMENT_BACK_SHARE` (0.6).
/// A calibration: the renderer's `dual` gives an environment d_b s_env 4 A_b over the
/// visibility-weighted average of all its directions, the tables integrate f_back per direction
/// over the camera's half-space, and on the regression suite's swatch under its uniform ambient
/// (0.05 of the key, lit from behind) the pixel model at the truth reads a blonde and a light
/// brown within 1 % with 0.9 (2-3.5 % dark with 0.6), near-white hair 2-4 % dark (9 % with
/// 0.6). Why the two forms differ is not isolated: scaling the share by the light that comes
/// through the layer from behind (d_f a_f^n over its 12 fibres) lifts near-white but not the
/// blonde. Applied without light from behind it overshoots: a brown swatch under a strong blue
/// sky (`tests/fit_environment.rs`) fits rho_p 0.055 for 0.08 with it, 0.089 without
/// (docs/reference.md, "Pixel model").
pub const FRONT_BACK_SHARE_LIT_BEHIND: f64 = 0.9;

/// The direction [`crate::spec::DEFAULT_DEPTH`] was measured at, in the strand's axes (along,
/// across, toward the camera): the light of the calibration swatch data/swatch.json
/// ((0.3, 0.5, 1.0) in camera space, strands vertical), 31.4 deg off the view.
pub const DEPTH_REFERENCE: [f64; 3] = [0.432, 0.259, 0.864];
/// Occluding fibres toward the camera in units of the across-strand slope (0.062 / 0.739): see
/// [`occlusion_depth`]. 0.47 when the renderer's shadow rays started at the fibre axis.
pub const AMBIENT_DEPTH_OFFSET: f64 = 0.08;
/// Growth of the count along the strands relative to across them (0.071 / 0.739): see
/// [`occlusion_depth`].
pub const AMBIENT_DEPTH_ALONG: f64 = 0.10;

/// The hair's responses to the environment terms (per unit ambient radiance W, each
/// direction's occlusion integrated in), for a strand at in-plane angle 0 (along camera +x).
#[derive(Clone, Debug)]
pub struct AmbientTables {
    /// A uniform radiance over the camera half-space (and behind, with `behind_fibres`).
    pub uniform: Table1D,
    /// The front term `1.5 d_z - 1` over the camera half-space: the change of the response when
    /// the same irradiance of a surface facing the camera comes from nearer the view axis. A
    /// radiance W (1 + m (1.5 d_z - 1)) is uniform at m = 0 and a cosine lobe around the view at
    /// m = 1; the term adds no irradiance to a surface facing the camera.
    pub front: Table1D,
    /// The along-strand term `d_along` over the camera half-space (d_along = d . tangent,
    /// root -> tip). The term `d_y` (brighter above) of a strand at in-plane angle alpha is
    /// sin(alpha) times it: its across-strand part integrates to 0 (the fibre and its occlusion
    /// are mirror-symmetric across the plane of the tangent and the view).
    pub along: Table1D,
}

/// The ambient tables: they do not depend on the light direction, so a search over light
/// directions builds them once.
pub fn build_ambient(physics: &dyn PixelPhysics, config: SurrogateConfig) -> AmbientTables {
    let grid = SigmaGrid::new(config.sigma_nodes);
    let tr = triples(&grid);
    let tilts = tilt_quadrature(config.tilt_nodes, config.tilt_spread);
    // Gauss-Legendre in mu = cos(polar) on (0, 1) times uniform azimuth; the strand at in-plane
    // angle 0 (any angle gives the same integral, see the module doc).
    let (mus, mws) = gauss_legendre_01(config.ambient_polar);
    let na = config.ambient_azimuth;
    let dphi = std::f64::consts::TAU / na as f64;
    let mut dirs = Vec::new();
    for (&mu, &mw) in mus.iter().zip(&mws) {
        let st = (1.0 - mu * mu).max(0.0).sqrt();
        for k in 0..na {
            let ph = (k as f64 + 0.5) * dphi;
            dirs.push((DVec3::new(st * ph.cos(), st * ph.sin(), mu), mw * dphi));
        }
    }
    let front = dirs.len();
    // Behind the hair (d.z < 0, when the environment surrounds it): the same nodes mirrored,
    // each through its own fibre count (not a geometric distribution: behind, every point
    // lies behind the whole hair layer; the counts on the calibration swatch are 10 / 12 / 15
    // at the quartiles straight back).
    if config.behind_fibres > 0.0 {
        for i in 0..front {
            let (d, w) = dirs[i];
            dirs.push((DVec3::new(d.x, d.y, -d.z), w));
        }
    }
    let items: Vec<(usize, usize)> = (0..config.layers)
        .flat_map(|j| (0..front).map(move |d| (j, d)))
        .chain((front..dirs.len()).map(|d| (usize::MAX, d)))
        .collect();
    // Per direction: its curve, weighted by its solid angle (and P(n = j) of its occlusion in
    // front), and the weights of the front and along terms (0 behind the hair).
    let parts: Vec<(Vec<f64>, f64, f64)> = items
        .par_iter()
        .map(|&(j, d)| {
            let (w_dir, dw) = dirs[d];
            let mut acc = vec![0.0; grid.n];
            if j == usize::MAX {
                let n = behind_depth(w_dir, 0.0, config.behind_fibres);
                // Light from behind travels on toward the camera: hair beyond the visible
                // point, to return it, is there with the probability of at least one fibre
                // toward the mirrored direction.
                let mirrored = DVec3::new(w_dir.x, w_dir.y, -w_dir.z);
                let beyond = 1.0 - depth_weights(occlusion_depth(mirrored, 0.0), config.layers)[0];
                let back = Some(ENVIRONMENT_BACK_SHARE * beyond);
                for (nk, nw) in count_spread(n) {
                    for &(tau, tw) in &tilts {
                        let c = eval_curve(physics, &grid, &tr, w_dir, tangent(0.0, tau), nk, back);
                        for (a, v) in acc.iter_mut().zip(c) {
                            *a += nw * dw * tw * sanitize(v);
                        }
                    }
                }
                return (acc, 0.0, 0.0);
            }
            let pj = depth_weights(occlusion_depth(w_dir, 0.0), config.layers)[j];
            if pj < 1e-4 {
                return (acc, 0.0, 0.0);
            }
            // (Light from the camera's side always has the hair layer beyond the point.)
            let back = Some(if config.behind_fibres > 0.0 {
                FRONT_BACK_SHARE_LIT_BEHIND
            } else {
                ENVIRONMENT_BACK_SHARE
            });
            for &(tau, tw) in &tilts {
                let c = eval_curve(
                    physics,
                    &grid,
                    &tr,
                    w_dir,
                    tangent(0.0, tau),
                    j as f64,
                    back,
                );
                for (a, v) in acc.iter_mut().zip(c) {
                    *a += pj * dw * tw * sanitize(v);
                }
            }
            (acc, 1.5 * w_dir.z - 1.0, w_dir.x)
        })
        .collect();
    let mut uniform = vec![0.0; grid.n];
    let mut front = vec![0.0; grid.n];
    let mut along = vec![0.0; grid.n];
    for (v, wf, wa) in parts {
        for (i, b) in v.into_iter().enumerate() {
            uniform[i] += b;
            front[i] += wf * b;
            along[i] += wa * b;
        }
    }
    AmbientTables {
        uniform: Table1D::new(&grid, uniform),
        front: Table1D::new(&grid, front),
        along: Table1D::new(&grid, along),
    }
}

/// Builds the light tables for the bins marked in `needed`, with given ambient tables.
pub fn build_tables_with_ambient(
    physics: &dyn PixelPhysics,
    light_dir: DVec3,
    needed: &[bool],
    config: SurrogateConfig,
    ambient: AmbientTables,
) -> Tables {
    let grid = SigmaGrid::new(config.sigma_nodes);
    let wo = DVec3::Z;
    let wi = light_dir.normalize();
    let tilts = tilt_quadrature(config.tilt_nodes, config.tilt_spread);
    let tr = triples(&grid);
    // Work items: (bin, layer) so that both cores stay busy with few bins.
    let items: Vec<(usize, usize)> = (0..config.angle_bins)
        .filter(|&b| needed[b])
        .flat_map(|b| (0..config.layers).map(move |j| (b, j)))
        .collect();
    let curves: Vec<((usize, usize), Vec<f64>)> = items
        .par_iter()
        .map(|&(b, j)| {
            let alpha = bin_centre(b, config.angle_bins);
            let mut acc = vec![0.0; grid.n];
            for &(tau, w) in &tilts {
                let c = eval_curve(physics, &grid, &tr, wi, tangent(alpha, tau), j as f64, None);
                for (a, v) in acc.iter_mut().zip(c) {
                    *a += w * sanitize(v);
                }
            }
            ((b, j), acc)
        })
        .collect();
    let mut light: Vec<Option<Vec<Table1D>>> = vec![None; config.angle_bins];
    for ((b, j), v) in curves {
        let e = light[b].get_or_insert_with(|| Vec::with_capacity(config.layers));
        debug_assert_eq!(e.len(), j);
        e.push(Table1D::new(&grid, v));
    }
    let r_lobe: Vec<f64> = (0..config.angle_bins)
        .map(|b| {
            if !needed[b] {
                return 0.0;
            }
            let alpha = bin_centre(b, config.angle_bins);
            tilts
                .iter()
                .map(|&(tau, w)| w * sanitize(physics.shade_r(wi, wo, tangent(alpha, tau))))
                .sum()
        })
        .collect();
    let light_depth = (0..config.angle_bins)
        .map(|b| {
            if needed[b] {
                occlusion_depth(wi, bin_centre(b, config.angle_bins))
            } else {
                0.0
            }
        })
        .collect();
    Tables {
        config,
        grid,
        light_dir: wi,
        light,
        r_lobe,
        light_depth,
        ambient: ambient.uniform,
        ambient_front: ambient.front,
        ambient_along: ambient.along,
    }
}

/// A non-finite or negative radiance from the physics would poison every fit that touches the
/// bin; radiance is non-negative, so such values are taken as 0 (the physics has its own tests).
fn sanitize(v: f64) -> f64 {
    if v.is_finite() && v > 0.0 {
        v
    } else {
        0.0
    }
}

/// Gauss-Legendre nodes and weights on (0, 1).
pub fn gauss_legendre_01(n: usize) -> (Vec<f64>, Vec<f64>) {
    // Nodes on (-1, 1) (Abramowitz & Stegun table 25.4), mapped by x -> (x + 1) / 2.
    let (x, w): (Vec<f64>, Vec<f64>) = match n {
        0..=2 => (
            vec![-0.577_350_269_189_626, 0.577_350_269_189_626],
            vec![1.0, 1.0],
        ),
        3 => (
            vec![-0.774_596_669_241_483, 0.0, 0.774_596_669_241_483],
            vec![
                0.555_555_555_555_556,
                0.888_888_888_888_889,
                0.555_555_555_555_556,
            ],
        ),
        4 => (
            vec![
                -0.861_136_311_594_053,
                -0.339_981_043_584_856,
                0.339_981_043_584_856,
                0.861_136_311_594_053,
            ],
            vec![
                0.347_854_845_137_454,
                0.652_145_154_862_546,
                0.652_145_154_862_546,
                0.347_854_845_137_454,
            ],
        ),
        _ => (
            vec![
                -0.906_179_845_938_664,
                -0.538_469_310_105_683,
                0.0,
                0.538_469_310_105_683,
                0.906_179_845_938_664,
            ],
            vec![
                0.236_926_885_056_189,
                0.478_628_670_499_366,
                0.568_888_888_888_889,
                0.478_628_670_499_366,
                0.236_926_885_056_189,
            ],
        ),
    };
    (
        x.iter().map(|v| 0.5 * (v + 1.0)).collect(),
        w.iter().map(|v| 0.5 * v).collect(),
    )
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A smooth stand-in physics for unit tests of the fitting machinery (NOT the model):
    /// a neutral specular lobe around the mirror direction plus a body term exp(-2 sigma_a)
    /// times a Lambert-like cosine, attenuated by 0.6^n with depth.
    pub struct ToyPhysics;
    impl PixelPhysics for ToyPhysics {
        fn shade(&self, wi: DVec3, wo: DVec3, t: DVec3, s: f64, n: f64) -> f64 {
            let body = 0.25 * (-2.0 * s).exp() * wi.z.max(0.0) * 0.6f64.powf(n);
            let r = if n == 0.0 {
                self.shade_r(wi, wo, t)
            } else {
                0.0
            };
            body + r
        }
        fn shade_r(&self, wi: DVec3, wo: DVec3, t: DVec3) -> f64 {
            let sh = (wi.dot(t) + wo.dot(t)) * 0.5;
            0.03 * (-(sh * sh) / (2.0 * 0.1f64.powi(2))).exp() * wi.z.max(0.0)
        }
    }

    #[test]
    fn table_interpolates_smooth_functions() {
        // Against the function itself between nodes: a relative error below 1e-3 on 48 nodes.
        let g = SigmaGrid::new(48);
        let f = |s: f64| 0.02 + 0.3 * (-1.7 * s).exp() + 0.05 / (1.0 + s);
        let t = Table1D::new(&g, (0..g.n).map(|i| f(g.sigma(i))).collect());
        for k in 0..500 {
            let s = (k as f64 / 499.0 * SIGMA_MAX.ln_1p()).exp_m1();
            let rel = (t.eval(s) - f(s)).abs() / f(s);
            assert!(rel < 1e-3, "s = {s}: {rel}");
        }
        // Nodes are exact; beyond the grid the last value holds.
        assert!((t.eval(g.sigma(7)) - f(g.sigma(7))).abs() < 1e-12);
        assert_eq!(t.eval(1e6), t.values[47]);
    }

    #[test]
    fn quadratures_integrate_what_they_should() {
        // E[tau^2] = spread^2 and E[1] = 1 under the Gauss-Hermite rule.
        for n in [3, 5] {
            let q = tilt_quadrature(n, 0.2);
            let m0: f64 = q.iter().map(|p| p.1).sum();
            let m2: f64 = q.iter().map(|p| p.1 * p.0 * p.0).sum();
            assert!(
                (m0 - 1.0).abs() < 1e-12 && (m2 - 0.04).abs() < 1e-12,
                "{n}: {m0} {m2}"
            );
        }
        // Integral of mu^3 over (0, 1) = 1/4.
        for n in [3, 4, 5] {
            let (x, w) = gauss_legendre_01(n);
            let s: f64 = x.iter().zip(&w).map(|(x, w)| w * x.powi(3)).sum();
            assert!((s - 0.25).abs() < 1e-12);
        }
        let w = depth_weights(1.0, 8);
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12 && w[0] > w[1] && w[1] > w[2]);
        assert_eq!(depth_weights(0.0, 4), vec![1.0, 0.0, 0.0, 0.0]);
    }

    #[test]
    fn occlusion_law_of_light_and_ambient() {
        use crate::spec::DEFAULT_DEPTH;
        // Camera-space direction at polar angle `pol` (deg) from the view, azimuth `az` (deg)
        // from the strand of in-plane angle `alpha`.
        let dir = |pol: f64, az: f64, alpha: f64| {
            let (p, a) = (pol.to_radians(), (az.to_radians() + alpha));
            DVec3::new(p.sin() * a.cos(), p.sin() * a.sin(), p.cos())
        };
        // The calibrated value at the calibration direction, whatever the strand's angle.
        let [ra, rc, rz] = DEPTH_REFERENCE;
        for alpha in [0.0, 1.0, -2.5, 0.5 * std::f64::consts::PI] {
            let (c, s) = (f64::cos(alpha), f64::sin(alpha));
            let d = DVec3::new(ra * c - rc * s, ra * s + rc * c, rz);
            assert!(
                (occlusion_depth(d, alpha) - DEFAULT_DEPTH).abs() < 1e-9,
                "alpha {alpha}"
            );
        }
        // Toward the camera (a flash) almost nothing is in the way (measured 0; the law's offset,
        // which keeps 15-30 deg right, leaves 0.06 fibres there).
        assert!(occlusion_depth(DVec3::Z, 0.3) < 0.07);
        for alpha in [0.0, 0.7, 1.5 * std::f64::consts::PI] {
            let across = |pol: f64| occlusion_depth(dir(pol, 90.0, alpha), alpha);
            let along = |pol: f64| occlusion_depth(dir(pol, 0.0, alpha), alpha);
            // Grows toward grazing, fastest across the strands (measured 0.58 / 1.41 / 8.44 at
            // 30 / 60 / 85 deg across vs 0.04 / 0.14 / 0.91 along, DEFAULT_DEPTH 0.34 at 31 deg).
            let mut prev = (0.0, 0.0);
            for pol in [30.0, 45.0, 60.0, 75.0, 85.0] {
                let (a, l) = (across(pol), along(pol));
                assert!(
                    a > prev.0 && l > prev.1 && a > 3.0 * l,
                    "{pol} deg: across {a}, along {l}"
                );
                prev = (a, l);
            }
            assert!(
                (across(60.0) - 1.41).abs() < 0.2 && (across(85.0) - 8.44).abs() < 1.0,
                "{} {}",
                across(60.0),
                across(85.0)
            );
            assert!(along(60.0) < 0.3 && along(85.0) < 1.5);
            // Symmetric: the two sides of the strand, root and tip.
            assert!((across(50.0) - occlusion_depth(dir(50.0, -90.0, alpha), alpha)).abs() < 1e-12);
            assert!((along(50.0) - occlusion_depth(dir(50.0, 180.0, alpha), alpha)).abs() < 1e-12);
        }
        // The key light's tables take the same law per angle bin: a light from above (along
        // vertical strands) crosses fewer fibres than one from the side (across them).
        let cfg = SurrogateConfig::default();
        let mut need = vec![false; cfg.angle_bins];
        let vertical = angle_bin(1.5 * std::f64::consts::PI, cfg.angle_bins);
        need[vertical] = true;
        let top = build_tables(&ToyPhysics, dir(40.0, 90.0, 0.0), &need, cfg);
        let side = build_tables(&ToyPhysics, dir(40.0, 0.0, 0.0), &need, cfg);
        let law = |t: &Tables| occlusion_depth(t.light_dir, bin_centre(vertical, cfg.angle_bins));
        assert!(
            (top.light_depth[vertical] - law(&top)).abs() < 1e-12
                && (side.light_depth[vertical] - law(&side)).abs() < 1e-12
        );
        assert!(
            side.light_depth[vertical] > 3.0 * top.light_depth[vertical],
            "{} {}",
            side.light_depth[vertical],
            top.light_depth[vertical]
        );
    }

    #[test]
    fn ambient_does_not_depend_on_in_plane_angle() {
        // The claim that lets one ambient table serve every angle bin: rotate the strand about
        // the view axis and integrate the toy physics over the half-space directly.
        let (mus, mws) = gauss_legendre_01(5);
        let integ = |alpha: f64| {
            let mut s = 0.0;
            for (&mu, &mw) in mus.iter().zip(&mws) {
                for k in 0..64 {
                    let ph = (k as f64 + 0.5) * std::f64::consts::TAU / 64.0;
                    let st = (1.0 - mu * mu).sqrt();
                    let wi = DVec3::new(st * ph.cos(), st * ph.sin(), mu);
                    s += mw * ToyPhysics.shade(wi, DVec3::Z, tangent(alpha, 0.3), 0.5, 0.0);
                }
            }
            s
        };
        let a = integ(0.0);
        for alpha in [0.7, 2.0, 4.0] {
            assert!((integ(alpha) - a).abs() < 1e-3 * a, "{alpha}");
        }
    }

    #[test]
    fn environment_shape_terms_keep_a_facing_surface_irradiance() {
        // A Lambertian surface facing the camera (radiance d_z / pi per unit radiance from d,
        // whatever the depth): the uniform term gives it its irradiance / pi = 1, the front term
        // nothing (the integral of (1.5 mu - 1) mu over the half-space is 0); the along term of
        // a surface that does not care about the strand is 0 by the azimuth symmetry.
        struct Card;
        impl PixelPhysics for Card {
            fn shade(&self, wi: DVec3, _wo: DVec3, _t: DVec3, _s: f64, _n: f64) -> f64 {
                wi.z.max(0.0) / std::f64::consts::PI
            }
            fn shade_r(&self, _wi: DVec3, _wo: DVec3, _t: DVec3) -> f64 {
                0.0
            }
        }
        let cfg = SurrogateConfig {
            tilt_nodes: 1,
            ..Default::default()
        };
        let a = build_ambient(&Card, cfg);
        for s in [0.0, 1.0, 10.0] {
            assert!(
                (a.uniform.eval(s) - 1.0).abs() < 2e-3,
                "{}",
                a.uniform.eval(s)
            );
            assert!(a.front.eval(s).abs() < 2e-3, "{}", a.front.eval(s));
            assert!(a.along.eval(s).abs() < 1e-9, "{}", a.along.eval(s));
        }
    }

    #[test]
    fn brighter_above_reaches_a_strand_only_along_it() {
        // The claim behind one along table: for a strand along +x the d_y (across) moment of
        // shade vanishes (mirror symmetry), the d_x (along) moment does not for a fibre whose
        // lobes lean along it; so a strand at in-plane angle alpha sees the d_y term as
        // sin(alpha) times the along moment. The toy's R lobe peaks at wi . t = -wo . t, and a
        // tilted strand (tau = 0.3) leans it toward -x.
        let (mus, mws) = gauss_legendre_01(5);
        let moment = |alpha: f64, dir: DVec3| {
            let mut s = 0.0;
            for (&mu, &mw) in mus.iter().zip(&mws) {
                for k in 0..64 {
                    let ph = (k as f64 + 0.5) * std::f64::consts::TAU / 64.0;
                    let st = (1.0 - mu * mu).sqrt();
                    let wi = DVec3::new(st * ph.cos(), st * ph.sin(), mu);
                    s += mw
                        * wi.dot(dir)
                        * ToyPhysics.shade(wi, DVec3::Z, tangent(alpha, 0.3), 0.5, 0.0);
                }
            }
            s
        };
        let along = moment(0.0, DVec3::X);
        assert!(along.abs() > 1e-4, "{along}");
        assert!(moment(0.0, DVec3::Y).abs() < 1e-9 * along.abs().max(1.0));
        for alpha in [0.6, 1.5, -2.2] {
            let dy = moment(alpha, DVec3::Y);
            assert!(
                (dy - alpha.sin() * along).abs() < 1e-3 * along.abs(),
                "{alpha}: {dy} vs {}",
                alpha.sin() * along
            );
        }
    }

    #[test]
    fn environment_behind_the_hair_adds_light_through_its_fibre_count() {
        // The law: 12.4 straight back; across the strands the path's projection across them
        // grows as 1 / |d_z| (measured 24.2 at 120 deg), along them it does not (12.5).
        // Polar angle from the view axis, azimuth from the strand (0: along, 90: across).
        let back = |pol: f64, az: f64| {
            let (p, a) = (f64::to_radians(pol), f64::to_radians(az));
            DVec3::new(p.sin() * a.cos(), p.sin() * a.sin(), p.cos())
        };
        assert!((behind_depth(back(180.0, 0.0), 0.0, 12.4) - 12.4).abs() < 1e-9);
        assert!((behind_depth(back(120.0, 90.0), 0.0, 12.4) - 24.8).abs() < 0.1);
        assert!((behind_depth(back(120.0, 0.0), 0.0, 12.4) - 12.4).abs() < 0.1);
        // A fibre that transmits light from every side, 0.9 per fibre crossed.
        struct Through;
        impl PixelPhysics for Through {
            fn shade(&self, _wi: DVec3, _wo: DVec3, _t: DVec3, s: f64, n: f64) -> f64 {
                0.1 * (-s).exp() * 0.9f64.powf(n)
            }
            fn shade_r(&self, _wi: DVec3, _wo: DVec3, _t: DVec3) -> f64 {
                0.0
            }
        }
        let cfg = SurrogateConfig {
            tilt_nodes: 1,
            ..Default::default()
        };
        let front = build_ambient(&Through, cfg).uniform;
        let both = build_ambient(
            &Through,
            SurrogateConfig {
                behind_fibres: 12.4,
                ..cfg
            },
        )
        .uniform;
        let s0 = 0.0;
        let added = both.eval(s0) - front.eval(s0);
        // Straight-back transmission 0.9^12.4 = 0.27, less toward grazing: between 0 and that
        // over the back half-space (2 pi sr) of 0.1 / sr.
        assert!(
            added > 0.0 && added < 0.1 * 0.9f64.powf(12.4) * std::f64::consts::TAU,
            "{added}"
        );
        assert!(
            added > 0.2 * 0.1 * 0.9f64.powf(12.4) * std::f64::consts::TAU,
            "{added}"
        );
        // Proportional to the body term at every sigma_a (the physics' exp(-s)).
        assert!(((both.eval(1.0) - front.eval(1.0)) / added - (-1.0f64).exp()).abs() < 1e-3);
    }

    #[test]
    fn tables_are_decreasing_in_sigma_and_match_direct_sums() {
        let cfg = SurrogateConfig {
            angle_bins: 8,
            ..Default::default()
        };
        let mut needed = vec![false; 8];
        needed[6] = true;
        let l = DVec3::new(-0.3, 0.45, 0.84).normalize();
        let t = build_tables(&ToyPhysics, l, &needed, cfg);
        assert!(t.light[0].is_none() && t.light[6].is_some());
        let tab = &t.light[6].as_ref().unwrap()[0];
        for w in tab.values.windows(2) {
            assert!(w[1] <= w[0] + 1e-15);
        }
        // A direct tilt-quadrature sum at one sigma_a equals the table at a node.
        let s = t.grid.sigma(5);
        let direct: f64 = tilt_quadrature(5, cfg.tilt_spread)
            .iter()
            .map(|&(tau, w)| {
                w * ToyPhysics.shade(l, DVec3::Z, tangent(bin_centre(6, 8), tau), s, 0.0)
            })
            .sum();
        assert!((tab.eval(s) - direct).abs() < 1e-12 * direct.max(1e-30));
    }
}
