//! The strand renderer's image loop and its `dual` and `single` shading modes (the `path`
//! reference is [`path`]).
//!
//! Every camera sample that meets a fibre is shaded with the frame of the closest point of the
//! fibre's axis, with the view direction wo toward the camera, the strand's tangent u (root -> tip) and the
//! absorption sigma_a of the strand at the hit's t. Shadow rays, fibre counts and the ambient
//! visibility start at the surface point the camera ray entered, with the fibre's own tube
//! excluded (`Bvh::self_exclusion`), as Cycles does: the axis point of a strand in an
//! interpenetrating swatch lies inside another strand for about a quarter of the visible hits.
//!
//! * `dual` (Zinke et al. 2008): for each directional light, the number n of fibres between the
//!   shading point and the light, then `DualScattering::shade_rgb(wi, wo, u, sigma_a, n)`, times
//!   the light's irradiance. For a fibre model that shades per offset (Chiang's), the direct
//!   single scattering is evaluated at the sample's own offset h across the fibre (from the
//!   surface normal at the hit, as the path tracer's first vertex) and the rest of the response
//!   in the far field (`DualScattering::shade_rgb_with_single`); Marschner's model is far-field
//!   throughout. n is counted exactly by a shadow ray through the BVH (default,
//!   `FibreCount::Rays`) or read from a density grid (`FibreCount::Grid`).
//! * `single`: the fibre's lobes only, L = E S cos(theta_i) where the light is unoccluded (at
//!   the hit's h for a per-offset model).
//! * both: the ambient environment (uniform radiance L_env) through `ambient` below.
//! * both: a pixel's camera samples are traced first and their hits grouped by fibre element
//!   (strand, segment), each group represented by its hit nearest the centroid of the group's
//!   entry points and weighted by its size (decoupled shading, as MSAA and REYES).
//!   `RenderSettings::shading` chooses what is shaded once per group: everything but each
//!   sample's fibre counts toward the lights ([`Shading::PerFibreCounts`], the default: the
//!   response is evaluated once per group and distinct counts, so shadow edges inside a pixel
//!   stay exact), the ambient term only ([`Shading::PerFibreAmbient`]), everything
//!   ([`Shading::PerFibre`]: those shadow edges take the representative's side) or nothing
//!   ([`Shading::PerSample`]). The AOVs stay per sample;
//!   `path` always shades per sample. Measurements: docs/reference.md "Shading per fibre element".
//!
//! Why exact shadow rays for n (the default): they cost one BVH traversal per light and give
//! the count the dual-scattering formulas are written for, with no grid resolution to choose
//! and no smoothing across the fibre layers; the density grid (validated against exact counts
//! in `crate::density`) was measured no faster here, because the grid mode still needs an exact
//! any-hit ray to decide lit against shadowed.
//!
//! Ambient term (documented in the README). For a uniform environment of radiance L_env the
//! fibre's single scattering integrated over the incoming directions of one half of azimuths
//! is, by reciprocity, the table's a_b(theta_o) for the viewer's half (back-scattering) and
//! a_f(theta_o) for the other (forward). Each half is weighted by how much environment reaches
//! the fibre from there, estimated over K fixed directions (a Fibonacci set, 16 by default):
//! * n_k, the expected fibres crossed toward direction k, from one density grid per direction
//!   (or, with `ambient_count: rays`, exact counts: slow, a check);
//! * the light arrives unscattered with probability p0_k = exp(-kappa_k n_k), where kappa_k is
//!   calibrated once per render against exact shadow rays at the camera's first hits (hair is
//!   lumpier than a Poisson medium, so exp(-n) alone underestimates visibility), and otherwise
//!   (1 - p0_k) forward-scattered with Zinke's d_f a_f^n, averaged over a Poisson count of mean
//!   n_k given at least one fibre: (exp(-n(1 - a_f)) - exp(-n)) / (1 - exp(-n));
//! * directions are weighted by the lobes' longitudinal spread (a Gaussian in theta_i about
//!   2 alpha - theta_o with variance 4 beta^2 + the direction set's spacing, from the table's
//!   energy-weighted shifts and widths), so the specular cone counts more than grazing
//!   directions.
//!
//! `dual` adds the local multiple backscatter d_b f_back (energy 4 A_b over the sphere) with
//! its own longitudinal weights; `single` keeps only the unscattered light (hard occlusion).
use crate::bvh::{BundleSeeds, Bvh, CountRay, Hit};
use crate::camera::Camera;
use crate::density::{DensityGrids, FibreMoments, GridLayout};
use crate::error::SceneError;
use crate::fiber_model::FiberModel;
use crate::image_io::Image;
use crate::light::DirectionalLight;
use crate::sampling::{asin_fast, exp_neg, fibonacci_sphere, pixel_sample, Rng};
use glam::DVec3;
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

