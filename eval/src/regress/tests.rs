#[test]
fn filmic_curve_is_monotone_and_s_shaped() {
    assert_eq!(filmic(0.0), 0.0);
    assert_eq!(filmic(f64::NAN), 0.0);
    assert!((filmic(0.18) - 0.6238).abs() < 1e-3, "{}", filmic(0.18));
    assert_eq!(filmic(0.18 * 2f64.powi(6)), 1.0);
    let mut last = 0.0;
    for i in 1..=400 {
        let v = filmic(0.001 * 1.02f64.powi(i));
        assert!(v >= last);
        last = v;
    }
    // S-shaped in log2: steeper at mid grey than near either end.
    let slope = |x: f64| filmic(x * 1.1) - filmic(x);
    assert!(slope(0.18) > slope(0.18 / 64.0) && slope(0.18) > slope(0.18 * 16.0));
}

use super::*;

#[test]
fn body_colour_limit_separates_brown_from_black() {
    let r = |e, p| RegionMelanin::constant("x", e, p);
    assert!(shows_body(&r(0.20, 0.10), 0.5));
    assert!(
        shows_body(&r(0.07, 0.32), 0.5),
        "red hair shows body colour in red"
    );
    assert!(!shows_body(&r(0.32, 0.06), 0.5));
    assert!(!shows_body(&r(0.49, 0.02), 0.5));
}

#[test]
fn judge_flags_errors_beyond_tolerance_and_dark_outside_two_std() {
    let fit = |e: f64, p: f64, se: f64| melanin_fitting::fit::RegionResult {
        name: "hair".into(),
        knots_t: vec![0.0],
        rho_e: vec![e],
        rho_p: vec![p],
        std_e: vec![se],
        std_p: vec![se],
        pixels: 1000,
        clipped: 0,
        t_min: 0.05,
        t_max: 0.95,
    };
    let brown = RegionMelanin::constant("hair", 0.20, 0.10);
    let mut f = Vec::new();
    let r = judge(&brown, &fit(0.215, 0.09, 0.01), 1, false, &mut f);
    assert!(f.is_empty(), "{f:?}");
    assert!((r.err_e - 0.015).abs() < 1e-12);
    judge(&brown, &fit(0.225, 0.10, 0.01), 1, false, &mut f);
    assert_eq!(f.len(), 1, "{f:?}");
    // Dark: 0.40 +- 0.06 against 0.49 is 1.5 std (pass); +- 0.03 is 3 std (fail).
    let black = RegionMelanin::constant("hair", 0.49, 0.02);
    let mut f = Vec::new();
    judge(&black, &fit(0.40, 0.02, 0.06), 1, false, &mut f);
    assert!(f.is_empty(), "{f:?}");
    judge(&black, &fit(0.40, 0.02, 0.03), 1, false, &mut f);
    assert_eq!(f.len(), 1, "{f:?}");
    // Body colour missed by 0.04: a failure when the fit claims std 0.01, "undetermined"
    // (not a failure) when it reports std 0.03 (0.04 < 2 x 0.03), a failure again at 0.019.
    let mut f = Vec::new();
    let r = judge(&brown, &fit(0.24, 0.10, 0.01), 1, false, &mut f);
    assert_eq!((f.len(), r.undetermined.len()), (1, 0), "{f:?}");
    let mut f = Vec::new();
    let r = judge(&brown, &fit(0.24, 0.10, 0.03), 1, false, &mut f);
    assert_eq!((f.len(), r.undetermined.len()), (0, 1), "{f:?}");
    let mut f = Vec::new();
    judge(&brown, &fit(0.24, 0.10, 0.019), 1, false, &mut f);
    assert_eq!(f.len(), 1, "{f:?}");
    // A body-colour std of 0.5 or more is no information: a failure, not "undetermined".
    let mut f = Vec::new();
    judge(&brown, &fit(0.60, 0.10, 0.6), 1, false, &mut f);
    assert_eq!(f.len(), 1, "{f:?}");
    // Unknown ambient: body colour is judged by 2 std only.
    let mut f = Vec::new();
    judge(&brown, &fit(0.24, 0.13, 0.03), 1, true, &mut f);
    assert!(f.is_empty(), "{f:?}");
    judge(&brown, &fit(0.30, 0.10, 0.03), 1, true, &mut f);
    assert_eq!(f.len(), 1, "{f:?}");
}

