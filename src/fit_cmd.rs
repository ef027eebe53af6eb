//! `melanin fit`: per-region eumelanin / pheomelanin and their root-to-tip curves from a photo.
//! CLI glue only; the fit lives in melanin-fitting.

use crate::cli_error::{write_stdout, CliError};
use melanin_fitting::fit::{run_fit_with, FitState};
use melanin_fitting::physics::RenderPhysics;
use melanin_fitting::solver::FitOptions;
use melanin_fitting::spec::FitSpec;
use melanin_fitting::surrogate::{PixelPhysics, SurrogateConfig};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Fit melanin curves to a photo of hair: writes schema melanin-fit/1.
///
/// INPUT is a fit spec (a .json file; see docs/guide/spec.md) or, in the flag form, the photo itself:
/// `melanin fit PHOTO --rect x,y,w,h --root x,y --tip x,y --light x,y,z [--exposure E |
/// --reference x,y,w,h,albedo]`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A fit spec (.json) or a photo (PNG, JPEG, TIFF, EXR) for the flag form.
    #[arg(value_name = "SPEC.json|PHOTO")]
    input: PathBuf,

    /// Output file (melanin-fit/1 JSON), written atomically.
    #[arg(short = 'o', long = "output", value_name = "FIT.json")]
    output: PathBuf,

    /// With a spec: use this photo instead of the spec's `photo`.
    #[arg(long, value_name = "PHOTO")]
    photo: Option<PathBuf>,

    /// Flag form: a hair rectangle x,y,w,h in pixels (repeatable).
    #[arg(long = "rect", value_name = "X,Y,W,H")]
    rects: Vec<String>,

    /// Flag form: image point of the roots (t = 0).
    #[arg(long, value_name = "X,Y", allow_hyphen_values = true)]
    root: Option<String>,

    /// Flag form: image point of the tips (t = 1).
    #[arg(long, value_name = "X,Y", allow_hyphen_values = true)]
    tip: Option<String>,

    /// Flag form: light direction x,y,z in camera space (toward the light), "flash" or "auto".
    #[arg(long, value_name = "X,Y,Z|flash|auto", allow_hyphen_values = true)]
    light: Option<String>,

    /// Flag form: exposure E (pixel = E x radiance under unit irradiance) or "auto".
    #[arg(long, value_name = "E|auto")]
    exposure: Option<String>,

    /// Flag form: a diffuse reference patch x,y,w,h and its albedo.
    #[arg(long, value_name = "X,Y,W,H,ALBEDO")]
    reference: Option<String>,

    /// Flag form: knots per curve (1 = constant along the strand).
    #[arg(long, value_name = "K", default_value_t = 1)]
    knots: usize,

    /// Also write the comparison image (per region: photo | strand re-render | region-mean
    /// colours with their Delta E00 | surrogate per-pixel Delta E00).
    #[arg(long, value_name = "OUT.png")]
    compare: Option<PathBuf>,

    /// Also write the root-to-tip curves with uncertainty bands.
    #[arg(long, value_name = "OUT.png")]
    plot: Option<PathBuf>,

    /// Extra random starts of the optimiser, each run to convergence (seeded: deterministic);
    /// the answer is the best of all starts, and the spread of the starts' end points is printed.
    #[arg(long = "starts", value_name = "N", default_value_t = 0)]
    starts: usize,

    /// Seed of the random starts.
    #[arg(long, value_name = "S", default_value_t = 1)]
    seed: u64,

    /// Print nothing but errors (no progress, no summary).
    #[arg(long, conflicts_with = "verbose")]
    quiet: bool,

    /// Print the time of each stage.
    #[arg(long)]
    verbose: bool,

    /// Plan the fit, print the planner's decisions (regions with no usable pixel, knots outside
    /// the observed t-range, the deep-layer cut for very dark hair: each with its bound and
    /// saving) before fitting, and fit that plan. To stderr; --explain=stdout prints to stdout.
    #[arg(long, value_name = "WHERE", num_args = 0..=1, require_equals = true, default_missing_value = "stderr", value_parser = ["stderr", "stdout"])]
    explain: Option<String>,
}

fn is_spec(p: &Path) -> bool {
    p.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("json"))
}

