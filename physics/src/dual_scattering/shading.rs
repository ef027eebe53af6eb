//! Shading with dual scattering: the direct and scattered terms of the radiance for n fibres
//! crossed toward the light.
use super::{f_back, forward, DualScatteringTable, Forward, TableResolution};
use super::{DENSITY_BACK, DENSITY_FORWARD, SURFACE_PAIR_SHARE};
use crate::angles::FiberAngles;
use crate::fiber::Fiber;
use crate::fiber_model::FiberModel;
use glam::DVec3;
use std::f64::consts::FRAC_PI_2;

/// The five parts of the dual-scattering radiance for one channel (module doc, "Shading"),
/// each already weighted, so that [`ShadingTerms::total`] is their sum. Units: outgoing
/// radiance per unit light irradiance (1/sr, cos(theta_i) included).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShadingTerms {
    /// D f_s cos(theta_i): single scattering of the light that crosses no fibre.
    pub direct_single: f64,
    /// D d_b f_back cos(theta_i): local backscatter of that light.
    pub direct_back: f64,
    /// (T_f - D) d_f f_s^scatter cos(theta_i): single scattering of the light that came
    /// through fibres.
    pub scattered_forward: f64,
    /// (T_f - D) d_f d_b f_back^scatter cos(theta_i): local backscatter of that light.
    pub scattered_back: f64,
    /// [D + (T_f - D) d_f] d_b s_p f_pair cos(theta_i): the surface pair, light reflected at
    /// the surface of a fibre and then at x's (module doc, "Shading"; s_p =
    /// [`SURFACE_PAIR_SHARE`]). The light's term only: an environment's shading leaves it out
    /// ([`ShadingTerms::total_with_back_share`]), its backscatter share being calibrated
    /// without it.
    pub surface_pair: f64,
    /// D, the share of the light that crosses no fibre.
    pub direct_fraction: f64,
    /// T_f, the expected forward transmittance toward the light.
    pub transmittance: f64,
    /// sigma_f^2 (rad^2, in theta_h) of the light that came through fibres.
    pub sigma_f_sq: f64,
}

impl ShadingTerms {
    /// The outgoing radiance per unit light irradiance: the sum of the five parts.
    pub fn total(&self) -> f64 {
        self.direct_single
            + self.direct_back
            + self.scattered_forward
            + self.scattered_back
            + self.surface_pair
    }

    /// [`ShadingTerms::total`] with the two local-backscatter parts scaled by `back_share` and
    /// without the surface pair: one direction of an environment, whose backscatter is weighed by
    /// [`super::ENVIRONMENT_BACK_SHARE`] (times the probability of hair beyond the point).
    pub fn total_with_back_share(&self, back_share: f64) -> f64 {
        self.direct_single
            + self.scattered_forward
            + back_share * (self.direct_back + self.scattered_back)
    }
}

/// Marschner single scattering plus Zinke's dual-scattering multiple scattering for one fibre
/// parameter set. `table` must have been built from `model` (its fields are public for the
/// planner and the fitter to switch d_f, d_b; changing `model.params` afterwards leaves the
/// table stale).
#[derive(Clone, Debug)]
pub struct DualScattering {
    pub model: Fiber,
    pub table: DualScatteringTable,
    /// d_f (paper: 0.7).
    pub d_f: f64,
    /// d_b ([`DENSITY_BACK`]; the paper: 0.7).
    pub d_b: f64,
    /// The lobes [R, TT, TRT] of the direct single scattering (default all true; TRT's slot
    /// includes the residual lobe p >= 3). A lobe set to false is left out of D f_s cos(theta_i),
    /// the single scattering of the light that crosses no fibre, and is not computed
    /// ([`Marschner::lobes_rgb_masked`]): the render planner's direct TT / TRT skips. It changes
    /// nothing else, on purpose: the table's averages (a_f, a_b, their shifts and widths), the
    /// global term's f_s^scatter (N^G windows) and the local backscatter describe multiple
    /// scattering through fibres that scatter with every lobe (a skip of the first bounce toward
    /// the camera does not change the physics of the light that reaches x through other fibres),
    /// and the ambient environment is shaded from those averages. Honoured by `shade`,
    /// `shade_rgb` and `terms`, i.e. in `dual` mode; `single` mode (the integrator evaluates the
    /// Marschner model directly: it shows single scattering unsimplified) and `path` mode ignore
    /// it, and the planner skips lobes only in `dual` mode.
    pub direct_lobes: [bool; 3],
    /// The scale of the R lobe in the direct single scattering (default 1: the model's own R
    /// lobe). The fitter's re-render sets it to the fitted R-lobe scale (`specular` of
    /// FIT.json), which its pixel model applies to the directly lit points' R lobe alone; the
    /// multiple scattering and the environment keep the model's R.
    pub direct_r_scale: f64,
}

