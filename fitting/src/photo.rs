//! Photo ingest: PNG, JPEG (EXIF orientation applied), TIFF and OpenEXR, decoded to linear RGB.
//!
//! By default integer files (8 and 16 bit) are taken as sRGB-encoded and linearised with the
//! exact sRGB curve (IEC 61966-2-1), and float files (EXR, float TIFF) as linear,
//! scene-referred. [`Decode`] overrides that (the spec's `photo_encoding`): sRGB or linear for
//! any file, or the stored codes themselves, to be linearised by a camera response fitted to a
//! chart in the photo ([`Photo::apply_response`]).
//! Clipped pixels carry no information about the colour of the hair (a channel at the top of the
//! range could have been any brighter value), so they are marked and left out of the fit, and
//! counted so the report can say how many were lost.
use crate::error::OutputError;
use crate::response::Response;
use image::{DynamicImage, ImageDecoder, ImageReader};
use std::path::Path;

/// A linear-RGB photo, row-major, pixel (x right, y down), origin top-left.
#[derive(Clone, Debug)]
pub struct Photo {
    pub width: usize,
    pub height: usize,
    /// Linear RGB per pixel (by default: for a float file the values as stored, for an integer
    /// file the sRGB-decoded value in [0, 1]; see [`Transfer`]).
    pub rgb: Vec<[f32; 3]>,
    /// Per pixel, the channels that are clipped, bit c for channel c (integer: a code within
    /// [`CLIP_MARGIN_CODES`] of the maximum; float: NaN or infinite). A pixel with any channel
    /// clipped is left out of fits ([`Photo::is_clipped`]); a chart patch is judged per channel.
    pub clipped: Vec<u8>,
    /// How the file stored its values, for the report.
    pub encoding: Encoding,
    /// How the stored values became `rgb`.
    pub transfer: Transfer,
}

/// How a photo file stored its values.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Encoding {
    /// 8-bit integers.
    Int8,
    /// 16-bit integers.
    Int16,
    /// Floats (EXR, float TIFF).
    Float,
}

/// How to decode the stored values (the spec's `photo_encoding`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Decode {
    /// sRGB-encoded (the default for integer files).
    Srgb,
    /// Linear (the default for float files): integer codes over their maximum, floats as stored.
    Linear,
    /// The codes as stored (integers over their maximum, floats as stored), not yet linear.
    Code,
}

/// How the stored values became the photo's `rgb`.
#[derive(Clone, Debug, PartialEq)]
pub enum Transfer {
    /// Through the sRGB curve.
    Srgb,
    /// Taken as linear.
    Linear,
    /// Codes as stored, not yet linear ([`Decode::Code`]).
    Code,
    /// Through a fitted camera response (in its units: green albedo 1 of the chart reads 1).
    Response(Response),
}

/// Integer codes within this many 8-bit steps of the maximum count as clipped: JPEG ringing and
/// in-camera tone curves put saturated pixels at 253-255 rather than exactly 255.
pub const CLIP_MARGIN_CODES: f64 = 1.0;

/// Errors of photo ingest; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum PhotoError {
    #[error("cannot read photo {path}: {msg}")]
    Read { path: String, msg: String },
    #[error("photo {path}: {msg}")]
    Format { path: String, msg: String },
}

/// Why a decoded image cannot be a photo ([`Photo::from_dynamic`]); [`Photo::open`] gives it
/// as [`PhotoError::Format`], with the file.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The image has no pixels.
    #[error("the image is empty (0 pixels)")]
    Empty,
    /// A pixel layout the fitter does not read (8/16-bit grey or RGB, with or without alpha,
    /// and 32-bit float RGB are read).
    #[error("unsupported pixel format {0:?}")]
    Unsupported(image::ColorType),
}

/// Exact sRGB decoding of one encoded value in [0, 1] to linear (IEC 61966-2-1; the render
/// crate's curve).
pub fn srgb_to_linear(c: f64) -> f64 {
    melanin_render::image_io::srgb_decode(c)
}

