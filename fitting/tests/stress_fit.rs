//! Stress tests of the fitter's inputs and objective (fitting/src/spec/, objective.rs,
//! uncertainty.rs): the fit-spec parser on mutated shipped specs (data/fit_*.json) and random
//! JSON (through the `fit_spec` fuzz body, fuzz/src/fitting_bodies.rs), and the objective over
//! random parameter vectors, layouts, exposure models and observations, with the real forward
//! model (Marschner + dual scattering at a coarse table): residuals, cost and its
//! central-difference gradient finite; the cost non-negative; the prediction finite and
//! non-negative; the Gauss-Newton standard deviations finite and non-negative; encode/physical
//! round trip of in-range values.
//!
//! Case count: 256 per property (64 for the Gauss-Newton one) unless PROPTEST_CASES is set.
#[path = "../../fuzz/src/fitting_bodies.rs"]
#[allow(dead_code)]
mod bodies;
#[path = "../../physics/tests/stress_common/mod.rs"]
mod stress_common;

use glam::DVec3;
use melanin_fitting::objective::{
    observation_weight, ExposureModel, Layout, Objective, Observation, Physical,
};
use melanin_fitting::physics::RenderPhysics;
use melanin_fitting::surrogate::{build_tables, SurrogateConfig, Tables};
use melanin_physics::dual_scattering::TableResolution;
use melanin_physics::fiber_config::FiberConfig;
use proptest::prelude::*;
use serde_json::{json, Value};
use std::sync::OnceLock;
use stress_common::config;

// ------------------------------------------------------------------ the fit spec

/// A valid spec of every form (rects, reference exposure, knots, model and fibre overrides).
fn base_spec() -> Value {
    json!({
        "photo": "photo.png",
        "light": {"direction": [0.0, 0.5, 0.866]},
        "exposure": {"reference": {"rect": [2, 2, 4, 4], "albedo": 0.18}},
        "regions": [
            {"name": "front", "rects": [[8, 4, 20, 30]], "root": [10, 4], "tip": [10, 34]},
            {"name": "back", "rects": [[30, 4, 10, 30], [40, 4, 5, 5]], "root": [35, 4], "tip": [35, 34]}
        ],
        "knots": 3,
        "fiber": {"model": "marschner", "beta_r_deg": 6},
        "model": {"tilt_spread_deg": 6}
    })
}

/// The base spec and the shipped ones (data/fit_example.json, fit_astronaut.json,
/// bench_fit_spec.json).
fn specs() -> &'static [Value] {
    static S: OnceLock<Vec<Value>> = OnceLock::new();
    S.get_or_init(|| {
        let data = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../data");
        let mut v = vec![base_spec()];
        for f in [
            "fit_example.json",
            "fit_astronaut.json",
            "bench_fit_spec.json",
        ] {
            let text = std::fs::read_to_string(data.join(f)).unwrap();
            v.push(serde_json::from_str(&text).unwrap());
        }
        v
    })
}

fn wild(rng: &mut melanin_render::generate::Rng) -> Value {
    let v = [
        json!(0),
        json!(-1),
        json!(1e308),
        json!(-1e308),
        json!(5e-324),
        json!(u64::MAX),
        json!(i64::MIN),
        json!(i64::MAX),
        json!(0.5),
        json!(16),
        json!(17),
        json!(null),
        json!(true),
        json!("auto"),
        json!("flash"),
        json!(""),
        json!("#ff0000"),
        json!([]),
        json!({}),
        json!([0, 0, 0]),
        json!([1e300, 1e300, 0]),
        json!([i64::MAX, 0, i64::MAX, 1]),
        json!([0, 0, 1, 1]),
        json!({"value": 0}),
        json!({"flash": true}),
    ];
    v[(rng.next_u64() % v.len() as u64) as usize].clone()
}

fn mutate(v: &mut Value, rng: &mut melanin_render::generate::Rng, depth: usize) {
    match v {
        Value::Object(map) if !map.is_empty() => {
            let keys: Vec<String> = map.keys().cloned().collect();
            let k = keys[(rng.next_u64() % keys.len() as u64) as usize].clone();
            match rng.next_u64() % 5 {
                0 => {
                    map.remove(&k);
                }
                1 | 2 if depth < 6 => mutate(map.get_mut(&k).unwrap(), rng, depth + 1),
                _ => {
                    map.insert(k, wild(rng));
                }
            }
        }
        Value::Array(a) if !a.is_empty() => {
            let i = (rng.next_u64() % a.len() as u64) as usize;
            match rng.next_u64() % 4 {
                0 => {
                    a.remove(i);
                }
                1 | 2 if depth < 6 => mutate(&mut a[i], rng, depth + 1),
                _ => a[i] = wild(rng),
            }
        }
        other => *other = wild(rng),
    }
}

