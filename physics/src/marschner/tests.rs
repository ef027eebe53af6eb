use super::energy::SCALE_INTERVALS;
use super::section::{cbrt_fast, cubic_roots};
use super::*;

/// The shortcut d = 1 on [one_lo, one_hi] gives exactly the table's interpolation, for a
/// table scaled only near the axis, one scaled inside the core, and one scaled at theta = 0.
#[test]
fn energy_scale_shortcut_matches_the_table() {
    let full = |e: &EnergyScale, t: f64| {
        let (j, f) = e.locate(t);
        e.d[j] + f * (e.d[j + 1] - e.d[j])
    };
    let core = Marschner::new(FiberParams {
        eta: 1.3,
        alpha_r: (-10f64).to_radians(),
        beta_r: 0.5f64.to_radians(),
        ..FiberParams::default()
    });
    let mut centre = EnergyScale::identity();
    let mut d = centre.d.clone();
    d[SCALE_INTERVALS] = 0.9;
    centre.set_table(d);
    assert!(centre.one_lo > centre.one_hi);
    let default = Marschner::new(FiberParams::default()).energy;
    // With the residual lobe the paper's form exceeds 1 from theta ~ 49 deg on (its albedo
    // there was 0.986 - 1.0 without it), so the default table is 1 on [-85, 48.6] deg.
    assert!(
        default.one_lo < -1.4 && default.one_hi > 0.8,
        "{} {}",
        default.one_lo,
        default.one_hi
    );
    for e in [&default, &core.energy, &centre] {
        for k in 0..=20000 {
            let t = -FRAC_PI_2 + PI * k as f64 / 20000.0;
            assert_eq!(e.at(t), full(e, t), "theta {t}");
        }
        for j in 0..e.d.len() {
            let t = EnergyScale::node(j);
            assert!((e.at(t) - e.d[j]).abs() < 1e-12, "node {j}");
        }
    }
    // Node 2n - 64 is theta = 90 deg - (64 ds)^2 = 44.5 deg.
    let j45 = 2 * SCALE_INTERVALS - 64;
    assert!((EnergyScale::node(j45).to_degrees() - 44.5).abs() < 0.1);
    assert!(
        core.energy.d[j45] < 1.0,
        "the core table is scaled at 44.5 deg"
    );
}

#[test]
fn try_new_refuses_what_new_would_clamp() {
    let bad = FiberParams {
        eccentricity: 0.2,
        ..FiberParams::default()
    };
    let err = Marschner::try_new(bad).expect_err("an eccentricity of 0.2 is outside the range");
    assert!(err.message().contains("eccentricity"), "{err}");
    assert!(Marschner::try_new(FiberParams {
        eta: f64::NAN,
        ..FiberParams::default()
    })
    .is_err());
    let ok = Marschner::try_new(FiberParams::default()).expect("the defaults are valid");
    assert_eq!(ok.params, Marschner::new(FiberParams::default()).params);
}

#[test]
fn residual_table_matches_the_quadrature() {
    // The whole table domain at 4 x 4 points per cell (node points and off-node ones),
    // against the direct 16-point quadrature; beyond the domain the model uses the
    // quadrature itself.
    let (mut worst_abs, mut worst_rel) = (0.0f64, 0.0f64);
    for &eta in &[1.3, 1.55, 2.0] {
        let m = Marschner::new(FiberParams {
            eta,
            ..FiberParams::default()
        });
        let table = m.residual_table.as_ref().expect("table");
        let (nt, nx) = (4 * ResidualTable::N_TD, 4 * ResidualTable::N_V);
        for i in 0..=nt {
            let td = ResidualTable::TD_MAX * i as f64 / nt as f64;
            let r0 = Section::new(eta, td).residual_mean(&[0.0])[0];
            for j in 0..=nx {
                let v = ResidualTable::v_max() * j as f64 / nx as f64;
                let sig = (ResidualTable::SIGMA_0 * v.exp_m1()).min(ResidualTable::SIGMA_MAX);
                let exact = Section::new(eta, td).residual_mean(&[sig])[0];
                for sign in [1.0, -1.0] {
                    let tab = table.lookup(sign * td, &[sig]).expect("inside the domain")[0];
                    let e = (tab - exact).abs();
                    worst_abs = worst_abs.max(e / r0);
                    if exact >= 1e-6 * r0 {
                        worst_rel = worst_rel.max(e / exact);
                    }
                }
            }
        }
        // Outside: the quadrature exactly.
        let sec = Section::new(eta, 1.35);
        assert_eq!(
            m.residual_mean(&sec, 1.35, &[0.3]),
            sec.residual_mean(&[0.3])
        );
        let sec = Section::new(eta, 0.4);
        assert_eq!(
            m.residual_mean(&sec, 0.4, &[150.0]),
            sec.residual_mean(&[150.0])
        );
    }
    eprintln!("residual table: worst error {worst_abs:.2e} of R(theta_d, 0), {worst_rel:.2e} relative where R >= 1e-6 R(theta_d, 0)");
    assert!(worst_abs <= ResidualTable::BOUND_ABS, "{worst_abs:e}");
    assert!(worst_rel <= ResidualTable::BOUND_REL, "{worst_rel:e}");
}

