//! Levenberg-Marquardt on the objective's residuals, for the many small refits of the ambient
//! profile (fit/ambient.rs, `ambient_marginal`).
//!
//! The cost is a plain sum of squares (objective.rs: `cost = sum r^2`), so a Gauss-Newton step
//! uses its curvature directly. On the ill-conditioned valley along the eumelanin /
//! pheomelanin trade-off, L-BFGS with finite-difference gradients still lowers the cost by
//! tenths after 60 iterations; Levenberg-Marquardt reaches the bottom in a few steps, each
//! costing one forward-difference Jacobian (P + 1 residual evaluations, the price of one
//! L-BFGS gradient). The main fit keeps L-BFGS (solver.rs): its starts and answers are the
//! ones the regression suite was measured with.
//!
//! The steps are taken in the uncertainty vector q (knots as concentrations c = rho^2,
//! objective.rs `to_q`), not in the solver's u with rho = sin^2 u: sigma_a is linear in c, so
//! the residuals are nearly linear there, while in u a knot at rho = 0 sits where d r / d u
//! vanishes and Gauss-Newton only halves its distance each step. The bounds 0 <= c <= 1 are
//! kept by projection, an entry on a bound that the gradient pushes outward held fixed for the
//! step.
use crate::objective::{u_of, Objective};
use nalgebra::{DMatrix, DVector};

/// Step of the forward differences in q.
const H: f64 = 1e-7;
/// Convergence: the undamped Gauss-Newton step predicts a decrease below this (absolute, the
/// cost being in units of squared noise levels). Profile weights are exp(-cost / 2): a cost
/// off by 1e-6 moves a weight by 5e-7 of itself.
pub const COST_TOL: f64 = 1e-6;
/// Iteration cap of one run.
pub const MAX_ITERS: usize = 40;

/// Levenberg-Marquardt from the solver vector `p0` on `obj`'s residuals, stepping in q (module
/// doc); returns (params, cost, iterations) with params a solver vector again. Never returns a
/// cost above the start's.
pub fn levenberg_marquardt(
    obj: &Objective,
    p0: Vec<f64>,
    max_iters: usize,
) -> (Vec<f64>, f64, usize) {
    levenberg_marquardt_to(obj, p0, max_iters, COST_TOL)
}

/// [`levenberg_marquardt`] stopping once the undamped step predicts a decrease below `tol`
/// (absolute, in the cost's units of squared noise levels) instead of [`COST_TOL`].
pub fn levenberg_marquardt_to(
    obj: &Objective,
    p0: Vec<f64>,
    max_iters: usize,
    tol: f64,
) -> (Vec<f64>, f64, usize) {
    let c0 = obj.cost(&p0);
    let bounded = knot_mask(obj);
    let (q, _, iters) = minimise_to(
        |q| obj.residuals_q(q),
        obj.to_q(&p0),
        &bounded,
        max_iters,
        tol,
    );
    let p = to_p(&q, &bounded);
    let c = obj.cost(&p);
    if c.is_finite() && c <= c0 {
        (p, c, iters)
    } else {
        (p0, c0, iters)
    }
}

/// Levenberg-Marquardt on sum r(q)^2 from `q0`, the entries flagged in `bounded` kept in
/// [0, 1]; returns (q, cost, iterations). Damped normal equations
/// (J^T J + lambda diag(J^T J)) d = -J^T r over the free entries (Marquardt's scaling: the step
/// does not depend on the units of each entry), lambda divided by 3 on an accepted step and
/// multiplied by 4 on a rejected one; it stops when the undamped step predicts a decrease
/// below [`COST_TOL`], no damping lowers the cost, or after `max_iters` iterations.
pub fn minimise(
    residuals: impl Fn(&[f64]) -> Vec<f64>,
    q0: Vec<f64>,
    bounded: &[bool],
    max_iters: usize,
) -> (Vec<f64>, f64, usize) {
    minimise_to(residuals, q0, bounded, max_iters, COST_TOL)
}

/// [`minimise`] with the stopping tolerance `tol` in place of [`COST_TOL`].
pub fn minimise_to(
    residuals: impl Fn(&[f64]) -> Vec<f64>,
    q0: Vec<f64>,
    bounded: &[bool],
    max_iters: usize,
    tol: f64,
) -> (Vec<f64>, f64, usize) {
    let mut q = q0;
    for (v, &b) in q.iter_mut().zip(bounded) {
        if b {
            *v = v.clamp(0.0, 1.0);
        }
    }
    let mut r = DVector::from_vec(residuals(&q));
    let mut cost = r.norm_squared();
    if !cost.is_finite() {
        return (q, cost, 0);
    }
    let m = q.len();
    let mut lambda = 1e-3;
    let mut iters = 0;
    while iters < max_iters {
        iters += 1;
        let jac = jacobian(&residuals, &q, &r, bounded);
        let jtj_all = jac.transpose() * &jac;
        let g_all = jac.transpose() * &r;
        // Entries on a bound whose descent direction leaves the box stay there this step.
        let free: Vec<usize> = (0..m)
            .filter(|&i| {
                !bounded[i] || !((q[i] <= 0.0 && g_all[i] > 0.0) || (q[i] >= 1.0 && g_all[i] < 0.0))
            })
            .collect();
        if free.is_empty() {
            break;
        }
        let jtj = jtj_all.select_rows(&free).select_columns(&free);
        let g = g_all.select_rows(&free);
        // The undamped step's predicted decrease g^T (J^T J)^-1 g: below the tolerance the
        // bottom is reached (a small gain of a heavily damped step is not).
        if damped_solve(&jtj, &g, 1e-12).is_some_and(|d| d.dot(&g) < tol) {
            break;
        }
        let mut accepted = false;
        while lambda < 1e12 {
            let Some(step) = damped_solve(&jtj, &g, lambda) else {
                lambda *= 4.0;
                continue;
            };
            let mut trial = q.clone();
            for (k, &i) in free.iter().enumerate() {
                trial[i] -= step[k];
                if bounded[i] {
                    trial[i] = trial[i].clamp(0.0, 1.0);
                }
            }
            let rt = DVector::from_vec(residuals(&trial));
            let ct = rt.norm_squared();
            if ct.is_finite() && ct < cost {
                q = trial;
                r = rt;
                cost = ct;
                lambda = (lambda / 3.0).max(1e-9);
                accepted = true;
                break;
            }
            lambda *= 4.0;
        }
        if !accepted {
            break;
        }
    }
    (q, cost, iters)
}

