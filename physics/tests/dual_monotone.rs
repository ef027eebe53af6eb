//! Dual scattering should get darker, never brighter, as melanin rises: more absorption removes
//! light from every path, and a model that brightens with melanin somewhere makes the fit of
//! near-white hair ambiguous. Checked on `DualScattering::shade_rgb` along rho_e and rho_p, at
//! random light and view directions (grazing views included) and fibre counts.
//!
//! With Chiang's energy-conserving fibre it holds up to the tables' interpolation (a rise of at
//! most a few 1e-4 of the near-white radiance). With Marschner's fibre it does not: at grazing
//! views near-white hair brightens by up to 7 % as rho_e rises. The local backscatter does it:
//! its energy A_b falls with absorption, but the spread of its longitudinal Gaussian grows,
//! and at a grazing view, far in that Gaussian's tail, the widening raises f_back faster than
//! A_b lowers it (at the worst direction found, rho_e 0 -> 0.03: A_b 0.43 -> 0.30, the
//! backscatter term 0.078 -> 0.092). The test bounds that known limit so that it cannot grow
//! unnoticed. Taking the lobe's shift and spread from the non-absorbing fibre (its energy from
//! the absorbing one) makes both models monotone, but renders Cycles' light blonde markedly
//! darker in `dual` (the lobe's shape matters where A_b is large), so the model keeps Zinke's
//! per-absorption shape.
use glam::DVec3;
use melanin_physics::absorption::sigma_a_rho;
use melanin_physics::chiang::{Chiang, ChiangParams};
use melanin_physics::dual_scattering::DualScattering;
use melanin_physics::fiber::FiberParams;
use melanin_physics::marschner::Marschner;
use melanin_physics::sampling::Rng;

fn unit(rng: &mut Rng) -> DVec3 {
    let z = 2.0 * rng.uniform() - 1.0;
    let a = std::f64::consts::TAU * rng.uniform();
    let r = (1.0 - z * z).max(0.0).sqrt();
    DVec3::new(r * a.cos(), r * a.sin(), z)
}

/// The largest rise of any channel along rho_e (and rho_p) steps of 0.01 from near white,
/// relative to the sweep's first (lightest) radiance, over random directions; the worst case
/// and where.
fn worst_rise(dual: &DualScattering) -> (f64, String) {
    let mut rng = Rng::new(23, 1);
    let tangent = DVec3::Y;
    let mut worst = (0.0, String::new());
    for _ in 0..300 {
        let wi = unit(&mut rng);
        let mut wo = unit(&mut rng);
        // A share of grazing views (|theta_o| near 90 deg), where the defect of Zinke's
        // approximation with non-conserving fibres shows.
        if rng.uniform() < 0.3 {
            wo = (wo + tangent * 4.0 * wo.dot(tangent).signum()).normalize();
        }
        for n in [0.0, 1.0, 4.0, 12.0] {
            for along_e in [true, false] {
                let mut prev: Option<[f64; 3]> = None;
                let mut first = [0.0; 3];
                for k in 0..=40 {
                    let x = 0.01 * k as f64;
                    let (re, rp) = if along_e { (x, 0.02) } else { (0.02, x) };
                    let l = dual.shade_rgb(wi, wo, tangent, sigma_a_rho(re, rp), n);
                    assert!(l.iter().all(|v| v.is_finite() && *v >= 0.0), "{l:?}");
                    if k == 0 {
                        first = l;
                    }
                    if let Some(p) = prev {
                        for c in 0..3 {
                            // Relative to the sweep's near-white radiance: a rise of a value
                            // already absorbed to nothing is interpolation rounding, not light.
                            let rise = (l[c] - p[c]) / first[c].max(1e-12);
                            if rise > worst.0 {
                                worst = (rise, format!("wi {wi:.3} wo {wo:.3} n {n} rho {re:.2}/{rp:.2} channel {c}: {} -> {}", p[c], l[c]));
                            }
                        }
                    }
                    prev = Some(l);
                }
            }
        }
    }
    worst
}

#[test]
fn chiang_dual_radiance_is_non_increasing_in_melanin() {
    let dual = DualScattering::new(Chiang::new(ChiangParams::default()));
    let (rise, at) = worst_rise(&dual);
    println!("worst rise {rise:.4e} at {at}");
    // The tables' interpolation may wiggle a little; measured 8e-5.
    assert!(rise < 1e-3, "radiance rose by {rise:.3e} relative at {at}");
}

#[test]
fn marschner_dual_radiance_rise_with_melanin_stays_within_its_known_limit() {
    let dual = DualScattering::new(Marschner::new(FiberParams::default()));
    let (rise, at) = worst_rise(&dual);
    println!("worst rise {rise:.4e} at {at}");
    // Measured 0.068 (the grazing-view defect described above).
    assert!(rise < 0.1, "radiance rose by {rise:.3e} relative at {at}");
}
