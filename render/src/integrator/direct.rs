//! Direct light in `dual` and `single` modes: the fibres between a hit and each light (exact
//! counts, capped counts, bundles or grids) and the light's response through them.
use super::*;
use crate::fiber_model::ScatterPoint;
use melanin_physics::chiang::offset_from_normal;

/// The lights' radiance summed over a pixel's hits with [`Shading::PerFibreCounts`]: each hit's
/// own fibre counts toward the lights, the response to them evaluated once per group and
/// distinct counts, at the group representative's frame (see [`Shading::light_points`]).
pub(super) fn shade_lights_by_counts(
    scene: &RenderScene,
    settings: &RenderSettings,
    prep: &Prepared,
    px: &mut PixelSamples,
) -> [f64; 3] {
    let nl = scene.lights.len();
    let mut sum = [0.0; 3];
    if nl == 0 {
        return sum;
    }
    px.responses.clear();
    px.cached_counts.clear();
    let per_offset = scene.shading.model.shades_per_offset();
    let bundled = light_counts_bundled(scene, settings, px);
    for i in 0..px.samples.len() {
        let Some((hit, _)) = &px.samples[i] else {
            continue;
        };
        let g = px.member[i];
        px.counts.clear();
        for li in 0..nl {
            px.counts.push(if bundled {
                px.sample_counts[i * nl + li]
            } else {
                light_count(scene, settings, prep, hit, li)
            });
        }
        // A model that shades per offset: the direct single scattering is this sample's own
        // (at its h); the rest of the response is shared by the group as for a far-field model.
        let own = per_offset.then(|| {
            let (hit, wo) = px.samples[i].as_ref().expect("a hit");
            let sigma = scene.absorption.sigma_a(hit.strand, hit.t);
            let sp = scatter_point(hit.tangent, *wo, hit_offset(scene, hit, *wo), sigma);
            let mut l = [0.0; 3];
            for (li, light) in scene.lights.iter().enumerate() {
                let n = px.counts[li];
                let d = (1.0 - n).max(0.0);
                if d == 0.0 || n.is_nan() {
                    continue;
                }
                let wi = light.direction;
                let s = direct_single(scene, settings, wi, &sp);
                let cos_i = (1.0 - wi.dot(hit.tangent).powi(2)).max(0.0).sqrt();
                for c in 0..3 {
                    l[c] += light.irradiance[c] * d * s[c] * cos_i;
                }
            }
            l
        });
        let found = px
            .responses
            .iter()
            .enumerate()
            .find(|(k, r)| r.0 == g && px.cached_counts[k * nl..(k + 1) * nl] == px.counts[..])
            .map(|(_, r)| r.1);
        let l = match found {
            Some(l) => l,
            None => {
                let (rep, wo) = px.samples[px.groups[g as usize].rep]
                    .as_ref()
                    .expect("a group's representative is a hit");
                let sigma = scene.absorption.sigma_a(rep.strand, rep.t);
                let mut l = [0.0; 3];
                for (li, light) in scene.lights.iter().enumerate() {
                    let f = if per_offset {
                        light_rest(scene, settings, li, *wo, rep.tangent, sigma, px.counts[li])
                    } else {
                        light_response(
                            scene,
                            settings,
                            li,
                            *wo,
                            rep.tangent,
                            sigma,
                            px.counts[li],
                            None,
                        )
                    };
                    for c in 0..3 {
                        l[c] += light.irradiance[c] * f[c];
                    }
                }
                px.responses.push((g, l));
                px.cached_counts.extend_from_slice(&px.counts);
                l
            }
        };
        let own = own.unwrap_or([0.0; 3]);
        for c in 0..3 {
            sum[c] += l[c] + own[c];
        }
    }
    sum
}

/// [`light_response`] without its direct single scattering (which a model that shades per
/// offset adds per sample): `dual`, every other dual-scattering term; `single`, nothing.
fn light_rest(
    scene: &RenderScene,
    settings: &RenderSettings,
    li: usize,
    wo: DVec3,
    u: DVec3,
    sigma: [f64; 3],
    n: f64,
) -> [f64; 3] {
    if settings.mode == Mode::Single {
        return [0.0; 3];
    }
    let wi = scene.lights[li].direction;
    scene
        .shading
        .shade_rgb_with_single(wi, wo, u, sigma, n, [0.0; 3])
}

