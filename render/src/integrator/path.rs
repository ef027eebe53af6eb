//! The `path` mode: brute-force Monte Carlo path tracing among the fibres, the reference that
//! dual scattering is measured against.
//!
//! Every fibre hit is a scattering event with the same single-scattering function S as the
//! other modes (so any difference to `dual` is the multiple-scattering approximation, not the
//! fibre model); models that shade per offset (Chiang) get the hit's h from its surface normal
//! (`chiang::offset_from_normal`), the far-field models ignore it. At each hit:
//! * next-event estimation to every directional light: a shadow ray, and if it meets no fibre
//!   E S(wi, wo) cos(theta_i);
//! * a new direction from the model's own sampler (`FiberModel::sample`, with its exact
//!   `pdf`), the path weight multiplied by S cos(theta_i) / pdf;
//! * Russian roulette after a few bounces; rays that leave the hair see the ambient radiance.
//!
//! Shadow and scattered rays leave from the surface point where the path entered the fibre and
//! see a fibre only where they enter a strand's tube from outside (`Bvh::intersect_tube`): in
//! interpenetrating hair most deep vertices lie inside a neighbouring fibre, and both kinds of
//! ray must treat it alike (Cycles does the same).
use super::settings::{RenderScene, RenderSettings};
use crate::bvh::Hit;
use crate::fiber_model::{FiberModel, ScatterPoint};
use crate::sampling::Rng;
use glam::DVec3;
use melanin_physics::chiang::offset_from_normal;

/// Radiance toward `wo` leaving the fibre at `hit`, by path tracing (one path).
pub fn radiance(
    scene: &RenderScene,
    settings: &RenderSettings,
    hit: &Hit,
    wo: DVec3,
    rng: &mut Rng,
) -> [f64; 3] {
    radiance_from(scene, settings, hit, wo, rng, None)
}

