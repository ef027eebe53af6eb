//! How well the fitter's pixel model reproduces a render at the render's own melanin: fits the
//! spec, then replaces the fitted melanin of region 0 by given curves (the truth) and compares
//! the model's prediction with the photo, per band of t (pixel means of each band), per channel.
//! Every other fitted value (exposure, ambient, R scale, depth) stays as fitted: give them in the
//! spec (`exposure.value`, `model.ambient`, `model.specular`) to compare at the truth of all.
//!
//! ```text
//! cargo run --release -p melanin-eval --example pixel_model_at_truth -- SPEC.json \
//!     --rho-e 0.40,0.10 --rho-p 0.08,0.08 [--bands 5]
//! ```
//!
//! `--rho-e` / `--rho-p`: the truth at the spec's knots (as many values as `knots`, or one for
//! all). Prints, per band: t, the photo's mean, the model at the fit, the model at the truth,
//! and truth / photo per channel. On stderr: the angle bins of the pixels, the tables of the
//! commonest bin against the physics at the fitted sigma_a (layers 0-2) and at the grid's
//! nodes and midpoints (the interpolation error), and the bin's light depth and layer weights.
use melanin_fitting::fit::run_fit;
use melanin_fitting::pipeline::open_inputs;
use melanin_fitting::spec::FitSpec;
use melanin_fitting::surrogate::SurrogateConfig;

