//! The ambient level's profile: the fit redone with the ambient held on a grid of ln(W / E)
//! around the optimum, weighted by its profile posterior, for the melanin's std with the ambient
//! integrated out.
use crate::least_squares::{levenberg_marquardt, MAX_ITERS as LM_ITERS};
use crate::objective::{Layout, Objective, Observation, Physical, AMBIENT_PRIOR};
use crate::solver::{ranked_starts, start_bases};
use crate::uncertainty::{gauss_newton, mixture_rms, profile_weights, rho_std};

/// Nodes of the ambient quadrature on each side of the optimum, and their spacing in units of
/// the Gauss-Newton std of ln(W / E): out to 3 std (the span of a Gaussian's weight to 0.3%).
/// One std apart: the trapezoid rule on an even grid integrates a smooth profile spectrally
/// (for a Gaussian at spacing 1 std its relative error is about 2 exp(-2 pi^2) = 5e-9), so a
/// finer grid adds fits, not accuracy; a jump between branches is located to half a step
/// either way.
pub const AMBIENT_NODES: usize = 3;
pub const AMBIENT_STEP: f64 = 1.0;
/// Levenberg-Marquardt iterations of a start's short run at a node (see [`ambient_marginal`]).
pub const BRANCH_ITERS: usize = 6;
/// A start's short run is continued while its cost is within this many noise levels s^2 of
/// the warm branch's.
pub const BRANCH_MARGIN: f64 = 1.0;
/// While the outermost node still weighs more than this (relative to the best), up to
/// [`AMBIENT_NODES`] more nodes on that side: the profile is wider than the linearisation said.
pub const AMBIENT_TAIL: f64 = 0.01;

/// One node of the ambient quadrature: the fit with the ambient held at `log_ambient`.
#[derive(Clone, Debug)]
pub struct AmbientNode {
    pub log_ambient: f64,
    /// Its cost, the ambient's prior term included (comparable with the free fit's).
    pub cost: f64,
    /// -2 ln of its profile posterior up to a constant: the data part of the cost over the
    /// noise level s^2 plus the priors' part (the priors are not noise: they are not scaled).
    pub log_post: f64,
    pub rho_e: Vec<Vec<f64>>,
    pub rho_p: Vec<Vec<f64>>,
    /// Conditional (ambient fixed) Gauss-Newton std of rho at the knots.
    pub std_e: Vec<Vec<f64>>,
    pub std_p: Vec<Vec<f64>>,
    /// Everything the node's fit found (exposure, R scale, depth with the held ambient).
    pub physical: Physical,
}

/// The ambient's profile: the nodes and their weights.
#[derive(Clone, Debug)]
pub struct AmbientMarginal {
    pub nodes: Vec<AmbientNode>,
    pub weights: Vec<f64>,
    /// A node whose cost is below the free fit's, as a parameter vector of the free fit's
    /// layout, and its cost.
    pub better: Option<(Vec<f64>, f64)>,
    /// The noise level s^2 that scaled the data part of the weights.
    pub s2: f64,
}

impl AmbientMarginal {
    /// RMS error of a reported rho over the nodes (uncertainty.rs [`mixture_rms`]); `at` gives
    /// a node's conditional (mean, std) of that knot.
    pub fn rho_rms(&self, value: f64, at: impl Fn(&AmbientNode) -> (f64, f64)) -> f64 {
        let v: Vec<(f64, f64, f64)> = self
            .nodes
            .iter()
            .zip(&self.weights)
            .map(|(n, &w)| {
                let (m, s) = at(n);
                (w, m, s)
            })
            .collect();
        mixture_rms(value, &v)
    }
    /// The nodes within 2 std of the best (-2 ln posterior within 4, as for light "auto"): their
    /// lowest and highest ambient level, and per region the range of its knots' rho there,
    /// [rho_e min, rho_e max, rho_p min, rho_p max].
    pub fn plausible(&self) -> (f64, f64, Vec<[f64; 4]>) {
        let cmin = self
            .nodes
            .iter()
            .map(|n| n.log_post)
            .fold(f64::INFINITY, f64::min);
        let near: Vec<&AmbientNode> = self
            .nodes
            .iter()
            .filter(|n| n.log_post - cmin < 4.0)
            .collect();
        let lo = near
            .iter()
            .map(|n| n.log_ambient)
            .fold(f64::INFINITY, f64::min)
            .exp();
        let hi = near
            .iter()
            .map(|n| n.log_ambient)
            .fold(f64::NEG_INFINITY, f64::max)
            .exp();
        let regions = self.nodes.first().map(|n| n.rho_e.len()).unwrap_or(0);
        let per = (0..regions)
            .map(|r| {
                let mut v = [
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                ];
                for n in &near {
                    for (&e, &p) in n.rho_e[r].iter().zip(&n.rho_p[r]) {
                        v = [v[0].min(e), v[1].max(e), v[2].min(p), v[3].max(p)];
                    }
                }
                v
            })
            .collect();
        (lo, hi, per)
    }