/// Exact sRGB encoding of a linear value (clamped to [0, 1]: the encoded file cannot hold more).
pub fn linear_to_srgb(l: f64) -> f64 {
    melanin_render::image_io::srgb_encode(if l.is_finite() {
        l.clamp(0.0, 1.0)
    } else {
        0.0
    })
}

impl Photo {
    /// A photo from linear values (tests and synthetic inputs). Non-finite values are clipped.
    pub fn from_linear(width: usize, height: usize, rgb: Vec<[f32; 3]>) -> Photo {
        assert_eq!(
            rgb.len(),
            width * height,
            "Photo::from_linear: size mismatch"
        );
        let clipped = rgb
            .iter()
            .map(|p| channel_mask(p.map(|v| !v.is_finite())))
            .collect();
        Photo {
            width,
            height,
            rgb,
            clipped,
            encoding: Encoding::Float,
            transfer: Transfer::Linear,
        }
    }

    /// Reads PNG, JPEG, TIFF or EXR (format from the content, not the extension), applying the
    /// EXIF orientation (`image::open` does not, so this decodes through `into_decoder`).
    pub fn open(path: &Path) -> Result<Photo, PhotoError> {
        Photo::open_as(path, None)
    }

    /// [`Photo::open`] with a decoding (None: the default of the file's kind).
    pub fn open_as(path: &Path, decode: Option<Decode>) -> Result<Photo, PhotoError> {
        let p = path.display().to_string();
        let rerr = |msg: String| PhotoError::Read {
            path: p.clone(),
            msg,
        };
        let reader = ImageReader::open(path)
            .map_err(|e| rerr(e.to_string()))?
            .with_guessed_format()
            .map_err(|e| rerr(e.to_string()))?;
        let mut decoder = reader.into_decoder().map_err(|e| rerr(e.to_string()))?;
        // A missing or unreadable EXIF block means "as stored".
        let orientation = decoder
            .orientation()
            .unwrap_or(image::metadata::Orientation::NoTransforms);
        let mut img = DynamicImage::from_decoder(decoder).map_err(|e| rerr(e.to_string()))?;
        img.apply_orientation(orientation);
        Photo::from_dynamic_as(&img, decode).map_err(|e| PhotoError::Format {
            path: p,
            msg: e.to_string(),
        })
    }

    /// Converts a decoded image: integer formats through the sRGB curve, floats as linear.
    pub fn from_dynamic(img: &DynamicImage) -> Result<Photo, DecodeError> {
        Photo::from_dynamic_as(img, None)
    }

