//! The fit pipeline: region pixels, orientation and binning, tables of the surrogate, (light
//! search,) optimisation, uncertainty (the ambient's profile when it is fitted), warnings and
//! the fit state.
use super::ambient::ambient_marginal;
use super::inputs::prepare;
use super::warnings::quality_warnings;
use super::{FitError, FitState, ObservationReport, RegionResult, StartEnd};
use crate::binning::{depth_scales, needed_bins, observations};
use crate::objective::{knot_ts, ExposureModel, Layout, Objective, Physical, AMBIENT_PRIOR};
use crate::photo::Photo;
use crate::solver::{lbfgs, solve_with, FitOptions, MAX_ITERS};
use crate::spec::{
    region_pixels, Ambient, Depth, Exposure, FitSpec, Light, Specular, DEFAULT_DEPTH,
};
use crate::surrogate::{build_ambient, build_tables_with_ambient, PixelPhysics, SurrogateConfig};
use crate::uncertainty::{gauss_newton, rho_std};
use glam::DVec3;
use std::time::Instant;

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
            let cal = crate::chart::calibrate(photo, c, |v| photo.code_of(v))
                .map_err(|e| FitError::Input(e.0))?;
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
    warnings.extend(quality_warnings(
        spec,
        &obj,
        &ph,
        exposure_rel_std,
        &regions,
        &prep.geometry,
        &unc,
    ));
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
