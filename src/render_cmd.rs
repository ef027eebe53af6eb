//! `melanin render`: render a scene file (strands, scalp regions, melanin curves, camera,
//! lights) to a linear EXR or an sRGB PNG. All rendering is in `melanin_render`; this file
//! parses arguments, shows progress and writes files.

use crate::cli_error::{write_stdout, CliError};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use melanin_render::image_io::{self, aov_path, FileKind, Image};
use melanin_render::integrator::{self, Mode, RenderOutput};
use melanin_render::planner::{self, PlanOptions};
use melanin_render::scene::{FitMelanin, Overrides, SceneFile};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Render a scene file (JSON) to OUT.png (8-bit sRGB) or OUT.exr (linear float).
///
/// Modes: dual (Marschner + Zinke dual scattering, the default), single (Marschner only, hard
/// shadows), path (brute-force path tracing among the fibres: the slow reference). With --aov,
/// OUT.region.png (region colours), OUT.t.exr (t along the strand, -1 off the hair) and
/// OUT.coverage.exr (fraction of samples on hair) are written beside the image.
///
/// With --plan (or --explain, which prints its decisions first) the render goes through the
/// planner: strands that can neither appear in the image nor shadow it are culled, and terms
/// whose share of the hair's mean radiance is within --bound are not evaluated.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The scene file (keys in docs/guide/scenes.md; examples in data/).
    scene: PathBuf,

    /// Output image: .png (8-bit sRGB) or .exr (linear f32).
    #[arg(short, long, value_name = "OUT")]
    output: PathBuf,

    /// Shading mode, overriding the scene's render.mode.
    #[arg(long, value_parser = ["dual", "single", "path"])]
    mode: Option<String>,

    /// Samples per pixel, overriding render.spp.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..))]
    spp: Option<u32>,

    /// Image width in pixels, overriding render.width.
    #[arg(long, value_name = "W", value_parser = clap::value_parser!(u32).range(1..))]
    width: Option<u32>,

    /// Image height in pixels, overriding render.height.
    #[arg(long, value_name = "H", value_parser = clap::value_parser!(u32).range(1..))]
    height: Option<u32>,

    /// Take the regions' melanin from a fit result (schema melanin-fit/1).
    #[arg(long, value_name = "FIT.json")]
    params: Option<PathBuf>,

    /// No progress bar and no summary line (errors and warnings are still printed).
    #[arg(long)]
    quiet: bool,

    /// Also write the AOVs OUT.region.png, OUT.t.exr and OUT.coverage.exr.
    #[arg(long)]
    aov: bool,

    /// Render through the planner: skip what the scene does not need within --bound (strands
    /// outside the view and its shadow volume; ambient, global multiple scattering, local
    /// backscatter or the light's direct TT / TRT lobe where their share is negligible).
    #[arg(long)]
    plan: bool,

    /// The planner's bound (implies --plan): the skipped terms together may change the hair's
    /// mean radiance by at most this fraction per channel.
    #[arg(long, value_name = "FRACTION")]
    bound: Option<f64>,

    /// Print the planner's decisions (each skip or keep, why, the bound, the estimated saving)
    /// before rendering, and render that plan (implies --plan). To stderr; --explain=stdout
    /// prints to stdout.
    #[arg(long, value_name = "WHERE", num_args = 0..=1, require_equals = true, default_missing_value = "stderr", value_parser = ["stderr", "stdout"])]
    explain: Option<String>,
}

fn warn(m: &str) {
    let _ = writeln!(std::io::stderr(), "warning: {m}");
}

