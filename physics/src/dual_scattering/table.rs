//! The averages and the window averages N^G tabulated over (theta, sigma_a), with their
//! monotone interpolation.
use super::quadrature::{integrate_even, shifts_and_widths};
use super::{Averages, Backscatter, TableResolution, DENSITY_BACK};
use crate::angles::Lobe;
use crate::fiber_model::{FiberModel, MAX_LOBES};
use rayon::prelude::*;
use std::f64::consts::{FRAC_PI_2, PI, TAU};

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
    /// Per theta row: the surface pair's energy a_b a_f, shift Delta_b and spread sigma_b at
    /// sigma_a -> infinity ([`DualScatteringTable::surface_pair`]).
    pair: Vec<[f64; 3]>,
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
    #[allow(clippy::needless_range_loop)] // the index runs over several arrays in step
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
        let mut table = DualScatteringTable {
            res,
            s_max,
            values,
            slopes,
            window,
            window_slopes,
            alpha,
            beta,
            slots,
            pair: Vec::new(),
        };
        table.pair = (0..res.n_theta)
            .map(|i| {
                let theta = -FRAC_PI_2 + PI * i as f64 / (res.n_theta - 1) as f64;
                let av = table.averages(theta, f64::INFINITY);
                let b = av.backscatter(DENSITY_BACK);
                [av.a_b * av.a_f, b.delta_b, b.sigma_b]
            })
            .collect();
        table
    }

    /// The surface pair's lobe at light inclination `theta` (rad, clamped to [-pi/2, pi/2]):
    /// [`Averages::backscatter`] of the sigma_a -> infinity limit (only R left; spread at
    /// [`DENSITY_BACK`]) with the energy a_b a_f of that limit, tabulated per row and linear
    /// between rows.
    pub fn surface_pair(&self, theta: f64) -> Backscatter {
        let (i, t) = locate(theta, -FRAC_PI_2, FRAC_PI_2, self.res.n_theta);
        let (a, b) = (self.pair[i], self.pair[i + 1]);
        let mix = |k: usize| a[k] + t * (b[k] - a[k]);
        Backscatter {
            a_b: mix(0),
            delta_b: mix(1),
            sigma_b: mix(2),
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
    pub(super) fn locate_sigma(&self, sigma_a: f64) -> (usize, f64) {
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
    pub(super) fn window_at(&self, p: usize, theta_d: f64, phi: f64, j: usize, tj: f64) -> f64 {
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
pub(super) fn monotone_slopes(y: &[f64], h: f64) -> Vec<f64> {
    crate::monotone::slopes_uniform(y, h, crate::monotone::EndSlope::ThreePoint)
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