/// Which terms [`shade_hit`] evaluates: the directional lights (fibre counts, Marschner and
/// dual scattering) and the ambient environment.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct Terms {
    pub(super) lights: bool,
    pub(super) ambient: bool,
}

impl Terms {
    pub(super) const ALL: Terms = Terms {
        lights: true,
        ambient: true,
    };
    pub(super) const LIGHTS: Terms = Terms {
        lights: true,
        ambient: false,
    };
    pub(super) const AMBIENT: Terms = Terms {
        lights: false,
        ambient: true,
    };
}

/// Radiance toward wo from a fibre hit, `dual` or `single` mode (the terms asked for);
/// `counts`: the hit's [`light_count`] per light when already known (from
/// [`light_counts_bundled`]), else they are counted here.
pub(super) fn shade_hit(
    scene: &RenderScene,
    settings: &RenderSettings,
    prep: &Prepared,
    hit: &Hit,
    wo: DVec3,
    terms: Terms,
    counts: Option<&[f64]>,
) -> [f64; 3] {
    let sigma = scene.absorption.sigma_a(hit.strand, hit.t);
    let h = hit_offset(scene, hit, wo);
    let mut l = [0.0; 3];
    for li in (0..scene.lights.len()).filter(|_| terms.lights) {
        let n = counts.map_or_else(|| light_count(scene, settings, prep, hit, li), |c| c[li]);
        let f = light_response(scene, settings, li, wo, hit.tangent, sigma, n, h);
        for c in 0..3 {
            l[c] += scene.lights[li].irradiance[c] * f[c];
        }
    }
    if let (Some(grids), true) = (&prep.ambient, terms.ambient) {
        let a = ambient(scene, settings, grids, hit, wo, sigma);
        for c in 0..3 {
            l[c] += scene.ambient[c] * a[c];
        }
    }
    l
}

/// The fibres between a hit and light `li` (the visibility part of its shading): in `dual`
/// mode the n of dual scattering (exact count, capped count or grid mean, see
/// [`RenderSettings::fibre_count`]), in `single` mode 0 (lit) or infinity (shadowed).
pub(super) fn light_count(
    scene: &RenderScene,
    settings: &RenderSettings,
    prep: &Prepared,
    hit: &Hit,
    li: usize,
) -> f64 {
    // Light queries start at the surface point the camera ray entered (not the axis, which in
    // interpenetrating hair often lies inside another strand).
    let x = hit.point;
    let wi = scene.lights[li].direction;
    let ex = scene.bvh.self_exclusion(hit.strand, hit.segment, x, wi);
    if settings.mode == Mode::Single {
        return if scene.bvh.occluded(x, wi, 0.0, f64::INFINITY, Some(ex)) {
            f64::INFINITY
        } else {
            0.0
        };
    }
    match settings.fibre_count {
        FibreCount::Rays => {
            let cap = count_cap(scene, settings, hit, wi);
            count_value(
                scene
                    .bvh
                    .count_crossings_capped(x, wi, 0.0, f64::INFINITY, Some(ex), cap),
                cap,
            )
        }
        FibreCount::Grid => {
            // The grid's mean can be fractional and a little off at the surface; an exact
            // any-hit ray decides lit vs shadowed, so a shadowed point always counts at least
            // one fibre.
            if scene.bvh.occluded(x, wi, 0.0, f64::INFINITY, Some(ex)) {
                prep.lights
                    .as_ref()
                    .map_or(1.0, |g| g.crossings_toward(x, li))
                    .max(1.0)
            } else {
                0.0
            }
        }
    }
}

/// The most fibres [`light_count`] counts toward direction `wi` from `hit` in `dual` mode
/// with [`FibreCount::Rays`] (usize::MAX: no cap; see [`RenderSettings::count_bound`]).
pub(super) fn count_cap(
    scene: &RenderScene,
    settings: &RenderSettings,
    hit: &Hit,
    wi: DVec3,
) -> usize {
    if settings.count_bound > 0.0 || scene.shading.d_f == 0.0 {
        let sigma = scene.absorption.sigma_a(hit.strand, hit.t);
        scene.shading.count_cap(
            wi.dot(hit.tangent).clamp(-1.0, 1.0).asin(),
            sigma,
            settings.count_bound,
        )
    } else {
        usize::MAX
    }
}

