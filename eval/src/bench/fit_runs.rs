//! Fit settings and their timed runs: differences between fits and against the truth, the
//! round-robin rounds and the down-sampled photos.
use super::*;

/// Largest |a(t) - b(t)| of rho_e and rho_p over regions and t in each region's observed range
/// of `b`.
pub(super) fn fit_diff(a: &FitState, b: &FitState) -> f64 {
    let mut m: f64 = 0.0;
    for (ra, rb) in a.regions.iter().zip(&b.regions) {
        for i in 0..=32 {
            let t = rb.t_min + (rb.t_max - rb.t_min) * i as f64 / 32.0;
            m = m.max(
                (curve_at(&ra.knots_t, &ra.rho_e, t) - curve_at(&rb.knots_t, &rb.rho_e, t)).abs(),
            );
            m = m.max(
                (curve_at(&ra.knots_t, &ra.rho_p, t) - curve_at(&rb.knots_t, &rb.rho_p, t)).abs(),
            );
        }
    }
    m
}

/// Largest |b - a| at a's knots in units of a's std.
pub(super) fn std_diff(b: &FitState, a: &FitState) -> f64 {
    let mut m: f64 = 0.0;
    for (ra, rb) in a.regions.iter().zip(&b.regions) {
        for k in 0..ra.knots_t.len() {
            let t = ra.knots_t[k];
            m = m.max(
                (curve_at(&rb.knots_t, &rb.rho_e, t) - ra.rho_e[k]).abs() / ra.std_e[k].max(1e-9),
            );
            m = m.max(
                (curve_at(&rb.knots_t, &rb.rho_p, t) - ra.rho_p[k]).abs() / ra.std_p[k].max(1e-9),
            );
        }
    }
    m
}

pub(super) fn truth_diff(a: &FitState, truth: &[RegionMelanin]) -> f64 {
    let mut m: f64 = 0.0;
    for (ra, tr) in a.regions.iter().zip(truth) {
        for i in 0..=32 {
            let t = ra.t_min + (ra.t_max - ra.t_min) * i as f64 / 32.0;
            let (e, p) = tr.rho(t);
            m = m.max((curve_at(&ra.knots_t, &ra.rho_e, t) - e).abs());
            m = m.max((curve_at(&ra.knots_t, &ra.rho_p, t) - p).abs());
        }
    }
    m
}

/// A fit setting.
#[derive(Clone, Debug)]
pub(super) struct FSet {
    pub(super) family: &'static str,
    pub(super) name: String,
    pub(super) table: TableResolution,
    pub(super) config: SurrogateConfig,
    /// Photo file to fit (a downsampled copy for the downsampling rows) and its spec.
    pub(super) photo: PathBuf,
    pub(super) spec: PathBuf,
    pub(super) plan: Option<FitPlanOptions>,
}

pub(super) struct FitRun {
    pub(super) runs: Vec<f64>,
    pub(super) state: Result<FitState, EvalError>,
    pub(super) plan_text: Option<String>,
    pub(super) detail: String,
}

pub(super) fn run_fit_setting(v: &FSet, repeats: usize) -> FitRun {
    let mut runs = Vec::new();
    let mut last: Option<(Result<FitState, EvalError>, Option<String>, String)> = None;
    for _ in 0..repeats.max(1) {
        let t = Instant::now();
        let physics = RenderPhysics::with_resolution(
            melanin_physics::fiber_config::FiberConfig::default(),
            v.table,
        );
        let t_phys = t.elapsed().as_secs_f64();
        let res = (|| -> Result<(FitState, Option<String>), EvalError> {
            let spec = FitSpec::from_file(&v.spec, Some(&v.photo))?;
            let photo = Photo::open(&v.photo)?;
            match &v.plan {
                None => Ok((
                    run_fit(&spec, &photo, &physics, v.config, &mut |_| {})?,
                    None,
                )),
                Some(o) => {
                    let planned = PlannedFit::new(&spec, &photo, &physics, o)?;
                    let mut st = run_fit(
                        planned.spec(),
                        &photo,
                        planned.physics(),
                        v.config,
                        &mut |_| {},
                    )?;
                    planned.finish(&mut st);
                    Ok((st, Some(planned.plan.explain())))
                }
            }
        })();
        runs.push(t.elapsed().as_secs_f64());
        let detail = match &res {
            Ok((st, _)) => format!("physics {:.3} s + fit {:.3} s", t_phys, st.seconds),
            Err(_) => String::new(),
        };
        let (state, text) = match res {
            Ok((s, p)) => (Ok(s), p),
            Err(e) => (Err(e), None),
        };
        last = Some((state, text, detail));
    }
    let (state, plan_text, detail) = last.expect("at least one run");
    FitRun {
        runs,
        state,
        plan_text,
        detail,
    }
}