    /// RMS of ln(ambient) about the reported level over the nodes.
    pub fn log_ambient_rms(&self, ambient: f64) -> f64 {
        let la = ambient.max(1e-300).ln();
        self.nodes
            .iter()
            .zip(&self.weights)
            .map(|(n, w)| w * (n.log_ambient - la).powi(2))
            .sum::<f64>()
            .sqrt()
    }
}

/// The melanin's uncertainty with the ambient level integrated out over its profile instead
/// of linearised at the optimum.
///
/// Why: a swatch under one light shows three colour numbers for rho_e, rho_p, the R scale and the
/// ambient (docs/reference.md, "Ambient" of the fitter), so the ambient is set by its prior (a factor
/// 10 at 1 std), and over a factor 10 its effect is far from linear: it adds light in proportion to
/// W / E, so at a low level d(pixel) / d ln(W / E) is small and the Gauss-Newton covariance
/// at the optimum sees little of what a level at +1 std would do to the melanin. Worse, the
/// fit at a fixed level can jump between the eumelanin and pheomelanin sides of their
/// trade-off (two minima of nearly equal cost), which no local covariance sees. Here, on a
/// grid of ln(W / E) around the optimum (every [`AMBIENT_STEP`] of its Gauss-Newton std, out to
/// [`AMBIENT_NODES`] steps each side and further while the profile is still high), the fit is
/// redone with the ambient held by Levenberg-Marquardt (least_squares.rs: the node fits are
/// small least-squares problems it solves in a few steps) from a warm start at the
/// neighbouring node and from the solver's two best deterministic starts, its cost gives the node's profile
/// weight exp(-(dC_data / s^2 + dC_prior) / 2) (the data residuals in units of the noise level
/// s, as in [`gauss_newton`]; the priors as they are: they are beliefs, not noise), and its
/// conditional Gauss-Newton std the spread within the node. The profile, not a Laplace
/// marginal (which would also weigh each node by its conditional volume det(cov)^1/2): the
/// profile does not depend on the parametrisation of rho, the volume does (rho, c = rho^2 or
/// u give different determinants).
pub fn ambient_marginal(
    obj: &Objective,
    obs: &[Observation],
    base: &Physical,
    p_free: &[f64],
    cost_free: f64,
    s2: f64,
    log_std: f64,
) -> AmbientMarginal {
    let l = &obj.layout;
    let cl = Layout::new(
        l.regions,
        l.knots,
        l.exposure.is_some(),
        false,
        l.specular.is_some(),
        l.depth.is_some(),
    )
    .with_environment_of(l);
    let ph_free = obj.physical(p_free);
    let la0 = ph_free.ambient.max(1e-300).ln();
    let prior = |la: f64| ((la - AMBIENT_PRIOR.0.ln()) / AMBIENT_PRIOR.1).powi(2);
    // The ambient's Gauss-Newton std is at most the prior's times the noise level; a zero or
    // non-finite one (which the prior forbids) falls back to the prior's.
    let sd = if log_std.is_finite() && log_std > 0.0 {
        log_std
    } else {
        AMBIENT_PRIOR.1
    };
    let node = |la: f64, warm: &Physical| -> (AmbientNode, Physical) {
        let a = la.exp();
        let mut c = Objective::new(
            obs.to_vec(),
            obj.tables,
            cl.clone(),
            obj.exposure,
            obj.depth_fixed,
            a,
            obj.specular_fixed,
        );
        c.env_fixed = obj.env_fixed;
        c.set_depth_scales(obj.depth_scale.clone());
        let with_a = |ph: &Physical| {
            c.physical(&c.encode(&Physical {
                ambient: a,
                ..ph.clone()
            }))
        };
        // The warm start follows the branch it is on. The solver's two best deterministic starts
        // find the other side of the eumelanin / pheomelanin trade-off where the fit jumps
        // there: a short run each, continued to convergence only while it is within
        // [`BRANCH_MARGIN`] of the warm branch (a start still far above after a few
        // Gauss-Newton steps is in no valley that could win).
        let (pw, cw, _) = levenberg_marquardt(&c, c.encode(&with_a(warm)), LM_ITERS);
        let mut best = (pw, cw);
        let starts = ranked_starts(&c, &start_bases(&c, &with_a(base)));
        for (_, s0) in starts.into_iter().take(2) {
            let (mut pq, mut cq, it) = levenberg_marquardt(&c, s0, BRANCH_ITERS);
            if it >= BRANCH_ITERS && cq < best.1 + BRANCH_MARGIN * s2 {
                (pq, cq, _) = levenberg_marquardt(&c, pq, LM_ITERS);
            }
            if cq < best.1 {
                best = (pq, cq);
            }
        }
        let (p, cost) = best;
        let ph = c.physical(&p);
        let unc = gauss_newton(&c, &p);
        let std = |pheo: bool| -> Vec<Vec<f64>> {
            (0..l.regions)
                .map(|r| {
                    (0..l.knots)
                        .map(|k| {
                            let rho = if pheo { ph.rho_p[r][k] } else { ph.rho_e[r][k] };
                            rho_std(rho, unc.std_q[cl.knot(r, pheo, k)])
                        })
                        .collect()
                })
                .collect()
        };
        let r = c.residuals(&p);
        let nd = c.n_data().min(r.len());
        let data: f64 = r[..nd].iter().map(|v| v * v).sum();
        let log_post = data / s2.max(1e-300) + (cost - data) + prior(la);
        let n = AmbientNode {
            log_ambient: la,
            cost: cost + prior(la),
            log_post,
            rho_e: ph.rho_e.clone(),
            rho_p: ph.rho_p.clone(),
            std_e: std(false),
            std_p: std(true),
            physical: ph.clone(),
        };
        (n, ph)
    };
    // The centre is the free fit itself (its conditional optimum is where it stands).
    let (centre, _) = node(la0, &ph_free);
    // The two sides in parallel, each warm-started outward from the free fit; a side's tail
    // test compares with the centre and its own nodes (the same answer on any thread count).
    let sweep = |side: f64| -> Vec<AmbientNode> {
        let mut out: Vec<AmbientNode> = Vec::new();
        let mut warm = ph_free.clone();
        let mut pmin = centre.log_post;
        for k in 1..=2 * AMBIENT_NODES {
            let la = la0 + side * k as f64 * AMBIENT_STEP * sd;
            // Far outside any scene (ambient 1e-17 or 2e4 times the key; physical() clamps there).
            if !(-39.0..=9.9).contains(&la) {
                break;
            }
            let (n, ph) = node(la, &warm);
            warm = ph;
            pmin = pmin.min(n.log_post);
            let tail = (-(n.log_post - pmin) / 2.0).exp();
            out.push(n);
            if k >= AMBIENT_NODES && tail < AMBIENT_TAIL {
                break;
            }
        }
        out
    };
    let (low, high) = rayon::join(|| sweep(-1.0), || sweep(1.0));
    let mut nodes = vec![centre];
    nodes.extend(low);
    nodes.extend(high);
    nodes.sort_by(|a, b| a.log_ambient.total_cmp(&b.log_ambient));
    let weights = profile_weights(&nodes.iter().map(|n| n.log_post).collect::<Vec<_>>(), 1.0);
    if log::log_enabled!(log::Level::Debug) {
        for (n, w) in nodes.iter().zip(&weights) {
            log::debug!(
                "ambient node {:.4}: cost {:.3} weight {:.3} rho_e {:.3?} +- {:.3?} rho_p {:.3?} +- {:.3?} R {:.3}",
                n.log_ambient.exp(), n.cost, w, n.rho_e, n.std_e, n.rho_p, n.std_p, n.physical.specular
            );
        }
    }
    let best = nodes
        .iter()
        .min_by(|a, b| a.cost.total_cmp(&b.cost))
        .expect("the centre node");
    let better = (best.cost < cost_free - 1e-9 * cost_free.abs().max(1e-300)).then(|| {
        let p = obj.encode(&best.physical);
        let c = obj.cost(&p);
        (p, c)
    });
    AmbientMarginal {
        nodes,
        weights,
        better,
        s2,
    }
}
