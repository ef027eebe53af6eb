//! Fits of swatch photos rendered by the strand renderer (`melanin render`'s library: strands
//! with per-strand melanin jitter, Monte-Carlo noise, and a swatch geometry the fitter does not
//! know; never the fitter's own surrogate). Each test renders its small photo once.
//!
//! Accuracy targets: rho_e and rho_p within 0.02, root-to-tip curves within 0.03 RMS
//! where the photo shows body colour; for dark hair the truth within 2 std, and the std
//! shrinking as the hair lightens.
use melanin_fitting::fit::{run_fit, FitState};
use melanin_fitting::photo::Photo;
use melanin_fitting::physics::RenderPhysics;
use melanin_fitting::spec::FitSpec;
use melanin_fitting::surrogate::SurrogateConfig;
use melanin_physics::fiber_config::FiberConfig;
use std::path::Path;

mod common;

/// Image size of the test renders (30 x 30 mm ortho view, 0.15 mm per pixel).
const W: usize = 200;
const H: usize = 200;
/// Light (toward the light, camera space), irradiance and ambient radiance of every scene.
const LIGHT: [f64; 3] = [-0.3, 0.45, 0.84];
const IRRADIANCE: f64 = 3.0;
const AMBIENT: f64 = 0.03;

/// A swatch scene: `regions_json` is the scene's `regions` array. Seeds and waviness differ from
/// the generator's defaults so the geometry is not the one the depth default was measured on.
fn scene(regions_json: &str, seed: u64, root_x: [f64; 2]) -> String {
    format!(
        r#"{{
  "hair": {{ "swatch": {{ "seed": {seed}, "strands": 1200, "points_per_strand": 33, "root_x": [{}, {}] }} }},
  "fiber": {{ "model": "chiang", "eta": 1.55, "beta_m": 0.3, "beta_n": 0.3, "alpha_deg": 2 }},
  "regions": {regions_json},
  "jitter_seed": {seed},
  "camera": {{ "projection": "orthographic", "position": [-4, 0, 100], "look_at": [-4, 0, 0], "ortho_scale": 30 }},
  "lights": [ {{ "direction": [{}, {}, {}], "irradiance": [{IRRADIANCE}, {IRRADIANCE}, {IRRADIANCE}] }} ],
  "ambient": [{AMBIENT}, {AMBIENT}, {AMBIENT}],
  "background": [0.0, 0.0, 0.0],
  "render": {{ "width": {W}, "height": {H}, "spp": 8, "mode": "dual", "seed": {seed} }}
}}"#,
        root_x[0], root_x[1], LIGHT[0], LIGHT[1], LIGHT[2]
    )
}

fn render(scene_json: &str) -> Photo {
    common::render_photo(scene_json, "test_scene.json")
}

/// Pixel x of world x (mm), for the scene's camera (common::swatch_region has the same map).
fn px(x: f64) -> f64 {
    (x + 19.0) / 30.0 * W as f64
}

/// A region over the swatch spanning world x in [x0, x1] (inset 0.6 mm), roots at y = 13 mm,
/// tips at y = -13 mm (the generator's swatch), rows inset 1 mm from both ends.
fn region(name: &str, x0: f64, x1: f64) -> String {
    common::swatch_region(name, x0 + 0.6, x1 - 0.6, W, H)
}

fn fit(photo: &Photo, regions: &[String], knots: usize, exposure: &str) -> FitState {
    let spec = format!(
        r#"{{"photo": "render.exr", "light": {{"direction": [{}, {}, {}]}}, "exposure": {exposure},
            "regions": [{}], "knots": {knots}, "model": {{"ambient": {}}}}}"#,
        LIGHT[0],
        LIGHT[1],
        LIGHT[2],
        regions.join(","),
        AMBIENT / IRRADIANCE
    );
    let spec = FitSpec::from_json(&spec, Path::new(""), None).expect("spec");
    let physics = RenderPhysics::new(FiberConfig::default());
    run_fit(
        &spec,
        photo,
        &physics,
        SurrogateConfig::default(),
        &mut |_| {},
    )
    .expect("fit")
}

