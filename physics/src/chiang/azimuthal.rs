//! Azimuthal scattering of Chiang et al. 2016: the trimmed logistic about the exit
//! azimuth of each path, and its average over the fibre's width (the far field).
//!
//! # Per offset
//! A ray meeting the fibre at offset h = sin(gamma_o) leaves it after p internal segments at
//! the azimuth phi_i = phi_o + Phi(p, h) (pbrt's convention phi = phi_i - phi_o), with
//!
//! ```text
//! Phi(p, h) = 2 p gamma_t - 2 gamma_o + p pi,   sin(gamma_t) = h / eta'
//! ```
//!
//! (each chord turns the ray by pi + 2 gamma_t, the entry and the exit refraction by -gamma_o
//! each). Roughness spreads the exit about it: N_p(phi) = TL(wrap(phi - Phi(p, h)); s), the
//! logistic of scale s trimmed to [-pi, pi] and renormalised there, so that N_p integrates to 1
//! over the circle. The residual lobe p >= 3 is uniform, 1/(2 pi). In the project's
//! convention phi = phi_r - phi_i = -(phi_i - phi_o), so lobe p is centred at phi = -Phi(p, h).
//!
//! # Far field
//! A fibre seen from far enough that its width is not resolved receives a view ray at a uniform
//! offset; its azimuthal factors are the h-averages
//!
//! ```text
//! Nbar_p(theta_o, phi) = 1/2 int_{-1}^{1} A_p(h) TL(phi - Phi(p, h)) dh
//!                      = int_0^{pi/2} A_p cos(gamma) [TL(phi - Phi_p(gamma)) + TL(-phi - Phi_p(gamma))] / 2 d gamma
//! ```
//!
//! (the second line by the symmetry Phi_p(-gamma) = 2 p pi - Phi_p(gamma), A_p even in h; so
//! Nbar_p is even in phi, and the sign convention of phi does not matter for it). The logistic
//! is narrow (s = 0.117 for beta_n = 0.3, 0.024 for 0.1), F rises steeply to 1 at grazing
//! gamma, and the TRT exit azimuth has a fold (a caustic, dPhi/dgamma = 0) for eta' < 2, so a
//! plain Gauss rule in h does not resolve the integrand. [`CellRule`] integrates on cells in
//! gamma over [0, pi/2], graded toward grazing ([`GRADE`]), with a node on the TRT fold. In
//! each cell the h-density of the integrand, c(gamma) A_p(gamma) (c ~ cos gamma), is linear
//! between its ends, Phi_p is linear between its values at the ends, and the logistic is
//! integrated exactly through its periodic CDF C and the antiderivative D of C
//! ([`CellRule::weights`]); C(x + 2 pi) = C(x) + 1 handles the wrapping of phi, and where a
//! cell's Phi hardly changes (next to the fold) the midpoint value replaces the quotients.
//! Linear (not constant) densities matter where the density of the exit azimuths ends with a
//! corner (the ends of the R and TT ranges, where cos gamma -> 0): a constant per cell makes
//! the error first order in the cell width there when s is smaller than the cells; linear, it
//! is second order everywhere.
//!
//! The node weights are positive, so Nbar_p is a positive combination of the A_p at the nodes
//! (it inherits their monotone fall with sigma_a); over phi each lobe integrates to the
//! trapezoid rule of 1/2 int A_p dh with a measure normalised to 1, and at sigma_a = 0 the
//! lobes sum to 1 at every node: the far-field furnace is 1 to rounding. Accuracy against a
//! 20 000-point midpoint rule in gamma, in units of 1e-3 relative + 1e-4 absolute over
//! theta_o in [-89, 89] deg, sigma_a in {0, 0.1, 1, 10}: 0.34 at beta_n = 0.1 (96 cells), 0.21
//! at 0.3 and 0.03 at 0.9 (64 cells), second order in the cells. The model evaluates the far
//! field from tables built with this rule ([`super::far_field`]); `pdf` uses it directly.
use super::attenuation::Section;
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// Chiang 2016's map of the azimuthal roughness, with pbrt's sqrt(pi/8): the logistic scale s for
/// `beta_n` in [0, 1], s = sqrt(pi/8) (0.265 b + 1.194 b^2 + 5.372 b^22) (radians).
pub fn logistic_scale(beta_n: f64) -> f64 {
    let b = beta_n;
    (PI / 8.0).sqrt() * (0.265 * b + 1.194 * b * b + 5.372 * b.powi(22))
}

