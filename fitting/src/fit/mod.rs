//! The fit pipeline: spec + photo + physics -> fitted melanin curves with uncertainty.
//!
//! Stages (each timed, printed by `melanin fit --verbose`): region pixels, orientation and
//! binning, tables of the surrogate, (light search,) optimisation, uncertainty, quality.
//! [`run_fit`] runs them (run.rs) on the inputs of inputs.rs; ambient.rs integrates a fitted
//! ambient level out of the melanin's std; warnings.rs words what the data cannot tell;
//! state.rs holds what a fit produced.
mod ambient;
mod inputs;
mod run;
mod state;
mod warnings;

pub use ambient::{
    ambient_marginal, AmbientMarginal, AmbientNode, AMBIENT_NODES, AMBIENT_STEP, AMBIENT_TAIL,
    BRANCH_ITERS, BRANCH_MARGIN,
};
pub use inputs::{light_candidates, open_photo};
pub use run::{run_fit, run_fit_with};
pub use state::{FitError, FitState, ObservationReport, RegionResult, StartEnd};
pub use warnings::{DARK_RHO_E, FEW_PIXELS};

#[cfg(test)]
mod tests;
