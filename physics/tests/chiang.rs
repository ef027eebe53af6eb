//! Tests of Chiang et al. 2016 (physics/src/chiang): energy (white furnace far field and per
//! offset), the sampler against eval and pdf, reciprocity where the model has it and the
//! size of its deviation elsewhere, finiteness, monotonicity in sigma_a, values computed by
//! hand from the papers' equations, the factorised form, the far-field h-average against a
//! brute-force reference, the offset convention, the sign of the cuticle tilt and the two
//! forms of the tilt (pbrt's on the view, Cycles' on the light).
#![allow(clippy::approx_constant)] // the sampling ranges of the property tests are rounded, not pi
use glam::DVec3;
use melanin_physics::angles::{fresnel_dielectric, FiberAngles};
use melanin_physics::chiang::azimuthal::{exit_azimuth, logistic_scale, TrimmedLogistic};
use melanin_physics::chiang::longitudinal::{
    bessel_i0, ln_bessel_i0, longitudinal_v, variance_from_roughness,
};
use melanin_physics::chiang::{offset_from_normal, Chiang, ChiangParams, TiltSide};
use melanin_physics::fiber_model::{FiberModel, ScatterPoint};
use melanin_physics::sampling::{uniform_sphere, Rng};
use proptest::prelude::*;
use std::f64::consts::{FRAC_PI_2, PI};

fn deg(d: f64) -> f64 {
    d.to_radians()
}

fn model(beta_m: f64, beta_n: f64, alpha_deg: f64) -> Chiang {
    Chiang::new(ChiangParams {
        beta_m,
        beta_n,
        alpha: deg(alpha_deg),
        ..ChiangParams::default()
    })
}

/// The tangent of every test fibre and the direction at inclination `theta` (to the normal
/// plane) and azimuth `phi` about it (right-handed about the tangent, as FiberAngles measures).
const U: DVec3 = DVec3::Z;
fn dir(theta: f64, phi: f64) -> DVec3 {
    DVec3::new(
        theta.cos() * phi.cos(),
        theta.cos() * phi.sin(),
        theta.sin(),
    )
}

fn point(wo: DVec3, h: Option<f64>, sigma_a: [f64; 3]) -> ScatterPoint {
    ScatterPoint {
        tangent: U,
        wo,
        h,
        sigma_a,
        weight: [1.0; 3],
    }
}

/// Midpoint nodes (theta, phi, d omega) over the sphere of wi: `nt` in theta, `np` in phi over
/// [phi0, phi0 + span). For the far field, which is even in phi, span pi and double the
/// weights.
fn sphere(nt: usize, np: usize, phi0: f64, span: f64) -> Vec<(f64, f64, f64)> {
    let (dt, dp) = (PI / nt as f64, span / np as f64);
    let mut v = Vec::with_capacity(nt * np);
    for a in 0..nt {
        let t = -FRAC_PI_2 + (a as f64 + 0.5) * dt;
        for b in 0..np {
            v.push((t, phi0 + (b as f64 + 0.5) * dp, t.cos() * dt * dp));
        }
    }
    v
}

/// White furnace of the far field at theta_r: int S cos(theta_i) d omega over all wi, from
/// eval_rgb on a midpoint grid (phi over [0, pi], S even in phi).
fn furnace_far(m: &Chiang, theta_r: f64, nt: usize, np: usize) -> f64 {
    let wo = dir(theta_r, 0.0);
    sphere(nt, np, 0.0, PI)
        .iter()
        .map(|&(t, p, w)| 2.0 * w * t.cos() * m.eval_rgb(dir(t, p), wo, U, [0.0; 3])[0])
        .sum()
}

#[test]
fn validate_names_the_field_its_value_and_the_range() {
    assert!(ChiangParams::default().validate().is_ok());
    let d = ChiangParams::default();
    let cases = [
        (ChiangParams { eta: 1.0, ..d }, "eta", "(1, 4]"),
        (ChiangParams { eta: 4.5, ..d }, "eta", "(1, 4]"),
        (ChiangParams { beta_m: 0.005, ..d }, "beta_m", "[0.01, 1]"),
        (ChiangParams { beta_n: 1.5, ..d }, "beta_n", "[0.01, 1]"),
        (
            ChiangParams {
                alpha: deg(31.0),
                ..d
            },
            "alpha",
            "30",
        ),
        (
            ChiangParams {
                beta_m: f64::NAN,
                ..d
            },
            "beta_m",
            "finite",
        ),
    ];
    for (p, name, range) in cases {
        let e = p.validate().unwrap_err();
        assert!(
            e.message().contains(&format!("`{name}`")) && e.message().contains(range),
            "{e}"
        );
        assert!(Chiang::try_new(p).is_err());
    }
    let e = ChiangParams { eta: 4.5, ..d }.validate().unwrap_err();
    assert!(e.message().contains("4.5"), "the value is named: {e}");
    // The ends of the ranges are valid.
    for p in [
        ChiangParams {
            eta: 4.0,
            beta_m: 0.01,
            beta_n: 1.0,
            alpha: deg(-30.0),
            tilt_side: TiltSide::View,
        },
        ChiangParams {
            eta: 1.0001,
            beta_m: 1.0,
            beta_n: 0.01,
            alpha: deg(30.0),
            tilt_side: TiltSide::Light,
        },
    ] {
        assert!(p.validate().is_ok(), "{p:?}");
    }
}

/// The roughness maps at beta = 0.3, computed here by hand: v = (0.726 * 0.3 + 0.812 * 0.09 +
/// 3.7 * 0.3^20)^2 = 0.29088000013^2 = 0.0846111752 and s = sqrt(pi/8) (0.0795 + 0.10746 +
/// 5.372 * 0.3^22) = 0.626657 * 0.18696 = 0.1171598. (0.084611..., not 0.084614: the b^20 term
/// is 1.3e-10.)
#[test]
fn roughness_maps_by_hand() {
    let v = 0.290_880_000_129_f64.powi(2);
    assert!((variance_from_roughness(0.3) - v).abs() < 1e-12);
    assert!((v - 0.084_611_175).abs() < 1e-9);
    let s = (PI / 8.0).sqrt() * 0.186_960_000_016;
    assert!((logistic_scale(0.3) - s).abs() < 1e-12);
    assert!((s - 0.117_159_8).abs() < 1e-7);
    // The lobes' variances: v, v/4, 4v, 4v; widths in theta_h sqrt(v_k)/2.
    let m = Chiang::new(ChiangParams::default());
    for (k, f) in [1.0, 0.25, 4.0, 4.0].into_iter().enumerate() {
        assert!((m.variance(k) - f * v).abs() < 1e-12);
        assert!((m.lobe_width(k) - 0.5 * (f * v).sqrt()).abs() < 1e-12);
    }
    assert!((m.logistic_scale() - s).abs() < 1e-12);
    // The high-order terms matter at beta = 1: v = (0.726 + 0.812 + 3.7)^2.
    assert!((variance_from_roughness(1.0) - 5.238f64.powi(2)).abs() < 1e-12);
}