/// The n of a capped count `n` (at most `cap`): at the cap the light through the fibres is
/// dropped (n = infinity: T_f = 0): it is at most the bound (or, with d_f = 0, weightless).
pub(super) fn count_value(n: usize, cap: usize) -> f64 {
    if cap != usize::MAX && n >= cap {
        f64::INFINITY
    } else {
        n as f64
    }
}

/// [`light_count`] for every hit of `px.samples` and every light, into `px.sample_counts`
/// (row of lights per sample; misses' rows unused), in `dual` mode with [`FibreCount::Rays`]
/// and in `single` mode (a count capped at 1: shadowed or not): a pixel's shadow rays toward
/// one directional light are parallel and start close together, so they are counted in one
/// traversal ([`Bvh::count_crossings_bundle`], the same counts as one ray at a time). False
/// (nothing computed) otherwise.
pub(super) fn light_counts_bundled(
    scene: &RenderScene,
    settings: &RenderSettings,
    px: &mut PixelSamples,
) -> bool {
    match (settings.mode, settings.fibre_count) {
        (Mode::Single, _) => bundle_counts(
            scene,
            px,
            |_, _| 1,
            |n, _| if n > 0 { f64::INFINITY } else { 0.0 },
        ),
        (Mode::Dual, FibreCount::Rays) => bundle_counts(
            scene,
            px,
            |hit, wi| count_cap(scene, settings, hit, wi),
            count_value,
        ),
        _ => return false,
    }
    true
}

/// Per hit of `px.samples` and light, `value(count, cap)` of its capped fibre count (cap
/// `cap(hit, wi)`) from the hit's entry point toward the light, its own fibre excluded (as
/// [`light_count`] and the path tracer's next-event rays), into `px.sample_counts` (a row of
/// lights per sample; misses' rows unused): one [`Bvh::count_crossings_bundle`] per light.
pub(super) fn bundle_counts(
    scene: &RenderScene,
    px: &mut PixelSamples,
    cap: impl Fn(&Hit, DVec3) -> usize,
    value: impl Fn(usize, usize) -> f64,
) {
    let nl = scene.lights.len();
    px.sample_counts.clear();
    px.sample_counts.resize(px.samples.len() * nl, 0.0);
    for (li, light) in scene.lights.iter().enumerate() {
        let wi = light.direction;
        px.count_rays.clear();
        for (hit, _) in px.samples.iter().flatten() {
            // As light_count: from the surface point the camera ray entered.
            let exclude = Some(
                scene
                    .bvh
                    .self_exclusion(hit.strand, hit.segment, hit.point, wi),
            );
            px.count_rays.push(CountRay {
                origin: hit.point,
                exclude,
                cap: cap(hit, wi),
            });
        }
        px.count_out.clear();
        px.count_out.resize(px.count_rays.len(), 0);
        scene
            .bvh
            .count_crossings_bundle(wi, 0.0, f64::INFINITY, &px.count_rays, &mut px.count_out);
        let mut j = 0;
        for (i, s) in px.samples.iter().enumerate() {
            if s.is_some() {
                px.sample_counts[i * nl + li] = value(px.count_out[j], px.count_rays[j].cap);
                j += 1;
            }
        }
    }
}

