//! Chiang, Bitterli, Tappan, Burley 2016, "A Practical and Controllable Hair and Fur Model for
//! Production Path Tracing" (EGSR / Computer Graphics Forum; "the paper" below), the
//! energy-conserving fibre model of pbrt-v3 and Blender Cycles' Principled Hair BSDF, with the
//! longitudinal function of d'Eon et al. 2011:
//!
//! ```text
//! S(wi, wo) = sum_p M_p(theta_i, theta_r) A_p(theta_r, h) N_p(phi; theta_r, h) / cos(theta_i),   p = 0, 1, 2, >= 3
//! ```
//!
//! in 1/sr with the project's radiance convention ([`crate::fiber_model`]): a directional light
//! of irradiance E makes the fibre send `L = E S cos(theta_i)` toward wo. (pbrt's f() is this
//! S: it divides by the cosine to the ribbon normal and its integrator multiplies it back;
//! Cycles' eval is S cos(theta_i) = sum M A N.) Untilted, every M_p is a unit density in
//! theta_i against cos(theta_i) d theta_i and every N_p a unit density over the circle, so the
//! white furnace `integral of S cos(theta_i) d omega_i` is sum_p A_p = 1 at sigma_a = 0 for
//! every view and offset; with the cuticle tilt that stays exact in pbrt's form of the tilt and
//! holds near the normal plane in Cycles' (below, "Cuticle tilt").
//!
//! * [`longitudinal`]: M_p (d'Eon's function), its sampling, I0, the longitudinal roughness map.
//! * [`attenuation`]: A_p, of the view angle theta_r and the offset h.
//! * [`azimuthal`]: the trimmed logistic N_p about the exit azimuth Phi(p, h), the azimuthal
//!   roughness map, and
//!   its average over h (the far field).
//!
//! # Lobes and their parameters
//!
//! | lobe k | path | variance of M | tilt_k | peak of M at theta_i + theta_r | N |
//! |---|---|---|---|---|---|
//! | 0 | R   | v   | +2 alpha | -2 alpha | TL(phi - Phi(0, h)) |
//! | 1 | TT  | v/4 | -alpha   | +alpha   | TL(phi - Phi(1, h)) |
//! | 2 | TRT | 4 v | -4 alpha | +4 alpha | TL(phi - Phi(2, h)) |
//! | 3 | p >= 3 | 4 v | 0     | 0        | 1/(2 pi) |
//!
//! with v from beta_m ([`longitudinal::variance_from_roughness`]) and the logistic scale s from
//! beta_n ([`azimuthal::logistic_scale`]).
//!
//! # Cuticle tilt
//! The scales of the cuticle tilt the surface by alpha, and each lobe's M_p is d'Eon's function
//! with one of its two angles rotated by tilt_k ([`TiltSide`]):
//! * `View` (the default; pbrt-v3 and pbrt-v4): M_p(theta_i, theta_r + tilt_k). Every M_p stays
//!   a unit density in theta_i, so the furnace is exactly 1 for every view.
//! * `Light` (Blender Cycles 3.x): M_p(theta_i + tilt_k, theta_r). In the normal plane the
//!   furnace is 1; away from it, it departs oddly in theta_r (within 3.5 % for |theta_r| <= 45
//!   deg at alpha = 2 deg) and toward grazing views far from 1. In a swatch's long
//!   multiple-scattering paths the difference adds up: rendered in `path` mode, light blonde
//!   reads 3-4 % darker with `View` than with `Light`, which is what Cycles renders
//!   (docs/reference.md, "Validation against Blender Cycles").
//!
//! A, Phi and the 1/cos(theta_i) use the untilted angles in both. Sign: with the tangent
//! root -> tip, alpha > 0 puts the R highlight toward the ROOT: M_R peaks at theta_i + theta_r
//! = -2 alpha (for light along the normal, the view at theta_r = -2 alpha). That is Blender
//! Cycles' sign (its Offset of 2 deg, pinned against Cycles' renders) and Marschner's
//! alpha_R = -alpha; TT and TRT move the other way, +alpha and +4 alpha. pbrt-v3's code has
//! the opposite sign for the same tangent. Test: `tilt_sign_puts_the_r_peak_at_minus_two_alpha`.
//!
//! # Offset h
//! h = sin(gamma_o) in [-1, 1] is where the view ray meets the fibre; [`offset_from_normal`]
//! gives it from the surface normal at the hit, with the sign that puts the R lobe on the
//! mirror direction of the surface. The far field (h not known, [`crate::fiber_model`]) averages
//! S over h uniform in [-1, 1]; A_p depends on h, so each lobe's azimuthal factor becomes
//! Nbar_p = 1/2 int A_p(h) N_p(phi; h) dh ([`azimuthal`], module doc "Far field").
//!
//! # Sampling
//! [`FiberModel::sample`] follows the paper (and pbrt-v3's Sample_f): with the offset unknown
//! it first draws h uniformly in [-1, 1] (the far field); it picks lobe k with probability
//! proportional to sum_c weight_c A_k,c(h) (the path throughput `ScatterPoint::weight`),
//! draws theta_i from d'Eon's lobe about the mirror of the lobe's TILTED view angle (with
//! `View` the density M_k of eval exactly; with `Light` one that peaks where eval's M_k does,
//! so eval cos / pdf is then not constant but the estimate stays unbiased), and phi_i - phi_o from the
//! trimmed logistic about Phi(k, h) (uniform for the residual lobe). [`FiberModel::pdf`] is
//! the density of exactly that procedure: per offset in closed form, sum_k q_k M_k N_k; for
//! the far field the mixture over h, sum_k M_k 1/2 int q_k(h) N_k(phi; h) dh, on the cell rule
//! of [`azimuthal`] with the lobe probabilities at its nodes (the integral's quadrature error,
//! ~3e-4 relative at most, is the only difference from the sampler's density).
//!
//! # The factorised form
//! S = sum_k G M_k N_k with G = 1/cos(theta_i), M_k the tilted d'Eon function of the table,
//! N_k = Nbar_k(|theta_r|, phi; sigma_a) (even in theta_r and in phi), zeta = |theta_r|.
//!
//! # Not reciprocal
//! A_p, Phi and the tilt are functions of the view angle only and the 1/cos(theta_i) is not
//! symmetric, so S(wi, wo) != S(wo, wi) in general. It is exactly reciprocal (far field) on the
//! specular cone theta_i = -theta_r with alpha = 0, where every factor is symmetric; elsewhere
//! the deviation is measured in `physics/tests/chiang.rs` (reciprocity_where_it_holds_and_how_far_elsewhere).
use crate::error::ParamError;
pub mod attenuation;
pub mod azimuthal;
pub mod far_field;
pub mod longitudinal;

