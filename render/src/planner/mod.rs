//! The render planner: what a render of a scene can skip within a stated error
//! bound, decided from the scene itself before the image loop.
//!
//! Two kinds of decisions:
//!
//! * **Geometry** ([`frustum_keep`]): strands that can neither appear in the image nor cast a
//!   shadow on a visible point are culled before the BVH is built, in `dual` and `single` mode.
//!   A strand segment can shadow a visible point x toward a light l only if x = q - s l for a
//!   point q of the segment and some s >= 0, so each segment is swept away from every light:
//!   the planar region it sweeps, clipped to the hair's bounding box (shadows fall only on
//!   hair), projected and tested against the image rectangle (whole segments, not only their
//!   points: a long segment can cross the image between two points outside it). Exact: a culled
//!   strand changes no pixel beyond rounding (the culled BVH orders its floating-point work
//!   differently; tests allow 1e-9 of the peak). Where it would not be exact the planner keeps every strand
//!   ([`Cull::Safe`]): path tracing (light scatters off every strand); fibre counts from density
//!   grids (the ambient's default, `ambient_count` "grid", and the lights' with `fibre_count`
//!   "grid"): the grids are laid out over the bounds of all the hair built, so culling moves
//!   their voxels and changes every lookup (and an environment counted through them is occluded
//!   by any strand of a thick volume). With exact ambient counts (`ambient_count` "rays") the
//!   ambient directions are the integrator's fixed Fibonacci set and are swept like lights: exact
//!   again, but in a compact volume nearly every strand lies on some direction's sweep, so it
//!   culls little (tested on a wide swatch). [`Cull::IgnoreAmbient`] is the measured, unsafe
//!   alternative (a margin, occlusion beyond it lost). Scalp regions left without strands are
//!   reported ("no pixels").
//! * **Terms** ([`plan_terms`]): a probe of camera rays (one per cell of a coarse grid over the
//!   image) meets the hair; at each hit the dual-scattering model is split into its parts per
//!   light (direct R, TT, TRT; global multiple scattering; local backscatter) and the ambient
//!   environment's largest possible share (unoccluded: a_b + a_f + 4 s_env d_b A_b times its
//!   radiance, s_env = `ENVIRONMENT_BACK_SHARE`) is added. A part is skipped when its share of the hair's mean radiance is at most
//!   the bound in every channel and, at the 95th percentile of probe hits, the part is at most
//!   [`P95_FACTOR`] times the bound of the mean hair radiance (so no sizeable area of the image
//!   changes by much more than the bound); the shares of everything skipped must add up to at
//!   most the bound (one budget for the whole plan). Only parts the renderer can switch off
//!   ([`Term::applicable`]) are ever skipped: the plan is exactly what a render applying it
//!   runs.
//!
//! The bound is relative radiance (default 1%: the skipped parts change the mean hair colour by
//! at most 1% per channel). `melanin bench` measures every skip's real time saving and the
//! Delta E00 it adds against a full render.
//!
//! What a render applying the plan switches off ([`RenderPlan::apply`], [`Term::switch_off`]):
//! ambient (`RenderScene::ambient = 0`, which also skips the ambient density grids), global
//! multiple scattering (`DualScattering::d_f = 0`: its terms are then not evaluated, but the
//! shadow rays still count crossings), local backscatter (`DualScattering::d_b = 0`), the direct
//! TT or TRT lobe (`DualScattering::direct_lobes`: the lobe is left out of the light's direct
//! single scattering and not computed, TRT with the residual lobe p >= 3; the dual-scattering
//! table's averages, the global term's spread lobes, the backscatter and the ambient shading
//! are multiple-scattering physics of fibres that scatter with every lobe and do not change),
//! and culling ([`build_planned`], which builds the scene from the culled strands). Lobes are
//! skipped in `dual` mode only: `single` mode shows Marschner's single scattering unsimplified
//! and `path` mode is the reference ([`Term::applicable`]).
//!
//! `melanin render --plan` / `--explain` and `melanin bench` render `build_planned(.., true)`:
//! the scene the plan describes, never a separate dry computation.
//!
//! The parts: `options` (the bound, the probe, [`Cull`]), `term` (the parts of the shading a
//! plan can skip), `frustum` (the geometric culling test), `cull` (the culling decision for a
//! scene), `cost` (the cost model of the estimated savings), `probe` (the radiance parts at the
//! probe's hits), `decide` (the term skips), `plan` ([`RenderPlan`], in words and JSON), `build`
//! (scenes built through the planner), `split` (an exact split of a render into its direct
//! lobes).
mod build;
mod cost;
mod cull;
mod decide;
mod frustum;
mod options;
mod plan;
mod probe;
mod split;
mod term;
#[cfg(test)]
mod tests;

pub use build::{build_planned, build_scene, BuiltPlanned, BuiltScene};
pub use cost::{
    estimated_saving, AMBIENT_DIR_COST, BACKSCATTER_COST, CULL_COST_SHARE, GLOBAL_COST, TRT_COST,
    TT_COST,
};
pub use cull::Culling;
pub use decide::plan_terms;
pub use frustum::frustum_keep;
pub use options::{Cull, PlanOptions, AMBIENT_MARGIN, DEFAULT_BOUND, DEFAULT_PROBE, P95_FACTOR};
pub use plan::RenderPlan;
pub use probe::{probe_parts, HitParts};
pub use split::{split_light, LightSplit};
pub use term::{Term, TermDecision};
