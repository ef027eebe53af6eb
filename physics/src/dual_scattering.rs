//! Zinke, Yuksel, Weber, Keyser 2008, "Dual scattering approximation for fast multiple
//! scattering in hair" (SIGGRAPH; "the paper" below), on top of the Marschner single-scattering
//! function S of [`crate::marschner`].
//!
//! Multiple scattering in a volume of fibres is split into a *global* part (light that reaches
//! the shading point x through the fibres between x and the light, mostly forward scattered)
//! and a *local* part (light scattered back to x by the fibres around it). Both are built from
//! six per-fibre averages tabulated once per fibre parameter set over (theta, sigma_a).
//!
//! # Conventions
//! All as in the project contract: theta is the angle to the fibre's normal plane,
//! phi = phi_r - phi_i with phi = 0 backscattering and |phi| = pi forward scattering; the
//! "forward half" is |phi| > pi/2, the "backward half" |phi| < pi/2. sigma_a is one colour
//! channel's absorption per unit fibre RADIUS. A BCSDF F gives the radiance `L = E F cos(theta_i)`
//! for a light of irradiance E; its energy (the fraction of the power the fibre intercepts that
//! it scatters) is `int F cos(theta_r) dw_r = int int F cos^2(theta_r) dtheta_r dphi`.
//!
//! # The averages (paper sec. 4.1 and 5)
//! For incident inclination theta and one lobe p of S:
//!
//! ```text
//! a_f,p(theta) = int_{-pi/2}^{pi/2} dtheta_r cos^2(theta_r) int_{|phi| > pi/2} S_p(theta, theta_r, phi) dphi
//! a_b,p(theta) = the same over |phi| < pi/2
//! a_f = sum_p a_f,p          alpha_f = sum_p alpha_p a_f,p / a_f     beta_f^2 = sum_p beta_p^2 a_f,p / a_f
//! ```
//!
//! (and the same for b): the energy S sends into each half, and the energy-weighted mean of
//! the lobes' shifts alpha_p and variances beta_p^2 (in theta_h, the model's units). The paper
//! also averages over the incident azimuth (its 1/pi in front of an integral over a half-circle
//! of phi_i). For a round fibre S depends on phi_r - phi_i only, so that average is the identity
//! and is left out (an eccentric fibre's TRT is already orientation-averaged by the model).
//! Hence `a_f + a_b` is exactly the white-furnace albedo of S at theta (by reciprocity the
//! contract's integral over wi at fixed wo), which `physics/tests/dual_scattering.rs` checks.
//! R never depends on sigma_a, so as sigma_a -> infinity a_f and a_b tend to R's forward and
//! backward shares (not to 0).
//!
//! Safety net: the Marschner model's reciprocal energy scaling (marschner.rs) keeps its albedo
//! <= 1 up to the fibre axis (without it, 1.87 at theta = -90 deg), but the table's own
//! quadrature can still land a hair above 1 there (~1e-3). A table row
//! whose albedo at sigma_a = 0 exceeds 1 is scaled to 1 (all its columns alike): a fibre cannot
//! scatter more than it intercepts, and the geometric series of A_b and T_f need
//! a_f + a_b <= 1. Elsewhere `a_f + a_b` is the furnace albedo itself.
//!
//! # Backscatter (paper sec. 4.2)
//! See [`Averages::backscatter`]: A_b and Delta_b are the paper's; sigma_b differs from the
//! printed formula (a typo, see there); a_f is capped at 1 - a_b (energy), which keeps A_b below
//! 5/8 even at sigma_a = 0.
//!
//! [`f_back`] is the paper's
//!
//! ```text
//! f_back = 2 A_b g(theta_h - Delta_b; sigma_b^2) / (pi cos^2 theta_d)     on all phi,
//! ```
//!
//! with g the model's own longitudinal density (unit area in theta_i, like M_p). Choices:
//! * **sigma_b is a standard deviation, and g takes the variance sigma_b^2 (+ sigma_f^2).**
//!   sigma_b is built from square roots of sums of variances (a spread, in radians), and
//!   independent longitudinal deviations add in variance, which is how sigma_f^2 = n beta_f^2
//!   arises; adding sigma_f^2 to an unsquared sigma_b would add radians to radians^2.
//! * **1/cos^2(theta_d), not 1/cos.** It is the factor S itself carries: with it a
//!   backscatter lobe on the specular cone has the energy `4 A_b` at every inclination (2 A_b
//!   in the backward half: the paper's `(2/cos theta) A_b S_b` with S_b a unit density over the
//!   backward hemisphere), while with 1/cos it would fall as cos(theta) toward grazing. Tested
//!   (`f_back_energy_is_four_a_b_on_the_specular_cone`). The paper's own lobes sit off the cone
//!   (Delta_b up to ~33 deg, sigma_b 10 - 20 deg) and, like Marschner's shifted lobes, lose or
//!   gain there: 0.52 to 1.12 times 4 A_b at sigma_a = 0 for theta in [-60, 60] deg.
//! * f_back does not depend on phi (the paper's form): no seam at |phi| = pi/2.
//!
//! Known limitation (the paper's, measured in the tests): the backscatter lobe is a single
//! Gaussian whose mean Delta_b ~ 2 alpha_f/(1 - a_f^2) is 20 - 33 deg for a nearly lossless
//! fibre and falls fast as absorption starts. On the far side of the lobe f_back then rises
//! faster than A_b falls, so for near-white fibres (rho_e < 0.1) the radiance toward some views
//! rises with melanin (up to ~45% at grazing views, 0.016 1/sr absolute), although every
//! physical path only loses light. The energy falls monotonically, and so does the radiance for
//! rho_e >= 0.1 (to 1e-5). A backscatter written as the mixture of its path families (weights
//! a_b a_f^(2i), fixed shifts and widths per family) would be monotone by construction.
//!
//! # Global multiple scattering (paper sec. 4.1)
//! For n fibres crossed toward the light, T_f = a_f^n and sigma_f^2 = n beta_f^2
//! ([`forward`]). The light reaching x through them has the incident irradiance times T_f,
//! spread longitudinally by the variance sigma_f^2 (added to every lobe's beta_p^2 and to
//! sigma_b^2) and in azimuth uniformly over the half-circle of directions within pi/2 of the
//! light's azimuth (the paper's s_f = 1/pi on the forward half). Integrating S against that
//! spread gives the paper's N^G, and here lies the third choice:
//! * **N^G is the average of N_p over the window phi +- pi/2, with 1/pi**
//!   ([`DualScatteringTable::azimuthal_average`]): the exact consequence of the uniform
//!   azimuthal spread. The paper prints the constant (2/pi) int_{pi/2}^{pi} N dphi, which is our
//!   window at phi = pi (tested), and a factor pi on f_back^scatter. With the window and no extra
//!   pi, the scattered terms at sigma_f^2 = 0 and T_f = 1 carry exactly the energy of the direct
//!   ones (tested: `scattered_terms_conserve_the_direct_energy`); the constant N^G gives the
//!   forward energy twice and no backward energy, and the pi multiplies the backscatter by 3.14.
//!
//! The density factor d_f = 0.7 is the paper's; d_b = 1.5 is calibrated ([`DENSITY_BACK`]). docs/reference.md notes that the paper writes d_f both inside T_f and
//! in front of the scattered terms; it is applied once here (as in the paper's pseudo-code,
//! where T_f is the bare product of a_f's and d_f multiplies the scattered term).
//!
//! # Shading
//! [`DualScattering::terms`] returns, for a real n >= 0 read as a mixture of floor(n) and
//! ceil(n) crossings with mean n (so a mean count from a density grid is continuous in n):
//!
//! ```text
//! D   = max(0, 1 - n)                        the share of the light that crosses no fibre
//! T_f = a_f^k (1 - t + t a_f), k = floor(n), t = n - k   (= a_f^n at integer n; T_f(0) = 1)
//! L/E = [ D (f_s + d_b f_back)  +  (T_f - D) d_f (f_s^scatter + d_b f_back^scatter) ] cos(theta_i)
//! ```
//!
//! the paper's pseudo-code with its directFraction = D. The cos(theta_i) belongs to both parts:
//! the scattered light arrives around the light's direction, and a fibre intercepts light from
//! inclination theta in proportion to cos(theta). All averages are looked up at the light's
//! inclination theta_i.
//!
//! # The table and its speed
//! Every average is a function of (theta, sigma_a) only, and one table serves all channels and
//! every melanin value. The build uses the factorisation S_p = M_p(theta_i, theta_r)
//! N_p(theta_d, phi) / cos^2(theta_d): the azimuthal integrals of N_p over each half (and the
//! window averages N^G) depend on (|theta_d|, sigma_a) only and are computed once on a theta_d
//! grid, three sigma_a columns per call of [`Marschner::azimuthal_rgb`] (the root solving is
//! shared, only T^p depends on sigma_a); each row theta is then a 1-D quadrature over theta_r of
//! M_p/cos^2 theta_d times those integrals (linear in theta_d), swept over all columns at once.
//! Columns are uniform in s = ln(1 + sigma_a) over [0, ln(1 + sigma_max)]: exp(-sigma_a l)
//! varies on the scale of sigma_a itself. Beyond sigma_max (default 1e3) the last column is
//! used: one crossing has length l >= 2 sqrt(1 - 1/eta^2) radii (1.53 for eta = 1.55), so
//! T <= exp(-1530) there, zero in f64: the last column is the sigma_a -> infinity limit (only
//! R left). Interpolation: monotone cubic Hermite (Fritsch-Carlson) in s, linear in theta (and
//! in |theta_d|, |phi| for N^G); the monotone cubic keeps a_f and a_b monotone in sigma_a
//! between the nodes, which linearity in theta preserves.
//!
//! Default resolution ([`TableResolution::default`]): 181 rows (1 deg) x 64 columns, azimuthal
//! integrals on 64 |theta_d| nodes x 120 trapezoid intervals of phi in [0, pi], N^G on 31 phi
//! nodes, 360 intervals of theta_r. Build: 43 - 99 ms on two cores (release, depending on the
//! load other jobs put on them), 81 ms on one (`cargo run --release -p melanin-physics --example
//! dual_scattering_table`, best of 7). Accuracy against direct quadrature at off-grid points
//! (same example), largest error for |theta| <= 80 deg: a_f 2.4e-4, a_b 5.3e-4, shifts and
//! widths 0.005 deg, A_b 2.2e-4, Delta_b 0.02 deg, sigma_b 0.007 deg; within 10 deg of the axis,
//! where the model's albedo rises steeply and the rows are capped, up to 3e-3 (a_f) and 4e-3
//! (a_b); N^G 1.2e-4 /rad. A table for beta_R = 2.5 deg is as converged
//! (`narrow_lobes_are_resolved`).
use crate::angles::{FiberAngles, Lobe};
use crate::fiber::Fiber;
use crate::fiber_model::{FiberModel, MAX_LOBES};
use glam::DVec3;
use rayon::prelude::*;
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// d_f, the forward-scattering density factor of the paper (sec. 4.1; 0.7 matched its path
/// traced references).
pub const DENSITY_FORWARD: f64 = 0.7;
/// d_b, the backward-scattering density factor (the paper's sec. 4.2, where it is 0.7).
///
/// Calibrated against the path tracer on thick light swatches: the paper's A_b counts light
/// that goes back and forth along one line (forward scattering keeps the direction), which is
/// a one-dimensional two-stream reflectance; in a volume of fibres the wide TT and residual
/// lobes spread the forward light sideways and more of it comes back. With 0.7 dual scattering
/// renders light blonde 30 % darker than path tracing (and Cycles); 1.5 brings it within a few
/// per cent, while dark hair, where A_b is negligible, hardly changes (docs/reference.md, "Dual
/// against path").
pub const DENSITY_BACK: f64 = 1.5;

