//! Stress tests of Zinke 2008 dual scattering (physics/src/dual_scattering/) over random fibre
//! parameters, table resolutions, inclinations, sigma_a (0 .. 1e6, NaN, negative) and fibre
//! counts n (0 .. 1e3, +inf, NaN, negative): attenuations in [0, 1] with a_f + a_b <= 1,
//! non-increasing in sigma_a; shifts finite, variances >= 0; A_b in [0, 5/8], Delta_b in
//! [-pi/2, pi/2], sigma_b finite > 0; forward transmittance in [0, 1], non-increasing in n;
//! shade, shade_rgb and every shading term finite and >= 0, also for degenerate directions.
//!
//! Each case builds its own table for random fibre parameters at a small random resolution
//! (a few ms); a few cases use the default resolution. Case count: 48 tables (4 at the default
//! resolution) x 64 queries each, unless PROPTEST_CASES sets the table count.
mod stress_common;
use glam::DVec3;
use melanin_physics::dual_scattering::{
    forward, Averages, DualScattering, DualScatteringTable, TableResolution,
};
use melanin_physics::fiber::FiberParams;
use melanin_physics::marschner::{FiberAngles, Lobe, Marschner};
use proptest::prelude::*;
use std::f64::consts::{FRAC_PI_2, PI};
use stress_common::{config, deg, valid_params};

/// A small table resolution, sometimes below the minimum (build sanitizes it), with at least
/// `min_sigma` columns in sigma_a. Fewer than ~16 columns used to trip the NaN of
/// `coarse_sigma_columns_give_nan_shading` (fixed: physics/src/monotone.rs).
fn small_resolution(min_sigma: usize) -> impl Strategy<Value = TableResolution> {
    (
        prop_oneof![Just(0usize), 3usize..25],
        prop_oneof![Just(min_sigma.max(1)), min_sigma.max(3)..24],
        prop_oneof![Just(-1.0), Just(f64::NAN), Just(1e3), 1.0f64..1e4],
        3usize..12,
        prop_oneof![Just(0usize), 4usize..64],
        prop_oneof![Just(0usize), 2usize..8],
        prop_oneof![Just(1usize), 16usize..80],
    )
        .prop_map(
            |(n_theta, n_sigma, sigma_max, n_theta_d, n_phi, n_window, n_theta_r)| {
                TableResolution {
                    n_theta,
                    n_sigma,
                    sigma_max,
                    n_theta_d,
                    n_phi,
                    n_window,
                    n_theta_r,
                }
            },
        )
}

fn theta() -> impl Strategy<Value = f64> {
    prop_oneof![
        1 => Just(FRAC_PI_2),
        1 => Just(-FRAC_PI_2),
        1 => Just(0.0),
        6 => -FRAC_PI_2..=FRAC_PI_2,
    ]
}

/// sigma_a: 0, tiny, log-uniform to 1e6 (past the table's end), NaN, negative.
fn sigma() -> impl Strategy<Value = f64> {
    prop_oneof![
        2 => Just(0.0),
        1 => Just(f64::NAN),
        1 => Just(-1.0),
        1 => Just(f64::INFINITY),
        6 => (-6.0f64..6.0).prop_map(|e| 10f64.powf(e)),
    ]
}

/// Fibres crossed toward the light: 0, fractional, integer, large, infinite, NaN, negative.
fn fibres() -> impl Strategy<Value = f64> {
    prop_oneof![
        2 => Just(0.0),
        1 => Just(1.0),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NAN),
        1 => Just(-3.0),
        2 => 0.0f64..2.0,
        2 => 0.0f64..1e3,
    ]
}

#[derive(Clone, Debug)]
struct Query {
    theta_i: f64,
    theta_r: f64,
    phi: f64,
    sigma: [f64; 3],
    n: f64,
}

fn query() -> impl Strategy<Value = Query> {
    (
        theta(),
        theta(),
        prop_oneof![Just(0.0), Just(PI), -PI..PI, -50.0f64..50.0],
        [sigma(), sigma(), sigma()],
        fibres(),
    )
        .prop_map(|(theta_i, theta_r, phi, sigma, n)| Query {
            theta_i,
            theta_r,
            phi,
            sigma,
            n,
        })
}

/// A direction: random, zero, along the y axis, or NaN.
fn direction() -> impl Strategy<Value = DVec3> {
    prop_oneof![
        4 => (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0).prop_map(|(x, y, z)| DVec3::new(x, y, z)),
        1 => Just(DVec3::ZERO),
        1 => Just(DVec3::Y),
        1 => Just(DVec3::new(f64::NAN, 1.0, 0.0)),
    ]
}

fn ok(v: f64) -> bool {
    v.is_finite() && v >= 0.0
}