/// The logistic density of scale `s`, e^{-|x|/s} / (s (1 + e^{-|x|/s})^2), 1/rad.
#[inline]
pub fn logistic(x: f64, s: f64) -> f64 {
    let e = (-x.abs() / s).exp();
    e / (s * (1.0 + e) * (1.0 + e))
}

/// The logistic CDF 1 / (1 + e^{-x/s}), in the form that never overflows.
#[inline]
pub fn logistic_cdf(x: f64, s: f64) -> f64 {
    let e = (-x.abs() / s).exp();
    if x >= 0.0 {
        1.0 / (1.0 + e)
    } else {
        e / (1.0 + e)
    }
}

/// Chiang 2016's azimuthal lobe (pbrt's TrimmedLogistic): the logistic of scale s restricted to
/// [-pi, pi] and renormalised there, with what its periodic CDF and its sampling need cached.
#[derive(Clone, Copy, Debug)]
pub struct TrimmedLogistic {
    s: f64,
    inv_s: f64,
    /// logistic CDF at -pi.
    lo: f64,
    /// 1 / (CDF(pi) - CDF(-pi)).
    inv_mass: f64,
    /// softplus(-pi/s) = ln(1 + e^{-pi/s}).
    softplus_lo: f64,
}

impl TrimmedLogistic {
    /// The trimmed logistic of scale `s` (> 0; floored at 1e-6, a guard for callers that skip
    /// validation: beta_n >= 0.01 gives s >= 1.7e-3).
    pub fn new(s: f64) -> TrimmedLogistic {
        let s = s.max(1e-6);
        let lo = logistic_cdf(-PI, s);
        let hi = logistic_cdf(PI, s);
        TrimmedLogistic {
            s,
            inv_s: 1.0 / s,
            lo,
            inv_mass: 1.0 / (hi - lo),
            softplus_lo: (-PI / s).exp().ln_1p(),
        }
    }

    /// The scale s.
    pub fn scale(&self) -> f64 {
        self.s
    }

    /// The density at the azimuth `x`, read on the circle (wrapped to [-pi, pi)), 1/rad.
    #[inline]
    pub fn pdf(&self, x: f64) -> f64 {
        logistic(crate::angles::wrap_angle(x), self.s) * self.inv_mass
    }

    /// The density as [`TrimmedLogistic::pdf`] with the fast exp of the far-field loops
    /// (relative error below 1e-9).
    #[inline(always)]
    pub fn pdf_fast(&self, x: f64) -> f64 {
        let y = wrap_fast(x);
        let e = crate::sampling::exp_neg(-y.abs() * self.inv_s);
        e * self.inv_s * self.inv_mass / ((1.0 + e) * (1.0 + e))
    }

    /// The periodic CDF C(x) and its antiderivative D(x) = int_{-pi}^{x} C: the density on the
    /// circle unrolled onto the line, C(-pi) = 0, C(pi) = 1, C(x + 2 pi) = C(x) + 1 (so
    /// differences of C integrate the density across any interval, wrapping included), and
    /// with x = y + 2 pi n, y in [-pi, pi):
    ///
    /// ```text
    /// D(x) = pi n^2 + n (y + pi) + (s (softplus(y/s) - softplus(-pi/s)) - lo (y + pi)) / mass
    /// ```
    ///
    /// (the integral of the logistic CDF is s softplus(y/s); each full turn adds
    /// int_{-pi}^{pi} C = pi + 2 pi n). Uses the fast exp (1e-9 relative).
    #[inline(always)]
    pub fn cdf_and_integral(&self, x: f64) -> (f64, f64) {
        let n = ((x + PI) * (1.0 / TAU)).floor();
        let y = x - n * TAU;
        let z = y * self.inv_s;
        // Beyond |z| = 37 the logistic is saturated: e^{-37} = 8.5e-17 is below the rounding
        // of the terms it would add to, so the exp and the log are skipped (the far-field
        // loops meet mostly such nodes when s is small).
        let (sig, softplus) = if z > 37.0 {
            (1.0, z)
        } else if z < -37.0 {
            (0.0, 0.0)
        } else {
            let e = crate::sampling::exp_neg(-z.abs());
            (
                (if z >= 0.0 { 1.0 } else { e }) / (1.0 + e),
                z.max(0.0) + e.ln_1p(),
            )
        };
        let c = n + (sig - self.lo) * self.inv_mass;
        let e_int = (self.s * (softplus - self.softplus_lo) - self.lo * (y + PI)) * self.inv_mass;
        (c, PI * n * n + n * (y + PI) + e_int)
    }

