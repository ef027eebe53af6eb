//! Running the bench: options, the working directory, the two sides in turn, the Pareto front
//! and the load-average note.
use super::*;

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

pub(super) fn mark_pareto(rows: &mut [Row]) {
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
) -> Result<BenchReport, EvalError> {
    let t0 = Instant::now();
    let (root, temporary) = match &opts.keep_dir {
        Some(d) => (d.clone(), false),
        None => (
            std::env::temp_dir().join(format!("melanin-bench-{}", std::process::id())),
            true,
        ),
    };
    std::fs::create_dir_all(&root)
        .map_err(|e| EvalError::Write(format!("cannot create {}: {e}", root.display())))?;
    let r = bench_inner(opts, &root, progress);
    if temporary {
        let _ = std::fs::remove_dir_all(&root);
    }
    let mut rep = r?;
    rep.total_seconds = t0.elapsed().as_secs_f64();
    Ok(rep)
}

/// The 1-minute load average (Linux), for the report: other work on the machine inflates times.
pub(super) fn load_average() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

pub(super) fn bench_inner(
    opts: &BenchOptions,
    root: &Path,
    progress: &mut dyn FnMut(&str),
) -> Result<BenchReport, EvalError> {
    let q = opts.quick;
    let load0 = load_average();
    let reps = opts.repeats.max(1);

    let mut tally = Tally::default();
    bench_render(opts, root, progress, &mut tally)?;
    bench_fit(opts, root, progress, &mut tally)?;
    let Tally {
        mut rows,
        skips,
        plans,
        mut notes,
    } = tally;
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

/// The rows, skips, plans and notes the two sides of the bench add to the report.
#[derive(Default)]
pub(super) struct Tally {
    pub(super) rows: Vec<Row>,
    pub(super) skips: Vec<SkipRow>,
    pub(super) plans: Vec<(String, String)>,
    pub(super) notes: Vec<String>,
}
