//! Diagnosis: why the ambient term with density-grid fibre counts (`ambient_count: grid`, the
//! default) is brighter than with exact counts (`ambient_count: rays`) on a near-white swatch.
//!
//! ```text
//! cargo run --release -p melanin-eval --example ambient_counts -- [--rho 0.02] [--size 64] [--spp 2] [--hits 512] [--voxels 200000] [--dirs 16]
//! ```
//!
//! data/swatch.json with rho_e = rho_p = --rho, the light off, a uniform ambient of 1 and a
//! black background. Prints (1) the mean hair radiance of both renders; (2) at camera hits,
//! per ambient direction, the grid's mean count m against the exact count n, the exact
//! unobstructed fraction against the grid's exp(-kappa m) and exp(-m); (3) the ambient
//! multiplier of the integrator's `ambient` recomputed at the same hits with the same weights
//! and several transmission models, so the brightening can be attributed to one term.
#![allow(clippy::needless_range_loop)] // parallel per-(hit, direction) arrays read side by side
use glam::DVec3;
use melanin_render::density::{DensityGrids, FibreMoments, GridLayout};
use melanin_render::integrator::{render, FibreCount, Mode, RenderSettings};
use melanin_render::sampling::{fibonacci_sphere, Rng};
use melanin_render::scene::{Overrides, SceneFile};

const MODELS: [&str; 6] = [
    "rays: [n=0] + [n>0] d_f a_f^n (exact, as rendered)",
    "grid: e^-km + d_f (e^-m(1-a_f) - e^-m) (double-counts where kappa < 1)",
    "grid, kappa = 1: e^-m + d_f (e^-m(1-a_f) - e^-m)",
    "grid, Poisson mean km in both terms",
    "grid, p0 + (1-p0) d_f E[a_f^n | n>=1, Poisson m] (as rendered)",
    "exact p0 [n=0] + grid's d_f (e^-m(1-a_f) - e^-m)",
];

