//! The camera's response: a monotone curve from a display-referred pixel value (the code, in
//! [0, 1]) to linear light, fitted with per-channel gains to patches of known albedo.
//!
//! Model: a patch of linear albedo a_c (channel c) reads the code p_c with
//! `h(p_c) = G_c a_c`, where `h` is one curve shared by the three channels (the camera's or the
//! renderer's tone curve, applied per channel after the white balance) and `G_c` is the linear
//! value an albedo of 1 reads in channel c (exposure times white balance). `h` and `G` share
//! one scale; it is fixed by `G_green = 1`, so `h` is in units where green albedo 1 reads 1.
//!
//! `ln h` is piecewise linear in the logit of the code, `u = ln(p / (1 - p))` ([`abscissa`]),
//! over [`KNOTS`] knots spanning the codes of the usable samples (evenly spaced in the square
//! root of the code), with non-decreasing knot values (monotone), fitted by least squares in
//! `ln` (the residual is a relative error of the linear value, the same for dark and bright
//! patches) with a small penalty on the second differences of the knot values (it bends the
//! curve only where the samples ask for it, and fixes knots no sample reaches). The problem is
//! a quadratic in the knot values and the log gains with bounds on the increments, solved
//! exactly by projected coordinate descent.
//!
//! The logit is ln p for dark codes, so a power law (sRGB away from its toe, a gamma) is
//! straight there as in log-log; towards the top it stretches the last codes, where an S-shaped
//! curve's shoulder (Filmic, a camera's highlight roll-off) spreads a wide range of light over a
//! few codes: in log-log its slope d ln h / d ln p runs from about 1 to above 10 over a chart's
//! codes, which ten straight pieces follow only to a few percent, in the logit far less steeply.
//!
//! Outside the knots the curve continues straight in (u, ln h) with the slope of its end
//! segment: below, a power law `h ~ p^s` (display curves are close to one away from their toe
//! and shoulder; hair is often darker than a chart's black, so this end is used); above, a
//! curve that rises without bound as the code nears 1, as a shoulder does. A straight line
//! cannot fold back.

/// Knots of the curve over the codes of the usable samples.
pub const KNOTS: usize = 10;
/// Weight of the second-difference penalty per sample (in ln units): small enough that
/// samples pull the curve where they are, large enough to carry it over gaps between them.
pub const SMOOTHING: f64 = 0.002;
/// Samples whose codes differ by less than this, in the same channel, are not tested against
/// each other's order: 3 codes of 255 is JPEG noise and quantisation of a patch mean.
pub const ORDER_TOLERANCE: f64 = 3.0 / 255.0;
/// Two samples of one channel whose albedos differ by at least this factor must read codes in
/// the same order (within [`ORDER_TOLERANCE`]): the gain of a channel is one number, and the
/// response is monotone.
pub const ORDER_RATIO: f64 = 1.25;
/// The lowest code the curve is evaluated at: a code of 0 means "somewhere below half an 8-bit
/// step", and ln 0 is not a number.
pub const CODE_FLOOR: f64 = 0.5 / 255.0;

/// One patch in one channel: its code (display-referred, [0, 1]), its linear albedo, the
/// channel (0 red, 1 green, 2 blue), and the patch it came from (for messages).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    pub code: f64,
    pub albedo: f64,
    pub channel: usize,
    pub patch: usize,
}

/// A monotone camera response: `ln h` piecewise linear in the code's logit ([`abscissa`]),
/// straight beyond the end knots.
#[derive(Clone, Debug, PartialEq)]
pub struct Response {
    /// The abscissa (logit of the code) at each knot, increasing.
    pub knot_u: Vec<f64>,
    /// ln of the linear value at each knot, non-decreasing.
    pub ln_linear: Vec<f64>,
}

/// A fitted response with its gains and residual.
#[derive(Clone, Debug, PartialEq)]
pub struct ResponseFit {
    pub response: Response,
    /// Linear value of albedo 1 per channel in the response's units (green 1).
    pub gains: [f64; 3],
    /// Root mean square of the ln residuals of the samples used.
    pub rms_log: f64,
    /// Samples used.
    pub samples: usize,
}

