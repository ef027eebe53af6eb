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
//! Dark hair is the honest case (DESIGN.md section 6): there the body colour hardly changes with
//! rho_e, so the column of J for rho_e is small and its std large; nothing is hidden.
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
        let (lo, hi) = if is_knot && q0[i] < h { (q0[i], q0[i] + h) } else { (q0[i] - h, q0[i] + h) };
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
    let s2 = if dof >= 1.0 { (rss / dof).max(1.0) } else { 1.0 };
    let jtj = jac.transpose() * &jac;
    let cov = covariance(jtj);
    let std_q = (0..m).map(|i| (cov[(i, i)].max(0.0) * s2).sqrt()).collect();
    Uncertainty { std_q, noise: s2.sqrt(), rss, n_data }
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
    let inv_l = eig.eigenvalues.map(|l| if l > floor { 1.0 / l } else { UNCONSTRAINED_VARIANCE });
    &eig.eigenvectors * DMatrix::from_diagonal(&inv_l) * eig.eigenvectors.transpose()
}

/// The std of rho from rho and the std of c = rho^2 (module doc), capped at 1 (the whole range).
pub fn rho_std(rho: f64, std_c: f64) -> f64 {
    let c = rho * rho;
    let up = (c + std_c).sqrt() - rho;
    let down = rho - (c - std_c).max(0.0).sqrt();
    up.max(down).min(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unseen_directions_are_unconstrained_not_certain() {
        // J^T J of rank 1 in 2 parameters: the second direction has no information.
        let jtj = DMatrix::from_row_slice(2, 2, &[4.0, 0.0, 0.0, 0.0]);
        let c = covariance(jtj);
        assert!((c[(0, 0)] - 0.25).abs() < 1e-12 && c[(1, 1)] >= UNCONSTRAINED_VARIANCE * 0.99, "{c}");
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
}