pub fn run(args: Args) -> Result<(), CliError> {
    // Check the output name before any work.
    FileKind::of(&args.output)?;
    let mut scene_file =
        SceneFile::load(&args.scene).map_err(|e| CliError::usage(e.to_string()))?;
    if let Some(p) = &args.params {
        let fit = FitMelanin::load(p).map_err(|e| CliError::usage(e.to_string()))?;
        for w in scene_file.apply_fit(&fit) {
            warn(&w);
        }
    }
    let overrides = Overrides {
        mode: args
            .mode
            .as_deref()
            .map(|m| m.parse::<Mode>())
            .transpose()
            .map_err(CliError::usage)?,
        spp: args.spp,
        width: args.width,
        height: args.height,
    };
    let t0 = Instant::now();
    let planning = args.plan || args.bound.is_some() || args.explain.is_some();
    let (scene, settings, strands, segments, region_colours) = if planning {
        let opts = PlanOptions {
            bound: args.bound.unwrap_or(planner::DEFAULT_BOUND),
            ..PlanOptions::default()
        };
        let p = planner::build_planned(&scene_file, &overrides, &opts, true)
            .map_err(|e| CliError::usage(e.to_string()))?;
        match args.explain.as_deref() {
            Some("stdout") => write_stdout(&p.plan.explain())?,
            Some(_) => {
                let _ = std::io::stderr().write_all(p.plan.explain().as_bytes());
            }
            None => {}
        }
        let b = p.built;
        (
            b.scene,
            b.settings,
            b.info.strands,
            b.info.segments,
            b.info.region_colours,
        )
    } else {
        let (scene, settings, info) = scene_file
            .build(&overrides)
            .map_err(|e| CliError::usage(e.to_string()))?;
        (
            scene,
            settings,
            info.strands,
            info.segments,
            info.region_colours,
        )
    };
    let build_seconds = t0.elapsed().as_secs_f64();

    // The bar stays hidden for the first second so quick renders print nothing.
    let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::hidden());
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} rendering [{bar:40}] {pos}/{len} tiles, {elapsed} elapsed, ~{eta} left",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    let shown = AtomicBool::new(false);
    let start = Instant::now();
    let progress = |done: u64, total: u64| {
        if args.quiet {
            return;
        }
        bar.set_length(total);
        bar.set_position(done);
        if !shown.load(Ordering::Relaxed)
            && start.elapsed().as_secs_f64() > 1.0
            && !shown.swap(true, Ordering::Relaxed)
        {
            bar.set_draw_target(ProgressDrawTarget::stderr());
        }
    };
    let out = integrator::render(&scene, &settings, &progress).map_err(CliError::usage)?;
    bar.finish_and_clear();

    image_io::write_image(&args.output, &out.image)?;
    if args.aov {
        write_aovs(&args.output, &out, &region_colours)?;
    }
    if !args.quiet {
        let s = &out.stats;
        // Mean linear colour of the pixels mostly covered by hair: a quick check of the look.
        let (mut m, mut k) = ([0.0f64; 3], 0usize);
        for (p, &c) in out.image.pixels.iter().zip(&out.coverage) {
            if c > 0.5 {
                for i in 0..3 {
                    m[i] += p[i];
                }
                k += 1;
            }
        }
        let m = m.map(|v| v / k.max(1) as f64);
        let _ = writeln!(
            std::io::stderr(),
            "{}: {} x {} px, {} spp, mode {}, {} strands ({} segments); scene {:.2} s, setup {:.2} s, render {:.2} s; hair mean linear RGB ({:.4}, {:.4}, {:.4}) over {} px",
            args.output.display(),
            out.image.width,
            out.image.height,
            settings.spp,
            settings.mode.name(),
            strands,
            segments,
            build_seconds,
            s.setup_seconds,
            s.render_seconds,
            m[0],
            m[1],
            m[2],
            k
        );
    }
    Ok(())
}

fn write_aovs(output: &Path, out: &RenderOutput, colours: &[[u8; 3]]) -> Result<(), CliError> {
    let (w, h) = (out.image.width, out.image.height);
    let codes: Vec<[u8; 3]> = out
        .region
        .iter()
        .map(|r| r.map_or([0, 0, 0], |i| colours.get(i).copied().unwrap_or([255; 3])))
        .collect();
    image_io::write_png_codes(&aov_path(output, "region", "png"), w, h, &codes)?;
    let grey = |v: &[f64]| Image {
        width: w,
        height: h,
        pixels: v.iter().map(|&x| [x; 3]).collect(),
    };
    let t: Vec<f64> = out
        .t
        .iter()
        .map(|&t| if t.is_nan() { -1.0 } else { t })
        .collect();
    image_io::write_image(&aov_path(output, "t", "exr"), &grey(&t))?;
    image_io::write_image(&aov_path(output, "coverage", "exr"), &grey(&out.coverage))?;
    Ok(())
}
