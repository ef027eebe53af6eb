//! `melanin bench`: run time against error for rendering and fitting, and the measured saving
//! and error of every skip the planners make. CLI glue only; the bench lives in
//! melanin_eval::bench.

use crate::cli_error::{write_stdout, CliError};
use melanin_eval::bench::{self, BenchOptions};
use std::io::Write;
use std::path::PathBuf;

/// Time every render and fit setting against its error, print the Pareto table.
///
/// Render settings (samples per pixel, dual-scattering table resolution, density grid, ambient
/// directions, image resolution, terms off, culling, the planner's plan) are compared with a
/// 64 spp reference by mean Delta E00 over the hair; fit settings (surrogate and table
/// resolution, photo downsampling) with the finest fit by the largest rho difference. Each skip
/// the planners can make is listed with its measured saving and added error.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Write the report (JSON, atomically) here.
    #[arg(long, value_name = "BENCH.json")]
    out: Option<PathBuf>,

    /// Write the plot (time vs error, Pareto front) here.
    #[arg(long, value_name = "BENCH.png")]
    plot: Option<PathBuf>,

    /// Smaller scenes and fewer settings (about a minute).
    #[arg(long)]
    quick: bool,

    /// Timed runs per setting; the median is reported.
    #[arg(long, value_name = "N", default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..=50))]
    repeats: u32,

    /// The planners' bound: skipped parts change the mean hair radiance by at most this
    /// fraction per channel.
    #[arg(long, value_name = "FRACTION", default_value_t = melanin_render::planner::DEFAULT_BOUND)]
    bound: f64,

    /// Also print the planners' decisions for the bench scenes.
    #[arg(long)]
    explain: bool,

    /// Keep the bench scenes, photos and specs under DIR.
    #[arg(long, value_name = "DIR")]
    keep: Option<PathBuf>,

    /// The data folder; default ./data, else the workspace's.
    #[arg(long, value_name = "DIR")]
    data: Option<PathBuf>,

    /// No progress messages.
    #[arg(long)]
    quiet: bool,

    /// Print the tables in Markdown (for a README).
    #[arg(long)]
    markdown: bool,

    /// Time the fit command instead, per stage, on the bench spec (given light and light
    /// "auto") and on a 21 MP JPEG with 2 regions; best of --repeats runs. --out writes the
    /// JSON report (schema melanin-fit-bench/1).
    #[arg(long, conflicts_with_all = ["plot", "quick", "explain", "keep", "markdown", "from", "bound"])]
    fit: bool,

    /// With --fit: print the JSON report instead of the table.
    #[arg(long, requires = "fit")]
    json: bool,

    /// Do not run: read a report written by --out, print its tables and draw --plot from it.
    #[arg(long, value_name = "BENCH.json", conflicts_with_all = ["out", "quick", "keep"])]
    from: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<(), CliError> {
    if args.fit {
        return run_fit(&args);
    }
    if !(args.bound.is_finite() && (0.0..1.0).contains(&args.bound)) {
        return Err(CliError::usage(format!(
            "--bound must be in [0, 1), got {}",
            args.bound
        )));
    }
    if let Some(p) = &args.plot {
        if !p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")) {
            return Err(CliError::usage(format!(
                "--plot {}: the plot is a .png",
                p.display()
            )));
        }
    }
    let rep = if let Some(f) = &args.from {
        bench::read_report(f).map_err(CliError::usage)?
    } else {
        let opts = BenchOptions {
            quick: args.quick,
            repeats: args.repeats as usize,
            data_dir: args
                .data
                .clone()
                .unwrap_or_else(melanin_eval::regress::default_data_dir),
            keep_dir: args.keep.clone(),
            bound: args.bound,
        };
        let quiet = args.quiet;
        bench::run_bench(&opts, &mut |m| {
            if !quiet {
                let _ = writeln!(std::io::stderr(), "bench: {m}");
            }
        })
        .map_err(CliError::failure)?
    };
    if let Some(p) = &args.out {
        bench::write_report(&rep, p).map_err(CliError::failure)?;
    }
    if let Some(p) = &args.plot {
        bench::write_plot(&rep, p).map_err(CliError::failure)?;
    }
    let mut text = String::new();
    if args.explain {
        for (scene, plan) in &rep.plans {
            text += &format!("{scene}:\n{plan}\n");
        }
    }
    text += &if args.markdown {
        bench::table_markdown(&rep)
    } else {
        bench::table(&rep)
    };
    write_stdout(&text)
}

/// `--fit`: the fit command's stage table (src/fit_bench.rs).
fn run_fit(args: &Args) -> Result<(), CliError> {
    let data = args
        .data
        .clone()
        .unwrap_or_else(melanin_eval::regress::default_data_dir);
    let quiet = args.quiet;
    let repeats = args.repeats as usize;
    let cases = crate::fit_bench::run(&data, repeats, &mut |m| {
        if !quiet {
            let _ = writeln!(std::io::stderr(), "bench: {m}");
        }
    })?;
    let report = crate::fit_bench::report(&cases, repeats);
    let json =
        serde_json::to_string_pretty(&report).map_err(|e| CliError::failure(e.to_string()))?;
    if let Some(p) = &args.out {
        melanin_render::atomic_file::write_bytes(p, json.as_bytes())
            .map_err(|e| CliError::failure(format!("{}: {e}", p.display())))?;
    }
    write_stdout(&if args.json {
        json + "\n"
    } else {
        crate::fit_bench::table(&cases)
    })
}
