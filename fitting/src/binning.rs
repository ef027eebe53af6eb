//! Binning of a region's pixels by geometry (strand angle bins) and by t (root -> tip bins).
//!
//! A pixel's t is its projection on the segment root -> tip, clamped to [0, 1]. Its
//! geometry is the strand angle of the orientation field, signed so the tangent points from
//! root toward tip, in camera space (x right, y up), binned over the full circle. Pixels whose
//! coherence is too low to trust their own angle take the region's dominant angle.
use crate::objective::{observation_weight, Observation};
use crate::orientation::{dominant_angle, structure_tensor, DEFAULT_WINDOW_SIGMA};
use crate::photo::Photo;
use crate::spec::{Region, RegionPixels};
use crate::surrogate::{angle_bin, Table1D, Tables};

/// Below this coherence a pixel's own orientation is noise: it takes the region's.
pub const COHERENCE_MIN: f64 = 0.15;
/// A t-bin needs this many pixels to be an observation (a 10 x 10 crop; smaller means are
/// dominated by strand texture).
pub const MIN_BIN_PIXELS: usize = 100;
/// At most this many t-bins per region.
pub const MAX_T_BINS: usize = 32;

/// One pixel's geometry.
#[derive(Clone, Copy, Debug)]
pub struct PixelGeom {
    /// y * width + x.
    pub index: u32,
    pub t: f32,
    /// Angle bin (see surrogate::angle_bin).
    pub bin: u16,
}

/// A region's pixels with their geometry.
#[derive(Clone, Debug)]
pub struct RegionGeometry {
    pub pixels: Vec<PixelGeom>,
    /// Dominant strand angle in camera space (radians, root -> tip).
    pub dominant_alpha: f64,
    /// Mean coherence of the orientation field over the region.
    pub mean_coherence: f64,
    /// Fraction of pixels that fell back to the dominant angle.
    pub low_coherence_fraction: f64,
    /// Observed t-range.
    pub t_min: f64,
    pub t_max: f64,
}

