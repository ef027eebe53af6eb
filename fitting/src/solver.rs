//! The optimiser: argmin's L-BFGS on an unconstrained reparametrisation, from good starts.
//!
//! argmin 0.11 has no box-constrained gradient solver, so the bounds rho in [0, 1] are built into
//! the map rho = sin^2(u) (objective.rs): smooth, periodic, never saturating (a sigmoid saturated
//! on L-BFGS's first, unscaled step in a trial). Its slope vanishes at rho = 0, and so does the
//! slope of sigma_a (which is quadratic in rho), so a fit started at rho = 0 would never leave
//! it: starts are floored at rho = [`START_FLOOR`].
//!
//! Starts: the absorption inverse of the observed colour. For each t-bin and channel, the 1-D
//! response table is inverted for the sigma_a that makes the observed mean at the start exposure
//! (bisection: the response falls monotonically with sigma_a), then `melanin_from_sigma_a` gives
//! (rho_e, rho_p), and each knot takes the hat-weighted mean of the bins around it. With exposure
//! "auto" the exposure is not known, so a few exposures spanning the feasible range are tried, and
//! the best start of each is run besides the best overall. Because eumelanin and pheomelanin trade
//! off (both darken, with different hues), a second start with more pheomelanin guards against the
//! local minimum on the other side. Everything is deterministic: the finite-difference gradient is
//! evaluated in a fixed order, and the optional random starts ([`FitOptions`], `melanin fit
//! --starts N --seed S`) come from a seeded generator, so the same seed gives the
//! same fit. By default there are none.
//!
//! Random starts (`--starts N`; tests/fit_starts.rs checks that 20 of them agree): each draws every
//! knot's rho_e and rho_p uniformly in [[`START_FLOOR`], [`RANDOM_RHO_MAX`]] and, for the fitted
//! nuisance parameters, a base of the deterministic ones (exposure candidate, ambient, R scale)
//! with a log-uniform factor in [1/3, 3] on the exposure and the ambient; each runs L-BFGS to
//! convergence on its own. The answer is the best of all starts (deterministic and random); every
//! random start's end point is kept ([`Solution::random`]) so that their agreement can
//! be checked and reported.
use crate::objective::{curve, knot_ts, Objective, Physical};
use argmin::core::{CostFunction, Error, Executor, Gradient, State};
use argmin::solver::linesearch::MoreThuenteLineSearch;
use argmin::solver::quasinewton::LBFGS;
use melanin_physics::absorption::melanin_from_sigma_a;

/// Lowest start value of rho (see the module doc: rho = 0 is a stationary point of the map).
pub const START_FLOOR: f64 = 0.03;
/// Iteration cap of one L-BFGS run.
pub const MAX_ITERS: u64 = 120;

/// Upper end of the random start draws of rho.
pub const RANDOM_RHO_MAX: f64 = 0.7;

/// Options of the optimiser (default: the deterministic starts only).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FitOptions {
    /// Extra random starts, each run to convergence (0 = none).
    pub random_starts: usize,
    /// Seed of the random starts.
    pub seed: u64,
}

/// The best solution found.
#[derive(Clone, Debug)]
pub struct Solution {
    pub params: Vec<f64>,
    pub cost: f64,
    /// L-BFGS iterations summed over all starts.
    pub iterations: u64,
    pub starts: usize,
    /// End point and cost of every random start, in draw order.
    pub random: Vec<(Vec<f64>, f64)>,
}

struct Problem<'o, 'a> {
    obj: &'o Objective<'a>,
}

impl CostFunction for Problem<'_, '_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, p: &Self::Param) -> Result<f64, Error> {
        Ok(self.obj.cost(p))
    }
}

impl Gradient for Problem<'_, '_> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;
    /// Forward differences: the cost is a few hundred table lookups, so a gradient costs P + 1
    /// of them; the tables are C1 (Catmull-Rom), so the differences are smooth, and a step of
    /// 1e-7 in u (rho changes by < 1e-7) leaves an error far below L-BFGS's tolerance.
    fn gradient(&self, p: &Self::Param) -> Result<Vec<f64>, Error> {
        let h = 1e-7;
        let c0 = self.obj.cost(p);
        let mut g = vec![0.0; p.len()];
        let mut q = p.clone();
        for i in 0..p.len() {
            q[i] = p[i] + h;
            g[i] = (self.obj.cost(&q) - c0) / h;
            q[i] = p[i];
        }
        Ok(g)
    }
}

