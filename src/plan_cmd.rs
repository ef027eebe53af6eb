//! `melanin plan`: what a render or a fit can skip within a stated error bound, and why.
//! CLI glue only; the planners live in melanin_render::planner and melanin_fitting::plan.

use crate::cli_error::{write_stdout, CliError};
use melanin_fitting::photo::Photo;
use melanin_fitting::physics::RenderPhysics;
use melanin_fitting::plan::{plan_fit, FitPlanOptions, PlannedFit};
use melanin_fitting::spec::FitSpec;
use melanin_render::planner::{self, Cull, PlanOptions};
use melanin_render::scene::{Overrides, SceneFile};
use std::io::Write;
use std::path::PathBuf;

/// Print the planner's decisions for a scene file or a fit spec, without running anything: what
/// `melanin render --explain` and `melanin fit --explain` print before they run that plan.
///
/// A scene (JSON with "hair" and "camera"): strands outside the view and its shadow volume,
/// regions left without strands, and the terms (direct TT and TRT, global multiple scattering,
/// local backscatter, ambient) whose share of the hair's mean radiance is within the bound,
/// estimated from a probe of camera rays. A fit spec (JSON with "regions" and "light"): regions
/// with no usable pixel, knots outside the observed t-range, the deep-layer cut. `melanin bench`
/// measures what each skip saves and costs.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A scene file or a fit spec (.json).
    input: PathBuf,

    /// Skipped parts may change the mean hair radiance by at most this fraction per channel.
    #[arg(long, value_name = "FRACTION", default_value_t = planner::DEFAULT_BOUND)]
    bound: f64,

    /// Probe rays per image axis (scenes).
    #[arg(long, value_name = "N", default_value_t = planner::DEFAULT_PROBE)]
    probe: usize,

    /// With a fit spec: use this photo instead of the spec's.
    #[arg(long, value_name = "PHOTO")]
    photo: Option<PathBuf>,

    /// Shading mode, overriding the scene's render.mode (scenes).
    #[arg(long, value_parser = ["dual", "single", "path"])]
    mode: Option<String>,

    /// Samples per pixel, image width and height, overriding the scene's (scenes).
    #[arg(long, value_name = "N")]
    spp: Option<u32>,
    #[arg(long, value_name = "W")]
    width: Option<u32>,
    #[arg(long, value_name = "H")]
    height: Option<u32>,
}

pub fn run(args: Args) -> Result<(), CliError> {
    let text = std::fs::read_to_string(&args.input)
        .map_err(|e| CliError::usage(format!("cannot read {}: {e}", args.input.display())))?;
    let v: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| CliError::usage(format!("{}: {e}", args.input.display())))?;
    if v.get("hair").is_some() && v.get("camera").is_some() {
        let sf =
            SceneFile::parse(&text, &args.input).map_err(|e| CliError::usage(e.to_string()))?;
        let mode = args
            .mode
            .as_deref()
            .map(|m| m.parse::<melanin_render::integrator::Mode>())
            .transpose()
            .map_err(CliError::usage)?;
        let ov = Overrides {
            mode,
            spp: args.spp,
            width: args.width,
            height: args.height,
        };
        let opts = PlanOptions {
            bound: args.bound,
            probe: args.probe,
            cull: Cull::Safe,
        };
        let p = planner::build_planned(&sf, &ov, &opts, false)
            .map_err(|e| CliError::usage(e.to_string()))?;
        write_stdout(&p.plan.explain())
    } else if v.get("regions").is_some() && v.get("light").is_some() {
        let spec = FitSpec::from_file(&args.input, args.photo.as_deref())
            .map_err(|e| CliError::usage(e.0))?;
        let photo =
            melanin_fitting::fit::open_photo(&spec).map_err(|e| CliError::usage(e.to_string()))?;
        let plan = plan_fit(&spec, &photo, &FitPlanOptions::default())
            .map_err(|e| CliError::usage(e.0))?;
        write_stdout(&plan.explain())
    } else {
        Err(CliError::usage(format!(
            "{}: neither a scene file (keys \"hair\", \"camera\") nor a fit spec (keys \"regions\", \"light\")",
            args.input.display()
        )))
    }
}

/// `melanin fit --explain[=WHERE]`: plans the fit, prints the plan to stderr (or stdout) before
/// the work and returns it for the fit to run (None without --explain).
pub fn explain_fit<'a>(
    to: Option<&str>,
    spec: &FitSpec,
    photo: &Photo,
    physics: &'a RenderPhysics,
) -> Result<Option<PlannedFit<'a>>, CliError> {
    let Some(to) = to else { return Ok(None) };
    let p = PlannedFit::new(spec, photo, physics, &FitPlanOptions::default())
        .map_err(|e| CliError::usage(e.0))?;
    if to == "stdout" {
        write_stdout(&p.plan.explain())?;
    } else {
        let _ = std::io::stderr().write_all(p.plan.explain().as_bytes());
    }
    Ok(Some(p))
}
