//! Stress tests of Marschner 2003 single scattering (physics/src/fiber.rs, marschner.rs): random
//! fibre parameters over their whole valid range, random and degenerate directions, sigma_a from
//! 0 to 1e3 per channel. Properties: finite and non-negative everywhere; the RGB call equals
//! three single-channel calls; symmetry in phi and reciprocity; R independent of sigma_a; TT and
//! TRT non-increasing in sigma_a; azimuthal energy <= 1 without the glint; `validate` rejects
//! what it must and a validated set never yields NaN.
//!
//! Case count: 128 per property (48 for the energy integral) unless the PROPTEST_CASES environment variable says otherwise.
mod stress_common;
use glam::DVec3;
use melanin_physics::fiber::FiberParams;
use melanin_physics::marschner::{FiberAngles, Lobe, Marschner};
use proptest::prelude::*;
use std::f64::consts::{FRAC_PI_2, PI};
use stress_common::{config, deg, valid_params};

/// theta in [-pi/2, pi/2] with the poles and 0 drawn often.
fn theta() -> impl Strategy<Value = f64> {
    prop_oneof![
        1 => Just(FRAC_PI_2),
        1 => Just(-FRAC_PI_2),
        1 => Just(0.0),
        1 => Just(FRAC_PI_2 - 1e-9),
        6 => -FRAC_PI_2..=FRAC_PI_2,
    ]
}

/// phi over [-pi, pi] plus values that need wrapping.
fn phi() -> impl Strategy<Value = f64> {
    prop_oneof![
        1 => Just(0.0),
        1 => Just(PI),
        1 => Just(-PI),
        1 => -100.0f64..100.0,
        6 => -PI..=PI,
    ]
}

/// sigma_a per channel in [0, 1e3]: zero, tiny, log-uniform, uniform, the end.
fn sigma() -> impl Strategy<Value = f64> {
    prop_oneof![
        1 => Just(0.0),
        1 => Just(1e3),
        3 => (-8.0f64..3.0).prop_map(|e| 10f64.powf(e)),
        3 => 0.0f64..1e3,
    ]
}

fn angles() -> impl Strategy<Value = FiberAngles> {
    (theta(), theta(), phi()).prop_map(|(theta_i, theta_r, phi)| FiberAngles {
        theta_i,
        theta_r,
        phi,
    })
}

/// A direction: random unit-ish vectors plus the degenerate ones (zero, NaN, along the axes).
fn direction() -> impl Strategy<Value = DVec3> {
    prop_oneof![
        6 => (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0).prop_map(|(x, y, z)| DVec3::new(x, y, z)),
        1 => Just(DVec3::Y),
        1 => Just(-DVec3::Y),
        1 => Just(DVec3::Z),
        1 => Just(DVec3::ZERO),
        1 => Just(DVec3::new(f64::NAN, 0.0, 1.0)),
        1 => Just(DVec3::new(1e-300, 0.0, 0.0)),
        1 => Just(DVec3::new(1e300, 1e300, 0.0)),
    ]
}

fn ok(v: f64) -> bool {
    v.is_finite() && v >= 0.0
}

/// |a - b| within `rel` of the larger plus a tiny absolute floor.
fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()) + 1e-300
}

