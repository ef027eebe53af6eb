//! An exact split of a `dual`-mode render into the lights' contribution and its direct R, TT
//! and TRT lobes per pixel ([`LightSplit`]), at the integrator's own samples.
use crate::error::SceneError;
use crate::fiber_model::FiberModel;
use crate::integrator::{FibreCount, Mode, RenderScene, RenderSettings};
use crate::marschner::FiberAngles;

/// An exact split of a `dual`-mode render with exact shadow-ray counts (`FibreCount::Rays`):
/// per pixel, the lights' whole contribution and the direct R, TT and TRT lobes within it, at
/// the integrator's own camera samples and shading groups (`trace_pixel`, `group_hits`), so that
/// `image - lobe` is the render without that lobe's direct single scattering. An independent
/// check of the lobe mask (`DualScattering::direct_lobes`, which the tests compare with it) and
/// of the planner's lobe shares.
pub struct LightSplit {
    /// What the integrator renders without the ambient environment: the lights' contribution,
    /// and the background seen by samples that miss the hair.
    pub light: Vec<[f64; 3]>,
    /// [R, TT, TRT] direct single scattering (light crossing no fibre), per pixel.
    pub lobes: [Vec<[f64; 3]>; 3],
}

/// See [`LightSplit`].
pub fn split_light(
    scene: &RenderScene,
    settings: &RenderSettings,
) -> Result<LightSplit, SceneError> {
    use crate::integrator::{group_hits, trace_pixel, PixelSamples, Shading};
    use rayon::prelude::*;
    if settings.mode != Mode::Dual || settings.fibre_count != FibreCount::Rays {
        return Err("split_light needs mode dual with exact shadow rays (fibre_count rays)".into());
    }
    let cam = &scene.camera;
    let (w, h) = (cam.width, cam.height);
    let ds = &scene.shading;
    let px: Vec<[[f64; 3]; 4]> = (0..w * h)
        .into_par_iter()
        .map_init(PixelSamples::default, |px, i| {
            let (x, y) = (i % w, i / w);
            // The integrator's samples and shading groups (trace_pixel, group_hits), so that
            // the split is exactly what it renders, per sample or per fibre.
            trace_pixel(scene, settings, x, y, px);
            group_hits(Shading::PerFibre, px);
            let mut acc = [[0.0f64; 3]; 4];
            let misses = px.samples.iter().filter(|s| s.is_none()).count() as f64;
            for (a, b) in acc[0].iter_mut().zip(scene.background) {
                *a += misses * b;
            }
            settings.shading.light_points(px, |frame, count, weight| {
                let (hit, wo) = px.samples[frame]
                    .as_ref()
                    .expect("a light point's frame is a hit");
                // The counts (visibility) from the count sample's own entry point.
                let p = &px.samples[count]
                    .as_ref()
                    .expect("a light point's count is a hit")
                    .0;
                let (wo, wt) = (*wo, weight as f64);
                let u = hit.tangent; // as the integrator
                let sigma = scene.absorption.sigma_a(hit.strand, hit.t);
                for light in &scene.lights {
                    let wi = light.direction;
                    let ex = scene.bvh.self_exclusion(p.strand, p.segment, p.point, wi);
                    let n = scene
                        .bvh
                        .count_crossings(p.point, wi, 0.0, f64::INFINITY, Some(ex))
                        as f64;
                    let f = ds.shade_rgb(wi, wo, u, sigma, n);
                    for c in 0..3 {
                        acc[0][c] += wt * light.irradiance[c] * f[c];
                    }
                    if n == 0.0 {
                        let a = FiberAngles::from_directions(wi, wo, u);
                        let lobes = ds.model.lobes_rgb(&a, sigma);
                        let cos_i = a
                            .theta_i
                            .clamp(-std::f64::consts::FRAC_PI_2, std::f64::consts::FRAC_PI_2)
                            .cos();
                        for l in 0..3 {
                            for c in 0..3 {
                                acc[1 + l][c] += wt * light.irradiance[c] * lobes[l][c] * cos_i;
                            }
                        }
                    }
                }
            });
            let inv = 1.0 / settings.spp as f64;
            acc.map(|v| v.map(|x| x * inv))
        })
        .collect();
    Ok(LightSplit {
        light: px.iter().map(|p| p[0]).collect(),
        lobes: [
            px.iter().map(|p| p[1]).collect(),
            px.iter().map(|p| p[2]).collect(),
            px.iter().map(|p| p[3]).collect(),
        ],
    })
}