    /// Draws an azimuth offset in [-pi, pi] from the density for `u` in [0, 1) (inverse CDF).
    pub fn sample(&self, u: f64) -> f64 {
        let q = self.lo + u / self.inv_mass;
        // logit(q) = ln q - ln(1 - q); q = 0 (e^{-pi/s} underflowed, u = 0) gives -inf, read
        // as the end of the interval.
        let x = self.s * (q.ln() - (-q).ln_1p());
        x.clamp(-PI, PI)
    }
}

/// wrap to [-pi, pi) for the far-field loops (arguments within a few turns).
#[inline(always)]
fn wrap_fast(x: f64) -> f64 {
    x - ((x + PI) * (1.0 / TAU)).floor() * TAU
}

/// Phi(p, h) = 2 p gamma_t - 2 gamma_o + p pi, the exit azimuth of path p relative to the view
/// (pbrt's phi_i - phi_o; module doc), from gamma_o = asin(h) and gamma_t = asin(h / eta').
#[inline]
pub fn exit_azimuth(p: u32, gamma_o: f64, gamma_t: f64) -> f64 {
    let p = p as f64;
    2.0 * p * gamma_t - 2.0 * gamma_o + p * PI
}

/// The node map gamma = pi/2 grade(t) of a [`CellRule`], t uniform in [0, 1]:
/// grade(t) = (1 + a) t - a t^2 with a = GRADE, cells (1 - a)/(1 + a) times as wide at grazing
/// incidence (gamma = pi/2) as at normal incidence. The rule's largest errors are at grazing,
/// where F rises steeply to 1 and both the R and the TT exit azimuths reach the ends of their
/// ranges.
pub const GRADE: f64 = 0.5;

#[inline]
fn grade(t: f64) -> f64 {
    (1.0 + GRADE) * t - GRADE * t * t
}

/// Most uniform cells of a [`CellRule`] (it adds the caustic node to them).
pub const MAX_CELLS: usize = 1024;

/// The far-field quadrature in gamma over [0, pi/2] for one view (module doc): the nodes
/// gamma_j, the view's data at them and the normalised h-measure of the trapezoid rule.
#[derive(Clone, Debug)]
pub struct CellRule {
    n: usize,
    gamma: Vec<f64>,
    /// c_j = kappa cos(gamma_j): the density of h = sin(gamma) in gamma, scaled by kappa so
    /// that the trapezoid rule of c integrates to exactly 1 = int_0^{pi/2} cos(gamma) d gamma
    /// (kappa - 1 ~ delta_gamma^2 / 12). The lobes' attenuations sum to 1 at every node for
    /// sigma_a = 0, so this makes the far-field furnace exactly 1.
    c: Vec<f64>,
    /// The trapezoid weights of c: the h-measure of each node, summing to 1.
    tau: Vec<f64>,
    /// Fresnel factor F at each node.
    pub f: Vec<f64>,
    /// cos(gamma_t) at each node.
    pub cos_gt: Vec<f64>,
    /// Chord length 2 cos(gamma_t) / cos(theta_t) at each node.
    pub len: Vec<f64>,
    /// Exit azimuth Phi_p at each node for p = 0, 1, 2.
    pub phi: [Vec<f64>; 3],
}

