//! Tests of the dual-scattering approximation (Zinke et al. 2008): the tabulated averages
//! against direct quadrature and the white furnace, the closed forms of the backscatter against
//! their path sums and limits, the forward transmittance, the energy of f_back and of the
//! scattered terms, finiteness of the shading over the whole domain, and how the shading
//! changes with eumelanin.
//!
//! Measured figures are printed with `-- --nocapture`; the build time and the interpolation
//! error of the default table are reproduced by
//! `cargo run --release -p melanin-physics --example dual_scattering_table`.
use glam::DVec3;
use melanin_physics::absorption::sigma_a_rho;
use melanin_physics::dual_scattering::*;
use melanin_physics::fiber::FiberParams;
use melanin_physics::fiber_model::FiberModel;
use melanin_physics::marschner::{FiberAngles, Lobe, Marschner};
use std::f64::consts::{FRAC_PI_2, PI, TAU};
use std::sync::OnceLock;

fn model() -> Marschner {
    Marschner::new(FiberParams::default())
}

/// The default dual-scattering model, built once for all tests.
fn dual() -> &'static DualScattering {
    static DS: OnceLock<DualScattering> = OnceLock::new();
    DS.get_or_init(|| DualScattering::new(model()))
}

fn deg(d: f64) -> f64 {
    d.to_radians()
}

/// Deterministic uniform numbers in [0, 1) (a 64-bit LCG; tests must be reproducible).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// White-furnace albedo at light inclination `theta`: the integral of S cos^2(theta_r) over
/// theta_r in [-pi/2, pi/2] and phi in [-pi, pi] (full circle, no symmetry used), assembled
/// from `Marschner::eval` alone, independently of the table's factorised quadrature.
fn furnace(m: &Marschner, theta: f64, n_r: usize, n_phi: usize) -> f64 {
    let s = |tr, phi| {
        m.eval(
            &FiberAngles {
                theta_i: theta,
                theta_r: tr,
                phi,
            },
            0.0,
        )
    };
    energy(s, n_r, n_phi)
}

/// Energy of a BCSDF-like function f(theta_r, phi) for a fixed light: the integral of
/// f cos^2(theta_r) over theta_r and phi in [-pi, pi].
fn energy(f: impl Fn(f64, f64) -> f64, n_r: usize, n_phi: usize) -> f64 {
    let hr = PI / n_r as f64;
    let hp = TAU / n_phi as f64;
    let mut s = 0.0;
    for ir in 0..=n_r {
        let tr = -FRAC_PI_2 + hr * ir as f64;
        let w = if ir == 0 || ir == n_r { 0.5 } else { 1.0 };
        let c2 = tr.cos().powi(2);
        for ip in 0..n_phi {
            let phi = -PI + hp * (ip as f64 + 0.5);
            s += w * hr * hp * c2 * f(tr, phi);
        }
    }
    s
}

// ---------------------------------------------------------------------------------------------
// The table

/// a_f, a_b in [0, 1] and a_f + a_b <= 1 at every node, and between the nodes (the monotone
/// cubic never overshoots its nodes, so this holds on a dense off-grid sweep too).
#[test]
fn attenuations_in_unit_interval_over_the_whole_table() {
    let t = &dual().table;
    let r = t.resolution();
    for i in 0..r.n_theta {
        for j in 0..r.n_sigma {
            let a = t.node(i, j).unwrap();
            assert!(
                (0.0..=1.0).contains(&a.a_f),
                "a_f {} at node ({i}, {j})",
                a.a_f
            );
            assert!(
                (0.0..=1.0).contains(&a.a_b),
                "a_b {} at node ({i}, {j})",
                a.a_b
            );
            assert!(
                a.a_f + a.a_b <= 1.0 + 1e-12,
                "a_f + a_b {} at node ({i}, {j})",
                a.a_f + a.a_b
            );
        }
    }
    for it in 0..=360 {
        let th = deg(-90.0 + 0.5 * it as f64);
        for js in 0..=120 {
            let s = (9.0 * js as f64 / 120.0).exp_m1(); // 0 .. 8100, past sigma_max
            let a = t.averages(th, s);
            assert!(a.a_f >= 0.0 && a.a_b >= 0.0, "negative at {th} {s}: {a:?}");
            assert!(
                a.a_f + a.a_b <= 1.0 + 1e-12,
                "a_f + a_b {} at {th} {s}",
                a.a_f + a.a_b
            );
            assert!(
                a.beta_f_sq > 0.0 && a.beta_b_sq > 0.0,
                "variance at {th} {s}: {a:?}"
            );
        }
    }
    assert!(
        t.averages(f64::NAN, 1.0).a_f.is_nan(),
        "NaN theta must stay NaN"
    );
}

/// Absorption only removes light: a_f and a_b are non-increasing in sigma_a at every row, on
/// the nodes and between them.
#[test]
fn attenuations_non_increasing_in_sigma_a() {
    let t = &dual().table;
    for it in 0..=180 {
        let th = deg(-90.0 + it as f64);
        let mut prev = t.averages(th, 0.0);
        for js in 1..=600 {
            let s = (8.0 * js as f64 / 600.0).exp_m1();
            let a = t.averages(th, s);
            assert!(
                a.a_f <= prev.a_f + 1e-14,
                "a_f rises at theta {th} sigma {s}: {} > {}",
                a.a_f,
                prev.a_f
            );
            assert!(
                a.a_b <= prev.a_b + 1e-14,
                "a_b rises at theta {th} sigma {s}: {} > {}",
                a.a_b,
                prev.a_b
            );
            prev = a;
        }
    }
}