/// Which entries of q are knot concentrations (bounded to [0, 1]).
fn knot_mask(obj: &Objective) -> Vec<bool> {
    let l = &obj.layout;
    let mut mask = vec![false; l.len];
    for r in 0..l.regions {
        for pheo in [false, true] {
            for k in 0..l.knots {
                mask[l.knot(r, pheo, k)] = true;
            }
        }
    }
    mask
}

/// The solver vector of q (the inverse of objective.rs `to_q` on [0, pi/2] for the knots).
fn to_p(q: &[f64], bounded: &[bool]) -> Vec<f64> {
    q.iter()
        .zip(bounded)
        .map(|(&v, &b)| if b { u_of(v.max(0.0).sqrt()) } else { v })
        .collect()
}

/// (A + lambda diag(A)) x = g by Cholesky; diagonal entries floored so that an entry the data
/// do not see (an all-zero column of J) still gets a finite, damped step.
fn damped_solve(a: &DMatrix<f64>, g: &DVector<f64>, lambda: f64) -> Option<DVector<f64>> {
    let top = a.diagonal().iter().fold(0.0f64, |x, &y| x.max(y));
    let floor = (top * 1e-12).max(1e-300);
    let mut d = a.clone();
    for i in 0..d.nrows() {
        d[(i, i)] += lambda * a[(i, i)].max(floor);
    }
    d.cholesky().map(|ch| ch.solve(g))
}

/// Forward-difference Jacobian dr/dq at `q` with residuals `r0`; a bounded entry at its upper
/// bound differences backward (the lower bound's forward difference stays inside).
fn jacobian(
    residuals: &impl Fn(&[f64]) -> Vec<f64>,
    q: &[f64],
    r0: &DVector<f64>,
    bounded: &[bool],
) -> DMatrix<f64> {
    let n = r0.len();
    let mut jac = DMatrix::<f64>::zeros(n, q.len());
    let mut x = q.to_vec();
    for i in 0..q.len() {
        let h = if bounded[i] && q[i] + H > 1.0 { -H } else { H };
        x[i] = q[i] + h;
        let a = residuals(&x);
        x[i] = q[i];
        for k in 0..n.min(a.len()) {
            jac[(k, i)] = (a[k] - r0[k]) / h;
        }
    }
    jac
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rosenbrock_reaches_its_minimum() {
        // r = (10 (y - x^2), 1 - x): the curved valley L-BFGS crawls along; minimum (1, 1) at
        // cost 0, reached to the tolerance on the cost.
        let res = |q: &[f64]| vec![10.0 * (q[1] - q[0] * q[0]), 1.0 - q[0]];
        let (q, c, it) = minimise(res, vec![-1.2, 1.0], &[false, false], 100);
        assert!(
            c < COST_TOL && (q[0] - 1.0).abs() < 1e-3 && (q[1] - 1.0).abs() < 1e-3,
            "{q:?} {c} {it}"
        );
    }

    #[test]
    fn a_minimum_beyond_a_bound_stops_on_the_bound() {
        // r = (q0 + 0.3, q1 - 0.4) with q0 in [0, 1]: the unconstrained minimum q0 = -0.3 is
        // outside, so q0 ends at 0 exactly and q1 is unaffected.
        let res = |q: &[f64]| vec![q[0] + 0.3, q[1] - 0.4];
        let (q, c, _) = minimise(res, vec![0.5, 0.0], &[true, false], 50);
        assert_eq!(q[0], 0.0);
        assert!(
            (q[1] - 0.4).abs() < 1e-3 && c - 0.09 < COST_TOL && c >= 0.09,
            "{q:?} {c}"
        );
        // The upper bound alike.
        let res = |q: &[f64]| vec![q[0] - 1.7];
        let (q, _, _) = minimise(res, vec![0.2], &[true], 50);
        assert_eq!(q[0], 1.0);
    }

    #[test]
    fn a_non_finite_start_is_returned_unchanged() {
        let res = |q: &[f64]| vec![f64::NAN * q[0]];
        let (q, c, it) = minimise(res, vec![0.3], &[false], 10);
        assert_eq!((q[0], it), (0.3, 0));
        assert!(!c.is_finite());
    }
}