// 128 cases: every case builds a Marschner model, whose energy table takes 1-2 ms.
proptest! {
    #![proptest_config(config(128))]

    /// eval, lobes, lobes_rgb, azimuthal (all lobes), azimuthal_rgb, longitudinal: finite, >= 0;
    /// and lobes_rgb is exactly three single-channel `lobes` calls, `eval` their sum.
    #[test]
    fn everything_finite_non_negative_and_rgb_matches_scalar(
        p in valid_params(), a in angles(), s in [sigma(), sigma(), sigma()],
        v in prop_oneof![Just(0.0), Just(-1.0), Just(f64::NAN), 0.0f64..1.0],
    ) {
        prop_assert!(p.validate().is_ok(), "{p:?}: {:?}", p.validate());
        let m = Marschner::new(p);
        let rgb = m.lobes_rgb(&a, s);
        for c in 0..3 {
            let single = m.lobes(&a, s[c]);
            let e = m.eval(&a, s[c]);
            prop_assert!(ok(e), "eval {e} at {a:?} sigma {} {p:?}", s[c]);
            prop_assert!(close(e, single.iter().sum(), 1e-12), "eval {e} vs {single:?}");
            for l in 0..3 {
                prop_assert!(ok(rgb[l][c]), "lobe {l} ch {c}: {} at {a:?} {s:?} {p:?}", rgb[l][c]);
                prop_assert!(
                    close(rgb[l][c], single[l], 1e-12),
                    "lobe {l} ch {c}: rgb {} vs single {} at {a:?} {s:?} {p:?}", rgb[l][c], single[l]
                );
            }
        }
        let td = a.theta_d();
        let az = m.azimuthal_rgb(td, a.phi, s);
        for lobe in Lobe::ALL {
            let n = m.azimuthal(lobe, td, a.phi, s[0]);
            prop_assert!(ok(n), "{lobe:?} N = {n} at td {td} phi {} {p:?}", a.phi);
            prop_assert!(close(n, az[lobe.index()][0], 1e-12), "{lobe:?}: {n} vs {:?}", az[lobe.index()]);
            let mp = m.longitudinal(lobe, a.theta_i, a.theta_r, v);
            prop_assert!(ok(mp), "{lobe:?} M = {mp} at {a:?}, extra variance {v}");
        }
    }

    /// Symmetry in phi (S(phi) = S(-phi): the fibre is a mirror-symmetric cylinder) and
    /// reciprocity (S(theta_i, theta_r, phi) = S(theta_r, theta_i, phi)).
    #[test]
    fn symmetric_in_phi_and_reciprocal(p in valid_params(), a in angles(), s in sigma()) {
        let m = Marschner::new(p);
        let x = m.lobes(&a, s);
        let mirrored = m.lobes(&FiberAngles { phi: -a.phi, ..a }, s);
        let swapped = m.lobes(&FiberAngles { theta_i: a.theta_r, theta_r: a.theta_i, phi: a.phi }, s);
        for l in 0..3 {
            // 1e-6: the two evaluations solve mirror-image cubics, each to ~1e-12.
            prop_assert!(close(x[l], mirrored[l], 1e-6), "lobe {l}: {} vs -phi {} at {a:?} s {s} {p:?}", x[l], mirrored[l]);
            prop_assert!(close(x[l], swapped[l], 1e-9), "lobe {l}: {} vs swapped {} at {a:?} s {s} {p:?}", x[l], swapped[l]);
        }
    }

    /// R never enters the fibre: independent of sigma_a, bit for bit. TT and TRT only lose light
    /// as sigma_a grows (every root's A(p, h) carries exp(-sigma_a l) with l >= 0).
    #[test]
    fn absorption_acts_on_tt_trt_monotonically(
        p in valid_params(), a in angles(), s1 in sigma(), s2 in sigma(),
    ) {
        let m = Marschner::new(p);
        let (lo, hi) = if s1 <= s2 { (s1, s2) } else { (s2, s1) };
        let x = m.lobes(&a, lo);
        let y = m.lobes(&a, hi);
        let z = m.lobes(&a, 0.0);
        prop_assert_eq!(x[0], z[0], "R depends on sigma_a at {:?} {:?}", a, p);
        prop_assert_eq!(y[0], z[0]);
        for l in 1..3 {
            prop_assert!(y[l] <= x[l] * (1.0 + 1e-12) + 1e-300,
                "lobe {l} grew with sigma_a: {} at {lo} -> {} at {hi}, {a:?} {p:?}", x[l], y[l]);
            prop_assert!(x[l] <= z[l] * (1.0 + 1e-12) + 1e-300);
        }
    }

    /// From arbitrary directions (including zero, NaN, along the tangent, huge and tiny
    /// vectors): angles in range, S finite and >= 0.
    #[test]
    fn directions_degenerate_or_not(
        p in valid_params(), wi in direction(), wo in direction(), t in direction(),
        s in [sigma(), sigma(), sigma()],
    ) {
        let m = Marschner::new(p);
        let a = FiberAngles::from_directions(wi, wo, t);
        prop_assert!(a.theta_i.abs() <= FRAC_PI_2 && a.theta_r.abs() <= FRAC_PI_2, "{a:?}");
        prop_assert!((-PI..PI).contains(&a.phi) || a.phi == PI, "{a:?}");
        let rgb = m.eval_rgb(wi, wo, t, s);
        for v in rgb {
            prop_assert!(ok(v), "S = {v} for wi {wi} wo {wo} t {t} {s:?} {p:?}");
        }
        // try_from_directions errs exactly on the zero / non-finite inputs.
        let bad = |v: DVec3| v.try_normalize().is_none();
        prop_assert_eq!(
            FiberAngles::try_from_directions(wi, wo, t).is_err(),
            bad(wi) || bad(wo) || bad(t)
        );
    }

    /// Eccentric fibres, one orientation at a time: N_TRT finite and >= 0 for any phi_h.
    #[test]
    fn oriented_trt_finite(
        p in valid_params(), td in theta(), ph in phi(), phi_h in -10.0f64..10.0, s in sigma(),
    ) {
        let m = Marschner::new(p);
        for lobe in Lobe::ALL {
            let n = m.azimuthal_oriented(lobe, td, ph, phi_h, s);
            prop_assert!(ok(n), "{lobe:?} {n} at td {td} phi {ph} phi_h {phi_h} {p:?}");
        }
        let e = m.eta_star(phi_h);
        prop_assert!(e.is_finite() && e > 1.0, "eta* = {e} for {p:?}");
    }

    /// Parameters drawn far outside the valid box: `validate` must say Err exactly when a field
    /// is out of its documented range, and whatever it accepts evaluates to finite S >= 0.
    #[test]
    fn validate_agrees_with_the_documented_ranges(
        eta in prop_oneof![Just(1.0), Just(f64::NAN), Just(f64::INFINITY), -1.0f64..6.0],
        ar in prop_oneof![Just(f64::NAN), -60.0f64..60.0],
        br in prop_oneof![Just(0.0), Just(-0.0), Just(f64::NAN), -5.0f64..60.0],
        kg in prop_oneof![Just(f64::INFINITY), -1.0f64..150.0],
        wc in prop_oneof![Just(0.0), -5.0f64..120.0],
        fade in prop_oneof![Just(0.0), -1.0f64..12.0],
        lim in prop_oneof![Just(0.0), Just(f64::NAN), -1.0f64..3.0],
        ecc in prop_oneof![Just(f64::NEG_INFINITY), 0.3f64..1.6],
        a in angles(), s in sigma(),
    ) {
        let p = FiberParams {
            eta, alpha_r: deg(ar), beta_r: deg(br), glint_scale: kg, caustic_width: deg(wc),
            caustic_fade: fade, caustic_limit: lim, eccentricity: ecc,
        };
        let in_range = eta > 1.0 && eta <= 4.0
            && ar.abs() <= 30.0
            && br > 0.0 && br <= 45.0
            && (0.0..=100.0).contains(&kg)
            && wc > 0.0 && wc <= 90.0
            && fade > 0.0 && fade <= 10.0
            && (0.0..=2.0).contains(&lim)
            && (0.75..=1.0 / 0.75).contains(&ecc);
        let v = p.validate();
        // The degree -> radian round trip can move a value exactly on a bound by an ulp.
        let on_bound = [ar.abs() - 30.0, br - 45.0, wc - 90.0].iter().any(|d| d.abs() < 1e-9);
        if !on_bound {
            prop_assert_eq!(v.is_ok(), in_range, "{:?}: {:?}", p, v);
        }
        if let Err(msg) = &v {
            prop_assert!(msg.message().contains("fibre parameter `"), "message names no field: {msg}");
        }
        if v.is_ok() {
            let m = Marschner::new(p);
            for x in m.lobes_rgb(&a, [s, 0.0, 1e3]).iter().flatten() {
                prop_assert!(ok(*x), "validated {p:?} gives {x} at {a:?}");
            }
        }
    }
}