proptest! {
    #![proptest_config(config(256))]

    #[test]
    fn mutated_specs(which in 0usize..4, seed in any::<u64>(), k in 1usize..5) {
        let mut v = specs()[which].clone();
        let mut rng = melanin_render::generate::Rng::new(seed);
        for _ in 0..k {
            mutate(&mut v, &mut rng, 0);
        }
        bodies::fit_spec(v.to_string().as_bytes());
    }

    #[test]
    fn truncated_specs(cut in 0.0f64..=1.0) {
        let s = base_spec().to_string();
        bodies::fit_spec(&s.as_bytes()[..(cut * s.len() as f64) as usize]);
    }

    #[test]
    fn random_spec_text(t in "[{}\\[\\]\":,0-9a-z_.e -]{0,160}") {
        bodies::fit_spec(t.as_bytes());
    }
}

#[test]
fn shipped_specs_pass_the_body() {
    for v in specs() {
        bodies::fit_spec(v.to_string().as_bytes());
    }
}

// ------------------------------------------------------------------ the objective

const BINS: usize = 4;

/// Coarse tables of the real forward model for two light directions (built once).
fn tables() -> &'static [Tables] {
    static T: OnceLock<Vec<Tables>> = OnceLock::new();
    T.get_or_init(|| {
        let res = TableResolution {
            n_theta: 37,
            n_sigma: 24,
            n_theta_d: 16,
            n_phi: 48,
            n_window: 8,
            n_theta_r: 64,
            ..TableResolution::default()
        };
        let physics = RenderPhysics::with_resolution(FiberConfig::default(), res);
        let cfg = SurrogateConfig {
            angle_bins: BINS,
            tilt_nodes: 3,
            sigma_nodes: 16,
            layers: 3,
            ambient_polar: 2,
            ambient_azimuth: 4,
            ..SurrogateConfig::default()
        };
        [DVec3::new(0.0, 0.5, 0.866), DVec3::new(-0.9, 0.1, 0.05)]
            .iter()
            .map(|d| build_tables(&physics, d.normalize(), &[true; BINS], cfg))
            .collect()
    })
}

/// One observation's random part.
#[derive(Clone, Debug)]
struct Obs {
    region: usize,
    t: f64,
    bin: usize,
    pixels: usize,
    mean: [f64; 3],
    rel_std: [f64; 3],
}

fn channel() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(0.0),
        Just(1.0),
        (-8.0f64..1.0).prop_map(|e| 10f64.powf(e))
    ]
}

fn obs(regions: usize) -> impl Strategy<Value = Obs> {
    (
        0..regions,
        0.0f64..=1.0,
        0..BINS,
        prop_oneof![Just(1usize), 1usize..100_000],
        [channel(), channel(), channel()],
        [0.0f64..2.0, 0.0f64..2.0, 0.0f64..2.0],
    )
        .prop_map(|(region, t, bin, pixels, mean, rel_std)| Obs {
            region,
            t,
            bin,
            pixels,
            mean,
            rel_std,
        })
}

#[derive(Clone, Debug)]
struct Setup {
    light: usize,
    regions: usize,
    knots: usize,
    flags: [bool; 4],
    exposure: u8,
    exposure_value: f64,
    obs: Vec<Obs>,
    depth: f64,
    ambient: f64,
    specular: f64,
}

fn setup() -> impl Strategy<Value = Setup> {
    (1usize..4, 1usize..6)
        .prop_flat_map(|(regions, knots)| {
            (
                0usize..2,
                Just(regions),
                Just(knots),
                [any::<bool>(), any::<bool>(), any::<bool>(), any::<bool>()],
                0u8..3,
                prop_oneof![Just(1e-6), Just(1e6), 0.01f64..100.0],
                proptest::collection::vec(obs(regions), 1..12),
                prop_oneof![Just(0.0), 0.0f64..5.0],
                prop_oneof![Just(0.0), 0.0f64..1.0],
                prop_oneof![Just(0.0), 0.0f64..3.0],
            )
        })
        .prop_map(
            |(
                light,
                regions,
                knots,
                flags,
                exposure,
                exposure_value,
                obs,
                depth,
                ambient,
                specular,
            )| {
                Setup {
                    light,
                    regions,
                    knots,
                    flags,
                    exposure,
                    exposure_value,
                    obs,
                    depth,
                    ambient,
                    specular,
                }
            },
        )
}

fn objective(s: &Setup) -> Objective<'static> {
    let t = &tables()[s.light];
    let exposure = match s.exposure {
        0 => ExposureModel::Fixed(s.exposure_value),
        1 => ExposureModel::Reference {
            mean: [0.2, 0.18, 0.15].map(|m| m * s.exposure_value),
            albedo: 0.18,
        },
        _ => ExposureModel::Auto,
    };
    let fit_exposure = matches!(exposure, ExposureModel::Auto);
    let layout = Layout::new(
        s.regions,
        s.knots,
        fit_exposure,
        s.flags[0],
        s.flags[1],
        s.flags[2],
    );
    let observations = s
        .obs
        .iter()
        .map(|o| Observation {
            region: o.region,
            t: o.t,
            t_min: o.t,
            t_max: o.t,
            pixels: o.pixels,
            mean: o.mean,
            rel_std: o.rel_std,
            light: t.light[o.bin].clone().expect("all bins built"),
            r_lobe: t.r_lobe[o.bin],
            up: 0.0,
            weight: observation_weight(o.rel_std, o.pixels),
        })
        .collect();
    Objective::new(
        observations,
        t,
        layout,
        exposure,
        s.depth,
        s.ambient,
        s.specular,
    )
}