#[test]
fn curve_rms_uses_only_the_observed_body_colour_range() {
    // Truth 0.2 -> 0.0; a fit exact at t in [0, 0.5] but observed only there.
    let truth = RegionMelanin {
        name: "hair".into(),
        eumelanin: Curve::Linear(vec![(0.0, 0.2), (1.0, 0.0)]),
        pheomelanin: Curve::Constant(0.05),
        jitter: 0.0,
    };
    let fit = melanin_fitting::fit::RegionResult {
        name: "hair".into(),
        knots_t: vec![0.0, 0.5, 1.0],
        rho_e: vec![0.2, 0.1, 0.5],
        rho_p: vec![0.05, 0.05, 0.05],
        std_e: vec![0.01; 3],
        std_p: vec![0.01; 3],
        pixels: 1000,
        clipped: 0,
        t_min: 0.0,
        t_max: 0.5,
    };
    let mut f = Vec::new();
    let r = judge(&truth, &fit, 3, false, &mut f);
    assert!(r.err_e < 1e-9 && f.is_empty(), "{} {f:?}", r.err_e);
    let fit = melanin_fitting::fit::RegionResult { t_max: 1.0, ..fit };
    let r = judge(&truth, &fit, 3, false, &mut f);
    assert!(r.err_e > 0.1 && !f.is_empty());
}

#[test]
fn snap_keeps_two_digits() {
    assert_eq!(snap2(3.456), 3.5);
    assert!((snap2(0.01234) - 0.012).abs() < 1e-15);
    assert_eq!(snap2(123.0), 120.0);
}
fn report_with(name: &str, true_e: f64, std_e: f64) -> CaseReport {
    CaseReport {
        name: name.into(),
        what: String::new(),
        pass: true,
        failures: vec![],
        expected_failure: None,
        regions: vec![RegionReport {
            name: "hair".into(),
            knots_t: vec![0.0],
            true_e: vec![true_e],
            true_p: vec![0.05],
            fit_e: vec![true_e],
            fit_p: vec![0.05],
            std_e: vec![std_e],
            std_p: vec![0.01],
            t_range: [0.0, 1.0],
            metric: "abs",
            err_e: 0.0,
            err_p: 0.0,
            dark_z: f64::NAN,
            body_fraction: 1.0,
            undetermined: Vec::new(),
        }],
        delta_e00_fit: 0.0,
        delta_e00_rerender: None,
        render_seconds: 0.0,
        fit_seconds: 0.0,
        rerender_seconds: None,
        exposure_true: 1.0,
        exposure_fit: [1.0; 3],
        exposure_source: String::new(),
        light_true: [0.0, 0.0, 1.0],
        light_fit: [0.0, 0.0, 1.0],
        photo: String::new(),
        warnings: vec![],
    }
}

#[test]
fn std_ladder_requires_std_to_grow_with_darkness() {
    let all = cases(Suite::Full);
    let pick: Vec<Case> = ["blonde", "brown", "black", "red"]
        .iter()
        .map(|n| all.iter().find(|c| c.name == *n).unwrap().clone())
        .collect();
    let good = vec![
        report_with("blonde", 0.08, 0.01),
        report_with("brown", 0.2, 0.03),
        report_with("black", 0.49, 0.3),
        report_with("red", 0.07, 0.5),
    ];
    assert!(
        std_ladder(&pick, &good).is_empty(),
        "red is not on the ladder"
    );
    let bad = vec![
        report_with("blonde", 0.08, 0.01),
        report_with("brown", 0.2, 0.05),
        report_with("black", 0.49, 0.02),
        report_with("red", 0.07, 0.5),
    ];
    let f = std_ladder(&pick, &bad);
    assert_eq!(f.len(), 1, "{f:?}");
    assert!(f[0].contains("black"), "{f:?}");
}
