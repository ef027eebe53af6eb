//! Image files: linear RGB inside, linear f32 OpenEXR or 8-bit sRGB PNG at the file edge.
//!
//! Values are clamped to [0, 1] only when encoding 8-bit PNG (EXR keeps the full range).
//! Every file is written atomically: encoded to a temporary file beside the target ([`crate::atomic_file`]), then renamed, so
//! a reader never sees half a file and a failed render leaves the old file in place.
use crate::error::ImageError;
use image::{ImageFormat, Rgb, Rgb32FImage, RgbImage};
use std::path::{Path, PathBuf};

/// A linear RGB image, row-major from the top-left pixel.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<[f64; 3]>,
}

impl Image {
    pub fn new(width: u32, height: u32) -> Image {
        Image {
            width,
            height,
            pixels: vec![[0.0; 3]; width as usize * height as usize],
        }
    }

    pub fn get(&self, x: u32, y: u32) -> [f64; 3] {
        self.pixels[y as usize * self.width as usize + x as usize]
    }

    /// Mean linear RGB over the pixel rectangle [x0, x1) x [y0, y1) (clipped to the image).
    pub fn mean_rect(&self, x0: u32, y0: u32, x1: u32, y1: u32) -> [f64; 3] {
        let (x1, y1) = (x1.min(self.width), y1.min(self.height));
        let mut s = [0.0; 3];
        let mut n = 0usize;
        for y in y0..y1 {
            for x in x0..x1 {
                let p = self.get(x, y);
                for c in 0..3 {
                    s[c] += p[c];
                }
                n += 1;
            }
        }
        if n > 0 {
            s.iter_mut().for_each(|v| *v /= n as f64);
        }
        s
    }
}

/// The sRGB transfer function (IEC 61966-2-1): linear [0, 1] -> encoded [0, 1].
pub fn srgb_encode(l: f64) -> f64 {
    if l <= 0.003_130_8 {
        12.92 * l
    } else {
        1.055 * l.powf(1.0 / 2.4) - 0.055
    }
}

/// Inverse of [`srgb_encode`].
pub fn srgb_decode(e: f64) -> f64 {
    if e <= 0.040_45 {
        e / 12.92
    } else {
        ((e + 0.055) / 1.055).powf(2.4)
    }
}

/// Linear value -> 8-bit sRGB code; the clamp to [0, 1] is the 8-bit file's range.
pub fn to_srgb8(l: f64) -> u8 {
    let l = if l.is_nan() { 0.0 } else { l.clamp(0.0, 1.0) };
    (srgb_encode(l) * 255.0 + 0.5).floor().min(255.0) as u8
}

/// The file kinds the renderer writes, from the extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FileKind {
    Png,
    Exr,
}

impl FileKind {
    /// The kind of an output name; [`ImageError::UnknownKind`] for any other extension.
    pub fn of(path: &Path) -> Result<FileKind, ImageError> {
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase())
            .as_deref()
        {
            Some("png") => Ok(FileKind::Png),
            Some("exr") => Ok(FileKind::Exr),
            _ => Err(ImageError::UnknownKind {
                path: path.to_path_buf(),
            }),
        }
    }
}

/// Encodes with `save` into a temporary file beside NAME, then renames it over NAME
/// ([`crate::atomic_file`]).
fn atomic(
    path: &Path,
    save: impl FnOnce(&Path) -> Result<(), image::ImageError>,
) -> Result<(), ImageError> {
    Ok(crate::atomic_file::replace_with(path, save)?)
}

/// Writes `img` as linear f32 EXR or 8-bit sRGB PNG, chosen by the extension.
pub fn write_image(path: &Path, img: &Image) -> Result<(), ImageError> {
    match FileKind::of(path)? {
        FileKind::Exr => {
            let buf = Rgb32FImage::from_fn(img.width, img.height, |x, y| {
                let p = img.get(x, y);
                Rgb([p[0] as f32, p[1] as f32, p[2] as f32])
            });
            atomic(path, |t| buf.save_with_format(t, ImageFormat::OpenExr))
        }
        FileKind::Png => {
            let buf = RgbImage::from_fn(img.width, img.height, |x, y| {
                let p = img.get(x, y);
                Rgb([to_srgb8(p[0]), to_srgb8(p[1]), to_srgb8(p[2])])
            });
            atomic(path, |t| buf.save_with_format(t, ImageFormat::Png))
        }
    }
}

