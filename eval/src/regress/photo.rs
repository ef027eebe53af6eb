//! The camera photo of a render (exposure, grey card, sensor noise, file format) and the fit
//! spec's regions read from the AOVs.
use super::*;

/// Albedo of the painted grey card.
pub const CARD_ALBEDO: f64 = 0.18;

/// The linear value a metered exposure gives a mid-grey (albedo [`CARD_ALBEDO`]) card.
pub const METERED_GREY: f64 = 0.18;

/// Sensor model: photo-electrons at a pixel value of 1 (shot noise) and the read noise in
/// pixel units (linear).
pub const FULL_WELL: f64 = 2000.0;

pub const READ_NOISE: f64 = 0.001;

/// The photo of a render: gain, card, noise, file format. Returns (path, gain).
pub(super) struct PhotoPlan {
    pub(super) gain: f64,
    pub(super) card: Option<[usize; 4]>,
    pub(super) card_radiance: [f64; 3],
    /// The ColorChecker's 24 patch rects in chart order and their radiances (photo-like).
    pub(super) chart: Vec<([usize; 4], [f64; 3])>,
}

/// A hair-free square of side `s` px with a 2 px margin (first in scan order), if any.
pub(super) fn free_square(
    out: &RenderOutput,
    s: usize,
    skip: Option<[usize; 4]>,
) -> Option<[usize; 4]> {
    let w = out.image.width as usize;
    let h = out.image.height as usize;
    let clear = |x: usize, y: usize| {
        out.coverage[y * w + x] == 0.0
            && skip.is_none_or(|[sx, sy, sw, sh]| {
                !((sx..sx + sw + 2).contains(&(x + 2)) && (sy..sy + sh + 2).contains(&(y + 2)))
            })
    };
    for y in (2..h.saturating_sub(s + 2)).step_by((s / 2).max(1)) {
        for x in (2..w.saturating_sub(s + 2)).step_by((s / 2).max(1)) {
            if (y - 2..y + s + 2).all(|yy| (x - 2..x + s + 2).all(|xx| clear(xx, yy))) {
                return Some([x, y, s, s]);
            }
        }
    }
    None
}

pub(super) fn plan_photo(case: &Case, out: &RenderOutput) -> Result<PhotoPlan, EvalError> {
    let w = out.image.width as usize;
    let h = out.image.height as usize;
    let mut hair: Vec<f64> = out
        .image
        .pixels
        .iter()
        .zip(&out.coverage)
        .filter(|(_, &c)| c >= 0.5)
        .map(|(p, _)| p[0].max(p[1]).max(p[2]))
        .collect();
    if hair.len() < 100 {
        return Err(EvalError::Render(format!(
            "only {} hair pixels in the render",
            hair.len()
        )));
    }
    hair.sort_by(|a, b| a.total_cmp(b));
    let p99 = hair[(hair.len() as f64 * 0.99) as usize];
    // A Lambertian card facing the camera: L = albedo (E cos / pi + W) (the fitter's model).
    let card_l = lambert_radiance(case, CARD_ALBEDO);
    // Expose so that neither the hair's 99th percentile nor the card is near clipping; a
    // photo-like case as a camera's meter does instead (a mid-grey card reads linear 0.18, the
    // tone curve's mid grey), so its EV offset is relative to a metered exposure.
    let raw = if case.photo_like.is_some() {
        METERED_GREY / card_l
    } else {
        (0.8 / p99).min(0.5 / card_l)
    };
    let gain = snap2(raw);
    let card = if case.exposure == ExposureKind::Card {
        let s = (w.min(h) / 10).max(6);
        let mut found = None;
        'scan: for y in (2..h.saturating_sub(s + 2)).step_by(s / 2) {
            for x in (2..w.saturating_sub(s + 2)).step_by(s / 2) {
                let free = (y - 2..y + s + 2)
                    .all(|yy| (x - 2..x + s + 2).all(|xx| out.coverage[yy * w + xx] == 0.0));
                if free {
                    found = Some([x, y, s, s]);
                    break 'scan;
                }
            }
        }
        Some(
            found
                .ok_or_else(|| EvalError::Render("no hair-free square for the grey card".into()))?,
        )
    } else {
        None
    };
    // The chart: 6 rows x 4 columns of patches (the classic chart turned by 90 degrees), in a
    // hair-free square beside the card.
    let mut chart = Vec::new();
    if case.photo_like.is_some_and(|pl| pl.chart) {
        let p = (w.min(h) / 24).max(4);
        let side = 6 * (p + 1) + 1;
        let [x0, y0, _, _] = free_square(out, side, card)
            .ok_or_else(|| EvalError::Render("no hair-free square for the colour chart".into()))?;
        for (k, (_, srgb8)) in melanin_fitting::chart::COLORCHECKER24.iter().enumerate() {
            // Classic order row by row (4 rows of 6); turned: classic column -> grid row.
            let (row, col) = (k % 6, k / 6);
            let rect = [x0 + 1 + col * (p + 1), y0 + 1 + row * (p + 1), p, p];
            let albedo = srgb8.map(|c| melanin_fitting::photo::srgb_to_linear(c as f64 / 255.0));
            chart.push((rect, albedo.map(|a| lambert_radiance(case, a))));
        }
    }
    Ok(PhotoPlan {
        gain,
        card,
        card_radiance: [card_l; 3],
        chart,
    })
}

