//! Strand orientation in the image from the structure tensor of the luminance.
//!
//! Hair is a texture of thin parallel lines: the luminance changes fastest across the strands
//! and least along them. The structure tensor J = G_s * (grad I grad I^T) (gradients averaged
//! with a Gaussian window G_s) has its major eigenvector across the strands; the strand
//! direction is the minor eigenvector, and the coherence ((l1 - l2) / (l1 + l2)) in [0, 1] says
//! how line-like the neighbourhood is (1: perfectly parallel strands, 0: isotropic), a per-pixel
//! confidence. The tilt of the strands out of the image plane cannot be seen in a single image;
//! the pixel model treats it as a distribution (surrogate.rs).
use crate::photo::Photo;
use rayon::prelude::*;

/// Gaussian window of the tensor, px: a few strand widths, so that single strands and gaps
/// average out but curls of a few tens of pixels are still followed.
pub const DEFAULT_WINDOW_SIGMA: f64 = 2.5;

/// Orientation over a rectangle of the photo.
#[derive(Clone, Debug)]
pub struct OrientationField {
    /// The rectangle [x0, y0, w, h] (pixels) the field covers.
    pub rect: [usize; 4],
    /// Strand angle per pixel, radians in [0, pi), measured in the image from +x toward +y
    /// (image y points down), i.e. the direction (cos a, sin a) in pixel coordinates.
    pub angle: Vec<f32>,
    /// Coherence in [0, 1] per pixel.
    pub coherence: Vec<f32>,
}

impl OrientationField {
    /// Angle and coherence at photo pixel (x, y), which must lie in `rect`.
    #[inline]
    pub fn at(&self, x: usize, y: usize) -> (f64, f64) {
        let i = (y - self.rect[1]) * self.rect[2] + (x - self.rect[0]);
        (self.angle[i] as f64, self.coherence[i] as f64)
    }
}

/// A normalised 1-D Gaussian kernel of standard deviation `sigma` px, radius ceil(3 sigma).
fn gaussian_kernel(sigma: f64) -> Vec<f64> {
    let r = (3.0 * sigma).ceil().max(1.0) as i64;
    let k: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let s: f64 = k.iter().sum();
    k.into_iter().map(|v| v / s).collect()
}

/// Separable Gaussian blur of a w x h field, edges clamped.
fn blur(data: &[f64], w: usize, h: usize, kernel: &[f64]) -> Vec<f64> {
    let r = (kernel.len() / 2) as i64;
    let mut tmp = vec![0.0; w * h];
    tmp.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, out) in row.iter_mut().enumerate() {
            let mut s = 0.0;
            for (k, kv) in kernel.iter().enumerate() {
                let xx = (x as i64 + k as i64 - r).clamp(0, w as i64 - 1) as usize;
                s += kv * data[y * w + xx];
            }
            *out = s;
        }
    });
    let mut out = vec![0.0; w * h];
    out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, o) in row.iter_mut().enumerate() {
            let mut s = 0.0;
            for (k, kv) in kernel.iter().enumerate() {
                let yy = (y as i64 + k as i64 - r).clamp(0, h as i64 - 1) as usize;
                s += kv * tmp[yy * w + x];
            }
            *o = s;
        }
    });
    out
}

/// Structure-tensor orientation over `rect` = [x0, y0, w, h] of the photo, with Gaussian window
/// `sigma` px. Gradients are taken of sqrt(luminance) so that the dark gaps and the bright sheen
/// of dark hair weigh alike (orientation does not depend on the scale of the signal, but it does
/// on which edges dominate). The rectangle is read with a margin so the window sees real
/// neighbours at its edges.
pub fn structure_tensor(photo: &Photo, rect: [usize; 4], sigma: f64) -> OrientationField {
    let kernel = gaussian_kernel(sigma);
    let m = kernel.len() / 2 + 2;
    let x0 = rect[0].saturating_sub(m);
    let y0 = rect[1].saturating_sub(m);
    let x1 = (rect[0] + rect[2] + m).min(photo.width);
    let y1 = (rect[1] + rect[3] + m).min(photo.height);
    let (w, h) = (x1 - x0, y1 - y0);
    let mut lum = vec![0.0; w * h];
    lum.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, out) in row.iter_mut().enumerate() {
            let p = photo.rgb[(y0 + y) * photo.width + x0 + x];
            let l = 0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64;
            // Non-finite (clipped float) pixels contribute no edge.
            *out = if l.is_finite() {
                l.max(0.0).sqrt()
            } else {
                0.0
            };
        }
    });
    // Scharr derivative (3x3): a better rotational symmetry than Sobel, so angles between the
    // axes are not biased.
    let at = |x: i64, y: i64| {
        lum[(y.clamp(0, h as i64 - 1) as usize) * w + x.clamp(0, w as i64 - 1) as usize]
    };
    let mut jxx = vec![0.0; w * h];
    let mut jxy = vec![0.0; w * h];
    let mut jyy = vec![0.0; w * h];
    // Rows are independent: one task per row.
    jxx.par_chunks_mut(w)
        .zip(jxy.par_chunks_mut(w))
        .zip(jyy.par_chunks_mut(w))
        .enumerate()
        .for_each(|(y, ((rxx, rxy), ryy))| {
            let y = y as i64;
            for x in 0..w as i64 {
                let gx = (3.0 * (at(x + 1, y - 1) - at(x - 1, y - 1))
                    + 10.0 * (at(x + 1, y) - at(x - 1, y))
                    + 3.0 * (at(x + 1, y + 1) - at(x - 1, y + 1)))
                    / 32.0;
                let gy = (3.0 * (at(x - 1, y + 1) - at(x - 1, y - 1))
                    + 10.0 * (at(x, y + 1) - at(x, y - 1))
                    + 3.0 * (at(x + 1, y + 1) - at(x + 1, y - 1)))
                    / 32.0;
                let i = x as usize;
                rxx[i] = gx * gx;
                rxy[i] = gx * gy;
                ryy[i] = gy * gy;
            }
        });
    let (jxx, jxy, jyy) = (
        blur(&jxx, w, h, &kernel),
        blur(&jxy, w, h, &kernel),
        blur(&jyy, w, h, &kernel),
    );
    let n = rect[2] * rect[3];
    let mut angle = vec![0f32; n];
    let mut coherence = vec![0f32; n];
    angle
        .par_chunks_mut(rect[2])
        .zip(coherence.par_chunks_mut(rect[2]))
        .enumerate()
        .for_each(|(yy, (ra, rc))| {
            for xx in 0..rect[2] {
                let i = (rect[1] + yy - y0) * w + (rect[0] + xx - x0);
                let (a, c) = tensor_orientation(jxx[i], jxy[i], jyy[i]);
                ra[xx] = a as f32;
                rc[xx] = c as f32;
            }
        });
    OrientationField {
        rect,
        angle,
        coherence,
    }
}