use crate::angles::FiberAngles;
use crate::fiber_model::{FiberModel, ScatterPoint, MAX_LOBES};
use crate::sampling::Rng;
use attenuation::Section;
use azimuthal::{CellRule, TrimmedLogistic};
use glam::DVec3;
use std::f64::consts::{FRAC_PI_2, TAU};

/// Parameters of Chiang's fibre (radians for the angle).
///
/// The defaults are the Blender Cycles settings the project's Cycles renders were made with
/// (docs/reference.md, "Validation against Blender Cycles"): IOR 1.55, Roughness 0.3, Radial Roughness 0.3, Offset 2 deg.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChiangParams {
    /// Relative refractive index of the fibre, in (1, 4].
    pub eta: f64,
    /// Longitudinal roughness beta_m in [0.01, 1] (Cycles' Roughness); v = (0.726 b + 0.812
    /// b^2 + 3.7 b^20)^2 for R.
    pub beta_m: f64,
    /// Azimuthal roughness beta_n in [0.01, 1] (Cycles' Radial Roughness); logistic scale
    /// s = sqrt(pi/8) (0.265 b + 1.194 b^2 + 5.372 b^22).
    pub beta_n: f64,
    /// Cuticle tilt alpha, radians, |alpha| <= 30 deg (Cycles' Offset); alpha > 0 moves the R
    /// highlight toward the root (module doc, "Cuticle tilt").
    pub alpha: f64,
    /// Which angle of M_p the tilt rotates (module doc, "Cuticle tilt").
    pub tilt_side: TiltSide,
}

/// The angle of each lobe's M_p that the cuticle tilt rotates (module doc, "Cuticle tilt").
/// Both put the lobe's peak at the same theta_i + theta_r; they differ away from it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TiltSide {
    /// M_p(theta_i, theta_r + tilt_p), as pbrt-v3 and pbrt-v4: every M_p stays a unit density
    /// in theta_i, so the white furnace is exactly 1 for every view.
    #[default]
    View,
    /// M_p(theta_i + tilt_p, theta_r), as Blender Cycles 3.x: what the Cycles renders were made
    /// with; the furnace is then 1 only near the fibre's normal plane.
    Light,
}

