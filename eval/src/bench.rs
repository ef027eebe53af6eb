//! Run time against error (`melanin bench`), in one run, for rendering and
//! for fitting, and the measured saving and error of every skip the planners can make.
//!
//! **Render side.** Scenes from the regression suite's generator (regress.rs): a brown swatch
//! under a front light with an ambient environment ("front"), the same swatch black ("dark"),
//! and a generated head seen through a narrow camera ("head zoom", most strands out of view).
//! Every setting is timed end to end as `melanin render` runs it (scene build: strands, BVH,
//! dual-scattering table; then the image loop) with std::time::Instant, `repeats` times
//! round-robin (one run of every setting per round, so that changes in the machine's load fall
//! on all settings alike), and the median is reported. Its
//! image is compared with the most accurate setting (64 spp, the default table, exact shadow
//! rays, every term): the mean CIEDE2000 over the hair pixels (coverage >= 0.5 in the
//! reference) at the photo exposure the regression suite would use (hair's 99th percentile at
//! 0.8). Lower resolutions are compared after nearest-neighbour upsampling, so they pay for
//! the detail they lose. Settings: samples per pixel, dual-scattering table resolution, density
//! grid instead of exact shadow rays, ambient directions, image resolution, terms off, culling,
//! and the planner's own plan.
//!
//! **Fit side.** A synthetic photo (the suite's ombre swatch: rho_e 0.22 -> 0.04, PNG with
//! sensor noise and a grey card, 3 knots) is fitted with every setting: the fitter's table
//! resolution (the dual-scattering table of its physics, the surrogate's sigma grid, angle
//! bins, tilt nodes, depth layers), the photo downsampled 2x and 4x. Time: the physics build,
//! the photo read and the fit (what `melanin fit` does), median of `repeats`. Error: the largest
//! difference of rho_e(t) or rho_p(t) from the most accurate setting's over the observed t.
//!
//! **Skips.** Each skip is measured against the same setting without it: the time it saves
//! (the median over rounds of the paired difference of the two runs) and the error it adds (Delta E00 between the two images, which
//! share every camera sample; for fits the largest rho difference). Every skip is the switch a
//! planned render uses ([`Term::switch_off`]; the direct TT and TRT lobes through
//! `DualScattering::direct_lobes`).
use crate::regress::{self, Case, ExposureKind, Format, Hair};
use melanin_fitting::fit::{run_fit, FitState};
use melanin_fitting::photo::Photo;
use melanin_fitting::physics::RenderPhysics;
use melanin_fitting::plan::{curve_at, FitPlanOptions, PlannedFit, DEEP_CUT};
use melanin_fitting::spec::FitSpec;
use melanin_fitting::surrogate::SurrogateConfig;
use melanin_physics::dual_scattering::TableResolution;
use melanin_render::integrator::{self, FibreCount, RenderOutput};
use melanin_render::planner::{self, Cull, PlanOptions, RenderPlan, Term};
use melanin_render::scene::{Overrides, SceneFile};
use melanin_render::strand_melanin::{Curve, RegionMelanin};
use serde::{Deserialize, Deserializer, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

pub const SCHEMA: &str = "melanin-bench/1";

/// Options of a bench run.
#[derive(Clone, Debug)]
pub struct BenchOptions {
    /// Smaller scenes and fewer settings (a minute instead of several).
    pub quick: bool,
    /// Timed runs per setting (the median is reported).
    pub repeats: usize,
    pub data_dir: PathBuf,
    /// Keep the scenes, photos and specs here; None: a temporary folder, removed.
    pub keep_dir: Option<PathBuf>,
    /// The planners' bound (relative radiance).
    pub bound: f64,
}

/// One setting's time and error.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Row {
    /// "render" or "fit".
    #[serde(deserialize_with = "static_str")]
    pub side: &'static str,
    /// The scene or photo.
    pub scene: String,
    /// What is varied: "spp", "table", "terms", ...
    #[serde(deserialize_with = "static_str")]
    pub family: &'static str,
    pub setting: String,
    /// Median wall seconds, and every run.
    #[serde(deserialize_with = "f64_or_nan")]
    pub seconds: f64,
    pub runs: Vec<f64>,
    /// Against the most accurate setting: mean Delta E00 (render) or largest |rho| (fit).
    #[serde(deserialize_with = "f64_or_nan")]
    pub error: f64,
    /// "dE00" or "rho".
    #[serde(deserialize_with = "static_str")]
    pub unit: &'static str,
    /// Fits: largest |rho - truth| over the observed t.
    pub error_truth: Option<f64>,
    pub reference: bool,
    /// Not beaten in both time and error by another row of the same side and scene.
    pub pareto: bool,
    pub detail: String,
}

