//! Running the suite: each case prepared (scene, render, photo, spec), fitted under a deadline,
//! judged, and re-rendered with the fitted melanin for the Delta E00 a user would see.
use super::*;

/// Options of a suite run.
#[derive(Clone, Debug)]
pub struct RegressOptions {
    /// The data folder (for data/tressfx_ponytail).
    pub data_dir: PathBuf,
    /// Keep every case's scene, photo, spec and fit here; None: a temporary folder, removed.
    pub keep_dir: Option<PathBuf>,
    /// Only the cases whose name contains this.
    pub filter: Option<String>,
}

/// The data folder: `./data` when it holds the ponytail, else the workspace's own.
pub fn default_data_dir() -> PathBuf {
    let local = PathBuf::from("data");
    if local.join("tressfx_ponytail").is_dir() {
        return local;
    }
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("data")
}

/// Runs a suite. `progress(i, n, report)` is called after each case.
pub fn run_suite(
    suite: Suite,
    opts: &RegressOptions,
    progress: &mut dyn FnMut(usize, usize, &CaseReport),
) -> Result<SuiteReport, EvalError> {
    let t0 = Instant::now();
    let list: Vec<Case> = cases(suite)
        .into_iter()
        .filter(|c| opts.filter.as_deref().is_none_or(|f| c.name.contains(f)))
        .collect();
    if list.is_empty() {
        return Err(EvalError::Input(format!(
            "no case of the {suite:?} suite matches {:?}",
            opts.filter.as_deref().unwrap_or("")
        )));
    }
    let (root, temporary) = match &opts.keep_dir {
        Some(d) => (d.clone(), false),
        None => (
            std::env::temp_dir().join(format!(
                "melanin-regress-{}-{}",
                std::process::id(),
                unique()
            )),
            true,
        ),
    };
    std::fs::create_dir_all(&root)
        .map_err(|e| EvalError::Write(format!("cannot create {}: {e}", root.display())))?;
    let tp = Instant::now();
    let physics = Arc::new(RenderPhysics::new(
        melanin_physics::fiber_config::FiberConfig::default(),
    ));
    let physics_seconds = tp.elapsed().as_secs_f64();
    let mut reports = Vec::new();
    let n = list.len();
    let mut result = Ok(());
    for (i, case) in list.iter().enumerate() {
        match run_case(case, suite, &root.join(case.name), &opts.data_dir, &physics) {
            Ok(r) => {
                progress(i, n, &r);
                reports.push(r);
            }
            Err(e) => {
                result = Err(e.context(format_args!("case {}", case.name)));
                break;
            }
        }
    }
    if temporary {
        let _ = std::fs::remove_dir_all(&root);
    }
    result?;
    let suite_failures = std_ladder(&list, &reports);
    let expected_failures = reports
        .iter()
        .filter(|r| !r.pass && r.expected_failure.is_some())
        .count();
    let failed = reports
        .iter()
        .filter(|r| !r.pass && r.expected_failure.is_none())
        .count();
    Ok(SuiteReport {
        schema: SCHEMA,
        suite,
        passed: reports.iter().filter(|r| r.pass).count(),
        failed,
        expected_failures,
        tolerances: json!({
            "rho_abs": RHO_TOL, "curve_rms": CURVE_RMS_TOL, "dark_sigmas": DARK_SIGMAS,
            "body_colour": format!("red sigma_a <= {:.3} per radius (rho_e {DARK_RHO_E}, rho_p 0)", body_limit())
        }),
        physics_seconds,
        total_seconds: t0.elapsed().as_secs_f64(),
        cases: reports,
        suite_failures,
    })
}

/// A case's scene, render and photo, and the fit spec a user would write for it.
pub struct CasePhoto {
    pub scene: SceneFile,
    /// The clean render (linear radiance) with its AOVs.
    pub render: RenderOutput,
    pub render_seconds: f64,
    /// Photo value per unit radiance, and the exposure the spec gives (gain x irradiance).
    pub gain: f64,
    pub exposure_true: f64,
    pub card: Option<[usize; 4]>,
    pub photo_path: PathBuf,
    pub spec_path: PathBuf,
    /// The spec's JSON (written to `spec_path`).
    pub spec_json: Value,
}