impl TiltSide {
    /// The name in scene and spec files (`"view"`, `"light"`).
    pub fn name(self) -> &'static str {
        match self {
            TiltSide::View => "view",
            TiltSide::Light => "light",
        }
    }

    /// The side named `s`, or Err listing the names.
    pub fn from_name(s: &str) -> Result<TiltSide, ParamError> {
        match s {
            "view" => Ok(TiltSide::View),
            "light" => Ok(TiltSide::Light),
            _ => Err(ParamError(format!(
                "Chiang fibre parameter `tilt_side` = \"{s}\" is not known (valid: \"view\", \"light\")"
            ))),
        }
    }
}

impl Default for ChiangParams {
    fn default() -> Self {
        ChiangParams {
            eta: 1.55,
            beta_m: 0.3,
            beta_n: 0.3,
            alpha: 2f64.to_radians(),
            tilt_side: TiltSide::View,
        }
    }
}

impl ChiangParams {
    /// Ok, or Err naming the first field out of range, its value and the valid range:
    /// eta in (1, 4], beta_m and beta_n in [0.01, 1], |alpha| <= 30 deg, all finite.
    pub fn validate(&self) -> Result<(), ParamError> {
        fn check(name: &str, v: f64, ok: bool, range: &str) -> Result<(), ParamError> {
            if !v.is_finite() {
                return Err(ParamError(format!(
                    "Chiang fibre parameter `{name}` = {v} is not a finite number (valid: {range})"
                )));
            }
            if !ok {
                return Err(ParamError(format!(
                    "Chiang fibre parameter `{name}` = {v} is out of range: must be {range}"
                )));
            }
            Ok(())
        }
        check(
            "eta",
            self.eta,
            self.eta > 1.0 && self.eta <= 4.0,
            "in (1, 4]",
        )?;
        check(
            "beta_m",
            self.beta_m,
            (0.01..=1.0).contains(&self.beta_m),
            "in [0.01, 1]",
        )?;
        check(
            "beta_n",
            self.beta_n,
            (0.01..=1.0).contains(&self.beta_n),
            "in [0.01, 1]",
        )?;
        check(
            "alpha",
            self.alpha,
            self.alpha.abs() <= 30f64.to_radians(),
            "in [-30, 30] deg, i.e. |alpha| <= 0.5236 rad",
        )
    }
}

/// Floor of cos(theta_i) in G = 1/cos(theta_i). It guards light exactly along the fibre
/// (theta_i = +-pi/2), where the fibre's projected width vanishes and S diverges while
/// L = E S cos(theta_i) stays finite; it acts only within 1e-5 rad of the axis, a solid angle
/// of ~3e-10 sr.
pub const COS_THETA_I_MIN: f64 = 1e-5;

/// Number of lobes k of the factorised form: R, TT, TRT, residual.
const LOBES: usize = 4;

/// Chiang's fibre model for one parameter set, with its per-lobe constants and its far-field
/// tables (shared between models of the same eta and beta_n).
#[derive(Clone, Debug)]
pub struct Chiang {
    params: ChiangParams,
    /// Variance of M per lobe: v, v/4, 4 v, 4 v.
    v: [f64; LOBES],
    /// ln of the normalisation of M per lobe ([`longitudinal::ln_normalisation`]).
    ln_norm: [f64; LOBES],
    /// (sin, cos) of the rotation added to theta_r per lobe: 2 alpha, -alpha, -4 alpha, 0.
    tilt: [(f64, f64); LOBES],
    tl: TrimmedLogistic,
    /// Cells of the direct far-field rule of `pdf`.
    cells: usize,
    table: std::sync::Arc<far_field::FarFieldTable>,
}

impl Chiang {
    /// The model for `params` (see [`ChiangParams::validate`]; outside the valid range the
    /// functions stay finite but mean little). Use [`Chiang::try_new`] on user input.
    pub fn new(params: ChiangParams) -> Chiang {
        let s = azimuthal::logistic_scale(params.beta_n);
        let (rows, cols, cells) = far_field::grid_for(s);
        Chiang::with_grids(params, rows, cols, cells, far_field::cells_for(s))
    }

    /// [`Chiang::new`] after [`ChiangParams::validate`].
    pub fn try_new(params: ChiangParams) -> Result<Chiang, ParamError> {
        params.validate()?;
        Ok(Chiang::new(params))
    }

