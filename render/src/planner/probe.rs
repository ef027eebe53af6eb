//! The probe: camera rays on a coarse grid over the image, and at each hit on the hair the
//! dual-scattering radiance split into its parts per light, with the ambient's upper bound
//! ([`HitParts`]).
use crate::dual_scattering::ENVIRONMENT_BACK_SHARE;
use crate::fiber_model::FiberModel;
use crate::integrator::RenderScene;
use crate::marschner::FiberAngles;

/// Per-hit parts of the radiance (per channel), from [`probe_parts`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct HitParts {
    /// Everything from the lights (all dual-scattering parts), per channel.
    pub light: [f64; 3],
    pub direct_tt: [f64; 3],
    pub direct_trt: [f64; 3],
    pub global: [f64; 3],
    pub backscatter: [f64; 3],
    /// Upper bound of the ambient environment's radiance (unoccluded).
    pub ambient_max: [f64; 3],
    /// Lights that reach the hit crossing no fibre (where the direct lobes are evaluated).
    pub lit: f64,
}

/// The radiance parts at the camera hits of a probe grid of `probe` x `probe` rays (pixel-cell
/// centres), with exact shadow-ray fibre counts.
pub fn probe_parts(scene: &RenderScene, probe: usize) -> Vec<HitParts> {
    use rayon::prelude::*;
    let cam = &scene.camera;
    let ds = &scene.shading;
    let n = probe.max(1);
    (0..n * n)
        .into_par_iter()
        .filter_map(|k| {
            let (i, j) = (k % n, k / n);
            let px = (i as f64 + 0.5) * cam.width as f64 / n as f64;
            let py = (j as f64 + 0.5) * cam.height as f64 / n as f64;
            let (o, d) = cam.ray(px, py);
            let hit = scene.bvh.intersect(o, d, 0.0, f64::INFINITY, None)?;
            let wo = -d;
            let (x, u) = (hit.point, hit.tangent); // light queries start at the surface point, as in the integrator
            let sigma = scene.absorption.sigma_a(hit.strand, hit.t);
            let mut hp = HitParts::default();
            for light in &scene.lights {
                let wi = light.direction;
                let ex = scene.bvh.self_exclusion(hit.strand, hit.segment, x, wi);
                let nf = scene
                    .bvh
                    .count_crossings(x, wi, 0.0, f64::INFINITY, Some(ex))
                    as f64;
                hp.lit += (nf < 1.0) as u8 as f64;
                let a = FiberAngles::from_directions(wi, wo, u);
                let lobes = ds.model.lobes_rgb(&a, sigma);
                let cos_i = a.theta_i.cos().max(0.0);
                for c in 0..3 {
                    let t = ds.terms(&a, sigma[c], nf);
                    let e = light.irradiance[c];
                    hp.light[c] += e * t.total();
                    hp.direct_tt[c] += e * t.direct_fraction * lobes[1][c] * cos_i;
                    hp.direct_trt[c] += e * t.direct_fraction * lobes[2][c] * cos_i;
                    hp.global[c] += e * (t.scattered_forward + t.scattered_back);
                    hp.backscatter[c] += e * (t.direct_back + t.scattered_back + t.surface_pair);
                }
            }
            let theta_o = wo.dot(u).clamp(-1.0, 1.0).asin();
            for (c, &s) in sigma.iter().enumerate() {
                let av = ds.table.averages(theta_o, s);
                let bs = av.backscatter(ds.d_b);
                // The ambient term unoccluded, with the hair beyond returning all it can.
                let back = 4.0 * ds.d_b * ENVIRONMENT_BACK_SHARE * bs.a_b;
                hp.ambient_max[c] = scene.ambient[c] * (av.a_b + av.a_f + back);
            }
            Some(hp)
        })
        .collect()
}
