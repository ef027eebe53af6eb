//! Judging a fit against its truth: the tolerances, where a strand shows body colour, and the
//! ladder of std over darkness.
use super::*;

/// rho within this of the truth where the photo shows body colour (one-knot curves).
pub const RHO_TOL: f64 = 0.02;

/// Root-to-tip curves within this RMS of the truth over the observed, body-colour t-range.
pub const CURVE_RMS_TOL: f64 = 0.03;

/// Dark hair: the truth within this many reported standard deviations.
pub const DARK_SIGMAS: f64 = 2.0;

/// Cases that differ only in their (constant) melanin: the darkness ladder of the std check.
/// near_white (rho_e 0.02) is not on it: there the std of rho grows again toward rho = 0 for a
/// reason unrelated to darkness (rho = sqrt(c / 33) has an infinite slope at c = 0, so a given
/// std of the concentration c is a large std of rho; uncertainty.rs), measured 0.026 against
/// blonde's 0.011.
pub const LADDER: [&str; 7] = [
    "blonde",
    "brown",
    "dark_brown",
    "black",
    "q_blonde",
    "q_brown",
    "q_black",
];

/// Slack of the std ladder: a darker case's std may fall below a lighter one's by this much.
pub const LADDER_SLACK: f64 = 0.005;

/// The std ladder: the std shrinks as the hair lightens. Over the ladder cases that ran, sorted by
/// true rho_e, the fitted std of rho_e must not fall (beyond [`LADDER_SLACK`]) as rho_e grows.
pub(super) fn std_ladder(cases: &[Case], reports: &[CaseReport]) -> Vec<String> {
    let mut v: Vec<(f64, f64, &str)> = Vec::new();
    for (c, r) in cases.iter().zip(reports) {
        if LADDER.contains(&c.name) && r.regions.len() == 1 {
            v.push((r.regions[0].true_e[0], r.regions[0].std_e[0], c.name));
        }
    }
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut out = Vec::new();
    for i in 1..v.len() {
        let lighter_max = v[..i].iter().map(|x| x.1).fold(0.0, f64::max);
        if v[i].1 < lighter_max - LADDER_SLACK {
            out.push(format!(
                "std ladder: {} (rho_e {:.2}) reports std {:.3}, below the {:.3} of lighter hair: the std must shrink as the hair lightens",
                v[i].2, v[i].0, v[i].1, lighter_max
            ));
        }
    }
    out
}

/// Red-channel sigma_a of rho_e = DARK_RHO_E: the limit of "body colour" (module doc).
pub fn body_limit() -> f64 {
    sigma_a_rho(DARK_RHO_E, 0.0)[0]
}

/// True where the truth shows body colour at t.
pub(super) fn shows_body(r: &RegionMelanin, t: f64) -> bool {
    let (e, p) = r.rho(t);
    sigma_a_rho(e, p)[0] <= body_limit()
}

