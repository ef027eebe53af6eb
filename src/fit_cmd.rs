//! `melanin fit`: per-region eumelanin / pheomelanin and their root-to-tip curves from a photo.
//! CLI glue only: the arguments, the progress spinner and the exit codes; the fit to files lives
//! in melanin-fitting's `pipeline`.

use crate::cli_error::{write_stdout, CliError};
use melanin_fitting::pipeline::{self, Outputs, PipelineError};
use melanin_fitting::solver::FitOptions;
use melanin_fitting::spec::FitSpec;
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
    let spec = build_spec(&args)?;
    let bar = if args.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new_spinner();
        b.enable_steady_tick(Duration::from_millis(120));
        b
    };
    let mut progress = |message: &str| bar.set_message(message.to_string());
    let inputs = pipeline::open_inputs(&spec, &mut progress).map_err(cli_error)?;

    let planned = bar.suspend(|| {
        crate::plan_cmd::explain_fit(
            args.explain.as_deref(),
            &spec,
            &inputs.photo,
            &inputs.physics,
        )
    })?;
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
    let outputs = Outputs {
        fit: &args.output,
        compare: args.compare.as_deref(),
        plot: args.plot.as_deref(),
    };
    let run = pipeline::fit_to_files(
        &spec,
        &inputs,
        planned.as_ref(),
        opts,
        &outputs,
        &mut progress,
    )
    .map_err(cli_error)?;
    bar.finish_and_clear();

    let mut stages = run.stages(&inputs);
    stages.push(("total".into(), t0.elapsed().as_secs_f64()));
    if args.quiet {
        return Ok((String::new(), stages));
    }
    let out = pipeline::summary(&run, &stages, args.verbose, &args.output);
    Ok((out, stages))
}

/// Bad input exits with 2, a failed write with 1.
fn cli_error(e: PipelineError) -> CliError {
    match e {
        PipelineError::Input(m) => CliError::usage(m),
        PipelineError::Write(m) => CliError::failure(m),
    }
}