/// Strand angle in [0, pi) (the minor eigenvector of [[jxx, jxy], [jxy, jyy]]) and coherence.
pub fn tensor_orientation(jxx: f64, jxy: f64, jyy: f64) -> (f64, f64) {
    let tr = jxx + jyy;
    if tr.is_nan() || tr <= 1e-30 {
        return (0.0, 0.0);
    }
    // Major eigenvector angle (across the strands); the strand runs at +90 degrees to it.
    let across = 0.5 * (2.0 * jxy).atan2(jxx - jyy);
    let mut a = across + std::f64::consts::FRAC_PI_2;
    a = a.rem_euclid(std::f64::consts::PI);
    let coh = ((jxx - jyy).powi(2) + 4.0 * jxy * jxy).sqrt() / tr;
    (a, coh.clamp(0.0, 1.0))
}

/// The dominant orientation of a set of pixels: the angle of the summed tensor, as a doubled-
/// angle circular mean weighted by coherence. Returns (angle in [0, pi), mean resultant length).
pub fn dominant_angle(samples: impl Iterator<Item = (f64, f64)>) -> (f64, f64) {
    let (mut c, mut s, mut wsum) = (0.0, 0.0, 0.0);
    for (a, w) in samples {
        c += w * (2.0 * a).cos();
        s += w * (2.0 * a).sin();
        wsum += w;
    }
    if wsum <= 0.0 {
        return (std::f64::consts::FRAC_PI_2, 0.0);
    }
    (
        (0.5 * s.atan2(c)).rem_euclid(std::f64::consts::PI),
        (c * c + s * s).sqrt() / wsum,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Sinusoidal stripes along direction `a` (image coordinates), period 4 px.
    fn stripes(a: f64, w: usize, h: usize) -> Photo {
        let (dx, dy) = (a.cos(), a.sin());
        let mut rgb = Vec::new();
        for y in 0..h {
            for x in 0..w {
                // Distance across the strands.
                let d = -(x as f64) * dy + y as f64 * dx;
                let v = 0.2 + 0.15 * (d * std::f64::consts::TAU / 4.0).sin();
                rgb.push([v as f32, (0.8 * v) as f32, (0.6 * v) as f32]);
            }
        }
        Photo::from_linear(w, h, rgb)
    }

    #[test]
    fn recovers_stripe_angle_with_high_coherence() {
        for deg in [0.0f64, 20.0, 45.0, 90.0, 130.0, 170.0] {
            let a = deg.to_radians();
            let ph = stripes(a, 48, 48);
            let f = structure_tensor(&ph, [8, 8, 32, 32], DEFAULT_WINDOW_SIGMA);
            let (fa, coh) = f.at(24, 24);
            let mut diff = (fa - a).rem_euclid(std::f64::consts::PI);
            if diff > std::f64::consts::FRAC_PI_2 {
                diff -= std::f64::consts::PI;
            }
            assert!(
                diff.abs() < 1.5f64.to_radians(),
                "{deg}: got {}",
                fa.to_degrees()
            );
            assert!(coh > 0.9, "{deg}: coherence {coh}");
        }
    }

    #[test]
    fn isotropic_texture_has_low_coherence() {
        // A checkerboard-free isotropic pattern: a radially symmetric ring texture sampled
        // around its centre has every orientation in the window... use hashed noise instead.
        let (w, h) = (40, 40);
        let mut rgb = Vec::new();
        let mut s: u64 = 12345;
        for _ in 0..w * h {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let v = ((s >> 33) as f64 / (1u64 << 31) as f64) * 0.5;
            rgb.push([v as f32; 3]);
        }
        let ph = Photo::from_linear(w, h, rgb);
        let f = structure_tensor(&ph, [5, 5, 30, 30], 4.0);
        let mean: f64 =
            f.coherence.iter().map(|&c| c as f64).sum::<f64>() / f.coherence.len() as f64;
        assert!(mean < 0.35, "mean coherence of noise {mean}");
    }

    #[test]
    fn dominant_angle_wraps_around_pi() {
        // 5 deg and 175 deg average to 0 (mod pi), not 90.
        let (a, r) =
            dominant_angle([(5f64.to_radians(), 1.0), (175f64.to_radians(), 1.0)].into_iter());
        let d = a.min(std::f64::consts::PI - a);
        assert!(d < 1e-9, "{}", a.to_degrees());
        assert!(r > 0.98);
    }
}