/// One L-BFGS run from `p0` of at most `max_iters` iterations; returns (params, cost,
/// iterations). A failed run returns the start.
pub fn lbfgs(obj: &Objective, p0: Vec<f64>, max_iters: u64) -> (Vec<f64>, f64, u64) {
    let c0 = obj.cost(&p0);
    let run = || -> Result<(Vec<f64>, f64, u64), Error> {
        let ls = MoreThuenteLineSearch::new();
        let solver = LBFGS::new(ls, 8)
            .with_tolerance_grad(1e-7)?
            .with_tolerance_cost(1e-12)?;
        let res = Executor::new(Problem { obj }, solver)
            .configure(|s| s.param(p0.clone()).max_iters(max_iters))
            .run()?;
        let st = res.state();
        let p = st.get_best_param().cloned().unwrap_or_else(|| p0.clone());
        Ok((p, st.get_best_cost(), st.get_iter()))
    };
    let r = run();
    match &r {
        Ok((_, c, it)) => log::debug!("lbfgs: cost {c0} -> {c} in {it} iterations"),
        Err(e) => log::debug!("lbfgs: {e}"),
    }
    match r {
        Ok((p, c, it)) if c.is_finite() && c <= c0 => (p, c, it),
        _ => (p0, c0, 0),
    }
}

/// L-BFGS to convergence, restarted (fresh curvature memory) from where it stopped while a
/// restart still lowers the cost by more than 1e-9 relative, at most [`RESTARTS`] times. A
/// start far out on a plateau (black hair, rho near 1) can end a run early with a line search
/// that finds no decrease along a stale quasi-Newton direction; a restart goes downhill again.
pub fn lbfgs_restarted(obj: &Objective, p0: Vec<f64>, max_iters: u64) -> (Vec<f64>, f64, u64) {
    let (mut p, mut c, mut iters) = lbfgs(obj, p0, max_iters);
    for _ in 0..RESTARTS {
        let (q, d, it) = lbfgs(obj, p.clone(), max_iters);
        iters += it;
        let better = d < c - 1e-9 * c.abs().max(1e-300);
        if d <= c {
            p = q;
            c = d;
        }
        if !better {
            break;
        }
    }
    (p, c, iters)
}
/// Restarts of [`lbfgs_restarted`].
pub const RESTARTS: usize = 4;

/// The start for given exposure / ambient / depth: the absorption inverse per bin, spread to
/// the knots. `pheo_boost` raises every rho_p start to at least that value (second start).
pub fn inversion_start(obj: &Objective, base: &Physical, pheo_boost: f64) -> Physical {
    let l = &obj.layout;
    let ts = knot_ts(l.knots);
    let mut ph = base.clone();
    for r in 0..l.regions {
        // Per observation of the region: (t, rho_e, rho_p).
        let mut est: Vec<(f64, f64, f64)> = Vec::new();
        for (i, o) in obj.obs.iter().enumerate().filter(|(_, o)| o.region == r) {
            let dw = obj.weights(base, i);
            let s = [0, 1, 2].map(|c| {
                invert(
                    |x| obj.response(&o.light, o.r_lobe, &dw, base, x),
                    o.mean[c] / base.exposure[c],
                )
            });
            let m = melanin_from_sigma_a(s).melanin;
            est.push((
                o.t,
                m.eumelanin.clamp(0.0, 1.0),
                m.pheomelanin.clamp(0.0, 1.0),
            ));
        }
        for (k, &tk) in ts.iter().enumerate() {
            let h = if l.knots > 1 {
                1.0 / (l.knots - 1) as f64
            } else {
                2.0
            };
            let (mut we, mut se, mut sp) = (0.0, 0.0, 0.0);
            for &(t, e, p) in &est {
                let w = (1.0 - (t - tk).abs() / h).max(0.0);
                we += w;
                se += w * e;
                sp += w * p;
            }
            let (e, p) = if we > 0.0 {
                (se / we, sp / we)
            } else {
                // Knot beyond the observed t-range: the nearest observation.
                est.iter()
                    .min_by(|a, b| (a.0 - tk).abs().total_cmp(&(b.0 - tk).abs()))
                    .map(|x| (x.1, x.2))
                    .unwrap_or((0.2, 0.1))
            };
            // rho = 1 is a stationary point of the sin^2 map too: keep starts inside.
            ph.rho_e[r][k] = e.clamp(START_FLOOR, 0.9);
            ph.rho_p[r][k] = p.max(pheo_boost).clamp(START_FLOOR, 0.9);
        }
    }
    ph
}