/// I0 against its integral representation I0(x) = 1/pi int_0^pi e^{x cos t} dt (a different
/// route than the series and the asymptotic expansion), in logs: ln I0 = x +
/// ln(1/pi int e^{x (cos t - 1)} dt). Also: the 10-term truncation of the series (Blender
/// Cycles') is ~2 % low at x = 12; ours is not truncated.
#[test]
fn bessel_i0_matches_its_integral() {
    let by_integral = |x: f64| {
        let n = 20_000;
        let sum: f64 = (0..n)
            .map(|k| {
                let t = (k as f64 + 0.5) * PI / n as f64;
                (x * (t.cos() - 1.0)).exp()
            })
            .sum();
        x + (sum / n as f64).ln()
    };
    for x in [
        0.0, 0.3, 1.0, 3.75, 8.0, 12.0, 19.99, 20.01, 35.0, 100.0, 700.0, 5000.0,
    ] {
        let (ours, reference) = (ln_bessel_i0(x), by_integral(x));
        assert!(
            (ours - reference).abs() <= 1e-12 * reference.abs().max(1.0),
            "x = {x}: {ours} vs {reference}"
        );
        if x < 700.0 {
            let i0 = bessel_i0(x);
            assert!(
                (i0.ln() - reference).abs() < 1e-12 * reference.max(1.0),
                "x = {x}"
            );
        }
    }
    let truncated: f64 = (0..10)
        .map(|k| (36.0f64).powi(k) / (1..=k).map(|j| j as f64).product::<f64>().powi(2))
        .sum();
    let low = 1.0 - truncated / bessel_i0(12.0);
    assert!(
        low > 0.015 && low < 0.03,
        "10-term truncation at x = 12 is {low} low"
    );
}

/// M_p (d'Eon 2011): integrates to 1 against cos(theta_i) d theta_i for every view angle
/// and variance (narrow lobes included), and equals the azimuthal integral of the von
/// Mises-Fisher lobe it is the marginal of, computed numerically without any Bessel function:
/// M = int_0^{2 pi} exp(w . d / v) / (4 pi v sinh(1/v)) d phi, d at elevation -theta_o.
#[test]
fn longitudinal_is_normalised_and_is_the_vmf_marginal() {
    for v in [1.35e-5f64, 1e-4, 0.0016, 0.0212, 0.0846, 0.3385, 2.0, 27.4] {
        for to in [-89.9, -60.0, -10.0, 0.0, 25.0, 70.0, 90.0] {
            let (so, co) = deg(to).sin_cos();
            // Substitution theta_i = -theta_o + w sinh(t): dense at the peak, reaching both
            // ends; midpoint in t.
            let w = 6.0 * v.sqrt().min(1.0);
            let t_of = |ti: f64| ((ti + deg(to)) / w).asinh();
            let (ta, tb) = (t_of(-FRAC_PI_2), t_of(FRAC_PI_2));
            let n = 40_000;
            let dt = (tb - ta) / n as f64;
            let mut integral = 0.0;
            for k in 0..n {
                let t = ta + (k as f64 + 0.5) * dt;
                let ti = -deg(to) + w * t.sinh();
                let (si, ci) = ti.sin_cos();
                integral +=
                    longitudinal_v(si, ci.max(0.0), so, co.max(0.0), v) * ci * w * t.cosh() * dt;
            }
            assert!(
                (integral - 1.0).abs() < 1e-6,
                "v {v} theta_o {to}: {integral}"
            );
        }
    }
    for v in [0.03f64, 0.0846, 0.3385, 1.5] {
        for (ti, to) in [
            (-20.0, 20.0),
            (-10.0, 30.0),
            (50.0, -35.0),
            (5.0, 5.0),
            (80.0, 10.0),
        ] {
            let (si, ci) = deg(ti).sin_cos();
            let (so, co) = deg(to).sin_cos();
            let n = 4000;
            let vmf: f64 = (0..n)
                .map(|k| {
                    let p = (k as f64 + 0.5) * 2.0 * PI / n as f64;
                    ((-si * so + ci * co * p.cos()) / v).exp()
                })
                .sum::<f64>()
                * 2.0
                * PI
                / n as f64
                / (4.0 * PI * v * (1.0 / v).sinh());
            let m = longitudinal_v(si, ci, so, co, v);
            assert!(
                (m - vmf).abs() < 1e-10 * vmf,
                "v {v} ({ti}, {to}): {m} vs {vmf}"
            );
        }
    }
}

/// A_p at h = 0, theta_o = 0 by hand: F0 = ((eta - 1)/(eta + 1))^2, the chord is the diameter
/// (T = e^{-2 sigma_a}), A_1 = (1 - F0)^2 T, A_2 = A_1 F0 T, A_3 = A_2 F0 T / (1 - F0 T). And
/// at sigma_a = 0 the four sum to 1 for any view and offset.
#[test]
fn attenuations_by_hand() {
    let m = Chiang::new(ChiangParams::default());
    let eta: f64 = 1.55;
    let f0 = ((eta - 1.0) / (eta + 1.0)).powi(2);
    let sig = [0.0, 0.37, 2.5];
    let a = m.attenuations(0.0, 0.0, sig);
    for c in 0..3 {
        let t = (-2.0 * sig[c]).exp();
        let a1 = (1.0 - f0).powi(2) * t;
        let a2 = a1 * f0 * t;
        let expect = [f0, a1, a2, a2 * f0 * t / (1.0 - f0 * t)];
        for p in 0..4 {
            assert!(
                (a[p][c] - expect[p]).abs() < 1e-9 * expect[p],
                "p {p} c {c}"
            );
        }
    }
    // h = 0.6 at theta_o = 40 deg: F at cos(theta_o) cos(gamma_o), the chord 2 cos(gamma_t) /
    // cos(theta_t) with sin(gamma_t) = h / eta'.
    let (to, h, s): (f64, f64, f64) = (deg(40.0), 0.6, 0.8);
    let f = fresnel_dielectric(eta, to.cos() * (1.0 - h * h).sqrt());
    let eta_p = (eta * eta - to.sin().powi(2)).sqrt() / to.cos();
    let cos_gt = (1.0 - (h / eta_p).powi(2)).sqrt();
    let cos_tt = (1.0 - (to.sin() / eta).powi(2)).sqrt();
    let t = (-s * 2.0 * cos_gt / cos_tt).exp();
    let a = m.attenuations(to, h, [s; 3]);
    assert!((a[0][0] - f).abs() < 1e-12);
    assert!((a[1][0] - (1.0 - f).powi(2) * t).abs() < 1e-9 * a[1][0]);
    let mut rng = Rng::new(5, 0);
    for _ in 0..1000 {
        let to = (rng.uniform() - 0.5) * PI;
        let h = 2.0 * rng.uniform() - 1.0;
        let a = m.attenuations(to, h, [0.0; 3]);
        let sum: f64 = (0..4).map(|p| a[p][0]).sum();
        assert!((sum - 1.0).abs() < 1e-12, "theta {to} h {h}: {sum}");
    }
}

