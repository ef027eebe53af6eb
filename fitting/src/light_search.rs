//! Light "auto": the search for the key light's direction.
//!
//! Directions are camera-space unit vectors (x right, y up, z toward the camera) pointing from
//! the hair toward the light, all on the camera's side (z > 0).
//!
//! * **Candidates**: [`fine_grid`], the view axis and rings every 12 degrees from it up to 72,
//!   every 22.5 degrees of azimuth (97 directions). The grid is fine because a swatch's cost
//!   changes fast with the light: on a 45-degree grid the directions near the true light scored
//!   worse than wrong ones, and the spread over the "equally good" candidates missed the truth.
//! * **Coarse to fine**: [`COARSE`] of them ([`coarse_grid`]: the axis and every other ring
//!   at every other azimuth, 25 directions) are scored first, ring by ring outward, each
//!   direction's fit started from the answer of the nearest direction already scored (the
//!   axis from the solver's own starts). Then every unscored grid direction within
//!   [`NEIGHBOUR_DEG`] of a scored one whose score is within [`REFINE_DELTA`] of the best is
//!   scored, started from the best such neighbour's answer, round after round until no new
//!   direction qualifies. The region that fits about as well is so filled in whole (its
//!   spread stays honest), while directions far worse than the best are never refined. Each
//!   round's directions are scored in parallel. Every direction is fitted on the coarse
//!   tables by Levenberg-Marquardt to [`SEARCH_TOL`] ([`fit_direction`]); the ambient tables,
//!   which do not depend on the light, are built once (fit/run.rs, the call site).
//! * **Prior**: [`prior_penalty`], a weak preference for a light above and in front of the hair
//!   (a photograph's key light), added to the fit's chi^2. A swatch of one strand direction
//!   barely pins the light (its colour changes little over much of the half-space), and there
//!   the best coarse cost alone often sat at grazing directions (z about 0.3-0.5) that a
//!   photograph's key light seldom takes; the prior decides among such directions but moves
//!   the score by less than 5 anywhere on the grid.
//! * **Spread**: the directions whose posterior score is within [`PLAUSIBLE_DELTA`] of the
//!   best fit about as well: their melanin widens the std ([`Search::widen_std`]), and their
//!   largest angle from the chosen direction is reported ([`SearchReport::spread_deg`]).
use crate::least_squares::{levenberg_marquardt_to, MAX_ITERS as LM_ITERS};
use crate::objective::{Objective, Physical};
use crate::solver::{ranked_starts, start_bases};
use glam::DVec3;
use rayon::prelude::*;

/// Centre of the light prior: 30 degrees above the view axis, (0, sin 30, cos 30).
pub const PRIOR_AXIS: DVec3 = DVec3::new(0.0, 0.5, 0.866_025_403_784_438_6);
/// Concentration kappa of the light prior (von Mises-Fisher, density proportional to
/// exp(kappa d . PRIOR_AXIS)).
pub const PRIOR_KAPPA: f64 = 2.0;
/// Score difference (chi^2 plus prior, see [`Scored::score`]) within which directions fit
/// about as well as the best: 2 sigma.
pub const PLAUSIBLE_DELTA: f64 = 4.0;
/// Score difference within which a scored direction's neighbours are refined: wider than
/// [`PLAUSIBLE_DELTA`], since the final fit's noise level can exceed the search's estimate and
/// a neighbour can score better than the direction it was reached from.
pub const REFINE_DELTA: f64 = 6.0;
/// Angle within which a grid direction is a neighbour of a scored one, degrees: the grid's
/// nearest neighbours (12 degrees between rings, at most 21.4 between azimuths on the outer
/// ring).
pub const NEIGHBOUR_DEG: f64 = 22.0;
/// Stopping tolerance of a direction's fit (a predicted decrease of the cost below it, in
/// squared noise levels): far below [`PLAUSIBLE_DELTA`]; on the bench spec it left the costs
/// within 0.3 of a fit to 1e-6.
pub const SEARCH_TOL: f64 = 0.01;
/// Number of coarse directions ([`coarse_grid`]).
pub const COARSE: usize = 25;

/// The candidate directions: the view axis, then ring 1..=6 (12 degrees each from the axis)
/// at azimuths k 22.5 degrees, k = 0..16 (index 1 + 16 (ring - 1) + k).
pub fn fine_grid() -> Vec<DVec3> {
    let mut v = vec![DVec3::Z];
    for ring in 1..=6 {
        let p = (12.0 * ring as f64).to_radians();
        for k in 0..16 {
            let az = (k as f64 * 22.5).to_radians();
            v.push(DVec3::new(p.sin() * az.cos(), p.sin() * az.sin(), p.cos()));
        }
    }
    v
}

