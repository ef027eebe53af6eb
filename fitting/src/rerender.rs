//! The strand re-render of a fit: for each region, a swatch of strands carrying the fitted
//! melanin curves rho_e(t), rho_p(t), drawn by the strand renderer (`dual` integrator) with the
//! fit's fibre model under the fitted light direction, ambient and exposure, over the region's
//! bounding box, with the strands along the region's mean direction and their roots on the
//! region's root side.
//!
//! * **Geometry.** The swatch is the render crate's generated swatch (`generate::swatch`, the
//!   geometry of `data/swatch.json`, on which the pixel model's depth and occlusion were
//!   calibrated): the same density along the root line (about 13 projected layers), waves,
//!   tilt and depth, scaled so that a fibre is [`FIBRE_PX`] re-render pixels wide (the fit does
//!   not measure strand widths; the bundled renders have fibres 0.7-1.3 px wide). The strands
//!   run along the region's dominant strand direction (orientation.rs, in camera space), their
//!   roots on a line across it at the box's root-side edge, wide enough to cover the box. Each
//!   carries the fitted curves at the fit's t of its points: the projection on the spec's
//!   root -> tip, taken along the strand through the root point (exact where the strands run
//!   root -> tip, as on a swatch).
//! * **Frame.** World units are photo pixels, in the fitter's camera space: x right, y up (photo
//!   row v is world y = -v), z toward the camera, viewed by an orthographic camera along -z.
//! * **Light.** A directional light of unit irradiance from the fitted direction and a uniform
//!   environment of radiance W / E (the fitted ambient); a pixel is exposure_c x radiance_c,
//!   the fitter's convention, so the re-render is in the photo's linear units (white = 1).
//! * **R lobe.** The fitted scale of the R lobe (`specular`) scales the direct single
//!   scattering's R lobe, as in the pixel model ([`DualScattering::direct_r_scale`]).
//! * **What the pixel model has and the render does not.** The renderer's environment reaches
//!   the swatch from behind too (through its layers), where the pixel model's default assumes
//!   a head behind the hair. Strands carry the fitted mean curves
//!   without per-strand jitter.
//! * **Cost.** [`SPP`] samples per pixel, at most [`MAX_RENDER_PIXELS`] pixels (larger regions
//!   are rendered at a lower resolution, their fibres [`FIBRE_PX`] wide in those pixels). Fixed
//!   seeds: the same fit gives the same image.
use crate::error::RerenderError;
use crate::fit::FitState;
use crate::objective::{curve, knot_ts};
use crate::photo::Photo;
use crate::physics::RenderPhysics;
use glam::DVec2;
use melanin_render::bvh::{Bvh, FiberGeometry};
use melanin_render::camera::CameraSpec;
use melanin_render::dual_scattering::DualScattering;
use melanin_render::generate::SwatchSpec;
use melanin_render::integrator::{self, RenderScene};
use melanin_render::light::LightSpec;
use melanin_render::scene::{HairSpec, Overrides, RenderSpec, SceneFile, SceneSpec};
use melanin_render::strand_melanin::{Curve, RegionMelanin};
use melanin_render::strands::Transform;
use std::path::PathBuf;
use std::time::Instant;

/// Width of a fibre in re-render pixels.
pub const FIBRE_PX: f64 = 1.0;
/// Camera samples per pixel.
pub const SPP: u32 = 4;
/// Seed of the strand geometry and of the renderer's samples.
pub const SEED: u64 = 1;
/// Largest re-render, pixels (181 x 181).
pub const MAX_RENDER_PIXELS: usize = 1 << 15;
/// A re-render pixel is hair when at least this fraction of its samples met a fibre.
pub const HAIR_COVERAGE: f64 = 0.5;

/// The strand re-render of one region.
#[derive(Clone, Debug)]
pub struct RegionRerender {
    /// Index of the region in the fit.
    pub region: usize,
    /// The region's bounding box in the photo, [x0, y0, w, h] px: what the re-render shows.
    pub rect: [usize; 4],
    /// Re-render size in pixels: the box's, or smaller for boxes above [`MAX_RENDER_PIXELS`].
    pub width: usize,
    pub height: usize,
    /// Linear RGB in the photo's units (exposure applied), row-major from the top left.
    pub pixels: Vec<[f64; 3]>,
    /// Whether each pixel is hair of the region: on a photo pixel of the region and at least
    /// [`HAIR_COVERAGE`] of its samples on a fibre.
    pub hair: Vec<bool>,
    /// Mean linear colour of the region's photo pixels, and of the re-render's hair pixels.
    pub photo_mean: [f64; 3],
    pub rerender_mean: [f64; 3],
    /// CIEDE2000 between the two means (NaN when the re-render has no hair pixel).
    pub delta_e00_mean_colour: f64,
    /// Strands of the swatch, and wall seconds of the whole re-render (scene and render).
    pub strands: usize,
    pub seconds: f64,
}

