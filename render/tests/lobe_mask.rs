//! The direct-lobe mask (`DualScattering::direct_lobes`, `Marschner::lobes_rgb_masked`): a
//! masked lobe is exactly 0, the others are bit for bit the unmasked ones, and the shading
//! drops exactly that lobe's direct single scattering and nothing else.
use glam::DVec3;
use melanin_render::dual_scattering::{DualScattering, TableResolution};
use melanin_render::marschner::{FiberAngles, Marschner};

fn angles() -> Vec<FiberAngles> {
    let mut v = Vec::new();
    for i in 0..9 {
        for j in 0..9 {
            for k in 0..12 {
                v.push(FiberAngles {
                    theta_i: -1.5 + 3.0 * i as f64 / 8.0,
                    theta_r: -1.5 + 3.0 * j as f64 / 8.0,
                    phi: -3.1 + 6.2 * k as f64 / 11.0,
                });
            }
        }
    }
    v
}

#[test]
fn masked_lobes_are_the_unmasked_ones_or_zero() {
    let m = Marschner::new(Default::default());
    let sigma = [0.3, 0.8, 2.0];
    let mut nonzero = [0usize; 3];
    for a in angles() {
        let full = m.lobes_rgb(&a, sigma);
        assert_eq!(m.lobes_rgb_masked(&a, sigma, [true; 3]), full);
        for mask in [[true, false, true], [true, true, false], [false, false, true], [false; 3]] {
            let s = m.lobes_rgb_masked(&a, sigma, mask);
            for l in 0..3 {
                let want = if mask[l] { full[l] } else { [0.0; 3] };
                assert_eq!(s[l], want, "lobe {l} mask {mask:?} at {a:?}");
            }
            let e = m.eval_masked(&a, sigma[1], mask);
            let want: f64 = (0..3).filter(|&l| mask[l]).map(|l| full[l][1]).sum();
            assert!((e - want).abs() <= 1e-12 * (1.0 + want), "{e} vs {want}");
        }
        for l in 0..3 {
            nonzero[l] += (full[l][0] > 0.0) as usize;
        }
    }
    assert!(nonzero.iter().all(|&n| n > 50), "every lobe must be seen: {nonzero:?}");
}

#[test]
fn the_shading_drops_only_the_direct_lobe() {
    let res = TableResolution { n_theta: 31, n_sigma: 16, n_theta_d: 16, n_phi: 40, n_window: 10, n_theta_r: 90, ..Default::default() };
    let full = DualScattering::with_resolution(Marschner::new(Default::default()), res);
    assert_eq!(full.direct_lobes, [true; 3], "default: every lobe");
    let sigma = [0.4, 0.9, 1.8];
    for (l, mask) in [(1usize, [true, false, true]), (2, [true, true, false])] {
        let mut masked = full.clone();
        masked.direct_lobes = mask;
        let mut checked = 0;
        for a in angles().into_iter().step_by(7) {
            let wi = dir(a.theta_i, 0.0);
            let wo = dir(a.theta_r, a.phi);
            let u = DVec3::Z;
            let fa = FiberAngles::from_directions(wi, wo, u);
            let lobe = full.model.lobes_rgb(&fa, sigma)[l];
            for n in [0.0, 0.5, 2.0] {
                let (f, g) = (full.shade_rgb(wi, wo, u, sigma, n), masked.shade_rgb(wi, wo, u, sigma, n));
                for c in 0..3 {
                    let t = full.terms(&fa, sigma[c], n);
                    let tm = masked.terms(&fa, sigma[c], n);
                    // Only the direct single scattering changes, by D S_l cos(theta_i).
                    assert_eq!((t.direct_back, t.scattered_forward, t.scattered_back), (tm.direct_back, tm.scattered_forward, tm.scattered_back));
                    let want = t.direct_fraction * lobe[c] * fa.theta_i.cos();
                    let drop = t.direct_single - tm.direct_single;
                    assert!((drop - want).abs() <= 1e-12 * (1.0 + want.abs()), "terms: lobe {l} n {n}: {drop} vs {want}");
                    let drop = f[c] - g[c];
                    assert!((drop - want).abs() <= 1e-9 * (1.0 + f[c].abs()), "shade_rgb: lobe {l} n {n}: {drop} vs {want}");
                    checked += (want > 0.0) as usize;
                }
            }
        }
        assert!(checked > 20, "lobe {l}: only {checked} cases where it contributes");
        // The table (multiple scattering) is the same object: a direct skip never changes it.
        assert_eq!(masked.table.averages(0.3, 0.9), full.table.averages(0.3, 0.9));
    }
}

/// Direction at inclination theta (to the plane normal to z) and azimuth phi.
fn dir(theta: f64, phi: f64) -> DVec3 {
    DVec3::new(theta.cos() * phi.cos(), theta.cos() * phi.sin(), theta.sin())
}