/// Runs fit settings round-robin (see [`run_rounds`]); each result holds every run's time
/// and the last run's state.
pub(super) fn run_fit_rounds(sets: &[&FSet], repeats: usize) -> Vec<FitRun> {
    let mut out: Vec<Option<FitRun>> = (0..sets.len()).map(|_| None).collect();
    for _ in 0..repeats.max(1) {
        for (i, v) in sets.iter().enumerate() {
            let r = run_fit_setting(v, 1);
            out[i] = Some(match out[i].take() {
                None => r,
                Some(mut prev) => {
                    prev.runs.extend(r.runs);
                    FitRun {
                        runs: prev.runs,
                        ..r
                    }
                }
            });
        }
    }
    out.into_iter()
        .map(|r| r.expect("one run per round"))
        .collect()
}

/// Box-downsamples a photo file by `f` (in linear light), writes it as a linear EXR (no second
/// quantisation) and a copy of the spec with its pixel coordinates scaled.
pub(super) fn downsample_photo(
    photo: &Path,
    spec: &serde_json::Value,
    f: usize,
    dir: &Path,
) -> Result<(PathBuf, PathBuf), EvalError> {
    let p = Photo::open(photo)?;
    let (w, h) = (p.width / f, p.height / f);
    let mut img = image::Rgb32FImage::new(w as u32, h as u32);
    for y in 0..h {
        for x in 0..w {
            let mut s = [0.0f64; 3];
            for dy in 0..f {
                for dx in 0..f {
                    let v = p.at(x * f + dx, y * f + dy);
                    for c in 0..3 {
                        s[c] += v[c];
                    }
                }
            }
            img.put_pixel(
                x as u32,
                y as u32,
                image::Rgb(s.map(|v| (v / (f * f) as f64) as f32)),
            );
        }
    }
    let out = dir.join(format!("photo_down{f}.exr"));
    melanin_fitting::photo::save_atomic(
        &out,
        &image::DynamicImage::ImageRgb32F(img),
        image::ImageFormat::OpenExr,
    )?;
    let mut s = spec.clone();
    let scale_pt = |v: &mut serde_json::Value| {
        if let Some(a) = v.as_array_mut() {
            for x in a {
                if let Some(f64v) = x.as_f64() {
                    *x = serde_json::json!(f64v / f as f64);
                }
            }
        }
    };
    let scale_rect = |v: &mut serde_json::Value| {
        if let Some(a) = v.as_array_mut() {
            let r: Vec<usize> = a.iter().map(|x| x.as_u64().unwrap_or(0) as usize).collect();
            if r.len() == 4 {
                let (x0, y0) = (r[0].div_ceil(f), r[1].div_ceil(f));
                let (x1, y1) = ((r[0] + r[2]) / f, (r[1] + r[3]) / f);
                *v = serde_json::json!([
                    x0,
                    y0,
                    x1.saturating_sub(x0).max(1),
                    y1.saturating_sub(y0).max(1)
                ]);
            }
        }
    };
    if let Some(regs) = s["regions"].as_array_mut() {
        for r in regs {
            scale_pt(&mut r["root"]);
            scale_pt(&mut r["tip"]);
            if let Some(rs) = r["rects"].as_array_mut() {
                for q in rs {
                    scale_rect(q);
                }
            }
        }
    }
    if s["exposure"].get("reference").is_some() {
        scale_rect(&mut s["exposure"]["reference"]["rect"]);
    }
    s["photo"] = serde_json::json!(out.file_name().and_then(|n| n.to_str()).unwrap_or("photo"));
    let sp = dir.join(format!("spec_down{f}.json"));
    regress::write_json_atomic(&sp, &s)?;
    Ok((out, sp))
}

/// The most accurate surrogate the bench knows: twice the default resolution everywhere.
pub fn fine_config() -> SurrogateConfig {
    SurrogateConfig {
        angle_bins: 72,
        tilt_nodes: 5,
        sigma_nodes: 96,
        layers: 12,
        ambient_polar: 6,
        ambient_azimuth: 12,
        ..SurrogateConfig::default()
    }
}
