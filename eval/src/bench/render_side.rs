//! The render side of the bench: every setting and planner skip on each scene.
use super::*;

/// The render side: every render setting and skip on the bench scenes, timed against the
/// reference setting.
pub(super) fn bench_render(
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
        notes: _,
    } = tally;
    let front_case = bench_case(
        "front",
        "brown swatch (0.20, 0.10), front light, ambient",
        (0.20, 0.10),
        q,
    );
    let dark_case = bench_case(
        "dark",
        "black swatch (0.49, 0.02), front light, ambient",
        (0.49, 0.02),
        q,
    );
    // A studio shot of black hair against a black backdrop: the environment is 0.05% of the
    // key light, so the planner skips it.
    let studio_case = Case {
        ambient: 0.0005,
        ..bench_case(
            "dark studio",
            "black swatch (0.49, 0.02), front light, ambient 0.05% of the light",
            (0.49, 0.02),
            q,
        )
    };
    let scenes = [
        RenderScene3 {
            name: "front",
            what: front_case.what,
            sf: bench_scene(&front_case, &root.join("front"), &opts.data_dir)?,
            size: front_case.size,
        },
        RenderScene3 {
            name: "dark",
            what: dark_case.what,
            sf: bench_scene(&dark_case, &root.join("dark"), &opts.data_dir)?,
            size: dark_case.size,
        },
        RenderScene3 {
            name: "dark studio",
            what: studio_case.what,
            sf: bench_scene(&studio_case, &root.join("dark_studio"), &opts.data_dir)?,
            size: studio_case.size,
        },
        RenderScene3 {
            name: "head zoom",
            what:
                "generated head, 20000 strands (quick: 6000), camera zoomed on the side, no ambient",
            sf: head_zoom_scene(&root.join("head_zoom"), q, 0.0)?,
            size: front_case.size,
        },
        RenderScene3 {
            name: "head zoom ambient",
            what: "the same head zoom with an ambient environment (5% of the light)",
            sf: head_zoom_scene(&root.join("head_zoom_ambient"), q, 0.15)?,
            size: front_case.size,
        },
    ];
    let ref_spp = if q { 32 } else { 64 };
    let def_spp = if q { 8 } else { 16 };
    for sc in &scenes {
        let full_rows = sc.name == "front";
        let reference = RSet::new(
            "reference",
            format!("{ref_spp} spp, default table, shadow rays"),
            ref_spp,
        );
        let default = RSet::new(
            "default",
            format!("{def_spp} spp (default settings)"),
            def_spp,
        );
        let mut sets: Vec<RSet> = vec![reference, default];
        if full_rows {
            for spp in if q {
                vec![1, 2, 4, 16]
            } else {
                vec![1, 2, 4, 8, 32]
            } {
                sets.push(RSet::new("spp", format!("{spp} spp"), spp));
            }
            sets.push(RSet {
                table: table_coarse(),
                ..RSet::new(
                    "table",
                    format!("dual table coarse (31x16), {def_spp} spp"),
                    def_spp,
                )
            });
            sets.push(RSet {
                table: table_medium(),
                ..RSet::new(
                    "table",
                    format!("dual table medium (91x32), {def_spp} spp"),
                    def_spp,
                )
            });
            sets.push(RSet {
                grid: true,
                ..RSet::new(
                    "shadows",
                    format!("density grid for n, {def_spp} spp"),
                    def_spp,
                )
            });
            for k in [8usize, 16] {
                sets.push(RSet {
                    ambient_dirs: Some(k),
                    ..RSet::new(
                        "ambient",
                        format!("{k} ambient directions, {def_spp} spp"),
                        def_spp,
                    )
                });
            }
            for f in [2u32, 4] {
                sets.push(RSet {
                    scale: f,
                    ..RSet::new(
                        "resolution",
                        format!("1/{f} resolution, {def_spp} spp"),
                        def_spp,
                    )
                });
            }
        }
        if !sc.name.starts_with("head zoom") {
            for t in [
                Term::Ambient,
                Term::Global,
                Term::Backscatter,
                Term::DirectTT,
                Term::DirectTRT,
            ] {
                sets.push(RSet {
                    off: vec![t],
                    ..RSet::new("terms", format!("{} off, {def_spp} spp", t.name()), def_spp)
                });
            }
        }
        sets.push(RSet {
            cull: Cull::Safe,
            ..RSet::new("cull", format!("frustum culling, {def_spp} spp"), def_spp)
        });
        if sc.name == "head zoom ambient" {
            sets.push(RSet {
                cull: Cull::IgnoreAmbient,
                ..RSet::new(
                    "cull",
                    format!("culling ignoring ambient occlusion, {def_spp} spp"),
                    def_spp,
                )
            });
        }
        sets.push(RSet {
            plan: true,
            ..RSet::new(
                "plan",
                format!(
                    "planner's plan (bound {:.0}%), {def_spp} spp",
                    100.0 * opts.bound
                ),
                def_spp,
            )
        });

        let results = run_rounds(&sc.sf, sc.size, &sets, reps, opts.bound, progress, sc.name)?;
        let (ref_runs, _, rref) = &results[0];
        let (def_runs, def_cpu, rdef) = &results[1];
        let gain = display_gain(&rref.out);
        let cov = rref.out.coverage.clone();
        let full_res = |o: &RenderOutput, scale: u32| -> Vec<[f64; 3]> {
            if scale == 1 {
                o.image.pixels.clone()
            } else {
                upsample(
                    &o.image.pixels,
                    o.image.width as usize,
                    o.image.height as usize,
                    scale as usize,
                )
            }
        };
        // The planner's decisions on this scene (without applying them).
        let ov = Overrides {
            mode: None,
            spp: Some(def_spp),
            width: Some(sc.size),
            height: Some(sc.size),
        };
        let planned = planner::build_planned(
            &sc.sf,
            &ov,
            &PlanOptions {
                bound: opts.bound,
                ..PlanOptions::default()
            },
            false,
        )?;
        plans.push((
            format!("render {} ({})", sc.name, sc.what),
            planned.plan.explain(),
        ));
        let decision =
            |t: Term| -> (String, Option<f64>, Option<f64>) {
                planned.plan.terms.iter().find(|d| d.term == t).map_or(
                    ("-".into(), None, None),
                    |d| {
                        (
                            if d.skip {
                                "skip"
                            } else if d.negligible {
                                "negligible, kept"
                            } else {
                                "keep"
                            }
                            .into(),
                            Some(d.share.iter().copied().fold(0.0, f64::max)),
                            Some(d.saving),
                        )
                    },
                )
            };
        let t_def = median(def_runs);
        let c_def = median(def_cpu);
        for (v, (runs, cpus, r)) in sets.iter().zip(&results) {
            let secs = median(runs);
            rows.push(Row {
                side: "render",
                scene: sc.name.into(),
                family: v.family,
                setting: v.name.clone(),
                seconds: secs,
                runs: runs.clone(),
                error: if v.family == "reference" {
                    0.0
                } else {
                    regress::image_delta_e(
                        &rref.out.image.pixels,
                        &full_res(&r.out, v.scale),
                        &cov,
                        gain,
                    )
                },
                unit: "dE00",
                error_truth: None,
                reference: v.family == "reference",
                pareto: false,
                detail: r.detail.clone(),
            });
            let added = regress::image_delta_e(
                &rdef.out.image.pixels,
                &full_res(&r.out, v.scale),
                &cov,
                gain,
            );
            let change = mean_change(&rdef.out.image.pixels, &full_res(&r.out, v.scale), &cov);
            let saved = paired_saving(def_runs, runs);
            let cpu_saved = paired_saving(def_cpu, cpus);
            let cpu_ok = c_def.is_finite() && c_def > 0.0 && cpu_saved.is_finite();
            let skip = |skip: String,
                        planner: String,
                        estimate: Option<f64>,
                        estimated_saving: Option<f64>,
                        bound: Option<f64>,
                        note: String| SkipRow {
                side: "render",
                skip,
                scene: sc.name.into(),
                planner,
                estimate,
                estimated_saving,
                radiance_change: Some(change),
                bound,
                seconds_without: Some(t_def),
                seconds_with: Some(secs),
                saved_seconds: Some(saved),
                saved_percent: Some(100.0 * saved / t_def),
                cpu_without: cpu_ok.then_some(c_def),
                cpu_saved_percent: cpu_ok.then(|| 100.0 * cpu_saved / c_def),
                error_added: added,
                unit: "dE00",
                truth_without: None,
                truth_with: None,
                error_in_std: None,
                note,
            };
            let bound = Some(opts.bound);
            match v.family {
                "terms" => {
                    let t = v.off[0];
                    let (dec, est, es) = decision(t);
                    let note = match t {
                        Term::Global => "applied as d_f = 0: its terms are not evaluated, but shadow rays still count crossings (a hook would use any-hit rays)".to_string(),
                        Term::Backscatter => "applied as d_b = 0".to_string(),
                        Term::DirectTT => "applied as direct_lobes[TT] = false: the lobe is not computed in the direct single scattering".to_string(),
                        Term::DirectTRT => "applied as direct_lobes[TRT] = false: the lobe (and the residual p >= 3) is not computed in the direct single scattering".to_string(),
                        Term::Ambient => "ambient = 0: no ambient density grids, no ambient shading".to_string(),
                    };
                    let s_cpu = if cpu_ok {
                        cpu_saved / c_def
                    } else {
                        saved / t_def
                    };
                    let note = format!(
                        "{note}; {}",
                        implied_cost(
                            t,
                            s_cpu,
                            &planned.built.scene,
                            &planned.built.settings,
                            planned.plan.lit_fraction
                        )
                    );
                    skips.push(skip(t.name().into(), dec, est, es, bound, note));
                }
                "cull" if v.cull == Cull::IgnoreAmbient => {
                    skips.push(skip(
                        "strands outside the view, ambient occlusion ignored".into(),
                        "refused".into(),
                        None,
                        None,
                        Some(0.0),
                        format!("not a planner option: with an ambient environment the planner keeps every strand; this row measures why ({})", r.detail),
                    ));
                }
                "cull" => {
                    let c = planned.plan.culling.as_ref();
                    let culled = c.map_or(0, |c| c.culled);
                    let mut note = format!(
                        "{}; {}",
                        c.map_or(String::new(), |c| c.reason.clone()),
                        r.detail
                    );
                    if let Some(c) = c {
                        for reg in &c.empty_regions {
                            note += &format!("; region \"{reg}\" has no strand in view (skipped)");
                        }
                    }
                    if let Some(c) = c.filter(|c| c.culled > 0) {
                        let s_cpu = if cpu_ok {
                            cpu_saved / c_def
                        } else {
                            saved / t_def
                        };
                        note += &format!("; implied CULL_COST_SHARE {:.2} (planner {:.2}) = saved CPU / culled fraction", s_cpu / c.fraction(), planner::CULL_COST_SHARE);
                    }
                    skips.push(skip(
                        "strands outside the view (frustum culling)".into(),
                        if culled > 0 {
                            "skip".into()
                        } else {
                            "keep".into()
                        },
                        c.map(|c| c.fraction()),
                        c.map(|c| {
                            if c.culled > 0 {
                                c.estimated_saving()
                            } else {
                                0.0
                            }
                        }),
                        Some(0.0),
                        note,
                    ));
                }
                "plan" => {
                    let p = r.plan.as_ref();
                    let skipped: Vec<String> = p
                        .map(|p| {
                            let mut v: Vec<String> = p
                                .terms
                                .iter()
                                .filter(|d| d.skip)
                                .map(|d| d.term.key().to_string())
                                .collect();
                            if p.culling.as_ref().is_some_and(|c| c.culled > 0) {
                                v.push("cull".into());
                            }
                            v
                        })
                        .unwrap_or_default();
                    skips.push(skip(
                        "the planner's whole plan".into(),
                        if skipped.is_empty() { "nothing to skip".into() } else { skipped.join("+") },
                        p.map(|p| p.skipped_share),
                        p.map(|p| p.estimated_saving),
                        bound,
                        "the render `melanin render --plan` makes, including the planning (probe rays, culling test)".into(),
                    ));
                }
                _ => {}
            }
        }
        let _ = ref_runs;
    }
    Ok(())
}