/// Floor of cos^2(theta_d) in 1/cos^2(theta_d): the model's own floor (marschner.rs,
/// `COS2_THETA_D_MIN`), so that the table reproduces S exactly. It guards only
/// theta_i = -theta_r = -+pi/2 (both directions along the fibre).
const COS2_THETA_D_MIN: f64 = 1e-6;

/// Smallest variance (rad^2) of a longitudinal Gaussian: guards a zero width (0/0).
const VARIANCE_MIN: f64 = 1e-12;

/// Floor of 1 - a_f^2 in the geometric series of A_b and Delta_b. With a_f capped at 1 - a_b,
/// 1 - a_f^2 >= a_b (1 + a_f), so this only acts when a_b = 0 and a_f = 1 (a lossless fibre that
/// scatters nothing backward), where A_b = 0 anyway and Delta_b is clamped.
const ONE_MINUS_AF2_MIN: f64 = 1e-12;

/// Averages below this are treated as no energy when forming the energy-weighted shifts and
/// variances (which then fall back to the R lobe's, see [`Averages::from_lobes`]).
const ENERGY_MIN: f64 = 1e-300;

/// Unit-area Gaussian of variance `v` (rad^2) at `x`.
#[inline]
fn gaussian(v: f64, x: f64) -> f64 {
    let v = v.max(VARIANCE_MIN);
    (-0.5 * x * x / v).exp() / (TAU * v).sqrt()
}