/// t of image point (x, y) (pixel centre coordinates) on root -> tip, clamped to [0, 1].
pub fn t_of(root: [f64; 2], tip: [f64; 2], x: f64, y: f64) -> f64 {
    let (dx, dy) = (tip[0] - root[0], tip[1] - root[1]);
    (((x - root[0]) * dx + (y - root[1]) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0)
}

/// Geometry of a region's pixels; `angle_bins` as in the surrogate config.
pub fn region_geometry(
    photo: &Photo,
    region: &Region,
    px: &RegionPixels,
    angle_bins: usize,
) -> RegionGeometry {
    let w = photo.width;
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for &i in &px.pixels {
        let (x, y) = (i as usize % w, i as usize / w);
        x0 = x0.min(x);
        y0 = y0.min(y);
        x1 = x1.max(x);
        y1 = y1.max(y);
    }
    let field = structure_tensor(
        photo,
        [x0, y0, x1 - x0 + 1, y1 - y0 + 1],
        DEFAULT_WINDOW_SIGMA,
    );
    let samples: Vec<(f64, f64)> = px
        .pixels
        .iter()
        .map(|&i| field.at(i as usize % w, i as usize / w))
        .collect();
    let (dom_img, _) = dominant_angle(samples.iter().copied());
    // Image angle a (y down) to camera angle (y up) is -a; the sign then points root -> tip.
    let (rx, ry) = (
        region.tip[0] - region.root[0],
        region.tip[1] - region.root[1],
    );
    let signed = |a: f64| -> f64 {
        let a = if a.cos() * rx + a.sin() * ry < 0.0 {
            a + std::f64::consts::PI
        } else {
            a
        };
        (-a).rem_euclid(std::f64::consts::TAU)
    };
    let dominant_alpha = signed(dom_img);
    let mut low = 0usize;
    let mut coh_sum = 0.0;
    let (mut tmin, mut tmax) = (1.0f64, 0.0f64);
    let pixels: Vec<PixelGeom> = px
        .pixels
        .iter()
        .zip(&samples)
        .map(|(&i, &(a, coh))| {
            coh_sum += coh;
            let alpha = if coh < COHERENCE_MIN {
                low += 1;
                dominant_alpha
            } else {
                signed(a)
            };
            let (x, y) = ((i as usize % w) as f64 + 0.5, (i as usize / w) as f64 + 0.5);
            let t = t_of(region.root, region.tip, x, y);
            tmin = tmin.min(t);
            tmax = tmax.max(t);
            PixelGeom {
                index: i,
                t: t as f32,
                bin: angle_bin(alpha, angle_bins) as u16,
            }
        })
        .collect();
    let n = pixels.len().max(1) as f64;
    RegionGeometry {
        pixels,
        dominant_alpha,
        mean_coherence: coh_sum / n,
        low_coherence_fraction: low as f64 / n,
        t_min: tmin,
        t_max: tmax,
    }
}

/// A t-bin before the tables exist.
#[derive(Clone, Debug)]
pub struct BinSpec {
    pub region: usize,
    /// Indices into the region's `pixels`.
    pub members: Vec<u32>,
    pub t: f64,
    pub t_min: f64,
    pub t_max: f64,
    pub mean: [f64; 3],
    pub rel_std: [f64; 3],
    /// (angle bin, fraction of the bin's pixels).
    pub angle_mix: Vec<(usize, f64)>,
}

/// Splits a region into t-bins evenly over its observed t-range: as many as the pixels allow
/// (each at least [`MIN_BIN_PIXELS`]), at least 4 per knot when possible, at most
/// [`MAX_T_BINS`]. Bins left with too few pixels (ragged ends) are dropped.
pub fn t_bins(photo: &Photo, geo: &RegionGeometry, region: usize, knots: usize) -> Vec<BinSpec> {
    let want = (4 * knots).clamp(8, MAX_T_BINS);
    let nb = want.min(geo.pixels.len() / MIN_BIN_PIXELS).max(1);
    let span = (geo.t_max - geo.t_min).max(1e-9);
    let mut members: Vec<Vec<u32>> = vec![Vec::new(); nb];
    for (k, p) in geo.pixels.iter().enumerate() {
        let b = (((p.t as f64 - geo.t_min) / span * nb as f64) as usize).min(nb - 1);
        members[b].push(k as u32);
    }
    let mut out = Vec::new();
    for m in members {
        if m.len() < MIN_BIN_PIXELS.min(geo.pixels.len()) {
            continue;
        }
        let n = m.len() as f64;
        let mut s = [0.0; 3];
        let mut s2 = [0.0; 3];
        let (mut ts, mut tmin, mut tmax) = (0.0, 1.0f64, 0.0f64);
        let mut counts = std::collections::BTreeMap::new();
        for &k in &m {
            let p = geo.pixels[k as usize];
            let v = photo.rgb[p.index as usize];
            for c in 0..3 {
                s[c] += v[c] as f64;
                s2[c] += (v[c] as f64).powi(2);
            }
            ts += p.t as f64;
            tmin = tmin.min(p.t as f64);
            tmax = tmax.max(p.t as f64);
            *counts.entry(p.bin as usize).or_insert(0usize) += 1;
        }
        let mean = s.map(|v| v / n);
        let rel_std = [0, 1, 2].map(|c| {
            let var = (s2[c] / n - mean[c] * mean[c]).max(0.0);
            if mean[c] > 0.0 {
                var.sqrt() / mean[c]
            } else {
                1.0
            }
        });
        let angle_mix = counts.into_iter().map(|(b, c)| (b, c as f64 / n)).collect();
        out.push(BinSpec {
            region,
            members: m,
            t: ts / n,
            t_min: tmin,
            t_max: tmax,
            mean,
            rel_std,
            angle_mix,
        });
    }
    out
}

/// Angle bins any t-bin needs.
pub fn needed_bins(bins: &[BinSpec], angle_bins: usize) -> Vec<bool> {
    let mut need = vec![false; angle_bins];
    for b in bins {
        for &(a, _) in &b.angle_mix {
            need[a] = true;
        }
    }
    need
}

/// Observations: the bins with their pixel-weighted tables.
pub fn observations(bins: &[BinSpec], tables: &Tables) -> Vec<Observation> {
    bins.iter()
        .map(|b| {
            let layers = tables.config.layers;
            let light: Vec<Table1D> = (0..layers)
                .map(|j| {
                    Table1D::combine(
                        &tables.grid,
                        b.angle_mix.iter().map(|&(a, w)| {
                            (w, &tables.light[a].as_ref().expect("needed bin built")[j])
                        }),
                    )
                })
                .collect();
            let r_lobe = b.angle_mix.iter().map(|&(a, w)| w * tables.r_lobe[a]).sum();
            let bins = tables.config.angle_bins;
            let up = b
                .angle_mix
                .iter()
                .map(|&(a, w)| w * crate::surrogate::bin_centre(a, bins).sin())
                .sum();
            Observation {
                region: b.region,
                t: b.t,
                t_min: b.t_min,
                t_max: b.t_max,
                pixels: b.members.len(),
                mean: b.mean,
                rel_std: b.rel_std,
                light,
                r_lobe,
                up,
                weight: observation_weight(b.rel_std, b.members.len()),
            }
        })
        .collect()
}

/// Per observation (the order of [`observations`]): its light depth by the occlusion law
/// (`surrogate::occlusion_depth` of its angle bins, pixel-weighted) over DEFAULT_DEPTH, the
/// factor `Objective::set_depth_scales` takes.
pub fn depth_scales(bins: &[BinSpec], tables: &Tables) -> Vec<f64> {
    bins.iter()
        .map(|b| {
            b.angle_mix
                .iter()
                .map(|&(a, w)| w * tables.light_depth[a])
                .sum::<f64>()
                / crate::spec::DEFAULT_DEPTH
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn t_projects_and_clamps() {
        assert_eq!(t_of([0.0, 0.0], [0.0, 10.0], 3.0, 5.0), 0.5);
        assert_eq!(t_of([0.0, 0.0], [0.0, 10.0], 0.0, -4.0), 0.0);
        assert_eq!(t_of([0.0, 0.0], [0.0, 10.0], 0.0, 14.0), 1.0);
    }

    #[test]
    fn vertical_stripes_give_downward_tangent_and_even_bins() {
        // Vertical strands, root at the top: the tangent points down the image = -y in camera
        // space, alpha = 3 pi / 2.
        let (w, h) = (40, 120);
        let rgb: Vec<[f32; 3]> = (0..w * h)
            .map(|i| {
                let x = (i % w) as f64;
                let v = (0.2 + 0.1 * (x * std::f64::consts::TAU / 4.0).sin()) as f32;
                [v, v * 0.8, v * 0.6]
            })
            .collect();
        let photo = Photo::from_linear(w, h, rgb);
        let region = Region {
            name: "a".into(),
            area: crate::spec::Area::Rects(vec![[0, 0, w, h]]),
            root: [20.0, 0.0],
            tip: [20.0, 120.0],
        };
        let px = RegionPixels {
            pixels: (0..(w * h) as u32).collect(),
            clipped: 0,
        };
        let geo = region_geometry(&photo, &region, &px, 36);
        assert!(
            (geo.dominant_alpha - 1.5 * std::f64::consts::PI).abs() < 0.02,
            "{}",
            geo.dominant_alpha
        );
        let bins = t_bins(&photo, &geo, 0, 2);
        assert_eq!(bins.len(), 8);
        for w in bins.windows(2) {
            assert!(w[1].t > w[0].t);
        }
        let total: usize = bins.iter().map(|b| b.members.len()).sum();
        assert_eq!(total, w * h);
        let need = needed_bins(&bins, 36);
        assert!(need[angle_bin(1.5 * std::f64::consts::PI, 36)]);
    }
}