#[test]
fn residual_rule_is_accurate() {
    // The 8-point Gauss-Legendre h-average against a 4000-point midpoint rule, over theta_d
    // and sigma_a (white to black hair), and the closed form at sigma_a = 0: the geometric
    // series of (1-F)^2 F^(p-1) summed term by term.
    for &eta in &[1.3, 1.55, 2.0] {
        for k in 0..=9 {
            let td = (k as f64 * 10.0).to_radians().min(FRAC_PI_2 - 1e-6);
            let sec = Section::new(eta, td);
            for &sig in &[0.0, 0.3, 4.0, 20.0] {
                let gl = sec.residual_mean(&[sig])[0];
                let n = 4000;
                let hg = FRAC_PI_2 / n as f64;
                let (mut mid, mut series) = (0.0, 0.0);
                for i in 0..n {
                    let g = (i as f64 + 0.5) * hg;
                    let (sg, cg) = g.sin_cos();
                    let f = sec.fresnel(cg);
                    let t = (-sig * sec.chord(sg)).exp();
                    mid += (1.0 - f).powi(2) * f * f * t.powi(3) / (1.0 - f * t) * cg * hg;
                    let mut term = (1.0 - f).powi(2) * f * f * t.powi(3);
                    let mut acc = 0.0;
                    for _ in 0..200_000 {
                        acc += term;
                        term *= f * t;
                        if term < 1e-17 * acc {
                            break;
                        }
                    }
                    series += acc * cg * hg;
                }
                // Near grazing theta_d, F -> 1 and the series converges too slowly to sum.
                if k <= 8 {
                    assert!(
                        (mid - series).abs() <= 1e-12 + 1e-6 * series,
                        "closed form vs series: {mid} {series}"
                    );
                }
                assert!(
                    gl >= 0.0 && (gl - mid).abs() <= 1e-4 * mid + 1e-12,
                    "eta {eta} theta_d {td} sigma {sig}: GL {gl} vs {mid}"
                );
            }
        }
    }
}

#[test]
fn cbrt_fast_matches_cbrt() {
    for k in -3000..=3000 {
        for m in [1.0, 1.37, 2.9, 7.77] {
            let x = m * 10f64.powf(k as f64 / 10.0);
            for v in [x, -x] {
                let (a, b) = (cbrt_fast(v), v.cbrt());
                assert!(
                    (a - b).abs() <= 4.0 * f64::EPSILON * b.abs(),
                    "{v}: {a} vs {b}"
                );
            }
        }
    }
    assert_eq!(cbrt_fast(0.0), 0.0);
    assert!(cbrt_fast(f64::NAN).is_nan());
}

#[test]
fn cubic_roots_satisfy_the_cubic() {
    let mut out = [0.0; 3];
    for &(a, b) in &[(-0.1, -1.5), (-0.36, 0.68), (-1e-9, -2.0), (-0.2, 0.0)] {
        for k in 0..41 {
            let y = -3.0 + 6.0 * k as f64 / 40.0;
            let n = cubic_roots(a, b, y, &mut out);
            for &g in out.iter().take(n) {
                let r = a * g * g * g + b * g - y;
                assert!(
                    r.abs() < 1e-9 || g.abs() == FRAC_PI_2,
                    "a={a} b={b} y={y} g={g} r={r}"
                );
            }
        }
    }
}

#[test]
fn trt_root_count_follows_the_shape_of_the_cubic() {
    // eta' = 1.55: phi(2, gamma) runs from +0.337 (gamma = -pi/2) down to -0.357, up to
    // +0.357 (the caustic) and back to -0.337 (gamma = pi/2).
    let sec = Section::new(1.55, 0.0);
    let mut out = [0.0; 9];
    assert_eq!(solve_gamma(&sec, 2, 0.1, &mut out), 3);
    assert_eq!(solve_gamma(&sec, 2, 0.35, &mut out), 2);
    assert_eq!(solve_gamma(&sec, 2, 1.0, &mut out), 0);
    assert_eq!(solve_gamma(&sec, 1, 3.0, &mut out), 1);
    // TT exits only within [2c, 2 pi - 2c] (wrapped: |phi| >= 2c).
    assert_eq!(solve_gamma(&sec, 1, 0.2, &mut out), 0);
}