/// sigma_a in [0, SIGMA_MAX] with f(sigma_a) = target for a decreasing f, by bisection in
/// ln(1 + sigma_a); the end values when the target is out of reach.
pub fn invert(f: impl Fn(f64) -> f64, target: f64) -> f64 {
    let smax = crate::surrogate::SIGMA_MAX;
    if target >= f(0.0) {
        return 0.0;
    }
    if target <= f(smax) {
        return smax;
    }
    let (mut lo, mut hi) = (0.0f64, smax.ln_1p());
    for _ in 0..50 {
        let mid = 0.5 * (lo + hi);
        if f(mid.exp_m1()) > target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (0.5 * (lo + hi)).exp_m1()
}

/// Fits from the starts described in the module doc; `base` holds the start exposure, ambient
/// and depth. With `obj.layout.exposure` set, exposure candidates are tried as well. `quick`
/// (the light search) runs only the two best starts, with fewer iterations.
pub fn solve(obj: &Objective, base: &Physical, quick: bool) -> Solution {
    solve_with(obj, base, quick, FitOptions::default())
}

/// [`solve`] with options: `opts.random_starts` seeded random starts besides the deterministic
/// ones (module doc).
pub fn solve_with(obj: &Objective, base: &Physical, quick: bool, opts: FitOptions) -> Solution {
    let bases = start_bases(obj, base);
    let scored = ranked_starts(obj, &bases);
    let scored = with_each_exposure(obj, scored, if quick { 2 } else { 4 }, !quick);
    // Two stages: a short run from each start, then the best one to convergence.
    let short = if quick { 40 } else { 50 };
    let n = scored.len();
    let mut best: Option<(Vec<f64>, f64)> = None;
    let mut iters = 0;
    for (_, p0) in scored {
        let (p, c, it) = lbfgs(obj, p0, short);
        iters += it;
        if best.as_ref().is_none_or(|b| c < b.1) {
            best = Some((p, c));
        }
    }
    let (mut params, mut cost) = best.expect("at least one start");
    if !quick {
        let (p, c, it) = lbfgs(obj, params.clone(), MAX_ITERS);
        iters += it;
        if c <= cost {
            params = p;
            cost = c;
        }
    }
    let mut random = Vec::with_capacity(opts.random_starts);
    for i in 0..opts.random_starts {
        let p0 = obj.encode(&random_start(obj, &bases, opts.seed, i as u64));
        let (p, c, it) = lbfgs_restarted(obj, p0, MAX_ITERS);
        iters += it;
        if c < cost {
            params = p.clone();
            cost = c;
        }
        random.push((p, c));
    }
    Solution {
        params,
        cost,
        iterations: iters,
        starts: n + opts.random_starts,
        random,
    }
}

/// The start bases of [`solve_with`]: `base` with the exposure candidates when the exposure is
/// fitted, a low and a high ambient when it is fitted, a weaker R lobe when that is fitted.
pub fn start_bases(obj: &Objective, base: &Physical) -> Vec<Physical> {
    let mut bases = vec![base.clone()];
    if obj.layout.exposure.is_some() {
        bases = exposure_candidates(obj, base);
    }
    if obj.layout.ambient.is_some() {
        // The ambient level trades off against darkness too: start from a low and a high one.
        bases = bases
            .iter()
            .flat_map(|b| {
                [0.3, 3.0].map(|f| Physical {
                    ambient: b.ambient * f,
                    ..b.clone()
                })
            })
            .collect();
    }
    if obj.layout.specular.is_some() {
        // A dark observation below the model's R-lobe floor would invert to black hair, on the
        // plateau where nothing depends on melanin: also start with a weaker R lobe.
        bases = bases
            .iter()
            .flat_map(|b| {
                [1.0, 0.8].map(|k| Physical {
                    specular: k,
                    ..b.clone()
                })
            })
            .collect();
    }
    bases
}

/// The starts of [`solve_with`] on `bases` (module doc), with their cost, lowest first.
pub fn ranked_starts(obj: &Objective, bases: &[Physical]) -> Vec<(f64, Vec<f64>)> {
    let mut starts: Vec<Vec<f64>> = Vec::new();
    for b in bases {
        for boost in [0.0, 0.3] {
            starts.push(obj.encode(&inversion_start(obj, b, boost)));
        }
        // A coarse grid of constant curves: the objective has local minima along the
        // eumelanin / pheomelanin trade-off and a plateau for black hair.
        for e in [0.05, 0.15, 0.3, 0.5] {
            for p in [0.05, 0.2, 0.4] {
                let mut ph = b.clone();
                for r in 0..obj.layout.regions {
                    ph.rho_e[r] = vec![e; obj.layout.knots];
                    ph.rho_p[r] = vec![p; obj.layout.knots];
                }
                starts.push(obj.encode(&ph));
            }
        }
    }
    // The most promising starts (cost at the start) first: the callers keep a few to bound the
    // time.
    let mut scored: Vec<(f64, Vec<f64>)> = starts.into_iter().map(|p| (obj.cost(&p), p)).collect();
    scored.sort_by(|a, b| a.0.total_cmp(&b.0));
    scored
}

/// The first `keep` of `scored` (lowest start cost first) and, with `each_exposure` where the
/// exposure is fitted, the best start of every exposure candidate not among them: the lowest
/// start costs can all lie in one basin of the exposure-darkness trade-off (a dim exposure with
/// near-white hair against the true exposure with brown hair), which the short runs do not
/// leave.
fn with_each_exposure(
    obj: &Objective,
    scored: Vec<(f64, Vec<f64>)>,
    keep: usize,
    each_exposure: bool,
) -> Vec<(f64, Vec<f64>)> {
    let Some(ei) = obj.layout.exposure.filter(|_| each_exposure) else {
        return scored.into_iter().take(keep).collect();
    };
    let mut out: Vec<(f64, Vec<f64>)> = Vec::new();
    for (i, (c, p)) in scored.into_iter().enumerate() {
        let new_exposure = out.iter().all(|(_, q)| q[ei].to_bits() != p[ei].to_bits());
        if i < keep || new_exposure {
            out.push((c, p));
        }
    }
    out
}

/// Random start `index` under `seed` (module doc).
fn random_start(obj: &Objective, bases: &[Physical], seed: u64, index: u64) -> Physical {
    let mut rng = melanin_render::generate::Rng::for_item(seed, index);
    let b = &bases[((rng.next_f64() * bases.len() as f64) as usize).min(bases.len() - 1)];
    let mut ph = b.clone();
    let l = &obj.layout;
    let mut draw = || START_FLOOR + (RANDOM_RHO_MAX - START_FLOOR) * rng.next_f64();
    for r in 0..l.regions {
        for k in 0..l.knots {
            ph.rho_e[r][k] = draw();
            ph.rho_p[r][k] = draw();
        }
    }
    let mut factor = || (3.0f64.ln() * (2.0 * rng.next_f64() - 1.0)).exp();
    if l.exposure.is_some() {
        let f = factor();
        ph.exposure = ph.exposure.map(|x| x * f);
    }
    if l.ambient.is_some() {
        ph.ambient *= factor();
    }
    ph
}

/// Exposures spanning the feasible range for exposure "auto": the lowest X that lets the
/// brightest bin be made at sigma_a = 0, up to the highest that still lets the darkest bin be
/// made by the sigma_a-independent part (the R lobe), log-spaced.
fn exposure_candidates(obj: &Objective, base: &Physical) -> Vec<Physical> {
    let smax = crate::surrogate::SIGMA_MAX;
    let (mut lo, mut hi) = (0.0f64, f64::INFINITY);
    for (i, o) in obj.obs.iter().enumerate() {
        let dw = obj.weights(base, i);
        let f0 = obj.response(&o.light, o.r_lobe, &dw, base, 0.0);
        let finf = obj.response(&o.light, o.r_lobe, &dw, base, smax);
        for c in 0..3 {
            if f0 > 0.0 {
                lo = lo.max(o.mean[c] / f0);
            }
            if finf > 0.0 {
                hi = hi.min(o.mean[c] / finf);
            }
        }
    }
    if lo.is_nan() || lo <= 0.0 || !hi.is_finite() || hi <= lo {
        // Inconsistent bounds (e.g. no R lobe at all): a decade around the middle guess.
        let mid = if lo > 0.0 { lo * 3.0 } else { 1.0 };
        lo = mid / 3.0;
        hi = mid * 3.0;
    }
    let n = 6;
    (0..n)
        .map(|i| {
            let x = (lo.ln() + (hi.ln() - lo.ln()) * (i as f64 + 0.5) / n as f64).exp();
            Physical {
                exposure: [x; 3],
                ..base.clone()
            }
        })
        .collect()
}

/// rho of region r at t for a solution (used by reports).
pub fn rho_at(ph: &Physical, r: usize, t: f64) -> (f64, f64) {
    (curve(&ph.rho_e[r], t), curve(&ph.rho_p[r], t))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn invert_finds_the_root_and_the_ends() {
        let f = |s: f64| 0.02 + 0.3 * (-s).exp();
        let s = invert(f, f(1.7));
        assert!((s - 1.7).abs() < 1e-9, "{s}");
        assert_eq!(invert(f, 1.0), 0.0);
        assert_eq!(invert(f, 0.0), crate::surrogate::SIGMA_MAX);
    }
}
