//! The fit pipeline: spec + photo + physics -> fitted melanin curves with uncertainty.
//!
//! Stages (each timed, printed by `melanin fit --verbose`): region pixels, orientation and
//! binning, tables of the surrogate, (light search,) optimisation, uncertainty, quality.
use crate::binning::{
    depth_scales, needed_bins, observations, region_geometry, t_bins, BinSpec, RegionGeometry,
};
use crate::least_squares::{levenberg_marquardt, MAX_ITERS as LM_ITERS};
use crate::objective::{
    knot_ts, ExposureModel, Layout, Objective, Observation, Physical, AMBIENT_PRIOR,
};
use crate::photo::Photo;
use crate::solver::{lbfgs, solve_with, FitOptions, MAX_ITERS};
use crate::solver::{ranked_starts, start_bases};
use crate::spec::{
    region_pixels, Ambient, Depth, Exposure, FitSpec, Light, PhotoEncoding, SpecError, Specular,
    DEFAULT_DEPTH,
};
use crate::surrogate::{
    build_ambient, build_tables_with_ambient, depth_weights, PixelPhysics, SurrogateConfig, Tables,
};
use crate::uncertainty::{gauss_newton, mixture_rms, profile_weights, rho_std};
use glam::DVec3;
use std::time::Instant;

/// rho_e above which hair counts as dark (docs/reference.md, "Uncertainty": sigma_a of at least about
/// (1, 2, 4) per radius, little body colour left).
pub const DARK_RHO_E: f64 = 0.25;
/// Fewer usable pixels than this in a region earns a warning.
pub const FEW_PIXELS: usize = 400;

/// Errors of a fit: bad input (spec against photo) or an impossible fit.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    #[error("{0}")]
    Spec(#[from] SpecError),
    #[error("{0}")]
    Input(String),
}

/// Fitted curves of one region.
#[derive(Clone, Debug)]
pub struct RegionResult {
    pub name: String,
    pub knots_t: Vec<f64>,
    pub rho_e: Vec<f64>,
    pub rho_p: Vec<f64>,
    pub std_e: Vec<f64>,
    pub std_p: Vec<f64>,
    /// Usable and clipped pixels.
    pub pixels: usize,
    pub clipped: usize,
    /// Observed t-range of the region's pixels.
    pub t_min: f64,
    pub t_max: f64,
}

/// One observation with its fitted prediction (for reports).
#[derive(Clone, Debug)]
pub struct ObservationReport {
    pub region: usize,
    pub t: f64,
    pub pixels: usize,
    pub observed: [f64; 3],
    pub predicted: [f64; 3],
}

/// Where one random start of the solver ended ([`FitOptions::random_starts`]).
#[derive(Clone, Debug)]
pub struct StartEnd {
    /// rho_e and rho_p at the knots, per region: [region][knot].
    pub rho_e: Vec<Vec<f64>>,
    pub rho_p: Vec<Vec<f64>>,
    /// Its cost, and the cost of the answer (the best of all starts).
    pub cost: f64,
}

/// Everything a fit produced; result.rs writes it as `melanin-fit/1`, compare.rs draws it.
pub struct FitState {
    pub spec: FitSpec,
    pub width: usize,
    pub height: usize,
    pub regions: Vec<RegionResult>,
    pub geometry: Vec<RegionGeometry>,
    pub tables: Tables,
    pub physical: Physical,
    /// Whether the light's depth follows the occlusion law per strand direction (`model.depth`
    /// "auto" or "fit"; `physical.depth` is then its factor times DEFAULT_DEPTH), and the
    /// pixel-weighted mean depth to the light over the fitted bins.
    pub depth_law: bool,
    pub mean_light_depth: f64,
    pub observations: Vec<ObservationReport>,
    /// The light direction used (camera space) and how it was known.
    pub light_dir: DVec3,
    pub light_source: &'static str,
    /// Light "auto": the search's spread and counts (None for a given light).
    pub light_search: Option<crate::light_search::SearchReport>,
    /// "value", "reference", "chart" or "highlights".
    pub exposure_source: &'static str,
    /// What the chart said (exposure "chart"): gains, per-patch residuals.
    pub chart: Option<crate::chart::ChartCalibration>,
    /// How the photo was decoded: "srgb" or "linear" (or "chart", with `response`).
    pub decoding: &'static str,
    /// The camera response the photo was linearised with (`photo_encoding` "chart").
    pub response: Option<crate::response::Response>,
    /// Relative std of the exposure (0 when given).
    pub exposure_rel_std: f64,
    /// "given" (spec `model.ambient` a number) or "fitted".
    pub ambient_source: &'static str,
    /// Std of ln(ambient) (0 when given): 0.1 is 10%.
    pub ambient_log_std: f64,
    /// End points of the random starts (empty unless asked for), and the cost of the answer.
    pub random_starts: Vec<StartEnd>,
    pub random_seed: u64,
    pub best_cost: f64,
    /// Mean squared weighted residual of the data (1 = as good as the noise model expects).
    pub loss: f64,
    pub iterations: u64,
    /// Wall seconds of the fit itself (everything after the photo is decoded).
    pub seconds: f64,
    /// (stage, seconds).
    pub times: Vec<(String, f64)>,
    pub warnings: Vec<String>,
    pub noise: f64,
}