/// At sigma_a = 0, a_f + a_b is the white-furnace albedo of S (computed here from
/// `Marschner::eval` over the full circle of phi). The table also caps rows at 1; since the
/// Marschner model's reciprocal energy scaling the albedo stays <= 1 up to the axis, so the cap
/// only absorbs quadrature error there.
#[test]
fn albedo_at_zero_absorption_is_the_white_furnace() {
    let m = model();
    let t = &dual().table;
    println!("theta   furnace   a_f + a_b   a_f      a_b");
    for &d in &[
        -89.0, -87.0, -80.0, -60.0, -33.3, 0.0, 17.0, 45.0, 71.3, 85.0, 89.5,
    ] {
        let th = deg(d);
        let f = furnace(&m, th, 360, 240);
        let a = t.averages(th, 0.0);
        println!(
            "{d:6.1}  {f:.5}   {:.5}     {:.4}   {:.4}",
            a.a_f + a.a_b,
            a.a_f,
            a.a_b
        );
        let want = f.min(1.0);
        // Tolerance: quadrature ~1e-5, table interpolation in theta up to ~1e-3 near the poles.
        let tol = if d.abs() > 80.0 { 1e-2 } else { 1e-3 };
        assert!(
            (a.a_f + a.a_b - want).abs() < tol,
            "theta {d}: a_f + a_b = {} but min(furnace, 1) = {want}",
            a.a_f + a.a_b
        );
    }
    // Near the axis the model itself now conserves energy (marschner.rs energy scale).
    let near_axis = furnace(&m, deg(-89.0), 360, 240);
    assert!(near_axis <= 1.0 + 2e-3, "furnace at -89 deg = {near_axis}");
}

/// Direct quadrature (model evaluated at the exact theta_d and sigma_a) against the table at
/// off-grid points: the stated accuracy of the default table.
#[test]
fn table_matches_direct_quadrature_off_grid() {
    let m = model();
    let t = &dual().table;
    let q = Quadrature {
        n_theta_r: 360,
        n_phi: 240,
    };
    let mut rng = Lcg(2024);
    let mut worst = [0.0f64; 4];
    for k in 0..14 {
        // theta within +-85 deg; sigma_a from 0 to ~150 (log-uniform in 1 + sigma_a).
        let th = deg(-85.0 + 170.0 * rng.next());
        let s = if k == 0 {
            0.0
        } else {
            (5.0 * rng.next()).exp_m1()
        };
        let d = averages_by_quadrature(&m, th, s, q);
        let a = t.averages(th, s);
        let e = [
            (a.a_f - d.a_f).abs(),
            (a.a_b - d.a_b).abs(),
            (a.alpha_f - d.alpha_f)
                .abs()
                .max((a.alpha_b - d.alpha_b).abs()),
            (a.beta_f_sq.sqrt() - d.beta_f_sq.sqrt())
                .abs()
                .max((a.beta_b_sq.sqrt() - d.beta_b_sq.sqrt()).abs()),
        ];
        for (w, v) in worst.iter_mut().zip(e) {
            *w = w.max(v);
        }
        assert!(
            e[0] < 1.5e-3 && e[1] < 1.5e-3,
            "theta {th} sigma {s}: table {a:?} direct {d:?}"
        );
        assert!(
            e[2] < deg(0.02) && e[3] < deg(0.02),
            "theta {th} sigma {s}: table {a:?} direct {d:?}"
        );
    }
    println!(
        "worst |da_f| {:.2e}, |da_b| {:.2e}, |dalpha| {:.2e} deg, |dbeta| {:.2e} deg",
        worst[0],
        worst[1],
        worst[2].to_degrees(),
        worst[3].to_degrees()
    );
}

/// The quadrature of the table is converged for the narrowest lobes the brief asks for
/// (beta_R = 2.5 deg, so beta_TT = 1.25 deg): a table built for that fibre agrees with a direct
/// quadrature of twice the resolution in both theta_r and phi.
#[test]
fn narrow_lobes_are_resolved() {
    let p = FiberParams {
        beta_r: deg(2.5),
        ..FiberParams::default()
    };
    let m = Marschner::new(p);
    let res = TableResolution {
        n_theta: 61,
        n_sigma: 16,
        ..TableResolution::default()
    };
    let t = DualScatteringTable::build(&m, res);
    let q = Quadrature {
        n_theta_r: 720,
        n_phi: 240,
    };
    // On the theta and sigma nodes, so that only the build's quadrature is tested.
    let thetas = t.theta_nodes();
    let sigmas = t.sigma_nodes();
    for &(i, j) in &[(30usize, 0usize), (20, 3), (45, 6), (10, 0)] {
        let d = averages_by_quadrature(&m, thetas[i], sigmas[j], q);
        let a = t.node(i, j).unwrap();
        assert!(
            (a.a_f - d.a_f).abs() < 5e-4 && (a.a_b - d.a_b).abs() < 5e-4,
            "theta {} sigma {}: table {a:?} direct {d:?}",
            thetas[i],
            sigmas[j]
        );
    }
}