fn values(s: &str, k: usize) -> Vec<f64> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse().expect("a number"))
        .collect();
    if v.len() == 1 {
        vec![v[0]; k]
    } else {
        assert_eq!(v.len(), k, "one value per knot");
        v
    }
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let arg = |name: &str| a.iter().position(|x| x == name).map(|i| a[i + 1].clone());
    let spec = FitSpec::from_file(std::path::Path::new(&a[1]), None).expect("spec");
    let bands: usize = arg("--bands").map(|v| v.parse().unwrap()).unwrap_or(5);
    let inputs = open_inputs(&spec, &mut |_| {}).expect("inputs");
    let mut state = run_fit(
        &spec,
        &inputs.photo,
        &inputs.physics,
        SurrogateConfig::default(),
        &mut |_| {},
    )
    .expect("fit");
    let k = spec.knots;
    let fitted = state.predict_pixels(0);
    state.physical.rho_e[0] = values(&arg("--rho-e").expect("--rho-e"), k);
    state.physical.rho_p[0] = values(&arg("--rho-p").expect("--rho-p"), k);
    let truth = state.predict_pixels(0);
    {
        // The angle bins the pixels fell in, and the tables against the physics there.
        let mut hist = std::collections::BTreeMap::new();
        for p in &state.geometry[0].pixels {
            *hist.entry(p.bin).or_insert(0usize) += 1;
        }
        eprintln!("angle bins (bin: pixels): {hist:?}");
        let s = melanin_physics::absorption::sigma_a_rho(
            state.physical.rho_e[0][0],
            state.physical.rho_p[0][0],
        );
        let cfg = state.tables.config;
        let tilts = melanin_fitting::surrogate::tilt_quadrature(cfg.tilt_nodes, cfg.tilt_spread);
        let (&b, _) = hist.iter().max_by_key(|(_, n)| **n).unwrap();
        let alpha = melanin_fitting::surrogate::bin_centre(b as usize, cfg.angle_bins);
        use melanin_fitting::surrogate::PixelPhysics;
        for j in 0..3 {
            let tab =
                [0, 1, 2].map(|c| state.tables.light[b as usize].as_ref().unwrap()[j].eval(s[c]));
            let direct = [0, 1, 2].map(|c| {
                tilts
                    .iter()
                    .map(|&(tau, w)| {
                        w * inputs.physics.shade(
                            state.light_dir,
                            glam::DVec3::Z,
                            melanin_fitting::surrogate::tangent(alpha, tau),
                            s[c],
                            j as f64,
                        )
                    })
                    .sum::<f64>()
            });
            eprintln!(
                "bin {b} (alpha {:.1} deg) layer {j}: table {tab:?} physics {direct:?}",
                alpha.to_degrees()
            );
        }
        let grid = melanin_fitting::surrogate::SigmaGrid::new(cfg.sigma_nodes);
        // The physics averaged over the tilt quadrature at sigma_a `s`: one channel through
        // `shade` or, with `three`, the red of `shade3`.
        let physics_at = |s: f64, three: bool| {
            tilts
                .iter()
                .map(|&(tau, w)| {
                    let u = melanin_fitting::surrogate::tangent(alpha, tau);
                    let (wi, wo) = (state.light_dir, glam::DVec3::Z);
                    w * if three {
                        inputs.physics.shade3(wi, wo, u, [s; 3], 0.0)[0]
                    } else {
                        inputs.physics.shade(wi, wo, u, s, 0.0)
                    }
                })
                .sum::<f64>()
        };
        for i in 0..12 {
            let sg = grid.sigma(i);
            let sm = (grid.sigma(i) + grid.sigma(i + 1)) / 2.0;
            let table = &state.tables.light[b as usize].as_ref().unwrap()[0];
            let (tab, mid) = (table.eval(sg), table.eval(sm));
            let (one, three, one_mid) = (
                physics_at(sg, false),
                physics_at(sg, true),
                physics_at(sm, false),
            );
            eprintln!("node {i} sigma {sg:.4}: table {tab:.5} shade {one:.5} shade3 {three:.5}; mid {sm:.4}: table {mid:.5} shade {one_mid:.5}");
        }
        eprintln!(
            "light depth of the bin {:.3}, weights {:?}",
            state.tables.light_depth[b as usize],
            melanin_fitting::surrogate::depth_weights(
                state.tables.light_depth[b as usize],
                cfg.layers
            )
        );
    }
    let g = &state.geometry[0];
    let t_of: std::collections::HashMap<u32, f32> =
        g.pixels.iter().map(|p| (p.index, p.t)).collect();
    let mut sums = vec![[[0.0f64; 3]; 3]; bands];
    let mut counts = vec![0usize; bands];
    for ((i, f), (_, tr)) in fitted.iter().zip(&truth) {
        let t = t_of[i] as f64;
        let b = (((t - g.t_min) / (g.t_max - g.t_min).max(1e-9)) * bands as f64) as usize;
        let b = b.min(bands - 1);
        let (x, y) = (*i as usize % state.width, *i as usize / state.width);
        let ph = inputs.photo.at(x, y);
        for c in 0..3 {
            sums[b][0][c] += ph[c];
            sums[b][1][c] += f[c];
            sums[b][2][c] += tr[c];
        }
        counts[b] += 1;
    }
    println!(
        "fitted rho_e {:?} rho_p {:?}; exposure {:?} ambient {:.4} specular {:.3} depth {:.3}",
        state.regions[0].rho_e,
        state.regions[0].rho_p,
        state.physical.exposure,
        state.physical.ambient,
        state.physical.specular,
        state.physical.depth
    );
    println!("| t | photo | model at fit | model at truth | truth / photo |");
    println!("| --- | --- | --- | --- | --- |");
    let f3 = |v: [f64; 3]| format!("{:.4} {:.4} {:.4}", v[0], v[1], v[2]);
    for b in 0..bands {
        let n = counts[b].max(1) as f64;
        let m = sums[b].map(|s| s.map(|v| v / n));
        let t = g.t_min + (g.t_max - g.t_min) * (b as f64 + 0.5) / bands as f64;
        println!(
            "| {t:.2} | {} | {} | {} | {} |",
            f3(m[0]),
            f3(m[1]),
            f3(m[2]),
            f3([0, 1, 2].map(|c| m[2][c] / m[0][c]))
        );
    }
}