/// Why samples cannot give a response.
#[derive(Clone, Debug, PartialEq)]
pub enum ResponseError {
    /// Fewer usable samples than needed (total, or in one channel).
    TooFew { usable: usize, needed: String },
    /// The usable codes span less than a factor [`MIN_CODE_SPAN`].
    TooNarrow { lo: f64, hi: f64 },
    /// In one channel a patch of clearly higher albedo reads a clearly lower code.
    NotMonotone {
        channel: usize,
        brighter: Sample,
        darker: Sample,
    },
}

/// The usable codes must span at least this factor (brightest / darkest) to shape a curve.
pub const MIN_CODE_SPAN: f64 = 3.0;

impl Response {
    /// The linear value of a code (in the units of the fit: green albedo 1 reads 1). Codes
    /// below [`CODE_FLOOR`] read as the floor; non-finite codes as 0.
    pub fn linear(&self, code: f64) -> f64 {
        if !code.is_finite() {
            return 0.0;
        }
        self.ln_linear_at(abscissa(code)).exp()
    }

    /// The inverse: the smallest code in [[`CODE_FLOOR`], 1] whose linear value reaches
    /// `linear` (1 when none does; the floor below its value). By bisection: the curve is
    /// non-decreasing but may be flat, so it has no closed inverse.
    #[allow(clippy::neg_cmp_op_on_partial_ord)] // `!(a > b)` is true for NaN too, on purpose
    pub fn code(&self, linear: f64) -> f64 {
        if !(linear > self.linear(CODE_FLOOR)) {
            return CODE_FLOOR;
        }
        if self.linear(1.0) < linear {
            return 1.0;
        }
        let (mut lo, mut hi) = (CODE_FLOOR, 1.0);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if self.linear(mid) >= linear {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        hi
    }

    /// A response through given knots: their codes (increasing, in (0, 1)) and linear values
    /// (positive, non-decreasing).
    pub fn through(codes: &[f64], linear: &[f64]) -> Response {
        Response {
            knot_u: codes.iter().map(|&p| abscissa(p)).collect(),
            ln_linear: linear.iter().map(|v| v.ln()).collect(),
        }
    }

    /// ln h at abscissa `u` (piecewise linear, straight beyond the ends).
    fn ln_linear_at(&self, u: f64) -> f64 {
        let (x, y) = (&self.knot_u, &self.ln_linear);
        let n = x.len();
        let j = interval(x, u);
        let s = (y[j + 1] - y[j]) / (x[j + 1] - x[j]);
        // Inside: linear interpolation; beyond the ends the end segment continues (j is
        // then 0 or n - 2).
        if u <= x[0] {
            y[0] + s * (u - x[0])
        } else if u >= x[n - 1] {
            y[n - 1] + s * (u - x[n - 1])
        } else {
            y[j] + s * (u - x[j])
        }
    }

    /// The codes the knots span (the range the chart covered).
    pub fn code_range(&self) -> [f64; 2] {
        [
            abscissa_inverse(self.knot_u[0]),
            abscissa_inverse(self.knot_u[self.knot_u.len() - 1]),
        ]
    }

    /// Slope d ln h / d u (u the logit of the code) of the end segments (dark, bright): the
    /// extrapolation's; at the dark end it is the exponent of the power law `h ~ code^s`.
    pub fn end_slopes(&self) -> [f64; 2] {
        let (x, y) = (&self.knot_u, &self.ln_linear);
        let n = x.len();
        [
            (y[1] - y[0]) / (x[1] - x[0]),
            (y[n - 1] - y[n - 2]) / (x[n - 1] - x[n - 2]),
        ]
    }
}

/// Knot positions (abscissa) from the darkest to the brightest usable code, evenly spaced in
/// the square root of the code: between log spacing (dense in the dark, where sRGB-like curves
/// bend at their linear toe) and even codes (a shoulder near the top of the range is as sharp
/// in codes as a toe), and close to how a chart's codes spread.
fn knot_positions(lo: f64, hi: f64) -> Vec<f64> {
    let (a, b) = (lo.sqrt(), hi.sqrt());
    (0..KNOTS)
        .map(|k| {
            let r = a + (b - a) * k as f64 / (KNOTS - 1) as f64;
            abscissa(r * r)
        })
        .collect()
}

/// The highest code the curve is evaluated at: a code of 1 means "at or above the top", and
/// its logit is infinite.
pub const CODE_CEIL: f64 = 1.0 - 0.5 / 255.0;

/// The curve's abscissa: the logit of the code, ln(p / (1 - p)), with p in
/// [[`CODE_FLOOR`], [`CODE_CEIL`]]. Dark codes it spreads like ln p (a power law is straight),
/// and the last codes below the top as far as a tone curve's shoulder spreads light over them.
pub fn abscissa(code: f64) -> f64 {
    let p = code.clamp(CODE_FLOOR, CODE_CEIL);
    (p / (1.0 - p)).ln()
}

/// The code of an abscissa value (the logistic function).
pub fn abscissa_inverse(u: f64) -> f64 {
    1.0 / (1.0 + (-u).exp())
}

/// The interval j (knots j, j + 1) that holds u, clamped to the end intervals.
fn interval(x: &[f64], u: f64) -> usize {
    let n = x.len();
    let k = x.partition_point(|&v| v <= u);
    k.saturating_sub(1).min(n - 2)
}

/// Fits the response and the gains to samples (codes in (0, 1), albedos > 0; the caller leaves
/// out clipped and noise-floor samples). Needs at least [`KNOTS`] samples, two per channel,
/// codes spanning [`MIN_CODE_SPAN`], and samples in albedo order within each channel.
pub fn fit_response(samples: &[Sample]) -> Result<ResponseFit, ResponseError> {
    let usable: Vec<Sample> = samples
        .iter()
        .copied()
        .filter(|s| {
            s.code.is_finite()
                && s.code > 0.0
                && s.albedo.is_finite()
                && s.albedo > 0.0
                && s.channel < 3
        })
        .collect();
    let per_channel = [0, 1, 2].map(|c| usable.iter().filter(|s| s.channel == c).count());
    if usable.len() < KNOTS || per_channel.iter().any(|&n| n < 2) {
        return Err(ResponseError::TooFew {
            usable: usable.len(),
            needed: format!(
                "at least {KNOTS} in all and 2 per channel (red {}, green {}, blue {})",
                per_channel[0], per_channel[1], per_channel[2]
            ),
        });
    }
    check_order(&usable)?;
    let lo = usable.iter().map(|s| s.code).fold(f64::INFINITY, f64::min);
    let hi = usable.iter().map(|s| s.code).fold(0.0f64, f64::max);
    if hi < MIN_CODE_SPAN * lo {
        return Err(ResponseError::TooNarrow { lo, hi });
    }
    let knot_u = knot_positions(lo, hi);
    // Unknowns: x[0] = v_0 (ln h at the first knot), x[1..KNOTS] = increments d_j = v_j+1 - v_j
    // (>= 0: monotone), x[KNOTS] = ln G_red, x[KNOTS + 1] = ln G_blue (ln G_green = 0).
    let n = KNOTS + 2;
    let mut h = vec![vec![0.0; n]; n];
    let mut f = vec![0.0; n];
    let mut add_row = |row: &[(usize, f64)], target: f64, w: f64| {
        for &(i, a) in row {
            f[i] += w * a * target;
            for &(j, b) in row {
                h[i][j] += w * a * b;
            }
        }
    };
    for s in &usable {
        let u = abscissa(s.code);
        let j = interval(&knot_u, u);
        let t = ((u - knot_u[j]) / (knot_u[j + 1] - knot_u[j])).clamp(0.0, 1.0);
        // ln h(u) = v_0 + sum_{i<j} d_i + t d_j.
        let mut row: Vec<(usize, f64)> = vec![(0, 1.0)];
        for i in 0..j {
            row.push((1 + i, 1.0));
        }
        row.push((1 + j, t));
        match s.channel {
            0 => row.push((KNOTS, -1.0)),
            2 => row.push((KNOTS + 1, -1.0)),
            _ => {}
        }
        add_row(&row, s.albedo.ln(), 1.0);
    }
    let lambda = SMOOTHING * usable.len() as f64;
    // The change of slope at each inner knot, in units of the mean knot spacing (on even
    // knots the second difference of the knot values, d_k - d_k-1).
    let mean_h = (knot_u[KNOTS - 1] - knot_u[0]) / (KNOTS - 1) as f64;
    for k in 1..KNOTS - 1 {
        let (h0, h1) = (knot_u[k] - knot_u[k - 1], knot_u[k + 1] - knot_u[k]);
        add_row(&[(1 + k, mean_h / h1), (k, -mean_h / h0)], 0.0, lambda);
    }
    // A tiny ridge keeps the system strictly convex whatever the sample layout.
    for (i, row) in h.iter_mut().enumerate() {
        row[i] += 1e-9;
    }
    let x = solve_bounded(&h, &f, |i| (1..KNOTS).contains(&i));

    let mut ln_linear = Vec::with_capacity(KNOTS);
    let mut v = x[0];
    ln_linear.push(v);
    for d in &x[1..KNOTS] {
        v += d.max(0.0);
        ln_linear.push(v);
    }
    let response = Response { knot_u, ln_linear };
    let gains = [x[KNOTS].exp(), 1.0, x[KNOTS + 1].exp()];
    let ss: f64 = usable
        .iter()
        .map(|s| {
            let r = response.ln_linear_at(abscissa(s.code)) - gains[s.channel].ln() - s.albedo.ln();
            r * r
        })
        .sum();
    Ok(ResponseFit {
        response,
        gains,
        rms_log: (ss / usable.len() as f64).sqrt(),
        samples: usable.len(),
    })
}

/// Within each channel the codes must follow the albedos: a patch at least [`ORDER_RATIO`]
/// times brighter may not read more than [`ORDER_TOLERANCE`] darker. Reports the worst pair.
fn check_order(samples: &[Sample]) -> Result<(), ResponseError> {
    let mut worst: Option<(f64, Sample, Sample)> = None;
    for a in samples {
        for b in samples {
            if a.channel == b.channel && a.albedo >= ORDER_RATIO * b.albedo {
                let drop = b.code - a.code;
                if drop > ORDER_TOLERANCE && worst.is_none_or(|w| drop > w.0) {
                    worst = Some((drop, *a, *b));
                }
            }
        }
    }
    match worst {
        Some((_, brighter, darker)) => Err(ResponseError::NotMonotone {
            channel: brighter.channel,
            brighter,
            darker,
        }),
        None => Ok(()),
    }
}

/// Minimises 0.5 x'Hx - f'x with x_i >= 0 where `bounded(i)`, H symmetric positive definite,
/// by cyclic coordinate descent with projection (each step the exact minimum along one
/// coordinate; it converges to the constrained minimum of a strictly convex quadratic).
fn solve_bounded(h: &[Vec<f64>], f: &[f64], bounded: impl Fn(usize) -> bool) -> Vec<f64> {
    let n = f.len();
    let mut x = vec![0.0; n];
    let scale = f.iter().map(|v| v.abs()).fold(1.0f64, f64::max);
    for _ in 0..200_000 {
        let mut change = 0.0f64;
        for i in 0..n {
            let s: f64 = (0..n).filter(|&j| j != i).map(|j| h[i][j] * x[j]).sum();
            let mut xi = (f[i] - s) / h[i][i];
            if bounded(i) {
                xi = xi.max(0.0);
            }
            change = change.max((xi - x[i]).abs());
            x[i] = xi;
        }
        if change < 1e-13 * scale {
            break;
        }
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use melanin_render::image_io::{srgb_decode, srgb_encode};

    /// An S-shaped tone curve on linear light (toe and shoulder, 1 -> 1), then sRGB encoded:
    /// a display-referred camera.
    fn s_curve(l: f64) -> f64 {
        let t = l.powf(1.4);
        srgb_encode((1.35 * t / (t + 0.35)).min(1.0))
    }

    /// Its inverse: code -> linear light.
    fn s_curve_inverse(p: f64) -> f64 {
        let y = srgb_decode(p) / 1.35;
        (0.35 * y / (1.0 - y)).powf(1.0 / 1.4)
    }

    /// Albedos spread like a colour chart's: neutrals from 0.03 to 0.9 and colours.
    fn albedos() -> Vec<[f64; 3]> {
        let mut v = Vec::new();
        for k in 0..6 {
            let a = 0.9 * (0.033f64 / 0.9).powf(k as f64 / 5.0);
            v.push([a; 3]);
        }
        for (r, g, b) in [
            (0.17, 0.08, 0.06),
            (0.55, 0.30, 0.23),
            (0.12, 0.20, 0.34),
            (0.10, 0.15, 0.06),
            (0.24, 0.22, 0.44),
            (0.13, 0.51, 0.41),
            (0.67, 0.21, 0.03),
            (0.08, 0.10, 0.38),
            (0.54, 0.10, 0.12),
            (0.11, 0.04, 0.15),
            (0.34, 0.50, 0.05),
            (0.75, 0.37, 0.03),
            (0.04, 0.05, 0.30),
            (0.06, 0.30, 0.07),
            (0.43, 0.04, 0.05),
            (0.80, 0.57, 0.01),
            (0.50, 0.09, 0.30),
            (0.01, 0.24, 0.36),
        ] {
            v.push([r, g, b]);
        }
        v
    }

    /// Samples of the albedos through gains and a curve, quantised to 8 bits.
    fn samples(gains: [f64; 3], curve: impl Fn(f64) -> f64) -> Vec<Sample> {
        let mut out = Vec::new();
        for (i, a) in albedos().iter().enumerate() {
            for c in 0..3 {
                let code = (curve(gains[c] * a[c]) * 255.0).round() / 255.0;
                if code > 0.01 && code < 0.98 {
                    out.push(Sample {
                        code,
                        albedo: a[c],
                        channel: c,
                        patch: i,
                    });
                }
            }
        }
        out
    }

    #[test]
    fn recovers_an_s_curve_and_a_white_balance() {
        let gains = [0.72, 0.9, 0.55];
        let fit = fit_response(&samples(gains, s_curve)).unwrap();
        // White balance: the gains relative to green.
        for c in [0, 2] {
            let want = gains[c] / gains[1];
            assert!(
                (fit.gains[c] / want - 1.0).abs() < 0.02,
                "channel {c}: {} want {want}",
                fit.gains[c]
            );
        }
        // The curve, in the fit's units (green albedo 1 reads 1), against the truth over the
        // range the samples covered, as the code the fitted linear value would be shown at by
        // the true curve: within 5 codes of 255 (the largest errors are on the shoulder, whose
        // steep last few codes only the brightest patches reach; measured 3.2); and as a
        // relative error of the linear value over codes 0.05-0.85: within 3 % (measured 2.9 %).
        let [lo, hi] = fit.response.code_range();
        let (mut worst_code, mut worst_rel) = (0.0f64, 0.0f64);
        for k in 0..=200 {
            let p = lo * (hi / lo).powf(k as f64 / 200.0);
            let got = fit.response.linear(p);
            worst_code = worst_code.max((s_curve(got * gains[1]) - p).abs() * 255.0);
            if (0.05..=0.85).contains(&p) {
                let want = s_curve_inverse(p) / gains[1];
                worst_rel = worst_rel.max((got / want).ln().abs());
            }
        }
        assert!(worst_code < 5.0, "worst code error {worst_code}");
        assert!(worst_rel < 0.03, "worst relative error {worst_rel}");
        assert!(fit.rms_log < 0.02, "rms {}", fit.rms_log);
    }

    #[test]
    fn the_curve_is_monotone_everywhere_and_straight_in_the_logit_outside() {
        let fit = fit_response(&samples([1.0, 0.8, 0.6], s_curve)).unwrap();
        let r = &fit.response;
        let mut prev = 0.0;
        for k in 0..=1000 {
            let v = r.linear(k as f64 / 1000.0);
            assert!(
                v.is_finite() && v >= prev,
                "code {}: {v} < {prev}",
                k as f64 / 1000.0
            );
            prev = v;
        }
        let [lo, hi] = r.code_range();
        let [s0, s1] = r.end_slopes();
        assert!(s0 >= 0.0 && s1 >= 0.0);
        // Beyond either end: straight in (logit code, ln linear) with the end segment's slope.
        for (a, b, s) in [
            (lo / 2.0, lo / 4.0, s0),
            (hi + 0.3 * (1.0 - hi), hi + 0.6 * (1.0 - hi), s1),
        ] {
            let slope = (r.linear(a) / r.linear(b)).ln() / (abscissa(a) - abscissa(b));
            assert!((slope - s).abs() < 1e-9, "{slope} vs {s}");
        }
        // Dark codes: the logit is ln p to within p, so a power law there.
        let dark = (r.linear(lo / 4.0) / r.linear(lo / 8.0)).ln() / 2f64.ln();
        assert!((dark / s0 - 1.0).abs() < 2.0 * lo, "{dark} vs {s0}");
        // The abscissa and its inverse.
        for p in [0.01, 0.3, 0.5, 0.9, 0.99] {
            assert!((abscissa_inverse(abscissa(p)) - p).abs() < 1e-12);
        }
        assert_eq!(abscissa(0.0), abscissa(CODE_FLOOR));
        assert!(abscissa(1.0).is_finite() && abscissa(1.0) == abscissa(CODE_CEIL));
    }

    #[test]
    fn a_filmic_s_curve_is_recovered_to_two_percent() {
        // A Filmic-like curve: a smoothstep over 12 stops in log2 of linear light, mid grey
        // (0.18) at code 0.62. Its slope in log-log runs from 0.6 at code 0.05 to 8 at 0.9.
        let filmic = |l: f64| {
            let t = (((l / 0.18).log2() + 7.0) / 12.0).clamp(0.0, 1.0);
            t * t * (3.0 - 2.0 * t)
        };
        let filmic_inverse = |p: f64| {
            let (mut lo, mut hi) = (0.0f64, 1.0f64);
            for _ in 0..60 {
                let m = 0.5 * (lo + hi);
                if m * m * (3.0 - 2.0 * m) < p {
                    lo = m;
                } else {
                    hi = m;
                }
            }
            0.18 * 2f64.powf(12.0 * lo - 7.0)
        };
        // A chart metered for mid grey, a warm white balance.
        let gains = [0.69, 0.6, 0.48];
        let fit = fit_response(&samples(gains, filmic)).unwrap();
        for c in [0, 2] {
            let want = gains[c] / gains[1];
            assert!((fit.gains[c] / want - 1.0).abs() < 0.01, "{:?}", fit.gains);
        }
        // Relative error of the linear value over the codes the chart covered: within 2 %
        // (measured 1.7 %; ten straight pieces in log-log are 4.8 % off).
        let [lo, hi] = fit.response.code_range();
        let mut worst = 0.0f64;
        for k in 0..=200 {
            let p = lo + (hi - lo) * k as f64 / 200.0;
            let want = filmic_inverse(p) / gains[1];
            worst = worst.max((fit.response.linear(p) / want).ln().abs());
        }
        assert!(
            worst < 0.02,
            "worst relative error {worst} over codes {lo}-{hi}"
        );
    }

    #[test]
    fn plain_srgb_is_recovered_as_srgb() {
        let fit = fit_response(&samples([0.8, 0.8, 0.8], srgb_encode)).unwrap();
        let [lo, hi] = fit.response.code_range();
        for k in 0..=20 {
            let p = lo * (hi / lo).powf(k as f64 / 20.0);
            let want = srgb_decode(p) / 0.8;
            let got = fit.response.linear(p);
            assert!(
                (got / want).ln().abs() < 0.03,
                "code {p}: {got} want {want}"
            );
        }
        assert!((fit.gains[0] - 1.0).abs() < 0.02 && (fit.gains[2] - 1.0).abs() < 0.02);
    }

    #[test]
    fn bad_samples_are_refused() {
        let good = samples([0.8, 0.8, 0.8], srgb_encode);
        // Two patches swapped in one channel: out of order.
        let mut swapped = good.clone();
        let (i, j) = (
            swapped
                .iter()
                .position(|s| s.patch == 0 && s.channel == 1)
                .unwrap(),
            swapped
                .iter()
                .position(|s| s.patch == 4 && s.channel == 1)
                .unwrap(),
        );
        let ci = swapped[i].code;
        swapped[i].code = swapped[j].code;
        swapped[j].code = ci;
        match fit_response(&swapped) {
            Err(ResponseError::NotMonotone { channel: 1, .. }) => {}
            other => panic!("expected NotMonotone, got {other:?}"),
        }
        // All at one code: no span.
        let flat: Vec<Sample> = good
            .iter()
            .map(|s| Sample {
                code: 0.5 + 0.001 * s.albedo,
                albedo: 0.5 + 0.001 * s.albedo,
                ..*s
            })
            .collect();
        assert!(matches!(
            fit_response(&flat),
            Err(ResponseError::TooNarrow { .. })
        ));
        // Too few: one channel missing.
        let no_blue: Vec<Sample> = good.iter().copied().filter(|s| s.channel != 2).collect();
        assert!(matches!(
            fit_response(&no_blue),
            Err(ResponseError::TooFew { .. })
        ));
    }
}