/// Indices into [`fine_grid`] of the coarse set: the axis and rings 2, 4, 6 (24, 48 and 72
/// degrees from it) at every other azimuth (45 degrees apart).
pub fn coarse_grid() -> Vec<usize> {
    let mut v = vec![0];
    for ring in [2usize, 4, 6] {
        for k in (0..16).step_by(2) {
            v.push(1 + 16 * (ring - 1) + k);
        }
    }
    v
}

/// -2 ln of the light prior (up to a constant), in chi^2 units: 2 kappa (1 - d . PRIOR_AXIS)
/// for a direction `d` (normalised here). 0 at the prior's axis; 0.5 on the view axis, 1.0 at
/// 72 degrees above it, 2.9 at 72 degrees to the side level with the eye, 4.8 at the grid's
/// edge below (72 degrees down): a fitted highlight moves the chi^2 by tens, so the prior only
/// decides among directions the photo does not tell apart.
pub fn prior_penalty(d: DVec3) -> f64 {
    2.0 * PRIOR_KAPPA * (1.0 - d.normalize().dot(PRIOR_AXIS))
}

/// One scored direction.
#[derive(Clone, Debug)]
pub struct Scored {
    pub dir: DVec3,
    /// The fit's cost on the coarse tables (sum of squared weighted residuals, priors of the
    /// fit's other parameters included).
    pub cost: f64,
    /// Residual sum of squares of the data alone, and its degrees of freedom (data residuals
    /// minus parameters): the noise level s^2 = max(1, rss / dof).
    pub rss: f64,
    pub dof: f64,
    /// The melanin and nuisance parameters at that cost, and the solver vector.
    pub physical: Physical,
    pub params: Vec<f64>,
}

impl Scored {
    /// Posterior score in chi^2 units: cost / s2 + [`prior_penalty`] (s2 the noise level).
    pub fn score(&self, s2: f64) -> f64 {
        self.cost / s2 + prior_penalty(self.dir)
    }
}

/// What the search did and found.
#[derive(Clone, Debug)]
pub struct Search {
    /// Every scored direction, best posterior score first (under [`Search::noise2`]).
    pub scored: Vec<Scored>,
    /// The noise level s^2 estimated from the best direction's residuals (>= 1).
    pub noise2: f64,
    /// Directions scored per round (the coarse set first).
    pub rounds: Vec<usize>,
}

/// The search's summary for the result file (docs/guide/output.md, `light`).
#[derive(Clone, Debug, PartialEq)]
pub struct SearchReport {
    /// Largest angle between the chosen direction and a direction that fits about as well,
    /// degrees (0 when none other does).
    pub spread_deg: f64,
    /// Directions that fit about as well (the chosen one included), and directions scored.
    pub plausible: usize,
    pub scored: usize,
}

/// Noise level s^2 of a scored direction: max(1, rss / dof), 1 without degrees of freedom.
pub fn noise2_of(s: &Scored) -> f64 {
    if s.dof >= 1.0 {
        (s.rss / s.dof).max(1.0)
    } else {
        1.0
    }
}