impl DualScattering {
    /// The model with the default table ([`TableResolution::default`]) and the default d_f, d_b ([`DENSITY_FORWARD`], [`DENSITY_BACK`]).
    pub fn new(model: impl Into<Fiber>) -> DualScattering {
        Self::with_resolution(model, TableResolution::default())
    }

    /// The model with a table of resolution `res`.
    pub fn with_resolution(model: impl Into<Fiber>, res: TableResolution) -> DualScattering {
        let model = model.into();
        let table = DualScatteringTable::build(&model, res);
        DualScattering {
            model,
            table,
            d_f: DENSITY_FORWARD,
            d_b: DENSITY_BACK,
            direct_lobes: [true; 3],
            direct_r_scale: 1.0,
        }
    }

    /// Outgoing radiance per unit light irradiance E (perpendicular to the light) for one
    /// channel of absorption `sigma_a` (per unit radius), i.e. the factor of E in L, with
    /// `n_fibres` (real, >= 0) fibres crossed between x and the light. 1/sr.
    pub fn shade(&self, a: &FiberAngles, sigma_a: f64, n_fibres: f64) -> f64 {
        let pair = self.pair_lobe_at(a);
        self.terms_with(a, sigma_a, n_fibres, None, pair, false)
            .total()
    }

    /// [`DualScattering::shade`] for three channels, from directions (light `wi`, view `wo`,
    /// both away from the fibre, and the `tangent` root -> tip; any lengths).
    pub fn shade_rgb(
        &self,
        wi: DVec3,
        wo: DVec3,
        tangent: DVec3,
        sigma_a: [f64; 3],
        n_fibres: f64,
    ) -> [f64; 3] {
        let a = FiberAngles::from_directions(wi, wo, tangent);
        let direct = self.direct_single_rgb(&a, sigma_a, n_fibres);
        let pair = self.pair_lobe_at(&a);
        [0, 1, 2].map(|c| {
            self.terms_with(&a, sigma_a[c], n_fibres, direct.map(|d| d[c]), pair, false)
                .total()
        })
    }

    /// The far-field single scattering S of the direct lobes per channel (1/sr), where the
    /// light has a direct share (n < 1, or NaN); None from one fibre on. The three channels
    /// share the model's root solving.
    fn direct_single_rgb(
        &self,
        a: &FiberAngles,
        sigma_a: [f64; 3],
        n_fibres: f64,
    ) -> Option<[f64; 3]> {
        (n_fibres.is_nan() || n_fibres < 1.0).then(|| {
            let d = self.model.lobes_rgb_masked(a, sigma_a, self.direct_lobes);
            [0, 1, 2].map(|c| self.direct_r_scale * d[0][c] + d[1][c] + d[2][c])
        })
    }

    /// [`DualScattering::shade_rgb`] with the single scattering of the direct light given:
    /// `single` is S per channel (1/sr, cos(theta_i) not included) of the unoccluded light, as
    /// the caller evaluated it (at the view ray's offset h across the fibre, for a model that
    /// shades per offset). The direct term is then D `single` cos(theta_i), D = max(0, 1 - n)
    /// the direct fraction; every other term is as in `shade_rgb`. With `single` the
    /// far-field S of the direct lobes this equals `shade_rgb` bit for bit.
    pub fn shade_rgb_with_single(
        &self,
        wi: DVec3,
        wo: DVec3,
        tangent: DVec3,
        sigma_a: [f64; 3],
        n_fibres: f64,
        single: [f64; 3],
    ) -> [f64; 3] {
        let a = FiberAngles::from_directions(wi, wo, tangent);
        let pair = self.pair_lobe_at(&a);
        [0, 1, 2].map(|c| {
            self.terms_with(&a, sigma_a[c], n_fibres, Some(single[c]), pair, false)
                .total()
        })
    }

