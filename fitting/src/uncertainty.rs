//! Uncertainty of the fit from the Gauss-Newton approximation of the Hessian.
//!
//! Near the optimum the cost is sum r(q)^2 with r the weighted log residuals (objective.rs), so
//! the covariance of q is s^2 (J^T J)^-1 with J = dr/dq and s^2 the residual noise level:
//! s^2 = RSS / (N - P) over the data residuals, floored at 1 (residuals are already in units of
//! their expected error, so a fit better than its noise model does not claim more precision
//! than that model allows). q holds the knots as concentrations c = rho^2, not rho: sigma_a is
//! linear in c, so J stays finite at rho = 0, where d sigma_a / d rho vanishes. The std of rho is
//! then the larger of the one-sided distances sqrt(c +- s_c) - rho, which tends to
//! s_c / (2 rho) for a well-determined knot and to sqrt(s_c) at rho = 0.
//!
//! Dark hair is the honest case (docs/reference.md, "Uncertainty"): there the body colour hardly
//! changes with rho_e, so the column of J for rho_e is small and its std large; nothing is hidden.
use crate::objective::Objective;
use nalgebra::DMatrix;

/// Result of the Gauss-Newton analysis.
#[derive(Clone, Debug)]
pub struct Uncertainty {
    /// Standard deviation of each entry of q (see [`Objective::to_q`]).
    pub std_q: Vec<f64>,
    /// Residual noise level s (>= 1).
    pub noise: f64,
    /// RSS of the data residuals and their count.
    pub rss: f64,
    pub n_data: usize,
}

/// Gauss-Newton covariance at solver vector `p`.
pub fn gauss_newton(obj: &Objective, p: &[f64]) -> Uncertainty {
    let q0 = obj.to_q(p);
    let r0 = obj.residuals_q(&q0);
    let n = r0.len();
    let m = q0.len();
    let mut jac = DMatrix::<f64>::zeros(n, m);
    let mut q = q0.clone();
    for i in 0..m {
        let h = 1e-4;
        // c = rho^2 cannot go below 0: one-sided there.
        let is_knot = i < obj.layout.regions * obj.layout.knots * 2;
        let (lo, hi) = if is_knot && q0[i] < h {
            (q0[i], q0[i] + h)
        } else {
            (q0[i] - h, q0[i] + h)
        };
        q[i] = hi;
        let a = obj.residuals_q(&q);
        q[i] = lo;
        let b = obj.residuals_q(&q);
        q[i] = q0[i];
        for k in 0..n {
            jac[(k, i)] = (a[k] - b[k]) / (hi - lo);
        }
    }
    let n_data = obj.n_data();
    let rss: f64 = r0[..n_data].iter().map(|v| v * v).sum();
    let dof = n_data as f64 - m as f64;
    let s2 = if dof >= 1.0 {
        (rss / dof).max(1.0)
    } else {
        1.0
    };
    let jtj = jac.transpose() * &jac;
    let cov = covariance(jtj);
    let std_q = (0..m).map(|i| (cov[(i, i)].max(0.0) * s2).sqrt()).collect();
    Uncertainty {
        std_q,
        noise: s2.sqrt(),
        rss,
        n_data,
    }
}

/// Variance given to a direction the data and priors do not constrain at all (its std then caps
/// at the whole range).
pub const UNCONSTRAINED_VARIANCE: f64 = 1e12;