/// Writes an 8-bit RGB image given as sRGB-encoded codes (e.g. a colour-coded region mask).
pub fn write_png_codes(
    path: &Path,
    width: u32,
    height: u32,
    codes: &[[u8; 3]],
) -> Result<(), ImageError> {
    let buf = RgbImage::from_fn(width, height, |x, y| {
        Rgb(codes[y as usize * width as usize + x as usize])
    });
    atomic(path, |t| buf.save_with_format(t, ImageFormat::Png))
}

/// Reads an image as linear RGB: EXR (and other float formats) as stored, 8/16-bit files
/// through the sRGB curve.
pub fn read_linear(path: &Path) -> Result<Image, ImageError> {
    let dynimg = image::open(path).map_err(|error| ImageError::Read {
        path: path.to_path_buf(),
        error,
    })?;
    let float = matches!(
        dynimg,
        image::DynamicImage::ImageRgb32F(_) | image::DynamicImage::ImageRgba32F(_)
    );
    let rgb = dynimg.to_rgb32f();
    let (w, h) = rgb.dimensions();
    let pixels = rgb
        .pixels()
        .map(|p| {
            let c = |v: f32| {
                if float {
                    v as f64
                } else {
                    srgb_decode(v as f64)
                }
            };
            [c(p[0]), c(p[1]), c(p[2])]
        })
        .collect();
    Ok(Image {
        width: w,
        height: h,
        pixels,
    })
}

/// CIEDE2000 colour difference (Delta E00) of two linear sRGB colours, through CIELAB with the
/// D65 white (palette's Ciede2000). Linear values are taken as they are (1.0 = diffuse white), so
/// the difference depends on the exposure of the images compared.
pub fn delta_e00(a: [f64; 3], b: [f64; 3]) -> f64 {
    use palette::color_difference::Ciede2000;
    use palette::{IntoColor, Lab, LinSrgb};
    let lab = |c: [f64; 3]| -> Lab<palette::white_point::D65, f64> {
        LinSrgb::new(c[0], c[1], c[2]).into_color()
    };
    lab(a).difference(lab(b))
}

/// Path of an AOV beside the main output: OUT.png -> OUT.NAME.EXT.
pub fn aov_path(out: &Path, name: &str, ext: &str) -> PathBuf {
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    out.with_file_name(format!("{stem}.{name}.{ext}"))
}

/// Differences of two images over the pixels where a mask is true (see [`masked_delta_e00`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MaskedDeltaE {
    /// Mean of the per-pixel Delta E00.
    pub mean: f64,
    /// Root mean square of the per-pixel Delta E00.
    pub rms: f64,
    /// Delta E00 of the two images' mean linear colours.
    pub of_mean: f64,
    /// Pixels compared.
    pub pixels: usize,
}

/// Per-pixel and mean-colour Delta E00 ([`delta_e00`]) of `a` against `b` over the pixels
/// where `mask` is true (the benches' and diagnostics' one error measure). An error when the
/// images and the mask differ in size; all zeros when the mask is empty.
pub fn masked_delta_e00(a: &Image, b: &Image, mask: &[bool]) -> Result<MaskedDeltaE, ImageError> {
    if (a.width, a.height) != (b.width, b.height)
        || mask.len() != a.pixels.len()
        || a.pixels.len() != b.pixels.len()
    {
        return Err(ImageError::SizeMismatch {
            a: (a.width, a.height),
            b: (b.width, b.height),
            mask: mask.len(),
        });
    }
    let (mut s, mut s2, mut n) = (0.0, 0.0, 0usize);
    let (mut ma, mut mb) = ([0.0; 3], [0.0; 3]);
    for ((pa, pb), _) in a.pixels.iter().zip(&b.pixels).zip(mask).filter(|(_, &m)| m) {
        let e = delta_e00(*pa, *pb);
        s += e;
        s2 += e * e;
        n += 1;
        for c in 0..3 {
            ma[c] += pa[c];
            mb[c] += pb[c];
        }
    }
    if n == 0 {
        return Ok(MaskedDeltaE {
            mean: 0.0,
            rms: 0.0,
            of_mean: 0.0,
            pixels: 0,
        });
    }
    let k = n as f64;
    Ok(MaskedDeltaE {
        mean: s / k,
        rms: (s2 / k).sqrt(),
        of_mean: delta_e00(ma.map(|v| v / k), mb.map(|v| v / k)),
        pixels: n,
    })
}

#[cfg(test)]
mod tests {