impl CellRule {
    /// The rule for the view with cross-section `sec` on `cells` uniform cells (clamped to
    /// 2 ..= [`MAX_CELLS`]), with a node added at the TRT caustic gamma_c when there is one
    /// (eta' < 2: cos^2 gamma_c = (eta'^2 - 1) / 3, where dPhi_2/dgamma = 0). There Phi_2 folds
    /// back, and a node on the fold keeps each cell's Phi_2 monotone, so that the linear Phi of
    /// a cell reaches the extremum instead of cutting across it.
    #[allow(clippy::needless_range_loop)] // the index runs over several arrays in step
    pub fn new(sec: &Section, cells: usize) -> CellRule {
        let k = cells.clamp(2, MAX_CELLS);
        let mut gamma: Vec<f64> = (0..=k)
            .map(|j| FRAC_PI_2 * grade(j as f64 / k as f64))
            .collect();
        let inv = sec.inv_eta_p();
        // eta'^2 - 1 with 1/eta' = inv: (1 - inv^2) / inv^2; the caustic exists when
        // eta' < 2, i.e. inv > 1/2.
        if inv > 0.5 {
            let cos2 = ((1.0 - inv * inv) / (inv * inv) / 3.0).clamp(0.0, 1.0);
            let gc = cos2.sqrt().acos();
            let at = gamma.partition_point(|&g| g < gc);
            // Skip it when it falls on a node already (within rounding).
            let near = |g: f64| (g - gc).abs() < 1e-9;
            if !(near(gamma[at.min(k)]) || (at > 0 && near(gamma[at - 1]))) {
                gamma.insert(at, gc);
            }
        }
        let n = gamma.len();
        let (mut c, mut tau) = (vec![0.0; n], vec![0.0; n]);
        let mut sin_g = vec![0.0; n];
        for j in 0..n {
            let (s, co) = gamma[j].sin_cos();
            sin_g[j] = s;
            c[j] = co;
        }
        // The last node is exactly grazing: cos = 0 (sin_cos gives 6e-17), sin = 1.
        (sin_g[n - 1], c[n - 1]) = (1.0, 0.0);
        for j in 0..n - 1 {
            let dg = gamma[j + 1] - gamma[j];
            tau[j] += 0.5 * dg * c[j];
            tau[j + 1] += 0.5 * dg * c[j + 1];
        }
        let kappa = 1.0 / tau.iter().sum::<f64>();
        for j in 0..n {
            c[j] *= kappa;
            tau[j] *= kappa;
        }
        let mut r = CellRule {
            n,
            gamma,
            c,
            tau,
            f: vec![0.0; n],
            cos_gt: vec![0.0; n],
            len: vec![0.0; n],
            phi: [vec![0.0; n], vec![0.0; n], vec![0.0; n]],
        };
        for j in 0..n {
            let x = (sin_g[j] * inv).min(1.0);
            let gt = x.asin();
            let g = r.gamma[j];
            let cos_g = if j == n - 1 { 0.0 } else { g.cos() };
            r.f[j] = sec.fresnel(cos_g);
            r.cos_gt[j] = (1.0 - x * x).sqrt();
            r.len[j] = sec.chord(x);
            r.phi[0][j] = exit_azimuth(0, g, gt);
            r.phi[1][j] = exit_azimuth(1, g, gt);
            r.phi[2][j] = exit_azimuth(2, g, gt);
        }
        r
    }

    /// The number of nodes.
    pub fn nodes(&self) -> usize {
        self.n
    }

    /// The offset h = sin(gamma) of node j, in [0, 1] (the rule covers one half of the fibre;
    /// the integrands it is used for are even in h).
    pub fn offset(&self, j: usize) -> f64 {
        self.gamma[j].sin()
    }

    /// The h-measure of each node (trapezoid weights, summing to 1): 1/2 int f(h) dh over
    /// [-1, 1] of an even f is sum_j tau_j f(h_j).
    pub fn measure(&self) -> &[f64] {
        &self.tau
    }