    /// The model with a far-field table of `rows` x `cols` nodes computed on `table_cells`
    /// cells, and `pdf_cells` cells in the direct h-average of the far-field `pdf` (clamped
    /// to 2 ..= [`azimuthal::MAX_CELLS`]); for accuracy studies. [`Chiang::new`] picks them
    /// from the azimuthal roughness ([`far_field::grid_for`]).
    pub fn with_grids(
        params: ChiangParams,
        rows: usize,
        cols: usize,
        table_cells: usize,
        pdf_cells: usize,
    ) -> Chiang {
        let v = longitudinal::variance_from_roughness(params.beta_m);
        let v = [v, 0.25 * v, 4.0 * v, 4.0 * v];
        let a = params.alpha;
        let tl = TrimmedLogistic::new(azimuthal::logistic_scale(params.beta_n));
        Chiang {
            params,
            v,
            ln_norm: v.map(longitudinal::ln_normalisation),
            tilt: [2.0 * a, -a, -4.0 * a, 0.0].map(|t: f64| t.sin_cos()),
            tl,
            cells: pdf_cells.clamp(2, azimuthal::MAX_CELLS),
            table: far_field::cached(params.eta, &tl, rows, cols, table_cells),
        }
    }

    /// The parameters.
    pub fn params(&self) -> &ChiangParams {
        &self.params
    }

    /// The same model with its far field (R, TT, TRT) averaged over the offsets h with the
    /// density (1 - falloff h^2) / (1 - falloff / 3) in place of the uniform one
    /// ([`far_field::FarFieldTable::new_weighted`]): what a camera sees of fibres whose edges
    /// are partly covered by others. Per-offset evaluation (`eval_at` with h) is unchanged.
    /// `falloff` in [0, 1]; 0 gives the model itself.
    pub fn with_visible_offsets(&self, falloff: f64) -> Chiang {
        let (rows, cols, cells, _) = self.table.built_with();
        Chiang {
            table: far_field::cached_weighted(
                self.params.eta,
                &self.tl,
                rows,
                cols,
                cells,
                falloff.clamp(0.0, 1.0),
            ),
            ..self.clone()
        }
    }

    /// The variance of M of lobe k (R, TT, TRT, residual), rad^2 in theta_i.
    pub fn variance(&self, k: usize) -> f64 {
        self.v[k.min(LOBES - 1)]
    }

    /// The logistic scale s of the azimuthal lobes (radians).
    pub fn logistic_scale(&self) -> f64 {
        self.tl.scale()
    }

    /// The number of cells of the h-average in the far-field `pdf` ([`azimuthal::CellRule`]).
    pub fn far_field_cells(&self) -> usize {
        self.cells
    }

    /// The tilted (sin, cos) of an angle (theta_i for eval, theta_r for the sampler) for lobe k.
    #[inline]
    fn tilt_for(&self, k: usize, sin: f64, cos: f64) -> (f64, f64) {
        let (st, ct) = self.tilt[k];
        longitudinal::tilted(sin, cos, st, ct)
    }

    /// M_k of eval for the pair `g` (module doc, "Cuticle tilt"): d'Eon's function of theta_i
    /// and theta_r, one of them tilted by tilt_k.
    #[inline]
    fn m_lobe(&self, k: usize, g: &Pair) -> f64 {
        match self.params.tilt_side {
            TiltSide::View => self.m_sampled(k, g),
            TiltSide::Light => {
                let (si, ci) = self.tilt_for(k, g.si, g.ci);
                longitudinal::longitudinal(si, ci, g.sr, g.cr, self.v[k], self.ln_norm[k])
            }
        }
    }

    /// The sampler's longitudinal density of lobe k (module doc, "Sampling"): d'Eon's function
    /// of theta_i and the tilted view theta_r + tilt_k, a unit density in theta_i.
    #[inline]
    fn m_sampled(&self, k: usize, g: &Pair) -> f64 {
        let (so, co) = self.tilt_for(k, g.sr, g.cr);
        longitudinal::longitudinal(g.si, g.ci, so, co, self.v[k], self.ln_norm[k])
    }

    /// The four M_k (R, TT, TRT, residual) for the angles `a`, 1/rad (per cos(theta_i)
    /// d theta_i).
    pub fn longitudinals(&self, a: &FiberAngles) -> [f64; 4] {
        let g = Pair::from_angles(a);
        [0, 1, 2, 3].map(|k| self.m_lobe(k, &g))
    }

    /// The far-field azimuthal factors Nbar_k(theta_r, phi) of the four lobes (R, TT, TRT,
    /// residual), attenuation included, per channel of `sigma_a` (1/rad): the h-average of
    /// A_k N_k, from the model's tables ([`far_field`]). Even in theta_r and in phi.
    pub fn far_field_azimuthal<const C: usize>(
        &self,
        theta_r: f64,
        phi: f64,
        sigma_a: [f64; C],
    ) -> [[f64; C]; 4] {
        self.table
            .eval(theta_r, theta_r.sin(), phi, &sigma_a, [true; 4])
    }

