//! The regression suite (`melanin regress`): fits of synthetic photos with known
//! melanin, rendered by the full strand renderer (never the fitter's surrogate).
//!
//! Each [`Case`] describes a scene (a generated swatch or the TressFX ponytail head, one or two
//! scalp regions with their true rho_e(t) and rho_p(t) and per-strand jitter, one light, an
//! ambient environment) and a camera photo of it (exposure, sensor noise, 8-bit PNG, JPEG or
//! float EXR, optionally a grey card). [`run_case`]:
//!
//! 1. writes the scene JSON and renders it with `melanin_render::integrator::render`, with the
//!    region, t and coverage AOVs;
//! 2. makes the photo: a gain (exposed so that the 99th percentile of the hair or an 18% grey
//!    card, whichever is brighter, sits below clipping), a grey card painted where no hair is,
//!    Poisson-Gaussian sensor noise, then the file format's quantisation, written to disk and
//!    read back through `Photo::open` like any user photo;
//! 3. writes the fit spec a user would write: rectangles (one-region swatches) or painted
//!    masks (two regions, the head) from the AOVs, on swatches inside the hair's bounding box
//!    inset by 12% / 5% (off the sparse outer edge), root and tip points where the AOV's t is
//!    0 and 1, the light (given or "auto"), the exposure (given, the card, or "auto"), the
//!    ambient level where the case gives it, and `model.ambient_behind` for the swatches (they
//!    hang free in the environment, which lights them through the hair from behind too);
//! 4. fits with `run_fit` and the render crate's physics ([`RenderPhysics`]);
//! 5. compares with the truth ([`Tolerance`]) and, in the full suite, re-renders the scene with
//!    the fitted melanin through the same strand renderer to give the Delta E00 a user would
//!    see between the photo and `melanin render SCENE --params FIT.json`.
//!
//! Tolerances: where the photo shows body colour, rho within [`RHO_TOL`] (constant
//! curves, one knot) and root-to-tip curves within [`CURVE_RMS_TOL`] RMS over the observed
//! t-range; where it does not (dark hair), the truth within [`DARK_SIGMAS`] reported std. A
//! part of a strand counts as showing body colour when its red-channel sigma_a is at most
//! that of rho_e = [`DARK_RHO_E`] without pheomelanin (0.86 per radius): beyond it TT, TRT and
//! multiple scattering are absorbed even in red (docs/reference.md, "Uncertainty": dark hair). A
//! failing case is never given a looser tolerance: it fails, and its numbers are in the report.
//! A case may carry a documented `expected_failure` (a stated, reviewed reason); such a case
//! still runs and is reported, and does not fail the suite.
use crate::error::EvalError;
use melanin_fitting::compare;
use melanin_fitting::fit::{run_fit, FitState, DARK_RHO_E};
use melanin_fitting::objective::curve as knot_curve;
use melanin_fitting::photo::{linear_to_srgb, Photo};
use melanin_fitting::physics::RenderPhysics;
use melanin_fitting::spec::FitSpec;
use melanin_fitting::surrogate::SurrogateConfig;
use melanin_physics::absorption::sigma_a_rho;
use melanin_render::generate::Rng;
use melanin_render::integrator::{self, RenderOutput};
use melanin_render::scene::{FitMelanin, Overrides, SceneFile};
use melanin_render::strand_melanin::{Curve, RegionMelanin};
use serde::Serialize;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

mod cases;
mod judge;
mod photo;
mod report;
mod run;
mod scene;

pub use cases::*;
pub use judge::*;
pub use photo::*;
pub use report::*;
pub use run::*;
pub use scene::*;

#[cfg(test)]
mod tests;