/// (J^T J)^-1 where it exists. Where it does not, the directions the data cannot see get
/// [`UNCONSTRAINED_VARIANCE`], never 0: a pseudo-inverse would give them zero variance, i.e.
/// claim certainty about what the photo does not show (a photo without information, such as a
/// uniform image, has J = 0 along the melanin). A non-finite J^T J (overflowing residuals) is
/// never decomposed (nalgebra's SVD does not converge on it): every entry is then
/// unconstrained.
fn covariance(jtj: DMatrix<f64>) -> DMatrix<f64> {
    let m = jtj.nrows();
    if jtj.iter().any(|v| !v.is_finite()) {
        return DMatrix::from_diagonal_element(m, m, UNCONSTRAINED_VARIANCE);
    }
    if let Some(ch) = jtj.clone().cholesky() {
        let inv = ch.inverse();
        if inv.iter().all(|v| v.is_finite()) {
            return inv;
        }
    }
    // Symmetric eigen-decomposition: invert the eigenvalues above a relative floor, give the
    // others the unconstrained variance.
    let eig = jtj.symmetric_eigen();
    let top = eig.eigenvalues.iter().fold(0.0f64, |a, &b| a.max(b.abs()));
    let floor = (top * 1e-12).max(1e-300);
    let inv_l = eig.eigenvalues.map(|l| {
        if l > floor {
            1.0 / l
        } else {
            UNCONSTRAINED_VARIANCE
        }
    });
    &eig.eigenvectors * DMatrix::from_diagonal(&inv_l) * eig.eigenvectors.transpose()
}

/// The std of rho from rho and the std of c = rho^2 (module doc), capped at 1 (the whole range).
pub fn rho_std(rho: f64, std_c: f64) -> f64 {
    let c = rho * rho;
    let up = (c + std_c).sqrt() - rho;
    let down = rho - (c - std_c).max(0.0).sqrt();
    up.max(down).min(1.0)
}

/// Normalised weights exp(-(C_j - C_min) / (2 s^2)) of nodes with costs C_j (the sum of
/// squared residuals, priors included) under the noise level `s2` = s^2: the profile
/// posterior of a nuisance parameter held fixed at each node, in the same units as
/// [`gauss_newton`]'s covariance s^2 (J^T J)^-1 (a quadratic cost gives exactly its Gaussian).
/// Non-finite costs get weight 0; all non-finite: equal weights.
pub fn profile_weights(costs: &[f64], s2: f64) -> Vec<f64> {
    let cmin = costs
        .iter()
        .copied()
        .filter(|c| c.is_finite())
        .fold(f64::INFINITY, f64::min);
    if !cmin.is_finite() {
        return vec![1.0 / costs.len().max(1) as f64; costs.len()];
    }
    let w: Vec<f64> = costs
        .iter()
        .map(|&c| {
            if c.is_finite() {
                (-(c - cmin) / (2.0 * s2.max(1e-300))).exp()
            } else {
                0.0
            }
        })
        .collect();
    let sum: f64 = w.iter().sum();
    w.into_iter().map(|v| v / sum).collect()
}