    /// The far-field azimuthal factors as [`Chiang::far_field_azimuthal`], computed directly
    /// on a cell rule of `cells` cells ([`azimuthal::CellRule`]) instead of the tables.
    pub fn far_field_azimuthal_direct<const C: usize>(
        &self,
        theta_r: f64,
        phi: f64,
        sigma_a: [f64; C],
        cells: usize,
    ) -> [[f64; C]; 4] {
        let (sr, cr) = theta_r.sin_cos();
        let sec = Section::new(self.params.eta, sr, cr.max(0.0));
        CellRule::new(&sec, cells).far_field(&self.tl, phi, &sigma_a)
    }

    /// The azimuthal factors N_k (trimmed logistics, residual 1/(2 pi); no attenuation) at the
    /// offset `h` for the view whose 1/eta' is `inv_eta_p`, at the azimuth `phi` (the
    /// project's phi = phi_r - phi_i), 1/rad.
    #[inline]
    fn azimuthals_at(&self, inv_eta_p: f64, h: f64, phi: f64) -> [f64; 4] {
        let (gamma_o, gamma_t) = offset_angles(h, inv_eta_p);
        // Lobe p is centred at phi_i - phi_o = Phi(p, h), i.e. at phi = -Phi(p, h).
        let d = |p: u32| {
            self.tl
                .pdf(-phi - azimuthal::exit_azimuth(p, gamma_o, gamma_t))
        };
        [d(0), d(1), d(2), 1.0 / TAU]
    }

    /// S per lobe k (R, TT, TRT, residual) and channel at the offset `h` (1/sr; G included).
    pub fn lobes_at<const C: usize>(
        &self,
        a: &FiberAngles,
        h: f64,
        sigma_a: [f64; C],
    ) -> [[f64; C]; 4] {
        self.lobes_offset(&Pair::from_angles(a), h, sigma_a)
    }

    fn lobes_offset<const C: usize>(&self, g: &Pair, h: f64, sigma_a: [f64; C]) -> [[f64; C]; 4] {
        let sec = Section::new(self.params.eta, g.sr, g.cr);
        let att = sec.attenuations(h, &sigma_a);
        let n = self.azimuthals_at(sec.inv_eta_p(), h, g.phi);
        let geo = 1.0 / g.ci.max(COS_THETA_I_MIN);
        let mut out = [[0.0; C]; 4];
        for k in 0..LOBES {
            let mn = geo * self.m_lobe(k, g) * n[k];
            for c in 0..C {
                out[k][c] = mn * att[k][c];
            }
        }
        out
    }

    /// Far-field S per lobe k (R, TT, TRT, residual) and channel (1/sr; G included), lobes
    /// with a false flag left at 0.
    fn lobes_far<const C: usize>(
        &self,
        g: &Pair,
        sigma_a: [f64; C],
        lobes: [bool; 4],
    ) -> [[f64; C]; 4] {
        let n = self.table.eval(g.theta_r, g.sr, g.phi, &sigma_a, lobes);
        let geo = 1.0 / g.ci.max(COS_THETA_I_MIN);
        let mut out = [[0.0; C]; 4];
        for k in 0..LOBES {
            if lobes[k] {
                let gm = geo * self.m_lobe(k, g);
                out[k] = n[k].map(|x| gm * x);
            }
        }
        out
    }

    /// The lobe-selection probabilities of [`FiberModel::sample`] from the attenuations `att`:
    /// proportional to sum_c weight_c A_k,c (the light each lobe carries along this path);
    /// without a usable weight (all zero, negative or not finite) to sum_c A_k,c.
    fn lobe_probabilities(att: &[[f64; 3]; 4], weight: [f64; 3]) -> [f64; 4] {
        let w = weight.map(|x| if x.is_finite() { x.max(0.0) } else { 0.0 });
        let w = if w.iter().sum::<f64>() > 0.0 {
            w
        } else {
            [1.0; 3]
        };
        let e = att.map(|a| a[0] * w[0] + a[1] * w[1] + a[2] * w[2]);
        // A_0 = F >= ((eta - 1)/(eta + 1))^2 > 0 and some w_c > 0, so the sum is positive.
        let total = e.iter().sum::<f64>();
        e.map(|x| x / total)
    }
}