/// The cuticle tilt's sign (module doc): for small v the R lobe of a sweep over theta_i at
/// fixed theta_r peaks at theta_i = -2 alpha - theta_r (alpha > 0: toward the root), TT at
/// +alpha - theta_r and TRT at +4 alpha - theta_r, within a degree; the same R peak in the
/// full S (R slot). lobe_shift gives the peaks in theta_h.
#[test]
fn tilt_sign_puts_the_r_peak_at_minus_two_alpha() {
    for alpha in [3.0, -5.0] {
        let m = model(0.05, 0.3, alpha);
        for tr in [-30.0, 0.0, 20.0, 55.0] {
            let argmax = |f: &dyn Fn(f64) -> f64| {
                (0..=18_000)
                    .map(|k| -90.0 + 0.01 * k as f64)
                    .max_by(|a, b| f(*a).total_cmp(&f(*b)))
                    .unwrap()
            };
            for (k, shift) in [(0, -2.0), (1, 1.0), (2, 4.0)] {
                let peak = argmax(&|ti| m.longitudinal(k, deg(ti), deg(tr), 0.0));
                let expect = shift * alpha - tr;
                assert!(
                    (peak - expect).abs() < 1.0,
                    "lobe {k} alpha {alpha} theta_r {tr}: peak {peak} vs {expect}"
                );
                assert!((m.lobe_shift(k) - deg(0.5 * shift * alpha)).abs() < 1e-15);
            }
            let s_r = |ti: f64| {
                let a = FiberAngles {
                    theta_i: deg(ti),
                    theta_r: deg(tr),
                    phi: 0.0,
                };
                m.lobes_rgb(&a, [50.0; 3])[0][0]
            };
            let peak = argmax(&s_r);
            assert!(
                (peak - (-2.0 * alpha - tr)).abs() < 1.0,
                "S_R alpha {alpha} theta_r {tr}: {peak}"
            );
        }
    }
}

/// White furnace of the far field (sigma_a = 0): the integral over all wi of S cos(theta_i)
/// is 1 +- 0.01 over the roughness range and over theta_r up to +-89.9 deg, from the model's
/// own eval_rgb on a grid over the sphere (1e-3 in practice: the model conserves energy
/// exactly, and the tables keep it).
#[test]
fn white_furnace_far_field() {
    let mut worst: f64 = 0.0;
    for (bm, bn) in [(0.1, 0.1), (0.3, 0.3), (0.9, 0.9), (0.1, 0.9), (0.6, 0.2)] {
        let m = model(bm, bn, 2.0);
        // The grid resolves the narrowest lobe (TT, sqrt(v/4) = 0.04 rad at beta_m = 0.1) and
        // the narrowest far-field feature in phi (~s = 0.024 at beta_n = 0.1).
        let (nt, np) = if bm < 0.2 || bn < 0.2 {
            (720, 360)
        } else {
            (240, 120)
        };
        for tr in [-89.9, -60.0, -20.0, 0.0, 35.0, 75.0, 89.9] {
            let f = furnace_far(&m, deg(tr), nt, np);
            worst = worst.max((f - 1.0).abs());
            assert!(
                (f - 1.0).abs() < 0.01,
                "beta_m {bm} beta_n {bn} theta_r {tr}: {f}"
            );
        }
    }
    println!("far-field furnace: worst |1 - furnace| = {worst:.2e}");
}

/// The furnace per offset: eval_at with h known, sigma_a = 0, is 1 +- 0.01 (sum_p A_p(h) = 1
/// and every factor normalised).
#[test]
fn white_furnace_per_offset() {
    let m = Chiang::new(ChiangParams::default());
    let mut worst: f64 = 0.0;
    for h in [-0.95, -0.3, 0.0, 0.5, 1.0] {
        for tr in [-70.0, 10.0, 85.0] {
            let p = point(dir(deg(tr), 0.3), Some(h), [0.0; 3]);
            let f: f64 = sphere(300, 400, -PI, 2.0 * PI)
                .iter()
                .map(|&(t, ph, w)| w * t.cos() * m.eval_at(dir(t, ph), &p)[0])
                .sum();
            worst = worst.max((f - 1.0).abs());
            assert!((f - 1.0).abs() < 0.01, "h {h} theta_r {tr}: {f}");
        }
    }
    println!("per-offset furnace: worst |1 - furnace| = {worst:.2e}");
}