/// The bounding box [x0, y0, w, h] of region r's fitted pixels (None when it has none).
pub fn region_rect(state: &FitState, r: usize) -> Option<[usize; 4]> {
    let w = state.width.max(1);
    let px = &state.geometry.get(r)?.pixels;
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for p in px {
        let (x, y) = (p.index as usize % w, p.index as usize / w);
        x0 = x0.min(x);
        y0 = y0.min(y);
        x1 = x1.max(x);
        y1 = y1.max(y);
    }
    (!px.is_empty()).then(|| [x0, y0, x1 - x0 + 1, y1 - y0 + 1])
}

/// The fibre model of the fit (its spec's `fiber`, else the default model) with its
/// dual-scattering table: what [`rerender_region`] shades with.
pub fn fibre_shading(state: &FitState) -> Result<DualScattering, RerenderError> {
    let config = RenderPhysics::params_from_spec(state.spec.fiber.as_ref())?;
    Ok(DualScattering::new(config.build()?))
}

/// A fitted curve along the re-render's strands: the fit's piecewise-linear curve through
/// `values` at its knots (evenly spaced over t in [0, 1] of the state's own root -> tip,
/// objective.rs; a plan that moved root and tip to the observed range keeps them even there and
/// maps them back only in the result), held constant beyond them, where the strand's own t
/// (arc length, 0 at its root) maps to the fit's t as t_fit = a + b t.
fn strand_curve(values: &[f64], a: f64, b: f64, what: &str) -> Result<Curve, String> {
    if values.is_empty() || values.iter().any(|v| !v.is_finite()) || !(a + b).is_finite() {
        return Err(format!(
            "the fitted {what} curve is not a finite curve: {values:?}"
        ));
    }
    let v: Vec<f64> = values.iter().map(|v| v.clamp(0.0, 1.0)).collect();
    if v.len() == 1 {
        return Ok(Curve::Constant(v[0]));
    }
    let at = |t: f64| curve(&v, a + b * t);
    let mut knots = vec![(0.0, at(0.0)), (1.0, at(1.0))];
    if b.abs() > 1e-12 {
        for tk in knot_ts(v.len()) {
            let t = (tk - a) / b;
            if t > 1e-9 && t < 1.0 - 1e-9 {
                knots.push((t, at(t)));
            }
        }
    }
    knots.sort_by(|p, q| p.0.total_cmp(&q.0));
    knots.dedup_by(|p, q| p.0 - q.0 < 1e-9);
    Ok(Curve::Linear(knots))
}