/// Two significant digits (a photographer's exposure, and a readable number in the spec).
pub(super) fn snap2(v: f64) -> f64 {
    let d = 10f64.powf(v.log10().floor() - 1.0);
    (v / d).round() * d
}

/// Standard normal deviate (Box-Muller).
pub(super) fn gauss(rng: &mut Rng) -> f64 {
    let u1 = rng.next_f64().max(1e-300);
    let u2 = rng.next_f64();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[allow(clippy::needless_range_loop)] // the index runs over several arrays in step
pub(super) fn write_photo(
    case: &Case,
    out: &RenderOutput,
    plan: &PhotoPlan,
    path: &Path,
) -> Result<(), EvalError> {
    let w = out.image.width;
    let h = out.image.height;
    let mut rng = Rng::new(0x5eed_0000 + case.name.len() as u64 * 977 + case.size as u64);
    let mut lin: Vec<[f64; 3]> = out
        .image
        .pixels
        .iter()
        .map(|p| p.map(|v| v * plan.gain))
        .collect();
    if let Some([x0, y0, s, _]) = plan.card {
        for y in y0..y0 + s {
            for x in x0..x0 + s {
                lin[y * w as usize + x] = plan.card_radiance.map(|v| v * plan.gain);
            }
        }
    }
    for ([x0, y0, pw, ph], radiance) in &plan.chart {
        for y in *y0..y0 + ph {
            for x in *x0..x0 + pw {
                lin[y * w as usize + x] = radiance.map(|v| v * plan.gain);
            }
        }
    }
    if let Some(pl) = case.photo_like {
        let k = 2f64.powf(pl.ev);
        for p in &mut lin {
            for c in 0..3 {
                p[c] *= k * pl.white_balance[c];
            }
        }
    }
    let tone = case.photo_like.map_or(Tone::Srgb, |pl| pl.tone);
    if case.noise {
        for p in &mut lin {
            for v in p.iter_mut() {
                let s = (v.max(0.0) / FULL_WELL + READ_NOISE * READ_NOISE).sqrt();
                *v = (*v + s * gauss(&mut rng)).max(0.0);
            }
        }
    }
    let img = match case.format {
        Format::Exr => {
            let mut b = image::Rgb32FImage::new(w, h);
            for (i, px) in b.pixels_mut().enumerate() {
                *px = image::Rgb(lin[i].map(|v| v as f32));
            }
            image::DynamicImage::ImageRgb32F(b)
        }
        _ => {
            let mut b = image::RgbImage::new(w, h);
            for (i, px) in b.pixels_mut().enumerate() {
                *px = image::Rgb(lin[i].map(|v| {
                    let code = match tone {
                        Tone::Srgb => linear_to_srgb(v),
                        Tone::Filmic => filmic(v),
                    };
                    (code * 255.0).round() as u8
                }));
            }
            image::DynamicImage::ImageRgb8(b)
        }
    };
    match case.format {
        Format::Png => melanin_fitting::photo::save_atomic(path, &img, image::ImageFormat::Png)?,
        Format::Exr => {
            melanin_fitting::photo::save_atomic(path, &img, image::ImageFormat::OpenExr)?
        }
        Format::Jpeg(q) => melanin_render::atomic_file::replace_with(path, |tmp| {
            let f = std::fs::File::create(tmp).map_err(|e| e.to_string())?;
            let mut wr = std::io::BufWriter::new(f);
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut wr, q)
                .encode_image(&img)
                .map_err(|e| e.to_string())?;
            std::io::Write::flush(&mut wr).map_err(|e| e.to_string())
        })?,
    }
    Ok(())
}