proptest! {
    #![proptest_config(config(48))]

    /// Energy of the azimuthal scattering without the glint (k_G = 0, where N_TRT <= N_P(2)):
    /// for sigma_a = 0, int sum_p N_p dphi is the h-average of sum_p A_p <= 1 (plus 2 % for the
    /// midpoint rule). eta >= 1.16 only: below eta' = 1.1547 TT has a fold caustic (its
    /// dphi/dgamma = 6c/pi - 2 - 24 c gamma^2/pi^3 vanishes inside |gamma| < pi/2), whose
    /// integrable 1/sqrt singularity makes a 4096-point midpoint rule overshoot by up to 16 %
    /// (measured at eta 1.01: 1.16 at 4096 points, 0.990 .. 0.9997 from 65536 to 8.4M points,
    /// converging from below, so the model itself conserves energy there).
    #[test]
    fn azimuthal_energy_at_most_one_without_glint(
        p in valid_params(), eta in 1.16f64..3.0, td in -1.4f64..1.4,
    ) {
        let m = Marschner::new(FiberParams { glint_scale: 0.0, eta, ..p });
        let n_phi = 4096;
        let dphi = 2.0 * PI / n_phi as f64;
        let mut total = 0.0;
        for k in 0..n_phi {
            let ph = -PI + (k as f64 + 0.5) * dphi;
            let n = m.azimuthal_rgb(td, ph, [0.0; 3]);
            total += (n[0][0] + n[1][0] + n[2][0]) * dphi;
        }
        prop_assert!(total.is_finite() && total <= 1.02, "int N dphi = {total} at td {td}, {p:?}");
    }
}

