//! Light "auto" on the bundled Cycles renders (data/cycles/renders: a swatch under a sun at
//! (-0.30, 0.45, 0.84), camera space): the fit is told nothing of the light, and the result's
//! `light` block must say where it looked and how far the directions that fit about as well
//! reach: the true light lies within that spread of the chosen direction (plus half the
//! candidate grid's 12-degree step).
#[path = "common/cycles_renders.rs"]
mod cycles_renders;

use serde_json::Value;

/// Fits `case` with its bundled spec, the light replaced by "auto"; returns the result file
/// and the light the spec gave.
fn fit_auto(case: &str, dir: &std::path::Path) -> (Value, [f64; 3]) {
    let mut truth = [0.0; 3];
    let v = cycles_renders::fit_render(case, dir, |spec| {
        let d = &spec["light"]["direction"];
        truth = [0, 1, 2].map(|i| d[i].as_f64().unwrap());
        spec["light"] = Value::from("auto");
    });
    (v, truth)
}

#[test]
fn light_auto_spread_covers_the_true_light_on_the_cycles_renders() {
    let dir = std::env::temp_dir().join(format!("melanin-light-auto-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for case in ["light_blonde", "medium_brown", "ombre"] {
        let (v, truth) = fit_auto(case, &dir);
        let l = &v["light"];
        assert_eq!(l["source"], "fitted", "{case}");
        let d: Vec<f64> = l["direction"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        let norm = |a: &[f64]| a.iter().map(|x| x * x).sum::<f64>().sqrt();
        let cos = d.iter().zip(&truth).map(|(a, b)| a * b).sum::<f64>() / (norm(&d) * norm(&truth));
        let off = cos.clamp(-1.0, 1.0).acos().to_degrees();
        let spread = l["spread_deg"]
            .as_f64()
            .expect("spread_deg with light auto");
        let plausible = l["directions_plausible"].as_u64().unwrap();
        let scored = l["directions_scored"].as_u64().unwrap();
        eprintln!(
            "{case}: chose {d:?}, {off:.1} deg from the truth; spread {spread:.1} deg, {plausible} of {scored} directions"
        );
        assert!(
            off <= spread + 6.0,
            "{case}: the true light is {off:.1} deg from the chosen one, the spread only {spread:.1}"
        );
        assert!(
            (1..=scored).contains(&plausible) && (25..=97).contains(&scored),
            "{case}: {plausible} of {scored}"
        );
        // The chosen direction is on the camera's side, as every candidate.
        assert!(d[2] > 0.3, "{case}: {d:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
