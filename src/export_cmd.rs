//! `melanin export`: turn a fit (FIT.json, schema melanin-fit/1) into materials for Blender
//! (a Python script), pbrt-v4 or Mitsuba 3. All conversions are in
//! `melanin_fitting::export`; this file parses arguments and writes the file.

use crate::cli_error::{write_stdout, CliError};
use melanin_fitting::export::{
    self, ExportError, ExportFit, ExportOptions, Target, DEFAULT_PIECE_TOLERANCE,
};
use std::path::PathBuf;

/// Write a fit's melanin and fibre as materials another renderer loads.
///
/// blender: a Python script (Blender 3.4+) that builds one Principled Hair BSDF material per
/// region, the melanin curve rebuilt from Hair Info Intercept; run it with `blender -b
/// FILE.blend --python OUT.py -- --object NAME --save` or from the Text Editor. pbrt: pbrt-v4
/// `MakeNamedMaterial` blocks of type "hair". mitsuba: Mitsuba 3 "hair" BSDFs as a Python dict
/// (or XML for OUT.xml). pbrt and Mitsuba cannot vary melanin along a strand: a curve that is
/// not flat becomes one material per piece of t. Each file states its unit conversions and the
/// fit's warnings in a header comment (docs/guide/export.md).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The fit result (schema melanin-fit/1, written by `melanin fit`).
    fit: PathBuf,

    /// The renderer to export for.
    #[arg(long, value_name = "RENDERER", value_parser = Target::NAMES)]
    to: String,

    /// The file to write (replaced atomically).
    #[arg(short, long, value_name = "OUT")]
    output: PathBuf,

    /// Blender: assign the materials to this object (every region's, into its material slots in
    /// region order), or REGION=NAME to assign one region's. Repeatable.
    #[arg(long, value_name = "NAME|REGION=NAME")]
    object: Vec<String>,

    /// Blender: the Principled Hair parametrization: "absorption" (Absorption Coefficient =
    /// sigma_a, exact) or "melanin" (Melanin and Melanin Redness in Cycles' pigment spectra).
    #[arg(long, value_name = "MODE", value_parser = ["absorption", "melanin"])]
    parametrization: Option<String>,

    /// pbrt, mitsuba: a curve that is not flat is cut into pieces of t, each within this
    /// melanin amount of the curve (in [0.001, 1]).
    #[arg(long, value_name = "RHO")]
    piece_tolerance: Option<f64>,

    /// mitsuba: "python" (a dict for mi.load_dict) or "xml"; default: xml for an OUT ending in
    /// .xml, else python.
    #[arg(long, value_name = "FORMAT", value_parser = ["python", "xml"])]
    format: Option<String>,

    /// Print nothing on success.
    #[arg(long)]
    quiet: bool,
}

fn cli(e: ExportError) -> CliError {
    match e {
        ExportError::Input(m) => CliError::usage(m),
        ExportError::Write(m) => CliError::failure(m),
    }
}

pub fn run(args: Args) -> Result<(), CliError> {
    let target: Target = args.to.parse().map_err(cli)?;
    // Options of one renderer given for another are a mistake worth saying.
    let only = |given: bool, flag: &str, for_target: Target| {
        if given && target != for_target {
            Err(CliError::usage(format!(
                "{flag} applies to --to {} only",
                for_target.name()
            )))
        } else {
            Ok(())
        }
    };
    only(!args.object.is_empty(), "--object", Target::Blender)?;
    only(
        args.parametrization.is_some(),
        "--parametrization",
        Target::Blender,
    )?;
    only(args.format.is_some(), "--format", Target::Mitsuba)?;
    if args.piece_tolerance.is_some() && target == Target::Blender {
        return Err(CliError::usage("--piece-tolerance applies to --to pbrt and --to mitsuba only (Blender follows the curve exactly)"));
    }
    if args.output.is_dir() {
        return Err(CliError::usage(format!(
            "-o {}: is a directory, not a file",
            args.output.display()
        )));
    }
    if let (Ok(a), Ok(b)) = (args.fit.canonicalize(), args.output.canonicalize()) {
        if a == b {
            return Err(CliError::usage(format!(
                "-o {}: is the fit itself; write the export to another file",
                args.output.display()
            )));
        }
    }
    let fit = ExportFit::load(&args.fit).map_err(cli)?;
    let objects = args
        .object
        .iter()
        .map(|o| match o.split_once('=') {
            Some((region, name)) if fit.regions.iter().any(|r| r.name == region) => {
                (Some(region.to_string()), name.to_string())
            }
            _ => (None, o.clone()),
        })
        .collect();
    let xml = match args.format.as_deref() {
        Some(f) => f == "xml",
        None => args
            .output
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("xml")),
    };
    let options = ExportOptions {
        objects,
        blender_melanin: args.parametrization.as_deref() == Some("melanin"),
        piece_tolerance: args.piece_tolerance.unwrap_or(DEFAULT_PIECE_TOLERANCE),
        mitsuba_xml: xml,
    };
    let text = export::export(&fit, target, &options).map_err(cli)?;
    export::write(&args.output, &text).map_err(cli)?;
    if args.quiet {
        return Ok(());
    }
    let regions: Vec<&str> = fit.regions.iter().map(|r| r.name.as_str()).collect();
    let mut out = format!(
        "wrote {} ({} export, region{} {})\n",
        args.output.display(),
        target.name(),
        if regions.len() == 1 { "" } else { "s" },
        regions.join(", ")
    );
    match fit.warnings.len() {
        0 => {}
        1 => out += "the fit's warning is repeated in the header\n",
        n => out += &format!("the fit's {n} warnings are repeated in the header\n"),
    }
    write_stdout(&out)
}
