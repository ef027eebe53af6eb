//! The fit's inputs: the photo decoded by its spec, the candidate light directions of light
//! "auto", and the region pixels turned into oriented, binned observations.
use super::FitError;
use crate::binning::{region_geometry, t_bins, BinSpec, RegionGeometry};
use crate::photo::Photo;
use crate::spec::{Exposure, FitSpec, PhotoEncoding, SpecError};
use crate::surrogate::SurrogateConfig;
use glam::DVec3;

/// Light directions tried for light "auto" (camera space, see
/// [`crate::light_search::fine_grid`]).
pub fn light_candidates() -> Vec<DVec3> {
    crate::light_search::fine_grid()
}

/// The photo of a spec, decoded by its `photo_encoding`: with "chart", the stored codes
/// linearised by the camera response fitted to `exposure.chart` (errors name the key).
pub fn open_photo(spec: &FitSpec) -> Result<Photo, FitError> {
    let decode = spec.photo_encoding.map(|e| e.decode());
    let mut photo =
        Photo::open_as(&spec.photo, decode).map_err(|e| FitError::Input(e.to_string()))?;
    if spec.photo_encoding == Some(PhotoEncoding::Chart) {
        let Exposure::Chart(chart) = &spec.exposure else {
            return Err(FitError::Spec(SpecError(
                "key `photo_encoding`: \"chart\" needs `exposure.chart`".into(),
            )));
        };
        chart.check_inside(photo.width, photo.height)?;
        let fit = crate::chart::fit_chart_response(&photo, chart)?;
        photo.apply_response(fit.response);
    }
    Ok(photo)
}

pub(super) struct Prepared {
    pub geometry: Vec<RegionGeometry>,
    pub bins: Vec<BinSpec>,
    pub pixels: Vec<(usize, usize)>,
}
pub(super) fn prepare(
    spec: &FitSpec,
    photo: &Photo,
    px: &[crate::spec::RegionPixels],
    config: SurrogateConfig,
) -> Result<Prepared, FitError> {
    let geometry: Vec<RegionGeometry> = spec
        .regions
        .iter()
        .zip(px)
        .map(|(reg, p)| region_geometry(photo, reg, p, config.angle_bins))
        .collect();
    let mut bins = Vec::new();
    for (r, g) in geometry.iter().enumerate() {
        let b = t_bins(photo, g, r, spec.knots);
        if b.is_empty() {
            return Err(FitError::Input(format!(
                "regions[{r}] (\"{}\"): too few usable pixels ({}) to fit",
                spec.regions[r].name,
                g.pixels.len()
            )));
        }
        // A region whose pixels average to no light in some channel (an all-black photo, or a
        // float file after a black-level subtraction gone wrong) carries no information about
        // its melanin: refuse it rather than fit noise around zero.
        let (mut sum, mut n) = ([0.0f64; 3], 0.0f64);
        for bin in &b {
            let m = bin.members.len() as f64;
            for (a, v) in sum.iter_mut().zip(bin.mean) {
                *a += v * m;
            }
            n += m;
        }
        let mean = sum.map(|v| v / n.max(1.0));
        if mean.iter().any(|v| !v.is_finite() || *v <= 0.0) {
            return Err(FitError::Input(format!(
                "regions[{r}] (\"{}\"): its pixels average to linear ({:.3e}, {:.3e}, {:.3e}), not above 0 in every channel: the photo shows no light from this hair (an all-black image, or negative values in a float file?)",
                spec.regions[r].name, mean[0], mean[1], mean[2]
            )));
        }
        bins.extend(b);
    }
    let pixels = px.iter().map(|p| (p.pixels.len(), p.clipped)).collect();
    Ok(Prepared {
        geometry,
        bins,
        pixels,
    })
}