/// The model's longitudinal density (see [`Marschner::longitudinal`]): g(theta_h - mean;
/// variance) / 2, a unit-area density in theta_i (and in theta_r). 1/rad.
#[inline]
pub fn longitudinal_density(theta_i: f64, theta_r: f64, mean: f64, variance: f64) -> f64 {
    0.5 * gaussian(variance, 0.5 * (theta_i + theta_r) - mean)
}

#[inline]
fn inv_cos2_theta_d(theta_i: f64, theta_r: f64) -> f64 {
    let c = (0.5 * (theta_r - theta_i)).cos();
    1.0 / (c * c).max(COS2_THETA_D_MIN)
}

/// The six per-fibre averages of the paper (sec. 4.1, 4.2, 5) for one incident inclination and
/// one sigma_a. Shifts in radians and variances in rad^2, both in theta_h like the model's
/// alpha_p and beta_p.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Averages {
    /// Forward-scattering attenuation: the energy S scatters into |phi| > pi/2.
    pub a_f: f64,
    /// Backward-scattering attenuation: the energy S scatters into |phi| < pi/2.
    pub a_b: f64,
    /// Energy-weighted mean shift of the forward-scattered light.
    pub alpha_f: f64,
    /// Energy-weighted mean shift of the backward-scattered light.
    pub alpha_b: f64,
    /// Energy-weighted mean variance of the forward-scattered light.
    pub beta_f_sq: f64,
    /// Energy-weighted mean variance of the backward-scattered light.
    pub beta_b_sq: f64,
}

/// The local backscatter of the paper (sec. 4.2) for one inclination and sigma_a.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Backscatter {
    /// A_b, the average backscattering attenuation: the fraction of the incident light that
    /// the neighbourhood returns after one or three backward scatterings.
    pub a_b: f64,
    /// Delta_b, the mean longitudinal shift of that light (radians, in theta_h).
    pub delta_b: f64,
    /// sigma_b, its longitudinal standard deviation (radians, in theta_h).
    pub sigma_b: f64,
}

impl Averages {
    /// The averages from per-lobe energies in each half (`forward[p]`, `backward[p]`, index
    /// [`Lobe::index`]) and the lobes' shifts `alpha[p]` and widths `beta[p]` (standard
    /// deviations). Where a half carries no energy its shift and variance are the R lobe's (they
    /// are then multiplied by zero energy everywhere they are used).
    pub fn from_lobes<const N: usize>(
        forward: [f64; N],
        backward: [f64; N],
        alpha: [f64; N],
        beta: [f64; N],
    ) -> Averages {
        let weighted = |e: [f64; N]| {
            let total: f64 = e.iter().sum();
            if total > ENERGY_MIN {
                let mut sa = 0.0;
                let mut sb = 0.0;
                for p in 0..N {
                    sa += alpha[p] * e[p];
                    sb += beta[p] * beta[p] * e[p];
                }
                (total, sa / total, sb / total)
            } else {
                (total.max(0.0), alpha[0], beta[0] * beta[0])
            }
        };
        let (a_f, alpha_f, beta_f_sq) = weighted(forward);
        let (a_b, alpha_b, beta_b_sq) = weighted(backward);
        Averages {
            a_f,
            a_b,
            alpha_f,
            alpha_b,
            beta_f_sq,
            beta_b_sq,
        }
    }

    /// A_b, Delta_b and sigma_b of the paper (sec. 4.2) for backward density factor `d_b`:
    ///
    /// ```text
    /// A_b     = a_b a_f^2 / (1 - a_f^2) + a_b^3 a_f^2 / (1 - a_f^2)^3
    /// Delta_b = alpha_b (1 - 2 a_b^2 / (1 - a_f^2)^2) + alpha_f (2 (1 - a_f^2)^2 + 4 a_f^2 a_b^2) / (1 - a_f^2)^3
    /// sigma_b = (1 + d_b a_f^2) (a_b sqrt(2 beta_f^2 + beta_b^2) + a_b^3 sqrt(2 beta_f^2 + 3 beta_b^2)) / (a_b + a_b^3)
    /// ```
    ///
    /// The two terms are the paths with one and with three backward scatterings (the geometric
    /// series over the forward crossings before and after). sigma_b is the energy-weighted mean
    /// (weights a_b and a_b^3, the two families' shares) of the two families' spreads, widened by
    /// the paper's factor 1 + d_b a_f^2. The paper prints the denominator as
    /// a_b + a_b^3 (2 beta_f + 3 beta_b), which adds radians to a pure number (sigma_b would
    /// change with the unit of angle) and can put sigma_b above both families' spreads; we take
    /// it for a typo. It is evaluated as (s1 + a_b^2 s3)/(1 + a_b^2), with no 0/0 at a_b = 0.
    ///
    /// Guards (limits): a_f is capped at 1 - a_b (a fibre cannot scatter more than it
    /// receives; the model's quadrature or a furnace slightly above 1 would otherwise let the
    /// series diverge as a_f -> 1). With it, A_b <= a_f^2/(1 + a_f) + a_f^2/(1 + a_f)^3 <= 5/8:
    /// the non-absorbing limit stays finite. Delta_b grows as 2 alpha_f/(1 - a_f^2) when the
    /// mean number of forward crossings 1/(1 - a_f^2) diverges; it is clamped to +-pi/2, the
    /// range of theta_h.
    pub fn backscatter(&self, d_b: f64) -> Backscatter {
        let (big_a, a_b, x, y) = self.backscatter_parts();
        let ab2 = a_b * a_b;
        let delta = self.alpha_b * (1.0 - 2.0 * ab2 / (y * y))
            + self.alpha_f * (2.0 * y * y + 4.0 * x * ab2) / (y * y * y);
        let bf2 = self.beta_f_sq.max(0.0);
        let bb2 = self.beta_b_sq.max(0.0);
        let s1 = (2.0 * bf2 + bb2).sqrt();
        let s3 = (2.0 * bf2 + 3.0 * bb2).sqrt();
        let sigma = (1.0 + d_b * x) * (s1 + ab2 * s3) / (1.0 + ab2);
        Backscatter {
            a_b: big_a,
            delta_b: delta.clamp(-FRAC_PI_2, FRAC_PI_2),
            sigma_b: sigma,
        }
    }

    /// A_b of [`Averages::backscatter`] alone (it does not depend on d_b): the ambient needs
    /// only the energy for two of its channels. The same operations, so the same bits.
    pub fn backscatter_energy(&self) -> f64 {
        self.backscatter_parts().0
    }

    /// (A_b, the clamped a_b, a_f^2 and 1 - a_f^2 with its guard) shared by the two above.
    #[inline]
    fn backscatter_parts(&self) -> (f64, f64, f64, f64) {
        let a_b = self.a_b.clamp(0.0, 1.0);
        let a_f = self.a_f.clamp(0.0, 1.0 - a_b);
        let x = a_f * a_f;
        let y = (1.0 - x).max(ONE_MINUS_AF2_MIN);
        let ab2 = a_b * a_b;
        (a_b * x / y + ab2 * a_b * x / (y * y * y), a_b, x, y)
    }
}

