//! The per-fibre averages of the paper (attenuation, shift and width of the forward- and
//! backward-scattered light), the local backscatter A_b, Delta_b, sigma_b and f_back built from
//! them, and the forward transmittance T_f through n fibres.
use std::f64::consts::{FRAC_PI_2, PI, TAU};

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
