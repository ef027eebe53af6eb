//! Which fibre scattering model a scene or a fit uses, and its JSON form.
//!
//! [`Fiber`] holds one of the models behind the [`FiberModel`] interface and dispatches to it
//! (a closed set: every consumer, from dual-scattering tables to the fitter, works with either).
//! The JSON object `"fiber"` is the same in scene files and fit specs
//! ([`crate::fiber_config::FiberConfig`]).
use crate::angles::FiberAngles;
use crate::chiang::Chiang;
use crate::fiber_model::{FiberModel, ScatterPoint, MAX_LOBES};
use crate::marschner::Marschner;
use crate::sampling::Rng;
use glam::DVec3;

pub use crate::marschner::params::{FiberParams, FiberSpec, ECCENTRICITY_MAX, ECCENTRICITY_MIN};

/// A fibre scattering model (one variant per model), dispatching [`FiberModel`].
#[derive(Clone, Debug)]
pub enum Fiber {
    /// Marschner et al. 2003 with the residual lobe and the energy normalisation
    /// ([`crate::marschner`]).
    Marschner(Marschner),
    /// Chiang et al. 2016, energy conserving, with d'Eon's longitudinal lobes
    /// ([`crate::chiang`]).
    Chiang(Chiang),
}

impl From<Chiang> for Fiber {
    fn from(m: Chiang) -> Fiber {
        Fiber::Chiang(m)
    }
}

impl From<Marschner> for Fiber {
    fn from(m: Marschner) -> Fiber {
        Fiber::Marschner(m)
    }
}

impl Fiber {
    /// The Marschner model, if this is one (its parameters and tables for code that is
    /// specific to it).
    pub fn as_marschner(&self) -> Option<&Marschner> {
        match self {
            Fiber::Marschner(m) => Some(m),
            Fiber::Chiang(_) => None,
        }
    }

    /// The Chiang model, if this is one.
    pub fn as_chiang(&self) -> Option<&Chiang> {
        match self {
            Fiber::Chiang(m) => Some(m),
            Fiber::Marschner(_) => None,
        }
    }
}

macro_rules! dispatch {
    ($self:ident, $m:ident => $e:expr) => {
        match $self {
            Fiber::Marschner($m) => $e,
            Fiber::Chiang($m) => $e,
        }
    };
}

impl FiberModel for Fiber {
    fn name(&self) -> &'static str {
        dispatch!(self, m => m.name())
    }
    fn eta(&self) -> f64 {
        dispatch!(self, m => FiberModel::eta(m))
    }
    fn lobes_rgb(&self, a: &FiberAngles, sigma_a: [f64; 3]) -> [[f64; 3]; 3] {
        dispatch!(self, m => FiberModel::lobes_rgb(m, a, sigma_a))
    }
    fn lobes_rgb_masked(
        &self,
        a: &FiberAngles,
        sigma_a: [f64; 3],
        lobes: [bool; 3],
    ) -> [[f64; 3]; 3] {
        dispatch!(self, m => FiberModel::lobes_rgb_masked(m, a, sigma_a, lobes))
    }
    fn eval_masked(&self, a: &FiberAngles, sigma_a: f64, lobes: [bool; 3]) -> f64 {
        dispatch!(self, m => FiberModel::eval_masked(m, a, sigma_a, lobes))
    }
    fn eval_rgb(&self, wi: DVec3, wo: DVec3, tangent: DVec3, sigma_a: [f64; 3]) -> [f64; 3] {
        dispatch!(self, m => FiberModel::eval_rgb(m, wi, wo, tangent, sigma_a))
    }
    fn eval_at(&self, wi: DVec3, p: &ScatterPoint) -> [f64; 3] {
        dispatch!(self, m => m.eval_at(wi, p))
    }
    fn eval_at_masked(&self, wi: DVec3, p: &ScatterPoint, lobes: [bool; 3]) -> [f64; 3] {
        dispatch!(self, m => m.eval_at_masked(wi, p, lobes))
    }
    fn shades_per_offset(&self) -> bool {
        dispatch!(self, m => m.shades_per_offset())
    }
    fn sample(&self, p: &ScatterPoint, rng: &mut Rng) -> Option<DVec3> {
        dispatch!(self, m => m.sample(p, rng))
    }
    fn pdf(&self, p: &ScatterPoint, wi: DVec3) -> f64 {
        dispatch!(self, m => m.pdf(p, wi))
    }
    fn attenuations(&self, zeta: f64, h: f64, sigma_a: [f64; 3]) -> [[f64; 3]; 4] {
        dispatch!(self, m => m.attenuations(zeta, h, sigma_a))
    }
    fn lobe_count(&self) -> usize {
        dispatch!(self, m => m.lobe_count())
    }
    fn lobe_slot(&self, k: usize) -> usize {
        dispatch!(self, m => m.lobe_slot(k))
    }
    fn lobe_shift(&self, k: usize) -> f64 {
        dispatch!(self, m => FiberModel::lobe_shift(m, k))
    }
    fn lobe_width(&self, k: usize) -> f64 {
        dispatch!(self, m => FiberModel::lobe_width(m, k))
    }
    fn longitudinal(&self, k: usize, theta_i: f64, theta_r: f64, extra_variance: f64) -> f64 {
        dispatch!(self, m => FiberModel::longitudinal(m, k, theta_i, theta_r, extra_variance))
    }
    fn geometry_factor(&self, theta_i: f64, theta_r: f64) -> f64 {
        dispatch!(self, m => m.geometry_factor(theta_i, theta_r))
    }
    fn azimuthal_argument(&self, theta_i: f64, theta_r: f64) -> f64 {
        dispatch!(self, m => m.azimuthal_argument(theta_i, theta_r))
    }
    fn azimuthal_rgb(&self, zeta: f64, phi: f64, sigma_a: [f64; 3]) -> [[f64; 3]; MAX_LOBES] {
        dispatch!(self, m => FiberModel::azimuthal_rgb(m, zeta, phi, sigma_a))
    }
}