/// The paper's f_back (1/sr) for light inclination `theta_i`, view inclination `theta_r` and
/// extra longitudinal variance `extra_variance` (rad^2; sigma_f^2 for the scattered light, 0
/// for direct light):
///
/// ```text
/// f_back = 2 A_b g(theta_h - Delta_b; sigma_b^2 + extra) / (pi cos^2 theta_d)
/// ```
///
/// with g = [`longitudinal_density`]. Independent of phi. On the specular cone (Delta_b = 0, a
/// narrow lobe) its energy is 4 A_b at every inclination (module doc).
pub fn f_back(b: &Backscatter, theta_i: f64, theta_r: f64, extra_variance: f64) -> f64 {
    let v = b.sigma_b * b.sigma_b + extra_variance.max(0.0);
    2.0 * b.a_b
        * longitudinal_density(theta_i, theta_r, b.delta_b, v)
        * inv_cos2_theta_d(theta_i, theta_r)
        / PI
}

/// How the light reaches x through n fibres (module doc, "Shading").
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Forward {
    /// D = max(0, 1 - n): the share of the light that crosses no fibre.
    pub direct_fraction: f64,
    /// T_f: the expected forward transmittance, a_f^n at integer n, linear between.
    pub transmittance: f64,
    /// sigma_f^2 = max(n, 1) beta_f^2 (rad^2, in theta_h) of the share that crosses fibres
    /// (for n < 1 that share crossed exactly one); 0 for n = 0.
    pub sigma_f_sq: f64,
}

/// T_f, sigma_f^2 and the direct share for `n` fibres crossed (real, >= 0; negative or NaN is
/// taken as 0, +infinity as "never reaches": T_f = 0 unless a_f = 1), forward attenuation `a_f`
/// (clamped to [0, 1]) and forward variance `beta_f_sq`.
pub fn forward(a_f: f64, beta_f_sq: f64, n: f64) -> Forward {
    let a_f = if a_f.is_nan() {
        0.0
    } else {
        a_f.clamp(0.0, 1.0)
    };
    let n = if n.is_nan() { 0.0 } else { n.max(0.0) };
    let beta_f_sq = beta_f_sq.max(0.0);
    if n == 0.0 {
        return Forward {
            direct_fraction: 1.0,
            transmittance: 1.0,
            sigma_f_sq: 0.0,
        };
    }
    if n.is_infinite() {
        let t = if a_f >= 1.0 { 1.0 } else { 0.0 };
        return Forward {
            direct_fraction: 0.0,
            transmittance: t,
            sigma_f_sq: f64::INFINITY,
        };
    }
    let k = n.floor();
    let t = n - k;
    let transmittance = a_f.powf(k) * (1.0 - t + t * a_f);
    Forward {
        direct_fraction: (1.0 - n).max(0.0),
        transmittance,
        sigma_f_sq: n.max(1.0) * beta_f_sq,
    }
}

/// Resolution of a [`DualScatteringTable`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TableResolution {
    /// Rows over theta in [-pi/2, pi/2] (both ends included). >= 3.
    pub n_theta: usize,
    /// Columns over s = ln(1 + sigma_a) in [0, ln(1 + sigma_max)] (both ends included). >= 3.
    pub n_sigma: usize,
    /// Largest tabulated sigma_a (per unit radius); larger values use the last column. > 0.
    pub sigma_max: f64,
    /// Nodes over |theta_d| in [0, pi/2] of the azimuthal integrals. >= 3.
    pub n_theta_d: usize,
    /// Trapezoid intervals over phi in [0, pi] of the azimuthal integrals; rounded up to a
    /// multiple of 2 n_window (the window edges and pi/2 must be nodes).
    pub n_phi: usize,
    /// Intervals over phi in [0, pi] of the tabulated window averages N^G. >= 2.
    pub n_window: usize,
    /// Trapezoid intervals over theta_r in [-pi/2, pi/2] of the longitudinal integral. >= 16.
    pub n_theta_r: usize,
}

impl Default for TableResolution {
    /// The default table (its build time and accuracy are in the module doc).
    fn default() -> Self {
        TableResolution {
            n_theta: 181,
            n_sigma: 64,
            sigma_max: 1e3,
            n_theta_d: 64,
            n_phi: 120,
            n_window: 30,
            n_theta_r: 360,
        }
    }
}

impl TableResolution {
    /// Checks every field; the error names the field, its value and the valid range.
    pub fn validate(&self) -> Result<(), String> {
        let min = |name: &str, v: usize, m: usize| {
            if v < m {
                Err(format!(
                    "table resolution `{name}` = {v} is too small: must be >= {m}"
                ))
            } else if v > 1 << 16 {
                Err(format!(
                    "table resolution `{name}` = {v} is too large: must be <= 65536"
                ))
            } else {
                Ok(())
            }
        };
        min("n_theta", self.n_theta, 3)?;
        min("n_sigma", self.n_sigma, 3)?;
        min("n_theta_d", self.n_theta_d, 3)?;
        min("n_phi", self.n_phi, 4)?;
        min("n_window", self.n_window, 2)?;
        min("n_theta_r", self.n_theta_r, 16)?;
        if !(self.sigma_max.is_finite() && self.sigma_max > 0.0) {
            return Err(format!(
                "table resolution `sigma_max` = {} must be a finite number > 0",
                self.sigma_max
            ));
        }
        Ok(())
    }

    /// The resolution [`DualScatteringTable::build`] uses: every field brought into its valid
    /// range (see [`TableResolution::validate`]) and n_phi rounded up to a multiple of
    /// 2 n_window.
    pub fn sanitized(&self) -> TableResolution {
        let c = |v: usize, m: usize| v.clamp(m, 1 << 16);
        let n_window = c(self.n_window, 2);
        let step = 2 * n_window;
        let n_phi = c(self.n_phi, 4).div_ceil(step) * step;
        TableResolution {
            n_theta: c(self.n_theta, 3),
            n_sigma: c(self.n_sigma, 3),
            sigma_max: if self.sigma_max.is_finite() && self.sigma_max > 0.0 {
                self.sigma_max
            } else {
                1e3
            },
            n_theta_d: c(self.n_theta_d, 3),
            n_phi,
            n_window,
            n_theta_r: c(self.n_theta_r, 16),
        }
    }
}

/// Quadrature of [`averages_by_quadrature`] (trapezoid rules).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quadrature {
    /// Intervals over theta_r in [-pi/2, pi/2].
    pub n_theta_r: usize,
    /// Intervals over phi in [0, pi] (must be even; rounded up).
    pub n_phi: usize,
}