/// As sigma_a -> infinity only R is left: beyond sigma_max the table returns the last column,
/// which equals R's own forward and backward shares and R's shift and width.
#[test]
fn infinite_absorption_leaves_only_r() {
    let m = model();
    let t = &dual().table;
    let q = Quadrature {
        n_theta_r: 360,
        n_phi: 240,
    };
    for &d in &[-60.0, 0.0, 30.0, 75.0] {
        let th = deg(d);
        let direct = averages_by_quadrature(&m, th, 1e9, q);
        for &s in &[1e3, 1e4, 1e12, f64::INFINITY] {
            let a = t.averages(th, s);
            assert!(
                (a.a_f - direct.a_f).abs() < 1e-3,
                "theta {d} sigma {s}: {a:?} vs {direct:?}"
            );
            assert!(
                (a.a_b - direct.a_b).abs() < 1e-3,
                "theta {d} sigma {s}: {a:?} vs {direct:?}"
            );
            assert!((a.alpha_f - m.lobe_shift(Lobe::R)).abs() < 1e-9, "{a:?}");
            assert!(
                (a.beta_b_sq - m.lobe_width(Lobe::R).powi(2)).abs() < 1e-9,
                "{a:?}"
            );
        }
        assert!(
            direct.a_f > 0.0 && direct.a_b > 0.0,
            "R scatters into both halves"
        );
    }
}

/// N^G, the window average of N_p over phi +- pi/2, against direct integration of
/// `Marschner::azimuthal`; at phi = pi it is the paper's constant forward-half average.
#[test]
fn window_average_matches_direct_integration() {
    let m = model();
    let t = &dual().table;
    let direct = |l: Lobe, td: f64, phi: f64, s: f64| {
        let n = 720;
        let h = PI / n as f64;
        let mut acc = 0.0;
        for k in 0..=n {
            let w = if k == 0 || k == n { 0.5 } else { 1.0 };
            acc += w * h * m.azimuthal(l, td, phi - FRAC_PI_2 + h * k as f64, s);
        }
        acc / PI
    };
    let mut rng = Lcg(99);
    let mut worst = 0.0f64;
    for _ in 0..12 {
        let td = deg(85.0 * rng.next()) * if rng.next() < 0.5 { -1.0 } else { 1.0 };
        let phi = PI * (2.0 * rng.next() - 1.0);
        let s = (4.0 * rng.next()).exp_m1();
        for l in Lobe::ALL {
            let d = direct(l, td, phi, s);
            let v = t.azimuthal_average(l, td, phi, s);
            worst = worst.max((v - d).abs());
            assert!(
                (v - d).abs() < 1e-3,
                "{l:?} td {td} phi {phi} s {s}: {v} vs {d}"
            );
        }
    }
    // phi = pi: (1/pi) int over the forward half.
    for &d in &[0.0, 30.0, 60.0] {
        for &s in &[0.0, 0.5] {
            let n = 1440;
            let h = PI / n as f64;
            let mut fwd = 0.0;
            for k in 0..=n {
                let phi = FRAC_PI_2 + 0.5 * h * k as f64;
                let w = if k == 0 || k == n { 0.5 } else { 1.0 };
                fwd += w * 0.5 * h * 2.0 * m.azimuthal(Lobe::TT, deg(d), phi, s);
            }
            let v = t.azimuthal_average(Lobe::TT, deg(d), PI, s);
            assert!(
                (v - fwd / PI).abs() < 1e-3,
                "theta_d {d} s {s}: {v} vs {}",
                fwd / PI
            );
        }
    }
    println!("worst |N^G - direct| {worst:.2e}");
}

#[test]
fn resolution_validation_and_tiny_tables() {
    assert!(TableResolution::default().validate().is_ok());
    let bad = TableResolution {
        n_theta: 1,
        ..TableResolution::default()
    };
    let e = bad.validate().unwrap_err();
    assert!(
        e.message().contains("n_theta") && e.message().contains(">= 3"),
        "{e}"
    );
    let bad = TableResolution {
        sigma_max: f64::NAN,
        ..TableResolution::default()
    };
    assert!(bad.validate().unwrap_err().message().contains("sigma_max"));
    // Out-of-range resolutions are brought into range, never a panic.
    let tiny = TableResolution {
        n_theta: 0,
        n_sigma: 0,
        sigma_max: -1.0,
        n_theta_d: 0,
        n_phi: 0,
        n_window: 0,
        n_theta_r: 0,
    };
    let s = tiny.sanitized();
    assert!(s.validate().is_ok(), "{s:?}");
    assert_eq!(s.n_phi % (2 * s.n_window), 0);
    let t = DualScatteringTable::build(&model(), tiny);
    let a = t.averages(0.3, 1.0);
    assert!(a.a_f.is_finite() && a.a_b.is_finite(), "{a:?}");
}

// ---------------------------------------------------------------------------------------------
// Closed forms

fn synthetic(a_f: f64, a_b: f64) -> Averages {
    Averages {
        a_f,
        a_b,
        alpha_f: deg(2.5),
        alpha_b: deg(-4.0),
        beta_f_sq: deg(4.0).powi(2),
        beta_b_sq: deg(10.0).powi(2),
    }
}

/// A_b's first term is the geometric series over i >= 1 forward crossings each way of the
/// paths with one backward scattering, and Delta_b's a_b -> 0 limit is their energy-weighted
/// mean shift alpha_b + 2 i alpha_f: both summed here path by path.
#[test]
fn backscatter_single_family_is_the_path_sum() {
    for &a_f in &[0.1, 0.5, 0.8, 0.95] {
        let a_b = 1e-7; // a_b^3 terms negligible
        let av = synthetic(a_f, a_b);
        let (mut w_sum, mut shift_sum) = (0.0, 0.0);
        for i in 1..20_000 {
            let w = a_b * a_f.powi(2 * i);
            w_sum += w;
            shift_sum += w * (av.alpha_b + 2.0 * i as f64 * av.alpha_f);
        }
        let b = av.backscatter(DENSITY_BACK);
        assert!(
            (b.a_b / w_sum - 1.0).abs() < 1e-6,
            "a_f {a_f}: A_b {} vs path sum {w_sum}",
            b.a_b
        );
        assert!(
            (b.delta_b - shift_sum / w_sum).abs() < 1e-6,
            "a_f {a_f}: Delta_b {} vs path mean {}",
            b.delta_b,
            shift_sum / w_sum
        );
        // sigma_b -> (1 + d_b a_f^2) sqrt(2 beta_f^2 + beta_b^2).
        let s1 = (2.0 * av.beta_f_sq + av.beta_b_sq).sqrt();
        assert!((b.sigma_b - (1.0 + DENSITY_BACK * a_f * a_f) * s1).abs() < 1e-9);
    }
    // The three-scattering term adds a_b^3 a_f^2 / (1 - a_f^2)^3.
    let av = synthetic(0.6, 0.3);
    let x: f64 = 0.36;
    let want = 0.3 * x / (1.0 - x) + 0.027 * x / (1.0 - x).powi(3);
    assert!((av.backscatter(0.7).a_b - want).abs() < 1e-12);
}

