//! Render settings and their timed runs: the dual tables compared, round-robin rounds, image
//! comparison, and the bench's scenes.
use super::*;

pub(super) fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    let n = s.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

/// Coarser dual-scattering tables than the default (181 x 64; 64, 120, 30, 360).
pub fn table_coarse() -> TableResolution {
    TableResolution {
        n_theta: 31,
        n_sigma: 16,
        n_theta_d: 16,
        n_phi: 40,
        n_window: 10,
        n_theta_r: 90,
        ..TableResolution::default()
    }
}

pub fn table_medium() -> TableResolution {
    TableResolution {
        n_theta: 91,
        n_sigma: 32,
        n_theta_d: 32,
        n_phi: 60,
        n_window: 15,
        n_theta_r: 180,
        ..TableResolution::default()
    }
}

/// A render setting.
#[derive(Clone, Debug)]
pub(super) struct RSet {
    pub(super) family: &'static str,
    pub(super) name: String,
    pub(super) spp: u32,
    /// Image downsampling factor.
    pub(super) scale: u32,
    pub(super) table: TableResolution,
    pub(super) grid: bool,
    pub(super) ambient_dirs: Option<usize>,
    pub(super) cull: Cull,
    pub(super) off: Vec<Term>,
    pub(super) plan: bool,
}

impl RSet {
    pub(super) fn new(family: &'static str, name: impl Into<String>, spp: u32) -> RSet {
        RSet {
            family,
            name: name.into(),
            spp,
            scale: 1,
            table: TableResolution::default(),
            grid: false,
            ambient_dirs: None,
            cull: Cull::Off,
            off: Vec::new(),
            plan: false,
        }
    }
}

pub(super) struct RenderRun {
    pub(super) seconds: f64,
    /// Process CPU seconds of the run (NaN where /proc/self/stat is not readable).
    pub(super) cpu: f64,
    pub(super) out: RenderOutput,
    pub(super) plan: Option<RenderPlan>,
    pub(super) detail: String,
}

/// One timed run of a render setting: scene build (strands, culling, BVH, table) and image.
pub(super) fn run_render(
    sf: &SceneFile,
    size: u32,
    v: &RSet,
    bound: f64,
) -> Result<RenderRun, EvalError> {
    let ov = Overrides {
        mode: None,
        spp: Some(v.spp),
        width: Some(size / v.scale),
        height: Some(size / v.scale),
    };
    let c0 = melanin_render::process_time::cpu_seconds();
    let t = Instant::now();
    let (mut scene, mut settings, plan, strands) = if v.plan {
        let p = planner::build_planned(
            sf,
            &ov,
            &PlanOptions {
                bound,
                ..PlanOptions::default()
            },
            true,
        )?;
        (
            p.built.scene,
            p.built.settings,
            Some(p.plan),
            p.built.info.strands,
        )
    } else {
        let b = planner::build_scene(sf, &ov, v.cull, v.table)?;
        (b.scene, b.settings, None, b.info.strands)
    };
    if v.grid {
        settings.fibre_count = FibreCount::Grid;
    }
    if let Some(k) = v.ambient_dirs {
        settings.ambient_directions = k;
    }
    for t in &v.off {
        t.switch_off(&mut scene);
    }
    let out = integrator::render(&scene, &settings, &|_, _| {})?;
    let seconds = t.elapsed().as_secs_f64();
    let cpu = match (c0, melanin_render::process_time::cpu_seconds()) {
        (Some(a), Some(b)) => b - a,
        _ => f64::NAN,
    };
    let detail = format!(
        "{strands} strands, setup {:.2} s, image loop {:.2} s",
        out.stats.setup_seconds, out.stats.render_seconds
    );
    Ok(RenderRun {
        seconds,
        cpu,
        out,
        plan,
        detail,
    })
}