    #[test]
    fn masked_delta_e00_averages_only_the_masked_pixels() {
        let mut a = Image::new(2, 2);
        a.pixels = vec![
            [0.2, 0.2, 0.2],
            [0.5, 0.1, 0.1],
            [0.3, 0.3, 0.3],
            [0.9, 0.9, 0.9],
        ];
        let mut b = a.clone();
        b.pixels[1] = [0.1, 0.5, 0.1];
        b.pixels[3] = [0.0, 0.0, 0.0];
        let e = delta_e00(a.pixels[1], b.pixels[1]);
        assert!(e > 10.0);
        // Pixel 3 differs hugely but is masked out; pixel 1 is one of three compared.
        let d = masked_delta_e00(&a, &b, &[true, true, true, false]).unwrap();
        assert_eq!(d.pixels, 3);
        assert!(
            (d.mean - e / 3.0).abs() < 1e-12 && (d.rms - e / 3f64.sqrt()).abs() < 1e-12,
            "{d:?}"
        );
        assert!(d.of_mean > 0.0 && d.of_mean < e, "{d:?}");
        assert_eq!(masked_delta_e00(&a, &a, &[true; 4]).unwrap().mean, 0.0);
        assert_eq!(masked_delta_e00(&a, &b, &[false; 4]).unwrap().pixels, 0);
        let e = masked_delta_e00(&a, &b, &[true; 3]).unwrap_err();
        assert!(
            e.is_input() && e.to_string().contains("sizes differ"),
            "{e}"
        );
    }
    use super::*;

    #[test]
    fn srgb_curve_round_trips_and_hits_known_points() {
        for i in 0..=100 {
            let l = i as f64 / 100.0;
            assert!((srgb_decode(srgb_encode(l)) - l).abs() < 1e-12);
        }
        // 18% grey encodes to about 118/255; 0.5 encodes to about 188/255.
        assert_eq!(to_srgb8(0.18), 118);
        assert_eq!(to_srgb8(0.5), 188);
        assert_eq!(to_srgb8(2.0), 255);
        assert_eq!(to_srgb8(-1.0), 0);
    }

    #[test]
    fn delta_e00_is_zero_for_equal_colours_and_grows_with_difference() {
        let c = [0.2, 0.1, 0.05];
        assert!(delta_e00(c, c).abs() < 1e-9);
        let d1 = delta_e00(c, [0.21, 0.1, 0.05]);
        let d2 = delta_e00(c, [0.24, 0.1, 0.05]);
        assert!(d1 > 0.0 && d2 > d1, "{d1} {d2}");
        // Black against diffuse white is L* 0 against 100.
        assert!((delta_e00([0.0; 3], [1.0; 3]) - 100.0).abs() < 0.5);
        assert!((delta_e00(c, [0.3, 0.2, 0.1]) - delta_e00([0.3, 0.2, 0.1], c)).abs() < 1e-9);
    }

    #[test]
    fn exr_and_png_round_trip() {
        let dir = std::env::temp_dir().join(format!("melanin_imgio_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut img = Image::new(5, 3);
        for (i, p) in img.pixels.iter_mut().enumerate() {
            *p = [i as f64 * 0.05, 0.25, 1.5];
        }
        let exr = dir.join("a.exr");
        write_image(&exr, &img).unwrap();
        let back = read_linear(&exr).unwrap();
        assert_eq!((back.width, back.height), (5, 3));
        for (a, b) in img.pixels.iter().zip(&back.pixels) {
            for c in 0..3 {
                assert!((a[c] - b[c]).abs() < 1e-6, "{a:?} {b:?}");
            }
        }
        let png = dir.join("a.png");
        write_image(&png, &img).unwrap();
        let back = read_linear(&png).unwrap();
        for (a, b) in img.pixels.iter().zip(&back.pixels) {
            for c in 0..3 {
                // 8-bit quantisation; the over-range 1.5 clamps to 1.
                assert!((a[c].min(1.0) - b[c]).abs() < 0.01, "{a:?} {b:?}");
            }
        }
        let leftovers: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .filter(|e| {
                e.as_ref()
                    .unwrap()
                    .file_name()
                    .to_string_lossy()
                    .ends_with(".tmp")
            })
            .collect();
        assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
        let e = write_image(&dir.join("a.jpg"), &img).unwrap_err();
        assert!(e.is_input() && e.to_string().contains(".png"), "{e}");
        assert_eq!(aov_path(&png, "t", "exr"), dir.join("a.t.exr"));
        std::fs::remove_dir_all(&dir).ok();
    }
}