/// Fits one direction's objective `obj` for the search: Levenberg-Marquardt (to a predicted
/// decrease below [`SEARCH_TOL`]) from `warm` (a neighbour's answer) when given, else from the
/// best two of the solver's deterministic starts over the nuisance bases of `base`
/// (solver.rs); returns the [`Scored`] of the best end.
pub fn fit_direction(obj: &Objective, base: &Physical, warm: Option<&[f64]>) -> Scored {
    let starts: Vec<Vec<f64>> = match warm {
        Some(w) => vec![w.to_vec()],
        None => {
            let mut r = ranked_starts(obj, &start_bases(obj, base));
            r.truncate(2);
            r.into_iter().map(|(_, p)| p).collect()
        }
    };
    let (params, cost) = starts
        .into_iter()
        .map(|p0| {
            let (p, c, _) = levenberg_marquardt_to(obj, p0, LM_ITERS, SEARCH_TOL);
            (p, c)
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .expect("at least one start");
    let n_data = obj.n_data();
    let rss = obj.residuals(&params)[..n_data].iter().map(|v| v * v).sum();
    Scored {
        dir: obj.tables.light_dir,
        cost,
        rss,
        dof: n_data as f64 - params.len() as f64,
        physical: obj.physical(&params),
        params,
    }
}

/// Runs the coarse-to-fine search (module doc). `score(d, warm)` fits direction `d` (from
/// the solver vector `warm` when given, else from its own starts) and returns its [`Scored`].
pub fn search<F>(score: F) -> Search
where
    F: Fn(DVec3, Option<&[f64]>) -> Scored + Sync,
{
    let grid = fine_grid();
    let cos_nb = NEIGHBOUR_DEG.to_radians().cos();
    let mut done: Vec<Option<Scored>> = vec![None; grid.len()];
    // The coarse set ring by ring (the axis, then rings 2, 4, 6 of the grid), each direction
    // started from the nearest direction already scored; then the refinement.
    let coarse = coarse_grid();
    let mut pending: Vec<Vec<usize>> = vec![
        coarse[17..].to_vec(),
        coarse[9..17].to_vec(),
        coarse[1..9].to_vec(),
        vec![coarse[0]],
    ];
    let nearest = |done: &[Option<Scored>], g: DVec3| {
        done.iter()
            .enumerate()
            .filter_map(|(j, s)| s.as_ref().map(|s| (j, s.dir.dot(g))))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|x| x.0)
    };
    let mut batch: Vec<(usize, Option<usize>)> = pending
        .pop()
        .unwrap()
        .into_iter()
        .map(|i| (i, None))
        .collect();
    let mut rounds = Vec::new();
    let mut noise2 = 1.0;
    while !batch.is_empty() {
        rounds.push(batch.len());
        let new: Vec<(usize, Scored)> = batch
            .par_iter()
            .map(|&(i, from)| {
                let warm = from
                    .and_then(|j| done[j].as_ref())
                    .map(|s| s.params.as_slice());
                (i, score(grid[i], warm))
            })
            .collect();
        for (i, s) in new {
            done[i] = Some(s);
        }
        // The noise level and the best score over everything scored so far.
        let best_cost = done
            .iter()
            .flatten()
            .min_by(|a, b| a.cost.total_cmp(&b.cost))
            .expect("the coarse set is scored");
        noise2 = noise2_of(best_cost);
        let best = done
            .iter()
            .flatten()
            .map(|s| s.score(noise2))
            .fold(f64::INFINITY, f64::min);
        if let Some(next) = pending.pop() {
            batch = next
                .into_iter()
                .map(|i| (i, nearest(&done, grid[i])))
                .collect();
            continue;
        }
        // Unscored neighbours of the directions within REFINE_DELTA, each warm-started from
        // its best-scoring scored neighbour.
        batch = Vec::new();
        for (i, g) in grid.iter().enumerate() {
            if done[i].is_some() {
                continue;
            }
            let from = done
                .iter()
                .enumerate()
                .filter_map(|(j, s)| s.as_ref().map(|s| (j, s)))
                .filter(|(_, s)| s.dir.dot(*g) >= cos_nb && s.score(noise2) - best < REFINE_DELTA)
                .min_by(|a, b| a.1.score(noise2).total_cmp(&b.1.score(noise2)));
            if let Some((j, _)) = from {
                batch.push((i, Some(j)));
            }
        }
    }
    let mut scored: Vec<Scored> = done.into_iter().flatten().collect();
    scored.sort_by(|a, b| a.score(noise2).total_cmp(&b.score(noise2)));
    Search {
        scored,
        noise2,
        rounds,
    }
}

impl Search {
    /// The chosen direction: the best posterior score.
    pub fn best(&self) -> &Scored {
        &self.scored[0]
    }

    /// The directions whose posterior score under the noise level `s2` is within
    /// [`PLAUSIBLE_DELTA`] of the best one's (the best included), best first.
    pub fn plausible(&self, s2: f64) -> Vec<&Scored> {
        let best = self
            .scored
            .iter()
            .map(|s| s.score(s2))
            .fold(f64::INFINITY, f64::min);
        let mut v: Vec<&Scored> = self
            .scored
            .iter()
            .filter(|s| s.score(s2) - best < PLAUSIBLE_DELTA)
            .collect();
        v.sort_by(|a, b| a.score(s2).total_cmp(&b.score(s2)));
        v
    }

    /// The summary under the noise level `s2`, the chosen direction being `chosen`.
    pub fn report(&self, chosen: DVec3, s2: f64) -> SearchReport {
        let p = self.plausible(s2);
        SearchReport {
            spread_deg: spread_deg(chosen, p.iter().map(|s| s.dir)),
            plausible: p.len(),
            scored: self.scored.len(),
        }
    }
}

impl Search {
    /// Widens the std of every knot of `regions` (fitted as `ph` under the chosen direction
    /// `chosen`) by the spread of the melanin over the directions that fit about as well
    /// under the noise level `s2`: half the largest distance from the fit, added in
    /// quadrature, capped at 1. Returns the summary and the `light fitted` warning.
    pub fn widen_std(
        &self,
        regions: &mut [crate::fit::RegionResult],
        ph: &Physical,
        chosen: DVec3,
        s2: f64,
    ) -> (SearchReport, String) {
        let plausible = self.plausible(s2);
        if log::log_enabled!(log::Level::Debug) {
            for c in &self.scored {
                log::debug!(
                    "cand {:.2?} cost {:.2} score {:.2} prior {:.2} rho_e {:.3?} rho_p {:.3?}",
                    c.dir,
                    c.cost,
                    c.score(s2),
                    prior_penalty(c.dir),
                    c.physical.rho_e,
                    c.physical.rho_p
                );
            }
            log::debug!("light search rounds {:?}", self.rounds);
        }
        for (r, reg) in regions.iter_mut().enumerate() {
            for k in 0..reg.std_e.len() {
                let spread = |f: &dyn Fn(&Physical) -> f64| {
                    plausible
                        .iter()
                        .map(|c| (f(&c.physical) - f(ph)).abs())
                        .fold(0.0f64, f64::max)
                        / 2.0
                };
                let se = spread(&|p: &Physical| p.rho_e[r][k]);
                let sp = spread(&|p: &Physical| p.rho_p[r][k]);
                reg.std_e[k] = reg.std_e[k].hypot(se).min(1.0);
                reg.std_p[k] = reg.std_p[k].hypot(sp).min(1.0);
            }
        }
        let report = self.report(chosen, s2);
        let warning = format!(
            "light fitted (light \"auto\"): direction ({:.2}, {:.2}, {:.2}); {} of {} scored directions fit about as well, up to {:.0} degrees from it, and their spread is included in the std",
            chosen.x, chosen.y, chosen.z, report.plausible, report.scored, report.spread_deg
        );
        (report, warning)
    }
}

/// Largest angle between `chosen` and any of `dirs`, degrees.
pub fn spread_deg(chosen: DVec3, dirs: impl IntoIterator<Item = DVec3>) -> f64 {
    let c = chosen.normalize();
    dirs.into_iter()
        .map(|d| c.dot(d.normalize()).clamp(-1.0, 1.0).acos().to_degrees())
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objective::Environment;

    /// A scored direction of a synthetic landscape: `cost` with the noise level 1, its melanin
    /// rho_e = the direction's x (so a spread in direction is a spread in melanin).
    fn synthetic(dir: DVec3, cost: f64) -> Scored {
        Scored {
            dir,
            cost,
            rss: cost,
            dof: 1e9,
            physical: Physical {
                rho_e: vec![vec![dir.x]],
                rho_p: vec![vec![0.1]],
                exposure: [1.0; 3],
                ambient: 0.05,
                specular: 1.0,
                depth: 1.0,
                env: Environment::default(),
            },
            params: vec![dir.x, dir.y],
        }
    }

    /// Every grid direction scored, for comparison with the search.
    fn exhaustive(cost: impl Fn(DVec3) -> f64) -> Search {
        let mut scored: Vec<Scored> = fine_grid()
            .into_iter()
            .map(|d| synthetic(d, cost(d)))
            .collect();
        scored.sort_by(|a, b| a.score(1.0).total_cmp(&b.score(1.0)));
        Search {
            scored,
            noise2: 1.0,
            rounds: vec![97],
        }
    }

    #[test]
    fn grids_are_unit_directions_on_the_camera_side() {
        let g = fine_grid();
        assert_eq!(g.len(), 97);
        assert!(g
            .iter()
            .all(|d| (d.length() - 1.0).abs() < 1e-12 && d.z > 0.3));
        let c = coarse_grid();
        assert_eq!(c.len(), COARSE);
        let mut u = c.clone();
        u.sort();
        u.dedup();
        assert_eq!(u.len(), COARSE);
        // Every grid direction has a neighbour within NEIGHBOUR_DEG (the refinement can reach
        // it), and every direction lies within 26 degrees of the coarse set.
        let cos_nb = NEIGHBOUR_DEG.to_radians().cos();
        for (i, d) in g.iter().enumerate() {
            assert!(g
                .iter()
                .enumerate()
                .any(|(j, e)| j != i && d.dot(*e) >= cos_nb));
            let near = c.iter().map(|&j| d.dot(g[j])).fold(-1.0, f64::max);
            assert!(near.min(1.0).acos().to_degrees() < 26.0, "{d:?}");
        }
    }

    #[test]
    fn prior_prefers_above_and_in_front_and_stays_weak() {
        let p = |x: f64, y: f64, z: f64| prior_penalty(DVec3::new(x, y, z));
        assert!(p(0.0, 0.5, 0.866) < 1e-9);
        // Above beats below, in front beats grazing, left and right alike.
        assert!(p(0.0, 0.59, 0.81) < p(0.0, -0.59, 0.81));
        assert!(p(0.3, 0.45, 0.84) < p(0.95, 0.0, 0.31));
        assert!((p(0.59, 0.2, 0.78) - p(-0.59, 0.2, 0.78)).abs() < 1e-12);
        // Weak: over the whole grid it moves the score by less than 5 (a clear highlight moves
        // the chi^2 by tens).
        let worst = fine_grid()
            .into_iter()
            .map(prior_penalty)
            .fold(0.0, f64::max);
        assert!(worst < 5.0, "{worst}");
    }

    #[test]
    fn a_clear_minimum_wins_against_the_prior_wherever_it_lies() {
        // A sharp landscape (cost 60 per radian^2 around the truth, as a clear highlight
        // gives) with its minimum on grid directions the prior dislikes: below the view axis,
        // grazing at the side, and near the prior's centre.
        let g = fine_grid();
        for truth in [g[1 + 16 * 3 + 12], g[1 + 16 * 5], g[1 + 16 + 4], g[0]] {
            let cost = |d: DVec3| 50.0 + 60.0 * d.dot(truth).clamp(-1.0, 1.0).acos().powi(2);
            let s = search(|d, _| synthetic(d, cost(d)));
            assert!(
                s.best().dir.dot(truth) > 1.0 - 1e-12,
                "truth {truth:?}, chose {:?}",
                s.best().dir
            );
            // Not everything was scored: far directions are never refined.
            assert!(s.scored.len() < 97, "{} scored", s.scored.len());
        }
    }

    #[test]
    fn the_search_finds_every_direction_that_fits_about_as_well() {
        // Landscapes: a broad valley (a swatch of one strand direction barely pins the light),
        // two separate minima of nearly the same cost, and a flat one; the search's plausible
        // set must equal the one of scoring all 97 directions, and so its spread.
        let g = fine_grid();
        let (a, b) = (g[1 + 16 * 3 + 8], g[1 + 16 * 4 + 2]);
        let ang = |d: DVec3, e: DVec3| d.dot(e).clamp(-1.0, 1.0).acos();
        let landscapes: Vec<Box<dyn Fn(DVec3) -> f64 + Sync>> = vec![
            Box::new(move |d| 70.0 + 6.0 * ang(d, a).powi(2)),
            Box::new(move |d| {
                70.0 + (30.0 * ang(d, a).powi(2)).min(1.0 + 30.0 * ang(d, b).powi(2))
            }),
            Box::new(|_| 70.0),
        ];
        for (n, cost) in landscapes.iter().enumerate() {
            let s = search(|d, _| synthetic(d, cost(d)));
            let all = exhaustive(cost);
            let dirs = |x: &Search| {
                let mut v: Vec<[i64; 3]> = x
                    .plausible(1.0)
                    .iter()
                    .map(|c| (c.dir * 1e6).round().as_i64vec3().to_array())
                    .collect();
                v.sort();
                v
            };
            assert_eq!(dirs(&s), dirs(&all), "landscape {n}");
            let chosen = all.best().dir;
            assert_eq!(s.best().dir, chosen, "landscape {n}");
            let (rs, ra) = (s.report(chosen, 1.0), all.report(chosen, 1.0));
            assert_eq!(
                (rs.spread_deg, rs.plausible),
                (ra.spread_deg, ra.plausible),
                "landscape {n}"
            );
        }
    }

    #[test]
    fn spread_is_the_largest_angle_from_the_chosen_direction() {
        let z = DVec3::Z;
        let x = DVec3::new(1.0, 0.0, 1.0);
        assert_eq!(spread_deg(z, []), 0.0);
        assert!((spread_deg(z, [z, x]) - 45.0).abs() < 1e-9);
    }

    /// A photo drawn by the fitter's own pixel model with the toy physics (rho_e 0.12,
    /// rho_p 0.06, exposure 3, ambient 0.03, under `light`): vertical strands (root at the
    /// top) in columns 0-47, horizontal ones (root at the left) in rows 80-127 of columns
    /// 60-199, black elsewhere; a round trip of the search, not a check of the physics.
    fn toy_photo(light: DVec3) -> crate::photo::Photo {
        use crate::surrogate::{angle_bin, build_tables, depth_weights, SurrogateConfig};
        let (w, h) = (200, 200);
        let cfg = SurrogateConfig::default();
        let bins = [
            angle_bin(1.5 * std::f64::consts::PI, cfg.angle_bins),
            angle_bin(0.0, cfg.angle_bins),
        ];
        let mut need = vec![false; cfg.angle_bins];
        for b in bins {
            need[b] = true;
        }
        let tabs = build_tables(&crate::surrogate::tests::ToyPhysics, light, &need, cfg);
        let s = melanin_physics::absorption::sigma_a_rho(0.12, 0.06);
        let colour = |bin: usize| {
            let dw = depth_weights(tabs.light_depth[bin], cfg.layers);
            let l = tabs.light[bin].as_ref().unwrap();
            s.map(|sc| {
                ((0..cfg.layers).map(|j| dw[j] * l[j].eval(sc)).sum::<f64>()
                    + 0.03 * tabs.ambient.eval(sc))
                    * 3.0
            })
        };
        let (vertical, horizontal) = (colour(bins[0]), colour(bins[1]));
        // Strand texture across the strands: mean 1 over each 4 px period.
        let m = |u: usize| 1.0 + 0.3 * (u as f64 * std::f64::consts::TAU / 4.0).sin();
        let mut rgb = Vec::with_capacity(w * h);
        for y in 0..h {
            for x in 0..w {
                rgb.push(if x < 48 {
                    vertical.map(|c| (c * m(x)) as f32)
                } else if x >= 60 && (80..128).contains(&y) {
                    horizontal.map(|c| (c * m(y)) as f32)
                } else {
                    [0.0; 3]
                });
            }
        }
        crate::photo::Photo::from_linear(w, h, rgb)
    }

    #[test]
    fn the_prior_does_not_move_a_light_the_photo_pins() {
        // Lights level with the eye at 48 and 60 degrees to the side, where the prior costs
        // 1.7 and 2.3 and prefers directions higher up and nearer the view: the photo's two
        // strand directions pin the light, that outweighs the prior, and the search returns
        // that grid direction (one region: one melanin for both). A fibre is mirror-symmetric across the plane of its tangent and
        // the view, and the toy fibre also under reversing the tangent, so the mirror image
        // x -> -x fits exactly as well; either is right.
        let spec = crate::spec::FitSpec::from_json(
            r#"{"photo": "x.png", "light": "auto", "exposure": {"value": 3.0},
                "regions": [{"name": "a", "rects": [[0, 0, 48, 200], [60, 80, 140, 48]],
                             "root": [24, 0], "tip": [24, 200]}],
                "knots": 1, "model": {"ambient": 0.03}}"#,
            std::path::Path::new(""),
            None,
        )
        .unwrap();
        for truth in [fine_grid()[1 + 16 * 3], fine_grid()[1 + 16 * 4]] {
            assert!(prior_penalty(truth) > 1.5);
            let st = crate::fit::run_fit(
                &spec,
                &toy_photo(truth),
                &crate::surrogate::tests::ToyPhysics,
                crate::surrogate::SurrogateConfig::default(),
                &mut |_| {},
            )
            .unwrap();
            let report = st
                .light_search
                .clone()
                .expect("light auto reports its search");
            eprintln!("truth {truth:?}: chosen {:?}, {report:?}", st.light_dir);
            let mirror = DVec3::new(-truth.x, truth.y, truth.z);
            assert!(
                st.light_dir.dot(truth).max(st.light_dir.dot(mirror)) > 1.0 - 1e-9,
                "chose {:?} for {truth:?}",
                st.light_dir
            );
            assert_eq!(st.light_source, "fitted");
            assert!(report.plausible >= 1 && report.scored <= 97);
            for r in &st.regions {
                assert!((r.rho_e[0] - 0.12).abs() < 0.01, "rho_e {}", r.rho_e[0]);
            }
        }
    }
}