/// sigma_b is a weighted mean of the two path families' spreads (times 1 + d_b a_f^2), so it
/// lies between them; the printed denominator a_b + a_b^3 (2 beta_f + 3 beta_b) does not (and
/// changes with the unit of angle).
#[test]
fn sigma_b_lies_between_the_path_spreads() {
    let mut printed_escapes = false;
    for ia in 0..=20 {
        for ib in 0..=20 {
            let (a_f, a_b) = (ia as f64 / 20.0, ib as f64 / 20.0);
            for &(bf, bb) in &[(2.0, 5.0), (4.0, 10.0), (10.0, 30.0)] {
                let av = Averages {
                    beta_f_sq: deg(bf).powi(2),
                    beta_b_sq: deg(bb).powi(2),
                    ..synthetic(a_f, a_b)
                };
                let b = av.backscatter(DENSITY_BACK);
                let s1 = (2.0 * av.beta_f_sq + av.beta_b_sq).sqrt();
                let s3 = (2.0 * av.beta_f_sq + 3.0 * av.beta_b_sq).sqrt();
                let widen = 1.0 + DENSITY_BACK * a_f.min(1.0 - a_b).powi(2);
                let core = b.sigma_b / widen;
                assert!(
                    core >= s1 - 1e-12 && core <= s3 + 1e-12,
                    "{av:?}: {core} not in [{s1}, {s3}]"
                );
                if a_b > 0.0 {
                    let printed = (a_b * s1 + a_b.powi(3) * s3)
                        / (a_b + a_b.powi(3) * (2.0 * deg(bf) + 3.0 * deg(bb)));
                    printed_escapes |= printed > s3 * (1.0 + 1e-9);
                }
            }
        }
    }
    assert!(
        printed_escapes,
        "the printed formula was expected to leave [s1, s3] somewhere"
    );
}

/// Finite over the whole domain, including the limits the guards are for: a_f = 1 with a_b = 0
/// (0/0 in sigma_b, 1/0 in the series), a_f + a_b > 1 (a model excess), zero widths.
#[test]
fn backscatter_finite_everywhere() {
    for ia in 0..=40 {
        for ib in 0..=40 {
            let (a_f, a_b) = (ia as f64 / 36.0, ib as f64 / 36.0); // up to 1.11
            for &(bf, bb) in &[(0.0, 0.0), (0.5, 1.0), (4.0, 10.0), (30.0, 60.0)] {
                let av = Averages {
                    beta_f_sq: deg(bf).powi(2),
                    beta_b_sq: deg(bb).powi(2),
                    ..synthetic(a_f, a_b)
                };
                let b = av.backscatter(DENSITY_BACK);
                assert!(
                    b.a_b.is_finite() && b.delta_b.is_finite() && b.sigma_b.is_finite(),
                    "{av:?}: {b:?}"
                );
                assert!(
                    (0.0..=0.625 + 1e-12).contains(&b.a_b),
                    "A_b {} for {av:?}",
                    b.a_b
                );
                assert!(
                    b.delta_b.abs() <= FRAC_PI_2 && b.sigma_b >= 0.0,
                    "{av:?}: {b:?}"
                );
                let f = f_back(&b, 0.3, -0.2, 0.0);
                assert!(f.is_finite() && f >= 0.0, "{b:?}: {f}");
            }
        }
    }
    // And over the whole table, every node and off-grid, theta +-pi/2, sigma_a 0 .. 1e3.
    let t = &dual().table;
    let mut max_ab: f64 = 0.0;
    let mut max_delta: f64 = 0.0;
    for it in 0..=180 {
        let th = deg(-90.0 + it as f64);
        for js in 0..=100 {
            let s = (1e3f64.ln_1p() * js as f64 / 100.0).exp_m1();
            let b = t.backscatter(th, s);
            assert!(
                b.a_b.is_finite() && b.delta_b.is_finite() && b.sigma_b.is_finite(),
                "{th} {s}: {b:?}"
            );
            assert!(b.a_b >= 0.0 && b.sigma_b > 0.0, "{th} {s}: {b:?}");
            max_ab = max_ab.max(b.a_b);
            max_delta = max_delta.max(b.delta_b.abs());
        }
    }
    println!(
        "over the table: max A_b {max_ab:.4}, max |Delta_b| {:.2} deg",
        max_delta.to_degrees()
    );
}