/// Light directions tried for light "auto" (camera space, see
/// [`crate::light_search::fine_grid`]).
pub fn light_candidates() -> Vec<DVec3> {
    crate::light_search::fine_grid()
}

/// The photo of a spec, decoded by its `photo_encoding`: with "chart", the stored codes
/// linearised by the camera response fitted to `exposure.chart` (errors name the key).
pub fn open_photo(spec: &FitSpec) -> Result<Photo, FitError> {
    let decode = spec.photo_encoding.map(|e| e.decode());
    let mut photo =
        Photo::open_as(&spec.photo, decode).map_err(|e| FitError::Input(e.to_string()))?;
    if spec.photo_encoding == Some(PhotoEncoding::Chart) {
        let Exposure::Chart(chart) = &spec.exposure else {
            return Err(FitError::Spec(SpecError(
                "key `photo_encoding`: \"chart\" needs `exposure.chart`".into(),
            )));
        };
        chart.check_inside(photo.width, photo.height)?;
        let fit = crate::chart::fit_chart_response(&photo, chart)?;
        photo.apply_response(fit.response);
    }
    Ok(photo)
}

struct Prepared {
    geometry: Vec<RegionGeometry>,
    bins: Vec<BinSpec>,
    pixels: Vec<(usize, usize)>,
}

/// Runs the fit with the default (deterministic) starts. `progress(stage)` is called as each
/// stage starts.
pub fn run_fit(
    spec: &FitSpec,
    photo: &Photo,
    physics: &dyn PixelPhysics,
    config: SurrogateConfig,
    progress: &mut dyn FnMut(&str),
) -> Result<FitState, FitError> {
    run_fit_with(
        spec,
        photo,
        physics,
        config,
        FitOptions::default(),
        progress,
    )
}