impl Default for Quadrature {
    fn default() -> Self {
        Quadrature {
            n_theta_r: 1440,
            n_phi: 360,
        }
    }
}

/// The energies of one lobe's N_p in the forward and backward halves of the circle.
struct HalfIntegrals {
    forward: f64,
    backward: f64,
}

/// Integrates samples `n[m]`, m = 0..=n_phi, of an even function of phi over the two halves of
/// [-pi, pi]; writes the window averages (1/pi) int_{phi_j - pi/2}^{phi_j + pi/2} N dphi at
/// phi_j = pi j / n_window, j = 0..=n_window, into `window` if it is not empty.
fn integrate_even(n: &[f64], window: &mut [f64]) -> HalfIntegrals {
    let n_phi = n.len() - 1;
    let h = PI / n_phi as f64;
    let half = n_phi / 2;
    // Cumulative trapezoid C[m] = int_0^{phi_m} N.
    let mut c = vec![0.0; n_phi + 1];
    for m in 1..=n_phi {
        c[m] = c[m - 1] + 0.5 * h * (n[m - 1] + n[m]);
    }
    let total = c[n_phi];
    let backward = 2.0 * c[half];
    let forward = 2.0 * (total - c[half]);
    if !window.is_empty() {
        let n_window = window.len() - 1;
        let stride = n_phi / n_window;
        // C extended to [-pi, 2 pi] by evenness and 2 pi periodicity of N.
        let cext = |m: isize| -> f64 {
            let np = n_phi as isize;
            if m < 0 {
                -c[(-m) as usize]
            } else if m > np {
                2.0 * total - c[(2 * np - m) as usize]
            } else {
                c[m as usize]
            }
        };
        for (j, w) in window.iter_mut().enumerate() {
            let mid = (j * stride) as isize;
            let lo = mid - half as isize;
            let hi = mid + half as isize;
            *w = (cext(hi) - cext(lo)) / PI;
        }
    }
    HalfIntegrals { forward, backward }
}

/// Averages at (`theta`, `sigma_a`) by direct quadrature of S_p cos^2(theta_r) over theta_r and
/// the two halves of phi, with the model evaluated at the exact theta_d and sigma_a (no table,
/// no interpolation): the reference the table is checked against. Cost: about
/// n_theta_r x n_phi / 3 azimuthal evaluations (tens of milliseconds at the default).
pub fn averages_by_quadrature<M: FiberModel + ?Sized>(
    model: &M,
    theta: f64,
    sigma_a: f64,
    q: Quadrature,
) -> Averages {
    let theta = theta.clamp(-FRAC_PI_2, FRAC_PI_2);
    let n_r = q.n_theta_r.max(16);
    let n_phi = (q.n_phi.max(4)).div_ceil(2) * 2;
    let h_r = PI / n_r as f64;
    let nk = model.lobe_count();
    let mut fwd = [0.0; MAX_LOBES];
    let mut back = [0.0; MAX_LOBES];
    let mut samples = vec![[0.0; MAX_LOBES]; n_phi + 1];
    let mut lane = vec![0.0; n_phi + 1];
    for ir in 0..=n_r {
        let tr = -FRAC_PI_2 + h_r * ir as f64;
        let trap = if ir == 0 || ir == n_r { 0.5 } else { 1.0 };
        let base = trap * h_r * tr.cos().powi(2) * model.geometry_factor(theta, tr);
        let m: [f64; MAX_LOBES] = std::array::from_fn(|k| {
            if k < nk {
                model.longitudinal(k, theta, tr, 0.0) * base
            } else {
                0.0
            }
        });
        if m.iter().all(|&v| v < 1e-14) {
            continue;
        }
        let zeta = model.azimuthal_argument(theta, tr);
        for (k, s) in samples.iter_mut().enumerate() {
            let phi = PI * k as f64 / n_phi as f64;
            let nn = model.azimuthal_rgb(zeta, phi, [sigma_a; 3]);
            *s = nn.map(|lobe| lobe[0]);
        }
        for p in 0..nk {
            for (l, s) in lane.iter_mut().zip(&samples) {
                *l = s[p];
            }
            let hi = integrate_even(&lane, &mut []);
            fwd[p] += m[p] * hi.forward;
            back[p] += m[p] * hi.backward;
        }
    }
    let (alpha, beta) = shifts_and_widths(model);
    Averages::from_lobes(fwd, back, alpha, beta)
}

/// The lobes' shifts alpha_k and widths beta_k ([`FiberModel::lobe_shift`], `lobe_width`),
/// 0 beyond the model's lobe count (where every energy is 0 too).
fn shifts_and_widths<M: FiberModel + ?Sized>(model: &M) -> ([f64; MAX_LOBES], [f64; MAX_LOBES]) {
    let nk = model.lobe_count();
    let at = |f: &dyn Fn(usize) -> f64| std::array::from_fn(|k| if k < nk { f(k) } else { 0.0 });
    (at(&|k| model.lobe_shift(k)), at(&|k| model.lobe_width(k)))
}

/// Number of tabulated quantities per node: a_f, a_b, alpha_f, alpha_b, beta_f^2, beta_b^2.
const NQ: usize = 6;

/// The averages of one fibre parameter set tabulated over (theta, sigma_a), and the window
/// averages N^G of each lobe over (|theta_d|, |phi|, sigma_a). Built by
/// [`DualScatteringTable::build`]; see the module doc.
#[derive(Clone, Debug)]
pub struct DualScatteringTable {
    res: TableResolution,
    /// ln(1 + sigma_max).
    s_max: f64,
    /// [row * n_sigma + col] -> the six quantities.
    values: Vec<[f64; NQ]>,
    /// d/ds of `values` (Fritsch-Butland slopes along each row).
    slopes: Vec<[f64; NQ]>,
    /// [(k * (n_window + 1) + j) * n_sigma + col] -> N^G of each lobe of the model.
    window: Vec<[f64; MAX_LOBES]>,
    /// d/ds of `window` (monotone slopes along s).
    window_slopes: Vec<[f64; MAX_LOBES]>,
    alpha: [f64; MAX_LOBES],
    beta: [f64; MAX_LOBES],
    /// The lobe slot ([`FiberModel::lobe_slot`]) of each lobe; `usize::MAX` beyond the count.
    slots: [usize; MAX_LOBES],
}

/// Cell index and fraction of `x` on `n` uniform nodes over [lo, hi]; NaN gives cell 0 with a
/// NaN fraction (NaN in, NaN out; never a panic).
#[inline]
fn locate(x: f64, lo: f64, hi: f64, n: usize) -> (usize, f64) {
    let u = (x - lo) / (hi - lo) * (n - 1) as f64;
    if u.is_nan() {
        return (0, f64::NAN);
    }
    let u = u.clamp(0.0, (n - 1) as f64);
    // u >= 0 and not NaN here, so truncation is floor (f64::floor is a libm call on baseline
    // x86-64; the dual-scattering lookups make several per shading point).
    let k = (u as usize).min(n - 2);
    (k, u - k as f64)
}

