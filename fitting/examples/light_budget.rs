//! The pixel model's light budget of one region at a stated melanin: after fitting a spec, the
//! fitted values are replaced by the given rho_e, rho_p (every knot) and the region's mean
//! prediction is split into the key light's body part, its R lobe (scaled by the R-lobe scale
//! `specular`), and the ambient (with the spec's or fitted environment), each printed per
//! channel next to the photo's region mean (linear, divided by the exposure per channel: the
//! units of radiance per unit key irradiance).
//!
//! `cargo run --release -p melanin-fitting --example light_budget -- SPEC.json RHO_E RHO_P [SPECULAR]`
//!
//! On data/cycles/photo_like/fit_pl_medium_brown_filmic.json with the truth (0.28, 0.12) this
//! shows what the fitter's light model gives the true hair under the chart's exposure, and so
//! how far the photo is from it per channel (docs/reference.md, "Environment light").
use melanin_fitting::fit::{open_photo, run_fit};
use melanin_fitting::physics::RenderPhysics;
use melanin_fitting::spec::FitSpec;
use melanin_fitting::surrogate::SurrogateConfig;

#[allow(clippy::needless_range_loop)] // the index runs over several arrays in step
fn main() {
    let a: Vec<String> = std::env::args().collect();
    if a.len() < 4 {
        eprintln!("usage: light_budget SPEC.json RHO_E RHO_P [SPECULAR]");
        std::process::exit(2);
    }
    let num = |s: &str| -> f64 {
        s.parse().unwrap_or_else(|_| {
            eprintln!("{s} is not a number");
            std::process::exit(2)
        })
    };
    let (rho_e, rho_p) = (num(&a[2]), num(&a[3]));
    let spec = FitSpec::from_file(std::path::Path::new(&a[1]), None).unwrap_or_else(|e| {
        eprintln!("{}", e.0);
        std::process::exit(2)
    });
    let photo = open_photo(&spec).unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(2)
    });
    let physics = RenderPhysics::new(
        RenderPhysics::params_from_spec(spec.fiber.as_ref()).unwrap_or_else(|e| {
            eprintln!("{e}");
            std::process::exit(2)
        }),
    );
    let mut st = run_fit(
        &spec,
        &photo,
        &physics,
        SurrogateConfig::default(),
        &mut |_| {},
    )
    .unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(1)
    });
    let fitted = st.physical.clone();
    println!(
        "fitted: ambient {:.4} tint {:.3?} front {:.2} up {:.2} R scale {:.3} exposure {:.4?}",
        fitted.ambient,
        fitted.env.tint,
        fitted.env.front,
        fitted.env.up,
        fitted.specular,
        fitted.exposure
    );
    for r in st.physical.rho_e.iter_mut() {
        r.iter_mut().for_each(|v| *v = rho_e);
    }
    for r in st.physical.rho_p.iter_mut() {
        r.iter_mut().for_each(|v| *v = rho_p);
    }
    if let Some(k) = a.get(4) {
        st.physical.specular = num(k);
    }
    let x = st.physical.exposure;
    let mean_of = |st: &melanin_fitting::fit::FitState| -> [f64; 3] {
        let px = st.predict_pixels(0);
        let n = px.len().max(1) as f64;
        let mut m = [0.0; 3];
        for (_, v) in &px {
            for c in 0..3 {
                m[c] += v[c] / x[c] / n;
            }
        }
        m
    };
    let total = mean_of(&st);
    let (ambient, specular) = (st.physical.ambient, st.physical.specular);
    st.physical.ambient = 0.0;
    let key = mean_of(&st);
    st.physical.specular = 0.0;
    let body = mean_of(&st);
    st.physical.ambient = ambient;
    st.physical.specular = specular;
    let obs = {
        let (mut m, mut n) = ([0.0; 3], 0.0);
        for o in st.observations.iter().filter(|o| o.region == 0) {
            for c in 0..3 {
                m[c] += o.observed[c] * o.pixels as f64;
            }
            n += o.pixels as f64;
        }
        m.map(|v| v / n.max(1.0))
    };
    let row = |name: &str, v: [f64; 3]| println!("{name:>22}: {:.5} {:.5} {:.5}", v[0], v[1], v[2]);
    println!(
        "region 0 at rho_e {rho_e}, rho_p {rho_p}, R scale {:.3} (per unit key irradiance):",
        st.physical.specular
    );
    row(
        "photo / exposure",
        obs.map({
            let mut c = 0;
            move |v| {
                let r = v / x[c];
                c += 1;
                r
            }
        }),
    );
    row("model total", total);
    row("key body", body);
    row("key R lobe", [0, 1, 2].map(|c| key[c] - body[c]));
    row("ambient", [0, 1, 2].map(|c| total[c] - key[c]));
    row("photo / model", [0, 1, 2].map(|c| obs[c] / x[c] / total[c]));
}
