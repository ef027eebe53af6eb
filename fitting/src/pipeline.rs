//! The whole fit of a photo, from spec to files: the photo decoded and the fibre model built
//! ([`open_inputs`]), the fit (of a plan, when one is given), the strand re-render of each
//! region, the quality figures, and the result JSON with the optional comparison image and
//! curve plot written ([`fit_to_files`]); every stage timed. [`summary`] is the text
//! `melanin fit` prints.
use crate::compare::Quality;
use crate::fit::{open_photo, run_fit_with, FitState};
use crate::photo::Photo;
use crate::physics::RenderPhysics;
use crate::plan::PlannedFit;
use crate::rerender::RegionRerender;
use crate::result::FitJson;
use crate::solver::FitOptions;
use crate::spec::FitSpec;
use crate::surrogate::{PixelPhysics, SurrogateConfig};
use std::path::Path;
use std::time::Instant;

/// Why a fit to files stopped.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// Bad input: the photo, the spec's fibre, or a spec the photo cannot be fitted with.
    #[error("{0}")]
    Input(String),
    /// An output could not be made or written.
    #[error("{0}")]
    Write(String),
}

/// The decoded photo and the fibre model of a spec, and the time each took.
pub struct Inputs {
    pub photo: Photo,
    pub physics: RenderPhysics,
    /// (stage, wall seconds): decoding the photo, building the fibre model.
    pub times: Vec<(String, f64)>,
}

/// The files a fit writes: the result (`melanin-fit/1` JSON, atomically) and optionally the
/// comparison image and the curve plot.
pub struct Outputs<'a> {
    pub fit: &'a Path,
    pub compare: Option<&'a Path>,
    pub plot: Option<&'a Path>,
}

/// What a fit to files produced.
pub struct FitRun {
    pub state: FitState,
    pub quality: Quality,
    /// Per region (empty when the re-render failed: a warning of the state says why).
    pub rerenders: Vec<RegionRerender>,
    /// The document written to [`Outputs::fit`].
    pub doc: FitJson,
    /// Wall seconds of the fit itself, and its CPU seconds of this process where known.
    pub fit_seconds: f64,
    pub fit_cpu: Option<f64>,
    /// (stage, wall seconds) after the fit: re-render, quality, writing the outputs.
    pub times: Vec<(String, f64)>,
}

impl FitRun {
    /// Every stage as (name, wall seconds) in the order `melanin fit --verbose` prints them:
    /// the inputs', the fit's own, the fit's total (and CPU seconds), then the stages after it.
    pub fn stages(&self, inputs: &Inputs) -> Vec<(String, f64)> {
        let mut stages: Vec<(String, f64)> = inputs.times.clone();
        for (name, s) in &self.state.times {
            stages.push((format!("fit: {name}"), *s));
        }
        stages.push((
            "fit itself (total of the fit: stages)".into(),
            self.fit_seconds,
        ));
        if let Some(c) = self.fit_cpu {
            stages.push(("fit itself, CPU seconds of this process".into(), c));
        }
        stages.extend(self.times.iter().cloned());
        stages
    }
}

/// Decodes the spec's photo and builds its fibre model. `progress(message)` is called as each
/// stage starts.
pub fn open_inputs(
    spec: &FitSpec,
    progress: &mut dyn FnMut(&str),
) -> Result<Inputs, PipelineError> {
    let mut times: Vec<(String, f64)> = Vec::new();
    progress("reading photo");
    let t = Instant::now();
    let photo = open_photo(spec).map_err(|e| PipelineError::Input(e.to_string()))?;
    times.push(("decode photo".into(), t.elapsed().as_secs_f64()));

    progress("fibre model tables");
    let t = Instant::now();
    let params = RenderPhysics::params_from_spec(spec.fiber.as_ref())
        .map_err(|e| PipelineError::Input(e.0))?;
    let physics = RenderPhysics::new(params);
    times.push((
        "fibre model (dual-scattering table)".into(),
        t.elapsed().as_secs_f64(),
    ));
    Ok(Inputs {
        photo,
        physics,
        times,
    })
}