impl DualScatteringTable {
    /// Builds the table for `model` at resolution `res` (brought into range by
    /// [`TableResolution::sanitized`]), in parallel with rayon. The default resolution takes
    /// about 50 - 100 ms in release on two cores (module doc).
    pub fn build<M: FiberModel + ?Sized>(model: &M, res: TableResolution) -> DualScatteringTable {
        let res = res.sanitized();
        let n_sigma = res.n_sigma;
        let s_max = res.sigma_max.ln_1p();
        let sigmas: Vec<f64> = (0..n_sigma)
            .map(|j| (s_max * j as f64 / (n_sigma - 1) as f64).exp_m1())
            .collect();
        let nd = res.n_theta_d;
        let n_phi = res.n_phi;
        let nw = res.n_window;

        // 1. Azimuthal integrals per |theta_d| node: energies in each half [col][lobe] and the
        //    window averages [(j, col)][lobe].
        let nk = model.lobe_count();
        type AzRow = (
            Vec<[f64; MAX_LOBES]>,
            Vec<[f64; MAX_LOBES]>,
            Vec<[f64; MAX_LOBES]>,
        );
        let az: Vec<AzRow> = (0..nd)
            .into_par_iter()
            .map(|k| {
                let td = FRAC_PI_2 * k as f64 / (nd - 1) as f64;
                let mut fwd = vec![[0.0; MAX_LOBES]; n_sigma];
                let mut back = vec![[0.0; MAX_LOBES]; n_sigma];
                let mut win = vec![[0.0; MAX_LOBES]; (nw + 1) * n_sigma];
                let mut lane = vec![0.0; n_phi + 1];
                let mut wbuf = vec![0.0; nw + 1];
                for col0 in (0..n_sigma).step_by(3) {
                    let cols = [
                        col0,
                        (col0 + 1).min(n_sigma - 1),
                        (col0 + 2).min(n_sigma - 1),
                    ];
                    let sig = cols.map(|c| sigmas[c]);
                    // samples[m][lobe][channel]
                    let samples: Vec<[[f64; 3]; MAX_LOBES]> = (0..=n_phi)
                        .map(|m| model.azimuthal_rgb(td, PI * m as f64 / n_phi as f64, sig))
                        .collect();
                    for (c, &col) in cols.iter().enumerate() {
                        if c > 0 && col == cols[c - 1] {
                            continue;
                        }
                        for p in 0..nk {
                            for (l, v) in lane.iter_mut().zip(&samples) {
                                *l = v[p][c];
                            }
                            let hi = integrate_even(&lane, &mut wbuf);
                            fwd[col][p] = hi.forward;
                            back[col][p] = hi.backward;
                            for (j, w) in wbuf.iter().enumerate() {
                                win[j * n_sigma + col][p] = *w;
                            }
                        }
                    }
                }
                (fwd, back, win)
            })
            .collect();

        // 2. One row per theta: the theta_r quadrature of M_p cos^2(theta_r)/cos^2(theta_d)
        //    times the azimuthal energies, linear in |theta_d| between nodes.
        let (alpha, beta) = shifts_and_widths(model);
        let slots = std::array::from_fn(|k| {
            if k < nk {
                model.lobe_slot(k)
            } else {
                usize::MAX
            }
        });
        let n_r = res.n_theta_r;
        let h_r = PI / n_r as f64;
        let rows: Vec<Vec<[f64; NQ]>> = (0..res.n_theta)
            .into_par_iter()
            .map(|i| {
                let theta = -FRAC_PI_2 + PI * i as f64 / (res.n_theta - 1) as f64;
                // Linear interpolation in |theta_d| is linear in the tabulated energies, so the
                // quadrature weights are first gathered per theta_d node ([node][lobe]) and the
                // sigma_a columns are swept once per node afterwards.
                let mut w = vec![[0.0; MAX_LOBES]; nd];
                for ir in 0..=n_r {
                    let tr = -FRAC_PI_2 + h_r * ir as f64;
                    let trap = if ir == 0 || ir == n_r { 0.5 } else { 1.0 };
                    let base = trap * h_r * tr.cos().powi(2) * model.geometry_factor(theta, tr);
                    let (k, t) = locate(model.azimuthal_argument(theta, tr), 0.0, FRAC_PI_2, nd);
                    for l in 0..nk {
                        let m = model.longitudinal(l, theta, tr, 0.0) * base;
                        w[k][l] += m * (1.0 - t);
                        w[k + 1][l] += m * t;
                    }
                }
                let mut acc_f = vec![[0.0; MAX_LOBES]; n_sigma];
                let mut acc_b = vec![[0.0; MAX_LOBES]; n_sigma];
                for (k, wk) in w.iter().enumerate() {
                    if wk.iter().all(|&v| v == 0.0) {
                        continue;
                    }
                    let (fk, bk) = (&az[k].0, &az[k].1);
                    for col in 0..n_sigma {
                        for p in 0..nk {
                            acc_f[col][p] += wk[p] * fk[col][p];
                            acc_b[col][p] += wk[p] * bk[col][p];
                        }
                    }
                }
                // Guards quadrature error near the fibre axis (the model's albedo is <= 1 there
                // since marschner.rs's energy scaling, but a row can come out ~1e-3 above). A fibre cannot scatter more
                // than it intercepts, and the geometric series of A_b and T_f = a_f^n need
                // a_f + a_b <= 1, so such a row is scaled to a lossless albedo of 1 at
                // sigma_a = 0 (absorption only lowers the other columns).
                let e0: f64 = acc_f[0].iter().chain(acc_b[0].iter()).sum();
                if e0 > 1.0 {
                    for v in acc_f.iter_mut().chain(acc_b.iter_mut()).flatten() {
                        *v /= e0;
                    }
                }
                (0..n_sigma)
                    .map(|col| {
                        let a = Averages::from_lobes(acc_f[col], acc_b[col], alpha, beta);
                        [a.a_f, a.a_b, a.alpha_f, a.alpha_b, a.beta_f_sq, a.beta_b_sq]
                    })
                    .collect()
            })
            .collect();

        let values: Vec<[f64; NQ]> = rows.into_iter().flatten().collect();
        let h_s = s_max / (n_sigma - 1) as f64;
        let mut slopes = vec![[0.0; NQ]; values.len()];
        for i in 0..res.n_theta {
            let row = &values[i * n_sigma..(i + 1) * n_sigma];
            for q in 0..NQ {
                let y: Vec<f64> = row.iter().map(|v| v[q]).collect();
                let d = monotone_slopes(&y, h_s);
                for (col, s) in d.into_iter().enumerate() {
                    slopes[i * n_sigma + col][q] = s;
                }
            }
        }
        let mut window = vec![[0.0; MAX_LOBES]; nd * (nw + 1) * n_sigma];
        for (k, row) in az.into_iter().enumerate() {
            let off = k * (nw + 1) * n_sigma;
            window[off..off + (nw + 1) * n_sigma].copy_from_slice(&row.2);
        }
        let mut window_slopes = vec![[0.0; MAX_LOBES]; window.len()];
        for line in 0..nd * (nw + 1) {
            let off = line * n_sigma;
            for p in 0..nk {
                let y: Vec<f64> = window[off..off + n_sigma].iter().map(|v| v[p]).collect();
                for (col, d) in monotone_slopes(&y, h_s).into_iter().enumerate() {
                    window_slopes[off + col][p] = d;
                }
            }
        }
        DualScatteringTable {
            res,
            s_max,
            values,
            slopes,
            window,
            window_slopes,
            alpha,
            beta,
            slots,
        }
    }