    /// [`Photo::from_dynamic`] with a decoding (None: the default of the image's kind).
    pub fn from_dynamic_as(
        img: &DynamicImage,
        decode: Option<Decode>,
    ) -> Result<Photo, DecodeError> {
        let (w, h) = (img.width() as usize, img.height() as usize);
        if w == 0 || h == 0 {
            return Err(DecodeError::Empty);
        }
        match img {
            DynamicImage::ImageLuma8(_)
            | DynamicImage::ImageLumaA8(_)
            | DynamicImage::ImageRgb8(_)
            | DynamicImage::ImageRgba8(_) => {
                let decode = decode.unwrap_or(Decode::Srgb);
                let lut: Vec<f32> = (0..256)
                    .map(|c| int_value(c as f64 / 255.0, decode))
                    .collect();
                let buf = img.to_rgb8();
                let limit = 255.0 - CLIP_MARGIN_CODES;
                let mut rgb = Vec::with_capacity(w * h);
                let mut clipped = Vec::with_capacity(w * h);
                for px in buf.pixels() {
                    rgb.push([
                        lut[px[0] as usize],
                        lut[px[1] as usize],
                        lut[px[2] as usize],
                    ]);
                    clipped.push(channel_mask(px.0.map(|c| c as f64 >= limit)));
                }
                Ok(Photo {
                    width: w,
                    height: h,
                    rgb,
                    clipped,
                    encoding: Encoding::Int8,
                    transfer: transfer_of(decode),
                })
            }
            DynamicImage::ImageLuma16(_)
            | DynamicImage::ImageLumaA16(_)
            | DynamicImage::ImageRgb16(_)
            | DynamicImage::ImageRgba16(_) => {
                let decode = decode.unwrap_or(Decode::Srgb);
                let lut: Vec<f32> = (0..65536)
                    .map(|c| int_value(c as f64 / 65535.0, decode))
                    .collect();
                let buf = img.to_rgb16();
                let limit = 65535.0 - CLIP_MARGIN_CODES * 257.0;
                let mut rgb = Vec::with_capacity(w * h);
                let mut clipped = Vec::with_capacity(w * h);
                for px in buf.pixels() {
                    rgb.push([
                        lut[px[0] as usize],
                        lut[px[1] as usize],
                        lut[px[2] as usize],
                    ]);
                    clipped.push(channel_mask(px.0.map(|c| c as f64 >= limit)));
                }
                Ok(Photo {
                    width: w,
                    height: h,
                    rgb,
                    clipped,
                    encoding: Encoding::Int16,
                    transfer: transfer_of(decode),
                })
            }
            DynamicImage::ImageRgb32F(_) | DynamicImage::ImageRgba32F(_) => {
                let buf = img.to_rgb32f();
                let decode = decode.unwrap_or(Decode::Linear);
                let rgb: Vec<[f32; 3]> = buf
                    .pixels()
                    .map(|p| match decode {
                        // Display-referred floats: the sRGB curve, its power law continued
                        // above 1 and negative values read as 0.
                        Decode::Srgb => p.0.map(|v| {
                            if v.is_finite() {
                                srgb_to_linear(v.max(0.0) as f64) as f32
                            } else {
                                v
                            }
                        }),
                        Decode::Linear | Decode::Code => p.0,
                    })
                    .collect();
                let mut ph = Photo::from_linear(w, h, rgb);
                ph.transfer = transfer_of(decode);
                Ok(ph)
            }
            other => Err(DecodeError::Unsupported(other.color())),
        }
    }

    /// Linearises a photo decoded to codes ([`Decode::Code`]) through a fitted camera response;
    /// the clipped marks stay those of the codes.
    pub fn apply_response(&mut self, response: Response) {
        for p in &mut self.rgb {
            *p = p.map(|v| response.linear(v as f64) as f32);
        }
        self.transfer = Transfer::Response(response);
    }

    /// The code (stored value in [0, 1]) a linear value of this photo came from, when the file
    /// has a code range: None for a float file taken as linear (its values have no top).
    pub fn code_of(&self, linear: f64) -> Option<f64> {
        match &self.transfer {
            Transfer::Srgb => Some(linear_to_srgb(linear)),
            Transfer::Linear => (self.encoding != Encoding::Float).then_some(linear),
            Transfer::Code => Some(linear),
            Transfer::Response(r) => Some(r.code(linear)),
        }
    }

    /// Linear RGB of pixel (x, y) as f64.
    #[inline]
    pub fn at(&self, x: usize, y: usize) -> [f64; 3] {
        let p = self.rgb[y * self.width + x];
        [p[0] as f64, p[1] as f64, p[2] as f64]
    }

    /// Whether pixel k (row-major index) has any channel clipped.
    #[inline]
    pub fn is_clipped(&self, k: usize) -> bool {
        self.clipped[k] != 0
    }

    /// Number of clipped pixels in the whole photo.
    pub fn clipped_count(&self) -> usize {
        self.clipped.iter().filter(|&&c| c != 0).count()
    }