/// Every promise the table and the shading make for one query.
fn check_query(ds: &DualScattering, q: &Query) -> Result<(), TestCaseError> {
    let t = &ds.table;
    for &s in &q.sigma {
        let av = t.averages(q.theta_i, s);
        check_averages(&av, q.theta_i, s)?;
        let b = t.backscatter(q.theta_i, s);
        prop_assert!(
            ok(b.a_b) && b.a_b <= 0.625 + 1e-12,
            "A_b {} at theta {} sigma {s}",
            b.a_b,
            q.theta_i
        );
        prop_assert!(
            b.delta_b.is_finite() && b.delta_b.abs() <= FRAC_PI_2,
            "{b:?}"
        );
        prop_assert!(b.sigma_b.is_finite() && b.sigma_b > 0.0, "{b:?}");
        for lobe in Lobe::ALL {
            let w = t.azimuthal_average(lobe, q.theta_r - q.theta_i, q.phi, s);
            prop_assert!(ok(w), "N^G {lobe:?} = {w} at {q:?}");
        }
        let fw = ds.forward_for(q.theta_i, s, q.n);
        prop_assert!((0.0..=1.0).contains(&fw.transmittance), "{fw:?}");
        prop_assert!((0.0..=1.0).contains(&fw.direct_fraction), "{fw:?}");
        prop_assert!(
            fw.direct_fraction <= fw.transmittance + 1e-12,
            "D > T_f: {fw:?}"
        );
        prop_assert!(fw.sigma_f_sq >= 0.0, "{fw:?}");
        let a = FiberAngles {
            theta_i: q.theta_i,
            theta_r: q.theta_r,
            phi: q.phi,
        };
        let terms = ds.terms(&a, s, q.n);
        for (name, v) in [
            ("direct_single", terms.direct_single),
            ("direct_back", terms.direct_back),
            ("scattered_forward", terms.scattered_forward),
            ("scattered_back", terms.scattered_back),
        ] {
            prop_assert!(ok(v), "{name} = {v} at {q:?} sigma {s}: {terms:?}");
        }
        let shade = ds.shade(&a, s, q.n);
        prop_assert!(ok(shade), "shade {shade} at {q:?} sigma {s}");
        prop_assert!(
            (shade - terms.total()).abs() <= 1e-12 * shade.max(1.0),
            "shade {shade} != terms total {}",
            terms.total()
        );
    }
    Ok(())
}

fn check_averages(av: &Averages, theta: f64, s: f64) -> Result<(), TestCaseError> {
    prop_assert!(
        (0.0..=1.0).contains(&av.a_f) && (0.0..=1.0).contains(&av.a_b),
        "attenuations {av:?} at theta {theta} sigma {s}"
    );
    prop_assert!(
        av.a_f + av.a_b <= 1.0 + 1e-9,
        "a_f + a_b = {} > 1 at theta {theta} sigma {s}",
        av.a_f + av.a_b
    );
    prop_assert!(
        av.alpha_f.is_finite() && av.alpha_b.is_finite(),
        "shifts {av:?}"
    );
    prop_assert!(ok(av.beta_f_sq) && ok(av.beta_b_sq), "variances {av:?}");
    Ok(())
}

proptest! {
    #![proptest_config(config(48))]

    /// Random fibres at small random (and out-of-range) resolutions, down to 3 sigma_a columns
    /// (where a subnormal secant used to give NaN slopes: `coarse_sigma_columns_give_nan_shading`).
    #[test]
    fn small_tables_keep_every_promise(
        p in valid_params(), res in small_resolution(3),
        queries in proptest::collection::vec(query(), 64),
    ) {
        let ds = DualScattering::with_resolution(Marschner::new(p), res);
        let r = ds.table.resolution();
        prop_assert!(r.validate().is_ok(), "sanitized {r:?}: {:?}", r.validate());
        for q in &queries {
            check_query(&ds, q)?;
        }
        // Every node too.
        for i in 0..r.n_theta {
            for j in 0..r.n_sigma {
                let av = ds.table.node(i, j).unwrap();
                check_averages(&av, i as f64, j as f64)?;
            }
        }
        prop_assert!(ds.table.node(r.n_theta, 0).is_none());
    }

    /// a_f and a_b never grow with sigma_a (every path only loses light, and the monotone cubic
    /// in s keeps that between the nodes); T_f never grows with n.
    #[test]
    fn attenuations_non_increasing(
        p in valid_params(), res in small_resolution(3), th in theta(),
        s in proptest::collection::vec((-6.0f64..4.0).prop_map(|e| 10f64.powf(e)), 2..24),
        n in proptest::collection::vec(0.0f64..50.0, 2..12),
    ) {
        let t = DualScatteringTable::build(&Marschner::new(p), res);
        let mut s = s;
        s.sort_by(f64::total_cmp);
        let mut prev = t.averages(th, 0.0);
        for &x in &s {
            let a = t.averages(th, x);
            prop_assert!(a.a_f <= prev.a_f + 1e-12 && a.a_b <= prev.a_b + 1e-12,
                "grew at theta {th}, sigma {x}: {prev:?} -> {a:?}");
            prev = a;
        }
        let mut n = n;
        n.sort_by(f64::total_cmp);
        let av = t.averages(th, s[0]);
        let mut last = 1.0;
        for &k in &n {
            let f = forward(av.a_f, av.beta_f_sq, k);
            prop_assert!(f.transmittance <= last + 1e-15, "T_f grew at n {k}: {last} -> {}", f.transmittance);
            last = f.transmittance;
        }
    }
}