/// Renders a case and writes its photo and fit spec in `dir` (created).
pub fn prepare_case(case: &Case, dir: &Path, data_dir: &Path) -> Result<CasePhoto, EvalError> {
    std::fs::create_dir_all(dir)
        .map_err(|e| EvalError::Write(format!("cannot create {}: {e}", dir.display())))?;
    let scene = scene_json(case, data_dir, &case.regions)?;
    if scene.get("scalp").is_some() {
        write_scalp_texture(&dir.join("scalp.png"))?;
    }
    let scene_path = dir.join("scene.json");
    write_json_atomic(&scene_path, &scene)?;
    let t = Instant::now();
    let (sf, out) = render_scene(&scene_path)?;
    let render_seconds = t.elapsed().as_secs_f64();

    let plan = plan_photo(case, &out)?;
    let photo_path = dir.join(format!("photo.{}", case.format.ext()));
    write_photo(case, &out, &plan, &photo_path)?;

    let exposure_true = plan.gain * case.irradiance;
    let exposure = match case.exposure {
        ExposureKind::Value => json!({"value": exposure_true}),
        ExposureKind::Card => {
            json!({"reference": {"rect": plan.card.expect("card placed"), "albedo": CARD_ALBEDO}})
        }
        ExposureKind::Auto => json!("auto"),
    };
    let exposure = if plan.chart.is_empty() {
        exposure
    } else {
        let rects: Vec<[usize; 4]> = plan.chart.iter().map(|c| c.0).collect();
        json!({"chart": {"kind": "colorchecker24", "patches": rects}})
    };
    let light = if case.light_auto {
        json!("auto")
    } else {
        json!({"direction": case.light})
    };
    let mut spec_json = json!({
        "photo": photo_path.file_name().and_then(|n| n.to_str()).unwrap_or("photo"),
        "light": light,
        "exposure": exposure,
        "regions": spec_regions(case, &out, dir)?,
        "knots": case.knots,
    });
    if !plan.chart.is_empty() {
        spec_json["photo_encoding"] = json!("chart");
    }
    let mut model = serde_json::Map::new();
    if case.ambient_known {
        model.insert("ambient".into(), json!(case.ambient));
    }
    // The swatches hang free in a uniform environment, which also lights them through the hair from
    // behind (docs/reference.md, "Ambient" of the fitter): what a user states for such a photo. The
    // fitter then uses its calibrated count of fibres behind (spec::BEHIND_FIBRES).
    if matches!(case.hair, Hair::Swatch { .. }) && case.ambient > 0.0 {
        model.insert("ambient_behind".into(), json!(true));
    }
    if !model.is_empty() {
        spec_json["model"] = Value::Object(model);
    }
    let spec_path = dir.join("spec.json");
    write_json_atomic(&spec_path, &spec_json)?;
    Ok(CasePhoto {
        scene: sf,
        render: out,
        render_seconds,
        gain: plan.gain,
        exposure_true,
        card: plan.card,
        photo_path,
        spec_path,
        spec_json,
    })
}

/// Runs one case in `dir` (created). Errors are failures of the machinery (a render or a
/// file), not of the fit's accuracy, which the report carries.
pub fn run_case(
    case: &Case,
    suite: Suite,
    dir: &Path,
    data_dir: &Path,
    physics: &Arc<RenderPhysics>,
) -> Result<CaseReport, EvalError> {
    let cp = prepare_case(case, dir, data_dir)?;
    let (sf, out, render_seconds, exposure_true, spec_path) = (
        &cp.scene,
        &cp.render,
        cp.render_seconds,
        cp.exposure_true,
        &cp.spec_path,
    );
    let l = glam::DVec3::from_array(case.light).normalize();
    // The fitter refusing the spec or the photo is a failed case, not a broken suite.
    let fitted = FitSpec::from_file(spec_path, None)
        .map_err(EvalError::from)
        .and_then(|spec| {
            let photo = melanin_fitting::fit::open_photo(&spec)?;
            let state = fit_with_deadline(spec, photo.clone(), physics.clone(), FIT_TIMEOUT)?;
            Ok((photo, state))
        });
    let (photo, state) = match fitted {
        Ok(v) => v,
        Err(e) => {
            return Ok(CaseReport {
                name: case.name.into(),
                what: case.what.into(),
                pass: false,
                failures: vec![format!("the fit failed: {e}")],
                expected_failure: case.expected_failure.map(String::from),
                regions: Vec::new(),
                delta_e00_fit: f64::NAN,
                delta_e00_rerender: None,
                render_seconds,
                fit_seconds: f64::NAN,
                rerender_seconds: None,
                exposure_true,
                exposure_fit: [f64::NAN; 3],
                exposure_source: String::new(),
                light_true: l.to_array(),
                light_fit: [f64::NAN; 3],
                photo: photo_label(case),
                warnings: Vec::new(),
            })
        }
    };
    let quality = compare::quality(&state, &photo);
    let doc = melanin_fitting::result::to_json(&state, &quality);
    melanin_fitting::result::write_json(&doc, &dir.join("fit.json"))?;

    let mut failures = Vec::new();
    let regions: Vec<RegionReport> = case
        .regions
        .iter()
        .zip(&state.regions)
        .map(|(truth, fit)| judge(truth, fit, case.knots, !case.ambient_known, &mut failures))
        .collect();

    let (delta_e00_rerender, rerender_seconds) = if suite == Suite::Full {
        let t = Instant::now();
        let de = rerender_delta_e(sf, &state, out, cp.gain)?;
        (Some(de), Some(t.elapsed().as_secs_f64()))
    } else {
        (None, None)
    };
    Ok(CaseReport {
        name: case.name.into(),
        what: case.what.into(),
        pass: failures.is_empty(),
        failures,
        expected_failure: case.expected_failure.map(String::from),
        regions,
        delta_e00_fit: quality.delta_e00_per_pixel_mean,
        delta_e00_rerender,
        render_seconds,
        fit_seconds: state.seconds,
        rerender_seconds,
        exposure_true,
        exposure_fit: state.physical.exposure,
        exposure_source: state.exposure_source.into(),
        light_true: l.to_array(),
        light_fit: state.light_dir.to_array(),
        photo: photo_label(case),
        warnings: state.warnings.clone(),
    })
}