/// Pixel centroid of the region's hair pixels with t in [lo, hi].
pub(super) fn centroid(out: &RenderOutput, r: usize, lo: f64, hi: f64) -> Option<[f64; 2]> {
    let w = out.image.width as usize;
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0usize);
    for (i, (&t, reg)) in out.t.iter().zip(&out.region).enumerate() {
        if *reg == Some(r) && out.coverage[i] >= 0.5 && t >= lo && t <= hi {
            sx += (i % w) as f64 + 0.5;
            sy += (i / w) as f64 + 0.5;
            n += 1;
        }
    }
    (n > 0).then(|| [sx / n as f64, sy / n as f64])
}

/// The fit spec regions a user would draw, from the AOVs: on a one-region swatch a rectangle
/// inside its hair, on a two-region swatch painted masks (eroded by a pixel) inside the inset
/// rectangle of all the hair, on the head a painted mask.
pub(super) fn spec_regions(
    case: &Case,
    out: &RenderOutput,
    dir: &Path,
) -> Result<Vec<Value>, EvalError> {
    let w = out.image.width as usize;
    let h = out.image.height as usize;
    let mut regions = Vec::new();
    let mut mask_img: Option<image::RgbImage> = None;
    // The crop a user draws on a swatch: the hair's bounding box inset by 12% of its width and
    // 5% of its height, which keeps the sparse outer edge (fewer fibres behind, hence less
    // shadowed than the dense interior the occlusion law describes; README "Known limits") out.
    // One region: that rectangle of its own hair. Several: the painted masks inside the
    // rectangle of all the hair (the swatch's outer edge is the same for every region).
    let inset_box = |sel: &dyn Fn(usize) -> bool| -> Option<[usize; 4]> {
        let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0, 0);
        for i in (0..w * h).filter(|&i| sel(i)) {
            let (x, y) = (i % w, i / w);
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        if x1 <= x0 || y1 <= y0 {
            return None;
        }
        let (bw, bh) = ((x1 - x0 + 1) as f64, (y1 - y0 + 1) as f64);
        let (mx, my) = ((0.12 * bw).round() as usize, (0.05 * bh).round() as usize);
        Some([x0 + mx, y0 + my, x1 + 1 - x0 - 2 * mx, y1 + 1 - y0 - 2 * my])
    };
    let all_hair = inset_box(&|i: usize| out.region[i].is_some() && out.coverage[i] >= 0.5);
    for (r, reg) in case.regions.iter().enumerate() {
        let missing = |what: &str| EvalError::Render(format!("region {}: no {what}", reg.name));
        let root = centroid(out, r, 0.0, 0.06).ok_or_else(|| missing("root pixels"))?;
        let tip = centroid(out, r, 0.94, 1.0).ok_or_else(|| missing("tip pixels"))?;
        let mut v = json!({"name": reg.name, "root": root, "tip": tip});
        let sel = |i: usize| out.region[i] == Some(r) && out.coverage[i] >= 0.5;
        // One region: a rectangle inside its pixels' bounding box, as a user would draw it.
        // Several: a painted mask, because the strays of one region reach into the other's
        // bounding box (two_regions: half of the left box was right-region hair).
        match case.hair {
            Hair::Swatch { .. } if case.regions.len() == 1 => {
                let b = inset_box(&sel).ok_or_else(|| missing("pixels"))?;
                v["rects"] = json!([b]);
            }
            _ => {
                let m = mask_img.get_or_insert_with(|| image::RgbImage::new(w as u32, h as u32));
                let colour = if r == 0 { [255u8, 0, 0] } else { [0, 0, 255] };
                // Swatches: only inside the inset rectangle of all the hair (above).
                let in_box = |i: usize| match (&case.hair, all_hair) {
                    (Hair::Swatch { .. }, Some([bx, by, bw, bh])) => {
                        (bx..bx + bw).contains(&(i % w)) && (by..by + bh).contains(&(i / w))
                    }
                    _ => true,
                };
                let strong =
                    |i: usize| out.region[i] == Some(r) && out.coverage[i] >= 0.75 && in_box(i);
                for y in 1..h - 1 {
                    for x in 1..w - 1 {
                        let i = y * w + x;
                        if strong(i)
                            && strong(i - 1)
                            && strong(i + 1)
                            && strong(i - w)
                            && strong(i + w)
                        {
                            m.put_pixel(x as u32, y as u32, image::Rgb(colour));
                        }
                    }
                }
                v["mask"] = json!("mask.png");
                v["color"] = json!(format!(
                    "#{:02x}{:02x}{:02x}",
                    colour[0], colour[1], colour[2]
                ));
            }
        }
        regions.push(v);
    }
    if let Some(m) = mask_img {
        melanin_fitting::photo::save_atomic(
            &dir.join("mask.png"),
            &image::DynamicImage::ImageRgb8(m),
            image::ImageFormat::Png,
        )?;
    }
    Ok(regions)
}