/// One skip's measured saving and error.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct SkipRow {
    #[serde(deserialize_with = "static_str")]
    pub side: &'static str,
    pub skip: String,
    pub scene: String,
    /// The planner's decision on this scene ("skip", "keep", "negligible, kept") and its
    /// estimate of the share of the mean radiance (culling: of the strands).
    pub planner: String,
    pub estimate: Option<f64>,
    /// The planner's estimate of the saving, as a fraction of the render time.
    pub estimated_saving: Option<f64>,
    /// Median seconds without and with the skip.
    pub seconds_without: Option<f64>,
    pub seconds_with: Option<f64>,
    pub saved_seconds: Option<f64>,
    pub saved_percent: Option<f64>,
    /// The same in process CPU seconds (user + system of every thread, from /proc/self/stat):
    /// median CPU of the run without the skip, and the median paired CPU saving in percent of
    /// it. Less scattered than wall time when other work shares the cores. None where not
    /// measured (not Linux, fits, older reports).
    #[serde(default)]
    pub cpu_without: Option<f64>,
    #[serde(default)]
    pub cpu_saved_percent: Option<f64>,
    /// Delta E00 (render) or largest |rho| (fit) between the runs with and without the skip.
    #[serde(deserialize_with = "f64_or_nan")]
    pub error_added: f64,
    #[serde(deserialize_with = "static_str")]
    pub unit: &'static str,
    /// Render: measured relative change of the hair's mean radiance (largest channel), the
    /// quantity the planner's bound limits, and that bound (culling: 0).
    pub radiance_change: Option<f64>,
    pub bound: Option<f64>,
    /// Fits: largest |rho - truth| without and with the skip, and the added error in units of
    /// the std the fit without the skip reports (largest over the knots).
    pub truth_without: Option<f64>,
    pub truth_with: Option<f64>,
    pub error_in_std: Option<f64>,
    pub note: String,
}

/// The bench report (JSON).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BenchReport {
    #[serde(deserialize_with = "static_str")]
    pub schema: &'static str,
    pub quick: bool,
    pub repeats: usize,
    pub bound: f64,
    pub rows: Vec<Row>,
    pub skips: Vec<SkipRow>,
    /// The planners' explanations per scene.
    pub plans: Vec<(String, String)>,
    pub notes: Vec<String>,
    #[serde(deserialize_with = "f64_or_nan")]
    pub total_seconds: f64,
}

/// The report's few fixed words (sides, families, units, the schema) as static strings; any
/// other word in a hand-edited report is leaked (a one-shot CLI reading one file).
fn static_str<'de, D: Deserializer<'de>>(d: D) -> Result<&'static str, D::Error> {
    const KNOWN: [&str; 18] = [
        "render",
        "fit",
        "dE00",
        "rho",
        SCHEMA,
        "reference",
        "default",
        "spp",
        "table",
        "shadows",
        "ambient",
        "resolution",
        "terms",
        "cull",
        "plan",
        "surrogate",
        "downsample",
        "skip",
    ];
    let s = String::deserialize(d)?;
    Ok(KNOWN
        .iter()
        .find(|&&k| k == s)
        .copied()
        .unwrap_or_else(|| Box::leak(s.into_boxed_str())))
}

/// JSON writes NaN as null: read it back as NaN.
fn f64_or_nan<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Reads a report written by [`write_report`] (to re-print its tables or re-draw its plot).
pub fn read_report(path: &Path) -> Result<BenchReport, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    // The report's static words borrow from the text: kept for the process (one file, once).
    let text: &'static str = Box::leak(text.into_boxed_str());
    let rep: BenchReport = serde_json::from_str(text)
        .map_err(|e| format!("{}: not a {SCHEMA} report: {e}", path.display()))?;
    if rep.schema != SCHEMA {
        return Err(format!(
            "{}: schema {:?}, expected {SCHEMA}",
            path.display(),
            rep.schema
        ));
    }
    Ok(rep)
}