/// Eccentricities below the validated range (0.5 .. 0.75, the brief's lower end): `validate`
/// rejects them with a message naming the field, as its doc says (eta*_1 = 2 (eta - 1) a^2 -
/// eta + 2 falls to or below 1 for a <= 1/sqrt(2)).
#[test]
fn eccentricity_below_validate_range() {
    for a in [0.5, 0.6, 0.7, 0.749] {
        let p = FiberParams {
            eccentricity: a,
            ..FiberParams::default()
        };
        let e = p.validate().unwrap_err();
        assert!(e.message().contains("eccentricity"), "{e}");
    }
}

/// `Marschner::new` documents that "the functions stay finite for any finite parameters": check
/// that promise at the worst unvalidated corner the brief names (eccentricity 0.5, where the
/// eccentric index eta* of TRT drops to 0.45..0 and below 1).
#[test]
fn unvalidated_eccentric_fibre_stays_finite() {
    let mut worst = None;
    for eta in [1.1, 1.55, 2.0, 3.0] {
        let m = Marschner::new(FiberParams {
            eta,
            eccentricity: 0.5,
            ..FiberParams::default()
        });
        for i in 0..=36 {
            let td = -FRAC_PI_2 + PI * i as f64 / 36.0;
            for j in 0..=36 {
                let ph = -PI + 2.0 * PI * j as f64 / 36.0;
                let n = m.azimuthal(Lobe::TRT, td, ph, 0.5);
                if !ok(n) && worst.is_none() {
                    worst = Some((eta, td, ph, n));
                }
            }
        }
    }
    assert!(
        worst.is_none(),
        "first non-finite N_TRT (eta, theta_d, phi, N): {worst:?}"
    );
}
