//! Fit quality and the comparison image (`--compare OUT.png`).
//!
//! Two comparisons of the fit with the photo:
//! * **Region-mean colour against the strand re-render** (rerender.rs): the mean linear colour of
//!   the region's photo pixels against that of the hair pixels of a strand render of the fit.
//!   This is what the fitted melanin looks like as hair.
//! * **Surrogate per-pixel**: the fitter's own pixel model (surrogate.rs) with the fitted
//!   melanin, exposure, ambient and depth at each pixel's strand angle and t, through the same
//!   tables the fit used (a smooth mean radiance, no strand texture), against the photo pixel
//!   by pixel. Both images are first smoothed over the region with a Gaussian of
//!   [`SMOOTH_SIGMA`] px, normalised by the smoothed mask, because single pixels are strand
//!   texture and noise, which a mean-radiance model does not try to match. A region of more
//!   than [`QUALITY_MAX_PIXELS`] fitted pixels (a large photo) is measured on blocks of s x s
//!   pixels, s = ceil(sqrt(pixels / QUALITY_MAX_PIXELS)): per block the photo's mean over its
//!   fitted pixels and the mean prediction of every s-th fitted pixel, smoothed over
//!   SMOOTH_SIGMA / s blocks; the figures are then per block.
//!
//! Colour difference: CIEDE2000 (the render crate's, palette) in CIELAB D65 of the linear values
//! as they are in the photo (white = 1).
use crate::display::DisplayResponse;
use crate::error::OutputError;
use crate::fit::FitState;
use crate::photo::{save_atomic, Photo};
use crate::rerender::RegionRerender;
use rayon::prelude::*;

/// Smoothing of both images before Delta E00, px.
pub const SMOOTH_SIGMA: f64 = 2.0;

/// The most fitted pixels of a region that the per-pixel Delta E00 visits one by one; larger
/// regions are measured on blocks (module doc). Enough for a stable mean and 95th percentile.
pub const QUALITY_MAX_PIXELS: usize = 250_000;

/// Delta E00 statistics of a fit.
#[derive(Clone, Debug, PartialEq)]
pub struct Quality {
    /// Surrogate per-pixel Delta E00 over all fitted pixels: mean and 95th percentile.
    pub delta_e00_per_pixel_mean: f64,
    pub delta_e00_per_pixel_p95: f64,
    /// Per region, in the fit's order.
    pub regions: Vec<RegionQuality>,
}

/// Delta E00 figures of one region.
#[derive(Clone, Debug, PartialEq)]
pub struct RegionQuality {
    /// Mean surrogate per-pixel Delta E00 over the region's pixels.
    pub delta_e00_per_pixel_mean: f64,
    /// Delta E00 between the region's mean photo colour and the mean colour of its strand
    /// re-render's hair pixels; None until [`Quality::with_rerenders`] sets it.
    pub delta_e00_mean_colour: Option<f64>,
}

impl Quality {
    /// The quality with each region's mean-colour Delta E00 taken from its strand re-render.
    pub fn with_rerenders(mut self, rerenders: &[RegionRerender]) -> Quality {
        for rr in rerenders {
            if let Some(q) = self.regions.get_mut(rr.region) {
                q.delta_e00_mean_colour = Some(rr.delta_e00_mean_colour);
            }
        }
        self
    }
}

/// CIEDE2000 between two linear sRGB colours (negative values read as 0).
pub fn delta_e00(a: [f64; 3], b: [f64; 3]) -> f64 {
    let pos = |c: [f64; 3]| c.map(|v| v.max(0.0));
    melanin_render::image_io::delta_e00(pos(a), pos(b))
}

/// A region's photo, surrogate prediction and per-pixel Delta E00 over its bounding box
/// (row-major).
pub struct RegionImages {
    pub rect: [usize; 4],
    pub mask: Vec<bool>,
    pub photo: Vec<[f64; 3]>,
    pub predicted: Vec<[f64; 3]>,
    /// Delta E00 of the smoothed images; NaN outside the mask.
    pub delta_e: Vec<f64>,
}