pub(super) fn photo_label(case: &Case) -> String {
    format!(
        "{} {}x{} {} spp{}",
        case.format.label(),
        case.size,
        case.size,
        case.spp,
        if case.noise { " + noise" } else { "" }
    )
}

/// Seconds a case's fit may take before the suite records it as failed and moves on.
pub const FIT_TIMEOUT: f64 = 180.0;

/// Runs the fit on its own thread and waits at most `timeout` seconds. A fit that does not
/// finish is abandoned (its thread runs on until the process ends) and reported as an error.
pub(super) fn fit_with_deadline(
    spec: FitSpec,
    photo: Photo,
    physics: Arc<RenderPhysics>,
    timeout: f64,
) -> Result<FitState, EvalError> {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let r = run_fit(
            &spec,
            &photo,
            physics.as_ref(),
            SurrogateConfig::default(),
            &mut |_| {},
        )
        .map_err(EvalError::from);
        let _ = tx.send(r);
    });
    match rx.recv_timeout(std::time::Duration::from_secs_f64(timeout)) {
        Ok(r) => r,
        Err(std::sync::mpsc::RecvTimeoutError::Timeout) => Err(EvalError::Fit(format!(
            "the fit did not finish within {timeout:.0} s (abandoned)"
        ))),
        Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
            Err(EvalError::Fit("the fit panicked".into()))
        }
    }
}

/// The fitted melanin as scene curves (linear between knots; a constant for one knot).
pub fn fitted_melanin(state: &FitState) -> FitMelanin {
    let c = |t: &[f64], v: &[f64]| {
        if v.len() == 1 {
            Curve::Constant(v[0].clamp(0.0, 1.0))
        } else {
            Curve::Linear(
                t.iter()
                    .zip(v)
                    .map(|(&t, &v)| (t, v.clamp(0.0, 1.0)))
                    .collect(),
            )
        }
    };
    FitMelanin {
        regions: state
            .regions
            .iter()
            .map(|r| {
                (
                    r.name.clone(),
                    c(&r.knots_t, &r.rho_e),
                    c(&r.knots_t, &r.rho_p),
                )
            })
            .collect(),
    }
}

/// Mean Delta E00 over hair pixels (coverage >= 0.5) between the clean truth render and a
/// re-render with the fitted melanin (same geometry, samples and lights), both at the photo's
/// gain.
pub(super) fn rerender_delta_e(
    sf: &SceneFile,
    state: &FitState,
    truth: &RenderOutput,
    gain: f64,
) -> Result<f64, EvalError> {
    let mut sf2 = sf.clone();
    let _ = sf2.apply_fit(&fitted_melanin(state));
    let out = render_file(&sf2)?;
    Ok(image_delta_e(
        &truth.image.pixels,
        &out.image.pixels,
        &truth.coverage,
        gain,
    ))
}

/// Mean Delta E00 between two linear images over pixels with coverage >= 0.5, at `gain`;
/// NaN when the images or the coverage differ in size.
pub fn image_delta_e(a: &[[f64; 3]], b: &[[f64; 3]], coverage: &[f64], gain: f64) -> f64 {
    if a.len() != b.len() || a.len() != coverage.len() {
        return f64::NAN;
    }
    let (mut s, mut n) = (0.0, 0usize);
    for i in 0..a.len() {
        if coverage[i] >= 0.5 {
            s += compare::delta_e00(a[i].map(|v| v * gain), b[i].map(|v| v * gain));
            n += 1;
        }
    }
    if n == 0 {
        f64::NAN
    } else {
        s / n as f64
    }
}