    /// The resolution the table was built with (after [`TableResolution::sanitized`]).
    pub fn resolution(&self) -> TableResolution {
        self.res
    }

    /// The tabulated inclinations (rows), radians.
    pub fn theta_nodes(&self) -> Vec<f64> {
        let n = self.res.n_theta;
        (0..n)
            .map(|i| -FRAC_PI_2 + PI * i as f64 / (n - 1) as f64)
            .collect()
    }

    /// The tabulated sigma_a (columns), per unit radius.
    pub fn sigma_nodes(&self) -> Vec<f64> {
        let n = self.res.n_sigma;
        (0..n)
            .map(|j| (self.s_max * j as f64 / (n - 1) as f64).exp_m1())
            .collect()
    }

    /// The averages stored at node (row `i`, column `j`); None outside the table.
    pub fn node(&self, i: usize, j: usize) -> Option<Averages> {
        if i >= self.res.n_theta || j >= self.res.n_sigma {
            return None;
        }
        Some(unpack(&self.values[i * self.res.n_sigma + j]))
    }

    /// The lobes' shifts alpha_k and widths beta_k the table was built with (radians, in
    /// theta_h; 0 beyond the model's lobe count).
    pub fn lobe_shifts_and_widths(&self) -> ([f64; MAX_LOBES], [f64; MAX_LOBES]) {
        (self.alpha, self.beta)
    }

    /// (column, fraction) of sigma_a in s = ln(1 + sigma_a); negative sigma_a counts as 0.
    #[inline]
    fn locate_sigma(&self, sigma_a: f64) -> (usize, f64) {
        // f64::max maps NaN to 0 here: a NaN absorption is read as none.
        let s = sigma_a.max(0.0).ln_1p();
        if s >= self.s_max {
            return (self.res.n_sigma - 2, 1.0);
        }
        locate(s, 0.0, self.s_max, self.res.n_sigma)
    }

    /// The averages at inclination `theta` (radians, clamped to [-pi/2, pi/2]) and `sigma_a`
    /// (per unit radius, >= 0; beyond sigma_max the sigma_a -> infinity limit), interpolated
    /// (monotone cubic in ln(1 + sigma_a), linear in theta).
    pub fn averages(&self, theta: f64, sigma_a: f64) -> Averages {
        let (i, ti) = locate(theta, -FRAC_PI_2, FRAC_PI_2, self.res.n_theta);
        let (j, tj) = self.locate_sigma(sigma_a);
        let h = self.s_max / (self.res.n_sigma - 1) as f64;
        let ns = self.res.n_sigma;
        let (h00, h10, h01, h11) = hermite_basis(tj);
        let hermite = |row: usize| -> [f64; NQ] {
            let (v0, v1) = (&self.values[row * ns + j], &self.values[row * ns + j + 1]);
            let (d0, d1) = (&self.slopes[row * ns + j], &self.slopes[row * ns + j + 1]);
            let mut out = [0.0; NQ];
            for q in 0..NQ {
                out[q] = h00 * v0[q] + h10 * h * d0[q] + h01 * v1[q] + h11 * h * d1[q];
            }
            out
        };
        let r0 = hermite(i);
        let r1 = hermite(i + 1);
        let mut v = [0.0; NQ];
        for q in 0..NQ {
            v[q] = r0[q] + ti * (r1[q] - r0[q]);
        }
        unpack(&v)
    }

    /// A_b, Delta_b, sigma_b at (`theta`, `sigma_a`) with the default d_b ([`DENSITY_BACK`])
    /// ([`Averages::backscatter`] takes any d_b).
    pub fn backscatter(&self, theta: f64, sigma_a: f64) -> Backscatter {
        self.averages(theta, sigma_a).backscatter(DENSITY_BACK)
    }

    /// N^G of a lobe slot at (zeta, phi): the average of N(zeta, phi') over phi' in
    /// [phi - pi/2, phi + pi/2] (1/rad; module doc) for one sigma_a, summed over the model's
    /// lobes in that slot. zeta is the model's azimuthal argument ([`FiberModel::azimuthal_argument`]:
    /// theta_d for Marschner). Interpolated over (|zeta|, |phi|, ln(1 + sigma_a)), monotone cubic
    /// in ln(1 + sigma_a) and linear in the others. At phi = pi it is the paper's constant N^G,
    /// the forward-half average.
    pub fn azimuthal_average(&self, lobe: Lobe, zeta: f64, phi: f64, sigma_a: f64) -> f64 {
        let (j, tj) = self.locate_sigma(sigma_a);
        let mut w = 0.0;
        for k in (0..MAX_LOBES).filter(|&k| self.slots[k] == lobe.index()) {
            w += self.window_at(k, zeta, phi, j, tj);
        }
        w
    }

    #[inline]
    fn window_at(&self, p: usize, theta_d: f64, phi: f64, j: usize, tj: f64) -> f64 {
        let nd = self.res.n_theta_d;
        let nw = self.res.n_window;
        let ns = self.res.n_sigma;
        let (k, tk) = locate(theta_d.abs(), 0.0, FRAC_PI_2, nd);
        let phi = wrap_angle(phi).abs();
        let (m, tm) = locate(phi, 0.0, PI, nw + 1);
        let h = self.s_max / (ns - 1) as f64;
        let (h00, h10, h01, h11) = hermite_basis(tj);
        let at = |k: usize, m: usize| {
            let base = (k * (nw + 1) + m) * ns + j;
            let (a, b) = (self.window[base][p], self.window[base + 1][p]);
            let (da, db) = (self.window_slopes[base][p], self.window_slopes[base + 1][p]);
            h00 * a + h10 * h * da + h01 * b + h11 * h * db
        };
        let lerp = |a: f64, b: f64, t: f64| a + t * (b - a);
        let w0 = lerp(at(k, m), at(k, m + 1), tm);
        let w1 = lerp(at(k + 1, m), at(k + 1, m + 1), tm);
        lerp(w0, w1, tk)
    }
}