/// Fits the spec to the photo of `inputs` (the plan's spec and surrogate physics when
/// `planned` is given), re-renders each region with the fibre model's own dual-scattering
/// table, measures the quality, and writes `outputs`. `progress(message)` is called as each
/// stage starts.
pub fn fit_to_files(
    spec: &FitSpec,
    inputs: &Inputs,
    planned: Option<&PlannedFit>,
    opts: FitOptions,
    outputs: &Outputs,
    progress: &mut dyn FnMut(&str),
) -> Result<FitRun, PipelineError> {
    let (photo, physics) = (&inputs.photo, &inputs.physics);
    let mut times: Vec<(String, f64)> = Vec::new();
    let (spec, model): (&FitSpec, &dyn PixelPhysics) =
        planned.map_or((spec, physics), |p| (p.spec(), p.physics()));
    let cpu0 = melanin_render::process_time::cpu_seconds();
    let mut state: FitState = run_fit_with(
        spec,
        photo,
        model,
        SurrogateConfig::default(),
        opts,
        &mut |stage| progress(stage),
    )
    .map_err(|e| PipelineError::Input(e.to_string()))?;
    if let Some(p) = planned {
        p.finish(&mut state);
    }
    let fit_seconds = state.seconds;
    let fit_cpu = melanin_render::process_time::cpu_seconds()
        .zip(cpu0)
        .map(|(a, b)| a - b);

    progress("strand re-render");
    let t = Instant::now();
    // The fibre model's own dual-scattering table (the fit's spec built it), not the plan's
    // surrogate cut.
    // A fit whose re-render fails is still a fit: it is written with a warning and without the
    // mean-colour figures; only the comparison image needs the re-render.
    let (rerenders, rerender_error) =
        match crate::rerender::rerender_regions(&state, photo, &physics.dual) {
            Ok(v) => (v, None),
            Err(e) => {
                state.warnings.push(format!(
                    "no re-render: {e}; quality has no mean-colour figures"
                ));
                (Vec::new(), Some(e))
            }
        };
    times.push(("strand re-render".into(), t.elapsed().as_secs_f64()));

    progress("quality");
    let t = Instant::now();
    let quality = crate::compare::quality(&state, photo).with_rerenders(&rerenders);
    times.push(("quality (Delta E00)".into(), t.elapsed().as_secs_f64()));

    let t = Instant::now();
    if let Some(p) = outputs.compare {
        progress("compare image");
        if let Some(e) = &rerender_error {
            return Err(PipelineError::Write(format!(
                "{}: the comparison image needs the strand re-render, which failed: {e}",
                p.display()
            )));
        }
        crate::compare::write_compare(&state, photo, &rerenders, p)
            .map_err(|e| PipelineError::Write(e.to_string()))?;
    }
    if let Some(p) = outputs.plot {
        progress("plot");
        crate::plot::write_plot(&state, p).map_err(|e| PipelineError::Write(e.to_string()))?;
    }
    let doc = crate::result::to_json(&state, &quality);
    crate::result::write_json(&doc, outputs.fit)
        .map_err(|e| PipelineError::Write(e.to_string()))?;
    times.push(("write outputs".into(), t.elapsed().as_secs_f64()));
    Ok(FitRun {
        state,
        quality,
        rerenders,
        doc,
        fit_seconds,
        fit_cpu,
        times,
    })
}

/// The text `melanin fit` prints after a fit: per region its curves with their std, the
/// exposure, light and surrogate Delta E00, the chart, the re-render's Delta E00, the random
/// starts, the warnings, with `verbose` the `stages`, and the file written.
pub fn summary(run: &FitRun, stages: &[(String, f64)], verbose: bool, written: &Path) -> String {
    let (state, quality, doc) = (&run.state, &run.quality, &run.doc);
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
    for (reg, rr) in state.regions.iter().zip(&run.rerenders) {
        out += &format!(
            "region \"{}\": region-mean colour against the strand re-render Delta E00 {:.2}\n",
            reg.name, rr.delta_e00_mean_colour
        );
    }
    if !state.random_starts.is_empty() {
        out += &starts_summary(state);
    }
    for w in &state.warnings {
        out += &format!("warning: {w}\n");
    }
    if verbose {
        out += "stages (wall seconds):\n";
        for (name, s) in stages {
            out += &format!("  {name:<44} {s:>8.3}\n");
        }
    }
    out += &format!("wrote {}\n", written.display());
    out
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