/// pbrt's sampling test: for directions drawn by `sample`, eval_at cos(theta_i) / pdf is the
/// sum of the attenuations A_p(h) (the lobes are chosen in proportion to them and every
/// other factor of eval is sampled exactly): 1 at sigma_a = 0, and sum_p A_p(h) for a grey
/// sigma_a, within 1e-3 (to rounding in fact). Far field (h unknown): the same ratio is 1 at
/// sigma_a = 0 up to the h-quadrature of eval's tables and of pdf's rule.
#[test]
fn sampled_weights_are_the_attenuation_sum() {
    let mut rng = Rng::new(2016, 1);
    let (mut worst_far, mut worst_offset): (f64, f64) = (0.0, 0.0);
    for (bm, bn, alpha) in [(0.3, 0.3, 2.0), (0.1, 0.1, -3.0), (0.8, 0.6, 10.0)] {
        let m = model(bm, bn, alpha);
        for _ in 0..300 {
            let wo = uniform_sphere(rng.uniform(), rng.uniform());
            let h = 2.0 * rng.uniform() - 1.0;
            for sigma in [0.0, 0.7] {
                let p = point(wo, Some(h), [sigma; 3]);
                let a = m.attenuations(
                    FiberAngles::from_directions(wo, wo, U).theta_r,
                    h,
                    [sigma; 3],
                );
                let expect: f64 = (0..4).map(|k| a[k][0]).sum();
                let wi = m.sample(&p, &mut rng).expect("a direction");
                let ti = wi.dot(U).asin();
                let ratio = m.eval_at(wi, &p)[0] * ti.cos() / m.pdf(&p, wi);
                worst_offset = worst_offset.max((ratio / expect - 1.0).abs());
                assert!(
                    (ratio - expect).abs() < 1e-3 * expect,
                    "sigma {sigma}: {ratio} vs {expect}"
                );
            }
            let p = point(wo, None, [0.0; 3]);
            let wi = m.sample(&p, &mut rng).expect("a direction");
            let ratio = m.eval_at(wi, &p)[0] * wi.dot(U).asin().cos() / m.pdf(&p, wi);
            worst_far = worst_far.max((ratio - 1.0).abs());
        }
    }
    println!(
        "per offset: worst relative deviation of eval cos / pdf from sum A_p: {worst_offset:.2e}"
    );
    println!("far field: worst |1 - eval cos / pdf| at sigma_a = 0: {worst_far:.2e}");
    assert!(worst_far < 2e-3, "{worst_far}");
}

/// pdf is a density over the sphere: it integrates to 1 (per offset and far field, with
/// absorption and a coloured path weight, which change the lobe probabilities).
#[test]
fn pdf_integrates_to_one() {
    let m = model(0.3, 0.3, 2.0);
    for (tr, h) in [
        (0.0, Some(0.2)),
        (-50.0, Some(-0.9)),
        (70.0, Some(1.0)),
        (30.0, None),
        (-80.0, None),
    ] {
        let mut p = point(dir(deg(tr), 1.0), h, [0.2, 1.0, 4.0]);
        p.weight = [0.5, 1.0, 2.0];
        // The far field's pdf is smooth in phi (an h-average); the per-offset one is a
        // logistic of width s = 0.117.
        let (nt, np) = if h.is_some() { (300, 400) } else { (150, 160) };
        let total: f64 = sphere(nt, np, -PI, 2.0 * PI)
            .iter()
            .map(|&(t, ph, w)| w * m.pdf(&p, dir(t, ph)))
            .sum();
        assert!((total - 1.0).abs() < 2e-3, "theta_r {tr} h {h:?}: {total}");
    }
}

/// The directions `sample` draws follow `pdf`: the fraction of 200 000 draws in each cell of
/// a 6 x 8 grid in (sin theta_i, phi) against the integral of pdf over the cell, within 3 % of
/// the cell's probability (plus 3 standard errors) for every cell that holds at least 1 %;
/// per offset and far field.
#[test]
fn samples_follow_pdf() {
    let m = model(0.3, 0.3, 2.0);
    let mut rng = Rng::new(7, 7);
    for h in [Some(0.4), None] {
        let mut p = point(dir(deg(25.0), 0.0), h, [0.3, 0.6, 1.2]);
        p.weight = [1.0, 0.6, 0.3];
        let (nz, nphi) = (6, 8);
        let cell = |wi: DVec3| {
            let z = ((wi.dot(U) + 1.0) * 0.5 * nz as f64).min(nz as f64 - 1.0) as usize;
            let ph = wi.y.atan2(wi.x);
            let q = (((ph + PI) / (2.0 * PI)) * nphi as f64).min(nphi as f64 - 1.0) as usize;
            z * nphi + q
        };
        let n = 200_000;
        let mut counts = vec![0.0; nz * nphi];
        for _ in 0..n {
            counts[cell(m.sample(&p, &mut rng).unwrap())] += 1.0 / n as f64;
        }
        let mut expect = vec![0.0; nz * nphi];
        // Midpoint nodes uniform in (sin theta, phi), d omega = dz dphi: 30 x 30 of them in
        // every cell, whose edges they respect exactly.
        let (mz, mp) = (30 * nz, 30 * nphi);
        for a in 0..mz {
            let z = -1.0 + (a as f64 + 0.5) * 2.0 / mz as f64;
            for b in 0..mp {
                let ph = -PI + (b as f64 + 0.5) * 2.0 * PI / mp as f64;
                let wi = dir(z.asin(), ph);
                expect[cell(wi)] += m.pdf(&p, wi) * (2.0 / mz as f64) * (2.0 * PI / mp as f64);
            }
        }
        let total: f64 = expect.iter().sum();
        assert!(
            (total - 1.0).abs() < 2e-3,
            "h {h:?}: pdf integrates to {total}"
        );
        let mut worst: f64 = 0.0;
        for k in 0..nz * nphi {
            if expect[k] < 0.01 {
                continue;
            }
            worst = worst.max((counts[k] / expect[k] - 1.0).abs());
            let tol = 0.03 * expect[k] + 3.0 * (expect[k] / n as f64).sqrt();
            assert!(
                (counts[k] - expect[k]).abs() < tol,
                "h {h:?} cell {k}: {} vs {}",
                counts[k],
                expect[k]
            );
        }
        println!("h {h:?}: worst relative deviation of a cell's sample fraction from its pdf integral {worst:.4}");
    }
}