fn build_spec(args: &Args) -> Result<FitSpec, CliError> {
    if is_spec(&args.input) {
        let flags = !args.rects.is_empty()
            || args.root.is_some()
            || args.tip.is_some()
            || args.light.is_some()
            || args.exposure.is_some()
            || args.reference.is_some();
        if flags {
            return Err(CliError::usage(
                "--rect/--root/--tip/--light/--exposure/--reference belong to the flag form (INPUT a photo); with a spec, put them in the spec",
            ));
        }
        FitSpec::from_file(&args.input, args.photo.as_deref()).map_err(|e| CliError::usage(e.0))
    } else {
        if args.photo.is_some() {
            return Err(CliError::usage(
                "--photo is for the spec form; in the flag form INPUT is the photo",
            ));
        }
        let root = args
            .root
            .as_deref()
            .ok_or_else(|| CliError::usage("flag form: --root x,y is required"))?;
        let tip = args
            .tip
            .as_deref()
            .ok_or_else(|| CliError::usage("flag form: --tip x,y is required"))?;
        FitSpec::from_flags(
            &args.input,
            &args.rects,
            root,
            tip,
            args.light.as_deref(),
            args.exposure.as_deref(),
            args.reference.as_deref(),
            args.knots,
        )
        .map_err(|e| CliError::usage(e.0))
    }
}

pub fn run(args: Args) -> Result<(), CliError> {
    let (text, _) = run_timed(args)?;
    write_stdout(&text)
}

/// The fit command without printing: its summary text (empty with --quiet) and its stages as
/// (name, wall seconds), in the order --verbose prints them, the last one the total.
pub fn run_timed(args: Args) -> Result<(String, Vec<(String, f64)>), CliError> {
    let t0 = Instant::now();
    let mut times: Vec<(String, f64)> = Vec::new();
    let spec = build_spec(&args)?;
    let bar = if args.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new_spinner();
        b.enable_steady_tick(Duration::from_millis(120));
        b
    };
    bar.set_message("reading photo");
    let t = Instant::now();
    let photo =
        melanin_fitting::fit::open_photo(&spec).map_err(|e| CliError::usage(e.to_string()))?;
    times.push(("decode photo".into(), t.elapsed().as_secs_f64()));

    bar.set_message("fibre model tables");
    let t = Instant::now();
    let params = RenderPhysics::params_from_spec(spec.fiber.as_ref()).map_err(CliError::usage)?;
    let physics = RenderPhysics::new(params);
    times.push((
        "fibre model (dual-scattering table)".into(),
        t.elapsed().as_secs_f64(),
    ));

    let planned = bar.suspend(|| {
        crate::plan_cmd::explain_fit(args.explain.as_deref(), &spec, &photo, &physics)
    })?;
    let (spec, model): (&FitSpec, &dyn PixelPhysics) = planned
        .as_ref()
        .map_or((&spec, &physics), |p| (p.spec(), p.physics()));
    let cpu0 = melanin_render::process_time::cpu_seconds();
    if args.starts > 1000 {
        return Err(CliError::usage(format!(
            "--starts {}: at most 1000",
            args.starts
        )));
    }
    let opts = FitOptions {
        random_starts: args.starts,
        seed: args.seed,
    };
    let mut state: FitState = run_fit_with(
        spec,
        &photo,
        model,
        SurrogateConfig::default(),
        opts,
        &mut |stage| bar.set_message(stage.to_string()),
    )
    .map_err(|e| CliError::usage(e.to_string()))?;
    if let Some(p) = &planned {
        p.finish(&mut state);
    }
    let fit_seconds = state.seconds;
    let fit_cpu = melanin_render::process_time::cpu_seconds()
        .zip(cpu0)
        .map(|(a, b)| a - b);

    bar.set_message("strand re-render");
    let t = Instant::now();
    // The fibre model's own dual-scattering table (the fit's spec built it), not the plan's
    // surrogate cut.
    // A fit whose re-render fails is still a fit: it is written with a warning and without the
    // mean-colour figures; only the comparison image needs the re-render.
    let (rerenders, rerender_error) =
        match melanin_fitting::rerender::rerender_regions(&state, &photo, &physics.dual) {
            Ok(v) => (v, None),
            Err(e) => {
                state.warnings.push(format!(
                    "no re-render: {e}; quality has no mean-colour figures"
                ));
                (Vec::new(), Some(e))
            }
        };
    times.push(("strand re-render".into(), t.elapsed().as_secs_f64()));

    bar.set_message("quality");
    let t = Instant::now();
    let quality = melanin_fitting::compare::quality(&state, &photo).with_rerenders(&rerenders);
    times.push(("quality (Delta E00)".into(), t.elapsed().as_secs_f64()));

    let t = Instant::now();
    if let Some(p) = &args.compare {
        bar.set_message("compare image");
        if let Some(e) = &rerender_error {
            return Err(CliError::failure(format!(
                "{}: the comparison image needs the strand re-render, which failed: {e}",
                p.display()
            )));
        }
        melanin_fitting::compare::write_compare(&state, &photo, &rerenders, p)
            .map_err(CliError::failure)?;
    }
    if let Some(p) = &args.plot {
        bar.set_message("plot");
        melanin_fitting::plot::write_plot(&state, p).map_err(CliError::failure)?;
    }
    let doc = melanin_fitting::result::to_json(&state, &quality);
    melanin_fitting::result::write_json(&doc, &args.output).map_err(CliError::failure)?;
    times.push(("write outputs".into(), t.elapsed().as_secs_f64()));
    bar.finish_and_clear();

    let mut stages: Vec<(String, f64)> = times[..2].to_vec();
    for (name, s) in &state.times {
        stages.push((format!("fit: {name}"), *s));
    }
    stages.push(("fit itself (total of the fit: stages)".into(), fit_seconds));
    if let Some(c) = fit_cpu {
        stages.push(("fit itself, CPU seconds of this process".into(), c));
    }
    stages.extend(times[2..].iter().cloned());
    stages.push(("total".into(), t0.elapsed().as_secs_f64()));
    if args.quiet {
        return Ok((String::new(), stages));
    }
    let mut out = String::new();
    for reg in &state.regions {
        out += &format!("region \"{}\" ({} px):\n", reg.name, reg.pixels);
        for k in 0..reg.knots_t.len() {
            out += &format!(
                "  t {:.2}: rho_e {:.3} +- {:.3}   rho_p {:.3} +- {:.3}\n",
                reg.knots_t[k], reg.rho_e[k], reg.std_e[k], reg.rho_p[k], reg.std_p[k]
            );
        }
    }
    out += &format!(
        "exposure {:.4} ({}), light ({:.2}, {:.2}, {:.2}) ({}), surrogate per-pixel Delta E00 mean {:.2}, p95 {:.2}\n",
        doc.exposure.value,
        doc.exposure.source,
        state.light_dir.x,
        state.light_dir.y,
        state.light_dir.z,
        state.light_source,
        quality.delta_e00_per_pixel_mean,
        quality.delta_e00_per_pixel_p95
    );
    if let Some(c) = &state.chart {
        out += &format!(
            "chart ({}): Delta E00 mean {:.2}, max {:.2} over {} patches; photo encoding {}\n",
            c.kind,
            c.mean_delta_e00,
            c.max_delta_e00,
            c.patches.iter().filter(|p| p.used).count(),
            doc.photo_encoding
        );
    }
    for (reg, rr) in state.regions.iter().zip(&rerenders) {
        out += &format!(
            "region \"{}\": region-mean colour against the strand re-render Delta E00 {:.2}\n",
            reg.name, rr.delta_e00_mean_colour
        );
    }
    if !state.random_starts.is_empty() {
        out += &starts_summary(&state);
    }
    for w in &state.warnings {
        out += &format!("warning: {w}\n");
    }
    if args.verbose {
        out += "stages (wall seconds):\n";
        for (name, s) in &stages {
            out += &format!("  {name:<44} {s:>8.3}\n");
        }
    }
    out += &format!("wrote {}\n", args.output.display());
    Ok((out, stages))
}