    /// The node weights W_p[j] of lobe p (0, 1, 2) at the azimuth `phi`, so that
    /// Nbar_p(phi) = sum_j W_p[j] A_p(h_j) (module doc); lobes whose flag is false are left
    /// empty. In each cell [j, j+1] (t from 0 to 1) the integrand's h-density c(gamma) A_p is
    /// linear in t and Phi_p = Phi_j + d t, and with x0 = +-phi - Phi_j
    ///
    /// ```text
    /// I0 = int_0^1 TL(x0 - d t) dt   = (C(x0) - C(x0 - d)) / d
    /// I1 = int_0^1 t TL(x0 - d t) dt = ((D(x0) - D(x0 - d)) / d - C(x0 - d)) / d
    /// W_j += dgamma c_j (I0 - I1),   W_j+1 += dgamma c_j+1 I1        (averaged over +-phi)
    /// ```
    ///
    /// with C the periodic CDF and D its antiderivative ([`TrimmedLogistic::cdf_and_integral`]).
    /// Both weights are >= 0 (0 <= I1 <= I0). Where a cell's Phi hardly changes (|d| below
    /// 1e-3 s, next to the caustic node) the quotients lose digits to cancellation and the
    /// midpoint value replaces them (I0 = TL(x0 - d/2), I1 = I0/2; exact to (d/s)^2 ~ 1e-6).
    pub fn weights(&self, tl: &TrimmedLogistic, phi: f64, lobes: [bool; 3]) -> [Vec<f64>; 3] {
        let n = self.n;
        let mut w = [Vec::new(), Vec::new(), Vec::new()];
        let flat = 1e-3 * tl.scale();
        let mut cd = vec![(0.0, 0.0); 2 * n];
        for p in 0..3 {
            if !lobes[p] {
                continue;
            }
            let ph = &self.phi[p];
            for j in 0..n {
                cd[2 * j] = tl.cdf_and_integral(phi - ph[j]);
                cd[2 * j + 1] = tl.cdf_and_integral(-phi - ph[j]);
            }
            let mut wp = vec![0.0; n];
            for j in 0..n - 1 {
                let d = ph[j + 1] - ph[j];
                let (mut i0, mut i1) = (0.0, 0.0);
                for (sg, off) in [(1.0, 0), (-1.0, 1)] {
                    if d.abs() > flat {
                        let (c0, d0) = cd[2 * j + off];
                        let (c1, d1) = cd[2 * (j + 1) + off];
                        i0 += (c0 - c1) / d;
                        i1 += ((d0 - d1) / d - c1) / d;
                    } else {
                        let v = tl.pdf_fast(sg * phi - ph[j] - 0.5 * d);
                        i0 += v;
                        i1 += 0.5 * v;
                    }
                }
                // The average over +-phi; rounding can put I1 a hair outside [0, I0].
                let i0 = 0.5 * i0.max(0.0);
                let i1 = (0.5 * i1).clamp(0.0, i0);
                let dg = self.gamma[j + 1] - self.gamma[j];
                wp[j] += dg * self.c[j] * (i0 - i1);
                wp[j + 1] += dg * self.c[j + 1] * i1;
            }
            w[p] = wp;
        }
        w
    }

    /// The far-field azimuthal factors Nbar_k (R, TT, TRT, residual; attenuation included,
    /// 1/rad) per channel at the azimuth `phi`, directly on this rule.
    #[allow(clippy::needless_range_loop)] // the index runs over several arrays in step
    pub fn far_field<const C: usize>(
        &self,
        tl: &TrimmedLogistic,
        phi: f64,
        sigma: &[f64; C],
    ) -> [[f64; C]; 4] {
        let w = self.weights(tl, phi, [true; 3]);
        let mut out = [[0.0; C]; 4];
        for j in 0..self.n {
            let f = self.f[j];
            for c in 0..C {
                let t = super::attenuation::transmittance(sigma[c], self.len[j]);
                let a = super::attenuation::from_fresnel_and_transmittance(f, t);
                out[0][c] += w[0][j] * a[0];
                out[1][c] += w[1][j] * a[1];
                out[2][c] += w[2][j] * a[2];
                out[3][c] += self.tau[j] * a[3] / TAU;
            }
        }
        out
    }
}