/// The scene of region r's re-render at `width` x `height` pixels over `rect`, and its swatch's
/// strand count. Errors (a degenerate root -> tip, non-finite fitted values) name the region.
fn region_scene(
    state: &FitState,
    r: usize,
    rect: [usize; 4],
    width: usize,
    height: usize,
) -> Result<SceneFile, RerenderError> {
    let reg = &state.regions[r];
    let spec_reg = &state.spec.regions[r];
    let at = |message: String| RerenderError::Region {
        region: reg.name.clone(),
        message,
    };
    let def = SwatchSpec::default();
    // Photo pixels per re-render pixel, then photo pixels per swatch unit (the swatch is
    // specified in millimetres).
    let px_per_render_px = rect[3] as f64 / height as f64;
    let fibre_mm = 2.0 * def.radius;
    let k = FIBRE_PX * px_per_render_px / fibre_mm;
    let root = DVec2::new(spec_reg.root[0], -spec_reg.root[1]);
    let tip = DVec2::new(spec_reg.tip[0], -spec_reg.tip[1]);
    let length_px = (tip - root).length();
    if !(length_px.is_finite() && length_px >= 1.0) {
        return Err(at(format!(
            "root {:?} and tip {:?} are less than a pixel apart",
            spec_reg.root, spec_reg.tip
        )));
    }
    let alpha = state.geometry[r].dominant_alpha;
    if !alpha.is_finite() {
        return Err(at("the region has no strand direction".into()));
    }
    let along = DVec2::new(alpha.cos(), alpha.sin());
    let across = along.perp();
    let (x0, y0, x1, y1) = (
        rect[0] as f64,
        -(rect[1] as f64),
        (rect[0] + rect[2]) as f64,
        -((rect[1] + rect[3]) as f64),
    );
    // The box's corners relative to the root point, along and across the strands, px.
    let (mut s_lo, mut s_hi, mut c_lo, mut c_hi) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for c in [(x0, y0), (x1, y0), (x0, y1), (x1, y1)] {
        let p = DVec2::new(c.0, c.1) - root;
        s_lo = s_lo.min(p.dot(along));
        s_hi = s_hi.max(p.dot(along));
        c_lo = c_lo.min(p.dot(across));
        c_hi = c_hi.max(p.dot(across));
    }
    // The strands run through the whole box: from its root-side edge (before the root point
    // when the box reaches past it, as the fit's t clamps there) to its far edge.
    let (s0, s1) = (s_lo - 2.0, s_hi + 2.0);
    let span_mm = (s1 - s0) / k;
    // The root line covers the box across the strands, plus what the tilt and the in-plane
    // waves move a strand sideways over its length.
    let margin = 0.5 + 2.0 * def.wave_amplitude[1] + span_mm * def.tilt_deg.to_radians().tan();
    let root_x = [c_lo / k - margin, c_hi / k + margin];
    let density = def.strands as f64 / (def.root_x[1] - def.root_x[0]);
    let strands = (density * (root_x[1] - root_x[0])).ceil().max(1.0) as usize;
    let segment = def.span / (def.points_per_strand - 1) as f64;
    let swatch = SwatchSpec {
        seed: SEED,
        strands,
        points_per_strand: ((span_mm / segment).ceil() as usize + 1).clamp(8, 400),
        root_x,
        root_y: 0.0,
        span: span_mm,
        span_jitter: span_mm * def.span_jitter / def.span,
        ..def
    };
    // The swatch hangs along -y from its root line along +x; the rotation about z takes -y to
    // the strand direction (cos a, sin a) and +x across it, then the root line moves to s0
    // along the strands from the root point.
    let origin = root + along * s0;
    let transform = Transform {
        scale: k,
        rotate_deg: [0.0, 0.0, alpha.to_degrees() + 90.0],
        translate: [origin.x, origin.y, 0.0],
    };
    // The fit's t of the point a distance s along the strands from the root point is
    // s (along . root->tip) / |root->tip|^2 x |root->tip|: on the strand, t_fit = a + b t.
    let rate = along.dot(tip - root) / (length_px * length_px);
    let (ta, tb) = (s0 * rate, (s1 - s0) * rate);
    let centre = [(x0 + x1) / 2.0, (y0 + y1) / 2.0];
    let camera_z = k * 10.0 + 10.0;
    let fiber = RenderPhysics::params_from_spec(state.spec.fiber.as_ref()).map_err(|e| at(e.0))?;
    let d = state.light_dir;
    let spec = SceneSpec {
        hair: HairSpec {
            swatch: Some(swatch),
            transform,
            ..HairSpec::default()
        },
        fiber,
        scalp: None,
        regions: vec![RegionMelanin {
            name: reg.name.clone(),
            eumelanin: strand_curve(&reg.rho_e, ta, tb, "rho_e").map_err(at)?,
            pheomelanin: strand_curve(&reg.rho_p, ta, tb, "rho_p").map_err(at)?,
            jitter: 0.0,
        }],
        jitter_seed: SEED as i64,
        camera: CameraSpec {
            projection: "orthographic".into(),
            position: [centre[0], centre[1], camera_z],
            look_at: [centre[0], centre[1], 0.0],
            up: [0.0, 1.0, 0.0],
            ortho_scale: Some(rect[3] as f64),
            fov_deg: None,
        },
        lights: vec![LightSpec {
            direction: [d.x, d.y, d.z],
            irradiance: [1.0; 3],
        }],
        // The renderer's ambient is uniform: the environment's colour carries over, its front
        // and up terms do not.
        ambient: state.physical.env.tint.map(|t| state.physical.ambient * t),
        background: [0.0; 3],
        render: RenderSpec {
            width: width as i64,
            height: height as i64,
            spp: SPP as i64,
            mode: "dual".into(),
            seed: SEED as i64,
            max_bounces: None,
            rr_start: None,
            fibre_count: None,
            ambient_directions: None,
            ambient_count: None,
            grid_voxels: None,
            shading: None,
        },
    };
    Ok(SceneFile {
        spec,
        path: PathBuf::from(format!("the re-render of region \"{}\"", reg.name)),
        base_dir: PathBuf::new(),
    })
}