/// [`run_fit`] with solver options (seeded random starts, see solver.rs).
pub fn run_fit_with(
    spec: &FitSpec,
    photo: &Photo,
    physics: &dyn PixelPhysics,
    config: SurrogateConfig,
    opts: FitOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<FitState, FitError> {
    let t_all = Instant::now();
    let mut times: Vec<(String, f64)> = Vec::new();
    let mut warnings: Vec<String> = Vec::new();
    let stage = |name: &str, t: &mut Instant, times: &mut Vec<(String, f64)>| {
        times.push((name.to_string(), t.elapsed().as_secs_f64()));
        *t = Instant::now();
    };
    let mut t = Instant::now();
    let config = SurrogateConfig {
        tilt_spread: spec.model.tilt_spread,
        behind_fibres: spec.model.behind_fibres,
        ..config
    };

    progress("regions");
    let px = region_pixels(spec, photo)?;
    let mut chart = None;
    let exposure_model = match &spec.exposure {
        Exposure::Value(e) => ExposureModel::Fixed(*e),
        Exposure::Auto => ExposureModel::Auto,
        Exposure::Chart(c) => {
            let cal =
                crate::chart::calibrate(photo, c, |v| photo.code_of(v)).map_err(FitError::Input)?;
            warnings.extend(cal.warnings.iter().cloned());
            // The chart's value of albedo 1 per channel is a white card's reading.
            let mean = cal.gains;
            chart = Some(cal);
            ExposureModel::Reference { mean, albedo: 1.0 }
        }
        &Exposure::Reference { rect, albedo } => {
            let (mean, n, nc) = photo.rect_mean(rect);
            if n == 0 {
                return Err(FitError::Input(format!(
                    "key `exposure.reference.rect` {rect:?}: every pixel of the reference patch is clipped"
                )));
            }
            if nc > 0 {
                warnings.push(format!(
                    "clipped pixels: {nc} of the reference patch's {} pixels are clipped and left out",
                    n + nc
                ));
            }
            if mean.iter().any(|&m| m.is_nan() || m <= 0.0) {
                return Err(FitError::Input(format!(
                    "key `exposure.reference.rect` {rect:?}: the patch is black in some channel ({mean:?}); it cannot set the exposure"
                )));
            }
            ExposureModel::Reference { mean, albedo }
        }
    };
    stage("regions", &mut t, &mut times);

    progress("orientation");
    let prep = prepare(spec, photo, &px, config)?;
    stage("orientation and binning", &mut t, &mut times);

    progress("tables");
    let needed = needed_bins(&prep.bins, config.angle_bins);
    let ambient_tabs = build_ambient(physics, config);
    let fit_depth = spec.model.depth == Depth::Fit;
    // The depth parameter: a given number for every strand direction, or the occlusion law's
    // per-observation light depth (DEFAULT_DEPTH at the calibration direction) times a factor
    // of 1 ("auto") or fitted ("fit").
    let depth0 = match spec.model.depth {
        Depth::Fixed(v) => v,
        Depth::Auto | Depth::Fit => DEFAULT_DEPTH,
    };
    let depth_law = !matches!(spec.model.depth, Depth::Fixed(_));
    let (fit_ambient, ambient0) = match spec.model.ambient {
        Ambient::Fixed(a) => (false, a),
        Ambient::Fit => (true, AMBIENT_PRIOR.0),
    };
    let (fit_specular, specular0) = match spec.model.specular {
        Specular::Fixed(k) => (false, k),
        Specular::Fit => (true, 1.0),
    };
    let (env0, env_fit) = crate::objective::environment_of(&spec.model);
    let layout = Layout::new(
        spec.regions.len(),
        spec.knots,
        exposure_model == ExposureModel::Auto,
        fit_ambient,
        fit_specular,
        fit_depth,
    )
    .with_environment(env_fit.0, env_fit.1, env_fit.2);
    let base_for = |obj: &Objective| -> Physical {
        let mut ph = obj.physical(&vec![0.0; obj.layout.len]);
        ph.ambient = ambient0;
        ph.specular = specular0;
        ph.depth = obj.depth_fixed;
        ph.env = env0;
        if let ExposureModel::Reference { mean, albedo } = obj.exposure {
            ph.exposure =
                [0, 1, 2].map(|c| mean[c] / obj.card_irradiance(albedo, ph.ambient, &ph.env, c));
        }
        ph
    };
    stage("surrogate tables (ambient)", &mut t, &mut times);

    // Light: given, or searched over candidates with coarse tables.
    let (light_dir, light_source, search) = match spec.light {
        Light::Direction(d) => (d, "given", None),
        Light::Flash => (DVec3::Z, "flash", None),
        Light::Auto => {
            progress("light search");
            // Coarse tables for the candidates, but on the full sigma_a grid: with 24 nodes
            // the interpolation error of the light tables moved a blonde swatch's cost by more
            // than the differences between directions and ranked lights near the view axis
            // first (rho_e 0.14 for a truth of 0.08, light 36 degrees off the view).
            let coarse = SurrogateConfig {
                sigma_nodes: config.sigma_nodes,
                ..config.coarse()
            };
            let amb_c = build_ambient(physics, coarse);
            let search = crate::light_search::search(|d, warm| {
                let tabs = build_tables_with_ambient(physics, d, &needed, coarse, amb_c.clone());
                let obs = observations(&prep.bins, &tabs);
                let mut obj = Objective::new(
                    obs,
                    &tabs,
                    layout.clone(),
                    exposure_model,
                    depth0,
                    ambient0,
                    specular0,
                );
                obj.env_fixed = env0;
                if depth_law {
                    obj.set_depth_scales(depth_scales(&prep.bins, &tabs));
                }
                crate::light_search::fit_direction(&obj, &base_for(&obj), warm)
            });
            let best = search.best().dir;
            stage(
                "light search (coarse to fine, coarse tables)",
                &mut t,
                &mut times,
            );
            (best, "fitted", Some(search))
        }
    };

    let tables = build_tables_with_ambient(physics, light_dir, &needed, config, ambient_tabs);
    let obs = observations(&prep.bins, &tables);
    stage("surrogate tables (light)", &mut t, &mut times);

    progress("optimise");
    // The conditional fits of the ambient quadrature need the observations before the depth
    // layers are merged.
    let obs_layers = if layout.ambient.is_some() {
        obs.clone()
    } else {
        Vec::new()
    };
    let mut obj = Objective::new(
        obs,
        &tables,
        layout.clone(),
        exposure_model,
        depth0,
        ambient0,
        specular0,
    );
    obj.env_fixed = env0;
    if depth_law {
        obj.set_depth_scales(depth_scales(&prep.bins, &tables));
    }
    let mut sol = solve_with(&obj, &base_for(&obj), false, opts);
    let mut ph = obj.physical(&sol.params);
    let random_starts: Vec<StartEnd> = sol
        .random
        .iter()
        .map(|(p, c)| {
            let q = obj.physical(p);
            StartEnd {
                rho_e: q.rho_e,
                rho_p: q.rho_p,
                cost: *c,
            }
        })
        .collect();
    stage(
        &if opts.random_starts > 0 {
            format!("optimisation ({} random starts)", opts.random_starts)
        } else {
            "optimisation".into()
        },
        &mut t,
        &mut times,
    );

    progress("uncertainty");
    let mut unc = gauss_newton(&obj, &sol.params);
    // A fitted ambient: its std is taken over its profile (see [`ambient_marginal`]), not the
    // linearisation at the optimum.
    let marginal = layout.ambient.map(|ia| {
        let base = base_for(&obj);
        let m = ambient_marginal(
            &obj,
            &obs_layers,
            &base,
            &sol.params,
            sol.cost,
            unc.noise * unc.noise,
            unc.std_q[ia],
        );
        if let Some((p, c)) = &m.better {
            // A conditional fit found a lower cost than the solver's starts: that is the answer
            // (the solver returns the best point it finds), polished with the ambient free.
            let (q, d, it) = lbfgs(&obj, p.clone(), MAX_ITERS);
            let (p, c) = if d <= *c { (q, d) } else { (p.clone(), *c) };
            sol.params = p;
            sol.cost = c;
            sol.iterations += it;
            ph = obj.physical(&sol.params);
            unc = gauss_newton(&obj, &sol.params);
        }
        m
    });
    let ts = knot_ts(spec.knots);
    let mut regions = Vec::new();
    for (r, reg) in spec.regions.iter().enumerate() {
        let mut std_e = Vec::new();
        let mut std_p = Vec::new();
        for k in 0..spec.knots {
            match &marginal {
                Some(m) => {
                    std_e.push(m.rho_rms(ph.rho_e[r][k], |n| (n.rho_e[r][k], n.std_e[r][k])));
                    std_p.push(m.rho_rms(ph.rho_p[r][k], |n| (n.rho_p[r][k], n.std_p[r][k])));
                }
                None => {
                    std_e.push(rho_std(ph.rho_e[r][k], unc.std_q[layout.knot(r, false, k)]));
                    std_p.push(rho_std(ph.rho_p[r][k], unc.std_q[layout.knot(r, true, k)]));
                }
            }
        }
        let g = &prep.geometry[r];
        regions.push(RegionResult {
            name: reg.name.clone(),
            knots_t: ts.clone(),
            rho_e: ph.rho_e[r].clone(),
            rho_p: ph.rho_p[r].clone(),
            std_e,
            std_p,
            pixels: prep.pixels[r].0,
            clipped: prep.pixels[r].1,
            t_min: g.t_min,
            t_max: g.t_max,
        });
    }
    // Light "auto": the spread of the plausible lights widens the std (light_search.rs).
    let light_search = search.as_ref().map(|search| {
        let (report, warning) =
            search.widen_std(&mut regions, &ph, light_dir, unc.noise * unc.noise);
        warnings.push(warning);
        report
    });
    let exposure_rel_std = layout.exposure.map(|i| unc.std_q[i]).unwrap_or(0.0);
    let ambient_log_std = marginal
        .as_ref()
        .map(|m| m.log_ambient_rms(ph.ambient))
        .unwrap_or(0.0);
    // The ambient level is pinned only where the scene shows light that the key light cannot
    // explain (shadowed hair, several strand directions, a card AND a given exposure); a flat
    // swatch under one light mostly leaves it to its prior. Say so when the data did not
    // narrow the prior at least by half.
    if layout.ambient.is_some() && ambient_log_std > 0.5 * AMBIENT_PRIOR.1 {
        // What the levels that fit about as well say about the melanin (the spread in the std).
        let spread = marginal.as_ref().map(|m| {
            let (lo, hi, per) = m.plausible();
            let regs: Vec<String> = spec
                .regions
                .iter()
                .zip(&per)
                .map(|(reg, r)| format!("region \"{}\" rho_e {:.3}-{:.3}, rho_p {:.3}-{:.3}", reg.name, r[0], r[1], r[2], r[3]))
                .collect();
            format!("; levels {lo:.4} to {hi:.4} fit about as well (within 2 std), and over them the melanin spans {}", regs.join(", "))
        });
        warnings.push(format!(
            "ambient unidentified: the photo hardly constrains the ambient level; it was fitted as {:.3} of the light (x/ {:.1} at 1 std) mostly from its prior ({} x/ 10){}; the melanin std includes that uncertainty; give `model.ambient` if the scene's ambient-to-key ratio is known",
            ph.ambient,
            ambient_log_std.exp(),
            AMBIENT_PRIOR.0,
            spread.unwrap_or_default()
        ));
    }
    warnings.extend(crate::objective::environment_unidentified(
        &layout, &unc.std_q, &ph,
    ));
    stage("uncertainty", &mut t, &mut times);

    let pred = obj.predict(&ph);
    let observations_rep: Vec<ObservationReport> = obj
        .obs
        .iter()
        .zip(&pred)
        .map(|(o, p)| ObservationReport {
            region: o.region,
            t: o.t,
            pixels: o.pixels,
            observed: o.mean,
            predicted: *p,
        })
        .collect();

    // Warnings.
    let exposure_source = match spec.exposure {
        Exposure::Value(_) => "value",
        Exposure::Reference { .. } => "reference",
        Exposure::Chart(_) => "chart",
        Exposure::Auto => "highlights",
    };
    if exposure_model == ExposureModel::Auto {
        // Share of the predicted light that is the colourless R lobe, at its best bin.
        let share = obj
            .obs
            .iter()
            .enumerate()
            .map(|(i, o)| {
                let dw = obj.weights(&ph, i);
                let s = obj.sigma_at(&ph, o.region, o.t);
                let tot = obj.response(&o.light, o.r_lobe, &dw, &ph, s[1]);
                if tot > 0.0 {
                    ph.specular * dw.1 * o.r_lobe / tot
                } else {
                    0.0
                }
            })
            .fold(0.0f64, f64::max);
        if share < 0.15 || exposure_rel_std > 0.15 {
            warnings.push(format!(
                "no highlight: exposure \"auto\" found no clear colourless R highlight (its share of the light is at most {:.0}%; exposure std {:.0}%): exposure and darkness are confounded, so the melanin is only as good as the exposure, and the photo's white balance is taken as the light's colour; what is missing is a colour chart, a grey or white card (`exposure.reference`), a flash or a known exposure value",
                100.0 * share,
                100.0 * exposure_rel_std
            ));
        }
    }
    let clipped_total: usize = regions.iter().map(|r| r.clipped).sum();
    if clipped_total > 0 {
        let all: usize = regions.iter().map(|r| r.clipped + r.pixels).sum();
        warnings.push(format!(
            "clipped pixels: {clipped_total} of {all} region pixels ({:.1}%) are clipped and left out of the fit",
            100.0 * clipped_total as f64 / all as f64
        ));
    }
    for (r, reg) in regions.iter().enumerate() {
        if reg.pixels < FEW_PIXELS {
            warnings.push(format!(
                "few pixels: region \"{}\" has only {} usable pixels; its means are noisy",
                reg.name, reg.pixels
            ));
        }
        let h = if spec.knots > 1 {
            0.5 / (spec.knots - 1) as f64
        } else {
            0.5
        };
        for (k, &tk) in reg.knots_t.iter().enumerate() {
            if spec.knots > 1 && (tk < reg.t_min - h || tk > reg.t_max + h) {
                warnings.push(format!(
                    "unidentifiable knot: region \"{}\" knot t = {:.2} lies outside the observed t-range [{:.2}, {:.2}]; its value (rho_e {:.3}, rho_p {:.3}) only follows its neighbours",
                    reg.name, tk, reg.t_min, reg.t_max, reg.rho_e[k], reg.rho_p[k]
                ));
            }
        }
        let dark: Vec<usize> = (0..spec.knots)
            .filter(|&k| reg.rho_e[k] > DARK_RHO_E)
            .collect();
        if !dark.is_empty() {
            let k = dark[0];
            warnings.push(format!(
                "dark hair: region \"{}\" has rho_e {:.2} +- {:.2} (at t = {:.2}): little body colour reaches the camera (mostly the neutral R sheen), so rho_e is loosely determined; trust the std, not the digits",
                reg.name, reg.rho_e[k], reg.std_e[k], reg.knots_t[k]
            ));
        }
        let g = &prep.geometry[r];
        if g.low_coherence_fraction > 0.5 {
            warnings.push(format!(
                "weak orientation: region \"{}\": {:.0}% of its pixels show no clear strand direction (coherence < {}); they use the region's dominant direction",
                reg.name,
                100.0 * g.low_coherence_fraction,
                crate::binning::COHERENCE_MIN
            ));
        }
    }
    if unc.n_data <= layout.len {
        warnings.push(format!(
            "underdetermined: {} observations for {} unknowns; the std comes from the priors",
            unc.n_data, layout.len
        ));
    }
    let loss = unc.rss / unc.n_data.max(1) as f64;
    let white_balance = ph.exposure;
    let _ = white_balance;
    let mean_light_depth = obj.mean_light_depth(&ph);
    Ok(FitState {
        spec: spec.clone(),
        width: photo.width,
        height: photo.height,
        regions,
        geometry: prep.geometry,
        physical: ph,
        depth_law,
        mean_light_depth,
        observations: observations_rep,
        light_dir,
        light_source,
        light_search,
        exposure_source,
        chart,
        decoding: match &photo.transfer {
            crate::photo::Transfer::Srgb => "srgb",
            crate::photo::Transfer::Linear => "linear",
            crate::photo::Transfer::Code => "codes",
            crate::photo::Transfer::Response(_) => "chart",
        },
        response: match &photo.transfer {
            crate::photo::Transfer::Response(r) => Some(r.clone()),
            _ => None,
        },
        exposure_rel_std,
        ambient_source: if layout.ambient.is_some() {
            "fitted"
        } else {
            "given"
        },
        ambient_log_std,
        random_starts,
        random_seed: opts.seed,
        best_cost: sol.cost,
        loss,
        iterations: sol.iterations,
        seconds: t_all.elapsed().as_secs_f64(),
        times,
        warnings,
        noise: unc.noise,
        tables,
    })
}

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
    if std::env::var_os("MELANIN_FIT_DEBUG").is_some() {
        for (n, w) in nodes.iter().zip(&weights) {
            eprintln!(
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

fn prepare(
    spec: &FitSpec,
    photo: &Photo,
    px: &[crate::spec::RegionPixels],
    config: SurrogateConfig,
) -> Result<Prepared, FitError> {
    let geometry: Vec<RegionGeometry> = spec
        .regions
        .iter()
        .zip(px)
        .map(|(reg, p)| region_geometry(photo, reg, p, config.angle_bins))
        .collect();
    let mut bins = Vec::new();
    for (r, g) in geometry.iter().enumerate() {
        let b = t_bins(photo, g, r, spec.knots);
        if b.is_empty() {
            return Err(FitError::Input(format!(
                "regions[{r}] (\"{}\"): too few usable pixels ({}) to fit",
                spec.regions[r].name,
                g.pixels.len()
            )));
        }
        // A region whose pixels average to no light in some channel (an all-black photo, or a
        // float file after a black-level subtraction gone wrong) carries no information about
        // its melanin: refuse it rather than fit noise around zero.
        let (mut sum, mut n) = ([0.0f64; 3], 0.0f64);
        for bin in &b {
            let m = bin.members.len() as f64;
            for (a, v) in sum.iter_mut().zip(bin.mean) {
                *a += v * m;
            }
            n += m;
        }
        let mean = sum.map(|v| v / n.max(1.0));
        if mean.iter().any(|v| !v.is_finite() || *v <= 0.0) {
            return Err(FitError::Input(format!(
                "regions[{r}] (\"{}\"): its pixels average to linear ({:.3e}, {:.3e}, {:.3e}), not above 0 in every channel: the photo shows no light from this hair (an all-black image, or negative values in a float file?)",
                spec.regions[r].name, mean[0], mean[1], mean[2]
            )));
        }
        bins.extend(b);
    }
    let pixels = px.iter().map(|p| (p.pixels.len(), p.clipped)).collect();
    Ok(Prepared {
        geometry,
        bins,
        pixels,
    })
}

impl FitState {
    /// Per-pixel prediction of region r (the surrogate's pixel model with the fitted melanin,
    /// exposure, ambient and depth): (pixel index, linear RGB).
    pub fn predict_pixels(&self, r: usize) -> Vec<(u32, [f64; 3])> {
        let ph = &self.physical;
        use rayon::prelude::*;
        self.geometry[r]
            .pixels
            .par_iter()
            .map(|p| {
                // The pixel's own light depth (its angle bin's, by the occlusion law, unless the
                // spec gave one number).
                let k = if self.depth_law {
                    self.tables.light_depth[p.bin as usize] / DEFAULT_DEPTH
                } else {
                    1.0
                };
                let dw = depth_weights(ph.depth * k, self.tables.config.layers);
                let t = p.t as f64;
                let s = melanin_physics::absorption::sigma_a_rho(
                    crate::objective::curve(&ph.rho_e[r], t),
                    crate::objective::curve(&ph.rho_p[r], t),
                );
                let light = self.tables.light[p.bin as usize]
                    .as_ref()
                    .expect("needed bin built");
                let r_lobe = self.tables.r_lobe[p.bin as usize];
                let up =
                    crate::surrogate::bin_centre(p.bin as usize, self.tables.config.angle_bins)
                        .sin();
                let v = [0, 1, 2].map(|c| {
                    let mut v = (ph.specular - 1.0) * r_lobe * dw[0];
                    // As in Objective::response: no negative radiance.
                    for (j, w) in dw.iter().enumerate() {
                        v += w * light[j].eval(s[c]);
                    }
                    v += crate::objective::environment_response(
                        &self.tables,
                        &self.tables.ambient,
                        ph,
                        up,
                        s[c],
                        c,
                    );
                    ph.exposure[c] * v.max(0.0)
                });
                (p.index, v)
            })
            .collect()
    }

    /// White balance: the per-channel exposure over its mean (1, 1, 1 unless a reference patch
    /// set it).
    pub fn white_balance(&self) -> [f64; 3] {
        let e = self.physical.exposure;
        let m = (e[0] + e[1] + e[2]) / 3.0;
        e.map(|v| v / m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::FitSpec;
    use crate::surrogate::tests::ToyPhysics;
    use crate::surrogate::{angle_bin, build_tables};

    /// A photo made by the pixel model itself with the toy physics (a round trip of the
    /// machinery: binning, tables, solver, uncertainty; NOT a validation of the physics, which
    /// the tests on renders of `melanin render` do).
    fn round_trip_photo(
        rho_e: impl Fn(f64) -> f64,
        rho_p: impl Fn(f64) -> f64,
        x: f64,
        light: DVec3,
    ) -> Photo {
        round_trip_photo_ambient(rho_e, rho_p, x, light, 0.03)
    }

    /// [`round_trip_photo`] with the ambient level W / E `ambient`.
    fn round_trip_photo_ambient(
        rho_e: impl Fn(f64) -> f64,
        rho_p: impl Fn(f64) -> f64,
        x: f64,
        light: DVec3,
        ambient: f64,
    ) -> Photo {
        let (w, h) = (48, 200);
        let cfg = SurrogateConfig::default();
        let mut need = vec![false; cfg.angle_bins];
        let bin = angle_bin(1.5 * std::f64::consts::PI, cfg.angle_bins);
        need[bin] = true;
        let tabs = build_tables(&ToyPhysics, light, &need, cfg);
        // The fitter's own depth for this light and strand direction (round trip).
        let dw = depth_weights(tabs.light_depth[bin], cfg.layers);
        let mut rgb = Vec::new();
        for y in 0..h {
            let t = (y as f64 + 0.5) / h as f64;
            let s = melanin_physics::absorption::sigma_a_rho(rho_e(t), rho_p(t));
            let v = s.map(|sc| {
                let l = &tabs.light[bin].as_ref().unwrap();
                ((0..cfg.layers).map(|j| dw[j] * l[j].eval(sc)).sum::<f64>()
                    + ambient * tabs.ambient.eval(sc))
                    * x
            });
            for xx in 0..w {
                // Strand texture: mean 1 over each 4 px period, so crop means are unbiased.
                let m = 1.0 + 0.3 * (xx as f64 * std::f64::consts::TAU / 4.0).sin();
                rgb.push(v.map(|c| (c * m) as f32));
            }
        }
        Photo::from_linear(w, h, rgb)
    }

    fn spec_json(exposure: &str, knots: usize) -> FitSpec {
        FitSpec::from_json(
            &format!(
                r#"{{"photo": "x.png", "light": {{"direction": [-0.3, 0.45, 0.84]}}, "exposure": {exposure},
                "regions": [{{"name": "a", "rects": [[0, 0, 48, 200]], "root": [24, 0], "tip": [24, 200]}}], "knots": {knots}}}"#
            ),
            std::path::Path::new(""),
            None,
        )
        .unwrap()
    }

    #[test]
    fn round_trip_recovers_curves_with_given_exposure() {
        let l = DVec3::new(-0.3, 0.45, 0.84).normalize();
        let photo = round_trip_photo(|t| 0.10 + 0.12 * t, |_| 0.06, 3.0, l);
        let spec = spec_json(r#"{"value": 3.0}"#, 2);
        let st = run_fit(
            &spec,
            &photo,
            &ToyPhysics,
            SurrogateConfig::default(),
            &mut |_| {},
        )
        .unwrap();
        let r = &st.regions[0];
        assert!(
            (r.rho_e[0] - 0.10).abs() < 0.01 && (r.rho_e[1] - 0.22).abs() < 0.01,
            "{:?}",
            r.rho_e
        );
        assert!(
            (r.rho_p[0] - 0.06).abs() < 0.02 && (r.rho_p[1] - 0.06).abs() < 0.02,
            "{:?}",
            r.rho_p
        );
        for k in 0..2 {
            assert!(r.std_e[k] > 0.0 && r.std_e[k] < 0.05, "{:?}", r.std_e);
        }
        assert!(st.loss < 1.0, "loss {}", st.loss);
    }

    #[test]
    fn round_trip_is_deterministic_and_auto_exposure_is_close() {
        let l = DVec3::new(-0.3, 0.45, 0.84).normalize();
        let photo = round_trip_photo(|_| 0.15, |_| 0.1, 2.0, l);
        let spec = spec_json(r#""auto""#, 1);
        let a = run_fit(
            &spec,
            &photo,
            &ToyPhysics,
            SurrogateConfig::default(),
            &mut |_| {},
        )
        .unwrap();
        let b = run_fit(
            &spec,
            &photo,
            &ToyPhysics,
            SurrogateConfig::default(),
            &mut |_| {},
        )
        .unwrap();
        assert_eq!(a.regions[0].rho_e, b.regions[0].rho_e);
        assert_eq!(a.physical.exposure, b.physical.exposure);
        let r = &a.regions[0];
        // The truth lies within 2 std (exposure and darkness trade off; the std must say so).
        assert!(
            (r.rho_e[0] - 0.15).abs() < 2.0 * r.std_e[0].max(0.005),
            "{:?} {:?}",
            r.rho_e,
            r.std_e
        );
    }

    #[test]
    fn unknown_ambient_std_covers_the_levels_the_photo_cannot_tell_apart() {
        // The same hair under ambients from 0.3% to 20% of the key (the key's own diffuse share
        // on a card is cos / pi = 0.27), exposed by a grey card beside it, the ambient left to
        // the fit. The card's radiance is albedo (cos / pi + a) per unit key irradiance, so the
        // exposure the fit infers follows the ambient it assumes: the photo's three colour
        // numbers meet rho_e, rho_p, the R scale and the ambient, and the level comes mostly
        // from its prior (0.01 x/ 10). At a low level the pixels hardly depend on it
        // (d ln X / d ln a = a / (0.27 + a)), so a std linearised there misses what a level
        // of 0.1-0.2 does; the truth must lie within 2 reported std for every level. Measured:
        // z = 0.1 / 0.9 / 1.5 (rho_e; rho_p alike); the linearised std gave 0.2 / 1.7 / 2.8.
        let l = DVec3::new(-0.3, 0.45, 0.84).normalize();
        let spec = FitSpec::from_json(
            r#"{"photo": "x.png", "light": {"direction": [-0.3, 0.45, 0.84]},
                "exposure": {"reference": {"rect": [50, 10, 12, 12], "albedo": 0.18}},
                "regions": [{"name": "a", "rects": [[0, 0, 48, 200]], "root": [24, 0], "tip": [24, 200]}], "knots": 1}"#,
            std::path::Path::new(""),
            None,
        )
        .unwrap();
        let x = 2.0;
        for amb in [0.003, 0.1, 0.2] {
            let hair = round_trip_photo_ambient(|_| 0.12, |_| 0.08, x, l, amb);
            // The hair in columns 0-47, a card of albedo 0.18 facing the camera in 48-63.
            let card = (0.18 * x * (l.z / std::f64::consts::PI + amb)) as f32;
            let (w, h) = (64, hair.height);
            let mut rgb = Vec::with_capacity(w * h);
            for y in 0..h {
                for xx in 0..w {
                    rgb.push(if xx < hair.width {
                        hair.rgb[y * hair.width + xx]
                    } else {
                        [card; 3]
                    });
                }
            }
            let photo = Photo::from_linear(w, h, rgb);
            let st = run_fit(
                &spec,
                &photo,
                &ToyPhysics,
                SurrogateConfig::default(),
                &mut |_| {},
            )
            .unwrap();
            let r = &st.regions[0];
            eprintln!(
                "ambient {amb}: fit {:.4} x/ {:.2}, rho_e {:.3} +- {:.3}, rho_p {:.3} +- {:.3}",
                st.physical.ambient,
                st.ambient_log_std.exp(),
                r.rho_e[0],
                r.std_e[0],
                r.rho_p[0],
                r.std_p[0]
            );
            assert!(
                (r.rho_e[0] - 0.12).abs() <= 2.0 * r.std_e[0],
                "ambient {amb}: rho_e {} +- {}",
                r.rho_e[0],
                r.std_e[0]
            );
            assert!(
                (r.rho_p[0] - 0.08).abs() <= 2.0 * r.std_p[0],
                "ambient {amb}: rho_p {} +- {}",
                r.rho_p[0],
                r.std_p[0]
            );
            assert!(st.ambient_log_std > 0.0 && st.ambient_log_std.is_finite());
        }
    }
}