/// [`radiance`] given, when `first_occluded` is Some, the next-event visibility of its first
/// vertex (`hit`): per light, nonzero when the light is occluded from `hit.point` with
/// `hit`'s fibre excluded (what the path computes there itself otherwise; the integrator
/// traces a pixel's such rays in one bundle, `Bvh::count_crossings_bundle`). The same path
/// and the same radiance either way.
pub fn radiance_from(
    scene: &RenderScene,
    settings: &RenderSettings,
    hit: &Hit,
    wo: DVec3,
    rng: &mut Rng,
    first_occluded: Option<&[f64]>,
) -> [f64; 3] {
    let model = &scene.shading.model;
    let mut l = [0.0; 3];
    let mut thr = [1.0f64; 3];
    let mut hit = *hit;
    let mut wo = wo;
    for bounce in 0..settings.max_bounces {
        // Rays leave from the surface point where the path entered this fibre (the far-field
        // S already holds the fibre's own light paths; its tube is excluded below).
        let x = hit.point;
        let u = hit.tangent;
        let sigma = scene.absorption.sigma_a(hit.strand, hit.t);
        // Where the path met the fibre, for models that shade per offset (Chiang); the far-field
        // models ignore it.
        let h = offset_from_normal(u, wo, hit.point - hit.axis_point);
        let sp = ScatterPoint {
            tangent: u,
            wo,
            h: Some(h),
            sigma_a: sigma,
            weight: thr,
        };
        // Next-event estimation to the directional lights.
        for (li, light) in scene.lights.iter().enumerate() {
            let wi = light.direction;
            let occluded = match first_occluded {
                Some(o) if bounce == 0 => o[li] > 0.0,
                _ => scene
                    .bvh
                    .intersect_tube(
                        x,
                        wi,
                        0.0,
                        f64::INFINITY,
                        Some(scene.bvh.self_exclusion(hit.strand, hit.segment, x, wi)),
                    )
                    .is_some(),
            };
            if occluded {
                continue;
            }
            let s = model.eval_at(wi, &sp);
            let cos_i = (1.0 - wi.dot(u).powi(2)).max(0.0).sqrt();
            for c in 0..3 {
                l[c] += thr[c] * light.irradiance[c] * s[c] * cos_i;
            }
        }
        // Continue the path.
        let Some(wi) = model.sample(&sp, rng) else {
            break;
        };
        let pdf = model.pdf(&sp, wi);
        if !(pdf > 0.0 && pdf.is_finite()) {
            break;
        }
        let s = model.eval_at(wi, &sp);
        let cos_i = (1.0 - wi.dot(u).powi(2)).max(0.0).sqrt();
        for c in 0..3 {
            thr[c] *= s[c] * cos_i / pdf;
        }
        let m = thr[0].max(thr[1]).max(thr[2]);
        if !(m > 0.0 && m.is_finite()) {
            break;
        }
        if bounce + 1 >= settings.rr_start {
            let q = m.min(1.0);
            if rng.uniform() >= q {
                break;
            }
            thr = thr.map(|v| v / q);
        }
        let ex = scene.bvh.self_exclusion(hit.strand, hit.segment, x, wi);
        match scene
            .bvh
            .intersect_tube(x, wi, 0.0, f64::INFINITY, Some(ex))
        {
            None => {
                for c in 0..3 {
                    l[c] += thr[c] * scene.ambient[c];
                }
                break;
            }
            Some(h) => {
                hit = h;
                wo = -wi;
            }
        }
    }
    l
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fiber::FiberParams;
    use crate::marschner::Marschner;

    /// The path tracer's first bounce is `single` mode exactly: with one bounce and no ambient
    /// a path is the next-event estimate at the camera hit, E S(wi, wo) cos(theta_i) where the
    /// light is unoccluded, which is what `single` computes (same camera samples for the same
    /// seed, same shadow-ray origin and self-exclusion, same S). Any difference in how the two
    /// modes treat the light, the hit point or the fibre's own tube shows here, and it would be
    /// part of every dual-vs-path comparison (docs/reference.md, "Dual against path").
    /// A few layers of wavy, tilted fibres along y under a grazing light from the side, so that
    /// many camera hits are shadowed and tangents vary; no ambient.
    fn side_lit_scene() -> crate::integrator::RenderScene {
        use crate::bvh::{Bvh, FiberGeometry};
        use crate::camera::{Camera, Projection};
        use crate::dual_scattering::{DualScattering, TableResolution};
        use crate::integrator::{RenderScene, UniformAbsorption};
        use crate::light::DirectionalLight;
        let mut rng = Rng::new(9, 0);
        let mut g = FiberGeometry::new();
        for _ in 0..120 {
            let (x, z) = (-1.5 + 3.0 * rng.uniform(), -0.3 * rng.uniform());
            let (tilt, phase) = (0.2 * (rng.uniform() - 0.5), 6.0 * rng.uniform());
            let pts: Vec<DVec3> = (0..9)
                .map(|i| {
                    let y = -2.0 + 0.5 * i as f64;
                    DVec3::new(
                        x + tilt * y + 0.05 * (y * 2.0 + phase).sin(),
                        y,
                        z + 0.05 * (y * 1.3 + phase).cos(),
                    )
                })
                .collect();
            let t: Vec<f64> = (0..9).map(|i| i as f64 / 8.0).collect();
            g.push_strand(&pts, &t, 0.04);
        }
        let res = TableResolution {
            n_theta: 9,
            n_sigma: 6,
            n_theta_d: 6,
            n_phi: 12,
            n_window: 4,
            n_theta_r: 24,
            ..Default::default()
        };
        RenderScene {
            bvh: Bvh::build(g),
            camera: Camera::look_at(
                DVec3::new(0.0, 0.0, 20.0),
                DVec3::ZERO,
                DVec3::Y,
                Projection::Orthographic { height: 3.0 },
                20,
                20,
            )
            .unwrap(),
            lights: vec![DirectionalLight {
                direction: DVec3::new(0.8, 0.5, 0.4).normalize(),
                irradiance: [8.0, 6.0, 4.0],
            }],
            ambient: [0.0; 3],
            background: [0.03; 3],
            shading: DualScattering::with_resolution(Marschner::new(FiberParams::default()), res),
            absorption: Box::new(UniformAbsorption(crate::absorption::sigma_a_rho(
                0.15, 0.12,
            ))),
        }
    }

    /// The path tracer's first bounce is `single` mode exactly: with one bounce and no ambient
    /// a path is the next-event estimate at the camera hit, E S(wi, wo) cos(theta_i) where the
    /// light is unoccluded, which is what `single` computes (same camera samples for the same
    /// seed, same shadow-ray origin and self-exclusion, same S). Any difference in how the two
    /// modes treat the light, the hit point or the fibre's own tube shows here, and it would be
    /// part of every dual-vs-path comparison (docs/reference.md, "Dual against path").
    #[test]
    fn one_bounce_without_ambient_is_single_mode() {
        use crate::integrator::{render, Mode, RenderSettings};
        let scene = side_lit_scene();
        // Per-sample shading: the single-mode image shades every camera hit with its own frame,
        // as the path tracer's first bounce does (the grouped shadings share a response).
        let base = RenderSettings {
            spp: 3,
            seed: 4,
            shading: crate::integrator::Shading::PerSample,
            ..RenderSettings::default()
        };
        let single = render(
            &scene,
            &RenderSettings {
                mode: Mode::Single,
                ..base.clone()
            },
            &|_, _| {},
        )
        .unwrap();
        let path = render(
            &scene,
            &RenderSettings {
                mode: Mode::Path,
                max_bounces: 1,
                ..base.clone()
            },
            &|_, _| {},
        )
        .unwrap();
        for (a, b) in single.image.pixels.iter().zip(&path.image.pixels) {
            for c in 0..3 {
                assert!(
                    (a[c] - b[c]).abs() <= 1e-12 * a[c].abs().max(1e-3),
                    "single {a:?} vs one-bounce path {b:?}"
                );
            }
        }
        // The comparison covered lit and shadowed hits (pixel centres: a third to two thirds of
        // the hits see the light), else it would prove little.
        let (mut hits, mut occluded) = (0, 0);
        for py in 0..20 {
            for px in 0..20 {
                let (o, d) = scene.camera.ray(px as f64 + 0.5, py as f64 + 0.5);
                if let Some(h) = scene.bvh.intersect(o, d, 0.0, f64::INFINITY, None) {
                    let l = scene.lights[0].direction;
                    let ex = scene.bvh.self_exclusion(h.strand, h.segment, h.point, l);
                    hits += 1;
                    occluded +=
                        scene.bvh.occluded(h.point, l, 0.0, f64::INFINITY, Some(ex)) as usize;
                }
            }
        }
        assert!(
            hits > 300 && 3 * occluded > hits && 3 * occluded < 2 * hits,
            "{occluded} of {hits} hits occluded"
        );
    }

    /// [`radiance_from`] given the first vertex's visibility from a bundle of a pixel's
    /// next-event rays ([`crate::bvh::Bvh::count_crossings_bundle`] capped at 1) returns
    /// exactly what [`radiance`] returns tracing that ray itself: the same paths, bit for bit.
    #[test]
    fn bundled_first_shadow_rays_give_the_same_paths() {
        use crate::bvh::CountRay;
        use crate::integrator::RenderSettings;
        let scene = side_lit_scene();
        let settings = RenderSettings {
            max_bounces: 8,
            rr_start: 2,
            ..RenderSettings::default()
        };
        let l = scene.lights[0].direction;
        let (mut paths, mut shadowed) = (0, 0);
        let mut rng = Rng::new(3, 0);
        for py in 0..20 {
            for px in 0..20 {
                let hits: Vec<_> = (0..4)
                    .filter_map(|_| {
                        let (o, d) = scene
                            .camera
                            .ray(px as f64 + rng.uniform(), py as f64 + rng.uniform());
                        scene
                            .bvh
                            .intersect(o, d, 0.0, f64::INFINITY, None)
                            .map(|h| (h, -d))
                    })
                    .collect();
                let rays: Vec<_> = hits
                    .iter()
                    .map(|(h, _)| CountRay {
                        origin: h.point,
                        exclude: Some(scene.bvh.self_exclusion(h.strand, h.segment, h.point, l)),
                        cap: 1,
                    })
                    .collect();
                let mut occ = vec![0usize; rays.len()];
                scene
                    .bvh
                    .count_crossings_bundle(l, 0.0, f64::INFINITY, &rays, &mut occ);
                for (k, (h, wo)) in hits.iter().enumerate() {
                    let seed = (py * 20 + px) as u64 * 4 + k as u64;
                    let a = radiance(&scene, &settings, h, *wo, &mut Rng::new(seed, 1));
                    let b = radiance_from(
                        &scene,
                        &settings,
                        h,
                        *wo,
                        &mut Rng::new(seed, 1),
                        Some(&[occ[k] as f64]),
                    );
                    assert_eq!(
                        a.map(f64::to_bits),
                        b.map(f64::to_bits),
                        "pixel ({px}, {py}) hit {k}"
                    );
                    paths += 1;
                    shadowed += occ[k];
                }
            }
        }
        assert!(
            paths > 1000 && 4 * shadowed > paths && 4 * shadowed < 3 * paths,
            "{shadowed} of {paths} first vertices shadowed"
        );
    }
}
