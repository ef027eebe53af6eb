//! Build time and accuracy of the default dual-scattering table (Zinke et al. 2008), and the
//! cost of one shading call:
//!
//! ```text
//! cargo run --release -p melanin-physics --example dual_scattering_table [points]
//! ```
//!
//! The table is built 7 times (best and median reported; rayon uses all cores unless
//! RAYON_NUM_THREADS says otherwise), then compared at `points` (default 60) random off-grid
//! (theta, sigma_a) against `averages_by_quadrature` (the model evaluated at the exact theta_d
//! and sigma_a, 720 x 480 trapezoid points), and the window averages N^G against direct
//! integration of `Marschner::azimuthal`.
use melanin_physics::dual_scattering::{
    averages_by_quadrature, DualScattering, DualScatteringTable, Quadrature, TableResolution,
};
use melanin_physics::fiber::FiberParams;
use melanin_physics::marschner::{FiberAngles, Lobe, Marschner};
use std::f64::consts::{FRAC_PI_2, PI};
use std::time::Instant;

/// The R2 low-discrepancy sequence (Roberts 2018): deterministic, well spread points in [0, 1)^2.
fn r2(k: usize) -> (f64, f64) {
    const G: f64 = 1.324_717_957_244_746; // the plastic number
    let x = 0.5 + k as f64 / G;
    let y = 0.5 + k as f64 / (G * G);
    (x.fract(), y.fract())
}

fn main() {
    let points: usize = match std::env::args().nth(1).map(|a| a.parse()) {
        None => 60,
        Some(Ok(n)) => n,
        Some(Err(e)) => {
            eprintln!("points must be a whole number: {e}");
            std::process::exit(2);
        }
    };
    let model = Marschner::new(FiberParams::default());
    let res = TableResolution::default();
    let mut times = Vec::new();
    let mut table = None;
    for _ in 0..7 {
        let t0 = Instant::now();
        let t = DualScatteringTable::build(&model, res);
        times.push(t0.elapsed().as_secs_f64() * 1e3);
        table = Some(t);
    }
    let table = table.expect("built");
    times.sort_by(f64::total_cmp);
    println!("default resolution: {res:?}");
    println!(
        "build on {} rayon threads: best {:.1} ms, median {:.1} ms",
        rayon::current_num_threads(),
        times[0],
        times[3]
    );

    let q = Quadrature {
        n_theta_r: 720,
        n_phi: 480,
    };
    // Worst absolute errors: a_f, a_b, alpha (deg), beta (deg), A_b, Delta_b (deg), sigma_b (deg).
    let names = [
        "a_f",
        "a_b",
        "alpha_f,b (deg)",
        "beta_f,b (deg)",
        "A_b",
        "Delta_b (deg)",
        "sigma_b (deg)",
    ];
    let mut worst = [[0.0f64; 7]; 2];
    let mut rms = [[0.0f64; 7]; 2];
    let mut count = [0usize; 2];
    for k in 0..points {
        let (u, v) = r2(k);
        let th = (-88.0f64 + 176.0 * u).to_radians();
        let s = if k % 10 == 0 { 0.0 } else { (6.0 * v).exp_m1() };
        let mut d = averages_by_quadrature(&model, th, s, q);
        // The table scales rows whose albedo at sigma_a = 0 exceeds 1 (within ~3 deg of the
        // fibre axis) to 1; compare like with like.
        if th.abs() > 80f64.to_radians() {
            let z = averages_by_quadrature(&model, th, 0.0, q);
            let e0 = z.a_f + z.a_b;
            if e0 > 1.0 {
                d.a_f /= e0;
                d.a_b /= e0;
            }
        }
        let a = table.averages(th, s);
        let (bd, ba) = (d.backscatter(0.7), a.backscatter(0.7));
        let e = [
            (a.a_f - d.a_f).abs(),
            (a.a_b - d.a_b).abs(),
            (a.alpha_f - d.alpha_f)
                .abs()
                .max((a.alpha_b - d.alpha_b).abs())
                .to_degrees(),
            (a.beta_f_sq.sqrt() - d.beta_f_sq.sqrt())
                .abs()
                .max((a.beta_b_sq.sqrt() - d.beta_b_sq.sqrt()).abs())
                .to_degrees(),
            (ba.a_b - bd.a_b).abs(),
            (ba.delta_b - bd.delta_b).abs().to_degrees(),
            (ba.sigma_b - bd.sigma_b).abs().to_degrees(),
        ];
        let g = usize::from(th.abs() > 80f64.to_radians());
        count[g] += 1;
        for i in 0..7 {
            worst[g][i] = worst[g][i].max(e[i]);
            rms[g][i] += e[i] * e[i];
        }
    }
    for (g, label) in ["|theta| <= 80 deg", "80 < |theta| <= 88 deg"]
        .iter()
        .enumerate()
    {
        if count[g] == 0 {
            continue;
        }
        println!(
            "table - direct quadrature at {} off-grid points, {label}:",
            count[g]
        );
        for i in 0..7 {
            println!(
                "  {:16} max {:.2e}  rms {:.2e}",
                names[i],
                worst[g][i],
                (rms[g][i] / count[g] as f64).sqrt()
            );
        }
    }

    let mut wmax = 0.0f64;
    for k in 0..points.min(40) {
        let (u, v) = r2(k + 1000);
        let td = (86.0 * u).to_radians();
        let phi = PI * v;
        let s = (4.0 * r2(k + 2000).0).exp_m1();
        for l in Lobe::ALL {
            let n = 1440;
            let h = PI / n as f64;
            let mut acc = 0.0;
            for k in 0..=n {
                let w = if k == 0 || k == n { 0.5 } else { 1.0 };
                acc += w * h * model.azimuthal(l, td, phi - FRAC_PI_2 + h * k as f64, s);
            }
            wmax = wmax.max((table.azimuthal_average(l, td, phi, s) - acc / PI).abs());
        }
    }
    println!("window averages N^G: max |table - direct| {wmax:.2e} (1/rad)");

    let ds = DualScattering {
        model: model.clone().into(),
        table,
        d_f: 0.7,
        d_b: 0.7,
        direct_lobes: [true; 3],
        direct_r_scale: 1.0,
    };
    let calls = 200_000;
    let mut acc = 0.0;
    for &n in &[0.0, 3.0] {
        let t0 = Instant::now();
        for k in 0..calls {
            let u = k as f64 / calls as f64;
            let a = FiberAngles {
                theta_i: 0.4 - 0.3 * u,
                theta_r: -0.2 + 0.5 * u,
                phi: 3.0 * u,
            };
            acc += ds.shade(&a, 0.3 + u, n);
        }
        let ns = t0.elapsed().as_secs_f64() * 1e9 / calls as f64;
        println!("shade (one channel), n = {n}: {ns:.0} ns per call");
    }
    std::hint::black_box(acc);
}
