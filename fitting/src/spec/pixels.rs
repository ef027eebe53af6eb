//! The pixels of each region in a photo: its rectangles or mask, and the clipped ones.
use super::*;

/// Pixels of one region, resolved against a photo.
#[derive(Clone, Debug)]
pub struct RegionPixels {
    /// Indices y * width + x of the usable (not clipped) pixels, sorted, unique.
    pub pixels: Vec<u32>,
    /// Pixels of the region left out because they were clipped.
    pub clipped: usize,
}

/// Resolves each region's pixels (rect union or mask colour), leaving out clipped pixels.
pub fn region_pixels(spec: &FitSpec, photo: &Photo) -> Result<Vec<RegionPixels>, SpecError> {
    spec.check_against(photo)?;
    let (w, h) = (photo.width, photo.height);
    let mut out = Vec::new();
    let mut masks: Vec<(PathBuf, image::RgbImage)> = Vec::new();
    for (i, r) in spec.regions.iter().enumerate() {
        let label = format!("regions[{i}] (\"{}\")", r.name);
        let mut sel = vec![false; w * h];
        match &r.area {
            Area::Rects(rs) => {
                for q in rs {
                    for y in q[1]..q[1] + q[3] {
                        for x in q[0]..q[0] + q[2] {
                            sel[y * w + x] = true;
                        }
                    }
                }
            }
            Area::Mask { path, color } => {
                if !masks.iter().any(|(p, _)| p == path) {
                    let m = image::open(path).map_err(|e| {
                        SpecError(format!(
                            "{label}: key `mask`: cannot read {}: {e}",
                            path.display()
                        ))
                    })?;
                    masks.push((path.clone(), m.to_rgb8()));
                }
                let m = &masks
                    .iter()
                    .find(|(p, _)| p == path)
                    .expect("just inserted")
                    .1;
                if m.width() as usize != w || m.height() as usize != h {
                    return err(format!(
                        "{label}: mask {} is {}x{}, the photo is {w}x{h}",
                        path.display(),
                        m.width(),
                        m.height()
                    ));
                }
                for (x, y, p) in m.enumerate_pixels() {
                    if p.0 == *color {
                        sel[y as usize * w + x as usize] = true;
                    }
                }
            }
        }
        let mut pixels = Vec::new();
        let mut clipped = 0;
        for (k, &s) in sel.iter().enumerate() {
            if s {
                if photo.is_clipped(k) {
                    clipped += 1;
                } else {
                    pixels.push(k as u32);
                }
            }
        }
        if pixels.is_empty() && clipped == 0 {
            let what = match &r.area {
                Area::Mask { path, color } => format!(
                    "mask {} has no pixel of colour #{:02x}{:02x}{:02x}",
                    path.display(),
                    color[0],
                    color[1],
                    color[2]
                ),
                Area::Rects(_) => "the rects cover no pixel".to_string(),
            };
            return err(format!("{label}: empty region: {what}"));
        }
        if pixels.is_empty() {
            return err(format!(
                "{label}: every one of its {clipped} pixels is clipped"
            ));
        }
        out.push(RegionPixels { pixels, clipped });
    }
    Ok(out)
}