/// Reciprocity. Exact (far field) where every factor is symmetric: alpha = 0 on the specular
/// cone theta_i = -theta_r. Elsewhere Chiang's S is not reciprocal (A_p, Phi and the tilt are
/// of the view only, and G = 1/cos(theta_i)); measured as the energy-weighted asymmetry
/// int |S(wi, wo) - S(wo, wi)| cos(theta_i) d omega_i / int S(wi, wo) cos(theta_i) d omega_i,
/// for the default fibre (sigma_a = 0.5): 0.023 at theta_r = 0, 0.10 at 30 deg, 0.28 at
/// 60 deg (0.52 at 80 deg; at 89 deg the swapped S, whose G is 1/cos(89 deg), is 5x larger).
#[test]
fn reciprocity_where_it_holds_and_how_far_elsewhere() {
    let m = model(0.3, 0.3, 0.0);
    let mut rng = Rng::new(11, 0);
    for _ in 0..2000 {
        let tr = (rng.uniform() - 0.5) * PI * 0.999;
        let (po, pi) = (2.0 * PI * rng.uniform(), 2.0 * PI * rng.uniform());
        let (wo, wi) = (dir(tr, po), dir(-tr, pi));
        let sigma = [0.0, 0.5, 3.0];
        let (a, b) = (m.eval_rgb(wi, wo, U, sigma), m.eval_rgb(wo, wi, U, sigma));
        for c in 0..3 {
            assert!(
                (a[c] - b[c]).abs() <= 1e-9 * a[c].max(b[c]),
                "theta_r {tr}: {a:?} vs {b:?}"
            );
        }
    }
    let m = Chiang::new(ChiangParams::default());
    for (tr, bound) in [(0.0, 0.03), (30.0, 0.12), (60.0, 0.32)] {
        let wo = dir(deg(tr), 0.0);
        let (mut num, mut den) = (0.0, 0.0);
        for &(t, ph, w) in &sphere(300, 200, 0.0, PI) {
            let wi = dir(t, ph);
            let (s, s_swapped) = (
                m.eval_rgb(wi, wo, U, [0.5; 3])[0],
                m.eval_rgb(wo, wi, U, [0.5; 3])[0],
            );
            num += (s - s_swapped).abs() * w * t.cos();
            den += s * w * t.cos();
        }
        let asym = num / den;
        println!("theta_r {tr}: energy-weighted asymmetry {asym:.4}");
        assert!(asym < bound && asym > 0.5 * bound, "theta_r {tr}: {asym}");
    }
}

/// No NaN, inf or negative value over a sweep of the domain's edges: theta = +-90 deg exactly,
/// sigma_a from 0 to 1e3, beta from 0.01 to 1, the largest tilts, h = +-1.
#[test]
fn finite_and_non_negative_everywhere() {
    let thetas = [-90.0, -89.999, -45.0, 0.0, 30.0, 89.999, 90.0];
    let phis = [-PI, -2.0, 0.0, 1e-9, 1.0, PI - 1e-12];
    let ok = |x: f64| x.is_finite() && x >= 0.0;
    let mut rng = Rng::new(3, 3);
    for (bm, bn, alpha) in [
        (0.01, 0.01, 30.0),
        (1.0, 1.0, -30.0),
        (0.3, 0.3, 2.0),
        (0.01, 1.0, 0.0),
    ] {
        let m = model(bm, bn, alpha);
        for &ti in &thetas {
            for &tr in &thetas {
                for &ph in &phis {
                    let (wi, wo) = (dir(deg(ti), 0.0), dir(deg(tr), ph));
                    for sigma in [0.0, 1e-3, 1.0, 10.0, 100.0, 1e3] {
                        let s = [sigma, 0.5 * sigma, 2.0 * sigma];
                        let a = FiberAngles::from_directions(wi, wo, U);
                        assert!(
                            m.lobes_rgb(&a, s).iter().flatten().all(|&x| ok(x)),
                            "{bm} {ti} {tr} {ph} {sigma}"
                        );
                        assert!(m.eval_rgb(wi, wo, U, s).iter().all(|&x| ok(x)));
                        for h in [None, Some(-1.0), Some(-0.3), Some(0.0), Some(1.0)] {
                            let p = point(wo, h, s);
                            assert!(
                                m.eval_at(wi, &p).iter().all(|&x| ok(x)),
                                "{bm} {ti} {tr} {ph} {sigma} {h:?}"
                            );
                            assert!(ok(m.pdf(&p, wi)), "pdf {bm} {ti} {tr} {ph} {sigma} {h:?}");
                            let w = m.sample(&p, &mut rng).expect("sample");
                            assert!(w.is_finite() && (w.length() - 1.0).abs() < 1e-9);
                        }
                        for k in 0..4 {
                            assert!(ok(m.longitudinal(k, deg(ti), deg(tr), 0.01)));
                        }
                        let n = m.azimuthal_rgb(deg(tr).abs(), ph, s);
                        assert!(n.iter().flatten().all(|&x| ok(x)));
                    }
                }
                for h in [-1.0, 0.0, 1.0] {
                    let a = m.attenuations(deg(tr), h, [0.0, 1.0, 1e3]);
                    assert!(a.iter().flatten().all(|&x| ok(x) && x <= 1.0));
                }
            }
        }
    }
}

/// The factorised form: sum over lobes k of G M_k N_k, with N_k at zeta = |theta_r|, per slot,
/// equals lobes_rgb (to rounding), and eval_rgb is the sum of the slots; eval_at with h = None
/// is the far field; the masked lobes are bit for bit the unmasked ones.
#[test]
fn factorised_form_equals_lobes_rgb() {
    let m = Chiang::new(ChiangParams::default());
    let mut rng = Rng::new(13, 0);
    for _ in 0..2000 {
        let wi = uniform_sphere(rng.uniform(), rng.uniform());
        let wo = uniform_sphere(rng.uniform(), rng.uniform());
        let a = FiberAngles::from_directions(wi, wo, U);
        let sigma = [3.0 * rng.uniform(), 0.3 * rng.uniform(), 0.0];
        let l = m.lobes_rgb(&a, sigma);
        let g = m.geometry_factor(a.theta_i, a.theta_r);
        let zeta = m.azimuthal_argument(a.theta_i, a.theta_r);
        assert_eq!(zeta, a.theta_r.abs());
        let n = m.azimuthal_rgb(zeta, a.phi, sigma);
        let mut slots = [[0.0; 3]; 3];
        for k in 0..m.lobe_count() {
            let mk = m.longitudinal(k, a.theta_i, a.theta_r, 0.0);
            for c in 0..3 {
                slots[m.lobe_slot(k)][c] += g * mk * n[k][c];
            }
        }
        for s in 0..3 {
            for c in 0..3 {
                assert!(
                    (slots[s][c] - l[s][c]).abs() <= 1e-9 * l[s][c].max(1e-300),
                    "slot {s}: {} vs {}",
                    slots[s][c],
                    l[s][c]
                );
            }
        }
        let e = m.eval_rgb(wi, wo, U, sigma);
        let e_at = m.eval_at(wi, &point(wo, None, sigma));
        for c in 0..3 {
            let sum = l[0][c] + l[1][c] + l[2][c];
            assert!((e[c] - sum).abs() <= 1e-9 * sum.max(1e-300));
            assert_eq!(e[c], e_at[c]);
        }
        let masked = m.lobes_rgb_masked(&a, sigma, [true, false, true]);
        assert_eq!(masked, [l[0], [0.0; 3], l[2]]);
    }
    // The extra variance widens M_k by 4 x extra in theta_i (extra is in theta_h).
    let v = m.variance(0);
    let (ti, tr) = (deg(-10.0), deg(20.0));
    let wide = m.longitudinal(0, ti, tr, 0.01);
    let direct = Chiang::new(ChiangParams::default());
    let (si, ci) = ti.sin_cos();
    let (so, co) = (tr + 2.0 * direct.params().alpha).sin_cos();
    assert!((wide - longitudinal_v(si, ci, so, co, v + 0.04)).abs() < 1e-12 * wide);
}