    /// [`DualScattering::shade_rgb_with_single`] (or [`DualScattering::shade_rgb`] where
    /// `single` is None) for one direction of an environment: the local backscatter scaled by
    /// `back_share` ([`ShadingTerms::total_with_back_share`]); at 1 the value is the light's.
    #[allow(clippy::too_many_arguments)]
    pub fn shade_rgb_environment(
        &self,
        wi: DVec3,
        wo: DVec3,
        tangent: DVec3,
        sigma_a: [f64; 3],
        n_fibres: f64,
        single: Option<[f64; 3]>,
        back_share: f64,
    ) -> [f64; 3] {
        let a = FiberAngles::from_directions(wi, wo, tangent);
        let single = single.or_else(|| self.direct_single_rgb(&a, sigma_a, n_fibres));
        [0, 1, 2].map(|c| {
            // No surface pair: the environment's shading leaves it out.
            self.terms_with(&a, sigma_a[c], n_fibres, single.map(|s| s[c]), None, false)
                .total_with_back_share(back_share)
        })
    }

    /// The five parts of [`DualScattering::shade`] (and D, T_f, sigma_f^2) for the tests, the
    /// planner and the fitter; `total()` equals `shade`.
    pub fn terms(&self, a: &FiberAngles, sigma_a: f64, n_fibres: f64) -> ShadingTerms {
        self.terms_with(a, sigma_a, n_fibres, None, self.pair_lobe_at(a), true)
    }

    /// How many fibres toward the light need counting at light inclination `theta_i` (rad)
    /// for absorption `sigma_a` (per channel) so that shading with min(n, cap) fibres instead
    /// of n is within `bound` (module doc, "Shading"):
    /// * d_f = 0 (global multiple scattering off): 1. With n >= 1 the direct share D is 0 and
    ///   the scattered terms have weight (T_f - D) d_f = 0, so every n >= 1 shades the same:
    ///   only "occluded or not" matters, exactly;
    /// * otherwise the smallest n_max >= 1 with a_f^n_max <= `bound` in every channel (a_f at
    ///   `theta_i`). For n >= n_max the direct share D is 0 and the scattered terms have the
    ///   weight (T_f - D) d_f = d_f a_f^n <= d_f `bound`; the caller shades such points with
    ///   n = infinity (T_f = 0: that light dropped), which darkens by at most `bound` d_f times
    ///   the scattered light's shading (f_s^scatter + d_b f_back^scatter) cos(theta_i) of
    ///   unattenuated light (at sigma_f^2 = n beta_f^2), and never brightens. For a_f = 0 this
    ///   is 1 (exact), for a_f = 1 no cap.
    ///
    /// `bound` <= 0 (or NaN) asks for exact counts: no cap unless d_f = 0. `usize::MAX` means
    /// "count everything".
    pub fn count_cap(&self, theta_i: f64, sigma_a: [f64; 3], bound: f64) -> usize {
        if self.d_f == 0.0 {
            return 1;
        }
        if bound.is_nan() || bound <= 0.0 {
            return usize::MAX;
        }
        if bound >= 1.0 {
            return 1;
        }
        let ti = clamp_theta(theta_i);
        let a = sigma_a
            .iter()
            .map(|&s| self.table.averages(ti, s).a_f)
            .fold(0.0f64, |m, v| {
                if v.is_nan() {
                    m
                } else {
                    m.max(v.clamp(0.0, 1.0))
                }
            });
        if a >= 1.0 {
            return usize::MAX;
        }
        if a <= 0.0 {
            return 1;
        }
        // Smallest integer n >= 1 with n ln a <= ln bound; ceil of the ratio (both logs < 0),
        // nudged up one when rounding leaves a^n just above the bound.
        let n = (bound.ln() / a.ln()).ceil().max(1.0);
        let n = if a.powf(n) > bound { n + 1.0 } else { n };
        if n >= 1e9 {
            usize::MAX
        } else {
            n as usize
        }
    }

    /// T_f, sigma_f^2 and D at light inclination `theta_i` for `n_fibres` crossed.
    pub fn forward_for(&self, theta_i: f64, sigma_a: f64, n_fibres: f64) -> Forward {
        let av = self.table.averages(clamp_theta(theta_i), sigma_a);
        forward(av.a_f, av.beta_f_sq, n_fibres)
    }

    /// f_s^scatter (1/sr): the single-scattering function for the light that came through
    /// fibres, M_p with the extra variance `sigma_f_sq` and N_p replaced by its window average
    /// N^G (module doc).
    pub fn single_scatter_spread(&self, a: &FiberAngles, sigma_a: f64, sigma_f_sq: f64) -> f64 {
        let ti = clamp_theta(a.theta_i);
        let tr = clamp_theta(a.theta_r);
        let zeta = self.model.azimuthal_argument(ti, tr);
        let (j, tj) = self.table.locate_sigma(sigma_a);
        let mut s = 0.0;
        for k in 0..self.model.lobe_count() {
            let m = self.model.longitudinal(k, ti, tr, sigma_f_sq);
            if m > 0.0 {
                s += m * self.table.window_at(k, zeta, a.phi, j, tj);
            }
        }
        s * self.model.geometry_factor(ti, tr)
    }

