//! Run time against error (`melanin bench`), in one run, for rendering and
//! for fitting, and the measured saving and error of every skip the planners can make.
//!
//! **Render side.** Scenes from the regression suite's generator (regress/): a brown swatch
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
use crate::error::EvalError;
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

mod fit_runs;
mod fit_side;
mod plot;
mod print;
mod render_runs;
mod render_side;
mod report;
mod run;

pub use fit_runs::*;
use fit_side::*;
pub use plot::*;
pub use print::*;
pub use render_runs::*;
use render_side::*;
pub use report::*;
pub use run::*;

#[cfg(test)]
mod tests;