/// Compares one region's fit with its truth (module doc, tolerances); appends failures.
///
/// `honesty_only`: the photo cannot pin this case's light (unknown ambient): every observed knot
/// is judged by the dark-hair rule (truth within [`DARK_SIGMAS`] std), none by the tolerance.
pub(super) fn judge(
    truth: &RegionMelanin,
    fit: &melanin_fitting::fit::RegionResult,
    knots: usize,
    honesty_only: bool,
    failures: &mut Vec<String>,
) -> RegionReport {
    let kt = fit.knots_t.clone();
    let true_e: Vec<f64> = kt.iter().map(|&t| truth.rho(t).0).collect();
    let true_p: Vec<f64> = kt.iter().map(|&t| truth.rho(t).1).collect();
    let (t0, t1) = (fit.t_min.clamp(0.0, 1.0), fit.t_max.clamp(0.0, 1.0));
    // Dense samples of the observed t-range.
    const N: usize = 65;
    let ts: Vec<f64> = (0..N)
        .map(|i| t0 + (t1 - t0) * i as f64 / (N - 1) as f64)
        .collect();
    let body: Vec<f64> = ts
        .iter()
        .copied()
        .filter(|&t| shows_body(truth, t))
        .collect();
    let body_fraction = body.len() as f64 / N as f64;
    let name = &fit.name;
    let (metric, err_e, err_p) = if knots <= 1 {
        (
            "abs",
            (fit.rho_e[0] - true_e[0]).abs(),
            (fit.rho_p[0] - true_p[0]).abs(),
        )
    } else {
        let rms = |vals: &[f64], tr: &dyn Fn(f64) -> f64| -> f64 {
            if body.is_empty() {
                return f64::NAN;
            }
            (body
                .iter()
                .map(|&t| (knot_curve(vals, t) - tr(t)).powi(2))
                .sum::<f64>()
                / body.len() as f64)
                .sqrt()
        };
        (
            "rms",
            rms(&fit.rho_e, &|t| truth.rho(t).0),
            rms(&fit.rho_p, &|t| truth.rho(t).1),
        )
    };
    let mut undetermined = Vec::new();
    if !body.is_empty() && !honesty_only {
        let tol = if knots <= 1 { RHO_TOL } else { CURVE_RMS_TOL };
        let show_body_knot = knots > 1 || shows_body(truth, kt[0]);
        if show_body_knot {
            for (what, err, std) in [("rho_e", err_e, &fit.std_e), ("rho_p", err_p, &fit.std_p)] {
                if err <= tol {
                    continue;
                }
                // The fitter's own std over the observed knots (RMS for curves).
                let s = (std.iter().map(|v| v * v).sum::<f64>() / std.len().max(1) as f64).sqrt();
                // A std of 0.5 or more spans all of [0, 1] at 2 std: that is a failed fit of
                // body colour, not an honest "cannot tell".
                if s > tol && s < 0.5 && err <= DARK_SIGMAS * s {
                    undetermined.push(format!(
                        "{name}: {what} {metric} error {err:.3} > {tol} but within {DARK_SIGMAS} std ({s:.3}): the photo does not determine it to the tolerance, and the fit says so"
                    ));
                } else {
                    failures.push(format!(
                        "{name}: {what} {metric} error {err:.3} > {tol} (std {s:.3})"
                    ));
                }
            }
        }
    }
    // Dark knots: within the observed range (the fitter warns about the others) and dark.
    let h = if knots > 1 {
        0.5 / (knots - 1) as f64
    } else {
        0.5
    };
    let mut dark_z = f64::NAN;
    for k in 0..kt.len() {
        let inside = knots <= 1 || (kt[k] >= fit.t_min - h && kt[k] <= fit.t_max + h);
        if !inside || (!honesty_only && shows_body(truth, kt[k])) {
            continue;
        }
        for (what, f, tr, s) in [
            ("rho_e", fit.rho_e[k], true_e[k], fit.std_e[k]),
            ("rho_p", fit.rho_p[k], true_p[k], fit.std_p[k]),
        ] {
            let z = (f - tr).abs() / s.max(1e-12);
            dark_z = if dark_z.is_nan() { z } else { dark_z.max(z) };
            if z > DARK_SIGMAS {
                failures.push(format!("{name}: dark knot t {:.2}: {what} {f:.3} +- {s:.3}, truth {tr:.3} ({z:.1} std > {DARK_SIGMAS})", kt[k]));
            }
        }
    }
    RegionReport {
        name: name.clone(),
        knots_t: kt,
        true_e,
        true_p,
        fit_e: fit.rho_e.clone(),
        fit_p: fit.rho_p.clone(),
        std_e: fit.std_e.clone(),
        std_p: fit.std_p.clone(),
        t_range: [fit.t_min, fit.t_max],
        metric,
        err_e,
        err_p,
        dark_z,
        body_fraction,
        undetermined,
    }
}