/// The cubic Hermite basis (h00, h10, h01, h11) at t in [0, 1].
#[inline]
fn hermite_basis(t: f64) -> (f64, f64, f64, f64) {
    let t2 = t * t;
    let t3 = t2 * t;
    (
        2.0 * t3 - 3.0 * t2 + 1.0,
        t3 - 2.0 * t2 + t,
        -2.0 * t3 + 3.0 * t2,
        t3 - t2,
    )
}

#[inline]
fn unpack(v: &[f64; NQ]) -> Averages {
    Averages {
        a_f: v[0],
        a_b: v[1],
        alpha_f: v[2],
        alpha_b: v[3],
        beta_f_sq: v[4],
        beta_b_sq: v[5],
    }
}

/// Monotone slopes (Fritsch and Carlson 1980) of samples `y` on a uniform grid of step `h`,
/// with second-order one-sided end slopes: see [`crate::monotone`].
fn monotone_slopes(y: &[f64], h: f64) -> Vec<f64> {
    crate::monotone::slopes_uniform(y, h, crate::monotone::EndSlope::ThreePoint)
}

/// The four parts of the dual-scattering radiance for one channel (module doc, "Shading"),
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
    /// D, the share of the light that crosses no fibre.
    pub direct_fraction: f64,
    /// T_f, the expected forward transmittance toward the light.
    pub transmittance: f64,
    /// sigma_f^2 (rad^2, in theta_h) of the light that came through fibres.
    pub sigma_f_sq: f64,
}

impl ShadingTerms {
    /// The outgoing radiance per unit light irradiance: the sum of the four parts.
    pub fn total(&self) -> f64 {
        self.direct_single + self.direct_back + self.scattered_forward + self.scattered_back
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
        }
    }

    /// Outgoing radiance per unit light irradiance E (perpendicular to the light) for one
    /// channel of absorption `sigma_a` (per unit radius), i.e. the factor of E in L, with
    /// `n_fibres` (real, >= 0) fibres crossed between x and the light. 1/sr.
    pub fn shade(&self, a: &FiberAngles, sigma_a: f64, n_fibres: f64) -> f64 {
        self.terms_with(a, sigma_a, n_fibres, None, false).total()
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
        // The direct single scattering shares its root solving across the channels.
        let direct = if n_fibres.is_nan() || n_fibres < 1.0 {
            Some(self.model.lobes_rgb_masked(&a, sigma_a, self.direct_lobes))
        } else {
            None
        };
        [0, 1, 2].map(|c| {
            let fs = direct.map(|d| d[0][c] + d[1][c] + d[2][c]);
            self.terms_with(&a, sigma_a[c], n_fibres, fs, false).total()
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
        [0, 1, 2].map(|c| {
            self.terms_with(&a, sigma_a[c], n_fibres, Some(single[c]), false)
                .total()
        })
    }

    /// The four parts of [`DualScattering::shade`] (and D, T_f, sigma_f^2) for the tests, the
    /// planner and the fitter; `total()` equals `shade`.
    pub fn terms(&self, a: &FiberAngles, sigma_a: f64, n_fibres: f64) -> ShadingTerms {
        self.terms_with(a, sigma_a, n_fibres, None, true)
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

    /// The shading terms; `single` is S(a, sigma_a) when the caller has it already. With
    /// `all` false, parts whose weight is zero are skipped (left at 0).
    fn terms_with(
        &self,
        a: &FiberAngles,
        sigma_a: f64,
        n_fibres: f64,
        single: Option<f64>,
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
            direct_fraction: fw.direct_fraction,
            transmittance: fw.transmittance,
            sigma_f_sq: fw.sigma_f_sq,
        };
        if all || fw.direct_fraction > 0.0 {
            let fs = single
                .unwrap_or_else(|| self.model.eval_masked(&angles, sigma_a, self.direct_lobes));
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
        t
    }
}

/// phi wrapped to [-pi, pi) (N_p is 2 pi periodic); NaN stays NaN.
#[inline]
fn wrap_angle(phi: f64) -> f64 {
    if (-PI..PI).contains(&phi) {
        phi
    } else {
        (phi + PI).rem_euclid(TAU) - PI
    }
}

/// Inclinations outside [-pi/2, pi/2] are not directions; NaN stays NaN.
#[inline]
fn clamp_theta(t: f64) -> f64 {
    t.clamp(-FRAC_PI_2, FRAC_PI_2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_of_a_constant_is_the_constant() {
        let n = vec![0.25; 181];
        let mut w = vec![0.0; 37];
        let hi = integrate_even(&n, &mut w);
        assert!((hi.forward - 0.25 * PI).abs() < 1e-12);
        assert!((hi.backward - 0.25 * PI).abs() < 1e-12);
        for v in w {
            assert!((v - 0.25).abs() < 1e-12, "{v}");
        }
    }

    #[test]
    fn window_of_cos_matches_the_closed_form() {
        // N = cos(phi): window average (1/pi) int_{phi-pi/2}^{phi+pi/2} cos = (2/pi) cos(phi).
        let n_phi = 720;
        let n: Vec<f64> = (0..=n_phi)
            .map(|m| (PI * m as f64 / n_phi as f64).cos())
            .collect();
        let mut w = vec![0.0; 37];
        let hi = integrate_even(&n, &mut w);
        assert!((hi.backward - 2.0).abs() < 1e-5, "{}", hi.backward);
        assert!((hi.forward + 2.0).abs() < 1e-5, "{}", hi.forward);
        for (j, v) in w.iter().enumerate() {
            let phi = PI * j as f64 / 36.0;
            assert!((v - 2.0 / PI * phi.cos()).abs() < 1e-5, "j={j} {v}");
        }
    }

    #[test]
    fn monotone_slopes_never_overshoot() {
        let y = [1.0, 0.9, 0.5, 0.49, 0.49, 0.1, 0.0];
        let m = monotone_slopes(&y, 0.5);
        for i in 0..y.len() - 1 {
            for k in 0..=20 {
                let t = k as f64 / 20.0;
                let (t2, t3) = (t * t, t * t * t);
                let v = (2.0 * t3 - 3.0 * t2 + 1.0) * y[i]
                    + (t3 - 2.0 * t2 + t) * 0.5 * m[i]
                    + (-2.0 * t3 + 3.0 * t2) * y[i + 1]
                    + (t3 - t2) * 0.5 * m[i + 1];
                assert!(
                    v <= y[i] + 1e-12 && v >= y[i + 1] - 1e-12,
                    "i={i} t={t} v={v}"
                );
            }
        }
    }
}