fn median(v: &[f64]) -> f64 {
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
struct RSet {
    family: &'static str,
    name: String,
    spp: u32,
    /// Image downsampling factor.
    scale: u32,
    table: TableResolution,
    grid: bool,
    ambient_dirs: Option<usize>,
    cull: Cull,
    off: Vec<Term>,
    plan: bool,
}

impl RSet {
    fn new(family: &'static str, name: impl Into<String>, spp: u32) -> RSet {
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

struct RenderRun {
    seconds: f64,
    /// Process CPU seconds of the run (NaN where /proc/self/stat is not readable).
    cpu: f64,
    out: RenderOutput,
    plan: Option<RenderPlan>,
    detail: String,
}

/// One timed run of a render setting: scene build (strands, culling, BVH, table) and image.
fn run_render(sf: &SceneFile, size: u32, v: &RSet, bound: f64) -> Result<RenderRun, String> {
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
        )
        .map_err(|e| e.to_string())?;
        (
            p.built.scene,
            p.built.settings,
            Some(p.plan),
            p.built.info.strands,
        )
    } else {
        let b = planner::build_scene(sf, &ov, v.cull, v.table).map_err(|e| e.to_string())?;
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
type Rounds = Vec<(Vec<f64>, Vec<f64>, RenderRun)>;

fn run_rounds(
    sf: &SceneFile,
    size: u32,
    sets: &[RSet],
    repeats: usize,
    bound: f64,
    progress: &mut dyn FnMut(&str),
    label: &str,
) -> Result<Rounds, String> {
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
fn paired_saving(a: &[f64], b: &[f64]) -> f64 {
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    median(&d)
}

/// Nearest-neighbour upsampling of a w x h image by `f`.
fn upsample(px: &[[f64; 3]], w: usize, h: usize, f: usize) -> Vec<[f64; 3]> {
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
fn mean_change(a: &[[f64; 3]], b: &[[f64; 3]], coverage: &[f64]) -> f64 {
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
fn implied_cost(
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
fn display_gain(out: &RenderOutput) -> f64 {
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

struct RenderScene3 {
    name: &'static str,
    what: &'static str,
    sf: SceneFile,
    size: u32,
}

fn bench_case(name: &'static str, what: &'static str, rho: (f64, f64), quick: bool) -> Case {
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
fn bench_scene(case: &Case, dir: &Path, data_dir: &Path) -> Result<SceneFile, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let scene = regress::scene_json_pub(case, data_dir)?;
    let p = dir.join("scene.json");
    regress::write_json_atomic(&p, &scene)?;
    SceneFile::load(&p).map_err(|e| e.to_string())
}

/// A generated head seen through a narrow camera: most strands lie outside the view.
fn head_zoom_scene(dir: &Path, quick: bool, ambient: f64) -> Result<SceneFile, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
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
    SceneFile::load(&p).map_err(|e| e.to_string())
}

/// Largest |a(t) - b(t)| of rho_e and rho_p over regions and t in each region's observed range
/// of `b`.
fn fit_diff(a: &FitState, b: &FitState) -> f64 {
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
fn std_diff(b: &FitState, a: &FitState) -> f64 {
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

fn truth_diff(a: &FitState, truth: &[RegionMelanin]) -> f64 {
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
struct FSet {
    family: &'static str,
    name: String,
    table: TableResolution,
    config: SurrogateConfig,
    /// Photo file to fit (a downsampled copy for the downsampling rows) and its spec.
    photo: PathBuf,
    spec: PathBuf,
    plan: Option<FitPlanOptions>,
}

struct FitRun {
    runs: Vec<f64>,
    state: Result<FitState, String>,
    plan_text: Option<String>,
    detail: String,
}

fn run_fit_setting(v: &FSet, repeats: usize) -> FitRun {
    let mut runs = Vec::new();
    let mut last: Option<(Result<FitState, String>, Option<String>, String)> = None;
    for _ in 0..repeats.max(1) {
        let t = Instant::now();
        let physics = RenderPhysics::with_resolution(
            melanin_physics::fiber_config::FiberConfig::default(),
            v.table,
        );
        let t_phys = t.elapsed().as_secs_f64();
        let res = (|| -> Result<(FitState, Option<String>), String> {
            let spec = FitSpec::from_file(&v.spec, Some(&v.photo)).map_err(|e| e.to_string())?;
            let photo = Photo::open(&v.photo).map_err(|e| e.to_string())?;
            match &v.plan {
                None => Ok((
                    run_fit(&spec, &photo, &physics, v.config, &mut |_| {})
                        .map_err(|e| e.to_string())?,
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
                    )
                    .map_err(|e| e.to_string())?;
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
fn run_fit_rounds(sets: &[&FSet], repeats: usize) -> Vec<FitRun> {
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
fn downsample_photo(
    photo: &Path,
    spec: &serde_json::Value,
    f: usize,
    dir: &Path,
) -> Result<(PathBuf, PathBuf), String> {
    let p = Photo::open(photo).map_err(|e| e.to_string())?;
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

fn mark_pareto(rows: &mut [Row]) {
    let n = rows.len();
    for i in 0..n {
        let (ti, ei) = (rows[i].seconds, rows[i].error);
        if rows[i].runs.is_empty() {
            rows[i].pareto = false;
            continue;
        }
        let beaten = (0..n).any(|j| {
            j != i
                && !rows[j].runs.is_empty()
                && rows[j].side == rows[i].side
                && rows[j].scene == rows[i].scene
                && rows[j].seconds <= ti
                && rows[j].error <= ei
                && (rows[j].seconds < ti || rows[j].error < ei)
        });
        rows[i].pareto = !beaten && ei.is_finite();
    }
}

/// Runs the bench. `progress(message)` is called as settings finish.
pub fn run_bench(
    opts: &BenchOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<BenchReport, String> {
    let t0 = Instant::now();
    let (root, temporary) = match &opts.keep_dir {
        Some(d) => (d.clone(), false),
        None => (
            std::env::temp_dir().join(format!("melanin-bench-{}", std::process::id())),
            true,
        ),
    };
    std::fs::create_dir_all(&root).map_err(|e| format!("cannot create {}: {e}", root.display()))?;
    let r = bench_inner(opts, &root, progress);
    if temporary {
        let _ = std::fs::remove_dir_all(&root);
    }
    let mut rep = r?;
    rep.total_seconds = t0.elapsed().as_secs_f64();
    Ok(rep)
}

/// The 1-minute load average (Linux), for the report: other work on the machine inflates times.
fn load_average() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

fn bench_inner(
    opts: &BenchOptions,
    root: &Path,
    progress: &mut dyn FnMut(&str),
) -> Result<BenchReport, String> {
    let q = opts.quick;
    let load0 = load_average();
    let reps = opts.repeats.max(1);
    let mut rows: Vec<Row> = Vec::new();
    let mut skips: Vec<SkipRow> = Vec::new();
    let mut plans: Vec<(String, String)> = Vec::new();
    let mut notes: Vec<String> = Vec::new();

    // ---------------- render ----------------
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
        )
        .map_err(|e| e.to_string())?;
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

    // ---------------- fit ----------------
    let fit_case = Case {
        knots: 3,
        ..regress::cases(regress::Suite::Full)
            .into_iter()
            .find(|c| c.name == "ombre")
            .ok_or("the suite has no ombre case")?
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
        .map_err(|e| format!("the reference fit failed: {e}"))?;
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
        &mut skips,
        &mut plans,
        "knots moved into the observed range (error: difference of the curves over it)".into(),
    );
    // A region with no usable pixel: a second region over a blown-out (clipped) patch.
    progress("fit skips: region with no pixels");
    let p = Photo::open(&cp.photo_path).map_err(|e| e.to_string())?;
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
        &mut skips,
        &mut plans,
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
        &mut skips,
        &mut plans,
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
        &mut skips,
        &mut plans,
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

    mark_pareto(&mut rows);
    if let (Some(a), Some(b)) = (load0, load_average()) {
        notes.push(format!(
            "load average {a:.1} at the start, {b:.1} at the end on {} cores: other work inflates and scatters the times",
            std::thread::available_parallelism().map_or(0, |n| n.get())
        ));
    }
    Ok(BenchReport {
        schema: SCHEMA,
        quick: q,
        repeats: reps,
        bound: opts.bound,
        rows,
        skips,
        plans,
        notes,
        total_seconds: 0.0,
    })
}

/// The rows of each (side, scene) table sorted by time: (title, header, rows).
fn pareto_cells(rep: &BenchReport) -> Vec<(String, Vec<String>, Vec<Vec<String>>)> {
    let mut keys: Vec<(&str, String)> = Vec::new();
    for r in &rep.rows {
        if !keys.iter().any(|k| k.0 == r.side && k.1 == r.scene) {
            keys.push((r.side, r.scene.clone()));
        }
    }
    let mut out = Vec::new();
    for (side, scene) in keys {
        let mut v: Vec<&Row> = rep
            .rows
            .iter()
            .filter(|r| r.side == side && r.scene == scene)
            .collect();
        v.sort_by(|a, b| a.seconds.total_cmp(&b.seconds));
        let unit = v[0].unit;
        let title = format!(
            "{side} / {scene}: wall seconds (median of {}) vs error against the reference ({})",
            rep.repeats,
            if unit == "dE00" {
                "mean Delta E00 over the hair"
            } else {
                "largest |rho| difference over the observed t"
            }
        );
        let mut head: Vec<String> = ["", "setting", "seconds", unit]
            .iter()
            .map(|s| s.to_string())
            .collect();
        if unit == "rho" {
            head.push("vs truth".into());
        }
        let rows = v
            .iter()
            .map(|r| {
                let mut c = vec![
                    if r.reference {
                        "ref"
                    } else if r.pareto {
                        "*"
                    } else {
                        ""
                    }
                    .to_string(),
                    r.setting.clone(),
                    if r.runs.is_empty() {
                        "(=default)".to_string()
                    } else {
                        format!("{:.3}", r.seconds)
                    },
                    if r.error.is_nan() {
                        "-".into()
                    } else if unit == "rho" {
                        format!("{:.4}", r.error)
                    } else {
                        format!("{:.3}", r.error)
                    },
                ];
                if unit == "rho" {
                    c.push(r.error_truth.map_or("-".into(), |e| format!("{e:.4}")));
                }
                c
            })
            .collect();
        out.push((title, head, rows));
    }
    out
}

/// The per-skip table: header and rows.
fn skip_cells(rep: &BenchReport) -> (Vec<String>, Vec<Vec<String>>) {
    let head = [
        "side",
        "skip",
        "scene",
        "planner",
        "share",
        "est. saving",
        "saved s",
        "saved",
        "saved CPU",
        "error added",
        "mean change",
        "bound",
        "in std",
        "fit vs truth without -> with",
    ];
    let pct = |v: Option<f64>, d: usize| {
        v.map_or("-".to_string(), |e| {
            if e.is_nan() {
                "-".into()
            } else {
                format!("{:.*}%", d, 100.0 * e)
            }
        })
    };
    let rows = rep
        .skips
        .iter()
        .map(|k| {
            vec![
                k.side.to_string(),
                k.skip.clone(),
                k.scene.clone(),
                k.planner.clone(),
                pct(k.estimate, 2),
                pct(k.estimated_saving, 0),
                k.saved_seconds.map_or("n/a".into(), |v| format!("{v:.3}")),
                k.saved_percent.map_or("n/a".into(), |v| format!("{v:.0}%")),
                k.cpu_saved_percent
                    .map_or("-".into(), |v| format!("{v:.0}%")),
                if k.error_added.is_nan() {
                    "-".into()
                } else if k.unit == "rho" {
                    format!("{:.4} rho", k.error_added)
                } else {
                    format!("{:.3} dE", k.error_added)
                },
                pct(k.radiance_change, 2),
                pct(k.bound, 1),
                k.error_in_std.map_or("-".into(), |v| format!("{v:.2}")),
                match (k.truth_without, k.truth_with) {
                    (Some(a), Some(b)) => format!("{a:.4} -> {b:.4}"),
                    (None, Some(b)) => format!("(fails) -> {b:.4}"),
                    _ => "-".into(),
                },
            ]
        })
        .collect();
    (head.iter().map(|s| s.to_string()).collect(), rows)
}

/// Aligned plain-text columns (numbers right-aligned from column `right_from`).
fn aligned(head: &[String], rows: &[Vec<String>], left: &[usize]) -> String {
    let mut w: Vec<usize> = head.iter().map(|h| h.chars().count()).collect();
    for r in rows {
        for (i, c) in r.iter().enumerate() {
            w[i] = w[i].max(c.chars().count());
        }
    }
    let line = |cells: &[String]| -> String {
        let mut l = String::from("  ");
        for (i, c) in cells.iter().enumerate() {
            let pad = " ".repeat(w[i] - c.chars().count());
            if left.contains(&i) {
                l += &format!("{c}{pad}  ");
            } else {
                l += &format!("{pad}{c}  ");
            }
        }
        l.trim_end().to_string() + "\n"
    };
    let mut s = line(head);
    for r in rows {
        s += &line(r);
    }
    s
}

const SKIP_LEGEND: &str = "share: the planner's estimate of the term's share of the hair's mean radiance (culling: of the strands); est. saving: its estimate of the time saved; saved: measured wall time (median of the paired differences of the rounds); saved CPU: the same in process CPU time (user + system), less scattered by other work on the machine; error added: against the same run without the skip; mean change: measured change of the hair's mean radiance (largest channel), which the bound limits";

/// The Pareto table (stdout): every setting sorted by time per side and scene, Pareto rows
/// marked, then the skips.
pub fn table(rep: &BenchReport) -> String {
    let mut s = String::new();
    for (title, head, rows) in pareto_cells(rep) {
        s += &format!("\n{title}\n");
        s += &aligned(&head, &rows, &[0, 1]);
    }
    s +=
        "\n  * = Pareto-optimal (no other setting of the scene is both faster and more accurate)\n";
    s += &format!("\nskips (planner bound {:.1}% of the mean radiance): measured saving and added error against the same run without the skip\n", 100.0 * rep.bound);
    let (head, rows) = skip_cells(rep);
    s += &aligned(&head, &rows, &[0, 1, 2, 3, 12]);
    s += &format!("  {SKIP_LEGEND}\n");
    for n in &rep.notes {
        s += &format!("  note: {n}\n");
    }
    s += &format!("total {:.1} s\n", rep.total_seconds);
    s
}

/// The same tables in Markdown (for the README and docs/reference.md).
pub fn table_markdown(rep: &BenchReport) -> String {
    let md = |head: &[String], rows: &[Vec<String>]| -> String {
        let mut s = format!(
            "| {} |\n|{}|\n",
            head.join(" | "),
            head.iter().map(|_| "---").collect::<Vec<_>>().join("|")
        );
        for r in rows {
            s += &format!("| {} |\n", r.join(" | ").replace('*', "\\*"));
        }
        s
    };
    let mut s = String::new();
    for (title, head, rows) in pareto_cells(rep) {
        s += &format!(
            "\n**{title}** (\\* = Pareto-optimal)\n\n{}",
            md(&head, &rows)
        );
    }
    let (head, rows) = skip_cells(rep);
    s += &format!(
        "\n**Skips** (planner bound {:.1}% of the mean radiance)\n\n{}\n{SKIP_LEGEND}.\n",
        100.0 * rep.bound,
        md(&head, &rows)
    );
    for n in &rep.notes {
        s += &format!("\nNote: {n}\n");
    }
    s
}

/// Writes the report atomically.
pub fn write_report(rep: &BenchReport, path: &Path) -> Result<(), String> {
    regress::write_json_atomic(path, rep)
}

/// Tick values 1, 2, 5 x 10^k inside [lo, hi] (a log axis spanning less than a decade would
/// otherwise get no label).
fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let mut v = Vec::new();
    if !(lo > 0.0 && hi > lo && hi.is_finite()) {
        return v;
    }
    for d in lo.log10().floor() as i32..=hi.log10().ceil() as i32 {
        for m in [1.0, 2.0, 5.0] {
            let x = m * 10f64.powi(d);
            if x >= lo && x <= hi {
                v.push(x);
            }
        }
    }
    v
}

/// The plot: one panel per side (render: mean Delta E00, fit: largest rho difference) against
/// wall seconds, both logarithmic; every setting a labelled dot, the Pareto front a line.
pub fn write_plot(rep: &BenchReport, path: &Path) -> Result<(), String> {
    use plotters::prelude::*;
    melanin_fitting::plot::register_font()?;
    let (w, h) = (1400u32, 700u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let (main, foot) = root.split_vertically(h - 60);
        let panels = main.split_evenly((1, 2));
        let mut crowded: Vec<String> = Vec::new();
        for (panel, side) in panels.iter().zip(["render", "fit"]) {
            // The main scene of each side (the first scene listed).
            let Some(first) = rep.rows.iter().find(|r| r.side == side) else {
                continue;
            };
            let scene = first.scene.clone();
            let rows: Vec<&Row> = rep
                .rows
                .iter()
                .filter(|r| {
                    r.side == side && r.scene == scene && !r.runs.is_empty() && r.error.is_finite()
                })
                .collect();
            if rows.is_empty() {
                continue;
            }
            let min_err = rows
                .iter()
                .map(|r| r.error)
                .filter(|&e| e > 0.0)
                .fold(f64::INFINITY, f64::min);
            let floor = if min_err.is_finite() {
                min_err / 3.0
            } else {
                1e-3
            };
            let (mut x0, mut x1) = (f64::INFINITY, 0.0f64);
            let mut y1: f64 = floor * 10.0;
            for r in &rows {
                x0 = x0.min(r.seconds);
                x1 = x1.max(r.seconds);
                y1 = y1.max(r.error);
            }
            let (x0, x1) = (x0 * 0.7, x1 * 1.5);
            let title = if side == "render" {
                format!("render ({scene}): mean Delta E00 vs reference")
            } else {
                format!("fit ({scene}): max |rho - reference|")
            };
            let mut chart = ChartBuilder::on(panel)
                .caption(title, ("sans-serif", 20))
                .margin(14)
                .x_label_area_size(44)
                .y_label_area_size(64)
                .build_cartesian_2d(
                    (x0..x1).log_scale().with_key_points(log_ticks(x0, x1)),
                    (floor..y1 * 2.0)
                        .log_scale()
                        .with_key_points(log_ticks(floor, y1 * 2.0)),
                )
                .map_err(|e| e.to_string())?;
            chart
                .configure_mesh()
                .x_desc("wall seconds (median)")
                .y_desc(if side == "render" { "Delta E00" } else { "rho" })
                .x_labels(8)
                .y_labels(8)
                .x_label_formatter(&|v| {
                    if *v >= 1.0 {
                        format!("{v:.1}")
                    } else {
                        format!("{v:.3}")
                    }
                })
                .y_label_formatter(&|v| {
                    if *v >= 1.0 {
                        format!("{v:.1}")
                    } else {
                        format!("{v:.3}")
                    }
                })
                .label_style(("sans-serif", 13))
                .draw()
                .map_err(|e| e.to_string())?;
            let mut front: Vec<(f64, f64)> = rows
                .iter()
                .filter(|r| r.pareto || r.reference)
                .map(|r| (r.seconds, r.error.max(floor)))
                .collect();
            front.sort_by(|a, b| a.0.total_cmp(&b.0));
            chart
                .draw_series(LineSeries::new(
                    front,
                    RGBColor(214, 39, 40).stroke_width(2),
                ))
                .map_err(|e| e.to_string())?;
            let colour = |f: &str| match f {
                "reference" => RGBColor(0, 0, 0),
                "default" => RGBColor(214, 39, 40),
                "spp" => RGBColor(31, 119, 180),
                "table" => RGBColor(44, 160, 44),
                "terms" | "plan" => RGBColor(148, 103, 189),
                "surrogate" => RGBColor(31, 119, 180),
                "downsample" | "resolution" => RGBColor(255, 127, 14),
                _ => RGBColor(23, 190, 207),
            };
            // Labels placed greedily without overlap (points with equal time and error are
            // common: settings that change nothing measurable); a label with no free place is
            // listed under the plot instead.
            let mut placed: Vec<(i32, i32, i32, i32)> = rows
                .iter()
                .map(|r| {
                    let (x, y) = chart.backend_coord(&(r.seconds, r.error.max(floor)));
                    (x - 5, y - 5, x + 5, y + 5)
                })
                .collect();
            let mut order: Vec<&&Row> = rows.iter().collect();
            order.sort_by(|a, b| {
                (b.pareto || b.reference)
                    .cmp(&(a.pareto || a.reference))
                    .then(a.seconds.total_cmp(&b.seconds))
            });
            for r in order {
                let c = colour(r.family);
                let p = (r.seconds, r.error.max(floor));
                chart
                    .draw_series(std::iter::once(Circle::new(p, 5, c.filled())))
                    .map_err(|e| e.to_string())?;
                let label: String = if r.reference {
                    "reference".into()
                } else {
                    r.setting
                        .split(',')
                        .next()
                        .unwrap_or("")
                        .chars()
                        .take(34)
                        .collect()
                };
                let (px, py) = chart.backend_coord(&p);
                let lw = 6 * label.chars().count() as i32;
                let free = |x0: i32, y0: i32| {
                    !placed
                        .iter()
                        .any(|&(a, b, c2, d)| x0 < c2 && x0 + lw > a && y0 < d && y0 + 12 > b)
                };
                let mut spot = None;
                'find: for dx in [7, -7 - lw] {
                    for dy in [-6, 6, -18, 18, -30, 30] {
                        if free(px + dx, py + dy) {
                            spot = Some((dx, dy));
                            break 'find;
                        }
                    }
                }
                match spot {
                    Some((dx, dy)) => {
                        placed.push((px + dx, py + dy, px + dx + lw, py + dy + 12));
                        let font = ("sans-serif", 11).into_font().color(&c);
                        chart
                            .draw_series(std::iter::once(
                                EmptyElement::at(p) + Text::new(label, (dx, dy), font),
                            ))
                            .map_err(|e| e.to_string())?;
                    }
                    None => crowded.push(format!("{label} ({:.2} s, {:.3})", r.seconds, r.error)),
                }
            }
        }
        if !crowded.is_empty() {
            let mut line = String::from("unlabelled (overlapping): ");
            line += &crowded.join("; ");
            let line: String = line.chars().take(230).collect();
            foot.draw(&Text::new(
                line,
                (14, 30),
                ("sans-serif", 12).into_font().color(&BLACK),
            ))
            .map_err(|e| e.to_string())?;
        }
        foot.draw(&Text::new(
            "red line: Pareto front; errors of 0 (the reference) drawn at the bottom; times are medians of the repeats; the other scenes are in the table",
            (14, 10),
            ("sans-serif", 12).into_font().color(&BLACK),
        ))
        .map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    let img = image::RgbImage::from_raw(w, h, buf).ok_or("plot buffer size")?;
    melanin_fitting::photo::save_atomic(
        path,
        &image::DynamicImage::ImageRgb8(img),
        image::ImageFormat::Png,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(scene: &str, s: f64, e: f64) -> Row {
        Row {
            side: "render",
            scene: scene.into(),
            family: "spp",
            setting: format!("{s}"),
            seconds: s,
            runs: vec![s],
            error: e,
            unit: "dE00",
            error_truth: None,
            reference: false,
            pareto: false,
            detail: String::new(),
        }
    }

    #[test]
    fn pareto_marks_only_unbeaten_rows() {
        let mut rows = vec![
            row("a", 1.0, 3.0),
            row("a", 2.0, 1.0),
            row("a", 3.0, 2.0),
            row("a", 4.0, 0.0),
            row("b", 3.0, 2.0),
        ];
        mark_pareto(&mut rows);
        let p: Vec<bool> = rows.iter().map(|r| r.pareto).collect();
        assert_eq!(p, vec![true, true, false, true, true]);
    }

    #[test]
    fn median_of_odd_and_even() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        assert!(median(&[]).is_nan());
    }

    #[test]
    fn upsample_repeats_pixels() {
        let px = vec![[1.0; 3], [2.0; 3]];
        let u = upsample(&px, 2, 1, 2);
        assert_eq!(u.len(), 8);
        assert_eq!(u[1], [1.0; 3]);
        assert_eq!(u[2], [2.0; 3]);
        assert_eq!(u[6], [2.0; 3]);
    }

    #[test]
    fn report_round_trips_through_json_with_nan_and_prints_its_skips() {
        let mut r = row("front", 0.5, f64::NAN);
        r.family = "terms";
        let rep = BenchReport {
            schema: SCHEMA,
            quick: true,
            repeats: 3,
            bound: 0.01,
            rows: vec![row("front", 1.0, 0.0), r],
            skips: vec![SkipRow {
                side: "render",
                skip: "ambient".into(),
                scene: "front".into(),
                planner: "skip".into(),
                estimate: Some(0.008),
                estimated_saving: Some(0.49),
                radiance_change: Some(0.002),
                bound: Some(0.01),
                saved_seconds: Some(0.3),
                saved_percent: Some(45.0),
                error_added: 0.05,
                unit: "dE00",
                ..Default::default()
            }],
            plans: vec![],
            notes: vec!["load".into()],
            total_seconds: 1.0,
        };
        let dir = std::env::temp_dir().join(format!("melanin_bench_rt_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("bench.json");
        write_report(&rep, &p).unwrap();
        let back = read_report(&p).unwrap();
        assert_eq!(back.rows.len(), 2);
        assert!(
            back.rows[1].error.is_nan(),
            "NaN (written as null) reads back as NaN"
        );
        assert_eq!(back.rows[1].family, "terms");
        assert_eq!(back.skips[0].radiance_change, Some(0.002));
        let t = table(&back);
        assert!(
            t.contains("ambient") && t.contains("0.20%") && t.contains("1.0%") && t.contains("49%"),
            "{t}"
        );
        let md = table_markdown(&back);
        assert!(md.contains("| render | ambient | front | skip |"), "{md}");
        std::fs::write(&p, "{\"schema\": \"other\"}").unwrap();
        assert!(read_report(&p).is_err());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn log_ticks_cover_short_ranges() {
        assert_eq!(log_ticks(0.15, 0.9), vec![0.2, 0.5]);
        assert_eq!(log_ticks(0.9, 12.0), vec![1.0, 2.0, 5.0, 10.0]);
        assert!(log_ticks(0.0, 1.0).is_empty());
    }
}
