//! Direct quadrature of the averages for one fibre, and the resolution of their table.
use super::Averages;
use crate::error::ParamError;
use crate::fiber_model::{FiberModel, MAX_LOBES};
use std::f64::consts::{FRAC_PI_2, PI};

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
    pub fn validate(&self) -> Result<(), ParamError> {
        let min = |name: &str, v: usize, m: usize| {
            if v < m {
                Err(ParamError(format!(
                    "table resolution `{name}` = {v} is too small: must be >= {m}"
                )))
            } else if v > 1 << 16 {
                Err(ParamError(format!(
                    "table resolution `{name}` = {v} is too large: must be <= 65536"
                )))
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
            return Err(ParamError(format!(
                "table resolution `sigma_max` = {} must be a finite number > 0",
                self.sigma_max
            )));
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
pub(super) struct HalfIntegrals {
    pub forward: f64,
    pub backward: f64,
}

/// Integrates samples `n[m]`, m = 0..=n_phi, of an even function of phi over the two halves of
/// [-pi, pi]; writes the window averages (1/pi) int_{phi_j - pi/2}^{phi_j + pi/2} N dphi at
/// phi_j = pi j / n_window, j = 0..=n_window, into `window` if it is not empty.
pub(super) fn integrate_even(n: &[f64], window: &mut [f64]) -> HalfIntegrals {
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
pub(super) fn shifts_and_widths<M: FiberModel + ?Sized>(
    model: &M,
) -> ([f64; MAX_LOBES], [f64; MAX_LOBES]) {
    let nk = model.lobe_count();
    let at = |f: &dyn Fn(usize) -> f64| std::array::from_fn(|k| if k < nk { f(k) } else { 0.0 });
    (at(&|k| model.lobe_shift(k)), at(&|k| model.lobe_width(k)))
}