/// The response (per unit irradiance) toward wo of a fibre of tangent u and absorption sigma
/// to light `li` through n fibres ([`light_count`]): `dual`, `DualScattering::shade_rgb`;
/// `single`, S cos(theta_i) when lit and 0 when shadowed. `h`: the view ray's offset across
/// the fibre ([`hit_offset`]); where it is given the single scattering of the direct light is
/// shaded there, as the path tracer shades its first vertex, else in the far field.
#[allow(clippy::too_many_arguments)]
pub(super) fn light_response(
    scene: &RenderScene,
    settings: &RenderSettings,
    li: usize,
    wo: DVec3,
    u: DVec3,
    sigma: [f64; 3],
    n: f64,
    h: Option<f64>,
) -> [f64; 3] {
    let wi = scene.lights[li].direction;
    let model = &scene.shading.model;
    if settings.mode == Mode::Single {
        if n > 0.0 {
            return [0.0; 3];
        }
        let s = match h {
            Some(_) => direct_single(scene, settings, wi, &scatter_point(u, wo, h, sigma)),
            None => model.eval_rgb(wi, wo, u, sigma),
        };
        let cos_i = (1.0 - wi.dot(u).powi(2)).max(0.0).sqrt();
        return s.map(|v| v * cos_i);
    }
    match h {
        Some(_) => {
            // The direct fraction max(0, 1 - n) is 0 from one fibre on: no single term to shade.
            let single = if n < 1.0 {
                direct_single(scene, settings, wi, &scatter_point(u, wo, h, sigma))
            } else {
                [0.0; 3]
            };
            scene
                .shading
                .shade_rgb_with_single(wi, wo, u, sigma, n, single)
        }
        None => scene.shading.shade_rgb(wi, wo, u, sigma, n),
    }
}

/// The offset h = sin(gamma_o) of the view ray `wo` across the fibre at `hit` (from the
/// surface normal there, `chiang::offset_from_normal`) for a fibre model that shades per
/// offset; None (far field) for one that does not.
pub(super) fn hit_offset(scene: &RenderScene, hit: &Hit, wo: DVec3) -> Option<f64> {
    scene
        .shading
        .model
        .shades_per_offset()
        .then(|| offset_from_normal(hit.tangent, wo, hit.point - hit.axis_point))
}

/// S per channel (1/sr) of the light from `wi` at the scattering point `sp` (at its offset h):
/// every lobe in `single` mode, the planner's direct lobes in `dual` mode.
fn direct_single(
    scene: &RenderScene,
    settings: &RenderSettings,
    wi: DVec3,
    sp: &ScatterPoint,
) -> [f64; 3] {
    let model = &scene.shading.model;
    let s = if settings.mode == Mode::Single {
        model.eval_at(wi, sp)
    } else {
        model.eval_at_masked(wi, sp, scene.shading.direct_lobes)
    };
    let scale = scene.shading.direct_r_scale;
    if scale == 1.0 || (settings.mode != Mode::Single && !scene.shading.direct_lobes[0]) {
        return s;
    }
    // The R lobe rescaled (the fitter's re-render of a fitted R-lobe scale).
    let r = model.eval_at_masked(wi, sp, [true, false, false]);
    [0, 1, 2].map(|c| s[c] + (scale - 1.0) * r[c])
}

fn scatter_point(u: DVec3, wo: DVec3, h: Option<f64>, sigma: [f64; 3]) -> ScatterPoint {
    ScatterPoint {
        tangent: u,
        wo,
        h,
        sigma_a: sigma,
        weight: [1.0; 3],
    }
}

/// 1 - e^{-m} for m >= 0 given e = [`exp_neg`](-m): 1 - e for m >= 0.5 (relative error at most
/// exp_neg's, about 2.3e-10, times e / (1 - e) <= 1.6, so below 5e-10, falling as m grows), else the
/// series of -expm1(-m) to m^15 (truncation below 0.5^15 / 15! < 3e-17, relative). For the
/// Poisson probability of crossing at least one fibre without a library expm1 per direction.
#[inline(always)]
pub(super) fn one_minus_exp_neg(m: f64, e: f64) -> f64 {
    // c[n] = (-1)^n / (n + 1)!, Horner in m.
    const C: [f64; 15] = {
        let mut c = [0.0; 15];
        let mut f = 1.0;
        let mut i = 0;
        while i < 15 {
            f *= (i + 1) as f64;
            c[i] = if i % 2 == 0 { 1.0 / f } else { -1.0 / f };
            i += 1;
        }
        c
    };
    // Both forms, then a select (the same values as a branch; free of one, so that the loop
    // over the directions vectorizes). The series runs on 0 where it is not used, so that it
    // stays finite for any m.
    let x = if m >= 0.5 { 0.0 } else { m };
    let mut p = C[14];
    for &ci in C[..14].iter().rev() {
        p = ci + x * p;
    }
    if m >= 0.5 {
        1.0 - e
    } else {
        x * p
    }
}
