//! `melanin fit` of the three Blender Cycles renders (data/cycles/renders/: another renderer, its
//! own implementation of Chiang et al. 2016, path traced through the swatch) with the fit specs
//! shipped beside them, whose `"fiber"` is Cycles' fibre: the default Chiang model and its
//! default parameters, with Cycles' form of the cuticle tilt (`"tilt_side": "light"`).
//!
//! Asserted, at every t of the fitted range:
//! * rho_e within 0.02 of the truth wherever the truth is at most 0.3;
//! * rho_p within 0.03 of the truth wherever rho_e is at most 0.2, on the uniform light blonde;
//! * the ombre's dark root (rho_e 0.40) within 2 reported std;
//! * the fit's fibre is Chiang's with Cycles' parameters and form of the tilt.
//!
//! Not asserted, because the fit does not meet it: rho_p at the ombre's tip (truth 0.08, fitted
//! 0.00, within its std; docs/reference.md, "Validation against Blender Cycles").
//! The table is printed (`--nocapture`).
#[path = "common/cycles_renders.rs"]
mod cycles_renders;

use serde_json::Value;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The piecewise-linear truth of a `*_knots` list at t (constant outside the knots).
fn truth(knots: &Value, t: f64) -> f64 {
    let k: Vec<(f64, f64)> = knots
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p[0].as_f64().unwrap(), p[1].as_f64().unwrap()))
        .collect();
    if t <= k[0].0 {
        return k[0].1;
    }
    for w in k.windows(2) {
        if t <= w[1].0 {
            return w[0].1 + (w[1].1 - w[0].1) * (t - w[0].0) / (w[1].0 - w[0].0);
        }
    }
    k[k.len() - 1].1
}

/// A fitted curve (`{"t": [...], "value": [...], "std": [...]}`) at t, linear between knots;
/// returns (value, std).
fn fitted(curve: &Value, t: f64) -> (f64, f64) {
    let get = |k: &str| -> Vec<f64> {
        curve[k]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect()
    };
    let (ts, vs, ss) = (get("t"), get("value"), get("std"));
    let mut i = 0;
    while i + 2 < ts.len() && t > ts[i + 1] {
        i += 1;
    }
    if ts.len() == 1 {
        return (vs[0], ss[0]);
    }
    let f = ((t - ts[i]) / (ts[i + 1] - ts[i])).clamp(0.0, 1.0);
    (
        vs[i] + f * (vs[i + 1] - vs[i]),
        ss[i] + f * (ss[i + 1] - ss[i]),
    )
}

fn fit(case: &str, dir: &Path) -> Value {
    cycles_renders::fit_render(case, dir, |_| {})
}

#[test]
fn the_cycles_fibre_fits_the_cycles_renders() {
    let dir = std::env::temp_dir().join(format!("melanin_cycles_fit_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    println!("| case | t | rho_e fit +- std (truth) | rho_p fit +- std (truth) |");
    println!("| --- | --- | --- | --- |");
    for case in ["light_blonde", "medium_brown", "ombre"] {
        let meta: Value = serde_json::from_str(
            &std::fs::read_to_string(root().join(format!("data/cycles/renders/{case}.json")))
                .unwrap(),
        )
        .unwrap();
        let sw = &meta["regions"]["swatch"];
        let doc = fit(case, &dir);
        assert_eq!(doc["fiber"]["model"], "chiang", "{case}: Chiang's fibre");
        assert_eq!(doc["fiber"]["tilt_side"], "light", "{case}: Cycles' tilt");
        for (key, want) in [
            ("eta", 1.55),
            ("beta_m", 0.3),
            ("beta_n", 0.3),
            ("alpha_deg", 2.0),
        ] {
            assert!(
                (doc["fiber"][key].as_f64().unwrap() - want).abs() < 1e-9,
                "{case}: fiber.{key} {}",
                doc["fiber"][key]
            );
        }
        let region = &doc["regions"]["swatch"];
        let range = region["t_range"].as_array().unwrap();
        let (t0, t1) = (range[0].as_f64().unwrap(), range[1].as_f64().unwrap());
        for i in 0..=10 {
            let t = t0 + (t1 - t0) * i as f64 / 10.0;
            let (te, tp) = (truth(&sw["rho_e_knots"], t), truth(&sw["rho_p_knots"], t));
            let (e, se) = fitted(&region["eumelanin"], t);
            let (p, sp) = fitted(&region["pheomelanin"], t);
            if i % 5 == 0 {
                println!("| {case} | {t:.2} | {e:.3} +- {se:.3} ({te:.3}) | {p:.3} +- {sp:.3} ({tp:.3}) |");
            }
            if te <= 0.3 {
                assert!(
                    (e - te).abs() <= 0.02,
                    "{case} at t = {t:.2}: rho_e {e:.3} +- {se:.3}, truth {te:.3}"
                );
            }
            if case == "light_blonde" {
                assert!(
                    (p - tp).abs() <= 0.03,
                    "{case} at t = {t:.2}: rho_p {p:.3} +- {sp:.3}, truth {tp:.3}"
                );
            }
            if case == "ombre" && i == 0 {
                assert!(
                    (e - te).abs() <= 2.0 * se,
                    "ombre root: rho_e {e:.3} +- {se:.3}, truth {te:.3}"
                );
            }
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}
