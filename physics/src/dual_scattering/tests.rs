use super::quadrature::integrate_even;
use super::table::monotone_slopes;
use std::f64::consts::PI;

#[test]
fn window_of_a_constant_is_the_constant() {
    let n = vec![0.25; 181];
    let mut w = vec![0.0; 37];
    let hi = integrate_even(&n, &mut w);
    assert!((hi.forward - 0.25 * PI).abs() < 1e-12);
    assert!((hi.backward - 0.25 * PI).abs() < 1e-12);
    for v in w {
        assert!((v - 0.25).abs() < 1e-12, "{v}");
    }
}

#[test]
fn window_of_cos_matches_the_closed_form() {
    // N = cos(phi): window average (1/pi) int_{phi-pi/2}^{phi+pi/2} cos = (2/pi) cos(phi).
    let n_phi = 720;
    let n: Vec<f64> = (0..=n_phi)
        .map(|m| (PI * m as f64 / n_phi as f64).cos())
        .collect();
    let mut w = vec![0.0; 37];
    let hi = integrate_even(&n, &mut w);
    assert!((hi.backward - 2.0).abs() < 1e-5, "{}", hi.backward);
    assert!((hi.forward + 2.0).abs() < 1e-5, "{}", hi.forward);
    for (j, v) in w.iter().enumerate() {
        let phi = PI * j as f64 / 36.0;
        assert!((v - 2.0 / PI * phi.cos()).abs() < 1e-5, "j={j} {v}");
    }
}

#[test]
fn monotone_slopes_never_overshoot() {
    let y = [1.0, 0.9, 0.5, 0.49, 0.49, 0.1, 0.0];
    let m = monotone_slopes(&y, 0.5);
    for i in 0..y.len() - 1 {
        for k in 0..=20 {
            let t = k as f64 / 20.0;
            let (t2, t3) = (t * t, t * t * t);
            let v = (2.0 * t3 - 3.0 * t2 + 1.0) * y[i]
                + (t3 - 2.0 * t2 + t) * 0.5 * m[i]
                + (-2.0 * t3 + 3.0 * t2) * y[i + 1]
                + (t3 - t2) * 0.5 * m[i + 1];
            assert!(
                v <= y[i] + 1e-12 && v >= y[i + 1] - 1e-12,
                "i={i} t={t} v={v}"
            );
        }
    }
}
