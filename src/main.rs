//! `melanin`: estimate the eumelanin and pheomelanin in human hair from photographs, and convert
//! melanin amounts to other renderers' inputs.
//!
//! The CLI holds no physics (that lives in melanin-render and melanin-fitting). Each subcommand
//! is one file, `src/<name>.rs`, with `pub struct Args` (clap derive) and
//! `pub fn run(args: Args) -> Result<(), CliError>`. Adding one is two lines below: its `mod`
//! line and its entry in `subcommands!`; the entry's doc comment is its one-line help.

mod bench_cmd;
mod cli_error;
mod export_cmd;
mod fit_bench;
mod fit_cmd;
mod logger;
mod plan_cmd;
mod regress_cmd;
mod render_cmd;
mod sigma;

use clap::{Parser, Subcommand};
use cli_error::CliError;
use std::io::Write;
use std::process::ExitCode;

/// Declares `enum Command` (one clap subcommand per entry, holding `module::Args`) and its
/// dispatch `Command::run` (calling `module::run`), so the two cannot drift apart.
macro_rules! subcommands {
    ($( $(#[$meta:meta])* $variant:ident($module:ident), )*) => {
        #[derive(Subcommand, Debug)]
        enum Command {
            $( $(#[$meta])* $variant($module::Args), )*
        }

        impl Command {
            fn run(self) -> Result<(), CliError> {
                match self {
                    $( Command::$variant(args) => $module::run(args), )*
                }
            }
        }
    };
}

subcommands! {
    /// Convert between melanin amounts, sigma_a, pbrt and Blender Cycles inputs.
    Sigma(sigma),
    /// Render a scene file (strands, regions, melanin, camera, lights) to PNG or EXR.
    Render(render_cmd),
    /// Fit per-region eumelanin / pheomelanin curves to a photo of hair (melanin-fit/1 JSON).
    Fit(fit_cmd),
    /// Fit synthetic renders with known melanin and check the fits against the truth.
    Regress(regress_cmd),
    /// Time render and fit settings against their error; the Pareto table and plot.
    Bench(bench_cmd),
    /// Print what a render or a fit can skip within an error bound (--explain of the planners).
    Plan(plan_cmd),
    /// Write a fit's melanin and fibre as Blender, pbrt-v4 or Mitsuba 3 hair materials.
    Export(export_cmd),
}

/// Estimate the melanin in human hair from photographs (Marschner 2003 fibre scattering, Zinke
/// 2008 dual scattering, the absorption of Nagasawa et al. 2018).
#[derive(Parser, Debug)]
#[command(name = "melanin", version, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,

    /// Print the libraries' debug messages (the optimiser's trace) to stderr.
    #[arg(long, global = true)]
    debug: bool,
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // clap's own message already starts with "error:"; --help and --version come here
            // too, with exit code 0 and their text on stdout.
            let _ = e.print();
            return ExitCode::from(u8::try_from(e.exit_code()).unwrap_or(2));
        }
    };
    logger::install(cli.debug);
    match cli.command.run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // Not eprintln!: it panics if stderr is closed.
            let _ = writeln!(std::io::stderr(), "error: {e}");
            e.exit_code()
        }
    }
}