    /// Mean linear RGB over a rectangle [x, y, w, h] (integer pixel bounds), skipping clipped
    /// pixels; also returns how many pixels were used and how many were clipped.
    pub fn rect_mean(&self, r: [usize; 4]) -> ([f64; 3], usize, usize) {
        let mut s = [0.0; 3];
        let (mut n, mut nc) = (0usize, 0usize);
        for y in r[1]..(r[1] + r[3]).min(self.height) {
            for x in r[0]..(r[0] + r[2]).min(self.width) {
                if self.is_clipped(y * self.width + x) {
                    nc += 1;
                    continue;
                }
                let p = self.at(x, y);
                for c in 0..3 {
                    s[c] += p[c];
                }
                n += 1;
            }
        }
        if n > 0 {
            for v in &mut s {
                *v /= n as f64;
            }
        }
        (s, n, nc)
    }

    /// Per channel over a rectangle [x, y, w, h]: the mean of the pixels whose value in that
    /// channel is not clipped, how many those are, and how many are clipped in it (a pixel
    /// clipped in red still tells its green).
    pub fn rect_channel_means(&self, r: [usize; 4]) -> ChannelMeans {
        let mut m = ChannelMeans::default();
        for y in r[1]..(r[1] + r[3]).min(self.height) {
            for x in r[0]..(r[0] + r[2]).min(self.width) {
                let k = y * self.width + x;
                for (c, v) in self.at(x, y).into_iter().enumerate() {
                    if self.clipped[k] & (1 << c) != 0 {
                        m.clipped[c] += 1;
                    } else {
                        m.mean[c] += v;
                        m.pixels[c] += 1;
                    }
                }
            }
        }
        for c in 0..3 {
            if m.pixels[c] > 0 {
                m.mean[c] /= m.pixels[c] as f64;
            }
        }
        m
    }
}

/// Per-channel means of a rectangle ([`Photo::rect_channel_means`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ChannelMeans {
    pub mean: [f64; 3],
    pub pixels: [usize; 3],
    pub clipped: [usize; 3],
}

/// The clip bitmask of a pixel's three channel flags (bit c for channel c).
fn channel_mask(flags: [bool; 3]) -> u8 {
    flags
        .iter()
        .enumerate()
        .fold(0, |m, (c, &f)| m | ((f as u8) << c))
}

/// An integer code's value (code over the maximum, in [0, 1]) under a decoding.
fn int_value(v: f64, decode: Decode) -> f32 {
    match decode {
        Decode::Srgb => srgb_to_linear(v) as f32,
        Decode::Linear | Decode::Code => v as f32,
    }
}

fn transfer_of(decode: Decode) -> Transfer {
    match decode {
        Decode::Srgb => Transfer::Srgb,
        Decode::Linear => Transfer::Linear,
        Decode::Code => Transfer::Code,
    }
}

/// Writes linear RGB as an 8-bit sRGB PNG (atomically, see [`save_atomic`]).
pub fn save_srgb_png(
    path: &Path,
    width: usize,
    height: usize,
    rgb: &[[f64; 3]],
) -> Result<(), OutputError> {
    let mut buf = image::RgbImage::new(width as u32, height as u32);
    for (i, px) in buf.pixels_mut().enumerate() {
        let p = rgb[i];
        *px = image::Rgb([0, 1, 2].map(|c| (linear_to_srgb(p[c]) * 255.0).round() as u8));
    }
    save_atomic(path, &DynamicImage::ImageRgb8(buf), image::ImageFormat::Png)
}