/// A parameter entry: ordinary, large (L-BFGS's first unscaled step), or extreme.
fn param() -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => -4.0f64..4.0,
        2 => -1e3f64..1e3,
        1 => Just(0.0),
        1 => Just(1e300),
        1 => Just(-1e300),
    ]
}

proptest! {
    #![proptest_config(config(256))]

    /// Residuals, cost and the solver's central-difference gradient finite at any parameter
    /// vector; prediction finite and >= 0; decoded physical values in range.
    #[test]
    fn objective_finite_everywhere(s in setup(), p in proptest::collection::vec(param(), 64)) {
        let obj = objective(&s);
        let p: Vec<f64> = p.into_iter().cycle().take(obj.layout.len).collect();
        let ph = obj.physical(&p);
        for r in ph.rho_e.iter().chain(&ph.rho_p).flatten() {
            prop_assert!((0.0..=1.0).contains(r), "rho {r}");
        }
        prop_assert!(ph.exposure.iter().all(|x| x.is_finite() && *x > 0.0), "{ph:?}");
        prop_assert!(ph.ambient.is_finite() && ph.ambient >= 0.0 && ph.depth.is_finite() && ph.specular.is_finite(), "{ph:?}");
        for pr in obj.predict(&ph) {
            prop_assert!(pr.iter().all(|v| v.is_finite() && *v >= 0.0), "prediction {pr:?} at {p:?}");
        }
        let r = obj.residuals(&p);
        prop_assert!(r.iter().all(|v| v.is_finite()), "residuals {r:?} at {p:?}");
        let c = obj.cost(&p);
        prop_assert!(c.is_finite() && c >= 0.0, "cost {c} at {p:?}");
        // The priors square the raw entries, so |p| ~ 1e154 overflows the sum of squares and
        // `cost` returns its 1e300 sentinel by design; below that the cost itself is finite.
        if p.iter().all(|v| v.abs() <= 1e100) {
            prop_assert!(c < 1e300, "cost {c} (the non-finite sentinel) at {p:?}");
        }
        // The solver's gradient: central differences with h = 1e-6 (solver.rs).
        let h = 1e-6;
        let mut q = p.clone();
        for i in 0..p.len() {
            q[i] = p[i] + h;
            let a = obj.cost(&q);
            q[i] = p[i] - h;
            let b = obj.cost(&q);
            q[i] = p[i];
            let g = (a - b) / (2.0 * h);
            prop_assert!(g.is_finite(), "d cost / d p[{i}] = {g} at {p:?}");
        }
    }

    /// encode inverts physical for in-range values.
    #[test]
    fn encode_round_trip(s in setup(), rho in proptest::collection::vec(0.0f64..=1.0, 64),
                         x in 0.01f64..100.0, a in 1e-3f64..1.0, d in 0.01f64..5.0, k in 0.1f64..3.0) {
        let obj = objective(&s);
        let l = &obj.layout;
        let mut it = rho.iter().cycle();
        let ph = Physical {
            rho_e: (0..l.regions).map(|_| (0..l.knots).map(|_| *it.next().unwrap()).collect()).collect(),
            rho_p: (0..l.regions).map(|_| (0..l.knots).map(|_| *it.next().unwrap()).collect()).collect(),
            exposure: [x; 3],
            ambient: a,
            specular: k,
            depth: d,
            env: Default::default(),
        };
        let back = obj.physical(&obj.encode(&ph));
        for (u, v) in back.rho_e.iter().chain(&back.rho_p).flatten().zip(ph.rho_e.iter().chain(&ph.rho_p).flatten()) {
            prop_assert!((u - v).abs() < 1e-9, "{u} vs {v}");
        }
        if l.exposure.is_some() {
            prop_assert!((back.exposure[0] / x - 1.0).abs() < 1e-9);
        }
        if l.ambient.is_some() {
            prop_assert!((back.ambient / a - 1.0).abs() < 1e-9);
        }
        if l.depth.is_some() {
            prop_assert!((back.depth / d - 1.0).abs() < 1e-9);
        }
    }
}

proptest! {
    #![proptest_config(config(64))]

    /// The Gauss-Newton uncertainty at any parameter vector: finite, >= 0 standard deviations.
    #[test]
    fn gauss_newton_finite(s in setup(), p in proptest::collection::vec(-4.0f64..4.0, 64)) {
        let obj = objective(&s);
        let p: Vec<f64> = p.into_iter().cycle().take(obj.layout.len).collect();
        let u = melanin_fitting::uncertainty::gauss_newton(&obj, &p);
        prop_assert!(u.std_q.iter().all(|v| v.is_finite() && *v >= 0.0), "{u:?}");
        prop_assert!(u.noise.is_finite() && u.noise >= 1.0 && u.rss.is_finite());
    }
}
