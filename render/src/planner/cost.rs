//! The cost model of the planner's estimated savings: the measured cost constants of culling,
//! the ambient directions and the direct lobes, and the saving of skipping a term.
use super::term::Term;
use crate::integrator::{FibreCount, RenderScene, RenderSettings};

/// Share of a render's wall time that scales with the number of strands built (strand
/// preparation, BVH build, part of the traversal): `melanin bench --quick` measured CPU savings
/// of 10%, -9%, 8% and 8% for 47% of the strands culled on the head zoom in four runs
/// (0.21, -0.19, 0.17, 0.17; the full-size bench 12%: 0.26), so this is known
/// to +-0.05 at best; re-measure with the bench (the cull row's note prints the implied value).
pub const CULL_COST_SHARE: f64 = 0.21;

/// Cost model of the planner's estimated savings: the work per camera hit on the hair, in units
/// of one light's (the camera ray, an exact shadow ray through the BVH and the dual-scattering
/// shading). Fitted (with the TRRT+ residual lobe) from `melanin bench --quick
/// --repeats 5` on process CPU time (docs/reference.md, "melanin bench"; the bench prints the
/// constant each skip row implies in its note) and, for the lobes, from a one-thread
/// measurement (`cargo test --release -p melanin-render --test lobe_mask -- --ignored
/// --nocapture`, `lobe_costs_for_the_planner`):
///
/// * [`AMBIENT_DIR_COST`] a, one ambient direction read from the density grids: the ambient
///   row of a one-light scene with k = 16 directions saves s = k a / (1 + k a), so
///   a = s / (k (1 - s)). Measured s = 44-51% CPU on the three swatches in four quick runs
///   (one outlier of 31%): a = 0.050-0.066, median 0.058; the full-size bench 0.031-0.054. A
///   direction counted exactly ([`FibreCount::Rays`]) costs about 1.
/// * [`TT_COST`], [`TRT_COST`] c, the direct lobe's share of a lit hit's light work (its root
///   solving, Fresnel, attenuation and M_p; TRT's includes the residual lobe, now a table
///   lookup), evaluated only where the light crosses no fibre (the probe's lit fraction f), so a
///   one-light scene saves s = c f / (1 + k a) and c = s (1 + k a) / f. TRT: 0.129-0.141 on one
///   thread, per hit (the model's unit), in three runs with the residual lobe
///   tabulated: 0.135. TT: below the benches'
///   resolution (implied -0.08 to 0.25) and -0.11 to 0.02 on one thread (one root of a cubic):
///   0.02.
/// * Global multiple scattering (d_f = 0) and local backscatter (d_b = 0) saved nothing
///   measurable (-3% to 6% CPU, within the noise): their parts of the shading are a few table
///   reads, so their cost is 0 and the planner keeps them even where they are negligible.
///   (With d_f = 0 the light's fibre count is now an any-hit ray instead of a full count, which
///   on the bench's swatches, with a mean count of 0.1, saves nothing the bench resolves.)
///
/// The model leaves out the fixed set-up (strands, BVH, table, grids), so it overstates the
/// saving of small renders a little. Re-measure the lobe costs after any change of the
/// Marschner evaluation.
pub const AMBIENT_DIR_COST: f64 = 0.058;
pub const TT_COST: f64 = 0.02;
pub const TRT_COST: f64 = 0.135;
pub const GLOBAL_COST: f64 = 0.0;
pub const BACKSCATTER_COST: f64 = 0.0;

/// Estimated saving of skipping `term`, as a fraction of the render's wall time (cost model
/// above); `lit_fraction` is the share of (camera hit, light) pairs whose light crosses no fibre.
pub fn estimated_saving(
    term: Term,
    scene: &RenderScene,
    settings: &RenderSettings,
    lit_fraction: f64,
) -> f64 {
    let lights = scene.lights.len() as f64;
    let has_ambient = scene.ambient.iter().any(|&v| v > 0.0);
    let per_dir = if settings.ambient_count == FibreCount::Rays {
        1.0
    } else {
        AMBIENT_DIR_COST
    };
    let ambient = if has_ambient {
        settings.ambient_directions as f64 * per_dir
    } else {
        0.0
    };
    let total = lights + ambient;
    if total <= 0.0 {
        return 0.0;
    }
    let lit = lit_fraction.clamp(0.0, 1.0);
    let part = match term {
        Term::Ambient => ambient,
        Term::Global => lights * GLOBAL_COST,
        Term::Backscatter => lights * BACKSCATTER_COST,
        Term::DirectTT => lights * lit * TT_COST,
        Term::DirectTRT => lights * lit * TRT_COST,
    };
    part / total
}