/// (gamma_o, gamma_t) of the offset `h` for 1/eta' = `inv_eta_p`: asin(h) and asin(h / eta').
/// The fast arcsine (2e-8 rad) is used by eval, pdf and sample alike, so they stay consistent.
#[inline]
fn offset_angles(h: f64, inv_eta_p: f64) -> (f64, f64) {
    let h = h.clamp(-1.0, 1.0);
    (
        crate::sampling::asin_fast(h),
        crate::sampling::asin_fast(h * inv_eta_p),
    )
}

/// The sines and cosines of theta_i, theta_r and the azimuth phi = phi_r - phi_i of a
/// light/view pair (as [`FiberAngles`], whose conventions these follow, without going through
/// the angles where the directions give them directly).
#[derive(Clone, Copy, Debug)]
struct Pair {
    si: f64,
    ci: f64,
    sr: f64,
    cr: f64,
    /// theta_r (the far-field tables are laid out in it).
    theta_r: f64,
    phi: f64,
}

impl Pair {
    fn from_angles(a: &FiberAngles) -> Pair {
        let (si, ci) = a.theta_i.sin_cos();
        let (sr, cr) = a.theta_r.sin_cos();
        Pair {
            si,
            ci: ci.max(0.0),
            sr,
            cr: cr.max(0.0),
            theta_r: a.theta_r,
            phi: a.phi,
        }
    }

    /// From the light direction `wi`, the view `wo` and the `tangent` (any lengths); a zero or
    /// non-finite vector gives the all-zero angles, as [`FiberAngles::from_directions`] does.
    #[inline]
    fn from_directions(wi: DVec3, wo: DVec3, tangent: DVec3) -> Pair {
        let (Some(u), Some(wi), Some(wo)) = (
            tangent.try_normalize(),
            wi.try_normalize(),
            wo.try_normalize(),
        ) else {
            return Pair::from_angles(&FiberAngles {
                theta_i: 0.0,
                theta_r: 0.0,
                phi: 0.0,
            });
        };
        // Rounding can put |w . u| a hair above 1 for a direction along the tangent.
        let si = wi.dot(u).clamp(-1.0, 1.0);
        let sr = wo.dot(u).clamp(-1.0, 1.0);
        let pi = wi - u * si;
        let po = wo - u * sr;
        // atan2(0, 0) = 0: a direction along the tangent gets phi = 0.
        let phi = crate::angles::wrap_angle(u.dot(pi.cross(po)).atan2(pi.dot(po)));
        Pair {
            si,
            ci: (1.0 - si * si).max(0.0).sqrt(),
            sr,
            cr: (1.0 - sr * sr).max(0.0).sqrt(),
            // The library arcsine, so that eval_rgb reads the tables at the theta_r of
            // FiberAngles (lobes_rgb) to rounding.
            theta_r: sr.asin(),
            phi,
        }
    }
}

/// The offset h = sin(gamma_o) in [-1, 1] at which a view ray along -`wo` meets a fibre with
/// tangent `tangent` where its outward surface normal is `normal` (any lengths): the sine of
/// the angle from the normal to the view, both projected into the fibre's normal plane,
/// measured right-handed about the tangent. With that sign the R lobe of
/// [`FiberModel::eval_at`] for the offset peaks at the mirror direction of -wo about `normal`
/// (Phi(0, h) = -2 gamma_o puts the exit at the azimuth of the normal's mirror image of wo).
/// 0 when wo or the normal is parallel to the tangent (no azimuth) or not finite.
pub fn offset_from_normal(tangent: DVec3, wo: DVec3, normal: DVec3) -> f64 {
    let Some(u) = tangent.try_normalize() else {
        return 0.0;
    };
    let (Some(w), Some(n)) = (
        (wo - u * wo.dot(u)).try_normalize(),
        (normal - u * normal.dot(u)).try_normalize(),
    ) else {
        return 0.0;
    };
    u.dot(n.cross(w)).clamp(-1.0, 1.0)
}