fn transmission(model: usize, n: f64, m: f64, kap: f64, a_f: f64, d_f: f64) -> f64 {
    let scat = |mm: f64| ((-mm * (1.0 - a_f)).exp() - (-mm).exp()).max(0.0);
    match model {
        0 => {
            if n == 0.0 {
                1.0
            } else {
                d_f * a_f.powf(n)
            }
        }
        1 => (-kap * m).exp() + d_f * scat(m),
        2 => (-m).exp() + d_f * scat(m),
        3 => (-kap * m).exp() + d_f * scat(kap * m),
        4 => {
            let p0 = (-kap * m).exp();
            let q = 1.0 - (-m).exp();
            p0 + (1.0 - p0) * d_f * if q > 1e-12 { scat(m) / q } else { a_f }
        }
        _ => (n == 0.0) as u8 as f64 + d_f * scat(m),
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |name: &str, def: f64| -> f64 {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .map_or(def, |v| v.parse().expect(name))
    };
    let rho = arg("--rho", 0.02);
    let size = arg("--size", 64.0) as u32;
    let spp = arg("--spp", 2.0) as u32;
    let n_hits = arg("--hits", 512.0) as usize;
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/swatch.json");
    let mut sf = SceneFile::load(std::path::Path::new(path)).expect("scene");
    for r in &mut sf.spec.regions {
        r.eumelanin = melanin_render::strand_melanin::Curve::Constant(rho);
        r.pheomelanin = melanin_render::strand_melanin::Curve::Constant(rho);
    }
    let ov = Overrides {
        width: Some(size),
        height: Some(size),
        spp: Some(spp),
        ..Overrides::default()
    };
    let (mut scene, base, _) = sf.build(&ov).expect("build");
    scene.lights.clear();
    scene.ambient = [1.0; 3];
    scene.background = [0.0; 3];
    let voxels = arg("--voxels", base.grid_voxels as f64) as usize;
    let n_dirs = arg("--dirs", base.ambient_directions as f64) as usize;
    let settings = RenderSettings {
        mode: Mode::Dual,
        grid_voxels: voxels,
        ambient_directions: n_dirs,
        ..base.clone()
    };

    // (1) The two renders.
    let mut means = Vec::new();
    for count in [FibreCount::Grid, FibreCount::Rays] {
        let st = RenderSettings {
            ambient_count: count,
            ..settings.clone()
        };
        let out = render(&scene, &st, &|_, _| {}).expect("render");
        let cov: f64 = out.coverage.iter().sum();
        let mut s = [0.0; 3];
        for p in &out.image.pixels {
            for c in 0..3 {
                s[c] += p[c];
            }
        }
        let m = s.map(|v| v / cov.max(1e-12));
        println!(
            "render ambient_count {:?}: mean hair radiance {:.4} {:.4} {:.4}",
            count, m[0], m[1], m[2]
        );
        means.push(m);
    }
    println!(
        "  grid / rays: {:.4} {:.4} {:.4}",
        means[0][0] / means[1][0],
        means[0][1] / means[1][1],
        means[0][2] / means[1][2]
    );

    // (2) Grids as the renderer builds them (full build: identical values where looked up) and
    // calibrated at the same points (the renderer's calibration_points: seed, stream u64::MAX).
    let geom = scene.bvh.geometry();
    let layout = GridLayout::fit(geom, settings.grid_voxels, 8).expect("layout");
    let dirs = fibonacci_sphere(settings.ambient_directions);
    let moments = FibreMoments::build(geom, layout);
    let mut grids = DensityGrids::build(&moments, &dirs);
    let cam = &scene.camera;
    let mut rng = Rng::new(settings.seed, u64::MAX);
    let mut calib = Vec::new();
    for _ in 0..4096 {
        let (o, d) = cam.ray(
            rng.uniform() * cam.width as f64,
            rng.uniform() * cam.height as f64,
        );
        if let Some(h) = scene.bvh.intersect(o, d, 0.0, f64::INFINITY, None) {
            calib.push((h.point, h.strand, h.segment));
            if calib.len() == 512 {
                break;
            }
        }
    }
    grids.calibrate_visibility(&scene.bvh, &calib);
    println!(
        "layout dims {:?}, cell {:.4} {:.4} {:.4} (fibre radius {:.4})",
        layout.dims, layout.cell.x, layout.cell.y, layout.cell.z, geom.radius[0]
    );

    // Independent hits (another stream), with their view directions.
    let mut rng = Rng::new(settings.seed ^ 0x5eed, 7);
    let mut hits = Vec::new();
    while hits.len() < n_hits {
        let (o, d) = cam.ray(
            rng.uniform() * cam.width as f64,
            rng.uniform() * cam.height as f64,
        );
        if let Some(h) = scene.bvh.intersect(o, d, 0.0, f64::INFINITY, None) {
            hits.push((h, -d.normalize()));
        }
    }
    let k = grids.len();
    let kappa = grids.kappa().to_vec();
    let mut m_all = vec![vec![0.0; k]; hits.len()];
    let mut n_all = vec![vec![0.0; k]; hits.len()];
    for (i, (h, _)) in hits.iter().enumerate() {
        grids.crossings(h.point, &mut m_all[i]);
        for j in 0..k {
            let w = grids.directions[j];
            let ex = scene.bvh.self_exclusion(h.strand, h.segment, h.point, w);
            n_all[i][j] = scene
                .bvh
                .count_crossings(h.point, w, 0.0, f64::INFINITY, Some(ex))
                as f64;
        }
    }
    println!("per direction over {} hits: w.z | kappa | mean m grid | mean n rays | P(n=0) | mean e^-km | mean e^-m | corr(m,n) | mean e^-km + 1 - e^-m (grid's total probability)", hits.len());
    for j in 0..k {
        let h = hits.len() as f64;
        let mm: f64 = m_all.iter().map(|v| v[j]).sum::<f64>() / h;
        let nn: f64 = n_all.iter().map(|v| v[j]).sum::<f64>() / h;
        let p0: f64 = n_all.iter().filter(|v| v[j] == 0.0).count() as f64 / h;
        let ek: f64 = m_all.iter().map(|v| (-kappa[j] * v[j]).exp()).sum::<f64>() / h;
        let e1: f64 = m_all.iter().map(|v| (-v[j]).exp()).sum::<f64>() / h;
        let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
        for i in 0..hits.len() {
            let (a, b) = (m_all[i][j] - mm, n_all[i][j] - nn);
            sxy += a * b;
            sxx += a * a;
            syy += b * b;
        }
        let corr = sxy / (sxx * syy).sqrt().max(1e-300);
        println!(
            "  {:2} {:+.2} | {:.3} | {:7.2} | {:7.2} | {:.3} | {:.3} | {:.3} | {:.2} | {:.3}",
            j,
            grids.directions[j].z,
            kappa[j],
            mm,
            nn,
            p0,
            ek,
            e1,
            corr,
            ek + 1.0 - e1
        );
    }

    // (3) The ambient multiplier of `fn ambient` (dual mode) under each transmission model.
    let ds = &scene.shading;
    let mut tot = vec![[0.0f64; 3]; MODELS.len()];
    let mut parts = vec![[0.0f64; 3]; MODELS.len()]; // green: back single, front single, backscatter
    let spacing_sq = 4.0 * std::f64::consts::PI / k as f64;
    // Jensen check on the exact counts: E[a_f^n | n >= 1] against a_f^E[n | n >= 1] (green).
    let (mut jen_e, mut jen_m, mut jen_c, mut af_sum) = (0.0, 0.0, 0.0, 0.0);
    for ((h, wo), ns) in hits.iter().zip(&n_all) {
        let sig = scene.absorption.sigma_a(h.strand, h.t)[1];
        let a_f = ds
            .table
            .averages(wo.dot(h.tangent).clamp(-1.0, 1.0).asin(), sig)
            .a_f;
        af_sum += a_f;
        for &n in ns.iter().filter(|&&n| n > 0.0) {
            jen_e += a_f.powf(n);
            jen_m += n;
            jen_c += 1.0;
        }
    }
    let a_bar = af_sum / hits.len() as f64;
    println!(
        "mean a_f (green) {:.4}; over occluded (hit, direction) pairs: mean a_f^n {:.4} vs a_f^mean(n) {:.4} (mean n {:.2})",
        a_bar,
        jen_e / jen_c,
        a_bar.powf(jen_m / jen_c),
        jen_m / jen_c
    );
    for (i, (h, wo)) in hits.iter().enumerate() {
        let u = h.tangent;
        let sin_o = wo.dot(u).clamp(-1.0, 1.0);
        let theta_o = sin_o.asin();
        let cos_o = (1.0 - sin_o * sin_o).sqrt();
        let wo_perp = *wo - u * wo.dot(u);
        let sigma = scene.absorption.sigma_a(h.strand, h.t);
        let av_g = ds.table.averages(theta_o, sigma[1]);
        let bs_g = av_g.backscatter(ds.d_b);
        let lobe = |alpha: f64, beta_sq: f64| {
            (
                2.0 * alpha - theta_o,
                1.0 / (2.0 * (4.0 * beta_sq + spacing_sq)),
            )
        };
        let (mu_b, ib) = lobe(av_g.alpha_b, av_g.beta_b_sq);
        let (mu_f, if_) = lobe(av_g.alpha_f, av_g.beta_f_sq);
        let (mu_s, is) = lobe(bs_g.delta_b, bs_g.sigma_b * bs_g.sigma_b);
        let mut w = vec![(false, 0.0, 0.0); k];
        let mut wsum = [0.0; 3];
        for j in 0..k {
            let d: DVec3 = grids.directions[j];
            let sin_j = d.dot(u).clamp(-1.0, 1.0);
            let cos_j = (1.0 - sin_j * sin_j).sqrt();
            let geo = cos_j / (0.5 * (1.0 + cos_o * cos_j + sin_o * sin_j)).max(1e-6);
            let th = sin_j.asin();
            let back = d.dot(wo_perp) >= 0.0;
            let (mu, inv) = if back { (mu_b, ib) } else { (mu_f, if_) };
            let ws = geo * (-(th - mu) * (th - mu) * inv).exp();
            let wb = geo * (-(th - mu_s) * (th - mu_s) * is).exp();
            wsum[if back { 0 } else { 1 }] += ws;
            wsum[2] += wb;
            w[j] = (back, ws, wb);
        }
        for c in 0..3 {
            let av = if c == 1 {
                av_g
            } else {
                ds.table.averages(theta_o, sigma[c])
            };
            let bs = if c == 1 { bs_g } else { av.backscatter(ds.d_b) };
            for (mi, t_out) in tot.iter_mut().enumerate() {
                let mut acc = [0.0; 3];
                for j in 0..k {
                    let t = transmission(mi, n_all[i][j], m_all[i][j], kappa[j], av.a_f, ds.d_f);
                    acc[if w[j].0 { 0 } else { 1 }] += w[j].1 * t;
                    acc[2] += w[j].2 * t;
                }
                let o = [0, 1, 2].map(|q| if wsum[q] > 0.0 { acc[q] / wsum[q] } else { 0.0 });
                let p = [av.a_b * o[0], av.a_f * o[1], ds.d_b * 4.0 * bs.a_b * o[2]];
                t_out[c] += p.iter().sum::<f64>();
                if c == 1 {
                    for q in 0..3 {
                        parts[mi][q] += p[q];
                    }
                }
            }
        }
    }
    let hn = hits.len() as f64;
    println!("ambient multiplier at the hits (mean; ratio to exact) | green parts: a_b o_back, a_f o_front, d_b 4 A_b o_s");
    for (mi, name) in MODELS.iter().enumerate() {
        let t = tot[mi].map(|v| v / hn);
        let r = [0, 1, 2].map(|c| tot[mi][c] / tot[0][c]);
        let p = parts[mi].map(|v| v / hn);
        println!(
            "  {:.4} {:.4} {:.4} ({:.3} {:.3} {:.3}) | {:.4} {:.4} {:.4} | {name}",
            t[0], t[1], t[2], r[0], r[1], r[2], p[0], p[1], p[2]
        );
    }
}