fn blur_masked(img: &[[f64; 3]], mask: &[bool], w: usize, h: usize, sigma: f64) -> Vec<[f64; 3]> {
    let r = (3.0 * sigma).ceil() as i64;
    let k: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let pass = |src: &[[f64; 4]], horizontal: bool| -> Vec<[f64; 4]> {
        let mut out = vec![[0.0; 4]; w * h];
        out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            for (x, o) in row.iter_mut().enumerate() {
                let mut s = [0.0; 4];
                for (j, kv) in k.iter().enumerate() {
                    let d = j as i64 - r;
                    let (xx, yy) = if horizontal {
                        (x as i64 + d, y as i64)
                    } else {
                        (x as i64, y as i64 + d)
                    };
                    if xx < 0 || yy < 0 || xx >= w as i64 || yy >= h as i64 {
                        continue;
                    }
                    let v = src[yy as usize * w + xx as usize];
                    for c in 0..4 {
                        s[c] += kv * v[c];
                    }
                }
                *o = s;
            }
        });
        out
    };
    let src: Vec<[f64; 4]> = img
        .iter()
        .zip(mask)
        .map(|(p, &m)| if m { [p[0], p[1], p[2], 1.0] } else { [0.0; 4] })
        .collect();
    let b = pass(&pass(&src, true), false);
    b.iter()
        .map(|v| {
            if v[3] > 1e-9 {
                [v[0] / v[3], v[1] / v[3], v[2] / v[3]]
            } else {
                [0.0; 3]
            }
        })
        .collect()
}

/// The images of region r.
pub fn region_images(state: &FitState, photo: &Photo, r: usize) -> RegionImages {
    let w = photo.width;
    let [x0, y0, rw, rh] = crate::rerender::region_rect(state, r).unwrap_or([0, 0, 1, 1]);
    let mut mask = vec![false; rw * rh];
    let mut pred = vec![[0.0; 3]; rw * rh];
    for (idx, v) in state.predict_pixels(r) {
        let (x, y) = (idx as usize % w - x0, idx as usize / w - y0);
        mask[y * rw + x] = true;
        pred[y * rw + x] = v;
    }
    let mut ph = vec![[0.0; 3]; rw * rh];
    for y in 0..rh {
        for x in 0..rw {
            let p = photo.at(x0 + x, y0 + y);
            ph[y * rw + x] = if p.iter().all(|v| v.is_finite()) {
                p
            } else {
                [0.0; 3]
            };
        }
    }
    let sp = blur_masked(&ph, &mask, rw, rh, SMOOTH_SIGMA);
    let sr = blur_masked(&pred, &mask, rw, rh, SMOOTH_SIGMA);
    let delta_e = (0..rw * rh)
        .into_par_iter()
        .map(|i| {
            if mask[i] {
                delta_e00(sp[i], sr[i])
            } else {
                f64::NAN
            }
        })
        .collect();
    RegionImages {
        rect: [x0, y0, rw, rh],
        mask,
        photo: ph,
        predicted: pred,
        delta_e,
    }
}

/// The block side s for a region of `pixels` fitted pixels (module doc): 1 up to
/// `max_pixels` ([`QUALITY_MAX_PIXELS`] in [`quality`]).
pub fn quality_block(pixels: usize, max_pixels: usize) -> usize {
    if pixels <= max_pixels.max(1) {
        1
    } else {
        (pixels as f64 / max_pixels.max(1) as f64).sqrt().ceil() as usize
    }
}

/// The smoothed Delta E00 of region r on blocks of `s` x `s` pixels (module doc), one value
/// per block that holds a fitted pixel and a prediction.
fn block_delta_e(state: &FitState, photo: &Photo, r: usize, s: usize) -> Vec<f64> {
    let w = photo.width;
    let [x0, y0, rw, rh] = crate::rerender::region_rect(state, r).unwrap_or([0, 0, 1, 1]);
    let (gw, gh) = (rw.div_ceil(s), rh.div_ceil(s));
    let block = |idx: u32| {
        let (x, y) = (idx as usize % w - x0, idx as usize / w - y0);
        (y / s) * gw + x / s
    };
    let mut ph = vec![[0.0; 4]; gw * gh];
    for p in &state.geometry[r].pixels {
        let (x, y) = (p.index as usize % w, p.index as usize / w);
        let v = photo.at(x, y);
        if v.iter().all(|c| c.is_finite()) {
            let b = &mut ph[block(p.index)];
            for c in 0..3 {
                b[c] += v[c];
            }
            b[3] += 1.0;
        }
    }
    let mut pr = vec![[0.0; 4]; gw * gh];
    for (idx, v) in state.predict_pixels_every(r, s) {
        let b = &mut pr[block(idx)];
        for c in 0..3 {
            b[c] += v[c];
        }
        b[3] += 1.0;
    }
    let mask: Vec<bool> = (0..gw * gh)
        .map(|i| ph[i][3] > 0.0 && pr[i][3] > 0.0)
        .collect();
    let mean = |v: &[[f64; 4]]| -> Vec<[f64; 3]> {
        v.iter()
            .zip(&mask)
            .map(|(b, &m)| {
                if m {
                    [b[0] / b[3], b[1] / b[3], b[2] / b[3]]
                } else {
                    [0.0; 3]
                }
            })
            .collect()
    };
    let sigma = SMOOTH_SIGMA / s as f64;
    let sp = blur_masked(&mean(&ph), &mask, gw, gh, sigma);
    let sr = blur_masked(&mean(&pr), &mask, gw, gh, sigma);
    (0..gw * gh)
        .into_par_iter()
        .filter(|&i| mask[i])
        .map(|i| delta_e00(sp[i], sr[i]))
        .collect()
}