fn constant(e: f64, p: f64) -> String {
    format!(r#"[{{"name": "all", "eumelanin": {e}, "pheomelanin": {p}, "jitter": 0.1}}]"#)
}

fn check_constant(e: f64, p: f64, seed: u64, tol: f64) {
    let photo = render(&scene(&constant(e, p), seed, [-10.0, 2.0]));
    let st = fit(&photo, &[region("all", -10.0, 2.0)], 1, r#"{"value": 3.0}"#);
    let r = &st.regions[0];
    eprintln!(
        "truth ({e}, {p}): fit rho_e {:.3} +- {:.3}, rho_p {:.3} +- {:.3}; warnings {:?}",
        r.rho_e[0], r.std_e[0], r.rho_p[0], r.std_p[0], st.warnings
    );
    assert!((r.rho_e[0] - e).abs() < tol, "rho_e {} vs {e}", r.rho_e[0]);
    assert!((r.rho_p[0] - p).abs() < tol, "rho_p {} vs {p}", r.rho_p[0]);
}

#[test]
fn blonde() {
    check_constant(0.08, 0.05, 11, 0.02);
}

#[test]
fn light_brown() {
    check_constant(0.13, 0.06, 12, 0.02);
}

#[test]
fn red() {
    check_constant(0.05, 0.22, 13, 0.02);
}

/// RMS over the observed t-range of the difference between a fitted curve and a truth.
fn rms(knots: &[f64], truth: impl Fn(f64) -> f64, t0: f64, t1: f64) -> f64 {
    let n = 50;
    let s: f64 = (0..n)
        .map(|i| {
            let t = t0 + (t1 - t0) * i as f64 / (n - 1) as f64;
            (melanin_fitting::objective::curve(knots, t) - truth(t)).powi(2)
        })
        .sum();
    (s / n as f64).sqrt()
}

#[test]
fn ombre_curve() {
    let regions = r#"[{"name": "all", "eumelanin": {"knots": [[0, 0.16], [1, 0.06]]}, "pheomelanin": 0.05, "jitter": 0.1}]"#;
    let photo = render(&scene(regions, 14, [-10.0, 2.0]));
    let st = fit(&photo, &[region("all", -10.0, 2.0)], 2, r#"{"value": 3.0}"#);
    let r = &st.regions[0];
    let e = rms(&r.rho_e, |t| 0.16 - 0.10 * t, r.t_min, r.t_max);
    let p = rms(&r.rho_p, |_| 0.05, r.t_min, r.t_max);
    eprintln!(
        "ombre: rho_e {:?} +- {:?}, rho_p {:?}; rms {e:.4} {p:.4}",
        r.rho_e, r.std_e, r.rho_p
    );
    assert!(e < 0.03 && p < 0.03, "rms rho_e {e}, rho_p {p}");
}

#[test]
fn two_regions() {
    // Two swatches rendered apart and composed side by side: blonde on the left, red on the
    // right; each half of the photo is one render.
    let a = render(&scene(&constant(0.08, 0.05), 15, [-12.0, -5.0]));
    let b = render(&scene(&constant(0.05, 0.22), 16, [-3.0, 4.0]));
    let split = px(-4.0) as usize;
    let rgb = (0..W * H)
        .map(|i| if i % W < split { a.rgb[i] } else { b.rgb[i] })
        .collect();
    let photo = Photo::from_linear(W, H, rgb);
    let st = fit(
        &photo,
        &[region("blonde", -12.0, -5.0), region("red", -3.0, 4.0)],
        1,
        r#"{"value": 3.0}"#,
    );
    for (r, (e, p)) in st.regions.iter().zip([(0.08, 0.05), (0.05, 0.22)]) {
        eprintln!(
            "{}: rho_e {:.3} +- {:.3}, rho_p {:.3} +- {:.3}",
            r.name, r.rho_e[0], r.std_e[0], r.rho_p[0], r.std_p[0]
        );
        assert!(
            (r.rho_e[0] - e).abs() < 0.02 && (r.rho_p[0] - p).abs() < 0.02,
            "{}: {:?} {:?}",
            r.name,
            r.rho_e,
            r.rho_p
        );
    }
}

#[test]
fn dark_hair_std_is_honest_and_shrinks_as_hair_lightens() {
    // From black to light brown: the truth within 2 std, the std of rho_e falling.
    let mut stds = Vec::new();
    for (k, (e, p)) in [(0.5, 0.1), (0.32, 0.1), (0.22, 0.08), (0.13, 0.06)]
        .into_iter()
        .enumerate()
    {
        let photo = render(&scene(&constant(e, p), 20 + k as u64, [-10.0, 2.0]));
        let st = fit(&photo, &[region("all", -10.0, 2.0)], 1, r#"{"value": 3.0}"#);
        let r = &st.regions[0];
        eprintln!(
            "({e}, {p}): rho_e {:.3} +- {:.3}, rho_p {:.3} +- {:.3}",
            r.rho_e[0], r.std_e[0], r.rho_p[0], r.std_p[0]
        );
        assert!(
            (r.rho_e[0] - e).abs() <= 2.0 * r.std_e[0],
            "rho_e {} +- {} vs {e}",
            r.rho_e[0],
            r.std_e[0]
        );
        assert!(
            (r.rho_p[0] - p).abs() <= 2.0 * r.std_p[0].max(0.01),
            "rho_p {} +- {} vs {p}",
            r.rho_p[0],
            r.std_p[0]
        );
        if e > 0.25 {
            assert!(
                st.warnings.iter().any(|w| w.starts_with("dark hair")),
                "{:?}",
                st.warnings
            );
        }
        stds.push(r.std_e[0]);
    }
    for w in stds.windows(2) {
        assert!(
            w[1] < w[0],
            "std of rho_e should shrink as the hair lightens: {stds:?}"
        );
    }
}

/// The three Blender Cycles renders (data/cycles/renders holds them as EXR, PNG and JPEG; another renderer and fibre
/// model: Chiang 2016 path traced through the swatch), in EXR, PNG and JPEG, fitted as a user
/// would: the hair rectangle and the root / tip rows of CASE.json, the given sun, the 18% grey
/// card, the sky's ambient ratio (0.03 / 3 = 0.01), 2 knots. Prints the table of docs/reference.md
/// (`--nocapture`). What it asserts is what the fitter owes independently of the forward model's
/// known bias against Cycles (docs/reference.md, "Validation against Blender Cycles"): the card gives
/// the exposure (truth 3) within 1% in every format, the three formats agree within 0.02 in rho at
/// every knot (or within the reported std where that is larger), and every value and std is finite.
/// Skipped (with a note) when MELANIN_CYCLES_DIR names a folder without them.
#[test]
fn cycles_renders_fit_in_every_format() {
    // The bundled renders in EXR, PNG and JPEG; MELANIN_CYCLES_DIR names another folder of them.
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let candidates: Vec<std::path::PathBuf> = std::env::var_os("MELANIN_CYCLES_DIR")
        .map(Into::into)
        .into_iter()
        .chain([root.join("data/cycles/renders")])
        .collect();
    let Some(dir) = candidates
        .into_iter()
        .find(|d| d.join("light_blonde.json").is_file())
    else {
        eprintln!("skipped: the Cycles data folder was not found (set MELANIN_CYCLES_DIR)");
        return;
    };
    let physics = RenderPhysics::new(FiberConfig::default());
    eprintln!("| case | file | rho_e root / tip (truth) | rho_p root / tip (truth) | std rho_e | std rho_p | exposure (truth 3.0) | Delta E00 mean |");
    eprintln!("| --- | --- | --- | --- | --- | --- | --- | --- |");
    for case in ["light_blonde", "medium_brown", "ombre"] {
        let meta: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join(format!("{case}.json"))).unwrap(),
        )
        .unwrap();
        let sw = &meta["regions"]["swatch"];
        let rect = &sw["rects"][0];
        let r: Vec<f64> = rect["rect_xywh"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let (a, b) = (
            rect["t_of_row_linear"]["a"].as_f64().unwrap(),
            rect["t_of_row_linear"]["b"].as_f64().unwrap(),
        );
        // Image y of t = 0 and t = 1 (t = a (row + 0.5) + b, y = row + 0.5).
        let (y0, y1) = (-b / a, (1.0 - b) / a);
        let xc = r[0] + 0.5 * r[2];
        let card = meta["cards"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["name"] == "gray18")
            .unwrap();
        let cr = &card["rect_xywh"];
        let sun = &meta["sun"]["direction_to_sun"];
        let ambient = meta["world"]["uniform_radiance"][0].as_f64().unwrap()
            / meta["sun"]["strength"].as_f64().unwrap();
        let truth = |key: &str, t: f64| -> f64 {
            let k = sw[key].as_array().unwrap();
            let pts: Vec<(f64, f64)> = k
                .iter()
                .map(|p| (p[0].as_f64().unwrap(), p[1].as_f64().unwrap()))
                .collect();
            if pts.len() == 1 || t <= pts[0].0 {
                return pts[0].1;
            }
            for w in pts.windows(2) {
                if t <= w[1].0 {
                    return w[0].1 + (w[1].1 - w[0].1) * (t - w[0].0) / (w[1].0 - w[0].0);
                }
            }
            pts[pts.len() - 1].1
        };
        // Per format: rho_e, rho_p, std_e, std_p at the knots.
        let mut per_format: Vec<[Vec<f64>; 4]> = Vec::new();
        for ext in ["exr", "png", "jpg"] {
            let spec = format!(
                r#"{{"photo": "{}", "light": {{"direction": [{}, {}, {}]}},
                    "exposure": {{"reference": {{"rect": [{}, {}, {}, {}], "albedo": 0.18}}}},
                    "regions": [{{"name": "swatch", "rects": [[{}, {}, {}, {}]], "root": [{xc}, {y0}], "tip": [{xc}, {y1}]}}],
                    "knots": 2, "model": {{"ambient": {ambient}}}}}"#,
                dir.join(format!("{case}.{ext}")).display(),
                sun[0],
                sun[1],
                sun[2],
                cr[0],
                cr[1],
                cr[2],
                cr[3],
                r[0],
                r[1],
                r[2],
                r[3]
            );
            let spec = FitSpec::from_json(&spec, Path::new(""), None).expect("spec");
            let photo = Photo::open(&spec.photo).expect("photo");
            let st = run_fit(
                &spec,
                &photo,
                &physics,
                SurrogateConfig::default(),
                &mut |_| {},
            )
            .expect("fit");
            let q = melanin_fitting::compare::quality(&st, &photo);
            let reg = &st.regions[0];
            let x = st.physical.exposure.iter().sum::<f64>() / 3.0;
            eprintln!(
                "| {case} | {} | {:.3} / {:.3} ({:.2} / {:.2}) | {:.3} / {:.3} ({:.2} / {:.2}) | {:.2} / {:.2} | {:.2} / {:.2} | {x:.3} | {:.1} |",
                ext.to_uppercase(),
                reg.rho_e[0],
                reg.rho_e[1],
                truth("rho_e_knots", 0.0),
                truth("rho_e_knots", 1.0),
                reg.rho_p[0],
                reg.rho_p[1],
                truth("rho_p_knots", 0.0),
                truth("rho_p_knots", 1.0),
                reg.std_e[0],
                reg.std_e[1],
                reg.std_p[0],
                reg.std_p[1],
                q.delta_e00_per_pixel_mean
            );
            assert!(
                (x / 3.0 - 1.0).abs() < 0.01,
                "{case}.{ext}: exposure {x} from the card, truth 3"
            );
            for v in reg
                .rho_e
                .iter()
                .chain(&reg.rho_p)
                .chain(&reg.std_e)
                .chain(&reg.std_p)
            {
                assert!(v.is_finite(), "{case}.{ext}: {reg:?}");
            }
            per_format.push([
                reg.rho_e.clone(),
                reg.rho_p.clone(),
                reg.std_e.clone(),
                reg.std_p.clone(),
            ]);
        }
        // Formats agree within 0.02, or within the 1 std the EXR fit reports where the photo leaves
        // the melanin loose (medium_brown, dark by docs/reference.md, "Uncertainty": JPEG's 4:2:0
        // chroma moves its fit along the eumelanin / pheomelanin trade-off).
        let [e0, p0, se, sp] = &per_format[0];
        for f in &per_format[1..] {
            for k in 0..2 {
                assert!(
                    (f[0][k] - e0[k]).abs() < 0.02f64.max(se[k]),
                    "{case}: rho_e per format {per_format:?}"
                );
                assert!(
                    (f[1][k] - p0[k]).abs() < 0.02f64.max(sp[k]),
                    "{case}: rho_p per format {per_format:?}"
                );
            }
        }
    }
}