/// Runs every setting `repeats` times, round-robin (one run of each setting per round), so
/// that changes in the machine's load fall on all settings alike. Returns each setting's runs
/// and its last output.
/// Per setting: its wall seconds and CPU seconds per round, and its last run.
pub(super) type Rounds = Vec<(Vec<f64>, Vec<f64>, RenderRun)>;

pub(super) fn run_rounds(
    sf: &SceneFile,
    size: u32,
    sets: &[RSet],
    repeats: usize,
    bound: f64,
    progress: &mut dyn FnMut(&str),
    label: &str,
) -> Result<Rounds, EvalError> {
    let mut runs: Vec<Vec<f64>> = vec![Vec::new(); sets.len()];
    let mut cpus: Vec<Vec<f64>> = vec![Vec::new(); sets.len()];
    let mut last: Vec<Option<RenderRun>> = (0..sets.len()).map(|_| None).collect();
    for r in 0..repeats.max(1) {
        progress(&format!(
            "render {label}: round {} of {} ({} settings)",
            r + 1,
            repeats.max(1),
            sets.len()
        ));
        for (i, v) in sets.iter().enumerate() {
            let run = run_render(sf, size, v, bound)?;
            runs[i].push(run.seconds);
            cpus[i].push(run.cpu);
            last[i] = Some(run);
        }
    }
    Ok(runs
        .into_iter()
        .zip(cpus)
        .zip(last)
        .map(|((t, c), l)| (t, c, l.expect("one run per round")))
        .collect())
}

/// Median over rounds of the paired differences a[r] - b[r].
pub(super) fn paired_saving(a: &[f64], b: &[f64]) -> f64 {
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    median(&d)
}

/// Nearest-neighbour upsampling of a w x h image by `f`.
pub(super) fn upsample(px: &[[f64; 3]], w: usize, h: usize, f: usize) -> Vec<[f64; 3]> {
    let mut out = Vec::with_capacity(w * h * f * f);
    for y in 0..h * f {
        for x in 0..w * f {
            out.push(px[(y / f) * w + x / f]);
        }
    }
    out
}

/// Relative change of the mean radiance over the pixels with coverage >= 0.5 from `a` to `b`
/// (largest channel): what the planner's bound limits.
pub(super) fn mean_change(a: &[[f64; 3]], b: &[[f64; 3]], coverage: &[f64]) -> f64 {
    let (mut ma, mut mb, mut n) = ([0.0f64; 3], [0.0f64; 3], 0usize);
    for i in 0..a.len().min(b.len()).min(coverage.len()) {
        if coverage[i] >= 0.5 {
            for c in 0..3 {
                ma[c] += a[i][c];
                mb[c] += b[i][c];
            }
            n += 1;
        }
    }
    if n == 0 {
        return f64::NAN;
    }
    (0..3)
        .filter(|&c| ma[c] > 0.0)
        .map(|c| (mb[c] - ma[c]).abs() / ma[c])
        .fold(0.0, f64::max)
}

/// The planner's cost constant that a measured saving `s` (fraction of the render's wall
/// time) implies, in words, next to the constant the planner uses (render/src/planner/cost.rs;
/// docs/reference.md, "melanin bench"): one light assumed, ambient directions from the grids.
pub(super) fn implied_cost(
    t: Term,
    s: f64,
    scene: &melanin_render::integrator::RenderScene,
    settings: &melanin_render::integrator::RenderSettings,
    lit: f64,
) -> String {
    let k = settings.ambient_directions as f64;
    let amb = if scene.ambient.iter().any(|&v| v > 0.0) {
        k * planner::AMBIENT_DIR_COST
    } else {
        0.0
    };
    match t {
        Term::Ambient if amb > 0.0 && s < 1.0 => format!(
            "implied AMBIENT_DIR_COST {:.3} (planner {:.3}) = s / (k (1 - s)), k = {k}",
            s / (k * (1.0 - s)),
            planner::AMBIENT_DIR_COST
        ),
        Term::DirectTT | Term::DirectTRT if lit > 0.0 => {
            let (name, c) = if t == Term::DirectTT {
                ("TT_COST", planner::TT_COST)
            } else {
                ("TRT_COST", planner::TRT_COST)
            };
            format!("implied {name} {:.3} (planner {c:.3}) = s (1 + k a) / f, lit fraction f = {lit:.2}", s * (1.0 + amb) / lit)
        }
        _ => "cost 0 in the planner's model".to_string(),
    }
}