/// Saves an image atomically (a temporary file beside it, then rename:
/// [`melanin_render::atomic_file`]) in the given format.
pub fn save_atomic(
    path: &Path,
    img: &DynamicImage,
    fmt: image::ImageFormat,
) -> Result<(), OutputError> {
    Ok(melanin_render::atomic_file::replace_with(path, |tmp| {
        img.save_with_format(tmp, fmt)
    })?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_round_trip_and_known_values() {
        // 0.5 encoded is 0.21404 linear (hand value of the IEC curve); the curve is continuous
        // at the knee and the two directions invert each other.
        assert!((srgb_to_linear(0.5) - 0.214041).abs() < 1e-6);
        assert!((srgb_to_linear(0.04045) - 0.04045 / 12.92).abs() < 1e-12);
        for i in 0..=100 {
            let c = i as f64 / 100.0;
            assert!((linear_to_srgb(srgb_to_linear(c)) - c).abs() < 1e-12);
        }
        // grey18 card of the Cycles data: 0.14992 linear encodes to code 108.
        assert_eq!((linear_to_srgb(0.14992) * 255.0).round() as u8, 108);
    }

    fn tmpdir(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("melanin_photo_{name}_{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn png8_is_linearised_and_clipping_counted() {
        let d = tmpdir("png8");
        let mut img = image::RgbImage::new(3, 1);
        img.put_pixel(0, 0, image::Rgb([128, 128, 128]));
        img.put_pixel(1, 0, image::Rgb([255, 10, 10]));
        img.put_pixel(2, 0, image::Rgb([0, 254, 0]));
        let p = d.join("a.png");
        img.save(&p).unwrap();
        let ph = Photo::open(&p).unwrap();
        assert_eq!(ph.encoding, Encoding::Int8);
        assert!((ph.at(0, 0)[0] - srgb_to_linear(128.0 / 255.0)).abs() < 1e-6);
        assert_eq!(ph.clipped, vec![0, 0b001, 0b010]);
        assert_eq!(ph.clipped_count(), 2);
        let (m, n, nc) = ph.rect_mean([0, 0, 3, 1]);
        assert_eq!((n, nc), (1, 2));
        assert!((m[1] - ph.at(0, 0)[1]).abs() < 1e-12);
    }

    #[test]
    fn png16_and_exr_and_tiff() {
        let d = tmpdir("fmts");
        let mut img16 = image::ImageBuffer::<image::Rgb<u16>, Vec<u16>>::new(2, 1);
        img16.put_pixel(0, 0, image::Rgb([32768, 0, 65535]));
        img16.put_pixel(1, 0, image::Rgb([1000, 2000, 3000]));
        let p = d.join("b.png");
        DynamicImage::ImageRgb16(img16.clone()).save(&p).unwrap();
        let ph = Photo::open(&p).unwrap();
        assert_eq!(ph.encoding, Encoding::Int16);
        assert!((ph.at(0, 0)[0] - srgb_to_linear(32768.0 / 65535.0)).abs() < 1e-6);
        assert_eq!(ph.clipped, vec![0b100, 0]);
        let t = d.join("b.tiff");
        DynamicImage::ImageRgb16(img16).save(&t).unwrap();
        let pt = Photo::open(&t).unwrap();
        assert!((pt.at(1, 0)[2] - ph.at(1, 0)[2]).abs() < 1e-7);

        let mut f = image::Rgb32FImage::new(2, 1);
        f.put_pixel(0, 0, image::Rgb([0.25, 3.5, 0.01]));
        f.put_pixel(1, 0, image::Rgb([f32::NAN, 0.1, 0.1]));
        let e = d.join("c.exr");
        DynamicImage::ImageRgb32F(f).save(&e).unwrap();
        let pe = Photo::open(&e).unwrap();
        assert_eq!(pe.encoding, Encoding::Float);
        // Float values are linear as stored, above 1 included.
        assert_eq!(pe.at(0, 0), [0.25, 3.5, 0.01f32 as f64]);
        assert_eq!(pe.clipped, vec![0, 0b001]);
    }

    #[test]
    fn decodings_override_the_default() {
        let d = tmpdir("decode");
        let mut img = image::RgbImage::new(2, 1);
        img.put_pixel(0, 0, image::Rgb([128, 51, 255]));
        img.put_pixel(1, 0, image::Rgb([0, 10, 200]));
        let p = d.join("d.png");
        img.save(&p).unwrap();
        let lin = Photo::open_as(&p, Some(Decode::Linear)).unwrap();
        assert_eq!(lin.transfer, Transfer::Linear);
        assert!((lin.at(0, 0)[0] - 128.0 / 255.0).abs() < 1e-6);
        assert_eq!(lin.code_of(0.25), Some(0.25));
        assert_eq!(lin.clipped, vec![0b100, 0]);
        let mut codes = Photo::open_as(&p, Some(Decode::Code)).unwrap();
        assert_eq!(codes.transfer, Transfer::Code);
        assert!((codes.at(1, 0)[2] - 200.0 / 255.0).abs() < 1e-6);
        // Through a response (here close to the square of the code): values and code_of
        // invert.
        let r = Response::through(&[0.1, 0.9], &[0.01, 0.81]);
        codes.apply_response(r.clone());
        assert!((codes.at(1, 0)[2] - r.linear(200.0 / 255.0)).abs() < 1e-6);
        assert!((codes.code_of(r.linear(0.5)).unwrap() - 0.5).abs() < 1e-9);
        assert_eq!(codes.clipped, vec![0b100, 0]);

        let mut f = image::Rgb32FImage::new(1, 1);
        f.put_pixel(0, 0, image::Rgb([0.5, 2.0, -0.1]));
        let e = d.join("d.exr");
        DynamicImage::ImageRgb32F(f).save(&e).unwrap();
        let pe = Photo::open_as(&e, Some(Decode::Srgb)).unwrap();
        assert!((pe.at(0, 0)[0] - srgb_to_linear(0.5)).abs() < 1e-6);
        assert!(pe.at(0, 0)[1] > 4.0 && pe.at(0, 0)[2] == 0.0);
        assert_eq!(Photo::open(&e).unwrap().code_of(0.5), None);
    }

    #[test]
    fn jpeg_exif_orientation_is_applied() {
        use image::ImageEncoder;
        let d = tmpdir("exif");
        // 2 x 1: left pixel white, right pixel black; EXIF orientation 6 = rotate 90 deg clockwise
        // to display, so the displayed image is 1 x 2 with white on top.
        let mut img = image::RgbImage::new(16, 8);
        for (x, _, p) in img.enumerate_pixels_mut() {
            *p = if x < 8 {
                image::Rgb([250, 250, 250])
            } else {
                image::Rgb([5, 5, 5])
            };
        }
        // Minimal big-endian TIFF block: one IFD entry, tag 0x0112 (Orientation), SHORT, 6.
        let exif: Vec<u8> = vec![
            b'M', b'M', 0, 42, 0, 0, 0, 8, 0, 1, 0x01, 0x12, 0, 3, 0, 0, 0, 1, 0, 6, 0, 0, 0, 0, 0,
            0,
        ];
        let p = d.join("o.jpg");
        let mut f = std::fs::File::create(&p).unwrap();
        let mut enc = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut f, 95);
        enc.set_exif_metadata(exif).unwrap();
        enc.write_image(img.as_raw(), 16, 8, image::ExtendedColorType::Rgb8)
            .unwrap();
        drop(f);
        let ph = Photo::open(&p).unwrap();
        assert_eq!((ph.width, ph.height), (8, 16));
        assert!(
            ph.at(4, 2)[0] > 0.8 && ph.at(4, 13)[0] < 0.05,
            "{:?} {:?}",
            ph.at(4, 2),
            ph.at(4, 13)
        );
    }

    #[test]
    fn unreadable_file_names_path() {
        let e = Photo::open(Path::new("/nonexistent/x.png"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/x.png"), "{e}");
        let d = tmpdir("bad");
        let p = d.join("junk.png");
        std::fs::write(&p, b"not an image").unwrap();
        let e = Photo::open(&p).unwrap_err().to_string();
        assert!(e.contains("junk.png"), "{e}");
    }
}