/// RMS error of the reported `value` under a mixture of conditional distributions, each node
/// (weight w_j, conditional mean mu_j, conditional std sigma_j):
/// sqrt(sum_j w_j (sigma_j^2 + (mu_j - value)^2)) for normalised weights. It is the law of
/// total variance (E[var | a] + var[E | a]) plus the squared offset of the reported value from
/// the mixture's mean: the std of the error of the number actually reported. Capped at 1 (the
/// whole range of rho).
pub fn mixture_rms(value: f64, nodes: &[(f64, f64, f64)]) -> f64 {
    let wsum: f64 = nodes.iter().map(|n| n.0).sum();
    if wsum <= 0.0 || !wsum.is_finite() {
        return 1.0;
    }
    let v: f64 = nodes
        .iter()
        .map(|&(w, m, s)| w * (s * s + (m - value).powi(2)))
        .sum::<f64>()
        / wsum;
    v.max(0.0).sqrt().min(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unseen_directions_are_unconstrained_not_certain() {
        // J^T J of rank 1 in 2 parameters: the second direction has no information.
        let jtj = DMatrix::from_row_slice(2, 2, &[4.0, 0.0, 0.0, 0.0]);
        let c = covariance(jtj);
        assert!(
            (c[(0, 0)] - 0.25).abs() < 1e-12 && c[(1, 1)] >= UNCONSTRAINED_VARIANCE * 0.99,
            "{c}"
        );
        let bad = DMatrix::from_row_slice(2, 2, &[f64::INFINITY, 0.0, 0.0, 1.0]);
        assert!(covariance(bad)[(1, 1)] >= UNCONSTRAINED_VARIANCE * 0.99);
        // A regular matrix: the plain inverse.
        let ok = DMatrix::from_row_slice(2, 2, &[2.0, 1.0, 1.0, 2.0]);
        let c = covariance(ok);
        assert!((c[(0, 0)] - 2.0 / 3.0).abs() < 1e-12 && (c[(0, 1)] + 1.0 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn rho_std_limits() {
        // Well determined: the delta method s_c / (2 rho).
        let s = rho_std(0.3, 1e-4);
        assert!((s - 1e-4 / 0.6).abs() < 1e-6, "{s}");
        // At rho = 0: sqrt(s_c).
        assert!((rho_std(0.0, 0.01) - 0.1).abs() < 1e-12);
        // Monotone in s_c and capped.
        assert!(rho_std(0.3, 0.02) > rho_std(0.3, 0.01));
        assert_eq!(rho_std(0.5, 100.0), 1.0);
    }

    #[test]
    fn quadrature_of_a_linear_gaussian_nuisance_is_its_exact_marginal() {
        // rho | a ~ N(v + b x, sc^2) with x = (ln a - ln a_map) / sigma_a and a quadratic cost
        // x^2 in units of s^2 = 1: the marginal std is sqrt(sc^2 + b^2), which the
        // quadrature on nodes every 0.5 std out to 3 std must reproduce (to the grid's error).
        let (v, b, sc) = (0.1, 0.03, 0.01);
        let xs: Vec<f64> = (-6..=6).map(|k| 0.5 * k as f64).collect();
        let w = profile_weights(&xs.iter().map(|x| x * x).collect::<Vec<_>>(), 1.0);
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        let nodes: Vec<(f64, f64, f64)> = xs
            .iter()
            .zip(&w)
            .map(|(x, w)| (*w, v + b * x, sc))
            .collect();
        let exact = (sc * sc + b * b).sqrt();
        let got = mixture_rms(v, &nodes);
        assert!((got - exact).abs() < 0.02 * exact, "{got} vs {exact}");
        // A reported value off the mixture's mean adds its offset in quadrature.
        let off = mixture_rms(v + 0.04, &nodes);
        assert!(
            (off - (exact * exact + 0.04f64.powi(2)).sqrt()).abs() < 0.02 * off,
            "{off}"
        );
        // A larger noise level widens the weights: a larger spread.
        let w2 = profile_weights(&xs.iter().map(|x| x * x).collect::<Vec<_>>(), 4.0);
        let nodes2: Vec<(f64, f64, f64)> = xs
            .iter()
            .zip(&w2)
            .map(|(x, w)| (*w, v + b * x, sc))
            .collect();
        assert!(mixture_rms(v, &nodes2) > got);
        // Non-finite costs carry no weight.
        let w3 = profile_weights(&[0.0, f64::NAN, 2.0], 1.0);
        assert_eq!(w3[1], 0.0);
        assert!((w3[0] / w3[2] - 1f64.exp()).abs() < 1e-12);
    }

    #[test]
    fn a_second_branch_of_equal_cost_widens_the_std() {
        // Two nodes of equal cost whose conditional means differ by 0.06 (two minima the data
        // cannot tell apart): the std of either reported value covers the other branch.
        let w = profile_weights(&[3.0, 3.0], 1.0);
        let nodes = [(w[0], 0.12, 0.02), (w[1], 0.06, 0.02)];
        let s = mixture_rms(0.12, &nodes);
        assert!(
            s >= (0.02f64.powi(2) + 0.5 * 0.06f64.powi(2)).sqrt() - 1e-12,
            "{s}"
        );
        assert!(2.0 * s > 0.06);
    }
}