/// The reference h-average: Nbar_p(theta_o, phi) = 1/2 int_{-1}^{1} A_p(h) TL(phi - Phi_p(h))
/// dh by the midpoint rule on 20 000 points in gamma = asin(h) (dh = cos(gamma) dgamma: in
/// gamma the integrand is smooth, the caustic and the ends of the exit ranges included), for
/// sigma_a = [0, 0.1, 1, 10] at each azimuth of `phis`. Returns [phi][lobe][sigma].
#[allow(clippy::needless_range_loop)] // the index runs over several arrays in step
fn brute_far_field(m: &Chiang, theta_o: f64, phis: &[f64]) -> Vec<[[f64; 4]; 4]> {
    let tl = TrimmedLogistic::new(m.logistic_scale());
    let eta = m.params().eta;
    let (so, co) = theta_o.sin_cos();
    let inv = co / (eta * eta - so * so).sqrt();
    let n = 20_000;
    let dg = PI / n as f64;
    let mut out = vec![[[0.0; 4]; 4]; phis.len()];
    for i in 0..n {
        let g = -FRAC_PI_2 + (i as f64 + 0.5) * dg;
        let h = g.sin();
        let w = 0.5 * g.cos() * dg;
        let a3 = m.attenuations(theta_o, h, [0.0, 0.1, 1.0]);
        let a10 = m.attenuations(theta_o, h, [10.0; 3]);
        let att = |p: usize, s: usize| if s < 3 { a3[p][s] } else { a10[p][0] };
        let gt = (h * inv).asin();
        let exits = [0, 1, 2].map(|p| exit_azimuth(p, g, gt));
        for (k, &phi) in phis.iter().enumerate() {
            for p in 0..3 {
                // phi = phi_r - phi_i: lobe p is centred at phi = -Phi(p, h).
                let d = tl.pdf(-phi - exits[p]) * w;
                for s in 0..4 {
                    out[k][p][s] += d * att(p, s);
                }
            }
            for s in 0..4 {
                out[k][3][s] += w * att(3, s) / (2.0 * PI);
            }
        }
    }
    out
}

/// The far-field azimuthal factors of the model (its tables) against the brute-force
/// reference, over theta_o in [-89, 89] deg, phi over the circle, sigma_a in {0, 0.1, 1, 10}
/// and beta_n in {0.1, 0.3, 0.9}: |error| <= 1e-3 x reference + 1e-4 for every lobe (measured:
/// at most 0.55 of that bound, at the TRT caustic for beta_n = 0.1).
#[test]
fn far_field_matches_brute_force() {
    let phis: Vec<f64> = (0..72)
        .map(|k| -PI + (k as f64 + 0.37) * 2.0 * PI / 72.0)
        .collect();
    let thetas = [
        -89.0, -75.0, -60.0, -46.9, -35.0, -20.0, -5.0, 0.0, 12.0, 28.0, 40.0, 47.0, 55.0, 68.0,
        80.0, 86.0, 89.0,
    ];
    let sig = [0.0, 0.1, 1.0, 10.0];
    let mut worst: f64 = 0.0;
    for bn in [0.1, 0.3, 0.9] {
        let m = model(0.3, bn, 2.0);
        for &t in &thetas {
            let reference = brute_far_field(&m, deg(t), &phis);
            for (k, &phi) in phis.iter().enumerate() {
                let n = m.far_field_azimuthal(deg(t), phi, sig);
                for p in 0..4 {
                    for s in 0..4 {
                        let r = reference[k][p][s];
                        let e = (n[p][s] - r).abs() / (1e-3 * r + 1e-4);
                        worst = worst.max(e);
                        assert!(
                            e <= 1.0,
                            "beta_n {bn} theta {t} phi {phi} lobe {p} sigma {}: {} vs {r}",
                            sig[s],
                            n[p][s]
                        );
                    }
                }
            }
        }
    }
    println!("far field vs brute force: worst error / (1e-3 ref + 1e-4) = {worst:.3}");
}

/// offset_from_normal: for random fibres, normals and views, eval_at with that h has its R
/// lobe (black fibre, narrow lobes, no tilt) at the mirror direction of -wo about the normal.
#[test]
fn offset_from_normal_puts_r_on_the_mirror_direction() {
    let m = model(0.05, 0.05, 0.0);
    let mut rng = Rng::new(17, 0);
    let mut tested = 0;
    while tested < 40 {
        let tangent = uniform_sphere(rng.uniform(), rng.uniform());
        let n = uniform_sphere(rng.uniform(), rng.uniform());
        let n = (n - tangent * n.dot(tangent)).normalize();
        let wo = uniform_sphere(rng.uniform(), rng.uniform());
        // The view must see the surface there and not lie too close to the axis.
        if wo.dot(n) < 0.2 || wo.dot(tangent).abs() > 0.8 {
            continue;
        }
        tested += 1;
        let h = offset_from_normal(tangent, wo, n);
        let mirror = -wo + 2.0 * wo.dot(n) * n;
        let p = ScatterPoint {
            tangent,
            wo,
            h: Some(h),
            sigma_a: [1e3; 3],
            weight: [1.0; 3],
        };
        // Sweep wi over the cone of the mirror (theta_i = -theta_r) by azimuth.
        let (b1, _) = melanin_physics::sampling::orthonormal_basis(tangent);
        let b2 = tangent.cross(b1);
        let st = mirror.dot(tangent);
        let ct = (1.0 - st * st).sqrt();
        let best = (0..3600)
            .map(|k| {
                let a = k as f64 * 2.0 * PI / 3600.0;
                tangent * st + (b1 * a.cos() + b2 * a.sin()) * ct
            })
            .max_by(|x, y| m.eval_at(*x, &p)[0].total_cmp(&m.eval_at(*y, &p)[0]))
            .unwrap();
        let angle = best.dot(mirror).clamp(-1.0, 1.0).acos().to_degrees();
        assert!(
            angle < 1.0,
            "h {h}: the R peak is {angle} deg from the mirror direction"
        );
    }
    // Degenerate input: 0.
    assert_eq!(offset_from_normal(U, U, DVec3::X), 0.0);
    assert_eq!(offset_from_normal(U, DVec3::X, U), 0.0);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, failure_persistence: None, ..ProptestConfig::default() })]

    /// S does not increase with sigma_a in any channel, far field and per offset.
    #[test]
    fn s_falls_with_absorption(
        ti in -1.57f64..1.57, tr in -1.57f64..1.57, ph in -3.14f64..3.14, h in -1.0f64..1.0,
        s0 in 0.0f64..3.0, ds in 1e-4f64..5.0, which in 0usize..3,
    ) {
        // Three fibres (their tables are built once and shared by the cases).
        let m = model(0.3, [0.1, 0.3, 0.9][which], 2.0);
        let (wi, wo) = (dir(ti, ph), dir(tr, 0.0));
        let (a, b) = ([s0, 0.1 * s0, 3.0 * s0], [s0 + ds, 0.1 * s0 + ds, 3.0 * s0 + 2.0 * ds]);
        for hh in [None, Some(h)] {
            let (fa, fb) = (m.eval_at(wi, &point(wo, hh, a)), m.eval_at(wi, &point(wo, hh, b)));
            for c in 0..3 {
                // 1e-9: the relative accuracy of the fast exp, whose polynomial pieces may
                // differ by that much where they meet.
                prop_assert!(fb[c] <= fa[c] * (1.0 + 1e-9), "h {hh:?} channel {c}: {} -> {}", fa[c], fb[c]);
            }
        }
        let n_a = m.azimuthal_rgb(tr.abs(), ph, a);
        let n_b = m.azimuthal_rgb(tr.abs(), ph, b);
        for k in 0..4 {
            for c in 0..3 {
                prop_assert!(n_b[k][c] <= n_a[k][c] * (1.0 + 1e-9));
            }
        }
    }
}