/// The longitudinal density used for f_back is the model's own normalisation of M_p (where the
/// model's energy scale d is 1: theta in [-85, 48] deg for the default fibre with the residual
/// lobe p >= 3).
#[test]
fn longitudinal_density_is_the_models() {
    let m = model();
    for &(ti, tr, v) in &[(0.3, -0.2, 0.0), (-1.2, 0.35, 0.01), (0.4, -1.35, 0.2)] {
        for l in Lobe::ALL {
            let a = longitudinal_density(ti, tr, m.lobe_shift(l), m.lobe_width(l).powi(2) + v);
            let b = m.longitudinal(l, ti, tr, v);
            assert!(
                (a - b).abs() <= 1e-12 * b.abs().max(1e-300),
                "{l:?}: {a} vs {b}"
            );
        }
    }
}

/// With 1/cos^2(theta_d), a backscatter lobe on the specular cone (Delta_b = 0, narrow) has
/// energy 4 A_b at every inclination: 2 A_b / pi per unit azimuth times 2 pi, times the unit
/// area of g. With 1/cos(theta_d) it would be 4 A_b cos(theta).
#[test]
fn f_back_energy_is_four_a_b_on_the_specular_cone() {
    let b = Backscatter {
        a_b: 0.3,
        delta_b: 0.0,
        sigma_b: deg(0.5),
    };
    for &d in &[-75.0, -45.0, 0.0, 30.0, 60.0, 75.0] {
        let th = deg(d);
        let e = energy(|tr, _| f_back(&b, th, tr, 0.0), 5760, 1);
        assert!(
            (e / (4.0 * b.a_b) - 1.0).abs() < 0.01,
            "theta {d}: energy {e} vs {}",
            4.0 * b.a_b
        );
    }
    // The model's own lobes are shifted and wide, and lose or gain off the cone (reported).
    let t = &dual().table;
    print!("f_back energy / (4 A_b) with the table's Delta_b, sigma_b at sigma_a = 0:");
    for &d in &[-60.0, 0.0, 60.0] {
        let b = t.backscatter(deg(d), 0.0);
        let e = energy(|tr, _| f_back(&b, deg(d), tr, 0.0), 1440, 1);
        print!("  {d} deg: {:.3}", e / (4.0 * b.a_b));
    }
    println!();
}