/// The spread of the random starts' end points. Starts that end within a cost of 1 (delta
/// chi^2) of the best are "at the optimum" and their largest distance from the answer is
/// printed per region and knot; starts whose cost is more than 25 (5 sigma) above are local
/// stalls the data reject (typically on the black plateau, where the body colour is absorbed
/// and the cost is flat), counted apart.
fn starts_summary(state: &FitState) -> String {
    let n = state.random_starts.len();
    let at_opt: Vec<_> = state
        .random_starts
        .iter()
        .filter(|s| s.cost - state.best_cost <= 1.0)
        .collect();
    let rejected = state
        .random_starts
        .iter()
        .filter(|s| s.cost - state.best_cost > 25.0)
        .count();
    let mut out = format!(
        "random starts: {n} (--seed {}); {} end at the optimum (cost within 1 of the best), {rejected} stall where the data reject them (cost > best + 25), {} in between\n",
        state.random_seed,
        at_opt.len(),
        n - at_opt.len() - rejected
    );
    for (r, reg) in state.regions.iter().enumerate() {
        for k in 0..reg.knots_t.len() {
            let de = at_opt
                .iter()
                .map(|s| (s.rho_e[r][k] - reg.rho_e[k]).abs())
                .fold(0.0f64, f64::max);
            let dp = at_opt
                .iter()
                .map(|s| (s.rho_p[r][k] - reg.rho_p[k]).abs())
                .fold(0.0f64, f64::max);
            out += &format!(
                "  \"{}\" t {:.2}: starts at the optimum within |d rho_e| {:.4} (std {:.3}), |d rho_p| {:.4} (std {:.3}) of the answer\n",
                reg.name, reg.knots_t[k], de, reg.std_e[k], dp, reg.std_p[k]
            );
        }
    }
    out
}