/// `eval_at_masked`: all lobes on is `eval_at` (per offset and far field); the masked sums add
/// up to it; with no offset it is the far-field `lobes_rgb_masked`; and Chiang shades per offset
/// while Marschner does not.
#[test]
fn masked_evaluation_at_an_offset_adds_up() {
    let m = Chiang::new(ChiangParams::default());
    assert!(m.shades_per_offset());
    assert!(!melanin_physics::marschner::Marschner::new(Default::default()).shades_per_offset());
    let mut rng = Rng::new(17, 0);
    for _ in 0..200 {
        let wi = uniform_sphere(rng.uniform(), rng.uniform());
        let wo = uniform_sphere(rng.uniform(), rng.uniform());
        let u = DVec3::new(0.1, 0.98, 0.05).normalize();
        let sigma = [
            0.05 + rng.uniform(),
            2.0 * rng.uniform(),
            5.0 * rng.uniform(),
        ];
        for h in [None, Some(2.0 * rng.uniform() - 1.0)] {
            let p = ScatterPoint {
                tangent: u,
                wo,
                h,
                sigma_a: sigma,
                weight: [1.0; 3],
            };
            let all = m.eval_at_masked(wi, &p, [true; 3]);
            let want = m.eval_at(wi, &p);
            let parts: Vec<[f64; 3]> = (0..3)
                .map(|k| {
                    let mut on = [false; 3];
                    on[k] = true;
                    m.eval_at_masked(wi, &p, on)
                })
                .collect();
            for c in 0..3 {
                assert!(all[c].is_finite() && all[c] >= 0.0);
                assert!(
                    (all[c] - want[c]).abs() <= 1e-12 * want[c].abs().max(1e-300),
                    "{all:?} vs {want:?} at h {h:?}"
                );
                let sum: f64 = parts.iter().map(|q| q[c]).sum();
                assert!((sum - all[c]).abs() <= 1e-12 * all[c].max(1e-300));
            }
            if h.is_none() {
                let a = FiberAngles::from_directions(wi, wo, u);
                let l = m.lobes_rgb_masked(&a, sigma, [true, false, true]);
                let got = m.eval_at_masked(wi, &p, [true, false, true]);
                for c in 0..3 {
                    assert!((got[c] - (l[0][c] + l[2][c])).abs() <= 1e-12 * got[c].max(1e-300));
                }
            }
        }
    }
}

fn light_tilted(beta_m: f64, alpha_deg: f64) -> Chiang {
    Chiang::new(ChiangParams {
        beta_m,
        alpha: deg(alpha_deg),
        tilt_side: TiltSide::Light,
        ..ChiangParams::default()
    })
}

/// Cycles' form of the tilt rotates the light angle: d'Eon's function is symmetric in its two
/// angles, so M_k(theta_i, theta_r) of the light-tilted model is the view-tilted model's
/// M_k with the angles swapped. Both peak at theta_i + theta_r = -tilt_k. Without a tilt the two
/// forms are the same model.
#[test]
fn light_tilt_is_the_view_tilt_with_the_angles_swapped() {
    let (light, view) = (light_tilted(0.3, 4.0), model(0.3, 0.3, 4.0));
    let mut worst: f64 = 0.0;
    for ti in [-80.0, -35.0, 0.0, 12.0, 60.0, 88.0] {
        for tr in [-70.0, -10.0, 0.0, 25.0, 85.0] {
            for k in 0..4 {
                let a = light.longitudinal(k, deg(ti), deg(tr), 0.0);
                let b = view.longitudinal(k, deg(tr), deg(ti), 0.0);
                worst = worst.max((a - b).abs() / b.max(1e-300));
            }
        }
    }
    assert!(worst < 1e-12, "{worst}");
    let (l0, v0) = (light_tilted(0.3, 0.0), model(0.3, 0.3, 0.0));
    let mut rng = Rng::new(5, 5);
    for _ in 0..200 {
        let (wi, wo) = (
            uniform_sphere(rng.uniform(), rng.uniform()),
            uniform_sphere(rng.uniform(), rng.uniform()),
        );
        let p = point(wo, Some(2.0 * rng.uniform() - 1.0), [0.3, 0.6, 1.2]);
        assert_eq!(l0.eval_at(wi, &p), v0.eval_at(wi, &p));
    }
    // The peak of M_R about theta_i + theta_r = -2 alpha, as with the view tilted.
    let m = light_tilted(0.05, 3.0);
    for tr in [-30.0, 0.0, 40.0] {
        let peak = (0..=18_000)
            .map(|k| -90.0 + 0.01 * k as f64)
            .max_by(|a, b| {
                let f = |ti: f64| m.longitudinal(0, deg(ti), deg(tr), 0.0);
                f(*a).total_cmp(&f(*b))
            })
            .unwrap();
        assert!((peak - (-6.0 - tr)).abs() < 1.0, "theta_r {tr}: {peak}");
    }
}