impl FiberModel for Chiang {
    fn name(&self) -> &'static str {
        "chiang"
    }

    fn eta(&self) -> f64 {
        self.params.eta
    }

    fn lobes_rgb(&self, a: &FiberAngles, sigma_a: [f64; 3]) -> [[f64; 3]; 3] {
        self.lobes_rgb_masked(a, sigma_a, [true; 3])
    }

    fn lobes_rgb_masked(
        &self,
        a: &FiberAngles,
        sigma_a: [f64; 3],
        lobes: [bool; 3],
    ) -> [[f64; 3]; 3] {
        let g = Pair::from_angles(a);
        let l = self.lobes_far(&g, sigma_a, [lobes[0], lobes[1], lobes[2], lobes[2]]);
        let mut trt = l[2];
        for c in 0..3 {
            trt[c] += l[3][c];
        }
        [l[0], l[1], trt]
    }

    fn eval_rgb(&self, wi: DVec3, wo: DVec3, tangent: DVec3, sigma_a: [f64; 3]) -> [f64; 3] {
        let g = Pair::from_directions(wi, wo, tangent);
        let l = self.lobes_far(&g, sigma_a, [true; 4]);
        [0, 1, 2].map(|c| l[0][c] + l[1][c] + l[2][c] + l[3][c])
    }

    fn eval_at(&self, wi: DVec3, p: &ScatterPoint) -> [f64; 3] {
        let Some(h) = p.h else {
            return self.eval_rgb(wi, p.wo, p.tangent, p.sigma_a);
        };
        let g = Pair::from_directions(wi, p.wo, p.tangent);
        let l = self.lobes_offset(&g, h, p.sigma_a);
        [0, 1, 2].map(|c| l[0][c] + l[1][c] + l[2][c] + l[3][c])
    }

    fn eval_at_masked(&self, wi: DVec3, p: &ScatterPoint, lobes: [bool; 3]) -> [f64; 3] {
        let Some(h) = p.h else {
            let g = Pair::from_directions(wi, p.wo, p.tangent);
            let l = self.lobes_far(&g, p.sigma_a, [lobes[0], lobes[1], lobes[2], lobes[2]]);
            return [0, 1, 2].map(|c| l[0][c] + l[1][c] + l[2][c] + l[3][c]);
        };
        let g = Pair::from_directions(wi, p.wo, p.tangent);
        let l = self.lobes_offset(&g, h, p.sigma_a);
        // The residual lobe (p >= 3) shares the TRT slot.
        let on = [lobes[0], lobes[1], lobes[2], lobes[2]];
        [0, 1, 2].map(|c| (0..4).filter(|&k| on[k]).map(|k| l[k][c]).sum())
    }

    fn shades_per_offset(&self) -> bool {
        true
    }

    fn sample(&self, p: &ScatterPoint, rng: &mut Rng) -> Option<DVec3> {
        let u = p.tangent.try_normalize()?;
        let wo = p.wo.try_normalize()?;
        let sr = wo.dot(u).clamp(-1.0, 1.0);
        let cr = (1.0 - sr * sr).max(0.0).sqrt();
        // Far field: the view ray's offset is uniform over the fibre's width.
        let h = match p.h {
            Some(h) => h.clamp(-1.0, 1.0),
            None => 2.0 * rng.uniform() - 1.0,
        };
        let sec = Section::new(self.params.eta, sr, cr);
        let att = sec.attenuations(h, &p.sigma_a);
        let q = Chiang::lobe_probabilities(&att, p.weight);
        let x = rng.uniform();
        let mut k = 0;
        let mut acc = q[0];
        while k < LOBES - 1 && x >= acc {
            k += 1;
            acc += q[k];
        }
        // The longitudinal angle: d'Eon's lobe about the mirror of this lobe's tilted view
        // (`m_sampled`, which peaks where eval's M_k does and is a unit density in theta_i).
        let (so, co) = self.tilt_for(k, sr, cr);
        let (si, ci) = longitudinal::sample_longitudinal(
            so,
            co,
            self.v[k],
            1.0 - rng.uniform(),
            rng.uniform(),
        );
        // phi_i - phi_o: the exit azimuth of path k plus the logistic spread; uniform for the
        // residual lobe.
        let dphi = if k < 3 {
            let (gamma_o, gamma_t) = offset_angles(h, sec.inv_eta_p());
            azimuthal::exit_azimuth(k as u32, gamma_o, gamma_t) + self.tl.sample(rng.uniform())
        } else {
            TAU * rng.uniform()
        };
        // The frame of the normal plane: e1 along the view's projection (phi_o = 0), e2 = u x e1
        // (right-handed about u, as FiberAngles measures azimuths).
        let e1 = (wo - u * sr)
            .try_normalize()
            .unwrap_or_else(|| crate::sampling::orthonormal_basis(u).0);
        let e2 = u.cross(e1);
        let (sp, cp) = dphi.sin_cos();
        let wi = u * si + (e1 * cp + e2 * sp) * ci;
        wi.try_normalize()
    }

    #[allow(clippy::needless_range_loop)] // the index runs over several arrays in step
    fn pdf(&self, p: &ScatterPoint, wi: DVec3) -> f64 {
        let g = Pair::from_directions(wi, p.wo, p.tangent);
        let sec = Section::new(self.params.eta, g.sr, g.cr);
        let m = [0, 1, 2, 3].map(|k| self.m_sampled(k, &g));
        if let Some(h) = p.h {
            let att = sec.attenuations(h, &p.sigma_a);
            let q = Chiang::lobe_probabilities(&att, p.weight);
            let n = self.azimuthals_at(sec.inv_eta_p(), h, g.phi);
            return (0..LOBES).map(|k| q[k] * m[k] * n[k]).sum();
        }
        // Far field: the mixture over h uniform in [-1, 1] of the per-offset densities, each
        // lobe's term 1/2 int q_k(h) N_k(phi; h) dh on the far-field rule, with the lobe
        // probabilities q_k(h) at its nodes in place of the attenuations.
        let rule = CellRule::new(&sec, self.cells);
        let w = rule.weights(&self.tl, g.phi, [true; 3]);
        let tau = rule.measure();
        let mut acc = [0.0; LOBES];
        for j in 0..rule.nodes() {
            let f = rule.f[j];
            let mut att = [[0.0; 3]; 4];
            for c in 0..3 {
                let t = attenuation::transmittance(p.sigma_a[c], rule.len[j]);
                let a = attenuation::from_fresnel_and_transmittance(f, t);
                for k in 0..LOBES {
                    att[k][c] = a[k];
                }
            }
            let q = Chiang::lobe_probabilities(&att, p.weight);
            acc[0] += w[0][j] * q[0];
            acc[1] += w[1][j] * q[1];
            acc[2] += w[2][j] * q[2];
            acc[3] += tau[j] * q[3] / TAU;
        }
        (0..LOBES).map(|k| m[k] * acc[k]).sum()
    }

    fn attenuations(&self, theta_r: f64, h: f64, sigma_a: [f64; 3]) -> [[f64; 3]; 4] {
        let (sr, cr) = theta_r.sin_cos();
        Section::new(self.params.eta, sr, cr.max(0.0)).attenuations(h, &sigma_a)
    }

    fn lobe_count(&self) -> usize {
        LOBES
    }

    fn lobe_slot(&self, k: usize) -> usize {
        [0, 1, 2, 2][k.min(LOBES - 1)]
    }

    fn lobe_shift(&self, k: usize) -> f64 {
        // The peak of M_k lies at theta_i + theta_r = -tilt_k, i.e. theta_h = -tilt_k / 2.
        let a = self.params.alpha;
        [-a, 0.5 * a, 2.0 * a, 0.0][k.min(LOBES - 1)]
    }

    fn lobe_width(&self, k: usize) -> f64 {
        // M_k has the standard deviation ~sqrt(v_k) in theta_i, half that in theta_h.
        0.5 * self.v[k.min(LOBES - 1)].sqrt()
    }

    fn longitudinal(&self, k: usize, theta_i: f64, theta_r: f64, extra_variance: f64) -> f64 {
        let k = k.min(LOBES - 1);
        // A variance in theta_h is a quarter of the one in theta_i (theta_h = (theta_i +
        // theta_r)/2 at fixed theta_r). Negative or NaN extra variance is read as 0.
        let extra = if extra_variance > 0.0 {
            4.0 * extra_variance
        } else {
            0.0
        };
        let v = self.v[k] + extra;
        let (si, ci) = theta_i.sin_cos();
        let (sr, cr) = theta_r.sin_cos();
        let (ci, cr) = (ci.max(0.0), cr.max(0.0));
        let ((si, ci), (sr, cr)) = match self.params.tilt_side {
            TiltSide::View => ((si, ci), self.tilt_for(k, sr, cr)),
            TiltSide::Light => (self.tilt_for(k, si, ci), (sr, cr)),
        };
        let ln_norm = if extra == 0.0 {
            self.ln_norm[k]
        } else {
            longitudinal::ln_normalisation(v)
        };
        longitudinal::longitudinal(si, ci, sr, cr, v, ln_norm)
    }

    fn geometry_factor(&self, theta_i: f64, _theta_r: f64) -> f64 {
        1.0 / theta_i.cos().max(COS_THETA_I_MIN)
    }

    fn azimuthal_argument(&self, _theta_i: f64, theta_r: f64) -> f64 {
        theta_r.abs().min(FRAC_PI_2)
    }

    fn azimuthal_rgb(&self, zeta: f64, phi: f64, sigma_a: [f64; 3]) -> [[f64; 3]; MAX_LOBES] {
        let n = self.far_field_azimuthal(zeta, phi, sigma_a);
        let mut out = [[0.0; 3]; MAX_LOBES];
        out[..LOBES].copy_from_slice(&n);
        out
    }
}