pub use crate::dual_scattering::DualScattering;
pub use crate::marschner::Marschner;

mod ambient;
mod direct;
pub mod path;
mod pixel;
mod prepare;
mod settings;
#[cfg(test)]
mod tests;

use ambient::*;
use direct::*;
use pixel::*;
pub(crate) use pixel::{group_hits, trace_pixel, PixelSamples};
use prepare::*;
pub use prepare::{ambient_at, ambient_grids};
pub use settings::*;

/// Size of the square tiles the image is split into for the thread pool.
const TILE: u32 = 16;

/// Renders the scene. `progress(done, total)` is called as tiles finish (from worker threads).
pub fn render(
    scene: &RenderScene,
    settings: &RenderSettings,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<RenderOutput, SceneError> {
    settings.validate()?;
    let (w, h) = (scene.camera.width, scene.camera.height);
    if w == 0 || h == 0 || w as u64 * h as u64 > crate::camera::MAX_PIXELS {
        return Err(SceneError(format!(
            "camera of {w} x {h} pixels: must be at least 1 x 1 and at most {} pixels",
            crate::camera::MAX_PIXELS
        )));
    }
    let t0 = Instant::now();
    let prep = prepare(scene, settings, &mut |_| {});
    let setup_seconds = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let tiles_x = w.div_ceil(TILE);
    let tiles_y = h.div_ceil(TILE);
    let total = (tiles_x * tiles_y) as u64;
    let done = AtomicU64::new(0);
    let hair_samples = AtomicU64::new(0);
    let shadings = AtomicU64::new(0);
    let tiles: Vec<(u32, u32, Vec<PixelResult>)> = (0..tiles_x * tiles_y)
        .into_par_iter()
        .map(|ti| {
            let (tx, ty) = (ti % tiles_x, ti / tiles_x);
            let mut out = Vec::with_capacity((TILE * TILE) as usize);
            // One scratch per tile: no heap allocation per pixel once it has grown to the
            // pixel's sample count.
            let mut scratch = PixelSamples::default();
            let (mut hs, mut sh) = (0, 0);
            for y in ty * TILE..((ty + 1) * TILE).min(h) {
                for x in tx * TILE..((tx + 1) * TILE).min(w) {
                    let px = render_pixel(scene, settings, &prep, x, y, &mut scratch);
                    hs += px.hits as u64;
                    sh += px.shadings as u64;
                    out.push(px);
                }
            }
            hair_samples.fetch_add(hs, Ordering::Relaxed);
            shadings.fetch_add(sh, Ordering::Relaxed);
            let d = done.fetch_add(1, Ordering::Relaxed) + 1;
            progress(d, total);
            (tx, ty, out)
        })
        .collect();
    let n = w as usize * h as usize;
    let mut out = RenderOutput {
        image: Image::new(w, h),
        coverage: vec![0.0; n],
        t: vec![f64::NAN; n],
        region: vec![None; n],
        stats: RenderStats::default(),
    };
    for (tx, ty, pixels) in tiles {
        let mut it = pixels.into_iter();
        for y in ty * TILE..((ty + 1) * TILE).min(h) {
            for x in tx * TILE..((tx + 1) * TILE).min(w) {
                let p = it.next().expect("tile pixel count");
                let i = (y * w + x) as usize;
                out.image.pixels[i] = p.rgb;
                out.coverage[i] = p.hits as f64 / settings.spp as f64;
                out.t[i] = p.t;
                out.region[i] = p.region;
            }
        }
    }
    out.stats = RenderStats {
        setup_seconds,
        render_seconds: t1.elapsed().as_secs_f64(),
        samples: n as u64 * settings.spp as u64,
        hair_samples: hair_samples.into_inner(),
        shadings: shadings.into_inner(),
    };
    Ok(out)
}