/// The furnace of the light-tilted model (sigma_a = 0, far field): 1 +- 0.002 in the normal
/// plane; away from it the tilted light angle leaves M_p no longer a unit density in
/// theta_i and the furnace departs from 1 oddly in theta_r (what one side gains the other
/// loses), by at most 3.5 % for |theta_r| <= 45 deg over the roughness range, as in Cycles.
/// Toward grazing views it goes far from 1 (printed).
#[test]
fn light_tilt_furnace_is_one_in_the_normal_plane_and_odd_about_it() {
    for bm in [0.1, 0.3, 0.9] {
        let m = light_tilted(bm, 2.0);
        let (nt, np) = if bm < 0.2 { (720, 360) } else { (240, 120) };
        let f0 = furnace_far(&m, 0.0, nt, np);
        assert!((f0 - 1.0).abs() < 0.002, "beta_m {bm} theta_r 0: {f0}");
        for tr in [20.0, 45.0] {
            let (fp, fm) = (
                furnace_far(&m, deg(tr), nt, np),
                furnace_far(&m, deg(-tr), nt, np),
            );
            println!(
                "light-tilted furnace, beta_m {bm}: {fm:.4} at -{tr} deg, {fp:.4} at +{tr} deg"
            );
            assert!(
                (fp - 1.0).abs() < 0.035 && (fm - 1.0).abs() < 0.035,
                "beta_m {bm} theta_r +-{tr}: {fp} {fm}"
            );
            assert!(
                ((fp - 1.0) + (fm - 1.0)).abs() < 0.005,
                "beta_m {bm} theta_r +-{tr}: not odd, {fp} {fm}"
            );
        }
        let grazing = furnace_far(&m, deg(89.0), nt, np);
        println!("light-tilted furnace, beta_m {bm}: {grazing:.3} at theta_r = 89 deg");
        assert!(grazing.is_finite() && grazing > 0.0);
    }
}

/// With the light tilted the sampler still draws about the view-tilted lobe; its pdf is its own
/// density, so eval cos / pdf averages to the integral of eval cos over the sphere (the path
/// tracer's estimate is unbiased): 100 000 draws against the quadrature, within 4 standard
/// errors, per offset and far field.
#[test]
fn light_tilt_sampling_is_unbiased() {
    let m = light_tilted(0.3, 2.0);
    let mut rng = Rng::new(11, 3);
    for (tr, h) in [(20.0, Some(0.3)), (-65.0, Some(-0.8)), (40.0, None)] {
        let p = point(dir(deg(tr), 0.4), h, [0.2, 0.5, 1.0]);
        let (nt, np) = if h.is_some() { (400, 600) } else { (240, 240) };
        let exact: f64 = sphere(nt, np, -PI, 2.0 * PI)
            .iter()
            .map(|&(t, ph, w)| w * t.cos() * m.eval_at(dir(t, ph), &p)[0])
            .sum();
        let n = 100_000;
        let (mut sum, mut sum2) = (0.0, 0.0);
        for _ in 0..n {
            let wi = m.sample(&p, &mut rng).expect("a direction");
            let x = m.eval_at(wi, &p)[0] * (1.0 - wi.dot(U).powi(2)).sqrt() / m.pdf(&p, wi);
            sum += x;
            sum2 += x * x;
        }
        let mean = sum / n as f64;
        let se = ((sum2 / n as f64 - mean * mean) / n as f64).sqrt();
        println!("theta_r {tr} h {h:?}: sampled {mean:.5} +- {se:.5}, quadrature {exact:.5}");
        assert!(
            (mean - exact).abs() < 4.0 * se + 1e-3 * exact,
            "{mean} vs {exact}"
        );
    }
}

/// The far field over the visible offsets (`Chiang::with_visible_offsets`) is the average of
/// the per-offset lobes over h with the density (1 - a h^2) / (1 - a / 3): checked against a
/// brute-force average of `eval_at` over 4000 offsets, for R and TT (TRT's slot also holds the
/// residual lobe, which keeps the uniform average), at several views and absorptions; a = 0
/// gives the model itself.
#[test]
fn visible_offset_far_field_is_the_weighted_offset_average() {
    use melanin_physics::chiang::{Chiang, ChiangParams};
    use melanin_physics::fiber_model::{FiberModel, ScatterPoint};
    let base = Chiang::new(ChiangParams::default());
    let a = 0.2;
    let weighted = base.with_visible_offsets(a);
    let same = base.with_visible_offsets(0.0);
    let u = glam::DVec3::new(0.0, -1.0, 0.0);
    let wo = glam::DVec3::new(0.1, 0.05, 1.0).normalize();
    for wi in [
        glam::DVec3::new(-0.3, 0.45, 0.84),
        glam::DVec3::new(0.6, -0.2, 0.5),
        glam::DVec3::new(0.2, 0.3, -0.9),
    ] {
        let wi = wi.normalize();
        for sigma in [0.0, 0.3, 2.0] {
            let sig = [sigma; 3];
            for lobes in [[true, false, false], [false, true, false]] {
                let n = 4000;
                let mut brute = 0.0;
                for k in 0..n {
                    let h = -1.0 + 2.0 * (k as f64 + 0.5) / n as f64;
                    let p = ScatterPoint {
                        tangent: u,
                        wo,
                        h: Some(h),
                        sigma_a: sig,
                        weight: [1.0; 3],
                    };
                    let v = (1.0 - a * h * h) / (1.0 - a / 3.0);
                    brute += v * base.eval_at_masked(wi, &p, lobes)[0] / n as f64;
                }
                let far = |m: &Chiang| {
                    let p = ScatterPoint {
                        tangent: u,
                        wo,
                        h: None,
                        sigma_a: sig,
                        weight: [1.0; 3],
                    };
                    m.eval_at_masked(wi, &p, lobes)[0]
                };
                let got = far(&weighted);
                assert!(
                    (got - brute).abs() <= 1e-3 * brute + 1e-4,
                    "wi {wi:?} sigma {sigma} lobes {lobes:?}: table {got}, brute force {brute}"
                );
                assert_eq!(far(&same), far(&base), "falloff 0 is the model itself");
                assert!(got.is_finite() && got >= 0.0);
            }
        }
    }
}