/// Exposure of the comparison: the hair's 99th percentile at 0.8 (the regression photos').
pub(super) fn display_gain(out: &RenderOutput) -> f64 {
    let mut v: Vec<f64> = out
        .image
        .pixels
        .iter()
        .zip(&out.coverage)
        .filter(|(_, &c)| c >= 0.5)
        .map(|(p, _)| p[0].max(p[1]).max(p[2]))
        .collect();
    if v.is_empty() {
        return 1.0;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    0.8 / v[((v.len() as f64 * 0.99) as usize).min(v.len() - 1)].max(1e-12)
}

pub(super) struct RenderScene3 {
    pub(super) name: &'static str,
    pub(super) what: &'static str,
    pub(super) sf: SceneFile,
    pub(super) size: u32,
}

pub(super) fn bench_case(
    name: &'static str,
    what: &'static str,
    rho: (f64, f64),
    quick: bool,
) -> Case {
    Case {
        name,
        what,
        hair: Hair::Swatch {
            strands: if quick { 900 } else { 2000 },
            seed: 1,
        },
        regions: vec![RegionMelanin::constant("hair", rho.0, rho.1)],
        light: regress::LIGHT_FRONT,
        irradiance: 3.0,
        ambient: 0.05,
        format: Format::Png,
        noise: true,
        exposure: ExposureKind::Card,
        light_auto: false,
        ambient_known: true,
        knots: 1,
        size: if quick { 96 } else { 192 },
        spp: 16,
        expected_failure: None,
        photo_like: None,
    }
}

/// Writes the scene of `case` in `dir` and loads it.
pub(super) fn bench_scene(
    case: &Case,
    dir: &Path,
    data_dir: &Path,
) -> Result<SceneFile, EvalError> {
    create_dir(dir)?;
    let scene = regress::scene_json_pub(case, data_dir)?;
    let p = dir.join("scene.json");
    regress::write_json_atomic(&p, &scene)?;
    Ok(SceneFile::load(&p)?)
}

/// A generated head seen through a narrow camera: most strands lie outside the view.
pub(super) fn head_zoom_scene(
    dir: &Path,
    quick: bool,
    ambient: f64,
) -> Result<SceneFile, EvalError> {
    create_dir(dir)?;
    let size = if quick { 96 } else { 192 };
    let scene = serde_json::json!({
        "hair": {"head": {"seed": 5, "strands": if quick { 6000 } else { 20000 }, "points_per_strand": 32, "length": 160, "radius": 0.12}},
        "regions": [{"name": "hair", "eumelanin": 0.2, "pheomelanin": 0.1, "jitter": 0.1}],
        "camera": {"projection": "perspective", "position": [560, 80, 180], "look_at": [0, -40, 0], "fov_deg": 9},
        "lights": [{"direction": [0.5, 0.8, 0.6], "irradiance": [3.0, 3.0, 3.0]}],
        "ambient": [ambient, ambient, ambient],
        "background": [0.05, 0.05, 0.05],
        "render": {"width": size, "height": size, "spp": 16, "mode": "dual", "seed": 1}
    });
    let p = dir.join("scene.json");
    regress::write_json_atomic(&p, &scene)?;
    Ok(SceneFile::load(&p)?)
}

/// Creates `dir` and its parents.
fn create_dir(dir: &Path) -> Result<(), EvalError> {
    std::fs::create_dir_all(dir)
        .map_err(|e| EvalError::Write(format!("cannot create {}: {e}", dir.display())))
}