/// Renders region r of the fit as strands (module doc) and compares its mean colour with the
/// photo's. `shading` is the fit's fibre model with its dual-scattering table
/// ([`fibre_shading`], or the fitter's own `RenderPhysics::dual`, built from the same spec).
pub fn rerender_region(
    state: &FitState,
    photo: &Photo,
    r: usize,
    shading: &DualScattering,
) -> Result<RegionRerender, RerenderError> {
    let t0 = Instant::now();
    let name = state.regions.get(r).map_or("?", |g| g.name.as_str());
    let rect = region_rect(state, r).ok_or_else(|| RerenderError::Region {
        region: name.to_string(),
        message: "the region has no pixels".into(),
    })?;
    let area = rect[2] * rect[3];
    let s = if area > MAX_RENDER_PIXELS {
        (MAX_RENDER_PIXELS as f64 / area as f64).sqrt()
    } else {
        1.0
    };
    let width = ((rect[2] as f64 * s).floor() as usize).max(1);
    let height = ((rect[3] as f64 * s).floor() as usize).max(1);
    let sf = region_scene(state, r, rect, width, height)?;
    let parts = sf.parts(&Overrides::default())?;
    let mut geom = FiberGeometry::new();
    for s in &parts.model.strands {
        geom.push_strand(&s.points, &s.t_at_points(), s.radius);
    }
    let strands = parts.model.strands.len();
    let scene = RenderScene {
        bvh: Bvh::build(geom),
        camera: parts.camera,
        lights: parts.lights,
        ambient: parts.ambient,
        background: parts.background,
        shading: DualScattering {
            direct_r_scale: state.physical.specular,
            ..shading.clone()
        },
        absorption: Box::new(parts.melanin),
    };
    let out = integrator::render(&scene, &parts.settings, &|_, _| {})?;
    let x = state.physical.exposure;
    let pixels: Vec<[f64; 3]> = out
        .image
        .pixels
        .iter()
        .map(|p| [p[0] * x[0], p[1] * x[1], p[2] * x[2]])
        .collect();

    // Which re-render pixels lie on the region's photo pixels: the camera maps re-render pixel
    // (i, j) to photo point centre + ((i + 0.5 - width / 2), (j + 0.5 - height / 2)) x scale.
    let pw = state.width;
    let mut in_region = vec![false; area];
    for p in &state.geometry[r].pixels {
        let (px, py) = (
            p.index as usize % pw - rect[0],
            p.index as usize / pw - rect[1],
        );
        in_region[py * rect[2] + px] = true;
    }
    let scale = rect[3] as f64 / height as f64;
    let cx = rect[0] as f64 + rect[2] as f64 / 2.0;
    let hair: Vec<bool> = (0..width * height)
        .map(|i| {
            let (ix, iy) = (i % width, i / width);
            let fx = cx + (ix as f64 + 0.5 - width as f64 / 2.0) * scale;
            let fy = rect[1] as f64 + (iy as f64 + 0.5) * scale;
            let (gx, gy) = (fx.floor() - rect[0] as f64, fy.floor() - rect[1] as f64);
            let inside = gx >= 0.0
                && gy >= 0.0
                && (gx as usize) < rect[2]
                && (gy as usize) < rect[3]
                && in_region[gy as usize * rect[2] + gx as usize];
            inside && out.coverage[i] >= HAIR_COVERAGE
        })
        .collect();
    let rerender_mean = mean(
        pixels
            .iter()
            .zip(&hair)
            .filter(|(_, &h)| h)
            .map(|(p, _)| *p),
    );
    let photo_mean = mean(state.geometry[r].pixels.iter().filter_map(|p| {
        let v = photo.at(p.index as usize % pw, p.index as usize / pw);
        v.iter().all(|c| c.is_finite()).then_some(v)
    }));
    let delta_e00_mean_colour = match (photo_mean, rerender_mean) {
        (Some(a), Some(b)) => crate::compare::delta_e00(a, b),
        _ => f64::NAN,
    };
    Ok(RegionRerender {
        region: r,
        rect,
        width,
        height,
        pixels,
        hair,
        photo_mean: photo_mean.unwrap_or([f64::NAN; 3]),
        rerender_mean: rerender_mean.unwrap_or([f64::NAN; 3]),
        delta_e00_mean_colour,
        strands,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// Every region's re-render, in the fit's order.
pub fn rerender_regions(
    state: &FitState,
    photo: &Photo,
    shading: &DualScattering,
) -> Result<Vec<RegionRerender>, RerenderError> {
    use rayon::prelude::*;
    // The regions are independent and each render's setup (geometry, BVH, density grids) is
    // serial: rendering them in parallel keeps both cores busy. Same seeds, same images.
    (0..state.regions.len())
        .into_par_iter()
        .map(|r| rerender_region(state, photo, r, shading))
        .collect()
}

/// Mean of the colours (None for none).
fn mean(it: impl Iterator<Item = [f64; 3]>) -> Option<[f64; 3]> {
    let (mut s, mut n) = ([0.0; 3], 0usize);
    for v in it {
        for c in 0..3 {
            s[c] += v[c];
        }
        n += 1;
    }
    (n > 0).then(|| s.map(|v| v / n as f64))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn eval(c: &Curve, t: f64) -> f64 {
        match c {
            Curve::Constant(v) => *v,
            Curve::Linear(k) => {
                let i = k.iter().rposition(|p| p.0 <= t).unwrap_or(0);
                if i + 1 >= k.len() {
                    return k[k.len() - 1].1;
                }
                let (a, b) = (k[i], k[i + 1]);
                a.1 + (b.1 - a.1) * (t - a.0) / (b.0 - a.0)
            }
            Curve::MonotoneCubic(_) => unreachable!("strand curves are linear"),
        }
    }

    #[test]
    fn strand_curve_is_the_fitted_curve_in_the_strands_own_t() {
        let values = [0.3, 0.1, 0.2];
        // The strands start before the root (t_fit = -0.25 at their root) and end past the tip
        // (t_fit = 1.25): the fit's curve, held at its end values beyond [0, 1].
        let (a, b) = (-0.25, 1.5);
        let c = strand_curve(&values, a, b, "rho_e").unwrap();
        for i in 0..=40 {
            let t = i as f64 / 40.0;
            let want = curve(&values, a + b * t);
            assert!(
                (eval(&c, t) - want).abs() < 1e-12,
                "t {t}: {} vs {want}",
                eval(&c, t)
            );
        }
        // With strands from root to tip the knots are the fit's own.
        match strand_curve(&values, 0.0, 1.0, "rho_e").unwrap() {
            Curve::Linear(k) => {
                let want = [(0.0, 0.3), (0.5, 0.1), (1.0, 0.2)];
                assert_eq!(k.len(), 3, "{k:?}");
                for (p, q) in k.iter().zip(want) {
                    assert!(
                        (p.0 - q.0).abs() < 1e-12 && (p.1 - q.1).abs() < 1e-9,
                        "{k:?}"
                    );
                }
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(
            strand_curve(&[0.4], a, b, "rho_e").unwrap(),
            Curve::Constant(0.4)
        );
        // Strands across root -> tip (b = 0) carry one value, the curve's at t = a.
        match strand_curve(&values, 0.5, 0.0, "rho_e").unwrap() {
            Curve::Linear(k) => assert!(k.iter().all(|p| (p.1 - 0.1).abs() < 1e-12), "{k:?}"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn strand_curve_refuses_non_finite_values() {
        let e = strand_curve(&[0.1, f64::NAN], 0.0, 1.0, "rho_p").unwrap_err();
        assert!(e.contains("rho_p"), "{e}");
        assert!(strand_curve(&[], 0.0, 1.0, "rho_e").is_err());
        assert!(strand_curve(&[0.1, 0.2], f64::INFINITY, 1.0, "rho_e").is_err());
        // Values outside [0, 1] (the solver's map keeps them inside) are clamped, not refused.
        assert_eq!(
            strand_curve(&[1.5], 0.0, 1.0, "rho_e").unwrap(),
            Curve::Constant(1.0)
        );
    }
}