/// Surrogate per-pixel Delta E00 over all fitted pixels (mean and 95th percentile) and per
/// region (mean); per block on large regions (module doc); the regions' mean-colour figures
/// are left unset (see [`Quality::with_rerenders`]).
pub fn quality(state: &FitState, photo: &Photo) -> Quality {
    quality_within(state, photo, QUALITY_MAX_PIXELS)
}

/// [`quality`] with `max_pixels` in place of [`QUALITY_MAX_PIXELS`].
pub fn quality_within(state: &FitState, photo: &Photo, max_pixels: usize) -> Quality {
    let mut all: Vec<f64> = Vec::new();
    let mut regions = Vec::new();
    // The regions are independent: in parallel (collected in region order).
    let per: Vec<Vec<f64>> = (0..state.regions.len())
        .into_par_iter()
        .map(
            |r| match quality_block(state.geometry[r].pixels.len(), max_pixels) {
                1 => region_images(state, photo, r)
                    .delta_e
                    .into_iter()
                    .filter(|v| v.is_finite())
                    .collect(),
                s => block_delta_e(state, photo, r, s),
            },
        )
        .collect();
    for v in per {
        regions.push(RegionQuality {
            delta_e00_per_pixel_mean: if v.is_empty() {
                f64::NAN
            } else {
                v.iter().sum::<f64>() / v.len() as f64
            },
            delta_e00_mean_colour: None,
        });
        all.extend(v);
    }
    if all.is_empty() {
        return Quality {
            delta_e00_per_pixel_mean: f64::NAN,
            delta_e00_per_pixel_p95: f64::NAN,
            regions,
        };
    }
    all.sort_by(|a, b| a.total_cmp(b));
    let mean = all.iter().sum::<f64>() / all.len() as f64;
    let p95 = all[((all.len() as f64 * 0.95) as usize).min(all.len() - 1)];
    Quality {
        delta_e00_per_pixel_mean: mean,
        delta_e00_per_pixel_p95: p95,
        regions,
    }
}

/// Colour map of Delta E00 in [0, `max`]: black -> purple -> orange -> yellow -> white.
pub fn heat(v: f64, max: f64) -> [u8; 3] {
    const STOPS: [[f64; 3]; 5] = [
        [0.0, 0.0, 0.02],
        [0.45, 0.05, 0.55],
        [0.9, 0.35, 0.1],
        [0.98, 0.85, 0.2],
        [1.0, 1.0, 1.0],
    ];
    if !v.is_finite() {
        return [40, 40, 40];
    }
    let x = (v / max).clamp(0.0, 1.0) * 4.0;
    let i = (x as usize).min(3);
    let f = x - i as f64;
    [0, 1, 2].map(|c| ((STOPS[i][c] * (1.0 - f) + STOPS[i + 1][c] * f) * 255.0).round() as u8)
}

/// Height of every panel of the comparison image, px.
pub const PANEL_H: usize = 260;
/// Widest panel, px (a wide region is scaled down to it).
pub const PANEL_MAX_W: usize = 420;
/// Narrowest column (room for its label), px.
pub const MIN_COLUMN: usize = 250;
/// Margin around and between panels, the label band above each row, and the footer, px.
pub const MARGIN: usize = 12;
pub const LABEL_H: usize = 34;
pub const FOOTER: usize = 80;
/// Columns per region: photo, strand re-render, mean-colour patches, surrogate per-pixel map.
pub const COLUMNS: usize = 4;
/// Side of each mean-colour patch, px.
const PATCH: usize = 110;
/// Upper end of the heat map's scale, Delta E00.
const DE_MAX: f64 = 10.0;

/// Display scale and size of a region's panels: (scale, width, height), the photo box fitted
/// into [`PANEL_MAX_W`] x [`PANEL_H`].
fn panel_size(rect: [usize; 4]) -> (f64, usize, usize) {
    let s = (PANEL_H as f64 / rect[3] as f64).min(PANEL_MAX_W as f64 / rect[2] as f64);
    let w = ((rect[2] as f64 * s).round() as usize).max(1);
    let h = ((rect[3] as f64 * s).round() as usize).max(1);
    (s, w, h)
}

