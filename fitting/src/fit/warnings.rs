//! Warnings on the data and the fitted answer: no clear highlight for exposure "auto", clipped
//! pixels, and per region few pixels, knots outside the observed t-range, dark hair and weak
//! strand orientation; an underdetermined fit.
use super::RegionResult;
use crate::binning::RegionGeometry;
use crate::objective::{ExposureModel, Objective, Physical};
use crate::spec::FitSpec;
use crate::uncertainty::Uncertainty;

/// rho_e above which hair counts as dark (docs/reference.md, "Uncertainty": sigma_a of at least about
/// (1, 2, 4) per radius, little body colour left).
pub const DARK_RHO_E: f64 = 0.25;
/// Fewer usable pixels than this in a region earns a warning.
pub const FEW_PIXELS: usize = 400;

/// The warnings on the fitted regions and their data, in the order they are reported.
pub(super) fn quality_warnings(
    spec: &FitSpec,
    obj: &Objective,
    ph: &Physical,
    exposure_rel_std: f64,
    regions: &[RegionResult],
    geometry: &[RegionGeometry],
    unc: &Uncertainty,
) -> Vec<String> {
    let mut warnings = Vec::new();
    if obj.exposure == ExposureModel::Auto {
        // Share of the predicted light that is the colourless R lobe, at its best bin.
        let share = obj
            .obs
            .iter()
            .enumerate()
            .map(|(i, o)| {
                let dw = obj.weights(ph, i);
                let s = obj.sigma_at(ph, o.region, o.t);
                let tot = obj.response(&o.light, o.r_lobe, &dw, ph, s[1]);
                if tot > 0.0 {
                    ph.specular * dw.1 * o.r_lobe / tot
                } else {
                    0.0
                }
            })
            .fold(0.0f64, f64::max);
        if share < 0.15 || exposure_rel_std > 0.15 {
            warnings.push(format!(
                "no highlight: exposure \"auto\" found no clear colourless R highlight (its share of the light is at most {:.0}%; exposure std {:.0}%): exposure and darkness are confounded, so the melanin is only as good as the exposure, and the photo's white balance is taken as the light's colour; what is missing is a colour chart, a grey or white card (`exposure.reference`), a flash or a known exposure value",
                100.0 * share,
                100.0 * exposure_rel_std
            ));
        }
    }
    let clipped_total: usize = regions.iter().map(|r| r.clipped).sum();
    if clipped_total > 0 {
        let all: usize = regions.iter().map(|r| r.clipped + r.pixels).sum();
        warnings.push(format!(
            "clipped pixels: {clipped_total} of {all} region pixels ({:.1}%) are clipped and left out of the fit",
            100.0 * clipped_total as f64 / all as f64
        ));
    }
    for (r, reg) in regions.iter().enumerate() {
        if reg.pixels < FEW_PIXELS {
            warnings.push(format!(
                "few pixels: region \"{}\" has only {} usable pixels; its means are noisy",
                reg.name, reg.pixels
            ));
        }
        let h = if spec.knots > 1 {
            0.5 / (spec.knots - 1) as f64
        } else {
            0.5
        };
        for (k, &tk) in reg.knots_t.iter().enumerate() {
            if spec.knots > 1 && (tk < reg.t_min - h || tk > reg.t_max + h) {
                warnings.push(format!(
                    "unidentifiable knot: region \"{}\" knot t = {:.2} lies outside the observed t-range [{:.2}, {:.2}]; its value (rho_e {:.3}, rho_p {:.3}) only follows its neighbours",
                    reg.name, tk, reg.t_min, reg.t_max, reg.rho_e[k], reg.rho_p[k]
                ));
            }
        }
        let dark: Vec<usize> = (0..spec.knots)
            .filter(|&k| reg.rho_e[k] > DARK_RHO_E)
            .collect();
        if !dark.is_empty() {
            let k = dark[0];
            warnings.push(format!(
                "dark hair: region \"{}\" has rho_e {:.2} +- {:.2} (at t = {:.2}): little body colour reaches the camera (mostly the neutral R sheen), so rho_e is loosely determined; trust the std, not the digits",
                reg.name, reg.rho_e[k], reg.std_e[k], reg.knots_t[k]
            ));
        }
        let g = &geometry[r];
        if g.low_coherence_fraction > 0.5 {
            warnings.push(format!(
                "weak orientation: region \"{}\": {:.0}% of its pixels show no clear strand direction (coherence < {}); they use the region's dominant direction",
                reg.name,
                100.0 * g.low_coherence_fraction,
                crate::binning::COHERENCE_MIN
            ));
        }
    }
    if unc.n_data <= obj.layout.len {
        warnings.push(format!(
            "underdetermined: {} observations for {} unknowns; the std comes from the priors",
            unc.n_data, obj.layout.len
        ));
    }
    warnings
}
