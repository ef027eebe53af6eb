//! The planner's options: the relative radiance bound, the probe's size and the frustum
//! culling mode, with their defaults.
use crate::error::SceneError;
/// Default bound: the skipped parts change the hair's mean radiance by at most 1% per channel.
pub const DEFAULT_BOUND: f64 = 0.01;
/// At the 95th percentile of probe hits a skipped part may reach this many times the bound of
/// the mean hair radiance.
pub const P95_FACTOR: f64 = 3.0;
/// Probe grid side (rays per image axis).
pub const DEFAULT_PROBE: usize = 48;
/// With an ambient environment, strands within this fraction of the image size outside the view
/// are kept (they occlude the environment of visible strands near the border).
pub const AMBIENT_MARGIN: f64 = 0.1;

/// Options of the planner.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanOptions {
    /// Relative radiance bound (see the module doc).
    pub bound: f64,
    /// Probe rays per image axis.
    pub probe: usize,
    /// Cull strands outside the view (and its shadow volume).
    pub cull: Cull,
}

impl Default for PlanOptions {
    fn default() -> Self {
        PlanOptions {
            bound: DEFAULT_BOUND,
            probe: DEFAULT_PROBE,
            cull: Cull::Safe,
        }
    }
}

impl PlanOptions {
    pub fn validate(&self) -> Result<(), SceneError> {
        if !(self.bound.is_finite() && (0.0..1.0).contains(&self.bound)) {
            return Err(SceneError(format!(
                "plan bound must be in [0, 1), got {}",
                self.bound
            )));
        }
        if !(4..=1024).contains(&self.probe) {
            return Err(SceneError(format!(
                "plan probe must be in 4..=1024 rays per axis, got {}",
                self.probe
            )));
        }
        Ok(())
    }
}

/// Frustum culling.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cull {
    Off,
    /// Only where it is exact: `dual` or `single` mode, exact fibre counts toward the lights,
    /// and either no ambient environment or exact ambient counts (`ambient_count` "rays").
    Safe,
    /// Also with an ambient environment, keeping a margin of [`AMBIENT_MARGIN`] of the image
    /// around the view (ambient occlusion by strands beyond it is lost; `melanin bench` shows
    /// what that costs).
    IgnoreAmbient,
}