proptest! {
    #![proptest_config(config(4))]

    /// The default resolution for random fibres, and shade_rgb from arbitrary directions
    /// (including zero, NaN and along the tangent).
    #[test]
    fn default_tables_and_directions(
        p in valid_params(), queries in proptest::collection::vec(query(), 64),
        dirs in proptest::collection::vec([direction(), direction(), direction()], 16),
    ) {
        let ds = DualScattering::new(Marschner::new(p));
        for q in &queries {
            check_query(&ds, q)?;
        }
        for (d, q) in dirs.iter().zip(&queries) {
            let rgb = ds.shade_rgb(d[0], d[1], d[2], q.sigma, q.n);
            for v in rgb {
                prop_assert!(ok(v), "shade_rgb {rgb:?} for {d:?} {q:?}");
            }
        }
    }
}

/// A valid table resolution with few sigma_a columns (n_sigma = 3, the minimum `validate`
/// accepts) and a valid fibre (eta 1.01): the N^G window values fall from 0.018 at sigma_a = 0 to
/// 4.2e-318 (subnormal) at the next column, and `monotone_slopes` (Fritsch-Carlson) divides a
/// normal tangent by that subnormal secant: a = m/d overflows to inf, tau = 3/sqrt(inf) = 0, and
/// the limited tangent tau * a * d is 0 * inf = NaN. The NaN reaches `shade` through the scattered
/// forward term. Fixed: the shared physics/src/monotone.rs limits with the overflow-free
/// m_i = 3 |d_i| m_i / hypot(m_i, m_i+1).
#[test]
fn coarse_sigma_columns_give_nan_shading() {
    let p = FiberParams {
        eta: 1.01,
        beta_r: deg(0.5),
        ..FiberParams::default()
    };
    p.validate().unwrap();
    let res = TableResolution {
        n_theta: 3,
        n_sigma: 3,
        sigma_max: 3814.0,
        n_theta_d: 10,
        n_phi: 4,
        n_window: 2,
        n_theta_r: 16,
    };
    res.validate().unwrap();
    let ds = DualScattering::with_resolution(Marschner::new(p), res);
    let a = FiberAngles {
        theta_i: -1.2,
        theta_r: 1.4,
        phi: 3.0,
    };
    let v = ds.shade(&a, 0.63, 2.0);
    assert!(ok(v), "shade = {v}: {:?}", ds.terms(&a, 0.63, 2.0));
}

/// `forward` at its documented edges: NaN / negative n is 0 crossings, +inf never arrives
/// (unless a_f = 1), NaN / out-of-range a_f is clamped.
#[test]
fn forward_edges() {
    for n in [f64::NAN, -1.0, 0.0, -0.0] {
        let f = forward(0.5, 0.01, n);
        assert_eq!(
            (f.direct_fraction, f.transmittance, f.sigma_f_sq),
            (1.0, 1.0, 0.0),
            "n {n}"
        );
    }
    let f = forward(0.5, 0.01, f64::INFINITY);
    assert_eq!((f.direct_fraction, f.transmittance), (0.0, 0.0));
    assert_eq!(forward(1.0, 0.01, f64::INFINITY).transmittance, 1.0);
    for a_f in [f64::NAN, -1.0, 2.0, f64::INFINITY] {
        let f = forward(a_f, f64::NAN, 2.5);
        assert!((0.0..=1.0).contains(&f.transmittance), "a_f {a_f}: {f:?}");
        assert!(f.sigma_f_sq >= 0.0 || f.sigma_f_sq.is_nan(), "{f:?}");
    }
    // A NaN variance must not leak into the shading: sigma_f^2 is reported as >= 0 or not at all.
    let f = forward(0.5, f64::NAN, 2.0);
    assert!(
        !f.sigma_f_sq.is_nan(),
        "forward(0.5, NaN, 2) gives sigma_f^2 = {}",
        f.sigma_f_sq
    );
}