/// The scattered single-scattering term with sigma_f^2 = 0 carries exactly the direct energy:
/// the window average keeps the integral of N over the circle. The paper's constant N^G (the
/// window at phi = pi for every phi) would not.
#[test]
fn scattered_terms_conserve_the_direct_energy() {
    let ds = dual();
    for &d in &[-40.0, 0.0, 35.0, 70.0] {
        let ti = deg(d);
        for &s in &[0.0, 0.3, 3.0] {
            let direct = energy(
                |tr, phi| {
                    ds.model.as_marschner().unwrap().eval(
                        &FiberAngles {
                            theta_i: ti,
                            theta_r: tr,
                            phi,
                        },
                        s,
                    )
                },
                360,
                240,
            );
            let spread = energy(
                |tr, phi| {
                    ds.single_scatter_spread(
                        &FiberAngles {
                            theta_i: ti,
                            theta_r: tr,
                            phi,
                        },
                        s,
                        0.0,
                    )
                },
                360,
                240,
            );
            assert!(
                (spread / direct - 1.0).abs() < 2e-3,
                "theta {d} sigma {s}: {spread} vs {direct}"
            );
            let constant = energy(
                |tr, _| {
                    ds.single_scatter_spread(
                        &FiberAngles {
                            theta_i: ti,
                            theta_r: tr,
                            phi: PI,
                        },
                        s,
                        0.0,
                    )
                },
                360,
                1,
            ) * TAU;
            if s == 0.0 {
                // All the light sent forward twice, none backward: a visible error.
                assert!(
                    (constant / direct - 1.0).abs() > 0.05,
                    "theta {d}: {constant} vs {direct}"
                );
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Forward transmittance

#[test]
fn forward_transmittance_in_unit_interval_and_non_increasing() {
    for &a_f in &[0.0, 0.05, 0.4, 0.9, 1.0] {
        let bf2 = deg(4.0).powi(2);
        let mut prev = forward(a_f, bf2, 0.0);
        assert_eq!(prev.transmittance, 1.0);
        assert_eq!(prev.direct_fraction, 1.0);
        for k in 1..=2000 {
            let n = k as f64 * 0.025; // 0 .. 50, real
            let f = forward(a_f, bf2, n);
            assert!((0.0..=1.0).contains(&f.transmittance), "{a_f} {n}: {f:?}");
            assert!(
                f.transmittance <= prev.transmittance + 1e-15,
                "{a_f} {n}: {f:?} after {prev:?}"
            );
            assert!(
                f.direct_fraction <= prev.direct_fraction
                    && f.direct_fraction <= f.transmittance + 1e-15
            );
            assert!((f.sigma_f_sq - n.max(1.0) * bf2).abs() < 1e-15);
            if n.fract() == 0.0 {
                assert!(
                    (f.transmittance - a_f.powi(n as i32)).abs() < 1e-12,
                    "{a_f} {n}: {f:?}"
                );
            }
            prev = f;
        }
    }
    assert_eq!(forward(0.5, 0.01, f64::NAN).direct_fraction, 1.0);
    assert_eq!(forward(0.5, 0.01, -3.0).transmittance, 1.0);
    assert_eq!(forward(0.5, 0.01, f64::INFINITY).transmittance, 0.0);
    assert_eq!(forward(1.7, 0.01, 2.0).transmittance, 1.0); // a_f clamped to 1
}

// ---------------------------------------------------------------------------------------------
// Shading

/// Finite and >= 0 over a sweep of the whole domain, grazing angles included; `terms` sums to
/// `shade`, and `shade_rgb` matches `shade` per channel.
#[test]
fn shade_finite_and_non_negative_everywhere() {
    let ds = dual();
    let angles = [
        -90.0, -89.9, -75.0, -40.0, -5.0, 0.0, 12.0, 50.0, 88.0, 90.0,
    ];
    let sigmas = [0.0, 1e-3, 0.1, 1.0, 10.0, 100.0, 1e3, 1e5];
    let ns = [0.0, 0.3, 1.0, 2.5, 10.0, 200.0];
    for &ti in &angles {
        for &tr in &angles {
            for k in 0..12 {
                let phi = -PI + TAU * k as f64 / 12.0;
                let a = FiberAngles {
                    theta_i: deg(ti),
                    theta_r: deg(tr),
                    phi,
                };
                for &s in &sigmas {
                    for &n in &ns {
                        let t = ds.terms(&a, s, n);
                        let v = ds.shade(&a, s, n);
                        assert!(v.is_finite() && v >= 0.0, "{a:?} s {s} n {n}: {v} {t:?}");
                        for p in [
                            t.direct_single,
                            t.direct_back,
                            t.scattered_forward,
                            t.scattered_back,
                        ] {
                            assert!(p.is_finite() && p >= 0.0, "{a:?} s {s} n {n}: {t:?}");
                        }
                        assert!(
                            (t.total() - v).abs() <= 1e-12 * v.max(1e-300),
                            "{t:?} vs {v}"
                        );
                    }
                }
            }
        }
    }
    // RGB from directions equals the per-channel shade.
    let (wi, wo, u) = (
        glam::DVec3::new(0.3, 0.4, 0.8),
        glam::DVec3::new(-0.2, 0.1, 1.0),
        glam::DVec3::new(0.0, 1.0, 0.1),
    );
    let a = FiberAngles::from_directions(wi, wo, u);
    let s = [0.2, 0.7, 2.0];
    for &n in &[0.0, 0.4, 3.0] {
        let rgb = ds.shade_rgb(wi, wo, u, s, n);
        for c in 0..3 {
            let v = ds.shade(&a, s[c], n);
            assert!(
                (rgb[c] - v).abs() <= 1e-12 * v.max(1e-300),
                "n {n} c {c}: {} vs {v}",
                rgb[c]
            );
        }
    }
}

/// At n = 0 the shading is the direct light only, and it is continuous as n leaves 0 (a mean
/// fibre count from a density grid must not switch the shading abruptly).
#[test]
fn shading_is_continuous_in_n() {
    let ds = dual();
    let a = FiberAngles {
        theta_i: deg(20.0),
        theta_r: deg(-10.0),
        phi: deg(150.0),
    };
    let t0 = ds.terms(&a, 0.3, 0.0);
    assert_eq!(t0.scattered_forward + t0.scattered_back, 0.0);
    let v0 = t0.total();
    let v = ds.shade(&a, 0.3, 1e-6);
    assert!((v - v0).abs() < 1e-5 * v0, "{v} vs {v0}");
    for k in 1..400 {
        let n = k as f64 * 0.01;
        let (lo, hi) = (ds.shade(&a, 0.3, n - 1e-7), ds.shade(&a, 0.3, n + 1e-7));
        assert!((hi - lo).abs() < 1e-4 * v0, "jump at n = {n}: {lo} -> {hi}");
    }
}

/// Absorption removes light: the energy the dual-scattering model sends toward all view
/// directions (shade / cos(theta_i), integrated like S) is non-increasing in rho_e for every
/// light inclination and fibre count, in every channel.
#[test]
fn reflected_energy_falls_as_eumelanin_grows() {
    let ds = dual();
    // Fine steps at small rho_e, where the backscatter lobe moves fastest.
    let rhos = [
        0.0, 0.01, 0.02, 0.03, 0.05, 0.08, 0.12, 0.2, 0.3, 0.5, 0.75, 1.0,
    ];
    for &ti in &[-50.0, 0.0, 30.0, 65.0] {
        for &n in &[0.0, 1.0, 4.0] {
            let mut prev = [f64::INFINITY; 3];
            for &rho in &rhos {
                let s = sigma_a_rho(rho, 0.0);
                let e = [0, 1, 2].map(|c| {
                    energy(
                        |tr, phi| {
                            let a = FiberAngles {
                                theta_i: deg(ti),
                                theta_r: tr,
                                phi,
                            };
                            ds.shade(&a, s[c], n) / deg(ti).cos()
                        },
                        72,
                        48,
                    )
                });
                for c in 0..3 {
                    assert!(
                        e[c] <= prev[c] * (1.0 + 1e-9),
                        "theta_i {ti} n {n} rho {rho} c {c}: {} > {}",
                        e[c],
                        prev[c]
                    );
                }
                prev = e;
            }
        }
    }
}

/// The radiance toward one view direction, per channel, as rho_e grows, over a dense random
/// sweep of geometries (grazing included) and n.
///
/// What holds: for rho_e >= 0.1 (pbrt's blonde, c = 0.3, is rho_e = 0.095) the radiance is
/// non-increasing up to 1e-5 (1/sr), the size of the rises found in the far tails of the
/// backscatter lobe (values ~1e-4 and below).
///
/// What does not: below rho_e = 0.1 (near-white fibres, a_f -> 1) the paper's backscatter
/// lobe is a single Gaussian whose mean Delta_b ~ 2 alpha_f / (1 - a_f^2) (20 - 33 deg at
/// sigma_a = 0) falls fast as absorption starts, and on the far side of that lobe f_back rises
/// faster than A_b falls: at grazing views on that side up to ~52% (45% with the paper's three lobes) of the radiance between
/// rho_e = 0 and 0.02 (theta_i = 29 deg, theta_r = -73 deg, phi = 161 deg), 0.016 (1/sr)
/// absolute at most. The physics is monotone (every path only loses light), the
/// paper's lumped lobe is not; this test bounds the defect so that it cannot grow unnoticed.
/// The energy (previous test) falls monotonically throughout.
#[test]
fn reflected_radiance_falls_as_eumelanin_grows() {
    let ds = dual();
    let mut rng = Lcg(7);
    let mut worst_light = (0.0f64, String::new());
    let mut worst_white = (0.0f64, 0.0f64, String::new());
    for _ in 0..600 {
        let a = FiberAngles {
            theta_i: deg(178.0 * rng.next() - 89.0),
            theta_r: deg(178.0 * rng.next() - 89.0),
            phi: PI * (2.0 * rng.next() - 1.0),
        };
        for &n in &[0.0, 0.5, 1.0, 3.0, 10.0] {
            let mut prev = [f64::INFINITY; 3];
            for k in 0..=50 {
                let rho = k as f64 / 50.0;
                let s = sigma_a_rho(rho, 0.0);
                let v = [0, 1, 2].map(|c| ds.shade(&a, s[c], n));
                for c in 0..3 {
                    let rise = v[c] - prev[c];
                    if rho > 0.1 {
                        if rise > worst_light.0 {
                            worst_light = (rise, format!("{a:?} n {n} rho {rho} channel {c}"));
                        }
                    } else if rise > 0.0 {
                        if prev[c] >= 0.01 && rise / prev[c] > worst_white.0 {
                            worst_white.0 = rise / prev[c];
                            worst_white.2 = format!("{a:?} n {n} rho {rho} channel {c}");
                        }
                        worst_white.1 = worst_white.1.max(rise);
                    }
                }
                prev = v;
            }
        }
    }
    println!(
        "rho_e > 0.1: largest rise {:.2e} ({}); rho_e <= 0.1: largest rise {:.1}% of values >= 0.01 ({}), {:.2e} absolute",
        worst_light.0,
        worst_light.1,
        100.0 * worst_white.0,
        worst_white.2,
        worst_white.1
    );
    assert!(
        worst_light.0 < 1e-5,
        "radiance rises by {:.2e} at {}",
        worst_light.0,
        worst_light.1
    );
    // Relative rise 45 % with Marschner's three lobes, 52 % with the residual lobe p >= 3 (the
    // default; 67 % if k_G were 1, with the absolute rise falling to 0.014): the
    // residual adds light at sigma_a = 0 that absorption removes fastest (T^3), which moves the
    // single-Gaussian backscatter lobe further as melanin starts.
    assert!(
        worst_white.0 < 0.55 && worst_white.1 < 0.025,
        "near-white rise {worst_white:?}"
    );
}

#[test]
fn count_cap_keeps_the_shading_within_its_bound() {
    // For n beyond the cap, shading with the cap differs from shading with n by at most
    // bound d_f times the scattered light's shading at T_f = 1 (DualScattering::count_cap).
    let ds = dual();
    let bound = 1e-3;
    let mut capped = 0;
    for &(rho_e, rho_p) in &[(0.02, 0.02), (0.07, 0.06), (0.2, 0.1), (0.5, 0.05)] {
        let sigma = sigma_a_rho(rho_e, rho_p);
        for ti in (-80..=80).step_by(20) {
            for tr in (-80..=80).step_by(20) {
                for phi in (0..=180).step_by(30) {
                    let a = FiberAngles {
                        theta_i: deg(ti as f64),
                        theta_r: deg(tr as f64),
                        phi: deg(phi as f64),
                    };
                    let cap = ds.count_cap(a.theta_i, sigma, bound);
                    assert!(cap >= 1);
                    for &sc in &sigma {
                        let tf = ds.forward_for(a.theta_i, sc, cap as f64).transmittance;
                        assert!(tf <= bound * (1.0 + 1e-12), "T_f {tf} at the cap {cap}");
                    }
                    if cap > 60 {
                        continue;
                    }
                    for n in [cap + 1, cap + 3, 2 * cap + 5] {
                        capped += 1;
                        for &sc in &sigma {
                            // Counts at or beyond the cap are shaded with n = infinity.
                            let full = ds.terms(&a, sc, n as f64);
                            let dropped = ds.terms(&a, sc, f64::INFINITY);
                            // The scattered shading per unit weight (T_f - D) d_f.
                            let g = (full.scattered_forward + full.scattered_back)
                                / ((full.transmittance - full.direct_fraction) * ds.d_f)
                                    .max(1e-300);
                            let diff = full.total() - dropped.total();
                            assert!(diff >= -1e-15, "dropping brightened: {diff}");
                            assert!(
                                diff <= bound * ds.d_f * g * (1.0 + 1e-9) + 1e-15,
                                "rho {rho_e} n {n} cap {cap}: {diff} > {}",
                                bound * ds.d_f * g
                            );
                        }
                    }
                }
            }
        }
    }
    assert!(capped > 1000, "{capped}");
    // d_f = 0: every n >= 1 shades the same, so the cap 1 is exact.
    let mut off = ds.clone();
    off.d_f = 0.0;
    let sigma = sigma_a_rho(0.07, 0.06);
    assert_eq!(off.count_cap(0.3, sigma, 0.0), 1);
    let (wi, wo, u) = (
        glam::DVec3::new(0.3, 0.5, 0.8),
        glam::DVec3::new(-0.2, 0.1, 1.0),
        glam::DVec3::Y,
    );
    for n in [2.0, 5.0, 40.0, f64::INFINITY] {
        assert_eq!(
            off.shade_rgb(wi, wo, u, sigma, n),
            off.shade_rgb(wi, wo, u, sigma, 1.0)
        );
    }
    // No bound: no cap.
    assert_eq!(ds.count_cap(0.3, sigma, 0.0), usize::MAX);
}

/// `shade_rgb_with_single` given the far-field single scattering is `shade_rgb` bit for bit;
/// given more single scattering it is brighter by exactly D (single difference) cos(theta_i),
/// and from one fibre on (D = 0) the single scattering does not matter.
#[test]
fn shading_with_a_given_single_scattering() {
    let ds = DualScattering::new(Marschner::new(FiberParams::default()));
    let u = glam::DVec3::new(0.0, 1.0, 0.0);
    let wi = glam::DVec3::new(-0.3, 0.45, 0.84).normalize();
    let wo = glam::DVec3::new(0.1, -0.2, 1.0).normalize();
    let sigma = [0.3, 0.6, 1.2];
    let a = FiberAngles::from_directions(wi, wo, u);
    let l = ds.model.lobes_rgb(&a, sigma);
    let far = [0, 1, 2].map(|c| l[0][c] + l[1][c] + l[2][c]);
    let cos_i = a.theta_i.cos();
    for n in [0.0, 0.25, 0.5, 1.0, 3.0] {
        let base = ds.shade_rgb(wi, wo, u, sigma, n);
        assert_eq!(
            ds.shade_rgb_with_single(wi, wo, u, sigma, n, far),
            base,
            "n {n}"
        );
        let more = ds.shade_rgb_with_single(wi, wo, u, sigma, n, far.map(|v| v + 0.5));
        let d = (1.0f64 - n).max(0.0);
        for c in 0..3 {
            let want = base[c] + d * 0.5 * cos_i;
            assert!(
                (more[c] - want).abs() <= 1e-12 * want.max(1e-300),
                "n {n}: {} vs {want}",
                more[c]
            );
        }
    }
}

/// The direct R-lobe scale acts on the direct single scattering's R lobe alone: radiance is
/// affine in the scale (the R lobe times the scale, plus everything else), scale 0 is the
/// radiance without the direct R lobe (never brighter, and at least the same light minus the
/// whole direct single scattering), and the default 1 is the unscaled model bit for bit.
#[test]
fn direct_r_scale_scales_the_direct_r_lobe_only() {
    let base = dual();
    let with = |scale: f64| DualScattering {
        direct_r_scale: scale,
        ..base.clone()
    };
    let (zero, half, one) = (with(0.0), with(0.5), with(1.0));
    let mut rng = Lcg(17);
    let unit = |rng: &mut Lcg| {
        let z = 2.0 * rng.next() - 1.0;
        let a = TAU * rng.next();
        let r = (1.0 - z * z).max(0.0).sqrt();
        DVec3::new(r * a.cos(), r * a.sin(), z)
    };
    for _ in 0..200 {
        let (wi, wo) = (unit(&mut rng), unit(&mut rng));
        let sigma = [0.2, 0.8, 3.0].map(|s| s * 3.0 * rng.next());
        for n in [0.0, 0.5, 2.0] {
            let l0 = zero.shade_rgb(wi, wo, DVec3::Y, sigma, n);
            let lh = half.shade_rgb(wi, wo, DVec3::Y, sigma, n);
            let l1 = one.shade_rgb(wi, wo, DVec3::Y, sigma, n);
            assert_eq!(l1, base.shade_rgb(wi, wo, DVec3::Y, sigma, n));
            for c in 0..3 {
                assert!(l0[c] <= l1[c] + 1e-12, "{l0:?} {l1:?}");
                assert!((lh[c] - 0.5 * (l0[c] + l1[c])).abs() <= 1e-9 * (1.0 + l1[c]));
            }
            // Past one fibre there is no direct light, so nothing to scale.
            if n >= 1.0 {
                assert_eq!(l0, l1);
            }
        }
    }
}

/// The surface pair (two surface reflections, R then R) is colourless: for unshadowed light the
/// same at every sigma_a; finite and >= 0 at every pair of directions, largest for light that reaches x
/// unattenuated, and gone with d_b = 0 (the planner's backscatter skip).
#[test]
fn surface_pair_is_colourless_non_negative_and_follows_d_b() {
    let ds = dual();
    let no_back = DualScattering {
        d_b: 0.0,
        ..ds.clone()
    };
    let mut rng = Lcg(29);
    for _ in 0..500 {
        let a = FiberAngles {
            theta_i: (rng.next() - 0.5) * PI,
            theta_r: (rng.next() - 0.5) * PI,
            phi: (rng.next() - 0.5) * TAU,
        };
        for n in [0.0, 0.3, 1.0, 4.0] {
            let p0 = ds.terms(&a, 0.0, n).surface_pair;
            assert!(p0.is_finite() && p0 >= 0.0, "{a:?} n {n}: {p0}");
            // Unshadowed (n = 0) its weight is D = 1 whatever the absorption; through fibres
            // it carries their transmittance, which is the channel's.
            if n == 0.0 {
                for s in [0.1, 1.0, 30.0, 1e3] {
                    assert_eq!(ds.terms(&a, s, n).surface_pair, p0);
                }
            }
            assert_eq!(no_back.terms(&a, 0.3, n).surface_pair, 0.0);
        }
        // Crossing fibres only dims the pair's light.
        let lit = ds.terms(&a, 0.5, 0.0).surface_pair;
        assert!(ds.terms(&a, 0.5, 3.0).surface_pair <= lit + 1e-15);
    }
}
