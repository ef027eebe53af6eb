//! Scenes built through the planner: the scene file's parts, the culling decision and the
//! assembly ([`build_scene`]), then the term plan and its skips ([`build_planned`]).
use super::cull::{decide_culling, Culling};
use super::decide::plan_terms;
#[cfg(doc)]
use super::frustum_keep;
use super::options::{Cull, PlanOptions};
use super::plan::RenderPlan;
use crate::dual_scattering::TableResolution;
use crate::integrator::{RenderScene, RenderSettings};
use crate::scene::{Overrides, SceneError, SceneFile, SceneInfo};

/// A render scene built from a scene file with optional culling and a given dual-scattering
/// table resolution: `SceneFile::parts`, the culling decision, then `SceneParts::assemble` (the
/// same assembly as `SceneFile::build`).
pub struct BuiltScene {
    pub scene: RenderScene,
    pub settings: RenderSettings,
    pub culling: Option<Culling>,
    /// Strands and segments in the BVH, region names and AOV colours.
    pub info: SceneInfo,
}

/// Builds the scene (see [`BuiltScene`]); `cull` decides whether [`frustum_keep`] runs first.
pub fn build_scene(
    sf: &SceneFile,
    overrides: &Overrides,
    cull: Cull,
    table: TableResolution,
) -> Result<BuiltScene, SceneError> {
    let parts = sf.parts(overrides)?;
    table.validate().map_err(|e| SceneError(e.0))?;
    let culling = if cull != Cull::Off {
        Some(decide_culling(&parts, cull))
    } else {
        None
    };
    let (scene, settings, info) = parts
        .assemble(culling.as_ref().map(|c| c.keep.as_slice()), table)
        .map_err(|e| SceneError(format!("plan: {e}")))?;
    Ok(BuiltScene {
        scene,
        settings,
        culling,
        info,
    })
}

/// Builds the scene through the planner: culling (when `opts.cull`), the term plan, and (when
/// `apply`) the skips the renderer's API allows.
pub fn build_planned(
    sf: &SceneFile,
    overrides: &Overrides,
    opts: &PlanOptions,
    apply: bool,
) -> Result<BuiltPlanned, SceneError> {
    opts.validate()?;
    let mut b = build_scene(sf, overrides, opts.cull, TableResolution::default())?;
    let mut plan = plan_terms(&b.scene, &b.settings, opts);
    plan.culling = b.culling.take();
    plan.estimated_saving += plan.culling.as_ref().map_or(0.0, |c| c.estimated_saving());
    if apply {
        plan.apply(&mut b.scene);
    }
    Ok(BuiltPlanned { built: b, plan })
}

/// A scene built through the planner, and its plan.
pub struct BuiltPlanned {
    pub built: BuiltScene,
    pub plan: RenderPlan,
}