/// Size (width, height) in pixels of the comparison image of regions with these bounding
/// boxes: one row per region of [`COLUMNS`] columns, each as wide as the widest panel (at least
/// [`MIN_COLUMN`]), [`MARGIN`]s around and between them, a [`LABEL_H`] label band above each
/// row and a [`FOOTER`] below.
pub fn compare_size(rects: &[[usize; 4]]) -> (usize, usize) {
    let col = rects
        .iter()
        .map(|&r| panel_size(r).1)
        .fold(MIN_COLUMN, usize::max);
    (
        col * COLUMNS + MARGIN * (COLUMNS + 1),
        rects.len() * (PANEL_H + LABEL_H + MARGIN) + MARGIN + FOOTER,
    )
}

/// One display gain for the photo, the re-render and the patches: bright photos are shown as
/// they are, dim ones brightened so the hair is visible (the footer gives the gain).
fn display_gain(regions: &[RegionImages]) -> f64 {
    let mut lum: Vec<f64> = regions
        .iter()
        .flat_map(|ri| {
            ri.photo
                .iter()
                .zip(&ri.mask)
                .filter(|(_, &m)| m)
                .map(|(p, _)| p[0].max(p[1]).max(p[2]))
        })
        .collect();
    lum.sort_by(|a, b| a.total_cmp(b));
    let p99 = lum
        .get(((lum.len() as f64) * 0.99) as usize)
        .copied()
        .unwrap_or(1.0)
        .max(1e-6);
    if p99 > 1.0 {
        1.0 / p99
    } else if p99 < 0.3 {
        (0.6 / p99).min(16.0)
    } else {
        1.0
    }
}