    /// The shading terms; `single` is S(a, sigma_a) when the caller has it already, `pair`
    /// f_pair ([`DualScattering::surface_pair_lobe`]; None leaves the surface pair at 0). With
    /// `all` false, parts whose weight is zero are skipped (left at 0).
    fn terms_with(
        &self,
        a: &FiberAngles,
        sigma_a: f64,
        n_fibres: f64,
        single: Option<f64>,
        pair: Option<f64>,
        all: bool,
    ) -> ShadingTerms {
        let ti = clamp_theta(a.theta_i);
        let tr = clamp_theta(a.theta_r);
        let angles = FiberAngles {
            theta_i: ti,
            theta_r: tr,
            phi: a.phi,
        };
        let cos_i = ti.cos();
        let av = self.table.averages(ti, sigma_a);
        let fw = forward(av.a_f, av.beta_f_sq, n_fibres);
        let b = av.backscatter(self.d_b);
        let mut t = ShadingTerms {
            direct_single: 0.0,
            direct_back: 0.0,
            scattered_forward: 0.0,
            scattered_back: 0.0,
            surface_pair: 0.0,
            direct_fraction: fw.direct_fraction,
            transmittance: fw.transmittance,
            sigma_f_sq: fw.sigma_f_sq,
        };
        if all || fw.direct_fraction > 0.0 {
            let fs = single.unwrap_or_else(|| {
                let fs = self.model.eval_masked(&angles, sigma_a, self.direct_lobes);
                if self.direct_r_scale == 1.0 || !self.direct_lobes[0] {
                    fs
                } else {
                    let r = self
                        .model
                        .eval_masked(&angles, sigma_a, [true, false, false]);
                    fs + (self.direct_r_scale - 1.0) * r
                }
            });
            t.direct_single = fw.direct_fraction * fs * cos_i;
            t.direct_back = fw.direct_fraction * self.d_b * f_back(&b, ti, tr, 0.0) * cos_i;
        }
        // D <= T_f always (T_f >= 1 - n for n < 1); the max guards rounding.
        let w = (fw.transmittance - fw.direct_fraction).max(0.0) * self.d_f;
        // sigma_f^2 is infinite only for n = infinity, where T_f = 0 (or a_f = 1 exactly).
        if (all || w > 0.0) && fw.sigma_f_sq.is_finite() {
            t.scattered_forward =
                w * self.single_scatter_spread(&angles, sigma_a, fw.sigma_f_sq) * cos_i;
            t.scattered_back = w * self.d_b * f_back(&b, ti, tr, fw.sigma_f_sq) * cos_i;
        }
        if let Some(lobe) = pair {
            let pair_weight = (fw.direct_fraction + w) * self.d_b * SURFACE_PAIR_SHARE;
            t.surface_pair = pair_weight * lobe * cos_i;
        }
        t
    }
}

impl DualScattering {
    /// [`DualScattering::surface_pair_lobe`] at the inclinations of `a`; None where the pair
    /// has no weight (d_b = 0), so that it is not evaluated.
    fn pair_lobe_at(&self, a: &FiberAngles) -> Option<f64> {
        (self.d_b > 0.0).then(|| self.surface_pair_lobe(a.theta_i, a.theta_r))
    }

    /// f_pair (1/sr): [`f_back`] of the sigma_a -> infinity limit, where only the surface
    /// reflection R is left, with the energy a_b a_f of that limit
    /// ([`DualScatteringTable::surface_pair`]), at light inclination `theta_i` and view
    /// inclination `theta_r` (clamped). Independent of sigma_a, of phi and of d_b.
    pub fn surface_pair_lobe(&self, theta_i: f64, theta_r: f64) -> f64 {
        let (ti, tr) = (clamp_theta(theta_i), clamp_theta(theta_r));
        f_back(&self.table.surface_pair(ti), ti, tr, 0.0)
    }
}

/// Inclinations outside [-pi/2, pi/2] are not directions; NaN stays NaN.
#[inline]
fn clamp_theta(t: f64) -> f64 {
    t.clamp(-FRAC_PI_2, FRAC_PI_2)
}
