//! The fit side of the bench: every fit setting and skip on the ombre photo and a black one.
use super::*;

/// The fit side: every fit setting and skip on the ombre photo (and a black one), timed
/// against the fine reference fit.
pub(super) fn bench_fit(
    opts: &BenchOptions,
    root: &Path,
    progress: &mut dyn FnMut(&str),
    tally: &mut Tally,
) -> Result<(), EvalError> {
    let q = opts.quick;
    let reps = opts.repeats.max(1);
    let Tally {
        rows,
        skips,
        plans,
        notes,
    } = tally;
    let fit_case = Case {
        knots: 3,
        ..regress::cases(regress::Suite::Full)
            .into_iter()
            .find(|c| c.name == "ombre")
            .ok_or_else(|| EvalError::Input("the suite has no ombre case".into()))?
    };
    let fit_case = if q {
        Case {
            size: 128,
            spp: 8,
            hair: Hair::Swatch {
                strands: 1200,
                seed: 1,
            },
            ..fit_case
        }
    } else {
        fit_case
    };
    progress("fit: rendering the photo");
    let fdir = root.join("fit_ombre");
    let cp = regress::prepare_case(&fit_case, &fdir, &opts.data_dir)?;
    let base = |family: &'static str, name: String| FSet {
        family,
        name,
        table: TableResolution::default(),
        config: SurrogateConfig::default(),
        photo: cp.photo_path.clone(),
        spec: cp.spec_path.clone(),
        plan: None,
    };
    let fref = FSet {
        config: fine_config(),
        ..base(
            "reference",
            "fine surrogate (72 bins, 96 sigma, 12 layers, 6x12 ambient)".into(),
        )
    };
    let scene_name = format!("ombre {}px", fit_case.size);
    let d = SurrogateConfig::default();
    let mut fsets = vec![base(
        "default",
        "fitter defaults (36 bins, 48 sigma, 8 layers)".into(),
    )];
    for n in if q { vec![12] } else { vec![12, 24] } {
        fsets.push(FSet {
            config: SurrogateConfig {
                sigma_nodes: n,
                ..d
            },
            ..base("surrogate", format!("{n} sigma nodes"))
        });
    }
    for n in if q { vec![12] } else { vec![12, 18] } {
        fsets.push(FSet {
            config: SurrogateConfig { angle_bins: n, ..d },
            ..base("surrogate", format!("{n} angle bins"))
        });
    }
    for n in [1usize, 3] {
        fsets.push(FSet {
            config: SurrogateConfig { tilt_nodes: n, ..d },
            ..base("surrogate", format!("{n} tilt nodes"))
        });
    }
    for n in [2usize, 4] {
        fsets.push(FSet {
            config: SurrogateConfig { layers: n, ..d },
            ..base("surrogate", format!("{n} depth layers"))
        });
    }
    fsets.push(FSet {
        table: table_coarse(),
        ..base("table", "dual table coarse (31x16)".into())
    });
    fsets.push(FSet {
        table: table_medium(),
        ..base("table", "dual table medium (91x32)".into())
    });
    for f in [2usize, 4] {
        let (p, s) = downsample_photo(&cp.photo_path, &cp.spec_json, f, &fdir)?;
        fsets.push(FSet {
            photo: p,
            spec: s,
            ..base("downsample", format!("photo downsampled {f}x"))
        });
    }
    progress(&format!(
        "fit: {} settings x {reps} rounds",
        fsets.len() + 1
    ));
    let mut all: Vec<&FSet> = vec![&fref];
    all.extend(fsets.iter());
    let mut results = run_fit_rounds(&all, reps).into_iter();
    let ref_run = results.next().expect("reference run");
    let ref_state = ref_run
        .state
        .map_err(|e| e.context("the reference fit failed"))?;
    rows.push(Row {
        side: "fit",
        scene: scene_name.clone(),
        family: "reference",
        setting: fref.name.clone(),
        seconds: median(&ref_run.runs),
        runs: ref_run.runs.clone(),
        error: 0.0,
        unit: "rho",
        error_truth: Some(truth_diff(&ref_state, &fit_case.regions)),
        reference: true,
        pareto: false,
        detail: ref_run.detail.clone(),
    });
    for (v, r) in fsets.iter().zip(results) {
        let (error, et) = match &r.state {
            Ok(st) => (
                fit_diff(st, &ref_state),
                Some(truth_diff(st, &fit_case.regions)),
            ),
            Err(e) => {
                notes.push(format!("fit setting {}: {e}", v.name));
                (f64::NAN, None)
            }
        };
        rows.push(Row {
            side: "fit",
            scene: scene_name.clone(),
            family: v.family,
            setting: v.name.clone(),
            seconds: median(&r.runs),
            runs: r.runs.clone(),
            error,
            unit: "rho",
            error_truth: et,
            reference: false,
            pareto: false,
            detail: r.detail.clone(),
        });
    }

    // Fit skips, each against the same fit without it.
    // `planner`: what the default fit plan (`melanin fit --explain`) decides.
    let fit_skip = |name: &str,
                    scene: &str,
                    planner: &str,
                    truth: &[RegionMelanin],
                    without: &FSet,
                    with: &FSet,
                    skips: &mut Vec<SkipRow>,
                    plans: &mut Vec<(String, String)>,
                    note: String| {
        let mut ab = run_fit_rounds(&[without, with], reps).into_iter();
        let (a, b) = (ab.next().expect("run"), ab.next().expect("run"));
        if let Some(t) = &b.plan_text {
            plans.push((format!("fit {scene}"), t.clone()));
        }
        let (ta, tb) = (median(&a.runs), median(&b.runs));
        let saved = paired_saving(&a.runs, &b.runs);
        let (err, note) = match (&a.state, &b.state) {
            (Ok(x), Ok(y)) => (fit_diff(y, x), note),
            (Err(e), Ok(_)) => (
                f64::NAN,
                format!("{note}; without the skip the fit stops: {e}"),
            ),
            (_, Err(e)) => (
                f64::NAN,
                format!("{note}; the fit with the skip failed: {e}"),
            ),
        };
        let both = a.state.is_ok() && b.state.is_ok();
        let in_std = match (&a.state, &b.state) {
            (Ok(x), Ok(y)) => Some(std_diff(y, x)),
            _ => None,
        };
        skips.push(SkipRow {
            side: "fit",
            skip: name.into(),
            scene: scene.into(),
            planner: planner.into(),
            estimate: None,
            estimated_saving: None,
            radiance_change: None,
            bound: None,
            seconds_without: a.state.is_ok().then_some(ta),
            seconds_with: b.state.is_ok().then_some(tb),
            saved_seconds: both.then_some(saved),
            saved_percent: both.then_some(100.0 * saved / ta),
            cpu_without: None,
            cpu_saved_percent: None,
            error_added: err,
            unit: "rho",
            truth_without: a.state.as_ref().ok().map(|x| truth_diff(x, truth)),
            truth_with: b.state.as_ref().ok().map(|y| truth_diff(y, truth)),
            error_in_std: in_std,
            note,
        });
    };
    let only = |o: FitPlanOptions| Some(o);
    let none_opts = FitPlanOptions {
        drop_empty_regions: false,
        remap_knots: false,
        deep_cut: false,
    };
    // Knots outside the observed t-range: the crop sees only the upper part of the swatch.
    progress("fit skips: knots outside the observed t-range");
    let mut partial = cp.spec_json.clone();
    if let Some(r) = partial["regions"][0]["rects"][0].as_array_mut() {
        let h = r[3].as_u64().unwrap_or(2);
        r[3] = serde_json::json!((h * 45 / 100).max(1));
    }
    partial["knots"] = serde_json::json!(4);
    let partial_path = fdir.join("spec_partial.json");
    regress::write_json_atomic(&partial_path, &partial)?;
    let pa = FSet {
        spec: partial_path.clone(),
        ..base("skip", "partial crop".into())
    };
    let pb = FSet {
        plan: only(FitPlanOptions {
            remap_knots: true,
            ..none_opts
        }),
        ..pa.clone()
    };
    fit_skip(
        "knots outside the observed t-range",
        "ombre, crop of the upper 45%, 4 knots",
        "skip",
        &fit_case.regions,
        &pa,
        &pb,
        skips,
        plans,
        "knots moved into the observed range (error: difference of the curves over it)".into(),
    );
    // A region with no usable pixel: a second region over a blown-out (clipped) patch.
    progress("fit skips: region with no pixels");
    let p = Photo::open(&cp.photo_path)?;
    let mut img = image::RgbImage::new(p.width as u32, p.height as u32);
    for y in 0..p.height {
        for x in 0..p.width {
            let v = p.at(x, y);
            img.put_pixel(
                x as u32,
                y as u32,
                image::Rgb(
                    v.map(|c| (melanin_fitting::photo::linear_to_srgb(c) * 255.0).round() as u8),
                ),
            );
        }
    }
    let (bw, bh) = ((p.width / 8).max(2), (p.height / 8).max(2));
    let (bx, by) = (p.width - bw - 1, p.height - bh - 1);
    for y in by..by + bh {
        for x in bx..bx + bw {
            img.put_pixel(x as u32, y as u32, image::Rgb([255, 255, 255]));
        }
    }
    let blown = fdir.join("photo_blown.png");
    melanin_fitting::photo::save_atomic(
        &blown,
        &image::DynamicImage::ImageRgb8(img),
        image::ImageFormat::Png,
    )?;
    let mut two = cp.spec_json.clone();
    let mut extra = two["regions"][0].clone();
    extra["name"] = serde_json::json!("blown");
    extra["rects"] = serde_json::json!([[bx, by, bw, bh]]);
    if let Some(a) = two["regions"].as_array_mut() {
        a.push(extra);
    }
    two["photo"] = serde_json::json!("photo_blown.png");
    let two_path = fdir.join("spec_blown.json");
    regress::write_json_atomic(&two_path, &two)?;
    let ea = FSet {
        spec: two_path.clone(),
        photo: blown.clone(),
        ..base("skip", "blown region".into())
    };
    let eb = FSet {
        plan: only(FitPlanOptions {
            drop_empty_regions: true,
            ..none_opts
        }),
        ..ea.clone()
    };
    fit_skip(
        "regions with no pixels",
        "ombre + a region over a clipped patch",
        "skip",
        &fit_case.regions,
        &ea,
        &eb,
        skips,
        plans,
        "the empty region is dropped and reported".into(),
    );
    // Deep-layer cut: on the ombre photo and on a black one.
    progress("fit skips: deep-layer cut");
    let ca = base("skip", "ombre".into());
    let cb = FSet {
        plan: only(FitPlanOptions {
            deep_cut: true,
            ..none_opts
        }),
        ..ca.clone()
    };
    fit_skip(
        "global multiple scattering of dark hair (surrogate deep layers)",
        "ombre (rho_e 0.22 -> 0.04)",
        "kept (no saving)",
        &fit_case.regions,
        &ca,
        &cb,
        skips,
        plans,
        format!("deep layers left at 0 where d_f a_f^n < {DEEP_CUT:.0e}"),
    );
    let black_case = Case {
        regions: vec![RegionMelanin {
            name: "hair".into(),
            eumelanin: Curve::Constant(0.49),
            pheomelanin: Curve::Constant(0.02),
            jitter: 0.1,
        }],
        knots: 1,
        ..fit_case.clone()
    };
    progress("fit skips: rendering the black photo");
    let bp = regress::prepare_case(&black_case, &root.join("fit_black"), &opts.data_dir)?;
    let ba = FSet {
        photo: bp.photo_path.clone(),
        spec: bp.spec_path.clone(),
        ..base("skip", "black".into())
    };
    let bb = FSet {
        plan: only(FitPlanOptions {
            deep_cut: true,
            ..none_opts
        }),
        ..ba.clone()
    };
    fit_skip(
        "global multiple scattering of dark hair (surrogate deep layers)",
        "black (rho_e 0.49)",
        "kept (no saving)",
        &black_case.regions,
        &ba,
        &bb,
        skips,
        plans,
        format!("deep layers left at 0 where d_f a_f^n < {DEEP_CUT:.0e}"),
    );
    skips.push(SkipRow {
        side: "fit",
        skip: "TT under front light".into(),
        scene: "-".into(),
        planner: "-".into(),
        estimate: None,
        estimated_saving: None,
        radiance_change: None,
        bound: None,
        seconds_without: None,
        seconds_with: None,
        saved_seconds: None,
        saved_percent: None,
        cpu_without: None,
        cpu_saved_percent: None,
        error_added: f64::NAN,
        unit: "rho",
        truth_without: None,
        truth_with: None,
        error_in_std: None,
        note: "not a fit-side option: the fitter evaluates the model only to build its surrogate tables (a few ms of a fit, like the deep-layer cut above, which saves nothing measurable); skipping a lobe there would save nothing and bias the fit. See the render-side TT rows".into(),
    });
    Ok(())
}