/// Writes the comparison image (atomically): one row per region with the photo crop, its strand
/// re-render (`rerenders`, one per region in the fit's order, from rerender.rs), the region-mean
/// colours of the photo and of the re-render's hair pixels as two patches labelled with their
/// Delta E00, and the surrogate per-pixel Delta E00 map. Colours go through the display gain,
/// then the fit's display response ([`DisplayResponse::for_fit`]).
pub fn write_compare(
    state: &FitState,
    photo: &Photo,
    rerenders: &[RegionRerender],
    path: &std::path::Path,
) -> Result<(), OutputError> {
    use plotters::prelude::*;
    crate::plot::register_font()?;
    if rerenders.len() != state.regions.len()
        || rerenders.iter().enumerate().any(|(i, rr)| rr.region != i)
    {
        return Err(OutputError::Rerenders {
            rerenders: rerenders.len(),
            regions: state.regions.len(),
        });
    }
    let regions: Vec<RegionImages> = (0..state.regions.len())
        .map(|r| region_images(state, photo, r))
        .collect();
    let rects: Vec<[usize; 4]> = regions.iter().map(|ri| ri.rect).collect();
    let (width, height) = compare_size(&rects);
    let col = (width - MARGIN * (COLUMNS + 1)) / COLUMNS;
    let gain = display_gain(&regions);
    let response = DisplayResponse::for_fit(state);
    let show = |v: [f64; 3]| response.encode8(v.map(|c| c * gain));
    let mut buf = vec![255u8; width * height * 3];
    let mut put = |x: usize, y: usize, c: [u8; 3]| {
        if x < width && y < height {
            let i = (y * width + x) * 3;
            buf[i..i + 3].copy_from_slice(&c);
        }
    };
    for (k, (ri, rr)) in regions.iter().zip(rerenders).enumerate() {
        let oy = MARGIN + k * (PANEL_H + LABEL_H + MARGIN) + LABEL_H;
        let (s, pw, ph) = panel_size(ri.rect);
        let ox = |panel: usize| MARGIN + panel * (col + MARGIN);
        // Nearest neighbour throughout: keeps the strands visible.
        for y in 0..ph {
            for x in 0..pw {
                let sx = ((x as f64 / s) as usize).min(ri.rect[2] - 1);
                let sy = ((y as f64 / s) as usize).min(ri.rect[3] - 1);
                let i = sy * ri.rect[2] + sx;
                put(ox(0) + x, oy + y, show(ri.photo[i]));
                put(ox(3) + x, oy + y, heat(ri.delta_e[i], DE_MAX));
                let rx = (x * rr.width / pw).min(rr.width - 1);
                let ry = (y * rr.height / ph).min(rr.height - 1);
                put(ox(1) + x, oy + y, show(rr.pixels[ry * rr.width + rx]));
            }
        }
        for (j, c) in [rr.photo_mean, rr.rerender_mean].into_iter().enumerate() {
            let c = show(c.map(|v| if v.is_finite() { v } else { 0.0 }));
            let px0 = ox(2) + j * (PATCH + MARGIN);
            for y in 0..PATCH {
                for x in 0..PATCH {
                    put(px0 + x, oy + 22 + y, c);
                }
            }
        }
    }
    {
        let root =
            BitMapBackend::with_buffer(&mut buf, (width as u32, height as u32)).into_drawing_area();
        let style = ("sans-serif", 15).into_font().color(&BLACK);
        let small = ("sans-serif", 12).into_font().color(&BLACK);
        let text = |t: String, x: usize, y: usize, st: &TextStyle| {
            root.draw(&Text::new(t, (x as i32, y as i32), st.clone()))
        };
        for (k, (reg, rr)) in state.regions.iter().zip(rerenders).enumerate() {
            let oy = MARGIN + k * (PANEL_H + LABEL_H + MARGIN);
            let ox = |panel: usize| MARGIN + panel * (col + MARGIN);
            let per_pixel: Vec<f64> = regions[k]
                .delta_e
                .iter()
                .copied()
                .filter(|v| v.is_finite())
                .collect();
            let mean_de = per_pixel.iter().sum::<f64>() / per_pixel.len().max(1) as f64;
            text(format!("{}: photo", reg.name), ox(0), oy + 8, &style)?;
            text(
                format!("strand re-render ({} strands)", rr.strands),
                ox(1),
                oy + 8,
                &style,
            )?;
            text(
                format!("region means: Delta E00 {:.1}", rr.delta_e00_mean_colour),
                ox(2),
                oy + 8,
                &style,
            )?;
            text(
                format!("surrogate per-pixel, mean {mean_de:.1}"),
                ox(3),
                oy + 8,
                &style,
            )?;
            let py = oy + LABEL_H + 22 + PATCH + 6;
            text("photo".into(), ox(2), py, &small)?;
            text("re-render".into(), ox(2) + PATCH + MARGIN, py, &small)?;
        }
        let fy = height - FOOTER + 8;
        let notes = [
            format!(
                "display gain x{gain:.2}, the same for photo, re-render and patches; region means over the photo's region pixels and the re-render's hair pixels"
            ),
            format!(
                "strand re-render: dual integrator, {} spp, the fitted melanin curves, fibre model, light, ambient and exposure (R-lobe scale {:.2} not applied)",
                crate::rerender::SPP,
                state.physical.specular
            ),
            format!(
                "surrogate per-pixel: the fitter's pixel model (mean radiance, no strand texture), Delta E00 after {SMOOTH_SIGMA} px smoothing of both"
            ),
        ];
        for (i, note) in notes.into_iter().enumerate() {
            text(note, MARGIN, fy + 15 * i, &small)?;
        }
        // Colour bar of the heat map.
        let (bx, by) = (MARGIN as i32, (fy + 50) as i32);
        for i in 0..200 {
            let c = heat(i as f64 / 199.0 * DE_MAX, DE_MAX);
            root.draw(&Rectangle::new(
                [(bx + i, by), (bx + i + 1, by + 10)],
                RGBColor(c[0], c[1], c[2]).filled(),
            ))?;
        }
        text(
            format!("0 .. {DE_MAX:.0} surrogate per-pixel Delta E00"),
            MARGIN + 210,
            fy + 48,
            &small,
        )?;
        root.present()?;
    }
    let img = image::RgbImage::from_raw(width as u32, height as u32, buf)
        .ok_or(OutputError::Buffer("compare image"))?;
    save_atomic(
        path,
        &image::DynamicImage::ImageRgb8(img),
        image::ImageFormat::Png,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delta_e_is_zero_on_equal_and_grows_with_difference() {
        let a = [0.2, 0.1, 0.05];
        assert!(delta_e00(a, a).abs() < 1e-9);
        let d1 = delta_e00(a, [0.21, 0.1, 0.05]);
        let d2 = delta_e00(a, [0.25, 0.1, 0.05]);
        assert!(d1 > 0.0 && d2 > d1);
        // Symmetric.
        assert!((delta_e00(a, [0.25, 0.1, 0.05]) - delta_e00([0.25, 0.1, 0.05], a)).abs() < 1e-9);
    }

    #[test]
    fn masked_blur_keeps_constants() {
        let img = vec![[0.3, 0.2, 0.1]; 100];
        let mut mask = vec![true; 100];
        mask[5] = false;
        let b = blur_masked(&img, &mask, 10, 10, 2.0);
        for v in b.iter().zip(&mask).filter(|(_, &m)| m).map(|(v, _)| v) {
            assert!((v[0] - 0.3).abs() < 1e-12);
        }
    }
}
