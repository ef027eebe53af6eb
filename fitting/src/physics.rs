//! The forward model the fitter tabulates: melanin-render's fibre model (Chiang 2016 or
//! Marschner 2003) plus Zinke 2008 dual scattering, adapted to [`PixelPhysics`]. This is the
//! only file of the fitter that calls the physics crate's scattering code.
//!
//! One difference from the renderer's `dual` shading, on purpose: the renderer shades the
//! direct single scattering of each camera sample at the sample's own offset h across the
//! fibre; a pixel model has no samples and needs the average over the offsets the camera sees.
//! In dense hair those are not uniform: fibres in front cover the edges of the fibres behind
//! more often than their middles. Counted at the camera hits of two swatches (the generator's
//! data/swatch.json and the Cycles dev set's; eval/examples/pixel_model_terms.rs prints the
//! histogram), the visible density falls from 1.04-1.06 of the mean near h = 0 to 0.84-0.92 at
//! |h| > 0.8, which (1 - a h^2) / (1 - a / 3) with a = [`VISIBLE_OFFSET_FALLOFF`] follows; for a
//! per-offset model (Chiang's) the direct single scattering is averaged with that density.
//! Uniform offsets left the R lobe of dark hair 6 % and the TRT of light brown 2-3 % below
//! the renderer's on those swatches. Marschner's model is far field throughout and is used as
//! it is.
use crate::spec::SpecError;
use crate::surrogate::PixelPhysics;
use glam::DVec3;
use melanin_physics::dual_scattering::{DualScattering, TableResolution};
use melanin_physics::fiber::Fiber;
use melanin_physics::fiber_config::FiberConfig;
use melanin_physics::fiber_model::FiberModel;
use melanin_physics::marschner::FiberAngles;

/// The falloff a of the density of visible offsets (module doc): 0.2.
pub const VISIBLE_OFFSET_FALLOFF: f64 = 0.2;

/// The fibre model + dual scattering for one fibre parameter set.
#[derive(Clone, Debug)]
pub struct RenderPhysics {
    pub dual: DualScattering,
    /// The model with the visible offsets' density, for the direct single scattering (None
    /// for a far-field model: `dual.model` serves).
    visible: Option<Fiber>,
}

impl RenderPhysics {
    /// The model with the default dual-scattering table. Panics on parameters that fail
    /// validation: pass what [`RenderPhysics::params_from_spec`] returned, or a model's defaults.
    pub fn new(config: impl Into<FiberConfig>) -> RenderPhysics {
        RenderPhysics::with_resolution(config, TableResolution::default())
    }

    /// The model with a given table resolution (tests use a coarser, faster table).
    pub fn with_resolution(config: impl Into<FiberConfig>, res: TableResolution) -> RenderPhysics {
        let model = config.into().build().expect("validated fibre parameters");
        let visible = model
            .as_chiang()
            .map(|c| Fiber::Chiang(c.with_visible_offsets(VISIBLE_OFFSET_FALLOFF)));
        RenderPhysics {
            dual: DualScattering::with_resolution(model, res),
            visible,
        }
    }

    /// The fibre model from the spec's optional `fiber` object (the scene files' JSON: unknown
    /// keys and out-of-range values rejected, errors name the key).
    pub fn params_from_spec(fiber: Option<&serde_json::Value>) -> Result<FiberConfig, SpecError> {
        match fiber {
            None => Ok(FiberConfig::default()),
            Some(v) => {
                FiberConfig::from_json(v).map_err(|e| SpecError(format!("key `fiber`: {e}")))
            }
        }
    }

    /// The model the direct single scattering is averaged with (module doc).
    fn direct_model(&self) -> &Fiber {
        self.visible.as_ref().unwrap_or(&self.dual.model)
    }

    /// The direct single scattering S per channel (1/sr) averaged with the visible offsets'
    /// density, where there is a visible-offset model and a direct share: the direct share
    /// max(0, 1 - n) is 0 from one fibre on, with no single term to shade. None otherwise
    /// (`dual` then shades its own far-field S).
    fn visible_single(
        &self,
        wi: DVec3,
        wo: DVec3,
        tangent: DVec3,
        sigma_a: [f64; 3],
        n_fibres: f64,
    ) -> Option<[f64; 3]> {
        match &self.visible {
            Some(v) if n_fibres.is_nan() || n_fibres < 1.0 => {
                let a = FiberAngles::from_directions(wi, wo, tangent);
                let l = v.lobes_rgb_masked(&a, sigma_a, self.dual.direct_lobes);
                Some([0, 1, 2].map(|c| l[0][c] + l[1][c] + l[2][c]))
            }
            _ => None,
        }
    }
}

impl PixelPhysics for RenderPhysics {
    fn shade(&self, wi: DVec3, wo: DVec3, tangent: DVec3, sigma_a: f64, n_fibres: f64) -> f64 {
        self.shade3(wi, wo, tangent, [sigma_a; 3], n_fibres)[0]
    }
    fn shade3(
        &self,
        wi: DVec3,
        wo: DVec3,
        tangent: DVec3,
        sigma_a: [f64; 3],
        n_fibres: f64,
    ) -> [f64; 3] {
        match self.visible_single(wi, wo, tangent, sigma_a, n_fibres) {
            Some(single) => self
                .dual
                .shade_rgb_with_single(wi, wo, tangent, sigma_a, n_fibres, single),
            None => self.dual.shade_rgb(wi, wo, tangent, sigma_a, n_fibres),
        }
    }
    fn shade3_environment(
        &self,
        wi: DVec3,
        wo: DVec3,
        tangent: DVec3,
        sigma_a: [f64; 3],
        n_fibres: f64,
        back_share: f64,
    ) -> [f64; 3] {
        let single = self.visible_single(wi, wo, tangent, sigma_a, n_fibres);
        self.dual
            .shade_rgb_environment(wi, wo, tangent, sigma_a, n_fibres, single, back_share)
    }
    /// R = S_R cos(theta_i) (the contract's radiance convention L = E S cos(theta_i)).
    fn shade_r(&self, wi: DVec3, wo: DVec3, tangent: DVec3) -> f64 {
        let a = FiberAngles::from_directions(wi, wo, tangent);
        self.direct_model()
            .eval_masked(&a, 0.0, [true, false, false])
            * a.theta_i.cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use melanin_physics::fiber::FiberParams;

    #[test]
    fn response_falls_with_sigma_and_r_lobe_is_the_dark_limit() {
        let ph = RenderPhysics::new(FiberParams::default());
        let wi = DVec3::new(-0.3, 0.45, 0.84).normalize();
        let u = DVec3::new(0.0, -1.0, 0.0);
        let mut prev = f64::INFINITY;
        for s in [0.0, 0.2, 0.5, 1.0, 2.0, 5.0, 20.0, 80.0] {
            let v = ph.shade(wi, DVec3::Z, u, s, 0.0);
            assert!(v.is_finite() && v > 0.0 && v <= prev + 1e-12, "{s}: {v}");
            prev = v;
        }
        // At sigma_a = 80 everything but the R lobe (and its backscatter share) is absorbed.
        let r = ph.shade_r(wi, DVec3::Z, u);
        let dark = ph.shade(wi, DVec3::Z, u, 80.0, 0.0);
        assert!(r > 0.0 && (dark - r).abs() < 0.2 * r, "R {r}, dark {dark}");
        assert!(
            RenderPhysics::params_from_spec(Some(&serde_json::json!({"etaa": 1.5})))
                .unwrap_err()
                .0
                .contains("etaa")
        );
    }
}
